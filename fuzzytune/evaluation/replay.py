"""Replay controllers against recordings: closed loop on sweeps, open loop on runs.

**Closed loop against a sweep.** A sweep recording holds the head's observations (ZNCC,
depth, optionally the disparity) at many angles over a static scene, so any controller can be
replayed counterfactually: start at an angle, look up the observation recorded nearest to (or
linearly interpolated at) the current encoder angle, let the controller step, apply the servo
limits, repeat until the controller stops moving or the step budget runs out.

* Servo limits (:class:`ServoLimits`): no divergence past ``min_deg`` (0: the paper's
  restriction), no verging past ``max_deg`` (default: the end of the sweep, beyond which nothing
  was observed), at most ``max_step_deg`` per move. A limited move is clipped and counted
  (or, ``on_min="return"``, a move past 0 sends the head back to its start, as in the paper).
* Stop: ``|applied step| < stop_deg`` for ``stop_count`` moves in a row (the head no longer
  moves), or ``max_steps`` moves.
* Episodes of *all* recordings are stepped in lockstep through one
  :meth:`~fuzzytune.control.base.BatchController.step_batch` call per move: one engine call per
  move for the whole sweep, which is what makes the method sweep and the tuner fast.
* Starts are random symmetric angles, uniform over the reachable range, seeded per episode
  from ``(seed, recording id, start index)`` with SHA-256 (not Python's salted ``hash``), so
  every controller sees the same starts and results do not depend on the parallelism. Optional
  ZNCC noise uses a generator seeded from ``(seed, recording id, start index, controller name)``.
* :class:`SweepTable` is the cached per-sweep feature table: features computed once per frame.

**Open loop against a run** (:func:`open_loop`): the controller's step at every logged
observation, against the logged step and the step toward ground truth.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from fuzzytune._typing import FloatArray
from fuzzytune.control.base import (
    MATCH_FIELDS,
    BatchController,
    EpisodeContext,
    ObservationBatch,
)
from fuzzytune.errors import DatasetError, FuzzytuneError

__all__ = [
    "SweepTable",
    "ServoLimits",
    "ReplayConfig",
    "ReplayResult",
    "episode_seed",
    "start_angles_deg",
    "replay",
    "load_sweep_table",
    "open_loop",
    "run_observations",
    "ground_truth_per_row",
    "mean_f_px",
    "LOOKUPS",
]

log = logging.getLogger(__name__)

LOOKUPS = ("nearest", "linear")
#: Columns the linear lookup takes from the nearer frame instead of interpolating.
_FLAG_COLUMNS = ("match_ambiguous", "match_textureless", "match_at_limit")
_KEY_SPAN_DEG = 1.0e4  # separates recordings in the concatenated angle key


@dataclass(frozen=True)
class SweepTable:
    """The observations of one sweep, sorted by angle (arrays ``(m,)``).

    Attributes
    ----------
    recording_id : str
        Name of the recording (its folder name, or ``meta["id"]``).
    theta_deg : ndarray
        Per-camera angles, deg, strictly increasing.
    zncc, zncc_raw, depth_m : ndarray
        Fusion index, raw correlation, depth (m, inf at 0).
    disparity_px : ndarray
        Signed central-window disparity, px (``u_left - u_right``, > 0 = verge); NaN when
        not measured.
    textureless : ndarray of bool
    f_px, baseline_m : float
        Focal length (px) and baseline (m); NaN when unknown.
    ground_truth_deg : tuple of float
        Target per-camera angle(s); empty when unknown.
    split : str
        ``"train"``, ``"test"`` or ``""``.
    scene : str
        Scene name (``meta["scene"]["name"]``).
    experiment : str
        ``meta["scene"]["experiment"]`` (e.g. ``person``, ``objects``, ``infinity``) or ``""``.
    disparity_deg, match_score, match_confidence, match_ambiguous, match_textureless, \
