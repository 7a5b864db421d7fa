"""Exact on ties: tied peaks, coincident terms, saturated probor, segment-end bisectors.

Every expected value is either computed by hand (comments), fixed by a symmetry of the rule
base, or taken from the brute-force reference ``tests/_systems.dense_reference`` at 200,001
samples of the output range (its own reading of docs/engine.md, rule by rule, no engine
code). The issue-13 cases are the ``test_issue_13_*`` tests.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _engine_bound import needs_kernel
from _systems import dense_reference, many_rules, maxima_unambiguous

from fuzzytune.engines.fast import FastEngine, evaluate
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable

ROOT = Path(__file__).resolve().parents[1]
ALWAYS = Variable("x", (0.0, 1.0), terms=(Term("any", "trap", {"a": 0, "b": 0, "c": 1, "d": 1}),))
AGGREGATIONS = ("max", "sum", "min", "probor")
MAXIMA = ("mom", "som", "lom")
N_REF = 200_001

# exact tie decisions: the compiled kernel's (a sampler decides ties on its samples)
pytestmark = needs_kernel


def tri(name, a, b, c):
    return Term(name, "tri", {"a": a, "b": b, "c": c})


def trap(name, a, b, c, d):
    return Term(name, "trap", {"a": a, "b": b, "c": c, "d": d})


def system(terms, weights, lo=0.0, hi=10.0, **methods) -> RuleBase:
    """x is always 'any' (membership 1), so rule k fires with exactly weights[k] into term k."""
    y = Variable("y", (lo, hi), terms=tuple(terms), default=-1.0)
    rules = tuple(Rule(Is("x", "any"), (("y", t.name),), w) for t, w in zip(terms, weights))
    return RuleBase("ties", (ALWAYS,), (y,), rules, Methods().replace(**methods))


def value(rb: RuleBase, aggregation: str, defuzz: str) -> float:
    return evaluate(rb, {"x": 0.5}, aggregation=aggregation, defuzzification=defuzz)["y"]


def reference(rb: RuleBase, point: dict, **methods) -> dict:
    rbm = rb.with_methods(**methods) if methods else rb
    span = max(o.range[1] - o.range[0] for o in rbm.outputs)
    return dense_reference(rbm, point, span / (N_REF - 1))


# ---- the concrete cases of issue 13 ----------------------------------------------------------
@pytest.mark.parametrize("aggregation", ["max", "probor"])
def test_issue_13_tipping_tied_isolated_peaks_mom_is_their_middle(aggregation):
    """tipping-tri, quality 0, service 8: 'low' fires 1 (peak at 0), 'high' fires 1 (peak at
    25), 'medium' 0: two isolated peaks of equal height, so mom = (0 + 25) / 2 = 12.5 (the
    engine returned 25.0 from a ~1e-15-long 'plateau' left by coincident breakpoints)."""
    rb = load_rulebase(ROOT / "rulebases" / "tipping-tri.toml")
    engine = FastEngine(rb, aggregation=aggregation, defuzzification="mom")
    assert engine.evaluate({"quality": 0.0, "service": 8.0})["tip"] == pytest.approx(12.5, abs=1e-9)


@pytest.mark.parametrize("aggregation", ["max", "probor", "sum"])
@pytest.mark.parametrize("defuzz", MAXIMA)
def test_issue_13_tipping_maxima_on_random_points_match_brute_force(aggregation, defuzz):
    """tipping-tri on 100 random points (and the grid corners, where ties live), every maxima
        defuzzifier, against the 200,001-sample reference, on rows whose answer a sampler can
        decide (``maxima_unambiguous`` at 1e-3: a peak tied exactly but off the reference grid is
    invisible to a sampler; at least 60 % of the rows remain). Tolerance: two reference steps
        (a sampled maximum is found to within one step)."""
    rb = load_rulebase(ROOT / "rulebases" / "tipping-tri.toml").with_methods(
        aggregation=aggregation, defuzzification=defuzz
    )
    rng = np.random.default_rng(13)
    grid = np.array([[q, s] for q in (0.0, 5.0, 10.0) for s in (0.0, 2.0, 5.0, 8.0, 10.0)])
    x = np.concatenate([grid, rng.uniform(0, 10, (100, 2))])
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    keep = maxima_unambiguous(rb, x, atol=1e-3, rtol=1e-3)
    assert keep.mean() >= 0.6
    step = 25.0 / (N_REF - 1)
    for i in np.flatnonzero(keep):
        ref = reference(rb, {"quality": x[i, 0], "service": x[i, 1]})["tip"]
        assert abs(ours[i] - ref) <= 2 * step, (x[i], ours[i], ref)


def test_issue_13_probor_bisector_at_a_segment_end_converges():
    """vergence-disparity, probor/bisector, disparity -4 px: only 'NT' fires (1), its set
    VT = tri(-0.4581, -0.3581, -0.2581) is symmetric, so the bisector is its peak -0.3581 ...
    mirrored: the rules map NT to DT, so +0.3581 (the engine stopped 6 halvings short at
    0.35731875)."""
    rb = load_rulebase(ROOT / "rulebases" / "vergence-disparity.toml")
    engine = FastEngine(rb, aggregation="probor", defuzzification="bisector")
    got = engine.evaluate({"disparity_px": -4.0})["step"]
    ref = reference(rb, {"disparity_px": -4.0}, aggregation="probor", defuzzification="bisector")
    assert got == pytest.approx(ref["step"], abs=1e-6)
    assert got == pytest.approx(0.3581, abs=1e-9)


def test_issue_13_probor_bisector_matches_brute_force_on_every_region():
    """vergence-disparity, probor/bisector on 100 random disparities and every term corner:
    within 1e-6 deg of the 200,001-sample reference (its own error is O(step^2) ~ 1e-8; the
    docs state 3e-7 for this mode)."""
    rb = load_rulebase(ROOT / "rulebases" / "vergence-disparity.toml").with_methods(
        aggregation="probor", defuzzification="bisector"
    )
    corners = sorted({float(v) for t in rb.inputs[0].terms for v in t.params.values()})
    rng = np.random.default_rng(4)
    x = np.concatenate([corners, rng.uniform(-160, 160, 100)])[:, None]
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    for xi, yi in zip(x[:, 0], ours):
        ref = reference(rb, {"disparity_px": xi})["step"]
        assert abs(yi - ref) <= 1e-6, (xi, yi, ref)


def test_issue_13_sigmoid_tail_keeps_a_min_aggregate_alive():
    """A rule fired by a sigmoid tail (sigmoid(-40) ~ 4e-18, which a tanh form rounds to 0)
    under min aggregation: the aggregate min(h, A, B) with A = tri(0, 5, 10), B = tri(5, 10,
    15) is a plateau on [5 + 5h, 10 - 5h], centroid 7.5 by symmetry - not the default."""
    x = Variable("x", (0.0, 1.0), terms=(Term("s", "sigmoid", {"center": 0.0, "slope": -40.0}),))
    y = Variable("y", (0.0, 10.0), terms=(tri("A", 0, 5, 10), tri("B", 5, 10, 15)), default=-1.0)
    rules = (Rule(Is("x", "s"), (("y", "A"),)), Rule(Is("x", "s"), (("y", "B"),), 0.5))
    rb = RuleBase("tail", (x,), (y,), rules, Methods(aggregation="min"))
    for defuzz, want in (("centroid", 7.5), ("bisector", 7.5), ("mom", 7.5)):
        got = evaluate(rb, {"x": 1.0}, defuzzification=defuzz)["y"]
        assert got == pytest.approx(want, abs=1e-9)


def test_issue_13_sentences_speed_zero_strength_rule_empties_the_min_aggregate():
    """vergence-sentences, speed, min aggregation at (0.8167, 1.718): rule 5 is 'not (zncc is
    high or depth is middle)' and depth 1.718 lies on middle's plateau [1.6, 2.4], so middle
    = 1 and probor(a, 1) = 1 exactly: the rule's strength is exactly 0 (not round-off) and the
    min over all rules is identically 0 - the documented empty aggregate, the default 0.2.
    (The value 0.467 reported in the issue is the limit for a strength -> 0+, which the
    documented semantics do not take.)"""
    rb = load_rulebase(ROOT / "rulebases" / "vergence-sentences.toml")
    engine = FastEngine(rb, aggregation="min")
    out, why = engine.evaluate({"zncc": 0.8167, "depth": 1.718}, explain=True)
    assert why.firing[0, 4] == 0.0
    assert out["speed"] == 0.2
    assert why.defaulted["speed"][0]


# ---- hand-built ties ------------------------------------------------------------------------
@pytest.mark.parametrize("aggregation", ["max", "sum", "probor"])
@pytest.mark.parametrize("h", [1.0, 0.7, 1e-9])
def test_symmetric_pair_mom_is_the_centre(aggregation, h):
    """Two mirror-image terms about 5 fired equally: mom is 5 by symmetry, som/lom mirror each
    other, for clipped plateaus (h < 1) and isolated peaks (h = 1) alike."""
    rb = system([tri("a", 0, 2, 4.5), tri("b", 5.5, 8, 10)], [h, h])
    assert value(rb, aggregation, "mom") == pytest.approx(5.0, abs=1e-9)
    som, lom = value(rb, aggregation, "som"), value(rb, aggregation, "lom")
    assert som + lom == pytest.approx(10.0, abs=1e-9)


@pytest.mark.parametrize("aggregation", AGGREGATIONS)
def test_coincident_terms_written_differently_are_one_set(aggregation):
    """The same triangle written as tri(0.1 + 0.2, 5, 9.7) and trap(0.3, 5, 5, 9.7) (corners
    that differ by round-off) fired at 1: one peak at 5 for every maxima method. Under probor
    the aggregate 1 - (1 - f)^2 is maximal (within 1e-12) where 1 - f <= 1e-6, i.e. within
    4.7e-6 of the peak on both sides (both edges are 4.7 long)."""
    rb = system([tri("a", 0.1 + 0.2, 5.0, 9.7), trap("b", 0.3, 5.0, 5.0, 9.7)], [1.0, 1.0])
    band = 4.7e-6 if aggregation == "probor" else 0.0
    want = {"mom": 5.0, "som": 5.0 - band, "lom": 5.0 + band}
    for defuzz in MAXIMA:
        got = value(rb, aggregation, defuzz)
        assert got == pytest.approx(want[defuzz], abs=1e-9 + 1e-3 * band), defuzz


def test_plateau_outweighs_an_isolated_peak_of_the_same_height():
    """max aggregation: a clipped plateau [2, 3] at 1 (trap) and an isolated peak at 8 (tri at
    full strength): the maximal set is [2, 3] plus a point, so mom = 2.5, som 2, lom 8."""
    rb = system([trap("p", 1, 2, 3, 4), tri("q", 7, 8, 9)], [1.0, 1.0])
    assert value(rb, "max", "mom") == pytest.approx(2.5, abs=1e-9)
    assert value(rb, "max", "som") == pytest.approx(2.0, abs=1e-9)
    assert value(rb, "max", "lom") == pytest.approx(8.0, abs=1e-9)


@pytest.mark.parametrize("left", [105.0, 45.0])
def test_saturated_probor_nearly_flat_maximum_inside_a_segment(left):
    """Six rules into tri(5 - left, 5, 50), all at strength 1, probor: 1 - (1 - f)^6 with
    f = 1 - (5 - x) / left on the left and 1 - (x - 5) / 45 on the right. It is within the
    1e-12 band where 1 - f <= 1e-2: som = 5 - left / 100, lom = 5 + 0.45 - a stretch inside
    the two segments next to the peak, not the peak alone. Tolerance 1e-4: round-off of the
    aggregate near 1 (1e-16) over its slope there (~6e-12 per unit) moves the cut ~2e-5."""
    terms = [tri(f"t{k}", 5.0 - left, 5.0, 50.0) for k in range(6)]
    rb = system(terms, [1.0] * 6, lo=-100.0, hi=50.0)
    som, lom = 5.0 - left / 100.0, 5.0 + 0.45
    assert value(rb, "probor", "som") == pytest.approx(som, abs=1e-4)
    assert value(rb, "probor", "lom") == pytest.approx(lom, abs=1e-4)
    assert value(rb, "probor", "mom") == pytest.approx(0.5 * (som + lom), abs=1e-4)
    ref = reference(rb, {"x": 0.5}, aggregation="probor", defuzzification="som")["y"]
    assert value(rb, "probor", "som") == pytest.approx(ref, abs=1e-3)


@pytest.mark.parametrize("aggregation", ["max", "sum"])
def test_nearly_flat_sum_plateau_inside_a_segment(aggregation):
    """A rising and a falling edge of equal slope overlapping (sum: constant 1 on [4, 6]) and a
    slightly steeper falling edge (max: the higher line): mom/som/lom from the exact maximal
    set, checked against the 200,001-sample reference to two steps."""
    rb = system([trap("up", 0, 6, 10, 10), trap("down", 0, 0, 4, 10)], [1.0, 1.0])
    step = 10.0 / (N_REF - 1)
    for defuzz in MAXIMA:
        ref = reference(rb, {"x": 0.5}, aggregation=aggregation, defuzzification=defuzz)["y"]
        assert value(rb, aggregation, defuzz) == pytest.approx(ref, abs=2 * step), defuzz


@pytest.mark.parametrize("defuzz", ["centroid", "bisector"])
def test_probor_grouped_per_term_matches_brute_force_with_many_rules(defuzz):
    """probor + min implication with 100 rules sharing 5 output terms (the rules are grouped
    per term: C_t (1 - mu_t)^K_t): within 1e-6 deg of the 200,001-sample reference on 4
    random points, including one where a rule fires at exactly 1 (saturated: aggregate 1)."""
    rb = many_rules(100).with_methods(aggregation="probor", defuzzification=defuzz)
    rng = np.random.default_rng(21)
    x = np.concatenate([rng.uniform([0, 0], [1, 4], (3, 2)), [[0.0, 0.0]]])
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    for xi, yi in zip(x, ours):
        ref = reference(rb, {"zncc": xi[0], "depth": xi[1]})["step"]
        assert abs(yi - ref) <= 1e-6, (xi, yi, ref)
