"""Import rules of docs/architecture.md: layers point one way, each library has one home."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from _heavy import HEAVY, READ_ONLY

PACKAGE = Path(__file__).resolve().parents[1] / "fuzzytune"

# module prefix -> layer (longest prefix wins)
LAYERS = {
    "fuzzytune.errors": 0,
    "fuzzytune._typing": 0,
    "fuzzytune._extras": 0,
    "fuzzytune.resources": 0,
    "fuzzytune._files": 0,
    "fuzzytune": 0,  # the package __init__ (lazy re-exports only)
    "fuzzytune.rulebase": 1,
    "fuzzytune.spec": 1,  # the deprecated alias of fuzzytune.rulebase (one release)
    "fuzzytune.vision": 1,
    "fuzzytune.recordings": 1,
    "fuzzytune.frozen": 1,
    # the engine's spec-free kernel (numpy, numba optional): the frozen runtime's rule-base
    # artifacts run its exact geometry (one implementation)
    "fuzzytune.engines._kernels": 1,
    "fuzzytune.engines._samples": 1,  # the sampled reading, spec-free (engine and frozen runtime)
    "fuzzytune.engines.definitions": 1,  # the engine's constants, imported by the kernel
    "fuzzytune.formats": 2,
    "fuzzytune.engines": 2,
    "fuzzytune.observation": 2,
    "fuzzytune.sim": 2,
    # the simulator's adapter to the head loop (registers the "sim" camera source): it imports
    # hardware, so it sits at the hardware's layer; hardware never imports it (rule below)
    "fuzzytune.sim.head_cameras": 3,
    "fuzzytune.tabular": 2,
    "fuzzytune.plants": 3,
    "fuzzytune.demo_apps": 5,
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


@pytest.mark.parametrize(
    ("module", "path"),
    [(m, p) for m, p in MODULES if m.startswith("fuzzytune.hardware")],
    ids=[m for m, _ in MODULES if m.startswith("fuzzytune.hardware")],
)
def test_hardware_never_imports_the_simulator(module, path):
    """The robot's code runs without the simulator: the head loop gets its cameras from the
    registry in hardware.cameras, which fuzzytune.sim.head_cameras registers into."""
    bad = [n for n in _imports(path) if n == "fuzzytune.sim" or n.startswith("fuzzytune.sim.")]
    assert not bad, f"{module} imports the simulator: {sorted(set(bad))}"


def test_head_interface_does_not_import_its_backends():
    """hardware/head.py (the driver interface) imports no backend: canopen_head imports it."""
    path = PACKAGE / "hardware" / "head.py"
    bad = [n for n in _imports(path) if n.startswith("fuzzytune.hardware.canopen_head")]
    assert not bad, f"fuzzytune.hardware.head imports {sorted(set(bad))}"


# --- start-up: the command line imports no heavy library before a command runs ------------
#: Third-party packages the command line must not import to build its parser (and so for
#: ``--help``): each costs tenths of a second or more (numpy included: ``--help`` needs none).
HEAVY_AT_STARTUP = {*HEAVY, *READ_ONLY, "numpy"}
#: What ``python -m fuzzytune --help`` imports: the package, the entry point, every command
#: module (their parsers) and the CLI helpers.
STARTUP_MODULES = [
    "fuzzytune",
    "fuzzytune.__main__",
    *(m for m, _ in MODULES if m.startswith("fuzzytune.cli")),
]


def _top_level_imports(path: Path) -> list[str]:
    """Modules imported when ``path`` is imported: module-level statements (also inside a
    module-level ``try``/``if``), not function bodies nor ``if TYPE_CHECKING:`` blocks."""
    names: list[str] = []

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                names.extend(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.append(node.module)
                names.extend(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.If):
                test = ast.unparse(node.test)
                if "TYPE_CHECKING" not in test:
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
                for handler in node.handlers:
                    visit(handler.body)
                visit(node.orelse)
                visit(node.finalbody)
            elif isinstance(node, ast.With):
                visit(node.body)

    visit(ast.parse(path.read_text(encoding="utf-8")).body)
    return names


def _startup_closure(start: str) -> dict[str, str]:
    """Every module imported (transitively, top-level imports only) by importing ``start``:
    name -> the module that imported it first (to print the chain)."""
    paths = dict(MODULES)
    seen: dict[str, str] = {start: ""}
    todo = [start]
    while todo:
        module = todo.pop()
        parts = module.split(".")
        # importing a.b.c runs a/__init__, a/b/__init__ first
        targets = [".".join(parts[:i]) for i in range(1, len(parts))]
        if module in paths:
            targets += _top_level_imports(paths[module])
        for name in targets:
            if name.startswith("fuzzytune") and name not in paths:
                name = name.rsplit(".", 1)[0]  # ``from fuzzytune.x import attr``
            if name not in seen:
                seen[name] = module
                if name.startswith("fuzzytune"):
                    todo.append(name)
    return seen


@pytest.mark.parametrize("module", STARTUP_MODULES)
def test_command_line_imports_no_heavy_library_at_startup(module):
    """The start-up import rule (docs/architecture.md): what the parser needs imports no
    heavy library; the commands import them inside their functions, when they run.
    ``tests/test_cli_startup.py`` checks the same on the running command line."""
    seen = _startup_closure(module)
    bad = []
    for name in sorted(seen):
        if name.split(".")[0] in HEAVY_AT_STARTUP:
            chain = [name]
            while seen[chain[-1]]:
                chain.append(seen[chain[-1]])
            bad.append(" -> ".join(reversed(chain)))
    assert not bad, f"importing {module} imports: {bad}"
