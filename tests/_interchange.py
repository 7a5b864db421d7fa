"""Shared cases for the interchange tests (.fis/.fll/.fcl): random rule bases each format can
express, the bundled rule files, fuzzylite's example tables, and comparison helpers."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
from _systems import random_rulebase

from fuzzytune.engines.fast import FastEngine
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.spec.model import And, Is, Not, Or, Rule, RuleBase, Term
from fuzzytune.spec.validate import check, errors

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data" / "interchange"
BUNDLED = sorted(
    p for p in (ROOT / "rulebases").glob("*.toml") if not p.name.endswith(".tune.toml")
)


def fuzzylite_examples() -> Path:
    import fuzzylite

    return Path(os.path.dirname(fuzzylite.__file__)) / "examples"


def bundled(path: Path) -> RuleBase:
    """A bundled rule file without units and descriptions (no interchange format has both)."""
    rb = load_rulebase(path)
    strip = lambda v: dataclasses.replace(v, unit="", description="")  # noqa: E731
    return rb.replace(
        inputs=tuple(map(strip, rb.inputs)), outputs=tuple(map(strip, rb.outputs)), description=""
    )


def valid_random(seed: int, **methods: object) -> RuleBase:
    """The first valid ``random_rulebase`` from ``seed`` on (deterministic)."""
    for k in range(1000):
        rb = random_rulebase(np.random.default_rng(seed * 1000 + k), **methods)
        if not errors(check(rb, coverage=False)):
            return rb.replace(name=f"random{seed}")
    raise AssertionError("no valid random rule base")


def flat_rules(rb: RuleBase, rng: np.random.Generator) -> RuleBase:
    """``rb`` with rules FIS can say: one connective over distinct inputs, maybe negated."""
    rules = []
    for rule in rb.rules:
        chosen = [v for v in rb.inputs if rng.uniform() < 0.7] or [rb.inputs[0]]
        atoms = []
        for v in chosen:
            atom = Is(v.name, v.terms[int(rng.integers(len(v.terms)))].name)
            atoms.append(Not(atom) if rng.uniform() < 0.25 else atom)
        expr = atoms[0] if len(atoms) == 1 else (And if rng.uniform() < 0.6 else Or)(tuple(atoms))
        rules.append(Rule(expr, rule.consequents, rule.weight))
    return rb.replace(rules=tuple(rules))


def piecewise_linear(rb: RuleBase, rng: np.random.Generator) -> RuleBase:
    """``rb`` with every term replaced by a tri/trap of the same name (no interior vertical
    edge; shoulders at the range ends), as FCL point lists can say exactly."""

    def term(t: Term, lo: float, hi: float) -> Term:
        span = hi - lo
        pts = np.sort(rng.uniform(lo + 0.05 * span, hi - 0.05 * span, 4))
        roll = rng.uniform()
        if roll < 0.2:
            return Term(t.name, "trap", {"a": lo, "b": lo, "c": pts[1], "d": pts[2]})
        if roll < 0.4:
            return Term(t.name, "trap", {"a": pts[1], "b": pts[2], "c": hi, "d": hi})
        if roll < 0.7:
            return Term(t.name, "tri", {"a": pts[0], "b": pts[1], "c": pts[3]})
        return Term(t.name, "trap", dict(zip("abcd", (float(p) for p in pts))))

    def var(v):
        return dataclasses.replace(v, terms=tuple(term(t, *v.range) for t in v.terms))

    return rb.replace(inputs=tuple(map(var, rb.inputs)), outputs=tuple(map(var, rb.outputs)))


def points(rb: RuleBase, n: int, seed: int, outside: float = 0.0) -> np.ndarray:
    """``n`` uniform points over the inputs' ranges, widened by ``outside`` x span each side."""
    rng = np.random.default_rng(seed)
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    pad = outside * (hi - lo)
    return rng.uniform(lo - pad, hi + pad, (n, len(lo)))


def assert_same_outputs(a: RuleBase, b: RuleBase, x: np.ndarray, rtol: float = 1e-9) -> None:
    """Our engine gives the same outputs for ``a`` and ``b`` to ``rtol`` x output span.

    The numbers are bit-identical after a round trip; only rule rewriting (De Morgan, flattened
    connectives) may change the last bits of a firing strength, hence ``1e-9`` of the span.
    """
    assert a.input_names == b.input_names and a.output_names == b.output_names
    ya, yb = FastEngine(a).evaluate_array(x), FastEngine(b).evaluate_array(x)
    span = np.array([v.range[1] - v.range[0] for v in a.outputs])
    err = np.abs(ya - yb).max(axis=0)
    assert (err <= rtol * span).all(), f"max difference {err} (span {span})"
