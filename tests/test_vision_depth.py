"""Depth from the encoders (eqs. 2-3) and angle/disparity helpers against hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fuzzytune.errors import VisionError
from fuzzytune.sim.camera import Intrinsics, project_points
from fuzzytune.vision.depth import (
    angle_for_depth_deg,
    delta_theta_from_disparity_deg,
    depth_from_angle_m,
    px_per_deg,
    residual_disparity_px,
    vergence_angle_deg,
)


def test_hand_values():
    """Z = b / (2 tan theta): 45 deg with b = 2 m gives 1 m; b = 0.12, atan(0.06) gives 1 m."""
    assert depth_from_angle_m(45.0, 2.0) == pytest.approx(1.0)
    assert depth_from_angle_m(math.degrees(math.atan(0.06)), 0.12) == pytest.approx(1.0)
    assert depth_from_angle_m(math.degrees(math.atan(0.0375 / 0.7)), 0.075) == pytest.approx(0.7)
    assert angle_for_depth_deg(1.0, 0.12) == pytest.approx(3.4336303624505224)
    assert vergence_angle_deg(3.0) == 6.0


def test_zero_and_negative_saturate_to_inf():
    """theta = 0 gives inf; negative gives inf by default or raises when asked."""
    assert depth_from_angle_m(0.0, 0.1) == math.inf
    assert depth_from_angle_m(-0.01, 0.1) == math.inf
    with pytest.raises(VisionError, match="diverge"):
        depth_from_angle_m(-0.01, 0.1, negative="error")
    assert angle_for_depth_deg(math.inf, 0.1) == 0.0


def test_arrays_and_round_trip():
    """Vectorised inputs round-trip depth -> angle -> depth."""
    z = np.array([0.3, 0.5, 1.0, 2.5, 4.0, 100.0])
    t = angle_for_depth_deg(z, 0.193)
    assert isinstance(t, np.ndarray) and t.shape == z.shape
    np.testing.assert_allclose(depth_from_angle_m(t, 0.193), z, rtol=1e-12)


@pytest.mark.parametrize(
    ("call", "msg"),
    [
        (lambda: depth_from_angle_m(1.0, 0.0), "baseline_m"),
        (lambda: depth_from_angle_m(float("nan"), 0.1), "finite"),
        (lambda: depth_from_angle_m(90.0, 0.1), "< 90"),
        (lambda: angle_for_depth_deg(0.0, 0.1), "> 0"),
        (lambda: residual_disparity_px(1.0, -5.0), "f_px"),
        (lambda: depth_from_angle_m("steep", 0.1), "theta_deg must be a number"),
        (lambda: depth_from_angle_m(1.0, "wide"), "baseline_m must be a number"),
        (lambda: angle_for_depth_deg("far", 0.1), "depth_m must be a number"),
        (lambda: residual_disparity_px(1.0, "f"), "f_px must be a number"),
    ],
)
def test_bad_input(call, msg):
    """Invalid values raise VisionError with a clear message."""
    with pytest.raises(VisionError, match=msg):
        call()


@pytest.mark.parametrize(("theta", "target"), [(0.0, 3.0), (2.0, 3.5), (5.0, 4.0), (1.0, 1.0)])
def test_residual_disparity_equals_exact_projection(theta, target):
    """2 f tan(delta) is the disparity of a cyclopean-axis target seen by verged cameras."""
    b, f = 0.12, 320.0
    cam = Intrinsics(f, 160.3, 119.7, 320, 240)
    Z = b / (2.0 * math.tan(math.radians(target)))
    P = np.array([[0.0, 0.1, Z]])
    pl, _ = project_points(cam, P, theta, "left", b)
    pr, _ = project_points(cam, P, theta, "right", b)
    d = (pl[0, 0] - cam.cx_px) - (pr[0, 0] - cam.cx_px)
    assert residual_disparity_px(target - theta, f) == pytest.approx(d, abs=1e-9)
    assert delta_theta_from_disparity_deg(d, f) == pytest.approx(target - theta, abs=1e-9)


def test_px_per_deg():
    """Near the centre one degree of each camera is 2 f pi / 180 px of disparity."""
    assert px_per_deg(320.0) == pytest.approx(2 * 320 * math.pi / 180)
    assert residual_disparity_px(0.01, 320.0) == pytest.approx(0.01 * px_per_deg(320.0), rel=1e-4)
