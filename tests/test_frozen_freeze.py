"""freeze() and ``fuzzytune export``: artifacts of real rule bases checked against FastEngine."""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import fuzzytune
from fuzzytune import frozen
from fuzzytune.cli.main import main
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import EngineError, ExportError
from fuzzytune.export.freeze import (
    Axis,
    check_artifact,
    describe_rulebase,
    freeze,
    freeze_function,
    mf_breakpoints,
    rulebase_from_description,
)
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.model import And, Is, Methods, Not, Or, Rule, RuleBase, Term, Variable

PAPER = Path(__file__).resolve().parents[1] / "rulebases" / "vergence-paper.toml"


def tri(name, a, b, c):
    return Term(name, "tri", {"a": a, "b": b, "c": c})


def trap(name, a, b, c, d):
    return Term(name, "trap", {"a": a, "b": b, "c": c, "d": d})


def small_rulebase(aggregation="max", depth_range=(0.0, 6.0)):
    """Triangle/trapezoid rule base with an or, a not and a weight (kinks on known knots)."""
    err = Variable(
        "err", (-1.0, 1.0), "1", (tri("neg", -2, -1, 0), tri("zero", -1, 0, 1), tri("pos", 0, 1, 2))
    )
    depth = Variable(
        "depth", depth_range, "m", (trap("near", -1, 0, 0.5, 1.5), trap("far", 0.5, 1.5, 1e6, 1e6))
    )
    u = Variable(
        "u",
        (-10.0, 10.0),
        "deg",
        (tri("N", -10, -5, 0), tri("Z", -5, 0, 5), tri("P", 0, 5, 10)),
        default=0.0,
    )
    rules = (
        Rule(And((Is("err", "neg"), Is("depth", "near"))), (("u", "N"),)),
        Rule(And((Is("err", "zero"), Not(Is("depth", "far")))), (("u", "Z"),), weight=0.7),
        Rule(Or((Is("err", "pos"), Is("depth", "far"))), (("u", "P"),)),
        Rule(Is("err", "zero"), (("u", "Z"),)),
    )
    return RuleBase("small", (err, depth), (u,), rules, Methods(aggregation=aggregation))


@pytest.fixture(scope="module")
def paper():
    return load_rulebase(PAPER)


@pytest.fixture(scope="module")
def paper_artifact(paper, tmp_path_factory):
    path = tmp_path_factory.mktemp("paper") / "vergence.frozen.json"
    return path, freeze(paper, path)


def test_paper_table_error_bound_holds_against_fast_engine(paper, paper_artifact):
    """On fresh random points and a fine grid the table is within its default bound of
    FastEngine: 1e-3 of the 45-deg output range (0.045 deg)."""
    path, result = paper_artifact
    ctrl = frozen.load(path)
    engine = FastEngine(paper)
    rng = np.random.default_rng(20261213)
    X = rng.random((20_000, 2)) * [1.0, 4.0]
    g = np.stack(np.meshgrid(np.linspace(0, 1, 151), np.linspace(0, 4, 151)), -1).reshape(-1, 2)
    X = np.concatenate([X, g])
    Y = engine.evaluate_array(X)
    assert np.abs(ctrl.evaluate(X) - Y).max() <= 0.05
    steps = np.array([ctrl.step(zncc=a, depth=b) for a, b in X[:3000].tolist()])
    assert np.abs(steps - Y[:3000, 0]).max() <= 0.05
    assert result.max_error <= result.bound == pytest.approx(1e-3 * 45.0)
    assert result.evaluator == "table"


def test_paper_golden_vectors_are_fast_engine_outputs(paper, paper_artifact):
    """The stored golden engine outputs equal a freshly built FastEngine's."""
    doc = json.loads(paper_artifact[0].read_text())
    golden = doc["content"]["golden"]
    G = np.array(golden["inputs"])
    np.testing.assert_allclose(
        np.array(golden["engine"]), FastEngine(paper).evaluate_array(G), atol=1e-9
    )


