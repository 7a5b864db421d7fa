"""jFuzzyLogic files the validator used to refuse and jFuzzyLogic (and MATLAB) run: an input
term that is zero over its whole range (it never fires), an output that no rule concludes (it
is always its DEFAULT); files holding several FUNCTION_BLOCKs (one system each, read by name);
and the precise refusal of the membership-function demos that are not controllers."""

from __future__ import annotations

import numpy as np
import pytest
from _interchange import CORPUS, load_any, points

from fuzzytune.cli.main import main
from fuzzytune.engines import engine_for
from fuzzytune.errors import FuzzytuneError
from fuzzytune.formats.fcl import fcl_blocks, fcl_to_toml, load_fcl, loads_fcl
from fuzzytune.formats.toml import loads_rulebase

JFL = CORPUS / "jfuzzylogic"

#: one input with a term that is zero over the whole range [0, 10] (its points lie right of
#: it); one output whose DEFAULT is what jFuzzyLogic returns where no rule fires
GHOST = """
FUNCTION_BLOCK ghost
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; z : REAL; END_VAR
FUZZIFY x
    RANGE := (0 .. 10);
    TERM low := TRIAN 0 0 5;
    TERM ghost := (20, 0) (30, 1);
END_FUZZIFY
DEFUZZIFY y
    RANGE := (0 .. 10);
    TERM a := TRIAN 0 2 4;
    TERM b := TRIAN 6 8 10;
    METHOD : COG;
    DEFAULT := 7;
END_DEFUZZIFY
DEFUZZIFY z
    RANGE := (0 .. 10);
    TERM c := TRIAN 0 5 10;
    METHOD : COG;
    DEFAULT := 3;
END_DEFUZZIFY
RULEBLOCK No1
    AND : MIN;
    ACCU : MAX;
    ACT : MIN;
    RULE 1 : IF x IS low THEN y IS a;
    RULE 2 : IF x IS ghost THEN y IS b;
END_RULEBLOCK
END_FUNCTION_BLOCK
"""


def test_term_zero_over_its_range_never_fires_and_unconcluded_output_is_its_default():
    """Hand-computed: at x = 1 only rule 1 fires (0.8): the clipped symmetric triangle's
    centroid is 2; at x = 7 no rule fires: y is its DEFAULT 7; z (no rule) is always 3."""
    rb = loads_fcl(GHOST, "ghost.fcl")
    got = engine_for(rb).evaluate_array(np.array([[1.0], [4.0], [7.0], [10.0]]))
    np.testing.assert_allclose(got[:, 0], [2.0, 2.0, 7.0, 7.0], atol=1e-9)
    np.testing.assert_allclose(got[:, 1], [3.0, 3.0, 3.0, 3.0], atol=0)


def test_the_two_policies_are_header_warnings_and_the_rule_file_loads(tmp_path):
    path = tmp_path / "ghost.fcl"
    path.write_text(GHOST)
    text = fcl_to_toml(path)
    head = " ".join(h.lstrip("# ") for h in text.splitlines() if h.startswith("#"))
    assert "note: warning: inputs.x.terms.ghost: tri term is (almost) zero" in head
    assert "so it never fires there" in head
    assert "note: warning: outputs.z: no rule concludes anything about output 'z' (it is " in head
    rb = loads_rulebase(text, source="ghost.toml")  # the rule file validates (warnings only)
    assert rb.output_names == ("y", "z")


def test_jfuzzylogic_files_of_the_two_policies_import():
    """qualify(_optimized).fcl state a range with an always-zero term (their comment says
    so); arm.fcl's torque2 has only commented-out rules: it is always its DEFAULT 0."""
    for name in ("qualify.fcl", "qualify_optimized.fcl"):
        rb = load_any(JFL / "fcl" / name)
        assert "fakeRange" in rb.inputs[rb.input_names.index("scoring_partner")].term_names
    arm = load_any(JFL / "demo" / "dynamics" / "arm" / "arm.fcl")
    got = engine_for(arm).evaluate_array(points(arm, 200, 1))
    assert (got[:, arm.output_names.index("torque2")] == 0.0).all()
    assert np.ptp(got[:, arm.output_names.index("torque1")]) > 0  # torque1 has its rule


