"""Compiled per-point defuzzification of piecewise-linear outputs (the only module importing numba).

**The engine's only exact implementation** of the aggregation sweeps, envelopes, closed forms
and tie rules: ``max``, ``min``, ``sum`` and ``probor`` under ``min`` and ``prod``
implication, for all five defuzzifiers (``sum`` + ``centroid`` has its closed form in
:mod:`fuzzytune.engines.additive`). Without numba nothing here runs: the engine samples
those outputs instead (:mod:`fuzzytune.engines.sampled`, stated bound one sample step).
``docs/engine.md`` ("The compiled kernel") has the derivation; in short:

* Rules are **grouped per consequent term**. For the rules r of term t with strengths ``H_r``
  (sorted once per point, O(R log R)), the term's share of the aggregate is a function of the
  term's membership ``m = mu_t(x)`` alone: ``sum_r min(H_r, m) = PS[j] + (k - j) m`` and
  ``log prod_r (1 - min(H_r, m)) = LS[j] + (k - j) log(1 - m)``, where ``j`` levels are
  ``<= m`` and PS/LS are prefix sums of the sorted levels (``max``/``min`` keep one level,
  the largest/smallest strength; ``prod`` a weight W with share ``W m``; ``probor`` under
  ``prod`` keeps one factor ``1 - H_r m`` per rule, H_r folded into the factor's slope and
  clamp).
* Every term is a **point list** (pwl: its points, steps allowed, the first y held to the
  left and the last to the right; trap/tri: ``(a, 0), (b, 1), (c, 1), (d, 0)``). The output
  range is cut at every point's x (static knots): inside one static interval each term's
  membership is one line, rising, flat or falling (:func:`piece_table`, once per output:
  terms that are 0 there have no entry and are not visited), written from its foot f (where
  the line is 0) as ``mu = |x - f| s`` (a trap's corner a or d: no cancellation). Each
  term's level pointer ``j`` moves monotonically: the clip points ``f + H / s`` (rising) /
  ``f - H / s`` (falling) arrive already sorted and are merged on the fly; a plateau at y
  clips the levels up to y. Between two consecutive clip points each share is linear in
  x (``max``/``min``/``sum``) or ``(1 - mu)^K`` (probor).
* Per segment: ``sum`` adds the linear shares; ``max``/``min`` walk the upper/lower envelope
  of the shares (O(active^2) per segment, active = terms covering it); the result is a list
  of linear pieces, defuzzified exactly (centroid and bisector in closed form, maxima with
  the ``MAX_RTOL``/``TIE_XTOL`` tie rules of :mod:`fuzzytune.engines.fast`). ``probor``
  keeps per segment the constant and the sloped factors, evaluated in products where the
  aggregate is large enough (the row is redone in logs otherwise), integrates by
  Gauss-Legendre with as many nodes as the segment's degree needs (at most 6: exact up to
  degree 10), finds the bisector by bracketed Newton steps and the maxima at segment ends
  (``1 - probor`` is log-concave there), cut in closed form or by regula falsi.

Cost per point: O(R log R) for the sort, O(E * active) for E clip points, plus, for probor,
O(segments * nodes * sloped terms) transcendental calls.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from fuzzytune.engines.definitions import MAX_RTOL, TIE_XTOL


def _load_njit() -> tuple[Callable[..., Any], bool]:
    """numba's ``njit``, or (without numba, or with ``FUZZYTUNE_NO_NUMBA=1``) a no-op
    decorator; the engine then samples those outputs (engines/sampled.py) instead."""
    if os.environ.get("FUZZYTUNE_NO_NUMBA"):
        return (lambda *args, **kwargs: lambda fn: fn), False
    try:  # numba is part of the `rules` extra
        import numba
    except ImportError:  # pragma: no cover - a toolkit installed without the extra
        return (lambda *args, **kwargs: lambda fn: fn), False
    return numba.njit, True


njit, AVAILABLE = _load_njit()

__all__ = [
    "AVAILABLE",
    "AGG_CODES",
    "DEFUZZ_CODES",
    "NOTICE",
    "cache_is_warm",
    "defuzzify_grouped",
    "defuzzify_points",
    "ensure_compiled",
    "live_point",
    "piece_table",
    "run",
]

AGG_CODES = {"max": 0, "min": 1, "sum": 2, "probor": 3}
DEFUZZ_CODES = {"centroid": 0, "bisector": 1, "mom": 2, "som": 3, "lom": 4}

# what "maximal" means (engines/definitions.py, the one home of these constants)
_MAX_RTOL = MAX_RTOL
_TIE_XTOL = TIE_XTOL
_BISECTION_STEPS = 1100
_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)
# Gauss-Legendre rules with 1..6 nodes (row n - 1, padded with zeros): a segment whose
# aggregate is a polynomial of degree D gets ceil((D + 2) / 2) nodes (moment exact), at most 6
_GL_NX = np.zeros((6, 6))
_GL_NW = np.zeros((6, 6))
for _n in range(1, 7):
    _GL_NX[_n - 1, :_n], _GL_NW[_n - 1, :_n] = np.polynomial.legendre.leggauss(_n)

# zones of a term inside one static interval (terms outside it are not visited)
_RISE, _FLAT, _FALL = 1, 2, 3


@njit(cache=True, nogil=True)
def _insertion_sort(v: np.ndarray, n: int) -> None:  # pragma: no cover - compiled
    for i in range(1, n):
        x = v[i]
        j = i - 1
        while j >= 0 and v[j] > x:
            v[j + 1] = v[j]
            j -= 1
        v[j + 1] = x


@njit(cache=True, nogil=True)
def _segment_solve(p0: float, p1: float, length: float, rem: float) -> float:  # pragma: no cover
    """Distance from a segment's start where the area under the line p0 -> p1 reaches rem."""
    if length <= 0.0:
        return 0.0
    disc = p0 * p0 + 2.0 * (p1 - p0) * rem / length
    if disc < 0.0:
        disc = 0.0
    den = p0 + math.sqrt(disc)
    t = 2.0 * rem / den if den > 0.0 else 0.0
    return min(max(t, 0.0), length)


