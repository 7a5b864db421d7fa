"""Any controller: sweep and tune a rule file on a CSV log (imitation) or a plant (closed loop),
export it and run it from the frozen runtime."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fuzzytune.engines.fast import FastEngine
from fuzzytune.evaluation import generic
from fuzzytune.formats.toml import load_rulebase, loads_rulebase
from fuzzytune.rulebase.model import Term
from fuzzytune.tabular import load_log

ROOT = Path(__file__).resolve().parents[1]

OPERATOR = """
name = "operator"

[methods]
and = "prod"
implication = "prod"
aggregation = "sum"
defuzzification = "centroid"

[inputs.error]
range = [-1.0, 1.0]
[inputs.error.terms]
neg = { kind = "trap", a = -1.0, b = -1.0, c = -0.6, d = 0.0 }
zero = { kind = "tri", a = -0.6, b = 0.0, c = 0.6 }
pos = { kind = "trap", a = 0.0, b = 0.6, c = 1.0, d = 1.0 }

[inputs.rate]
range = [-1.0, 1.0]
[inputs.rate.terms]
falling = { kind = "trap", a = -1.0, b = -1.0, c = -0.5, d = 0.5 }
rising = { kind = "trap", a = -0.5, b = 0.5, c = 1.0, d = 1.0 }

[outputs.u]
range = [-3.0, 3.0]
default = 0.0
[outputs.u.terms]
{terms}

