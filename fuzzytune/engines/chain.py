"""Chained rule bases: rules that test outputs, evaluated stage by stage.

A rule of stage ``s > 0`` (:attr:`fuzzytune.rulebase.model.Rule.stage`) may test an output:
``out is t`` is the **degree** of term ``t`` in ``out``'s fuzzy output so far, i.e. the
firing strengths (times weights) of the rules of stages ``< s`` concluding ``out is t``,
merged by ``out``'s aggregation (``max`` or ``probor``; 0 when no such rule fired). This is
fuzzylite's meaning of an output variable in an antecedent (``Aggregated.activation_degree``
of the term: its activation degree, not the defuzzified value), with fuzzylite's rule order
cut into stages: fuzzylite activates the rules of a block in order, so a rule sees exactly
the rules before it, and the importers put a rule into a new stage where it tests an output
that a rule of the current stage concludes (``docs/interchange.md``). Every output is then
aggregated and defuzzified from all rules, whatever their stage, as usual.

:class:`ChainEngine` composes the ordinary :class:`~fuzzytune.engines.fast.FastEngine`: the
rule base is rewritten with one extra input per tested ``(output, term, stage)`` whose one
term is the identity on ``[0, 1]`` (``tri 0 1 2``: ``mu(d) = d`` exactly), the stages fill
those inputs in order from the engine's own firing strengths, and one last evaluation gives
the outputs (and the explanation) of the original rules. Each stage costs one firing pass.
:func:`fuzzytune.engines.engine_for` picks it for a chained rule base (and
:class:`~fuzzytune.engines.stateful.StatefulEngine` composes it when outputs also hold their
value or formulas read outputs).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.inputs import InputPolicies, as_array, to_matrix
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.model import And, Expr, Is, Not, Or, RuleBase, Term, Variable

__all__ = ["ChainEngine", "flatten"]

#: the one term of a degree input: ``mu(d) = (d - 0) / (1 - 0) = d`` exactly on [0, 1]
_IDENTITY = Term("degree", "tri", {"a": 0.0, "b": 1.0, "c": 2.0})


def _replace_atoms(expr: Expr, swap: dict[str, str], names: dict[tuple[str, str], str]) -> Expr:
    if isinstance(expr, Is):
        if expr.variable in swap:
            return Is(names[(expr.variable, expr.term)], _IDENTITY.name)
        return expr
    if isinstance(expr, Not):
        return Not(_replace_atoms(expr.expr, swap, names))
    items = tuple(_replace_atoms(e, swap, names) for e in expr.items)
    return And(items) if isinstance(expr, And) else Or(items)


def flatten(rb: RuleBase) -> tuple[RuleBase, list[tuple[str, str, int, str]]]:
    """The rule base without output atoms, and its degree inputs.

    Returns the rewritten rule base (the inputs of ``rb``, then one degree input per tested
    ``(output, term, stage)``; the same outputs, rules in the same order, every stage 0)
    and the degree inputs as ``(output, term, stage, input name)`` in that input order.
    """
    outputs = {v.name for v in rb.outputs}
    taken = {v.name for v in rb.inputs + rb.outputs}
    degrees: list[tuple[str, str, int, str]] = []
    index: dict[tuple[str, str, int], str] = {}
    rules = []
    for rule in rb.rules:
        names: dict[tuple[str, str], str] = {}
        stack: list[Expr] = [rule.antecedent]
        while stack:
            e = stack.pop()
            if isinstance(e, Is):
                if e.variable in outputs:
                    key = (e.variable, e.term, rule.stage)
                    if key not in index:
                        name = f"{e.variable}__{e.term}__stage{rule.stage}"
                        while name in taken:
                            name += "_"
                        taken.add(name)
                        index[key] = name
                        degrees.append((*key, name))
                    names[(e.variable, e.term)] = index[key]
            elif isinstance(e, Not):
                stack.append(e.expr)
            else:
                stack.extend(e.items)
        antecedent = _replace_atoms(rule.antecedent, dict.fromkeys(outputs, ""), names)
        rules.append(dataclasses.replace(rule, antecedent=antecedent, stage=0))  # hedges kept
    extra = tuple(Variable(name, (0.0, 1.0), terms=(_IDENTITY,)) for *_, name in degrees)
    return rb.replace(inputs=rb.inputs + extra, rules=tuple(rules)), degrees


class ChainEngine:
    """Evaluate a chained rule base (rules of stage > 0 may test outputs); see module doc.

    Parameters
    ----------
    rb : RuleBase
        A rule base that passed :func:`fuzzytune.rulebase.validate.check` (tested outputs
        aggregate by ``max``/``probor``; no output is tested and concluded in one stage).
    **options
        Passed to :class:`~fuzzytune.engines.fast.FastEngine` (``compiled``, ``max_error``...).

    Examples
    --------
    >>> from fuzzytune.rulebase.model import Is, Rule, RuleBase, Term, Variable
    >>> lo = Term("lo", "tri", {"a": 0, "b": 0, "c": 1})
    >>> hi = Term("hi", "tri", {"a": 0, "b": 1, "c": 1})
    >>> x, y, z = (Variable(n, (0.0, 1.0), terms=(lo, hi)) for n in "xyz")
    >>> rb = RuleBase("chain", (x,), (y, z), (Rule(Is("x", "hi"), (("y", "hi"),)),
    ...     Rule(Is("y", "hi"), (("z", "lo"),), stage=1)))
    >>> round(ChainEngine(rb).evaluate({"x": 1.0})["z"], 6)
    0.333333
    """

    def __init__(self, rb: RuleBase, **options: Any) -> None:
        self.rb = rb
        self.input_names = rb.input_names
        self.output_names = rb.output_names
        flat, degrees = flatten(rb)
        self.flat = flat
        self.engine = FastEngine(flat, **options)
        self._policies = InputPolicies(
            rb.input_names,
            np.array([float(v.range[0]) for v in rb.inputs]),
            np.array([float(v.range[1]) for v in rb.inputs]),
            rb.methods.out_of_range == "error",
        )
        self._stages = sorted({r.stage for r in rb.rules})
        self._clipped: dict[str, int] = {}
        # per stage: the degree columns it reads, as (column, output, term)
        k = len(rb.inputs)
        self._reads: dict[int, list[tuple[int, str, str]]] = {}
        for j, (out, term, stage, _) in enumerate(degrees):
            self._reads.setdefault(stage, []).append((k + j, out, term))
        self._concludes: dict[int, list[tuple[int, str, str]]] = {}
        for r, rule in enumerate(rb.rules):
            for out, term in rule.consequents:
                self._concludes.setdefault(rule.stage, []).append((r, out, term))
        # an engine-wide aggregation override (``aggregation=``) merges the degrees too
        override = options.get("aggregation")
        self.aggregations = {
            v.name: override or rb.methods_for(v.name).aggregation for v in rb.outputs
        }
        self._probor = {name: agg == "probor" for name, agg in self.aggregations.items()}
        for out, _, _, _ in degrees:
            if self.aggregations[out] not in ("max", "probor"):
                raise EngineError(
                    f"{rb.name}: output {out!r} is tested by a rule but aggregates by "
                    f"{self.aggregations[out]!r}; a tested output needs max or probor"
                )
        self.degrees = degrees

    @property
    def modes(self) -> dict[str, str]:
        """Each output's mode (:attr:`FastEngine.modes` of the rewritten rule base)."""
        return self.engine.modes

    @property
    def resolutions(self) -> dict[str, int | None]:
        """Samples per ``sampled`` output (:attr:`FastEngine.resolutions`)."""
        return self.engine.resolutions

    @property
    def stats(self) -> Any:
        """The counters (:class:`~fuzzytune.engines.fast.EngineStats`): points evaluated,
        inputs clipped (the original inputs; the degrees never clip), defaults returned."""
        return self.engine.stats

    def _where(self) -> str:
        return f"rule base {self.rb.name!r}"

    def degree_inputs(self, x: FloatArray) -> FloatArray:
        """The rewritten rule base's inputs at checked points ``x (n, k)``: ``x``, then each
        tested ``(output, term, stage)``'s degree, filled stage by stage."""
        x, clipped = self._policies.apply(x, self._where())
        self._clipped = {name: int(c) for name, c in zip(self.input_names, clipped)}
        counts = self.engine.stats.clipped
        for name, c in self._clipped.items():
            counts[name] = counts.get(name, 0) + c
        n, k = x.shape
        full = np.zeros((n, len(self.flat.inputs)))
        full[:, :k] = x
        acc: dict[tuple[str, str], FloatArray] = {}
        for stage in self._stages:
            for col, out, term in self._reads.get(stage, ()):
                full[:, col] = acc.get((out, term), 0.0)
            firing = self.engine.firing(full)
            for r, out, term in self._concludes.get(stage, ()):
                f = firing[:, r]
                old = acc.get((out, term))
                if old is None:
                    acc[(out, term)] = f.copy()
                elif self._probor[out]:
                    acc[(out, term)] = old + f - old * f
                else:
                    acc[(out, term)] = np.maximum(old, f)
        return full

    def firing(self, x: FloatArray) -> FloatArray:
        """Firing strengths ``(n, n_rules)`` of the original rules (in their order) at ``X (n,
        k)``, the degrees filled stage by stage (as :meth:`FastEngine.firing`)."""
        k = len(self.input_names)
        x = as_array(x, self.input_names, f"firing needs a numeric array of shape (n, {k})")
        return self.engine.firing(self.degree_inputs(x))

    def evaluate_array(self, x: FloatArray) -> FloatArray:
        """``X (n, k)`` in ``rb.input_names`` order -> ``Y (n, m)`` (as FastEngine's)."""
        k = len(self.input_names)
        x = as_array(x, self.input_names, f"evaluate_array needs a numeric array of shape (n, {k})")
        return self.engine.evaluate_array(self.degree_inputs(x))

    def evaluate(self, inputs: object, *, explain: bool = False) -> Any:
        """As :meth:`FastEngine.evaluate` (mapping, array or DataFrame in; same forms out);
        the explanation is the rewritten rule base's (the same rules, in the same order)."""
        x, form, index = to_matrix(inputs, self.input_names, self._where())
        full = self.degree_inputs(x)
        got = self.engine.evaluate(full, explain=explain)
        result, explanation = got if explain else (got, None)
        if explanation is not None:  # the original inputs' clipping (the degrees never clip)
            explanation.clipped = dict(self._clipped)
        if form == "scalar":
            result = {name: float(v[0]) for name, v in result.items()}
        elif form == "frame":
            import pandas as pd

            result = pd.DataFrame(result, index=index, columns=list(self.output_names))
        return (result, explanation) if explain else result
