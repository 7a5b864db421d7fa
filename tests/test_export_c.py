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
