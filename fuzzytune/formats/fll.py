"""fuzzylite's FuzzyLite Language (``.fll``) <-> :class:`~fuzzytune.rulebase.model.RuleBase`.

The only module that knows FLL. The syntax is fuzzylite's (``fuzzylite.com/fll-fld``): one
``key: value`` per line, ``#`` starts a comment, blocks ``Engine:``, ``InputVariable:``,
``OutputVariable:`` and ``RuleBlock:``::

    Engine: tipper
    InputVariable: service
      enabled: true
      range: 0.000 10.000
      lock-range: false
      term: poor Gaussian 0.000 1.500
    OutputVariable: tip
      range: 0.000 30.000
      aggregation: Maximum
      defuzzifier: Centroid 1000
      default: nan
      term: cheap Triangle 0.000 5.000 10.000
    RuleBlock:
      conjunction: Minimum
      disjunction: Maximum
      implication: Minimum
      activation: General
      rule: if service is poor then tip is cheap

Mamdani outputs, Takagi-Sugeno outputs (``Constant``/``Linear`` terms with
``WeightedAverage``/``WeightedSum``) and ``Discrete`` terms (``pwl``) are read, with each
output's own aggregation, defuzzifier and resolution; Tsukamoto outputs (weighted
defuzzifiers over monotonic terms) and hedges on conclusions too, each with the writing tool's
meaning (noted). Term classes without a fuzzytune kind, scaled terms (height != 1), norms and
activations fuzzytune does not have, and fuzzylite's ``Minimum`` aggregation (fuzzylite
folds it from 0, so it is identically 0) are refused with one line ``file:line: construct``.
The mapping tables are in ``docs/interchange.md``. Numbers are written with ``repr``
(fuzzylite's own exporter rounds to 3 decimals; this one does not).
"""

from __future__ import annotations

import os
import re
from typing import NoReturn

import numpy as np

from fuzzytune.formats._interchange import (
    FL_HEDGES,
    FL_KINDS,
    KIND_TO_FL,
    MAX_NESTING,
    MAX_RULES,
    MAX_TERMS,
    Draft,
    DraftVariable,
    InterchangeError,
    check_count,
    check_methods,
    check_nesting,
    fl_term,
    fmt,
    formula_note,
    hedged_term,
    hold_note,
    identifier,
    parse_file,
    parse_number,
    push_negations,
    refuse,
    simple_name,
    split_lines,
    to_toml,
    write_expr,
)
from fuzzytune.formats._locks import output_lock_range
from fuzzytune.rulebase.chain import assign_stages, in_stage_order, unfed_output
from fuzzytune.rulebase.expression import parse_formula
from fuzzytune.rulebase.mf_kinds import formula_problems, formula_values
from fuzzytune.rulebase.model import And, Expr, Is, Not, Or, Rule, RuleBase, Term

__all__ = [
    "InterchangeError",
    "load_fll",
    "loads_fll",
    "dumps_fll",
    "save_fll",
    "fll_to_toml",
    "TNORMS",
    "SNORMS",
    "AGGREGATIONS",
    "DEFUZZIFIERS",
]

#: fuzzylite T-norm class -> fuzzytune and/implication method.
TNORMS = {"Minimum": "min", "AlgebraicProduct": "prod"}
#: fuzzylite S-norm class -> fuzzytune or method.
SNORMS = {"Maximum": "max", "AlgebraicSum": "probor"}
#: fuzzylite's other T-norms / S-norms -> fuzzytune and / or (formulas: fuzzytune.rulebase.norms);
#: the T-norms are implications too, the S-norms aggregations (the engine samples those)
CONJUNCTIONS = TNORMS | {
    "BoundedDifference": "bounded_difference",
    "DrasticProduct": "drastic_product",
    "EinsteinProduct": "einstein_product",
    "HamacherProduct": "hamacher_product",
    "NilpotentMinimum": "nilpotent_minimum",
}
DISJUNCTIONS = SNORMS | {
    "BoundedSum": "bounded_sum",
    "DrasticSum": "drastic_sum",
    "EinsteinSum": "einstein_sum",
    "HamacherSum": "hamacher_sum",
    "NilpotentMaximum": "nilpotent_maximum",
    "NormalizedSum": "normalized_sum",
}
#: fuzzylite aggregation S-norm -> fuzzytune aggregation (``Minimum`` refused: see module doc).
AGGREGATIONS = {"Maximum": "max", "AlgebraicSum": "probor", "UnboundedSum": "sum"} | {
    k: v for k, v in DISJUNCTIONS.items() if k not in SNORMS
}
#: fuzzylite defuzzifier -> fuzzytune defuzzification.
DEFUZZIFIERS = {
    "Centroid": "centroid",
    "Bisector": "bisector",
    "MeanOfMaximum": "mom",
    "SmallestOfMaximum": "som",
    "LargestOfMaximum": "lom",
}
_WEIGHTED = ("WeightedAverage", "WeightedSum")
#: fuzzylite's default integral-defuzzifier resolution (pyfuzzylite 8).
FL_DEFAULT_RESOLUTION = 1000
_KEYS = {
    "Engine": ("description",),
    "InputVariable": ("description", "enabled", "range", "lock-range", "term"),
    "OutputVariable": (
        "description",
        "enabled",
        "range",
        "lock-range",
        "term",
        "aggregation",
        "accumulation",
        "defuzzifier",
        "default",
        "lock-previous",
    ),
    "RuleBlock": (
        "description",
        "enabled",
        "conjunction",
        "disjunction",
        "implication",
        "activation",
        "rule",
    ),
}
_WORDS = {"is": "is", "not": "not", "and": "and", "or": "or"}
_DEEP = re.compile(rf"(?:(?:\(|\bnot\b)\s*){{{MAX_NESTING + 1}}}")


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------


