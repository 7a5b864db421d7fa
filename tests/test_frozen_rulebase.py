"""Rule-base artifacts (format version 2): the membership functions and rules themselves,
frozen when no table meets the bound; checked against FastEngine and field by field.

The engine is the reference: a rule-base artifact must reproduce it to round-off (1e-9 of
each output's range) on every path (``evaluate``, ``evaluate_point``, ``step``).
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fuzzytune import frozen
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import EngineError, ExportError
from fuzzytune.export.freeze import check_artifact, freeze
from fuzzytune.formats.toml import load_rulebase

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "rulebases" / "vergence-paper.toml"
HISTORY = ROOT / "rulebases" / "vergence-history.toml"


def one_line(err: pytest.ExceptionInfo) -> str:
    text = str(err.value)
    assert "\n" not in text, text
    return text


@pytest.fixture(scope="module")
def paper_rb():
    return load_rulebase(PAPER)


@pytest.fixture(scope="module")
def paper_rules(paper_rb, tmp_path_factory):
    """The paper's controller frozen as its rule base (forced: a table would fit)."""
    path = tmp_path_factory.mktemp("rules") / "paper.rules.json"
    return path, freeze(paper_rb, path, evaluator="rulebase")


def test_rule_base_artifact_reproduces_the_engine_on_every_path(paper_rb, paper_rules):
    path, result = paper_rules
    assert result.evaluator == "rulebase" and result.reason == "asked for (evaluator rulebase)"
    assert result.table_shape == () and result.modes == {"step": "pieces"}
    ctrl = frozen.load(path)
    assert isinstance(ctrl, frozen.RuleBaseController)
    X = np.random.default_rng(5).random((3000, 2)) * [1.0, 4.0]
    Y = FastEngine(paper_rb).evaluate_array(X)
    tol = 1e-9 * 45.0
    assert np.abs(ctrl.evaluate(X) - Y).max() <= tol
    assert np.abs(ctrl.evaluate({"zncc": X[:, 0], "depth": X[:, 1]}) - Y).max() <= tol
    pts = np.array([ctrl.evaluate_point(row) for row in X[:300].tolist()])
    assert np.abs(pts - Y[:300]).max() <= tol
    steps = [ctrl.step(zncc=a, depth=b) for a, b in X[:300].tolist()]
    assert np.abs(np.array(steps) - Y[:300, 0]).max() <= tol
    assert result.max_error <= ctrl.meta["accuracy"]["bound"] == pytest.approx(tol)
    checked = check_artifact(path, points=400, seed=2)
    assert checked.ok and checked.max_error <= tol


def test_auto_keeps_the_table_where_it_fits(paper_rb, tmp_path):
    """The paper's 2-input controller: a table (smaller and faster), within 1e-3 of range."""
    res = freeze(paper_rb, tmp_path / "t.json", max_error_rel=5e-3)
    assert res.evaluator == "table" and res.bound == pytest.approx(5e-3 * 45.0)
    assert isinstance(frozen.load(res.path), frozen.FrozenController)
    assert not isinstance(frozen.load(res.path), frozen.RuleBaseController)


def test_runtime_policies_on_rule_base_artifacts(paper_rules):
    ctrl = frozen.load(paper_rules[0])
    ctrl.reset_counts()
    inside = ctrl.step(zncc=1.0, depth=4.0)
    assert ctrl.step(zncc=1.5, depth=np.inf) == inside  # clipped, as the table does
    assert ctrl.clip_counts == {"zncc": 1, "depth": 1}
    for bad in (float("nan"), "0.5", True, None):
        with pytest.raises(EngineError, match="refusing to evaluate"):
            ctrl.step(zncc=bad, depth=1.0)
    with pytest.raises(EngineError, match="expects the inputs"):
        ctrl.step(zncc=0.5)
    with pytest.raises(EngineError, match="no table"):
        _ = ctrl.table


def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


def _rehash(doc: dict) -> dict:
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    return doc


