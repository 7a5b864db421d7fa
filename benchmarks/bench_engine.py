"""Engine benchmark: fuzzytune's FastEngine next to plain numpy, pyfuzzylite and scikit-fuzzy.

Everything is measured in the same run, every row with its measured error against a
brute-force reference of the benchmark's own (``tests/_systems.dense_reference``: rule by
rule, one point at a time, the aggregate on a uniform grid):

1. all 20 aggregation x defuzzification combinations on the paper's system
   (``rulebases/vergence-paper.toml``): us/point batched, the engine's mode and backend
   (``numba`` = the compiled kernel), one thread and every core (``threads=0``), the same
   engine without numba (``compiled=False``: the sampled fallback, with its error), and the
   peers;
2. growth in rules (25 / 100 / 400 / 1,600; ``tests/_systems.many_rules``), all 20 for
   fuzzytune, the peers for four representative combinations;
3. growth in resolution for a sampled mode (Gaussian output terms);
4. single calls on distinct random points (FastEngine.step / evaluate, the cached one-shot
   ``fuzzytune.evaluate``, pyfuzzylite, scikit-fuzzy);
5. build times;
6. the first call of a fresh process, numba's cache cold (as after a fresh install) and warm;
7. pwl (point-list) output terms, exact since issue 20: the paper system with its output terms
   written as the same point lists (the values must equal the trap/tri ones), and as genuinely
   pwl terms (degrees below 1, a step, ends held to the range ends), kernel time and error next
   to the sampled mode they ran in before (``compiled=False``: the file's 1001 samples).

"plain numpy" is a straightforward vectorized Mamdani (memberships, rule loop, aggregate on
a sampled universe, defuzzify on it), the thing one writes without an engine; it is shown at
the rule file's resolution and 10x that, with its error: fuzzytune's error is smaller in
every exact mode, so the ratio at equal error is larger than the one printed.

Usage: ``python benchmarks/bench_engine.py [--quick] [--skfuzzy-big] [--pwl-only]``. scikit-fuzzy is
slow: its points are capped and its 400/1,600-rule builds (minutes) are skipped unless
``--skfuzzy-big``. Timings are best-of-repeats wall times; on a shared machine they vary.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from _fuzzylite import fuzzylite_engine, fuzzylite_evaluate  # noqa: E402
from _systems import dense_reference, many_rules, maxima_unambiguous, paper_like  # noqa: E402

import fuzzytune  # noqa: E402
from fuzzytune.engines.fast import FastEngine  # noqa: E402
from fuzzytune.engines.reference import SkfuzzyEngine, to_skfuzzy  # noqa: E402
from fuzzytune.rulebase.mf_kinds import evaluate_mf  # noqa: E402
from fuzzytune.rulebase.model import And, Is, Not, Or, Term, Variable  # noqa: E402

AGGREGATIONS = ("max", "sum", "min", "probor")
DEFUZZ = ("centroid", "bisector", "mom", "som", "lom")
MAXIMA = ("mom", "som", "lom")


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


def per_point(fn, x: np.ndarray, budget_s: float = 0.4, repeat: int = 3) -> float:
    """Seconds per point of ``fn(x[:m])``, m grown until one call takes ~budget/4."""
    m = min(len(x), 8)
    while True:
        t = best_of(lambda m=m: fn(x[:m]), 1)
        if t > budget_s / 4 or m == len(x):
            break
        m = min(len(x), max(m * 2, int(m * budget_s / 4 / max(t, 1e-9))))
    return best_of(lambda: fn(x[:m]), repeat) / m


# ---- plain numpy ---------------------------------------------------------------------------
def plain_numpy(rb, x: np.ndarray, resolution: int) -> np.ndarray:
    """A plain vectorized Mamdani: firing per rule, aggregate on ``resolution`` samples."""
    m = rb.methods
    memb = {}
    for i, var in enumerate(rb.inputs):
        xi = np.clip(x[:, i], *var.range)
        for t in var.terms:
            memb[(var.name, t.name)] = evaluate_mf(t.kind, t.params, xi)

    def fire(e):
        if isinstance(e, Is):
            return memb[(e.variable, e.term)]
        if isinstance(e, Not):
            return 1.0 - fire(e.expr)
        vals = [fire(item) for item in e.items]
        out = vals[0]
        for v in vals[1:]:
            if isinstance(e, And):
                out = out * v if m.and_ == "prod" else np.minimum(out, v)
            elif isinstance(e, Or):
                out = out + v - out * v if m.or_ == "probor" else np.maximum(out, v)
        return out

    strengths = [fire(r.antecedent) * r.weight for r in rb.rules]
    y = np.empty((len(x), len(rb.outputs)))
    for o, out in enumerate(rb.outputs):
        u = np.linspace(*out.range, resolution)
        agg = None
        for r, rule in enumerate(rb.rules):
            for name, term in rule.consequents:
                if name != out.name:
                    continue
                t: Term = out.term(term)
                mu = evaluate_mf(t.kind, t.params, u)[None, :]
                h = strengths[r][:, None]
                imp = np.minimum(h, mu) if m.implication == "min" else h * mu
                if agg is None:
                    agg = imp
                elif m.aggregation == "max":
                    agg = np.maximum(agg, imp)
                elif m.aggregation == "min":
                    agg = np.minimum(agg, imp)
                elif m.aggregation == "sum":
                    agg = agg + imp
                else:
                    agg = agg + imp - agg * imp
        d = m.defuzzification
        with np.errstate(invalid="ignore", divide="ignore"):
            if d == "centroid":
                val = (agg * u).sum(axis=1) / agg.sum(axis=1)
            elif d == "bisector":
                c = np.cumsum(agg, axis=1)
                val = u[np.argmax(c >= 0.5 * c[:, -1:], axis=1)]
            else:
                top = agg.max(axis=1, keepdims=True)
                at = agg >= top
                first = np.argmax(at, axis=1)
                last = resolution - 1 - np.argmax(at[:, ::-1], axis=1)
                if d == "som":
                    val = u[first]
                elif d == "lom":
                    val = u[last]
                else:
                    val = (at * u).sum(axis=1) / at.sum(axis=1)
        y[:, o] = np.where(np.isfinite(val), val, out.default if out.default is not None else 0)
    return y


# ---- errors -----------------------------------------------------------------------------------
def reference_values(rb, xs: np.ndarray, step: float) -> np.ndarray:
    names = rb.input_names
    out = rb.output_names[0]
    return np.array([dense_reference(rb, dict(zip(names, p)), step)[out] for p in xs])


def max_err(values: np.ndarray, ref: np.ndarray, keep: np.ndarray) -> float:
    ok = keep & np.isfinite(ref)
    return float(np.max(np.abs(values[ok] - ref[ok]))) if ok.any() else float("nan")


def fmt_us(sec: float | None) -> str:
    if sec is None:
        return "      skip"
    return f"{sec * 1e6:10.2f}" if sec < 1e-2 else f"{sec * 1e6:10.0f}"


def section_combinations(rb, x, xa, args) -> None:
    print("1. all 20 combinations, paper system, batched (us/point; error = max |y - ref|)")
    print(f"   reference: own brute force, grid step {args.ref_step:g} deg, {len(xa)} points")
    print(
        f"   {'agg/defuzz':16s} {'mode':16s} {'fuzzytune':>10s} {'err':>8s} {'all cores':>10s} "
        f"{'no numba':>10s} {'err':>8s} "
        f"{'numpy1001':>10s} {'err':>8s} {'numpy10k':>10s} {'err':>8s} "
        f"{'fuzzylite':>10s} {'err':>8s} {'skfuzzy':>10s} {'err':>8s} {'x numpy':>8s} "
        f"{'x eq.err':>8s}"
    )
    fl_res = 1000
    n_sk = 4 if args.quick else 10
    for agg in AGGREGATIONS:
        for d in DEFUZZ:
            rbm = rb.with_methods(aggregation=agg, defuzzification=d)
            eng = FastEngine(rbm)
            eng.evaluate_array(x[:10])
            t_ft = per_point(eng.evaluate_array, x)
            eng_mt = FastEngine(rbm, threads=0)  # the kernel on every core (threads=0)
            eng_mt.evaluate_array(x[:10])
            t_ftmt = per_point(eng_mt.evaluate_array, x, budget_s=0.2)
            eng_np = FastEngine(rbm, compiled=False)  # the fallback (no numba installed)
            t_ftnp = per_point(eng_np.evaluate_array, x, budget_s=0.2)
            ref = reference_values(rbm, xa, args.ref_step)
            keep = np.ones(len(xa), dtype=bool)
            if d in MAXIMA:
                keep = maxima_unambiguous(rbm, xa, atol=1e-3, rtol=1e-4)
            e_ft = max_err(eng.evaluate_array(xa)[:, 0], ref, keep)
            e_ftnp = max_err(eng_np.evaluate_array(xa)[:, 0], ref, keep)
            t_np = per_point(lambda z, r=rbm: plain_numpy(r, z, 1001), x, budget_s=0.2)
            e_np = max_err(plain_numpy(rbm, xa, 1001)[:, 0], ref, keep)
            t_np10 = per_point(lambda z, r=rbm: plain_numpy(r, z, 10001), x, budget_s=0.2)
            e_np10 = max_err(plain_numpy(rbm, xa, 10001)[:, 0], ref, keep)
            fl = fuzzylite_engine(rbm, fl_res)
            t_fl = per_point(lambda z, r=rbm, f=fl: fuzzylite_evaluate(r, f, z), x, budget_s=0.2)
            e_fl = max_err(fuzzylite_evaluate(rbm, fl, xa)[:, 0], ref, keep)
            if agg == "max":  # scikit-fuzzy's sum/probor/min fold differs (docs/engine.md)
                sk = SkfuzzyEngine(rbm)
                t_sk = best_of(lambda s=sk: s.evaluate_array(xa[:n_sk]), 1) / n_sk
                e_sk = max_err(sk.evaluate_array(xa[:n_sk])[:, 0], ref[:n_sk], keep[:n_sk])
                sk_txt = f"{fmt_us(t_sk)} {e_sk:8.1e}"
            else:
                sk_txt = f"{'(fold)':>10s} {'':8s}"
            # plain numpy at fuzzytune's error, extrapolated: its error falls as step^p (p
            # fitted on the two resolutions) and its time grows linearly with the resolution
            eq_txt = "     n/a"
            # (n/a where plain numpy does not converge: probor maxima on saturated sets)
            if e_np > 1.5 * e_np10 > 0 and e_ft > 0 and np.isfinite(e_ft):
                order = np.log10(e_np / e_np10)
                res_eq = 10001 * (e_np10 / e_ft) ** (1.0 / order) if e_ft < e_np10 else 10001
                eq_txt = f"{t_np10 * res_eq / 10001 / t_ft:8.0f}"
            out_name = rb.output_names[0]
            mode = f"{eng.modes[out_name]}/{eng.backends[out_name]}"
            print(
                f"   {agg + '/' + d:16s} {mode:16s} {fmt_us(t_ft)} "
                f"{e_ft:8.1e} {fmt_us(t_ftmt)} {fmt_us(t_ftnp)} {e_ftnp:8.1e} "
                f"{fmt_us(t_np)} {e_np:8.1e} "
                f"{fmt_us(t_np10)} {e_np10:8.1e} "
                f"{fmt_us(t_fl)} {e_fl:8.1e} {sk_txt} {t_np / t_ft:8.1f} {eq_txt}",
                flush=True,
            )
    print("   (mode/backend: numba = the compiled kernel, one thread; all cores = the same with")
    print(f"    FastEngine(threads=0), {os.cpu_count()} threads; no numba = the same engine with")
    print("    compiled=False: the sampled fallback that runs when numba is not installed, at")
    print("    the rule file's resolution (its stated bound: one sample step, 0.045 deg here);")
    print("    x numpy = plain numpy at resolution 1001 / fuzzytune; x eq.err = plain numpy at")
    print("    fuzzytune's error / fuzzytune, extrapolated: error ~ step^p with p fitted on")
    print("    1001 and 10001 samples, time linear in the resolution; maxima errors on rows a")
    print("    sampler can decide; skfuzzy only for max: its other folds are per term; min:")
    print("    the min-aggregated set is empty at these points (MATLAB's definition), every")
    print("    engine returns the default and the reference has no value: err nan)")
    print()


def section_growth(args) -> None:
    sizes = (25, 100) if args.quick else (25, 100, 400, 1600)
    print("2. growth in rules (tests/_systems.many_rules: k x k Gaussian grid, 5 trap outputs)")
    print("   fuzzytune, all 20 combinations, us/point batched:")
    rng = np.random.default_rng(5)
    header = "   " + f"{'rules':>6s} {'agg':7s}" + "".join(f"{d:>11s}" for d in DEFUZZ)
    print(header)
    systems = {n: many_rules(n) for n in sizes}
    for rbn in systems.values():
        x = rng.uniform([0, 0], [1, 4], (2000, 2))
        for agg in AGGREGATIONS:
            cells = []
            for d in DEFUZZ:
                eng = FastEngine(rbn, aggregation=agg, defuzzification=d)
                eng.evaluate_array(x[:2])
                cells.append(per_point(eng.evaluate_array, x, budget_s=0.15, repeat=1))
            print(
                f"   {len(rbn.rules):6d} {agg:7s}" + "".join(fmt_us(c) + " " for c in cells),
                flush=True,
            )
    print()
    print("   the peers on four combinations (error vs the brute force at step 0.005, 6 points):")
    print(
        f"   {'rules':>6s} {'agg/defuzz':16s} {'fuzzytune':>10s} {'err':>8s} "
        f"{'numpy1001':>10s} {'err':>8s} {'fuzzylite':>10s} {'err':>8s} {'skfuzzy':>10s}"
    )
    for n_rules, rbn in systems.items():
        x = rng.uniform([0, 0], [1, 4], (400, 2))
        xa = x[:6]
        for agg, d in (
            ("sum", "centroid"),
            ("sum", "bisector"),
            ("max", "centroid"),
            ("probor", "centroid"),
        ):
            rbm = rbn.with_methods(aggregation=agg, defuzzification=d)
            eng = FastEngine(rbm)
            eng.evaluate_array(x[:2])
            t_ft = per_point(eng.evaluate_array, x, budget_s=0.15, repeat=1)
            ref = reference_values(rbm, xa, 0.005)
            keep = np.ones(len(xa), dtype=bool)
            e_ft = max_err(eng.evaluate_array(xa)[:, 0], ref, keep)
            t_np = per_point(lambda z, r=rbm: plain_numpy(r, z, 1001), x, budget_s=0.15, repeat=1)
            e_np = max_err(plain_numpy(rbm, xa, 1001)[:, 0], ref, keep)
            fl = fuzzylite_engine(rbm, 1000)
            t_fl = per_point(
                lambda z, r=rbm, f=fl: fuzzylite_evaluate(r, f, z), x, budget_s=0.15, repeat=1
            )
            e_fl = max_err(fuzzylite_evaluate(rbm, fl, xa)[:, 0], ref, keep)
            t_sk = None
            if agg == "max" and (n_rules <= 100 or args.skfuzzy_big):
                sk = SkfuzzyEngine(rbm)
                t_sk = best_of(lambda s=sk, z=xa[:3]: s.evaluate_array(z), 1) / 3
            print(
                f"   {len(rbn.rules):6d} {agg + '/' + d:16s} {fmt_us(t_ft)} {e_ft:8.1e} "
                f"{fmt_us(t_np)} {e_np:8.1e} {fmt_us(t_fl)} {e_fl:8.1e} {fmt_us(t_sk)}",
                flush=True,
            )
    print("   (skfuzzy: max only - its sum/probor fold differs; 400/1600-rule builds take")
    print("    minutes, skipped unless --skfuzzy-big)")
    print()


def section_resolution(rb, args) -> None:
    print("3. growth in resolution: a sampled mode (the paper system with Gaussian output")
    print("   terms, max/centroid), us/point batched, error vs the brute force at step 0.0005")
    out = rb.outputs[0]
    gauss_terms = tuple(
        Term(t.name, "gauss", {"mean": 0.5 * (t.params["b"] + t.params["c"]), "sigma": 3.0})
        for t in out.terms
    )
    rbg = rb.replace(outputs=(dataclasses.replace(out, terms=gauss_terms),))
    rng = np.random.default_rng(7)
    x = rng.uniform([0, 0], [1, 4], (4000, 2))
    xa = x[:8]
    print(f"   {'resolution':>10s} {'fuzzytune':>10s} {'err':>8s} {'numpy':>10s} {'err':>8s} "
          f"{'fuzzylite':>10s} {'err':>8s}")  # fmt: skip
    resolutions = (101, 1001, 10001) if args.quick else (101, 1001, 10001, 100001)
    for res in resolutions:
        rbm = rbg.with_methods(aggregation="max", defuzzification="centroid", resolution=res)
        ref = reference_values(rbm, xa, 0.0005)
        keep = np.ones(len(xa), dtype=bool)
        eng = FastEngine(rbm)
        t_ft = per_point(eng.evaluate_array, x, budget_s=0.2, repeat=1)
        e_ft = max_err(eng.evaluate_array(xa)[:, 0], ref, keep)
        t_np = per_point(lambda z, r=rbm, n=res: plain_numpy(r, z, n), x, budget_s=0.2, repeat=1)
        e_np = max_err(plain_numpy(rbm, xa, res)[:, 0], ref, keep)
        fl = fuzzylite_engine(rbm, res - 1)
        t_fl = per_point(lambda z, r=rbm, f=fl: fuzzylite_evaluate(r, f, z), x, 0.2, repeat=1)
        e_fl = max_err(fuzzylite_evaluate(rbm, fl, xa)[:, 0], ref, keep)
        print(
            f"   {res:10d} {fmt_us(t_ft)} {e_ft:8.1e} {fmt_us(t_np)} {e_np:8.1e} "
            f"{fmt_us(t_fl)} {e_fl:8.1e}  ({eng.modes[out.name]})",
            flush=True,
        )
    print()


def section_single(rb, args) -> None:
    print("4. single calls, a distinct random point every call (us/call, best of runs of 200)")
    rng = np.random.default_rng(11)
    n = 1000 if args.quick else 5000
    lo = [v.range[0] for v in rb.inputs]
    hi = [v.range[1] for v in rb.inputs]
    pts = [dict(zip(rb.input_names, map(float, r))) for r in rng.uniform(lo, hi, (n, len(lo)))]
    rows = np.array([[p[k] for k in rb.input_names] for p in pts])
    engine = FastEngine(rb)
    fl = fuzzylite_engine(rb, 1000)
    sk = SkfuzzyEngine(rb)

    def loop(fn, items, chunk=200):
        # the best of short runs (200 calls, a few ms each): on a shared machine a
        # preemption spoils one run, not the figure
        runs = [items[s : s + chunk] for s in range(0, len(items), chunk)]
        return min(best_of(lambda r=r: [fn(p) for p in r], 3) / len(r) for r in runs)

    ref = reference_values(rb, rows[:5], args.ref_step)
    cases = [
        ("FastEngine.step(**point)", lambda p: engine.step(**p), pts),
        ("FastEngine.evaluate(point)", engine.evaluate, pts),
        ("fuzzytune.evaluate(rb, point) (cached)", lambda p: fuzzytune.evaluate(rb, p), pts),
        (
            "FastEngine.evaluate_array(row)",
            lambda r: engine.evaluate_array(r[None, :]),
            list(rows),
        ),
        ("pyfuzzylite 8.0.6, one point", lambda r: fuzzylite_evaluate(rb, fl, r[None, :]),
         list(rows[:300])),
        ("scikit-fuzzy 0.5.0, one compute()", lambda r: sk.evaluate_array(r[None, :]),
         list(rows[:20])),
    ]  # fmt: skip
    five = np.ones(5, dtype=bool)
    errs = [
        max_err(np.array([engine.step(**p) for p in pts[:5]]), ref, five),
        max_err(np.array([engine.evaluate(p)["step"] for p in pts[:5]]), ref, five),
        max_err(np.array([fuzzytune.evaluate(rb, p)["step"] for p in pts[:5]]), ref, five),
        max_err(engine.evaluate_array(rows[:5])[:, 0], ref, five),
        max_err(fuzzylite_evaluate(rb, fl, rows[:5])[:, 0], ref, five),
        max_err(sk.evaluate_array(rows[:5])[:, 0], ref, five),
    ]
    timings = []
    for (name, fn, items), e in zip(cases, errs):
        t = loop(fn, items)
        timings.append(t)
        print(f"   {name:42s} {t * 1e6:10.2f} us   err {e:8.1e}")
    print(f"   step() vs pyfuzzylite single: {timings[4] / timings[0]:8.0f}x, vs scikit-fuzzy: "
          f"{timings[5] / timings[0]:8.0f}x")  # fmt: skip
    print("   FastEngine.step(**point) for every combination (us/call, distinct points):")
    print("   " + f"{'agg':7s}" + "".join(f"{d:>11s}" for d in DEFUZZ))
    for agg in AGGREGATIONS:
        cells = []
        for d in DEFUZZ:
            eng = FastEngine(rb, aggregation=agg, defuzzification=d)
            eng.step(**pts[0])
            cells.append(loop(lambda p, e=eng: e.step(**p), pts[:2000]))
        print("   " + f"{agg:7s}" + "".join(fmt_us(c) + " " for c in cells), flush=True)
    print()


def section_build(args) -> None:
    print("5. build time")
    print(f"   {'rules':>6s} {'fuzzytune':>12s} {'scikit-fuzzy':>14s} {'pyfuzzylite':>12s}")
    for n_rules in (25, 100, 400) if args.quick else (25, 100, 400, 1600):
        rbn = many_rules(n_rules)
        t_ft = best_of(lambda rbn=rbn: FastEngine(rbn), 5)
        t_flb = best_of(lambda rbn=rbn: fuzzylite_engine(rbn, 1000), 1)
        if n_rules <= 100 or args.skfuzzy_big:
            sk_txt = f"{best_of(lambda rbn=rbn: to_skfuzzy(rbn), 1) * 1e3:11.1f} ms"
        else:
            sk_txt = "    (skipped)"
        print(f"   {len(rbn.rules):6d} {t_ft * 1e3:9.3f} ms {sk_txt:>14s} {t_flb * 1e3:9.1f} ms")
    print()


def _pwl_outputs(rb, shaped: bool):
    """The rule base with its output terms as point lists: the trap/tri corners themselves
    (``shaped=False``), or reshaped (``True``): each inner plateau lowered to 0.8 with a step
    down to 0.5 at its middle, the shoulders at 0.9 held from their inner corner to the range
    end (the first / last y of the list)."""
    out = rb.outputs[0]
    lo, hi = out.range
    terms = []
    for t in out.terms:
        p = t.params
        a, b = float(p["a"]), float(p["b"])
        c, d = (float(p["c"]), float(p["d"])) if t.kind == "trap" else (b, float(p["c"]))
        if not shaped:
            pts = ((a, 0.0), (b, 1.0), (c, 1.0), (d, 0.0))
        elif a <= lo:
            pts = ((c, 0.9), (d, 0.0))
        elif d >= hi:
            pts = ((a, 0.0), (b, 0.9))
        else:
            m = 0.5 * (b + c)
            pts = ((a, 0.0), (b, 0.8), (m, 0.8), (m, 0.5), (c, 0.5), (d, 0.0))
        terms.append(Term(t.name, "pwl", {}, points=pts))
    new_out = dataclasses.replace(out, terms=tuple(terms))
    assert isinstance(new_out, Variable)
    return dataclasses.replace(rb, outputs=(new_out,))


def section_pwl(rb, x, xa, args) -> None:
    print("7. pwl output terms (issue 20: exact; before, sampled at the file's resolution)")
    print(f"   reference: own brute force, grid step {args.ref_step:g} deg, {len(xa)} points")
    print(
        f"   {'agg/defuzz':16s} {'trap/tri':>10s} {'as pwl':>10s} {'|diff|':>8s} "
        f"{'mode':>10s} {'pwl shaped':>10s} {'err':>8s} {'sampled':>10s} {'err':>8s}"
    )
    same, shaped = _pwl_outputs(rb, False), _pwl_outputs(rb, True)
    out_name = rb.output_names[0]
    for agg in AGGREGATIONS:
        for d in DEFUZZ:
            methods = {"aggregation": agg, "defuzzification": d}
            eng = FastEngine(rb.with_methods(**methods))
            eng_same = FastEngine(same.with_methods(**methods))
            rbs = shaped.with_methods(**methods)
            eng_pwl = FastEngine(rbs)
            eng_old = FastEngine(rbs, compiled=False)  # the sampled mode pwl outputs ran in
            for e in (eng, eng_same, eng_pwl):
                e.evaluate_array(x[:10])
            t_trap = per_point(eng.evaluate_array, x)
            t_same = per_point(eng_same.evaluate_array, x)
            t_pwl = per_point(eng_pwl.evaluate_array, x)
            t_old = per_point(eng_old.evaluate_array, x, budget_s=0.2)
            diff = np.abs(eng.evaluate_array(xa) - eng_same.evaluate_array(xa))
            diff_txt = f"{np.nanmax(diff):8.1e}" if np.isfinite(diff).any() else "     nan"
            ref = reference_values(rbs, xa, args.ref_step)
            keep = np.ones(len(xa), dtype=bool)
            if d in MAXIMA:
                keep = maxima_unambiguous(rbs, xa, atol=1e-3, rtol=1e-4)
            e_pwl = max_err(eng_pwl.evaluate_array(xa)[:, 0], ref, keep)
            e_old = max_err(eng_old.evaluate_array(xa)[:, 0], ref, keep)
            print(
                f"   {agg + '/' + d:16s} {fmt_us(t_trap)} {fmt_us(t_same)} {diff_txt} "
                f"{eng_pwl.modes[out_name]:>10s} {fmt_us(t_pwl)} {e_pwl:8.1e} "
                f"{fmt_us(t_old)} {e_old:8.1e}",
                flush=True,
            )
    print("   (us/point batched, one thread; as pwl = the same shapes as point lists, |diff| its")
    print("    largest difference from trap/tri; pwl shaped = the reshaped terms, err against the")
    print("    brute force; sampled = the same engine with compiled=False, the sampled mode pwl")
    print("    outputs ran in before issue 20 (bound: one sample step, 0.045 deg here); maxima")
    print("    errors on rows a sampler can decide; sum/mom and sum/lom: at one point Gaussian")
    print("    tails fire D at 6e-12, so the exact maximum is a bump ~6e-11 wide, 2.7e-12 above")
    print("    DM's plateau (over MAX_RTOL of it): the kernel reports it, the sampled reference")
    print("    cannot see it and reports the plateau: err 2.3 / 4.5 deg is that row)")
    print()


_FIRST_CALL = """
import sys, time
t0 = time.perf_counter()
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.engines.fast import FastEngine
rb = load_rulebase(sys.argv[1])
FastEngine(rb, aggregation="max", defuzzification="mom").step(zncc=0.4, depth=1.2)
print(f"{time.perf_counter() - t0:.2f}")
"""


def section_first_call(origin: str) -> None:
    """A fresh process's first kernel call: with numba's cache cold (an empty NUMBA_CACHE_DIR,
    as after a fresh install) and warm (the same directory again)."""
    import subprocess
    import tempfile

    print("6. first call of a fresh process (max/mom: the kernel; s, with its stderr lines)")
    path = str(ROOT / "rulebases" / "vergence-paper.toml")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        for label in ("cold cache", "warm cache"):
            run = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL, path],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            lines = [line for line in run.stderr.splitlines() if line.strip()]
            said = " | ".join(lines) if lines else "(nothing on stderr)"
            print(f"   {label:11s} {float(run.stdout):7.2f} s   {said}", flush=True)
    print()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer points and sizes")
    parser.add_argument(
        "--skfuzzy-big", action="store_true", help="also build 400/1,600 rules in scikit-fuzzy"
    )
    parser.add_argument("--pwl-only", action="store_true", help="only section 7 (pwl outputs)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    logging.disable(logging.WARNING)  # the engines' "declared default" notes
    rb, origin = _paper()
    args.ref_step = 0.001 if args.quick else 0.0005
    rng = np.random.default_rng(0)
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    x = rng.uniform(lo, hi, (20_000, len(lo)))
    n_acc = 8 if args.quick else 20
    xa = np.concatenate([x[:n_acc], [lo, hi, 0.5 * (lo + hi)]])
    t0 = time.perf_counter()
    print(
        f"system: {origin} ({len(rb.rules)} rules, {rb.methods.aggregation} / "
        f"{rb.methods.defuzzification}, implication {rb.methods.implication})"
    )
    print()
    if args.pwl_only:
        section_pwl(rb, x, xa, args)
        print(f"(benchmark took {time.perf_counter() - t0:.0f} s)")
        return 0
    section_combinations(rb, x, xa, args)
    section_growth(args)
    section_resolution(rb, args)
    section_single(rb, args)
    section_build(args)
    if not args.quick:
        section_first_call(origin)
    section_pwl(rb, x, xa, args)
    print(f"(benchmark took {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
