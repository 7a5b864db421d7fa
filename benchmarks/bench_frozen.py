"""Speed of one frozen-controller step, with ratios against the live engines in the same run.

Target (issue 6): one step <= 3 us in Python for the paper's 2-input controller (measured
before: scikit-fuzzy 8 ms, pyfuzzylite 1.4 ms; the paper 1.5 ms on a Pentium 4). Peers, all on
the same rule base (rulebases/vergence-paper.toml, sum + centroid) and the same random points:

* frozen ``step(**inputs)`` (the hand-specialised scalar path), ``evaluate_point``, and the
  vectorized ``evaluate`` per point on a batch;
* ``FastEngine.evaluate`` on one point (a dict of floats) and ``evaluate_array`` per point on a
  batch;
* scikit-fuzzy ``ControlSystemSimulation.compute()`` (via ``fuzzytune.engines.reference``);
* pyfuzzylite ``Engine.process()`` on one point (GPL, benchmark only, built here).

A second block times the 3-input ``step`` path on ``rulebases/vergence-history.toml`` with
product operators, against ``FastEngine.evaluate`` on one point of the same rule base. A
third times rule-base artifacts (the rules themselves: the paper's controller and
vergence-history as shipped) against ``FastEngine.evaluate`` on one point.

Each figure is the best of several repeats after a warm-up; on a shared machine the absolute
numbers move with the load, the ratios much less.

Run: ``.venv/bin/python benchmarks/bench_frozen.py [--quick]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from fuzzytune import frozen
from fuzzytune.engines.fast import FastEngine
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.model import And, Is, RuleBase

RULEFILE = Path(__file__).resolve().parents[1] / "rulebases" / "vergence-paper.toml"
HISTORY = RULEFILE.with_name("vergence-history.toml")


def best_us(fn, number: int, repeat: int = 5) -> float:
    """Best-of-``repeat`` mean time per call, microseconds (best-of resists a loaded machine)."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def cycling(points: np.ndarray):
    """An endless iterator over the rows (as Python floats), so each call sees a new point."""
    rows = [tuple(r) for r in points.tolist()]
    while True:
        yield from rows


