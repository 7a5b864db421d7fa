"""Vectorized Mamdani engine: N points at once, MATLAB/fuzzylite semantics, exact where it can be.

Semantics (the paper's vocabulary; MATLAB Fuzzy Logic Toolbox and fuzzylite agree on them):

1. every input term's membership is evaluated once per point (per term, not per rule);
2. each rule's firing strength: ``and`` min|prod, ``or`` max|probor, ``not`` 1 - x, times the
   rule's weight;
3. each rule's implied output set: its consequent term clipped (implication ``min``) or scaled
   (``prod``) by the firing strength;
4. aggregation over ALL rules' implied sets of an output, point by point on the output
   universe: ``max``, ``sum`` (plain, unbounded sum), ``min`` or ``probor``;
5. defuzzification of the aggregated set restricted to the output range: ``centroid``,
   ``bisector``, ``mom``, ``som``, ``lom``.

How the aggregated set is integrated (``docs/engine.md`` has the proofs and measured errors):

* **additive** - ``sum`` + ``centroid``: the moments of a sum are the sums of the moments, so
  each implied set is integrated on its own, in closed form (trap/tri terms with ``min``, any
  kind with ``prod``, whose per-term area and moment are computed once). Exact to round-off.
* **exact** - ``max``/``min``/``sum`` with trap/tri output terms: the aggregated set is
  piecewise linear. By default the compiled kernel (:mod:`fuzzytune.engines._kernels`,
  numba) groups the rules per consequent term, sorts their strengths once per point and
  sweeps the clip points ``a + h (b - a)``, ``d - h (d - c)`` in order, so each term's share
  is linear between them; ``sum`` adds the shares, ``max``/``min`` take their envelope per
  segment; centroid, bisector and the maxima are then exact to round-off, O(R log R) per
  point. Without numba (``compiled=False``), the numpy code below does the same: its
  breakpoints are the term corners, the clip points and, for max/min, every crossing of two
  implied sets' pieces. Between consecutive breakpoints each implied set is linear: its zone
  (rising, plateau, falling, clipped) is read at the segment's midpoint and its line
  evaluated at the ends (a plateau keeps its exact height; see ``_term_ends``); under max/min
  the set on top/bottom at the midpoint is the segment's, its end taken where it crosses the
  next set in value space (a rounded crossing point never dips a low plateau or spikes above
  the top: ``_Output._one_sided_exact``). ``sum`` needs no crossings: one sorted sweep of
  the breakpoints with slope/intercept changes gives the aggregate in O(S log S)
  (``_Output._sweep``).
* **maxima** - ``probor`` with trap/tri outputs and mom/som/lom: ``1 - probor`` is a product
  of positive linear functions between breakpoints, log-concave, so the maximal part of a
  segment is a piece at either end: exact (kernel, or ``_Output._maxima``).
* **quadrature** - ``probor`` with trap/tri outputs and centroid/bisector: between breakpoints
  the aggregate is a polynomial; Gauss-Legendre per segment (exact up to degree 10, ~1e-9
  relative beyond), the bisector by Newton steps inside a shrinking bracket. Rules are
  grouped per consequent term (kernel, or ``_Output._probor_sweep``): O(R log R) per point.
  Probor with ``prod`` implication stays on the numpy code (static breakpoints, O(R)).
* **sampled** - everything else (gauss, bell, sigmoid... outputs under ``min`` implication
  or a non-centroid defuzzifier, or with ``probor``): the aggregated set is sampled on
  ``rb.methods.resolution`` evenly spaced points of the output range (or on as many as
  ``FastEngine(max_error=...)`` needs: the mode's bound is one sample step) and read as
  piecewise linear between samples (as scikit-fuzzy does).

``engine.modes`` names each output's mode, ``engine.backends`` what runs it (``numba`` or
``numpy``), ``engine.resolutions`` the samples of a sampled output.

Definitions that need one (``MAX_RTOL`` below):

* "maximal" means ``mu >= (1 - MAX_RTOL) * max(mu)`` (``MAX_RTOL = 1e-12``, above round-off),
  inside segments too (a nearly flat maximum); ``som``/``lom`` are the smallest/largest
  maximal abscissa; ``mom`` is the mean of the maximal set weighted by length (the limit of
  MATLAB's and scikit-fuzzy's mean of maximal samples), where a maximal interval shorter than
  ``TIE_XTOL`` of the range counts as a point; when no interval has length (isolated peaks,
  ties included), ``mom = (som + lom) / 2``.
* ``bisector``: the abscissa splitting the area in two halves; when a zero-membership gap makes
  a whole interval qualify, its midpoint.
* an **empty aggregate** (zero area, or zero maximum) has no defuzzified value: the output's
  declared ``default`` is returned and counted, or :class:`~fuzzytune.errors.EngineError` is
  raised when none is declared. Under ``min`` aggregation the aggregate is the minimum over
  ALL rules of that output, so it is empty as soon as one rule has zero strength or two
  consequent terms do not overlap.

Shapes:

=================  ============  =================================================
name               shape         meaning
=================  ============  =================================================
``X``              (n, k)        inputs in ``rb.input_names`` order, float64
``Y``              (n, m)        outputs in ``rb.output_names`` order, float64
``firing``         (n, n_rules)  firing strengths times weights, in [0, 1]
``universe[o]``    (r,)          ``r = rb.methods.resolution`` output samples
``aggregate[o]``   (n, r)        the aggregated set of output ``o`` on that universe
=================  ============  =================================================
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.errors import EngineError
from fuzzytune.spec.mf_kinds import MF_KINDS, evaluate_mf
from fuzzytune.spec.model import (
    AGGREGATION_METHODS,
    AND_METHODS,
    DEFUZZIFICATION_METHODS,
    IMPLICATION_METHODS,
    OR_METHODS,
    OUT_OF_RANGE_POLICIES,
    And,
    Expr,
    Is,
    Not,
    Or,
    RuleBase,
    Term,
    Variable,
)

__all__ = [
    "FastEngine",
    "Explanation",
    "evaluate",
    "cached_engine",
    "folded_default_warnings",
    "DefaultWarningCounter",
    "MAX_RTOL",
    "TIE_XTOL",
    "PIECEWISE_LINEAR_KINDS",
]

logger = logging.getLogger(__name__)

#: Relative tolerance of "maximal" for mom/som/lom: mu >= (1 - MAX_RTOL) * max(mu).
MAX_RTOL = 1e-12
#: Abscissa tolerance of the maximal set, relative to the output span: a maximal interval
#: shorter than this is a point (for mom), so breakpoints that coincide up to round-off never
#: make a ~1e-15-long "plateau" outweigh an isolated peak.
TIE_XTOL = 1e-9
#: Most samples a sampled output may use when ``max_error`` asks for more than the rule file.
MAX_SAMPLED_RESOLUTION = 2_000_001
#: Output-term kinds integrated exactly (their implied sets are piecewise linear).
PIECEWISE_LINEAR_KINDS = ("trap", "tri")
# Largest temporary array (elements) per chunk of points; keeps memory flat for huge batches.
_CHUNK_ELEMENTS = 1 << 20
# Rows per chunk of the whole pipeline (firing + defuzzification) for large batches.
_CHUNK_ROWS = 4096
# Samples used once per term to integrate a non-piecewise-linear term (prod + sum + centroid).
_QUADRATURE_POINTS = 20001
# Gauss-Legendre rule of the probor quadrature mode, and Newton steps of its bisector.
_GAUSS_NODES = 6
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GAUSS_NODES)
# Most steps of any bisection (each halves a bracket: 1100 steps reach any float64 gap).
_BISECTION_STEPS = 1100


# --------------------------------------------------------------------------------------
# the "declared default" warning, for callers that build many engines
# --------------------------------------------------------------------------------------
class DefaultWarningCounter(logging.Filter):
    """Drops this module's "declared default" records and counts the warnings among them.

    Every engine warns once (then logs at debug level) when it returns an output's declared
    default; a sweep or a tuner builds thousands of engines and reports the count instead.
    """

    def __init__(self) -> None:
        super().__init__()
        self.warnings = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if "declared default" in record.getMessage():
            self.warnings += record.levelno >= logging.WARNING
            return False
        return True


@contextlib.contextmanager
def folded_default_warnings() -> Iterator[DefaultWarningCounter]:
    """Within the block, the engines' "declared default" warnings are counted, not logged.

    Forked worker processes started inside the block inherit the filter (their counts stay
    in those processes).
    """
    counter = DefaultWarningCounter()
    logger.addFilter(counter)
    try:
        yield counter
    finally:
        logger.removeFilter(counter)


# --------------------------------------------------------------------------------------
# result types
# --------------------------------------------------------------------------------------
@dataclass
class Explanation:
    """What happened inside one ``evaluate(..., explain=True)`` call.

    Attributes
    ----------
    rule_labels : tuple of str
        One label per rule (``rules.table[2][3]``, or ``rule 4`` when the rule has none).
    firing : ndarray, shape (n, n_rules)
        Firing strength of each rule at each point (already multiplied by the rule weight).
    universe : dict of str to ndarray, shape (r,)
        Output samples used to show the aggregated set (``rb.methods.resolution`` points).
    aggregate : dict of str to ndarray, shape (n, r)
        The aggregated output set at those samples.
    no_rule_fired : ndarray of bool, shape (n,)
        Points where every rule has zero strength.
    defaulted : dict of str to ndarray of bool, shape (n,)
        Points where the output's declared default was returned (no rule of that output fired,
        or its aggregate was empty).
    clipped : dict of str to int
        How many values of each input were outside its range and clipped.
    """

    rule_labels: tuple[str, ...]
    firing: FloatArray
    universe: dict[str, FloatArray]
    aggregate: dict[str, FloatArray]
    no_rule_fired: np.ndarray
    defaulted: dict[str, np.ndarray]
    clipped: dict[str, int]

    def fired(self, row: int = 0, *, threshold: float = 0.0) -> list[tuple[str, float]]:
        """Rules with strength above ``threshold`` at ``row``, strongest first."""
        strengths = self.firing[row]
        order = np.argsort(-strengths, kind="stable")
        return [
            (self.rule_labels[i], float(strengths[i])) for i in order if strengths[i] > threshold
        ]


@dataclass
class EngineStats:
    """Counters accumulated over the life of one engine (reset with :meth:`reset`)."""

    points: int = 0
    clipped: dict[str, int] = field(default_factory=dict)
    defaulted: dict[str, int] = field(default_factory=dict)

    def reset(self) -> None:
        """Zero every counter."""
        self.points = 0
        self.clipped = dict.fromkeys(self.clipped, 0)
        self.defaulted = dict.fromkeys(self.defaulted, 0)


def _kernels() -> Any:
    """The compiled kernels' module, imported on first need (numba takes ~0.3 s to import,
    and a sum/centroid engine never needs it)."""
    from fuzzytune.engines import _kernels as module

    return module


# --------------------------------------------------------------------------------------
# input membership blocks
# --------------------------------------------------------------------------------------
def _trap_eval(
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
    the plateau ``[b, c]`` is closed, as in :mod:`fuzzytune.spec.mf_kinds`.
    """
    up = np.where(x >= b, 1.0, (x - a) * inv_up)
    down = np.where(x <= c, 1.0, (d - x) * inv_down)
    return np.clip(np.minimum(up, down), 0.0, 1.0)


def _corners(term: Term) -> tuple[float, float, float, float]:
    p = term.params
    if term.kind == "tri":
        return float(p["a"]), float(p["b"]), float(p["b"]), float(p["c"])
    return float(p["a"]), float(p["b"]), float(p["c"]), float(p["d"])


def _inverse_widths(
    a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray
) -> tuple[FloatArray, FloatArray]:
    with np.errstate(divide="ignore"):
        inv_up = np.where(b > a, 1.0 / np.where(b > a, b - a, 1.0), 0.0)
        inv_down = np.where(d > c, 1.0 / np.where(d > c, d - c, 1.0), 0.0)
    return inv_up, inv_down


class _MembershipBlocks:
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
                elif term.kind in PIECEWISE_LINEAR_KINDS:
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
            a, b, c, d = (np.array(v) for v in zip(*(_corners(t) for _, t in trap)))
            inv_up, inv_down = _inverse_widths(a, b, c, d)

            def trap_block(x: FloatArray) -> FloatArray:
                return _trap_eval(x[:, ti], a, b, c, d, inv_up, inv_down)

            self._blocks.append(trap_block)
        for i, term in other:

            def other_block(x: FloatArray, i: int = i, term: Term = term) -> FloatArray:
                return evaluate_mf(term.kind, term.params, x[:, i])[:, None]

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


