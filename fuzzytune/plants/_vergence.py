"""What the vergence plants share: a rule file's inputs from the head's measurements.

The stereo-head plant (:mod:`fuzzytune.plants.stereo_head`) and the sweep-replay plant
(:mod:`fuzzytune.evaluation.replay_plant`) observe what the vergence controller reads: the
features of :mod:`fuzzytune.control.features` (``zncc``, ``depth``, ``dzncc``,
``zncc_minus_best``, ``disparity_deg`` ...), computed from a one-episode
:class:`~fuzzytune.control.base.ObservationBatch` and the episode's
:class:`~fuzzytune.control.features.History` by the same :func:`feature_matrix` as
:class:`~fuzzytune.control.fuzzy.FuzzyController`, so a rule file on either plant sees exactly
the numbers it sees in the sweep and on the head.

A plant is *bound* to a rule base (``plant.bind(rb)``, done by
:mod:`fuzzytune.evaluation.generic`) so that infinite values (the depth at ``theta = 0``)
saturate to that rule base's input ranges, as the controller does. Unbound, every feature is
observed and an infinity is reported as the largest float (read as the range's end by a rule
file with ``out_of_range = "clip"``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any, cast

import numpy as np

from fuzzytune.control.base import ObservationBatch
from fuzzytune.control.features import (
    Feature,
    History,
    feature_matrix,
    known_features,
    lookup_feature,
    resolve_features,
)
from fuzzytune.errors import PlantError
from fuzzytune.rulebase.model import RuleBase, Variable

__all__ = ["VergenceInputs"]

_BIG = sys.float_info.max


class VergenceInputs:
    """The rule-file inputs of one vergence episode (see the module docstring).

    Attributes
    ----------
    names : tuple of str
        Observation names: the bound rule base's inputs, else every known feature.
    output : str
        The action read as the step (deg, minus = verge): ``step``, or a bound rule base's
        only output.
    needs_disparity : bool
        Some input needs the match of the central window.
    """

    def __init__(self) -> None:
        # every feature under every name it answers to (aliases too)
        self.names: tuple[str, ...] = tuple(known_features())
        self.features: list[Feature] = [cast(Feature, lookup_feature(n)) for n in self.names]
        self.variables: list[Variable] = [Variable(n, (-_BIG, _BIG)) for n in self.names]
        self.output = "step"
        self.bound = False
        self.history = History(1)

    @property
    def needs_disparity(self) -> bool:
        return any(f.needs_disparity for f in self.features) if self.bound else False

    def bind(self, rb: RuleBase, where: str) -> None:
        """Observe ``rb``'s inputs (matched to features by name) and act on its step output."""
        self.features = resolve_features(rb.inputs, None, source=rb.source)
        self.variables = list(rb.inputs)
        self.names = tuple(rb.input_names)
        outs = rb.output_names
        self.output = "step" if "step" in outs or len(outs) != 1 else outs[0]
        if self.output not in outs:
            raise PlantError(
                f"{where}: the rule file has no output 'step' (the vergence step, deg); it has "
                f"{', '.join(outs)}"
            )
        self.bound = True

    def reset(self) -> None:
        self.history = History(1)

    def observe(self, batch: ObservationBatch) -> dict[str, float]:
        """The observations of the current image (before the step is taken)."""
        if self.bound:
            x = feature_matrix(self.features, self.variables, batch, self.history)[0]
            return dict(zip(self.names, map(float, x)))
        out = {}
        for name, f in zip(self.names, self.features):
            v = float(np.asarray(f.func(batch, self.history), dtype=float)[0])
            if v == v:  # NaN: a match feature without a match is left out
                out[name] = min(max(v, -_BIG), _BIG)
        return out

    def take_step(self, actions: Mapping[str, float], batch: ObservationBatch, where: str) -> float:
        """The controller's vergence step (deg) from ``actions``, checked (present, finite),
        then remembered in the history the next image's features read."""
        try:
            step_deg = float(actions[self.output])
        except KeyError:
            raise PlantError(
                f"{where}: no action {self.output!r} (the vergence step, deg); got "
                f"{', '.join(actions) or 'none'}"
            ) from None
        if not math.isfinite(step_deg):
            raise PlantError(f"{where}: the step is {step_deg}")
        self.history.update(batch, np.array([step_deg]))
        return step_deg


def one_batch(cols: Mapping[str, Any], theta_deg: float) -> ObservationBatch:
    """A one-episode batch from scalar measurement columns (missing match fields: NaN)."""
    data = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in cols.items()}
    data["theta_deg"] = np.array([float(theta_deg)])
    return ObservationBatch.from_columns(data, active=np.ones(1, dtype=bool))


def metrics_row(metrics: Mapping[str, Any]) -> dict[str, float]:
    """The first row of :func:`trajectory_metric_arrays`' columns, as floats."""
    return {k: float(np.asarray(v, dtype=float)[0]) for k, v in metrics.items()}
