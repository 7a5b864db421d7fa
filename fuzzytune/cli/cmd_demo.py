"""``fuzzytune demo``: the whole workflow on the bundled defaults, with an HTML report."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="validate, sweep, tune, export and run on the simulated CAN head; write a report",
        description=(
            "Run the whole fuzzytune workflow on the bundled rule file, dataset and simulated "
            "head, and write one HTML report (tables and PNG plots) into an output folder."
        ),
    )
    p.add_argument("--out", default="demo-out", help="output folder (default: demo-out)")
    p.add_argument(
        "--quick", action="store_true", help="tiny budgets (seconds, for tests and a first look)"
    )
    p.add_argument("--rulefile", help="rule file (default: rulebases/vergence-paper.toml)")
    p.add_argument("--dataset", help="dataset folder (default: the bundled datasets/vergence)")
    p.add_argument("--head", help="head config (default: heads/sim-head.toml)")
    p.add_argument("--scene", help="simulated scene of the closed-loop runs")
    p.add_argument(
        "--start-deg",
        type=float,
        default=0.0,
        help="per-camera angle the closed-loop runs start from (default: 0, parallel)",
    )
    p.add_argument(
        "--paper-only",
        action="store_true",
        help="skip the second design (rulebases/vergence-disparity.toml)",
    )
    p.add_argument("--workers", type=int, default=2, help="local processes (default: 2)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fuzzytune import demo

    start = time.perf_counter()
    seen: list[str] = []

    def on_stage(stage: str, detail: str) -> None:
        if stage not in seen:
            seen.append(stage)
            print(f"[{len(seen)}/6 {time.perf_counter() - start:6.1f} s] {stage}: {detail}")
        else:
            print(f"            {stage}: {detail}")
        sys.stdout.flush()

    kwargs: dict[str, Any] = {}
    if args.paper_only:
        kwargs["disparity_rulefile"] = None
    for name in ("rulefile", "dataset", "head"):
        if getattr(args, name):
            kwargs[name] = Path(getattr(args, name))
    result = demo.run_demo(
        args.out,
        mode="quick" if args.quick else "full",
        scene=args.scene,
        run_start_deg=args.start_deg,
        progress=not args.quiet,
        workers=args.workers,
        on_stage=on_stage,
        **kwargs,
    )
    cols = [c for c in demo.RANKING_COLUMNS if c in result.ranking.columns]
    print()
    print("Ranking on the test split (success at 1 px; iterations of successful episodes):")
    print(result.ranking[cols].head(25).to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    if result.tuning_table is not None:
        print()
        print("Tuning (train vs test):")
        print(result.tuning_table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print()
    for run in result.runs:
        print(
            f"closed loop on the simulated CAN head, {run['design']}: {run['reason']} after "
            f"{run['steps']} steps at {run['final_theta_deg']:.2f} deg (ground truth "
            f"{run['ground_truth_deg'] or 'unknown'} deg, error {run['final_error_deg']:.2f} deg)"
        )
    print(f"[6/6 {time.perf_counter() - start:6.1f} s] output folder: {result.out_dir.resolve()}")
    print(f"report: {result.report.resolve()}")
    return 0
