"""Data-driven tuning of a rule base: differential evolution, a local polish, checkpoints.

The only module of fuzzytune that imports :mod:`scipy.optimize`.

What may change is a :class:`~fuzzytune.evaluation._params.TuneSpec` (a ``*.tune.toml``
file next to the rule file; see :mod:`fuzzytune.evaluation._params`): MF centres and widths,
output trapezoid corners, optionally rule consequents and methods, with bounds, ordering
constraints and ties. :class:`~fuzzytune.evaluation._params.ParamMap` maps a flat vector
``x`` to a rule base and back; an objective (:mod:`fuzzytune.evaluation.objectives`) scores a
rule base (lower is better).

The driver (:func:`optimize`) runs :func:`scipy.optimize.differential_evolution` with

* ``updating="deferred"`` always, so that a serial run and a parallel run (``workers`` local
  processes, or a Dask cluster through ``client.map``) give **bit-identical** results for
  the same seed: the population of a generation is evaluated as a batch, in any order;
* the seed turned into a :class:`numpy.random.Generator` that the driver owns, so that its
  state can be saved, and SciPy's ``best1bin`` strategy re-implemented as a stateless
  callable (:class:`_Best1Bin`: SciPy's own keeps a private shuffled index between
  generations that no checkpoint could save);
* a callback per generation that updates a tqdm bar, records the convergence history, writes
  the checkpoint and stops early after ``patience`` generations without improvement;
* then an optional local polish (``L-BFGS-B``, ``Powell`` or ``Nelder-Mead`` from
  :func:`scipy.optimize.minimize`) of the continuous parameters, on the imitation loss when
  one is available (smooth), accepted only if it does not make the main objective worse.

Checkpoints and resuming
------------------------
The checkpoint is JSON (no pickle): the problem's ``spec_hash``, the generation count, nfev,
the population (actual parameter values, one list per member), its energies, the best x, the
history and the state of the PCG64 generator (``bit_generator.state``, plain integers).
``resume=True`` reads it, refuses it if the hash differs (another rule base, spec, data or
option set), and starts differential evolution again with ``init=population`` and the saved
generator state for the remaining ``maxiter - nit`` generations. SciPy evaluates an ``init``
population once more (``popsize * n`` extra evaluations, counted in ``nfev``); otherwise the
run continues where it stopped: for continuous parameters the resumed result equals the
uninterrupted one (to float rounding of SciPy's [0, 1] scaling, tested); with integer
parameters the saved population holds rounded values, so a resumed run is a valid but not
identical continuation. A checkpoint is written after every generation (atomically: temp
file + rename), so a killed run loses at most one generation.

Parallelism
-----------
``workers=1`` serial; ``workers=N > 1`` N local processes (a ``ProcessPoolExecutor`` whose
workers receive the objective once, at start-up; forked on Linux, spawned elsewhere — there a
script needs the ``if __name__ == "__main__":`` guard); ``workers=-1`` all cores; ``workers`` may
also be any map-like callable ``f(func, iterable)``. ``scheduler`` = a ``dask.distributed``
address or ``Client``: the objective is scattered to every worker once and the population is
evaluated with ``client.map``. Objectives must therefore be picklable (the objectives of
:mod:`fuzzytune.evaluation.objectives` are plain data + numpy arrays).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import logging
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import scipy.optimize

from fuzzytune._typing import FloatArray
from fuzzytune.errors import EngineError, SpecError, TuneError
from fuzzytune.evaluation import _parallel
from fuzzytune.evaluation._params import (
    LOCATION_PARAMS,
    POLISH_METHODS,
    ParamMap,
    TuneSpec,
    default_spec,
    load_tune_spec,
    round_rulebase,
    spec_hash,
)
from fuzzytune.rulebase.model import RuleBase

__all__ = [
    "TuneResult",
    "VectorObjective",
    "CoverageCheck",
    "coverage_check",
    "DEFAULT_MIN_FIRING",
    "optimize",
    "tune",
    "find_spec",
    "CHECKPOINT_FORMAT",
    "INFEASIBLE_PENALTY",
    "BUDGETS",
    "expected_evaluations",
]

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "fuzzytune-tune-checkpoint/1"
#: Objective value of a candidate that violates its constraints or that the engine refuses.
INFEASIBLE_PENALTY = 1e6
#: Automatic coverage threshold (``[tune.coverage] min_firing`` absent): see :func:`tune`.
DEFAULT_MIN_FIRING = 0.01

#: Named tuning budgets (``tune(..., budget=NAME)``, ``fuzzytune tune --budget NAME``): the
#: optimiser's generations (``maxiter``), population multiplier (``popsize``), early stop
#: (``patience``) and closed-loop starts per train sweep. A budget replaces the spec's
#: ``[tune.optimizer]`` and ``[tune.closed_loop] starts`` values; explicit ``maxiter`` /
#: ``popsize`` / ``patience`` / ``starts`` arguments win over it. ``"default"`` is what the
#: bundled specs use: about 1.5 min for ``vergence-disparity.toml`` (30 parameters) on the
#: bundled dataset with 2 workers (``benchmarks/bench_sweep.py`` prints it); ``"small"`` is a
#: ~10x cheaper smoke run, ``"large"`` a ~5x more thorough one.
#: ``max_s`` bounds the run's expected duration: when one timed evaluation says the
#: generations would take longer (on the given workers), ``maxiter`` is lowered to fit 80 %
#: of it (the rest is for the polish and the report; logged as a warning). An explicit
#: ``maxiter`` is never lowered.
BUDGETS: dict[str, dict[str, int | None]] = {
    "small": {"maxiter": 15, "popsize": 4, "patience": 5, "starts": 8, "max_s": 60},
    "default": {"maxiter": 60, "popsize": 6, "patience": 15, "starts": 24, "max_s": 300},
    "large": {"maxiter": 150, "popsize": 10, "patience": 30, "starts": 48, "max_s": None},
}


def expected_evaluations(n_params: int, *, maxiter: int, popsize: int) -> int:
    """Upper bound of the objective evaluations of a tuning run without polish:
    ``popsize * n_params`` candidates per generation, ``maxiter + 1`` generations (the
    initial population included), plus the untuned rule base's score."""
    return int(popsize) * max(int(n_params), 1) * (int(maxiter) + 1) + 1