TWO = """
FUNCTION_BLOCK first
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM lo := TRIAN 0 0 1; TERM hi := TRIAN 0 1 1; END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 1); TERM a := TRIAN 0 0 1; TERM b := TRIAN 0 1 1; METHOD : COG;
END_DEFUZZIFY
RULEBLOCK r AND : MIN; ACT : MIN; ACCU : MAX;
RULE 1 : IF x IS lo THEN y IS a; RULE 2 : IF x IS hi THEN y IS b; END_RULEBLOCK
END_FUNCTION_BLOCK

FUNCTION_BLOCK Second
VAR_INPUT u : REAL; END_VAR
VAR_OUTPUT v : REAL; END_VAR
FUZZIFY u RANGE := (-1 .. 1); TERM neg := TRIAN -1 -1 1; TERM pos := TRIAN -1 1 1; END_FUZZIFY
DEFUZZIFY v RANGE := (0 .. 2); TERM a := TRIAN 0 0 2; TERM b := TRIAN 0 2 2; METHOD : COG;
END_DEFUZZIFY
RULEBLOCK r AND : MIN; ACT : MIN; ACCU : MAX;
RULE 1 : IF u IS neg THEN v IS b; RULE 2 : IF u IS pos THEN v IS a; END_RULEBLOCK
END_FUNCTION_BLOCK
"""


def test_several_function_blocks_are_read_by_name_and_refused_without_one(tmp_path):
    path = tmp_path / "two.fcl"
    path.write_text(TWO)
    assert fcl_blocks(path) == ["first", "Second"]
    first, second = load_fcl(path, block="first"), load_fcl(path, block="second")  # any case
    assert (first.name, first.input_names, first.output_names) == ("first", ("x",), ("y",))
    assert (second.name, second.input_names, second.output_names) == ("Second", ("u",), ("v",))
    # each block alone reads as the same system as a file holding only it
    alone = loads_fcl(TWO[TWO.index("FUNCTION_BLOCK Second") :], "second.fcl")
    x = np.linspace(-1, 1, 41)[:, None]
    np.testing.assert_array_equal(
        engine_for(second).evaluate_array(x), engine_for(alone).evaluate_array(x)
    )
    head = " ".join(h.lstrip("# ") for h in fcl_to_toml(path, block="Second").splitlines())
    assert "note: FUNCTION_BLOCK Second (block 2 of 2 in the file: 'first', 'Second')" in head
    with pytest.raises(FuzzytuneError) as info:
        load_fcl(path)
    assert str(info.value) == (
        f"{path}:12: 2 FUNCTION_BLOCKs ('first', 'Second'), each its own system: choose one "
        "with --block NAME (Python: load_fcl(path, block=NAME))"
    )
    with pytest.raises(FuzzytuneError, match="no FUNCTION_BLOCK is named 'third'; the file has"):
        load_fcl(path, block="third")


def test_cli_import_block(tmp_path, capsys):
    path = tmp_path / "two.fcl"
    path.write_text(TWO)
    out = tmp_path / "second.toml"
    assert main(["import", str(path), "--block", "Second", "--out", str(out)]) == 0
    assert loads_rulebase(out.read_text(), source=str(out)).input_names == ("u",)
    assert main(["import", str(path), "--out", str(tmp_path / "none.toml")]) == 2
    err = capsys.readouterr().err
    assert "choose one with --block NAME" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "none.toml").exists()
    with pytest.raises(SystemExit):  # --block is for FCL only: a usage error
        main(["import", str(path), "--format", "fis", "--block", "x", "--out", str(out)])


@pytest.mark.parametrize(
    "name", ["tests/junit_gauss.fcl", "tests/junit4.fcl", "fcl/scarledOLD.fcl", "tests/noRules.fcl"]
)
def test_membership_function_demos_are_refused_as_not_controllers(name):
    """jFuzzyLogic's membership-function demos and tests (no rules and no output terms):
    jFuzzyLogic only fuzzifies them; one line says so. scarledOLD.fcl's two blocks are so."""
    path = JFL / name
    blocks = fcl_blocks(path)
    for block in blocks if len(blocks) > 1 else [None]:
        with pytest.raises(FuzzytuneError) as info:
            load_fcl(path, block=block)
        message = str(info.value)
        assert message.startswith(str(path)) and "\n" not in message
        assert "not a controller" in message and "no RULEBLOCK rules" in message


