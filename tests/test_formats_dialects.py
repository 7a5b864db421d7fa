"""Each writing tool's dialect and defaults (issue 20): no default is applied silently.

One test per dialect shows the header note and the matching output:

- jFuzzyLogic: no ``ACCU`` -> SUM, ``AND : PROD`` without ``OR`` -> probor (ASUM), no ``ACT`` ->
  MIN, AND/OR left to right, ``RANGE := (-50..50)``, ``/* */`` comments, TRIAN/TRAPE/GAUSS/
  GBELL/SIGM terms. The reference is jFuzzyLogic's own algorithm written out here from its
  source (RuleBlock.fclTree, DefuzzifierCenterOfGravity: 1000 samples ``min + i * step``),
  independent of the reader.
- fuzzylite 6: ``.fis`` rule indices ``1.000``, no default; its FCL's rules without ``;`` and
  conclusions joined with ``and``; both reproduce fuzzylite's .fld.
- fuzzylite 3-5 ``Default=``; MATLAB's middle-of-range default and its 4-number trimf;
  Octave's NaN when no rule fires; fuzzylite's rampmf in .fis; an output term that is zero
  over its range (a warning).
"""

from __future__ import annotations

import numpy as np
import pytest
from _interchange import CORPUS, DATA, evaluate_with_defaults, fld_resolution, fld_table

from fuzzytune.engines.fast import FastEngine
from fuzzytune.formats.fcl import fcl_to_toml, loads_fcl
from fuzzytune.formats.fis import fis_to_toml, load_fis, loads_fis
from fuzzytune.formats.toml import loads_rulebase
from fuzzytune.rulebase.model import And, Is, Or, Rule

# ---------------------------------------------------------------------------------------------
# jFuzzyLogic
# ---------------------------------------------------------------------------------------------

JFL = """/* jFuzzyLogic dialect: C comments, its term keywords, RANGE in VAR_INPUT,
   AND : PROD without OR, no ACT, no ACCU */
FUNCTION_BLOCK tipper
VAR_INPUT
    service : REAL; RANGE := (0..10);
    food : REAL;
END_VAR
VAR_OUTPUT
    tip : REAL;
END_VAR
FUZZIFY service
    TERM poor := TRIAN -4 0 4;
    TERM good := TRAPE 1 4 6 9;
    TERM excellent := GAUSS 10 2;
END_FUZZIFY
FUZZIFY food // no RANGE: jFuzzyLogic's estimate from the terms, [0, 10]
    TERM rancid := (0, 1) (1, 1) (3, 0);
    TERM delicious := (7, 0) (9, 1) (10, 1);
END_FUZZIFY
DEFUZZIFY tip
    TERM cheap := TRIAN 0 5 10;
    TERM average := TRIAN 8 15 22;
    TERM generous := TRIAN 20 25 30;
    METHOD : COG;
    DEFAULT := 0;
    RANGE := (0..30);
END_DEFUZZIFY
RULEBLOCK No1
    AND : PROD;
    RULE 1 : IF service IS poor OR food IS rancid THEN tip IS cheap;
    RULE 2 : IF service IS good THEN tip IS average;
    RULE 3 : IF service IS good OR service IS excellent AND food IS delicious THEN tip IS generous;
    RULE 4 : IF service IS excellent THEN tip IS generous WITH 0.5;
END_RULEBLOCK
END_FUNCTION_BLOCK
"""


def _tri(x, a, b, c):
    return np.clip(np.minimum((x - a) / (b - a), (c - x) / (c - b)), 0, 1)


def _jfl_tipper(service: np.ndarray, food: np.ndarray, accumulate: str = "sum") -> np.ndarray:
    """jFuzzyLogic on JFL, written out from its source: AND PROD, OR = probor (the pair of
    PROD), ACT MIN, ACCU SUM (its default), conditions left to right, weight times the
    degree, COG over 1000 samples x_i = min + i (max - min) / 1000."""
    poor = _tri(service, -4, 0, 4)
    good = np.clip(np.minimum.reduce([(service - 1) / 3, np.ones_like(service),
                                      (9 - service) / 3]), 0, 1)  # fmt: skip
    excellent = np.exp(-((service - 10) ** 2) / (2 * 2.0**2))
    rancid = np.interp(food, [0, 1, 3], [1, 1, 0])
    delicious = np.interp(food, [7, 9, 10], [0, 1, 1])

    def probor(a, b):
        return a + b - a * b

    w = [
        probor(poor, rancid),
        good,
        probor(good, excellent) * delicious,  # (good OR excellent) AND delicious
        0.5 * excellent,
    ]
    x = 0.0 + np.arange(1000) * (30.0 / 1000)
    sets = [_tri(x, 0, 5, 10), _tri(x, 8, 15, 22), _tri(x, 20, 25, 30), _tri(x, 20, 25, 30)]
    agg = np.zeros((len(service), len(x)))
    for wr, mf in zip(w, sets):
        implied = np.minimum(wr[:, None], mf[None, :])
        agg = agg + implied if accumulate == "sum" else np.maximum(agg, implied)
    return (agg * x).sum(axis=1) / agg.sum(axis=1)


