"""Benchmark: tune the paper's controller (and the history-based one) on the bundled train split.

Prints, from ONE run on this machine:

1. the cost of one objective evaluation (closed loop, imitation, mixed) and their ratios;
2. for each rule base, the tuning with its spec's default budget: wall time (against the
   5-minute budget of issue 5), generations, evaluations, objective before/after;
3. the train and held-out test table: untuned vs tuned vs history-based vs ref. [5]
   hill climb vs disparity search (iterations to 1 px median/p95, success rate at 1 px,
   final error);
4. the same BY HEAD (the bundled dataset is split by head: the tuner never saw the test
   heads), each design replayed with its own spec's lookup, next to the disparity-search
   baseline (linear lookup), and issue 10's target checked on the held-out heads.

Usage::

    .venv/bin/python benchmarks/bench_tune.py [--workers 2] [--maxiter N] [--popsize N]
        [--out DIR] [--starts N] [--rulebases paper history disparity transfer]

The tuned rule files and reports go to ``--out`` (default ``/tmp/fuzzytune-bench-tune``).
"""

from __future__ import annotations

import argparse
import logging
import math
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


def zncc_information(tables) -> dict[str, float]:
    """Why (zncc, depth) cannot reach 1 px in <= 3 images: the ZNCC is flat almost everywhere.

    For every logged sweep (all splits): the ZNCC baseline (median over the sweep, the level
    of unfused windows), its peak, and the angles where it is above half height
    (``baseline + (peak - baseline) / 2``). Outside that peak the ZNCC says "not fused" and
    nothing about the direction or the distance to the target, so the two-input controller
    sees only its own angle (the depth input) and gives the same step for every scene at
    that angle; the ideal step there differs between scenes by the spread of the ground
    truths. Returned: the median and range of the flat share of the sweep range, the peak
    widths, the ground-truth range and that spread in px of residual disparity (f of the
    first sweep).
    """
    import numpy as np

    flat, width, gts = [], [], []
    for t in tables:
        z = np.asarray(t.zncc, dtype=float)
        base, peak = float(np.median(z)), float(np.max(z))
        inside = z >= base + 0.5 * (peak - base)
        flat.append(1.0 - float(inside.mean()))
        width.append(float(np.ptp(t.theta_deg[inside])) if inside.any() else 0.0)
        gts.extend(float(g) for g in t.ground_truth_deg[:1])  # dominant target
    f_px = float(tables[0].f_px)
    spread_deg = max(gts) - min(gts)
    return {
        "sweeps": float(len(tables)),
        "flat_share_median": float(np.median(flat)),
        "flat_share_min": float(np.min(flat)),
        "flat_share_max": float(np.max(flat)),
        "peak_width_min_deg": float(np.min(width)),
        "peak_width_max_deg": float(np.max(width)),
        "gt_min_deg": min(gts),
        "gt_max_deg": max(gts),
        "spread_px": 2.0 * f_px * math.tan(math.radians(spread_deg)),
        "one_px_deg": math.degrees(math.atan(1.0 / (2.0 * f_px))),
    }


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
        default=["paper", "history", "disparity", "transfer"],
        choices=("paper", "history", "disparity", "transfer"),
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
        data = train_disp if n in ("disparity", "transfer") else train
        if spec.objective == "closed-loop":  # e.g. transfer: no imitation part to time
            cl, _ = build_objective("closed-loop", rulebases[n], data, spec=spec, starts=starts)
            t_cl = _time(lambda cl=cl, rb=rulebases[n]: cl(rb), 10)
            print(
                f"{n:8s} closed-loop {t_cl * 1e3:7.2f} ms ({len(cl.tables)} sweeps x {starts} "
                "starts; its spec's objective)"
            )
            continue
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
    # each design with its own spec's replay settings (the transfer design interpolates the
    # sweeps: lookup = "linear"); the baselines once per distinct setting
    parts, seen = [], set()
    for n in names:
        config = replay_config(specs[n].closed_loop)
        part = evaluate_table(
            {k: v for k, v in controllers.items() if k.rsplit("-", 1)[0] == n},
            ev_train,
            ev_test,
            starts=max(starts, 24),
            seed=args.seed + 1,  # other starts than the tuning's
            config=config,
            baselines=config.lookup not in seen,
        )
        seen.add(config.lookup)
        parts.append(part.assign(lookup=config.lookup))
    import pandas as pd

    table = pd.concat(parts, ignore_index=True)
    print(f"\n(table computed in {time.perf_counter() - t0:.1f} s; starts differ from tuning's)")
    cols = [
        "controller",
        "lookup",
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

    test_rows = table[table["split"] == "test"].set_index("controller")
    if {"paper-tuned", "history-tuned"} <= set(test_rows.index):
        p, h = test_rows.loc["paper-tuned"], test_rows.loc["history-tuned"]
        better = h["objective"] < p["objective"] and h["success_rate"] >= p["success_rate"]
        print(
            f"\nhistory input (Section IV) vs the two-input design, both tuned, test split: "
            f"success {h['success_rate']:.1%} vs {p['success_rate']:.1%}, objective "
            f"{h['objective']:.2f} vs {p['objective']:.2f} -> "
            + ("the history input beats it" if better else "the history input does NOT beat it")
        )
    sweeps = [d.table for d in ev_train + ev_test if d.table is not None and d.ground_truth_deg]
    z = zncc_information(sweeps)
    print(
        "\n## Why the two-input (zncc, depth) design cannot reach <= 3 iterations at >= 95 %\n"
        f"Over the {int(z['sweeps'])} logged sweeps (all splits) the ZNCC is below half "
        f"height of its peak on {z['flat_share_median']:.0%} of the sweep range (median; "
        f"{z['flat_share_min']:.0%}-{z['flat_share_max']:.0%}); the peak is only "
        f"{z['peak_width_min_deg']:.1f}-{z['peak_width_max_deg']:.1f} deg wide (1 px = "
        f"{z['one_px_deg']:.3f} deg). Outside it the ZNCC says 'not fused', not which way "
        "or how far, so the controller acts on its own angle (the depth input) alone and "
        "takes the same step for every scene at that angle, while the targets lie at "
        f"{z['gt_min_deg']:.2f}-{z['gt_max_deg']:.2f} deg: the ideal step at one angle "
        f"differs between scenes by up to {z['spread_px']:.0f} px. From most starts it must "
        "search (overshoot, see the ZNCC drop, come back), hence the success rates and "
        "iteration counts of the paper/history rows above. The signed disparity measures "
        "direction and distance in px from one image pair: the disparity rows reach the "
        "target."
    )
    table.to_csv(out / "table.csv", index=False)
    heads = by_head(controllers, specs, starts=max(starts, 24), seed=args.seed + 1)
    heads.to_csv(out / "by_head.csv", index=False)
    print(f"\nfiles: {out}")
    return 0


def by_head(controllers, specs, *, starts: int, seed: int):
    """Success at 1 px and iterations per head and split, every design with its own lookup."""
    import pandas as pd

    from fuzzytune.evaluation.replay import ReplayConfig
    from fuzzytune.evaluation.sweep import sweep
    from fuzzytune.recordings.catalog import open_dataset

    ds = open_dataset(DATASET)
    head = {n: ds[n].head for n in ds.names()}
    frames = []
    for name, rb in controllers.items():
        spec = specs[name.rsplit("-", 1)[0]]
        df = sweep(
            rb,
            [DATASET],
            aggregations=rb.methods.aggregation,
            defuzzifications=rb.methods.defuzzification,
            baselines=False,
            starts=starts,
            seed=seed,
            progress=False,
            config=replay_config(spec.closed_loop),
        )
        frames.append(df.assign(controller=name))
    base = sweep(
        None,
        [DATASET],
        baselines=["disparity"],
        starts=starts,
        seed=seed,
        progress=False,
        config=ReplayConfig(lookup="linear"),
    )
    frames.append(base)
    df = pd.concat(frames, ignore_index=True)
    df["head"] = df["recording"].map(head)
    rows = []
    for (split, h, c), g in df.groupby(["split", "head", "controller"]):
        it = g.loc[g["success"] > 0, "iters_1px"]
        rows.append(
            {
                "split": split,
                "head": h,
                "controller": c,
                "episodes": len(g),
                "success_rate": float(g["success"].mean()),
                "iters_1px_median": float(it.median()) if len(it) else math.nan,
                "iters_1px_p95": float(it.quantile(0.95)) if len(it) else math.nan,
            }
        )
    table = pd.DataFrame(rows)
    cell = table.assign(
        cell=[
            f"{r.success_rate:.0%} {r.iters_1px_median:g}/{r.iters_1px_p95:g}"
            for r in table.itertuples()
        ]
    )
    wide = cell.pivot(index=["split", "head"], columns="controller", values="cell")
    wide = wide.sort_index(level=0, ascending=False).reset_index()
    print("\n## By head (success within 1 px, iterations median/p95); test = never tuned on")
    print(markdown_table(wide))
    for split in ("test", "train"):
        part = df[df["split"] == split]
        print(f"\n{split} heads, all episodes:")
        for c, g in part.groupby("controller"):
            it = g.loc[g["success"] > 0, "iters_1px"]
            print(
                f"  {c:18s} success {g['success'].mean():6.1%}  median {it.median():g}  "
                f"p95 {it.quantile(0.95):g}  ({len(g)} episodes)"
            )
    test = table[table["split"] == "test"].set_index(["head", "controller"])["success_rate"]
    for c in [c for c in controllers if c.startswith("transfer")]:
        part = df[(df["split"] == "test") & (df["controller"] == c)]
        it = part.loc[part["success"] > 0, "iters_1px"]
        worst = min(test.loc[(h, c)] - test.loc[(h, "disparity")] for h in part["head"].unique())
        ok = (
            part["success"].mean() >= 0.98
            and it.median() <= 2
            and it.quantile(0.95) <= 4
            and worst >= 0
        )
        print(
            f"issue 10 target on the held-out heads for {c} (>= 98 %, median <= 2, p95 <= 4, "
            f"not below the disparity baseline on any head): {'MET' if ok else 'NOT met'}"
        )
    return table


if __name__ == "__main__":
    raise SystemExit(main())
