"""Rule files (TOML) <-> :class:`~fuzzytune.rulebase.model.RuleBase`: tomllib reads, tomlkit writes.

The format is documented key by key in ``docs/rulefile.md``. In short::

    name = "vergence-paper"
    [methods]                      # and, or, implication, aggregation, defuzzification,
    aggregation = "sum"            # resolution, out_of_range
    [inputs.zncc]
    range = [0.0, 1.0]
    unit = "1"
    [inputs.zncc.terms]
    low = { kind = "gauss", mean = 0.4, sigma = 0.05 }
    [outputs.step]                 # outputs also take `default` (no rule fired) and
    ...                            # their own aggregation, defuzzification, resolution
    [outputs.step.terms]
    w = { kind = "pwl", points = [[-2, 0], [-1, 1], [0, 0.4], [1, 0]] }
    c = { kind = "constant", value = 3.0 }            # Takagi-Sugeno
    l = { kind = "linear", constant = 0.5, coefficients = { zncc = 1.0, depth = -2.0 } }
    [[rules.table]]                # Table I form: rows x columns -> output terms
    output = "step"
    rows = "depth"
    columns = "zncc"
    header = ["very_low", "low"]
    cells = [["near", "DM", "-"]]  # first the row term, then one cell per column
    [rules]
    list = ["if zncc is low and not depth is far then step is D with 0.5",
            { rule = "if zncc is high then step is Z", weight = 0.8 }]

Reading collects every problem (structure here, meaning in
:func:`fuzzytune.rulebase.validate.check`) with file, line and key path;
:func:`load_rulebase` raises them all at once in one :class:`~fuzzytune.errors.SpecError`.
Line numbers come from a light scan of the text (:mod:`fuzzytune.formats._toml_lines`).

Writing with a template (the hand-edited original) changes only the values that differ in the
tomlkit document, so comments and layout stay and a tuned file diffs cleanly against the
original; parts whose structure changed (terms added, rules pruned) are rewritten in the
plain layout. Without a template a fresh document is written, rules as sentences. Either
way the result is re-read and must give back the identical rule base.
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fuzzytune import _files
from fuzzytune.errors import Issue, SpecError, TomlSyntaxError
from fuzzytune.formats._toml_lines import scan_lines
from fuzzytune.rulebase.grammar import format_rule, parse_rule
from fuzzytune.rulebase.mf_kinds import MF_KINDS
from fuzzytune.rulebase.model import (
    OUTPUT_METHOD_KEYS,
    And,
    Is,
    Methods,
    Rule,
    RuleBase,
    Term,
    Variable,
)
from fuzzytune.rulebase.validate import check, line_for

if TYPE_CHECKING:  # tomlkit is imported by the writers only: reading needs tomllib alone
    import tomlkit
    from tomlkit.items import InlineTable, Table

__all__ = [
    "load_rulebase",
    "loads_rulebase",
    "check_file",
    "check_text",
    "save_rulebase",
    "dumps_rulebase",
    "TOP_KEYS",
    "METHOD_KEYS",
    "VARIABLE_KEYS",
    "TABLE_KEYS",
    "LIST_ITEM_KEYS",
    "NO_RULE_MARKER",
    "MAX_RULEFILE_BYTES",
    "MAX_RULEFILE_DEPTH",
]

log = logging.getLogger(__name__)

TOP_KEYS = ("name", "description", "methods", "inputs", "outputs", "rules")
#: TOML key -> :class:`Methods` field.
METHOD_KEYS = {
    "and": "and_",
    "or": "or_",
    "implication": "implication",
    "aggregation": "aggregation",
    "defuzzification": "defuzzification",
    "resolution": "resolution",
    "out_of_range": "out_of_range",
}
VARIABLE_KEYS = ("range", "unit", "description", "terms")
OUTPUT_KEYS = (*VARIABLE_KEYS, "default", "hold_previous", *OUTPUT_METHOD_KEYS)
TABLE_KEYS = ("output", "rows", "columns", "header", "cells", "weight", "none")
LIST_ITEM_KEYS = ("rule", "weight", "stage")
RULES_KEYS = ("table", "list")
#: Default cell text meaning "no rule here" in a rule table.
NO_RULE_MARKER = "-"

#: Largest rule file read (bytes); checked before reading (``fuzzytune._files``).
MAX_RULEFILE_BYTES = 64 * 1024 * 1024
#: Deepest nesting of arrays/inline tables in a rule file (a rule table's ``cells`` is 2).
MAX_RULEFILE_DEPTH = 32

_TOML_POS = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_TOML_EOF = re.compile(r"\s*\(at end of document\)\s*$")


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------


def _did_you_mean(word: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _type_name(value: object) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclass
class _Reader:
    """Builds a RuleBase from parsed TOML, collecting structural issues."""

    source: str
    locations: Mapping[str, int]
    issues: list[Issue] = field(default_factory=list)
    bad_paths: set[str] = field(default_factory=set)
    input_names: tuple[str, ...] = ()

    def issue(self, path: str, message: str, severity: str = "error") -> None:
        line = line_for(self.locations, path)
        self.issues.append(Issue(path, message, self.source, line, severity))
        if severity == "error":
            self.bad_paths.add(path)

    def unknown_keys(self, table: Mapping[str, Any], known: Sequence[str], path: str) -> None:
        for key in table:
            if key not in known:
                where = f"{path}.{key}" if path else key
                self.issue(
                    where,
                    f"unknown key '{key}'{_did_you_mean(key, known)}; known: {', '.join(known)}",
                )

    def table(self, value: object, path: str) -> dict[str, Any] | None:
        if isinstance(value, dict):
            return value
        self.issue(path, f"expected a table, got {_type_name(value)}")
        return None

    def string(self, value: object, path: str, default: str = "") -> str:
        if isinstance(value, str):
            return value
        self.issue(path, f"expected a string, got {_type_name(value)}")
        return default

    def number(self, value: object, path: str) -> float:
        if _is_number(value):
            return float(value)  # type: ignore[arg-type]
        self.issue(path, f"expected a number, got {_type_name(value)}")
        return math.nan

    # -- top level ---------------------------------------------------------------------------
    def rulebase(self, data: dict[str, Any]) -> RuleBase:
        self.unknown_keys(data, TOP_KEYS, "")
        default_name = Path(self.source).stem if self.source and self.source[0] != "<" else ""
        name = self.string(data.get("name", default_name or "rulebase"), "name")
        description = self.string(data.get("description", ""), "description")
        methods = self.methods(data.get("methods", {}))
        if isinstance(data.get("inputs"), dict):
            self.input_names = tuple(data["inputs"])
        inputs = self.variables(data, "inputs")
        outputs = self.variables(data, "outputs")
        rules = self.rules(data.get("rules"), inputs, outputs)
        return RuleBase(
            name=name,
            inputs=inputs,
            outputs=outputs,
            rules=rules,
            methods=methods,
            description=description,
            source=self.source,
            locations=dict(self.locations),
        )

    def methods(self, value: object) -> Methods:
        table = self.table(value, "methods")
        if table is None:
            return Methods()
        self.unknown_keys(table, tuple(METHOD_KEYS), "methods")
        changes: dict[str, object] = {}
        for key, attr in METHOD_KEYS.items():
            if key not in table:
                continue
            v = table[key]
            path = f"methods.{key}"
            if key == "resolution":
                if isinstance(v, int) and not isinstance(v, bool):
                    changes[attr] = v
                else:
                    self.issue(path, f"expected an integer, got {_type_name(v)}")
            elif isinstance(v, str):
                changes[attr] = v
            else:
                self.issue(path, f"expected a string, got {_type_name(v)}")
        return Methods().replace(**changes)

    # -- variables ---------------------------------------------------------------------------
    def variables(self, data: dict[str, Any], section: str) -> tuple[Variable, ...]:
        if section not in data:
            self.issue(section, f"missing table [{section}] (at least one variable)")
            return ()
        table = self.table(data[section], section)
        if table is None:
            return ()
        out = []
        for name, value in table.items():
            var = self.variable(name, value, f"{section}.{name}", section == "outputs")
            if var is not None:
                out.append(var)
        return tuple(out)

    def variable(self, name: str, value: object, path: str, is_output: bool) -> Variable | None:
        table = self.table(value, path)
        if table is None:
            return None
        known = OUTPUT_KEYS if is_output else VARIABLE_KEYS
        for key in table:
            if key not in known:
                only_out = key in ("default", "hold_previous", *OUTPUT_METHOD_KEYS)
                hint = f" ('{key}' is for outputs only)" if only_out else ""
                self.issue(
                    f"{path}.{key}",
                    f"unknown key '{key}'{hint or _did_you_mean(key, known)}; "
                    f"known: {', '.join(known)}",
                )
        rng: tuple[float, float] = (math.nan, math.nan)
        if "range" not in table:
            self.issue(path, "missing key 'range' ([low, high])")
        else:
            r = table["range"]
            if isinstance(r, list) and len(r) == 2 and all(_is_number(x) for x in r):
                rng = (float(r[0]), float(r[1]))
            else:
                self.issue(f"{path}.range", f"expected [low, high] (two numbers), got {r!r}")
        unit = self.string(table.get("unit", ""), f"{path}.unit")
        description = self.string(table.get("description", ""), f"{path}.description")
        default = None
        if is_output and "default" in table:
            default = self.number(table["default"], f"{path}.default")
        overrides: dict[str, Any] = {}
        if is_output and "hold_previous" in table:
            if isinstance(table["hold_previous"], bool):
                overrides["hold_previous"] = table["hold_previous"]
            else:
                self.issue(f"{path}.hold_previous", "expected true or false, got "
                           f"{_type_name(table['hold_previous'])}")  # fmt: skip
        for key in OUTPUT_METHOD_KEYS if is_output else ():
            if key not in table:
                continue
            v = table[key]
            if key == "resolution":
                if isinstance(v, int) and not isinstance(v, bool):
                    overrides[key] = v
                else:
                    self.issue(f"{path}.{key}", f"expected an integer, got {_type_name(v)}")
            elif isinstance(v, str):
                overrides[key] = v
            else:
                self.issue(f"{path}.{key}", f"expected a string, got {_type_name(v)}")
        terms: list[Term] = []
        if "terms" not in table:
            self.issue(path, "missing table 'terms' (the variable's named terms)")
        else:
            tt = self.table(table["terms"], f"{path}.terms")
            for tname, tvalue in (tt or {}).items():
                terms.append(self.term(tname, tvalue, f"{path}.terms.{tname}"))
            terms = self.hedge_bases(terms, path)
        return Variable(name, rng, unit, tuple(terms), description, default, **overrides)

    def hedge_bases(self, terms: list[Term], path: str) -> list[Term]:
        """A hedge term's ``of`` (read as a placeholder base) -> that term of the variable."""
        by_name = {t.name: t for t in terms}
        out = []
        for t in terms:
            if t.kind == "hedge" and t.base is not None:
                base = by_name.get(t.base.name)
                if base is None or base.kind == "hedge":
                    what = "is a hedge term" if base is not None else "is not a term of it"
                    self.issue(f"{path}.terms.{t.name}.of", f"'{t.base.name}' {what}; "
                               "expected a membership-function term of the same "
                               "variable")  # fmt: skip
                    t = t.replace(base=None)
                else:
                    t = t.replace(base=base)
            out.append(t)
        return out

    def hedge_fields(self, table: Mapping[str, Any], path: str) -> tuple[tuple[str, ...], Term]:
        """A hedge term's ``hedges = ["very", ...]`` and ``of = "term"`` (resolved later)."""
        raw = table.get("hedges")
        hedges: list[str] = []
        if not isinstance(raw, list) or not all(isinstance(h, str) for h in raw):
            self.issue(f"{path}.hedges", "expected an array of hedge names (very, somewhat, "
                       f"extremely, seldom, any, not), got {_type_name(raw)}")  # fmt: skip
        else:
            hedges = list(raw)
        of = table.get("of")
        if not isinstance(of, str):
            self.issue(f"{path}.of", "expected the name of the hedged term of this variable, "
                       f"got {_type_name(of)}")  # fmt: skip
            of = ""
        return tuple(hedges), Term(of, "", {})

    def term(self, name: str, value: object, path: str) -> Term:
        table = self.table(value, path)
        if table is None:
            return Term(name, "", {})
        kind = table.get("kind")
        if kind is None:
            self.issue(path, "missing key 'kind' (gauss, trap, tri, ...)")
            kind = ""
        elif not isinstance(kind, str):
            self.issue(f"{path}.kind", f"expected a string, got {_type_name(kind)}")
            self.bad_paths.add(path)  # the term is unusable: no follow-up "unknown kind ''"
            kind = ""
        known = MF_KINDS[kind].params if kind in MF_KINDS else None
        params: dict[str, float] = {}
        points: tuple[tuple[float, float], ...] = ()
        coefficients: tuple[float, ...] = ()
        formula = ""
        for k, v in table.items():
            if k == "kind":
                continue
            if kind in ("function", "formula") and k == "formula":
                if isinstance(v, str):
                    formula = v
                else:
                    self.issue(f"{path}.formula", f"expected a formula (text), got {_type_name(v)}")
                    self.bad_paths.add(path)
                continue
            if kind == "pwl" and k == "points":
                points = self.points(v, f"{path}.points")
            elif kind == "hedge" and k in ("hedges", "of"):
                continue
            elif kind == "linear" and k in ("constant", "coefficients"):
                continue
            elif known is not None and k not in known and not _is_number(v):
                params[k] = math.nan  # spec.validate reports the unknown parameter
            else:
                params[k] = self.number(v, f"{path}.{k}")
        if kind == "linear":
            coefficients = self.coefficients(table, path)
        if kind == "hedge":
            hedges, base = self.hedge_fields(table, path)
            return Term(name, kind, params, hedges=hedges, base=base)
        return Term(name, kind, params, points, coefficients, formula=formula)

    def points(self, value: object, path: str) -> tuple[tuple[float, float], ...]:
        """A pwl ``points = [[x, y], ...]`` array (order and bounds: spec.validate)."""
        if not isinstance(value, list):
            self.issue(path, f"expected an array of [x, y] points, got {_type_name(value)}")
            self.bad_paths.add(path.rpartition(".")[0])  # no follow-up about the term
            return ()
        out: list[tuple[float, float]] = []
        for i, pt in enumerate(value):
            if isinstance(pt, list) and len(pt) == 2 and all(_is_number(v) for v in pt):
                out.append((float(pt[0]), float(pt[1])))
            else:
                shown = _type_name(pt) if not isinstance(pt, list) else f"{pt!r}"
                self.issue(f"{path}[{i}]", f"expected a point [x, y] (two numbers), got {shown}")
                self.bad_paths.add(path.rpartition(".")[0])  # no follow-up about the term
        return tuple(out)

    def coefficients(self, table: Mapping[str, Any], path: str) -> tuple[float, ...]:
        """A linear term's ``constant`` and ``coefficients = { input = c, ... }``, in the
        order of the inputs, then the constant (``Term.coefficients``)."""
        bad = False
        if "constant" not in table:
            self.issue(path, "missing key 'constant' (the linear term's c0)")
            bad = True
            c0 = math.nan
        else:
            c0 = self.number(table["constant"], f"{path}.constant")
            bad = bad or math.isnan(c0)
        raw = table.get("coefficients")
        names = self.input_names
        if raw is None:
            self.issue(
                path,
                "missing key 'coefficients' (one per input: "
                f"coefficients = {{ {', '.join(f'{n} = ...' for n in names)} }})",
            )
            bad = True
            raw = {}
        elif not isinstance(raw, dict):
            self.issue(
                f"{path}.coefficients",
                f"expected a table {{ input = number, ... }}, got {_type_name(raw)}",
            )
            bad = True
            raw = {}
        suggested: set[str] = set()  # a misspelt input is one message, not two
        for key in raw:
            if key not in names:
                self.issue(
                    f"{path}.coefficients.{key}",
                    f"unknown input '{key}'{_did_you_mean(key, names)}; a linear term has one "
                    f"coefficient per input: {', '.join(names) or '(none)'}",
                )
                suggested.update(difflib.get_close_matches(key, list(names), n=1, cutoff=0.6))
                bad = True
        missing = [n for n in names if n not in raw and n not in suggested]
        if missing and "coefficients" in table and isinstance(table["coefficients"], dict):
            self.issue(
                f"{path}.coefficients",
                f"missing coefficient for input {', '.join(repr(m) for m in missing)} "
                f"(one per input: {', '.join(names)})",
            )
            bad = True
        values = [self.number(raw[n], f"{path}.coefficients.{n}") for n in names if n in raw]
        if bad or any(math.isnan(v) for v in values):
            self.bad_paths.add(path)  # reported here: no follow-up about the count
            return tuple(values)
        return (*values, c0)

    # -- rules -------------------------------------------------------------------------------
    def rules(
        self, value: object, inputs: tuple[Variable, ...], outputs: tuple[Variable, ...]
    ) -> tuple[Rule, ...]:
        if value is None:
            self.issue("rules", "missing table [rules] (a rules.table and/or a rules.list)")
            return ()
        table = self.table(value, "rules")
        if table is None:
            return ()
        self.unknown_keys(table, RULES_KEYS, "rules")
        rules: list[Rule] = []
        tables = table.get("table", [])
        if isinstance(tables, dict):
            tables = [tables]
        if not isinstance(tables, list):
            self.issue("rules.table", f"expected an array of tables, got {_type_name(tables)}")
            tables = []
        for t, tvalue in enumerate(tables):
            rules.extend(self.rule_table(tvalue, f"rules.table[{t}]", inputs, outputs))
        items = table.get("list", [])
        if not isinstance(items, list):
            self.issue("rules.list", f"expected an array of sentences, got {_type_name(items)}")
            items = []
        for k, item in enumerate(items):
            rule = self.rule_item(item, f"rules.list[{k}]")
            if rule is not None:
                rules.append(rule)
        return tuple(rules)

    def rule_item(self, item: object, path: str) -> Rule | None:
        weight: float | None = None
        stage = 0
        if isinstance(item, dict):
            self.unknown_keys(item, LIST_ITEM_KEYS, path)
            if "weight" in item:
                weight = self.number(item["weight"], f"{path}.weight")
            if "stage" in item:
                raw = item["stage"]
                if isinstance(raw, bool) or not isinstance(raw, int) or not 0 <= raw <= 1000:
                    self.issue(f"{path}.stage", f"expected a whole number 0..1000 (the "
                               f"rule's stage in a chained system), got {raw!r}")  # fmt: skip
                else:
                    stage = raw
            if "rule" not in item:
                self.issue(path, "missing key 'rule' (the IF-THEN sentence)")
                return None
            text = item["rule"]
            text_path = f"{path}.rule"
        else:
            text, text_path = item, path
        if not isinstance(text, str):
            self.issue(text_path, f"expected an IF-THEN sentence, got {_type_name(text)}")
            return None
        try:
            rule = parse_rule(text, weight=weight, label=path)
            return dataclasses.replace(rule, stage=stage) if stage else rule
        except SpecError as err:
            self.issue(text_path, err.issues[0].message)
            return None

    def rule_table(
        self,
        value: object,
        path: str,
        inputs: tuple[Variable, ...],
        outputs: tuple[Variable, ...],
    ) -> list[Rule]:
        table = self.table(value, path)
        if table is None:
            return []
        self.unknown_keys(table, TABLE_KEYS, path)
        by_name = {v.name: v for v in inputs}
        out_by_name = {v.name: v for v in outputs}
        ok = True

        def variable(key: str, pool: dict[str, Variable], what: str) -> Variable | None:
            nonlocal ok
            if key not in table:
                self.issue(path, f"missing key '{key}' (the {what} variable)")
                ok = False
                return None
            if not isinstance(table[key], str):
                self.issue(
                    f"{path}.{key}",
                    f"expected the name of an {what} variable (a string), got "
                    f"{_type_name(table[key])}",
                )
                ok = False
                return None
            name = table[key]
            if name in pool:
                return pool[name]
            other = "an output" if what.startswith("input") else "an input"
            if name in (out_by_name if pool is by_name else by_name):
                self.issue(f"{path}.{key}", f"'{name}' is {other} variable, expected {what}")
            else:
                self.issue(
                    f"{path}.{key}",
                    f"unknown {what} variable '{name}'{_did_you_mean(name, list(pool))}; "
                    f"known: {', '.join(pool) or '(none)'}",
                )
            ok = False
            return None

        out_var = variable("output", out_by_name, "output")
        row_var = variable("rows", by_name, "input")
        col_var = None
        if "columns" in table:
            col_var = variable("columns", by_name, "input")
            if row_var is not None and col_var is not None and row_var.name == col_var.name:
                self.issue(
                    f"{path}.columns", f"rows and columns are the same variable '{col_var.name}'"
                )
                ok = False
        weight = self.number(table.get("weight", 1.0), f"{path}.weight")
        if math.isnan(weight):
            ok = False  # reported once here, not again for every cell
        elif not 0.0 <= weight <= 1.0:
            self.issue(f"{path}.weight", f"weight {weight:g} is outside [0, 1]")
            ok = False
        marker = self.string(table.get("none", NO_RULE_MARKER), f"{path}.none", NO_RULE_MARKER)

        header: list[str] = []
        bad_columns: set[int] = set()
        if "columns" in table:
            raw = table.get("header")
            if not isinstance(raw, list) or not all(isinstance(h, str) for h in raw) or not raw:
                self.issue(
                    f"{path}.header" if "header" in table else path,
                    "expected 'header': an array of the column variable's term names",
                )
                ok = False
            else:
                header = list(raw)
                for j, h in enumerate(header):
                    if header.index(h) != j:
                        self.issue(f"{path}.header[{j}]", f"column term '{h}' appears twice")
                        ok = False
                    elif col_var is not None and h not in col_var.term_names:
                        self.issue(
                            f"{path}.header[{j}]",
                            f"unknown term '{h}' of '{col_var.name}'"
                            f"{_did_you_mean(h, col_var.term_names)}; "
                            f"known: {', '.join(col_var.term_names)}",
                        )
                        bad_columns.add(j + 1)
        elif "header" in table:
            self.issue(f"{path}.header", "a header needs 'columns' (the column variable)")
            ok = False

        cells = table.get("cells")
        if not isinstance(cells, list) or not cells:
            self.issue(
                f"{path}.cells" if "cells" in table else path,
                "expected 'cells': an array of rows [row term, output term per column...]",
            )
            return []
        width = 1 + (len(header) if "columns" in table else 1)
        rules: list[Rule] = []
        seen_rows: dict[str, int] = {}
        for i, row in enumerate(cells):
            rpath = f"{path}.cells[{i}]"
            if not isinstance(row, list) or not all(isinstance(c, str) for c in row):
                self.issue(rpath, "expected an array of strings [row term, cells...]")
                continue
            if "columns" in table and not header:
                continue
            if len(row) != width:
                if "columns" in table:
                    expect = (
                        f"{width} (the {row_var.name if row_var else 'row'} term, then one per "
                        f"column: {', '.join(header)})"
                    )
                else:
                    expect = "2 (the row term, then the output term)"
                self.issue(rpath, f"row has {len(row)} entries, expected {expect}")
                continue
            rterm = row[0]
            if rterm in seen_rows:
                self.issue(f"{rpath}[0]", f"row term '{rterm}' already has row {seen_rows[rterm]}")
                continue
            seen_rows[rterm] = i
            if row_var is not None and rterm not in row_var.term_names:
                self.issue(
                    f"{rpath}[0]",
                    f"unknown term '{rterm}' of '{row_var.name}'"
                    f"{_did_you_mean(rterm, row_var.term_names)}; "
                    f"known: {', '.join(row_var.term_names)}",
                )
                continue
            for j, cell in enumerate(row[1:], start=1):
                cpath = f"{rpath}[{j}]"
                text = cell.strip()
                if text == marker or j in bad_columns:
                    continue
                if out_var is not None and text not in out_var.term_names:
                    self.issue(
                        cpath,
                        f"unknown term '{text}' of output '{out_var.name}'"
                        f"{_did_you_mean(text, out_var.term_names)}; known: "
                        f"{', '.join(out_var.term_names)} (or '{marker}' for no rule)",
                    )
                    continue
                if not ok or out_var is None or row_var is None:
                    continue  # the table's structure is broken: reported above
                row_atom = Is(row_var.name, rterm)
                if col_var is not None:
                    antecedent: Any = And((row_atom, Is(col_var.name, header[j - 1])))
                else:
                    antecedent = row_atom
                rules.append(Rule(antecedent, ((out_var.name, text),), weight, label=cpath))
        return rules if ok else []


