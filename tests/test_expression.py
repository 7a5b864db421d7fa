"""fuzzytune.rulebase.expression (fuzzylite Function formulas), against pyfuzzylite 8's own
Function term (GPL: test oracle only) on random formulas, and by hand; and ``function``
terms (a formula of x) in rule files, the engine and fuzzylite's FLL."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import fuzzylite as fl
import numpy as np
import pytest
from _fuzzylite import fuzzylite_evaluate

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError, SpecError
from fuzzytune.formats.fll import dumps_fll, fll_to_toml, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase
from fuzzytune.rulebase.expression import (
    FUNCTIONS,
    MAX_DEPTH,
    MAX_LENGTH,
    ExpressionError,
    parse_formula,
)
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable
from fuzzytune.rulebase.validate import check, errors

UNARY_FUNCS = [n for n, (a, _) in FUNCTIONS.items() if a == 1]
BINARY_FUNCS = [n for n, (a, _) in FUNCTIONS.items() if a == 2]
OPS = ["+", "-", "*", "/", "%", "^", "**", "and", "or"]


def _random_formula(rng: np.random.Generator, depth: int = 0) -> str:
    roll = rng.uniform()
    if depth > 3 or roll < 0.25:
        return str(rng.choice(["x", "y", "2", "0.5", "3.25", "x", "y"]))
    if roll < 0.45:
        op = OPS[int(rng.integers(len(OPS)))]
        text = f"{_random_formula(rng, depth + 1)} {op} {_random_formula(rng, depth + 1)}"
        return f"({text}) * 1" if op in ("and", "or") else text
    if roll < 0.6:
        f = UNARY_FUNCS[int(rng.integers(len(UNARY_FUNCS)))]
        return f"{f}({_random_formula(rng, depth + 1)})"
    if roll < 0.75:
        f = BINARY_FUNCS[int(rng.integers(len(BINARY_FUNCS)))]
        text = f"{f}({_random_formula(rng, depth + 1)}, {_random_formula(rng, depth + 1)})"
        return f"{text} * 1" if f in ("gt", "ge", "eq", "neq", "le", "lt") else text
    if roll < 0.85:
        op = rng.choice([".-", "~", "!"])
        text = f"{op}{_random_formula(rng, depth + 1)}"
        return f"({text}) * 1" if op == "!" else text
    return f"({_random_formula(rng, depth + 1)})"


def _fuzzylite(formula: str, x: float, y: float) -> float:
    term = fl.Function("f", formula, variables={"y": y})
    term.load()
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return float(np.asarray(term.membership(x), dtype=float))


def test_random_formulas_equal_pyfuzzylite():
    """200 random formulas of fuzzylite's operators and functions, each at 3 points:
    the same value (nan where fuzzylite gives nan), to 1e-12 relative. Logical results are
    multiplied by 1 before they feed a function: pyfuzzylite passes numpy booleans on, and
    numpy computes ``sin(True)`` in float16 (fuzzytune: 1.0, float64)."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(200):
        formula = _random_formula(rng)
        tree = parse_formula(formula)
        for x, y in rng.uniform(-3, 3, (3, 2)):
            try:
                want = _fuzzylite(formula, x, y)
            except SyntaxError:  # fuzzylite's shunting-yard refuses e.g. '~' after '^'
                break
            except (OverflowError, ValueError, TypeError):  # fuzzylite's min/max on nan...
                continue
            got = float(tree.evaluate({"x": x, "y": y}))
            if np.isnan(want):
                assert np.isnan(got), formula
            else:
                assert got == pytest.approx(want, rel=1e-12, abs=1e-300), formula
            checked += 1
    assert checked > 500


@pytest.mark.parametrize(
    ("formula", "value"),
    [
        ("2^3^2", 512.0),  # right-associative
        ("10 - 2 - 3", 5.0),  # left-associative
        ("2 * 3 + 4 * 5", 26.0),
        ("-2^2", -4.0),  # unary minus below the power
        ("~2^2", 4.0),  # fuzzylite's ~ binds tighter than ^
        ("2^-1", 0.5),
        ("-7 % 3", 2.0),  # numpy's remainder: sign of the divisor
        ("fmod(-7, 3)", -1.0),  # C's fmod: sign of the dividend
        ("1 + 2 and 0 or 3", 1.0),  # and/or below arithmetic, and above or
        ("round(2.5) + round(3.5)", 6.0),  # half to even
        ("pi - pi()", 0.0),
        ("lt(x, 1) * 2 + eq(x, 1)", 1.0),
        ("1 / 0", np.inf),
    ],
)
def test_precedence_and_functions_by_hand(formula, value):
    assert float(parse_formula(formula).evaluate({"x": 1.0})) == value


