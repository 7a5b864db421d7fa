"""fuzzytune.rulebase.expression (fuzzylite Function formulas), against pyfuzzylite 8's own
Function term (GPL: test oracle only) on random formulas, and by hand."""

from __future__ import annotations

import warnings

import fuzzylite as fl
import numpy as np
import pytest

from fuzzytune.rulebase.expression import (
    FUNCTIONS,
    MAX_DEPTH,
    MAX_LENGTH,
    ExpressionError,
    parse_formula,
)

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
    """300 random formulas of fuzzylite's operators and functions, each at 3 points:
    the same value (nan where fuzzylite gives nan), to 1e-12 relative. Logical results are
    multiplied by 1 before they feed a function: pyfuzzylite passes numpy booleans on, and
    numpy computes ``sin(True)`` in float16 (fuzzytune: 1.0, float64)."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(300):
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
    assert checked > 800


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