def _syntax_issue(err: tomllib.TOMLDecodeError, text: str, source: str) -> Issue:
    message = str(err)
    line: int | None = None
    m = _TOML_POS.search(message)
    column = None
    if m:
        line, column = int(m.group(1)), int(m.group(2))
        message = message[: m.start()]
    elif _TOML_EOF.search(message):
        message = _TOML_EOF.sub("", message) + " at end of file"
        line = text.count("\n") + 1
    if message.startswith(("Cannot overwrite a value", "Cannot declare")) and line is not None:
        src = text.splitlines()[line - 1] if line <= len(text.splitlines()) else ""
        key = src.split("=")[0].strip().strip("[]").strip() if src else ""
        message = (
            f"duplicate key '{key}': TOML keys must be unique "
            "(a term, variable or table declared twice?)"
        )
    if message.startswith("Illegal character") and line is not None:
        src = text.splitlines()[line - 1] if line <= len(text.splitlines()) else ""
        if src.split("#")[0].count('"') % 2 or src.split("#")[0].count("'") % 2:
            message += " (a string without its closing quote?)"
    where = f"column {column}: " if column is not None else ""
    return Issue("", f"TOML syntax error: {where}{message}", source, line)


def check_text(text: str, source: str = "<string>") -> tuple[RuleBase | None, list[Issue]]:
    """Read a rule file's text and return ``(rulebase or None, every issue)``; never raises.

    ``None`` is returned when the TOML does not parse (the one issue says where). Errors and
    warnings are both in the list (``Issue.severity``).
    """
    text = text.removeprefix("\ufeff")  # a byte-order mark is not part of the TOML
    try:
        _files.check_depth(
            text,
            syntax="toml",
            source=source,
            what="rule file",
            max_depth=MAX_RULEFILE_DEPTH,
            error=SpecError,
        )
        data = tomllib.loads(text)
    except SpecError as err:
        return None, list(err.issues)
    except tomllib.TOMLDecodeError as err:
        return None, [_syntax_issue(err, text, source)]
    except RecursionError:  # backstop: the depth check above should make this unreachable
        return None, [Issue("", "rule file: nested too deeply to parse", source)]
    except ValueError:  # tomllib: an integer beyond Python's int conversion limit
        message, line = _files.long_number_problem(text)
        return None, [Issue("", message, source, line)]
    problem = _files.find_problem(data, max_depth=MAX_RULEFILE_DEPTH, int_bits=64)
    if problem is not None:  # deep dotted keys, or an integer beyond int64 (TOML's own limit)
        path, message = problem
        return None, [Issue(path, message, source, line_for(scan_lines(text), path))]
    try:
        reader = _Reader(source, scan_lines(text))
        rb = reader.rulebase(data)
    except RecursionError:
        return None, [Issue("", "rule file: tables nested too deeply (dotted keys?)", source)]
    issues = list(reader.issues)

    def covered(path: str) -> bool:
        return any(path == p or path.startswith((p + ".", p + "[")) for p in reader.bad_paths)

    incomplete = any(p == "rules" or p.startswith("rules.") for p in reader.bad_paths)
    issues += [i for i in check(rb, rules_incomplete=incomplete) if not covered(i.path)]
    return rb, issues


