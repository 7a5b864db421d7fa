"""The rule-sentence grammar: trees, precedence, errors with columns, and format round trips."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzytune.errors import SpecError
from fuzzytune.rulebase.grammar import (
    MAX_DEPTH,
    format_expr,
    format_rule,
    is_name,
    parse_expr,
    parse_rule,
    tokenize,
)
from fuzzytune.rulebase.model import And, Is, Not, Or, Rule


def test_brief_example_tree():
    """The brief's sentence gives exactly the expected tree, two outputs and the weight."""
    rule = parse_rule(
        "if (zncc is low or not zncc is high) and depth is near "
        "then step is D and other is X with 0.5"
    )
    assert rule.antecedent == And(
        (Or((Is("zncc", "low"), Not(Is("zncc", "high")))), Is("depth", "near"))
    )
    assert rule.consequents == (("step", "D"), ("other", "X"))
    assert rule.weight == 0.5


@pytest.mark.parametrize(
    ("text", "tree"),
    [
        ("a is x", Is("a", "x")),
        ("a is x or b is y and c is z", Or((Is("a", "x"), And((Is("b", "y"), Is("c", "z")))))),
        ("a is x and b is y or c is z", Or((And((Is("a", "x"), Is("b", "y"))), Is("c", "z")))),
        ("not a is x and b is y", And((Not(Is("a", "x")), Is("b", "y")))),
        ("not (a is x and b is y)", Not(And((Is("a", "x"), Is("b", "y"))))),
        ("a is x and b is y and c is z", And((Is("a", "x"), Is("b", "y"), Is("c", "z")))),
        ("(a is x and b is y) and c is z", And((And((Is("a", "x"), Is("b", "y"))), Is("c", "z")))),
        ("a is not x", Not(Is("a", "x"))),
        ("not not a is x", Not(Not(Is("a", "x")))),
        ("((a is x))", Is("a", "x")),
        ("A_1 IS Very_Low", Is("A_1", "Very_Low")),
    ],
)
def test_precedence_and_grouping(text, tree):
    """not binds tighter than and, and tighter than or; parentheses make their own node."""
    assert parse_expr(text) == tree


def test_keywords_are_case_insensitive_names_are_not():
    """IF/THEN/AND work in any case; names keep their case."""
    rule = parse_rule("IF zncc IS High And Depth is Near THEN Step is DM")
    assert rule.antecedent == And((Is("zncc", "High"), Is("Depth", "Near")))
    assert rule.consequents == (("Step", "DM"),)


def test_is_not_equals_not_is():
    """'x is not t' and 'not x is t' are the same tree."""
    assert parse_expr("zncc is not high") == parse_expr("not zncc is high")


def test_weight_from_key_and_sentence():
    """A weight key is used when the sentence has none; equal weights in both places agree."""
    assert parse_rule("if a is x then b is y", weight=0.25).weight == 0.25
    assert parse_rule("if a is x then b is y with 0.25", weight=0.25).weight == 0.25
    assert parse_rule("if a is x then b is y").weight == 1.0
    assert parse_rule("if a is x then b is y with 1e-1").weight == pytest.approx(0.1)


def test_weight_twice_and_different_is_an_error():
    """Two different weights are refused, naming both."""
    with pytest.raises(SpecError, match=r"weight given twice.*with 0.5.*weight = 0.7"):
        parse_rule("if a is x then b is y with 0.5", weight=0.7, label="rules.list[0]")


def test_label_is_kept_and_used_as_error_path():
    """The label is stored on the rule and is the error's key path."""
    assert parse_rule("if a is x then b is y", label="rules.list[3]").label == "rules.list[3]"
    with pytest.raises(SpecError) as info:
        parse_rule("if a x then b is y", label="rules.list[3]")
    assert info.value.path == "rules.list[3]"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a is x then b is y", "column 1: expected 'if' at the start of the rule, got 'a'"),
        ("if a x then b is y", "column 6: expected 'is' after 'a', got 'x'"),
        ("if a is then b is y", "column 9: expected a term of 'a' (a name, not the keyword"),
        ("if a is x b is y", "column 11: expected 'and', 'or' or 'then', got 'b'"),
        ("if a is x then", "column 15: expected an output variable name, got end of sentence"),
        ("if (a is x then b is y", "column 12: expected ')' to close the '(' at column 4"),
        ("if a is x then b is y with", "column 27: expected a weight (a number in [0, 1])"),
        ("if a is x then b is y or c is z", "column 23: expected 'and', 'with' or the end"),
        ("if a is x & b is y then c is z", "column 11: unexpected character '&'"),
        ("if a is x then b is y with 0.5 extra", "column 32: expected 'and', 'with' or the end"),
        ("if and is x then b is y", "column 4: expected a variable name or '(' (a name, not"),
        ("", "column 1: expected 'if' at the start of the rule, got end of sentence"),
    ],
)
def test_errors_name_the_column(text, message):
    """Every syntax error is one line naming the column of the offending token."""
    with pytest.raises(SpecError) as info:
        parse_rule(text)
    text_out = str(info.value)
    assert "\n" not in text_out
    assert message in text_out


