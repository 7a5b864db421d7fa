"""Figures of one recording: ZNCC versus vergence angle with the ground truth marked."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune.errors import DatasetError, VisionError
from fuzzytune.plots._save import save_figure_file
from fuzzytune.recordings.format import Recording
from fuzzytune.vision.zncc import central_window
from fuzzytune.vision.zncc import zncc as zncc_of

__all__ = ["plot_recording", "recording_zncc", "save_recording_plot"]

#: Window size used when the metadata does not give ``zncc.window_px``.
DEFAULT_WINDOW_PX = 32


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def recording_zncc(rec: Recording) -> np.ndarray:
    """The ZNCC fusion index per row: the logged ``zncc`` column, else computed from frames.

    A logger need not compute ZNCC online (docs/recording-format.md). When the ``zncc``
    column is empty everywhere, the index is computed here from the stored frames: the
    central windows centred on each camera's principal point
    (:func:`fuzzytune.vision.zncc.zncc`), of size ``meta["zncc"]["window_px"]``; without it,
    the stored left window's size when the left frames are a ``window``, else 32 px.

    Returns
    -------
    ndarray, shape (n,)
        Fusion index in [0, 1]; NaN where the logged column is empty for that row.

    Raises
    ------
    DatasetError
        No logged value and no frames holding both central windows.
    """
    if len(rec) == 0:
        raise DatasetError(f"{rec.path}: the recording has no steps (only a header line)")
    logged = rec.steps["zncc"].to_numpy(dtype=np.float64)
    if np.isfinite(logged).any():
        return logged
    if not rec.has_frames:
        raise DatasetError(
            f"{rec.path}: column zncc has no values and there are no frames to compute it from"
        )
    window = (rec.meta.get("zncc") or {}).get("window_px")
    if window is None:
        g = rec.frame_geometry("left")
        window = min(g.width_px, g.height_px) if g.content == "window" else DEFAULT_WINDOW_PX
    if isinstance(window, bool) or not isinstance(window, int) or window < 2:
        raise DatasetError(
            f"{rec.path}: recording.json: zncc.window_px: expected an integer >= 2, got {window!r}"
        )
    cams = (rec.camera_left, rec.camera_right)
    try:
        masks = [
            central_window(rec.valid_mask(side), c.cx_px, c.cy_px, window)
            for side, c in zip(("left", "right"), cams)
        ]
    except VisionError as err:
        raise DatasetError(f"{rec.path}: cannot cut the central windows: {err}") from None
    if not all(m.all() for m in masks):
        raise DatasetError(
            f"{rec.path}: column zncc has no values and the stored frames do not hold both "
            f"{window}x{window} px central windows"
        )
    out = np.empty(len(rec))
    for i in range(len(rec)):
        left, right = rec.frame(i, full=True)
        if left is None or right is None:
            out[i] = np.nan
            continue
        out[i] = zncc_of(
            central_window(left, cams[0].cx_px, cams[0].cy_px, window),
            central_window(right, cams[1].cx_px, cams[1].cy_px, window),
        ).index
    return out


def plot_recording(rec: Recording) -> Any:
    """Draw the recording's ZNCC fusion index against the per-camera angle.

    A sweep gives one panel: ``zncc`` (and ``(1 + r) / 2`` is what it is, see
    docs/conventions.md) versus ``theta_deg`` (mean of the two encoders), with every
    ground-truth angle as a vertical dashed line. A run gives two panels: the same axes with
    the trajectory drawn in time order (start and end marked), and ``theta_deg`` versus time
    with the ground truth as horizontal lines.

    Parameters
    ----------
    rec : Recording
        Needs a ``zncc`` column with at least one value, or frames holding both central
        windows (then the index is computed, :func:`recording_zncc`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    zncc = recording_zncc(rec)
    ok = np.isfinite(zncc)
    if not ok.any():
        raise DatasetError(f"{rec.path}: no ZNCC value to plot (no frame pair in any row)")
    theta = rec.theta_deg()
    plt = _pyplot()
    name = rec.scene.get("name", rec.path.name)
    if rec.kind == "sweep":
        fig, ax = plt.subplots(figsize=(7, 4))
        axes = [ax]
        ax.plot(theta[ok], zncc[ok], "-", lw=1.2, color="C0", label="zncc")
    else:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        ax = axes[0]
        ax.plot(theta[ok], zncc[ok], "-o", ms=3, lw=0.8, color="C0", label="trajectory")
        idx = np.flatnonzero(ok)
        ax.plot(theta[idx[0]], zncc[idx[0]], "s", color="C2", ms=7, label="start")
        ax.plot(theta[idx[-1]], zncc[idx[-1]], "*", color="C3", ms=10, label="end")
        t = rec.steps["time_s"].to_numpy()
        axes[1].plot(t, theta, "-o", ms=3, lw=0.8, color="C0", label="theta")
        for k, g in enumerate(rec.ground_truth_deg):
            axes[1].axhline(g, ls="--", color="C3", lw=1, label="ground truth" if k == 0 else None)
        axes[1].set_xlabel("time [s]")
        axes[1].set_ylabel("per-camera angle theta [deg]")
        axes[1].grid(alpha=0.3)
        axes[1].legend(loc="best", fontsize=8)
    i_best = int(np.nanargmax(zncc))
    ax.plot(theta[i_best], zncc[i_best], "v", color="C1", ms=7, label="max zncc")
    for k, g in enumerate(rec.ground_truth_deg):
        ax.axvline(g, ls="--", color="C3", lw=1, label="ground truth" if k == 0 else None)
    ax.set_xlabel("per-camera angle theta [deg] (positive = inward)")
    ax.set_ylabel("zncc = (1 + r) / 2")
    ax.set_ylim(min(0.0, float(np.nanmin(zncc))), 1.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{name} ({rec.kind}, {len(rec)} steps)")
    fig.tight_layout()
    return fig


def save_recording_plot(rec: Recording, out: str | os.PathLike[str], *, dpi: int = 100) -> Path:
    """Draw :func:`plot_recording` and write it to ``out`` (format from the suffix)."""
    out = Path(out)
    fig = plot_recording(rec)
    plt = _pyplot()
    try:  # atomic: the old image or a complete new one; errors name ``out``
        save_figure_file(fig, out, dpi=dpi, what="--out", error=DatasetError)
    finally:
        plt.close(fig)
    return out
