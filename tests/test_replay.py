"""Closed-loop replay respects the servo limits, stops as specified, and is reproducible."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from fuzzytune.control.base import BatchMixin, EpisodeContext, ObservationBatch
from fuzzytune.control.hillclimb import HillClimbController
from fuzzytune.control.oracle import OracleController
from fuzzytune.errors import DatasetError, FuzzytuneError
from fuzzytune.evaluation.replay import (
    ReplayConfig,
    ServoLimits,
    SweepTable,
    load_sweep_table,
    open_loop,
    replay,
    start_angles_deg,
)


class Constant(BatchMixin):
    """Always the same step; remembers what it saw."""

    def __init__(self, step, name="const"):
        self.value = step
        self.name = name
        self.seen = []

    def reset_batch(self, context: EpisodeContext) -> None:
        self.seen = []

    def step_batch(self, batch: ObservationBatch):
        self.seen.append((batch.theta_deg.copy(), batch.zncc.copy(), batch.depth_m.copy()))
        return np.full(batch.n, float(self.value))


class Alternate(BatchMixin):
    """+1, -1, +1, ... deg: never stops."""

    name = "alt"

    def reset_batch(self, context):
        self.k = 0

    def step_batch(self, batch):
        self.k += 1
        return np.full(batch.n, 1.0 if self.k % 2 else -1.0)


def _table(name="t", gt=3.0, hi=6.0):
    th = np.round(np.arange(0.0, hi + 1e-9, 0.1), 10)
    return SweepTable.from_arrays(
        th,
        0.5 + 0.4 * np.exp(-((th - gt) ** 2)),
        recording_id=name,
        baseline_m=0.1,
        f_px=500.0,
        ground_truth_deg=[gt],
    )


def test_no_divergence_past_zero_clip_and_count():
    """A controller that keeps diverging stays at 0 deg; every clipped move is counted."""
    r = replay(Constant(+2.5), [_table()], [[1.0]], config=ReplayConfig(stop_count=3))
    path = r.theta_deg[0, : r.steps[0] + 1]
    assert (path >= 0).all()
    np.testing.assert_allclose(path, [1.0, 0.0, 0.0, 0.0, 0.0])
    assert r.clipped[0, : r.steps[0]].all() and r.clipped_low[0, : r.steps[0]].all()
    np.testing.assert_allclose(r.applied_deg[0, :4], [1.0, 0.0, 0.0, 0.0])
    assert r.stopped[0]


def test_max_angle_and_per_step_limit():
    """Moves are limited per step and stop at the top of the sweep (or a lower max)."""
    cfg = ReplayConfig(limits=ServoLimits(max_step_deg=1.5, max_deg=5.0), max_steps=10)
    r = replay(Constant(-4.0), [_table()], [[0.5]], config=cfg)
    path = r.theta_deg[0, : r.steps[0] + 1]
    np.testing.assert_allclose(path[:5], [0.5, 2.0, 3.5, 5.0, 5.0])
    assert r.clipped[0, : r.steps[0]].all() and not r.clipped_low.any()
    r2 = replay(Constant(-100.0), [_table(hi=4.0)], [[0.5]])
    assert r2.final_deg()[0] == pytest.approx(4.0)


def test_stop_rule_and_budget():
    """Still for stop_count moves ends an episode; otherwise the budget does."""
    r = replay(Constant(0.01), [_table()], [[2.0]], config=ReplayConfig(stop_count=4))
    assert r.steps[0] == 4 and r.stopped[0]
    r = replay(Alternate(), [_table()], [[2.0]], config=ReplayConfig(max_steps=7))
    assert r.steps[0] == 7 and not r.stopped[0]
    np.testing.assert_allclose(r.theta_deg[0], [2, 1, 2, 1, 2, 1, 2, 1])


def test_nearest_and_linear_lookup():
    """Nearest takes the closest recorded angle; linear interpolates between neighbours."""
    t = SweepTable.from_arrays([0.0, 1.0, 2.0], [0.2, 0.6, 0.4], recording_id="x", baseline_m=0.1)
    c = Constant(0.0)
    replay(c, [t], [[0.7, 1.6]], config=ReplayConfig(max_steps=1, lookup="nearest"))
    np.testing.assert_allclose(c.seen[0][1], [0.6, 0.4])
    replay(c, [t], [[0.3, 1.5]], config=ReplayConfig(max_steps=1))  # linear is the default
    np.testing.assert_allclose(c.seen[0][1], [0.32, 0.5])
    replay(c, [t], [[0.3, 1.5]], config=ReplayConfig(max_steps=1, lookup="linear"))
    np.testing.assert_allclose(c.seen[0][1], [0.32, 0.5])
    # depth next to theta = 0 stays finite / inf as recorded, never NaN
    replay(c, [t], [[0.0, 0.2]], config=ReplayConfig(max_steps=1, lookup="linear"))
    assert np.isinf(c.seen[0][2][0]) and not np.isnan(c.seen[0][2]).any()


def test_lockstep_equals_one_by_one():
    """Many episodes of many sweeps in one batch give exactly the separate results."""
    tabs = [_table("a", 2.0), _table("b", 4.5)]
    starts = [start_angles_deg(t, 6, seed=3) for t in tabs]
    hc = HillClimbController(initial_step_deg=1.0, min_step_deg=0.05)
    together = replay(hc, tabs, starts)
    k = 0
    for t, s in zip(tabs, starts):
        for theta in s:
            alone = replay(hc, [t], [[theta]])
            n = alone.steps[0] + 1
            np.testing.assert_array_equal(together.theta_deg[k, :n], alone.theta_deg[0, :n])
            assert together.steps[k] == alone.steps[0]
            k += 1


def test_starts_are_seeded_per_episode():
    """Start i depends on (seed, recording, i) only: not on the number of starts."""
    t = _table("scene-1")
    a = start_angles_deg(t, 3, seed=7)
    b = start_angles_deg(t, 10, seed=7)
    np.testing.assert_array_equal(a, b[:3])
    assert not np.array_equal(start_angles_deg(t, 3, seed=8), a)
    assert not np.array_equal(start_angles_deg(_table("scene-2"), 3, seed=7), a)
    lim = start_angles_deg(t, 50, seed=7, limits=ServoLimits(max_deg=2.0))
    assert (lim >= 0).all() and (lim <= 2.0).all()


def test_noise_is_seeded_per_controller_and_episode():
    """ZNCC noise is reproducible and independent of the batch composition."""
    t = _table()
    cfg = ReplayConfig(zncc_noise=0.02)
    hc = HillClimbController()
    r1 = replay(hc, [t], [[1.0, 4.0]], config=cfg, seed=1)
    r2 = replay(hc, [t], [[1.0, 4.0]], config=cfg, seed=1)
    np.testing.assert_array_equal(r1.zncc, r2.zncc)
    r3 = replay(hc, [t], [[1.0, 4.0]], config=cfg, seed=2)
    assert not np.array_equal(r1.zncc, r3.zncc)
    # a longer-running third episode in the batch changes nothing for the first two,
    # including the ZNCC seen at their final angle
    walk = Constant(-0.3)  # verges until the end of the sweep, then stands still
    a = replay(walk, [t], [[1.0, 4.0]], config=cfg, seed=1)
    b = replay(walk, [t, _table("u", hi=12.0)], [[1.0, 4.0], [0.2]], config=cfg, seed=1)
    assert a.steps.max() < b.steps[2]
    np.testing.assert_array_equal(a.steps, b.steps[:2])
    w = a.zncc.shape[1]
    np.testing.assert_array_equal(a.zncc, b.zncc[:2, :w])
    np.testing.assert_array_equal(a.final_zncc(), b.final_zncc()[:2])


def test_bad_inputs_are_clear():
    """Starts outside the range, duplicate angles and NaN ZNCC are one-line errors."""
    with pytest.raises(FuzzytuneError, match="outside the reachable range"):
        replay(OracleController(), [_table()], [[7.0]])
    with pytest.raises(DatasetError, match="recorded twice"):
        SweepTable.from_arrays([0.0, 1.0, 1.0], [0.5, 0.6, 0.7])
    with pytest.raises(DatasetError, match="zncc has NaN"):
        SweepTable.from_arrays([0.0, 1.0], [0.5, np.nan])
    with pytest.raises(FuzzytuneError, match="lookup"):
        ReplayConfig(lookup="cubic")
    with pytest.raises(FuzzytuneError, match="outside the reachable range"):
        replay(OracleController(), [_table()], [[np.nan]])
    with pytest.raises(FuzzytuneError, match="max_steps must be an integer"):
        ReplayConfig(max_steps=2.5)
    with pytest.raises(FuzzytuneError, match="min_deg must be finite"):
        ServoLimits(min_deg=float("nan"))
    with pytest.raises(FuzzytuneError, match="max_deg must be finite"):
        ServoLimits(max_deg=float("inf"))


def test_sweep_recording_round_trip(tmp_path):
    """A sweep written with RecordingWriter loads into the same table (and is cached)."""
    from fuzzytune.recordings.format import RecordingWriter

    meta = _meta("sweep")
    th = np.round(np.arange(0.0, 3.01, 0.5), 6)
    z = 0.5 + 0.4 * np.exp(-((th - 2.0) ** 2))
    with RecordingWriter(tmp_path / "rec", meta) as w:
        for i, (a, zz) in enumerate(zip(th, z)):
            w.write_step(_row(i, a, zz))
    t = load_sweep_table(tmp_path / "rec")
    assert t.recording_id == "rec" and t.ground_truth_deg == (2.0,)
    np.testing.assert_allclose(t.theta_deg, th)
    np.testing.assert_allclose(t.zncc, z)
    assert t.f_px == 300.0 and t.baseline_m == 0.1 and np.isinf(t.depth_m[0])
    assert load_sweep_table(tmp_path / "rec") is t


def _meta(kind):
    cam = {"f_px": 300.0, "cx_px": 79.5, "cy_px": 59.5, "width_px": 160, "height_px": 120}
    return {
        "format": "fuzzytune-recording",
        "version": "1.0",
        "kind": kind,
        "head": {"baseline_m": 0.1, "cameras": {"left": cam, "right": dict(cam)}},
        "scene": {"name": "test"},
        "ground_truth": {"theta_deg": [2.0], "depth_m": [1.43]},
    }


def _row(i, theta, zncc):
    return {
        "step": i,
        "time_s": 0.1 * i,
        "theta_left_deg": theta,
        "theta_right_deg": theta,
        "command_step_deg": None,
        "applied_step_deg": None,
        "clipped": False,
        "zncc": zncc,
        "zncc_raw": 2 * zncc - 1,
        "depth_m": float("inf") if theta == 0 else 0.1 / (2 * np.tan(np.radians(theta))),
    }


def test_open_loop_against_a_run():
    """Open loop: the controller's step at each logged row vs logged and ideal steps."""
    steps = pd.DataFrame(
        {
            "step": [0, 1, 2],
            "theta_left_deg": [1.0, 3.0, 2.5],
            "theta_right_deg": [1.0, 3.0, 2.5],
            "zncc": [0.5, 0.7, 0.8],
            "command_step_deg": [np.nan, -2.0, 0.5],
            "applied_step_deg": [np.nan, -2.0, 0.25],
        }
    )
    out = open_loop(OracleController(target_deg=2.0), steps, ground_truth_deg=[2.0])
    np.testing.assert_allclose(out["controller_step_deg"], [-1.0, 1.0, 0.5])
    np.testing.assert_allclose(out["logged_step_deg"], [np.nan, -2.0, 0.5])
    np.testing.assert_allclose(out["applied_step_deg"], [np.nan, -2.0, 0.25])
    np.testing.assert_allclose(out["controller_error_deg"], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(out["ideal_step_deg"], [-1.0, 1.0, 0.5])
    assert out["same_direction"].tolist() == [1.0, 1.0, 1.0]
    hc = open_loop(HillClimbController(initial_step_deg=1.0), steps, ground_truth_deg=[2.0])
    # 0.5 first: verge -1; 0.7 better: keep -1; 0.8 better: keep -1
    np.testing.assert_allclose(hc["controller_step_deg"], [-1.0, -1.0, -1.0])
    assert hc["same_direction"].tolist() == [1.0, 0.0, 0.0]
    broken = steps.assign(theta_left_deg=[1.0, np.nan, 2.5])
    with pytest.raises(DatasetError, match="row 1 has no finite encoder angles"):
        open_loop(OracleController(target_deg=2.0), broken)


def test_frame_match_reproduces_the_recorded_column():
    """The match measured on the stored window/strip (fuzzytune.observation) agrees with the
    bundled sweep's logged disparity wherever both searches cover the true peak."""
    from fuzzytune.evaluation.sweep import load_tables
    from fuzzytune.recordings.catalog import bundled_dataset_dir

    path = bundled_dataset_dir() / "sweep-paper-320-person"  # equal focal lengths: same px
    logged = load_sweep_table(path)
    assert logged.has_disparity and not logged.has_match
    table = load_tables([path], with_disparity=True)[0]
    assert table.has_match
    inside = np.abs(logged.disparity_px) < 120  # inside the logged +-160 and the head's range
    # OpenCV's matchTemplate on differently cropped strips: equal to rounding (0.02 px)
    np.testing.assert_allclose(table.disparity_px[inside], logged.disparity_px[inside], atol=0.02)
    # the estimated target theta + disparity_deg is the ground truth, all along the sweep
    err = np.abs(table.theta_deg + table.disparity_deg - table.ground_truth_deg[0])
    assert np.median(err) < 0.06 and err.max() < 0.3


def test_open_loop_on_a_bundled_run():
    """Open loop on a bundled run recording: a row per logged step, ideal steps from gt."""
    from fuzzytune.recordings.catalog import open_dataset

    ds = open_dataset()
    name = ds.names(kind="run")[0]
    out = open_loop(HillClimbController(), ds[name].path)
    assert len(out) == len(ds.open(name).steps)
    assert np.isfinite(out["controller_step_deg"]).all()
    assert np.isfinite(out["ideal_step_deg"]).all()


def test_missing_online_measurements_come_from_frames_and_encoders(tmp_path):
    """A sweep logged without zncc/depth gets them from its frames and encoders."""
    from fuzzytune.recordings.format import RecordingWriter
    from fuzzytune.vision.zncc import central_window, zncc

    rng = np.random.default_rng(5)
    base = rng.integers(0, 255, size=(48, 96)).astype(np.uint8)
    meta = _meta("sweep")
    cam = {"f_px": 300.0, "cx_px": 47.5, "cy_px": 23.5, "width_px": 96, "height_px": 48}
    meta["head"]["cameras"] = {"left": cam, "right": dict(cam)}
    meta["frames"] = {"left": {"content": "full"}, "right": {"content": "full"}}
    meta["zncc"] = {"window_px": 16}
    thetas = [0.0, 0.5, 1.0, 1.5]
    want = []
    with RecordingWriter(tmp_path / "raw", meta) as w:
        for i, a in enumerate(thetas):
            right = np.roll(base, 2 * i, axis=1)
            want.append(
                zncc(central_window(base, 47.5, 23.5, 16), central_window(right, 47.5, 23.5, 16))
            )
            row = _row(i, a, 0.5)
            row.update(zncc=None, zncc_raw=None, depth_m=None)
            w.write_step(row, left=base, right=right)
    t = load_sweep_table(tmp_path / "raw")
    np.testing.assert_allclose(t.zncc, [r.index for r in want])
    np.testing.assert_allclose(t.zncc_raw, [r.r for r in want])
    assert np.isinf(t.depth_m[0])
    np.testing.assert_allclose(t.depth_m[1:], 0.1 / (2 * np.tan(np.radians(thetas[1:]))))


def test_return_to_start_on_the_zero_limit():
    """With on_min="return" a move past 0 deg sends the head back to its start (paper)."""
    cfg = ReplayConfig(limits=ServoLimits(on_min="return"), max_steps=3)
    r = replay(Constant(+2.5), [_table()], [[4.0]], config=cfg)
    np.testing.assert_allclose(r.theta_deg[0], [4.0, 1.5, 4.0, 1.5])
    assert r.clipped_low[0].tolist() == [False, True, False]
    with pytest.raises(FuzzytuneError, match="on_min"):
        ServoLimits(on_min="bounce")


def test_linear_lookup_interpolates_values_not_flags():
    """Linear lookup: disparity_deg / confidence interpolated, 0/1 flags from the nearer frame."""
    from fuzzytune.evaluation.replay import _Lookup

    t = SweepTable.from_arrays(
        [0.0, 1.0, 2.0],
        [0.5, 0.7, 0.9],
        disparity_deg=[2.0, 1.0, 0.0],
        match_confidence=[0.2, 0.6, 1.0],
        match_at_limit=[1.0, 0.0, 0.0],
    )
    assert t.has_match
    out = _Lookup([t], "linear")(np.array([0, 0]), np.array([0.25, 0.75]))
    np.testing.assert_allclose(out["disparity_deg"], [1.75, 1.25])
    np.testing.assert_allclose(out["match_confidence"], [0.3, 0.5])
    np.testing.assert_array_equal(out["match_at_limit"], [1.0, 0.0])
    with pytest.raises(DatasetError, match="unknown column"):
        SweepTable.from_arrays([0.0, 1.0], [0.5, 0.6], match_quality=[1, 2])
