"""pwl (point-list) output terms in the exact modes (issue 20): the compiled kernel's exact /
maxima / quadrature modes and the additive closed form, against hand-computed values, a
brute force on 2,000,001 samples, scikit-fuzzy's defuzzifiers on a dense universe, and the
same terms written as trap/tri; the no-numba fallback samples them within its bound; the
live path returns the batch values; the frozen rule-base artifact carries them exactly.

Tolerances: the brute force reads the aggregate as the polyline through its samples (step
s = 5e-6 here): centroid/bisector within 1e-4 (jumps cost O(s) each), maxima within 2e-5
(a maximal set's ends are found to one step); the old sampled mode at the file's resolution
(step 0.01) would miss both.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from _engine_bound import needs_kernel

from fuzzytune import frozen
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import ExportError
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.mf_kinds import evaluate_term
from fuzzytune.rulebase.model import Is, Methods, Or, Rule, RuleBase, Term, Variable

LO, HI = 0.0, 10.0
AGGREGATIONS = ("max", "sum", "min", "probor")
DEFUZZ = ("centroid", "bisector", "mom", "som", "lom")
EXACT_MODES = {"exact", "maxima", "quadrature", "additive"}


def pwl(name: str, *points: tuple[float, float]) -> Term:
    return Term(name, "pwl", {}, points=tuple((float(x), float(y)) for x, y in points))


#: degrees below 1 everywhere, the first y held from the range start, steps, a triangle
#: peaking at 0.6, a point beyond the range end (the last y 0.5 -> 2/3 at x = 10), a trapezoid
TERMS = (
    pwl("low", (1, 0.4), (2, 0.9), (3, 0.9), (4, 0)),
    pwl("step", (3, 0), (3, 0.7), (5, 0.7), (5, 0.3), (6, 0.3), (7, 0)),
    pwl("peak", (5, 0), (6.5, 0.6), (8, 0)),
    pwl("high", (7, 0), (8.5, 0.8), (9, 0.5), (12, 1.0)),
    Term("mid", "trap", {"a": 2.0, "b": 4.0, "c": 6.0, "d": 8.0}),
)
#: the consequent of each rule (two rules on three terms: grouped sum/probor levels)
CONSEQUENTS = ("low", "low", "step", "step", "peak", "high", "high", "mid")


def rulebase(terms=TERMS, consequents=CONSEQUENTS, **methods: object) -> RuleBase:
    """One output over ``terms``; rule r concludes on ``consequents[r]`` and fires on ``x is
    r<r>`` (a triangle per rule; most tests pass the firing strengths to the output directly)."""
    n = len(consequents)
    names = tuple(
        Term(
            f"r{r}",
            "tri",
            {"a": (r + 0.5) / n - 0.35, "b": (r + 0.5) / n, "c": (r + 0.5) / n + 0.35},
        )
        for r in range(n)
    )
    x = Variable("x", (0.0, 1.0), terms=names)
    out = Variable("y", (LO, HI), terms=tuple(terms))
    rules = tuple(
        Rule(Is("x", f"r{r}"), (("y", t),), label=f"rule {r}") for r, t in enumerate(consequents)
    )
    return RuleBase("pwl-exact", (x,), (out,), rules, Methods(**methods))  # type: ignore[arg-type]


def defuzzify(rb: RuleBase, firing: np.ndarray, compiled: bool = True) -> tuple[str, np.ndarray]:
    out = FastEngine(rb, compiled=compiled)._outputs[0]
    value, _ = out.defuzzify(np.ascontiguousarray(firing, dtype=np.float64))
    return out.mode, value


# ---------------------------------------------------------------------------- brute force
N_SAMPLES = 2_000_001
_U = np.linspace(LO, HI, N_SAMPLES)
_MU: dict[tuple[object, ...], np.ndarray] = {}
_DONE: dict[tuple[object, ...], dict[str, float]] = {}


def brute_force(rb: RuleBase, firing_row: np.ndarray) -> dict[str, float]:
    """The aggregate on 2,000,001 samples, each term by ``mf_kinds.evaluate_term`` (the
    rule files' own evaluation), defuzzified as the polyline through the samples: every
    defuzzifier's value (NaN where empty)."""
    m = rb.methods
    key = (m.aggregation, m.implication, tuple(firing_row), _term_keys(rb), _rule_keys(rb))
    if key not in _DONE:
        _DONE[key] = _brute_force(rb, firing_row)
    return _DONE[key]


def _term_key(term: Term) -> tuple[object, ...]:
    return (term.name, term.kind, tuple(sorted(term.params.items())), term.points)


def _term_keys(rb: RuleBase) -> tuple[object, ...]:
    return tuple(_term_key(t) for t in rb.outputs[0].terms)


def _rule_keys(rb: RuleBase) -> tuple[object, ...]:
    return tuple(r.consequents for r in rb.rules)


def _brute_force(rb: RuleBase, firing_row: np.ndarray) -> dict[str, float]:
    m = rb.methods
    out = rb.outputs[0]
    agg = None
    for h, rule in zip(firing_row, rb.rules):
        term = out.term(rule.consequents[0][1])
        key = _term_key(term)
        if key not in _MU:
            _MU[key] = evaluate_term(term, _U)
        mu = _MU[key]
        implied = np.minimum(h, mu) if m.implication == "min" else h * mu
        if agg is None:
            agg = implied
        elif m.aggregation == "max":
            agg = np.maximum(agg, implied)
        elif m.aggregation == "min":
            agg = np.minimum(agg, implied)
        elif m.aggregation == "sum":
            agg = agg + implied
        else:
            agg = agg + implied - agg * implied
    assert agg is not None
    top = agg.max()
    if not top > 0:
        return dict.fromkeys(DEFUZZ, math.nan)
    where = _U[agg >= top * (1 - 1e-12)]
    area = 0.5 * (agg[:-1] + agg[1:]) * np.diff(_U)
    total = area.sum()
    u0, u1 = _U[:-1], _U[1:]
    moment = np.diff(_U) * (u0 * (2 * agg[:-1] + agg[1:]) + u1 * (agg[:-1] + 2 * agg[1:])) / 6
    cum = np.concatenate([[0.0], np.cumsum(area)])
    left = np.interp(0.5 * total, cum, _U)
    right = np.interp(0.5 * total, (total - cum)[::-1], _U[::-1])
    return {
        "centroid": float(moment.sum() / total),
        "bisector": float(0.5 * (left + right)),
        "mom": float(where.mean()),
        "som": float(where[0]),
        "lom": float(where[-1]),
    }


#: strengths: everything unclipped (the terms' own shapes), mixed, small, and some rules off
FIRING = np.array(
    [
        [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
        [0.55, 0.2, 0.35, 0.8, 0.45, 0.6, 0.15, 0.3],
        [0.05, 0.0, 0.02, 0.04, 0.0, 0.03, 0.01, 0.0],
        [0.0, 0.0, 0.65, 0.1, 0.25, 0.0, 0.7, 0.5],
    ]
)


@needs_kernel
@pytest.mark.parametrize("implication", ["min", "prod"])
@pytest.mark.parametrize("aggregation", AGGREGATIONS)
def test_every_combination_against_the_brute_force(aggregation, implication):
    """All five defuzzifiers; min aggregation is empty wherever one rule is off (NaN both)."""
    base = rulebase(aggregation=aggregation, implication=implication)
    refs = [brute_force(base, row) for row in FIRING]
    for d in DEFUZZ:
        rb = rulebase(aggregation=aggregation, defuzzification=d, implication=implication)
        mode, value = defuzzify(rb, FIRING)
        assert mode in EXACT_MODES, (aggregation, d, implication, mode)
        tol = 2e-5 if d in ("mom", "som", "lom") else 1e-4
        for row, v, by_method in zip(FIRING, value, refs):
            ref = by_method[d]
            if math.isnan(ref):
                assert math.isnan(v), (aggregation, d, implication, row)
            else:
                assert abs(v - ref) <= tol, (aggregation, d, implication, row, v, ref)


def _as_pwl(term: Term) -> Term:
    p = term.params
    a, b, c = float(p["a"]), float(p["b"]), float(p["c"])
    d = float(p["d"]) if term.kind == "trap" else c
    c = c if term.kind == "trap" else b
    return pwl(term.name, (a, 0), (b, 1), (c, 1), (d, 0))


@needs_kernel
def test_a_pwl_equal_to_a_trap_gives_the_trap_result_exactly():
    """trap/tri terms (vertical edges, corners beyond the range, a shared corner) and the same
    terms as point lists: identical values in every combination (one code path; without the
    kernel the sampled mode evaluates each kind by its own formula, equal to round-off)."""
    traps = (
        Term("a", "trap", {"a": -3.0, "b": -1.0, "c": 1.5, "d": 3.0}),
        Term("b", "tri", {"a": 1.0, "b": 3.0, "c": 5.5}),
        Term("c", "trap", {"a": 4.0, "b": 4.0, "c": 6.0, "d": 7.5}),
        Term("d", "tri", {"a": 6.0, "b": 9.0, "c": 13.0}),
    )
    consequents = ("a", "a", "b", "c", "c", "d")
    rng = np.random.default_rng(20)
    firing = np.concatenate([rng.uniform(0, 1, (30, 6)), np.ones((1, 6)), np.eye(6)])
    firing[rng.uniform(size=firing.shape) < 0.15] = 0.0
    for agg in AGGREGATIONS:
        for d in DEFUZZ:
            for imp in ("min", "prod"):
                methods = {"aggregation": agg, "defuzzification": d, "implication": imp}
                mode, ours = defuzzify(rulebase(traps, consequents, **methods), firing)
                mode_p, theirs = defuzzify(
                    rulebase(tuple(_as_pwl(t) for t in traps), consequents, **methods), firing
                )
                assert mode == mode_p
                np.testing.assert_array_equal(ours, theirs, err_msg=str(methods))


#: hand values of mom/som/lom: the maximal set reaches MAX_RTOL * top / slope (~1e-12) down
#: a slope next to a plateau (docs/engine.md, "maximal")
BAND = 1e-10


def _one(term: Term, h: float, **methods: object) -> float:
    return float(defuzzify(rulebase((term,), ("t",), **methods), np.array([[h]]))[1][0])


@needs_kernel
def test_hand_computed_triangle_peaking_at_six_tenths():
    """(1, 0), (2, 0.6), (5, 0): unclipped, clipped at 0.3 (min) and scaled by 0.5 (prod)."""
    t = pwl("t", (1, 0), (2, 0.6), (5, 0))
    for agg in AGGREGATIONS:
        assert _one(t, 1.0, aggregation=agg) == pytest.approx(8 / 3, abs=1e-12)
        assert _one(t, 1.0, aggregation=agg, defuzzification="bisector") == pytest.approx(
            5 - math.sqrt(6), abs=1e-12
        )
        for d in ("mom", "som", "lom"):  # an isolated peak
            assert _one(t, 1.0, aggregation=agg, defuzzification=d) == pytest.approx(2.0, abs=BAND)
    # clipped at 0.3: (1, 0), (1.5, 0.3), (3.5, 0.3), (5, 0)
    assert _one(t, 0.3) == pytest.approx(25 / 9, abs=1e-12)
    assert _one(t, 0.3, defuzzification="mom") == pytest.approx(2.5, abs=1e-12)
    assert _one(t, 0.3, defuzzification="som") == pytest.approx(1.5, abs=BAND)
    assert _one(t, 0.3, defuzzification="lom") == pytest.approx(3.5, abs=BAND)
    assert _one(t, 0.3, aggregation="sum") == pytest.approx(25 / 9, abs=1e-12)  # additive
    for agg in AGGREGATIONS:
        assert _one(t, 0.5, aggregation=agg, implication="prod") == pytest.approx(8 / 3, abs=1e-12)
        assert _one(
            t, 0.5, aggregation=agg, implication="prod", defuzzification="mom"
        ) == pytest.approx(2.0, abs=BAND)


@needs_kernel
def test_hand_computed_steps_and_held_ends():
    """A step 0 -> 0.8 -> 0.2 -> 0; the first y (0.5) held from the range start; the last y
    (0.4) held to the range end; two tied plateaus at 0.5 (mom weighs them by length)."""
    step = pwl("t", (2, 0), (2, 0.8), (6, 0.8), (6, 0.2), (8, 0.2), (8, 0))
    expected = {"centroid": 13 / 3, "bisector": 4.25, "mom": 4.0, "som": 2.0, "lom": 6.0}
    for agg in AGGREGATIONS:
        for d, v in expected.items():
            assert _one(step, 1.0, aggregation=agg, defuzzification=d) == pytest.approx(
                v, abs=1e-12
            ), (agg, d)
    for d, v in {"centroid": 5.0, "bisector": 5.0, "mom": 5.0, "som": 2.0, "lom": 8.0}.items():
        assert _one(step, 0.2, defuzzification=d) == pytest.approx(v, abs=1e-12), d
    start = pwl("t", (3, 0.5), (5, 0))
    expected = {"centroid": 49 / 24, "mom": 1.5, "som": 0.0, "lom": 3.0}
    for d, v in expected.items():
        assert _one(start, 1.0, defuzzification=d) == pytest.approx(v, abs=BAND), d
    end = pwl("t", (6, 0), (8, 0.4))
    expected = {"centroid": 76 / 9, "mom": 9.0, "som": 8.0, "lom": 10.0}
    for d, v in expected.items():
        assert _one(end, 1.0, aggregation="sum", defuzzification=d) == pytest.approx(v, abs=BAND), d
    left = pwl("a", (0, 0.5), (2, 0.5), (3, 0))
    right = pwl("b", (6, 0), (7, 0.5), (10, 0.5))
    rb = rulebase((left, right), ("a", "b"), defuzzification="mom")
    assert defuzzify(rb, np.ones((1, 2)))[1][0] == pytest.approx(5.5, abs=1e-12)


@needs_kernel
def test_against_scikit_fuzzy_defuzzifiers():
    """scikit-fuzzy's interp_membership (the pwl on a dense universe) and defuzz (max of the
    clipped sets): its own centroid, bisector and maxima, within its grid's resolution."""
    skfuzzy = pytest.importorskip("skfuzzy")
    u = np.linspace(LO, HI, 200_001)
    mus = {}
    for t in TERMS:
        if t.kind == "pwl":
            xs = np.array([x for x, _ in t.points])
            ys = np.array([y for _, y in t.points])
            mus[t.name] = skfuzzy.interp_membership(xs, ys, u, zero_outside_x=False)
        else:
            p = t.params
            mus[t.name] = skfuzzy.trapmf(u, [p["a"], p["b"], p["c"], p["d"]])
    for d in DEFUZZ:
        rb = rulebase(aggregation="max", defuzzification=d)
        _, value = defuzzify(rb, FIRING[:2])
        for row, v in zip(FIRING[:2], value):
            agg = np.zeros_like(u)
            for h, name in zip(row, CONSEQUENTS):
                agg = np.fmax(agg, np.fmin(h, mus[name]))
            theirs = skfuzzy.defuzz(u, agg, d)
            assert abs(v - theirs) <= 2e-4, (d, row, v, theirs)


def test_the_fallback_samples_pwl_outputs_within_one_step():
    """compiled=False (as without numba): the kernel's pwl outputs are sampled at the
    file's resolution, within one sample step of the exact value; additive stays exact."""
    for agg in AGGREGATIONS:
        refs = [brute_force(rulebase(aggregation=agg), row) for row in FIRING]
        for d in ("centroid", "bisector", "mom"):
            rb = rulebase(aggregation=agg, defuzzification=d, resolution=2001)
            mode, fallback = defuzzify(rb, FIRING, compiled=False)
            step = (HI - LO) / 2000
            if agg == "sum" and d == "centroid":
                assert mode == "additive"
            else:
                assert mode == "sampled"
            for v, by_method in zip(fallback, refs):
                ref = by_method[d]
                assert (math.isnan(ref) and math.isnan(v)) or abs(v - ref) <= step, (agg, d)


@needs_kernel
def test_live_path_returns_the_batch_values():
    """step() on pwl outputs: the compiled one-call path (trap/gauss inputs) and the Python
    firing with one kernel call (pwl inputs) give the batch values."""
    x = Variable(
        "x",
        (0.0, 1.0),
        terms=(
            Term("a", "trap", {"a": 0.0, "b": 0.0, "c": 0.3, "d": 0.7}),
            Term("b", "gauss", {"mean": 0.8, "sigma": 0.2}),
        ),
    )
    px = Variable(
        "x", (0.0, 1.0), terms=(pwl("a", (0, 1), (0.3, 1), (0.7, 0)), pwl("b", (0.3, 0), (1, 1)))
    )
    rules = tuple(
        Rule(Is("x", "a" if r % 2 else "b"), (("y", t),), label=f"rule {r}")
        for r, t in enumerate(CONSEQUENTS)
    )
    points = np.linspace(0.01, 0.99, 25)
    for agg in AGGREGATIONS:
        for d in DEFUZZ:
            methods = Methods(aggregation=agg, defuzzification=d)  # type: ignore[arg-type]
            for inp in (x, px):
                out_d = Variable("y", (LO, HI), terms=TERMS, default=-1.0)
                rb = RuleBase("live", (inp,), (out_d,), rules, methods)
                engine = FastEngine(rb)
                batch = engine.evaluate_array(points[:, None])[:, 0]
                live = [engine.step(x=float(v)) for v in points]
                np.testing.assert_allclose(live, batch, rtol=0, atol=1e-12)


# ------------------------------------------------------------- the frozen rule-base artifact
PWL_FIXTURE = Path(__file__).resolve().parent / "data" / "rulebases" / "pwl.toml"


@needs_kernel
@pytest.mark.parametrize(
    ("aggregation", "defuzzification", "implication"),
    [
        ("sum", "bisector", "min"),
        ("probor", "mom", "min"),
        ("max", "lom", "prod"),
        ("sum", "centroid", "min"),
    ],  # fmt: skip
)
def test_the_rule_base_artifact_carries_pwl_outputs_exactly(
    tmp_path, aggregation, defuzzification, implication
):
    """freeze's "pieces" mode takes pwl terms as their points (trap/tri as corners): the
    frozen runtime reproduces the exact engine to 1e-9 of the range, batch and point."""
    rb = load_rulebase(PWL_FIXTURE).with_methods(
        aggregation=aggregation, defuzzification=defuzzification, implication=implication
    )
    path = tmp_path / "pwl.json"
    result = freeze(rb, path, evaluator="rulebase")
    assert result.modes == {"out": "pieces"}
    doc = json.loads(path.read_text())
    kinds = [sorted(t) for t in doc["content"]["outputs"][0]["terms"]]
    assert kinds.count(["points", "rules"]) == 2 and kinds.count(["corners", "rules"]) == 1
    assert doc["version"] == 3  # points are a version-3 field
    ctrl = frozen.load(path)
    X = np.random.default_rng(3).uniform([0.0, -1.0], [10.0, 1.0], (800, 2))
    Y = FastEngine(rb).evaluate_array(X)
    assert np.abs(ctrl.evaluate(X) - Y).max() <= 1e-9 * 4.0
    pts = np.array([ctrl.evaluate_point(row) for row in X[:100].tolist()])
    assert np.abs(pts - Y[:100]).max() <= 1e-9 * 4.0


@needs_kernel
@pytest.mark.parametrize(
    ("points", "expected"),
    [
        ([[1.0, 0.5], [0.0, 0.2]], "points[1][0]: expected x non-decreasing, got 0.0 after 1.0"),
        ([[0.0, 1.5]], "points[0][1]: expected a degree in [0, 1], got 1.5"),
        ([[0.0]], "points[0]: expected [x, y]"),
        ([], "points: expected a non-empty list of [x, y] pairs"),
    ],
)
def test_bad_pwl_points_in_an_artifact_are_one_line(tmp_path, points, expected):
    rb = load_rulebase(PWL_FIXTURE)
    path = tmp_path / "pwl.json"
    freeze(rb, path, evaluator="rulebase")
    doc = json.loads(path.read_text())
    term = next(t for t in doc["content"]["outputs"][0]["terms"] if "points" in t)
    term["points"] = points
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ExportError) as err:
        frozen.load(bad)
    message = str(err.value)
    assert "\n" not in message and expected in message and str(bad) in message


@needs_kernel
def test_pwl_points_under_version_2_are_refused_in_one_line(tmp_path):
    """A document that says version 2 but carries pwl points (an old runtime could not read
    them) is refused, naming the key."""
    rb = load_rulebase(PWL_FIXTURE)
    path = tmp_path / "pwl.json"
    freeze(rb, path, evaluator="rulebase")
    doc = json.loads(path.read_text())
    doc["version"] = 2
    bad = tmp_path / "v2.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ExportError) as err:
        frozen.load(bad)
    message = str(err.value)
    assert "\n" not in message and "points" in message and "version-3" in message


@needs_kernel
@pytest.mark.parametrize("implication", ["min", "prod"])
def test_the_c_export_of_pwl_outputs_agrees_with_the_engine(tmp_path, implication):
    """The artifact's C (-std=c99 -Wall -Wextra -Werror -pedantic): three outputs over the pwl
    terms (probor bisector and lom: plateaus below 1, sloped pieces starting above 0; sum mom)
    agree with FastEngine to 1e-9 of the range on 400 random points."""
    from test_export_c import _Compiled, _engine_vs_c

    base = rulebase(implication=implication)
    y = base.outputs[0]
    outs = (
        dataclasses.replace(y, name="y1", aggregation="probor", defuzzification="bisector"),
        dataclasses.replace(y, name="y2", aggregation="probor", defuzzification="lom"),
        dataclasses.replace(y, name="y3", aggregation="sum", defuzzification="mom", default=0.0),
    )
    n = len(base.rules)
    # two literals per rule (a one-literal program trips gcc's maybe-uninitialized on the
    # rule stack of depth 1 in the generated NAME_eval: not this test's subject)
    rules = tuple(
        dataclasses.replace(
            r,
            antecedent=Or((Is("x", f"r{i}"), Is("x", f"r{(i + 3) % n}"))),
            consequents=tuple((o.name, r.consequents[0][1]) for o in outs),
        )
        for i, r in enumerate(base.rules)
    )
    rb = dataclasses.replace(base, outputs=outs, rules=rules)
    outs = tuple(dataclasses.replace(o, default=0.0) for o in outs)
    rb = dataclasses.replace(rb, outputs=outs)
    path = tmp_path / "pwl3.json"
    result = freeze(rb, path, evaluator="rulebase")
    assert set(result.modes.values()) == {"pieces"}
    compiled = _Compiled(path, tmp_path, name="pwl3")
    _, Y, C, _ = _engine_vs_c(rb, compiled, 400, seed=20)
    assert np.ptp(Y, axis=0).min() > 1.0  # the outputs move (not a default everywhere)
    assert (np.abs(C - Y) / compiled.span).max() <= 1e-9


def _random_pwl(rng: np.random.Generator, name: str) -> Term:
    """1-6 points on a 0.5 grid over [-2, 12] (beyond the 0-10 range too), repeated x (steps)
    allowed, degrees in [0, 1] with exact 0s and 1s among them."""
    n = int(rng.integers(1, 7))
    xs = np.sort(rng.choice(np.arange(-2.0, 12.5, 0.5), n))
    ys = rng.choice([0.0, 0.0, 1.0, *rng.uniform(0, 1, 5).round(3)], n)
    return pwl(name, *zip(xs.tolist(), ys.tolist()))


@needs_kernel
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_pwl_outputs_against_the_brute_force(seed):
    """Random point lists (steps, plateaus at any height, ends held), random strengths: every
    combination, the implication alternating with the seed, within the brute force's
    tolerances."""
    rng = np.random.default_rng(seed)
    terms = tuple(_random_pwl(rng, f"t{i}") for i in range(4))
    consequents = tuple(f"t{i}" for i in rng.integers(0, 4, 6))
    firing = rng.uniform(0.05, 1.0, (2, 6))
    implication = ("min", "prod")[seed % 2]
    for agg in AGGREGATIONS:
        base = rulebase(terms, consequents, aggregation=agg, implication=implication)
        refs = [brute_force(base, row) for row in firing]
        for d in DEFUZZ:
            rb = rulebase(terms, consequents, aggregation=agg, defuzzification=d,
                          implication=implication)  # fmt: skip
            mode, value = defuzzify(rb, firing)
            assert mode in EXACT_MODES
            # exact 1s tie an isolated peak with a plateau (seed 1, prod): mom weighs by
            # length (the peak counts 0), the samples' mean counts it once: (x_peak - mom) /
            # (samples on the plateau) ~ 3e-5
            tol = {"som": 2e-5, "lom": 2e-5}.get(d, 1e-4)
            for v, by_method in zip(value, refs):
                ref = by_method[d]
                assert (math.isnan(ref) and math.isnan(v)) or abs(v - ref) <= tol, (
                    seed, agg, d, v, ref, terms, consequents
                )  # fmt: skip


def test_the_point_list_level_sets_are_the_trap_closed_form():
    """engines.additive: the point-list layer-cake table of a trap (the pwl path) equals the
    two-sided closed form trap/tri outputs use, to round-off, for random traps reaching past
    either end of the range, with vertical edges and zero-width tops."""
    from fuzzytune.engines.additive import level_set_pieces, trap_level_set_pieces

    rng = np.random.default_rng(11)
    for _ in range(400):
        a, b, c, d = np.sort(rng.uniform(-1.0, 11.0, 4))
        if rng.random() < 0.2:
            b = a  # a vertical left edge
        if rng.random() < 0.2:
            c = b  # a triangle
        points = [(a, 0.0), (b, 1.0), (c, 1.0), (d, 0.0)]
        closed = trap_level_set_pieces(a, b, c, d, 0.0, 10.0)[-1]
        general = level_set_pieces(points, 0.0, 10.0)[-1]
        assert general[1] == pytest.approx(closed[1], abs=1e-12)  # area of min(1, mu)
        assert general[2] == pytest.approx(closed[2], abs=1e-10)  # its moment
