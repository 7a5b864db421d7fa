"""Tuning specs and the parameter vector <-> RuleBase mapping (constraints, ties, errors)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _tune_helpers import line_rulebase

from fuzzytune.errors import TuneError
from fuzzytune.evaluation._params import (
    ParamMap,
    default_spec,
    load_tune_spec,
    parse_tune_spec,
    round_rulebase,
    spec_hash,
)
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.mf_kinds import MF_KINDS

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "rulebases" / "vergence-paper.toml"
PAPER_SPEC = ROOT / "rulebases" / "vergence-paper.tune.toml"
HISTORY = ROOT / "rulebases" / "vergence-history.toml"
HISTORY_SPEC = ROOT / "rulebases" / "vergence-history.tune.toml"


def _random_x(pm: ParamMap, rng: np.random.Generator) -> np.ndarray:
    lo = np.array([b[0] for b in pm.bounds])
    hi = np.array([b[1] for b in pm.bounds])
    # also a little outside the bounds: decode must clip
    return lo + rng.uniform(-0.1, 1.1, pm.size) * (hi - lo)


def _peaks(var):
    return [MF_KINDS[t.kind].peak(t.params) for t in var.terms]


@pytest.mark.parametrize(
    ("rulefile", "specfile"), [(PAPER, None), (PAPER, PAPER_SPEC), (HISTORY, HISTORY_SPEC)]
)
def test_round_trip(rulefile, specfile):
    """decode(encode(rb)) gives back the rule base when it satisfies the constraints."""
    rb = load_rulebase(rulefile)
    spec = load_tune_spec(specfile) if specfile else default_spec()
    pm = ParamMap(rb, spec)
    assert pm.decode(pm.x0) == rb
    np.testing.assert_array_equal(pm.encode(pm.decode(pm.x0)), pm.x0)


DISPARITY = ROOT / "rulebases" / "vergence-disparity.toml"
DISPARITY_SPEC = ROOT / "rulebases" / "vergence-disparity.tune.toml"
ALL_RULEFILES = sorted(
    p for p in (ROOT / "rulebases").glob("*.toml") if not p.name.endswith(".tune.toml")
)


@pytest.mark.parametrize(
    ("rulefile", "specfile"),
    [(PAPER, PAPER_SPEC), (DISPARITY, DISPARITY_SPEC), (HISTORY, HISTORY_SPEC)]
    + [(p, None) for p in ALL_RULEFILES],
    ids=lambda p: p.name if p else "all-free",
)
def test_random_vectors_keep_every_constraint(rulefile, specfile):
    """Any vector decodes to ordered, in-range terms with the ties exact."""
    rb = load_rulebase(rulefile)
    spec = load_tune_spec(specfile) if specfile else default_spec()
    pm = ParamMap(rb, spec)
    rng = np.random.default_rng(1)
    for _ in range(150):
        x = _random_x(pm, rng)
        new, feasible = pm.decode_checked(x)
        assert feasible
        assert pm.is_feasible(new)
        vals = {}
        for sec, base_vars, variables in (
            ("inputs", rb.inputs, new.inputs),
            ("outputs", rb.outputs, new.outputs),
        ):
            for base_var, var in zip(base_vars, variables):
                # finite peaks keep the base order (s/z/sigmoid shoulders have none)
                p0, p1 = np.array(_peaks(base_var)), np.array(_peaks(var))
                finite = np.isfinite(p0)
                order0 = np.argsort(np.where(finite, p0, 0.0), kind="stable")
                order0 = order0[finite[order0]]
                assert np.all(np.diff(p1[order0]) >= -1e-9), var.name
                for t in var.terms:
                    assert not MF_KINDS[t.kind].check(t.params), (var.name, t.name, t.params)
                    for k, v in t.params.items():
                        vals[f"{sec}.{var.name}.terms.{t.name}.{k}"] = v
                    if t.kind == "linear":  # tuned by input name, then the constant
                        keys = [f"coefficients.{n}" for n in new.input_names] + ["constant"]
                        for k, v in zip(keys, t.coefficients):
                            vals[f"{sec}.{var.name}.terms.{t.name}.{k}"] = v
        for path, (lo, hi) in zip(pm.names, pm.bounds):
            assert lo - 1e-12 <= vals[path] <= hi + 1e-12, path
        for tie in pm.ties:
            assert vals[tie.target] == pytest.approx(tie.scale * vals[tie.source] + tie.offset)


def test_mirror_ties_make_the_output_symmetric():
    """With the paper's spec the output terms are mirror images: V = -D, VM = -DM, Z even."""
    rb = load_rulebase(PAPER)
    pm = ParamMap(rb, load_tune_spec(PAPER_SPEC))
    assert not any(n.startswith("outputs.step.terms.V.") for n in pm.names)
    assert "outputs.step.terms.Z.c" not in pm.names
    rng = np.random.default_rng(2)
    for _ in range(50):
        out = pm.decode(_random_x(pm, rng)).outputs[0]
        for a, b in (("VM", "DM"), ("V", "D"), ("Z", "Z")):
            pa, pb = out.term(a).params, out.term(b).params
            for k, m in zip("abcd", "dcba"):
                assert pa[k] == pytest.approx(-pb[m])


