"""Rule files: reading, the broken-file catalogue, line numbers, round trips and templates."""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzytune.errors import SpecError, TomlSyntaxError
from fuzzytune.formats._toml_lines import scan_lines
from fuzzytune.formats.toml import (
    check_file,
    check_text,
    dumps_rulebase,
    load_rulebase,
    loads_rulebase,
    save_rulebase,
)
from fuzzytune.rulebase.model import And, Is, Methods, Not, Or, Rule, RuleBase, Term, Variable

ROOT = Path(__file__).resolve().parents[1]
RULEBASES = sorted(
    p for p in (ROOT / "rulebases").glob("*.toml") if not p.name.endswith(".tune.toml")
)
TINY = ROOT / "tests" / "data" / "rulebases" / "tiny.toml"
INVALID = ROOT / "tests" / "data" / "invalid"
EXPECTED = tomllib.loads((INVALID / "expected.toml").read_text(encoding="utf-8"))
PAPER = ROOT / "rulebases" / "vergence-paper.toml"

# Table I of the paper, typed in from the paper: rows = depth, columns = ZNCC.
TABLE_I = {
    "very_near": ["DM", "DM", "D", "D", "Z"],
    "near": ["DM", "D", "D", "D", "Z"],
    "average": ["DM", "D", "D", "Z", "Z"],
    "far": ["VM", "V", "V", "V", "Z"],
    "very_far": ["VM", "VM", "V", "V", "Z"],
}
ZNCC_TERMS = ["very_low", "low", "average", "high", "very_high"]


# -- the catalogue of broken files ----------------------------------------------------------


def test_catalogue_is_complete():
    """Every broken file has an entry in expected.toml and vice versa."""
    files = {p.stem for p in INVALID.glob("*.toml") if p.name != "expected.toml"}
    assert files == set(EXPECTED)
    assert len(files) >= 20


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_catalogue_messages(name):
    """Each broken file yields exactly its expected one-line messages, errors and warnings."""
    path = INVALID / f"{name}.toml"
    _, issues = check_file(path)
    prefix = str(path)
    errors = [str(i) for i in issues if i.severity == "error"]
    warnings = [str(i) for i in issues if i.severity == "warning"]
    assert errors == [prefix + e for e in EXPECTED[name]["errors"]]
    assert warnings == [prefix + w for w in EXPECTED[name]["warnings"]]
    assert all("\n" not in m and "Traceback" not in m for m in errors + warnings)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_load_raises_every_error_at_once(name):
    """load_rulebase raises one SpecError listing every error (TomlSyntaxError for syntax)."""
    path = INVALID / f"{name}.toml"
    if not EXPECTED[name]["errors"]:
        assert isinstance(load_rulebase(path), RuleBase)
        return
    with pytest.raises(SpecError) as info:
        load_rulebase(path)
    lines = str(info.value).splitlines()
    assert lines == [str(path) + e for e in EXPECTED[name]["errors"]]
    is_syntax = EXPECTED[name]["errors"][0].split(": ", 1)[1].startswith("TOML syntax error")
    assert isinstance(info.value, TomlSyntaxError) == is_syntax


def test_catalogue_covers_the_required_kinds():
    """The catalogue has the message kinds the brief asks for."""
    text = "\n".join(e for v in EXPECTED.values() for e in v["errors"] + v["warnings"])
    for needle in [
        "TOML syntax error: column",
        "(did you mean 'defuzzification'?)",
        "unknown membership-function kind 'gaus' (did you mean 'gauss'?); known: arc, binary, "
        "concave, constant",
        "unknown aggregation method 'maximum' (did you mean 'max'?); known: bounded_sum, ",
        "gauss needs sigma > 0, got -0.1",
        "trap needs a <= b <= c <= d",
        "empty range [4, 4]",
        "duplicate key 'low'",
        "unknown term 'nge' of output 'out'",
        "unknown term 'fra' of input 'y'",
        "unknown input variable 'z'",
        "row has 2 entries, expected 3",
        "no rule concludes anything about output 'other'",
        "no rule concludes 'out' is 'pos'",
        "coverage gap: no rule fires above 0.05 for x in",
        "bad rule sentence: column 20",
    ]:
        assert needle in text, needle


