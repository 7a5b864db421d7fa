"""fuzzylite's hedges (hedge terms) and its other norms as implication and aggregation, against
pyfuzzylite (the test oracle, GPL: tests only) reading the FLL fuzzytune writes, and by hand.

Hedges (``very``, ``somewhat``, ``extremely``, ``seldom``, ``any``, ``not``) are derived input
terms (kind ``hedge``: ``h_1(...h_k(mu_base(x)))``); the norms (``einstein_product``
implication, ``einstein_sum`` aggregation ...) run on the engine's sampled mode (bound: one
sample step).
"""

from __future__ import annotations

import dataclasses
import warnings

import fuzzylite as fl
import numpy as np
import pytest
from _fuzzylite import fuzzylite_evaluate
from _interchange import points

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import SpecError
from fuzzytune.formats.fcl import loads_fcl
from fuzzytune.formats.fis import loads_fis
from fuzzytune.formats.fll import dumps_fll, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase
from fuzzytune.rulebase.mf_kinds import HEDGES, evaluate_term
from fuzzytune.rulebase.model import Term

RULES = """
[methods]
and = "{and_}"
or = "{or_}"
implication = "{imp}"
aggregation = "{agg}"
defuzzification = "{defuzz}"

[inputs.x]
range = [0, 10]
terms.lo = {{ kind = "trap", a = 0, b = 0, c = 2, d = 6 }}
terms.mid = {{ kind = "gauss", mean = 5, sigma = 1.5 }}
terms.hi = {{ kind = "s", a = 4, b = 10 }}
terms.very_hi = {{ kind = "hedge", hedges = ["very"], of = "hi" }}
terms.somewhat_lo = {{ kind = "hedge", hedges = ["somewhat"], of = "lo" }}
terms.extremely_mid = {{ kind = "hedge", hedges = ["extremely"], of = "mid" }}

[inputs.y]
range = [-1, 1]
terms.neg = {{ kind = "z", a = -1, b = 0.5 }}
terms.pos = {{ kind = "tri", a = -0.5, b = 1, c = 1 }}
terms.seldom_neg = {{ kind = "hedge", hedges = ["seldom"], of = "neg" }}
terms.vv_pos = {{ kind = "hedge", hedges = ["very", "very"], of = "pos" }}
terms.not_very_neg = {{ kind = "hedge", hedges = ["not", "very"], of = "neg" }}

[outputs.u]
range = [0, 100]
terms.small = {{ kind = "gauss", mean = 15, sigma = 12 }}
terms.medium = {{ kind = "tri", a = 25, b = 50, c = 75 }}
terms.large = {{ kind = "trap", a = 60, b = 85, c = 100, d = 100 }}

[rules]
list = [
    "if x is very_hi and y is vv_pos then u is large",
    "if x is somewhat_lo or y is seldom_neg then u is small",
    "if x is extremely_mid then u is medium",
    "if x is not extremely_mid and y is not_very_neg then u is medium with 0.6",
    "if x is lo and y is pos then u is medium",
]
"""


_FIS = """#Code automatically generated with fuzzylite 6.0.
[System]
Name='h'
Type='mamdani'
NumInputs=1
NumOutputs=1
NumRules=3
AndMethod='min'
OrMethod='max'
ImpMethod='einstein_product'
AggMethod='einstein_sum'
DefuzzMethod='centroid'
[Input1]
Name='x'
Range=[0 1]
NumMFs=2
MF1='a':'trimf',[0 0 1]
MF2='b':'trimf',[0 1 1]
[Output1]
Name='y'
Range=[0 1]
NumMFs=2
MF1='p':'trimf',[0 0 1]
MF2='q':'trimf',[0 1 1]
[Rules]
1.200 , 1.000 (1.000) : 1
-2.300 , 1.000 (1.000) : 1
2.400 , 2.000 (1.000) : 1
"""


def _rulebase(**methods: str):
    m = {"and_": "min", "or_": "max", "imp": "min", "agg": "max", "defuzz": "centroid"}
    m.update(methods)
    return loads_rulebase(RULES.format(**m), source="<hedges>")


