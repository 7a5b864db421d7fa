"""Artifacts and C carry hold_previous outputs and Takagi-Sugeno formula terms (issue 20).

fuzzylite 6's own takagi-sugeno/approximation: ``trueFx`` is the formula ``sin(inputX)/inputX``
(nan at 0, where its rule fires), ``diffFx`` the formula ``fabs(outputFx-trueFx)`` of two
earlier outputs; in the .fll ``outputFx`` and ``trueFx`` lock their previous value. The live
engine (StatefulEngine), the frozen runtime (batch and the live step path) and the generated
C (compiled once per artifact) agree on a sequence of points, rows where no rule fires
included, to 1e-9 of the range (nan where the engine gives nan).
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fuzzytune import frozen
from fuzzytune.engines.stateful import StatefulEngine
from fuzzytune.errors import ExportError
from fuzzytune.export.c import export_c
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.fis import load_fis
from fuzzytune.formats.fll import load_fll
from fuzzytune.formats.toml import loads_rulebase

CORPUS = Path(__file__).parent / "data" / "corpus" / "fuzzylite-6.0" / "takagi-sugeno"
CC = shutil.which("cc") or shutil.which("gcc")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1"]
#: in time order: rows 1-3, 5 and the last fire no rule of outputFx (0 and 10 are outside
#: every triangle; -1 and 11 are clipped there); 0 makes trueFx nan where its rule fires
SEQUENCE = [5.0, 0.0, 10.0, -1.0, 3.3, 11.0, 0.5, 9.99, 10.0, 2.0, 7.25, 4.5, 0.0]


#: two held outputs: a Mamdani one (pieces; no rule in 4 < u < 6) and a Sugeno one mixing a
#: linear term, a constant and a formula of an input and the earlier output (wtsum)
HAND = """
[inputs.u]
range = [0, 10]
terms.lo = { kind = "tri", a = 0, b = 0, c = 4 }
terms.hi = { kind = "tri", a = 6, b = 10, c = 10 }
[inputs.v]
range = [-1, 1]
terms.neg = { kind = "trap", a = -1, b = -1, c = -0.5, d = 0.2 }
terms.pos = { kind = "trap", a = -0.2, b = 0.5, c = 1, d = 1 }
[outputs.a]
range = [0, 1]
hold_previous = true
default = 0.2
terms.s = { kind = "tri", a = 0, b = 0, c = 1 }
terms.b = { kind = "tri", a = 0, b = 1, c = 1 }
[outputs.b]
range = [-5, 5]
hold_previous = true
default = 0.5
defuzzification = "wtsum"
terms.lin = { kind = "linear", constant = 1.0, coefficients = { u = 0.5, v = -2.0 } }
terms.f = { kind = "formula", formula = "max(a, v) * u % 3 + pow(a, 2) - gt(v, 0.3)" }
terms.c = { kind = "constant", value = 0.25 }
[rules]
list = [
  "if u is lo then a is s",
  "if u is hi then a is b",
  "if u is lo and v is neg then b is lin",
  "if u is hi and v is pos then b is f",
  "if u is hi and v is neg then b is c",
]
"""


def _rb_fis():
    """The .fis has no default for outputFx (no rule fires at 0 and 10): 0 here."""
    rb = load_fis(CORPUS / "approximation.fis")
    outs = (dataclasses.replace(rb.outputs[0], default=0.0),) + tuple(rb.outputs[1:])
    return rb.replace(outputs=outs)


def _points() -> np.ndarray:
    rng = np.random.default_rng(3)
    return np.array(SEQUENCE + rng.uniform(-0.5, 10.5, 60).tolist())[:, None]


def _close(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """Equal within ``tol`` where finite, the same nan/inf where not."""
    same = (np.isnan(a) & np.isnan(b)) | (a == b)
    return bool(np.all(same | (np.abs(a - b) <= tol)))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Both artifacts frozen, their C compiled into one shared library (once)."""
    tmp = tmp_path_factory.mktemp("stateful")
    out = {}
    sources = []
    cases = (
        ("fll", load_fll(CORPUS / "approximation.fll")),
        ("fis", _rb_fis()),
        ("hand", loads_rulebase(HAND, source="hand.toml")),
        # a conclusion hedge on the formula term's rule (fuzzylite's, on the degree)
        ("hedge", loads_rulebase(HAND.replace("b is f", "b is very f"), source="h.toml")),
    )
    for name, rb in cases:
        path = tmp / f"{name}.json"
        result = freeze(rb, path)
        h, c = export_c(path, tmp, name=f"ap_{name}")
        sources.append(c)
        out[name] = (rb, path, result, c)
    lib = None
    if CC is not None:
        so = tmp / "libstateful.so"
        proc = subprocess.run(
            [CC, *FLAGS, "-shared", "-fPIC", "-o", str(so), *map(str, sources), "-lm"],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0, proc.stderr
        lib = ctypes.CDLL(str(so))
    return out, lib


def test_fll_freezes_to_a_stateful_rule_base_artifact(built):
    arts, _ = built
    rb, path, result, _ = arts["fll"]
    assert result.evaluator == "rulebase" and "hold_previous" in result.reason
    doc = json.loads(path.read_text())
    assert doc["version"] == 3
    outs = doc["content"]["outputs"]
    assert [o.get("hold_previous", False) for o in outs] == [True, True, False]
    assert outs[1]["terms"][0]["formula"] == [
        "seq", ["/"], [["call", "sin", [["var", "inputX"]]], ["var", "inputX"]]
    ]  # fmt: skip
    assert doc["content"]["provenance"]["engine"] == "fuzzytune.engines.stateful.StatefulEngine"
    ctrl = frozen.load(path)
    assert ctrl.stateful and ctrl.meta["hold_previous"] == ["outputFx", "trueFx"]


@pytest.mark.parametrize("which", ["fll", "fis"])
def test_engine_runtime_and_c_agree_on_a_sequence(built, which):
    arts, lib = built
    rb, path, _, _ = arts[which]
    X = _points()
    want = StatefulEngine(rb).evaluate_array(X)
    tol = 1e-9 * 2.0  # every output's range is [-1, 1]
    assert np.isnan(want[1, 1]) and np.isnan(want[1, 2])  # sin(0)/0 where its rule fired
    if which == "fll":  # held: no rule of outputFx fires at 0, 10, -1, 11
        assert want[1:4, 0].tolist() == [want[0, 0]] * 3 and want[5, 0] == want[4, 0]
        assert want[2, 1] == pytest.approx(math.sin(10.0) / 10.0)
    else:  # the default, which diffFx then reads
        assert want[1:4, 0].tolist() == [0.0] * 3
    assert want[2, 2] == pytest.approx(abs(want[2, 0] - want[2, 1]), abs=1e-15)
    ctrl = frozen.load(path)
    assert _close(ctrl.evaluate(X), want, tol)
    assert _close(ctrl.evaluate(X[4:]), StatefulEngine(rb).evaluate_array(X[4:]), tol)
    live = StatefulEngine(rb)
    for _ in range(2):  # the live path, twice: reset() starts it afresh
        ctrl.reset()
        got = np.array([ctrl.evaluate_point(row) for row in X.tolist()])
        assert _close(got, want, tol)
    steps = np.array([list(live.step_all(inputX=float(v)).values()) for v in X[:, 0]])
    assert _close(steps, want, tol)
    if lib is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    m = 3
    C = np.empty_like(want)
    if which == "fll":
        state = (ctypes.c_double * m)()
        lib.ap_fll_state_init(state)
        run = lib.ap_fll_eval_state
        for i, v in enumerate(X[:, 0].tolist()):
            inp, out = (ctypes.c_double * 1)(v), (ctypes.c_double * m)()
            assert run(state, inp, out) in (0, 1)  # ok, or clipped
            C[i] = out[:]
        # the stateless entry: one point from no previous value (row 1 alone holds nothing)
        inp, out = (ctypes.c_double * 1)(0.0), (ctypes.c_double * m)()
        assert lib.ap_fll_eval(inp, out) == 16  # no rule, no default, no hold
    else:
        run = lib.ap_fis_eval
        for i, v in enumerate(X[:, 0].tolist()):
            inp, out = (ctypes.c_double * 1)(v), (ctypes.c_double * m)()
            assert run(inp, out) in (0, 1, 8, 9)  # ok, clipped, defaulted
            C[i] = out[:]
    assert _close(C, want, tol)


def test_c_state_is_caller_owned(built):
    arts, _ = built
    source = arts["fll"][3].read_text()
    header = arts["fll"][3].with_suffix(".h").read_text()
    assert "typedef struct {" in header and "} ap_fll_state;" in header
    assert "int ap_fll_eval_state(ap_fll_state *s, const double *inputs, double *outputs);" in (
        header
    )
    assert "static double previous" not in source and "malloc" not in source
    assert "ap_fis_state" not in arts["fis"][3].with_suffix(".h").read_text()


def test_table_refused_for_hold_and_a_formula_output_tabulates(built, tmp_path):
    arts, _ = built
    with pytest.raises(ExportError) as err:
        freeze(arts["fll"][0], tmp_path / "t.json", evaluator="table")
    assert "outputs.outputFx.hold_previous: a table cannot hold" in str(err.value)
    assert "\n" not in str(err.value)
    rb = _rb_fis()  # no hold: away from 0 (nan) and 10 (the default: a jump), its formulas tabulate
    result = freeze(rb, tmp_path / "t.json", ranges={"inputX": (0.5, 9.5)})
    assert result.evaluator == "table"
    X = np.linspace(0.5, 9.5, 301)[:, None]
    gap = np.abs(
        frozen.load(tmp_path / "t.json").evaluate(X) - StatefulEngine(rb).evaluate_array(X)
    )
    assert gap.max() <= result.bound


def _tampered(path: Path, tmp: Path, edit, version: int | None = None) -> Path:
    doc = json.loads(path.read_text())
    edit(doc["content"])
    if version is not None:
        doc["version"] = version
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    out = tmp / "bad.json"
    out.write_text(json.dumps(doc))
    return out


TAMPER = [
    (
        lambda c: c["outputs"][0].update(hold_previous="yes"),
        None,
        "outputs[0].hold_previous: expected true or false",
    ),
    (lambda c: c["outputs"][0].update(hold_previous=True), 2, "hold_previous needs a version-3"),
    (
        lambda c: c["outputs"][1]["terms"][0].update(formula=["var", "diffFx"]),
        None,
        "outputs[1].terms[0].formula: a formula term reads the inputs and the outputs declared "
        "before its own (inputX, outputFx)",
    ),
    (
        lambda c: c["outputs"][2]["terms"][0].update(formula=["call", "nosuch", []]),
        None,
        "outputs[2].terms[0].formula[1]",
    ),
    (
        lambda c: c["outputs"][2]["terms"][0].update(coefficients=[0.0, 1.0]),
        None,
        "outputs[2].terms[0]",
    ),
]


@pytest.mark.parametrize(("edit", "version", "message"), TAMPER)
def test_bad_new_fields_are_refused_in_one_line(built, tmp_path, edit, version, message):
    src = built[0]["fis"][1]  # version 3 (formulas), no hold
    if version == 2:
        doc = json.loads(src.read_text())
        assert doc["version"] == 3
    bad = _tampered(src, tmp_path, edit, version)
    with pytest.raises(ExportError) as err:
        frozen.load(bad)
    text = str(err.value)
    assert message in text and "\n" not in text, text


@pytest.mark.parametrize("which", ["hand", "hedge"])
def test_mamdani_and_mixed_sugeno_held_outputs_in_runtime_and_c(built, which):
    """500 rows in order (80 in the gap of output a, many where no rule of b fires): engine,
    batch, live path and C's NAME_eval_state agree to 1e-9 of the range."""
    arts, lib = built
    rb, path, result, _ = arts[which]
    assert result.modes == {"a": "pieces", "b": "sugeno"}
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.uniform(-1, 11, 500), rng.uniform(-1.2, 1.2, 500)])
    want = StatefulEngine(rb).evaluate_array(X)
    gap = (X[:, 0] > 4) & (X[:, 0] < 6)
    assert gap.sum() > 50 and np.all(np.isfinite(want))
    held = np.flatnonzero(gap[1:]) + 1  # no rule of a fires: a keeps the row before's value
    assert np.array_equal(want[held, 0], want[held - 1, 0])
    tol = 1e-9 * 10.0
    ctrl = frozen.load(path)
    assert np.abs(ctrl.evaluate(X) - want).max() <= tol
    ctrl.reset()
    live = np.array([ctrl.evaluate_point(row) for row in X.tolist()])
    assert np.abs(live - want).max() <= tol
    assert ctrl.previous == {"a": live[-1, 0], "b": live[-1, 1]}
    if lib is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    state = (ctypes.c_double * 2)()
    getattr(lib, f"ap_{which}_state_init")(state)
    run = getattr(lib, f"ap_{which}_eval_state")
    C = np.empty_like(want)
    for i, row in enumerate(X.tolist()):
        inp, out = (ctypes.c_double * 2)(*row), (ctypes.c_double * 2)()
        assert run(state, inp, out) in (0, 1, 8, 9)
        C[i] = out[:]
    assert np.abs(C - want).max() <= tol
    if which == "hedge":  # the hedge acts (not the unhedged controller)
        plain = StatefulEngine(arts["hand"][0]).evaluate_array(X)
        assert np.abs(plain - want).max() > 0.1