def test_jfuzzylogic_defaults_are_noted_and_match_jfuzzylogic(tmp_path):
    path = tmp_path / "tipper.fcl"
    path.write_text(JFL)
    text = fcl_to_toml(path)
    assert "# dialect: jFuzzyLogic" in text
    assert "AND : PROD without OR: jFuzzyLogic pairs them by De Morgan, so OR is 'probor'" in (
        " ".join(line.lstrip("# ").strip() for line in text.splitlines() if line[:1] == "#")
    )
    flat = " ".join(line.lstrip("#").strip() for line in text.splitlines() if line[:1] == "#")
    assert "no ACCU: jFuzzyLogic accumulates with SUM" in flat
    assert "no ACT: jFuzzyLogic's default implication 'min'" in flat
    assert "read left to right, as jFuzzyLogic's grammar does" in flat
    assert "food has no RANGE: its range is that of its terms" in flat
    rb = loads_rulebase(text)
    m = rb.methods_for("tip")
    assert (m.and_, m.or_, m.implication, m.aggregation) == ("prod", "probor", "min", "sum")
    assert rb.inputs[0].range == (0.0, 10.0) and rb.inputs[1].range == (0.0, 10.0)
    good_or_excellent = Or((Is("service", "good"), Is("service", "excellent")))
    assert rb.rules[2].antecedent == And((good_or_excellent, Is("food", "delicious")))
    rng = np.random.default_rng(5)
    service, food = rng.uniform(0, 10, 300), rng.uniform(0, 10, 300)
    ours = FastEngine(rb).evaluate_array(np.column_stack([service, food]))[:, 0]
    ref = _jfl_tipper(service, food)
    tol = 2 * 30 / 1000  # jFuzzyLogic's left Riemann sum: within two of its sample steps
    assert np.abs(ours - ref).max() <= tol
    # the defaults matter: max accumulation (what fuzzytune used to assume) is far off
    assert np.abs(_jfl_tipper(service, food, "max") - ref).max() > 10 * tol


def test_jfuzzylogic_last_and_or_sets_both():
    """RuleBlock.fclTree: `OR : MAX` after `AND : PROD` makes AND min again (noted)."""
    text = JFL.replace("    AND : PROD;\n", "    AND : PROD;\n    OR : MAX;\n")
    rb = loads_fcl(text, source="t.fcl")
    assert (rb.methods.and_, rb.methods.or_) == ("min", "max")


def test_jfuzzylogic_terms_map_exactly():
    """GBELL a b mean, SIGM gain center, GAUSS2, DSIGM (clipped at 0: exact where positive),
    a singleton output with COGS, and `-50..50` tokenised as -50 .. 50."""
    text = """FUNCTION_BLOCK t
VAR_INPUT x : REAL; RANGE := (-50..50); END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x
  TERM a := GBELL 10 2 -20; TERM b := SIGM 0.5 10; TERM c := GAUSS2 -5 3 5 4;
  TERM d := DSIGM 1 -30 1 30;
END_FUZZIFY
DEFUZZIFY y
  TERM lo := 1; TERM hi := SINGLETONS (9, 1);
  METHOD : COGS; ACCU : MAX;
END_DEFUZZIFY
RULEBLOCK r
  RULE 1 : IF x IS a OR x IS c THEN y IS lo;
  RULE 2 : IF x IS b OR x IS d THEN y IS hi;
END_RULEBLOCK
END_FUNCTION_BLOCK
"""
    rb = loads_fcl(text, source="t.fcl")
    x = rb.inputs[0]
    assert x.range == (-50.0, 50.0)
    terms = {t.name: t for t in x.terms}
    assert terms["a"].kind == "gbell" and dict(terms["a"].params) == {
        "width": 10.0, "slope": 2.0, "center": -20.0}  # fmt: skip
    assert terms["b"].kind == "sigmoid" and terms["b"].params["slope"] == 0.5
    assert terms["c"].kind == "gauss2" and terms["c"].params["mean2"] == 5.0
    assert terms["d"].kind == "dsigmoid"
    y = rb.outputs[0]
    assert [t.kind for t in y.terms] == ["singleton", "singleton"]
    assert y.range == (1.0, 9.0)  # jFuzzyLogic's universe of the singletons (no RANGE)
    assert rb.methods_for("y").defuzzification == "centroid"


