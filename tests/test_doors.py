"""Every writing command against every failure kind (issue 21, "Done when"), one forked
``fuzzytune`` per cell.

Commands: ``import``, ``export`` (frozen artifact, ``--format c|fis|fll|fcl``), ``examples``,
``sweep``, ``tune`` (rule file, ``--checkpoint``, ``--report``), ``run`` (the virtual head:
simulated drives on the virtual CAN bus, or ``--no-can``), ``recordings plot``, ``demo``.

Failure kinds:

- ``input`` / ``input-symlink`` / ``input-hardlink``: the output is an input, a symbolic link
  to one, or a hard link of one (a folder output: the folder holding an input, a link to it;
  for hard links, a hard link of an input planted at a file the command writes);
- ``existing``: the output exists (an earlier run's) and ``--force`` is not given;
- ``planted-symlink``: symbolic links planted at the files the command writes, pointing at
  files outside (with ``--force`` where the command has it);
- ``sigkill`` / ``sigint``: the signal at a moment drawn by a seeded RNG over a short span,
  onto an earlier run's output;
- ``full-disk``: RLIMIT_FSIZE (``ulimit -f``) in the child, onto an earlier run's output.

Each cell asserts: every input intact (bytes and mode, links' targets too), every output file
either its old bytes or a complete new file (parsed by a reader of its kind; a recording read
back), no traceback, no exit 3, and a failure is one line naming a file. Kills may leave a
``.NAME.<random>.tmp`` beside an output (documented), nothing else may.

One earlier run per command is made once (module fixture) and copied as the old output of
the cells that need one; that run is itself the ``planted-symlink`` cell where it succeeds.
"""

from __future__ import annotations

import dataclasses
import os
import random
import shutil
import signal
import time
import zlib
from pathlib import Path

import pytest
from _doors import (
    FIS,
    PAPER,
    SIM_HEAD,
    error_line,
    fork_main,
    leftovers,
    run_forked,
    snapshot,
    sweep_recordings,
    wait,
    whole,
)

COMMANDS = [
    "import",
    "export",
    "export-c",
    "export-fis",
    "export-fll",
    "export-fcl",
    "examples",
    "sweep",
    "tune",
    "run",
    "recordings-plot",
    "demo",
]
KINDS = [
    "input",
    "input-symlink",
    "input-hardlink",
    "existing",
    "planted-symlink",
    "sigkill",
    "sigint",
    "full-disk",
]
#: How long each command may run before the signal (a moment drawn in [0.05 s, span]).
SPAN_S = {"import": 0.3, "export": 0.4, "export-c": 0.5, "export-fis": 0.3, "export-fll": 0.3,
          "export-fcl": 0.3, "examples": 0.4, "sweep": 0.6, "tune": 1.2, "run": 0.8,
          "recordings-plot": 0.5, "demo": 1.2}  # fmt: skip
#: RLIMIT_FSIZE of the full-disk cells (bytes): below the size of the first file written.
FSIZE = {"run": 4096, "export-fis": 256, "export-fll": 256, "export-fcl": 256, "sweep": 200}
OLD = b"OLD\n"


@dataclasses.dataclass
class Case:
    """One command in its own folder ``root``: what to run, what it reads and writes."""

    command: str
    root: Path
    argv: list[str]
    inputs: list[Path]
    #: the ``--out`` path: a file, or a folder for several files
    out: Path
    folder: bool
    #: every output (files or folders) below ``root``; their files are checked
    outputs: list[Path]
    force: str | None = "--force"  # the flag that allows replacing, None: none

    def without_force(self) -> list[str]:
        return [a for a in self.argv if a != self.force]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict[str, Path]:
    """Inputs shared read-only by every cell (built once), and the modules the commands import
    (imported here once: every forked child inherits them)."""
    from _hardware_support import freeze_creeping

    import fuzzytune.demo  # noqa: F401
    import fuzzytune.evaluation.sweep  # noqa: F401
    import fuzzytune.evaluation.tune  # noqa: F401
    import fuzzytune.export.c  # noqa: F401
    import fuzzytune.formats.fcl  # noqa: F401
    import fuzzytune.formats.fis  # noqa: F401
    import fuzzytune.formats.fll  # noqa: F401
    import fuzzytune.hardware.loop  # noqa: F401
    import fuzzytune.plots.recording  # noqa: F401
    import fuzzytune.plots.sweep  # noqa: F401
    import fuzzytune.sim.head_cameras  # noqa: F401

    base = tmp_path_factory.mktemp("world")
    ds = sweep_recordings(base / "ds")
    creep = freeze_creeping(base / "ctrl" / "creep.frozen.json")
    from fuzzytune.formats.fis import fis_to_toml

    tipper = base / "tipper.toml"
    tipper.write_text(fis_to_toml(FIS))
    return {"ds": ds, "rec": ds / "near", "creep": creep, "tipper": tipper, "base": base}