@pytest.mark.parametrize(
    "deep",
    [
        "(" * (MAX_DEPTH + 1) + "a is x" + ")" * (MAX_DEPTH + 1),
        "not " * (MAX_DEPTH + 1) + "a is x",
        "(not " * (MAX_DEPTH // 2 + 1) + "a is x" + ")" * (MAX_DEPTH // 2 + 1),
        "(" * 5000 + "a is x" + ")" * 5000,  # would overflow Python's stack
    ],
)
def test_too_deep_nesting_is_a_spec_error_not_a_crash(deep):
    """Nesting beyond MAX_DEPTH is one clear error (never a RecursionError)."""
    with pytest.raises(SpecError, match=f"nested deeper than {MAX_DEPTH} levels"):
        parse_rule(f"if {deep} then b is y", label="rules.list[0]")
    with pytest.raises(SpecError, match="nested deeper"):
        parse_expr(deep)


def test_nesting_up_to_max_depth_parses():
    """Exactly MAX_DEPTH levels is fine and gives the plain tree."""
    rule = parse_rule("if " + "(" * MAX_DEPTH + "a is x" + ")" * MAX_DEPTH + " then b is y")
    assert rule.antecedent == Is("a", "x")
    nots = parse_expr("not " * MAX_DEPTH + "a is x")
    for _ in range(MAX_DEPTH):
        assert isinstance(nots, Not)
        nots = nots.expr
    assert nots == Is("a", "x")


def test_tokenize_columns():
    """Tokens carry 1-based columns; keywords are lower-cased."""
    toks = tokenize("IF a is  b")
    assert [(t.kind, t.text, t.column) for t in toks] == [
        ("keyword", "if", 1),
        ("name", "a", 4),
        ("keyword", "is", 6),
        ("name", "b", 10),
        ("end", "", 11),
    ]


def test_is_name():
    """Names are identifiers that are not keywords."""
    assert is_name("very_low") and is_name("DM") and is_name("_x1")
    assert not is_name("and") and not is_name("1x") and not is_name("very low")


def test_format_known_sentences():
    """format_rule writes minimal, readable text."""
    rule = Rule(And((Or((Is("a", "x"), Is("a", "y"))), Not(Is("b", "z")))), (("c", "w"),), 0.5)
    assert format_rule(rule) == "if (a is x or a is y) and b is not z then c is w with 0.5"
    assert format_expr(Not(And((Is("a", "x"), Is("b", "y"))))) == "not (a is x and b is y)"
    assert format_rule(rule, with_weight=False).endswith("then c is w")


_names = st.sampled_from(["a", "b", "zncc", "depth", "Low", "very_high", "DM", "x_1"])
_atoms = st.builds(Is, _names, _names)


def _compound(children):
    items = st.lists(children, min_size=2, max_size=3).map(tuple)
    return st.one_of(st.builds(Not, children), st.builds(And, items), st.builds(Or, items))


_exprs = st.recursive(_atoms, _compound, max_leaves=8)


def _flat(expr):
    """The parser flattens nothing it was not given: no And directly in an And (same for Or)."""
    if isinstance(expr, Is):
        return True
    if isinstance(expr, Not):
        return _flat(expr.expr)
    return all(_flat(i) for i in expr.items)


@settings(max_examples=150, deadline=None)
@given(
    expr=_exprs,
    outs=st.lists(st.tuples(_names, _names), min_size=1, max_size=3),
    weight=st.sampled_from([1.0, 0.5, 0.25, 0.125, 0.0, 0.3]),
)
def test_format_then_parse_gives_the_same_rule(expr, outs, weight):
    """Property: parse_rule(format_rule(r)) == r for any tree, outputs and weight."""
    rule = Rule(expr, tuple(outs), weight)
    back = parse_rule(format_rule(rule))
    assert back == rule
    assert _flat(back.antecedent)
