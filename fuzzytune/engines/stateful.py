"""Outputs with a state or reading other outputs: a thin layer over :class:`FastEngine`.

Two things fuzzylite files say that a point-by-point engine cannot (``docs/rulefile.md``):

* ``hold_previous = true`` on an output (fuzzylite's ``lock-previous``, FCL's ``| NC``):
  where no rule of that output fires, its value is the previous one instead of the default.
  fuzzylite 6's ``OutputVariable::defuzzify``: the previous value is the last FINITE value
  the output took (a default counts, a nan or inf does not); with none yet, the default (no
  default: an :class:`~fuzzytune.errors.EngineError`, as for any output). Here the rows of a
  batch are time steps, in row order: a forward fill. :meth:`StatefulEngine.evaluate_array`
  starts every batch with no previous value (a pure function of the batch);
  :meth:`StatefulEngine.step` and :meth:`StatefulEngine.step_all` are the live path, whose
  previous values are the engine's state (:meth:`StatefulEngine.reset` clears them).
* Takagi-Sugeno ``formula`` terms that read outputs declared before their own (fuzzylite's
  ``Function`` reads the engine's variables; it defuzzifies the outputs in order): the outputs
  are then evaluated in declaration order, each formula seeing the earlier outputs' final
  values (after their defaults and held values).

Nothing here touches the compiled kernels: the firing strengths and every output's
defuzzification are :class:`~fuzzytune.engines.fast.FastEngine`'s own; only the order, the
earlier outputs passed to the formulas, and the fill of empty rows are this module's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.chain import ChainEngine, engine_for
from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.inputs import as_array, to_matrix
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.mf_kinds import formula_variables
from fuzzytune.rulebase.model import RuleBase

__all__ = ["StatefulEngine", "engine_for_rulebase", "needs_state", "hold_fill"]


def _reads_outputs(rb: RuleBase) -> bool:
    outs = set(rb.output_names)
    return any(
        t.kind == "formula" and formula_variables(t.formula) & outs
        for v in rb.outputs
        for t in v.terms
    )


def needs_state(rb: RuleBase) -> bool:
    """Whether ``rb`` needs :class:`StatefulEngine`: an output with ``hold_previous``, or a
    formula term that reads an output."""
    return any(v.hold_previous for v in rb.outputs) or _reads_outputs(rb)


def engine_for_rulebase(rb: RuleBase, **options: Any) -> StatefulEngine | FastEngine | ChainEngine:
    """The engine that evaluates ``rb`` with every meaning it has: :class:`StatefulEngine`
    when :func:`needs_state`, else :func:`fuzzytune.engines.chain.engine_for`."""
    return StatefulEngine(rb, **options) if needs_state(rb) else engine_for(rb, **options)


def hold_fill(
    value: FloatArray, empty: np.ndarray, previous: float = math.nan
) -> tuple[FloatArray, np.ndarray]:
    """fuzzylite's lock-previous over rows in order: ``(filled, still empty)``.

    Where ``empty`` (no rule fired), the value is the last finite value of an earlier row
    (``previous`` before the first row; nan: none); rows with no such value stay empty (the
    caller applies the default, which then is the previous value of the rows after it).

    Examples
    --------
    >>> v, e = hold_fill(np.array([np.nan, 1.0, np.nan, np.nan, 3.0]),
    ...                  np.array([True, False, True, False, True]))
    >>> v.tolist(), e.tolist()
    ([nan, 1.0, 1.0, nan, 1.0], [True, False, False, False, False])
    """
    n = len(value)
    known = ~empty & np.isfinite(value)
    index = np.where(known, np.arange(n), -1)
    last = np.maximum.accumulate(index) if n else index
    out = value.copy()
    fill = empty & (last >= 0)
    out[fill] = value[last[fill]]
    rest = empty & (last < 0)
    if math.isfinite(previous):
        out[rest] = previous
        rest = np.zeros(n, dtype=bool)
    return out, rest


class StatefulEngine:
    """Evaluate a rule base whose outputs hold their previous value or read other outputs.

    Parameters
    ----------
    rb : RuleBase
        The rule base (not chained: a chained rule base with these is refused).
    **options
        Passed to :class:`~fuzzytune.engines.fast.FastEngine`.

    Examples
    --------
    >>> from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable
    >>> x = Variable("x", (0.0, 2.0), terms=(Term("lo", "tri", {"a": 0, "b": 0, "c": 1}),))
    >>> y = Variable("y", (0.0, 9.0), terms=(Term("c", "constant", {"value": 5.0}),),
    ...              default=0.0, hold_previous=True)
    >>> rb = RuleBase("h", (x,), (y,), (Rule(Is("x", "lo"), (("y", "c"),)),),
    ...               methods=Methods(defuzzification="wtaver"))
    >>> StatefulEngine(rb).evaluate_array(np.array([[1.5], [0.5], [1.5]]))[:, 0].tolist()
    [0.0, 5.0, 5.0]
    """

    def __init__(self, rb: RuleBase, **options: Any) -> None:
        if rb.chained:
            raise EngineError(
                f"rule base {rb.name!r}: chained rules (stages) together with hold_previous "
                "outputs or formulas reading outputs are not evaluated yet"
            )
        self.rb = rb
        self.engine = FastEngine(rb, **options)
        self.input_names = rb.input_names
        self.output_names = rb.output_names
        self._hold = [v.hold_previous for v in rb.outputs]
        self._defaults = [v.default for v in rb.outputs]
        #: the live path's previous value of each output (nan: none yet)
        self.previous: dict[str, float] = dict.fromkeys(rb.output_names, math.nan)

    def reset(self) -> None:
        """Forget the previous values (the live path starts afresh)."""
        self.previous = dict.fromkeys(self.output_names, math.nan)

    def evaluate_rows(
        self, x: FloatArray, previous: Mapping[str, float] | None = None
    ) -> tuple[FloatArray, np.ndarray]:
        """Rows in order (time steps) -> ``(Y (n, m), defaulted (n, m))``.

        ``previous``: each output's value before the first row (default: none). ``defaulted``
        marks the rows that took an output's declared default (no rule fired, nothing held).
        """
        engine = self.engine
        x, _clipped = engine._apply_policies(x)  # the engine's NaN / range policies
        n = x.shape[0]
        firing = engine.firing(x)
        y = np.empty((n, len(self.output_names)))
        defaulted = np.zeros((n, len(self.output_names)), dtype=bool)
        values: dict[str, FloatArray] = {}
        for out in engine._outputs:  # FastEngine's outputs, in declaration order
            o = out.index
            if out.weighted is not None and out.weighted.reads_outputs:
                value, empty = out.weighted.defuzzify(out.pair_strengths(firing), x, values)
            else:
                value, empty = out.defuzzify(firing, x)
            if self._hold[o]:
                start = math.nan if previous is None else float(previous.get(out.name, math.nan))
                value, empty = hold_fill(value, empty, start)
            if empty.any():
                default = self._defaults[o]
                if default is None:
                    row = int(np.flatnonzero(empty)[0])
                    raise EngineError(
                        f"output {out.name!r}: no rule fired at row {row} and nothing is held "
                        f"or declared (set outputs.{out.name}.default)"
                    )
                value = np.where(empty, float(default), value)
                defaulted[:, o] = empty
                engine.stats.defaulted[out.name] += int(empty.sum())
            y[:, o] = value
            values[out.name] = value
        engine.stats.points += n
        return y, defaulted

    def evaluate_array(self, x: FloatArray) -> FloatArray:
        """``X (n, k)`` in ``rb.input_names`` order -> ``Y (n, m)``: the rows are time steps
        from no previous value (the engine's live state is neither read nor changed)."""
        k = len(self.input_names)
        arr = as_array(
            x, self.input_names, f"evaluate_array needs a numeric array of shape (n, {k})"
        )
        return self.evaluate_rows(arr)[0]

    def evaluate(self, inputs: object) -> Any:
        """As :meth:`FastEngine.evaluate` (a mapping, an array or a DataFrame), rows in
        order as time steps from no previous value."""
        x, form, index = to_matrix(inputs, self.input_names, f"rule base {self.rb.name!r}")
        y = self.evaluate_rows(x)[0]
        if form == "scalar":
            return {name: float(y[0, o]) for o, name in enumerate(self.output_names)}
        if form == "frame":
            import pandas as pd

            return pd.DataFrame(y, index=index, columns=list(self.output_names))
        return {name: y[:, o] for o, name in enumerate(self.output_names)}

    def step_all(self, **inputs: float) -> dict[str, float]:
        """One live point -> every output; the previous values are the engine's state."""
        x, _form, _index = to_matrix(dict(inputs), self.input_names, f"rule base {self.rb.name!r}")
        if x.shape[0] != 1:
            raise EngineError(f"step_all takes one point (one number per input), got {x.shape[0]}")
        y = self.evaluate_rows(x, self.previous)[0][0]
        for name, v in zip(self.output_names, y.tolist()):
            if math.isfinite(v):  # fuzzylite keeps the last finite value
                self.previous[name] = v
        return dict(zip(self.output_names, y.tolist()))

    def step(self, **inputs: float) -> float:
        """One live point -> the single output (see :meth:`step_all`)."""
        if len(self.output_names) != 1:
            raise EngineError(
                f"step() returns one output but rule base {self.rb.name!r} has "
                f"{len(self.output_names)} ({', '.join(self.output_names)}); use step_all()"
            )
        return self.step_all(**inputs)[self.output_names[0]]
