"""All 20 aggregation x defuzzification combinations on random rule bases of every MF kind,
against the brute-force reference ``tests/_systems.dense_reference`` at 200,001 samples.

Each case is a seeded random rule base (1-3 inputs, 1-2 outputs, any kinds, and/or/not,
weights, min/prod operators) evaluated at a few random points. Tolerances, per mode:

* centroid / bisector: 1e-6 of the span for the exact modes (additive, exact, quadrature),
  one engine sample (span / 2000 at resolution 2001) for the sampled mode, plus three times
  the reference's own discretisation error, estimated from a coarser grid (a kink or a
  near-vertical edge between samples);
* mom / som / lom: only on rows a sampler can decide (``maxima_unambiguous``), two reference
  steps (exact modes) or one engine sample (sampled), plus the same estimate.
"""

from __future__ import annotations

import numpy as np
import pytest
from _systems import dense_reference, maxima_unambiguous, random_rulebase

from fuzzytune.engines.fast import FastEngine

AGGREGATIONS = ("max", "sum", "min", "probor")
DEFUZZ = ("centroid", "bisector", "mom", "som", "lom")
N_REF = 200_001
SEEDS = range(3)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize("agg", AGGREGATIONS)
def test_every_combination_matches_brute_force(agg, defuzz, seed):
    rng = np.random.default_rng(1000 * AGGREGATIONS.index(agg) + 100 * DEFUZZ.index(defuzz) + seed)
    rb = random_rulebase(rng, aggregation=agg, defuzzification=defuzz, resolution=2001)
    engine = FastEngine(rb)
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    x = rng.uniform(lo, hi, (3, len(lo)))
    y = engine.evaluate_array(x)
    keep = np.ones(len(x), dtype=bool)
    if defuzz in ("mom", "som", "lom"):
        keep = maxima_unambiguous(
            rb, x, atol=1e-3 * min(o.range[1] - o.range[0] for o in rb.outputs), rtol=1e-4
        )
    for o, var in enumerate(rb.outputs):
        span = var.range[1] - var.range[0]
        sampled = engine.modes[var.name] == "sampled"
        for i in np.flatnonzero(keep):
            point = dict(zip(rb.input_names, x[i]))
            ref = dense_reference(rb, point, span / (N_REF - 1))[var.name]
            if np.isnan(ref):
                assert y[i, o] == var.default
                continue
            coarse = dense_reference(rb, point, span / 28284)[var.name]
            estimate = abs(ref - coarse) if np.isfinite(coarse) else 0.0
            if defuzz in ("centroid", "bisector"):
                tol = span / 2000 if sampled else 1e-6 * span
            else:
                tol = span / 2000 if sampled else 2 * span / (N_REF - 1)
            assert abs(y[i, o] - ref) <= tol + 3 * estimate, (engine.modes, x[i], y[i, o], ref)


@pytest.mark.parametrize("defuzz", DEFUZZ)
def test_sampled_mode_takes_its_resolution_from_max_error(defuzz):
    """Outputs with no exact mode (non trap/tri terms) are sampled at the resolution that
    ``max_error`` needs (one sample step, the mode's stated bound); the error holds."""
    rng = np.random.default_rng(77 + DEFUZZ.index(defuzz))
    checked = 0
    for _ in range(12):
        rb = random_rulebase(rng, defuzzification=defuzz, resolution=101)
        spans = {o.name: o.range[1] - o.range[0] for o in rb.outputs}
        max_error = min(spans.values()) / 5000
        engine = FastEngine(rb, max_error=max_error)
        for var in rb.outputs:
            if engine.modes[var.name] != "sampled":
                assert engine.resolutions[var.name] is None
                continue
            assert engine.resolutions[var.name] == int(np.ceil(spans[var.name] / max_error)) + 1
        lo = np.array([v.range[0] for v in rb.inputs])
        hi = np.array([v.range[1] for v in rb.inputs])
        x = rng.uniform(lo, hi, (3, len(lo)))
        y = engine.evaluate_array(x)
        keep = np.ones(len(x), dtype=bool)
        if defuzz in ("mom", "som", "lom"):
            keep = maxima_unambiguous(rb, x, atol=1e-3 * min(spans.values()), rtol=1e-4)
        for o, var in enumerate(rb.outputs):
            if engine.modes[var.name] != "sampled":
                continue
            for i in np.flatnonzero(keep):
                point = dict(zip(rb.input_names, x[i]))
                ref = dense_reference(rb, point, spans[var.name] / (N_REF - 1))[var.name]
                if np.isnan(ref):
                    continue
                coarse = dense_reference(rb, point, spans[var.name] / 28284)[var.name]
                estimate = abs(ref - coarse) if np.isfinite(coarse) else 0.0
                assert abs(y[i, o] - ref) <= max_error + 3 * estimate, (x[i], y[i, o], ref)
                checked += 1
    assert checked > 0


def test_max_error_is_checked():
    from fuzzytune.errors import EngineError

    rb = random_rulebase(np.random.default_rng(1))
    for bad in (0.0, -1.0, float("nan"), float("inf"), "0.1", True):
        with pytest.raises(EngineError, match="max_error must be a positive number"):
            FastEngine(rb, max_error=bad)
    rng = np.random.default_rng(2)
    while "sampled" not in FastEngine(rb).modes.values():
        rb = random_rulebase(rng)
    with pytest.raises(EngineError, match="samples of its range .* at most 2000001"):
        FastEngine(rb, max_error=1e-12)