def test_unreadable_file_is_one_issue(tmp_path):
    """A missing file is one clear issue, and a SpecError from load_rulebase."""
    missing = tmp_path / "nope.toml"
    rb, issues = check_file(missing)
    assert rb is None and len(issues) == 1
    assert str(issues[0]) == f"{missing}: rule file: no such file"
    with pytest.raises(SpecError):
        load_rulebase(missing)


def test_byte_order_mark_is_accepted(tmp_path):
    """A UTF-8 byte-order mark (Windows editors) reads like the same file without it."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + TINY.read_bytes())
    assert load_rulebase(path) == load_rulebase(TINY)
    assert loads_rulebase("\ufeff" + TINY.read_text()) == load_rulebase(TINY)
    save_rulebase(load_rulebase(TINY), tmp_path / "out.toml", template=path)
    assert load_rulebase(tmp_path / "out.toml") == load_rulebase(TINY)


def test_a_bad_kind_type_is_reported_once():
    """kind = 3 is one message at .kind, not also an 'unknown kind' follow-up."""
    text = TINY.read_text()
    first = text.index('kind = "')
    end = text.index('"', first + len('kind = "')) + 1
    _, issues = check_text(text[:first] + "kind = 3" + text[end:], "k.toml")
    errors = [i for i in issues if i.severity == "error"]
    assert len(errors) == 1
    assert errors[0].path.endswith(".kind")
    assert errors[0].message == "expected a string, got the number 3"


def test_syntax_error_at_end_of_file():
    """An unterminated array at the end of the text still gets a line."""
    with pytest.raises(TomlSyntaxError) as info:
        loads_rulebase('name = "x"\nlist = [1, 2\n', source="mem.toml")
    assert str(info.value).startswith("mem.toml:")
    assert "TOML syntax error" in str(info.value)


# -- the bundled rule bases -----------------------------------------------------------------


@pytest.mark.parametrize("path", RULEBASES, ids=[p.name for p in RULEBASES])
def test_bundled_rulebases_have_no_errors(path):
    """Every rule file in rulebases/ loads without errors."""
    rb, issues = check_file(path)
    assert rb is not None
    assert [str(i) for i in issues if i.severity == "error"] == []


def test_paper_rulebase_is_clean_and_matches_table_i():
    """vergence-paper.toml has no issue at all and holds Table I verbatim."""
    rb, issues = check_file(PAPER)
    assert issues == []
    assert rb.input_names == ("zncc", "depth")
    assert rb.output_names == ("step",)
    assert rb.methods.aggregation == "sum" and rb.methods.defuzzification == "centroid"
    assert rb.variable("zncc").range == (0.0, 1.0)
    assert rb.variable("depth").range == (0.0, 4.0)
    assert rb.variable("step").range == (-22.5, 22.5)
    assert all(t.kind == "gauss" for v in rb.inputs for t in v.terms)
    assert all(t.kind == "trap" for t in rb.outputs[0].terms)
    assert len(rb.inputs[0].terms) == len(rb.inputs[1].terms) == len(rb.outputs[0].terms) == 5
    assert len(rb.rules) == 25
    got = {}
    for rule in rb.rules:
        (depth, zncc) = rule.antecedent.items
        assert depth.variable == "depth" and zncc.variable == "zncc"
        got.setdefault(depth.term, [None] * 5)[ZNCC_TERMS.index(zncc.term)] = rule.consequents[0][1]
    assert got == TABLE_I


def test_paper_odd_distribution_and_sign_convention():
    """Three ZNCC terms crowd the middle; D/DM are plus steps and V/VM minus steps."""
    rb = load_rulebase(PAPER)
    means = [t.params["mean"] for t in rb.variable("zncc").terms]
    inner = sorted(means)[1:4]
    assert max(inner) - min(inner) < 0.3 and 0.3 < min(inner) and max(inner) < 0.7
    depth_means = [t.params["mean"] for t in rb.variable("depth").terms]
    assert depth_means == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0])
    step = rb.variable("step")

    def centre(name):
        p = step.term(name).params
        return (p["b"] + p["c"]) / 2

    assert centre("VM") < centre("V") < centre("Z") == 0.0 < centre("D") < centre("DM")


def test_paper_controller_behaviour():
    """Near and poorly fused diverges, far and poorly fused verges, verged stands still."""
    from fuzzytune.engines.fast import FastEngine

    eng = FastEngine(load_rulebase(PAPER))
    near_low = eng.evaluate({"zncc": 0.1, "depth": 0.5})["step"]
    far_low = eng.evaluate({"zncc": 0.1, "depth": 3.5})["step"]
    verged = [eng.evaluate({"zncc": 0.92, "depth": d})["step"] for d in (0.2, 1.0, 2.0, 3.0, 3.8)]
    assert near_low > 10.0
    assert far_low < -10.0
    assert max(abs(v) for v in verged) < 1.0


# -- line numbers ---------------------------------------------------------------------------


def test_scan_lines_paths():
    """The light scan finds tables, dotted keys, inline tables and array elements."""
    text = (
        "# c\n"
        'name = "x"\n'
        "[inputs]\n"
        "zncc.range = [0, 1]\n"
        "[inputs.zncc.terms]\n"
        "'low' = { kind = \"gauss\", mean = 0.1,\n"
        "  sigma = 0.2 }\n"
        "[[rules.table]]\n"
        "cells = [\n"
        '  ["a", "b"],  # [not a bracket]\n'
        '  ["c", "d"],\n'
        "]\n"
        "[[rules.table]]\n"
        'cells = [["e"]]\n'
        "[rules]\n"
        'list = ["""if a\n'
        'is b""", {rule = "x ] {", weight = 0.5}]\n'
    )
    lines = scan_lines(text)
    assert lines["name"] == 2
    assert lines["inputs.zncc.range"] == 4
    assert lines["inputs.zncc.terms.low"] == 6
    assert lines["inputs.zncc.terms.low.sigma"] == 7
    assert lines["rules.table[0].cells[0]"] == 10
    assert lines["rules.table[0].cells[1][1]"] == 11
    assert lines["rules.table[1].cells[0][0]"] == 14
    assert lines["rules.list[0]"] == 16
    assert lines["rules.list[1].weight"] == 17