match_at_limit : ndarray
        The calibrated match of :mod:`fuzzytune.observation` per frame (NaN when not
        measured; :func:`fuzzytune.evaluation.sweep.load_tables` fills them from the frames).
    f_left_px, f_right_px : float
        Each camera's focal length, px; ``f_px`` is their mean (a per-camera error ``d`` is a
        residual disparity of ``f_left tan d + f_right tan d = 2 f_px tan d``).
    """

    recording_id: str
    theta_deg: FloatArray
    zncc: FloatArray
    zncc_raw: FloatArray
    depth_m: FloatArray
    disparity_px: FloatArray
    textureless: np.ndarray
    f_px: float = math.nan
    baseline_m: float = math.nan
    ground_truth_deg: tuple[float, ...] = ()
    split: str = ""
    scene: str = field(default="", compare=False)
    experiment: str = field(default="", compare=False)
    disparity_deg: FloatArray | None = None
    match_score: FloatArray | None = None
    match_confidence: FloatArray | None = None
    match_ambiguous: FloatArray | None = None
    match_textureless: FloatArray | None = None
    match_at_limit: FloatArray | None = None
    f_left_px: float = math.nan
    f_right_px: float = math.nan

    def __post_init__(self) -> None:
        th = np.asarray(self.theta_deg, dtype=float)
        for name in MATCH_FIELDS:
            v = getattr(self, name)
            arr = np.full(th.shape, np.nan) if v is None else np.asarray(v, dtype=float)
            object.__setattr__(self, name, arr)
        for name in ("f_left_px", "f_right_px"):
            if math.isnan(getattr(self, name)):
                object.__setattr__(self, name, float(self.f_px))
        where = f"sweep {self.recording_id!r}"
        if th.ndim != 1 or th.size < 2:
            raise DatasetError(f"{where}: needs at least 2 angles, got shape {th.shape}")
        if not np.isfinite(th).all():
            raise DatasetError(f"{where}: theta_deg has NaN/inf at row {_first_bad(th)}")
        if not (np.diff(th) > 0).all():
            raise DatasetError(f"{where}: theta_deg must be strictly increasing after sorting")
        for name in ("zncc", "zncc_raw", "depth_m", "disparity_px", "textureless", *MATCH_FIELDS):
            arr = np.asarray(getattr(self, name))
            if arr.shape != th.shape:
                raise DatasetError(f"{where}: {name} has shape {arr.shape}, expected {th.shape}")
        z = np.asarray(self.zncc, dtype=float)
        if not np.isfinite(z).all():
            raise DatasetError(f"{where}: zncc has NaN/inf at row {_first_bad(z)}")

    @property
    def n(self) -> int:
        return int(self.theta_deg.shape[0])

    @property
    def best_deg(self) -> float:
        """Angle of the highest ZNCC of the sweep, deg."""
        return float(self.theta_deg[int(np.argmax(self.zncc))])

    @property
    def has_disparity(self) -> bool:
        return bool(np.isfinite(self.disparity_px).all())

    @property
    def has_match(self) -> bool:
        """Every frame has the calibrated match (``disparity_deg`` and the confidence)."""
        # never None after __post_init__
        deg, conf = cast(FloatArray, self.disparity_deg), cast(FloatArray, self.match_confidence)
        return bool(np.isfinite(deg).all() and np.isfinite(conf).all())

    @classmethod
    def from_arrays(
        cls,
        theta_deg: Sequence[float] | FloatArray,
        zncc: Sequence[float] | FloatArray,
        *,
        recording_id: str = "sweep",
        zncc_raw: Sequence[float] | FloatArray | None = None,
        depth_m: Sequence[float] | FloatArray | None = None,
        disparity_px: Sequence[float] | FloatArray | None = None,
        textureless: Sequence[bool] | np.ndarray | None = None,
        f_px: float = math.nan,
        baseline_m: float = math.nan,
        ground_truth_deg: Sequence[float] = (),
        split: str = "",
        scene: str = "",
        experiment: str = "",
        f_left_px: float = math.nan,
        f_right_px: float = math.nan,
        **match: Sequence[float] | FloatArray | None,
    ) -> SweepTable:
        """Build a table from arrays (any order; sorted by angle, duplicates refused).

        ``match`` takes the optional match columns by name (``disparity_deg``,
        ``match_confidence``, ... : ``control.base.MATCH_FIELDS``).

        ``depth_m`` (or its NaN entries) defaults to ``b / (2 tan theta)`` when the baseline
        is known, else inf; ``zncc_raw`` (or its NaN entries) to ``2 zncc - 1``.
        """
        unknown = sorted(set(match) - set(MATCH_FIELDS))
        if unknown:
            raise DatasetError(
                f"sweep {recording_id!r}: unknown column(s) {', '.join(unknown)}; "
                f"known match columns: {', '.join(MATCH_FIELDS)}"
            )
        th = np.asarray(theta_deg, dtype=float)
        z = np.asarray(zncc, dtype=float)
        if th.shape != z.shape:
            raise DatasetError(
                f"sweep {recording_id!r}: theta_deg {th.shape} and zncc {z.shape} differ"
            )
        for name, arr in (("theta_deg", th), ("zncc", z)):
            if arr.ndim == 1 and not np.isfinite(arr).all():
                raise DatasetError(
                    f"sweep {recording_id!r}: {name} has NaN/inf at row {_first_bad(arr)}"
                )
        order = np.argsort(th, kind="stable")
        if th.size > 1 and (np.diff(th[order]) == 0).any():
            i = int(order[1:][np.diff(th[order]) == 0][0])
            raise DatasetError(
                f"sweep {recording_id!r}: row {i}: angle {th[i]:g} deg recorded twice"
            )

        def col(values: Any, default: FloatArray) -> FloatArray:
            if values is None:
                return default
            arr = np.asarray(values, dtype=float)
            if arr.shape != th.shape:
                raise DatasetError(
                    f"sweep {recording_id!r}: column has shape {arr.shape}, expected {th.shape}"
                )
            return arr

        if math.isfinite(baseline_m):
            with np.errstate(divide="ignore"):
                default_depth = baseline_m / (2.0 * np.tan(np.radians(th)))
            default_depth = np.where(th <= 0, np.inf, default_depth)
        else:
            default_depth = np.full(th.shape, np.inf)
        depth_col = col(depth_m, default_depth)
        if np.isnan(depth_col).any():
            # not computed online: from the encoders (eq. 2) when the baseline is known
            depth_col = np.where(np.isnan(depth_col), default_depth, depth_col)
        zraw_col = col(zncc_raw, 2.0 * z - 1.0)
        zraw_col = np.where(np.isnan(zraw_col), 2.0 * z - 1.0, zraw_col)
        tex = (
            np.zeros(th.shape, dtype=bool)
            if textureless is None
            else np.asarray(textureless, dtype=bool)
        )
        return cls(
            recording_id=recording_id,
            theta_deg=th[order],
            zncc=z[order],
            zncc_raw=zraw_col[order],
            depth_m=depth_col[order],
            disparity_px=col(disparity_px, np.full(th.shape, np.nan))[order],
            textureless=tex[order] if tex.shape == th.shape else np.zeros(th.shape, bool),
            f_px=float(f_px),
            baseline_m=float(baseline_m),
            ground_truth_deg=tuple(float(g) for g in ground_truth_deg),
            split=str(split or ""),
            scene=scene,
            experiment=experiment,
            f_left_px=float(f_left_px),
            f_right_px=float(f_right_px),
            **{k: col(v, np.full(th.shape, np.nan))[order] for k, v in match.items()},
        )

    @classmethod
    def from_recording(
        cls, rec: Any, *, recording_id: str | None = None, split: str = ""
    ) -> SweepTable:
        """Build the table of a :class:`fuzzytune.recordings.format.Recording` of kind sweep.

        Uses the steps' ``zncc``/``zncc_raw``/``depth_m`` columns and, when present, a
        ``disparity_px`` column. Repeated angles keep their first row. ``split`` is stored as
        given: the split of a recording is the catalog's to say
        (:func:`fuzzytune.recordings.catalog.select`; :func:`fuzzytune.evaluation.sweep.
        load_tables` asks it), never read here.
        """
        meta = dict(getattr(rec, "meta", {}) or {})
        rid = recording_id or str(meta.get("id") or meta.get("name") or _rec_name(rec))
        kind = getattr(rec, "kind", "sweep")
        if kind != "sweep":
            raise DatasetError(f"recording {rid!r}: closed-loop replay needs a sweep, got {kind!r}")
        steps: pd.DataFrame = rec.steps
        missing = [c for c in ("theta_left_deg", "theta_right_deg", "zncc") if c not in steps]
        if missing:
            raise DatasetError(f"recording {rid!r}: steps lack column(s) {', '.join(missing)}")
        theta = 0.5 * (
            steps["theta_left_deg"].to_numpy(float) + steps["theta_right_deg"].to_numpy(float)
        )
        keep = ~pd.Series(theta).duplicated().to_numpy()
        if not keep.all():
            log.info("recording %s: %d repeated angles dropped", rid, int((~keep).sum()))

        def opt(name: str) -> FloatArray | None:
            return steps[name].to_numpy(float)[keep] if name in steps else None

        tex = steps["textureless"].to_numpy(bool)[keep] if "textureless" in steps else None
        zncc = steps["zncc"].to_numpy(float)[keep]
        zncc_raw = opt("zncc_raw")
        if np.isnan(zncc).any():
            # the logger did not compute it online: measure it on the stored frames
            from fuzzytune.observation import observe_recording

            if not getattr(rec, "has_frames", False):
                raise DatasetError(f"{rec.path}: no zncc column and no frames to compute it from")
            cols = observe_recording(rec, match=False)
            zncc, zncc_raw = cols["zncc"][keep], cols["zncc_raw"][keep]
            tex = cols["textureless"][keep]
            log.info("recording %s: ZNCC computed from the frames", rid)
        scene = meta.get("scene") or {}
        f_left, f_right = _focal_lengths(rec)
        return cls.from_arrays(
            theta[keep],
            zncc,
            recording_id=rid,
            zncc_raw=zncc_raw,
            depth_m=opt("depth_m"),
            disparity_px=opt("disparity_px"),
            textureless=tex,
            f_px=mean_f_px(rec),
            f_left_px=f_left,
            f_right_px=f_right,
            baseline_m=_float_or_nan(getattr(rec, "baseline_m", math.nan)),
            ground_truth_deg=tuple(getattr(rec, "ground_truth_deg", ()) or ()),
            split=split,
            scene=str(scene.get("name", "")) if isinstance(scene, dict) else str(scene or ""),
            experiment=str(scene.get("experiment", "")) if isinstance(scene, dict) else "",
            **{k: opt(k) for k in MATCH_FIELDS if k in steps},
        )

    def with_disparity(self, disparity_px: FloatArray) -> SweepTable:
        """A copy with the disparity column filled in (``(m,)``, sorted like ``theta_deg``)."""
        d = np.asarray(disparity_px, dtype=float)
        if d.shape != self.theta_deg.shape:
            raise DatasetError(
                f"sweep {self.recording_id!r}: disparity has shape {d.shape}, "
                f"expected {self.theta_deg.shape}"
            )
        import dataclasses

        return dataclasses.replace(self, disparity_px=d)

    def with_match(self, cols: Any) -> SweepTable:
        """A copy with ``disparity_px`` and the match columns replaced (``name -> (m,)``,
        sorted like ``theta_deg``; e.g. from :func:`fuzzytune.observation.observe_recording`)."""
        import dataclasses

        new: dict[str, Any] = {}  # keyword arguments of dataclasses.replace (FloatArray values)
        for name in ("disparity_px", *MATCH_FIELDS):
            if name in cols:
                d = np.asarray(cols[name], dtype=float)
                if d.shape != self.theta_deg.shape:
                    raise DatasetError(
                        f"sweep {self.recording_id!r}: {name} has shape {d.shape}, "
                        f"expected {self.theta_deg.shape}"
                    )
                new[name] = d
        return dataclasses.replace(self, **new)


def mean_f_px(rec: Any) -> float:
    """Mean of the two cameras' focal lengths of a recording, px (what a residual disparity
    is measured with: a per-camera error ``d`` gives ``f_l tan d + f_r tan d``)."""
    f_left, f_right = _focal_lengths(rec)
    return 0.5 * (f_left + f_right)


def _focal_lengths(rec: Any) -> tuple[float, float]:
    f_left = _float_or_nan(getattr(rec, "f_px", math.nan))
    cam_r = getattr(rec, "camera_right", None)
    f_right = _float_or_nan(getattr(cam_r, "f_px", f_left)) if cam_r is not None else f_left
    return f_left, f_right


def _first_bad(a: FloatArray) -> int:
    return int(np.flatnonzero(~np.isfinite(a))[0])


def _float_or_nan(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _rec_name(rec: Any) -> str:
    path = getattr(rec, "path", None) or getattr(rec, "root", None)
    return Path(path).name if path else "recording"


_TABLE_CACHE: dict[tuple[str, float], SweepTable] = {}


def load_sweep_table(path: str | os.PathLike[str]) -> SweepTable:
    """Read a sweep recording folder into a :class:`SweepTable`, cached per process.

    The cache key is the resolved path and the modification time of the folder's files, so
    an edited recording is read again.
    """
    from fuzzytune.recordings.format import read_recording

    p = Path(path).resolve()
    try:
        stamp = max(f.stat().st_mtime for f in p.iterdir()) if p.is_dir() else p.stat().st_mtime
    except (OSError, ValueError):
        stamp = 0.0
    key = (str(p), stamp)
    if key not in _TABLE_CACHE:
        rec = read_recording(p)
        _TABLE_CACHE[key] = SweepTable.from_recording(rec, recording_id=_recording_id(rec, p))
    return _TABLE_CACHE[key]


def _recording_id(rec: Any, path: Path) -> str:
    meta = dict(getattr(rec, "meta", {}) or {})
    return str(meta.get("id") or path.name)


@dataclass(frozen=True)
class ServoLimits:
    """Servo limits applied to every move.

    Attributes
    ----------
    min_deg : float
        Lowest per-camera angle, deg (0: no divergence past parallel).
    max_deg : float or None
        Highest angle, deg; None = the end of the sweep.
    max_step_deg : float or None
        Largest move per step, deg; None = unlimited.
    on_min : {"clip", "return"}
        A move below ``min_deg`` is clipped to it, or (the paper's experiments, Section IV)
        sends the head back to its start angle. Either way it is counted.
    """

    min_deg: float = 0.0
    max_deg: float | None = None
    max_step_deg: float | None = None
    on_min: str = "clip"

    def __post_init__(self) -> None:
        if self.on_min not in ("clip", "return"):
            raise FuzzytuneError(f"unknown on_min {self.on_min!r}; known: clip, return")
        if not math.isfinite(self.min_deg):
            raise FuzzytuneError(f"servo limit min_deg must be finite, got {self.min_deg!r}")
        if self.max_deg is not None and not math.isfinite(self.max_deg):
            raise FuzzytuneError(f"servo limit max_deg must be finite, got {self.max_deg!r}")
        if self.max_step_deg is not None and not self.max_step_deg > 0:
            raise FuzzytuneError(f"max_step_deg must be > 0, got {self.max_step_deg:g}")


@dataclass(frozen=True)
class ReplayConfig:
    """How episodes run.

    Attributes
    ----------
    max_steps : int
        Step budget (moves, i.e. images processed).
    stop_deg : float
        A move smaller than this (deg) counts as standing still.
    stop_count : int
        Episodes end after this many still moves in a row.
    lookup : {"linear", "nearest"}
        Observation linearly interpolated between the two recorded angles around the current
        one (the default: the measurements, not the 0/1 match flags), or the one at the
        nearest recorded angle. Linear is the default because sweeps are sampled per head in
        pixels of disparity (1.5-5 px a step in the bundled dataset): nearest quantises the
        head's angle to half a step, more than the 1 px that counts as success.
    limits : ServoLimits
    zncc_noise : float
        Standard deviation of Gaussian noise added to the looked-up ZNCC (0 = none).
    """

    max_steps: int = 40
    stop_deg: float = 0.05
    stop_count: int = 2
    lookup: str = "linear"
    limits: ServoLimits = ServoLimits()
    zncc_noise: float = 0.0

    def __post_init__(self) -> None:
        for name in ("max_steps", "stop_count"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise FuzzytuneError(f"replay {name} must be an integer, got {v!r}")
        if self.max_steps < 1 or self.stop_count < 1:
            raise FuzzytuneError(
                f"replay needs max_steps >= 1 and stop_count >= 1, got {self.max_steps} "
                f"and {self.stop_count}"
            )
        if self.lookup not in LOOKUPS:
            raise FuzzytuneError(f"unknown lookup {self.lookup!r}; known: {', '.join(LOOKUPS)}")
        if not self.stop_deg >= 0 or not self.zncc_noise >= 0:
            raise FuzzytuneError("replay needs stop_deg >= 0 and zncc_noise >= 0")


def episode_seed(*parts: object) -> int:
    """A 64-bit seed from any parts, stable across processes and Python versions."""
    text = "\x1f".join(str(p) for p in parts)
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "little")


def _range_deg(table: SweepTable, limits: ServoLimits) -> tuple[float, float]:
    lo = max(limits.min_deg, float(table.theta_deg[0]))
    hi = float(table.theta_deg[-1])
    if limits.max_deg is not None:
        hi = min(hi, limits.max_deg)
    if hi < lo:
        raise DatasetError(
            f"sweep {table.recording_id!r}: no angle in [{lo:g}, {hi:g}] deg is reachable"
        )
    return lo, hi


def start_angles_deg(
    table: SweepTable, starts: int, seed: int = 0, *, limits: ServoLimits = ServoLimits()
) -> FloatArray:
    """``starts`` random symmetric start angles, uniform over the reachable range (deg).

    Start ``i`` depends only on ``(seed, table.recording_id, i)``.
    """
    lo, hi = _range_deg(table, limits)
    u = np.array(
        [
            np.random.default_rng(episode_seed(seed, table.recording_id, i)).random()
            for i in range(starts)
        ]
    )
    return lo + u * (hi - lo)


@dataclass
class ReplayResult:
    """Trajectories of ``n`` episodes (``T = max_steps``; padding is NaN / False).

    Attributes
    ----------
    controller : str
    table_index : ndarray of int, (n,)
        Index into ``tables`` of each episode.
    start_index : ndarray of int, (n,)
    theta_deg : ndarray, (n, T + 1)
        Angle before each move and after the last one.
    zncc : ndarray, (n, T + 1)
        ZNCC observed at each angle (the last column: at the final angle).
    command_deg, applied_deg : ndarray, (n, T)
        Controller's step and the step the servo made.
    clipped, clipped_low : ndarray of bool, (n, T)
        Any limit, and the "no divergence past min_deg" limit.
    steps : ndarray of int, (n,)
        Moves made (images processed).
    stopped : ndarray of bool, (n,)
        True when the episode ended because the head stood still (not the budget).
    compute_s : ndarray, (n,)
        Controller time per step, s (the batch's time shared among its active episodes).
    """

    controller: str
    tables: list[SweepTable]
    table_index: np.ndarray
    start_index: np.ndarray
    theta_deg: FloatArray
    zncc: FloatArray
    command_deg: FloatArray
    applied_deg: FloatArray
    clipped: np.ndarray
    clipped_low: np.ndarray
    steps: np.ndarray
    stopped: np.ndarray
    compute_s: FloatArray

    @property
    def n(self) -> int:
        return int(self.steps.shape[0])

    def final_deg(self) -> FloatArray:
        """Final angle of every episode, deg."""
        return self.theta_deg[np.arange(self.n), self.steps]

    def final_zncc(self) -> FloatArray:
        """ZNCC at the final angle."""
        return self.zncc[np.arange(self.n), self.steps]


class _Lookup:
    """Observation lookup over several sweeps at once (concatenated, keyed by table)."""

    def __init__(self, tables: Sequence[SweepTable], mode: str) -> None:
        self.mode = mode
        lens = np.array([t.n for t in tables])
        self.offsets = np.concatenate([[0], np.cumsum(lens)])
        self.theta = np.concatenate([t.theta_deg for t in tables])
        rec = np.repeat(np.arange(len(tables)), lens)
        self.key = rec * _KEY_SPAN_DEG + self.theta
        self.cols = {
            "zncc": np.concatenate([t.zncc for t in tables]),
            "zncc_raw": np.concatenate([t.zncc_raw for t in tables]),
            "depth_m": np.concatenate([t.depth_m for t in tables]),
            "disparity_px": np.concatenate([t.disparity_px for t in tables]),
            **{k: np.concatenate([getattr(t, k) for t in tables]) for k in MATCH_FIELDS},
        }
        self.textureless = np.concatenate([t.textureless for t in tables])
        self.table_of_frame = rec

    def frames_batch(self) -> ObservationBatch:
        """Every recorded frame of every table as one batch."""
        return ObservationBatch(
            theta_deg=self.theta.copy(),
            zncc=self.cols["zncc"],
            zncc_raw=self.cols["zncc_raw"],
            depth_m=self.cols["depth_m"],
            disparity_px=self.cols["disparity_px"],
            textureless=self.textureless,
            active=np.ones(self.theta.shape[0], dtype=bool),
            **{k: self.cols[k] for k in MATCH_FIELDS},
        )

    def __call__(self, table_index: np.ndarray, theta_deg: FloatArray) -> dict[str, Any]:
        lo = self.offsets[table_index]
        hi = self.offsets[table_index + 1] - 1
        q = table_index * _KEY_SPAN_DEG + theta_deg
        i = np.clip(np.searchsorted(self.key, q), lo + 1, hi)
        left, right = i - 1, i
        t_l, t_r = self.theta[left], self.theta[right]
        if self.mode == "nearest":
            pick = np.where(theta_deg - t_l <= t_r - theta_deg, left, right)
            out = {k: v[pick] for k, v in self.cols.items()}
            out["textureless"] = self.textureless[pick]
            out["_index"] = pick
            return out
        w = np.clip((theta_deg - t_l) / (t_r - t_l), 0.0, 1.0)
        near = np.where(w < 0.5, left, right)
        out = {}
        for k, v in self.cols.items():
            if k in _FLAG_COLUMNS:
                out[k] = v[near]  # flags are not interpolated
                continue
            a, b = v[left], v[right]
            finite = np.isfinite(a) & np.isfinite(b)
            with np.errstate(invalid="ignore"):  # inf - inf (depth at 0) is masked out
                mixed = np.where(finite, a + w * np.where(finite, b - a, 0.0), v[near])
            out[k] = mixed
        out["textureless"] = self.textureless[near]
        return out


def replay(
    controller: BatchController,
    tables: Sequence[SweepTable],
    starts_deg: Sequence[Sequence[float] | FloatArray],
    *,
    config: ReplayConfig = ReplayConfig(),
    seed: int = 0,
    frame_cache: bool = True,
) -> ReplayResult:
    """Closed-loop replay of one controller on many episodes of many sweeps, in lockstep.

    Parameters
    ----------
    controller : BatchController
        Any controller of :mod:`fuzzytune.control` (or one with the same batch protocol).
    tables : sequence of SweepTable
    starts_deg : sequence of array_like
        Start angles per table, deg (e.g. :func:`start_angles_deg`); ``len == len(tables)``.
    config : ReplayConfig
    seed : int
        Only used for ``config.zncc_noise``.
    frame_cache : bool
        When the controller is a function of the frame alone (``frame_cacheable``, e.g. a
        fuzzy controller on ``zncc`` and ``depth``), the lookup is ``"nearest"`` and there is
        no noise, evaluate it once per recorded frame and look its steps up: the same
        numbers, far fewer engine calls. ``compute_s`` is then the time per frame evaluated.

    Returns
    -------
    ReplayResult
        Episodes ordered by table, then start index.
    """
    if len(starts_deg) != len(tables):
        raise FuzzytuneError(
            f"replay: {len(tables)} tables but {len(starts_deg)} lists of start angles"
        )
    tables = list(tables)
    if not tables:
        raise FuzzytuneError("replay: no sweep tables given")
    counts = [len(np.atleast_1d(s)) for s in starts_deg]
    tix = np.repeat(np.arange(len(tables)), counts)
    six = np.concatenate([np.arange(c) for c in counts]).astype(np.int64)
    theta0 = np.concatenate([np.atleast_1d(np.asarray(s, dtype=float)) for s in starts_deg])
    n, T = theta0.shape[0], config.max_steps
    ranges = np.array([_range_deg(t, config.limits) for t in tables]).reshape(-1, 2)
    lo_deg, hi_deg = ranges[tix, 0], ranges[tix, 1]
    outside = ~((theta0 >= lo_deg - 1e-9) & (theta0 <= hi_deg + 1e-9))  # NaN is outside
    if outside.any():
        bad = int(np.flatnonzero(outside)[0])
        raise FuzzytuneError(
            f"replay: start {theta0[bad]:g} deg of sweep {tables[tix[bad]].recording_id!r} is "
            f"outside the reachable range [{lo_deg[bad]:g}, {hi_deg[bad]:g}] deg"
        )
    lookup = _Lookup(tables, config.lookup)
    ctx = EpisodeContext(
        f_px=np.array([t.f_px for t in tables])[tix],
        baseline_m=np.array([t.baseline_m for t in tables])[tix],
        sweep_best_deg=np.array([t.best_deg for t in tables])[tix],
    )
    noise = None
    if config.zncc_noise > 0:
        # drawn up front, one value per episode and image index: episode e's noise at its
        # t-th image is the same whatever else runs in the batch and however long
        noise = np.stack(
            [
                np.random.default_rng(
                    episode_seed(seed, tables[tix[e]].recording_id, six[e], controller.name)
                ).normal(0.0, config.zncc_noise, T + 1)
                for e in range(n)
            ]
        )
    max_step = config.limits.max_step_deg

    theta = np.full((n, T + 1), np.nan)
    zncc = np.full((n, T + 1), np.nan)
    command = np.full((n, T), np.nan)
    applied = np.full((n, T), np.nan)
    clipped = np.zeros((n, T), dtype=bool)
    clipped_low = np.zeros((n, T), dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    still = np.zeros(n, dtype=np.int64)
    stopped = np.zeros(n, dtype=bool)
    compute = np.zeros(n)
    active = np.ones(n, dtype=bool)
    cur = theta0.copy()
    theta[:, 0] = cur

    def observe(at: FloatArray, t: np.ndarray | int) -> dict[str, Any]:
        obs = lookup(tix, at)
        if noise is not None:
            col = noise[np.arange(n), t] if isinstance(t, np.ndarray) else noise[:, t]
            obs["zncc"] = np.clip(obs["zncc"] + col, 0.0, 1.0)
        return obs

    frame_steps = None
    per_frame_s = 0.0
    if (
        frame_cache
        and getattr(controller, "frame_cacheable", False)
        and config.lookup == "nearest"
        and noise is None
    ):
        fr = lookup.table_of_frame
        controller.reset_batch(
            EpisodeContext(
                f_px=np.array([t.f_px for t in tables])[fr],
                baseline_m=np.array([t.baseline_m for t in tables])[fr],
                sweep_best_deg=np.array([t.best_deg for t in tables])[fr],
            )
        )
        t0 = time.perf_counter()
        frame_steps = np.asarray(controller.step_batch(lookup.frames_batch()), dtype=float)
        per_frame_s = (time.perf_counter() - t0) / max(frame_steps.shape[0], 1)
        if not np.isfinite(frame_steps).all():
            raise FuzzytuneError(f"controller {controller.name!r} returned a non-finite step")

    controller.reset_batch(ctx)
    for t in range(T):
        obs = observe(cur, t)
        zncc[active, t] = obs["zncc"][active]
        if frame_steps is not None:
            step = np.where(active, frame_steps[obs["_index"]], 0.0)
            compute[active] += per_frame_s
        else:
            step = _controller_step(controller, obs, cur, active, compute)
        command[active, t] = step[active]
        s = step
        c = np.zeros(n, dtype=bool)
        if max_step is not None:
            c |= np.abs(s) > max_step
            s = np.clip(s, -max_step, max_step)
        target = cur - s
        low = target < lo_deg
        c |= low | (target > hi_deg)
        target = np.clip(target, lo_deg, hi_deg)
        if config.limits.on_min == "return":
            target = np.where(low, theta0, target)
        move = cur - target
        applied[active, t] = move[active]
        clipped[active, t] = c[active]
        clipped_low[active, t] = low[active]
        cur = np.where(active, target, cur)
        theta[active, t + 1] = cur[active]
        steps[active] += 1
        still = np.where(np.abs(move) < config.stop_deg, still + 1, 0)
        done = active & (still >= config.stop_count)
        stopped |= done
        active &= ~done
        if not active.any():
            break
    final = observe(cur, steps)
    zncc[np.arange(n), steps] = final["zncc"]
    compute = np.where(steps > 0, compute / np.maximum(steps, 1), 0.0)
    return ReplayResult(
        controller=controller.name,
        tables=tables,
        table_index=tix,
        start_index=six,
        theta_deg=theta,
        zncc=zncc,
        command_deg=command,
        applied_deg=applied,
        clipped=clipped,
        clipped_low=clipped_low,
        steps=steps,
        stopped=stopped,
        compute_s=compute,
    )


def _controller_step(
    controller: BatchController,
    obs: dict[str, Any],
    cur: FloatArray,
    active: np.ndarray,
    compute: FloatArray,
) -> FloatArray:
    n = cur.shape[0]
    batch = ObservationBatch(
        theta_deg=cur.copy(),
        zncc=obs["zncc"],
        zncc_raw=obs["zncc_raw"],
        depth_m=obs["depth_m"],
        disparity_px=obs["disparity_px"],
        textureless=np.asarray(obs["textureless"], dtype=bool),
        active=active.copy(),
        **{k: obs[k] for k in MATCH_FIELDS},
    )
    t0 = time.perf_counter()
    step = np.asarray(controller.step_batch(batch), dtype=float)
    dt = time.perf_counter() - t0
    if step.shape != (n,):
        raise FuzzytuneError(
            f"controller {controller.name!r} returned shape {step.shape}, expected {(n,)}"
        )
    if not np.isfinite(step[active]).all():
        raise FuzzytuneError(f"controller {controller.name!r} returned a non-finite step")
    compute[active] += dt / max(int(active.sum()), 1)
    return step


def _column(steps: pd.DataFrame, name: str, default: float) -> FloatArray:
    """A float column of a step table, or ``default`` everywhere when it is absent."""
    if name in steps:
        return steps[name].to_numpy(float)
    return np.full(len(steps), default)


def run_observations(
    steps: pd.DataFrame, *, baseline_m: float = math.nan, where: str = "run"
) -> tuple[FloatArray, list[ObservationBatch]]:
    """The logged observations of a run's step table, one single-row batch per step.

    Parameters
    ----------
    steps : DataFrame
        ``theta_left_deg, theta_right_deg, zncc`` and optionally ``zncc_raw, depth_m,
        disparity_px, textureless`` and the match columns (``disparity_deg``,
        ``match_confidence``, ...) the head loop logs.
    baseline_m : float
        Used for the depth (eq. 2) when no ``depth_m`` was logged.
    where : str
        Prefix of error messages.

    Returns
    -------
    theta_deg : ndarray, shape (n,)
        Mean of the two vergence encoders per step.
    batches : list of ObservationBatch
        The observation of each step, in order.

    Raises
    ------
    DatasetError
        A required column is missing, or a row has no zncc or no finite encoder angles.
    """
    missing = [c for c in ("theta_left_deg", "theta_right_deg", "zncc") if c not in steps]
    if missing:
        raise DatasetError(f"{where}: steps lack column(s) {', '.join(missing)}")
    if steps["zncc"].isna().any():
        row = int(np.flatnonzero(steps["zncc"].isna().to_numpy())[0])
        raise DatasetError(f"{where}: row {row} has no zncc (computed online?)")
    n = len(steps)
    theta = 0.5 * (
        steps["theta_left_deg"].to_numpy(float) + steps["theta_right_deg"].to_numpy(float)
    )
    if not np.isfinite(theta).all():
        row = int(np.flatnonzero(~np.isfinite(theta))[0])
        raise DatasetError(f"{where}: row {row} has no finite encoder angles")
    zncc = steps["zncc"].to_numpy(float)
    zraw = _column(steps, "zncc_raw", math.nan)
    depth = _column(steps, "depth_m", math.nan)
    if np.isnan(depth).all() and math.isfinite(baseline_m):
        with np.errstate(divide="ignore"):
            depth = np.where(theta <= 0, np.inf, baseline_m / (2 * np.tan(np.radians(theta))))
    disp = _column(steps, "disparity_px", math.nan)
    match = {k: _column(steps, k, math.nan) for k in MATCH_FIELDS}
    tex = steps["textureless"].to_numpy(bool) if "textureless" in steps else np.zeros(n, bool)
    batches = [
        ObservationBatch(
            theta_deg=theta[i : i + 1],
            zncc=zncc[i : i + 1],
            zncc_raw=zraw[i : i + 1],
            depth_m=depth[i : i + 1],
            disparity_px=disp[i : i + 1],
            textureless=tex[i : i + 1],
            active=np.ones(1, dtype=bool),
            **{k: v[i : i + 1] for k, v in match.items()},
        )
        for i in range(n)
    ]
    return theta, batches


def ground_truth_per_row(
    steps: pd.DataFrame, theta_deg: FloatArray, ground_truth_deg: Sequence[float] = ()
) -> FloatArray:
    """Target angle of each step: ``gt_theta_deg`` if logged, else the nearest of
    ``ground_truth_deg``, else NaN."""
    if "gt_theta_deg" in steps:
        return steps["gt_theta_deg"].to_numpy(float)
    if len(ground_truth_deg):
        g = np.asarray(ground_truth_deg, dtype=float)
        return g[np.argmin(np.abs(theta_deg[:, None] - g[None, :]), axis=1)]
    return np.full(len(theta_deg), np.nan)


def open_loop(
    controller: Any,
    steps: pd.DataFrame | Any,
    *,
    ground_truth_deg: Sequence[float] = (),
    f_px: float = math.nan,
    baseline_m: float = math.nan,
) -> pd.DataFrame:
    """The controller's step at each logged observation of a run, next to what was done.

    Parameters
    ----------
    controller : BatchController
        Fed the logged observations in order (its history is the logged one).
    steps : DataFrame, Recording or path
        A run recording (or its steps): ``theta_left_deg, theta_right_deg, zncc`` and
        optionally ``zncc_raw, depth_m, disparity_px, textureless, command_step_deg,
        applied_step_deg`` and ``gt_theta_deg``.
    ground_truth_deg : sequence of float
        Target angle(s) when no ``gt_theta_deg`` column is given (default for a recording:
        its metadata's ground truth).
    f_px, baseline_m : float
        For controllers that need them (disparity); default for a recording: its geometry.

    Returns
    -------
    DataFrame
        One row per logged step: ``step, theta_deg, zncc, controller_step_deg,
        logged_step_deg`` (the logged command), ``applied_step_deg`` (what the servo did;
        NaN when not logged), ``ideal_step_deg`` (``theta - nearest ground truth``: the step that
        lands on it), ``same_direction`` (controller and ideal step agree in sign; NaN when no
        ground truth) and ``controller_error_deg`` (controller minus ideal).
    """
    if not isinstance(steps, pd.DataFrame):
        rec = steps
        if isinstance(rec, str | os.PathLike):
            from fuzzytune.recordings.format import read_recording

            rec = read_recording(rec)
        steps = rec.steps
        ground_truth_deg = ground_truth_deg or tuple(rec.ground_truth_deg)
        f_px = f_px if math.isfinite(f_px) else mean_f_px(rec)
        baseline_m = baseline_m if math.isfinite(baseline_m) else float(rec.baseline_m)
    theta, batches = run_observations(steps, baseline_m=baseline_m, where="open loop")
    n = len(steps)
    controller.reset_batch(EpisodeContext.single(f_px=f_px, baseline_m=baseline_m))
    out = np.empty(n)
    for i, b in enumerate(batches):
        out[i] = float(np.asarray(controller.step_batch(b))[0])
    zncc = steps["zncc"].to_numpy(float)
    logged = _column(steps, "command_step_deg", math.nan)
    gt = ground_truth_per_row(steps, theta, ground_truth_deg)
    ideal = theta - gt
    same = np.where(np.isnan(ideal), np.nan, (np.sign(out) == np.sign(ideal)).astype(float))
    return pd.DataFrame(
        {
            "step": steps["step"].to_numpy() if "step" in steps else np.arange(n),
            "theta_deg": theta,
            "zncc": zncc,
            "controller_step_deg": out,
            "logged_step_deg": logged,
            "applied_step_deg": _column(steps, "applied_step_deg", math.nan),
            "ideal_step_deg": ideal,
            "same_direction": same,
            "controller_error_deg": out - ideal,
        }
    )
