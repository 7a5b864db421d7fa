"""Chained rule bases (rules of stage > 0 test outputs): fuzzytune.engines.chain and the
stages the FLL/FCL readers assign, proved against pyfuzzylite 8 (GPL: test oracle only)
and fuzzylite's own .fld tables of its chained examples."""

from __future__ import annotations

import dataclasses
import warnings

import fuzzylite as fl
import numpy as np
import pytest
from _fuzzylite import fuzzylite_evaluate
from _interchange import CORPUS, fld_resolution, fld_table, fuzzylite_examples

from fuzzytune.engines import engine_for
from fuzzytune.engines.chain import ChainEngine, flatten
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError, SpecError
from fuzzytune.formats.fcl import dumps_fcl, fcl_to_toml, load_fcl, loads_fcl
from fuzzytune.formats.fll import dumps_fll, fll_to_toml, load_fll, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase
from fuzzytune.rulebase.chain import assign_stages
from fuzzytune.rulebase.model import And, Is, Methods, Not, Or, Rule, RuleBase, Term, Variable
from fuzzytune.rulebase.validate import check, errors


def _tri(name: str, a: float, b: float, c: float) -> Term:
    return Term(name, "tri", {"a": a, "b": b, "c": c})


def _var(name: str, names=("lo", "mid", "hi")) -> Variable:
    return Variable(
        name, (0.0, 1.0), terms=tuple(_tri(n, k / 2 - 0.5, k / 2, k / 2 + 0.5)
                                      for k, n in enumerate(names))
    )  # fmt: skip


def random_chain(seed: int) -> RuleBase:
    """Two inputs; output a from them (stage 0), b from a and the inputs (stage 1), c from
    a and b (stage 2), with random norms, aggregations, weights and negations."""
    rng = np.random.default_rng(seed)
    ins = (_var("x"), _var("y"))
    pick = lambda seq: seq[int(rng.integers(len(seq)))]  # noqa: E731
    terms = ("lo", "mid", "hi")
    aggs = ("max", "probor")
    outs = tuple(dataclasses.replace(_var(n), aggregation=pick(aggs), default=0.5) for n in "abc")

    def atom(var: str) -> Is | Not:
        a = Is(var, pick(terms))
        return Not(a) if rng.uniform() < 0.2 else a

    rules = []
    plan = ((0, ("x", "y"), "a"), (1, ("a", "x", "y"), "b"), (2, ("a", "b"), "c"))
    for stage, pool, out in plan:
        for _ in range(5):
            chosen = [v for v in pool if rng.uniform() < 0.6] or [pool[0]]
            items = tuple(atom(v) for v in chosen)
            expr = items[0] if len(items) == 1 else (And if rng.uniform() < 0.6 else Or)(items)
            w = 1.0 if rng.uniform() < 0.7 else float(np.round(rng.uniform(0.3, 1.0), 3))
            rules.append(Rule(expr, ((out, pick(terms)),), w, stage=stage))
    methods = Methods(and_=pick(("min", "prod")), or_=pick(("max", "probor")),
                      implication=pick(("min", "prod")))  # fmt: skip
    return RuleBase(f"chain{seed}", ins, outs, tuple(rules), methods)


