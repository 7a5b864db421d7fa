"""The rule-base data model: frozen dataclasses, no file I/O, no scikit-fuzzy.

A :class:`RuleBase` is what a rule file declares: system settings (:class:`Methods`), input
and output :class:`Variable` objects with named :class:`Term` membership functions, and
:class:`Rule` objects whose antecedents are small expression trees (:class:`Is`, :class:`Not`,
:class:`And`, :class:`Or`). Formats (``fuzzytune.formats``) build it; engines
(``fuzzytune.engines``) evaluate it; :func:`fuzzytune.rulebase.validate.check` checks it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Union

__all__ = [
    "AND_METHODS",
    "OR_METHODS",
    "IMPLICATION_METHODS",
    "AGGREGATION_METHODS",
    "NORM_AGGREGATIONS",
    "ALL_AGGREGATION_METHODS",
    "DEFUZZIFICATION_METHODS",
    "MAMDANI_DEFUZZIFICATION",
    "FIRST_PLATEAU_MOM",
    "TSUKAMOTO_FL6_DEFUZZIFICATION",
    "OUT_OF_RANGE_POLICIES",
    "OUTPUT_METHOD_KEYS",
    "SUGENO_KINDS",
    "SUGENO_DEFUZZIFICATION",
    "Methods",
    "Term",
    "Variable",
    "Is",
    "Not",
    "And",
    "Or",
    "Expr",
    "Rule",
    "RuleBase",
]

#: and/or of antecedents: MATLAB's two, then fuzzylite's norms (formulas: fuzzytune.rulebase.norms)
AND_METHODS = ("min", "prod", "bounded_difference", "drastic_product", "einstein_product",
               "hamacher_product", "nilpotent_minimum")  # fmt: skip
OR_METHODS = ("max", "probor", "bounded_sum", "drastic_sum", "einstein_sum", "hamacher_sum",
              "nilpotent_maximum", "normalized_sum")  # fmt: skip
#: implication: MATLAB's min (clip) and prod (scale), then fuzzylite's other T-norms (the
#: implied set is ``T(h, mu(u))``; the engine samples those: docs/engine.md)
IMPLICATION_METHODS = ("min", "prod", "bounded_difference", "drastic_product",
                       "einstein_product", "hamacher_product", "nilpotent_minimum")  # fmt: skip
#: aggregations sweeps and the tuner's method search explore (MATLAB's, and min)
AGGREGATION_METHODS = ("max", "sum", "min", "probor")
#: fuzzylite's other S-norms as aggregations (folded over the implied sets from 0, as
#: fuzzylite does; sampled by the engine); valid in rule files, not explored by sweeps
NORM_AGGREGATIONS = ("bounded_sum", "drastic_sum", "einstein_sum", "hamacher_sum",
                     "nilpotent_maximum", "normalized_sum")  # fmt: skip
#: every aggregation a rule file may name
ALL_AGGREGATION_METHODS = AGGREGATION_METHODS + NORM_AGGREGATIONS
DEFUZZIFICATION_METHODS = (
    "centroid", "bisector", "mom", "som", "lom", "wtaver", "wtsum", "mom_first",
    "wtaver_fl6", "wtsum_fl6",
)  # fmt: skip
#: Tsukamoto with fuzzylite 5/6 (C++)'s formulas (membership-function outputs only;
#: :mod:`fuzzytune.rulebase.tsukamoto`); ``wtaver``/``wtsum`` over membership functions are
#: Tsukamoto with the exact inverses
TSUKAMOTO_FL6_DEFUZZIFICATION = ("wtaver_fl6", "wtsum_fl6")
#: fuzzylite 5/6 (C++)'s MeanOfMaximum: the middle of the FIRST maximal plateau of the
#: aggregated set (sampled; not explored by sweeps; ``docs/rulefile.md``)
FIRST_PLATEAU_MOM = "mom_first"
#: Defuzzification methods of an aggregated fuzzy set (Mamdani outputs; singleton outputs
#: take these too, except ``bisector``).
MAMDANI_DEFUZZIFICATION = ("centroid", "bisector", "mom", "som", "lom")
OUT_OF_RANGE_POLICIES = ("clip", "error")
#: Term kinds of a Takagi-Sugeno output (not membership functions: a rule's output value).
SUGENO_KINDS = ("constant", "linear", "formula")
#: Defuzzification methods of Takagi-Sugeno outputs (weighted average / weighted sum per rule).
SUGENO_DEFUZZIFICATION = ("wtaver", "wtsum")
#: :class:`Methods` fields an output :class:`Variable` may override.
OUTPUT_METHOD_KEYS = ("aggregation", "defuzzification", "resolution")


@dataclass(frozen=True)
class Methods:
    """System settings of a Mamdani rule base.

    Attributes
    ----------
    and_ : {"min", "prod"}
        T-norm for ``and``.
    or_ : {"max", "probor"}
        S-norm for ``or``.
    implication : {"min", "prod"}
        Clip (min) or scale (prod) each rule's consequent set by its firing strength.
    aggregation : {"max", "sum", "min", "probor"}
        How the implied sets of ALL rules are merged into one output set (MATLAB/fuzzylite
        semantics). ``sum`` is the plain (unbounded) sum of the implied sets.
    defuzzification : {"centroid", "bisector", "mom", "som", "lom", "wtaver", "wtsum", \
"mom_first"}
        How the aggregated set becomes a number (``mom_first``: the middle of the first
        maximal plateau, fuzzylite 5/6's MeanOfMaximum). ``wtaver`` / ``wtsum`` (weighted average /
        weighted sum of the rules' output values) are for Takagi-Sugeno and singleton outputs
        only (``docs/rulefile.md``).
    resolution : int
        Number of samples of each output universe for the discretised reference evaluation.
    out_of_range : {"clip", "error"}
        Policy for inputs outside their declared range.
    """

    and_: str = "min"
    or_: str = "max"
    implication: str = "min"
    aggregation: str = "max"
    defuzzification: str = "centroid"
    resolution: int = 1001
    out_of_range: str = "clip"

    def replace(self, **changes: object) -> Methods:
        """Return a copy with some settings changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Term:
    """A named linguistic term: a membership function of one kind with named parameters.

    Attributes
    ----------
    name : str
        Identifier used in rules.
    kind : str
        A key of :data:`fuzzytune.rulebase.mf_kinds.MF_KINDS` (``gauss``, ``trap``, ``pwl``,
        ``singleton``, ``constant``, ``linear`` ...).
    params : mapping of str to float
        The kind's named parameters (empty for ``pwl`` and ``linear``).
    points : tuple of (float, float)
        Kind ``pwl`` only: the ``(x, y)`` corners of the piecewise-linear function, ``x``
        non-decreasing (an equal ``x`` is a vertical step), ``0 <= y <= 1``.
    coefficients : tuple of float
        Kind ``linear`` only: one coefficient per input of the rule base, in the order of
        ``RuleBase.inputs``, then the constant (MATLAB's order): ``z = sum(c_i x_i) + c_0``.
    formula : str
        Kind ``function``: an arithmetic formula of ``x`` (fuzzylite's ``Function``;
        grammar and functions: :mod:`fuzzytune.rulebase.expression`), clipped to [0, 1].
        Kind ``formula``: a Takagi-Sugeno rule output ``z``, a formula of the inputs (and of
        outputs declared before its own) by name.
    hedges, base : tuple of str, Term
        Kind ``hedge`` only (input terms): the hedges, in the order they are written
        (``very extremely`` = ``("very", "extremely")``, applied right to left, as fuzzylite
        does), over ``base``, another term of the same variable
        (:data:`fuzzytune.rulebase.mf_kinds.HEDGES`).
    """

    name: str
    kind: str
    params: Mapping[str, float]
    points: tuple[tuple[float, float], ...] = ()
    coefficients: tuple[float, ...] = ()
    formula: str = ""
    hedges: tuple[str, ...] = ()
    base: Term | None = None

    def __hash__(self) -> int:
        return hash(
            (
                self.name,
                self.kind,
                tuple(sorted(self.params.items())),
                self.points,
                self.coefficients,
                self.formula,
                self.hedges,
                self.base,
            )
        )

    def replace(self, **changes: object) -> Term:
        """Return a copy with some fields changed (``points``, ``coefficients`` kept)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Variable:
    """An input or output variable.

    Attributes
    ----------
    name : str
        Identifier used in rules (``zncc``, ``depth``, ``step``).
    range : tuple of float
        ``(low, high)`` of the universe of discourse, in ``unit``.
    unit : str
        Unit of the values (``"1"`` for dimensionless, ``"m"``, ``"deg"``).
    terms : tuple of Term
        The variable's terms, in declaration order.
    description : str
        Free text.
    default : float or None
        Outputs only: the value returned when no rule fires. ``None`` means that case is an
        :class:`~fuzzytune.errors.EngineError`.
    aggregation, defuzzification : str or None
        Outputs only: this output's own method, overriding the rule base's :class:`Methods`
        (``None``: the rule base's). :meth:`RuleBase.methods_for` applies them.
    resolution : int or None
        Outputs only: this output's own number of samples (``None``: the rule base's).
    hold_previous : bool
        Outputs only: where no rule of this output fires, keep its previous value (the last
        finite one) instead of the default (fuzzylite's ``lock-previous``, FCL's ``NC``);
        rows of a batch are time steps (:mod:`fuzzytune.engines.stateful`).
    """

    name: str
    range: tuple[float, float]
    unit: str = ""
    terms: tuple[Term, ...] = ()
    description: str = ""
    default: float | None = None
    aggregation: str | None = None
    defuzzification: str | None = None
    resolution: int | None = None
    hold_previous: bool = False

    def __post_init__(self) -> None:
        # a hedge term follows its base: a copy of the variable with a changed base term (a
        # tuned rule base, an edited file) re-links the hedge to it, so they never disagree
        names = {t.name: t for t in self.terms if t.kind != "hedge"}
        if any(
            t.kind == "hedge" and t.base is not None and names.get(t.base.name, t.base) != t.base
            for t in self.terms
        ):
            linked = tuple(
                dataclasses.replace(t, base=names[t.base.name])
                if t.kind == "hedge" and t.base is not None and t.base.name in names
                else t
                for t in self.terms
            )
            object.__setattr__(self, "terms", linked)

    def term(self, name: str) -> Term:
        """Return the term called ``name`` (KeyError if absent)."""
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(name)

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)

    @property
    def output_type(self) -> str:
        """``"sugeno"`` (every term constant/linear/formula), ``"singleton"`` (every term a
        singleton) or ``"mamdani"`` (anything else; a mix is refused by validation)."""
        kinds = {t.kind for t in self.terms}
        if kinds and kinds <= set(SUGENO_KINDS):
            return "sugeno"
        if kinds == {"singleton"}:
            return "singleton"
        return "mamdani"


@dataclass(frozen=True)
class Is:
    """``variable is term`` (the atom of an antecedent)."""

    variable: str
    term: str


@dataclass(frozen=True)
class Not:
    """``not expr``: 1 - membership."""

    expr: Expr


@dataclass(frozen=True)
class And:
    """Conjunction of two or more expressions (the rule base's AND method)."""

    items: tuple[Expr, ...]


@dataclass(frozen=True)
class Or:
    """Disjunction of two or more expressions (the rule base's OR method)."""

    items: tuple[Expr, ...]


Expr = Union[Is, Not, And, Or]  # noqa: UP007 - a runtime alias used in isinstance checks


def atoms(expr: Expr) -> Iterator[Is]:
    """Yield every :class:`Is` atom of an expression, left to right."""
    if isinstance(expr, Is):
        yield expr
    elif isinstance(expr, Not):
        yield from atoms(expr.expr)
    else:
        for item in expr.items:
            yield from atoms(item)


@dataclass(frozen=True)
class Rule:
    """``if antecedent then out1 is t1 [and out2 is t2 ...] [with weight]``.

    Attributes
    ----------
    antecedent : Expr
        Expression tree over input terms.
    consequents : tuple of (str, str)
        ``(output variable, term)`` pairs.
    weight : float
        Multiplies the firing strength, in [0, 1].
    label : str
        Where the rule came from (``rules.table[2][3]`` or ``rules.list[4]``), for messages.
    stage : int
        Chained systems (``docs/rulefile.md``, "Chained rules"): a rule of stage ``s > 0`` may
        test an output; ``out is t`` is then the aggregated firing of the rules of stages
        ``< s`` concluding ``out is t`` (:mod:`fuzzytune.engines.chain`). 0 for every rule of
        an ordinary rule base.
    hedges : tuple of tuple of str
        fuzzylite's hedges on the conclusions (``then out is very high``): one tuple per
        consequent (empty: none), or ``()`` when no conclusion has any. As fuzzylite 5/6 and
        pyfuzzylite 8 (``Consequent.modify``) apply them: the rule's degree ``w`` goes through
        the conclusions in order, each one's hedges (right to left) changing it, and each
        conclusion takes the degree reached so far (``then a is very x and b is y``: both
        ``a`` and ``b`` take ``w^2``). Only where ``w > 0`` (an unfired rule stays 0).
    """

    antecedent: Expr
    consequents: tuple[tuple[str, str], ...]
    weight: float = 1.0
    label: str = field(default="", compare=False)
    stage: int = 0
    hedges: tuple[tuple[str, ...], ...] = ()


@dataclass(frozen=True)
class RuleBase:
    """A complete rule base (Mamdani, singleton or Takagi-Sugeno outputs).

    ``source`` (the file it was read from) and ``locations`` (TOML key path -> 1-based line)
    are kept for messages only and do not take part in equality.
    """

    name: str
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    rules: tuple[Rule, ...]
    methods: Methods = Methods()
    description: str = ""
    source: str = field(default="", compare=False)
    locations: Mapping[str, int] = field(default_factory=dict, compare=False)

    def __hash__(self) -> int:
        return hash((self.name, self.inputs, self.outputs, self.rules, self.methods))

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.outputs)

    def variable(self, name: str) -> Variable:
        """Return the input or output variable called ``name`` (KeyError if absent)."""
        for v in self.inputs + self.outputs:
            if v.name == name:
                return v
        raise KeyError(name)

    def methods_for(self, output_name: str) -> Methods:
        """The :class:`Methods` of one output: ``methods`` with that output's overrides.

        Raises ``KeyError`` when there is no output called ``output_name``.
        """
        for v in self.outputs:
            if v.name == output_name:
                changes = {
                    k: getattr(v, k) for k in OUTPUT_METHOD_KEYS if getattr(v, k) is not None
                }
                return self.methods.replace(**changes) if changes else self.methods
        raise KeyError(output_name)

    def with_methods(self, **changes: object) -> RuleBase:
        """Return a copy whose :class:`Methods` has some settings changed."""
        return dataclasses.replace(self, methods=self.methods.replace(**changes))

    def replace(self, **changes: object) -> RuleBase:
        """Return a copy with some fields changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    @property
    def chained(self) -> bool:
        """Whether some rule has a stage above 0 (its conditions may test outputs)."""
        return any(r.stage for r in self.rules)

    def line_of(self, path: str) -> int | None:
        """Best-known line for a key path: the path itself or its nearest known parent."""
        while path:
            if path in self.locations:
                return self.locations[path]
            path = path.rpartition(".")[0]
        return None
