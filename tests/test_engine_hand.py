"""Hand-computed cases for every defuzzifier on tiny systems (values derived in comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _engine_bound import needs_kernel

from fuzzytune.engines.fast import FastEngine, evaluate
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable

ALWAYS = Variable("x", (0.0, 1.0), terms=(Term("any", "trap", {"a": 0, "b": 0, "c": 1, "d": 1}),))


def tri(name, a, b, c):
    return Term(name, "tri", {"a": a, "b": b, "c": c})


def system(terms, weights, **methods) -> RuleBase:
    """x is always 'any' (membership 1), so rule k fires with exactly weights[k]."""
    y = Variable("y", (0.0, 10.0), terms=tuple(terms), default=-1.0)
    rules = tuple(Rule(Is("x", "any"), (("y", t.name),), w) for t, w in zip(terms, weights))
    return RuleBase("tiny", (ALWAYS,), (y,), rules, Methods().replace(**methods))


def value(rb: RuleBase, defuzz: str, **kw) -> float:
    return evaluate(rb, {"x": 0.5}, defuzzification=defuzz, **kw)["y"]


# One triangle tri(0, 1, 4) at full strength: centroid (0 + 1 + 4) / 3; area 2, right of
# x the area is (4 - x)^2 / 6 = 1  ->  bisector 4 - sqrt(6); the peak is at 1.
FULL = {
    "centroid": 5.0 / 3.0,
    "bisector": 4.0 - math.sqrt(6.0),
    "mom": 1.0,
    "som": 1.0,
    "lom": 1.0,
}
# Clipped at 0.5 (min implication): rises on [0, 0.5], flat on [0.5, 2.5], falls on [2.5, 4].
# area 0.125 + 1 + 0.375 = 1.5; moment 1/24 + 1.5 + 1.125 = 8/3; centroid 16/9.
# Half area 0.75 = 0.125 + 0.5 (x - 0.5)  ->  bisector 1.75.
CLIPPED = {"centroid": 16.0 / 9.0, "bisector": 1.75, "mom": 1.5, "som": 0.5, "lom": 2.5}


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
@pytest.mark.parametrize("defuzz", sorted(FULL))
@pytest.mark.parametrize("aggregation", ["max", "sum", "min", "probor"])
def test_single_triangle_full_strength(defuzz, aggregation):
    """One rule at strength 1 gives the triangle's own centroid, bisector and peak."""
    rb = system([tri("t", 0, 1, 4)], [1.0], aggregation=aggregation)
    assert value(rb, defuzz) == pytest.approx(FULL[defuzz], abs=1e-9)


@pytest.mark.parametrize("defuzz", sorted(CLIPPED))
def test_single_triangle_clipped(defuzz):
    """Implication min clips the triangle at the firing strength 0.5."""
    rb = system([tri("t", 0, 1, 4)], [0.5])
    assert value(rb, defuzz) == pytest.approx(CLIPPED[defuzz], abs=1e-9)


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
@pytest.mark.parametrize("defuzz", sorted(FULL))
def test_single_triangle_scaled(defuzz):
    """Implication prod scales the triangle: same centroid, bisector and peak as full."""
    rb = system([tri("t", 0, 1, 4)], [0.5], implication="prod")
    assert value(rb, defuzz) == pytest.approx(FULL[defuzz], abs=1e-9)


# tri(0, 1, 4) clipped at 0.5 (area 1.5, moment 8/3) and trap(6, 8, 9, 10) at 1 (area 2.5,
# moment 22/3 + 17/2 + 14/3 = 20.5): disjoint, so max and sum agree. centroid 139/24.
# half area 2 = 1.5 + (x - 6)^2 / 4  ->  bisector 6 + sqrt(2); the maximum is B's plateau.
TWO = {
    "centroid": (8.0 / 3.0 + 20.5) / 4.0,
    "bisector": 6.0 + math.sqrt(2.0),
    "mom": 8.5,
    "som": 8.0,
    "lom": 9.0,
}


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
@pytest.mark.parametrize("defuzz", sorted(TWO))
@pytest.mark.parametrize("aggregation", ["max", "sum"])
def test_two_disjoint_sets(defuzz, aggregation):
    """Two disjoint implied sets: hand-integrated moments and the taller plateau."""
    trap = Term("b", "trap", {"a": 6, "b": 8, "c": 9, "d": 10})
    rb = system([tri("a", 0, 1, 4), trap], [0.5, 1.0], aggregation=aggregation)
    assert value(rb, defuzz) == pytest.approx(TWO[defuzz], abs=1e-9)


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
def test_bisector_in_a_gap_and_mom_of_isolated_peaks():
    """Equal areas on both sides of a gap: bisector is the gap's middle; two peaks: mom between."""
    rb = system([tri("a", 0, 1, 2), tri("b", 6, 7, 8)], [1.0, 1.0])
    assert value(rb, "bisector") == pytest.approx(4.0, abs=1e-9)
    assert value(rb, "som") == pytest.approx(1.0, abs=1e-9)
    assert value(rb, "lom") == pytest.approx(7.0, abs=1e-9)
    assert value(rb, "mom") == pytest.approx(4.0, abs=1e-9)
    assert value(rb, "centroid") == pytest.approx(4.0, abs=1e-9)


