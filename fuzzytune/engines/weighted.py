"""Takagi-Sugeno and singleton outputs: weighted sums of rule values, no output universe.

Semantics (``docs/rulefile.md``, ``docs/engine.md``; MATLAB and fuzzylite agree):

* **Sugeno** output (every term ``constant`` or ``linear``), defuzzification ``wtaver`` or
  ``wtsum``: each rule r concluding on the output has the weight ``w_r`` (its firing strength
  times its rule weight; implication and aggregation do not apply) and the value ``z_r`` of
  its term (``constant``: the value; ``linear``: ``c_1 x_1 + ... + c_k x_k + c_0`` at the
  point's inputs, after the out-of-range policy; ``formula``: its formula of the inputs and
  of the outputs declared before, by name, fuzzylite's ``Function``; only the rules that fired
  count, so a formula that is nan or inf where its rule does not fire changes nothing).
  ``wtaver = sum w_r z_r / sum w_r``, ``wtsum = sum w_r z_r``.
* **Singleton** output (every term ``singleton``, IEC 61131-7 COGS): ``h_t`` = the output's
  aggregation (max / sum / probor / min) over the ``w_r`` of the rules concluding on term t;
  ``centroid = sum h_t v_t / sum h_t``; ``mom`` / ``som`` / ``lom`` = mean / smallest / largest
  of the values whose ``h_t`` is maximal (``MAX_RTOL``); ``wtaver`` / ``wtsum`` per rule as
  Sugeno with constants. (``bisector`` is refused: a set of points has no half-area point.)
* **Tsukamoto** output (membership-function terms, each monotonic; ``wtaver`` / ``wtsum`` or
  fuzzylite 5/6's ``wtaver_fl6`` / ``wtsum_fl6``): ``z_r`` is the point where the rule's term
  takes ``w_r`` (:mod:`fuzzytune.rulebase.tsukamoto`), weighed per rule as Sugeno (fuzzylite
  5/6 weigh every rule: no grouping per term).
* ``sum w_r == 0`` (or every ``h_t == 0``): no rule fired, the output's default.

Both are exact (a finite sum) and vectorised; :meth:`WeightedOutput.point` is the live path's
plain-Python version of the same sums.
"""

from __future__ import annotations

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.definitions import MAX_RTOL
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.mf_kinds import formula_variables, sugeno_formula_value
from fuzzytune.rulebase.model import Term
from fuzzytune.rulebase.tsukamoto import FL6_METHODS, tsukamoto_value

__all__ = ["WeightedOutput", "WEIGHTED_MODES", "TSUKAMOTO_METHODS"]

#: ``engine.modes`` names of the Sugeno and singleton outputs (term types).
WEIGHTED_MODES = ("sugeno", "singleton")
#: defuzzifications that make a membership-function output Tsukamoto
TSUKAMOTO_METHODS = ("wtaver", "wtsum", *FL6_METHODS)


