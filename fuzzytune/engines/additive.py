"""The additive mode: ``sum`` aggregation + ``centroid`` in closed form (exact, no sweep).

The moments of a sum are the sums of the moments, so each implied set is integrated on its
own. Under ``min`` implication a piecewise-linear set (trap/tri/pwl: a point list, cut to
the output range) clipped at h has, by the layer-cake formula, ``A(h) = int_0^h len{mu >= s}
ds`` and ``M(h) = int_0^h sum (R^2 - L^2) / 2 ds`` over the intervals ``[L(s), R(s)]`` of the
level set: on each linear piece of mu the part at or above s has one end fixed and the other
linear in s, so between the static breakpoints (every point's y, and mu at the range ends)
A and M are exact polynomials in h (degrees 2 and 3), tabulated once. Under ``prod``
implication ``A = h A_t``, ``M = h M_t`` with each term's area and moment computed once
(closed form for piecewise-linear terms, a 20001-point trapezoid rule for other kinds).
This is the only implementation of the mode (the compiled kernel is not used for it); the
live path (:mod:`fuzzytune.engines.live`) evaluates the same tables in Python floats.
"""

from __future__ import annotations

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.firing import corners, term_points
from fuzzytune.rulebase.mf_kinds import evaluate_term
from fuzzytune.rulebase.model import Term

__all__ = ["AdditiveMoments"]

# Samples used once per term to integrate a non-piecewise-linear term (prod + sum + centroid).
_QUADRATURE_POINTS = 20001


def _range_pieces(
    points: list[tuple[float, float]], lo: float, hi: float
) -> list[tuple[float, float, float, float, float, float]]:
    """The linear pieces of a point list on ``[lo, hi]`` (the first y held to the left of the
    first point, the last y to the right of the last): ``(u, v, yu, yv, x0, w)`` with ``u <
    v`` inside the range, the degrees ``yu``, ``yv`` at its ends and, on a sloped piece, where
    its line meets a level s: ``x(s) = x0 + s w`` (the whole line, anchored at its lower end:
    a trap's feet exactly)."""
    pieces = []
    (x_first, y_first), (x_last, y_last) = points[0], points[-1]
    if min(x_first, hi) > lo:
        pieces.append((lo, min(x_first, hi), y_first, y_first, 0.0, 0.0))
    for (xa, ya), (xb, yb) in zip(points, points[1:]):
        u, v = max(xa, lo), min(xb, hi)
        if not v > u:
            continue
        if ya == yb:
            pieces.append((u, v, ya, ya, 0.0, 0.0))
            continue
        slope = (yb - ya) / (xb - xa)
        yu = ya if u == xa else ya + (u - xa) * slope
        yv = yb if v == xb else ya + (v - xa) * slope
        w = (xb - xa) / (yb - ya)
        x0 = xa - ya * w if yb > ya else xb - yb * w
        pieces.append((u, v, yu, yv, x0, w))
    if hi > max(x_last, lo):
        pieces.append((max(x_last, lo), hi, y_last, y_last, 0.0, 0.0))
    return pieces