# min of tri(0, 5, 10) and tri(2, 6, 10): (x - 2) / 4 up to the crossing x = 50/9 (height 8/9),
# then (10 - x) / 5: a triangle (2, 0), (50/9, 8/9), (10, 0). centroid (2 + 50/9 + 10) / 3;
# right of x its area is (10 - x)^2 / 10 = 16/9 (half of 32/9)  ->  bisector 10 - sqrt(160/9).
MIN_CASE = {
    "centroid": (12.0 + 50.0 / 9.0) / 3.0,
    "bisector": 10.0 - math.sqrt(160.0 / 9.0),
    "mom": 50.0 / 9.0,
    "som": 50.0 / 9.0,
    "lom": 50.0 / 9.0,
}


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
@pytest.mark.parametrize("defuzz", sorted(MIN_CASE))
def test_min_aggregation_crossing(defuzz):
    """Min aggregation: the peak is the crossing of two implied sets, found exactly."""
    rb = system([tri("a", 0, 5, 10), tri("b", 2, 6, 10)], [1.0, 1.0], aggregation="min")
    assert value(rb, defuzz) == pytest.approx(MIN_CASE[defuzz], abs=1e-9)


def test_max_aggregation_crossing_peak():
    """Max of two triangles clipped differently: the maximum plateau is the higher clip."""
    # tri(0, 4, 8) at 0.4: plateau [1.6, 6.4]; tri(2, 5, 10) at 0.6: plateau [3.8, 7.0].
    rb = system([tri("a", 0, 4, 8), tri("b", 2, 5, 10)], [0.4, 0.6])
    assert value(rb, "som") == pytest.approx(3.8, abs=1e-9)
    assert value(rb, "lom") == pytest.approx(7.0, abs=1e-9)
    assert value(rb, "mom") == pytest.approx(5.4, abs=1e-9)


def test_sum_aggregation_is_the_plain_sum():
    """Sum: overlapping sets add up (unbounded); the plateau of the sum is the maximum."""
    # tri(0, 5, 10) at 1 and trap(4, 5, 6, 7) at 1 on [4, 7]: sum peaks at x = 5 with 2.
    trap = Term("b", "trap", {"a": 4, "b": 5, "c": 6, "d": 7})
    rb = system([tri("a", 0, 5, 10), trap], [1.0, 1.0], aggregation="sum")
    engine = FastEngine(rb)
    out, ex = engine.evaluate({"x": 0.5}, explain=True)
    assert ex.aggregate["y"].max() == pytest.approx(2.0)
    assert value(rb, "som", aggregation="sum") == pytest.approx(5.0, abs=1e-9)
    assert value(rb, "lom", aggregation="sum") == pytest.approx(5.0, abs=1e-9)
    # centroid = (5 * 5 + 5.5 * 2) / (5 + 2): areas 5 and 2, centroids 5 and 5.5
    assert out["y"] == pytest.approx(36.0 / 7.0, abs=1e-9)


def test_terms_beyond_the_range_are_cut_at_the_range():
    """Only the part of a set inside the output range counts (MATLAB samples only the range)."""
    # trap(8, 12, 14, 16) on [0, 10] at strength 1: the ramp 8..10, y = (x - 8) / 4.
    # area = 2 * 0.5 / 2 = 0.5; moment = int_8^10 x (x - 8) / 4 dx = 14/3 -> centroid 28/3.
    trap = Term("t", "trap", {"a": 8, "b": 12, "c": 14, "d": 16})
    rb = system([trap], [1.0])
    assert value(rb, "centroid") == pytest.approx(28.0 / 3.0, abs=1e-9)
    assert value(rb, "som") == pytest.approx(10.0, abs=1e-9)
    # clipped at 0.25: flat from 9 to 10; area 0.125 + 0.25, moment 17/24*... by formula
    rb = system([trap], [0.25])
    area = 0.5 * 1 * 0.25 + 1 * 0.25
    moment = (8 * 0.25 + 9 * 0.5) / 6.0 + 0.25 * (100 - 81) / 2
    assert value(rb, "centroid") == pytest.approx(moment / area, abs=1e-9)
    assert value(rb, "mom") == pytest.approx(9.5, abs=1e-9)


