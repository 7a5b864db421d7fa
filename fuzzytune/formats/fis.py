"""MATLAB Fuzzy Logic Toolbox ``.fis`` files <-> :class:`~fuzzytune.rulebase.model.RuleBase`.

The only module that knows the FIS syntax: INI-like sections ``[System]``, ``[Input1]``...,
``[Output1]``..., ``[Rules]``; ``Key=value`` lines with 'quoted' strings and ``[1 2 3]``
vectors; one rule per line, ``1 -2, 3 (0.5) : 1`` = input MF indices (0: not tested,
negative: NOT), output MF indices, ``(weight)``, ``: 1`` (AND) or ``: 2`` (OR)::

    [System]
    Name='tipper'
    Type='mamdani'
    NumInputs=2
    NumOutputs=1
    NumRules=3
    AndMethod='min'
    ...
    [Input1]
    Name='service'
    Range=[0 10]
    NumMFs=3
    MF1='poor':'gaussmf',[1.5 0]

Mamdani and Sugeno (``constant``/``linear`` outputs, ``wtaver``/``wtsum``) systems are read,
as MATLAB, Octave's fuzzy-logic-toolkit and fuzzylite 3 to 6 write them (the dialect and its
defaults are named in the imported file's header: ``docs/interchange.md``). Refused (one line
``file:line: construct``): type-2 and hybrid systems (fuzzylite's ``Type='tsukamoto'`` is
read: fuzzylite 5/6's Tsukamoto, ``wtaver_fl6``), custom (user-written)
methods and MF kinds, negated consequents, counts that disagree with what the file holds. A
rule file whose default is not the middle of the output range cannot be written as FIS
(MATLAB returns the middle when no rule fires). Rules must be what FIS can say: one
connective over distinct inputs, each possibly negated (``not`` over and/or is rewritten by
De Morgan when exact).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from typing import NoReturn

from fuzzytune.formats._interchange import (
    MAX_RULES,
    MAX_TERMS,
    MAX_VARIABLES,
    Draft,
    DraftVariable,
    InterchangeError,
    check_count,
    check_methods,
    fl_term,
    flat_connective,
    fmt,
    formula_note,
    hedged_term,
    hold_note,
    identifier,
    parse_file,
    parse_number,
    push_negations,
    refuse,
    resolution_note,
    simple_name,
    split_lines,
    to_toml,
    write_file,
)
from fuzzytune.rulebase.mf_kinds import MF_KINDS, formula_problems, power_hedge
from fuzzytune.rulebase.model import AND_METHODS as MODEL_AND_METHODS
from fuzzytune.rulebase.model import IMPLICATION_METHODS as MODEL_IMPLICATION_METHODS
from fuzzytune.rulebase.model import NORM_AGGREGATIONS, And, Is, Not, Or, Rule, RuleBase, Term
from fuzzytune.rulebase.model import OR_METHODS as MODEL_OR_METHODS

__all__ = [
    "InterchangeError",
    "load_fis",
    "loads_fis",
    "dumps_fis",
    "save_fis",
    "fis_to_toml",
    "MF_TYPES",
]

#: MATLAB MF type -> (fuzzytune kind, fuzzytune parameter per MATLAB parameter position).
MF_TYPES: dict[str, tuple[str, tuple[str, ...]]] = {
    "trimf": ("tri", ("a", "b", "c")),
    "trapmf": ("trap", ("a", "b", "c", "d")),
    "gaussmf": ("gauss", ("sigma", "mean")),
    "gauss2mf": ("gauss2", ("sigma1", "mean1", "sigma2", "mean2")),
    "gbellmf": ("gbell", ("width", "slope", "center")),
    "sigmf": ("sigmoid", ("slope", "center")),
    "dsigmf": ("dsigmoid", ("slope1", "center1", "slope2", "center2")),
    "psigmf": ("psigmoid", ("slope1", "center1", "slope2", "center2")),
    "smf": ("s", ("a", "b")),
    "zmf": ("z", ("a", "b")),
    "pimf": ("pi", ("a", "b", "c", "d")),
}
_KIND_TO_MF = {kind: mf for mf, (kind, _) in MF_TYPES.items()}
_LINEAR = ("linsmf", "linzmf")  # read as an equivalent trap on the range
_SUGENO_MF = ("constant", "linear")
#: fuzzylite's .fis names of its own term classes (FisExporter/FisImporter)
_FL_MF = {"rampmf": "Ramp", "rectmf": "Rectangle", "binarymf": "Binary", "concavemf": "Concave",
          "cosinemf": "Cosine", "spikemf": "Spike"}  # fmt: skip
#: fuzzytune kinds written with fuzzylite's .fis names (fuzzylite reads them, MATLAB does not);
#: parameters in fuzzylite's order (pyfuzzylite ``term.py``), Binary's direction as inf/-inf
_KIND_TO_FL_MF = {"binary": "binarymf", "concave": "concavemf", "cosine": "cosinemf",
                  "spike": "spikemf"}  # fmt: skip
_FL_UNMAPPED_MF: tuple[str, ...] = ()  # fuzzylite's 'function' is read (kind function)
#: MATLAB's, then fuzzylite's norms under the names its FIS exporter writes (spec.norms)
AND_METHODS = MODEL_AND_METHODS
OR_METHODS = MODEL_OR_METHODS
IMP_METHODS = MODEL_IMPLICATION_METHODS
AGG_METHODS = ("max", "sum", "probor", *NORM_AGGREGATIONS)
DEFUZZ_METHODS = ("centroid", "bisector", "mom", "som", "lom")
SUGENO_DEFUZZ = ("wtaver", "wtsum")
#: fuzzylite's FisImporter: the fraction of an MF index -> hedges (translateProposition)
_FIS_HEDGES = {0.05: ("somewhat",), 0.2: ("very",), 0.3: ("extremely",), 0.4: ("very", "very"),
               0.99: ("any",)}  # fmt: skip
_SYSTEM_KEYS = (
    "Name",
    "Type",
    "Version",
    "NumInputs",
    "NumOutputs",
    "NumRules",
    "AndMethod",
    "OrMethod",
    "ImpMethod",
    "AggMethod",
    "DefuzzMethod",
    "DisableStructuralChecks",
    "TypeReductionMethod",  # type-2 files: refused by their Type
)
_VAR_KEYS = ("Name", "Range", "NumMFs", "Enabled", "LockRange")
#: fuzzylite (3 to 6) writes and reads these in [OutputN] too
_OUT_KEYS = _VAR_KEYS + ("Default", "LockPrevious", "LockValid")
_SECTION = re.compile(r"\[\s*(System|Input(\d+)|Output(\d+)|Rules)\s*\]", re.IGNORECASE)
_MF_LINE = re.compile(r"MF(\d+)\s*=\s*'([^']*)'\s*:\s*'([^']*)'\s*,\s*\[([^\]]*)\]\s*")


class _Reader:
    def __init__(self, text: str, source: str) -> None:
        self.hedge_noted = False
        self.conclusion_hedge_noted = False
        self.split_noted = False
        self.current_output = ""
        self.text = text
        self.source = source
        self.draft = Draft(source, "MATLAB FIS")
        self.sugeno = False
        self.tsukamoto = False
        self.notes = self.draft.notes
        self.system: dict[str, tuple[str, int]] = {}
        self.vars: dict[tuple[str, int], dict] = {}
        self.rule_lines: list[tuple[str, int]] = []

    def fail(self, line: int | None, message: str) -> NoReturn:
        refuse(self.source, line, message)

    # -- values ------------------------------------------------------------------------------
    def string(self, value: str, no: int, key: str) -> str:
        m = re.fullmatch(r"'([^']*)'", value.strip())
        if not m:
            self.fail(no, f"{key}: expected a 'quoted' string, got {value.strip()!r}")
        return m.group(1)

    def integer(self, value: str, no: int, key: str) -> int:
        if not re.fullmatch(r"\s*\d+\s*", value):
            self.fail(no, f"{key}: expected a whole number, got {value.strip()!r}")
        return int(value)

    def vector(self, body: str, no: int, what: str) -> list[float]:
        parts = [p for p in re.split(r"[\s,;]+", body.strip()) if p]
        return [parse_number(p, self.source, no, what, special=True) for p in parts]

    # -- structure ---------------------------------------------------------------------------
    def run(self) -> RuleBase:
        section: tuple[str, int] | None = None
        for no, raw in enumerate(split_lines(self.text), start=1):
            line = raw.strip()
            if not line or line.startswith(("%", "#")):
                continue
            m = _SECTION.fullmatch(line)
            if m:
                name = m.group(1).lower()
                if m.group(2):
                    section = ("input", int(m.group(2)))
                elif m.group(3):
                    section = ("output", int(m.group(3)))
                else:
                    section = (name, 0)
                if section[1] > MAX_VARIABLES:
                    check_count(self.source, no, "variables", section[1], MAX_VARIABLES)
                if section in self.vars or (section[0] == "system" and self.system):
                    self.fail(no, f"section {line} appears twice")
                if section[0] in ("input", "output"):
                    self.vars[section] = {"line": no, "mfs": {}}
                if section[0] == "system":
                    self.system["_line"] = ("", no)
                continue
            if line.startswith("["):
                self.fail(no, f"unknown section {line} (expected [System], [InputN], "
                          "[OutputN] or [Rules])")  # fmt: skip
            if section is None:
                self.fail(no, f"expected [System] before {line!r}")
            if section[0] == "rules":
                self.rule_lines.append((line, no))
                check_count(self.source, no, "rules", len(self.rule_lines), MAX_RULES)
                continue
            if section[0] in ("input", "output"):
                mf = _MF_LINE.fullmatch(line)
                if mf:
                    index = int(mf.group(1))
                    if index in self.vars[section]["mfs"]:
                        self.fail(no, f"MF{index} is given twice")
                    check_count(self.source, no, "terms in one variable", index, MAX_TERMS)
                    self.vars[section]["mfs"][index] = (mf.group(2), mf.group(3), mf.group(4), no)
                    continue
                if line.startswith("MF"):
                    self.fail(no, f"expected MFk='name':'type',[parameters], got {line!r}")
            key, sep, value = line.partition("=")
            key = key.strip()
            if not sep:
                self.fail(no, f"expected Key=value, got {line!r}")
            known = {"system": _SYSTEM_KEYS, "input": _VAR_KEYS}.get(section[0], _OUT_KEYS)
            if key not in known:
                self.fail(no, f"unknown key {key!r} (expected one of {', '.join(known)})")
            store = self.system if section[0] == "system" else self.vars[section]
            if key in store:
                self.fail(no, f"{key} is given twice")
            store[key] = (value, no)
            if section[0] == "system" and key == "Type":
                self.check_type(value, no)  # before type-2 or Sugeno syntax trips anything
        return self.build()

    def check_type(self, value: str, no: int) -> None:
        kind = self.string(value, no, "Type").lower()
        if kind == "hybrid":  # fuzzylite's FIS exporter: Mamdani and Takagi-Sugeno outputs
            self.fail(no, f"Type={value.strip()} (fuzzylite): the file gives one DefuzzMethod "
                      "for all outputs, so how its Takagi-Sugeno outputs are weighed (average "
                      "or sum, grouped or not) is not in it; read the .fll or .fcl "
                      "instead")  # fmt: skip
        self.tsukamoto = kind == "tsukamoto"  # fuzzylite's FIS extension (only it writes it)
        if kind not in ("mamdani", "sugeno", "tsukamoto"):
            self.fail(
                no,
                f"Type={value.strip()}: fuzzytune evaluates type-1 Mamdani and Sugeno systems only",
            )
        self.sugeno = kind == "sugeno"

    def need(self, store: dict, key: str, where: str, line: int | None) -> tuple[str, int]:
        if key not in store:
            self.fail(line, f"{where}: missing {key}=")
        return store[key]

    def build(self) -> RuleBase:
        s = self.system
        if "_line" not in s:
            self.fail(None, "no [System] section")
        sys_line = s["_line"][1]
        self.check_type(*self.need(s, "Type", "[System]", sys_line))
        if "Name" in s:
            self.draft.name = self.string(*s["Name"], "Name")
        dialect = self.dialect()
        self.draft.dialect = dialect
        defuzz = (
            SUGENO_DEFUZZ
            if self.tsukamoto
            else DEFUZZ_METHODS + (SUGENO_DEFUZZ if self.sugeno else ())
        )
        methods = (
            ("AndMethod", "and_", AND_METHODS),
            ("OrMethod", "or_", OR_METHODS),
            ("ImpMethod", "implication", IMP_METHODS),
            ("AggMethod", "aggregation", AGG_METHODS),
            ("DefuzzMethod", "defuzzification", defuzz),
        )
        uses = self.connectives_used()
        for key, attr, allowed in methods:
            weighted = self.sugeno or self.tsukamoto
            if weighted and key in ("ImpMethod", "AggMethod") and key not in s:
                continue  # not used by a Sugeno system
            value, no = self.need(s, key, "[System]", sys_line)
            name = self.string(value, no, key)
            if key in ("AndMethod", "OrMethod") and name not in allowed and not uses[key]:
                # fuzzylite writes '' for "none"; an operator no rule uses changes nothing
                self.notes.append(
                    f"line {no}: {key}='{name}' ignored: no rule uses "
                    f"{'AND' if key == 'AndMethod' else 'OR'}"
                )
                continue
            if weighted and key in ("ImpMethod", "AggMethod") and name not in allowed:
                self.notes.append(
                    f"line {no}: {key}='{name}' ignored (a Sugeno or Tsukamoto system has no "
                    "implication or aggregation; MATLAB ignores it too)"
                )
                continue
            if name not in allowed:
                self.fail(
                    no,
                    f"{key}='{name}': not a built-in method fuzzytune has (expected one of "
                    f"{', '.join(allowed)}; custom functions cannot be imported)",
                )
            if attr == "defuzzification" and self.tsukamoto:
                # fuzzylite's FisExporter (C++; pyfuzzylite 8 has no FIS): its Tsukamoto
                self.notes.append(
                    f"line {no}: Type='tsukamoto' with DefuzzMethod='{name}' is fuzzylite's "
                    f"Tsukamoto, read as fuzzylite 5/6 (C++)'s: {name}_fl6, its formulas for "
                    "each rule's value (docs/rulefile.md; ImpMethod and AggMethod unused)"
                )
                name = name + "_fl6"
            if attr == "defuzzification" and name == "mom" and dialect.startswith("fuzzylite"):
                name = "mom_first"  # fuzzylite 5/6 (C++)'s MeanOfMaximum: the first plateau
                self.notes.append(
                    f"line {no}: DefuzzMethod='mom' read as fuzzylite 5/6 (C++)'s "
                    f"MeanOfMaximum ({dialect}): the middle of the first maximal plateau, "
                    "mom_first (MATLAB and pyfuzzylite 8 average every maximum: mom)"
                )
            self.draft.set_method(attr, name, no)
        counts = {}
        for key, kind_ in (("NumInputs", "input"), ("NumOutputs", "output")):
            value, no = self.need(s, key, "[System]", sys_line)
            n = self.integer(value, no, key)
            have = sorted(i for k, i in self.vars if k == kind_)
            if have != list(range(1, n + 1)):
                self.fail(
                    no,
                    f"{key}={n} but the file has sections "
                    f"{', '.join(f'[{kind_.title()}{i}]' for i in have) or 'none'}",
                )
            counts[kind_] = n
        taken: set[str] = set()
        for kind_ in ("input", "output"):
            for i in range(1, counts[kind_] + 1):
                var = self.variable(self.vars[(kind_, i)], f"[{kind_.title()}{i}]", taken)
                (self.draft.inputs if kind_ == "input" else self.draft.outputs).append(var)
        self.defaults(dialect)
        if not self.sugeno:
            self.notes.append(resolution_note(dialect))
        value, no = self.need(s, "NumRules", "[System]", sys_line)
        n_rules = self.integer(value, no, "NumRules")
        if n_rules != len(self.rule_lines):
            self.fail(no, f"NumRules={n_rules} but [Rules] has {len(self.rule_lines)} rule lines")
        for text, no in self.rule_lines:
            rule = self.rule(text, no)
            if self.draft.dialect.startswith("Octave") and rule.hedges and len(rule.hedges) > 1:
                # Octave raises each conclusion's degree on its own (eval_rules_sugeno);
                # fuzzytune's conclusion hedges act one after the other: a rule per conclusion
                if not self.split_noted:
                    self.split_noted = True
                    self.notes.append(f"line {no}: a rule with hedged conclusions is read "
                                      "as one rule per conclusion (Octave hedges each "
                                      "conclusion's degree on its own)")  # fmt: skip
                for conclusion, hedge in zip(rule.consequents, rule.hedges):
                    part = dataclasses.replace(rule, consequents=(conclusion,),
                                               hedges=(hedge,) if hedge else ())  # fmt: skip
                    self.draft.rules.append((part, no))
                continue
            self.draft.rules.append((rule, no))
        if self.sugeno and self.draft.dialect.startswith("Octave"):
            self.octave_sugeno_grouping()
        return self.draft.build()

    def octave_sugeno_grouping(self) -> None:
        """Octave's aggregate_output_sugeno merges the rules whose values share a location
        with AggMethod, then takes the weighted average: with 'sum' that is fuzzytune's
        per-rule weighted average exactly; with another method it differs where two rules
        give the same value (one term concluded twice, or equal constants): refused there."""
        agg = str(self.draft.methods.get("aggregation", "sum"))
        if agg == "sum":
            return
        line = self.draft.method_lines.get("aggregation")
        for var in self.draft.outputs:
            seen: dict[object, int] = {}
            for rule, _ in self.draft.rules:
                for out, term in rule.consequents:
                    if out != var.name:
                        continue
                    t = next(t for t, _ in var.terms if t.name == term)
                    key: object = t.params["value"] if t.kind == "constant" else term
                    seen[key] = seen.get(key, 0) + 1
            shared = [k for k, n in seen.items() if n > 1]
            if shared:
                self.fail(line, f"AggMethod='{agg}' with Takagi-Sugeno output {var.name!r}: "
                          "Octave's fuzzy-logic-toolkit merges the rules whose values share a "
                          f"location ({shared[0]!r} is given by several rules) with it before "
                          "the weighted average; fuzzytune weighs every rule (exact for "
                          "AggMethod='sum' only)")  # fmt: skip
        self.notes.append(f"AggMethod='{agg}': Octave merges the rules of a Takagi-Sugeno output "
                          "that give the same value; no two rules here give the same constant "
                          "or term, so the per-rule weighted average is the same")  # fmt: skip

    def connectives_used(self) -> dict[str, bool]:
        """Whether any rule combines two or more inputs with AND (``: 1``) or OR (``: 2``)."""
        used = {"AndMethod": False, "OrMethod": False}
        n_in = int(self.system["NumInputs"][0]) if re.fullmatch(
            r"\s*\d+\s*", self.system.get("NumInputs", ("x", 0))[0]) else 0  # fmt: skip
        for text, _ in self.rule_lines:
            m = re.fullmatch(r"([-\d\s.,]*)\(\s*([^)]*)\)\s*:\s*(\d+)(?:\.0*)?\s*", text)
            if not m:
                continue
            idx = [p for p in re.split(r"[\s,]+", m.group(1).strip()) if p][:n_in]
            tested = sum(1 for p in idx if re.fullmatch(r"-?0*[1-9]\d*(?:\.0*)?", p))
            if tested > 1:
                used["AndMethod" if m.group(3) == "1" else "OrMethod"] = True
        return used

    def dialect(self) -> str:
        """Which tool wrote the file, from its comments (the defaults depend on it)."""
        m = re.search(r"generated with fuzzylite\s*([\d.]*\d)", self.text)
        if m:
            return f"fuzzylite {m.group(1)}"
        if "fuzzy-logic-toolkit" in self.text:
            return "Octave fuzzy-logic-toolkit"
        fl_keys = ("Default", "LockPrevious", "LockValid", "LockRange", "Enabled")
        if any(key in v for v in self.vars.values() for key in fl_keys):
            return "fuzzylite 3-5"  # keys of fuzzylite 3-5's FisExporter, not MATLAB's
        return "MATLAB"

    def defaults(self, dialect: str) -> None:
        """Each output's value when no rule fires, as the writing tool returns it."""
        given = []
        stores = [self.vars[("output", i + 1)] for i in range(len(self.draft.outputs))]
        for var, store in zip(self.draft.outputs, stores):
            if "Default" in store:
                value, no = store["Default"]
                v = parse_number(value, self.source, no, "Default", special=True)
                if v == v:
                    var.default, var.default_line = v, no
                given.append(var.name)
            elif dialect == "MATLAB":
                var.default = 0.5 * (var.range[0] + var.range[1])
                var.default_line = var.line
        if given:
            self.notes.append(
                f"fuzzylite's Default= (fuzzylite 3-5 .fis) read for {', '.join(given)} "
                "(nan = no default)"
            )
        if dialect == "MATLAB":
            self.notes.append(
                "MATLAB returns the middle of an output's range when no rule fires: that is "
                "the default of every output here"
            )
        elif dialect.startswith("Octave"):
            self.notes.append(
                "Octave's fuzzy-logic-toolkit returns NaN when no rule fires (its centroid is "
                "0/0): no default, fuzzytune refuses to evaluate there"
            )
        elif len(given) < len(self.draft.outputs):
            self.notes.append(
                f"{dialect} reads a .fis output without Default= as having no default (nan): "
                "no default, fuzzytune refuses to evaluate where no rule fires"
            )
        if not dialect.startswith("MATLAB"):
            self.notes.append(
                f"inputs outside their range: fuzzytune clips them (out_of_range = clip), as "
                f"MATLAB does; {dialect} may evaluate them as they are, so the two agree inside "
                "the range"
            )
        for var, store in zip(self.draft.outputs, stores):
            for key in ("LockPrevious", "LockValid"):
                if key in store:
                    value, no = store[key]
                    if parse_number(value, self.source, no, key) != 0:
                        var.hold_previous = True
                        self.notes.append(hold_note(var.name, f"line {no}: {key}="
                                                    f"{value.strip()}", dialect))  # fmt: skip
        for store in self.vars.values():
            if "Enabled" in store:
                value, no = store["Enabled"]
                if parse_number(value, self.source, no, "Enabled") != 1:
                    self.fail(no, "Enabled=0 (a disabled variable) is not expressible")

    def variable(self, store: dict, where: str, taken: set[str]) -> DraftVariable:
        line = store["line"]
        value, no = self.need(store, "Name", where, line)
        name = identifier(self.string(value, no, "Name"), taken, self.notes, "variable")
        value, no = self.need(store, "Range", where, line)
        m = re.fullmatch(r"\s*\[([^\]]*)\]\s*", value)
        rng = self.vector(m.group(1), no, "Range") if m else []
        if len(rng) != 2:
            self.fail(no, f"Range: expected [low high], got {value.strip()!r}")
        var = DraftVariable(name, (rng[0], rng[1]), line, range_line=no)
        self.current_output = name
        value, no = self.need(store, "NumMFs", where, line)
        n = self.integer(value, no, "NumMFs")
        mfs = store["mfs"]
        if sorted(mfs) != list(range(1, n + 1)):
            self.fail(no, f"NumMFs={n} but {where} has {len(mfs)} MF lines (MF1..MF{n} expected)")
        term_taken: set[str] = set()
        for i in range(1, n + 1):
            tname, mftype, body, mline = mfs[i]
            tname = identifier(tname, term_taken, self.notes, f"term of {name}:")
            term = self.term(tname, mftype, body, mline, var.range, where.startswith("[Out"))
            var.terms.append((term, mline))
        return var

    def function_term(self, name: str, body: str, no: int, output: bool) -> Term:
        """fuzzylite's ``'function',[FORMULA]``: a membership function of x (kind function)."""
        text = body.strip()
        formula = (text[1:-1] if text.startswith("[") and text.endswith("]") else text).strip()
        if output and self.sugeno:  # a Takagi-Sugeno value: names checked by the validator
            self.notes.append(formula_note(self.current_output, name, formula))
            return Term(name, "formula", {}, formula=formula)
        problems = formula_problems(formula)
        if problems:
            self.fail(no, f"MF '{name}': function: {problems[0][1]}")
        return Term(name, "function", {}, formula=formula)

    def term(self, name: str, mftype: str, body: str, no: int, rng: tuple[float, float],
             output: bool = False) -> Term:  # fmt: skip
        if mftype == "function":  # fuzzylite's FIS: MF1='f':'function',[FORMULA]
            return self.function_term(name, body, no, output)
        values = self.vector(body, no, f"MF '{name}'")
        if mftype in _SUGENO_MF:
            if not output or not self.sugeno:
                self.fail(no, f"MF '{name}': '{mftype}' is a Sugeno output function "
                          "(Type='sugeno' outputs only)")  # fmt: skip
            if mftype == "constant":
                if len(values) != 1:
                    self.fail(no, f"MF '{name}': constant takes 1 parameter, got {len(values)}")
                return Term(name, "constant", {"value": values[0]})
            n_in = len(self.draft.inputs)
            if len(values) == 1 and n_in != 0:
                # MATLAB accepts [c0] only for a system without inputs; refuse, never guess
                self.fail(no, f"MF '{name}': linear takes {n_in + 1} parameters, got 1")
            if len(values) != n_in + 1:
                self.fail(no, f"MF '{name}': linear takes one coefficient per input and the "
                          f"constant ({n_in + 1}), got {len(values)}")  # fmt: skip
            return Term(name, "linear", {}, coefficients=tuple(values))
        if output and self.sugeno:
            self.fail(no, f"MF '{name}': '{mftype}' in a Type='sugeno' system; its outputs are "
                      "'constant' or 'linear'")  # fmt: skip
        if mftype in _FL_MF:
            return fl_term(_FL_MF[mftype], values, name, rng, self.source, no, self.notes)
        if mftype == "discretemf":
            if len(values) < 2 or len(values) % 2:
                self.fail(no, f"MF '{name}': discretemf takes x y pairs, got {len(values)} "
                          "numbers")  # fmt: skip
            pts = tuple(zip(values[0::2], values[1::2]))
            return Term(name, "pwl", {}, points=tuple((float(x), float(y)) for x, y in pts))
        if mftype in _FL_UNMAPPED_MF:
            self.fail(no, f"MF '{name}': fuzzylite's {mftype} has no fuzzytune membership kind")
        if mftype in _LINEAR:
            if len(values) != 2:
                self.fail(no, f"MF '{name}': {mftype} takes 2 parameters, got {len(values)}")
            a, b = values
            if mftype == "linsmf":
                top = max(b, rng[1])
                params = {"a": a, "b": b, "c": top, "d": top}
            else:
                bottom = min(a, rng[0])
                params = {"a": bottom, "b": bottom, "c": a, "d": b}
            self.notes.append(f"MF '{name}': {mftype} [{fmt(a)} {fmt(b)}] written as a trap")
            return Term(name, "trap", params)
        if mftype not in MF_TYPES:
            self.fail(
                no,
                f"MF '{name}': unknown or custom MF type '{mftype}' (fuzzytune reads "
                f"{', '.join(list(MF_TYPES) + list(_LINEAR) + list(_FL_MF))}, discretemf, "
                "constant, linear)",
            )
        kind, names = MF_TYPES[mftype]
        matlab = self.draft.dialect.startswith(("MATLAB", "Octave"))
        if matlab and len(names) < len(values) <= 4:
            # MATLAB's MF functions read params(1:N); its old FIS matrix padded every row to 4
            # numbers (the shower demo's 4-number trimf, juggler's 4-number gbellmf). fuzzylite
            # would read an extra number as a height, so this is the MATLAB dialect only.
            extra = " ".join(fmt(v) for v in values[len(names) :])
            self.notes.append(
                f"line {no}: MF '{name}': {mftype} with {len(values)} numbers; the extra "
                f"({extra}) is ignored, as MATLAB's {mftype} reads params(1:{len(names)})"
            )
            values = values[: len(names)]
        if len(values) != len(names):
            self.fail(no, f"MF '{name}': {mftype} takes {len(names)} parameters, got {len(values)}")
        params = dict(zip(names, values))
        return Term(name, kind, {p: params[p] for p in MF_KINDS[kind].params})

    def octave_index(self, token: str, no: int, output: bool) -> tuple[int, tuple[str, ...]]:
        """A fractional MF index in Octave's dialect: its fuzzy-logic-toolkit's power hedge
        (``get_mf_index_and_hedge``: p = round(100 f) / 10 of the fraction f; ``evalmf``
        raises an input's degree to p, then takes 1 - it for a negative index;
        ``eval_rules_sugeno`` raises a Takagi-Sugeno rule's degree to 1/p)."""
        try:
            value = float(token)
        except ValueError:
            self.fail(no, f"rule: MF index {token!r} is not a number")
        whole = abs(value)
        index = math.trunc(whole)
        p = math.floor(100.0 * (whole - index) + 0.5) / 10.0 if index else 0.0  # Octave round
        if p in (0.0, 1.0):
            return int(math.copysign(index, value)), ()  # no hedge (p = 1: the identity)
        if output and not self.sugeno:
            self.fail(no, f"rule: MF index {token!r}: Octave's fuzzy-logic-toolkit raises a "
                      f"Mamdani conclusion's membership function to the power {p:g} before "
                      "the implication; fuzzytune's conclusion hedges act on the rule's "
                      "degree (no equivalent)")  # fmt: skip
        if not self.hedge_noted:
            self.hedge_noted = True
            self.notes.append(f"line {no}: fractional MF indices read as Octave's "
                              "fuzzy-logic-toolkit hedges (its get_mf_index_and_hedge: the "
                              "power p = round(100 f) / 10 of the fraction f): an input's "
                              "degree raised to p, then 1 - it for a negative index (evalmf), "
                              "a Takagi-Sugeno conclusion's degree raised to 1/p "
                              "(eval_rules_sugeno): hedges 'power P' (docs/rulefile.md); "
                              "fuzzylite reads the same fractions as its own hedges")  # fmt: skip
        exponent = 1.0 / p if output else p
        return int(math.copysign(index, value)), (power_hedge(exponent),)

    def hedged_index(self, token: str, no: int, output: bool) -> int:
        """A fractional MF index: fuzzylite's hedges (its FisImporter: .05 somewhat, .2
        very, .3 extremely, .4 very very; negative = not); the whole part is the index."""
        try:
            value = float(token)
        except ValueError:
            self.fail(no, f"rule: MF index {token!r} is not a number")
        frac = round(abs(value) % 1.0, 2)
        if frac not in _FIS_HEDGES:
            self.fail(no, f"rule: MF index {token!r}: the fraction {frac:g} is no hedge "
                      "(fuzzylite reads .05 somewhat, .2 very, .3 extremely, .4 very "
                      "very; 0.99 is any)")  # fmt: skip
        if output and not self.conclusion_hedge_noted:  # Rule.hedges: on the rule's degree
            self.conclusion_hedge_noted = True
            self.notes.append(f"line {no}: hedges on conclusions act on the rule's degree, "
                              "conclusion after conclusion, as fuzzylite's Consequent.modify "
                              "(docs/rulefile.md)")  # fmt: skip
        if not self.hedge_noted:
            self.hedge_noted = True
            self.notes.append(f"line {no}: fractional MF indices read as fuzzylite's hedges "
                              "(.05 somewhat, .2 very, .3 extremely, .4 very very; its "
                              "FisImporter); MATLAB has no hedges")  # fmt: skip
        return int(value)

    def rule(self, text: str, no: int) -> Rule:
        m = re.fullmatch(r"([-\d\s.,]*)\(\s*([^)]*)\)\s*:\s*(\d+)(?:\.0*)?\s*", text)
        if not m:
            self.fail(no, f"expected a rule 'i1 i2 ..., o1 ... (weight) : 1|2', got {text!r}")
        indices = [p for p in re.split(r"[\s,]+", m.group(1).strip()) if p]
        n_in, n_out = len(self.draft.inputs), len(self.draft.outputs)
        if len(indices) != n_in + n_out:
            self.fail(
                no,
                f"rule has {len(indices)} MF indices, expected {n_in} inputs + {n_out} outputs",
            )
        values = []
        hedges: list[tuple[str, ...]] = []
        for k, token in enumerate(indices):
            # fuzzylite 6 writes indices as decimals (1.000): whole numbers all the same
            m_idx = re.fullmatch(r"(-?\d+)(?:\.0*)?", token)
            if not m_idx and self.draft.dialect.startswith("Octave"):
                index, power = self.octave_index(token, no, output=k >= n_in)
                values.append(index)
                hedges.append(power)
                continue
            if not m_idx:
                values.append(self.hedged_index(token, no, output=k >= n_in))
                hedges.append(_FIS_HEDGES[round(abs(float(token)) % 1.0, 2)])
                continue
            values.append(int(m_idx.group(1)))
            hedges.append(())
        weight = parse_number(m.group(2), self.source, no, "rule weight")
        connection = int(float(m.group(3)))
        if connection not in (1, 2):
            self.fail(no, f"rule: connection {connection} (expected 1 = AND, 2 = OR)")
        atoms: list[Is | Not] = []
        for j, (var, index) in enumerate(zip(self.draft.inputs, values[:n_in])):
            if index == 0 and hedges[j] == ("any",):  # fuzzylite 6 writes 'x is any' as 0.99
                atoms.append(Is(var.name, hedged_term(var, "", ("any",), self.notes, no)))
                continue
            if index == 0:
                continue
            if abs(index) > len(var.terms):
                self.fail(no, f"rule: {var.name} has {len(var.terms)} MFs, got index {index}")
            term = var.terms[abs(index) - 1][0].name
            if hedges[j]:  # fuzzylite: 'not' outermost, then the hedges (hedged_index)
                term = hedged_term(var, term, hedges[j], self.notes, no)
            atom = Is(var.name, term)
            atoms.append(Not(atom) if index < 0 else atom)
        if not atoms:
            self.fail(no, "rule tests no input (every input index is 0)")
        consequents = []
        conclusion_hedges: list[tuple[str, ...]] = []
        for var, index, hedge in zip(self.draft.outputs, values[n_in:], hedges[n_in:]):
            if index == 0:
                continue
            conclusion_hedges.append(hedge)
            if index < 0:
                self.fail(no, f"rule: negated consequent for {var.name} ({index}) is refused")
            if index > len(var.terms):
                self.fail(no, f"rule: {var.name} has {len(var.terms)} MFs, got index {index}")
            consequents.append((var.name, var.terms[index - 1][0].name))
        if not consequents:
            self.fail(no, "rule concludes no output (every output index is 0)")
        antecedent = atoms[0] if len(atoms) == 1 else (And if connection == 1 else Or)(tuple(atoms))
        kept = tuple(conclusion_hedges) if any(conclusion_hedges) else ()
        return Rule(antecedent, tuple(consequents), weight, hedges=kept)


