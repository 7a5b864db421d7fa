"""pyfuzzylite 8.0.6 as an independent oracle (tests and benchmarks only: it is GPL).

``fuzzylite_engine(rb, resolution)`` builds a ``fuzzylite.Engine`` in code from a RuleBase
(every fuzzytune kind but singleton: pwl as Discrete, constant/linear with WeightedAverage/
WeightedSum, per-output methods);
``fuzzylite_evaluate(engine, X)`` runs it vectorized. fuzzylite folds the aggregation from 0
(``Aggregated.membership``), so its ``Minimum`` aggregation is identically 0; for ``min`` we
keep fuzzylite's rule activation, implication and defuzzifiers and only replace the fold by a
minimum over the activated terms (``_MinAggregate``).
"""

from __future__ import annotations

import fuzzylite as fl
import numpy as np

from fuzzytune.rulebase.model import And, Is, Not, Or, RuleBase, Term

_TNORM = {
    "min": fl.Minimum,
    "prod": fl.AlgebraicProduct,
    "bounded_difference": fl.BoundedDifference,
    "drastic_product": fl.DrasticProduct,
    "einstein_product": fl.EinsteinProduct,
    "hamacher_product": fl.HamacherProduct,
    "nilpotent_minimum": fl.NilpotentMinimum,
}
_SNORM = {
    "max": fl.Maximum,
    "probor": fl.AlgebraicSum,
    "bounded_sum": fl.BoundedSum,
    "drastic_sum": fl.DrasticSum,
    "einstein_sum": fl.EinsteinSum,
    "hamacher_sum": fl.HamacherSum,
    "nilpotent_maximum": fl.NilpotentMaximum,
    "normalized_sum": fl.NormalizedSum,
}
_AGG = {"max": fl.Maximum, "sum": fl.UnboundedSum, "probor": fl.AlgebraicSum, "min": fl.Maximum}
_DEFUZZ = {
    "centroid": fl.Centroid,
    "bisector": fl.Bisector,
    "mom": fl.MeanOfMaximum,
    "som": fl.SmallestOfMaximum,
    "lom": fl.LargestOfMaximum,
}


def _term(t: Term) -> fl.Term:
    p = t.params
    if t.kind == "pwl":
        return fl.Discrete(t.name, np.array(t.points, dtype=float))
    if t.kind == "constant":
        return fl.Constant(t.name, p["value"])
    if t.kind == "linear":
        return fl.Linear(t.name, list(t.coefficients))  # engine set by fuzzylite_engine
    if t.kind == "binary":  # fuzzylite's direction: +-inf (compared with the start)
        return fl.Binary(t.name, p["start"], np.inf if p["direction"] > 0 else -np.inf)
    if t.kind in _FL_CLASSES:
        cls, names = _FL_CLASSES[t.kind]
        return cls(t.name, *(p[n] for n in names))
    if t.kind == "gauss":
        return fl.Gaussian(t.name, p["mean"], p["sigma"])
    if t.kind == "tri":
        return fl.Triangle(t.name, p["a"], p["b"], p["c"])
    if t.kind == "trap":
        return fl.Trapezoid(t.name, p["a"], p["b"], p["c"], p["d"])
    raise ValueError(f"no fuzzylite term for kind {t.kind!r} in this oracle")


_FL_CLASSES = {
    "gauss2": (fl.GaussianProduct, ("mean1", "sigma1", "mean2", "sigma2")),
    "gbell": (fl.Bell, ("center", "width", "slope")),
    "sigmoid": (fl.Sigmoid, ("center", "slope")),
    "dsigmoid": (fl.SigmoidDifference, ("center1", "slope1", "slope2", "center2")),
    "psigmoid": (fl.SigmoidProduct, ("center1", "slope1", "slope2", "center2")),
    "s": (fl.SShape, ("a", "b")),
    "z": (fl.ZShape, ("a", "b")),
    "pi": (fl.PiShape, ("a", "b", "c", "d")),
    "concave": (fl.Concave, ("inflection", "end")),
    "cosine": (fl.Cosine, ("center", "width")),
    "spike": (fl.Spike, ("center", "width")),
    "semiellipse": (fl.SemiEllipse, ("start", "end")),
    "arc": (fl.Arc, ("start", "end")),
}
_WEIGHTED = {"wtaver": fl.WeightedAverage, "wtsum": fl.WeightedSum}


def _defuzzifier(method: str, resolution: int) -> fl.Defuzzifier:
    if method in _WEIGHTED:
        return _WEIGHTED[method]("TakagiSugeno")
    return _DEFUZZ[method](resolution)


