"""Tsukamoto outputs: each rule's value is the point where its (monotonic) term takes the
rule's degree; the output is their weighted average (``wtaver``) or weighted sum (``wtsum``).

fuzzylite's Tsukamoto (its ``WeightedAverage`` / ``WeightedSum`` over membership functions).
Two readings, named by the defuzzification (``docs/rulefile.md``):

* ``wtaver`` / ``wtsum`` over membership functions: ``z = mu^-1(w)``, the exact inverse
  (pyfuzzylite 8's ``Term.tsukamoto``): trap with one open shoulder on the range (fuzzylite's
  Ramp) ``a + (b - a) w`` rising, ``d - (d - c) w`` falling; sigmoid
  ``center + log(1/w - 1) / -slope`` (+-inf at w = 1); s ``a + (b - a) sqrt(w/2)`` for w <= 1/2,
  ``b - (b - a) sqrt((1 - w)/2)`` above; z mirrored; concave ``(i - e) / w + 2e - i``; arc
  ``e -+ |e - s| sqrt(1 - w^2)``.
* ``wtaver_fl6`` / ``wtsum_fl6``: fuzzylite 5.0 / 6.0 (C++)'s formulas, which are not all
  inverses: Ramp and Sigmoid as above except a sigmoid at ``|w - 1| < 1e-6`` (``0``) gives
  the range's upper (lower) end for a positive slope and the other end otherwise; SShape
  takes ``a + (b - a) sqrt(w/2)`` or ``b + (b - a) sqrt((1 - w)/2)``, whichever has the
  degree nearer w (ZShape: ``a + (b - a) sqrt((1 - w)/2)`` or ``b + (b - a) sqrt(w/2)``);
  Concave ``(i - e) / concave(w) + 2e - i`` (its membership at the abscissa w). Arc has no
  such formula there (refused).

Numpy only; rules with ``w = 0`` do not count (their value is not evaluated).
"""

from __future__ import annotations

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.rulebase.mf_kinds import evaluate_term
from fuzzytune.rulebase.model import Term

__all__ = ["TSUKAMOTO_KINDS", "FL6_METHODS", "tsukamoto_problem", "tsukamoto_value"]

#: membership kinds a Tsukamoto rule may conclude (trap only with one open shoulder)
TSUKAMOTO_KINDS = ("trap", "sigmoid", "s", "z", "concave", "arc")
#: defuzzifications that read fuzzylite 5/6 (C++)'s Tsukamoto formulas
FL6_METHODS = ("wtaver_fl6", "wtsum_fl6")
_MACHEPS = 1e-6  # fuzzylite's Op::isEq tolerance


def _trap_direction(term: Term, lo: float, hi: float) -> int:
    """+1 rising (1 from b to past the range's end), -1 falling, 0 not monotonic."""
    p = term.params
    rising = p["c"] >= hi and p["b"] > lo
    falling = p["b"] <= lo and p["c"] < hi
    return 1 if rising else -1 if falling else 0


def tsukamoto_problem(term: Term, lo: float, hi: float, fl6: bool) -> str | None:
    """Why ``term`` cannot be a Tsukamoto conclusion on ``[lo, hi]`` (None: it can)."""
    kinds = TSUKAMOTO_KINDS if not fl6 else tuple(k for k in TSUKAMOTO_KINDS if k != "arc")
    if term.kind not in kinds:
        return (f"a Tsukamoto conclusion needs a monotonic term ({', '.join(kinds)}), "
                f"got {term.kind}")  # fmt: skip
    p = term.params
    if term.kind == "trap" and _trap_direction(term, lo, hi) == 0:
        return ("a trap is a Tsukamoto conclusion only with one shoulder open on the range "
                "(c >= high rising, or b <= low falling: fuzzylite's Ramp)")  # fmt: skip
    if term.kind == "sigmoid" and p["slope"] == 0:
        return "a sigmoid with slope 0 is constant, not monotonic"
    if term.kind in ("s", "z") and not p["a"] < p["b"]:
        return f"an {term.kind} term needs a < b to be monotonic"
    if term.kind == "concave" and p["inflection"] == p["end"]:
        return "a concave term with inflection == end is constant"
    return None


def _shape(term: Term, w: FloatArray, rising: bool, fl6: bool) -> FloatArray:
    a, b = term.params["a"], term.params["b"]
    d = b - a
    if fl6:  # fuzzylite 5/6: two candidates, the one whose degree is nearer w
        lo_root, hi_root = np.sqrt(w * d * d / 2.0), np.sqrt(d * d * (w - 1.0) / -2.0)
        first = a + (lo_root if rising else hi_root)
        second = b + (hi_root if rising else lo_root)
        near = np.abs(w - evaluate_term(term, first)) < np.abs(w - evaluate_term(term, second))
        return np.where(near, first, second)
    low = w <= 0.5
    if rising:
        return np.where(low, a + d * np.sqrt(w / 2.0), b - d * np.sqrt((1.0 - w) / 2.0))
    return np.where(low, b - d * np.sqrt(w / 2.0), a + d * np.sqrt((1.0 - w) / 2.0))


def tsukamoto_value(term: Term, w: FloatArray, lo: float, hi: float, fl6: bool) -> FloatArray:
    """The rule values ``z`` of ``term`` at degrees ``0 < w <= 1`` (any shape)."""
    w = np.asarray(w, dtype=float)
    p = term.params
    with np.errstate(divide="ignore", invalid="ignore"):
        if term.kind == "trap":
            if _trap_direction(term, lo, hi) > 0:
                return p["a"] + (p["b"] - p["a"]) * w
            return p["d"] - (p["d"] - p["c"]) * w
        if term.kind == "sigmoid":
            z = p["center"] + np.log(1.0 / w - 1.0) / -p["slope"]
            if fl6:
                up = p["slope"] >= 0
                z = np.where(np.abs(w - 1.0) < _MACHEPS, hi if up else lo, z)
                z = np.where(np.abs(w) < _MACHEPS, lo if up else hi, z)
            return z
        if term.kind in ("s", "z"):
            return _shape(term, w, term.kind == "s", fl6)
        if term.kind == "concave":
            i, e = p["inflection"], p["end"]
            at = evaluate_term(term, w.ravel()).reshape(w.shape) if fl6 else w
            return (i - e) / at + 2.0 * e - i
        if term.kind == "arc":
            s, e = p["start"], p["end"]
            sign = -1.0 if s < e else 1.0
            return e + sign * abs(e - s) * np.sqrt(1.0 - w * w)
    raise ValueError(f"term {term.name!r}: {term.kind} has no Tsukamoto value")