def _fuzzylite_paper(rb):
    """The paper's rule base rebuilt in pyfuzzylite (GPL test oracle, never used by the package)."""
    import fuzzylite as fl

    def term(t):
        p = t.params
        if t.kind == "gauss":
            return fl.Gaussian(t.name, p["mean"], p["sigma"])
        return fl.Trapezoid(t.name, p["a"], p["b"], p["c"], p["d"])

    engine = fl.Engine(
        input_variables=[
            fl.InputVariable(
                v.name,
                minimum=v.range[0],
                maximum=v.range[1],
                lock_range=True,
                terms=[term(t) for t in v.terms],
            )
            for v in rb.inputs
        ],
        output_variables=[
            fl.OutputVariable(
                v.name,
                minimum=v.range[0],
                maximum=v.range[1],
                default_value=v.default,
                aggregation=fl.UnboundedSum(),
                defuzzifier=fl.Centroid(10_000),
                terms=[term(t) for t in v.terms],
            )
            for v in rb.outputs
        ],
        rule_blocks=[
            fl.RuleBlock(
                conjunction=fl.Minimum(), implication=fl.Minimum(), activation=fl.General()
            )
        ],
    )
    for r in rb.rules:
        ante = " and ".join(f"{a.variable} is {a.term}" for a in r.antecedent.items)
        ((out, t),) = r.consequents
        engine.rule_blocks[0].rules.append(fl.Rule.create(f"if {ante} then {out} is {t}", engine))
    return engine


def test_paper_artifact_agrees_with_pyfuzzylite(paper, paper_artifact):
    """End to end against an independent engine: table vs pyfuzzylite within the bound + 1e-3."""
    assert (paper.methods.aggregation, paper.methods.defuzzification) == ("sum", "centroid")
    engine = _fuzzylite_paper(paper)
    ctrl = frozen.load(paper_artifact[0])
    zncc, depth = engine.input_variable("zncc"), engine.input_variable("depth")
    step = engine.output_variable("step")
    X = np.random.default_rng(77).random((300, 2)) * [1.0, 4.0]
    worst = 0.0
    for a, b in X.tolist():
        zncc.value, depth.value = a, b
        engine.process()
        worst = max(worst, abs(float(np.ravel(step.value)[0]) - ctrl.step(zncc=a, depth=b)))
    assert worst <= 0.05 + 1e-3


def test_paper_artifact_records_provenance(paper, paper_artifact):
    """Rule file SHA-256, resolved methods, versions and the rule description are inside."""
    ctrl = frozen.load(paper_artifact[0])
    prov = ctrl.meta["provenance"]
    assert prov["source_sha256"] == hashlib.sha256(PAPER.read_bytes()).hexdigest()
    assert prov["fuzzytune_version"] == fuzzytune.__version__
    assert prov["engine"] == "fuzzytune.engines.fast.FastEngine"
    assert ctrl.meta["rulebase"] == json.loads(json.dumps(describe_rulebase(paper)))
    assert ctrl.meta["rulebase"]["methods"]["aggregation"] == "sum"
    assert ctrl.input_units == ("1", "m") and ctrl.output_units == ("deg",)
    assert ctrl.output_ranges == {"step": (-22.5, 22.5)}


def test_rulebase_description_round_trip(paper):
    """describe → JSON → rebuild gives an equal rule base (paper and one with not/or/weights)."""
    for rb in (paper, small_rulebase()):
        desc = json.loads(json.dumps(describe_rulebase(rb), allow_nan=False))
        assert rulebase_from_description(desc) == rb


def test_overrides_are_resolved_and_tabulated(tmp_path):
    """--aggregation/--defuzzification overrides are what the table follows and records."""
    rb = small_rulebase(aggregation="max")
    path = tmp_path / "small.json"
    freeze(rb, path, aggregation="sum", defuzzification="centroid", max_error_deg=0.05)
    ctrl = frozen.load(path)
    assert ctrl.meta["rulebase"]["methods"]["aggregation"] == "sum"
    X = np.random.default_rng(5).random((5000, 2)) * [2, 6] - [1, 0]
    live = FastEngine(rb, aggregation="sum").evaluate_array(X)
    assert np.abs(ctrl.evaluate(X) - live).max() <= 0.05
    other = FastEngine(rb).evaluate_array(X)  # max aggregation: a different surface
    assert np.abs(ctrl.evaluate(X) - other).max() > 0.5


