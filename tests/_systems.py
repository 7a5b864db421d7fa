"""Rule bases built in code for the engine tests and benchmark (no rule file needed).

``paper_like()`` mirrors the paper's controller (Table I, Gaussian inputs with the "odd"
ZNCC distribution, five output trapezoids, sum + centroid); ``tri_system()`` has
piecewise-linear inputs (so scikit-fuzzy's interpolated fuzzification is exact on its grid);
``random_rulebase(rng)`` draws any kinds, operators and methods; ``dense_reference`` is an
independent brute-force evaluator on a fine grid.
"""

from __future__ import annotations

import itertools

import numpy as np

from fuzzytune.rulebase.mf_kinds import INPUT_KINDS, evaluate_term
from fuzzytune.rulebase.model import And, Is, Methods, Not, Or, Rule, RuleBase, Term, Variable

ZNCC_TERMS = ("very_low", "low", "average", "high", "very_high")
DEPTH_TERMS = ("very_near", "near", "average", "far", "very_far")
STEP_TERMS = ("VM", "V", "Z", "D", "DM")
# Table I: rows depth, columns ZNCC; minus = verge (V, VM), plus = diverge (D, DM).
TABLE_I = (
    ("DM", "DM", "D", "D", "Z"),
    ("DM", "D", "D", "D", "Z"),
    ("DM", "D", "D", "Z", "Z"),
    ("VM", "V", "V", "V", "Z"),
    ("VM", "VM", "V", "V", "Z"),
)


def gauss(name: str, mean: float, sigma: float) -> Term:
    return Term(name, "gauss", {"mean": mean, "sigma": sigma})


def trap(name: str, a: float, b: float, c: float, d: float) -> Term:
    return Term(name, "trap", {"a": a, "b": b, "c": c, "d": d})


def tri(name: str, a: float, b: float, c: float) -> Term:
    return Term(name, "tri", {"a": a, "b": b, "c": c})


def paper_like(**methods: object) -> RuleBase:
    """The paper's 25-rule vergence controller with reconstructed parameters."""
    zncc = Variable(
        "zncc",
        (0.0, 1.0),
        "1",
        tuple(
            gauss(n, m, s)
            for n, m, s in zip(
                ZNCC_TERMS, (0.0, 0.4, 0.5, 0.6, 1.0), (0.15, 0.05, 0.05, 0.05, 0.15)
            )
        ),
    )
    depth = Variable(
        "depth",
        (0.0, 4.0),
        "m",
        tuple(gauss(n, m, 0.425) for n, m in zip(DEPTH_TERMS, (0.0, 1.0, 2.0, 3.0, 4.0))),
    )
    step = Variable(
        "step",
        (-22.5, 22.5),
        "deg",
        (
            trap("VM", -30.0, -22.5, -18.0, -11.25),
            trap("V", -18.0, -11.25, -7.5, -2.0),
            trap("Z", -4.5, -1.0, 1.0, 4.5),
            trap("D", 2.0, 7.5, 11.25, 18.0),
            trap("DM", 11.25, 18.0, 22.5, 30.0),
        ),
        default=0.0,
    )
    rules = tuple(
        Rule(
            And((Is("zncc", ZNCC_TERMS[j]), Is("depth", DEPTH_TERMS[i]))),
            (("step", TABLE_I[i][j]),),
            label=f"rules.table[{i}][{j}]",
        )
        for i, j in itertools.product(range(5), range(5))
    )
    base = Methods(aggregation="sum", defuzzification="centroid")
    return RuleBase("paper-like", (zncc, depth), (step,), rules, base.replace(**methods))


