"""A worker process that dies under ``sweep`` and ``tune`` (issue 21): with the local process
pool and with a Dask ``LocalCluster`` (``KilledWorker``).

Each case ends within 15 s in one line naming what died (``a worker process died``; for Dask
the scheduler's address), exit 2 (docs/cli.md), no traceback; the old output is untouched
(nothing torn, no temporary file left) and no worker process outlives the command.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _doors import (
    PAPER,
    alive,
    children,
    cmdline,
    error_line,
    fork_main,
    leftovers,
    snapshot,
    sweep_recordings,
    wait,
)

ROOT = Path(__file__).resolve().parents[1]
OLD = b"OLD\n"

# A LocalCluster (one worker process) that SIGKILLs its workers whenever a task is being
# processed, once per batch; with allowed-failures 0 the task fails as KilledWorker.
CLUSTER = r"""
import os, signal, sys, threading, time
import dask
dask.config.set({"distributed.scheduler.allowed-failures": 0,
                 "distributed.logging.distributed": "critical"})
from distributed import LocalCluster

def main():
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                           dashboard_address=None, scheduler_port=0)
    print(cluster.scheduler_address, flush=True)
    threading.Thread(target=lambda: (sys.stdin.read(), os._exit(0)), daemon=True).start()
    sched = cluster.scheduler
    while True:
        busy = [ts for ts in list(sched.tasks.values()) if ts.state == "processing"]
        if busy:
            time.sleep(0.3)
            for ws in list(sched.workers.values()):
                try:
                    os.kill(ws.pid, signal.SIGKILL)
                except OSError:
                    pass
            print("killed", flush=True)
            while any(ts.state == "processing" for ts in list(sched.tasks.values())):
                time.sleep(0.05)
        time.sleep(0.05)

if __name__ == "__main__":
    main()
"""


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    import fuzzytune.evaluation.sweep  # noqa: F401 - inherited by the forked commands
    import fuzzytune.evaluation.tune  # noqa: F401

    base = tmp_path_factory.mktemp("workers")
    return {"ds": sweep_recordings(base / "ds"), "base": base}


def _argv(command: str, tmp: Path, ds: Path, scheduler: str) -> tuple[list[str], Path, Path]:
    """``(argv, rule, old output file)``: a long run, so that the worker dies mid-task."""
    rule = tmp / "vergence.toml"
    rule.write_bytes(PAPER.read_bytes())
    argv = [command, str(rule), "--recordings", str(ds), "--quiet"]
    if command == "sweep":
        old = tmp / "o" / "episodes.csv"
        old.parent.mkdir()
        argv += ["--out", str(old.parent), "--starts", "4000", "--scheduler", scheduler]
        argv += ["--no-plots", "--aggregation", "max", "--defuzzification", "centroid"]
    else:
        old = tmp / "t.toml"
        argv += ["--out", str(old), "--force", "--maxiter", "50", "--no-baselines"]
        argv += ["--workers", "2"] if scheduler == "processes" else ["--scheduler", scheduler]
    old.write_bytes(OLD)
    return argv, rule, old


def _check_after(tmp: Path, rule_before: dict, rule: Path, old: Path) -> None:
    assert snapshot([rule]) == rule_before
    assert old.read_bytes() == OLD
    assert not leftovers(tmp), leftovers(tmp)


def _workers(pid: int) -> set[int]:
    """The pool's worker processes (spawned by sweep, forked by tune)."""
    return {c for c in children(pid) if "resource_tracker" not in cmdline(c)}


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_a_local_worker_that_dies_is_one_line(tmp_path, inputs, command):
    argv, rule, old = _argv(command, tmp_path, inputs["ds"], "processes")
    before = snapshot([rule])
    err = tmp_path / "err.txt"
    pid = fork_main(argv, err)
    deadline = time.monotonic() + 15
    workers: set[int] = set()
    while time.monotonic() < deadline and len(workers) < 2:
        workers = _workers(pid)
        time.sleep(0.05)
    assert workers, err.read_text()
    time.sleep(0.3)
    os.kill(min(workers), signal.SIGKILL)
    code = wait(pid)
    line = error_line(err.read_text())
    assert code == 2, (code, line)
    assert f"{command}: a worker process died" in line, line
    _check_after(tmp_path, before, rule, old)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(alive(w) for w in workers), "worker processes outlived the command"


@pytest.fixture(scope="module")
def cluster():
    """``(address, process)`` of the killing LocalCluster, stopped at the end."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", CLUSTER],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env=env,
        text=True,
    )
    address = proc.stdout.readline().strip()
    assert address.startswith("tcp://"), address
    yield address, proc
    proc.stdin.close()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


# Both commands in one interpreter (one start-up and import of Dask, not two), each with its
# stderr captured; a separate interpreter, as the Dask client's event loop must not be a
# fork's copy of the test process's.
RUNNER = r"""
import contextlib, io, json, sys
from fuzzytune.cli.main import main
results = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(argv)
    results.append([code, err.getvalue()])
print(json.dumps(results))
"""


def test_a_dask_worker_that_dies_is_one_line_naming_the_scheduler(tmp_path, inputs, cluster):
    import json

    address, _ = cluster
    cases = {}
    for command in ("sweep", "tune"):
        (tmp_path / command).mkdir()
        argv, rule, old = _argv(command, tmp_path / command, inputs["ds"], address)
        cases[command] = (argv, rule, old, snapshot([rule]))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    argvs = json.dumps([c[0] for c in cases.values()])
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER, argvs], capture_output=True, text=True, timeout=90, env=env
    )
    assert proc.returncode == 0, proc.stderr
    results = json.loads(proc.stdout.splitlines()[-1])
    for (command, (_, rule, old, before)), (code, err) in zip(cases.items(), results, strict=True):
        line = error_line(err)
        assert code == 2, (command, code, err)
        assert f"--scheduler {address}: a worker process died" in line, line
        assert "KilledWorker" in line or "FutureCancelledError" in line, line
        _check_after(tmp_path / command, before, rule, old)
