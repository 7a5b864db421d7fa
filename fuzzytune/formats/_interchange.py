"""What the interchange formats (``fis``, ``fll``, ``fcl``) share; private to ``formats``.

Each format module is the only one that knows its syntax. They all build a
:class:`~fuzzytune.rulebase.model.RuleBase` through a :class:`Draft` (which remembers the source
line of every part, so that the validator's messages name the imported file and line), refuse
what cannot be mapped with :func:`refuse` (one line: ``file:line: message``), and write
numbers with :func:`fmt` (``repr(float)``: exact round trip, never 3 decimals).

The mapping tables (what maps, what is refused, and why) are in ``docs/interchange.md``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import numpy as np

from fuzzytune.errors import Issue, SpecError
from fuzzytune.rulebase.grammar import KEYWORDS, is_name
from fuzzytune.rulebase.mf_kinds import MF_KINDS, hedge_function
from fuzzytune.rulebase.model import And, Expr, Is, Methods, Not, Or, Rule, RuleBase, Term, Variable
from fuzzytune.rulebase.validate import check, errors

__all__ = [
    "InterchangeError",
    "refuse",
    "fmt",
    "parse_number",
    "read_text",
    "read_source",
    "check_count",
    "check_nesting",
    "MAX_FILE_BYTES",
    "MAX_RULES",
    "MAX_NESTING",
    "Draft",
    "DraftVariable",
    "identifier",
    "push_negations",
    "clamp_shoulders",
    "header_comment",
    "FL_KINDS",
    "write_file",
    "write_expr",
    "flat_connective",
    "check_methods",
]


class InterchangeError(SpecError):
    """An interchange file cannot be read, or a rule base cannot be written in a format.

    One line: ``file:line: what was found and what was expected`` (or, for an export,
    ``file: what the target format cannot express``).
    """


def refuse(source: str, line: int | None, message: str) -> NoReturn:
    """Raise :class:`InterchangeError` for ``source`` (file name) at ``line``."""
    raise InterchangeError([Issue("", message, source or "<string>", line)])


def fmt(value: float) -> str:
    """A number as text that reads back as the identical float (``repr``), ``inf``/``nan``."""
    v = float(value)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    text = repr(v)
    return text[:-2] if text.endswith(".0") and "e" not in text else text


_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_SPECIAL = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def parse_number(
    text: str, source: str, line: int | None, what: str, *, special: bool = False
) -> float:
    """Parse a decimal number (``inf``/``-inf``/``nan`` too when ``special``), or refuse."""
    t = text.strip()
    if _NUMBER.fullmatch(t):
        return float(t)
    if special and t.lower() in _SPECIAL:
        return _SPECIAL[t.lower()]
    refuse(source, line, f"{what}: expected a number, got {t!r}")


#: Size limit of an interchange file (checked by ``stat`` before reading): 16 MiB.
MAX_FILE_BYTES = 16 * 1024 * 1024
#: At most this many rules are read from one file (one line beyond that, before parsing them);
#: a full grid of 5 inputs x 7 terms is 16,807 rules. Importing 20,000 takes a few seconds.
MAX_RULES = 20_000
#: At most this many terms per variable and variables per file.
MAX_TERMS = 10_000
MAX_VARIABLES = 1_000
#: Parentheses and ``not``s nest at most this deep in one rule (checked without recursion).
MAX_NESTING = 200


def read_source(path: str | os.PathLike[str], what: str) -> tuple[str, list[str]]:
    """Read an interchange file through the one safe reader (:mod:`fuzzytune._files`).

    The size is checked by ``stat`` before reading (:data:`MAX_FILE_BYTES`); FIFOs, devices
    and directories are refused without blocking; UTF-16/UTF-32 (byte-order mark) and NUL
    bytes are refused naming the encoding, the byte and the line. Text that is not UTF-8 is
    read as Windows-1252 when it decodes as such without control characters (MATLAB writes
    .fis files in the platform encoding) and the returned notes say so; anything else is
    refused as an encoding, not as a syntax error.

    Returns the text and the notes for the imported file's header.
    """
    from fuzzytune import _files

    name = os.fspath(path)
    data = _files.read_bytes(path, what=what, max_bytes=MAX_FILE_BYTES, error=InterchangeError)
    try:
        return _files.decode_text(data, source=name, what=what, error=InterchangeError), []
    except InterchangeError as err:
        if "invalid UTF-8" not in str(err):
            raise
        first = err
    try:
        text = data.decode("cp1252")
    except UnicodeDecodeError:
        raise first from None
    if re.search(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]", text):
        raise first from None
    detail = first.issues[0].message.split(": ", 1)[-1].split(";")[0]
    return text, [f"the file is not UTF-8 ({detail}); it was read as Windows-1252 text"]


def read_text(path: str | os.PathLike[str]) -> str:
    """The text of an interchange file (:func:`read_source` without its notes)."""
    return read_source(path, "interchange file")[0]


#: the resolution fuzzytune reads where a format does not store one, and what each tool uses
UNSTORED_RESOLUTION = 1001
_TOOL_RESOLUTION = {"MATLAB": "101 points", "Octave": "101 points", "fuzzylite": "100 midpoints",
                    "jFuzzyLogic": "1000 points", "IEC": "its own"}  # fmt: skip


def resolution_note(dialect: str) -> str:
    """The header note on the resolution a format without one is read with."""
    tool = next((v for k, v in _TOOL_RESOLUTION.items() if dialect.startswith(k)), "its own")
    return (
        f"the format stores no resolution: fuzzytune samples {UNSTORED_RESOLUTION} points where "
        f"it samples (exact for tri/trap/pwl outputs); {dialect or 'the tool'} would use {tool}"
    )


def check_count(source: str, line: int | None, what: str, count: int, limit: int) -> None:
    """Refuse (one line) more than ``limit`` ``what`` (rules, terms, variables)."""
    if count > limit:
        refuse(
            source,
            line,
            f"more than {limit} {what} (fuzzytune reads at most {limit} {what} from one file)",
        )


def check_nesting(tokens: Iterable[str], source: str, line: int | None) -> None:
    """Refuse a rule whose parentheses or ``not``s nest deeper than :data:`MAX_NESTING`.

    Linear and without recursion: parentheses count up and down; a run of ``not`` counts
    on top of the current depth.
    """
    depth = 0
    run = 0
    for tok in tokens:
        low = tok.lower()
        if low == "(":
            depth += 1
        elif low == ")":
            depth -= 1
        if low == "not":
            run += 1
        elif low != "(":
            run = 0
        if depth + run > MAX_NESTING:
            refuse(
                source,
                line,
                f"rule nested more than {MAX_NESTING} levels deep (parentheses and 'not's); "
                "expected a flatter rule",
            )


def split_lines(text: str) -> list[str]:
    """Lines without their ends (``\\n``, ``\\r\\n`` or ``\\r``)."""
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def identifier(name: str, taken: set[str], notes: list[str], what: str) -> str:
    """A fuzzytune name for ``name``: kept when valid, else made valid and noted.

    Invalid characters become ``_``, a leading digit gets a ``_`` prefix, a rule keyword gets
    a ``_`` suffix, a clash gets ``_2``, ``_3``... Every change is recorded in ``notes`` (the
    TOML header says so), never done silently.
    """
    new = re.sub(r"[^A-Za-z0-9_]", "_", name.strip()) or "_"
    if new[0].isdigit():
        new = "_" + new
    if new.lower() in KEYWORDS:
        new += "_"
    base, k = new, 2
    while new in taken:
        new, k = f"{base}_{k}", k + 1
    if new != name:
        notes.append(f"{what} {name!r} renamed {new!r} (fuzzytune names: letters, digits, _)")
    assert is_name(new)
    taken.add(new)
    return new


def hold_note(output: str, what: str, tool: str) -> str:
    """The header note of an output read with ``hold_previous`` (fuzzylite's lock-previous)."""
    return (f"{output}: {what} read as hold_previous = true: where no rule of {output} fires, "
            f"its previous finite value (else its default), as {tool}'s OutputVariable::"
            "defuzzify; rows of a batch are time steps (fuzzytune.engines.stateful; "
            "docs/rulefile.md)")  # fmt: skip


def formula_note(output: str, term: str, formula: str) -> str:
    """The header note of a fuzzylite Function read as a Takagi-Sugeno ``formula`` term."""
    return (f"{output}: Function {term!r} ({formula}) is a Takagi-Sugeno rule value: read as "
            "a formula term (z = the formula of the inputs and of the outputs declared "
            "before, by name; docs/rulefile.md)")  # fmt: skip


def hedged_term(
    dv: DraftVariable, term: str, hedges: Sequence[str], notes: list[str], line: int | None
) -> str:
    """The name of the derived input term ``hedges term`` of ``dv`` (a ``hedge`` term over
    ``term``, made once per variable and hedge list, and noted): fuzzylite's hedges read as
    what they mean, ``h_1(...h_k(mu_term(x)))``. ``any`` (1 whatever the term) is a ``pwl``
    constant over the range instead; ``term`` is then ignored, as fuzzylite ignores it."""
    hedges = tuple(hedges)
    base = next(t for t, _ in dv.terms if t.name == term) if term else None
    for t, _ in dv.terms:
        if t.kind == "hedge" and t.hedges == hedges and t.base == base:
            return t.name
    taken = {t.name for t, _ in dv.terms}
    if "any" in hedges:
        degree = 1.0  # any gives 1; the hedges before it (applied after it) act on 1
        for h in reversed(hedges[: hedges.index("any")]):
            degree = float(hedge_function(h)(np.array([degree]))[0])
        name = identifier("_".join(hedges[: hedges.index("any") + 1]), taken, [], "")
        lo, hi = dv.range
        derived = Term(name, "pwl", {}, points=((float(lo), degree), (float(hi), degree)))
        for t, _ in dv.terms:
            if t.kind == "pwl" and t.points == derived.points:
                return t.name
        notes.append(f"'{dv.name} is {' '.join(hedges)}' read as term '{name}' of "
                     f"{dv.name}: degree {degree:g} everywhere (fuzzylite's any)")  # fmt: skip
    else:
        name = identifier("_".join((*hedges, term)), taken, [], "")
        derived = Term(name, "hedge", {}, hedges=hedges, base=base)
        whose = "power hedges" if any(h.startswith("power ") for h in hedges) else (
            "fuzzylite's hedges")  # fmt: skip
        notes.append(f"'{dv.name} is {' '.join(hedges)} {term}' read as the hedge term "
                     f"'{name}' of {dv.name} ({whose}: docs/rulefile.md)")  # fmt: skip
    dv.terms.append((derived, line))
    return name


def write_hedged(term: Term, is_word: str) -> str:
    """``is h_1 ... h_k base`` of a hedge term (fuzzylite's rule syntax)."""
    assert term.base is not None
    return f"{is_word} {' '.join(term.hedges)} {term.base.name}"


@dataclass
class DraftVariable:
    """A variable being imported, with the source lines of its parts."""

    name: str
    range: tuple[float, float]
    line: int | None = None
    terms: list[tuple[Term, int | None]] = field(default_factory=list)
    default: float | None = None
    default_line: int | None = None
    description: str = ""
    unit: str = ""
    range_line: int | None = None
    #: this output's own methods (``aggregation``, ``defuzzification``, ``resolution``)
    methods: dict[str, object] = field(default_factory=dict)
    method_lines: dict[str, int | None] = field(default_factory=dict)
    #: outputs only: keep the previous value where no rule fires (fuzzylite's lock-previous)
    hold_previous: bool = False

    def set_method(self, attr: str, value: object, line: int | None, source: str) -> None:
        """Set one of this output's own methods (a different second value is refused)."""
        if attr in self.methods and self.methods[attr] != value:
            refuse(
                source,
                line,
                f"output {self.name!r}: {attr} {value!r} differs from {self.methods[attr]!r} "
                f"(line {self.method_lines[attr]})",
            )
        self.methods[attr] = value
        self.method_lines.setdefault(attr, line)


@dataclass
class Draft:
    """A rule base being imported from ``source`` (format ``fmt_name``)."""

    source: str
    fmt_name: str
    name: str = ""
    description: str = ""
    methods: dict[str, object] = field(default_factory=dict)
    method_lines: dict[str, int | None] = field(default_factory=dict)
    inputs: list[DraftVariable] = field(default_factory=list)
    outputs: list[DraftVariable] = field(default_factory=list)
    rules: list[tuple[Rule, int | None]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: the writing tool's dialect, named in the imported file's header
    dialect: str = ""

    def set_method(self, attr: str, value: object, line: int | None) -> None:
        """Set one :class:`Methods` field; a different second value for it is refused."""
        if attr in self.methods and self.methods[attr] != value:
            refuse(
                self.source,
                line,
                f"{attr.rstrip('_')} {value!r} differs from {self.methods[attr]!r} "
                f"(line {self.method_lines[attr]}); fuzzytune has one per rule base",
            )
        self.methods[attr] = value
        self.method_lines.setdefault(attr, line)

    def resolve_output_methods(self, locations: dict[str, int]) -> None:
        """Per-output methods -> the rule base's methods plus per-output overrides.

        A method every output gives alike (and the rule base does not) becomes the rule
        base's; where outputs differ, the first output's is the rule base's and the others
        keep theirs as overrides (``outputs.NAME.aggregation`` ...). The meaning is the same.
        """
        for attr in ("aggregation", "defuzzification", "resolution"):
            given = [dv for dv in self.outputs if attr in dv.methods]
            if not given:
                continue
            if attr not in self.methods:
                first = given[0]
                self.methods[attr] = first.methods[attr]
                self.method_lines[attr] = first.method_lines.get(attr)
            for dv in given:
                line = dv.method_lines.get(attr)
                if dv.methods[attr] == self.methods[attr]:
                    del dv.methods[attr]
                elif line is not None:
                    locations[f"outputs.{dv.name}.{attr}"] = line

    def complete_sugeno(self) -> None:
        """Two things Takagi-Sugeno files say that a fuzzytune rule file needs said otherwise.

        - An input with no terms (MATLAB's slcp1: used only by the linear outputs) gets one
          term ``unused`` that no rule tests (1 over the range), since a fuzzytune variable
          has at least one term; the outputs are unchanged.
        - A Sugeno output whose range is empty (MATLAB ignores it) gets the range of the
          values its terms take over the inputs' ranges (a linear function's extremes are at
          the box's corners).
        """
        import itertools

        for dv in self.inputs:
            if (
                not dv.terms
                and all(math.isfinite(x) for x in dv.range)
                and (dv.range[0] < dv.range[1])
            ):
                lo, hi = dv.range
                dv.terms.append((Term("unused", "trap", {"a": lo, "b": lo, "c": hi, "d": hi}),
                                 dv.line))  # fmt: skip
                self.notes.append(
                    f"input {dv.name} has no terms in the file (only the linear outputs use "
                    "it); fuzzytune needs one, so a term 'unused' (1 over the range) that no "
                    "rule tests was added"
                )
        corners = list(itertools.product(*(dv.range for dv in self.inputs)))
        for dv in self.outputs:
            kinds = {t.kind for t, _ in dv.terms}
            if not kinds or not kinds <= {"constant", "linear"} or dv.range[0] < dv.range[1]:
                continue
            values = []
            for t, _ in dv.terms:
                if t.kind == "constant":
                    values.append(t.params["value"])
                elif len(t.coefficients) == len(self.inputs) + 1:
                    for c in corners:
                        values.append(sum(a * x for a, x in zip(t.coefficients, c))
                                      + t.coefficients[-1])  # fmt: skip
            if not values or not all(math.isfinite(v) for v in values):
                continue
            lo, hi = min(values), max(values)
            if lo == hi:
                lo, hi = lo - 1.0, hi + 1.0
            self.notes.append(
                f"output {dv.name}: range [{fmt(dv.range[0])}, {fmt(dv.range[1])}] is empty "
                f"(a Sugeno output's range is not used); set to the values its terms take over "
                f"the inputs' ranges, [{fmt(lo)}, {fmt(hi)}]"
            )
            dv.range = (lo, hi)

    def split_repeated_outputs(self) -> None:
        """A rule concluding one output twice (``THEN v IS a, v IS b``: jFuzzyLogic and
        fuzzylite apply both) -> one rule per conclusion, same condition and weight: each
        (rule, conclusion) pair is aggregated on its own, so the meaning is the same."""
        out: list[tuple[Rule, int | None]] = []
        for rule, line in self.rules:
            names = [o for o, _ in rule.consequents]
            if len(set(names)) == len(names):
                out.append((rule, line))
                continue
            where = f"line {line}" if line is not None else "a rule"
            self.notes.append(f"{where}: an output concluded twice in one rule: read as "
                              f"{len(names)} rules with the same condition (each conclusion "
                              "applies, as in the writing tool)")  # fmt: skip
            carried: tuple[str, ...] = ()  # conclusion hedges act on the degree in order
            for k, pair in enumerate(rule.consequents):
                if rule.hedges:
                    carried = rule.hedges[k] + carried  # applied right to left
                hedges = (carried,) if carried else ()
                out.append((dataclasses.replace(rule, consequents=(pair,), hedges=hedges), line))
        self.rules = out

    def build(self) -> RuleBase:
        """The validated rule base; validation errors name the source file and line."""
        locations: dict[str, int] = {}
        self.resolve_output_methods(locations)
        self.complete_sugeno()
        for attr, line in self.method_lines.items():
            if line is not None:
                key = {"and_": "and", "or_": "or"}.get(attr, attr)
                locations[f"methods.{key}"] = line
        variables: dict[str, tuple[Variable, ...]] = {}
        for section, drafts in (("inputs", self.inputs), ("outputs", self.outputs)):
            out = []
            for dv in drafts:
                path = f"{section}.{dv.name}"
                if dv.line is not None:
                    locations[path] = dv.line
                    locations[f"{path}.range"] = dv.range_line or dv.line
                for term, line in dv.terms:
                    if line is not None:
                        locations[f"{path}.terms.{term.name}"] = line
                if dv.default_line is not None:
                    locations[f"{path}.default"] = dv.default_line
                out.append(
                    Variable(
                        dv.name,
                        dv.range,
                        dv.unit,
                        tuple(t for t, _ in dv.terms),
                        dv.description,
                        dv.default,
                        hold_previous=dv.hold_previous,
                        **dv.methods,  # type: ignore[arg-type]
                    )
                )
            variables[section] = tuple(out)
        self.split_repeated_outputs()
        rules = []
        for k, (rule, line) in enumerate(self.rules):
            label = f"rules.list[{k}]"
            if line is not None:
                locations[label] = line
            rules.append(dataclasses.replace(rule, label=label))
        if self.rules and self.rules[0][1] is not None:
            locations["rules"] = self.rules[0][1]
        rb = RuleBase(
            name=self.name or Path(self.source).stem or "imported",
            inputs=variables["inputs"],
            outputs=variables["outputs"],
            rules=tuple(rules),
            methods=Methods().replace(**self.methods),
            description=self.description,
            source=self.source,
            locations=locations,
        )
        issues = check(rb, coverage=False)
        bad = errors(issues)
        if bad:
            raise InterchangeError(bad[:1])  # one line: the first problem
        for issue in issues:
            if "zero over the whole range" in issue.message or "no rule concludes anything" in (
                issue.message
            ):
                # legal (MATLAB and fuzzylite run it) but worth saying in the header
                self.notes.append(f"warning: {issue.path}: {issue.message}")
        return rb


# ---------------------------------------------------------------------------------------------
# shared by the fuzzylite-syntax formats (FLL, and the FCL extension fuzzylite writes)
# ---------------------------------------------------------------------------------------------

#: fuzzylite term class -> (fuzzytune kind, fuzzytune parameter names in fuzzylite's order).
#: fuzzylite's formulas (pyfuzzylite 8 ``fuzzylite/term.py``) equal ours term by term; see
#: docs/interchange.md for each one.
FL_KINDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "Triangle": ("tri", ("a", "b", "c")),
    "Trapezoid": ("trap", ("a", "b", "c", "d")),
    "Gaussian": ("gauss", ("mean", "sigma")),
    "GaussianProduct": ("gauss2", ("mean1", "sigma1", "mean2", "sigma2")),
    "Bell": ("gbell", ("center", "width", "slope")),
    "Sigmoid": ("sigmoid", ("center", "slope")),
    "SigmoidDifference": ("dsigmoid", ("center1", "slope1", "slope2", "center2")),
    "SigmoidProduct": ("psigmoid", ("center1", "slope1", "slope2", "center2")),
    "SShape": ("s", ("a", "b")),
    "ZShape": ("z", ("a", "b")),
    "PiShape": ("pi", ("a", "b", "c", "d")),
    "Concave": ("concave", ("inflection", "end")),
    "Cosine": ("cosine", ("center", "width")),
    "Spike": ("spike", ("center", "width")),
    "SemiEllipse": ("semiellipse", ("start", "end")),
    "Arc": ("arc", ("start", "end")),
    # fuzzylite's direction is compared with start (written inf / -inf); ours is its sign
    "Binary": ("binary", ("start", "direction")),
}
#: fuzzytune kind -> fuzzylite class (the inverse of FL_KINDS).
KIND_TO_FL = {kind: cls for cls, (kind, _) in FL_KINDS.items()}
KIND_TO_FL.update({"pwl": "Discrete", "constant": "Constant", "linear": "Linear",
                   "function": "Function", "formula": "Function"})  # fmt: skip
#: fuzzylite classes that exist but have no fuzzytune kind (refused by name).
FL_UNMAPPED = ("Constant", "Function", "Linear")
#: fuzzylite hedges (a word after ``is``); only ``not`` has a fuzzytune meaning.
FL_HEDGES = ("any", "extremely", "not", "seldom", "somewhat", "very")


def fl_term(
    cls: str,
    values: Sequence[float],
    name: str,
    var_range: tuple[float, float],
    source: str,
    line: int | None,
    notes: list[str],
) -> Term:
    """A fuzzylite term ``cls values...`` (height optional, must be 1) as a fuzzytune Term.

    ``Ramp`` and ``Rectangle`` and infinite ``Triangle``/``Trapezoid`` corners become a
    ``trap`` that is identical over the variable's range (noted in ``notes``).
    """
    where = f"term '{name}'"
    if cls == "Discrete":
        return discrete_term(values, name, source, line, where)
    if cls in ("Ramp", "Rectangle"):
        n = 2
    elif cls in FL_KINDS:
        n = len(FL_KINDS[cls][1])
    elif cls in FL_UNMAPPED:
        refuse(source, line, f"{where}: fuzzylite {cls} has no fuzzytune membership kind")
    else:
        refuse(source, line, f"{where}: unknown term class {cls!r}")
    if len(values) not in (n, n + 1):
        refuse(
            source,
            line,
            f"{where}: {cls} takes {n} parameters (and an optional height), got {len(values)}",
        )
    if len(values) == n + 1 and values[n] != 1.0:
        refuse(
            source,
            line,
            f"{where}: height {fmt(values[n])} is not 1; fuzzytune terms reach 1 (a "
            "scaled term is not expressible)",
        )
    v = [float(x) for x in values[:n]]
    if cls == "Binary":
        start, direction = v
        if math.isnan(direction) or not math.isfinite(start) or direction == start:
            refuse(source, line, f"{where}: Binary needs a finite start and a direction other "
                   "than the start (fuzzylite: inf rises, -inf falls)")  # fmt: skip
        sign = 1.0 if direction > start else -1.0
        if math.isfinite(direction):
            notes.append(f"{where}: fuzzylite Binary {fmt(start)} {fmt(direction)} written "
                         f"with direction {fmt(sign)} (only its side of start counts)")  # fmt: skip
        return Term(name, "binary", {"start": start, "direction": sign})
    finite_ok = cls in ("Rectangle", "Triangle", "Trapezoid")
    if any(math.isnan(x) for x in v) or (not finite_ok and any(math.isinf(x) for x in v)):
        refuse(source, line, f"{where}: {cls} parameters must be finite numbers")
    lo, hi = var_range
    if cls == "Ramp":
        start, end = v
        if start == end:
            refuse(source, line, f"{where}: Ramp with start == end is undefined in fuzzylite")
        if start < end:
            top = max(end, hi)
            params = {"a": start, "b": end, "c": top, "d": top}
        else:
            bottom = min(end, lo)
            params = {"a": bottom, "b": bottom, "c": end, "d": start}
        notes.append(f"{where}: fuzzylite Ramp {fmt(start)} {fmt(end)} written as a trap")
        return Term(name, "trap", params)
    if cls == "Rectangle":
        a, b = min(v), max(v)
        notes.append(f"{where}: fuzzylite Rectangle {fmt(v[0])} {fmt(v[1])} written as a trap")
        return _finite_trap(
            clamp_shoulders({"a": a, "b": a, "c": b, "d": b}, lo, hi), name, where, source, line
        )
    kind, names = FL_KINDS[cls]
    params = dict(zip(names, v))
    if cls in ("Triangle", "Trapezoid") and any(math.isinf(x) for x in v):
        if cls == "Triangle":
            a, b, c = v
            params = {"a": a, "b": b, "c": b, "d": c}
            kind = "trap"
        notes.append(f"{where}: infinite corner replaced by the range end (same on the range)")
        return _finite_trap(clamp_shoulders(params, lo, hi), name, where, source, line)
    return Term(name, kind, {k: params[k] for k in _order(kind)})


def discrete_term(
    values: Sequence[float], name: str, source: str, line: int | None, where: str
) -> Term:
    """fuzzylite ``Discrete x1 y1 x2 y2 ...`` (``numpy.interp`` of its pairs) as a ``pwl``."""
    v = [float(x) for x in values]
    if len(v) % 2:
        if v[-1] != 1.0:
            refuse(source, line, f"{where}: height {fmt(v[-1])} is not 1; fuzzytune terms "
                   "reach 1 (a scaled term is not expressible)")  # fmt: skip
        v = v[:-1]
    if not v:
        refuse(source, line, f"{where}: Discrete needs x y pairs")
    if not all(math.isfinite(x) for x in v):
        refuse(source, line, f"{where}: Discrete values must be finite numbers")
    points = tuple(zip(v[0::2], v[1::2]))
    if any(b[0] < a[0] for a, b in zip(points, points[1:])):
        refuse(source, line, f"{where}: Discrete x values must not decrease (fuzzylite's "
               "binary search needs them sorted)")  # fmt: skip
    return Term(name, "pwl", {}, points=points)


def _finite_trap(
    params: dict[str, float], name: str, where: str, source: str, line: int | None
) -> Term:
    if not all(math.isfinite(x) for x in params.values()):
        refuse(source, line, f"{where}: a corner stays infinite inside the range")
    return Term(name, "trap", params)


def _order(kind: str) -> tuple[str, ...]:
    return MF_KINDS[kind].params


def clamp_shoulders(p: dict[str, float], lo: float, hi: float) -> dict[str, float]:
    """A trap ``a b c d`` whose infinite corners are moved onto the range ``[lo, hi]``.

    In fuzzylite a trapezoid with ``a = -inf`` is 1 everywhere up to ``c`` (and with ``d =
    inf`` 1 from ``b`` on); ``a = b = min(lo, c)`` (``c = d = max(hi, b)``) is the same
    function on the range. Corners that stay infinite are refused by the caller.
    """
    a, b, c, d = p["a"], p["b"], p["c"], p["d"]
    if a == -math.inf:
        a = b = min(lo, c)
    if d == math.inf:
        c = d = max(hi, b)
    return {"a": a, "b": b, "c": c, "d": d}


def push_negations(expr: Expr, and_: str, or_: str, source: str, what: str) -> Expr:
    """``expr`` with every ``not`` on an atom, by De Morgan, or refuse.

    De Morgan is exact for the dual pairs (``min``, ``max``) and (``prod``, ``probor``):
    ``1 - min(a, b) = max(1 - a, 1 - b)`` and ``1 - ab = (1-a) + (1-b) - (1-a)(1-b)``.
    """

    def walk(e: Expr, negate: bool) -> Expr:
        if isinstance(e, Is):
            return Not(e) if negate else e
        if isinstance(e, Not):
            return walk(e.expr, not negate)
        items = tuple(walk(i, negate) for i in e.items)
        if not negate:
            return type(e)(items)
        if (and_, or_) not in (("min", "max"), ("prod", "probor")):
            refuse(
                source,
                None,
                f"{what}: 'not' over an and/or expression has no equivalent in this format "
                f"with and = {and_!r}, or = {or_!r} (De Morgan holds only for min/max and "
                "prod/probor)",
            )
        return Or(items) if isinstance(e, And) else And(items)

    return walk(expr, False)


def header_comment(source: str, fmt_name: str, notes: Iterable[str], dialect: str = "") -> str:
    """The comment lines put on top of an imported rule file (the file's name, no path)."""
    import textwrap

    from fuzzytune import __version__

    name = Path(source).name or source
    lines = [
        f"# Imported from {fmt_name} file {name} by fuzzytune {__version__}",
        *(
            [f"# dialect: {dialect} (its defaults are applied; each is noted below)"]
            if dialect
            else []
        ),  # fmt: skip
        "# (fuzzytune import; mapping: docs/interchange.md). Numbers are the file's, exactly.",
    ]
    for n in notes:
        lines += textwrap.wrap(n, 96, initial_indent="# note: ", subsequent_indent="#   ")
    return "\n".join(lines) + "\n"


def to_toml(rb: RuleBase, notes: Sequence[str], fmt_name: str, dialect: str = "") -> str:
    """The imported rule base as a rule file: header comments, then the fresh document."""
    from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase

    text = header_comment(rb.source, fmt_name, notes, dialect) + dumps_rulebase(rb)
    back = loads_rulebase(text, source="<imported>")
    if back != rb:
        refuse(rb.source, None, "the imported rule base does not survive the TOML round trip")
    return text


def parse_file(
    path: str | os.PathLike[str],
    what: str,
    parse: Callable[[str, str], tuple[RuleBase, list[str], str]],
) -> tuple[RuleBase, list[str], str]:
    """Read ``path`` safely (:func:`read_source`) and ``parse(text, source)``.

    ``parse`` returns the rule base, its notes and the dialect. When the file was not UTF-8
    and was read as Windows-1252, the notes say so, and so does any refusal (a syntax error
    in such a file may be an encoding problem).
    """
    source = os.fspath(path)
    text, enc_notes = read_source(path, what)
    try:
        rb, notes, dialect = parse(text, source)
    except InterchangeError as err:
        if not enc_notes:
            raise
        issue = err.issues[0]
        raise InterchangeError(
            [Issue(issue.path, f"{issue.message} (note: {enc_notes[0]})", issue.source, issue.line)]
        ) from None
    return rb, enc_notes + notes, dialect


def simple_name(source: str) -> str:
    """A file name without its folders, for headers of written files (no machine paths)."""
    return Path(source).name or source


def flat_connective(expr: Expr) -> Expr:
    """Merge nested same-kind connectives (``(a and b) and c`` -> ``a and b and c``): exact,
    since min/max/prod/probor are associative."""
    if isinstance(expr, Is):
        return expr
    if isinstance(expr, Not):
        return Not(flat_connective(expr.expr))
    items: list[Expr] = []
    for item in expr.items:
        item = flat_connective(item)
        if type(item) is type(expr):
            items.extend(item.items)
        else:
            items.append(item)
    return type(expr)(tuple(items))


def write_expr(expr: Expr, words: dict[str, str], top: bool = True) -> str:
    """An antecedent (negations on atoms only) in ``words``' keywords, parenthesised fully
    below the top level, so that no reader's precedence can change it."""
    if isinstance(expr, Is):
        return f"{expr.variable} {words['is']} {expr.term}"
    if isinstance(expr, Not):
        if not isinstance(expr.expr, Is):
            raise ValueError("push_negations first")
        e = expr.expr
        return f"{e.variable} {words['is']} {words['not']} {e.term}"
    op = f" {words['and'] if isinstance(expr, And) else words['or']} "
    text = op.join(write_expr(i, words, top=False) for i in expr.items)
    return text if top else f"({text})"


def check_methods(rb: RuleBase, allowed: dict[str, Sequence[str]], target: str) -> None:
    """Refuse (one line) a method value ``target`` has no exact equivalent for."""
    for attr, values in allowed.items():
        value = getattr(rb.methods, attr)
        if value not in values:
            key = attr.rstrip("_")
            refuse(
                rb.source or rb.name,
                None,
                f"methods.{key} = {value!r} cannot be written as {target} "
                f"({target} expresses {', '.join(values)}; docs/interchange.md)",
            )


def write_file(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` through the one safe writer (:func:`fuzzytune._files.atomic_write`:
    unique temporary file, fsync, rename; a full disk is one line naming ``path``)."""
    from fuzzytune import _files

    _files.atomic_write(path, text, what="interchange file", error=InterchangeError)
