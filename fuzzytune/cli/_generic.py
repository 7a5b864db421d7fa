"""``sweep`` and ``tune`` on any controller: ``--data FILE.data.toml`` or ``--plant SPEC``.

Next to today's ``--recordings`` (the stereo head), the two commands take a tabular log
(imitation: RMSE/MAE against the described targets) or a plant (closed loop: IAE, ITAE,
overshoot, settling time or return over seeded episodes); see docs/data.md. The heavy work is
in :mod:`fuzzytune.evaluation.generic`, imported only when one of these runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from fuzzytune.cli._args import int_in

__all__ = ["add_target_args", "wants_generic", "run_sweep", "run_tune"]

METRICS = ("rmse", "mae", "iae", "itae", "overshoot", "settling_time_s", "return")


def add_target_args(p: argparse.ArgumentParser) -> None:
    """``--data``, ``--plant``, ``--episodes``, ``--test-episodes``, ``--metric``."""
    g = p.add_argument_group("any controller (instead of --recordings; docs/data.md)")
    g.add_argument(
        "--data",
        metavar="FILE.data.toml",
        help="a data description: CSV/Parquet logs, which column feeds which input, the "
        "target columns and the split by episode",
    )
    g.add_argument(
        "--plant",
        metavar="SPEC",
        help="a plant for closed loop: tank, stereo-head, replay:DATASET, gymnasium:ENV-ID, "
        "control:MODULE:FUNCTION, fmu:PATH.fmu or python:MODULE:FUNCTION",
    )
    g.add_argument(
        "--episodes",
        type=int_in(1, 100_000),
        default=20,
        help="plant episodes: held-out ones for sweep, train ones for tune (default 20; "
        "replay:DATASET: start-major over its test/train recordings)",
    )
    g.add_argument(
        "--test-episodes",
        type=int_in(1, 100_000),
        default=20,
        help="held-out plant episodes of tune's table (default 20)",
    )
    g.add_argument(
        "--metric",
        metavar="METRIC",
        help="objective/ranking: rmse (default for --data), mae; for --plant iae (the "
        "default, or the plant's own ranking), itae, overshoot, settling_time_s, return "
        "(maximised) or the plant's own metrics (stereo-head: within_1px, pursuit_error_px, "
        "...; replay: success_rate, iters_1px_median, ...)",
    )


def wants_generic(args: argparse.Namespace) -> bool:
    """True when ``--data`` or ``--plant`` was given (and then never with ``--recordings``)."""
    from fuzzytune.errors import FuzzytuneError

    data, plant = getattr(args, "data", None), getattr(args, "plant", None)
    if data and plant:
        raise FuzzytuneError("--data and --plant: give one (a log or a plant), not both")
    if (data or plant) and getattr(args, "recordings", None):
        raise FuzzytuneError(
            "--recordings is for the stereo head; leave it out with --data/--plant"
        )
    return bool(data or plant)


def _metric_ok(args: argparse.Namespace) -> str | None:
    from fuzzytune.errors import FuzzytuneError

    m = args.metric
    if m is None:
        return None
    if args.data and m not in ("rmse", "mae"):
        raise FuzzytuneError(f"--metric {m}: a log is scored by rmse or mae")
    if args.plant and m in ("rmse", "mae"):
        raise FuzzytuneError(
            f"--metric {m}: a plant is scored by iae, itae, overshoot, settling_time_s or return"
        )
    return str(m)


def _load(rulefile: str, command: str, *, chained: bool = True) -> Any:
    """The rule file; ``chained=False`` refuses a chained one in one line, before any work.

    ``--data``/``--plant`` run chained rule files (and held outputs) through the one engine
    choice, :func:`fuzzytune.engines.engine_for`; a swept method a chained file cannot take
    (an aggregation other than max/probor of a tested output) is that row's error."""
    from fuzzytune.formats.toml import load_rulebase
    from fuzzytune.rulebase.chain import refuse_chained

    rb = load_rulebase(rulefile)
    if not chained:
        refuse_chained(rb, command)
    return rb


def _refuse_chained(rulefile: str, command: str) -> None:
    """The head's ``sweep``/``tune`` (recordings): a chained rule file is refused in one line
    up front (the vergence objectives and the head's tuning spec are not checked for one)."""
    _load(rulefile, command, chained=False)