class _Reader:
    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.draft = Draft(source, "fuzzylite FLL")
        self.notes = self.draft.notes
        self.names: dict[str, str] = {}  # FLL variable name -> fuzzytune name
        self.taken: set[str] = set()
        self.term_names: dict[tuple[str, str], str] = {}
        self.rule_lines: list[tuple[str, int]] = []
        self.block: str = ""
        self.var: DraftVariable | None = None
        self.var_keys: dict[str, int] = {}
        self.block_norms: dict[str, str] = {}
        self.unclipped: list[str] = []
        self.pending_terms: list[tuple[str, str, list[float], int]] = []
        self.linear_terms: list[tuple[DraftVariable, int, str, list[float], int]] = []
        self.text = text
        self.sugeno_outputs: dict[str, int] = {}  # output -> line of its WeightedAverage/Sum
        self.weighted_type: dict[str, tuple[str, bool]] = {}  # output -> (type, written)
        self.tsukamoto: dict[str, int] = {}  # Tsukamoto output (pyfuzzylite 8's) -> its line
        self.hedge_noted = False
        self.grouped: dict[str, tuple[str, int]] = {}  # TS output -> its aggregation
        self.formulas: dict[int, str] = {}  # line -> the formula of a Function term there
        self.locked_outputs: dict[str, int] = {}  # output -> line of its lock-range: true
        m = re.search(r"fuzzylite\s*([\d.]*\d)", text[:400])
        if m:
            self.dialect = f"fuzzylite {m.group(1)}"
        elif re.search(r"^\s*accumulation\s*:", text, re.MULTILINE):
            self.dialect = "fuzzylite 5"  # renamed aggregation in fuzzylite 6
        else:
            self.dialect = "fuzzylite 6 or later"

    def fail(self, line: int | None, message: str) -> NoReturn:
        refuse(self.source, line, message)

    def mean_of_maximum(self, output: str, resolution_given: bool) -> str:
        """fuzzylite 5/6 (C++) average the FIRST maximal plateau (``mom_first``); pyfuzzylite
        8 every maximum (``mom``). A file marked fuzzylite 5/6 (or in fuzzylite 5's syntax)
        is C++'s; an unmarked one is too when its defuzzifier carries a resolution (the C++
        FllExporter always writes it, pyfuzzylite 8 only when it is not 1000). Noted."""
        version = re.fullmatch(r"fuzzylite (\d+)[\d.]*", self.dialect)
        cpp = version is not None and version.group(1) in ("5", "6")
        ours = self.text.lstrip().startswith("# written by fuzzytune")  # pyfuzzylite's mom
        if cpp or (self.dialect == "fuzzylite 6 or later" and resolution_given and not ours):
            why = self.dialect if cpp else "its resolution is written, as fuzzylite 6 does"
            self.notes.append(
                f"{output}: MeanOfMaximum read as fuzzylite 5/6 (C++)'s ({why}): the middle "
                "of the first maximal plateau, mom_first (pyfuzzylite 8 and MATLAB average "
                "every maximum: mom)"
            )
            return "mom_first"
        self.notes.append(
            f"{output}: MeanOfMaximum read as pyfuzzylite 8's"
            f" ({'written by fuzzytune' if ours else 'no resolution written'}): the "
            "mean of every maximum, mom (fuzzylite 5/6 (C++) average the first maximal "
            "plateau only: mom_first)"
        )
        return "mom"

    def run(self) -> RuleBase:
        for no, raw in enumerate(split_lines(self.text), start=1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            key, sep, value = line.partition(":")
            key, value = key.strip(), value.strip()
            if not sep:
                self.fail(no, f"expected 'key: value', got {line!r}")
            if key in _KEYS:
                self.open_block(key, value, no)
            elif not self.block:
                self.fail(no, f"expected 'Engine:', 'InputVariable:', ... before {key!r}")
            elif key not in _KEYS[self.block]:
                self.fail(
                    no,
                    f"unknown key {key!r} in {self.block} (expected one of "
                    f"{', '.join(_KEYS[self.block])})",
                )
            else:
                self.entry(key, value, no)
        self.close_variable()
        return self.finish()

    # -- blocks ------------------------------------------------------------------------------
    def open_block(self, key: str, value: str, no: int) -> None:
        self.close_variable()
        self.block = key
        self.var_keys = {}
        if key == "Engine":
            if self.draft.name:
                self.fail(no, "a second 'Engine:' (one engine per file)")
            self.draft.name = value
            return
        if key == "RuleBlock":
            self.block_norms = {}
            return
        if not value:
            self.fail(no, f"expected a variable name after '{key}:'")
        if value in self.names:
            self.fail(no, f"variable {value!r} is declared twice")
        name = identifier(value, self.taken, self.notes, "variable")
        self.names[value] = name
        self.var = DraftVariable(name, (float("nan"), float("nan")), no)
        (self.draft.inputs if key == "InputVariable" else self.draft.outputs).append(self.var)
        if key == "InputVariable":
            self.unclipped.append(name)  # until 'lock-range: true'

    def close_variable(self) -> None:
        var = self.var
        if var is None:
            return
        self.var = None
        if "range" not in self.var_keys:
            self.fail(var.line, f"variable {var.name!r} has no 'range: LOW HIGH'")
        taken: set[str] = set()
        for fl_name, cls, values, no in self.pending_terms:
            tname = identifier(fl_name, taken, self.notes, f"term of {var.name}:")
            self.term_names[(var.name, fl_name)] = tname
            if cls == "Constant":
                if len(values) != 1:
                    self.fail(no, f"term {fl_name!r}: Constant takes 1 parameter")
                term = Term(tname, "constant", {"value": values[0]})
            elif cls == "Function":
                term = self.function_term(fl_name, tname, var, no)
            elif cls == "Linear":
                self.linear_terms.append((var, len(var.terms), tname, values, no))
                term = Term(tname, "constant", {"value": 0.0})  # replaced in finish()
            else:
                term = fl_term(cls, values, tname, var.range, self.source, no, self.notes)
            var.terms.append((term, no))
        self.pending_terms = []
        if self.block == "OutputVariable":
            if "defuzzifier" not in self.var_keys:
                self.fail(var.line, f"output {var.name!r} has no 'defuzzifier:'")
            sugeno = var.name in self.sugeno_outputs
            weighted_mfs = [t.name for t, _ in var.terms
                            if t.kind not in ("constant", "linear", "formula")]  # fmt: skip
            if sugeno and weighted_mfs:
                self.tsukamoto_output(var, weighted_mfs)
            no_agg = var.methods.pop("_no_aggregation", None)
            if sugeno and "aggregation" in var.methods:
                agg_line = var.method_lines.pop("aggregation") or var.line or 0
                self.grouped[var.name] = (str(var.methods.pop("aggregation")), agg_line)
            elif not sugeno and no_agg is not None:
                self.fail(int(str(no_agg)), "aggregation: none: a Takagi-Sugeno/Tsukamoto output, "
                          "but the defuzzifier is not WeightedAverage/WeightedSum")  # fmt: skip
            elif not sugeno and "aggregation" not in var.methods:
                self.fail(var.line, f"output {var.name!r} has no 'aggregation:'")

    def tsukamoto_output(self, var: DraftVariable, mfs: list[str]) -> None:
        """fuzzylite's weighted defuzzifier over membership functions is Tsukamoto: each
        rule's value is where its monotonic term takes the rule's degree. fuzzylite 5/6 (C++)
        and pyfuzzylite 8 compute that point differently (:mod:`fuzzytune.rulebase.tsukamoto`):
        a file marked 5/6, in fuzzylite 5's syntax, or unmarked with the weighted type written
        (the C++ FllExporter always writes it, pyfuzzylite 8 only when not Automatic) is read
        as C++'s (``wtaver_fl6``), any other as pyfuzzylite 8's (``wtaver``). Noted."""
        no = self.sugeno_outputs[var.name]
        if len(mfs) < len(var.terms):
            self.fail(no, f"output {var.name!r}: a weighted defuzzifier over both "
                      f"membership functions ({mfs[0]!r}) and constant/linear terms")  # fmt: skip
        kind, written = self.weighted_type.get(var.name, ("Automatic", False))
        if kind == "TakagiSugeno":
            self.fail(no, f"output {var.name!r}: a TakagiSugeno weighted defuzzifier over "
                      f"membership functions ({mfs[0]!r} ...) takes each term's degree AT the "
                      "rule's degree (fuzzylite's inverse Tsukamoto); fuzzytune has no such "
                      "output")  # fmt: skip
        version = re.fullmatch(r"fuzzylite (\d+)[\d.]*", self.dialect)
        cpp = version is not None and version.group(1) in ("5", "6")
        ours = self.text.lstrip().startswith("# written by fuzzytune")
        method = str(var.methods["defuzzification"])
        if cpp or (self.dialect == "fuzzylite 6 or later" and written and not ours):
            why = self.dialect if cpp else "its weighted type is written, as fuzzylite 6 does"
            var.methods["defuzzification"] = method + "_fl6"
            self.notes.append(f"{var.name}: a weighted defuzzifier over membership functions "
                              f"is fuzzylite's Tsukamoto, read as fuzzylite 5/6 (C++)'s ({why}): "
                              f"{method}_fl6, its formulas for each rule's value (docs/"
                              "rulefile.md)")  # fmt: skip
        else:
            self.tsukamoto[var.name] = no
            self.notes.append(f"{var.name}: a weighted defuzzifier over membership functions "
                              "is fuzzylite's Tsukamoto, read as pyfuzzylite 8's (each rule's "
                              f"value is the exact inverse of its term at its degree): "
                              f"{method}")  # fmt: skip

    def function_term(self, fl_name: str, tname: str, var: DraftVariable, no: int) -> Term:
        """fuzzylite ``Function FORMULA`` as a membership function of x (kind ``function``)."""
        where = f"term {fl_name!r}: Function"
        formula = self.formulas[no]
        if self.block == "OutputVariable" and var.name in self.sugeno_outputs:
            # its syntax and the names it reads are the validator's (file:line errors)
            self.notes.append(formula_note(var.name, fl_name, formula))
            return Term(tname, "formula", {}, formula=formula)
        problems = formula_problems(formula)
        if problems:
            self.fail(no, f"{where}: {problems[0][1]}")
        lo, hi = var.range
        if lo < hi:
            with np.errstate(all="ignore"):
                y = formula_values(formula, np.linspace(lo, hi, 1001), clip=False)
            if ((y < 0.0) | (y > 1.0)).any():
                self.notes.append(
                    f"term {fl_name!r} of {var.name}: its formula takes values from "
                    f"{fmt(float(np.nanmin(y)))} to {fmt(float(np.nanmax(y)))} on the range; "
                    "fuzzytune clips memberships to [0, 1], fuzzylite uses them as they are"
                )
        return Term(tname, "function", {}, formula=formula)

    def boolean(self, value: str, no: int, key: str) -> bool:
        if value not in ("true", "false"):
            self.fail(no, f"{key}: expected true or false, got {value!r}")
        return value == "true"

    def entry(self, key: str, value: str, no: int) -> None:
        if key in self.var_keys and key not in ("term", "rule"):
            self.fail(no, f"{key!r} given twice in this {self.block} (line {self.var_keys[key]})")
        self.var_keys.setdefault(key, no)
        if self.block == "Engine":
            self.draft.description = value
        elif self.block == "RuleBlock":
            self.rule_block_entry(key, value, no)
        else:
            self.variable_entry(key, value, no)

    def variable_entry(self, key: str, value: str, no: int) -> None:
        var = self.var
        assert var is not None
        if key == "description":
            var.description = value
        elif key == "enabled":
            if not self.boolean(value, no, key):
                self.fail(no, "enabled: false (a disabled variable) is not expressible")
        elif key == "range":
            parts = value.split()
            if len(parts) != 2:
                self.fail(no, f"range: expected two numbers LOW HIGH, got {value!r}")
            lo, hi = (parse_number(p, self.source, no, "range", special=True) for p in parts)
            var.range, var.range_line = (lo, hi), no
        elif key == "lock-range":
            if self.block == "InputVariable" and self.boolean(value, no, key):
                if var.name in self.unclipped:
                    self.unclipped.remove(var.name)
            elif self.boolean(value, no, key):  # an output's clip: fuzzytune.formats._locks
                self.locked_outputs[var.name] = no
        elif key == "term":
            parts = value.split()
            if len(parts) < 2:
                self.fail(no, f"term: expected 'NAME Class PARAMETERS...', got {value!r}")
            if parts[1] == "Function":
                text = value.split(None, 2)[2] if len(parts) > 2 else ""
                self.formulas[no] = text.strip()
                self.pending_terms.append((parts[0], parts[1], [], no))
                return
            if parts[1] in ("Constant", "Linear") and self.block != "OutputVariable":
                self.fail(no, f"term {parts[0]!r}: {parts[1]} is a Takagi-Sugeno output term")
            check_count(self.source, no, "terms in one variable", len(self.pending_terms) + 1,
                        MAX_TERMS)  # fmt: skip
            values = [parse_number(p, self.source, no, f"term {parts[0]!r}", special=True)
                      for p in parts[2:]]  # fmt: skip
            if any(fl == parts[0] for fl, *_ in self.pending_terms):
                # fuzzylite (C++) 6 resolves a rule's term to the first of that name,
                # pyfuzzylite 8 to the last (each as its own .fld shows): ambiguous
                self.fail(no, f"term {parts[0]!r} is declared twice in {var.name!r}; fuzzylite "
                          "6 rules name the first such term, pyfuzzylite 8 rules the "
                          "last")  # fmt: skip
            self.pending_terms.append((parts[0], parts[1], values, no))
        elif key in ("aggregation", "accumulation"):  # fuzzylite 5 said accumulation
            if value in ("", "none"):
                var.methods["_no_aggregation"] = no  # a Takagi-Sugeno output (checked later)
                return
            if value == "Minimum":
                self.fail(
                    no,
                    f"{key}: Minimum: fuzzylite folds the aggregation from 0, so its "
                    "Minimum is identically 0; fuzzytune's min aggregation means something else",
                )
            if value not in AGGREGATIONS:
                self.fail(no, f"{key}: {value!r} is not one of {', '.join(AGGREGATIONS)}")
            var.set_method("aggregation", AGGREGATIONS[value], no, self.source)
        elif key == "defuzzifier":
            parts = value.split()
            name = parts[0] if parts else ""
            if name in _WEIGHTED:
                kind = parts[1] if len(parts) > 1 else "Automatic"
                if kind not in ("TakagiSugeno", "Automatic", "Tsukamoto") or len(parts) > 2:
                    self.fail(no, f"defuzzifier: {value!r}: expected {name} [Automatic | "
                              "TakagiSugeno | Tsukamoto]")  # fmt: skip
                self.weighted_type[var.name] = (kind, len(parts) > 1)
                method = "wtaver" if name == "WeightedAverage" else "wtsum"
                var.set_method("defuzzification", method, no, self.source)
                self.sugeno_outputs[var.name] = no
                return
            if name not in DEFUZZIFIERS:
                self.fail(no, f"defuzzifier: {value!r} is not one of {', '.join(DEFUZZIFIERS)}")
            resolution = FL_DEFAULT_RESOLUTION
            if len(parts) > 2 or (len(parts) == 2 and not re.fullmatch(r"\d+", parts[1])):
                self.fail(no, f"defuzzifier: expected '{name} [RESOLUTION]', got {value!r}")
            if len(parts) == 2:
                resolution = int(parts[1])
            method = DEFUZZIFIERS[name]
            if name == "MeanOfMaximum":
                method = self.mean_of_maximum(var.name, len(parts) == 2)
            var.set_method("defuzzification", method, no, self.source)
            # fuzzylite integrates on N midpoints, step (high - low) / N; fuzzytune samples
            # N + 1 points with the same step where it samples (docs/interchange.md).
            var.set_method("resolution", resolution + 1, no, self.source)
        elif key == "default":
            v = parse_number(value, self.source, no, "default", special=True)
            if v == v:  # nan means "no default": fuzzylite's output is nan, fuzzytune refuses
                var.default, var.default_line = v, no
        elif key == "lock-previous" and self.boolean(value, no, key):
            var.hold_previous = True
            self.notes.append(hold_note(var.name, f"line {no}: lock-previous: true",
                                        "fuzzylite"))  # fmt: skip

    def rule_block_entry(self, key: str, value: str, no: int) -> None:
        if key == "description":
            return
        if key == "enabled":
            if not self.boolean(value, no, key):
                self.fail(no, "enabled: false (a disabled rule block) is not expressible")
        elif key in ("conjunction", "disjunction", "implication"):
            table = DISJUNCTIONS if key == "disjunction" else CONJUNCTIONS
            if value in ("", "none"):
                self.block_norms[key] = "none"
                return
            if value not in table:
                self.fail(no, f"{key}: {value!r} is not one of {', '.join(table)} (or none)")
            attr = {"conjunction": "and_", "disjunction": "or_", "implication": "implication"}
            self.block_norms[key] = table[value]
            self.draft.set_method(attr[key], table[value], no)
        elif key == "activation" and value in CONJUNCTIONS:
            # fuzzylite 5 (QtFuzzyLite 1) called the implication T-norm "activation"
            self.draft.set_method("implication", CONJUNCTIONS[value], no)
            self.notes.append(f"line {no}: fuzzylite 5 'activation: {value}' read as implication")
        elif key == "activation":
            if value not in ("", "none", "General"):
                self.fail(
                    no,
                    f"activation: {value!r}: fuzzytune fires every rule (fuzzylite's General "
                    "activation) and has no other",
                )
        elif key == "rule":
            self.rule_lines.append((value, no))
            check_count(self.source, no, "rules", len(self.rule_lines), MAX_RULES)

    # -- rules -------------------------------------------------------------------------------
    def finish(self) -> RuleBase:
        if not self.draft.inputs:
            self.fail(None, "no InputVariable")
        if not self.draft.outputs:
            self.fail(None, "no OutputVariable")
        n_in = len(self.draft.inputs)
        for var, k, tname, values, no in self.linear_terms:
            if len(values) != n_in + 1:
                self.fail(no, f"term {tname!r}: Linear takes one coefficient per input and the "
                          f"constant ({n_in + 1}), got {len(values)}")  # fmt: skip
            var.terms[k] = (Term(tname, "linear", {}, coefficients=tuple(values)), no)
        mamdani = [v for v in self.draft.outputs if v.name not in self.sugeno_outputs]
        if "implication" not in self.draft.methods:
            if mamdani:
                self.fail(None, "no implication (Minimum or AlgebraicProduct) in a RuleBlock, "
                          f"which Mamdani output {mamdani[0].name!r} needs")  # fmt: skip
            self.notes.append("no implication: a Takagi-Sugeno system does not use one")
        for text, no in self.rule_lines:
            self.draft.rules.append((self.rule(text, no), no))
        self.chain_stages()
        for name, line in self.tsukamoto.items():
            concluded: set[str] = set()
            for rule, _ in self.draft.rules:
                for out, term in rule.consequents:
                    if out == name and term in concluded:
                        self.fail(line, f"output {name!r}: term {term!r} is concluded by several "
                                  "rules; pyfuzzylite 8's Tsukamoto sums their degrees first "
                                  "(fuzzytune weighs every rule, as fuzzylite 5/6)")  # fmt: skip
                    if out == name:
                        concluded.add(term)
        for name, (agg, line) in self.grouped.items():
            # fuzzylite's weighted defuzzifiers group a term's activations by the aggregation
            # when one is set; fuzzytune weighs every rule (none): equal when each term is
            # concluded by one rule at most
            counts: dict[str, int] = {}
            for rule, _ in self.draft.rules:
                for out, term in rule.consequents:
                    if out == name:
                        counts[term] = counts.get(term, 0) + 1
            many = [t for t, n in counts.items() if n > 1]
            if many:
                self.fail(line, f"output {name!r}: aggregation {agg!r} groups the rules of term "
                          f"{many[0]!r} before the weighted average; fuzzytune weighs every rule "
                          "(aggregation: none)")  # fmt: skip
            self.notes.append(f"{name}: aggregation {agg!r} of a weighted defuzzifier has no "
                              "effect here (each term is concluded by one rule at "
                              "most)")  # fmt: skip
        for dv in self.draft.outputs:
            if dv.name in self.locked_outputs:
                dm = self.draft.methods.get("defuzzification")
                method = dv.methods.get("defuzzification", dm)
                no = self.locked_outputs[dv.name]
                note = output_lock_range(
                    dv, self.draft.inputs, method, self.source, no, "fuzzylite"
                )
                self.notes.append(note)
        self.draft.dialect = self.dialect
        if self.unclipped:
            self.notes.append(
                f"inputs with lock-range: false ({', '.join(self.unclipped)}): fuzzylite "
                "evaluates values outside the range as they are; fuzzytune clips them "
                "(out_of_range = clip)"
            )
        return self.draft.build()

    def chain_stages(self) -> None:
        """Rules that test outputs: fuzzylite fires a block's rules in order, each seeing the
        rules before it; the stages say the same (fuzzytune.rulebase.chain)."""
        rules = [r for r, _ in self.draft.rules]
        outputs = [v.name for v in self.draft.outputs]
        unfed = unfed_output(rules, outputs)
        if unfed is not None:
            k, name = unfed
            self.fail(self.draft.rules[k][1], f"rule: {name!r} is an output; expected an input "
                      "variable (or an output that a rule before this one concludes: a chained "
                      "system)")  # fmt: skip
        staged = assign_stages(rules, outputs)
        if staged != rules:
            self.draft.rules = [(r, no) for r, (_, no) in zip(staged, self.draft.rules)]
            self.notes.append(
                f"rules test outputs (a chained system): fuzzylite fires them in order, each "
                f"seeing the degrees the rules before it gave; read as {staged[-1].stage + 1} "
                "stages (rules.list stage = N) with the same meaning"
            )

    def rule(self, text: str, no: int) -> Rule:
        if _DEEP.search(text):  # cheap, before tokenising; check_nesting is the exact test
            check_nesting(["("] * (MAX_NESTING + 1), self.source, no)
        tokens = re.findall(r"\(|\)|[^\s()]+", text)
        check_nesting(tokens, self.source, no)
        pos = 0
        conclusion_hedges: list[tuple[str, ...]] = []

        def peek() -> str:
            return tokens[pos] if pos < len(tokens) else ""

        def take(expected: str | None = None, what: str = "") -> str:
            nonlocal pos
            tok = peek()
            if expected is not None and tok != expected:
                got = repr(tok) if tok else "end of rule"
                self.fail(no, f"rule: expected '{expected}'{what}, got {got}")
            if not tok:
                self.fail(no, f"rule: expected {what or 'more'}, got end of rule")
            pos += 1
            return tok

        def proposition(pool: str) -> tuple[str, str, int]:
            fl_var = take(what="a variable")
            var = self.names.get(fl_var)
            kinds = self.draft.inputs if pool == "input" else self.draft.outputs
            if pool == "input":  # a condition may test an output too (a chained system)
                kinds = self.draft.inputs + self.draft.outputs
            if var is None or var not in {v.name for v in kinds}:
                other = "an output" if pool == "input" else "an input"
                why = f"is {other}" if var is not None else "is not declared"
                self.fail(no, f"rule: {fl_var!r} {why}; expected an {pool} variable")
            take("is", f" after {fl_var!r}")
            hedges: list[str] = []
            while peek() in FL_HEDGES and not (hedges and hedges[-1] == "any"):
                hedges.append(take())
            if pool == "output":
                if "not" in hedges:
                    self.fail(no, "rule: a negated consequent ('then y is not t') is refused")
                # fuzzylite's hedges on a conclusion act on the rule's degree (Rule.hedges)
                conclusion_hedges.append(tuple(hedges))
                if hedges:
                    fl_term_name = take(what=f"a term of {fl_var!r}")
                    term = self.term_names.get((var, fl_term_name))
                    if term is None:
                        self.fail(no, f"rule: {fl_term_name!r} is not a term of {fl_var!r}")
                    return var, term, 0
            # leading nots are fuzzytune's not (the outermost hedges); the rest is a term
            negations = 0
            while hedges and hedges[0] == "not":
                hedges.pop(0)
                negations += 1
            dv = next((d for d in self.draft.inputs if d.name == var), None)
            if hedges and hedges[-1] == "any":
                assert dv is not None  # 'any' is read on inputs only (pool input)
                return var, hedged_term(dv, "", hedges, self.notes, no), negations
            fl_term_name = take(what=f"a term of {fl_var!r}")
            term = self.term_names.get((var, fl_term_name))
            if term is None:
                self.fail(no, f"rule: {fl_term_name!r} is not a term of {fl_var!r}")
            if hedges:
                if dv is None:  # a hedged output in a condition (a chained system)
                    self.fail(no, f"rule: hedges on output {fl_var!r} in a condition are "
                              "not read")  # fmt: skip
                term = hedged_term(dv, term, hedges, self.notes, no)
            return var, term, negations

        def primary() -> Expr:
            if peek() == "(":
                take("(")
                e: Expr = disjunction()
                take(")", " to close '('")
                return e
            var, term, negations = proposition("input")
            e = Is(var, term)
            for _ in range(negations):
                e = Not(e)
            return e

        def conjunction() -> Expr:
            items = [primary()]
            while peek() == "and":
                take()
                items.append(primary())
            return items[0] if len(items) == 1 else And(tuple(items))

        def disjunction() -> Expr:
            items = [conjunction()]
            while peek() == "or":
                take()
                items.append(conjunction())
            return items[0] if len(items) == 1 else Or(tuple(items))

        take("if", " at the start of the rule")
        antecedent = disjunction()
        take("then", " after the condition")
        consequents = []
        conclusion_hedges.clear()
        while True:
            var, term, _ = proposition("output")
            consequents.append((var, term))
            if peek() != "and":
                break
            take()
        weight = 1.0
        if peek() == "with":
            take()
            weight = parse_number(take(what="a weight"), self.source, no, "rule weight")
        if peek():
            self.fail(no, f"rule: unexpected {peek()!r} after the rule")
        for key, word, cls in (("conjunction", "and", And), ("disjunction", "or", Or)):
            if self.block_norms.get(key, "none") == "none" and _uses(antecedent, cls):
                self.fail(no, f"rule uses '{word}' but the rule block's {key} is none")
        hedges = tuple(conclusion_hedges) if any(conclusion_hedges) else ()
        if hedges and not self.hedge_noted:
            self.hedge_noted = True
            self.notes.append(f"line {no}: hedges on conclusions act on the rule's degree, "
                              "conclusion after conclusion, as fuzzylite's Consequent.modify "
                              "(docs/rulefile.md)")  # fmt: skip
        return Rule(antecedent, tuple(consequents), weight, hedges=hedges)


def _uses(expr: Expr, cls: type) -> bool:
    if isinstance(expr, Is):
        return False
    if isinstance(expr, Not):
        return _uses(expr.expr, cls)
    return isinstance(expr, cls) or any(_uses(i, cls) for i in expr.items)


def _parse(text: str, source: str) -> tuple[RuleBase, list[str], str]:
    reader = _Reader(text, source)
    rb = reader.run()
    return rb, reader.notes, reader.dialect


def loads_fll(text: str, source: str = "<string>") -> RuleBase:
    """Read FLL text as a validated rule base (``InterchangeError``: one line, file:line)."""
    return _parse(text, source)[0]


def _read(path: str | os.PathLike[str]) -> tuple[RuleBase, list[str], str]:
    return parse_file(path, "FLL file", _parse)


def load_fll(path: str | os.PathLike[str]) -> RuleBase:
    """Read an ``.fll`` file as a validated rule base."""
    return _read(path)[0]


def fll_to_toml(path: str | os.PathLike[str]) -> str:
    """An ``.fll`` file as rule-file (TOML) text with header comments on its origin."""
    rb, notes, dialect = _read(path)
    return to_toml(rb, notes, "fuzzylite FLL", dialect)


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------

_INV_T = {v: k for k, v in CONJUNCTIONS.items()}
_INV_S = {v: k for k, v in DISJUNCTIONS.items()}
_INV_AGG = {v: k for k, v in AGGREGATIONS.items()}
_INV_DEF = {v: k for k, v in DEFUZZIFIERS.items()}


def _text(value: str) -> str:
    # '#' starts a comment in FLL and a line end ends the value: free text only loses them
    return " ".join(value.replace("#", " ").split())


def dumps_fll(rb: RuleBase) -> str:
    """Write a rule base as FLL text that fuzzylite reads back with the same meaning.

    Raises ``InterchangeError`` (one line) for what FLL cannot express: ``min`` aggregation
    (fuzzylite folds it from 0), ``out_of_range = "error"``, a term named like a fuzzylite
    hedge, ``not`` over an and/or whose operators are not a De Morgan pair.
    """
    src = simple_name(rb.source or rb.name)
    for var in rb.outputs:
        om = rb.methods_for(var.name)
        if om.defuzzification not in ("wtaver", "wtsum") and om.aggregation not in _INV_AGG:
            refuse(src, None, f"outputs.{var.name}: aggregation {om.aggregation!r} cannot be "
                   f"written as FLL (FLL expresses {', '.join(_INV_AGG)}; "
                   "docs/interchange.md)")  # fmt: skip
        if om.defuzzification in ("wtaver_fl6", "wtsum_fl6"):
            refuse(src, None, f"outputs.{var.name}: defuzzification {om.defuzzification!r} "
                   "(fuzzylite 5/6's Tsukamoto formulas) cannot be written as FLL: pyfuzzylite "
                   "8 reads its Tsukamoto as the exact inverses (wtaver / wtsum)")  # fmt: skip
        if var.output_type == "mamdani" and om.defuzzification in ("wtaver", "wtsum"):
            concluded = [t for r in rb.rules for o, t in r.consequents if o == var.name]
            if len(set(concluded)) < len(concluded):
                refuse(src, None, f"outputs.{var.name}: a Tsukamoto output with a term "
                       "concluded by several rules cannot be written as FLL (pyfuzzylite 8 sums "
                       "their degrees first; fuzzytune weighs every rule)")  # fmt: skip
        if om.defuzzification == "mom_first":
            refuse(src, None, f"outputs.{var.name}: defuzzification 'mom_first' cannot be "
                   "written as FLL: its MeanOfMaximum is every maximum in pyfuzzylite 8, the "
                   "first maximal plateau in fuzzylite 5/6 (C++) only (use mom)")  # fmt: skip
    check_methods(rb, {"out_of_range": ("clip",)}, "FLL")
    if "x" in rb.input_names + rb.output_names and any(
        t.kind in ("function", "formula") for v in rb.inputs + rb.outputs for t in v.terms
    ):
        refuse(src, None, "a variable named 'x' with function terms: fuzzylite reserves x for "
               "the point a Function is evaluated at; rename the variable")  # fmt: skip
    for var in rb.inputs + rb.outputs:
        for term in var.terms:
            if term.name in FL_HEDGES or term.name in ("if", "then", "with"):
                refuse(src, None, f"term {var.name}.{term.name}: fuzzylite reads it as a hedge")
            if term.kind not in KIND_TO_FL and term.kind != "hedge":
                refuse(src, None, f"term {var.name}.{term.name}: fuzzylite has no {term.kind} "
                       "term")  # fmt: skip
            power = [h for h in term.hedges if h.startswith("power ")]
            if power:
                refuse(src, None, f"term {var.name}.{term.name}: the hedge '{power[0]}' has no "
                       "fuzzylite hedge (fuzzylite's: any, extremely, not, seldom, somewhat, "
                       "very)")  # fmt: skip
    for rule in rb.rules:
        power = [h for hs in rule.hedges for h in hs if h.startswith("power ")]
        if power:
            refuse(src, None, f"{rule.label or 'a rule'}: the hedge '{power[0]}' on a "
                   "conclusion has no fuzzylite hedge (fuzzylite's: any, extremely, seldom, "
                   "somewhat, very)")  # fmt: skip
    m = rb.methods
    lines = [
        f"# written by fuzzytune from {src} (numbers exact; docs/interchange.md)",
        f"Engine: {_text(rb.name)}",
    ]
    if rb.description:
        lines.append(f"  description: {_text(rb.description)}")
    for var in rb.inputs:
        lines.append(f"InputVariable: {var.name}")
        if var.description:
            lines.append(f"  description: {_text(var.description)}")
        lines += [
            "  enabled: true",
            f"  range: {fmt(var.range[0])} {fmt(var.range[1])}",
            "  lock-range: true",
        ]
        lines += _terms(var.terms)
    for var in rb.outputs:
        om = rb.methods_for(var.name)
        lines.append(f"OutputVariable: {var.name}")
        if var.description:
            lines.append(f"  description: {_text(var.description)}")
        if om.defuzzification in ("wtaver", "wtsum"):
            cls = "WeightedAverage" if om.defuzzification == "wtaver" else "WeightedSum"
            kind = "Tsukamoto" if var.output_type == "mamdani" else "TakagiSugeno"
            method_lines = ["  aggregation: none", f"  defuzzifier: {cls} {kind}"]
        else:
            method_lines = [
                f"  aggregation: {_INV_AGG[om.aggregation]}",
                f"  defuzzifier: {_INV_DEF[om.defuzzification]} {om.resolution - 1}",
            ]
        lines += [
            "  enabled: true",
            f"  range: {fmt(var.range[0])} {fmt(var.range[1])}",
            "  lock-range: false",
            *method_lines,
            f"  default: {fmt(var.default) if var.default is not None else 'nan'}",
            f"  lock-previous: {'true' if var.hold_previous else 'false'}",
        ]
        lines += _terms(var.terms)
    lines += [
        "RuleBlock: rules",
        "  enabled: true",
        f"  conjunction: {_INV_T[m.and_]}",
        f"  disjunction: {_INV_S[m.or_]}",
        f"  implication: {_INV_T[m.implication]}",
        "  activation: General",
    ]
    for rule in in_stage_order(rb.rules, [r.stage for r in rb.rules]):
        where = rule.label or "a rule"
        expr = _hedges_spelled(rb, push_negations(rule.antecedent, m.and_, m.or_, src, where))
        hedges = rule.hedges or ((),) * len(rule.consequents)  # fuzzylite's, same meaning
        then = " and ".join(
            " ".join((o, "is", *h, t)) for (o, t), h in zip(rule.consequents, hedges)
        )
        text = f"  rule: if {write_expr(expr, _WORDS)} then {then}"
        if rule.weight != 1.0:
            text += f" with {fmt(rule.weight)}"
        lines.append(text)
    return "\n".join(lines) + "\n"


def _hedges_spelled(rb: RuleBase, expr: Expr) -> Expr:
    """``x is h`` with ``h`` a hedge term -> ``x is very extremely base`` (fuzzylite's words;
    hedge terms are not declared in FLL)."""
    if isinstance(expr, Is):
        var = next((v for v in rb.inputs if v.name == expr.variable), None)
        if var is not None and expr.term in var.term_names:
            t = var.term(expr.term)
            if t.kind == "hedge" and t.base is not None:
                return Is(expr.variable, f"{' '.join(t.hedges)} {t.base.name}")
        return expr
    if isinstance(expr, Not):
        return Not(_hedges_spelled(rb, expr.expr))
    return type(expr)(tuple(_hedges_spelled(rb, i) for i in expr.items))


def _terms(terms: tuple) -> list[str]:
    out = []
    for term in terms:
        if term.kind == "hedge":
            continue  # written in the rules as fuzzylite hedges (_hedges_spelled)
        cls = KIND_TO_FL[term.kind]
        if term.kind == "pwl":
            values = " ".join(f"{fmt(x)} {fmt(y)}" for x, y in term.points)
        elif term.kind == "linear":
            values = " ".join(fmt(c) for c in term.coefficients)
        elif term.kind == "constant":
            values = fmt(term.params["value"])
        elif term.kind in ("function", "formula"):  # fuzzylite's spelling of unary minus: .-
            values = parse_formula(term.formula).fuzzylite_text()
        elif term.kind == "binary":  # fuzzylite compares the direction with the start
            side = "inf" if term.params["direction"] > 0 else "-inf"
            values = f"{fmt(term.params['start'])} {side}"
        else:
            values = " ".join(fmt(term.params[p]) for p in FL_KINDS[cls][1])
        out.append(f"  term: {term.name} {cls} {values}")
    return out


def save_fll(rb: RuleBase, path: str | os.PathLike[str]) -> None:
    """Write :func:`dumps_fll` to ``path``."""
    from fuzzytune.formats._interchange import write_file

    write_file(path, dumps_fll(rb))
