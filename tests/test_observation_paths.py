"""One observation path: the head loop and the replay feed a controller identical inputs.

The real head loop (``run_loop`` on the simulated head) runs a controller that records every
input it is given; the camera source keeps the frames it delivered. Those frames, at the
encoder angles the loop logged, are written as a sweep recording, read back through the
replay's path (``load_tables(..., with_disparity=True)`` -> ``SweepTable`` -> replay lookup ->
``control.features``) and compared input by input: equal to the last bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from _hardware_support import fast_config

from fuzzytune.control.features import History, lookup_feature
from fuzzytune.evaluation.replay import _Lookup
from fuzzytune.evaluation.sweep import load_tables
from fuzzytune.hardware.cameras import SimCameras
from fuzzytune.hardware.guard import SafetyGuard
from fuzzytune.hardware.head import SimHead
from fuzzytune.hardware.loop import run_loop
from fuzzytune.recordings.format import RecordingWriter, read_recording
from fuzzytune.sim.scenes import make_scene

PER_FRAME = (
    "zncc",
    "similarity",
    "zncc_raw",
    "depth",
    "textureless",
    "disparity_px",
    "disparity_deg",
    "match_score",
    "match_confidence",
    "match_ambiguous",
    "match_textureless",
    "match_at_limit",
)
DEPTH_RANGE = (0.0, 4.0)


class Spy:
    """Steps by half the measured correction (a slow approach: many distinct angles)."""

    input_names = (*PER_FRAME, "target_jump_deg")
    input_ranges = {"depth": DEPTH_RANGE}

    def __init__(self):
        self.seen = []

    def step(self, **inputs):
        self.seen.append(dict(inputs))
        return -0.5 * inputs["disparity_deg"]


class KeepingCameras(SimCameras):
    """Sim cameras that keep every pair they deliver."""

    def __init__(self, rig, **kw):
        super().__init__(rig, **kw)
        self.kept = []

    def grab(self, encoders=None):
        frames = super().grab(encoders)
        self.kept.append((frames.left.copy(), frames.right.copy()))
        return frames


@pytest.mark.parametrize("scene", ["person", "oakd-toy"])
def test_head_loop_and_replay_feed_identical_inputs(tmp_path, scene):
    cfg = fast_config()
    rig = make_scene(scene)
    cams = KeepingCameras(rig, window_px=cfg.cameras.window_px)
    head = SimHead(cfg, start_deg={"left": 0.5, "right": 0.5})
    spy = Spy()
    try:
        head.open()
        result = run_loop(
            spy, head, cams, cfg, tmp_path / "run", guard=SafetyGuard(cfg, arm=True), max_steps=8
        )
    finally:
        head.shutdown()
    assert result.steps == len(spy.seen) >= 4
    run = read_recording(result.recording)
    steps = run.steps
    # the run logs the match columns the controller was fed
    np.testing.assert_array_equal(
        steps["disparity_deg"].to_numpy(), [s["disparity_deg"] for s in spy.seen]
    )

    # the same frames at the same encoder angles, as a sweep recording with full frames
    meta = {
        "kind": "sweep",
        "head": run.meta["head"],
        "scene": {"name": scene},
        "zncc": {"window_px": cfg.cameras.window_px},
        "frames": {"left": {"content": "full"}, "right": {"content": "full"}},
    }
    theta = 0.5 * (steps["theta_left_deg"].to_numpy() + steps["theta_right_deg"].to_numpy())
    first = [i for i in range(len(theta)) if theta[i] not in theta[:i]]
    with RecordingWriter(tmp_path / "sweep", meta, extra_columns=("textureless",)) as w:
        for k, i in enumerate(first):
            left, right = cams.kept[i]
            w.write_step(
                {
                    "step": k,
                    "time_s": 0.1 * k,
                    "theta_left_deg": float(steps["theta_left_deg"].iloc[i]),
                    "theta_right_deg": float(steps["theta_right_deg"].iloc[i]),
                    # what a recorder logs: the loop's own observation
                    **{
                        c: float(steps[c].iloc[i])
                        for c in ("zncc", "zncc_raw", "depth_m", "textureless")
                    },
                },
                left=left,
                right=right,
            )
    table = load_tables([tmp_path / "sweep"], with_disparity=True)[0]
    assert table.has_match
    batch = _Lookup([table], "nearest").frames_batch()
    history = History(batch.n)
    order = np.argsort(theta[first], kind="stable")  # table rows are sorted by angle
    for name in PER_FRAME:
        feat = lookup_feature(name)
        col = np.asarray(feat.func(batch, history), dtype=float)
        if name == "depth":  # the rule base's range saturates inf, as feature_matrix does
            col = np.where(np.isinf(col), DEPTH_RANGE[1], col)
        got_loop = np.array([spy.seen[i][name] for i in first], dtype=float)[order]
        np.testing.assert_array_equal(col, got_loop, err_msg=name)
    # the history feature along the loop's own sequence, from the replay's columns
    jump = lookup_feature("target_jump_deg")
    h1 = History(1)
    rows = {float(t): j for j, t in enumerate(table.theta_deg)}
    for i, s in enumerate(spy.seen):
        j = rows[float(theta[i])]
        b = _Lookup([table], "nearest").frames_batch()
        one = type(b).from_columns(
            {
                "theta_deg": [theta[i]],
                "zncc": b.zncc[j : j + 1],
                "disparity_deg": b.disparity_deg[j : j + 1],
            }
        )
        assert float(jump.func(one, h1)[0]) == pytest.approx(s["target_jump_deg"], abs=1e-12)
        h1.update(one, np.array([steps["command_step_deg"].iloc[i]]))