def check_file(path: str | os.PathLike[str]) -> tuple[RuleBase | None, list[Issue]]:
    """Read a rule file and return ``(rulebase or None, every issue)``; never raises."""
    source = os.fspath(path)
    try:
        # Size, file type and encoding checked before parsing; a UTF-8 byte-order mark (as
        # some Windows editors write) is not an error, UTF-16/32 and invalid UTF-8 are.
        text = _files.read_text(
            source, what="rule file", max_bytes=MAX_RULEFILE_BYTES, error=SpecError
        )
    except SpecError as err:
        return None, list(err.issues)
    return check_text(text, source)


def _raise_or_return(rb: RuleBase | None, issues: list[Issue]) -> RuleBase:
    errors = [i for i in issues if i.severity == "error"]
    if rb is None or errors:
        if rb is None and errors and errors[0].message.startswith("TOML syntax error"):
            raise TomlSyntaxError(issues)
        raise SpecError(issues)
    for i in issues:
        log.warning("%s", i)
    return rb


def loads_rulebase(text: str, source: str = "<string>") -> RuleBase:
    """Read a rule base from TOML text.

    Raises
    ------
    TomlSyntaxError
        The text is not TOML (the message has line and column).
    SpecError
        Any other problem; ``err.issues`` lists every one, ``str(err)`` is one line each.
        Warnings are logged, not raised.
    """
    return _raise_or_return(*check_text(text, source))