def _set(doc: dict, keys: tuple, value) -> None:
    node = doc["content"]
    for k in keys[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


_DELETE = object()

#: (key path in content, bad value, what the one-line error says)
TAMPER = [
    (("evaluator",), "table", "content.evaluator: expected 'rulebase'"),
    (("and",), "avg", "content.and: expected one of min, prod"),
    (("or",), _DELETE, "content: missing key(s) or"),
    (("inputs", 0, "range"), [1.0, 0.0], "content.inputs[0].range: expected low < high"),
    (("inputs", 0, "terms", 0, "kind"), "cauchy", "content.inputs[0].terms[0].kind"),
    (("inputs", 0, "terms", 0, "params"), [0.5], "gauss expects 2 numbers (mean, sigma)"),
    (("inputs", 1, "terms", 0, "params", 1), 0.0, "gauss needs sigma > 0"),
    (
        ("inputs", 0, "terms", 1),
        {"name": "t", "kind": "trap", "params": [0.9, 0.1, 0.2, 0.3]},
        "trap parameters must be ordered a <= b <= c <= d",
    ),
    (
        ("inputs", 0, "terms", 1),
        {"name": "t", "kind": "pwl", "params": [0.5, 0.2, 0.4, 1.0]},
        "pwl x must not decrease",
    ),
    (
        ("inputs", 0, "terms", 1),
        {"name": "t", "kind": "pwl", "params": [0.5, 1.5]},
        "pwl y must be in [0, 1]",
    ),
    (("inputs", 0, "extra"), 1, "content.inputs[0]: unknown key(s) extra"),
    (("rules", 0, "program", 0), ["is", 99], "content.rules[0].program[0][1]: expected an integer"),
    (("rules", 0, "program"), [["is", 0], ["is", 1]], "leaves 2 values on the stack"),
    (("rules", 0, "program"), [["and", 2]], "'and' needs 2 operands, the stack has 0"),
    (("rules", 0, "program"), [["is", 0], ["xor", 0]], "program[1][0]: expected one of"),
    (("rules", 0, "weight"), -1.0, "content.rules[0].weight: expected a number >= 0"),
    (("rules", 0, "weight"), "1", "expected a number"),
    (("outputs", 0, "mode"), "magic", "content.outputs[0].mode: expected one of"),
    (("outputs", 0, "aggregation"), "avg", "content.outputs[0].aggregation"),
    (("outputs", 0, "terms", 0, "corners"), [1.0, 0.0, 0.0, 0.0], "expected a <= b <= c <= d"),
    (("outputs", 0, "terms", 0, "rules"), [999], "expected an integer in [0, 24]"),
    (("outputs", 0, "terms", 0, "rules"), [], "expected a non-empty list of rule indices"),
    (("outputs", 0, "default"), "zero", "content.outputs[0].default: expected a number"),
    (("out_of_range",), "wrap", "content.out_of_range: expected one of clip, error"),
    (("accuracy", "max_error"), 1.0, "expected 0 <= max_error <= bound"),
    (("golden", "outputs", 0, 0), 7.0, "golden vector 0"),
    (("golden", "inputs"), [], "golden.inputs: expected at least 1 row"),
]


@pytest.mark.parametrize(("keys", "value", "expected"), TAMPER, ids=[t[2][:40] for t in TAMPER])
def test_every_field_is_checked(paper_rules, tmp_path, keys, value, expected):
    """Each field edited (hash recomputed, so only validation can catch it): one line."""
    doc = copy.deepcopy(_doc(paper_rules[0]))
    _set(doc, keys, value)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_rehash(doc)))
    with pytest.raises(ExportError) as err:
        frozen.load(bad)
    assert expected in one_line(err) and str(bad) in str(err.value)


def test_an_edit_without_rehash_is_a_hash_mismatch(paper_rules, tmp_path):
    doc = _doc(paper_rules[0])
    doc["content"]["outputs"][0]["terms"][0]["corners"][0] -= 1.0
    bad = tmp_path / "edited.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ExportError, match="SHA-256 mismatch"):
        frozen.load(bad)


