"""RuleBase → frozen controller artifact: an adaptively refined lookup table, verified, hashed.

:func:`freeze` samples the live engine (:class:`fuzzytune.engines.fast.FastEngine`) on a
tensor grid over the inputs' ranges and refines it until multilinear interpolation of the grid
is within ``max_error_deg`` of the engine everywhere it is checked; it then writes one JSON
artifact (format in ``docs/frozen.md``) that :func:`fuzzytune.frozen.load` verifies and runs
with numpy only.

Table refinement
----------------
1. Each axis starts with ``initial_knots`` uniform knots plus the breakpoints of its
   membership functions (corners of ``tri``/``trap``, feet/shoulders/middles of ``s``/``z``/
   ``pi``, plateau ends of ``gauss2``) where the output has kinks.
2. The engine is also evaluated on the *half grid* (every knot and every interval midpoint of
   every axis, all combinations) and on ``n_random`` uniform random points. The half grid
   holds the points where multilinear interpolation error peaks (edge midpoints, face and
   cell centres); the random points catch what lies between.
3. Every midpoint whose error exceeds ``REFINE_FRACTION * max_error_deg`` becomes a knot of
   the axes it is a midpoint of (random points refine the interval containing them on every
   axis); the new intervals' midpoints join the half grid. Only the new slabs are evaluated.
4. When nothing is left to refine, a fresh random set (another seed) is drawn; if it finds an
   error above the bound its points are added and refinement continues.

The stated ``max_error`` is the maximum absolute difference, over every output and every
check point (half grid + both random sets), between the table and the engine. A
discontinuous output (``mom``/``som``/``lom`` defuzzification, a crisp MF edge) cannot be
tabulated within a small bound: refinement stops at ``max_table_points`` or at intervals
narrower than ``range * 2**-MAX_HALVINGS`` with a one-line :class:`ExportError` that names
the place and the error reached.

Infinite inputs: the table covers each input's declared range (or ``ranges[name]``); at run
time values outside it, including ``inf`` (the depth at zero vergence), are clipped to it under
the ``clip`` policy, matching the engine's own clipping. A declared range that is itself
infinite must be given a finite ``ranges`` entry.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import logging
import math
import platform
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune import __version__
from fuzzytune import frozen as runtime
from fuzzytune.errors import ExportError, FuzzytuneError, TableSizeError
from fuzzytune.rulebase.model import (
    And,
    Expr,
    Is,
    Methods,
    Not,
    Or,
    Rule,
    RuleBase,
    Term,
    Variable,
)

__all__ = [
    "Axis",
    "Table",
    "FreezeResult",
    "CheckResult",
    "build_table",
    "freeze",
    "freeze_function",
    "check_artifact",
    "describe_rulebase",
    "rulebase_from_description",
    "mf_breakpoints",
    "REFINE_FRACTION",
]

logger = logging.getLogger(__name__)

#: Refine until every check point is within this fraction of the bound (margin for the
#: fresh random points and for points nobody checked).
REFINE_FRACTION = 0.8
#: Smallest interval: the axis span divided by 2**MAX_HALVINGS.
MAX_HALVINGS = 24
#: A bad point refines every axis whose second difference there is at least this share of
#: the largest one (the axes that cause the error, not the ones that merely pass through).
BLAME_SHARE = 0.25
#: Rows per engine call (bounds the engine's temporary memory).
BATCH_ROWS = 2048

Evaluate = Callable[[np.ndarray], np.ndarray]
#: ``progress(round, knots_per_axis, max_error, evaluations)``
Progress = Callable[[int, tuple[int, ...], float, int], None]


@dataclass(frozen=True)
class Axis:
    """A tabulated variable: name, finite range and unit."""

    name: str
    range: tuple[float, float]
    unit: str = ""


@dataclass(frozen=True)
class Table:
    """A refined lookup table and its measured accuracy.

    Attributes
    ----------
    knots : tuple of ndarray
        Strictly increasing knots per input axis.
    values : ndarray, shape (n_1, ..., n_k, m)
        Function values at the knots.
    max_error : float
        Maximum absolute interpolation error over every check point and output.
    max_error_by_output : tuple of float, length m
    worst_point : ndarray, shape (k,)
        The check point with the largest error.
    worst_output : int
        Index of the output with the largest error there.
    n_check : int
        Number of check points (half grid + random, knots excluded).
    iterations : int
        Refinement rounds.
    n_evaluations : int
        Points the function was evaluated at.
    """

    knots: tuple[np.ndarray, ...]
    values: np.ndarray
    max_error: float
    max_error_by_output: tuple[float, ...]
    worst_point: np.ndarray
    worst_output: int
    n_check: int
    iterations: int
    n_evaluations: int


@dataclass(frozen=True)
class FreezeResult:
    """What :func:`freeze` wrote."""

    path: Path
    content_sha256: str
    max_error: float
    bound: float
    table_shape: tuple[int, ...]
    n_check: int
    iterations: int
    seconds: float
    #: ``"table"`` (a lookup table, version 1) or ``"rulebase"`` (the rules themselves, 2)
    evaluator: str = "table"
    #: why that evaluator was chosen (forced, too many inputs, the table failed: its message)
    reason: str = ""
    #: rule-base artifacts: each output's mode (``pieces``, ``sampled``, ``moments``,
    #: ``sugeno``, ``singleton``, ``tsukamoto``, ``none``)
    modes: dict[str, str] = field(default_factory=dict)


#: Absolute slack of the knot check beyond the stated max_error: knots are engine values
#: written as shortest-repr floats, so they agree to round-off; this only absorbs that.
KNOT_ATOL = 1e-9

#: Knots evaluated per engine call in the knot check (memory stays flat for big tables).
_KNOT_CHUNK = 200_000


@dataclass(frozen=True)
class CheckResult:
    """What :func:`check_artifact` measured.

    ``source_match`` is ``None`` without a rule file, else whether its SHA-256 equals the one
    recorded in the artifact.
    """

    path: Path
    n_points: int
    max_error: float
    max_error_by_output: dict[str, float]
    worst_point: dict[str, float]
    stated_max_error: float
    bound: float
    scalar_max_error: float
    source_match: bool | None = None
    against: str = "embedded rule description"
    clip_counts: dict[str, int] = field(default_factory=dict)
    n_knots: int = 0
    knot_max_error: float = 0.0
    worst_knot: dict[str, float] = field(default_factory=dict)
    worst_knot_output: str = ""
    worst_knot_values: tuple[float, float] = (0.0, 0.0)

    @property
    def knots_ok(self) -> bool:
        """Every table knot equals the live engine to within the artifact's stated max_error."""
        return self.knot_max_error <= self.stated_max_error + KNOT_ATOL

    @property
    def ok(self) -> bool:
        """Every knot agrees and the measured error is within the artifact's bound."""
        return (
            self.knots_ok and self.max_error <= self.bound and self.scalar_max_error <= self.bound
        )

    def knot_message(self) -> str:
        """One line naming the worst knot and both values (for a failed knot check)."""
        at = ", ".join(f"{n}={v:.9g}" for n, v in self.worst_knot.items())
        table, engine = self.worst_knot_values
        return (
            f"{self.path}: table knot ({at}): {self.worst_knot_output} = {table!r} in the table, "
            f"{engine!r} from the live engine ({self.against}); they differ by "
            f"{abs(table - engine):.4g} > the stated max_error {self.stated_max_error:.4g}"
        )


# --------------------------------------------------------------------------- description


def _jnum(x: float) -> float | str:
    """A float for JSON; non-finite values become the strings ``inf``, ``-inf``, ``nan``."""
    f = float(x)
    if math.isfinite(f):
        return f
    return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf")


def _unjnum(x: Any, where: str) -> float:
    if isinstance(x, str) and x in ("inf", "-inf", "nan"):
        return float(x)
    if isinstance(x, int | float) and not isinstance(x, bool):
        return float(x)
    raise ExportError(f"{where}: expected a number, got {x!r}")


def _expr_to_json(expr: Expr) -> dict[str, Any]:
    if isinstance(expr, Is):
        return {"is": [expr.variable, expr.term]}
    if isinstance(expr, Not):
        return {"not": _expr_to_json(expr.expr)}
    if isinstance(expr, And):
        return {"and": [_expr_to_json(e) for e in expr.items]}
    if isinstance(expr, Or):
        return {"or": [_expr_to_json(e) for e in expr.items]}
    raise ExportError(f"cannot describe antecedent node {expr!r}")


def _expr_from_json(d: Any, where: str) -> Expr:
    if isinstance(d, dict) and len(d) == 1:
        (key, val), *_ = d.items()
        if key == "is" and isinstance(val, list) and len(val) == 2:
            return Is(str(val[0]), str(val[1]))
        if key == "not":
            return Not(_expr_from_json(val, f"{where}.not"))
        if key in ("and", "or") and isinstance(val, list) and len(val) >= 2:
            items = tuple(_expr_from_json(v, f"{where}.{key}[{i}]") for i, v in enumerate(val))
            return And(items) if key == "and" else Or(items)
    raise ExportError(
        f"{where}: expected {{'is': [variable, term]}}, {{'not': expr}}, {{'and': [...]}} or "
        f"{{'or': [...]}}, got {d!r:.80}"
    )


def _term_to_json(t: Term) -> dict[str, Any]:
    """A term; ``points`` (pwl) and ``coefficients`` (linear) only when present, so the JSON
    (and the hash) of artifacts without them is what it always was."""
    d: dict[str, Any] = {
        "name": t.name,
        "kind": t.kind,
        "params": {k: _jnum(p) for k, p in t.params.items()},
    }
    points = getattr(t, "points", ())
    if points:
        d["points"] = [[_jnum(x), _jnum(y)] for x, y in points]
    coefficients = getattr(t, "coefficients", ())
    if coefficients:
        d["coefficients"] = [_jnum(c) for c in coefficients]
    if t.kind == "hedge" and t.base is not None:  # fuzzylite hedges over another term
        d["hedges"] = list(t.hedges)
        d["of"] = t.base.name
    formula = getattr(t, "formula", "")
    if formula:  # a fuzzylite Function term's text (the description; the evaluator has the tree)
        d["formula"] = str(formula)
    return d


