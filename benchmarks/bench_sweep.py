"""Benchmark: the default method sweep in episodes per second, against slower peers.

The default sweep is the 20 aggregation x defuzzification combinations of
``rulebases/vergence-paper.toml`` plus the three baselines, over every bundled sweep
recording, 100 starts each (target: <= 60 s on 2 cores). Peers measured in the same run on
the same episodes of one combination (sum/centroid):

* ``scalar loop``: one episode at a time through the scalar ``Controller`` protocol (one
  engine call per step per episode), the naive way;
* ``lockstep``: all episodes of all recordings in lockstep, one engine call per step;
* ``lockstep + frame cache``: as used by the sweep, the controller evaluated once per
  recorded frame (its inputs depend on the frame only), then looked up.

The tables carry the calibrated match of every frame (measured once per process from the
stored images, printed separately). Usage:
``.venv/bin/python benchmarks/bench_sweep.py [--starts 100] [--scheduler serial]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fuzzytune.control.base import Observation
from fuzzytune.control.fuzzy import FuzzyController
from fuzzytune.evaluation.replay import ReplayConfig, replay, start_angles_deg
from fuzzytune.evaluation.sweep import load_tables, summarize, sweep
from fuzzytune.recordings.catalog import bundled_dataset_dir

RULEFILE = Path(__file__).resolve().parents[1] / "rulebases" / "vergence-paper.toml"


def _scalar_loop(controller, tables, starts, config, limit):
    """Episodes one by one through ``Controller.step`` (nearest lookup, same limits)."""
    done = 0
    t0 = time.perf_counter()
    for table, s in zip(tables, starts):
        for theta in s:
            if done >= limit:
                return done, time.perf_counter() - t0
            controller.reset()
            still = 0
            for _ in range(config.max_steps):
                j = int(np.argmin(np.abs(table.theta_deg - theta)))
                obs = Observation(
                    theta,
                    theta,
                    zncc=float(table.zncc[j]),
                    zncc_raw=float(table.zncc_raw[j]),
                    depth_m=float(table.depth_m[j]),
                )
                step = controller.step(obs)
                new = float(np.clip(theta - step, 0.0, table.theta_deg[-1]))
                still = still + 1 if abs(new - theta) < config.stop_deg else 0
                theta = new
                if still >= config.stop_count:
                    break
            done += 1
    return done, time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--starts", type=int, default=100)
    p.add_argument("--scheduler", default=None, help="serial | processes | Dask address")
    p.add_argument("--recordings", nargs="+", default=None)
    args = p.parse_args()

    recordings = args.recordings or [str(bundled_dataset_dir())]
    t0 = time.perf_counter()
    load_tables(recordings)
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    tables = load_tables(recordings, with_disparity=True)
    t_match = time.perf_counter() - t0
    n_frames = sum(t.n for t in tables)
    print(
        f"{len(tables)} sweep recordings read in {t_read:.2f} s; the calibrated match of their "
        f"{n_frames} frames (fuzzytune.observation, from the stored PNGs) in {t_match:.2f} s "
        f"= {1e3 * t_match / max(n_frames, 1):.2f} ms/frame"
    )

    t0 = time.perf_counter()
    df = sweep(RULEFILE, tables, starts=args.starts, scheduler=args.scheduler, progress=False)
    t_sweep = time.perf_counter() - t0
    n = len(df)
    n_ctrl = df.groupby(["controller", "aggregation", "defuzzification"]).ngroups
    print(
        f"default sweep: {n} episodes ({n_ctrl}"
        f" controllers x {len(tables)} recordings x {args.starts} starts) in {t_sweep:.2f} s"
        f" = {n / t_sweep:,.0f} episodes/s (target <= 60 s)"
    )
    print(
        summarize(df)[["rank", "label", "success_rate", "iters_1px_median"]]
        .head(5)
        .to_string(index=False)
    )

    from fuzzytune.formats.toml import load_rulebase

    rb = load_rulebase(RULEFILE)
    # The frame cache applies to the nearest lookup (one engine call per recorded frame); the
    # peers are compared there. The default sweep above runs the default, linear lookup.
    config = ReplayConfig(lookup="nearest")
    starts = [start_angles_deg(t, args.starts, 0) for t in tables]
    n_eps = sum(len(s) for s in starts)
    c = FuzzyController(rb, aggregation="sum", defuzzification="centroid")

    t0 = time.perf_counter()
    replay(c, tables, starts, config=config, frame_cache=True)
    t_cache = time.perf_counter() - t0
    t0 = time.perf_counter()
    replay(c, tables, starts, config=config, frame_cache=False)
    t_lock = time.perf_counter() - t0
    limit = min(n_eps, 200)
    done, t_scalar = _scalar_loop(c, tables, starts, config, limit)

    rate_cache = n_eps / t_cache
    rate_lock = n_eps / t_lock
    rate_scalar = done / t_scalar
    print("\nsum/centroid, same episodes, nearest lookup (episodes/s, ratio to the scalar loop):")
    print(f"  scalar loop            {rate_scalar:12,.0f}   1.0x   ({done} episodes)")
    print(f"  lockstep               {rate_lock:12,.0f}   {rate_lock / rate_scalar:,.1f}x")
    print(f"  lockstep + frame cache {rate_cache:12,.0f}   {rate_cache / rate_scalar:,.1f}x")


if __name__ == "__main__":
    main()
