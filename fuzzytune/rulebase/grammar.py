"""The IF-THEN rule-sentence grammar: a hand-written tokenizer and recursive-descent parser.

A sentence such as::

    if (zncc is low or not zncc is high) and depth is near then step is D and other is X with 0.5

becomes a :class:`~fuzzytune.rulebase.model.Rule` whose antecedent is a tree of
:class:`~fuzzytune.rulebase.model.Is`, :class:`~fuzzytune.rulebase.model.Not`,
:class:`~fuzzytune.rulebase.model.And` and :class:`~fuzzytune.rulebase.model.Or` nodes. Nothing is
``eval``-ed. The grammar (keywords are case-insensitive, names are case-sensitive)::

    rule        := "if" expr "then" consequent ("and" consequent)* ["with" NUMBER] END
    expr        := and_expr ("or" and_expr)*
    and_expr    := not_expr ("and" not_expr)*
    not_expr    := "not" not_expr | primary
    primary     := "(" expr ")" | NAME "is" ["not"] NAME
    consequent  := NAME "is" HEDGE* NAME
    HEDGE       := NAME | "power" NUMBER

Precedence is ``not`` > ``and`` > ``or``. A chain ``a and b and c`` becomes one flat
:class:`And` of three items; parentheses always make their own node, so
:func:`format_rule` followed by :func:`parse_rule` gives back the identical tree.
``x is not t`` is the same as ``not x is t``. A conclusion's hedges are the names between
``is`` and its term (``then out is very high``; fuzzylite's, :data:`CONCLUSION_HEDGES`;
:class:`~fuzzytune.rulebase.model.Rule` ``hedges`` says how they act). Nesting (parentheses
and ``not``) deeper than :data:`MAX_DEPTH` levels is an error.

Errors are :class:`~fuzzytune.errors.SpecError` whose message names the 1-based column of
the offending token, e.g. ``column 17: expected 'is' after 'zncc', got 'low'``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from fuzzytune.errors import SpecError
from fuzzytune.rulebase.model import And, Expr, Is, Not, Or, Rule

#: hedges a conclusion may carry (fuzzylite's, :data:`fuzzytune.rulebase.mf_kinds.HEDGES`;
#: ``not`` is not one: a negated conclusion is refused), besides ``power P`` (the degree
#: raised to ``P``: Octave's hedges, written ``then y is power 0.5 t``)
CONCLUSION_HEDGES = ("any", "extremely", "seldom", "somewhat", "very")

__all__ = [
    "CONCLUSION_HEDGES",
    "KEYWORDS",
    "MAX_DEPTH",
    "NAME_RE",
    "Token",
    "tokenize",
    "parse_rule",
    "parse_expr",
    "format_rule",
    "format_expr",
    "is_name",
]

KEYWORDS = frozenset({"if", "then", "and", "or", "not", "is", "with"})
#: Deepest nesting of parentheses and ``not`` a sentence may have (deeper is an error, so that
#: no recursive walk of the tree - parser, validator, engine, writer - can overflow the stack).
MAX_DEPTH = 100
NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NUMBER_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


@dataclass(frozen=True)
class Token:
    """One token of a sentence.

    Attributes
    ----------
    kind : str
        ``"keyword"`` (text lower-cased), ``"name"``, ``"number"``, ``"("``, ``")"`` or
        ``"end"``.
    text : str
        The token's text.
    column : int
        1-based column of its first character.
    """

    kind: str
    text: str
    column: int


def is_name(text: str) -> bool:
    """Return whether ``text`` can be a variable or term name in a sentence."""
    return bool(NAME_RE.fullmatch(text)) and text.lower() not in KEYWORDS


def tokenize(text: str) -> list[Token]:
    """Split a sentence into tokens (the last one has kind ``"end"``).

    Raises
    ------
    SpecError
        On a character that cannot start a token, naming its column.
    """
    tokens: list[Token] = []
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch.isspace():
            i += 1
            continue
        if ch in "()":
            tokens.append(Token(ch, ch, i + 1))
            i += 1
            continue
        m = NAME_RE.match(text, i)
        if m:
            word = m.group()
            if word.lower() in KEYWORDS:
                tokens.append(Token("keyword", word.lower(), i + 1))
            else:
                tokens.append(Token("name", word, i + 1))
            i = m.end()
            continue
        m = _NUMBER_RE.match(text, i)
        if m:
            tokens.append(Token("number", m.group(), i + 1))
            i = m.end()
            continue
        raise SpecError(f"column {i + 1}: unexpected character {ch!r}")
    tokens.append(Token("end", "", n + 1))
    return tokens


def _describe(tok: Token) -> str:
    return "end of sentence" if tok.kind == "end" else repr(tok.text)


class _Parser:
    def __init__(self, text: str) -> None:
        self.tokens = tokenize(text)
        self.pos = 0
        self.depth = 0

    def enter(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise SpecError(
                f"column {self.tok.column}: nested deeper than {MAX_DEPTH} levels of "
                "parentheses and 'not'"
            )

    @property
    def tok(self) -> Token:
        return self.tokens[self.pos]

    def error(self, expected: str, tok: Token | None = None) -> SpecError:
        tok = tok or self.tok
        return SpecError(f"column {tok.column}: expected {expected}, got {_describe(tok)}")

    def at_keyword(self, word: str) -> bool:
        return self.tok.kind == "keyword" and self.tok.text == word

    def expect_keyword(self, word: str, context: str = "") -> Token:
        if not self.at_keyword(word):
            raise self.error(f"'{word}'{context}")
        return self.advance()

    def expect_name(self, what: str) -> Token:
        if self.tok.kind != "name":
            if self.tok.kind == "keyword":
                raise self.error(f"{what} (a name, not the keyword '{self.tok.text}')")
            raise self.error(what)
        return self.advance()

    def advance(self) -> Token:
        tok = self.tok
        self.pos += 1
        return tok

    # expr := and_expr ("or" and_expr)*
    def expr(self) -> Expr:
        items = [self.and_expr()]
        while self.at_keyword("or"):
            self.advance()
            items.append(self.and_expr())
        return items[0] if len(items) == 1 else Or(tuple(items))

    # and_expr := not_expr ("and" not_expr)*
    def and_expr(self) -> Expr:
        items = [self.not_expr()]
        while self.at_keyword("and"):
            self.advance()
            items.append(self.not_expr())
        return items[0] if len(items) == 1 else And(tuple(items))

    # not_expr := "not" not_expr | primary
    def not_expr(self) -> Expr:
        if self.at_keyword("not"):
            self.enter()
            self.advance()
            inner = self.not_expr()
            self.depth -= 1
            return Not(inner)
        return self.primary()

    # primary := "(" expr ")" | NAME "is" ["not"] NAME
    def primary(self) -> Expr:
        if self.tok.kind == "(":
            self.enter()
            open_tok = self.advance()
            inner = self.expr()
            if self.tok.kind != ")":
                raise self.error(f"')' to close the '(' at column {open_tok.column}")
            self.advance()
            self.depth -= 1
            return inner
        var = self.expect_name("a variable name or '('")
        self.expect_keyword("is", f" after '{var.text}'")
        negate = False
        if self.at_keyword("not"):
            self.advance()
            negate = True
        term = self.expect_name(f"a term of '{var.text}'")
        atom = Is(var.text, term.text)
        return Not(atom) if negate else atom

    def consequent(self) -> tuple[str, str, tuple[str, ...]]:
        var = self.expect_name("an output variable name")
        self.expect_keyword("is", f" after '{var.text}'")
        hedges: list[str] = []
        term = self.expect_name(f"a term of '{var.text}'")
        while True:
            if term.text == "power" and self.tok.kind == "number":  # power P: w^P (Octave)
                hedges.append(f"power {self.tok.text}")
                self.advance()
                term = self.expect_name(f"a term of '{var.text}'")
                continue
            if self.tok.kind != "name":  # a name followed by a name: a hedge
                break
            if term.text not in CONCLUSION_HEDGES:
                raise SpecError(
                    f"column {term.column}: '{term.text}' before '{self.tok.text}' is not a "
                    f"hedge (expected one of {', '.join(CONCLUSION_HEDGES)})"
                )
            hedges.append(term.text)
            term = self.expect_name(f"a term of '{var.text}'")
        return var.text, term.text, tuple(hedges)

    def rule(
        self,
    ) -> tuple[Expr, tuple[tuple[str, str, tuple[str, ...]], ...], float | None]:
        self.expect_keyword("if", " at the start of the rule")
        antecedent = self.expr()
        if not self.at_keyword("then"):
            raise self.error("'and', 'or' or 'then'")
        self.advance()
        consequents = [self.consequent()]
        while self.at_keyword("and"):
            self.advance()
            consequents.append(self.consequent())
        weight: float | None = None
        if self.at_keyword("with"):
            self.advance()
            if self.tok.kind != "number":
                raise self.error("a weight (a number in [0, 1]) after 'with'")
            weight = float(self.advance().text)
        if self.tok.kind != "end":
            raise self.error("'and', 'with' or the end of the rule")
        return antecedent, tuple(consequents), weight


def parse_expr(text: str) -> Expr:
    """Parse an antecedent expression such as ``zncc is low and not depth is far``.

    Raises
    ------
    SpecError
        With the column of the first token that does not fit the grammar.
    """
    parser = _Parser(text)
    expr = parser.expr()
    if parser.tok.kind != "end":
        raise parser.error("'and', 'or' or the end of the expression")
    return expr


def parse_rule(text: str, *, weight: float | None = None, label: str = "") -> Rule:
    """Parse one IF-THEN sentence into a :class:`Rule`.

    Parameters
    ----------
    text : str
        The sentence.
    weight : float, optional
        A weight given beside the sentence (the ``weight`` key of a rule file). If the
        sentence also says ``with W``, the two must agree.
    label : str
        Where the sentence came from (``rules.list[3]``); stored on the rule and used as
        the key path of errors.

    Raises
    ------
    SpecError
        ``path`` is ``label``; the message names the column.

    Examples
    --------
    >>> parse_rule("if zncc is high then step is Z with 0.5").weight
    0.5
    """
    try:
        antecedent, conclusions, sentence_weight = _Parser(text).rule()
    except SpecError as err:
        raise SpecError(f"bad rule sentence: {err.issues[0].message}", path=label) from None
    if sentence_weight is not None and weight is not None and sentence_weight != weight:
        raise SpecError(
            f"weight given twice and differently: 'with {sentence_weight:g}' in the sentence "
            f"and weight = {weight:g}; give one",
            path=label,
        )
    final = sentence_weight if sentence_weight is not None else weight
    consequents = tuple((v, t) for v, t, _ in conclusions)
    hedges = tuple(h for _, _, h in conclusions) if any(h for *_, h in conclusions) else ()
    return Rule(
        antecedent, consequents, 1.0 if final is None else final, label=label, hedges=hedges
    )


def _format_operand(expr: Expr) -> str:
    # Compound children are always parenthesised, so parsing gives back the same tree.
    text = format_expr(expr)
    return f"({text})" if isinstance(expr, And | Or) else text


def format_expr(expr: Expr) -> str:
    """Write an antecedent tree as text that :func:`parse_expr` reads back identically."""
    if isinstance(expr, Is):
        return f"{expr.variable} is {expr.term}"
    if isinstance(expr, Not):
        if isinstance(expr.expr, Is):
            return f"{expr.expr.variable} is not {expr.expr.term}"
        return f"not {_format_operand(expr.expr)}"
    word = " and " if isinstance(expr, And) else " or "
    return word.join(_format_operand(item) for item in expr.items)


def _format_number(value: float) -> str:
    if math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))


def format_rule(rule: Rule, *, with_weight: bool = True) -> str:
    """Write a rule as an IF-THEN sentence; ``with W`` is added when the weight is not 1.

    Examples
    --------
    >>> format_rule(parse_rule("if (a is x or a is y) and b is z then c is w"))
    'if (a is x or a is y) and b is z then c is w'
    """
    hedges = rule.hedges or ((),) * len(rule.consequents)
    then = " and ".join(
        " ".join((var, "is", *h, term)) for (var, term), h in zip(rule.consequents, hedges)
    )
    text = f"if {format_expr(rule.antecedent)} then {then}"
    if with_weight and rule.weight != 1.0:
        text += f" with {_format_number(rule.weight)}"
    return text
