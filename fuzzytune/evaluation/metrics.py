"""Episode metrics of a closed-loop replay, and their summaries.

Angle errors become residual disparity: both cameras rotate, so an error of ``dtheta`` per
camera leaves ``2 f tan(dtheta)`` px of disparity. With several ground-truth angles (a depth
edge) the nearest one counts, at every step.

Per episode (``T`` = moves made, angles ``theta_0 .. theta_T``):

==================  ===========================================================================
metric              definition
==================  ===========================================================================
steps               moves made (= images processed by the controller)
iters_1px           smallest ``t`` such that ``theta_t .. theta_T`` are all within 1 px of a
                    ground truth (0: started there; NaN: does not end there)
iters_2px           the same within 2 px
final_error_deg     ``theta_T - g`` with ``g`` the ground truth nearest to ``theta_T``, deg
final_error_px      ``2 f tan(|final_error_deg|)``, px
success             ``final_error_px <= 1``
false_fixation      not a success, and ``theta_T`` sits on a local maximum of the sweep's ZNCC
                    curve (within one sample) that is more than 1 px from every ground truth
zncc_start/final    ZNCC at ``theta_0`` / ``theta_T``; ``zncc_max`` the sweep's maximum;
                    ``zncc_ratio = zncc_final / zncc_max``
overshoots          sign changes of ``theta_t - g`` counting only angles more than 1 px away
reversals           sign changes of the moves, counting moves of at least ``stop_deg``
travel_deg          sum of ``|move|``, deg
clip_events         moves changed by a servo limit; ``clip_low_events``: at the 0 deg limit
compute_s_per_step  controller time per step, s (varies run to run; not part of comparisons)
==================  ===========================================================================

Without ground truth the ground-truth metrics are NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from fuzzytune._typing import FloatArray

__all__ = [
    "residual_px",
    "nearest_truth_deg",
    "iterations_within",
    "count_sign_changes",
    "local_maxima",
    "trajectory_metrics",
    "trajectory_metric_arrays",
    "summarize_metrics",
    "TIMING_COLUMNS",
]

TIMING_COLUMNS = ("compute_s_per_step",)


def nearest_truth_deg(theta_deg: FloatArray, ground_truth_deg: Sequence[float]) -> FloatArray:
    """The ground-truth angle nearest to each angle (same shape; NaN without ground truth)."""
    th = np.asarray(theta_deg, dtype=float)
    if len(ground_truth_deg) == 0:
        return np.full(th.shape, np.nan)
    g = np.asarray(ground_truth_deg, dtype=float)
    idx = np.argmin(np.abs(th[..., None] - g), axis=-1)
    return np.where(np.isnan(th), np.nan, g[idx])


def residual_px(
    theta_deg: FloatArray, ground_truth_deg: Sequence[float], f_px: float
) -> FloatArray:
    """Residual disparity ``2 f tan(|theta - g|)`` to the nearest ground truth, px.

    Parameters
    ----------
    theta_deg : array_like
        Per-camera angles, deg, any shape (NaN passes through).
    ground_truth_deg : sequence of float
        Target angle(s), deg.
    f_px : float
        Focal length, px.
    """
    th = np.asarray(theta_deg, dtype=float)
    g = nearest_truth_deg(th, ground_truth_deg)
    return 2.0 * f_px * np.tan(np.radians(np.abs(th - g)))


def iterations_within(err: FloatArray, steps: np.ndarray, tol: float) -> FloatArray:
    """First index from which ``err[:, t..steps]`` stays ``<= tol`` (NaN if the end is out).

    Parameters
    ----------
    err : ndarray, (n, T + 1)
        Error per angle (NaN padding after ``steps``).
    steps : ndarray of int, (n,)
        Index of each episode's final angle.
    tol : float
    """
    err = np.asarray(err, dtype=float)
    n, width = err.shape
    idx = np.arange(width)[None, :]
    valid = idx <= steps[:, None]
    bad = valid & ~(err <= tol)
    any_bad = bad.any(axis=1)
    last_bad = np.where(any_bad, width - 1 - np.argmax(bad[:, ::-1], axis=1), -1)
    out = (last_bad + 1).astype(float)
    out[last_bad == steps] = np.nan
    out[np.isnan(err[np.arange(n), steps])] = np.nan
    return out


def count_sign_changes(values: FloatArray, mask: np.ndarray) -> np.ndarray:
    """Per row, how often the sign of ``values`` flips among the entries where ``mask``.

    Parameters
    ----------
    values : ndarray, (n, w)
    mask : ndarray of bool, (n, w)
        Entries that count (others are skipped, not treated as zero).
    """
    s = np.where(mask, np.sign(np.nan_to_num(values)), 0.0)
    n, w = s.shape
    if w < 2:
        return np.zeros(n, dtype=np.int64)
    idx = np.where(s != 0, np.arange(w)[None, :], -1)
    last = np.maximum.accumulate(idx, axis=1)  # index of the last counted entry <= t
    prev = np.concatenate([np.full((n, 1), -1), last[:, :-1]], axis=1)
    prev_sign = np.where(prev >= 0, np.take_along_axis(s, np.maximum(prev, 0), axis=1), 0.0)
    flips = (s != 0) & (prev_sign != 0) & (s != prev_sign)
    return flips.sum(axis=1).astype(np.int64)


def local_maxima(zncc: FloatArray) -> np.ndarray:
    """Indices of the local maxima of a sampled curve (plateaus count once, at their start).

    A sample is a local maximum when it is ``>=`` both neighbours and ``>`` at least one
    of them; the ends count when they are above their one neighbour.
    """
    z = np.asarray(zncc, dtype=float)
    if z.size < 2:
        return np.arange(z.size)
    left = np.concatenate([[-np.inf], z[:-1]])
    right = np.concatenate([z[1:], [-np.inf]])
    peak = (z >= left) & (z >= right) & ((z > left) | (z > right))
    # a plateau's first sample has z > left; later plateau samples equal their left neighbour
    peak &= ~((z == left) & (z >= right))
    return np.flatnonzero(peak)


def trajectory_metrics(*args: Any, **kwargs: Any) -> pd.DataFrame:
    """Metrics of ``n`` episodes on one sweep, one row per episode.

    Same parameters as :func:`trajectory_metric_arrays`, whose columns it tabulates.
    """
    return pd.DataFrame(trajectory_metric_arrays(*args, **kwargs))


def trajectory_metric_arrays(
    theta_deg: FloatArray,
    steps: np.ndarray,
    applied_deg: FloatArray,
    clipped: np.ndarray,
    clipped_low: np.ndarray,
    zncc_path: FloatArray,
    *,
    ground_truth_deg: Sequence[float],
    f_px: float,
    sweep_theta_deg: FloatArray,
    sweep_zncc: FloatArray,
    stop_deg: float = 0.05,
) -> dict[str, np.ndarray]:
    """Metrics of ``n`` episodes on one sweep (module docstring): column name -> ``(n,)``.

    Parameters
    ----------
    theta_deg : ndarray, (n, T + 1)
        Angles, deg; entries after ``steps`` are ignored.
    steps : ndarray of int, (n,)
        Moves made.
    applied_deg : ndarray, (n, T)
        Moves, deg (minus = verge).
    clipped, clipped_low : ndarray of bool, (n, T)
    zncc_path : ndarray, (n, T + 1)
        ZNCC seen at each angle.
    ground_truth_deg : sequence of float
    f_px : float
    sweep_theta_deg, sweep_zncc : ndarray, (m,)
        The sweep's curve, sorted by angle.
    stop_deg : float
        Moves smaller than this do not count as reversals.
    """
    theta = np.asarray(theta_deg, dtype=float)
    steps = np.asarray(steps, dtype=np.int64)
    n, width = theta.shape
    rows = np.arange(n)
    idx = np.arange(width)[None, :]
    valid = idx <= steps[:, None]
    final = theta[rows, steps]
    has_gt = len(ground_truth_deg) > 0 and math.isfinite(f_px)
    m_valid = np.arange(applied_deg.shape[1])[None, :] < steps[:, None]
    moves = np.where(m_valid, applied_deg, 0.0)
    out: dict[str, FloatArray | np.ndarray] = {
        "start_deg": theta[:, 0],
        "final_deg": final,
        "steps": steps,
    }
    sw_th = np.asarray(sweep_theta_deg, dtype=float)
    sw_z = np.asarray(sweep_zncc, dtype=float)
    if has_gt:
        err_px = np.where(valid, residual_px(theta, ground_truth_deg, f_px), np.nan)
        g_final = nearest_truth_deg(final, ground_truth_deg)
        final_err = final - g_final
        final_px = 2.0 * f_px * np.tan(np.radians(np.abs(final_err)))
        success = final_px <= 1.0
        one_px_deg = math.degrees(math.atan(1.0 / (2.0 * f_px)))
        signed = np.where(valid, theta - g_final[:, None], np.nan)
        overs = count_sign_changes(signed, valid & (np.abs(signed) > one_px_deg))
        peaks = local_maxima(sw_z)
        j = np.clip(np.searchsorted(sw_th, final), 1, sw_th.size - 1)
        j = np.where(final - sw_th[j - 1] <= sw_th[j] - final, j - 1, j)
        if peaks.size:
            near_peak = np.abs(peaks[None, :] - j[:, None]) <= 1
            peak_px = residual_px(sw_th[peaks], ground_truth_deg, f_px)
            wrong_peak = (near_peak & (peak_px > 1.0)[None, :]).any(axis=1)
        else:
            wrong_peak = np.zeros(n, dtype=bool)
        out.update(
            gt_deg=g_final,
            iters_1px=iterations_within(err_px, steps, 1.0),
            iters_2px=iterations_within(err_px, steps, 2.0),
            final_error_deg=final_err,
            final_error_px=final_px,
            success=success.astype(float),
            false_fixation=(~success & wrong_peak).astype(float),
            overshoots=overs.astype(float),
        )
    else:
        nan = np.full(n, np.nan)
        out.update(
            gt_deg=nan,
            iters_1px=nan,
            iters_2px=nan,
            final_error_deg=nan,
            final_error_px=nan,
            success=nan,
            false_fixation=nan,
            overshoots=nan,
        )
    zmax = float(np.max(sw_z))
    z_final = zncc_path[rows, steps]
    out.update(
        zncc_start=zncc_path[:, 0],
        zncc_final=z_final,
        zncc_max=np.full(n, zmax),
        zncc_ratio=z_final / zmax if zmax > 0 else np.full(n, np.nan),
        reversals=count_sign_changes(moves, m_valid & (np.abs(moves) >= stop_deg)),
        travel_deg=np.abs(moves).sum(axis=1),
        clip_events=(clipped & m_valid).sum(axis=1),
        clip_low_events=(clipped_low & m_valid).sum(axis=1),
    )
    return {k: np.asarray(v) for k, v in out.items()}


def _p95(s: pd.Series) -> float:
    s = s.dropna()
    return float(np.percentile(s, 95)) if len(s) else math.nan


def summarize_metrics(df: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """Summaries per group: medians, p95, rates (one row per group).

    Iteration statistics are over the episodes that reached the tolerance (``iters_*`` not
    NaN); ``success_rate`` says how many those are.
    """
    g = df.groupby(list(by), dropna=False, sort=False)
    out = pd.DataFrame(
        {
            "episodes": g.size(),
            "success_rate": g["success"].mean(),
            "iters_1px_median": g["iters_1px"].median(),
            "iters_1px_p95": g["iters_1px"].agg(_p95),
            "iters_2px_median": g["iters_2px"].median(),
            "iters_2px_p95": g["iters_2px"].agg(_p95),
            "steps_median": g["steps"].median(),
            "final_error_px_median": g["final_error_px"].median(),
            "final_error_px_p95": g["final_error_px"].agg(_p95),
            "false_fixation_rate": g["false_fixation"].mean(),
            "zncc_ratio_median": g["zncc_ratio"].median(),
            "overshoots_mean": g["overshoots"].mean(),
            "reversals_mean": g["reversals"].mean(),
            "travel_deg_median": g["travel_deg"].median(),
            "clip_events_mean": g["clip_events"].mean(),
        }
    )
    if "compute_s_per_step" in df:
        out["compute_us_per_step"] = g["compute_s_per_step"].mean() * 1e6
    return out.reset_index()
