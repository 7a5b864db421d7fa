"""Membership-function kinds: parameter names, constraints and formulas (numpy only).

Every kind is a :class:`MFKind` in :data:`MF_KINDS`. A kind knows its parameter names (the
named fields of a term in a rule file), how to check them (``check`` returns messages, never
raises) and how to evaluate them on an array. Formulas follow MATLAB's Fuzzy Logic Toolbox
and scikit-fuzzy (``skfuzzy.membership``) where those have the shape:

========  ==========================  ==========================================================
kind      parameters                  formula
========  ==========================  ==========================================================
gauss     mean, sigma                 exp(-(x - mean)^2 / (2 sigma^2))
gauss2    mean1, sigma1, mean2,       left half of gauss(mean1, sigma1) for x < mean1, 1 on
          sigma2                      [mean1, mean2], right half of gauss(mean2, sigma2) above
trap      a, b, c, d                  0 below a, rises linearly to 1 at b, 1 to c, falls to 0 at d
tri       a, b, c                     trap(a, b, b, c)
gbell     width, slope, center        1 / (1 + |(x - center) / width|^(2 slope))
sigmoid   center, slope               1 / (1 + exp(-slope (x - center)))
dsigmoid  center1, slope1, center2,   |sigmoid(center1, slope1) - sigmoid(center2, slope2)|
          slope2                      (MATLAB dsigmf; scikit-fuzzy omits the absolute value)
psigmoid  center1, slope1, center2,   sigmoid(center1, slope1) * sigmoid(center2, slope2)
          slope2
s         a, b                        smooth 0 -> 1 spline between foot a and shoulder b
z         a, b                        1 - s(a, b)
pi        a, b, c, d                  s(a, b) rising, 1 on [b, c], z(c, d) falling
========  ==========================  ==========================================================

A vertical edge (``a == b`` for trap/tri, ``c == d``) is allowed: it is a crisp step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from fuzzytune._typing import FloatArray

__all__ = ["MFKind", "MF_KINDS", "evaluate_mf", "known_kinds"]


def _check_positive(params: Mapping[str, float], *names: str) -> list[str]:
    return [f"needs {n} > 0, got {params[n]:g}" for n in names if not params[n] > 0]


def _check_ordered(params: Mapping[str, float], *names: str) -> list[str]:
    values = [params[n] for n in names]
    if all(a <= b for a, b in zip(values, values[1:])):
        return []
    order = " <= ".join(names)
    got = ", ".join(f"{n}={params[n]:g}" for n in names)
    return [f"needs {order}, got {got}"]


def _gauss_values(x: FloatArray, mean: float, sigma: float) -> FloatArray:
    # (x - mean) / sigma first: sigma ** 2 would underflow to 0 for a tiny sigma (0 / 0 = NaN
    # at the mean); a huge z only overflows z * z to inf, and exp(-inf) = 0 is the right value.
    with np.errstate(over="ignore"):
        z = (x - mean) / sigma
        return np.exp(-0.5 * (z * z))


def _gauss(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return _gauss_values(x, p["mean"], p["sigma"])


def _gauss2(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    y = np.ones_like(x)
    lo = x < p["mean1"]
    hi = x > p["mean2"]
    y[lo] = _gauss_values(x[lo], p["mean1"], p["sigma1"])
    y[hi] = _gauss_values(x[hi], p["mean2"], p["sigma2"])
    return y


def _trap_values(x: FloatArray, a: float, b: float, c: float, d: float) -> FloatArray:
    y = np.zeros_like(x)
    if b > a:
        m = (x > a) & (x < b)
        y[m] = (x[m] - a) / (b - a)
    y[(x >= b) & (x <= c)] = 1.0
    if d > c:
        m = (x > c) & (x < d)
        y[m] = (d - x[m]) / (d - c)
    return y


def _trap(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return _trap_values(x, p["a"], p["b"], p["c"], p["d"])


def _tri(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return _trap_values(x, p["a"], p["b"], p["b"], p["c"])


def _gbell(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return 1.0 / (1.0 + np.abs((x - p["center"]) / p["width"]) ** (2.0 * p["slope"]))


def _logistic(z: FloatArray) -> FloatArray:
    """``1 / (1 + exp(-z))`` without overflow and without premature underflow.

    For ``z >= 0`` the documented form itself (``exp(-z) <= 1``); for ``z < 0`` the same value
    written ``exp(z) / (1 + exp(z))``, which keeps ~6e-18 at z = -40 (a tanh form rounds it to
    exactly 0) and reaches 0 only where ``exp(z)`` itself underflows (z < -745).
    """
    e = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def _sig(x: FloatArray, center: float, slope: float) -> FloatArray:
    with np.errstate(over="ignore", invalid="ignore"):
        return _logistic(slope * (x - center))


def _sigmoid(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return _sig(x, p["center"], p["slope"])


def _dsigmoid(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    # |s1 - s2| without cancellation: where both sigmoids are near 1 the difference is taken
    # between their complements, s1 - s2 = (1 - s2) - (1 - s1) = sig(-z2) - sig(-z1).
    with np.errstate(over="ignore", invalid="ignore"):
        z1 = p["slope1"] * (x - p["center1"])
        z2 = p["slope2"] * (x - p["center2"])
    upper = (z1 + z2) > 0
    direct = _logistic(z1) - _logistic(z2)
    complement = _logistic(-z2) - _logistic(-z1)
    return np.abs(np.where(upper, complement, direct))


def _psigmoid(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return _sig(x, p["center1"], p["slope1"]) * _sig(x, p["center2"], p["slope2"])


def _s_values(x: FloatArray, a: float, b: float) -> FloatArray:
    y = np.zeros_like(x)
    y[x >= b] = 1.0
    if b > a:
        mid = (a + b) / 2.0
        m1 = (x > a) & (x <= mid)
        y[m1] = 2.0 * ((x[m1] - a) / (b - a)) ** 2
        m2 = (x > mid) & (x < b)
        y[m2] = 1.0 - 2.0 * ((x[m2] - b) / (b - a)) ** 2
    return y


def _s(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return _s_values(x, p["a"], p["b"])


def _z(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return 1.0 - _s_values(x, p["a"], p["b"])


def _pi(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return np.minimum(_s_values(x, p["a"], p["b"]), 1.0 - _s_values(x, p["c"], p["d"]))


@dataclass(frozen=True)
class MFKind:
    """A membership-function kind.

    Attributes
    ----------
    name : str
        The ``kind`` string used in rule files.
    params : tuple of str
        Parameter names, in the order used by formulas and tables.
    formula : str
        The formula, for docs and plots.
    check : callable
        ``check(params) -> list[str]``: problems with a full parameter mapping.
    function : callable
        ``function(x, params) -> array``: membership degrees in [0, 1].
    peak : callable
        ``peak(params) -> float``: an abscissa of maximal membership (for ordering checks).
    """

    name: str
    params: tuple[str, ...]
    formula: str
    check: Callable[[Mapping[str, float]], list[str]]
    function: Callable[[FloatArray, Mapping[str, float]], FloatArray]
    peak: Callable[[Mapping[str, float]], float]


def _sig_peak(p: Mapping[str, float]) -> float:
    return math.inf if p["slope"] > 0 else -math.inf


MF_KINDS: dict[str, MFKind] = {
    k.name: k
    for k in (
        MFKind(
            "gauss",
            ("mean", "sigma"),
            "exp(-(x - mean)^2 / (2 sigma^2))",
            lambda p: _check_positive(p, "sigma"),
            _gauss,
            lambda p: p["mean"],
        ),
        MFKind(
            "gauss2",
            ("mean1", "sigma1", "mean2", "sigma2"),
            "gauss(mean1, sigma1) left of mean1, 1 on [mean1, mean2], gauss(mean2, sigma2) right",
            lambda p: _check_positive(p, "sigma1", "sigma2") + _check_ordered(p, "mean1", "mean2"),
            _gauss2,
            lambda p: 0.5 * (p["mean1"] + p["mean2"]),
        ),
        MFKind(
            "trap",
            ("a", "b", "c", "d"),
            "0 below a, linear up to 1 at b, 1 to c, linear down to 0 at d",
            lambda p: _check_ordered(p, "a", "b", "c", "d"),
            _trap,
            lambda p: 0.5 * (p["b"] + p["c"]),
        ),
        MFKind(
            "tri",
            ("a", "b", "c"),
            "0 below a, linear up to 1 at b, linear down to 0 at c",
            lambda p: _check_ordered(p, "a", "b", "c"),
            _tri,
            lambda p: p["b"],
        ),
        MFKind(
            "gbell",
            ("width", "slope", "center"),
            "1 / (1 + |(x - center) / width|^(2 slope))",
            lambda p: _check_positive(p, "width", "slope"),
            _gbell,
            lambda p: p["center"],
        ),
        MFKind(
            "sigmoid",
            ("center", "slope"),
            "1 / (1 + exp(-slope (x - center)))",
            lambda p: [] if p["slope"] != 0 else ["needs slope != 0, got 0"],
            _sigmoid,
            _sig_peak,
        ),
        MFKind(
            "dsigmoid",
            ("center1", "slope1", "center2", "slope2"),
            "|sigmoid(center1, slope1) - sigmoid(center2, slope2)|",
            lambda p: [f"needs {n} != 0, got 0" for n in ("slope1", "slope2") if p[n] == 0],
            _dsigmoid,
            lambda p: 0.5 * (p["center1"] + p["center2"]),
        ),
        MFKind(
            "psigmoid",
            ("center1", "slope1", "center2", "slope2"),
            "sigmoid(center1, slope1) * sigmoid(center2, slope2)",
            lambda p: [f"needs {n} != 0, got 0" for n in ("slope1", "slope2") if p[n] == 0],
            _psigmoid,
            lambda p: 0.5 * (p["center1"] + p["center2"]),
        ),
        MFKind(
            "s",
            ("a", "b"),
            "0 below a, 2((x-a)/(b-a))^2 to (a+b)/2, 1-2((x-b)/(b-a))^2 to b, 1 above b",
            lambda p: _check_ordered(p, "a", "b"),
            _s,
            lambda p: math.inf,
        ),
        MFKind(
            "z",
            ("a", "b"),
            "1 - s(a, b)",
            lambda p: _check_ordered(p, "a", "b"),
            _z,
            lambda p: -math.inf,
        ),
        MFKind(
            "pi",
            ("a", "b", "c", "d"),
            "min(s(a, b), z(c, d)): 0 -> 1 on [a, b], 1 on [b, c], 1 -> 0 on [c, d]",
            lambda p: _check_ordered(p, "a", "b", "c", "d"),
            _pi,
            lambda p: 0.5 * (p["b"] + p["c"]),
        ),
    )
}


def known_kinds() -> str:
    """Return the known kind names, comma separated (for error messages)."""
    return ", ".join(sorted(MF_KINDS))


def evaluate_mf(kind: str, params: Mapping[str, float], x: object) -> FloatArray:
    """Evaluate a membership function.

    Parameters
    ----------
    kind : str
        A key of :data:`MF_KINDS`.
    params : mapping of str to float
        The kind's named parameters.
    x : array_like
        Points of the universe, any shape.

    Returns
    -------
    ndarray of float64
        Membership degrees in [0, 1], same shape as ``x``.

    Examples
    --------
    >>> float(evaluate_mf("tri", {"a": 0.0, "b": 1.0, "c": 2.0}, 0.5))
    0.5
    """
    arr = np.asarray(x, dtype=np.float64)
    flat = np.atleast_1d(arr).ravel()
    y = MF_KINDS[kind].function(flat, params)
    return np.clip(y, 0.0, 1.0).reshape(arr.shape)
