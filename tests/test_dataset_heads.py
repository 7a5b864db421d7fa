"""Heads that differ: fy != fx, two different cameras, the occluder scene, region rendering,
and the split by head of the catalog (split.toml [heads])."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fuzzytune.errors import DatasetError, SimError
from fuzzytune.recordings.catalog import open_dataset, write_manifest
from fuzzytune.recordings.format import RecordingWriter
from fuzzytune.sim.camera import Intrinsics, project_points, rotation_homography
from fuzzytune.sim.scenes import make_scene

IDEAL = {"noise_std": 0.0}  # deterministic renders (quantised, no noise)


def test_intrinsics_fy_defaults_to_f_and_enters_k():
    c = Intrinsics(500.0, 320.0, 240.0, 640, 480)
    assert c.fy_px == 500.0 and c.to_dict()["fy_px"] == 500.0
    c = Intrinsics(500.0, 320.0, 240.0, 640, 480, fy_px=520.0)
    np.testing.assert_allclose(c.K @ c.K_inv, np.eye(3), atol=1e-12)
    assert c.K[1, 1] == 520.0 and c.downsampled(2).fy_px == 260.0
    with pytest.raises(SimError, match="fy_px must be finite and > 0"):
        Intrinsics(500.0, 320.0, 240.0, 640, 480, fy_px=0.0)


def test_rotation_homography_with_fy_matches_projection():
    """H = K R^T K^-1 maps the rest projection of 3-D points to the turned projection."""
    c = Intrinsics(400.0, 160.0, 120.0, 320, 240, fy_px=430.0)
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-1, 1, 20), rng.uniform(-1, 1, 20), rng.uniform(2, 5, 20)])
    rest, _ = project_points(c, P, 0.0, "left")
    turned, _ = project_points(c, P, 7.0, "left")
    H = rotation_homography(c, 7.0, "left")
    q = H @ np.vstack([rest.T, np.ones(len(P))])
    np.testing.assert_allclose((q[:2] / q[2]).T, turned, atol=1e-9)


def test_camera_right_option_gives_two_cameras_and_one_ground_truth():
    base = {"distance_m": 1.0, "sensor": IDEAL, "rng": 0}
    same = make_scene("person", **base)
    other = make_scene(
        "person", **base, camera_right={"f_px": 310.0, "fy_px": 312.0, "cx_px": 161.0}
    )
    cr = other.camera_right
    assert (cr.f_px, cr.fy_px, cr.cx_px, cr.cy_px) == (310.0, 312.0, 161.0, 119.5)
    assert other.camera_left == same.camera_left
    # the target's angle is geometry, not intrinsics
    assert other.ground_truth_deg == pytest.approx(same.ground_truth_deg, abs=1e-9)
    assert math.degrees(math.atan(0.06 / 1.0)) == pytest.approx(other.ground_truth_deg[0])
    assert not np.array_equal(same.render(3.0, 3.0)[1], other.render(3.0, 3.0)[1])
    with pytest.raises(SimError, match=r"camera_right: unknown key\(s\) f"):
        make_scene("person", camera_right={"f": 300.0})
    with pytest.raises(SimError, match="camera_right.cx_px must be a finite number"):
        make_scene("person", camera_right={"cx_px": "a"})


def test_render_region_equals_the_full_render():
    rig = make_scene("objects", distance_m=0.8, sensor=IDEAL, rng=0, fy_px=330.0)
    full_l, full_r = rig.render(2.0, 2.5)
    for side, full in (("left", full_l), ("right", full_r)):
        part = rig.render_region(side, 2.0 if side == "left" else 2.5, (40, 100, 150, 36))
        np.testing.assert_array_equal(part, full[100:136, 40:190])
    with pytest.raises(SimError, match="is not inside the 320x240 left image"):
        rig.render_region("left", 0.0, (300, 0, 40, 10))


def test_occluder_frames_the_target_and_captures_the_window_off_it():
    """Fixated: the window sees the person (ground truth = its angle). Off the target, the
    disparity search locks onto the near frame, far from the person's angle."""
    from fuzzytune.vision.disparity import central_disparity

    rig = make_scene("occluder", distance_m=1.0, sensor=IDEAL, rng=0)
    gt = rig.ground_truth_deg
    assert gt == pytest.approx((math.degrees(math.atan(0.06 / 1.0)),), abs=1e-9)
    zo = rig.description["occluder_m"]
    assert zo == pytest.approx(0.75)
    cl, cr = rig.camera_left, rig.camera_right

    def estimated_target(theta):
        left, right = rig.render(theta, theta)
        d = central_disparity(
            left,
            right,
            cx_left_px=cl.cx_px,
            cy_left_px=cl.cy_px,
            cx_right_px=cr.cx_px,
            window_px=32,
            max_disparity_px=150,
        )
        return theta + math.degrees(math.atan(d.disparity_px / (2 * cl.f_px)))

    assert estimated_target(gt[0]) == pytest.approx(gt[0], abs=0.1)
    assert abs(estimated_target(0.0) - gt[0]) > 0.5  # captured by the frame (0.8 deg)


