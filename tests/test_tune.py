"""The tuning driver: improvement, reproducibility, parallel = serial, checkpoint/resume, files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from _tune_helpers import ParamDistance, Plateau, line_rulebase, tune_data, two_trap_rulebase

from fuzzytune.control.fuzzy import FuzzyController
from fuzzytune.errors import TuneError
from fuzzytune.evaluation._params import ParamMap, load_tune_spec, parse_tune_spec
from fuzzytune.evaluation.objectives import (
    ClosedLoopObjective,
    ImitationObjective,
    MixedObjective,
    evaluate_table,
    overfit_warnings,
)
from fuzzytune.evaluation.tune import (
    CHECKPOINT_FORMAT,
    DEFAULT_MIN_FIRING,
    INFEASIBLE_PENALTY,
    CoverageCheck,
    VectorObjective,
    optimize,
    tune,
)
from fuzzytune.formats.toml import load_rulebase

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "rulebases" / "vergence-paper.toml"
PAPER_SPEC = ROOT / "rulebases" / "vergence-paper.tune.toml"

OUTPUTS_FREE = parse_tune_spec(
    {"tune": {"free": ["outputs.step.terms.*.*"], "optimizer": {"patience": 50}}}
)


@pytest.fixture(scope="module")
def detuned():
    """A deliberately detuned one-input controller and its imitation objective."""
    rb = line_rulebase(shift_deg=2.0, spread=0.4)
    return rb, ImitationObjective(rb, [tune_data("a"), tune_data("b")])


def test_imitation_is_mean_squared_step_error(detuned):
    """The imitation loss is the mean of (step - (theta - g))^2 over the logged angles."""
    rb, _ = detuned
    im = ImitationObjective(rb, [tune_data("a"), tune_data("b", gt_deg=6.0)])

    th = np.linspace(0.0, 10.0, 201)
    steps = FuzzyController(rb).engine.evaluate_array(th[:, None])[:, 0]
    ideal_a, ideal_b = np.clip(th - 5.0, -10, 10), np.clip(th - 6.0, -10, 10)
    expected = np.mean(np.concatenate([(steps - ideal_a) ** 2, (steps - ideal_b) ** 2]))
    assert im(rb) == pytest.approx(expected, rel=1e-12)


def test_tuner_improves_a_detuned_rulebase(detuned):
    """DE + polish on the imitation loss fixes the detuned outputs; closed loop gets better too."""
    rb, im = detuned
    pm = ParamMap(rb, OUTPUTS_FREE)
    res = optimize(pm, im, maxiter=10, popsize=5, seed=1, progress=False)
    assert res.success
    assert res.fun < 0.5 * res.fun_initial
    assert res.fun == pytest.approx(im(res.rulebase))
    assert len(res.history) == res.nit and res.nfev > res.nit
    cl = ClosedLoopObjective([tune_data("a").table], starts=8)
    assert cl(res.rulebase) < cl(rb)


def test_closed_loop_tuning_reaches_the_target():
    """Closed-loop DE on the synthetic sweep converges in few iterations from every start."""
    rb = line_rulebase(shift_deg=2.0, spread=0.4)
    table = tune_data("a").table
    cl = ClosedLoopObjective([table], starts=6)
    spec = parse_tune_spec({"tune": {"free": ["outputs.step.terms.*.b", "outputs.step.terms.*.c"]}})
    pm = ParamMap(rb, spec)
    res = optimize(pm, cl, maxiter=8, popsize=6, seed=0, polish="none", progress=False)
    df = cl.episodes(FuzzyController(res.rulebase))
    assert res.fun < cl(rb) / 4
    assert df["success"].mean() == 1.0
    assert df["iters_1px"].median() <= 4


def test_same_seed_same_result_and_workers_equal_serial(detuned):
    """Same seed -> identical x; 2 worker processes give exactly the serial result."""
    rb, im = detuned
    pm = ParamMap(rb, OUTPUTS_FREE)
    kw = dict(maxiter=4, popsize=4, seed=7, polish="none", progress=False)
    a = optimize(pm, im, **kw)
    b = optimize(pm, im, **kw)
    c = optimize(pm, im, workers=2, **kw)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.x, c.x)
    assert a.fun == c.fun and a.nfev == c.nfev
    d = optimize(pm, im, **{**kw, "seed": 8})
    assert not np.array_equal(a.x, d.x)


def test_dask_cluster_equals_serial(detuned):
    """A Dask LocalCluster (client.map) gives the serial result."""
    distributed = pytest.importorskip("dask.distributed")
    rb, im = detuned
    pm = ParamMap(rb, OUTPUTS_FREE)
    kw = dict(maxiter=3, popsize=4, seed=3, polish="none", progress=False)
    a = optimize(pm, im, **kw)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        b = optimize(pm, im, scheduler=client, **kw)
    np.testing.assert_array_equal(a.x, b.x)


def test_checkpoint_and_resume(tmp_path):
    """Stopping after 3 generations and resuming to 8 gives the uninterrupted 8-generation x."""
    rb = line_rulebase(shift_deg=2.0, spread=0.4)
    obj = ParamDistance({"step.pos.b": 4.0, "step.zero.c": 0.3, "step.neg.d": -2.0})
    pm = ParamMap(rb, OUTPUTS_FREE)
    kw = dict(popsize=5, seed=11, polish="none", progress=False)
    full = optimize(pm, obj, maxiter=8, checkpoint=tmp_path / "full.json", **kw)
    ck = tmp_path / "ck.json"
    part = optimize(pm, obj, maxiter=3, checkpoint=ck, **kw)
    state = json.loads(ck.read_text())
    assert state["format"] == CHECKPOINT_FORMAT and state["nit"] == 3
    assert len(state["population"]) == 5 * pm.size
    assert isinstance(state["rng_state"]["state"]["state"], int)
    assert part.nit == 3
    resumed = optimize(pm, obj, maxiter=8, checkpoint=ck, resume=True, **kw)
    assert resumed.nit == 8
    np.testing.assert_allclose(resumed.x, full.x, rtol=1e-9, atol=1e-9)
    assert resumed.fun == pytest.approx(full.fun, rel=1e-9, abs=1e-12)
    # one extra generation-size evaluation: SciPy evaluates the init population again
    assert resumed.nfev == full.nfev + 5 * pm.size
    assert [h["nit"] for h in resumed.history] == list(range(1, 9))


def test_resume_refuses_another_problem(tmp_path):
    """A checkpoint of another rule base or spec is refused with one line."""
    rb = line_rulebase(shift_deg=2.0, spread=0.4)
    obj = ParamDistance({"step.pos.b": 4.0})
    ck = tmp_path / "ck.json"
    optimize(
        ParamMap(rb, OUTPUTS_FREE),
        obj,
        maxiter=1,
        popsize=3,
        checkpoint=ck,
        progress=False,
        polish="none",
    )
    other = ParamMap(line_rulebase(), OUTPUTS_FREE)
    with pytest.raises(TuneError, match="checkpoint is of another problem"):
        optimize(other, obj, maxiter=2, popsize=3, checkpoint=ck, resume=True, progress=False)
    with pytest.raises(TuneError, match="no checkpoint to resume from"):
        optimize(
            other, obj, maxiter=2, checkpoint=tmp_path / "none.json", resume=True, progress=False
        )
    (tmp_path / "bad.json").write_text("{", encoding="utf-8")
    with pytest.raises(TuneError, match=r"bad.json:1: checkpoint: JSON syntax error"):
        optimize(other, obj, checkpoint=tmp_path / "bad.json", resume=True, progress=False)


def test_early_stopping_by_patience():
    """Without improvement for `patience` generations the run stops and says so."""
    rb = line_rulebase()
    obj = Plateau()
    res = optimize(
        ParamMap(rb, OUTPUTS_FREE),
        obj,
        maxiter=50,
        popsize=3,
        patience=2,
        polish="none",
        progress=False,
    )
    assert res.nit <= 3
    assert "early stop" in res.message


_NUM = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def test_written_file_differs_only_in_numbers(tmp_path):
    """The tuned rule file keeps every comment and line; only numbers change."""
    target = {"zncc.low.mean": 0.35, "depth.far.sigma": 0.6, "step.D.b": 8.0}
    out = tmp_path / "tuned.toml"
    res = tune(
        PAPER,
        spec=PAPER_SPEC,
        objective=ParamDistance(target),
        maxiter=3,
        popsize=2,
        seed=0,
        out=out,
        progress=False,
        polish="none",
    )
    orig = PAPER.read_text(encoding="utf-8").splitlines()
    new = out.read_text(encoding="utf-8").splitlines()
    assert len(orig) == len(new)
    changed = 0
    for a, b in zip(orig, new):
        if a != b:
            changed += 1
            assert _NUM.sub("#", a) == _NUM.sub("#", b), (a, b)
    assert changed > 0
    back = load_rulebase(out)
    assert back == res.rulebase
    assert ParamMap(load_rulebase(PAPER), load_tune_spec(PAPER_SPEC)).is_feasible(back)


def test_train_test_table_and_overfit_warning(detuned):
    """The table has train and test rows per controller; a test much worse than train warns."""
    rb, _ = detuned
    good = line_rulebase()
    train = [tune_data("a"), tune_data("b")]
    test = [tune_data("c", gt_deg=8.5, split="test")]
    table = evaluate_table({"untuned": rb, "tuned": good}, train, test, starts=6, baselines=False)
    assert list(table["controller"]) == ["untuned", "tuned", "untuned", "tuned"]
    assert list(table["split"]) == ["train", "train", "test", "test"]
    row = table[(table.controller == "tuned") & (table.split == "train")].iloc[0]
    assert row["success_rate"] == 1.0 and row["iters_1px_median"] <= 6
    # the line controller aims at 5 deg: on a test target at 8.5 deg it fails -> a warning
    warnings = overfit_warnings(table, controllers=["tuned"])
    assert any(w.startswith("tuned: test") for w in warnings)
    assert not any(w.startswith("untuned") for w in warnings)


def test_closed_loop_fast_path_equals_the_metrics_table(detuned):
    """The numpy cost path gives exactly the score of the sweep engineer's metrics table."""
    rb, _ = detuned
    cl = ClosedLoopObjective([tune_data("a").table, tune_data("b", gt_deg=6.5).table], starts=7)
    for candidate in (rb, line_rulebase()):
        df = cl.episodes(FuzzyController(candidate))
        assert cl(candidate) == pytest.approx(cl.score(df), rel=1e-12)
        it = df["iters_1px"].to_numpy(float)
        # hand-check of the formula on the table: budget + penalty for failures
        cost = np.where(np.isnan(it), cl.config.max_steps + cl.fail_penalty, it)
        err = np.minimum(df["final_error_px"].to_numpy(float), cl.error_cap_px)
        assert cl.score(df) == pytest.approx(cost.mean() + cl.error_weight * err.mean())