def test_scan_lines_fast_path_elements():
    """Long arrays of one-line strings/scalars (the regex fast path) keep exact lines."""
    text = (
        "list = [\n"
        '  "a \\" ], b",  # one\n'
        "  'c , ]' ,\n"
        '  "",\n'
        "  1979-05-27 07:32:00,  -1.5e3 ,\n"
        "  true  # no comma, last\n"
        "]\n"
        "after = 1\n"
    )
    lines = scan_lines(text)
    assert [lines[f"list[{i}]"] for i in range(6)] == [2, 3, 4, 5, 5, 6]
    assert "list[6]" not in lines and lines["after"] == 8
    big = "x = [\n" + "".join(f'  "r{i}",  # c\n' for i in range(20_000)) + "]\ny = 2\n"
    lines = scan_lines(big)
    assert lines["x[19999]"] == 20_001 and lines["y"] == 20_003


def test_scan_lines_never_fails_on_odd_text():
    """Text the scanner does not understand gives a partial map, not an exception."""
    assert scan_lines("a = 1\n= broken") == {"a": 1}


def test_messages_carry_lines_of_the_key(tmp_path):
    """An issue deep in a table cell points at the cell's line."""
    text = TINY.read_text().replace('["far",  "neg", "-"]', '["far",  "neg", "pso"]')
    path = tmp_path / "t.toml"
    path.write_text(text)
    _, issues = check_file(path)
    line = text.splitlines().index('    ["far",  "neg", "pso"],') + 1
    assert [str(i) for i in issues if i.severity == "error"] == [
        f"{path}:{line}: rules.table[0].cells[1][2]: unknown term 'pso' of output 'out' "
        "(did you mean 'pos'?); known: neg, pos (or '-' for no rule)"
    ]


# -- round trips ----------------------------------------------------------------------------


@pytest.mark.parametrize("path", [*RULEBASES, TINY], ids=[p.name for p in [*RULEBASES, TINY]])
def test_round_trip_fresh_document(path, tmp_path):
    """load -> save (no template) -> load gives an identical rule base."""
    rb = load_rulebase(path)
    out = tmp_path / "out.toml"
    save_rulebase(rb, out)
    back = load_rulebase(out)
    assert back == rb
    assert "#" in out.read_text()