def make_case(command: str, root: Path, world: dict[str, Path]) -> Case:
    """The command's arguments with every path inside ``root`` (inputs copied there where
    they are small; the dataset is shared and checked too)."""
    root.mkdir(parents=True, exist_ok=True)
    inp = root / "in"
    inp.mkdir(exist_ok=True)
    if command == "import":
        src = inp / "tipper.fis"
        src.write_bytes(FIS.read_bytes())
        out = root / "out.toml"
        return Case(command, root, ["import", str(src), "--out", str(out), "--force"], [src],
                    out, False, [out])  # fmt: skip
    if command.startswith("export"):
        rule = inp / "tipping.toml"  # imported from tipper.fis: every format can hold it
        rule.write_bytes(world["tipper"].read_bytes())
        fmt = command.partition("-")[2] or "frozen"
        coarse = ["--max-error-rel", "0.02"]  # a small table: the doors, not the accuracy
        if fmt == "c":
            out = root / "c"
            argv = ["export", str(rule), "--format", "c", "--out", str(out), "--name", "tip"]
            argv += coarse
            return Case(command, root, [*argv, "--force"], [rule], out, True, [out])
        out = root / f"out.{'json' if fmt == 'frozen' else fmt}"
        argv = ["export", str(rule), "--format", fmt, "--out", str(out), "--force"]
        if fmt == "fcl":  # its Gaussian terms as point lists
            argv += ["--approximate-terms", "0.01"]
        elif fmt == "frozen":
            argv += coarse
        return Case(command, root, argv, [rule], out, False, [out])
    if command == "examples":
        from fuzzytune.resources import EXAMPLE_FOLDERS, examples_root

        out = root / "ex"
        inputs = [examples_root() / f for f in EXAMPLE_FOLDERS]
        return Case(command, root, ["examples", str(out), "--force"], inputs, out, True, [out])
    if command == "recordings-plot":
        out = root / "p.png"
        argv = ["recordings", "plot", str(world["rec"]), "--out", str(out), "--force"]
        return Case(command, root, argv, [world["rec"]], out, False, [out])
    if command == "run":
        ctrl = inp / "creep.frozen.json"
        ctrl.write_bytes(world["creep"].read_bytes())
        out = root / "run"
        argv = ["run", "--controller", str(ctrl), "--head", str(SIM_HEAD), "--arm", "--steps",
                "6", "--start-deg", "1", "--no-can", "--out", str(out)]  # fmt: skip
        return Case(command, root, argv, [ctrl, SIM_HEAD], out, True, [out], force=None)
    rule = inp / "vergence.toml"
    rule.write_bytes(PAPER.read_bytes())
    if command == "sweep":
        out = root / "o"
        argv = ["sweep", str(rule), "--recordings", str(world["ds"]), "--out", str(out),
                "--starts", "1", "--quiet", "--aggregation", "max", "--defuzzification",
                "centroid", "--scheduler", "serial", "--no-baselines"]  # fmt: skip
        return Case(command, root, argv, [rule, world["ds"]], out, True, [out], force=None)
    if command == "tune":
        # a sibling spec that frees 3 parameters: a few evaluations, a real report
        spec = inp / "vergence.tune.toml"
        spec.write_text('[tune]\nobjective = "closed-loop"\n\n[[tune.free]]\nparam = '
                        '"inputs.zncc.terms.*.mean"\n')  # fmt: skip
        out, rep, ckpt = root / "tuned.toml", root / "rep", root / "ckpt.json"
        argv = ["tune", str(rule), "--recordings", str(world["ds"]), "--out", str(out),
                "--force", "--report", str(rep), "--checkpoint", str(ckpt), "--maxiter", "1",
                "--popsize", "1", "--starts", "1", "--workers", "1", "--quiet",
                "--no-baselines", "--polish", "none"]  # fmt: skip
        return Case(command, root, argv, [rule, spec, world["ds"]], out, False, [out, rep, ckpt])
    assert command == "demo"
    out = root / "demo"
    argv = ["demo", "--quick", "--paper-only", "--no-apps", "--quiet", "--workers", "1",
            "--out", str(out), "--rulefile", str(rule)]  # fmt: skip
    return Case(command, root, argv, [rule], out, True, [out], force=None)