def test_gauss_output_prod_sum_centroid_is_the_truncated_normal_mean():
    """A Gaussian output term (prod + sum + centroid) gives the truncated normal's mean."""
    g = Term("g", "gauss", {"mean": 3.0, "sigma": 1.0})
    rb = system([g], [0.7], implication="prod", aggregation="sum")
    assert FastEngine(rb).modes == {"y": "additive"}
    alpha, beta = -3.0, 7.0
    phi = lambda z: math.exp(-z * z / 2) / math.sqrt(2 * math.pi)  # noqa: E731
    cdf = lambda z: 0.5 * (1 + math.erf(z / math.sqrt(2)))  # noqa: E731
    expected = 3.0 + (phi(alpha) - phi(beta)) / (cdf(beta) - cdf(alpha))
    assert value(rb, "centroid") == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("defuzz", ["centroid", "bisector", "mom", "som", "lom"])
def test_gauss_output_sampled_symmetric(defuzz):
    """A symmetric Gaussian output (sampled mode) defuzzifies to its mean for every method."""
    g = Term("g", "gauss", {"mean": 5.0, "sigma": 1.0})
    rb = system([g], [0.6], resolution=1001)
    assert FastEngine(rb).modes == {"y": "sampled"}
    # clipped at 0.6: the plateau is where exp(-(x - 5)^2 / 2) >= 0.6, found to one sample
    half_width = math.sqrt(2.0 * math.log(1.0 / 0.6))
    expected = {"som": 5.0 - half_width, "lom": 5.0 + half_width}.get(defuzz, 5.0)
    step = 10.0 / 1000
    assert value(rb, defuzz) == pytest.approx(expected, abs=step if defuzz in "somlom" else 1e-9)


def test_weight_multiplies_firing():
    """A rule's weight multiplies its firing strength (shown in the explanation)."""
    rb = system([tri("a", 0, 1, 4), tri("b", 5, 6, 9)], [0.3, 0.9])
    _, ex = FastEngine(rb).evaluate({"x": np.array([0.1, 0.9])}, explain=True)
    np.testing.assert_allclose(ex.firing, [[0.3, 0.9], [0.3, 0.9]])
    assert ex.fired(0)[0] == ("rule 1", pytest.approx(0.9))


# trap(2, 2, 4, 6) (a vertical edge at 2, inside the range) clipped at 0.5: 0.5 on [2, 5], then
# (6 - x) / 2 down to 6. area 1.5 + 0.25; moment 5.25 + 4/3; half area 0.875 = 0.5 (x - 2).
JUMP = {
    "centroid": (5.25 + 4.0 / 3.0) / 1.75,
    "bisector": 3.75,
    "mom": 3.5,
    "som": 2.0,
    "lom": 5.0,
}


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
@pytest.mark.parametrize("defuzz", sorted(JUMP))
@pytest.mark.parametrize("aggregation", ["max", "sum", "min"])
def test_vertical_edge_inside_the_range(defuzz, aggregation):
    """A jump inside the range (one-sided values from Gauss nodes) is integrated exactly."""
    trap = Term("j", "trap", {"a": 2, "b": 2, "c": 4, "d": 6})
    rb = system([trap], [0.5], aggregation=aggregation)
    assert value(rb, defuzz) == pytest.approx(JUMP[defuzz], abs=1e-9)


