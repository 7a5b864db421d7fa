"""The tuning report and the `fuzzytune tune` command line, on tiny recordings made here."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from _tune_helpers import F_PX, GT_DEG, line_rulebase, tune_data

from fuzzytune.cli.main import main
from fuzzytune.evaluation._params import ParamMap, parse_tune_spec
from fuzzytune.evaluation.objectives import ImitationObjective, evaluate_table, split_recordings
from fuzzytune.evaluation.report import markdown_table, write_report
from fuzzytune.evaluation.tune import optimize
from fuzzytune.formats.toml import save_rulebase
from fuzzytune.recordings.format import RecordingWriter

PNG = b"\x89PNG\r\n\x1a\n"


def _write_sweep(folder: Path, gt_deg: float) -> None:
    """A frameless sweep recording over [0, 10] deg whose ZNCC peaks at gt_deg."""
    cam = {"f_px": F_PX, "cx_px": 39.5, "cy_px": 29.5, "width_px": 80, "height_px": 60}
    meta = {
        "kind": "sweep",
        "head": {"baseline_m": 0.1, "cameras": {"left": dict(cam), "right": dict(cam)}},
        "scene": {"name": folder.name, "description": "synthetic ZNCC curve"},
        "ground_truth": {"theta_deg": [gt_deg]},
    }
    with RecordingWriter(folder, meta) as w:
        for i, th in enumerate(np.linspace(0.0, 10.0, 101)):
            z = 0.5 + 0.45 * math.exp(-((th - gt_deg) ** 2) / 2.0)
            depth = math.inf if th == 0 else 0.05 / math.tan(math.radians(th))
            w.write_step(
                {
                    "time_s": 0.04 * i,
                    "theta_left_deg": th,
                    "theta_right_deg": th,
                    "command_step_deg": -0.1,
                    "applied_step_deg": -0.1,
                    "clipped": False,
                    "zncc": z,
                    "zncc_raw": 2 * z - 1,
                    "depth_m": depth,
                }
            )


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    root = tmp_path_factory.mktemp("recs")
    _write_sweep(root / "sweep-a", GT_DEG)
    _write_sweep(root / "sweep-b", GT_DEG)
    return root


def test_split_recordings_reads_sweeps(recordings):
    """Recording folders become tuning data; without a split manifest they are train."""
    train, test = split_recordings([recordings])
    assert [d.ident for d in train] == ["sweep-a", "sweep-b"] and test == []
    assert train[0].table.ground_truth_deg == (GT_DEG,)


def test_report_files(tmp_path):
    """report.md has the table, parameters and plots; every plot is a PNG."""
    rb = line_rulebase(shift_deg=2.0, spread=0.4)
    im = ImitationObjective(rb, [tune_data("a")])
    spec = parse_tune_spec({"tune": {"free": ["outputs.step.terms.*.*"]}})
    res = optimize(ParamMap(rb, spec), im, maxiter=2, popsize=3, progress=False, polish="none")
    res.table = evaluate_table(
        {"untuned": rb, "tuned": res.rulebase},
        [tune_data("a")],
        [tune_data("t", gt_deg=5.2, split="test")],
        starts=4,
        baselines=False,
    )
    res.warnings = ["tuned: an example warning"]
    res.coverage = {"min_firing": 0.05, "before": 0.249, "after": 0.3}
    paths = write_report(res, tmp_path / "rep")
    text = Path(paths["report"]).read_text(encoding="utf-8")
    assert "| controller | split | episodes |" in text
    assert "ref5-hillclimb" not in text
    assert "`outputs.step.terms.pos.b`" in text
    assert "- tuned: an example warning" in text
    assert "rule coverage (weakest strongest-rule firing over the input ranges): 0.249" in text
    assert "- stop: " in text and "Maximum number of iterations" not in text
    for name in ("mfs_before_after", "convergence", "success_iterations"):
        assert Path(paths[name]).read_bytes()[:8] == PNG
        assert f"({name}.png)" in text
    summary = json.loads(Path(paths["result_json"]).read_text())
    assert summary["nit"] == res.nit and len(summary["table"]) == 4
    short = repr(res)  # one line, whatever the size of the rule bases and the history
    assert "\n" not in short and len(short) < 300 and short.startswith("TuneResult(")
    assert f"nfev={res.nfev}" in short


def test_markdown_table_formats_rates():
    """Rates print as percent, NaN as a dash."""
    import pandas as pd

    md = markdown_table(pd.DataFrame({"controller": ["x"], "success_rate": [0.5], "v": [np.nan]}))
    assert md.splitlines()[2] == "| x | 50.0 % | – |"


def test_cli_tune_end_to_end(recordings, tmp_path, capsys):
    """`fuzzytune tune` writes the tuned file, the report and prints the train table."""
    rulefile = tmp_path / "line.toml"
    save_rulebase(line_rulebase(shift_deg=2.0, spread=0.4), rulefile)
    spec = tmp_path / "line.tune.toml"
    spec.write_text(
        '[tune]\nobjective = "imitation"\n[[tune.free]]\nparam = "outputs.step.terms.*.*"\n',
        encoding="utf-8",
    )
    out = tmp_path / "tuned.toml"
    code = main(
        [
            "tune",
            str(rulefile),
            "--recordings",
            str(recordings),
            "--out",
            str(out),
            "--maxiter",
            "3",
            "--popsize",
            "3",
            "--starts",
            "4",
            "--report",
            str(tmp_path / "rep"),
            "--checkpoint",
            str(tmp_path / "ck" / "ck.json"),
            "--no-baselines",
            "--quiet",
        ]
    )
    text = capsys.readouterr().out
    assert code == 0
    assert out.is_file() and (tmp_path / "rep" / "report.md").is_file()
    assert (tmp_path / "ck" / "ck.json").is_file()
    assert "| untuned | train |" in text and "| tuned | train |" in text
    assert "rule coverage " in text  # Gaussian inputs: the automatic check is on
    first = text.splitlines()[0]
    before, after = (float(v) for v in first.split()[1:4:2])
    assert after <= before


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--resume"], "--resume needs --checkpoint"),
        (["--spec", "{missing}"], "tuning spec: no such file"),
        (["--spec", "{bad}"], "tune.objective: expected one of"),
    ],
)
def test_cli_errors_are_one_line(recordings, tmp_path, capsys, extra, message):
    """Bad input: exit 2 and one line on stderr naming the problem."""
    rulefile = tmp_path / "line.toml"
    save_rulebase(line_rulebase(), rulefile)
    (tmp_path / "bad.tune.toml").write_text('[tune]\nobjective = "x"\n', encoding="utf-8")
    extra = [
        e.format(missing=tmp_path / "none.tune.toml", bad=tmp_path / "bad.tune.toml") for e in extra
    ]
    argv = ["tune", str(rulefile), "--recordings", str(recordings), "--out", str(tmp_path / "o")]
    code = main(argv + extra + ["--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and message in err


@pytest.mark.parametrize(
    ("message", "want"),
    [
        ("Maximum number of iterations has been exceeded.", "whole budget of 7 generations"),
        ("Optimization terminated successfully.", "converged after 7 generations"),
        ("early stop: no improvement in 3 generations", "early stop: no improvement in 3"),
    ],
)
def test_stop_reason_is_translated(message, want):
    """SciPy's stop messages become what happened; fuzzytune's own are kept as they are."""
    from fuzzytune.evaluation.report import explain_stop

    assert want in explain_stop(message, nit=7)
