"""Wall time of the command line, next to ``python -c pass`` measured in the same run.

Targets (issue 23, on the 2-core machine): ``fuzzytune --help`` <= 0.3 s, ``validate`` and
``eval`` <= 0.5 s. Each command runs in a fresh interpreter (``python -m fuzzytune ...``, the
worktree first on ``PYTHONPATH``), once to warm the file and numba caches, then ``--repeat``
times (default 5; ``PYTHONDONTWRITEBYTECODE`` is dropped, so the warm-up writes the bytecode
caches an installed package has); the table shows the median, the ratio to ``python -c pass`` and the
difference (what fuzzytune itself costs). On a loaded machine the absolute numbers grow; the
ratio and the difference much less.

The cold first call is timed too: ``eval`` on ``rulebases/tipping-tri.toml`` (max/centroid on
triangles and trapezoids: its mode runs the compiled kernel) with ``NUMBA_CACHE_DIR`` set to an
empty folder, so numba compiles the kernels as after a fresh install; then the same call again
with that cache filled, and with ``FUZZYTUNE_NO_NUMBA=1`` (the numpy paths) for reference.

Run: ``.venv/bin/python benchmarks/bench_cli.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "rulebases" / "vergence-paper.toml"
KERNEL_RULEBASE = ROOT / "rulebases" / "tipping-tri.toml"
TARGETS_S = {"--help": 0.3, "validate": 0.5, "eval": 0.5}


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    # warm means compiled too: an installed package has its .pyc files (pip writes them);
    # with PYTHONDONTWRITEBYTECODE every run would recompile fuzzytune's modules (~0.2 s)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.update(extra)
    return env


def wall_s(argv: list[str], env: dict[str, str]) -> float:
    """Wall time of one run of ``argv`` (its output discarded); a failing command stops."""
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {proc.returncode}: {proc.stderr.strip()[-500:]}")
    return elapsed


def median_s(argv: list[str], env: dict[str, str], repeat: int) -> float:
    wall_s(argv, env)  # warm: file cache, __pycache__, numba cache
    return statistics.median(wall_s(argv, env) for _ in range(repeat))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per command")
    args = parser.parse_args()
    py = sys.executable
    env = _env()
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        artifact = Path(tmp) / "vergence-paper.frozen.json"
        print(f"freezing {PAPER.name} for export --check ...", file=sys.stderr)
        wall_s([py, "-m", "fuzzytune", "export", str(PAPER), "--out", str(artifact)], env)
        fz = [py, "-m", "fuzzytune"]
        commands = {
            "python -c pass": [py, "-c", "pass"],
            "python -c 'import numpy'": [py, "-c", "import numpy"],
            "--help": [*fz, "--help"],
            "validate": [*fz, "validate", str(PAPER)],
            "eval": [*fz, "eval", str(PAPER), "--set", "zncc=0.4", "--set", "depth=1.2"],
            "export --check": [*fz, "export", "--check", str(artifact)],
        }
        script = Path(py).with_name("fuzzytune")
        if script.is_file():
            commands["fuzzytune --help (console script)"] = [str(script), "--help"]
        times = {name: median_s(argv, env, args.repeat) for name, argv in commands.items()}

        base = times["python -c pass"]
        print(f"\nfuzzytune start-up, median of {args.repeat} warm runs ({os.cpu_count()} cores)")
        print(f"{'command':36s} {'wall s':>8s} {'x pass':>7s} {'- pass s':>9s}  target")
        for name, t in times.items():
            target = TARGETS_S.get(name)
            verdict = (
                "" if target is None else f"<= {target} s " + ("ok" if t <= target else "MISSED")
            )
            print(f"{name:36s} {t:8.3f} {t / base:7.1f} {t - base:9.3f}  {verdict}")

        cold_cache = Path(tmp) / "numba-cache"
        cold_cache.mkdir()
        kernel_eval = [*fz, "eval", str(KERNEL_RULEBASE), "--set", "quality=6.5"]
        kernel_eval += ["--set", "service=9.8"]
        cold = wall_s(kernel_eval, _env(NUMBA_CACHE_DIR=str(cold_cache)))
        warm = statistics.median(
            wall_s(kernel_eval, _env(NUMBA_CACHE_DIR=str(cold_cache))) for _ in range(args.repeat)
        )
        numpy_only = median_s(kernel_eval, _env(FUZZYTUNE_NO_NUMBA="1"), args.repeat)
        print(f"\nfirst call after install: eval {KERNEL_RULEBASE.name} (kernel mode)")
        print(f"{'cold (empty NUMBA_CACHE_DIR, compiles)':44s} {cold:8.3f} s")
        print(f"{'warm (same cache, median)':44s} {warm:8.3f} s")
        print(f"{'FUZZYTUNE_NO_NUMBA=1 (numpy paths, median)':44s} {numpy_only:8.3f} s")


if __name__ == "__main__":
    main()
