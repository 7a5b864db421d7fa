"""Membership-function kinds against scikit-fuzzy's shapes and hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import skfuzzy as fuzz
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzytune.errors import SpecError
from fuzzytune.rulebase.mf_kinds import (
    INPUT_KINDS,
    MF_KINDS,
    evaluate_mf,
    evaluate_term,
    pwl_problems,
    sugeno_value,
    term_peak,
)
from fuzzytune.rulebase.model import Term

X = np.linspace(-3.0, 3.0, 1201)

CASES = [
    ("gauss", {"mean": 0.3, "sigma": 0.7}, lambda x: fuzz.gaussmf(x, 0.3, 0.7)),
    (
        "gauss2",
        {"mean1": -0.5, "sigma1": 0.4, "mean2": 0.8, "sigma2": 1.1},
        lambda x: fuzz.gauss2mf(x, -0.5, 0.4, 0.8, 1.1),
    ),
    ("trap", {"a": -1, "b": 0, "c": 0.5, "d": 2}, lambda x: fuzz.trapmf(x, [-1, 0, 0.5, 2])),
    ("tri", {"a": -1, "b": 0.2, "c": 2}, lambda x: fuzz.trimf(x, [-1, 0.2, 2])),
    (
        "gbell",
        {"width": 0.8, "slope": 2.5, "center": 0.1},
        lambda x: fuzz.gbellmf(x, 0.8, 2.5, 0.1),
    ),
    ("sigmoid", {"center": 0.4, "slope": 3.0}, lambda x: fuzz.sigmf(x, 0.4, 3.0)),
    (
        "dsigmoid",
        {"center1": -1.0, "slope1": 4.0, "center2": 1.0, "slope2": 4.0},
        lambda x: fuzz.dsigmf(x, -1.0, 4.0, 1.0, 4.0),
    ),
    (
        "psigmoid",
        {"center1": -1.0, "slope1": 4.0, "center2": 1.0, "slope2": -4.0},
        lambda x: fuzz.psigmf(x, -1.0, 4.0, 1.0, -4.0),
    ),
    ("s", {"a": -1.0, "b": 1.5}, lambda x: fuzz.smf(x, -1.0, 1.5)),
    ("z", {"a": -1.0, "b": 1.5}, lambda x: fuzz.zmf(x, -1.0, 1.5)),
    ("pi", {"a": -2, "b": -1, "c": 0.5, "d": 2}, lambda x: fuzz.pimf(x, -2, -1, 0.5, 2)),
]


@pytest.mark.parametrize(("kind", "params", "reference"), CASES, ids=[c[0] for c in CASES])
def test_kind_matches_skfuzzy(kind, params, reference):
    """Each kind equals scikit-fuzzy's function of the same shape."""
    np.testing.assert_allclose(evaluate_mf(kind, params, X), reference(X), atol=1e-12)


#: Kinds without a scikit-fuzzy function: tested below against np.interp / by hand.
#: (function: tests/test_expression.py)
NEW_KINDS = {"pwl", "singleton", "constant", "linear", "hedge", "function", "formula"}
#: fuzzylite's own kinds: tested against pyfuzzylite's Term classes (test_mf_kinds_fuzzylite.py)
NEW_KINDS |= {"concave", "cosine", "spike", "semiellipse", "binary", "arc"}


def test_every_kind_is_covered():
    """Every registered kind has a scikit-fuzzy comparison case or its own tests below."""
    assert {c[0] for c in CASES} | NEW_KINDS == set(MF_KINDS)


def test_hand_values():
    """A few values computed by hand."""
    assert evaluate_mf("tri", {"a": 0, "b": 1, "c": 3}, 2.0) == pytest.approx(0.5)
    assert evaluate_mf("trap", {"a": 0, "b": 0, "c": 1, "d": 2}, 0.0) == pytest.approx(1.0)
    assert evaluate_mf("gauss", {"mean": 1, "sigma": 2}, 3.0) == pytest.approx(np.exp(-0.5))
    assert evaluate_mf("s", {"a": 0, "b": 2}, 0.5) == pytest.approx(0.125)
    assert evaluate_mf("gbell", {"width": 1, "slope": 1, "center": 0}, 1.0) == pytest.approx(0.5)


