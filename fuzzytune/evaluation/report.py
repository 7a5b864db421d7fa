"""The tuning report: ``report.md`` and its PNG plots, written into one folder.

Contents: what was tuned and how (objective, spec hash, optimiser, stop reason, nfev, time),
the objective before/after, every free parameter before/after, the train/test table of the
controllers side by side (untuned, tuned, baselines) with the overfitting warnings, and the
plots: MFs before/after (:func:`fuzzytune.plots.tuning.plot_mf_comparison`, plus the
rule-file engineer's :func:`fuzzytune.plots.rulebase.plot_variables` of the tuned rule base),
control surfaces before/after (:func:`fuzzytune.plots.rulebase.plot_surface`) and the
optimiser's convergence (:func:`fuzzytune.plots.tuning.plot_convergence`).
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune import _files
from fuzzytune.evaluation._params import _mf_values

__all__ = ["explain_stop", "markdown_table", "write_report"]

#: The tuner's baseline rows -> the names the sweep and the demo report use for them.
BASELINE_NAMES = {"ref5-hillclimb": "hillclimb [5]", "disparity": "disparity search"}

# SciPy's differential_evolution messages -> what happened, in the report's words
_SCIPY_STOPS = {
    "maximum number of iterations has been exceeded": (
        "used its whole budget of {nit} generations (not converged: a larger budget, "
        "--maxiter, may find a better rule base)"
    ),
    "maximum number of function evaluations has been exceeded": (
        "used its whole budget of objective evaluations after {nit} generations (not converged)"
    ),
    "optimization terminated successfully": (
        "converged after {nit} generations: the population's objective values agree "
        "within the tolerance"
    ),
    "callback function requested stop early": "stopped by the caller after {nit} generations",
}

log = logging.getLogger(__name__)


def _fmt(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "–"
        if abs(f) >= 1000 or (abs(f) < 1e-3 and f != 0):
            return f"{f:.3g}"
        return f"{f:.3f}".rstrip("0").rstrip(".")
    return str(v)


def explain_stop(message: str, *, nit: int) -> str:
    """The optimiser's stop message in plain words (SciPy's are translated; ours kept).

    >>> explain_stop("Maximum number of iterations has been exceeded.", nit=12)[:38]
    'used its whole budget of 12 generation'
    """
    key = message.strip().rstrip(".").lower()
    for scipy_text, words in _SCIPY_STOPS.items():
        if key.startswith(scipy_text):
            return words.format(nit=nit)
    return message


def markdown_table(
    df: Any, *, percent: tuple[str, ...] = ("success_rate", "success_2px_rate")
) -> str:
    """A pandas DataFrame as a GitHub markdown table (no extra dependency)."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in df.iterrows():
        cells = []
        for c in cols:
            v = row[c]
            if c in percent and isinstance(v, (float, np.floating)) and not math.isnan(v):
                cells.append(f"{100 * v:.1f} %")
            else:
                cells.append(_fmt(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _save(fig: Any, path: Path) -> str:
    from fuzzytune.plots.tuning import save_figure

    save_figure(fig, path)
    return path.name


def write_report(result: Any, out_dir: str | Path) -> dict[str, str]:
    """Write ``report.md``, ``result.json`` and the PNG plots of a :class:`TuneResult`.

    Parameters
    ----------
    result : TuneResult
    out_dir : path
        Created if missing.

    Returns
    -------
    dict of str to str
        Name -> path of each file written (``report``, ``result_json``, plot names).
    """
    from fuzzytune.plots.tuning import plot_convergence, plot_metric_bars, plot_mf_comparison

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    before, after = result.initial_rulebase, result.rulebase
    paths: dict[str, str] = {}
    images: list[tuple[str, str]] = []

    images.append(
        (
            "MFs before (dashed) and after (solid)",
            _save(plot_mf_comparison(before, after), out / "mfs_before_after.png"),
        )
    )
    images.append(
        (
            "optimiser convergence",
            _save(
                plot_convergence(result.history, fun_initial=result.fun_initial),
                out / "convergence.png",
            ),
        )
    )
    try:
        from fuzzytune.plots import rulebase as rbplots
    except ImportError as err:  # another engineer's module
        log.warning("fuzzytune.plots.rulebase unavailable (%s): no surface plots", err)
        rbplots = None  # type: ignore[assignment]
    if rbplots is not None:
        if len(before.inputs) >= 2 and hasattr(rbplots, "plot_surface"):
            x, y = before.inputs[0].name, before.inputs[1].name
            for tag, rb in (("before", before), ("after", after)):
                try:
                    fig = rbplots.plot_surface(
                        rb,
                        x=x,
                        y=y,
                        output=before.outputs[0].name,
                        title=f"{before.name} {tag} tuning",
                    )
                except Exception as err:  # noqa: BLE001 - a plot must not lose the report
                    log.warning("surface plot %s failed: %s", tag, err)
                    continue
                images.append(
                    (
                        f"control surface {tag} tuning (colour scale: the output's range)",
                        _save(fig, out / f"surface_{tag}.png"),
                    )
                )
        if hasattr(rbplots, "plot_variables"):
            try:
                images.append(
                    (
                        "tuned rule base variables",
                        _save(rbplots.plot_variables(after), out / "variables_tuned.png"),
                    )
                )
            except Exception as err:  # noqa: BLE001
                log.warning("variables plot failed: %s", err)
    table = result.table
    if table is not None and len(table) and "controller" in table:
        # the baselines' names of the demo report and the sweep (one name per controller)
        table = table.assign(controller=table["controller"].replace(BASELINE_NAMES))
    if table is not None and len(table):
        images.append(
            (
                "success rate (0-100 %) and median iterations to 1 px of the successful "
                "episodes, train vs test",
                _save(plot_metric_bars(table), out / "success_iterations.png"),
            )
        )

    vb, va = _mf_values(before), _mf_values(after)
    lines = [
        f"# Tuning report: {before.name}",
        "",
        f"- spec hash: `{result.spec_hash}`",
        f"- objective: {result.fun_initial:.4g} (untuned) -> {result.fun:.4g} (tuned)",
        f"- generations: {result.nit}, evaluations: {result.nfev}, time: {result.elapsed_s:.1f} s",
        f"- stop: {explain_stop(result.message, nit=result.nit)}",
        f"- polish: {result.polish.get('method')} "
        f"({'accepted' if result.polish.get('accepted') else 'not accepted'})",
        f"- success: {result.success}",
    ]
    cov = getattr(result, "coverage", None) or {}
    if cov:
        lines.append(
            f"- rule coverage (weakest strongest-rule firing over the input ranges): "
            f"{cov.get('before', math.nan):.3g} (untuned) -> {cov.get('after', math.nan):.3g} "
            f"(tuned), required >= {cov.get('min_firing', math.nan):.3g}"
        )
    if result.paths.get("rulefile"):
        rel = Path(os.path.relpath(Path(result.paths["rulefile"]).resolve(), out.resolve()))
        lines.append(f"- tuned rule file: [{rel.as_posix()}]({rel.as_posix()})")
    lines.append("")
    if table is not None and len(table):
        lines += [
            "## Train and test (held-out) metrics",
            "",
            "Closed-loop replay on the sweeps of each split, the same seeded starts for every "
            "controller. Iterations = images until within 1 px of the ground truth and staying "
            "there (over the episodes that get there); success = ends within 1 px.",
            "",
            markdown_table(table),
            "",
        ]
    if result.warnings:
        lines += ["## Warnings", ""] + [f"- {w}" for w in result.warnings] + [""]
    lines += ["## Parameters", "", "| parameter | untuned | tuned |", "|---|---|---|"]
    for name, value in zip(result.names, result.x):
        if name in vb:
            lines.append(f"| `{name}` | {_fmt(vb[name])} | {_fmt(va[name])} |")
        else:
            lines.append(f"| `{name}` | – | {_fmt(float(value))} (index) |")
    if before.methods != after.methods:
        lines.append(f"| methods | {before.methods} | {after.methods} |")
    lines += ["", "## Plots", ""]
    lines += [f"![{title}]({name})" for title, name in images]
    report = out / "report.md"
    _files.atomic_write(report, "\n".join(lines) + "\n")
    res_json = out / "result.json"
    summary = result.summary()
    if table is not None:
        summary["table"] = json.loads(table.to_json(orient="records"))
    summary["history"] = result.history
    # strict JSON (NaN/inf -> null), readable by any JSON reader; written atomically
    _files.atomic_write(
        res_json, json.dumps(_files.strict_json(summary), indent=1, allow_nan=False)
    )
    paths["report"] = str(report)
    paths["result_json"] = str(res_json)
    for _, name in images:
        paths[name.rsplit(".", 1)[0]] = str(out / name)
    return paths
