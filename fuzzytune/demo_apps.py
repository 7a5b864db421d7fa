"""The demo's other controllers: the same compare-tune-export workflow beyond the stereo head.

Three stages after the vergence demo (``fuzzytune demo``; ``--no-apps`` skips them):

``auto-mpg``
    ``rulebases/auto-mpg.toml`` tuned on the train rows of ``datasets/auto-mpg`` (a tabular
    log: odd rows train, even rows validate), held-out RMSE next to linear regression;
``tank``
    ``rulebases/tank.toml`` (fuzzylite's tank controller, imported) on the water-tank plant,
    held-out IAE next to a PID tuned on the same train episodes in the same run;
``mountain-car``
    ``rulebases/mountain-car.toml`` on gymnasium's ``MountainCarContinuous-v0``, mean return
    over seeded held-out episodes next to the "solved" threshold 90.

Each stage writes its table (CSV) into ``OUT/apps/``; :func:`run_apps` returns them. Budgets are
small (the whole demo stays within a few minutes); ``benchmarks/bench_auto_mpg.py`` and
``benchmarks/bench_plants.py`` run the full-size versions.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fuzzytune import _files
from fuzzytune.resources import example_path

__all__ = ["APP_STAGES", "AppResult", "run_apps", "SOLVED_RETURN"]

APP_STAGES = ("auto-mpg", "tank", "mountain-car")
#: gymnasium's threshold for MountainCarContinuous-v0 ("solved": mean return over 100 episodes).
SOLVED_RETURN = 90.0

#: Budgets per demo mode: generations and population (None: tune's "small" budget), the local
#: polish after the evolution, the tank's generations, train and held-out episodes,
#: mountain-car held-out episodes. The demo shows the workflow within ~3 minutes in all;
#: benchmarks/bench_plants.py and bench_auto_mpg.py run the comparisons with full budgets.
BUDGETS: dict[str, dict[str, Any]] = {
    "full": {
        "maxiter": None,
        "popsize": None,
        "polish": "none",
        "tank_maxiter": 4,
        "tank_train": 3,
        "tank_test": 10,
        "car_test": 20,
    },
    # the end-to-end test's: every stage runs, a few generations only
    "quick": {
        "maxiter": 2,
        "popsize": 2,
        "polish": "none",
        "tank_maxiter": 2,
        "tank_train": 1,
        "tank_test": 2,
        "car_test": 3,
    },
}


@dataclass
class AppResult:
    """One application stage: its held-out table and a one-line summary."""

    name: str
    table: Any
    summary: str
    path: Path
    elapsed_s: float


def run_apps(
    out_dir: str | Path,
    *,
    mode: str = "full",
    on_stage: Callable[[str, str, float | None], None] | None = None,
) -> list[AppResult]:
    """Run the three application stages (module docstring) and write their tables."""
    from fuzzytune.evaluation import generic
    from fuzzytune.formats.toml import load_rulebase
    from fuzzytune.plants import make_plant, run_episode

    budget = BUDGETS[mode]
    out = Path(out_dir) / "apps"
    out.mkdir(parents=True, exist_ok=True)
    results: list[AppResult] = []

    def stage(name: str, work: Callable[[], tuple[Any, str]]) -> None:
        if on_stage:
            on_stage(name, "started", None)
        t0 = time.perf_counter()
        table, summary = work()
        path = out / f"{name}.csv"
        _files.atomic_write(path, table.to_csv(index=False).encode())
        dt = time.perf_counter() - t0
        results.append(AppResult(name, table, summary, path, dt))
        if on_stage:
            on_stage(name, summary, dt)

    def mpg() -> tuple[Any, str]:
        rb = load_rulebase(example_path("rulebases/auto-mpg.toml"))
        data = example_path("datasets/auto-mpg/auto-mpg.data.toml")
        res = generic.tune_on(
            rb,
            data=data,
            budget="small",
            maxiter=budget["maxiter"],
            popsize=budget["popsize"],
            polish=budget["polish"],
            progress=False,
        )
        t = res.table.set_index(["controller", "split"])
        tuned = t.loc[("auto-mpg tuned", "test"), "rmse"]
        lin = t.loc[("linear regression", "test"), "rmse"]
        return res.table, f"validation RMSE tuned {tuned:.3f} mpg, linear regression {lin:.3f}"

    def tank() -> tuple[Any, str]:
        rb = load_rulebase(example_path("rulebases/tank.toml"))
        res = generic.tune_on(
            rb,
            plant="tank",
            budget="small",
            maxiter=budget["tank_maxiter"],
            popsize=budget["popsize"],
            polish=budget["polish"],
            train_episodes=int(budget["tank_train"]),
            test_episodes=int(budget["tank_test"]),
            progress=False,
        )
        t = res.table.set_index(["controller", "split"])
        fz, pid = t.loc[("tank tuned", "test"), "iae"], t.loc[("PID (tuned)", "test"), "iae"]
        return res.table, f"held-out IAE tuned fuzzy {fz:.3f}, PID {pid:.3f} (m s)"

    def car() -> tuple[Any, str]:
        import pandas as pd

        rb = load_rulebase(example_path("rulebases/mountain-car.toml"))
        spec = "gymnasium:MountainCarContinuous-v0"
        plant = make_plant(spec)
        policy = generic.FuzzyPolicy(rb)
        n = int(budget["car_test"])
        seeds = range(generic.TEST_SEED0, generic.TEST_SEED0 + n)
        scores = generic.plant_scores([run_episode(plant, policy, s, where=spec) for s in seeds])
        table = pd.DataFrame([{"controller": rb.name, "split": "test", **scores}])
        return (
            table,
            f"mean return {scores['return']:.1f} over {n} episodes (solved: {SOLVED_RETURN:g})",
        )

    stage("auto-mpg", mpg)
    stage("tank", tank)
    stage("mountain-car", car)
    return results
