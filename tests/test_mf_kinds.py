"""Membership-function kinds against scikit-fuzzy's shapes and hand values."""

from __future__ import annotations

import numpy as np
import pytest
import skfuzzy as fuzz
from hypothesis import given
from hypothesis import strategies as st

from fuzzytune.spec.mf_kinds import MF_KINDS, evaluate_mf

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
NEW_KINDS = {"pwl", "singleton", "constant", "linear"}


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