def test_jfuzzylogic_function_terms_are_takagi_sugeno():
    """FUNCTION terms (linear) with COGF: the weighted average of the rules' values."""
    text = """FUNCTION_BLOCK ts
VAR_INPUT u : REAL; RANGE := (0 .. 2); v : REAL; RANGE := (0 .. 4); END_VAR
VAR_OUTPUT z : REAL; END_VAR
FUZZIFY u TERM lo := (0, 1) (2, 0); TERM hi := (0, 0) (2, 1); END_FUZZIFY
FUZZIFY v TERM any := (0, 1) (4, 1); END_FUZZIFY
DEFUZZIFY z
  TERM f := FUNCTION (u * 0.8) + 1.2 - (v * 0.5) / 2;
  TERM g := FUNCTION 3;
  METHOD : COGF; DEFAULT := 0;
END_DEFUZZIFY
RULEBLOCK r
  ACCU : MAX;
  RULE 1 : IF u IS lo THEN z IS f;
  RULE 2 : IF u IS hi AND v IS any THEN z IS g;
END_RULEBLOCK
END_FUNCTION_BLOCK
"""
    rb = loads_fcl(text, source="ts.fcl")
    z = rb.outputs[0]
    assert z.terms[0].kind == "linear" and z.terms[0].coefficients == (0.8, -0.25, 1.2)
    assert z.terms[1].kind == "constant" and z.terms[1].params["value"] == 3.0
    assert rb.methods_for("z").defuzzification == "wtaver"
    assert z.range == (0.0, 3.0)  # the functions' values over the inputs' box, and DEFAULT
    u, v = np.array([0.5, 1.0, 1.5]), np.array([1.0, 2.0, 3.0])
    got, empty, _ = evaluate_with_defaults(rb, np.column_stack([u, v]))
    w1, w2 = 1 - u / 2, u / 2
    ref = (w1 * (0.8 * u + 1.2 - 0.25 * v) + w2 * 3.0) / (w1 + w2)
    assert not empty.any() and np.allclose(got[:, 0], ref, rtol=0, atol=1e-12)


def test_jfuzzylogic_refuses_what_it_means_otherwise():
    nonlinear = JFL.replace("TERM cheap := TRIAN 0 5 10;", "TERM cheap := FUNCTION service * food;")
    with pytest.raises(Exception, match="is not linear"):
        loads_fcl(nonlinear.replace("METHOD : COG;", "METHOD : COGF;"), source="t.fcl")
    negative = JFL.replace("TERM excellent := GAUSS 10 2;", "TERM excellent := DSIGM 1 8 5 9;")
    with pytest.raises(Exception, match="clips it to 0"):
        loads_fcl(negative, source="t.fcl")


# ---------------------------------------------------------------------------------------------
# fuzzylite 6 (.fis and .fcl as its exporters write them), fuzzylite 3-5, MATLAB, Octave
# ---------------------------------------------------------------------------------------------

FL6 = CORPUS / "fuzzylite-6.0" / "mamdani" / "matlab"


def _notes(text: str) -> str:
    return " ".join(line.lstrip("#").strip() for line in text.splitlines() if line[:1] == "#")


def _matches_fld(rb, fld) -> None:
    header, table = fld_table(fld)
    k = len(rb.inputs)
    got, empty, _ = evaluate_with_defaults(rb, table[:, :k])
    res = fld_resolution(fld)
    for j, var in enumerate(rb.outputs):
        ref = table[:, k + j]
        nan = np.isnan(ref)
        assert (empty[:, j] == nan).all()
        err = np.abs(got[:, j] - ref)[~nan]
        assert err.max(initial=0) <= (var.range[1] - var.range[0]) / res


