"""The live single-point path (``FastEngine.step`` / ``evaluate`` of scalars) and the one-shot
``fuzzytune.evaluate`` cache: same numbers as the batch path, correct invalidation."""

from __future__ import annotations

import gc
from pathlib import Path

import numpy as np
import pytest
from _systems import gauss, paper_like, random_rulebase, trap, tri, tri_system, wide_tri_system

import fuzzytune
from fuzzytune.engines import fast
from fuzzytune.engines.fast import FastEngine, cached_engine
from fuzzytune.errors import EngineError
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.model import And, Is, Methods, Not, Or, Rule, RuleBase, Variable

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "rulebases").glob("*.toml"))
FILES = [f for f in FILES if not f.name.endswith(".tune.toml")]


def _points(rb, rng, n):
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    return rng.uniform(lo, hi, (n, len(lo)))


def _same(single: float, batch: float) -> bool:
    # the live path sums the same terms in another order: round-off, 1e-12 of the value
    return abs(single - batch) <= 1e-12 * max(1.0, abs(batch))


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_single_points_equal_the_batch_for_every_bundled_file(path):
    """Every bundled rule file, 200 distinct random points (and the range corners): the lean
    single-point path gives the batch path's values."""
    rb = load_rulebase(path)
    engine = FastEngine(rb)
    rng = np.random.default_rng(1)
    x = _points(rb, rng, 200)
    x = np.concatenate([x, [[v.range[0] for v in rb.inputs], [v.range[1] for v in rb.inputs]]])
    y = engine.evaluate_array(x)
    for row, want in zip(x, y):
        got = engine.evaluate(dict(zip(rb.input_names, row.tolist())))
        for o, name in enumerate(rb.output_names):
            assert _same(got[name], want[o]), (path.name, row, name, got[name], want[o])
        if len(rb.outputs) == 1:
            assert _same(engine.step(**dict(zip(rb.input_names, row.tolist()))), want[0])


@pytest.mark.parametrize(
    "make", [paper_like, tri_system, wide_tri_system], ids=["paper", "tri", "wide"]
)
@pytest.mark.parametrize("agg", ["max", "sum", "min", "probor"])
@pytest.mark.parametrize("and_", ["min", "prod"])
def test_single_points_equal_the_batch_for_every_method(make, agg, and_):
    """and/or/not, weights, trap and gauss inputs, every aggregation: single == batch."""
    rb = make(aggregation=agg, and_=and_)
    engine = FastEngine(rb)
    x = _points(rb, np.random.default_rng(2), 60)
    y = engine.evaluate_array(x)
    for row, want in zip(x, y):
        got = engine.evaluate(dict(zip(rb.input_names, row.tolist())))
        assert all(_same(got[n], want[o]) for o, n in enumerate(rb.output_names))


@pytest.mark.parametrize("seed", range(12))
def test_single_points_equal_the_batch_on_random_rule_bases(seed):
    """Random rule bases of every MF kind, operator and method."""
    rb = random_rulebase(np.random.default_rng(seed))
    engine = FastEngine(rb)
    x = _points(rb, np.random.default_rng(seed + 100), 20)
    y = engine.evaluate_array(x)
    for row, want in zip(x, y):
        got = engine.evaluate(dict(zip(rb.input_names, row.tolist())))
        assert all(_same(got[n], want[o]) for o, n in enumerate(rb.output_names))


def test_step_policies_are_the_batch_policies():
    """step() clips, refuses NaN, unknown names and non-numbers, counts points, and falls
    back to the declared default like evaluate()."""
    rb = paper_like()
    engine = FastEngine(rb)
    corner = engine.evaluate({"zncc": 1.0, "depth": 0.0})["step"]
    assert _same(engine.step(zncc=2.0, depth=-1.0), corner)
    assert engine.stats.clipped == {"zncc": 1, "depth": 1}
    with pytest.raises(EngineError, match="'depth' is nan"):
        engine.step(zncc=0.5, depth=float("nan"))
    with pytest.raises(EngineError, match="unknown input"):
        engine.step(zncc=0.5, dpth=1.0)
    with pytest.raises(EngineError, match="must be numeric"):
        engine.step(zncc=0.5, depth="1.0")
    before = engine.stats.points
    engine.step(zncc=0.5, depth=1.0)
    assert engine.stats.points == before + 1


def test_step_refuses_several_outputs():
    rb = load_rulebase(ROOT / "rulebases" / "vergence-sentences.toml")
    with pytest.raises(EngineError, match="use evaluate"):
        FastEngine(rb).step(zncc=0.5, depth=1.0)


