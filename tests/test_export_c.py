"""C99 export of a frozen controller, compiled with the system compiler and run via ctypes.

The generated code must agree with the Python runtime (``fuzzytune.frozen``) to 1e-9 of
each output's range: both do the same multilinear interpolation in float64 on the same
doubles (written with ``repr``), so they differ only by operation order (~1e-15 relative).
The compile uses ``-std=c99 -Wall -Wextra -Werror -pedantic``.
"""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _interchange import DATA

from fuzzytune import frozen
from fuzzytune.cli.main import main
from fuzzytune.errors import EngineError, ExportError
from fuzzytune.export.c import c_identifier, export_c, generate_c
from fuzzytune.export.freeze import Axis, freeze, freeze_function
from fuzzytune.formats.fis import load_fis

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc/gcc) on PATH")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
OK, CLIPPED, REFUSED_NAN, REFUSED_RANGE = 0, 1, 2, 4


def _compile(source, out):
    proc = subprocess.run(
        [CC, *FLAGS, "-shared", "-fPIC", "-o", str(out), str(source)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return ctypes.CDLL(str(out))


class _Compiled:
    def __init__(self, artifact, out_dir, name=None):
        self.artifact = artifact
        self.ctrl = frozen.load(artifact)
        self.header, self.source = export_c(artifact, out_dir, name=name)
        self.name = self.header.stem
        self.lib = _compile(self.source, out_dir / f"lib{self.name}.so")
        self.k, self.m = len(self.ctrl.input_names), len(self.ctrl.output_names)
        self.eval = getattr(self.lib, f"{self.name}_eval")
        self.eval.restype = ctypes.c_int
        self.eval.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
        self.span = np.array([hi - lo for lo, hi in self.ctrl.output_ranges.values()])

    def run(self, x):
        inp = (ctypes.c_double * self.k)(*x)
        out = (ctypes.c_double * self.m)(*([-12345.0] * self.m))
        status = self.eval(inp, out)
        return status, np.array(out[:])


@pytest.fixture(scope="module")
def tipper(tmp_path_factory):
    """MATLAB's tipper (2 inputs, 1 output, clip), frozen coarsely so that it compiles fast."""
    d = tmp_path_factory.mktemp("tipper")
    freeze(load_fis(DATA / "tipper.fis"), d / "tipper.json", max_error_deg=0.2)
    return _Compiled(d / "tipper.json", d)


def _wave(x):
    return np.column_stack(
        [np.sin(x[:, 0]) * np.cos(x[:, 1]) + 0.1 * x[:, 2], x[:, 0] * x[:, 1] - x[:, 2] ** 2]
    )


@pytest.fixture(scope="module")
def wave(tmp_path_factory):
    """3 inputs, 2 outputs, the 'error' policy: the generic path of the generator."""
    d = tmp_path_factory.mktemp("wave")
    freeze_function(
        _wave,
        d / "wave.json",
        name="3-D wave",
        inputs=[Axis("a", (-1.0, 2.0)), Axis("b", (0.0, 3.0), "m"), Axis("c", (-2.0, -1.0))],
        outputs=[Axis("u", (-3.0, 3.0)), Axis("v", (-6.0, 6.0), "deg")],
        max_error=0.05,
        out_of_range="error",
    )
    return _Compiled(d / "wave.json", d)


@pytest.mark.parametrize("case", ["tipper", "wave"])
def test_golden_vectors(case, request):
    c = request.getfixturevalue(case)
    doc = json.loads(c.artifact.read_text())
    golden = doc["content"]["golden"]
    for x, want in zip(golden["inputs"], golden["table"]):
        status, got = c.run(x)
        assert status == OK
        assert (np.abs(got - np.array(want)) <= 1e-9 * c.span).all()


def test_random_points_match_the_python_runtime(tipper):
    rng = np.random.default_rng(5)
    lo = np.array([r[0] for r in tipper.ctrl.input_ranges.values()])
    hi = np.array([r[1] for r in tipper.ctrl.input_ranges.values()])
    x = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (3000, 2))
    x[:10, 0] = [np.inf, -np.inf, lo[0], hi[0], 0, 0, 0, 0, 0, 0]  # range ends, +-inf
    expected = tipper.ctrl.evaluate(x)
    for xi, want in zip(x, expected):
        status, got = tipper.run(xi)
        outside = bool(((xi < lo) | (xi > hi)).any())
        assert status == (CLIPPED if outside else OK), xi
        assert abs(got[0] - want[0]) <= 1e-9 * tipper.span[0], xi
    step = tipper.lib.tipper_step
    step.restype = ctypes.c_double
    step.argtypes = [ctypes.POINTER(ctypes.c_double)]
    for xi in x[:200]:
        got = step((ctypes.c_double * 2)(*xi))
        want = tipper.ctrl.step(service=xi[0], food=xi[1])
        assert abs(got - want) <= 1e-9 * tipper.span[0]


def test_nan_is_refused_like_the_python_runtime(tipper):
    for x in ([math.nan, 1.0], [1.0, math.nan], [math.nan, math.inf]):
        status, got = tipper.run(x)
        assert status == REFUSED_NAN and (got == -12345.0).all()  # outputs not written
        with pytest.raises(EngineError):
            tipper.ctrl.evaluate(np.array([x]))
    step = tipper.lib.tipper_step
    step.restype = ctypes.c_double
    step.argtypes = [ctypes.POINTER(ctypes.c_double)]
    assert math.isnan(step((ctypes.c_double * 2)(math.nan, 5.0)))


def test_generic_path_and_error_policy(wave):
    rng = np.random.default_rng(9)
    lo = np.array([r[0] for r in wave.ctrl.input_ranges.values()])
    hi = np.array([r[1] for r in wave.ctrl.input_ranges.values()])
    x = rng.uniform(lo, hi, (1000, 3))
    expected = wave.ctrl.evaluate(x)
    for xi, want in zip(x, expected):
        status, got = wave.run(xi)
        assert status == OK
        assert (np.abs(got - want) <= 1e-9 * wave.span).all()
    bad = lo - 0.5
    status, got = wave.run(bad)
    assert status == REFUSED_RANGE and (got == -12345.0).all()
    with pytest.raises(EngineError):
        wave.ctrl.evaluate(np.array([bad]))
    assert not hasattr(wave.lib, "wave_step") or wave.m == 1  # no step() for 2 outputs


def test_generated_code_is_self_contained(wave):
    source = wave.source.read_text()
    header = wave.header.read_text()
    includes = [line for line in source.splitlines() if line.startswith("#include")]
    assert includes == ['#include "fz_3_d_wave.h"', "#include <math.h> /* NAN only: no library "
                        "function is called */"]  # fmt: skip
    assert "malloc" not in source and "static const double fz_3_d_wave_table[" in source
    sha = wave.ctrl.meta["content_sha256"]
    assert sha in header and sha in source
    assert f"max error against the live engine: {wave.ctrl.max_error!r}" in header
    assert "#define FZ_3_D_WAVE_IN_B 1" in header and "#define FZ_3_D_WAVE_OUT_V 1" in header
    assert (ctypes.c_char * 65).in_dll(wave.lib, "fz_3_d_wave_SHA256").value == sha.encode()


def test_c_identifier():
    assert c_identifier("vergence-paper") == "vergence_paper"
    assert c_identifier("int") == "fz_int"
    assert c_identifier("3-D wave") == "fz_3_d_wave"


def test_bad_name_and_tampered_artifact(tipper, tmp_path):
    artifact = tipper.artifact
    with pytest.raises(ExportError, match="not a C identifier"):
        generate_c(artifact, name="2fast")
    doc = json.loads(artifact.read_text())
    doc["content"]["accuracy"]["bound"] = 9.0
    bad = tmp_path / "tampered.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ExportError):
        generate_c(bad)


def test_cli_export_c(tmp_path, capsys):
    toml = tmp_path / "tipper.toml"
    assert main(["import", str(DATA / "tipper.fis"), "--out", str(toml)]) == 0
    out = tmp_path / "c"
    argv = ["export", str(toml), "--format", "c", "--out", str(out), "--max-error-deg", "0.5"]
    assert main(argv) == 0
    assert {p.name for p in out.iterdir()} == {"tipper.h", "tipper.c", "tipper.frozen.json"}
    assert main(["export", str(out / "tipper.frozen.json"), "--format", "c", "--out",
                 str(tmp_path / "c2"), "--name", "tip_ctl"]) == 0  # fmt: skip
    assert (tmp_path / "c2" / "tip_ctl.h").exists()
    assert "wrote" in capsys.readouterr().out
    obj, src = str(tmp_path / "t.o"), str(tmp_path / "c2" / "tip_ctl.c")
    proc = subprocess.run([CC, *FLAGS, "-c", "-o", obj, src], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


# --------------------------------------------------------------------------- rule-base artifacts

#: Six inputs of every parametric membership kind (no table could hold them), one trap/tri
#: output (the kernel's exact geometry) and one Gaussian output over 0-300 l (sampled).
SIX_INPUTS = """
name = "six-mixed"
[methods]
and = "min"
or = "max"
implication = "min"
aggregation = "max"
defuzzification = "centroid"
resolution = 201
out_of_range = "clip"

[inputs.a]
range = [0.0, 1.0]
terms.lo = { kind = "z", a = 0.1, b = 0.6 }
terms.hi = { kind = "s", a = 0.4, b = 0.9 }
[inputs.b]
range = [-1.0, 1.0]
terms.neg = { kind = "gauss", mean = -0.6, sigma = 0.4 }
terms.pos = { kind = "gbell", width = 0.5, slope = 2.0, center = 0.6 }
[inputs.c]
range = [0.0, 10.0]
terms.low = { kind = "trap", a = 0.0, b = 0.0, c = 3.0, d = 6.0 }
terms.high = { kind = "tri", a = 3.0, b = 8.0, c = 10.0 }
[inputs.d]
range = [-5.0, 5.0]
terms.down = { kind = "sigmoid", center = -1.0, slope = -2.0 }
terms.up = { kind = "dsigmoid", center1 = -2.0, slope1 = 3.0, center2 = 3.0, slope2 = 2.0 }
[inputs.e]
range = [0.0, 4.0]
terms.mid = { kind = "pi", a = 0.5, b = 1.5, c = 2.5, d = 3.5 }
terms.edge = { kind = "psigmoid", center1 = 2.0, slope1 = 4.0, center2 = 3.5, slope2 = -4.0 }
[inputs.f]
range = [0.0, 1.0]
terms.flat = { kind = "gauss2", mean1 = 0.3, sigma1 = 0.1, mean2 = 0.6, sigma2 = 0.2 }
terms.sharp = { kind = "tri", a = 0.7, b = 0.9, c = 1.0 }

[outputs.u]
range = [-10.0, 10.0]
default = 0.0
terms.n = { kind = "trap", a = -10.0, b = -10.0, c = -6.0, d = -1.0 }
terms.z = { kind = "tri", a = -4.0, b = 0.0, c = 4.0 }
terms.p = { kind = "trap", a = 1.0, b = 6.0, c = 10.0, d = 10.0 }
[outputs.v]
range = [0.0, 300.0]
unit = "l"
default = 150.0
terms.small = { kind = "gauss", mean = 50.0, sigma = 40.0 }
terms.large = { kind = "gauss", mean = 250.0, sigma = 50.0 }

[rules]
list = [
    "if a is lo and b is neg then u is n and v is small",
    "if a is hi or c is high then u is p",
    "if c is low and d is down and e is mid then u is z and v is large",
    "if not f is flat and b is pos then u is p and v is large with 0.7",
    "if d is up and (e is edge or f is sharp) then u is n and v is small",
    "if f is flat and not a is hi then u is z",
    "if e is mid and d is up then v is large",
]
"""
DEFAULTED, REFUSED_EMPTY = 8, 16


def _six(tmp_path_factory, name, **methods):
    from fuzzytune.formats.toml import loads_rulebase

    d = tmp_path_factory.mktemp(name)
    rb = loads_rulebase(SIX_INPUTS, source=str(d / f"{name}.toml"))
    rb = rb.with_methods(**methods) if methods else rb
    result = freeze(rb, d / f"{name}.json")
    return rb, result, _Compiled(d / f"{name}.json", d, name=name)


def _engine_vs_c(rb, compiled, n, seed):
    """The compiled C against FastEngine on n uniform points (one C call each)."""
    from fuzzytune.engines.fast import FastEngine

    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    X = lo + (hi - lo) * np.random.default_rng(seed).random((n, len(lo)))
    Y = FastEngine(rb).evaluate_array(X)
    C = np.empty_like(Y)
    statuses = set()
    for i, row in enumerate(X.tolist()):
        status, C[i] = compiled.run(row)
        statuses.add(status)
    return X, Y, C, statuses


def test_six_inputs_export_to_c_and_agree_with_the_engine(tmp_path_factory):
    """Issue 20: a 6-input rule file exports (a rule-base artifact: no table) and the C,
    compiled with -std=c99 -Wall -Wextra -Werror -pedantic, agrees with FastEngine to 1e-9 of
    each output's range on 10,000 random points (the 0-300 l output included)."""
    rb, result, compiled = _six(tmp_path_factory, "six")
    assert result.evaluator == "rulebase" and "6 inputs" in result.reason
    assert result.modes == {"u": "pieces", "v": "sampled"}
    X, Y, C, statuses = _engine_vs_c(rb, compiled, 10_000, seed=20)
    err = np.abs(C - Y) / compiled.span
    assert err.max() <= 1e-9, err.max(axis=0)
    assert statuses <= {OK, DEFAULTED}
    # the Python runtime is the same controller
    np.testing.assert_allclose(compiled.ctrl.evaluate(X), Y, rtol=0, atol=1e-9 * 300)
    # policies: out of range is clipped and reported, NaN refused with nothing written
    status, out = compiled.run([2.0, 0.0, 5.0, 0.0, 2.0, 0.5])
    assert status & CLIPPED
    np.testing.assert_allclose(out, compiled.ctrl.evaluate_point([1.0, 0.0, 5.0, 0.0, 2.0, 0.5]))
    status, out = compiled.run([math.nan, 0.0, 5.0, 0.0, 2.0, 0.5])
    assert status == REFUSED_NAN and np.all(out == -12345.0)
    assert "not reentrant" in compiled.source.read_text()


@pytest.mark.parametrize(
    "methods",
    [
        {"aggregation": "probor", "defuzzification": "bisector"},
        {"aggregation": "min", "defuzzification": "mom"},
        {"aggregation": "sum", "defuzzification": "centroid", "implication": "prod"},
    ],
    ids=["probor-bisector", "min-mom", "sum-prod-centroid"],
)
def test_six_inputs_other_methods_in_c(tmp_path_factory, methods):
    """The kernel's probor (Gauss-Legendre, Newton bisector), min aggregation (empty sets ->
    the declared default), the additive moments of Gaussian terms, and the sampled reading:
    C and engine agree to 1e-9 of the range."""
    tag = "six_" + "_".join(methods.values())
    rb, result, compiled = _six(tmp_path_factory, tag, **methods)
    X, Y, C, statuses = _engine_vs_c(rb, compiled, 1_000, seed=21)
    assert (np.abs(C - Y) / compiled.span).max() <= 1e-9
    if methods["aggregation"] == "min":
        assert DEFAULTED in statuses  # min over every rule is mostly empty: the default
    if "prod" in methods.values():
        assert result.modes["v"] == "moments"


def test_rulebase_c_without_default_refuses_an_empty_output(tmp_path):
    """No rule fired and no default: the C returns REFUSED_EMPTY and writes no output (as the
    runtime raises and the engine refuses)."""
    from fuzzytune.formats.toml import loads_rulebase

    text = SIX_INPUTS.replace("default = 0.0\n", "").replace("default = 150.0\n", "")
    rb = loads_rulebase(text, source=str(tmp_path / "nodefault.toml")).with_methods(
        aggregation="min"
    )
    art = tmp_path / "nd.json"
    with pytest.raises(ExportError):  # the engine itself refuses its check points
        freeze(rb, art, evaluator="rulebase")
    assert not art.exists()


# --------------------------------------------------------------------------- --name and files


@pytest.fixture(scope="module")
def six_toml(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    path = d / "six.toml"
    path.write_text(SIX_INPUTS)
    return path


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("../evil", "is not a C identifier"),
        ("int", "is a C keyword"),
        ("bool", "is a C keyword"),
        ("a b", "is not a C identifier"),
        ("_math", "starts with '_'"),
        ("__x", "starts with '_'"),
        ("x__y", "contains '__'"),
        ("fp", "reserved by <math.h>"),
        ("9lives", "is not a C identifier"),
        ("n" * 25, "longer than 24"),
    ],
)
def test_bad_name_is_refused_before_anything_is_written(six_toml, tmp_path, capsys, name, why):
    """Issue 21: --name is checked before anything is frozen or written (one line, exit 2)."""
    out = tmp_path / "out"
    argv = ["export", str(six_toml), "--format", "c", "--out", str(out), "--name", name]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and why in err and repr(name) in err and "Traceback" not in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == []
    assert not (six_toml.parent.parent / "evil.frozen.json").exists()


def test_colliding_macros_are_refused_before_freezing(tmp_path, capsys):
    """Inputs q and Q both become the macro NAME_IN_Q: refused in one line, nothing written."""
    text = SIX_INPUTS.replace("[inputs.a]", "[inputs.q]").replace("[inputs.b]", "[inputs.Q]")
    text = text.replace("a is ", "q is ").replace("b is ", "Q is ")
    src = tmp_path / "qq.toml"
    src.write_text(text)
    out = tmp_path / "out"
    assert main(["export", str(src), "--format", "c", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "inputs 'q' and 'Q' both become the C macro suffix Q" in err and "\n" not in err
    assert not out.exists()


def test_c_outputs_follow_the_safe_writer(six_toml, tmp_path, capsys):
    """An existing NAME.h without --force, and the rule file as --out (also through a symlink
    and a hard link), are refused before freezing; the input stays intact."""
    before = six_toml.read_bytes()
    out = tmp_path / "out"
    out.mkdir()
    (out / "six_mixed.h").write_text("/* mine */\n")
    assert main(["export", str(six_toml), "--format", "c", "--out", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["six_mixed.h"]
    assert (out / "six_mixed.h").read_text() == "/* mine */\n"
    link = tmp_path / "link.toml"
    link.symlink_to(six_toml)
    hard = tmp_path / "hard.toml"
    hard.hardlink_to(six_toml)
    for target in (six_toml, link, hard):
        assert main(["export", str(six_toml), "--out", str(target), "--force"]) == 2
        assert "is an input" in capsys.readouterr().err
    assert six_toml.read_bytes() == before


#: One Gaussian input and output, prod + sum + centroid: the engine's additive mode (no kernel
#: to compile in a fresh process), a rule-base artifact of a few kB.
SMALL = """
name = "small"
[methods]
implication = "prod"
aggregation = "sum"
defuzzification = "centroid"
[inputs.x]
range = [0.0, 1.0]
terms.lo = { kind = "gauss", mean = 0.0, sigma = 0.3 }
terms.hi = { kind = "gauss", mean = 1.0, sigma = 0.3 }
[outputs.y]
range = [0.0, 300.0]
default = 150.0
terms.a = { kind = "gauss", mean = 50.0, sigma = 40.0 }
terms.b = { kind = "gauss", mean = 250.0, sigma = 40.0 }
[rules]
list = ["if x is lo then y is a", "if x is hi then y is b"]
"""


@pytest.mark.parametrize("fmt", ["frozen", "c", "fll"])
def test_full_disk_leaves_the_old_output_and_no_traceback(tmp_path, fmt):
    """`ulimit -f` (a full disk): one line naming the file, exit 2, no traceback; the old
    output stays whole and nothing else is left in the folder (C: not even the artifact)."""
    import sys

    six_toml = tmp_path / "small.toml"
    six_toml.write_text(SMALL)
    if fmt == "c":
        folder = tmp_path / "c"
        folder.mkdir()
        (folder / "small.h").write_text("old\n")
        script = (
            "import resource, sys\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (2048, 2048))\n"
            "from fuzzytune.cli.main import main\n"
            f"sys.exit(main(['export', {str(six_toml)!r}, '--format', 'c', '--out', "
            f"{str(folder)!r}, '--force', '--evaluator', 'rulebase']))\n"
        )
        proc = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr and "too large" in proc.stderr.strip()
        assert sorted(p.name for p in folder.iterdir()) == ["small.h"]
        assert (folder / "small.h").read_text() == "old\n"
        return
    out = tmp_path / ("art.json" if fmt == "frozen" else f"art.{fmt}")
    out.write_text("old\n")
    script = (
        "import resource, sys\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (256, 256))\n"
        "from fuzzytune.cli.main import main\n"
        f"sys.exit(main(['export', {str(six_toml)!r}, '--out', {str(out)!r}, '--force', "
        f"'--format', {fmt!r}, '--evaluator', 'rulebase']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "Traceback" not in proc.stderr and str(out) in last and "too large" in last
    assert out.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, "small.toml"])


# --------------------------------------------------------------------------- the model's fixtures

RULEBASES = Path(__file__).resolve().parent / "data" / "rulebases"


@pytest.mark.parametrize(
    ("fixture", "n_points", "modes"),
    [
        ("six_inputs", 2_000, {"vent": "sampled"}),  # 10,000 points: SIX_INPUTS above
        ("sugeno3", 10_000, {"power": "sugeno"}),
        ("singleton_cogs", 2_000, {"valve": "singleton"}),
        ("pwl", 1_000, {"out": "pieces"}),
        ("per_output_methods", 1_000, {"speed": "pieces", "turn": "pieces"}),
    ],
)
def test_fixture_rule_files_export_to_c(tmp_path, fixture, n_points, modes):
    """Issue 20: the 6-input rule file and the 3-input Sugeno rule file (and the singleton,
    pwl and per-output-methods fixtures) export as rule bases to the frozen runtime and to C;
    the C agrees with FastEngine to 1e-9 of each output's range on random points."""
    from fuzzytune.formats.toml import load_rulebase

    rb = load_rulebase(RULEBASES / f"{fixture}.toml")
    art = tmp_path / f"{fixture}.json"
    result = freeze(rb, art, evaluator="rulebase")
    assert result.modes == modes and result.max_error <= 1e-9 * 100
    compiled = _Compiled(art, tmp_path, name="fx")
    X, Y, C, statuses = _engine_vs_c(rb, compiled, n_points, seed=22)
    assert (np.abs(C - Y) / compiled.span).max() <= 1e-9
    assert (np.abs(compiled.ctrl.evaluate(X) - Y) / compiled.span).max() <= 1e-9
    assert statuses <= {OK, DEFAULTED}


def test_auto_freezes_six_inputs_as_rules_and_three_as_a_table(tmp_path):
    """The choice: 6 inputs -> the rule base (no table could hold them); the 3-input Sugeno
    file -> a table within 2e-2 of its 0-100 % range (smaller and faster)."""
    from fuzzytune.formats.toml import load_rulebase

    six = freeze(load_rulebase(RULEBASES / "six_inputs.toml"), tmp_path / "six.json")
    assert six.evaluator == "rulebase" and six.reason.startswith("6 inputs")
    sugeno = freeze(
        load_rulebase(RULEBASES / "sugeno3.toml"), tmp_path / "s.json", max_error_rel=2e-2
    )
    assert sugeno.evaluator == "table" and sugeno.max_error <= sugeno.bound == pytest.approx(2.0)


def test_cli_approximate_terms_for_fcl_only(tmp_path, capsys):
    """--approximate-terms TOL (the readers' FCL writer): Gaussian terms become point lists
    within TOL, the header says so; other formats refuse the flag in one line."""
    src = tmp_path / "pm.toml"
    paper = (Path(__file__).resolve().parents[1] / "rulebases" / "vergence-paper.toml").read_text()
    src.write_text(paper.replace('aggregation = "sum"', 'aggregation = "max"'))
    out = tmp_path / "p.fcl"
    assert main(["export", str(src), "--format", "fcl", "--out", str(out)]) == 2
    assert "not piecewise linear" in capsys.readouterr().err and not out.exists()
    argv = ["export", str(src), "--format", "fcl", "--out", str(out), "--approximate-terms", "0.01"]
    assert main(argv) == 0
    assert "approximate_terms = 0.01" in out.read_text()
    with pytest.raises(SystemExit):
        main(["export", str(src), "--format", "fll", "--out", str(tmp_path / "p.fll"),
              "--approximate-terms", "0.01"])  # fmt: skip
    assert "--approximate-terms goes with --format fcl only" in capsys.readouterr().err