@pytest.mark.parametrize("path", [*RULEBASES, TINY], ids=[p.name for p in [*RULEBASES, TINY]])
def test_save_with_template_unchanged_is_byte_identical(path, tmp_path):
    """Saving an unchanged rule base into its own file changes nothing at all."""
    rb = load_rulebase(path)
    out = tmp_path / "out.toml"
    save_rulebase(rb, out, template=path)
    assert out.read_text() == path.read_text()
    save_rulebase(rb, out, template=rb)  # a RuleBase template uses its source file
    assert out.read_text() == path.read_text()


def _changed_lines(before: str, after: str) -> list[tuple[str, str]]:
    diff = [
        line
        for line in difflib.unified_diff(before.splitlines(), after.splitlines(), lineterm="")
        if line[:1] in "+-" and not line.startswith(("+++", "---"))
    ]
    removed = [d[1:] for d in diff if d.startswith("-")]
    added = [d[1:] for d in diff if d.startswith("+")]
    return list(zip(removed, added, strict=True))


def _with_term_param(rb: RuleBase, var: str, term: str, key: str, value: float) -> RuleBase:
    def fix(v: Variable) -> Variable:
        if v.name != var:
            return v
        terms = tuple(
            dataclasses.replace(t, params={**t.params, key: value}) if t.name == term else t
            for t in v.terms
        )
        return dataclasses.replace(v, terms=terms)

    return rb.replace(inputs=tuple(map(fix, rb.inputs)), outputs=tuple(map(fix, rb.outputs)))


def test_template_one_number_changes_one_line(tmp_path):
    """Changing one MF parameter rewrites exactly that line and keeps its comment."""
    rb = load_rulebase(PAPER)
    tuned = _with_term_param(rb, "zncc", "low", "sigma", 0.0612345)
    out = tmp_path / "tuned.toml"
    save_rulebase(tuned, out, template=PAPER)
    changes = _changed_lines(PAPER.read_text(), out.read_text())
    assert len(changes) == 1
    old, new = changes[0]
    assert old.replace("0.05", "0.0612345") == new
    assert "# reconstructed: crowded middle" in new
    assert load_rulebase(out) == tuned


def test_template_output_corner_consequent_and_method(tmp_path):
    """An output corner, a table consequent and a method change one line each."""
    rb = load_rulebase(PAPER)
    tuned = _with_term_param(rb, "step", "D", "b", 8.75)
    rules = list(tuned.rules)
    rules[3] = dataclasses.replace(rules[3], consequents=(("step", "Z"),))
    tuned = tuned.replace(rules=tuple(rules)).with_methods(defuzzification="bisector")
    out = tmp_path / "tuned.toml"
    save_rulebase(tuned, out, template=PAPER)
    changes = _changed_lines(PAPER.read_text(), out.read_text())
    assert len(changes) == 3
    assert any("b = 8.75" in new and "# diverge" in new for _, new in changes)
    assert any('defuzzification = "bisector"  # paper' in new for _, new in changes)
    assert any('["very_near", "DM",       "DM",  "D",       "Z",    "Z"]' in n for _, n in changes)
    assert load_rulebase(out) == tuned


def test_template_sentence_rules_and_weights(tmp_path):
    """A sentence's consequent and a weight key are rewritten in place."""
    path = ROOT / "rulebases" / "vergence-sentences.toml"
    rb = load_rulebase(path)
    rules = list(rb.rules)
    rules[0] = dataclasses.replace(rules[0], consequents=(("step", "zero"), ("speed", "fast")))
    rules[4] = dataclasses.replace(rules[4], weight=0.45)
    tuned = rb.replace(rules=tuple(rules))
    out = tmp_path / "tuned.toml"
    save_rulebase(tuned, out, template=path)
    changes = _changed_lines(path.read_text(), out.read_text())
    assert len(changes) == 2
    assert "then step is zero and speed is fast" in changes[0][1]
    assert "weight = 0.45" in changes[1][1]
    assert load_rulebase(out) == tuned