def _pyfuzzylite(rb, x: np.ndarray) -> np.ndarray:
    """pyfuzzylite reading our FLL (hedges in its rule syntax), integrating finely."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        engine = fl.FllImporter().from_string(dumps_fll(rb))
        for var in engine.output_variables:
            var.defuzzifier.resolution = 10_000
        return fuzzylite_evaluate(rb, engine, x)


@pytest.mark.parametrize("name", sorted(HEDGES))
def test_each_hedge_is_fuzzylites(name):
    """On a base term sampled densely: our hedge term = pyfuzzylite's Hedge of its membership."""
    base = Term("b", "gbell", {"width": 1.5, "slope": 2.0, "center": 0.3})
    term = Term("h", "hedge", {}, hedges=(name,), base=base)
    x = np.linspace(-4.0, 4.0, 4001)
    mu = evaluate_term(base, x)
    oracle = fl.HedgeFactory().construct(name).hedge(mu)
    np.testing.assert_allclose(evaluate_term(term, x), oracle, rtol=0, atol=1e-15)


def test_hedges_apply_right_to_left_by_hand():
    base = Term("b", "tri", {"a": 0.0, "b": 1.0, "c": 2.0})
    t = Term("h", "hedge", {}, hedges=("not", "very"), base=base)  # not(very(mu))
    assert float(evaluate_term(t, np.float64(0.5))) == pytest.approx(1.0 - 0.25)
    t = Term("h", "hedge", {}, hedges=("extremely", "somewhat"), base=base)
    assert float(evaluate_term(t, np.float64(0.5))) == pytest.approx(1 - 2 * (1 - 0.5**0.5) ** 2)


@pytest.mark.parametrize(
    "methods",
    [
        {},
        {"imp": "einstein_product", "agg": "einstein_sum", "and_": "einstein_product",
         "or_": "einstein_sum"},
        {"imp": "prod", "agg": "bounded_sum", "defuzz": "bisector"},
        {"imp": "hamacher_product", "agg": "max", "defuzz": "mom"},
        {"imp": "bounded_difference", "agg": "normalized_sum"},
        {"imp": "min", "agg": "hamacher_sum"},
    ],
    ids=["hedges", "einstein", "bounded_sum", "hamacher_imp", "bounded_difference", "hamacher_sum"],
)  # fmt: skip
def test_engine_matches_pyfuzzylite(methods):
    """Hedge terms and fuzzylite's norms: our engine against pyfuzzylite on the same rules,
    within our sampled mode's bound (one step) plus pyfuzzylite's own (span / 10000)."""
    rb = _rulebase(**methods)
    x = points(rb, 150, seed=3)
    ours = FastEngine(rb).evaluate_array(x)
    theirs = _pyfuzzylite(rb, x)
    keep = ~np.isnan(theirs[:, 0])
    assert keep.sum() > 100
    span = 100.0
    tol = span / (rb.methods.resolution - 1) + span / 10_000
    if rb.methods.defuzzification == "mom":
        tol = 2 * span / (rb.methods.resolution - 1)  # two samplers' plateau ends
    err = np.abs(ours[keep, 0] - theirs[keep, 0])
    assert err.max() <= tol, err.max()


def test_norm_outputs_run_sampled():
    rb = _rulebase(imp="einstein_product", agg="einstein_sum")
    assert FastEngine(rb).modes == {"u": "sampled"}
    # a trap/tri-only output under these norms is sampled too (no exact mode has them)
    out = dataclasses.replace(rb.outputs[0], terms=rb.outputs[0].terms[1:])
    rb2 = rb.replace(outputs=(out,))
    rb2 = rb2.replace(rules=tuple(r for r in rb.rules if r.consequents[0][1] != "small"))
    assert FastEngine(rb2).modes == {"u": "sampled"}