def test_many_inputs_freeze_as_the_rule_base(tmp_path):
    """vergence-history (3 inputs, min operators) with a tight bound: no table fits in
    20,000 points, so ``auto`` carries the rule base (and says why)."""
    rb = load_rulebase(HISTORY)
    res = freeze(rb, tmp_path / "h.json", max_error_deg=0.05, max_table_points=20_000)
    assert res.evaluator == "rulebase" and res.reason.startswith("no table meets the bound 0.05")
    ctrl = frozen.load(res.path)
    lo = np.array([r[0] for r in ctrl.input_ranges.values()])
    hi = np.array([r[1] for r in ctrl.input_ranges.values()])
    X = lo + (hi - lo) * np.random.default_rng(3).random((2000, 3))
    Y = FastEngine(rb).evaluate_array(X)
    assert np.abs(ctrl.evaluate(X) - Y).max() <= 1e-9 * 45.0


def test_rule_base_runtime_needs_numpy_and_the_kernel_only(paper_rules):
    """A rule-base artifact loads and runs with the rule-file model, the engine proper,
    numba, scikit-fuzzy, scipy, tomlkit and pandas blocked (the same value as with numba):
    it imports only fuzzytune.errors, fuzzytune.frozen and the engine's spec-free kernel
    (with its constants)."""
    script = textwrap.dedent(
        f"""
        import importlib.abc, sys
        BLOCKED = ("skfuzzy", "scipy", "tomlkit", "pandas", "matplotlib", "numba")
        OURS = ("fuzzytune.rulebase", "fuzzytune.engines.fast", "fuzzytune.formats")

        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCKED or name.startswith(OURS):
                    raise ImportError("blocked: " + name)
                return None

        sys.meta_path.insert(0, Block())
        import fuzzytune.frozen as frozen
        ctrl = frozen.load({str(paper_rules[0])!r})
        print(ctrl.step(zncc=0.5, depth=1.0))
        print(",".join(sorted(m for m in sys.modules if m.startswith("fuzzytune"))))
        """
    )
    import os

    env = {**os.environ, "FUZZYTUNE_NO_NUMBA": "1"}  # `pip install fuzzytune`: numpy alone
    out = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
        env=env,
    )
    value, modules = out.stdout.split()
    # the kernel as plain Python gives the compiled kernel's value
    here = frozen.load(paper_rules[0]).step(zncc=0.5, depth=1.0)
    assert abs(float(value) - here) <= 1e-9 * 45
    assert modules.split(",") == [
        "fuzzytune",
        "fuzzytune.engines",
        "fuzzytune.engines._kernels",
        "fuzzytune.engines.definitions",
        "fuzzytune.errors",
        "fuzzytune.frozen",
    ]


@pytest.mark.parametrize(
    "fixture", ["sugeno3", "pwl", "per_output_methods", "singleton_cogs", "six_inputs"]
)
def test_embedded_description_round_trips_the_new_fields(fixture):
    """pwl points, linear coefficients and per-output methods survive the artifact's
    embedded rule description (what ``export --check`` rebuilds the engine from)."""
    from fuzzytune.export.freeze import describe_rulebase, rulebase_from_description

    rb = load_rulebase(ROOT / "tests" / "data" / "rulebases" / f"{fixture}.toml")
    back = rulebase_from_description(json.loads(json.dumps(describe_rulebase(rb))))
    assert back.inputs == rb.inputs and back.outputs == rb.outputs and back.rules == rb.rules
    assert all(back.methods_for(o) == rb.methods_for(o) for o in rb.output_names)


def test_check_of_a_sugeno_rule_base_artifact(tmp_path):
    """``export --check`` rebuilds the engine from the embedded description: a Sugeno
    artifact (linear coefficients, pwl inputs) checks OK against it."""
    rb = load_rulebase(ROOT / "tests" / "data" / "rulebases" / "sugeno3.toml")
    res = freeze(rb, tmp_path / "s.json", evaluator="rulebase")
    assert res.modes == {"power": "sugeno"}
    checked = check_artifact(res.path, points=300, seed=4)
    assert checked.ok and checked.max_error <= 1e-9 * 100
