"""Issue 20, "export any controller": every method and kind the engine evaluates is carried
by the rule-base artifact (version 3) and its C, to round-off of the engine.

fuzzylite's norms as and / or / implication / aggregation, ``mom_first``, the Tsukamoto
readings (``wtaver``, ``wtsum``, ``wtaver_fl6``, ``wtsum_fl6``), conclusion hedges, hedged
input terms, fuzzylite's concave / cosine / spike / semiellipse / binary / arc terms and
Function terms (their parsed tree). Each small rule file below is frozen as its rule base;
the frozen runtime (vectorized and scalar) and the C (all controllers in ONE translation
unit, one compile, ``-std=c99 -Wall -Wextra -Werror -pedantic``) agree with FastEngine to
1e-9 of each output's range on random points and the golden vectors.

Independence: the engine itself is checked against pyfuzzylite on these features
(tests/test_formats_hedges_norms.py: norms and hedged terms; test_conclusion_hedges.py;
test_tsukamoto.py; test_mom_first.py; test_mf_kinds_fuzzylite.py: the fuzzylite kinds;
test_expression.py: formulas); the hand-computed checks here cover what is new in the C
(numpy's remainder sign and half-to-even rounding in a formula).
"""

from __future__ import annotations

import copy
import ctypes
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fuzzytune import frozen
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import ExportError
from fuzzytune.export.c import export_c
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import loads_rulebase

CC = shutil.which("cc") or shutil.which("gcc")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
TNORMS = list(frozen.TNORMS)  # min, prod, bounded_difference, ... (7)
SNORMS = list(frozen.SNORMS)  # max, probor, bounded_sum, ... (8)

#: three inputs of fuzzylite's kinds and hedged terms; conclusion hedges; a Gaussian, a
#: triangle and a trapezoid output (sampled under the norms)
NORMS = """
name = "{name}"
[methods]
and = "{and_}"
or = "{or_}"
implication = "{imp}"
aggregation = "{agg}"
defuzzification = "{defuzz}"
resolution = 101
[inputs.x]
range = [0.0, 10.0]
terms.lo = {{ kind = "concave", inflection = 4.0, end = 0.0 }}
terms.mid = {{ kind = "cosine", center = 5.0, width = 6.0 }}
terms.hi = {{ kind = "arc", start = 4.0, end = 10.0 }}
terms.very_hi = {{ kind = "hedge", hedges = ["very"], of = "hi" }}
[inputs.y]
range = [-1.0, 1.0]
terms.neg = {{ kind = "spike", center = -0.5, width = 2.0 }}
terms.pos = {{ kind = "semiellipse", start = -0.2, end = 1.0 }}
terms.sw = {{ kind = "hedge", hedges = ["somewhat", "extremely"], of = "pos" }}
terms.on = {{ kind = "binary", start = 0.3, direction = 1.0 }}
[inputs.z]
range = [0.0, 1.0]
terms.sel = {{ kind = "hedge", hedges = ["seldom"], of = "a" }}
terms.a = {{ kind = "tri", a = 0.0, b = 0.3, c = 0.8 }}
terms.b = {{ kind = "gauss", mean = 0.8, sigma = 0.2 }}
[outputs.u]
range = [0.0, 100.0]
default = 50.0
terms.small = {{ kind = "gauss", mean = 15.0, sigma = 12.0 }}
terms.medium = {{ kind = "tri", a = 25.0, b = 50.0, c = 75.0 }}
terms.large = {{ kind = "trap", a = 60.0, b = 85.0, c = 100.0, d = 100.0 }}
[rules]
list = [
    "if x is very_hi and y is sw then u is large",
    "if x is lo or y is neg then u is small",
    "if x is mid and z is sel then u is medium",
    "if not x is mid and y is on and z is b then u is very medium with 0.6",
    "if x is lo and y is pos or z is a then u is somewhat large",
    "if x is hi or y is neg or z is b then u is extremely seldom small with 0.8",
]
"""
DEFUZZ = ["centroid", "bisector", "mom_first", "mom", "som", "lom", "mom_first", "centroid"]
#: eight controllers: every T-norm as and and as implication, every S-norm as or and as
#: aggregation, every sampled defuzzification (mom_first twice)
NORM_CASES = {
    f"norms{k}": {
        "and_": TNORMS[k % 7],
        "or_": SNORMS[k],
        "imp": TNORMS[(k + 3) % 7],
        "agg": SNORMS[(k + 5) % 8],
        "defuzz": DEFUZZ[k],
    }
    for k in range(8)
}