def test_template_structural_change_falls_back_and_keeps_header(tmp_path):
    """Pruning a rule rewrites the rules as sentences; comments above them stay."""
    rb = load_rulebase(PAPER)
    pruned = rb.replace(rules=rb.rules[:-1])
    out = tmp_path / "pruned.toml"
    save_rulebase(pruned, out, template=PAPER)
    text = out.read_text()
    assert "# reconstructed: wide, at the low end" in text
    assert "if depth is very_far and zncc is high then step is V" in text
    back = load_rulebase(out)
    assert back == pruned


def test_template_new_term_rewrites_that_variable_only(tmp_path):
    """Adding a term rewrites that variable's terms; other comments stay."""
    rb = load_rulebase(TINY)
    x = rb.variable("x")
    x2 = dataclasses.replace(
        x, terms=(*x.terms, Term("mid", "tri", {"a": 0.25, "b": 0.5, "c": 0.75}))
    )
    rules = (*rb.rules, Rule(Is("x", "mid"), (("out", "pos"),)))
    new = rb.replace(inputs=(x2, rb.inputs[1]), rules=rules)
    out = tmp_path / "t.toml"
    save_rulebase(new, out, template=TINY)
    assert load_rulebase(out) == new
    assert "# A tiny valid rule base" in out.read_text()


def test_save_is_atomic_and_overwrites(tmp_path):
    """Saving over an existing file replaces it and leaves no temporary files."""
    out = tmp_path / "r.toml"
    out.write_text("junk")
    save_rulebase(load_rulebase(TINY), out)
    assert load_rulebase(out) == load_rulebase(TINY)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.toml"]


def test_missing_template_is_a_spec_error(tmp_path):
    """A template that cannot be read is a clear error."""
    with pytest.raises(SpecError, match="no.toml: template rule file: no such file"):
        save_rulebase(load_rulebase(TINY), tmp_path / "o.toml", template=tmp_path / "no.toml")


def test_loads_rulebase_uses_source_in_messages():
    """loads_rulebase names the given source in every message."""
    text = TINY.read_text().replace('aggregation = "max"', 'aggregation = "mx"')
    with pytest.raises(SpecError) as info:
        loads_rulebase(text, source="inline.toml")
    assert str(info.value).startswith("inline.toml:5: methods.aggregation: unknown aggregation")


def test_defaults_when_methods_are_omitted():
    """Omitted settings take the documented defaults."""
    text = TINY.read_text().replace(
        '[methods]\naggregation = "max"\ndefuzzification = "centroid"\n', ""
    )
    rb = loads_rulebase(text)
    assert rb.methods == Methods()
    assert rb.name == "tiny"


# -- property: random rule bases survive the round trip --------------------------------------

_ident = st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True).filter(
    lambda s: s not in {"if", "then", "and", "or", "not", "is", "with"}
)
_num = st.floats(-100, 100, allow_nan=False).map(lambda v: round(v, 6))


@st.composite
def _rulebases(draw):
    def variable(name):
        lo = draw(_num)
        hi = lo + draw(st.floats(0.1, 50, allow_nan=False))
        names = draw(st.lists(_ident, min_size=1, max_size=4, unique=True))
        terms = []
        for t in names:
            kind = draw(st.sampled_from(["gauss", "tri", "trap", "sigmoid", "gbell"]))
            if kind == "gauss":
                p = {"mean": draw(_num), "sigma": draw(st.floats(0.01, 10))}
            elif kind == "tri":
                a, b, c = sorted(draw(_num) for _ in range(3))
                p = {"a": a, "b": b, "c": c}
            elif kind == "trap":
                a, b, c, d = sorted(draw(_num) for _ in range(4))
                p = {"a": a, "b": b, "c": c, "d": d}
            elif kind == "sigmoid":
                p = {"center": draw(_num), "slope": draw(st.sampled_from([-2.0, 0.5, 3.0]))}
            else:
                p = {"width": 1.0, "slope": 2.0, "center": draw(_num)}
            terms.append(Term(t, kind, p))
        return Variable(name, (lo, hi), draw(st.sampled_from(["", "m", "deg"])), tuple(terms))

    names = draw(st.lists(_ident, min_size=2, max_size=4, unique=True))
    inputs = tuple(variable(n) for n in names[:-1])
    out = variable(names[-1])
    out = dataclasses.replace(out, default=draw(st.one_of(st.none(), st.just(out.range[0]))))

    def atom():
        v = draw(st.sampled_from(inputs))
        return Is(v.name, draw(st.sampled_from(v.term_names)))

    def expr(depth=0):
        choice = draw(st.integers(0, 3 if depth < 2 else 0))
        if choice == 0:
            return atom()
        if choice == 1:
            return Not(expr(depth + 1))
        items = tuple(expr(depth + 1) for _ in range(draw(st.integers(2, 3))))
        return And(items) if choice == 2 else Or(items)

    rules = tuple(
        Rule(
            expr(),
            ((out.name, draw(st.sampled_from(out.term_names))),),
            draw(st.sampled_from([1.0, 0.5, 0.2])),
        )
        for _ in range(draw(st.integers(1, 5)))
    )
    methods = Methods(
        aggregation=draw(st.sampled_from(["max", "sum", "min", "probor"])),
        defuzzification=draw(st.sampled_from(["centroid", "bisector", "mom"])),
    )
    return RuleBase("random", inputs, (out,), rules, methods, draw(st.sampled_from(["", "d"])))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rb=_rulebases())