def test_mixed_objective_is_the_weighted_sum(detuned):
    """Mixed = w_cl * closed loop + w_im * imitation."""
    rb, im = detuned
    cl = ClosedLoopObjective([tune_data("a").table], starts=4)
    mixed = MixedObjective([(1.0, cl), (0.5, im)])
    assert mixed(rb) == pytest.approx(cl(rb) + 0.5 * im(rb))
    with pytest.raises(TuneError):
        MixedObjective([(0.0, cl)])


def test_tune_needs_recordings_for_builtin_objectives():
    """The built-in objectives without recordings is one clear error."""
    with pytest.raises(TuneError, match="needs recordings"):
        tune(PAPER, objective="imitation", progress=False)


def test_integer_parameters_rules_and_methods(detuned):
    """Consequents and methods are tuned as integers; the polish leaves them alone."""
    rb, im = detuned
    spec = parse_tune_spec(
        {
            "tune": {
                "free": ["outputs.step.terms.zero.*"],
                "rules": {"consequents": True},
                "methods": {"defuzzification": ["centroid", "bisector", "mom"]},
            }
        }
    )
    pm = ParamMap(rb, spec)
    res = optimize(pm, im, maxiter=4, popsize=3, seed=2, progress=False)
    ints = res.x[pm.integrality]
    np.testing.assert_array_equal(ints, np.round(ints))
    assert res.rulebase.methods.defuzzification in ("centroid", "bisector", "mom")
    assert res.fun <= res.fun_initial
    assert res.fun == pytest.approx(im(res.rulebase))


