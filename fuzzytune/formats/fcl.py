"""IEC 61131-7 Fuzzy Control Language (``.fcl``) <-> :class:`~fuzzytune.spec.model.RuleBase`.

The only module that knows FCL. A function block::

    FUNCTION_BLOCK tipper
    VAR_INPUT  service : REAL; END_VAR
    VAR_OUTPUT tip : REAL; END_VAR
    FUZZIFY service
        TERM poor := (0, 1) (4, 0);
        RANGE := (0 .. 10);
    END_FUZZIFY
    DEFUZZIFY tip
        TERM cheap := (0, 0) (5, 1) (10, 0);
        METHOD : COG;
        DEFAULT := 15;
        RANGE := (0 .. 30);
    END_DEFUZZIFY
    RULEBLOCK rules
        AND : MIN;
        ACT : MIN;
        ACCU : MAX;
        RULE 1 : IF service IS poor THEN tip IS cheap WITH 0.5;
    END_RULEBLOCK
    END_FUNCTION_BLOCK

Keywords and names are case-insensitive, as in IEC 61131-3; comments are ``(* ... *)``
(also ``//`` and ``#`` line comments, as jFuzzyLogic and fuzzylite write them). Terms are
the standard's point lists, read as ``tri``/``trap`` when their shape is one (degrees 0 and
1 only; beyond the first and last point the degree stays constant, so a point list that
starts at 1 is a shoulder), or fuzzylite's extension ``TERM t := Gaussian 5 2;``. Refused
(one line ``file:line: construct``): singletons and COGS, other point shapes, ``NC``
defaults, BSUM/NSUM accumulation, BDIF, hedges. The standard has no unbounded ``sum``
accumulation, so such a rule file is refused on export. Mapping: ``docs/interchange.md``.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import NoReturn

from fuzzytune.formats._interchange import (
    FL_HEDGES,
    Draft,
    DraftVariable,
    InterchangeError,
    check_methods,
    fl_term,
    fmt,
    identifier,
    parse_number,
    push_negations,
    read_text,
    refuse,
    to_toml,
    write_expr,
    write_file,
)
from fuzzytune.spec.model import And, Expr, Is, Not, Or, Rule, RuleBase, Term

__all__ = ["InterchangeError", "load_fcl", "loads_fcl", "dumps_fcl", "save_fcl", "fcl_to_toml"]

_AND = {"MIN": "min", "PROD": "prod"}
_OR = {"MAX": "max", "ASUM": "probor", "PROBOR": "probor"}
_ACCU = {"MAX": "max", "ASUM": "probor", "PROBOR": "probor"}
_METHOD = {"COG": "centroid", "COA": "bisector", "MM": "mom", "LM": "som", "RM": "lom"}
_BLOCKS = {
    "VAR_INPUT": "END_VAR",
    "VAR_OUTPUT": "END_VAR",
    "FUZZIFY": "END_FUZZIFY",
    "DEFUZZIFY": "END_DEFUZZIFY",
    "RULEBLOCK": "END_RULEBLOCK",
}
KEYWORDS = frozenset(
    {
        "function_block", "end_function_block", "var_input", "var_output", "end_var",
        "fuzzify", "end_fuzzify", "defuzzify", "end_defuzzify", "ruleblock", "end_ruleblock",
        "term", "range", "method", "default", "accu", "act", "and", "or", "not", "rule", "if",
        "then", "is", "with", "real", "nc", "cog", "coa", "cogs", "lm", "rm", "mm", "min",
        "max", "prod", "asum", "bsum", "nsum", "bdif", "lock", "enabled",
    }
)  # fmt: skip
_WORDS = {"is": "IS", "not": "NOT", "and": "AND", "or": "OR"}
_TOKEN = re.compile(
    r"\(\*.*?\*\)|//[^\n]*|#[^\n]*|(?P<tok>:=|\.\.|[():;,]|[A-Za-z_][A-Za-z0-9_]*|"
    r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|\S)|\s+",
    re.DOTALL,
)


@dataclass
class _Tok:
    text: str
    line: int

    @property
    def up(self) -> str:
        return self.text.upper()


class _Reader:
    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.draft = Draft(source, "IEC 61131-7 FCL")
        self.notes = self.draft.notes
        self.tokens = self.lex(text.replace("\r\n", "\n").replace("\r", "\n"))
        self.pos = 0
        self.vars: dict[str, DraftVariable] = {}  # lower-case FCL name -> variable
        self.kind: dict[str, str] = {}  # lower-case name -> "input" / "output"
        self.taken: set[str] = set()
        self.terms: dict[str, dict[str, str]] = {}  # lower var -> lower term -> name
        self.ranged: set[str] = set()
        self.raw_terms: dict[str, list] = {}
        self.rules: list[tuple[int, int]] = []  # token spans of the RULE statements

    def fail(self, line: int | None, message: str) -> NoReturn:
        refuse(self.source, line, message)

    def lex(self, text: str) -> list[_Tok]:
        out = []
        line = 1
        pos = 0
        while pos < len(text):
            if text.startswith("(*", pos) and text.find("*)", pos + 2) < 0:
                self.fail(line, "a comment '(*' is never closed with '*)'")
            m = _TOKEN.match(text, pos)
            assert m is not None
            if m.group("tok") is not None:
                out.append(_Tok(m.group("tok"), line))
            line += m.group(0).count("\n")
            pos = m.end()
        return out

    # -- token helpers -----------------------------------------------------------------------
    def peek(self, k: int = 0) -> _Tok | None:
        i = self.pos + k
        return self.tokens[i] if i < len(self.tokens) else None

    def line(self) -> int | None:
        tok = self.peek() or (self.tokens[-1] if self.tokens else None)
        return tok.line if tok else None

    def take(self, expected: str | None = None, what: str = "") -> _Tok:
        tok = self.peek()
        if tok is None:
            self.fail(self.line(), f"expected {what or repr(expected)}, got end of file")
        if expected is not None and tok.up != expected:
            # a missing terminator belongs to the line of what it should have ended
            prev = self.tokens[self.pos - 1].line if self.pos and expected in (";", ")") else None
            self.fail(prev or tok.line, f"expected {what or repr(expected)}, got {tok.text!r}")
        self.pos += 1
        return tok

    def name(self, what: str) -> _Tok:
        tok = self.take(what=what)
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", tok.text):
            self.fail(tok.line, f"expected {what}, got {tok.text!r}")
        return tok

    def number(self, what: str) -> float:
        tok = self.take(what=what)
        return parse_number(tok.text, self.source, tok.line, what)

    # -- structure ---------------------------------------------------------------------------
    def run(self) -> RuleBase:
        self.take("FUNCTION_BLOCK", "'FUNCTION_BLOCK'")
        tok = self.peek()
        if tok is not None and tok.up not in _BLOCKS and tok.up != "END_FUNCTION_BLOCK":
            self.draft.name = self.name("the function block's name").text
        while True:
            tok = self.take(what="a block (VAR_INPUT, FUZZIFY, ...) or END_FUNCTION_BLOCK")
            if tok.up == "END_FUNCTION_BLOCK":
                break
            if tok.up in ("VAR_INPUT", "VAR_OUTPUT"):
                self.var_block("input" if tok.up == "VAR_INPUT" else "output")
            elif tok.up in ("FUZZIFY", "DEFUZZIFY"):
                self.fuzzify(tok, tok.up == "DEFUZZIFY")
            elif tok.up == "RULEBLOCK":
                self.ruleblock()
            else:
                self.fail(
                    tok.line,
                    f"expected VAR_INPUT, VAR_OUTPUT, FUZZIFY, DEFUZZIFY, RULEBLOCK or "
                    f"END_FUNCTION_BLOCK, got {tok.text!r}",
                )
        if (nxt := self.peek()) is not None:
            self.fail(nxt.line, f"unexpected {nxt.text!r} after END_FUNCTION_BLOCK")
        return self.finish()

    def var_block(self, kind: str) -> None:
        while True:
            tok = self.peek()
            if tok is not None and tok.up == "END_VAR":
                self.take()
                return
            name = self.name(f"an {kind} variable name or END_VAR")
            self.take(":", "':' after the variable name")
            typ = self.take(what="a type (REAL)")
            if typ.up != "REAL":
                self.fail(typ.line, f"variable {name.text!r}: type {typ.text!r} (expected REAL)")
            self.take(";", "';'")
            low = name.text.lower()
            if low in self.vars:
                self.fail(name.line, f"variable {name.text!r} is declared twice (FCL names "
                          "are case-insensitive)")  # fmt: skip
            if low in KEYWORDS:
                self.fail(name.line, f"variable name {name.text!r} is an FCL keyword")
            var = DraftVariable(
                identifier(name.text, self.taken, self.notes, "variable"),
                (math.nan, math.nan),
                name.line,
            )
            self.vars[low] = var
            self.kind[low] = kind
            self.terms[low] = {}
            self.raw_terms[low] = []
            (self.draft.inputs if kind == "input" else self.draft.outputs).append(var)

    def variable(self, what: str, kind: str) -> tuple[str, DraftVariable, int]:
        tok = self.name(what)
        low = tok.text.lower()
        if low not in self.vars:
            self.fail(tok.line, f"{tok.text!r} is not declared in VAR_INPUT/VAR_OUTPUT")
        if self.kind[low] != kind:
            self.fail(tok.line, f"{tok.text!r} is an {self.kind[low]} variable, expected {kind}")
        return low, self.vars[low], tok.line

    def fuzzify(self, start: _Tok, is_output: bool) -> None:
        kind = "output" if is_output else "input"
        low, var, _ = self.variable(f"the {kind} variable after {start.text}", kind)
        end = "END_DEFUZZIFY" if is_output else "END_FUZZIFY"
        seen: dict[str, int] = {}
        while True:
            tok = self.take(what=f"TERM, RANGE{', METHOD, DEFAULT, ACCU' if is_output else ''} "
                            f"or {end}")  # fmt: skip
            key = tok.up
            if key == end:
                break
            if key != "TERM":
                if key in seen:
                    self.fail(tok.line, f"{tok.text} is given twice (line {seen[key]})")
                seen[key] = tok.line
            if key == "TERM":
                self.term(low, var)
            elif key == "RANGE":
                self.take(":=", "':=' after RANGE")
                self.take("(", "'(' (RANGE := (LOW .. HIGH))")
                lo = self.number("the range's low end")
                self.take("..", "'..' between LOW and HIGH")
                hi = self.number("the range's high end")
                self.take(")", "')'")
                self.take(";", "';'")
                var.range, var.range_line = (lo, hi), tok.line
                self.ranged.add(low)
            elif is_output and key == "METHOD":
                self.take(":", "':' after METHOD")
                m = self.take(what="a defuzzification method")
                if m.up == "COGS":
                    self.fail(m.line, "METHOD : COGS (singletons) has no fuzzytune equivalent")
                if m.up not in _METHOD:
                    self.fail(m.line, f"METHOD : {m.text} (expected one of {', '.join(_METHOD)})")
                self.draft.set_method("defuzzification", _METHOD[m.up], m.line)
                self.take(";", "';'")
            elif is_output and key == "DEFAULT":
                self.take(":=", "':=' after DEFAULT")
                if (nxt := self.peek()) is not None and nxt.up == "NC":
                    self.fail(nxt.line, "DEFAULT := NC (keep the last output) is stateful; "
                              "fuzzytune outputs are not")  # fmt: skip
                value = self.take(what="the default value")
                v = parse_number(value.text, self.source, value.line, "DEFAULT", special=True)
                if v == v:  # fuzzylite writes nan for "no default"
                    var.default, var.default_line = v, value.line
                self.take(";", "';'")
            elif key == "LOCK":
                self.take(":", "':' after LOCK")
                while (nxt := self.peek()) is not None and nxt.text != ";":
                    lock = self.take()
                    if lock.up == "PREVIOUS":
                        self.fail(lock.line, "LOCK : PREVIOUS (keep the last output) is "
                                  "stateful; fuzzytune outputs are not")  # fmt: skip
                    if lock.up not in ("RANGE", ","):
                        self.fail(lock.line, f"LOCK : {lock.text} (expected RANGE or PREVIOUS)")
                self.take(";", "';'")
            elif key == "ENABLED":
                self.enabled()
            elif is_output and key == "ACCU":
                self.accu()
            else:
                self.fail(tok.line, f"unexpected {tok.text!r} in {start.text} {var.name}")

    def enabled(self) -> None:
        self.take(":", "':' after ENABLED")
        value = self.take(what="TRUE or FALSE")
        if value.up != "TRUE":
            self.fail(value.line, f"ENABLED : {value.text} (only enabled blocks are expressible)")
        self.take(";", "';'")

    def accu(self) -> None:
        self.take(":", "':' after ACCU")
        a = self.take(what="an accumulation method")
        if a.up not in _ACCU:
            self.fail(
                a.line,
                f"ACCU : {a.text} has no fuzzytune equivalent (fuzzytune reads "
                f"{', '.join(_ACCU)}; BSUM and NSUM are bounded/normalised sums)",
            )
        self.draft.set_method("aggregation", _ACCU[a.up], a.line)
        self.take(";", "';'")

    def term(self, low: str, var: DraftVariable) -> None:
        name = self.name("the term's name")
        self.take(":=", "':=' after the term's name")
        tok = self.peek()
        if tok is not None and tok.text == "(":
            points = []
            while (nxt := self.peek()) is not None and nxt.text == "(":
                self.take("(")
                x = self.number("a point's abscissa")
                self.take(",", "',' between a point's abscissa and degree")
                mu = self.number("a point's degree")
                self.take(")", "')' after a point")
                points.append((x, mu))
            spec: tuple = ("points", points)
        elif tok is not None and re.fullmatch(r"[A-Za-z_]\w*", tok.text):
            cls = self.take().text
            values = []
            while (nxt := self.peek()) is not None and nxt.text != ";":
                values.append(self.number(f"a parameter of {cls}"))
            spec = ("class", cls, values)
        elif tok is not None and re.fullmatch(r"[+-]?[\d.][\d.eE+-]*", tok.text):
            self.fail(tok.line, f"term {name.text!r}: a singleton has no fuzzytune kind")
        else:
            self.fail(name.line, f"term {name.text!r}: expected points (x, mu) ... or a term class")
        self.take(";", "';' after the term")
        if name.text.lower() in self.terms[low]:
            self.fail(name.line, f"term {name.text!r} is declared twice in {var.name!r}")
        self.raw_terms[low].append((name, spec))

    def ruleblock(self) -> None:
        tok = self.peek()
        if tok is not None and re.fullmatch(r"[A-Za-z_]\w*", tok.text) and tok.up not in (
            "AND", "OR", "ACT", "ACCU", "RULE", "END_RULEBLOCK",
        ):  # fmt: skip
            self.take()
        while True:
            tok = self.take(what="AND, OR, ACT, ACCU, RULE or END_RULEBLOCK")
            key = tok.up
            if key == "END_RULEBLOCK":
                return
            if key in ("AND", "OR", "ACT"):
                self.take(":", f"':' after {tok.text}")
                m = self.take(what="an operator")
                table = _OR if key == "OR" else _AND
                if m.up not in table:
                    self.fail(m.line, f"{tok.text} : {m.text} has no fuzzytune equivalent "
                              f"(expected one of {', '.join(table)})")  # fmt: skip
                attr = {"AND": "and_", "OR": "or_", "ACT": "implication"}[key]
                self.draft.set_method(attr, table[m.up], m.line)
                self.take(";", "';'")
            elif key == "ACCU":
                self.accu()
            elif key == "ENABLED":
                self.enabled()
            elif key == "RULE":
                self.rule_stub()
            else:
                self.fail(tok.line, f"unexpected {tok.text!r} in RULEBLOCK")

    def rule_stub(self) -> None:
        """Store the rule's tokens: terms may not all be known yet."""
        start = self.pos - 1
        while (nxt := self.peek()) is not None and nxt.text != ";":
            self.pos += 1
        self.take(";", "';' at the end of the rule")
        self.rules.append((start, self.pos))

    # -- finishing ---------------------------------------------------------------------------
    def finish(self) -> RuleBase:
        for low, var in self.vars.items():
            if not self.raw_terms[low]:
                self.fail(var.line, f"variable {var.name!r} has no terms (FUZZIFY/DEFUZZIFY)")
            if low not in self.ranged:
                xs = [x for _, spec in self.raw_terms[low] if spec[0] == "points"
                      for x, _ in spec[1]]  # fmt: skip
                if len(set(xs)) < 2:
                    self.fail(var.line, f"variable {var.name!r} has no RANGE := (LOW .. HIGH)")
                var.range = (min(xs), max(xs))
                self.notes.append(
                    f"{var.name} has no RANGE: its range is that of its points, "
                    f"[{fmt(var.range[0])}, {fmt(var.range[1])}]"
                )
            taken: set[str] = set()
            for name, spec in self.raw_terms[low]:
                tname = identifier(name.text, taken, self.notes, f"term of {var.name}:")
                self.terms[low][name.text.lower()] = tname
                if spec[0] == "points":
                    term = self.points_term(tname, spec[1], var.range, name.line)
                else:
                    term = fl_term(spec[1], spec[2], tname, var.range, self.source, name.line,
                                   self.notes)  # fmt: skip
                var.terms.append((term, name.line))
        if not self.draft.inputs or not self.draft.outputs:
            self.fail(None, "the function block needs VAR_INPUT and VAR_OUTPUT variables")
        for start, _end in self.rules:
            self.pos = start
            line = self.tokens[start].line
            self.draft.rules.append((self.rule(), line))
        return self.draft.build()

    def points_term(self, name: str, points: list, rng: tuple[float, float], line: int) -> Term:
        where = f"term {name!r}"
        xs = [x for x, _ in points]
        if any(b < a for a, b in zip(xs, xs[1:])):
            self.fail(line, f"{where}: point abscissas must not decrease")
        mus = [mu for _, mu in points]
        if any(mu not in (0.0, 1.0) for mu in mus):
            self.fail(line, f"{where}: degrees other than 0 and 1 make a shape fuzzytune has "
                      "no kind for (tri/trap points have degrees 0 and 1)")  # fmt: skip
        shape = "".join("1" if mu else "0" for mu in mus)
        m = re.fullmatch(r"(0*)(1+)(0*)", shape)
        if not m:
            self.fail(line, f"{where}: degrees {shape} are not one rise and one fall "
                      "(not a tri or trap)")  # fmt: skip
        first, last = m.start(2), m.end(2) - 1
        b, c = xs[first], xs[last]
        a = xs[first - 1] if m.group(1) else min(b, rng[0])
        if not m.group(1):
            b = a
        d = xs[last + 1] if m.group(3) else max(c, rng[1])
        if not m.group(3):
            c = d
        if b == c:
            return Term(name, "tri", {"a": a, "b": b, "c": d})
        return Term(name, "trap", {"a": a, "b": b, "c": c, "d": d})

    def rule(self) -> Rule:
        self.take("RULE")
        if (nxt := self.peek()) is not None and nxt.text != ":":
            self.take(what="the rule's number")
        self.take(":", "':' after RULE n")
        self.take("IF", "'IF'")

        def primary() -> Expr:
            tok = self.peek()
            if tok is not None and tok.up == "NOT":
                self.take()
                return Not(primary())
            if tok is not None and tok.text == "(":
                self.take()
                e = disjunction()
                self.take(")", "')' to close '('")
                return e
            var, term, neg = proposition("input")
            return Not(Is(var, term)) if neg else Is(var, term)

        def proposition(kind: str) -> tuple[str, str, bool]:
            low, var, _ = self.variable(f"an {kind} variable", kind)
            self.take("IS", "'IS'")
            neg = False
            tok = self.peek()
            if tok is not None and tok.up == "NOT":
                if kind == "output":
                    self.fail(tok.line, "a negated consequent ('THEN y IS NOT t') is refused")
                self.take()
                neg = True
            t = self.name("a term")
            if t.text.lower() in FL_HEDGES and t.text.lower() not in self.terms[low]:
                self.fail(t.line, f"hedge {t.text!r} has no fuzzytune meaning")
            if t.text.lower() not in self.terms[low]:
                self.fail(t.line, f"{t.text!r} is not a term of {var.name!r}")
            return var.name, self.terms[low][t.text.lower()], neg

        def conjunction() -> Expr:
            items = [primary()]
            while (nxt := self.peek()) is not None and nxt.up == "AND":
                self.take()
                items.append(primary())
            return items[0] if len(items) == 1 else And(tuple(items))

        def disjunction() -> Expr:
            items = [conjunction()]
            while (nxt := self.peek()) is not None and nxt.up == "OR":
                self.take()
                items.append(conjunction())
            return items[0] if len(items) == 1 else Or(tuple(items))

        antecedent = disjunction()
        self.take("THEN", "'THEN' after the condition")
        consequents = []
        while True:
            var, term, _ = proposition("output")
            consequents.append((var, term))
            if (nxt := self.peek()) is None or nxt.text != ",":
                break
            self.take()
        weight = 1.0
        if (nxt := self.peek()) is not None and nxt.up == "WITH":
            self.take()
            weight = self.number("the rule's weight")
        self.take(";", "';' at the end of the rule")
        return Rule(antecedent, tuple(consequents), weight)