@njit(cache=True, nogil=True)
def _maximal(method: int, ok: np.ndarray, port: np.ndarray, n: int, span: float) -> float:
    """som / lom / mom of portions ``port[i] = (ps, pe)`` ordered along x, where ``ok[i]``
    (``docs/engine.md``: touching portions form one interval; an interval shorter than
    ``TIE_XTOL * span`` is a point; mom weights by length, else ``(som + lom) / 2``)."""
    som = np.inf
    lom = -np.inf
    for i in range(n):
        if ok[i]:
            som = min(som, port[i, 0])
            lom = max(lom, port[i, 1])
    if method == 3:
        return som
    if method == 4:
        return lom
    wsum = 0.0
    msum = 0.0
    i = 0
    while i < n:
        if not ok[i]:
            i += 1
            continue
        first = i
        last = i
        length = port[i, 1] - port[i, 0]
        j = i + 1
        while j < n:
            if not ok[j]:
                j += 1
                continue
            if port[last, 1] != port[j, 0]:
                break
            length += port[j, 1] - port[j, 0]
            last = j
            j += 1
        if length >= _TIE_XTOL * span:
            for q in range(first, last + 1):
                if ok[q]:
                    w = port[q, 1] - port[q, 0]
                    wsum += w
                    msum += w * 0.5 * (port[q, 0] + port[q, 1])
        i = last + 1
    if wsum > 0.0:
        return msum / wsum
    return 0.5 * (som + lom)


@njit(cache=True, nogil=True)
def _defuzz_pieces(
    method: int, pc: np.ndarray, g: int, span: float, ok: np.ndarray, port: np.ndarray
) -> float:  # pragma: no cover - compiled
    """Defuzzify linear pieces ``pc[i] = (u, v, yu, yv)``, i < g (closed forms, tie rules);
    NaN when empty."""
    if method <= 1:
        total = 0.0
        for i in range(g):
            total += 0.5 * (pc[i, 1] - pc[i, 0]) * (pc[i, 2] + pc[i, 3])
        if not total > 0.0:
            return np.nan
        if method == 0:
            moment = 0.0
            for i in range(g):
                u, v, yu, yv = pc[i, 0], pc[i, 1], pc[i, 2], pc[i, 3]
                moment += (v - u) * (u * (2.0 * yu + yv) + v * (yu + 2.0 * yv)) / 6.0
            return moment / total
        half = 0.5 * total
        cum = 0.0
        xl = pc[g - 1, 1]
        for i in range(g):
            area = 0.5 * (pc[i, 1] - pc[i, 0]) * (pc[i, 2] + pc[i, 3])
            if cum + area >= half:
                xl = pc[i, 0] + _segment_solve(pc[i, 2], pc[i, 3], pc[i, 1] - pc[i, 0], half - cum)
                break
            cum += area
        cum = 0.0
        xr = pc[0, 0]
        for i in range(g - 1, -1, -1):
            area = 0.5 * (pc[i, 1] - pc[i, 0]) * (pc[i, 2] + pc[i, 3])
            if cum + area >= half:
                xr = pc[i, 1] - _segment_solve(pc[i, 3], pc[i, 2], pc[i, 1] - pc[i, 0], half - cum)
                break
            cum += area
        return 0.5 * (xl + xr)
    top = 0.0
    for i in range(g):
        if pc[i, 1] > pc[i, 0]:
            top = max(top, pc[i, 2], pc[i, 3])
    if not top > 0.0:
        return np.nan
    thr = top * (1.0 - _MAX_RTOL)
    for i in range(g):
        u, v = pc[i, 0], pc[i, 1]
        length = v - u
        a = pc[i, 2] if length > 0.0 else 0.0
        b = pc[i, 3] if length > 0.0 else 0.0
        in_u = a >= thr
        in_v = b >= thr
        ok[i] = in_u or in_v
        if in_u:
            port[i, 0] = u
        else:
            f = (b - thr) / (b - a) if b != a else 0.0
            port[i, 0] = v - length * min(max(f, 0.0), 1.0)
        if in_v:
            port[i, 1] = v
        else:
            f = (a - thr) / (a - b) if a != b else 0.0
            port[i, 1] = u + length * min(max(f, 0.0), 1.0)
    return _maximal(method, ok, port, g, span)


@njit(cache=True, nogil=True)
def _log_c(seg: np.ndarray, i: int) -> float:  # pragma: no cover - compiled
    """log C of probor segment i: stored (rows in logs), or the log of the product C (rows in
    products, where the aggregate's top is >= 1e-3: an absolute error ~1e-16 in log C is a
    relative one ~1e-13 of any value near the top, where cuts and bisectors are solved)."""
    if seg[i, 7] < 0.5:
        return seg[i, 2]
    return math.log(seg[i, 6]) if seg[i, 6] > 0.0 else -np.inf


@njit(cache=True, nogil=True)
def _ipow(z: float, k: float) -> float:  # pragma: no cover - compiled
    """z ** k for a count k >= 0 (products up to 8, then pow)."""
    n = int(k)
    if n > 8:
        return z**n
    p = 1.0
    for _ in range(n):
        p *= z
    return p


@njit(cache=True, nogil=True)
def _probor_at(
    x: float, c0: float, cp: float, direct: bool, f0: int, nsl: int, fac: np.ndarray
) -> float:  # pragma: no cover - compiled
    """The grouped probor aggregate at x on a segment: ``1 - exp(c0 + sum K log(1 - mu))``,
    or in products ``1 - cp prod (1 - mu)^K`` (``direct``); factor rows ``fac[f0:f0 + nsl] =
    (K, slope, anchor, mlo, mhi)``, ``mu = (x - anchor) slope`` clamped to ``[mlo, mhi]``."""
    if direct:
        p = cp
        for q in range(f0, f0 + nsl):
            mu = min(max((x - fac[q, 2]) * fac[q, 1], fac[q, 3]), fac[q, 4])
            p *= _ipow(1.0 - mu, fac[q, 0])
        return 1.0 - p
    s = c0
    for q in range(f0, f0 + nsl):
        mu = min(max((x - fac[q, 2]) * fac[q, 1], fac[q, 3]), fac[q, 4])
        if mu >= 1.0:
            return 1.0
        s += fac[q, 0] * math.log1p(-mu)
    return -math.expm1(s)