def test_fuzzylite6_fis_indices_and_no_default():
    path = FL6 / "tipper.fis"
    assert "1.000 1.000 , 1.000 (1.000) : 2" in path.read_text()
    text = fis_to_toml(path)
    assert "# dialect: fuzzylite 6.0" in text
    assert "fuzzylite 6.0 reads a .fis output without Default= as having no default" in (
        _notes(text)
    )
    assert "fuzzytune samples 1001 points" in _notes(text) and "100 midpoints" in _notes(text)
    rb = loads_rulebase(text)
    assert rb.outputs[0].default is None
    _matches_fld(rb, path.with_suffix(".fld"))


def test_fuzzylite6_fcl_rules_without_semicolons_and_and_conclusions():
    path = FL6 / "mam22.fcl"
    source = path.read_text()
    assert "then force is negBig and force2 is posBig2\n" in source
    text = fcl_to_toml(path)
    assert "# dialect: fuzzylite 6.0" in text
    assert "rules end without ';' (as fuzzylite's FCL exporter writes them)" in _notes(text)
    rb = loads_rulebase(text)
    assert len(rb.rules[0].consequents) == 2
    _matches_fld(rb, path.with_suffix(".fld"))


def test_fuzzylite5_fcl_without_marker_or_semicolons():
    """fuzzylite 5's FCL exporter writes no header comment and no ';' after any rule
    (Laundry.fcl has point-list terms only, no class-name term to tell it by)."""
    path = CORPUS / "fuzzylite-5.0" / "mamdani" / "Laundry.fcl"
    text = fcl_to_toml(path)
    assert "# dialect: fuzzylite 5" in text
    assert "no rule ends with ';' (only fuzzylite's FCL exporter writes them so)" in _notes(text)
    rb = loads_rulebase(text)
    assert rb.methods_for("Detergent").defuzzification == "mom_first"  # fuzzylite 5's MM
    _matches_fld(rb, path.with_suffix(".fld"))
    # one rule without ';' among rules with it is a typo, not fuzzylite's writer: refused
    source = path.read_text()
    typo = source.replace("then Cycle is long\n", "then Cycle is long;\n")
    with pytest.raises(Exception, match="expected ';' at the end of the rule"):
        loads_fcl(typo, source="typo.fcl")


def test_fuzzylite3_default_is_read_and_noted():
    text = (
        (DATA / "tipper.fis")
        .read_text()
        .replace("Name='tip'\n", "Name='tip'\nDefault=7.5\nLockPrevious=0\n")
    )
    rb = loads_fis(text, source="old.fis")
    assert rb.outputs[0].default == 7.5
    from fuzzytune.formats.fis import _parse

    _, notes, dialect = _parse(text, "old.fis")
    assert dialect == "fuzzylite 3-5" and any("Default=" in n for n in notes)
    # where no rule fires, the output is that default (not MATLAB's middle of the range)
    lonely = rb.replace(rules=(Rule(Is("food", "rancid"), (("tip", "cheap"),)),))
    assert FastEngine(lonely).evaluate_array(np.array([[0.0, 5.0]]))[0, 0] == 7.5


def test_matlab_middle_default_and_four_number_trimf():
    text = (DATA / "shower.fis").read_text()
    four = text.replace("'trimf',[-10 0 10]", "'trimf',[-10 0 10 0]")
    from fuzzytune.formats.fis import _parse

    rb3, _, _ = _parse(text, "shower.fis")
    rb4, notes, dialect = _parse(four, "shower.fis")
    assert dialect == "MATLAB"
    assert rb4.inputs == rb3.inputs  # the 4th number is ignored, as MATLAB's trimf does
    assert any("trimf with 4 numbers; the extra (0) is ignored" in n for n in notes)
    # fuzzylite would read the 4th number as a height: refused in its dialect
    fl6 = "#Code automatically generated with fuzzylite 6.0.\n" + four
    with pytest.raises(Exception, match="trimf takes 3 parameters, got 4"):
        loads_fis(fl6, source="shower.fis")
    assert any("MATLAB returns the middle of an output's range" in n for n in notes)
    assert [v.default for v in rb4.outputs] == [0.0, 0.0]  # middles of [-1, 1]


def test_octave_no_default_is_noted_and_matches_fuzzylite_table():
    path = CORPUS / "octave" / "mamdani_tip_calculator.fis"
    text = fis_to_toml(path)
    assert "# dialect: Octave fuzzy-logic-toolkit" in text
    assert "Octave's fuzzy-logic-toolkit returns NaN when no rule fires" in _notes(text)
    rb = loads_rulebase(text)
    assert all(v.default is None for v in rb.outputs)
    # fuzzylite's table of the same Octave system (its export beside its .fld)
    _matches_fld(rb, CORPUS / "fuzzylite-6.0" / "mamdani" / "octave" / "mamdani_tip_calculator.fld")