def fuzzylite_engine(rb: RuleBase):
    """The paper's rule base as a pyfuzzylite engine (gauss inputs, trap outputs, and-rules)."""
    import fuzzylite as fl

    def term(t):
        p = t.params
        if t.kind == "gauss":
            return fl.Gaussian(t.name, p["mean"], p["sigma"])
        if t.kind == "trap":
            return fl.Trapezoid(t.name, p["a"], p["b"], p["c"], p["d"])
        if t.kind == "tri":
            return fl.Triangle(t.name, p["a"], p["b"], p["c"])
        raise SystemExit(f"bench_frozen: no pyfuzzylite term for kind {t.kind!r}")

    def sentence(expr) -> str:
        if isinstance(expr, Is):
            return f"{expr.variable} is {expr.term}"
        if isinstance(expr, And):
            return " and ".join(sentence(e) for e in expr.items)
        raise SystemExit("bench_frozen: only and-rules are translated to pyfuzzylite")

    m = rb.methods
    if (m.aggregation, m.defuzzification, m.and_, m.implication) != (
        "sum",
        "centroid",
        "min",
        "min",
    ):
        raise SystemExit("bench_frozen: the pyfuzzylite peer expects sum/centroid/min/min")
    engine = fl.Engine(
        name=rb.name,
        input_variables=[
            fl.InputVariable(
                v.name,
                minimum=v.range[0],
                maximum=v.range[1],
                lock_range=True,
                terms=[term(t) for t in v.terms],
            )
            for v in rb.inputs
        ],
        output_variables=[
            fl.OutputVariable(
                v.name,
                minimum=v.range[0],
                maximum=v.range[1],
                default_value=v.default if v.default is not None else float("nan"),
                aggregation=fl.UnboundedSum(),
                defuzzifier=fl.Centroid(m.resolution),
                terms=[term(t) for t in v.terms],
            )
            for v in rb.outputs
        ],
        rule_blocks=[
            fl.RuleBlock(
                conjunction=fl.Minimum(),
                disjunction=fl.Maximum(),
                implication=fl.Minimum(),
                activation=fl.General(),
                rules=[],
            )
        ],
    )
    block = engine.rule_blocks[0]
    for r in rb.rules:
        then = " and ".join(f"{o} is {t}" for o, t in r.consequents)
        block.rules.append(fl.Rule.create(f"if {sentence(r.antecedent)} then {then}", engine))
    return engine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    scale = 0.2 if args.quick else 1.0

    rb = load_rulebase(RULEFILE)
    rng = np.random.default_rng(0)
    X = rng.random((4096, 2)) * [1.0, 4.0]
    names = rb.input_names

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "vergence.frozen.json"
        t0 = time.perf_counter()
        result = freeze(rb, path)
        t_freeze = time.perf_counter() - t0
        t0 = time.perf_counter()
        ctrl = frozen.load(path)
        t_load = time.perf_counter() - t0
        size_kb = path.stat().st_size / 1024

    engine = FastEngine(rb)
    pts = cycling(X)

    def frozen_step():
        a, b = next(pts)
        return ctrl.step(zncc=a, depth=b)

    def frozen_point():
        return ctrl.evaluate_point(next(pts))

    def iterator_only():
        a, b = next(pts)
        return a

    def fast_single():
        a, b = next(pts)
        return engine.evaluate({names[0]: a, names[1]: b})

    # Warm-up: first calls pay for page faults and allocator growth, not for the method.
    for _ in range(3):
        engine.evaluate_array(X)
        ctrl.evaluate(X)
    for _ in range(2000):
        frozen_step()
        frozen_point()
    n = int(20_000 * scale) or 1000
    reps = 15 if not args.quick else 5
    t_iter = best_us(iterator_only, n, reps)
    t_step = best_us(frozen_step, n, reps) - t_iter
    t_point = best_us(frozen_point, n, reps) - t_iter
    t_batch = best_us(lambda: ctrl.evaluate(X), max(int(50 * scale), 5)) / len(X)
    t_fast1 = best_us(fast_single, max(int(2000 * scale), 100)) - t_iter
    t_fastb = best_us(lambda: engine.evaluate_array(X), max(int(10 * scale), 3)) / len(X)

    peers: dict[str, float] = {}
    try:
        from skfuzzy.control import ControlSystemSimulation

        from fuzzytune.engines.reference import to_skfuzzy

        sim = ControlSystemSimulation(to_skfuzzy(rb), cache=False)

        def skfuzzy_compute():
            a, b = next(pts)
            sim.input[names[0]] = a
            sim.input[names[1]] = b
            sim.compute()
            return sim.output[rb.output_names[0]]

        peers["scikit-fuzzy compute()"] = best_us(skfuzzy_compute, max(int(100 * scale), 10), 3)
    except ImportError as err:  # pragma: no cover - the venv has it
        print(f"(scikit-fuzzy peer skipped: {err})")
    try:
        fle = fuzzylite_engine(rb)
        fin = [fle.input_variable(nm) for nm in names]
        fout = fle.output_variable(rb.output_names[0])

        def fuzzylite_process():
            a, b = next(pts)
            fin[0].value = a
            fin[1].value = b
            fle.process()
            return float(np.ravel(fout.value)[0])

        # Sanity: the pyfuzzylite peer computes the same controller.
        diffs = []
        for a, b in X[:200].tolist():
            fin[0].value, fin[1].value = a, b
            fle.process()
            diffs.append(
                abs(
                    float(np.ravel(fout.value)[0])
                    - engine.evaluate({names[0]: a, names[1]: b})[rb.output_names[0]]
                )
            )
        peers["pyfuzzylite process()"] = best_us(fuzzylite_process, max(int(500 * scale), 20), 3)
        fl_diff = max(diffs)
    except ImportError as err:  # pragma: no cover - the venv has it
        print(f"(pyfuzzylite peer skipped: {err})")
        fl_diff = float("nan")

    err = np.abs(ctrl.evaluate(X) - engine.evaluate_array(X)).max()
    shape = " x ".join(str(s) for s in result.table_shape[:-1])
    print(
        f"frozen controller of {RULEFILE.name}: table {shape}, stated max error "
        f"{result.max_error:.4f} deg (bound 0.05), measured here {err:.4f} deg"
    )
    print(f"  freeze {t_freeze:.1f} s, file {size_kb:.0f} KiB, load+verify {t_load * 1e3:.0f} ms")
    print("one step, microseconds (point iteration overhead subtracted; target <= 3 us)")
    rows = [
        ("frozen step(**inputs)", t_step),
        ("frozen evaluate_point()", t_point),
        ("frozen evaluate() per point, 4096 batch", t_batch),
        ("FastEngine.evaluate() one point", t_fast1),
        ("FastEngine.evaluate_array() per point, 4096", t_fastb),
        *peers.items(),
    ]
    for label, t in rows:
        print(f"  {label:44s} {t:11.3f} us   / frozen step = {t / t_step:10.1f}")
    print(f"  (pyfuzzylite vs FastEngine max |diff| on 200 points: {fl_diff:.2e} deg)")
    verdict = "OK" if t_step <= 3.0 else "ABOVE TARGET"
    print(f"frozen step {t_step:.2f} us vs target 3 us: {verdict}")
    three_inputs(scale, reps)


