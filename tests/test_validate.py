"""spec.validate.check: one test per message on in-memory rule bases, and the iff property."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzytune.rulebase.model import And, Is, Methods, Not, Or, Rule, RuleBase, Term, Variable
from fuzzytune.rulebase.validate import check, errors, line_for


def tri(name, a, b, c):
    return Term(name, "tri", {"a": a, "b": b, "c": c})


def base(**changes) -> RuleBase:
    """A small valid rule base: x in [0, 1] (lo, hi), out in [-1, 1] (neg, pos)."""
    x = Variable("x", (0.0, 1.0), "1", (tri("lo", 0.0, 0.0, 1.0), tri("hi", 0.0, 1.0, 1.0)))
    out = Variable(
        "out", (-1.0, 1.0), "deg", (tri("neg", -1.0, -1.0, 0.0), tri("pos", 0.0, 1.0, 1.0)), "", 0.0
    )
    rules = (
        Rule(Is("x", "lo"), (("out", "neg"),), label="rules.list[0]"),
        Rule(Is("x", "hi"), (("out", "pos"),), label="rules.list[1]"),
    )
    rb = RuleBase("t", (x,), (out,), rules)
    return rb.replace(**changes)


def with_x(rb: RuleBase, **changes) -> RuleBase:
    return rb.replace(inputs=(dataclasses.replace(rb.inputs[0], **changes),))


def messages(rb, severity="error"):
    return [f"{i.path}: {i.message}" for i in check(rb) if i.severity == severity]


def test_valid_base_is_clean():
    """The base rule base has no issue at all."""
    assert check(base()) == []


@pytest.mark.parametrize(
    ("method", "value", "needle"),
    [
        ("and_", "minimum", "methods.and: unknown and method 'minimum'"),
        ("or_", "sum", "methods.or: unknown or method 'sum'; known: bounded_sum, drastic_sum"),
        ("implication", "clip", "methods.implication: unknown implication method 'clip'"),
        ("aggregation", "summ", "unknown aggregation method 'summ' (did you mean 'sum'?)"),
        ("defuzzification", "centriod", "(did you mean 'centroid'?); known: bisector, centroid"),
        ("out_of_range", "wrap", "methods.out_of_range: unknown out-of-range policy 'wrap'"),
        ("resolution", 2, "methods.resolution: resolution must be an integer >= 3"),
        ("resolution", 10.5, "methods.resolution: resolution must be an integer >= 3"),
        ("resolution", 10**9, "methods.resolution: resolution must be at most 1000001"),
        ("aggregation", "SUM", "unknown aggregation method 'SUM' (did you mean 'sum'?)"),
    ],
)
def test_method_errors(method, value, needle):
    """Unknown method names list the known ones; a tiny resolution is an error."""
    rb = base(methods=Methods().replace(**{method: value}))
    assert any(needle in m for m in messages(rb)), messages(rb)


def test_coarse_resolution_is_a_warning():
    """A resolution below 101 is legal but warned about."""
    rb = base(methods=Methods(resolution=51))
    assert messages(rb) == []
    assert any("resolution 51 is coarse" in m for m in messages(rb, "warning"))


@pytest.mark.parametrize(
    ("rng", "needle"),
    [
        ((1.0, 1.0), "inputs.x.range: empty range [1, 1]: needs low < high"),
        ((1.0, 0.0), "inputs.x.range: inverted range [1, 0]: needs low < high"),
        ((0.0, float("inf")), "inputs.x.range: range must be two finite numbers"),
        ((-1e308, 1e308), "inputs.x.range: range [-1e+308, 1e+308] is too wide"),
    ],
)
def test_range_errors(rng, needle):
    """Empty, inverted and infinite ranges are errors."""
    assert any(m.startswith(needle) for m in messages(with_x(base(), range=rng)))


def test_term_errors_each_reported():
    """Bad kind, bad params, unknown/missing params and bad names are all reported at once."""
    terms = (
        Term("lo", "gaus", {"mean": 0.0, "sigma": 0.2}),
        Term("hi", "gauss", {"mean": 1.0, "sigma": -0.1}),
        Term("mid", "trap", {"a": 0.5, "b": 0.4, "c": 0.6, "d": 0.7}),
        Term("odd", "gauss", {"mean": 0.5, "sigmaa": 0.1}),
        Term("and", "tri", {"a": 0.0, "b": 0.5, "c": float("nan")}),
        Term("lo", "tri", {"a": 0.0, "b": 0.1, "c": 0.2}),
    )
    got = messages(with_x(base(), terms=terms))
    expected = [
        "inputs.x.terms.lo.kind: unknown membership-function kind 'gaus' (did you mean "
        "'gauss'?); known: arc, binary, concave, constant, cosine, dsigmoid, formula, function, "
        "gauss, gauss2, gbell, hedge, linear, pi, psigmoid, pwl, s, semiellipse, sigmoid, "
        "singleton, spike, trap, tri, z",
        "inputs.x.terms.hi: gauss needs sigma > 0, got -0.1",
        "inputs.x.terms.mid: trap needs a <= b <= c <= d, got a=0.5, b=0.4, c=0.6, d=0.7",
        "inputs.x.terms.odd.sigmaa: unknown parameter 'sigmaa' for gauss (did you mean "
        "'sigma'?); gauss takes mean, sigma",
        "inputs.x.terms.odd: gauss needs sigma (parameters: mean, sigma)",
        "inputs.x.terms.and: term name 'and' is a rule keyword (and, if, is, not, or, then, with)",
        "inputs.x.terms.and.c: parameter 'c' must be a finite number, got nan",
        "inputs.x.terms.lo: duplicate term name 'lo'",
    ]
    for e in expected:
        assert e in got, (e, got)


def test_no_terms_and_bad_variable_name():
    """A variable without terms, and a name that is not an identifier, are errors."""
    rb = with_x(base(), terms=(), name="x y")
    got = messages(rb)
    assert "inputs.x y.terms: no terms: a variable needs at least one named term" in got
    assert any("variable name 'x y' is not usable in rules" in m for m in got)


def test_same_name_input_and_output():
    """One name for an input and an output is an error."""
    rb = base()
    out = dataclasses.replace(rb.outputs[0], name="x")
    rules = tuple(
        dataclasses.replace(r, consequents=(("x", r.consequents[0][1]),)) for r in rb.rules
    )
    got = messages(rb.replace(outputs=(out,), rules=rules))
    assert "outputs.x: variable name 'x' already used by inputs.x" in got


def test_terms_outside_the_range():
    """A term invisible in the range (it never fires: MATLAB, fuzzylite and jFuzzyLogic run
    such files) and one peaking outside it are warnings."""
    terms = (tri("lo", 0.0, 0.0, 1.0), tri("hi", 0.0, 1.0, 1.0), tri("far", 2.0, 3.0, 4.0))
    rb = with_x(base(), terms=terms)
    assert not any("terms.far" in m for m in messages(rb))
    assert any(
        m.startswith("inputs.x.terms.far: tri term is (almost) zero over the whole range [0, 1]")
        and m.endswith("so it never fires there")
        for m in messages(rb, "warning")
    )
    far = Term("far", "pwl", {}, points=((2.0, 0.0), (3.0, 1.0)))
    rb = with_x(base(), terms=(*terms[:2], far))
    assert not any("terms.far" in m for m in messages(rb))
    assert any(
        m.startswith("inputs.x.terms.far: pwl term is (almost) zero over the whole range [0, 1]")
        for m in messages(rb, "warning")
    )
    terms = (tri("lo", 0.0, 0.0, 1.0), tri("hi", 0.0, 1.0, 1.0), tri("edge", 0.8, 1.6, 2.4))
    rb = with_x(base(), terms=terms)
    assert messages(rb) == []
    assert any(
        "inputs.x.terms.edge: tri term peaks outside the range [0, 1]: its membership inside "
        "never exceeds 0.25" in m
        for m in messages(rb, "warning")
    )


def test_shoulders_at_the_edges_are_fine():
    """Shoulder terms with corners beyond the range are neither errors nor warnings."""
    terms = (
        Term("lo", "trap", {"a": -5.0, "b": -1.0, "c": 0.2, "d": 0.6}),
        Term("hi", "trap", {"a": 0.4, "b": 0.8, "c": 2.0, "d": 5.0}),
    )
    assert check(with_x(base(), terms=terms)) == []


def test_term_order_warning():
    """Terms not monotone by peak get a warning; descending order is fine."""
    three = (tri("lo", 0, 0, 0.5), tri("hi", 0.5, 1, 1), tri("mid", 0, 0.5, 1))
    rules = (*base().rules, Rule(Is("x", "mid"), (("out", "pos"),)))
    rb = with_x(base(rules=rules), terms=three)
    assert any(
        m.startswith("inputs.x.terms: terms are not in order of their peaks (lo 0, hi 1, mid 0.5)")
        for m in messages(rb, "warning")
    )
    rb = with_x(base(), terms=tuple(reversed(base().inputs[0].terms)))
    assert messages(rb, "warning") == []


def test_default_outside_the_output_range():
    """An output default outside the output range is an error."""
    rb = base()
    out = dataclasses.replace(rb.outputs[0], default=3.0)
    assert "outputs.out.default: default 3 is outside the output range [-1, 1]" in messages(
        rb.replace(outputs=(out,))
    )


@pytest.mark.parametrize(
    ("rule", "needle"),
    [
        (
            Rule(Is("xx", "lo"), (("out", "neg"),)),
            "unknown input variable 'xx' (did you mean 'x'?); known: x",
        ),
        (Rule(Is("x", "low"), (("out", "neg"),)), "unknown term 'low' of input 'x' (did you mean"),
        (Rule(Is("x", "lo"), (("outt", "neg"),)), "unknown output variable 'outt' (did you mean"),
        (Rule(Is("x", "lo"), (("out", "ng"),)), "unknown term 'ng' of output 'out'"),
        (Rule(Is("out", "neg"), (("out", "neg"),)), "'out' is an output: conditions may only"),
        (Rule(Is("x", "lo"), (("x", "lo"),)), "'x' is an input: conclusions may only set outputs"),
        (Rule(Is("x", "lo"), (("out", "neg"),), 1.5), "weight 1.5 is outside [0, 1]"),
        (Rule(Is("x", "lo"), (("out", "neg"),), -0.1), "weight -0.1 is outside [0, 1]"),
        (Rule(And((Is("x", "lo"),)), (("out", "neg"),)), "'and' needs two or more items, got 1"),
        (Rule(Or(()), (("out", "neg"),)), "'or' needs two or more items, got 0"),
        (Rule(Is("x", "lo"), ()), "the rule concludes nothing"),
        (
            Rule(Is("x", "lo"), (("out", "neg"), ("out", "pos"))),
            "output 'out' is concluded twice in one rule",
        ),
    ],
)
def test_rule_errors(rule, needle):
    """Each kind of bad rule is one error at the rule's path."""
    rb = base(rules=(*base().rules, dataclasses.replace(rule, label="rules.list[2]")))
    got = messages(rb)
    assert any(m.startswith("rules.list[2]: ") and needle in m for m in got), got


