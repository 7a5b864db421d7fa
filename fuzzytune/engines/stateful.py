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
earlier outputs passed to the formulas, and the fill of empty rows are this module's. A
chained rule base (rules in stages) composes: its degree inputs are filled by
:meth:`ChainEngine.degree_inputs <fuzzytune.engines.chain.ChainEngine.degree_inputs>` (a held
value never changes a degree: a degree is the fuzzy output's term activation, not the
defuzzified value), then the outputs are defuzzified here from the rewritten rule base.

Which engine a rule base needs is :func:`fuzzytune.engines.engine_for`'s choice.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.chain import ChainEngine
from fuzzytune.engines.fast import FastEngine, explain_firing
from fuzzytune.engines.inputs import as_array, from_matrix, to_matrix
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.mf_kinds import formula_variables
from fuzzytune.rulebase.model import RuleBase

__all__ = ["StatefulEngine", "needs_state", "holds", "hold_fill", "hold_update"]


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


def holds(rb: RuleBase) -> bool:
    """Whether an output of ``rb`` keeps its previous value (its result depends on history)."""
    return any(v.hold_previous for v in rb.outputs)


def hold_update(previous: FloatArray, y: FloatArray) -> FloatArray:
    """The next previous values of :meth:`StatefulEngine.evaluate_parallel`: ``y`` where it is
    finite (fuzzylite keeps the last finite value), else ``previous``; both ``(n, m)``."""
    return np.where(np.isfinite(y), y, previous)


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


#: ``fill(o, value, empty) -> (value, still empty)``: how an output's empty rows are held
_Fill = Callable[[int, FloatArray, np.ndarray], tuple[FloatArray, np.ndarray]]


