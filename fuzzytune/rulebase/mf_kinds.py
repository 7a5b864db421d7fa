"""Membership-function kinds: parameter names, constraints and formulas (numpy only).

Every kind is a :class:`MFKind` in :data:`MF_KINDS`. A kind knows its parameter names (the
named fields of a term in a rule file), how to check them (``check`` returns messages, never
raises) and how to evaluate them on an array. Formulas follow MATLAB's Fuzzy Logic Toolbox
and scikit-fuzzy (``skfuzzy.membership``) where those have the shape:

========  ==========================  ==========================================================
kind      parameters                  formula
========  ==========================  ==========================================================
gauss     mean, sigma                 exp(-(x - mean)^2 / (2 sigma^2))
gauss2    mean1, sigma1, mean2,       y1 y2: y1 = gauss(mean1, sigma1) for x < mean1, else 1;
          sigma2                      y2 = gauss(mean2, sigma2) for x > mean2, else 1 (MATLAB
                                      gauss2mf: 1 on [mean1, mean2]; top < 1 if mean1 > mean2)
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
concave   inflection, end             fuzzylite Concave: (e - i) / (2e - i - x) below e if i < e,
                                      (i - e) / (i - 2e + x) above e if i > e, 1 elsewhere
cosine    center, width               fuzzylite Cosine: (1 + cos(2 pi (x - center) / width)) / 2 on
                                      [center - width/2, center + width/2], 0 outside
spike     center, width               fuzzylite Spike: exp(-|10 (x - center) / width|)
semiellipse                           fuzzylite SemiEllipse(start, end): sqrt(r^2 - (x - c)^2) / r
          start, end                  on the interval, r its half length, c its middle; 0 outside
binary    start, direction            fuzzylite Binary: 1 for x >= start (direction +1; fuzzylite's
                                      direction > start, written inf) or x <= start (-1), else 0
arc       start, end                  fuzzylite Arc: quarter circle sqrt(r^2 - (x - end)^2) / |r|,
                                      r = end - start, from 0 at start to 1 at end; 1 beyond end
pwl       points [(x, y), ...]        linear interpolation between the points; the first y left
                                      of the first point, the last y right of the last (IEC
                                      61131-7 point lists, fuzzylite Discrete)
singleton value                       1 at x == value, 0 elsewhere (outputs only)
hedge     hedges, of                  h_1(h_2(...h_k(mu_of(x)))): fuzzylite's hedges (HEDGES) or
                                      ``power P`` (y^P, Octave's hedges) over another term
                                      ``of`` of the same input (inputs only)
========  ==========================  ==========================================================

A vertical edge (``a == b`` for trap/tri, ``c == d``, two pwl points with equal x) is allowed:
it is a crisp step. At a pwl step the degree is the LAST point's y at that x (the right limit;
a step from 0 to 1 at x0 gives 1 at x0, as trap(x0, x0, ...) does).

Two kinds are not membership functions but the output value of a rule of a Takagi-Sugeno
output (``role == "sugeno"``): ``constant`` (params ``value``: z = value) and ``linear``
(``Term.coefficients`` ``(c_1, ..., c_k, c_0)``: z = c_1 x_1 + ... + c_k x_k + c_0, summed left
to right). :func:`evaluate_mf` refuses them; :func:`sugeno_value` evaluates them on an input
matrix. Terms are evaluated with :func:`evaluate_term` (which passes a pwl's points);
:func:`term_problems` and :func:`term_peak` work on a whole :class:`~fuzzytune.rulebase.model.Term`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.errors import SpecError
from fuzzytune.rulebase.expression import ExpressionError, Formula, parse_formula
from fuzzytune.rulebase.model import Term

__all__ = [
    "MFKind",
    "MF_KINDS",
    "INPUT_KINDS",
    "HEDGES",
    "hedge_function",
    "hedge_problem",
    "power_hedge",
    "formula_variables",
    "sugeno_formula_problems",
    "sugeno_formula_value",
    "evaluate_mf",
    "evaluate_term",
    "known_kinds",
    "pwl_problems",
    "pwl_values",
    "sugeno_value",
    "term_peak",
    "term_problems",
]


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
    """MATLAB's gauss2mf (and fuzzylite's GaussianProduct): the product ``y1 y2`` of the left
    half ``y1`` (gauss(mean1, sigma1) below mean1, else 1) and the right half ``y2``
    (gauss(mean2, sigma2) above mean2, else 1). With ``mean1 <= mean2`` at most one factor is
    not 1 (a plateau of 1 between the means); with ``mean1 > mean2`` both are below 1 between
    the means, so the top is below 1."""
    y = np.ones_like(x)
    lo = x < p["mean1"]
    hi = x > p["mean2"]
    y[lo] = _gauss_values(x[lo], p["mean1"], p["sigma1"])
    y[hi] *= _gauss_values(x[hi], p["mean2"], p["sigma2"])
    return y


def _gauss2_peak(p: Mapping[str, float]) -> float:
    """The middle of the plateau (``mean1 <= mean2``), else the maximum of the product on
    ``[mean2, mean1]``: the precision-weighted mean of the two means."""
    m1, m2 = p["mean1"], p["mean2"]
    if m1 <= m2:
        return 0.5 * (m1 + m2)
    ratio = p["sigma1"] / p["sigma2"]
    return m2 + (m1 - m2) / (1.0 + ratio * ratio)  # (m1/s1^2 + m2/s2^2) / (1/s1^2 + 1/s2^2)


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


# fuzzylite's own term classes (pyfuzzylite 8, ``fuzzylite/term.py``: Concave, Cosine, Spike,
# SemiEllipse, Binary, Arc; fuzzylite 6 C++ has the same formulas). Height is always 1 here.
def _concave(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    """fuzzylite ``Concave(inflection i, end e)``: ``(e - i) / (2e - i - x)`` for ``x < e`` if
    ``i < e`` (increasing), ``(i - e) / (i - 2e + x)`` for ``x > e`` if ``i > e`` (decreasing),
    1 elsewhere. 0.5 at the inflection, 1 from the end on."""
    i, e = p["inflection"], p["end"]
    y = np.ones_like(x)
    if i < e:
        m = x < e
        y[m] = (e - i) / (2.0 * e - i - x[m])
    elif i > e:
        m = x > e
        y[m] = (i - e) / (i - 2.0 * e + x[m])
    return y


def _cosine(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    """fuzzylite ``Cosine(center c, width w)``: ``(1 + cos(2 pi (x - c) / w)) / 2`` on
    ``[c - w/2, c + w/2]``, 0 outside."""
    c, w = p["center"], p["width"]
    inside = (x >= c - 0.5 * w) & (x <= c + 0.5 * w)
    return np.where(inside, 0.5 * (1.0 + np.cos(2.0 / w * np.pi * (x - c))), 0.0)


def _spike(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    """fuzzylite ``Spike(center c, width w)``: ``exp(-|10 (x - c) / w|)``."""
    return np.exp(-np.abs(10.0 / p["width"] * (x - p["center"])))


def _semiellipse(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    """fuzzylite ``SemiEllipse(start, end)``: ``sqrt(r^2 - (x - c)^2) / r`` on [s, e] with
    ``s, e = min, max(start, end)``, ``r = (e - s) / 2``, ``c = s + r``; 0 outside."""
    s, e = min(p["start"], p["end"]), max(p["start"], p["end"])
    r = 0.5 * (e - s)
    c = s + r
    inside = (x >= s) & (x <= e)
    return np.where(inside, np.sqrt(np.maximum(r * r - (x - c) ** 2, 0.0)) / r, 0.0)


def _binary(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    """fuzzylite ``Binary(start, direction)``: 1 for ``x >= start`` when the direction points
    right (fuzzylite ``direction > start``, here ``direction = +1``), 1 for ``x <= start``
    when it points left (``direction = -1``), 0 elsewhere."""
    s = p["start"]
    return np.where(x >= s if p["direction"] > 0 else x <= s, 1.0, 0.0)


def _arc(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    """fuzzylite ``Arc(start s, end e)``: a quarter circle from 0 at s to 1 at e,
    ``sqrt(r^2 - (x - e)^2) / |r|`` with ``r = e - s`` between them, 1 beyond e, 0 before s."""
    s, e = p["start"], p["end"]
    r = e - s
    between = ((s <= x) & (x <= e)) if s < e else ((e <= x) & (x <= s))
    beyond = x > e if s < e else x < e
    arc = np.sqrt(np.maximum(r * r - (x - e) ** 2, 0.0)) / abs(r)
    return np.where(between, arc, np.where(beyond, 1.0, 0.0))


def _check_distinct(params: Mapping[str, float], a: str, b: str) -> list[str]:
    if params[a] != params[b]:
        return []
    return [f"needs {a} != {b}, got {a}={params[a]:g}, {b}={params[b]:g}"]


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
    role : {"mf", "output", "sugeno"}
        ``"mf"``: a membership function for inputs and outputs; ``"output"``: a membership
        function for outputs only (singleton); ``"sugeno"``: a Takagi-Sugeno output value,
        not a membership function (constant, linear); ``"input"``: a membership function
        for inputs only (hedge).
    fields : tuple of str
        The keys a rule file gives besides ``kind`` (``params``, or ``("points",)`` for pwl,
        ``("constant", "coefficients")`` for linear).
    """

    name: str
    params: tuple[str, ...]
    formula: str
    check: Callable[[Mapping[str, float]], list[str]]
    function: Callable[[FloatArray, Mapping[str, float]], FloatArray]
    peak: Callable[[Mapping[str, float]], float]
    role: str = "mf"
    fields: tuple[str, ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        """The rule-file keys of a term of this kind besides ``kind``."""
        return self.fields or self.params


def _sig_peak(p: Mapping[str, float]) -> float:
    return math.inf if p["slope"] > 0 else -math.inf


def _singleton(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    return (x == p["value"]).astype(np.float64)


def _needs_points(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    raise SpecError("a pwl term is evaluated from its points: use evaluate_term(term, x)")


def _hedge_extremely(y: FloatArray) -> FloatArray:
    return np.where(y <= 0.5, 2.0 * y * y, 1.0 - 2.0 * (1.0 - y) * (1.0 - y))


def _hedge_seldom(y: FloatArray) -> FloatArray:
    return np.where(y <= 0.5, np.sqrt(0.5 * y), 1.0 - np.sqrt(0.5 * (1.0 - y)))


#: fuzzylite's hedges (pyfuzzylite ``hedge.py``), each a function of a membership degree:
#: ``any`` 1, ``extremely`` 2y^2 for y <= 0.5 else 1 - 2(1 - y)^2, ``not`` 1 - y,
#: ``seldom`` sqrt(y/2) for y <= 0.5 else 1 - sqrt((1 - y)/2), ``somewhat`` sqrt(y),
#: ``very`` y^2
HEDGES: dict[str, Callable[[FloatArray], FloatArray]] = {
    "any": np.ones_like,
    "extremely": _hedge_extremely,
    "not": lambda y: 1.0 - y,
    "seldom": _hedge_seldom,
    "somewhat": np.sqrt,
    "very": lambda y: y * y,
}


def power_hedge(exponent: float) -> str:
    """The name of the power hedge ``y^exponent`` (``power 3``; Octave's fuzzy-logic-toolkit
    reads an MF index's fraction f as the power ``round(100 f) / 10``)."""
    text = repr(float(exponent))
    return f"power {text[:-2] if text.endswith('.0') else text}"


def _power_exponent(name: str) -> float | None:
    """The exponent of a ``power P`` hedge name, or None if ``name`` is not one."""
    word, _, rest = name.partition(" ")
    if word != "power" or not rest or rest != rest.strip():
        return None
    try:
        return float(rest)
    except ValueError:
        return None


def hedge_problem(name: str) -> str | None:
    """Why ``name`` is not a hedge (a message), or None: a word of :data:`HEDGES` or
    ``power P`` with a finite ``P > 0``."""
    if name in HEDGES:
        return None
    if name.startswith("power"):
        p = _power_exponent(name)
        if p is None:
            return f"hedge {name!r}: expected 'power P' with P a number"
        if not (math.isfinite(p) and p > 0):
            return f"hedge {name!r}: the exponent must be a finite number > 0, got {p!r}"
        return None
    return f"unknown hedge {name!r}; known: {', '.join(HEDGES)}, power P"


def hedge_function(name: str) -> Callable[[FloatArray], FloatArray]:
    """The function of a degree that the hedge ``name`` is (``power P``: ``y^P``)."""
    fn = HEDGES.get(name)
    if fn is not None:
        return fn
    p = _power_exponent(name)
    if p is None or hedge_problem(name) is not None:
        raise SpecError(hedge_problem(name) or f"unknown hedge {name!r}")
    return lambda y: np.power(y, p)


def _needs_base(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    raise SpecError("a hedge term is evaluated from its base term: use evaluate_term(term, x)")


def _needs_formula(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
    raise SpecError("a function term needs its formula (evaluate_term passes it)")


def formula_values(formula: str, x: object, *, clip: bool = True) -> FloatArray:
    """A ``function`` term's formula of ``x`` at ``x`` (any shape), clipped to [0, 1] (the
    validator refuses a formula that leaves [0, 1] on its variable's range; the clip only
    guards between the points it checks)."""
    arr = np.asarray(x, dtype=np.float64)
    y = np.broadcast_to(_parsed(formula).evaluate({"x": arr}), arr.shape).astype(np.float64)
    return np.clip(y, 0.0, 1.0) if clip else y


@functools.lru_cache(maxsize=256)
def _parsed(formula: str) -> Formula:
    return parse_formula(formula)


def sugeno_formula_value(term: Term, values: Mapping[str, object], n: int) -> FloatArray:
    """The value z of a ``formula`` term (a Takagi-Sugeno rule output) at ``n`` points:
    ``values`` maps each name the formula reads (inputs, earlier outputs) to ``(n,)``
    values. Division by zero and the like give inf/nan, as in fuzzylite."""
    z = _parsed(term.formula).evaluate(values)
    return np.broadcast_to(z, (n,)).astype(np.float64)


def formula_variables(formula: str) -> frozenset[str]:
    """The names a formula reads (it must parse: :func:`sugeno_formula_problems`)."""
    return _parsed(formula).variables


def sugeno_formula_problems(formula: str, readable: Sequence[str]) -> list[tuple[str, str]]:
    """A ``formula`` term's formula: it parses and reads only names of ``readable`` (the
    inputs and the outputs declared before the term's own)."""
    try:
        f = _parsed(formula)
    except ExpressionError as err:
        return [(".formula", f"formula {formula!r}: {err}")]
    other = sorted(f.variables - set(readable))
    if other:
        return [(".formula", f"formula {formula!r} reads {other[0]!r}: a Takagi-Sugeno "
                 "formula reads the inputs and the outputs declared before its own ("
                 f"{', '.join(readable)})")]  # fmt: skip
    return []


def formula_problems(formula: str) -> list[tuple[str, str]]:
    """A ``function`` term's formula: it parses and reads no variable but ``x``."""
    try:
        f = _parsed(formula)
    except ExpressionError as err:
        return [(".formula", f"formula {formula!r}: {err}")]
    other = sorted(f.variables - {"x"})
    if other:
        return [(".formula", f"formula {formula!r} reads {other[0]!r}: a membership function's "
                 "formula may only read x (the point it is evaluated at)")]  # fmt: skip
    return []


def _not_a_membership(kind: str) -> Callable[[FloatArray, Mapping[str, float]], FloatArray]:
    def refuse(x: FloatArray, p: Mapping[str, float]) -> FloatArray:
        raise SpecError(
            f"a {kind} term is a Takagi-Sugeno output value, not a membership function: "
            "evaluate it with sugeno_value(term, X)"
        )

    return refuse


def pwl_problems(points: object) -> list[tuple[int | None, str]]:
    """Problems of a pwl point list: ``(index of the point or None, message)`` pairs.

    Examples
    --------
    >>> pwl_problems([(0.0, 0.0), (1.0, 1.0), (0.5, 0.0)])
    [(2, 'pwl needs x non-decreasing, got x[2]=0.5 < x[1]=1')]
    """
    if not isinstance(points, tuple | list) or len(points) == 0:
        return [(None, "pwl needs at least one point (points = [[x, y], ...])")]
    out: list[tuple[int | None, str]] = []
    good: list[tuple[int, float, float]] = []
    for i, pt in enumerate(points):
        if not (
            isinstance(pt, tuple | list)
            and len(pt) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in pt)
        ):
            out.append((i, f"pwl point {i} must be [x, y] (two numbers), got {pt!r}"))
            continue
        x, y = float(pt[0]), float(pt[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            out.append((i, f"pwl point {i} must be two finite numbers, got [{x:g}, {y:g}]"))
            continue
        if not 0.0 <= y <= 1.0:
            out.append((i, f"pwl needs 0 <= y <= 1, got y[{i}]={y:g}"))
        good.append((i, x, y))
    for (i0, x0, _), (i1, x1, _) in zip(good, good[1:]):
        if x1 < x0:
            out.append((i1, f"pwl needs x non-decreasing, got x[{i1}]={x1:g} < x[{i0}]={x0:g}"))
    return out


def pwl_values(x: FloatArray, points: Sequence[tuple[float, float]]) -> FloatArray:
    """Evaluate a (valid) pwl point list at ``x`` (any shape).

    Between two points the degree is interpolated linearly; left of the first point it is the
    first y, right of the last the last y; at a vertical step (equal x) the last y at that x.

    Examples
    --------
    >>> pwl_values(np.array([-1.0, 0.5, 1.0, 3.0]), [(0, 0), (1, 1), (1, 0.5), (2, 0.5)])
    array([0. , 0.5, 0.5, 0.5])
    """
    px = np.array([p[0] for p in points], dtype=np.float64)
    py = np.array([p[1] for p in points], dtype=np.float64)
    xa = np.asarray(x, dtype=np.float64)
    # Segment k joins point k-1 and point k: k = number of points with px <= x (a step's
    # last point wins), clipped to [1, n-1]; outside the points the end values.
    n = len(px)
    if n == 1:
        return np.full(xa.shape, py[0])
    k = np.clip(np.searchsorted(px, xa, side="right"), 1, n - 1)
    x0, x1, y0, y1 = px[k - 1], px[k], py[k - 1], py[k]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (xa - x0) / (x1 - x0)
        y = y0 + t * (y1 - y0)
    y = np.where(x1 > x0, y, y1)  # a vertical segment at the end: its last y
    y = np.where(xa >= px[-1], py[-1], y)
    y = np.where(xa < px[0], py[0], y)
    return np.asarray(y, dtype=np.float64)


def _pwl_peak_points(points: Sequence[tuple[float, float]]) -> float:
    """Middle of the first run of points at the maximal y (as trap's (b + c) / 2)."""
    if not points:
        return math.nan
    ys = [float(p[1]) for p in points]
    first = ys.index(max(ys))
    last = first
    while last + 1 < len(ys) and ys[last + 1] == ys[first]:
        last += 1
    return 0.5 * (float(points[first][0]) + float(points[last][0]))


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
            "gauss(mean1, sigma1) left of mean1 times gauss(mean2, sigma2) right of mean2",
            lambda p: _check_positive(p, "sigma1", "sigma2"),
            _gauss2,
            _gauss2_peak,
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
        MFKind(
            "concave",
            ("inflection", "end"),
            "(e - i) / (2e - i - x) below e if i < e; (i - e) / (i - 2e + x) above e if i > e; 1",
            lambda p: _check_distinct(p, "inflection", "end"),
            _concave,
            lambda p: p["end"],
        ),
        MFKind(
            "cosine",
            ("center", "width"),
            "(1 + cos(2 pi (x - center) / width)) / 2 on center -+ width / 2, 0 outside",
            lambda p: _check_positive(p, "width"),
            _cosine,
            lambda p: p["center"],
        ),
        MFKind(
            "spike",
            ("center", "width"),
            "exp(-|10 (x - center) / width|)",
            lambda p: _check_positive(p, "width"),
            _spike,
            lambda p: p["center"],
        ),
        MFKind(
            "semiellipse",
            ("start", "end"),
            "sqrt(r^2 - (x - c)^2) / r on [start, end], r = |end - start| / 2, c its middle",
            lambda p: _check_distinct(p, "start", "end"),
            _semiellipse,
            lambda p: 0.5 * (p["start"] + p["end"]),
        ),
        MFKind(
            "binary",
            ("start", "direction"),
            "1 for x >= start (direction +1) or x <= start (direction -1), 0 elsewhere",
            lambda p: (
                []
                if p["direction"] in (-1.0, 1.0)
                else [f"needs direction +1 or -1, got {p['direction']:g}"]
            ),
            _binary,
            lambda p: math.inf if p["direction"] > 0 else -math.inf,
        ),
        MFKind(
            "arc",
            ("start", "end"),
            "quarter circle sqrt(r^2 - (x - end)^2) / |r|, r = end - start; 1 beyond end, 0 before",
            lambda p: _check_distinct(p, "start", "end"),
            _arc,
            lambda p: p["end"],
        ),
        MFKind(
            "pwl",
            (),
            "linear interpolation between points (x, y); first y before, last y after",
            lambda p: [],
            _needs_points,
            lambda p: math.nan,
            fields=("points",),
        ),
        MFKind(
            "hedge",
            (),
            "fuzzylite hedges (very, somewhat, extremely, seldom, any, not) or power P over a term",
            lambda p: [],
            _needs_base,
            lambda p: math.nan,
            role="input",
            fields=("hedges", "of"),
        ),
        MFKind(
            "function",
            (),
            "a formula of x (fuzzylite Function: fuzzytune.rulebase.expression), clipped to [0, 1]",
            lambda p: [],
            _needs_formula,
            lambda p: math.nan,
            fields=("formula",),
        ),
        MFKind(
            "singleton",
            ("value",),
            "1 at x == value, 0 elsewhere",
            lambda p: [],
            _singleton,
            lambda p: p["value"],
            role="output",
        ),
        MFKind(
            "constant",
            ("value",),
            "z = value (Takagi-Sugeno zero order)",
            lambda p: [],
            _not_a_membership("constant"),
            lambda p: p["value"],
            role="sugeno",
        ),
        MFKind(
            "linear",
            (),
            "z = c_1 x_1 + ... + c_k x_k + c_0 (Takagi-Sugeno first order)",
            lambda p: [],
            _not_a_membership("linear"),
            lambda p: math.nan,
            role="sugeno",
            fields=("constant", "coefficients"),
        ),
        MFKind(
            "formula",
            (),
            "z = a formula of the inputs (and earlier outputs) by name (fuzzylite Function)",
            lambda p: [],
            _not_a_membership("formula"),
            lambda p: math.nan,
            role="sugeno",
            fields=("formula",),
        ),
    )
}
#: Kinds allowed on input variables (membership functions of role "mf").
INPUT_KINDS = tuple(k for k, v in MF_KINDS.items() if v.role in ("mf", "input"))


def known_kinds() -> str:
    """Return the known kind names, comma separated (for error messages)."""
    return ", ".join(sorted(MF_KINDS))


def evaluate_mf(
    kind: str,
    params: Mapping[str, float],
    x: object,
    *,
    points: Sequence[tuple[float, float]] = (),
) -> FloatArray:
    """Evaluate a membership function.

    Parameters
    ----------
    kind : str
        A key of :data:`MF_KINDS` whose role is ``"mf"`` or ``"output"``.
    params : mapping of str to float
        The kind's named parameters.
    x : array_like
        Points of the universe, any shape.
    points : sequence of (float, float)
        Kind ``pwl`` only: its points (:func:`evaluate_term` passes them).

    Returns
    -------
    ndarray of float64
        Membership degrees in [0, 1], same shape as ``x``.

    Raises
    ------
    SpecError
        For ``constant`` and ``linear`` (not membership functions: see :func:`sugeno_value`)
        and for ``pwl`` without points.

    Examples
    --------
    >>> float(evaluate_mf("tri", {"a": 0.0, "b": 1.0, "c": 2.0}, 0.5))
    0.5
    """
    arr = np.asarray(x, dtype=np.float64)
    flat = np.atleast_1d(arr).ravel()
    if kind == "pwl":
        if not points:
            _needs_points(flat, params)
        y = pwl_values(flat, points)
    else:
        y = MF_KINDS[kind].function(flat, params)
    return np.clip(y, 0.0, 1.0).reshape(arr.shape)


def evaluate_term(term: Term, x: object) -> FloatArray:
    """Evaluate a term's membership function at ``x`` (any shape; pwl points included).

    Examples
    --------
    >>> t = Term("w", "pwl", {}, points=((0.0, 0.0), (2.0, 1.0)))
    >>> float(evaluate_term(t, 0.5))
    0.25
    """
    if term.kind == "function":
        return formula_values(term.formula, x)
    if term.kind == "hedge":
        if term.base is None or term.base.kind == "hedge":
            raise SpecError(f"hedge term {term.name!r} needs a base term that is not a hedge")
        y = evaluate_term(term.base, x)
        for name in reversed(term.hedges):
            y = np.asarray(hedge_function(name)(y), dtype=float)
        return y
    return evaluate_mf(term.kind, term.params, x, points=term.points)


def sugeno_value(term: Term, X: object) -> FloatArray:
    """The output value z of a Takagi-Sugeno term for each row of an input matrix.

    Parameters
    ----------
    term : Term
        Kind ``constant`` (z = value), ``linear`` (z = c_1 x_1 + ... + c_k x_k + c_0, summed
        left to right, then c_0 added: the order a C loop uses) or ``singleton`` (z = value).
    X : array_like, shape (n, k)
        Input values, one column per input in the order of ``RuleBase.inputs``.

    Returns
    -------
    ndarray of float64, shape (n,)

    Raises
    ------
    SpecError
        Another kind, or a linear term whose coefficients do not match the k columns.

    Examples
    --------
    >>> t = Term("l", "linear", {}, coefficients=(2.0, -1.0, 0.5))
    >>> sugeno_value(t, [[1.0, 3.0], [0.0, 0.0]]).tolist()
    [-0.5, 0.5]
    """
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim != 2:
        raise SpecError(f"sugeno_value needs an input matrix of shape (n, k), got {arr.shape}")
    n, k = arr.shape
    if term.kind in ("constant", "singleton"):
        return np.full(n, float(term.params["value"]))
    if term.kind != "linear":
        raise SpecError(
            f"term '{term.name}' of kind {term.kind} has no Takagi-Sugeno value "
            "(constant, linear or singleton)"
        )
    c = term.coefficients
    if len(c) != k + 1:
        raise SpecError(
            f"linear term '{term.name}' has {len(c)} coefficients, expected {k + 1} "
            f"(one per input, then the constant) for {k} input columns"
        )
    z = np.zeros(n)
    for i in range(k):
        z = z + float(c[i]) * arr[:, i]
    return z + float(c[k])


def term_peak(term: Term) -> float:
    """An abscissa of maximal membership (nan for linear, the value for constant)."""
    if term.kind == "pwl":
        return _pwl_peak_points(term.points)
    if term.kind == "hedge":  # increasing hedges keep the base's maxima; not / any do not
        keeps = term.base is not None and not {"not", "any"} & set(term.hedges)
        return term_peak(term.base) if keeps and term.base is not None else math.nan
    return float(MF_KINDS[term.kind].peak(term.params))


def term_problems(term: Term) -> list[tuple[str, str]]:
    """The kind's own constraints on a term with complete, finite parameters.

    Returns ``(key path suffix, message)`` pairs: the suffix is ``""`` (the term) or e.g.
    ``".points[2]"``. The number of linear coefficients is checked by
    :func:`fuzzytune.rulebase.validate.check` (it needs the rule base's inputs).
    """
    kind = MF_KINDS[term.kind]
    if term.kind == "function":
        return formula_problems(term.formula)
    if term.kind == "formula":  # the names it reads are checked by validate (it knows them)
        try:
            _parsed(term.formula)
        except ExpressionError as err:
            return [(".formula", f"formula {term.formula!r}: {err}")]
        return []
    if term.kind == "hedge":
        out = []
        if not term.hedges:
            out.append((".hedges", "a hedge term needs at least one hedge"))
        for i, h in enumerate(term.hedges):
            problem = hedge_problem(h)
            if problem is not None:
                out.append((f".hedges[{i}]", problem))
        if term.base is None or term.base.kind in ("hedge", *(
            k for k, v in MF_KINDS.items() if v.role != "mf"
        )):  # fmt: skip
            out.append((".of", "a hedge term needs 'of': a membership-function term of the "
                        "same variable that is not a hedge"))  # fmt: skip
        elif term.base.kind in MF_KINDS:
            out += [(f".of({term.base.name})" + s, m) for s, m in term_problems(term.base)]
        return out
    if term.kind == "pwl":
        return [("" if i is None else f".points[{i}]", m) for i, m in pwl_problems(term.points)]
    out = [("", f"{kind.name} {m}") for m in kind.check(term.params)]
    if term.kind == "linear":
        bad = [c for c in term.coefficients if not math.isfinite(c)]
        if bad:
            out.append(("", f"linear coefficients must be finite numbers, got {bad[0]!r}"))
    return out