def test_nested_atoms_are_checked():
    """Unknown names deep inside not/and/or are found."""
    expr = Or((Not(And((Is("x", "lo"), Is("x", "nope")))), Is("x", "hi")))
    rb = base(rules=(*base().rules, Rule(expr, (("out", "pos"),), label="r")))
    assert any("unknown term 'nope'" in m for m in messages(rb))


def test_no_rules_and_unreached_output():
    """No rules at all is an error; an output no rule concludes is an error without a default
    (every evaluation would fail) and a warning with one (it is always its default)."""
    assert "rules: no rules" in messages(base(rules=()))
    rb = base()
    extra = Variable("gain", (0.0, 1.0), "", (tri("g", 0, 0.5, 1),))
    got = messages(rb.replace(outputs=(*rb.outputs, extra)))
    assert (
        "outputs.gain: no rule concludes anything about output 'gain' (and it has no default)"
        in got
    )
    extra = dataclasses.replace(extra, default=0.25)
    with_default = rb.replace(outputs=(*rb.outputs, extra))
    assert not any("outputs.gain" in m for m in messages(with_default))
    assert (
        "outputs.gain: no rule concludes anything about output 'gain' (it is always its "
        "default 0.25)" in messages(with_default, "warning")
    )


def test_unused_terms_and_inputs_are_warnings():
    """Unused output terms, inputs and input terms are warnings."""
    rb = base()
    y = Variable("y", (0.0, 1.0), "", (tri("a", 0, 0, 1), tri("b", 0, 1, 1)))
    rules = (Rule(Is("x", "lo"), (("out", "neg"),)), Rule(Is("x", "hi"), (("out", "neg"),)))
    got = messages(rb.replace(inputs=(*rb.inputs, y), rules=rules), "warning")
    assert "outputs.out.terms.pos: no rule concludes 'out' is 'pos'" in got
    assert "inputs.y: no rule tests input 'y'" in got