def test_variables_and_arrays():
    f = parse_formula("sin(inputX) / inputX + 0 * x")
    assert f.variables == {"inputX", "x"}
    got = f.evaluate({"inputX": np.array([1.0, 2.0]), "x": 0.0})
    assert got.tolist() == [np.sin(1.0), np.sin(2.0) / 2]
    with pytest.raises(KeyError, match="inputX"):
        f.evaluate({"x": 1.0})


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "column 1: expected a formula, got nothing"),
        ("x +", "column 4: expected a number, a name or '(', got the end of the formula"),
        ("x $ 2", "column 3: unexpected character '$'"),
        ("foo(x)", "column 1: unknown function 'foo'"),
        ("min(x)", "column 1: min takes 2 arguments, got 1"),
        ("sin x", "column 1: function 'sin' needs '('"),
        ("(x", "expected ')' to close the '(' at column 1"),
        ("x)", "column 2: expected an operator or the end of the formula, got ')'"),
        ("__import__('os')", "column 12: unexpected character"),
        ("__import__(os)", "column 1: unknown function '__import__'"),
        ("x.real", "column 2: unexpected character '.'"),
        ("(" * (MAX_DEPTH + 1) + "x" + ")" * (MAX_DEPTH + 1), f"deeper than {MAX_DEPTH} levels"),
        ("-" * (MAX_DEPTH + 1) + "x", f"deeper than {MAX_DEPTH} levels"),
        ("x+" * MAX_LENGTH + "x", f"longer than {MAX_LENGTH} characters"),
    ],
)
def test_bad_formulas_are_one_line_errors(text, message):
    with pytest.raises(ExpressionError) as info:
        parse_formula(text)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_long_flat_chains_do_not_recurse():
    """A 450-term sum is one flat node: evaluation depth does not grow with its length."""
    f = parse_formula("+".join(["x"] * 450))
    assert float(f.evaluate({"x": 2.0})) == 900.0


# ---------------------------------------------------------------------------------------------
# function terms (kind "function": a formula of x), in rule files and fuzzylite's FLL
# ---------------------------------------------------------------------------------------------

EXAMPLES = Path(fl.__file__).parent / "examples"


def test_fuzzylite_function_example_reproduces_its_whole_fld():
    """terms/function.fll (two Function output terms) through the written rule file, on every
    row of pyfuzzylite's table, to its sampling step (span / 100)."""
    path = EXAMPLES / "terms" / "function.fll"
    text = fll_to_toml(path)
    rb = loads_rulebase(text, source="<imported>")
    assert [t.kind for t in rb.outputs[0].terms] == ["function", "function"]
    assert 'formula = "lt(x, 0.333)' in text and loads_fll(dumps_fll(rb)) == rb
    assert "fuzzytune clips memberships to [0, 1], fuzzylite uses them as they are" in text
    table = np.loadtxt(path.with_suffix(".fld"), skiprows=1)
    out = (dataclasses.replace(rb.outputs[0], default=0.0),)
    got, ex = FastEngine(rb.replace(outputs=out)).evaluate(table[:, :1], explain=True)
    fired = ~np.isnan(table[:, 1])
    assert (ex.defaulted["steer"] == ~fired).all()
    assert np.abs(got["steer"] - table[:, 1])[fired].max() <= 1.0 / 100


def test_function_input_terms_equal_pyfuzzylite():
    """A rule base with formula terms on an input and an output, exported to FLL and run by
    pyfuzzylite: the same outputs to its sampling step."""
    u = Variable("u", (0.0, 2.0), terms=(
        Term("lo", "function", {}, formula="1 - x^2 / 4"),
        Term("hi", "function", {}, formula="exp(-(x - 2)^2 / 0.5)"),
    ))  # fmt: skip
    y = Variable("y", (0.0, 1.0), terms=(
        Term("s", "tri", {"a": 0.0, "b": 0.0, "c": 1.0}),
        Term("b", "function", {}, formula="sqrt(x)"),
    ))  # fmt: skip
    rules = (Rule(Is("u", "lo"), (("y", "s"),)), Rule(Is("u", "hi"), (("y", "b"),)))
    rb = RuleBase("formulas", (u,), (y,), rules, Methods(resolution=2001))
    assert not errors(check(rb, coverage=False))
    assert loads_rulebase(dumps_rulebase(rb)) == rb
    pts = np.linspace(0.0, 2.0, 41)[:, None]
    ours = FastEngine(rb).evaluate_array(pts)[:, 0]
    engine = fl.FllImporter().from_string(dumps_fll(rb))
    engine.output_variable("y").defuzzifier.resolution = 20_000
    theirs = fuzzylite_evaluate(rb, engine, pts)[:, 0]
    fired = ~np.isnan(theirs)
    assert fired.sum() > 30 and np.abs(ours - theirs)[fired].max() <= 1.0 / 2000
    with pytest.raises(FuzzytuneError, match="fuzzylite reserves x"):
        dumps_fll(rb.replace(inputs=(dataclasses.replace(u, name="x"),), rules=(
            Rule(Is("x", "lo"), (("y", "s"),)), Rule(Is("x", "hi"), (("y", "b"),)))))  # fmt: skip


