"""The observation path (fuzzytune.observation): calibrated match features against geometry.

The reference is an independent pinhole renderer (below): a textured fronto-parallel plane seen
by two cameras with their own f, fy and principal point, turned inward by theta. The expected
per-camera correction is computed from the scene geometry alone: the left window's centre ray
hits the plane at P; the baseline subtends the angle gamma_P at P; turning each camera by
(gamma_P - 2 theta) / 2 puts the vergence on P's Vieth-Mueller circle.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from fuzzytune.errors import DatasetError, VisionError
from fuzzytune.observation import (
    AT_LIMIT_FACTOR,
    DEADBAND_PX,
    MARGIN_PX,
    Camera,
    HeadGeometry,
    match_confidence,
    observe,
    observe_recording,
    observe_windows,
    search_range_px,
)
from fuzzytune.vision.zncc import window_origin

BASELINE_M = 0.12


def _texture(seed: int = 7, size: int = 2048) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.normal(0.0, 1.0, (size, size)).astype(np.float32), (0, 0), 2.0)
    return (128.0 + 45.0 * tex / tex.std()).astype(np.float32)


TEXTURE = _texture()
TEXEL_M = 0.004  # 2048 texels = 8.2 m of plane


def _yaw(a_rad: float) -> np.ndarray:
    c, s = math.cos(a_rad), math.sin(a_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def render(
    cam: Camera, side: str, theta_deg: float, depth_m: float, *, w: int, h: int, texel_m=TEXEL_M
):
    """Image of the plane Z = depth_m through a pinhole camera turned inward by theta."""
    sign = 1.0 if side == "left" else -1.0
    R = _yaw(sign * math.radians(theta_deg))
    x, y = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    d = np.stack([(x - cam.cx_px) / cam.f_px, (y - cam.cy_px) / cam.fy, np.ones_like(x)], -1)
    ray = d @ R.T
    cxw = -sign * BASELINE_M / 2.0
    t = depth_m / ray[..., 2]
    X = cxw + t * ray[..., 0]
    Y = t * ray[..., 1]
    u = (X / texel_m + TEXTURE.shape[1] / 2.0).astype(np.float32)
    v = (Y / texel_m + TEXTURE.shape[0] / 2.0).astype(np.float32)
    img = cv2.remap(TEXTURE, u, v, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def expected_correction_deg(cam_l: Camera, theta_deg: float, depth_m: float, window_px: int):
    """(gamma_P - 2 theta) / 2 for P = the left window centre's ray on the plane."""
    x0, _, w, _ = window_origin(cam_l.cx_px, cam_l.cy_px, window_px)
    a_l = math.atan2(x0 + (w - 1) / 2.0 - cam_l.cx_px, cam_l.f_px)
    th = math.radians(theta_deg)
    direction = th + a_l  # ray angle from +Z toward +X
    cl = np.array([-BASELINE_M / 2.0, depth_m * 0.0])
    P = np.array([cl[0] + depth_m * math.tan(direction), depth_m])
    ray_l = P - np.array([-BASELINE_M / 2.0, 0.0])
    ray_r = P - np.array([BASELINE_M / 2.0, 0.0])
    gamma = math.atan2(ray_l[0], ray_l[1]) - math.atan2(ray_r[0], ray_r[1])
    return math.degrees(gamma - 2.0 * th) / 2.0


def _pair(cam_l, cam_r, theta_deg, depth_m, w=320, h=240):
    return (
        render(cam_l, "left", theta_deg, depth_m, w=w, h=h),
        render(cam_r, "right", theta_deg, depth_m, w=w, h=h),
    )


# left and right differ in f, fy and principal point (a 1.15x focal-length ratio)
CAM_L = Camera(f_px=300.0, cx_px=158.3, cy_px=121.2, fy_px=305.0, width_px=320, height_px=240)
CAM_R = Camera(f_px=345.0, cx_px=163.9, cy_px=117.6, fy_px=350.0, width_px=320, height_px=240)
HEAD = HeadGeometry(CAM_L, CAM_R, BASELINE_M, theta_min_deg=0.0, theta_max_deg=12.0)


