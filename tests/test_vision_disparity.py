"""1-D ZNCC disparity search: known shifts, sub-pixel accuracy, sign, flags."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzytune.errors import VisionError
from fuzzytune.sim.scenes import MOTORCYCLE, make_scene
from fuzzytune.vision.disparity import central_disparity, search


def _texture(h: int, w: int, seed: int = 0, sigma: float = 1.5) -> np.ndarray:
    """Smooth random texture (band-limited, so sub-pixel shifts are well defined)."""
    rng = np.random.default_rng(seed)
    t = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), sigma)
    t = (t - t.min()) / np.ptp(t) * 200 + 20
    return t.astype(np.float32)


def _shift(img: np.ndarray, dx: float) -> np.ndarray:
    """Content moved right by dx px (exact linear resampling of a smooth image)."""
    M = np.array([[1.0, 0.0, dx], [0.0, 1.0, 0.0]])
    return cv2.warpAffine(
        img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT
    )


@pytest.mark.parametrize("true_d", [0.0, 7.0, -12.0, 3.3, -5.75, 20.4, 0.5])
def test_finds_known_shift_subpixel(true_d):
    """A window whose content sits d px left in the right strip gives disparity d (+-0.15 px)."""
    img = _texture(40, 300)
    w, D = 31, 32
    cx = 150.0  # left principal point (and right, here)
    right = _shift(img, -true_d)  # right image content shifted left by d: positive disparity
    tpl = img[5 : 5 + w, int(cx) - w // 2 : int(cx) + w // 2 + 1]
    strip = right[5 : 5 + w, int(cx) - w // 2 - D : int(cx) + w // 2 + 1 + D]
    res = search(tpl, strip)
    assert not (res.textureless or res.ambiguous or res.at_limit)
    assert res.disparity_px == pytest.approx(true_d, abs=0.15)
    assert res.score > 0.95
    assert res.scores.shape == (2 * D + 1,)
    assert np.all(np.diff(res.disparities_px) > 0)


def test_positive_disparity_means_nearer_than_fixation():
    """With the head parallel a plane at 1 m has disparity +f b / Z (must verge)."""
    rig = make_scene("plane", distance_m=1.0)
    left, right = rig.render(0.0, 0.0)
    c = rig.camera_left
    res = central_disparity(
        left,
        right,
        cx_left_px=c.cx_px,
        cy_left_px=c.cy_px,
        cx_right_px=rig.camera_right.cx_px,
        window_px=32,
        max_disparity_px=60,
    )
    assert res.disparity_px == pytest.approx(c.f_px * rig.baseline_m / 1.0, abs=0.3)
    # verged beyond the plane (fixation nearer): negative disparity, diverge
    t_over = 5.0
    left, right = rig.render(t_over, t_over)
    res2 = central_disparity(
        left,
        right,
        cx_left_px=c.cx_px,
        cy_left_px=c.cy_px,
        cx_right_px=c.cx_px,
        window_px=32,
        max_disparity_px=60,
    )
    expected = 2 * c.f_px * math.tan(math.radians(rig.ground_truth_deg[0] - t_over))
    assert res2.disparity_px < 0
    assert res2.disparity_px == pytest.approx(expected, abs=0.5)


def test_motorcycle_central_disparity_matches_true_map():
    """On the unrotated Middlebury pair the search agrees with the true map (D + doffs)."""
    from skimage import data

    _, _, disp = data.stereo_motorcycle()
    rig = make_scene("motorcycle")
    left, right = rig.render(0.0, 0.0)
    m = MOTORCYCLE
    res = central_disparity(
        left,
        right,
        cx_left_px=m["cx_left_px"],
        cy_left_px=m["cy_px"],
        cx_right_px=m["cx_right_px"],
        window_px=15,
        max_disparity_px=120,
        min_disparity_px=0,
    )
    y, x = int(round(m["cy_px"])), int(round(m["cx_left_px"]))
    patch = disp[y - 7 : y + 8, x - 7 : x + 8]
    true_pp = float(np.median(patch[np.isfinite(patch)])) + m["doffs_px"]
    assert res.disparity_px == pytest.approx(true_pp, abs=1.0)


def test_textureless_window_is_flagged_not_nan():
    """A flat left window gives the flag and disparity 0, never NaN."""
    res = search(np.full((9, 9), 50.0), _texture(9, 60))
    assert res.textureless and res.disparity_px == 0.0 and not math.isnan(res.score)


def test_flat_strip_is_flagged():
    """A flat strip gives no match (flagged textureless), not NaN."""
    res = search(_texture(9, 9), np.full((9, 60), 80.0))
    assert res.textureless and not math.isnan(res.disparity_px)


def test_periodic_texture_is_ambiguous():
    """A stripe pattern with period 8 px matches at several shifts: ambiguous."""
    x = np.arange(120)
    row = 100 + 80 * np.sin(2 * np.pi * x / 8.0)
    img = np.tile(row, (11, 1)).astype(np.float32)
    res = search(img[:, 50:61], img)
    assert res.ambiguous
    assert res.second_score > 0.9


def test_match_beyond_range_is_at_limit():
    """A true shift beyond the searched range ends at the limit and says so."""
    img = _texture(21, 300, seed=4, sigma=12.0)  # correlation length >> the 5 px overshoot
    right = _shift(img, -15.0)
    tpl = img[:, 140:161]
    strip = right[:, 140 - 10 : 161 + 10]
    res = search(tpl, strip)
    assert res.at_limit


def test_range_restriction_and_errors():
    """min/max disparity restrict the shifts; impossible ranges and bad shapes raise."""
    img = _texture(15, 100)
    tpl = img[:, 40:55]
    res = search(tpl, img[:, 20:75], min_disparity_px=-5, max_disparity_px=5)
    assert res.disparities_px.min() >= -5 and res.disparities_px.max() <= 5
    with pytest.raises(VisionError, match="no shift"):
        search(tpl, img[:, 20:75], min_disparity_px=50)
    with pytest.raises(VisionError, match="height"):
        search(tpl, img[:10, 20:75])
    with pytest.raises(VisionError, match="NaN"):
        search(np.full((3, 3), np.nan), img[:3])


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"max_disparity_px": "64"}, "max_disparity_px must be a finite number, got '64'"),
        ({"max_disparity_px": -5}, r"max_disparity_px must be >= 0 \(the search is"),
        ({"min_disparity_px": 5, "max_disparity_px": -5}, "min_disparity_px 5 > max"),
        ({"cx_right_px": None}, "cx_right_px must be a finite number, got None"),
        ({"cy_right_px": float("nan")}, "cy_right_px must be a finite number"),
    ],
)
def test_central_disparity_bad_arguments_are_one_line(kwargs, msg):
    """Wrong types or impossible ranges raise VisionError naming the argument."""
    img = _texture(60, 100)
    args = {"cx_left_px": 50.0, "cy_left_px": 30.0, "cx_right_px": 50.0, **kwargs}
    with pytest.raises(VisionError, match=msg):
        central_disparity(img, img, window_px=16, **args)


def test_search_bad_arguments_are_one_line():
    """Non-numeric search bounds raise VisionError, not ValueError."""
    img = _texture(15, 100)
    for key in ("zero_disparity_x_px", "min_disparity_px", "max_disparity_px"):
        with pytest.raises(VisionError, match=f"{key} must be a finite number"):
            search(img[:, 40:55], img, **{key: "x"})


@settings(max_examples=40, deadline=None)
@given(st.floats(-25.0, 25.0), st.integers(0, 1000), st.integers(9, 33))
def test_property_recovers_any_shift(true_d, seed, w):
    """For random textures, shifts and window sizes the search recovers d within 0.2 px."""
    img = _texture(w + 4, 200, seed=seed)
    right = _shift(img, -true_d)
    D = 30
    x0 = 100 - w // 2
    tpl = img[2 : 2 + w, x0 : x0 + w]
    strip = right[2 : 2 + w, x0 - D : x0 + w + D]
    res = search(tpl, strip)
    assert res.disparity_px == pytest.approx(true_d, abs=0.2)
