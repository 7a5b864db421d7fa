"""Shared cases for the interchange tests (.fis/.fll/.fcl): random rule bases each format can
express, the bundled rule files, fuzzylite's example tables, and comparison helpers."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
from _systems import random_rulebase

from fuzzytune.engines import engine_for
from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.stateful import StatefulEngine, needs_state
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.model import And, Is, Not, Or, Rule, RuleBase, Term
from fuzzytune.rulebase.validate import check, errors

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


# ---------------------------------------------------------------------------------------------
# the interchange corpus (tests/data/corpus, SOURCES.md there) and pyfuzzylite's examples
# ---------------------------------------------------------------------------------------------

CORPUS = Path(__file__).resolve().parent / "data" / "corpus"
SUFFIXES = (".fis", ".fll", ".fcl")


def corpus_files() -> list[tuple[str, Path]]:
    """Every corpus file as ``(dialect group, path)``, duplicates (same bytes) once.

    Groups: the folder under tests/data/corpus (``fuzzylite-5.0``, ``fuzzylite-6.0``,
    ``octave``, ``jfuzzylogic``) and ``pyfuzzylite-8`` for the .fll examples pyfuzzylite ships
    (its FLL exporter's output; read from the installed package, nothing copied).
    """
    import hashlib

    found = [(p.relative_to(CORPUS).parts[0], p) for p in sorted(CORPUS.rglob("*"))
             if p.suffix in SUFFIXES]  # fmt: skip
    found += [("pyfuzzylite-8", p) for p in sorted(fuzzylite_examples().rglob("*.fll"))]
    seen: set[str] = set()
    out = []
    for group, path in found:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest not in seen:
            seen.add(digest)
            out.append((group, path))
    return out


def load_any(path: Path) -> RuleBase:
    """Read a .fis/.fll/.fcl file with its format's reader.

    An .fcl file holding several FUNCTION_BLOCKs (each its own system, read by name) counts
    as imported when every block imports; the first block's rule base is returned.
    """
    from fuzzytune.formats.fcl import fcl_blocks, load_fcl
    from fuzzytune.formats.fis import load_fis
    from fuzzytune.formats.fll import load_fll

    if path.suffix == ".fcl" and len(names := fcl_blocks(path)) > 1:
        return [load_fcl(path, block=name) for name in names][0]
    return {".fis": load_fis, ".fll": load_fll, ".fcl": load_fcl}[path.suffix](path)


def fld_table(path: Path, every: int = 1) -> tuple[list[str], np.ndarray]:
    """A fuzzylite .fld reference table: header names and rows (every ``every``-th)."""
    import re

    with path.open() as fh:
        header = fh.readline().split()
        skip = 1
        if header and header[0] == "#@Engine:":  # fuzzylite 5: '#@InputVariable: a; ...'
            header = re.findall(r"@\w+Variable:\s*([^;]+);", fh.readline())
            skip = 2
    return header, np.loadtxt(path, skiprows=skip, ndmin=2, comments=None)[::every]


def fld_resolution(path: Path) -> int:
    """The defuzzifier resolution of the engine that wrote ``path`` (.fld): the smallest one
    in the .fll beside it (fuzzylite's default 100 when it says none)."""
    import re

    fll = path.with_suffix(".fll")
    found = re.findall(r"defuzzifier:\s*\w+\s+(\d+)", fll.read_text()) if fll.exists() else []
    return min((int(r) for r in found), default=100)


#: the fuzzytune kinds the engine is getting support for (issue 20); until it has, the corpus
#: evaluates rule bases using them through pyfuzzylite built from the imported RuleBase
NEW_KINDS = frozenset({"pwl", "singleton", "constant", "linear"})


def engine_supports(rb: RuleBase) -> bool:
    """Whether FastEngine evaluates ``rb`` (tried on one point: the engine helper is adding
    pwl/Sugeno support in parallel; this says which path the corpus test took)."""
    from fuzzytune.errors import FuzzytuneError

    kinds = {t.kind for v in rb.inputs + rb.outputs for t in v.terms}
    methods = {rb.methods_for(v.name).defuzzification for v in rb.outputs}
    if not kinds & NEW_KINDS and not methods & {"wtaver", "wtsum"}:
        return True  # a Mamdani system of the classic kinds: the engine must evaluate it
    try:
        x = points(rb, 1, 0)
        outs = tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs)
        engine_for(rb.replace(outputs=outs)).evaluate_array(x)
    except FuzzytuneError:
        return False
    return True


def evaluate_with_defaults(rb: RuleBase, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """Outputs at ``x`` and a mask of rows where no rule fired, by FastEngine when it supports
    ``rb``, else by pyfuzzylite built from ``rb`` (tests/_fuzzylite.py). Returns also which."""
    if needs_state(rb):  # hold_previous or formulas reading outputs: rows in order
        outs = tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs)
        y, empty = StatefulEngine(rb.replace(outputs=outs)).evaluate_rows(x)
        return y, empty, "fuzzytune"
    if engine_supports(rb):
        outs = tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs)
        engine = engine_for(rb.replace(outputs=outs))
        got, ex = engine.evaluate(dict(zip(rb.input_names, x.T)), explain=True)
        y = np.column_stack([got[v.name] for v in rb.outputs])
        empty = np.column_stack([ex.defaulted[v.name] for v in rb.outputs])
        return y, empty, "fuzzytune"
    import warnings

    from _fuzzylite import fuzzylite_engine, fuzzylite_evaluate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        engine = fuzzylite_engine(rb, 10 * (rb.methods.resolution - 1))
        for var in engine.output_variables:
            res = rb.methods_for(var.name).resolution
            if hasattr(var.defuzzifier, "resolution"):
                var.defuzzifier.resolution = 10 * (res - 1)
        y = fuzzylite_evaluate(rb, engine, x)
    return y, np.isnan(y), "pyfuzzylite"
