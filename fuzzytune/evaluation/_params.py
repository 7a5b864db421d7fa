"""Tuning specs (``*.tune.toml``) and the parameter vector <-> RuleBase mapping.

A tuning spec says what the optimiser may change in a rule base, within which bounds, and
which numbers are tied to others. :class:`ParamMap` turns that into a flat vector ``x``
(what ``scipy.optimize`` sees) and back into a :class:`~fuzzytune.rulebase.model.RuleBase`.

Parameter paths
---------------
=====================================  =====================================================
path                                   what it is
=====================================  =====================================================
``inputs.zncc.terms.low.mean``         one MF parameter (any kind, any field of the kind)
``outputs.step.terms.D.c``             an output trapezoid corner
``outputs.z.terms.l1.coefficients.a``  a linear (Takagi-Sugeno) term's coefficient of input
                                       ``a``; ``...l1.constant`` its constant
``rules[3].step``                      the output term of rule 3 for output ``step``
                                       (integer: index into the output's terms)
``methods.aggregation``                a method (integer: index into the allowed choices)
``methods.defuzzification``            idem
``inputs.level.scale``                 the *gain* of a variable (any input or output; not
                                       matched by MF globs): see *Scaling gains* below
=====================================  =====================================================

Scaling gains
-------------
A classic fuzzy controller works on a normalised universe between an input gain and an
output gain; ``[[tune.free]] param = "inputs.X.scale"`` (or ``"outputs.Y.scale"``) lets the
tuner choose them. A gain ``g`` (a positive number, relative to the rule file as written:
the untuned rule base has ``g = 1``; default bounds ``[0.25, 4]``) is applied after every other
parameter is decoded, as a change of the variable's units: an input with gain ``g`` reads
``g x`` (its range and every location/width parameter divided by ``g``, sigmoid slopes and a
linear output's coefficient of that input multiplied by it); an output with gain ``g`` gives
``g y`` (range, terms, ``default`` and linear coefficients multiplied by ``g``). Bounds, ties
and the order of the other parameters are in the rule file's own units (the normalised
universe), so a tie such as ``a = b - 0.1`` scales with its variable. The tuned file is a
plain rule file (the gains are folded into its numbers).

Glob patterns (``fnmatch``: ``*``, ``?``, ``[...]``) select several MF parameters at once:
``inputs.*.terms.*.mean``.

Constraints (always kept by :meth:`ParamMap.decode`)
----------------------------------------------------
1. *In range*: each free value is clipped to its bounds. Default bounds of a location
   parameter (``mean``, ``center``, trapezoid corners ...) are the variable's range
   (widened to include the current value); of a width (``sigma``, ``width``) a factor 4
   around the current value inside ``(span/1000, span]``; of a slope a factor 4 with its sign.
2. *Ordered within a term*: parameters whose kind requires an order (``a <= b <= c <= d``,
   ``mean1 <= mean2``) are sorted (a ``gauss2`` with ``mean1 > mean2`` in the rule base, MATLAB's
   top-below-1 shape, stays in that order).
3. *Ordered across terms*: in every variable listed in ``ordered`` (default: all), the terms
   with a finite peak (any kind: trap, tri, gauss, gbell, ...; not the s/z/sigmoid
   shoulders) keep the order of their peaks (``MFKind.peak``) in the original rule base.
   Enforced by translation: the term of base rank k is shifted along the universe so that its
   peak becomes the k-th smallest of the candidate's peaks (shape and within-term order are
   kept; a rule base already in order is not changed), then its location parameters are
   clipped to their limits (bounds when free, else the range hull). Peaks of mirrored terms
   are mirrored, so mirror ties survive. If clipping breaks the order again the candidate is
   infeasible.
4. *Ties*: ``target = scale * source + offset`` (a ``[[tune.tie]]``) or a whole term mirrored
   about a point (``[[tune.mirror]]``, e.g. V = -D). Tied parameters are not free. Ties are
   applied before and again after the sorting; a candidate for which the sorting and the ties
   cannot both hold is reported infeasible (``decode(..., check=True)`` says so and the
   objectives penalise it).

The spec file
-------------
::

    [tune]
    objective = "mixed"          # closed-loop | imitation | mixed
    ordered = ["zncc", "depth", "step"]

    [tune.weights]               # for "mixed"
    closed_loop = 1.0
    imitation = 0.5

    [[tune.free]]
    param = "inputs.zncc.terms.*.mean"
    bounds = [0.0, 1.0]          # optional

    [[tune.mirror]]
    term = "outputs.step.terms.V"
    of = "outputs.step.terms.D"
    about = 0.0                  # optional

    [[tune.tie]]
    param = "inputs.depth.terms.far.sigma"
    to = "inputs.depth.terms.near.sigma"
    scale = 1.0                  # optional
    offset = 0.0                 # optional

    [tune.rules]
    consequents = true           # or a list of rule indices

    [tune.methods]
    aggregation = ["sum", "max"]
    defuzzification = ["centroid", "bisector"]

    [tune.coverage]              # optional: keep every input point covered by a rule
    min_firing = 0.01            # 0 = off; absent = automatic (min(0.01, the untuned's))
    points = 2048                # grid points of the check (all inputs together)

    [tune.optimizer]             # defaults for the driver; CLI flags override
    maxiter = 40
    popsize = 10
    seed = 0
    polish = "L-BFGS-B"          # Nelder-Mead | Powell | L-BFGS-B | none
    patience = 8                 # early stop after this many generations without gain
    tol = 0.0

Every problem is one :class:`~fuzzytune.errors.TuneError` line: ``file: key.path: message``.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.errors import TuneError
from fuzzytune.rulebase.mf_kinds import MF_KINDS
from fuzzytune.rulebase.model import (
    AGGREGATION_METHODS,
    DEFUZZIFICATION_METHODS,
    RuleBase,
    Term,
    Variable,
)

__all__ = [
    "OBJECTIVES",
    "POLISH_METHODS",
    "FreeParam",
    "Tie",
    "OptimizerSettings",
    "TuneSpec",
    "ParamMap",
    "load_tune_spec",
    "parse_tune_spec",
    "default_spec",
    "spec_hash",
    "rulebase_hash",
    "round_rulebase",
    "scale_variable",
    "SCALE_BOUNDS",
]

log = logging.getLogger(__name__)

OBJECTIVES = ("closed-loop", "imitation", "mixed")
POLISH_METHODS = ("Nelder-Mead", "Powell", "L-BFGS-B", "none")

# Parameters whose kind requires an order inside one term.
ORDERED_PARAMS: dict[str, tuple[str, ...]] = {
    "trap": ("a", "b", "c", "d"),
    "tri": ("a", "b", "c"),
    "pi": ("a", "b", "c", "d"),
    "s": ("a", "b"),
    "z": ("a", "b"),
    "gauss2": ("mean1", "mean2"),
}
# Location parameters: they move the term along its universe.
LOCATION_PARAMS: dict[str, tuple[str, ...]] = {
    "gauss": ("mean",),
    "gauss2": ("mean1", "mean2"),
    "trap": ("a", "b", "c", "d"),
    "tri": ("a", "b", "c"),
    "pi": ("a", "b", "c", "d"),
    "s": ("a", "b"),
    "z": ("a", "b"),
    "gbell": ("center",),
    "singleton": ("value",),
    "constant": ("value",),
    "sigmoid": ("center",),
    "dsigmoid": ("center1", "center2"),
    "psigmoid": ("center1", "center2"),
}
WIDTH_PARAMS = frozenset({"sigma", "sigma1", "sigma2", "width"})
# Mirror about a point m: target param <- (source param, reflect?) for same-kind terms.
MIRROR_MAP: dict[str, dict[str, tuple[str, bool]]] = {
    "trap": {"a": ("d", True), "b": ("c", True), "c": ("b", True), "d": ("a", True)},
    "pi": {"a": ("d", True), "b": ("c", True), "c": ("b", True), "d": ("a", True)},
    "tri": {"a": ("c", True), "b": ("b", True), "c": ("a", True)},
    "gauss": {"mean": ("mean", True), "sigma": ("sigma", False)},
    "gauss2": {
        "mean1": ("mean2", True),
        "mean2": ("mean1", True),
        "sigma1": ("sigma2", False),
        "sigma2": ("sigma1", False),
    },
    "gbell": {"center": ("center", True), "width": ("width", False), "slope": ("slope", False)},
}

_SPEC_KEYS = {
    "objective",
    "ordered",
    "weights",
    "free",
    "mirror",
    "tie",
    "rules",
    "methods",
    "optimizer",
    "closed_loop",
    "imitation",
    "coverage",
}
_COVERAGE_KEYS = {"min_firing", "points"}
_OPT_KEYS = {"maxiter", "popsize", "seed", "polish", "patience", "tol", "mutation", "recombination"}


@dataclass(frozen=True)
class FreeParam:
    """A free MF parameter selected by a path or glob, with optional bounds."""

    pattern: str
    bounds: tuple[float, float] | None = None


@dataclass(frozen=True)
class Tie:
    """``target = scale * source + offset`` (both full MF parameter paths)."""

    target: str
    source: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class OptimizerSettings:
    """Defaults of the optimiser driver (the CLI and ``tune()`` keywords override them)."""

    maxiter: int = 40
    popsize: int = 10
    seed: int = 0
    polish: str = "L-BFGS-B"
    patience: int = 8
    tol: float = 0.0
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7


@dataclass(frozen=True)
class TuneSpec:
    """What a tuning run may change, and how it is scored.

    Attributes
    ----------
    free : tuple of FreeParam
        Patterns of free MF parameters (empty with ``all_mf=True`` = every MF parameter).
    ties : tuple of Tie
        Scalar ties (mirrors are expanded into ties by :func:`parse_tune_spec`).
    mirrors : tuple of (str, str, float)
        ``(target_term_path, source_term_path, about)`` as declared (expanded lazily because
        the expansion needs the rule base).
    ordered : tuple of str or None
        Variables whose terms keep their order; ``None`` = all variables.
    consequents : bool or tuple of int
        Which rules' consequents may change (``True`` = all, ``False`` = none).
    methods : mapping of str to tuple of str
        ``aggregation`` / ``defuzzification`` -> allowed choices (empty = fixed).
    objective : str
        One of :data:`OBJECTIVES`.
    weights : mapping of str to float
        ``closed_loop`` and ``imitation`` weights of the ``mixed`` objective.
    closed_loop, imitation : mapping
        Extra keyword options passed to the objective builders.
    optimizer : OptimizerSettings
    source : str
        File it was read from, for messages.
    coverage : mapping
        ``[tune.coverage]``: ``min_firing`` (float in [0, 1]: every candidate must fire
        some rule at least this strongly everywhere in the input ranges; ``0`` turns the
        check off; absent = automatic, see :mod:`fuzzytune.evaluation.tune`) and ``points``
        (grid size of the check).
    """

    free: tuple[FreeParam, ...] = ()
    ties: tuple[Tie, ...] = ()
    mirrors: tuple[tuple[str, str, float], ...] = ()
    ordered: tuple[str, ...] | None = None
    consequents: bool | tuple[int, ...] = False
    methods: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    objective: str = "mixed"
    weights: Mapping[str, float] = field(
        default_factory=lambda: {"closed_loop": 1.0, "imitation": 1.0}
    )
    closed_loop: Mapping[str, object] = field(default_factory=dict)
    imitation: Mapping[str, object] = field(default_factory=dict)
    optimizer: OptimizerSettings = OptimizerSettings()
    all_mf: bool = False
    source: str = field(default="", compare=False)
    coverage: Mapping[str, object] = field(default_factory=dict)

    def replace(self, **changes: object) -> TuneSpec:
        """Return a copy with some fields changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        """A JSON-able description (used for the spec hash and the report)."""
        return {
            "free": [[f.pattern, list(f.bounds) if f.bounds else None] for f in self.free],
            "all_mf": self.all_mf,
            "ties": [[t.target, t.source, t.scale, t.offset] for t in self.ties],
            "mirrors": [list(m) for m in self.mirrors],
            "ordered": list(self.ordered) if self.ordered is not None else None,
            "consequents": self.consequents
            if isinstance(self.consequents, bool)
            else list(self.consequents),
            "methods": {k: list(v) for k, v in sorted(self.methods.items())},
            "objective": self.objective,
            "weights": dict(sorted(self.weights.items())),
            "closed_loop": {k: _jsonable(v) for k, v in sorted(self.closed_loop.items())},
            "imitation": {k: _jsonable(v) for k, v in sorted(self.imitation.items())},
            # only when declared: the hashes (and checkpoints) of older specs stay valid
            **(
                {"coverage": {k: _jsonable(v) for k, v in sorted(self.coverage.items())}}
                if self.coverage
                else {}
            ),
        }