@njit(cache=True, nogil=True)
def _probor_area(
    x0: float,
    length: float,
    c0: float,
    cp: float,
    direct: bool,
    f0: int,
    nsl: int,
    fac: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """6-node Gauss-Legendre area of the probor aggregate on [x0, x0 + length]."""
    half = 0.5 * length
    mid = x0 + half
    total = 0.0
    for i in range(6):
        x = mid + half * _GL_X[i]
        # _probor_at inline: a call per node costs ~8 % of the bisector (measured)
        if direct:
            p = cp
            for q in range(f0, f0 + nsl):
                mu = min(max((x - fac[q, 2]) * fac[q, 1], fac[q, 3]), fac[q, 4])
                p *= _ipow(1.0 - mu, fac[q, 0])
            total += _GL_W[i] * (1.0 - p)
            continue
        s = c0
        f = -1.0
        for q in range(f0, f0 + nsl):
            mu = min(max((x - fac[q, 2]) * fac[q, 1], fac[q, 3]), fac[q, 4])
            if mu >= 1.0:
                f = 1.0
                break
            s += fac[q, 0] * math.log1p(-mu)
        if f < 0.0:
            f = -math.expm1(s)
        total += _GL_W[i] * f
    return half * total


@njit(cache=True, nogil=True)
def _solve_probor(
    start: float,
    length: float,
    rem: float,
    sign: float,
    c0: float,
    cp: float,
    direct: bool,
    f0: int,
    nsl: int,
    fac: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """x = start + sign t with the area between start and x equal to rem (bracketed Newton:
    Newton steps inside a shrinking bracket, every eighth step bisects)."""
    lo_t = 0.0
    hi_t = max(length, 0.0)
    t = 0.5 * hi_t
    tol = 4e-16 * (abs(start) + hi_t)
    for step in range(_BISECTION_STEPS):
        x0 = start if sign > 0 else start - t
        gval = _probor_area(x0, t, c0, cp, direct, f0, nsl, fac) - rem
        if gval == 0.0:
            break
        if gval < 0.0:
            lo_t = t
        else:
            hi_t = t
        slope = _probor_at(start + sign * t, c0, cp, direct, f0, nsl, fac)
        newton = t - gval / slope if slope > 0.0 else -1.0
        ok = newton >= lo_t and newton <= hi_t and step % 8 != 7
        if ok and abs(newton - t) <= tol:
            t = newton
            break
        if hi_t - lo_t <= tol:
            t = 0.5 * (lo_t + hi_t)
            break
        t = newton if ok else 0.5 * (lo_t + hi_t)
    return start + sign * min(max(t, 0.0), max(length, 0.0))


@njit(cache=True, nogil=True)
def _cut_probor(
    inside: float,
    outside: float,
    thr: float,
    span: float,
    c0: float,
    cp: float,
    direct: bool,
    f0: int,
    nsl: int,
    fac: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """Where the probor aggregate falls below thr between inside (>= thr) and outside.

    The aggregate is monotone there (one crossing, see ``_defuzz_probor``). One sloped factor:
    the crossing in closed form, ``mu = -expm1((log1p(-thr) - c0) / K)``, then nudged onto
    the maximal side; otherwise regula falsi with the Illinois step, kept inside a bracket
    that also halves every eighth step, to round-off.
    """
    lo_x = min(inside, outside)
    hi_x = max(inside, outside)
    if nsl == 1 and fac[f0, 1] != 0.0 and c0 > -np.inf:
        mu = -math.expm1((math.log1p(-thr) - c0) / fac[f0, 0])
        mu = min(max(mu, fac[f0, 3]), fac[f0, 4])
        x = min(max(fac[f0, 2] + mu / fac[f0, 1], lo_x), hi_x)
        step = 4e-16 * (span + abs(x))
        for _ in range(64):
            if _probor_at(x, c0, cp, direct, f0, nsl, fac) >= thr:
                return x
            x = x + step if inside > outside else x - step
            x = min(max(x, lo_x), hi_x)
            step *= 2.0
    a = inside
    b = outside
    fa = _probor_at(a, c0, cp, direct, f0, nsl, fac) - thr
    fb = _probor_at(b, c0, cp, direct, f0, nsl, fac) - thr
    tol = 2e-16 * (span + abs(a))
    side = 0
    for it in range(_BISECTION_STEPS):
        if abs(b - a) <= tol:
            break
        if it % 8 == 7 or not fa > fb:
            m = 0.5 * (a + b)
        else:
            m = a + (b - a) * fa / (fa - fb)
            if not (min(a, b) < m < max(a, b)):
                m = 0.5 * (a + b)
        fm = _probor_at(m, c0, cp, direct, f0, nsl, fac) - thr
        if fm >= 0.0:
            a, fa = m, fm
            if side == 1:
                fb *= 0.5
            side = 1
        else:
            b, fb = m, fm
            if side == -1:
                fa *= 0.5
            side = -1
    return a


@njit(cache=True, nogil=True)
def _defuzz_probor(
    method: int,
    g: int,
    span: float,
    seg: np.ndarray,
    fac: np.ndarray,
    ok: np.ndarray,
    port: np.ndarray,
    direct: bool,
) -> float:  # pragma: no cover - compiled
    """Defuzzify the probor segments ``seg[i] = (u, v, c0, first factor, n factors, area)``."""
    if method <= 1:
        total = 0.0
        moment = 0.0
        for i in range(g):
            u, v, c0 = seg[i, 0], seg[i, 1], seg[i, 2]
            f0, nsl = int(seg[i, 3]), int(seg[i, 4])
            length = v - u
            if nsl == 0:
                area = length * ((1.0 - seg[i, 6]) if direct else -math.expm1(c0))
                mom = area * 0.5 * (u + v)
            else:
                half = 0.5 * length
                mid = u + half
                area = 0.0
                mom = 0.0
                degree = 0.0
                for q in range(f0, f0 + nsl):
                    degree += fac[q, 0]
                nodes = min(6, max(1, int(math.ceil(0.5 * (degree + 2.0)))))
                direct = seg[i, 7] > 0.5
                scale = seg[i, 6]
                for k in range(nodes):
                    x = mid + half * _GL_NX[nodes - 1, k]
                    # _probor_at inline: a call per node costs ~15 % of the centroid (measured)
                    if direct:
                        p = scale
                        for q in range(f0, f0 + nsl):
                            mu = min(max((x - fac[q, 2]) * fac[q, 1], fac[q, 3]), fac[q, 4])
                            p *= _ipow(1.0 - mu, fac[q, 0])
                        f = 1.0 - p
                    else:
                        s = c0
                        f = -1.0
                        for q in range(f0, f0 + nsl):
                            mu = min(max((x - fac[q, 2]) * fac[q, 1], fac[q, 3]), fac[q, 4])
                            if mu >= 1.0:
                                f = 1.0
                                break
                            s += fac[q, 0] * math.log1p(-mu)
                        if f < 0.0:
                            f = -math.expm1(s)
                    area += _GL_NW[nodes - 1, k] * f
                    mom += _GL_NW[nodes - 1, k] * f * x
                area *= half
                mom *= half
            seg[i, 5] = area
            total += area
            moment += mom
        if direct and not total >= 1e-5 * span:
            return np.inf  # products' absolute error ~1e-16 may matter: redo in logs
        if not total > 0.0:
            return np.nan
        if method == 0:
            return moment / total
        half_total = 0.5 * total
        cum = 0.0
        xl = seg[g - 1, 1]
        for i in range(g):
            if cum + seg[i, 5] >= half_total:
                xl = _solve_probor(
                    seg[i, 0],
                    seg[i, 1] - seg[i, 0],
                    half_total - cum,
                    1.0,
                    _log_c(seg, i),
                    seg[i, 6],
                    direct,
                    int(seg[i, 3]),
                    int(seg[i, 4]),
                    fac,
                )
                break
            cum += seg[i, 5]
        cum = 0.0
        xr = seg[0, 0]
        for i in range(g - 1, -1, -1):
            if cum + seg[i, 5] >= half_total:
                xr = _solve_probor(
                    seg[i, 1],
                    seg[i, 1] - seg[i, 0],
                    half_total - cum,
                    -1.0,
                    _log_c(seg, i),
                    seg[i, 6],
                    direct,
                    int(seg[i, 3]),
                    int(seg[i, 4]),
                    fac,
                )
                break
            cum += seg[i, 5]
        return 0.5 * (xl + xr)
    # maxima: one-sided values at the ends and the midpoint of every segment
    top = 0.0
    for i in range(g):
        u, v, c0 = seg[i, 0], seg[i, 1], seg[i, 2]
        f0, nsl = int(seg[i, 3]), int(seg[i, 4])
        if not v > u:
            continue
        # the aggregate at u, v and the midpoint (inline: this loop is the hot one); in
        # products where it is >= 1e-3 on the segment (error ~1e-16, far below MAX_RTOL of it)
        if seg[i, 7] > 0.5:
            xm = 0.5 * (u + v)
            pu_ = pv_ = pm_ = seg[i, 6]
            for q in range(f0, f0 + nsl):
                kq, sl, an, ml, mh = fac[q, 0], fac[q, 1], fac[q, 2], fac[q, 3], fac[q, 4]
                pu_ *= _ipow(1.0 - min(max((u - an) * sl, ml), mh), kq)
                pv_ *= _ipow(1.0 - min(max((v - an) * sl, ml), mh), kq)
                pm_ *= _ipow(1.0 - min(max((xm - an) * sl, ml), mh), kq)
            fu, fv, fm = 1.0 - pu_, 1.0 - pv_, 1.0 - pm_
            seg[i, 5] = fm
            port[2 * i, 0] = fu
            port[2 * i, 1] = fv
            top = max(top, fu, fv, fm)
            continue
        su = sv = sm = c0
        sat_u = sat_v = sat_m = False
        xm = 0.5 * (u + v)
        for q in range(f0, f0 + nsl):
            kq, sl, an, ml, mh = fac[q, 0], fac[q, 1], fac[q, 2], fac[q, 3], fac[q, 4]
            mu_u = min(max((u - an) * sl, ml), mh)
            mu_v = min(max((v - an) * sl, ml), mh)
            mu_m = min(max((xm - an) * sl, ml), mh)
            if mu_u >= 1.0:
                sat_u = True
            else:
                su += kq * math.log1p(-mu_u)
            if mu_v >= 1.0:
                sat_v = True
            else:
                sv += kq * math.log1p(-mu_v)
            if mu_m >= 1.0:
                sat_m = True
            else:
                sm += kq * math.log1p(-mu_m)
        fu = 1.0 if sat_u else -math.expm1(su)
        fv = 1.0 if sat_v else -math.expm1(sv)
        fm = 1.0 if sat_m else -math.expm1(sm)
        seg[i, 5] = fm
        port[2 * i, 0] = fu
        port[2 * i, 1] = fv
        top = max(top, fu, fv, fm)
    if direct and not top >= 1e-3:
        return np.inf  # products' absolute error ~1e-16 may matter: redo in logs
    if not top > 0.0:
        return np.nan
    thr = top * (1.0 - _MAX_RTOL)
    # portions: (left piece, right piece) of each segment, in order along x
    for i in range(g):
        u, v = seg[i, 0], seg[i, 1]
        f0, nsl = int(seg[i, 3]), int(seg[i, 4])
        if not v > u:
            ok[2 * i] = False
            ok[2 * i + 1] = False
            continue
        fu, fv, fm = port[2 * i, 0], port[2 * i, 1], seg[i, 5]
        in_u = fu >= thr
        in_v = fv >= thr
        mid = 0.5 * (u + v)
        if in_u and in_v and fm >= thr:
            ok[2 * i] = True
            port[2 * i, 0] = u
            port[2 * i, 1] = v
            ok[2 * i + 1] = False
            continue
        # log C only where a cut is solved (a log per segment costs ~15 % of the maxima)
        c0 = _log_c(seg, i) if in_u or in_v else 0.0
        ok[2 * i] = in_u
        port[2 * i, 0] = u
        port[2 * i, 1] = u
        if in_u:
            port[2 * i, 1] = _cut_probor(
                u, mid if in_v else v, thr, span, c0, seg[i, 6], direct, f0, nsl, fac
            )
        ok[2 * i + 1] = in_v
        port[2 * i + 1, 0] = v
        port[2 * i + 1, 1] = v
        if in_v:
            port[2 * i + 1, 0] = _cut_probor(
                v, mid if in_u else u, thr, span, c0, seg[i, 6], direct, f0, nsl, fac
            )
    return _maximal(method, ok, port, 2 * g, span)


@njit(cache=True, nogil=True)
def piece_table(
    px: np.ndarray, py: np.ndarray, npts: np.ndarray, offsets: np.ndarray, knots: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:  # pragma: no cover - compiled
    """The line of every used term on every static interval (the same for all rows).

    Returns ``iv`` (K,): the entries of interval ``kn`` are ``iv[kn]:iv[kn + 1]``; ``pz``
    (E, 2): term and zone (``_RISE``, ``_FLAT``, ``_FALL``; a term that is 0 on the interval
    has no entry); ``pl`` (E, 6): the line's foot ``f`` (where it is 0: ``mu = (x - f) s``
    rising, ``(f - x) s`` falling, ``f +- L w`` the clip point of a level L; a trap/tri's
    corner a or d itself, so their arithmetic has no cancellation), the plateau's height (on
    a plateau), the slope ``s = |dy/dx|`` and ``w = 1 / s`` (as ``dx / dy``), and the line's
    ``min y, max y`` on the piece; and the most clip points a row can have (each level of a
    term crosses each sloped piece at most once).
    """
    nt = px.shape[0]
    nk = knots.shape[0]
    n_iv = max(nk - 1, 0)
    iv = np.zeros(n_iv + 1, dtype=np.int64)
    cap = max(n_iv * nt, 1)
    pz = np.zeros((cap, 2), dtype=np.int64)
    pl = np.zeros((cap, 6))
    events = 0
    ip = np.full(nt, -1, dtype=np.int64)  # per term: the last point with x <= the interval start
    for t in range(nt):
        k = offsets[t + 1] - offsets[t]
        if k > 0:
            for i in range(npts[t] - 1):
                if px[t, i + 1] > px[t, i] and py[t, i + 1] != py[t, i]:
                    events += k + 1
    e = 0
    for kn in range(n_iv):
        x0 = knots[kn]
        iv[kn] = e
        for t in range(nt):
            if offsets[t + 1] == offsets[t]:
                continue
            n = npts[t]
            i = ip[t]
            while i + 1 < n and px[t, i + 1] <= x0:
                i += 1
            ip[t] = i
            if i < 0 or i >= n - 1:  # before the first point or after the last: flat
                y = py[t, 0] if i < 0 else py[t, n - 1]
                xa = xb = ya = yb = y
                z = _FLAT
            else:
                xa, xb, ya, yb = px[t, i], px[t, i + 1], py[t, i], py[t, i + 1]
                z = _RISE if yb > ya else (_FALL if yb < ya else _FLAT)
            if z == _FLAT:
                if not ya > 0.0:
                    continue  # 0 here: not visited
                pz[e, 0], pz[e, 1] = t, z
                pl[e, 0], pl[e, 1], pl[e, 2], pl[e, 3], pl[e, 4], pl[e, 5] = x0, ya, 0, 0, ya, ya
            elif z == _RISE:
                pz[e, 0], pz[e, 1] = t, z
                w = (xb - xa) / (yb - ya)
                pl[e, 0], pl[e, 1] = xa - ya * w, 0.0
                pl[e, 2], pl[e, 3] = (yb - ya) / (xb - xa), w
                pl[e, 4], pl[e, 5] = ya, yb
            else:
                pz[e, 0], pz[e, 1] = t, z
                w = (xb - xa) / (ya - yb)
                pl[e, 0], pl[e, 1] = xb + yb * w, 0.0
                pl[e, 2], pl[e, 3] = (ya - yb) / (xb - xa), w
                pl[e, 4], pl[e, 5] = yb, ya
            e += 1
    iv[n_iv] = e
    return iv, pz, pl, events


@njit(cache=True, nogil=True)
def defuzzify_points(
    h: np.ndarray,
    order: np.ndarray,
    offsets: np.ndarray,
    iv: np.ndarray,
    pz: np.ndarray,
    pl: np.ndarray,
    events: int,
    knots: np.ndarray,
    lo: float,
    hi: float,
    agg: int,
    method: int,
    prod: bool,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Defuzzify piecewise-linear implied sets, rules grouped per term; NaN where empty.

    Every term is a point list (trap/tri: their corners ``(a, 0), (b, 1), (c, 1), (d, 0)``;
    pwl: its points, steps allowed, the first y extended to the left and the last to the
    right), so inside one static interval its membership is one line.

    Parameters
    ----------
    h : (n, S) float64
        Strength of each (rule, consequent) pair of this output.
    order, offsets : int64
        ``order[offsets[t]:offsets[t + 1]]`` are the pair columns of term t.
    iv, pz, pl, events
        The terms' lines on the static intervals: :func:`piece_table` of their point lists
        (the same for every row, so built once with the tables).
    knots : (K,) float64
        The sorted distinct static knots: range ends and every point x inside the range.
    lo, hi : float
        The output range.
    agg, method : int
        ``AGG_CODES`` and ``DEFUZZ_CODES``.
    prod : bool
        Implication ``prod``.
    out : (n,) float64
        Written: the defuzzified values.
    """
    n = h.shape[0]
    nt = offsets.shape[0] - 1
    span = hi - lo
    total_k = offsets[nt]
    grouped = (agg == 2 or agg == 3) and not prod  # every rule keeps its own level
    # per term (int): levels start, number of levels, zone, pointer, prod strengths (probor)
    ti = np.zeros((nt, 5), dtype=np.int64)
    # per term: its entry of the piece table on the current static interval, prod weight
    ent = np.zeros(nt, dtype=np.int64)
    wt = np.zeros(nt)
    n_used = 0
    for t in range(nt):
        if offsets[t + 1] > offsets[t]:
            n_used += 1
    lev = np.zeros(total_k + nt)
    pre = np.zeros(total_k + 2 * nt)
    nk = knots.shape[0]
    max_events = nk + events + 2
    # the most terms covering one static interval: a segment (inside one) has at most that
    # many shares, envelope pieces or probor factors
    most = 1
    for kn in range(nk - 1):
        most = max(most, iv[kn + 1] - iv[kn])
    # pieces: max/min envelopes split a segment into at most `most` pieces (and their events
    # do not grow with the rules: one level per term); sum has one piece per segment;
    # probor's portions are two per segment
    cap = max_events * (max(most, 2) if agg <= 1 else 2) + 4
    pc = np.empty((cap, 4))  # linear pieces: u, v, yu, yv
    ok = np.zeros(cap, dtype=np.bool_)
    port = np.empty((cap, 2))
    pprod = np.ones(total_k + 2 * nt)  # probor: prefix products of 1 - level
    # probor segments: u, v, c0 (log), first factor, n factors, area / mid value, C (product),
    # direct (1: the aggregate is >= 1e-3 on the segment, products are accurate enough)
    seg = np.empty((max_events, 8))
    # probor factors: K, slope, anchor, lo, hi
    # (probor + prod: no clip points, so a segment per static interval, a factor per rule)
    n_fac = (nk * (total_k + 1) if prod else max_events * most) if agg == 3 else 1
    fac = np.empty((n_fac, 5))
    active = np.zeros(nt, dtype=np.int64)
    ya = np.empty(max(nt, 1))
    yb = np.empty(max(nt, 1))
    for row in range(n):
        # probor is first evaluated in products (1 - C prod (1 - mu)^K), then, when the
        # aggregate turns out too small for their absolute error (~1e-16), again in logs
        direct_row = agg == 3
        for _attempt in range(2):
            # ---- sorted levels and prefix sums per term ------------------------------------
            pos = 0
            for t in range(nt):
                ti[t, 0] = pos
                s0 = offsets[t]
                s1 = offsets[t + 1]
                if s1 == s0:
                    ti[t, 1] = 0
                    continue
                if prod and agg == 3:
                    # probor of scaled sets: every rule keeps its own factor 1 - h mu (no
                    # clip points; the strengths are stored unsorted)
                    k = s1 - s0
                    for s in range(k):
                        lev[pos + s] = h[row, order[s0 + s]]
                    ti[t, 1] = 0
                    ti[t, 4] = k
                    pos += k
                    continue
                if prod:
                    acc = 0.0 if agg == 2 else h[row, order[s0]]
                    for s in range(s0, s1):
                        hv = h[row, order[s]]
                        if agg == 2:
                            acc += hv
                        elif agg == 0:
                            acc = max(acc, hv)
                        else:
                            acc = min(acc, hv)
                    wt[t] = acc
                    ti[t, 1] = 0
                    continue
                if grouped:
                    k = s1 - s0
                    for s in range(k):
                        lev[pos + s] = min(h[row, order[s0 + s]], 1.0)
                    if k <= 16:
                        _insertion_sort(lev[pos : pos + k], k)
                    else:
                        lev[pos : pos + k].sort()
                else:
                    k = 1
                    acc = h[row, order[s0]]
                    for s in range(s0, s1):
                        acc = max(acc, h[row, order[s]]) if agg == 0 else min(acc, h[row, order[s]])
                    lev[pos] = min(acc, 1.0)
                ti[t, 1] = k
                base = pos + t
                acc = 0.0
                pre[base] = 0.0
                prod_acc = 1.0
                for j in range(k):
                    lv = lev[pos + j]
                    if agg == 3:
                        if not direct_row:
                            acc += math.log1p(-lv) if lv < 1.0 else -np.inf
                        prod_acc *= 1.0 - lv
                        pprod[base + j + 1] = prod_acc
                    else:
                        acc += lv
                    pre[base + j + 1] = acc
                pos += k
            # ---- sweep: static intervals, clip points merged inside each ----------------------
            g = 0  # linear pieces, or probor segments
            nf = 0  # probor factors
            for kn in range(nk - 1):
                x0 = knots[kn]
                x1 = knots[kn + 1]
                if not x1 > x0:
                    continue
                if agg == 1 and iv[kn + 1] - iv[kn] < n_used:
                    # min over all rules: a term that is 0 here makes the aggregate 0
                    pc[g, 0], pc[g, 1], pc[g, 2], pc[g, 3] = x0, x1, 0.0, 0.0
                    g += 1
                    continue
                na = 0
                for p in range(iv[kn], iv[kn + 1]):
                    # the term's line here: mu = |x - f| s from its foot f (piece_table)
                    t = pz[p, 0]
                    z = pz[p, 1]
                    ent[t] = p
                    xl, yl, wl = pl[p, 0], pl[p, 1], pl[p, 3]
                    k = ti[t, 1]
                    b0 = ti[t, 0]
                    j = 0
                    if z == _RISE:  # j = levels whose clip point f + L w is <= x0
                        while j < k and xl + lev[b0 + j] * wl <= x0:
                            j += 1
                    elif z == _FLAT:  # j = levels at or below the plateau
                        if yl >= 1.0:
                            j = k
                        else:
                            while j < k and lev[b0 + j] <= yl:
                                j += 1
                    else:  # j = levels whose clip point f - L w is > x0
                        while j < k and xl - lev[b0 + j] * wl > x0:
                            j += 1
                    ti[t, 2] = z
                    ti[t, 3] = j
                    active[na] = t
                    na += 1
                x = x0
                while x < x1:
                    e = x1  # the next clip point of any active term
                    for q in range(na):
                        t = active[q]
                        j = ti[t, 3]
                        if ti[t, 2] == _RISE and j < ti[t, 1]:
                            e = min(
                                e,
                                pl[ent[t], 0] + lev[ti[t, 0] + j] * pl[ent[t], 3],
                            )
                        elif ti[t, 2] == _FALL and j > 0:
                            e = min(
                                e,
                                pl[ent[t], 0] - lev[ti[t, 0] + j - 1] * pl[ent[t], 3],
                            )
                    if e > x:
                        # ---- the segment [x, e]: every active share is linear (or a power)
                        if agg == 3:
                            c0 = 0.0
                            cp = 1.0
                            f0 = nf
                            for q in range(na):
                                t = active[q]
                                k = ti[t, 1]
                                j = ti[t, 3]
                                z = ti[t, 2]
                                if prod:
                                    # a flat zone: constant factors 1 - h; a sloped one: one
                                    # factor per rule, h folded into the slope and the clamp
                                    # (1 - h mu = 1 - clamp((x - anchor) h slope, 0, h))
                                    for s in range(ti[t, 0], ti[t, 0] + ti[t, 4]):
                                        hv = lev[s]
                                        if z == _FLAT:
                                            hy = hv * pl[ent[t], 1]
                                            if not direct_row:
                                                c0 += math.log1p(-hy) if hy < 1.0 else -np.inf
                                            cp *= 1.0 - hy
                                        elif hv > 0.0:
                                            fac[nf, 0] = 1.0
                                            if z == _RISE:
                                                fac[nf, 1] = pl[ent[t], 2] * hv
                                                fac[nf, 2] = pl[ent[t], 0]
                                            else:
                                                fac[nf, 1] = -pl[ent[t], 2] * hv
                                                fac[nf, 2] = pl[ent[t], 0]
                                            fac[nf, 3] = hv * pl[ent[t], 4]
                                            fac[nf, 4] = hv * pl[ent[t], 5]
                                            nf += 1
                                    continue
                                if not direct_row:
                                    c0 += pre[ti[t, 0] + t + j]
                                cp *= pprod[ti[t, 0] + t + j]
                                if k > j and z != _FLAT:
                                    fac[nf, 0] = k - j
                                    # mu = (x - anchor) slope, the anchor where the line is
                                    # 0 (the foot itself for trap/tri: no cancellation)
                                    if z == _RISE:
                                        fac[nf, 1] = pl[ent[t], 2]
                                        fac[nf, 2] = pl[ent[t], 0]
                                    else:
                                        fac[nf, 1] = -pl[ent[t], 2]
                                        fac[nf, 2] = pl[ent[t], 0]
                                    fac[nf, 3] = lev[ti[t, 0] + j - 1] if j > 0 else 0.0
                                    fac[nf, 4] = lev[ti[t, 0] + j] if j < k else 1.0
                                    nf += 1
                                elif k > j:
                                    # a plateau below 1: the unclipped rules' constant share
                                    # (1 - y)^(k - j)
                                    if not direct_row:
                                        c0 += (k - j) * math.log1p(-pl[ent[t], 1])
                                    cp *= _ipow(1.0 - pl[ent[t], 1], k - j)
                            seg[g, 0], seg[g, 1], seg[g, 2] = x, e, c0
                            seg[g, 3], seg[g, 4] = f0, nf - f0
                            seg[g, 6] = cp
                            seg[g, 7] = 1.0 if direct_row else 0.0
                            g += 1
                        else:
                            s_u = 0.0
                            s_v = 0.0
                            for q in range(na):
                                t = active[q]
                                z = ti[t, 2]
                                k = ti[t, 1]
                                j = ti[t, 3]
                                mlo = lev[ti[t, 0] + j - 1] if j > 0 else 0.0
                                mhi = lev[ti[t, 0] + j] if j < k else 1.0
                                if z == _RISE:
                                    mu_u = (x - pl[ent[t], 0]) * pl[ent[t], 2]
                                    mu_v = (e - pl[ent[t], 0]) * pl[ent[t], 2]
                                elif z == _FALL:
                                    mu_u = (pl[ent[t], 0] - x) * pl[ent[t], 2]
                                    mu_v = (pl[ent[t], 0] - e) * pl[ent[t], 2]
                                else:
                                    mu_u = pl[ent[t], 1]
                                    mu_v = pl[ent[t], 1]
                                mu_u = min(max(mu_u, mlo), mhi)
                                mu_v = min(max(mu_v, mlo), mhi)
                                if prod:
                                    fu = wt[t] * mu_u
                                    fv = wt[t] * mu_v
                                else:
                                    base = pre[ti[t, 0] + t + j]
                                    fu = base + (k - j) * mu_u
                                    fv = base + (k - j) * mu_v
                                s_u += fu
                                s_v += fv
                                ya[q] = fu
                                yb[q] = fv
                            if agg == 2 or na <= 1:
                                pc[g, 0], pc[g, 1] = x, e
                                if agg == 2:
                                    pc[g, 2], pc[g, 3] = s_u, s_v
                                elif na == 1:
                                    pc[g, 2], pc[g, 3] = ya[0], yb[0]
                                else:
                                    pc[g, 2], pc[g, 3] = 0.0, 0.0
                                g += 1
                            else:
                                # upper (max) / lower (min) envelope of the na lines on [x, e]
                                sgn = 1.0 if agg == 0 else -1.0
                                cur = 0
                                for k in range(1, na):
                                    dk = sgn * (ya[k] - ya[cur])
                                    if dk > 0.0 or (
                                        dk == 0.0
                                        and sgn * ((yb[k] - ya[k]) - (yb[cur] - ya[cur])) > 0.0
                                    ):
                                        cur = k
                                tau = 0.0
                                start_val = ya[cur]
                                while True:
                                    sc = yb[cur] - ya[cur]
                                    best_tau = 1.0
                                    best = -1
                                    for k in range(na):
                                        if k == cur:
                                            continue
                                        sk = yb[k] - ya[k]
                                        den = sgn * (sk - sc)
                                        if den <= 0.0:
                                            continue
                                        tk = sgn * (ya[cur] - ya[k]) / den
                                        if tk > tau and (
                                            tk < best_tau
                                            or (
                                                tk == best_tau
                                                and best >= 0
                                                and sgn * (sk - (yb[best] - ya[best])) > 0.0
                                            )
                                        ):
                                            best_tau = tk
                                            best = k
                                    xs = x + tau * (e - x)
                                    if best < 0:
                                        xe = e
                                        end_val = yb[cur]
                                    else:
                                        xe = x + best_tau * (e - x)
                                        end_val = ya[cur] + best_tau * sc
                                    if xe > xs:
                                        pc[g, 0], pc[g, 1] = xs, xe
                                        pc[g, 2], pc[g, 3] = start_val, end_val
                                        g += 1
                                    if best < 0:
                                        break
                                    # continue from the crossing's value on the line left
                                    # behind: re-evaluating the new line there could lift
                                    # the envelope above both lines by round-off (a
                                    # spurious peak over a plateau for mom/som/lom)
                                    tau = best_tau
                                    cur = best
                                    start_val = end_val
                        x = e
                    # advance the pointers of every term whose clip point is at x
                    for q in range(na):
                        t = active[q]
                        k = ti[t, 1]
                        xl, wl = pl[ent[t], 0], pl[ent[t], 3]
                        if ti[t, 2] == _RISE:
                            while ti[t, 3] < k and xl + lev[ti[t, 0] + ti[t, 3]] * wl <= x:
                                ti[t, 3] += 1
                        elif ti[t, 2] == _FALL:
                            while ti[t, 3] > 0 and xl - lev[ti[t, 0] + ti[t, 3] - 1] * wl <= x:
                                ti[t, 3] -= 1
            # ---- defuzzify ---------------------------------------------------------------
            if agg == 3:
                value = _defuzz_probor(method, g, span, seg, fac, ok, port, direct_row)
                if value == np.inf:  # too small for products: again, in logs
                    direct_row = False
                    continue
            else:
                value = _defuzz_pieces(method, pc, g, span, ok, port)
            out[row] = value
            break


@njit(cache=True, nogil=True)
def defuzzify_grouped(
    h: np.ndarray,
    order: np.ndarray,
    offsets: np.ndarray,
    corners: np.ndarray,
    knots: np.ndarray,
    lo: float,
    hi: float,
    agg: int,
    method: int,
    prod: bool,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:func:`defuzzify_points` for trap/tri terms given by their corners ``(T, 4)``
    (``a, b, c, d``; ``b == c`` for a triangle): the points ``(a, 0), (b, 1), (c, 1),
    (d, 0)``. The frozen rule-base runtime's entry point (``fuzzytune.frozen``)."""
    nt = corners.shape[0]
    px = np.empty((nt, 4))
    py = np.empty((nt, 4))
    npts = np.full(nt, 4, dtype=np.int64)
    for t in range(nt):
        for i in range(4):
            px[t, i] = corners[t, i]
        py[t, 0], py[t, 1], py[t, 2], py[t, 3] = 0.0, 1.0, 1.0, 0.0
    iv, pz, pl, events = piece_table(px, py, npts, offsets, knots)
    defuzzify_points(h, order, offsets, iv, pz, pl, events, knots, lo, hi, agg, method, prod, out)


# kinds of the input terms of live_point: gauss, trap/tri
LIVE_GAUSS, LIVE_TRAP = 0, 1


@njit(cache=True, nogil=True)
def live_point(
    x: np.ndarray,
    terms: np.ndarray,
    rules: np.ndarray,
    lits: np.ndarray,
    weights: np.ndarray,
    and_prod: bool,
    or_probor: bool,
    order: np.ndarray,
    offsets: np.ndarray,
    iv: np.ndarray,
    pz: np.ndarray,
    pl: np.ndarray,
    events: int,
    knots: np.ndarray,
    lo: float,
    hi: float,
    agg: int,
    method: int,
    prod: bool,
) -> tuple[float, bool]:  # pragma: no cover - compiled
    """One live point of one output in one call: the firing strengths of flat rules over
    gauss/trap/tri input terms, then :func:`defuzzify_points` (the one exact algorithm).

    The firing is the engine's (``fuzzytune.engines.firing``: every term once, ``not x =
    1 - x``, ``and`` min | prod, ``or`` max | probor folded left to right, times the weight);
    compiled here because one Python pass over the rules and one array for the kernel cost
    more than both (the live path, ``fuzzytune.engines.live``).

    Parameters
    ----------
    x : (k,) float64
        The point, inputs in order (finite, in range: the caller checked).
    terms : (T, 8) float64
        Per input term: kind (``LIVE_GAUSS`` / ``LIVE_TRAP``), input index, then
        ``mean, 1/sigma`` (gauss) or ``a, b, c, d, 1/(b - a), 1/(d - c)`` (0 for a vertical
        edge).
    rules : (R, 3) int64
        Per rule: its literals ``lits[start:stop]`` and 1 for ``and``, 0 for ``or``.
    lits : (L,) int64
        Term columns; ``T + column`` is the complement (``not``).
    weights : (R,) float64
    and_prod, or_probor : bool
        The rule base's AND / OR.
    order, offsets, iv, pz, pl, events, knots, lo, hi, agg, method, prod
        :func:`defuzzify_points`' static tables, ``order`` indexing rules (the output's
        pair columns mapped to their rules).

    Returns
    -------
    (value, none_fired)
        The defuzzified value (NaN where the aggregate is empty) and whether no rule of this
        output fired (read only when the value is NaN).
    """
    nt = terms.shape[0]
    m = np.empty(2 * nt)
    for t in range(nt):
        v = x[int(terms[t, 1])]
        if terms[t, 0] == LIVE_GAUSS:
            z = (v - terms[t, 2]) * terms[t, 3]
            mu = math.exp(-0.5 * z * z)
        else:
            a, b, c, d = terms[t, 2], terms[t, 3], terms[t, 4], terms[t, 5]
            if b <= v <= c:
                mu = 1.0
            elif v <= a or v >= d:
                mu = 0.0
            elif v < b:
                mu = (v - a) * terms[t, 6]
            else:
                mu = (d - v) * terms[t, 7]
        m[t] = mu
        m[nt + t] = 1.0 - mu
    nr = rules.shape[0]
    h = np.empty((1, nr))
    for r in range(nr):
        s0, s1 = rules[r, 0], rules[r, 1]
        conj = rules[r, 2] == 1
        v = m[lits[s0]]
        for s in range(s0 + 1, s1):
            u = m[lits[s]]
            if conj:
                v = v * u if and_prod else min(v, u)
            else:
                v = v + u - v * u if or_probor else max(v, u)
        h[0, r] = v * weights[r]
    out = np.empty(1)
    defuzzify_points(h, order, offsets, iv, pz, pl, events, knots, lo, hi, agg, method, prod, out)
    value = out[0]
    none_fired = True
    if value != value:
        for s in range(order.shape[0]):
            if h[0, order[s]] != 0.0:
                none_fired = False
                break
    return value, none_fired


def cache_is_warm() -> bool:
    """Whether numba's on-disk cache holds fresh compiled :func:`piece_table`,
    :func:`defuzzify_points`, :func:`defuzzify_grouped` and :func:`live_point` (their indexes
    exist and match this source file's stamp), so the first call loads them (~0.5 s) instead
    of compiling every kernel (~10 s). Always True without numba."""
    if not AVAILABLE:
        return True
    try:  # numba's index of overloads, per compiled function
        kernels = (piece_table, defuzzify_points, defuzzify_grouped, live_point)
        indexes = [fn._cache._cache_file._load_index() for fn in kernels]
    except Exception:  # pragma: no cover - numba internals moved: assume the worst, say so
        return False
    return all(indexes)


_COMPILED = False
_COMPILE_LOCK = threading.Lock()
NOTICE = "fuzzytune: compiling the engine's kernels (once per install, 10 s to a minute)..."


def ensure_compiled(stream: Any = None) -> None:
    """Compile (or load from numba's cache) the kernels before their first real call.

    With a cold cache (a fresh install or checkout, or a changed kernel source) this takes
    ~10 s, so one line (:data:`NOTICE`) goes to ``stream`` (default ``sys.stderr``) first;
    with a warm cache nothing is printed. Runs once per process.
    """
    global _COMPILED
    if _COMPILED or not AVAILABLE:
        return
    with _COMPILE_LOCK:
        if _COMPILED:
            return
        if not cache_is_warm():
            import sys

            print(NOTICE, file=stream or sys.stderr, flush=True)
        # one trapezoid, one rule: the same argument types as every real call
        out = np.empty(1)
        px = np.array([[0.0, 0.25, 0.75, 1.0]])
        py = np.array([[0.0, 1.0, 1.0, 0.0]])
        npts = np.full(1, 4, dtype=np.int64)
        offsets = np.array([0, 1], dtype=np.int64)
        knots = np.array([0.0, 0.25, 0.75, 1.0])
        pieces = piece_table(px, py, npts, offsets, knots)
        defuzzify_points(
            np.full((1, 1), 0.5),
            np.zeros(1, dtype=np.int64),
            offsets,
            *pieces,
            knots,
            0.0,
            1.0,
            0,
            0,
            False,
            out,
        )
        # the frozen rule-base runtime's entry (corners)
        defuzzify_grouped(
            np.full((1, 1), 0.5),
            np.zeros(1, dtype=np.int64),
            np.array([0, 1], dtype=np.int64),
            np.array([[0.0, 0.25, 0.75, 1.0]]),
            np.array([0.0, 0.25, 0.75, 1.0]),
            0.0,
            1.0,
            0,
            0,
            False,
            out,
        )
        # the live path's one-call point (the same tables, plus one gauss and one trap term)
        live_point(
            np.array([0.5]),
            np.array([[LIVE_GAUSS, 0, 0.5, 4.0, 0, 0, 0, 0], [LIVE_TRAP, 0, 0, 0.5, 0.5, 1, 2, 2]]),
            np.array([[0, 2, 1]], dtype=np.int64),
            np.array([0, 3], dtype=np.int64),
            np.ones(1),
            False,
            False,
            np.zeros(1, dtype=np.int64),
            offsets,
            *pieces,
            knots,
            0.0,
            1.0,
            0,
            0,
            False,
        )
        _COMPILED = True


# rows per thread below which one thread does the whole batch (a thread hand-off costs ~50 us)
_MIN_ROWS_PER_THREAD = 512
_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(os.cpu_count() or 1, thread_name_prefix="fuzzytune-kernel")
        return _POOL


def run(h: np.ndarray, tables: tuple[Any, ...], out: np.ndarray, threads: int = 1) -> None:
    """``defuzzify_points(h, *tables, out)``, split over up to ``threads`` threads.

    Rows are independent, so each thread takes a contiguous block and the result is the
    same for any number of threads.
    """
    n = h.shape[0]
    parts = min(threads, n // _MIN_ROWS_PER_THREAD)
    if parts <= 1:
        defuzzify_points(h, *tables, out)
        return
    edges = np.linspace(0, n, parts + 1).astype(int)
    args = [(h[a:b], *tables, out[a:b]) for a, b in zip(edges[:-1], edges[1:])]
    futures = [_pool().submit(defuzzify_points, *block) for block in args]
    for f in futures:
        f.result()