def test_duplicate_and_contradicting_rules():
    """The same condition twice is a warning: a duplicate or a contradiction."""
    r = base().rules
    rb = base(
        rules=(
            *r,
            Rule(Is("x", "lo"), (("out", "neg"),), label="rules.list[2]"),
            Rule(Is("x", "lo"), (("out", "pos"),), label="rules.list[3]"),
        )
    )
    got = messages(rb, "warning")
    assert "rules.list[2]: same rule as rules.list[0]" in got
    assert (
        "rules.list[3]: contradicts rules.list[0]: same condition, but 'out' is 'neg' there "
        "and 'pos' here" in got
    )


def test_coverage_gap_says_where():
    """A hole in the input space is reported as a box with its bounds."""
    x = Variable("x", (0.0, 1.0), "", (tri("lo", 0.0, 0.0, 0.5), tri("hi", 0.5, 1.0, 1.0)))
    y = Variable("y", (0.0, 4.0), "m", (tri("near", 0.0, 0.0, 2.0), tri("far", 2.0, 4.0, 4.0)))
    out = base().outputs[0]
    rules = (
        Rule(And((Is("x", "lo"), Is("y", "near"))), (("out", "neg"),)),
        Rule(And((Is("x", "hi"), Is("y", "near"))), (("out", "pos"),)),
        Rule(And((Is("x", "lo"), Is("y", "far"))), (("out", "pos"),)),
    )
    rb = RuleBase("gap", (x, y), (out,), rules)
    issues = check(rb)
    assert errors(issues) == []
    gaps = [i.message for i in issues if "coverage gap" in i.message]
    # By hand: no rule reaches 0.05 where x > 0.475 and y > 1.9 (the missing hi/far rule),
    # nor on the seams y in (1.9, 2.1) and x in (0.475, 0.525) where the triangles only
    # touch. The largest box comes first: the corner, above the seam row.
    assert gaps[0] == (
        "coverage gap: no rule fires above 0.05 for x in [0.479, 1] x y in [2.11, 4] "
        "(24.9% of the input grid)"
    )
    assert "for x in [0, 1] x y in [1.91, 2.09]" in gaps[1]
    assert "for x in [0.479, 0.521] x y in [0, 1.89]" in gaps[2]
    assert len(gaps) == 3


