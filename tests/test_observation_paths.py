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


CALIBRATED = """
name = "calibrated-test"
[methods]
aggregation = "sum"
defuzzification = "centroid"
[inputs.disparity_deg]
range = [-12.0, 12.0]
unit = "deg"
[inputs.disparity_deg.terms]
N = { kind = "tri", a = -12.0, b = -12.0, c = 0.0 }
Z = { kind = "tri", a = -12.0, b = 0.0, c = 12.0 }
P = { kind = "tri", a = 0.0, b = 12.0, c = 12.0 }
[inputs.match_confidence]
range = [0.0, 1.0]
unit = "1"
[inputs.match_confidence.terms]
low = { kind = "trap", a = 0.0, b = 0.0, c = 0.1, d = 0.3 }
high = { kind = "trap", a = 0.1, b = 0.3, c = 1.0, d = 1.0 }
[outputs.step]
range = [-12.0, 12.0]
unit = "deg"
[outputs.step.terms]
V = { kind = "tri", a = -12.0, b = -12.0, c = 0.0 }
Z = { kind = "tri", a = -12.0, b = 0.0, c = 12.0 }
D = { kind = "tri", a = 0.0, b = 12.0, c = 12.0 }
[rules]
list = [
    "if match_confidence is high and disparity_deg is P then step is V",
    "if match_confidence is high and disparity_deg is Z then step is Z",
    "if match_confidence is high and disparity_deg is N then step is D",
    "if match_confidence is low then step is Z",
]
"""


TOY, PERSON = "sweep-oakd-320-oakd-toy", "sweep-paper-320-person"
WEBCAM = "sweep-webcam-160-person"


def test_a_rule_file_in_degrees_runs_on_heads_with_other_focal_lengths():
    """The calibrated features reach a rule file through the sweep (frame-cached replay):
    one file in degrees fixates heads with f = 150, 225 and 320 px (their sweeps are sampled
    every 1.5-2 px, fine enough for the nearest lookup of the frame cache)."""
    from fuzzytune.evaluation.sweep import sweep
    from fuzzytune.formats.toml import loads_rulebase
    from fuzzytune.recordings.catalog import bundled_dataset_dir

    root = bundled_dataset_dir()
    recs = [root / n for n in (TOY, PERSON, WEBCAM)]
    rb = loads_rulebase(CALIBRATED)
    df = sweep(
        rb,
        recs,
        aggregations="sum",
        defuzzifications="centroid",
        baselines=False,
        starts=12,
        scheduler="serial",
        progress=False,
    )
    by = df.groupby("recording")["success"].mean()
    assert set(by.index) == {TOY, PERSON, WEBCAM}
    # this plumbing test's rule file holds when the match is doubtful (no bounded fallback
    # step, the transfer design's job): a few starts may sit in low-confidence stretches and
    # stay there (the bound the former real-pair case needed)
    assert by[TOY] >= 0.9 and by[PERSON] >= 0.9, by
    assert by[WEBCAM] >= 0.75, by


def test_a_frozen_calibrated_controller_fixates_on_the_simulated_head(tmp_path):
    """Offline rule file -> frozen artifact -> the head loop (simulated drives, no CAN): the
    calibrated inputs reach it by name and it fixates the target; the run logs them."""
    from fuzzytune.export.freeze import freeze
    from fuzzytune.formats.toml import loads_rulebase
    from fuzzytune.frozen import load
    from fuzzytune.hardware.loop import run_head

    freeze(loads_rulebase(CALIBRATED), tmp_path / "c.json")
    ctrl = load(tmp_path / "c.json")
    result = run_head(
        ctrl,
        fast_config(),
        tmp_path / "out",
        scene="person",
        arm=True,
        backend="sim",
        max_steps=20,
        start_theta_deg=1.0,
    )
    rec = read_recording(result.recording)
    gt = rec.ground_truth_deg[0]
    assert result.reason == "converged", result.message
    # 1 px of residual disparity at this head's focal length, per camera
    assert abs(result.final_theta_deg - gt) < np.degrees(np.arctan(0.5 / rec.f_px))
    steps = rec.steps
    assert {"disparity_deg", "match_confidence", "match_at_limit"} <= set(steps.columns)
    assert steps["disparity_deg"].iloc[0] == pytest.approx(gt - 1.0, abs=0.1)