def test_explicit_tie_and_bounds():
    """A scalar tie follows its source; explicit bounds are used and clipped to."""
    rb = line_rulebase()
    spec = parse_tune_spec(
        {
            "tune": {
                "free": [
                    {"param": "inputs.theta_deg.terms.*.sigma", "bounds": [0.5, 3.0]},
                    "outputs.step.terms.pos.*",
                ],
                "tie": [
                    {
                        "param": "outputs.step.terms.neg.d",
                        "to": "outputs.step.terms.pos.a",
                        "scale": -1.0,
                    }
                ],
            }
        },
        source="t.tune.toml",
    )
    pm = ParamMap(rb, spec)
    assert pm.bounds[0] == (0.5, 3.0)
    x = pm.x0.copy()
    x[0] = 99.0  # clipped to 3
    i = pm.names.index("outputs.step.terms.pos.a")
    x[i] = 2.5
    new = pm.decode(x)
    assert new.inputs[0].term("low").params["sigma"] == 3.0
    assert new.outputs[0].term("neg").params["d"] == -2.5


def test_consequents_and_methods_are_integer_choices():
    """Rule consequents and methods become integer entries decoded to names."""
    rb = line_rulebase()
    spec = parse_tune_spec(
        {
            "tune": {
                "free": ["inputs.theta_deg.terms.mid.mean"],
                "rules": {"consequents": [1]},
                "methods": {"aggregation": ["sum", "max"], "defuzzification": ["centroid", "mom"]},
            }
        }
    )
    pm = ParamMap(rb, spec)
    assert pm.names == (
        "inputs.theta_deg.terms.mid.mean",
        "rules[1].step",
        "methods.aggregation",
        "methods.defuzzification",
    )
    assert list(pm.integrality) == [False, True, True, True]
    x = np.array([5.0, 2.2, 1.0, 1.0])
    new = pm.decode(x)
    assert new.rules[1].consequents == (("step", "pos"),)
    assert new.methods.aggregation == "max" and new.methods.defuzzification == "mom"
    np.testing.assert_array_equal(pm.encode(new), [5.0, 2.0, 1.0, 1.0])


def test_rounding_keeps_order_and_mirrors():
    """round_rulebase is monotone and odd: constraints survive writing."""
    rb = load_rulebase(PAPER)
    pm = ParamMap(rb, load_tune_spec(PAPER_SPEC))
    rng = np.random.default_rng(3)
    for _ in range(50):
        new = round_rulebase(pm.decode(_random_x(pm, rng)))
        assert pm.is_feasible(new)


def test_spec_hash_depends_on_spec_and_rulebase():
    """The problem hash changes with the spec, the rule base and the options."""
    rb = load_rulebase(PAPER)
    s1 = load_tune_spec(PAPER_SPEC)
    h = spec_hash(rb, s1)
    assert h == spec_hash(rb, load_tune_spec(PAPER_SPEC))
    assert h != spec_hash(rb, default_spec())
    assert h != spec_hash(line_rulebase(), s1)
    assert h != spec_hash(rb, s1, {"starts": 3})


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "x.tune.toml"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[tune]\nobjectve = 'mixed'\n", "tune.objectve: unknown key (did you mean 'objective'?)"),
        ("[tune]\nobjective = 'fast'\n", "tune.objective: expected one of closed-loop, imitation"),
        (
            "[tune]\n[[tune.free]]\nparam = 'a'\nbounds = [2, 1]\n",
            "tune.free[0].bounds: expected low < high",
        ),
        ("[tune]\n[[tune.free]]\nbounds = [0, 1]\n", "tune.free[0].param: missing"),
        (
            "[tune]\n[tune.methods]\naggregation = ['summ']\n",
            "unknown aggregation 'summ'; known: max, sum",
        ),
        ("[tune]\n[tune.optimizer]\npolish = 'BFGS'\n", "tune.optimizer.polish: expected one of"),
        (
            "[tune]\n[tune.optimizer]\nmaxiter = -1\n",
            "tune.optimizer.maxiter: expected an integer >= 1",
        ),
        ("[tune\n", "TOML syntax error"),
        (
            "[tune]\n[tune.coverage]\nmin_firing = 2\n",
            "tune.coverage.min_firing: expected a number in [0, 1]",
        ),
        (
            "[tune]\n[tune.coverage]\nmin_firng = 0.1\n",
            "tune.coverage.min_firng: unknown key (did you mean 'min_firing'?)",
        ),
        ("[tune]\n[tune.coverage]\npoints = 2\n", "tune.coverage.points: expected an integer >= 8"),
        ("[other]\n", "missing [tune] table"),
    ],
)
def test_bad_spec_files(tmp_path, text, message):
    """Every bad spec is one line naming the file, the key and what was expected."""
    p = _write(tmp_path, text)
    with pytest.raises(TuneError) as info:
        load_tune_spec(p)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(p) in msg
    assert message in msg


@pytest.mark.parametrize(
    ("tune", "message"),
    [
        (
            {"free": ["inputs.nope.*"]},
            "tune.free[0].param: no MF parameter matches 'inputs.nope.*'",
        ),
        (
            {"mirror": [{"term": "outputs.step.terms.neg", "of": "inputs.theta_deg.terms.low"}]},
            "can only mirror terms of one kind, got trap and gauss",
        ),
        (
            {
                "tie": [
                    {"param": "outputs.step.terms.neg.d", "to": "outputs.step.terms.pos.a"},
                    {"param": "outputs.step.terms.pos.a", "to": "outputs.step.terms.zero.a"},
                ]
            },
            "which is itself tied",
        ),
        ({"ordered": ["speed"]}, "tune.ordered: unknown variable 'speed'"),
        (
            {"free": ["inputs.*.terms.*.mean"], "rules": {"consequents": [7]}},
            "rule index 7 out of range",
        ),
    ],
)
def test_spec_errors_against_the_rulebase(tune, message):
    """Spec problems found against the rule base name the key too."""
    spec = parse_tune_spec({"tune": tune}, source="s.tune.toml")
    with pytest.raises(TuneError) as info:
        ParamMap(line_rulebase(), spec)
    assert message in str(info.value)
    assert str(info.value).startswith("s.tune.toml: ")
