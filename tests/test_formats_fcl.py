"""IEC 61131-7 FCL in and out.

Oracle for point lists: the standard's term is the piecewise-linear interpolation of its
points, constant beyond the first and last one -- exactly ``numpy.interp``. Every term we
read from a point list must equal ``numpy.interp`` of its raw points on the variable's range
(to 1e-12: both are one linear interpolation). Round trips TOML -> FCL -> TOML give back
bit-identical numbers and the same outputs.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from _interchange import (
    BUNDLED,
    DATA,
    assert_same_outputs,
    bundled,
    fuzzylite_examples,
    piecewise_linear,
    points,
    valid_random,
)

from fuzzytune.cli.main import main
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError, SpecError
from fuzzytune.formats.fcl import dumps_fcl, fcl_to_toml, load_fcl, loads_fcl
from fuzzytune.formats.toml import loads_rulebase
from fuzzytune.rulebase.mf_kinds import evaluate_mf
from fuzzytune.rulebase.model import And, Is, Not, Rule

TIPPER = (DATA / "tipper.fcl").read_text()


def _raw_terms(text: str) -> dict[tuple[str, str], list[tuple[float, float]]]:
    """(variable, term) -> points, by a regex independent of the reader."""
    out = {}
    for block in re.finditer(r"(?:DE)?FUZZIFY\s+(\w+)(.*?)END_(?:DE)?FUZZIFY", text, re.S):
        for name, pts in re.findall(r"TERM\s+(\w+)\s*:=\s*((?:\([^)]*\)\s*)+);", block.group(2)):
            pairs = re.findall(r"\(\s*([-\d.eE+]+)\s*,\s*([-\d.eE+]+)\s*\)", pts)
            out[(block.group(1), name)] = [(float(x), float(m)) for x, m in pairs]
    return out


@pytest.mark.parametrize("source", ["corpus", "written"])
def test_point_lists_mean_what_the_standard_says(source):
    rb = load_fcl(DATA / "tipper.fcl")
    text = TIPPER if source == "corpus" else dumps_fcl(rb)
    raw = _raw_terms(text)
    assert len(raw) == sum(len(v.terms) for v in rb.inputs + rb.outputs)
    for (var_name, term_name), pts in raw.items():
        var = rb.variable(var_name)
        term = var.term(term_name)
        x = np.linspace(*var.range, 2001)
        xs, mus = zip(*pts)
        want = np.interp(x, xs, mus)
        got = evaluate_mf(term.kind, term.params, x)
        assert np.abs(got - want).max() <= 1e-12, (var_name, term_name)


def test_corpus_reads_comments_weights_not_and_parentheses():
    rb = loads_rulebase(fcl_to_toml(DATA / "tipper.fcl"))
    assert [r.weight for r in rb.rules] == [1.0, 1.0, 0.75, 0.5]
    assert rb.rules[3].antecedent == And((Not(Is("service", "poor")), Not(Is("food", "rancid"))))
    assert rb.outputs[0].default == 0.0 and rb.methods.defuzzification == "centroid"


def test_keywords_and_names_are_case_insensitive():
    text = TIPPER.replace("RULE 2 : IF service IS good", "rule 2 : if SERVICE is GOOD")
    text = text.replace("END_RULEBLOCK", "end_ruleblock").replace("\n", "\r\n")
    assert loads_fcl(text) == load_fcl(DATA / "tipper.fcl")


#: bundled rule files FCL cannot express (first reason met)
BUNDLED_REFUSED = {
    "auto-mpg.toml": "'sum' cannot be written as FCL",
    "fan-mixed.toml": "gauss2 is not piecewise linear",
    "tank.toml": "gauss is not piecewise linear",
    "vergence-disparity.toml": "'sum' cannot be written as FCL",
    "vergence-history.toml": "'sum' cannot be written as FCL",  # then: v and V differ by case
    "vergence-paper.toml": "'sum' cannot be written as FCL",
    "vergence-sentences.toml": "'sum' cannot be written as FCL",
    "vergence-transfer.toml": "'sum' cannot be written as FCL",
}


@pytest.mark.parametrize("path", BUNDLED, ids=[p.name for p in BUNDLED])
def test_bundled_rule_files(path):
    """Refused with the reason, or round-tripped exactly; the refused ones round-trip once
    made expressible (max accumulation, clip, tri/trap terms of the same names)."""
    rb = bundled(path)
    if path.name in BUNDLED_REFUSED:
        with pytest.raises(SpecError) as info:
            dumps_fcl(rb)
        assert BUNDLED_REFUSED[path.name] in str(info.value) and "\n" not in str(info.value)
        rb = piecewise_linear(rb.with_methods(aggregation="max", out_of_range="clip"),
                              np.random.default_rng(len(path.name)))  # fmt: skip
        if path.name == "vergence-history.toml":
            with pytest.raises(SpecError, match="differ only by case"):
                dumps_fcl(rb)
            return
    back = loads_fcl(dumps_fcl(rb)).with_methods(resolution=rb.methods.resolution)
    assert back.inputs == rb.inputs and back.outputs == rb.outputs
    if all(rb.methods_for(v.name).defuzzification == "wtaver" for v in rb.outputs):
        # a Sugeno system has no aggregation: FCL writes COGF with ACCU : SUM (jFuzzyLogic's
        # weighted average), so the rule file's unused aggregation is not said
        back = back.with_methods(aggregation=rb.methods.aggregation)
    assert back.methods == rb.methods
    assert_same_outputs(rb, back, points(rb, 300, 3, outside=0.05))


@pytest.mark.parametrize("seed", range(8))
def test_random_piecewise_linear_rule_bases_round_trip(seed):
    aggregation = ("max", "probor")[seed % 2]
    defuzz = ("centroid", "bisector", "mom", "som", "lom")[seed % 5]
    pair = (("min", "max"), ("prod", "probor"))[(seed // 2) % 2]  # De Morgan pairs
    rb = valid_random(seed, aggregation=aggregation, defuzzification=defuzz, and_=pair[0],
                      or_=pair[1])  # fmt: skip
    rb = piecewise_linear(rb, np.random.default_rng(seed))
    back = loads_fcl(dumps_fcl(rb))
    assert back.inputs == rb.inputs and back.outputs == rb.outputs
    # FCL has no resolution: it reads back as fuzzytune's default (docs/interchange.md)
    assert back.methods == rb.methods.replace(resolution=1001)
    back = back.with_methods(resolution=rb.methods.resolution)
    assert_same_outputs(rb, back, points(rb, 200, seed))


def test_export_refusals():
    rb = load_fcl(DATA / "tipper.fcl")
    with pytest.raises(SpecError, match="'sum' cannot be written as FCL"):
        dumps_fcl(rb.with_methods(aggregation="sum"))
    x = rb.inputs[0]
    step = dataclasses.replace(x.terms[1], kind="trap", params={"a": 4.0, "b": 4.0, "c": 6.0,
                               "d": 9.0})  # fmt: skip
    terms = (x.terms[0], step, x.terms[2])
    vertical = rb.replace(inputs=(dataclasses.replace(x, terms=terms), rb.inputs[1]))
    with pytest.raises(SpecError, match="vertical edge inside the range"):
        dumps_fcl(vertical)
    nested = Rule(Not(And((Is("service", "poor"), Is("food", "rancid")))), (("tip", "cheap"),))
    with pytest.raises(SpecError, match="De Morgan"):
        dumps_fcl(rb.replace(rules=(nested,)).with_methods(or_="probor"))
    # min/max are a De Morgan pair: written as an OR of negated atoms, same outputs
    dual = rb.replace(rules=(nested, *rb.rules))
    assert_same_outputs(dual, loads_fcl(dumps_fcl(dual)), points(dual, 100, 0))


def test_cli_round_trip(tmp_path, capsys):
    toml = tmp_path / "tipper.toml"
    assert main(["import", str(DATA / "tipper.fcl"), "--out", str(toml)]) == 0
    fcl = tmp_path / "tipper.fcl"
    assert main(["export", str(toml), "--format", "fcl", "--out", str(fcl)]) == 0
    assert load_fcl(fcl) == load_fcl(DATA / "tipper.fcl")
    assert f"wrote {fcl} (fcl)" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------
# broken files: one line, file:line, what was expected
# ---------------------------------------------------------------------------------------------


def _bad(old: str, new: str, shift: int = 0) -> tuple[str, int]:
    """tipper.fcl with ``old`` replaced, and the line of the error: where ``old`` was, plus
    ``shift`` lines (where the offending token lands)."""
    assert TIPPER.count(old) == 1, old
    return TIPPER.replace(old, new), TIPPER[: TIPPER.index(old)].count("\n") + 1 + shift


BAD = [
    (*_bad("ACCU : MAX;", "ACCU : BSUM;"), "ACCU : BSUM has no fuzzytune equivalent"),
    (*_bad("ACT : MIN;", "ACT : BSUM;"), "ACT : BSUM has no fuzzytune equivalent"),
    (*_bad("METHOD : COG;", "METHOD : COGS;"), "COGS needs singleton terms only"),
    (*_bad("METHOD : COG;", "METHOD : MEAN;"), "METHOD : MEAN (expected one of"),
    (*_bad("DEFAULT := 0;", "DEFAULT := 0 | NONE;"), "expected NC after '|'"),
    (*_bad("DEFAULT := 0;", "DEFAULT := 99;"), "default 99 is outside the output range"),
    (
        (
            TIPPER.replace("TERM cheap    := (0,0) (5,1) (10,0);", "TERM cheap := 5;"),
            TIPPER[: TIPPER.index("VAR_OUTPUT")].count("\n") + 2,
            "mixes term types",
        )
    ),
    (*_bad("(0,0) (5,1) (10,0);", "(0,0) (5,1.5) (10,0);"), "degrees must lie in [0, 1]"),
    (*_bad("(0,0) (5,1) (10,0);", "(5,0) (0,1) (10,0);"), "must not decrease"),
    (*_bad("(0,0) (5,1) (10,0);", "(0,0) (5 1) (10,0);"), "expected ',' between"),
    (
        *_bad("TERM cheap    := (0,0)", "TERM cheap    := Cosinus 1 2 ; TERM x := (0,0)"),
        "unknown term class 'Cosinus'",
    ),  # fmt: skip
    (*_bad("RANGE := (0 .. 30);", "RANGE := (0 , 30);"), "'..' between LOW and HIGH"),
    (*_bad("THEN tip IS average;", "THEN tip IS mean;"), "'mean' is not a term of 'tip'"),
    (*_bad("THEN tip IS average;", "THEN tip IS NOT average;"), "negated consequent"),
    (*_bad("IF service IS good", "IF tip IS good"), "'tip' is an output variable"),
    (*_bad("IF service IS good", "IF speed IS good"), "'speed' is not declared"),
    (*_bad("THEN tip IS average;", "THEN tip IS very;"), "expected a term"),
    (*_bad("THEN tip IS average;", "THEN tip IS average WITH 2;"), "weight 2.0 is outside"),
    (*_bad("THEN tip IS average;", "THEN tip IS average"), "';' at the end of the rule"),
    (*_bad("food    : REAL;", "food    : INT;"), "type 'INT' (expected REAL)"),
    (*_bad("END_FUZZIFY\n\nDEFUZZIFY", "\nDEFUZZIFY", 1), "unexpected 'DEFUZZIFY' in FUZZIFY"),
]


@pytest.mark.parametrize(("text", "line", "expected"), BAD, ids=[b[2] for b in BAD])
def test_broken_fcl_is_one_line(tmp_path, text, line, expected):
    path = tmp_path / "broken.fcl"
    path.write_bytes(text.replace("\n", "\r\n").encode())
    with pytest.raises(FuzzytuneError) as info:
        load_fcl(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(f"{path}:"), message
    assert expected in message, message
    assert int(message[len(str(path)) + 1 :].split(":")[0]) == line


def test_unclosed_comment(tmp_path):
    path = tmp_path / "open.fcl"
    path.write_text(TIPPER + "\n(* a comment that never ends\n")
    with pytest.raises(FuzzytuneError, match=r"open.fcl:\d+: a comment '\(\*' is never closed"):
        load_fcl(path)


def test_fuzzylite_style_fcl_reproduces_the_tank_table():
    """MATLAB's tank demo as fuzzylite writes FCL (class-name terms, LOCK, nan default,
    lower-case rule keywords, CRLF) reproduces fuzzylite's tank.fld to one division."""
    assert b"\r\n" in (DATA / "tank.fcl").read_bytes()
    rb = loads_rulebase(fcl_to_toml(DATA / "tank.fcl"))
    table = np.loadtxt(fuzzylite_examples() / "mamdani" / "matlab" / "tank.fld", skiprows=1)
    table = table[::4]
    got = FastEngine(rb).evaluate_array(table[:, :2])[:, 0]
    assert np.abs(got - table[:, 2]).max() <= (1.0 - -1.0) / 1000
