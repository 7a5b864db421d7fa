"""MATLAB Fuzzy Logic Toolbox ``.fis`` files <-> :class:`~fuzzytune.spec.model.RuleBase`.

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

Refused (one line ``file:line: construct``): Sugeno and type-2 systems, custom
(user-written) methods and MF kinds, negated consequents, counts that disagree with what
the file holds. MATLAB returns the middle of the output range when no rule fires, so an
imported output gets that ``default``; a rule file whose default is elsewhere cannot be
written as FIS. Rules must be what FIS can say: one connective over distinct inputs, each
possibly negated (``not`` over and/or is rewritten by De Morgan when exact). Mapping tables:
``docs/interchange.md``.
"""

from __future__ import annotations

import os
import re
from typing import NoReturn

from fuzzytune.formats._interchange import (
    Draft,
    DraftVariable,
    InterchangeError,
    check_methods,
    flat_connective,
    fmt,
    identifier,
    parse_number,
    push_negations,
    read_text,
    refuse,
    split_lines,
    to_toml,
    write_file,
)
from fuzzytune.spec.model import And, Is, Not, Or, Rule, RuleBase, Term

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
AND_METHODS = ("min", "prod")
OR_METHODS = ("max", "probor")
IMP_METHODS = ("min", "prod")
AGG_METHODS = ("max", "sum", "probor")
DEFUZZ_METHODS = ("centroid", "bisector", "mom", "som", "lom")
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
_VAR_KEYS = ("Name", "Range", "NumMFs")
_SECTION = re.compile(r"\[\s*(System|Input(\d+)|Output(\d+)|Rules)\s*\]", re.IGNORECASE)
_MF_LINE = re.compile(r"MF(\d+)\s*=\s*'([^']*)'\s*:\s*'([^']*)'\s*,\s*\[([^\]]*)\]\s*")