def _pyfuzzylite(rb: RuleBase, x: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        engine = fl.FllImporter().from_string(dumps_fll(rb))
        for var in engine.output_variables:
            var.defuzzifier.resolution = 10_000
        return fuzzylite_evaluate(rb, engine, x)


@pytest.mark.parametrize("seed", range(4))
def test_chain_engine_equals_pyfuzzylite_on_random_chains(seed):
    """fuzzylite fires the exported rules in order, an output in a condition being the
    aggregated degree of its term so far: the stages give the same outputs."""
    rb = random_chain(seed)
    assert not errors(check(rb, coverage=False))
    x = np.random.default_rng(seed).uniform(-0.1, 1.1, (120, 2))
    ours = ChainEngine(rb).evaluate_array(x)
    theirs = _pyfuzzylite(rb, x)
    fired = ~np.isnan(theirs)
    assert fired.mean() > 0.5
    assert np.abs(ours - theirs)[fired].max() <= 1e-3  # fuzzylite: 10,000 midpoints of [0, 1]


def test_chain_degrees_by_hand():
    """x = 0.25: 'a is lo' fires 0.5 and 'a is mid' 0.5 (stage 0); stage 1 'a is lo' -> b lo
    with weight 0.5 sees 0.5 (max of the two rules concluding it: 0.5 and 0.25)."""
    x, a, b = _var("x"), _var("a"), _var("b")
    rules = (
        Rule(Is("x", "lo"), (("a", "lo"),)),
        Rule(Is("x", "mid"), (("a", "lo"),), 0.5),
        Rule(Is("x", "mid"), (("a", "mid"),)),
        Rule(Is("a", "lo"), (("b", "lo"),), 0.5, stage=1),
        Rule(Not(Is("a", "mid")), (("b", "hi"),), stage=1),
    )
    rb = RuleBase("hand", (x,), (a, b), rules)
    engine = ChainEngine(rb)
    full = engine.degree_inputs(np.array([[0.25]]))
    assert full[0].tolist() == [0.25, 0.5, 0.5]  # x, then degree(a lo), degree(a mid)
    _, ex = engine.evaluate({"x": 0.25}, explain=True)
    assert ex.firing[0].tolist() == [0.5, 0.25, 0.5, 0.25, 0.5]
    assert ex.clipped == {"x": 0}
    assert engine.evaluate({"x": [-0.5]}, explain=True)[1].clipped == {"x": 1}  # read as 0
    flat, degrees = flatten(rb)
    assert [d[:3] for d in degrees] == [("a", "lo", 1), ("a", "mid", 1)]
    assert FastEngine(flat).evaluate_array(full)[0, 1] == engine.evaluate({"x": 0.25})["b"]
    assert engine_for(rb.replace(rules=rules[:3], outputs=(a,))).__class__ is FastEngine


def test_assign_stages_follows_rule_order():
    x = Is("x", "lo")
    r = [
        Rule(x, (("a", "lo"),)),
        Rule(Is("a", "lo"), (("b", "lo"),)),  # tests a: stage 1
        Rule(x, (("a", "hi"),)),  # concludes a, which stage 1 tests: stage 2
        Rule(Is("a", "hi"), (("c", "lo"),)),  # tests a, concluded in stage 2: stage 3
        Rule(Is("b", "lo"), (("c", "hi"),)),  # b was concluded in stage 1: stays 3
    ]
    assert [s.stage for s in assign_stages(r, ["a", "b", "c"])] == [0, 1, 2, 3, 3]


FL6 = CORPUS / "fuzzylite-6.0" / "mamdani"
CHAINED = [
    FL6 / "SimpleDimmerChained.fll",
    FL6 / "SimpleDimmerChained.fcl",
    FL6 / "SimpleDimmerInverse.fll",
    FL6 / "SimpleDimmerInverse.fcl",
    fuzzylite_examples() / "mamdani" / "laundry.fll",
    fuzzylite_examples() / "mamdani" / "simple_dimmer_chained.fll",
]


@pytest.mark.parametrize("path", CHAINED, ids=lambda p: f"{p.parent.parent.name}/{p.name}")
def test_chained_examples_reproduce_their_whole_fld(path):
    """Every row of the reference table (fuzzylite 6 / pyfuzzylite 8), to one sampling step
    of the tool; the imported rule file says it is chained and round-trips."""
    rb = load_fll(path) if path.suffix == ".fll" else load_fcl(path)
    assert rb.chained and max(r.stage for r in rb.rules) == 1
    text = fll_to_toml(path) if path.suffix == ".fll" else fcl_to_toml(path)
    assert "a chained system" in text and loads_rulebase(text) == rb
    fld = path.with_suffix(".fld")
    _, table = fld_table(fld)
    k = len(rb.inputs)
    outs = tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs)
    got, ex = ChainEngine(rb.replace(outputs=outs)).evaluate(table[:, :k], explain=True)
    for j, var in enumerate(rb.outputs):
        ref = table[:, k + j]
        nan = np.isnan(ref)
        assert (ex.defaulted[var.name] == nan).all()
        tol = (var.range[1] - var.range[0]) / fld_resolution(fld)
        assert np.abs(got[var.name] - ref)[~nan].max() <= tol


LAUNDRY = [
    FL6 / "Laundry.fll",
    FL6 / "Laundry.fcl",
    CORPUS / "fuzzylite-5.0" / "mamdani" / "Laundry.fll",
]


@pytest.mark.parametrize("path", LAUNDRY, ids=lambda p: f"{p.parent.parent.name}/{p.name}")
def test_fuzzylite_laundry_reproduces_every_row_with_first_plateau_mom(path):
    """fuzzylite 5/6 (C++) Laundry.fld: MeanOfMaximum there is the middle of the FIRST
    maximal plateau (read as mom_first, the header says so); both outputs (Detergent at
    stage 0, the chained Cycle) agree on every row to one fuzzylite step (span / 500)."""
    rb = load_fll(path) if path.suffix == ".fll" else load_fcl(path)
    text = fll_to_toml(path) if path.suffix == ".fll" else fcl_to_toml(path)
    assert "first maximal plateau, mom_first" in text
    assert {rb.methods_for(v.name).defuzzification for v in rb.outputs} == {"mom_first"}
    _, table = fld_table(path.with_suffix(".fld"))
    outs = tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs)
    got, _ = ChainEngine(rb.replace(outputs=outs)).evaluate(table[:, :2], explain=True)
    fired = ~np.isnan(table[:, 2])
    assert fired.sum() > 100
    for j, (name, span) in enumerate((("Detergent", 80.0), ("Cycle", 20.0))):
        assert np.abs(got[name] - table[:, 2 + j])[fired].max() <= span / 500
    # the all-maxima reading (pyfuzzylite 8's mom) does not reproduce Detergent
    mom = rb.replace(outputs=tuple(dataclasses.replace(v, defuzzification="mom") for v in outs))
    got_mom, _ = ChainEngine(mom).evaluate(table[:, :2], explain=True)
    assert np.abs(got_mom["Detergent"] - table[:, 2])[fired].max() > 80.0 / 500


