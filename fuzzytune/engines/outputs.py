"""One output variable: which mode integrates it, and the dispatch to that mode's code.

Modes (``docs/engine.md``, "How it integrates"); each has exactly one implementation:

* ``additive`` - ``sum`` + ``centroid`` with piecewise-linear terms (trap/tri/pwl; any
  implication) or any kind under ``prod``: closed-form moments,
  :mod:`fuzzytune.engines.additive` (numpy, exact).
* ``exact`` / ``maxima`` / ``quadrature`` - every other combination over piecewise-linear
  terms (trap/tri/pwl, each a point list to the kernel):
  the compiled kernel, :mod:`fuzzytune.engines._kernels` (numba, exact to round-off;
  ``quadrature`` = probor centroid/bisector by Gauss-Legendre, exact up to degree 10).
* ``sampled`` - outputs with no exact mode, and the piecewise-linear outputs of the exact modes
  when the kernel cannot run (numba missing, ``FUZZYTUNE_NO_NUMBA=1``, ``compiled=False``):
  :mod:`fuzzytune.engines.sampled` (numpy; stated bound one sample step); also every
  output under fuzzylite's other norms as implication or aggregation (``einstein_product``,
  ``einstein_sum`` ...: :mod:`fuzzytune.rulebase.norms`), which no exact mode has, and every
  ``mom_first`` output (fuzzylite 5/6's first-plateau MeanOfMaximum, sampled as fuzzylite).
* ``sugeno`` / ``singleton`` / ``tsukamoto`` - Takagi-Sugeno (constant/linear terms; wtaver,
  wtsum), singleton (COGS) and Tsukamoto (monotonic membership functions with wtaver, wtsum,
  wtaver_fl6, wtsum_fl6) outputs: weighted sums, :mod:`fuzzytune.engines.weighted` (exact).
* ``none`` - no rule concludes on the output.
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.additive import AdditiveMoments
from fuzzytune.engines.definitions import MAX_SAMPLED_RESOLUTION, PIECEWISE_LINEAR_KINDS
from fuzzytune.engines.firing import term_points
from fuzzytune.engines.sampled import SampledSet
from fuzzytune.engines.weighted import TSUKAMOTO_METHODS, WEIGHTED_MODES, WeightedOutput
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.mf_kinds import MF_KINDS, hedge_function
from fuzzytune.rulebase.model import RuleBase, Variable
from fuzzytune.rulebase.tsukamoto import tsukamoto_problem

__all__ = ["Output", "kernels"]

#: Modes the compiled kernel runs (when numba is available).
KERNEL_MODES = ("exact", "maxima", "quadrature")
# Largest temporary array (elements) per chunk of points; keeps memory flat for huge batches.
_CHUNK_ELEMENTS = 1 << 20
_REDUCEAT = {"max": np.maximum, "min": np.minimum, "sum": np.add}


def kernels() -> Any:
    """The compiled kernels' module, imported on first need (numba takes ~0.3 s to import,
    and a sum/centroid engine never needs it)."""
    from fuzzytune.engines import _kernels as module

    return module


def _tsukamoto_problem(var: Variable, defuzzification: str) -> str:
    """Why ``var``'s terms cannot be Tsukamoto conclusions ("" when they can)."""
    fl6 = defuzzification.endswith("_fl6")
    for term in var.terms:
        problem = tsukamoto_problem(term, float(var.range[0]), float(var.range[1]), fl6)
        if problem is not None:
            return f"term {term.name!r}: {problem}"
    return ""


def _exact_mode(aggregation: str, defuzzification: str) -> str:
    """The exact mode of a piecewise-linear output other than ``additive``."""
    if aggregation in ("max", "min", "sum"):
        return "exact"
    return "maxima" if defuzzification in ("mom", "som", "lom") else "quadrature"