#: conclusion hedges on every other mode: the kernel's exact trap/tri geometry (pieces),
#: mom_first on trap/tri (sampled, as fuzzylite), Sugeno and singleton outputs
MIXED = """
name = "mixed"
[methods]
and = "min"
or = "max"
aggregation = "max"
defuzzification = "centroid"
[inputs.x]
range = [0.0, 1.0]
terms.lo = { kind = "tri", a = 0.0, b = 0.0, c = 0.7 }
terms.hi = { kind = "gauss", mean = 0.8, sigma = 0.25 }
[inputs.y]
range = [0.0, 1.0]
terms.lo = { kind = "s", a = 0.0, b = 0.9 }
terms.hi = { kind = "z", a = 0.2, b = 1.0 }
[outputs.p]
range = [-10.0, 10.0]
default = 0.0
terms.n = { kind = "trap", a = -10.0, b = -10.0, c = -6.0, d = -1.0 }
terms.z = { kind = "tri", a = -4.0, b = 0.0, c = 4.0 }
terms.q = { kind = "trap", a = 1.0, b = 6.0, c = 10.0, d = 10.0 }
[outputs.f]
range = [-10.0, 10.0]
default = 0.0
defuzzification = "mom_first"
resolution = 401
terms.n = { kind = "trap", a = -10.0, b = -10.0, c = -6.0, d = -1.0 }
terms.z = { kind = "tri", a = -4.0, b = 0.0, c = 4.0 }
terms.q = { kind = "trap", a = 1.0, b = 6.0, c = 10.0, d = 10.0 }
[outputs.g]
range = [0.0, 100.0]
default = 0.0
defuzzification = "wtaver"
terms.off = { kind = "constant", value = 5.0 }
terms.lin = { kind = "linear", constant = 20.0, coefficients = { x = 30.0, y = 40.0 } }
[outputs.s]
range = [0.0, 100.0]
default = 50.0
defuzzification = "mom"
terms.a = { kind = "singleton", value = 10.0 }
terms.b = { kind = "singleton", value = 60.0 }
terms.c = { kind = "singleton", value = 90.0 }
[rules]
list = [
    "if x is lo and y is lo then p is very n and f is somewhat n and g is very off and s is very a",
    "if x is hi then p is q and f is extremely q and g is lin and s is c",
    "if y is hi then p is seldom z and f is z and g is somewhat lin and s is somewhat b",
    "if x is lo or y is hi then p is somewhat q and f is very z and g is off and s is extremely b",
]
"""

#: Tsukamoto over every monotonic kind (arc: not under fuzzylite 5/6's formulas), with a
#: conclusion hedge
TSUKAMOTO = """
name = "{name}"
[methods]
defuzzification = "{defuzz}"
[inputs.x]
range = [0.0, 1.0]
terms.lo = {{ kind = "tri", a = 0.0, b = 0.0, c = 0.7 }}
terms.hi = {{ kind = "gauss", mean = 0.8, sigma = 0.25 }}
[inputs.y]
range = [0.0, 1.0]
terms.lo = {{ kind = "s", a = 0.0, b = 0.9 }}
terms.hi = {{ kind = "z", a = 0.2, b = 1.0 }}
[outputs.v]
range = [0.0, 10.0]
default = 5.0
terms.down = {{ kind = "trap", a = 0.0, b = 0.0, c = 3.0, d = 8.0 }}
terms.z = {{ kind = "z", a = 1.0, b = 7.0 }}
terms.sig = {{ kind = "sigmoid", center = 5.0, slope = 1.5 }}
terms.s = {{ kind = "s", a = 2.0, b = 9.0 }}
terms.up = {{ kind = "trap", a = 1.0, b = 6.0, c = 10.0, d = 10.0 }}
terms.cc = {{ kind = "concave", inflection = 3.0, end = 8.0 }}
{arc}
[rules]
list = [
    "if x is lo and y is lo then v is up",
    "if x is hi then v is down",
    "if y is hi then v is sig with 0.9",
    "if x is lo or y is hi then v is s",
    "if x is hi and y is lo then v is very z",
    "if y is lo then v is cc",
    {arc_rule}
]
"""
ARC = 'terms.arc = { kind = "arc", start = 9.0, end = 2.0 }'

