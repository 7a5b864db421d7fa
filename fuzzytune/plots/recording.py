"""Figures of one recording: ZNCC versus vergence angle with the ground truth marked."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune.errors import DatasetError
from fuzzytune.recordings.format import Recording

__all__ = ["plot_recording", "save_recording_plot"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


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
        Needs a ``zncc`` column with at least one value.

    Returns
    -------
    matplotlib.figure.Figure
    """
    zncc = rec.steps["zncc"].to_numpy(dtype=np.float64)
    ok = np.isfinite(zncc)
    if not ok.any():
        raise DatasetError(
            f"{rec.path}: column zncc has no values to plot (computed offline? recompute it first)"
        )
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
    try:
        fig.savefig(out, dpi=dpi)
    except (OSError, ValueError) as err:
        raise DatasetError(f"{out}: cannot write the figure ({err})") from None
    finally:
        plt.close(fig)
    return out