def test_einstein_sampled_by_hand():
    """Each rule's implied set is T_E(h, mu), folded by S_E in rule order at every sample
    (fuzzylite's order); the centroid of the sampled polyline, written out."""
    rb = _rulebase(imp="einstein_product", agg="einstein_sum")
    eng = FastEngine(rb)
    x = np.array([[7.3, 0.4]])
    h: dict[str, list[float]] = {}
    xv, yv = x[0]
    var_x, var_y = rb.inputs
    mu = {t.name: float(evaluate_term(t, np.float64(xv))) for t in var_x.terms}
    nu = {t.name: float(evaluate_term(t, np.float64(yv))) for t in var_y.terms}

    def te(a, b):
        return a * b / (2 - (a + b - a * b))

    def se(a, b):
        return (a + b) / (1 + a * b)

    h["large"] = [min(mu["very_hi"], nu["vv_pos"])]  # and = min, or = max
    h["small"] = [max(mu["somewhat_lo"], nu["seldom_neg"])]
    h["medium"] = [mu["extremely_mid"], 0.6 * min(1 - mu["extremely_mid"], nu["not_very_neg"]),
                   min(mu["lo"], nu["pos"])]  # fmt: skip
    u = np.linspace(0, 100, rb.methods.resolution)
    agg = np.zeros_like(u)
    out = {t.name: t for t in rb.outputs[0].terms}
    order = [("large", h["large"][0]), ("small", h["small"][0]), ("medium", h["medium"][0]),
             ("medium", h["medium"][1]), ("medium", h["medium"][2])]  # fmt: skip
    for name, hv in order:
        agg = se(agg, te(hv, evaluate_term(out[name], u)))
    y0, y1, u0, u1 = agg[:-1], agg[1:], u[:-1], u[1:]  # the polyline's area and moment
    area = np.sum((u1 - u0) * (y0 + y1) / 2)
    moment = np.sum((u1 - u0) * (u0 * (2 * y0 + y1) + u1 * (y0 + 2 * y1)) / 6)
    want = moment / area
    assert eng.evaluate_array(x)[0, 0] == pytest.approx(want, abs=1e-9)


def test_toml_and_fll_round_trips_are_exact():
    rb = _rulebase(imp="einstein_product", agg="einstein_sum")
    assert loads_rulebase(dumps_rulebase(rb)).inputs == rb.inputs
    back = loads_fll(dumps_fll(rb))  # FLL has no hedge-term names: hedges in the rules
    assert [t.hedges for t in back.inputs[0].terms] == [t.hedges for t in rb.inputs[0].terms]
    x = points(rb, 200, seed=5)
    np.testing.assert_array_equal(
        FastEngine(back).evaluate_array(x), FastEngine(rb).evaluate_array(x)
    )
    assert back.methods.implication == "einstein_product"
    assert back.methods.aggregation == "einstein_sum"


def test_fuzzylite_fis_fractions_and_fcl_hedges():
    """fuzzylite's FisImporter: .05 somewhat, .2 very, .3 extremely, .4 very very, minus = not;
    its FCL writes hedges as FLL does; both give the same hedge terms."""
    fis = _FIS
    rb = loads_fis(fis)
    x = rb.inputs[0]
    assert [(t.name, t.hedges) for t in x.terms[2:]] == [
        ("very_a", ("very",)), ("extremely_b", ("extremely",)), ("very_very_b", ("very", "very"))
    ]  # fmt: skip
    back = loads_rulebase(dumps_rulebase(rb))
    assert back.inputs == rb.inputs and back.rules == rb.rules
    fcl = """FUNCTION_BLOCK h
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0.000 .. 1.000); TERM a := Triangle 0 0 1; TERM b := Triangle 0 1 1;
END_FUZZIFY
DEFUZZIFY y RANGE := (0.000 .. 1.000); TERM p := Triangle 0 0 1; TERM q := Triangle 0 1 1;
  METHOD : COG; ACCU : ESUM; DEFAULT := nan;
END_DEFUZZIFY
RULEBLOCK
  AND : MIN; OR : MAX; ACT : EPROD;
  RULE 1 : if x is very a then y is p
  RULE 2 : if x is not extremely b then y is p
  RULE 3 : if x is very very b then y is q
END_RULEBLOCK
END_FUNCTION_BLOCK
"""
    rb2 = loads_fcl(fcl)
    pts = np.linspace(0, 1, 41)[:, None]
    np.testing.assert_allclose(
        FastEngine(rb).evaluate_array(pts), FastEngine(rb2).evaluate_array(pts), atol=1e-12
    )


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('terms.h = { kind = "hedge", hedges = ["very"], of = "nope" }', "'nope' is not a term"),
        ('terms.h = { kind = "hedge", hedges = ["slightly"], of = "a" }', "unknown hedge"),
        ('terms.h = { kind = "hedge", hedges = "very", of = "a" }', "array of hedge names"),
        ('terms.h = { kind = "hedge", hedges = [], of = "a" }', "at least one hedge"),
    ],
)
def test_bad_hedge_terms_are_one_line(text, needle):
    toml = f"""
[inputs.x]
range = [0, 1]
terms.a = {{ kind = "tri", a = 0, b = 0.5, c = 1 }}
{text}
[outputs.y]
range = [0, 1]
terms.p = {{ kind = "tri", a = 0, b = 0.5, c = 1 }}
[rules]
list = ["if x is a then y is p"]
"""
    with pytest.raises(SpecError) as info:
        loads_rulebase(toml, source="bad.toml")
    assert needle in str(info.value), str(info.value)