def test_coverage_gap_of_one_output_among_several():
    """With two outputs, a region where only the other output's rules fire is a gap of this one.

    By hand: 'speed' is concluded only by 'x is hi' = tri(0, 1, 1), below 0.05 for x < 0.05;
    the grid (20,000 points on one input: n = 201, step 0.005) has 10 such points, x in
    [0, 0.045], i.e. 5.0% of it. 'out' is covered everywhere (lo + hi = 1).
    """
    speed = Variable("speed", (0.0, 1.0), "", (tri("slow", 0.0, 0.0, 1.0),), "", 0.0)
    rb = base()
    rules = rb.rules[:1] + (
        Rule(Is("x", "hi"), (("out", "pos"), ("speed", "slow")), label="rules.list[1]"),
    )
    rb = rb.replace(outputs=rb.outputs + (speed,), rules=rules)
    issues = check(rb)
    assert errors(issues) == []
    gaps = [i.message for i in issues if "coverage gap" in i.message]
    assert gaps == [
        "coverage gap: no rule for output 'speed' fires above 0.05 for x in [0, 0.045] "
        "(5.0% of the input grid)"
    ]


def test_coverage_of_the_tiny_base_is_complete():
    """Complementary triangles cover the line: no gap."""
    assert not [i for i in check(base()) if "coverage" in i.message]


def test_coverage_skipped_when_there_are_errors():
    """Coverage is not computed over a broken rule base."""
    rb = base(methods=Methods(aggregation="bogus"))
    assert not [i for i in check(rb) if "coverage" in i.message]


def test_check_never_raises_on_garbage():
    """A malformed tree is reported, not raised."""
    rb = base(rules=(Rule("not a tree", (("out", "neg"),)),))  # type: ignore[arg-type]
    assert any("not a rule condition" in m for m in messages(rb))


def test_line_for_walks_out_of_arrays():
    """line_for finds the nearest known parent, stepping out of array elements."""
    locs = {"rules.table[0].cells[2]": 14, "rules": 3}
    assert line_for(locs, "rules.table[0].cells[2][3]") == 14
    assert line_for(locs, "rules.list[1]") == 3
    assert line_for(locs, "inputs.x") is None


def test_issue_string_has_file_line_and_path():
    """With a source and locations, issues read file:line: path: message."""
    rb = base(methods=Methods(aggregation="bogus"), source="r.toml")
    rb = rb.replace(locations={"methods.aggregation": 7})
    (issue,) = errors(check(rb))
    assert str(issue).startswith("r.toml:7: methods.aggregation: unknown aggregation method")


# -- property: an error iff a defect was planted ---------------------------------------------

DEFECTS = (
    "sigma",
    "range",
    "dup_term",
    "unknown_term",
    "unknown_var",
    "method",
    "weight",
    "default",
    "kind",
    "order",
    "unreached",
)