def load_rulebase(path: str | os.PathLike[str]) -> RuleBase:
    """Read a rule file, validate it and return the :class:`RuleBase`.

    Parameters
    ----------
    path : str or path-like
        A ``.toml`` rule file.

    Raises
    ------
    TomlSyntaxError, SpecError
        As :func:`loads_rulebase`; every line reads ``file:line: key.path: message``.
    """
    return _raise_or_return(*check_file(path))


def _read_unchecked(text: str, source: str) -> RuleBase | None:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return None
    return _Reader(source, {}).rulebase(data)


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------


def _coefficient_names(term: Term, input_names: Sequence[str]) -> Sequence[str]:
    if len(term.coefficients) != len(input_names) + 1:
        raise SpecError(
            f"linear term '{term.name}' has {len(term.coefficients)} coefficients, expected "
            f"{len(input_names) + 1} (one per input: {', '.join(input_names)}; then the "
            "constant); cannot write it",
        )
    return input_names


def _term_table(term: Term, input_names: Sequence[str] = ()) -> InlineTable:
    import tomlkit

    it = tomlkit.inline_table()
    it["kind"] = term.kind
    for k, v in term.params.items():
        it[k] = float(v)
    if term.kind == "pwl" or term.points:
        arr = tomlkit.array()
        arr.extend([float(x), float(y)] for x, y in term.points)
        it["points"] = arr
    if term.kind == "function" or term.formula:
        it["formula"] = term.formula
    if term.kind == "linear" or term.coefficients:
        names = _coefficient_names(term, input_names)
        it["constant"] = float(term.coefficients[-1])
        coefs = tomlkit.inline_table()
        for n, c in zip(names, term.coefficients):
            coefs[n] = float(c)
        it["coefficients"] = coefs
    if term.kind == "hedge":
        it["hedges"] = list(term.hedges)
        it["of"] = term.base.name if term.base is not None else ""
    return it


