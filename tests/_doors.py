"""Shared helpers of the door tests: a forked ``fuzzytune`` per case, and the checks.

- :func:`fork_main` runs ``main(argv)`` in a forked child (no interpreter start-up: the modules
  the test imported are inherited), optionally with RLIMIT_FSIZE (``ulimit -f``) set in the
  child only; :func:`wait` reaps it with a timeout (a hang fails the test, never the suite);
- :func:`snapshot` records every file under the inputs (bytes and mode) so that a test can say
  an input is intact; :func:`whole` parses an output file by its kind (CSV, JSON, TOML, PNG,
  FIS/FLL/FCL, C, a CAN log, HTML/Markdown) so that a test can say it is complete;
- :func:`error_line` is the one ``fuzzytune: error:`` line of a stderr, with no traceback.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import stat
import sys
import threading
import time
import tomllib
from pathlib import Path

from fuzzytune.cli.main import main
from fuzzytune.recordings.catalog import write_manifest
from fuzzytune.recordings.format import RecordingWriter

ROOT = Path(__file__).resolve().parents[1]
TIPPING = ROOT / "rulebases" / "tipping-tri.toml"
PAPER = ROOT / "rulebases" / "vergence-paper.toml"
FIS = ROOT / "tests" / "data" / "interchange" / "tipper.fis"
SIM_HEAD = ROOT / "heads" / "sim-head.toml"
PNG_END = b"IEND\xaeB`\x82"


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def one_line(err: str) -> str:
    """The only line of ``err`` (no traceback)."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def error_line(err: str) -> str:
    """The one ``fuzzytune: error:`` line of ``err`` (warnings may precede it)."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("fuzzytune: error:")]
    assert len(lines) == 1, err
    return lines[0]


def sweep_recordings(root: Path) -> Path:
    """Two tiny sweep recordings (no frames) in a dataset with a train and a test split."""
    cam = {"f_px": 200.0, "cx_px": 79.5, "cy_px": 59.5, "width_px": 160, "height_px": 120}
    for name, gt in (("near", 3.0), ("far", 1.5)):
        meta = {
            "kind": "sweep",
            "head": {"baseline_m": 0.1, "cameras": {"left": cam, "right": dict(cam)}},
            "scene": {"name": name},
            "ground_truth": {"theta_deg": [gt]},
        }
        with RecordingWriter(root / name, meta) as w:
            for i in range(41):
                theta = 0.1 * i
                z = 0.5 + 0.45 * math.exp(-((theta - gt) ** 2) / 0.2)
                w.write_step(
                    {
                        "time_s": 0.05 * i,
                        "theta_left_deg": theta,
                        "theta_right_deg": theta,
                        "zncc": z,
                        "zncc_raw": 2 * z - 1,
                        "depth_m": math.inf if i == 0 else 0.05 / math.tan(math.radians(theta)),
                    }
                )
    write_manifest(root, {"near": "test", "far": "train"})
    return root


# --- a forked command -------------------------------------------------------------------------


def fork_main(
    argv: list[str],
    err: Path,
    *,
    fsize: int | None = None,
    out: Path | None = None,
    timeout_s: float = 15.0,
) -> int:
    """Run ``main(argv)`` in a forked child (no interpreter start-up); return its pid.

    stderr goes to ``err``, stdout to ``out`` (default: nowhere), each through a pipe drained
    by a thread here (a pipe is not limited by RLIMIT_FSIZE, a file would be); ``fsize`` sets
    RLIMIT_FSIZE (``ulimit -f``) in the child only. Returns once the child is about to call
    ``main`` (SIGINT/SIGTERM are blocked until then, so a signal sent after this lands in the
    command, never in the test harness). :func:`wait` reaps it and completes the files.
    """
    import faulthandler
    import resource
    import signal
    import traceback

    ready_r, ready_w = os.pipe()
    err_r, err_w = os.pipe()
    out_r, out_w = os.pipe()
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 99
        try:
            for fd in (ready_r, err_r, out_r):
                os.close(fd)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.dup2(err_w, 2)
            os.dup2(out_w, 1)
            sys.stderr = open(2, "w", closefd=False, buffering=1)  # noqa: SIM115
            sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115
            if fsize is not None:
                resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
            # a hang shows where it is, just before wait() gives up
            faulthandler.dump_traceback_later(timeout_s - 0.5, exit=True, file=sys.stderr)
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            os.write(ready_w, b"1")
            os.close(ready_w)
            code = main(argv)
        except BaseException:
            traceback.print_exc()
        finally:
            with contextlib.suppress(Exception):
                sys.stderr.flush()
                sys.stdout.flush()
            os._exit(code)
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    for fd in (ready_w, err_w, out_w):
        os.close(fd)
    _drains[pid] = [_drain(err_r, err), _drain(out_r, out)]
    os.read(ready_r, 1)  # b"" if the child died first
    os.close(ready_r)
    return pid


_drains: dict[int, list[threading.Thread]] = {}


def _drain(fd: int, path: Path | None) -> threading.Thread:
    def copy() -> None:
        with open(fd, "rb") as src, open(path or os.devnull, "wb") as dst:
            while chunk := src.read1(1 << 16):
                dst.write(chunk)

    thread = threading.Thread(target=copy, daemon=True)
    thread.start()
    return thread


def wait(pid: int, timeout_s: float = 15.0) -> int:
    """Exit code of child ``pid`` (``-N`` for signal N); killed and failed after the timeout.

    Its stdout/stderr files are complete on return (once the child's pipes close; a process
    it left behind holding them is given 2 s)."""
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return os.waitstatus_to_exitcode(status)
            time.sleep(0.01)
        os.kill(pid, 9)
        os.waitpid(pid, 0)
        raise AssertionError(f"the command did not end within {timeout_s} s")
    finally:
        for thread in _drains.pop(pid, []):
            thread.join(2.0)


def run_forked(
    argv: list[str], err: Path, *, timeout_s: float = 15.0, **kw: object
) -> tuple[int, str]:
    """``(exit code, stderr)`` of ``main(argv)`` in a forked child, within ``timeout_s``."""
    pid = fork_main(argv, err, timeout_s=timeout_s, **kw)  # type: ignore[arg-type]
    return wait(pid, timeout_s), err.read_text()


def children(pid: int) -> set[int]:
    """Pids whose parent is ``pid`` (from /proc)."""
    out = set()
    for st in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = st.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(st.parent.name))
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


# --- what is on disk --------------------------------------------------------------------------


def snapshot(paths: list[Path]) -> dict[str, tuple[str, int]]:
    """``{path: (sha256, mode)}`` of every file at or under ``paths`` (links not followed)."""
    out: dict[str, tuple[str, int]] = {}
    for top in paths:
        files = [top] if not top.is_dir() else sorted(p for p in top.rglob("*"))
        for p in files:
            st = os.lstat(p)
            if stat.S_ISLNK(st.st_mode):
                out[str(p)] = (os.readlink(p), st.st_mode)
            elif stat.S_ISREG(st.st_mode):
                out[str(p)] = (digest(p), st.st_mode)
    return out


def leftovers(folder: Path) -> list[Path]:
    """Temporary files of the atomic writer (``.NAME.<random>.tmp``) and staging folders of a
    whole-folder output (``.NAME.fuzzytune-stage-<pid>-<random>``, the demo's)."""
    if not folder.exists():
        return []
    return [*folder.rglob(".*.tmp"), *folder.rglob(".*.fuzzytune-stage-*")]


def whole(path: Path) -> None:
    """Assert that ``path`` is a complete file of its kind (parsed by a reader of the kind)."""
    data = path.read_bytes()
    suffix = path.suffix.lower()
    name = path.name
    if suffix == ".png":
        from PIL import Image

        assert data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(PNG_END), path
        with Image.open(io.BytesIO(data), formats=["PNG"]) as img:
            img.load()
    elif suffix == ".csv":
        assert data.endswith(b"\n"), path
        rows = list(csv.reader(io.StringIO(data.decode("utf-8"))))
        assert len(rows) >= 1 and all(len(r) == len(rows[0]) for r in rows), path
    elif suffix == ".json":
        json.loads(data)
    elif suffix == ".toml":
        tomllib.loads(data.decode("utf-8"))
    elif suffix in (".fis", ".fll", ".fcl"):
        import importlib

        module = importlib.import_module(f"fuzzytune.formats.{suffix[1:]}")
        getattr(module, f"{suffix[1:]}_to_toml")(path)
    elif suffix in (".c", ".h"):
        text = data.decode("ascii")
        assert text.endswith("\n") and text.count("{") == text.count("}"), path
        if suffix == ".h":
            assert text.rstrip().splitlines()[-1].startswith("#endif"), path
    elif suffix == ".log":
        import can

        assert data.endswith(b"\n"), path
        list(can.LogReader(str(path)))
    elif suffix == ".html":
        assert data.rstrip().endswith(b"</html>"), path
    elif suffix in (".md", ".txt"):
        assert data.endswith(b"\n"), path
    elif suffix == ".parquet":
        assert data.startswith(b"PAR1") and data.endswith(b"PAR1"), path
    else:
        raise AssertionError(f"no reader for {name}")