def _parse(text: str, source: str) -> tuple[RuleBase, list[str], str]:
    reader = _Reader(text, source)
    rb = reader.run()
    return rb, reader.notes, reader.draft.dialect


def loads_fis(text: str, source: str = "<string>") -> RuleBase:
    """Read FIS text as a validated rule base (``InterchangeError``: one line, file:line)."""
    return _parse(text, source)[0]


def _read(path: str | os.PathLike[str]) -> tuple[RuleBase, list[str], str]:
    return parse_file(path, "FIS file", _parse)


def load_fis(path: str | os.PathLike[str]) -> RuleBase:
    """Read a ``.fis`` file as a validated rule base."""
    return _read(path)[0]


def fis_to_toml(path: str | os.PathLike[str]) -> str:
    """A ``.fis`` file as rule-file (TOML) text with header comments on its origin."""
    rb, notes, dialect = _read(path)
    return to_toml(rb, notes, "MATLAB FIS", dialect)


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------


def _rule_row(rb: RuleBase, rule: Rule, src: str) -> str:
    where = rule.label or "a rule"
    expr = flat_connective(push_negations(rule.antecedent, rb.methods.and_, rb.methods.or_,
                                          src, where))  # fmt: skip
    items: tuple[Is | Not | And | Or, ...]
    if isinstance(expr, Is | Not):
        items, connection = (expr,), 1
    else:
        items, connection = expr.items, 1 if isinstance(expr, And) else 2
    index = dict.fromkeys(rb.input_names, 0)
    for item in items:
        neg = isinstance(item, Not)
        atom = item.expr if isinstance(item, Not) else item
        if not isinstance(atom, Is):
            refuse(src, None, f"{where}: FIS rules are one AND or one OR over inputs; "
                   "nested and/or is not expressible")  # fmt: skip
        if index[atom.variable] != 0:
            refuse(src, None, f"{where}: FIS rules test each input once; "
                   f"{atom.variable} is tested twice")  # fmt: skip
        k = rb.variable(atom.variable).term_names.index(atom.term) + 1
        index[atom.variable] = -k if neg else k
    if rule.hedges:
        refuse(src, None, f"{where}: hedges on a conclusion cannot be written as FIS (MATLAB "
               "has none; export FLL)")  # fmt: skip
    out = dict.fromkeys(rb.output_names, 0)
    for var, term in rule.consequents:
        out[var] = rb.variable(var).term_names.index(term) + 1
    ins = " ".join(str(v) for v in index.values())
    outs = " ".join(str(v) for v in out.values())
    return f"{ins}, {outs} ({fmt(rule.weight)}) : {connection}"