def level_set_pieces(
    points: list[tuple[float, float]], lo: float, hi: float
) -> list[tuple[float, ...]]:
    """Pieces in s in [0, 1] on which the level set ``{x in [lo, hi]: mu(x) >= s}`` of a
    piecewise-linear term has a total length ``e0 + e1 s`` and a total ``sum (R^2 - L^2) / 2 =
    q0 + q1 s + q2 s^2`` over its intervals (each linear piece of mu contributes its part at
    or above s: the whole piece, nothing, or ``[x(s), v]`` rising / ``[u, x(s)]`` falling).

    Returns ``[(s0, A(s0), M(s0), e0, e1, q0, q1, q2), ...]`` and a last entry
    ``(1, A(1), M(1))``; ``A``/``M`` are the area/moment of ``min(s, mu)`` on the range.
    """
    pieces = _range_pieces(points, lo, hi)
    cuts = {0.0, 1.0}
    for _, _, yu, yv, _, _ in pieces:
        cuts.update(y for y in (yu, yv) if 0.0 < y < 1.0)
    edges = sorted(cuts)
    table: list[tuple[float, ...]] = []
    area = moment = 0.0
    for s0, s1 in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (s0 + s1)
        e0 = e1 = q0 = q1 = q2 = 0.0
        for u, v, yu, yv, x0, w in pieces:
            if mid <= min(yu, yv):  # the whole piece
                e0 += v - u
                q0 += 0.5 * (v * v - u * u)
            elif mid < max(yu, yv):  # sloped: one end x(s) = x0 + s w, clamped to [u, v]
                c0, c1 = x0, w
                xm = c0 + c1 * mid
                if xm <= u or xm >= v:  # round-off at a cut: the end is fixed here
                    c0, c1 = (u if xm <= u else v), 0.0
                if yv > yu:  # rising: [x(s), v]
                    e0 += v - c0
                    e1 -= c1
                    q0 += 0.5 * (v * v - c0 * c0)
                    q1 -= c0 * c1
                    q2 -= 0.5 * c1 * c1
                else:  # falling: [u, x(s)]
                    e0 += c0 - u
                    e1 += c1
                    q0 += 0.5 * (c0 * c0 - u * u)
                    q1 += c0 * c1
                    q2 += 0.5 * c1 * c1
        table.append((s0, area, moment, e0, e1, q0, q1, q2))
        area += e0 * (s1 - s0) + 0.5 * e1 * (s1 * s1 - s0 * s0)
        moment += q0 * (s1 - s0) + 0.5 * q1 * (s1 * s1 - s0 * s0) + q2 * (s1**3 - s0**3) / 3.0
    table.append((1.0, area, moment))
    return table


def trap_level_set_pieces(
    a: float, b: float, c: float, d: float, lo: float, hi: float
) -> list[tuple[float, ...]]:
    """:func:`level_set_pieces` of trap(a, b, c, d), the two-sided closed form: the clamped
    level set is one interval ``L = clip(a + s (b - a), lo, hi)``, ``R = clip(d - s (d - c),
    lo, hi)``, linear in s between the levels where an edge crosses a range end. The same
    table as the point-list form to round-off, operation for operation the formulas trap/tri
    outputs have always used (so their results stay bit for bit what they were)."""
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
        raw = start + sign * w * (0.5 * (s0 + s1))
        if raw <= lo:
            return lo, 0.0
        if raw >= hi:
            return hi, 0.0
        return start, sign * w

    table: list[tuple[float, ...]] = []
    area = moment = 0.0
    for s0, s1 in zip(edges[:-1], edges[1:]):
        l0, l1 = line(a, wl, 1.0, s0, s1)
        r0, r1 = line(d, wr, -1.0, s0, s1)
        e0, e1 = r0 - l0, r1 - l1
        q0 = 0.5 * (r0 * r0 - l0 * l0)
        q1 = r0 * r1 - l0 * l1
        q2 = 0.5 * (r1 * r1 - l1 * l1)
        table.append((s0, area, moment, e0, e1, q0, q1, q2))
        area += e0 * (s1 - s0) + 0.5 * e1 * (s1 * s1 - s0 * s0)
        moment += q0 * (s1 - s0) + 0.5 * q1 * (s1 * s1 - s0 * s0) + q2 * (s1**3 - s0**3) / 3.0
    table.append((1.0, area, moment))
    return table


def term_level_set_pieces(term: Term, lo: float, hi: float) -> list[tuple[float, ...]]:
    """The level-set table of one trap/tri/pwl term on ``[lo, hi]``: trap/tri by
    :func:`trap_level_set_pieces`, a pwl by :func:`level_set_pieces` of its points."""
    if term.kind in ("trap", "tri"):
        return trap_level_set_pieces(*corners(term), lo, hi)
    return level_set_pieces(term_points(term), lo, hi)