def _jsonable(v: object) -> object:
    if isinstance(v, (list, tuple)):
        return [_jsonable(i) for i in v]
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    return str(v)


def default_spec() -> TuneSpec:
    """Every MF parameter free, all variables ordered, methods and rules fixed."""
    return TuneSpec(all_mf=True)


#: Largest tuning spec read (bytes) and deepest nesting of its arrays/tables.
MAX_SPEC_BYTES = 4 * 1024 * 1024
MAX_SPEC_DEPTH = 16


def _fail(source: str, key: str, message: str) -> TuneError:
    where = source or "<tune spec>"
    return TuneError(f"{where}: {key}: {message}" if key else f"{where}: {message}")


def load_tune_spec(path: str | Path) -> TuneSpec:
    """Read and validate a ``*.tune.toml`` file (see the module docstring).

    Raises
    ------
    TuneError
        One line naming the file, the key path and what was expected.
    """
    from fuzzytune import _files

    p = Path(path)
    # Size, file type, encoding (UTF-8, BOM allowed) and nesting depth checked before parsing.
    text = _files.read_text(p, what="tuning spec", max_bytes=MAX_SPEC_BYTES, error=TuneError)
    data = _files.parse_toml(
        text.removeprefix("\ufeff"),
        source=str(p),
        what="tuning spec",
        max_depth=MAX_SPEC_DEPTH,
        error=TuneError,
    )
    return parse_tune_spec(data, source=str(p))


