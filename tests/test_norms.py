"""fuzzylite's t-norms and s-norms (fuzzytune.rulebase.norms) against pyfuzzylite's Norm classes
(the test oracle, GPL: tests only), in the engine against a pyfuzzylite engine, and through the
formats."""

from __future__ import annotations

from fractions import Fraction

import fuzzylite as fl
import numpy as np
import pytest
from _fuzzylite import fuzzylite_engine, fuzzylite_evaluate

from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.reference import SkfuzzyEngine
from fuzzytune.formats.fcl import dumps_fcl, loads_fcl
from fuzzytune.formats.fis import dumps_fis, loads_fis
from fuzzytune.formats.fll import dumps_fll, loads_fll
from fuzzytune.rulebase.model import (
    AND_METHODS,
    OR_METHODS,
    And,
    Is,
    Methods,
    Not,
    Or,
    Rule,
    RuleBase,
    Term,
    Variable,
)
from fuzzytune.rulebase.norms import SNORMS, TNORMS, norm

ORACLE = {
    "min": fl.Minimum,
    "prod": fl.AlgebraicProduct,
    "bounded_difference": fl.BoundedDifference,
    "drastic_product": fl.DrasticProduct,
    "einstein_product": fl.EinsteinProduct,
    "hamacher_product": fl.HamacherProduct,
    "nilpotent_minimum": fl.NilpotentMinimum,
    "max": fl.Maximum,
    "probor": fl.AlgebraicSum,
    "bounded_sum": fl.BoundedSum,
    "drastic_sum": fl.DrasticSum,
    "einstein_sum": fl.EinsteinSum,
    "hamacher_sum": fl.HamacherSum,
    "nilpotent_maximum": fl.NilpotentMaximum,
    "normalized_sum": fl.NormalizedSum,
}
# a grid with the special points 0, 1 and pairs summing to exactly 1
_G = np.unique(np.concatenate([np.linspace(0.0, 1.0, 41), [0.3, 0.7, 1e-12, 1 - 1e-12]]))
A, B = (v.ravel() for v in np.meshgrid(_G, _G))


def test_names_are_the_models():
    assert tuple(TNORMS) == AND_METHODS and tuple(SNORMS) == OR_METHODS
    assert set(ORACLE) == set(TNORMS) | set(SNORMS)


@pytest.mark.parametrize("name", sorted(ORACLE))
def test_norm_matches_pyfuzzylite(name):
    ours = norm(name)(A, B)
    ref = np.asarray(ORACLE[name]().compute(A, B), dtype=float)
    if name == "hamacher_sum":  # ours is its stable form: fuzzylite's loses digits near (1, 1)
        near = (A > 0.99) & (B > 0.99)
        np.testing.assert_allclose(ours[~near], ref[~near], rtol=0, atol=1e-14)
        for a, b, got in zip(A[near], B[near], ours[near], strict=True):
            fa, fb = Fraction(a), Fraction(b)  # exact rational arithmetic
            exact = 1 if fa * fb == 1 else (fa + fb - 2 * fa * fb) / (1 - fa * fb)
            assert abs(got - float(exact)) <= 1e-15, (a, b)
        return
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-15)
    assert ((ours >= 0) & (ours <= 1 + 1e-9)).all()  # hamacher_sum rounds 1e-12 above 1


@pytest.mark.parametrize("name", sorted(ORACLE))
def test_norm_axioms(name):
    """Commutative; 1 (t-norm) / 0 (s-norm) is neutral; associative up to round-off."""
    f = norm(name)
    np.testing.assert_allclose(f(A, B), f(B, A), atol=1e-15)
    unit = np.ones_like(A) if name in TNORMS else np.zeros_like(A)
    np.testing.assert_allclose(f(A, unit), A, atol=1e-15)
    # on a plain grid: hamacher_sum's 1 - a b cancels near (1, 1) (fuzzylite's formula too)
    a, b = (v.ravel() for v in np.meshgrid(np.linspace(0, 1, 21), np.linspace(0, 1, 21)))
    c = np.roll(b, 7)
    np.testing.assert_allclose(f(f(a, b), c), f(a, f(b, c)), atol=1e-9)


def test_hand_values():
    h = np.float64(0.5)
    assert norm("einstein_product")(h, h) == pytest.approx(0.25 / 1.25)
    assert norm("hamacher_product")(h, h) == pytest.approx(0.25 / 0.75)
    assert norm("bounded_difference")(h, np.float64(0.6)) == pytest.approx(0.1)
    assert norm("nilpotent_minimum")(h, h) == 0.0  # a + b = 1 is not > 1
    assert norm("einstein_sum")(h, h) == pytest.approx(0.8)
    assert norm("hamacher_sum")(h, h) == pytest.approx(0.5 / 0.75)
    assert norm("drastic_sum")(h, h) == 1.0
    assert norm("normalized_sum")(np.float64(0.7), np.float64(0.6)) == 1.0


