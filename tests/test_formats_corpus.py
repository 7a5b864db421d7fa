"""The interchange corpus (issue 20's "Done when"): files written by fuzzylite 5 and 6 (.fis,
.fcl, .fll with their .fld tables), pyfuzzylite 8 (its shipped .fll examples, read from the
installed package), Octave's fuzzy-logic-toolkit (.fis) and jFuzzyLogic (.fcl with its own
reference outputs). Sources and licences: tests/data/corpus/SOURCES.md.

- Every file imports or is refused with one line naming the file (never another exception),
  and the import rate is at least the measured one (printed by benchmarks/bench_interchange.py).
- Every imported file with a reference table from its own tool reproduces it within that
  tool's sampling error: fuzzylite integrates on ``R`` midpoints (``R`` of the engine that
  wrote the .fld), which places any abscissa to within ``span / R``; jFuzzyLogic sums 1000
  samples (``span / 1000``) and its junit tables round to 0.01.
- Rule bases with pwl, singleton or Takagi-Sugeno outputs are evaluated by pyfuzzylite built
  from the IMPORTED rule base until fuzzytune's engine evaluates them (``evaluate_with_
  defaults`` says which path ran); the comparison is then our mapping against the tool's table.
"""

from __future__ import annotations

import collections

import numpy as np
import pytest
from _interchange import (
    CORPUS,
    corpus_files,
    evaluate_with_defaults,
    fld_resolution,
    fld_table,
    load_any,
)

from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.stateful import needs_state
from fuzzytune.errors import FuzzytuneError

FILES = corpus_files()
#: measured import rate of this corpus, 316 / 345 = 91.6 % (benchmarks/bench_interchange.py
#: prints the table); the issue asks for 0.9: the refusals left are listed in
#: docs/interchange.md (jFuzzyLogic non-controllers, hybrid and chained .fis, ...)
MIN_RATE = 0.91
#: at most this many rows per table, spread over all of it (its first rows are often one corner
#: of the input space, where two disagreements hid): keeps the test fast
ROWS = 48


def _imported() -> dict[str, object]:
    out = {}
    for _group, path in FILES:
        try:
            out[str(path)] = load_any(path)
        except FuzzytuneError as err:
            out[str(path)] = err
    return out


IMPORTED = _imported()


def test_corpus_is_mixed_and_large():
    groups = collections.Counter(g for g, _ in FILES)
    suffixes = collections.Counter(p.suffix for _, p in FILES)
    assert set(groups) == {
        "fuzzylite-5.0",
        "fuzzylite-6.0",
        "pyfuzzylite-8",
        "octave",
        "jfuzzylogic",
    }
    assert min(suffixes.values()) >= 60 and len(FILES) >= 300
    for folder in ("fuzzylite-5.0", "fuzzylite-6.0", "octave", "jfuzzylogic"):
        licences = [p.name for p in (CORPUS / folder).iterdir() if p.is_file()]
        assert {"LICENSE", "COPYING"} & set(licences), f"{folder}: no licence beside the files"
    assert (CORPUS / "SOURCES.md").is_file()


def test_import_rate_and_one_line_refusals():
    """Every refusal is one line that names the file (and almost always the line)."""
    table = collections.Counter()
    for group, path in FILES:
        got = IMPORTED[str(path)]
        ok = not isinstance(got, FuzzytuneError)
        table[(group, path.suffix, ok)] += 1
        if not ok:
            message = str(got)
            assert "\n" not in message and message.startswith(f"{path}"), message
            assert "internal error" not in message and "Traceback" not in message
    rate = sum(v for k, v in table.items() if k[2]) / len(FILES)
    print(f"\ninterchange corpus: {rate:.1%} of {len(FILES)} files import")
    for group, suffix in sorted({k[:2] for k in table}):
        print(f"  {group:14s} {suffix}  {table[(group, suffix, True)]:3d} imported, "
              f"{table[(group, suffix, False)]:3d} refused")  # fmt: skip
    assert rate >= MIN_RATE


def _fld_cases() -> list[tuple[str, object]]:
    cases = []
    for group, path in FILES:
        fld = path.with_suffix(".fld")
        if fld.exists() and not isinstance(IMPORTED[str(path)], FuzzytuneError):
            cases.append(pytest.param(group, path, id=f"{group}/{path.name}"))
    return cases


#: imported files whose fuzzylite table was computed from more digits than the file has:
#: their rows are checked within the table's sampling step OR the first-order effect of the
#: file's rounding (:func:`_rounding_bound`), whichever is larger (docs/interchange.md).
#: fuzzylite 5.0's invkine1/invkine2 (Takagi-Sugeno, Bell terms, parameters written with 3
#: decimals): its .fld lists inputs with 8 decimals (-6.28657404 where the file's range says
#: -6.287): the table came from the unrounded MATLAB parameters. Most rows agree to ~2e-3;
#: where every Bell term is small the weighted average is ill-conditioned and moving the
#: parameters within their rounding (+-5e-4) moves the output by as much as the difference
#: (up to 0.19). fuzzylite 6.0's table of the same file was computed from the rounded
#: parameters and reproduces to 7.4e-4 with no such allowance.
ROUNDED_PARAMETERS = {"fuzzylite-5.0/invkine1": 5e-4, "fuzzylite-5.0/invkine2": 5e-4}


