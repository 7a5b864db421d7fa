"""Plants: the protocol's metrics by hand, python-control integration against exact solutions,
the tank's physics, gymnasium episodes seeded one by one, specs and their one-line errors."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from fuzzytune.errors import PlantError
from fuzzytune.plants import make_plant, run_episode
from fuzzytune.plants.base import error_metrics
from fuzzytune.plants.lti import ControlPlant, nonlinear_system
from fuzzytune.plants.tank import INFLOW_M3_S, OUTFLOW, TANK_AREA_M2, TankPlant


def test_error_metrics_by_hand():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    e = np.array([1.0, 0.5, 0.0, -0.2, 0.0])
    sp = np.ones(5)
    m = error_metrics(t, e, sp)
    # trapezoids of |e|: (1 + .5)/2 + (.5 + 0)/2 + (0 + .2)/2 + (.2 + 0)/2
    assert m["iae"] == pytest.approx(0.75 + 0.25 + 0.1 + 0.1)
    # t |e|: (0 + .5)/2 + (.5 + 0)/2 + (0 + .6)/2 + (.6 + 0)/2
    assert m["itae"] == pytest.approx(0.25 + 0.25 + 0.3 + 0.3)
    assert m["overshoot"] == pytest.approx(0.2)  # past zero by 0.2 of a step of 1
    assert m["settling_time_s"] == pytest.approx(4.0)  # |e| > 2 % until the last sample


def _first_order(tau_s: float):
    return nonlinear_system(
        lambda t, x, u, p: [(-x[0] + u[0]) / p["tau"]],
        lambda t, x, u, p: [x[0]],
        states=["x"],
        inputs=["u"],
        outputs=["y"],
        params={"tau": tau_s},
    )


def test_control_plant_integrates_a_first_order_lag_exactly_enough():
    plant = ControlPlant(_first_order(2.0), [0.0], dt_s=0.1, max_steps=50, substeps=2)
    assert plant.observation_names == ("y",) and plant.action_names == ("u",)
    plant.reset(0)
    for k in range(1, 31):
        y = plant.step({"u": 1.0})[0]["y"]
        # step response 1 - exp(-t / tau); RK4 error ~ (h / tau)^4 per step
        assert y == pytest.approx(1.0 - math.exp(-0.1 * k / 2.0), abs=1e-8)


def test_control_plant_discrete_system_advances_one_update_per_step():
    sys_d = nonlinear_system(
        lambda t, x, u, p: [0.5 * x[0] + u[0]],
        lambda t, x, u, p: [x[0]],
        states=["x"],
        inputs=["u"],
        outputs=["y"],
        dt=1,
    )
    plant = ControlPlant(sys_d, [8.0], dt_s=1.0, max_steps=5)
    assert plant.reset(0)["y"] == 8.0
    assert [plant.step({"u": 1.0})[0]["y"] for _ in range(3)] == [5.0, 3.5, 2.75]


def test_tank_holds_its_equilibrium_and_balances_mass():
    tank = TankPlant(levels_m=(1.0, 1.0), n_steps=1, hold_s=10.0, dt_s=0.5)
    obs = tank.reset(0)
    assert obs["h"] == pytest.approx(1.0)
    assert obs["valve_opening"] == pytest.approx(OUTFLOW / INFLOW_M3_S)
    for _ in range(10):
        obs, _ = tank.step({"valve": 0.0})
    assert obs["h"] == pytest.approx(1.0, abs=1e-12) and obs["rate"] == pytest.approx(
        0.0, abs=1e-12
    )
    # valve shut: A dh/dt = -a sqrt(h)  =>  sqrt(h) = sqrt(h0) - a t / (2 A)
    tank.reset(0)
    tank._sys.x = [1.0, 0.0]
    for _ in range(8):
        obs, _ = tank.step({"valve": 0.0})
    want = (1.0 - OUTFLOW * 4.0 / (2 * TANK_AREA_M2)) ** 2
    assert obs["h"] == pytest.approx(want, rel=1e-6)


def test_tank_valve_stops_and_rate_limit():
    tank = TankPlant(n_steps=1, hold_s=20.0)
    tank.reset(3)
    for _ in range(10):
        obs, _ = tank.step({"valve": 50.0})  # limited to 1/s, opening stops at 1
    assert obs["valve_opening"] == pytest.approx(1.0)
    for _ in range(10):
        obs, _ = tank.step({"valve": -50.0})
    assert obs["valve_opening"] == pytest.approx(0.0)


def test_episodes_are_seeded_one_by_one():
    tank = make_plant("tank?n_steps=2&hold_s=5")

    def hold(obs):
        return {"valve": 0.3 * obs["error"]}

    a = run_episode(tank, hold, 7)
    run_episode(tank, hold, 8)
    b = run_episode(tank, hold, 7)
    assert a.metrics == b.metrics
    assert run_episode(tank, hold, 9).metrics != a.metrics


def test_gymnasium_mountain_car_is_reproducible_per_seed():
    pytest.importorskip("gymnasium")
    plant = make_plant("gymnasium:MountainCarContinuous-v0")
    assert plant.observation_names == ("position", "velocity", "reward")
    assert plant.action_names == ("force",)

    def pump(obs):
        return {"force": 0.5 if obs["velocity"] > 0 else -0.5}

    a = run_episode(plant, pump, 11, max_steps=60, keep=True)
    b = run_episode(plant, pump, 11, max_steps=60, keep=True)
    assert np.array_equal(a.observations["position"], b.observations["position"])
    # reward: -0.1 * force^2 per step while the flag is not reached
    assert a.metrics["return"] == pytest.approx(-0.1 * 0.25 * 60, abs=1e-6)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("", r"--plant: expected a plant spec"),
        ("robot:x", r"unknown plant kind 'robot'"),
        ("gymnasium:", r"gymnasium needs a target"),
        ("tank?depth", r"option 'depth' is not key=value"),
        ("tank?depth=3", r"--plant tank\?depth=3: .*depth"),
        ("python:no_such_module_xyz:make", r"cannot import 'no_such_module_xyz'"),
        ("fmu:/nonexistent.fmu", r"/nonexistent\.fmu: no such FMU file"),
        ("gymnasium:NoSuchEnv-v9", r"gymnasium:NoSuchEnv-v9: cannot make the environment"),
    ],
)
def test_bad_plant_specs_are_one_line(spec, message):
    with pytest.raises(PlantError, match=message) as info:
        make_plant(spec)
    assert "\n" not in str(info.value)


def test_python_callable_plant(tmp_path, monkeypatch):
    (tmp_path / "myplant.py").write_text(
        "from fuzzytune.plants.tank import TankPlant\n"
        "def make(hold_s=5.0):\n"
        "    return TankPlant(n_steps=1, hold_s=hold_s)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    plant = make_plant("python:myplant:make?hold_s=2")
    assert plant.max_steps == 4
    sys.modules.pop("myplant", None)


def test_a_diverging_plant_is_named():
    unstable = nonlinear_system(
        lambda t, x, u, p: [x[0] * x[0]],
        lambda t, x, u, p: [x[0]],
        states=["x"],
        inputs=["u"],
        outputs=["y"],
    )
    plant = ControlPlant(unstable, [10.0], dt_s=1.0, max_steps=20, name="blow-up")
    with pytest.raises(PlantError, match="blow-up"):
        run_episode(plant, lambda obs: {"u": 0.0}, 0, where="blow-up")


def test_velocity_pid_by_hand():
    from fuzzytune.plants.tank import PidController

    pid = PidController(0.5, 0.5, 0.1, dt_s=0.5)
    out = [pid({"error": e})["valve"] for e in (1.0, 1.0, 0.5)]
    # valve = kp de/dt + ki e + kd d2e/dt2: de/dt = 0, 0, -1; d2e/dt2 = 0, 0, -2
    assert out == pytest.approx([0.5, 0.5, 0.5 * -1.0 + 0.5 * 0.5 + 0.1 * -2.0])
    assert PidController(100.0, 0.0, 0.0, dt_s=0.5)({"error": 1.0})["valve"] == 0.0
    pid.reset()
    assert pid({"error": 3.0})["valve"] == 1.0  # the valve's rate limit


def test_tank_rule_file_is_fuzzylite_import_with_its_documented_edits():
    """rulebases/tank.toml is fuzzylite's tank.fll as `fuzzytune import` reads it, but for the
    two edits its comments name: the output default (0, not nan) and the rules (the 3 x 3
    table of a fuzzy PI: each rule's output rank is its level rank plus its rate rank), which
    keep the import's last two rules and its first three with 'rate is none'."""
    from dataclasses import replace
    from pathlib import Path

    from fuzzytune.formats.fll import fll_to_toml
    from fuzzytune.formats.toml import load_rulebase, loads_rulebase

    root = Path(__file__).resolve().parents[1]
    fll = loads_rulebase(
        fll_to_toml(root / "tests/data/corpus/fuzzylite-6.0/mamdani/matlab/tank.fll")
    )
    rb = load_rulebase(root / "rulebases/tank.toml")
    assert rb.inputs == fll.inputs
    # the one other difference: 1001 centroid points here, the FLL's "Centroid 200" 201 (a
    # finer integration of the same centroid; not one of the edits the comments name)
    assert replace(rb.methods, resolution=fll.methods.resolution) == fll.methods
    (out,), (out_fll,) = rb.outputs, fll.outputs
    assert out.terms == out_fll.terms and out.range == out_fll.range
    assert out.default == 0.0 and (out_fll.default is None or math.isnan(out_fll.default))
    rank_level = {"high": -1, "okay": 0, "low": 1}
    rank_rate = {"positive": -1, "none": 0, "negative": 1}  # falling: open more
    rank_valve = {"close_fast": -2, "close_slow": -1, "no_change": 0, "open_slow": 1}
    rank_valve["open_fast"] = 2

    def cells(base):
        got = {}
        for rule in base.rules:
            terms = dict(_antecedent_terms(rule.antecedent))
            got[(terms["level"], terms.get("rate"))] = dict(rule.consequents)["valve"]
        return got

    table = cells(rb)
    assert len(table) == len(rb.rules) == 9
    for (lv, rt), v in table.items():
        assert rank_valve[v] == rank_level[lv] + rank_rate[rt]
    imported = cells(fll)
    assert len(imported) == 5
    for (lv, rt), v in imported.items():
        if rt is not None:
            assert table[(lv, rt)] == v  # kept as imported
        else:  # "level is X" alone: now "and rate is none"; low/high then move slowly
            assert (lv, "none") in table


def _antecedent_terms(expr):
    """(variable, term) pairs of an antecedent made of 'and'-ed propositions."""
    from fuzzytune.rulebase.model import And, Is

    if isinstance(expr, Is):
        return [(expr.variable, expr.term)]
    assert isinstance(expr, And)
    return [pair for item in expr.items for pair in _antecedent_terms(item)]


def test_tank_spec_keeps_the_valve_still_at_the_setpoint():
    """Every candidate of tank.tune.toml is antisymmetric about the setpoint: the valve rate
    is exactly 0 at (level 0, rate 0) and f(-e, -r) = -f(e, r) (a velocity-form controller
    with an output at the setpoint would drift to a steady error); checked on random vectors
    of the spec's box, decoded as the tuner decodes them."""
    from pathlib import Path

    from fuzzytune.evaluation._params import ParamMap, load_tune_spec
    from fuzzytune.evaluation.generic import FuzzyPolicy
    from fuzzytune.formats.toml import load_rulebase

    root = Path(__file__).resolve().parents[1]
    rb = load_rulebase(root / "rulebases/tank.toml")
    pmap = ParamMap(rb, load_tune_spec(root / "rulebases/tank.tune.toml"))
    # the file as imported is not: its slow terms are -0.5 and +0.3 (the spec mirrors them)
    raw = FuzzyPolicy(rb)
    assert (
        abs(
            raw({"level": 0.3, "rate": -0.04})["valve"]
            + raw({"level": -0.3, "rate": 0.04})["valve"]
        )
        > 0.01
    )
    box = np.array(pmap.bounds, dtype=float)
    rng = np.random.default_rng(0)
    for x in [pmap.x0, *rng.uniform(box[:, 0], box[:, 1], (6, box.shape[0]))]:
        policy = FuzzyPolicy(pmap.decode(x))
        assert policy({"level": 0.0, "rate": 0.0})["valve"] == pytest.approx(0.0, abs=1e-9)
        for e, r in ((0.05, 0.01), (0.3, -0.04), (-0.02, 0.08)):
            up = policy({"level": e, "rate": r})["valve"]
            down = policy({"level": -e, "rate": -r})["valve"]
            assert down == pytest.approx(-up, abs=1e-9)