def _rulebase(and_: str, or_: str) -> RuleBase:
    def tri(name, a, b, c):
        return Term(name, "tri", {"a": a, "b": b, "c": c})

    x = Variable("x", (0.0, 1.0), terms=(tri("lo", -1, 0, 1), tri("hi", 0, 1, 2)))
    y = Variable("y", (0.0, 1.0), terms=(tri("lo", -1, 0, 1), tri("hi", 0, 1, 2)))
    z = Variable("z", (0.0, 1.0), terms=(tri("lo", -1, 0, 1), tri("hi", 0, 1, 2)))
    out = Variable("u", (0.0, 1.0), terms=(tri("n", -0.5, 0.0, 0.5), tri("p", 0.5, 1.0, 1.5)))
    rules = (
        Rule(And((Is("x", "lo"), Is("y", "lo"), Is("z", "hi"))), (("u", "n"),)),
        Rule(Or((Is("x", "hi"), Is("y", "hi"))), (("u", "p"),)),
        Rule(And((Or((Is("x", "lo"), Is("z", "lo"))), Is("y", "hi"))), (("u", "n"),), 0.6),
        Rule(Or((Is("z", "hi"), Not(Is("x", "hi")), Is("y", "lo"))), (("u", "p"),)),
    )
    return RuleBase("norms", (x, y, z), (out,), rules, Methods().replace(and_=and_, or_=or_))


PAIRS = list(zip(AND_METHODS[2:], OR_METHODS[2:], strict=False)) + [
    ("min", "normalized_sum"),
    ("einstein_product", "max"),
]


@pytest.mark.parametrize(("and_", "or_"), PAIRS, ids=[f"{a}-{o}" for a, o in PAIRS])
def test_engine_matches_pyfuzzylite(and_, or_):
    """Flat and nested antecedents (the grouped and the recursive firing paths), 3 literals."""
    rb = _rulebase(and_, or_)
    x = np.random.default_rng(3).uniform(0, 1, (40, 3))
    ours = FastEngine(rb).evaluate_array(x)
    ref = fuzzylite_evaluate(rb, fuzzylite_engine(rb, 20_000), x)
    np.testing.assert_allclose(ours, ref, atol=5e-5)  # fuzzylite's midpoint sampling: span / R


def test_live_and_skfuzzy_paths_use_the_norm():
    rb = _rulebase("hamacher_product", "einstein_sum")
    engine = FastEngine(rb)
    x = np.array([[0.2, 0.7, 0.4]])
    expected = engine.evaluate_array(x)[0, 0]
    assert engine.evaluate({"x": 0.2, "y": 0.7, "z": 0.4})["u"] == pytest.approx(expected)
    ref = SkfuzzyEngine(rb).evaluate({"x": 0.2, "y": 0.7, "z": 0.4})["u"]
    assert ref == pytest.approx(expected, abs=2e-3)  # scikit-fuzzy samples the output


@pytest.mark.parametrize(("and_", "or_"), PAIRS[:6], ids=[f"{a}-{o}" for a, o in PAIRS[:6]])
def test_norms_round_trip_through_fll_fis_fcl(and_, or_):
    rb = _rulebase(and_, or_)
    rb = rb.replace(rules=rb.rules[:2])  # 'not' over and/or: De Morgan only for MATLAB's pairs
    for dump, load, name in (
        (dumps_fll, loads_fll, "r.fll"),
        (dumps_fis, loads_fis, "r.fis"),
        (dumps_fcl, loads_fcl, "r.fcl"),
    ):
        back = load(dump(rb), source=name)
        assert (back.methods.and_, back.methods.or_) == (and_, or_), name


def test_fuzzylite_fcl_keywords_and_jfuzzylogic_pairs():
    rb = _rulebase("einstein_product", "einstein_sum")
    text = dumps_fcl(rb.replace(rules=rb.rules[:2]))
    assert "AND : EPROD;" in text and "OR : ESUM;" in text
    jfl = text.split("\n", 2)[2]  # without fuzzytune's header comment: jFuzzyLogic's dialect
    for word, pair in (
        ("HAMACHER", ("hamacher_product", "einstein_sum")),
        ("NIPMIN", ("nilpotent_minimum", "nilpotent_maximum")),
        ("DMIN", ("drastic_product", "drastic_sum")),
        ("BDIF", ("bounded_difference", "bounded_sum")),
    ):
        src = jfl.replace("AND : EPROD;", f"AND : {word};").replace("    OR : ESUM;\n", "")
        back = loads_fcl(src, source="j.fcl")
        assert (back.methods.and_, back.methods.or_) == pair, word
