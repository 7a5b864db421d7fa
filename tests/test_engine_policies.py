"""Engine policies: NaN/inf, out of range (clip and count, or error), no rule fired, empty min."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from _systems import gap_system, paper_like, tri_system, wide_tri_system

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import EngineError
from fuzzytune.rulebase.model import Variable


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_names_input_and_row(bad):
    """NaN or inf raises EngineError naming the input and the first bad row."""
    engine = FastEngine(paper_like())
    depth = np.array([1.0, 2.0, bad, 3.0])
    with pytest.raises(EngineError, match=r"input 'depth' is .* at row 2"):
        engine.evaluate({"zncc": 0.5, "depth": depth})


def test_non_finite_in_array_hot_path():
    """evaluate_array applies the same NaN policy."""
    x = np.array([[0.5, 1.0], [np.nan, 1.0]])
    with pytest.raises(EngineError, match="'zncc' is nan at row 1"):
        FastEngine(paper_like()).evaluate_array(x)


def test_out_of_range_clipped_and_counted():
    """Under 'clip', values outside the range act as the range end and are counted."""
    engine = FastEngine(paper_like())
    out, ex = engine.evaluate({"zncc": [-0.5, 0.5, 1.7], "depth": [9.0, 2.0, 2.0]}, explain=True)
    edge = engine.evaluate({"zncc": [0.0, 0.5, 1.0], "depth": [4.0, 2.0, 2.0]})
    np.testing.assert_array_equal(out["step"], edge["step"])
    assert ex.clipped == {"zncc": 2, "depth": 1}
    assert engine.stats.clipped == {"zncc": 2, "depth": 1}


@pytest.mark.parametrize(("zncc", "depth"), [(1.2, 1.0), (0.5, -0.1)])
def test_out_of_range_error_policy(zncc, depth):
    """Under 'error', an out-of-range value raises EngineError naming input, value and range."""
    engine = FastEngine(paper_like(out_of_range="error"))
    with pytest.raises(EngineError, match=r"at row 0 is outside its range"):
        engine.evaluate({"zncc": zncc, "depth": depth})
    assert engine.evaluate({"zncc": 1.0, "depth": 4.0})["step"] < 0  # the edges are inside


def test_no_rule_fired_returns_default_and_counts(caplog):
    """In the coverage gap the declared default comes back, counted and logged."""
    engine = FastEngine(gap_system(default=0.25))
    with caplog.at_level(logging.WARNING, logger="fuzzytune.engines.fast"):
        out, ex = engine.evaluate({"x": np.array([1.0, 5.0, 9.0])}, explain=True)
    np.testing.assert_allclose(out["y"], [0.5, 0.25, 0.5])
    np.testing.assert_array_equal(ex.no_rule_fired, [False, True, False])
    np.testing.assert_array_equal(ex.defaulted["y"], [False, True, False])
    assert engine.stats.defaulted == {"y": 1}
    assert "declared default" in caplog.text


def test_no_rule_fired_without_default_is_an_error():
    """No default declared: EngineError saying no rule fired, at which row."""
    with pytest.raises(EngineError, match=r"no rule fired at row 1 .*outputs.y.default"):
        FastEngine(gap_system(default=None)).evaluate({"x": np.array([1.0, 5.0])})


def test_empty_min_aggregate_returns_default():
    """Min over ALL rules is empty as soon as one rule has zero strength: default returned."""
    rb = tri_system(aggregation="min")  # at x = 1 rule r2 (x is hi) is 0; at x = 9, r0 is 0
    engine = FastEngine(rb)
    out, ex = engine.evaluate({"x": [1.0, 9.0], "y": [0.0, 0.5]}, explain=True)
    np.testing.assert_allclose(out["z"], [50.0, 50.0])
    assert ex.defaulted["z"].all()
    assert not ex.no_rule_fired.any()


def test_empty_min_aggregate_without_default_is_an_error():
    """The same without a default names the empty min aggregate."""
    rb = tri_system(aggregation="min")
    out = rb.outputs[0]
    rb = rb.replace(outputs=(Variable(out.name, out.range, out.unit, out.terms),))
    with pytest.raises(EngineError, match="min-aggregated set is empty at row 0"):
        FastEngine(rb).evaluate({"x": 1.0, "y": 0.0})


def test_min_aggregate_nonempty_when_all_overlap():
    """With overlapping consequents and all rules firing, min aggregation gives a value."""
    out = FastEngine(wide_tri_system(aggregation="min")).evaluate({"x": 0.3, "y": 0.6})
    assert 0.0 < out["z"] < 10.0


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"aggregation": "avg"}, "unknown aggregation 'avg'; known: bounded_sum, drastic_sum"),
        ({"defuzzification": "centriod"}, "unknown defuzzification 'centriod'"),
    ],
)
def test_unknown_method_names(overrides, message):
    """Unknown method names are refused with the list of known ones."""
    with pytest.raises(EngineError, match=message):
        FastEngine(paper_like(), **overrides)