def three_inputs(scale: float, reps: int) -> None:
    """The 3-input step path on vergence-history.toml with product operators (the smooth
    variant that tabulates within 0.05 deg; the shipped min/min version does not, see
    docs/frozen.md), against FastEngine on the same rule base and points."""
    rb = load_rulebase(HISTORY).with_methods(and_="prod", implication="prod")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "history.frozen.json"
        t0 = time.perf_counter()
        result = freeze(rb, path)
        t_freeze = time.perf_counter() - t0
        ctrl = frozen.load(path)
    engine = FastEngine(rb)
    names = rb.input_names
    rng = np.random.default_rng(1)
    X = rng.random((4096, 3)) * [1.0, 4.0, 2.0] - [0.0, 0.0, 1.0]
    pts = cycling(X)

    def frozen_step():
        a, b, c = next(pts)
        return ctrl.step(**{names[0]: a, names[1]: b, names[2]: c})

    def iterator_only():
        a, b, c = next(pts)
        return {names[0]: a, names[1]: b, names[2]: c}

    def fast_single():
        a, b, c = next(pts)
        return engine.evaluate({names[0]: a, names[1]: b, names[2]: c})

    for _ in range(2000):
        frozen_step()
    n = int(20_000 * scale) or 1000
    t_iter = best_us(iterator_only, n, reps)
    t_step = best_us(frozen_step, n, reps) - t_iter
    t_fast1 = best_us(fast_single, max(int(2000 * scale), 100)) - t_iter
    err = np.abs(ctrl.evaluate(X) - engine.evaluate_array(X)).max()
    shape = " x ".join(str(s) for s in result.table_shape[:-1])
    print(
        f"3 inputs: {HISTORY.name} with and/implication = prod: table {shape}, stated max "
        f"error {result.max_error:.4f} deg, measured here {err:.4f} deg, freeze {t_freeze:.1f} s"
    )
    print(f"  {'frozen step(**inputs)':44s} {t_step:11.3f} us   / frozen step = {1.0:10.1f}")
    print(
        f"  {'FastEngine.evaluate() one point':44s} {t_fast1:11.3f} us   / frozen step = "
        f"{t_fast1 / t_step:10.1f}"
    )
    verdict = "OK" if t_step <= 3.0 else "ABOVE TARGET"
    print(f"frozen 3-input step {t_step:.2f} us vs target 3 us: {verdict}")


def rule_bases(scale: float, reps: int) -> None:
    """Rule-base artifacts (format version 2, the rules themselves): one ``step`` of the
    paper's controller and of vergence-history as shipped (min operators: no table meets
    0.05 deg), against FastEngine on one point of the same rule base and the same points."""
    import logging

    logging.disable(logging.WARNING)
    for label, rb, box in (
        ("vergence-paper", load_rulebase(RULEFILE), [1.0, 4.0]),
        ("vergence-history", load_rulebase(HISTORY), [1.0, 4.0, 2.0]),
    ):
        _time_rule_base(label, rb, box, scale, reps)


def _time_rule_base(label: str, rb: RuleBase, box: list[float], scale: float, reps: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rules.frozen.json"
        result = freeze(rb, path, evaluator="rulebase")
        ctrl = frozen.load(path)
        size_kb = path.stat().st_size / 1024
    engine = FastEngine(rb)
    names = rb.input_names
    rng = np.random.default_rng(2)
    X = rng.random((4096, len(box))) * box - ([0.0, 0.0, 1.0] if len(box) == 3 else 0.0)
    pts = cycling(X)

    def frozen_step():
        return ctrl.step(**dict(zip(names, next(pts))))

    def iterator_only():
        return dict(zip(names, next(pts)))

    def fast_single():
        return engine.evaluate(dict(zip(names, next(pts))))

    for _ in range(50):
        frozen_step()
    n = max(int(500 * scale), 50)
    t_iter = best_us(iterator_only, n, reps)
    t_step = best_us(frozen_step, n, reps) - t_iter
    t_fast1 = best_us(fast_single, n, reps) - t_iter
    err = np.abs(ctrl.evaluate(X) - engine.evaluate_array(X)).max()
    print(
        f"rule base: {label} ({len(box)} inputs, {', '.join(result.modes.values())}), "
        f"{size_kb:.0f} KiB, max |artifact - engine| {err:.2e} deg"
    )
    print(f"  {'frozen rule-base step(**inputs)':44s} {t_step:11.3f} us   / engine = "
          f"{t_step / t_fast1:10.1f}")  # fmt: skip
    print(f"  {'FastEngine.evaluate() one point':44s} {t_fast1:11.3f} us")


if __name__ == "__main__":
    main()
    rule_bases(0.2, 3)
