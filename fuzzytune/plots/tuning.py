"""Figures of a tuning run: MFs before/after overlaid, optimiser convergence, metric bars.

Matplotlib is imported inside the functions with the Agg backend; every function returns a
:class:`matplotlib.figure.Figure` (the caller saves and closes it). The control surfaces
before/after come from :func:`fuzzytune.plots.rulebase.plot_surface`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fuzzytune.plots._save import save_figure_file
from fuzzytune.plots.rulebase import draw_term
from fuzzytune.rulebase.model import RuleBase

__all__ = ["plot_mf_comparison", "plot_convergence", "plot_metric_bars", "save_figure"]


def _mpl() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Any, *, dpi: int = 110) -> None:
    """Save a figure as PNG and close it (frees its memory)."""
    plt = _mpl()
    try:  # atomic; no clipped edge labels or legends
        save_figure_file(fig, path, dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)


def plot_mf_comparison(
    before: RuleBase, after: RuleBase, *, points: int = 401, title: str = ""
) -> Any:
    """Every variable's terms, untuned dashed and tuned solid, one panel per variable.

    Parameters
    ----------
    before, after : RuleBase
        Rule bases of the same structure (same variables and terms).
    points : int
        Samples per universe.
    """
    plt = _mpl()
    variables = list(zip(before.inputs + before.outputs, after.inputs + after.outputs))
    fig, axes = plt.subplots(
        len(variables), 1, figsize=(8.0, 2.2 * len(variables)), squeeze=False, layout="constrained"
    )
    for ax, (vb, va) in zip(axes[:, 0], variables):
        lo, hi = (float(r) for r in vb.range)
        x = np.linspace(lo, hi, points)
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for k, (tb, ta) in enumerate(zip(vb.terms, va.terms)):
            c = colors[k % len(colors)]
            # every kind as what it is (pwl polylines, stems, Sugeno z ranges): draw_term
            draw_term(
                ax, tb, vb, x, inputs=before.inputs, slot=k, ls="--", color=c, lw=1.0, alpha=0.7
            )
            draw_term(ax, ta, va, x, inputs=after.inputs, slot=k, color=c, lw=1.6, label=ta.name)
        unit = f" [{vb.unit}]" if vb.unit and vb.unit != "1" else ""
        ax.set_xlabel(f"{vb.name}{unit}")
        ax.set_ylabel("membership")
        ax.set_ylim(-0.03, 1.05)
        ax.set_xlim(lo, hi)
        # beside the panel, never over the curves
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    fig.suptitle(title or f"{before.name}: MFs before (dashed) and after tuning (solid)")
    return fig


def plot_convergence(
    history: Sequence[Mapping[str, float]], *, fun_initial: float | None = None
) -> Any:
    """Best and population-mean objective per generation (and the untuned value).

    Parameters
    ----------
    history : sequence of mapping
        ``TuneResult.history`` entries with ``nit``, ``best``, ``mean``.
    fun_initial : float, optional
        The untuned rule base's objective (a horizontal line).
    """
    plt = _mpl()
    fig, ax = plt.subplots(figsize=(7.5, 3.6), layout="constrained")
    if history:
        nit = [h["nit"] for h in history]
        ax.plot(nit, [h["best"] for h in history], "-o", ms=3, label="best")
        mean = [h["mean"] for h in history]
        finite = [m if np.isfinite(m) and m < 1e5 else np.nan for m in mean]
        ax.plot(nit, finite, "-", alpha=0.6, label="population mean")
    if fun_initial is not None and np.isfinite(fun_initial):
        ax.axhline(fun_initial, color="k", ls=":", label="untuned")
    ax.set_xlabel("generation")
    ax.set_ylabel("objective (lower is better)")
    ax.set_title("differential evolution convergence")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig


def plot_metric_bars(
    table: Any,
    *,
    metric: str = "success_rate",
    second: str | None = "iters_1px_median",
    title: str = "",
) -> Any:
    """Grouped bars per controller, train and test side by side: the metric that matters
    (success rate, on a 0-100 % axis) and, in a second panel, iterations of the successes.

    Parameters
    ----------
    table : pandas.DataFrame
        Columns ``controller``, ``split``, ``metric`` (and ``second``): the tuner's
        train/test table, or any table like it.
    metric : str
        Left panel. A ``*_rate`` column is drawn in percent from 0 to 100 %.
    second : str or None
        Right panel (none with ``None``); iterations are counted over the successful
        episodes only, which the panel's label says.
    """
    plt = _mpl()
    metrics = [metric] + ([second] if second and second in table.columns else [])
    fig, axes = plt.subplots(
        1, len(metrics), figsize=(5.2 * len(metrics) + 1.2, 3.8), squeeze=False,
        layout="constrained",
    )  # fmt: skip
    names = list(dict.fromkeys(table["controller"]))
    splits = list(dict.fromkeys(table["split"]))
    width = 0.8 / max(1, len(splits))
    for ax, col in zip(axes[0], metrics):
        rate = col.endswith("_rate")
        for j, split in enumerate(splits):
            vals = []
            for n in names:
                row = table[(table["controller"] == n) & (table["split"] == split)]
                v = float(row[col].iloc[0]) if len(row) else np.nan
                vals.append(100.0 * v if rate else v)
            x = np.arange(len(names)) + (j - (len(splits) - 1) / 2) * width
            bars = ax.bar(x, vals, width, label=split)
            ax.bar_label(bars, fmt="%.0f" if rate else "%.3g", fontsize=7, padding=1)
        ax.set_xticks(np.arange(len(names)), names, rotation=20, ha="right")
        if rate:
            ax.set_ylim(0, 109)
            ax.set_ylabel(col.replace("_rate", "").replace("_", " ") + " rate (%)")
        else:
            ax.set_ylim(bottom=0)
            label = col.replace("_", " ")
            if col.startswith("iters"):
                label += "\n(successful episodes only)"
            ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0][-1].legend(title="split", loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    if title:
        fig.suptitle(title)
    return fig
