"""Tuning objectives: closed-loop replay, imitation of the ideal step, weighted mixes.

Every objective is a picklable callable ``objective(rb) -> float`` (lower is better) holding
only plain data and numpy arrays, so the tuner can ship it to worker processes or a Dask
cluster once and evaluate thousands of candidate rule bases there.

Closed loop (:class:`ClosedLoopObjective`)
    The candidate's :class:`~fuzzytune.control.fuzzy.FuzzyController` is replayed with
    :func:`fuzzytune.evaluation.replay.replay` against every train sweep from ``starts``
    seeded random symmetric start angles (the same starts for every candidate and for the
    baselines), then scored per episode with
    :func:`fuzzytune.evaluation.metrics.trajectory_metrics`::

        cost = iters_1px                       if the episode ends (and stays) within 1 px
             = max_steps + fail_penalty        otherwise
        objective = mean(cost) + error_weight * mean(min(final_error_px, error_cap_px))

    ``iters_1px`` is the number of images until the angle is within 1 px of residual
    disparity of the ground truth and stays there; the error term rewards getting closer
    on failing episodes too (it makes the landscape less flat).

Imitation (:class:`ImitationObjective`)
    Over all logged observations of the train recordings, the mean squared difference
    (deg^2) between the candidate's step and the ideal step toward the ground truth,
    ``theta - g`` (``g`` the nearest ground-truth angle; the step that lands on it, since
    ``theta_next = theta - step``), clipped to the output range and to the servo's per-step
    limit. Sweep rows are each taken as the first image of an episode (history features at
    their first-image values); run recordings are fed in logged order, so history features
    see the logged history. Features are computed once with the untuned controller: exact
    for every observation-derived feature; ``step_prev`` sees the logged run's steps.
    Smooth in the MF parameters: the polish target.

Mixed (:class:`MixedObjective`)
    ``w_cl * closed_loop + w_im * imitation``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fuzzytune._typing import FloatArray
from fuzzytune.control.base import MATCH_FIELDS, EpisodeContext, ObservationBatch
from fuzzytune.control.fuzzy import FuzzyController
from fuzzytune.errors import FuzzytuneError, TuneError
from fuzzytune.evaluation.metrics import (
    iterations_within,
    residual_px,
    summarize_metrics,
    trajectory_metrics,
)
from fuzzytune.evaluation.replay import (
    ReplayConfig,
    ServoLimits,
    SweepTable,
    ground_truth_per_row,
    mean_f_px,
    replay,
    run_observations,
    start_angles_deg,
)
from fuzzytune.rulebase.model import RuleBase

__all__ = [
    "TuneData",
    "split_recordings",
    "ClosedLoopObjective",
    "ImitationObjective",
    "MixedObjective",
    "build_objective",
    "check_options",
    "replay_config",
    "evaluate_table",
    "overfit_warnings",
    "TABLE_COLUMNS",
]

log = logging.getLogger(__name__)

#: Columns of the train/test table (besides ``controller`` and ``split``).
TABLE_COLUMNS = (
    "episodes",
    "iters_1px_median",
    "iters_1px_p95",
    "success_rate",
    "success_2px_rate",
    "final_error_px_median",
    "final_error_deg_median",
    "objective",
)

_CL_KEYS = {
    "starts",
    "max_steps",
    "stop_deg",
    "stop_count",
    "lookup",
    "max_step_deg",
    "fail_penalty",
    "error_weight",
    "error_cap_px",
}
_IM_KEYS = {"max_step_deg"}


@dataclass
class TuneData:
    """One recording prepared for tuning.

    Attributes
    ----------
    ident : str
        Recording id (folder name or ``meta["id"]``).
    split : str
        ``"train"``, ``"test"`` or ``""`` (unknown: treated as train).
    table : SweepTable or None
        Sweep recordings: the cached feature table.
    run_steps : DataFrame or None
        Run recordings: the logged steps.
    ground_truth_deg : tuple of float
    f_px, baseline_m : float
    """

    ident: str
    split: str
    table: SweepTable | None = None
    run_steps: pd.DataFrame | None = field(default=None, repr=False)
    ground_truth_deg: tuple[float, ...] = ()
    f_px: float = math.nan
    baseline_m: float = math.nan


def split_recordings(
    paths: Any, *, with_disparity: bool = False
) -> tuple[list[TuneData], list[TuneData]]:
    """Load recordings and separate them by split: ``(train, test)``.

    Parameters
    ----------
    paths : path, sequence of paths, or recordings located by the catalog
        Recording folders, folders of recordings (a dataset folder), an open dataset, or the
        result of :func:`fuzzytune.recordings.catalog.select` (then nothing is resolved again:
        :func:`fuzzytune.evaluation.tune.tune` locates its recordings once).
    with_disparity : bool
        Fill the sweeps' disparity column from their frames (for the disparity baseline).

    Notes
    -----
    Sweeps are read through :func:`fuzzytune.evaluation.sweep.load_tables` (the sweep's
    cached tables). The split of every recording is the catalog's
    (:meth:`~fuzzytune.recordings.catalog.Located.split_with`: the dataset's ``split.toml``,
    else the ``split`` of a loose recording's metadata); a recording without one counts as
    train (logged).
    """
    from fuzzytune.evaluation.sweep import load_tables
    from fuzzytune.recordings.catalog import select
    from fuzzytune.recordings.format import read_recording

    train: list[TuneData] = []
    test: list[TuneData] = []
    seen: set[str] = set()
    for located in select(paths):
        key = str(Path(located.path).resolve())
        if key in seen:
            continue
        seen.add(key)
        rec = located.recording if located.recording is not None else read_recording(located.path)
        if rec.kind == "sweep":
            table = load_tables([located], with_disparity=with_disparity)[0]
            d = TuneData(
                table.recording_id,
                table.split,
                table,
                None,
                table.ground_truth_deg,
                table.f_px,
                table.baseline_m,
            )
        else:
            meta = dict(rec.meta or {})
            d = TuneData(
                str(meta.get("id") or Path(located.path).name),
                located.split_with(meta),
                None,
                rec.steps,
                tuple(rec.ground_truth_deg or ()),
                mean_f_px(rec),
                float(rec.baseline_m),
            )
        if not d.split:
            log.info("recording %s has no split; used as train", d.ident)
        (test if d.split == "test" else train).append(d)
    return train, test


def replay_config(options: Mapping[str, Any] | None = None) -> ReplayConfig:
    """The replay settings of the closed-loop objective from ``[tune.closed_loop]`` options."""
    o = dict(options or {})
    base = ReplayConfig()
    limits = ServoLimits(
        min_deg=base.limits.min_deg,
        max_deg=base.limits.max_deg,
        max_step_deg=o.get("max_step_deg", base.limits.max_step_deg),
    )
    return ReplayConfig(
        max_steps=int(o.get("max_steps", base.max_steps)),
        stop_deg=float(o.get("stop_deg", base.stop_deg)),
        stop_count=int(o.get("stop_count", base.stop_count)),
        lookup=str(o.get("lookup", base.lookup)),
        limits=limits,
    )


def _episode_metrics(res: Any, config: ReplayConfig) -> pd.DataFrame:
    frames = []
    for k, table in enumerate(res.tables):
        sel = res.table_index == k
        if not sel.any():
            continue
        df = trajectory_metrics(
            res.theta_deg[sel],
            res.steps[sel],
            res.applied_deg[sel],
            res.clipped[sel],
            res.clipped_low[sel],
            res.zncc[sel],
            ground_truth_deg=table.ground_truth_deg,
            f_px=table.f_px,
            sweep_theta_deg=table.theta_deg,
            sweep_zncc=table.zncc,
            stop_deg=config.stop_deg,
        )
        df.insert(0, "recording", table.recording_id)
        df.insert(1, "split", table.split)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


class ClosedLoopObjective:
    """Mean closed-loop cost of a rule base on sweep tables (module docstring).

    Parameters
    ----------
    tables : sequence of SweepTable
        Sweeps with ground truth and focal length.
    starts : int
        Start angles per sweep (seeded, the same for every candidate).
    seed : int
    config : ReplayConfig
    fail_penalty : float
        Added to ``max_steps`` for an episode that does not end within 1 px.
    error_weight : float
        Weight of the capped final error, per px.
    error_cap_px : float
        Cap of the final error, px.
    """

    def __init__(
        self,
        tables: Sequence[SweepTable],
        *,
        starts: int = 24,
        seed: int = 0,
        config: ReplayConfig | None = None,
        fail_penalty: float = 10.0,
        error_weight: float = 0.05,
        error_cap_px: float = 50.0,
    ) -> None:
        self.tables = [t for t in tables if t.ground_truth_deg and math.isfinite(t.f_px)]
        if not self.tables:
            raise TuneError(
                "the closed-loop objective needs sweep recordings with ground truth and f_px"
            )
        self.config = config or ReplayConfig()
        self.starts = [
            start_angles_deg(t, starts, seed, limits=self.config.limits) for t in self.tables
        ]
        self.fail_penalty = float(fail_penalty)
        self.error_weight = float(error_weight)
        self.error_cap_px = float(error_cap_px)

    def episodes(self, controller: Any) -> pd.DataFrame:
        """Per-episode metrics of any batch controller on the objective's episodes."""
        res = replay(controller, self.tables, self.starts, config=self.config)
        return _episode_metrics(res, self.config)

    def score(self, df: pd.DataFrame) -> float:
        """The objective value of per-episode metrics (``iters_1px``, ``final_error_px``)."""
        return self._cost(df["iters_1px"].to_numpy(float), df["final_error_px"].to_numpy(float))

    def _cost(self, iters: FloatArray, final_px: FloatArray) -> float:
        cost = np.where(np.isnan(iters), self.config.max_steps + self.fail_penalty, iters)
        err = np.minimum(np.nan_to_num(final_px, nan=self.error_cap_px), self.error_cap_px)
        return float(cost.mean() + self.error_weight * err.mean())

    def costs(self, res: Any) -> tuple[FloatArray, FloatArray]:
        """``(iters_1px, final_error_px)`` per episode of a replay, numpy only.

        The same numbers as :func:`~fuzzytune.evaluation.metrics.trajectory_metrics` (built
        from its own functions) without the DataFrame: the hot path of the tuner.
        """
        n, width = res.theta_deg.shape
        valid = np.arange(width)[None, :] <= res.steps[:, None]
        iters = np.empty(n)
        final_px = np.empty(n)
        for k, table in enumerate(res.tables):
            sel = res.table_index == k
            if not sel.any():
                continue
            steps = res.steps[sel]
            err = np.where(
                valid[sel],
                residual_px(res.theta_deg[sel], table.ground_truth_deg, table.f_px),
                np.nan,
            )
            iters[sel] = iterations_within(err, steps, 1.0)
            final_px[sel] = err[np.arange(steps.shape[0]), steps]
        return iters, final_px

    def __call__(self, rb: RuleBase) -> float:
        res = replay(FuzzyController(rb), self.tables, self.starts, config=self.config)
        return self._cost(*self.costs(res))


class ImitationObjective:
    """Mean squared error (deg^2) between the rule base's step and the ideal step.

    Parameters
    ----------
    rb : RuleBase
        The untuned rule base (fixes the inputs and their features).
    data : sequence of TuneData
        Recordings with ground truth.
    max_step_deg : float, optional
        Servo per-step limit the ideal step is clipped to.
    """

    def __init__(
        self, rb: RuleBase, data: Sequence[TuneData], *, max_step_deg: float | None = None
    ) -> None:
        ctl = FuzzyController(rb)
        self.output = ctl.output
        out_var = rb.variable(ctl.output)
        lo, hi = float(out_var.range[0]), float(out_var.range[1])
        if max_step_deg is not None:
            lo, hi = max(lo, -float(max_step_deg)), min(hi, float(max_step_deg))
        xs: list[FloatArray] = []
        ys: list[FloatArray] = []
        for d in data:
            if not d.ground_truth_deg and (
                d.run_steps is None or "gt_theta_deg" not in d.run_steps
            ):
                continue
            if d.table is not None:
                t = d.table
                n = t.n
                batch = ObservationBatch(
                    theta_deg=t.theta_deg.copy(),
                    zncc=t.zncc,
                    zncc_raw=t.zncc_raw,
                    depth_m=t.depth_m,
                    disparity_px=t.disparity_px,
                    textureless=np.asarray(t.textureless, dtype=bool),
                    active=np.ones(n, dtype=bool),
                    **{k: getattr(t, k) for k in MATCH_FIELDS},
                )
                ctl.reset_batch(EpisodeContext.empty(n))
                xs.append(ctl.inputs_for(batch))
                g = np.asarray(t.ground_truth_deg, dtype=float)
                gt = g[np.argmin(np.abs(t.theta_deg[:, None] - g[None, :]), axis=1)]
                ys.append(np.clip(t.theta_deg - gt, lo, hi))
            elif d.run_steps is not None:
                X, ideal = _run_inputs(ctl, d)
                xs.append(X)
                ys.append(np.clip(ideal, lo, hi))
        if not xs:
            raise TuneError("the imitation objective needs recordings with ground truth")
        self.X = np.concatenate(xs)
        self.ideal_deg = np.concatenate(ys)
        self.n = int(self.X.shape[0])

    def steps(self, rb: RuleBase) -> FloatArray:
        """The rule base's step at every observation, deg, shape ``(n,)``."""
        ctl = FuzzyController(rb, output=self.output)
        return ctl.engine.evaluate_array(self.X)[:, ctl._out]

    def __call__(self, rb: RuleBase) -> float:
        e = self.steps(rb) - self.ideal_deg
        return float(np.mean(e * e))


def _run_inputs(ctl: FuzzyController, d: TuneData) -> tuple[FloatArray, FloatArray]:
    """Engine inputs of a run's logged observations (its history the logged one) and the
    ideal step toward the ground truth, for the rows whose ground truth is known."""
    steps = d.run_steps
    if steps is None:
        raise TuneError(f"recording {d.ident!r}: not a run recording")
    theta, batches = run_observations(
        steps, baseline_m=d.baseline_m, where=f"recording {d.ident!r}"
    )
    logged = np.nan_to_num(
        steps["command_step_deg"].to_numpy(float)
        if "command_step_deg" in steps
        else np.zeros(len(steps))
    )
    ctl.reset_batch(EpisodeContext.single(f_px=d.f_px, baseline_m=d.baseline_m))
    X = np.empty((len(batches), len(ctl.features)))
    for i, b in enumerate(batches):
        X[i] = ctl.inputs_for(b)[0]
        ctl._history.update(b, logged[i : i + 1])
    gt = ground_truth_per_row(steps, theta, d.ground_truth_deg)
    ok = np.isfinite(gt)
    return X[ok], (theta - gt)[ok]


class MixedObjective:
    """``sum(weight * objective(rb))`` over ``(weight, objective)`` parts."""

    def __init__(self, parts: Sequence[tuple[float, Any]]) -> None:
        self.parts = [(float(w), o) for w, o in parts if w > 0]
        if not self.parts:
            raise TuneError("the mixed objective needs at least one positive weight")

    def __call__(self, rb: RuleBase) -> float:
        return float(sum(w * o(rb) for w, o in self.parts))


# [tune.closed_loop] / [tune.imitation] value checks: key -> (kind, lowest, strictly above)
_OPTION_CHECKS: dict[str, tuple[str, float, bool]] = {
    "starts": ("int", 1, False),
    "max_steps": ("int", 1, False),
    "stop_count": ("int", 1, False),
    "stop_deg": ("float", 0.0, False),
    "max_step_deg": ("float", 0.0, True),
    "fail_penalty": ("float", 0.0, False),
    "error_weight": ("float", 0.0, False),
    "error_cap_px": ("float", 0.0, True),
}


def check_options(spec: Any) -> None:
    """Validate the ``[tune.closed_loop]`` and ``[tune.imitation]`` tables of a spec.

    Raises
    ------
    TuneError
        One line ``file: tune.closed_loop.key: expected ..., got ...`` (unknown keys too).
    """
    src = getattr(spec, "source", "") or "<tune spec>"
    for name, keys, table in (
        ("closed_loop", _CL_KEYS, spec.closed_loop),
        ("imitation", _IM_KEYS, spec.imitation),
    ):
        for k, v in table.items():
            where = f"{src}: tune.{name}.{k}"
            if k not in keys:
                raise TuneError(f"{where}: unknown key; known: {', '.join(sorted(keys))}")
            if k == "lookup":
                if v not in ("nearest", "linear"):
                    raise TuneError(f"{where}: expected 'nearest' or 'linear', got {v!r}")
                continue
            kind, low, strict = _OPTION_CHECKS[k]
            ok = not isinstance(v, bool) and (
                isinstance(v, int) if kind == "int" else isinstance(v, (int, float))
            )
            ok = ok and math.isfinite(v) and (v > low if strict else v >= low)
            if not ok:
                what = "an integer" if kind == "int" else "a finite number"
                rel = ">" if strict else ">="
                raise TuneError(f"{where}: expected {what} {rel} {low:g}, got {v!r}")


def build_objective(
    kind: str,
    rb: RuleBase,
    train: Sequence[TuneData],
    *,
    spec: Any,
    starts: int = 24,
    seed: int = 0,
) -> tuple[Any, Any]:
    """``(objective, polish_objective)`` for ``kind`` in closed-loop | imitation | mixed.

    ``spec`` is the :class:`~fuzzytune.evaluation._params.TuneSpec` (its ``closed_loop``,
    ``imitation`` and ``weights`` tables).
    """
    check_options(spec)
    cl_opts = dict(spec.closed_loop)
    im = None
    cl = None
    if kind in ("imitation", "mixed"):
        im = ImitationObjective(rb, train, max_step_deg=spec.imitation.get("max_step_deg"))
    if kind in ("closed-loop", "mixed"):
        tables = [d.table for d in train if d.table is not None]
        if not tables:
            raise TuneError("the closed-loop objective needs sweep recordings in the train split")
        cl = ClosedLoopObjective(
            tables,
            starts=starts,
            seed=seed,
            config=replay_config(cl_opts),
            fail_penalty=float(cl_opts.get("fail_penalty", 10.0)),
            error_weight=float(cl_opts.get("error_weight", 0.05)),
            error_cap_px=float(cl_opts.get("error_cap_px", 50.0)),
        )
    if kind == "imitation":
        return im, im
    if kind == "closed-loop":
        return cl, None
    if kind == "mixed":
        w = spec.weights
        mixed = MixedObjective([(w.get("closed_loop", 1.0), cl), (w.get("imitation", 1.0), im)])
        return mixed, im
    raise TuneError(f"unknown objective {kind!r}; known: closed-loop, imitation, mixed")


def _baselines() -> list[Any]:
    from fuzzytune.control.disparity import DisparityController
    from fuzzytune.control.hillclimb import HillClimbController

    return [HillClimbController(name="hillclimb [5]"), DisparityController(name="disparity search")]


def evaluate_table(
    rulebases: Mapping[str, RuleBase],
    train: Sequence[TuneData],
    test: Sequence[TuneData],
    *,
    starts: int = 24,
    seed: int = 0,
    config: ReplayConfig | None = None,
    baselines: bool = True,
    extra_controllers: Sequence[Any] = (),
) -> pd.DataFrame:
    """Train and test metrics of rule bases and baselines side by side, one row per pair.

    Columns: ``controller, split`` then :data:`TABLE_COLUMNS` (iterations to 1 px median and
    p95 over the converged episodes, success rate at 1 px and at 2 px, median final error
    px/deg, the closed-loop objective). The disparity baseline is left out of a split whose
    sweeps have no disparity column.
    """
    config = config or ReplayConfig()
    rows = []
    controllers: list[tuple[str, Any]] = [
        (name, FuzzyController(rb, name=name)) for name, rb in rulebases.items()
    ]
    controllers += [(c.name, c) for c in extra_controllers]
    if baselines:
        controllers += [(c.name, c) for c in _baselines()]
    for split, data in (("train", train), ("test", test)):
        tables = [d.table for d in data if d.table is not None and d.ground_truth_deg]
        if not tables:
            continue
        obj = ClosedLoopObjective(tables, starts=starts, seed=seed, config=config)
        for name, ctl in controllers:
            if name == "disparity" and not all(t.has_disparity for t in obj.tables):
                log.info("no disparity in the %s sweeps: disparity baseline skipped", split)
                continue
            try:
                df = obj.episodes(ctl)
            except FuzzytuneError as err:
                log.warning("%s on %s: %s", name, split, err)
                continue
            s = summarize_metrics(df.assign(controller=name), ["controller"]).iloc[0]
            rows.append(
                {
                    "controller": name,
                    "split": split,
                    "episodes": int(s["episodes"]),
                    "iters_1px_median": float(s["iters_1px_median"]),
                    "iters_1px_p95": float(s["iters_1px_p95"]),
                    "success_rate": float(s["success_rate"]),
                    "success_2px_rate": float((df["final_error_px"] <= 2.0).mean()),
                    "final_error_px_median": float(s["final_error_px_median"]),
                    "final_error_deg_median": float(df["final_error_deg"].abs().median()),
                    "objective": obj.score(df),
                }
            )
    return pd.DataFrame(rows, columns=["controller", "split", *TABLE_COLUMNS])


def overfit_warnings(
    table: pd.DataFrame,
    *,
    controllers: Sequence[str] | None = None,
    ratio: float = 1.5,
    drop: float = 0.1,
) -> list[str]:
    """Warnings for controllers whose test metrics are much worse than their train metrics.

    Much worse = test objective above ``ratio`` x train, or test success rate more than
    ``drop`` below train. ``controllers`` limits the check (e.g. to the tuned ones).
    """
    out: list[str] = []
    if table is None or table.empty:
        return out
    for name, g in table.groupby("controller", sort=False):
        if controllers is not None and name not in controllers:
            continue
        tr = g[g["split"] == "train"]
        te = g[g["split"] == "test"]
        if tr.empty or te.empty:
            continue
        a, b = tr.iloc[0], te.iloc[0]
        if b["objective"] > ratio * a["objective"] + 1e-9:
            out.append(
                f"{name}: test objective {b['objective']:.3g} is much worse than train "
                f"{a['objective']:.3g} (over {ratio:g}x): the tuning may not generalise"
            )
        if b["success_rate"] < a["success_rate"] - drop:
            out.append(
                f"{name}: test success rate {b['success_rate']:.0%} is much lower than train "
                f"{a['success_rate']:.0%}"
            )
    return out
