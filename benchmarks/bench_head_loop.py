"""Loop overhead per step on the virtual CAN bus vs a head without CAN, measured in one run.

One step of :func:`fuzzytune.hardware.loop.run_loop` minus image grab, motion and recording
I/O: read the encoders, guard checks, ZNCC of two 64x64 windows and depth, frozen controller,
guard limits, command to the four drives (RPDOs). Windows are pre-rendered; the drives are
four simulated CiA 402 drives in this process (their bus thread shares the interpreter, so
this is a pessimistic figure for a real bus). Target (issue 6): <= 1 ms median for 4 drives.
The last row maps target/controlword and statusword/position into separate PDOs (issue 14:
the loop packs what the head file maps): twice the RPDO frames per command.

Run: ``.venv/bin/python benchmarks/bench_head_loop.py [--steps N]``
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from fuzzytune import frozen
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.hardware.canopen_head import CanopenHead
from fuzzytune.hardware.config import load_head_config
from fuzzytune.hardware.guard import SafetyGuard
from fuzzytune.hardware.head import SimHead
from fuzzytune.hardware.loop import _ControllerInputs, features
from fuzzytune.hardware.sim_drive import SimDrives
from fuzzytune.sim.scenes import make_scene

ROOT = Path(__file__).resolve().parents[1]


def one_run(head, ctrl, cfg, windows, baseline_m, steps):
    guard = SafetyGuard(cfg, arm=True)
    inputs = _ControllerInputs(ctrl)
    head.enable()
    times = np.empty(steps)
    theta = 5.0
    for i in range(steps):
        wl, wr = windows[i % len(windows)]
        t0 = time.perf_counter()
        enc = head.read_encoders()
        guard.check_encoders(enc, head.health())
        th = 0.5 * (enc.theta_left_deg + enc.theta_right_deg)
        feats = features(wl, wr, th, baseline_m, max_depth_m=cfg.loop.max_depth_m)
        step = ctrl.step(**inputs(feats))
        inputs.update(feats, step)
        step = max(-0.01, min(0.01, step))  # keep the head near 5 deg: motion is not timed
        theta = min(6.0, max(4.0, theta - step))
        guard.command(head, {"left": theta, "right": theta, "pan": 0.0, "tilt": 0.0}, enc)
        times[i] = time.perf_counter() - t0
        time.sleep(cfg.canopen.sync_period_s)  # let a SYNC pass: fresh encoders, like settling
    head.shutdown()
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "paper.frozen.json"
        freeze(load_rulebase(ROOT / "rulebases" / "vergence-paper.toml"), path)
        ctrl = frozen.load(path)
    base = load_head_config(ROOT / "heads" / "sim-head.toml")
    base = dataclasses.replace(base, guard=dataclasses.replace(base.guard, watchdog_s=5.0))
    rig = make_scene("person")
    windows = [rig.render_windows(t, t, 64) for t in np.linspace(4.0, 6.0, 16)]
    results = {}
    results["SimHead (no CAN)"] = one_run(
        SimHead(base, time_constant_s=0.0, start_deg={"left": 5.0, "right": 5.0}),
        ctrl,
        base,
        windows,
        rig.baseline_m,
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
            results[label] = one_run(head, ctrl, cfg, windows, rig.baseline_m, args.steps)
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


if __name__ == "__main__":
    main()
