"""Benchmark: tune the paper's controller (and the history-based one) on the bundled train split.

Prints, from ONE run on this machine:

1. the cost of one objective evaluation (closed loop, imitation, mixed) and their ratios;
2. for each rule base, the tuning with its spec's default budget: wall time (against the
   5-minute budget of issue 5), generations, evaluations, objective before/after;
3. the train and held-out test table: untuned vs tuned vs history-based vs ref. [5]
   hill climb vs disparity search (iterations to 1 px median/p95, success rate at 1 px,
   final error).

Usage::

    .venv/bin/python benchmarks/bench_tune.py [--workers 2] [--maxiter N] [--popsize N]
        [--out DIR] [--starts N] [--rulebases paper history disparity]

The tuned rule files and reports go to ``--out`` (default ``/tmp/fuzzytune-bench-tune``).
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from fuzzytune.evaluation._params import load_tune_spec
from fuzzytune.evaluation.objectives import (
    build_objective,
    evaluate_table,
    overfit_warnings,
    replay_config,
    split_recordings,
)
from fuzzytune.evaluation.report import markdown_table
from fuzzytune.evaluation.tune import tune
from fuzzytune.formats.toml import load_rulebase

ROOT = Path(__file__).resolve().parents[1]
DATASET = ROOT / "datasets" / "vergence"
BUDGET_S = 300.0


def _time(f, n: int = 20) -> float:
    f()
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--maxiter", type=int)
    ap.add_argument("--popsize", type=int)
    ap.add_argument("--starts", type=int)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="/tmp/fuzzytune-bench-tune")
    ap.add_argument(
        "--rulebases",
        nargs="+",
        default=["paper", "history", "disparity"],
        choices=("paper", "history", "disparity"),
        help="rulebases/vergence-NAME.toml to tune (each with its NAME.tune.toml)",
    )
    ap.add_argument("--progress", action="store_true")
    ap.add_argument(
        "--table-only",
        action="store_true",
        help="skip tuning: read the tuned files of an earlier run from --out",
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    train, test = split_recordings([DATASET])
    train_disp, _ = split_recordings([DATASET], with_disparity=True)
    print(
        f"dataset: {len(train)} train / {len(test)} test recordings "
        f"({sum(d.table is not None for d in train)} train sweeps), "
        f"loaded in {time.perf_counter() - t0:.2f} s"
    )

    names = list(args.rulebases)
    rulebases = {n: load_rulebase(ROOT / "rulebases" / f"vergence-{n}.toml") for n in names}
    specs = {n: load_tune_spec(ROOT / "rulebases" / f"vergence-{n}.tune.toml") for n in names}

    print("\n## Cost of one objective evaluation (train split)")
    for n in names if not args.table_only else []:
        spec = specs[n]
        starts = args.starts or int(spec.closed_loop.get("starts", 24))
        data = train_disp if n == "disparity" else train
        mixed, imit = build_objective("mixed", rulebases[n], data, spec=spec, starts=starts)
        cl = mixed.parts[0][1]
        rb = rulebases[n]
        t_cl = _time(lambda cl=cl, rb=rb: cl(rb), 10)
        t_im = _time(lambda imit=imit, rb=rb: imit(rb), 50)
        t_mx = _time(lambda mixed=mixed, rb=rb: mixed(rb), 10)
        print(
            f"{n:8s} closed-loop {t_cl * 1e3:7.2f} ms ({len(cl.tables)} sweeps x {starts} starts)"
            f" | imitation {t_im * 1e3:6.2f} ms ({imit.n} observations)"
            f" | mixed {t_mx * 1e3:7.2f} ms | closed-loop / imitation = {t_cl / t_im:5.1f}x"
        )

    tuned = {}
    if not args.table_only:
        print(f"\n## Tuning with the default budget (workers={args.workers})")
    for n in names if not args.table_only else []:
        res = tune(
            ROOT / "rulebases" / f"vergence-{n}.toml",
            [DATASET],
            maxiter=args.maxiter,
            popsize=args.popsize,
            seed=args.seed,
            workers=args.workers,
            starts=args.starts,
            out=out / f"vergence-{n}-tuned.toml",
            report=out / f"report-{n}",
            checkpoint=out / f"checkpoint-{n}.json",
            progress=args.progress,
            evaluate=False,
        )
        tuned[n] = res
        print(
            f"{n:8s} {res.elapsed_s:7.1f} s ({res.elapsed_s / BUDGET_S:.2f} of the 5-min budget)"
            f" | {res.nit} generations, {res.nfev} evaluations"
            f" ({res.nfev / res.elapsed_s:.0f}/s) | objective {res.fun_initial:.3f} -> "
            f"{res.fun:.3f} ({res.fun / res.fun_initial:.2f}x) | {res.message}"
            f" | polish {res.polish.get('method')}: "
            f"{'accepted' if res.polish.get('accepted') else 'rejected'}"
        )

    controllers = {}
    for n in names:
        controllers[f"{n}-untuned"] = rulebases[n]
        controllers[f"{n}-tuned"] = (
            tuned[n].rulebase if n in tuned else load_rulebase(out / f"vergence-{n}-tuned.toml")
        )
    ev_train, ev_test = split_recordings([DATASET], with_disparity=True)
    spec0 = specs[names[0]]
    starts = args.starts or int(spec0.closed_loop.get("starts", 24))
    t0 = time.perf_counter()
    table = evaluate_table(
        controllers,
        ev_train,
        ev_test,
        starts=max(starts, 24),
        seed=args.seed + 1,  # other starts than the tuning's
        config=replay_config(spec0.closed_loop),
    )
    print(f"\n(table computed in {time.perf_counter() - t0:.1f} s; starts differ from tuning's)")
    cols = [
        "controller",
        "episodes",
        "iters_1px_median",
        "iters_1px_p95",
        "success_rate",
        "success_2px_rate",
        "final_error_px_median",
        "final_error_deg_median",
        "objective",
    ]
    for split in ("test", "train"):
        print(f"\n## {split} split")
        print(markdown_table(table[table["split"] == split][cols].reset_index(drop=True)))
    for w in overfit_warnings(table, controllers=[f"{n}-tuned" for n in names]):
        print(f"warning: {w}")
    table.to_csv(out / "table.csv", index=False)
    print(f"\nfiles: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