def test_two_outputs_and_error_policy(tmp_path):
    """A two-output rule base under out_of_range = "error": both outputs within the bound."""
    rb = small_rulebase()
    v = Variable("v", (0.0, 1.0), "1", (tri("lo", -1, 0, 1), tri("hi", 0, 1, 2)), default=0.5)
    rules = rb.rules + (
        Rule(Is("err", "neg"), (("v", "lo"),)),
        Rule(Is("err", "pos"), (("v", "hi"),)),
    )
    rb = rb.replace(outputs=rb.outputs + (v,), rules=rules).with_methods(out_of_range="error")
    path = tmp_path / "two.json"
    freeze(rb, path, max_error_deg=0.05)
    ctrl = frozen.load(path)
    assert ctrl.output_names == ("u", "v") and ctrl.out_of_range == "error"
    X = np.random.default_rng(8).random((4000, 2)) * [2, 6] - [1, 0]
    assert np.abs(ctrl.evaluate(X) - FastEngine(rb).evaluate_array(X)).max() <= 0.05
    with pytest.raises(EngineError, match="outside its range"):
        ctrl.evaluate_point([1.5, 1.0])


def test_breakpoints_become_knots(tmp_path):
    """Triangle and trapezoid corners inside the range are table knots."""
    rb = small_rulebase()
    assert mf_breakpoints(rb.inputs[1]) == [-1.0, 0.0, 0.5, 0.5, 1.5, 1.5, 1e6, 1e6]
    path = tmp_path / "small.json"
    freeze(rb, path)
    ctrl = frozen.load(path)
    assert {-1.0, 0.0, 1.0} <= set(ctrl.knots[0].tolist())
    assert {0.0, 0.5, 1.5, 6.0} <= set(ctrl.knots[1].tolist())


def test_infinite_range_needs_a_table_range_and_inf_saturates(tmp_path):
    """A depth range up to inf is refused without --range; with it, inf clips to the top."""
    rb = small_rulebase(depth_range=(0.0, math.inf))
    with pytest.raises(ExportError) as err:
        freeze(rb, tmp_path / "x.json")
    assert "depth" in str(err.value) and "\n" not in str(err.value)
    path = tmp_path / "inf.json"
    freeze(rb, path, ranges={"depth": (0.0, 8.0)})
    ctrl = frozen.load(path)
    top = FastEngine(rb).evaluate_array(np.array([[0.3, 8.0]]))[0, 0]
    assert ctrl.step(err=0.3, depth=math.inf) == pytest.approx(top, abs=0.05)
    assert ctrl.clip_counts["depth"] == 1
    with pytest.raises(ExportError, match="unknown input"):
        freeze(rb, path, ranges={"dept": (0.0, 8.0)})


def test_refuses_to_write_when_reevaluation_disagrees(tmp_path):
    """A function that changes after tabulation is caught by the self-check; nothing written."""
    calls = {"n": 0}
    path = tmp_path / "never.json"

    def f(X):
        calls["n"] += len(X)
        bump = 5.0 if calls["n"] > 3000 else 0.0
        return X[:, :1] * 2.0 + bump

    with pytest.raises(ExportError) as err:
        freeze_function(
            f,
            path,
            name="drift",
            inputs=[Axis("a", (0.0, 1.0)), Axis("b", (0.0, 1.0))],
            outputs=[Axis("y", (-10.0, 10.0))],
            n_random=1000,
        )
    msg = str(err.value)
    assert "\n" not in msg and ("refusing" in msg or "golden" in msg)
    assert not path.exists()


def test_check_artifact_against_embedded_and_rule_file(paper_artifact, tmp_path):
    """check_artifact re-evaluates against the embedded rules and against a (changed) file."""
    path, _ = paper_artifact
    res = check_artifact(path, points=3000, seed=1)
    assert res.ok and res.max_error <= 0.05 and res.source_match is None
    res = check_artifact(path, points=2000, rulebase=load_rulebase(PAPER), rulefile=PAPER, seed=2)
    assert res.ok and res.source_match is True
    changed = tmp_path / "changed.toml"
    changed.write_text(
        PAPER.read_text().replace("mean = 0.5, sigma = 0.05", "mean = 0.55, sigma = 0.05")
    )
    res = check_artifact(
        path, points=2000, rulebase=load_rulebase(changed), rulefile=changed, seed=3
    )
    assert res.source_match is False and not res.ok


# --------------------------------------------------------------------------- CLI


