"""fuzzylite FLL in and out, proved against pyfuzzylite 8.0.6 (GPL: test oracle only).

Tolerance against fuzzylite: its integral defuzzifiers integrate on ``R`` midpoints
(``R = 1000`` unless the file says otherwise), which places any abscissa to within one
division ``span / R``; our engine is exact for tri/trap outputs and samples ``R + 1`` points
otherwise (same step). So agreement is asserted to ``span / R`` (measured: below 0.004 of
that on fuzzylite's examples, see ``test_fuzzylite_examples``).
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import fuzzylite as fl
import numpy as np
import pytest
from _fuzzylite import fuzzylite_evaluate, fuzzylite_split_maxima
from _interchange import (
    BUNDLED,
    DATA,
    assert_same_outputs,
    bundled,
    evaluate_with_defaults,
    fuzzylite_examples,
    points,
    valid_random,
)
from _systems import maxima_unambiguous

from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.stateful import needs_state
from fuzzytune.errors import FuzzytuneError, SpecError
from fuzzytune.formats.fll import dumps_fll, fll_to_toml, load_fll, loads_fll
from fuzzytune.formats.toml import loads_rulebase
from fuzzytune.rulebase.model import And, Is, Not, Rule

EXAMPLES = fuzzylite_examples()
#: every example fuzzytune refuses, and why (the reason is in the one-line message)
REFUSED = {
    "takagi_sugeno/matlab/juggler.fll": "pyfuzzylite 8 rules the last",
}
ALL_EXAMPLES = sorted(p.relative_to(EXAMPLES).as_posix() for p in EXAMPLES.rglob("*.fll"))
FL_RESOLUTION = 1000
ORACLE_RESOLUTION = 10 * FL_RESOLUTION


def _fld(path: Path, every: int = 4) -> tuple[list[str], np.ndarray]:
    """The reference table, every ``every``-th row (deterministic subsample: fast)."""
    with path.open() as fh:
        header = fh.readline().split()
    return header, np.loadtxt(path, skiprows=1)[::every]


@pytest.mark.parametrize("example", ALL_EXAMPLES)
def test_fuzzylite_examples(example):
    """Every Mamdani example we can express reproduces its .fld through the written TOML;
    every other one is refused with one line naming the file, the line and the construct."""
    path = EXAMPLES / example
    if example in REFUSED:
        with pytest.raises(SpecError) as info:
            load_fll(path)
        message = str(info.value)
        assert "\n" not in message and REFUSED[example] in message, message
        assert message.startswith(f"{path}:") and message.split(":")[1].isdigit()
        return
    rb = loads_rulebase(fll_to_toml(path), source="<imported>")
    # outputs that hold their previous value: every row, in order (rows are time steps)
    header, table = _fld(path.with_suffix(".fld"), every=1 if needs_state(rb) else 4)
    k = len(rb.inputs)
    assert header == [*rb.input_names, *rb.output_names]
    x, ref = table[:, :k], table[:, k:]
    # rows where fuzzylite says nan (no rule fired) must be the rows where no rule fires for
    # us; Sugeno/pwl rule bases go through pyfuzzylite built from OUR rule base until the
    # engine evaluates them (tests/_interchange.py: evaluate_with_defaults says which)
    got, empty, _how = evaluate_with_defaults(rb, x)
    for j, var in enumerate(rb.outputs):
        nan = np.isnan(ref[:, j])
        # nan: no rule fired (nothing held), or a formula that is nan there (sin(x)/x at 0)
        assert ((empty[:, j] | np.isnan(got[:, j])) == nan).all(), "no-rule-fired rows differ"
        tol = (var.range[1] - var.range[0]) / FL_RESOLUTION
        # equal infinities agree (pyfuzzylite's Tsukamoto sigmoid at degree 1 is inf)
        err = np.where(got[:, j] == ref[:, j], 0.0, np.abs(got[:, j] - ref[:, j]))[~nan]
        assert err.max(initial=0.0) <= tol, f"{var.name}: {err.max()} > {tol}"


def _oracle(rb, text, x):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fuzzylite's triangles divide by zero on vertical edges
        engine = fl.FllImporter().from_string(text)
        for var in engine.output_variables:
            if not hasattr(var.defuzzifier, "resolution"):
                continue  # WeightedAverage/WeightedSum (Takagi-Sugeno): nothing sampled
            # fuzzylite read the resolution we wrote; then it integrates 10x finer, so that its
            # own midpoint error (large on narrow output terms) stays below our tolerance
            assert var.defuzzifier.resolution == rb.methods_for(var.name).resolution - 1
            var.defuzzifier.resolution = ORACLE_RESOLUTION
        return fuzzylite_evaluate(rb, engine, x), fuzzylite_split_maxima(rb, engine)


def _assert_like_fuzzylite(rb, text, seed, outside=0.1):
    """pyfuzzylite, reading ``text``, agrees with our engine on ``rb`` to one division of our
    sampling step ``span / (resolution - 1)`` (we are exact for tri/trap outputs)."""
    x = points(rb, 120, seed, outside=outside)  # outside the range: lock-range clipping
    oracle, split = _oracle(rb, text, x)
    ours = FastEngine(rb).evaluate_array(x)
    span = np.array([v.range[1] - v.range[0] for v in rb.outputs])
    tol = span / (rb.methods.resolution - 1)
    keep = np.ones(len(x), dtype=bool)
    if rb.methods.defuzzification in ("mom", "som", "lom"):
        # a sampled oracle finds a maximum only to within (slope x step): compare the rows
        # whose maxima are unambiguous (tests/_systems.py)
        keep = maxima_unambiguous(rb, x, atol=float(tol.min()), rtol=1e-6)
        # rows where fuzzylite's exact `y == max` may split the maximal set by round-off; a
        # gauss2 output's flat top (exactly 1, next to samples within 1e-9 of 1) is flagged
        # although fuzzylite is right there, so this filter applies only where it leaves rows
        if (keep & ~split).mean() >= 0.4:
            keep &= ~split
        assert keep.mean() >= 0.4, f"only {keep.sum()} of {len(x)} rows unambiguous"
    err = np.abs(ours - oracle)[keep]
    assert not np.isnan(err).any()
    assert (err <= tol).all(), f"max error {err.max(axis=0)} > {tol}"


@pytest.mark.parametrize("path", BUNDLED, ids=[p.name for p in BUNDLED])
def test_bundled_rule_files_through_fuzzylite(path):
    """TOML -> FLL -> pyfuzzylite agrees with our engine; FLL -> TOML gives the same numbers."""
    rb = bundled(path)
    if rb.methods.out_of_range == "error":
        with pytest.raises(SpecError, match="out_of_range = 'error' cannot be written as FLL"):
            dumps_fll(rb)
        rb = rb.with_methods(out_of_range="clip")
    text = dumps_fll(rb)
    _assert_like_fuzzylite(rb, text, seed=len(path.name))
    back = loads_fll(text)
    assert back.inputs == rb.inputs and back.outputs == rb.outputs
    assert back.methods == rb.methods
    assert_same_outputs(rb, back, points(rb, 200, 1))


CASES = [
    (seed, agg, defuzz)
    for seed, (agg, defuzz) in enumerate(
        [(a, d) for a in ("max", "sum", "probor") for d in ("centroid", "bisector", "mom")]
        + [("max", "som"), ("sum", "lom")]
    )
]


@pytest.mark.parametrize(("seed", "aggregation", "defuzz"), CASES)
def test_random_rule_bases_through_fuzzylite(seed, aggregation, defuzz):
    """Random rule bases (every MF kind, and/or/not, weights, several outputs) written as FLL
    mean the same to pyfuzzylite, and read back bit-identical numbers."""
    rb = valid_random(seed, aggregation=aggregation, defuzzification=defuzz, resolution=1001)
    text = dumps_fll(rb)
    _assert_like_fuzzylite(rb, text, seed)
    back = loads_fll(text)
    assert back.inputs == rb.inputs and back.outputs == rb.outputs and back.methods == rb.methods
    assert_same_outputs(rb, back, points(rb, 200, seed))


def test_numbers_round_trip_exactly():
    """fuzzylite's own exporter writes 3 decimals; ours writes repr (bit-identical)."""
    rb = valid_random(3, aggregation="max", defuzzification="centroid")
    params = [p for v in rb.inputs + rb.outputs for t in v.terms for p in t.params.values()]
    assert any(round(p, 3) != p for p in params)  # the case is not trivially exact
    back = loads_fll(dumps_fll(rb))
    again = [p for v in back.inputs + back.outputs for t in v.terms for p in t.params.values()]
    assert again == params


