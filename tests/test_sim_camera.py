"""Camera model: rotation homographies equal the exact re-projection of 3-D points."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzytune.errors import SimError
from fuzzytune.sim.camera import (
    Intrinsics,
    camera_rotation,
    project_points,
    rotation_homography,
)

CAM = Intrinsics(f_px=451.0, cx_px=299.04, cy_px=255.17, width_px=640, height_px=480)


def _apply(H: np.ndarray, px: np.ndarray) -> np.ndarray:
    q = H @ np.vstack([px.T, np.ones(len(px))])
    return (q[:2] / q[2]).T


@settings(max_examples=60, deadline=None)
@given(st.floats(-20, 20), st.sampled_from(["left", "right"]), st.integers(0, 10_000))
def test_homography_equals_reprojection(theta, side, seed):
    """H maps the rest image of any 3-D point to its image in the turned camera, any depth."""
    rng = np.random.default_rng(seed)
    P = np.column_stack([rng.uniform(-2, 2, 50), rng.uniform(-1, 1, 50), rng.uniform(0.3, 50, 50)])
    rest, ok0 = project_points(CAM, P, 0.0, side)
    turned, ok1 = project_points(CAM, P, theta, side)
    keep = ok0 & ok1
    H = rotation_homography(CAM, theta, side)
    np.testing.assert_allclose(_apply(H, rest[keep]), turned[keep], atol=1e-6)


def test_positive_theta_turns_inward():
    """Left camera turns right, right camera turns left: a point ahead moves outward in x."""
    ahead = np.array([[0.0, 0.0, 2.0]])
    pl, _ = project_points(CAM, ahead, 3.0, "left")
    pr, _ = project_points(CAM, ahead, 3.0, "right")
    shift = CAM.f_px * math.tan(math.radians(3.0))
    assert pl[0, 0] == pytest.approx(CAM.cx_px - shift)
    assert pr[0, 0] == pytest.approx(CAM.cx_px + shift)
    # the left optical axis points toward +X
    assert camera_rotation(3.0, "left")[:, 2][0] > 0
    assert camera_rotation(3.0, "right")[:, 2][0] < 0


def test_verged_axes_meet_on_the_cyclopean_axis():
    """At theta = atan(b / 2Z) a point on the cyclopean axis sits on both principal points."""
    b, Z = 0.12, 0.8
    theta = math.degrees(math.atan(b / (2 * Z)))
    P = np.array([[0.0, 0.0, Z]])
    for side in ("left", "right"):
        px, ok = project_points(CAM, P, theta, side, baseline_m=b)
        assert ok[0]
        np.testing.assert_allclose(px[0], [CAM.cx_px, CAM.cy_px], atol=1e-9)


def test_downsampled_intrinsics_follow_area_averaging():
    """A point at native x lands at (x + 0.5) / k - 0.5 after k-fold downsampling."""
    d = CAM.downsampled(2)
    assert d.f_px == CAM.f_px / 2 and d.width_px == 320 and d.height_px == 240
    assert d.cx_px == pytest.approx((CAM.cx_px + 0.5) / 2 - 0.5)
    np.testing.assert_allclose(CAM.K @ CAM.K_inv, np.eye(3), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [dict(f_px=0.0), dict(f_px=float("nan")), dict(width_px=0), dict(cx_px=float("inf"))],
)
def test_bad_intrinsics(kwargs):
    """Invalid intrinsics raise SimError."""
    base = dict(f_px=300.0, cx_px=10.0, cy_px=10.0, width_px=20, height_px=20)
    base.update(kwargs)
    with pytest.raises(SimError):
        Intrinsics(**base)


def test_bad_side():
    """Only 'left' and 'right' are sides."""
    with pytest.raises(SimError, match="left"):
        camera_rotation(1.0, "centre")  # type: ignore[arg-type]