# ------------------------------------------------------------------------------------------
# Rule coverage: candidates may not leave inputs where no rule fires
# ------------------------------------------------------------------------------------------


def test_coverage_matches_hand_computed_values():
    """min over x of the strongest rule's firing: Gaussians and crossing shoulders by hand."""
    # Gaussians at 0, 5, 10 (sigma 1.5): weakest between two means, at 2.5 and 7.5
    rb = line_rulebase()
    expected = np.exp(-(2.5**2) / (2 * 1.5**2))
    assert CoverageCheck(rb, min_firing=0.05, points=41).coverage(rb) == pytest.approx(
        expected, rel=1e-12
    )
    # shoulders (6 - x) / 4 and (x - 4) / 4 cross at x = 5 at 0.25
    two = two_trap_rulebase()
    assert CoverageCheck(two, min_firing=0.05, points=41).coverage(two) == pytest.approx(0.25)
    # a gap (3, 7): no rule fires there, found from the corners even on a coarse grid
    gap = two_trap_rulebase(left_d=3.0, right_a=7.0)
    check = CoverageCheck(gap, min_firing=0.05, points=8)
    assert check.coverage(gap) == 0.0
    assert check.penalty(gap) == pytest.approx(2 * INFEASIBLE_PENALTY)
    assert check.penalty(two) is None