def _terms_table(var: Variable, input_names: Sequence[str] = ()) -> Table:
    import tomlkit

    t = tomlkit.table()
    for term in var.terms:
        t[term.name] = _term_table(term, input_names)
    return t


def _variable_table(var: Variable, is_output: bool, input_names: Sequence[str] = ()) -> Table:
    import tomlkit

    t = tomlkit.table()
    t["range"] = [float(var.range[0]), float(var.range[1])]
    t["unit"] = var.unit
    if var.description:
        t["description"] = var.description
    if is_output and var.default is not None:
        t["default"] = float(var.default)
    if is_output and var.hold_previous:
        t["hold_previous"] = True
    for key in OUTPUT_METHOD_KEYS:
        if getattr(var, key) is not None:
            t[key] = getattr(var, key)
    t.add(tomlkit.nl())
    t["terms"] = _terms_table(var, input_names)
    return t


def _section_table(
    variables: Sequence[Variable], is_output: bool, input_names: Sequence[str] = ()
) -> Table:
    import tomlkit

    section = tomlkit.table(is_super_table=True)
    for var in variables:
        section[var.name] = _variable_table(var, is_output, input_names)
    return section


def _rules_table(rules: Sequence[Rule]) -> Table:
    import tomlkit

    t = tomlkit.table()
    arr = tomlkit.array()
    for r in rules:
        if r.stage:
            item = tomlkit.inline_table()
            item["rule"] = format_rule(r)
            item["stage"] = r.stage
            arr.append(item)
        else:
            arr.append(format_rule(r))
    arr.multiline(True)
    t["list"] = arr
    return t


