"""The additive mode: ``sum`` aggregation + ``centroid`` in closed form (exact, no sweep).

The moments of a sum are the sums of the moments, so each implied set is integrated on its
own. Under ``min`` implication a trap/tri set clipped at h has, by the layer-cake formula,
``A(h) = int_0^h len{mu >= s} ds`` and ``M(h) = int_0^h (R(s)^2 - L(s)^2) / 2 ds`` where the
level set ``[L(s), R(s)]`` (clamped to the output range) is linear in s between static
breakpoints: A and M are exact piecewise polynomials in h (degrees 2 and 3), tabulated once.
Under ``prod`` implication ``A = h A_t``, ``M = h M_t`` with each term's area and moment
computed once (closed form for trap/tri, a 20001-point trapezoid rule for other kinds).
This is the only implementation of the mode (the compiled kernel is not used for it); the
live path (:mod:`fuzzytune.engines.live`) evaluates the same tables in Python floats.
"""

from __future__ import annotations

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.firing import corners
from fuzzytune.rulebase.mf_kinds import evaluate_term
from fuzzytune.rulebase.model import Term

__all__ = ["AdditiveMoments"]

# Samples used once per term to integrate a non-piecewise-linear term (prod + sum + centroid).
_QUADRATURE_POINTS = 20001


def level_set_pieces(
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
        Every used term is trap/tri (required for ``min`` implication).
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
                    level_set_pieces(*corners(self.terms[j]), self.lo, self.hi)[-1]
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
        all_pieces = [level_set_pieces(*corners(self.terms[j]), lo, hi) for j in unique]
        n_breaks = max((len(p) for p in all_pieces), default=2) - 2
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
            self._breaks, self._coef = breaks[inverse], coef.reshape(-1, 7)
        else:
            # rows h (S), h^2 (S), h^3 (S); columns area, moment
            c = coef[inverse, 0]
            self.single_piece = True
            self.poly_area = np.concatenate([c[:, 1], c[:, 2], np.zeros(len(c))])
            self.poly_moment = np.concatenate([c[:, 4], c[:, 5], c[:, 6]])