class Output:
    """Everything precomputed for one output variable of a rule base.

    Parameters
    ----------
    rb : RuleBase
    var : Variable
        The output (one of ``rb.outputs``).
    index : int
        Its position in ``rb.outputs``.
    aggregation, defuzzification : str
        The methods in force for this output.
    compiled : bool
        Let the compiled kernel run the exact modes (when numba is available).
    threads : int
        Threads for the kernel on large batches.
    max_error : float, optional
        The sampled mode's requested bound: its resolution follows from it.
    """

    def __init__(
        self,
        rb: RuleBase,
        var: Variable,
        index: int,
        aggregation: str,
        defuzzification: str,
        compiled: bool = True,
        threads: int = 1,
        max_error: float | None = None,
    ) -> None:
        self.name = var.name
        self.threads = threads
        self.index = index
        self.lo, self.hi = float(var.range[0]), float(var.range[1])
        self.default = None if var.default is None else float(var.default)
        self.aggregation = aggregation
        self.defuzzification = defuzzification
        self.prod = rb.methods.implication == "prod"
        #: fuzzylite's other implication/aggregation norms: the sampled mode only
        norms = rb.methods.implication not in ("min", "prod") or aggregation not in (
            "max", "min", "sum", "probor"
        )  # fmt: skip
        self.resolution = int(rb.methods_for(var.name).resolution)
        self.terms = var.terms
        self._pairs(rb, var)
        self.weighted: WeightedOutput | None = None
        used = sorted(set(self.pair_term.tolist()))
        self.piecewise_linear = all(var.terms[j].kind in PIECEWISE_LINEAR_KINDS for j in used)
        # merged sets: max_r min(h_r, mu) = min(max_r h_r, mu), and likewise for min, and
        # sum_r h_r mu = (sum_r h_r) mu; so those aggregate per term, not per rule.
        self.merge = aggregation in ("max", "min") or (aggregation == "sum" and self.prod)
        if self.merge and self.n_pairs:
            order = np.argsort(self.pair_term, kind="stable")
            self._order = order
            sorted_terms = self.pair_term[order]
            self._starts = np.flatnonzero(np.r_[True, sorted_terms[1:] != sorted_terms[:-1]])
            self.set_term = sorted_terms[self._starts]
        else:
            self.set_term = self.pair_term
        self.n_sets = len(self.set_term)
        #: the compiled kernel's static tables (None: the kernel does not run this output)
        self.kernel: tuple[Any, ...] | None = None
        self.additive: AdditiveMoments | None = None
        self.sampled: SampledSet | None = None
        output_type = var.output_type
        if self.n_pairs == 0:
            self.mode = "none"
        elif output_type in WEIGHTED_MODES:
            self.mode = output_type
            self.weighted = WeightedOutput(
                var.name,
                output_type,
                var.terms,
                self.pair_term,
                len(rb.inputs),
                aggregation,
                defuzzification,
                input_names=rb.input_names,
            )
        elif defuzzification in TSUKAMOTO_METHODS and not (
            problem := _tsukamoto_problem(var, defuzzification)
        ):
            # Tsukamoto: weighted rule values, each the point where its term takes the degree
            self.mode = "tsukamoto"
            self.weighted = WeightedOutput(
                var.name,
                "tsukamoto",
                var.terms,
                self.pair_term,
                len(rb.inputs),
                aggregation,
                defuzzification,
                output_range=(self.lo, self.hi),
            )
        elif defuzzification in TSUKAMOTO_METHODS:
            raise EngineError(
                f"output {var.name!r}: {defuzzification} weighs rule values, which need "
                "Takagi-Sugeno (constant/linear) or singleton terms, or monotonic membership "
                f"functions (Tsukamoto; {problem}); this output has "
                f"{', '.join(sorted({t.kind for t in var.terms}))} terms (use centroid, "
                "bisector, mom, som or lom)"
            )
        elif (
            aggregation == "sum"
            and defuzzification == "centroid"
            and (self.prod or self.piecewise_linear)
            and not norms
        ):
            self.mode = "additive"
            self.additive = AdditiveMoments(
                self.terms, self.set_term, self.lo, self.hi, self.prod, self.piecewise_linear
            )
        elif (
            self.piecewise_linear
            and not norms
            and defuzzification != "mom_first"  # no exact mode: sampled, as fuzzylite
            and compiled
            and kernels().AVAILABLE
        ):
            self.mode = _exact_mode(aggregation, defuzzification)
            self.kernel = self._kernel_tables()
            kernels().ensure_compiled()  # once per process; one line on stderr if it compiles
        else:
            self.mode = "sampled"
            if max_error is not None:
                self._resolution_for(max_error)
            self.sampled = SampledSet(
                self.terms,
                self.set_term,
                self.lo,
                self.hi,
                self.resolution,
                aggregation,
                self.prod,
                implication=rb.methods.implication,
            )

    def _pairs(self, rb: RuleBase, var: Variable) -> None:
        """The (rule, consequent term) pairs of this output, checked."""
        term_index = {t.name: j for j, t in enumerate(var.terms)}
        pair_rule: list[int] = []
        pair_term: list[int] = []
        #: per pair, fuzzylite's conclusion hedges in the order they act on the degree
        self.pair_hedges: list[tuple[str, ...]] = []
        for r, rule in enumerate(rb.rules):
            acting: tuple[str, ...] = ()
            for k, (out, term) in enumerate(rule.consequents):
                if rule.hedges:  # each conclusion's hedges, right to left, on the degree so far
                    acting = acting + tuple(reversed(rule.hedges[k]))
                if out != var.name:
                    continue
                self.pair_hedges.append(acting)
                if term not in term_index:
                    raise EngineError(
                        f"{rule.label or f'rule {r}'}: output {var.name!r} has no term "
                        f"{term!r}; terms: {', '.join(var.term_names)}"
                    )
                pair_rule.append(r)
                pair_term.append(term_index[term])
        for t in var.terms:
            if t.kind not in MF_KINDS:
                raise EngineError(
                    f"output {var.name!r}, term {t.name!r}: unknown membership kind "
                    f"{t.kind!r}; known: {', '.join(sorted(MF_KINDS))}"
                )
        self.pair_rule = np.array(pair_rule, dtype=np.intp)
        self.pair_term = np.array(pair_term, dtype=np.intp)
        self.n_pairs = len(pair_rule)
        self.hedged = any(self.pair_hedges)
        self.identity_pairs = pair_rule == list(range(len(rb.rules))) and not self.hedged

    def _resolution_for(self, max_error: float) -> None:
        """The sampled mode's stated bound is one sample step (docs/engine.md): the
        resolution follows from the requested error, at least the rule file's."""
        span = self.hi - self.lo
        needed = math.ceil(span / max_error) + 1
        if needed > MAX_SAMPLED_RESOLUTION:
            kinds = ", ".join(sorted({t.kind for t in self.terms}))
            raise EngineError(
                f"output {self.name!r}: max_error {max_error:g} needs {needed} samples "
                f"of its range (span {span:g}; sampled mode, {kinds} terms); at most "
                f"{MAX_SAMPLED_RESOLUTION} are allowed"
            )
        self.resolution = max(self.resolution, needed)

    def _kernel_tables(self) -> tuple[Any, ...]:
        """Static arguments of :func:`_kernels.defuzzify_points`: pairs grouped per term,
        each used term as its padded point list (trap/tri: their four corners)."""
        used = np.unique(self.pair_term)
        position = {int(t): i for i, t in enumerate(used)}
        group = np.array([position[int(t)] for t in self.pair_term], dtype=np.int64)
        order = np.argsort(group, kind="stable").astype(np.int64)
        offsets = np.zeros(len(used) + 1, dtype=np.int64)
        np.cumsum(np.bincount(group, minlength=len(used)), out=offsets[1:])
        points = [term_points(self.terms[int(t)]) for t in used]
        width = max(len(p) for p in points)
        px = np.zeros((len(points), width))
        py = np.zeros((len(points), width))
        npts = np.array([len(p) for p in points], dtype=np.int64)
        for t, pts in enumerate(points):
            px[t, : len(pts)] = [x for x, _ in pts]
            py[t, : len(pts)] = [y for _, y in pts]
        xs = np.concatenate([[self.lo, self.hi], *[px[t, : npts[t]] for t in range(len(used))]])
        knots = np.unique(xs[(xs >= self.lo) & (xs <= self.hi)])
        k = kernels()
        return (
            order,
            offsets,
            *k.piece_table(px, py, npts, offsets, knots),
            knots,
            self.lo,
            self.hi,
            k.AGG_CODES[self.aggregation],
            k.DEFUZZ_CODES[self.defuzzification],
            self.prod,
        )

    @property
    def backend(self) -> str:
        """``numba`` when the compiled kernel runs this output, else ``numpy``."""
        return "numpy" if self.kernel is None else "numba"

    # -- set strengths ----------------------------------------------------------------
    def pair_strengths(self, firing: FloatArray) -> FloatArray:
        """(n, n_rules) firing -> (n, n_pairs) strengths of this output's (rule, term) pairs
        (fuzzylite's conclusion hedges applied where the rule fired)."""
        if self.identity_pairs:
            return firing
        h = firing[:, self.pair_rule]
        if self.hedged:
            h = h.copy()
            for p, acting in enumerate(self.pair_hedges):
                if acting:
                    w = h[:, p]
                    fired = w > 0
                    v = w[fired]
                    for name in acting:
                        v = np.clip(hedge_function(name)(v), 0.0, 1.0)
                    w[fired] = v
        return h

    def set_strengths(self, firing: FloatArray) -> FloatArray:
        """(n, n_rules) firing -> (n, n_sets) strengths of the implied sets (merged per
        term where the aggregation allows it)."""
        h = self.pair_strengths(firing)
        if self.merge:
            if len(self._starts) == self.n_pairs:
                return h[:, self._order]
            return _REDUCEAT[self.aggregation].reduceat(h[:, self._order], self._starts, axis=1)
        return h

    # -- explain ----------------------------------------------------------------------
    def _display(self) -> SampledSet:
        if self.sampled is None:
            self.sampled = SampledSet(
                self.terms,
                self.set_term,
                self.lo,
                self.hi,
                int(self.resolution),
                self.aggregation,
                self.prod,
            )
        return self.sampled

    @property
    def universe(self) -> FloatArray:
        """The samples on which :meth:`aggregate_on_universe` shows the aggregate."""
        return self._display().universe

    def aggregate_on_universe(self, firing: FloatArray) -> FloatArray:
        """The aggregated set on :attr:`universe`, firing (n, n_rules) -> (n, r)."""
        n = firing.shape[0]
        if self.n_sets == 0 or self.weighted is not None:  # Sugeno / singleton: no set
            return np.zeros((n, self.resolution))
        h = self.set_strengths(firing)
        shown = self._display()
        step = max(1, _CHUNK_ELEMENTS // (shown.resolution * 4))
        return np.concatenate([shown.aggregate(h[s : s + step]) for s in range(0, n, step)])

    # -- dispatch ---------------------------------------------------------------------
    def none_fired(self, firing: FloatArray) -> np.ndarray:
        """(n, n_rules) firing -> (n,) True where no rule of this output fired."""
        if self.n_pairs == 0:
            return np.ones(firing.shape[0], dtype=bool)
        # a 2-D array reduced along axis 1 is an array (the stubs also allow a scalar)
        return cast(np.ndarray, ~(firing[:, self.pair_rule] > 0).any(axis=1))

    def defuzzify(
        self, firing: FloatArray, x: FloatArray | None = None
    ) -> tuple[FloatArray, np.ndarray]:
        """Firing (n, n_rules) (and the inputs x (n, k), which first-order Sugeno terms
        read) -> value (n,) (NaN where empty) and empty (n,) bool."""
        n = firing.shape[0]
        if self.mode == "none":
            return np.full(n, np.nan), np.ones(n, dtype=bool)
        if self.weighted is not None:
            return self.weighted.defuzzify(self.pair_strengths(firing), x)
        if self.kernel is not None:
            h = np.ascontiguousarray(self.pair_strengths(firing), dtype=np.float64)
            value = np.empty(n)
            kernels().run(h, self.kernel, value, self.threads)
            return value, np.isnan(value)
        h = self.set_strengths(firing)
        if self.additive is not None:
            area, moment = self.additive.moments(h)
            ok = area > 0
            if ok.all():
                return moment / area, ~ok
            empty = ~ok
            value = moment / np.where(empty, 1.0, area)
            value[empty] = np.nan
            return value, empty
        sampled = self.sampled
        assert sampled is not None  # every other mode is sampled
        step = max(1, _CHUNK_ELEMENTS // (self.resolution * 3))
        if n <= step:
            return sampled.defuzzify(self.defuzzification, h)
        parts = [
            sampled.defuzzify(self.defuzzification, h[s : s + step]) for s in range(0, n, step)
        ]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