def test_cli_export_and_check(tmp_path, capsys):
    """``fuzzytune export`` writes an artifact and ``--check`` re-verifies it."""
    rule = tmp_path / "small.toml"
    shutil.copy(PAPER, rule)
    out = tmp_path / "out" / "paper.json"
    assert main(["export", str(rule), "--out", str(out), "--max-error-deg", "0.2"]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out}" in text and "max error" in text
    ctrl = frozen.load(out)
    assert ctrl.meta["accuracy"]["bound"] == 0.2
    assert main(["export", "--check", str(out), "--points", "2000", "--seed", "4"]) == 0
    text = capsys.readouterr().out
    assert "verified" in text and text.rstrip().endswith("OK")
    assert main(["export", "--check", str(out), "--points", "500", "--rulefile", str(rule)]) == 0
    assert "matches the SHA-256" in capsys.readouterr().out


def test_cli_overrides_and_range(tmp_path, capsys):
    """--aggregation and --range reach the artifact."""
    out = tmp_path / "p.json"
    args = ["export", str(PAPER), "--out", str(out), "--aggregation", "max"]
    args += ["--max-error-deg", "1.0"]
    assert main(args + ["--range", "depth=0:3"]) == 0
    ctrl = frozen.load(out)
    assert ctrl.input_ranges["depth"] == (0.0, 3.0)
    assert ctrl.meta["rulebase"]["methods"]["aggregation"] == "max"