def test_round_trip_random_rulebases(rb):
    """Property: dumps -> loads gives back any rule base (valid or not) built in memory."""
    text = dumps_rulebase(rb)
    data = tomllib.loads(text)
    assert data["name"] == "random"
    back, _ = check_text(text, "<t>")
    assert back == rb


# -- issue 20: pwl, singleton, Sugeno terms and per-output methods ---------------------------

FIXTURES = ROOT / "tests" / "data" / "rulebases"
NEW_FIXTURES = ["sugeno3", "singleton_cogs", "pwl", "per_output_methods", "six_inputs"]


@pytest.mark.parametrize("name", NEW_FIXTURES)
def test_new_fixtures_are_clean_and_round_trip(name, tmp_path):
    """Each fixture validates without an issue; load -> save -> load gives the identical rule
    base, fresh or into itself as template (then the text is unchanged)."""
    path = FIXTURES / f"{name}.toml"
    rb, issues = check_file(path)
    assert issues == []
    assert loads_rulebase(dumps_rulebase(rb)) == rb
    out = tmp_path / "same.toml"
    save_rulebase(rb, out, template=path)
    assert out.read_text() == path.read_text()


def test_new_keys_are_read_into_the_model():
    """points, value, constant + coefficients (in input order) and per-output methods."""
    rb = load_rulebase(FIXTURES / "sugeno3.toml")
    power = rb.variable("power")
    assert power.term("off") == Term("off", "constant", {"value": 0.0})
    assert power.term("low").coefficients == (-2.0, -5.0, -0.2, 20.0)
    assert rb.variable("outside").term("freezing").points == ((-20.0, 1.0), (0.0, 1.0), (10.0, 0.0))
    assert rb.methods.defuzzification == "wtaver"
    per = load_rulebase(FIXTURES / "per_output_methods.toml")
    turn = per.variable("turn")
    assert (turn.aggregation, turn.defuzzification, turn.resolution) == ("sum", "bisector", 301)
    assert per.methods_for("turn") == per.methods.replace(
        aggregation="sum", defuzzification="bisector", resolution=301
    )
    assert per.methods_for("speed") == per.methods


def _diff_lines(before: str, after: str) -> list[str]:
    return [
        line
        for line in difflib.unified_diff(before.splitlines(), after.splitlines(), lineterm="", n=0)
        if line[:1] in "+-" and not line.startswith(("+++", "---"))
    ]


