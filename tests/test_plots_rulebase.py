"""Rule-base figures: what each figure holds, checked against the rule base it draws."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import SpecError
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.plots.rulebase import (
    linear_formula,
    linear_z_range,
    plot_rule_table,
    plot_surface,
    plot_variables,
    save_rulebase_plots,
)
from fuzzytune.rulebase.model import Is, Rule, RuleBase, Term, Variable

ROOT = Path(__file__).resolve().parents[1]
PAPER = load_rulebase(ROOT / "rulebases" / "vergence-paper.toml")
FAN = load_rulebase(ROOT / "rulebases" / "fan-mixed.toml")


def test_plot_variables_one_panel_per_variable():
    """One axes per variable, one line per term, curves equal to the MF formulas."""
    fig = plot_variables(PAPER)
    axes = fig.axes
    assert len(axes) == 3
    assert [len(ax.lines) for ax in axes] == [5, 5, 5 + 1]  # +1: the default's marker
    x, y = axes[0].lines[2].get_data()
    p = PAPER.variable("zncc").term("average").params
    assert np.allclose(y, np.exp(-((x - p["mean"]) ** 2) / (2 * p["sigma"] ** 2)))
    assert axes[1].get_xlim() == (0.0, 4.0)
    assert axes[2].get_xlabel() == "step [deg]"


def test_plot_surface_matches_the_engine():
    """The surface's values are the engine's outputs on the grid."""
    fig = plot_surface(PAPER, n=11)
    ax = fig.axes[0]
    (poly,) = ax.collections
    assert ax.get_xlabel() == "zncc" and ax.get_ylabel() == "depth [m]"
    zs = np.linspace(0, 1, 11)
    ds = np.linspace(0, 4, 11)
    eng = FastEngine(PAPER)
    want = eng.evaluate_array(np.array([[z, d] for d in ds for z in zs]))[:, 0]
    # The colour array of the surface is one value per grid cell (mean of its corners).
    grid = want.reshape(11, 11)
    cells = (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:]) / 4
    assert np.allclose(np.sort(poly.get_array().ravel()), np.sort(cells.ravel()), atol=1e-9)


def test_plot_surface_with_another_engine_and_fixed_inputs():
    """An engine with other methods and a fixed third input are used as given."""
    rb = load_rulebase(ROOT / "rulebases" / "vergence-sentences.toml")
    eng = FastEngine(rb, aggregation="max")
    fig = plot_surface(rb, x="depth", output="speed", engine=eng, n=9)
    assert "speed" in fig.axes[0].get_title()
    fig = plot_surface(rb, x="zncc", y=None, output="step", n=9, fixed={"depth": 1.0})
    assert fig.axes[0].get_ylabel() == "depth [m]"


def test_plot_surface_one_input_is_a_curve():
    """With one input the surface is a curve equal to the engine's output."""
    rb = load_rulebase(ROOT / "tests" / "data" / "rulebases" / "tiny.toml")
    rules = (Rule(Is("x", "low"), (("out", "neg"),)), Rule(Is("x", "high"), (("out", "pos"),)))
    one = rb.replace(inputs=rb.inputs[:1], rules=rules)
    fig = plot_surface(one, n=21)
    x, y = fig.axes[0].lines[0].get_data()
    assert np.allclose(y, FastEngine(one).evaluate_array(x[:, None])[:, 0])


def test_plot_surface_bad_names():
    """Unknown inputs or outputs are SpecErrors naming the known ones."""
    with pytest.raises(SpecError, match="'dept' is not an input"):
        plot_surface(PAPER, x="dept")
    with pytest.raises(SpecError, match="outputs: step"):
        plot_surface(PAPER, output="angle")
    with pytest.raises(SpecError, match="cannot fix 'q'"):
        plot_surface(PAPER, fixed={"q": 1.0})


def test_plot_rule_table_is_table_i():
    """The grid's texts are Table I: rows depth, columns ZNCC."""
    fig = plot_rule_table(PAPER)
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts]
    assert texts[:5] == ["DM", "DM", "D", "D", "Z"]
    assert texts[15:20] == ["VM", "V", "V", "V", "Z"]
    assert [t.get_text() for t in ax.get_yticklabels()] == [
        "very_near",
        "near",
        "average",
        "far",
        "very_far",
    ]
    assert ax.get_ylabel() == "depth" and ax.get_xlabel() == "zncc"
    # Colours follow the output terms' centroids: DM (plus) warmer than VM (minus).
    img = ax.images[0].get_array()
    assert img[0, 0] > 10 and img[4, 0] < -10 and abs(img[0, 4]) < 1e-9


def test_plot_rule_table_one_input_and_other_rules():
    """A one-input table fills one column; rules that do not fit are counted."""
    fig = plot_rule_table(FAN)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.texts] == ["off", "low", "high"]
    assert "2 other rule(s) not shown" in ax.get_title()


