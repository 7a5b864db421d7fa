"""fuzzylite's hedges on a conclusion (``then out is very high``): they act on the rule's
degree, conclusion after conclusion (fuzzylite 5/6 and pyfuzzylite 8 ``Consequent.modify``
change the degree in place, so a later conclusion takes the degree the earlier hedges left).
Checked against pyfuzzylite on Mamdani and Sugeno outputs; the fuzzylite 5.0 / 6.0 and
pyfuzzylite 8 sugeno_tip_calculator tables are in tests/test_formats_corpus.py."""

from __future__ import annotations

import fuzzylite as fl
import numpy as np
import pytest

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError
from fuzzytune.formats.fcl import dumps_fcl
from fuzzytune.formats.fis import dumps_fis
from fuzzytune.formats.fll import dumps_fll, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase
from fuzzytune.rulebase.grammar import format_rule, parse_rule
from fuzzytune.rulebase.validate import check, errors

FLL = """Engine: h
InputVariable: x
  enabled: true
  range: 0.000 1.000
  lock-range: true
  term: lo Ramp 1.000 0.000
  term: hi Ramp 0.000 1.000
OutputVariable: y
  enabled: true
  range: 0.000 10.000
  lock-range: false
  aggregation: Maximum
  defuzzifier: Centroid
  default: nan
  term: a Triangle 0.000 2.000 5.000
  term: b Triangle 4.000 7.000 10.000
OutputVariable: z
  enabled: true
  range: 0.000 10.000
  lock-range: false
  aggregation: none
  defuzzifier: WeightedAverage
  default: nan
  term: c Constant 2.000
  term: d Constant 8.000
RuleBlock: r
  enabled: true
  conjunction: Minimum
  disjunction: Maximum
  implication: Minimum
  activation: General
  rule: if x is lo then y is very a and z is c
  rule: if x is hi then z is somewhat d and y is b
  rule: if x is hi then y is extremely seldom a with 0.8
"""


def test_grammar_round_trips_and_refuses_unknown_hedges():
    rule = parse_rule("if x is lo then y is very extremely a and z is c with 0.5")
    assert rule.hedges == (("very", "extremely"), ()) and rule.consequents[1] == ("z", "c")
    assert parse_rule(format_rule(rule)) == rule
    assert parse_rule("if x is lo then y is very").hedges == ()  # a term named 'very'
    with pytest.raises(FuzzytuneError, match="'big' before 'a' is not a hedge"):
        parse_rule("if x is lo then y is big a")


def test_engine_matches_pyfuzzylite_including_the_carried_degree():
    """Rule 1: y takes very(w) and z, after it, very(w) too; rule 2: z somewhat(w), then y
    somewhat(w); rule 3 (weight 0.8): extremely(seldom(0.8 w))."""
    rb = loads_fll(FLL, source="h.fll")
    assert rb.rules[0].hedges == (("very",), ())
    assert errors(check(rb)) == []
    x = np.r_[np.random.default_rng(2).uniform(0, 1, 200), 0.0, 1.0]
    engine = fl.FllImporter().from_string(FLL)
    for var in engine.output_variables:
        if hasattr(var.defuzzifier, "resolution"):
            var.defuzzifier.resolution = 20_000
    engine.input_variables[0].value = x
    engine.process()
    got = FastEngine(rb).evaluate_array(x[:, None])
    for j, var in enumerate(engine.output_variables):
        assert np.allclose(got[:, j], var.value, rtol=0, atol=2e-4), var.name
    # z by hand: rule 1 weighs c by very(1 - x) (carried from y's hedge), rule 2 d by
    # somewhat(x); weighing c by 1 - x (the hedge for y only) differs
    w1, w2 = (1 - x) ** 2, np.sqrt(x)
    assert np.allclose(got[:, 1], (2 * w1 + 8 * w2) / (w1 + w2), atol=1e-12)
    assert not np.allclose(got[:, 1], (2 * (1 - x) + 8 * w2) / (1 - x + w2), atol=1e-3)
    live = FastEngine(rb)
    assert live.evaluate({"x": float(x[0])}) == pytest.approx(dict(zip("yz", got[0])), abs=1e-12)


def test_writers_keep_or_refuse_the_hedges():
    rb = loads_fll(FLL, source="h.fll")
    assert loads_rulebase(dumps_rulebase(rb)) == rb
    assert "then y is very a and z is c" in dumps_rulebase(rb)
    back = loads_fll(dumps_fll(rb), source="back.fll")
    assert [r.hedges for r in back.rules] == [r.hedges for r in rb.rules]
    for dump in (dumps_fcl, dumps_fis):
        with pytest.raises(FuzzytuneError, match="hedges on a conclusion cannot be written"):
            dump(rb.replace(outputs=rb.outputs[:1], rules=tuple(
                r.__class__(r.antecedent, r.consequents[:1], r.weight, hedges=r.hedges[:1])
                for r in rb.rules[:1])))  # fmt: skip


def test_an_output_concluded_twice_keeps_the_carried_hedges():
    """Read as one rule per conclusion (the readers' split): each keeps the hedges that
    acted on the degree up to it (pyfuzzylite agrees)."""
    text = FLL.replace(
        "then y is very a and z is c", "then y is very a and z is c and y is somewhat b"
    )
    rb = loads_fll(text, source="t.fll")
    assert [r.hedges for r in rb.rules[:3]] == [(("very",),), (("very",),), (("somewhat", "very"),)]
    engine = fl.FllImporter().from_string(text)
    engine.output_variables[0].defuzzifier.resolution = 20_000
    x = np.linspace(0, 1, 51)
    engine.input_variables[0].value = x
    engine.process()
    got = FastEngine(rb).evaluate_array(x[:, None])
    for j, var in enumerate(engine.output_variables):
        assert np.allclose(got[:, j], var.value, rtol=0, atol=2e-4), var.name


def test_artifacts_and_the_tuner_keep_the_hedges_or_refuse_them():
    """The frozen description round-trips them (a table artifact is checked against it), the
    rule-base artifact carries them (version 3: per output, one hedge list per rule entry;
    tests/test_rulebase_artifact_methods.py checks it against the engine and the C), the
    tuner's consequent choice keeps them."""
    from fuzzytune.engines.fast import FastEngine as Engine
    from fuzzytune.evaluation._params import ParamMap, TuneSpec
    from fuzzytune.export.freeze import (
        describe_rulebase,
        rulebase_content,
        rulebase_from_description,
    )

    rb = loads_fll(FLL, source="h.fll")
    assert rulebase_from_description(describe_rulebase(rb)) == rb
    content = rulebase_content(rb, {v.name: v.range for v in rb.inputs}, Engine(rb))
    y = next(o for o in content["outputs"] if o["name"] == "y")
    # y's entries: rule 0 (very a), rule 2 (extremely seldom a: seldom acts first), rule 1 (b)
    assert y["hedges"] == [["very"], ["seldom", "extremely"], ["somewhat"]]
    pm = ParamMap(rb, TuneSpec(consequents=True))
    x = pm.encode(rb)
    x[pm.integrality] = 0  # every Mamdani consequent its first term
    tuned = pm.decode(x)
    assert [r.hedges for r in tuned.rules] == [r.hedges for r in rb.rules]
    assert tuned.rules != rb.rules  # the consequents did change