@st.composite
def planted(draw):
    """A valid gauss rule base over k inputs, with a random subset of defects planted."""
    k = draw(st.integers(1, 3))
    n_terms = draw(st.integers(2, 4))
    inputs = []
    for d in range(k):
        lo = draw(st.floats(-10, 10).map(lambda v: round(v, 3)))
        span = draw(st.floats(0.5, 20).map(lambda v: round(v, 3)))
        step = span / (n_terms - 1)
        terms = tuple(
            Term(f"t{j}", "gauss", {"mean": lo + j * step, "sigma": 0.6 * step})
            for j in range(n_terms)
        )
        inputs.append(Variable(f"v{d}", (lo, lo + span), "", terms))
    out_terms = tuple(tri(f"o{j}", j - 1.0, float(j), j + 1.0) for j in range(n_terms))
    out = Variable("out", (-1.0, float(n_terms)), "", out_terms, "", 0.0)
    rules = [
        Rule(Is(v.name, t.name), ((out.name, f"o{j}"),), label=f"rules.list[{d * n_terms + j}]")
        for d, v in enumerate(inputs)
        for j, t in enumerate(v.terms)
    ]
    rb = RuleBase("p", tuple(inputs), (out,), tuple(rules))
    defects = draw(st.sets(st.sampled_from(DEFECTS)))
    v0 = rb.inputs[0]
    if "sigma" in defects:
        t = v0.terms[0]
        bad = dataclasses.replace(t, params={**t.params, "sigma": -draw(st.floats(0, 1))})
        v0 = dataclasses.replace(v0, terms=(bad, *v0.terms[1:]))
    if "range" in defects:
        lo, hi = v0.range
        v0 = dataclasses.replace(v0, range=draw(st.sampled_from([(hi, lo), (lo, lo)])))
    if "dup_term" in defects:
        v0 = dataclasses.replace(v0, terms=(*v0.terms, v0.terms[-1]))
    if "kind" in defects:
        t = v0.terms[-1]
        v0 = dataclasses.replace(
            v0, terms=(*v0.terms[:-1], dataclasses.replace(t, kind="gaussian"))
        )
    rb = rb.replace(inputs=(v0, *rb.inputs[1:]))
    rules = list(rb.rules)
    if "unknown_term" in defects:
        rules.append(Rule(Is("v0", "nope"), (("out", "o0"),)))
    if "unknown_var" in defects:
        rules.append(Rule(Is("ghost", "t0"), (("out", "o0"),)))
    if "weight" in defects:
        w = draw(st.sampled_from([1.01, 2.0, -0.5, float("nan")]))
        rules[0] = dataclasses.replace(rules[0], weight=w)
    rb = rb.replace(rules=tuple(rules))
    if "method" in defects:
        rb = rb.with_methods(defuzzification=draw(st.sampled_from(["centre", "Centroid", ""])))
    if "default" in defects:
        o = dataclasses.replace(rb.outputs[0], default=draw(st.sampled_from([-5.0, 99.0])))
        rb = rb.replace(outputs=(o,))
    if "unreached" in defects:
        rb = rb.replace(outputs=(*rb.outputs, Variable("lonely", (0.0, 1.0), "", out_terms[:1])))
    # "order" is a warning-only defect: shuffle the terms of the last input.
    if "order" in defects and n_terms >= 3:
        last = rb.inputs[-1]
        t = last.terms
        last = dataclasses.replace(last, terms=(t[1], t[0], *t[2:]))
        rb = rb.replace(inputs=(*rb.inputs[:-1], last))
    return rb, defects - {"order"}


@settings(max_examples=120, deadline=None)
@given(case=planted())
def test_error_iff_defect(case):
    """Property: check reports an error if and only if an error-kind defect was planted."""
    rb, defects = case
    found = errors(check(rb))
    assert bool(found) == bool(defects), (defects, [str(i) for i in found])


# -- issue 20: new kinds, output types and per-output methods -------------------------------


def with_out(rb: RuleBase, **changes) -> RuleBase:
    return rb.replace(outputs=(dataclasses.replace(rb.outputs[0], **changes),))


def const(name, v):
    return Term(name, "constant", {"value": v})


def sugeno(**out_changes) -> RuleBase:
    """base() with a Takagi-Sugeno output (a constant and a linear term) and wtaver."""
    terms = (const("neg", -0.5), Term("pos", "linear", {}, coefficients=(1.0, 0.0)))
    rb = with_out(base(), terms=terms).with_methods(defuzzification="wtaver")
    return with_out(rb, **out_changes) if out_changes else rb


def singletons(**out_changes) -> RuleBase:
    terms = (Term("neg", "singleton", {"value": -1.0}), Term("pos", "singleton", {"value": 1.0}))
    return with_out(base(), terms=terms, **out_changes)


def test_new_kinds_valid_rule_bases_are_clean():
    """Sugeno (wtaver, wtsum), singleton (centroid = COGS) and pwl inputs: no issue at all."""
    assert check(sugeno()) == []
    assert check(sugeno(defuzzification="wtsum")) == []
    assert check(singletons()) == []
    assert check(singletons(defuzzification="wtaver")) == []
    w = Term("lo", "pwl", {}, points=((0.0, 1.0), (0.5, 1.0), (0.5, 0.3), (1.0, 0.0)))
    hi = Term("hi", "pwl", {}, points=((0.0, 0.0), (1.0, 1.0)))
    assert check(with_x(base(), terms=(w, hi))) == []


