"""The compiled kernel (``fuzzytune.engines._kernels``, numba: the engine's only exact
implementation of the max/min/sum/probor sweeps, envelopes and tie rules over trap/tri terms)
against brute force and against the independent sampled fallback (``compiled=False``:
numpy, ``fuzzytune.engines.sampled``), on random trap/tri rule bases (both implications,
probor + prod included), hand-built ties, many rules, and a run without numba.

``_compare``: every point is also evaluated by the sampled fallback at 4001 samples; wherever
the two differ by more than the fallback's stated bound (two sample steps here, to leave room
for the reference's own step), and on the first point of every rule base whatever they
give, the kernel must match the brute force (``dense_reference``, rule by rule) to 1e-6 of
the span (two reference steps, 2e-5, for the maxima) plus three times the reference's own
discretisation error.
Together with the brute-force checks of ``test_engine_combinations.py``/``test_engine_ties.py``
and the hand values of ``test_engine_hand.py`` (which run the kernel, the default), that is
the evidence.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from _systems import dense_reference, many_rules, maxima_unambiguous, paper_like, random_rulebase

from fuzzytune.engines import _kernels
from fuzzytune.engines._samples import defuzzify_samples
from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.sampled import SampledSet
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")

AGGREGATIONS = ("max", "min", "sum", "probor")
DEFUZZ = ("centroid", "bisector", "mom", "som", "lom")


def _pl_term(rng: np.random.Generator, name: str, lo: float, hi: float) -> Term:
    """A random trap/tri term: corners may leave the range, edges may be vertical, and
    corners may coincide with the range ends or with each other."""
    span = hi - lo
    pts = np.sort(rng.uniform(lo - 0.2 * span, hi + 0.2 * span, 4))
    if rng.uniform() < 0.3:
        pts[1] = pts[0]  # vertical left edge
    if rng.uniform() < 0.3:
        pts[2] = pts[3]  # vertical right edge
    if rng.uniform() < 0.2:
        pts = np.clip(pts, lo, hi)  # corners on the range ends
    a, b, c, d = (float(p) for p in pts)
    if rng.uniform() < 0.4:
        return Term(name, "tri", {"a": a, "b": 0.5 * (b + c), "c": d})
    return Term(name, "trap", {"a": a, "b": b, "c": c, "d": d})


def _pl_rulebase(rng: np.random.Generator, **methods: object) -> RuleBase:
    """A random rule base (tests/_systems.random_rulebase) with trap/tri outputs only."""
    rb = random_rulebase(rng, **methods)
    outputs = tuple(
        Variable(
            o.name,
            o.range,
            terms=tuple(_pl_term(rng, t.name, *o.range) for t in o.terms),
            default=o.default,
        )
        for o in rb.outputs
    )
    return RuleBase(rb.name, rb.inputs, outputs, rb.rules, rb.methods)


def _higher_narrow_peak(
    slow: FastEngine, o: int, row: np.ndarray, exact: float, sampled: float
) -> bool:
    """Whether the kernel's maximum is a peak narrower than the fallback's step that rises
    above every sample: the aggregate on a fine grid (2001 points, 1e-3 of the span either
    side of the kernel's answer) tops the fallback's whole sampled aggregate, and the
    sampled answer is not maximal there (a sampler cannot see such a peak; the kernel must)."""
    out = slow._outputs[o]
    assert out.sampled is not None
    h = out.set_strengths(slow.firing(row[None, :]))
    coarse = out.sampled.aggregate(h)[0]
    half = 1e-3 * (out.hi - out.lo)
    local = SampledSet(
        out.terms,
        out.set_term,
        max(out.lo, exact - half),
        min(out.hi, exact + half),
        2001,
        out.aggregation,
        out.prod,
    ).aggregate(h)[0]
    return bool(local.max() > coarse.max() * (1 + 1e-12)) and abs(exact - sampled) > half


# the fallback's aggregate of a sampled output at given points depends on the aggregation,
# not on the defuzzifier: the five defuzzifiers of one system share it (a few entries kept)
_FALLBACK_AGGREGATES: dict[tuple[object, ...], np.ndarray] = {}


def _fallback_values(slow: FastEngine, x: np.ndarray) -> np.ndarray:
    """``slow.evaluate_array(x)`` (the sampled fallback; defaults where the set is empty),
    each output's sampled aggregate computed once per rule base (defuzzifier aside) and
    points, then defuzzified by the fallback's own ``defuzzify_samples``."""
    outs = slow._outputs
    if not all(o.sampled is not None and o.default is not None for o in outs):
        return slow.evaluate_array(x)
    key = (slow.rb.with_methods(defuzzification="centroid"), x.tobytes())
    y = np.empty((len(x), len(outs)))
    firing = None
    for out in outs:
        assert out.sampled is not None and out.default is not None  # checked above
        agg = _FALLBACK_AGGREGATES.get((*key, out.name))
        if agg is None:
            firing = slow.firing(slow._apply_policies(x)[0]) if firing is None else firing
            agg = out.sampled.aggregate(out.set_strengths(firing))
            if len(_FALLBACK_AGGREGATES) >= 4:
                _FALLBACK_AGGREGATES.clear()
            _FALLBACK_AGGREGATES[(*key, out.name)] = agg
        value, empty = defuzzify_samples(out.defuzzification, out.universe, agg)
        value[empty] = out.default
        y[:, out.index] = value
    return y


def _compare(rb: RuleBase, x: np.ndarray, sample: int = 0) -> None:
    """The kernel vs the sampled fallback; wherever they differ by more than the fallback's
    bound, and on the first ``sample`` points, the kernel must match brute force.

    A genuine near-tie is not decidable by a sampler: where a second local maximum comes
    within 1e-4 of the top (``maxima_unambiguous``: an isolated peak touching a plateau's
    height, two saturated probor bands 1e-12 apart), which of the two is the top depends on
    round-off while the grid sees neither exactly; those rows are skipped, as in
    ``test_engine_combinations.py``.
    """
    fast = FastEngine(rb)
    for name, mode in fast.modes.items():
        assert fast.backends[name] == ("numpy" if mode in ("additive", "none") else "numba")
    spans = [var.range[1] - var.range[0] for var in rb.outputs]
    slow = FastEngine(rb.with_methods(resolution=4001), compiled=False)  # step: span / 4000
    assert set(slow.backends.values()) == {"numpy"}
    assert set(slow.modes.values()) <= {"sampled", "additive", "none"}
    yf = fast.evaluate_array(x)
    ys = _fallback_values(slow, x)
    maxima = rb.methods.defuzzification in ("mom", "som", "lom")
    for o, var in enumerate(rb.outputs):
        span = spans[o]
        check = ~(np.abs(yf[:, o] - ys[:, o]) <= 2 * span / 4000)
        check[:sample] = True
        rows = np.flatnonzero(check)
        if maxima and len(rows):
            rows = rows[maxima_unambiguous(rb, x[rows], atol=1e-3 * span, rtol=1e-4)]
        for i in rows:
            if maxima and i >= sample and _higher_narrow_peak(slow, o, x[i], yf[i, o], ys[i, o]):
                continue
            point = dict(zip(rb.input_names, x[i]))
            ref = dense_reference(rb, point, span / 100_000)[var.name]
            coarse = dense_reference(rb, point, span / 10_000)[var.name]
            if np.isnan(ref):
                assert yf[i, o] == var.default
                continue
            estimate = abs(ref - coarse)
            tol = (2e-5 if maxima else 1e-6) * span + 3 * estimate  # maxima: 2 reference steps
            assert abs(yf[i, o] - ref) <= tol, (fast.modes, x[i], yf[i, o], ys[i, o], ref)


@pytest.mark.parametrize("implication", ["min", "prod"])
@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize("agg", AGGREGATIONS)
def test_kernel_on_random_rule_bases(agg, defuzz, implication):
    seed = 7 + AGGREGATIONS.index(agg) * 10 + DEFUZZ.index(defuzz) + 100 * (implication == "min")
    rng = np.random.default_rng(seed)
    for k in range(6):
        rb = _pl_rulebase(rng, aggregation=agg, defuzzification=defuzz, implication=implication)
        lo = np.array([v.range[0] for v in rb.inputs])
        hi = np.array([v.range[1] for v in rb.inputs])
        x = rng.uniform(lo, hi, (300, len(lo)))
        _compare(rb, x, sample=int(k == 0))  # one point against brute force whatever


def _strength_rulebase(rng: np.random.Generator, **methods: object) -> RuleBase:
    """One output whose rule r fires at exactly input ``s{r}`` (term ``id``: mu(x) = x), so
    the points ARE the strengths: the families random antecedents rarely give.

    The output range is narrow and far from 0 or wide (1e-3 .. 1e3 at up to |50|), terms
    leave it, have vertical edges, coincide with each other or lie wholly outside.
    """
    lo = float(rng.uniform(-50, 10))
    hi = lo + float(rng.choice([1e-3, 1.0, 30.0, 1e3]) * rng.uniform(0.5, 2))
    terms = [_pl_term(rng, f"u{j}", lo, hi) for j in range(int(rng.integers(1, 6)))]
    if rng.uniform() < 0.1:  # a term wholly outside the range
        terms[0] = Term("u0", "tri", {"a": hi + 1.0, "b": hi + 2.0, "c": hi + 3.0})
    if len(terms) > 1 and rng.uniform() < 0.3:  # a coincident term
        twin = terms[int(rng.integers(len(terms)))]
        terms.append(Term(f"u{len(terms)}", twin.kind, dict(twin.params)))
    ident = Term("id", "trap", {"a": 0.0, "b": 1.0, "c": 1.0, "d": 1.0})
    n_rules = int(rng.integers(1, 13))
    inputs = tuple(Variable(f"s{r}", (0.0, 1.0), terms=(ident,)) for r in range(n_rules))
    out = Variable("y", (lo, hi), terms=tuple(terms), default=lo - 1.0)
    rules = tuple(
        Rule(Is(f"s{r}", "id"), (("y", terms[int(rng.integers(len(terms)))].name),))
        for r in range(n_rules)
    )
    return RuleBase("strengths", inputs, (out,), rules, Methods(**methods))  # type: ignore[arg-type]


def _strengths(rng: np.random.Generator, n: int, n_rules: int) -> np.ndarray:
    """Strengths with ties and extremes: uniform, tiny (1e-17 .. 1e-3), 0, 1, or a copy of
    another rule's."""
    f = rng.uniform(0.0, 1.0, (n, n_rules))
    kind = rng.integers(0, 6, (n, n_rules))
    f = np.where(kind == 1, 10.0 ** rng.uniform(-17, -3, (n, n_rules)), f)
    f = np.where(kind == 2, 0.0, f)
    f = np.where(kind == 3, 1.0, f)
    copy = np.take_along_axis(f, rng.integers(0, n_rules, (n, n_rules)), axis=1)
    return np.where(kind == 4, copy, f)


@pytest.mark.parametrize("implication", ["min", "prod"])
@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize("agg", AGGREGATIONS)
def test_both_paths_on_tiny_tied_and_saturated_strengths(agg, defuzz, implication):
    """Rounded clip points and crossings next to low plateaus (h down to 1e-17), peaks
    that must keep their exact height on narrow terms far from 0, coincident terms with
    different clip heights, clip points rounded onto a corner or clipped to a range end."""
    seed = 500 + AGGREGATIONS.index(agg) * 10 + DEFUZZ.index(defuzz) + 100 * (implication == "min")
    rng = np.random.default_rng(seed)
    for _ in range(4):
        rb = _strength_rulebase(
            rng, aggregation=agg, defuzzification=defuzz, implication=implication
        )
        x = _strengths(rng, 150, len(rb.inputs))
        _compare(rb, x)


@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize("agg", AGGREGATIONS)
def test_kernel_on_the_paper_system_and_400_rules(agg, defuzz):
    rng = np.random.default_rng(3)
    x = rng.uniform([0.0, 0.0], [1.0, 4.0], (500, 2))
    # the 400-rule system on fewer points: its fallback samples 400 implied sets per point
    # (probor does not merge rules per term), its brute force costs ~5 s a point
    for rb, rows, brute in ((paper_like(), 500, 2), (many_rules(400), 60, 1)):
        methods = rb.methods.replace(aggregation=agg, defuzzification=defuzz)
        rb = RuleBase(rb.name, rb.inputs, rb.outputs, rb.rules, methods)
        _compare(rb, x[:rows])
        if agg != "min" and defuzz in ("centroid", "bisector"):
            span = rb.outputs[0].range[1] - rb.outputs[0].range[0]
            y = FastEngine(rb).evaluate_array(x[:2])
            for i in range(brute):
                point = dict(zip(rb.input_names, x[i]))
                ref = dense_reference(rb, point, span / (200_000 if brute > 1 else 50_000))["step"]
                assert abs(y[i, 0] - ref) <= 1e-6 * span


def _one_output(terms, rules, agg, defuzz, implication="min", out_range=(0.0, 10.0)):
    x = Variable(
        "x",
        (0.0, 1.0),
        terms=(
            Term("lo", "tri", {"a": 0.0, "b": 0.0, "c": 1.0}),
            Term("hi", "tri", {"a": 0.0, "b": 1.0, "c": 1.0}),
            Term("all", "trap", {"a": 0.0, "b": 0.0, "c": 1.0, "d": 1.0}),
        ),
    )
    y = Variable("y", out_range, terms=terms, default=-1.0)
    return RuleBase(
        "ties",
        (x,),
        (y,),
        tuple(Rule(Is("x", a), (("y", t),)) for a, t in rules),
        Methods(aggregation=agg, defuzzification=defuzz, implication=implication),
    )


@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize("agg", AGGREGATIONS)
def test_kernel_ties_symmetric_coincident_saturated(agg, defuzz):
    """Symmetric twin peaks, coincident terms, vertical edges, a saturated probor."""
    twin = (
        Term("l", "tri", {"a": 1.0, "b": 3.0, "c": 5.0}),
        Term("r", "tri", {"a": 5.0, "b": 7.0, "c": 9.0}),
        Term("l2", "tri", {"a": 1.0, "b": 3.0, "c": 5.0}),  # coincides with l
        Term("wall", "trap", {"a": 2.0, "b": 2.0, "c": 8.0, "d": 8.0}),  # vertical edges
    )
    cases = [
        [("lo", "l"), ("hi", "r")],
        [("lo", "l"), ("lo", "l2"), ("hi", "r")],
        [("all", "wall"), ("lo", "l"), ("hi", "r")],
        [("all", "l"), ("all", "r"), ("all", "wall")],
    ]
    xs = np.array([[0.0], [0.25], [0.5], [0.75], [1.0], [1e-12], [1 - 1e-12]])
    for rules in cases:
        for implication in ("min", "prod"):
            rb = _one_output(twin, rules, agg, defuzz, implication)
            _compare(rb, xs, sample=0)
    # the symmetric case decides exactly: x = 0.5 fires l and r at 0.5, so the aggregate
    # is two plateaus [2, 4] and [6, 8] of height 0.5
    rb = _one_output(twin, cases[0], agg, defuzz)
    y = FastEngine(rb).evaluate_array(np.array([[0.5]]))[0, 0]
    if agg == "min":
        assert y == -1.0  # l and r do not overlap: the min aggregate is empty
    elif defuzz in ("centroid", "bisector", "mom"):
        # the half-area point of the probor bisector sits where the aggregate touches 0
        # (area ~ (x - 5)^2 there): its bracketed Newton stops at ~sqrt(eps) * span
        tol = 1e-7 if (agg, defuzz) == ("probor", "bisector") else 1e-9
        assert y == pytest.approx(5.0, abs=tol)
    elif defuzz == "som":
        assert y == pytest.approx(2.0, abs=1e-9)
    else:
        assert y == pytest.approx(8.0, abs=1e-9)


def test_without_numba_the_sampled_fallback_runs_within_its_bound():
    """FUZZYTUNE_NO_NUMBA=1: numba is never imported, the trap/tri outputs of the kernel's
    modes are sampled (numpy) on the rule file's resolution or on what max_error needs, and
    agree with the kernel within the stated bound, one sample step."""
    code = """
import json, sys
import numpy as np
sys.path.insert(0, "tests")
from _systems import paper_like
from fuzzytune.engines import _kernels
from fuzzytune.engines._samples import defuzzify_samples
from fuzzytune.engines.fast import FastEngine
assert not _kernels.AVAILABLE
x = np.random.default_rng(2).uniform([0, 0], [1, 4], (200, 2))
out = {}
for agg, d, e in [("probor", "bisector", None), ("max", "mom", None),
                  ("min", "centroid", None), ("sum", "lom", 0.01)]:
    eng = FastEngine(paper_like(), aggregation=agg, defuzzification=d, max_error=e)
    assert eng.backends == {"step": "numpy"} and eng.modes == {"step": "sampled"}
    out[agg + "/" + d] = [eng.resolutions["step"], eng.evaluate_array(x)[:, 0].tolist()]
assert "numba" not in sys.modules
print(json.dumps(out))
"""
    env = dict(os.environ, FUZZYTUNE_NO_NUMBA="1")
    run = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    results = json.loads(run.stdout)
    rb = paper_like()
    x = np.random.default_rng(2).uniform([0, 0], [1, 4], (200, 2))
    span = rb.outputs[0].range[1] - rb.outputs[0].range[0]
    assert results["sum/lom"][0] == max(rb.methods.resolution, int(np.ceil(span / 0.01)) + 1)
    for key, (resolution, values) in results.items():
        agg, defuzz = key.split("/")
        e = FastEngine(rb, aggregation=agg, defuzzification=defuzz)
        assert e.backends == {"step": "numba"}
        exact = e.evaluate_array(x)[:, 0]
        step = span / (resolution - 1)
        ok = np.abs(np.array(values) - exact) <= step
        if defuzz in ("mom", "som", "lom"):  # near-ties are not the sampler's to decide
            ok |= ~maxima_unambiguous(
                rb.with_methods(aggregation=agg, defuzzification=defuzz), x, atol=step, rtol=1e-4
            )
        assert ok.all(), (key, np.flatnonzero(~ok)[:5])


def test_threads_split_rows_without_changing_results():
    rng = np.random.default_rng(11)
    x = rng.uniform([0.0, 0.0], [1.0, 4.0], (5000, 2))
    for agg, defuzz in (("max", "mom"), ("sum", "bisector"), ("probor", "centroid")):
        rb = paper_like()
        one = FastEngine(rb, aggregation=agg, defuzzification=defuzz).evaluate_array(x)
        two = FastEngine(rb, aggregation=agg, defuzzification=defuzz, threads=2)
        np.testing.assert_array_equal(two.evaluate_array(x), one)  # same arithmetic per row
        assert two.threads == 2
    for bad in (-1, 1.5, "2", True, np.bool_(True), np.float64(2.0), None):
        with pytest.raises(EngineError, match="threads must be an integer >= 0"):
            FastEngine(paper_like(), threads=bad)
    assert FastEngine(paper_like(), threads=np.int64(2)).threads == 2  # NumPy integers count
    assert FastEngine(paper_like(), max_error=np.float32(0.5), compiled=False).resolutions


@pytest.mark.parametrize("defuzz", DEFUZZ)
def test_probor_with_tiny_strengths_is_redone_in_logs(defuzz):
    """Rules firing at 1e-9..1e-30: probor's product form (1 - C prod (1 - mu)^K) would
    round the aggregate to 0; the kernel sees the aggregate is too small for products and
    redoes the row in logs (-expm1(log C + sum K log1p(-mu))), as the numpy path does."""
    base = paper_like()
    x = np.random.default_rng(5).uniform([0.0, 0.0], [1.0, 4.0], (40, 2))
    for weight in (1e-9, 1e-30):
        rules = tuple(Rule(r.antecedent, r.consequents, weight, r.label) for r in base.rules)
        methods = base.methods.replace(aggregation="probor", defuzzification=defuzz)
        rb = RuleBase(base.name, base.inputs, base.outputs, rules, methods)
        fast = FastEngine(rb)
        assert fast.backends == {"step": "numba"}
        _compare(rb, x)  # the kernel agrees with the fallback within its bound, or brute force
        y = fast.evaluate_array(x[:2])
        assert fast.stats.defaulted["step"] == 0  # never mistaken for an empty aggregate
        if defuzz in ("centroid", "bisector"):
            for i in range(2):
                point = dict(zip(rb.input_names, x[i]))
                ref = dense_reference(rb, point, 45.0 / 200_000)["step"]
                # the clipped sets are ~1e-9-high bands with near-vertical edges: the
                # sampled reference is off by O(step) there; its error is estimated from
                # a coarser grid, as in test_engine_combinations.py
                coarse = dense_reference(rb, point, 45.0 / 20_000)["step"]
                assert abs(y[i, 0] - ref) <= 1e-6 * 45.0 + 3 * abs(ref - coarse)


@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize("agg", AGGREGATIONS)
def test_many_overlapping_terms(agg, defuzz):
    """12 wide output terms that all overlap (every segment has up to 12 sloped shares: the
    kernel's probor factor table grows, max/min envelopes walk 12 lines)."""
    x = Variable(
        "x",
        (0.0, 1.0),
        terms=tuple(
            Term(f"x{i}", "tri", {"a": i / 12 - 0.3, "b": i / 12, "c": i / 12 + 0.3})
            for i in range(12)
        ),
    )
    terms = tuple(
        Term(f"y{i}", "tri", {"a": -10.0 + i, "b": 0.4 * i, "c": 12.0 + i}) for i in range(12)
    )
    y = Variable("y", (-5.0, 15.0), terms=terms, default=-5.0)
    rules = tuple(
        Rule(Is("x", f"x{i}"), (("y", f"y{(i * 5 + j) % 12}"),)) for i in range(12) for j in (0, 1)
    )
    for implication in ("min", "prod"):
        rb = RuleBase(
            "overlap",
            (x,),
            (y,),
            rules,
            Methods(aggregation=agg, defuzzification=defuzz, implication=implication),
        )
        xs = np.linspace(0.0, 1.0, 41)[:, None]
        _compare(rb, xs)


@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize("agg", AGGREGATIONS)
def test_degenerate_output_terms(agg, defuzz):
    """Rectangles (two vertical edges), terms outside the range, a term touching the range at
    one point (membership 0 there), a term cut by the range end."""
    terms = (
        Term("rect", "trap", {"a": 3.0, "b": 3.0, "c": 5.0, "d": 5.0}),
        Term("out", "tri", {"a": 11.0, "b": 12.0, "c": 13.0}),
        Term("touch", "tri", {"a": -3.0, "b": -1.0, "c": 0.0}),
        Term("edge", "trap", {"a": 9.0, "b": 10.0, "c": 12.0, "d": 14.0}),
    )
    combos = [("out",), ("touch",), ("touch", "edge"), ("rect", "edge", "out"), ("rect",)]
    xs = np.array([[0.0], [0.3], [0.5], [1.0]])
    for combo in combos:
        rules = [("lo" if i % 2 == 0 else "hi", combo[i % len(combo)]) for i in range(3)]
        for implication in ("min", "prod"):
            rb = _one_output(terms, rules, agg, defuzz, implication)
            _compare(rb, xs)


def test_cold_cache_is_detected_and_announced_in_one_line(tmp_path, capsys):
    """A warm numba cache loads silently; a cold one (a fresh install: here an empty
    NUMBA_CACHE_DIR) is detected before anything compiles, so the engine can say so on
    stderr in one line (the compile itself is timed in benchmarks/bench_engine.py)."""
    FastEngine(paper_like(), aggregation="max", defuzzification="som").step(zncc=0.4, depth=1.0)
    assert _kernels.cache_is_warm()
    _kernels.ensure_compiled()  # done already: silent
    assert capsys.readouterr().err == ""
    code = "from fuzzytune.engines import _kernels; print(_kernels.cache_is_warm())"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    run = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert run.stdout.strip() == "False"
    assert _kernels.NOTICE.startswith("fuzzytune: compiling") and "\n" not in _kernels.NOTICE
