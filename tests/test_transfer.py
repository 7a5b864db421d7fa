"""The transfer design (rulebases/vergence-transfer.toml): exact where trusted, bounded where
doubtful, unchanged on every head; a fast replay on the held-out heads of the bundled dataset.

The long tuning on the train heads is in benchmarks/bench_tune.py, not here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fuzzytune.engines.fast import FastEngine
from fuzzytune.evaluation.replay import ReplayConfig
from fuzzytune.evaluation.sweep import sweep
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.recordings.catalog import open_dataset

ROOT = Path(__file__).resolve().parents[1]
RULEFILE = ROOT / "rulebases" / "vergence-transfer.toml"
CAP_DEG = 2.0  # the untuned bound of a doubtful step (PS.b in the rule file)


def _ramp_up(x, lo, hi):
    return np.clip((np.asarray(x, dtype=float) - lo) / (hi - lo), 0.0, 1.0)


def _expected_step(d, conf, jump):
    """The rule file's closed form, derived by hand (its header): an independent reference.

    ``t = trusted(conf) * steady(jump)``; ``step = t (-d) + (1 - t) (-clip(d, +-CAP))``, with
    ``d`` clipped to the input range [-20, 20] first.
    """
    d = np.clip(d, -20.0, 20.0)
    trusted = _ramp_up(conf, 0.15, 0.45)
    steady = 1.0 - _ramp_up(jump, 0.3, 1.0)
    t = trusted * steady
    return t * -d + (1.0 - t) * -np.clip(d, -CAP_DEG, CAP_DEG)


def test_step_is_the_trust_blend_of_exact_and_bounded_corrections():
    """Random inputs over (and beyond) the ranges: the engine equals the closed form."""
    rb = load_rulebase(RULEFILE)
    eng = FastEngine(rb)
    rng = np.random.default_rng(10)
    n = 4000
    d = rng.uniform(-22.0, 22.0, n)
    d[:200] = rng.uniform(-1.0, 1.0, 200)  # around the kinks at +-CAP and 0
    conf = rng.uniform(0.0, 1.0, n)
    conf[200:400] = rng.choice([0.0, 0.15, 0.3, 0.45, 1.0], 200)  # the ramp ends
    jump = rng.uniform(0.0, 3.0, n)
    out = eng.evaluate({"disparity_deg": d, "match_confidence": conf, "target_jump_deg": jump})
    # the sum/centroid of narrow equal-width triangles is computed in closed form by the
    # engine ("additive" mode): equal to the hand formula to float rounding (1e-9 deg)
    assert eng.modes["step"] == "additive"
    np.testing.assert_allclose(out["step"], _expected_step(d, conf, jump), atol=1e-9)


@pytest.mark.parametrize(
    ("d", "conf", "jump", "step"),
    [
        (3.0, 1.0, 0.0, -3.0),  # trusted, steady: the full correction
        (-7.0, 1.0, 0.0, 7.0),  # diverge just as exactly
        (3.0, 0.0, 0.0, -2.0),  # doubtful: at most CAP, measured direction
        (-9.0, 0.0, 0.0, 2.0),
        (3.0, 1.0, 5.0, -2.0),  # trusted but the target jumped: bounded too
        (3.0, 0.3, 0.0, -2.5),  # half trusted: half way between -3 and -2
        (1.2, 0.0, 5.0, -1.2),  # within CAP both agree
        (0.0, 0.0, 0.0, 0.0),  # nothing measured (deadband, textureless): hold
        (0.0, 1.0, 0.0, 0.0),  # fixated: hold
    ],
)
def test_hand_computed_cases(d, conf, jump, step):
    rb = load_rulebase(RULEFILE)
    got = FastEngine(rb).evaluate(
        {"disparity_deg": d, "match_confidence": conf, "target_jump_deg": jump}
    )["step"]
    assert got == pytest.approx(step, abs=1e-9)


@pytest.fixture(scope="module")
def held_out_sweep():
    """The untuned design and the baselines on every held-out (test) head, linear lookup."""
    ds = open_dataset()
    assert ds.heads("test"), "the bundled dataset has no held-out heads"
    paths = [ds[n].path for n in ds.names("test", kind="sweep")]
    df = sweep(
        RULEFILE,
        paths,
        aggregations="sum",
        defuzzifications="centroid",
        baselines=["disparity"],
        starts=10,
        seed=3,
        progress=False,
        config=ReplayConfig(lookup="linear"),
    )
    head = {n: ds[n].head for n in ds.names()}
    return df.assign(head=df["recording"].map(head))


def test_untuned_design_transfers_to_held_out_heads(held_out_sweep):
    """Issue 10's target on heads the design was never tuned on.

    Thresholds (the issue's, for 10 starts per sweep): >= 98 % of the episodes within 1 px,
    median <= 2 and p95 <= 4 images to get there, and per head a success rate not below the
    disparity-search baseline's on the same starts.
    """
    df = held_out_sweep
    fuzzy = df[df["controller"] == "fuzzy"]
    assert len(fuzzy) >= 100
    assert fuzzy["success"].mean() >= 0.98
    iters = fuzzy.loc[fuzzy["success"] > 0, "iters_1px"]
    assert iters.median() <= 2 and iters.quantile(0.95) <= 4
    rate = df.groupby(["head", "controller"])["success"].mean().unstack()
    assert len(rate) >= 3
    assert (rate["fuzzy"] >= rate["disparity"]).all(), rate


def test_stays_at_zero_facing_infinity():
    """theta = 0, a scene at infinity, every held-out head: the head never moves off 0."""
    from fuzzytune.control.fuzzy import FuzzyController
    from fuzzytune.evaluation.replay import replay
    from fuzzytune.evaluation.sweep import load_tables

    ds = open_dataset()
    names = [n for n in ds.names("test", kind="sweep") if ds[n].experiment == "infinity"]
    assert names
    tables = load_tables([ds[n].path for n in names], with_disparity=True)
    starts = [np.zeros(1) for _ in tables]
    res = replay(
        FuzzyController(load_rulebase(RULEFILE)),
        tables,
        starts,
        config=ReplayConfig(lookup="linear"),
    )
    theta = np.asarray(res.theta_deg)
    theta = theta[np.isfinite(theta)]  # trajectories are NaN-padded after the stop
    assert theta.size >= 2 * len(tables)
    assert np.all(np.abs(theta) < 1e-12), theta
