"""``fuzzytune sweep``: every method combination and the baselines against sweep recordings."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from fuzzytune import _files
from fuzzytune.cli._args import SEED_MAX, int_in, positive_float
from fuzzytune.cli._generic import _refuse_chained, add_target_args, run_sweep, wants_generic
from fuzzytune.errors import FuzzytuneError
from fuzzytune.rulebase.model import (
    AGGREGATION_METHODS,
    DEFUZZIFICATION_METHODS,
    MAMDANI_DEFUZZIFICATION,
)

SHOWN = [
    "rank",
    "label",
    "episodes",
    "success_rate",
    "iters_1px_median",
    "iters_1px_p95",
    "iters_2px_median",
    "final_error_px_median",
    "false_fixation_rate",
    "zncc_ratio_median",
]


def _names(values: list[str] | None, known: tuple[str, ...], what: str) -> list[str]:
    if not values:
        return list(known)
    out = [v.strip() for item in values for v in item.split(",") if v.strip()]
    bad = [v for v in out if v not in known]
    if bad:
        raise FuzzytuneError(
            f"unknown {what} {', '.join(map(repr, bad))}; known: {', '.join(known)}"
        )
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="compare method combinations and baselines on sweep recordings",
        description=(
            "Replay RULEFILE with every aggregation x defuzzification combination and the "
            "baselines (ref. [5] hill climb, disparity search, oracle) in closed loop against "
            "sweep recordings; write a row per episode, print the ranking, draw the plots."
        ),
    )
    p.add_argument("rulefile", metavar="RULEFILE", help="rule file (TOML)")
    p.add_argument(
        "--recordings",
        nargs="+",
        metavar="DIR",
        help="recording folders or folders of recordings (default: the bundled dataset)",
    )
    p.add_argument("--aggregation", nargs="+", metavar="M", help="default: all")
    p.add_argument("--defuzzification", nargs="+", metavar="M", help="default: all")
    p.add_argument(
        "--starts", type=int_in(1, 10**6), default=100, help="random starts per recording"
    )
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=0, help="random seed")
    p.add_argument(
        "--split",
        metavar="NAME",
        help="only recordings of this split (train or test, from the dataset's split.toml)",
    )
    p.add_argument(
        "--lookup",
        choices=("nearest", "linear"),
        default="linear",
        help="observation linearly interpolated between the two recorded angles around the "
        "head's (default) or the one at the nearest recorded angle",
    )
    p.add_argument("--max-steps", type=int_in(1, 10**6), default=40, help="step budget per episode")
    p.add_argument("--no-baselines", action="store_true", help="fuzzy combinations only")
    p.add_argument(
        "--max-step-deg", type=positive_float, help="servo limit per move (default: none)"
    )
    p.add_argument(
        "--on-min",
        choices=("clip", "return"),
        default="clip",
        help="a move past 0 deg is clipped (default) or returns the head to its start",
    )
    p.add_argument(
        "--out",
        default="sweep-results",
        metavar="DIR",
        help="output folder (created; its episodes/ranking/plot files are replaced)",
    )
    p.add_argument("--format", choices=("csv", "parquet"), default="csv")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="'serial', 'processes' (default) or a Dask scheduler address (tcp://host:8786); "
        "work is sent to a scheduler as pickles: use only one you trust",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_target_args(p)
    p.set_defaults(func=run)


def _default_recordings() -> list[str]:
    from fuzzytune.recordings.catalog import bundled_dataset_dir

    return [str(bundled_dataset_dir())]


def _jsonable(v: object) -> object:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if hasattr(v, "item"):
        return _jsonable(v.item())  # numpy scalar
    return v


def run(args: argparse.Namespace) -> int:
    from fuzzytune.evaluation._parallel import terminate_as_interrupt

    # SIGTERM like Ctrl-C: the workers are stopped, one line, exit 130
    with terminate_as_interrupt():
        if wants_generic(args):
            return run_sweep(args)
        return _run(args)


#: What ``sweep`` writes into ``--out`` (besides ``episodes.parquet`` with --format parquet).
OUTPUT_FILES = ("episodes.csv", "episodes.parquet", "ranking.csv", "heatmap.png", "scenes.png")


def _run(args: argparse.Namespace) -> int:
    from fuzzytune.evaluation.replay import ReplayConfig, ServoLimits
    from fuzzytune.evaluation.sweep import load_tables, summarize, sweep

    aggs = _names(args.aggregation, AGGREGATION_METHODS, "aggregation")
    defs = _names(args.defuzzification, DEFUZZIFICATION_METHODS, "defuzzification")
    if not args.defuzzification:  # the default sweep: the methods of a Mamdani rule base
        defs = list(MAMDANI_DEFUZZIFICATION)
    if args.starts < 1:
        raise FuzzytuneError(f"--starts must be >= 1, got {args.starts}")
    _refuse_chained(args.rulefile, "sweep")
    out = Path(args.out)
    recordings = args.recordings or _default_recordings()
    # The output folder must not be, contain or lie inside an input (rule file, recordings).
    _files.check_output(
        out, inputs=[args.rulefile, *recordings], force=True, what="--out", folder=True
    )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise FuzzytuneError(
            f"--out {args.out}: cannot create the output folder: {err.strerror or err}"
        ) from None
    for name in OUTPUT_FILES:  # before any work: a folder in a file's place
        place = out / name
        if place.is_dir() and not place.is_symlink():
            raise FuzzytuneError(f"{place}: --out: is a folder; sweep writes a file of this name")
    tables = load_tables(recordings, split=args.split, with_disparity=not args.no_baselines)
    df = sweep(
        args.rulefile,
        tables,
        aggregations=aggs,
        defuzzifications=defs,
        baselines=not args.no_baselines,
        starts=args.starts,
        seed=args.seed,
        scheduler=args.scheduler,
        progress=not args.quiet and not args.json,
        config=ReplayConfig(
            max_steps=args.max_steps,
            lookup=args.lookup,
            limits=ServoLimits(max_step_deg=args.max_step_deg, on_min=args.on_min),
        ),
    )
    ranking = summarize(df)
    table_path = out / f"episodes.{args.format}"
    ranking_path = out / "ranking.csv"
    # Each table is written whole to a temporary file and renamed (a kill or a full disk
    # leaves the old table or none, never a torn one; a full disk names the table).
    if args.format == "parquet":
        _files.atomic_write_with(
            table_path, lambda fh: df.to_parquet(fh, index=False), what="episodes table"
        )
    else:
        # Baselines have no methods: '-' in the CSV (not an empty cell), so a reader sees
        # one type per column (no pandas DtypeWarning).
        methods = ("aggregation", "defuzzification")
        filled = {c: df[c].where(df[c].map(lambda v: isinstance(v, str) and v != ""), "-")
                  for c in methods if c in df}  # fmt: skip
        _files.atomic_write(
            table_path, df.assign(**filled).to_csv(index=False), what="episodes table"
        )
    _files.atomic_write(ranking_path, ranking.to_csv(index=False), what="ranking table")
    plots: list[str] = []
    if not args.no_plots:
        from fuzzytune.plots.sweep import save_sweep_plots

        curves = {t.recording_id: (t.theta_deg, t.zncc) for t in tables}
        gts = {t.recording_id: t.ground_truth_deg for t in tables}
        plots = [str(p) for p in save_sweep_plots(df, curves, out, ground_truth_deg=gts)]
    if args.json:
        doc = {
            "episodes": len(df),
            "recordings": sorted(df["recording"].unique().tolist()),
            "table": str(table_path),
            "ranking_file": str(ranking_path),
            "plots": plots,
            "ranking": [
                {k: _jsonable(v) for k, v in row.items()}
                for row in ranking.to_dict(orient="records")
            ],
        }
        json.dump(doc, sys.stdout, indent=2)
        print()
        return 0
    n_rec = df["recording"].nunique()
    print(f"{len(df)} episodes on {n_rec} recording(s), {args.starts} starts each")
    import pandas as pd  # imported when the command runs, not for --help

    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(ranking[SHOWN].to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    print(f"table: {table_path}")
    print(f"ranking: {ranking_path}")
    for p in plots:
        print(f"plot: {p}")
    return 0
