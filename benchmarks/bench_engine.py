"""Engine benchmark: fuzzytune's FastEngine vs scikit-fuzzy and pyfuzzylite, in one run.

Prints points/s (batched, float64), microseconds per single point, the error against a
0.0005-deg brute-force reference grid, and build times for 25/100/400 rules, with ratios
against the peers measured in the same run. The paper's system is
``rulebases/vergence-paper.toml`` when the TOML loader is available, else the code-built
paper-like system of ``tests/_systems.py``.

Usage: ``python benchmarks/bench_engine.py [--quick] [--skfuzzy-400]``
(scikit-fuzzy needs ~1-2 min to build 400 rules, so that case is skipped unless asked.)
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from _fuzzylite import fuzzylite_engine, fuzzylite_evaluate  # noqa: E402
from _systems import dense_reference, many_rules, maxima_unambiguous, paper_like  # noqa: E402

from fuzzytune.engines.fast import FastEngine  # noqa: E402
from fuzzytune.engines.reference import SkfuzzyEngine, to_skfuzzy  # noqa: E402


def _paper():
    try:
        from fuzzytune.formats.toml import load_rulebase

        return load_rulebase(ROOT / "rulebases" / "vergence-paper.toml"), "vergence-paper.toml"
    except Exception as err:  # noqa: BLE001 - the benchmark must run without the loader
        print(f"(loader unavailable: {err}; using the code-built paper-like system)")
        return paper_like(), "tests/_systems.paper_like"


def best_of(fn, repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls, in seconds."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def per_call(fn, n: int, repeat: int = 3) -> float:
    """Seconds per call of ``fn`` over ``n`` calls (best of ``repeat``)."""
    return best_of(lambda: [fn() for _ in range(n)], repeat) / n


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer points (smoke run)")
    parser.add_argument(
        "--skfuzzy-400", action="store_true", help="also build 400 rules in skfuzzy"
    )
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    rb, origin = _paper()
    names = rb.input_names
    rng = np.random.default_rng(0)
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    n_batch = 20_000 if args.quick else 200_000
    x = rng.uniform(lo, hi, (n_batch, len(names)))
    point = dict(zip(names, (float(v) for v in x[0])))
    print(
        f"system: {origin} ({len(rb.rules)} rules, {rb.methods.aggregation} / "
        f"{rb.methods.defuzzification}, implication {rb.methods.implication})"
    )
    print()

    # ---- throughput and latency -----------------------------------------------------
    fast = FastEngine(rb)
    fast.evaluate_array(x[:100])
    t_fast = best_of(lambda: fast.evaluate_array(x), 3)
    fast_single = per_call(lambda: fast.evaluate(point), 2000 if not args.quick else 300)
    fast_array1 = per_call(lambda: fast.evaluate_array(x[:1]), 2000 if not args.quick else 300)

    n_sk = 20 if args.quick else 60
    sk_scalar = SkfuzzyEngine(rb)
    sk_array = SkfuzzyEngine(rb, array_mode=True)
    t_sk_single = best_of(lambda: sk_scalar.evaluate_array(x[:n_sk]), 2) / n_sk
    t_sk_array = best_of(lambda: sk_array.evaluate_array(x[: n_sk * 4]), 2) / (n_sk * 4)

    fl_res = 1000
    fl = fuzzylite_engine(rb, fl_res)
    n_fl = 2000 if not args.quick else 500
    t_fl_vec = best_of(lambda: fuzzylite_evaluate(rb, fl, x[:n_fl]), 3) / n_fl
    t_fl_single = per_call(lambda: fuzzylite_evaluate(rb, fl, x[:1]), 100 if not args.quick else 30)

    rows = [
        ("fuzzytune FastEngine, batched", t_fast / n_batch),
        ("fuzzytune FastEngine, single evaluate()", fast_single),
        ("fuzzytune FastEngine, single evaluate_array()", fast_array1),
        ("scikit-fuzzy 0.5.0, one compute() per point", t_sk_single),
        ("scikit-fuzzy 0.5.0, array input", t_sk_array),
        (f"pyfuzzylite 8.0.6, vectorized (resolution {fl_res})", t_fl_vec),
        (f"pyfuzzylite 8.0.6, single point (resolution {fl_res})", t_fl_single),
    ]
    print(f"{'engine':52s} {'us/point':>12s} {'points/s':>12s}")
    for name, sec in rows:
        print(f"{name:52s} {sec * 1e6:12.2f} {1.0 / sec:12.0f}")
    print()
    print("ratios (how many times faster fuzzytune is):")
    print(f"  batched vs scikit-fuzzy array input : {t_sk_array / (t_fast / n_batch):10.0f}x")
    print(f"  batched vs pyfuzzylite vectorized   : {t_fl_vec / (t_fast / n_batch):10.0f}x")
    print(f"  single vs scikit-fuzzy compute()    : {t_sk_single / fast_single:10.0f}x")
    print(f"  single vs pyfuzzylite single point  : {t_fl_single / fast_single:10.0f}x")
    print()

    # ---- accuracy against a 0.0005-deg brute-force grid -----------------------------
    n_acc = 30 if args.quick else 150
    xa = np.concatenate([x[:n_acc], [lo, hi, 0.5 * (lo + hi)]])
    print(f"error vs a 0.0005-unit brute-force reference grid ({len(xa)} points; max |err|):")
    print(
        f"  {'aggregation/defuzz':22s} {'mode':9s} {'fuzzytune':>11s} "
        f"{'scikit-fuzzy':>13s} {'fuzzylite':>11s}"
    )
    for agg, defuzz in [
        (rb.methods.aggregation, rb.methods.defuzzification),
        ("max", "centroid"),
        ("max", "mom"),
        ("sum", "bisector"),
        ("probor", "centroid"),
        ("probor", "som"),
    ]:
        rbm = rb.with_methods(aggregation=agg, defuzzification=defuzz)
        n_here = (
            len(xa) if (agg, defuzz) == (rb.methods.aggregation, rb.methods.defuzzification) else 33
        )
        xs = xa[-n_here:]
        ref = np.array(
            [dense_reference(rbm, dict(zip(names, p)), 0.0005)[rb.output_names[0]] for p in xs]
        )
        eng = FastEngine(rbm)
        ours = eng.evaluate_array(xs)[:, 0]
        sk = SkfuzzyEngine(rbm).evaluate_array(xs[:15])[:, 0]
        flm = fuzzylite_evaluate(rbm, fuzzylite_engine(rbm, 1000), xs)[:, 0]
        mode = eng.modes[rb.output_names[0]]
        keep = np.ones(len(xs), dtype=bool)
        note = ""
        if defuzz in ("mom", "som", "lom"):
            keep = maxima_unambiguous(rbm, xs, atol=1e-3, rtol=1e-4)
            note = f"  ({(~keep).sum()} near-tie rows skipped)"
        e_ours = np.nanmax(np.abs(ours - ref)[keep])
        e_sk = np.nanmax(np.abs(sk - ref[:15])[keep[:15]])
        e_fl = np.nanmax(np.abs(flm - ref)[keep])
        print(
            f"  {agg + '/' + defuzz:22s} {mode:9s} {e_ours:11.2e} {e_sk:13.2e} {e_fl:11.2e}{note}"
        )
    print(
        "  (scikit-fuzzy's sum/probor accumulation is per term, not MATLAB's: see docs/engine.md)"
    )
    print()

    # ---- build time -----------------------------------------------------------------
    print(f"{'build':30s} {'fuzzytune':>12s} {'scikit-fuzzy':>14s} {'pyfuzzylite':>12s}")
    for n_rules in (25, 100, 400):
        rbn = many_rules(n_rules)
        t_ft = best_of(lambda rbn=rbn: FastEngine(rbn), 20)
        t_flb = best_of(lambda rbn=rbn: fuzzylite_engine(rbn, 1000), 3)
        if n_rules <= 100 or args.skfuzzy_400:
            t_skb = best_of(lambda rbn=rbn: to_skfuzzy(rbn), 1)
            sk_txt = f"{t_skb * 1e3:11.1f} ms"
        else:
            sk_txt = "    (skipped)"
        print(
            f"{f'{len(rbn.rules)} rules':30s} {t_ft * 1e3:9.3f} ms {sk_txt:>14s} "
            f"{t_flb * 1e3:9.1f} ms"
        )
    print("  (scikit-fuzzy 400 rules skipped by default: it takes ~1.5 min; use --skfuzzy-400)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
