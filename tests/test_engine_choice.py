"""One engine choice for every place a rule file runs (fuzzytune.engines.engine_for).

A rule file with a ``hold_previous`` output (and a formula reading it), the corpus's
fuzzylite ``approximation.fll`` (lock-previous + Function terms) and a chained file give the
same values through ``eval --csv``, the Python API, the closed-loop controllers (the plant
policy and the head's batch controller) and a log objective; hand-computed expectations:
where no rule fires, the previous value is kept.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import fuzzytune
from fuzzytune.cli.main import main
from fuzzytune.control.base import Observation
from fuzzytune.control.fuzzy import FuzzyController
from fuzzytune.engines import engine_for
from fuzzytune.engines.chain import ChainEngine
from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.stateful import StatefulEngine
from fuzzytune.evaluation.generic import DataObjective, FuzzyPolicy
from fuzzytune.export.freeze import _engine
from fuzzytune.formats.fll import load_fll
from fuzzytune.formats.toml import loads_rulebase
from fuzzytune.plants.base import run_episode
from fuzzytune.tabular.table import LogData

CORPUS = Path(__file__).parent / "data" / "corpus" / "fuzzylite-6.0" / "takagi-sugeno"

HELD = """
name = "held"
[methods]
defuzzification = "wtaver"
[inputs.zncc]
range = [0.0, 1.0]
[inputs.zncc.terms]
lo = {kind = "tri", a = 0.0, b = 0.0, c = 0.3}
hi = {kind = "tri", a = 0.7, b = 1.0, c = 1.0}
all = {kind = "trap", a = 0.0, b = 0.0, c = 1.0, d = 1.0}
[outputs.step]
range = [-5.0, 5.0]
default = 0.0
hold_previous = true
[outputs.step.terms]
a = {kind = "constant", value = -2.0}
b = {kind = "constant", value = 3.0}
[outputs.z]
range = [-10.0, 10.0]
default = 0.0
[outputs.z.terms]
f = {kind = "formula", formula = "step + zncc"}
[rules]
list = [
    "if zncc is lo then step is a",
    "if zncc is hi then step is b",
    "if zncc is all then z is f",
]
"""
#: the gap (0.3, 0.7) fires no rule of ``step``: it keeps its previous value (none at first:
#: the default 0); ``z = step + zncc`` reads the value after the hold
POINTS = [0.5, 0.1, 0.5, 0.9, 0.5, 0.0]
STEP = [0.0, -2.0, -2.0, 3.0, 3.0, -2.0]
Z = [s + x for s, x in zip(STEP, POINTS)]


def _held(tmp_path: Path) -> Path:
    path = tmp_path / "held.toml"
    path.write_text(HELD, encoding="utf-8")
    return path


def _eval_csv(capsys, rulefile: Path, name: str, points: list[float]) -> np.ndarray:
    csv = rulefile.with_suffix(".csv")
    csv.write_text(name + "\n" + "".join(f"{p!r}\n" for p in points), encoding="utf-8")
    capsys.readouterr()
    assert main(["eval", str(rulefile), "--csv", str(csv)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    return np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


def test_the_choice():
    held = loads_rulebase(HELD)
    assert type(engine_for(held)) is StatefulEngine and engine_for(held).holds
    assert type(_engine(held)) is StatefulEngine  # freeze's engine (its golden check)
    plain = held.replace(outputs=tuple(dataclasses.replace(v, hold_previous=False)
                                       for v in held.outputs[:1]),
                         rules=held.rules[:2])  # fmt: skip
    assert type(engine_for(plain)) is FastEngine
    chained = _chained()
    assert type(engine_for(chained)) is ChainEngine
    both = engine_for(_chained(hold=True))
    assert type(both) is StatefulEngine and both.chain is not None


def test_held_file_is_the_same_everywhere(tmp_path, capsys):
    path = _held(tmp_path)
    rb = loads_rulebase(HELD)
    x = np.array(POINTS)[:, None]
    # the Python API: rows are time steps from no previous value
    api = fuzzytune.evaluate(rb, {"zncc": x[:, 0]})
    assert api["step"].tolist() == STEP
    np.testing.assert_allclose(api["z"], Z, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(engine_for(rb).evaluate_array(x), np.c_[api["step"], api["z"]])
    # eval --csv: the rows in file order are time steps
    got = _eval_csv(capsys, path, "zncc", POINTS)
    np.testing.assert_allclose(got[:, 1:], np.c_[STEP, Z], rtol=0, atol=1e-5)  # printed %.6g
    # the plant policy: live steps, reset per episode by run_episode
    policy = FuzzyPolicy(rb)
    steps = [policy({"zncc": p})["step"] for p in POINTS]
    assert steps == STEP
    policy.reset()
    assert policy({"zncc": 0.5})["step"] == 0.0  # a new episode holds nothing

    class Feed:  # a plant whose observation is the point sequence
        observation_names, action_names = ("zncc",), ("step", "z")
        max_steps, dt_s = len(POINTS) - 1, 0.1

        def reset(self, seed):
            self.k = 0
            return {"zncc": POINTS[0]}

        def step(self, act):
            self.k += 1
            return {"zncc": POINTS[self.k]}, False

    for seed in (0, 1):  # the second episode starts afresh: the same actions
        ep = run_episode(Feed(), policy, seed, keep=True)
        assert ep.actions["step"].tolist() == STEP[:-1]
    # the head's batch controller: rows are episodes, each holding its own value
    c = FuzzyController(rb)
    assert not c.frame_cacheable
    c.reset()
    assert [c.step(Observation(1.0, 1.0, zncc=p)) for p in POINTS] == STEP
    c.reset()
    assert c.step(Observation(1.0, 1.0, zncc=0.5)) == 0.0
    # a log objective: held outputs restart at each episode's first row
    xs = np.array(POINTS + POINTS[2:])[:, None]
    data = LogData(("zncc",), ("step",), xs, np.zeros((len(xs), 1)),
                   np.array(["e1"] * 6 + ["e2"] * 4), np.array(["train"] * 10))  # fmt: skip
    pred = DataObjective(data).predict(rb)[:, 0]
    assert pred.tolist() == STEP + [0.0, 3.0, 3.0, -2.0]


def test_batch_controller_holds_per_episode():
    """Rows of a batch are episodes: each holds its own value; an inactive one keeps it."""
    from fuzzytune.control.base import EpisodeContext, ObservationBatch

    c = FuzzyController(loads_rulebase(HELD))
    c.reset_batch(EpisodeContext.empty(3))
    frames = [([0.1, 0.9, 0.5], [True, True, True]), ([0.5, 0.5, 0.9], [True, False, True]),
              ([0.5, 0.5, 0.5], [True, True, True])]  # fmt: skip
    got = []
    for zncc, active in frames:
        batch = ObservationBatch.from_columns(
            {"theta_deg": np.zeros(3), "zncc": np.array(zncc)}, active=np.array(active)
        )
        got.append(c.step_batch(batch).tolist())
    assert got == [[-2.0, 3.0, 0.0], [-2.0, 0.0, 3.0], [-2.0, 3.0, 3.0]]
    c.reset_batch(EpisodeContext.empty(3))  # new episodes hold nothing
    batch = ObservationBatch.from_columns({"theta_deg": np.zeros(3), "zncc": np.full(3, 0.5)})
    assert c.step_batch(batch).tolist() == [0.0, 0.0, 0.0]


def test_corpus_approximation_fll(tmp_path, capsys):
    """fuzzylite's approximation: outputFx and trueFx lock-previous, diffFx reads both."""
    rb = load_fll(CORPUS / "approximation.fll")
    assert type(engine_for(rb)) is StatefulEngine
    pts = [1.0, 0.0, 2.5, 0.0, 9.5]
    # by hand: at 1 only NEAR_1 fires (0.84); at 0 nothing fires -> held; at 2.5 NEAR_2 and
    # NEAR_3 fire at 0.5 each -> (0.45 + 0.04) / 2; at 9.5 NEAR_9 alone -> 0.04
    want_fx = [0.84, 0.84, 0.245, 0.245, 0.04]
    api = fuzzytune.evaluate(rb, {"inputX": np.array(pts)})
    np.testing.assert_allclose(api["outputFx"], want_fx, rtol=0, atol=1e-12)
    true = np.sin(pts) / np.where(np.array(pts) == 0, np.nan, pts)
    fired = np.isfinite(true)
    np.testing.assert_allclose(api["trueFx"][fired], true[fired], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        api["diffFx"][fired], np.abs(np.array(want_fx) - true)[fired], rtol=0, atol=1e-12
    )
    path = tmp_path / "approximation.toml"
    assert main(["import", str(CORPUS / "approximation.fll"), "--out", str(path)]) == 0
    got = _eval_csv(capsys, path, "inputX", pts)
    np.testing.assert_allclose(got[:, 1], want_fx, rtol=1e-5, atol=0)
    policy = FuzzyPolicy(rb)
    live = [policy({"inputX": p})["outputFx"] for p in pts]
    np.testing.assert_allclose(live, want_fx, rtol=0, atol=1e-12)
    # pyfuzzylite, the oracle: the same points in order
    fl = pytest.importorskip("fuzzylite")
    engine = fl.FllImporter().from_file(str(CORPUS / "approximation.fll"))
    ref = []
    for p in pts:
        engine.input_variable("inputX").value = p
        engine.process()
        ref.append(float(np.asarray(engine.output_variable("outputFx").value).ravel()[0]))
    np.testing.assert_allclose(api["outputFx"], ref, rtol=0, atol=1e-12)


