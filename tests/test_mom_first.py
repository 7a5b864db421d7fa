"""``mom_first``: fuzzylite 5/6 (C++)'s MeanOfMaximum, the middle of the FIRST maximal
plateau of the sampled aggregate (its loop: a new maximum starts a plateau, an equal value
extends it only while still on that plateau). Checked against that loop written out here,
a hand-computed rule base, and the readers' dialect choice."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzytune.engines._samples import defuzzify_samples
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError
from fuzzytune.formats.fll import dumps_fll, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable
from fuzzytune.rulebase.validate import check, errors


def _fuzzylite_loop(u: np.ndarray, y: np.ndarray) -> float:
    """fuzzylite 6's MeanOfMaximum::defuzzify over given samples (exact equality here)."""
    ymax, small, large, same = -1.0, u[0], u[-1], False
    for x, v in zip(u, y):
        if v > ymax:
            ymax, small, large, same = v, x, x, True
        elif v == ymax and same:
            large = x
        elif v < ymax:
            same = False
    return 0.5 * (small + large)


def test_first_plateau_matches_fuzzylites_loop_on_random_sets():
    rng = np.random.default_rng(3)
    u = np.linspace(0.0, 10.0, 41)
    y = rng.integers(0, 4, (500, 41)) / 3.0  # many ties: several separate maximal runs
    y[0] = 0.0
    y[0, [5, 6, 7, 20, 21, 40]] = 1.0  # two plateaus and a last sample
    value, empty = defuzzify_samples("mom_first", u, y)
    for i in range(len(y)):
        if y[i].max() > 0:
            assert value[i] == pytest.approx(_fuzzylite_loop(u, y[i]), abs=1e-12)
        else:
            assert empty[i] and np.isnan(value[i])
    assert value[0] == pytest.approx(0.5 * (u[5] + u[7]))
    mom, _ = defuzzify_samples("mom", u, y[:1])
    assert mom[0] != pytest.approx(value[0])  # mom averages all six samples


def _two_peaks(method: str) -> RuleBase:
    """Two rules fire equally: plateaus [2, 3] and [7, 8] at 0.5 (min implication)."""
    x = Variable("x", (0.0, 1.0), terms=(Term("a", "trap", {"a": -1, "b": 0, "c": 1, "d": 2}),))
    terms = (
        Term("lo", "trap", {"a": 1.5, "b": 2.0, "c": 3.0, "d": 3.5}),
        Term("hi", "trap", {"a": 6.5, "b": 7.0, "c": 8.0, "d": 8.5}),
    )
    y = Variable("y", (0.0, 10.0), terms=terms)
    rules = (Rule(Is("x", "a"), (("y", "lo"),)), Rule(Is("x", "a"), (("y", "hi"),)))
    return RuleBase("two", (x,), (y,), rules, Methods(defuzzification=method, resolution=1001))


def test_engine_takes_the_first_plateau_within_one_step():
    x = np.array([[0.5]])
    first = FastEngine(_two_peaks("mom_first")).evaluate_array(x)[0, 0]
    every = FastEngine(_two_peaks("mom")).evaluate_array(x)[0, 0]
    assert abs(first - 2.5) <= 0.01 and abs(every - 5.0) <= 0.01
    assert FastEngine(_two_peaks("mom_first")).modes["y"] == "sampled"


def test_rule_file_round_trip_and_refusals():
    rb = _two_peaks("mom_first")
    assert errors(check(rb)) == []
    text = dumps_rulebase(rb)
    assert 'defuzzification = "mom_first"' in text and loads_rulebase(text) == rb
    with pytest.raises(FuzzytuneError, match="mom_first' cannot be written as FLL"):
        dumps_fll(rb)
    points = (Term("lo", "singleton", {"value": 2.0}), Term("hi", "singleton", {"value": 7.0}))
    single = rb.replace(outputs=(Variable("y", (0.0, 10.0), terms=points),))
    assert any("mom_first" in e.message for e in errors(check(single)))


HEAD = """Engine: e
InputVariable: x
  enabled: true
  range: 0.000 1.000
  lock-range: false
  term: a Triangle 0.000 0.500 1.000
OutputVariable: y
  enabled: true
  range: 0.000 1.000
  lock-range: false
  aggregation: Maximum
  defuzzifier: MeanOfMaximum{res}
  default: nan
  term: b Triangle 0.000 0.500 1.000
RuleBlock: r
  enabled: true
  conjunction: Minimum
  implication: Minimum
  rule: if x is a then y is b
"""


@pytest.mark.parametrize(
    ("res", "head", "method"),
    [(" 500", "", "mom_first"), ("", "", "mom"), (" 500", "# written by fuzzytune\n", "mom"),
     ("", "#fuzzylite 6.0\n", "mom_first")],
)  # fmt: skip
def test_fll_dialect_decides_the_mean_of_maximum(res, head, method):
    """fuzzylite 5/6 (C++) always write the resolution, pyfuzzylite 8 only off its default."""
    rb = loads_fll(head + HEAD.format(res=res), source="t.fll")
    assert rb.methods_for("y").defuzzification == method
