"""Sensor model: photometry, noise, blur, downsampling, misalignment and roll."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzytune.errors import SimError
from fuzzytune.sim.camera import Intrinsics
from fuzzytune.sim.scenes import make_scene
from fuzzytune.sim.sensor import SensorModel


def test_ideal_sensor_is_identity_on_grey_levels():
    """The default sensor only rounds and clips."""
    img = np.array([[0.4, 10.6, 300.0, -5.0]], dtype=np.float32)
    out = SensorModel().photometric(img)
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, [[0, 11, 255, 0]])


def test_gain_offset_gamma_hand_values():
    """gain * 255 * (x/255)^gamma + offset."""
    s = SensorModel(gain=1.5, offset=-10.0, gamma=2.0, quantize=False)
    x = np.array([[0.0, 127.5, 255.0]], dtype=np.float32)
    np.testing.assert_allclose(s.photometric(x), [[0.0, 1.5 * 63.75 - 10.0, 255.0]], rtol=1e-6)


def test_noise_statistics_and_seeding():
    """Noise has the asked standard deviation and is reproducible from the seed."""
    s = SensorModel(noise_std=4.0, quantize=False)
    img = np.full((200, 200), 100.0, dtype=np.float32)
    a = s.photometric(img, np.random.default_rng(5))
    b = s.photometric(img, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert a.std() == pytest.approx(4.0, rel=0.03)
    assert a.mean() == pytest.approx(100.0, abs=0.1)
    with pytest.raises(SimError, match="rng"):
        s.photometric(img)


def test_downsample_is_area_mean():
    """Downsampling by k averages k x k blocks."""
    img = np.arange(16, dtype=np.float32).reshape(4, 4)
    out = SensorModel(downsample=2).optical(img)
    np.testing.assert_allclose(out, [[2.5, 4.5], [10.5, 12.5]])


def test_blur_preserves_mean_and_smooths():
    """Gaussian blur keeps the mean of a periodic pattern and reduces its variance."""
    img = np.tile(np.array([0.0, 255.0], dtype=np.float32), (64, 32))
    out = SensorModel(blur_sigma_px=1.0).optical(img)
    assert out.mean() == pytest.approx(img.mean(), rel=1e-3)
    assert out.std() < 0.2 * img.std()


def test_vertical_shift_moves_content_down():
    """vertical_shift_px = 2 moves the rendered image content 2 rows down."""
    base = make_scene("plane", distance_m=1.0, sensor={"quantize": False})
    moved = make_scene("plane", distance_m=1.0, sensor={"quantize": False, "vertical_shift_px": 2})
    a, _ = base.render(1.0, 1.0)
    b, _ = moved.render(1.0, 1.0)
    np.testing.assert_allclose(b[22:200, 20:300], a[20:198, 20:300], atol=1e-3)


def test_roll_rotates_about_the_principal_point():
    """The roll homography keeps the principal point fixed and rotates other points."""
    cam = Intrinsics(300.0, 150.0, 100.0, 300, 200)
    H = SensorModel(roll_deg=2.0).geometry_homography(cam)
    p = H @ np.array([150.0, 100.0, 1.0])
    np.testing.assert_allclose(p[:2] / p[2], [150.0, 100.0], atol=1e-12)
    q = H @ np.array([250.0, 100.0, 1.0])
    ang = np.degrees(np.arctan2(q[1] / q[2] - 100.0, q[0] / q[2] - 150.0))
    assert ang == pytest.approx(2.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(gain=0.0),
        dict(gamma=-1.0),
        dict(noise_std=-1.0),
        dict(downsample=1.5),
        dict(blur_sigma_px=float("nan")),
        dict(roll_deg=60.0),
    ],
)
def test_bad_options(kwargs):
    """Invalid sensor parameters raise SimError naming the field."""
    with pytest.raises(SimError, match=next(iter(kwargs))):
        SensorModel(**kwargs)


@pytest.mark.parametrize("field", ["gain", "noise_std", "offset", "downsample"])
def test_non_numeric_options(field):
    """A text value (e.g. from a hand-edited config) names the field instead of a TypeError."""
    with pytest.raises(SimError, match=f"SensorModel.{field} must be a number"):
        SensorModel(**{field: "2"})


def test_unknown_sensor_option_in_dict():
    """A dict with an unknown key names it and lists the known ones."""
    with pytest.raises(SimError, match="unknown sensor option.*nosie"):
        SensorModel.from_options({"nosie": 1.0})