def _text(expr) -> str:
    if isinstance(expr, Is):
        return f"{expr.variable} is {expr.term}"
    if isinstance(expr, Not) and isinstance(expr.expr, Is):
        return f"{expr.expr.variable} is not {expr.expr.term}"
    if isinstance(expr, And | Or):
        op = " and " if isinstance(expr, And) else " or "
        return "(" + op.join(_text(item) for item in expr.items) + ")"
    raise ValueError(f"fuzzylite cannot express {expr!r}")


def fuzzylite_engine(rb: RuleBase, resolution: int) -> fl.Engine:
    """A fuzzylite Engine equivalent to ``rb`` with defuzzifier ``resolution``."""
    m = rb.methods
    engine = fl.Engine(
        name="oracle",
        input_variables=[
            fl.InputVariable(
                name=v.name,
                minimum=v.range[0],
                maximum=v.range[1],
                lock_range=True,
                terms=[_term(t) for t in v.terms],
            )
            for v in rb.inputs
        ],
        output_variables=[
            fl.OutputVariable(
                name=v.name,
                minimum=v.range[0],
                maximum=v.range[1],
                lock_range=False,
                lock_previous=False,
                default_value=fl.nan,
                aggregation=(
                    None
                    if rb.methods_for(v.name).defuzzification in _WEIGHTED
                    else _AGG[rb.methods_for(v.name).aggregation]()
                ),
                defuzzifier=_defuzzifier(rb.methods_for(v.name).defuzzification, resolution),
                terms=[_term(t) for t in v.terms],
            )
            for v in rb.outputs
        ],
        rule_blocks=[
            fl.RuleBlock(
                name="rules",
                conjunction=_TNORM[m.and_](),
                disjunction=_SNORM[m.or_](),
                implication=_TNORM[m.implication](),
                activation=fl.General(),
            )
        ],
    )
    for var in engine.output_variables:
        for term in var.terms:
            if isinstance(term, fl.Linear):
                term.engine = engine
    for rule in rb.rules:
        cons = " and ".join(f"{o} is {t}" for o, t in rule.consequents)
        text = f"if {_text(rule.antecedent)} then {cons}"
        if rule.weight != 1.0:
            text += f" with {rule.weight!r}"
        engine.rule_blocks[0].rules.append(fl.Rule.create(text, engine))
    return engine


class _MinAggregate(fl.Term):
    """The minimum over fuzzylite's activated terms (fuzzylite's own fold starts from 0)."""

    def __init__(self, terms: list) -> None:
        super().__init__("min-aggregate")
        self.terms = terms

    def membership(self, x):
        y = self.terms[0].membership(x)
        for term in self.terms[1:]:
            y = np.fmin(y, term.membership(x))
        return y


def fuzzylite_split_maxima(rb: RuleBase, engine: fl.Engine, rtol: float = 1e-9) -> np.ndarray:
    """After ``fuzzylite_evaluate``: rows where fuzzylite's exact ``y == y.max()`` test splits
    the maximal set because of round-off (samples within ``rtol`` of the max but not equal)."""
    split = None
    for var in rb.outputs:
        fv = engine.output_variable(var.name)
        if not hasattr(fv.defuzzifier, "resolution"):
            continue  # weighted (Takagi-Sugeno): no sampled maxima
        term = _MinAggregate(list(fv.fuzzy.terms)) if rb.methods.aggregation == "min" else fv.fuzzy
        resolution = fv.defuzzifier.resolution
        x = np.atleast_2d(fl.Op.midpoints(fv.minimum, fv.maximum, resolution))
        y = np.atleast_2d(term.membership(x))
        top = y.max(axis=1, keepdims=True)
        rows = ((y >= top * (1 - rtol)) & (y != top)).any(axis=1)
        split = rows if split is None else split | rows
    return split if split is not None else np.zeros(0, dtype=bool)


def fuzzylite_evaluate(rb: RuleBase, engine: fl.Engine, x: np.ndarray) -> np.ndarray:
    """Run the fuzzylite engine on ``x (n, k)`` (vectorized) -> ``(n, m)``; NaN when empty."""
    for i, var in enumerate(rb.inputs):
        engine.input_variable(var.name).value = np.asarray(x[:, i], dtype=float)
    engine.process()
    out = np.empty((x.shape[0], len(rb.outputs)))
    for o, var in enumerate(rb.outputs):
        fv = engine.output_variable(var.name)
        if rb.methods.aggregation == "min":
            term = _MinAggregate(list(fv.fuzzy.terms))
            value = fv.defuzzifier.defuzzify(term, fv.minimum, fv.maximum)
        else:
            value = fv.value
        out[:, o] = np.broadcast_to(np.asarray(value, dtype=float), (x.shape[0],))
    return out
