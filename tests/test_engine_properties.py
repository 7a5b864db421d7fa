"""Hypothesis properties of the engine on random rule bases (any kinds, operators, methods)."""

from __future__ import annotations

import numpy as np
from _systems import dense_reference, paper_like, random_rulebase
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzytune.engines.fast import FastEngine

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _points(rb, rng, n):
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    span = hi - lo
    # a few points outside the range too: they are clipped
    return rng.uniform(lo - 0.1 * span, hi + 0.1 * span, (n, len(lo)))


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_outputs_finite_and_inside_range(seed):
    """For finite inputs every output is finite and inside its declared range."""
    rng = np.random.default_rng(seed)
    rb = random_rulebase(rng)
    y = FastEngine(rb).evaluate_array(_points(rb, rng, 25))
    for o, var in enumerate(rb.outputs):
        assert np.isfinite(y[:, o]).all()
        assert (y[:, o] >= var.range[0] - 1e-9).all()
        assert (y[:, o] <= var.range[1] + 1e-9).all()


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_memberships_firing_and_aggregate_in_unit_interval(seed):
    """Memberships and firing strengths lie in [0, 1]; aggregates are >= 0 (<= 1 unless sum)."""
    rng = np.random.default_rng(seed)
    rb = random_rulebase(rng)
    engine = FastEngine(rb)
    x = _points(rb, rng, 20)
    for values in engine.memberships(
        np.clip(x, [v.range[0] for v in rb.inputs], [v.range[1] for v in rb.inputs])
    ).values():
        assert ((values >= 0) & (values <= 1)).all()
    _, ex = engine.evaluate(x, explain=True)
    assert ((ex.firing >= 0) & (ex.firing <= 1)).all()
    for agg in ex.aggregate.values():
        assert (agg >= 0).all()
        if rb.methods.aggregation != "sum":
            assert (agg <= 1 + 1e-12).all()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), agg=st.sampled_from(["max", "sum", "min", "probor"]))
def test_centroid_matches_brute_force(seed, agg):
    """Centroid equals an independent brute-force evaluation (fine grid), for any system.

    Tolerance: the brute force's own discretisation error, estimated from two coarser grids
    (``3 max |ref(h) - ref(h')|`` for ``h' = 2 h`` and ``h' = sqrt(2) h``: the second is not
    nested in the reference grid, so a near-vertical edge - a tiny firing strength clipping a
    term - cannot fall between the same samples of both and fake agreement), plus 1e-6 of the
    range for the exact modes or one sample of the engine's ``resolution`` grid for the
    sampled mode.
    """
    rng = np.random.default_rng(seed)
    rb = random_rulebase(rng, aggregation=agg, defuzzification="centroid", resolution=2001)
    engine = FastEngine(rb)
    x = _points(rb, rng, 4)
    y = engine.evaluate_array(x)
    for o, var in enumerate(rb.outputs):
        span = var.range[1] - var.range[0]
        tol = span / 2000 if engine.modes[var.name] == "sampled" else 1e-6 * span
        for i in range(len(x)):
            point = dict(zip(rb.input_names, x[i]))
            ref = dense_reference(rb, point, span / 40000)[var.name]
            if np.isnan(ref):
                assert y[i, o] == var.default
            else:
                coarse = dense_reference(rb, point, span / 20000)[var.name]
                other = dense_reference(rb, point, span / 28284)[var.name]
                estimate = max(abs(ref - coarse), abs(ref - other))
                assert abs(y[i, o] - ref) <= tol + 3 * estimate


@settings(max_examples=30, deadline=None)
@given(z=st.floats(0, 1), d=st.floats(0, 4))
def test_paper_like_single_point_equals_batch(z, d):
    """A single point gives the same value as inside a batch (no cross-row leakage)."""
    engine = FastEngine(paper_like())
    batch = engine.evaluate_array(np.array([[0.5, 2.0], [z, d], [1.0, 0.0]]))
    single = engine.evaluate({"zncc": z, "depth": d})["step"]
    assert abs(single - batch[1, 0]) <= 1e-12 * max(1.0, abs(single))