[rules]
list = [
  "if error is neg and rate is falling then u is t1",
  "if error is neg and rate is rising then u is t2",
  "if error is zero and rate is falling then u is t3",
  "if error is zero and rate is rising then u is t4",
  "if error is pos and rate is falling then u is t5",
  "if error is pos and rate is rising then u is t6",
]
"""


def _terms(centres):
    return "\n".join(
        f't{i + 1} = {{ kind = "tri", a = {c - 0.4!r}, b = {c!r}, c = {c + 0.4!r} }}'
        for i, c in enumerate(centres)
    )


def _rulebase(centres):
    return loads_rulebase(OPERATOR.replace("{terms}", _terms(centres)))


TRUE_CENTRES = [-2.0, -1.2, -0.5, 0.4, 1.1, 2.2]


@pytest.fixture(scope="module")
def operator_log(tmp_path_factory):
    """An operator's log: 12 episodes of (error, its rate) and the operator's action, which is
    the 'true' rule base plus noise."""
    tmp = tmp_path_factory.mktemp("log")
    truth = FastEngine(_rulebase(TRUE_CENTRES))
    rng = np.random.default_rng(5)
    lines = ["episode,t_s,error,action"]
    for ep in range(12):
        e = rng.uniform(-1, 1) * np.cos(np.linspace(0, 3, 25) + rng.uniform(0, 6))
        for k, x in enumerate(e):
            lines.append(f"run{ep},{0.1 * k},{float(x)!r},nan")
    text = "\n".join(lines) + "\n"
    (tmp / "ops.csv").write_text(text)
    desc = tmp / "ops.data.toml"
    desc.write_text(
        '[data]\nfiles = ["ops.csv"]\nepisode = "episode"\ntime = "t_s"\ndropna = false\n'
        '[inputs]\nerror = "error"\nrate = { column = "error", op = "rate" }\n'
        '[targets]\nu = "action"\n'
        '[split]\nmethod = "fraction"\nfraction = 0.5\nseed = 1\n'
    )
    # the operator's actions: the true rule base on the derived inputs, plus noise
    d = load_log(desc, targets=())
    X = d.X.copy()
    X[:, 1] = np.clip(X[:, 1], -1, 1)
    u = truth.evaluate_array(X)[:, 0] + rng.normal(0, 0.02, d.n)
    rows = text.splitlines()
    rows = [rows[0]] + [r.rsplit(",", 1)[0] + f",{float(v)!r}" for r, v in zip(rows[1:], u)]
    (tmp / "ops.csv").write_text("\n".join(rows) + "\n")
    return desc


def test_least_squares_recovers_the_true_term_centres(operator_log):
    d = load_log(operator_log).part("train")
    start = _rulebase([c + 0.3 * (-1) ** i for i, c in enumerate(TRUE_CENTRES)])
    fitted = generic.least_squares_consequents(start, d)
    got = sorted(t.params["b"] for t in fitted.outputs[0].terms)
    assert got == pytest.approx(sorted(TRUE_CENTRES), abs=0.05)  # noise 0.02 on the actions
    obj = generic.DataObjective(d)
    assert obj(fitted) < 0.03 < obj(start)


def test_sweep_ranks_every_combination_and_the_baselines(operator_log):
    rb = _rulebase([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    df = generic.sweep_data(rb, operator_log)
    assert len(df) == 22 and df["rank"].tolist() == list(range(1, 23))
    assert {"linear regression", "train mean"} <= set(df["controller"])
    assert df["rmse"].is_monotonic_increasing
    # one row checked against the engine and numpy directly
    test = load_log(operator_log).part("test")
    y = FastEngine(rb, aggregation="max", defuzzification="bisector").evaluate_array(test.X)[:, 0]
    row = df[df["controller"] == "operator max/bisector"].iloc[0]
    assert row["rmse"] == pytest.approx(np.sqrt(np.mean((y - test.Y[:, 0]) ** 2)), rel=1e-12)
    assert row["mae"] == pytest.approx(np.mean(np.abs(y - test.Y[:, 0])), rel=1e-12)


def test_tuned_on_a_log_alone_exports_and_runs_frozen(operator_log, tmp_path):
    from fuzzytune.export.freeze import freeze
    from fuzzytune.frozen import load

    rb = _rulebase([-1.0, -0.6, -0.2, 0.2, 0.6, 1.0])
    # two generations: the least-squares start does most of the work (test above)
    res = generic.tune_on(rb, data=operator_log, maxiter=2, popsize=3, progress=False)
    t = res.table.set_index(["controller", "split"])
    tuned, untuned = (
        t.loc[("operator tuned", "test"), "rmse"],
        t.loc[("operator untuned", "test"), "rmse"],
    )
    assert tuned < 0.5 * untuned
    assert tuned < t.loc[("linear regression", "test"), "rmse"]
    art = tmp_path / "operator.json"
    freeze(res.rulebase, art, max_error_deg=0.01)
    ctl = load(art)
    test = load_log(operator_log).part("test")
    eng = FastEngine(res.rulebase)
    for x in test.X[:: max(1, test.n // 20)]:
        x = np.clip(x, -1, 1)
        assert ctl.step(error=x[0], rate=x[1]) == pytest.approx(
            eng.step(error=x[0], rate=x[1]), abs=0.01
        )


def test_plant_sweep_is_the_same_serial_and_in_processes():
    rb = loads_rulebase((ROOT / "rulebases" / "tank.toml").read_text())
    combos = [("max", "centroid"), ("sum", "mom")]
    a = generic.sweep_plant(rb, "tank?n_steps=2&hold_s=5", episodes=2, combinations=combos)
    b = generic.sweep_plant(
        rb, "tank?n_steps=2&hold_s=5", episodes=2, combinations=combos, scheduler="processes"
    )
    assert a.drop(columns="rank").equals(b.drop(columns="rank"))
    assert a["iae"].is_monotonic_increasing


def test_a_rule_file_that_does_not_fit_the_plant_is_one_line():
    from fuzzytune.errors import PlantError

    rb = _rulebase(TRUE_CENTRES)  # reads error and rate (the tank has both), but acts on u
    with pytest.raises(PlantError, match=r"tank: the rule file's output 'u' .*; it has valve"):
        generic.sweep_plant(rb, "tank", episodes=1)
    renamed = replace(rb, inputs=(replace(rb.inputs[0], name="speed"), rb.inputs[1]))
    with pytest.raises(PlantError, match=r"the rule file's input 'speed' is not one the plant"):
        generic.sweep_plant(renamed, "tank", episodes=1)


def _cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "fuzzytune", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def test_cli_sweep_and_tune_on_a_log(operator_log, tmp_path, capsys):
    from fuzzytune.cli.main import main

    rule = tmp_path / "operator.toml"
    rule.write_text(OPERATOR.replace("{terms}", _terms([-1.0, -0.6, -0.2, 0.2, 0.6, 1.0])))
    # the installed command once (a subprocess), the rest in this process
    r = _cli(
        "sweep",
        str(rule),
        "--data",
        str(operator_log),
        "--out",
        str(tmp_path / "sw"),
        "--json",
        "--scheduler",
        "serial",  # worker processes: test_plant_sweep_is_the_same_serial_and_in_processes
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert len(doc["table"]) == 22 and (tmp_path / "sw" / "ranking.csv").is_file()
    out = tmp_path / "tuned.toml"
    tune = ["tune", str(rule), "--data", str(operator_log), "--out", str(out)]
    # --maxiter/--popsize/--polish reach the generic tuner: 2 generations of 1 x 37 params
    fast = ["--maxiter", "1", "--popsize", "1", "--polish", "none"]
    assert main([*tune, *fast, "--quiet", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {r["controller"] for r in doc["table"]} >= {"operator tuned", "linear regression"}
    assert doc["nfev"] <= 2 * 37 + 1 and doc["fun"] <= doc["fun_initial"]  # + the start
    assert out.is_file()
    assert main([*tune, "--plant", "tank", "--force"]) == 2
    assert "give one" in capsys.readouterr().err


def test_scaling_gains_change_units_only():
    """A gain g on an input reads g x, on an output gives g y (the engine on scaled values is
    the reference), for every MF kind the operator uses and a sigmoid; x0 is the rule file."""
    from fuzzytune.errors import TuneError
    from fuzzytune.evaluation._params import FreeParam, ParamMap, TuneSpec

    rb = _rulebase(TRUE_CENTRES)
    sig = replace(rb.inputs[1].terms[1], kind="sigmoid", params={"center": 0.1, "slope": 6.0})
    rb = rb.replace(
        inputs=(rb.inputs[0], replace(rb.inputs[1], terms=(rb.inputs[1].terms[0], sig)))
    )
    spec = TuneSpec(
        free=(
            FreeParam("inputs.*.scale", (0.25, 4.0)),
            FreeParam("outputs.u.scale", (0.25, 4.0)),
        )
    )
    pmap = ParamMap(rb, spec)
    assert pmap.names == ("inputs.error.scale", "inputs.rate.scale", "outputs.u.scale")
    assert list(pmap.x0) == [1.0, 1.0, 1.0] and pmap.decode(pmap.x0) == rb
    scaled = pmap.decode([2.0, 0.5, 3.0])
    X = np.random.default_rng(0).uniform(-0.45, 0.45, (200, 2))
    want = 3.0 * FastEngine(rb).evaluate_array(X * [2.0, 0.5])[:, 0]
    got = FastEngine(scaled).evaluate_array(X)[:, 0]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    assert scaled.variable("error").range == (-0.5, 0.5)
    assert scaled.variable("u").range == (-9.0, 9.0) and scaled.variable("u").default == 0.0
    with pytest.raises(TuneError, match=r"tune.free\[0\].bounds: a gain's bounds must be > 0"):
        ParamMap(rb, TuneSpec(free=(FreeParam("inputs.error.scale", (0.0, 2.0)),)))
    with pytest.raises(TuneError, match="no variable matches 'inputs.speed.scale'"):
        ParamMap(rb, TuneSpec(free=(FreeParam("inputs.speed.scale"),)))


def test_the_sweep_takes_the_combinations_each_output_type_can_take(tmp_path):
    """A Takagi-Sugeno rule file is swept over wtaver/wtsum (not the 20 Mamdani combinations,
    which it cannot take); a singleton file over COGS x aggregations plus wtaver/wtsum; each
    row's RMSE is the engine's with that defuzzification, computed here directly."""
    rb = load_rulebase(ROOT / "rulebases" / "tipping-sugeno.toml")
    rng = np.random.default_rng(3)
    X = rng.uniform(0.0, 10.0, (60, 2))
    y = 5.0 + 1.2 * X[:, 0] + 0.4 * X[:, 1]
    lines = ["episode,quality,service,tip"] + [
        f"e{i // 6},{float(q)!r},{float(s)!r},{float(t)!r}"
        for i, (q, s, t) in enumerate(zip(X[:, 0], X[:, 1], y))
    ]
    (tmp_path / "tips.csv").write_text("\n".join(lines) + "\n")
    desc = tmp_path / "tips.data.toml"
    desc.write_text(
        '[data]\nfiles = ["tips.csv"]\nepisode = "episode"\n'
        '[inputs]\nquality = "quality"\nservice = "service"\n[targets]\ntip = "tip"\n'
        '[split]\nmethod = "fraction"\nfraction = 0.5\nseed = 2\n'
    )
    df = generic.sweep_data(rb, desc)
    fuzzy = df[df["controller"].str.startswith("tipping-sugeno")]
    assert sorted(fuzzy["defuzzification"]) == ["wtaver", "wtsum"]
    assert fuzzy["rmse"].notna().all()
    test = load_log(desc, inputs=rb.input_names).part("test")
    for d in ("wtaver", "wtsum"):
        pred = FastEngine(rb, defuzzification=d).evaluate_array(test.X)[:, 0]
        row = fuzzy[fuzzy["defuzzification"] == d].iloc[0]
        assert row["rmse"] == pytest.approx(np.sqrt(np.mean((pred - test.Y[:, 0]) ** 2)), 1e-12)
    singleton = rb.replace(
        outputs=tuple(
            replace(
                v,
                terms=tuple(
                    Term(t.name, "singleton", {"value": 5.0 + 5 * i}) for i, t in enumerate(v.terms)
                ),
            )  # fmt: skip
            for v in rb.outputs
        )
    )
    combos = generic._combos(singleton)
    assert (
        len(combos) == 18
        and ("sum", "lom") in combos
        and combos[-2:]
        == [
            (rb.methods.aggregation, "wtaver"),
            (rb.methods.aggregation, "wtsum"),
        ]
    )
    # a Sugeno output keeps its own methods under a Mamdani combination, takes wtsum
    assert generic.with_combination(rb, "sum", "mom").outputs == rb.outputs
    assert generic.with_combination(rb, "max", "wtsum").outputs[0].defuzzification == "wtsum"
    fan = load_rulebase(ROOT / "rulebases" / "fan-mixed.toml")
    swept = generic.with_combination(fan, "probor", "lom").outputs[0]
    assert (swept.aggregation, swept.defuzzification) == ("probor", "lom")


def test_plant_baseline_gets_the_evaluations_the_rule_base_used(monkeypatch):
    """The tank's PID is tuned after the rule base, with as many objective evaluations as the
    rule base's tuning made (evolution, polish and untuned score), not only the evolution's."""
    real, given = generic._tune_baseline, []

    def spy(spec, plant, seeds, metric, evaluations):
        given.append(evaluations)
        return real(spec, plant, seeds, metric, evaluations)

    monkeypatch.setattr(generic, "_tune_baseline", spy)
    rb = loads_rulebase((ROOT / "rulebases" / "tank.toml").read_text())
    kw = {"plant": "tank?n_steps=1&hold_s=3", "maxiter": 1, "popsize": 1, "patience": 0}
    kw |= {"train_episodes": 1, "test_episodes": 1, "progress": False}
    res = generic.tune_on(rb, polish="Nelder-Mead", **kw)
    n = len(res.result.names)
    evolution = n * 2 + 1  # popsize 1 x n candidates, 2 generations, the untuned score
    assert res.result.polish["nfev"] > 0
    # its evaluations, and the two scores that keep the tuned or the start
    assert given == [res.result.nfev + 2] and res.result.nfev > evolution
    # Nelder-Mead from two starts, nfev // 2 (at least 150) each; it may stop sooner or
    # overrun by one simplex (3 + 1 points) per start
    assert 0 < res.baseline_evaluations["PID (tuned)"] <= max(res.result.nfev + 2, 300) + 8
    assert set(res.table.controller) == {"tank untuned", "tank tuned", "PID (tuned)"}
