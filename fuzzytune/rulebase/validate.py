"""Validation of a rule base: ``check(rb)`` collects every problem at once and never raises.

Each problem is an :class:`~fuzzytune.errors.Issue` with the TOML key path, the file and
(when the rule base came from a file) the line. Checks are flat: one function per concern,
each appending to one list, so a broken part never hides the problems of another.

Errors (the rule base cannot be used as declared):

- methods: unknown AND / OR / implication / aggregation / defuzzification / out-of-range
  names (the known ones are listed); ``resolution`` below 3 or above
  :data:`MAX_RESOLUTION`; the same for an output's own ``aggregation``, ``defuzzification``
  and ``resolution`` (and those keys on an input);
- output types: a Takagi-Sugeno output (constant/linear terms) whose defuzzification is not
  ``wtaver``/``wtsum``; ``wtaver``/``wtsum`` on an output of membership functions; ``bisector``
  on a singleton output; an output mixing term types (Sugeno, singleton, membership
  functions); singleton/constant/linear terms on an input; a linear term whose coefficients
  are not one per input plus the constant;
- variables: no inputs or outputs; names that are not identifiers or are keywords; a name
  used twice; a range that is not two finite numbers with ``low < high`` (empty or inverted)
  and a finite ``high - low``;
  no terms; duplicate term names; unknown MF kinds; missing, unknown or non-finite
  parameters; the kind's own constraints (``mf_kinds``: sigma > 0, a <= b <= c ..., pwl x
  non-decreasing and 0 <= y <= 1); an input term
  an output ``default`` outside the output range;
- rules: none at all; unknown variables or terms; an output tested in a condition or an
  input in a conclusion; an output concluded twice by one rule; a weight outside [0, 1];
  ``and``/``or`` with fewer than two items; an output variable that no rule concludes and
  that has no ``default`` (every evaluation would fail).

Warnings (legal, but probably not meant):

- a constant or singleton term outside its output's range; an output term (almost) zero
  everywhere inside its range (MATLAB and fuzzylite run such files: it adds nothing); an
  input term (almost) zero everywhere inside its range (MATLAB, fuzzylite and jFuzzyLogic run
  such files: rules testing it never fire there);
- an output with a ``default`` that no rule concludes (MATLAB and jFuzzyLogic run such files:
  it is always its default);
- parameters outside the range: decided as a *warning* when the term's membership never
  reaches 0.5 inside the range (a shoulder placed partly outside is normal and not flagged;
  a term invisible inside the range is its own warning, above);
- terms not monotone by peak (declare them left to right, or right to left);
- ``resolution`` below 101 (coarse defuzzification);
- an output term, input variable or input term that no rule uses;
- duplicate or contradicting rules (same condition);
- coverage gaps: boxes of a grid over the inputs where no rule fires above
  :data:`COVERAGE_THRESHOLD`, e.g. ``no rule fires above 0.05 for zncc in [0.9, 1] x depth in
  [3.5, 4]`` (with several outputs, per output: ``no rule for output 'speed' fires ...``).
  Run only when there are no errors.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
from collections.abc import Mapping, Sequence

import numpy as np

from fuzzytune.errors import Issue
from fuzzytune.rulebase.grammar import CONCLUSION_HEDGES, KEYWORDS, is_name
from fuzzytune.rulebase.mf_kinds import (
    MF_KINDS,
    evaluate_term,
    formula_values,
    hedge_problem,
    known_kinds,
    sugeno_formula_problems,
    term_peak,
    term_problems,
)
from fuzzytune.rulebase.model import (
    ALL_AGGREGATION_METHODS,
    AND_METHODS,
    DEFUZZIFICATION_METHODS,
    IMPLICATION_METHODS,
    NORM_AGGREGATIONS,
    OR_METHODS,
    OUT_OF_RANGE_POLICIES,
    OUTPUT_METHOD_KEYS,
    SUGENO_DEFUZZIFICATION,
    SUGENO_KINDS,
    TSUKAMOTO_FL6_DEFUZZIFICATION,
    And,
    Expr,
    Is,
    Not,
    Or,
    Rule,
    RuleBase,
    Term,
    Variable,
)
from fuzzytune.rulebase.norms import norm
from fuzzytune.rulebase.tsukamoto import tsukamoto_problem

__all__ = [
    "check",
    "errors",
    "line_for",
    "COVERAGE_THRESHOLD",
    "COVERAGE_POINTS",
    "MIN_RESOLUTION",
    "COARSE_RESOLUTION",
    "MAX_RESOLUTION",
]

#: A grid point is a coverage gap when no rule's (weighted) firing strength exceeds this.
COVERAGE_THRESHOLD = 0.05
#: About how many grid points the coverage check evaluates (spread over the inputs).
COVERAGE_POINTS = 20_000
#: Below this output resolution the rule base is an error; below COARSE_RESOLUTION a warning.
MIN_RESOLUTION = 3
COARSE_RESOLUTION = 101
#: Above this output resolution the rule base is an error (sampled sets would need gigabytes).
MAX_RESOLUTION = 1_000_001
#: A term whose maximum membership inside its range is below this is an error.
INVISIBLE_TERM = 0.01
#: Narrowest width (sigma, gbell width, a sloped tri/trap/s/z/pi edge, 1/|slope| of a sigmoid)
#: accepted, relative to the variable's range ``high - low``. Narrower terms are numerically a
#: spike or a step: ``(x - mean) / sigma`` overflows, ``1 / width`` is inf and ``0 * inf`` NaN.
#: Subnormal widths (< 2.2e-308, e.g. ``sigma = 5e-324``) are always refused.
MIN_RELATIVE_WIDTH = 1e-12
#: (kind -> parameters that are widths) and (kind -> (left, right) edge pairs whose distance is
#: a width when it is not 0) and (kind -> slope parameters).
_WIDTH_PARAMS = {"gauss": ("sigma",), "gauss2": ("sigma1", "sigma2"), "gbell": ("width",)}
_EDGE_PAIRS = {
    "tri": (("a", "b"), ("b", "c")),
    "trap": (("a", "b"), ("c", "d")),
    "pi": (("a", "b"), ("c", "d")),
    "s": (("a", "b"),),
    "z": (("a", "b"),),
}
_SLOPE_PARAMS = {
    "sigmoid": ("slope",),
    "dsigmoid": ("slope1", "slope2"),
    "psigmoid": ("slope1", "slope2"),
}
_MAX_GAP_MESSAGES = 5

# TOML key -> (Methods attribute, known names)
_METHODS = {
    "and": ("and_", AND_METHODS),
    "or": ("or_", OR_METHODS),
    "implication": ("implication", IMPLICATION_METHODS),
    "aggregation": ("aggregation", ALL_AGGREGATION_METHODS),
    "defuzzification": ("defuzzification", DEFUZZIFICATION_METHODS),
    "out_of_range": ("out_of_range", OUT_OF_RANGE_POLICIES),
}


def _parent(path: str) -> str:
    m = re.search(r"\[\d+\]$", path)
    if m:
        return path[: m.start()]
    return path.rpartition(".")[0]


def line_for(locations: Mapping[str, int], path: str) -> int | None:
    """Best-known 1-based line of a key path: the path itself or its nearest known parent.

    Unlike :meth:`RuleBase.line_of` this also steps out of array elements
    (``rules.table[0].cells[2][3]`` -> ``rules.table[0].cells[2]`` -> ...).
    """
    while path:
        if path in locations:
            return locations[path]
        path = _parent(path)
    return None


def _mean(word: str, known: Sequence[str]) -> str:
    folded = [k for k in known if k.lower() == word.lower()]
    close = folded or difflib.get_close_matches(word, list(known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _known(names: Sequence[str]) -> str:
    return ", ".join(names) if names else "(none)"


def _fmt(x: float) -> str:
    return f"{x:g}"


def _sugeno_words(var: Variable) -> str:
    """The Takagi-Sugeno kinds named in a message (formula only where the output has one)."""
    kinds = SUGENO_KINDS if any(t.kind == "formula" for t in var.terms) else SUGENO_KINDS[:2]
    return "/".join(kinds)


class _Checker:
    def __init__(self, rb: RuleBase) -> None:
        self.rb = rb
        self.issues: list[Issue] = []

    def add(self, path: str, message: str, severity: str = "error") -> None:
        line = line_for(self.rb.locations, path) if self.rb.locations else None
        self.issues.append(Issue(path, message, self.rb.source, line, severity))

    def warn(self, path: str, message: str) -> None:
        self.add(path, message, "warning")

    @property
    def n_errors(self) -> int:
        return sum(i.severity == "error" for i in self.issues)

    # -- methods -----------------------------------------------------------------------------
    def methods(self) -> None:
        m = self.rb.methods
        for key, (attr, known) in _METHODS.items():
            value = getattr(m, attr)
            if value not in known:
                what = "out-of-range policy" if key == "out_of_range" else f"{key} method"
                self.add(
                    f"methods.{key}",
                    f"unknown {what} {value!r}{_mean(str(value), known)}; "
                    f"known: {', '.join(sorted(known))}",
                )
        self.resolution(m.resolution, "methods.resolution")
        for var in self.rb.outputs:
            path = f"outputs.{var.name}"
            for key, known in (
                ("aggregation", ALL_AGGREGATION_METHODS),
                ("defuzzification", DEFUZZIFICATION_METHODS),
            ):
                value = getattr(var, key)
                if value is not None and value not in known:
                    self.add(
                        f"{path}.{key}",
                        f"unknown {key} method {value!r}{_mean(str(value), known)}; "
                        f"known: {', '.join(sorted(known))}",
                    )
            if var.resolution is not None:
                self.resolution(var.resolution, f"{path}.resolution")
        for var in self.rb.inputs:
            for key in OUTPUT_METHOD_KEYS:
                if getattr(var, key) is not None:
                    self.add(
                        f"inputs.{var.name}.{key}",
                        f"'{key}' is for outputs only (input '{var.name}' has one)",
                    )

    def resolution(self, res: object, path: str) -> None:
        if not isinstance(res, int) or isinstance(res, bool) or res < MIN_RESOLUTION:
            self.add(
                path,
                f"resolution must be an integer >= {MIN_RESOLUTION} (samples of each output "
                f"range), got {res!r}",
            )
        elif res > MAX_RESOLUTION:
            self.add(
                path,
                f"resolution must be at most {MAX_RESOLUTION} (samples of each output range), "
                f"got {res}",
            )
        elif res < COARSE_RESOLUTION:
            self.warn(
                path,
                f"resolution {res} is coarse (below {COARSE_RESOLUTION}): defuzzified outputs "
                "move in steps of (high - low) / (resolution - 1)",
            )

    # -- variables ---------------------------------------------------------------------------
    def variables(self) -> None:
        rb = self.rb
        if not rb.inputs:
            self.add("inputs", "no input variables")
        if not rb.outputs:
            self.add("outputs", "no output variables")
        seen: dict[str, str] = {}
        for section, variables in (("inputs", rb.inputs), ("outputs", rb.outputs)):
            for var in variables:
                path = f"{section}.{var.name}"
                if var.name in seen:
                    self.add(path, f"variable name '{var.name}' already used by {seen[var.name]}")
                else:
                    seen[var.name] = path
                self.variable(var, path, section == "outputs")

    def variable(self, var: Variable, path: str, is_output: bool) -> None:
        if not is_name(var.name):
            self.add(path, self._bad_name("variable", var.name))
        range_ok = self.range(var, path)
        if not var.terms:
            self.add(f"{path}.terms", "no terms: a variable needs at least one named term")
        names: dict[str, int] = {}
        valid: list[Term] = []
        for t in var.terms:
            tpath = f"{path}.terms.{t.name}"
            if t.name in names:
                self.add(tpath, f"duplicate term name '{t.name}'")
                continue
            names[t.name] = 1
            if not is_name(t.name):
                self.add(tpath, self._bad_name("term", t.name))
            if not self.term_role(t, var, tpath, is_output):
                continue
            if self.term(t, tpath) and (not range_ok or self.term_width(t, var, tpath)):
                valid.append(t)
                if range_ok:
                    self.term_in_range(t, var, tpath, is_output)
        if is_output:
            self.output_type(var, path, valid)
        self.term_order([t for t in valid if math.isfinite(term_peak(t))], path)
        self.duplicate_terms(valid, path)
        if not is_output and var.hold_previous:
            self.add(f"{path}.hold_previous", "hold_previous is for outputs only")
        if is_output and var.hold_previous:  # results depend on the order of the points
            self.warn(
                f"{path}.hold_previous",
                "the previous value is kept where no rule fires (fuzzytune.engines.engine_for, "
                "everywhere): rows in order are time steps (eval --csv, a log's episodes), "
                "controllers hold it between steps, control surfaces draw each point on its own",
            )
        if is_output and var.default is not None:
            d = var.default
            lo, hi = var.range
            if not math.isfinite(d):
                self.add(f"{path}.default", f"default must be a finite number, got {_fmt(d)}")
            elif range_ok and not lo <= d <= hi:
                self.add(
                    f"{path}.default",
                    f"default {_fmt(d)} is outside the output range [{_fmt(lo)}, {_fmt(hi)}]",
                )

    def term_role(self, t: Term, var: Variable, path: str, is_output: bool) -> bool:
        """Refuse output-only kinds on an input and check a linear term's coefficients."""
        kind = MF_KINDS.get(t.kind)
        if kind is None:
            return True  # term() reports the unknown kind
        if is_output and kind.role == "input":
            self.add(
                f"{path}.kind",
                f"a {t.kind} term is for inputs only (fuzzylite's hedges on a conclusion "
                "change the rule's degree, not the term)",
            )
            return False
        if t.kind == "hedge" and t.base is not None:
            if t.base.name not in var.term_names or var.term(t.base.name) != t.base:
                self.add(
                    f"{path}.of",
                    f"hedge term '{t.name}': its base '{t.base.name}' must be a term of "
                    f"'{var.name}' (the same term)",
                )
                return False
        if not is_output and kind.role not in ("mf", "input"):
            what = (
                "a Takagi-Sugeno output value, not a membership function"
                if kind.role == "sugeno"
                else "an output term (its degree is 0 almost everywhere)"
            )
            self.add(
                f"{path}.kind",
                f"a {t.kind} term is {what}: inputs take membership functions "
                f"({', '.join(k for k, v in MF_KINDS.items() if v.role == 'mf')})",
            )
            return False
        if t.kind == "linear":
            names = self.rb.input_names
            if len(t.coefficients) != len(names) + 1:
                self.add(
                    f"{path}.coefficients",
                    f"linear term needs {len(names) + 1} coefficients (one per input: "
                    f"{', '.join(names) or '-'}; then the constant), got {len(t.coefficients)}",
                )
                return False
            bad = [c for c in t.coefficients if not isinstance(c, int | float) or c != c]
            if bad or not all(math.isfinite(c) for c in t.coefficients):
                self.add(
                    f"{path}.coefficients",
                    f"linear coefficients must be finite numbers, got {t.coefficients!r}",
                )
                return False
        if t.kind == "formula":
            outs = self.rb.output_names
            readable = self.rb.input_names + outs[: outs.index(var.name)]
            for suffix, message in sugeno_formula_problems(t.formula, readable):
                self.add(path + suffix, message)
                return False
        return True

    def output_type(self, var: Variable, path: str, terms: Sequence[Term]) -> None:
        """One type of term per output, and the defuzzification that type allows."""
        groups: dict[str, list[str]] = {}
        for t in var.terms:
            if t.kind in MF_KINDS:
                role = MF_KINDS[t.kind].role
                group = "sugeno" if role == "sugeno" else t.kind if role == "output" else "mf"
                groups.setdefault(group, []).append(t.kind)
        if len(groups) > 1:
            listing = "; ".join(
                f"{sorted(set(kinds))[0] if g != 'mf' else ', '.join(sorted(set(kinds)))}"
                for g, kinds in groups.items()
            )
            self.add(
                f"{path}.terms",
                f"output '{var.name}' mixes term types ({listing}): a Takagi-Sugeno output takes "
                f"only {_sugeno_words(var)} terms, a singleton output only singletons, any other "
                "output only membership functions",
            )
            return
        if not groups:
            return
        group = next(iter(groups))
        m = self.rb.methods_for(var.name)
        d = m.defuzzification
        if d not in DEFUZZIFICATION_METHODS:
            return  # reported by methods()
        where = (
            f"{path}.defuzzification"
            if var.defuzzification is not None
            else "methods.defuzzification"
        )
        if group == "sugeno" and d not in SUGENO_DEFUZZIFICATION:
            self.add(
                where,
                f"output '{var.name}' is Takagi-Sugeno ({_sugeno_words(var)} terms): its "
                f"defuzzification must be wtaver or wtsum, got {d!r} (set "
                f"outputs.{var.name}.defuzzification or methods.defuzzification)",
            )
        elif group == "mf" and d in SUGENO_DEFUZZIFICATION + TSUKAMOTO_FL6_DEFUZZIFICATION:
            # Tsukamoto: each rule's value is where its monotonic term takes the rule's degree
            fl6 = d in TSUKAMOTO_FL6_DEFUZZIFICATION
            for term in var.terms:
                problem = tsukamoto_problem(term, var.range[0], var.range[1], fl6)
                if problem is not None:
                    self.add(
                        where,
                        f"defuzzification {d!r} of output '{var.name}' needs constant, linear "
                        "or singleton terms, or monotonic membership functions (Tsukamoto); "
                        f"term '{term.name}': {problem} (else centroid, bisector, mom, som, "
                        "lom)",
                    )
                    break
        elif group != "mf" and d in TSUKAMOTO_FL6_DEFUZZIFICATION:
            self.add(
                where,
                f"defuzzification {d!r} (fuzzylite 5/6's Tsukamoto) needs monotonic "
                f"membership-function terms; output '{var.name}' has {group} terms",
            )
        elif group == "singleton" and d == "mom_first":
            self.add(
                where,
                f"output '{var.name}' has singleton terms: mom_first (the first maximal "
                "plateau of a sampled set) is for membership-function outputs (use mom, som "
                "or lom)",
            )
        elif group == "singleton" and d == "bisector":
            self.add(
                where,
                f"output '{var.name}' has singleton terms: bisector is not defined for them "
                "(use centroid = COGS, mom, som, lom, wtaver or wtsum)",
            )
        if group == "singleton" and d not in SUGENO_DEFUZZIFICATION:
            if m.aggregation in NORM_AGGREGATIONS:
                self.add(
                    f"{path}.aggregation" if var.aggregation is not None else "methods.aggregation",
                    f"output '{var.name}' has singleton terms: aggregation {m.aggregation!r} is "
                    "for membership-function outputs (use max, sum, min or probor)",
                )

    @staticmethod
    def _bad_name(what: str, name: str) -> str:
        if name.lower() in KEYWORDS:
            return f"{what} name '{name}' is a rule keyword ({', '.join(sorted(KEYWORDS))})"
        return (
            f"{what} name {name!r} is not usable in rules: letters, digits and '_' only, "
            "not starting with a digit"
        )

    def range(self, var: Variable, path: str) -> bool:
        rng = var.range
        if len(rng) != 2 or not all(isinstance(x, int | float) for x in rng):
            self.add(f"{path}.range", f"range must be [low, high], got {rng!r}")
            return False
        lo, hi = rng
        if not (math.isfinite(lo) and math.isfinite(hi)):
            self.add(f"{path}.range", f"range must be two finite numbers, got [{lo}, {hi}]")
            return False
        if lo == hi:
            self.add(f"{path}.range", f"empty range [{_fmt(lo)}, {_fmt(hi)}]: needs low < high")
            return False
        if lo > hi:
            self.add(f"{path}.range", f"inverted range [{_fmt(lo)}, {_fmt(hi)}]: needs low < high")
            return False
        if not math.isfinite(hi - lo):
            self.add(
                f"{path}.range",
                f"range [{_fmt(lo)}, {_fmt(hi)}] is too wide: high - low must be a finite number",
            )
            return False
        return True

    def term(self, t: Term, path: str) -> bool:
        kind = MF_KINDS.get(t.kind)
        if kind is None:
            self.add(
                f"{path}.kind" if t.kind else path,
                f"unknown membership-function kind {t.kind!r}"
                f"{_mean(t.kind, list(MF_KINDS))}; known: {known_kinds()}",
            )
            return False
        ok = True
        for p in t.params:
            if p not in kind.params:
                self.add(
                    f"{path}.{p}",
                    f"unknown parameter '{p}' for {kind.name}{_mean(p, kind.keys)}; "
                    f"{kind.name} takes {', '.join(kind.keys)}",
                )
                ok = False
        missing = [p for p in kind.params if p not in t.params]
        if missing:
            self.add(
                path,
                f"{kind.name} needs {', '.join(missing)} (parameters: {', '.join(kind.params)})",
            )
            ok = False
        for p in kind.params:
            v = t.params.get(p)
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v)):
                self.add(f"{path}.{p}", f"parameter '{p}' must be a finite number, got {v!r}")
                ok = False
        if t.points and t.kind != "pwl":
            self.add(f"{path}.points", f"points are for pwl terms only, not {kind.name}")
            ok = False
        if t.formula and t.kind not in ("function", "formula"):
            self.add(f"{path}.formula", f"a formula is for function and formula terms only, "
                     f"not {kind.name}")  # fmt: skip
            ok = False
        if t.coefficients and t.kind != "linear":
            self.add(
                f"{path}.coefficients", f"coefficients are for linear terms only, not {kind.name}"
            )
            ok = False
        if (t.hedges or t.base is not None) and t.kind != "hedge":
            self.add(f"{path}.hedges", f"hedges and 'of' are for hedge terms only, not {kind.name}")
            ok = False
        if not ok:
            return False
        problems = term_problems(t)
        for suffix, msg in problems:
            self.add(path + suffix, msg)
        return not problems

    def term_width(self, t: Term, var: Variable, path: str) -> bool:
        """Refuse widths that are subnormal or below ``MIN_RELATIVE_WIDTH`` of the range."""
        lo, hi = var.range
        span = float(hi) - float(lo)
        floor = max(span * MIN_RELATIVE_WIDTH, sys.float_info.min)
        p = t.params
        problems: list[tuple[str, str]] = []
        for name in _WIDTH_PARAMS.get(t.kind, ()):
            if abs(p[name]) < floor:
                problems.append((name, f"{name} = {p[name]!r}"))
        for left, right in _EDGE_PAIRS.get(t.kind, ()):
            d = float(p[right]) - float(p[left])
            if d != 0 and abs(d) < floor:
                problems.append((right, f"{right} - {left} = {d!r}"))
        if t.kind == "pwl":
            for i in range(1, len(t.points)):
                d = float(t.points[i][0]) - float(t.points[i - 1][0])
                if d != 0 and abs(d) < floor:
                    problems.append((f"points[{i}]", f"x[{i}] - x[{i - 1}] = {d!r}"))
        for name in _SLOPE_PARAMS.get(t.kind, ()):
            slope = abs(float(p[name]))
            if slope and (not math.isfinite(1.0 / slope) or 1.0 / slope < floor):
                problems.append((name, f"1/|{name}| = {1.0 / slope if slope else math.inf!r}"))
        for name, what in problems:
            self.add(
                f"{path}.{name}",
                f"{t.kind} width {what} is too small for the range [{_fmt(lo)}, {_fmt(hi)}]: "
                f"expected at least {floor:.3g} ((high - low) x {MIN_RELATIVE_WIDTH:g}); "
                "narrower terms are numerically a spike (use tri/trap with a == b, or two pwl "
                "points with equal x, for a vertical edge)",
            )
        return not problems

    def duplicate_terms(self, terms: Sequence[Term], path: str) -> None:
        """Warn about two terms of one variable with the same kind and parameters."""
        seen: dict[tuple, str] = {}
        for t in terms:
            key = (
                t.kind,
                tuple(sorted((k, float(v)) for k, v in t.params.items())),
                t.points,
                t.coefficients,
                t.formula,
                t.hedges,
                t.base,
            )
            if key in seen:
                self.warn(
                    f"{path}.terms.{t.name}",
                    f"term '{t.name}' is identical to '{seen[key]}' (same {t.kind} and "
                    "parameters): rules cannot tell them apart; remove one or change it",
                )
            else:
                seen[key] = t.name

    def term_in_range(self, t: Term, var: Variable, path: str, is_output: bool = False) -> None:
        lo, hi = var.range
        if t.kind == "function":
            x = np.linspace(lo, hi, 1001)
            with np.errstate(all="ignore"):
                y = formula_values(t.formula, x, clip=False)
            where = f"(of 1001 points over the range [{_fmt(lo)}, {_fmt(hi)}])"
            if np.isnan(y).any():
                k = int(np.argmax(np.isnan(y)))
                self.add(f"{path}.formula", f"formula {t.formula!r} is not a number at x = "
                         f"{_fmt(x[k])} {where}")  # fmt: skip
                return
            outside = (y < 0.0) | (y > 1.0)
            if outside.any():
                k = int(np.argmax(outside))
                self.warn(f"{path}.formula", f"formula {t.formula!r} is {_fmt(y[k])} at x = "
                          f"{_fmt(x[k])} {where}: memberships are clipped to [0, 1]")  # fmt: skip
        where = f"[{_fmt(lo)}, {_fmt(hi)}]"
        if t.kind in ("linear", "formula"):
            return  # a function of the inputs: its values are not bounded by the output range
        if t.kind in ("constant", "singleton") and not lo <= t.params["value"] <= hi:
            self.warn(
                path,
                f"{t.kind} value {_fmt(t.params['value'])} is outside the output range {where}"
                + (": the output can leave its range" if t.kind == "singleton" else ""),
            )
            return
        if t.kind == "constant":
            return
        xs = np.linspace(lo, hi, 1001)
        peak = term_peak(t)
        if math.isfinite(peak) and lo <= peak <= hi:
            xs = np.append(xs, peak)
        if t.kind == "pwl":
            xs = np.append(xs, [p[0] for p in t.points if lo <= p[0] <= hi])
        top = float(np.max(evaluate_term(t, xs)))
        if top < INVISIBLE_TERM and is_output:
            # MATLAB and fuzzylite run such files: the term only adds nothing to the output
            self.warn(
                path,
                f"{t.kind} term is (almost) zero over the whole range {where} "
                f"(max membership {top:.3g}): rules concluding it add nothing to the output",
            )
        elif top < INVISIBLE_TERM:
            # MATLAB, fuzzylite and jFuzzyLogic run such files (jFuzzyLogic's own examples use
            # an always-zero term to state a range): the term never fires inside the range
            self.warn(
                path,
                f"{t.kind} term is (almost) zero over the whole range {where} "
                f"(max membership {top:.3g}): its parameters lie outside the range, so it never "
                "fires there",
            )
        elif top < 0.5:
            self.warn(
                path,
                f"{t.kind} term peaks outside the range {where}: its membership inside never "
                f"exceeds {top:.2f}",
            )

    def term_order(self, terms: Sequence[Term], path: str) -> None:
        peaks = [(t.name, term_peak(t)) for t in terms]
        values = [p for _, p in peaks]
        up = all(a <= b for a, b in zip(values, values[1:]))
        down = all(a >= b for a, b in zip(values, values[1:]))
        if not (up or down):
            listing = ", ".join(f"{n} {_fmt(p)}" for n, p in peaks)
            self.warn(
                f"{path}.terms",
                f"terms are not in order of their peaks ({listing}); declare them from low to "
                "high (or high to low) so tables, plots and tuning read naturally",
            )

    # -- rules -------------------------------------------------------------------------------
    def rules(self, *, reachability: bool = True) -> None:
        rb = self.rb
        if not rb.rules and reachability:
            self.add("rules", "no rules")
            return
        inputs = {v.name: v for v in rb.inputs}
        outputs = {v.name: v for v in rb.outputs}
        first_seen: dict[object, tuple[str, Rule]] = {}
        for i, rule in enumerate(rb.rules):
            path = rule.label or f"rules[{i}]"
            self.antecedent(rule.antecedent, path, inputs, outputs, rule.stage)
            self.consequents(rule, path, inputs, outputs)
            w = rule.weight
            if not (isinstance(w, int | float) and math.isfinite(w) and 0.0 <= w <= 1.0):
                self.add(path, f"weight {w!r} is outside [0, 1]")
            key = rule.antecedent
            if key in first_seen:
                other_path, other = first_seen[key]
                if other.consequents == rule.consequents:
                    self.warn(path, f"same rule as {other_path}")
                else:
                    theirs = dict(other.consequents)
                    for var, term in rule.consequents:
                        if var in theirs and theirs[var] != term:
                            self.warn(
                                path,
                                f"contradicts {other_path}: same condition, but '{var}' is "
                                f"'{theirs[var]}' there and '{term}' here",
                            )
            else:
                first_seen[key] = (path, rule)
        if rb.chained:
            self.stages(outputs)
        if reachability:
            self.reachability(inputs, outputs)

    def stages(self, outputs: dict[str, Variable]) -> None:
        """Chained rules (``Rule.stage``): what a tested output must be, and no output both
        tested and concluded by two rules of one stage (fuzzytune.engines.chain)."""
        concluded: dict[int, dict[str, str]] = {}
        for i, rule in enumerate(self.rb.rules):
            path = rule.label or f"rules[{i}]"
            if isinstance(rule.stage, bool) or not isinstance(rule.stage, int) or rule.stage < 0:
                self.add(path, f"stage {rule.stage!r} is not a whole number >= 0")
                return
            for out, _ in rule.consequents:
                concluded.setdefault(rule.stage, {}).setdefault(out, path)
        for i, rule in enumerate(self.rb.rules):
            path = rule.label or f"rules[{i}]"
            for name in dict.fromkeys(a.variable for a in _atoms(rule.antecedent)):
                if name not in outputs:
                    continue
                var = outputs[name]
                aggregation = self.rb.methods_for(name).aggregation
                if var.output_type == "sugeno" or aggregation not in ("max", "probor"):
                    self.add(
                        path,
                        f"tests output '{name}' (aggregation {aggregation!r}, "
                        f"{var.output_type} terms): a tested output needs membership-function "
                        "or singleton terms aggregated by max or probor (its degrees stay in "
                        "[0, 1])",
                    )
                    continue
                if not any(name in c for st, c in concluded.items() if st < rule.stage):
                    self.add(
                        path,
                        f"tests output '{name}', which no rule of an earlier stage than "
                        f"{rule.stage} concludes (its degree would always be 0)",
                    )
                    continue
                other = concluded.get(rule.stage, {}).get(name)
                if other is not None and other != path:
                    self.add(
                        path,
                        f"tests output '{name}', which {other} of the same stage "
                        f"{rule.stage} concludes: a rule sees only the rules of earlier stages; "
                        "move one of them to another stage",
                    )

    def antecedent(
        self,
        expr: Expr,
        path: str,
        inputs: dict[str, Variable],
        outputs: dict[str, Variable],
        stage: int = 0,
    ) -> None:
        if isinstance(expr, Is):
            if expr.variable in inputs:
                var = inputs[expr.variable]
                if expr.term not in var.term_names:
                    self.add(
                        path,
                        f"unknown term '{expr.term}' of input '{var.name}'"
                        f"{_mean(expr.term, var.term_names)}; known: "
                        f"{_known(var.term_names)}",
                    )
            elif expr.variable in outputs:
                var = outputs[expr.variable]
                if not stage:
                    self.add(
                        path,
                        f"'{expr.variable}' is an output: conditions may only test inputs "
                        "(or, in a rule of stage 1 or later, outputs: a chained system)",
                    )
                elif expr.term not in var.term_names:
                    self.add(
                        path,
                        f"unknown term '{expr.term}' of output '{var.name}'"
                        f"{_mean(expr.term, var.term_names)}; known: "
                        f"{_known(var.term_names)}",
                    )
            else:
                self.add(
                    path,
                    f"unknown input variable '{expr.variable}'"
                    f"{_mean(expr.variable, list(inputs))}; known: {', '.join(inputs) or '-'}",
                )
        elif isinstance(expr, Not):
            self.antecedent(expr.expr, path, inputs, outputs, stage)
        elif isinstance(expr, And | Or):
            if len(expr.items) < 2:
                word = "and" if isinstance(expr, And) else "or"
                self.add(path, f"'{word}' needs two or more items, got {len(expr.items)}")
            for item in expr.items:
                self.antecedent(item, path, inputs, outputs, stage)
        else:
            self.add(path, f"not a rule condition: {expr!r}")

    def consequents(
        self, rule: Rule, path: str, inputs: dict[str, Variable], outputs: dict[str, Variable]
    ) -> None:
        if not rule.consequents:
            self.add(path, "the rule concludes nothing (needs 'then output is term')")
        if rule.hedges and len(rule.hedges) != len(rule.consequents):
            self.add(path, f"{len(rule.hedges)} hedge lists for {len(rule.consequents)} "
                     "conclusions (one per conclusion)")  # fmt: skip
        for hedge in (h for hs in rule.hedges for h in hs):
            if hedge.startswith("power ") and hedge_problem(hedge) is not None:
                self.add(path, f"{hedge_problem(hedge)} (on a conclusion)")
            elif hedge not in CONCLUSION_HEDGES and not hedge.startswith("power "):
                self.add(path, f"unknown hedge '{hedge}' on a conclusion; known: "
                         f"{', '.join(CONCLUSION_HEDGES)}, power P")  # fmt: skip
        seen: set[str] = set()
        for var_name, term in rule.consequents:
            if var_name in seen:
                self.add(path, f"output '{var_name}' is concluded twice in one rule")
            seen.add(var_name)
            if var_name in outputs:
                var = outputs[var_name]
                if term not in var.term_names:
                    self.add(
                        path,
                        f"unknown term '{term}' of output '{var_name}'"
                        f"{_mean(term, var.term_names)}; known: {_known(var.term_names)}",
                    )
            elif var_name in inputs:
                self.add(path, f"'{var_name}' is an input: conclusions may only set outputs")
            else:
                self.add(
                    path,
                    f"unknown output variable '{var_name}'{_mean(var_name, list(outputs))}; "
                    f"known: {', '.join(outputs) or '-'}",
                )

    def reachability(self, inputs: dict[str, Variable], outputs: dict[str, Variable]) -> None:
        used_out: dict[str, set[str]] = {name: set() for name in outputs}
        used_in: dict[str, set[str]] = {name: set() for name in inputs}
        for rule in self.rb.rules:
            for out_name, term in rule.consequents:
                if out_name in used_out:
                    used_out[out_name].add(term)
            for atom in _atoms(rule.antecedent):
                if atom.variable in used_in:
                    used_in[atom.variable].add(atom.term)
        for name, var in outputs.items():
            path = f"outputs.{name}"
            if not used_out[name]:
                if var.default is None:
                    self.add(
                        path,
                        f"no rule concludes anything about output '{name}' (and it has no default)",
                    )
                else:  # MATLAB and jFuzzyLogic run such files: the output is its default
                    self.warn(
                        path,
                        f"no rule concludes anything about output '{name}' (it is always its "
                        f"default {_fmt(var.default)})",
                    )
                continue
            for t in var.term_names:
                if t not in used_out[name]:
                    self.warn(f"{path}.terms.{t}", f"no rule concludes '{name}' is '{t}'")
        for name, var in inputs.items():
            path = f"inputs.{name}"
            if not used_in[name]:
                self.warn(path, f"no rule tests input '{name}'")
                continue
            hedged = {u.base.name for u in var.terms if u.kind == "hedge" and u.base is not None}
            for t in var.term_names:
                if t not in used_in[name] and t not in hedged:
                    self.warn(f"{path}.terms.{t}", f"no rule tests '{name}' is '{t}'")

    # -- coverage ----------------------------------------------------------------------------
    def coverage(self, threshold: float, points: int) -> None:
        rb = self.rb
        k = len(rb.inputs)
        if k == 0:
            return
        n = int(math.floor(points ** (1.0 / k)))
        n = max(3, min(n, 201))
        if n**k > 4 * points:
            return  # too many inputs for a grid; the check is skipped rather than guessed
        axes = [np.linspace(v.range[0], v.range[1], n) for v in rb.inputs]
        memberships: dict[tuple[str, str], np.ndarray] = {}
        for d, v in enumerate(rb.inputs):
            shape = [1] * k
            shape[d] = n
            for t in v.terms:
                mu = evaluate_term(t, axes[d]).reshape(shape)
                memberships[(v.name, t.name)] = mu
        and_min = rb.methods.and_ == "min"
        or_max = rb.methods.or_ == "max"

        def value(expr: Expr) -> np.ndarray:
            if isinstance(expr, Is):
                return memberships[(expr.variable, expr.term)]
            if isinstance(expr, Not):
                return 1.0 - value(expr.expr)
            vals = [value(e) for e in expr.items]
            out = vals[0]
            for v in vals[1:]:
                if isinstance(expr, And):
                    out = np.minimum(out, v) if and_min else norm(rb.methods.and_)(out, v)
                else:
                    out = np.maximum(out, v) if or_max else norm(rb.methods.or_)(out, v)
            return out

        # strongest rule per output: with several outputs, a gap of one output (where it
        # falls back to its default) is reported for that output even if others' rules fire
        names = [v.name for v in rb.outputs]
        strength = {name: np.zeros([n] * k) for name in names}
        for rule in rb.rules:
            fired = value(rule.antecedent) * rule.weight
            for name in {out for out, _ in rule.consequents if out in strength}:
                strength[name] = np.maximum(strength[name], fired)
        for name in names:
            gap = strength[name] < threshold
            if gap.any():
                who = "no rule" if len(names) == 1 else f"no rule for output '{name}'"
                self._report_gaps(gap, axes, f"coverage gap: {who} fires above {threshold:g}")

    def _report_gaps(self, gap: np.ndarray, axes: list[np.ndarray], head: str) -> None:
        rb = self.rb
        boxes = _boxes(gap)
        boxes.sort(key=lambda b: -int(np.prod([h - lo + 1 for lo, h in zip(*b)])))
        total = gap.size
        for lo_i, hi_i in boxes[:_MAX_GAP_MESSAGES]:
            parts = [
                f"{v.name} in [{axes[d][lo_i[d]]:.3g}, {axes[d][hi_i[d]]:.3g}]"
                for d, v in enumerate(rb.inputs)
            ]
            size = int(np.prod([h - lo + 1 for lo, h in zip(lo_i, hi_i)]))
            self.warn(
                "rules",
                f"{head} for {' x '.join(parts)} ({100.0 * size / total:.1f}% of the input grid)",
            )
        if len(boxes) > _MAX_GAP_MESSAGES:
            rest = len(boxes) - _MAX_GAP_MESSAGES
            self.warn("rules", f"{head.split(':')[0]}: and {rest} smaller gap box(es)")


