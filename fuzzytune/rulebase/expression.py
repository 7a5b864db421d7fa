"""Arithmetic formulas (fuzzylite's ``Function`` terms): a safe parser and evaluator.

A hand-written tokenizer and recursive-descent parser build a small tree; nothing is ever
passed to ``eval``. The grammar reads every formula fuzzylite's ``FunctionFactory`` reads,
with fuzzylite's precedence (pyfuzzylite 8 ``fuzzylite/factory.py``), and also a plain
unary minus (which fuzzylite spells ``.-`` or ``~``)::

    formula  := or_expr
    or_expr  := and_expr ("or" and_expr)*            logical: 1 where either is non-zero
    and_expr := sum ("and" sum)*                     logical: 1 where both are non-zero
    sum      := product (("+" | "-") product)*
    product  := unary (("*" | "/" | "%") unary)*     % is numpy's remainder (sign of divisor)
    unary    := ("-" | "+" | ".-" | ".+") unary | power
    power    := prefix (("^" | "**") unary)?         right-associative: 2^3^2 = 2^9
    prefix   := ("!" | "~") prefix | unary-with-sign | primary   ! logical not, ~ negation
    primary  := NUMBER | NAME | NAME "(" [formula ("," formula)*] ")" | "(" formula ")"

Names are variables (``x``: the point a membership function is evaluated at; otherwise an
input of the rule base) or, followed by ``(``, one of :data:`FUNCTIONS` (``pi`` also bare).
Comparisons (``gt ge eq neq le lt``) and logical operators give 1.0 or 0.0. Division by
zero, ``sqrt`` of a negative number and the like give ``inf``/``nan`` as in numpy (never an
exception); callers decide whether a non-finite value is an error.

Limits: at most :data:`MAX_LENGTH` characters and :data:`MAX_DEPTH` levels of nesting
(parentheses, calls and unary operators), each checked before it can overflow anything;
errors are one line, ``column N: what was expected`` (:class:`ExpressionError`).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray

__all__ = [
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_LENGTH",
    "ExpressionError",
    "Formula",
    "parse_formula",
]

#: Longest formula read (characters).
MAX_LENGTH = 1000
#: Deepest nesting of parentheses, calls and unary operators.
MAX_DEPTH = 64


class ExpressionError(ValueError):
    """A formula that cannot be read: ``column N: message`` (one line)."""


def _cmp(fn: Callable[[Any, Any], Any]) -> Callable[[FloatArray, FloatArray], FloatArray]:
    return lambda a, b: np.asarray(fn(a, b), dtype=np.float64)


#: name -> (arity, function of numpy float arrays): fuzzylite's FunctionFactory functions
FUNCTIONS: dict[str, tuple[int, Callable[..., Any]]] = {
    "gt": (2, _cmp(np.greater)),
    "ge": (2, _cmp(np.greater_equal)),
    "eq": (2, _cmp(np.equal)),
    "neq": (2, _cmp(np.not_equal)),
    "le": (2, _cmp(np.less_equal)),
    "lt": (2, _cmp(np.less)),
    # b if b < a else a (std::min, Python's min: min(1, nan) = 1, min(nan, 1) = nan)
    "min": (2, lambda a, b: np.where(np.less(b, a), b, a)),
    "max": (2, lambda a, b: np.where(np.greater(b, a), b, a)),
    "acos": (1, np.arccos),
    "asin": (1, np.arcsin),
    "atan": (1, np.arctan),
    "ceil": (1, np.ceil),
    "cos": (1, np.cos),
    "cosh": (1, np.cosh),
    "exp": (1, np.exp),
    "abs": (1, np.fabs),
    "fabs": (1, np.fabs),
    "floor": (1, np.floor),
    "log": (1, np.log),
    "log10": (1, np.log10),
    "round": (1, np.round),  # numpy's: half to even, as fuzzylite's np.round
    "sin": (1, np.sin),
    "sinh": (1, np.sinh),
    "sqrt": (1, np.sqrt),
    "tan": (1, np.tan),
    "tanh": (1, np.tanh),
    "log1p": (1, np.log1p),
    "acosh": (1, np.arccosh),
    "asinh": (1, np.arcsinh),
    "atanh": (1, np.arctanh),
    "pow": (2, np.float_power),
    "atan2": (2, np.arctan2),
    "fmod": (2, np.fmod),
    "pi": (0, lambda: np.float64(np.pi)),
}

_BINARY: dict[str, Callable[[FloatArray, FloatArray], FloatArray]] = {
    "+": np.add,
    "-": np.subtract,
    "*": np.multiply,
    "/": np.true_divide,
    "%": np.remainder,
    "^": np.float_power,
    "**": np.float_power,
    "and": _cmp(lambda a, b: np.logical_and(a != 0, b != 0)),
    "or": _cmp(lambda a, b: np.logical_or(a != 0, b != 0)),
}
_UNARY: dict[str, Callable[[FloatArray], FloatArray]] = {
    "-": np.negative,
    ".-": np.negative,
    "~": np.negative,
    "+": np.positive,
    ".+": np.positive,
    "!": lambda a: np.asarray(a == 0, dtype=np.float64),
}

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<op>\*\*|\.-|\.\+|[-+*/%^()!,~]))"
)

# the tree: ("num", value) | ("var", name) | ("call", name, args) | ("un", op, a)
# | ("bin", op, a, b) (powers) | ("seq", ops, items) (a left-associative chain)


@dataclass(frozen=True)
class Formula:
    """A parsed formula: its ``text``, the ``variables`` it reads and its tree."""

    text: str
    variables: frozenset[str]
    tree: Any = field(repr=False, compare=False)

    def fuzzylite_text(self) -> str:
        """The formula as fuzzylite reads it with the same meaning: the text itself, unless
        it has a plain unary sign (fuzzylite: ``.-``/``.+``) or an exponent with a sign
        (fuzzylite splits ``1e-3`` at the ``-``); then written out, fully parenthesised."""
        if not _needs_rewrite(self.tree) and not re.search(r"\d[eE][+-]", self.text):
            return self.text
        return _write(self.tree)

    def evaluate(self, values: Mapping[str, object]) -> FloatArray:
        """The formula's value for ``values`` (name -> number or array; they broadcast).

        Raises ``KeyError`` naming a variable that ``values`` lacks.
        """
        missing = sorted(self.variables - set(values))
        if missing:
            raise KeyError(missing[0])
        arrays = {k: np.asarray(values[k], dtype=np.float64) for k in self.variables}
        with np.errstate(all="ignore"):
            return np.asarray(_evaluate(self.tree, arrays), dtype=np.float64)


def _needs_rewrite(node: Any) -> bool:
    tag = node[0]
    if tag in ("num", "var"):
        return False
    if tag == "un":
        return node[1] in ("-", "+") or _needs_rewrite(node[2])
    if tag == "bin":
        return _needs_rewrite(node[2]) or _needs_rewrite(node[3])
    return any(_needs_rewrite(a) for a in node[2])


def _write(node: Any) -> str:
    """Fuzzylite syntax, every operation parenthesised (no reader's precedence matters)."""
    tag = node[0]
    if tag == "num":
        return str(np.format_float_positional(node[1], trim="-"))
    if tag == "var":
        return str(node[1])
    if tag == "un":
        op = {"-": ".-", "+": ".+"}.get(node[1], node[1])
        return f"({op}{_write(node[2])})"
    if tag == "bin":
        return f"({_write(node[2])} {node[1]} {_write(node[3])})"
    if tag == "seq":
        parts = [_write(node[2][0])]
        for op, item in zip(node[1], node[2][1:]):
            parts = [f"({' '.join(parts)} {op} {_write(item)})"]
        return parts[0]
    return f"{node[1]}({', '.join(_write(a) for a in node[2])})"


def _evaluate(node: Any, values: Mapping[str, FloatArray]) -> Any:
    tag = node[0]
    if tag == "num":
        return np.float64(node[1])
    if tag == "var":
        return values[node[1]]
    if tag == "un":
        return _UNARY[node[1]](_evaluate(node[2], values))
    if tag == "bin":
        return _BINARY[node[1]](_evaluate(node[2], values), _evaluate(node[3], values))
    if tag == "seq":  # left to right: a op1 b op2 c = (a op1 b) op2 c
        acc = _evaluate(node[2][0], values)
        for op, item in zip(node[1], node[2][1:]):
            acc = _BINARY[op](acc, _evaluate(item, values))
        return acc
    _arity, fn = FUNCTIONS[node[1]]
    return fn(*(_evaluate(a, values) for a in node[2]))


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens: list[tuple[str, str, int]] = []  # (kind, text, column)
        pos = 0
        while pos < len(text):
            if text[pos:].strip() == "":
                break
            m = _TOKEN.match(text, pos)
            if m is None or m.end() == pos:
                col = pos + 1 + (len(text[pos:]) - len(text[pos:].lstrip()))
                raise ExpressionError(f"column {col}: unexpected character {text[col - 1]!r}")
            kind = m.lastgroup or "op"
            tok = m.group(kind)
            self.tokens.append((kind, tok, m.start(kind) + 1))
            pos = m.end()
        self.pos = 0
        self.depth = 0
        self.variables: set[str] = set()

    def peek(self) -> tuple[str, str, int]:
        if self.pos < len(self.tokens):
            return self.tokens[self.pos]
        return ("end", "", len(self.text) + 1)

    def fail(self, expected: str) -> None:
        kind, tok, col = self.peek()
        got = "the end of the formula" if kind == "end" else repr(tok)
        raise ExpressionError(f"column {col}: expected {expected}, got {got}")

    def take(self, text: str, expected: str) -> None:
        if self.peek()[1] != text or self.peek()[0] == "end":
            self.fail(expected)
        self.pos += 1

    def nest(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            col = self.peek()[2]
            raise ExpressionError(
                f"column {col}: nested deeper than {MAX_DEPTH} levels (parentheses, calls, "
                "unary operators); expected a flatter formula"
            )

    def chain(self, kind: str, ops: tuple[str, ...], item: Callable[[], Any]) -> Any:
        """``item (op item)*``, left-associative, as one flat node (no deep recursion)."""
        items = [item()]
        seen: list[str] = []
        while self.peek()[0] == kind and self.peek()[1] in ops:
            seen.append(self.peek()[1])
            self.pos += 1
            items.append(item())
        return items[0] if not seen else ("seq", tuple(seen), tuple(items))

    def formula(self) -> Any:
        return self.chain("name", ("or",), self.and_expr)

    def and_expr(self) -> Any:
        return self.chain("name", ("and",), self.sum)

    def sum(self) -> Any:
        return self.chain("op", ("+", "-"), self.product)

    def product(self) -> Any:
        return self.chain("op", ("*", "/", "%"), self.unary)

    def unary(self) -> Any:
        kind, tok, _ = self.peek()
        if kind == "op" and tok in ("-", "+", ".-", ".+"):
            self.pos += 1
            self.nest()
            node = ("un", tok, self.unary())
            self.depth -= 1
            return node
        return self.power()

    def power(self) -> Any:
        base = self.prefix()
        if self.peek()[0] == "op" and self.peek()[1] in ("^", "**"):
            op = self.peek()[1]
            self.pos += 1
            self.nest()
            node = ("bin", op, base, self.unary())
            self.depth -= 1
            return node
        return base

    def prefix(self) -> Any:
        kind, tok, _ = self.peek()
        if kind == "op" and tok in ("!", "~"):
            self.pos += 1
            self.nest()
            node = ("un", tok, self.prefix())
            self.depth -= 1
            return node
        if kind == "op" and tok in ("-", "+", ".-", ".+"):  # a sign after ! or ~, or after ^
            return self.unary()
        return self.primary()

    def primary(self) -> Any:
        kind, tok, col = self.peek()
        if kind == "num":
            self.pos += 1
            return ("num", float(tok))
        if kind == "op" and tok == "(":
            self.pos += 1
            self.nest()
            node = self.formula()
            self.take(")", "')' to close the '(' at column " + str(col))
            self.depth -= 1
            return node
        if kind != "name" or tok in ("and", "or"):
            self.fail("a number, a name or '('")
        self.pos += 1
        if self.peek()[:2] == ("op", "("):
            if tok not in FUNCTIONS:
                known = ", ".join(sorted(FUNCTIONS))
                raise ExpressionError(f"column {col}: unknown function {tok!r}; known: {known}")
            self.pos += 1
            self.nest()
            args: list[Any] = []
            if self.peek()[:2] != ("op", ")"):
                args.append(self.formula())
                while self.peek()[:2] == ("op", ","):
                    self.pos += 1
                    args.append(self.formula())
            self.take(")", f"',' or ')' in the call of {tok}")
            self.depth -= 1
            arity = FUNCTIONS[tok][0]
            if len(args) != arity:
                raise ExpressionError(
                    f"column {col}: {tok} takes {arity} argument{'s' if arity != 1 else ''}, "
                    f"got {len(args)}"
                )
            return ("call", tok, tuple(args))
        if tok == "pi":
            return ("call", "pi", ())
        if tok in FUNCTIONS:
            raise ExpressionError(f"column {col}: function {tok!r} needs '(' and its arguments")
        self.variables.add(tok)
        return ("var", tok)


def parse_formula(text: str) -> Formula:
    """Parse a formula (grammar in the module doc); never evaluates anything.

    Raises
    ------
    ExpressionError
        One line: ``column N: what was expected, got what`` (or the limit exceeded).

    Examples
    --------
    >>> f = parse_formula("lt(x, 0.5) * 2 * x + ge(x, 0.5) * (2 - 2 * x)")
    >>> f.evaluate({"x": [0.25, 0.75]}).tolist()
    [0.5, 0.5]
    """
    if not isinstance(text, str):
        raise ExpressionError(f"column 1: expected a formula (text), got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"column {MAX_LENGTH + 1}: formula longer than {MAX_LENGTH} characters"
        )
    parser = _Parser(text)
    if not parser.tokens:
        raise ExpressionError("column 1: expected a formula, got nothing")
    tree = parser.formula()
    if parser.peek()[0] != "end":
        parser.fail("an operator or the end of the formula")
    return Formula(text, frozenset(parser.variables), tree)