def _plan_duration(
    obj: Callable[[RuleBase], float],
    rb: RuleBase,
    n_params: int,
    *,
    maxiter: int,
    popsize: int,
    workers: Any,
    max_s: float | None = None,
) -> int:
    """Time one evaluation, fit ``maxiter`` into ``max_s`` (if given) and log (warning level)
    what the run will cost. Returns the ``maxiter`` to use."""
    obj(rb)  # warm caches (tables, engines)
    t0 = time.perf_counter()
    obj(rb)
    per_eval_s = time.perf_counter() - t0
    if callable(workers):
        n_workers = 1
        how = "on the given map"
    else:
        n_workers = (os.cpu_count() or 1) if workers == -1 else max(int(workers), 1)
        how = f"with {n_workers} worker{'s' if n_workers > 1 else ''}"
    per_gen_s = per_eval_s * popsize * max(n_params, 1) / n_workers
    if max_s is not None and per_gen_s > 0 and (maxiter + 1) * per_gen_s > 0.8 * max_s:
        fit = max(1, int(0.8 * max_s / per_gen_s) - 1)
        if fit < maxiter:
            log.warning(
                "tune: budget of ~%s: maxiter %d -> %d (one evaluation takes %.0f ms)",
                _duration(max_s),
                maxiter,
                fit,
                1e3 * per_eval_s,
            )
            maxiter = fit
    n_eval = expected_evaluations(n_params, maxiter=maxiter, popsize=popsize)
    log.warning(
        "tune: up to %d evaluations (popsize %d x %d parameters x %d generations), %.0f ms "
        "each: expected up to ~%s %s (an early stop may end it sooner)",
        n_eval,
        popsize,
        n_params,
        maxiter + 1,
        1e3 * per_eval_s,
        _duration((maxiter + 1) * per_gen_s),
        how,
    )
    return maxiter


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


