"""Chained rule bases: ChainEngine next to pyfuzzylite on fuzzylite's chained examples.

For each chained example (rules that test outputs) the script evaluates N points with
fuzzytune's :class:`~fuzzytune.engines.chain.ChainEngine` (batch) and with pyfuzzylite 8
(its vectorised ``Engine.process`` on the same array), measured in the same run (best of 3),
and prints the time per point (and the part spent filling the stages' degree inputs: the
rest is the ordinary engine on the rewritten rule base), the ratio and the largest
difference in units of pyfuzzylite's sampling step ``span / R``.

Usage: ``python benchmarks/bench_chain.py [N]`` (default 20,000 points), from the repository
root; pyfuzzylite must be installed (a test/benchmark dependency only).
"""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import numpy as np  # noqa: E402
from _interchange import fuzzylite_examples  # noqa: E402

from fuzzytune.engines.chain import ChainEngine  # noqa: E402
from fuzzytune.formats.fll import load_fll  # noqa: E402

EXAMPLES = ["mamdani/simple_dimmer_chained.fll", "mamdani/laundry.fll"]


def best(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def _pyfuzzylite(engine, x: np.ndarray) -> np.ndarray:
    for i, var in enumerate(engine.input_variables):
        var.value = x[:, i]
    engine.process()
    return np.column_stack([np.asarray(v.value, dtype=float) for v in engine.output_variables])


def measure(path: Path, n: int, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """(fuzzytune s, of which the stages' degrees s, pyfuzzylite s, largest difference in
    pyfuzzylite steps) for n points."""
    import fuzzylite as fl

    rb = load_fll(path)
    outs = tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs)
    engine = ChainEngine(rb.replace(outputs=outs))
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    x = rng.uniform(lo, hi, (n, len(lo)))
    engine.evaluate_array(x[:10])  # compile once
    ours_t = best(lambda: engine.evaluate_array(x))
    stages_t = best(lambda: engine.degree_inputs(x))
    ours = engine.evaluate_array(x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fle = fl.FllImporter().from_string(path.read_text())
        theirs_t = best(lambda: _pyfuzzylite(fle, x))
        theirs = _pyfuzzylite(fle, x)
    steps = []
    for j, var in enumerate(rb.outputs):
        res = getattr(fle.output_variables[j].defuzzifier, "resolution", 1000)
        ok = ~np.isnan(theirs[:, j])
        err = np.abs(ours[ok, j] - theirs[ok, j]).max(initial=0.0)
        steps.append(err / ((var.range[1] - var.range[0]) / res))
    return ours_t, stages_t, theirs_t, max(steps)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20_000
    rng = np.random.default_rng(0)
    print(f"{'example':32s} {'fuzzytune us/pt':>16s} {'(stages)':>9s} {'pyfuzzylite us/pt':>18s} "
          f"{'ratio':>6s} {'max diff / step':>16s}")  # fmt: skip
    for name in EXAMPLES:
        ours_t, stages_t, theirs_t, steps = measure(fuzzylite_examples() / name, n, rng)
        print(f"{name:32s} {1e6 * ours_t / n:16.2f} {1e6 * stages_t / n:9.2f} "
              f"{1e6 * theirs_t / n:18.2f} "
              f"{theirs_t / ours_t:6.1f} {steps:16.3g}")  # fmt: skip


if __name__ == "__main__":
    main()