def _meta(head):
    cam = {"f_px": 300.0, "cx_px": 15.5, "cy_px": 11.5, "width_px": 32, "height_px": 24}
    return {
        "kind": "sweep",
        "head": {"name": head, "baseline_m": 0.1, "cameras": {"left": cam, "right": cam}},
        "scene": {"name": f"{head}-x"},
    }


def _dataset(root):
    for name, head in (("sweep-h1", "h1"), ("sweep-h2", "h2"), ("sweep-h3", "h3")):
        with RecordingWriter(root / name, _meta(head)) as w:
            for i in range(2):
                w.write_step({"step": i, "time_s": 0.1 * i, "theta_left_deg": i,
                              "theta_right_deg": i, "zncc": 0.5})  # fmt: skip
    return root


def test_split_by_head_round_trip(tmp_path):
    root = _dataset(tmp_path / "ds")
    heads = {"h1": "train", "h2": "train", "h3": "test"}
    split = {"sweep-h1": "train", "sweep-h2": "train", "sweep-h3": "test"}
    write_manifest(root, split, heads=heads)
    ds = open_dataset(root, verify=True)
    assert ds.heads() == ["h1", "h2", "h3"]
    assert ds.heads("test") == ["h3"] and ds.split_by_head == heads
    assert ds["sweep-h2"].head == "h2"
    text = (root / "split.toml").read_text()
    assert "[heads]" in text and text.index("[heads]") < text.index("[split]")
    with pytest.raises(DatasetError, match="its head 'h3' is in test"):
        write_manifest(root, {**split, "sweep-h3": "train"}, heads=heads)
    with pytest.raises(DatasetError, match="head 'h3' needs a split in heads"):
        write_manifest(root, split, heads={"h1": "train", "h2": "train"})


@pytest.mark.parametrize(
    ("heads_toml", "message"),
    [
        ('train = ["h1", "h2"]\ntest = ["h4"]\n', "head 'h3', which is in neither heads.train"),
        ('train = ["h1", "h2", "h3"]\ntest = ["h4"]\n', "in split.test but its head 'h3' is in"),
        ('train = ["h1", "h2", "h3"]\ntest = []\n', "heads.test: names no head"),
        ('train = ["h1", "h2"]\ntest = ["h3", "h4"]\n', "head 'h4' has no recording"),
        ('train = ["h1", "h2"]\ntest = ["h3", "h1"]\n', r"heads.test: 'h1' is also in heads"),
        ('train = ["h1", "h2"]\ndev = ["h3"]\n', r"heads.dev: unknown split"),
    ],
)
def test_split_by_head_errors_are_one_line(tmp_path, heads_toml, message):
    root = _dataset(tmp_path / "ds")
    write_manifest(root, {"sweep-h1": "train", "sweep-h2": "train", "sweep-h3": "test"})
    split = (root / "split.toml").read_text()
    (root / "split.toml").write_text("[heads]\n" + heads_toml + split)
    with pytest.raises(DatasetError, match=message) as err:
        open_dataset(root)
    assert "\n" not in str(err.value)


def test_manifest_carries_the_head(tmp_path):
    root = _dataset(tmp_path / "ds")
    write_manifest(root, {"sweep-h1": "train", "sweep-h2": "train", "sweep-h3": "test"})
    records = json.loads((root / "manifest.json").read_text())["recordings"]
    assert [r["head"] for r in records] == ["h1", "h2", "h3"]


def test_every_bundled_head_stores_what_the_observation_reads():
    """For one sweep of every head, fuzzytune.observation measures every row from the stored
    window and strip (its search range, resampled rows/columns included), and the estimated
    target lands near the ground truth where the match is trusted."""
    from fuzzytune.observation import observe_recording

    ds = open_dataset()
    last: dict[str, str] = {}  # in name order: the person scene, or a real pair
    for name in sorted(ds.names(kind="sweep")):
        last[ds[name].head] = name
    assert len(last) == len(ds.heads()) >= 6
    for name in sorted(last.values()):
        rec = ds.open(name)
        cols = observe_recording(rec)
        assert np.isfinite(cols["disparity_deg"]).all(), name
        trusted = cols["match_confidence"] > 0.5
        assert trusted.mean() > 0.5, name
        gt = rec.ground_truth_deg
        err = np.min([np.abs(rec.theta_deg() + cols["disparity_deg"] - g) for g in gt], axis=0)[
            trusted
        ]
        # median over the sweep: one image's estimate of the target, 0.1 deg (1-7 px of
        # disparity across the heads) is loose for a trusted match, tight for a wrong one
        assert np.median(err) < 0.1, (name, np.median(err))