def loads_fcl(text: str, source: str = "<string>") -> RuleBase:
    """Read FCL text as a validated rule base (``InterchangeError``: one line, file:line)."""
    return _Reader(text, source).run()


def _read(path: str | os.PathLike[str]) -> tuple[RuleBase, list[str]]:
    reader = _Reader(read_text(path), os.fspath(path))
    return reader.run(), reader.notes


def load_fcl(path: str | os.PathLike[str]) -> RuleBase:
    """Read an ``.fcl`` file as a validated rule base."""
    return _read(path)[0]


def fcl_to_toml(path: str | os.PathLike[str]) -> str:
    """An ``.fcl`` file as rule-file (TOML) text with header comments on its origin."""
    rb, notes = _read(path)
    return to_toml(rb, notes, "IEC 61131-7 FCL")


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------

_INV_AND = {"min": "MIN", "prod": "PROD"}
_INV_OR = {"max": "MAX", "probor": "ASUM"}
_INV_ACCU = {"max": "MAX", "probor": "ASUM"}
_INV_METHOD = {v: k for k, v in _METHOD.items()}


def _points(term: Term, rng: tuple[float, float], src: str, where: str) -> str:
    p = term.params
    if term.kind == "tri":
        a, b, c, d = p["a"], p["b"], p["b"], p["c"]
    elif term.kind == "trap":
        a, b, c, d = p["a"], p["b"], p["c"], p["d"]
    else:
        refuse(src, None, f"{where}: {term.kind} is not piecewise linear; IEC 61131-7 terms "
               "are point lists (only tri and trap are exact)")  # fmt: skip
    pts: list[tuple[float, float]] = []
    if a < b:
        pts += [(a, 0.0), (b, 1.0)]
    elif b <= rng[0]:
        pts.append((b, 1.0))  # a shoulder: the degree stays 1 left of the first point
    else:
        refuse(src, None, f"{where}: a vertical edge inside the range (a = b = {fmt(a)}) has "
               "no unambiguous FCL point list")  # fmt: skip
    if c > b:
        pts.append((c, 1.0))
    if c < d:
        pts.append((d, 0.0))
    elif c < rng[1]:
        refuse(src, None, f"{where}: a vertical edge inside the range (c = d = {fmt(c)}) has "
               "no unambiguous FCL point list")  # fmt: skip
    return " ".join(f"({fmt(x)}, {fmt(mu)})" for x, mu in pts)


