"""``fuzzytune demo``: the whole workflow on the bundled defaults, with an HTML report."""

from __future__ import annotations

import argparse
import os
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
            "head, and write one HTML report (tables and PNG plots) into an output folder. "
            "Every stage is numbered and timed; the full budgets take a few minutes on 2 "
            "cores (README), --quick about a minute and a half."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", default="demo-out", help="output folder")
    p.add_argument(
        "--quick", action="store_true", help="tiny budgets (seconds, for tests and a first look)"
    )
    p.add_argument("--rulefile", help="rule file (default: rulebases/vergence-paper.toml, bundled)")
    p.add_argument("--dataset", help="dataset folder (default: the bundled dataset)")
    p.add_argument("--head", help="head config (default: heads/sim-head.toml, bundled)")
    p.add_argument("--scene", help="simulated scene of the closed-loop runs (default: the head's)")
    p.add_argument(
        "--start-deg",
        type=float,
        default=0.0,
        help="per-camera angle the closed-loop runs start from (0 = parallel)",
    )
    p.add_argument(
        "--paper-only",
        action="store_true",
        help="skip the second design (rulebases/vergence-disparity.toml)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="local processes of the sweep and the tuner",
    )
    p.add_argument(
        "--no-apps",
        action="store_true",
        help="skip the stages beyond the head (auto-MPG log, water tank, mountain car)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fuzzytune import _files, demo
    from fuzzytune.errors import FuzzytuneError

    start = time.perf_counter()
    kwargs: dict[str, Any] = {}
    if args.paper_only:
        kwargs["disparity_rulefile"] = None
        kwargs["transfer_rulefile"] = None
    for name in ("rulefile", "dataset", "head"):
        if getattr(args, name):
            kwargs[name] = Path(getattr(args, name))
    # the inputs first: an --out that is, holds or lies inside one is named as such
    inputs = demo.input_paths(**kwargs)
    _files.check_output(args.out, inputs=inputs, force=True, what="--out", folder=True)
    # The report is built in a hidden sibling folder and takes --out's place only when every
    # stage is done: a failure, Ctrl-C, SIGKILL or a full disk leaves the earlier report whole.
    staged = _files.StagedFolder(args.out, owned=demo.DEMO_ENTRIES)
    with staged as stage:
        try:
            return _run_in(args, stage, start, kwargs)
        except FuzzytuneError as err:
            # a file of the report is named where it was going to be, not by its staging path
            text = str(err)
            named = text.replace(str(stage), str(Path(args.out)))
            if named == text:
                raise
            raise FuzzytuneError(named) from None
        except OSError as err:
            if isinstance(err.filename, str) and err.filename.startswith(str(stage)):
                err.filename = str(Path(args.out)) + err.filename[len(str(stage)) :]
            raise


def _run_in(args: argparse.Namespace, stage: Path, start: float, kwargs: dict[str, Any]) -> int:
    from fuzzytune import demo

    def shown(path: Any) -> Path:
        """A path inside the staging folder as it will be after the swap."""
        try:
            return Path(args.out) / Path(path).relative_to(stage)
        except ValueError:
            return Path(path)

    def on_stage(event: demo.StageEvent) -> None:
        clock = time.perf_counter() - start
        if event.done:
            print(f"        done in {event.elapsed_s:5.1f} s: {event.detail}")
        else:
            print(f"[{event.index}/{event.total} {clock:6.1f} s] {event.name}: {event.detail}")
        sys.stdout.flush()

    result = demo.run_demo(
        stage,
        mode="quick" if args.quick else "full",
        scene=args.scene,
        run_start_deg=args.start_deg,
        progress=not args.quiet,
        workers=args.workers,
        on_stage=on_stage,
        **kwargs,
    )

    def table(df: Any) -> str:
        return str(df.to_string(float_format=lambda v: f"{v:.3g}", index=False))

    n = result.episodes_per_controller
    cols = [c for c in demo.RANKING_COLUMNS if c in result.ranking.columns]
    print()
    print(
        f"Test split, {n} episodes per controller (success = within 1 px at the end; "
        "iterations over the successful episodes):"
    )
    print(table(result.ranking[cols].head(25)))
    if result.notes:
        print(f"({len(result.notes)} notes of the engine on empty aggregates: see the report)")
    if result.tuning_table is not None:
        print()
        print("Train and test, the same starts (the tuner saw only train):")
        cols = [c for c in demo.COMPARISON_COLUMNS if c in result.tuning_table.columns]
        print(table(result.tuning_table[cols]))
    print()
    for run in result.runs:
        print(
            f"closed loop on the simulated CAN head, {run['controller']}: {run['reason']} after "
            f"{run['steps']} steps at {run['final_theta_deg']:.2f} deg (ground truth "
            f"{run['ground_truth_deg'] or 'unknown'} deg, error {run['final_error_deg']:.2f} deg)"
        )
    n_stages = len(result.timings_s)
    if not args.no_apps:
        from fuzzytune.demo_apps import APP_STAGES, run_apps

        print()
        print("Beyond the head: the same workflow on a log and on two plants (docs/data.md):")

        def on_app(name: str, detail: str, elapsed_s: float | None) -> None:
            clock = time.perf_counter() - start
            k = APP_STAGES.index(name) + 1
            if elapsed_s is None:
                print(f"[apps {k}/{len(APP_STAGES)} {clock:6.1f} s] {name}")
            else:
                print(f"        done in {elapsed_s:5.1f} s: {detail}")
            sys.stdout.flush()

        apps = run_apps(stage, mode="quick" if args.quick else "full", on_stage=on_app)
        for app in apps:
            print(f"{app.name} ({shown(app.path)}):")
            print(table(app.table))
        n_stages += len(apps)
    total = time.perf_counter() - start
    print(f"all {n_stages} stages in {total:.0f} s; report: {shown(result.report)}")
    return 0