def test_save_rulebase_plots(tmp_path):
    """save_rulebase_plots writes PNGs for every output."""
    rb = load_rulebase(ROOT / "rulebases" / "vergence-sentences.toml")
    paths = save_rulebase_plots(rb, tmp_path / "new")
    assert [p.name for p in paths] == [
        "variables.png",
        "surface-step.png",
        "surface-speed.png",
        "rule-table-step.png",
        "rule-table-speed.png",
    ]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_plot_rule_table_sentence_only_lists_every_rule():
    """A rule file whose rules fit no grid (or-sentences) gets its rules listed, not an empty
    grid: one text per rule, the formatted sentence, coloured by the output term."""
    from fuzzytune.rulebase.grammar import format_rule

    rb = load_rulebase(ROOT / "rulebases" / "tipping-tri.toml")
    fig = plot_rule_table(rb)
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts]
    assert texts == [format_rule(r) for r in rb.rules]
    assert not ax.images, "no empty grid"
    assert "as written" in ax.get_title()
    # colours: the rule concluding the lowest term is bluer than the highest's
    out = rb.outputs[0]
    faces = [t.get_bbox_patch().get_facecolor() for t in ax.texts]
    concl = [r.consequents[0][1] for r in rb.rules]
    lo_term, hi_term = out.term_names[0], out.term_names[-1]
    if lo_term in concl and hi_term in concl:
        lo_face, hi_face = faces[concl.index(lo_term)], faces[concl.index(hi_term)]
        assert lo_face[2] > hi_face[2] and lo_face[0] < hi_face[0]  # blue low, red high


def test_plot_surface_colour_scale_is_the_output_range_and_title_is_given():
    """Surfaces before/after tuning share a colour scale (the output's range) and say which."""
    lo, hi = PAPER.variable("step").range
    fig = plot_surface(PAPER, n=9, title="after tuning")
    (poly,) = fig.axes[0].collections
    assert (poly.norm.vmin, poly.norm.vmax) == (lo, hi)
    assert fig.axes[0].get_title().startswith("after tuning: step")


# -- issue 20: every term kind is drawn as what it is ---------------------------------------

DATA = ROOT / "tests" / "data" / "rulebases"
SUGENO3 = load_rulebase(DATA / "sugeno3.toml")
COGS = load_rulebase(DATA / "singleton_cogs.toml")
PWL = load_rulebase(DATA / "pwl.toml")


def test_pwl_terms_are_drawn_as_their_polyline():
    """A pwl line goes through its points inside the range (the vertical step at x = 5 is
    two vertices), starts and ends at the range ends with the end degrees."""
    ax = plot_variables(PWL).axes[0]
    x, y = ax.lines[2].get_data()  # right: (5, 0), (5, 0.7), (8, 1), (12, 1) over [0, 10]
    assert list(x) == [0.0, 5.0, 5.0, 8.0, 10.0]
    assert list(y) == [0.0, 0.0, 0.7, 1.0, 1.0]
    x, y = ax.lines[1].get_data()  # bumpy: plateau at 0.6
    assert list(zip(x, y)) == [(0.0, 0.0), (2, 0), (3, 0.6), (4, 0.6), (5, 1), (7, 0), (10.0, 0.0)]


def test_pwl_polyline_with_points_outside_and_a_step_at_the_range_end():
    """Points beyond the range: the line starts at the interpolated degree at the range end;
    a step exactly at the end is drawn."""
    t = Term("w", "pwl", {}, points=((-1.0, 0.0), (1.0, 1.0), (2.0, 1.0), (2.0, 0.2)))
    v = Variable("v", (0.0, 2.0), terms=(t,))
    ax = plot_variables(
        RuleBase("r", (v,), PWL.outputs, (Rule(Is("v", "w"), (("out", "up"),)),))
    ).axes[0]
    x, y = ax.lines[0].get_data()
    assert list(x) == [0.0, 1.0, 2.0, 2.0]
    assert list(y) == [0.5, 1.0, 1.0, 0.2]


def test_singletons_are_stems_of_height_one():
    """Each singleton: a vertical line from 0 to 1 at its value (and a marker on top)."""
    ax = plot_variables(COGS).axes[2]
    values = [t.params["value"] for t in COGS.variable("valve").terms]
    stems = [ln for ln in ax.lines if len(ln.get_xdata()) == 2 and ln.get_linestyle() != ":"]
    assert [tuple(ln.get_xdata()) for ln in stems] == [(v, v) for v in values]
    assert all(tuple(ln.get_ydata()) == (0.0, 1.0) for ln in stems)
    assert ax.get_ylabel() == "membership"