def _zmf(x, a, b):
    m = (a + b) / 2
    return np.where(x <= a, 1.0, np.where(x <= m, 1 - 2 * ((x - a) / (b - a)) ** 2,
                    np.where(x <= b, 2 * ((x - b) / (b - a)) ** 2, 0.0)))  # fmt: skip


def _eprod(a, b):
    return a * b / (2 - (a + b - a * b))


def _esum(a, b):
    return (a + b) / (1 + a * b)


def _octave_power(token: str) -> tuple[int, float]:
    """Octave's get_mf_index_and_hedge: the index and the power round(100 f) / 10."""
    v = abs(float(token))
    return int(v), np.floor(100 * (v - int(v)) + 0.5) / 10


def test_octave_power_hedges_are_noted_and_match_octave():
    """Octave's fractional MF indices (investment_portfolio: '-2.3' = 1 - Old^3; the Sugeno
    tip calculator: '1.30' on a conclusion = its degree^(1/3)) against Octave's algorithm
    written out from its source (evalmf: mu^p then 1 - mu for NOT; eval_rules_sugeno:
    w^(1/p); einstein norms; its centroid trapz over the output range, finely)."""
    path = CORPUS / "octave" / "investment_portfolio.fis"
    text = fis_to_toml(path)
    assert "# dialect: Octave fuzzy-logic-toolkit" in text
    assert "fractional MF indices read as Octave's fuzzy-logic-toolkit hedges" in _notes(text)
    rb = loads_rulebase(text)
    assert rb.inputs[0].term("power_3_Old").hedges == ("power 3",)
    rng = np.random.default_rng(3)
    age, risk = rng.uniform(20, 100, 60), rng.uniform(0, 10, 60)
    got = FastEngine(rb).evaluate_array(np.column_stack([age, risk]))[:, 0]
    young, old, low, high = _zmf(age, 30, 90), 1 - _zmf(age, 30, 90), _zmf(risk, 2, 8), 1 - _zmf(
        risk, 2, 8)  # fmt: skip
    w = [_esum(young, high), _esum(old, low), 0.5 * _eprod(1 - old**3, 1 - low**3),
         0.5 * _eprod(1 - young**3, 1 - high**3)]  # fmt: skip
    u = np.linspace(0, 100, 20001)
    terms = [np.exp(-((u - c) ** 2) / 200) for c in (85, 15, 50, 50)]
    agg = np.zeros((len(age), len(u)))
    for wr, mf in zip(w, terms):
        agg = _esum(agg, _eprod(wr[:, None], mf[None, :]))
    ref = np.trapezoid(agg * u, u, axis=1) / np.trapezoid(agg, u, axis=1)
    assert np.abs(got - ref).max() <= 100 / 1000  # fuzzytune samples 1001 points here

    path = CORPUS / "octave" / "sugeno_tip_calculator.fis"
    text = fis_to_toml(path)
    assert "one rule per conclusion (Octave hedges each conclusion's degree" in _notes(text)
    assert "Cheap_Tip is power 0.3333333333333333 Low" in text
    rb = loads_rulebase(text)
    food, service = rng.uniform(1, 10, 80), rng.uniform(1, 10, 80)
    got = FastEngine(rb).evaluate_array(np.column_stack([food, service]))

    def trap(x, a, b, c, d):
        return np.clip(np.minimum((x - a) / (b - a), (d - x) / (d - c)), 0, 1)

    mus = [[trap(food, 0, 1, 3, 7), trap(food, 3, 7, 10, 11)],
           [trap(service, 0, 1, 3, 7), trap(service, 3, 7, 10, 11)]]  # fmt: skip
    num, den = np.zeros((len(food), 3)), np.zeros((len(food), 3))
    rows = path.read_text().split("[Rules]")[1].split("\n")
    for row in (r.replace(",", " ").split() for r in rows if "(" in r):
        degrees = []
        for j, token in enumerate(row[:2]):
            i, p = _octave_power(token)
            degrees.append(mus[j][i - 1] ** p if p else mus[j][i - 1])
        w = _eprod(*degrees)
        for o, token in enumerate(row[2:5]):
            i, p = _octave_power(token)
            h = np.where(w > 0, w ** (1 / p) if p else w, 0.0)
            num[:, o] += h * (5 + 5 * i)  # constants 10, 15, 20
            den[:, o] += h
    assert np.abs(got - num / den).max() <= 1e-12
    # with AggMethod='max' Octave merges the rules that give one value (aggregate_output_sugeno)
    with pytest.raises(Exception, match="merges the rules whose values share a location"):
        loads_fis(path.read_text().replace("AggMethod = 'sum'", "AggMethod = 'max'"), "m.fis")


