"""FastEngine against scikit-fuzzy's ControlSystemSimulation (max aggregation), and the bridge.

scikit-fuzzy samples each output on ``resolution`` points ``s = range / (resolution - 1)``
apart (adding the clip points of each term) and integrates the linear interpolant; where two
implied sets cross inside a sample cell its set differs from the exact one in that cell only.
So its centroid/bisector agree with ours to a fraction of ``s`` (stated: ``s / 4``) and any
maximum to within one sample (``s``). It fuzzifies inputs by interpolating sampled input
terms: exact for the piecewise-linear inputs of ``tri_system`` (corners on its grid), and
for the Gaussian inputs of the paper-like system exact on the grid points, which is where its
maxima are compared.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import skfuzzy.control as skctrl
from _systems import gap_system, maxima_unambiguous, paper_like, tri_system

from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.reference import SkfuzzyEngine, to_skfuzzy
from fuzzytune.errors import EngineError

DEFUZZ = ["centroid", "bisector", "mom", "som", "lom"]
INPUT_RESOLUTION = 1001


def _grid(rb, k):
    """k x k points on the input universes' sample grid (exact fuzzification in skfuzzy)."""
    axes = []
    for var in rb.inputs:
        u = np.linspace(var.range[0], var.range[1], INPUT_RESOLUTION)
        axes.append(u[np.linspace(0, INPUT_RESOLUTION - 1, k).astype(int)])
    return np.array(list(itertools.product(*axes)))


def _random(rb, n, seed):
    rng = np.random.default_rng(seed)
    lo = [v.range[0] for v in rb.inputs]
    hi = [v.range[1] for v in rb.inputs]
    return rng.uniform(lo, hi, (n, len(lo)))


def _compare(rb, x, defuzz):
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    theirs = SkfuzzyEngine(rb, input_resolution=INPUT_RESOLUTION).evaluate_array(x)[:, 0]
    out = rb.outputs[0]
    step = (out.range[1] - out.range[0]) / (rb.methods.resolution - 1)
    tol = step if defuzz in ("mom", "som", "lom") else step / 4
    keep = np.ones(len(x), dtype=bool)
    if defuzz in ("mom", "som", "lom"):
        keep = maxima_unambiguous(rb, x, atol=step, rtol=1e-4)
        assert keep.mean() >= 0.5
    err = np.abs(ours - theirs)[keep]
    assert (err <= tol).all(), f"max error {err.max():.3g} > {tol:.3g}"


@pytest.mark.parametrize("defuzz", DEFUZZ)
def test_tri_system_grid_and_random(defuzz):
    """Piecewise-linear inputs, and/or/not, weights: grid + random points within tolerance."""
    rb = tri_system(aggregation="max", defuzzification=defuzz)
    x = np.concatenate([_grid(rb, 5), _random(rb, 15, seed=7)])
    _compare(rb, x, defuzz)


@pytest.mark.parametrize("defuzz", DEFUZZ)
def test_paper_like_max(defuzz):
    """The paper's system under max aggregation: on the grid (and random for integrals)."""
    rb = paper_like(aggregation="max", defuzzification=defuzz)
    x = _grid(rb, 5)
    if defuzz in ("centroid", "bisector"):
        x = np.concatenate([x, _random(rb, 10, seed=11)])
    _compare(rb, x, defuzz)


def test_sum_aggregation_differs_as_documented():
    """scikit-fuzzy's per-term accumulation is not MATLAB's sum: a large, real difference."""
    rb = paper_like()
    x = _random(rb, 30, seed=5)
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    theirs = SkfuzzyEngine(rb).evaluate_array(x)[:, 0]
    diff = np.abs(ours - theirs).max()
    assert 0.3 < diff < 5.0


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # skfuzzy's own np.maximum use
def test_control_system_is_real_and_complete():
    """to_skfuzzy builds a real ControlSystem with every rule, input and output."""
    rb = tri_system()
    system = to_skfuzzy(rb)
    assert isinstance(system, skctrl.ControlSystem)
    assert len(list(system.rules)) == len(rb.rules)
    assert {a.label for a in system.antecedents} == set(rb.input_names)
    assert {c.label for c in system.consequents} == set(rb.output_names)
    sim = skctrl.ControlSystemSimulation(system)
    sim.input["x"] = 3.0
    sim.input["y"] = 0.1
    sim.compute()
    assert sim.output["z"] == pytest.approx(
        FastEngine(rb).evaluate({"x": 3.0, "y": 0.1})["z"], abs=0.05
    )


def test_prod_implication_refused():
    """scikit-fuzzy only clips; asking it for prod implication is an EngineError."""
    with pytest.raises(EngineError, match="only min"):
        to_skfuzzy(paper_like(implication="prod"))


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # skfuzzy's own np.maximum use
def test_nan_refused_where_skfuzzy_answers():
    """Raw scikit-fuzzy returns a plausible number for NaN; the bridge refuses it."""
    rb = paper_like()
    sim = skctrl.ControlSystemSimulation(to_skfuzzy(rb))
    sim.input["zncc"] = float("nan")
    sim.input["depth"] = 1.0
    sim.compute()
    assert np.isfinite(sim.output["step"])
    with pytest.raises(EngineError, match="'zncc' is nan at row 0"):
        SkfuzzyEngine(rb).evaluate({"zncc": float("nan"), "depth": 1.0})


def test_same_signature_forms():
    """SkfuzzyEngine.evaluate accepts the same forms (scalar dict, arrays, array mode)."""
    rb = tri_system()
    eng = SkfuzzyEngine(rb)
    single = eng.evaluate({"x": 3.0, "y": 0.1})
    assert isinstance(single["z"], float)
    batch = eng.evaluate({"x": np.array([3.0, 6.0]), "y": 0.1})
    arr = SkfuzzyEngine(rb, array_mode=True).evaluate(np.array([[3.0, 0.1], [6.0, 0.1]]))
    np.testing.assert_allclose(batch["z"], arr["z"])
    assert batch["z"][0] == pytest.approx(single["z"])


def test_no_rule_fired_maps_to_default_in_both_modes():
    """Where scikit-fuzzy has no output (no rule fired) the declared default is returned."""
    x = {"x": np.array([1.0, 5.0, 9.0])}
    for array_mode in (False, True):
        out = SkfuzzyEngine(gap_system(0.25), array_mode=array_mode).evaluate(x)
        np.testing.assert_allclose(out["y"], [0.5, 0.25, 0.5])
    with pytest.raises(EngineError, match="no value at row 1"):
        SkfuzzyEngine(gap_system(None)).evaluate(x)


def test_not_of_a_compound_antecedent():
    """``not (a and b)`` translates to scikit-fuzzy's ``~(a & b)`` and evaluates alike."""
    from fuzzytune.rulebase.model import And, Is, Not, Rule

    rb = tri_system()
    extra = Rule(Not(And((Is("x", "lo"), Is("y", "pos")))), (("z", "large"),), 0.9)
    rb = rb.replace(rules=rb.rules + (extra,))
    x = _random(rb, 6, seed=2)
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    theirs = SkfuzzyEngine(rb).evaluate_array(x)[:, 0]
    np.testing.assert_allclose(ours, theirs, atol=100.0 / 1000 / 4)