# --- the checks -------------------------------------------------------------------------------


def check_outputs(case: Case, old: dict[str, tuple[str, int]], *, tmp_ok: bool) -> None:
    """Every output file is its old self or complete; a recording reads back whole."""
    for top in case.outputs:
        files = sorted(top.rglob("*")) if top.is_dir() else [top]
        for p in files:
            if p.is_symlink() or not p.is_file():
                continue
            if p.name.endswith(".tmp") and p.name.startswith("."):
                assert tmp_ok, f"{p}: a temporary file was left behind"
                continue
            if snapshot([p]).get(str(p)) == old.get(str(p)):
                continue  # the old file, untouched
            if p.name == "steps.csv" or p.parent.name == "frames":
                continue  # read back below, as a recording
            if case.command == "examples":  # a copy: the whole example file
                from fuzzytune.resources import examples_root

                assert p.read_bytes() == (examples_root() / p.relative_to(top)).read_bytes(), p
                continue
            whole(p)
    if case.command == "run" and (case.out / "recording" / "recording.json").exists():
        from fuzzytune.recordings.format import read_recording

        rec = read_recording(case.out / "recording")
        raw = (case.out / "recording" / "steps.csv").read_bytes()
        assert raw.endswith(b"\n") and len(rec.steps) == raw.count(b"\n") - 1


def check_failure_line(case: Case, code: int, err: str) -> str:
    """A failure is exit 2 and one line naming a file of the case."""
    assert code == 2, (code, err)
    line = error_line(err)
    named = [str(case.root), *map(str, case.inputs)]
    assert any(n in line for n in named), line
    return line


def seed_old_output(case: Case, prepared: Case | None) -> dict[str, tuple[str, int]]:
    """Copy the prepared earlier run's outputs into ``case`` (the old output); its snapshot."""
    if prepared is None:
        return {}
    for src_top, dst_top in zip(prepared.outputs, case.outputs, strict=True):
        if src_top.is_dir():
            shutil.copytree(src_top, dst_top, symlinks=True, dirs_exist_ok=True)
        elif src_top.exists():
            shutil.copy2(src_top, dst_top)
    return snapshot([p for p in case.outputs if p.exists()])


def plant_links(case: Case, victims: Path) -> list[Path]:
    """Symbolic links at the files ``case`` writes, each to a file in ``victims``."""
    victims.mkdir(exist_ok=True)
    places: list[Path] = []
    if not case.folder:
        places.append(case.out)
    if case.command == "export-c":
        places += [case.out / n for n in ("tip.h", "tip.c", "tip.frozen.json")]
    elif case.command == "examples":
        places += [case.out / "heads" / "sim-head.toml", case.out / "rulebases" / "tank.toml"]
    elif case.command == "sweep":
        places += [case.out / n for n in ("episodes.csv", "ranking.csv", "heatmap.png")]
    elif case.command == "tune":
        rep = case.outputs[1]
        places += [case.outputs[2], rep / "report.md", rep / "result.json", rep / "convergence.png"]
    links = []
    for i, place in enumerate(places):
        victim = victims / f"victim-{i}.txt"
        victim.write_bytes(b"precious\n")
        place.parent.mkdir(parents=True, exist_ok=True)
        place.symlink_to(victim)
        links.append(place)
    return links