def tri_system(**methods: object) -> RuleBase:
    """Two triangle/trapezoid inputs, three overlapping output terms, and/or/not, weights."""
    x = Variable(
        "x",
        (0.0, 10.0),
        terms=(tri("lo", 0.0, 0.0, 5.0), tri("mid", 2.0, 5.0, 8.0), trap("hi", 5.0, 8.0, 10, 10)),
    )
    y = Variable("y", (-1.0, 1.0), terms=(tri("neg", -1.0, -1.0, 0.2), tri("pos", -0.2, 1.0, 1.0)))
    z = Variable(
        "z",
        (0.0, 100.0),
        terms=(
            trap("small", -20.0, 0.0, 20.0, 55.0),
            tri("medium", 25.0, 50.0, 75.0),
            trap("large", 45.0, 80.0, 100.0, 120.0),
        ),
        default=50.0,
    )
    rules = (
        Rule(And((Is("x", "lo"), Is("y", "neg"))), (("z", "small"),), label="r0"),
        Rule(Or((Is("x", "mid"), Is("y", "pos"))), (("z", "medium"),), 0.8, label="r1"),
        Rule(Is("x", "hi"), (("z", "large"),), label="r2"),
        Rule(And((Not(Is("x", "hi")), Is("y", "pos"))), (("z", "medium"),), 0.6, label="r3"),
        Rule(
            Or((And((Is("x", "mid"), Is("y", "neg"))), Is("x", "lo"))),
            (("z", "small"),),
            0.5,
            label="r4",
        ),
    )
    return RuleBase("tri-system", (x, y), (z,), rules, Methods().replace(**methods))


def wide_tri_system(**methods: object) -> RuleBase:
    """Gaussian inputs (every rule always fires) and wide, mutually overlapping output
    triangles, so that even the min-aggregated set is never empty."""
    x = Variable("x", (0.0, 1.0), terms=(gauss("a", 0.2, 0.3), gauss("b", 0.8, 0.3)))
    y = Variable("y", (0.0, 1.0), terms=(gauss("a", 0.3, 0.35), gauss("b", 0.7, 0.25)))
    z = Variable(
        "z",
        (0.0, 10.0),
        terms=(tri("p", -2.0, 3.0, 9.0), tri("q", 1.0, 5.0, 12.0), tri("r", 0.0, 7.5, 11.0)),
    )
    rules = (
        Rule(And((Is("x", "a"), Is("y", "a"))), (("z", "p"),)),
        Rule(And((Is("x", "a"), Is("y", "b"))), (("z", "q"),)),
        Rule(And((Is("x", "b"), Is("y", "a"))), (("z", "r"),), 0.7),
        Rule(Or((Is("x", "b"), Not(Is("y", "b")))), (("z", "q"),)),
    )
    return RuleBase("wide-tri", (x, y), (z,), rules, Methods().replace(**methods))


def many_rules(n_rules: int, seed: int = 0) -> RuleBase:
    """A paper-like system with ``n_rules`` table rules (grid of k x k Gaussian terms)."""
    k = int(round(np.sqrt(n_rules)))
    rng = np.random.default_rng(seed)
    xs = Variable(
        "zncc", (0.0, 1.0), terms=tuple(gauss(f"t{i}", i / (k - 1), 0.6 / k) for i in range(k))
    )
    ds = Variable(
        "depth", (0.0, 4.0), terms=tuple(gauss(f"t{i}", 4 * i / (k - 1), 2.4 / k) for i in range(k))
    )
    step = paper_like().outputs[0]
    rules = tuple(
        Rule(
            And((Is("zncc", f"t{j}"), Is("depth", f"t{i}"))),
            (("step", str(rng.choice(STEP_TERMS))),),
        )
        for i, j in itertools.product(range(k), range(k))
    )
    return RuleBase(f"grid-{k * k}", (xs, ds), (step,), rules, paper_like().methods)