def test_check_artifact_replays_the_held_sequence(built):
    """``export --check``: the embedded description keeps hold_previous, so the live engine
    rebuilt from it is StatefulEngine and the random points are one sequence."""
    from fuzzytune.export.freeze import check_artifact

    arts, _ = built
    path = arts["hand"][1]
    doc = json.loads(path.read_text())
    described = {v["name"]: v.get("hold_previous") for v in doc["content"]["rulebase"]["outputs"]}
    assert described == {"a": True, "b": True}
    result = check_artifact(path, points=1500)
    assert result.ok and result.max_error <= 1e-9 * 10 and result.scalar_max_error <= 1e-9 * 10


def test_artifact_and_c_reproduce_fuzzylites_own_table(built):
    """fuzzylite 6's approximation.fld (its own engine, rows in order, lock-previous on),
    from the second row (the first, x = 0, is fuzzylite's nan default: fuzzytune has none
    there and refuses), against the artifact's batch and the C, to the file's 9 decimals."""
    arts, lib = built
    table = np.loadtxt(CORPUS / "approximation.fld", skiprows=1)[1:]
    X, ref = table[:, :1], table[:, 1:]
    ctrl = frozen.load(arts["fll"][1])
    assert np.abs(ctrl.evaluate(X) - ref).max() <= 1e-8
    if lib is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    state = (ctypes.c_double * 3)()
    lib.ap_fll_state_init(state)
    for row, want in zip(X[:, 0].tolist(), ref):
        inp, out = (ctypes.c_double * 1)(row), (ctypes.c_double * 3)()
        assert lib.ap_fll_eval_state(state, inp, out) == 0
        assert np.abs(np.array(out[:]) - want).max() <= 1e-8
