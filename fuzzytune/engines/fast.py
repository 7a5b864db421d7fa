"""The public Mamdani engine: ``FastEngine`` (N points at once, MATLAB/fuzzylite semantics,
exact where it can be), the one-shot ``evaluate`` and its cache.

Semantics (the paper's vocabulary; MATLAB Fuzzy Logic Toolbox and fuzzylite agree on them):

1. every input term's membership is evaluated once per point (per term, not per rule);
2. each rule's firing strength: ``and`` min|prod, ``or`` max|probor, ``not`` 1 - x, times the
   rule's weight;
3. each rule's implied output set: its consequent term clipped (implication ``min``) or scaled
   (``prod``) by the firing strength;
4. aggregation over ALL rules' implied sets of an output, point by point on the output
   universe: ``max``, ``sum`` (plain, unbounded sum), ``min`` or ``probor``;
5. defuzzification of the aggregated set restricted to the output range: ``centroid``,
   ``bisector``, ``mom``, ``som``, ``lom``.

Where each part lives (one implementation each; ``docs/engine.md`` has the design):

=================================  =====================================================
:mod:`~fuzzytune.engines.firing`   memberships and firing strengths (numpy, vectorised)
:mod:`~fuzzytune.engines.outputs`  per output: the mode, and the dispatch to its code
:mod:`~fuzzytune.engines.additive` ``sum`` + ``centroid`` in closed form (exact)
:mod:`~fuzzytune.engines._kernels` every other exact mode over trap/tri/pwl terms (numba)
:mod:`~fuzzytune.engines.sampled`  the sampled mode and the no-numba fallback (bound: one
                                   sample step)
:mod:`~fuzzytune.engines.live`     the lean path of one live point
:mod:`~fuzzytune.engines.inputs`   accepted inputs, NaN and out-of-range policies
:mod:`~fuzzytune.engines.definitions`  ``MAX_RTOL``, ``TIE_XTOL``: what "maximal" means
=================================  =====================================================

``engine.modes`` names each output's mode (``additive``, ``exact``, ``maxima``,
``quadrature``, ``sampled``, ``none``), ``engine.backends`` what runs it (``numba`` or
``numpy``), ``engine.resolutions`` the samples of a sampled output.

Definitions that need one (``MAX_RTOL`` below):

* "maximal" means ``mu >= (1 - MAX_RTOL) * max(mu)`` (``MAX_RTOL = 1e-12``, above round-off),
  inside segments too (a nearly flat maximum); ``som``/``lom`` are the smallest/largest
  maximal abscissa; ``mom`` is the mean of the maximal set weighted by length (the limit of
  MATLAB's and scikit-fuzzy's mean of maximal samples), where a maximal interval shorter than
  ``TIE_XTOL`` of the range counts as a point; when no interval has length (isolated peaks,
  ties included), ``mom = (som + lom) / 2``.
* ``bisector``: the abscissa splitting the area in two halves; when a zero-membership gap makes
  a whole interval qualify, its midpoint.
* an **empty aggregate** (zero area, or zero maximum) has no defuzzified value: the output's
  declared ``default`` is returned and counted, or :class:`~fuzzytune.errors.EngineError` is
  raised when none is declared. Under ``min`` aggregation the aggregate is the minimum over
  ALL rules of that output, so it is empty as soon as one rule has zero strength or two
  consequent terms do not overlap.

Shapes:

=================  ============  =================================================
name               shape         meaning
=================  ============  =================================================
``X``              (n, k)        inputs in ``rb.input_names`` order, float64
``Y``              (n, m)        outputs in ``rb.output_names`` order, float64
``firing``         (n, n_rules)  firing strengths times weights, in [0, 1]
``universe[o]``    (r,)          ``r = rb.methods.resolution`` output samples
``aggregate[o]``   (n, r)        the aggregated set of output ``o`` on that universe
=================  ============  =================================================
"""

from __future__ import annotations

