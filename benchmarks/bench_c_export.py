"""ns/step of the generated C for table and rule-base artifacts, side by side, same run.

Controllers (each frozen both ways where a table fits):

* ``rulebases/vergence-paper.toml`` (2 inputs, sum + centroid): a table at the default bound
  (1e-3 of the output range; ``--quick``: 1e-2) and the rule base itself;
* the same with ``aggregation = "max"`` (the kernel's envelope walk) as a rule base;
* ``rulebases/vergence-history.toml`` (3 inputs): a table at 0.02 of the range, the rule base;
* ``tests/data/rulebases/six_inputs.toml`` (6 inputs, no table possible): the rule base.
* ``vergence-history.toml`` under fuzzylite's einstein norms (``and``/``implication``
  ``einstein_product``, ``or``/``aggregation`` ``einstein_sum``) and ``mom_first``: a
  version-3 rule base (the sampled mode on the engine's resolution).

Each artifact is exported with ``fuzzytune.export.c`` and compiled with the system compiler
(``-std=c99 -O2 -Wall -Wextra -Werror -pedantic``). A driver written here times a loop of
``NAME_eval`` calls inside C over 4096 precomputed random points (``clock_gettime``, best of
7 repeats), so no ctypes overhead is included. Peers on the same points, in the same run:
the Python runtime (``fuzzytune.frozen``, ``evaluate_point``) of the same artifact and the
live engine (``FastEngine.evaluate`` of one point, its lean path). The C outputs are also
compared with the engine's (``max |C - engine| / range``).

Run: ``.venv/bin/python benchmarks/bench_c_export.py [--quick]``.
"""

from __future__ import annotations

import argparse
import ctypes
import logging
import shutil
import subprocess
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

from fuzzytune import frozen
from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError
from fuzzytune.export.c import export_c
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import load_rulebase

ROOT = Path(__file__).resolve().parents[1]
N_POINTS = 4096

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "NAME.h"

static double points[%(n)d][UP_N_INPUTS];

