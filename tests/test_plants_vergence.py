"""The vergence plants: the sweep replay (``replay:``) and the simulated head (``stereo-head``).

* replay: the generic sweep on the replay plant gives the numbers and the ranking of today's
  ``sweep --recordings`` on the same episodes (datasets/vergence-small);
* stereo-head: seeded episodes, a target that moves in depth as declared, the metrics of a
  hand-checked trajectory, and ``sweep``/``tune`` on it.
"""

from __future__ import annotations

import numpy as np
import pytest

from fuzzytune.errors import PlantError
from fuzzytune.evaluation import generic
from fuzzytune.evaluation._params import FreeParam, TuneSpec
from fuzzytune.evaluation.sweep import summarize, sweep
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.plants import make_plant, run_episode
from fuzzytune.resources import example_path

SMALL = example_path("datasets/vergence-small")
RULES = example_path("rulebases/vergence-disparity.toml")
COMBOS = [("max", "centroid"), ("sum", "mom"), ("min", "som")]
REPLAY_COMBOS = [("max", "centroid"), ("min", "som")]


@pytest.fixture(scope="module")
def rb():
    return load_rulebase(RULES)


def test_replay_plant_reproduces_the_sweep(rb):
    """Same episodes (2 starts on each test sweep), same summaries, same order."""
    starts = 1
    df = sweep(
        rb,
        SMALL,
        split="test",
        starts=starts,
        baselines=False,
        scheduler="serial",
        progress=False,
        aggregations=["max", "min"],
        defuzzifications=["centroid", "som"],
    )
    ref = summarize(df)
    ref = ref[[(a, d) in REPLAY_COMBOS for a, d in zip(ref.aggregation, ref.defuzzification)]]
    got = generic.sweep_plant(
        rb, f"replay:{SMALL}", episodes=2 * starts, combinations=REPLAY_COMBOS
    )
    assert list(zip(got.aggregation, got.defuzzification)) == list(
        zip(ref.aggregation, ref.defuzzification)
    )
    for col in (
        "episodes",
        "success_rate",
        "iters_1px_median",
        "final_error_px_median",
        "steps_median",
        "false_fixation_rate",
        "travel_deg_median",
    ):
        np.testing.assert_allclose(
            got[col].to_numpy(float),
            ref[col].to_numpy(float),
            rtol=1e-12,
            equal_nan=True,
            err_msg=col,
        )
    assert got["success_rate"].iloc[0] > got["success_rate"].iloc[-1]  # a real ranking


def test_replay_plant_episodes_follow_the_split(rb):
    plant = generic.bound_plant(f"replay:{SMALL}", rb)
    test, train = plant.episode_seeds("test", 5), plant.episode_seeds("train", 5)
    splits = [t.split for t in plant.tables]
    assert {splits[s % len(splits)] for s in test} == {"test"}
    assert {splits[s % len(splits)] for s in train} == {"train"}
    assert len(set(test)) == 5 and not set(test) & set(train)
    with pytest.raises(PlantError, match="no such recording"):
        make_plant("replay:/nonexistent/folder")


def _ideal(obs):
    """The ideal step on the match: ``-disparity_deg`` (fuzzytune.control.features)."""
    return {"step": -obs["disparity_deg"]}


HEAD = "stereo-head?match=1&amplitude_m=0.25&period_s=2&max_steps=12&near_m=0.6&far_m=1.6"


def test_stereo_head_moving_target_and_metrics():
    plant = make_plant(HEAD)
    a = run_episode(plant, _ideal, 7, keep=True)
    # the target's depth follows z0 + A sin(2 pi t / T + phase), inside [near_m, far_m]
    z = np.array([plant._depth_m(k * plant.dt_s) for k in range(13)])
    assert z.min() >= 0.6 and z.max() <= 1.6 and np.ptp(z) > 0.3
    assert plant._rig.planes[-1].centre_m[2] == pytest.approx(z[12])
    # the residual disparity, by hand: (f_l + f_r) tan(theta - atan(b / 2 z))
    theta = np.r_[a.observations["theta_deg"]]
    e = 640.0 * np.tan(np.radians(theta - np.degrees(np.arctan(0.06 / z))))
    m = a.metrics
    assert m["steps"] == 12 and m["final_error_px"] == pytest.approx(abs(e[-1]))
    ok = np.abs(e) <= 1.0
    assert m["within_1px"] == pytest.approx(ok.mean())
    first = int(np.argmax(ok))
    assert ok.any() and m["iters_1px"] == first
    assert m["pursuit_error_px"] == pytest.approx(np.abs(e[first:]).mean())
    # the ideal step fixates where the target was; the next image sees it moved on (about
    # 0.2 deg a frame here): pursuit lags by a pixel or two, never by much more
    assert 0.2 < m["pursuit_error_px"] < 3
    b = run_episode(make_plant(HEAD), _ideal, 7)
    assert b.metrics == pytest.approx(a.metrics, nan_ok=True)  # seeded: the same episode


def test_stereo_head_sweep_and_tune(rb):
    spec = "stereo-head?amplitude_m=0.2&period_s=3&max_steps=6&width_px=160&height_px=120&f_px=160"
    df = generic.sweep_plant(rb, spec, episodes=2, combinations=COMBOS)
    assert list(df["rank"]) == [1, 2, 3]
    w = df["within_1px"].to_numpy()
    assert (np.diff(w) <= 0).all() and w[0] > 0  # ranked by the share within 1 px
    # tune: one gain (the step's), maximising the share within 1 px on one train episode
    gain = TuneSpec(free=(FreeParam("outputs.step.scale", (0.5, 2.0)),))
    res = generic.tune_on(
        rb,
        plant=spec,
        spec=gain,
        maxiter=1,
        popsize=2,
        train_episodes=1,
        test_episodes=1,
        progress=False,
    )
    assert res.result.fun <= res.result.fun_initial  # -within_1px, minimised
    t = res.table.set_index(["controller", "split"])
    assert {"within_1px", "pursuit_error_px"} <= set(t.columns)
    with pytest.raises(PlantError, match="amplitude_m"):
        make_plant("stereo-head?amplitude_m=2")


@pytest.mark.parametrize("spec", [f"replay:{SMALL}", HEAD], ids=["replay", "stereo-head"])
def test_a_missing_or_non_finite_step_is_one_line(rb, spec):
    """Both vergence plants take the controller's step through one check: a missing action
    and a step that is not finite are one PlantError line naming the plant."""
    plant = generic.bound_plant(spec, rb)
    plant.reset(plant.episode_seeds("test", 1)[0] if spec.startswith("replay") else 0)
    with pytest.raises(PlantError, match=r"no action 'step' \(the vergence step, deg\); got u"):
        plant.step({"u": 0.1})
    with pytest.raises(PlantError, match=r"the step is nan$"):
        plant.step({"step": float("nan")})
