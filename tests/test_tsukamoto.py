"""Tsukamoto outputs (fuzzylite's weighted defuzzifiers over monotonic membership functions).

``wtaver`` / ``wtsum`` over membership functions take the exact inverse (pyfuzzylite 8's
``Term.tsukamoto``, checked against it term by term and on a whole engine); ``wtaver_fl6`` /
``wtsum_fl6`` take fuzzylite 5/6 (C++)'s formulas (checked by hand here and against the
fuzzylite 5.0 / 6.0 .fld tables in tests/test_formats_corpus.py)."""

from __future__ import annotations

import fuzzylite as fl
import numpy as np
import pytest
from _interchange import fuzzylite_examples

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError
from fuzzytune.formats._interchange import fl_term
from fuzzytune.formats.fcl import dumps_fcl
from fuzzytune.formats.fll import dumps_fll, load_fll, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable
from fuzzytune.rulebase.tsukamoto import tsukamoto_value
from fuzzytune.rulebase.validate import check, errors

LO, HI = -1.0, 2.0
TERMS = [  # pyfuzzylite term, its fuzzylite class and parameters
    (fl.Ramp("t", 0.2, 0.9), "Ramp", [0.2, 0.9]),
    (fl.Ramp("t", 0.9, 0.2), "Ramp", [0.9, 0.2]),
    (fl.Sigmoid("t", 0.5, 12.0), "Sigmoid", [0.5, 12.0]),
    (fl.Sigmoid("t", 0.4, -7.0), "Sigmoid", [0.4, -7.0]),
    (fl.SShape("t", 0.1, 0.8), "SShape", [0.1, 0.8]),
    (fl.ZShape("t", 0.1, 0.8), "ZShape", [0.1, 0.8]),
    (fl.Concave("t", 0.3, 0.6), "Concave", [0.3, 0.6]),
    (fl.Concave("t", 0.9, 0.6), "Concave", [0.9, 0.6]),
    (fl.Arc("t", 0.1, 0.7), "Arc", [0.1, 0.7]),
    (fl.Arc("t", 0.7, 0.1), "Arc", [0.7, 0.1]),
]
W = np.r_[np.random.default_rng(5).uniform(0.001, 0.999, 200), 0.5, 0.25, 0.75]


@pytest.mark.parametrize(("ref", "cls", "values"), TERMS, ids=lambda v: getattr(v, "name", v))
def test_exact_inverse_matches_pyfuzzylite(ref, cls, values):
    term = fl_term(cls, values, "t", (LO, HI), "t.fll", 1, [])
    got = tsukamoto_value(term, W, LO, HI, fl6=False)
    want = np.array([float(ref.tsukamoto(w)) for w in W])
    assert np.allclose(got, want, rtol=0, atol=1e-12)
    # and it is the inverse: the term takes w there
    from fuzzytune.rulebase.mf_kinds import evaluate_term

    assert np.allclose(evaluate_term(term, got), W, atol=1e-9)


def test_fuzzylite6_formulas_by_hand():
    """fuzzylite 5/6's own formulas (its WeightedDefuzzifier::tsukamoto / Term::tsukamoto)."""
    s = Term("s", "s", {"a": 0.0, "b": 1.0})
    # w = 0.75: candidates 0 + sqrt(0.375) = 0.6124 (s = 0.859) and 1 + sqrt(0.125) = 1.354
    # (s = 1): the first has the nearer degree; the exact inverse is 1 - sqrt(0.125) = 0.646
    assert tsukamoto_value(s, np.array([0.75]), 0, 2, fl6=True)[0] == pytest.approx(0.375**0.5)
    assert tsukamoto_value(s, np.array([0.75]), 0, 2, fl6=False)[0] == pytest.approx(1 - 0.125**0.5)
    # w = 0.95: sqrt(0.475) = 0.689 (s = 0.807) vs 1 + sqrt(0.025) = 1.158 (s = 1): the second
    assert tsukamoto_value(s, np.array([0.95]), 0, 2, fl6=True)[0] == pytest.approx(1 + 0.025**0.5)
    c = Term("c", "concave", {"inflection": 0.5, "end": 1.0})
    # (i - e) / concave(w) + 2e - i at w = 0.3: concave(0.3) = 0.5 / (2 - 0.5 - 0.3) = 5/12
    assert tsukamoto_value(c, np.array([0.3]), 0, 1, fl6=True)[0] == pytest.approx(
        -0.5 / (5 / 12) + 1.5
    )
    sig = Term("g", "sigmoid", {"center": 0.5, "slope": -30.0})
    got = tsukamoto_value(sig, np.array([1.0, 1 - 1e-7, 0.5]), 0.02, 1.0, fl6=True)
    assert got.tolist() == pytest.approx([0.02, 0.02, 0.5])  # degree 1, falling: the low end
    assert tsukamoto_value(sig, np.array([1.0]), 0.02, 1.0, fl6=False)[0] == -np.inf