@pytest.fixture(scope="module")
def prepared(world) -> dict[str, dict]:
    """One earlier run of every command (the old output of the later cells). Where the
    command writes through ``--force`` into links planted at its files, this run is the
    ``planted-symlink`` cell: its code, stderr, links and victims are kept for that test."""
    runs: dict[str, dict] = {}
    for command in COMMANDS:
        root = world["base"] / f"prep-{command}"
        case = make_case(command, root, world)
        entry: dict = {"case": case}
        if command in ("run", "demo"):  # see test_planted_symlinks_in_run_and_demo
            if command == "run":
                code, err = run_forked(case.argv, root / "err.txt", timeout_s=60)
                assert code == 0, err
            else:  # a fake earlier report: the demo's full run takes a minute
                (case.out / "sweep").mkdir(parents=True)
                (case.out / "index.html").write_text("<html>old</html>\n")
                (case.out / "summary.json").write_text("{}\n")
                (case.out / "sweep" / "ranking.csv").write_text("a,b\n1,2\n")
        else:
            before = snapshot(case.inputs)
            links = plant_links(case, root / "victims")
            # a full run (not a hang check: the no-hang doors have their own tests)
            code, err = run_forked(case.argv, root / "err.txt", timeout_s=60)
            entry.update(code=code, err=err, links=links, inputs_before=before)
        runs[command] = entry
    return runs


def _fresh(command: str, tmp_path: Path, world: dict) -> Case:
    return make_case(command, tmp_path / "case", world)


def _input_target(case: Case, kind: str) -> tuple[Path, str]:
    """The output path of an ``input*`` cell and the refusal expected in its line."""
    real = case.inputs[0]
    if case.folder:
        real = real.parent if real.is_file() else real
    if kind == "input-symlink":
        alias = case.root / f"alias-{real.name}"
        alias.symlink_to(real, target_is_directory=real.is_dir())
        real = alias
    if case.command == "recordings-plot":  # an image inside the recording
        real = real / "frames" / "x.png"
    return real, "input"


def _replace_out(argv: list[str], old: Path, new: Path) -> list[str]:
    return [str(new) if a == str(old) else a for a in argv]


# --- the matrix -------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("command", COMMANDS)
def test_door(tmp_path, world, prepared, command, kind):
    if kind == "planted-symlink":
        _planted(prepared, command, tmp_path, world)
        return
    case = _fresh(command, tmp_path, world)
    err_file = tmp_path / "err.txt"
    before = snapshot(case.inputs)
    if kind in ("input", "input-symlink"):
        target, needle = _input_target(case, kind)
        argv = _replace_out(case.argv, case.out, target)
        code, err = run_forked(argv, err_file)
        line = check_failure_line(case, code, err)
        assert needle in line and str(target) in line, line
        assert snapshot(case.inputs) == before
        return
    if kind == "input-hardlink":
        _hardlink_cell(case, err_file, before)
        return
    old = seed_old_output(case, prepared[command]["case"])
    if kind == "existing":
        _existing_cell(case, err_file, before, old)
        return
    if kind == "full-disk":
        argv = case.argv if command != "run" else _fresh_run_out(case, steps="400")
        stdout = tmp_path / "out.txt"
        code, err = run_forked(argv, err_file, fsize=FSIZE.get(command, 1024), out=stdout)
        if command == "run":  # the loop stops in order (head halted): its reason, exit 1
            assert code == 1 and "Traceback" not in err, (code, err)
            line = stdout.read_text().splitlines()[0]
            assert line.startswith(f"stopped: {case.out / 'recording' / 'steps.csv'}: "), line
            from fuzzytune.recordings.format import read_recording

            kept = len(read_recording(case.out / "recording").steps)
            assert "File too large" in line and f"{kept} rows kept, none torn" in line, line
        else:
            line = check_failure_line(case, code, err)
        assert "File too large" in line and ".tmp" not in line, line
        assert snapshot(case.inputs) == before
        check_outputs(case, old, tmp_ok=False)
        assert not leftovers(case.root), leftovers(case.root)
        if command != "run":  # the named file is a real output; the old ones are kept
            named = Path(line.removeprefix("fuzzytune: error: ").split(":")[0])
            assert any(named == o or o in named.parents for o in case.outputs), line
        return
    # sigkill / sigint at a moment drawn by a seeded RNG
    rng = random.Random(zlib.crc32(f"{command}-{kind}".encode()))
    delay = rng.uniform(0.05, SPAN_S[command])
    argv = case.argv if command != "run" else _fresh_run_out(case, steps="100000")
    out_file = case.root / "stdout.txt"
    pid = fork_main(argv, err_file, out=out_file)
    time.sleep(delay)
    os.kill(pid, signal.SIGKILL if kind == "sigkill" else signal.SIGINT)
    code = wait(pid)
    err = err_file.read_text()
    where = f"{command} {kind} after {delay:.2f} s"
    assert "Traceback" not in err, (where, err)
    if kind == "sigkill":
        assert code in (-9, 0), (where, code, err)
    else:
        assert code in (130, 0), (where, code, err)
        if code == 130 and command == "run" and not err.strip():
            # inside the loop Ctrl-C is the loop's controlled stop: the head is halted and
            # the reason printed on stdout (docs/robot.md; test_hardware_loop's Ctrl-C test)
            assert "interrupted (Ctrl-C or SIGTERM): head stopped" in out_file.read_text(), where
        elif code == 130:
            assert err.strip().splitlines()[-1] == "fuzzytune: interrupted", (where, err)
    assert snapshot(case.inputs) == before, where
    check_outputs(case, old, tmp_ok=kind == "sigkill")
    if command == "demo" and code != 0:  # the earlier report, every file, or a whole new one
        assert snapshot([p for p in case.outputs if p.exists()]) == old, where
        if kind == "sigint":
            assert not leftovers(case.root), (where, leftovers(case.root))


