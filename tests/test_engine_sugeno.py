"""Issue 20 in the engine: Takagi-Sugeno (constant/linear, wtaver/wtsum) and singleton (COGS)
outputs, per-output methods (``rb.methods_for``) and pwl terms, against hand-computed values,
brute force and pyfuzzylite (the GPL oracle, tests only: Constant, Linear, Discrete,
WeightedAverage, WeightedSum)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _fuzzylite import fuzzylite_engine, fuzzylite_evaluate
from _systems import dense_reference

from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.reference import to_skfuzzy
from fuzzytune.errors import EngineError
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.mf_kinds import evaluate_term
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable

DATA = Path(__file__).parent / "data" / "rulebases"


def _points(rb: RuleBase, n: int, seed: int) -> np.ndarray:
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    return np.random.default_rng(seed).uniform(lo, hi, (n, len(lo)))


def _tiny_sugeno(defuzz: str) -> RuleBase:
    x = Variable(
        "x",
        (0.0, 1.0),
        terms=(
            Term("lo", "tri", {"a": 0.0, "b": 0.0, "c": 1.0}),
            Term("hi", "tri", {"a": 0.0, "b": 1.0, "c": 1.0}),
        ),
    )
    z = Variable(
        "z",
        (-10.0, 10.0),
        terms=(
            Term("c", "constant", {"value": 2.0}),
            Term("l", "linear", {}, coefficients=(3.0, 1.0)),
        ),
        default=-7.0,
    )
    rules = (Rule(Is("x", "lo"), (("z", "c"),)), Rule(Is("x", "hi"), (("z", "l"),), 0.5))
    return RuleBase("tiny-sugeno", (x,), (z,), rules, Methods(defuzzification=defuzz))


@pytest.mark.parametrize("defuzz", ["wtaver", "wtsum"])
def test_sugeno_hand_computed_batch_scalar_and_live(defuzz):
    """x = 0.25: w = (0.75, 0.25 x 0.5), z = (2, 3 x 0.25 + 1)."""
    rb = _tiny_sugeno(defuzz)
    engine = FastEngine(rb)
    assert engine.modes == {"z": "sugeno"}
    w, z = np.array([0.75, 0.125]), np.array([2.0, 1.75])
    want = (w @ z) / w.sum() if defuzz == "wtaver" else w @ z
    assert engine.evaluate_array(np.array([[0.25]]))[0, 0] == pytest.approx(want, abs=1e-12)
    assert engine.evaluate({"x": 0.25})["z"] == pytest.approx(want, abs=1e-12)
    assert engine.step(x=0.25) == pytest.approx(want, abs=1e-12)
    assert engine.evaluate({"x": np.array([0.25, 0.25])})["z"].tolist() == pytest.approx(
        [want, want], abs=1e-12
    )


def test_sugeno_no_rule_fired_returns_the_default_counted():
    rb = _tiny_sugeno("wtaver")
    # x term "lo" and "hi" both 0 nowhere on [0, 1]; weight 0 makes rule 2 silent
    rules = (Rule(Is("x", "lo"), (("z", "c"),)), Rule(Is("x", "hi"), (("z", "l"),), 0.0))
    rb = RuleBase(rb.name, rb.inputs, rb.outputs, rules, rb.methods)
    engine = FastEngine(rb)
    assert engine.step(x=1.0) == -7.0  # lo(1) = 0, rule 2 weighs 0: no rule fired
    assert engine.evaluate_array(np.array([[1.0], [0.0]]))[:, 0].tolist() == [-7.0, 2.0]
    assert engine.stats.defaulted["z"] == 2


@pytest.mark.parametrize("defuzz", ["wtaver", "wtsum"])
def test_three_input_sugeno_matches_pyfuzzylite(defuzz):
    rb = load_rulebase(DATA / "sugeno3.toml").with_methods(defuzzification=defuzz)
    x = _points(rb, 400, 1)
    ours = FastEngine(rb).evaluate_array(x)
    theirs = fuzzylite_evaluate(rb, fuzzylite_engine(rb, 1000), x)
    span = rb.outputs[0].range[1] - rb.outputs[0].range[0]
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9 * span)
    live = FastEngine(rb)
    for row in x[:50]:
        assert live.step(**dict(zip(rb.input_names, row))) == pytest.approx(
            ours[list(map(tuple, x)).index(tuple(row)), 0], abs=1e-9 * span
        )


def _cogs(rb: RuleBase, point: dict, agg: str, defuzz: str) -> float:
    """Brute force: rule strengths from evaluate_term, h_t by the aggregation, then COGS or
    the maxima over the singleton values."""
    out = rb.outputs[0]
    h: dict[str, list[float]] = {}
    for rule in rb.rules:
        w = 1.0
        for atom in (
            rule.antecedent.items if hasattr(rule.antecedent, "items") else [rule.antecedent]
        ):
            t = rb.variable(atom.variable).term(atom.term)
            w = min(w, float(evaluate_term(t, point[atom.variable])))
        for _, term in rule.consequents:
            h.setdefault(term, []).append(w * rule.weight)
    fold = {
        "max": max,
        "min": min,
        "sum": sum,
        "probor": lambda v: 1 - float(np.prod([1 - a for a in v])),
    }[agg]
    ht = {t: fold(v) for t, v in h.items()}
    vals = {t: out.term(t).params["value"] for t in ht}
    if defuzz == "centroid":
        total = sum(ht.values())
        return float("nan") if total == 0 else sum(ht[t] * vals[t] for t in ht) / total
    top = max(ht.values())
    if top == 0:
        return float("nan")
    best = [vals[t] for t in ht if ht[t] >= top * (1 - 1e-12)]
    return {"som": min(best), "lom": max(best), "mom": float(np.mean(best))}[defuzz]


@pytest.mark.parametrize("defuzz", ["centroid", "mom", "som", "lom"])
@pytest.mark.parametrize("agg", ["max", "sum", "probor", "min"])
def test_singleton_cogs_against_brute_force(agg, defuzz):
    rb = load_rulebase(DATA / "singleton_cogs.toml").with_methods(
        aggregation=agg, defuzzification=defuzz
    )
    engine = FastEngine(rb)
    assert engine.modes == {"valve": "singleton"}
    x = np.concatenate([_points(rb, 200, 2), [[0.0, 0.0], [5.0, 10.0], [2.5, 4.0]]])
    y = engine.evaluate_array(x)[:, 0]
    for row, got in zip(x, y):
        want = _cogs(rb, dict(zip(rb.input_names, row)), agg, defuzz)
        assert got == pytest.approx(50.0 if np.isnan(want) else want, abs=1e-9)


def test_singleton_refuses_bisector_and_sugeno_refuses_mamdani_defuzzifiers():
    rb = load_rulebase(DATA / "singleton_cogs.toml")
    with pytest.raises(EngineError, match="singleton output cannot be defuzzified by 'bisector'"):
        FastEngine(rb, defuzzification="bisector")
    with pytest.raises(EngineError, match="sugeno output cannot be defuzzified by 'centroid'"):
        FastEngine(_tiny_sugeno("wtaver"), defuzzification="centroid")
    with pytest.raises(EngineError, match="wtaver weighs rule values") as err:
        FastEngine(load_rulebase(DATA / "pwl.toml"), defuzzification="wtaver")
    assert "\n" not in str(err.value)
    for bad in (rb, _tiny_sugeno("wtsum")):
        with pytest.raises(EngineError, match="scikit-fuzzy has no") as err:
            to_skfuzzy(bad)
        assert "\n" not in str(err.value)


def test_singleton_wtaver_is_sugeno_with_constants():
    rb = load_rulebase(DATA / "singleton_cogs.toml").with_methods(defuzzification="wtaver")
    consts = tuple(
        Term(t.name, "constant", {"value": t.params["value"]}) for t in rb.outputs[0].terms
    )
    out = rb.outputs[0]
    sugeno = RuleBase(
        rb.name,
        rb.inputs,
        (Variable(out.name, out.range, terms=consts, default=out.default),),
        rb.rules,
        rb.methods,
    )
    x = _points(rb, 100, 3)
    np.testing.assert_allclose(
        FastEngine(rb).evaluate_array(x), FastEngine(sugeno).evaluate_array(x), atol=1e-12
    )


def test_per_output_methods_are_each_outputs_own():
    """Each output runs rb.methods_for(output): the same values as a rule base of that output
    alone with those methods globally; engine overrides still apply to every output."""
    rb = load_rulebase(DATA / "per_output_methods.toml")
    engine = FastEngine(rb)
    x = _points(rb, 200, 4)
    y = engine.evaluate_array(x)
    for o, var in enumerate(rb.outputs):
        own = rb.methods_for(var.name)
        bare = Variable(var.name, var.range, terms=var.terms, default=var.default)
        rules = tuple(
            Rule(r.antecedent, tuple(c for c in r.consequents if c[0] == var.name), r.weight)
            for r in rb.rules
            if any(c[0] == var.name for c in r.consequents)
        )
        alone = RuleBase(rb.name, rb.inputs, (bare,), rules, own)
        np.testing.assert_allclose(y[:, o], FastEngine(alone).evaluate_array(x)[:, 0], atol=1e-12)
    turn = rb.methods_for("turn")
    assert (turn.aggregation, turn.defuzzification) != (
        rb.methods.aggregation,
        rb.methods.defuzzification,
    )
    forced = FastEngine(rb, defuzzification="mom")
    assert {o.defuzzification for o in forced._outputs} == {"mom"}


def test_pwl_terms_against_pyfuzzylite_and_brute_force():
    """pwl inputs are exact memberships (fuzzylite Discrete); a pwl output is sampled (its
    stated bound: one sample step)."""
    rb = load_rulebase(DATA / "pwl.toml")
    engine = FastEngine(rb)
    x = _points(rb, 60, 5)
    y = engine.evaluate_array(x)
    res = 2001
    theirs = fuzzylite_evaluate(rb, fuzzylite_engine(rb, res - 1), x)
    for o, var in enumerate(rb.outputs):
        span = var.range[1] - var.range[0]
        step = span / (rb.methods_for(var.name).resolution - 1)
        assert np.all(np.abs(y[:, o] - theirs[:, o]) <= step + span / (res - 1)), var.name
        for row in x[:3]:
            ref = dense_reference(rb, dict(zip(rb.input_names, row)), span / 20_000)[var.name]
            i = int(np.flatnonzero((x == row).all(axis=1))[0])
            assert abs(y[i, o] - ref) <= step