@pytest.mark.parametrize(
    ("points", "needle"),
    [
        (
            ((0.0, 0.0), (1.0, 1.0), (0.5, 0.0)),
            "inputs.x.terms.lo.points[2]: pwl needs x non-decreasing, got x[2]=0.5 < x[1]=1",
        ),
        (((0.0, 0.0), (1.0, 1.5)), "inputs.x.terms.lo.points[1]: pwl needs 0 <= y <= 1, got"),
        ((), "inputs.x.terms.lo: pwl needs at least one point (points = [[x, y], ...])"),
        (
            ((0.0, 0.0), (1e-15, 1.0)),
            "inputs.x.terms.lo.points[1]: pwl width x[1] - x[0] = 1e-15 is too small for the "
            "range [0, 1]",
        ),
    ],
)
def test_pwl_errors(points, needle):
    """Each pwl problem is one message at the point's key path."""
    lo = Term("lo", "pwl", {}, points=points)
    got = messages(with_x(base(), terms=(lo, tri("hi", 0.0, 1.0, 1.0))))
    assert any(m.startswith(needle) for m in got), got


@pytest.mark.parametrize(
    ("term", "needle"),
    [
        (
            Term("lo", "singleton", {"value": 0.0}),
            "inputs.x.terms.lo.kind: a singleton term is an output term (its degree is 0 almost "
            "everywhere): inputs take membership functions (gauss, ",
        ),
        (
            Term("lo", "constant", {"value": 0.0}),
            "inputs.x.terms.lo.kind: a constant term is a Takagi-Sugeno output value, not a "
            "membership function: inputs take",
        ),
        (
            Term("lo", "linear", {}, coefficients=(1.0, 0.0)),
            "inputs.x.terms.lo.kind: a linear term is a Takagi-Sugeno output value",
        ),
    ],
)
def test_output_kinds_refused_on_inputs(term, needle):
    """Singleton, constant and linear terms are outputs only."""
    got = messages(with_x(base(), terms=(term, tri("hi", 0.0, 1.0, 1.0))))
    assert any(m.startswith(needle) for m in got), got


def test_linear_needs_one_coefficient_per_input_and_the_constant():
    """Two coefficients for one input plus the constant; three is an error naming the inputs."""
    bad = Term("pos", "linear", {}, coefficients=(1.0, 2.0, 0.0))
    got = messages(sugeno(terms=(const("neg", 0.0), bad)))
    assert got == [
        "outputs.out.terms.pos.coefficients: linear term needs 2 coefficients (one per input: "
        "x; then the constant), got 3"
    ]
    nan = Term("pos", "linear", {}, coefficients=(float("nan"), 0.0))
    assert messages(sugeno(terms=(const("neg", 0.0), nan))) == [
        "outputs.out.terms.pos.coefficients: linear coefficients must be finite numbers, got "
        "(nan, 0.0)"
    ]


def test_sugeno_output_needs_wtaver_or_wtsum():
    """A Sugeno output under the rule base's centroid, or its own bisector: one error each,
    at the key that sets the method."""
    rb = sugeno().with_methods(defuzzification="centroid")
    assert messages(rb) == [
        "methods.defuzzification: output 'out' is Takagi-Sugeno (constant/linear terms): its "
        "defuzzification must be wtaver or wtsum, got 'centroid' (set "
        "outputs.out.defuzzification or methods.defuzzification)"
    ]
    got = messages(sugeno(defuzzification="bisector"))
    assert len(got) == 1 and got[0].startswith("outputs.out.defuzzification: output 'out' is")


def test_wtaver_needs_sugeno_or_singleton_terms():
    """wtaver on an output of membership functions is an error unless they are monotonic
    (Tsukamoto: tests/test_tsukamoto.py)."""
    assert messages(base(methods=Methods(defuzzification="wtaver"))) == [
        "methods.defuzzification: defuzzification 'wtaver' of output 'out' needs constant, "
        "linear or singleton terms, or monotonic membership functions (Tsukamoto); term "
        "'neg': a Tsukamoto conclusion needs a monotonic term (trap, sigmoid, s, z, concave, "
        "arc), got tri (else centroid, bisector, mom, som, lom)"
    ]


def test_singleton_output_refuses_bisector():
    """bisector is not defined over singletons; centroid (COGS), mom/som/lom, wtaver are."""
    assert messages(singletons(defuzzification="bisector")) == [
        "outputs.out.defuzzification: output 'out' has singleton terms: bisector is not defined "
        "for them (use centroid = COGS, mom, som, lom, wtaver or wtsum)"
    ]
    for d in ("centroid", "mom", "som", "lom", "wtaver", "wtsum"):
        assert messages(singletons(defuzzification=d)) == [], d