class AdditiveMoments:
    """Total area and first moment of an output's implied sets, ``h (n, S) -> 2 x (n,)``.

    Parameters
    ----------
    terms : tuple of Term
        The output's terms; ``set_term[s]`` is the term of implied set s.
    set_term : ndarray of int, shape (S,)
    lo, hi : float
        The output range (parts of a term outside it do not count).
    prod : bool
        Implication ``prod`` (else ``min``).
    piecewise_linear : bool
        Every used term is trap/tri/pwl (required for ``min`` implication).
    """

    def __init__(
        self,
        terms: tuple[Term, ...],
        set_term: np.ndarray,
        lo: float,
        hi: float,
        prod: bool,
        piecewise_linear: bool,
    ) -> None:
        self.terms, self.set_term = terms, set_term
        self.lo, self.hi, self.prod = lo, hi, prod
        self.piecewise_linear = piecewise_linear
        self._static: tuple[FloatArray, FloatArray] | None = None
        #: one polynomial piece per set (no breakpoint in h): the lean path sums them directly
        self.single_piece = False
        self.poly_area = np.zeros(0)
        self.poly_moment = np.zeros(0)
        if not prod:
            self._build_layer_cake()

    def moments(self, h: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Area and moment over [lo, hi] of the implied sets with strengths h (n, S)."""
        if self.prod:
            area_t, moment_t = self._per_term()
            return h @ area_t, h @ moment_t
        hk = np.minimum(h, 1.0)
        if not self.single_piece:
            piece = (hk[:, :, None] > self._breaks).sum(axis=2) + self._piece_offset
            c = self._coef[piece]  # (n, S, 7)
            area = c[..., 0] + hk * (c[..., 1] + hk * c[..., 2])
            moment = c[..., 3] + hk * (c[..., 4] + hk * (c[..., 5] + hk * c[..., 6]))
            return area.sum(axis=1), moment.sum(axis=1)
        # one piece: A = c1 h + c2 h^2, M = c4 h + c5 h^2 + c6 h^3 (A(0) = M(0) = 0)
        hk2 = hk * hk
        powers = np.concatenate([hk, hk2, hk2 * hk], axis=1)  # (n, 3 S)
        # two matrix-vector products: BLAS handles (n, 3S) @ (3S, 2) far worse than gemv
        return powers @ self.poly_area, powers @ self.poly_moment

    def _per_term(self) -> tuple[FloatArray, FloatArray]:
        """Area and first moment of each set's term on [lo, hi] (for prod implication)."""
        if self._static is None:
            if self.piecewise_linear:
                ends = [
                    term_level_set_pieces(self.terms[j], self.lo, self.hi)[-1]
                    for j in self.set_term
                ]
                self._static = np.array([e[1] for e in ends]), np.array([e[2] for e in ends])
            else:
                x = np.linspace(self.lo, self.hi, _QUADRATURE_POINTS)
                dx = np.diff(x)
                areas, moments = [], []
                for j in self.set_term:
                    y = evaluate_term(self.terms[j], x)
                    areas.append(float(np.sum(0.5 * dx * (y[:-1] + y[1:]))))
                    m = dx * (x[:-1] * (2 * y[:-1] + y[1:]) + x[1:] * (y[:-1] + 2 * y[1:]))
                    moments.append(float(np.sum(m)) / 6.0)
                self._static = np.array(areas), np.array(moments)
        return self._static

    def _build_layer_cake(self) -> None:
        """Static tables of :meth:`moments` under min implication (once, O(S))."""
        lo, hi = self.lo, self.hi
        # one table per distinct term (rules share terms), gathered per implied set
        unique, inverse = np.unique(self.set_term, return_inverse=True)
        all_pieces = [term_level_set_pieces(self.terms[j], lo, hi) for j in unique]
        n_breaks = max((len(p) for p in all_pieces), default=2) - 2
        breaks = np.full((len(unique), n_breaks), np.inf)
        coef = np.zeros((len(unique), n_breaks + 1, 7))
        for k, pieces in enumerate(all_pieces):
            # pieces: [(s_start, A(s_start), M(s_start), e0, e1, q0, q1, q2), ..., (1, A1, M1)]
            for j, (s0, a0, m0, e0, e1, q0, q1, q2) in enumerate(pieces[:-1]):
                if j:
                    breaks[k, j - 1] = s0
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
            self._breaks, self._coef = breaks[inverse], coef.reshape(-1, 7)
        else:
            # rows h (S), h^2 (S), h^3 (S); columns area, moment
            c = coef[inverse, 0]
            self.single_piece = True
            self.poly_area = np.concatenate([c[:, 1], c[:, 2], np.zeros(len(c))])
            self.poly_moment = np.concatenate([c[:, 4], c[:, 5], c[:, 6]])