@dataclass
class TuneResult:
    """The outcome of a tuning run.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Best parameter vector (``names`` says what each entry is).
    fun : float
        Objective value of ``x`` (lower is better).
    success : bool
        The optimiser ended normally (converged, stopped early or hit ``maxiter``) and ``fun``
        is no worse than the untuned rule base's.
    message : str
        Why it stopped.
    nfev : int
        Objective evaluations (all of them: DE, resume re-evaluation, polish).
    nit : int
        Generations of differential evolution.
    spec_hash : str
        Hash of the problem (rule base + spec + data + options); in checkpoints and reports.
    names : tuple of str
        Parameter paths of ``x``.
    rulebase : RuleBase
        The tuned rule base (rounded as written).
    initial_rulebase : RuleBase
        The untuned rule base.
    fun_initial : float
        Objective value of the untuned rule base.
    history : list of dict
        Per generation: ``nit``, ``best``, ``mean``, ``nfev``, ``elapsed_s``.
    polish : dict
        ``method``, ``fun_before``, ``fun_after``, ``accepted``, ``nfev``.
    elapsed_s : float
        Wall time, s.
    paths : dict of str to str
        Files written: ``rulefile``, ``report``, ``checkpoint``, plots.
    table : pandas.DataFrame or None
        Train/test metrics of the controllers side by side (see :func:`tune`).
    warnings : list of str
        E.g. test much worse than train.
    coverage : dict of str to float
        With a coverage check (:class:`CoverageCheck`): ``min_firing`` (the threshold),
        ``before`` and ``after`` (the untuned's and the tuned rule base's lowest
        strongest-rule firing over the check grid); empty without one.
    """

    x: FloatArray
    fun: float
    success: bool
    message: str
    nfev: int
    nit: int
    spec_hash: str
    names: tuple[str, ...]
    rulebase: RuleBase
    initial_rulebase: RuleBase
    fun_initial: float
    history: list[dict[str, float]] = field(default_factory=list)
    polish: dict[str, Any] = field(default_factory=dict)
    elapsed_s: float = 0.0
    paths: dict[str, str] = field(default_factory=dict)
    table: Any = None
    warnings: list[str] = field(default_factory=list)
    coverage: dict[str, float] = field(default_factory=dict)

    def __repr__(self) -> str:
        """One line: the outcome, not the rule bases, history and table."""
        name = getattr(self.initial_rulebase, "name", "?")
        return (
            f"TuneResult({name!r}: objective {self.fun_initial:.4g} -> {self.fun:.4g}, "
            f"{len(self.names)} parameters, nit={self.nit}, nfev={self.nfev}, "
            f"success={self.success}, {self.elapsed_s:.1f} s, message={self.message!r})"
        )

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (no arrays of the population)."""
        return {
            "fun": self.fun,
            "fun_initial": self.fun_initial,
            "success": self.success,
            "message": self.message,
            "nfev": self.nfev,
            "nit": self.nit,
            "spec_hash": self.spec_hash,
            "elapsed_s": self.elapsed_s,
            "x": {n: float(v) for n, v in zip(self.names, self.x)},
            "polish": self.polish,
            "paths": dict(self.paths),
            "warnings": list(self.warnings),
            "coverage": dict(self.coverage),
        }


class CoverageCheck:
    """Rule coverage of a candidate: the weakest "strongest rule" over a grid of the inputs.

    A tuned rule base may move its terms apart so that somewhere in the input ranges no rule
    fires; there the engine returns the output's declared default, a jump that the closed-loop
    data may never visit but that makes the output discontinuous (the frozen export then
    fails). ``coverage(rb) = min over grid points of max over rules of the firing strength``;
    a candidate below ``min_firing`` is infeasible (see :class:`VectorObjective`).

    Parameters
    ----------
    rb : RuleBase
        Fixes the inputs (names and ranges).
    min_firing : float
        Threshold in [0, 1].
    points : int
        Target size of the grid over all inputs together: ``round(points ** (1/k))``
        uniform values per input (k inputs), plus every candidate's MF location
        parameters (``tri``/``trap`` corners, Gaussian means, the x of pwl points ...) inside
        the range, where gaps between piecewise-linear terms begin and end, and the midpoints
        between consecutive ones. A sampled check: a gap narrower than the grid spacing
        between two smooth terms can slip through.
    """

    def __init__(self, rb: RuleBase, *, min_firing: float, points: int = 2048) -> None:
        if not 0.0 <= float(min_firing) <= 1.0:
            raise TuneError(f"coverage min_firing: expected a number in [0, 1], got {min_firing}")
        if int(points) < 8:
            raise TuneError(f"coverage points: expected an integer >= 8, got {points}")
        self.min_firing = float(min_firing)
        self.points = int(points)
        k = len(rb.inputs)
        per_axis = max(3, round(self.points ** (1.0 / max(k, 1))))
        self._uniform = [
            np.linspace(float(v.range[0]), float(v.range[1]), per_axis) for v in rb.inputs
        ]

    def grid(self, rb: RuleBase) -> FloatArray:
        """The check points for a rule base, ``(n, k)`` in ``rb.input_names`` order."""
        axes = []
        for var, uni in zip(rb.inputs, self._uniform):
            lo, hi = float(var.range[0]), float(var.range[1])
            extra = [
                float(t.params[p])
                for t in var.terms
                for p in LOCATION_PARAMS.get(t.kind, ())
                if p in t.params
            ] + [float(x) for t in var.terms for x, _ in t.points]  # pwl corners
            pts = np.asarray(extra, dtype=float)
            pts = np.unique(pts[np.isfinite(pts) & (pts >= lo) & (pts <= hi)])
            mids = 0.5 * (pts[1:] + pts[:-1])  # where two opposite ramps often cross
            axes.append(np.unique(np.concatenate([uni, pts, mids])))
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def coverage(self, rb: RuleBase) -> float:
        """Lowest strongest-rule firing strength over :meth:`grid`, in [0, 1]."""
        from fuzzytune.engines import engine_for

        firing = engine_for(rb).firing(self.grid(rb))
        return float(firing.max(axis=1).min()) if firing.size else 0.0

    def penalty(self, rb: RuleBase) -> float | None:
        """``None`` when covered, else a value >= :data:`INFEASIBLE_PENALTY`.

        The shortfall grades the penalty (``INFEASIBLE_PENALTY * (1 + shortfall)``), so
        differential evolution still moves uncovered members toward coverage and any
        covered candidate beats any uncovered one.
        """
        if self.min_firing <= 0.0:
            return None
        c = self.coverage(rb)
        if c >= self.min_firing:
            return None
        return INFEASIBLE_PENALTY * (1.0 + (self.min_firing - c) / self.min_firing)


class VectorObjective:
    """``f(x) -> float``: decode x with a :class:`ParamMap`, score the rule base.

    Infeasible candidates (constraints and ties cannot both hold) and rule bases the engine
    refuses score :data:`INFEASIBLE_PENALTY`; with a ``coverage`` check, candidates that
    leave a gap in rule coverage score at least that much (:meth:`CoverageCheck.penalty`,
    checked before the objective is run). Picklable when ``objective`` is.
    """

    def __init__(
        self,
        pmap: ParamMap,
        objective: Callable[[RuleBase], float],
        coverage: CoverageCheck | None = None,
    ) -> None:
        self.pmap = pmap
        self.objective = objective
        self.coverage = coverage

    def __call__(self, x: FloatArray) -> float:
        rb, feasible = self.pmap.decode_checked(x)
        if not feasible:
            return INFEASIBLE_PENALTY
        try:
            if self.coverage is not None:
                gap = self.coverage.penalty(rb)
                if gap is not None:
                    return gap
            value = float(self.objective(rb))
        except (EngineError, SpecError) as err:
            log.debug("candidate refused: %s", err)
            return INFEASIBLE_PENALTY
        return value if math.isfinite(value) else INFEASIBLE_PENALTY


# ------------------------------------------------------------------------------------------
# Map-like callables for the population
# ------------------------------------------------------------------------------------------

_WORKER_FUNC: Callable[[FloatArray], float] | None = None


def _init_worker(func: Callable[[FloatArray], float]) -> None:
    global _WORKER_FUNC
    _WORKER_FUNC = func


def _call_worker(x: FloatArray) -> float:
    if _WORKER_FUNC is None:  # pragma: no cover - only if the initializer failed
        raise TuneError("tuning worker started without its objective")
    return _WORKER_FUNC(x)


class _ProcessMap:
    """Map-like over local processes; each worker receives the objective once."""

    def __init__(self, func: Callable[[FloatArray], float], n: int) -> None:
        # fork on Linux: no re-import of the caller's __main__ (plain scripts need no
        # ``if __name__ == "__main__"`` guard); spawn elsewhere (then they do)
        methods = multiprocessing.get_all_start_methods()
        fork = sys.platform.startswith("linux") and "fork" in methods
        ctx = multiprocessing.get_context("fork" if fork else "spawn")
        self.n = n
        # workers die with this process (SIGKILL included) and leave Ctrl-C to it
        self._pool = _parallel.local_pool(n, ctx, initializer=_init_worker, initargs=(func,))
        self._ok = True

    def __call__(self, func: Callable[..., float], iterable: Iterable[FloatArray]) -> list[float]:
        # `func` is SciPy's wrapper of the same objective the workers already hold.
        xs = [np.asarray(x, dtype=float) for x in iterable]
        chunk = max(1, len(xs) // (4 * self.n))
        self._ok = False
        try:
            out = list(self._pool.map(_call_worker, xs, chunksize=chunk))
        except concurrent.futures.process.BrokenProcessPool as err:
            raise _parallel.worker_died(err, where="tune") from None
        self._ok = True
        return out

    def close(self) -> None:
        # after an interrupt or an error: terminate the workers instead of waiting for them
        _parallel.stop_pool(self._pool, wait=self._ok)


def _dask_eval(x: FloatArray, objective: Callable[[FloatArray], float]) -> float:
    return objective(x)


class _DaskMap:
    """Map-like over a Dask cluster: the objective is scattered once, then ``client.map``."""

    def __init__(self, func: Callable[[FloatArray], float], scheduler: object) -> None:
        from dask.distributed import Client

        if isinstance(scheduler, Client):
            self.client, self._own = scheduler, False
        else:
            # probed first: one line naming the address within seconds when it is silent,
            # unreachable or not a Dask scheduler
            self.client = _parallel.connect_client(str(scheduler), error=TuneError)
            self._own = True
        self._func = self.client.scatter(func, broadcast=True)

    def __call__(self, func: Callable[..., float], iterable: Iterable[FloatArray]) -> list[float]:
        xs = [np.asarray(x, dtype=float) for x in iterable]
        futures = self.client.map(_dask_eval, xs, objective=self._func, pure=False)
        try:
            return list(self.client.gather(futures))
        except Exception as err:
            if _parallel.is_killed_worker(err):
                raise _parallel.worker_died(err, where=_parallel.desc_of(self.client)) from None
            raise

    def close(self) -> None:
        if self._own:
            self.client.close()


def _serial_map(func: Callable[[FloatArray], float], iterable: Iterable[FloatArray]) -> list[float]:
    return [func(x) for x in iterable]


class _Best1Bin:
    """SciPy's ``best1bin`` strategy with dither, as a stateless callable.

    SciPy's built-in strategies keep a private shuffled index between generations, which a
    checkpoint cannot save; this strategy draws everything from the solver's generator, so
    the generator state alone determines the rest of the run (exact resume). One dither
    factor per generation (drawn for candidate 0), two distinct partners other than the
    candidate, binomial crossover with one forced coordinate.
    """

    def __init__(self, mutation: tuple[float, float], recombination: float) -> None:
        self.mutation = (float(mutation[0]), float(mutation[1]))
        self.recombination = float(recombination)
        self._scale = self.mutation[0]

    def __call__(self, candidate: int, population: FloatArray, rng: Any = None) -> FloatArray:
        n_pop, n = population.shape
        if candidate == 0:
            lo, hi = self.mutation
            self._scale = float(rng.uniform(lo, hi)) if hi > lo else lo
        r = rng.choice(n_pop - 1, size=2, replace=False)
        r[r >= candidate] += 1
        bprime = population[0] + self._scale * (population[r[0]] - population[r[1]])
        cross = rng.uniform(size=n) < self.recombination
        cross[int(rng.integers(n))] = True
        return np.where(cross, bprime, population[candidate])


# ------------------------------------------------------------------------------------------
# Checkpoints
# ------------------------------------------------------------------------------------------


#: Largest checkpoint read (bytes): a population of 1000 x 1000 parameters fits well within.
MAX_CHECKPOINT_BYTES = 256 * 1024 * 1024


def _write_checkpoint(path: Path, state: Mapping[str, Any]) -> None:
    from fuzzytune import _files

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise TuneError(f"{path}: cannot write the checkpoint: {err.strerror or err}") from None
    # Unique temporary name + fsync + rename (never a fixed "*.tmp" that could be a planted
    # symlink): a kill at any moment leaves the previous checkpoint or the new one.
    text = json.dumps(state, indent=1, allow_nan=True)
    _files.atomic_write(path, text, what="checkpoint", error=TuneError)


def _read_checkpoint(path: Path, expected_hash: str, n: int) -> dict[str, Any]:
    from fuzzytune import _files

    if not path.exists() and not path.is_symlink():
        raise TuneError(f"{path}: no checkpoint to resume from")
    state = _files.load_json(
        path, what="checkpoint", max_bytes=MAX_CHECKPOINT_BYTES, max_depth=16, error=TuneError
    )
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise TuneError(f"{path}: format: expected {CHECKPOINT_FORMAT!r}")
    if state.get("spec_hash") != expected_hash:
        raise TuneError(
            f"{path}: spec_hash: the checkpoint is of another problem "
            f"({state.get('spec_hash')!r}, this run is {expected_hash!r}); "
            "start without --resume or use the same rule file, spec, data and options"
        )
    try:
        pop = np.asarray(state.get("population", []), dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise TuneError(f"{path}: population: expected rows of {n} numbers") from None
    if pop.ndim != 2 or pop.shape[1] != n or pop.shape[0] < 5:
        raise TuneError(f"{path}: population: expected >= 5 rows of {n} values, got {pop.shape}")
    if not np.all(np.isfinite(pop)):
        raise TuneError(f"{path}: population: expected finite numbers")
    for key in ("nit", "nfev"):
        value = state.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**62:
            raise TuneError(f"{path}: {key}: expected an integer >= 0, got {value!r}")
    history = state.get("history", [])
    if not isinstance(history, list):
        raise TuneError(f"{path}: history: expected an array")
    for i, entry in enumerate(history):
        ok = isinstance(entry, dict) and all(
            isinstance(entry.get(k), int | float) and not isinstance(entry.get(k), bool)
            for k in ("nit", "best")
        )
        ok = ok and math.isfinite(entry["nit"]) and 0 <= entry["nit"] < 2**62
        if not ok:
            raise TuneError(f"{path}: history[{i}]: expected {{nit, best, ...}} numbers")
    rng_state = state.get("rng_state")
    if not isinstance(rng_state, dict) or rng_state.get("bit_generator") != "PCG64":
        raise TuneError(f"{path}: rng_state: expected the state of a PCG64 generator")
    try:
        np.random.Generator(np.random.PCG64()).bit_generator.state = rng_state
    except (TypeError, ValueError, KeyError, OverflowError):
        raise TuneError(f"{path}: rng_state: not a valid PCG64 state") from None
    if "best_x" in state:
        try:
            best = np.asarray(state["best_x"], dtype=float)
        except (TypeError, ValueError, OverflowError):
            best = np.zeros(0)
        if best.shape != (n,) or not np.all(np.isfinite(best)):
            raise TuneError(f"{path}: best_x: expected {n} finite numbers")
    if "best_fun" in state:
        value = state["best_fun"]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TuneError(f"{path}: best_fun: expected a number, got {value!r}")
    return state


# ------------------------------------------------------------------------------------------
# The driver
# ------------------------------------------------------------------------------------------


def optimize(
    pmap: ParamMap,
    objective: Callable[[RuleBase], float],
    *,
    polish_objective: Callable[[RuleBase], float] | None = None,
    maxiter: int | None = None,
    popsize: int | None = None,
    seed: int | None = None,
    workers: int | Callable[..., Any] = 1,
    scheduler: object | None = None,
    polish: str | None = None,
    patience: int | None = None,
    tol: float | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    problem_hash: str | None = None,
    callback: Callable[[dict[str, float]], bool | None] | None = None,
    coverage: CoverageCheck | None = None,
) -> TuneResult:
    """Minimise ``objective(rule base)`` over the vector of ``pmap``.

    Parameters
    ----------
    pmap : ParamMap
        What may change (and the untuned rule base, ``pmap.rb``).
    objective : callable
        ``objective(rb) -> float``, lower is better; picklable for parallel runs.
    polish_objective : callable, optional
        Smooth loss for the local polish (the imitation loss); default ``objective``.
    maxiter, popsize, seed, polish, patience, tol
        Override ``pmap.spec.optimizer``. ``popsize`` is SciPy's multiplier (population =
        ``popsize * n``). ``polish`` one of ``"L-BFGS-B"``, ``"Powell"``, ``"Nelder-Mead"``,
        ``"none"``. ``patience``: stop after this many generations without improvement of
        the best value by more than 1e-9 relative.
    workers : int or map-like
        1 serial, N processes, -1 all cores, or ``f(func, iterable)``.
    scheduler : str or dask.distributed.Client, optional
        Evaluate on a Dask cluster instead (``workers`` is then ignored).
    checkpoint : path, optional
        JSON file written after every generation.
    resume : bool
        Continue from ``checkpoint`` (see the module docstring).
    progress : bool
        Show a tqdm bar (stderr).
    problem_hash : str, optional
        Identity of the problem for checkpoints; default from the rule base and spec only.
    callback : callable, optional
        Called with each generation's history entry; returning True stops.
    coverage : CoverageCheck, optional
        Reject candidates with a gap in rule coverage (also during the polish);
        ``result.coverage`` then holds the threshold and the coverage before/after.

    Returns
    -------
    TuneResult
        ``rulebase`` is the decoded (unrounded) best; :func:`tune` rounds it for writing.
    """
    # tqdm ships no type hints (types-tqdm is not a dependency)
    from tqdm.auto import tqdm  # type: ignore[import-untyped]

    opt = pmap.spec.optimizer
    maxiter = opt.maxiter if maxiter is None else int(maxiter)
    popsize = opt.popsize if popsize is None else int(popsize)
    seed = opt.seed if seed is None else int(seed)
    polish = opt.polish if polish is None else polish
    patience = opt.patience if patience is None else int(patience)
    tol = opt.tol if tol is None else float(tol)
    if polish not in POLISH_METHODS:
        raise TuneError(f"polish: expected one of {', '.join(POLISH_METHODS)}, got {polish!r}")
    if maxiter < 0 or popsize < 1:
        raise TuneError(f"maxiter must be >= 0 and popsize >= 1, got {maxiter} and {popsize}")
    if seed < 0:
        raise TuneError(f"seed: expected an integer >= 0, got {seed}")
    if patience < 0:
        raise TuneError(f"patience: expected an integer >= 0, got {patience}")
    phash = problem_hash or spec_hash(pmap.rb, pmap.spec)
    ckpt = Path(checkpoint) if checkpoint is not None else None
    if resume and ckpt is None:
        raise TuneError("resume needs a checkpoint file")

    func = VectorObjective(pmap, objective, coverage)
    t0 = time.perf_counter()
    fun_initial = func(pmap.x0)
    nfev_extra = 1

    rng = np.random.Generator(np.random.PCG64(seed))
    init: Any = "latinhypercube"
    nit_done = 0
    nfev_done = 0
    history: list[dict[str, float]] = []
    if resume and ckpt is not None:
        state = _read_checkpoint(ckpt, phash, pmap.size)
        rng.bit_generator.state = state["rng_state"]
        init = np.asarray(state["population"], dtype=float)
        nit_done = int(state["nit"])
        nfev_done = int(state["nfev"])
        history = list(state.get("history", []))
        log.info("resuming %s at generation %d (nfev %d)", ckpt, nit_done, nfev_done)
    remaining = max(0, maxiter - nit_done)

    mapper: Any
    closer: Callable[[], None] = lambda: None  # noqa: E731
    if scheduler is not None:
        dm = _DaskMap(func, scheduler)
        mapper, closer = dm, dm.close
    elif callable(workers):
        mapper = workers
    else:
        n = (os.cpu_count() or 1) if workers == -1 else int(workers)
        if n < 1:
            raise TuneError(f"workers must be >= 1 or -1, got {workers}")
        if n == 1:
            mapper = _serial_map
        else:
            pm = _ProcessMap(func, n)
            mapper, closer = pm, pm.close

    bar = tqdm(total=maxiter, initial=nit_done, disable=not progress, desc="tune", unit="gen")
    best_seen = [math.inf, nit_done]  # value, generation at which it last improved
    if history:
        best_seen = [min(h["best"] for h in history), int(history[-1]["nit"])]
        for h in history:
            if h["best"] <= best_seen[0] + 1e-12 * abs(best_seen[0]):
                best_seen[1] = int(h["nit"])
                break
    stop_reason = [""]

    def _callback(intermediate_result: scipy.optimize.OptimizeResult) -> bool:
        nit = nit_done + int(intermediate_result.nit)
        energies = np.asarray(intermediate_result.population_energies, dtype=float)
        best = float(intermediate_result.fun)
        finite = energies[np.isfinite(energies)]
        entry = {
            "nit": float(nit),
            "best": best,
            "mean": float(finite.mean()) if finite.size else math.inf,
            "nfev": float(nfev_done + int(intermediate_result.nfev)),
            "elapsed_s": time.perf_counter() - t0,
        }
        history.append(entry)
        bar.update(1)
        bar.set_postfix(best=f"{best:.4g}")
        if not math.isfinite(best_seen[0]) or best < best_seen[0] - 1e-9 * max(
            1.0, abs(best_seen[0])
        ):
            best_seen[0], best_seen[1] = best, nit
        if ckpt is not None:
            _write_checkpoint(
                ckpt,
                {
                    "format": CHECKPOINT_FORMAT,
                    "spec_hash": phash,
                    "names": list(pmap.names),
                    "nit": nit,
                    "nfev": int(entry["nfev"]),
                    "maxiter": maxiter,
                    "popsize": popsize,
                    "seed": seed,
                    "population": np.asarray(intermediate_result.population).tolist(),
                    "population_energies": energies.tolist(),
                    "best_x": np.asarray(intermediate_result.x).tolist(),
                    "best_fun": best,
                    "rng_state": rng.bit_generator.state,
                    "history": history,
                },
            )
        if callback is not None and callback(entry):
            stop_reason[0] = "stopped by the caller's callback"
            return True
        if patience and nit - best_seen[1] >= patience:
            stop_reason[0] = f"early stop: no improvement in {patience} generations"
            return True
        return False

    try:
        if remaining > 0:
            res = scipy.optimize.differential_evolution(
                func,
                pmap.bounds,
                maxiter=remaining,
                popsize=popsize,
                strategy=_Best1Bin(opt.mutation, opt.recombination),
                tol=tol,
                atol=0.0,
                mutation=0.5,  # unused by the callable strategy (it dithers itself)
                recombination=opt.recombination,
                rng=rng,
                callback=_callback,
                polish=False,
                init=init,
                updating="deferred",
                workers=mapper,
                integrality=pmap.integrality if pmap.integrality.any() else None,
            )
            x_best, f_best = np.asarray(res.x, dtype=float), float(res.fun)
            message = stop_reason[0] or str(res.message)
            nfev = nfev_done + int(res.nfev)
            nit = nit_done + int(res.nit)
        else:
            state = _read_checkpoint(ckpt, phash, pmap.size) if ckpt else {}
            x_best = np.asarray(state.get("best_x", pmap.x0), dtype=float)
            f_best = float(state.get("best_fun", fun_initial))
            message, nfev, nit = "maxiter already reached by the checkpoint", nfev_done, nit_done
    finally:
        bar.close()
        closer()

    if fun_initial < f_best:
        log.info("the untuned rule base scores better (%g < %g); keeping it", fun_initial, f_best)
        x_best, f_best = pmap.x0.copy(), fun_initial

    polish_info: dict[str, Any] = {"method": polish, "accepted": False, "nfev": 0}
    cont = ~pmap.integrality
    if polish != "none" and cont.any() and math.isfinite(f_best) and f_best < INFEASIBLE_PENALTY:
        x_best, f_best, polish_info = _polish(
            pmap, func, polish_objective, x_best, f_best, polish, cont
        )
    nfev_total = nfev + nfev_extra + int(polish_info.get("nfev", 0))
    elapsed = time.perf_counter() - t0
    cov_info: dict[str, float] = {}
    if coverage is not None:
        cov_info = {
            "min_firing": coverage.min_firing,
            "before": coverage.coverage(pmap.rb),
            "after": coverage.coverage(pmap.decode(x_best)),
        }
    return TuneResult(
        x=x_best,
        fun=f_best,
        success=f_best <= fun_initial and f_best < INFEASIBLE_PENALTY,
        message=message,
        nfev=nfev_total,
        nit=nit,
        spec_hash=phash,
        names=pmap.names,
        rulebase=pmap.decode(x_best),
        initial_rulebase=pmap.rb,
        fun_initial=fun_initial,
        history=history,
        polish=polish_info,
        elapsed_s=elapsed,
        paths={"checkpoint": str(ckpt)} if ckpt is not None else {},
        coverage=cov_info,
    )


def minimize_box(
    loss: Callable[[FloatArray], float],
    bounds: Sequence[tuple[float, float]],
    *,
    starts: Sequence[float] = (0.25, 0.5),
    maxfev: int = 150,
) -> tuple[float, FloatArray]:
    """Nelder-Mead on ``loss`` from points at each share of ``starts`` across the box; the best.

    For the few continuous parameters of a baseline controller (a PID's gains) that a tuning
    run measures next to the rule base. Parameters are clipped into ``bounds``.
    """
    box = np.asarray(bounds, dtype=float)

    def clipped(p: FloatArray) -> float:
        return float(loss(np.clip(p, box[:, 0], box[:, 1])))

    best: tuple[float, FloatArray] | None = None
    for share in starts:
        x0 = box[:, 0] + float(share) * (box[:, 1] - box[:, 0])
        res = scipy.optimize.minimize(
            clipped,
            x0,
            method="Nelder-Mead",
            options={"maxfev": int(maxfev), "xatol": 1e-4, "fatol": 1e-6},
        )
        if best is None or res.fun < best[0]:
            best = (float(res.fun), np.clip(res.x, box[:, 0], box[:, 1]))
    if best is None:
        raise TuneError("minimize_box: no start given")
    return best


def _polish(
    pmap: ParamMap,
    func: VectorObjective,
    polish_objective: Callable[[RuleBase], float] | None,
    x_best: FloatArray,
    f_best: float,
    method: str,
    cont: np.ndarray,
) -> tuple[FloatArray, float, dict[str, Any]]:
    """Local polish of the continuous entries; accepted only if ``func`` does not get worse."""
    local = (
        func if polish_objective is None else VectorObjective(pmap, polish_objective, func.coverage)
    )
    x_fixed = x_best.copy()
    lo = np.array([b[0] for b in pmap.bounds])[cont]
    hi = np.array([b[1] for b in pmap.bounds])[cont]
    count = [0]

    def f(z: FloatArray) -> float:
        count[0] += 1
        x = x_fixed.copy()
        x[cont] = np.clip(z, lo, hi)
        return local(x)

    n = int(cont.sum())
    options: dict[str, Any] = {"maxiter": 60 if method == "L-BFGS-B" else 20 * n}
    if method == "L-BFGS-B":
        # finite differences with a step of 1e-4 of each parameter's span
        options["eps"] = 1e-4 * float(np.min(hi - lo))
        options["maxfun"] = 60 * (n + 1)
    if method in ("Nelder-Mead", "Powell"):
        options["maxfev"] = 40 * (n + 1)
    before = f(x_best[cont])
    try:
        res = scipy.optimize.minimize(
            f, x_best[cont], method=method, bounds=list(zip(lo, hi)), options=options
        )
        z = np.clip(np.asarray(res.x, dtype=float), lo, hi)
    except (ValueError, FloatingPointError) as err:
        log.warning("polish %s failed: %s", method, err)
        return x_best, f_best, {"method": method, "accepted": False, "nfev": count[0]}
    x_new = x_fixed.copy()
    x_new[cont] = z
    f_new = func(x_new)
    count[0] += 1
    info = {
        "method": method,
        "local_before": before,
        "local_after": float(f(z)),
        "fun_before": f_best,
        "fun_after": f_new,
        "accepted": bool(f_new <= f_best),
        "nfev": count[0] + 1,
    }
    if f_new <= f_best:
        return x_new, f_new, info
    log.info("polish %s rejected: objective %g -> %g", method, f_best, f_new)
    return x_best, f_best, info


@contextlib.contextmanager
def _fold_engine_default_warnings() -> Iterator[None]:
    """Fold the per-candidate engine warnings about the declared default into one line.

    Differential evolution builds thousands of engines; a candidate whose terms leave a gap
    in rule coverage gets the output's declared default there (and is scored with it). Each
    engine would warn once; here they are counted and summarised in a single warning.
    Forked worker processes inherit the filter, but their counts stay there: with
    ``workers > 1`` (or Dask) the summary counts only the candidates scored in this process
    (hence "at least"). With the coverage check on, uncovered candidates are rejected before
    any engine evaluates them, so these warnings become rare.
    """
    from fuzzytune.engines.fast import folded_default_warnings

    with folded_default_warnings() as counter:
        yield
    if counter.warnings:
        log.warning(
            "at least %d candidate rule bases returned the declared default somewhere "
            "(a gap in rule coverage); they were scored with it",
            counter.warnings,
        )


def _check_destinations(
    out: str | Path | None, report: str | Path | None, checkpoint: str | Path | None
) -> None:
    """Refuse unusable output paths before the (long) run rather than after it."""
    if out is not None and Path(out).is_dir():
        raise TuneError(f"{out}: --out is a folder; expected the path of the tuned rule file")
    if report is not None and Path(report).exists() and not Path(report).is_dir():
        raise TuneError(f"{report}: --report is a file; expected a folder for report.md")
    if checkpoint is not None and Path(checkpoint).is_dir():
        raise TuneError(f"{checkpoint}: --checkpoint is a folder; expected a JSON file path")


def coverage_check(rb: RuleBase, spec: TuneSpec) -> CoverageCheck | None:
    """The coverage check of a tuning run from ``spec.coverage`` (``[tune.coverage]``).

    ``min_firing`` absent (automatic): the threshold is ``min(DEFAULT_MIN_FIRING, coverage
    of the untuned rule base)``, so the untuned rule base is always feasible; off when the
    untuned rule base itself leaves gaps (it relies on the declared default). ``min_firing =
    0``: off. An explicit threshold the untuned rule base misses is kept (logged).
    """
    opts = dict(spec.coverage)
    points = int(opts.get("points", 2048))  # type: ignore[call-overload]
    where = spec.source or rb.source or "<tune spec>"
    if "min_firing" in opts:
        wanted = float(opts["min_firing"])  # type: ignore[arg-type]
        if wanted <= 0.0:
            return None
        check = CoverageCheck(rb, min_firing=wanted, points=points)
        c0 = check.coverage(rb)
        if c0 < wanted:
            log.warning(
                "%s: tune.coverage.min_firing = %g, but the untuned rule base fires no rule "
                "above %.3g somewhere in the input ranges; it counts as infeasible",
                where,
                wanted,
                c0,
            )
        return check
    check = CoverageCheck(rb, min_firing=DEFAULT_MIN_FIRING, points=points)
    c0 = check.coverage(rb)
    if c0 <= 0.0:
        log.info(
            "%s: the untuned rule base leaves inputs where no rule fires (it relies on the "
            "declared default); no coverage check (set tune.coverage.min_firing to force one)",
            where,
        )
        return None
    check.min_firing = min(DEFAULT_MIN_FIRING, c0)
    return check


def find_spec(rulefile: str | Path) -> Path | None:
    """The tuning spec next to a rule file: ``name.tune.toml`` for ``name.toml``."""
    p = Path(rulefile)
    cand = p.with_name(p.stem + ".tune.toml")
    return cand if cand.is_file() else None


def _as_spec(spec: TuneSpec | str | Path | None, rulefile: Path | None) -> TuneSpec:
    if isinstance(spec, TuneSpec):
        return spec
    if spec is not None:
        return load_tune_spec(spec)
    if rulefile is not None:
        found = find_spec(rulefile)
        if found is not None:
            log.info("using the tuning spec %s", found)
            return load_tune_spec(found)
    return default_spec()


def tune(
    rulebase: RuleBase | str | Path,
    recordings: Sequence[Any] | None = None,
    *,
    spec: TuneSpec | str | Path | None = None,
    objective: str | Callable[[RuleBase], float] | None = None,
    maxiter: int | None = None,
    popsize: int | None = None,
    seed: int | None = None,
    workers: int | Callable[..., Any] = 1,
    scheduler: object | None = None,
    polish: str | None = None,
    patience: int | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    out: str | Path | None = None,
    report: str | Path | None = None,
    progress: bool = True,
    starts: int | None = None,
    evaluate: bool = True,
    baselines: bool = True,
    budget: str | None = None,
    lookup: str | None = None,
) -> TuneResult:
    """Tune a rule base on the train split of recordings; report train and test side by side.

    Parameters
    ----------
    rulebase : RuleBase or path
        The rule base, or its rule file (then ``out`` is written from it with its comments
        and layout, only numbers changed, and ``name.tune.toml`` next to it is the default
        spec).
    recordings : sequence of path
        Recording folders or dataset folders (with a split manifest), an open dataset, or
        recordings located by :func:`fuzzytune.recordings.catalog.select`. The catalog says
        each one's split, once; only the **train** recordings are used for tuning, the test
        ones only for the report.
    spec : TuneSpec or path, optional
        What may change; default the file next to the rule file, else every MF parameter.
    objective : {"closed-loop", "imitation", "mixed"} or callable, optional
        Default ``spec.objective``. A callable ``f(rb) -> float`` replaces the built-in
        objectives (no recordings needed; no train/test table then).
    maxiter, popsize, seed, workers, scheduler, polish, patience, checkpoint, resume, progress
        See :func:`optimize`.
    out : path, optional
        Where to write the tuned rule file.
    report : path, optional
        Folder for ``report.md`` and its PNG plots.
    starts : int, optional
        Closed-loop starts per recording (default from ``spec.closed_loop`` or 24).
    evaluate : bool
        Compute the train/test table (untuned, tuned, baselines) after tuning.
    baselines : bool
        Include the ref. [5] and disparity-search baselines in the table.
    budget : {"small", "default", "large"}, optional
        A named budget of :data:`BUDGETS` (``maxiter``, ``popsize``, ``patience``,
        ``starts``) instead of the spec's settings; explicit arguments still win. None: the
        spec's settings. Before the optimiser starts, one evaluation is timed and the
        expected duration logged (warning level).
    lookup : {"nearest", "linear"}, optional
        The closed-loop replay's observation lookup (default: the spec's
        ``[tune.closed_loop] lookup``, else linear).

    Returns
    -------
    TuneResult

    Notes
    -----
    Rule coverage: unless ``[tune.coverage] min_firing = 0``, every candidate must fire
    some rule at least ``min_firing`` strongly everywhere in the input ranges (sampled,
    :class:`CoverageCheck`; automatic threshold: :func:`coverage_check`), so that the tuned
    rule base never falls back to the output's default (a jump the frozen export cannot
    tabulate). ``result.coverage`` reports it before and after.
    """
    from fuzzytune.evaluation import objectives as objmod

    _check_destinations(out, report, checkpoint)
    if starts is not None and (isinstance(starts, bool) or int(starts) < 1):
        raise TuneError(f"starts: expected an integer >= 1 (start angles per sweep), got {starts}")
    rulefile: Path | None = None
    if isinstance(rulebase, RuleBase):
        rb = rulebase
        if rb.source and Path(rb.source).is_file():
            rulefile = Path(rb.source)
    else:
        from fuzzytune.formats.toml import load_rulebase

        rulefile = Path(rulebase)
        rb = load_rulebase(rulefile)
    the_spec = _as_spec(spec, rulefile)
    max_s: float | None = None
    if budget is not None:
        if budget not in BUDGETS:
            raise TuneError(f"unknown budget {budget!r}; known: {', '.join(BUDGETS)}")
        b = BUDGETS[budget]
        max_s = b["max_s"] if maxiter is None else None  # an explicit maxiter is kept
        maxiter = b["maxiter"] if maxiter is None else maxiter
        popsize = b["popsize"] if popsize is None else popsize
        patience = b["patience"] if patience is None else patience
        starts = b["starts"] if starts is None else starts
    if lookup is not None:
        from fuzzytune.evaluation.replay import LOOKUPS

        if lookup not in LOOKUPS:
            raise TuneError(f"unknown lookup {lookup!r}; known: {', '.join(LOOKUPS)}")
        the_spec = the_spec.replace(closed_loop={**dict(the_spec.closed_loop), "lookup": lookup})
    objmod.check_options(the_spec)
    pmap = ParamMap(rb, the_spec)
    coverage = coverage_check(rb, the_spec)

    polish_objective = None
    data_id: dict[str, Any] = {}
    # seeds the closed-loop start angles (the optimiser's seed is the same number)
    data_seed = int(seed if seed is not None else the_spec.optimizer.seed)
    train = test = None
    located: list[Any] = []  # the recordings as the catalog located them (with their split)
    if callable(objective):
        obj = objective
        data_id["objective"] = getattr(objective, "__qualname__", repr(objective))
    else:
        kind = objective or the_spec.objective
        if recordings is None or len(recordings) == 0:
            raise TuneError(f"the {kind} objective needs recordings (--recordings DIR)")
        from fuzzytune.control.features import resolve_features

        needs_disparity = any(
            f.needs_disparity for f in resolve_features(rb.inputs, source=rb.source)
        )
        from fuzzytune.recordings.catalog import select

        # the catalog resolves each recording's dataset and split here, once; the objectives
        # and the train/test table below reuse what it found
        located = select(recordings)
        train, test = objmod.split_recordings(located, with_disparity=needs_disparity)
        if not train:
            raise TuneError(
                "no train recordings among "
                + ", ".join(str(r) for r in recordings)
                + " (tuning uses the train split only)"
            )
        n_starts = int(
            starts if starts is not None else cast(int, the_spec.closed_loop.get("starts", 24))
        )
        obj, polish_objective = objmod.build_objective(
            kind, rb, train, spec=the_spec, starts=n_starts, seed=data_seed
        )
        data_id.update(
            objective=kind,
            train=[r.ident for r in train],
            starts=n_starts,
            seed_data=data_seed,
        )
    if coverage is not None:
        data_id["coverage_min_firing"] = coverage.min_firing
        data_id["coverage_points"] = coverage.points
    phash = spec_hash(
        rb,
        the_spec,
        {**data_id, "popsize": popsize, "seed": seed},
    )
    if (progress or budget is not None) and not resume:
        maxiter = _plan_duration(
            obj,
            rb,
            len(pmap.names),
            maxiter=int(the_spec.optimizer.maxiter if maxiter is None else maxiter),
            popsize=int(the_spec.optimizer.popsize if popsize is None else popsize),
            workers=workers,
            max_s=max_s,
        )
    with _fold_engine_default_warnings():
        result = optimize(
            pmap,
            obj,
            polish_objective=polish_objective,
            maxiter=maxiter,
            popsize=popsize,
            seed=seed,
            workers=workers,
            scheduler=scheduler,
            polish=polish,
            patience=patience,
            checkpoint=checkpoint,
            resume=resume,
            progress=progress,
            problem_hash=phash,
            coverage=coverage,
        )
    tuned = round_rulebase(result.rulebase)
    if not pmap.is_feasible(tuned) or (
        coverage is not None and coverage.penalty(tuned) is not None
    ):
        # rounding is monotone and odd; only a non-mirror tie (or a coverage exactly at
        # the threshold) can be broken by it
        tuned = result.rulebase
    result.rulebase = tuned
    if coverage is not None:
        result.coverage["after"] = coverage.coverage(tuned)
    if out is not None:
        from fuzzytune.formats.toml import save_rulebase

        outp = Path(out)
        outp.parent.mkdir(parents=True, exist_ok=True)
        save_rulebase(tuned, outp, template=rulefile)
        result.paths["rulefile"] = str(outp)
    if evaluate and train is not None:
        ev_train, ev_test = (
            objmod.split_recordings(located, with_disparity=True) if baselines else (train, test)
        )
        result.table = objmod.evaluate_table(
            {"untuned": rb, "tuned": tuned},
            ev_train,
            ev_test or [],
            starts=int(
                starts if starts is not None else cast(int, the_spec.closed_loop.get("starts", 24))
            ),
            seed=data_seed,
            config=objmod.replay_config(the_spec.closed_loop),
            baselines=baselines,
        )
        result.warnings.extend(objmod.overfit_warnings(result.table, controllers=["tuned"]))
        for w in result.warnings:
            log.warning("%s", w)
    if report is not None:
        from fuzzytune.evaluation.report import write_report

        result.paths.update(write_report(result, report))
    return result