@pytest.mark.parametrize(
    ("formula", "message"),
    [
        ("1 - ", "outputs.y.terms.b.formula: formula '1 - ': column 5: expected a number"),
        ("inputX / 2", "reads 'inputX': a membership function's formula may only read x"),
        ("0 / x", "formula '0 / x' is not a number at x = 0 (of 1001 points over the range"),
    ],
)
def test_bad_function_terms_in_rule_files_are_one_line(formula, message):
    text = f"""
name = "bad"
[inputs.x]
range = [0, 1]
terms.lo = {{ kind = "tri", a = 0, b = 0, c = 1 }}
[outputs.y]
range = [0, 1]
terms.s = {{ kind = "tri", a = 0, b = 0, c = 1 }}
terms.b = {{ kind = "function", formula = "{formula}" }}
[rules]
list = ["if x is lo then y is s", "if x is not lo then y is b"]
"""
    with pytest.raises(SpecError) as info:
        loads_rulebase(text, source="bad.toml")
    assert message in str(info.value) and "\n" not in str(info.value)


def test_fll_function_terms_that_are_not_membership_functions_are_refused(tmp_path):
    path = EXAMPLES / "takagi_sugeno" / "approximation.fll"
    text = path.read_text().replace("lock-previous: true", "lock-previous: false")
    # issue 20: a Function as a Takagi-Sugeno output value is a formula term
    kinds = {t.kind for v in loads_fll(text, source="approximation.fll").outputs for t in v.terms}
    assert kinds == {"constant", "formula"}
    bad = (
        (EXAMPLES / "terms" / "function.fll").read_text().replace("lt(x, 0.333)", "lt(obstacle, 1)")
    )
    with pytest.raises(FuzzytuneError) as info:
        loads_fll(bad, source="function.fll")
    assert "function.fll:19: term 'left': Function: formula" in str(info.value)
    assert "may only read x" in str(info.value)


@pytest.mark.parametrize(
    "formula", ["-(x - 2)^2", "2 * -x + 1e-3", "+x - -x", "~x ^ 2", "exp(-x / 0.5)", "x - 1 - 2"]
)
def test_fuzzylite_text_reads_the_same_in_pyfuzzylite(formula):
    """fuzzylite has no plain unary minus (it writes .-) and splits 1e-3 at the '-': the FLL
    writer rewrites such formulas, fully parenthesised, with the same values."""
    f = parse_formula(formula)
    text = f.fuzzylite_text()
    assert parse_formula(text).evaluate({"x": 0.7}) == f.evaluate({"x": 0.7})
    assert _fuzzylite(text, 0.7, 0.0) == pytest.approx(float(f.evaluate({"x": 0.7})), rel=1e-15)


def test_fis_function_terms_read_as_in_fll(tmp_path):
    """fuzzylite's .fis spelling ``'function',[FORMULA]``: the same term as its .fll; as a
    Takagi-Sugeno output (fuzzylite's approximation.fis) a formula term."""
    from fuzzytune.formats.fis import load_fis

    path = tmp_path / "f.fis"
    path.write_text(
        "[System]\nName='f'\nType='mamdani'\nNumInputs=1\nNumOutputs=1\nNumRules=1\n"
        "AndMethod='min'\nOrMethod='max'\nImpMethod='min'\nAggMethod='max'\n"
        "DefuzzMethod='centroid'\n\n[Input1]\nName='u'\nRange=[0 1]\nNumMFs=1\n"
        "MF1='lo':'function',[1 - u * 0 - x]\n\n[Output1]\nName='y'\nRange=[0 1]\nNumMFs=1\n"
        "MF1='a':'function',[x ^ 2]\n\n[Rules]\n1, 1 (1) : 1\n"
    )
    with pytest.raises(FuzzytuneError) as info:
        load_fis(path)
    assert "f.fis:17: MF 'lo': function: formula '1 - u * 0 - x' reads 'u'" in str(info.value)
    path.write_text(path.read_text().replace("1 - u * 0 - x", "1 - x"))
    rb = load_fis(path)
    assert [t.formula for v in rb.inputs + rb.outputs for t in v.terms] == ["1 - x", "x ^ 2"]
    approximation = Path(__file__).parent / "data/corpus/fuzzylite-6.0/takagi-sugeno"
    sugeno = load_fis(approximation / "approximation.fis")  # issue 20: formula terms
    assert sugeno.outputs[2].terms[0].formula == "fabs(outputFx-trueFx)"