def _chained(hold: bool = False):
    text = """
name = "chain"
[methods]
defuzzification = "wtaver"
[inputs.x]
range = [0.0, 1.0]
[inputs.x.terms]
lo = {kind = "tri", a = 0.0, b = 0.0, c = 0.4}
hi = {kind = "tri", a = 0.6, b = 1.0, c = 1.0}
[outputs.y]
range = [0.0, 1.0]
default = 0.5
[outputs.y.terms]
hi = {kind = "singleton", value = 1.0}
[outputs.z]
range = [0.0, 10.0]
default = 0.0
HOLD
[outputs.z.terms]
k = {kind = "constant", value = 7.0}
[rules]
list = [
    "if x is hi then y is hi",
    {rule = "if y is hi then z is k", stage = 1},
]
"""
    return loads_rulebase(text.replace("HOLD", "hold_previous = true" if hold else ""))


def test_chained_file_and_chained_with_hold(tmp_path, capsys):
    rb = _chained()
    pts = [0.9, 0.2, 0.8]
    y = np.array([1.0, 0.5, 1.0])
    z = np.array([7.0, 0.0, 7.0])  # z fires where y's term 'hi' has a degree (x is hi)
    api = fuzzytune.evaluate(rb, {"x": np.array(pts)})
    np.testing.assert_array_equal(api["y"], y)
    np.testing.assert_array_equal(api["z"], z)
    path = tmp_path / "chain.toml"
    path.write_text(fuzzytune.formats.toml.dumps_rulebase(rb), encoding="utf-8")
    np.testing.assert_allclose(_eval_csv(capsys, path, "x", pts)[:, 1:], np.c_[y, z])
    policy = FuzzyPolicy(rb)  # a ChainEngine has no live step: the array path
    assert [policy({"x": p})["z"] for p in pts] == z.tolist()
    held = _chained(hold=True)  # StatefulEngine over ChainEngine: z keeps 7 at x = 0.2
    got = engine_for(held).evaluate_array(np.array(pts)[:, None])
    np.testing.assert_array_equal(got, np.c_[y, [7.0, 7.0, 7.0]])
    assert FuzzyPolicy(held)({"x": 0.2})["z"] == 0.0  # a fresh episode: the default