#: Per-output method overrides of a Variable (written only when set).
_OUTPUT_METHOD_FIELDS = ("aggregation", "defuzzification", "resolution")


def _variable_to_json(v: Variable) -> dict[str, Any]:
    d: dict[str, Any] = {
        "name": v.name,
        "range": [_jnum(v.range[0]), _jnum(v.range[1])],
        "unit": v.unit,
        "description": v.description,
        "default": None if v.default is None else _jnum(v.default),
        "terms": [_term_to_json(t) for t in v.terms],
    }
    for key in _OUTPUT_METHOD_FIELDS:
        value = getattr(v, key, None)
        if value is not None:
            d[key] = value
    if v.hold_previous:  # only when set: the description (and hash) of others unchanged
        d["hold_previous"] = True
    return d


def _variable_from_json(d: Any, where: str) -> Variable:
    if not isinstance(d, dict):
        raise ExportError(f"{where}: expected an object")
    try:
        terms = []
        for i, t in enumerate(d["terms"]):
            w = f"{where}.terms[{i}]"
            extra: dict[str, Any] = {}
            if "points" in t:
                extra["points"] = tuple(
                    (_unjnum(x, f"{w}.points[{j}][0]"), _unjnum(y, f"{w}.points[{j}][1]"))
                    for j, (x, y) in enumerate(t["points"])
                )
            if "coefficients" in t:
                extra["coefficients"] = tuple(
                    _unjnum(c, f"{w}.coefficients[{j}]") for j, c in enumerate(t["coefficients"])
                )
            if "formula" in t:
                if not isinstance(t["formula"], str):
                    raise ExportError(f"{w}.formula: expected the formula's text")
                extra["formula"] = t["formula"]
            if "of" in t:  # Variable links the base by name
                extra["hedges"] = tuple(str(h) for h in t["hedges"])
                extra["base"] = Term(str(t["of"]), "", {})
            terms.append(
                Term(
                    name=str(t["name"]),
                    kind=str(t["kind"]),
                    params={str(k): _unjnum(p, f"{w}.params.{k}") for k, p in t["params"].items()},
                    **extra,
                )
            )
        rng = d["range"]
        default = d.get("default")
        overrides = {key: d[key] for key in _OUTPUT_METHOD_FIELDS if d.get(key) is not None}
        if "resolution" in overrides:
            overrides["resolution"] = int(overrides["resolution"])
        for key in ("aggregation", "defuzzification"):
            if key in overrides:
                overrides[key] = str(overrides[key])
        hold = d.get("hold_previous", False)
        if not isinstance(hold, bool):
            raise ExportError(f"{where}.hold_previous: expected true or false, got {hold!r:.40}")
        if hold:
            overrides["hold_previous"] = True
        return Variable(
            name=str(d["name"]),
            range=(_unjnum(rng[0], f"{where}.range[0]"), _unjnum(rng[1], f"{where}.range[1]")),
            unit=str(d.get("unit", "")),
            terms=tuple(terms),
            description=str(d.get("description", "")),
            default=None if default is None else _unjnum(default, f"{where}.default"),
            **overrides,
        )
    except (KeyError, TypeError, IndexError, AttributeError) as err:
        raise ExportError(f"{where}: malformed variable description ({err!r})") from None


def describe_rulebase(rb: RuleBase) -> dict[str, Any]:
    """The complete, JSON-ready description of a rule base (resolved methods included).

    :func:`rulebase_from_description` turns it back into an equal :class:`RuleBase`.
    """
    methods = {f: getattr(rb.methods, f) for f in rb.methods.__dataclass_fields__}
    return {
        "name": rb.name,
        "description": rb.description,
        "methods": methods,
        "inputs": [_variable_to_json(v) for v in rb.inputs],
        "outputs": [_variable_to_json(v) for v in rb.outputs],
        "rules": [
            {
                "if": _expr_to_json(r.antecedent),
                "then": [[o, t] for o, t in r.consequents],
                "weight": _jnum(r.weight),
                "label": r.label,
                # only where set: artifacts of rule bases without them read as before
                **({"stage": r.stage} if r.stage else {}),
                **({"hedges": [list(h) for h in r.hedges]} if r.hedges else {}),
            }
            for r in rb.rules
        ],
    }