class WeightedOutput:
    """One Sugeno or singleton output.

    Parameters
    ----------
    name : str
        The output's name (for messages).
    kind : ``"sugeno"``, ``"singleton"`` or ``"tsukamoto"``
    terms : tuple of Term
    pair_term : ndarray of int, shape (P,)
        The term of each (rule, term) pair of the output (``pair_rule`` order).
    n_inputs : int
        Inputs of the rule base (a linear term has one coefficient per input, then c_0).
    aggregation, defuzzification : str
    output_range : (float, float), optional
        Tsukamoto only: the output's range (fuzzylite 5/6's sigmoid at degree 1 or 0).
    input_names : tuple of str, optional
        The rule base's inputs, in order: the names ``formula`` terms read.
    """

    def __init__(
        self,
        name: str,
        kind: str,
        terms: tuple[Term, ...],
        pair_term: np.ndarray,
        n_inputs: int,
        aggregation: str,
        defuzzification: str,
        output_range: tuple[float, float] = (0.0, 0.0),
        input_names: tuple[str, ...] = (),
    ) -> None:
        self.kind, self.aggregation, self.method = kind, aggregation, defuzzification
        self.name = name
        #: (pair, term) of the ``formula`` terms, and the outputs their formulas read
        self._formulas: list[tuple[int, Term]] = []
        self.reads_outputs: tuple[str, ...] = ()
        self._input_names = tuple(input_names)
        self.pair_term = pair_term
        if kind == "tsukamoto":
            self._tsukamoto = [terms[t] for t in pair_term.tolist()]
            self._range = output_range
            self._fl6 = defuzzification in FL6_METHODS
            self.method = defuzzification.removesuffix("_fl6")
            self.linear = False
            return
        allowed = ("wtaver", "wtsum") if kind == "sugeno" else ("centroid", "mom", "som", "lom")
        if defuzzification not in allowed + (("wtaver", "wtsum") if kind == "singleton" else ()):
            raise EngineError(
                f"output {name!r}: a {kind} output cannot be defuzzified by "
                f"{defuzzification!r}; use one of {', '.join(allowed)}"
                + (", wtaver, wtsum" if kind == "singleton" else "")
            )
        self.pair_term = pair_term
        # per pair: a constant value, or a linear row (coefficients per input, then c_0)
        coef = np.zeros((len(pair_term), n_inputs + 1))
        linear = False
        for p, t in enumerate(pair_term.tolist()):
            term = terms[t]
            if term.kind == "formula":
                self._formulas.append((p, term))
                linear = True  # z varies with the point
                continue
            if term.kind == "linear":
                if len(term.coefficients) != n_inputs + 1:
                    raise EngineError(
                        f"output {name!r}, term {term.name!r}: a linear term needs "
                        f"{n_inputs + 1} coefficients (one per input, then the constant), "
                        f"got {len(term.coefficients)}"
                    )
                coef[p] = term.coefficients
                linear = True
            else:
                coef[p, -1] = float(term.params["value"])
        self.linear = linear
        if self._formulas:
            read = set().union(*(formula_variables(t.formula) for _, t in self._formulas))
            unknown = sorted(read - set(self._input_names))
            self.reads_outputs = tuple(unknown)
        self._coef = coef
        self._slopes = coef[:, :-1].T.copy()  # (k, P)
        self._const = coef[:, -1].copy()
        self._coef_rows = [row.tolist() for row in coef]
        # singleton: pairs grouped per term (sorted), for the per-term aggregation
        order = np.argsort(pair_term, kind="stable")
        sorted_terms = pair_term[order]
        self._order = order
        self._starts = np.flatnonzero(np.r_[True, sorted_terms[1:] != sorted_terms[:-1]])
        self._values = self._const[order][self._starts] if len(order) else np.zeros(0)

    def _z(
        self, x: FloatArray | None, n: int, outputs: dict[str, FloatArray] | None = None
    ) -> FloatArray:
        """The value of every pair, ``(n, P)``: the constant, plus the inputs' terms, or a
        formula of the inputs (and of ``outputs``, the earlier outputs' values by name)."""
        if not self.linear:
            return np.broadcast_to(self._const, (n, len(self._const)))
        assert x is not None  # the caller passes the inputs
        z = x @ self._slopes + self._const
        if self._formulas:
            missing = [o for o in self.reads_outputs if outputs is None or o not in outputs]
            if missing:
                raise EngineError(
                    f"output {self.name!r}: a formula term reads output(s) "
                    f"{', '.join(missing)}, whose values this engine does not pass; evaluate "
                    "it with fuzzytune.engines.engine_for (StatefulEngine)"
                )
            values: dict[str, FloatArray] = {nm: x[:, i] for i, nm in enumerate(self._input_names)}
            values.update(outputs or {})
            for p, term in self._formulas:
                z[:, p] = sugeno_formula_value(term, values, n)
        return z

    def defuzzify(
        self,
        h: FloatArray,
        x: FloatArray | None,
        outputs: dict[str, FloatArray] | None = None,
    ) -> tuple[FloatArray, np.ndarray]:
        """Pair strengths ``h (n, P)`` (and the inputs ``x (n, k)``; the earlier outputs'
        values by name when a formula term reads them) -> value (n,) (NaN where no rule
        fired) and empty (n,)."""
        n = h.shape[0]
        if self.kind == "tsukamoto":
            total = h.sum(axis=1)
            weighted = np.zeros(n)
            lo, hi = self._range
            for p, term in enumerate(self._tsukamoto):
                w = h[:, p]
                fired = w > 0
                if fired.any():
                    weighted[fired] += w[fired] * tsukamoto_value(term, w[fired], lo, hi, self._fl6)
            empty = ~(total > 0)
            value = weighted if self.method == "wtsum" else weighted / np.where(empty, 1.0, total)
            return np.where(empty, np.nan, value), empty
        if self.method in ("wtaver", "wtsum"):
            total = h.sum(axis=1)
            if self._formulas:  # only fired rules count (a formula may be nan elsewhere)
                with np.errstate(invalid="ignore"):
                    weighted = np.where(h > 0, h * self._z(x, n, outputs), 0.0).sum(axis=1)
            else:
                weighted = (h * self._z(x, n)).sum(axis=1)
            empty = ~(total > 0)
            if self.method == "wtsum":
                value = weighted
            else:
                value = weighted / np.where(empty, 1.0, total)
            return np.where(empty, np.nan, value), empty
        hs = h[:, self._order]
        agg = self.aggregation
        if agg == "probor":
            with np.errstate(divide="ignore"):
                ht = -np.expm1(np.add.reduceat(np.log1p(-hs), self._starts, axis=1))
        else:
            ufunc = {"max": np.maximum, "min": np.minimum, "sum": np.add}[agg]
            ht = ufunc.reduceat(hs, self._starts, axis=1)
        v = self._values
        if self.method == "centroid":
            total = ht.sum(axis=1)
            empty = ~(total > 0)
            value = (ht @ v) / np.where(empty, 1.0, total)
            return np.where(empty, np.nan, value), empty
        top = ht.max(axis=1)
        empty = ~(top > 0)
        maximal = ht >= (top * (1.0 - MAX_RTOL))[:, None]
        if self.method == "som":
            value = np.where(maximal, v, np.inf).min(axis=1)
        elif self.method == "lom":
            value = np.where(maximal, v, -np.inf).max(axis=1)
        else:
            value = (maximal * v).sum(axis=1) / np.maximum(maximal.sum(axis=1), 1)
        return np.where(empty, np.nan, value), empty

    def point(self, h: list[float], x: list[float]) -> float | None:
        """One live point in Python floats (``wtaver``/``wtsum``, and singleton centroids),
        or None when this method has no plain-Python form here (the caller then takes the
        batch code) or no rule fired."""
        if self.kind == "tsukamoto" or self._formulas:
            return None  # the batch code (one call on a (1, P) array)
        if self.method in ("wtaver", "wtsum"):
            total = 0.0
            weighted = 0.0
            for w, row in zip(h, self._coef_rows):
                if w:
                    z = 0.0
                    if self.linear:
                        for c, xi in zip(row, x):
                            z = z + c * xi
                    weighted += w * (z + row[-1])
                    total += w
            if not total > 0:
                return None
            return weighted if self.method == "wtsum" else weighted / total
        return None
