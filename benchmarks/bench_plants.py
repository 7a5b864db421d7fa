"""Benchmark: closed-loop plants and the 20-combination sweep on issue 22's three applications.

Prints, from ONE run on this machine (each part with its wall time):

(a) tank (``--plant tank``, python-control): ``rulebases/tank.toml`` (fuzzylite's import,
    its rules extended to the 3 x 3 table of a fuzzy PI) untuned and tuned by
    ``fuzzytune.evaluation.generic.tune_on`` (IAE on the train seeds, with tank.tune.toml: the
    scaling gains of level, rate and valve with the terms, mirrored about the setpoint) next
    to a PID tuned on the same train seeds in the same run with the same budget (as many
    objective evaluations as the rule base's tuning made, polish included; both see the same
    valve limits and setpoint sequences); the tank table: train and held-out IAE of the
    untuned and tuned rule file and the PID, with each one's evaluations and seconds; then the
    held-out IAE per setpoint step, by the step's size and sign, of the tuned rule file and
    the PID. Issue 22's target: tuned fuzzy held-out IAE <= the PID's.
(b) MountainCarContinuous-v0 (gymnasium): ``rulebases/mountain-car.toml`` untuned and tuned
    for ``return``; mean return over 100 seeded held-out episodes next to gymnasium's "solved"
    threshold (90).
(c) the sweep: every aggregation x defuzzification (20) of each rule file, ranked on auto-MPG's
    validation rows (RMSE, with linear regression and the train mean), on tank test seeds (IAE)
    and on mountain-car test seeds (return); the top rows of each.

The machine this runs on is shared: budgets are options (``--budget``, ``--tank-train``,
``--mc-train``, ``--sweep-episodes``, ``--tank-plant``; ``--tank-seed`` another tank problem:
the optimiser's seed and other train/held-out episodes; ``--tank-patience`` its early stop);
the defaults (budget small, the tank's 15 generations all run, tank 16 train / 50 test seeds,
mountain car 4 train seeds, 5 seeds per swept combination) took 15 min on 2 loaded cores
(mountain-car tuning 11 of them; measured before the tank's early stop was turned off).
The tank rule file declares its output default (0: hold the valve), since ``min`` aggregation
of its rules is empty wherever two of them fire; the sweep gives 0 to a tank rule file's outputs
that declare none.

Usage::

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_plants.py [--parts tank mc sweep]
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from fuzzytune.evaluation.generic import sweep_data, sweep_plant, tune_on
from fuzzytune.formats.toml import load_rulebase

ROOT = Path(__file__).resolve().parents[1]
MC = "gymnasium:MountainCarContinuous-v0"
SOLVED = 90.0


def _show(df, columns: list[str], rows: int | None = None) -> None:
    print(
        (df if rows is None else df.head(rows))[columns].to_string(index=False, float_format="%.3f")
    )


def tank(args: argparse.Namespace) -> None:
    rb = load_rulebase(ROOT / "rulebases" / "tank.toml")
    t0 = time.perf_counter()
    res = tune_on(
        rb,
        plant=args.tank_plant,
        metric="iae",
        budget=args.budget,
        train_episodes=args.tank_train,
        test_episodes=args.tank_test,
        seed=args.tank_seed,
        patience=args.tank_patience,
        progress=False,
    )
    dt = time.perf_counter() - t0
    r = res.result
    pid_name = next(iter(res.baselines), "PID (tuned)")
    pid_s = res.baseline_s.get(pid_name, float("nan"))
    gains = ", ".join(n for n in r.names if n.endswith(".scale")) or "none"
    print(
        f"\n(a) tank: --plant {args.tank_plant}, budget {args.budget}, {args.tank_train} train / "
        f"{args.tank_test} test seeds (seed {args.tank_seed}, patience {args.tank_patience}); "
        f"fuzzy: {len(r.names)} parameters "
        f"(gains: {gains}), "
        f"{r.nit} generations, {r.nfev} evaluations, "
        f"{dt - pid_s:.1f} s; PID: 3 gains, {res.baseline_evaluations.get(pid_name, 0)} "
        f"evaluations (the same budget), {pid_s:.1f} s, (kp, ki, kd) = "
        f"{', '.join(f'{v:.3f}' for v in res.baselines.get(pid_name, []))}"
    )
    _show(
        res.table,
        ["controller", "split", "episodes", "iae", "itae", "overshoot", "settling_time_s"],
    )
    iae = res.table.set_index(["controller", "split"])["iae"]
    print("\ntank table: mean IAE (m s) per episode, train and held-out seeds, one run")
    print(f"{'controller':<24}{'train':>10}{'held-out':>10}")
    for name in (f"{rb.name} untuned", f"{rb.name} tuned", pid_name):
        print(f"{name:<24}{iae[(name, 'train')]:>10.3f}{iae[(name, 'test')]:>10.3f}")
    _by_step(args, res, pid_name)
    fuzzy, pid = float(iae[(f"{rb.name} tuned", "test")]), float(iae[(pid_name, "test")])
    print(
        f"target (issue 22): tuned fuzzy held-out IAE {fuzzy:.3f} <= PID {pid:.3f}: "
        f"{'MET' if fuzzy <= pid else 'NOT MET'} (ratio {fuzzy / pid:.3f})"
    )


#: Setpoint-step bins of the per-step table (m; error at the step: > 0 fill, < 0 drain).
STEP_BINS = ((-2.0, -0.3), (-0.3, -0.1), (-0.1, 0.0), (0.0, 0.1), (0.1, 0.3), (0.3, 2.0))


def _by_step(args: argparse.Namespace, res: Any, pid_name: str) -> None:
    """Held-out IAE per setpoint step, by the step's size and sign (the first step: the
    start's error), of the tuned rule base and the PID on the same held-out seeds (each hold
    from its step to the next)."""
    import numpy as np

    from fuzzytune.evaluation.generic import FuzzyPolicy, plant_seeds
    from fuzzytune.plants import make_plant, run_episode

    plant = make_plant(args.tank_plant)
    seeds = plant_seeds(plant, "test", args.tank_test, args.tank_seed)
    rows: dict[str, list[tuple[float, float]]] = {"fuzzy": [], "pid": []}
    for key, make in (
        ("fuzzy", lambda: FuzzyPolicy(res.rulebase)),
        ("pid", lambda: plant.baseline(res.baselines[pid_name])),
    ):
        for s in seeds:
            ep = run_episode(plant, make(), s, keep=True)
            e, sp = ep.observations["error"], ep.observations["setpoint"]
            cut = [*np.flatnonzero(np.r_[True, np.diff(sp) != 0]).tolist(), e.size - 1]
            for a, b in zip(cut[:-1], cut[1:]):
                seg = np.abs(e[a : b + 1])
                step = float(e[0] if a == 0 else sp[a] - sp[a - 1])  # the same for both
                rows[key].append((step, float(np.sum(seg[1:] + seg[:-1]) / 2 * plant.dt_s)))
    print("\nheld-out IAE per setpoint step (m s), by the step (> 0: fill, < 0: drain)")
    print(f"{'step (m)':<16}{'steps':>6}{'tuned':>9}{'PID':>9}{'ratio':>8}")
    fz, pd_ = np.array(rows["fuzzy"]), np.array(rows["pid"])
    for lo, hi in STEP_BINS:
        m = (fz[:, 0] >= lo) & (fz[:, 0] < hi)
        if m.any():
            a, b = fz[m, 1].mean(), pd_[m, 1].mean()
            print(f"[{lo:+.1f}, {hi:+.1f}){'':<3}{int(m.sum()):>6}{a:>9.3f}{b:>9.3f}{a / b:>8.3f}")


def mountain_car(args: argparse.Namespace) -> None:
    rb = load_rulebase(ROOT / "rulebases" / "mountain-car.toml")
    t0 = time.perf_counter()
    res = tune_on(
        rb,
        plant=MC,
        metric="return",
        budget=args.budget,
        train_episodes=args.mc_train,
        test_episodes=100,
        progress=False,
    )
    dt = time.perf_counter() - t0
    r = res.result
    print(
        f"\n(b) {MC}: budget {args.budget}, {args.mc_train} train seeds, 100 held-out seeds; "
        f"{len(r.names)} parameters, {r.nit} generations, {r.nfev} evaluations; {dt:.1f} s"
    )
    _show(res.table, ["controller", "split", "episodes", "return", "steps"])
    test = res.table[res.table["split"] == "test"].set_index("controller")["return"]
    for name in (f"{rb.name} untuned", f"{rb.name} tuned"):
        v = float(test[name])
        print(
            f"target (issue 22): {name}: mean return over 100 held-out episodes {v:.2f} >= "
            f"{SOLVED:g}: {'MET' if v >= SOLVED else 'NOT MET'}"
        )


def sweeps(args: argparse.Namespace) -> None:
    print(f"\n(c) sweep: the 20 aggregation x defuzzification combinations, top {args.top} rows")
    mpg = load_rulebase(ROOT / "rulebases" / "auto-mpg.toml")
    t0 = time.perf_counter()
    df = sweep_data(mpg, ROOT / "datasets" / "auto-mpg" / "auto-mpg.data.toml")
    print(
        f"auto-MPG, validation rows (RMSE, mpg); {len(df)} rows ranked in "
        f"{time.perf_counter() - t0:.1f} s"
    )
    _show(df, ["rank", "controller", "rows", "rmse", "mae"], args.top)
    tank_rb = load_rulebase(ROOT / "rulebases" / "tank.toml")
    if any(o.default is None for o in tank_rb.outputs):
        # min aggregation of the tank's rules is empty wherever two rules fire: without a
        # default the engine refuses (one EngineError for the whole sweep); 0 = hold the valve
        print("tank: outputs without a default get 0 (hold the valve) for the sweep")
        tank_rb = tank_rb.replace(
            outputs=tuple(
                replace(o, default=0.0) if o.default is None else o for o in tank_rb.outputs
            )
        )
    t0 = time.perf_counter()
    df = sweep_plant(tank_rb, args.tank_plant, episodes=args.sweep_episodes, metric="iae")
    print(
        f"tank, {args.sweep_episodes} test seeds (IAE); {len(df)} rows ranked in "
        f"{time.perf_counter() - t0:.1f} s"
    )
    _show(df, ["rank", "controller", "episodes", "iae", "overshoot", "settling_time_s"], args.top)
    mc_rb = load_rulebase(ROOT / "rulebases" / "mountain-car.toml")
    t0 = time.perf_counter()
    df = sweep_plant(mc_rb, MC, episodes=args.sweep_episodes, metric="return")
    print(
        f"mountain car, {args.sweep_episodes} test seeds (return); {len(df)} rows ranked in "
        f"{time.perf_counter() - t0:.1f} s"
    )
    _show(df, ["rank", "controller", "episodes", "return", "steps"], args.top)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--parts", nargs="+", default=["tank", "mc", "sweep"], choices=("tank", "mc", "sweep")
    )
    ap.add_argument("--budget", default="small", choices=("small", "default", "large"))
    ap.add_argument("--tank-plant", default="tank", help="the tank's plant spec (tune and sweep)")
    ap.add_argument(
        "--tank-train", type=int, default=16, help="tank train seeds (both controllers)"
    )
    ap.add_argument("--tank-test", type=int, default=50, help="tank held-out seeds")
    ap.add_argument(
        "--tank-seed",
        type=int,
        default=0,
        help="tank tuning seed: the optimiser's, and the first train (and held-out) episode",
    )
    ap.add_argument(
        "--tank-patience",
        type=int,
        default=0,
        help="tank tuning's early stop (generations without gain; 0: every generation runs)",
    )
    ap.add_argument("--mc-train", type=int, default=4, help="mountain-car train seeds")
    ap.add_argument("--sweep-episodes", type=int, default=5, help="plant seeds per combination")
    ap.add_argument("--top", type=int, default=6)
    args = ap.parse_args(argv)
    logging.getLogger("fuzzytune.engines.fast").setLevel(logging.ERROR)
    t0 = time.perf_counter()
    parts = {"tank": tank, "mc": mountain_car, "sweep": sweeps}
    for name in args.parts:
        parts[name](args)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