def rulebase_from_description(d: Any, *, where: str = "content.rulebase") -> RuleBase:
    """Rebuild the :class:`RuleBase` of :func:`describe_rulebase` (ExportError if malformed)."""
    if not isinstance(d, dict):
        raise ExportError(f"{where}: expected an object")
    try:
        mdesc = dict(d["methods"])
        known = set(Methods.__dataclass_fields__)
        unknown = sorted(set(mdesc) - known)
        if unknown:
            raise ExportError(
                f"{where}.methods: unknown key(s) {', '.join(unknown)}; known: "
                f"{', '.join(sorted(known))}"
            )
        methods = Methods(**mdesc)
        rules = tuple(
            Rule(
                antecedent=_expr_from_json(r["if"], f"{where}.rules[{i}].if"),
                consequents=tuple((str(o), str(t)) for o, t in r["then"]),
                weight=_unjnum(r.get("weight", 1.0), f"{where}.rules[{i}].weight"),
                label=str(r.get("label", "")),
                stage=int(r.get("stage", 0)),
                hedges=tuple(tuple(str(h) for h in hs) for hs in r.get("hedges", ())),
            )
            for i, r in enumerate(d["rules"])
        )
        return RuleBase(
            name=str(d["name"]),
            inputs=tuple(
                _variable_from_json(v, f"{where}.inputs[{i}]") for i, v in enumerate(d["inputs"])
            ),
            outputs=tuple(
                _variable_from_json(v, f"{where}.outputs[{i}]") for i, v in enumerate(d["outputs"])
            ),
            rules=rules,
            methods=methods,
            description=str(d.get("description", "")),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise ExportError(f"{where}: malformed rule-base description ({err!r})") from None


def mf_breakpoints(variable: Variable) -> list[float]:
    """Abscissae where a variable's membership functions have kinks (table knots go there).

    Corners of ``tri``/``trap``, feet, middles and shoulders of ``s``/``z``/``pi``, plateau ends
    of ``gauss2``; smooth kinds (``gauss``, ``gbell``, sigmoids) have none.
    """
    points: list[float] = []
    for t in variable.terms:
        p = t.params
        if t.kind in ("tri", "trap"):
            points += [float(v) for v in p.values()]
        elif t.kind in ("s", "z"):
            points += [float(p["a"]), float(p["b"]), 0.5 * (float(p["a"]) + float(p["b"]))]
        elif t.kind == "pi":
            a, b, c, d = (float(p[n]) for n in ("a", "b", "c", "d"))
            points += [a, b, c, d, 0.5 * (a + b), 0.5 * (c + d)]
        elif t.kind == "gauss2":
            points += [float(p["mean1"]), float(p["mean2"])]
    return sorted(v for v in points if math.isfinite(v))


# --------------------------------------------------------------------------- table building


def _grid_points(coords: Sequence[np.ndarray]) -> np.ndarray:
    """All combinations of the per-axis coordinates, shape (prod(len), k), C order."""
    mesh = np.meshgrid(*coords, indexing="ij")
    return np.stack([g.ravel() for g in mesh], axis=1) if coords else np.zeros((1, 0))


class _Counter:
    """Wraps the function: batches rows, checks the output, counts evaluations."""

    def __init__(
        self, evaluate: Evaluate, m: int, names: Sequence[str], *, finite: bool = True
    ) -> None:
        self.evaluate = evaluate
        self.m = m
        self.names = names
        self.count = 0
        #: refuse non-finite outputs (a table must); a rule-base artifact carries a formula
        #: term's nan or inf as the engine gives it
        self.finite = finite
        #: rows per call (a stateful engine's batch is one sequence: pass them all at once)
        self.batch_rows = BATCH_ROWS
        #: what a refusal of the engine is called in the message
        self.refused = "cannot tabulate: the engine refused a grid point"

    def __call__(self, X: np.ndarray) -> np.ndarray:
        out = np.empty((X.shape[0], self.m))
        rows = self.batch_rows
        for start in range(0, X.shape[0], rows):
            chunk = X[start : start + rows]
            try:
                y = np.asarray(self.evaluate(chunk), dtype=np.float64)
            except FuzzytuneError as err:
                raise ExportError(f"{self.refused} ({err})") from None
            if y.shape != (chunk.shape[0], self.m):
                raise ExportError(
                    f"cannot tabulate: the function returned shape {y.shape} for "
                    f"{chunk.shape[0]} points, expected ({chunk.shape[0]}, {self.m})"
                )
            if self.finite and not np.all(np.isfinite(y)):
                row = int(np.argwhere(~np.isfinite(y))[0][0])
                at = ", ".join(f"{n}={v:.6g}" for n, v in zip(self.names, chunk[row]))
                raise ExportError(f"cannot tabulate: non-finite output at {at}")
            out[start : start + chunk.shape[0]] = y
            self.count += chunk.shape[0]
        return out


def _abs_error(
    knots: Sequence[np.ndarray], values: np.ndarray, X: np.ndarray, Y: np.ndarray
) -> np.ndarray:
    """|table(X) - Y|, shape (n, m), interpolated in blocks to bound temporary memory."""
    out = np.empty_like(Y)
    for start in range(0, X.shape[0], 1 << 18):
        block = slice(start, start + (1 << 18))
        out[block] = np.abs(runtime.interpolate(knots, values, X[block]) - Y[block])
    return out


def _round_up(x: float, digits: int = 2) -> float:
    """``x`` rounded up to ``digits`` significant digits (a bound to suggest)."""
    if not (math.isfinite(x) and x > 0):
        return x
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.ceil(x / scale * (1 - 1e-12)) * scale


def _initial_knots(lo: float, hi: float, n: int, extra: Sequence[float]) -> np.ndarray:
    knots = np.linspace(lo, hi, max(int(n), 2))
    tol = (hi - lo) * 1e-9
    for b in extra:
        if lo + tol < b < hi - tol and np.min(np.abs(knots - b)) > tol:
            knots = np.sort(np.append(knots, b))
    return knots


def build_table(
    evaluate: Evaluate,
    axes: Sequence[Axis],
    n_outputs: int,
    *,
    max_error: float,
    breakpoints: Sequence[Sequence[float]] | None = None,
    initial_knots: int = 9,
    max_table_points: int = 1_000_000,
    max_check_points: int = 4_000_000,
    n_random: int = 20_000,
    seed: int = 0,
    progress: Progress | None = None,
) -> Table:
    """Tabulate a vectorized function on a refined tensor grid (see the module docstring).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(X) -> Y`` with ``X (n, k)`` float64 in ``axes`` order and ``Y (n, m)``.
    axes : sequence of Axis, length k
        The inputs, with finite ranges.
    n_outputs : int
        ``m``.
    max_error : float
        Bound on the absolute interpolation error, in output units, for every output.
    breakpoints : sequence of k sequences of float, optional
        Known kink abscissae per axis, made knots from the start.
    initial_knots : int
        Uniform knots per axis before refinement.
    max_table_points, max_check_points : int
        Size limits of the table and of the half grid; reaching one raises ExportError.
    n_random : int
        Uniform random check points (twice: refinement set and fresh verification set).
    seed : int
        Seed of the random check points.
    progress : callable, optional
        ``progress(round, knots_per_axis, max_error, evaluations)`` after each refinement
        round (for a progress display).

    Returns
    -------
    Table
    """
    k = len(axes)
    if k < 1:
        raise ExportError("cannot tabulate a function without inputs")
    if not max_error > 0:
        raise ExportError(f"max_error must be > 0, got {max_error!r}")
    names = [a.name for a in axes]
    lo = np.array([float(a.range[0]) for a in axes])
    hi = np.array([float(a.range[1]) for a in axes])
    for ax in axes:
        rlo, rhi = (float(v) for v in ax.range)
        if not (math.isfinite(rlo) and math.isfinite(rhi)):
            raise ExportError(
                f"input {ax.name!r}: range [{rlo:g}, {rhi:g}] is not finite; give a finite table "
                f"range (freeze(..., ranges={{{ax.name!r}: (low, high)}}), CLI --range "
                f"{ax.name}=LOW:HIGH)"
            )
        if not rlo < rhi:
            raise ExportError(f"input {ax.name!r}: range [{rlo:g}, {rhi:g}] needs low < high")
    if n_random < 1:
        raise ExportError(f"n_random must be >= 1, got {n_random!r}")
    fn = _Counter(evaluate, n_outputs, names)
    bps = breakpoints or [[] for _ in axes]
    knots = [_initial_knots(lo[a], hi[a], initial_knots, bps[a]) for a in range(k)]
    start = math.prod(2 * kn.size - 1 for kn in knots)
    if start > max_check_points:
        raise ExportError(
            f"a dense table over {k} inputs needs {start} check points from the start "
            f"(limit {max_check_points}); use fewer initial knots or fewer inputs"
        )
    # Half grid per axis: coordinates (knots and midpoints) and which of them are knots.
    coords = []
    is_knot = []
    for kn in knots:
        c = np.empty(2 * kn.size - 1)
        c[0::2] = kn
        c[1::2] = 0.5 * (kn[:-1] + kn[1:])
        coords.append(c)
        flags = np.zeros(c.size, dtype=bool)
        flags[0::2] = True
        is_knot.append(flags)
    E = fn(_grid_points(coords)).reshape([c.size for c in coords] + [n_outputs])

    rng = np.random.default_rng(seed)
    R = lo + (hi - lo) * rng.random((n_random, k))
    ER = fn(R)
    fresh_seed = seed + 1
    refine_limit = REFINE_FRACTION * max_error
    min_width = (hi - lo) * 2.0**-MAX_HALVINGS
    iterations = 0
    verified = False
    lattice_done = False
    history: list[float] = []
    while True:
        iterations += 1
        knots = [c[f] for c, f in zip(coords, is_knot)]
        values = E[np.ix_(*is_knot)] if k > 1 else E[is_knot[0]]
        P = _grid_points(coords)
        err_grid = _abs_error(knots, values, P, E.reshape(-1, n_outputs))
        err_rand = _abs_error(knots, values, R, ER)
        grid_max = err_grid.max(axis=1).reshape([c.size for c in coords])
        rand_max = err_rand.max(axis=1)
        worst = max(float(grid_max.max()), float(rand_max.max()) if rand_max.size else 0.0)
        history.append(worst)
        if progress is not None:
            progress(iterations, tuple(kn.size for kn in knots), worst, fn.count)
        logger.debug(
            "refinement round %d: table %s, max error %.4g",
            iterations,
            [kn.size for kn in knots],
            worst,
        )
        # Which interval midpoints become knots, per axis. A bad point is blamed on the axes
        # it is a midpoint of whose own 1-D interpolation error (second difference along
        # that axis) is a sizeable share of the largest one there.
        shape = grid_max.shape
        second = np.zeros((k,) + shape)
        for a in range(k):
            Ea = np.moveaxis(E, a, 0)
            d = np.abs(Ea[1:-1:2] - 0.5 * (Ea[0:-2:2] + Ea[2::2])).max(axis=-1)
            np.moveaxis(second[a], a, 0)[1:-1:2] = d
        share = second >= BLAME_SHARE * second.max(axis=0)
        new_knot = [np.zeros(c.size, dtype=bool) for c in coords]
        bad_grid = grid_max > refine_limit
        for a in range(k):
            others = tuple(b for b in range(k) if b != a)
            blamed = bad_grid & share[a]
            flagged = blamed.any(axis=others) if others else blamed
            new_knot[a] |= flagged & ~is_knot[a]
        bad_rand = rand_max > refine_limit
        if bad_rand.any():
            # The containing cell's centre decides which of its axes to refine.
            cells = [
                2
                * np.clip(
                    np.searchsorted(knots[a], R[bad_rand, a], side="right") - 1,
                    0,
                    knots[a].size - 2,
                )
                + 1
                for a in range(k)
            ]
            centre_share = share[(slice(None), *cells)]
            for a in range(k):
                new_knot[a][cells[a][centre_share[a]]] = True
        if not any(f.any() for f in new_knot):
            if verified and lattice_done:
                break
            if verified:
                # Every cell, inside: the points at 1/4 and 3/4 of each interval on every
                # axis (2^k per cell). They join the check set, so the stated max_error is
                # measured over the whole table, not a sample; a bad one refines its cell.
                lattice_done = True
                inner = [
                    np.sort(
                        np.concatenate([kn[:-1] + 0.25 * np.diff(kn), kn[:-1] + 0.75 * np.diff(kn)])
                    )
                    for kn in knots
                ]
                n_inner = math.prod(c.size for c in inner)
                if n_inner > max_check_points:
                    logger.info(
                        "in-cell check skipped: %d points > max_check_points %d",
                        n_inner,
                        max_check_points,
                    )
                    continue
                L = _grid_points(inner)
                EL = fn(L)
                errL = np.abs(runtime.interpolate(knots, values, L) - EL).max(axis=1)
                R = np.concatenate([R, L])
                ER = np.concatenate([ER, EL])
                if float(errL.max()) > max_error:
                    verified = False
                    lattice_done = False
                continue
            # Fresh verification set, drawn after refinement converged.
            fresh = np.random.default_rng(fresh_seed)
            fresh_seed += 1
            R2 = lo + (hi - lo) * fresh.random((n_random, k))
            ER2 = fn(R2)
            err2 = np.abs(runtime.interpolate(knots, values, R2) - ER2).max(axis=1)
            R = np.concatenate([R, R2])
            ER = np.concatenate([ER, ER2])
            if float(err2.max()) <= max_error:
                verified = True
            continue
        verified = False
        # Refuse what cannot converge.
        for a in range(k):
            idx = np.flatnonzero(new_knot[a])
            widths = coords[a][idx + 1] - coords[a][idx - 1]
            if np.any(widths < min_width[a]):
                at = float(coords[a][idx[np.argmin(widths)]])
                raise ExportError(
                    f"cannot reach max error {max_error:g}: the output is discontinuous near "
                    f"{names[a]}={at:.6g} (error {worst:.3g} on an interval of width "
                    f"{float(widths.min()):.2g}); use a smooth defuzzification/MFs or a larger "
                    "bound"
                )
        table_size = math.prod(kn.size + int(f.sum()) for kn, f in zip(knots, new_knot))
        half_size = math.prod(c.size + 2 * int(f.sum()) for c, f in zip(coords, new_knot))
        if table_size > max_table_points or half_size > max_check_points:
            flat = int(np.argmax(grid_max))
            at_index = np.unravel_index(flat, grid_max.shape)
            where = ", ".join(f"{n}={coords[a][at_index[a]]:.6g}" for a, n in enumerate(names))
            stuck = len(history) >= 5 and history[-1] > 0.5 * history[-5]
            # Per refinement round every axis roughly halves its intervals: the error of a
            # smooth output shrinks ~4x, of one with kinks ~2x, of a discontinuous one ~1x.
            shrink = history[-3] / history[-1] if len(history) >= 3 and history[-1] > 0 else 0
            if stuck:
                hint = (
                    "the output looks discontinuous there (the error does not shrink with "
                    "refinement: mom/som/lom/bisector defuzzification or a crisp MF edge?)"
                )
            elif 0 < shrink < 6:
                hint = (
                    f"the error shrank only {shrink:.2g}x over the last two rounds (a smooth "
                    "output shrinks ~16x): the output has kinks or steep ramps whose position "
                    "moves with the other inputs, which a tensor table follows only with very "
                    "many knots"
                )
            else:
                hint = "the output needs a finer table than the limit allows"
            current = math.prod(kn.size for kn in knots)
            reachable = _round_up(worst / REFINE_FRACTION)
            shape_text = "x".join(str(kn.size) for kn in knots)
            if table_size > max_table_points:
                limit_text = f"within {max_table_points} table points"
                larger = "a larger max_table_points, "
            else:  # the half grid (about 2**k times the table) is the binding limit
                limit_text = (
                    f"within {max_check_points} check points (the half grid of the next table)"
                )
                larger = ""
            raise TableSizeError(
                f"cannot reach max error {max_error:g} {limit_text} ({table_size} table points "
                f"needed next, {half_size} check points): error {worst:.3g} at "
                f"{where}; {hint}; what would work: a bound of about {reachable:g} (the "
                f"{shape_text} = {current}-point table reached {worst:.3g}), {larger}or a "
                "smoother output",
                reachable_bound=reachable,
                table_shape=tuple(kn.size for kn in knots),
                error=worst,
            )
        # Insert: a flagged midpoint becomes a knot; its two halves get new midpoints.
        for a in range(k):
            idx = np.flatnonzero(new_knot[a])
            if idx.size == 0:
                continue
            c = coords[a]
            left = 0.5 * (c[idx - 1] + c[idx])
            right = 0.5 * (c[idx] + c[idx + 1])
            new_coords = np.concatenate([left, right])
            order = np.argsort(new_coords)
            new_coords = new_coords[order]
            slab_axes = [coords[b] if b != a else new_coords for b in range(k)]
            slab_shape = [s.size for s in slab_axes] + [n_outputs]
            slab = fn(_grid_points(slab_axes)).reshape(slab_shape)
            pos = np.searchsorted(c, new_coords)
            E = np.insert(E, pos, slab, axis=a)
            coords[a] = np.insert(c, pos, new_coords)
            flags = is_knot[a].copy()
            flags[idx] = True
            is_knot[a] = np.insert(flags, pos, False)

    knots = [c[f] for c, f in zip(coords, is_knot)]
    values = E[np.ix_(*is_knot)] if k > 1 else E[is_knot[0]]
    by_out = np.maximum(err_grid.max(axis=0), err_rand.max(axis=0) if len(R) else 0.0)
    if float(rand_max.max() if rand_max.size else 0.0) >= float(grid_max.max()):
        r = int(np.argmax(rand_max))
        worst_point = R[r]
        worst_output = int(np.argmax(err_rand[r]))
    else:
        flat = int(np.argmax(grid_max))
        worst_point = P[flat]
        worst_output = int(np.argmax(err_grid[flat]))
    n_check = int(P.shape[0] - values[..., 0].size + R.shape[0])
    return Table(
        knots=tuple(knots),
        values=np.ascontiguousarray(values),
        max_error=float(by_out.max()),
        max_error_by_output=tuple(float(v) for v in by_out),
        worst_point=np.array(worst_point, dtype=np.float64),
        worst_output=worst_output,
        n_check=n_check,
        iterations=iterations,
        n_evaluations=fn.count,
    )


# --------------------------------------------------------------------------- writing


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _golden_inputs(axes: Sequence[Axis], table: Table, n: int, seed: int) -> np.ndarray:
    k = len(axes)
    lo = np.array([a.range[0] for a in axes], dtype=np.float64)
    hi = np.array([a.range[1] for a in axes], dtype=np.float64)
    rng = np.random.default_rng(seed + 7919)
    corners = range(1 << k) if k <= 4 else rng.integers(0, 1 << k, 16)
    rows = [np.where([(int(c) >> (k - 1 - a)) & 1 for a in range(k)], hi, lo) for c in corners]
    rows.append(0.5 * (lo + hi))
    rows.append(table.worst_point)
    while len(rows) < n:
        rows.append(lo + (hi - lo) * rng.random(k))
    return np.array(rows, dtype=np.float64)


class _WriteError(ExportError):
    """The artifact could not be written (a full disk, permissions): reported as it is, naming
    the artifact only, and never a reason to try another evaluator."""


def _write_atomic(path: Path, text: str) -> None:
    """Write next to ``path`` then rename, so a reader never sees a half-written artifact."""
    from fuzzytune import _files  # unique O_EXCL temp name, fsync, rename (issue 11)

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _WriteError(f"{path}: artifact: cannot create its folder: {err.strerror}") from None
    _files.atomic_write(path, text.encode("ascii"), what="artifact", error=_WriteError)


def freeze_function(
    evaluate: Evaluate,
    path: str | Path,
    *,
    name: str,
    inputs: Sequence[Axis],
    outputs: Sequence[Axis],
    max_error: float = 0.05,
    out_of_range: str = "clip",
    rulebase: Mapping[str, Any] | None = None,
    breakpoints: Sequence[Sequence[float]] | None = None,
    source: str | Path | None = None,
    engine_name: str = "",
    initial_knots: int = 9,
    max_table_points: int = 1_000_000,
    n_random: int = 20_000,
    n_golden: int = 32,
    seed: int = 0,
    progress: Progress | None = None,
) -> FreezeResult:
    """Freeze any vectorized function of the inputs into an artifact (the core of :func:`freeze`).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(X (n, k)) -> Y (n, m)``, float64, ``inputs``/``outputs`` order.
    path : str or Path
        Artifact to write (written atomically; the parent folder is created).
    name : str
        Controller name.
    inputs, outputs : sequence of Axis
        Variables; input ranges are the table ranges and must be finite.
    max_error : float
        Bound on the table's absolute error against ``evaluate``, in output units.
    out_of_range : {"clip", "error"}
        The runtime's policy for inputs outside the table range.
    rulebase : mapping, optional
        Description stored as ``content.rulebase`` (:func:`describe_rulebase`); ``None``
        when the function is not a rule base.
    breakpoints, initial_knots, max_table_points, n_random, seed
        See :func:`build_table`.
    source : str or Path, optional
        The source file; its SHA-256 is recorded when it exists.
    engine_name : str
        What ``evaluate`` is, for the provenance record.
    n_golden : int
        Golden test vectors stored (at least the corners, the centre and the worst point).
    progress : callable, optional
        Called after each refinement round, see :func:`build_table`.

    Returns
    -------
    FreezeResult
    """
    t0 = time.perf_counter()
    path = Path(path)
    if out_of_range not in runtime.OUT_OF_RANGE_POLICIES:
        raise ExportError(
            f"out_of_range must be one of {', '.join(runtime.OUT_OF_RANGE_POLICIES)}, "
            f"got {out_of_range!r}"
        )
    m = len(outputs)
    table = build_table(
        evaluate,
        inputs,
        m,
        max_error=max_error,
        breakpoints=breakpoints,
        initial_knots=initial_knots,
        max_table_points=max_table_points,
        n_random=n_random,
        seed=seed,
        progress=progress,
    )
    counter = _Counter(evaluate, m, [a.name for a in inputs])
    G = _golden_inputs(inputs, table, n_golden, seed)
    G_engine = counter(G)
    G_table = runtime.interpolate(table.knots, table.values, G)

    source_file = None if source is None else Path(source)
    source_sha = (
        _file_sha256(source_file) if source_file is not None and source_file.is_file() else None
    )
    description = None if rulebase is None else json.loads(json.dumps(dict(rulebase)))
    content: dict[str, Any] = {
        "name": name,
        "inputs": [
            {
                "name": a.name,
                "unit": a.unit,
                "range": [float(kn[0]), float(kn[-1])],
                "knots": [float(v) for v in kn],
            }
            for a, kn in zip(inputs, table.knots)
        ],
        "outputs": [
            {"name": o.name, "unit": o.unit, "range": [float(o.range[0]), float(o.range[1])]}
            for o in outputs
        ],
        "interpolation": "multilinear",
        "out_of_range": out_of_range,
        "table": runtime.encode_table(table.values),
        "accuracy": {
            "metric": "max absolute difference table - engine, in output units, over every "
            "output and check point",
            "max_error": table.max_error,
            "bound": float(max_error),
            "by_output": {o.name: e for o, e in zip(outputs, table.max_error_by_output)},
            "worst_point": {a.name: float(v) for a, v in zip(inputs, table.worst_point)},
            "worst_output": outputs[table.worst_output].name,
            "check_points": table.n_check,
            "check_set": f"half grid (every knot and interval midpoint of every axis) + "
            f"uniform random points (seed {seed} and later)",
            "iterations": table.iterations,
        },
        "golden": {
            "inputs": G.tolist(),
            "engine": G_engine.tolist(),
            "table": G_table.tolist(),
        },
        "rulebase": description,
        "provenance": {
            "fuzzytune_version": __version__,
            "created_utc": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
            "engine": engine_name,
            "source_file": None if source_file is None else str(source_file),
            "source_sha256": source_sha,
            "rulebase_sha256": None if description is None else runtime.content_sha256(description),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "build": {
                "initial_knots": int(initial_knots),
                "n_random": int(n_random),
                "seed": int(seed),
                "refine_fraction": REFINE_FRACTION,
                "evaluations": table.n_evaluations,
            },
        },
    }
    sha = runtime.content_sha256(content)
    doc = {
        "format": runtime.FORMAT_NAME,
        "version": runtime.FORMAT_VERSION,
        "content_sha256": sha,
        "content": content,
    }
    text = json.dumps(doc, indent=1, allow_nan=False, ensure_ascii=True) + "\n"

    # Refuse to write unless the artifact, as the runtime reads it, agrees with the engine.
    try:
        ctrl = runtime.loads(text, source=str(path))
    except ExportError as err:
        raise ExportError(
            f"refusing to write {path}: the artifact does not load back ({err})"
        ) from None
    rng = np.random.default_rng(seed + 104729)
    lo = np.array([a.range[0] for a in inputs], dtype=np.float64)
    hi = np.array([a.range[1] for a in inputs], dtype=np.float64)
    X = lo + (hi - lo) * rng.random((2000, len(inputs)))
    Y = counter(X)
    batch_err = np.abs(ctrl.evaluate(X) - Y).max()
    scalar = np.array([ctrl.evaluate_point(row) for row in X[:200]])
    scalar_err = np.abs(scalar - Y[:200]).max()
    if not (batch_err <= max_error and scalar_err <= max_error):
        raise ExportError(
            f"refusing to write {path}: the artifact's own re-evaluation differs from the engine "
            f"by {max(batch_err, scalar_err):.3g} > {max_error:g} on fresh random points"
        )
    _write_atomic(path, text)
    seconds = time.perf_counter() - t0
    logger.info(
        "froze %s into %s: table %s, max error %.3g (bound %g), %.1f s",
        name,
        path,
        "x".join(str(s) for s in table.values.shape[:-1]),
        table.max_error,
        max_error,
        seconds,
    )
    return FreezeResult(
        path=path,
        content_sha256=sha,
        max_error=table.max_error,
        bound=float(max_error),
        table_shape=tuple(table.values.shape),
        n_check=table.n_check,
        iterations=table.iterations,
        seconds=seconds,
    )


# --------------------------------------------------------------------------- rule-base artifacts

#: Inputs up to which ``evaluator="auto"`` tries a table first (beyond: the rule base itself).
MAX_TABLE_INPUTS = 3
#: Default error bound of a table, relative to each output's range span.
DEFAULT_MAX_ERROR_REL = 1e-3
#: A rule-base artifact agrees with the engine to round-off: it is refused unless within this
#: share of each output's span (``max(1, span)``) on every check point.
RULEBASE_RTOL = 1e-9
#: Random check points of a rule-base artifact (besides the golden vectors).
RULEBASE_CHECK_POINTS = 4000
#: Output-term kinds whose implied sets the engine integrates exactly (piecewise linear).
PIECES_KINDS = ("trap", "tri", "pwl")


def _program(expr: Expr, columns: Mapping[tuple[str, str], int]) -> list[list[Any]]:
    """A rule antecedent in postfix (``frozen._Program``); n-ary and/or keep their order."""
    if isinstance(expr, Is):
        return [["is", columns[(expr.variable, expr.term)]]]
    if isinstance(expr, Not):
        return [*_program(expr.expr, columns), ["not", 0]]
    op = "and" if isinstance(expr, And) else "or"
    items = [step for item in expr.items for step in _program(item, columns)]
    return [*items, [op, len(expr.items)]]


def _output_methods(rb: RuleBase, name: str) -> Methods:
    methods_for = getattr(rb, "methods_for", None)
    return methods_for(name) if callable(methods_for) else rb.methods


def _corners(term: Term) -> list[float]:
    p = term.params
    if term.kind == "tri":
        return [float(p["a"]), float(p["b"]), float(p["b"]), float(p["c"])]
    return [float(p["a"]), float(p["b"]), float(p["c"]), float(p["d"])]


def _rule_output(rb: RuleBase, var: Variable, engine: Any) -> dict[str, Any]:
    """The artifact's description of one output: its mode and the static data it needs."""
    from fuzzytune.rulebase.mf_kinds import evaluate_term

    methods = _output_methods(rb, var.name)
    lo, hi = float(var.range[0]), float(var.range[1])
    base: dict[str, Any] = {
        "name": var.name,
        "unit": var.unit,
        "range": [lo, hi],
        "default": None if var.default is None else float(var.default),
    }
    if var.hold_previous:  # fuzzylite's lock-previous (version 3)
        base["hold_previous"] = True
    index = {t.name: j for j, t in enumerate(var.terms)}
    pairs, acting = _output_pairs(rb, var.name, index)
    if not pairs:
        return {**base, "mode": "none"}
    agg, defuzz, prod = methods.aggregation, methods.defuzzification, methods.implication == "prod"
    used = sorted({t for _, t in pairs})
    by_term = {t: [r for r, tt in pairs if tt == t] for t in used}
    # each (term, rule) entry's conclusion hedges, in the order of by_term's lists
    hedges_by_term = {t: [acting[p] for p, (_, tt) in enumerate(pairs) if tt == t] for t in used}
    if any(acting):
        base["hedges"] = [list(h) for t in used for h in hedges_by_term[t]]
    kinds = {var.terms[t].kind for t in used}
    where = f"output {var.name!r}"
    k = len(rb.inputs)
    engine_mode = (getattr(engine, "modes", {}) or {}).get(var.name, "")
    if engine_mode == "tsukamoto":
        terms_t = []
        for t in used:
            term = var.terms[t]
            params = [float(term.params[p]) for p in runtime.MF_PARAMS[term.kind]]
            terms_t.append({"kind": term.kind, "params": params, "rules": by_term[t]})
        return {**base, "mode": "tsukamoto", "defuzzification": defuzz, "terms": terms_t}
    if kinds <= {"constant", "linear", "formula"}:
        terms_z: list[dict[str, Any]] = []
        for t in used:
            term = var.terms[t]
            if term.kind == "formula":  # its parsed tree, never the text (version 3)
                from fuzzytune.rulebase.expression import parse_formula

                tree = _tree_json(parse_formula(term.formula).tree)
                terms_z.append({"formula": tree, "rules": by_term[t]})
                continue
            if term.kind == "constant":
                coefficients = [0.0] * k + [float(term.params["value"])]
            else:
                coefficients = [float(c) for c in term.coefficients]
            terms_z.append({"coefficients": coefficients, "rules": by_term[t]})
        return {**base, "mode": "sugeno", "defuzzification": defuzz, "terms": terms_z}
    if kinds == {"singleton"}:
        terms_v = [
            {"value": float(var.terms[t].params["value"]), "rules": by_term[t]} for t in used
        ]
        return {
            **base,
            "mode": "singleton",
            "aggregation": agg,
            "defuzzification": defuzz,
            "terms": terms_v,
        }
    methods_part = {
        "implication": methods.implication,
        "aggregation": agg,
        "defuzzification": defuzz,
    }
    if kinds <= set(PIECES_KINDS) and engine_mode != "sampled":
        # (the engine samples piecewise-linear outputs under fuzzylite's norms, mom_first, or
        # without its compiled kernel: then so does the artifact, below); pwl terms as points
        terms: list[dict[str, Any]] = [
            {"points": [[float(x), float(y)] for x, y in var.terms[t].points], "rules": by_term[t]}
            if var.terms[t].kind == "pwl"
            else {"corners": _corners(var.terms[t]), "rules": by_term[t]}
            for t in used
        ]
        return {**base, "mode": "pieces", **methods_part, "terms": terms}
    if engine_mode not in ("sampled", "additive", ""):
        raise ExportError(
            f"{where}: the engine runs its {', '.join(sorted(kinds))} terms in {engine_mode} "
            "mode, which rule-base artifacts do not carry yet (trap/tri terms are exact, the "
            "others sampled); use a table (evaluator table)"
        )
    if agg == "sum" and defuzz == "centroid" and prod and engine_mode == "additive":
        points = int(getattr(_fast(), "_QUADRATURE_POINTS", 20001))
        x = np.linspace(lo, hi, points)
        dx = np.diff(x)
        sets = []
        for t in used:
            y = evaluate_term(var.terms[t], x)
            area = float(np.sum(0.5 * dx * (y[:-1] + y[1:])))
            moment = float(
                np.sum(dx * (x[:-1] * (2 * y[:-1] + y[1:]) + x[1:] * (y[:-1] + 2 * y[1:])))
            )
            sets.append({"rules": by_term[t], "area": area, "moment": moment / 6.0})
        return {**base, "mode": "moments", "sets": sets}
    resolution = int((getattr(engine, "resolutions", {}) or {}).get(var.name) or methods.resolution)
    merge = agg in ("max", "min") or (agg == "sum" and prod)
    if merge:
        groups = [(t, by_term[t]) for t in used]
    else:  # one set per (rule, term) pair, in rule order (the engine's fold order)
        groups = [(t, [r]) for r, t in pairs]
        if any(acting):
            base["hedges"] = [list(h) for h in acting]
    universe = np.linspace(lo, hi, resolution)
    mu = np.array([evaluate_term(var.terms[t], universe) for t, _ in groups])
    return {
        **base,
        "mode": "sampled",
        **methods_part,
        "resolution": resolution,
        "sets": [{"rules": rules} for _, rules in groups],
        "mu": runtime.encode_table(mu),
    }


def _input_term(v: Variable, t: Term) -> dict[str, Any]:
    """An input term of a rule-base artifact: kind and parameters (``frozen.MF_PARAMS``); a
    hedge term is its base's kind and parameters with the ``hedges`` (version 3)."""
    hedges: tuple[str, ...] = ()
    term = t
    if t.kind == "hedge":
        if t.base is None:  # pragma: no cover - the validator refuses it
            raise ExportError(f"input {v.name!r}, term {t.name!r}: a hedge term without 'of'")
        hedges, term = tuple(t.hedges), t.base
    if term.kind not in runtime.MF_PARAMS:
        raise ExportError(
            f"input {v.name!r}, term {t.name!r}: kind {term.kind!r} cannot be carried by a "
            f"rule-base artifact yet (known: {', '.join(runtime.MF_PARAMS)}, hedge)"
        )
    extra: dict[str, Any] = {}
    if term.kind == "function":  # its parsed tree, never the text (docs/frozen.md)
        from fuzzytune.rulebase.expression import parse_formula

        params: list[float] = []
        extra["formula"] = _tree_json(parse_formula(term.formula).tree)
    elif term.kind == "pwl":
        params = [float(c) for point in term.points for c in point]
    else:
        params = [float(term.params[p]) for p in runtime.MF_PARAMS[term.kind]]
    out: dict[str, Any] = {"name": t.name, "kind": term.kind, "params": params, **extra}
    if hedges:
        out["hedges"] = list(hedges)
    return out


def _tree_json(node: Any) -> Any:
    """A parsed formula (``expression`` tuples) as JSON lists; numbers as floats."""
    if isinstance(node, tuple | list):
        return [_tree_json(n) for n in node]
    if isinstance(node, float):
        if not math.isfinite(node):
            raise ExportError(f"a formula constant {node!r} is not finite")
        return node
    return node


def _output_pairs(
    rb: RuleBase, name: str, index: Mapping[str, int]
) -> tuple[list[tuple[int, int]], list[tuple[str, ...]]]:
    """The (rule, term) pairs of an output in rule order and each pair's conclusion hedges
    in the order they act on the degree (as ``engines.outputs.Output._pairs``)."""
    pairs: list[tuple[int, int]] = []
    acting_of: list[tuple[str, ...]] = []
    for r, rule in enumerate(rb.rules):
        acting: tuple[str, ...] = ()
        for k, (o, t) in enumerate(rule.consequents):
            if rule.hedges:  # each conclusion's hedges, right to left, on the degree so far
                acting = acting + tuple(reversed(rule.hedges[k]))
            if o == name:
                pairs.append((r, index[t]))
                acting_of.append(acting)
    return pairs, acting_of


def _fast() -> Any:
    from fuzzytune.engines import fast

    return fast


def rulebase_content(
    rb: RuleBase, ranges: Mapping[str, tuple[float, float]], engine: Any
) -> dict[str, Any]:
    """The evaluator part of a rule-base artifact's ``content`` (inputs, rules, outputs)."""
    for what, value, known in (
        ("and", rb.methods.and_, tuple(runtime.TNORMS)),
        ("or", rb.methods.or_, tuple(runtime.SNORMS)),
    ):
        if value not in known:
            raise ExportError(
                f"methods.{what} = {value!r} cannot be carried by a rule-base artifact yet "
                f"(known: {', '.join(known)}); use a table (evaluator table)"
            )
    columns: dict[tuple[str, str], int] = {}
    inputs = []
    for v in rb.inputs:
        terms = []
        for t in v.terms:
            columns[(v.name, t.name)] = len(columns)
            terms.append(_input_term(v, t))
        lo, hi = ranges[v.name]
        inputs.append({"name": v.name, "unit": v.unit, "range": [lo, hi], "terms": terms})
    staged, at_stage = _stage_content(rb, len(columns), engine) if rb.chained else ({}, {})
    rules = [
        {
            "program": _program(r.antecedent, {**columns, **at_stage.get(r.stage, {})}),
            "weight": float(r.weight),
            **({"stage": r.stage} if r.stage else {}),
        }
        for r in rb.rules
    ]
    return {
        "evaluator": "rulebase",
        "name": rb.name,
        "inputs": inputs,
        "outputs": [_rule_output(rb, v, engine) for v in rb.outputs],
        "and": rb.methods.and_,
        "or": rb.methods.or_,
        "rules": rules,
        **staged,
    }


def _stage_content(
    rb: RuleBase, n_columns: int, engine: Any
) -> tuple[dict[str, Any], dict[int, dict[tuple[str, str], int]]]:
    """The ``degrees`` of a chained rule base's artifact (rules of stage > 0 test outputs),
    and per stage the membership column of each ``(output, term)`` its rules test.

    Degree ``j`` is membership column ``n_columns + j``: the aggregation (``max``/``probor``,
    the engine's) of the firing strengths of the rules of stages below its ``stage`` that
    conclude ``output is term``, which the runtime fills just before the rules of that stage
    run (the meaning of :mod:`fuzzytune.engines.chain`, whose ``flatten`` makes the same
    degrees extra inputs, in the same order).
    """
    from fuzzytune.engines.chain import flatten

    _, flat_degrees = flatten(rb)
    aggregations = getattr(engine, "aggregations", None) or {
        v.name: _output_methods(rb, v.name).aggregation for v in rb.outputs
    }
    order = sorted(range(len(rb.rules)), key=lambda r: rb.rules[r].stage)  # stage, then index
    degrees = []
    at_stage: dict[int, dict[tuple[str, str], int]] = {}
    for j, (out, term, stage, _) in enumerate(flat_degrees):
        at_stage.setdefault(stage, {})[(out, term)] = n_columns + j
        agg = aggregations[out]
        if agg not in ("max", "probor"):
            raise ExportError(
                f"output {out!r} is tested by a rule but aggregates by {agg!r}; a tested "
                "output needs max or probor"
            )
        feeding = [
            r for r in order if rb.rules[r].stage < stage and (out, term) in rb.rules[r].consequents
        ]
        degrees.append({"stage": stage, "rules": feeding, "aggregation": agg})
    return {"degrees": degrees}, at_stage


def _freeze_rulebase(
    rb: RuleBase,
    path: Path,
    *,
    engine: Any,
    axes: Sequence[Axis],
    out_of_range: str,
    source: str | Path | None,
    n_golden: int,
    seed: int,
    reason: str,
) -> FreezeResult:
    """Write a rule-base artifact (version 2) after checking it against the engine."""
    t0 = time.perf_counter()
    ranges = {a.name: (float(a.range[0]), float(a.range[1])) for a in axes}
    content = rulebase_content(rb, ranges, engine)
    k = len(axes)
    lo = np.array([a.range[0] for a in axes], dtype=np.float64)
    hi = np.array([a.range[1] for a in axes], dtype=np.float64)
    rng = np.random.default_rng(seed + 7919)
    corners = range(1 << k) if k <= 4 else rng.integers(0, 1 << k, 16)
    rows = [np.where([(int(c) >> (k - 1 - a)) & 1 for a in range(k)], hi, lo) for c in corners]
    rows.append(0.5 * (lo + hi))
    stateful = _held_output(rb) is not None
    if stateful:  # a sequence of time steps: start at the centre, where rules most likely fire
        rows.insert(0, rows.pop())
    while len(rows) < max(n_golden, len(rows)):
        rows.append(lo + (hi - lo) * rng.random(k))
    G = np.array(rows, dtype=np.float64)
    X = lo + (hi - lo) * np.random.default_rng(seed).random((RULEBASE_CHECK_POINTS, k))
    m = len(rb.outputs)
    counter = _Counter(engine.evaluate_array, m, [a.name for a in axes], finite=False)
    counter.batch_rows = max(len(G), len(X))
    counter.refused = "the engine refused a check point" + (
        " (the golden sequence starts at the centre of the inputs' ranges)" if stateful else ""
    )
    with _quiet_engine(engine, rb.source or rb.name):
        G_engine = counter(G)
        # golden vectors are finite JSON: drop the rows where a formula term gives nan or
        # inf (a stateful sequence is evaluated again without them: its holds may change)
        for _ in range(len(G)):
            finite = np.all(np.isfinite(G_engine), axis=1)
            if finite.all():
                break
            G = G[finite]
            G_engine = counter(G) if len(G) else G_engine[finite]
        if not len(G):
            raise ExportError("every golden vector gives a non-finite output")
        Y = counter(X)
    spans = np.array([float(v.range[1]) - float(v.range[0]) for v in rb.outputs])
    bound = float(RULEBASE_RTOL * max(1.0, float(spans.max())))
    draft = {
        **content,
        "golden": {"inputs": G.tolist(), "engine": G_engine.tolist(), "outputs": G_engine.tolist()},
    }
    # evaluate the artifact's own runtime on the check set before stating anything
    probe = _rule_document(draft, out_of_range, bound, 0.0, rb, source, seed, reason, {})
    try:
        ctrl = runtime.from_document(probe, source=str(path))
    except ExportError as exc:
        raise ExportError(f"refusing to write {path}: the rule-base artifact ({exc})") from None
    G_art = ctrl.evaluate(G)
    T = ctrl.evaluate(X)
    diff = _gap(np.vstack([T, G_art]), np.vstack([Y, G_engine]))
    by_output = diff.max(axis=0)
    tol = RULEBASE_RTOL * np.maximum(spans, 1.0)
    if np.any(by_output > tol):
        j = int(np.argmax(by_output / tol))
        raise ExportError(
            f"refusing to write {path}: the rule-base artifact differs from the engine by "
            f"{by_output[j]:.3g} on output {rb.outputs[j].name!r} (more than round-off, "
            f"{tol[j]:.3g}); please report this"
        )
    draft["golden"]["outputs"] = G_art.tolist()
    max_error = float(diff.max())
    doc = _rule_document(
        draft,
        out_of_range,
        bound,
        max_error,
        rb,
        source,
        seed,
        reason,
        {o.name: float(e) for o, e in zip(rb.outputs, by_output)},
    )
    text = json.dumps(doc, indent=1, allow_nan=False, ensure_ascii=True) + "\n"
    try:
        ctrl = runtime.loads(text, source=str(path))
    except ExportError as exc:
        raise ExportError(
            f"refusing to write {path}: the artifact does not load back ({exc})"
        ) from None
    ctrl.reset()  # a stateful artifact's scalar path is the live one: X's rows in order
    scalar = np.array([ctrl.evaluate_point(row) for row in X[:200].tolist()])
    if not np.all(_gap(scalar, Y[:200]) <= tol):
        raise ExportError(
            f"refusing to write {path}: the artifact's scalar path differs from the engine"
        )
    _write_atomic(path, text)
    seconds = time.perf_counter() - t0
    logger.info("froze %s into %s: rule base (%s), %.1f s", rb.name, path, reason, seconds)
    return FreezeResult(
        path=path,
        content_sha256=doc["content_sha256"],
        max_error=max_error,
        bound=bound,
        table_shape=(),
        n_check=len(X) + len(G),
        iterations=0,
        seconds=seconds,
        evaluator="rulebase",
        reason=reason,
        modes=dict(ctrl.modes),  # type: ignore[attr-defined]
    )


def _gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|a - b|``, 0 where both are the same non-finite value (a formula's nan or inf where
    the engine gives it too), inf where only one is."""
    with np.errstate(invalid="ignore"):
        d = np.abs(a - b)
    same = (np.isnan(a) & np.isnan(b)) | (np.isinf(a) & (a == b))
    return np.where(same, 0.0, np.where(np.isnan(d), np.inf, d))


def _rule_document(
    draft: dict[str, Any],
    out_of_range: str,
    bound: float,
    max_error: float,
    rb: RuleBase,
    source: str | Path | None,
    seed: int,
    reason: str,
    by_output: dict[str, float],
) -> dict[str, Any]:
    source_file = None if source is None else Path(source)
    source_sha = (
        _file_sha256(source_file) if source_file is not None and source_file.is_file() else None
    )
    description = describe_rulebase(rb)
    content = {
        **draft,
        "out_of_range": out_of_range,
        "accuracy": {
            "metric": "max absolute difference artifact - engine, in output units, over every "
            "output and check point",
            "max_error": max_error,
            "bound": bound,
            "by_output": by_output,
            "check_points": RULEBASE_CHECK_POINTS + len(draft["golden"]["inputs"]),
            "check_set": f"the golden vectors + {RULEBASE_CHECK_POINTS} uniform random points "
            f"(seed {seed})",
            "why_rulebase": reason,
        },
        "rulebase": description,
        "provenance": {
            "fuzzytune_version": __version__,
            "created_utc": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
            "engine": "fuzzytune.engines."
            + (
                "chain.ChainEngine"
                if rb.chained
                else ("stateful.StatefulEngine" if _needs_state(rb) else "fast.FastEngine")
            ),
            "source_file": None if source_file is None else source_file.name,
            "source_sha256": source_sha,
            "rulebase_sha256": runtime.content_sha256(description),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
    }
    return {
        "format": runtime.FORMAT_NAME,
        "version": _content_version(content),
        "content_sha256": runtime.content_sha256(content),
        "content": content,
    }


def _content_version(content: Mapping[str, Any]) -> int:
    """2 when the rule-base content uses nothing version 3 added (older runtimes read it),
    else ``frozen.RULEBASE_VERSION``."""
    v3 = content["and"] not in runtime.AND_METHODS or content["or"] not in runtime.OR_METHODS
    v3 = v3 or "degrees" in content  # chained rules (stages)
    v3 = v3 or any(
        t["kind"] not in runtime.MF_KINDS_V2 or "hedges" in t
        for v in content["inputs"]
        for t in v["terms"]
    )
    for out in content["outputs"]:
        v3 = v3 or out["mode"] == "tsukamoto" or "hedges" in out
        v3 = v3 or any("points" in t for t in out.get("terms", ()) if out["mode"] == "pieces")
        v3 = v3 or out.get("implication", "min") not in runtime.IMPLICATIONS
        v3 = v3 or out.get("aggregation", "max") not in runtime.AGGREGATIONS
        v3 = v3 or out.get("defuzzification", "centroid") not in (
            runtime.DEFUZZIFICATIONS + runtime.SUGENO_METHODS + runtime.SINGLETON_METHODS
        )
    # held outputs and Takagi-Sugeno formula terms
    v3 = v3 or any(
        "hold_previous" in out or any("formula" in t for t in out.get("terms", ()))
        for out in content["outputs"]
    )
    return runtime.RULEBASE_VERSION if v3 else 2


def _needs_state(rb: RuleBase) -> bool:
    from fuzzytune.engines.stateful import needs_state

    return bool(needs_state(rb))


def _held_output(rb: RuleBase) -> str | None:
    """The first output with ``hold_previous`` (None: none): a table cannot carry it, since
    it does not know where an output's rules fired (docs/frozen.md)."""
    return next((v.name for v in rb.outputs if v.hold_previous), None)


def _state_engine(rb: RuleBase, engine: Any) -> Any:
    """``engine``, or :class:`~fuzzytune.engines.stateful.StatefulEngine` when ``rb`` needs
    it (``hold_previous`` outputs, formulas reading outputs) and ``engine`` is not one."""
    from fuzzytune.engines.stateful import StatefulEngine, needs_state

    if isinstance(engine, StatefulEngine) or not needs_state(rb):
        return engine
    try:
        return StatefulEngine(rb)
    except FuzzytuneError as err:
        raise ExportError(f"{rb.source or rb.name}: {err}") from None


def _engine(rb: RuleBase) -> Any:
    from fuzzytune.engines import engine_for

    # the one engine choice: ChainEngine (stages), StatefulEngine (hold_previous, formulas
    # reading outputs: evaluate_array's rows are time steps), else FastEngine
    return engine_for(rb)


class _Quiet(logging.Filter):
    """Drops the engine's per-batch warnings while tabulating (summarised once afterwards)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno > logging.WARNING


@contextlib.contextmanager
def _quiet_engine(engine: Any, what: str) -> Iterator[None]:
    inner = getattr(engine, "engine", None)  # StatefulEngine's FastEngine (its stats too)
    loggers = {logging.getLogger(type(e).__module__) for e in (engine, inner) if e is not None}
    quiet = _Quiet()
    for engine_logger in loggers:
        engine_logger.addFilter(quiet)
    try:
        yield
    finally:
        for engine_logger in loggers:
            engine_logger.removeFilter(quiet)
        stats = getattr(engine, "stats", None) or getattr(inner, "stats", None)
        points = getattr(stats, "points", 0)
        for name, count in (getattr(stats, "defaulted", None) or {}).items():
            if count:
                logger.warning(
                    "%s: output %r: the declared default was returned at %d of %d evaluated "
                    "points (no rule fired or an empty aggregate)",
                    what,
                    name,
                    count,
                    points,
                )


def freeze(
    rb: RuleBase,
    path: str | Path,
    *,
    max_error_deg: float | None = None,
    max_error_rel: float = DEFAULT_MAX_ERROR_REL,
    evaluator: str = "auto",
    aggregation: str | None = None,
    defuzzification: str | None = None,
    ranges: Mapping[str, tuple[float, float]] | None = None,
    out_of_range: str | None = None,
    source: str | Path | None = None,
    initial_knots: int = 9,
    max_table_points: int = 1_000_000,
    n_random: int = 20_000,
    n_golden: int = 32,
    seed: int = 0,
    progress: Progress | None = None,
) -> FreezeResult:
    """Freeze a rule base into a verified artifact for :func:`fuzzytune.frozen.load`.

    Parameters
    ----------
    rb : RuleBase
        The rule base.
    path : str or Path
        Artifact to write (JSON, atomically).
    max_error_deg : float, optional
        Bound on the table's absolute error against the live engine, in the output's unit
        (degrees for the vergence ``step``), for every output. Default: ``max_error_rel``.
    max_error_rel : float
        The default bound relative to the output's range span (the smallest span when there
        are several outputs): ``1e-3`` is 0.045 deg on the paper's 45-deg range.
    evaluator : {"auto", "table", "rulebase"}
        ``table``: a lookup table (refused when it cannot meet the bound); ``rulebase``: the
        membership functions and rules themselves, evaluated exactly (the engine's results
        to round-off); ``auto``: a table for up to ``MAX_TABLE_INPUTS`` inputs when it meets
        the bound within ``max_table_points``, else the rule base (``FreezeResult.reason``
        says why).
    aggregation, defuzzification : str, optional
        Overrides of ``rb.methods``; the resolved methods are stored in the artifact.
    ranges : mapping of input name to (low, high), optional
        Table ranges replacing declared ones (needed when a declared range is infinite).
    out_of_range : {"clip", "error"}, optional
        Runtime policy for inputs outside the table; default ``rb.methods.out_of_range``.
    source : str or Path, optional
        The rule file, hashed into the artifact; default ``rb.source``.
    initial_knots, max_table_points, n_random, n_golden, seed, progress
        See :func:`build_table` and :func:`freeze_function`.

    Returns
    -------
    FreezeResult

    Raises
    ------
    ExportError
        The table cannot reach the bound, a range is infinite, or the artifact does not
        reproduce the engine.
    """
    changes = {}
    if aggregation is not None:
        changes["aggregation"] = aggregation
    if defuzzification is not None:
        changes["defuzzification"] = defuzzification
    resolved = rb.with_methods(**changes) if changes else rb
    ranges = dict(ranges or {})
    unknown = sorted(set(ranges) - set(rb.input_names))
    if unknown:
        raise ExportError(
            f"ranges: unknown input(s) {', '.join(unknown)}; inputs: {', '.join(rb.input_names)}"
        )
    engine = _engine(resolved)
    engine = _state_engine(resolved, engine)
    held = _held_output(resolved)
    axes = [
        Axis(v.name, tuple(float(x) for x in ranges.get(v.name, v.range)), v.unit)  # type: ignore[arg-type]
        for v in resolved.inputs
    ]
    outputs = [
        Axis(v.name, (float(v.range[0]), float(v.range[1])), v.unit) for v in resolved.outputs
    ]
    src = source if source is not None else (resolved.source or None)
    where = resolved.source or resolved.name
    if evaluator not in ("auto", "table", "rulebase"):
        raise ExportError(f"evaluator must be auto, table or rulebase, got {evaluator!r}")
    if not (isinstance(max_error_rel, int | float) and 0 < max_error_rel < 1):
        raise ExportError(f"max_error_rel must be a number in (0, 1), got {max_error_rel!r}")
    spans = [o.range[1] - o.range[0] for o in outputs]
    bound = float(max_error_deg) if max_error_deg is not None else max_error_rel * min(spans)
    policy = out_of_range or resolved.methods.out_of_range
    for a in axes:
        if not all(math.isfinite(v) for v in a.range):
            raise ExportError(
                f"{where}: input {a.name!r} has the infinite range {list(a.range)}; give a "
                f"finite one (ranges={{{a.name!r}: (low, high)}}, or --range {a.name}=LOW:HIGH)"
            )
    reason = ""
    if held is not None and evaluator == "table":
        raise ExportError(
            f"{where}: outputs.{held}.hold_previous: a table cannot hold a value (it does not "
            "know where the output's rules fired); use evaluator rulebase or auto"
        )
    if evaluator == "rulebase":
        reason = "asked for (evaluator rulebase)"
    elif held is not None:
        reason = f"outputs.{held}.hold_previous: a held output needs the rule base itself"
    elif evaluator == "auto" and len(axes) > MAX_TABLE_INPUTS:
        reason = f"{len(axes)} inputs: more than {MAX_TABLE_INPUTS}, a table would not fit"
    if reason:
        try:
            return _freeze_rulebase(
                resolved,
                Path(path),
                engine=engine,
                axes=axes,
                out_of_range=policy,
                source=src,
                n_golden=n_golden,
                seed=seed,
                reason=reason,
            )
        except _WriteError:
            raise
        except ExportError as err:
            raise ExportError(f"{where}: {err}") from None
    try:
        with _quiet_engine(engine, resolved.source or resolved.name):
            return freeze_function(
                engine.evaluate_array,
                path,
                name=resolved.name,
                inputs=axes,
                outputs=outputs,
                max_error=bound,
                out_of_range=policy,
                rulebase=describe_rulebase(resolved),
                breakpoints=[mf_breakpoints(v) for v in resolved.inputs],
                source=src,
                engine_name=f"{type(engine).__module__}.{type(engine).__qualname__}",
                initial_knots=initial_knots,
                max_table_points=max_table_points,
                n_random=n_random,
                n_golden=n_golden,
                seed=seed,
                progress=progress,
            )
    except _WriteError:
        raise
    except TableSizeError as err:
        if evaluator == "auto":
            table_failed: ExportError = err
        else:
            raise TableSizeError(
                f"{where}: {err}{_smooth_hint(resolved)}",
                reachable_bound=err.reachable_bound,
                table_shape=err.table_shape,
                error=err.error,
            ) from None
    except ExportError as err:
        if evaluator != "auto" or "refusing to write" in str(err):
            raise ExportError(f"{where}: {err}") from None
        table_failed = err
    reason = f"no table meets the bound {bound:g}: {table_failed}"
    logger.info("%s: %s; freezing the rule base itself", where, reason)
    try:
        return _freeze_rulebase(
            resolved,
            Path(path),
            engine=engine,
            axes=axes,
            out_of_range=policy,
            source=src,
            n_golden=n_golden,
            seed=seed,
            reason=reason,
        )
    except _WriteError:
        raise
    except ExportError as err:
        raise ExportError(f"{where}: {err}") from None


def _has_or(expr: Expr) -> bool:
    if isinstance(expr, Or):
        return True
    if isinstance(expr, Not):
        return _has_or(expr.expr)
    if isinstance(expr, And):
        return any(_has_or(e) for e in expr.items)
    return False


def _smooth_hint(rb: RuleBase) -> str:
    """What in a rule base's methods makes kinks that move with the inputs, and the cure."""
    smooth = {"and_": "prod", "or_": "probor", "implication": "prod", "aggregation": "sum"}
    keys = {"and_": "and", "or_": "or", "implication": "implication", "aggregation": "aggregation"}
    kinky = [f for f in smooth if getattr(rb.methods, f) in ("min", "max")]
    if "or_" in kinky and not any(_has_or(r.antecedent) for r in rb.rules):
        kinky.remove("or_")
    if not kinky:
        return ""
    now = ", ".join(f'{keys[f]} = "{getattr(rb.methods, f)}"' for f in kinky)
    cure = ", ".join(f'{keys[f]} = "{smooth[f]}"' for f in kinky)
    return (
        f"; this rule base's {now} put such kinks wherever two memberships cross: "
        f"{cure} give a smooth output that tabulates far more compactly (a different "
        "controller: re-tune it)"
    )