def dumps_fis(rb: RuleBase) -> str:
    """Write a rule base as FIS text that MATLAB's ``readfis`` reads with the same meaning.

    Raises ``InterchangeError`` (one line) for what FIS cannot express (``min``
    aggregation, a default that is not the middle of the output range, nested rules,
    ``out_of_range = "error"``).
    """
    src = simple_name(rb.source or rb.name)
    if rb.chained:
        refuse(src, None, "rules of stage 1 or later test outputs (a chained system); FIS rules "
               "test inputs only (fuzzylite's own .fis loses such conditions)")  # fmt: skip
    m = rb.methods
    kinds = {t.kind for v in rb.outputs for t in v.terms}
    sugeno = (
        bool(kinds)
        and kinds <= {"constant", "linear", "formula", "singleton"}
        and (m.defuzzification in SUGENO_DEFUZZ)
    )
    check_methods(
        rb,
        {"out_of_range": ("clip",)} if sugeno else
        {"aggregation": AGG_METHODS, "defuzzification": DEFUZZ_METHODS,
         "out_of_range": ("clip",)},
        "FIS",
    )  # fmt: skip
    for var in rb.outputs:
        for attr in ("aggregation", "defuzzification"):
            if getattr(var, attr, None) is not None:
                refuse(src, None, f"outputs.{var.name}.{attr}: FIS has one {attr} method for "
                       "all outputs")  # fmt: skip
        if var.hold_previous:  # MATLAB has no such key (fuzzylite 3-5's LockPrevious= is not
            # read by fuzzylite 6 or MATLAB): refused, not silently dropped
            refuse(src, None, f"outputs.{var.name}.hold_previous: FIS cannot say that an "
                   "output keeps its previous value (FLL: lock-previous, FCL: NC)")  # fmt: skip
    for section, variables in (("inputs", rb.inputs), ("outputs", rb.outputs)):
        for var in variables:
            for term in var.terms:
                ok = (
                    term.kind in _KIND_TO_MF
                    or term.kind in _KIND_TO_FL_MF
                    or (sugeno and term.kind in ("constant", "linear", "singleton"))
                )
                if not ok:
                    refuse(src, None, f"{section}.{var.name}.terms.{term.name}: a {term.kind} "
                           "term has no MATLAB FIS membership function"
                           + (" (singletons only with wtaver/wtsum, as Sugeno constants)"
                              if term.kind == "singleton" else ""))  # fmt: skip
    for var in rb.outputs:
        mid = 0.5 * (var.range[0] + var.range[1])
        if var.default is not None and var.default != mid:
            refuse(
                src,
                None,
                f"outputs.{var.name}.default = {fmt(var.default)}: MATLAB returns the middle "
                f"of the range ({fmt(mid)}) when no rule fires; FIS has no other default",
            )
    lines = [
        "[System]",
        f"Name='{' '.join(rb.name.replace(chr(39), ' ').split())}'",  # no quote inside quotes
        f"Type='{'sugeno' if sugeno else 'mamdani'}'",
        "Version=2.0",
        f"NumInputs={len(rb.inputs)}",
        f"NumOutputs={len(rb.outputs)}",
        f"NumRules={len(rb.rules)}",
        f"AndMethod='{m.and_}'",
        f"OrMethod='{m.or_}'",
        f"ImpMethod='{m.implication}'",
        f"AggMethod='{m.aggregation}'",
        f"DefuzzMethod='{m.defuzzification}'",
    ]
    for section, variables in (("Input", rb.inputs), ("Output", rb.outputs)):
        for i, var in enumerate(variables, start=1):
            lines += [
                "",
                f"[{section}{i}]",
                f"Name='{var.name}'",
                f"Range=[{fmt(var.range[0])} {fmt(var.range[1])}]",
                f"NumMFs={len(var.terms)}",
            ]
            for k, term in enumerate(var.terms, start=1):
                if term.kind in ("constant", "singleton"):
                    mftype, values = "constant", fmt(term.params["value"])
                elif term.kind == "linear":
                    mftype, values = "linear", " ".join(fmt(c) for c in term.coefficients)
                elif term.kind == "binary":
                    side = "inf" if term.params["direction"] > 0 else "-inf"
                    mftype, values = "binarymf", f"{fmt(term.params['start'])} {side}"
                elif term.kind in _KIND_TO_FL_MF:
                    mftype = _KIND_TO_FL_MF[term.kind]
                    values = " ".join(fmt(term.params[p]) for p in MF_KINDS[term.kind].params)
                else:
                    mftype = _KIND_TO_MF[term.kind]
                    values = " ".join(fmt(term.params[p]) for p in MF_TYPES[mftype][1])
                lines.append(f"MF{k}='{term.name}':'{mftype}',[{values}]")
    lines += ["", "[Rules]"]
    lines += [_rule_row(rb, rule, src) for rule in rb.rules]
    return "\n".join(lines) + "\n"


def save_fis(rb: RuleBase, path: str | os.PathLike[str]) -> None:
    """Write :func:`dumps_fis` to ``path``."""
    write_file(path, dumps_fis(rb))