@pytest.mark.parametrize(
    ("theta_deg", "depth_m"), [(0.0, 0.8), (2.0, 1.5), (6.0, 0.6), (3.0, 3.0), (8.0, 0.9)]
)
def test_disparity_deg_is_the_geometric_correction_with_each_cameras_calibration(
    theta_deg, depth_m
):
    left, right = _pair(CAM_L, CAM_R, theta_deg, depth_m)
    m = observe(left, right, theta_deg, theta_deg, HEAD, deadband_px=0.0)
    want = expected_correction_deg(CAM_L, theta_deg, depth_m, 32)
    # sub-pixel matching error of a 32-px ZNCC window under a 1.15x scale change: a few
    # tenths of a pixel; 0.35 px of the right camera as an angle
    tol_deg = math.degrees(0.35 / CAM_R.f_px)
    assert m.disparity_deg == pytest.approx(want, abs=tol_deg)
    assert m.match_score > 0.8 and m.match_ambiguous == 0.0 and m.match_at_limit == 0.0
    assert 0.0 < m.match_confidence <= 1.0
    # the old replay (native-scale search, the left camera's f for both) is wrong here
    from fuzzytune.vision.disparity import central_disparity

    old = central_disparity(
        left,
        right,
        cx_left_px=CAM_L.cx_px,
        cy_left_px=CAM_L.cy_px,
        cx_right_px=CAM_R.cx_px,
        cy_right_px=CAM_R.cy_px,
        max_disparity_px=160,
    )
    wrong = math.degrees(math.atan(old.disparity_px / (2.0 * CAM_L.f_px)))
    if abs(want) > 1.0:
        assert abs(wrong - want) > 3 * tol_deg


def test_observation_is_the_same_as_the_window_path_for_zncc_and_depth():
    left, right = _pair(CAM_L, CAM_R, 2.0, 1.0)
    from fuzzytune.vision.zncc import central_window

    full = observe(left, right, 2.0, 2.2, HEAD)
    win = observe_windows(
        central_window(left, CAM_L.cx_px, CAM_L.cy_px, 32),
        central_window(right, CAM_R.cx_px, CAM_R.cy_px, 32),
        2.0,
        2.2,
        HEAD,
    )
    assert (full.zncc, full.zncc_raw, full.depth_m, full.theta_deg) == (
        win.zncc,
        win.zncc_raw,
        win.depth_m,
        win.theta_deg,
    )
    assert math.isnan(win.disparity_deg) and math.isnan(win.match_confidence)
    assert full.theta_deg == pytest.approx(2.1)
    assert full.depth_m == pytest.approx(BASELINE_M / (2 * math.tan(math.radians(2.1))))


def test_vertical_calibration_picks_the_right_rows():
    """A right camera with another cy (8 px lower) is searched at its own rows."""
    cam_r = Camera(f_px=300.0, cx_px=160.0, cy_px=128.0, width_px=320, height_px=240)
    cam_l = Camera(f_px=300.0, cx_px=160.0, cy_px=120.0, width_px=320, height_px=240)
    head = HeadGeometry(cam_l, cam_r, BASELINE_M, theta_max_deg=12.0)
    left, right = _pair(cam_l, cam_r, 1.0, 1.2)
    good = observe(left, right, 1.0, 1.0, head)
    assert good.match_score > 0.95
    wrong = HeadGeometry(cam_l, Camera(300.0, 160.0, 120.0), BASELINE_M, theta_max_deg=12.0)
    assert observe(left, right, 1.0, 1.0, wrong).match_score < good.match_score - 0.1


