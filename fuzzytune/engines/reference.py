"""The scikit-fuzzy bridge: a RuleBase as a real ``skfuzzy.control.ControlSystem``.

This is the only fuzzytune module that imports :mod:`skfuzzy`. :func:`to_skfuzzy` builds the
system (Antecedents/Consequents whose terms are our membership functions sampled on
``rb.methods.resolution`` points of each range, rules with and/or/not, rule weights as
scikit-fuzzy ``WeightedTerm`` consequents, the AND/OR methods as the rules' ``and_func`` /
``or_func``, and the aggregation and defuzzifier per Consequent), so scikit-fuzzy's own tools
(``view``, ``ControlSystemSimulation``) work on it. :class:`SkfuzzyEngine` evaluates it with the
same ``evaluate`` signature and input policies as :class:`~fuzzytune.engines.fast.FastEngine`.

Known differences from the MATLAB/fuzzylite semantics of the fast engine (``docs/engine.md``):

* scikit-fuzzy's ``accumulation_method`` only merges rules that share a consequent term; across
  terms it always takes the maximum. For ``max`` aggregation that is the same thing; for
  ``sum``, ``probor`` and ``min`` it is not (up to ~1.7 deg on the paper's system for sum).
* it fuzzifies inputs by linear interpolation of the sampled input terms, and samples outputs,
  so it agrees with the exact engine to O(resolution step) only;
* it implements only ``min`` (clip) implication: ``prod`` raises EngineError here;
* given NaN it returns a plausible number; this bridge refuses NaN/inf before calling it.
"""

from __future__ import annotations

import logging
import warnings
from typing import Any

import numpy as np
import skfuzzy.control as ctrl
from skfuzzy.defuzzify.exceptions import DefuzzifyError

from fuzzytune._typing import FloatArray
from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.inputs import from_matrix
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.mf_kinds import evaluate_term
from fuzzytune.rulebase.model import And, Expr, Is, Not, RuleBase
from fuzzytune.rulebase.norms import norm

__all__ = ["to_skfuzzy", "SkfuzzyEngine"]

logger = logging.getLogger(__name__)


def _probor(a: Any, b: Any) -> Any:
    return a + b - a * b


def _sum(a: Any, b: Any) -> Any:
    return a + b


_AND = {"min": np.fmin, "prod": np.multiply}
_OR = {"max": np.fmax, "probor": _probor}
_ACCUMULATION = {"max": np.fmax, "min": np.fmin, "sum": _sum, "probor": _probor}
_DEFUZZ_OK = ("centroid", "bisector", "mom", "som", "lom")


def _expr(expr: Expr, antecedents: dict[str, ctrl.Antecedent]) -> Any:
    if isinstance(expr, Is):
        return antecedents[expr.variable][expr.term]
    if isinstance(expr, Not):
        return ~_expr(expr.expr, antecedents)
    items = [_expr(item, antecedents) for item in expr.items]
    out = items[0]
    for item in items[1:]:
        out = (out & item) if isinstance(expr, And) else (out | item)
    return out


def to_skfuzzy(
    rb: RuleBase,
    *,
    aggregation: str | None = None,
    defuzzification: str | None = None,
    input_resolution: int | None = None,
) -> ctrl.ControlSystem:
    """Build a scikit-fuzzy ControlSystem from a rule base.

    Parameters
    ----------
    rb : RuleBase
        The rule base; ``rb.methods.resolution`` samples per output universe.
    aggregation, defuzzification : str, optional
        Overrides of ``rb.methods`` (scikit-fuzzy's per-term ``accumulation_method`` and
        ``defuzzify_method``).
    input_resolution : int, optional
        Samples per input universe (default ``rb.methods.resolution``); scikit-fuzzy fuzzifies
        by linear interpolation between them.

    Returns
    -------
    skfuzzy.control.ControlSystem

    Raises
    ------
    EngineError
        For ``prod`` implication, Takagi-Sugeno (constant/linear terms, wtaver/wtsum) and
        singleton outputs, which scikit-fuzzy does not implement (one line each).
    """
    m = rb.methods
    for var in rb.outputs:
        kind = var.output_type
        if kind != "mamdani":
            raise EngineError(
                f"rule base {rb.name!r}, output {var.name!r}: scikit-fuzzy has no "
                f"{'Takagi-Sugeno' if kind == 'sugeno' else 'singleton (COGS)'} outputs"
            )
    if m.implication != "min":
        raise EngineError(
            f"rule base {rb.name!r}: scikit-fuzzy implements only min (clip) implication, "
            f"not {m.implication!r}"
        )
    agg = aggregation or m.aggregation
    if agg not in _ACCUMULATION:
        raise EngineError(f"unknown aggregation {agg!r}; known: {', '.join(sorted(_ACCUMULATION))}")
    n_in = int(input_resolution or m.resolution)
    antecedents: dict[str, ctrl.Antecedent] = {}
    for var in rb.inputs:
        universe = np.linspace(var.range[0], var.range[1], n_in)
        ant = ctrl.Antecedent(universe, var.name)
        for term in var.terms:
            ant[term.name] = evaluate_term(term, universe)
        antecedents[var.name] = ant
    consequents: dict[str, ctrl.Consequent] = {}
    for var in rb.outputs:
        own = rb.methods_for(var.name)  # per-output methods, unless overridden here
        universe = np.linspace(var.range[0], var.range[1], int(own.resolution))
        method = defuzzification or own.defuzzification
        if method not in _DEFUZZ_OK:
            raise EngineError(
                f"output {var.name!r}: scikit-fuzzy has no defuzzification {method!r}"
            )
        con = ctrl.Consequent(universe, var.name, defuzzify_method=method)
        out_agg = aggregation or own.aggregation
        if out_agg not in _ACCUMULATION:
            raise EngineError(
                f"unknown aggregation {out_agg!r}; known: {', '.join(sorted(_ACCUMULATION))}"
            )
        con.accumulation_method = _ACCUMULATION[out_agg]
        for term in var.terms:
            con[term.name] = evaluate_term(term, universe)
        consequents[var.name] = con
    rules = []
    for r, rule in enumerate(rb.rules):
        antecedent = _expr(rule.antecedent, antecedents)
        consequent = [consequents[out][term] % float(rule.weight) for out, term in rule.consequents]
        rules.append(
            ctrl.Rule(
                antecedent,
                consequent,
                label=f"r{r}",
                and_func=_AND.get(m.and_) or norm(m.and_),  # fuzzylite's: spec.norms
                or_func=_OR.get(m.or_) or norm(m.or_),
            )
        )
    return ctrl.ControlSystem(rules)


