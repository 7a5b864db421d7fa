"""Virtual head: both backends against ground truth, exact geometry, fast path, validity."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fuzzytune.errors import SimError
from fuzzytune.sim.camera import Intrinsics, project_points
from fuzzytune.sim.rig import PlanarRig, Plane, StereoPairRig
from fuzzytune.sim.scenes import SCENES, make_scene
from fuzzytune.vision.disparity import central_disparity, search
from fuzzytune.vision.zncc import central_window, zncc

STEP_DEG = 0.05


def _sweep_peak(rig, lo=0.0, hi=None, step=STEP_DEG):
    hi = hi if hi is not None else 8.0
    angles = np.arange(lo, hi + 1e-9, step)
    z = np.array([zncc(*rig.render_windows(a, a)).index for a in angles])
    return angles, z


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("motorcycle", {}),
        ("oakd-selfie", {}),
        ("oakd-donkey_toy", {}),
        ("oakd-desk", {}),
        ("plane", {"distance_m": 0.7}),
        ("plane", {"distance_m": 2.5, "lateral_m": 0.05, "yaw_deg": 25.0, "texture": "gravel"}),
        ("person", {"distance_m": 0.6}),
        (
            "person",
            {
                "distance_m": 2.8,
                "baseline_m": 0.075,
                "f_px": 451.0,
                "width_px": 640,
                "height_px": 480,
            },
        ),
        ("objects", {}),
        ("infinity", {}),
    ],
)
def test_zncc_peak_sits_at_ground_truth(name, options):
    """The rendered ZNCC-vs-angle peak is within one sweep step of a ground-truth angle."""
    rig = make_scene(name, **options)
    gt = rig.ground_truth_deg
    assert gt, f"{name} has no ground truth"
    angles, z = _sweep_peak(rig, hi=max(gt) + 2.0)
    peak = angles[int(np.argmax(z))]
    assert min(abs(peak - g) for g in gt) <= STEP_DEG + 1e-9, (peak, gt)
    assert z.max() > 0.85


def test_zncc_peak_with_a_realistic_sensor():
    """With noise, gain/gamma mismatch, blur, downsampling and misalignment the peak holds."""
    sl = {
        "noise_std": 2.0,
        "gain": 1.1,
        "gamma": 0.9,
        "blur_sigma_px": 0.8,
        "downsample": 2,
        "vertical_shift_px": 0.4,
        "roll_deg": 0.3,
    }
    sr = {"noise_std": 2.0, "gain": 0.85, "offset": 12.0, "blur_sigma_px": 0.8, "downsample": 2}
    rig = make_scene(
        "person",
        distance_m=1.0,
        width_px=640,
        height_px=480,
        f_px=640.0,
        sensor_left=sl,
        sensor_right=sr,
        rng=7,
    )
    assert rig.camera_left.width_px == 320
    gt = rig.ground_truth_deg
    angles, z = _sweep_peak(rig, hi=6.0)
    assert abs(angles[int(np.argmax(z))] - gt[0]) <= STEP_DEG + 1e-9


def test_planar_ground_truth_is_exact():
    """A fronto-parallel plane at Z on the axis has target atan(b / 2Z); off-axis uses phi."""
    for Z, b in ((0.5, 0.12), (1.7, 0.075), (3.0, 0.2)):
        rig = make_scene("plane", distance_m=Z, baseline_m=b)
        assert rig.ground_truth_deg[0] == pytest.approx(
            math.degrees(math.atan(b / (2 * Z))), abs=2e-3
        )


def test_depth_edge_has_two_targets_and_two_zncc_peaks():
    """A window across a depth edge gives both depths as targets; ZNCC peaks near each."""
    rig = make_scene("depth-edge", near_m=0.8, far_m=2.0)
    gt = sorted(rig.ground_truth_deg)
    assert len(gt) == 2
    assert gt[0] == pytest.approx(math.degrees(math.atan(0.06 / 2.0)), abs=0.01)
    assert gt[1] == pytest.approx(math.degrees(math.atan(0.06 / 0.8)), abs=0.01)
    angles, z = _sweep_peak(rig, hi=6.0)
    for g in gt:
        near = np.abs(angles - g) <= 0.3
        local = angles[near][int(np.argmax(z[near]))]
        assert abs(local - g) <= 3 * STEP_DEG
        assert z[near].max() > z[np.abs(angles - g) > 1.0].mean()


def test_planar_render_matches_exact_projection():
    """A blob on a textured plane lands where the pinhole projection of its 3-D point says."""
    tex = np.zeros((101, 101), dtype=np.float32)
    yy, xx = np.mgrid[0:101, 0:101]
    s0, t0 = 60.0, 40.0
    tex += 250 * np.exp(-((xx - s0) ** 2 + (yy - t0) ** 2) / (2 * 3.0**2))
    plane = Plane(tex, (0.1, -0.05, 1.5), 0.5, 0.5, 10.0, "dot")
    cam = Intrinsics(320.0, 160.2, 119.6, 320, 240)
    rig = PlanarRig(
        [plane],
        cam,
        0.12,
        background=0.0,
        sensor_left={"quantize": False},
        sensor_right={"quantize": False},
    )
    P = plane.texture_to_head() @ np.array([s0, t0, 1.0])
    for theta in (0.0, 2.5, 6.0):
        left, right = rig.render(theta, theta)
        for img, side in ((left, "left"), (right, "right")):
            px, _ = project_points(cam, P[None], theta, side, baseline_m=0.12)
            x, y = px[0]
            r = 12
            ys, xs = np.mgrid[int(y) - r : int(y) + r + 1, int(x) - r : int(x) + r + 1]
            w = img[ys, xs].astype(np.float64)
            cx, cy = (w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()
            assert cx == pytest.approx(x, abs=0.06) and cy == pytest.approx(y, abs=0.06)


@pytest.mark.parametrize("name", ["motorcycle", "objects", "oakd-toy"])
def test_render_windows_equal_cut_of_full_render(name):
    """The fast path returns the pixels central_window cuts from render (noise-free sensor)."""
    sensor = {
        "quantize": False,
        "blur_sigma_px": 0.7,
        "downsample": 2,
        "roll_deg": 0.4,
        "vertical_shift_px": 0.6,
        "gain": 0.9,
        "gamma": 1.1,
    }
    rig = make_scene(name, sensor=sensor, window_px=24)
    for theta in (0.0, 1.3, 3.7):
        left, right = rig.render(theta, theta + 0.2)
        wl, wr = rig.render_windows(theta, theta + 0.2)
        cl, cr = rig.camera_left, rig.camera_right
        np.testing.assert_allclose(wl, central_window(left, cl.cx_px, cl.cy_px, 24), atol=1e-3)
        np.testing.assert_allclose(wr, central_window(right, cr.cx_px, cr.cy_px, 24), atol=1e-3)


def test_valid_mask_marks_pixels_from_outside_the_view():
    """Turning the left camera right leaves its right-hand columns without source pixels."""
    rig = make_scene("motorcycle")
    frames = rig.render_frames(0.0, 0.0)
    assert frames.valid_left.all() and frames.valid_right.all()
    theta = 5.0
    frames = rig.render_frames(theta, theta)
    c = rig.camera_left
    # rest x of rotated column x': cx + f tan(atan((x' - cx) / f) + theta) on the centre row
    x = np.arange(c.width_px)
    rest = c.cx_px + c.f_px * np.tan(np.arctan((x - c.cx_px) / c.f_px) + math.radians(theta))
    expect = rest <= c.width_px - 1
    row = int(round(c.cy_px))
    assert np.count_nonzero(frames.valid_left[row] != expect) <= 1
    assert not frames.valid_left[:, -1].any() and frames.valid_left[:, 0].all()
    assert not frames.valid_right[:, 0].any() and frames.valid_right[:, -1].all()


def test_render_strips_recover_residual_disparity():
    """The strip fast path plus search measures 2 f tan(target - theta)."""
    rig = make_scene("plane", distance_m=1.2, window_px=32)
    g = rig.ground_truth_deg[0]
    for theta in (0.0, g - 1.0, g + 0.7):
        lw, strip, z0 = rig.render_strips(theta, theta, max_disparity_px=48)
        res = search(lw, strip, zero_disparity_x_px=z0)
        expect = 2 * rig.camera_left.f_px * math.tan(math.radians(g - theta))
        assert res.disparity_px == pytest.approx(expect, abs=0.3)


def test_noise_is_seeded_and_fresh_per_frame():
    """Same seed gives the same frames; successive frames get new noise."""
    a = make_scene("plane", sensor={"noise_std": 3.0}, rng=11)
    b = make_scene("plane", sensor={"noise_std": 3.0}, rng=11)
    fa1, fa2 = a.render_windows(1.0, 1.0), a.render_windows(1.0, 1.0)
    fb1 = b.render_windows(1.0, 1.0)
    np.testing.assert_array_equal(fa1[0], fb1[0])
    assert not np.array_equal(fa1[0], fa2[0])


def test_all_scenes_build_and_describe_themselves():
    """Every catalogue scene renders uint8 images of its camera size with JSON metadata."""
    for name in SCENES:
        rig = make_scene(name)
        left, right = rig.render(0.5, 0.5)
        assert left.dtype == np.uint8 and right.dtype == np.uint8
        assert left.shape == (rig.camera_left.height_px, rig.camera_left.width_px)
        wl, wr = rig.render_windows(0.5, 0.5)
        assert wl.shape == (rig.window_px, rig.window_px) == wr.shape
        json.dumps(rig.description)
        assert rig.description["scene"] == name
        assert rig.baseline_m > 0


@pytest.mark.parametrize(
    ("call", "msg"),
    [
        (lambda: make_scene("nope"), "unknown scene 'nope'; known: motorcycle"),
        (lambda: make_scene("plane", distanse_m=1.0), "unknown option.*distanse_m"),
        (lambda: make_scene("plane", distance_m=-1.0), "distance_m"),
        (lambda: make_scene("person", distance_m=3.0, wall_m=3.1), "wall_m"),
        (lambda: make_scene("plane").render(float("nan"), 0.0), "finite"),
        (lambda: make_scene("plane").render("one", 0.0), "theta_left_deg must be a number"),
        (lambda: make_scene("plane", distance_m="far"), "distance_m must be a number"),
        (lambda: make_scene("person", f_px="big"), "option f_px must be a number, got 'big'"),
        (lambda: make_scene("person", width_px=320.5), "option width_px must be an integer"),
        (lambda: make_scene("person", window_px=True), "option window_px must be a number"),
        (lambda: make_scene("plane", yaw_deg="steep"), "option yaw_deg must be a number"),
        (lambda: make_scene("plane", texture=3), "option texture must be a string"),
        (lambda: make_scene("objects", rng="seed"), "option rng must be None, an int seed"),
        (lambda: make_scene("motorcycle", window_px="64"), "option window_px must be a number"),
        (lambda: make_scene("plane", window_px=400).render_windows(0.0, 0.0), "does not fit"),
        (lambda: make_scene("plane").render_strips(0.0, 0.0, max_disparity_px=200), "strip"),
        (
            lambda: PlanarRig(
                [Plane(np.ones((4, 4)), (0, 0, 0.3), 4.0, 1.0, 60.0)],
                Intrinsics(300, 150, 100, 300, 200),
                0.1,
            ).render(0, 0),
            "behind",
        ),
        (
            lambda: StereoPairRig(
                np.zeros((10, 10)),
                np.zeros((10, 12)),
                Intrinsics(300, 5, 5, 10, 10),
                Intrinsics(300, 5, 5, 10, 10),
                0.1,
            ),
            "right image is 12x10",
        ),
    ],
)
def test_bad_scenes_raise_one_clear_error(call, msg):
    """Unknown scenes/options, bad values and impossible geometry raise SimError."""
    with pytest.raises(SimError, match=msg):
        call()


@pytest.mark.parametrize(
    ("name", "options", "tol_px"),
    [
        ("motorcycle", {}, 1.0),
        ("oakd-selfie", {}, 1.0),
        ("oakd-corridor", {}, 1.0),
        ("person", {"distance_m": 0.5}, 0.3),
        ("person", {"distance_m": 3.0}, 0.3),
        ("objects", {"distance_m": 1.5}, 0.3),
    ],
)
def test_rendered_pair_has_zero_disparity_at_ground_truth(name, options, tol_px):
    """At the target angle the rendered central windows match with ~0 px disparity."""
    rig = make_scene(name, **options)
    g = rig.ground_truth_deg[0]
    left, right = rig.render(g, g)
    cl, cr = rig.camera_left, rig.camera_right
    res = central_disparity(
        left,
        right,
        cx_left_px=cl.cx_px,
        cy_left_px=cl.cy_px,
        cx_right_px=cr.cx_px,
        cy_right_px=cr.cy_px,
        window_px=rig.window_px,
        max_disparity_px=20,
    )
    assert not res.textureless and res.score > 0.8
    assert abs(res.disparity_px) <= tol_px


def test_far_targets_and_wide_heads():
    """A person at 5 m (wall placed behind automatically) on a wide 640x480 head still works."""
    rig = make_scene("person", distance_m=5.0, width_px=640, height_px=480, f_px=600.0)
    assert rig.ground_truth_deg[0] == pytest.approx(math.degrees(math.atan(0.06 / 5.0)), abs=2e-3)
    assert rig.description["wall_m"] > 5.0