def test_cli_refuses_tampered_artifact_in_one_line(paper_artifact, tmp_path, capsys):
    """--check on a tampered artifact exits 2 with one error line."""
    doc = json.loads(paper_artifact[0].read_text())
    doc["content"]["accuracy"]["max_error"] = 0.0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["export", "--check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "SHA-256 mismatch" in err and str(bad) in err


def test_cli_usage_errors(tmp_path, capsys):
    """Missing --out, nothing to do, and a bad --range are usage errors (exit 2)."""
    for argv in (
        ["export", str(PAPER)],
        ["export"],
        ["export", str(PAPER), "--out", "x.json", "--range", "depth"],
        ["export", "--check", "a.json", "--out", "b.json"],
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
    capsys.readouterr()
    assert main(["export", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o.json")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


HISTORY = Path(__file__).resolve().parents[1] / "rulebases" / "vergence-history.toml"


def test_table_limit_says_what_would_work_and_it_does(tmp_path):
    """vergence-history (3 inputs, min operators) does not fit a small table: the one-line
    error names the bound the last fitting table reaches and the smooth operators; both work.

    Independent check: the min rule base's output really has a steep ramp (a jump of > 0.5 deg
    within 0.00025 of zncc_minus_best at the ``worse`` corner), which no coarse table follows.
    """
    from fuzzytune.errors import TableSizeError

    rb = load_rulebase(HISTORY)
    ramp = FastEngine(rb).evaluate_array(np.array([[0.730469, 0.0, -0.1], [0.730469, 0, -0.09975]]))
    assert abs(ramp[1, 0] - ramp[0, 0]) > 0.5
    limit = 20_000
    with pytest.raises(TableSizeError) as err:
        freeze(
            rb, tmp_path / "h.json", max_error_deg=0.6, max_table_points=limit, evaluator="table"
        )
    msg = str(err.value)
    assert "\n" not in msg and str(HISTORY) in msg
    assert "what would work: a bound of about" in msg
    assert 'and = "prod", implication = "prod"' in msg
    reach = err.value.reachable_bound
    assert 0.6 < reach < 10 and math.prod(err.value.table_shape) <= limit
    assert f"{reach:g}" in msg
    assert not (tmp_path / "h.json").exists()
    # The suggested bound is accepted within the same limit ...
    res = freeze(rb, tmp_path / "h.json", max_error_deg=reach, max_table_points=limit)
    assert res.evaluator == "table"
    assert res.max_error <= reach and math.prod(res.table_shape[:-1]) <= limit
    assert check_artifact(res.path, points=2000, seed=1).ok
    # ... and so is the smooth variant at the bound the min version could not reach.
    smooth = rb.with_methods(and_="prod", implication="prod")
    res = freeze(smooth, tmp_path / "s.json", max_error_deg=0.6, max_table_points=limit)
    assert res.max_error <= 0.6
    assert check_artifact(res.path, points=2000, seed=2).ok
    # ... and by default (evaluator "auto") the min version becomes a rule-base artifact that
    # carries the rules themselves: the engine's results to round-off
    res = freeze(rb, tmp_path / "r.json", max_error_deg=0.6, max_table_points=limit)
    assert res.evaluator == "rulebase" and "no table meets the bound 0.6" in res.reason
    assert res.max_error <= 1e-9 * 45
    checked = check_artifact(res.path, points=500, seed=3)
    assert checked.ok and checked.max_error <= 1e-9 * 45 and checked.n_knots == 0


def _raise_one_knot(doc: dict, ctrl: frozen.FrozenController, by: float) -> tuple[int, ...]:
    """Raise one table value by ``by`` (a knot no golden vector's cell touches) and recompute
    the hash, as a tamperer would. Returns the knot's index."""
    golden = np.asarray(doc["content"]["golden"]["inputs"])
    touched = set()
    for g in golden:
        cell = [
            min(max(int(np.searchsorted(k, v, side="right")) - 1, 0), len(k) - 2)
            for k, v in zip(ctrl.knots, g)
        ]
        for di in (0, 1):
            for dj in (0, 1):
                touched.add((cell[0] + di, cell[1] + dj))
    values = ctrl.table.copy()
    at = next(
        (i, j)
        for i in range(3, values.shape[0] - 3)
        for j in range(3, values.shape[1] - 3)
        if all((i + a, j + b) not in touched for a in (-1, 0, 1) for b in (-1, 0, 1))
    )
    values[at + (0,)] += by
    doc["content"]["table"] = frozen.encode_table(values)
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    return at


def test_check_catches_one_knot_raised_with_its_hash_recomputed(paper_artifact, tmp_path, capsys):
    """Issue 11: one cell raised by 10 deg, hash recomputed, golden vectors untouched: the
    artifact still loads, but --check compares every knot with the live engine and fails in
    one line naming the knot's input values and both numbers."""
    path, _ = paper_artifact
    doc = json.loads(path.read_text())
    ctrl = frozen.load(path)
    at = _raise_one_knot(doc, ctrl, 10.0)
    bad = tmp_path / "raised.json"
    bad.write_text(json.dumps(doc))
    frozen.load(bad)  # loads: the hash is right and no golden vector sees the cell
    res = check_artifact(bad, points=200, seed=5)
    assert not res.knots_ok and not res.ok
    assert res.n_knots == ctrl.table[..., 0].size
    assert res.knot_max_error == pytest.approx(10.0, abs=1e-6)
    knot = {n: float(ctrl.knots[a][at[a]]) for a, n in enumerate(ctrl.input_names)}
    assert res.worst_knot == knot
    table, engine = res.worst_knot_values
    assert table - engine == pytest.approx(10.0, abs=1e-6)
    assert main(["export", "--check", str(bad), "--points", "200"]) == 1
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("FAILED")]
    assert len(lines) == 1
    assert f"zncc={knot['zncc']:.9g}" in lines[0] and f"depth={knot['depth']:.9g}" in lines[0]
    assert f"{table!r}" in lines[0] and f"{engine!r}" in lines[0]


def test_check_passes_every_knot_of_an_honest_artifact(paper_artifact):
    """An untouched artifact: every knot equals the engine to round-off."""
    res = check_artifact(paper_artifact[0], points=200, seed=6)
    assert res.knots_ok and res.ok
    assert res.knot_max_error <= 1e-9


def test_issue_13_stated_max_error_bounds_fresh_points(paper, paper_artifact):
    """The stated max_error is measured over the whole table (every knot, every half-grid
    point, and inside every cell at 1/4 and 3/4 of each interval), so 50,000 fresh random
    points (a seed the build never used) stay within it (the issue: 0.041 vs 0.0398)."""
    path, result = paper_artifact
    ctrl = frozen.load(path)
    rng = np.random.default_rng(2026)
    X = np.column_stack([rng.uniform(0, 1, 50_000), rng.uniform(0, 4, 50_000)])
    err = np.abs(ctrl.evaluate(X) - FastEngine(paper).evaluate_array(X)).max()
    assert err <= ctrl.max_error
    assert ctrl.max_error == result.max_error <= 0.05