# ---- the one-shot cache -----------------------------------------------------------------------
def test_one_shot_shares_one_engine_per_content():
    """Two equal rule bases (different objects, different source) share one engine; the
    result equals a fresh engine's."""
    a = load_rulebase(ROOT / "rulebases" / "vergence-paper.toml")
    b = a.replace(source="elsewhere.toml")
    assert a is not b and a == b
    assert cached_engine(a) is cached_engine(b)
    p = {"zncc": 0.4, "depth": 1.2}
    assert fuzzytune.evaluate(a, p) == FastEngine(a).evaluate(p)


def test_one_shot_cache_sees_every_change():
    """Changed methods, overrides, terms and an in-place edit of a term's params mapping
    each get their own engine (and the right number)."""
    rb = paper_like()
    p = {"zncc": 0.4, "depth": 1.2}
    base = fuzzytune.evaluate(rb, p)["step"]
    assert fuzzytune.evaluate(rb, p, aggregation="max")["step"] == pytest.approx(
        FastEngine(rb, aggregation="max").evaluate(p)["step"], abs=0
    )
    other = rb.with_methods(defuzzification="bisector")
    assert cached_engine(other) is not cached_engine(rb)
    assert fuzzytune.evaluate(other, p)["step"] == FastEngine(other).evaluate(p)["step"]
    # an in-place edit of a (mutable) params mapping: the content changed, so must the engine
    params = rb.outputs[0].terms[3].params
    old = dict(params)
    try:
        params["c"] = params["c"] + 3.0  # D wider to the right
        edited = fuzzytune.evaluate(rb, p)["step"]
        assert edited == FastEngine(rb).evaluate(p)["step"]
        assert edited != base
    finally:
        params.clear()
        params.update(old)
    assert fuzzytune.evaluate(rb, p)["step"] == base


def test_one_shot_cache_survives_id_reuse_and_stays_bounded(monkeypatch):
    """Rule bases created and dropped in a loop (ids get reused by CPython once the garbage
    collector frees them) always get the engine of their own content; the cache keeps at
    most its size. The cache is shrunk to 4 engines so that 12 rule bases (each collected:
    a full gc per loop) overflow it three times; an id reused by another rule base is also
    planted by hand (CPython reuses an address only now and then)."""
    monkeypatch.setattr(fast, "_ENGINE_CACHE_SIZE", 4)
    monkeypatch.setattr(fast, "_engine_cache", type(fast._engine_cache)())
    monkeypatch.setattr(fast, "_identity_cache", {})
    p = {"x": 5.0, "y": 0.0}
    for k in range(3 * fast._ENGINE_CACHE_SIZE):
        rb = tri_system(aggregation=["max", "sum", "probor"][k % 3]).replace(name=f"tri-{k}")
        assert fuzzytune.evaluate(rb, p)["z"] == FastEngine(rb).evaluate(p)["z"]
        del rb
        gc.collect()
    assert len(fast._engine_cache) <= fast._ENGINE_CACHE_SIZE
    assert len(fast._identity_cache) <= fast._ENGINE_CACHE_SIZE + 1
    # an id whose identity entry belongs to another (live, or dead) rule base
    first, second = tri_system(aggregation="max"), tri_system(aggregation="sum")
    want = FastEngine(second).evaluate(p)["z"]
    assert fuzzytune.evaluate(first, p)["z"] != want
    fast._identity_cache[id(second)] = fast._identity_cache[id(first)]
    assert fuzzytune.evaluate(second, p)["z"] == want
    assert cached_engine(second) is not cached_engine(first)


def _random_table(rng: np.random.Generator, n_inputs: int, n_outputs: int):
    """A rule table (every rule ``a and b``, min AND, weight 1) over gauss/trap/tri inputs,
    some literals negated, 1-2 sum + centroid outputs of trap/tri terms inside their range;
    rules may skip an output, so an output's pairs are not always one per rule."""

    def term(name, lo, hi, kinds):
        kind = kinds[int(rng.integers(len(kinds)))]
        p = np.sort(rng.uniform(lo, hi, 4)).tolist()
        if kind == "gauss":
            return gauss(name, p[0], float(rng.uniform(0.02, 0.4)) * (hi - lo))
        return trap(name, *p) if kind == "trap" else tri(name, *p[:3])

    inputs = []
    for i in range(n_inputs):
        lo = float(rng.uniform(-5, 5))
        hi = lo + float(rng.uniform(0.5, 10))
        terms = tuple(term(f"t{j}", lo, hi, ("gauss", "trap", "tri")) for j in range(4))
        inputs.append(Variable(f"in{i}", (lo, hi), terms=terms))
    outputs = []
    for o in range(n_outputs):
        lo = float(rng.uniform(-50, 0))
        hi = lo + float(rng.uniform(1, 60))
        terms = tuple(term(f"u{j}", lo, hi, ("trap", "tri")) for j in range(3))
        outputs.append(Variable(f"out{o}", (lo, hi), terms=terms, default=float(lo)))
    rules = []
    for _ in range(int(rng.integers(2, 13))):
        a, b = rng.choice(n_inputs, 2, replace=n_inputs < 2)
        lits = []
        for v in (inputs[a], inputs[b]):
            atom = Is(v.name, v.terms[int(rng.integers(4))].name)
            lits.append(Not(atom) if rng.uniform() < 0.2 else atom)
        cons = tuple(
            (out.name, out.terms[int(rng.integers(3))].name)
            for out in outputs
            if rng.uniform() < 0.75
        ) or ((outputs[0].name, outputs[0].terms[0].name),)
        rules.append(Rule(And(tuple(lits)), cons))
    methods = Methods(aggregation="sum", defuzzification="centroid", resolution=201)
    return RuleBase("table", tuple(inputs), tuple(outputs), tuple(rules), methods)