def test_plot_formula_terms_and_held_surfaces():
    from fuzzytune.plots.rulebase import formula_z_range, plot_surface, plot_variables

    rb = load_fll(CORPUS / "approximation.fll")
    fx = rb.variable("trueFx").term("fx")
    lo, hi = formula_z_range(fx, rb.inputs + rb.outputs)
    grid = np.linspace(0.0, 10.0, 4096)[1:]  # sin(x)/x, x = 0 is nan (left out)
    assert lo == pytest.approx((np.sin(grid) / grid).min()) and hi == pytest.approx(1.0, abs=1e-6)
    diff = rb.variable("diffFx").term("diff")
    assert formula_z_range(diff, rb.inputs + rb.outputs) == (0.0, 2.0)  # |a - b| on [-1, 1]^2
    fig = plot_variables(rb)  # used to fail: "no branch for formula"
    legends = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]
    assert "fx: z = sin(inputX)/inputX" in legends and "diff: z = fabs(outputFx-trueFx)" in legends
    # a held output's surface: independent points from no previous value, gaps where no
    # rule fires and no default is declared (x = 0 and 10: no NEAR_k fires)
    fig = plot_surface(rb, output="outputFx", n=11)
    ax = fig.axes[0]
    assert "hold_previous" in ax.get_title()
    x, z = ax.lines[0].get_data()
    want = [np.nan, 0.84, 0.45, 0.04, -0.18, -0.19, -0.04, 0.09, 0.12, 0.04, np.nan]
    np.testing.assert_allclose(z, want, rtol=0, atol=1e-12)