@pytest.mark.parametrize(
    ("kinds", "listing"),
    [
        (("constant", "tri"), "constant; tri"),
        (("singleton", "tri"), "singleton; tri"),
        (("singleton", "constant"), "singleton; constant"),
    ],
)
def test_mixing_term_types_in_one_output(kinds, listing):
    """One output takes one type of term: Sugeno, singleton or membership functions."""
    first = (
        Term("neg", kinds[0], {"value": -0.5}) if kinds[0] != "tri" else tri("neg", -1.0, -1.0, 0.0)
    )
    second = (
        tri("pos", 0.0, 1.0, 1.0) if kinds[1] == "tri" else Term("pos", kinds[1], {"value": 0.5})
    )
    got = messages(with_out(base(), terms=(first, second)))
    assert got == [
        f"outputs.out.terms: output 'out' mixes term types ({listing}): a Takagi-Sugeno output "
        "takes only constant/linear terms, a singleton output only singletons, any other "
        "output only membership functions"
    ]


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"aggregation": "maxx"}, "outputs.out.aggregation: unknown aggregation method 'maxx' "),
        (
            {"defuzzification": "cog"},
            "outputs.out.defuzzification: unknown defuzzification method 'cog'",
        ),
        ({"resolution": 2}, "outputs.out.resolution: resolution must be an integer >= 3"),
        ({"resolution": 10**9}, "outputs.out.resolution: resolution must be at most 1000001"),
    ],
)
def test_per_output_method_errors(changes, needle):
    """An output's own methods are checked like the rule base's, at the output's key."""
    got = messages(with_out(base(), **changes))
    assert any(m.startswith(needle) for m in got), got


def test_per_output_overrides_apply_and_warn():
    """methods_for applies an output's overrides; a coarse one is warned about; inputs have
    none."""
    rb = with_out(base(), aggregation="sum", resolution=51)
    assert rb.methods_for("out") == Methods(aggregation="sum", resolution=51)
    assert rb.methods_for("out").defuzzification == "centroid"
    assert base().methods_for("out") is base().methods
    with pytest.raises(KeyError):
        rb.methods_for("x")
    assert messages(rb) == []
    assert messages(rb, "warning") == [
        "outputs.out.resolution: resolution 51 is coarse (below 101): defuzzified outputs move "
        "in steps of (high - low) / (resolution - 1)"
    ]
    assert messages(with_x(base(), defuzzification="mom")) == [
        "inputs.x.defuzzification: 'defuzzification' is for outputs only (input 'x' has one)"
    ]


def test_values_outside_the_output_range():
    """A singleton or constant outside the range is a warning (the output can leave its
    range; MATLAB's Sugeno outputs are not bounded by it)."""
    far = Term("pos", "singleton", {"value": 3.0})
    rb = with_out(base(), terms=(Term("neg", "singleton", {"value": -1.0}), far))
    assert messages(rb) == []
    assert messages(rb, "warning") == [
        "outputs.out.terms.pos: singleton value 3 is outside the output range [-1, 1]: the "
        "output can leave its range"
    ]
    rb = sugeno(terms=(const("neg", -0.5), const("pos", 2.0)))
    assert messages(rb) == []
    assert messages(rb, "warning") == [
        "outputs.out.terms.pos: constant value 2 is outside the output range [-1, 1]"
    ]


def test_points_and_coefficients_only_on_their_kinds():
    """Points on a tri, coefficients on a constant: errors naming the key."""
    t = Term("lo", "tri", {"a": 0.0, "b": 0.0, "c": 1.0}, points=((0.0, 1.0),))
    assert "inputs.x.terms.lo.points: points are for pwl terms only, not tri" in messages(
        with_x(base(), terms=(t, tri("hi", 0.0, 1.0, 1.0)))
    )
    c = Term("neg", "constant", {"value": 0.0}, coefficients=(1.0, 0.0))
    assert "outputs.out.terms.neg.coefficients: coefficients are for linear terms only, " in (
        " ".join(messages(sugeno(terms=(c, const("pos", 0.5)))))
    )


def test_unknown_parameter_of_a_new_kind_lists_its_keys():
    """An unknown field of a pwl/linear term names the kind's own keys."""
    lo = Term("lo", "pwl", {"a": 0.0}, points=((0.0, 1.0), (1.0, 0.0)))
    got = messages(with_x(base(), terms=(lo, tri("hi", 0.0, 1.0, 1.0))))
    assert "inputs.x.terms.lo.a: unknown parameter 'a' for pwl; pwl takes points" in got


def test_output_type():
    """Variable.output_type names the three kinds of outputs."""
    assert sugeno().outputs[0].output_type == "sugeno"
    assert singletons().outputs[0].output_type == "singleton"
    assert base().outputs[0].output_type == "mamdani"


def test_output_term_invisible_in_its_range_is_a_warning():
    """MATLAB runs a file whose output term is zero over the output range (issue 20): a
    warning for outputs, still an error for inputs (test_terms_outside_the_range)."""
    terms = (tri("neg", -1.0, -1.0, 0.0), tri("pos", 2.0, 3.0, 4.0))
    rb = with_out(base(), terms=terms)
    assert messages(rb) == []
    assert (
        "outputs.out.terms.pos: tri term is (almost) zero over the whole range [-1, 1] (max "
        "membership 0): rules concluding it add nothing to the output"
    ) in messages(rb, "warning")


