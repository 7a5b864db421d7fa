"""Compare and tune ANY rule file: on a tabular log (imitation) or on a plant (closed loop).

The same workflow as the vergence head's, for every controller:

* :func:`sweep_data` / :func:`sweep_plant` rank every aggregation x defuzzification
  combination (and the baselines) on the test side of a data description or on seeded plant
  episodes;
* :func:`tune_on` tunes the rule base on the train side (train episodes of the log, or train
  seeds of the plant) with the vergence tuner's optimiser (:func:`fuzzytune.evaluation.tune.
  optimize`: differential evolution, polish, checkpoints, progress bar) and returns the
  held-out table: train vs test, untuned vs tuned vs baselines, measured in the same run.

Objectives: ``rmse``/``mae`` of the rule base's outputs against the described targets
(imitation), or a plant metric of :data:`fuzzytune.plants.base.METRICS` averaged over the
episodes (``return`` is maximised). Episodes are seeded one by one (train seeds
``0 .. n_train - 1``, test seeds from :data:`TEST_SEED0`), so results are identical whatever
the parallelism (local processes or a Dask scheduler).

Baselines: for data, least-squares linear regression of each target on the inputs (fitted on
train) and the train mean; for a plant that offers one (``plant.baseline(params)`` with
``plant.baseline_bounds``; the tank's PID), that baseline tuned on the same train seeds in the
same run, after the rule base, with as many objective evaluations as the rule base's tuning
made (Nelder-Mead from two starts inside the box, then the best).

Tuning an additive Mamdani output (``sum`` aggregation, ``prod`` implication, ``centroid``,
every output term a triangle of one width inside the range) on a log starts from least-squares
term positions: the output is then linear in the term centres (``y = sum_t phi_t(x) c_t``,
``phi_t`` the normalised firing of the rules concluding on ``t``), so the best centres for the
untuned antecedents are one ``lstsq`` away; the optimiser then moves everything.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines import engine_for
from fuzzytune.engines.fast import FastEngine, folded_default_warnings
from fuzzytune.engines.stateful import StatefulEngine
from fuzzytune.errors import EngineError, TuneError
from fuzzytune.evaluation import replay_plant as _replay_plant  # noqa: F401 (registers replay:)
from fuzzytune.plants.base import METRICS, check_names, run_episode
from fuzzytune.plants.specs import make_plant
from fuzzytune.rulebase.model import (
    AGGREGATION_METHODS,
    RuleBase,
)
from fuzzytune.tabular.table import LogData, load_log

__all__ = [
    "DATA_METRICS",
    "TEST_SEED0",
    "FuzzyPolicy",
    "DataObjective",
    "PlantObjective",
    "data_scores",
    "plant_scores",
    "sweep_data",
    "sweep_plant",
    "tune_on",
    "GenericTuneResult",
    "least_squares_consequents",
]

log = logging.getLogger(__name__)

DATA_METRICS = ("rmse", "mae")
#: First seed of the held-out plant episodes (train seeds start at 0).
TEST_SEED0 = 100_000
MAMDANI = ("centroid", "bisector", "mom", "som", "lom")


#: defuzzifications of a singleton output that read the aggregated per-term degrees (COGS
#: centroid and the maxima); its wtaver/wtsum weigh each rule (no aggregation)
SINGLETON_AGGREGATED = ("centroid", "mom", "som", "lom")
#: defuzzifications that weigh each rule's value: Takagi-Sugeno (and singleton) outputs
WEIGHTED = ("wtaver", "wtsum")


def _combos(rb: RuleBase) -> list[tuple[str, str]]:
    """Every aggregation x defuzzification that means something for ``rb``'s outputs.

    With a membership-function (Mamdani) output: the 4 aggregations x 5 defuzzifications (20),
    applied to the Mamdani outputs (:func:`with_combination`). With only singleton outputs:
    the 4 aggregations x COGS centroid/mom/som/lom, then wtaver and wtsum once each (they
    weigh each rule: no aggregation). With Takagi-Sugeno outputs only: wtaver and wtsum.
    """
    types = {v.output_type for v in rb.outputs}
    if "mamdani" in types:
        return [(a, d) for a in AGGREGATION_METHODS for d in MAMDANI]
    own = rb.methods.aggregation
    weighted = [(own, d) for d in WEIGHTED]
    if types == {"singleton"}:
        return [(a, d) for a in AGGREGATION_METHODS for d in SINGLETON_AGGREGATED] + weighted
    return weighted


def with_combination(rb: RuleBase, aggregation: str, defuzzification: str) -> RuleBase:
    """``rb`` with one swept combination set on every output that can take it.

    A Mamdani output takes any combination; a singleton output takes an aggregation and a
    COGS/weighted defuzzification; a Takagi-Sugeno output takes wtaver/wtsum (aggregation does
    not apply). An output that cannot take the combination keeps its own methods, so a rule
    file mixing Mamdani and Takagi-Sugeno outputs sweeps its Mamdani outputs only.
    """
    outputs = []
    for v in rb.outputs:
        kind = v.output_type
        if kind == "mamdani" and defuzzification in MAMDANI:
            v = replace(v, aggregation=aggregation, defuzzification=defuzzification)
        elif kind == "singleton" and defuzzification in SINGLETON_AGGREGATED + WEIGHTED:
            v = replace(v, aggregation=aggregation, defuzzification=defuzzification)
        elif kind == "sugeno" and defuzzification in WEIGHTED:
            v = replace(v, defuzzification=defuzzification)
        outputs.append(v)
    return rb.replace(outputs=tuple(outputs))


class FuzzyPolicy:
    """``policy(observations) -> actions``: a rule base reading observations by input name.

    The engine is :func:`fuzzytune.engines.engine_for`'s; an output with ``hold_previous``
    holds between steps (the engine's live state), and :meth:`reset` (called by
    :func:`fuzzytune.plants.base.run_episode` at each episode's start) clears it.
    """

    def __init__(
        self, rb: RuleBase, *, aggregation: str | None = None, defuzzification: str | None = None
    ) -> None:
        self.engine = engine_for(rb, aggregation=aggregation, defuzzification=defuzzification)
        self.inputs = rb.input_names
        self.outputs = rb.output_names
        self._live = isinstance(self.engine, StatefulEngine)
        self._one = len(self.outputs) == 1 and isinstance(self.engine, FastEngine)

    def reset(self) -> None:
        """A new episode: held outputs start with no previous value."""
        if isinstance(self.engine, StatefulEngine):
            self.engine.reset()

    def __call__(self, obs: Mapping[str, float]) -> dict[str, float]:
        if isinstance(self.engine, StatefulEngine):  # live: held outputs keep their value
            return self.engine.step_all(**{n: obs[n] for n in self.inputs})
        if self._one:  # the engine's live path (one output)
            return {self.outputs[0]: self.engine.step(**{n: obs[n] for n in self.inputs})}
        x = np.array([[obs[n] for n in self.inputs]], dtype=float)
        y = self.engine.evaluate_array(x)[0]
        return dict(zip(self.outputs, map(float, y)))


# ----------------------------------------------------------------------------- data


def data_scores(y: FloatArray, target: FloatArray) -> dict[str, float]:
    """RMSE and MAE (mean over outputs) of predictions ``y`` against ``target``, both (n, m)."""
    e = np.asarray(y, dtype=float) - np.asarray(target, dtype=float)
    return {
        "rmse": float(np.mean(np.sqrt(np.mean(e * e, axis=0)))),
        "mae": float(np.mean(np.abs(e))),
    }


class DataObjective:
    """Imitation loss of a rule base on a log's rows (picklable: plain arrays).

    The rule base's outputs named in ``data.targets`` are compared with those columns.
    """

    def __init__(
        self,
        data: LogData,
        metric: str = "rmse",
        *,
        aggregation: str | None = None,
        defuzzification: str | None = None,
    ) -> None:
        if metric not in DATA_METRICS:
            raise TuneError(
                f"objective: expected one of {', '.join(DATA_METRICS)} for a log, got {metric!r}"
            )
        if not data.targets:
            raise TuneError(f"{data.source}: [targets] names no output to imitate")
        self.X, self.Y = data.X, data.Y
        #: first row of each episode (held outputs restart there; rows are time steps)
        starts = np.flatnonzero(data.episode[1:] != data.episode[:-1]) + 1
        self.starts = np.concatenate([[0], starts, [len(data.episode)]]).astype(int)
        self.targets = data.targets
        self.metric = metric
        self.aggregation, self.defuzzification = aggregation, defuzzification

    def predict(self, rb: RuleBase) -> FloatArray:
        eng = engine_for(rb, aggregation=self.aggregation, defuzzification=self.defuzzification)
        cols = [rb.output_names.index(t) for t in self.targets]
        if isinstance(eng, StatefulEngine) and eng.holds:  # each episode's rows in order
            parts = [self.X[a:b] for a, b in zip(self.starts[:-1], self.starts[1:])]
            return np.concatenate([eng.evaluate_array(p) for p in parts])[:, cols]
        return eng.evaluate_array(self.X)[:, cols]

    def __call__(self, rb: RuleBase) -> float:
        return data_scores(self.predict(rb), self.Y)[self.metric]


def _linear_baseline(train: LogData) -> Any:
    A = np.c_[train.X, np.ones(train.n)]
    coef, *_ = np.linalg.lstsq(A, train.Y, rcond=None)
    return lambda X: np.c_[X, np.ones(X.shape[0])] @ coef


def sweep_data(
    rb: RuleBase,
    data: LogData | str | Path,
    *,
    split: str = "test",
    combinations: Sequence[tuple[str, str]] | None = None,
    scheduler: Any = "serial",
    progress: bool = False,
) -> Any:
    """Rank every aggregation x defuzzification (and the baselines) on one side of a log.

    Returns a pandas DataFrame: ``rank, controller, aggregation, defuzzification, rows,
    rmse, mae``, best first (by RMSE).
    """
    import pandas as pd

    from fuzzytune.evaluation._parallel import run_tasks

    log_data = data if isinstance(data, LogData) else load_log(data, inputs=rb.input_names)
    part = log_data.part(split)
    combos = list(combinations or _combos(rb))
    tasks = [(rb, a, d, part) for a, d in combos]
    scores = run_tasks(_data_task, tasks, scheduler=scheduler, progress=progress, desc="sweep")
    rows = [
        {
            "controller": f"{rb.name} {a}/{d}",
            "aggregation": a,
            "defuzzification": d,
            "rows": part.n,
            **s,
        }
        for (a, d), s in zip(combos, scores)
    ]
    train = log_data.part("train")
    lin = _linear_baseline(train)
    rows.append(
        {
            "controller": "linear regression",
            "aggregation": "",
            "defuzzification": "",
            "rows": part.n,
            **data_scores(lin(part.X), part.Y),
        }
    )
    mean = np.broadcast_to(train.Y.mean(axis=0), part.Y.shape)
    rows.append(
        {
            "controller": "train mean",
            "aggregation": "",
            "defuzzification": "",
            "rows": part.n,
            **data_scores(mean, part.Y),
        }
    )
    df = (
        pd.DataFrame(rows).sort_values(["rmse", "controller"], kind="stable").reset_index(drop=True)
    )
    df.insert(0, "rank", np.arange(1, len(df) + 1))
    return df


def _data_task(task: tuple[RuleBase, str, str, LogData]) -> dict[str, Any]:
    rb, a, d, part = task
    obj = DataObjective(part)
    try:
        with folded_default_warnings():
            return data_scores(obj.predict(with_combination(rb, a, d)), part.Y)
    except EngineError as err:  # e.g. an empty aggregate where the output declares no default
        return {"rmse": math.nan, "mae": math.nan, "error": str(err)}


# ---------------------------------------------------------------------------- plants


def plant_scores(episodes: Sequence[Any], plant: Any = None) -> dict[str, float]:
    """Mean of each metric over episodes (NaN-aware), plus the episode count; with a plant
    that summarises its own metrics (``plant.summarize``), its summaries too."""
    out: dict[str, float] = {"episodes": float(len(episodes))}
    for m in (*METRICS, "steps"):
        vals = np.array([e.metrics.get(m, math.nan) for e in episodes], dtype=float)
        out[m] = float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan
    summarize = getattr(plant, "summarize", None)
    if summarize is not None and episodes:
        out.update(summarize(episodes))
    return out


def bound_plant(spec: str, rb: RuleBase) -> Any:
    """The plant of a spec, bound to a rule base (``plant.bind(rb)`` when it has the hook),
    its names checked against the rule base's."""
    plant = make_plant(spec)
    bind = getattr(plant, "bind", None)
    if bind is not None:
        bind(rb)
    _check_plant(rb, spec, plant)
    return plant


def plant_metric(plant: Any, metric: str | None, where: str) -> tuple[str, bool]:
    """``(metric, maximised)``: the objective/ranking metric of a plant (default: the first of
    ``plant.ranking``, else ``iae``), checked against what the plant reports."""
    ranking = tuple(getattr(plant, "ranking", ()) or ())
    if metric is None:
        metric = str(ranking[0][0]) if ranking else "iae"
    own = tuple(getattr(plant, "metric_names", ()) or ())
    if metric not in (*METRICS, *own):
        raise TuneError(
            f"{where}: metric {metric!r}: expected one of {', '.join((*METRICS, *own))}"
        )
    up = metric == "return" or metric in tuple(getattr(plant, "maximize", ()) or ())
    return metric, up


def plant_seeds(plant: Any, split: str, n: int, seed: int = 0) -> list[int]:
    """Episode seeds of a split: the plant's own (``plant.episode_seeds``), else train seeds
    ``seed ..`` and test seeds from :data:`TEST_SEED0` ``+ seed``."""
    own = getattr(plant, "episode_seeds", None)
    if own is not None:
        return [int(s) for s in own(split, int(n))]
    first = seed if split == "train" else TEST_SEED0 + seed
    return list(range(first, first + int(n)))


class PlantObjective:
    """Mean plant metric of a rule base over seeded episodes (picklable: the spec string).

    The plant is built (and bound to the first rule base scored) once per process; a metric
    the plant maximises (``return``, ``plant.maximize``) is negated.
    """

    def __init__(
        self, spec: str, seeds: Sequence[int], metric: str = "iae", *, maximize: bool = False
    ) -> None:
        self.spec, self.seeds, self.metric = spec, [int(s) for s in seeds], metric
        self.maximize = bool(maximize or metric == "return")
        self._plant: Any = None

    def __getstate__(self) -> dict[str, Any]:
        return {
            "spec": self.spec,
            "seeds": self.seeds,
            "metric": self.metric,
            "maximize": self.maximize,
            "_plant": None,
        }

    def episodes(self, policy: Any, rb: RuleBase | None = None) -> list[Any]:
        if self._plant is None:
            self._plant = make_plant(self.spec) if rb is None else bound_plant(self.spec, rb)
        return [run_episode(self._plant, policy, s, where=self.spec) for s in self.seeds]

    def __call__(self, rb: RuleBase) -> float:
        eps = self.episodes(FuzzyPolicy(rb), rb)
        v = plant_scores(eps, self._plant).get(self.metric, math.nan)
        v = -v if self.maximize else v
        return v if math.isfinite(v) else 1e12


def _check_plant(rb: RuleBase, spec: str, plant: Any) -> None:
    check_names(spec, rb.input_names, plant.observation_names, "input")
    check_names(spec, rb.output_names, plant.action_names, "output")


def sweep_plant(
    rb: RuleBase,
    spec: str,
    *,
    seeds: Sequence[int] | None = None,
    episodes: int = 20,
    combinations: Sequence[tuple[str, str]] | None = None,
    metric: str | None = None,
    scheduler: Any = "serial",
    progress: bool = False,
) -> Any:
    """Rank every aggregation x defuzzification (and the plant's baseline) on seeded episodes.

    Returns a DataFrame ``rank, controller, aggregation, defuzzification, episodes`` and the
    mean of every metric (and the plant's own summaries), best first by ``metric``
    (``return`` and the plant's maximised metrics: highest first). Without ``metric``: the
    plant's own ``ranking`` (the replay plant: the vergence sweep's), else ``iae``.
    ``seeds`` default: the plant's first ``episodes`` test episodes (:func:`plant_seeds`).
    """
    import pandas as pd

    from fuzzytune.evaluation._parallel import run_tasks

    plant = bound_plant(spec, rb)
    if metric is None and getattr(plant, "ranking", None):
        order = [(str(c), bool(asc)) for c, asc in plant.ranking]
    else:
        m, up = plant_metric(plant, metric, spec)
        order = [(m, not up)]
    seeds = plant_seeds(plant, "test", episodes) if seeds is None else [int(s) for s in seeds]
    combos = list(combinations or _combos(rb))
    tasks = [(rb, a, d, spec, seeds) for a, d in combos]
    results = run_tasks(_plant_task, tasks, scheduler=scheduler, progress=progress, desc="sweep")
    rows = [
        {"controller": f"{rb.name} {a}/{d}", "aggregation": a, "defuzzification": d, **s}
        for (a, d), s in zip(combos, results)
    ]
    cols = [c for c, _ in order] + ["controller"]
    df = _without_empty(pd.DataFrame(rows), keep=cols)
    df = df.sort_values(
        cols, ascending=[asc for _, asc in order] + [True], kind="stable", na_position="last"
    ).reset_index(drop=True)
    df.insert(0, "rank", np.arange(1, len(df) + 1))
    return df


def _without_empty(df: Any, keep: Sequence[str] = ()) -> Any:
    """A plant table without the metric columns no episode could measure (all NaN: IAE of a
    plant without an ``error``, ...), but for those in ``keep``."""
    empty = [c for c in (*METRICS, "steps") if c in df and c not in keep and df[c].isna().all()]
    return df.drop(columns=empty)


def _plant_task(task: tuple[RuleBase, str, str, str, list[int]]) -> dict[str, Any]:
    rb, a, d, spec, seeds = task
    plant = bound_plant(spec, rb)
    policy = FuzzyPolicy(with_combination(rb, a, d))
    try:
        with folded_default_warnings():
            return plant_scores([run_episode(plant, policy, s, where=spec) for s in seeds], plant)
    except EngineError as err:  # e.g. an empty aggregate where the output declares no default
        return {m: math.nan for m in (*METRICS, "steps")} | {"episodes": 0.0, "error": str(err)}


def _tune_baseline(
    spec: str, plant: Any, seeds: Sequence[int], metric: str, evaluations: int = 300
) -> tuple[Any, list[float], int]:
    """The plant's own baseline controller tuned on ``seeds``: Nelder-Mead from two starts,
    ``evaluations`` objective evaluations in all (the rule base's budget: a fair comparison);
    returns the controller, its parameters and the evaluations made."""
    from fuzzytune.evaluation.tune import minimize_box

    count = [0]

    def loss(p: FloatArray) -> float:
        count[0] += 1
        eps = [run_episode(plant, plant.baseline(p), s, where=spec) for s in seeds]
        v = plant_scores(eps, plant)[metric]
        return -v if up else v

    _, up = plant_metric(plant, metric, spec)

    best = minimize_box(loss, plant.baseline_bounds, maxfev=max(150, int(evaluations) // 2))
    return plant.baseline(best[1]), [float(v) for v in best[1]], count[0]


# ---------------------------------------------------------------------------- tuning


def least_squares_consequents(rb: RuleBase, data: LogData) -> RuleBase:
    """Move the output terms of an additive Mamdani rule base to their least-squares positions.

    Applies to each output that is additive (``sum``/``prod``/``centroid``) with every term a
    triangle of one width; other outputs are returned unchanged. Each term is shifted (its
    shape kept) so that its centroid is the least-squares value, kept inside the range.
    """
    m = rb.methods
    if (m.aggregation, m.implication, m.defuzzification) != ("sum", "prod", "centroid"):
        return rb
    eng = engine_for(rb)  # firing strengths of every rule (a chained one's stage by stage)
    F = eng.firing(data.X)
    outputs = list(rb.outputs)
    for j, out in enumerate(rb.outputs):
        if out.name not in data.targets:
            continue
        if not all(t.kind == "tri" for t in out.terms):
            continue
        widths = {round(t.params["c"] - t.params["a"], 12) for t in out.terms}
        if len(widths) != 1:
            continue
        names = out.term_names
        phi = np.zeros((data.n, len(names)))
        for r, rule in enumerate(rb.rules):
            for var, term in rule.consequents:
                if var == out.name:
                    phi[:, names.index(term)] += F[:, r]
        total = phi.sum(axis=1, keepdims=True)
        ok = total[:, 0] > 0
        if ok.sum() < len(names):
            continue
        phi = phi[ok] / total[ok]
        y = data.Y[ok, data.targets.index(out.name)]
        c, *_ = np.linalg.lstsq(phi, y, rcond=None)
        lo, hi = out.range
        terms = []
        for t, ci in zip(out.terms, c):
            a, b, cc = t.params["a"], t.params["b"], t.params["c"]
            centroid = (a + b + cc) / 3.0
            shift = float(np.clip(ci - centroid, lo - a, hi - cc))
            terms.append(replace(t, params={"a": a + shift, "b": b + shift, "c": cc + shift}))
        order = sorted(range(len(terms)), key=lambda i: terms[i].params["b"])
        outputs[j] = replace(out, terms=tuple(terms[i] for i in order))
    return rb.replace(outputs=tuple(outputs))


@dataclass
class GenericTuneResult:
    """Outcome of :func:`tune_on`: the tuned rule base and the held-out table."""

    rulebase: RuleBase
    initial_rulebase: RuleBase
    table: Any
    result: Any
    baselines: dict[str, Any] = field(default_factory=dict)
    elapsed_s: float = 0.0
    #: Objective evaluations each tuned baseline made (given the rule base's budget).
    baseline_evaluations: dict[str, int] = field(default_factory=dict)
    #: Seconds each baseline's tuning took (part of ``elapsed_s``).
    baseline_s: dict[str, float] = field(default_factory=dict)


def tune_on(
    rulebase: RuleBase,
    *,
    data: LogData | str | Path | None = None,
    plant: str | None = None,
    metric: str | None = None,
    spec: Any = None,
    budget: str = "default",
    maxiter: int | None = None,
    popsize: int | None = None,
    polish: str | None = None,
    patience: int | None = None,
    train_episodes: int = 20,
    test_episodes: int = 20,
    seed: int = 0,
    workers: Any = 1,
    scheduler: Any = None,
    checkpoint: str | Path | None = None,
    progress: bool = True,
    baselines: bool = True,
) -> GenericTuneResult:
    """Tune a rule base on a log's train episodes or a plant's train seeds (module docstring).

    Parameters
    ----------
    rulebase : RuleBase
    data : LogData or path, optional
        A loaded log or its data description (imitation).
    plant : str, optional
        A plant spec (closed loop); exactly one of ``data``/``plant``.
    metric : str, optional
        ``rmse`` (default for data) or ``mae``; ``iae`` (default for a plant), ``itae``,
        ``overshoot``, ``settling_time_s`` or ``return``.
    spec : TuneSpec or path, optional
        What may change (default: the ``.tune.toml`` beside the rule file, else every MF
        parameter).
    budget : {"small", "default", "large"}
    maxiter, popsize : int, optional
        Override the budget's generations and population multiplier.
    polish, patience : optional
        Override the local polish (``L-BFGS-B``, ``Powell``, ``Nelder-Mead``, ``none``) and the
        early stop of :func:`fuzzytune.evaluation.tune.optimize`.
    train_episodes, test_episodes : int
        Plant episodes (train seeds ``0..``, test seeds from :data:`TEST_SEED0`).
    """
    from fuzzytune.evaluation._params import ParamMap, default_spec, load_tune_spec
    from fuzzytune.evaluation.tune import BUDGETS, expected_evaluations, find_spec, optimize

    if (data is None) == (plant is None):
        raise TuneError(
            "tune: give exactly one of data (a data description) or plant (a plant spec)"
        )
    if budget not in BUDGETS:
        raise TuneError(f"unknown budget {budget!r}; known: {', '.join(BUDGETS)}")
    b = BUDGETS[budget]
    t0 = time.perf_counter()
    if spec is None:
        found = find_spec(rulebase.source) if rulebase.source else None
        the_spec = load_tune_spec(found) if found else default_spec()
    elif isinstance(spec, str | Path):
        the_spec = load_tune_spec(spec)
    else:
        the_spec = spec
    rb0 = rulebase
    base_ctl: dict[str, Any] = {}
    baseline_evaluations: dict[str, int] = {}
    baseline_s: dict[str, float] = {}
    if data is not None:
        log_data = data if isinstance(data, LogData) else load_log(data, inputs=rb0.input_names)
        metric = metric or "rmse"
        train, test = log_data.part("train"), log_data.part("test")
        objective: Any = DataObjective(train, metric)
        start = least_squares_consequents(rb0, train)
        if objective(start) < objective(rb0):
            log.info(
                "least-squares output terms: %s %.4g -> %.4g",
                metric,
                objective(rb0),
                objective(start),
            )
        else:
            start = rb0
    else:
        assert plant is not None
        the_plant = bound_plant(plant, rb0)
        metric, up = plant_metric(the_plant, metric, plant)
        train_seeds = plant_seeds(the_plant, "train", train_episodes, seed)
        test_seeds = plant_seeds(the_plant, "test", test_episodes, seed)
        objective = PlantObjective(plant, train_seeds, metric, maximize=up)
        start = rb0
    pmap = ParamMap(start, the_spec)
    gens = int(b["maxiter"] or 0) if maxiter is None else int(maxiter)
    pop = int(b["popsize"] or 1) if popsize is None else int(popsize)
    from fuzzytune.evaluation.tune import _fold_engine_default_warnings

    with _fold_engine_default_warnings():
        res = optimize(
            pmap,
            objective,
            maxiter=gens,
            popsize=pop,
            patience=b["patience"] if patience is None else int(patience),
            polish=polish,
            seed=seed,
            workers=workers,
            scheduler=scheduler,
            checkpoint=checkpoint,
            progress=progress,
        )
        tuned = res.rulebase if objective(res.rulebase) <= objective(start) else start
    if plant is not None and baselines and hasattr(the_plant, "baseline"):
        # the baseline gets the rule base's budget: as many objective evaluations as its
        # tuning made (the evolution, the polish, the untuned score and the two scores that
        # keep the tuned or the start; at least the evolution's planned count, when an early
        # stop ended it sooner)
        tb = time.perf_counter()
        ctl, params, n_eval = _tune_baseline(
            plant,
            the_plant,
            train_seeds,
            metric,
            max(int(res.nfev) + 2, expected_evaluations(pmap.size, maxiter=gens, popsize=pop)),
        )
        base_ctl[getattr(the_plant, "baseline_name", "baseline")] = (ctl, params)
        name = getattr(the_plant, "baseline_name", "baseline")
        baseline_evaluations[name] = n_eval
        baseline_s[name] = time.perf_counter() - tb
    import pandas as pd

    rows = []
    if data is not None:
        lin = _linear_baseline(train)
        mean = train.Y.mean(axis=0)
        for split, part in (("train", train), ("test", test)):
            for name, rb in (("untuned", rb0), ("tuned", tuned)):
                obj = DataObjective(part, metric)
                rows.append(
                    {
                        "controller": f"{rb0.name} {name}",
                        "split": split,
                        "rows": part.n,
                        **data_scores(obj.predict(rb), part.Y),
                    }
                )
            if baselines:
                rows.append(
                    {
                        "controller": "linear regression",
                        "split": split,
                        "rows": part.n,
                        **data_scores(lin(part.X), part.Y),
                    }
                )
                rows.append(
                    {
                        "controller": "train mean",
                        "split": split,
                        "rows": part.n,
                        **data_scores(np.broadcast_to(mean, part.Y.shape), part.Y),
                    }
                )
    else:
        assert plant is not None
        for split, seeds in (("train", train_seeds), ("test", test_seeds)):
            for name, rb in (("untuned", rb0), ("tuned", tuned)):
                eps = [run_episode(the_plant, FuzzyPolicy(rb), s, where=plant) for s in seeds]
                rows.append(
                    {
                        "controller": f"{rb0.name} {name}",
                        "split": split,
                        **plant_scores(eps, the_plant),
                    }
                )
            for name, (ctl, _) in base_ctl.items():
                eps = []
                for s in seeds:
                    if hasattr(ctl, "reset"):
                        ctl.reset()
                    eps.append(run_episode(the_plant, ctl, s, where=plant))
                rows.append({"controller": name, "split": split, **plant_scores(eps, the_plant)})
    table = pd.DataFrame(rows) if data is not None else _without_empty(pd.DataFrame(rows))
    return GenericTuneResult(
        tuned,
        rb0,
        table,
        res,
        {k: v[1] for k, v in base_ctl.items()},
        time.perf_counter() - t0,
        baseline_evaluations,
        baseline_s,
    )
