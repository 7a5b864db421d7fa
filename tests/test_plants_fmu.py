"""FMU plants (fuzzytune.plants.fmu) on a real FMI 2.0 co-simulation FMU built here.

tests/data/fmu/ holds the C source and model description of a water tank FMU (the same plant
as fuzzytune.plants.tank). The module fixture compiles it with gcc against the FMI 2 headers
FMPy ships and zips it into a .fmu (binaries/linux64/tank.so + modelDescription.xml); the tests
drive it through FmuPlant and make_plant("fmu:PATH") and compare it with the python-control tank.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fuzzytune.errors import PlantError
from fuzzytune.evaluation.generic import FuzzyPolicy
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.plants.base import run_episode
from fuzzytune.plants.fmu import FmuPlant
from fuzzytune.plants.lti import ControlPlant
from fuzzytune.plants.specs import make_plant
from fuzzytune.plants.tank import INFLOW_M3_S, OUTFLOW, tank_system

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "tests" / "data" / "fmu"
OBS = ("level", "rate", "error", "setpoint", "h", "valve_opening")


def _zip(path: Path, members: dict[str, bytes | Path]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            if isinstance(data, Path):
                z.write(data, name)
            else:
                z.writestr(name, data)
    return path


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    """(tank.fmu, the compiled .so, the build folder)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: cannot build the test FMU from tests/data/fmu/tank.c")
    import fmpy

    include = Path(fmpy.__file__).parent / "c-code"
    out = tmp_path_factory.mktemp("fmu")
    so = out / "tank.so"
    subprocess.run(
        [gcc, "-shared", "-fPIC", "-O2", f"-I{include}", str(SRC / "tank.c"), "-lm", "-o", str(so)],
        check=True,
        capture_output=True,
    )
    fmu = _zip(
        out / "tank.fmu",
        {"modelDescription.xml": SRC / "modelDescription.xml", "binaries/linux64/tank.so": so},
    )
    return fmu, so, out


@pytest.fixture(scope="module")
def fmu(build):
    return build[0]


def test_names_and_experiment(fmu):
    """Inputs are the actions, outputs the observations; the default experiment sets dt and
    the episode length; options override them."""
    plant = make_plant(f"fmu:{fmu}")
    assert isinstance(plant, FmuPlant)
    assert plant.observation_names == OBS
    assert plant.action_names == ("valve",)
    assert plant.dt_s == 0.5 and plant.max_steps == 120  # stepSize 0.5, stopTime 60
    other = make_plant(f"fmu:{fmu}?dt_s=0.25&max_steps=7")
    assert other.dt_s == 0.25 and other.max_steps == 7
    assert run_episode(other, lambda obs: {"valve": 0.0}, 0).metrics["steps"] == 7


def test_reset_step_and_parameters(fmu):
    """Seed 0 starts from h0 at the equilibrium opening (so the level holds); parameters are
    set before initialisation; a step moves the level the way the valve says."""
    plant = FmuPlant(fmu, parameters={"h0": 0.64, "sp": 1.2})
    obs = plant.reset(0)
    assert obs["h"] == pytest.approx(0.64, abs=1e-15)
    assert obs["setpoint"] == 1.2 and obs["error"] == obs["level"] == pytest.approx(1.2 - 0.64)
    assert obs["valve_opening"] == pytest.approx(OUTFLOW * 0.8 / INFLOW_M3_S)
    assert obs["rate"] == pytest.approx(0.0, abs=1e-15)
    held, _ = plant.step({"valve": 0.0})
    assert held["h"] == pytest.approx(0.64, abs=1e-12)
    up, done = plant.step({"valve": 0.5})
    assert not done and up["h"] > 0.64 and up["rate"] > 0
    assert up["valve_opening"] == pytest.approx(obs["valve_opening"] + 0.25, abs=1e-12)
    # reset re-initialises the instance: the same start again
    assert plant.reset(0) == obs
    plant.close()


def test_seeded_episodes_are_reproducible(fmu):
    """The seed parameter draws the start level: the same seed gives the same episode, in the
    same instance or a new one; other seeds other starts."""
    rb = load_rulebase(ROOT / "rulebases" / "tank.toml")
    a = FmuPlant(fmu, max_steps=12)
    e1 = run_episode(a, FuzzyPolicy(rb), 7, keep=True)
    run_episode(a, FuzzyPolicy(rb), 8)
    e2 = run_episode(a, FuzzyPolicy(rb), 7, keep=True)
    e3 = run_episode(FmuPlant(fmu, max_steps=12), FuzzyPolicy(rb), 7, keep=True)
    for other in (e2, e3):
        assert other.metrics == e1.metrics
        for name in OBS:
            np.testing.assert_array_equal(other.observations[name], e1.observations[name])
    starts = {float(a.reset(s)["h"]) for s in range(1, 11)}
    assert len(starts) == 10 and all(0.4 <= h < 1.6 for h in starts)
    # the fuzzy controller fills or drains toward the setpoint (untuned, the 3 x 3 table opens
    # slowly where the level is low and still: seed 7 goes from 0.55 to 0.29 m off in 6 s)
    err = np.abs(e1.observations["error"])
    assert err[-1] < 0.6 * err[0]


def _python_control_run(h0: float, u: np.ndarray, substeps: int) -> np.ndarray:
    v0 = OUTFLOW * np.sqrt(h0) / INFLOW_M3_S
    plant = ControlPlant(tank_system(), [h0, v0], dt_s=0.5, max_steps=u.size, substeps=substeps)
    rows = [list(plant.reset(0).values())]
    for value in u:
        y, _ = plant.step({"valve": float(value)})
        rows.append([y["h"], y["valve_opening"], y["rate"]])
    return np.array(rows)