def _jfl_cogf(values: list[np.ndarray], degrees: list[np.ndarray], accumulate) -> np.ndarray:
    """jFuzzyLogic's COGF (DefuzzifierCenterOfGravityFunctions) point by point: a map from
    each rule's function value to the accumulated degree, then sum(x y) / sum(y)."""
    out = np.empty(len(values[0]))
    for i in range(len(out)):
        acc: dict[float, float] = {}
        for x, d in zip(values, degrees):
            acc[float(x[i])] = accumulate(acc.get(float(x[i]), 0.0), float(d[i]))
        out[i] = sum(x * y for x, y in acc.items()) / sum(acc.values())
    return out


def test_cogf_with_max_counts_rules_of_one_function_once():
    """trust/TSFewRules.fcl: 'fully' and 'nothing' are the same FUNCTION (AC * 0.1), so
    jFuzzyLogic takes max(d1, d3) for that value (a weighted average would add them). Brute
    force of jFuzzyLogic's algorithm from the file's own numbers against the import."""
    rb = load_any(JFL / "fcl" / "trust" / "TSFewRules.fcl")
    assert len(rb.rules) == 2  # rules 1 and 3 read as one rule: their conditions OR-ed
    x = points(rb, 400, 3)
    wtv, ow, ac = x.T
    g = lambda v, mean: np.exp(-((v - mean) ** 2) / 2.0)  # noqa: E731  GAUSS mean 1
    d1 = np.minimum.reduce([g(wtv, 5), g(ow, 5), g(ac, 5)])
    d2 = np.minimum(g(wtv, 3), g(ow, 5))
    d3 = np.minimum(g(wtv, 0), 1.0 - g(ac, 0))
    values = [ac * 0.1, ac * 0.68, ac * 0.1]
    ref = _jfl_cogf(values, [d1, d2, d3], max)
    got = engine_for(rb).evaluate_array(x)[:, 0]
    span = rb.outputs[0].range[1] - rb.outputs[0].range[0]
    assert np.abs(got - ref).max() <= 1e-12 * span
    summed = _jfl_cogf(values, [d1, d2, d3], lambda a, b: a + b)  # ACCU SUM's reading
    assert np.abs(summed - ref).max() > 1e-3 * span  # the merge matters on this file


def test_cogf_with_max_and_different_weights_stays_refused():
    """max(w1 d1, w2 d2) for one function with w1 != w2 is no rule fuzzytune can write."""
    for name in ("trust/TSManyRules.fcl", "QoS/TSQoSManyRules.fcl"):
        with pytest.raises(FuzzytuneError) as info:
            load_any(JFL / "fcl" / name)
        message = str(info.value)
        assert "takes the largest of their degrees; rules of different WITH weights" in message


@pytest.mark.parametrize(
    ("name", "line", "what"),
    [
        ("fcl/cinthia.fcl", 22, "a parameter of GAUSS is the variable 'meanGood'"),
        ("tests/membershipWithVariables.fcl", 18, "a point's abscissa is the variable 'low'"),
        ("tests/on_line_variable.fcl", 19, "a point's abscissa is the variable 'inputZeroMin'"),
    ],
)
def test_variables_as_term_parameters_are_refused_by_name(name, line, what):
    """jFuzzyLogic's Value: a term parameter may be a variable, re-read at each evaluation
    (a moving membership function); fuzzytune's terms have fixed parameters."""
    path = JFL / name
    with pytest.raises(FuzzytuneError) as info:
        load_any(path)
    assert str(info.value) == (
        f"{path}:{line}: {what}: jFuzzyLogic moves such a term with that variable's value at "
        "run time; fuzzytune's terms have fixed parameters (expected a number)"
    )
