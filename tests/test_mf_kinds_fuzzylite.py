"""fuzzylite's own term kinds (concave, cosine, spike, semiellipse, binary, arc) against
pyfuzzylite's Term classes (the test oracle, GPL: tests only), and through the formats and the
engine."""

from __future__ import annotations

import dataclasses

import fuzzylite as fl
import numpy as np
import pytest
from _fuzzylite import fuzzylite_engine, fuzzylite_evaluate

from fuzzytune.engines.fast import FastEngine
from fuzzytune.formats.fis import dumps_fis, loads_fis
from fuzzytune.formats.fll import dumps_fll, loads_fll
from fuzzytune.rulebase.mf_kinds import MF_KINDS, evaluate_mf
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable
from fuzzytune.rulebase.validate import check, errors

X = np.linspace(-3.0, 3.0, 2401)

#: (kind, params, pyfuzzylite term): both orientations of the asymmetric kinds
CASES = [
    ("concave", {"inflection": 0.2, "end": 1.0}, fl.Concave("t", 0.2, 1.0)),
    ("concave", {"inflection": 1.0, "end": -0.5}, fl.Concave("t", 1.0, -0.5)),
    ("cosine", {"center": 0.3, "width": 2.0}, fl.Cosine("t", 0.3, 2.0)),
    ("spike", {"center": -0.4, "width": 1.5}, fl.Spike("t", -0.4, 1.5)),
    ("semiellipse", {"start": -1.0, "end": 2.0}, fl.SemiEllipse("t", -1.0, 2.0)),
    ("semiellipse", {"start": 2.0, "end": -1.0}, fl.SemiEllipse("t", 2.0, -1.0)),
    ("binary", {"start": 0.4, "direction": 1.0}, fl.Binary("t", 0.4, np.inf)),
    ("binary", {"start": 0.4, "direction": -1.0}, fl.Binary("t", 0.4, -np.inf)),
    ("arc", {"start": -1.0, "end": 1.5}, fl.Arc("t", -1.0, 1.5)),
    ("arc", {"start": 1.5, "end": -1.0}, fl.Arc("t", 1.5, -1.0)),
    # MATLAB gauss2mf / fuzzylite GaussianProduct, both orders of the means (mean1 > mean2:
    # the two halves multiply between the means, the top is below 1)
    ("gauss2", {"mean1": -0.5, "sigma1": 0.4, "mean2": 0.8, "sigma2": 1.1},
     fl.GaussianProduct("t", -0.5, 0.4, 0.8, 1.1)),
    ("gauss2", {"mean1": 0.7, "sigma1": 0.3, "mean2": -0.4, "sigma2": 0.6},
     fl.GaussianProduct("t", 0.7, 0.3, -0.4, 0.6)),
]  # fmt: skip


@pytest.mark.parametrize(("kind", "params", "oracle"), CASES, ids=[c[0] for c in CASES])
def test_kind_matches_pyfuzzylite(kind, params, oracle):
    """On a grid that hits the corners (start, end, inflection, center +- width / 2)."""
    corners = np.array([v for v in params.values()] + [0.3 - 1.0, 0.3 + 1.0, -0.4])
    x = np.concatenate([X, corners])
    ours = evaluate_mf(kind, params, x)
    ref = np.asarray(oracle.membership(x), dtype=float)
    ok = np.isfinite(ref)  # fuzzylite's sqrt of a rounded -0 may be nan at an ellipse's end
    assert ok.sum() >= len(x) - 2
    np.testing.assert_allclose(ours[ok], ref[ok], rtol=0, atol=1e-15)
    assert not MF_KINDS[kind].check(params)


def test_gauss2_with_mean1_above_mean2_by_hand():
    """Between the means both halves apply: exp(-z1^2/2) exp(-z2^2/2); the peak is the
    precision-weighted mean; the frozen runtime's formula is the same."""
    from fuzzytune.frozen import membership
    from fuzzytune.rulebase.mf_kinds import term_peak

    p = {"mean1": 1.0, "sigma1": 0.5, "mean2": 0.0, "sigma2": 1.0}
    x = np.array([-1.0, 0.0, 0.5, 1.0, 2.0])
    # x = -1 is below both means (left half only, z1 = -4), 0.5 between them (both halves),
    # 2 above both (right half only, z2 = 2)
    want = [np.exp(-8.0), np.exp(-2.0), np.exp(-0.5 - 0.125), np.exp(-0.5), np.exp(-2.0)]
    np.testing.assert_allclose(evaluate_mf("gauss2", p, x), want, rtol=1e-15)
    np.testing.assert_allclose(membership("gauss2", [1.0, 0.5, 0.0, 1.0], x), want, rtol=1e-15)
    peak = term_peak(Term("t", "gauss2", p))
    assert peak == pytest.approx(0.8)  # (1 / 0.25 + 0) / (1 / 0.25 + 1)
    grid = np.linspace(0.0, 1.0, 100001)
    assert abs(grid[np.argmax(evaluate_mf("gauss2", p, grid))] - peak) <= 1e-5