#: fuzzylite Function terms (inputs: C from the parsed tree; output: sampled) under a
#: product and and a bounded-sum or; numpy's % (sign of the divisor) and round (half to
#: even: round(2.5) = 2 at y = 1, a golden corner)
FUNCTION = """
name = "func"
[methods]
and = "prod"
or = "bounded_sum"
implication = "min"
aggregation = "max"
defuzzification = "centroid"
resolution = 201
[inputs.x]
range = [0.0, 4.0]
terms.bump = { kind = "function", formula = "exp(-(x - 2)^2 / 0.5) * (1 - 0.1 * sin(3 * x))" }
terms.vb = { kind = "hedge", hedges = ["very"], of = "bump" }
terms.lo = { kind = "tri", a = 0.0, b = 0.0, c = 2.5 }
[inputs.x.terms.ramp]
kind = "function"
formula = "min(1, max(0, x % 1.5 + lt(x, 1) * 0.2 - atan2(x, 4) / pi))"
[inputs.y]
range = [-1.0, 1.0]
terms.p = { kind = "function", formula = "(x + 1) / 2 * (gt(x, -0.5) and !ge(x, 0.9) or 0)" }
[inputs.y.terms.q]
kind = "function"
formula = "0.4 * fabs(x) ** 1.5 + 0.25 * ((x - 1) % 0.7) + 0.05 * (round(x * 2.5) + 3)"
[outputs.u]
range = [0.0, 10.0]
default = 5.0
terms.a = { kind = "trap", a = 0.0, b = 0.0, c = 2.0, d = 5.0 }
terms.b = { kind = "tri", a = 3.0, b = 5.0, c = 7.0 }
terms.c = { kind = "function", formula = "max(0, 1 - abs(x - 8) / 2)" }
[rules]
list = [
    "if x is bump and y is p then u is b",
    "if x is ramp or y is q then u is a",
    "if x is vb then u is c",
    "if x is lo and not y is p or y is q then u is somewhat c",
]
"""


def _sources() -> dict[str, str]:
    out = {name: NORMS.format(name=name, **m) for name, m in NORM_CASES.items()}
    out["mixed"] = MIXED
    for d in ("wtaver", "wtsum", "wtaver_fl6", "wtsum_fl6"):
        fl6 = d.endswith("_fl6")
        out[f"tsuk_{d}"] = TSUKAMOTO.format(
            name=f"tsuk_{d}",
            defuzz=d,
            arc="" if fl6 else ARC,
            arc_rule="" if fl6 else '"if x is lo then v is arc",',
        )
    out["func"] = FUNCTION
    return out


CASES = list(_sources())
MODES = {
    **{name: {"u": "sampled"} for name in NORM_CASES},
    "mixed": {"p": "pieces", "f": "sampled", "g": "sugeno", "s": "singleton"},
    **{f"tsuk_{d}": {"v": "tsukamoto"} for d in ("wtaver", "wtsum", "wtaver_fl6", "wtsum_fl6")},
    "func": {"u": "sampled"},
}


def _power_artifact(art: Path, d: Path) -> Path:
    """``art`` with every ``very`` hedge (input terms and conclusions) written as Octave's
    ``power 2`` (y^2: the same degrees to an ulp), hash recomputed."""
    doc = json.loads(art.read_text())
    content = doc["content"]
    lists = [t["hedges"] for v in content["inputs"] for t in v["terms"] if "hedges" in t]
    lists += [h for o in content["outputs"] for h in o.get("hedges", [])]
    n = 0
    for hs in lists:
        for i, name in enumerate(hs):
            if name == "very":
                hs[i] = "power 2"
                n += 1
    assert n >= 2  # an input term and a conclusion
    doc["content_sha256"] = frozen.content_sha256(content)
    d.mkdir(exist_ok=True)
    out = d / "power.json"
    out.write_text(json.dumps(doc))
    return out


