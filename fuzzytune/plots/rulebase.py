"""Figures of a rule base: terms of each variable, control surfaces, the rule table.

Matplotlib is imported inside the functions with the Agg backend, so importing this module
is cheap and needs no display. Every function returns a :class:`matplotlib.figure.Figure`;
:func:`save_rulebase_plots` writes the usual set as PNGs.

Every term kind is drawn as what it is (:func:`draw_term`): membership functions as curves,
a pwl term as its polyline through its points (vertical steps included), singletons as stems
of height 1, Takagi-Sugeno constants as dashed stems at their value and linear terms as the
bar of the values ``z`` they take over the input box, with their formula in the legend.
A ``formula`` term (a Takagi-Sugeno value that is a formula of the inputs and of earlier
outputs) is no membership function either: it is drawn like a linear term, as the bar of the
finite values ``z`` it takes on a grid over the ranges of the variables it reads
(:func:`formula_z_range`), with its formula in the legend.

Control surfaces are batches of independent points: an output with ``hold_previous`` is drawn
point by point from no previous value (where no rule fires: its default; the figure says so),
as ``fuzzytune.engines.engine_for(rb)`` evaluates any rule base.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fuzzytune.errors import SpecError
from fuzzytune.plots._save import save_figure_file
from fuzzytune.rulebase.grammar import format_rule
from fuzzytune.rulebase.mf_kinds import (
    evaluate_term,
    formula_variables,
    sugeno_formula_value,
    term_peak,
)
from fuzzytune.rulebase.model import And, Is, RuleBase, Term, Variable

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "draw_term",
    "formula_z_range",
    "linear_formula",
    "linear_z_range",
    "plot_variables",
    "plot_surface",
    "plot_rule_table",
    "save_rulebase_plots",
]

log = logging.getLogger(__name__)


def _figure(**kwargs: Any) -> Figure:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _label(var: Variable) -> str:
    unit = f" [{var.unit}]" if var.unit and var.unit != "1" else ""
    return f"{var.name}{unit}"


def linear_z_range(term: Term, inputs: tuple[Variable, ...]) -> tuple[float, float]:
    """Smallest and largest z of a linear term over the box of the inputs' ranges.

    Examples
    --------
    >>> a = Variable("a", (0.0, 1.0)); b = Variable("b", (-1.0, 1.0))
    >>> linear_z_range(Term("l", "linear", {}, coefficients=(2.0, -1.0, 0.5)), (a, b))
    (-0.5, 3.5)
    """
    lo = hi = float(term.coefficients[-1])
    for var, c in zip(inputs, term.coefficients[:-1]):
        ends = (float(c) * float(var.range[0]), float(c) * float(var.range[1]))
        lo += min(ends)
        hi += max(ends)
    return lo, hi


def linear_formula(term: Term, inputs: tuple[Variable, ...]) -> str:
    """``z = 2 a - b + 0.5``: a linear term as text (coefficients with :g, zeros left out)."""
    parts: list[str] = []
    for var, c in zip(inputs, term.coefficients[:-1]):
        if c == 0:
            continue
        mag = "" if abs(c) == 1 else f"{abs(c):g} "
        sign = "-" if c < 0 else "+"
        parts.append(
            f"{sign} {mag}{var.name}" if parts else f"{'-' if c < 0 else ''}{mag}{var.name}"
        )
    c0 = float(term.coefficients[-1])
    if c0 or not parts:
        parts.append(f"{'-' if c0 < 0 else '+'} {abs(c0):g}" if parts else f"{c0:g}")
    return "z = " + " ".join(parts)


#: grid points a formula term is sampled at (over the variables it reads)
_FORMULA_SAMPLES = 4096


def formula_z_range(term: Term, variables: tuple[Variable, ...]) -> tuple[float, float]:
    """Smallest and largest finite z of a ``formula`` term on a grid over the ranges of the
    variables it reads (``variables``: the rule base's inputs and outputs; ``nan, nan`` when
    no grid point gives a finite value).

    Examples
    --------
    >>> a = Variable("a", (0.0, 2.0))
    >>> formula_z_range(Term("f", "formula", {}, formula="3 - a*a"), (a,))
    (-1.0, 3.0)
    """
    ranges = {v.name: v.range for v in variables}
    read = sorted(formula_variables(term.formula) & set(ranges))
    per_axis = max(2, int(_FORMULA_SAMPLES ** (1.0 / max(1, len(read)))))
    axes = [np.linspace(float(ranges[n][0]), float(ranges[n][1]), per_axis) for n in read]
    mesh = np.meshgrid(*axes, indexing="ij") if axes else []
    count = int(mesh[0].size) if axes else 1
    values = {n: m.ravel() for n, m in zip(read, mesh)}
    with np.errstate(all="ignore"):
        z = sugeno_formula_value(term, values, count)
    z = z[np.isfinite(z)]
    if not z.size:
        return math.nan, math.nan
    return float(z.min()), float(z.max())


def _pwl_polyline(term: Term, lo: float, hi: float) -> tuple[list[float], list[float]]:
    """The polyline of a pwl term over [lo, hi]: its points inside, and its ends."""
    xs = [lo] + [float(x) for x, _ in term.points if lo < x < hi] + [hi]
    ys = [float(evaluate_term(term, lo))]
    ys += [float(y) for x, y in term.points if lo < x < hi]
    ys.append(float(evaluate_term(term, hi)))
    # a step exactly at lo or hi: that end vertex becomes the step's vertices
    for end, k in ((lo, 0), (hi, -1)):
        at = [float(y) for x, y in term.points if x == end]
        if len(at) > 1:
            i = 0 if k == 0 else len(xs) - 1
            xs[i : i + 1] = [end] * len(at)
            ys[i : i + 1] = at
    return xs, ys


def draw_term(
    ax: Any,
    term: Term,
    var: Variable,
    x: np.ndarray,
    *,
    inputs: tuple[Variable, ...] = (),
    slot: int = 0,
    readable: tuple[Variable, ...] = (),
    **style: Any,
) -> tuple[str, float, float]:
    """Draw one term on a membership axis; return ``(colour, x, y)`` of a label spot.

    Parameters
    ----------
    ax : matplotlib axes
    term, var : Term, Variable
        The term and its variable (for the range).
    x : ndarray
        Sample points of the range (membership functions).
    inputs : tuple of Variable
        The rule base's inputs (linear terms: their z range and formula).
    slot : int
        Index of the term among its variable's (linear terms: the bar's height).
    readable : tuple of Variable
        The outputs a ``formula`` term may read (their ranges bound its sampled z range).
    **style
        Passed to the line (``ls``, ``lw``, ``color``, ``alpha``, ``label``).
    """
    lo, hi = float(var.range[0]), float(var.range[1])
    style.setdefault("lw", 1.6)
    if term.kind in ("singleton", "constant"):
        v = float(term.params["value"])
        ls = style.pop("ls", "-" if term.kind == "singleton" else "--")
        lines = ax.plot([v, v], [0.0, 1.0], ls=ls, **style)
        color = lines[0].get_color()
        ax.plot([v], [1.0], "o", color=color, ms=4, alpha=style.get("alpha", 1.0))
        return color, v, 1.0
    if term.kind in ("linear", "formula"):
        if term.kind == "linear":
            zlo, zhi = linear_z_range(term, inputs)
            text = linear_formula(term, inputs)
        else:
            zlo, zhi = formula_z_range(term, inputs + readable)
            text = f"z = {term.formula}"
            if not math.isfinite(zlo):  # no finite value on the grid: the legend only
                zlo = zhi = 0.5 * (lo + hi)
                text += " (no finite value on the ranges)"
        height = 0.2 + 0.15 * (slot % 6)
        style.setdefault("lw", 4.0)
        if style.get("label") is not None:
            style["label"] = f"{style['label']}: {text}"
        lines = ax.plot([zlo, zhi], [height, height], solid_capstyle="butt", **style)
        color = lines[0].get_color()
        ax.plot([zlo, zhi], [height, height], "|", color=color, ms=8)
        mid = min(max(0.5 * (zlo + zhi), lo), hi)
        return color, mid, height
    if term.kind == "pwl":
        xs, ys = _pwl_polyline(term, lo, hi)
        lines = ax.plot(xs, ys, **style)
        i = int(np.argmax(ys))
        return lines[0].get_color(), xs[i], ys[i]
    y = evaluate_term(term, x)
    lines = ax.plot(x, y, **style)
    i = int(np.argmax(y))
    return lines[0].get_color(), float(x[i]), float(y[i])


def plot_variables(rb: RuleBase, *, samples: int = 501) -> Figure:
    """Plot every variable's terms, one panel per variable (like the paper's Fig. 3).

    Parameters
    ----------
    rb : RuleBase
        Inputs first, then outputs.
    samples : int
        Points per range.

    Returns
    -------
    matplotlib.figure.Figure
        ``len(inputs) + len(outputs)`` stacked axes, membership in [0, 1] against the value.
    """
    variables = [("input", v) for v in rb.inputs] + [("output", v) for v in rb.outputs]
    fig = _figure(figsize=(7.0, 2.3 * max(1, len(variables))), layout="constrained")
    axes = fig.subplots(max(1, len(variables)), 1, squeeze=False)[:, 0]
    counters = {"input": 0, "output": 0}
    for ax, (role, var) in zip(axes, variables):
        counters[role] += 1
        lo, hi = var.range
        x = np.linspace(lo, hi, samples)
        sugeno = role == "output" and var.output_type == "sugeno"
        has_linear = any(t.kind in ("linear", "formula") for t in var.terms)
        for slot, term in enumerate(var.terms):
            color, tx, ty = draw_term(
                ax,
                term,
                var,
                x,
                inputs=rb.inputs,
                slot=slot,
                readable=rb.outputs,
                label=term.name if term.kind in ("linear", "formula") else None,
            )
            ax.annotate(
                term.name,
                (tx, ty),
                textcoords="offset points",
                xytext=(0, 4),
                ha="center",
                fontsize=8,
                color=color,
            )
        if role == "output" and var.default is not None:
            ax.axvline(var.default, color="0.5", ls=":", lw=1)
        if has_linear:
            ax.legend(fontsize=7, loc="upper right", frameon=False)
        ax.set_xlim(lo, hi)
        ax.set_ylim(0.0, 1.15)
        if sugeno:
            ax.set_yticks([])
            ax.set_ylabel("rule outputs")
        else:
            ax.set_ylabel("membership")
        ax.set_xlabel(_label(var))
        ax.set_title(f"{role} {counters[role]}: {var.name}", fontsize=10, loc="left")
        ax.grid(alpha=0.3)
    fig.suptitle(rb.name)
    return fig


def _grid_inputs(
    rb: RuleBase, x: str, y: str | None, fixed: Mapping[str, float] | None, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    names = rb.input_names
    for name in (x, y) if y is not None else (x,):
        if name not in names:
            raise SpecError(
                f"'{name}' is not an input of {rb.name}; inputs: {', '.join(names)}",
                source=rb.source,
            )
    fixed = dict(fixed or {})
    for name in fixed:
        if name not in names:
            raise SpecError(
                f"cannot fix '{name}': not an input; inputs: {', '.join(names)}",
                source=rb.source,
            )
    xv = rb.variable(x)
    gx = np.linspace(xv.range[0], xv.range[1], n)
    gy = None
    if y is not None:
        yv = rb.variable(y)
        gy = np.linspace(yv.range[0], yv.range[1], n)
        mx, my = np.meshgrid(gx, gy)
        cols = {x: mx.ravel(), y: my.ravel()}
        count = mx.size
    else:
        cols = {x: gx}
        count = n
    X = np.empty((count, len(names)))
    for k, var in enumerate(rb.inputs):
        if var.name in cols:
            X[:, k] = cols[var.name]
        else:
            X[:, k] = fixed.get(var.name, 0.5 * (var.range[0] + var.range[1]))
    return X, gx, gy


def _engine_for(rb: RuleBase, engine: Any) -> Any:
    """The caller's engine, else the rule base's (:func:`fuzzytune.engines.engine_for`) with
    NaN as the default of every output that declares none: a picture shows a gap where no
    rule fires (fuzzylite's SimpleDimmer at its range ends) instead of failing."""
    if engine is not None:
        return engine
    from fuzzytune.engines import engine_for

    if any(v.default is None for v in rb.outputs):
        rb = rb.replace(
            outputs=tuple(
                dataclasses.replace(v, default=math.nan) if v.default is None else v
                for v in rb.outputs
            )
        )
    return engine_for(rb)


def plot_surface(
    rb: RuleBase,
    *,
    x: str | None = None,
    y: str | None = None,
    output: str | None = None,
    engine: Any = None,
    fixed: Mapping[str, float] | None = None,
    n: int = 41,
    title: str | None = None,
) -> Figure:
    """Plot the control surface of one output over two inputs (a curve for one input).

    The output axis and the colour scale span the output's declared range, so surfaces of
    two rule bases with the same output (before/after tuning) compare at a glance.

    Parameters
    ----------
    rb : RuleBase
    x, y : str, optional
        Inputs on the axes; default the first two inputs (y is ``None`` for a one-input
        rule base, which gives a curve).
    output : str, optional
        Output plotted; default the first.
    engine : object, optional
        Anything with ``evaluate_array(X (m, k)) -> Y (m, n_outputs)`` in ``rb``'s input and
        output order; default ``fuzzytune.engines.engine_for(rb)``.
    fixed : mapping, optional
        Values of the other inputs; default the middle of their ranges.
    n : int
        Grid points per axis.
    title : str, optional
        First line of the title (default: the rule base's name); the output and the methods
        follow.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = rb.input_names
    if x is None:
        x = names[0]
    if y is None and len(names) > 1:
        y = next(name for name in names if name != x)
    output = output or rb.output_names[0]
    if output not in rb.output_names:
        raise SpecError(
            f"'{output}' is not an output of {rb.name}; outputs: {', '.join(rb.output_names)}",
            source=rb.source,
        )
    out_var = rb.variable(output)
    X, gx, gy = _grid_inputs(rb, x, y, fixed, n)
    eng = _engine_for(rb, engine)
    held = bool(getattr(eng, "holds", False)) and hasattr(eng, "evaluate_parallel")
    if held:  # a surface is a batch of independent points: each from no previous value
        Y = np.asarray(eng.evaluate_parallel(X, gaps=True)[0])
    else:
        Y = np.asarray(eng.evaluate_array(X))
    z = Y[:, rb.output_names.index(output)]
    others = [v for v in rb.inputs if v.name not in (x, y)]
    note = ", ".join(
        f"{v.name}={(fixed or {}).get(v.name, 0.5 * (v.range[0] + v.range[1])):g}" for v in others
    )
    fig = _figure(figsize=(7.5, 5.5), layout="constrained")
    head = rb.name if title is None else title
    m = rb.methods_for(output)
    if out_var.output_type == "sugeno":
        title = f"{head}: {output} (Takagi-Sugeno, {m.defuzzification})"
    else:
        title = f"{head}: {output} ({m.aggregation}, {m.defuzzification})"
    if note:
        title += f"\n{note}"
    if held and out_var.hold_previous:
        title += "\nhold_previous: each point on its own (no previous value; gaps: no rule fires)"
    elif out_var.default is None and np.isnan(z).any():
        title += "\ngaps: no rule fires there and the output declares no default"
    if gy is None:
        ax = fig.add_subplot(1, 1, 1)
        ax.plot(gx, z, lw=1.8)
        ax.set_xlabel(_label(rb.variable(x)))
        ax.set_ylabel(_label(out_var))
        ax.set_ylim(*out_var.range)
        ax.grid(alpha=0.3)
    else:
        assert y is not None  # a grid has a second axis
        Z = z.reshape(len(gy), len(gx))
        ax = fig.add_subplot(1, 1, 1, projection="3d")
        mx, my = np.meshgrid(gx, gy)
        lo, hi = out_var.range
        surf = ax.plot_surface(
            mx, my, Z, cmap="viridis", vmin=lo, vmax=hi, linewidth=0, antialiased=True
        )
        ax.set_xlabel(_label(rb.variable(x)))
        ax.set_ylabel(_label(rb.variable(y)))
        ax.set_zlabel(_label(out_var))
        ax.set_zlim(*out_var.range)
        fig.colorbar(surf, ax=ax, shrink=0.6, label=_label(out_var))
    ax.set_title(title, fontsize=10)
    return fig


def _term_centre(
    var: Variable, name: str, inputs: tuple[Variable, ...] = (), readable: tuple[Variable, ...] = ()
) -> float:
    """A term's representative output value (for colours): centroid of a membership function,
    a singleton's or constant's value, a linear term's z at the centre of the input box, a
    formula term's at the centre of its sampled z range (the range's centre if none)."""
    term = var.term(name)
    if term.kind in ("singleton", "constant"):
        return float(term.params["value"])
    if term.kind == "linear":
        return 0.5 * sum(linear_z_range(term, inputs))
    if term.kind == "formula":
        zlo, zhi = formula_z_range(term, inputs + readable)
        return 0.5 * (zlo + zhi) if math.isfinite(zlo) else 0.5 * (var.range[0] + var.range[1])
    x = np.linspace(var.range[0], var.range[1], 1001)
    mu = evaluate_term(term, x)
    total = float(mu.sum())
    if total > 0:
        return float((x * mu).sum() / total)
    peak = term_peak(term)
    return float(np.clip(peak, *var.range)) if math.isfinite(peak) else float(x.mean())


def _table_axes(rb: RuleBase, output: str | None = None) -> tuple[str, str | None]:
    """The (rows, columns) layout that shows the most rules (first seen wins a tie); in a
    chained rule base, of the rules concluding ``output`` (their conditions may test an
    earlier stage's output: that output is then an axis)."""
    counts: dict[tuple[str, str | None], int] = {}
    rules = rb.rules
    if rb.chained and output is not None:
        rules = tuple(r for r in rb.rules if any(v == output for v, _ in r.consequents))
    for rule in rules:
        a = rule.antecedent
        if isinstance(a, Is):
            key: tuple[str, str | None] = (a.variable, None)
        elif (
            isinstance(a, And)
            and len(a.items) == 2
            and all(isinstance(i, Is) for i in a.items)
            and a.items[0].variable != a.items[1].variable  # type: ignore[union-attr]
        ):
            key = (a.items[0].variable, a.items[1].variable)  # type: ignore[union-attr]
        else:
            continue
        counts[key] = counts.get(key, 0) + 1
    if counts:
        return max(counts, key=lambda k: counts[k])
    names = rb.input_names
    return names[0], (names[1] if len(names) > 1 else None)


def plot_rule_table(
    rb: RuleBase,
    *,
    rows: str | None = None,
    columns: str | None = None,
    output: str | None = None,
) -> Figure:
    """Draw the rules over two inputs as a coloured grid (like the paper's Table I).

    Rules of the form ``rows is r and columns is c then output is t`` (either order) and,
    with ``columns=None``, ``rows is r then output is t`` fill the cells; each cell shows the
    output term and is coloured by that term's centroid in the output range. Other rules are
    counted in the title. When fewer rules fit the grid than not (a rule file of sentences
    with ``or``/``not``), every rule is listed as written instead, coloured likewise.

    Returns
    -------
    matplotlib.figure.Figure
    """
    output = output or rb.output_names[0]
    if rows is None:
        rows, auto_columns = _table_axes(rb, output)
        columns = columns if columns is not None else auto_columns
    row_var = rb.variable(rows)
    col_var = rb.variable(columns) if columns is not None else None
    out_var = rb.variable(output)
    row_names = row_var.term_names
    col_names = col_var.term_names if col_var is not None else ("",)
    cells: dict[tuple[str, str], list[str]] = {}
    skipped = 0
    others: list[str] = []  # rules that do not fit the grid, listed under it as sentences
    for rule in rb.rules:
        terms = [t for v, t in rule.consequents if v == output]
        if not terms:
            continue
        a = rule.antecedent
        atoms = list(a.items) if isinstance(a, And) else [a]
        if not all(isinstance(i, Is) for i in atoms):
            skipped += 1
            others.append(format_rule(rule))
            continue
        by_var = {i.variable: i.term for i in atoms}  # type: ignore[union-attr]
        wanted = {rows} | ({columns} if columns is not None else set())
        if set(by_var) != wanted or len(atoms) != len(wanted):
            skipped += 1
            others.append(format_rule(rule))
            continue
        key = (by_var[rows], by_var[columns] if columns is not None else "")
        label = terms[0] if rule.weight == 1.0 else f"{terms[0]} ({rule.weight:g})"
        cells.setdefault(key, []).append(label)
    import matplotlib

    shown = sum(len(labels) for labels in cells.values())
    if shown < skipped or not cells:
        # mostly sentences (or/not/three inputs): a grid would show a minority; list them all
        return _plot_rule_list(rb, output)
    centres = {t: _term_centre(out_var, t, rb.inputs, rb.outputs) for t in out_var.term_names}
    lo, hi = out_var.range
    grid = np.full((len(row_names), len(col_names)), np.nan)
    for (r, c), labels in cells.items():
        if r in row_names and c in col_names:
            term = labels[0].split(" ")[0]
            grid[row_names.index(r), col_names.index(c)] = centres.get(term, np.nan)
    # A minority of rules that fit no grid: listed as sentences under it.
    below = others[:_MAX_LISTED]
    title = f"{rb.name}: rules for {output}"
    if skipped:
        title += f" ({skipped} other rule(s) not shown in the grid: listed below)"
    width = max(1.6 + 1.3 * len(col_names), _list_width_in(below, title) if below else 0.0)
    grid_h = 1.2 + 0.6 * len(row_names)
    list_h = 0.17 * (len(_wrapped(below)) + 1) + 0.2 if below else 0.0
    fig = _figure(figsize=(width, grid_h + list_h), layout="constrained")
    if below:
        ax, ax_list = fig.subplots(2, 1, height_ratios=[grid_h, list_h])
        _write_rule_list(ax_list, others)
    else:
        ax = fig.add_subplot(1, 1, 1)
    cmap = matplotlib.colormaps["coolwarm"].with_extremes(bad="0.92")
    img = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
    for i, r in enumerate(row_names):
        for j, c in enumerate(col_names):
            text = " / ".join(cells.get((r, c), ["-"]))
            ax.text(j, i, text, ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(col_names)), labels=list(col_names))
    ax.set_yticks(range(len(row_names)), labels=list(row_names))
    ax.set_xlabel(columns if columns is not None else "")
    ax.set_ylabel(rows)
    ax.xaxis.set_label_position("top")
    ax.xaxis.tick_top()
    fig.colorbar(img, ax=ax, label=f"{_label(out_var)} (term centroid)")
    ax.set_title(title, fontsize=10)
    return fig


