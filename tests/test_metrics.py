"""Each episode metric on tiny hand-made trajectories with known answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from fuzzytune.evaluation.metrics import (
    count_sign_changes,
    iterations_within,
    local_maxima,
    residual_px,
    summarize_metrics,
    trajectory_metrics,
)
from fuzzytune.vision.depth import residual_disparity_px

# focal length at which 1 px of residual disparity is exactly 0.1 deg per camera
F_PX = 1.0 / (2.0 * math.tan(math.radians(0.1)))
SW_TH = np.arange(0.0, 8.0001, 0.05)


def _metrics(path, gt=(3.0,), zncc_curve=None, stop_deg=0.05):
    path = np.asarray(path, float)
    steps = np.array([len(path) - 1])
    moves = (path[:-1] - path[1:])[None, :]
    curve = zncc_curve if zncc_curve is not None else np.exp(-((SW_TH - gt[0]) ** 2))
    z = np.interp(path, SW_TH, curve)[None, :]
    clipped = np.zeros_like(moves, bool)
    return trajectory_metrics(
        path[None, :],
        steps,
        moves,
        clipped,
        clipped,
        z,
        ground_truth_deg=gt,
        f_px=F_PX,
        sweep_theta_deg=SW_TH,
        sweep_zncc=curve,
        stop_deg=stop_deg,
    ).iloc[0]


def test_residual_px_matches_the_vision_module():
    """2 f tan(dtheta), checked against fuzzytune.vision.depth and the 0.1 deg = 1 px scale."""
    d = np.array([0.0, 0.1, -0.25, 1.0])
    got = residual_px(3.0 + d, [3.0], F_PX)
    np.testing.assert_allclose(got, np.abs(residual_disparity_px(d, F_PX)), rtol=1e-12)
    assert got[1] == pytest.approx(1.0)


def test_hand_made_episode():
    """Iterations to 1 px / 2 px, overshoots, reversals, travel, final error, success."""
    m = _metrics([0.5, 2.5, 3.15, 2.95, 3.02, 3.02])
    # errors in px: 25, 5, 1.5, 0.5, 0.2, 0.2
    assert m["iters_1px"] == 3
    assert m["iters_2px"] == 2
    assert m["final_error_deg"] == pytest.approx(0.02)
    assert m["final_error_px"] == pytest.approx(0.2, rel=1e-3)
    assert m["success"] == 1.0 and m["false_fixation"] == 0.0
    assert m["overshoots"] == 1  # -2.5, -0.5, +0.15 (|e| <= 1 px entries skipped)
    assert m["reversals"] == 2  # moves -2, -0.65, +0.2, -0.07 (0 skipped)
    assert m["travel_deg"] == pytest.approx(2.92)
    assert m["steps"] == 5
    assert m["zncc_ratio"] == pytest.approx(np.exp(-(0.02**2)), rel=1e-3)


def test_iterations_count_only_if_it_stays():
    """Entering the 1 px band and leaving it again does not count; the last entry does."""
    assert _metrics([0.0, 3.0, 4.0, 3.0])["iters_1px"] == 3
    assert _metrics([3.0, 3.0])["iters_1px"] == 0
    m = _metrics([0.0, 3.0, 4.0])
    assert math.isnan(m["iters_1px"]) and m["success"] == 0.0


def test_false_fixation_on_a_wrong_peak():
    """Ending on a local ZNCC maximum away from the target is a false fixation."""
    curve = np.exp(-((SW_TH - 3.0) ** 2) / 0.5) + 0.6 * np.exp(-((SW_TH - 6.0) ** 2) / 0.5)
    assert _metrics([1.0, 6.0], zncc_curve=curve)["false_fixation"] == 1.0
    assert _metrics([1.0, 4.5], zncc_curve=curve)["false_fixation"] == 0.0
    assert _metrics([1.0, 3.0], zncc_curve=curve)["false_fixation"] == 0.0


def test_several_ground_truths_nearest_counts():
    """At a depth edge the nearest ground-truth angle counts."""
    m = _metrics([0.5, 4.98], gt=(2.0, 5.0))
    assert m["gt_deg"] == 5.0
    assert m["final_error_deg"] == pytest.approx(-0.02)
    assert m["success"] == 1.0


def test_no_ground_truth_gives_nan():
    """Without ground truth the truth-based metrics are NaN, the others computed."""
    path = np.array([[1.0, 2.0, 2.0]])
    m = trajectory_metrics(
        path,
        np.array([2]),
        np.array([[-1.0, 0.0]]),
        np.zeros((1, 2), bool),
        np.zeros((1, 2), bool),
        np.array([[0.5, 0.8, 0.8]]),
        ground_truth_deg=(),
        f_px=F_PX,
        sweep_theta_deg=SW_TH,
        sweep_zncc=np.full(SW_TH.shape, 0.8),
    ).iloc[0]
    assert math.isnan(m["success"]) and math.isnan(m["iters_1px"])
    assert m["travel_deg"] == 1.0 and m["zncc_ratio"] == 1.0


def test_helpers_by_hand():
    """Sign changes skip masked entries; local maxima count plateaus once."""
    v = np.array([[1.0, -1.0, 0.0, -2.0, 3.0, 3.0, -1.0]])
    assert count_sign_changes(v, np.ones_like(v, bool))[0] == 3
    assert count_sign_changes(v, np.abs(v) > 1.5)[0] == 1
    assert list(local_maxima(np.array([0.0, 1.0, 1.0, 0.0, 2.0, 1.0]))) == [1, 4]
    err = np.array([[5.0, 0.5, 3.0, 0.5, np.nan], [0.2, 0.2, 0.2, np.nan, np.nan]])
    np.testing.assert_array_equal(iterations_within(err, np.array([3, 1]), 1.0), [3.0, 0.0])


def test_summary_by_hand():
    """Medians, p95 and rates per group."""
    df = pd.DataFrame(
        {
            "controller": ["a"] * 4 + ["b"] * 2,
            "success": [1, 1, 0, 1, 0, 0],
            "iters_1px": [2, 4, np.nan, 6, np.nan, np.nan],
            "iters_2px": [1, 2, np.nan, 3, np.nan, np.nan],
            "steps": [3, 5, 40, 7, 40, 40],
            "final_error_px": [0.1, 0.2, 9.0, 0.3, 5.0, 6.0],
            "false_fixation": [0, 0, 1, 0, 0, 1],
            "zncc_ratio": [1, 1, 0.5, 1, 0.6, 0.7],
            "overshoots": [0, 1, 2, 1, 0, 0],
            "reversals": [0, 1, 2, 1, 0, 0],
            "travel_deg": [1, 2, 3, 4, 5, 6],
            "clip_events": [0, 0, 1, 0, 0, 0],
        }
    )
    s = summarize_metrics(df, ["controller"]).set_index("controller")
    assert s.loc["a", "success_rate"] == 0.75
    assert s.loc["a", "iters_1px_median"] == 4
    assert s.loc["a", "iters_1px_p95"] == pytest.approx(np.percentile([2, 4, 6], 95))
    assert s.loc["b", "false_fixation_rate"] == 0.5
    assert math.isnan(s.loc["b", "iters_1px_median"])


def _replay_metrics(controller, start_deg, limits=None):
    """Replay on a tiny hand-made sweep (0..2 deg, 0.1 deg steps, target 1 deg) + metrics."""
    from fuzzytune.evaluation.replay import ReplayConfig, ServoLimits, SweepTable, replay

    th = np.round(np.arange(0.0, 2.0001, 0.1), 10)
    table = SweepTable.from_arrays(
        th,
        0.5 + 0.4 * np.exp(-((th - 1.0) ** 2)),
        recording_id="tiny",
        f_px=F_PX,
        baseline_m=0.1,
        ground_truth_deg=[1.0],
    )
    cfg = ReplayConfig(limits=limits or ServoLimits())
    r = replay(controller, [table], [[start_deg]], config=cfg)
    m = trajectory_metrics(
        r.theta_deg,
        r.steps,
        r.applied_deg,
        r.clipped,
        r.clipped_low,
        r.zncc,
        ground_truth_deg=table.ground_truth_deg,
        f_px=F_PX,
        sweep_theta_deg=table.theta_deg,
        sweep_zncc=table.zncc,
        stop_deg=cfg.stop_deg,
    ).iloc[0]
    return m, table, r


def test_metrics_of_a_diverging_replay_on_a_tiny_sweep():
    """+0.3 deg per move from 0.5 deg: 0.2, then clipped at 0 twice more, then stop."""

    class Diverge:
        name = "diverge"

        def reset_batch(self, context):
            pass

        def step_batch(self, batch):
            return np.full(batch.n, 0.3)

    m, table, r = _replay_metrics(Diverge(), 0.5)
    np.testing.assert_allclose(r.theta_deg[0, :5], [0.5, 0.2, 0.0, 0.0, 0.0])
    assert m["steps"] == 4 and bool(r.stopped[0])
    assert m["clip_events"] == 3 and m["clip_low_events"] == 3
    assert m["travel_deg"] == pytest.approx(0.5)
    assert m["final_error_deg"] == pytest.approx(-1.0)
    # 1 px = 0.1 deg at this focal length: 2 f tan(1 deg) = tan(1 deg) / tan(0.1 deg)
    want_px = math.tan(math.radians(1.0)) / math.tan(math.radians(0.1))
    assert m["final_error_px"] == pytest.approx(want_px)
    assert m["success"] == 0.0 and math.isnan(m["iters_1px"]) and math.isnan(m["iters_2px"])
    assert m["false_fixation"] == 0.0  # 0 deg is not a ZNCC peak of this curve
    assert m["reversals"] == 0 and m["overshoots"] == 0
    assert m["zncc_start"] == pytest.approx(table.zncc[5])
    assert m["zncc_final"] == pytest.approx(table.zncc[0])
    assert m["zncc_ratio"] == pytest.approx(table.zncc[0] / table.zncc.max())


def test_metrics_of_a_step_limited_oracle_on_a_tiny_sweep():
    """The oracle from 1.73 deg with 0.5 deg per move: 1.23 (clipped), 1.0, still, still."""
    from fuzzytune.control.oracle import OracleController
    from fuzzytune.evaluation.replay import ServoLimits

    m, table, r = _replay_metrics(OracleController(), 1.73, ServoLimits(max_step_deg=0.5))
    np.testing.assert_allclose(r.theta_deg[0, :5], [1.73, 1.23, 1.0, 1.0, 1.0])
    assert m["steps"] == 4
    assert m["clip_events"] == 1 and m["clip_low_events"] == 0
    assert m["iters_1px"] == 2 and m["iters_2px"] == 2  # 1.23 deg is 2.3 px away
    assert m["success"] == 1.0 and m["final_error_px"] == pytest.approx(0.0, abs=1e-9)
    assert m["travel_deg"] == pytest.approx(0.73)
    assert m["zncc_final"] == table.zncc.max() and m["zncc_ratio"] == 1.0
    assert m["overshoots"] == 0 and m["reversals"] == 0
    m2, _, _ = _replay_metrics(OracleController(), 1.73)
    assert m2["iters_1px"] == 1 and m2["steps"] == 3 and m2["clip_events"] == 0