class _Built:
    def __init__(self, name: str, rb, art: Path) -> None:
        self.name, self.rb, self.art = name, rb, art
        self.ctrl = frozen.load(art)
        self.span = np.array([hi - lo for lo, hi in self.ctrl.output_ranges.values()])
        lo = np.array([v.range[0] for v in rb.inputs])
        hi = np.array([v.range[1] for v in rb.inputs])
        X = lo + (hi - lo) * np.random.default_rng(2026).random((800, len(lo)))
        self.X = np.vstack([self.ctrl._rules.golden_inputs, X])
        self.Y = FastEngine(rb).evaluate_array(self.X)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("methods")
    out = {}
    for name, text in _sources().items():
        rb = loads_rulebase(text, source=str(d / f"{name}.toml"))
        result = freeze(rb, d / f"{name}.json", evaluator="rulebase")
        assert result.modes == MODES[name], name
        out[name] = _Built(name, rb, d / f"{name}.json")
    return out


@pytest.fixture(scope="module")
def clib(built, tmp_path_factory):
    """Every controller's C in one translation unit, compiled once."""
    if CC is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    d = tmp_path_factory.mktemp("methods_c")
    sources = [export_c(b.art, d, name=f"m_{name}")[1] for name, b in built.items()]
    sources.append(export_c(_power_artifact(built["norms1"].art, d), d, name="m_power")[1])
    unit = d / "all.c"
    unit.write_text("".join(f'#include "{s.name}"\n' for s in sources))
    lib = d / "libmethods.so"
    proc = subprocess.run(
        [CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib), str(unit), "-lm"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[:4000]
    return ctypes.CDLL(str(lib)), {s.stem: s.read_text() for s in sources}


def test_cases_cover_every_norm_and_method():
    """Each T-norm is an and and an implication, each S-norm an or and an aggregation."""
    ms = NORM_CASES.values()
    assert {m["and_"] for m in ms} == set(TNORMS) == {m["imp"] for m in ms}
    assert {m["or_"] for m in ms} == set(SNORMS) == {m["agg"] for m in ms}
    assert {m["defuzz"] for m in ms} == set(frozen.SAMPLED_DEFUZZIFICATIONS)


@pytest.mark.parametrize("name", CASES)
def test_runtime_agrees_with_the_engine(built, name):
    """The frozen runtime's vectorized and scalar paths against FastEngine, 1e-9 of range."""
    b = built[name]
    assert b.ctrl.meta["version"] == 3
    assert b.ctrl.max_error <= 1e-9 * max(1.0, b.span.max())
    err = np.abs(b.ctrl.evaluate(b.X) - b.Y) / b.span
    assert err.max() <= 1e-9, err.max(axis=0)
    n = 40
    scalar = np.array([b.ctrl.evaluate_point(row) for row in b.X[:n].tolist()])
    assert (np.abs(scalar - b.Y[:n]) / b.span).max() <= 1e-9


@pytest.mark.parametrize("name", CASES)
def test_c_agrees_with_the_engine(built, clib, name):
    """The C of each controller (one compile for all) against FastEngine, 1e-9 of range,
    on the golden vectors and random points."""
    lib, texts = clib
    b = built[name]
    fn = getattr(lib, f"m_{name}_eval")
    fn.restype = ctypes.c_int
    k, m = b.X.shape[1], b.Y.shape[1]
    C = np.empty_like(b.Y)
    for i, row in enumerate(b.X.tolist()):
        out = (ctypes.c_double * m)()
        status = fn((ctypes.c_double * k)(*row), out)
        assert status in (0, 8), (status, row)  # OK or DEFAULTED
        C[i] = out[:]
    err = np.abs(C - b.Y) / b.span
    assert err.max() <= 1e-9, err.max(axis=0)


def test_formula_c_matches_numpy_remainder_and_rounding(built, clib):
    """Hand-computed: the formula term q at y = 1 is 0.4 + 0.25 * ((1 - 1) % 0.7) + 0.05 *
    (round(2.5) + 3) = 0.4 + 0 + 0.25 (numpy rounds half to even: 2), and at y = -1 it is
    0.4 + 0.25 * ((-2) % 0.7 = 0.1, the divisor's sign) + 0.05 * (round(-2.5) + 3 = 1); the
    runtime computes those degrees, and the C (C's round() would give 3 and fmod -0.6)
    reproduces the engine there."""
    ctrl = built["func"].ctrl
    (a, kind, tree) = ctrl._rules.columns[5]
    assert kind == "function" and a == 1
    got = frozen.membership("function", tree, np.array([1.0, -1.0]))
    np.testing.assert_allclose(got, [0.65, 0.4 + 0.025 + 0.05], rtol=0, atol=1e-15)
    lib, texts = clib
    assert "nearbyint(" in texts["m_func"] and "m_func_f_rem(" in texts["m_func"]
    fn = lib.m_func_eval
    b = built["func"]
    for x in (0.3, 2.0, 3.9):
        for y in (1.0, -1.0):
            out = (ctypes.c_double * 1)()
            fn((ctypes.c_double * 2)(x, y), out)
            want = FastEngine(b.rb).evaluate_array(np.array([[x, y]]))[0, 0]
            assert abs(out[0] - want) <= 1e-9 * 10


def test_power_hedges_in_the_runtime_and_the_c(built, clib):
    """Octave's ``power P`` hedge (the importers' y^P): ``power 2`` in place of ``very`` loads
    (its golden vectors, the engine's with ``very``, still hold) and the C agrees with the
    engine; a bad exponent is one line."""
    lib, texts = clib
    assert "pow(y, p)" in texts["m_power"]
    b = built["norms1"]
    ctrl = frozen.load(_power_artifact(b.art, b.art.parent / "p"))
    assert (np.abs(ctrl.evaluate(b.X) - b.Y) / b.span).max() <= 1e-9
    fn = lib.m_power_eval
    k = b.X.shape[1]
    for row, want in zip(b.X[:300].tolist(), b.Y[:300, 0]):
        out = (ctypes.c_double * 1)()
        fn((ctypes.c_double * k)(*row), out)
        assert abs(out[0] - want) <= 1e-9 * b.span[0]
    doc = json.loads(_power_artifact(b.art, b.art.parent / "p").read_text())
    doc["content"]["outputs"][0]["hedges"][0] = ["power -1"]
    path = _write(doc, b.art.parent / "p" / "bad.json")
    with pytest.raises(ExportError, match=r"hedges\[0\]\[0\]: expected one of .* 'power P'"):
        frozen.load(path)


def test_plain_rule_bases_stay_version_2(tmp_path):
    """An artifact that needs nothing of version 3 is written as version 2 (older runtimes
    read it) and loads; one that does says 3; a version-3 feature under version 2 is
    refused (test_new_fields_are_validated_in_one_line)."""
    rb = loads_rulebase(MIXED.replace('defuzzification = "mom_first"', ""), source="m.toml")
    plain = rb.replace(rules=tuple(r.__class__(r.antecedent, r.consequents) for r in rb.rules))
    freeze(plain, tmp_path / "plain.json", evaluator="rulebase")
    assert json.loads((tmp_path / "plain.json").read_text())["version"] == 2
    ctrl = frozen.load(tmp_path / "plain.json")
    X = np.random.default_rng(5).random((200, 2))
    Y = FastEngine(plain).evaluate_array(X)
    assert np.abs(ctrl.evaluate(X) - Y).max() <= 1e-9 * 100
    freeze(rb, tmp_path / "hedged.json", evaluator="rulebase")
    assert json.loads((tmp_path / "hedged.json").read_text())["version"] == 3


def test_a_version_2_artifact_written_before_version_3_still_loads():
    """tests/data/frozen/singleton_cogs.v2.json was written by the version-2 writer (fuzzytune
    before this change, tests/data/rulebases/singleton_cogs.toml): it loads (hash, fields,
    golden vectors) and runs as the engine."""
    data = Path(__file__).resolve().parent / "data"
    ctrl = frozen.load(data / "frozen" / "singleton_cogs.v2.json")
    assert ctrl.meta["version"] == 2
    from fuzzytune.formats.toml import load_rulebase

    rb = load_rulebase(data / "rulebases" / "singleton_cogs.toml")
    X = np.random.default_rng(9).random((200, 2)) * [5.0, 10.0]
    assert np.abs(ctrl.evaluate(X) - FastEngine(rb).evaluate_array(X)).max() <= 1e-9 * 100


def test_check_artifact_on_version_3(built):
    """``fuzzytune export --check``'s comparison with the live engine (rebuilt from the
    embedded description) passes on version-3 artifacts."""
    from fuzzytune.export.freeze import check_artifact

    for name in ("norms4", "tsuk_wtsum_fl6", "func"):
        result = check_artifact(built[name].art, points=300, seed=1)
        assert result.ok and result.max_error <= 1e-9 * 100, (name, result.max_error)


def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


def _write(doc: dict, path: Path) -> Path:
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    path.write_text(json.dumps(doc))
    return path


def _in(doc, *keys):
    node = doc["content"]
    for key in keys:
        node = node[key]
    return node


def _col(doc, name):
    """(input index, term index) of a named input term."""
    for a, v in enumerate(doc["content"]["inputs"]):
        for t, term in enumerate(v["terms"]):
            if term["name"] == name:
                return a, t
    raise KeyError(name)


TAMPER = [
    # (case, edit(doc), expected text in the one-line error)
    ("norms1", lambda d: _in(d)["outputs"][0].update(aggregation="einstein_max"), "aggregation"),
    ("norms1", lambda d: _in(d).update({"and": "einstein_sum"}), "content.and"),
    ("norms1", lambda d: d.update(version=2), "needs a version-3 rule-base artifact"),
    ("norms1", lambda d: _in(d)["outputs"][0].update(hedges=[["very"]]), "one per rule entry"),
    ("norms1", lambda d: _in(d)["outputs"][0]["hedges"][0].append("really"), "hedges[0][0]"),
    (
        "norms1",
        lambda d: _in(d, "inputs", 0, "terms", _col(d, "very_hi")[1]).update(hedges=[]),
        "hedge names",
    ),
    (
        "norms1",
        lambda d: _in(d, "inputs", 1, "terms", _col(d, "on")[1]).update(params=[0.3, 0.0]),
        "binary needs direction +1 or -1",
    ),
    (
        "norms1",
        lambda d: _in(d, "inputs", 0, "terms", _col(d, "lo")[1]).update(params=[2.0, 2.0]),
        "concave needs inflection != end",
    ),
    (
        "mixed",
        lambda d: _in(d)["outputs"][2].update(mode="sampled"),
        "missing key(s)",
    ),
    (
        "tsuk_wtaver",
        lambda d: _in(d)["outputs"][0]["terms"][0].update(params=[0.0, 2.0, 3.0, 8.0]),
        "one shoulder open",
    ),
    (
        "tsuk_wtaver_fl6",
        lambda d: _in(d)["outputs"][0]["terms"][0].update(kind="arc", params=[9.0, 2.0]),
        "terms[0].kind",
    ),
    ("tsuk_wtsum", lambda d: _in(d)["outputs"][0].update(defuzzification="wtmean"), "wtaver"),
    (
        "func",
        lambda d: _in(d, "inputs", 0, "terms", 0)["formula"].__setitem__(0, "eval"),
        "formula node",
    ),
    (
        "func",
        lambda d: _in(d, "inputs", 0, "terms", 0).update(formula=["var", "y"]),
        "reads only x",
    ),
    (
        "func",
        lambda d: _in(d, "inputs", 0, "terms", 0).update(formula=["call", "system", []]),
        "formula[1]",
    ),
    (
        "func",
        lambda d: _in(d, "inputs", 0, "terms", 0).update(formula=["call", "sin", []]),
        "sin takes 1 argument",
    ),
    (
        "func",
        lambda d: _in(d, "inputs", 0, "terms", 0).update(formula="exp(-x)"),
        "formula node",
    ),
]


@pytest.mark.parametrize(("case", "edit", "expected"), TAMPER, ids=[t[2][:30] for t in TAMPER])
def test_new_fields_are_validated_in_one_line(built, tmp_path, case, edit, expected):
    """Every new field, edited with the hash recomputed, is refused in one line naming the
    file and the key path."""
    doc = copy.deepcopy(_doc(built[case].art))
    edit(doc)
    path = _write(doc, tmp_path / f"{case}.json")
    with pytest.raises(ExportError) as err:
        frozen.load(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and expected in text, text
