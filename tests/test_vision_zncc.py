"""ZNCC fusion index: properties, independent references, textureless handling, windows."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from skimage.feature import match_template

from fuzzytune.errors import VisionError
from fuzzytune.vision.zncc import (
    TEXTURELESS_RTOL,
    central_window,
    window_origin,
    zncc,
    zncc_batch,
    zncc_index,
)

shapes = st.tuples(st.integers(2, 12), st.integers(2, 12))
values = st.floats(-1000, 1000, allow_nan=False, width=64)


@st.composite
def window_pairs(draw):
    shape = draw(shapes)
    a = draw(arrays(np.float64, shape, elements=values))
    b = draw(arrays(np.float64, shape, elements=values))
    return a, b


def _textured(a: np.ndarray) -> bool:
    return float(a.std()) > 1e-3 * max(1.0, float(np.abs(a).max()))


@settings(max_examples=150, deadline=None)
@given(window_pairs())
def test_range_symmetry_and_mapping(pair):
    """r lies in [-1, 1], is symmetric in a and b, and index = (1 + r) / 2, never NaN."""
    a, b = pair
    res = zncc(a, b)
    assert -1.0 <= res.r <= 1.0
    assert 0.0 <= res.index <= 1.0
    assert res.index == pytest.approx((1.0 + res.r) / 2.0)
    assert not np.isnan(res.r)
    other = zncc(b, a)
    assert other.r == pytest.approx(res.r, abs=1e-12)
    assert other.textureless == res.textureless


@settings(max_examples=150, deadline=None)
@given(
    window_pairs(),
    st.floats(0.01, 100.0),
    st.floats(-500.0, 500.0),
    st.floats(0.01, 100.0),
    st.floats(-500.0, 500.0),
)
def test_invariant_to_gain_and_offset(pair, g1, o1, g2, o2):
    """Positive gain and any offset on either window leave r unchanged."""
    a, b = pair
    if not (_textured(a) and _textured(b)):
        return
    base = zncc(a, b)
    ma, mb = g1 * a + o1, g2 * b + o2
    # Contrast within 100x of the documented textureless threshold (std <= TEXTURELESS_RTOL x
    # the largest value, e.g. gain 1/64 on a 0..1 window under an offset of 106) is where the
    # flag rightly fires and r is round-off: the invariance is claimed above that.
    if not all(w.std() > 100 * TEXTURELESS_RTOL * np.abs(w).max() for w in (ma, mb)):
        return
    moved = zncc(ma, mb)
    assert not moved.textureless
    assert moved.r == pytest.approx(base.r, abs=1e-7)


@settings(max_examples=100, deadline=None)
@given(window_pairs())
def test_matches_numpy_corrcoef_and_skimage(pair):
    """r equals numpy's Pearson coefficient and skimage's match_template on equal windows."""
    a, b = pair
    if not (_textured(a) and _textured(b)):
        return
    r = zncc(a, b).r
    assert r == pytest.approx(np.corrcoef(a.ravel(), b.ravel())[0, 1], abs=1e-9)
    ref = match_template(a, b)[0, 0]
    assert r == pytest.approx(ref, abs=1e-6)


def test_matches_cv2_on_uint8_and_float32_inputs():
    """uint8 and float32 inputs give cv2's TM_CCOEFF_NORMED value (float64 accumulation)."""
    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (64, 64), dtype=np.uint8)
    b = np.clip(a.astype(int) + rng.integers(-40, 40, (64, 64)), 0, 255).astype(np.uint8)
    ref = float(cv2.matchTemplate(a, b, cv2.TM_CCOEFF_NORMED)[0, 0])
    assert zncc(a, b).r == pytest.approx(ref, abs=1e-5)
    assert zncc(a.astype(np.float32), b.astype(np.float32)).r == pytest.approx(ref, abs=1e-5)


def test_hand_computed_cases():
    """Identical -> 1, inverted -> 0 (index), hand-computed 2x2 case."""
    a = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert zncc(a, a) == (1.0, 1.0, False)
    inv = zncc(a, -a)
    assert inv.r == -1.0 and inv.index == 0.0
    # da = [-1.5,-.5,.5,1.5], db = [-1,1,-1,1]: sum = 1.5-.5-.5+1.5... = 2 ; |da|=sqrt(5), |db|=2
    b = np.array([[0.0, 2.0], [0.0, 2.0]])
    assert zncc(a, b).r == pytest.approx(1.0 / np.sqrt(5.0))


