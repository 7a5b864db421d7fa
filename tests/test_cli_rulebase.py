"""``fuzzytune validate | eval | plot`` from the command line (in-process through main)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from fuzzytune.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "rulebases" / "vergence-paper.toml"
TINY = ROOT / "tests" / "data" / "rulebases" / "tiny.toml"
INVALID = ROOT / "tests" / "data" / "invalid"

# One rule, a symmetric triangle output: under min implication the clipped set stays
# symmetric, so centroid, bisector and mean of maximum all give its centre, 0.25, by hand.
ONE_RULE = """
name = "one"
[methods]
aggregation = "max"
defuzzification = "centroid"
[inputs.a]
range = [0.0, 1.0]
[inputs.a.terms]
up = { kind = "tri", a = 0.0, b = 1.0, c = 1.0 }
[outputs.y]
range = [-1.0, 1.0]
unit = "deg"
[outputs.y.terms]
mid = { kind = "tri", a = -0.25, b = 0.25, c = 0.75 }
[rules]
list = ["if a is up then y is mid"]
"""


@pytest.fixture
def one_rule(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text(ONE_RULE)
    return path


def test_validate_clean_file(capsys):
    """A clean file prints 'ok' and exits 0."""
    assert main(["validate", str(PAPER)]) == 0
    out = capsys.readouterr()
    assert out.out == f"{PAPER}: ok\n"
    assert "0 error(s), 0 warning(s)" in out.err


def test_validate_reports_every_error_one_line_each(capsys):
    """A broken file exits 1 and prints 'file:line: key.path: message' lines."""
    path = INVALID / "unknown_param.toml"
    assert main(["validate", str(path)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        f"{path}:22: inputs.y.terms.far.sigmaa: unknown parameter 'sigmaa' for gauss "
        "(did you mean 'sigma'?); gauss takes mean, sigma",
        f"{path}:22: inputs.y.terms.far: gauss needs sigma (parameters: mean, sigma)",
    ]


def test_validate_syntax_error_has_line_and_column(capsys):
    """A TOML syntax error is one line with line and column; no traceback."""
    path = INVALID / "syntax_missing_equals.toml"
    assert main(["validate", str(path)]) == 1
    out = capsys.readouterr()
    assert out.out.strip() == (
        f"{path}:10: TOML syntax error: column 6: Expected '=' after a key in a key/value pair"
    )
    assert "Traceback" not in out.err


def test_validate_warnings_do_not_fail_unless_strict(capsys):
    """Warnings print as warnings and exit 0; --strict makes them fail; -q hides them."""
    path = INVALID / "coverage_gap.toml"
    assert main(["validate", str(path)]) == 0
    assert ": warning: rules: coverage gap:" in capsys.readouterr().out
    assert main(["validate", "--strict", str(path)]) == 1
    capsys.readouterr()
    assert main(["validate", "-q", str(path)]) == 0
    assert capsys.readouterr().out == ""


def test_validate_several_files(capsys, tmp_path):
    """Several files: all are checked; one bad file makes the exit code 1."""
    missing = tmp_path / "missing.toml"
    code = main(["validate", str(PAPER), str(INVALID / "bad_sigma.toml"), str(missing)])
    assert code == 1
    out = capsys.readouterr()
    assert f"{PAPER}: ok" in out.out
    assert "gauss needs sigma > 0, got -0.1" in out.out
    assert f"{missing}: rule file: no such file" in out.out
    assert "3 file(s): 2 error(s), 0 warning(s), 2 failed" in out.err


def test_eval_hand_computed(one_rule, capsys):
    """eval prints the output with its unit; the value is the hand-computed 0.25."""
    assert main(["eval", str(one_rule), "--set", "a=0.6"]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    name, value = line.split(" = ")
    assert name == "y"
    number, unit = value.split()
    assert float(number) == pytest.approx(0.25, abs=1e-3)
    assert unit == "deg"
    for method in ("bisector", "mom"):
        assert main(["eval", str(one_rule), "--set", "a=0.6", "--defuzzification", method]) == 0
        assert float(capsys.readouterr().out.split()[2]) == pytest.approx(0.25, abs=2e-3)


def test_eval_explain_prints_firing_strengths(capsys):
    """--explain prints one row per rule with the hand-computed firing strengths."""
    assert main(["eval", str(TINY), "--set", "x=0.25", "--set", "y=0", "--explain"]) == 0
    out = capsys.readouterr().out.splitlines()
    header = out.index("  #  strength  rule")
    rows = [r.split(None, 2) for r in out[header + 1 : header + 5]]
    far = math.exp(-16 / (2 * 1.5**2))  # gauss(4, 1.5) at y = 0
    # Rules in file order: near&low -> pos, near&high -> neg, far&low -> neg, high&far (0.5).
    assert float(rows[0][1]) == pytest.approx(0.75, abs=1e-4)
    assert float(rows[1][1]) == pytest.approx(0.25, abs=1e-4)
    assert float(rows[2][1]) == pytest.approx(far, abs=1e-4)
    assert rows[0][2] == "if y is near and x is low then out is pos"
    assert rows[3][2] == "if x is high and y is far then out is pos with 0.5"


def test_eval_json(capsys):
    """--json prints inputs, outputs and (with --explain) firing strengths."""
    args = ["eval", str(PAPER), "--set", "zncc=0.4", "--set", "depth=1.2", "--json"]
    assert main([*args, "--explain"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["inputs"] == {"zncc": 0.4, "depth": 1.2}
    assert set(data["outputs"]) == {"step"}
    assert len(data["firing"]) == 25
    assert data["firing"][6]["text"] == "if depth is near and zncc is low then step is D"
    assert data["firing"][6]["label"] == "rules.table[0].cells[1][2]"
    assert data["no_rule_fired"] is False


def test_eval_overrides_change_the_result(capsys):
    """--aggregation changes the answer at a point where rules overlap."""
    args = ["eval", str(PAPER), "--set", "zncc=0.4", "--set", "depth=1.2", "--json"]
    main(args)
    summed = json.loads(capsys.readouterr().out)["outputs"]["step"]
    main([*args, "--aggregation", "max"])
    maxed = json.loads(capsys.readouterr().out)["outputs"]["step"]
    assert summed > 0 and maxed > 0
    assert abs(summed - maxed) > 0.01


def test_eval_csv(tmp_path, capsys):
    """--csv evaluates every row; --set fills a column the CSV lacks."""
    points = tmp_path / "p.csv"
    points.write_text("zncc,note\n0.1,a\n0.92,b\n")
    assert main(["eval", str(PAPER), "--csv", str(points), "--set", "depth=0.5"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "zncc,depth,step"
    assert len(lines) == 3
    near_low = float(lines[1].split(",")[2])
    verged = float(lines[2].split(",")[2])
    assert near_low > 10 and abs(verged) < 1


def test_eval_csv_header_with_spaces(tmp_path, capsys):
    """A header written "zncc, depth" (spaces after commas) names the same columns."""
    points = tmp_path / "p.csv"
    points.write_text("zncc, depth\n0.4, 1.2\n")
    assert main(["eval", str(PAPER), "--csv", str(points)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "zncc,depth,step"
    assert main(["eval", str(PAPER), "--set", "zncc=0.4", "--set", "depth=1.2"]) == 0
    single = capsys.readouterr().out.split()[2]
    assert lines[1] == f"0.4,1.2,{single}"


def test_eval_csv_errors(tmp_path, capsys):
    """A bad CSV value and a missing column are one-line errors with the line (exit 2)."""
    points = tmp_path / "p.csv"
    points.write_text("zncc,depth\n0.1,0.5\n0.2,far\n")
    assert main(["eval", str(PAPER), "--csv", str(points)]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err == f"fuzzytune: error: {points}: line 3: column 'depth': expected a number, got 'far'"
    )
    points.write_text("zncc\n0.1\n")
    assert main(["eval", str(PAPER), "--csv", str(points)]) == 2
    assert "line 1: missing column(s) depth" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"zncc,depth\n0.1,0.5\n\xff\xfe,1\n", "invalid UTF-8 at byte 19 (line 3)"),
        (b"zncc,depth\n0.1,0.5,7\n", "line 2: 3 field(s), expected 2 (the header: zncc, depth)"),
        (b"zncc,depth\n0.1,0.5\n0.2\n", "line 3: 1 field(s), expected 2"),
        (b"zncc,depth\n0.1,nan\n", "line 2: column 'depth': expected a finite number, got 'nan'"),
        (b"zncc,depth\n0.1,-inf\n", "line 2: column 'depth': expected a finite number"),
        (b"zncc,depth\n", "no data rows after the header"),
    ],
)
def test_eval_csv_bad_files_are_one_line(tmp_path, capsys, content, needle):
    """Non-UTF-8, ragged rows, NaN/inf cells, no rows: one line naming file and line, exit 2."""
    points = tmp_path / "p.csv"
    points.write_bytes(content)
    assert main(["eval", str(PAPER), "--csv", str(points)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert err.startswith(f"fuzzytune: error: {points}: ") and needle in err


def test_eval_says_when_it_clipped(capsys):
    """An input outside its range is clipped (the file's policy) and eval says so on stderr."""
    assert main(["eval", str(PAPER), "--set", "zncc=7", "--set", "depth=1"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("step = ")
    assert captured.err.strip() == "note: clipped to the range: zncc 1x"


def test_plot_to_an_unwritable_place_is_one_line(tmp_path, capsys):
    """--out under a regular file: one line naming it, exit 2, no traceback."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["plot", str(TINY), "--out", str(blocker / "plots")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert err.startswith(f"fuzzytune: error: --out {blocker / 'plots'}: cannot write")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "znc=0.4", "--set", "depth=1"], "'znc' is not an input (did you mean 'zncc'?)"),
        (["--set", "zncc=0.4", "--set", "depth=1", "--set", "zncc=0.5"], "'zncc' is given twice"),
        (["--set", "zncc", "--set", "depth=1"], "expected NAME=VALUE"),
        (["--set", "zncc=abc", "--set", "depth=1"], "expected a number after '=', got 'abc'"),
        (["--set", "zncc=0.4"], "missing depth"),
        (["--set", "zncc=nan", "--set", "depth=1"], "fuzzytune: error:"),
    ],
)
def test_eval_bad_arguments(args, needle, capsys):
    """Bad --set values are one-line errors with exit code 2."""
    assert main(["eval", str(PAPER), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert "<rulebase>" not in err  # the messages name the rule file


def test_eval_on_a_broken_file_lists_every_error(capsys):
    """eval on a broken file prints each error line and exits 2."""
    assert main(["eval", str(INVALID / "output_in_condition.toml"), "--set", "x=1"]) == 2
    err = capsys.readouterr().err
    assert "'out' is an output" in err and "'x' is an input" in err


def test_plot_writes_pngs(tmp_path, capsys):
    """plot writes the three PNGs and prints their paths."""
    out = tmp_path / "plots"
    assert main(["plot", str(TINY), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    names = sorted(Path(p).name for p in printed)
    assert names == ["rule-table.png", "surface-out.png", "variables.png"]
    for p in printed:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("path", sorted(INVALID.glob("*.toml")), ids=lambda p: p.name)
def test_validate_catalogue_never_tracebacks(path, capsys):
    """Every broken file gives exit 0 (warnings only) or 1, with one line per problem."""
    code = main(["validate", str(path)])
    out = capsys.readouterr()
    assert code in (0, 1)
    assert "Traceback" not in out.out + out.err
    if path.name != "expected.toml":
        assert all(line.startswith(str(path)) for line in out.out.splitlines())


def test_validate_checks_tuning_specs_against_their_rule_file(tmp_path, capsys):
    """A ``*.tune.toml`` is validated as a tuning spec of the rule file beside it."""
    import shutil

    from fuzzytune.cli.main import main as cli_main

    root = Path(__file__).resolve().parents[1] / "rulebases"
    shutil.copy(root / "vergence-paper.toml", tmp_path / "v.toml")
    good = tmp_path / "v.tune.toml"
    good.write_text('[[tune.free]]\nparam = "inputs.zncc.terms.*.mean"\n')
    assert cli_main(["validate", str(good)]) == 0
    assert "ok (tuning spec of v.toml)" in capsys.readouterr().out
    good.write_text('[[tune.free]]\nparam = "inputs.zncc.terms.nothing.mean"\n')
    assert cli_main(["validate", str(good)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "v.tune.toml" in out[0] and "nothing" in out[0], out
    orphan = tmp_path / "w.tune.toml"
    orphan.write_text('[[tune.free]]\nparam = "inputs.zncc.terms.*.mean"\n')
    assert cli_main(["validate", str(orphan)]) == 1
    assert "needs its rule file beside it, w.toml" in capsys.readouterr().out


def test_rule_table_plot_lists_sentences_that_fit_no_grid():
    """Issue 12: sentence-only rule files gave an empty grid; now every rule is shown."""
    from fuzzytune.formats.toml import load_rulebase, loads_rulebase
    from fuzzytune.plots.rulebase import plot_rule_table
    from fuzzytune.rulebase.grammar import format_rule

    tipping = ROOT / "rulebases" / "tipping-tri.toml"
    rb = load_rulebase(tipping)
    fig = plot_rule_table(rb)
    listed = " ".join(t.get_text() for a in fig.axes for t in a.texts)
    for rule in rb.rules:  # the grid cell or the list below it
        assert format_rule(rule) in listed or rule.consequents[0][1] in listed
    # 1 of its 3 rules fits a grid: the minority rule would be listed under the grid, but here
    # most rules fit none, so all of them are listed as written.
    assert "as written" in fig.axes[0].get_title()
    text = tipping.read_text().replace(
        '"if service is average then tip is medium"',
        '"if service is average or quality is poor then tip is medium"',
    )
    only_or = loads_rulebase(text, "or.toml")
    fig = plot_rule_table(only_or)
    assert not any(a.images for a in fig.axes)  # no empty grid
    listed = [t.get_text() for t in fig.axes[0].texts]
    assert listed == [format_rule(r) for r in only_or.rules]