import contextlib
import logging
import math
import numbers
import os
import threading
import weakref
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.definitions import (
    MAX_RTOL,
    MAX_SAMPLED_RESOLUTION,
    PIECEWISE_LINEAR_KINDS,
    TIE_XTOL,
)
from fuzzytune.engines.firing import Antecedents, MembershipBlocks
from fuzzytune.engines.inputs import InputPolicies, as_array, as_count, from_matrix, to_matrix
from fuzzytune.engines.live import LivePath
from fuzzytune.engines.outputs import Output
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.model import (
    ALL_AGGREGATION_METHODS,
    AND_METHODS,
    DEFUZZIFICATION_METHODS,
    IMPLICATION_METHODS,
    OR_METHODS,
    OUT_OF_RANGE_POLICIES,
    RuleBase,
)

__all__ = [
    "FastEngine",
    "Explanation",
    "evaluate",
    "cached_engine",
    "folded_default_warnings",
    "DefaultWarningCounter",
    "MAX_RTOL",
    "TIE_XTOL",
    "MAX_SAMPLED_RESOLUTION",
    "PIECEWISE_LINEAR_KINDS",
]

logger = logging.getLogger(__name__)

# Rows per chunk of the whole pipeline (firing + defuzzification) for large batches.
_CHUNK_ROWS = 4096


# --------------------------------------------------------------------------------------
# the "declared default" warning, for callers that build many engines
# --------------------------------------------------------------------------------------
class DefaultWarningCounter(logging.Filter):
    """Drops this module's "declared default" records and counts the warnings among them.

    Every engine warns once (then logs at debug level) when it returns an output's declared
    default; a sweep or a tuner builds thousands of engines and reports the count instead.
    """

    def __init__(self) -> None:
        super().__init__()
        self.warnings = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if "declared default" in record.getMessage():
            self.warnings += record.levelno >= logging.WARNING
            return False
        return True


@contextlib.contextmanager
def folded_default_warnings() -> Iterator[DefaultWarningCounter]:
    """Within the block, the engines' "declared default" warnings are counted, not logged.

    Forked worker processes started inside the block inherit the filter (their counts stay
    in those processes).
    """
    counter = DefaultWarningCounter()
    logger.addFilter(counter)
    try:
        yield counter
    finally:
        logger.removeFilter(counter)


# --------------------------------------------------------------------------------------
# result types
# --------------------------------------------------------------------------------------
@dataclass
class Explanation:
    """What happened inside one ``evaluate(..., explain=True)`` call.

    Attributes
    ----------
    rule_labels : tuple of str
        One label per rule (``rules.table[2][3]``, or ``rule 4`` when the rule has none).
    firing : ndarray, shape (n, n_rules)
        Firing strength of each rule at each point (already multiplied by the rule weight).
    universe : dict of str to ndarray, shape (r,)
        Output samples used to show the aggregated set (``rb.methods.resolution`` points).
    aggregate : dict of str to ndarray, shape (n, r)
        The aggregated output set at those samples.
    no_rule_fired : ndarray of bool, shape (n,)
        Points where every rule has zero strength.
    defaulted : dict of str to ndarray of bool, shape (n,)
        Points where the output's declared default was returned (no rule of that output fired,
        or its aggregate was empty).
    clipped : dict of str to int
        How many values of each input were outside its range and clipped.
    """

    rule_labels: tuple[str, ...]
    firing: FloatArray
    universe: dict[str, FloatArray]
    aggregate: dict[str, FloatArray]
    no_rule_fired: np.ndarray
    defaulted: dict[str, np.ndarray]
    clipped: dict[str, int]

    def fired(self, row: int = 0, *, threshold: float = 0.0) -> list[tuple[str, float]]:
        """Rules with strength above ``threshold`` at ``row``, strongest first."""
        strengths = self.firing[row]
        order = np.argsort(-strengths, kind="stable")
        return [
            (self.rule_labels[i], float(strengths[i])) for i in order if strengths[i] > threshold
        ]


@dataclass
class EngineStats:
    """Counters accumulated over the life of one engine (reset with :meth:`reset`)."""

    points: int = 0
    clipped: dict[str, int] = field(default_factory=dict)
    defaulted: dict[str, int] = field(default_factory=dict)

    def reset(self) -> None:
        """Zero every counter."""
        self.points = 0
        self.clipped = dict.fromkeys(self.clipped, 0)
        self.defaulted = dict.fromkeys(self.defaulted, 0)