def test_template_rewrites_points_and_coefficients_in_place(tmp_path):
    """A tuned pwl point, linear coefficient and constant are rewritten where they stand:
    only their lines change, comments and layout stay."""
    src = FIXTURES / "sugeno3.toml"
    rb = load_rulebase(src)
    power, outside = rb.variable("power"), rb.variable("outside")
    mid = power.term("mid").replace(coefficients=(-3.0, -4.5, -0.5, 44.0))
    frz = outside.term("freezing").replace(points=((-20.0, 1.0), (1.5, 1.0), (10.0, 0.0)))
    tuned = rb.replace(
        inputs=tuple(
            dataclasses.replace(v, terms=tuple(frz if t.name == "freezing" else t for t in v.terms))
            if v.name == "outside"
            else v
            for v in rb.inputs
        ),
        outputs=(
            dataclasses.replace(
                power, terms=tuple(mid if t.name == "mid" else t for t in power.terms)
            ),
        ),
    )
    out = tmp_path / "tuned.toml"
    save_rulebase(tuned, out, template=src)
    assert load_rulebase(out) == tuned
    changed = _diff_lines(src.read_text(), out.read_text())
    assert changed == [
        '-freezing = { kind = "pwl", points = [[-20.0, 1.0], [0.0, 1.0], [10.0, 0.0]] }',
        '+freezing = { kind = "pwl", points = [[-20.0, 1.0], [1.5, 1.0], [10.0, 0.0]] }',
        '-mid = { kind = "linear", constant = 45.0, coefficients = { error = -3.0, rate = -4.0, '
        "outside = -0.5 } }",
        '+mid = { kind = "linear", constant = 44.0, coefficients = { error = -3.0, rate = -4.5, '
        "outside = -0.5 } }",
    ]


def test_template_adds_changes_and_removes_output_overrides(tmp_path):
    """Per-output methods written into a template: added, changed and removed in place."""
    src = FIXTURES / "per_output_methods.toml"
    rb = load_rulebase(src)
    speed, turn = rb.outputs
    new = rb.replace(
        outputs=(
            dataclasses.replace(speed, defuzzification="mom"),
            dataclasses.replace(turn, aggregation=None, resolution=501),
        )
    )
    out = tmp_path / "o.toml"
    save_rulebase(new, out, template=src)
    assert load_rulebase(out) == new
    changed = _diff_lines(src.read_text(), out.read_text())
    assert sorted(changed) == sorted(
        [
            '+defuzzification = "mom"',
            '-aggregation = "sum"',
            "-resolution = 301",
            "+resolution = 501",
        ]
    )
    assert "# Two outputs with their own aggregation" in out.read_text()


def test_fresh_document_writes_every_new_key():
    """Without a template: pwl points, singleton/constant values, linear constant and named
    coefficients, per-output methods; read back identical."""
    rb = load_rulebase(FIXTURES / "sugeno3.toml")
    per = load_rulebase(FIXTURES / "per_output_methods.toml")
    text = dumps_rulebase(rb)
    assert (
        'low = {kind = "linear", constant = 20.0, coefficients = {error = -2.0, rate = -5.0, '
        "outside = -0.2}}" in text
    )
    assert 'freezing = {kind = "pwl", points = [[-20.0, 1.0], [0.0, 1.0], [10.0, 0.0]]}' in text
    assert 'off = {kind = "constant", value = 0.0}' in text
    per_text = dumps_rulebase(per)
    assert 'aggregation = "sum"\ndefuzzification = "bisector"\nresolution = 301' in per_text
    assert loads_rulebase(text) == rb and loads_rulebase(per_text) == per


def test_linear_coefficients_cannot_be_written_without_their_inputs():
    """A linear term whose coefficients do not match the inputs is refused in one line."""
    rb = load_rulebase(FIXTURES / "sugeno3.toml")
    power = rb.variable("power")
    bad = power.term("low").replace(coefficients=(1.0, 2.0))
    broken = rb.replace(outputs=(dataclasses.replace(power, terms=(bad, *power.terms[1:])),))
    with pytest.raises(SpecError, match="linear term 'low' has 2 coefficients, expected 4"):
        dumps_rulebase(broken)


