"""FastEngine against pyfuzzylite 8.0.6 (independent oracle) for sum, probor and min.

fuzzylite integrates with the midpoint rule on ``R`` divisions of the output range, so it
places any abscissa to within one division ``d = range / R``; the fast engine is exact for
trap/tri outputs (sum, min, probor maxima; probor centroid/bisector by Gauss-Legendre to
~1e-9). Tolerance: ``d``. fuzzylite's mom is
the mean of maximal samples and its bisector the mean of the samples closest to half the area,
the same definitions as ours in the limit. Maxima are compared on rows where they are
unambiguous (see ``maxima_unambiguous``).
"""

from __future__ import annotations

import warnings
import zlib

import fuzzylite as fl
import numpy as np
import pytest
from _engine_bound import KERNEL, fallback_step
from _fuzzylite import fuzzylite_engine, fuzzylite_evaluate, fuzzylite_split_maxima
from _systems import maxima_unambiguous, paper_like, tri_system, wide_tri_system

from fuzzytune.engines.fast import FastEngine

FL_RESOLUTION = 10_000
OUR_RESOLUTION = 1001
DEFUZZ = ["centroid", "bisector", "mom", "som", "lom"]
CASES = [
    (paper_like, "sum", "min"),
    (paper_like, "probor", "min"),
    (paper_like, "sum", "prod"),
    (tri_system, "sum", "min"),
    (tri_system, "probor", "min"),
    (tri_system, "max", "prod"),
    (wide_tri_system, "sum", "min"),
    (wide_tri_system, "probor", "prod"),
    (wide_tri_system, "min", "min"),
    (wide_tri_system, "min", "prod"),
]


def _points(rb, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    return rng.uniform(lo, hi, (n, len(lo)))


@pytest.mark.parametrize("defuzz", DEFUZZ)
@pytest.mark.parametrize(
    ("make", "aggregation", "implication"),
    CASES,
    ids=[f"{m.__name__}-{a}-{i}" for m, a, i in CASES],
)
def test_matches_fuzzylite(make, aggregation, implication, defuzz):
    """Same outputs as fuzzylite within one fuzzylite division."""
    rb = make(
        aggregation=aggregation,
        defuzzification=defuzz,
        implication=implication,
        resolution=OUR_RESOLUTION,
    )
    x = _points(
        rb, 60, seed=zlib.crc32(f"{make.__name__}-{aggregation}-{implication}-{defuzz}".encode())
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fuzzylite's triangles divide by zero on vertical edges
        engine = fuzzylite_engine(rb, FL_RESOLUTION)
        oracle = fuzzylite_evaluate(rb, engine, x)
        split = fuzzylite_split_maxima(rb, engine)
    ours_engine = FastEngine(rb)
    ours = ours_engine.evaluate_array(x)
    span = np.array([v.range[1] - v.range[0] for v in rb.outputs])
    # without numba the fallback samples these outputs: its bound, one step, is added
    steps = np.array([fallback_step(ours_engine, name) for name in rb.output_names])
    tol = span / FL_RESOLUTION + steps
    if KERNEL:  # trap/tri outputs: every mode is exact here
        assert "sampled" not in ours_engine.modes.values()
    keep = np.ones(len(x), dtype=bool)
    if defuzz in ("mom", "som", "lom") and steps.any():
        pytest.skip(
            "the no-numba fallback samples these maxima: it can miss a peak narrower than its "
            "step (its stated caveat); test_engine_kernels.py checks it on unambiguous rows"
        )
    if defuzz in ("mom", "som", "lom"):
        keep = maxima_unambiguous(rb, x, atol=float(tol.min()), rtol=1e-4) & ~split
        assert keep.mean() >= 0.5, f"only {keep.sum()} of {len(x)} rows unambiguous"
    assert not np.isnan(oracle[keep]).any()
    err = np.abs(ours - oracle)[keep]
    assert (err <= tol).all(), f"max error {err.max(axis=0)} > tolerance {tol}"


def test_fuzzylite_min_aggregation_is_empty_without_the_fold_fix():
    """fuzzylite folds aggregation from 0: its own Minimum aggregate is always empty (NaN)."""
    rb = wide_tri_system(aggregation="min")
    engine = fuzzylite_engine(rb, 1000)
    engine.output_variable("z").aggregation = fl.Minimum()
    x = _points(rb, 5, seed=3)
    for i, var in enumerate(rb.inputs):
        engine.input_variable(var.name).value = x[:, i]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        engine.process()
    assert np.isnan(engine.output_variable("z").value).all()
    assert np.isfinite(FastEngine(rb).evaluate_array(x)).all()
