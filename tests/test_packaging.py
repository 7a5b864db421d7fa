"""Packaging: the wheel carries the example files, installs with numpy alone, and its
commands work outside a source checkout; missing extras are named in one line.

The wheel is built once per session (``pip wheel --no-deps``; build isolation fetches
setuptools once, then pip's cache serves it). The numpy-only venv is created without pip and
filled by this interpreter's pip (``pip --python``), numpy coming from pip's cache.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _clean_env() -> dict[str, str]:
    """This environment without PYTHONPATH: the checkout must not leak into the venv."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env.pop("FUZZYTUNE_DATASET", None)
    return env


def _run(cmd, *, cwd, env=None, timeout=240):
    env = _clean_env() if env is None else env
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    return proc


# what a build reads: copied to a temporary source tree, so that building leaves no build/
# or *.egg-info in the checkout and no stale file of an earlier build can enter the wheel
SOURCE_ITEMS = (
    "pyproject.toml",
    "setup.py",
    "MANIFEST.in",
    "README.md",
    "LICENSE",
    "fuzzytune",
    "rulebases",
    "heads",
    "datasets/vergence-small",
    "datasets/sources/oak-d",
    "datasets/auto-mpg",
)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src")
    for item in SOURCE_ITEMS:
        path = ROOT / item
        if path.is_dir():
            shutil.copytree(path, src / item, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, src / item)
    out = tmp_path_factory.mktemp("wheel")
    proc = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
        cwd=out,
    )
    if proc.returncode != 0 and "Could not find a version that satisfies" in proc.stderr:
        pytest.skip(f"no package index for the build backend: {proc.stderr.strip()[-200:]}")
    assert proc.returncode == 0, proc.stderr
    (path,) = out.glob("fuzzytune-*.whl")
    return path


@pytest.fixture(scope="module")
def unpacked(wheel, tmp_path_factory) -> Path:
    """The wheel's contents as a folder outside any checkout (an installed package)."""
    site = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    return site


def _outside_env(site: Path) -> dict[str, str]:
    env = _clean_env()
    env["PYTHONPATH"] = str(site)
    env["MPLBACKEND"] = "Agg"
    return env


def test_wheel_holds_package_examples_and_licence(wheel):
    """The wheel ships every module, py.typed, the rule/head files and a verifiable dataset."""
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        meta = zf.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "fuzzytune").rglob("*.py")}
    assert modules <= names, sorted(modules - names)[:5]
    assert "fuzzytune/py.typed" in names
    for folder in ("rulebases", "heads"):
        for src in (ROOT / folder).glob("*.toml"):
            assert f"fuzzytune/_examples/{folder}/{src.name}" in names, src
    small = ROOT / "datasets" / "vergence-small"
    shipped = {p.relative_to(ROOT).as_posix() for p in small.rglob("*") if p.is_file()}
    assert shipped and {f"fuzzytune/_examples/{n}" for n in shipped} <= names
    assert not any("datasets/vergence/" in n for n in names), "the full dataset stays out"
    assert not any(n.startswith(("tests/", "benchmarks/")) for n in names)
    assert "License-Expression: MIT" in meta
    requires = [line for line in meta.splitlines() if line.startswith("Requires-Dist:")]
    runtime = [r for r in requires if "extra ==" not in r]
    assert len(runtime) == 1 and runtime[0].startswith("Requires-Dist: numpy"), runtime
    for extra in ("rules", "plots", "tune", "vision", "can", "reference", "all", "dev"):
        assert f"Provides-Extra: {extra}" in meta, extra


def test_small_dataset_verifies_and_has_both_splits():
    """datasets/vergence-small: every checksum matches; sweeps in train and test."""
    from fuzzytune.recordings.catalog import open_dataset

    ds = open_dataset(ROOT / "datasets" / "vergence-small", verify=True)
    for split in ("train", "test"):
        assert ds.names(split=split, kind="sweep"), split
    # split by head, as the full dataset: no head on both sides
    assert ds.split_by_head and not set(ds.heads("train")) & set(ds.heads("test"))


def test_commands_work_outside_a_checkout(unpacked, tmp_path):
    """From the unpacked wheel, in an unrelated folder: examples, recordings list, validate."""
    env = _outside_env(unpacked)
    py = [sys.executable, "-m", "fuzzytune"]
    where = _run(
        [sys.executable, "-c", "import fuzzytune.resources as r; print(r.examples_root())"],
        cwd=tmp_path,
        env=env,
    )
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()) == unpacked / "fuzzytune" / "_examples"

    listed = _run([*py, "recordings", "list", "--verify"], cwd=tmp_path, env=env)
    assert listed.returncode == 0, listed.stderr
    assert "sweep-wide-320-person" in listed.stdout and "test" in listed.stdout

    written = _run([*py, "examples", "ex"], cwd=tmp_path, env=env)
    assert written.returncode == 0, written.stderr
    paper = tmp_path / "ex" / "rulebases" / "vergence-paper.toml"
    assert paper.read_bytes() == (ROOT / "rulebases" / "vergence-paper.toml").read_bytes()
    again = _run([*py, "examples", "ex"], cwd=tmp_path, env=env)
    assert again.returncode == 2 and len(again.stderr.strip().splitlines()) == 1
    assert "--force" in again.stderr

    valid = _run([*py, "validate", str(paper)], cwd=tmp_path, env=env)
    assert valid.returncode == 0, valid.stderr
    ex_list = _run(
        [*py, "recordings", "list", str(tmp_path / "ex" / "datasets" / "vergence-small")],
        cwd=tmp_path,
        env=env,
    )
    assert ex_list.returncode == 0 and "sweep-webcam-160-person" in ex_list.stdout, ex_list.stderr