def test_fuzzylite_rampmf_and_discretemf_from_fis():
    text = (DATA / "tipper.fis").read_text()
    text = text.replace("MF1='rancid':'trapmf',[0 0 1 3]", "MF1='rancid':'rampmf',[3 1]")
    text = text.replace(
        "MF2='delicious':'trapmf',[7 9 10 10]", "MF2='delicious':'discretemf',[7 0 9 1 10 1]"
    )
    rb = loads_fis(text, source="ramp.fis")
    rancid, delicious = rb.inputs[1].terms
    assert rancid.kind == "trap" and dict(rancid.params) == {"a": 0.0, "b": 0.0, "c": 1.0,
                                                             "d": 3.0}  # fmt: skip
    assert delicious.kind == "pwl" and delicious.points == ((7.0, 0.0), (9.0, 1.0), (10.0, 1.0))


def test_output_term_zero_over_its_range_is_a_warning(tmp_path):
    path = tmp_path / "zero.fis"
    path.write_text(
        (DATA / "tipper.fis").read_text().replace("'trimf',[20 25 30]", "'trimf',[40 45 50]")
    )
    text = fis_to_toml(path)
    assert "warning: outputs.tip.terms.generous" in _notes(text)
    rb = load_fis(path)
    assert np.isfinite(FastEngine(rb).evaluate_array(np.array([[5.0, 5.0]]))).all()


def test_sugeno_fis_reads_and_evaluates():
    rb = load_fis(DATA / "sugeno1.fis")
    assert rb.methods.defuzzification == "wtaver"
    assert [t.coefficients for t in rb.outputs[0].terms] == [(-1.0, -1.0), (1.0, -1.0)]
    x = np.array([[-5.0], [0.0], [2.5], [5.0]])
    got, empty, _ = evaluate_with_defaults(rb, x)
    lo = np.exp(-((x[:, 0] + 5) ** 2) / 32)
    hi = np.exp(-((x[:, 0] - 5) ** 2) / 32)
    ref = (lo * (-x[:, 0] - 1) + hi * (x[:, 0] - 1)) / (lo + hi)
    assert not empty.any() and np.allclose(got[:, 0], ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "name",
    ["fuzzylite-6.0/approximation.fll", "fuzzylite-6.0/approximation.fcl",
     "fuzzylite-5.0/approximation.fis", "fuzzylite-6.0/approximation.fis"],
)  # fmt: skip
def test_fuzzylite_function_values_and_lock_previous_are_noted_and_match(name):
    """fuzzylite's approximation example: Function terms as Takagi-Sugeno values (one reads two
    earlier outputs) and lock-previous (FLL), NC (FCL), LockPrevious=1 (fuzzylite 3-5 .fis;
    6.0's .fis cannot say it): the header notes, and every row of the .fld in order."""
    from fuzzytune.formats.fll import fll_to_toml

    version, file = name.split("/")
    path = CORPUS / version / "takagi-sugeno" / file
    text = {".fll": fll_to_toml, ".fcl": fcl_to_toml, ".fis": fis_to_toml}[path.suffix](path)
    notes = _notes(text)
    assert "Function 'diff' (fabs(outputFx-trueFx)) is a Takagi-Sugeno rule value" in notes
    held = "outputFx: line" in notes and "read as hold_previous = true" in notes
    assert held == (name != "fuzzylite-6.0/approximation.fis")
    if path.suffix == ".fis":
        assert "# dialect: fuzzylite" in text  # 5.0: LockPrevious= is fuzzylite 3-5's key
    rb = loads_rulebase(text)
    header, table = fld_table(path.with_suffix(".fld"))
    k = len(rb.inputs)
    got, empty, _ = evaluate_with_defaults(rb, table[:, :k])
    for j in range(len(rb.outputs)):
        ref = table[:, k + j]
        nan = np.isnan(ref)  # row 0: nothing fired for outputFx; sin(0)/0 for trueFx
        assert ((empty[:, j] | np.isnan(got[:, j])) == nan).all()
        assert np.abs(got[~nan, j] - ref[~nan]).max() <= 1e-8  # the table has 9 decimals