def _num(source: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(source, key, f"expected a finite number, got {value!r}")
    return float(value)


def _int(source: str, key: str, value: object, low: int = 0, high: int = 2**31 - 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        shown = (
            repr(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
        )
        raise _fail(source, key, f"expected an integer >= {low} and <= {high}, got {shown}")
    return int(value)


def _str(source: str, key: str, value: object) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(source, key, f"expected a non-empty string, got {value!r}")
    return value


def _unknown(source: str, prefix: str, table: Mapping[str, object], known: set[str]) -> None:
    import difflib

    for k in table:
        if k not in known:
            near = difflib.get_close_matches(k, sorted(known), n=1)
            hint = (
                f" (did you mean {near[0]!r}?)" if near else f"; known: {', '.join(sorted(known))}"
            )
            raise _fail(source, f"{prefix}{k}", f"unknown key{hint}")


def parse_tune_spec(data: Mapping[str, object], *, source: str = "") -> TuneSpec:
    """Validate a parsed tuning-spec document (the ``[tune]`` table or its parent)."""
    tune = data.get("tune", None)
    if tune is None:
        raise _fail(source, "tune", "missing [tune] table")
    if not isinstance(tune, Mapping):
        raise _fail(source, "tune", "expected a table")
    _unknown(source, "", {k: 0 for k in data if k != "tune"}, set())
    _unknown(source, "tune.", tune, _SPEC_KEYS)

    objective = tune.get("objective", "mixed")
    if objective not in OBJECTIVES:
        raise _fail(
            source, "tune.objective", f"expected one of {', '.join(OBJECTIVES)}, got {objective!r}"
        )

    ordered: tuple[str, ...] | None = None
    if "ordered" in tune:
        raw = tune["ordered"]
        if raw is True:
            ordered = None
        elif raw is False:
            ordered = ()
        elif isinstance(raw, list):
            ordered = tuple(_str(source, f"tune.ordered[{i}]", v) for i, v in enumerate(raw))
        else:
            raise _fail(source, "tune.ordered", f"expected true, false or a list, got {raw!r}")

    weights = {"closed_loop": 1.0, "imitation": 1.0}
    raw_w = tune.get("weights", {})
    if not isinstance(raw_w, Mapping):
        raise _fail(source, "tune.weights", "expected a table")
    _unknown(source, "tune.weights.", raw_w, {"closed_loop", "imitation"})
    for k, v in raw_w.items():
        weights[k] = _num(source, f"tune.weights.{k}", v)
        if weights[k] < 0:
            raise _fail(source, f"tune.weights.{k}", f"expected >= 0, got {v!r}")

    free: list[FreeParam] = []
    raw_free = tune.get("free", [])
    if not isinstance(raw_free, list):
        raise _fail(source, "tune.free", "expected an array of tables [[tune.free]]")
    for i, item in enumerate(raw_free):
        key = f"tune.free[{i}]"
        if isinstance(item, str):
            free.append(FreeParam(item))
            continue
        if not isinstance(item, Mapping):
            raise _fail(source, key, "expected a table or a path string")
        _unknown(source, f"{key}.", item, {"param", "bounds"})
        if "param" not in item:
            raise _fail(source, f"{key}.param", "missing (a parameter path or glob)")
        pattern = _str(source, f"{key}.param", item["param"])
        bounds = None
        if "bounds" in item:
            b = item["bounds"]
            if not isinstance(b, list) or len(b) != 2:
                raise _fail(source, f"{key}.bounds", f"expected [low, high], got {b!r}")
            lo = _num(source, f"{key}.bounds[0]", b[0])
            hi = _num(source, f"{key}.bounds[1]", b[1])
            if not lo < hi:
                raise _fail(source, f"{key}.bounds", f"expected low < high, got {b!r}")
            bounds = (lo, hi)
        free.append(FreeParam(pattern, bounds))

    ties: list[Tie] = []
    raw_ties = tune.get("tie", [])
    if not isinstance(raw_ties, list):
        raise _fail(source, "tune.tie", "expected an array of tables [[tune.tie]]")
    for i, item in enumerate(raw_ties):
        key = f"tune.tie[{i}]"
        if not isinstance(item, Mapping):
            raise _fail(source, key, "expected a table")
        _unknown(source, f"{key}.", item, {"param", "to", "scale", "offset"})
        for req in ("param", "to"):
            if req not in item:
                raise _fail(source, f"{key}.{req}", "missing (a full parameter path)")
        ties.append(
            Tie(
                _str(source, f"{key}.param", item["param"]),
                _str(source, f"{key}.to", item["to"]),
                _num(source, f"{key}.scale", item.get("scale", 1.0)),
                _num(source, f"{key}.offset", item.get("offset", 0.0)),
            )
        )

    mirrors: list[tuple[str, str, float]] = []
    raw_m = tune.get("mirror", [])
    if not isinstance(raw_m, list):
        raise _fail(source, "tune.mirror", "expected an array of tables [[tune.mirror]]")
    for i, item in enumerate(raw_m):
        key = f"tune.mirror[{i}]"
        if not isinstance(item, Mapping):
            raise _fail(source, key, "expected a table")
        _unknown(source, f"{key}.", item, {"term", "of", "about"})
        for req in ("term", "of"):
            if req not in item:
                raise _fail(
                    source, f"{key}.{req}", "missing (a term path such as outputs.step.terms.V)"
                )
        mirrors.append(
            (
                _str(source, f"{key}.term", item["term"]),
                _str(source, f"{key}.of", item["of"]),
                _num(source, f"{key}.about", item.get("about", 0.0)),
            )
        )

    consequents: bool | tuple[int, ...] = False
    raw_r = tune.get("rules", {})
    if not isinstance(raw_r, Mapping):
        raise _fail(source, "tune.rules", "expected a table")
    _unknown(source, "tune.rules.", raw_r, {"consequents"})
    if "consequents" in raw_r:
        c = raw_r["consequents"]
        if isinstance(c, bool):
            consequents = c
        elif isinstance(c, list):
            consequents = tuple(
                _int(source, f"tune.rules.consequents[{i}]", v) for i, v in enumerate(c)
            )
        else:
            raise _fail(
                source, "tune.rules.consequents", f"expected true, false or a list, got {c!r}"
            )

    methods: dict[str, tuple[str, ...]] = {}
    raw_meth = tune.get("methods", {})
    if not isinstance(raw_meth, Mapping):
        raise _fail(source, "tune.methods", "expected a table")
    known_methods = {"aggregation": AGGREGATION_METHODS, "defuzzification": DEFUZZIFICATION_METHODS}
    _unknown(source, "tune.methods.", raw_meth, set(known_methods))
    for k, v in raw_meth.items():
        if not isinstance(v, list) or not v:
            raise _fail(source, f"tune.methods.{k}", f"expected a non-empty list, got {v!r}")
        for j, name in enumerate(v):
            if name not in known_methods[k]:
                raise _fail(
                    source,
                    f"tune.methods.{k}[{j}]",
                    f"unknown {k} {name!r}; known: {', '.join(known_methods[k])}",
                )
        methods[k] = tuple(v)

    opt = OptimizerSettings()
    raw_opt = tune.get("optimizer", {})
    if not isinstance(raw_opt, Mapping):
        raise _fail(source, "tune.optimizer", "expected a table")
    _unknown(source, "tune.optimizer.", raw_opt, _OPT_KEYS)
    changes: dict[str, object] = {}
    # Upper bounds keep the population (popsize x parameters rows) and loops finite.
    for k, high in (("maxiter", 10**6), ("popsize", 10**4), ("patience", 10**6)):
        if k in raw_opt:
            changes[k] = _int(source, f"tune.optimizer.{k}", raw_opt[k], low=1, high=high)
    if "seed" in raw_opt:
        changes["seed"] = _int(source, "tune.optimizer.seed", raw_opt["seed"], high=2**63 - 1)
    if "tol" in raw_opt:
        changes["tol"] = _num(source, "tune.optimizer.tol", raw_opt["tol"])
    if "recombination" in raw_opt:
        changes["recombination"] = _num(
            source, "tune.optimizer.recombination", raw_opt["recombination"]
        )
    if "mutation" in raw_opt:
        m = raw_opt["mutation"]
        if isinstance(m, list) and len(m) == 2:
            changes["mutation"] = (
                _num(source, "tune.optimizer.mutation[0]", m[0]),
                _num(source, "tune.optimizer.mutation[1]", m[1]),
            )
        else:
            changes["mutation"] = (_num(source, "tune.optimizer.mutation", m),) * 2
    if "polish" in raw_opt:
        pol = raw_opt["polish"]
        if pol not in POLISH_METHODS:
            raise _fail(
                source,
                "tune.optimizer.polish",
                f"expected one of {', '.join(POLISH_METHODS)}, got {pol!r}",
            )
        changes["polish"] = pol
    opt = dataclasses.replace(opt, **changes)  # type: ignore[arg-type]

    extra: dict[str, Mapping[str, object]] = {}
    for k in ("closed_loop", "imitation"):
        v = tune.get(k, {})
        if not isinstance(v, Mapping):
            raise _fail(source, f"tune.{k}", "expected a table")
        extra[k] = dict(v)

    coverage: dict[str, object] = {}
    raw_cov = tune.get("coverage", {})
    if not isinstance(raw_cov, Mapping):
        raise _fail(source, "tune.coverage", "expected a table")
    _unknown(source, "tune.coverage.", raw_cov, _COVERAGE_KEYS)
    if "min_firing" in raw_cov:
        mf = _num(source, "tune.coverage.min_firing", raw_cov["min_firing"])
        if not 0.0 <= mf <= 1.0:
            raise _fail(
                source, "tune.coverage.min_firing", f"expected a number in [0, 1], got {mf!r}"
            )
        coverage["min_firing"] = mf
    if "points" in raw_cov:
        coverage["points"] = _int(
            source, "tune.coverage.points", raw_cov["points"], low=8, high=10**7
        )

    return TuneSpec(
        coverage=coverage,
        free=tuple(free),
        ties=tuple(ties),
        mirrors=tuple(mirrors),
        ordered=ordered,
        consequents=consequents,
        methods=methods,
        objective=objective,
        weights=weights,
        closed_loop=extra["closed_loop"],
        imitation=extra["imitation"],
        optimizer=opt,
        all_mf=not free,
        source=source,
    )


def _canonical(obj: object) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _variable_doc(v: Variable) -> list[object]:
    # points, coefficients and per-output methods only when present: older hashes stay
    terms = [
        [t.name, t.kind, dict(sorted(t.params.items()))]
        + ([[list(p) for p in t.points]] if t.points else [])
        + ([list(t.coefficients)] if t.coefficients else [])
        for t in v.terms
    ]
    doc: list[object] = [v.name, list(v.range), terms]
    overrides = {k: getattr(v, k) for k in _OVERRIDES if getattr(v, k) is not None}
    return doc + [overrides] if overrides else doc


def rulebase_hash(rb: RuleBase) -> str:
    """SHA-256 (hex, 16 chars) of a rule base's content (names, terms, rules, methods)."""
    doc = {
        "name": rb.name,
        "methods": dataclasses.asdict(rb.methods),
        "vars": [_variable_doc(v) for v in rb.inputs + rb.outputs],
        "rules": [[repr(r.antecedent), list(map(list, r.consequents)), r.weight] for r in rb.rules],
    }
    return hashlib.sha256(_canonical(doc).encode()).hexdigest()[:16]


def spec_hash(rb: RuleBase, spec: TuneSpec, extra: Mapping[str, object] | None = None) -> str:
    """SHA-256 (hex, 16 chars) identifying a tuning problem: rule base + spec + options.

    Used in checkpoints (a resume refuses a checkpoint of another problem) and reports.
    """
    doc = {"rb": rulebase_hash(rb), "spec": spec.to_dict(), "extra": dict(extra or {})}
    return hashlib.sha256(_canonical(_jsonable_deep(doc)).encode()).hexdigest()[:16]


def _jsonable_deep(obj: object) -> object:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable_deep(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable_deep(v) for v in obj]
    return _jsonable(obj)


# --------------------------------------------------------------------------------------------
# The mapping
# --------------------------------------------------------------------------------------------


_OVERRIDES = ("aggregation", "defuzzification", "resolution")


def _term_numbers(term: Term, input_names: Sequence[str]) -> dict[str, float]:
    """A term's tunable numbers: its params, and a linear term's ``coefficients.<input>`` and
    ``constant`` (pwl points are not tuned)."""
    out = {k: float(v) for k, v in term.params.items()}
    if term.kind == "linear" and len(term.coefficients) == len(input_names) + 1:
        out.update({f"coefficients.{n}": float(c) for n, c in zip(input_names, term.coefficients)})
        out["constant"] = float(term.coefficients[-1])
    return out


def _with_numbers(
    term: Term, vals: Mapping[str, float], prefix: str, inputs: Sequence[str]
) -> Term:
    """``term`` with the numbers ``vals[prefix + name]`` (see :func:`_term_numbers`)."""
    params = {k: float(vals.get(prefix + k, v)) for k, v in term.params.items()}
    if term.kind == "linear" and len(term.coefficients) == len(inputs) + 1:
        names = [f"coefficients.{n}" for n in inputs] + ["constant"]
        coefs = tuple(float(vals.get(prefix + n, c)) for n, c in zip(names, term.coefficients))
        return term.replace(params=params, coefficients=coefs)
    return term.replace(params=params)


def _mf_paths(rb: RuleBase) -> dict[str, tuple[str, int, int, str]]:
    """path -> (section, variable index, term index, param name) for every MF parameter."""
    out: dict[str, tuple[str, int, int, str]] = {}
    for section, variables in (("inputs", rb.inputs), ("outputs", rb.outputs)):
        for vi, var in enumerate(variables):
            for ti, term in enumerate(var.terms):
                names = list(MF_KINDS[term.kind].params if term.kind in MF_KINDS else term.params)
                if term.kind == "linear":
                    names += [n for n in _term_numbers(term, rb.input_names) if n not in names]
                for pname in names:
                    out[f"{section}.{var.name}.terms.{term.name}.{pname}"] = (
                        section,
                        vi,
                        ti,
                        pname,
                    )
    return out


@dataclass(frozen=True)
class _Slot:
    """One entry of the vector x."""

    path: str
    low: float
    high: float
    integer: bool
    choices: tuple[str, ...] = ()


class ParamMap:
    """Flat parameter vector <-> rule base, with bounds, ties and ordering constraints.

    Parameters
    ----------
    rb : RuleBase
        The base rule base (the untuned one). Everything not free keeps its value.
    spec : TuneSpec
        What may change.

    Attributes
    ----------
    names : tuple of str
        Path of each entry of ``x`` (length ``n``).
    bounds : list of (float, float)
        Box bounds, length ``n`` (integer entries: ``(0, n_choices - 1)``).
    integrality : ndarray of bool, shape (n,)
        Which entries are integers (rule consequents, method choices).
    x0 : ndarray, shape (n,)
        The base rule base encoded (``encode(rb)``).
    """

    def __init__(self, rb: RuleBase, spec: TuneSpec) -> None:
        self.rb = rb
        self.spec = spec
        src = spec.source
        # scaling gains: "inputs.X.scale" / "outputs.Y.scale" (module docstring)
        gains: dict[str, tuple[float, float]] = {}
        mf_free = []
        for i, f in enumerate(spec.free):
            if not f.pattern.endswith(".scale"):
                mf_free.append((i, f))
                continue
            hits = [
                f"{section}.{var.name}.scale"
                for section, variables in (("inputs", rb.inputs), ("outputs", rb.outputs))
                for var in variables
                if fnmatch.fnmatchcase(f"{section}.{var.name}.scale", f.pattern)
            ]
            if not hits:
                raise _fail(
                    src,
                    f"tune.free[{i}].param",
                    f"no variable matches {f.pattern!r} (gains look like inputs.NAME.scale)",
                )
            gb = f.bounds if f.bounds is not None else SCALE_BOUNDS
            if not gb[0] > 0:
                raise _fail(
                    src, f"tune.free[{i}].bounds", f"a gain's bounds must be > 0, got {list(gb)}"
                )
            for h in hits:
                var = rb.variable(h.split(".")[1])
                for term in var.terms:
                    if term.kind not in MF_KINDS and term.kind != "pwl":
                        raise _fail(
                            src,
                            f"tune.free[{i}].param",
                            f"{h}: term kind {term.kind} is not scalable",
                        )
                gains[h] = gb
        self._paths = _mf_paths(rb)
        self._base_values = {
            p: _term_numbers(self._term(p), rb.input_names)[i[3]] for p, i in self._paths.items()
        }

        # Ties (explicit + expanded mirrors), validated against the rule base.
        ties: list[Tie] = []
        for i, t in enumerate(spec.ties):
            for end, key in ((t.target, "param"), (t.source, "to")):
                if end not in self._paths:
                    raise _fail(src, f"tune.tie[{i}].{key}", self._no_param(end))
            ties.append(t)
        for i, (target, source, about) in enumerate(spec.mirrors):
            ties.extend(self._expand_mirror(i, target, source, about))
        targets = [t.target for t in ties]
        dup = sorted({t for t in targets if targets.count(t) > 1})
        if dup:
            raise _fail(src, "tune.tie", f"{dup[0]} is tied more than once")
        for t in ties:
            if t.source in targets and t.scale != 0.0:  # scale 0: a constant, source unused
                raise _fail(
                    src,
                    "tune.tie",
                    f"{t.target} is tied to {t.source}, which is itself tied; tie to a free "
                    "or fixed parameter",
                )
        self.ties: tuple[Tie, ...] = tuple(ties)
        tied = set(targets)

        # Free MF parameters.
        chosen: dict[str, tuple[float, float] | None] = {}
        if spec.all_mf:
            for p in self._paths:
                chosen[p] = None
        for i, f in mf_free:
            matched = [p for p in self._paths if fnmatch.fnmatchcase(p, f.pattern)]
            if not matched:
                raise _fail(src, f"tune.free[{i}].param", self._no_param(f.pattern))
            for p in matched:
                chosen[p] = f.bounds if f.bounds is not None else chosen.get(p)
        slots: list[_Slot] = []
        for p, b in chosen.items():
            if p in tied:
                continue
            lo, hi = b if b is not None else self._default_bounds(p)
            v = self._base_values[p]
            if not lo <= v <= hi:
                log.warning("%s: %s = %g lies outside its bounds [%g, %g]", src, p, v, lo, hi)
            slots.append(_Slot(p, lo, hi, False))
        slots += [_Slot(p, lo, hi, False) for p, (lo, hi) in gains.items()]
        self._gains = tuple(gains)

        # Rule consequents.
        if spec.consequents:
            idx = range(len(rb.rules)) if isinstance(spec.consequents, bool) else spec.consequents
            for k in idx:
                if not 0 <= k < len(rb.rules):
                    raise _fail(
                        src,
                        "tune.rules.consequents",
                        f"rule index {k} out of range (the rule base has {len(rb.rules)} rules)",
                    )
                for out_name, _term in rb.rules[k].consequents:
                    names = rb.variable(out_name).term_names
                    slots.append(
                        _Slot(f"rules[{k}].{out_name}", 0.0, len(names) - 1.0, True, names)
                    )
        # Methods.
        for method in ("aggregation", "defuzzification"):
            choices = tuple(spec.methods.get(method, ()))
            if len(choices) > 1:
                slots.append(_Slot(f"methods.{method}", 0.0, len(choices) - 1.0, True, choices))
            elif len(choices) == 1 and getattr(rb.methods, method) != choices[0]:
                log.info("%s: methods.%s fixed to %s", src, method, choices[0])
        self._fixed_methods = {k: v[0] for k, v in spec.methods.items() if len(v) == 1}
        if not slots:
            raise _fail(src, "tune", "nothing to tune: no free parameter, rule or method")
        self._slots = tuple(slots)
        self.names: tuple[str, ...] = tuple(s.path for s in slots)
        self.bounds: list[tuple[float, float]] = [(s.low, s.high) for s in slots]
        self.integrality = np.array([s.integer for s in slots], dtype=bool)

        # Ordering groups: (section, var index) -> list of same-kind term groups in peak order.
        ordered = spec.ordered
        for name in ordered or ():
            try:
                rb.variable(name)
            except KeyError:
                raise _fail(
                    src,
                    "tune.ordered",
                    f"unknown variable {name!r}; known: "
                    + ", ".join(rb.input_names + rb.output_names),
                ) from None
        # (prefix of each member term, kind) in the base order of their peaks, per variable
        self._groups: list[list[tuple[str, str]]] = []
        for section, variables in (("inputs", rb.inputs), ("outputs", rb.outputs)):
            for var in variables:
                if ordered is not None and var.name not in ordered:
                    continue
                members = [
                    ti
                    for ti, term in enumerate(var.terms)
                    if term.kind in LOCATION_PARAMS and math.isfinite(_peak(term))
                ]
                if len(members) > 1:

                    def by_peak(ti: int, var: Variable = var) -> tuple[float, int]:
                        return (_peak(var.terms[ti]), ti)

                    members.sort(key=by_peak)
                    self._groups.append(
                        [
                            (f"{section}.{var.name}.terms.{var.terms[ti].name}", var.terms[ti].kind)
                            for ti in members
                        ]
                    )
        # limits of every location parameter: its bounds when free, else the range hull
        free_bounds = {sl.path: (sl.low, sl.high) for sl in slots if not sl.integer}
        self._loc_limits = {
            path: free_bounds.get(path) or self._default_bounds(path)
            for path, (_s, _v, _t, pname) in self._paths.items()
            if pname in LOCATION_PARAMS.get(self._term(path).kind, ())
        }
        self.x0 = self.encode(rb)
        if self.ties:
            back = self.decode(self.x0)
            if _mf_values(back) != _mf_values(rb):
                log.warning(
                    "%s: the rule base does not satisfy the declared ties/order; the tuner starts "
                    "from its tied version",
                    src or rb.source,
                )

    # -- helpers -----------------------------------------------------------------------------
    def _no_param(self, what: str) -> str:
        sample = ", ".join(list(self._paths)[:3])
        return f"no MF parameter matches {what!r} (paths look like {sample}, ...)"

    def _term(self, path: str) -> Term:
        section, vi, ti, _ = self._paths[path]
        variables = self.rb.inputs if section == "inputs" else self.rb.outputs
        return variables[vi].terms[ti]

    def _variable(self, path: str) -> Variable:
        section, vi, _, _ = self._paths[path]
        return (self.rb.inputs if section == "inputs" else self.rb.outputs)[vi]

    def _default_bounds(self, path: str) -> tuple[float, float]:
        pname = self._paths[path][3]
        var = self._variable(path)
        lo, hi = float(var.range[0]), float(var.range[1])
        span = hi - lo
        v = self._base_values[path]
        kind = self._term(path).kind
        if pname in LOCATION_PARAMS.get(kind, ()):
            return min(lo, v), max(hi, v)
        if pname in WIDTH_PARAMS:
            low = max(span * 1e-3, v / 4.0)
            high = min(span, v * 4.0)
            return (low, high) if low < high else (span * 1e-3, span)
        if pname.startswith("coefficients.") and kind == "linear":
            # output units per input unit: at least the output span over the input's span
            inp = self.rb.variable(pname.split(".", 1)[1])
            scale = span / (float(inp.range[1]) - float(inp.range[0]))
            half = max(3.0 * abs(v), scale)
            return v - half, v + half
        if v > 0:
            return v / 4.0, v * 4.0
        if v < 0:
            return v * 4.0, v / 4.0
        return -1.0, 1.0

    def _expand_mirror(self, i: int, target: str, source: str, about: float) -> list[Tie]:
        src = self.spec.source
        terms = {}
        for key, path in (("term", target), ("of", source)):
            parts = path.split(".")
            if len(parts) != 4 or parts[0] not in ("inputs", "outputs") or parts[2] != "terms":
                raise _fail(
                    src,
                    f"tune.mirror[{i}].{key}",
                    f"expected section.variable.terms.name, got {path!r}",
                )
            first = f"{path}."
            hits = [p for p in self._paths if p.startswith(first)]
            if not hits:
                raise _fail(src, f"tune.mirror[{i}].{key}", f"no term {path!r} in the rule base")
            terms[key] = self._term(hits[0])
        kt, ks = terms["term"].kind, terms["of"].kind
        if kt != ks:
            raise _fail(
                src, f"tune.mirror[{i}]", f"can only mirror terms of one kind, got {kt} and {ks}"
            )
        if kt not in MIRROR_MAP:
            raise _fail(
                src,
                f"tune.mirror[{i}]",
                f"mirroring is not defined for kind {kt}; known: {', '.join(sorted(MIRROR_MAP))}",
            )
        order = MF_KINDS[kt].params
        ties = []
        for tp, (sp, reflect) in MIRROR_MAP[kt].items():
            if target == source:
                # A term symmetric about `about`: the first half of its parameters is free.
                if order.index(tp) < order.index(sp):
                    continue
                if tp == sp:
                    if reflect:  # its centre sits on the mirror point: a fixed value
                        ties.append(Tie(f"{target}.{tp}", f"{source}.{sp}", 0.0, about))
                    continue
            scale, offset = (-1.0, 2.0 * about) if reflect else (1.0, 0.0)
            ties.append(Tie(f"{target}.{tp}", f"{source}.{sp}", scale, offset))
        return ties

    # -- public ------------------------------------------------------------------------------
    @property
    def size(self) -> int:
        """Length of the vector x."""
        return len(self._slots)

    def encode(self, rb: RuleBase) -> FloatArray:
        """The vector x of a rule base of the same structure, shape ``(n,)``."""
        x = np.empty(len(self._slots))
        values = _mf_values(rb)
        for i, s in enumerate(self._slots):
            if s.path.startswith("rules["):
                k = int(s.path[6 : s.path.index("]")])
                out = s.path.split(".", 1)[1]
                term = dict(rb.rules[k].consequents)[out]
                x[i] = float(s.choices.index(term))
            elif s.path.startswith("methods."):
                current = getattr(rb.methods, s.path.split(".", 1)[1])
                x[i] = float(s.choices.index(current)) if current in s.choices else 0.0
            elif s.path in self._gains:
                x[i] = 1.0  # gains are relative to the rule base as written
            else:
                x[i] = values[s.path]
        return x

    def values(self, x: Sequence[float] | FloatArray) -> dict[str, float]:
        """All MF parameter values (path -> value) for a vector x, constraints applied."""
        return self._mf_decode(np.asarray(x, dtype=np.float64))[0]

    def _mf_decode(self, x: FloatArray) -> tuple[dict[str, float], bool]:
        if x.shape != (len(self._slots),):
            raise TuneError(
                f"parameter vector has shape {x.shape}, expected ({len(self._slots)},) "
                f"for {', '.join(self.names[:3])}..."
            )
        vals = dict(self._base_values)
        for s, xi in zip(self._slots, x):
            if not s.integer and s.path not in self._gains:
                vals[s.path] = float(min(max(xi, s.low), s.high))
        self._apply_ties(vals)
        # 2. order within a term
        for p_base, kind in self._term_prefixes():
            names = ORDERED_PARAMS.get(kind)
            if names:
                keys = [f"{p_base}.{n}" for n in names]
                ordered = sorted(vals[k] for k in keys)
                if self._reversed(keys):
                    ordered.reverse()
                for k, v in zip(keys, ordered):
                    vals[k] = v
        # 3. order across terms: translate each term so that its peak becomes the k-th
        #    smallest peak, k its rank in the base rule base; then clip to the limits
        #    (a few passes: clipping at the limits can move a peak again)
        for group in self._groups:
            for _ in range(4):
                peaks = [_peak_of(vals, pre, kind) for pre, kind in group]
                target = sorted(peaks)
                if peaks == target:
                    break
                for (pre, kind), p, q in zip(group, peaks, target):
                    if q == p:
                        continue
                    for pname in LOCATION_PARAMS[kind]:
                        key = f"{pre}.{pname}"
                        lo, hi = self._loc_limits[key]
                        vals[key] = float(min(max(vals[key] + (q - p), lo), hi))
        before = dict(vals)
        self._apply_ties(vals)
        changed = any(abs(vals[k] - before[k]) > 1e-12 * (1 + abs(before[k])) for k in vals)
        feasible = self._is_ordered(vals) if (changed or self._groups) else True
        return vals, feasible

    def _apply_ties(self, vals: dict[str, float]) -> None:
        for t in self.ties:
            vals[t.target] = t.scale * vals[t.source] + t.offset

    def _term_prefixes(self) -> list[tuple[str, str]]:
        seen: dict[str, str] = {}
        for p, (_section, _vi, _ti, _pname) in self._paths.items():
            pre = p.rsplit(".", 1)[0]
            if pre not in seen:
                seen[pre] = self._term(p).kind
        return list(seen.items())

    def _reversed(self, keys: Sequence[str]) -> bool:
        """A gauss2 whose base has mean1 > mean2 (MATLAB's gauss2mf: the halves multiply, the
        top is below 1) keeps that order: sorting would make it another shape."""
        return (
            len(keys) == 2
            and keys[0].endswith(".mean1")
            and self._base_values[keys[0]] > self._base_values[keys[1]]
        )

    def _is_ordered(self, vals: Mapping[str, float]) -> bool:
        for p_base, kind in self._term_prefixes():
            names = ORDERED_PARAMS.get(kind, ())
            keys = [f"{p_base}.{n}" for n in names]
            seq = [vals[k] for k in keys]
            if self._reversed(keys):
                seq.reverse()
            if any(a > b for a, b in zip(seq, seq[1:])):
                return False
        for group in self._groups:
            peaks = [_peak_of(vals, pre, kind) for pre, kind in group]
            if any(a > b + 1e-9 * (1 + abs(b)) for a, b in zip(peaks, peaks[1:])):
                return False
        return True

    def decode(self, x: Sequence[float] | FloatArray) -> RuleBase:
        """The rule base of a vector x (constraints applied; see the module docstring)."""
        return self.decode_checked(x)[0]

    def decode_checked(self, x: Sequence[float] | FloatArray) -> tuple[RuleBase, bool]:
        """``(rule base, feasible)``; infeasible = ties and ordering could not both hold."""
        arr = np.asarray(x, dtype=np.float64)
        vals, feasible = self._mf_decode(arr)
        rb = _with_mf_values(self.rb, vals)
        rules = list(rb.rules)
        methods: dict[str, object] = dict(self._fixed_methods)
        changed_rules = False
        for s, xi in zip(self._slots, arr):
            if not s.integer:
                continue
            j = int(min(max(round(float(xi)), 0), len(s.choices) - 1))
            if s.path.startswith("rules["):
                k = int(s.path[6 : s.path.index("]")])
                out = s.path.split(".", 1)[1]
                cons = tuple((o, s.choices[j] if o == out else t) for o, t in rules[k].consequents)
                rules[k] = dataclasses.replace(rules[k], consequents=cons)  # stage, hedges kept
                changed_rules = True
            else:
                methods[s.path.split(".", 1)[1]] = s.choices[j]
        if changed_rules:
            rb = rb.replace(rules=tuple(rules))
        if methods:
            rb = rb.with_methods(**methods)
        for s, xi in zip(self._slots, arr):
            if s.path in self._gains:
                section, name, _ = s.path.split(".")
                rb = scale_variable(rb, section, name, float(min(max(xi, s.low), s.high)))
        return rb, feasible

    def is_feasible(self, rb: RuleBase) -> bool:
        """Whether a rule base satisfies the order and tie constraints of this map."""
        vals = _mf_values(rb)
        if not self._is_ordered(vals):
            return False
        return all(
            abs(vals[t.target] - (t.scale * vals[t.source] + t.offset))
            <= 1e-9 * (1 + abs(vals[t.target]))
            for t in self.ties
        )

    def describe(self) -> list[dict[str, object]]:
        """One dict per entry of x: path, bounds, integer, choices (for reports)."""
        return [
            {
                "path": s.path,
                "low": s.low,
                "high": s.high,
                "integer": s.integer,
                "choices": list(s.choices),
            }
            for s in self._slots
        ]


#: Default bounds of a scaling gain (``inputs.X.scale``).
SCALE_BOUNDS = (0.25, 4.0)
# MF parameters that a change of units x -> f x divides by f (slopes) or keeps (exponents,
# signs); every other MF parameter is a position or a width and is multiplied by f.
_INVERSE_PARAMS = frozenset({"slope", "slope1", "slope2"})
_UNITLESS_PARAMS = {("gbell", "slope"), ("binary", "direction")}


def _rescaled_term(term: Term, f: float) -> Term:
    """``term`` on a universe whose units are changed by ``x -> f x``."""
    if term.kind == "pwl":
        return dataclasses.replace(term, points=tuple((x * f, y) for x, y in term.points))
    if term.kind == "linear":  # an output value: every coefficient scales with the output
        return dataclasses.replace(term, coefficients=tuple(c * f for c in term.coefficients))
    params = {}
    for k, v in term.params.items():
        if (term.kind, k) in _UNITLESS_PARAMS:
            params[k] = float(v)
        elif k in _INVERSE_PARAMS:
            params[k] = float(v) / f
        else:
            params[k] = float(v) * f
    return dataclasses.replace(term, params=params)


def scale_variable(rb: RuleBase, section: str, name: str, gain: float) -> RuleBase:
    """Apply a scaling gain to one variable (see *Scaling gains* in the module docstring).

    An input with gain ``g`` reads ``g x``; an output with gain ``g`` gives ``g y``.
    """
    if not gain > 0:
        raise TuneError(f"{section}.{name}.scale: a gain must be > 0, got {gain!r}")
    if gain == 1.0:
        return rb
    f = 1.0 / gain if section == "inputs" else gain
    var = rb.variable(name)
    new = dataclasses.replace(
        var,
        range=(float(var.range[0]) * f, float(var.range[1]) * f),
        terms=tuple(_rescaled_term(t, f) for t in var.terms),
    )
    if section == "outputs" and var.default is not None:
        new = dataclasses.replace(new, default=float(var.default) * f)
    if section == "inputs":
        k = rb.input_names.index(name)
        outputs = []
        for out in rb.outputs:
            terms = []
            for t in out.terms:
                if t.kind == "linear" and len(t.coefficients) == len(rb.inputs) + 1:
                    c = list(t.coefficients)
                    c[k] *= gain  # z = c_k (g x_k): the coefficient of a rescaled input
                    t = dataclasses.replace(t, coefficients=tuple(c))
                terms.append(t)
            outputs.append(dataclasses.replace(out, terms=tuple(terms)))
        inputs = tuple(new if v.name == name else v for v in rb.inputs)
        return rb.replace(inputs=inputs, outputs=tuple(outputs))
    return rb.replace(outputs=tuple(new if v.name == name else v for v in rb.outputs))


def _peak(term: Term) -> float:
    try:
        return float(MF_KINDS[term.kind].peak(term.params))
    except (KeyError, TypeError):
        return math.nan


def _peak_of(vals: Mapping[str, float], prefix: str, kind: str) -> float:
    params = {n: vals[f"{prefix}.{n}"] for n in MF_KINDS[kind].params}
    return float(MF_KINDS[kind].peak(params))


def _mf_values(rb: RuleBase) -> dict[str, float]:
    out = {}
    for section, variables in (("inputs", rb.inputs), ("outputs", rb.outputs)):
        for var in variables:
            for term in var.terms:
                for k, v in _term_numbers(term, rb.input_names).items():
                    out[f"{section}.{var.name}.terms.{term.name}.{k}"] = v
    return out


def _with_mf_values(rb: RuleBase, vals: Mapping[str, float]) -> RuleBase:
    def rebuild(section: str, variables: tuple[Variable, ...]) -> tuple[Variable, ...]:
        new_vars = []
        for var in variables:
            terms = []
            for term in var.terms:
                pre = f"{section}.{var.name}.terms.{term.name}."
                terms.append(_with_numbers(term, vals, pre, rb.input_names))
            new_vars.append(dataclasses.replace(var, terms=tuple(terms)))
        return tuple(new_vars)

    return rb.replace(inputs=rebuild("inputs", rb.inputs), outputs=rebuild("outputs", rb.outputs))


def round_rulebase(rb: RuleBase, *, significant: int = 5) -> RuleBase:
    """Round every MF parameter to ``significant`` digits relative to its variable's span.

    Rounding is monotone and odd (``round(-x) == -round(x)``), so order and mirror ties are
    kept. Used before writing a tuned rule file so that it stays readable.
    """

    def rnd(var: Variable, v: float) -> float:
        span = abs(float(var.range[1]) - float(var.range[0])) or 1.0
        digits = max(0, significant - int(math.floor(math.log10(span))) - 1)
        r = round(v, digits)
        return 0.0 if r == 0 else r

    def rnd_coefficients(var: Variable, t: Term) -> tuple[float, ...]:
        # c_i in output units per input unit: rounded as output values over the input's span
        out = []
        for inp, c in zip(rb.inputs, t.coefficients[:-1]):
            ratio = abs(float(inp.range[1]) - float(inp.range[0])) or 1.0
            out.append(rnd(var, float(c) * ratio) / ratio)
        return (*out, rnd(var, float(t.coefficients[-1])))

    def rebuild(variables: tuple[Variable, ...]) -> tuple[Variable, ...]:
        out = []
        for var in variables:
            terms = tuple(
                t.replace(
                    params={k: rnd(var, float(v)) for k, v in t.params.items()},
                    coefficients=(
                        rnd_coefficients(var, t)
                        if t.kind == "linear" and len(t.coefficients) == len(rb.inputs) + 1
                        else t.coefficients
                    ),
                )
                for t in var.terms
            )
            out.append(dataclasses.replace(var, terms=terms))
        return tuple(out)

    return rb.replace(inputs=rebuild(rb.inputs), outputs=rebuild(rb.outputs))