class SkfuzzyEngine:
    """Evaluate a rule base with scikit-fuzzy, behind the FastEngine ``evaluate`` signature.

    Parameters
    ----------
    rb : RuleBase
        The rule base.
    aggregation, defuzzification : str, optional
        Overrides of ``rb.methods``.
    input_resolution : int, optional
        See :func:`to_skfuzzy`.
    array_mode : bool
        ``False`` (default): one ``compute()`` per point. ``True``: scikit-fuzzy's own array
        input (one ``compute()`` for the batch).

    Notes
    -----
    Inputs go through the same checks as the fast engine (NaN/inf refused, out-of-range
    clipped and counted or refused). A point where scikit-fuzzy produces no output (no rule
    fired, empty set) gets the output's declared default, or raises EngineError.
    """

    def __init__(
        self,
        rb: RuleBase,
        *,
        aggregation: str | None = None,
        defuzzification: str | None = None,
        input_resolution: int | None = None,
        array_mode: bool = False,
    ) -> None:
        self.rb = rb
        self.system = to_skfuzzy(
            rb,
            aggregation=aggregation,
            defuzzification=defuzzification,
            input_resolution=input_resolution,
        )
        self.array_mode = array_mode
        # input parsing and policies are shared with the fast engine
        self._front = FastEngine(rb, aggregation=aggregation, defuzzification=defuzzification)
        self.input_names = rb.input_names
        self.output_names = rb.output_names

    def _default(self, name: str, row: int) -> float:
        default = self.rb.variable(name).default
        if default is None:
            raise EngineError(
                f"output {name!r}: scikit-fuzzy produced no value at row {row} (no rule fired or "
                f"empty set) and no default is declared in rule base {self.rb.name!r}"
            )
        return float(default)

    def evaluate_array(self, x: FloatArray) -> FloatArray:
        """``X (n, k)`` -> ``Y (n, m)`` through scikit-fuzzy."""
        x, _ = self._front._apply_policies(np.asarray(x, dtype=np.float64))
        with warnings.catch_warnings():
            # scikit-fuzzy 0.5.0 calls np.maximum with 3 positional arguments (deprecated)
            warnings.filterwarnings("ignore", category=DeprecationWarning, module="skfuzzy")
            return self._compute(x)

    def _compute(self, x: FloatArray) -> FloatArray:
        n = x.shape[0]
        y = np.empty((n, len(self.output_names)))
        if self.array_mode and n:
            sim = ctrl.ControlSystemSimulation(self.system, cache=False)
            for i, name in enumerate(self.input_names):
                sim.input[name] = x[:, i].copy()
            try:
                sim.compute()
                for o, name in enumerate(self.output_names):
                    y[:, o] = np.asarray(sim.output[name], dtype=np.float64).reshape(n)
                return y
            except (KeyError, ValueError, DefuzzifyError) as err:  # empty set at some point
                logger.debug("scikit-fuzzy array compute failed (%s); falling back per point", err)
        sim = ctrl.ControlSystemSimulation(self.system, cache=False)
        for row in range(n):
            for i, name in enumerate(self.input_names):
                sim.input[name] = float(x[row, i])
            sim.compute()
            for o, name in enumerate(self.output_names):
                value = sim.output.get(name)
                y[row, o] = self._default(name, row) if value is None else float(value)
        return y

    def evaluate(self, inputs: object, *, explain: bool = False) -> Any:
        """Same inputs and outputs as :meth:`FastEngine.evaluate` (``explain`` not supported).

        Raises
        ------
        EngineError
            Bad input (as the fast engine), ``explain=True``, or no value and no default.
        """
        if explain:
            raise EngineError("SkfuzzyEngine does not explain; use FastEngine(..., explain=True)")
        x, form, index = self._front._to_matrix(inputs)
        return from_matrix(self.evaluate_array(x), self.output_names, form, index)