@pytest.fixture(scope="module")
def numpy_only_venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv holding the wheel and what it requires: numpy alone."""
    venv = tmp_path_factory.mktemp("np-venv") / "venv"
    made = _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=venv.parent)
    assert made.returncode == 0, made.stderr
    py = venv / "bin" / "python"
    numpy_version = __import__("numpy").__version__  # the cached wheel: no download
    inst = _run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
         f"numpy=={numpy_version}", str(wheel)],
        cwd=venv.parent,
    )  # fmt: skip
    if inst.returncode != 0 and "Could not find a version" in inst.stderr:
        pytest.skip(f"numpy {numpy_version} not reachable: {inst.stderr.strip()[-200:]}")
    assert inst.returncode == 0, inst.stderr
    return py


def test_numpy_only_install_runs_a_frozen_artifact(numpy_only_venv, tmp_path):
    """``pip install fuzzytune`` (numpy only) loads an artifact and steps it as here."""
    import numpy as np

    import fuzzytune
    from fuzzytune.frozen import load

    site = next((numpy_only_venv.parent.parent / "lib").glob("python*/site-packages"))
    top = sorted(p.name for p in site.iterdir() if not p.name.endswith((".dist-info", ".pth")))
    assert {t for t in top if not t.startswith(("_", "numpy"))} == {"fuzzytune"}, top

    rb = fuzzytune.load_rulebase(ROOT / "rulebases" / "tipping-tri.toml")
    artifact = tmp_path / "tipping.json"
    fuzzytune.freeze(rb, artifact)
    points = [(0.0, 0.0), (2.5, 9.0), (5.0, 5.0), (7.3, 1.1), (10.0, 10.0)]
    here = [load(artifact).step(quality=q, service=s) for q, s in points]
    code = (
        "import json, sys\n"
        "import fuzzytune.frozen as f\n"
        "c = f.load(sys.argv[1])\n"
        f"out = [c.step(quality=q, service=s) for q, s in {points!r}]\n"
        "heavy = sorted(m for m in ('pandas', 'scipy', 'tomlkit', 'matplotlib', 'cv2')\n"
        "               if m in sys.modules)\n"
        "print(json.dumps({'out': out, 'heavy': heavy}))\n"
    )
    proc = _run([str(numpy_only_venv), "-c", code, str(artifact)], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["heavy"] == []
    # Same artifact, same numpy version, same table lookups: equal up to float64 rounding.
    np.testing.assert_allclose(got["out"], here, rtol=0, atol=1e-12)


def test_missing_extra_is_one_line_naming_it(numpy_only_venv, tmp_path):
    """Without the extras: the API and the CLI name the extra to install, in one line."""
    api = _run([str(numpy_only_venv), "-c", "import fuzzytune; fuzzytune.tune"], cwd=tmp_path)
    assert api.returncode == 1
    last = api.stderr.strip().splitlines()[-1]
    assert last.startswith("fuzzytune._extras.MissingExtraError: fuzzytune.tune needs")
    assert "pip install 'fuzzytune[tune]'" in last
    # --help needs no extra (the parsers import no optional library: docs/architecture.md,
    # "Start-up"); a command that does names it when it runs
    help_ = _run([str(numpy_only_venv), "-m", "fuzzytune", "--help"], cwd=tmp_path)
    assert help_.returncode == 0, help_.stderr
    assert "validate" in help_.stdout and help_.stderr == ""
    rulefile = str(ROOT / "rulebases" / "tipping-tri.toml")
    # reading a rule file needs nothing but numpy (tomllib reads; tomlkit only writes)
    ok = _run([str(numpy_only_venv), "-m", "fuzzytune", "validate", rulefile], cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    out = str(tmp_path / "plots")
    cli = _run(
        [str(numpy_only_venv), "-m", "fuzzytune", "plot", rulefile, "--out", out], cwd=tmp_path
    )
    assert cli.returncode == 2
    assert len(cli.stderr.strip().splitlines()) == 1, cli.stderr
    assert "pip install 'fuzzytune[" in cli.stderr and "Traceback" not in cli.stderr