def test_hedge_terms_are_for_inputs():
    bad = RULES.format(and_="min", or_="max", imp="min", agg="max", defuzz="centroid").replace(
        'terms.small = { kind = "gauss", mean = 15, sigma = 12 }',
        'terms.small = { kind = "gauss", mean = 15, sigma = 12 }\n'
        'terms.vs = { kind = "hedge", hedges = ["very"], of = "small" }',
    )
    with pytest.raises(SpecError, match="for inputs only"):
        loads_rulebase(bad, source="bad.toml")


def test_an_output_concluded_twice_in_one_rule_is_two_rules():
    """jFuzzyLogic (and fuzzylite) apply each conclusion: ``THEN v IS a, v IS b WITH w`` is
    the two rules ``THEN v IS a WITH w`` and ``THEN v IS b WITH w`` (noted)."""
    fcl = """FUNCTION_BLOCK twice
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT v : REAL; END_VAR
FUZZIFY x TERM lo := (0, 1) (1, 0); TERM hi := (0, 0) (1, 1); RANGE := (0 .. 1); END_FUZZIFY
DEFUZZIFY v TERM a := 10; TERM b := 30; RANGE := (0 .. 40); METHOD : COGS; DEFAULT := 0;
END_DEFUZZIFY
RULEBLOCK r AND : MIN; ACCU : MAX;
  RULE 1 : IF x IS lo THEN v IS a;
  RULE 2 : IF x IS hi THEN v IS a, v IS b WITH 0.5;
END_RULEBLOCK
END_FUNCTION_BLOCK
"""
    rb = loads_fcl(fcl)
    assert [(r.consequents, r.weight) for r in rb.rules] == [
        ((("v", "a"),), 1.0), ((("v", "a"),), 0.5), ((("v", "b"),), 0.5)
    ]  # fmt: skip
    x = 0.7  # lo 0.3, hi 0.7: a = max(0.3, 0.35) = 0.35, b = 0.35 -> COGS (10 + 30) / 2
    assert FastEngine(rb).evaluate_array(np.array([[x]]))[0, 0] == pytest.approx(20.0)


@pytest.mark.parametrize("suffix", [".fll", ".fcl", ".fis"])
def test_tsukamoto_is_read_as_fuzzylite6s_and_noted(suffix):
    """fuzzylite 6's Tsukamoto (.fll/.fcl/.fis): wtaver_fl6, its C++ formulas, in the header
    (the tables themselves: tests/test_formats_corpus.py and tests/test_tsukamoto.py)."""
    from _interchange import CORPUS, load_any

    path = CORPUS / "fuzzylite-6.0" / "tsukamoto" / f"tsukamoto{suffix}"
    rb = load_any(path)
    assert {rb.methods_for(v.name).defuzzification for v in rb.outputs} == {"wtaver_fl6"}
    from fuzzytune.formats.fcl import fcl_to_toml
    from fuzzytune.formats.fis import fis_to_toml
    from fuzzytune.formats.fll import fll_to_toml

    to_toml = {".fll": fll_to_toml, ".fcl": fcl_to_toml, ".fis": fis_to_toml}[suffix]
    header = " ".join(line.lstrip("# ") for line in to_toml(path).splitlines() if line[:1] == "#")
    assert "Tsukamoto" in header and "wtaver_fl6" in header


