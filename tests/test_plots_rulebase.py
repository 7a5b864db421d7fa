"""Rule-base figures: what each figure holds, checked against the rule base it draws."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import SpecError
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.plots.rulebase import (
    plot_rule_table,
    plot_surface,
    plot_variables,
    save_rulebase_plots,
)
from fuzzytune.spec.model import Is, Rule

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
    from fuzzytune.spec.grammar import format_rule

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