int main(int argc, char **argv)
{
    long steps = argc == 3 ? atol(argv[1]) : 0, i;
    int repeat;
    double best = 1e30, sink = 0.0, out[UP_N_OUTPUTS];
    FILE *f = argc == 3 ? fopen(argv[2], "rb") : NULL;
    if (f == NULL || fread(points, sizeof points, 1, f) != 1) {
        return 2;
    }
    fclose(f);
    for (repeat = 0; repeat < 7; ++repeat) {
        struct timespec t0, t1;
        double ns;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (i = 0; i < steps; ++i) {
            NAME_eval(points[i & (%(n)d - 1)], out);
            sink += out[0];
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        ns = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)steps;
        if (ns < best) {
            best = ns;
        }
    }
    printf("%%.3f %%.17g\n", best, sink);
    return 0;
}
"""
FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]


def best_us(fn, number: int, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def measure(cc: str, d: Path, rb, tag: str, steps: int, **freeze_args) -> dict:
    art = d / f"{tag}.json"
    result = freeze(rb, art, **freeze_args)
    header, source = export_c(art, d, name=tag)
    ctrl = frozen.load(art)
    lo = np.array([r[0] for r in ctrl.input_ranges.values()])
    hi = np.array([r[1] for r in ctrl.input_ranges.values()])
    pts = np.random.default_rng(0).uniform(lo, hi, (N_POINTS, len(lo)))
    (d / f"{tag}.bin").write_bytes(pts.astype("<f8").tobytes())
    driver = (DRIVER % {"n": N_POINTS}).replace("UP", tag.upper()).replace("NAME", tag)
    (d / f"{tag}_bench.c").write_text(driver)
    exe = d / f"{tag}_bench"
    subprocess.run([cc, *FLAGS, "-o", str(exe), str(d / f"{tag}_bench.c"), str(source), "-lm"],
                   check=True, cwd=d)  # fmt: skip
    subprocess.run([cc, *FLAGS, "-shared", "-fPIC", "-o", str(d / f"lib{tag}.so"), str(source),
                    "-lm"], check=True)  # fmt: skip
    scale = 1 if result.evaluator == "table" else 20
    out = subprocess.run([str(exe), str(max(steps // scale, 20_000)), str(d / f"{tag}.bin")],
                         capture_output=True, text=True, check=True).stdout.split()  # fmt: skip
    lib = ctypes.CDLL(str(d / f"lib{tag}.so"))
    ev = getattr(lib, f"{tag}_eval")
    ev.restype = ctypes.c_int
    ev.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    k, m = ctrl.n_inputs, ctrl.n_outputs
    C = np.empty((N_POINTS, m))
    for i, p in enumerate(pts.tolist()):
        buf = (ctypes.c_double * m)()
        ev((ctypes.c_double * k)(*p), buf)
        C[i] = buf[:]
    engine = FastEngine(rb)
    Y = engine.evaluate_array(pts)
    spans = np.array([v.range[1] - v.range[0] for v in rb.outputs])
    rows = pts.tolist()
    it = iter(rows * 200)
    number = 2000 if result.evaluator == "table" else 200
    py_us = best_us(lambda: ctrl.evaluate_point(next(it)), number=number, repeat=3)
    named = [dict(zip(rb.input_names, r)) for r in rows] * 50
    it2 = iter(named)
    eng_us = best_us(lambda: engine.evaluate(next(it2)), number=number, repeat=3)
    what = (
        f"table {' x '.join(str(s) for s in result.table_shape[:-1])}"
        if result.evaluator == "table"
        else f"rule base ({', '.join(result.modes.values())})"
    )
    return {
        "tag": tag,
        "what": what,
        "inputs": k,
        "c_ns": float(out[0]),
        "py_us": py_us,
        "eng_us": eng_us,
        "err": float((np.abs(C - Y) / spans).max()),
        "bytes": art.stat().st_size,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarser tables, fewer steps")
    args = parser.parse_args()
    logging.disable(logging.WARNING)  # the engine's "declared default" notes
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        print("no C compiler (cc/gcc) on PATH: nothing to measure")
        return 0
    rel = 1e-2 if args.quick else 1e-3
    steps = 200_000 if args.quick else 2_000_000
    paper = load_rulebase(ROOT / "rulebases" / "vergence-paper.toml")
    history = load_rulebase(ROOT / "rulebases" / "vergence-history.toml")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        rows.append(measure(cc, d, paper, "paper_t", steps, max_error_rel=rel, evaluator="table"))
        rows.append(measure(cc, d, paper, "paper_r", steps, evaluator="rulebase"))
        rows.append(measure(cc, d, paper.with_methods(aggregation="max"), "pmax_r", steps,
                            evaluator="rulebase"))  # fmt: skip
        try:
            rows.append(measure(cc, d, history, "hist_t", steps, max_error_rel=2e-2,
                                evaluator="table"))  # fmt: skip
        except FuzzytuneError as err:
            print(f"history table: {err}")
        rows.append(measure(cc, d, history, "hist_r", steps, evaluator="rulebase"))
        einstein = history.with_methods(
            and_="einstein_product",
            or_="einstein_sum",
            implication="einstein_product",
            aggregation="einstein_sum",
            defuzzification="mom_first",
        )
        rows.append(measure(cc, d, einstein, "hist_e", steps, evaluator="rulebase"))
        six = ROOT / "tests" / "data" / "rulebases" / "six_inputs.toml"
        try:
            rows.append(measure(cc, d, load_rulebase(six), "six_r", steps, evaluator="rulebase"))
        except FuzzytuneError as err:
            print(f"six_inputs: not measured: {err}")
    print(f"{'artifact':<8s} {'k':>2s} {'what':<34s} {'JSON':>9s} {'C/step':>10s} "
          f"{'Python':>10s} {'engine':>10s} {'C vs py':>8s} {'C vs eng':>9s} "
          f"{'|C-eng|/range':>13s}")  # fmt: skip
    for r in rows:
        print(f"{r['tag']:<8s} {r['inputs']:>2d} {r['what']:<34s} {r['bytes']:>9d} "
              f"{r['c_ns']:>7.1f} ns {r['py_us']:>7.1f} us {r['eng_us']:>7.1f} us "
              f"{r['py_us'] * 1e3 / r['c_ns']:>7.0f}x {r['eng_us'] * 1e3 / r['c_ns']:>8.0f}x "
              f"{r['err']:>13.2g}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
