"""Servo model: limits, return-to-start, encoders, lag and the simulated clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fuzzytune.errors import SimError
from fuzzytune.sim.servo import Servo, ServoConfig


def test_sign_convention_minus_verges():
    """theta_next = theta - step: a negative step verges."""
    s = Servo(theta_deg=2.0)
    r = s.step(-1.5)
    assert (r.theta_left_deg, r.theta_right_deg) == (3.5, 3.5)
    assert r.applied_step_deg == -1.5 and not r.clipped
    r = s.step(1.0)
    assert r.theta_left_deg == 2.5


def test_may_not_diverge_past_zero_and_step_limit():
    """Diverging past 0 is clipped; a step larger than the limit is clipped."""
    s = Servo(theta_deg=1.0, max_step_deg=2.0, theta_max_deg=10.0)
    r = s.step(5.0)
    assert r.clipped and r.theta_left_deg == 0.0 and r.applied_step_deg == 1.0
    r = s.step(-7.0)
    assert r.clipped and r.applied_step_deg == -2.0 and r.theta_left_deg == 2.0
    r = s.step(-50.0)
    r = s.step(-50.0)
    r = s.step(-50.0)
    r = s.step(-50.0)
    r = s.step(-50.0)
    assert r.theta_left_deg == 10.0 and r.clipped


def test_return_to_initial_position():
    """With on_limit='return' a limit violation sends the head back to its reset angle."""
    s = Servo(theta_deg=3.0, on_limit="return")
    s.step(-2.0)
    r = s.step(10.0)
    assert r.returned and r.clipped and r.theta_left_deg == 3.0


def test_encoder_quantisation_and_noise():
    """Encoders quantise to the resolution; noise has the asked spread and is seeded."""
    s = Servo(theta_deg=1.234, encoder_resolution_deg=0.01)
    assert s.read_encoders() == (pytest.approx(1.23), pytest.approx(1.23))
    a = Servo(theta_deg=5.0, encoder_noise_deg=0.05, rng=3)
    b = Servo(theta_deg=5.0, encoder_noise_deg=0.05, rng=3)
    ra = np.array([a.read_encoders() for _ in range(2000)])
    rb = np.array([b.read_encoders() for _ in range(2000)])
    np.testing.assert_array_equal(ra, rb)
    assert ra.std() == pytest.approx(0.05, rel=0.06)
    assert a.true_deg == (5.0, 5.0)


def test_clock_advances_by_frame_and_move_time():
    """dt = |move| / speed + settle + frame period; no move -> frame period only."""
    s = Servo(theta_deg=0.0, speed_deg_per_s=10.0, settle_s=0.02, frame_period_s=0.04)
    r = s.step(-2.0)
    assert r.move_time_s == pytest.approx(0.2 + 0.02)
    assert r.time_s == pytest.approx(0.26)
    r = s.step(0.0)
    assert r.move_time_s == 0.0 and r.time_s == pytest.approx(0.30)


def test_first_order_lag():
    """With a lag the true angle covers 1 - exp(-dt/tau) of the way to the target."""
    s = Servo(theta_deg=0.0, lag_tau_s=0.1, speed_deg_per_s=math.inf, frame_period_s=0.05)
    s.step(-4.0)
    assert s.true_deg[0] == pytest.approx(4.0 * (1 - math.exp(-0.5)))
    assert s.target_deg == (4.0, 4.0)


def test_bad_config_and_input():
    """Invalid parameters, unknown options and NaN steps raise SimError."""
    with pytest.raises(SimError, match="theta_min_deg"):
        ServoConfig(theta_min_deg=5.0, theta_max_deg=1.0)
    with pytest.raises(SimError, match="unknown servo option"):
        Servo(max_stp_deg=1.0)
    with pytest.raises(SimError, match="finite"):
        Servo().step(float("nan"))
    with pytest.raises(SimError, match="outside"):
        Servo(theta_deg=-1.0)
    with pytest.raises(SimError, match="step_deg must be a number"):
        Servo().step("verge")
    with pytest.raises(SimError, match="Servo.reset: .* must be numbers"):
        Servo().reset("home")
    with pytest.raises(SimError, match="ServoConfig.theta_max_deg must be a number"):
        ServoConfig(theta_max_deg="20")
