"""What the interchange formats (``fis``, ``fll``, ``fcl``) share; private to ``formats``.

Each format module is the only one that knows its syntax. They all build a
:class:`~fuzzytune.spec.model.RuleBase` through a :class:`Draft` (which remembers the source
line of every part, so that the validator's messages name the imported file and line), refuse
what cannot be mapped with :func:`refuse` (one line: ``file:line: message``), and write
numbers with :func:`fmt` (``repr(float)``: exact round trip, never 3 decimals).

The mapping tables (what maps, what is refused, and why) are in ``docs/interchange.md``.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

from fuzzytune.errors import Issue, SpecError
from fuzzytune.spec.grammar import KEYWORDS, is_name
from fuzzytune.spec.mf_kinds import MF_KINDS
from fuzzytune.spec.model import And, Expr, Is, Methods, Not, Or, Rule, RuleBase, Term, Variable
from fuzzytune.spec.validate import check, errors

__all__ = [
    "InterchangeError",
    "refuse",
    "fmt",
    "parse_number",
    "read_text",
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


def read_text(path: str | os.PathLike[str]) -> str:
    """Read a text file (UTF-8, BOM ignored; Latin-1 as the fallback MATLAB files need)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        refuse(os.fspath(path), None, f"cannot read the file: {err.strerror or err}")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        # MATLAB writes .fis files in the platform encoding; Latin-1 decodes any byte, and
        # non-ASCII can only occur in names and descriptions, which are checked afterwards.
        return data.decode("latin-1")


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

    def build(self) -> RuleBase:
        """The validated rule base; validation errors name the source file and line."""
        locations: dict[str, int] = {}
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
                    )
                )
            variables[section] = tuple(out)
        rules = []
        for k, (rule, line) in enumerate(self.rules):
            label = f"rules.list[{k}]"
            if line is not None:
                locations[label] = line
            rules.append(Rule(rule.antecedent, rule.consequents, rule.weight, label))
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
        bad = errors(check(rb, coverage=False))
        if bad:
            raise InterchangeError(bad)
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
}
#: fuzzytune kind -> fuzzylite class (the inverse of FL_KINDS).
KIND_TO_FL = {kind: cls for cls, (kind, _) in FL_KINDS.items()}
#: fuzzylite classes that exist but have no fuzzytune kind (refused by name).
FL_UNMAPPED = (
    "Arc",
    "Binary",
    "Concave",
    "Constant",
    "Cosine",
    "Discrete",
    "Function",
    "Linear",
    "SemiEllipse",
    "Spike",
)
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


def header_comment(source: str, fmt_name: str, notes: Iterable[str]) -> str:
    """The comment lines put on top of an imported rule file."""
    from fuzzytune import __version__

    lines = [
        f"# Imported from {fmt_name} file {source} by fuzzytune {__version__}",
        "# (fuzzytune import; mapping: docs/interchange.md). Numbers are the file's, exactly.",
    ]
    import textwrap

    for n in notes:
        lines += textwrap.wrap(n, 96, initial_indent="# note: ", subsequent_indent="#   ")
    return "\n".join(lines) + "\n"


def to_toml(rb: RuleBase, notes: Sequence[str], fmt_name: str) -> str:
    """The imported rule base as a rule file: header comments, then the fresh document."""
    from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase

    text = header_comment(rb.source, fmt_name, notes) + dumps_rulebase(rb)
    back = loads_rulebase(text, source="<imported>")
    if back != rb:
        refuse(rb.source, None, "the imported rule base does not survive the TOML round trip")
    return text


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
    """Write ``text`` atomically (temporary file, then rename); one line when it fails."""
    import tempfile

    dest = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    except OSError as err:
        refuse(os.fspath(path), None, f"cannot write: {err.strerror or err}")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