def _fresh_run_out(case: Case, steps: str | None = None) -> list[str]:
    """``run`` never writes into an earlier run's folder: a new ``--out`` beside it."""
    new = case.root / "run2"
    case.outputs.append(new)
    argv = _replace_out(case.argv, case.out, new)
    case.out = new
    if steps is not None:
        argv[argv.index("--steps") + 1] = steps
    return argv


def _hardlink_cell(case: Case, err_file: Path, before: dict) -> None:
    """A hard link of an input at the output path (a file output: refused), or at a file the
    command writes in its folder (replaced by a new file: the input keeps its bytes)."""
    first = case.inputs[0]
    src = first if first.is_file() else first / "recording.json"
    if case.command == "examples":
        src = first / "tank.toml"  # rulebases/ of the example files
        place = case.out / "rulebases" / "tank.toml"
    elif not case.folder:
        place = case.out
    else:
        place = {
            "export-c": case.out / "tip.h",
            "sweep": case.out / "ranking.csv",
            "run": case.out / "recording" / "steps.csv",
            "demo": case.out / "index.html",
        }[case.command]
    place.parent.mkdir(parents=True, exist_ok=True)
    os.link(src, place)
    argv = case.argv
    if case.command == "demo":  # the clean-up is where the demo meets the link: stop there
        bad = case.root / "in" / "bad.toml"
        bad.write_text("name = 'x'\n")
        argv = [str(bad) if a == str(case.inputs[0]) else a for a in argv]
    if case.command == "sweep":  # the tables meet the link; the plots are other cells'
        argv = [*argv, "--no-plots"]
    code, err = run_forked(argv, err_file)
    if case.command == "run":
        line = check_failure_line(case, code, err)
        assert "already holds a recording" in line, line
    elif case.command == "demo":  # a failed run leaves the folder as it was, the link too
        check_failure_line(case, code, err)
        assert place.stat().st_ino == src.stat().st_ino
    elif code == 2:  # refused: the output is the input's inode
        line = check_failure_line(case, code, err)
        assert f"{place}: " in line and "is an input" in line, line
    else:  # replaced by a new file (renamed over the link): the input keeps its bytes
        assert code == 0, err
        assert place.stat().st_nlink == 1  # a new file, not the input's inode
        if case.command != "examples":
            whole(place)
    assert snapshot(case.inputs) == before
    assert snapshot([src])[str(src)] == before[str(src)]


