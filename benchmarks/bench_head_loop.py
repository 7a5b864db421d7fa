"""The head loop on the virtual CAN bus: loop overhead per step, and SYNC jitter, in one run.

1. Loop overhead: one step of :func:`fuzzytune.hardware.loop.run_loop` minus image grab,
   motion and recording I/O — read the encoders, guard checks, ZNCC of two 64x64 windows and
   depth, frozen controller, guard limits, command to the four drives (RPDOs) — next to a head
   without CAN. Windows are pre-rendered; the drives are four simulated CiA 402 drives in this
   process (their bus thread shares the interpreter, so this is a pessimistic figure for a
   real bus). Target (issue 6): <= 1 ms median for 4 drives. The split-PDO row maps
   target/controlword and statusword/position into separate PDOs: twice the RPDO frames.

2. SYNC jitter (issue 19): the interval between two SYNC frames as sent (python-can's virtual
   bus stamps a frame with the sender's clock when it is sent), CSP, a 5 ms SYNC, a control
   loop reading and commanding the head meanwhile; SYNC from fuzzytune's cycle thread
   (``sync="thread"``) and from python-can's ``bus.send_periodic`` (``sync="periodic"``: on the
   virtual bus python-can's own fallback thread; on socketcan the kernel's broadcast manager,
   not measured here), idle and with two CPU hogs (two processes spinning, on a 2-core machine
   every core busy). Median, p99 and max of the intervals, ms.

Run: ``.venv/bin/python benchmarks/bench_head_loop.py [--steps N] [--jitter-s S]``
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can
import numpy as np

import fuzzytune.sim.head_cameras  # noqa: F401 - registers cameras.source = "sim"
from fuzzytune import frozen
from fuzzytune.errors import HeadError
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.hardware.cameras import SimCameras
from fuzzytune.hardware.canopen_head import CanopenHead
from fuzzytune.hardware.config import HeadConfig, load_head_config
from fuzzytune.hardware.guard import SafetyGuard
from fuzzytune.hardware.head import SimHead
from fuzzytune.hardware.loop import _ControllerInputs, head_geometry
from fuzzytune.hardware.sim_drive import SimDrives
from fuzzytune.observation import observe_windows
from fuzzytune.sim.scenes import make_scene

ROOT = Path(__file__).resolve().parents[1]


def one_run(head, ctrl, cfg, windows, geometry, steps):
    guard = SafetyGuard(cfg, arm=True)
    inputs = _ControllerInputs(ctrl, max_depth_m=cfg.loop.max_depth_m)
    head.enable()
    times = np.empty(steps)
    theta = 5.0
    for i in range(steps):
        wl, wr = windows[i % len(windows)]
        t0 = time.perf_counter()
        enc = head.read_encoders()
        guard.check_encoders(enc, head.health())
        feats = observe_windows(wl, wr, enc.theta_left_deg, enc.theta_right_deg, geometry)
        step = ctrl.step(**inputs(feats))
        inputs.update(feats, step)
        step = max(-0.01, min(0.01, step))  # keep the head near 5 deg: motion is not timed
        theta = min(6.0, max(4.0, theta - step))
        guard.command(head, {"left": theta, "right": theta, "pan": 0.0, "tilt": 0.0}, enc)
        times[i] = time.perf_counter() - t0
        time.sleep(cfg.canopen.sync_period_s)  # let a SYNC pass: fresh encoders, like settling
    head.shutdown()
    return times


@contextlib.contextmanager
def cpu_hogs(n: int):
    """``n`` processes spinning (on a 2-core machine, 2 hogs keep every core busy)."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        time.sleep(0.2)  # let them start spinning
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def sync_intervals(cfg: HeadConfig, sync: str, seconds: float) -> tuple[np.ndarray, float]:
    """Intervals between SYNC frames as sent (s) while a control loop runs on the head, and
    the time they span (s): only frames stamped (sender's wall clock) inside the loop's run."""
    with SimDrives.from_config(cfg, start_deg={"left": 5.0, "right": 5.0}):
        observer = can.Bus(interface="virtual", channel=cfg.bus.channel)
        try:
            with CanopenHead(cfg, sync=sync) as head:
                assert head.sync_source == sync
                head.enable()
                while observer.recv(0) is not None:  # drop the bring-up traffic
                    pass
                wall_start = time.time()  # python-can's virtual bus stamps with time.time()
                t_end = time.monotonic() + seconds
                i = 0
                while time.monotonic() < t_end:  # the loop: read, command, settle
                    try:
                        head.read_encoders()
                        theta = 5.0 + 0.2 * np.sin(i / 20)
                        head.command({"left": theta, "right": theta})
                    except HeadError as err:  # a starved machine: report, keep the figures
                        print(f"  ({sync}: the head stopped early: {err})")
                        break
                    i += 1
                    time.sleep(0.005)
                wall_end = time.time()
                stamps = []
                while (msg := observer.recv(0)) is not None:  # SYNCs go on while draining
                    if msg.arbitration_id == 0x80 and wall_start <= msg.timestamp <= wall_end:
                        stamps.append(msg.timestamp)
        finally:
            observer.shutdown()
    return np.diff(np.asarray(stamps)), wall_end - wall_start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400, help="loop steps per overhead row")
    ap.add_argument("--jitter-s", type=float, default=3.0, help="seconds per jitter row")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "paper.frozen.json"
        freeze(load_rulebase(ROOT / "rulebases" / "vergence-paper.toml"), path)
        ctrl = frozen.load(path)
    base = load_head_config(ROOT / "heads" / "sim-head.toml")
    base = dataclasses.replace(base, guard=dataclasses.replace(base.guard, watchdog_s=5.0))
    rig = make_scene("person")
    geometry = head_geometry(SimCameras(rig, window_px=64), base)
    windows = [rig.render_windows(t, t, 64) for t in np.linspace(4.0, 6.0, 16)]
    results = {}
    results["SimHead (no CAN)"] = one_run(
        SimHead(base, time_constant_s=0.0, start_deg={"left": 5.0, "right": 5.0}),
        ctrl,
        base,
        windows,
        geometry,
        args.steps,
    )
    split = {  # target and controlword in two RPDOs, statusword and position in two TPDOs
        "rpdo": {1: ((0x607A, 0),), 2: ((0x6040, 0),)},
        "tpdo": {1: ((0x6041, 0),), 2: ((0x6064, 0),)},
    }
    for label, mode, mapping in (
        ("CANopen CSP, 4 drives", "csp", {}),
        ("CANopen PP, 4 drives", "pp", {}),
        ("CANopen PP, split PDOs", "pp", split),
    ):
        canopen = dataclasses.replace(base.canopen, mode=mode, **mapping)
        cfg = dataclasses.replace(base, canopen=canopen)
        with SimDrives.from_config(cfg, start_deg={"left": 5.0, "right": 5.0}):
            head = CanopenHead(cfg)
            results[label] = one_run(head, ctrl, cfg, windows, geometry, args.steps)
    ref = np.median(results["SimHead (no CAN)"])
    print(f"loop overhead per step ({args.steps} steps; camera, motion, recording excluded)")
    print(f"{'backend':28s} {'median ms':>10s} {'p95 ms':>8s} {'x SimHead':>10s}")
    for name, t in results.items():
        med = np.median(t)
        print(f"{name:28s} {med * 1e3:10.3f} {np.percentile(t, 95) * 1e3:8.3f} {med / ref:10.2f}")
    worst = max(np.median(t) for n, t in results.items() if n.startswith("CANopen"))
    print(
        f"target <= 1 ms median for 4 drives: {'met' if worst <= 1e-3 else 'NOT met'}"
        f" ({worst * 1e3:.3f} ms)"
    )

    period_s = 0.005
    # generous supervision: this measures SYNC timing, not how fast a starved drive gives up
    canopen = dataclasses.replace(
        base.canopen, mode="csp", sync_period_s=period_s, heartbeat_timeout_s=2.0
    )
    cfg = dataclasses.replace(base, canopen=canopen)
    print()
    print(
        f"SYNC interval, {period_s * 1e3:g} ms period, CSP, 4 simulated drives, virtual bus"
        f" ({args.jitter_s:g} s per row; a control loop reads and commands meanwhile)"
    )
    print(
        f"{'SYNC source':30s} {'load':>7s} {'sent':>6s} {'of due':>7s} {'median':>7s}"
        f" {'p99':>7s} {'max':>7s}"
    )
    for hogs in (0, 2):
        for sync, label in (
            ("thread", "fuzzytune cycle thread"),
            ("periodic", "python-can bus.send_periodic"),
        ):
            with cpu_hogs(hogs) if hogs else contextlib.nullcontext():
                dt, span_s = sync_intervals(cfg, sync, args.jitter_s)
            load = f"{hogs} hogs" if hogs else "idle"
            due = max(1, int(span_s / period_s))
            print(
                f"{label:30s} {load:>7s} {len(dt) + 1:6d} {(len(dt) + 1) / due:7.0%}"
                f" {np.median(dt) * 1e3:7.2f} {np.percentile(dt, 99) * 1e3:7.2f}"
                f" {dt.max() * 1e3:7.2f}"
            )
    print(
        "(intervals in ms; 'of due': SYNCs sent / periods elapsed — the cycle thread skips a"
        " late cycle, python-can's fallback thread sends the missed ones back to back; on"
        " socketcan, bus.send_periodic is the kernel's broadcast manager instead)"
    )


if __name__ == "__main__":
    main()