def _fmu_run(plant: FmuPlant, seed: int, u: np.ndarray) -> np.ndarray:
    obs = plant.reset(seed)
    rows = [[obs["h"], obs["valve_opening"], obs["rate"]]]
    for value in u:
        obs, _ = plant.step({"valve": float(value)})
        rows.append([obs["h"], obs["valve_opening"], obs["rate"]])
    return np.array(rows)


def test_agrees_with_the_python_control_tank(fmu):
    """The same inputs (valve rates past the +-1 limit and into both stops included) give the
    same trajectory as fuzzytune.plants.tank: to round-off with the FMU's integrator (RK4 at
    0.01 s = 50 substeps of a 0.5 s period). With the tank plant's own 2 substeps the levels
    agree within 1e-6 m while the valve stays off its stops; once it drives into them they
    differ by up to 0.1 m (measured 0.025 and 0.079 m: the stop is a jump of dv/dt inside a
    0.25 s RK4 step, an O(step) error), and that difference shrinks with finer substeps."""
    rng = np.random.default_rng(1)
    u = np.r_[rng.uniform(-0.4, 0.4, 30), np.full(6, 2.0), np.full(8, -1.5), rng.normal(0, 0.2, 26)]
    plant = FmuPlant(fmu)
    for seed in (3, 11):
        got = _fmu_run(plant, seed, u)
        h0 = got[0, 0]
        assert got[:, 1].max() == 1.0 and got[:, 1].min() == 0.0  # both stops reached
        fine = _python_control_run(h0, u, substeps=50)
        np.testing.assert_allclose(got, fine, rtol=0, atol=1e-9)
        coarse = _python_control_run(h0, u, substeps=2)
        dh = np.abs(got[:, 0] - coarse[:, 0])
        assert dh[:31].max() < 1e-6
        assert dh.max() < 0.1
        finer = _python_control_run(h0, u, substeps=10)
        assert np.abs(got[:, 0] - finer[:, 0]).max() < dh.max()


def test_closed_loop_metrics_match_python_control(fmu):
    """tank.toml closed on the FMU and on the python-control system (same start, setpoint and
    integrator step): the same IAE to round-off."""
    rb = load_rulebase(ROOT / "rulebases" / "tank.toml")
    plant = FmuPlant(fmu, parameters={"h0": 0.5, "sp": 1.4}, max_steps=60)
    ep = run_episode(plant, FuzzyPolicy(rb), 0)

    class Wrapped:
        observation_names = OBS
        action_names = ("valve",)
        dt_s = 0.5
        max_steps = 60

        def __init__(self) -> None:
            v0 = OUTFLOW * np.sqrt(0.5) / INFLOW_M3_S
            self.sys = ControlPlant(tank_system(), [0.5, v0], dt_s=0.5, max_steps=60, substeps=50)

        def _obs(self, y):
            e = 1.4 - y["h"]
            return {"level": e, "rate": y["rate"], "error": e, "setpoint": 1.4, **y}

        def reset(self, seed):
            return self._obs(self.sys.reset(seed))

        def step(self, actions):
            y, _ = self.sys.step(actions)
            return self._obs(y), False

    ref = run_episode(Wrapped(), FuzzyPolicy(rb), 0)
    assert ep.metrics["steps"] == ref.metrics["steps"] == 60
    for m in ("iae", "itae", "overshoot"):
        assert ep.metrics[m] == pytest.approx(ref.metrics[m], rel=1e-9, abs=1e-12)
    assert ep.metrics["iae"] < 0.9 * 60 * 0.5  # it reached the setpoint, not held 0.9 m off


def _one_line(err: pytest.ExceptionInfo, *parts: str) -> None:
    msg = str(err.value)
    assert "\n" not in msg and "Traceback" not in msg, msg
    for p in parts:
        assert p in msg, msg


def test_bad_fmu_files_are_one_line_errors(build, tmp_path):
    """Missing files, non-zip files, archives without a model description, FMI versions or
    kinds the adapter does not run, unknown parameters and missing actions: one PlantError line
    naming the file."""
    fmu, so, _ = build
    md = (SRC / "modelDescription.xml").read_text()
    with pytest.raises(PlantError) as err:
        make_plant(f"fmu:{tmp_path / 'absent.fmu'}")
    _one_line(err, "absent.fmu", "no such FMU file")
    text = tmp_path / "text.fmu"
    text.write_text("not a zip\n")
    with pytest.raises(PlantError) as err:
        FmuPlant(text)
    _one_line(err, "text.fmu", "not a readable FMU")
    empty = _zip(tmp_path / "empty.fmu", {"binaries/linux64/tank.so": so})
    with pytest.raises(PlantError) as err:
        FmuPlant(empty)
    _one_line(err, "empty.fmu", "not a readable FMU")
    broken = _zip(tmp_path / "broken.fmu", {"modelDescription.xml": md[:400]})
    with pytest.raises(PlantError) as err:
        FmuPlant(broken)
    _one_line(err, "broken.fmu", "not a readable FMU")
    me = md.replace("<CoSimulation", "<ModelExchange").replace(
        'canHandleVariableCommunicationStepSize="true"', ""
    )
    me_fmu = _zip(tmp_path / "me.fmu", {"modelDescription.xml": me})
    with pytest.raises(PlantError) as err:
        FmuPlant(me_fmu)
    _one_line(err, "me.fmu", "FMI 2.0 co-simulation")
    with pytest.raises(PlantError) as err:
        FmuPlant(fmu, parameters={"volume": 3.0})
    _one_line(err, "tank.fmu", "'volume'")
    plant = FmuPlant(fmu)
    plant.reset(0)
    with pytest.raises(PlantError) as err:
        plant.step({"flow": 0.1})
    _one_line(err, "tank.fmu", "'valve'")
    plant.close()