@pytest.mark.parametrize("defuzz", sorted(FULL))
@pytest.mark.parametrize("kind", ["tri", "gauss"])
def test_probor_keeps_tiny_strengths(defuzz, kind):
    """Rules firing at 1e-20 under probor: a real set (not an "empty" one -> default).

    For strengths this small probor(a, b) = a + b - ab equals a + b to 1e-20 relative, so the
    plain sum (computed without cancellation) is the oracle; 1 - (1 - a)(1 - b) would be 0.
    """
    if kind == "tri":
        terms = [tri("a", 0, 2, 6), tri("b", 3, 7, 9)]
    else:
        terms = [
            Term("a", "gauss", {"mean": 3.0, "sigma": 1.0}),
            Term("b", "gauss", {"mean": 6.0, "sigma": 1.5}),
        ]
    rb = system(terms, [1e-20, 3e-20], aggregation="probor", implication="prod")
    expected = value(rb, defuzz, aggregation="sum")
    got = value(rb, defuzz)
    assert got != -1.0  # not the default of an "empty" aggregate
    # tri: both exact; gauss: probor is sampled (step s = 0.01, error O(s^2)), sum additive
    assert got == pytest.approx(expected, abs=1e-9 if kind == "tri" else 1e-4)


def test_probor_or_keeps_tiny_memberships():
    """``or`` = probor of two memberships near 1e-30 is their sum, not 0."""
    x = Variable(
        "x",
        (0.0, 1.0),
        terms=(
            Term("a", "gauss", {"mean": -1.0, "sigma": 0.1}),
            Term("b", "gauss", {"mean": -1.2, "sigma": 0.12}),
        ),
    )
    y = Variable("y", (0.0, 10.0), terms=(tri("t", 0, 5, 10),), default=-1.0)
    from fuzzytune.rulebase.model import Or

    rule = Rule(Or((Is("x", "a"), Is("x", "b"))), (("y", "t"),))
    rb = RuleBase("tiny-or", (x,), (y,), (rule,), Methods(or_="probor"))
    engine = FastEngine(rb)
    pt = np.array([[0.9]])
    mu_a = math.exp(-0.5 * (1.9 / 0.1) ** 2)
    mu_b = math.exp(-0.5 * (2.1 / 0.12) ** 2)
    assert engine.firing(pt)[0, 0] == pytest.approx(mu_a + mu_b, rel=1e-12)
    assert engine.evaluate({"x": 0.9})["y"] == pytest.approx(5.0, abs=1e-9)


TINY_H = [1e-4, 1.7e-6, 1e-10, 1e-16, 1e-30]


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
@pytest.mark.parametrize("h", TINY_H)
@pytest.mark.parametrize("aggregation", ["max", "sum", "min", "probor"])
def test_tiny_firing_strength_keeps_the_clipped_shape(h, aggregation):
    """A rule firing at h << 1 clips tri(0, 5, 10) on [0, 20] to a flat top [5h, 10 - 5h].

    By hand: centroid = bisector = mom = 5 (symmetric), som = 5h, lom = 10 - 5h. The clip
    points lose h's digits to cancellation (for h = 1e-16 the right one rounds onto the
    corner 10, where the set then drops by h inside the range): the engine must not.
    """
    y = Variable("y", (0.0, 20.0), terms=(tri("t", 0, 5, 10),), default=-1.0)
    rb = RuleBase("tiny-h", (ALWAYS,), (y,), (Rule(Is("x", "any"), (("y", "t"),), h),))
    rb = rb.with_methods(aggregation=aggregation)
    expected = {"centroid": 5.0, "bisector": 5.0, "mom": 5.0, "som": 5 * h, "lom": 10 - 5 * h}
    for defuzz, want in expected.items():
        assert value(rb, defuzz) == pytest.approx(want, abs=1e-9), defuzz


@needs_kernel  # hand values to round-off: the exact kernel (the fallback is within one step)
@pytest.mark.parametrize("h", TINY_H)
def test_tiny_firing_strength_off_centre_plateau(h):
    """tri(3.14, 12.69, 12.96) on [0, 10] clipped at h: som = 3.14 + 9.55 h, lom = 10."""
    a, b, c = 3.138840868190135, 12.693365420419681, 12.955358972627376
    y = Variable("y", (0.0, 10.0), terms=(tri("t", a, b, c),), default=-1.0)
    rb = RuleBase("tiny-h2", (ALWAYS,), (y,), (Rule(Is("x", "any"), (("y", "t"),), h),))
    left = a + h * (b - a)
    for aggregation in ("max", "sum", "min", "probor"):
        rbm = rb.with_methods(aggregation=aggregation)
        assert value(rbm, "som") == pytest.approx(left, abs=1e-9)
        assert value(rbm, "lom") == pytest.approx(10.0, abs=1e-9)
        assert value(rbm, "mom") == pytest.approx(0.5 * (left + 10.0), abs=1e-9)
