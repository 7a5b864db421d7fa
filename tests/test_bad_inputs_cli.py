"""The command line under bad inputs (issue 11 catalogue) and its conventions (issue 12 item 5).

Families:
- every file the CLI reads, given as a device, a FIFO, a folder, UTF-16/32, invalid UTF-8, NUL
  bytes, 100 000 levels of nesting or more bytes than its limit: one line naming the file, exit
  != 0, no traceback;
- outputs onto inputs (the file itself, a symlink or hard link to it, a file inside an input
  folder, a folder around an input) and existing outputs without ``--force``: refused before
  any work, the input byte-for-byte unchanged;
- any exception inside a command (ours, the OS's, MemoryError, RecursionError, a bug, Ctrl-C):
  one line and exit 2/3/130, the traceback only with ``--debug``;
- ``--json`` prints exactly one JSON document on stdout (parsed here), ``-`` reads stdin,
  ``--help`` shows defaults.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _doors import FIS, alive, children, cmdline, fork_main, sweep_recordings, wait

from fuzzytune.cli import main as cli_main
from fuzzytune.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
TIPPING = ROOT / "rulebases" / "tipping-tri.toml"
PAPER = ROOT / "rulebases" / "vergence-paper.toml"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def rule(tmp_path) -> Path:
    path = tmp_path / "mine.toml"
    path.write_bytes(TIPPING.read_bytes())
    return path


# --- every reader: special files, encodings, depth, size ------------------------------------


def _bad_file(tmp_path: Path, family: str) -> Path:
    path = tmp_path / f"bad-{family}.toml"
    if family == "device":
        if not os.path.exists("/dev/zero"):
            pytest.skip("no /dev/zero")
        return Path("/dev/zero")
    if family == "fifo":
        os.mkfifo(path)
    elif family == "folder":
        path.mkdir()
    elif family == "utf16":
        path.write_bytes('name = "x"\n'.encode("utf-16"))
    elif family == "utf32":
        path.write_bytes('name = "x"\n'.encode("utf-32"))
    elif family == "latin1":
        path.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    elif family == "nul":
        path.write_bytes(b'name = "x"\n\0\n')
    elif family == "deep-array":
        path.write_bytes(b"a = " + b"[" * 100_000 + b"]" * 100_000 + b"\n")
    elif family == "deep-table":
        path.write_bytes(b"a = " + b"{b = " * 50_000 + b"1" + b"}" * 50_000 + b"\n")
    elif family == "dotted":
        path.write_bytes(b"a" + b".a" * 5000 + b" = 1\n")
    elif family == "empty":
        path.write_bytes(b"")
    return path


FAMILIES = [
    "device",
    "fifo",
    "folder",
    "utf16",
    "utf32",
    "latin1",
    "nul",
    "deep-array",
    "deep-table",
    "dotted",
    "empty",
]

NEEDLES = {
    "device": "is a device",
    "fifo": "named pipe",
    "folder": "is a directory",
    "utf16": "UTF-16-LE",
    "utf32": "UTF-32-LE",
    "latin1": "invalid UTF-8 at byte 11 (line 1)",
    "nul": "NUL byte at byte 11 (line 2)",
    "deep-array": "nested more than",
    "deep-table": "nested more than",
    "dotted": "nested",
    "empty": "",
}


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("command", ["validate", "eval", "plot", "export", "tune-spec", "tune"])
def test_every_reader_refuses_bad_files_in_one_line(tmp_path, capsys, family, command):
    bad = _bad_file(tmp_path, family)
    out = tmp_path / "out"
    if command == "tune-spec":  # a tuning spec beside a good rule file
        spec = tmp_path / "good.tune.toml"
        (tmp_path / "good.toml").write_bytes(TIPPING.read_bytes())
        if bad.is_dir():
            spec.mkdir()
        elif family in ("device", "fifo"):
            spec.symlink_to(bad)
        else:
            spec.write_bytes(bad.read_bytes())
        bad = spec
        argv = ["validate", str(spec)]
    elif command == "tune":
        (tmp_path / "recs").mkdir()
        argv = ["tune", str(TIPPING), "--spec", str(bad), "--recordings", str(tmp_path / "recs")]
        argv += ["--out", str(out / "t.toml")]
    else:
        argv = {
            "validate": ["validate", str(bad)],
            "eval": ["eval", str(bad), "--set", "quality=1"],
            "plot": ["plot", str(bad), "--out", str(out)],
            "export": ["export", str(bad), "--out", str(out / "a.json")],
        }[command]
    code = main(argv)
    captured = capsys.readouterr()
    assert code != 0
    # validate prints its findings on stdout (exit 1); everything else is one stderr line.
    text = captured.out if command in ("validate", "tune-spec") else captured.err
    if command in ("validate", "tune-spec"):
        assert "Traceback" not in captured.err
        text = "\n".join(line for line in text.splitlines() if "warning" not in line)
    assert "Traceback" not in text
    lines = text.strip().splitlines()
    if family in ("empty", "dotted") and command != "tune-spec" and command != "tune":
        # a rule file lists every problem, one line each (missing tables, unknown key 'a')
        assert all(str(bad) in line for line in lines), text
        return
    line = _one_line(text)
    assert str(bad) in line and len(lines) == 1
    assert NEEDLES[family] in line


def test_oversized_rule_file_is_refused_before_reading(tmp_path, capsys, monkeypatch):
    import fuzzytune.formats.toml as ftoml

    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(ftoml.MAX_RULEFILE_BYTES + 1)  # sparse: no time, no disk
    assert main(["eval", str(big), "--set", "x=1"]) == 2
    assert "expected at most 67108864 bytes" in _one_line(capsys.readouterr().err)


def test_artifact_check_refuses_special_and_huge_files(tmp_path, capsys):
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:
        fh.truncate(2 * 1024**3)
    for path, needle in ((big, "expected at most"), (tmp_path, "is a directory")):
        assert main(["export", "--check", str(path)]) == 2
        assert needle in _one_line(capsys.readouterr().err)


def test_checkpoint_families_are_one_line(tmp_path):
    from fuzzytune.errors import TuneError
    from fuzzytune.evaluation.tune import _read_checkpoint

    good = {
        "format": "fuzzytune-tune-checkpoint/1",
        "spec_hash": "h",
        "population": [[0.0, 1.0]] * 5,
        "nit": 1,
        "nfev": 10,
        "history": [{"nit": 1.0, "best": 0.5}],
        "rng_state": {
            "bit_generator": "PCG64",
            "state": {"state": 1, "inc": 3},
            "has_uint32": 0,
            "uinteger": 0,
        },
    }
    cases = {
        "deep": (b"[" * 100_000, "nested more than 16"),
        "utf16": ("{}".encode("utf-16"), "UTF-16-LE"),
        "huge-int": (json.dumps({**good, "nit": 10**30}).encode(), "nit: expected an integer"),
        "bad-pop": (json.dumps({**good, "population": [["a", 1]] * 5}).encode(), "population"),
        "bad-rng": (json.dumps({**good, "rng_state": {"bit_generator": "MT"}}).encode(), "PCG64"),
        "bad-history": (json.dumps({**good, "history": [{"nit": "x"}]}).encode(), "history[0]"),
    }
    path = tmp_path / "ck.json"
    path.write_text(json.dumps(good))
    assert _read_checkpoint(path, "h", 2)["nit"] == 1
    for name, (data, needle) in cases.items():
        path.write_bytes(data)
        with pytest.raises(TuneError) as err:
            _read_checkpoint(path, "h", 2)
        assert needle in str(err.value) and "\n" not in str(err.value), name


# --- outputs never replace inputs ------------------------------------------------------------


def test_export_onto_its_rule_file_or_a_link_to_it_is_refused(tmp_path, capsys, rule):
    before = _digest(rule)
    (tmp_path / "link.json").symlink_to(rule)
    os.link(rule, tmp_path / "hard.json")
    for out in (rule, tmp_path / "link.json", tmp_path / "hard.json"):
        assert main(["export", str(rule), "--out", str(out), "--force"]) == 2
        assert "is an input" in _one_line(capsys.readouterr().err)
    assert _digest(rule) == before


def test_tune_onto_its_inputs_is_refused_before_any_work(tmp_path, capsys, rule):
    rec = tmp_path / "recs"
    rec.mkdir()
    spec = tmp_path / "mine.tune.toml"
    spec.write_text('[tune]\nfree = ["inputs.quality.terms.*.*"]\n')
    before = {p: _digest(p) for p in (rule, spec)}
    base = ["tune", str(rule), "--recordings", str(rec)]
    cases = [
        (["--out", str(rule)], "is an input"),
        (["--out", str(spec)], "is an input"),
        (["--out", str(rec / "t.toml")], "inside the input folder"),
        (["--out", str(tmp_path / "t.toml"), "--checkpoint", str(rule)], "is an input"),
        (["--out", str(tmp_path / "t.toml"), "--report", str(tmp_path)], "contains the input"),
    ]
    for extra, needle in cases:
        assert main([*base, *extra, "--force"]) == 2
        assert needle in _one_line(capsys.readouterr().err)
    from fuzzytune.cli.cmd_tune import _check_outputs
    from fuzzytune.errors import TuneError

    rep = tmp_path / "rep"

    def ns(out: Path, checkpoint: Path | None = None) -> argparse.Namespace:
        return argparse.Namespace(
            rulefile=str(rule), spec=None, recordings=[str(rec)], out=str(out), force=False,
            checkpoint=str(checkpoint) if checkpoint else None, report=str(rep),
        )  # fmt: skip

    _check_outputs(ns(rep / "tuned.toml", rep / "ck.json"))  # beside the report: fine
    for args in (ns(rep / "report.md"), ns(tmp_path / "t.toml", rep / "result.json")):
        with pytest.raises(TuneError, match="the report in .* writes a file of this name"):
            _check_outputs(args)
    existing = tmp_path / "old.toml"
    existing.write_text("keep")
    assert main([*base, "--out", str(existing)]) == 2
    assert "exists; pass --force" in _one_line(capsys.readouterr().err)
    assert existing.read_text() == "keep"
    assert {p: _digest(p) for p in before} == before


def test_recordings_plot_never_writes_into_the_recording(tmp_path, capsys):
    root = sweep_recordings(tmp_path / "ds")
    rec = root / "near"
    before = {p: _digest(p) for p in rec.rglob("*") if p.is_file()}
    for out in (rec / "steps.csv", rec / "plot.png", rec):
        assert main(["recordings", "plot", str(rec), "--out", str(out), "--force"]) == 2
        assert "input" in _one_line(capsys.readouterr().err)
    assert {p: _digest(p) for p in rec.rglob("*") if p.is_file()} == before
    out = tmp_path / "zncc"  # no suffix: .png is added, and the printed name is the real one
    assert main(["recordings", "plot", str(rec), "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["file"] == str(out) + ".png" and Path(doc["file"]).stat().st_size > 0
    assert main(["recordings", "plot", str(rec), "--out", str(out) + ".png"]) == 2
    assert "exists; pass --force" in _one_line(capsys.readouterr().err)


def test_sweep_and_plot_folders_never_hold_or_sit_in_inputs(tmp_path, capsys, rule):
    root = sweep_recordings(tmp_path / "ds")
    cases = [
        (["sweep", str(rule), "--recordings", str(root), "--out", str(root / "o")], "inside"),
        (["sweep", str(rule), "--recordings", str(root), "--out", str(tmp_path)], "contains"),
        (["plot", str(rule), "--out", str(tmp_path)], "contains the input"),
        (["plot", str(rule), "--out", str(rule)], "is an input"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2
        assert needle in _one_line(capsys.readouterr().err)


# --- one rule for every exception ------------------------------------------------------------


@pytest.mark.parametrize(
    ("exc", "code", "needle"),
    [
        (OSError(28, "No space left on device", "/x/out.json"), 2, "/x/out.json: No space left"),
        (MemoryError(), 3, "out of memory"),
        (RecursionError("maximum recursion depth exceeded"), 3, "nested too deeply"),
        (ValueError("Value does not fit"), 3, "internal error: ValueError: Value does not fit"),
        (KeyError("k"), 3, "internal error: KeyError"),
        (KeyboardInterrupt(), 130, "interrupted"),
    ],
)
def test_no_exception_reaches_the_user_as_a_traceback(monkeypatch, capsys, exc, code, needle):
    def boom(args: argparse.Namespace) -> int:
        raise exc

    import fuzzytune.cli.cmd_rulebase as cmd

    monkeypatch.setattr(cmd, "run_validate", boom)
    assert main(["validate", str(TIPPING)]) == code
    assert needle in _one_line(capsys.readouterr().err)
    with pytest.raises(type(exc)):
        main(["validate", str(TIPPING), "--debug"])  # --debug after the command works too


def test_interrupt_while_importing_the_commands_exits_130(monkeypatch, capsys):
    def interrupted() -> argparse.ArgumentParser:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_main, "build_parser", interrupted)
    assert main(["validate", "x"]) == 130
    assert capsys.readouterr().err.strip() == "fuzzytune: interrupted"


def test_python_m_fuzzytune_turns_an_interrupt_into_130(tmp_path):
    """A real process: SIGINT raised inside a command exits 130 with one line."""
    code = (
        "import signal, sys\n"
        "import fuzzytune.cli.cmd_rulebase as c\n"
        "def f(a):\n    signal.raise_signal(signal.SIGINT)\n"
        "c.run_validate = f\n"
        "from fuzzytune.cli.main import entry\n"
        "sys.argv = ['fuzzytune', 'validate', 'x.toml']\n"
        "entry()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert proc.returncode == 130 and proc.stderr.strip() == "fuzzytune: interrupted"


# --- conventions: --json on stdout, '-' for stdin, defaults in --help ------------------------


def _json_stdout(capsys, argv: list[str], code: int = 0) -> object:
    assert main(argv) == code
    captured = capsys.readouterr()
    return json.loads(captured.out)  # nothing but the document on stdout


def test_json_on_every_reporting_command(tmp_path, capsys, rule):
    root = sweep_recordings(tmp_path / "ds")
    doc = _json_stdout(capsys, ["validate", "--json", str(rule), str(PAPER)])
    assert [f["ok"] for f in doc["files"]] == [True, True] and doc["errors"] == 0
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    doc = _json_stdout(capsys, ["validate", "--json", str(bad)], code=1)
    assert doc["failed"] == 1 and doc["files"][0]["issues"][0]["severity"] == "error"
    doc = _json_stdout(
        capsys, ["eval", str(rule), "--set", "quality=2", "--set", "service=3", "--json"]
    )
    assert doc["outputs"]["tip"] > 0
    doc = _json_stdout(capsys, ["plot", str(rule), "--out", str(tmp_path / "p"), "--json"])
    assert all(Path(f).is_file() for f in doc["files"])
    art = tmp_path / "a.json"
    doc = _json_stdout(
        capsys, ["export", str(rule), "--out", str(art), "--json", "--max-error-deg", "0.5"]
    )
    assert doc["artifact"] == str(art) and doc["max_error"] <= 0.5
    doc = _json_stdout(capsys, ["export", "--check", str(art), "--json", "--points", "500"])
    assert doc["ok"] is True
    doc = _json_stdout(capsys, ["recordings", "info", str(root / "near"), "--json"])
    assert doc["steps"] == 41
    doc = _json_stdout(capsys, ["recordings", "list", str(root), "--json"])
    assert sorted(r["name"] for r in doc["recordings"]) == ["far", "near"]
    sweep = [
        "sweep",
        str(PAPER),
        "--recordings",
        str(root),
        "--starts",
        "2",
        "--aggregation",
        "max",
        "--defuzzification",
        "centroid",
        "--no-baselines",
        "--no-plots",
        "--scheduler",
        "serial",
        "--out",
        str(tmp_path / "sw"),
        "--json",
    ]
    doc = _json_stdout(capsys, sweep)
    assert doc["episodes"] == 4
    tuned = tmp_path / "tuned.toml"
    spec = tmp_path / "one.tune.toml"  # 3 free parameters, serial: the JSON is what is checked
    spec.write_text('[tune]\nobjective = "closed-loop"\n\n[[tune.free]]\nparam = '
                    '"inputs.zncc.terms.*.mean"\n')  # fmt: skip
    tune = ["tune", str(PAPER), "--recordings", str(root), "--out", str(tuned), "--maxiter", "1",
            "--popsize", "2", "--starts", "2", "--no-baselines", "--polish", "none", "--quiet",
            "--json", "--spec", str(spec), "--workers", "1"]  # fmt: skip
    doc = _json_stdout(capsys, tune)
    assert doc["paths"]["rulefile"] == str(tuned) and doc["nit"] == 1
    assert "NaN" not in json.dumps(doc) and "Infinity" not in json.dumps(doc)


def test_dash_reads_the_rule_file_or_the_points_from_stdin(monkeypatch, capsys, rule):
    def stdin(data: bytes) -> None:
        monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))

    stdin(rule.read_bytes())
    assert main(["validate", "-"]) == 0
    assert capsys.readouterr().out.strip() == "-: ok"
    stdin(rule.read_bytes())
    doc = _json_stdout(capsys, ["eval", "-", "--set", "quality=2", "--set", "service=3", "--json"])
    assert doc["outputs"]["tip"] > 0
    stdin(b"quality,service\n1,2\n9,9\n")
    assert main(["eval", str(rule), "--csv", "-"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert rows[0] == "quality,service,tip" and len(rows) == 3
    stdin('name = "x"\n'.encode("utf-16"))
    assert main(["validate", "-"]) == 1
    assert "<stdin>: rule file: the file is UTF-16-LE" in capsys.readouterr().out
    stdin(b"")
    assert main(["eval", "-", "--csv", "-"]) == 2
    assert "cannot both be read from stdin" in _one_line(capsys.readouterr().err)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["sweep"], "(default: 100)"),
        (["sweep"], "(default: sweep-results)"),
        (["export"], "(default 0.001)"),  # --max-error-rel: bounds relative to the range
        (["recordings", "plot"], "--force"),
    ],
)
def test_help_shows_defaults(capsys, argv, needle):
    with pytest.raises(SystemExit):
        main([*argv, "--help"])
    assert needle in " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", str(PAPER), "--starts", "1000000000000"],
        ["sweep", str(PAPER), "--max-step-deg", "nan"],
        ["sweep", str(PAPER), "--seed", str(2**64)],
        ["tune", str(PAPER), "--recordings", ".", "--out", "x.toml", "--popsize", "99999999"],
        ["export", str(PAPER), "--out", "x.json", "--seed", "-1"],
    ],
)
def test_counts_and_seeds_are_bounded_where_parsed(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error: argument" in err


def test_file_names_that_are_not_utf8_print(tmp_path, capsys, rule):
    odd = Path(os.fsdecode(str(tmp_path).encode() + b"/x\xff.toml"))
    odd.write_bytes(rule.read_bytes())
    assert main(["validate", str(odd)]) == 0
    assert "x\\udcff.toml: ok" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("old", "new", "path"),
    [
        ("b = 10.0, c = 10.0 }", "b = 1" + "0" * 400 + ", c = 10.0 }", "terms.good.b"),
        ("range = [0.0, 25.0]", "range = [0, 99999999999999999999]", "outputs.tip.range[1]"),
        ("default = 5.0", "default = -1" + "0" * 30, "outputs.tip.default"),
        ("resolution = 1001", "resolution = 1" + "0" * 5000, "big.toml:13: a number has"),
    ],
)
def test_rule_file_integers_beyond_int64_name_their_key_and_line(tmp_path, capsys, old, new, path):
    text = TIPPING.read_text()
    assert old in text
    bad = tmp_path / "big.toml"
    bad.write_text(text.replace(old, new, 1))
    assert main(["eval", str(bad), "--set", "quality=1", "--set", "service=1"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{bad}:" in line and path in line
    assert "expected an integer from -2**63" in line or "expected a 64-bit integer" in line


# --- issue 21: the writing commands -----------------------------------------------------------
#
# Every writing command x every failure kind (onto its input, an existing output, planted
# links, SIGKILL/SIGINT, a full disk) is the matrix of tests/test_doors.py; a worker that
# dies is tests/test_doors_workers.py; FIFOs and huge inputs for every reader are
# tests/test_doors_hangs.py. What stays here: the demo onto its dataset, the examples' linked
# folder, import's umask, schedulers that are not one, workers outliving a killed parent.


@pytest.fixture(scope="module")
def writers(tmp_path_factory) -> dict[str, object]:
    """Small inputs shared by the families (built once)."""
    # what the commands import, imported once here: every forked child inherits it
    import fuzzytune.evaluation.sweep  # noqa: F401
    import fuzzytune.evaluation.tune  # noqa: F401
    import fuzzytune.plots.recording  # noqa: F401

    root = sweep_recordings(tmp_path_factory.mktemp("writers") / "ds")
    return {"ds": root, "rec": root / "near"}


@pytest.mark.parametrize("link", ["same", "symlink"])
def test_examples_and_demo_onto_their_inputs_are_refused(tmp_path, capsys, link):
    def target(real: Path) -> Path:
        if link == "same":
            return real
        alias = tmp_path / f"alias-{real.name}"
        alias.symlink_to(real, target_is_directory=True)
        return alias

    rule = tmp_path / "r" / "vergence.toml"
    rule.parent.mkdir()
    rule.write_bytes(PAPER.read_bytes())
    cases = [
        (["examples", str(target(ROOT)), "--force"], "contains the input"),
        (["demo", "--quick", "--rulefile", str(rule), "--out", str(target(rule.parent))],
         "contains the input"),
        (["demo", "--quick", "--dataset", str(ROOT / "datasets" / "vergence-small"), "--out",
          str(target(ROOT / "datasets" / "vergence-small"))], "is an input"),
    ]  # fmt: skip
    before = _digest(rule)
    for argv, needle in cases:
        assert main(argv) == 2
        assert needle in _one_line(capsys.readouterr().err), argv
    assert _digest(rule) == before


def test_examples_refuse_a_linked_folder_even_with_force(tmp_path, capsys):
    victim_dir = tmp_path / "victim-dir"
    victim_dir.mkdir()
    (tmp_path / "ex").mkdir()
    (tmp_path / "ex" / "rulebases").symlink_to(victim_dir, target_is_directory=True)
    assert main(["examples", str(tmp_path / "ex"), "--force"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{tmp_path / 'ex' / 'rulebases'}: is a symbolic link" in line
    assert list(victim_dir.iterdir()) == [] and not (tmp_path / "ex" / "heads").exists()


def test_import_writes_the_umask_mode_and_refuses_a_fifo_without_blocking(tmp_path, capsys):
    old = os.umask(0o027)
    try:
        assert main(["import", str(FIS), "--out", str(tmp_path / "a.toml")]) == 0
    finally:
        os.umask(old)
    capsys.readouterr()
    assert (tmp_path / "a.toml").stat().st_mode & 0o777 == 0o640
    fifo = tmp_path / "f.fis"
    os.mkfifo(fifo)
    assert main(["import", str(fifo), "--out", str(tmp_path / "b.toml")]) == 2
    assert "named pipe" in _one_line(capsys.readouterr().err)


# --- schedulers and worker processes -----------------------------------------------------------


@contextlib.contextmanager
def _fake_peer(reply: bytes | None):
    """A TCP listener that accepts and stays silent (``None``) or answers ``reply``."""
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []
    stop = threading.Event()

    def serve() -> None:
        srv.settimeout(0.1)
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                continue
            conns.append(conn)
            if reply is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(reply)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    finally:
        stop.set()
        thread.join()
        for c in conns:
            c.close()
        srv.close()


@pytest.mark.parametrize("peer", ["silent", "http", "nothing"])
@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_a_scheduler_that_is_not_one_fails_in_one_line_naming_the_address(
    tmp_path, capsys, monkeypatch, writers, command, peer
):
    from fuzzytune.evaluation import _parallel

    monkeypatch.setattr(_parallel, "CONNECT_TIMEOUT_S", 0.3)
    reply = {"silent": None, "http": b"HTTP/1.1 400 Bad Request\r\n\r\n" * 8, "nothing": b""}
    with _fake_peer(reply[peer]) as address:
        if peer == "nothing":
            address = address.rsplit(":", 1)[0] + ":9"  # discard port: nothing listens
        argv = [command, str(PAPER), "--recordings", str(writers["ds"]), "--quiet"]
        argv += ["--scheduler", address, "--starts", "1"]
        argv += ["--out", str(tmp_path / ("o" if command == "sweep" else "t.toml"))]
        argv += ["--no-plots"] if command == "sweep" else ["--maxiter", "1", "--popsize", "1"]
        started = time.monotonic()
        assert main(argv) == 2
        elapsed = time.monotonic() - started
    line = _one_line(capsys.readouterr().err)
    assert f"--scheduler {address}: " in line and "Dask scheduler" in line, line
    assert elapsed < 10, elapsed


@pytest.mark.parametrize(
    ("command", "sig"),
    [("sweep", "SIGKILL"), ("tune", "SIGKILL"), ("tune", "SIGINT"), ("tune", "SIGTERM")],
)
def test_killing_the_command_ends_its_worker_processes(tmp_path, writers, command, sig):
    import signal

    rule = tmp_path / "vergence.toml"
    rule.write_bytes(PAPER.read_bytes())
    argv = [command, str(rule), "--recordings", str(writers["ds"]), "--quiet"]
    if command == "sweep":
        argv += ["--out", str(tmp_path / "o"), "--starts", "5000", "--scheduler", "processes"]
    else:
        argv += ["--out", str(tmp_path / "t.toml"), "--workers", "2", "--maxiter", "50"]
    pid = fork_main(argv, tmp_path / "err.txt")
    deadline = time.monotonic() + 15
    workers: set[int] = set()
    while time.monotonic() < deadline and len(workers) < 2:
        workers = {c for c in children(pid) if "spawn_main" in cmdline(c) or command == "tune"}
        workers -= {c for c in workers if "resource_tracker" in cmdline(c)}
        time.sleep(0.05)
    assert workers, (tmp_path / "err.txt").read_text()
    os.kill(pid, getattr(signal, sig))
    code = wait(pid)
    if sig != "SIGKILL":  # the parent stops its workers and ends in one line
        assert code == 130 and _one_line((tmp_path / "err.txt").read_text()).endswith("interrupted")
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(alive(w) for w in workers), "worker processes outlived the killed command"


def test_output_names_are_checked_before_any_work(tmp_path, capsys, writers, monkeypatch):
    from fuzzytune.evaluation import sweep as sweep_module
    from fuzzytune.recordings import format as rformat

    def never(*args, **kwargs):
        raise AssertionError("the inputs were read before the output was checked")

    monkeypatch.setattr(rformat, "read_recording", never)
    monkeypatch.setattr(sweep_module, "load_tables", never)
    out = tmp_path / "z.xyz"
    assert main(["recordings", "plot", str(writers["rec"]), "--out", str(out)]) == 2
    assert f"{out}: --out: cannot write a .xyz image" in _one_line(capsys.readouterr().err)
    (tmp_path / "o" / "episodes.csv").mkdir(parents=True)
    argv = ["sweep", str(PAPER), "--recordings", str(writers["ds"]), "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{tmp_path / 'o' / 'episodes.csv'}: --out: is a folder" in line