@pytest.mark.parametrize("seed", range(24))
def test_rule_table_lean_path_equals_the_batch(seed):
    """The rule-table lean path (power sums per consequent term): trap/tri/gauss inputs,
    negated literals, several outputs, rules that skip an output, points where no rule fires
    (declared default, counted): single == batch, value by value and counter by counter."""
    rng = np.random.default_rng(seed)
    rb = _random_table(rng, n_inputs=1 + seed % 3, n_outputs=1 + seed % 2)
    single, batch = FastEngine(rb), FastEngine(rb)
    x = _points(rb, np.random.default_rng(seed + 500), 40)
    y = batch.evaluate_array(x)
    for row, want in zip(x, y):
        got = single.evaluate(dict(zip(rb.input_names, row.tolist())))
        assert all(_same(got[n], want[o]) for o, n in enumerate(rb.output_names))
        if len(rb.output_names) == 1:
            assert _same(single.step(**dict(zip(rb.input_names, row.tolist()))), want[0])
    twice = {n: c * (1 + (len(rb.output_names) == 1)) for n, c in batch.stats.defaulted.items()}
    assert single.stats.defaulted == twice


def test_rule_table_lean_path_is_taken():
    """The generator above reaches the rule-table path (else the test proves nothing new)."""
    taken = 0
    for seed in range(24):
        rb = _random_table(np.random.default_rng(seed), 1 + seed % 3, 1 + seed % 2)
        taken += "_table_point" in FastEngine(rb)._point.__qualname__
    assert taken == 24


@pytest.mark.parametrize("agg", ["max", "sum", "min", "probor"])
def test_lean_path_defaults_count_and_warn_like_the_batch(agg, caplog):
    """An empty aggregate on the lean path (min aggregation: nearly every point of the paper
    system) returns the declared default, counts it and warns once, as the batch does."""
    rb = paper_like(aggregation=agg, defuzzification="mom")
    live, batch = FastEngine(rb), FastEngine(rb)
    x = _points(rb, np.random.default_rng(4), 40)
    want = batch.evaluate_array(x)
    caplog.clear()  # the batch engine's own warning
    with caplog.at_level("DEBUG", logger="fuzzytune.engines.fast"):
        got = [live.step(**dict(zip(rb.input_names, row.tolist()))) for row in x]
    assert all(_same(g, w) for g, w in zip(got, want[:, 0]))
    assert live.stats.defaulted == batch.stats.defaulted
    assert live.stats.points == batch.stats.points == len(x)
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == (1 if batch.stats.defaulted["step"] else 0)
    if agg == "min":
        assert batch.stats.defaulted["step"] == len(x)  # MATLAB's min over all rules


def _flat_rules_system(rng: np.random.Generator, **methods: object) -> RuleBase:
    """Flat rules (literals, ``not``, ``and``/``or`` of 1-3 literals, weights) over
    gauss/trap/tri inputs, two trap/tri outputs, rules that skip an output: the rule bases
    the compiled lean path (``_kernels.live_point``) takes."""

    def term(name, lo, hi, kind):
        p = np.sort(rng.uniform(lo, hi, 4)).tolist()
        if kind == "gauss":
            return gauss(name, p[0], float(rng.uniform(0.05, 0.4)) * (hi - lo))
        return trap(name, *p) if kind == "trap" else tri(name, *p[:3])

    kinds = ("gauss", "trap", "tri")
    inputs = tuple(
        Variable(f"in{i}", (0.0, 4.0), terms=tuple(term(f"t{j}", 0, 4, kinds[j]) for j in range(3)))
        for i in range(2)
    )
    outputs = tuple(
        Variable(
            f"out{o}",
            (-2.0, 8.0),
            terms=tuple(term(f"u{j}", -3, 9, kinds[1 + j % 2]) for j in range(3)),
            default=-1.0,
        )
        for o in range(2)
    )
    rules = []
    for r in range(10):
        lits = []
        for _ in range(int(rng.integers(1, 4))):
            v = inputs[int(rng.integers(2))]
            atom = Is(v.name, v.terms[int(rng.integers(3))].name)
            lits.append(Not(atom) if rng.uniform() < 0.25 else atom)
        if len(lits) == 1:
            ante = lits[0]
        else:
            ante = And(tuple(lits)) if r % 2 else Or(tuple(lits))
        cons = tuple(
            (o.name, o.terms[int(rng.integers(3))].name) for o in outputs if rng.uniform() < 0.7
        )
        cons = cons or ((outputs[r % 2].name, outputs[r % 2].terms[0].name),)
        rules.append(Rule(ante, cons, float(rng.choice([1.0, 0.6, 0.3]))))
    return RuleBase("flat", inputs, outputs, tuple(rules), Methods(resolution=201, **methods))


