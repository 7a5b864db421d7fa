"""Figures of a method sweep: the 4 x 5 method heatmap and Fig. 6-style per-scene curves.

Both take the tidy episode table of :func:`fuzzytune.evaluation.sweep.sweep` (plots sit below
evaluation in the layers, so they take plain tables and arrays, not evaluation objects).
matplotlib is imported lazily with the Agg backend.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fuzzytune.errors import FuzzytuneError
from fuzzytune.plots._save import save_figure_file
from fuzzytune.rulebase.model import AGGREGATION_METHODS, MAMDANI_DEFUZZIFICATION

__all__ = ["plot_method_heatmap", "plot_scene_curves", "save_sweep_plots"]

# one sweep curve: angles (deg) and ZNCC, sequences or arrays
_Curve = tuple[Sequence[float] | np.ndarray, Sequence[float] | np.ndarray]


def _plt() -> Any:
    import sys

    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:  # keep a notebook's backend
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(fuzzy: pd.DataFrame, value: str, how: str) -> np.ndarray:
    grid = np.full((len(AGGREGATION_METHODS), len(MAMDANI_DEFUZZIFICATION)), np.nan)
    for (a, d), g in fuzzy.groupby(["aggregation", "defuzzification"]):
        if a in AGGREGATION_METHODS and d in MAMDANI_DEFUZZIFICATION:
            col = g[value].dropna()
            if len(col):
                v = col.median() if how == "median" else col.mean()
                grid[AGGREGATION_METHODS.index(a), MAMDANI_DEFUZZIFICATION.index(d)] = v
    return grid


def _percent_formatter() -> Any:
    from matplotlib.ticker import PercentFormatter

    return PercentFormatter(xmax=1.0, decimals=0)


def plot_method_heatmap(df: pd.DataFrame, *, title: str = "") -> Any:
    """Heatmaps over aggregation (rows) x defuzzification (columns) of the fuzzy episodes.

    Left: median iterations to 1 px (of the episodes that got there); right: success rate.

    Parameters
    ----------
    df : DataFrame
        Episode table with ``controller, aggregation, defuzzification, iters_1px, success``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    need = {"controller", "aggregation", "defuzzification", "iters_1px", "success"}
    if not need <= set(df.columns):
        raise FuzzytuneError(f"heatmap: the table lacks {', '.join(sorted(need - set(df)))}")
    fuzzy = df[df["controller"] == "fuzzy"]
    if fuzzy.empty:
        raise FuzzytuneError("heatmap: the table has no fuzzy-controller episodes")
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    panels = (
        ("iters_1px", "median", "median iterations to 1 px (successes)", "viridis_r", "{:.1f}"),
        ("success", "mean", "success rate (1 px), 0-100 %", "viridis", "{:.0%}"),
    )
    for ax, (col, how, label, cmap, fmt) in zip(axes, panels):
        grid = _grid(fuzzy, col, how)
        finite = grid[np.isfinite(grid)]
        # honest scales: success always 0..100 %, iterations from 0
        vmin, vmax = (0.0, 1.0) if col == "success" else (0.0, max([1.0, *finite.tolist()]))
        im = ax.imshow(grid, cmap=cmap, aspect="auto", vmin=vmin, vmax=vmax)
        ax.set_xticks(range(len(MAMDANI_DEFUZZIFICATION)), MAMDANI_DEFUZZIFICATION)
        ax.set_yticks(range(len(AGGREGATION_METHODS)), AGGREGATION_METHODS)
        ax.set_xlabel("defuzzification")
        ax.set_ylabel("aggregation")
        ax.set_title(label)
        mid = 0.5 * (vmin + vmax)
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                v = grid[i, j]
                text = "n/a" if math.isnan(v) else fmt.format(v)
                dark = not math.isnan(v) and ((v < mid) == (cmap == "viridis"))
                ax.text(j, i, text, ha="center", va="center", color="w" if dark else "k")
        bar = fig.colorbar(im, ax=ax, shrink=0.85)
        if col == "success":
            bar.formatter = _percent_formatter()
            bar.update_ticks()
    if title:
        fig.suptitle(title)
    return fig


