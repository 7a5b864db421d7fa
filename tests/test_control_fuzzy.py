"""The fuzzy controller: any rule file x methods, scalar == batch, the history-based input."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzytune.control.base import Observation
from fuzzytune.control.fuzzy import FuzzyController
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import SpecError
from fuzzytune.evaluation.replay import ReplayConfig, SweepTable, replay, start_angles_deg
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable

PAPER = "rulebases/vergence-paper.toml"


def _tiny(input_name="zncc"):
    """low ZNCC -> verge (tri -10,-5,0); high ZNCC -> zero (tri -1,0,1)."""
    zin = Variable(
        input_name,
        (-1.0, 1.0) if input_name != "zncc" else (0.0, 1.0),
        terms=(
            Term("low", "trap", {"a": -1.0, "b": -1.0, "c": 0.3, "d": 0.5}),
            Term("high", "trap", {"a": 0.3, "b": 0.5, "c": 1.0, "d": 1.0}),
        ),
    )
    out = Variable(
        "step",
        (-10.0, 10.0),
        terms=(
            Term("V", "tri", {"a": -10.0, "b": -5.0, "c": 0.0}),
            Term("Z", "tri", {"a": -1.0, "b": 0.0, "c": 1.0}),
        ),
        default=0.0,
    )
    rules = (
        Rule(Is(input_name, "low"), (("step", "V"),)),
        Rule(Is(input_name, "high"), (("step", "Z"),)),
    )
    return RuleBase("tiny", (zin,), (out,), rules, Methods(aggregation="max"))


def test_hand_computed_steps():
    """One rule fully fired: the centroid of its triangle (-5 deg = verge, 0 = stand still)."""
    c = FuzzyController(_tiny())
    c.reset()
    assert c.step(Observation(1.0, 1.0, zncc=0.1)) == pytest.approx(-5.0, abs=1e-6)
    assert c.step(Observation(1.0, 1.0, zncc=0.9)) == pytest.approx(0.0, abs=1e-6)


def test_paper_rulebase_matches_the_engine_for_every_method():
    """Steps are the engine's output on (zncc, depth), inf depth saturated to 4 m."""
    rb = load_rulebase(PAPER)
    zn = np.array([0.2, 0.5, 0.62, 0.93, 0.5])
    depth = np.array([0.5, 1.5, 3.0, np.inf, 8.0])
    for agg in ("sum", "max", "probor"):
        for d in ("centroid", "bisector", "mom", "som", "lom"):
            c = FuzzyController(rb, aggregation=agg, defuzzification=d)
            c.reset()
            got = [c.step(Observation(1, 1, zncc=z, depth_m=dd)) for z, dd in zip(zn, depth)]
            eng = FastEngine(rb, aggregation=agg, defuzzification=d)
            want = eng.evaluate_array(np.column_stack([zn, np.minimum(depth, 4.0)]))[:, 0]
            np.testing.assert_allclose(got, want, atol=1e-9, err_msg=f"{agg}/{d}")


def test_frame_cache_gives_the_same_trajectories():
    """Evaluating once per frame and stepping per episode give the same replay."""
    rb = load_rulebase(PAPER)
    th = np.round(np.arange(0.0, 12.0001, 0.1), 10)
    t = SweepTable.from_arrays(
        th, 0.5 + 0.45 * np.exp(-((th - 3.0) ** 2) / 2), recording_id="s", baseline_m=0.2
    )
    starts = [start_angles_deg(t, 20, seed=1)]
    c = FuzzyController(rb)
    assert c.frame_cacheable
    a = replay(c, [t], starts, frame_cache=True)
    b = replay(c, [t], starts, frame_cache=False)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_allclose(a.theta_deg, b.theta_deg, atol=1e-9)


def test_history_input_without_engine_changes():
    """A rule base whose input is the paper's third, history-based input just works."""
    rb = _tiny("zncc_minus_best")
    c = FuzzyController(rb)
    assert not c.frame_cacheable
    c.reset()
    s0 = c.step(Observation(1, 1, zncc=0.2))  # first image: 0 -> 'low' -> verge
    s1 = c.step(Observation(2, 2, zncc=0.9))  # 0.9 - 0.2 = 0.7 -> 'high' -> stand still
    s2 = c.step(Observation(3, 3, zncc=0.9))  # 0.9 - 0.9 = 0 -> 'low' -> verge
    assert s0 == pytest.approx(-5.0, abs=1e-6)
    assert s1 == pytest.approx(0.0, abs=1e-6)
    assert s2 == pytest.approx(-5.0, abs=1e-6)  # same ZNCC as before, other step: history
    th = np.arange(0.0, 6.0001, 0.1)
    t = SweepTable.from_arrays(th, np.exp(-((th - 3) ** 2)), recording_id="h")
    r = replay(c, [t], [[0.5, 1.0]], config=ReplayConfig(max_steps=5))
    assert (r.steps >= 1).all()


def test_bad_rule_files_are_clear():
    """An input without a feature or an unknown output is one SpecError."""
    with pytest.raises(SpecError, match="known features"):
        FuzzyController(_tiny("sharpness"))
    with pytest.raises(SpecError, match="outputs: step"):
        FuzzyController(_tiny(), output="speed")