class _Antecedents:
    """Firing strengths of all rules: M (n, T) -> F (n, n_rules).

    Rules that are a literal or a flat conjunction/disjunction of literals (the whole of a
    rule table) are evaluated in groups by one gather and one reduction; other shapes by a
    small recursive evaluator.
    """

    def __init__(self, rb: RuleBase, columns: dict[tuple[str, str], int], n_terms: int) -> None:
        self.and_prod = rb.methods.and_ == "prod"
        self.or_probor = rb.methods.or_ == "probor"
        self.n_terms = n_terms
        self.n_rules = len(rb.rules)
        self.uses_not = False
        groups: dict[tuple[str, int], tuple[list[int], list[list[int]]]] = {}
        self._general: list[tuple[int, Expr]] = []
        for r, rule in enumerate(rb.rules):
            where = rule.label or f"rule {r}"
            for atom in _atoms(rule.antecedent):
                if (atom.variable, atom.term) not in columns:
                    raise EngineError(
                        f"{where}: unknown input term {atom.variable}.{atom.term} "
                        f"in rule base {rb.name!r}"
                    )
            flat = self._flatten(rule.antecedent, columns)
            if flat is None:
                self._general.append((r, rule.antecedent))
                continue
            op, lits = flat
            rules, idx = groups.setdefault((op, len(lits)), ([], []))
            rules.append(r)
            idx.append(lits)
        self._groups = [
            (op, np.array(rules, dtype=np.intp), np.array(idx, dtype=np.intp))
            for (op, _), (rules, idx) in groups.items()
        ]
        self._columns = columns
        self.weights = np.array([float(rule.weight) for rule in rb.rules])
        self.unit_weights = bool(np.all(self.weights == 1.0))
        self._single = (
            len(self._groups) == 1
            and not self._general
            and np.array_equal(self._groups[0][1], np.arange(self.n_rules))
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
            if isinstance(expr, And):
                out = out * v if self.and_prod else np.minimum(out, v)
            else:
                out = out + v - out * v if self.or_probor else np.maximum(out, v)
        return out

    def __call__(self, m: FloatArray) -> FloatArray:
        ext = np.concatenate([m, 1.0 - m], axis=1) if self.uses_not else m
        if self._single:
            op, _, idx = self._groups[0]
            firing = self._reduce(op, ext[:, idx])
        else:
            firing = np.empty((m.shape[0], self.n_rules))
            for op, rules, idx in self._groups:
                firing[:, rules] = self._reduce(op, ext[:, idx])
            for r, expr in self._general:
                firing[:, r] = self._eval_expr(expr, m)
        if not self.unit_weights:
            firing = firing * self.weights
        return firing


def _atoms(expr: Expr) -> list[Is]:
    if isinstance(expr, Is):
        return [expr]
    if isinstance(expr, Not):
        return _atoms(expr.expr)
    return [a for item in expr.items for a in _atoms(item)]


# --------------------------------------------------------------------------------------
# defuzzification of piecewise-linear aggregated sets
# --------------------------------------------------------------------------------------
def _segment_solve(
    p0: FloatArray, p1: FloatArray, length: FloatArray, rem: FloatArray
) -> FloatArray:
    """Distance t from a segment's start where the area under the line p0 -> p1 reaches rem."""
    safe = np.where(length > 0, length, 1.0)
    disc = np.maximum(p0 * p0 + 2.0 * (p1 - p0) * rem / safe, 0.0)
    den = p0 + np.sqrt(disc)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(den > 0, 2.0 * rem / np.where(den > 0, den, 1.0), 0.0)
    return np.clip(t, 0.0, np.maximum(length, 0.0))


def _defuzz_segments(
    method: str, u: FloatArray, v: FloatArray, yu: FloatArray, yv: FloatArray
) -> tuple[FloatArray, np.ndarray]:
    """Defuzzify a piecewise-linear set given segment ends.

    Parameters
    ----------
    method : str
        One of ``DEFUZZIFICATION_METHODS``.
    u, v : ndarray, shape (n, G) or (G,)
        Segment starts and ends (sorted, contiguous), in output units.
    yu, yv : ndarray, shape (n, G)
        The set's value just right of ``u`` and just left of ``v``.

    Returns
    -------
    value : ndarray, shape (n,)
        The defuzzified value (NaN where empty).
    empty : ndarray of bool, shape (n,)
        Where the set has no area (centroid, bisector) or no positive maximum (others).
    """
    u = np.broadcast_to(u, yu.shape)
    v = np.broadcast_to(v, yu.shape)
    length = v - u
    n = yu.shape[0]
    rows = np.arange(n)
    if method in ("centroid", "bisector"):
        area = 0.5 * length * (yu + yv)
        total = area.sum(axis=1)
        empty = ~(total > 0)
        if method == "centroid":
            moment = length * (u * (2.0 * yu + yv) + v * (yu + 2.0 * yv)) / 6.0
            with np.errstate(divide="ignore", invalid="ignore"):
                value = moment.sum(axis=1) / total
            return np.where(empty, np.nan, value), empty
        half = 0.5 * total
        cum = np.cumsum(area, axis=1)
        jl = np.argmax(cum >= half[:, None], axis=1)
        rem = half - (cum[rows, jl] - area[rows, jl])
        xl = u[rows, jl] + _segment_solve(yu[rows, jl], yv[rows, jl], length[rows, jl], rem)
        cum_r = np.cumsum(area[:, ::-1], axis=1)
        jr = area.shape[1] - 1 - np.argmax(cum_r >= half[:, None], axis=1)
        rem_r = half - (cum_r[rows, area.shape[1] - 1 - jr] - area[rows, jr])
        xr = v[rows, jr] - _segment_solve(yv[rows, jr], yu[rows, jr], length[rows, jr], rem_r)
        value = 0.5 * (xl + xr)
        return np.where(empty, np.nan, value), empty
    # a zero-length segment has no values of its own (the one-sided limits at its point
    # are its neighbours'), and a sweep leaves a half-updated state on it: not a maximum
    has_length = length > 0
    yu = np.where(has_length, yu, 0.0)
    yv = np.where(has_length, yv, 0.0)
    top = np.maximum(yu.max(axis=1), yv.max(axis=1))
    empty = ~(top > 0)
    thr = (top * (1.0 - MAX_RTOL))[:, None]
    ok, ps, pe = _linear_portions(u, v, yu, yv, thr)
    span = v[:, -1] - u[:, 0]
    value = _maximal_value(method, ok, ps, pe, span)
    return np.where(empty, np.nan, value), empty


def _linear_portions(
    u: FloatArray, v: FloatArray, yu: FloatArray, yv: FloatArray, thr: FloatArray
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """The part ``[ps, pe]`` of each linear segment where the set is ``>= thr`` (maximal).

    A segment is linear from ``yu`` (just right of ``u``) to ``yv`` (just left of ``v``), so
    its maximal part is the whole segment, a piece at one end cut where the line crosses
    ``thr`` (a nearly flat maximum inside a segment, not only at its ends), or nothing.
    """
    length = v - u
    in_u = yu >= thr
    in_v = yv >= thr
    with np.errstate(divide="ignore", invalid="ignore"):
        fu = np.clip((yu - thr) / (yu - yv), 0.0, 1.0)
        fv = np.clip((yv - thr) / (yv - yu), 0.0, 1.0)
    ps = np.where(in_u, u, v - length * np.where(np.isfinite(fv), fv, 0.0))
    pe = np.where(in_v, v, u + length * np.where(np.isfinite(fu), fu, 0.0))
    return in_u | in_v, ps, pe


def _maximal_value(
    method: str, ok: np.ndarray, ps: FloatArray, pe: FloatArray, span: FloatArray
) -> FloatArray:
    """som / lom / mom of a maximal set given as portions ``[ps, pe]`` ordered along x.

    ``ok (n, P)`` marks the portions that exist. Portions that touch (one ends exactly where
    the next starts: the same breakpoint) form one maximal interval; an interval shorter than
    ``TIE_XTOL * span`` counts as a point (breakpoints that coincide up to round-off leave
    ~1e-15-long "plateaus"; the band of a peak is ~1e-12 wide). ``mom`` is the length-weighted
    mean of the intervals that have length, else ``(som + lom) / 2``.
    """
    inf = np.inf
    som = np.where(ok, ps, inf).min(axis=1)
    lom = np.where(ok, pe, -inf).max(axis=1)
    if method == "som":
        return som
    if method == "lom":
        return lom
    n, p = ok.shape
    idx = np.broadcast_to(np.arange(p), (n, p))
    last_ok = np.maximum.accumulate(np.where(ok, idx, -1), axis=1)
    prev = np.concatenate([np.full((n, 1), -1), last_ok[:, :-1]], axis=1)
    prev_end = np.take_along_axis(pe, np.maximum(prev, 0), axis=1)
    joined = ok & (prev >= 0) & (prev_end == ps)
    starts = ok & ~joined
    nxt = np.minimum.accumulate(np.where(ok, idx, p)[:, ::-1], axis=1)[:, ::-1]
    nxt = np.concatenate([nxt[:, 1:], np.full((n, 1), p)], axis=1)
    joined_pad = np.concatenate([joined, np.zeros((n, 1), dtype=bool)], axis=1)
    ends = ok & ~np.take_along_axis(joined_pad, nxt, axis=1)
    length = np.where(ok, pe - ps, 0.0)
    cum = np.cumsum(length, axis=1)
    first = np.maximum.accumulate(np.where(starts, idx, 0), axis=1)
    last = np.minimum.accumulate(np.where(ends, idx, p - 1)[:, ::-1], axis=1)[:, ::-1]
    interval = np.take_along_axis(cum, last, axis=1) - (
        np.take_along_axis(cum, first, axis=1) - np.take_along_axis(length, first, axis=1)
    )
    weight = np.where(ok & (interval >= TIE_XTOL * span[:, None]), length, 0.0)
    total = weight.sum(axis=1)
    with np.errstate(invalid="ignore"):
        mean = (weight * 0.5 * (ps + pe)).sum(axis=1) / np.where(total > 0, total, 1.0)
    return np.where(total > 0, mean, 0.5 * (som + lom))


# --------------------------------------------------------------------------------------
# outputs
# --------------------------------------------------------------------------------------
_REDUCEAT = {"max": np.maximum, "min": np.minimum, "sum": np.add}


def _term_ends(
    u: FloatArray,
    v: FloatArray,
    a: FloatArray,
    b: FloatArray,
    c: FloatArray,
    d: FloatArray,
    inv_up: FloatArray,
    inv_down: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A trap/tri membership just right of ``u``, just left of ``v`` and at the midpoint of
    segments ``[u, v]`` that no corner cuts, and its slope there; parameters broadcast
    against u and v.

    The zone (outside, rising, plateau, falling) is read at the midpoint and its line is
    evaluated at the ends directly, ``(u - a) / (b - a)``: a few ulps of the value. (The
    line extrapolated from two nodes inside the segment carries ~eps |x| slope instead,
    which for a narrow term far from 0 is more than ``MAX_RTOL`` of a peak.) A vertical edge
    belongs to no segment's interior, so its jump is seen from each side correctly.
    """
    m = 0.5 * (u + v)
    rise = (m > a) & (m < b)
    fall = (m > c) & (m < d)
    flat = ((m >= b) & (m <= c)).astype(np.float64)
    # (x - anchor) * slope: (x - a) / (b - a) rising, (d - x) / (d - c) falling, else 0;
    # a segment in a sloped zone lies between its anchor corners, so the line is >= 0
    anchor = np.where(rise, a, d)
    slope = np.where(rise, inv_up, np.where(fall, -inv_down, 0.0))

    def at(x: FloatArray) -> FloatArray:
        return np.minimum((x - anchor) * slope + flat, 1.0)

    mu_u, mu_v = at(u), at(v)
    return mu_u, mu_v, 0.5 * (mu_u + mu_v), slope


def _implied_ends(
    mu_u: FloatArray, mu_v: FloatArray, mu_m: FloatArray, h: FloatArray, prod: bool
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """An implied set's end and midpoint values from its term's (see :func:`_term_ends`).

    Under ``min`` implication the clip points are breakpoints, so on a segment the set is
    either the term's line (below h) or flat at ``min(h, 1)``, decided at the midpoint:
    a plateau's value is then its height exactly, and a line ending at a clip point is
    capped there (its rounded clip point never lifts it above the plateau).
    """
    if prod:
        return mu_u * h, mu_v * h, mu_m * h
    hk = np.minimum(h, 1.0)
    clipped = mu_m >= hk
    return (
        np.where(clipped, hk, np.minimum(mu_u, hk)),
        np.where(clipped, hk, np.minimum(mu_v, hk)),
        np.minimum(mu_m, hk),
    )


def _probor(v: FloatArray) -> FloatArray:
    """Probabilistic OR over the last axis, ``1 - prod(1 - v)``, accurate for tiny values.

    Written ``-expm1(sum(log1p(-v)))``: the plain form loses every value below ~1e-16
    (``1 - (1 - 1e-20) == 0``), so a rule firing at 1e-20 would leave an "empty" aggregate
    where MATLAB's and fuzzylite's pairwise ``a + b - a b`` keep it. Relative error a few
    ulps everywhere; ``v == 1`` gives 1.
    """
    with np.errstate(divide="ignore"):
        return -np.expm1(np.log1p(-v).sum(axis=-1))


def _level_set_pieces(
    a: float, b: float, c: float, d: float, lo: float, hi: float
) -> list[tuple[float, ...]]:
    """Pieces in s in [0, 1] on which the clamped level set [L(s), R(s)] of trap(a, b, c, d)
    is linear: ``L = clip(a + s (b - a), lo, hi)``, ``R = clip(d - s (d - c), lo, hi)``.

    Returns ``[(s0, A(s0), M(s0), l0, l1, r0, r1), ...]`` (``L = l0 + l1 s`` on the piece) and a
    last entry ``(1, A(1), M(1))``; ``A``/``M`` are the area/moment of ``min(s, trap)``.
    """
    wl, wr = b - a, d - c
    cuts = {0.0, 1.0}
    for w, start, sign in ((wl, a, 1.0), (wr, d, -1.0)):
        if w > 0:
            for bound in (lo, hi):
                s = (bound - start) / (sign * w)
                if 0.0 < s < 1.0:
                    cuts.add(s)
    edges = sorted(cuts)

    def line(start: float, w: float, sign: float, s0: float, s1: float) -> tuple[float, float]:
        mid = 0.5 * (s0 + s1)
        raw = start + sign * w * mid
        if raw <= lo:
            return lo, 0.0
        if raw >= hi:
            return hi, 0.0
        return start, sign * w

    pieces: list[tuple[float, ...]] = []
    area = moment = 0.0
    for s0, s1 in zip(edges[:-1], edges[1:]):
        l0, l1 = line(a, wl, 1.0, s0, s1)
        r0, r1 = line(d, wr, -1.0, s0, s1)
        pieces.append((s0, area, moment, l0, l1, r0, r1))
        e0, e1 = r0 - l0, r1 - l1
        area += e0 * (s1 - s0) + 0.5 * e1 * (s1 * s1 - s0 * s0)
        q0 = 0.5 * (r0 * r0 - l0 * l0)
        q1 = r0 * r1 - l0 * l1
        q2 = 0.5 * (r1 * r1 - l1 * l1)
        moment += q0 * (s1 - s0) + 0.5 * q1 * (s1 * s1 - s0 * s0) + q2 * (s1**3 - s0**3) / 3.0
    pieces.append((1.0, area, moment))
    return pieces


# Per segment and term of a grouped probor sweep (``_Output._probor_sweep``), each (.., T):
# log C, K, saturated rules, and (for the maxima) the bracket [mu_lo, mu_hi] of the term's
# membership.
_ProborState = tuple[FloatArray, ...]


class _Output:
    """Everything precomputed for one output variable."""

    def __init__(
        self,
        rb: RuleBase,
        var: Variable,
        index: int,
        aggregation: str,
        defuzzification: str,
        compiled: bool = True,
        threads: int = 1,
        max_error: float | None = None,
    ) -> None:
        self.name = var.name
        self.threads = threads
        self.index = index
        self.lo, self.hi = float(var.range[0]), float(var.range[1])
        self.default = None if var.default is None else float(var.default)
        self.aggregation = aggregation
        self.defuzzification = defuzzification
        self.prod = rb.methods.implication == "prod"
        self.resolution = int(rb.methods.resolution)
        self.terms = var.terms
        term_index = {t.name: j for j, t in enumerate(var.terms)}
        pair_rule: list[int] = []
        pair_term: list[int] = []
        for r, rule in enumerate(rb.rules):
            for out, term in rule.consequents:
                if out != var.name:
                    continue
                if term not in term_index:
                    raise EngineError(
                        f"{rule.label or f'rule {r}'}: output {var.name!r} has no term "
                        f"{term!r}; terms: {', '.join(var.term_names)}"
                    )
                pair_rule.append(r)
                pair_term.append(term_index[term])
        for t in var.terms:
            if t.kind not in MF_KINDS:
                raise EngineError(
                    f"output {var.name!r}, term {t.name!r}: unknown membership kind "
                    f"{t.kind!r}; known: {', '.join(sorted(MF_KINDS))}"
                )
        self.pair_rule = np.array(pair_rule, dtype=np.intp)
        self.pair_term = np.array(pair_term, dtype=np.intp)
        self.n_pairs = len(pair_rule)
        self._identity_pairs = pair_rule == list(range(len(rb.rules)))
        used = sorted(set(pair_term))
        self.piecewise_linear = all(var.terms[j].kind in PIECEWISE_LINEAR_KINDS for j in used)
        # merged sets: max_r min(h_r, mu) = min(max_r h_r, mu), and likewise for min, and
        # sum_r h_r mu = (sum_r h_r) mu; so those aggregate per term, not per rule.
        self.merge = aggregation in ("max", "min") or (aggregation == "sum" and self.prod)
        if self.merge and self.n_pairs:
            order = np.argsort(self.pair_term, kind="stable")
            self._order = order
            sorted_terms = self.pair_term[order]
            self._starts = np.flatnonzero(np.r_[True, sorted_terms[1:] != sorted_terms[:-1]])
            self.set_term = sorted_terms[self._starts]
        else:
            self.set_term = self.pair_term
        self.n_sets = len(self.set_term)
        if self.n_pairs == 0:
            self.mode = "none"
        elif (
            aggregation == "sum"
            and defuzzification == "centroid"
            and (self.prod or self.piecewise_linear)
        ):
            self.mode = "additive"
        elif self.piecewise_linear and aggregation in ("max", "min", "sum"):
            self.mode = "exact"
        elif self.piecewise_linear and defuzzification in ("mom", "som", "lom"):
            self.mode = "maxima"  # probor: maxima sit on breakpoints (see _maxima)
        elif self.piecewise_linear:
            self.mode = "quadrature"  # probor centroid/bisector (see _quadrature)
        else:
            self.mode = "sampled"
            if max_error is not None:
                # the sampled mode's stated bound is one sample step (docs/engine.md): the
                # resolution follows from the requested error
                span = self.hi - self.lo
                needed = math.ceil(span / max_error) + 1
                if needed > MAX_SAMPLED_RESOLUTION:
                    kinds = ", ".join(sorted({t.kind for t in var.terms}))
                    raise EngineError(
                        f"output {var.name!r}: max_error {max_error:g} needs {needed} samples "
                        f"of its range (span {span:g}; sampled mode, {kinds} terms); at most "
                        f"{MAX_SAMPLED_RESOLUTION} are allowed"
                    )
                self.resolution = max(self.resolution, needed)
        if self.piecewise_linear and self.n_pairs:
            corners = np.array([_corners(var.terms[j]) for j in self.set_term]).reshape(-1, 4)
            self.a, self.b, self.c, self.d = corners.T.copy()
            self.inv_up, self.inv_down = _inverse_widths(self.a, self.b, self.c, self.d)
            unique, first, inverse = np.unique(
                self.set_term, return_index=True, return_inverse=True
            )
            self._uniq = None
            if len(unique) < len(self.set_term):
                self._uniq = (
                    self.a[first],
                    self.b[first],
                    self.c[first],
                    self.d[first],
                    self.inv_up[first],
                    self.inv_down[first],
                    inverse,
                )
        self._universe: FloatArray | None = None
        self._mu_universe: FloatArray | None = None
        self._term_moments: tuple[FloatArray, FloatArray] | None = None
        self._static_moments: tuple[FloatArray, FloatArray] | None = None
        self._kernel: tuple[Any, ...] | None = None
        if (
            compiled
            and self.mode in ("exact", "maxima", "quadrature")
            and not (aggregation == "probor" and self.prod)
            and _kernels().AVAILABLE
        ):
            self._kernel = self._kernel_tables()
        elif self.mode in ("exact", "maxima", "quadrature"):
            self._prepare_exact()  # the numpy paths' breakpoint tables
        elif self.mode == "additive" and not self.prod:
            self._layer_cake_table()

    def _kernel_tables(self) -> tuple[Any, ...]:
        """Static arguments of :func:`_kernels.defuzzify_grouped`: pairs grouped per term."""
        used = np.unique(self.pair_term)
        position = {int(t): i for i, t in enumerate(used)}
        group = np.array([position[int(t)] for t in self.pair_term], dtype=np.int64)
        order = np.argsort(group, kind="stable").astype(np.int64)
        offsets = np.zeros(len(used) + 1, dtype=np.int64)
        np.cumsum(np.bincount(group, minlength=len(used)), out=offsets[1:])
        corners = np.array([_corners(self.terms[int(t)]) for t in used]).reshape(-1, 4)
        knots = np.concatenate([[self.lo, self.hi], corners.ravel()])
        knots = np.unique(knots[(knots >= self.lo) & (knots <= self.hi)])
        return (
            order,
            offsets,
            corners,
            knots,
            self.lo,
            self.hi,
            _kernels().AGG_CODES[self.aggregation],
            _kernels().DEFUZZ_CODES[self.defuzzification],
            self.prod,
        )

    # -- set strengths ----------------------------------------------------------------
    def set_strengths(self, firing: FloatArray) -> FloatArray:
        """(n, n_rules) firing -> (n, n_sets) strengths of the implied sets."""
        h = firing if self._identity_pairs else firing[:, self.pair_rule]
        if self.merge:
            if len(self._starts) == self.n_pairs:
                return h[:, self._order]
            return _REDUCEAT[self.aggregation].reduceat(h[:, self._order], self._starts, axis=1)
        return h

    # -- universe and sampled evaluation ----------------------------------------------
    @property
    def universe(self) -> FloatArray:
        if self._universe is None:
            self._universe = np.linspace(self.lo, self.hi, self.resolution)
        return self._universe

    def _set_mu_universe(self) -> FloatArray:
        if self._mu_universe is None:
            u = self.universe
            cols = [evaluate_mf(self.terms[j].kind, self.terms[j].params, u) for j in self.set_term]
            self._mu_universe = np.stack(cols, axis=1) if cols else np.zeros((len(u), 0))
        return self._mu_universe

    def _combine(self, mu: FloatArray, h: FloatArray) -> FloatArray:
        """Implied sets (mu (.., q, S) with h (n, 1, S)) aggregated over S -> (n, q)."""
        return self._aggregate_sets(mu * h if self.prod else np.minimum(mu, h))

    def _combine_by_set(self, h: FloatArray) -> FloatArray:
        """The aggregate on the universe, ``h (n, S) -> (n, r)``, one implied set at a time.

        The same values as ``_combine`` on ``(n, r, S)`` arrays, but S passes over
        contiguous ``(n, r)`` arrays instead of a reduction over a short last axis (which
        numpy does element by element); probor accumulates ``log1p(-v)`` as in ``_probor``.
        """
        mu = self._set_mu_universe()
        n, r = h.shape[0], mu.shape[0]
        agg = self.aggregation
        out = np.zeros((n, r)) if agg in ("sum", "probor") else None
        imp = np.empty((n, r))
        for j in range(mu.shape[1]):
            col = mu[None, :, j]
            hj = h[:, j : j + 1]
            if self.prod:
                np.multiply(col, hj, out=imp)
            else:
                np.minimum(col, hj, out=imp)
            if agg == "sum":
                assert out is not None  # zeros for sum and probor
                out += imp
            elif agg == "probor":
                assert out is not None
                with np.errstate(divide="ignore"):
                    out += np.log1p(-imp)
            elif out is None:
                out = imp.copy()
            elif agg == "max":
                np.maximum(out, imp, out=out)
            else:
                np.minimum(out, imp, out=out)
        if out is None:
            return np.zeros((n, r))
        return -np.expm1(out) if agg == "probor" else out

    def _aggregate_sets(self, implied: FloatArray) -> FloatArray:
        """Implied set values (.., S) aggregated over the last axis."""
        agg = self.aggregation
        if agg == "max":
            return implied.max(axis=-1)
        if agg == "min":
            return implied.min(axis=-1)
        if agg == "sum":
            return implied.sum(axis=-1)
        return _probor(implied)

    def aggregate_on_universe(self, h: FloatArray) -> FloatArray:
        """The aggregated set on ``universe`` for set strengths h (n, S) -> (n, r)."""
        n = h.shape[0]
        if self.n_sets == 0:
            return np.zeros((n, self.resolution))
        mu = self._set_mu_universe()[None, :, :]
        out = np.empty((n, self.resolution))
        step = max(1, _CHUNK_ELEMENTS // (self.resolution * self.n_sets))
        for s in range(0, n, step):
            out[s : s + step] = self._combine(mu, h[s : s + step, None, :])
        return out

    # -- additive mode (sum + centroid) -----------------------------------------------
    def _moments_per_term(self) -> tuple[FloatArray, FloatArray]:
        """Area and first moment of each set's term on [lo, hi] (for prod implication)."""
        if self._static_moments is None:
            if self.piecewise_linear:
                ends = [
                    _level_set_pieces(a, b, c, d, self.lo, self.hi)[-1]
                    for a, b, c, d in zip(self.a, self.b, self.c, self.d)
                ]
                self._static_moments = (
                    np.array([e[1] for e in ends]),
                    np.array([e[2] for e in ends]),
                )
            else:
                x = np.linspace(self.lo, self.hi, _QUADRATURE_POINTS)
                dx = np.diff(x)
                areas, moments = [], []
                for j in self.set_term:
                    y = evaluate_mf(self.terms[j].kind, self.terms[j].params, x)
                    areas.append(float(np.sum(0.5 * dx * (y[:-1] + y[1:]))))
                    m = dx * (x[:-1] * (2 * y[:-1] + y[1:]) + x[1:] * (y[:-1] + 2 * y[1:]))
                    moments.append(float(np.sum(m)) / 6.0)
                self._static_moments = np.array(areas), np.array(moments)
        return self._static_moments

    def _pl_moments(self, h: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Total area and moment over [lo, hi] of the implied trap sets, h (n, S) -> 2 x (n,).

        Implication ``min``, by the layer-cake formula
        ``A(h) = int_0^h len{mu >= s} ds`` and ``M(h) = int_0^h (R(s)^2 - L(s)^2) / 2 ds``,
        where the level set ``[L(s), R(s)]`` (clamped to the range) is linear in s between
        static breakpoints, so A and M are exact piecewise polynomials in h (deg 2 and 3).
        """
        breaks, coef = self._layer_cake_table()
        hk = np.minimum(h, 1.0)
        if breaks.shape[1]:
            piece = (hk[:, :, None] > breaks).sum(axis=2) + self._piece_offset
            c = coef[piece]  # (n, S, 7)
            area = c[..., 0] + hk * (c[..., 1] + hk * c[..., 2])
            moment = c[..., 3] + hk * (c[..., 4] + hk * (c[..., 5] + hk * c[..., 6]))
            return area.sum(axis=1), moment.sum(axis=1)
        # one piece: A = c1 h + c2 h^2, M = c4 h + c5 h^2 + c6 h^3 (A(0) = M(0) = 0)
        hk2 = hk * hk
        powers = np.concatenate([hk, hk2, hk2 * hk], axis=1)  # (n, 3 S)
        # two matrix-vector products: BLAS handles (n, 3S) @ (3S, 2) far worse than gemv
        return powers @ self._poly_area, powers @ self._poly_moment

    def _layer_cake_table(self) -> tuple[FloatArray, FloatArray]:
        """Static tables for :meth:`_pl_moments` (computed once, in O(n_sets))."""
        if self._term_moments is not None:
            return self._term_moments
        lo, hi = self.lo, self.hi
        # one table per distinct term (rules share terms), gathered per implied set
        unique, inverse = np.unique(self.set_term, return_inverse=True)
        all_pieces = [_level_set_pieces(*_corners(self.terms[j]), lo, hi) for j in unique]
        n_breaks = max(len(p) for p in all_pieces) - 2
        breaks = np.full((len(unique), n_breaks), np.inf)
        coef = np.zeros((len(unique), n_breaks + 1, 7))
        for k, pieces in enumerate(all_pieces):
            # pieces: [(s_start, A(s_start), M(s_start), l0, l1, r0, r1), ..., (1, A1, M1)]
            for j, (s0, a0, m0, l0, l1, r0, r1) in enumerate(pieces[:-1]):
                if j:
                    breaks[k, j - 1] = s0
                e0, e1 = r0 - l0, r1 - l1
                q0 = 0.5 * (r0 * r0 - l0 * l0)
                q1 = r0 * r1 - l0 * l1
                q2 = 0.5 * (r1 * r1 - l1 * l1)
                coef[k, j] = (
                    a0 - e0 * s0 - 0.5 * e1 * s0 * s0,
                    e0,
                    0.5 * e1,
                    m0 - q0 * s0 - 0.5 * q1 * s0 * s0 - q2 * s0**3 / 3.0,
                    q0,
                    0.5 * q1,
                    q2 / 3.0,
                )
        if n_breaks:
            self._piece_offset = inverse * (n_breaks + 1)
            self._term_moments = breaks[inverse], coef.reshape(-1, 7)
        else:
            # rows h (S), h^2 (S), h^3 (S); columns area, moment
            c = coef[inverse, 0]
            self._poly_area = np.concatenate([c[:, 1], c[:, 2], np.zeros(len(c))])
            self._poly_moment = np.concatenate([c[:, 4], c[:, 5], c[:, 6]])
            self._term_moments = breaks[inverse], coef
        return self._term_moments

    # -- exact mode -------------------------------------------------------------------
    def _prepare_exact(self) -> None:
        knots = np.concatenate([[self.lo, self.hi], self.a, self.b, self.c, self.d])
        self._static_knots = np.unique(np.clip(knots, self.lo, self.hi))
        self._cross_i = np.zeros(0, dtype=np.intp)
        self._cross_j = np.zeros(0, dtype=np.intp)
        if self.aggregation in ("max", "min"):
            ii, jj = [], []
            s = self.n_sets
            for i in range(s):
                for j in range(i + 1, s):
                    if max(self.a[i], self.a[j]) < min(self.d[i], self.d[j]):
                        for p in range(3):
                            for q in range(3):
                                if p == 1 and q == 1:
                                    continue
                                ii.append(3 * i + p)
                                jj.append(3 * j + q)
            self._cross_i = np.array(ii, dtype=np.intp)
            self._cross_j = np.array(jj, dtype=np.intp)
            # lines y = alpha x + beta of (rise, flat, fall) per set, for min implication
            self._alpha = np.stack([self.inv_up, np.zeros(s), -self.inv_down], axis=1).ravel()
            self._beta_rise = -self.a * self.inv_up
            self._beta_fall = self.d * self.inv_down
        # Candidates per point: static + clip points + crossings.
        dyn = 0 if self.prod else 2 * self.n_sets
        self._n_candidates = len(self._static_knots) + dyn + len(self._cross_i)

    def _candidates(self, h: FloatArray) -> FloatArray:
        n = h.shape[0]
        parts = [np.broadcast_to(self._static_knots, (n, len(self._static_knots)))]
        if not self.prod:
            hk = np.minimum(h, 1.0)
            parts.append(self.a + hk * (self.b - self.a))
            parts.append(self.d - hk * (self.d - self.c))
        if len(self._cross_i):
            s = self.n_sets
            if self.prod:
                alpha = np.stack(
                    [h * self.inv_up, np.zeros_like(h), -h * self.inv_down], axis=2
                ).reshape(n, 3 * s)
                beta = np.stack([h * self._beta_rise, h, h * self._beta_fall], axis=2)
            else:
                alpha = np.broadcast_to(self._alpha, (n, 3 * s))
                beta = np.stack(
                    [
                        np.broadcast_to(self._beta_rise, h.shape),
                        h,
                        np.broadcast_to(self._beta_fall, h.shape),
                    ],
                    axis=2,
                )
            beta = beta.reshape(n, 3 * s)
            with np.errstate(divide="ignore", invalid="ignore"):
                x = (beta[:, self._cross_j] - beta[:, self._cross_i]) / (
                    alpha[:, self._cross_i] - alpha[:, self._cross_j]
                )
            parts.append(np.where(np.isfinite(x), x, self.lo))
        cand = np.concatenate(parts, axis=1)
        np.clip(cand, self.lo, self.hi, out=cand)
        cand.sort(axis=1)
        return cand

    def _one_sided(
        self, h: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Segments between breakpoints and each implied set's one-sided values at their ends.

        Returns ``u, v (n, G)`` and, per set, the values just right of ``u``, just left of
        ``v`` and at the midpoint, ``(n, G, S)``. Each implied set is linear on a segment:
        its zone is read at the midpoint and its line evaluated at the ends
        (:func:`_term_ends`, :func:`_implied_ends`), so a plateau keeps its exact height and
        a line ending at a clip point is capped there.
        """
        cand = self._candidates(h)
        u, v = cand[:, :-1, None], cand[:, 1:, None]
        mu_u, mu_v, mu_m, _ = _term_ends(
            u, v, self.a, self.b, self.c, self.d, self.inv_up, self.inv_down
        )
        yu, yv, ym = _implied_ends(mu_u, mu_v, mu_m, h[:, None, :], self.prod)
        return u[..., 0], v[..., 0], yu, yv, ym

    def _sweep(self, h: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """``sum`` of trap/tri implied sets by one sweep of their breakpoints, O(S log S).

        Each implied set is linear between its four breakpoints ``a, p1, p2, d`` (``p1 = a +
        h (b - a)``, ``p2 = d - h (d - c)`` for min implication; ``b``, ``c`` for prod), so
        the sum is linear between the sorted union of them: every breakpoint carries the
        change of slope and intercept it causes (a vertical edge: an intercept jump), one
        sort per point orders them and two cumulative sums give the line on every segment.
        Coordinates are centred on the output range (smaller intercepts, less round-off).
        """
        n = h.shape[0]
        mid = 0.5 * (self.lo + self.hi)
        lo, hi = self.lo - mid, self.hi - mid
        a, b, c, d = self.a - mid, self.b - mid, self.c - mid, self.d - mid
        iu, idn = self.inv_up, self.inv_down
        if self.prod:
            flat = h
            p1 = np.broadcast_to(b, h.shape)
            p2 = np.broadcast_to(c, h.shape)
            rise_a, fall_a = h * iu, -h * idn
        else:
            flat = np.minimum(h, 1.0)
            p1 = a + flat * (b - a)
            p2 = d - flat * (d - c)
            rise_a = np.broadcast_to(iu, h.shape)
            fall_a = np.broadcast_to(-idn, h.shape)
        rise_b = -a * rise_a
        fall_b = -d * fall_a
        ends = np.zeros((n, 1))
        x = np.concatenate(
            [
                np.broadcast_to(a, h.shape),
                p1,
                p2,
                np.broadcast_to(d, h.shape),
                ends + lo,
                ends + hi,
            ],
            axis=1,
        )
        np.clip(x, lo, hi, out=x)
        da = np.concatenate([rise_a, -rise_a, fall_a, -fall_a, ends, ends], axis=1)
        db = np.concatenate([rise_b, flat - rise_b, fall_b - flat, -fall_b, ends, ends], axis=1)
        order = np.argsort(x, axis=1)
        xs = np.take_along_axis(x, order, axis=1)
        slope = np.cumsum(np.take_along_axis(da, order, axis=1), axis=1)[:, :-1]
        icept = np.cumsum(np.take_along_axis(db, order, axis=1), axis=1)[:, :-1]
        u, v = xs[:, :-1], xs[:, 1:]
        # a zero-length segment carries a half-updated state (events at one abscissa are
        # applied one by one): it has no values of its own
        has_length = v > u
        yu = np.where(has_length, np.maximum(slope * u + icept, 0.0), 0.0)
        yv = np.where(has_length, np.maximum(slope * v + icept, 0.0), 0.0)
        # The cumulative sums cancel large slopes and intercepts (a weakly fired set still
        # rises with slope 1 / (b - a)); their round-off is at most ~eps * sum(|slope| R +
        # |intercept|) per row ("noise").
        r = max(abs(lo), abs(hi))
        noise = 2.3e-16 * (
            (np.abs(rise_a) + np.abs(fall_a)) * r + np.abs(rise_b) + np.abs(fall_b) + flat
        ).sum(axis=1)
        if self.defuzzification in ("centroid", "bisector"):
            value, empty = _defuzz_segments(self.defuzzification, u, v, yu, yv)
            # area error noise * span: rows where it exceeds 1e-10 of the area (every rule
            # firing at ~1e-10, say) are redone by the direct method (each set's line at the
            # segment ends, exact for any h > 0; O(S^2), but only for those rows)
            area = (0.5 * (v - u) * (yu + yv)).sum(axis=1)
            redo = np.flatnonzero(noise * (hi - lo) > 1e-10 * area)
        else:
            # maxima: the segments that may be maximal get their end values recomputed
            # directly (exact to round-off), so ties are decided on exact values
            top = np.maximum(yu.max(axis=1), yv.max(axis=1))
            near = np.maximum(yu, yv) >= (top * (1.0 - MAX_RTOL) - 4.0 * noise)[:, None]
            self._polish(np.nonzero(near), u + mid, v + mid, yu, yv, h)
            value, empty = _defuzz_segments(self.defuzzification, u, v, yu, yv)
            redo = np.zeros(0, dtype=np.intp)
        value += mid
        if redo.size:
            per_point = 2 * self._n_candidates * max(self.n_sets, 1)
            value[redo], empty[redo] = self._chunked(self._one_sided_exact, h[redo], per_point)
        return value, empty

    def _polish(
        self,
        where: tuple[np.ndarray, ...],
        u: FloatArray,
        v: FloatArray,
        yu: FloatArray,
        yv: FloatArray,
        h: FloatArray,
    ) -> None:
        """Recompute, in place, the aggregate's one-sided end values of segments ``where``.

        Each implied set is linear on a segment, so its end values are its line's there
        (as in :meth:`_one_sided`); the sum of those is the aggregate's. Costs O(S) per
        segment, in chunks.
        """
        rows, segs = where
        step = max(1, _CHUNK_ELEMENTS // (4 * max(self.n_sets, 1)))
        for s0 in range(0, len(rows), step):
            r, g = rows[s0 : s0 + step], segs[s0 : s0 + step]
            uu, vv = u[r, g][:, None], v[r, g][:, None]
            mu_u, mu_v, mu_m, _ = _term_ends(
                uu, vv, self.a, self.b, self.c, self.d, self.inv_up, self.inv_down
            )
            su, sv, _ = _implied_ends(mu_u, mu_v, mu_m, h[r], self.prod)
            yu[r, g] = su.sum(axis=1)
            yv[r, g] = sv.sum(axis=1)

    def _exact(self, h: FloatArray) -> tuple[FloatArray, np.ndarray]:
        if self.aggregation == "sum":
            return self._sweep(h)
        return self._one_sided_exact(h)

    def _one_sided_exact(self, h: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """max / min / sum of sets linear on each segment (crossings are breakpoints).

        The values of :meth:`_one_sided`, aggregated one implied set at a time on contiguous
        ``(n, G)`` arrays (no reduction over a short last axis).

        Under ``max``/``min`` the aggregate on a segment is ONE implied set, L (every
        crossing is a breakpoint): the highest/lowest at the segment's midpoint; its line is
        the segment's. A crossing point is rounded, so at a segment end another set K may
        already be above/below L by ~slope x ulp - for a low set (h ~ 1e-5 .. 1e-17) many
        times ``MAX_RTOL`` of it. The pointwise max/min of the end values would then draw
        the segment from K's value: a plateau stops being maximal along its whole length,
        or a near-vertical crossing at a corner loses half a segment's area, or a line left
        a few ulps past its crossing spikes above the true top. Instead the end takes the
        height where L and K cross, computed from their values and slopes at that end
        (value space: no rounded abscissa), kept between the two (as the compiled kernel
        carries a crossing's height from one line to the next).
        """
        cand = self._candidates(h)
        u, v = cand[:, :-1], cand[:, 1:]
        agg = self.aggregation
        if agg == "sum" or self.n_sets <= 1:
            yu_all = yv_all = None
            for j in range(self.n_sets):
                args = (
                    self.a[j],
                    self.b[j],
                    self.c[j],
                    self.d[j],
                    self.inv_up[j],
                    self.inv_down[j],
                )
                mu_u, mu_v, mu_m, _ = _term_ends(u, v, *args)
                yu, yv, _ = _implied_ends(mu_u, mu_v, mu_m, h[:, j : j + 1], self.prod)
                if yu_all is None or yv_all is None:
                    yu_all, yv_all = yu, yv
                else:
                    yu_all += yu
                    yv_all += yv
            if yu_all is None or yv_all is None:
                yu_all = yv_all = np.zeros_like(u)
            return _defuzz_segments(self.defuzzification, u, v, yu_all, yv_all)
        # sign: +1 for max (L is the highest), -1 for min; comparisons on sign * value
        sign = 1.0 if agg == "max" else -1.0
        sets = []
        sel: list[FloatArray] = []
        for j in range(self.n_sets):
            args = (self.a[j], self.b[j], self.c[j], self.d[j], self.inv_up[j], self.inv_down[j])
            mu_u, mu_v, mu_m, slope = _term_ends(u, v, *args)
            hj = h[:, j : j + 1]
            yu, yv, ym = _implied_ends(mu_u, mu_v, mu_m, hj, self.prod)
            if self.prod:
                slope = slope * hj
            else:
                slope = np.where(mu_m >= np.minimum(hj, 1.0), 0.0, slope)
            sets.append((yu, yv, slope))
            if not sel:
                sel = [yu.copy(), yv.copy(), ym.copy(), slope.copy()]
                continue
            better = sign * (ym - sel[2]) > 0
            for dst, src in zip(sel, (yu, yv, ym, slope)):
                np.copyto(dst, src, where=better)
        lu, lv, _, ls = sel
        out_u, out_v = lu.copy(), lv.copy()
        for yu, yv, slope in sets:
            den = slope - ls
            for le, ke, out in ((lu, yu, out_u), (lv, yv, out_v)):
                beyond = sign * (ke - le) > 0
                if not beyond.any():
                    continue
                with np.errstate(divide="ignore", invalid="ignore"):
                    cross = (slope * le - ls * ke) / den
                cross = np.where(np.isfinite(cross), cross, ke)
                cross = np.clip(cross, np.minimum(le, ke), np.maximum(le, ke))
                fold = np.maximum if sign > 0 else np.minimum
                np.copyto(out, fold(out, cross), where=beyond)
        yu_all, yv_all = out_u, out_v
        return _defuzz_segments(self.defuzzification, u, v, yu_all, yv_all)

    def _aggregate_at(self, x: FloatArray, h: FloatArray) -> FloatArray:
        """The aggregated set at points x (n, q) for set strengths h (n, S) -> (n, q)."""
        return self._combine(self._set_mu(x), h[:, None, :])

    def _set_mu(self, x: FloatArray) -> FloatArray:
        """Each implied set's term membership at points x (n, q) -> (n, q, S).

        Terms are evaluated once per distinct term and gathered per set (rules share terms).
        """
        if self._uniq is None:
            return _trap_eval(
                x[:, :, None], self.a, self.b, self.c, self.d, self.inv_up, self.inv_down
            )
        ua, ub, uc, ud, uu, udn, inverse = self._uniq
        return _trap_eval(x[:, :, None], ua, ub, uc, ud, uu, udn)[:, :, inverse]

    def _quadrature(self, h: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """Centroid/bisector of a probor aggregate of trap/tri sets by Gauss-Legendre.

        Between breakpoints (corners, clip points) the aggregate is a polynomial whose degree
        is the number of sloped implied sets there; ``_GAUSS_NODES`` (g) nodes per segment
        integrate it exactly up to degree ``2 g - 2`` (moment), very accurately beyond. The
        bisector is found inside its segment by safeguarded Newton steps on the same rule.
        Under min implication the rules are grouped per consequent term
        (:meth:`_probor_sweep`), so one evaluation costs O(terms), not O(rules).
        """
        n = h.shape[0]
        if self.prod:
            cand = self._candidates(h)
            u, v = cand[:, :-1], cand[:, 1:]
            state = None
        else:
            # no bracket: it moves the aggregate on ulp-long segments only (area ~1e-30)
            u, v, state, _ = self._probor_sweep(h, bracket=False)
        half = 0.5 * (v - u)
        mid = u + half
        nodes = mid[:, :, None] + half[:, :, None] * _GL_X  # (n, G, g)
        if state is None:
            f = self._aggregate_at(nodes.reshape(n, -1), h).reshape(nodes.shape)
        else:
            f = self._grouped_at(nodes, tuple(part[:, :, None, :] for part in state))
        area = half * (f @ _GL_W)
        total = area.sum(axis=1)
        empty = ~(total > 0)
        if self.defuzzification == "centroid":
            moment = half * ((nodes * f) @ _GL_W)
            value = np.divide(moment.sum(axis=1), total, out=np.full(n, np.nan), where=~empty)
            return value, empty
        target = 0.5 * total
        rows = np.arange(n)

        def evaluator(seg: np.ndarray) -> Callable[[FloatArray], FloatArray]:
            if state is None:
                return lambda x: self._aggregate_at(x, h)
            here = tuple(part[rows, seg][:, None, :] for part in state)
            return lambda x: self._grouped_at(x, here)

        cum = np.cumsum(area, axis=1)
        jl = np.argmax(cum >= target[:, None], axis=1)
        xl = self._solve_area(
            u[rows, jl],
            2 * half[rows, jl],
            target - (cum[rows, jl] - area[rows, jl]),
            evaluator(jl),
            1.0,
        )
        cum_r = np.cumsum(area[:, ::-1], axis=1)
        kr = np.argmax(cum_r >= target[:, None], axis=1)
        jr = area.shape[1] - 1 - kr
        xr = self._solve_area(
            v[rows, jr],
            2 * half[rows, jr],
            target - (cum_r[rows, kr] - area[rows, jr]),
            evaluator(jr),
            -1.0,
        )
        value = np.where(empty, np.nan, 0.5 * (xl + xr))
        return value, empty

    def _term_table(
        self,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray]:
        """Corners and inverse widths of each distinct term, and each set's term index."""
        if self._uniq is None:
            inverse = np.arange(self.n_sets)
            return self.a, self.b, self.c, self.d, self.inv_up, self.inv_down, inverse
        return self._uniq

    def _probor_sweep(
        self, h: FloatArray, bracket: bool = True
    ) -> tuple[FloatArray, FloatArray, _ProborState, tuple[np.ndarray, FloatArray]]:
        """Probor + min implication, rules grouped per term: segments and per-term states.

        For the rules r of one term t, ``prod_r (1 - min(h_r, mu_t)) = C_t (1 - mu_t)^K_t``
        where rule r is "flat" (``h_r <= mu_t``: factor ``1 - h_r`` into ``C_t``) exactly
        between its two clip points and "sloped" (factor ``1 - mu_t``, counted in ``K_t``)
        elsewhere. One sort of all clip points and corners and cumulative sums of the
        changes of ``log C_t``, ``K_t`` and the number of saturated rules (``h_r = 1``, where
        the aggregate is 1) give every segment's state: O(S log S + segments x terms).

        The state classifies the rules by the ORDER of the sorted events, so the term's
        membership on a segment must agree with it: ``mu_t`` lies in ``[mu_lo, mu_hi]``, from
        the term's nearest events (a flat rule's strength below, a sloped one's above, as in
        the compiled kernel). Evaluated mu is clamped into that bracket: a clip point rounds
        by an ulp, and on the ulp-long segment beside it mu (computed) passes the strength
        of a rule the state calls sloped - by ~slope x ulp, which for a rule firing at 1e-16
        is a spurious maximum above its plateau.

        Returns ``u, v (n, G)``, ``(log C, K, saturated, mu_lo, mu_hi)`` (the bracket only
        with ``bracket``), each ``(n, G, T)``, and per sorted event its term (-1 for a
        static knot or a clip point whose membership is not the strength there) and
        strength, each ``(n, G + 1)``.
        """
        n, s = h.shape
        ta, tb, tc, td, _, _, inverse = self._term_table()
        t = len(ta)
        hk = np.minimum(h, 1.0)
        p2 = self.d - hk * (self.d - self.c)
        # p1 <= p2 also after rounding (h = 1 on a triangle): a rule's events never swap
        p1 = np.minimum(self.a + hk * (self.b - self.a), p2)
        sat = (hk >= 1.0).astype(np.float64)
        with np.errstate(divide="ignore"):
            lg = np.where(hk < 1.0, np.log1p(-hk), 0.0)
        static = self._static_knots
        k = len(static)
        x = np.concatenate([p1, p2, np.broadcast_to(static, (n, k))], axis=1)
        np.clip(x, self.lo, self.hi, out=x)
        # at one abscissa (clipped to a range end, or rounded onto a corner): the clip points
        # p1 first, by increasing h, then the static knots, then the p2 by decreasing h -
        # the order in which mu passes them, so that a rule turns flat before it turns
        # sloped again and a term's next event is its lowest sloped rule (the bracket below)
        kind = np.concatenate([np.zeros(s), np.full(s, 2.0), np.ones(k)])
        by_h = np.concatenate([hk, -hk, np.zeros((n, k))], axis=1)
        order = np.lexsort((by_h, np.broadcast_to(kind, x.shape), x), axis=1)
        xs = np.take_along_axis(x, order, axis=1)
        e = 2 * s + k
        one_hot = np.zeros((e, t))
        one_hot[np.arange(s), inverse] = 1.0
        one_hot[s + np.arange(s), inverse] = 1.0
        sign = np.concatenate([np.ones(s), -np.ones(s), np.zeros(k)])
        # per event, the change of (log C, K, saturated) of its term
        d_log = np.concatenate([lg, -lg, np.zeros((n, k))], axis=1)
        d_sat = np.concatenate([sat, -sat, np.zeros((n, k))], axis=1)
        d_log = np.take_along_axis(d_log, order, axis=1)
        d_sat = np.take_along_axis(d_sat, order, axis=1)
        hot = one_hot[order]  # (n, E, T)
        sgn = sign[order]
        log_c = np.cumsum(d_log[:, :, None] * hot, axis=1)[:, :-1]
        k_count = (
            np.bincount(inverse, minlength=t).astype(np.float64)
            - np.cumsum(sgn[:, :, None] * hot, axis=1)[:, :-1]
        )
        saturated = np.cumsum(d_sat[:, :, None] * hot, axis=1)[:, :-1]
        # where no rule of a term is flat, its log C is exactly 0: the running sum of the
        # +log / -log changes leaves ~1e-16 there, which would make an aggregate that is 0
        # (every membership 0) a positive ~1e-16 and never empty
        all_sloped = k_count >= np.bincount(inverse, minlength=t) - 0.5
        log_c = np.where(all_sloped, 0.0, log_c)
        ev_h_all = np.take_along_axis(
            np.concatenate([hk, hk, np.zeros((n, k))], axis=1), order, axis=1
        )
        state: _ProborState = (log_c, k_count, saturated)
        if bracket:
            state = state + self._bracket(hot, sgn, ev_h_all)
        # which term's clip point (and at which strength) each sorted event is: there the
        # term's membership equals that strength exactly (a clip point computed as
        # d - h (d - c) loses h's digits; evaluating mu there would not give h back). Not
        # on a vertical edge (mu jumps 0 <-> 1 there, h is neither one-sided value) nor
        # where the clip point left the range (the event then sits on the range end,
        # where mu is not h)
        inside1 = (self.b > self.a) & (p1 >= self.lo) & (p1 <= self.hi)
        inside2 = (self.d > self.c) & (p2 >= self.lo) & (p2 <= self.hi)
        ev_term = np.concatenate(
            [np.where(inside1, inverse, -1), np.where(inside2, inverse, -1), np.full((n, k), -1)],
            axis=1,
        )
        ev_term = np.take_along_axis(ev_term, order, axis=1)
        return xs[:, :-1], xs[:, 1:], state, (ev_term, ev_h_all)

    @staticmethod
    def _bracket(
        hot: FloatArray, sgn: FloatArray, ev_h: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """The bracket ``[mu_lo, mu_hi]`` of each term's membership on each segment of a
        probor sweep, ``(n, G, T)`` each: from the term's last event at or before the
        segment's start (sorted event g) and its first at or after its end (g + 1). A passed
        p1 / pending p2 is a flat rule (mu >= its h); a passed p2 / pending p1 a sloped one
        (mu <= its h).

        ``hot (n, E, T)`` marks each sorted event's term, ``sgn (n, E)`` is +1 for a p1 and
        -1 for a p2, ``ev_h (n, E)`` is the event's strength.
        """
        n, e, _ = hot.shape
        pos = np.arange(e)[None, :, None]
        is_t = hot > 0.5
        prev = np.maximum.accumulate(np.where(is_t, pos, -1), axis=1)[:, :-1]
        nxt = np.minimum.accumulate(np.where(is_t, pos, e)[:, ::-1], axis=1)[:, ::-1][:, 1:]
        rows = np.arange(n)[:, None, None]
        prev_c, nxt_c = np.maximum(prev, 0), np.minimum(nxt, e - 1)
        prev_kind = np.where(prev >= 0, sgn[rows, prev_c], 0.0)
        nxt_kind = np.where(nxt < e, sgn[rows, nxt_c], 0.0)
        prev_h, nxt_h = ev_h[rows, prev_c], ev_h[rows, nxt_c]
        mu_lo = np.maximum(np.where(prev_kind > 0, prev_h, 0.0), np.where(nxt_kind < 0, nxt_h, 0.0))
        mu_hi = np.minimum(np.where(prev_kind < 0, prev_h, 1.0), np.where(nxt_kind > 0, nxt_h, 1.0))
        return mu_lo, np.maximum(mu_hi, mu_lo)

    def _grouped_at(self, x: FloatArray, state: _ProborState) -> FloatArray:
        """The probor aggregate at points x (any shape ``(..., q)``) given per-term states
        ``(log C, K, saturated, mu_lo, mu_hi)`` broadcastable to ``(..., q, T)``."""
        ta, tb, tc, td, tu, tdn, _ = self._term_table()
        if x.size < 2048:  # few points (bisection steps): one call per array op is cheaper
            return self._grouped_from_mu(_trap_eval(x[..., None], ta, tb, tc, td, tu, tdn), state)
        log_c, k_count, saturated = state[:3]
        total: FloatArray | None = None
        # one term at a time on contiguous arrays (no reduction over a short last axis)
        for t in range(len(ta)):
            mu = _trap_eval(x, ta[t], tb[t], tc[t], td[t], tu[t], tdn[t])
            if len(state) == 5:
                mu = np.clip(mu, state[3][..., t], state[4][..., t])
            k = k_count[..., t]
            with np.errstate(divide="ignore", invalid="ignore"):
                part = np.where(k > 0.5, k * np.log1p(-mu), 0.0) + log_c[..., t]
            part = np.where(saturated[..., t] > 0.5, -np.inf, part)
            total = part if total is None else total + part
        if total is None:
            return np.zeros_like(x)
        return -np.expm1(total)

    def _solve_area(
        self,
        start: FloatArray,
        length: FloatArray,
        rem: FloatArray,
        agg: Callable[[FloatArray], FloatArray],
        sign: float,
    ) -> FloatArray:
        """x = start + sign t with the area between start and x equal to rem (t in [0, length]).

        The area is monotone in t, so a bracket ``[lo_t, hi_t]`` is kept: a Newton step when
        it lands inside the bracket, else (and every eighth step) the midpoint, until the
        bracket or the Newton step is round-off small. No fixed number of steps (a root at
        the very end of a segment, where Newton keeps overshooting, still converges), at
        most ``_BISECTION_STEPS``.
        """
        lo_t = np.zeros_like(start)
        hi_t = np.maximum(length, 0.0)
        t = 0.5 * hi_t
        tol = 4e-16 * (np.abs(start) + hi_t)
        done = np.zeros(start.shape, dtype=bool)
        for step in range(_BISECTION_STEPS):
            half = 0.5 * t
            pts = (start + sign * half)[:, None] + sign * half[:, None] * _GL_X
            area = half * (agg(pts) @ _GL_W)
            g = area - rem
            lo_t = np.where(done | (g >= 0), lo_t, t)
            hi_t = np.where(done | (g < 0), hi_t, t)
            slope = agg((start + sign * t)[:, None])[:, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                newton = t - g / slope
            # Newton when it lands inside the bracket, except every eighth step, which
            # bisects: the bracket then at least halves every eight steps
            ok = np.isfinite(newton) & (newton >= lo_t) & (newton <= hi_t) & (step % 8 != 7)
            exact = g == 0
            by_newton = ok & (np.abs(newton - t) <= tol)
            by_bracket = hi_t - lo_t <= tol
            mid = 0.5 * (lo_t + hi_t)
            nxt = np.where(ok, newton, mid)
            nxt = np.where(exact, t, np.where(by_newton, newton, np.where(by_bracket, mid, nxt)))
            t = np.where(done, t, nxt)
            done |= exact | by_newton | by_bracket
            if done.all():
                break
        return start + sign * np.clip(t, 0.0, np.maximum(length, 0.0))

    def _maxima(self, h: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """mom/som/lom of a probor aggregate of trap/tri sets, exactly.

        Between breakpoints (corners, clip points) every implied set is linear, so
        ``1 - probor = prod(1 - f_i)`` is a product of positive linear functions: log-concave,
        hence its minimum over a segment - the aggregate's maximum - is at an end, and the
        part of a segment where the aggregate is maximal is a piece at either end (or the
        whole segment when both ends and the midpoint are maximal). The cut points inside a
        segment are found by bisection to round-off (a saturated probor is maximal over a
        long stretch inside a segment, not only at breakpoints).
        """
        if self.prod:
            u, v, su, sv, sm = self._one_sided(h)
            fu, fv, fm = (self._aggregate_sets(part) for part in (su, sv, sm))
            state = None
        else:
            # rules grouped per term (see _probor_sweep); each term's membership is linear
            # on a segment: its line at the ends (see _term_ends)
            u, v, state, events = self._probor_sweep(h)
            ta, tb, tc, td, tu, tdn, _ = self._term_table()
            mu_u, mu_v, mum, _ = _term_ends(u[..., None], v[..., None], ta, tb, tc, td, tu, tdn)
            ev_term, ev_h = events
            for mu_end, sl in ((mu_u, slice(None, -1)), (mu_v, slice(1, None))):
                term_at, h_at = ev_term[:, sl], ev_h[:, sl]
                col = np.maximum(term_at, 0)[..., None]
                cur = np.take_along_axis(mu_end, col, axis=2)[..., 0]
                np.put_along_axis(mu_end, col, np.where(term_at >= 0, h_at, cur)[..., None], 2)
            # a zero-length segment carries a half-updated state (events at one abscissa
            # apply one by one): no values of its own
            has_length = v > u
            fu = np.where(has_length, self._grouped_from_mu(mu_u, state), 0.0)
            fv = np.where(has_length, self._grouped_from_mu(mu_v, state), 0.0)
            fm = np.where(has_length, self._grouped_from_mu(mum, state), 0.0)
        top = np.maximum(np.maximum(fu.max(axis=1), fv.max(axis=1)), fm.max(axis=1))
        empty = ~(top > 0)
        thr = top * (1.0 - MAX_RTOL)
        t2 = thr[:, None]
        in_u, in_v, in_m = fu >= t2, fv >= t2, fm >= t2
        full = in_u & in_v & in_m
        mid = 0.5 * (u + v)
        # left piece [u, pl]: the crossing lies in (u, mid) when v is maximal too, else (u, v)
        need_l = in_u & ~full
        pl = np.where(full, v, u)
        rows, segs = np.nonzero(need_l)
        if len(rows):
            far = np.where(in_v, mid, v)[rows, segs]
            pl[rows, segs] = self._cut(
                u[rows, segs], far, self._at(h, state, rows, segs), thr[rows]
            )
        need_r = in_v & ~full
        pr = v.copy()
        rows, segs = np.nonzero(need_r)
        if len(rows):
            far = np.where(in_u, mid, u)[rows, segs]
            pr[rows, segs] = self._cut(
                v[rows, segs], far, self._at(h, state, rows, segs), thr[rows]
            )
        # portions in order along x: (left piece, right piece) of each segment
        n, g = u.shape
        ok = np.stack([in_u, need_r], axis=2).reshape(n, 2 * g)
        ps = np.stack([u, pr], axis=2).reshape(n, 2 * g)
        pe = np.stack([pl, v], axis=2).reshape(n, 2 * g)
        value = _maximal_value(self.defuzzification, ok, ps, pe, np.full(n, self.hi - self.lo))
        return np.where(empty, np.nan, value), empty

    def _at(
        self,
        h: FloatArray,
        state: _ProborState | None,
        rows: np.ndarray,
        segs: np.ndarray,
    ) -> Callable[[FloatArray], FloatArray]:
        """The aggregate at points x (q, 1) inside segment ``segs`` of row ``rows``."""
        if state is None:
            hr = h[rows]
            return lambda x: self._aggregate_at(x, hr)
        here = tuple(part[rows, segs][:, None, :] for part in state)
        return lambda x: self._grouped_at(x, here)

    def _grouped_from_mu(self, mu: FloatArray, state: _ProborState) -> FloatArray:
        """The grouped probor aggregate from term memberships mu (..., T) and states (mu
        clamped into the state's bracket)."""
        log_c, k_count, saturated = state[:3]
        if len(state) == 5:
            mu = np.clip(mu, state[3], state[4])
        with np.errstate(divide="ignore", invalid="ignore"):
            sloped = np.where(k_count > 0.5, k_count * np.log1p(-mu), 0.0)
        return -np.expm1(np.where(saturated > 0.5, -np.inf, log_c + sloped).sum(axis=-1))

    def _cut(
        self,
        inside: FloatArray,
        outside: FloatArray,
        agg: Callable[[FloatArray], FloatArray],
        thr: FloatArray,
    ) -> FloatArray:
        """Where the aggregate falls below ``thr`` between ``inside`` (>= thr) and ``outside``.

        Bisection to round-off (one aggregate evaluation per candidate and step); the
        aggregate crosses ``thr`` once there (log-concavity, see :meth:`_maxima`).
        """
        a, b = inside.copy(), outside.copy()
        tol = 2e-16 * (self.hi - self.lo + np.abs(a))
        for _ in range(_BISECTION_STEPS):
            m = 0.5 * (a + b)
            good = agg(m[:, None])[:, 0] >= thr
            a = np.where(good, m, a)
            b = np.where(good, b, m)
            if np.all(np.abs(b - a) <= tol):
                break
        return a

    # -- dispatch ---------------------------------------------------------------------
    def none_fired(self, firing: FloatArray) -> np.ndarray:
        """(n, n_rules) firing -> (n,) True where no rule of this output fired."""
        if self.n_pairs == 0:
            return np.ones(firing.shape[0], dtype=bool)
        # a 2-D array reduced along axis 1 is an array (the stubs also allow a scalar)
        return cast(np.ndarray, ~(firing[:, self.pair_rule] > 0).any(axis=1))

    def defuzzify(self, firing: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """Firing (n, n_rules) -> value (n,) (NaN where empty) and empty (n,) bool."""
        n = firing.shape[0]
        if self.mode == "none":
            return np.full(n, np.nan), np.ones(n, dtype=bool)
        if self._kernel is not None:
            h = firing if self._identity_pairs else firing[:, self.pair_rule]
            value = np.empty(n)
            h = np.ascontiguousarray(h, dtype=np.float64)
            _kernels().run(h, self._kernel, value, self.threads)
            return value, np.isnan(value)
        h = self.set_strengths(firing)
        if self.mode == "additive":
            if self.prod:
                area_t, moment_t = self._moments_per_term()
                area, moment = h @ area_t, h @ moment_t
            else:
                area, moment = self._pl_moments(h)
            ok = area > 0
            if ok.all():
                return moment / area, ~ok
            empty = ~ok
            value = moment / np.where(empty, 1.0, area)
            value[empty] = np.nan
            return value, empty
        if self.mode == "exact":
            if self.aggregation == "sum":
                per_point = 16 * (4 * self.n_sets + 2)
            else:  # each set's end values and slope are kept for the crossing pass
                per_point = 4 * self._n_candidates * max(self.n_sets, 1)
            return self._chunked(self._exact, h, per_point)
        if self.mode == "quadrature":
            if self.prod:
                per_point = _GAUSS_NODES * self._n_candidates * max(self.n_sets, 1)
            else:  # grouped per term: (segments, nodes, terms) arrays, a few of them
                n_terms = len(self._term_table()[0])
                per_point = 4 * _GAUSS_NODES * (2 * self.n_sets + len(self._static_knots))
                per_point *= n_terms
            return self._chunked(self._quadrature, h, per_point)
        if self.mode == "maxima":
            per_point = 2 * self._n_candidates * max(self.n_sets, 1)
            if not self.prod:
                n_terms = len(self._term_table()[0])
                per_point = 12 * (2 * self.n_sets + len(self._static_knots)) * n_terms
            return self._chunked(self._maxima, h, per_point)
        per_point = self.resolution * max(self.n_sets, 1)
        return self._chunked(self._sampled, h, per_point)

    def _sampled(self, h: FloatArray) -> tuple[FloatArray, np.ndarray]:
        y = self._combine_by_set(h)
        u = self.universe
        return _defuzz_segments(self.defuzzification, u[:-1], u[1:], y[:, :-1], y[:, 1:])

    @staticmethod
    def _chunked(
        fn: Callable[[FloatArray], tuple[FloatArray, np.ndarray]], h: FloatArray, per_point: int
    ) -> tuple[FloatArray, np.ndarray]:
        n = h.shape[0]
        step = max(1, _CHUNK_ELEMENTS // per_point)
        if n <= step:
            return fn(h)
        values, empties = [], []
        for s in range(0, n, step):
            val, emp = fn(h[s : s + step])
            values.append(val)
            empties.append(emp)
        return np.concatenate(values), np.concatenate(empties)


# --------------------------------------------------------------------------------------
# the engine
# --------------------------------------------------------------------------------------
def _check_choice(what: str, value: str, known: tuple[str, ...]) -> str:
    if value not in known:
        raise EngineError(f"unknown {what} {value!r}; known: {', '.join(sorted(known))}")
    return value


class FastEngine:
    """Vectorized Mamdani evaluator of a :class:`~fuzzytune.spec.model.RuleBase`.

    Parameters
    ----------
    rb : RuleBase
        The rule base (its ``methods`` give AND, OR, implication, aggregation,
        defuzzification, resolution and the out-of-range policy).
    aggregation, defuzzification : str, optional
        Overrides of ``rb.methods`` (for method sweeps).
    compiled : bool, default True
        Use the compiled kernels (numba) where they apply (see :attr:`backends`); False
        runs the numpy paths (the same modes and results to round-off, slower). Without
        numba installed (or with ``FUZZYTUNE_NO_NUMBA=1``) the numpy paths always run.
    threads : int, default 1
        Threads for the compiled kernels on large batches (they release the GIL; rows are
        split in contiguous blocks, so results do not depend on it); 0 = every core. Keep 1
        inside worker processes that already use every core (sweeps, tuning).
    max_error : float, optional
        Largest error accepted from the sampled mode (output units): outputs that have no
        exact mode (terms other than trap/tri, see :attr:`modes`) are sampled at the
        resolution this needs (its stated bound is one sample step), at least
        ``rb.methods.resolution``; see :attr:`resolutions`. Exact modes ignore it.

    Notes
    -----
    Construction is linear in the number of rules and does no sampling unless a sampled
    mode needs it (then once, lazily). The engine holds no per-call state except the
    counters in :attr:`stats`.

    Examples
    --------
    >>> from fuzzytune.spec.model import Is, Methods, Rule, RuleBase, Term, Variable
    >>> x = Variable("x", (0.0, 1.0), terms=(Term("lo", "tri", {"a": 0, "b": 0, "c": 1}),
    ...                                    Term("hi", "tri", {"a": 0, "b": 1, "c": 1})))
    >>> y = Variable("y", (0.0, 10.0), terms=(Term("s", "tri", {"a": 0, "b": 0, "c": 10}),
    ...                                     Term("b", "tri", {"a": 0, "b": 10, "c": 10})))
    >>> rb = RuleBase("demo", (x,), (y,), (Rule(Is("x", "lo"), (("y", "s"),)),
    ...                                   Rule(Is("x", "hi"), (("y", "b"),))))
    >>> round(FastEngine(rb).evaluate({"x": 1.0})["y"], 6)
    6.666667
    """

    def __init__(
        self,
        rb: RuleBase,
        *,
        aggregation: str | None = None,
        defuzzification: str | None = None,
        compiled: bool = True,
        threads: int = 1,
        max_error: float | None = None,
    ) -> None:
        m = rb.methods
        if max_error is not None and not (
            isinstance(max_error, (int, float))
            and not isinstance(max_error, bool)
            and math.isfinite(max_error)
            and max_error > 0
        ):
            raise EngineError(f"max_error must be a positive number, got {max_error!r}")
        if not isinstance(threads, int) or isinstance(threads, bool) or threads < 0:
            raise EngineError(f"threads must be an integer >= 0 (0 = all cores), got {threads!r}")
        self.threads = threads or (os.cpu_count() or 1)
        _check_choice("AND method", m.and_, AND_METHODS)
        _check_choice("OR method", m.or_, OR_METHODS)
        _check_choice("implication", m.implication, IMPLICATION_METHODS)
        _check_choice("out_of_range policy", m.out_of_range, OUT_OF_RANGE_POLICIES)
        self.aggregation = _check_choice(
            "aggregation", aggregation or m.aggregation, AGGREGATION_METHODS
        )
        self.defuzzification = _check_choice(
            "defuzzification", defuzzification or m.defuzzification, DEFUZZIFICATION_METHODS
        )
        if not rb.inputs:
            raise EngineError(f"rule base {rb.name!r} has no inputs")
        if not rb.outputs:
            raise EngineError(f"rule base {rb.name!r} has no outputs")
        if m.resolution < 2:
            raise EngineError(f"resolution must be >= 2, got {m.resolution}")
        self.rb = rb
        self.input_names = rb.input_names
        self.output_names = rb.output_names
        self._lo = np.array([float(v.range[0]) for v in rb.inputs])
        self._hi = np.array([float(v.range[1]) for v in rb.inputs])
        self._lo_list, self._hi_list = self._lo.tolist(), self._hi.tolist()
        self._no_clip = np.zeros(len(rb.inputs), dtype=np.int64)
        self._no_clip.flags.writeable = False
        self._raise_out_of_range = m.out_of_range == "error"
        self._memberships = _MembershipBlocks(rb.inputs)
        self._antecedents = _Antecedents(rb, self._memberships.column, self._memberships.n_terms)
        self._outputs = [
            _Output(
                rb,
                var,
                o,
                self.aggregation,
                self.defuzzification,
                compiled,
                self.threads,
                max_error,
            )
            for o, var in enumerate(rb.outputs)
        ]
        self.rule_labels = tuple(rule.label or f"rule {r}" for r, rule in enumerate(rb.rules))
        self._warned: set[str] = set()
        self.stats = EngineStats(
            clipped=dict.fromkeys(self.input_names, 0),
            defaulted=dict.fromkeys(self.output_names, 0),
        )
        self._point = self._compile_point()

    @property
    def modes(self) -> dict[str, str]:
        """How each output is defuzzified: ``additive``, ``exact``, ``maxima``,
        ``quadrature``, ``sampled`` or ``none`` (no rule reaches it)."""
        return {o.name: o.mode for o in self._outputs}

    @property
    def resolutions(self) -> dict[str, int | None]:
        """Samples of the output range used by each ``sampled`` output (None otherwise)."""
        return {o.name: o.resolution if o.mode == "sampled" else None for o in self._outputs}

    @property
    def backends(self) -> dict[str, str]:
        """What runs each output's mode: ``numba`` (the compiled kernel of
        :mod:`fuzzytune.engines._kernels`: exact, maxima and quadrature modes of trap/tri
        outputs, except probor with prod implication) or ``numpy``."""
        return {o.name: "numpy" if o._kernel is None else "numba" for o in self._outputs}

    # -- one live point -----------------------------------------------------------------
    def _compile_point(self) -> Callable[[list[float]], list[float] | None]:
        """The lean path for one in-range point: ``values (k,) -> outputs (m,)`` or None.

        The same arithmetic as the batch path (memberships, antecedents, each output's
        defuzzification), minus the batch bookkeeping: no chunking, no policies (the caller
        has checked that the point is finite and in range), no explain. Rule tables over
        gauss/trap/tri inputs are evaluated in plain Python floats (a handful of numpy calls
        cost more than the arithmetic of 25 rules), and ``sum`` + ``centroid`` outputs with
        trap/tri terms by their per-rule area/moment polynomials (for a rule table, summed
        per consequent term as power sums, :meth:`_table_point`). It returns None when an
        output's aggregate is empty; the caller then takes the full path (default, counters,
        warning).
        """
        python_firing = self._python_firing()
        numpy_firing = self.firing
        outputs = self._outputs
        direct: list[
            tuple[list[int] | None, list[float], list[float], list[float], list[float], list[float]]
            | None
        ] = []
        for out in outputs:
            if (
                out.mode == "additive"
                and not out.prod
                and not out.merge
                and not out._layer_cake_table()[0].shape[1]
            ):
                # sum + centroid, trap/tri sets with no breakpoint in h: per pair (rule, term)
                # A(h) = h (c1 + c2 h) and M(h) = h (c4 + h (c5 + c6 h)), summed in one pass
                s = out.n_sets
                pa, pm = out._poly_area, out._poly_moment
                coef = (
                    None if out._identity_pairs else out.pair_rule.tolist(),
                    pa[:s].tolist(),
                    pa[s : 2 * s].tolist(),
                    pm[:s].tolist(),
                    pm[s : 2 * s].tolist(),
                    pm[2 * s :].tolist(),
                )
                direct.append(coef)
            else:
                direct.append(None)
        asarray = np.asarray
        # memberships and weights are <= 1, so every firing strength is (no clamp needed)
        capped = bool(np.all(self._antecedents.weights <= 1.0))
        table = self._rule_table()
        memberships = self._python_memberships() if table is not None else None
        if memberships is not None and table is not None and all(c is not None for c in direct):
            return self._table_point(memberships, table, direct)
        if memberships is not None and table is not None:
            # a rule table feeding other outputs: its strengths in one comprehension
            pairs = list(zip(*table))
            table_memberships = memberships

            def table_firing(values: list[float]) -> list[float]:
                m = table_memberships(values)
                return [m[i] if m[i] < m[j] else m[j] for i, j in pairs]

            python_firing = table_firing

        # outputs run by the compiled kernel take the Python firing strengths straight to it
        # (one (1, S) array, a preallocated result): no batch dispatch
        kernel = _kernels().defuzzify_grouped if any(o._kernel for o in outputs) else None
        buffers = [np.empty(1) for _ in outputs]
        pair_rules = [None if o._identity_pairs else o.pair_rule.tolist() for o in outputs]
        array = np.array

        def point(values: list[float]) -> list[float] | None:
            h = python_firing(values) if python_firing is not None else None
            firing = None
            result = []
            for out, coef in zip(outputs, direct):
                if kernel is not None and out._kernel is not None and h is not None:
                    rules_of = pair_rules[out.index]
                    hs = h if rules_of is None else [h[r] for r in rules_of]
                    buf = buffers[out.index]
                    kernel(array([hs]), *out._kernel, buf)
                    v = float(buf[0])
                    if v != v:  # NaN: the aggregate is empty
                        if out.default is None:
                            return None
                        v = self._lean_default(out, not any(hs))
                    result.append(v)
                    continue
                if coef is not None and h is not None:
                    rules_of, c1, c2, c4, c5, c6 = coef
                    hs = h if rules_of is None else [h[r] for r in rules_of]
                    if not capped:
                        hs = [v if v < 1.0 else 1.0 for v in hs]
                    area = sum([v * (a1 + a2 * v) for v, a1, a2 in zip(hs, c1, c2)])
                    if not area > 0:
                        return None
                    moment = sum(
                        [v * (m1 + v * (m2 + m3 * v)) for v, m1, m2, m3 in zip(hs, c4, c5, c6)]
                    )
                    result.append(moment / area)
                    continue
                if firing is None:
                    firing = asarray([h]) if h is not None else numpy_firing(asarray([values]))
                value, empty = out.defuzzify(firing)
                if empty[0]:
                    if out.default is None:
                        return None
                    fired = firing if out._identity_pairs else firing[:, out.pair_rule]
                    result.append(self._lean_default(out, not fired.any()))
                    continue
                result.append(float(value[0]))
            return result

        return point

    def _lean_default(self, out: _Output, none_fired: bool) -> float:
        """The declared default of ``out`` for one live point with an empty aggregate, counted
        and logged as in the batch (:meth:`_count_defaults`)."""
        assert out.default is not None  # the caller checks
        self._count_defaults(out, 1, 1, int(none_fired))
        return out.default

    def _count_defaults(self, out: _Output, rows: int, n: int, rows_none: int) -> None:
        """Count ``rows`` of ``n`` points that returned ``out``'s default and log it: a warning
        once per engine and output (the tuner evaluates millions of points), then at debug
        level; every occurrence is counted in ``self.stats``."""
        self.stats.defaulted[out.name] += rows
        log = logger.debug if out.name in self._warned else logger.warning
        self._warned.add(out.name)
        log(
            "output %r: %d of %d points had an empty aggregate (%d with no rule fired);"
            " returned the declared default %g (counted in engine.stats.defaulted)",
            out.name,
            rows,
            n,
            rows_none,
            out.default,
        )

    @staticmethod
    def _table_point(
        memberships: Callable[[list[float]], list[float]],
        table: tuple[list[int], list[int]],
        direct: Sequence[
            tuple[list[int] | None, list[float], list[float], list[float], list[float], list[float]]
            | None
        ],
    ) -> Callable[[list[float]], list[float] | None]:
        """The lean path of a rule table (every rule ``a and b``, min AND, weight 1) whose
        outputs are all ``sum`` + ``centroid`` over trap/tri sets with one polynomial piece.

        The firing strength ``h = min(m_a, m_b) <= 1`` of each pair enters the output only
        through ``A(h) = c1 h + c2 h^2`` and ``M(h) = c4 h + c5 h^2 + c6 h^3``; pairs with the
        same coefficients (the rules that share a consequent term) are summed as power sums
        ``S_k = sum h^k`` first, so each pair costs one min and three additions.
        """
        first, second = table
        plans: list[list[tuple[float, float, float, float, float, list[tuple[int, int]]]]] = []
        for coef in direct:
            assert coef is not None  # the caller checked: every output is direct
            rules_of, c1, c2, c4, c5, c6 = coef
            rules = range(len(c1)) if rules_of is None else rules_of
            groups: dict[tuple[float, float, float, float, float], list[tuple[int, int]]] = {}
            for p, r in enumerate(rules):
                key = (c1[p], c2[p], c4[p], c5[p], c6[p])
                groups.setdefault(key, []).append((first[r], second[r]))
            plans.append([(*key, pairs) for key, pairs in groups.items()])

        def point(values: list[float]) -> list[float] | None:
            m = memberships(values)
            result = []
            for plan in plans:
                area = moment = 0.0
                for a1, a2, m1, m2, m3, pairs in plan:
                    s1 = s2 = s3 = 0.0
                    for i, j in pairs:
                        v = m[i]
                        u = m[j]
                        if u < v:
                            v = u
                        s1 += v
                        w = v * v
                        s2 += w
                        s3 += w * v
                    area += a1 * s1 + a2 * s2
                    moment += m1 * s1 + m2 * s2 + m3 * s3
                if not area > 0:
                    return None
                result.append(moment / area)
            return result

        return point

    def _python_memberships(self) -> Callable[[list[float]], list[float]] | None:
        """Membership columns of one point in plain Python (with the complements appended when
        a rule uses ``not``), or None when an input term is not gauss/trap/tri."""
        terms: list[tuple[int, str, tuple[float, ...]]] = []
        order = sorted(self._memberships.column.items(), key=lambda item: item[1])
        index = {v.name: i for i, v in enumerate(self.rb.inputs)}
        for (var_name, term_name), _col in order:
            term = self.rb.variable(var_name).term(term_name)
            i = index[var_name]
            if term.kind == "gauss":
                terms.append((i, "g", (float(term.params["mean"]), 1.0 / term.params["sigma"])))
            elif term.kind in PIECEWISE_LINEAR_KINDS:
                a, b, c, d = _corners(term)
                up = 1.0 / (b - a) if b > a else 0.0
                down = 1.0 / (d - c) if d > c else 0.0
                terms.append((i, "t", (a, b, c, d, up, down)))
            else:
                return None
        uses_not = self._antecedents.uses_not
        exp = math.exp

        def mixed(values: list[float]) -> list[float]:
            m = []
            for i, kind, p in terms:
                x = values[i]
                if kind == "g":
                    z = (x - p[0]) * p[1]
                    m.append(exp(-0.5 * z * z))
                else:
                    a, b, c, d, up, down = p
                    if b <= x <= c:
                        m.append(1.0)
                    elif x <= a or x >= d:
                        m.append(0.0)
                    elif x < b:
                        m.append((x - a) * up)
                    else:
                        m.append((d - x) * down)
            if uses_not:
                m += [1.0 - v for v in m]
            return m

        # exp(-0.5 ((x - mean) / sigma)^2) = exp(-z z) with z = (x - mean) sqrt(0.5) / sigma
        gauss = [(i, p[0], p[1] * math.sqrt(0.5)) for i, kind, p in terms if kind == "g"]

        def gauss_only(values: list[float]) -> list[float]:
            m = [exp(-(z := (values[i] - mu) * k) * z) for i, mu, k in gauss]
            if uses_not:
                m += [1.0 - v for v in m]
            return m

        return gauss_only if len(gauss) == len(terms) else mixed

    def _rule_table(self) -> tuple[list[int], list[int]] | None:
        """The two literal columns of every rule when each rule is ``a and b`` under the min
        AND with weight 1 (a rule table), else None."""
        ante = self._antecedents
        if ante._general or ante.and_prod or not ante.unit_weights:
            return None
        first, second = [0] * ante.n_rules, [0] * ante.n_rules
        for op, rule_idx, idx in ante._groups:
            if op != "and" or idx.shape[1] != 2:
                return None
            for r, (a, b) in zip(rule_idx.tolist(), idx.tolist()):
                first[r], second[r] = a, b
        return first, second

    def _python_firing(self) -> Callable[[list[float]], list[float]] | None:
        """Firing strengths of one point in plain Python, or None when the rule base has
        other input kinds than gauss/trap/tri or rules that are not flat and/or of literals."""
        ante = self._antecedents
        if ante._general:
            return None
        memberships = self._python_memberships()
        if memberships is None:
            return None
        rules: list[tuple[bool, list[int], float]] = [(True, [], 1.0)] * ante.n_rules
        for op, rule_idx, idx in ante._groups:
            for r, lits in zip(rule_idx.tolist(), idx.tolist()):
                rules[r] = (op == "and", lits, float(ante.weights[r]))
        and_prod, or_probor = ante.and_prod, ante.or_probor
        weights = ante.weights.tolist()
        unit = ante.unit_weights
        # the rule-table case: every rule "a and b" with the min AND
        pairs_min = None
        if all(conj and len(lits) == 2 for conj, lits, _ in rules) and not and_prod:
            pairs_min = ([lits[0] for _, lits, _ in rules], [lits[1] for _, lits, _ in rules])

        def firing(values: list[float]) -> list[float]:
            m = memberships(values)
            if pairs_min is not None:
                get = m.__getitem__
                out = list(map(min, map(get, pairs_min[0]), map(get, pairs_min[1])))
                return out if unit else [v * w for v, w in zip(out, weights)]
            out = []
            for conj, lits, w in rules:
                v = m[lits[0]]
                for j in lits[1:]:
                    u = m[j]
                    if conj:
                        v = v * u if and_prod else (v if v < u else u)
                    else:
                        v = v + u - v * u if or_probor else (v if v > u else u)
                out.append(v * w)
            return out

        return firing

    def step(self, **inputs: float) -> float:
        """One live point by input name -> the single output (the controller's call).

        ``engine.step(zncc=0.62, depth=1.3) -> float``: the same value as
        ``evaluate({...})[name]`` through a lean path (no batch bookkeeping); the policies
        (NaN/inf refused, out-of-range clipped or refused, empty aggregate -> declared
        default) are the same. Raises :class:`~fuzzytune.errors.EngineError` for a rule
        base with several outputs (use :meth:`evaluate`), a missing or unknown name, or a
        non-number.
        """
        if len(self._outputs) != 1:
            raise EngineError(
                f"step() returns one output but {self._where()} has {len(self._outputs)} "
                f"({', '.join(self.output_names)}); use evaluate()"
            )
        values = self._lean_values(inputs)
        if values is not None:
            out = self._point(values)
            if out is not None:
                self.stats.points += 1
                return out[0]
        return self.evaluate(dict(inputs))[self.output_names[0]]

    def _lean_values(self, inputs: Mapping[str, Any]) -> list[float] | None:
        """The input values in order when the lean path applies (every name once, plain
        finite numbers inside their ranges), else None (the full path decides)."""
        if len(inputs) != len(self.input_names):
            return None
        try:
            values = [inputs[n] for n in self.input_names]
        except KeyError:
            return None
        for v, lo, hi in zip(values, self._lo_list, self._hi_list):
            if not ((type(v) is float or type(v) is int) and lo <= v <= hi):
                return None
        return values

    # -- inputs -----------------------------------------------------------------------
    def _where(self) -> str:
        src = f" ({self.rb.source})" if self.rb.source else ""
        return f"rule base {self.rb.name!r}{src}"

    def _to_matrix(self, inputs: object) -> tuple[FloatArray, str, Any]:
        """Inputs in any accepted form -> (X (n, k) float64, output form, DataFrame index)."""
        names = self.input_names
        pd = sys.modules.get("pandas")
        if pd is not None and isinstance(inputs, pd.DataFrame):
            missing = [c for c in names if c not in inputs.columns]
            if missing:
                raise EngineError(
                    f"DataFrame lacks input column(s) {', '.join(missing)} needed by "
                    f"{self._where()} (inputs: {', '.join(names)})"
                )
            try:
                x = inputs.loc[:, list(names)].to_numpy(dtype=np.float64)
            except (TypeError, ValueError):
                raise EngineError(
                    f"DataFrame input columns {', '.join(names)} must be numeric"
                ) from None
            return x, "frame", inputs.index
        if isinstance(inputs, Mapping):
            unknown = [str(key) for key in inputs if key not in names]
            missing = [c for c in names if c not in inputs]
            if unknown or missing:
                parts = []
                if missing:
                    parts.append(f"missing input(s) {', '.join(missing)}")
                if unknown:
                    parts.append(f"unknown input(s) {', '.join(unknown)}")
                raise EngineError(
                    f"{'; '.join(parts)} for {self._where()}; inputs: {', '.join(names)}"
                )
            values = [inputs[c] for c in names]
            if all(type(val) in (float, int) for val in values):
                return np.array([values], dtype=np.float64), "scalar", None
            arrays = []
            for c, val in zip(names, values):
                try:
                    raw = np.asarray(val)
                    if raw.dtype.kind not in "biuf":  # no strings, None, objects, complex
                        raise TypeError
                    arr = raw.astype(np.float64, copy=False)
                except (TypeError, ValueError):
                    raise EngineError(
                        f"input {c!r} must be numeric (a number or an array of numbers), "
                        f"got {val!r:.60}"
                    ) from None
                if arr.ndim > 1:
                    raise EngineError(
                        f"input {c!r} must be a scalar or 1-D array, got shape {arr.shape}"
                    )
                arrays.append(arr)
            scalar = all(arr.ndim == 0 for arr in arrays)
            try:
                cols = np.broadcast_arrays(*(np.atleast_1d(arr) for arr in arrays))
            except ValueError:
                shapes = ", ".join(f"{c}: {arr.shape}" for c, arr in zip(names, arrays))
                raise EngineError(f"input arrays have different lengths ({shapes})") from None
            return np.stack(cols, axis=1), "scalar" if scalar else "dict", None
        try:
            x = np.asarray(inputs, dtype=np.float64)
        except (TypeError, ValueError):
            raise EngineError(
                f"inputs must be a mapping, a 2-D array or a DataFrame, got {type(inputs).__name__}"
            ) from None
        if x.ndim != 2 or x.shape[1] != len(names):
            raise EngineError(
                f"array input must have shape (n, {len(names)}) with columns "
                f"{', '.join(names)}; got shape {x.shape}"
            )
        return x, "dict", None

    def _apply_policies(self, x: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """Refuse NaN/inf, clip or refuse out-of-range values; return (X, clipped count (k,))."""
        if x.shape[0] == 1:
            # one point (the controller's case): plain Python is cheaper than six ufunc calls
            row = x[0].tolist()
            if all(lo <= v <= hi for v, lo, hi in zip(row, self._lo_list, self._hi_list)):
                return x, self._no_clip
        if not math.isfinite(float(x.sum())) and not np.isfinite(x).all():
            bad = ~np.isfinite(x)
            row, col = (int(i) for i in np.argwhere(bad)[0])
            total = int(bad.sum())
            more = f" ({total - 1} more non-finite values)" if total > 1 else ""
            raise EngineError(
                f"input {self.input_names[col]!r} is {x[row, col]} at row {row}{more}; "
                f"{self._where()} needs finite inputs"
            )
        clipped = np.minimum(np.maximum(x, self._lo), self._hi)
        out = clipped != x
        if not out.any():
            return x, self._no_clip
        if self._raise_out_of_range:
            row, col = (int(i) for i in np.argwhere(out)[0])
            total = int(out.sum())
            more = f" ({total - 1} more out-of-range values)" if total > 1 else ""
            raise EngineError(
                f"input {self.input_names[col]!r} = {x[row, col]:g} at row {row} is outside "
                f"its range [{self._lo[col]:g}, {self._hi[col]:g}]{more}; "
                f"{self._where()} has out_of_range = 'error'"
            )
        return clipped, out.sum(axis=0)

    # -- evaluation -------------------------------------------------------------------
    def firing(self, x: FloatArray) -> FloatArray:
        """Firing strengths, X (n, k) already checked -> (n, n_rules)."""
        return self._antecedents(self._memberships(x))

    def memberships(self, x: FloatArray) -> dict[tuple[str, str], FloatArray]:
        """Input-term memberships, X (n, k) -> {(input, term): (n,)}, each in [0, 1]."""
        m = self._memberships(np.asarray(x, dtype=np.float64))
        return {key: m[:, col] for key, col in self._memberships.column.items()}

    def _run(
        self, x: FloatArray, keep_firing: bool = False
    ) -> tuple[FloatArray, FloatArray | None, np.ndarray, np.ndarray | None]:
        x, clipped = self._apply_policies(x)
        n = x.shape[0]
        n_out = len(self._outputs)
        if n <= _CHUNK_ROWS:
            firing = self.firing(x)
            results = [out.defuzzify(firing) for out in self._outputs]
            values = [r[0] for r in results]
            empties = [r[1] for r in results]
        else:
            parts: list[FloatArray] = []
            chunks = []
            for s in range(0, n, _CHUNK_ROWS):
                f = self.firing(x[s : s + _CHUNK_ROWS])
                chunks.append([out.defuzzify(f) for out in self._outputs])
                if keep_firing:
                    parts.append(f)
            firing = np.concatenate(parts) if keep_firing else None  # type: ignore[assignment]
            values = [np.concatenate([c[o][0] for c in chunks]) for o in range(n_out)]
            empties = [np.concatenate([c[o][1] for c in chunks]) for o in range(n_out)]
        y = np.empty((n, n_out))
        defaulted = None
        for out in self._outputs:
            value, empty = values[out.index], empties[out.index]
            if empty.any():
                rows = np.flatnonzero(empty)
                none_fired = out.none_fired(self.firing(x[rows]))
                rows_none = int(none_fired.sum())
                if out.default is None:
                    row = int(rows[0])
                    more = f" (and {len(rows) - 1} more rows)" if len(rows) > 1 else ""
                    why = (
                        "no rule fired"
                        if none_fired[0]
                        else f"the {out.aggregation}-aggregated set is empty"
                    )
                    raise EngineError(
                        f"output {out.name!r}: {why} at row {row}{more} and no default is "
                        f"declared in {self._where()} (set outputs.{out.name}.default)"
                    )
                value[rows] = out.default
                if defaulted is None:
                    defaulted = np.zeros((n, n_out), dtype=bool)
                defaulted[:, out.index] = empty
                self._count_defaults(out, len(rows), n, rows_none)
            y[:, out.index] = value
        self.stats.points += n
        if clipped is not self._no_clip and clipped.any():
            for name, count in zip(self.input_names, clipped):
                self.stats.clipped[name] += int(count)
            logger.debug("clipped out-of-range inputs: %s", dict(zip(self.input_names, clipped)))
        return y, firing, clipped, defaulted

    def evaluate_array(self, x: FloatArray) -> FloatArray:
        """Hot path: ``X (n, k)`` float64 in ``rb.input_names`` order -> ``Y (n, m)``.

        Policies (NaN/inf, out of range, empty aggregate) apply as in :meth:`evaluate`.
        """
        try:
            arr = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError):
            raise EngineError(
                f"evaluate_array needs a numeric array of shape (n, {len(self.input_names)}), "
                f"got {type(x).__name__}"
            ) from None
        if arr.ndim != 2 or arr.shape[1] != len(self.input_names):
            raise EngineError(
                f"evaluate_array needs shape (n, {len(self.input_names)}), got {arr.shape}"
            )
        return self._run(arr)[0]

    def evaluate(self, inputs: object, *, explain: bool = False) -> Any:
        """Evaluate the rule base.

        Parameters
        ----------
        inputs : mapping, ndarray or DataFrame
            ``{name: scalar or (n,) array}`` (scalars broadcast), an ``(n, k)`` array in
            ``rb.input_names`` order, or a DataFrame with those columns (others ignored).
        explain : bool
            Also return an :class:`Explanation`.

        Returns
        -------
        dict or DataFrame, or (that, Explanation)
            ``{output: float}`` for all-scalar mapping input, ``{output: (n,) array}`` for
            arrays, a DataFrame (same index) for a DataFrame.

        Raises
        ------
        EngineError
            Non-finite input (names the input and row), out-of-range input under
            ``out_of_range = "error"``, or an empty aggregate with no declared default.
        """
        if not explain and type(inputs) is dict:
            values = self._lean_values(inputs)
            if values is not None:
                point_y = self._point(values)
                if point_y is not None:
                    self.stats.points += 1
                    return dict(zip(self.output_names, point_y))
        x, form, index = self._to_matrix(inputs)
        y, firing, clipped, defaulted = self._run(x, keep_firing=explain)
        if form == "scalar":
            result: Any = {name: float(y[0, o]) for o, name in enumerate(self.output_names)}
        elif form == "frame":
            import pandas as pd

            result = pd.DataFrame(y, index=index, columns=list(self.output_names))
        else:
            result = {name: y[:, o] for o, name in enumerate(self.output_names)}
        if not explain:
            return result
        assert firing is not None  # _run(keep_firing=True) returns it
        universe, aggregate = {}, {}
        for out in self._outputs:
            universe[out.name] = out.universe
            if out.n_pairs:
                aggregate[out.name] = out.aggregate_on_universe(out.set_strengths(firing))
            else:
                aggregate[out.name] = np.zeros((x.shape[0], out.resolution))
        explanation = Explanation(
            rule_labels=self.rule_labels,
            firing=firing,
            universe=universe,
            aggregate=aggregate,
            no_rule_fired=cast(np.ndarray, ~(firing > 0).any(axis=1)),  # 2-D -> 1-D array
            defaulted={
                name: (np.zeros(x.shape[0], dtype=bool) if defaulted is None else defaulted[:, o])
                for o, name in enumerate(self.output_names)
            },
            clipped={name: int(c) for name, c in zip(self.input_names, clipped)},
        )
        return result, explanation


# one-shot evaluate(): built engines by rule-base CONTENT (RuleBase equality), LRU-bounded
_ENGINE_CACHE_SIZE = 32
_engine_cache: OrderedDict[tuple[Any, ...], FastEngine] = OrderedDict()
# identity shortcut in front of it: id(rb) -> (weak reference, parameter snapshot, key). The
# weak reference proves the id still names the same object (ids are reused after garbage
# collection); the snapshot of every term's parameter values proves its (mutable) params
# mappings were not edited since; everything else in a RuleBase is immutable.
_identity_cache: dict[
    int,
    tuple[
        weakref.ref[RuleBase],
        tuple[list[Mapping[str, float]], list[dict[str, float]]],
        tuple[Any, ...],
        weakref.ref[FastEngine],
    ],
] = {}
_cache_lock = threading.Lock()


def _params_of(rb: RuleBase) -> list[Mapping[str, float]]:
    return [t.params for v in rb.inputs + rb.outputs for t in v.terms]


def cached_engine(
    rb: RuleBase, *, aggregation: str | None = None, defuzzification: str | None = None
) -> FastEngine:
    """The engine for ``rb`` (and the method overrides), built once per rule-base content.

    Two equal rule bases (same variables, terms, rules and methods; ``source`` and line
    numbers do not count) share one engine; a rule base that differs in any of those gets
    its own, including one whose terms' ``params`` mappings were edited in place. At most
    ``_ENGINE_CACHE_SIZE`` engines are kept (least recently used dropped first). The
    engines' ``stats`` counters accumulate over every call that shares them.
    """
    methods = (aggregation, defuzzification)
    ident = _identity_cache.get(id(rb))
    if ident is not None and ident[0]() is rb and ident[2] == methods:
        # the engine is weakly held here: alive only while the LRU cache keeps it
        # the params mappings themselves (the same objects while rb is) against copies
        # taken when the engine was built: one C-level list comparison
        live, copies = ident[1]
        engine = ident[3]() if live == copies else None
        if engine is not None:
            return engine
    key = (rb, aggregation, defuzzification)
    with _cache_lock:
        engine = _engine_cache.get(key)
        if engine is not None:
            _engine_cache.move_to_end(key)
    if engine is None:
        engine = FastEngine(rb, aggregation=aggregation, defuzzification=defuzzification)
        with _cache_lock:
            _engine_cache[key] = engine
            while len(_engine_cache) > _ENGINE_CACHE_SIZE:
                _engine_cache.popitem(last=False)
    rid = id(rb)
    try:
        # rid is never rebound here, so the closure sees this value (mypy cannot type a
        # lambda with a default argument as the one-argument callback)
        ref = weakref.ref(rb, lambda _r: _identity_cache.pop(rid, None))
    except TypeError:  # pragma: no cover - a RuleBase subclass without weak references
        return engine
    live = _params_of(rb)
    snapshot = (live, [dict(p) for p in live])
    _identity_cache[rid] = (ref, snapshot, methods, weakref.ref(engine))
    return engine


def evaluate(
    rb: RuleBase,
    inputs: object,
    *,
    explain: bool = False,
    aggregation: str | None = None,
    defuzzification: str | None = None,
) -> Any:
    """One-shot convenience: ``FastEngine(rb, **overrides).evaluate(inputs)``, with the built
    engine cached per rule-base content (:func:`cached_engine`).

    Examples
    --------
    >>> from fuzzytune.spec.model import Is, Rule, RuleBase, Term, Variable
    >>> every = Term("any", "trap", {"a": 0, "b": 0, "c": 1, "d": 1})
    >>> x = Variable("x", (0.0, 1.0), terms=(every,))
    >>> y = Variable("y", (0.0, 4.0), terms=(Term("mid", "tri", {"a": 1, "b": 2, "c": 3}),))
    >>> rb = RuleBase("one", (x,), (y,), (Rule(Is("x", "any"), (("y", "mid"),)),))
    >>> evaluate(rb, {"x": 0.5})
    {'y': 2.0}
    """
    engine = cached_engine(rb, aggregation=aggregation, defuzzification=defuzzification)
    return engine.evaluate(inputs, explain=explain)