def test_coverage_check_keeps_the_tuned_rulebase_covered():
    """An objective that wants a gap gets one without the check and none with it."""
    rb = two_trap_rulebase()
    spec = parse_tune_spec(
        {"tune": {"free": ["inputs.x.terms.L.d", "inputs.x.terms.R.a"], "ordered": False}}
    )
    pm = ParamMap(rb, spec)
    wants_gap = ParamDistance({"x.L.d": 3.0, "x.R.a": 7.0})
    kw = dict(maxiter=15, popsize=8, seed=0, polish="Powell", progress=False)
    free = optimize(pm, wants_gap, **kw)
    check = CoverageCheck(rb, min_firing=0.1, points=64)
    assert check.coverage(free.rulebase) == 0.0 and free.coverage == {}
    kept = optimize(pm, wants_gap, coverage=check, **kw)
    assert check.coverage(kept.rulebase) >= 0.1
    assert kept.coverage["min_firing"] == 0.1
    assert kept.coverage["before"] == pytest.approx(0.25)
    assert kept.coverage["after"] == pytest.approx(check.coverage(kept.rulebase))
    assert kept.fun < kept.fun_initial  # it still moved toward the targets
    # the penalty is graded: a smaller gap scores less than a wider one
    f = VectorObjective(pm, wants_gap, check)
    names = list(pm.names)
    x_small, x_wide = pm.x0.copy(), pm.x0.copy()
    x_small[names.index("inputs.x.terms.L.d")], x_small[names.index("inputs.x.terms.R.a")] = 4, 6
    x_wide[names.index("inputs.x.terms.L.d")], x_wide[names.index("inputs.x.terms.R.a")] = 3, 7
    assert INFEASIBLE_PENALTY <= f(x_small) <= f(x_wide)


