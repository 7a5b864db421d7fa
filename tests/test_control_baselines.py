"""The baselines behave as specified: ref. [5] hill climb, disparity search, oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fuzzytune.control.base import (
    BatchController,
    Controller,
    EpisodeContext,
    Observation,
    ObservationBatch,
)
from fuzzytune.control.disparity import DisparityController, target_angle_deg
from fuzzytune.control.hillclimb import HillClimbController
from fuzzytune.control.oracle import OracleController
from fuzzytune.errors import EngineError, FuzzytuneError, SpecError
from fuzzytune.evaluation.replay import ReplayConfig, SweepTable, replay


def _tent_table() -> SweepTable:
    th = np.arange(0.0, 10.0001, 0.25)
    return SweepTable.from_arrays(th, 1.0 - np.abs(th - 3.0) / 10.0, recording_id="tent")


def test_hillclimb_trajectory_by_hand():
    """Keep direction while ZNCC improves, else reverse and halve; stop below min step."""
    hc = HillClimbController(initial_step_deg=2.0, min_step_deg=0.3)
    r = replay(hc, [_tent_table()], [[0.5]], config=ReplayConfig(stop_count=2))
    path = r.theta_deg[0, : r.steps[0] + 1]
    # 0.5 -(z up)-> 2.5 -(up)-> 4.5 -(down: reverse, 1.0)-> 3.5 -(up)-> 2.5
    # -(equal: reverse, 0.5)-> 3.0 -(up)-> 3.5 -(down: 0.25 < 0.3, stop)-> 3.5 -> 3.5
    np.testing.assert_allclose(path, [0.5, 2.5, 4.5, 3.5, 2.5, 3.0, 3.5, 3.5, 3.5])
    assert r.stopped[0]


def test_hillclimb_scalar_equals_batch():
    """The scalar protocol gives the same steps as the batch form."""
    hc = HillClimbController(initial_step_deg=1.0, min_step_deg=0.1, initial_direction=1)
    assert isinstance(hc, Controller) and isinstance(hc, BatchController)
    hc.reset()
    zs = [0.5, 0.6, 0.55, 0.58, 0.58, 0.7]
    scalar = [hc.step(Observation(1.0, 1.0, zncc=z)) for z in zs]
    assert scalar == [1.0, 1.0, -0.5, -0.5, 0.25, 0.25]
    hc.reset_batch(EpisodeContext.empty(2))
    for z, want in zip(zs, scalar):
        b = ObservationBatch(
            theta_deg=np.ones(2),
            zncc=np.array([z, z]),
            zncc_raw=np.zeros(2),
            depth_m=np.ones(2),
            disparity_px=np.full(2, np.nan),
            textureless=np.zeros(2, bool),
            active=np.ones(2, bool),
        )
        np.testing.assert_allclose(hc.step_batch(b), [want, want])


def test_hillclimb_rejects_bad_parameters():
    """Non-positive steps or a bad direction are a SpecError naming the parameter."""
    with pytest.raises(SpecError, match="initial_step_deg"):
        HillClimbController(initial_step_deg=0)
    with pytest.raises(SpecError, match="initial_direction"):
        HillClimbController(initial_direction=0)
    # NaN, strings and negative focal lengths are one line naming the controller and option
    cases = [
        (lambda: HillClimbController(initial_step_deg=float("nan")), "initial_step_deg"),
        (lambda: HillClimbController(min_step_deg="0.1"), "min_step_deg"),
        (lambda: DisparityController(gain=float("nan")), "gain"),
        (lambda: DisparityController(f_px=-3.0), "f_px must be > 0"),
        (lambda: OracleController(target_deg="two"), "target_deg"),
    ]
    for make, what in cases:
        with pytest.raises(SpecError, match=what) as err:
            make()
        assert str(err.value).split(":")[0].endswith("options")
        assert len(str(err.value).splitlines()) == 1


def test_oracle_jumps_to_sweep_best():
    """The oracle lands on the sweep's best angle in one move and then stands still."""
    t = _tent_table()
    r = replay(OracleController(), [t], [[0.25, 9.0]])
    np.testing.assert_allclose(r.final_deg(), [3.0, 3.0])
    np.testing.assert_allclose(r.theta_deg[:, 1], [3.0, 3.0])
    assert (r.steps == 3).all()  # one jump, then stop_count=2 still moves


def test_oracle_without_target_is_an_error():
    """Outside a sweep, an oracle without target_deg refuses to guess."""
    o = OracleController()
    o.reset()
    with pytest.raises(FuzzytuneError, match="target"):
        o.step(Observation(1.0, 1.0, zncc=0.5))
    fixed = OracleController(target_deg=2.0)
    fixed.reset()
    assert fixed.step(Observation(3.5, 3.5, zncc=0.5)) == pytest.approx(1.5)


def test_disparity_geometry_by_hand():
    """atan(d / 2f) per camera; the exact geometry agrees to first order and at theta = 0."""
    f = 500.0
    d = 2 * f * math.tan(math.radians(1.5))  # symmetric target 1.5 deg further in
    assert target_angle_deg(2.0, d, f) == pytest.approx(3.5)
    # exact: tan(t*) = (tan(2) + tan(2 + atan(d/f))) / 2
    want = math.degrees(
        math.atan(0.5 * (math.tan(math.radians(2)) + math.tan(math.radians(2) + math.atan(d / f))))
    )
    assert target_angle_deg(2.0, d, f, geometry="exact") == pytest.approx(want)
    assert abs(want - 3.5) < 0.05
    with pytest.raises(SpecError, match="known: symmetric, exact"):
        target_angle_deg(2.0, d, f, geometry="wrong")


def test_disparity_controller_sign_and_deadband():
    """Positive disparity verges (minus step); below the deadband it stands still."""
    c = DisparityController(f_px=400.0, deadband_px=0.5)
    c.reset()
    step = c.step(Observation(1.0, 1.0, zncc=0.6, disparity_px=20.0))
    assert step == pytest.approx(-math.degrees(math.atan(20.0 / 800.0)))
    assert c.step(Observation(1.0, 1.0, zncc=0.9, disparity_px=0.3)) == 0.0
    with pytest.raises(EngineError, match="disparity"):
        c.step(Observation(1.0, 1.0, zncc=0.9))


def test_disparity_controller_converges_in_one_move_on_a_sweep():
    """With the disparity of an on-axis target, one move reaches it (the upper bound)."""
    f = 500.0
    th = np.arange(0.0, 8.0001, 0.05)
    gt = 4.0
    t = SweepTable.from_arrays(
        th,
        np.exp(-((th - gt) ** 2)),
        recording_id="d",
        f_px=f,
        disparity_px=2 * f * np.tan(np.radians(gt - th)),
    )
    r = replay(DisparityController(), [t], [[0.3, 7.7]])
    np.testing.assert_allclose(r.theta_deg[:, 1], [gt, gt], atol=1e-9)


def test_disparity_controller_measures_from_images():
    """Given the left window and a right strip, the controller runs the 1-D ZNCC search."""
    rng = np.random.default_rng(0)
    strip = rng.uniform(0, 255, size=(32, 101)).astype(np.float32)
    window = strip[:, 30:62].copy()  # centre at x = 45.5; zero disparity at x = 50
    c = DisparityController(f_px=300.0)
    c.reset()
    obs = Observation(2.0, 2.0, zncc=0.5, left_window=window, right_strip=strip)
    assert c.step(obs) == pytest.approx(-math.degrees(math.atan(4.5 / 600.0)), abs=1e-3)