class StatefulEngine:
    """Evaluate a rule base whose outputs hold their previous value or read other outputs.

    Parameters
    ----------
    rb : RuleBase
        The rule base (chained rule bases too: see the module doc).
    **options
        Passed to :class:`~fuzzytune.engines.fast.FastEngine` (through
        :class:`~fuzzytune.engines.chain.ChainEngine` for a chained rule base).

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
        self.rb = rb
        #: the chained layer (degree inputs filled stage by stage), or None
        self.chain: ChainEngine | None = ChainEngine(rb, **options) if rb.chained else None
        #: the engine of the firing strengths and defuzzifications (of the rewritten rule
        #: base when chained)
        self.engine: FastEngine = (
            self.chain.engine if self.chain is not None else FastEngine(rb, **options)
        )
        self.input_names = rb.input_names
        self.output_names = rb.output_names
        self._hold = [v.hold_previous for v in rb.outputs]
        #: whether some output keeps its previous value (results depend on the row order)
        self.holds = any(self._hold)
        self._defaults = [v.default for v in rb.outputs]
        #: the live path's previous value of each output (nan: none yet)
        self.previous: dict[str, float] = dict.fromkeys(rb.output_names, math.nan)

    @property
    def modes(self) -> dict[str, str]:
        """Each output's mode (:attr:`FastEngine.modes`)."""
        return self.engine.modes

    @property
    def resolutions(self) -> dict[str, int | None]:
        """Samples per ``sampled`` output (:attr:`FastEngine.resolutions`)."""
        return self.engine.resolutions

    @property
    def stats(self) -> Any:
        """The counters (:class:`~fuzzytune.engines.fast.EngineStats`) of the engine below:
        points, clipped inputs, defaults returned (a held value is not a default)."""
        return self.engine.stats

    def reset(self) -> None:
        """Forget the previous values (the live path starts afresh)."""
        self.previous = dict.fromkeys(self.output_names, math.nan)

    def _checked(self, x: FloatArray) -> tuple[FloatArray, dict[str, int]]:
        """The engine's input policies (and a chained rule base's degree inputs)."""
        if self.chain is not None:
            full = self.chain.degree_inputs(x)  # counts the clipped inputs itself
            return full, dict(self.chain._clipped)
        x, clipped = self.engine._apply_policies(x)
        counts = {name: int(c) for name, c in zip(self.input_names, clipped)}
        stats = self.engine.stats.clipped
        for name, c in counts.items():
            stats[name] = stats.get(name, 0) + c
        return x, counts

    def _evaluate(
        self, x: FloatArray, fill: _Fill, gaps: bool = False
    ) -> tuple[FloatArray, np.ndarray, FloatArray, FloatArray, dict[str, int]]:
        """``(Y, defaulted, firing, checked inputs, clipped)``; ``fill`` holds empty rows;
        ``gaps``: a held output with nothing held and no default is nan there."""
        engine = self.engine
        x, clipped = self._checked(x)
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
                value, empty = fill(o, value, empty)
            if empty.any():
                default = self._defaults[o]
                if default is None and gaps and self._hold[o]:
                    default = math.nan
                if default is None:
                    row = int(np.flatnonzero(empty)[0])
                    raise EngineError(
                        f"output {out.name!r}: no rule fired at row {row} and nothing is held "
                        f"or declared in rule base {self.rb.name!r} "
                        f"(set outputs.{out.name}.default)"
                    )
                value = np.where(empty, float(default), value)
                defaulted[:, o] = empty
                engine.stats.defaulted[out.name] = engine.stats.defaulted.get(out.name, 0) + int(
                    empty.sum()
                )
            y[:, o] = value
            values[out.name] = value
        engine.stats.points += n
        return y, defaulted, firing, x, clipped

    def evaluate_rows(
        self, x: FloatArray, previous: Mapping[str, float] | None = None
    ) -> tuple[FloatArray, np.ndarray]:
        """Rows in order (time steps) -> ``(Y (n, m), defaulted (n, m))``.

        ``previous``: each output's value before the first row (default: none). ``defaulted``
        marks the rows that took an output's declared default (no rule fired, nothing held).
        """
        names = self.output_names

        def fill(o: int, value: FloatArray, empty: np.ndarray) -> tuple[FloatArray, np.ndarray]:
            start = math.nan if previous is None else float(previous.get(names[o], math.nan))
            return hold_fill(value, empty, start)

        y, defaulted, *_ = self._evaluate(x, fill)
        return y, defaulted

    def evaluate_parallel(
        self, x: FloatArray, previous: FloatArray | None = None, *, gaps: bool = False
    ) -> tuple[FloatArray, np.ndarray]:
        """Rows are ``n`` independent episodes at one time step -> ``(Y, defaulted)``.

        ``previous (n, m)``: each episode's previous value of each output (nan: none yet;
        default: none for all). The caller keeps it: ``previous = hold_update(previous, Y)``
        after each step (see :class:`fuzzytune.control.fuzzy.FuzzyController`). ``gaps``: a
        held output with nothing held and no default is nan there (fuzzylite's value) instead
        of an :class:`~fuzzytune.errors.EngineError` (the control surfaces' choice).
        """

        def fill(o: int, value: FloatArray, empty: np.ndarray) -> tuple[FloatArray, np.ndarray]:
            if previous is None:
                return value, empty
            before = previous[:, o]
            held = empty & np.isfinite(before)
            return np.where(held, before, value), empty & ~held

        k = len(self.input_names)
        arr = as_array(x, self.input_names, f"evaluate_parallel needs an array of shape (n, {k})")
        if previous is not None and previous.shape != (arr.shape[0], len(self.output_names)):
            raise EngineError(
                f"evaluate_parallel: previous has shape {previous.shape}, expected "
                f"({arr.shape[0]}, {len(self.output_names)}) (rows x outputs)"
            )
        y, defaulted, *_ = self._evaluate(arr, fill, gaps)
        return y, defaulted

    def evaluate_array(self, x: FloatArray) -> FloatArray:
        """``X (n, k)`` in ``rb.input_names`` order -> ``Y (n, m)``: the rows are time steps
        from no previous value (the engine's live state is neither read nor changed)."""
        k = len(self.input_names)
        arr = as_array(
            x, self.input_names, f"evaluate_array needs a numeric array of shape (n, {k})"
        )
        return self.evaluate_rows(arr)[0]

    def firing(self, x: FloatArray) -> FloatArray:
        """Firing strengths ``(n, n_rules)`` at checked points (chained: stage by stage)."""
        return self.engine.firing(self._checked(as_array(x, self.input_names, "firing"))[0])

    def evaluate(self, inputs: object, *, explain: bool = False) -> Any:
        """As :meth:`FastEngine.evaluate` (a mapping, an array or a DataFrame; the same
        forms out; ``explain``: also an :class:`~fuzzytune.engines.fast.Explanation`), rows
        in order as time steps from no previous value."""
        x, form, index = to_matrix(inputs, self.input_names, f"rule base {self.rb.name!r}")
        names = self.output_names

        def fill(o: int, value: FloatArray, empty: np.ndarray) -> tuple[FloatArray, np.ndarray]:
            return hold_fill(value, empty)

        y, defaulted, firing, _full, clipped = self._evaluate(x, fill)
        result = from_matrix(y, names, form, index)
        if not explain:
            return result
        explanation = explain_firing(
            self.engine._outputs,
            self.engine.rule_labels,
            firing,
            {name: defaulted[:, o] for o, name in enumerate(names)},
            dict(clipped),
        )
        return result, explanation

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