def test_sugeno_output_constants_and_linear_z_ranges():
    """Constants: dashed stems at the value; linear terms: a bar over the z they take in the
    input box (brute force over the box corners), their formula in the legend."""
    ax = plot_variables(SUGENO3).axes[3]
    assert ax.get_ylabel() == "rule outputs"
    power = SUGENO3.variable("power")
    off = ax.lines[0]
    assert tuple(off.get_xdata()) == (0.0, 0.0) and off.get_linestyle() == "--"
    bars = [ln for ln in ax.lines if ln.get_linewidth() == 4.0]
    corners = np.array(np.meshgrid(*[v.range for v in SUGENO3.inputs])).reshape(3, -1).T
    for bar, term in zip(bars, power.terms[1:]):
        z = corners @ np.array(term.coefficients[:-1]) + term.coefficients[-1]
        assert tuple(bar.get_xdata()) == pytest.approx((z.min(), z.max()))
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[0] == "low: z = -2 error - 5 rate - 0.2 outside + 20"


def test_linear_formula_and_z_range():
    """Formula text: unit coefficients without a number, zeros left out, the constant last."""
    a, b = Variable("a", (0.0, 1.0)), Variable("b", (-1.0, 1.0))
    t = Term("l", "linear", {}, coefficients=(1.0, -1.0, 0.0))
    assert linear_formula(t, (a, b)) == "z = a - b"
    assert linear_formula(t.replace(coefficients=(0.0, 0.0, -2.5)), (a, b)) == "z = -2.5"
    assert linear_formula(t.replace(coefficients=(-3.0, 0.0, 1.0)), (a, b)) == "z = -3 a + 1"
    assert linear_z_range(t, (a, b)) == (-1.0, 2.0)


def test_rule_table_colours_use_the_values_of_sugeno_and_singleton_terms():
    """Cells of a singleton output are coloured by the singleton values."""
    fig = plot_rule_table(COGS)
    img = fig.axes[0].images[0].get_array()
    assert img[0, 0] == 0.0 and img[2, 1] == 100.0 and img[1, 1] == 50.0
    fig = plot_rule_table(SUGENO3)  # sentences over three inputs: the list form
    assert "rules for power" in fig.axes[0].get_title()


def test_every_new_fixture_plots_its_variables():
    """plot_variables draws every fixture of issue 20 (the surface needs the engine)."""
    for name in ("sugeno3", "singleton_cogs", "pwl", "per_output_methods", "six_inputs"):
        rb = load_rulebase(DATA / f"{name}.toml")
        assert len(plot_variables(rb).axes) == len(rb.inputs) + len(rb.outputs)


def test_surface_title_names_the_outputs_own_methods():
    """An output with its own methods: the surface's title names them, not the rule base's."""
    rb = load_rulebase(DATA / "per_output_methods.toml")
    fig = plot_surface(rb, output="turn", n=5)
    assert "turn (sum, bisector)" in fig.axes[0].get_title()


@pytest.mark.parametrize("rb", [SUGENO3, COGS, PWL], ids=["sugeno", "singleton", "pwl"])
def test_surface_of_every_output_type_is_the_engines(rb):
    """The surface of a Takagi-Sugeno, singleton or pwl rule base holds the engine's outputs
    on the grid (the other inputs at mid-range) and names the output type's methods."""
    n = 7
    fig = plot_surface(rb, n=n)
    ax = fig.axes[0]
    (poly,) = ax.collections
    a, b = rb.inputs[0], rb.inputs[1]
    xs, ys = np.linspace(*a.range, n), np.linspace(*b.range, n)
    mids = [0.5 * (v.range[0] + v.range[1]) for v in rb.inputs[2:]]
    X = np.array([[x, y, *mids] for y in ys for x in xs])
    grid = FastEngine(rb).evaluate_array(X)[:, 0].reshape(n, n)
    cells = (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:]) / 4
    assert np.allclose(np.sort(poly.get_array().ravel()), np.sort(cells.ravel()), atol=1e-9)
    if rb is SUGENO3:
        assert "power (Takagi-Sugeno, wtaver)" in ax.get_title()


def test_an_output_without_default_is_drawn_with_gaps_where_no_rule_fires(tmp_path):
    """fuzzylite's SimpleDimmer (imported as it is: no default) has no rule firing at the ends
    of its range: the surface is the engine's value where a rule fires and a gap (nan) where
    none does, said in the title, instead of an error; every picture is written."""
    from fuzzytune.formats.fll import load_fll

    rb = load_fll(
        ROOT / "tests" / "data" / "corpus" / "fuzzylite-6.0" / "mamdani" / "SimpleDimmer.fll"
    )
    assert rb.outputs[0].default is None
    fig = plot_surface(rb, n=101)
    x, y = fig.axes[0].lines[0].get_data()
    inside = (x > 0.02) & (x < 0.98)
    assert np.isnan(y[[0, -1]]).all() and not np.isnan(y[inside]).any()
    assert np.allclose(y[inside], FastEngine(rb).evaluate_array(x[inside][:, None])[:, 0])
    assert "gaps: no rule fires" in fig.axes[0].get_title()
    assert len(save_rulebase_plots(rb, tmp_path)) == 3