def test_sweep_and_tune_on_a_log_run_a_chained_file(tmp_path, capsys):
    """``--data`` runs a chained file through the one engine choice (it used to be refused):
    the swept methods a tested output cannot take (aggregation sum/min) are their rows' error."""
    import json

    from fuzzytune.formats.toml import dumps_rulebase, load_rulebase

    src = CORPUS.parent / "mamdani" / "SimpleDimmerChained.fll"
    rb = load_fll(src)
    rb = rb.replace(outputs=tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs))
    toml = tmp_path / "chained.toml"
    toml.write_text(dumps_rulebase(rb), encoding="utf-8")
    rb = load_rulebase(toml)
    x = np.linspace(0.05, 0.95, 24)
    y = engine_for(rb).evaluate_array(x[:, None])
    rows = ["episode,Ambient,Power,InversePower"]
    rows += [f"e{k // 6},{a:.17g},{p:.17g},{q:.17g}" for k, (a, (p, q)) in enumerate(zip(x, y))]
    (tmp_path / "d.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    data = tmp_path / "d.data.toml"
    data.write_text(
        '[data]\nfiles = ["d.csv"]\nepisode = "episode"\n[inputs]\nAmbient = "Ambient"\n'
        '[targets]\nPower = "Power"\nInversePower = "InversePower"\n'
        '[split]\nmethod = "fraction"\nfraction = 0.5\nseed = 1\n',
        encoding="utf-8",
    )
    sweep = ["sweep", str(toml), "--data", str(data), "--out", str(tmp_path / "s")]
    assert main([*sweep, "--json", "--quiet", "--scheduler", "serial"]) == 0
    table = {r["controller"]: r for r in json.loads(capsys.readouterr().out)["table"]}
    own = table[f"{rb.name} {rb.methods.aggregation}/{rb.methods.defuzzification}"]
    assert own["rmse"] == pytest.approx(0.0, abs=1e-12)  # the file's own methods: its data
    summed = table[f"{rb.name} sum/centroid"]  # a tested output takes no sum: that row's error
    assert summed["rmse"] is None and "needs max or probor" in summed["error"], summed
    out = tmp_path / "tuned.toml"
    tune = ["tune", str(toml), "--data", str(data), "--out", str(out)]
    assert main([*tune, "--maxiter", "1", "--popsize", "1", "--polish", "none", "--quiet"]) == 0
    assert load_rulebase(out).chained


def test_every_engine_gives_the_firing_strengths():
    """The tuner's coverage check and the least-squares start read ``engine_for(rb).firing``:
    a chained rule base's strengths, stage by stage, are ChainEngine's explanation's."""
    rb = _chained()
    x = np.array([[0.9], [0.2], [0.7]])
    got = engine_for(rb).firing(x)
    _, ex = engine_for(rb).evaluate({"x": x[:, 0]}, explain=True)
    np.testing.assert_array_equal(got, ex.firing)
    assert got[:, 1].tolist() == got[:, 0].tolist()  # y's degree is the first rule's strength
    held = loads_rulebase(HELD)
    np.testing.assert_array_equal(
        engine_for(held).firing(x), FastEngine(held).firing(x)
    )  # holding changes no strength
