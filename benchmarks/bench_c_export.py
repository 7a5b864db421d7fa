"""Speed of the generated C step next to the Python frozen step, measured in the same run.

The paper's controller (``rulebases/vergence-paper.toml``, sum + centroid) is frozen at the
default bound (0.05 deg; ``--quick``: 0.5 deg, a smaller table), exported with
``fuzzytune.export.c`` and compiled with the system compiler (``-std=c99 -O2``). A small
driver written here times a loop of ``NAME_step`` calls inside C over 4096 precomputed random
points (``clock_gettime``), so no ctypes call overhead is included. Peers, same points:

* C ``NAME_step`` in a C loop (ns per step);
* the same C function called from Python through ctypes (per call, overhead included; shown
  for reference, it is what calling C from Python costs);
* ``fuzzytune.frozen`` ``step(**inputs)`` (the specialised 2-input pure-Python path).

Each figure is the best of several repeats; on a shared machine the absolute numbers move
with the load, the ratios less. The C and Python outputs on the points are compared too.

Run: ``.venv/bin/python benchmarks/bench_c_export.py [--quick]``.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import subprocess
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

from fuzzytune import frozen
from fuzzytune.export.c import export_c
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import load_rulebase

RULEFILE = Path(__file__).resolve().parents[1] / "rulebases" / "vergence-paper.toml"
N_POINTS = 4096

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "NAME.h"

static double points[%(n)d][NAME_UPPER_N_INPUTS];

int main(int argc, char **argv)
{
    long steps = argc == 3 ? atol(argv[1]) : 0, i;
    int repeat;
    double best = 1e30, sink = 0.0;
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
            sink += NAME_step(points[i & (%(n)d - 1)]);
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


def best_us(fn, number: int, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarser table, fewer steps")
    args = parser.parse_args()
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        print("no C compiler (cc/gcc) on PATH: nothing to measure")
        return 0
    bound = 0.5 if args.quick else 0.05
    steps = 200_000 if args.quick else 2_000_000
    rb = load_rulebase(RULEFILE)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        result = freeze(rb, d / "ctl.json", max_error_deg=bound)
        header, source = export_c(d / "ctl.json", d, name="ctl")
        ctrl = frozen.load(d / "ctl.json")
        lo = np.array([r[0] for r in ctrl.input_ranges.values()])
        hi = np.array([r[1] for r in ctrl.input_ranges.values()])
        pts = np.random.default_rng(0).uniform(lo, hi, (N_POINTS, len(lo)))
        (d / "points.bin").write_bytes(pts.astype("<f8").tobytes())
        driver = (DRIVER % {"n": N_POINTS}).replace("NAME_UPPER", "CTL").replace("NAME", "ctl")
        (d / "bench.c").write_text(driver)
        flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
        subprocess.run([cc, *flags, "-o", str(d / "bench"), str(d / "bench.c"), str(source)],
                       check=True, cwd=d)  # fmt: skip
        subprocess.run([cc, *flags, "-shared", "-fPIC", "-o", str(d / "libctl.so"), str(source)],
                       check=True)  # fmt: skip
        out = subprocess.run([str(d / "bench"), str(steps), str(d / "points.bin")],
                             capture_output=True, text=True, check=True).stdout.split()  # fmt: skip
        c_ns = float(out[0])

        lib = ctypes.CDLL(str(d / "libctl.so"))
        step_c = lib.ctl_step
        step_c.restype = ctypes.c_double
        step_c.argtypes = [ctypes.POINTER(ctypes.c_double)]
        arrays = [(ctypes.c_double * 2)(*p) for p in pts.tolist()]
        c_out = np.array([step_c(a) for a in arrays])
        py_out = np.array([ctrl.step(zncc=p[0], depth=p[1]) for p in pts.tolist()])
        agree = float(np.abs(c_out - py_out).max())

        it = iter(arrays * 1000)
        ctypes_us = best_us(lambda: step_c(next(it)), number=20_000)
        rows = [dict(zip(ctrl.input_names, p)) for p in pts.tolist()] * 100
        it2 = iter(rows)
        py_us = best_us(lambda: ctrl.step(**next(it2)), number=20_000)

    shape = " x ".join(str(s) for s in result.table_shape[:-1])
    print(
        f"vergence-paper frozen at {bound:g} deg: table {shape}, max error {result.max_error:.4g}"
    )
    print(f"C and Python steps agree to {agree:.3g} deg on {N_POINTS} random points")
    print(f"{'path':<40s} {'per step':>12s} {'vs Python step':>15s}")
    print(f"{'C NAME_step, loop inside C':<40s} {c_ns:>9.1f} ns {py_us * 1e3 / c_ns:>14.1f}x")
    print(f"{'C NAME_step via ctypes (with overhead)':<40s} {ctypes_us * 1e3:>9.1f} ns "
          f"{py_us / ctypes_us:>14.1f}x")  # fmt: skip
    print(f"{'Python frozen step(**inputs)':<40s} {py_us * 1e3:>9.1f} ns {1.0:>14.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