@pytest.mark.parametrize(
    ("term", "message"),
    [
        (
            '{ kind = "linear", constant = 1.0, coefficients = [1.0, 2.0] }',
            "outputs.out.terms.t.coefficients: expected a table { input = number, ... }, got an "
            "array",
        ),
        (
            '{ kind = "linear", constant = 1.0 }',
            "outputs.out.terms.t: missing key 'coefficients' (one per input: coefficients = "
            "{ x = ... })",
        ),
        (
            '{ kind = "linear", constant = "one", coefficients = { x = 1.0 } }',
            "outputs.out.terms.t.constant: expected a number, got the string 'one'",
        ),
        (
            '{ kind = "pwl", points = 3 }',
            "outputs.out.terms.t.points: expected an array of [x, y] points, got the number 3",
        ),
        (
            '{ kind = "pwl", points = [[0, "a"], [1, 1]] }',
            "outputs.out.terms.t.points[0]: expected a point [x, y] (two numbers), got [0, 'a']",
        ),
    ],
)
def test_new_term_keys_reading_errors(term, message):
    """Malformed points / coefficients: one line each, no follow-up message about the term."""
    defuzz = "wtaver" if "linear" in term else "centroid"
    text = f"""
[methods]
defuzzification = "{defuzz}"
[inputs.x]
range = [0, 1]
terms = {{ a = {{ kind = "tri", a = 0, b = 0, c = 1 }} }}
[outputs.out]
range = [0, 1]
[outputs.out.terms]
t = {term}
[rules]
list = ["if x is a then out is t"]
"""
    _, issues = check_text(text, "f.toml")
    errs = [f"{i.path}: {i.message}" for i in issues if i.severity == "error"]
    assert errs == [message]


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("resolution = 100.5", "outputs.out.resolution: expected an integer, got the number 100.5"),
        ("defuzzification = 3", "outputs.out.defuzzification: expected a string, got the number 3"),
    ],
)
def test_per_output_method_types(line, message):
    """An output's own methods have the types of the [methods] keys."""
    text = f"""
[inputs.x]
range = [0, 1]
terms = {{ a = {{ kind = "tri", a = 0, b = 0, c = 1 }} }}
[outputs.out]
range = [0, 1]
{line}
terms = {{ t = {{ kind = "tri", a = 0, b = 1, c = 1 }} }}
[rules]
list = ["if x is a then out is t"]
"""
    _, issues = check_text(text, "f.toml")
    errs = [f"{i.path}: {i.message}" for i in issues if i.severity == "error"]
    assert errs == [message]


@st.composite
def _new_kind_rulebases(draw):
    """Random rule bases with pwl inputs, singleton / constant / linear outputs and random
    per-output methods (valid or not: the round trip must hold anyway)."""
    names = draw(st.lists(_ident, min_size=3, max_size=5, unique=True))
    inputs = []
    for name in names[:-2]:
        lo = draw(_num)
        terms = []
        for t in draw(st.lists(_ident, min_size=1, max_size=3, unique=True)):
            pts = draw(st.lists(st.tuples(_num, st.floats(0, 1).map(lambda v: round(v, 4)))))
            terms.append(Term(t, "pwl", {}, points=tuple(pts)))
        inputs.append(Variable(name, (lo, lo + 1.0), "", tuple(terms)))
    outputs = []
    for name in names[-2:]:
        terms = []
        for t in draw(st.lists(_ident, min_size=1, max_size=3, unique=True)):
            kind = draw(st.sampled_from(["singleton", "constant", "linear"]))
            if kind == "linear":
                coefs = tuple(draw(_num) for _ in range(len(inputs) + 1))
                terms.append(Term(t, kind, {}, coefficients=coefs))
            else:
                terms.append(Term(t, kind, {"value": draw(_num)}))
        outputs.append(
            Variable(
                name,
                (-1.0, 1.0),
                "",
                tuple(terms),
                default=draw(st.one_of(st.none(), st.just(0.0))),
                aggregation=draw(st.sampled_from([None, "sum", "probor"])),
                defuzzification=draw(st.sampled_from([None, "wtaver", "wtsum", "centroid"])),
                resolution=draw(st.sampled_from([None, 3, 501])),
            )
        )
    rules = tuple(
        Rule(
            Is(inputs[0].name, inputs[0].term_names[0]),
            ((o.name, draw(st.sampled_from(o.term_names))),),
        )
        for o in outputs
    )
    return RuleBase("random", tuple(inputs), tuple(outputs), rules)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rb=_new_kind_rulebases())
def test_round_trip_random_rulebases_with_new_kinds(rb):
    """Property: dumps -> loads gives back rule bases with pwl points, singletons, constants,
    linear coefficients and per-output methods, exactly."""
    back, _ = check_text(dumps_rulebase(rb), "<t>")
    assert back == rb