def test_search_range_formula_by_hand():
    cam = Camera(f_px=320.0, cx_px=159.5, cy_px=119.5)
    d24 = 320.0 * math.tan(math.radians(24.0))
    lo, hi = search_range_px(cam, 12.0)
    assert (lo, hi) == pytest.approx((-d24 - MARGIN_PX, d24 + MARGIN_PX))
    # at the upper limit the head can only diverge: no positive disparity beyond the margin
    lo, hi = search_range_px(cam, 12.0, theta_deg=12.0)
    assert (lo, hi) == pytest.approx((-d24 - MARGIN_PX, MARGIN_PX))
    lo, hi = search_range_px(cam, 12.0, theta_deg=0.0, margin_px=0.0)
    assert (lo, hi) == pytest.approx((0.0, d24))
    # a window off the optical axis: d = f (tan a_l - tan(a_l - alpha))
    lo, hi = search_range_px(cam, 5.0, theta_deg=0.0, left_angle_deg=3.0, margin_px=0.0)
    a = math.radians(3.0)
    assert hi == pytest.approx(320.0 * (math.tan(a) - math.tan(a - math.radians(10.0))))
    # scales with the focal length: a 6x longer lens searches 6x more pixels
    lo6, hi6 = search_range_px(Camera(1920.0, 0, 0), 12.0, margin_px=0.0)
    assert hi6 == pytest.approx(6 * d24)
    with pytest.raises(VisionError, match="theta_max_deg"):
        search_range_px(cam, -1.0)
    with pytest.raises(VisionError, match="margin_px"):
        search_range_px(cam, 12.0, margin_px=-1.0)


def test_range_from_the_head_refuses_a_wrong_sign_match_at_large_angles():
    """At theta = theta_max facing a far scene only a divergence is possible; a constant
    +-W search may pick a positive (verge) repeat of the texture, the head's range cannot."""
    left, right = _pair(CAM_L, CAM_R, 11.5, 3.0)
    m = observe(left, right, 11.5, 11.5, HEAD)
    lo, hi = search_range_px(
        CAM_R, 12.0, theta_deg=11.5, left_angle_deg=math.degrees(math.atan2(0.0, 1))
    )
    assert m.disparity_px <= hi + 1e-9
    assert m.disparity_deg < 0
    assert m.disparity_deg == pytest.approx(
        expected_correction_deg(CAM_L, 11.5, 3.0, 32), abs=math.degrees(0.35 / CAM_R.f_px)
    )


def test_match_confidence_by_hand():
    # perfect, distinct, textured: 1
    assert match_confidence(1.0, 0.2, 30.0, 0.0) == pytest.approx(1.0)
    # score 0.7 -> (0.7 - 0.5) / 0.4 = 0.5
    assert match_confidence(0.7, 0.0, 30.0, 0.0) == pytest.approx(0.5)
    # second / best = 0.75 -> (0.9 - 0.75) / 0.3 = 0.5
    assert match_confidence(1.0, 0.75, 30.0, 0.0) == pytest.approx(0.5)
    # texture std 5 -> (5 - 2) / 6 = 0.5
    assert match_confidence(1.0, 0.0, 5.0, 0.0) == pytest.approx(0.5)
    assert match_confidence(1.0, 0.0, 30.0, 1.0) == pytest.approx(AT_LIMIT_FACTOR)
    # ambiguous (second >= 0.9 best), no score, no texture: 0
    assert match_confidence(0.95, 0.9, 30.0, 0.0) == 0.0
    assert match_confidence(-0.2, -1.0, 30.0, 0.0) == 0.0
    assert match_confidence(1.0, 0.0, 1.0, 0.0) == 0.0
    c = match_confidence(np.linspace(-1, 1, 41), 0.3, 10.0, 0.0)
    assert (np.diff(c) >= 0).all() and c.min() == 0.0 and c.max() == 1.0
    # the observation's scalar fast path is the same formula
    from fuzzytune.observation import _confidence

    rng = np.random.default_rng(3)
    for s_, q, t, lim in rng.uniform([-1, -1, 0, 0], [1, 1, 12, 1], (500, 4)):
        lim = float(lim > 0.5)
        want = float(match_confidence(s_, q, t, lim))
        assert _confidence(s_, q, t, lim) == pytest.approx(want, abs=1e-15)