def _existing_cell(case: Case, err_file: Path, before: dict, old: dict) -> None:
    """No ``--force``: a file output, an example or C file that exists, a recording, an old
    CAN log are refused (old output byte for byte); ``sweep``/``demo`` replace their own files
    by design (docs/cli.md) — whole new files, or for the demo (stopped by a rule file that
    does not validate) the earlier report untouched: it takes the folder's place only whole."""
    argv = case.without_force()
    if case.command == "sweep":  # the tables are replaced whole; the plots are other cells'
        argv = [*argv, "--no-plots"]
    if case.command == "demo":
        bad = case.root / "in" / "bad.toml"
        bad.write_text("name = 'x'\n")
        argv = [str(bad) if a == str(case.inputs[0]) else a for a in argv]
    code, err = run_forked(argv, err_file)
    assert snapshot(case.inputs) == before
    if case.command == "sweep":
        assert code == 0, err
        check_outputs(case, old, tmp_ok=False)
        return
    line = check_failure_line(case, code, err)
    if case.command == "demo":
        assert str(case.root / "in" / "bad.toml") in line, line
        assert snapshot([p for p in case.outputs if p.exists()]) == old
        assert not leftovers(case.root), leftovers(case.root)
        return
    needle = "already holds a recording" if case.command == "run" else "--force"
    assert needle in line, line
    assert snapshot([p for p in case.outputs if p.exists()]) == old


def _planted(prepared: dict, command: str, tmp_path: Path, world: dict) -> None:
    if command in ("run", "demo"):
        _planted_run_or_demo(command, tmp_path, world)
        return
    entry = prepared[command]
    case: Case = entry["case"]
    code, err = entry["code"], entry["err"]
    assert "Traceback" not in err, err
    assert code == 0, err
    assert snapshot(case.inputs) == entry["inputs_before"]
    for link in entry["links"]:
        assert link.is_file() and not link.is_symlink(), link
        whole(link)
    victims = case.root / "victims"
    assert all(v.read_bytes() == b"precious\n" for v in victims.iterdir())
    check_outputs(case, {}, tmp_ok=False)


def _planted_run_or_demo(command: str, tmp_path: Path, world: dict) -> None:
    """``run``: a link at ``OUT/recording`` (to an empty folder) or at ``OUT/can.log`` is
    refused, nothing written through it; a demo that fails leaves an earlier run's folder,
    its links included, as it was (a complete one replaces it, links removed as links:
    tests/test_files.py)."""
    case = _fresh(command, tmp_path, world)
    before = snapshot(case.inputs)
    victim_dir = tmp_path / "victim-dir"
    victim_dir.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_bytes(b"precious\n")
    case.out.mkdir()
    argv = case.argv
    if command == "run":
        (case.out / "recording").symlink_to(victim_dir, target_is_directory=True)
    else:
        (case.out / "sweep").symlink_to(victim_dir, target_is_directory=True)
        (victim_dir / "keep.csv").write_text("keep\n")
        (case.out / "index.html").symlink_to(victim)
        bad = case.root / "in" / "bad.toml"
        bad.write_text("name = 'x'\n")
        argv = [str(bad) if a == str(case.inputs[0]) else a for a in argv]
    code, err = run_forked(argv, tmp_path / "err.txt")
    line = check_failure_line(case, code, err)
    assert victim.read_bytes() == b"precious\n"
    if command == "run":
        assert "symbolic link" in line and str(case.out / "recording") in line, line
        assert list(victim_dir.iterdir()) == []
        # the CANopen head's log: a link at OUT/can.log is refused too
        (case.out / "recording").unlink()
        (case.out / "can.log").symlink_to(victim)
        code, err = run_forked([a for a in argv if a != "--no-can"], tmp_path / "err2.txt")
        line = check_failure_line(case, code, err)
        assert str(case.out / "can.log") in line, line
        assert not (case.out / "recording").exists()
    else:
        assert [p.name for p in victim_dir.iterdir()] == ["keep.csv"]
        assert (case.out / "sweep").is_symlink() and (case.out / "index.html").is_symlink()
    assert victim.read_bytes() == b"precious\n"
    assert snapshot(case.inputs) == before
