"""MATLAB .fis in and out.

Independent reference: fuzzylite ships reference tables (``.fld``) for MATLAB's own demo
systems (tipper, shower, mam21); our hand-typed .fis copies of those demos, read by our FIS
reader, reproduce them to one fuzzylite division ``span / 1000`` (fuzzylite's midpoint
integration step). Round trips TOML -> FIS -> TOML give back bit-identical numbers.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from _interchange import (
    BUNDLED,
    DATA,
    assert_same_outputs,
    bundled,
    flat_rules,
    fuzzylite_examples,
    points,
    valid_random,
)

from fuzzytune.cli.main import main
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError, SpecError
from fuzzytune.formats.fis import dumps_fis, fis_to_toml, load_fis, loads_fis
from fuzzytune.formats.toml import load_rulebase, loads_rulebase
from fuzzytune.rulebase.model import And, Is, Or, Rule

DEMOS = ["tipper", "shower", "mam21"]


@pytest.mark.parametrize("demo", DEMOS)
def test_matlab_demos_reproduce_fuzzylite_reference_tables(demo):
    """Our .fis reader on MATLAB's demo = fuzzylite's table for the same demo (and where no
    rule fires MATLAB's middle-of-range default, where fuzzylite writes nan)."""
    rb = loads_rulebase(fis_to_toml(DATA / f"{demo}.fis"))
    fld = fuzzylite_examples() / "mamdani" / "matlab" / f"{demo}.fld"
    table = np.loadtxt(fld, skiprows=1)[::4]  # deterministic subsample: 256 rows
    k = len(rb.inputs)
    got, ex = FastEngine(rb).evaluate(dict(zip(rb.input_names, table[:, :k].T)), explain=True)
    for j, var in enumerate(rb.outputs):
        ref = table[:, k + j]
        nan = np.isnan(ref)
        assert (ex.defaulted[var.name] == nan).all()
        assert (got[var.name][nan] == 0.5 * (var.range[0] + var.range[1])).all()
        tol = (var.range[1] - var.range[0]) / 1000
        assert np.abs(got[var.name] - ref)[~nan].max() <= tol


def test_corpus_has_windows_line_ends_and_comments():
    raw = (DATA / "shower.fis").read_bytes()
    assert b"\r\n" in raw and raw.startswith(b"%")


def _mid_defaults(rb):
    outs = tuple(
        dataclasses.replace(v, default=0.5 * (v.range[0] + v.range[1])) for v in rb.outputs
    )
    return rb.replace(outputs=outs)


#: bundled rule files FIS cannot express, and why
BUNDLED_REFUSED = {
    "auto-mpg.toml": "MATLAB returns the middle of the range",
    "fan-mixed.toml": "MATLAB returns the middle of the range",
    "tipping-sugeno.toml": "MATLAB returns the middle of the range",
    "tipping-tri.toml": "MATLAB returns the middle of the range",
    "vergence-sentences.toml": "out_of_range = 'error' cannot be written as FIS",
}


@pytest.mark.parametrize("path", BUNDLED, ids=[p.name for p in BUNDLED])
def test_bundled_rule_files_round_trip(path):
    rb = bundled(path)
    if path.name in BUNDLED_REFUSED:
        with pytest.raises(SpecError) as info:
            dumps_fis(rb)
        assert BUNDLED_REFUSED[path.name] in str(info.value)
        assert "\n" not in str(info.value)
        rb = _mid_defaults(rb.with_methods(out_of_range="clip"))
        if path.name == "vergence-sentences.toml":  # and its sentences nest and/or
            with pytest.raises(SpecError, match="nested and/or is not expressible"):
                dumps_fis(rb)
            return
    back = loads_fis(dumps_fis(rb))
    expected = _mid_defaults(rb)
    assert back.inputs == expected.inputs and back.outputs == expected.outputs
    assert back.methods == expected.methods
    assert_same_outputs(expected, back, points(rb, 300, 2, outside=0.05))


@pytest.mark.parametrize("seed", range(8))
def test_random_rule_bases_round_trip(seed):
    """Every MF kind, negated atoms, AND and OR rules, weights, several outputs: exact."""
    aggregation = ("max", "sum", "probor")[seed % 3]
    defuzz = ("centroid", "bisector", "mom", "som", "lom")[seed % 5]
    rb = valid_random(seed, aggregation=aggregation, defuzzification=defuzz)
    rb = _mid_defaults(flat_rules(rb, np.random.default_rng(seed)))
    back = loads_fis(dumps_fis(rb))
    assert back.inputs == rb.inputs and back.outputs == rb.outputs
    assert back.methods.replace(resolution=rb.methods.resolution) == rb.methods
    assert_same_outputs(rb, back.with_methods(resolution=rb.methods.resolution),
                        points(rb, 200, seed))  # fmt: skip


def test_rules_fis_cannot_say_are_refused():
    rb = _mid_defaults(load_fis(DATA / "tipper.fis"))
    nested = Rule(And((Is("service", "poor"), Or((Is("food", "rancid"), Is("service", "good"))))),
                  (("tip", "cheap"),))  # fmt: skip
    with pytest.raises(SpecError, match="nested and/or is not expressible"):
        dumps_fis(rb.replace(rules=(nested,)))
    twice = Rule(Or((Is("service", "poor"), Is("service", "good"))), (("tip", "cheap"),))
    with pytest.raises(SpecError, match="service is tested twice"):
        dumps_fis(rb.replace(rules=(twice,)))
    with pytest.raises(SpecError, match="'min' cannot be written as FIS"):
        dumps_fis(rb.with_methods(aggregation="min"))


def test_numbers_are_exact_not_rounded():
    rb = _mid_defaults(flat_rules(valid_random(11, aggregation="max"), np.random.default_rng(1)))
    text = dumps_fis(rb)
    value = rb.inputs[0].terms[0].params
    assert all(repr(v).rstrip("0").rstrip(".") in text or repr(v) in text for v in value.values())
    assert loads_fis(text).inputs == rb.inputs


def test_cli_import_then_validate(tmp_path, capsys):
    out = tmp_path / "shower.toml"
    assert main(["import", str(DATA / "shower.fis"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "middle of an output's range" in printed
    assert main(["validate", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# Imported from MATLAB FIS file")
    assert load_rulebase(out) == load_fis(DATA / "shower.fis")
    fis = tmp_path / "again.fis"
    assert main(["export", str(out), "--format", "fis", "--out", str(fis)]) == 0
    assert load_fis(fis).inputs == load_fis(DATA / "shower.fis").inputs


# ---------------------------------------------------------------------------------------------
# broken files: one line, file:line, what was expected
# ---------------------------------------------------------------------------------------------

TIPPER = (DATA / "tipper.fis").read_bytes().decode().replace("\r\n", "\n")


def _bad(old: str, new: str) -> tuple[str, int]:
    """tipper.fis with ``old`` replaced by ``new``, and the line where ``new`` is."""
    assert TIPPER.count(old) == 1
    return TIPPER.replace(old, new), TIPPER[: TIPPER.index(old)].count("\n") + 1


BAD = [
    (*_bad("Type='mamdani'", "Type='mamdanitype2'"), "Mamdani and Sugeno systems only"),
    (TIPPER.replace("Type='mamdani'", "Type='sugeno'"), 35, "its outputs are 'constant' or"),
    (*_bad("AggMethod='max'", "AggMethod='mymax'"), "custom functions"),
    (*_bad("NumInputs=2", "NumInputs=3"), "NumInputs=3 but the file has"),
    (*_bad("NumMFs=2", "NumMFs=3"), "NumMFs=3 but [Input2] has 2 MF lines"),
    (*_bad("NumRules=3", "NumRules=4"), "NumRules=4 but [Rules] has 3"),
    (*_bad("'gaussmf',[1.5 0]", "'gaussmf',[1.5]"), "takes 2 parameters"),
    (*_bad("'gaussmf',[1.5 0]", "'mygauss',[1.5 0]"), "custom MF type 'mygauss'"),
    (*_bad("'gaussmf',[1.5 0]", "'gaussmf',[-1.5 0]"), "gauss needs sigma > 0"),
    (*_bad("'gaussmf',[1.5 0]", "'constant',[1.5]"), "Sugeno output function"),
    (*_bad("Range=[0 30]", "Range=[0 x]"), "Range: expected a number"),
    (*_bad("Range=[0 30]", "Range=[30 0]"), "inverted range"),
    (*_bad("1 1, 1 (1) : 2", "1 1, -1 (1) : 2"), "negated consequent"),
    (*_bad("1 1, 1 (1) : 2", "1 1, 1 (1) : 3"), "connection 3"),
    (*_bad("1 1, 1 (1) : 2", "1 1 1 (1) 2"), "expected a rule"),
    (*_bad("1 1, 1 (1) : 2", "1, 1 (1) : 2"), "2 MF indices, expected 2 inputs"),
    (*_bad("1 1, 1 (1) : 2", "4 1, 1 (1) : 2"), "service has 3 MFs, got index 4"),
    (*_bad("1 1, 1 (1) : 2", "0 0, 1 (1) : 2"), "rule tests no input"),
    (*_bad("1 1, 1 (1) : 2", "1.7 1, 1 (1) : 2"), "the fraction 0.7 is no hedge"),
    (*_bad("1 1, 1 (1) : 2", "1 1, 1.7 (1) : 2"), "the fraction 0.7 is no hedge"),
    (*_bad("1 1, 1 (1) : 2", "1 1, 1 (1.5) : 2"), "weight 1.5 is outside [0, 1]"),
    (*_bad("Name='food'", "Nam='food'"), "unknown key 'Nam'"),
    (*_bad("[Output1]", "[Outputs]"), "unknown section [Outputs]"),
    (*_bad("MF1='poor'", "MF1=poor"), "expected MFk='name':'type'"),
    (*_bad("Name='tipper'", "Name=tipper"), "expected a 'quoted' string"),
]


@pytest.mark.parametrize(("text", "line", "expected"), BAD, ids=[b[2] for b in BAD])
@pytest.mark.parametrize("newline", ["\n", "\r\n"], ids=["lf", "crlf"])
def test_broken_fis_is_one_line(tmp_path, text, line, expected, newline):
    path = tmp_path / "broken.fis"
    path.write_bytes(text.replace("\n", newline).encode())
    with pytest.raises(FuzzytuneError) as info:
        load_fis(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(f"{path}:{line}: "), message
    assert expected in message, message


def test_names_fis_allows_are_made_valid_and_noted(tmp_path):
    path = tmp_path / "odd.fis"
    path.write_text(
        TIPPER.replace("Name='service'", "Name='service quality'").replace("'excellent'", "'2good'")
    )
    rb = load_fis(path)
    assert rb.input_names[0] == "service_quality"
    assert rb.inputs[0].term_names[2] == "_2good"
    text = fis_to_toml(path)
    assert "'service quality' renamed 'service_quality'" in text
    assert "'2good' renamed '_2good'" in text


BROKEN = DATA / "broken"
EXPECTED = tomllib.loads((BROKEN / "expected.toml").read_text())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_broken_corpus_through_the_cli(name, tmp_path, capsys):
    """The broken files of every format (tests/data/interchange/broken): exit 2, one line."""
    out = tmp_path / "out.toml"
    assert main(["import", str(BROKEN / name), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"fuzzytune: error: {BROKEN / name}:{EXPECTED[name]}\n"
    assert not out.exists()


def test_every_broken_file_is_listed():
    assert sorted(p.name for p in BROKEN.iterdir() if p.name != "expected.toml") == sorted(EXPECTED)


@pytest.mark.parametrize(
    "path", sorted(DATA.glob("*.f*")), ids=[p.name for p in sorted(DATA.glob("*.f*"))]
)
def test_mangled_corpus_files_never_crash(path):
    """Truncated, spliced and punctuated copies of every corpus file (all three formats):
    each one reads, or is refused with a FuzzytuneError, never another exception."""
    from fuzzytune.formats.fcl import loads_fcl
    from fuzzytune.formats.fll import loads_fll

    load = {".fis": loads_fis, ".fll": loads_fll, ".fcl": loads_fcl}[path.suffix]
    text = path.read_text()
    rng = np.random.default_rng(len(text))
    marks = ["(", ")", ";", ":", "=", "'", "[", "]", "-", "0", "\n", "is", "IS", "#", "(*", ","]
    for _ in range(40):
        i, j = sorted(int(v) for v in rng.integers(0, len(text), 2))
        for mangled in (
            text[:i],
            text[:i] + text[j:],
            text[:i] + str(rng.choice(marks)) + text[i:],
        ):
            try:
                load(mangled, source=path.name)
            except FuzzytuneError as err:
                assert "internal error" not in str(err)