def test_tune_coverage_defaults_and_off_switch():
    """Automatic threshold min(0.01, untuned coverage); `min_firing = 0` turns it off."""
    obj = ParamDistance({"zncc.low.mean": 0.35, "step.D.b": 8.0})
    kw = dict(objective=obj, maxiter=2, popsize=2, seed=0, progress=False, polish="none")
    res = tune(PAPER, spec=PAPER_SPEC, **kw)
    assert res.coverage["min_firing"] == DEFAULT_MIN_FIRING == 0.01
    assert res.coverage["after"] >= 0.01 and res.coverage["before"] > 0.01
    assert res.summary()["coverage"] == res.coverage
    off = load_tune_spec(PAPER_SPEC).replace(coverage={"min_firing": 0.0})
    assert tune(PAPER, spec=off, **kw).coverage == {}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"starts": 0}, "starts: expected an integer >= 1"),
        ({"seed": -1}, "seed: expected an integer >= 0"),
        ({"out": "{tmp}"}, "--out is a folder"),
        ({"report": "{file}"}, "--report is a file"),
        ({"checkpoint": "{tmp}"}, "--checkpoint is a folder"),
        ({"spec": {"closed_loop": {"starts": 0}}}, "tune.closed_loop.starts: expected an integer"),
        ({"spec": {"closed_loop": {"lookup": "cubic"}}}, "expected 'nearest' or 'linear'"),
        ({"spec": {"closed_loop": {"error_weight": "x"}}}, "expected a finite number >= 0"),
        ({"spec": {"imitation": {"max_step_deg": 0}}}, "tune.imitation.max_step_deg: expected"),
    ],
)
def test_tune_bad_arguments_are_one_line(tmp_path, kwargs, message):
    """Bad arguments fail before any tuning, with one TuneError line."""
    (tmp_path / "f.txt").write_text("x", encoding="utf-8")
    kw = dict(kwargs)
    for k, v in kw.items():
        if isinstance(v, str):
            kw[k] = v.format(tmp=tmp_path, file=tmp_path / "f.txt")
    if "spec" in kw:
        kw["spec"] = parse_tune_spec(
            {"tune": {"free": ["outputs.step.terms.D.*"], **kw["spec"]}}, source="t.tune.toml"
        )
    with pytest.raises(TuneError) as info:
        tune(PAPER, objective=ParamDistance({"step.D.b": 8.0}), maxiter=1, progress=False, **kw)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_coverage_check_finds_every_gap_the_engine_falls_into():
    """Random all-free disparity candidates: where a dense engine run hits "no rule fired"
    (the engine's own counter, 8001 points), the check reports coverage 0; and vice versa."""
    from fuzzytune.engines.fast import FastEngine
    from fuzzytune.evaluation._params import default_spec

    rb = load_rulebase(ROOT / "rulebases" / "vergence-disparity.toml")
    pm = ParamMap(rb, default_spec())
    check = CoverageCheck(rb, min_firing=0.05, points=256)
    xs = np.linspace(-160.0, 160.0, 8001)
    lo = np.array([b[0] for b in pm.bounds])
    hi = np.array([b[1] for b in pm.bounds])
    rng = np.random.default_rng(4)
    gaps = 0
    for _ in range(40):
        cand = pm.decode(lo + rng.uniform(size=pm.size) * (hi - lo))
        engine = FastEngine(cand)
        engine.evaluate_array(xs[:, None])
        dense_gap = engine.stats.defaulted["step"] > 0
        gaps += dense_gap
        assert (check.coverage(cand) == 0.0) == dense_gap
    assert gaps > 0


def test_engine_default_warnings_are_folded_into_one(caplog):
    """Candidates that fall back to the default: one summary warning, not one per engine."""
    import logging

    from fuzzytune.engines.fast import FastEngine
    from fuzzytune.evaluation.tune import _fold_engine_default_warnings

    gap = two_trap_rulebase(left_d=3.0, right_a=7.0)
    with caplog.at_level(logging.DEBUG), _fold_engine_default_warnings():
        for _ in range(3):
            engine = FastEngine(gap)
            engine.evaluate_array(np.array([[5.0], [6.0]]))
            engine.evaluate_array(np.array([[5.5]]))  # a second, debug-level record
    texts = [r.getMessage() for r in caplog.records if "declared default" in r.getMessage()]
    assert texts == [
        "at least 3 candidate rule bases returned the declared default somewhere "
        "(a gap in rule coverage); they were scored with it"
    ]
