"""IEC 61131-7 Fuzzy Control Language (``.fcl``) <-> :class:`~fuzzytune.rulebase.model.RuleBase`.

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

Keywords and names are case-insensitive, as in IEC 61131-3; comments are ``(* ... *)``,
``/* ... */`` and ``//`` / ``#`` line comments. Three dialects are read and named in the
imported file's header, each with its own defaults (``docs/interchange.md``): fuzzylite's
(class-name terms, rules without ``;``, conclusions joined with ``and``, COGS = weighted
average), jFuzzyLogic's (TRIAN/TRAPE/GAUSS/GAUSS2/GBELL/SIGM/DSIGM/SINGLETONS/FUNCTION terms,
RANGE in VAR_INPUT, no ACCU = SUM, AND/OR paired and read left to right) and the plain
standard's (read with jFuzzyLogic's defaults). Point lists are ``tri``/``trap`` when their
shape is one and ``pwl`` otherwise; singletons with COGS are singleton outputs; linear
FUNCTION terms with COGF are Takagi-Sugeno. Refused (one line ``file:line: construct``): NC
defaults, BSUM/NSUM accumulation, BDIF and other norms, hedges, term kinds fuzzytune has
not. Export writes the standard's point lists (``approximate_terms`` for the other kinds),
COGS for singletons and jFuzzyLogic's FUNCTION/COGF for Takagi-Sugeno outputs.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import NoReturn

from fuzzytune.formats._interchange import (
    FL_HEDGES,
    MAX_NESTING,
    MAX_RULES,
    MAX_TERMS,
    MAX_VARIABLES,
    Draft,
    DraftVariable,
    InterchangeError,
    check_count,
    check_methods,
    fl_term,
    fmt,
    formula_note,
    hedged_term,
    hold_note,
    identifier,
    parse_file,
    parse_number,
    push_negations,
    read_source,
    refuse,
    resolution_note,
    simple_name,
    to_toml,
    write_expr,
    write_file,
)
from fuzzytune.formats._locks import output_lock_range
from fuzzytune.rulebase.chain import assign_stages, in_stage_order, unfed_output
from fuzzytune.rulebase.model import And, Expr, Is, Not, Or, Rule, RuleBase, Term

__all__ = ["InterchangeError", "load_fcl", "loads_fcl", "dumps_fcl", "save_fcl", "fcl_to_toml"]

_AND = {"MIN": "min", "PROD": "prod"}
_OR = {"MAX": "max", "ASUM": "probor", "PROBOR": "probor"}
#: fuzzylite's FCL norm keywords (FclImporter/FclExporter; formulas: fuzzytune.rulebase.norms)
_FL_AND = {"BDIF": "bounded_difference", "DPROD": "drastic_product", "EPROD": "einstein_product",
           "HPROD": "hamacher_product", "NMIN": "nilpotent_minimum"}  # fmt: skip
_FL_OR = {"BSUM": "bounded_sum", "DSUM": "drastic_sum", "ESUM": "einstein_sum",
          "HSUM": "hamacher_sum", "NMAX": "nilpotent_maximum",
          "NSUM": "normalized_sum"}  # fmt: skip
#: jFuzzyLogic's (RuleConnectionMethod*: the same formulas as fuzzylite's classes)
_JFL_AND = {"BDIF": "bounded_difference", "DMIN": "drastic_product",
            "NIPMIN": "nilpotent_minimum", "HAMACHER": "hamacher_product"}  # fmt: skip
_JFL_OR = {"BSUM": "bounded_sum", "DMAX": "drastic_sum", "NIPMAX": "nilpotent_maximum",
           "EINSTEIN": "einstein_sum"}  # fmt: skip
#: and/or of antecedents (ACT, the implication, takes _AND only)
_CONJ = _AND | _FL_AND | _JFL_AND
_DISJ = _OR | _FL_OR | _JFL_OR
_ACCU = {"MAX": "max", "ASUM": "probor", "PROBOR": "probor", "SUM": "sum"}
#: fuzzylite's FCL writes its other S-norms as ACCU (jFuzzyLogic's BSUM is the same bounded
#: sum; its NSUM is not read: fuzzylite's names are read only in fuzzylite's FCL)
_FL_ACCU = {k: v for k, v in _FL_OR.items()}
_METHOD = {"COG": "centroid", "COA": "bisector", "MM": "mom", "LM": "som", "RM": "lom"}
#: jFuzzyLogic pairs AND and OR (RuleBlock.fclTree): the last of them given sets both
_JFL_PAIR = {("AND", "MIN"): ("min", "max"), ("AND", "PROD"): ("prod", "probor"),
             ("OR", "MAX"): ("min", "max"), ("OR", "ASUM"): ("prod", "probor")}  # fmt: skip
for _a, _o in (("BDIF", "BSUM"), ("DMIN", "DMAX"), ("NIPMIN", "NIPMAX"), ("HAMACHER", "EINSTEIN")):
    # jFuzzyLogic's RuleBlock pairs HAMACHER with EINSTEIN (its code, not De Morgan)
    _JFL_PAIR[("AND", _a)] = _JFL_PAIR[("OR", _o)] = (_JFL_AND[_a], _JFL_OR[_o])
#: jFuzzyLogic's term keywords (Fcl.g) -> number of parameters
_JFL_TERMS = {"TRIAN": 3, "TRAPE": 4, "GAUSS": 2, "GAUSS2": 4, "GBELL": 3, "SIGM": 2,
              "DSIGM": 4, "COSINE": 2}  # fmt: skip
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
# A number never ends with the '.' of a '..' (RANGE := (-50..50) is -50 .. 50).
_TOKEN = re.compile(
    r"\(\*.*?\*\)|/\*.*?\*/|//[^\n]*|#[^\n]*|(?P<tok>:=|\.\.|"
    r"[+-]?(?:\d+\.\d+|\d+\.(?![.\d])|\d+|\.\d+)(?:[eE][+-]?\d+)?|"
    r"[():;,*/+^%-]|[A-Za-z_][A-Za-z0-9_]*|\S)|\s+",
    re.DOTALL,
)
_DEEP = re.compile(rf"(?:(?:\(|\bNOT\b)\s*){{{MAX_NESTING + 1}}}", re.IGNORECASE)
_RULE_WORD = re.compile(r"\bRULE\b", re.IGNORECASE)
_FL_MARK = re.compile(r"generated with fuzzylite\s*([\d.]*\d)")


@dataclass
class _Tok:
    text: str
    line: int
    #: offsets in the source text (-1: a token made by the reader)
    start: int = -1
    end: int = -1

    @property
    def up(self) -> str:
        return self.text.upper()


class _Reader:
    def __init__(self, text: str, source: str, block: str | None = None) -> None:
        self.source = source
        self.block = block  # the FUNCTION_BLOCK to read (by name) when the file holds several
        self.draft = Draft(source, "IEC 61131-7 FCL")
        self.notes = self.draft.notes
        text = text.replace("\r\n", "\n").replace("\r", "\n")
        mark = _FL_MARK.search(text)
        self.fuzzytune = text.lstrip().startswith("(* written by fuzzytune")
        #: "fuzzylite X", "jFuzzyLogic" or "IEC 61131-7" (decides the defaults; see finish)
        self.dialect = f"fuzzylite {mark.group(1)}" if mark else ""
        self.jfl_signs: list[str] = []  # constructs only jFuzzyLogic writes
        deep = _DEEP.search(text)
        if deep:  # before lexing it: the exact check is in rule(), this one is cheap
            self.fail(text.count("\n", 0, deep.start()) + 1, f"rule nested more than "
                      f"{MAX_NESTING} levels deep (parentheses and NOTs); expected a flatter "
                      "rule")  # fmt: skip
        for k, rule in enumerate(_RULE_WORD.finditer(text)):  # cheap, before lexing
            if k == MAX_RULES:
                check_count(source, text.count("\n", 0, rule.start()) + 1, "rules", k + 1,
                            MAX_RULES)  # fmt: skip
        self.tokens = self.lex(text)
        self.pos = 0
        self.vars: dict[str, DraftVariable] = {}  # lower-case FCL name -> variable
        self.kind: dict[str, str] = {}  # lower-case name -> "input" / "output"
        self.taken: set[str] = set()
        self.terms: dict[str, dict[str, str]] = {}  # lower var -> lower term -> name
        self.ranged: set[str] = set()
        self.raw_terms: dict[str, list] = {}
        self.rules: list[tuple[int, int, bool]] = []  # token spans of the RULE statements
        self.no_semicolon = 0
        self.locked: set[str] = set()  # inputs with LOCK : RANGE (fuzzylite's lock-range)
        self.twice: list[tuple[_Tok, str]] = []  # terms declared twice (name, variable)
        self.pair: tuple[str, str, int] | None = None  # last AND/OR statement
        self.and_or: dict[str, tuple[str, int]] = {}
        self.accu_given = False
        self.act_given = False
        self.methods_given: set[str] = set()

    def fail(self, line: int | None, message: str) -> NoReturn:
        refuse(self.source, line, message)

    def lex(self, text: str) -> list[_Tok]:
        self.lexed = text
        out = []
        line = 1
        last = 0
        for m in _TOKEN.finditer(text):
            tok = m.group("tok")
            if tok is None:
                if m.group(0).startswith("/*"):
                    self.jfl_signs.append("/* */ comments")
                continue
            line += text.count("\n", last, m.start())
            last = m.start()
            if tok in ("(", "/") and text.startswith("*", m.end()):
                # the comment alternatives come first: this one is never closed
                end = "*)" if tok == "(" else "*/"
                self.fail(line, f"a comment '{tok}*' is never closed with '{end}'")
            out.append(_Tok(tok, line, m.start(), m.end()))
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
        term_part = what.startswith(("a parameter of", "a point's", "the singleton's"))
        if term_part and tok.text.lower() in self.vars:  # jFuzzyLogic's Value: a variable
            self.fail(tok.line, f"{what} is the variable {tok.text!r}: jFuzzyLogic moves such a "
                      "term with that variable's value at run time; fuzzytune's terms have "
                      "fixed parameters (expected a number)")  # fmt: skip
        return parse_number(tok.text, self.source, tok.line, what)

    # -- structure ---------------------------------------------------------------------------
    def blocks(self) -> list[tuple[str, int, int]]:
        """Every FUNCTION_BLOCK as ``(name, token index, line)``; ``""`` for an unnamed one.

        A name is the rest of the FUNCTION_BLOCK line up to the first block keyword (fuzzylite
        5 writes names with spaces), as :meth:`run` reads it.
        """
        found = []
        for i, tok in enumerate(self.tokens):
            if tok.up != "FUNCTION_BLOCK":
                continue
            words = []
            for nxt in self.tokens[i + 1 :]:
                if nxt.line != tok.line or nxt.up in _BLOCKS or nxt.up == "END_FUNCTION_BLOCK":
                    break
                words.append(nxt.text)
            found.append((" ".join(words), i, tok.line))
        return found

    def choose_block(self) -> None:
        """Position on the FUNCTION_BLOCK named ``self.block``; with several blocks and no
        name, refuse listing them (each block is its own system: no silent choice)."""
        found = self.blocks()
        if len(found) <= 1 and self.block is None:
            return
        names = ", ".join(repr(n) if n else "(unnamed)" for n, _, _ in found)
        if self.block is None:
            self.fail(found[1][2], f"{len(found)} FUNCTION_BLOCKs ({names}), each its own "
                      "system: choose one with --block NAME (Python: load_fcl(path, "
                      "block=NAME))")  # fmt: skip
        if self.tokens and self.tokens[0].up != "FUNCTION_BLOCK":
            return  # run() refuses what precedes the first block
        hits = [b for b in found if b[0] == self.block] or [
            b
            for b in found
            if b[0].lower() == self.block.lower()  # FCL is case-insensitive
        ]
        if len(hits) != 1:
            how = "several FUNCTION_BLOCKs are" if hits else "no FUNCTION_BLOCK is"
            self.fail(None, f"{how} named {self.block!r}; the file has {names}")
        name, self.pos, _line = hits[0]
        if len(found) > 1:
            k = found.index(hits[0]) + 1
            self.notes.append(f"FUNCTION_BLOCK {name} (block {k} of {len(found)} in the file: "
                              f"{names}), chosen by name")  # fmt: skip

    def run(self) -> RuleBase:
        self.choose_block()
        fb = self.take("FUNCTION_BLOCK", "'FUNCTION_BLOCK'")
        tok = self.peek()
        if tok is not None and tok.up not in _BLOCKS and tok.up != "END_FUNCTION_BLOCK":
            words = [self.name("the function block's name").text]
            # fuzzylite 5 writes the engine's name as it is, spaces and dashes included
            while (
                (nxt := self.peek()) is not None and nxt.line == fb.line and (nxt.up not in _BLOCKS)
            ):
                words.append(self.take().text)
            self.draft.name = " ".join(words) if len(words) > 1 else words[0]
            if len(words) > 1:
                self.notes.append(f"the function block's name is the rest of its line: "
                                  f"{self.draft.name!r} (fuzzylite 5 writes names so)")  # fmt: skip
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
            if nxt.up == "FUNCTION_BLOCK" and self.block is not None:
                return self.finish()  # the next block is another system, not read
            if nxt.up == "FUNCTION_BLOCK":  # blocks() found only one: cannot happen
                self.fail(nxt.line, "a second FUNCTION_BLOCK (fuzzytune reads one per file)")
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
            check_count(self.source, name.line, "variables", len(self.vars) + 1, MAX_VARIABLES)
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
            if (nxt := self.peek()) is not None and nxt.up == "RANGE":
                # jFuzzyLogic: var_def : ID ':' REAL ';' (range)?
                self.jfl_signs.append("RANGE in VAR_INPUT/VAR_OUTPUT")
                self.range(self.take(), low, var)

    def range(self, tok: _Tok, low: str, var: DraftVariable) -> None:
        self.take(":=", "':=' after RANGE")
        self.take("(", "'(' (RANGE := (LOW .. HIGH))")
        lo = self.number("the range's low end")
        self.take("..", "'..' between LOW and HIGH")
        hi = self.number("the range's high end")
        self.take(")", "')'")
        self.take(";", "';'")
        if low in self.ranged and var.range != (lo, hi):
            self.fail(tok.line, f"a second RANGE for {var.name!r} (line {var.range_line})")
        var.range, var.range_line = (lo, hi), tok.line
        self.ranged.add(low)

    def variable(
        self, what: str, kind: str, *, or_output: bool = False
    ) -> tuple[str, DraftVariable, int]:
        tok = self.name(what)
        low = tok.text.lower()
        if low not in self.vars:
            self.fail(tok.line, f"{tok.text!r} is not declared in VAR_INPUT/VAR_OUTPUT")
        if self.kind[low] != kind and not (or_output and self.kind[low] == "output"):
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
                self.term(low, var, is_output)
            elif key == "RANGE":
                self.range(tok, low, var)
            elif is_output and key == "METHOD":
                self.take(":", "':' after METHOD")
                m = self.take(what="a defuzzification method")
                if m.up in ("COGS", "COGF", "COGSS"):
                    method = m.up.lower()
                    if m.up == "COGF":
                        self.jfl_signs.append("METHOD : COGF")
                elif m.up in _METHOD:
                    method = _METHOD[m.up]
                else:
                    self.fail(m.line, f"METHOD : {m.text} (expected one of "
                              f"{', '.join(_METHOD)}, COGS, COGF; fuzzylite's COGSS)")  # fmt: skip
                var.set_method("defuzzification", method, m.line, self.source)
                self.take(";", "';'")
            elif is_output and key == "DEFAULT":
                self.take(":=", "':=' after DEFAULT")
                if (nxt := self.peek()) is not None and nxt.up == "NC":  # no change: hold
                    self.take()
                    self.hold(var, nxt.line, "DEFAULT := NC")
                    self.take(";", "';'")
                    continue
                value = self.take(what="the default value")
                v = parse_number(value.text, self.source, value.line, "DEFAULT", special=True)
                if v == v:  # fuzzylite writes nan for "no default"
                    var.default, var.default_line = v, value.line
                if (nxt := self.peek()) is not None and nxt.text == "|":
                    self.take()
                    nc = self.take(what="NC after '|'")
                    if nc.up != "NC":
                        self.fail(nc.line, f"DEFAULT := ... | {nc.text}: expected NC after '|'")
                    self.hold(var, nc.line, f"DEFAULT := {value.text} | NC")
                self.take(";", "';'")
            elif key == "LOCK":
                self.take(":", "':' after LOCK")
                while (nxt := self.peek()) is not None and nxt.text != ";":
                    lock = self.take()
                    if lock.up == "PREVIOUS":
                        self.hold(var, lock.line, "LOCK : PREVIOUS")
                    if lock.up == "RANGE":
                        self.locked.add(low)
                    if lock.up not in ("RANGE", "PREVIOUS", ","):
                        self.fail(lock.line, f"LOCK : {lock.text} (expected RANGE or PREVIOUS)")
                self.take(";", "';'")
            elif key == "ENABLED":
                self.enabled()
            elif is_output and key == "ACCU":
                var.set_method("aggregation", self.accu(), tok.line, self.source)
            else:
                self.fail(tok.line, f"unexpected {tok.text!r} in {start.text} {var.name}")

    def enabled(self) -> None:
        self.take(":", "':' after ENABLED")
        value = self.take(what="TRUE or FALSE")
        if value.up != "TRUE":
            self.fail(value.line, f"ENABLED : {value.text} (only enabled blocks are expressible)")
        self.take(";", "';'")

    def accu(self) -> str:
        self.take(":", "':' after ACCU")
        a = self.take(what="an accumulation method")
        jfl_names = ("BSUM", "NSUM")  # jFuzzyLogic's too: read as fuzzylite's in its FCL only
        if a.up in _FL_ACCU and (a.up not in jfl_names or self.dialect.startswith("fuzzylite")):
            self.accu_given = True
            self.take(";", "';'")
            return _FL_ACCU[a.up]
        if a.up not in _ACCU:
            self.fail(
                a.line,
                f"ACCU : {a.text} has no fuzzytune equivalent (fuzzytune reads "
                f"{', '.join(_ACCU)}; BSUM and NSUM are bounded/normalised sums)",
            )
        if a.up == "SUM":
            self.jfl_signs.append("ACCU : SUM")
        self.accu_given = True
        self.take(";", "';'")
        return _ACCU[a.up]

    def term(self, low: str, var: DraftVariable, is_output: bool) -> None:
        name = self.name("the term's name")
        self.take(":=", "':=' after the term's name")
        check_count(self.source, name.line, "terms in one variable", len(self.raw_terms[low]) + 1,
                    MAX_TERMS)  # fmt: skip
        tok = self.peek()
        spec: tuple
        if tok is not None and tok.text == "(":
            spec = ("points", self.points())
        elif tok is not None and tok.up == "SINGLETONS":
            self.take()
            self.jfl_signs.append("SINGLETONS")
            spec = ("singletons", self.points())
        elif tok is not None and tok.text == "Function":  # fuzzylite's class (jFuzzyLogic:
            # FUNCTION, any case, a linear function): the formula as written
            self.take()
            first = last = self.peek()
            while (nxt := self.peek()) is not None and nxt.text != ";":
                last = self.take()
            if first is None or last is None or first.text == ";":
                self.fail(name.line, f"term {name.text!r}: Function needs a formula")
            spec = ("formula", self.lexed[first.start : last.end].strip())
        elif tok is not None and tok.up == "FUNCTION":
            self.take()
            self.jfl_signs.append("FUNCTION terms")
            start = self.pos
            while (nxt := self.peek()) is not None and nxt.text != ";":
                self.pos += 1
            spec = ("function", start, self.pos)
        elif tok is not None and tok.up in _JFL_TERMS and tok.text != "Cosine":
            # (fuzzylite's class is spelt Cosine; jFuzzyLogic's keyword is any case)
            cls = self.take().up
            self.jfl_signs.append(cls)
            values = [self.number(f"a parameter of {cls}") for _ in range(_JFL_TERMS[cls])]
            spec = ("jfl", cls, values)
        elif tok is not None and re.fullmatch(r"[A-Za-z_]\w*", tok.text):
            cls = self.take().text
            values = []
            while (nxt := self.peek()) is not None and nxt.text != ";":
                values.append(self.number(f"a parameter of {cls}"))
            spec = ("class", cls, values)
        elif tok is not None and re.fullmatch(r"[+-]?[\d.][\d.eE+-]*", tok.text):
            spec = ("singleton", self.number("the singleton's value"))
        else:
            self.fail(name.line, f"term {name.text!r}: expected points (x, mu) ... or a term class")
        self.take(";", "';' after the term")
        if any(n.text.lower() == name.text.lower() for n, _ in self.raw_terms[low]):
            # legal only in fuzzylite's dialect (decided once the whole file is read)
            self.twice.append((name, var.name))
        self.raw_terms[low].append((name, spec))

    def hold(self, var: DraftVariable, line: int, what: str) -> None:
        """``NC`` (no change: IEC 61131-7, fuzzylite's lock-previous): hold_previous."""
        if not var.hold_previous:
            var.hold_previous = True
            self.notes.append(hold_note(var.name, f"line {line}: {what}",
                                        "fuzzylite (IEC 61131-7's NC: no change)"))  # fmt: skip

    def points(self) -> list[tuple[float, float]]:
        points = []
        while (nxt := self.peek()) is not None and nxt.text == "(":
            self.take("(")
            x = self.number("a point's abscissa")
            self.take(",", "',' between a point's abscissa and degree")
            mu = self.number("a point's degree")
            self.take(")", "')' after a point")
            points.append((x, mu))
        return points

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
                table = (_AND | _FL_AND) if key == "ACT" else _DISJ if key == "OR" else _CONJ
                if m.up not in table:
                    self.fail(m.line, f"{tok.text} : {m.text} has no fuzzytune equivalent "
                              f"(expected one of {', '.join(table)})")  # fmt: skip
                if key == "ACT":
                    self.draft.set_method("implication", table[m.up], m.line)
                    self.act_given = True
                else:
                    if key in self.and_or and self.and_or[key][0] != m.up:
                        self.fail(m.line, f"{key} : {m.up} differs from {self.and_or[key][0]} "
                                  f"(line {self.and_or[key][1]}); fuzzytune has one per rule "
                                  "base")  # fmt: skip
                    self.and_or[key] = (m.up, m.line)
                    self.pair = (key, m.up, m.line)
                self.take(";", "';'")
            elif key == "ACCU":
                self.draft.set_method("aggregation", self.accu(), tok.line)
            elif key == "ENABLED":
                self.enabled()
            elif key == "RULE":
                self.rule_stub()
            else:
                self.fail(tok.line, f"unexpected {tok.text!r} in RULEBLOCK")

    def rule_stub(self) -> None:
        """Store the rule's tokens: terms may not all be known yet.

        fuzzylite's FCL exporter ends rules at the line end without ';': a rule then ends
        before the next RULE or END_RULEBLOCK (both keywords, never names).
        """
        start = self.pos - 1
        while (nxt := self.peek()) is not None and nxt.text != ";":
            if nxt.up in ("RULE", "END_RULEBLOCK"):
                self.no_semicolon += 1
                self.rules.append((start, self.pos, False))
                check_count(self.source, nxt.line, "rules", len(self.rules), MAX_RULES)
                return
            self.pos += 1
        self.take(";", "';' at the end of the rule")
        self.rules.append((start, self.pos, True))
        check_count(self.source, self.tokens[start].line, "rules", len(self.rules), MAX_RULES)

    # -- finishing ---------------------------------------------------------------------------
    def first_plateau_mom(self) -> None:
        """fuzzylite 5/6 (C++)'s ``METHOD : MM`` (MeanOfMaximum) is the middle of the FIRST
        maximal plateau: ``mom_first`` (noted); elsewhere MM stays ``mom`` (every maximum)."""
        for var in self.draft.outputs:
            if var.methods.get("defuzzification") != "mom":
                continue
            if not self.dialect.startswith("fuzzylite"):
                self.notes.append(
                    f"{var.name}: METHOD : MM is the mean of every maximum here (MATLAB's "
                    "mom, pyfuzzylite 8); fuzzylite 5/6 (C++) average the first maximal "
                    "plateau only, so they differ where the aggregated set has two "
                    "separate maximal plateaus"
                )
            else:
                var.methods["defuzzification"] = "mom_first"
                self.notes.append(
                    f"{var.name}: METHOD : MM read as {self.dialect} (C++)'s MeanOfMaximum: the "
                    "middle of the first maximal plateau, mom_first (MATLAB and pyfuzzylite 8 "
                    "average every maximum: mom)"
                )

    def decide_dialect(self) -> None:
        """fuzzylite (marked by its exporter's comment), jFuzzyLogic (its own constructs) or
        plain IEC 61131-7, read with jFuzzyLogic's defaults: the standard leaves them to the
        tool, and jFuzzyLogic is the reference implementation most FCL files are run with."""
        if not self.dialect and self.fuzzytune:
            self.dialect = "fuzzytune"
        classes = any(spec[0] in ("class", "formula") for terms in self.raw_terms.values()
                      for _, spec in terms)  # fmt: skip
        if not self.dialect and classes and not self.jfl_signs:
            # fuzzylite 5 writes no header comment; its class-name terms are its extension
            self.dialect = "fuzzylite 5"
            self.notes.append("read as fuzzylite's dialect: class-name terms (its FCL "
                              "extension), no header comment (fuzzylite 5)")  # fmt: skip
        if not self.dialect and self.no_semicolon == len(self.rules) > 0 and not self.jfl_signs:
            # rules ending at the line without ';' are written by fuzzylite's FCL exporter
            # only (every rule so); fuzzylite 6 marks its files with a comment, 5 writes none
            self.dialect = "fuzzylite 5"
            self.notes.append("read as fuzzylite's dialect: no rule ends with ';' (only "
                              "fuzzylite's FCL exporter writes them so), no header comment "
                              "(fuzzylite 5)")  # fmt: skip
        if not self.dialect:
            self.dialect = "jFuzzyLogic" if self.jfl_signs else "IEC 61131-7"
        self.draft.dialect = self.dialect
        self.first_plateau_mom()
        if self.jfl_signs and self.dialect == "jFuzzyLogic":
            seen = ", ".join(dict.fromkeys(self.jfl_signs))
            self.notes.append(f"read as jFuzzyLogic's dialect (it has {seen})")
        for name, var_name in self.twice:
            if not self.dialect.startswith("fuzzylite"):
                self.fail(name.line, f"term {name.text!r} is declared twice in {var_name!r}")
            self.notes.append(
                f"line {name.line}: term {name.text!r} is declared twice in {var_name!r}; "
                "fuzzylite's rules name the first term of a name (Variable::getTerm; its .fld "
                "tables agree), so this one is renamed and no rule names it"
            )
        if self.no_semicolon:
            if not self.dialect.startswith("fuzzylite"):
                start = next(st for st, _, semi in self.rules if not semi)
                self.fail(self.tokens[start].line, "expected ';' at the end of the rule (only "
                          "fuzzylite's FCL exporter ends rules without it)")  # fmt: skip
            self.notes.append(
                f"{self.no_semicolon} rules end without ';' (as fuzzylite's FCL exporter "
                "writes them)"
            )
        fuzzylite = self.dialect.startswith(("fuzzylite", "fuzzytune"))
        tool = self.dialect if fuzzylite else "jFuzzyLogic"
        # AND and OR
        if fuzzylite:
            for key, attr in (("AND", "and_"), ("OR", "or_")):
                if key in self.and_or:
                    op, line = self.and_or[key]
                    self.draft.set_method(attr, (_CONJ if key == "AND" else _DISJ)[op], line)
        elif self.pair is not None:
            key, op, line = self.pair
            if (key, op) not in _JFL_PAIR:
                own = ", ".join(k[1] for k in _JFL_PAIR if k[0] == key)
                self.fail(line, f"{key} : {op} is fuzzylite's keyword; jFuzzyLogic has no such "
                          f"{key} (its own: {own})")  # fmt: skip
            and_, or_ = _JFL_PAIR[(key, op)]
            other = "OR" if key == "AND" else "AND"
            given_other = self.and_or.get(other)
            self.draft.set_method("and_", and_, line)
            self.draft.set_method("or_", or_, line)
            if given_other is None:
                word = next(k[1] for k, v in _JFL_PAIR.items() if k[0] == other
                            and v == (and_, or_))  # fmt: skip
                how = "by De Morgan" if op in ("MIN", "PROD", "MAX", "ASUM") else "(RuleBlock)"
                self.notes.append(
                    f"line {line}: {key} : {op} without {other}: {tool} pairs them {how}, "
                    f"so {other} is {(or_ if other == 'OR' else and_)!r} ({word})"
                )
            elif (and_, or_) != (_CONJ.get(self.and_or.get("AND", ("", 0))[0]),
                                 _DISJ.get(self.and_or.get("OR", ("", 0))[0])):  # fmt: skip
                self.notes.append(
                    f"line {line}: {tool} sets AND and OR together from the last of them "
                    f"({key} : {op}): and = {and_!r}, or = {or_!r}; the other line is overridden"
                )
        else:
            self.notes.append(f"no AND/OR: {tool}'s default and = 'min', or = 'max'")

    def implication(self) -> None:
        """ACT: needed by Mamdani outputs only; the tool's default where absent."""
        if self.act_given:
            return
        fuzzylite = self.dialect.startswith("fuzzylite")
        tool = self.dialect if fuzzylite else "jFuzzyLogic"
        mamdani = [v for v in self.draft.outputs
                   if v.methods.get("defuzzification")
                   not in ("wtaver", "wtsum", "wtaver_fl6", "wtsum_fl6")]  # fmt: skip
        if not mamdani:
            self.notes.append("no ACT: a Takagi-Sugeno or Tsukamoto system does not use an "
                              "implication")  # fmt: skip
            return
        if fuzzylite:
            self.fail(None, f"no ACT (implication) in the RULEBLOCK: {self.dialect} cannot "
                      f"evaluate Mamdani output {mamdani[0].name!r} without it")  # fmt: skip
        self.draft.set_method("implication", "min", None)
        self.notes.append(f"no ACT: {tool}'s default implication 'min' (ACT : MIN)")

    def output_methods(self) -> None:
        """Each output's accumulation and defuzzifier, the tool's defaults where absent."""
        fuzzylite = self.dialect.startswith("fuzzylite")
        tool = self.dialect if fuzzylite else "jFuzzyLogic"
        for low, var in self.vars.items():
            if self.kind[low] != "output":
                continue
            kinds = {"function" if (spec[0] == "class" and spec[1] in ("Constant", "Linear"))
                     or (fuzzylite and spec[0] in ("singleton", "formula")) else spec[0]
                     for _, spec in self.raw_terms[low]}  # fmt: skip
            method = var.methods.get("defuzzification")
            if fuzzylite and method in ("cogs", "cogss") and "function" in kinds:
                # fuzzylite's FCL exporter: COGS = WeightedAverage, COGSS = WeightedSum
                if kinds - {"function"}:
                    self.fail(var.line, f"output {var.name!r}: Constant/Linear terms mixed with "
                              "others")  # fmt: skip
                var.methods["defuzzification"] = "wtaver" if method == "cogs" else "wtsum"
                self.notes.append(f"{var.name}: fuzzylite's METHOD : {method.upper()} is its "
                                  f"{'WeightedAverage' if method == 'cogs' else 'WeightedSum'} "
                                  "(Takagi-Sugeno)")  # fmt: skip
                self.method_line_fix(var)
                continue
            if fuzzylite and method in ("cogs", "cogss") and kinds == {"class"}:
                # fuzzylite's weighted defuzzifiers over membership functions: its Tsukamoto,
                # with fuzzylite 5/6 (C++)'s formulas (its FCL exporter wrote the file)
                base = "wtaver" if method == "cogs" else "wtsum"
                var.methods["defuzzification"] = base + "_fl6"
                self.notes.append(f"{var.name}: fuzzylite's METHOD : {method.upper()} over "
                                  "membership functions is its Tsukamoto, read as "
                                  f"{self.dialect} (C++)'s: {base}_fl6, its formulas for each "
                                  "rule's value (docs/rulefile.md)")  # fmt: skip
                self.method_line_fix(var)
                continue
            if method == "cogss":
                self.fail(var.line, f"output {var.name!r}: METHOD : COGSS (fuzzylite's "
                          "WeightedSum) needs Constant/Linear terms")  # fmt: skip
            if fuzzylite and method == "cogs" and kinds:
                where = var.method_lines.get("defuzzification") or var.line
                self.fail(where, f"output {var.name!r}: fuzzylite's METHOD : COGS "
                          "(WeightedAverage) over these terms (membership functions mixed with "
                          "others) has no fuzzytune meaning")  # fmt: skip
            given = method is not None
            if method is None:
                var.methods["defuzzification"] = method = "centroid"
                self.notes.append(f"{var.name}: no METHOD: {tool}'s default COG (centroid)")
            if "aggregation" not in var.methods and "aggregation" not in self.draft.methods:
                if fuzzylite and method != "cogf":
                    self.fail(var.line, f"output {var.name!r} has no ACCU: {self.dialect} "
                              "cannot aggregate without it")  # fmt: skip
                var.methods["aggregation"] = "sum"
                self.notes.append(
                    f"{var.name}: no ACCU: {tool} accumulates with SUM (RuleBlock.fclTree "
                    "default), aggregation = 'sum'"
                )
            if method == "cogs":
                if kinds - {"singleton", "singletons"}:
                    where = var.method_lines.get("defuzzification") or var.line
                    self.fail(where, f"output {var.name!r}: METHOD : COGS needs singleton "
                              "terms only")  # fmt: skip
                var.methods["defuzzification"] = "centroid"
                self.notes.append(f"{var.name}: COGS over singletons read as centroid of the "
                                  "singleton terms (the same sum(h v) / sum(h))")  # fmt: skip
            elif method == "cogf":
                if kinds - {"function", "singleton"}:
                    self.fail(var.line, f"output {var.name!r}: METHOD : COGF needs FUNCTION "
                              "terms only")  # fmt: skip
                var.methods["defuzzification"] = "wtaver"
            elif kinds & {"singleton", "singletons"} and not kinds - {"singleton", "singletons"}:
                if not fuzzylite:
                    self.fail(var.line, f"output {var.name!r}: singleton terms with METHOD : "
                              f"{_INV_METHOD.get(str(method), str(method)).upper()}"
                              f"{'' if given else ' (the default)'}: jFuzzyLogic cannot "
                              "evaluate that (its continuous defuzzifiers reject discrete terms "
                              "at run time); expected METHOD : COGS")  # fmt: skip
            elif kinds & {"function"}:
                self.fail(var.line, f"output {var.name!r}: FUNCTION terms need METHOD : COGF")
            self.method_line_fix(var)

    def method_line_fix(self, var: DraftVariable) -> None:
        for attr in ("defuzzification", "aggregation"):
            var.method_lines.setdefault(attr, var.line)

    def universe(self, low: str, var: DraftVariable) -> None:
        """A variable without RANGE: the union of its terms' universes, as jFuzzyLogic
        estimates them (Variable.estimateUniverse: gauss mean +- 4 sigma, ...)."""
        lows, highs = [], []
        for _, spec in self.raw_terms[low]:
            if spec[0] in ("points", "singletons"):
                xs = [x for x, _ in spec[1]]
                lows.append(min(xs, default=math.nan))
                highs.append(max(xs, default=math.nan))
            elif spec[0] == "singleton":
                lows.append(spec[1])
                highs.append(spec[1])
            elif spec[0] == "jfl":
                lo_, hi_ = _jfl_universe(spec[1], spec[2])
                lows.append(lo_)
                highs.append(hi_)
        if not lows or not all(math.isfinite(v) for v in lows + highs):
            self.fail(var.line, f"variable {var.name!r} has no RANGE := (LOW .. HIGH) and its "
                      "terms give none")  # fmt: skip
        lo, hi = min(lows), max(highs)
        how = "that of its terms (jFuzzyLogic's estimate)"
        if lo == hi:
            lo, hi = lo - 1.0, hi + 1.0
            how = "its one value +- 1 (a single singleton; COGS does not use the range)"
        var.range = (lo, hi)
        self.notes.append(f"{var.name} has no RANGE: its range is {how}, [{fmt(lo)}, {fmt(hi)}]")

    def not_a_controller(self) -> None:
        """Refuse, saying so, a block with no rules and no output terms: jFuzzyLogic's
        membership-function demos and tests (it only fuzzifies or plots them; with no rule
        and no output term there is nothing to evaluate)."""
        outputs = [(low, v) for low, v in self.vars.items() if self.kind[low] == "output"]
        empty = [v for low, v in outputs if not self.raw_terms[low]]
        if self.rules or (outputs and not empty):
            return
        inputs = len(self.vars) - len(outputs)
        if not outputs:
            what, line = "no VAR_OUTPUT", None
        else:
            what, line = f"output {empty[0].name!r} has no terms", empty[0].line
        self.fail(line, f"not a controller: {inputs} input(s), {what} and no RULEBLOCK rules, "
                  "nothing to evaluate (jFuzzyLogic's membership-function demos are so: it "
                  "only fuzzifies them); expected VAR_OUTPUT terms and rules")  # fmt: skip

    def finish(self) -> RuleBase:
        self.decide_dialect()
        self.not_a_controller()
        functions: list[tuple[str, DraftVariable]] = []
        for low, var in self.vars.items():
            if not self.raw_terms[low] and (self.kind[low] == "output" or low not in self.ranged):
                self.fail(var.line, f"variable {var.name!r} has no terms (FUZZIFY/DEFUZZIFY)")
            if low not in self.ranged:
                if any(spec[0] == "function" for _, spec in self.raw_terms[low]):
                    functions.append((low, var))
                    continue
                self.universe(low, var)
        for low, var in functions:
            self.function_range(low, var)
        for low, var in self.vars.items():
            taken: set[str] = set()
            for name, spec in self.raw_terms[low]:
                tname = identifier(name.text, taken, self.notes, f"term of {var.name}:")
                # the first of a name: fuzzylite (C++, the only FCL writer of its dialect)
                self.terms[low].setdefault(name.text.lower(), tname)
                var.terms.append((self.make_term(tname, spec, var, low, name.line), name.line))
        if not self.draft.inputs or not self.draft.outputs:
            self.fail(None, "the function block needs VAR_INPUT and VAR_OUTPUT variables")
        self.output_methods()
        if any(v.methods.get("defuzzification") not in ("wtaver", "wtsum")
               for v in self.draft.outputs):  # fmt: skip
            self.notes.append(resolution_note(self.dialect))
        self.implication()
        left_to_right = not self.dialect.startswith(("fuzzylite", "fuzzytune"))
        mixed = 0
        for start, _end, semicolon in self.rules:
            self.pos = start
            line = self.tokens[start].line
            rule, was_mixed = self.rule(semicolon, left_to_right)
            mixed += was_mixed
            self.draft.rules.append((rule, line))
        self.chain_stages()
        if mixed:
            self.notes.append(
                f"{mixed} rules mix AND and OR without parentheses: read left to right, as "
                "jFuzzyLogic's grammar does (condition : subcondition ((AND|OR) subcondition)*)"
            )
        self.check_cogf()
        for dv in self.draft.outputs:
            if dv.name.lower() in self.locked:  # LOCK : RANGE on an output (fuzzylite's FCL)
                dm = self.draft.methods.get("defuzzification")
                method = dv.methods.get("defuzzification", dm)
                tool = self.dialect or "the tool"
                note = output_lock_range(dv, self.draft.inputs, method, self.source, dv.line, tool)
                self.notes.append(note)
        unclipped = [v.name for low, v in self.vars.items()
                     if self.kind[low] == "input" and low not in self.locked]  # fmt: skip
        if unclipped and self.dialect != "fuzzytune":
            tool = "fuzzylite (no LOCK : RANGE)" if self.dialect.startswith("fuzzylite") else (
                "jFuzzyLogic (with a warning)")  # fmt: skip
            self.notes.append(
                f"inputs {', '.join(unclipped)}: {tool} evaluates values outside the range as "
                "they are; fuzzytune clips them (out_of_range = clip); inside the range the two "
                "agree"
            )
        return self.draft.build()

    def chain_stages(self) -> None:
        """Rules that test outputs: the tools that write them (fuzzylite) fire a block's
        rules in order, each seeing the rules before it; the stages say the same."""
        rules = [r for r, _ in self.draft.rules]
        outputs = [v.name for v in self.draft.outputs]
        unfed = unfed_output(rules, outputs)
        if unfed is not None:
            k, name = unfed
            self.fail(self.draft.rules[k][1], f"{name!r} is an output variable, expected input "
                      "(or an output that a rule before this one concludes: a chained "
                      "system)")  # fmt: skip
        staged = assign_stages(rules, outputs)
        if staged != rules:
            self.draft.rules = [(r, no) for r, (_, no) in zip(staged, self.draft.rules)]
            self.notes.append(
                f"rules test outputs (a chained system): {self.dialect or 'the tool'} fires "
                "them in order, each seeing the degrees the rules before it gave; read as "
                f"{staged[-1].stage + 1} stages (rules.list stage = N) with the same meaning"
            )

    def check_cogf(self) -> None:
        """COGF (jFuzzyLogic) accumulates the rules' degrees per function VALUE (its
        DefuzzifierDiscrete is a map from the value to the accumulated degree), then takes
        the weighted average over the values: Sugeno's weighted average when the accumulation
        is SUM or no function is concluded by several rules. With ACCU MAX, rules concluding
        the same function (one term, or terms with the same function) count once, with the
        largest degree: read exactly as one rule whose condition is theirs joined by OR, when
        OR is MAX and their weights are equal (:meth:`merge_cogf`). Different functions that
        happen to take the same value at a point are not merged (a set of measure zero)."""
        for var in self.draft.outputs:
            if var.methods.get("defuzzification") not in ("wtaver", "wtsum"):
                continue
            agg = var.methods.get("aggregation", self.draft.methods.get("aggregation"))
            if agg in (None, "sum"):
                continue
            terms = {t.name: t for t, _ in var.terms}
            key = {n: (t.kind, tuple(sorted(t.params.items())), t.coefficients)
                   for n, t in terms.items()}  # fmt: skip
            groups: dict[object, list[int]] = {}
            for k, (rule, _) in enumerate(self.draft.rules):
                for out, term in rule.consequents:
                    if out == var.name:
                        groups.setdefault(key[term], []).append(k)
            many = [g for g in groups.values() if len(g) > 1]
            if many:
                self.merge_cogf(var, str(agg), many)
            var.methods.pop("aggregation", None)

    def merge_cogf(self, var: DraftVariable, agg: str, many: list[list[int]]) -> None:
        """Rewrite, for ``var``, each group of rules concluding one function as one rule: its
        condition the OR (MAX) of theirs, their common weight, the group's first term."""
        rules = self.draft.rules
        first = rules[many[0][0]]
        names = sorted({t for k in many[0] for o, t in rules[k][0].consequents if o == var.name})
        what = (f"term {names[0]!r}" if len(names) == 1 else
                f"terms {', '.join(map(repr, names))} (the same function)")  # fmt: skip
        head = (f"output {var.name!r}: METHOD : COGF with ACCU {agg.upper()} and {what} "
                f"concluded by several rules (line {first[1]}, ...): {self.dialect} takes the "
                "largest of their degrees")  # fmt: skip
        if agg != "max":
            self.fail(var.line, f"{head}; fuzzytune has that only for ACCU MAX")
        if self.draft.methods.get("or_", "max") != "max":
            self.fail(var.line, f"{head}, which is their OR only when OR is MAX; this rule "
                      f"block's OR is {self.draft.methods['or_']!r}")  # fmt: skip
        for group in many:
            if len({rules[k][0].weight for k in group}) > 1:
                self.fail(rules[group[0]][1], f"{head}; rules of different WITH weights "
                          "have no fuzzytune equivalent")  # fmt: skip
            if any(rules[k][0].stage for k in group):
                self.fail(rules[group[0]][1], f"{head}, in a chained system")
        merged: dict[int, list[int]] = {g[0]: g for g in many}
        dropped = {k for g in many for k in g[1:]}
        out: list[tuple[Rule, int | None]] = []
        for k, (rule, line) in enumerate(rules):
            mine = [(o, t) for o, t in rule.consequents if o == var.name]
            rest = tuple((o, t) for o, t in rule.consequents if o != var.name)
            if k in merged:
                group = merged[k]
                cond = Or(tuple(rules[j][0].antecedent for j in group))
                labels = ", ".join(rules[j][0].label or str(j + 1) for j in group)
                out.append((Rule(cond, tuple(mine), rule.weight, f"{var.name}: {labels} "
                                 "(merged: COGF with ACCU MAX)", stage=0), line))  # fmt: skip
                if rest:
                    out.append((Rule(rule.antecedent, rest, rule.weight, rule.label), line))
            elif k in dropped:
                if rest:
                    out.append((Rule(rule.antecedent, rest, rule.weight, rule.label), line))
            else:
                out.append((rule, line))
        self.draft.rules = out
        self.notes.append(
            f"{var.name}: COGF with ACCU MAX: {self.dialect} counts rules concluding the same "
            f"function once, with the largest degree; read as {len(many)} rule(s) whose "
            f"condition is theirs joined by OR (MAX), {sum(map(len, many))} rules in all"
        )

    def function_range(self, low: str, var: DraftVariable) -> None:
        """An output of FUNCTION terms without RANGE: the values the functions take over the
        inputs' ranges (a linear function's extremes are at the corners)."""
        import itertools

        lo, hi = math.inf, -math.inf
        ranges = [v.range for v in self.draft.inputs]
        for name, spec in self.raw_terms[low]:
            coef = self.linear(spec, name)
            for corner in itertools.product(*ranges):
                z = sum(c * x for c, x in zip(coef, corner)) + coef[-1]
                lo, hi = min(lo, z), max(hi, z)
        if var.default is not None:
            lo, hi = min(lo, var.default), max(hi, var.default)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            self.fail(var.line, f"output {var.name!r} has no RANGE and its functions give none")
        if lo == hi:
            lo, hi = lo - 1.0, hi + 1.0
        var.range = (lo, hi)
        self.notes.append(
            f"{var.name} has no RANGE: its range is that of its functions over the inputs' "
            f"ranges (and its DEFAULT), [{fmt(lo)}, {fmt(hi)}]"
        )

    def linear(self, spec: tuple, name: _Tok) -> list[float]:
        """A FUNCTION term's coefficients (one per input, then the constant), or refuse."""
        if spec[0] == "singleton":
            return [0.0] * len(self.draft.inputs) + [spec[1]]
        saved = self.pos
        self.pos, end = spec[1], spec[2]
        inputs = {v.name.lower(): i for i, v in enumerate(self.draft.inputs)}
        lows = {low: inputs[var.name.lower()] for low, var in self.vars.items()
                if self.kind[low] == "input"}  # fmt: skip
        n = len(self.draft.inputs)
        where = f"term {name.text!r}"

        def fail_nonlinear(tok: _Tok | None) -> NoReturn:
            self.fail(tok.line if tok else name.line, f"{where}: FUNCTION "
                      f"{'is empty' if tok is None else repr(tok.text) + ' is not linear'}: "
                      "fuzzytune reads linear functions of the inputs (Takagi-Sugeno)")  # fmt: skip

        def at_end() -> bool:
            return self.pos >= end

        def atom(depth: int) -> list[float]:
            if depth > MAX_NESTING:
                self.fail(name.line, f"{where}: FUNCTION nested more than {MAX_NESTING} levels")
            tok = None if at_end() else self.take()
            if tok is None:
                fail_nonlinear(None)
            if tok.text == "(":
                v = expr(depth + 1)
                if at_end() or self.take().text != ")":
                    fail_nonlinear(tok)
                return v
            if tok.text in ("-", "+"):
                v = atom(depth + 1)
                return [-c for c in v] if tok.text == "-" else v
            if tok.text.lower() in lows:
                v = [0.0] * (n + 1)
                v[lows[tok.text.lower()]] = 1.0
                return v
            if re.fullmatch(r"[+-]?[\d.][\d.eE+-]*", tok.text):
                return [0.0] * n + [parse_number(tok.text, self.source, tok.line, where)]
            fail_nonlinear(tok)

        def product(depth: int) -> list[float]:
            v = atom(depth)
            while not at_end() and self.tokens[self.pos].text in ("*", "/"):
                op = self.take()
                w = atom(depth)
                v_const = not any(v[:n])
                w_const = not any(w[:n])
                if op.text == "*" and v_const:
                    v = [v[-1] * c for c in w]
                elif op.text == "*" and w_const:
                    v = [c * w[-1] for c in v]
                elif op.text == "/" and w_const and w[-1] != 0:
                    v = [c / w[-1] for c in v]
                else:
                    fail_nonlinear(op)
            return v

        def expr(depth: int) -> list[float]:
            v = product(depth)
            while not at_end():
                tok = self.tokens[self.pos]
                if tok.text in ("+", "-"):
                    self.take()
                    w = product(depth)
                    sign = 1.0 if tok.text == "+" else -1.0
                elif re.fullmatch(r"[+-][\d.][\d.eE+-]*", tok.text):
                    w = product(depth)  # "x -5": the sign belongs to the number
                    sign = 1.0
                else:
                    break
                v = [a + sign * b for a, b in zip(v, w)]
            return v

        coef = expr(0)
        if not at_end():
            fail_nonlinear(self.tokens[self.pos])
        self.pos = saved
        return coef

    def make_term(self, tname: str, spec: tuple, var: DraftVariable, low: str, line: int) -> Term:
        is_output = self.kind[low] == "output"
        where = f"term {tname!r}"
        if spec[0] == "points":
            return self.points_term(tname, spec[1], var.range, line)
        if spec[0] == "singleton" and is_output and self.dialect.startswith("fuzzylite"):
            return Term(tname, "constant", {"value": spec[1]})  # fuzzylite's Constant
        if spec[0] in ("singleton", "singletons"):
            if spec[0] == "singletons":
                pts = spec[1]
                if len(pts) != 1 or pts[0][1] != 1.0:
                    self.fail(line, f"{where}: SINGLETONS with {len(pts)} points or a degree "
                              "other than 1 has no fuzzytune kind (one singleton of degree 1 "
                              "per term)")  # fmt: skip
                value = pts[0][0]
            else:
                value = spec[1]
            if not is_output:
                self.fail(line, f"{where}: a singleton on an input has no fuzzytune kind")
            return Term(tname, "singleton", {"value": value})
        if spec[0] == "formula":  # fuzzylite's Function: a Takagi-Sugeno value on an output
            if not is_output:
                return Term(tname, "function", {}, formula=spec[1])  # a membership of x
            self.notes.append(formula_note(var.name, tname, spec[1]))
            return Term(tname, "formula", {}, formula=spec[1])
        if spec[0] == "function":
            if not is_output:
                self.fail(line, f"{where}: FUNCTION terms are Takagi-Sugeno outputs")
            coef = self.linear(spec, _Tok(tname, line))
            if not any(coef[:-1]):
                return Term(tname, "constant", {"value": coef[-1]})
            return Term(tname, "linear", {}, coefficients=tuple(coef))
        if spec[0] == "jfl":
            return self.jfl_term(tname, spec[1], spec[2], var.range, line)
        if spec[1] in ("Constant", "Linear"):
            if not is_output:
                self.fail(line, f"{where}: {spec[1]} is a Takagi-Sugeno output term")
            values = spec[2]
            if spec[1] == "Constant":
                if len(values) != 1:
                    self.fail(line, f"{where}: Constant takes 1 parameter, got {len(values)}")
                return Term(tname, "constant", {"value": values[0]})
            n_in = len(self.draft.inputs)
            if len(values) != n_in + 1:
                self.fail(line, f"{where}: Linear takes one coefficient per input and the "
                          f"constant ({n_in + 1}), got {len(values)}")  # fmt: skip
            return Term(tname, "linear", {}, coefficients=tuple(values))
        return fl_term(spec[1], spec[2], tname, var.range, self.source, line, self.notes)

    def jfl_term(self, name: str, cls: str, v: list[float], rng: tuple[float, float],
                 line: int) -> Term:  # fmt: skip
        where = f"term {name!r}"
        if cls == "TRIAN":
            return Term(name, "tri", dict(zip("abc", v)))
        if cls == "TRAPE":
            return Term(name, "trap", dict(zip("abcd", v)))
        if cls == "GAUSS":
            return Term(name, "gauss", {"mean": v[0], "sigma": v[1]})
        if cls == "GAUSS2":
            if v[0] > v[2]:
                self.fail(line, f"{where}: GAUSS2 with mean {fmt(v[0])} > mean2 {fmt(v[2])}: "
                          "jFuzzyLogic's shape differs from MATLAB's gauss2mf there")  # fmt: skip
            return Term(name, "gauss2", {"mean1": v[0], "sigma1": v[1], "mean2": v[2],
                                         "sigma2": v[3]})  # fmt: skip
        if cls == "GBELL":
            return Term(name, "gbell", {"width": v[0], "slope": v[1], "center": v[2]})
        if cls == "SIGM":
            return Term(name, "sigmoid", {"center": v[1], "slope": v[0]})
        if cls == "DSIGM":
            a1, c1, a2, c2 = v
            # jFuzzyLogic: max(s1 - s2, 0); fuzzytune: |s1 - s2|. Equal where s1 >= s2, i.e.
            # where a1 (x - c1) >= a2 (x - c2): linear in x, so checked at the range's ends.
            if all(a1 * (x - c1) >= a2 * (x - c2) for x in rng):
                return Term(name, "dsigmoid", {"center1": c1, "slope1": a1, "center2": c2,
                                               "slope2": a2})  # fmt: skip
            self.fail(line, f"{where}: DSIGM {' '.join(fmt(x) for x in v)} is negative "
                      "somewhere on the range, where jFuzzyLogic clips it to 0 and fuzzytune's "
                      "dsigmoid takes |s1 - s2|")  # fmt: skip
        self.fail(line, f"{where}: jFuzzyLogic {cls} has no fuzzytune membership kind")

    def points_term(self, name: str, points: list, rng: tuple[float, float], line: int) -> Term:
        where = f"term {name!r}"
        if not points:
            self.fail(line, f"{where}: no points")
        xs = [x for x, _ in points]
        if any(b < a for a, b in zip(xs, xs[1:])):
            self.fail(line, f"{where}: point abscissas must not decrease")
        mus = [mu for _, mu in points]
        if any(not 0.0 <= mu <= 1.0 for mu in mus):
            self.fail(line, f"{where}: degrees must lie in [0, 1]")
        shape = "".join("1" if mu == 1.0 else "0" if mu == 0.0 else "x" for mu in mus)
        m = re.fullmatch(r"(0*)(1+)(0*)", shape)
        strictly = all(b > a for a, b in zip(xs, xs[1:]))
        if not m or not strictly or len(points) == 1:
            return Term(name, "pwl", {}, points=tuple((float(x), float(y)) for x, y in points))
        first, last = m.start(2), m.end(2) - 1
        b, c = xs[first], xs[last]
        a = xs[first - 1] if m.group(1) else min(b, rng[0])
        if not m.group(1):
            b = a
        d = xs[last + 1] if m.group(3) else max(c, rng[1])
        if not m.group(3):
            c = d
        if len(m.group(1)) > 1 or len(m.group(3)) > 1:
            return Term(name, "pwl", {}, points=tuple((float(x), float(y)) for x, y in points))
        if b == c:
            return Term(name, "tri", {"a": a, "b": b, "c": d})
        return Term(name, "trap", {"a": a, "b": b, "c": c, "d": d})

    def rule(self, semicolon: bool, left_to_right: bool) -> tuple[Rule, bool]:
        self.take("RULE")
        start_line = self.tokens[self.pos - 1].line
        if (nxt := self.peek()) is not None and nxt.text != ":":
            self.take(what="the rule's number")
        self.take(":", "':' after RULE n")
        self.take("IF", "'IF'")
        depth = 0
        mixed = False
        # nesting is checked before parsing (no recursion deeper than MAX_NESTING)
        i, level, run = self.pos, 0, 0
        while i < len(self.tokens) and self.tokens[i].up not in ("THEN", ";", "RULE"):
            t = self.tokens[i].up
            level += (t == "(") - (t == ")")
            run = run + 1 if t == "NOT" else (run if t == "(" else 0)
            if level + run > MAX_NESTING:
                self.fail(self.tokens[i].line, f"rule nested more than {MAX_NESTING} levels "
                          "deep (parentheses and NOTs); expected a flatter rule")  # fmt: skip
            i += 1

        def primary() -> Expr:
            nonlocal depth
            tok = self.peek()
            if tok is not None and tok.up == "NOT":
                self.take()
                return Not(primary())
            if tok is not None and tok.text == "(":
                self.take()
                e = condition()
                self.take(")", "')' to close '('")
                return e
            var, term, neg = proposition("input")
            return Not(Is(var, term)) if neg else Is(var, term)

        def proposition(kind: str) -> tuple[str, str, bool]:
            # a condition may test an output too (a chained system: fuzzylite's FCL)
            low, var, _ = self.variable(f"an {kind} variable", kind, or_output=kind == "input")
            self.take("IS", "'IS'")
            neg = False
            tok = self.peek()
            if tok is not None and tok.up == "NOT":
                if kind == "output":
                    self.fail(tok.line, "a negated consequent ('THEN y IS NOT t') is refused")
                self.take()
                neg = True
            t = self.name("a term")
            hedges: list[str] = []  # fuzzylite's FCL writes its hedges as in FLL
            while t.text.lower() in FL_HEDGES and t.text.lower() not in self.terms[low]:
                if kind == "output":  # fuzzylite's: they act on the rule's degree (Rule.hedges)
                    if t.text.lower() == "not":
                        self.fail(t.line, "a negated consequent ('THEN y IS NOT t') is refused")
                    hedges.append(t.text.lower())
                    t = self.name("a term")
                    continue
                if self.kind[low] == "output":
                    self.fail(t.line, f"hedges on output {var.name!r} in a condition are not "
                              "read")  # fmt: skip
                hedges.append(t.text.lower())
                if hedges[-1] == "any":
                    break
                t = self.name("a term")
            if kind == "output":
                conclusion_hedges.append(tuple(hedges))
                if t.text.lower() not in self.terms[low]:
                    self.fail(t.line, f"{t.text!r} is not a term of {var.name!r}")
                return var.name, self.terms[low][t.text.lower()], neg
            if hedges:
                name = t.text.lower() if hedges[-1] != "any" else ""
                if name and name not in self.terms[low]:
                    self.fail(t.line, f"{t.text!r} is not a term of {var.name!r}")
                base = self.terms[low][name] if name else ""
                lead = 0  # leading nots are fuzzytune's not
                while lead < len(hedges) and hedges[lead] == "not":
                    lead += 1
                if lead == len(hedges):
                    return var.name, base, neg ^ (lead % 2 == 1)
                derived = hedged_term(var, base, hedges[lead:], self.notes, t.line)
                return var.name, derived, neg ^ (lead % 2 == 1)
            if t.text.lower() not in self.terms[low]:
                if kind == "input" and self.kind[low] == "output":  # not a chained rule
                    self.fail(t.line, f"{var.name!r} is an output variable, expected input "
                              f"({t.text!r} is not one of its terms either)")  # fmt: skip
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

        def sequence() -> Expr:
            """jFuzzyLogic: AND and OR bind alike, left to right."""
            nonlocal mixed
            e = primary()
            ops: set[str] = set()
            while (nxt := self.peek()) is not None and nxt.up in ("AND", "OR"):
                op = self.take().up
                ops.add(op)
                right = primary()
                cls = And if op == "AND" else Or
                if isinstance(e, cls) and len(ops) == 1:
                    e = cls((*e.items, right))
                else:
                    e = cls((e, right))
            if len(ops) > 1:
                mixed = True
            return e

        def condition() -> Expr:
            return sequence() if left_to_right else disjunction()

        antecedent = condition()
        self.take("THEN", "'THEN' after the condition")
        consequents = []
        conclusion_hedges: list[tuple[str, ...]] = []
        while True:
            var, term, _ = proposition("output")
            consequents.append((var, term))
            nxt = self.peek()
            # ',' (IEC) or 'and' (fuzzylite's exporter) between conclusions
            if nxt is None or (nxt.text != "," and nxt.up != "AND"):
                break
            self.take()
        weight = 1.0
        if (nxt := self.peek()) is not None and nxt.up == "WITH":
            self.take()
            weight = self.number("the rule's weight")
        if semicolon:
            self.take(";", "';' at the end of the rule")
        elif (nxt := self.peek()) is not None and nxt.up not in ("RULE", "END_RULEBLOCK"):
            self.fail(nxt.line, f"unexpected {nxt.text!r} in rule (line {start_line})")
        hedges = tuple(conclusion_hedges) if any(conclusion_hedges) else ()
        if hedges and not any("hedges on conclusions" in n for n in self.notes):
            self.notes.append(f"line {start_line}: hedges on conclusions act on the rule's "
                              "degree, conclusion after conclusion, as fuzzylite's "
                              "Consequent.modify (docs/rulefile.md)")  # fmt: skip
        return Rule(antecedent, tuple(consequents), weight, hedges=hedges), mixed


def _jfl_universe(cls: str, v: list[float]) -> tuple[float, float]:
    """jFuzzyLogic's estimateUniverse of one term (MembershipFunction*.java)."""
    if cls == "TRIAN":
        return v[0], v[2]
    if cls == "TRAPE":
        return v[0], v[3]
    if cls == "GAUSS":
        return v[0] - 4.0 * v[1], v[0] + 4.0 * v[1]
    if cls == "GAUSS2":
        return v[0] - 4.0 * v[1], v[2] + 4.0 * v[3]
    if cls == "GBELL":
        delta = 999.0 ** (1.0 / (2.0 * v[1])) * v[0] if v[1] else math.inf
        return v[2] - delta, v[2] + delta
    if cls == "SIGM":
        half = 9.0 / abs(v[0]) if v[0] else math.inf
        return v[1] - half, v[1] + half
    if cls == "DSIGM":
        h1 = 9.0 / abs(v[0]) if v[0] else math.inf
        h2 = 9.0 / abs(v[2]) if v[2] else math.inf
        return min(v[1] - h1, v[3] - h2), max(v[1] + h1, v[3] + h2)
    if cls == "COSINE":
        return v[1] - v[0], v[1] + v[0]
    return math.nan, math.nan


def _parse(text: str, source: str, block: str | None = None) -> tuple[RuleBase, list[str], str]:
    reader = _Reader(text, source, block)
    rb = reader.run()
    return rb, reader.notes, reader.dialect


def loads_fcl(text: str, source: str = "<string>", block: str | None = None) -> RuleBase:
    """Read FCL text as a validated rule base (``InterchangeError``: one line, file:line).

    ``block`` names the FUNCTION_BLOCK to read; it is required when the text holds several
    (each is its own system: without a name they are refused, listed by name).
    """
    return _parse(text, source, block)[0]


def _read(
    path: str | os.PathLike[str], block: str | None = None
) -> tuple[RuleBase, list[str], str]:
    return parse_file(path, "FCL file", lambda text, source: _parse(text, source, block))


def load_fcl(path: str | os.PathLike[str], block: str | None = None) -> RuleBase:
    """Read an ``.fcl`` file as a validated rule base (``block``: as :func:`loads_fcl`)."""
    return _read(path, block)[0]


def fcl_blocks(path: str | os.PathLike[str]) -> list[str]:
    """The names of the FUNCTION_BLOCKs in an ``.fcl`` file, in file order (``""`` for an
    unnamed one); read without checking the blocks themselves."""
    source = os.fspath(path)
    text, _notes = read_source(path, "FCL file")
    return [name for name, _i, _line in _Reader(text, source).blocks()]


def fcl_to_toml(path: str | os.PathLike[str], block: str | None = None) -> str:
    """An ``.fcl`` file as rule-file (TOML) text with header comments on its origin
    (``block``: as :func:`loads_fcl`)."""
    rb, notes, dialect = _read(path, block)
    return to_toml(rb, notes, "IEC 61131-7 FCL", dialect)


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------

_INV_AND = {"min": "MIN", "prod": "PROD"} | {v: k for k, v in _FL_AND.items()}
_INV_OR = {"max": "MAX", "probor": "ASUM"} | {v: k for k, v in _FL_OR.items()}
_INV_ACCU = {"max": "MAX", "probor": "ASUM"}
_INV_METHOD = {v: k for k, v in _METHOD.items()}


def _points(term: Term, rng: tuple[float, float], src: str, where: str) -> str:
    p = term.params
    if term.kind == "pwl":
        corners = list(term.points)
        for (x0, _), (x1, _) in zip(corners, corners[1:]):
            if x0 == x1 and rng[0] < x0 < rng[1]:
                refuse(src, None, f"{where}: a vertical step inside the range (x = {fmt(x0)}) "
                       "has no unambiguous FCL point list")  # fmt: skip
        return " ".join(f"({fmt(x)}, {fmt(mu)})" for x, mu in corners)
    if term.kind == "tri":
        a, b, c, d = p["a"], p["b"], p["b"], p["c"]
    elif term.kind == "trap":
        a, b, c, d = p["a"], p["b"], p["c"], p["d"]
    else:
        refuse(src, None, f"{where}: {term.kind} is not piecewise linear; IEC 61131-7 terms "
               "are point lists (only tri, trap and pwl are exact; see "
               "approximate_terms)")  # fmt: skip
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


#: Points per term on which an approximation's error is measured (besides its own corners).
APPROX_CHECK_POINTS = 20_001
_EXACT_KINDS = ("tri", "trap", "pwl", "singleton")


def approximate_term(term: Term, rng: tuple[float, float], tol: float) -> tuple[Term, float]:
    """A ``pwl`` within ``tol`` (in degrees) of ``term`` on ``rng``, and its measured error.

    The range is bisected where the chord misses the function by more than ``tol / 2`` at
    the interval's midpoint and quarter points, then the worst error is measured on
    :data:`APPROX_CHECK_POINTS` evenly spaced points plus the kind's peak; intervals are
    refined until that measured error is at most ``tol``. Outside the range the pwl is
    constant, which is all FCL can say (inputs are clipped to the range anyway).
    """
    import numpy as np

    from fuzzytune.rulebase.mf_kinds import evaluate_term, term_peak

    lo, hi = rng

    def f(x: np.ndarray) -> np.ndarray:
        return np.asarray(evaluate_term(term, x), dtype=float)

    xs = [lo, hi]
    peak = term_peak(term)
    if math.isfinite(peak) and lo < peak < hi:
        xs.insert(1, peak)
    check = np.linspace(lo, hi, APPROX_CHECK_POINTS)
    if math.isfinite(peak) and lo <= peak <= hi:
        check = np.sort(np.append(check, peak))
    truth = f(check)
    for _ in range(60):
        knots = np.array(xs)
        approx = np.interp(check, knots, f(knots))
        err = np.abs(approx - truth)
        worst = float(err.max())
        if worst <= tol:
            break
        # split every interval holding a check point above the tolerance
        bad = check[err > tol]
        idx = np.unique(np.searchsorted(knots, bad, side="right") - 1)
        idx = idx[(idx >= 0) & (idx < len(knots) - 1)]
        mids = (knots[idx] + knots[idx + 1]) / 2.0
        xs = sorted(set(xs) | {float(m) for m in mids})
        if len(xs) > 100_000:
            break
    knots = np.array(xs)
    ys = np.clip(f(knots), 0.0, 1.0)
    worst = float(np.abs(np.interp(check, knots, ys) - truth).max())
    points = tuple((float(x), float(y)) for x, y in zip(knots, ys))
    return Term(term.name, "pwl", {}, points=points), worst


def dumps_fcl(rb: RuleBase, *, approximate_terms: float | None = None) -> str:
    """Write a rule base as an IEC 61131-7 function block with the same meaning.

    Parameters
    ----------
    rb : RuleBase
        The rule base.
    approximate_terms : float, optional
        Opt-in: write every term that is not piecewise linear (gauss, gbell, sigmoid...) as
        a point list within this tolerance (membership degrees, e.g. ``1e-3``). The worst
        error measured over all approximated terms is written into the file's header. Without
        it such terms are refused.

    Raises ``InterchangeError`` (one line) for what FCL cannot express: ``sum`` or ``min``
    accumulation, outputs with different accumulations, non-piecewise-linear terms (unless
    approximated), Takagi-Sugeno outputs, vertical edges inside a range, names that are FCL
    keywords or differ only by case, ``out_of_range = "error"``, ``not`` over and/or whose
    operators are not a De Morgan pair.
    """
    src = simple_name(rb.source or rb.name)
    m = rb.methods
    if approximate_terms is not None and not (
        isinstance(approximate_terms, float | int)
        and not isinstance(approximate_terms, bool)
        and 0 < approximate_terms < 1
    ):
        refuse(src, None, f"approximate_terms = {approximate_terms!r}: expected a tolerance "
               "in membership degrees, 0 < TOL < 1")  # fmt: skip
    for var in rb.outputs:
        if var.output_type == "mamdani" and rb.methods_for(var.name).defuzzification in (
            "wtaver",
            "wtsum",
            "wtaver_fl6",
            "wtsum_fl6",
        ):
            refuse(src, None, f"outputs.{var.name}: a Tsukamoto output cannot be written as "
                   "FCL (fuzzylite's COGS over membership functions means its own C++ "
                   "formulas; IEC 61131-7 has no Tsukamoto)")  # fmt: skip
    sugeno = [v.name for v in rb.outputs if rb.methods_for(v.name).defuzzification == "wtaver"]
    aggs = {rb.methods_for(v.name).aggregation for v in rb.outputs if v.name not in sugeno}
    if sugeno and aggs - {"sum"}:
        refuse(src, None, f"outputs.{sugeno[0]}: a Takagi-Sugeno output is written as "
               "jFuzzyLogic's COGF, which needs ACCU : SUM, but the other outputs aggregate "
               f"with {', '.join(sorted(aggs))}")  # fmt: skip
    if sugeno and not aggs:
        aggs = {"sum"}  # COGF with SUM is the weighted average of the rules' values
    if len(aggs) > 1:
        refuse(src, None, f"outputs aggregate differently ({', '.join(sorted(aggs))}); an FCL "
               "RULEBLOCK has one ACCU")  # fmt: skip
    agg = aggs.pop() if aggs else m.aggregation
    accu = {**_INV_ACCU, "sum": "SUM"} if sugeno else _INV_ACCU
    if agg not in accu:
        refuse(src, None, f"methods.aggregation = {agg!r} cannot be written as FCL (FCL "
               f"expresses {', '.join(_INV_ACCU)}; docs/interchange.md)")  # fmt: skip
    check_methods(rb, {"out_of_range": ("clip",)}, "FCL")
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
    worst = 0.0
    approximated: list[str] = []

    def term_text(var_path: str, var, term: Term) -> str:
        nonlocal worst
        where = f"{var_path}.terms.{term.name}"
        if term.kind == "singleton":
            return fmt(term.params["value"])
        if term.kind == "formula":
            refuse(src, None, f"{where}: a formula term (a Takagi-Sugeno value that is a "
                   "formula) has no IEC 61131-7 form here (FUNCTION is read and written as a "
                   "linear function of the inputs); use FLL (Function)")  # fmt: skip
        if term.kind in ("constant", "linear"):
            if rb.methods_for(var.name).defuzzification != "wtaver":
                refuse(src, None, f"{where}: a Takagi-Sugeno {term.kind} term is written as "
                       "jFuzzyLogic's FUNCTION with COGF, a weighted average; wtsum has no "
                       "FCL form")  # fmt: skip
            if term.kind == "constant":
                return f"FUNCTION {fmt(term.params['value'])}"
            parts = [f"{fmt(c)} * {v.name}" for c, v in zip(term.coefficients, rb.inputs)]
            return "FUNCTION " + " + ".join([*parts, fmt(term.coefficients[-1])])
        if term.kind not in _EXACT_KINDS and approximate_terms is not None:
            term, err = approximate_term(term, var.range, float(approximate_terms))
            worst = max(worst, err)
            approximated.append(where)
        return _points(term, var.range, src, where)

    block = re.sub(r"[^A-Za-z0-9_]", "_", rb.name) or "fuzzytune"
    if block[0].isdigit() or block.lower() in KEYWORDS:
        block = "fb_" + block
    body = ["VAR_INPUT"]
    body += [f"    {v.name} : REAL;" for v in rb.inputs]
    body += ["END_VAR", "", "VAR_OUTPUT"]
    body += [f"    {v.name} : REAL;" for v in rb.outputs]
    body += ["END_VAR", ""]
    for var in rb.inputs:
        body.append(f"FUZZIFY {var.name}")
        for term in var.terms:
            if term.kind == "singleton":
                refuse(src, None, f"inputs.{var.name}.terms.{term.name}: a singleton input term")
            body.append(f"    TERM {term.name} := {term_text(f'inputs.{var.name}', var, term)};")
        body += [f"    RANGE := ({fmt(var.range[0])} .. {fmt(var.range[1])});", "END_FUZZIFY", ""]
    for var in rb.outputs:
        om = rb.methods_for(var.name)
        body.append(f"DEFUZZIFY {var.name}")
        for term in var.terms:
            body.append(f"    TERM {term.name} := {term_text(f'outputs.{var.name}', var, term)};")
        singletons = bool(var.terms) and all(t.kind == "singleton" for t in var.terms)
        if var.name in sugeno:
            method = "COGF"
        elif singletons and om.defuzzification == "centroid":
            method = "COGS"
        elif singletons or om.defuzzification not in _INV_METHOD:
            refuse(src, None, f"outputs.{var.name}: defuzzification {om.defuzzification!r} "
                   f"{'of singletons ' if singletons else ''}cannot be written as FCL (COG, "
                   "COA, MM, LM, RM; COGS for singletons with centroid)")  # fmt: skip
        else:
            method = _INV_METHOD[om.defuzzification]
        body.append(f"    METHOD : {method};")
        if var.hold_previous:  # IEC 61131-7's NC (no change): keep the previous value
            default = "" if var.default is None else f"{fmt(var.default)} | "
            body.append(f"    DEFAULT := {default}NC;")
        elif var.default is not None:
            body.append(f"    DEFAULT := {fmt(var.default)};")
        body += [
            f"    RANGE := ({fmt(var.range[0])} .. {fmt(var.range[1])});",
            "END_DEFUZZIFY",
            "",
        ]
    body += [
        "RULEBLOCK rules",
        f"    AND : {_INV_AND[m.and_]};",
        f"    OR : {_INV_OR[m.or_]};",
        f"    ACT : {_INV_AND[m.implication]};",
        f"    ACCU : {accu[agg]};",
    ]
    # a chained rule base in stage order: readers fire the rules in order (exact: rulebase.chain)
    for k, rule in enumerate(in_stage_order(rb.rules, [r.stage for r in rb.rules]), start=1):
        expr = push_negations(rule.antecedent, m.and_, m.or_, src, rule.label or f"rule {k}")
        if rule.hedges:
            refuse(src, None, f"{rule.label or f'rule {k}'}: hedges on a conclusion cannot be "
                   "written as FCL (IEC 61131-7 has none; fuzzylite's FCL extension only: "
                   "export FLL)")  # fmt: skip
        then = ", ".join(f"{o} IS {t}" for o, t in rule.consequents)
        text = f"    RULE {k} : IF {write_expr(expr, _WORDS)} THEN {then}"
        if rule.weight != 1.0:
            text += f" WITH {fmt(rule.weight)}"
        body.append(text + ";")
    body += ["END_RULEBLOCK", "", "END_FUNCTION_BLOCK"]
    head = [
        f"(* written by fuzzytune from {src.replace('*)', '* )')}; numbers exact;",
        "   mapping: docs/interchange.md *)",
    ]
    if (m.and_, m.or_) not in (("min", "max"), ("prod", "probor")):
        head.append(
            f"(* AND : {_INV_AND[m.and_]} with OR : {_INV_OR[m.or_]} is not a De Morgan pair: "
            "jFuzzyLogic would read both from the last of the two lines *)"
        )
    if approximated:
        head.append(
            f"(* {len(approximated)} terms approximated by point lists (approximate_terms = "
            f"{fmt(float(approximate_terms or 0))}): measured worst error {worst:.3g} in "
            f"membership degree over {APPROX_CHECK_POINTS} points per term *)"
        )
    lines = [*head, f"FUNCTION_BLOCK {block}", "", *body]
    return "\n".join(lines) + "\n"


def save_fcl(
    rb: RuleBase, path: str | os.PathLike[str], *, approximate_terms: float | None = None
) -> None:
    """Write :func:`dumps_fcl` to ``path`` (``approximate_terms``: see there)."""
    write_file(path, dumps_fcl(rb, approximate_terms=approximate_terms))