def _methods_table(methods: Methods) -> Table:
    import tomlkit

    t = tomlkit.table()
    for key, attr in METHOD_KEYS.items():
        t[key] = getattr(methods, attr)
    return t


def _fresh_document(rb: RuleBase) -> tomlkit.TOMLDocument:
    import tomlkit

    doc = tomlkit.document()
    doc.add(tomlkit.comment("fuzzytune rule file (format: docs/rulefile.md)"))
    doc["name"] = rb.name
    if rb.description:
        doc["description"] = rb.description
    doc.add(tomlkit.nl())
    doc["methods"] = _methods_table(rb.methods)
    doc.add(tomlkit.nl())
    doc["inputs"] = _section_table(rb.inputs, False, rb.input_names)
    doc["outputs"] = _section_table(rb.outputs, True, rb.input_names)
    doc["rules"] = _rules_table(rb.rules)
    return doc


def _set_if_different(container: Any, key: str | int, new: object) -> None:
    try:
        old = container[key]
    except (KeyError, IndexError):
        container[key] = new
        return
    old_value = old.unwrap() if hasattr(old, "unwrap") else old
    if isinstance(new, float) and _is_number(old_value):
        if float(old_value) == new or (math.isnan(new) and math.isnan(float(old_value))):
            return
    elif old_value == new and type(old_value) is type(new):
        return
    container[key] = new


