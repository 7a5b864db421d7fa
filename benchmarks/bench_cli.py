"""Wall time of the command line, next to ``python -c pass`` measured in the same run.

Targets (issue 23, on the 2-core machine): ``fuzzytune --help`` <= 0.3 s, ``validate`` and
``eval`` <= 0.5 s. Each command runs in a fresh interpreter (``python -m fuzzytune ...``, the
worktree first on ``PYTHONPATH``), once to warm the caches, then ``--repeat`` times (default 5).
Warm means compiled too: ``PYTHONDONTWRITEBYTECODE`` is dropped, so the warm-up writes the
bytecode caches an installed package has (pip writes them at install). The table shows the
median wall time, its ratio to ``python -c pass``, the difference (what fuzzytune itself costs)
and the median CPU time (user + system of the process). On a loaded machine the wall times
grow; the ratio and the difference less, the CPU time hardly: on an idle machine the wall time
is about the CPU time.

The cold first call is timed too: ``eval`` on ``rulebases/tipping-tri.toml`` (max/centroid on
triangles and trapezoids: its mode runs the compiled kernel) with ``NUMBA_CACHE_DIR`` set to an
empty folder, so numba compiles the kernels as after a fresh install; then the same call again
with that cache filled, and with ``FUZZYTUNE_NO_NUMBA=1`` (the numpy paths) for reference.

Run: ``.venv/bin/python benchmarks/bench_cli.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import resource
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
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # warm = compiled (module docstring)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.update(extra)
    return env


def run_s(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one run of ``argv`` (output discarded); a
    failing command stops the benchmark."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {proc.returncode}: {proc.stderr.strip()[-500:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def median_s(argv: list[str], env: dict[str, str], repeat: int) -> tuple[float, float]:
    """Median wall and median CPU seconds of ``repeat`` runs after one warm-up run."""
    run_s(argv, env)  # warm: file cache, __pycache__, numba cache
    runs = [run_s(argv, env) for _ in range(repeat)]
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per command")
    args = parser.parse_args()
    py = sys.executable
    env = _env()
    fz = [py, "-m", "fuzzytune"]
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        artifact = Path(tmp) / "vergence-paper.frozen.json"
        print(f"freezing {PAPER.name} for export --check ...", file=sys.stderr)
        run_s([*fz, "export", str(PAPER), "--out", str(artifact)], env)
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

        base, base_cpu = times["python -c pass"]
        load = os.getloadavg()[0]
        print(
            f"\nfuzzytune start-up, median of {args.repeat} warm runs "
            f"({os.cpu_count()} cores, load average {load:.1f})"
        )
        header = f"{'wall s':>8s} {'x pass':>7s} {'- pass s':>9s} {'cpu s':>7s}"
        print(f"{'command':36s} {header}  target")
        for name, (wall, cpu) in times.items():
            target = TARGETS_S.get(name)
            verdict = ""
            if target is not None:
                verdict = f"<= {target} s " + ("ok" if wall <= target else "MISSED")
            row = f"{wall:8.3f} {wall / base:7.1f} {wall - base:9.3f} {cpu:7.3f}"
            print(f"{name:36s} {row}  {verdict}")
        print(f"(python -c pass itself: {base_cpu:.3f} s of CPU)")

        cold_cache = Path(tmp) / "numba-cache"
        cold_cache.mkdir()
        kernel_eval = [*fz, "eval", str(KERNEL_RULEBASE), "--set", "quality=6.5"]
        kernel_eval += ["--set", "service=9.8"]
        cache_env = _env(NUMBA_CACHE_DIR=str(cold_cache))
        cold = run_s(kernel_eval, cache_env)[0]
        warm = statistics.median(run_s(kernel_eval, cache_env)[0] for _ in range(args.repeat))
        numpy_only = median_s(kernel_eval, _env(FUZZYTUNE_NO_NUMBA="1"), args.repeat)[0]
        print(f"\nfirst call after install: eval {KERNEL_RULEBASE.name} (its mode runs the kernel)")
        print(f"{'cold (empty NUMBA_CACHE_DIR: numba compiles)':46s} {cold:8.3f} s")
        print(f"{'warm (the same cache, median)':46s} {warm:8.3f} s")
        print(f"{'FUZZYTUNE_NO_NUMBA=1 (numpy paths, median)':46s} {numpy_only:8.3f} s")


if __name__ == "__main__":
    main()