def gap_system(default: float | None) -> RuleBase:
    """One input with a coverage gap on (3, 7): there no rule fires."""
    x = Variable(
        "x",
        (0.0, 10.0),
        terms=(
            Term("low", "trap", {"a": 0, "b": 0, "c": 2, "d": 3}),
            Term("high", "trap", {"a": 7, "b": 8, "c": 10, "d": 10}),
        ),
    )
    y = Variable(
        "y", (0.0, 1.0), terms=(Term("t", "tri", {"a": 0, "b": 0.5, "c": 1}),), default=default
    )
    rules = (Rule(Is("x", "low"), (("y", "t"),)), Rule(Is("x", "high"), (("y", "t"),)))
    return RuleBase("gap", (x,), (y,), rules, Methods())


# ---- random rule bases for property tests ------------------------------------------------
#: the parametric kinds random rule bases draw from (fixed, so seeds keep their rule bases when
#: kinds are added: fuzzylite's concave/cosine/spike/semiellipse/binary/arc are not drawn)
_RANDOM_KINDS = ("dsigmoid", "gauss", "gauss2", "gbell", "pi", "psigmoid", "s", "sigmoid", "trap",
                 "tri", "z")  # fmt: skip


def _random_term(rng: np.random.Generator, name: str, lo: float, hi: float) -> Term:
    # the parametric membership kinds (pwl has points, the output-only kinds are not MFs)
    kind = str(rng.choice(sorted(k for k in INPUT_KINDS if k in _RANDOM_KINDS)))
    span = hi - lo
    pts = np.sort(rng.uniform(lo - 0.2 * span, hi + 0.2 * span, 4))
    w = float(rng.uniform(0.05, 0.5) * span)
    c = float(rng.uniform(lo, hi))
    if kind == "gauss":
        params = {"mean": c, "sigma": w}
    elif kind == "gauss2":
        params = {"mean1": pts[1], "sigma1": w, "mean2": pts[2], "sigma2": w * 0.7}
    elif kind == "trap":
        params = dict(zip("abcd", pts))
    elif kind == "tri":
        params = dict(zip("abc", pts[:3]))
    elif kind == "gbell":
        params = {"width": w, "slope": float(rng.uniform(0.5, 4)), "center": c}
    elif kind == "sigmoid":
        params = {"center": c, "slope": float(rng.choice([-1, 1]) * rng.uniform(1, 20)) / span}
    elif kind in ("dsigmoid", "psigmoid"):
        s = float(rng.uniform(2, 20)) / span
        params = {
            "center1": pts[1],
            "slope1": s,
            "center2": pts[2],
            "slope2": s if kind == "dsigmoid" else -s,
        }
    elif kind in ("s", "z"):
        params = {"a": pts[1], "b": pts[2]}
    else:  # pi
        params = dict(zip("abcd", pts))
    return Term(name, kind, {k: float(v) for k, v in params.items()})


def _random_expr(rng: np.random.Generator, inputs: tuple[Variable, ...], depth: int = 0):
    roll = rng.uniform()
    if depth >= 2 or roll < 0.4:
        var = inputs[int(rng.integers(len(inputs)))]
        atom = Is(var.name, var.terms[int(rng.integers(len(var.terms)))].name)
        return Not(atom) if rng.uniform() < 0.2 else atom
    items = tuple(_random_expr(rng, inputs, depth + 1) for _ in range(int(rng.integers(2, 4))))
    return And(items) if roll < 0.75 else Or(items)