def _rounding_bound(rb, x: np.ndarray, half_unit: float) -> np.ndarray:
    """Per row and output: sum over the file's numbers p (term parameters, Sugeno
    coefficients) of |y(p + h) - y(p - h)| / 2 with h = ``half_unit``: the first-order worst
    case of every number being off by up to its rounding."""
    import dataclasses

    def outputs_with(rb2):
        return evaluate_with_defaults(rb2, x)[0]

    total = np.zeros((len(x), len(rb.outputs)))
    for vi, v in enumerate(rb.inputs):
        for ti, t in enumerate(v.terms):
            for name in t.params:
                ys = []
                for sign in (1.0, -1.0):
                    params = dict(t.params, **{name: t.params[name] + sign * half_unit})
                    terms = list(v.terms)
                    terms[ti] = dataclasses.replace(t, params=params)
                    inputs = list(rb.inputs)
                    inputs[vi] = dataclasses.replace(v, terms=tuple(terms))
                    ys.append(outputs_with(rb.replace(inputs=tuple(inputs))))
                total += np.abs(ys[0] - ys[1]) / 2.0
    for oi, v in enumerate(rb.outputs):
        for ti, t in enumerate(v.terms):
            for ci in range(len(t.coefficients or ())):
                ys = []
                for sign in (1.0, -1.0):
                    coef = list(t.coefficients)
                    coef[ci] += sign * half_unit
                    terms = list(v.terms)
                    terms[ti] = dataclasses.replace(t, coefficients=tuple(coef))
                    outputs = list(rb.outputs)
                    outputs[oi] = dataclasses.replace(v, terms=tuple(terms))
                    ys.append(outputs_with(rb.replace(outputs=tuple(outputs))))
                total += np.abs(ys[0] - ys[1]) / 2.0
    return total


FLD_CASES = _fld_cases()


def test_most_tables_are_checked():
    assert len(FLD_CASES) >= 180


@pytest.mark.parametrize(("group", "path"), FLD_CASES)
def test_imported_file_reproduces_its_fld(group, path):
    rb = IMPORTED[str(path)]
    fld = path.with_suffix(".fld")
    if needs_state(rb):  # outputs that hold their previous value: every row, in order
        header, table = fld_table(fld)
    else:
        header, table = fld_table(fld, every=1 if CORPUS in path.parents else 8)
        table = table[np.unique(np.linspace(0, len(table) - 1, ROWS).round().astype(int))]
    k = len(rb.inputs)
    assert len(header) == k + len(rb.outputs)
    x, ref = table[:, :k], table[:, k:]
    got, empty, _how = evaluate_with_defaults(rb, x)
    resolution = fld_resolution(fld)
    half_unit = ROUNDED_PARAMETERS.get(f"{group}/{path.stem}")
    rounding = _rounding_bound(rb, x, half_unit) if half_unit else np.zeros_like(got)
    for j, var in enumerate(rb.outputs):
        nan = np.isnan(ref[:, j])
        # nan in the table: no rule fired (and nothing held), or a formula that is nan there
        # (fuzzylite's approximation: sin(x)/x at x = 0)
        assert ((empty[:, j] | np.isnan(got[:, j])) == nan).all(), (
            f"{var.name}: rows where no rule fires differ"
        )
        tol = (var.range[1] - var.range[0]) / resolution
        # equal infinities agree (pyfuzzylite 8's Tsukamoto sigmoid at degree 1 is inf)
        err = np.where(got[:, j] == ref[:, j], 0.0, np.abs(got[:, j] - ref[:, j]))[~nan]
        allowed = np.maximum(tol, rounding[~nan, j])
        worst = int(np.argmax(err - allowed)) if err.size else 0
        assert (err <= allowed).all(), f"{var.name}: {err[worst]} > {allowed[worst]}"


JFL = CORPUS / "jfuzzylogic" / "tests"


def test_jfuzzylogic_tipper_reproduces_its_reference_output():
    """tests/tipper.fcl (TRIAN/TRAPE terms, jFuzzyLogic's `/* */` comments) against
    jFuzzyLogic's own tests/tipper.txt (TestCaseTipper: assertEquals to 0.001)."""
    rb = load_any(JFL / "tipper.fcl")
    ref = np.loadtxt(JFL / "tipper.txt", ndmin=2)
    assert rb.outputs[0].default == 0  # DEFAULT := 0, what jFuzzyLogic returns when none fires
    got = FastEngine(rb).evaluate_array(ref[:, :2])
    span = rb.outputs[0].range[1] - rb.outputs[0].range[0]
    assert np.abs(got[:, 0] - ref[:, 2]).max() <= span / 1000  # one jFuzzyLogic sample step


def test_jfuzzylogic_junit_tipper_reproduces_its_rounded_table():
    """junit_tipper.fcl against junit_tipper.txt (values x 100, rounded: TestCaseTipper)."""
    rb = load_any(JFL / "junit_tipper.fcl")
    ref = np.loadtxt(JFL / "junit_tipper.txt", skiprows=1, ndmin=2) / 100.0
    got = FastEngine(rb).evaluate_array(ref[:, :2])
    span = rb.outputs[0].range[1] - rb.outputs[0].range[0]
    assert np.abs(got[:, 0] - ref[:, 2]).max() <= 0.005 + span / 1000