def test_any_is_degree_one_and_octave_fractions_are_powers():
    fll = """Engine: a
InputVariable: x
  range: 0 2
  term: lo Triangle 0 0 2
OutputVariable: y
  range: 0 1
  aggregation: Maximum
  defuzzifier: Centroid 100
  term: a Triangle 0 0 1
  term: b Triangle 0 1 1
RuleBlock:
  conjunction: Minimum
  implication: Minimum
  rule: if x is any then y is b with 0.5
  rule: if x is lo then y is a
"""
    rb = loads_fll(fll)
    any_term = rb.inputs[0].term("any")
    assert any_term.kind == "pwl" and any_term.points == ((0.0, 1.0), (2.0, 1.0))
    octave = "## the fuzzy-logic-toolkit\n" + "\n".join(
        line for line in _FIS.splitlines() if not line.startswith("#Code")
    )
    # the same fractions in Octave's dialect are its powers (get_mf_index_and_hedge):
    # 1.2 -> a^2, -2.3 -> 1 - b^3, 2.4 -> b^4; fuzzylite's reading is very, not extremely, very very
    oct_rb, fl_rb = loads_fis(octave), loads_fis(_FIS)
    hedges = {t.name: t.hedges for t in oct_rb.inputs[0].terms if t.kind == "hedge"}
    assert hedges == {"power_2_a": ("power 2",), "power_3_b": ("power 3",),
                      "power_4_b": ("power 4",)}  # fmt: skip
    assert {t.hedges for t in fl_rb.inputs[0].terms if t.kind == "hedge"} == {
        ("very",), ("extremely",), ("very", "very")}  # fmt: skip
    x = np.linspace(0.0, 1.0, 11)
    b3 = evaluate_term(oct_rb.inputs[0].term("power_3_b"), x)
    assert np.array_equal(b3, x**3)  # b = x on [0, 1]
    # a hedged Mamdani conclusion: Octave hedges the output's membership function: refused
    with pytest.raises(SpecError, match="raises a Mamdani conclusion's membership function"):
        loads_fis(octave.replace("2.400 , 2.000", "2.400 , 2.200"))


_POWER = """
[methods]
defuzzification = "wtaver"

[inputs.x]
range = [0, 1]
terms.lo = { kind = "tri", a = 0, b = 0, c = 1 }
terms.hi = { kind = "tri", a = 0, b = 1, c = 1 }
terms.not_cube_hi = { kind = "hedge", hedges = ["not", "power 3"], of = "hi" }

[outputs.y]
range = [0, 10]
terms.a = { kind = "constant", value = 2 }
terms.b = { kind = "constant", value = 8 }

[rules]
list = [
    "if x is not_cube_hi then y is power 0.5 a",
    "if x is hi then y is b",
]
"""


def test_power_hedges_in_rule_files():
    """``power P`` (Octave's hedges): y^P on a hedge term (right to left with the others),
    w^P on a conclusion's degree; validated, and the text round-trips exactly."""
    rb = loads_rulebase(_POWER, source="p.toml")
    x = np.linspace(0.0, 1.0, 9)
    mu = evaluate_term(rb.inputs[0].term("not_cube_hi"), x)
    assert np.array_equal(mu, 1 - x**3)
    assert rb.rules[0].hedges == (("power 0.5",),)
    got = FastEngine(rb).evaluate_array(x[:, None])[:, 0]
    wa, wb = np.sqrt(1 - x**3), x  # hand-computed: the degrees, then the weighted average
    assert np.allclose(got, (2 * wa + 8 * wb) / (wa + wb), rtol=0, atol=1e-12)
    assert loads_rulebase(dumps_rulebase(rb), source="p.toml") == rb
    for bad, message in (
        ('"power 0"', "the exponent must be a finite number > 0"),
        ('"power x"', "expected 'power P' with P a number"),
        ('"cube"', "unknown hedge 'cube'"),
    ):
        with pytest.raises(SpecError, match=message):
            loads_rulebase(_POWER.replace('"power 3"', bad), source="p.toml")
    with pytest.raises(SpecError, match="the exponent must be a finite number > 0"):
        loads_rulebase(_POWER.replace("power 0.5 a", "power -1 a"), source="p.toml")
    with pytest.raises(SpecError, match="has no fuzzylite hedge"):
        dumps_fll(rb)