# --------------------------------------------------------------------------- checking


def check_artifact(
    path: str | Path,
    *,
    points: int = 10_000,
    rulebase: RuleBase | None = None,
    rulefile: str | Path | None = None,
    seed: int | None = None,
) -> CheckResult:
    """Check a whole artifact against the live engine: every table knot, then random points.

    Parameters
    ----------
    path : str or Path
        The artifact (loaded and verified by :func:`fuzzytune.frozen.load`).
    points : int
        Uniform random points over the table range (the scalar path is checked on the first
        1000 of them as well). Every table knot is checked in addition: it must equal the
        engine to within the artifact's stated ``max_error`` (``CheckResult.knots_ok``).
    rulebase : RuleBase, optional
        Compare against this rule base (with the artifact's resolved methods) instead of the
        embedded description.
    rulefile : str or Path, optional
        The file ``rulebase`` came from; its SHA-256 is compared with the recorded one.
    seed : int, optional
        Seed of the points (default: fresh entropy).

    Returns
    -------
    CheckResult
    """
    path = Path(path)
    ctrl = runtime.load(path)
    desc = ctrl.meta["rulebase"]
    if desc is None and rulebase is None:
        raise ExportError(
            f"{path}: content.rulebase: the artifact has no rule-base description; "
            "pass the rule file"
        )
    embedded = rulebase_from_description(desc, where=f"{path}: content.rulebase") if desc else None
    if rulebase is not None:
        rb = rulebase.replace(methods=embedded.methods) if embedded is not None else rulebase
        against = f"rule file {rulefile}" if rulefile else "the given rule base"
    elif embedded is not None:
        rb = embedded
        against = "embedded rule description"
    if rb.input_names != ctrl.input_names or rb.output_names != ctrl.output_names:
        raise ExportError(
            f"{path}: the rule base's variables ({', '.join(rb.input_names)} -> "
            f"{', '.join(rb.output_names)}) do not match the artifact's "
            f"({', '.join(ctrl.input_names)} -> {', '.join(ctrl.output_names)})"
        )
    source_match = None
    if rulefile is not None:
        stored = ctrl.meta["provenance"].get("source_sha256")
        source_match = stored is not None and stored == _file_sha256(Path(rulefile))
    if points < 1:
        raise ExportError(f"points must be >= 1, got {points}")
    engine = _state_engine(rb, _engine(rb))
    rng = np.random.default_rng(seed)
    lo = np.array([r[0] for r in ctrl.input_ranges.values()])
    hi = np.array([r[1] for r in ctrl.input_ranges.values()])
    X = lo + (hi - lo) * rng.random((points, ctrl.n_inputs))
    rules = isinstance(ctrl, runtime.RuleBaseController)
    counter = _Counter(engine.evaluate_array, ctrl.n_outputs, ctrl.input_names, finite=not rules)
    if rules:  # held outputs: the random points are one sequence of time steps
        counter.batch_rows = max(points, 1)
        counter.refused = "the engine refused a check point"
    try:
        with _quiet_engine(engine, str(path)):
            Y = counter(X)
    except ExportError as exc:
        raise ExportError(f"{path}: {exc}") from None
    T = ctrl.evaluate(X)
    err = _gap(T, Y)
    flat = int(np.argmax(err.max(axis=1)))
    n_scalar = min(points, 1000)
    ctrl.reset()  # a stateful artifact's scalar path is the live one, the rows in order
    S = np.array([ctrl.evaluate_point(row) for row in X[:n_scalar]])
    ctrl.reset()
    # every table knot against the live engine: a single edited cell (with its hash
    # recomputed) is caught, which random points and golden vectors would miss
    if isinstance(ctrl, runtime.RuleBaseController):
        # no table: the rules themselves, compared on the random points above
        return CheckResult(
            path=path,
            n_points=points,
            max_error=float(err.max()),
            max_error_by_output={n: float(e) for n, e in zip(ctrl.output_names, err.max(axis=0))},
            worst_point={n: float(v) for n, v in zip(ctrl.input_names, X[flat])},
            stated_max_error=ctrl.max_error,
            bound=float(ctrl.meta["accuracy"]["bound"]),
            scalar_max_error=float(_gap(S, Y[:n_scalar]).max()),
            source_match=source_match,
            against=against,
            clip_counts=ctrl.clip_counts,
        )
    values = ctrl.table
    shape = values.shape[:-1]
    n_knots = int(np.prod(shape))
    knot_err, knot_flat, knot_out = -1.0, 0, 0
    knot_pair = (0.0, 0.0)
    grids = ctrl.knots
    for start in range(0, n_knots, _KNOT_CHUNK):
        kflat = np.arange(start, min(n_knots, start + _KNOT_CHUNK))
        idx = np.unravel_index(kflat, shape)
        K = np.column_stack([grids[a][idx[a]] for a in range(len(grids))])
        try:
            with _quiet_engine(engine, str(path)):
                YK = _Counter(engine.evaluate_array, ctrl.n_outputs, ctrl.input_names)(K)
        except ExportError as exc:
            raise ExportError(f"{path}: {exc}") from None
        TK = values.reshape(-1, ctrl.n_outputs)[kflat]
        dk = np.abs(TK - YK)
        r, c = np.unravel_index(int(np.argmax(dk)), dk.shape)
        if dk[r, c] > knot_err:
            knot_err, knot_flat, knot_out = float(dk[r, c]), int(kflat[r]), int(c)
            knot_pair = (float(TK[r, c]), float(YK[r, c]))
    worst_idx = np.unravel_index(knot_flat, shape)
    return CheckResult(
        path=path,
        n_points=points,
        max_error=float(err.max()),
        max_error_by_output={n: float(e) for n, e in zip(ctrl.output_names, err.max(axis=0))},
        worst_point={n: float(v) for n, v in zip(ctrl.input_names, X[flat])},
        stated_max_error=ctrl.max_error,
        bound=float(ctrl.meta["accuracy"]["bound"]),
        scalar_max_error=float(np.abs(S - Y[:n_scalar]).max()),
        source_match=source_match,
        against=against,
        clip_counts=ctrl.clip_counts,
        n_knots=n_knots,
        knot_max_error=knot_err,
        worst_knot={n: float(grids[a][worst_idx[a]]) for a, n in enumerate(ctrl.input_names)},
        worst_knot_output=ctrl.output_names[knot_out],
        worst_knot_values=knot_pair,
    )