def test_chained_rule_file_round_trips_through_toml_fll_and_fcl():
    """TOML keeps the stages exactly; FLL/FCL (one rule block, fired in order) are written in
    stage order and read back into stages with the same meaning (maybe numbered otherwise:
    a stage-1 rule testing no output may join stage 0)."""
    rb = random_chain(3)
    text = dumps_rulebase(rb)
    assert "stage = 2" in text
    assert loads_rulebase(text) == rb
    one_accu = rb.replace(outputs=tuple(dataclasses.replace(v, aggregation=None)
                                        for v in rb.outputs))  # fmt: skip
    x = np.random.default_rng(0).uniform(0, 1, (50, 2))
    for original in (rb, one_accu):
        shuffled = original.replace(rules=tuple(reversed(original.rules)))
        writers = [dumps_fll, dumps_fcl] if original is one_accu else [dumps_fll]
        for back in ((loads_fll if w is dumps_fll else loads_fcl)(w(shuffled)) for w in writers):
            assert back.chained
            want = ChainEngine(original).evaluate_array(x)
            assert np.allclose(ChainEngine(back).evaluate_array(x), want, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("rules", "expected"),
    [
        ((Rule(Is("a", "lo"), (("b", "lo"),)),), "'a' is an output: conditions may only test"),
        ((Rule(Is("a", "lo"), (("b", "lo"),), stage=1),), "which no rule of an earlier stage"),
        (
            (Rule(Is("x", "lo"), (("a", "lo"),)), Rule(Is("a", "lo"), (("b", "lo"),), stage=1),
             Rule(Is("x", "hi"), (("a", "hi"),), stage=1)),
            "rules[2] of the same stage 1 concludes",
        ),
        (
            (Rule(Is("x", "lo"), (("a", "lo"),)), Rule(Is("a", "nope"), (("b", "lo"),), stage=1)),
            "unknown term 'nope' of output 'a'",
        ),
    ],
)  # fmt: skip
def test_bad_chains_are_one_line_errors(rules, expected):
    rb = RuleBase("bad", (_var("x"),), (_var("a"), _var("b")), rules)
    bad = errors(check(rb, coverage=False))
    assert bad and expected in bad[0].message, bad


def test_tested_output_needs_max_or_probor_and_stage_is_a_whole_number(tmp_path):
    rules = (Rule(Is("x", "lo"), (("a", "lo"),)), Rule(Is("a", "lo"), (("b", "lo"),), stage=1))
    a = dataclasses.replace(_var("a"), aggregation="sum")
    rb = RuleBase("bad", (_var("x"),), (a, _var("b")), rules)
    assert "aggregated by max or probor" in errors(check(rb, coverage=False))[0].message
    path = tmp_path / "bad.toml"
    path.write_text(dumps_rulebase(random_chain(1)).replace("stage = 1", 'stage = "one"', 1))
    with pytest.raises(SpecError) as info:
        loads_rulebase(path.read_text(), source=str(path))
    assert "stage: expected a whole number 0..1000" in str(info.value)


def test_a_rule_testing_an_unconcluded_output_is_refused_by_the_readers():
    text = dumps_fll(random_chain(0)).replace("then a is", "then b is", 1)
    with pytest.raises(FuzzytuneError) as info:
        loads_fll(text.replace("rule: if a is", "rule: if c is", 1))
    assert "an output that a rule before this one concludes" in str(info.value)


def test_fuzzylite_fis_of_a_chained_example_stays_refused():
    """fuzzylite 6 writes a chained rule's output condition as nothing (all input indices 0):
    the condition is lost in the .fis, so it cannot be read back."""
    with pytest.raises(FuzzytuneError) as info:
        from fuzzytune.formats.fis import load_fis

        load_fis(FL6 / "SimpleDimmerChained.fis")
    assert "tests no input" in str(info.value)


def test_the_flat_engine_refuses_a_chained_rule_base_in_one_line():
    with pytest.raises(FuzzytuneError) as info:
        FastEngine(random_chain(0))
    assert "\n" not in str(info.value)


def test_fis_cannot_say_a_chained_rule_base():
    from fuzzytune.formats.fis import dumps_fis

    rb = random_chain(0)
    one_agg = rb.replace(
        outputs=tuple(dataclasses.replace(v, aggregation=None) for v in rb.outputs)
    )
    with pytest.raises(FuzzytuneError) as info:
        dumps_fis(one_agg)
    assert "a chained system" in str(info.value) and "\n" not in str(info.value)