def test_textureless_and_ambiguous_windows_are_flagged():
    flat = np.full((240, 320), 90, np.uint8)
    m = observe(flat, flat, 1.0, 1.0, HEAD)
    assert (m.match_textureless, m.match_confidence, m.disparity_deg, m.textureless) == (
        1.0,
        0.0,
        0.0,
        True,
    )
    # vertical stripes of period 16 px: every 16 px the same match
    x = np.arange(320)
    stripes = np.tile((128 + 80 * np.sin(2 * np.pi * x / 16.0)).astype(np.uint8), (240, 1))
    head = HeadGeometry(Camera(320.0, 159.5, 119.5), Camera(320.0, 159.5, 119.5), 0.12, 0.0, 12.0)
    m = observe(stripes, stripes, 2.0, 2.0, head)
    assert m.match_ambiguous == 1.0 and m.match_confidence == 0.0


@pytest.mark.parametrize("bias_px", [0.5, -0.5, 0.3])
def test_bias_at_infinity_does_not_make_the_head_creep(bias_px):
    """theta = 0, a scene at infinity, a right camera whose true principal point is off by
    ``bias_px`` (a measurement bias): the ideal controller theta += disparity_deg stays at 0.
    Without the deadband it walks off 0 by the bias."""
    cam = Camera(320.0, 159.5, 119.5, width_px=320, height_px=240)
    true_r = Camera(320.0, 159.5 - bias_px, 119.5)
    head = HeadGeometry(cam, cam, BASELINE_M, theta_max_deg=12.0)

    def run(deadband_px: float) -> float:
        theta = 0.0
        for _ in range(8):
            # a plane 1000 km away, its texture scaled with the distance
            far = {"w": 320, "h": 240, "texel_m": TEXEL_M * 1.0e6}
            left = render(cam, "left", theta, 1.0e6, **far)
            right = render(true_r, "right", theta, 1.0e6, **far)
            m = observe(left, right, theta, theta, head, deadband_px=deadband_px)
            theta = max(0.0, theta + m.disparity_deg)
        return theta

    assert run(DEADBAND_PX) == 0.0
    if bias_px > 0:
        # without the deadband: settles a bias's worth off 0 (residual ~ bias px)
        assert run(0.0) == pytest.approx(math.degrees(math.atan(bias_px / 640.0)), rel=0.3)


def test_bad_input_is_one_vision_error():
    left, right = _pair(CAM_L, CAM_R, 1.0, 1.0)
    with pytest.raises(VisionError, match="2-D"):
        observe(left[None], right, 0.0, 0.0, HEAD)
    with pytest.raises(VisionError, match="theta_left_deg"):
        observe(left, right, float("nan"), 0.0, HEAD)
    with pytest.raises(VisionError, match="outside the 320x40 image"):
        observe(left[:40], right[:40], 0.0, 0.0, HEAD)
    with pytest.raises(VisionError, match="does not fit the right image's data"):
        observe(left, right, 0.0, 0.0, HEAD, right_region=(0, 0, 320, 40))
    with pytest.raises(VisionError, match="f_px"):
        Camera(f_px=0.0, cx_px=1.0, cy_px=1.0)
    with pytest.raises(VisionError, match="lacks cx_px"):
        Camera.from_any({"f_px": 300.0, "cy_px": 1.0})