def _print_table(df: Any, as_json: bool, extra: dict[str, object]) -> None:
    import pandas as pd

    if as_json:
        from fuzzytune.cli._output import dumps

        doc = dict(extra)
        doc["table"] = json.loads(df.to_json(orient="records"))
        print(dumps(doc, indent=1))
        return
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda x: f"{x:.4g}"))


def run_sweep(args: argparse.Namespace) -> int:
    """``fuzzytune sweep RULEFILE --data F | --plant S``: rank the 20 combinations."""
    from fuzzytune import _files
    from fuzzytune.errors import FuzzytuneError
    from fuzzytune.evaluation import generic

    metric = _metric_ok(args)
    rb = _load(args.rulefile, "sweep")
    inputs = [args.rulefile] + ([args.data] if args.data else [])
    out = Path(args.out)
    _files.check_output(out, inputs=inputs, force=True, what="--out", folder=True)
    progress = not args.quiet and not args.json
    scheduler = args.scheduler or "processes"
    if args.data:
        df = generic.sweep_data(rb, args.data, scheduler=scheduler, progress=progress)
        if metric == "mae":
            df = df.sort_values(["mae", "controller"], kind="stable").reset_index(drop=True)
            df["rank"] = range(1, len(df) + 1)
    else:
        df = generic.sweep_plant(
            rb,
            args.plant,
            episodes=args.episodes,
            metric=metric,
            scheduler=scheduler,
            progress=progress,
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise FuzzytuneError(
            f"--out {args.out}: cannot create the output folder: {err.strerror or err}"
        ) from None
    ranking = out / "ranking.csv"
    _files.atomic_write(ranking, df.to_csv(index=False).encode())
    _print_table(df, args.json, {"ranking_file": str(ranking)})
    if not args.json:
        print(f"ranking: {ranking}")
    return 0


def run_tune(args: argparse.Namespace) -> int:
    """``fuzzytune tune RULEFILE --data F | --plant S --out TUNED.toml``: tune, then the table."""
    from fuzzytune import _files
    from fuzzytune.errors import TuneError
    from fuzzytune.evaluation import generic
    from fuzzytune.formats.toml import save_rulebase

    metric = _metric_ok(args)
    inputs = (
        [args.rulefile] + ([args.data] if args.data else []) + ([args.spec] if args.spec else [])
    )
    _files.check_output(args.out, inputs=inputs, force=args.force, what="--out", error=TuneError)
    if args.report:
        _files.check_output(
            args.report, inputs=inputs, force=True, what="--report", folder=True, error=TuneError
        )
    rb = _load(args.rulefile, "tune")
    budget = "default" if args.budget in (None, "spec") else args.budget
    res = generic.tune_on(
        rb,
        data=args.data,
        plant=args.plant,
        metric=metric,
        spec=args.spec,
        budget=budget,
        maxiter=getattr(args, "maxiter", None),
        popsize=getattr(args, "popsize", None),
        polish=getattr(args, "polish", None),
        patience=getattr(args, "patience", None),
        train_episodes=args.episodes,
        test_episodes=args.test_episodes,
        seed=args.seed or 0,
        workers=args.workers,
        scheduler=args.scheduler,
        checkpoint=args.checkpoint,
        progress=not args.quiet and not args.json,
        baselines=not args.no_baselines,
    )
    save_rulebase(res.rulebase, args.out, template=args.rulefile)
    table_file = None
    if args.report:
        report = Path(args.report)
        report.mkdir(parents=True, exist_ok=True)
        table_file = report / "heldout.csv"
        _files.atomic_write(table_file, res.table.to_csv(index=False).encode())
    extra: dict[str, object] = {
        "rulefile": str(args.out),
        "fun_initial": res.result.fun_initial,
        "fun": res.result.fun,
        "nfev": res.result.nfev,
        "elapsed_s": res.elapsed_s,
        "baselines": res.baselines,
    }
    if not args.json:
        r = res.result
        print(
            f"objective {r.fun_initial:.4g} -> {r.fun:.4g} ({r.nit} generations, {r.nfev} "
            f"evaluations, {res.elapsed_s:.1f} s; {r.message})",
            file=sys.stdout,
        )
        print(f"tuned rule file: {args.out}")
        if table_file:
            print(f"table: {table_file}")
    _print_table(res.table, args.json, extra)
    return 0