@pytest.mark.parametrize("level", [0.0, 7.0, 255.0, -3.5, 1e6])
def test_textureless_gives_half_and_flag(level):
    """A constant window gives r = 0, index 0.5 and the flag, for any level (never NaN)."""
    flat = np.full((16, 16), level, dtype=np.float32)
    tex = np.random.default_rng(0).normal(size=(16, 16))
    for a, b in ((flat, tex), (tex, flat), (flat, flat)):
        res = zncc(a, b)
        assert res == (0.5, 0.0, True)


def test_rounding_noise_of_a_constant_window_is_textureless():
    """A constant window whose mean is not exactly representable still counts as textureless."""
    a = np.full((64, 64), 0.1) + np.zeros((64, 64))
    b = np.random.default_rng(0).normal(size=(64, 64))
    assert zncc(a, b).textureless


def test_batch_equals_single():
    """zncc_batch gives, pair by pair, what zncc gives, including textureless pairs."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 8, 9))
    b = a + rng.normal(scale=0.5, size=a.shape)
    a[2] = 4.0
    out = zncc_batch(a, b)
    for i in range(5):
        single = zncc(a[i], b[i])
        assert out.r[i] == pytest.approx(single.r, abs=1e-12)
        assert out.index[i] == pytest.approx(single.index, abs=1e-12)
        assert bool(out.textureless[i]) == single.textureless
    assert out.textureless[2]


def test_zncc_index_mapping():
    """The mapping is (1 + r) / 2 for scalars and arrays."""
    assert zncc_index(0.0) == 0.5
    np.testing.assert_allclose(zncc_index(np.array([-1.0, 1.0])), [0.0, 1.0])


@pytest.mark.parametrize(
    ("a", "b", "msg"),
    [
        (np.zeros((4, 4)), np.zeros((4, 5)), "shapes differ"),
        (np.zeros(4), np.zeros(4), "2-D"),
        (np.array([[np.nan, 1.0], [1.0, 2.0]]), np.ones((2, 2)), "NaN"),
        (np.zeros((0, 3)), np.zeros((0, 3)), "empty"),
    ],
)
def test_bad_input_raises_one_line(a, b, msg):
    """Bad windows raise VisionError naming the problem."""
    with pytest.raises(VisionError, match=msg):
        zncc(a, b)


@pytest.mark.parametrize("centre", [("159.5x", 119.5), (None, 119.5)])
def test_non_numeric_window_centre_raises_one_line(centre):
    """A principal point that is not a number is a VisionError, not a TypeError."""
    with pytest.raises(VisionError, match="window centre must be two numbers"):
        central_window(np.zeros((240, 320)), *centre, 32)


def test_central_window_centred_on_principal_point():
    """The window centre is within half a pixel of a sub-pixel principal point."""
    img = np.arange(100 * 120).reshape(100, 120)
    for cx, cy, size in ((59.5, 49.5, 10), (61.3, 40.7, 9), (30.49, 20.51, (8, 6))):
        x0, y0, w, h = window_origin(cx, cy, size)
        assert abs(x0 + (w - 1) / 2 - cx) <= 0.5 and abs(y0 + (h - 1) / 2 - cy) <= 0.5
        win = central_window(img, cx, cy, size)
        assert win.shape == (h, w)
        assert win[0, 0] == img[y0, x0]
    # even window on a half-integer principal point is exactly centred
    assert window_origin(59.5, 49.5, 10)[:2] == (55, 45)


def test_central_window_off_image_raises():
    """A window that leaves the image raises VisionError with the spans."""
    with pytest.raises(VisionError, match="outside the 20x10 image"):
        central_window(np.zeros((10, 20)), 2.0, 5.0, 8)


def test_issue_12_low_contrast_under_offset_is_textureless():
    """The example Hypothesis found: gain 1/64 under an offset of 106 is below the documented
    relative threshold, so the window is flagged textureless (r = 0), never a noisy r."""
    a = np.array([[0.0, 1.0], [1.0, 1.0]])
    b = np.array([[0.0, 0.015625], [0.015625, 0.015625]])
    res = zncc(a, 0.015625 * b + 106.0)
    assert res.textureless and res.r == 0.0 and res.index == 0.5
