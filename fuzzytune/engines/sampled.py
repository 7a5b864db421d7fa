"""The sampled evaluation: the aggregated set on evenly spaced samples of the output range.

It is the engine's only approximate mode, and its fallback: it runs

* every output that has no exact mode (terms other than trap/tri/pwl: gauss, gbell,
  sigmoids, s/z/pi, under ``min`` implication, a non-centroid defuzzifier or ``probor``; any output
  under one of fuzzylite's other T-norms as implication, ``T(h, mu(u))``, or S-norms as
  aggregation, folded over the implied sets from 0 as fuzzylite folds them:
  :mod:`fuzzytune.rulebase.norms`), and
* every trap/tri/pwl output whose exact mode needs the compiled kernel
  (:mod:`fuzzytune.engines._kernels`) when numba is not installed, ``FUZZYTUNE_NO_NUMBA=1``
  is set or ``FastEngine(rb, compiled=False)`` asks for it.

The aggregate is computed on ``r`` samples ``u_i = lo + i s`` (``s = (hi - lo) / (r - 1)``,
``r = rb.methods.resolution`` or what ``FastEngine(max_error=e)`` needs: ``ceil(span / e) +
1``) and read as MATLAB and scikit-fuzzy read it:

* centroid and bisector of the polyline through the samples (trapezoid moments; the
  bisector where the cumulative area, interpolated linearly between samples, reaches half:
  the midpoint of the left and right such points, so a zero gap gives its middle);
* "maximal" samples are those with ``y >= (1 - MAX_RTOL) max y``; som / lom are the first /
  last of them, mom their mean (MATLAB's definition).

**Stated bound: one sample step s** (output units) for every defuzzifier, against the exact
semantics of ``docs/engine.md``: centroid and bisector are O(s^2) for smooth sets and within
s of the exact value where the set has jumps (vertical edges) or kinks; som / lom / mom
within s of the exact value of the maximum they see. What a sampler cannot see is
stated too: a peak or plateau narrower than s can be missed, two maxima whose heights differ
by less than (slope x s) may be told apart wrongly (near-ties), and mom over tied maxima
weights them by their sample counts (an isolated peak that lands on a sample counts once).
This code shares nothing with the compiled kernel: it is an independent approximation, and
the tests check each against brute force (and the two against each other within s).
"""

from __future__ import annotations

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines._samples import defuzzify_samples
from fuzzytune.rulebase.mf_kinds import evaluate_term
from fuzzytune.rulebase.model import Term
from fuzzytune.rulebase.norms import norm

__all__ = ["SampledSet", "defuzzify_samples"]


class SampledSet:
    """The aggregated set of one output on its samples, ``h (n, S) -> y (n, r)``.

    Parameters
    ----------
    terms, set_term : the output's terms and the term of each implied set
    lo, hi, resolution : the output range and the number of samples
    aggregation : ``max``, ``min``, ``sum``, ``probor`` or an S-norm of
        :data:`fuzzytune.rulebase.norms.SNORMS` (``einstein_sum`` ...)
    prod : implication ``prod`` (else ``min``)
    implication : str, optional
        A T-norm of :data:`fuzzytune.rulebase.norms.TNORMS` other than min/prod
        (``einstein_product`` ...): it replaces ``prod``.
    """

    def __init__(
        self,
        terms: tuple[Term, ...],
        set_term: np.ndarray,
        lo: float,
        hi: float,
        resolution: int,
        aggregation: str,
        prod: bool,
        implication: str | None = None,
    ) -> None:
        self.terms, self.set_term = terms, set_term
        self.lo, self.hi, self.resolution = lo, hi, resolution
        self.aggregation, self.prod = aggregation, prod
        self._implication = (
            None if implication is None or implication in ("min", "prod") else norm(implication)
        )
        self._aggregation = (
            None if aggregation in ("max", "min", "sum", "probor") else norm(aggregation)
        )
        self._universe: FloatArray | None = None
        self._mu: FloatArray | None = None

    @property
    def universe(self) -> FloatArray:
        """The samples, ``(r,)``."""
        if self._universe is None:
            self._universe = np.linspace(self.lo, self.hi, self.resolution)
        return self._universe

    def _mu_universe(self) -> FloatArray:
        if self._mu is None:
            u = self.universe
            cols = [evaluate_term(self.terms[j], u) for j in self.set_term]
            self._mu = np.stack(cols, axis=1) if cols else np.zeros((len(u), 0))
        return self._mu

    def aggregate(self, h: FloatArray) -> FloatArray:
        """The aggregate on the universe, ``h (n, S) -> (n, r)``, one implied set at a time
        on contiguous ``(n, r)`` arrays; probor accumulates ``log1p(-v)`` (a rule firing at
        1e-20 keeps its digits: ``1 - (1 - 1e-20) == 0``)."""
        mu = self._mu_universe()
        n, r = h.shape[0], mu.shape[0]
        if self._implication is not None or self._aggregation is not None:
            return self._aggregate_norms(mu, h)
        agg = self.aggregation
        out = np.zeros((n, r)) if agg in ("sum", "probor") else None
        imp = np.empty((n, r))
        for j in range(mu.shape[1]):
            col = mu[None, :, j]
            hj = h[:, j : j + 1]
            if self.prod:
                np.multiply(col, hj, out=imp)
            else:
                np.minimum(col, hj, out=imp)
            if agg == "sum":
                assert out is not None  # zeros for sum and probor
                out += imp
            elif agg == "probor":
                assert out is not None
                with np.errstate(divide="ignore"):
                    out += np.log1p(-imp)
            elif out is None:
                out = imp.copy()
            elif agg == "max":
                np.maximum(out, imp, out=out)
            else:
                np.minimum(out, imp, out=out)
        if out is None:
            return np.zeros((n, r))
        return -np.expm1(out) if agg == "probor" else out

    def _aggregate_norms(self, mu: FloatArray, h: FloatArray) -> FloatArray:
        """fuzzylite's reading: each implied set ``T(h_j, mu_j(u))`` (T the implication),
        folded ``S(...S(S(0, I_1), I_2)..., I_m)`` in rule order (S the aggregation; every
        S-norm has 0 as its identity, so the fold starts at the first set)."""
        n, r = h.shape[0], mu.shape[0]
        out = np.zeros((n, r))
        for j in range(mu.shape[1]):
            col, hj = mu[None, :, j], h[:, j : j + 1]
            if self._implication is not None:
                imp = np.clip(self._implication(np.broadcast_to(hj, (n, r)), col), 0.0, 1.0)
            elif self.prod:
                imp = col * hj
            else:
                imp = np.minimum(col, hj)
            if self._aggregation is not None:
                out = self._aggregation(out, imp)
            elif self.aggregation == "sum":
                out = out + imp
            elif self.aggregation == "probor":
                out = out + imp - out * imp
            elif self.aggregation == "max":
                out = np.maximum(out, imp)
            else:  # min: the minimum over the implied sets (no fold from 0)
                out = imp.copy() if j == 0 else np.minimum(out, imp)
        return out

    def defuzzify(self, method: str, h: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """``h (n, S)`` -> value (n,) (NaN where empty) and empty (n,) bool."""
        return defuzzify_samples(method, self.universe, self.aggregate(h))