class _Reader:
    def __init__(self, text: str, source: str) -> None:
        self.text = text
        self.source = source
        self.draft = Draft(source, "MATLAB FIS")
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
                continue
            if section[0] in ("input", "output"):
                mf = _MF_LINE.fullmatch(line)
                if mf:
                    index = int(mf.group(1))
                    if index in self.vars[section]["mfs"]:
                        self.fail(no, f"MF{index} is given twice")
                    self.vars[section]["mfs"][index] = (mf.group(2), mf.group(3), mf.group(4), no)
                    continue
                if line.startswith("MF"):
                    self.fail(no, f"expected MFk='name':'type',[parameters], got {line!r}")
            key, sep, value = line.partition("=")
            key = key.strip()
            if not sep:
                self.fail(no, f"expected Key=value, got {line!r}")
            known = _SYSTEM_KEYS if section[0] == "system" else _VAR_KEYS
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
        if self.string(value, no, "Type").lower() != "mamdani":
            self.fail(no, f"Type={value.strip()}: fuzzytune evaluates type-1 Mamdani systems only")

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
        methods = (
            ("AndMethod", "and_", AND_METHODS),
            ("OrMethod", "or_", OR_METHODS),
            ("ImpMethod", "implication", IMP_METHODS),
            ("AggMethod", "aggregation", AGG_METHODS),
            ("DefuzzMethod", "defuzzification", DEFUZZ_METHODS),
        )
        for key, attr, allowed in methods:
            value, no = self.need(s, key, "[System]", sys_line)
            name = self.string(value, no, key)
            if name not in allowed:
                self.fail(
                    no,
                    f"{key}='{name}': not a built-in method fuzzytune has (expected one of "
                    f"{', '.join(allowed)}; custom functions cannot be imported)",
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
        for var in self.draft.outputs:
            var.default = 0.5 * (var.range[0] + var.range[1])
            var.default_line = var.line
        self.notes.append(
            "MATLAB returns the middle of an output's range when no rule fires: that is the "
            "default of every output here"
        )
        value, no = self.need(s, "NumRules", "[System]", sys_line)
        n_rules = self.integer(value, no, "NumRules")
        if n_rules != len(self.rule_lines):
            self.fail(no, f"NumRules={n_rules} but [Rules] has {len(self.rule_lines)} rule lines")
        for text, no in self.rule_lines:
            self.draft.rules.append((self.rule(text, no), no))
        return self.draft.build()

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
        value, no = self.need(store, "NumMFs", where, line)
        n = self.integer(value, no, "NumMFs")
        mfs = store["mfs"]
        if sorted(mfs) != list(range(1, n + 1)):
            self.fail(no, f"NumMFs={n} but {where} has {len(mfs)} MF lines (MF1..MF{n} expected)")
        term_taken: set[str] = set()
        for i in range(1, n + 1):
            tname, mftype, body, mline = mfs[i]
            tname = identifier(tname, term_taken, self.notes, f"term of {name}:")
            var.terms.append((self.term(tname, mftype, body, mline, var.range), mline))
        return var

    def term(self, name: str, mftype: str, body: str, no: int, rng: tuple[float, float]) -> Term:
        values = self.vector(body, no, f"MF '{name}'")
        if mftype in _SUGENO_MF:
            self.fail(no, f"MF '{name}': '{mftype}' is a Sugeno output function")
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
                f"{', '.join(list(MF_TYPES) + list(_LINEAR))})",
            )
        kind, names = MF_TYPES[mftype]
        if len(values) != len(names):
            self.fail(no, f"MF '{name}': {mftype} takes {len(names)} parameters, got {len(values)}")
        from fuzzytune.spec.mf_kinds import MF_KINDS

        params = dict(zip(names, values))
        return Term(name, kind, {p: params[p] for p in MF_KINDS[kind].params})

    def rule(self, text: str, no: int) -> Rule:
        m = re.fullmatch(r"([-\d\s.,]*)\(\s*([^)]*)\)\s*:\s*(\d+)\s*", text)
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
        for token in indices:
            if not re.fullmatch(r"-?\d+", token):
                self.fail(no, f"rule: MF index {token!r} is not a whole number (hedges "
                          "written as fractions are not supported)")  # fmt: skip
            values.append(int(token))
        weight = parse_number(m.group(2), self.source, no, "rule weight")
        connection = int(m.group(3))
        if connection not in (1, 2):
            self.fail(no, f"rule: connection {connection} (expected 1 = AND, 2 = OR)")
        atoms = []
        for var, index in zip(self.draft.inputs, values[:n_in]):
            if index == 0:
                continue
            if abs(index) > len(var.terms):
                self.fail(no, f"rule: {var.name} has {len(var.terms)} MFs, got index {index}")
            atom = Is(var.name, var.terms[abs(index) - 1][0].name)
            atoms.append(Not(atom) if index < 0 else atom)
        if not atoms:
            self.fail(no, "rule tests no input (every input index is 0)")
        consequents = []
        for var, index in zip(self.draft.outputs, values[n_in:]):
            if index == 0:
                continue
            if index < 0:
                self.fail(no, f"rule: negated consequent for {var.name} ({index}) is refused")
            if index > len(var.terms):
                self.fail(no, f"rule: {var.name} has {len(var.terms)} MFs, got index {index}")
            consequents.append((var.name, var.terms[index - 1][0].name))
        if not consequents:
            self.fail(no, "rule concludes no output (every output index is 0)")
        antecedent = atoms[0] if len(atoms) == 1 else (And if connection == 1 else Or)(tuple(atoms))
        return Rule(antecedent, tuple(consequents), weight)


def loads_fis(text: str, source: str = "<string>") -> RuleBase:
    """Read FIS text as a validated rule base (``InterchangeError``: one line, file:line)."""
    return _Reader(text, source).run()


def _read(path: str | os.PathLike[str]) -> tuple[RuleBase, list[str]]:
    reader = _Reader(read_text(path), os.fspath(path))
    return reader.run(), reader.notes


def load_fis(path: str | os.PathLike[str]) -> RuleBase:
    """Read a ``.fis`` file as a validated rule base."""
    return _read(path)[0]


def fis_to_toml(path: str | os.PathLike[str]) -> str:
    """A ``.fis`` file as rule-file (TOML) text with header comments on its origin."""
    rb, notes = _read(path)
    return to_toml(rb, notes, "MATLAB FIS")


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
    src = rb.source or rb.name
    m = rb.methods
    check_methods(
        rb,
        {"aggregation": AGG_METHODS, "out_of_range": ("clip",)},
        "FIS",
    )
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
        "Type='mamdani'",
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
                mftype = _KIND_TO_MF[term.kind]
                values = " ".join(fmt(term.params[p]) for p in MF_TYPES[mftype][1])
                lines.append(f"MF{k}='{term.name}':'{mftype}',[{values}]")
    lines += ["", "[Rules]"]
    lines += [_rule_row(rb, rule, src) for rule in rb.rules]
    return "\n".join(lines) + "\n"


def save_fis(rb: RuleBase, path: str | os.PathLike[str]) -> None:
    """Write :func:`dumps_fis` to ``path``."""
    write_file(path, dumps_fis(rb))