#: Rules listed as sentences under a rule-table plot (the rest are counted).
_MAX_LISTED = 30


#: Longest sentence line drawn (characters); longer ones are wrapped.
_WRAP = 110


def _wrapped(sentences: list[str]) -> list[str]:
    import textwrap

    out: list[str] = []
    for text in sentences[:_MAX_LISTED]:
        out.extend(textwrap.wrap(text, _WRAP, subsequent_indent="    ") or [""])
    return out


def _list_width_in(sentences: list[str], title: str = "") -> float:
    """Figure width (inches) that fits the listed sentences (8 pt monospace) and a title."""
    chars = max((len(t) for t in _wrapped(sentences)), default=0)
    return min(14.0, max(4.0, 0.075 * chars + 1.0, 0.085 * len(title) + 0.5))


def _write_rule_list(ax: Any, sentences: list[str]) -> None:
    ax.axis("off")
    lines = _wrapped(sentences)
    if len(sentences) > _MAX_LISTED:
        lines.append(f"... and {len(sentences) - _MAX_LISTED} more")
    ax.text(0.0, 1.0, "\n".join(lines), ha="left", va="top", fontsize=8, family="monospace",
            transform=ax.transAxes)  # fmt: skip


def _plot_rule_list(rb: RuleBase, output: str) -> Figure:
    """The rules concluding about ``output`` as sentences, one line each, coloured by the
    centroid of their output term (what :func:`plot_rule_table` draws when no rule fits a
    grid)."""
    import matplotlib

    from fuzzytune.rulebase.grammar import format_rule

    out_var = rb.variable(output)
    lo, hi = out_var.range
    centres = {t: _term_centre(out_var, t, rb.inputs, rb.outputs) for t in out_var.term_names}
    listed = [
        (format_rule(rule), next(t for v, t in rule.consequents if v == output))
        for rule in rb.rules
        if any(v == output for v, _ in rule.consequents)
    ]
    width = max([len(text) for text, _ in listed] + [40])
    fig = _figure(
        figsize=(min(16.0, 1.5 + 0.075 * width), 1.0 + 0.32 * max(1, len(listed))),
        layout="constrained",
    )
    ax = fig.add_subplot(1, 1, 1)
    ax.set_axis_off()
    cmap = matplotlib.colormaps["coolwarm"]
    norm = matplotlib.colors.Normalize(vmin=lo, vmax=hi)
    n = max(1, len(listed))
    for i, (text, term) in enumerate(listed):
        ax.text(
            0.0,
            1.0 - (i + 0.5) / n,
            text,
            ha="left",
            va="center",
            fontsize=9,
            family="monospace",
            bbox={"boxstyle": "round,pad=0.25", "fc": cmap(norm(centres[term])), "ec": "none"},
            transform=ax.transAxes,
        )
    if not listed:
        ax.text(0.5, 0.5, f"no rule concludes about {output}", ha="center", va="center")
    sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label=f"{_label(out_var)} (term centroid)", shrink=0.8)
    ax.set_title(
        f"{rb.name}: rules for {output} ({len(listed)}, as written: they fit no grid)",
        fontsize=10,
    )
    return fig


def save_rulebase_plots(
    rb: RuleBase, out_dir: str | os.PathLike[str], *, engine: Any = None, dpi: int = 100
) -> list[Path]:
    """Write ``variables.png``, ``surface-<output>.png`` per output and ``rule-table.png``.

    Parameters
    ----------
    rb : RuleBase
    out_dir : path-like
        Created if missing.
    engine : object, optional
        Passed to :func:`plot_surface`.
    dpi : int
        Resolution of the PNGs.

    Returns
    -------
    list of Path
        The files written, in that order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    engine = _engine_for(rb, engine)
    written: list[Path] = []

    def save(fig: Figure, name: str) -> None:
        path = out / name
        save_figure_file(fig, path, dpi=dpi)
        written.append(path)
        log.info("wrote %s", path)

    save(plot_variables(rb), "variables.png")
    for name in rb.output_names:
        save(plot_surface(rb, output=name, engine=engine), f"surface-{name}.png")
    for name in rb.output_names:
        suffix = "" if len(rb.outputs) == 1 else f"-{name}"
        save(plot_rule_table(rb, output=name), f"rule-table{suffix}.png")
    return written