def _atoms(expr: Expr) -> list[Is]:
    if isinstance(expr, Is):
        return [expr]
    if isinstance(expr, Not):
        return _atoms(expr.expr)
    if isinstance(expr, And | Or):
        return [a for item in expr.items for a in _atoms(item)]
    return []


def _boxes(mask: np.ndarray) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Cover the True cells of an n-D boolean grid with boxes, greedily.

    From the first uncovered True cell (in C order), the box grows along each axis in turn
    while the added slab is all True and uncovered. Returns ``(low index, high index)``
    pairs, inclusive; together they cover every True cell exactly once.
    """
    free = mask.copy()
    out: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
    k = mask.ndim
    while free.any():
        start = tuple(int(i) for i in np.argwhere(free)[0])
        lo, hi = list(start), list(start)
        for d in range(k):
            while hi[d] + 1 < mask.shape[d]:
                sl = tuple(
                    slice(hi[d] + 1, hi[d] + 2) if e == d else slice(lo[e], hi[e] + 1)
                    for e in range(k)
                )
                if not free[sl].all():
                    break
                hi[d] += 1
        free[tuple(slice(lo[e], hi[e] + 1) for e in range(k))] = False
        out.append((tuple(lo), tuple(hi)))
    return out


def check(
    rb: RuleBase,
    *,
    coverage: bool = True,
    coverage_threshold: float = COVERAGE_THRESHOLD,
    coverage_points: int = COVERAGE_POINTS,
    rules_incomplete: bool = False,
) -> list[Issue]:
    """Check a rule base and return every issue found (errors and warnings); never raises.

    Parameters
    ----------
    rb : RuleBase
        The rule base; its ``source`` and ``locations`` give the file and lines of issues.
    coverage : bool
        Run the coverage-gap check (only when there are no errors).
    coverage_threshold : float
        A grid point is a gap when no rule fires above this strength (weights included).
    coverage_points : int
        About how many grid points to evaluate, spread evenly over the inputs.
    rules_incomplete : bool
        Some rules could not be read (the reader has reported them): skip the checks that
        would only echo that (unused terms, unreached outputs, coverage).

    Returns
    -------
    list of Issue
        In the order: methods, variables, rules, coverage.
    """
    c = _Checker(rb)
    try:
        c.methods()
        c.variables()
        c.rules(reachability=not rules_incomplete)
        # chained rules test outputs: the grid check over the inputs alone does not apply
        if coverage and c.n_errors == 0 and not rules_incomplete and not rb.chained:
            c.coverage(coverage_threshold, coverage_points)
    except Exception as err:  # noqa: BLE001 - check() promises never to raise
        c.add("", f"internal error while checking ({type(err).__name__}: {err})")
    return c.issues


def errors(issues: Sequence[Issue]) -> list[Issue]:
    """Return only the issues of severity ``"error"``."""
    return [i for i in issues if i.severity == "error"]