def random_rulebase(rng: np.random.Generator, **methods: object) -> RuleBase:
    """A random valid rule base: 1-3 inputs, 1-2 outputs, any MF kinds, and/or/not, weights."""
    inputs = []
    for i in range(int(rng.integers(1, 4))):
        lo = float(rng.uniform(-5, 5))
        hi = lo + float(rng.uniform(0.5, 10))
        terms = tuple(_random_term(rng, f"t{j}", lo, hi) for j in range(int(rng.integers(2, 5))))
        inputs.append(Variable(f"in{i}", (lo, hi), terms=terms))
    outputs = []
    for o in range(int(rng.integers(1, 3))):
        lo = float(rng.uniform(-50, 0))
        hi = lo + float(rng.uniform(1, 60))
        terms = tuple(_random_term(rng, f"u{j}", lo, hi) for j in range(int(rng.integers(2, 5))))
        outputs.append(Variable(f"out{o}", (lo, hi), terms=terms, default=float(lo)))
    rules = []
    for _ in range(int(rng.integers(1, 9))):
        cons = tuple(
            (out.name, out.terms[int(rng.integers(len(out.terms)))].name)
            for out in outputs
            if rng.uniform() < 0.8
        ) or ((outputs[0].name, outputs[0].terms[0].name),)
        weight = 1.0 if rng.uniform() < 0.6 else float(rng.uniform(0.1, 1.0))
        rules.append(Rule(_random_expr(rng, tuple(inputs)), cons, weight))
    base = Methods(
        and_=str(rng.choice(["min", "prod"])),
        or_=str(rng.choice(["max", "probor"])),
        implication=str(rng.choice(["min", "prod"])),
        aggregation=str(rng.choice(["max", "sum", "min", "probor"])),
        defuzzification=str(rng.choice(["centroid", "bisector", "mom", "som", "lom"])),
        resolution=201,
    )
    return RuleBase("random", tuple(inputs), tuple(outputs), tuple(rules), base.replace(**methods))


# ---- independent brute-force reference ----------------------------------------------------
def _fire(expr, values: dict, methods: Methods) -> float:
    if isinstance(expr, Is):
        return values[(expr.variable, expr.term)]
    if isinstance(expr, Not):
        return 1.0 - _fire(expr.expr, values, methods)
    items = [_fire(e, values, methods) for e in expr.items]
    out = items[0]
    for v in items[1:]:
        if isinstance(expr, And):
            out = out * v if methods.and_ == "prod" else min(out, v)
        else:
            out = out + v - out * v if methods.or_ == "probor" else max(out, v)
    return out


# a term's memberships on a reference grid, by (kind, parameters, points, range, samples): the
# same term on the same grid is met by every rule concluding on it and at every point
_GRID_CACHE: dict[tuple, np.ndarray] = {}
_GRID_CACHE_SIZE = 24


def _on_grid(t: Term, lo: float, hi: float, n: int) -> np.ndarray:
    key = (t.kind, tuple(sorted(t.params.items())), tuple(map(tuple, t.points)), lo, hi, n)
    mu = _GRID_CACHE.get(key)
    if mu is None:
        mu = evaluate_term(t, np.linspace(lo, hi, n))
        mu.setflags(write=False)
        if len(_GRID_CACHE) >= _GRID_CACHE_SIZE:
            del _GRID_CACHE[next(iter(_GRID_CACHE))]
        _GRID_CACHE[key] = mu
    return mu