def plot_scene_curves(
    df: pd.DataFrame,
    curves: Mapping[str, _Curve],
    *,
    fuzzy: tuple[str, str] = ("sum", "centroid"),
    baseline: str = "hillclimb",
    ground_truth_deg: Mapping[str, Sequence[float]] | None = None,
    recordings: Sequence[str] | None = None,
    columns: int = 3,
    labels: Mapping[str, str] | None = None,
) -> Any:
    """Vergence angle against ZNCC per scene, like the paper's Fig. 6.

    ``labels`` renames the legend's controllers (keys ``"fuzzy"`` and ``"baseline"``), so
    that the figure uses the caller's names for them.

    Per recording: the sweep's ZNCC curve (thin line), the start values (small grey dots),
    the fuzzy controller's final values (bold markers) and the baseline's final values
    (hollow markers, dashed outline), with the ground truth as vertical lines. The x axis
    is the vergence angle ``2 theta`` (deg, paper eq. 3).

    Parameters
    ----------
    df : DataFrame
        Episode table (``controller, aggregation, defuzzification, recording, start_deg,
        zncc_start, final_deg, zncc_final``).
    curves : mapping
        Recording -> ``(theta_deg, zncc)`` of its sweep.
    fuzzy : (aggregation, defuzzification)
        Which fuzzy combination to show.
    baseline : str
        Baseline controller to show (``""`` for none).
    ground_truth_deg : mapping, optional
        Recording -> ground-truth per-camera angles.
    recordings : sequence of str, optional
        Which recordings (default: all in ``curves`` that appear in ``df``).
    columns : int
        Panels per row.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = list(recordings or [r for r in curves if r in set(df["recording"])])
    if not names:
        raise FuzzytuneError("scene curves: no recording of the table has a sweep curve")
    plt = _plt()
    cols = max(1, min(columns, len(names)))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False, constrained_layout=True
    )
    fz = df[
        (df["controller"] == "fuzzy")
        & (df["aggregation"] == fuzzy[0])
        & (df["defuzzification"] == fuzzy[1])
    ]
    bl = df[df["controller"] == baseline] if baseline else df.iloc[0:0]
    for k, name in enumerate(names):
        ax = axes[k // cols][k % cols]
        theta, zncc = (np.asarray(v, dtype=float) for v in curves[name])
        ax.plot(2 * theta, zncc, lw=0.8, color="0.35", label="sweep")
        f = fz[fz["recording"] == name]
        b = bl[bl["recording"] == name]
        starts = f if len(f) else b
        if len(starts):
            ax.scatter(2 * starts["start_deg"], starts["zncc_start"], s=8, c="0.6", label="start")
        if len(f):
            ax.scatter(
                2 * f["final_deg"],
                f["zncc_final"],
                s=36,
                c="tab:blue",
                edgecolors="k",
                linewidths=1.2,
                label=(labels or {}).get("fuzzy", f"fuzzy {fuzzy[0]}/{fuzzy[1]}"),
                zorder=3,
            )
        if len(b):
            ax.scatter(
                2 * b["final_deg"],
                b["zncc_final"],
                s=30,
                facecolors="none",
                edgecolors="tab:red",
                linestyles="--",
                label=(labels or {}).get("baseline", baseline),
                zorder=4,
            )
        for g in (ground_truth_deg or {}).get(name, ()):
            ax.axvline(2 * g, color="tab:green", lw=0.8, ls=":")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("vergence angle 2θ (deg)")
        ax.set_ylabel("ZNCC")
    for k in range(len(names), rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8)
    return fig


def save_sweep_plots(
    df: pd.DataFrame,
    curves: Mapping[str, _Curve],
    out_dir: str | os.PathLike[str],
    *,
    ground_truth_deg: Mapping[str, Sequence[float]] | None = None,
    fuzzy: tuple[str, str] = ("sum", "centroid"),
    baseline: str = "hillclimb",
    labels: Mapping[str, str] | None = None,
) -> list[Path]:
    """Write ``heatmap.png`` (when there are fuzzy episodes) and ``scenes.png``; return paths.

    ``labels`` as in :func:`plot_scene_curves` (the ``"fuzzy"`` one is dropped when the
    ``fuzzy`` pair is not in the table and another pair is drawn instead)."""
    labels = dict(labels or {})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    written = []
    if (df["controller"] == "fuzzy").any():
        fig = plot_method_heatmap(df)
        path = out / "heatmap.png"
        try:
            save_figure_file(fig, path, dpi=110)
        finally:
            plt.close(fig)
        written.append(path)
        have = df[df["controller"] == "fuzzy"][["aggregation", "defuzzification"]]
        if not ((have["aggregation"] == fuzzy[0]) & (have["defuzzification"] == fuzzy[1])).any():
            fuzzy = tuple(have.iloc[0])
            labels.pop("fuzzy", None)
    fig = plot_scene_curves(
        df,
        curves,
        fuzzy=fuzzy,
        baseline=baseline,
        ground_truth_deg=ground_truth_deg,
        labels=labels,
    )
    path = out / "scenes.png"
    try:
        save_figure_file(fig, path, dpi=110)
    finally:
        plt.close(fig)
    written.append(path)
    return written