def test_the_tuner_keeps_a_gauss2_with_mean1_above_mean2():
    """decode(encode(rb)) gives back fuzzylite's AllTerms (its K term has mean1 > mean2): the
    tuner's within-term order keeps the base's order instead of sorting the means."""
    from _interchange import CORPUS, load_any

    from fuzzytune.evaluation._params import ParamMap, default_spec

    rb = load_any(CORPUS / "fuzzylite-6.0" / "mamdani" / "AllTerms.fll")
    pm = ParamMap(rb, default_spec())
    assert pm.decode(pm.x0) == rb
    k = [p for p in pm.names if p.endswith("terms.K.mean2")][0]
    x = pm.x0.copy()
    x[pm.names.index(k)] = 3.6  # past mean1 = 3.5: the means are put back in the base's order
    term = pm.decode(x).inputs[0].term("K")
    assert term.params["mean1"] >= term.params["mean2"]


def test_hand_values():
    assert evaluate_mf("concave", {"inflection": 0.0, "end": 1.0}, 0.0) == 0.5  # 1 / (2 - 0)
    assert evaluate_mf("concave", {"inflection": 0.0, "end": 1.0}, 5.0) == 1.0
    assert evaluate_mf("cosine", {"center": 0.0, "width": 2.0}, 0.5) == pytest.approx(0.5)
    assert evaluate_mf("spike", {"center": 0.0, "width": 10.0}, 1.0) == pytest.approx(np.exp(-1))
    assert evaluate_mf("semiellipse", {"start": 0.0, "end": 2.0}, 1.0) == 1.0
    assert evaluate_mf("arc", {"start": 0.0, "end": 1.0}, 0.0) == 0.0
    assert evaluate_mf("arc", {"start": 0.0, "end": 1.0}, 1.0) == 1.0
    assert evaluate_mf("binary", {"start": 0.0, "direction": 1.0}, 0.0) == 1.0
    assert evaluate_mf("binary", {"start": 0.0, "direction": -1.0}, 1e-9) == 0.0


@pytest.mark.parametrize(
    ("kind", "params", "needle"),
    [
        ("concave", {"inflection": 1.0, "end": 1.0}, "inflection != end"),
        ("cosine", {"center": 0.0, "width": 0.0}, "width > 0"),
        ("spike", {"center": 0.0, "width": -1.0}, "width > 0"),
        ("semiellipse", {"start": 1.0, "end": 1.0}, "start != end"),
        ("arc", {"start": 2.0, "end": 2.0}, "start != end"),
        ("binary", {"start": 0.0, "direction": 0.5}, "direction +1 or -1"),
    ],
)
def test_degenerate_parameters_are_refused(kind, params, needle):
    assert any(needle in m for m in MF_KINDS[kind].check(params))


def _rulebase() -> RuleBase:
    x = Variable(
        "x",
        (-1.0, 1.0),
        terms=(
            Term("lo", "concave", {"inflection": 0.0, "end": -0.8}),
            Term("mid", "cosine", {"center": 0.0, "width": 1.2}),
            Term("hi", "arc", {"start": 0.1, "end": 0.9}),
            Term("on", "binary", {"start": 0.5, "direction": 1.0}),
        ),
    )
    y = Variable(
        "y",
        (0.0, 1.0),
        terms=(
            Term("a", "spike", {"center": 0.2, "width": 0.5}),
            Term("b", "semiellipse", {"start": 0.3, "end": 0.9}),
            Term("c", "tri", {"a": 0.5, "b": 0.8, "c": 1.0}),
        ),
    )
    rules = (
        Rule(Is("x", "lo"), (("y", "a"),)),
        Rule(Is("x", "mid"), (("y", "b"),)),
        Rule(Is("x", "hi"), (("y", "c"),)),
        Rule(Is("x", "on"), (("y", "b"),), weight=0.5),
    )
    return RuleBase("fl_kinds", (x,), (y,), rules, Methods())


def test_rule_base_with_the_kinds_validates_and_matches_pyfuzzylite():
    rb = _rulebase()
    assert not errors(check(rb))
    x = np.linspace(-1.0, 1.0, 101)[:, None]
    ours = FastEngine(rb).evaluate_array(x)
    ref = fuzzylite_evaluate(rb, fuzzylite_engine(rb, 100_000), x)
    np.testing.assert_allclose(ours, ref, atol=1e-4)  # fuzzylite's midpoint sampling: span / R


def test_kinds_round_trip_through_fll_and_fis():
    rb = _rulebase()
    back = loads_fll(dumps_fll(rb), source="k.fll")
    assert [t for v in back.inputs + back.outputs for t in v.terms] == [
        t for v in rb.inputs + rb.outputs for t in v.terms
    ]
    text = dumps_fll(rb)
    assert "term: on Binary 0.5 inf" in text and "term: lo Concave 0 -0.8" in text
    # FIS: fuzzylite's own names (binarymf, concavemf, cosinemf, spikemf); semiellipse and arc
    # have none (fuzzylite 6's FIS exporter writes none): refused in one line
    x, y = rb.inputs[0], rb.outputs[0]
    fis_rb = rb.replace(
        inputs=(dataclasses.replace(x, terms=(x.terms[0], x.terms[1], x.terms[3])),),
        outputs=(dataclasses.replace(y, terms=(y.terms[0], y.terms[2])),),
        rules=(rb.rules[0], Rule(Is("x", "on"), (("y", "c"),))),
    )
    fis = dumps_fis(fis_rb)
    assert "'binarymf',[0.5 inf]" in fis and "'concavemf',[0 -0.8]" in fis
    back = loads_fis(fis, source="k.fis")
    assert back.inputs[0].terms == fis_rb.inputs[0].terms
    assert back.outputs[0].terms == fis_rb.outputs[0].terms
    with pytest.raises(Exception, match="arc term has no MATLAB FIS") as err:
        dumps_fis(rb)
    assert "\n" not in str(err.value)
