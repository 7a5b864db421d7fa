"""No command hangs (issue 21): every file a command reads, given as a FIFO (nobody writes
it) or as a file larger than any limit (sparse), ends within 15 s in one line naming the file,
never a traceback and never exit 3. One forked ``fuzzytune`` per door and kind; the fork is
killed and the test failed after 15 s.

The silent-scheduler door (``--scheduler`` at an address that accepts and stays silent) is in
``test_bad_inputs_cli.py`` (``test_a_scheduler_that_is_not_one_fails_in_one_line...``).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from _doors import FIS, PAPER, ROOT, SIM_HEAD, TIPPING, run_forked, sweep_recordings

#: Larger than every limit of docs/cli.md ("Limits on what is read"): 1 GiB + 1 MiB, sparse.
HUGE = (1 << 30) + (1 << 20)


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict[str, Path]:
    from _hardware_support import freeze_creeping

    import fuzzytune.evaluation.sweep  # noqa: F401 - inherited by the forked commands
    import fuzzytune.evaluation.tune  # noqa: F401
    import fuzzytune.hardware.loop  # noqa: F401
    import fuzzytune.plots.recording  # noqa: F401

    base = tmp_path_factory.mktemp("hangs")
    return {"creep": freeze_creeping(base / "creep.frozen.json")}


def _door(door: str, tmp: Path, world: dict[str, Path]) -> tuple[list[str], Path]:
    """``(argv, the file that is made a FIFO or huge)`` of one reading door."""
    rule = tmp / "r.toml"
    rule.write_bytes(TIPPING.read_bytes())
    if door in ("validate", "eval", "plot", "export"):
        argv = {
            "validate": ["validate", str(rule)],
            "eval": ["eval", str(rule), "--set", "quality=2", "--set", "service=3"],
            "plot": ["plot", str(rule), "--out", str(tmp / "p")],
            "export": ["export", str(rule), "--out", str(tmp / "a.json")],
        }[door]
        return argv, rule
    if door == "eval-csv":
        points = tmp / "points.csv"
        points.write_text("quality,service\n1,2\n")
        return ["eval", str(rule), "--csv", str(points)], points
    if door == "export-check":
        art = tmp / "a.json"
        shutil.copy(world["creep"], art)
        return ["export", "--check", str(art)], art
    if door.startswith("import-"):
        fmt = door.partition("-")[2]
        src = tmp / f"x.{fmt}"
        data = {"fis": FIS, "fll": ROOT / "tests" / "data" / "interchange" / "tank-crlf.fll",
                "fcl": ROOT / "tests" / "data" / "interchange" / "tipper.fcl"}[fmt]  # fmt: skip
        src.write_bytes(data.read_bytes())
        return ["import", str(src), "--out", str(tmp / "o.toml")], src
    if door == "demo":
        argv = ["demo", "--quick", "--no-apps", "--quiet", "--out", str(tmp / "d")]
        return [*argv, "--rulefile", str(rule)], rule
    if door in ("run-controller", "run-head", "head-validate"):
        ctrl = tmp / "c.json"
        shutil.copy(world["creep"], ctrl)
        head = tmp / "head.toml"
        head.write_text(
            SIM_HEAD.read_text().replace('eds = "drives/', f'eds = "{ROOT}/heads/drives/')
        )
        if door == "head-validate":
            return ["head", "validate", str(head)], head
        argv = ["run", "--controller", str(ctrl), "--head", str(head), "--no-can", "--out"]
        return [*argv, str(tmp / "run")], ctrl if door == "run-controller" else head
    # the commands that read recordings and tuning files
    paper = tmp / "vergence.toml"
    paper.write_bytes(PAPER.read_bytes())
    ds = sweep_recordings(tmp / "ds")
    sweep = ["sweep", str(paper), "--recordings", str(ds), "--out", str(tmp / "o"), "--quiet"]
    sweep += ["--starts", "1", "--no-plots", "--scheduler", "serial"]
    tune = ["tune", str(paper), "--recordings", str(ds), "--out", str(tmp / "t.toml"), "--quiet"]
    tune += ["--maxiter", "1", "--popsize", "1", "--starts", "1", "--workers", "1"]
    if door == "sweep-rulefile":
        return sweep, paper
    if door == "sweep-recording-json":
        return sweep, ds / "near" / "recording.json"
    if door == "sweep-steps-csv":
        return sweep, ds / "near" / "steps.csv"
    if door == "sweep-manifest":
        return sweep, ds / "manifest.json"
    if door == "sweep-split":
        return [*sweep, "--split", "test"], ds / "split.toml"
    if door == "tune-rulefile":
        return tune, paper
    if door == "tune-spec":
        spec = tmp / "s.tune.toml"
        spec.write_text('[tune]\nobjective = "closed-loop"\n')
        return [*tune, "--spec", str(spec)], spec
    if door == "tune-checkpoint":
        ckpt = tmp / "c.json"
        ckpt.write_text("{}\n")
        return [*tune, "--checkpoint", str(ckpt), "--resume"], ckpt
    if door == "recordings-info":
        return ["recordings", "info", str(ds / "near")], ds / "near" / "recording.json"
    if door == "recordings-list":
        return ["recordings", "list", str(ds)], ds / "manifest.json"
    assert door == "recordings-plot", door
    argv = ["recordings", "plot", str(ds / "near"), "--out", str(tmp / "p.png")]
    return argv, ds / "near" / "steps.csv"


DOORS = ["validate", "eval", "eval-csv", "plot", "export", "export-check", "import-fis",
         "import-fll", "import-fcl", "demo", "run-controller", "run-head", "head-validate",
         "sweep-rulefile", "sweep-recording-json", "sweep-steps-csv", "sweep-manifest",
         "sweep-split", "tune-rulefile", "tune-spec", "tune-checkpoint", "recordings-info",
         "recordings-list", "recordings-plot"]  # fmt: skip


@pytest.mark.parametrize("kind", ["fifo", "huge"])
@pytest.mark.parametrize("door", DOORS)
def test_no_door_hangs(tmp_path, world, door, kind):
    argv, bad = _door(door, tmp_path, world)
    bad.unlink()
    if kind == "fifo":
        os.mkfifo(bad)  # nobody ever writes it: a reader that opens it blocks forever
    else:
        with open(bad, "wb") as fh:
            fh.truncate(HUGE)
    out = tmp_path / "stdout.txt"
    code, err = run_forked(argv, tmp_path / "err.txt", out=out)
    assert "Traceback" not in err, err
    # the validators report a file they cannot read as a problem found (stdout), exit 1
    validator = door in ("validate", "head-validate")
    text = out.read_text() + err if validator else err
    assert code == 2 or (validator and code == 1), (code, text)
    lines = [ln for ln in text.splitlines() if str(bad) in ln]
    assert len(lines) == 1 or (validator and len(lines) == 2), text  # + "N problem(s)"
    needles = ("named pipe", "not a regular file") if kind == "fifo" else ("bytes",)
    assert any(n in lines[0] for n in needles), lines[0]
