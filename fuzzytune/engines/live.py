"""The lean path of one live point (``FastEngine.step`` / ``evaluate`` on a dict of numbers).

The same arithmetic as the batch path, minus its bookkeeping: no chunking, no policies (the
caller has checked that the point is finite and in range), no explain. Rule tables over
gauss/trap/tri inputs are evaluated in plain Python floats (a handful of numpy calls cost more
than the arithmetic of 25 rules); ``sum`` + ``centroid`` outputs whose additive tables have
one polynomial piece by those polynomials (:mod:`fuzzytune.engines.additive`); when the
compiled kernel runs every output and the rules are flat over gauss/trap/tri inputs, by one
:func:`~fuzzytune.engines._kernels.live_point` call per output (memberships, firing and the
kernel's defuzzification in one compiled call: no Python pass over the rules, no array of
strengths); other kernel outputs by one kernel call on the Python strengths; every other
output by its batch code on a ``(1, k)`` array. No defuzzification is written here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.definitions import TRAP_KINDS
from fuzzytune.engines.firing import Antecedents, corners
from fuzzytune.engines.outputs import Output, kernels
from fuzzytune.rulebase.model import RuleBase

__all__ = ["LivePath"]


class LivePath:
    """Builds the lean single-point function of an engine (:meth:`compile_point`).

    Parameters
    ----------
    rb : RuleBase
    columns : dict
        ``(input, term) -> membership column`` of the batch path.
    antecedents : Antecedents
        The batch path's rule evaluator (its groups and weights are read).
    outputs : list of Output
    numpy_firing : callable
        The batch firing ``X (n, k) -> (n, n_rules)``.
    lean_default : callable
        ``(output, none_fired) -> default``, counting and logging it as the batch does.
    """

    def __init__(
        self,
        rb: RuleBase,
        columns: dict[tuple[str, str], int],
        antecedents: Antecedents,
        outputs: list[Output],
        numpy_firing: Callable[[FloatArray], FloatArray],
        lean_default: Callable[[Output, bool], float],
    ) -> None:
        self.rb = rb
        self.columns = columns
        self.antecedents = antecedents
        self.outputs = outputs
        self.numpy_firing = numpy_firing
        self.lean_default = lean_default

    def compile_point(self) -> Callable[[list[float]], list[float] | None]:
        """The lean path for one in-range point: ``values (k,) -> outputs (m,)`` or None.

        The same arithmetic as the batch path (memberships, antecedents, each output's
        defuzzification), minus the batch bookkeeping: no chunking, no policies (the caller
        has checked that the point is finite and in range), no explain. Rule tables over
        gauss/trap/tri inputs are evaluated in plain Python floats (a handful of numpy calls
        cost more than the arithmetic of 25 rules), and ``sum`` + ``centroid`` outputs with
        trap/tri terms by their per-rule area/moment polynomials (for a rule table, summed
        per consequent term as power sums, :meth:`_table_point`). It returns None when an
        output's aggregate is empty; the caller then takes the full path (default, counters,
        warning).
        """
        python_firing = self._python_firing()
        numpy_firing = self.numpy_firing
        outputs = self.outputs
        lean_default = self.lean_default
        direct: list[
            tuple[list[int] | None, list[float], list[float], list[float], list[float], list[float]]
            | None
        ] = []
        for out in outputs:
            if out.additive is not None and out.additive.single_piece and not out.merge:
                # sum + centroid, trap/tri sets with no breakpoint in h: per pair (rule, term)
                # A(h) = h (c1 + c2 h) and M(h) = h (c4 + h (c5 + c6 h)), summed in one pass
                s = out.n_sets
                pa, pm = out.additive.poly_area, out.additive.poly_moment
                coef = (
                    None if out.identity_pairs else out.pair_rule.tolist(),
                    pa[:s].tolist(),
                    pa[s : 2 * s].tolist(),
                    pm[:s].tolist(),
                    pm[s : 2 * s].tolist(),
                    pm[2 * s :].tolist(),
                )
                direct.append(coef)
            else:
                direct.append(None)
        asarray = np.asarray
        # memberships and weights are <= 1, so every firing strength is (no clamp needed)
        capped = bool(np.all(self.antecedents.weights <= 1.0))
        table = self._rule_table()
        memberships = self._python_memberships() if table is not None else None
        if memberships is not None and table is not None and all(c is not None for c in direct):
            return self._table_point(memberships, table, direct)
        compiled = self._compiled_point()
        if compiled is not None:
            return compiled
        if memberships is not None and table is not None:
            # a rule table feeding other outputs: its strengths in one comprehension
            pairs = list(zip(*table))
            table_memberships = memberships

            def table_firing(values: list[float]) -> list[float]:
                m = table_memberships(values)
                return [m[i] if m[i] < m[j] else m[j] for i, j in pairs]

            python_firing = table_firing

        # outputs run by the compiled kernel take the Python firing strengths straight to it
        # (one (1, S) array, a preallocated result): no batch dispatch
        kernel = kernels().defuzzify_points if any(o.kernel for o in outputs) else None
        pair_rules = [None if o.identity_pairs else o.pair_rule.tolist() for o in outputs]
        array = np.array

        def point(values: list[float]) -> list[float] | None:
            h = python_firing(values) if python_firing is not None else None
            firing = None
            result = []
            for out, coef in zip(outputs, direct):
                if kernel is not None and out.kernel is not None and h is not None:
                    rules_of = pair_rules[out.index]
                    hs = h if rules_of is None else [h[r] for r in rules_of]
                    buf = np.empty(1)  # per call: one closure may serve several threads
                    kernel(array([hs]), *out.kernel, buf)
                    v = float(buf[0])
                    if v != v:  # NaN: the aggregate is empty
                        if out.default is None:
                            return None
                        v = lean_default(out, not any(hs))
                    result.append(v)
                    continue
                if out.weighted is not None and h is not None:
                    rules_of = pair_rules[out.index]
                    hs = h if rules_of is None else [h[r] for r in rules_of]
                    w = out.weighted.point(hs, values)
                    if w is not None:
                        result.append(w)
                        continue
                if coef is not None and h is not None:
                    rules_of, c1, c2, c4, c5, c6 = coef
                    hs = h if rules_of is None else [h[r] for r in rules_of]
                    if not capped:
                        hs = [v if v < 1.0 else 1.0 for v in hs]
                    area = sum([v * (a1 + a2 * v) for v, a1, a2 in zip(hs, c1, c2)])
                    if not area > 0:
                        return None
                    moment = sum(
                        [v * (m1 + v * (m2 + m3 * v)) for v, m1, m2, m3 in zip(hs, c4, c5, c6)]
                    )
                    result.append(moment / area)
                    continue
                if firing is None:
                    firing = asarray([h]) if h is not None else numpy_firing(asarray([values]))
                value, empty = out.defuzzify(firing, asarray([values], dtype=np.float64))
                if empty[0]:
                    if out.default is None:
                        return None
                    fired = out.pair_strengths(firing)
                    result.append(lean_default(out, not fired.any()))
                    continue
                result.append(float(value[0]))
            return result

        return point

    @staticmethod
    def _table_point(
        memberships: Callable[[list[float]], list[float]],
        table: tuple[list[int], list[int]],
        direct: Sequence[
            tuple[list[int] | None, list[float], list[float], list[float], list[float], list[float]]
            | None
        ],
    ) -> Callable[[list[float]], list[float] | None]:
        """The lean path of a rule table (every rule ``a and b``, min AND, weight 1) whose
        outputs are all ``sum`` + ``centroid`` over trap/tri sets with one polynomial piece.

        The firing strength ``h = min(m_a, m_b) <= 1`` of each pair enters the output only
        through ``A(h) = c1 h + c2 h^2`` and ``M(h) = c4 h + c5 h^2 + c6 h^3``; pairs with the
        same coefficients (the rules that share a consequent term) are summed as power sums
        ``S_k = sum h^k`` first, so each pair costs one min and three additions.
        """
        first, second = table
        plans: list[list[tuple[float, float, float, float, float, list[tuple[int, int]]]]] = []
        for coef in direct:
            assert coef is not None  # the caller checked: every output is direct
            rules_of, c1, c2, c4, c5, c6 = coef
            rules = range(len(c1)) if rules_of is None else rules_of
            groups: dict[tuple[float, float, float, float, float], list[tuple[int, int]]] = {}
            for p, r in enumerate(rules):
                key = (c1[p], c2[p], c4[p], c5[p], c6[p])
                groups.setdefault(key, []).append((first[r], second[r]))
            plans.append([(*key, pairs) for key, pairs in groups.items()])

        def point(values: list[float]) -> list[float] | None:
            m = memberships(values)
            result = []
            for plan in plans:
                area = moment = 0.0
                for a1, a2, m1, m2, m3, pairs in plan:
                    s1 = s2 = s3 = 0.0
                    for i, j in pairs:
                        v = m[i]
                        u = m[j]
                        if u < v:
                            v = u
                        s1 += v
                        w = v * v
                        s2 += w
                        s3 += w * v
                    area += a1 * s1 + a2 * s2
                    moment += m1 * s1 + m2 * s2 + m3 * s3
                if not area > 0:
                    return None
                result.append(moment / area)
            return result

        return point

    def _compiled_point(self) -> Callable[[list[float]], list[float] | None] | None:
        """The lean path when the compiled kernel runs every output and the rules are flat
        over gauss/trap/tri inputs: one :func:`~fuzzytune.engines._kernels.live_point` call
        per output (memberships, firing and the kernel's defuzzification together), else
        None."""
        outputs = self.outputs
        if not all(o.kernel is not None for o in outputs):
            return None
        firing = _firing_tables(self.rb, self.columns, self.antecedents)
        if firing is None:
            return None
        live_point = kernels().live_point
        lean_default = self.lean_default
        plans = []
        for out in outputs:
            assert out.kernel is not None  # checked above
            order, *rest = out.kernel
            # the kernel reads h[row, order[s]]: index the rules themselves (h = all rules)
            rule_order = order if out.identity_pairs else out.pair_rule[order]
            plans.append((out, (*firing, np.ascontiguousarray(rule_order, np.int64), *rest)))
        array, f64 = np.array, np.float64

        if len(plans) == 1:
            ((only, args),) = plans

            def point_one(values: list[float]) -> list[float] | None:
                value, none_fired = live_point(array(values, f64), *args)
                if value != value:  # NaN: the aggregate is empty
                    if only.default is None:
                        return None
                    value = lean_default(only, none_fired)
                return [value]

            return point_one

        def point(values: list[float]) -> list[float] | None:
            x = array(values, f64)
            result = []
            for out, args in plans:
                value, none_fired = live_point(x, *args)
                if value != value:
                    if out.default is None:
                        return None
                    value = lean_default(out, none_fired)
                result.append(value)
            return result

        return point

    def _python_memberships(self) -> Callable[[list[float]], list[float]] | None:
        """Membership columns of one point in plain Python (with the complements appended when
        a rule uses ``not``), or None when an input term is not gauss/trap/tri."""
        terms: list[tuple[int, str, tuple[float, ...]]] = []
        order = sorted(self.columns.items(), key=lambda item: item[1])
        index = {v.name: i for i, v in enumerate(self.rb.inputs)}
        for (var_name, term_name), _col in order:
            term = self.rb.variable(var_name).term(term_name)
            i = index[var_name]
            if term.kind == "gauss":
                terms.append((i, "g", (float(term.params["mean"]), 1.0 / term.params["sigma"])))
            elif term.kind in TRAP_KINDS:
                a, b, c, d = corners(term)
                up = 1.0 / (b - a) if b > a else 0.0
                down = 1.0 / (d - c) if d > c else 0.0
                terms.append((i, "t", (a, b, c, d, up, down)))
            else:
                return None
        uses_not = self.antecedents.uses_not
        exp = math.exp

        def mixed(values: list[float]) -> list[float]:
            m = []
            for i, kind, p in terms:
                x = values[i]
                if kind == "g":
                    z = (x - p[0]) * p[1]
                    m.append(exp(-0.5 * z * z))
                else:
                    a, b, c, d, up, down = p
                    if b <= x <= c:
                        m.append(1.0)
                    elif x <= a or x >= d:
                        m.append(0.0)
                    elif x < b:
                        m.append((x - a) * up)
                    else:
                        m.append((d - x) * down)
            if uses_not:
                m += [1.0 - v for v in m]
            return m

        # exp(-0.5 ((x - mean) / sigma)^2) = exp(-z z) with z = (x - mean) sqrt(0.5) / sigma
        gauss = [(i, p[0], p[1] * math.sqrt(0.5)) for i, kind, p in terms if kind == "g"]

        def gauss_only(values: list[float]) -> list[float]:
            m = [exp(-(z := (values[i] - mu) * k) * z) for i, mu, k in gauss]
            if uses_not:
                m += [1.0 - v for v in m]
            return m

        return gauss_only if len(gauss) == len(terms) else mixed

    def _rule_table(self) -> tuple[list[int], list[int]] | None:
        """The two literal columns of every rule when each rule is ``a and b`` under the min
        AND with weight 1 (a rule table), else None."""
        ante = self.antecedents
        if ante.general or ante.and_prod or ante.and_norm or not ante.unit_weights:
            return None
        first, second = [0] * ante.n_rules, [0] * ante.n_rules
        for op, rule_idx, idx in ante.groups:
            if op != "and" or idx.shape[1] != 2:
                return None
            for r, (a, b) in zip(rule_idx.tolist(), idx.tolist()):
                first[r], second[r] = a, b
        return first, second

    def _python_firing(self) -> Callable[[list[float]], list[float]] | None:
        """Firing strengths of one point in plain Python, or None when the rule base has
        other input kinds than gauss/trap/tri or rules that are not flat and/or of literals."""
        ante = self.antecedents
        if ante.general or ante.and_norm or ante.or_norm:  # fuzzylite's norms: the numpy path
            return None
        memberships = self._python_memberships()
        if memberships is None:
            return None
        rules: list[tuple[bool, list[int], float]] = [(True, [], 1.0)] * ante.n_rules
        for op, rule_idx, idx in ante.groups:
            for r, lits in zip(rule_idx.tolist(), idx.tolist()):
                rules[r] = (op == "and", lits, float(ante.weights[r]))
        and_prod, or_probor = ante.and_prod, ante.or_probor
        weights = ante.weights.tolist()
        unit = ante.unit_weights
        # the rule-table case: every rule "a and b" with the min AND
        pairs_min = None
        if all(conj and len(lits) == 2 for conj, lits, _ in rules) and not and_prod:
            pairs_min = ([lits[0] for _, lits, _ in rules], [lits[1] for _, lits, _ in rules])

        def firing(values: list[float]) -> list[float]:
            m = memberships(values)
            if pairs_min is not None:
                get = m.__getitem__
                out = list(map(min, map(get, pairs_min[0]), map(get, pairs_min[1])))
                return out if unit else [v * w for v, w in zip(out, weights)]
            out = []
            for conj, lits, w in rules:
                v = m[lits[0]]
                for j in lits[1:]:
                    u = m[j]
                    if conj:
                        v = v * u if and_prod else (v if v < u else u)
                    else:
                        v = v + u - v * u if or_probor else (v if v > u else u)
                out.append(v * w)
            return out

        return firing


def _firing_tables(
    rb: RuleBase, columns: dict[tuple[str, str], int], ante: Antecedents
) -> tuple[Any, ...] | None:
    """The firing arguments of :func:`~fuzzytune.engines._kernels.live_point` (terms,
    rules, literals, weights, AND prod, OR probor), or None when an input term is not
    gauss/trap/tri, a rule is not flat, or the AND/OR is one of fuzzylite's norms."""
    if ante.general or ante.and_norm or ante.or_norm:
        return None
    k = kernels()
    index = {v.name: i for i, v in enumerate(rb.inputs)}
    terms = np.zeros((len(columns), 8))
    for (var_name, term_name), col in columns.items():
        term = rb.variable(var_name).term(term_name)
        if term.kind == "gauss":
            mean, sigma = float(term.params["mean"]), float(term.params["sigma"])
            terms[col, :4] = k.LIVE_GAUSS, index[var_name], mean, 1.0 / sigma
        elif term.kind in TRAP_KINDS:
            a, b, c, d = corners(term)
            up = 1.0 / (b - a) if b > a else 0.0
            down = 1.0 / (d - c) if d > c else 0.0
            terms[col] = k.LIVE_TRAP, index[var_name], a, b, c, d, up, down
        else:
            return None
    per_rule: list[tuple[int, list[int]]] = [(1, [])] * ante.n_rules
    for op, rule_idx, idx in ante.groups:
        for r, lits in zip(rule_idx.tolist(), idx.tolist()):
            per_rule[r] = (int(op == "and"), lits)
    rules = np.zeros((ante.n_rules, 3), dtype=np.int64)
    flat: list[int] = []
    for r, (conj, lits) in enumerate(per_rule):
        rules[r] = len(flat), len(flat) + len(lits), conj
        flat += lits
    return (
        terms,
        rules,
        np.array(flat, dtype=np.int64),
        np.ascontiguousarray(ante.weights, dtype=np.float64),
        bool(ante.and_prod),
        bool(ante.or_probor),
    )