def _update_variables(
    doc_section: Any,
    new: Sequence[Variable],
    old: Sequence[Variable],
    is_output: bool,
    input_names: Sequence[str] = (),
) -> bool:
    """Update one [inputs]/[outputs] section in place; False when it must be rewritten."""
    if [v.name for v in new] != [v.name for v in old]:
        return False
    for nv, ov in zip(new, old):
        vt = doc_section[nv.name]
        if nv.range != ov.range:
            arr = vt["range"]
            for i in (0, 1):
                _set_if_different(arr, i, float(nv.range[i]))
        if nv.unit != ov.unit:
            vt["unit"] = nv.unit
        if nv.description != ov.description:
            vt["description"] = nv.description
        if is_output and nv.default != ov.default:
            if nv.default is None:
                del vt["default"]
            else:
                _set_if_different(vt, "default", float(nv.default))
        if is_output and nv.hold_previous != ov.hold_previous:
            if nv.hold_previous:
                vt["hold_previous"] = True
            elif "hold_previous" in vt:
                del vt["hold_previous"]
        for key in OUTPUT_METHOD_KEYS if is_output else ():
            value = getattr(nv, key)
            if value == getattr(ov, key):
                continue
            if value is None:
                del vt[key]
            else:
                vt[key] = value
        if nv.terms == ov.terms:
            continue
        terms = vt["terms"]
        if [t.name for t in nv.terms] != [t.name for t in ov.terms]:
            vt["terms"] = _terms_table(nv, input_names)
            continue
        for nt, ot in zip(nv.terms, ov.terms):
            if nt == ot:
                continue
            if (
                nt.kind != ot.kind
                or set(nt.params) != set(ot.params)
                or len(nt.points) != len(ot.points)
                or len(nt.coefficients) != len(ot.coefficients)
                or nt.formula != ot.formula
                or nt.hedges != ot.hedges
                or (nt.base is None) != (ot.base is None)
                or (nt.base is not None and ot.base is not None and nt.base.name != ot.base.name)
            ):
                terms[nt.name] = _term_table(nt, input_names)
                continue
            tt = terms[nt.name]
            for k, v in nt.params.items():
                if v != ot.params[k]:
                    _set_if_different(tt, k, float(v))
            for i, (npt, opt) in enumerate(zip(nt.points, ot.points)):
                for j in (0, 1):
                    if npt[j] != opt[j]:
                        _set_if_different(tt["points"][i], j, float(npt[j]))
            if nt.coefficients != ot.coefficients:
                names = _coefficient_names(nt, input_names)
                if nt.coefficients[-1] != ot.coefficients[-1]:
                    _set_if_different(tt, "constant", float(nt.coefficients[-1]))
                for n, c, oc in zip(names, nt.coefficients, ot.coefficients):
                    if c != oc:
                        _set_if_different(tt["coefficients"], n, float(c))
    return True