def dumps_fcl(rb: RuleBase) -> str:
    """Write a rule base as an IEC 61131-7 function block with the same meaning.

    Raises ``InterchangeError`` (one line) for what FCL cannot express: ``sum`` or ``min``
    accumulation, non-piecewise-linear terms, vertical edges inside a range, names that are
    FCL keywords or differ only by case, ``out_of_range = "error"``, ``not`` over and/or
    whose operators are not a De Morgan pair.
    """
    src = rb.source or rb.name
    m = rb.methods
    check_methods(rb, {"aggregation": tuple(_INV_ACCU), "out_of_range": ("clip",)}, "FCL")
    seen: dict[str, str] = {}
    for var in rb.inputs + rb.outputs:
        for name in (var.name, *(f"{var.name}.{t}" for t in var.term_names)):
            base = name.rpartition(".")[2]
            if base.lower() in KEYWORDS:
                refuse(src, None, f"{name}: {base!r} is an FCL keyword")
            if name.lower() in seen and seen[name.lower()] != name:
                refuse(src, None, f"{name} and {seen[name.lower()]} differ only by case "
                       "(FCL names are case-insensitive)")  # fmt: skip
            seen[name.lower()] = name
    block = re.sub(r"[^A-Za-z0-9_]", "_", rb.name) or "fuzzytune"
    if block[0].isdigit() or block.lower() in KEYWORDS:
        block = "fb_" + block
    lines = [
        f"(* written by fuzzytune from {src.replace('*)', '* )')}; numbers exact;",
        "   mapping: docs/interchange.md *)",
        f"FUNCTION_BLOCK {block}",
        "",
        "VAR_INPUT",
    ]
    lines += [f"    {v.name} : REAL;" for v in rb.inputs]
    lines += ["END_VAR", "", "VAR_OUTPUT"]
    lines += [f"    {v.name} : REAL;" for v in rb.outputs]
    lines += ["END_VAR", ""]
    for var in rb.inputs:
        lines.append(f"FUZZIFY {var.name}")
        for term in var.terms:
            pts = _points(term, var.range, src, f"inputs.{var.name}.terms.{term.name}")
            lines.append(f"    TERM {term.name} := {pts};")
        lines += [f"    RANGE := ({fmt(var.range[0])} .. {fmt(var.range[1])});", "END_FUZZIFY", ""]
    for var in rb.outputs:
        lines.append(f"DEFUZZIFY {var.name}")
        for term in var.terms:
            pts = _points(term, var.range, src, f"outputs.{var.name}.terms.{term.name}")
            lines.append(f"    TERM {term.name} := {pts};")
        lines.append(f"    METHOD : {_INV_METHOD[m.defuzzification]};")
        if var.default is not None:
            lines.append(f"    DEFAULT := {fmt(var.default)};")
        lines += [
            f"    RANGE := ({fmt(var.range[0])} .. {fmt(var.range[1])});",
            "END_DEFUZZIFY",
            "",
        ]
    lines += [
        "RULEBLOCK rules",
        f"    AND : {_INV_AND[m.and_]};",
        f"    OR : {_INV_OR[m.or_]};",
        f"    ACT : {_INV_AND[m.implication]};",
        f"    ACCU : {_INV_ACCU[m.aggregation]};",
    ]
    for k, rule in enumerate(rb.rules, start=1):
        expr = push_negations(rule.antecedent, m.and_, m.or_, src, rule.label or f"rule {k}")
        then = ", ".join(f"{o} IS {t}" for o, t in rule.consequents)
        text = f"    RULE {k} : IF {write_expr(expr, _WORDS)} THEN {then}"
        if rule.weight != 1.0:
            text += f" WITH {fmt(rule.weight)}"
        lines.append(text + ";")
    lines += ["END_RULEBLOCK", "", "END_FUNCTION_BLOCK"]
    return "\n".join(lines) + "\n"


def save_fcl(rb: RuleBase, path: str | os.PathLike[str]) -> None:
    """Write :func:`dumps_fcl` to ``path``."""
    write_file(path, dumps_fcl(rb))