def test_bundled_sweep_observed_from_its_frames_matches_its_logged_columns():
    from fuzzytune.recordings.catalog import open_dataset

    rec = open_dataset().open("sweep-paper-320-person")
    cols = observe_recording(rec)
    steps = rec.steps
    # ZNCC: the same central windows, the same formula (float64 sums): tight
    assert np.allclose(cols["zncc"], steps["zncc"].to_numpy(float), atol=1e-12)
    logged = steps["disparity_px"].to_numpy(float)
    inside = np.abs(logged) < 120  # well inside both the logged +-160 and the head's range
    # the same peak, whatever the strip's cropping: the search's float64 window sums are exact
    # for integer frames (round-off only; bound as in test_recordings_catalog.MEASURE_ATOL)
    assert np.allclose(cols["disparity_px"][inside], logged[inside], rtol=0, atol=1e-9)
    assert ((cols["match_confidence"] >= 0) & (cols["match_confidence"] <= 1)).all()
    # the estimated target theta + disparity_deg lands on the ground truth along the whole
    # sweep (0..12 deg): within 0.25 deg (0.03 deg median); the small-angle conversion
    # atan(d / 2f) of the old replay is off by up to ~0.35 deg at the sweep's ends
    theta = rec.theta_deg()
    gt = rec.ground_truth_deg[0]
    err = np.abs(theta + cols["disparity_deg"] - gt)
    assert err.max() < 0.25 and np.median(err) < 0.06
    old = np.abs(theta + np.degrees(np.arctan(logged / (2 * rec.camera_left.f_px))) - gt)
    assert err.max() < old.max()
    assert observe_recording(rec) is cols  # cached


def test_a_recording_without_frames_is_one_dataset_error(tmp_path):
    from fuzzytune.recordings.format import RecordingWriter, read_recording

    meta = {
        "kind": "sweep",
        "head": {
            "baseline_m": 0.12,
            "cameras": {
                s: {"f_px": 300.0, "cx_px": 10.0, "cy_px": 10.0, "width_px": 20, "height_px": 20}
                for s in ("left", "right")
            },
        },
        "scene": {"name": "x"},
    }
    with RecordingWriter(tmp_path / "r", meta) as w:
        for i in range(2):
            w.write_step(
                {
                    "step": i,
                    "time_s": 0.1 * i,
                    "theta_left_deg": i,
                    "theta_right_deg": i,
                    "zncc": 0.5,
                }
            )
    rec = read_recording(tmp_path / "r")
    assert rec.camera_left.fy_px == 300.0  # 1.0-style camera block: fy defaults to f
    with pytest.raises(DatasetError, match="no frames"):
        observe_recording(rec)


@pytest.mark.parametrize("resampled", [False, True])
def test_strip_region_is_all_the_observation_reads(resampled):
    """Zero everything of the right image outside strip_region_px: the same observation at
    every angle of the head (what a recorder must store of the right frame)."""
    from fuzzytune.observation import strip_region_px

    cam_r = CAM_R if resampled else Camera(300.0, 161.7, 118.4, width_px=320, height_px=240)
    head = HeadGeometry(CAM_L, cam_r, BASELINE_M, theta_min_deg=0.0, theta_max_deg=8.0)
    x0, y0, w, h = strip_region_px(head)
    assert h >= 32 and w <= 320
    if resampled:
        assert h >= math.ceil(32 * CAM_R.fy / CAM_L.fy)
    for theta, depth in ((0.0, 1.0), (4.0, 0.9), (8.0, 3.0)):
        left, right = _pair(CAM_L, cam_r, theta, depth)
        kept = np.zeros_like(right)
        kept[y0 : y0 + h, x0 : x0 + w] = right[y0 : y0 + h, x0 : x0 + w]
        full = observe(left, right, theta, theta, head)
        cut = observe(left, kept, theta, theta, head, right_region=(x0, y0, w, h))
        assert cut.disparity_deg == full.disparity_deg
        assert cut.match_confidence == full.match_confidence


def test_sixteen_bit_frames_give_the_same_confidence():
    """A gray16 pair (x 257) measures like its 8-bit original: texture is on the 8-bit scale."""
    left, right = _pair(CAM_L, CAM_R, 2.0, 1.2)
    m8 = observe(left, right, 2.0, 2.0, HEAD)
    m16 = observe(left.astype(np.uint16) * 257, right.astype(np.uint16) * 257, 2.0, 2.0, HEAD)
    # ZNCC is invariant to the gain; the resampled strip is interpolated in float32
    assert m16.disparity_deg == pytest.approx(m8.disparity_deg, abs=1e-4)
    assert m16.texture_std == pytest.approx(m8.texture_std, rel=1e-6)
    assert m16.match_confidence == pytest.approx(m8.match_confidence, abs=1e-4)