CORPUS = sorted(DATA.glob("*.fll"))


@pytest.mark.parametrize("path", CORPUS, ids=[p.name for p in CORPUS])
def test_hand_written_corpus_reads_like_fuzzylite(path):
    """Hand-written FLL (comments, odd spacing, CRLF) means to us what it means to fuzzylite."""
    rb = load_fll(path)
    text = path.read_bytes().decode("utf-8")
    # lock-range: false inputs are not clipped by fuzzylite (clipped by us): inside only
    _assert_like_fuzzylite(rb, text, seed=7, outside=0.0)


def test_corpus_has_windows_line_ends():
    assert any(b"\r\n" in p.read_bytes() for p in CORPUS)


def test_imported_toml_says_where_it_came_from():
    path = DATA / "obstacle-ramps.fll"
    text = fll_to_toml(path)
    assert text.startswith(f"# Imported from fuzzylite FLL file {path.name} by fuzzytune")
    assert str(path.parent) not in text  # no machine paths in the header
    assert "Ramp" in text and "lock-range: false" in text  # the notes on applied mappings
    assert loads_rulebase(text) == load_fll(path)


# ---------------------------------------------------------------------------------------------
# refusals: one line, file:line, the construct
# ---------------------------------------------------------------------------------------------

HEAD = """Engine: t
InputVariable: x
  range: 0 1
  term: lo Triangle 0 0 1
  term: hi Triangle 0 1 1
OutputVariable: y
  range: 0 1
  aggregation: Maximum
  defuzzifier: Centroid
  default: nan
  term: a Triangle 0 0 1
  term: b Triangle 0 1 1
RuleBlock:
  conjunction: Minimum
  disjunction: Maximum
  implication: Minimum
  activation: General
"""
RULE = "  rule: if x is lo then y is a\n"
BAD = [
    (HEAD + "  rule: if x is lo then y is very\n", 18, "expected a term of 'y'"),
    (HEAD + "  rule: if x is lo then y is not a\n", 18, "negated consequent"),
    (HEAD + "  rule: if x is mid then y is a\n", 18, "'mid' is not a term of 'x'"),
    (HEAD + "  rule: if y is a then y is a\n", 18, "'y' is an output; expected an input"),
    (HEAD + "  rule: if x is lo then y is a with heavy\n", 18, "rule weight: expected a number"),
    (HEAD + "  rule: if x is lo and (x is hi then y is a\n", 18, "expected ')'"),
    (HEAD.replace("Maximum\n  defuzz", "Minimum\n  defuzz"), 8, "identically 0"),
    (HEAD.replace("Maximum\n  defuzz", "HamacherProduct\n  defuzz"), 8, "'HamacherProduct'"),
    (HEAD.replace("Centroid", "WeightedAverage"), 9, "or monotonic membership functions"),
    (HEAD.replace("Centroid", "Centroid fine"), 9, "expected 'Centroid [RESOLUTION]'"),
    (HEAD.replace("term: a Triangle 0 0 1", "term: a Triangle 0 0 1 0.5"), 11, "height 0.5"),
    (HEAD.replace("term: a Triangle 0 0 1", "term: a Constant 0.5"), 6, "mixes term types"),
    (HEAD.replace("term: lo Triangle 0 0 1", "term: lo Cosinus 0 1"), 4, "unknown term class"),
    (HEAD.replace("term: lo Triangle 0 0 1", "term: lo Blob 0 1"), 4, "unknown term class"),
    (HEAD.replace("term: lo Triangle 0 0 1", "term: lo Triangle 0 1"), 4, "takes 3 parameters"),
    (
        HEAD.replace("term: lo Triangle 0 0 1", "term: lo Triangle 1 0 1") + RULE,
        4,
        "tri needs a <=",
    ),
    (HEAD.replace("range: 0 1\n  term: lo", "range: 0 one\n  term: lo"), 3, "expected a number"),
    (HEAD.replace("  range: 0 1\n  term: lo", "  term: lo"), 2, "no 'range: LOW HIGH'"),
    (HEAD.replace("default: nan", "default: nan\n  lock-previous: maybe"), 11, "true or false"),
    (HEAD.replace("default: nan", "default: 2") + RULE, 10, "default 2 is outside the output"),
    (HEAD.replace("activation: General", "activation: Highest 2"), 17, "fires every rule"),
    (HEAD.replace("conjunction: Minimum", "conjunction: Einstein"), 14, "'Einstein' is not"),
    (
        HEAD.replace("  conjunction: Minimum\n", "  conjunction: none\n")
        + "  rule: if x is lo and x is hi then y is a\n",
        18,
        "conjunction is none",
    ),  # fmt: skip
    (HEAD.replace("  range: 0 1\n  term: lo", "  ranges: 0 1\n  term: lo"), 3, "unknown key"),
    (
        HEAD.replace("  enabled", "").replace(
            "range: 0 1\n  term: lo", "enabled: false\n  term: lo"
        ),
        3,
        "disabled",
    ),  # fmt: skip
    ("InputVariable x\n", 1, "expected 'key: value'"),
    ("  range: 0 1\n", 1, "expected 'Engine:'"),
]