def dense_reference(rb: RuleBase, point: dict, step: float) -> dict:
    """Brute-force Mamdani on a uniform grid of spacing ``step`` (rule by rule, one point).

    Rectangle-free: the aggregate is treated as piecewise linear between samples, so the error
    is O(step^2) for centroid/bisector and O(step) for the maxima. Returns NaN when empty.
    (Each term's memberships on a grid are computed once and kept for the next points.)
    """
    m = rb.methods
    values = {}
    for var in rb.inputs:
        x = float(np.clip(point[var.name], *var.range))
        for t in var.terms:
            values[(var.name, t.name)] = float(evaluate_term(t, x))
    result = {}
    for out in rb.outputs:
        lo, hi = out.range
        n = int(round((hi - lo) / step)) + 1
        u = np.linspace(lo, hi, n)
        agg = None
        for rule in rb.rules:
            h = _fire(rule.antecedent, values, m) * rule.weight
            for name, term in rule.consequents:
                if name != out.name:
                    continue
                mu = _on_grid(out.term(term), lo, hi, n)
                implied = np.minimum(h, mu) if m.implication == "min" else h * mu
                if agg is None:
                    agg = implied
                elif m.aggregation == "max":
                    agg = np.maximum(agg, implied)
                elif m.aggregation == "min":
                    agg = np.minimum(agg, implied)
                elif m.aggregation == "sum":
                    agg = agg + implied
                else:
                    agg = agg + implied - agg * implied
        if agg is None:
            result[out.name] = float("nan")
            continue
        dx = np.diff(u)
        area = 0.5 * dx * (agg[:-1] + agg[1:])
        total = area.sum()
        d = m.defuzzification
        if d in ("centroid", "bisector") and not total > 0:
            result[out.name] = float("nan")
        elif d == "centroid":
            mom = dx * (u[:-1] * (2 * agg[:-1] + agg[1:]) + u[1:] * (agg[:-1] + 2 * agg[1:])) / 6
            result[out.name] = float(mom.sum() / total)
        elif d == "bisector":
            cum = np.concatenate([[0.0], np.cumsum(area)])
            left = np.interp(0.5 * total, cum, u)
            right = np.interp(0.5 * total, (total - cum)[::-1], u[::-1])
            result[out.name] = float(0.5 * (left + right))
        else:
            top = agg.max()
            if not top > 0:
                result[out.name] = float("nan")
                continue
            where = u[agg >= top * (1 - 1e-12)]
            result[out.name] = float(
                {"som": where.min(), "lom": where.max(), "mom": where.mean()}[d]
            )
    return result


def _peak_runs(agg: np.ndarray, region: np.ndarray) -> list[tuple[int, int]]:
    """Index runs of the local maxima (peaks and plateaus) of a sampled set inside region.

    Differences below 1e-12 of the top count as flat (round-off on a plateau).
    """
    d = np.diff(agg)
    sgn = np.where(np.abs(d) <= 1e-12 * agg.max(), 0, np.sign(d)).astype(int)
    n = len(agg)
    idx = np.arange(n - 1)
    last = np.maximum.accumulate(np.where(sgn != 0, idx, -1))  # last nonzero diff <= i
    prev = np.r_[0, np.where(last >= 0, sgn[np.maximum(last, 0)], 0)]  # before sample i
    first = np.minimum.accumulate(np.where(sgn != 0, idx, n - 1)[::-1])[::-1]
    nxt = np.r_[np.where(first < n - 1, sgn[np.minimum(first, n - 2)], 0), 0]  # after sample i
    peak = region & (prev >= 0) & (nxt <= 0)
    edges = np.flatnonzero(np.diff(np.r_[0, peak.astype(np.int8), 0]))
    return list(zip(edges[::2], edges[1::2] - 1))


def maxima_unambiguous(rb: RuleBase, x: np.ndarray, atol: float, rtol: float = 1e-3) -> np.ndarray:
    """Rows where no second local maximum comes within ``rtol`` of the top.

    A sampled oracle sees the maximum only to within (slope x sample step); where a second
    local maximum lies that close below the first (or ties it exactly but off the grid),
    which one a sampler finds is luck, so differential tests compare only the other rows. On
    a fine grid of the aggregate (8001 samples), the local maxima (peaks, plateaus) inside
    ``mu >= (1 - rtol) max`` are found; a row is ambiguous when two of them are more than
    ``atol`` apart. A nearly flat maximum (one slope that merely widens the set as ``rtol``
    grows) has one local maximum and is not ambiguous: a sampler finds its end either way.
    """
    from fuzzytune.engines.fast import FastEngine

    fine = rb.with_methods(resolution=8001)
    _, why = FastEngine(fine).evaluate(np.asarray(x, dtype=float), explain=True)
    keep = np.ones(len(x), dtype=bool)
    for out in rb.outputs:
        u = why.universe[out.name]
        for i, agg in enumerate(why.aggregate[out.name]):
            top = agg.max()
            if not top > 0:
                continue
            runs = _peak_runs(agg, agg >= (1 - rtol) * top)
            if len(runs) > 1 and u[runs[-1][0]] - u[runs[0][1]] > atol:
                keep[i] = False
    return keep