TYPE_DEFECTS = ("type_method", "mix", "input_kind", "linear_count", "pwl_order")


@st.composite
def planted_types(draw):
    """A valid rule base whose output is Mamdani, singleton or Takagi-Sugeno (constant and
    linear terms) and whose first input may be pwl, with issue 20's defects planted."""
    k = draw(st.integers(1, 3))
    n = draw(st.integers(2, 4))
    inputs = []
    for d in range(k):
        lo = draw(st.floats(-10, 10).map(lambda v: round(v, 3)))
        span = draw(st.floats(0.5, 20).map(lambda v: round(v, 3)))
        step = span / (n - 1)
        if d == 0 and draw(st.booleans()):
            terms = tuple(
                Term(
                    f"t{j}",
                    "pwl",
                    {},
                    points=(
                        (lo + (j - 1) * step, 0.0),
                        (lo + j * step, 1.0),
                        (lo + (j + 1) * step, 0.0),
                    ),
                )
                for j in range(n)
            )
        else:
            terms = tuple(
                Term(f"t{j}", "gauss", {"mean": lo + j * step, "sigma": 0.6 * step})
                for j in range(n)
            )
        inputs.append(Variable(f"v{d}", (lo, lo + span), "", terms))
    otype = draw(st.sampled_from(["mamdani", "singleton", "sugeno"]))
    if otype == "mamdani":
        out_terms = tuple(tri(f"o{j}", j - 1.0, float(j), j + 1.0) for j in range(n))
        defuzz = draw(st.sampled_from(["centroid", "bisector", "mom"]))
    elif otype == "singleton":
        out_terms = tuple(Term(f"o{j}", "singleton", {"value": float(j)}) for j in range(n))
        defuzz = draw(st.sampled_from(["centroid", "lom", "wtaver", "wtsum"]))
    else:
        coefs = draw(st.lists(st.floats(-5, 5), min_size=k + 1, max_size=k + 1))
        out_terms = tuple(
            const(f"o{j}", float(j))
            if j % 2 == 0
            else Term(f"o{j}", "linear", {}, coefficients=tuple(coefs))
            for j in range(n)
        )
        defuzz = draw(st.sampled_from(["wtaver", "wtsum"]))
    out = Variable("out", (-1.0, float(n)), "", out_terms, "", 0.0)
    rules = tuple(
        Rule(Is(v.name, t.name), ((out.name, f"o{j}"),), label=f"rules.list[{d * n + j}]")
        for d, v in enumerate(inputs)
        for j, t in enumerate(v.terms)
    )
    rb = RuleBase("p", tuple(inputs), (out,), rules, Methods(defuzzification=defuzz))
    defects = draw(st.sets(st.sampled_from(TYPE_DEFECTS)))
    o = rb.outputs[0]
    if "type_method" in defects:
        wrong = {"mamdani": "wtaver", "singleton": "bisector", "sugeno": "centroid"}[otype]
        o = dataclasses.replace(o, defuzzification=wrong)
    if "mix" in defects:
        other = tri("o0", -1.0, 0.0, 1.0) if otype != "mamdani" else const("o0", 0.0)
        o = dataclasses.replace(o, terms=(other, *o.terms[1:]))
    if "linear_count" in defects:
        bad = Term("o1", "linear", {}, coefficients=(1.0,) * (k + 2))
        o = dataclasses.replace(o, terms=(o.terms[0], bad, *o.terms[2:]))
    rb = rb.replace(outputs=(o,))
    v0 = rb.inputs[0]
    if "input_kind" in defects:
        kind = draw(st.sampled_from(["singleton", "constant"]))
        v0 = dataclasses.replace(
            v0, terms=(Term("t0", kind, {"value": v0.range[0]}), *v0.terms[1:])
        )
    if "pwl_order" in defects:
        pts = ((v0.range[1], 0.0), (v0.range[0], 1.0))
        v0 = dataclasses.replace(
            v0, terms=(*v0.terms[:-1], Term(f"t{n - 1}", "pwl", {}, points=pts))
        )
    return rb.replace(inputs=(v0, *rb.inputs[1:])), defects


@settings(max_examples=120, deadline=None)
@given(case=planted_types())
def test_error_iff_defect_with_output_types(case):
    """Property: with singleton / Takagi-Sugeno outputs and pwl inputs, check reports an error
    if and only if one of issue 20's defects was planted."""
    rb, defects = case
    found = errors(check(rb))
    assert bool(found) == bool(defects), (defects, [str(i) for i in found])
