"""Benchmark: the transfer design on FRESH heads, rendered now, that no dataset holds.

The bundled dataset's held-out heads were chosen by us; this script renders others (focal
lengths 110-1700 px, baselines 0.04-0.28 m, other image sizes, other faults, the real
OAK-D pairs at full 640x480 with pairs the dataset does not use) with the same recorder as
``datasets/build_dataset.py`` into a temporary folder, then replays, closed loop with 40
random starts per sweep, the untuned ``vergence-transfer.toml`` (and a tuned file if given),
the paper's design and the disparity-search baseline. Prints one table per head and totals;
asserts nothing.

Usage::

    .venv/bin/python benchmarks/bench_transfer_heads.py [--tuned FILE] [--starts 40]
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import math
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from fuzzytune.evaluation.replay import ReplayConfig
from fuzzytune.evaluation.report import markdown_table
from fuzzytune.evaluation.sweep import sweep

ROOT = Path(__file__).resolve().parents[1]


def _builder():
    spec = importlib.util.spec_from_file_location(
        "build_dataset", ROOT / "datasets" / "build_dataset.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["build_dataset"] = mod
    spec.loader.exec_module(mod)
    return mod


def fresh_heads(b):
    """Heads and scenes that are NOT in the bundled dataset."""
    S, H, sensor = b.Scene, b.Head, b._sensor
    return (
        H(
            "tiny-200",
            "test",
            "200x150, f 110 px, 10 cm baseline, right camera 2 % longer, 1.5 px lower",
            baseline_m=0.10,
            theta_max_deg=12.0,
            step_px=1.0,
            camera={
                "width_px": 200,
                "height_px": 150,
                "f_px": 110.0,
                "camera_right": {"f_px": 112.0, "cx_px": 100.5, "cy_px": 74.0},
            },
            sensor_left=sensor(3.0, blur=0.5),
            sensor_right=sensor(3.0, gain=0.9, gamma=1.1, blur=0.6, shift=1.5),
            scenes=(
                S("person", "person at 0.7 m", {"distance_m": 0.7}),
                S("occluder", "person at 0.9 m behind a frame", {"distance_m": 0.9}),
                S("infinity", "far clutter", {"far_m": 1000.0}),
            ),
        ),
        H(
            "phone-480",
            "test",
            "480x360, f 380 px, 4 cm baseline, 0.4 deg roll, 1 px vertical offset",
            baseline_m=0.04,
            theta_max_deg=8.0,
            step_px=1.5,
            camera={"width_px": 480, "height_px": 360, "f_px": 380.0, "fy_px": 384.0},
            sensor_left=sensor(2.5, blur=0.7, roll=0.2),
            sensor_right=sensor(2.5, gain=1.12, offset=-6.0, blur=0.8, shift=1.0, roll=-0.2),
            scenes=(
                S("person", "person at 0.35 m", {"distance_m": 0.35}),
                S("objects", "boxes, the axial one at 0.4 m", {"distance_m": 0.4}),
                S("occluder", "person at 0.6 m behind a frame", {"distance_m": 0.6}),
            ),
        ),
        H(
            "robot-800",
            "test",
            "800x600, f 700/690 px, principal points 8 px apart, 15 cm baseline, gamma 1.2",
            baseline_m=0.15,
            theta_max_deg=9.0,
            step_px=2.0,
            camera={
                "width_px": 800,
                "height_px": 600,
                "f_px": 700.0,
                "camera_right": {"f_px": 690.0, "fy_px": 695.0, "cx_px": 407.5, "cy_px": 297.0},
            },
            sensor_left=sensor(4.0, blur=0.6),
            sensor_right=sensor(4.0, gain=0.88, offset=8.0, gamma=1.2, blur=0.9, shift=0.6),
            scenes=(
                S("person", "person at 1.1 m", {"distance_m": 1.1}),
                S("objects", "boxes, the axial one at 0.8 m", {"distance_m": 0.8}),
                S("occluder", "person at 1.5 m behind a frame", {"distance_m": 1.5}),
                S("infinity", "far clutter", {"far_m": 1000.0}),
            ),
        ),
        H(
            "stereo-1024",
            "test",
            "1024x768, f 1700 px, 22 cm baseline, right camera 1 px lower",
            baseline_m=0.22,
            theta_max_deg=5.0,
            step_px=4.0,
            camera={
                "width_px": 1024,
                "height_px": 768,
                "f_px": 1700.0,
                "camera_right": {"f_px": 1712.0, "cx_px": 514.0},
            },
            sensor_left=sensor(1.5, blur=0.8),
            sensor_right=sensor(1.5, gain=0.95, offset=3.0, blur=0.8, shift=1.0),
            scenes=(
                S("person", "person at 2 m", {"distance_m": 2.0}),
                S("objects", "boxes, the axial one at 3 m", {"distance_m": 3.0}),
                S("occluder", "person at 2.5 m behind a frame", {"distance_m": 2.5}),
            ),
        ),
        H(
            "oakd-640",
            "test",
            "real OAK-D pairs at their full 640x480, f 451 px, 7.5 cm baseline",
            baseline_m=0.075,
            theta_max_deg=8.0,
            step_px=1.5,
            sensor_left=sensor(2.0, blur=0.5, shift=0.4),
            sensor_right=sensor(2.0, gain=0.9, offset=5.0, blur=0.6, roll=0.2),
            source="oakd",
            scenes=(
                S("oakd-living_room", "real OAK-D pair: a living room (estimated)"),
                S("oakd-corridor", "real OAK-D pair: a corridor (estimated)"),
                S("oakd-donkey_toy", "real OAK-D pair: a toy donkey (estimated)"),
            ),
        ),
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tuned", type=Path, help="a tuned vergence-transfer rule file too")
    ap.add_argument("--starts", type=int, default=40)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    b = _builder()
    for k in ("oakd-living_room", "oakd-corridor", "oakd-donkey_toy"):
        b.EXPERIMENTS.setdefault(k, "objects")
    designs = {
        "transfer-untuned": ROOT / "rulebases" / "vergence-transfer.toml",
        "paper-untuned": ROOT / "rulebases" / "vergence-paper.toml",
    }
    if args.tuned:
        designs["transfer-tuned"] = args.tuned
    with tempfile.TemporaryDirectory(prefix="fuzzytune-fresh-heads-") as tmp:
        out = Path(tmp)
        t0 = time.perf_counter()
        head_of = {}
        for i, head in enumerate(fresh_heads(b)):
            for j, scene in enumerate(head.scenes):
                hs = b.HeadScene(head, scene, 777 + 31 * i + j)
                head_of[b.build_sweep(out, hs)] = (
                    f"{head.name} (f {b.focal_px(hs.rig):.0f} px, b {head.baseline_m:g} m, "
                    f"{hs.rig.camera_left.width_px}x{hs.rig.camera_left.height_px})"
                )
        print(f"rendered {len(head_of)} fresh sweeps in {time.perf_counter() - t0:.1f} s")
        paths = sorted(out.iterdir())
        frames = []
        for name, rule in designs.items():
            lookup = "nearest" if name.startswith("paper") else "linear"
            df = sweep(
                rule,
                paths,
                aggregations="sum",
                defuzzifications="centroid",
                baselines=False,
                starts=args.starts,
                seed=11,
                progress=False,
                config=ReplayConfig(lookup=lookup),
            )
            frames.append(df.assign(controller=name))
        frames.append(
            sweep(
                None,
                paths,
                baselines=["disparity"],
                starts=args.starts,
                seed=11,
                progress=False,
                config=ReplayConfig(lookup="linear"),
            )
        )
    df = pd.concat(frames, ignore_index=True)
    df["head"] = df["recording"].map(head_of)
    rows = []
    for (h, c), g in df.groupby(["head", "controller"]):
        it = g.loc[g["success"] > 0, "iters_1px"]
        med = float(it.median()) if len(it) else math.nan
        p95 = float(it.quantile(0.95)) if len(it) else math.nan
        rows.append(
            {"head": h, "controller": c, "cell": f"{g['success'].mean():.0%} {med:g}/{p95:g}"}
        )
    wide = pd.DataFrame(rows).pivot(index="head", columns="controller", values="cell")
    print("\n## Fresh heads: success within 1 px, iterations median/p95 (40 starts per sweep)")
    print(markdown_table(wide.reset_index()))
    per = df.groupby(["recording", "controller"])["success"].mean().unstack()
    print("\nsweeps where some controller fails (success within 1 px):")
    print(markdown_table(per[(per < 1).any(axis=1)].reset_index()))
    print("\nall fresh heads:")
    for c, g in df.groupby("controller"):
        it = g.loc[g["success"] > 0, "iters_1px"]
        print(
            f"  {c:18s} success {g['success'].mean():6.1%}  median {it.median():g}  "
            f"p95 {it.quantile(0.95):g}  ({len(g)} episodes)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