def _rb(method: str, kind: str = "s") -> RuleBase:
    x = Variable("x", (0.0, 1.0), terms=(
        Term("lo", "trap", {"a": -1, "b": 0, "c": 0, "d": 1}),
        Term("hi", "trap", {"a": 0, "b": 1, "c": 1, "d": 2}),
    ))  # fmt: skip
    out = (Term("a", "s", {"a": 0.0, "b": 4.0}), Term("b", "z", {"a": 6.0, "b": 10.0}))
    if kind != "s":
        out = (Term("a", "tri", {"a": 0.0, "b": 2.0, "c": 4.0}), out[1])
    y = Variable("y", (0.0, 10.0), terms=out)
    rules = (Rule(Is("x", "lo"), (("y", "a"),)), Rule(Is("x", "hi"), (("y", "b"),)))
    return RuleBase("t", (x,), (y,), rules, Methods(defuzzification=method))


@pytest.mark.parametrize("method", ["wtaver", "wtsum", "wtaver_fl6", "wtsum_fl6"])
def test_engine_weighs_each_rules_value(method):
    rb = _rb(method)
    assert errors(check(rb)) == []
    x = np.linspace(0, 1, 11)[:, None]
    engine = FastEngine(rb)
    assert engine.modes["y"] == "tsukamoto"
    got = engine.evaluate_array(x)[:, 0]
    w1, w2 = 1 - x[:, 0], x[:, 0]
    fl6 = method.endswith("_fl6")
    z1 = tsukamoto_value(rb.outputs[0].terms[0], w1, 0, 10, fl6)
    z2 = tsukamoto_value(rb.outputs[0].terms[1], w2, 0, 10, fl6)
    z1, z2 = np.where(w1 > 0, z1, 0), np.where(w2 > 0, z2, 0)
    num = w1 * z1 + w2 * z2
    assert np.allclose(got, num if "wtsum" in method else num / (w1 + w2), atol=1e-12)
    assert engine.evaluate({"x": 0.3})["y"] == pytest.approx(got[3], abs=1e-12)  # live path


def test_pyfuzzylite_engine_agrees_on_its_example():
    """pyfuzzylite 8's tsukamoto.fll (read as wtaver: exact inverses) against pyfuzzylite
    itself on 300 random inputs (its own .fld is checked in the corpus test)."""
    path = fuzzylite_examples() / "tsukamoto" / "tsukamoto.fll"
    rb = load_fll(path)
    assert {rb.methods_for(v.name).defuzzification for v in rb.outputs} == {"wtaver"}
    x = np.random.default_rng(1).uniform(-10, 10, 300)
    engine = fl.FllImporter().from_string(path.read_text())
    engine.input_variables[0].value = x
    engine.process()
    got = FastEngine(rb).evaluate_array(x[:, None])
    for j, var in enumerate(engine.output_variables):
        assert np.allclose(got[:, j], var.value, rtol=0, atol=1e-9), var.name


def test_validation_round_trips_and_writers():
    assert any("needs a monotonic term" in e.message for e in errors(check(_rb("wtaver", "tri"))))
    rb = _rb("wtaver")
    assert loads_rulebase(dumps_rulebase(rb)) == rb
    text = dumps_fll(rb)
    assert "WeightedAverage Tsukamoto" in text
    back = loads_fll(text, source="t.fll")
    assert back.methods_for("y").defuzzification == "wtaver"
    x = np.linspace(0, 1, 7)[:, None]
    assert np.allclose(FastEngine(back).evaluate_array(x), FastEngine(rb).evaluate_array(x))
    with pytest.raises(FuzzytuneError, match="fuzzylite 5/6's Tsukamoto formulas"):
        dumps_fll(_rb("wtaver_fl6"))
    with pytest.raises(FuzzytuneError, match="Tsukamoto output cannot be written as FCL"):
        dumps_fcl(rb)
    sugeno = rb.replace(outputs=(Variable("y", (0.0, 10.0), terms=(
        Term("a", "constant", {"value": 1.0}), Term("b", "constant", {"value": 2.0}))),),
        methods=Methods(defuzzification="wtaver_fl6"))  # fmt: skip
    assert any("must be wtaver or wtsum" in e.message for e in errors(check(sugeno)))
