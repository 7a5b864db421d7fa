"""Input memberships and rule firing strengths, vectorised: X (n, k) -> M (n, T) -> F (n, R).

Semantics (``docs/engine.md``): every input term is evaluated once per point (gauss and
trap/tri terms in vectorised blocks, other kinds through
:func:`~fuzzytune.rulebase.mf_kinds.evaluate_term`); a rule's strength is its antecedent under
the rule base's AND (min | prod | fuzzylite's t-norms) and OR (max | probor | fuzzylite's
s-norms: :mod:`fuzzytune.rulebase.norms`), ``not x = 1 - x``, times the rule's
weight.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.definitions import TRAP_KINDS
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.mf_kinds import MF_KINDS, evaluate_term
from fuzzytune.rulebase.model import And, Expr, Is, Not, Or, RuleBase, Term, Variable
from fuzzytune.rulebase.norms import norm

__all__ = [
    "MembershipBlocks",
    "Antecedents",
    "corners",
    "term_points",
    "inverse_widths",
    "trap_eval",
    "atoms",
]


# --------------------------------------------------------------------------------------
# input membership blocks
# --------------------------------------------------------------------------------------
def trap_eval(
    x: FloatArray,
    a: FloatArray,
    b: FloatArray,
    c: FloatArray,
    d: FloatArray,
    inv_up: FloatArray,
    inv_down: FloatArray,
) -> FloatArray:
    """Trapezoid memberships with ``mf_kinds`` conventions; parameters broadcast against x.

    ``inv_up = 1 / (b - a)`` (0 for a vertical edge), ``inv_down = 1 / (d - c)`` likewise;
    the plateau ``[b, c]`` is closed, as in :mod:`fuzzytune.rulebase.mf_kinds`.
    """
    up = np.where(x >= b, 1.0, (x - a) * inv_up)
    down = np.where(x <= c, 1.0, (d - x) * inv_down)
    return np.clip(np.minimum(up, down), 0.0, 1.0)


def corners(term: Term) -> tuple[float, float, float, float]:
    """``a, b, c, d`` of a trap/tri term (``b == c`` for a triangle)."""
    p = term.params
    if term.kind == "tri":
        return float(p["a"]), float(p["b"]), float(p["b"]), float(p["c"])
    return float(p["a"]), float(p["b"]), float(p["c"]), float(p["d"])


def term_points(term: Term) -> list[tuple[float, float]]:
    """A piecewise-linear term (``PIECEWISE_LINEAR_KINDS``) as its point list: a pwl term's
    points, a trap/tri term's corners ``(a, 0), (b, 1), (c, 1), (d, 0)`` (the first y holds
    to the left of the first point, the last y to the right of the last, as for pwl)."""
    if term.kind == "pwl":
        return [(float(x), float(y)) for x, y in term.points]
    a, b, c, d = corners(term)
    return [(a, 0.0), (b, 1.0), (c, 1.0), (d, 0.0)]


def inverse_widths(
    a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray
) -> tuple[FloatArray, FloatArray]:
    with np.errstate(divide="ignore"):
        inv_up = np.where(b > a, 1.0 / np.where(b > a, b - a, 1.0), 0.0)
        inv_down = np.where(d > c, 1.0 / np.where(d > c, d - c, 1.0), 0.0)
    return inv_up, inv_down


class MembershipBlocks:
    """All input terms of a rule base as a few vectorized blocks: X (n, k) -> M (n, T)."""

    def __init__(self, inputs: tuple[Variable, ...]) -> None:
        gauss: list[tuple[int, Term]] = []
        trap: list[tuple[int, Term]] = []
        other: list[tuple[int, Term]] = []
        for i, var in enumerate(inputs):
            for term in var.terms:
                if term.kind not in MF_KINDS:
                    raise EngineError(
                        f"input {var.name!r}, term {term.name!r}: unknown membership kind "
                        f"{term.kind!r}; known: {', '.join(sorted(MF_KINDS))}"
                    )
                if term.kind == "gauss":
                    gauss.append((i, term))
                elif term.kind in TRAP_KINDS:
                    trap.append((i, term))
                else:
                    other.append((i, term))
        self.column: dict[tuple[str, str], int] = {}
        col = 0
        for i, term in gauss + trap + other:
            self.column[(inputs[i].name, term.name)] = col
            col += 1
        self.n_terms = col
        self._blocks: list[Callable[[FloatArray], FloatArray]] = []
        if gauss:
            gi = np.array([i for i, _ in gauss], dtype=np.intp)
            mean = np.array([float(t.params["mean"]) for _, t in gauss])
            inv_sigma = np.array([1.0 / float(t.params["sigma"]) for _, t in gauss])

            def gauss_block(x: FloatArray) -> FloatArray:
                z = (x[:, gi] - mean) * inv_sigma
                return np.exp(-0.5 * z * z)

            self._blocks.append(gauss_block)
        if trap:
            ti = np.array([i for i, _ in trap], dtype=np.intp)
            a, b, c, d = (np.array(v) for v in zip(*(corners(t) for _, t in trap)))
            inv_up, inv_down = inverse_widths(a, b, c, d)

            def trap_block(x: FloatArray) -> FloatArray:
                return trap_eval(x[:, ti], a, b, c, d, inv_up, inv_down)

            self._blocks.append(trap_block)
        for i, term in other:

            def other_block(x: FloatArray, i: int = i, term: Term = term) -> FloatArray:
                return evaluate_term(term, x[:, i])[:, None]

            self._blocks.append(other_block)

    def __call__(self, x: FloatArray) -> FloatArray:
        if len(self._blocks) == 1:
            return self._blocks[0](x)
        return np.concatenate([blk(x) for blk in self._blocks], axis=1)


# --------------------------------------------------------------------------------------
# rule antecedents
# --------------------------------------------------------------------------------------
def _literal(expr: Expr) -> tuple[Is, bool] | None:
    if isinstance(expr, Is):
        return expr, False
    if isinstance(expr, Not) and isinstance(expr.expr, Is):
        return expr.expr, True
    return None


class Antecedents:
    """Firing strengths of all rules: M (n, T) -> F (n, n_rules).

    Rules that are a literal or a flat conjunction/disjunction of literals (the whole of a
    rule table) are evaluated in groups by one gather and one reduction; other shapes by a
    small recursive evaluator.
    """

    def __init__(self, rb: RuleBase, columns: dict[tuple[str, str], int], n_terms: int) -> None:
        self.and_prod = rb.methods.and_ == "prod"
        self.or_probor = rb.methods.or_ == "probor"
        # fuzzylite's norms (fuzzytune.rulebase.norms), folded left to right;
        # None: min/prod, max/probor
        self.and_norm = None if rb.methods.and_ in ("min", "prod") else norm(rb.methods.and_)
        self.or_norm = None if rb.methods.or_ in ("max", "probor") else norm(rb.methods.or_)
        self.n_terms = n_terms
        self.n_rules = len(rb.rules)
        self.uses_not = False
        groups: dict[tuple[str, int], tuple[list[int], list[list[int]]]] = {}
        self.general: list[tuple[int, Expr]] = []
        for r, rule in enumerate(rb.rules):
            where = rule.label or f"rule {r}"
            for atom in atoms(rule.antecedent):
                if (atom.variable, atom.term) not in columns:
                    raise EngineError(
                        f"{where}: unknown input term {atom.variable}.{atom.term} "
                        f"in rule base {rb.name!r}"
                    )
            flat = self._flatten(rule.antecedent, columns)
            if flat is None or any(r.hedges for r in rb.rules):
                # hedged conclusions: every rule by the recursive evaluator, so that the live
                # path takes the batch firing (the hedges act in Output.pair_strengths)
                self.general.append((r, rule.antecedent))
                continue
            op, lits = flat
            rules, idx = groups.setdefault((op, len(lits)), ([], []))
            rules.append(r)
            idx.append(lits)
        self.groups = [
            (op, np.array(rules, dtype=np.intp), np.array(idx, dtype=np.intp))
            for (op, _), (rules, idx) in groups.items()
        ]
        self._columns = columns
        self.weights = np.array([float(rule.weight) for rule in rb.rules])
        self.unit_weights = bool(np.all(self.weights == 1.0))
        self._single = (
            len(self.groups) == 1
            and not self.general
            and np.array_equal(self.groups[0][1], np.arange(self.n_rules))
        )

    def _flatten(self, expr: Expr, columns: dict[tuple[str, str], int]) -> Any:
        lit = _literal(expr)
        if lit is not None:
            return "and", [self._lit_index(lit, columns)]
        if isinstance(expr, And | Or):
            lits = [_literal(item) for item in expr.items]
            if all(lit is not None for lit in lits):
                op = "and" if isinstance(expr, And) else "or"
                return op, [self._lit_index(lit, columns) for lit in lits]  # type: ignore[arg-type]
        return None

    def _lit_index(self, lit: tuple[Is, bool], columns: dict[tuple[str, str], int]) -> int:
        atom, negated = lit
        col = columns[(atom.variable, atom.term)]
        if negated:
            self.uses_not = True
            return col + self.n_terms
        return col

    def _reduce(self, op: str, v: FloatArray) -> FloatArray:
        """Reduce (n, R, k) literal values over k with the rule base's AND / OR."""
        k = v.shape[2]
        if k == 1:
            return v[:, :, 0]
        other = self.and_norm if op == "and" else self.or_norm
        if other is not None:
            out = v[:, :, 0]
            for j in range(1, k):
                out = other(out, v[:, :, j])
            return out
        if op == "and":
            if self.and_prod:
                return np.prod(v, axis=2)
            if k == 2:
                return np.minimum(v[:, :, 0], v[:, :, 1])
            return np.min(v, axis=2)
        if self.or_probor:
            # a + b - a b folded pairwise, as MATLAB and fuzzylite do: 1 - prod(1 - v) would
            # round strengths below ~1e-16 to 0 (k, the literals per rule, is small)
            out = v[:, :, 0]
            for j in range(1, k):
                out = out + v[:, :, j] - out * v[:, :, j]
            return out
        if k == 2:
            return np.maximum(v[:, :, 0], v[:, :, 1])
        return np.max(v, axis=2)

    def _eval_expr(self, expr: Expr, m: FloatArray) -> FloatArray:
        if isinstance(expr, Is):
            return m[:, self._columns[(expr.variable, expr.term)]]
        if isinstance(expr, Not):
            return 1.0 - self._eval_expr(expr.expr, m)
        values = [self._eval_expr(item, m) for item in expr.items]
        out = values[0]
        for v in values[1:]:
            other = self.and_norm if isinstance(expr, And) else self.or_norm
            if other is not None:
                out = other(out, v)
            elif isinstance(expr, And):
                out = out * v if self.and_prod else np.minimum(out, v)
            else:
                out = out + v - out * v if self.or_probor else np.maximum(out, v)
        return out

    def __call__(self, m: FloatArray) -> FloatArray:
        ext = np.concatenate([m, 1.0 - m], axis=1) if self.uses_not else m
        if self._single:
            op, _, idx = self.groups[0]
            firing = self._reduce(op, ext[:, idx])
        else:
            firing = np.empty((m.shape[0], self.n_rules))
            for op, rules, idx in self.groups:
                firing[:, rules] = self._reduce(op, ext[:, idx])
            for r, expr in self.general:
                firing[:, r] = self._eval_expr(expr, m)
        if not self.unit_weights:
            firing = firing * self.weights
        return firing


def atoms(expr: Expr) -> list[Is]:
    if isinstance(expr, Is):
        return [expr]
    if isinstance(expr, Not):
        return atoms(expr.expr)
    return [a for item in expr.items for a in atoms(item)]
