"""Import rules of docs/architecture.md: layers point one way, each library has one home."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fuzzytune"

# module prefix -> layer (longest prefix wins)
LAYERS = {
    "fuzzytune.errors": 0,
    "fuzzytune._typing": 0,
    "fuzzytune._extras": 0,
    "fuzzytune.resources": 0,
    "fuzzytune._files": 0,
    "fuzzytune": 0,  # the package __init__ (lazy re-exports only)
    "fuzzytune.spec": 1,
    "fuzzytune.vision": 1,
    "fuzzytune.recordings": 1,
    "fuzzytune.frozen": 1,
    "fuzzytune.formats": 2,
    "fuzzytune.engines": 2,
    "fuzzytune.observation": 2,
    "fuzzytune.sim": 2,
    "fuzzytune.tabular": 2,
    "fuzzytune.plants": 3,
    "fuzzytune.control": 3,
    "fuzzytune.export": 3,
    "fuzzytune.plots": 3,
    "fuzzytune.hardware": 3,
    "fuzzytune.evaluation": 4,
    "fuzzytune.cli": 5,
    "fuzzytune.__main__": 5,
    "fuzzytune.demo": 5,
}

# third-party top-level module -> the fuzzytune modules allowed to import it
OWNERS = {
    "skfuzzy": ("fuzzytune.engines.reference",),
    "can": ("fuzzytune.hardware.canopen_head", "fuzzytune.hardware.sim_drive"),
    "canopen": (
        "fuzzytune.hardware.canopen_head",
        "fuzzytune.hardware.sim_drive",
        "fuzzytune.hardware.eds",
    ),
    "tomlkit": ("fuzzytune.formats",),
    "numba": ("fuzzytune.engines._kernels",),
    "llvmlite": (),
    "matplotlib": ("fuzzytune.plots",),
    "dask": ("fuzzytune.evaluation",),
    "distributed": ("fuzzytune.evaluation",),
    "gymnasium": ("fuzzytune.plants.gym",),
    "control": ("fuzzytune.plants.lti",),
    "fmpy": ("fuzzytune.plants.fmu",),
}
SCIPY_OPTIMIZE_OWNER = "fuzzytune.evaluation.tune"


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _layer(module: str) -> int:
    best = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return LAYERS[best]


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            for alias in node.names:
                yield f"{node.module}.{alias.name}"


MODULES = list(_modules())


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[m for m, _ in MODULES])
def test_imports_point_down(module, path):
    """A module imports fuzzytune modules of its own layer or below only."""
    if module == "fuzzytune":
        return
    own = _layer(module)
    bad = []
    for name in _imports(path):
        if name.startswith("fuzzytune.") and name != "fuzzytune":
            target = name
            if _layer(target) > own:
                bad.append(f"{name} (layer {_layer(target)})")
    assert not bad, f"{module} (layer {own}) imports upward: {bad}"


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[m for m, _ in MODULES])
def test_third_party_has_one_home(module, path):
    """skfuzzy, can/canopen, tomlkit, numba, matplotlib, dask and scipy.optimize stay in their
    module."""
    bad = []
    for name in _imports(path):
        top = name.split(".")[0]
        owners = OWNERS.get(top)
        if owners and not any(module == o or module.startswith(o + ".") for o in owners):
            bad.append(name)
        if name.startswith("scipy.optimize") and module != SCIPY_OPTIMIZE_OWNER:
            bad.append(name)
    assert not bad, f"{module} imports {sorted(set(bad))} outside their home"


def test_frozen_runtime_imports_numpy_only():
    """The shippable runtime needs numpy and the standard library only."""
    path = PACKAGE / "frozen.py"
    if not path.exists():
        pytest.fail("fuzzytune/frozen.py is missing")
    allowed = {"numpy", "fuzzytune", "__future__"}
    import sys

    third = {
        n.split(".")[0]
        for n in _imports(path)
        if n.split(".")[0] not in sys.stdlib_module_names and n.split(".")[0] not in allowed
    }
    assert not third, f"fuzzytune.frozen imports {sorted(third)}"


def test_gpl_oracle_is_never_imported_by_the_package():
    """pyfuzzylite (GPL) is a test oracle only; the FLL/FCL modules know the syntax, not it."""
    bad = [m for m, path in MODULES for n in _imports(path) if n.split(".")[0] == "fuzzylite"]
    assert not bad, f"fuzzylite imported by {sorted(set(bad))}"