# --------------------------------------------------------------------------------------
# the engine
# --------------------------------------------------------------------------------------
def _check_choice(what: str, value: str, known: tuple[str, ...]) -> str:
    if value not in known:
        raise EngineError(f"unknown {what} {value!r}; known: {', '.join(sorted(known))}")
    return value


class FastEngine:
    """Vectorized Mamdani evaluator of a :class:`~fuzzytune.rulebase.model.RuleBase`.

    Parameters
    ----------
    rb : RuleBase
        The rule base (its ``methods`` give AND, OR, implication, aggregation,
        defuzzification, resolution and the out-of-range policy).
    aggregation, defuzzification : str, optional
        Overrides, for every output, of its methods (``rb.methods_for(output)``: the rule
        base's with that output's own overrides); for method sweeps.
    compiled : bool, default True
        Let the compiled kernel (numba) run the exact modes of trap/tri/pwl outputs (see
        :attr:`backends`); False samples them instead, with the no-numba fallback
        (:mod:`fuzzytune.engines.sampled`: bound one sample step), as happens without numba
        installed or with ``FUZZYTUNE_NO_NUMBA=1``.
    threads : int, default 1
        Threads for the compiled kernels on large batches (they release the GIL; rows are
        split in contiguous blocks, so results do not depend on it); 0 = every core. Keep 1
        inside worker processes that already use every core (sweeps, tuning).
    max_error : float, optional
        Largest error accepted from the sampled mode (output units): sampled outputs (no
        exact mode, or the fallback; see :attr:`modes`) use the resolution this needs (the
        mode's stated bound is one sample step), at least the output's own resolution; see
        :attr:`resolutions`. Exact modes ignore it.

    Notes
    -----
    Construction is linear in the number of rules and does no sampling unless a sampled
    mode needs it (then once, lazily). The engine holds no per-call state except the
    counters in :attr:`stats`.

    Examples
    --------
    >>> from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable
    >>> x = Variable("x", (0.0, 1.0), terms=(Term("lo", "tri", {"a": 0, "b": 0, "c": 1}),
    ...                                    Term("hi", "tri", {"a": 0, "b": 1, "c": 1})))
    >>> y = Variable("y", (0.0, 10.0), terms=(Term("s", "tri", {"a": 0, "b": 0, "c": 10}),
    ...                                     Term("b", "tri", {"a": 0, "b": 10, "c": 10})))
    >>> rb = RuleBase("demo", (x,), (y,), (Rule(Is("x", "lo"), (("y", "s"),)),
    ...                                   Rule(Is("x", "hi"), (("y", "b"),))))
    >>> round(FastEngine(rb).evaluate({"x": 1.0})["y"], 6)
    6.666667
    """

    def __init__(
        self,
        rb: RuleBase,
        *,
        aggregation: str | None = None,
        defuzzification: str | None = None,
        compiled: bool = True,
        threads: int = 1,
        max_error: float | None = None,
    ) -> None:
        m = rb.methods
        if max_error is not None and not (
            isinstance(max_error, numbers.Real)
            and not isinstance(max_error, (bool, np.bool_))
            and math.isfinite(max_error)
            and max_error > 0
        ):
            raise EngineError(f"max_error must be a positive number, got {max_error!r}")
        n_threads = as_count("threads", threads, hint=" (0 = all cores)")
        self.threads = n_threads or (os.cpu_count() or 1)
        max_error = None if max_error is None else float(max_error)
        _check_choice("AND method", m.and_, AND_METHODS)
        _check_choice("OR method", m.or_, OR_METHODS)
        _check_choice("implication", m.implication, IMPLICATION_METHODS)
        _check_choice("out_of_range policy", m.out_of_range, OUT_OF_RANGE_POLICIES)
        self.aggregation = _check_choice(
            "aggregation", aggregation or m.aggregation, ALL_AGGREGATION_METHODS
        )
        self.defuzzification = _check_choice(
            "defuzzification", defuzzification or m.defuzzification, DEFUZZIFICATION_METHODS
        )
        if not rb.inputs:
            raise EngineError(f"rule base {rb.name!r} has no inputs")
        if not rb.outputs:
            raise EngineError(f"rule base {rb.name!r} has no outputs")
        if m.resolution < 2:
            raise EngineError(f"resolution must be >= 2, got {m.resolution}")
        self.rb = rb
        self.input_names = rb.input_names
        self.output_names = rb.output_names
        self._policies = InputPolicies(
            rb.input_names,
            np.array([float(v.range[0]) for v in rb.inputs]),
            np.array([float(v.range[1]) for v in rb.inputs]),
            m.out_of_range == "error",
        )
        self._memberships = MembershipBlocks(rb.inputs)
        self._antecedents = Antecedents(rb, self._memberships.column, self._memberships.n_terms)
        # per output: its own methods (rb.methods_for), unless this engine overrides them
        self._outputs = []
        for o, var in enumerate(rb.outputs):
            own = rb.methods_for(var.name)
            agg = _check_choice(
                "aggregation", aggregation or own.aggregation, ALL_AGGREGATION_METHODS
            )
            defuzz = _check_choice(
                "defuzzification", defuzzification or own.defuzzification, DEFUZZIFICATION_METHODS
            )
            if own.resolution < 2:
                raise EngineError(
                    f"output {var.name!r}: resolution must be >= 2, got {own.resolution}"
                )
            self._outputs.append(Output(rb, var, o, agg, defuzz, compiled, self.threads, max_error))
        self.rule_labels = tuple(rule.label or f"rule {r}" for r, rule in enumerate(rb.rules))
        self._warned: set[str] = set()
        self.stats = EngineStats(
            clipped=dict.fromkeys(self.input_names, 0),
            defaulted=dict.fromkeys(self.output_names, 0),
        )
        self._point = LivePath(
            rb,
            self._memberships.column,
            self._antecedents,
            self._outputs,
            self.firing,
            self._lean_default,
        ).compile_point()

    @property
    def modes(self) -> dict[str, str]:
        """How each output is defuzzified: ``additive``, ``exact``, ``maxima``,
        ``quadrature``, ``sugeno``, ``singleton``, ``sampled`` or ``none`` (no rule reaches
        it)."""
        return {o.name: o.mode for o in self._outputs}

    @property
    def resolutions(self) -> dict[str, int | None]:
        """Samples of the output range used by each ``sampled`` output (None otherwise)."""
        return {o.name: o.resolution if o.mode == "sampled" else None for o in self._outputs}

    @property
    def backends(self) -> dict[str, str]:
        """What runs each output's mode: ``numba`` (the compiled kernel of
        :mod:`fuzzytune.engines._kernels`: the exact, maxima and quadrature modes of
        trap/tri/pwl outputs) or ``numpy`` (every other mode)."""
        return {o.name: o.backend for o in self._outputs}

    # -- one live point -----------------------------------------------------------------
    def _lean_default(self, out: Output, none_fired: bool) -> float:
        """The declared default of ``out`` for one live point with an empty aggregate, counted
        and logged as in the batch (:meth:`_count_defaults`)."""
        assert out.default is not None  # the caller checks
        self._count_defaults(out, 1, 1, int(none_fired))
        return out.default

    def _count_defaults(self, out: Output, rows: int, n: int, rows_none: int) -> None:
        """Count ``rows`` of ``n`` points that returned ``out``'s default and log it: a warning
        once per engine and output (the tuner evaluates millions of points), then at debug
        level; every occurrence is counted in ``self.stats``."""
        self.stats.defaulted[out.name] += rows
        log = logger.debug if out.name in self._warned else logger.warning
        self._warned.add(out.name)
        log(
            "output %r: %d of %d points had an empty aggregate (%d with no rule fired);"
            " returned the declared default %g (counted in engine.stats.defaulted)",
            out.name,
            rows,
            n,
            rows_none,
            out.default,
        )

    def step(self, **inputs: float) -> float:
        """One live point by input name -> the single output (the controller's call).

        ``engine.step(zncc=0.62, depth=1.3) -> float``: the same value as
        ``evaluate({...})[name]`` through a lean path (no batch bookkeeping); the policies
        (NaN/inf refused, out-of-range clipped or refused, empty aggregate -> declared
        default) are the same. Raises :class:`~fuzzytune.errors.EngineError` for a rule
        base with several outputs (use :meth:`evaluate`), a missing or unknown name, or a
        non-number.
        """
        if len(self._outputs) != 1:
            raise EngineError(
                f"step() returns one output but {self._where()} has {len(self._outputs)} "
                f"({', '.join(self.output_names)}); use evaluate()"
            )
        values = self._lean_values(inputs)
        if values is not None:
            out = self._point(values)
            if out is not None:
                self.stats.points += 1
                return out[0]
        return self.evaluate(dict(inputs))[self.output_names[0]]

    def _lean_values(self, inputs: Mapping[str, Any]) -> list[float] | None:
        """The input values in order when the lean path applies (every name once, plain
        finite numbers inside their ranges), else None (the full path decides)."""
        if len(inputs) != len(self.input_names):
            return None
        try:
            values = [inputs[n] for n in self.input_names]
        except KeyError:
            return None
        for v, lo, hi in zip(values, self._policies.lo_list, self._policies.hi_list):
            if not ((type(v) is float or type(v) is int) and lo <= v <= hi):
                return None
        return values

    # -- inputs -----------------------------------------------------------------------
    def _where(self) -> str:
        src = f" ({self.rb.source})" if self.rb.source else ""
        return f"rule base {self.rb.name!r}{src}"

    def firing(self, x: FloatArray) -> FloatArray:
        """Firing strengths, X (n, k) already checked -> (n, n_rules)."""
        return self._antecedents(self._memberships(x))

    def memberships(self, x: FloatArray) -> dict[tuple[str, str], FloatArray]:
        """Input-term memberships, X (n, k) -> {(input, term): (n,)}, each in [0, 1]."""
        m = self._memberships(np.asarray(x, dtype=np.float64))
        return {key: m[:, col] for key, col in self._memberships.column.items()}

    def _run(
        self, x: FloatArray, keep_firing: bool = False
    ) -> tuple[FloatArray, FloatArray | None, np.ndarray, np.ndarray | None]:
        x, clipped = self._policies.apply(x, self._where())
        n = x.shape[0]
        n_out = len(self._outputs)
        if n <= _CHUNK_ROWS:
            firing = self.firing(x)
            results = [out.defuzzify(firing, x) for out in self._outputs]
            values = [r[0] for r in results]
            empties = [r[1] for r in results]
        else:
            parts: list[FloatArray] = []
            chunks = []
            for s in range(0, n, _CHUNK_ROWS):
                f = self.firing(x[s : s + _CHUNK_ROWS])
                chunks.append([out.defuzzify(f, x[s : s + _CHUNK_ROWS]) for out in self._outputs])
                if keep_firing:
                    parts.append(f)
            firing = np.concatenate(parts) if keep_firing else None  # type: ignore[assignment]
            values = [np.concatenate([c[o][0] for c in chunks]) for o in range(n_out)]
            empties = [np.concatenate([c[o][1] for c in chunks]) for o in range(n_out)]
        y = np.empty((n, n_out))
        defaulted = None
        for out in self._outputs:
            value, empty = values[out.index], empties[out.index]
            if empty.any():
                rows = np.flatnonzero(empty)
                none_fired = out.none_fired(self.firing(x[rows]))
                rows_none = int(none_fired.sum())
                if out.default is None:
                    row = int(rows[0])
                    more = f" (and {len(rows) - 1} more rows)" if len(rows) > 1 else ""
                    why = (
                        "no rule fired"
                        if none_fired[0]
                        else f"the {out.aggregation}-aggregated set is empty"
                    )
                    raise EngineError(
                        f"output {out.name!r}: {why} at row {row}{more} and no default is "
                        f"declared in {self._where()} (set outputs.{out.name}.default)"
                    )
                value[rows] = out.default
                if defaulted is None:
                    defaulted = np.zeros((n, n_out), dtype=bool)
                defaulted[:, out.index] = empty
                self._count_defaults(out, len(rows), n, rows_none)
            y[:, out.index] = value
        self.stats.points += n
        if clipped is not self._policies.no_clip and clipped.any():
            for name, count in zip(self.input_names, clipped):
                self.stats.clipped[name] += int(count)
            logger.debug("clipped out-of-range inputs: %s", dict(zip(self.input_names, clipped)))
        return y, firing, clipped, defaulted

    def _to_matrix(self, inputs: object) -> tuple[FloatArray, str, Any]:
        """Inputs in any accepted form -> (X, output form, DataFrame index); see
        :func:`fuzzytune.engines.inputs.to_matrix`."""
        return to_matrix(inputs, self.input_names, self._where())

    def _apply_policies(self, x: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """The input policies on a checked matrix: (X, clipped count per input)."""
        return self._policies.apply(x, self._where())

    def evaluate_array(self, x: FloatArray) -> FloatArray:
        """Hot path: ``X (n, k)`` float64 in ``rb.input_names`` order -> ``Y (n, m)``.

        Policies (NaN/inf, out of range, empty aggregate) apply as in :meth:`evaluate`.
        """
        k = len(self.input_names)
        if not (
            isinstance(x, np.ndarray) and x.dtype == np.float64 and x.ndim == 2 and x.shape[1] == k
        ):
            x = as_array(
                x, self.input_names, f"evaluate_array needs a numeric array of shape (n, {k})"
            )
        return self._run(x)[0]

    def evaluate(self, inputs: object, *, explain: bool = False) -> Any:
        """Evaluate the rule base.

        Parameters
        ----------
        inputs : mapping, ndarray or DataFrame
            ``{name: scalar or (n,) array}`` (scalars broadcast), an ``(n, k)`` array in
            ``rb.input_names`` order, or a DataFrame with those columns (others ignored).
        explain : bool
            Also return an :class:`Explanation`.

        Returns
        -------
        dict or DataFrame, or (that, Explanation)
            ``{output: float}`` for all-scalar mapping input, ``{output: (n,) array}`` for
            arrays, a DataFrame (same index) for a DataFrame.

        Raises
        ------
        EngineError
            Non-finite input (names the input and row), out-of-range input under
            ``out_of_range = "error"``, or an empty aggregate with no declared default.
        """
        if not explain and type(inputs) is dict:
            values = self._lean_values(inputs)
            if values is not None:
                point_y = self._point(values)
                if point_y is not None:
                    self.stats.points += 1
                    return dict(zip(self.output_names, point_y))
        x, form, index = to_matrix(inputs, self.input_names, self._where())
        y, firing, clipped, defaulted = self._run(x, keep_firing=explain)
        result = from_matrix(y, self.output_names, form, index)
        if not explain:
            return result
        assert firing is not None  # _run(keep_firing=True) returns it
        if defaulted is None:
            defaulted = np.zeros(y.shape, dtype=bool)
        explanation = explain_firing(
            self._outputs,
            self.rule_labels,
            firing,
            {name: defaulted[:, o] for o, name in enumerate(self.output_names)},
            {name: int(c) for name, c in zip(self.input_names, clipped)},
        )
        return result, explanation


def explain_firing(
    outputs: Sequence[Any],
    rule_labels: tuple[str, ...],
    firing: FloatArray,
    defaulted: dict[str, np.ndarray],
    clipped: dict[str, int],
) -> Explanation:
    """The :class:`Explanation` of one evaluation: the firing strengths, each output's
    aggregate on its universe (zeros for an output no rule concludes), the rows where no rule
    fired, and the given defaulted rows and clipped-input counts."""
    universe, aggregate = {}, {}
    for out in outputs:
        universe[out.name] = out.universe
        if out.n_pairs:
            aggregate[out.name] = out.aggregate_on_universe(firing)
        else:
            aggregate[out.name] = np.zeros((firing.shape[0], out.resolution))
    return Explanation(
        rule_labels=rule_labels,
        firing=firing,
        universe=universe,
        aggregate=aggregate,
        no_rule_fired=cast(np.ndarray, ~(firing > 0).any(axis=1)),  # 2-D -> 1-D array
        defaulted=defaulted,
        clipped=clipped,
    )


# one-shot evaluate(): built engines by rule-base CONTENT (RuleBase equality), LRU-bounded
_ENGINE_CACHE_SIZE = 32
_engine_cache: OrderedDict[tuple[Any, ...], FastEngine] = OrderedDict()
# identity shortcut in front of it: id(rb) -> (weak reference, parameter snapshot, key). The
# weak reference proves the id still names the same object (ids are reused after garbage
# collection); the snapshot of every term's parameter values proves its (mutable) params
# mappings were not edited since; everything else in a RuleBase is immutable.
_identity_cache: dict[
    int,
    tuple[
        weakref.ref[RuleBase],
        tuple[list[Mapping[str, float]], list[dict[str, float]]],
        tuple[Any, ...],
        weakref.ref[FastEngine],
    ],
] = {}
_cache_lock = threading.Lock()


def _params_of(rb: RuleBase) -> list[Mapping[str, float]]:
    return [t.params for v in rb.inputs + rb.outputs for t in v.terms]


def cached_engine(
    rb: RuleBase, *, aggregation: str | None = None, defuzzification: str | None = None
) -> FastEngine:
    """The engine for ``rb`` (and the method overrides), built once per rule-base content.

    Two equal rule bases (same variables, terms, rules and methods; ``source`` and line
    numbers do not count) share one engine; a rule base that differs in any of those gets
    its own, including one whose terms' ``params`` mappings were edited in place. At most
    ``_ENGINE_CACHE_SIZE`` engines are kept (least recently used dropped first). The
    engines' ``stats`` counters accumulate over every call that shares them.
    """
    methods = (aggregation, defuzzification)
    ident = _identity_cache.get(id(rb))
    if ident is not None and ident[0]() is rb and ident[2] == methods:
        # the engine is weakly held here: alive only while the LRU cache keeps it
        # the params mappings themselves (the same objects while rb is) against copies
        # taken when the engine was built: one C-level list comparison
        live, copies = ident[1]
        engine = ident[3]() if live == copies else None
        if engine is not None:
            return engine
    key = (rb, aggregation, defuzzification)
    with _cache_lock:
        engine = _engine_cache.get(key)
        if engine is not None:
            _engine_cache.move_to_end(key)
    if engine is None:
        engine = FastEngine(rb, aggregation=aggregation, defuzzification=defuzzification)
        with _cache_lock:
            _engine_cache[key] = engine
            while len(_engine_cache) > _ENGINE_CACHE_SIZE:
                _engine_cache.popitem(last=False)
    rid = id(rb)
    try:
        # rid is never rebound here, so the closure sees this value (mypy cannot type a
        # lambda with a default argument as the one-argument callback)
        ref = weakref.ref(rb, lambda _r: _identity_cache.pop(rid, None))
    except TypeError:  # pragma: no cover - a RuleBase subclass without weak references
        return engine
    live = _params_of(rb)
    snapshot = (live, [dict(p) for p in live])
    _identity_cache[rid] = (ref, snapshot, methods, weakref.ref(engine))
    return engine


def evaluate(
    rb: RuleBase,
    inputs: object,
    *,
    explain: bool = False,
    aggregation: str | None = None,
    defuzzification: str | None = None,
) -> Any:
    """One-shot convenience: ``FastEngine(rb, **overrides).evaluate(inputs)``, with the built
    engine cached per rule-base content (:func:`cached_engine`).

    Examples
    --------
    >>> from fuzzytune.rulebase.model import Is, Rule, RuleBase, Term, Variable
    >>> every = Term("any", "trap", {"a": 0, "b": 0, "c": 1, "d": 1})
    >>> x = Variable("x", (0.0, 1.0), terms=(every,))
    >>> y = Variable("y", (0.0, 4.0), terms=(Term("mid", "tri", {"a": 1, "b": 2, "c": 3}),))
    >>> rb = RuleBase("one", (x,), (y,), (Rule(Is("x", "any"), (("y", "mid"),)),))
    >>> evaluate(rb, {"x": 0.5})
    {'y': 2.0}
    """
    engine = cached_engine(rb, aggregation=aggregation, defuzzification=defuzzification)
    return engine.evaluate(inputs, explain=explain)
