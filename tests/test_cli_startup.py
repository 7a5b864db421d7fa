"""The command line starts at once: ``--help``, ``validate``, ``eval`` and ``export --check``
import no heavy library (docs/architecture.md, "Start-up").

Each command runs in a fresh interpreter under ``python -X importtime -m fuzzytune ...``; the
import log on stderr names every module imported, and a forbidden one fails the test with the
chain of imports that brought it in (``fuzzytune.cli.cmd_x -> fuzzytune.recordings.format ->
pandas``). Timing is not asserted here (``benchmarks/bench_cli.py`` measures it).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from _heavy import HEAVY, READ_ONLY

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "rulebases" / "vergence-paper.toml"


_LINE = re.compile(r"import time:\s+\d+ \|\s+\d+ \|( *)(\S+)")

PROBE_RULEBASE = """
name = "startup-probe"
[methods]
aggregation = "sum"
defuzzification = "centroid"
resolution = 101
[inputs.x]
range = [0.0, 1.0]
[inputs.x.terms]
low = { kind = "tri", a = 0.0, b = 0.0, c = 1.0 }
high = { kind = "tri", a = 0.0, b = 1.0, c = 1.0 }
[outputs.y]
range = [0.0, 1.0]
[outputs.y.terms]
low = { kind = "tri", a = 0.0, b = 0.0, c = 1.0 }
high = { kind = "tri", a = 0.0, b = 1.0, c = 1.0 }
[rules]
list = ["if x is low then y is low", "if x is high then y is high"]
"""


def _imports(args: list[str]) -> tuple[list[tuple[int, str]], subprocess.CompletedProcess]:
    """Run ``python -X importtime -m fuzzytune ARGS``; its imports as ``(depth, name)`` rows
    in the order Python logs them (a module after everything it imported)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.pop("PYTHONWARNINGS", None)
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "fuzzytune", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    rows = [
        (len(m.group(1)) // 2, m.group(2))
        for m in map(_LINE.match, proc.stderr.splitlines())
        if m is not None
    ]
    return rows, proc


def _chain(rows: list[tuple[int, str]], index: int) -> str:
    """``top -> ... -> rows[index]``: who imported the module logged at ``index``."""
    depth, name = rows[index]
    chain = [name]
    for d, n in rows[index + 1 :]:
        if d < depth:
            chain.append(n)
            depth = d
            if d == 0:
                break
    return " -> ".join(reversed(chain))


def _forbidden(rows: list[tuple[int, str]], banned: tuple[str, ...]) -> list[str]:
    found: dict[str, str] = {}
    for i, (_, name) in enumerate(rows):
        top = name.split(".")[0]
        if top in banned and (top not in found or name == top):
            found[top] = _chain(rows, i)  # the package's own row, logged after its children
    return [found[k] for k in sorted(found)]


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    """A small frozen artifact for ``export --check`` (frozen here: the format may change).

    sum/centroid, like the paper's rule base: its closed form needs no compiled kernel (a
    mode that does imports numba when the check re-evaluates the live engine, by design)."""
    from fuzzytune import freeze, loads_rulebase

    path = tmp_path_factory.mktemp("startup") / "probe.frozen.json"
    freeze(loads_rulebase(PROBE_RULEBASE), path, max_error_deg=0.5, n_random=200, n_golden=4)
    return path


CASES = {
    "help": (["--help"], (*HEAVY, "tomlkit", "numpy")),
    "validate": (["validate", str(PAPER)], (*HEAVY, *READ_ONLY)),
    "eval": (["eval", str(PAPER), "--set", "zncc=0.4", "--set", "depth=1.2"], (*HEAVY, *READ_ONLY)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_command_imports_no_heavy_library(case):
    args, banned = CASES[case]
    rows, proc = _imports(args)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert any(name == "fuzzytune.cli.main" for _, name in rows), "no import log parsed"
    bad = _forbidden(rows, banned)
    assert not bad, f"fuzzytune {' '.join(args)} imports: " + "; ".join(bad)


def test_export_check_imports_no_heavy_library(artifact):
    args = ["export", "--check", str(artifact), "--points", "50"]
    rows, proc = _imports(args)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "OK" in proc.stdout
    bad = _forbidden(rows, (*HEAVY, "tomlkit"))
    assert not bad, f"fuzzytune {' '.join(args)} imports: " + "; ".join(bad)


def test_the_log_parser_names_the_chain_of_a_heavy_import():
    """The check is not vacuous: on an import log (children logged before their parent) it
    finds the banned package and names who imported it."""
    log = """import time: self [us] | cumulative | imported package
import time:       300 |        300 |         pandas.compat._constants
import time:       900 |       1200 |       pandas.compat
import time:     90000 |      91200 |     pandas
import time:      2000 |      93200 |   fuzzytune.recordings.format
import time:       100 |        100 |   fuzzytune.errors
import time:      1000 |      94300 | fuzzytune.cli.cmd_recordings
import time:       500 |        500 | json"""
    rows = [(len(m.group(1)) // 2, m.group(2)) for m in map(_LINE.match, log.splitlines()) if m]
    assert len(rows) == 7
    assert _forbidden(rows, ("pandas",)) == [
        "fuzzytune.cli.cmd_recordings -> fuzzytune.recordings.format -> pandas"
    ]
    assert _forbidden(rows, ("numpy", "json_not")) == []