def _update_rules(doc: Any, new: Sequence[Rule], old: Sequence[Rule]) -> bool:
    """Update rule cells/sentences in place; False when the rules section must be rewritten."""
    from tomlkit.items import InlineTable, Table

    if len(new) != len(old) or any(
        n.antecedent != o.antecedent or n.stage != o.stage for n, o in zip(new, old)
    ):
        return False
    rules = doc["rules"]
    for n, o in zip(new, old):
        if n == o:
            continue
        m = re.fullmatch(r"rules\.table\[(\d+)\]\.cells\[(\d+)\]\[(\d+)\]", o.label)
        if m:
            t, i, j = (int(g) for g in m.groups())
            if n.weight != o.weight or len(n.consequents) != 1:
                return False
            if n.consequents[0][0] != o.consequents[0][0]:
                return False
            tables = rules["table"]
            table = tables if isinstance(tables, Table | InlineTable) else tables[t]
            table["cells"][i][j] = n.consequents[0][1]
            continue
        m = re.fullmatch(r"rules\.list\[(\d+)\]", o.label)
        if not m:
            return False
        k = int(m.group(1))
        item = rules["list"][k]
        if isinstance(item, InlineTable | Table | dict):
            item["rule"] = format_rule(n, with_weight=False)
            if n.weight != 1.0 or "weight" in item:
                _set_if_different(item, "weight", float(n.weight))
        else:
            rules["list"][k] = format_rule(n)
    return True


def _update_document(
    rb: RuleBase, template_text: str, template_source: str
) -> tomlkit.TOMLDocument:
    import tomlkit

    old = _read_unchecked(template_text, template_source)
    if old is None:
        raise SpecError(
            "the template is not valid TOML; cannot write into it", source=template_source
        )
    doc = tomlkit.parse(template_text)
    if rb.name != old.name:
        doc["name"] = rb.name
    if rb.description != old.description:
        doc["description"] = rb.description
    if rb.methods != old.methods:
        if "methods" not in doc:
            doc["methods"] = tomlkit.table()
        mt = doc["methods"]
        for key, attr in METHOD_KEYS.items():
            if getattr(rb.methods, attr) != getattr(old.methods, attr):
                mt[key] = getattr(rb.methods, attr)
    for section, is_output in (("inputs", False), ("outputs", True)):
        new_vars = rb.outputs if is_output else rb.inputs
        old_vars = old.outputs if is_output else old.inputs
        if rb.input_names != old.input_names and is_output:
            # linear coefficients are named by the inputs: rewrite the outputs' linear terms
            if any(t.kind == "linear" for v in rb.outputs for t in v.terms):
                doc[section] = _section_table(new_vars, is_output, rb.input_names)
                continue
        if new_vars != old_vars and not _update_variables(
            doc[section], new_vars, old_vars, is_output, rb.input_names
        ):
            log.info("%s: the [%s] section changed shape; rewriting it", template_source, section)
            doc[section] = _section_table(new_vars, is_output, rb.input_names)
    if rb.rules != old.rules and not _update_rules(doc, rb.rules, old.rules):
        log.info("%s: the rules changed shape; rewriting them as sentences", template_source)
        doc["rules"] = _rules_table(rb.rules)
    return doc


def dumps_rulebase(
    rb: RuleBase, *, template_text: str | None = None, template_source: str = "<template>"
) -> str:
    """Write a rule base as TOML text, into ``template_text`` when given (see module doc)."""
    if template_text is not None:
        try:
            text = _update_document(rb, template_text, template_source).as_string()
        except (KeyError, TypeError, ValueError, IndexError) as err:
            if isinstance(err, SpecError):
                raise
            log.warning(
                "%s: could not update the template in place (%s); writing a fresh document",
                template_source,
                err,
            )
        else:
            if _read_unchecked(text, template_source) == rb:
                return text
            log.warning(
                "%s: updating the template in place did not round-trip; writing a fresh document",
                template_source,
            )
    text = _fresh_document(rb).as_string()
    back = _read_unchecked(text, "<written>")
    if back != rb:
        raise SpecError(
            "this rule base cannot be written as a rule file without loss "
            "(names must be valid TOML keys and rule sentences must parse back)",
            source=rb.source,
        )
    return text


def save_rulebase(
    rb: RuleBase,
    path: str | os.PathLike[str],
    *,
    template: str | os.PathLike[str] | RuleBase | None = None,
) -> None:
    """Write a rule base to ``path``.

    Parameters
    ----------
    rb : RuleBase
        What to write.
    path : str or path-like
        Destination; written atomically (temporary file, then rename).
    template : path-like or RuleBase, optional
        The original rule file (or a RuleBase read from it: its ``source`` is used). Only the
        values that differ are rewritten into it, so comments and layout stay. Without it a
        fresh document is written.

    Raises
    ------
    SpecError
        When the template cannot be read, or ``rb`` cannot be written without loss.
    """
    template_text = None
    template_source = "<template>"
    if template is not None:
        tpath = template.source if isinstance(template, RuleBase) else os.fspath(template)
        template_source = tpath
        template_text = _files.read_text(
            tpath, what="template rule file", max_bytes=MAX_RULEFILE_BYTES, error=SpecError
        ).removeprefix("\ufeff")
        _files.check_depth(
            template_text,
            syntax="toml",
            source=tpath,
            what="template rule file",
            max_depth=MAX_RULEFILE_DEPTH,
            error=SpecError,
        )
    text = dumps_rulebase(rb, template_text=template_text, template_source=template_source)
    # Unique temporary file in the target folder (O_EXCL: nothing planted is followed), fsync,
    # rename: a reader sees the old file or the new one, never a torn one.
    _files.atomic_write(path, text, what="rule file", error=SpecError)
