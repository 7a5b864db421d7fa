"""The fuzzy controller: any rule file x any aggregation x any defuzzification.

The rule base's inputs are fed by named features (:mod:`fuzzytune.control.features`), its
output (``step`` by default, deg, minus = verge) is the vergence step. The batch form steps
``n`` episodes at once through one :meth:`FastEngine.evaluate_array` call per image, which is
what the sweep and the tuner use; the scalar form is the same code with ``n = 1``.

The engine is :func:`fuzzytune.engines.engine_for`'s (the one choice for every rule file). An
output with ``hold_previous`` holds between control steps, per episode: the controller keeps
each episode's previous outputs (:meth:`StatefulEngine.evaluate_parallel
<fuzzytune.engines.stateful.StatefulEngine.evaluate_parallel>`), cleared by
:meth:`FuzzyController.reset_batch`; the step is then no function of the frame alone.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.control.base import BatchMixin, EpisodeContext, ObservationBatch
from fuzzytune.control.features import History, feature_matrix, resolve_features
from fuzzytune.engines import engine_for
from fuzzytune.engines.stateful import StatefulEngine, hold_update
from fuzzytune.errors import SpecError
from fuzzytune.rulebase.model import RuleBase

__all__ = ["FuzzyController"]


class FuzzyController(BatchMixin):
    """Mamdani controller from a rule base.

    Parameters
    ----------
    rb : RuleBase
        The rule base; its inputs must be named after features (or mapped by
        ``feature_map``).
    aggregation, defuzzification : str, optional
        Overrides of ``rb.methods``.
    output : str, optional
        Output variable giving the step, deg; default ``"step"`` or the only output.
    feature_map : mapping, optional
        Input name -> feature name.
    name : str, optional
        Name in result tables; default ``"fuzzy"``.

    Raises
    ------
    SpecError
        An input names no feature, or the output is unknown.
    """

    def __init__(
        self,
        rb: RuleBase,
        *,
        aggregation: str | None = None,
        defuzzification: str | None = None,
        output: str | None = None,
        feature_map: Mapping[str, str] | None = None,
        name: str = "fuzzy",
    ) -> None:
        self.rb = rb
        self.aggregation = aggregation or rb.methods.aggregation
        self.defuzzification = defuzzification or rb.methods.defuzzification
        self.name = name
        self.features = resolve_features(rb.inputs, feature_map, source=rb.source)
        names = rb.output_names
        if output is None:
            output = "step" if "step" in names or len(names) != 1 else names[0]
        if output not in names:
            raise SpecError(
                f"output {output!r} not in the rule base; outputs: {', '.join(names)}",
                path="outputs",
                source=rb.source,
            )
        self.output = output
        self._out = names.index(output)
        self.engine = engine_for(
            rb, aggregation=self.aggregation, defuzzification=self.defuzzification
        )
        #: each episode's previous outputs (n, m) when an output holds its value, else None
        self._held = isinstance(self.engine, StatefulEngine) and self.engine.holds
        self._previous: FloatArray | None = None
        self._history = History(1)

    @property
    def frame_cacheable(self) -> bool:
        """True when every input is a per-frame feature and no output holds its previous
        value: the step is a function of the frame."""
        return not self._held and all(f.per_frame for f in self.features)

    def reset_batch(self, context: EpisodeContext) -> None:
        """Start ``context.n`` new episodes (clears the history and the held outputs)."""
        self._history = History(context.n)
        self._previous = None

    def inputs_for(self, batch: ObservationBatch) -> FloatArray:
        """The engine input matrix ``(n, k)`` this batch would be evaluated on."""
        return feature_matrix(self.features, self.rb.inputs, batch, self._history)

    def step_batch(self, batch: ObservationBatch) -> FloatArray:
        """Steps ``(n,)`` deg (minus = verge) for the current images."""
        X = self.inputs_for(batch)
        if self._held:  # rows are episodes, each holding its own previous outputs
            assert isinstance(self.engine, StatefulEngine)
            previous = self._previous
            if previous is not None and previous.shape[0] != X.shape[0]:
                raise SpecError(
                    f"{self.name}: a batch of {X.shape[0]} episodes after {previous.shape[0]}; "
                    "call reset_batch to start new episodes",
                    source=self.rb.source,
                )
            Y = self.engine.evaluate_parallel(X, previous)[0]
            before = np.full_like(Y, np.nan) if previous is None else previous
            active = np.asarray(batch.active, dtype=bool)[:, None]
            self._previous = np.where(active, hold_update(before, Y), before)
        else:
            Y = self.engine.evaluate_array(X)
        step = np.where(batch.active, np.asarray(Y[:, self._out], dtype=float), 0.0)
        self._history.update(batch, step)
        return step