@pytest.mark.parametrize(("text", "line", "expected"), BAD, ids=[b[2] for b in BAD])
@pytest.mark.parametrize("newline", ["\n", "\r\n"], ids=["lf", "crlf"])
def test_broken_fll_is_one_line(tmp_path, text, line, expected, newline):
    path = tmp_path / "broken.fll"
    path.write_bytes(text.replace("\n", newline).encode())
    with pytest.raises(FuzzytuneError) as info:
        load_fll(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(f"{path}:{line}: "), message
    assert expected in message, message


def _tiny():
    return loads_fll(HEAD + "  rule: if x is lo then y is a\n  rule: if x is hi then y is b\n")


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"aggregation": "min"}, "outputs.y: aggregation 'min' cannot be written as FLL"),
        ({"out_of_range": "error"}, "methods.out_of_range = 'error' cannot be written as FLL"),
    ],
)
def test_export_refuses_what_fll_cannot_say(change, expected):
    with pytest.raises(SpecError, match=expected):
        dumps_fll(_tiny().with_methods(**change))


def test_export_refuses_hedge_names_and_non_dual_negation():
    rb = _tiny()
    x = rb.inputs[0]
    very = dataclasses.replace(x.terms[0], name="very")
    bad_name = rb.replace(
        inputs=(dataclasses.replace(x, terms=(very, x.terms[1])),),
        rules=(Rule(Is("x", "very"), (("y", "a"),)),),
    )
    with pytest.raises(SpecError, match="reads it as a hedge"):
        dumps_fll(bad_name)
    nested = Rule(Not(And((Is("x", "lo"), Is("x", "hi")))), (("y", "a"),))
    dual = rb.replace(rules=(nested, *rb.rules))
    assert_same_outputs(dual, loads_fll(dumps_fll(dual)), points(dual, 100, 0))
    with pytest.raises(SpecError, match="De Morgan"):
        dumps_fll(dual.with_methods(or_="probor"))


def test_random_cases_cover_every_mf_kind():
    from fuzzytune.rulebase.mf_kinds import MF_KINDS

    kinds = {
        t.kind
        for seed, agg, defuzz in CASES
        for v in (lambda rb: rb.inputs + rb.outputs)(
            valid_random(seed, aggregation=agg, defuzzification=defuzz)
        )
        for t in v.terms
    }
    fuzzylite_only = {"concave", "cosine", "spike", "semiellipse", "binary", "arc"}  # own tests
    formulas = {"function"}  # own tests: test_expression.py (random rule bases take no formula)
    assert (
        kinds
        == {k for k, v in MF_KINDS.items() if v.role == "mf"} - {"pwl"} - fuzzylite_only - formulas
    )


def test_fuzzylite5_syntax_reads_as_its_successor():
    """fuzzylite 5's 'activation: Minimum' (the implication) and 'accumulation' (the
    aggregation) read as fuzzylite 6+'s implication and aggregation, with a note."""
    old = DATA / "fuzzylite5" / "tipper.fll"
    assert load_fll(old) == load_fll(EXAMPLES / "mamdani" / "matlab" / "tipper.fll")
    assert "fuzzylite 5 'activation: Minimum' read as implication" in fll_to_toml(old)