@pytest.mark.parametrize("agg", ["max", "min", "sum", "probor"])
def test_compiled_lean_path_equals_the_batch(agg):
    """The compiled lean path (memberships, firing and the kernel in one call): every AND/OR
    and implication, both defuzzifier families, one output (step) and two; single == batch,
    value by value and counter by counter (defaults where the aggregate is empty)."""
    rng = np.random.default_rng(["max", "min", "sum", "probor"].index(agg))
    x = rng.uniform(0.0, 4.0, (25, 2))
    for and_, or_, implication, defuzz in [
        ("min", "max", "min", "bisector"),
        ("prod", "probor", "prod", "som"),
        ("prod", "max", "min", "mom"),
        ("min", "probor", "prod", "lom"),
    ]:
        methods = dict(and_=and_, or_=or_, implication=implication)
        rb = _flat_rules_system(rng, aggregation=agg, defuzzification=defuzz, **methods)
        one = RuleBase(rb.name, rb.inputs, rb.outputs[:1], rb.rules[:0], rb.methods)
        rules = tuple(
            Rule(r.antecedent, tuple(c for c in r.consequents if c[0] == "out0"), r.weight)
            for r in rb.rules
            if any(c[0] == "out0" for c in r.consequents)
        )
        one = one.replace(rules=rules)
        for system in (rb, one):
            single, batch = FastEngine(system), FastEngine(system)
            assert "_compiled_point" in single._point.__qualname__
            y = batch.evaluate_array(x)
            for row, want in zip(x, y):
                point = dict(zip(system.input_names, row.tolist()))
                got = single.evaluate(point)
                assert all(_same(got[n], want[o]) for o, n in enumerate(system.output_names))
                if len(system.outputs) == 1:
                    assert _same(single.step(**point), want[0])
            calls = 1 + (len(system.outputs) == 1)
            assert single.stats.defaulted == {
                n: calls * c for n, c in batch.stats.defaulted.items()
            }


def test_threads_evaluating_one_engine_get_their_own_values(tmp_path):
    """Two threads evaluating single points on ONE engine at once each get the values of
    their own point: a rule base with a kernel output and a sampled one (the live path's
    Python fallback, whose kernel result buffer was once shared between calls; the race
    window is a few instructions, so this checks the values, it cannot force the race)."""
    import threading

    text = (ROOT / "rulebases" / "fan-mixed.toml").read_text()
    text = text.replace(
        "[[rules.table]]",
        """[outputs.noise]
range = [0.0, 10.0]
default = 0.0

[outputs.noise.terms]
quiet = { kind = "gauss", mean = 2.0, sigma = 1.5 }
loud = { kind = "gauss", mean = 8.0, sigma = 1.5 }

[[rules.table]]""",
        1,
    )
    text = text.replace(
        "list = [\n",
        'list = [\n    "if temperature is hot then noise is loud",\n'
        '    "if temperature is cool then noise is quiet",\n',
        1,
    )
    path = tmp_path / "two.toml"
    path.write_text(text)
    rb = load_rulebase(path)
    engine = FastEngine(rb)
    modes = set(engine.modes.values()) if isinstance(engine.modes, dict) else set(engine.modes)
    assert "sampled" in modes and modes & {"exact", "maxima"}, modes
    rng = np.random.default_rng(7)
    pts = [_points(rb, rng, 400), _points(rb, rng, 400)]
    expected = [engine.evaluate_array(p) for p in pts]
    got = [np.empty((400, 2)), np.empty((400, 2))]
    names = rb.input_names
    start = threading.Barrier(2)

    def work(k: int) -> None:
        start.wait()
        for i, row in enumerate(pts[k]):
            res = engine.evaluate({n: float(v) for n, v in zip(names, row)})
            got[k][i] = [res["fan"], res["noise"]]

    threads = [threading.Thread(target=work, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in (0, 1):
        assert np.allclose(got[k], expected[k], rtol=1e-12, atol=1e-12)