@pytest.mark.parametrize("sigma", [1e-200, 1e-300, 5e-324])
def test_tiny_sigma_is_a_crisp_spike_not_nan(sigma):
    """sigma ** 2 underflows for a tiny sigma; the formula must still give 1 at the mean."""
    y = evaluate_mf("gauss", {"mean": 0.5, "sigma": sigma}, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_array_equal(y, [0.0, 1.0, 0.0])
    p2 = {"mean1": 0.2, "sigma1": sigma, "mean2": 0.4, "sigma2": sigma}
    y2 = evaluate_mf("gauss2", p2, np.array([0.1, 0.2, 0.3, 0.4, 0.5]))
    np.testing.assert_array_equal(y2, [0.0, 1.0, 1.0, 1.0, 0.0])


def test_shape_is_kept():
    """Scalars stay 0-d and arrays keep their shape."""
    assert evaluate_mf("gauss", {"mean": 0, "sigma": 1}, 0.0).shape == ()
    assert evaluate_mf("gauss", {"mean": 0, "sigma": 1}, np.zeros((3, 4))).shape == (3, 4)


@given(
    kind=st.sampled_from(sorted(set(MF_KINDS) - NEW_KINDS)),
    x=st.floats(-1e6, 1e6, allow_nan=False),
    seed=st.integers(0, 2**32 - 1),
)
def test_membership_in_unit_interval(kind, x, seed):
    """Memberships stay in [0, 1] for any valid parameters and any finite input."""
    rng = np.random.default_rng(seed)
    names = MF_KINDS[kind].params
    params = dict(zip(names, np.sort(rng.uniform(-5, 5, len(names)))))
    for n in ("sigma", "sigma1", "sigma2", "width", "slope"):
        if n in params:
            params[n] = abs(params[n]) + 0.01
    if MF_KINDS[kind].check(params):
        return
    y = float(evaluate_mf(kind, params, x))
    assert 0.0 <= y <= 1.0


def _logistic_decimal(z: float) -> float:
    """1 / (1 + exp(-z)) in 60-digit decimal arithmetic (an independent reference)."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 60
        return float(1 / (1 + (-Decimal(z)).exp()))


@pytest.mark.parametrize("z", [-740.0, -700.0, -300.0, -40.0, -37.5, -5.0, 0.0, 3.0, 40.0, 800.0])
def test_issue_13_sigmoid_is_the_documented_logistic_without_underflow(z):
    """The sigmoid is 1 / (1 + exp(-z)) to a few ulps over its whole range, tails included.

    A tanh form rounds z = -40 (6e-18) and everything below to exactly 0, which turns a
    weakly fired rule into a zero one (under min aggregation: an empty aggregate). Relative
    tolerance 1e-14 (a few ulps of exp and one division) for the positive values; exp itself
    underflows only below z = -745.
    """
    got = float(evaluate_mf("sigmoid", {"center": 0.0, "slope": 1.0}, z))
    ref = _logistic_decimal(z)
    assert got > 0.0
    assert got == pytest.approx(ref, rel=1e-14)


def test_issue_13_dsigmoid_and_psigmoid_keep_their_tails():
    """dsigmoid where both sigmoids are ~1 (difference of complements, no cancellation) and
    psigmoid far in the tail stay positive and equal the 60-digit reference to 1e-12."""
    x = 60.0
    p = {"center1": 0.0, "slope1": 1.0, "center2": 2.0, "slope2": 1.0}
    got = float(evaluate_mf("dsigmoid", p, x))
    ref = _logistic_decimal(-(x - 2.0)) - _logistic_decimal(-x)
    assert got > 0.0
    assert got == pytest.approx(ref, rel=1e-12)
    q = {"center1": 0.0, "slope1": 1.0, "center2": 0.0, "slope2": -1.0}
    got = float(evaluate_mf("psigmoid", q, 50.0))
    ref = _logistic_decimal(50.0) * _logistic_decimal(-50.0)
    assert got == pytest.approx(ref, rel=1e-12)


# -- issue 20: pwl, singleton, constant, linear ------------------------------------------------


def pwl(*points):
    return Term("w", "pwl", {}, points=tuple((float(x), float(y)) for x, y in points))


def test_pwl_hand_values_steps_plateaus_and_outside():
    """Hand-computed degrees: interpolation, a plateau, a vertical step (the last y at that
    x), a degree between 0 and 1 and the end values outside the points."""
    t = pwl((0, 0.2), (1, 1), (2, 1), (2, 0.4), (4, 0))
    x = np.array([-5.0, 0.0, 0.5, 1.0, 1.5, 2.0, 2.0 - 1e-12, 3.0, 4.0, 9.0])
    want = [0.2, 0.2, 0.6, 1.0, 1.0, 0.4, 1.0, 0.2, 0.0, 0.0]
    np.testing.assert_allclose(evaluate_term(t, x), want, atol=1e-12)


def test_pwl_single_point_is_constant():
    """One point: that degree everywhere (fuzzylite Discrete with one pair)."""
    np.testing.assert_array_equal(evaluate_term(pwl((3, 0.25)), [-1.0, 3.0, 8.0]), [0.25] * 3)


def test_pwl_step_at_the_first_and_last_point():
    """Steps at the ends: left of the first x the first y, from the last x on the last y."""
    t = pwl((0, 0), (0, 1), (1, 1), (1, 0.5))
    np.testing.assert_allclose(
        evaluate_term(t, [-1e-9, 0.0, 0.5, 1.0, 2.0]), [0.0, 1.0, 1.0, 0.5, 0.5]
    )


def test_pwl_equals_np_interp_and_skfuzzy_trapmf():
    """Strictly increasing x: np.interp (an independent reference, which also holds the end
    values); four points 0-1-1-0: scikit-fuzzy's trapmf."""
    rng = np.random.default_rng(3)
    xs = np.sort(rng.uniform(-2, 2, 7))
    ys = rng.uniform(0, 1, 7)
    t = pwl(*zip(xs, ys))
    np.testing.assert_allclose(evaluate_term(t, X), np.interp(X, xs, ys), atol=1e-12)
    trap = pwl((-1, 0), (0, 1), (0.5, 1), (2, 0))
    np.testing.assert_allclose(evaluate_term(trap, X), fuzz.trapmf(X, [-1, 0, 0.5, 2]), atol=1e-12)


def test_pwl_keeps_shape_and_needs_points():
    """Shapes are kept; evaluate_mf('pwl') without points is a clear error."""
    assert evaluate_term(pwl((0, 0), (1, 1)), np.zeros((2, 3))).shape == (2, 3)
    with pytest.raises(SpecError, match="evaluated from its points"):
        evaluate_mf("pwl", {}, 0.5)


@pytest.mark.parametrize(
    ("points", "want"),
    [
        ([(0, 0), (1, 1), (0.5, 0)], [(2, "pwl needs x non-decreasing, got x[2]=0.5 < x[1]=1")]),
        ([(0, 0), (1, 1.5)], [(1, "pwl needs 0 <= y <= 1, got y[1]=1.5")]),
        ([(0, -0.1)], [(0, "pwl needs 0 <= y <= 1, got y[0]=-0.1")]),
        ([], [(None, "pwl needs at least one point (points = [[x, y], ...])")]),
        ([(0, float("nan"))], [(0, "pwl point 0 must be two finite numbers, got [0, nan]")]),
        ([(0, 0), (0, 1), (0, 0.5)], []),
    ],
)
def test_pwl_problems(points, want):
    """One message per problem, with the index of the point."""
    assert pwl_problems(points) == want


def test_singleton_is_one_only_at_its_value():
    """A singleton: 1 at x == value, 0 elsewhere (sampled plots draw it as a stem)."""
    y = evaluate_mf("singleton", {"value": 0.5}, np.array([0.0, 0.5, 0.5 + 1e-15, 1.0]))
    np.testing.assert_array_equal(y, [0.0, 1.0, 0.0, 0.0])


@pytest.mark.parametrize("kind", ["constant", "linear"])
def test_sugeno_kinds_are_not_membership_functions(kind):
    """evaluate_mf refuses constant/linear with a message naming sugeno_value."""
    with pytest.raises(SpecError, match="not a membership function.*sugeno_value"):
        evaluate_mf(kind, {"value": 1.0}, 0.5)


def test_sugeno_value_hand_computed():
    """z = c1 x1 + c2 x2 + c0 row by row; constant and singleton give their value."""
    lin = Term("l", "linear", {}, coefficients=(2.0, -3.0, 0.5))
    X = np.array([[0.0, 0.0], [1.0, 1.0], [2.5, -1.0]])
    np.testing.assert_allclose(sugeno_value(lin, X), [0.5, -0.5, 8.5])
    const = Term("c", "constant", {"value": 4.0})
    np.testing.assert_array_equal(sugeno_value(const, X), [4.0, 4.0, 4.0])
    assert sugeno_value(Term("s", "singleton", {"value": -1.0}), X).tolist() == [-1.0] * 3


def test_sugeno_value_sums_left_to_right_then_adds_the_constant():
    """The documented order (what a C loop does): ((c1 x1 + c2 x2) + c3 x3) + c0, bit for bit."""
    rng = np.random.default_rng(0)
    c = rng.normal(size=4) * 1e3
    X = rng.normal(size=(200, 3))
    want = [((c[0] * r[0] + c[1] * r[1]) + c[2] * r[2]) + c[3] for r in X.tolist()]
    got = sugeno_value(Term("l", "linear", {}, coefficients=tuple(c)), X)
    assert got.tolist() == want


def test_sugeno_value_refuses_mismatches():
    """A wrong column count, a 1-D input or a membership-function kind: one clear error."""
    lin = Term("l", "linear", {}, coefficients=(1.0, 0.0))
    with pytest.raises(SpecError, match="has 2 coefficients, expected 3"):
        sugeno_value(lin, np.zeros((4, 2)))
    with pytest.raises(SpecError, match=r"shape \(n, k\)"):
        sugeno_value(lin, np.zeros(4))
    with pytest.raises(SpecError, match="kind tri has no Takagi-Sugeno value"):
        sugeno_value(Term("t", "tri", {"a": 0, "b": 1, "c": 2}), np.zeros((1, 1)))


def test_term_peaks_of_the_new_kinds():
    """pwl: middle of its first maximal run of points; singleton/constant: value; linear: nan."""
    assert term_peak(pwl((0, 0), (1, 1), (3, 1), (4, 0))) == 2.0
    assert term_peak(pwl((0, 0.5), (1, 0.2), (2, 0.5))) == 0.0
    assert term_peak(Term("s", "singleton", {"value": 7.0})) == 7.0
    assert term_peak(Term("c", "constant", {"value": -2.0})) == -2.0
    assert math.isnan(term_peak(Term("l", "linear", {}, coefficients=(1.0, 0.0))))


def test_roles_and_input_kinds():
    """Only membership functions of role 'mf' are allowed on inputs (pwl is)."""
    assert "pwl" in INPUT_KINDS and "gauss" in INPUT_KINDS
    assert not {"singleton", "constant", "linear"} & set(INPUT_KINDS)
    assert MF_KINDS["singleton"].role == "output"
    assert {MF_KINDS[k].role for k in ("constant", "linear")} == {"sugeno"}
    assert MF_KINDS["linear"].keys == ("constant", "coefficients")
    assert MF_KINDS["pwl"].keys == ("points",)


@settings(max_examples=60, deadline=None)
@given(
    xs=st.lists(st.integers(-6, 6), min_size=1, max_size=7),
    ys=st.lists(st.floats(0, 1), min_size=7, max_size=7),
)
def test_pwl_equals_pyfuzzylite_discrete(xs, ys):
    """Property: pwl equals pyfuzzylite 8's Discrete (an independent implementation, used as
    a test oracle only) everywhere, at steps (repeated x), at the points and outside them."""
    import fuzzylite as fl

    points = tuple(zip(sorted(float(x) / 2 for x in xs), ys))
    oracle = fl.Discrete("d", np.array(points, dtype=float))
    probe = np.unique(np.concatenate([np.linspace(-4, 4, 81), [p[0] for p in points]]))
    want = [float(oracle.membership(float(x))) for x in probe]
    np.testing.assert_allclose(evaluate_term(pwl(*points), probe), want, atol=1e-12)
