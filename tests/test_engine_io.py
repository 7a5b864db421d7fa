"""Input and output forms of the engine, the explanation, and the bundled rule files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _systems import dense_reference, paper_like, tri_system

import fuzzytune
from fuzzytune.engines.fast import Explanation, FastEngine, evaluate
from fuzzytune.errors import EngineError
from fuzzytune.formats.toml import load_rulebase

RULEBASES = Path(__file__).resolve().parents[1] / "rulebases"


def test_scalar_dict_gives_floats():
    """All-scalar mapping in -> dict of Python floats out."""
    out = FastEngine(paper_like()).evaluate({"zncc": 0.4, "depth": np.float64(1.2)})
    assert set(out) == {"step"} and type(out["step"]) is float


def test_arrays_broadcast_and_match_rows():
    """Arrays (with scalars broadcast) give (n,) arrays equal to row-by-row evaluation."""
    engine = FastEngine(paper_like())
    z = np.linspace(0, 1, 7)
    out = engine.evaluate({"zncc": z, "depth": 2.5})
    assert out["step"].shape == (7,)
    for i, zi in enumerate(z):
        assert out["step"][i] == pytest.approx(engine.evaluate({"zncc": zi, "depth": 2.5})["step"])


def test_two_d_array_and_hot_path_agree():
    """A 2-D (n, k) array in rb.input_names order; evaluate_array returns (n, m)."""
    engine = FastEngine(paper_like())
    x = np.column_stack([np.linspace(0, 1, 9), np.linspace(0, 4, 9)])
    y = engine.evaluate_array(x)
    assert y.shape == (9, 1)
    np.testing.assert_array_equal(engine.evaluate(x)["step"], y[:, 0])
    np.testing.assert_array_equal(
        engine.evaluate_array(x.astype(np.float32))[:, 0].dtype, np.float64
    )


def test_dataframe_in_dataframe_out():
    """A DataFrame (extra columns ignored) gives a DataFrame with the same index."""
    df = pd.DataFrame({"depth": [1.0, 3.0], "zncc": [0.2, 0.9], "note": ["a", "b"]}, index=[10, 11])
    out = FastEngine(paper_like()).evaluate(df)
    assert isinstance(out, pd.DataFrame)
    assert list(out.columns) == ["step"] and list(out.index) == [10, 11]
    expected = FastEngine(paper_like()).evaluate({"zncc": 0.2, "depth": 1.0})["step"]
    assert out.loc[10, "step"] == pytest.approx(expected)


def test_large_batch_chunks_consistently():
    """Batches larger than one chunk give the same values as small ones (all modes)."""
    rng = np.random.default_rng(0)
    x = rng.uniform([0, 0], [1, 4], (9000, 2))
    for agg, defuzz in [("sum", "centroid"), ("max", "bisector"), ("probor", "mom")]:
        engine = FastEngine(paper_like(aggregation=agg, defuzzification=defuzz))
        big = engine.evaluate_array(x)
        np.testing.assert_allclose(big[-50:], engine.evaluate_array(x[-50:]), atol=1e-12)


@pytest.mark.parametrize(
    ("inputs", "message"),
    [
        ({"zncc": 0.4}, "missing input"),
        ({"zncc": 0.4, "depth": 1.0, "dept": 2.0}, "unknown input.*dept"),
        ({"zncc": [[0.4]], "depth": 1.0}, "scalar or 1-D"),
        ({"zncc": "high", "depth": 1.0}, "'zncc' must be numeric"),
        ({"zncc": "0.4", "depth": 1.0}, "'zncc' must be numeric"),  # no silent str -> float
        ({"zncc": None, "depth": 1.0}, "'zncc' must be numeric"),
        ({"zncc": [0.4, None], "depth": 1.0}, "'zncc' must be numeric"),
        ({"zncc": [0.1, 0.2], "depth": [1.0, 2.0, 3.0]}, "different lengths"),
        (np.zeros(2), r"shape \(n, 2\)"),
        (np.zeros((3, 3)), r"shape \(n, 2\)"),
        (pd.DataFrame({"zncc": [0.1]}), "lacks input column"),
        ("zncc=0.4", "must be a mapping"),
    ],
)
def test_bad_input_forms(inputs, message):
    """Bad input forms raise one clear EngineError."""
    with pytest.raises(EngineError, match=message):
        FastEngine(paper_like()).evaluate(inputs)


@pytest.mark.parametrize("x", ["abc", [["a", "b"]], object()])
def test_hot_path_refuses_non_numbers(x):
    """evaluate_array on something that is not numbers is an EngineError, not a ValueError."""
    with pytest.raises(EngineError, match=r"numeric array of shape \(n, 2\)"):
        FastEngine(paper_like()).evaluate_array(x)


@pytest.mark.parametrize(
    "value",
    [
        True,
        np.bool_(False),
        "0.5",
        np.str_("0.5"),
        np.array(["0.5", "0.7"]),
        np.array([0.5, 0.7], dtype=object),
        np.array([True, False]),
        [0.5, "0.7"],
        None,
        1 + 2j,
    ],
    ids=repr,
)
def test_booleans_strings_and_objects_are_refused_naming_the_input(value):
    """Issue 21: True is not a disparity and "0.5" is not a number: one line naming the
    input, through every entry point (mapping, step, 2-D array, DataFrame)."""
    engine = FastEngine(paper_like())
    with pytest.raises(EngineError, match=r"input 'depth' must be numeric") as err:
        engine.evaluate({"zncc": 0.4, "depth": value})
    assert "\n" not in str(err.value)
    if np.ndim(value) == 0:
        with pytest.raises(EngineError, match=r"input 'depth' must be numeric"):
            engine.step(zncc=0.4, depth=value)
    column = np.broadcast_to(np.asarray(value, dtype=object), (2,))
    frame = pd.DataFrame({"zncc": [0.4, 0.5], "depth": column})
    with pytest.raises(EngineError, match=r"column 'depth' must be numeric"):
        engine.evaluate(frame)


@pytest.mark.parametrize(
    "x",
    [
        np.array([["0.4", "1.2"]]),
        np.array([[0.4, 1.2]], dtype=object),
        np.array([[True, False]]),
        [["0.4", "1.2"]],
    ],
    ids=["str", "object", "bool", "list-of-str"],
)
def test_arrays_of_numeric_strings_objects_and_booleans_are_refused(x):
    engine = FastEngine(paper_like())
    for call in (engine.evaluate_array, engine.evaluate):
        with pytest.raises(EngineError, match=r"strings, booleans and objects are not inputs"):
            call(x)


def test_numpy_numbers_are_inputs():
    engine = FastEngine(paper_like())
    want = engine.evaluate({"zncc": 0.4, "depth": 1.0})["step"]
    for z, d in ((np.float64(0.4), np.int64(1)), (np.float32(0.4), np.uint8(1))):
        assert engine.evaluate({"zncc": z, "depth": d})["step"] == pytest.approx(want, abs=1e-6)
        assert engine.step(zncc=z, depth=d) == pytest.approx(want, abs=1e-6)
    x = np.array([[0.4, 1]], dtype=np.float32)
    assert engine.evaluate_array(x)[0, 0] == pytest.approx(want, abs=1e-6)


def test_explanation_shapes_and_meaning():
    """explain=True returns firing (n, rules), the universe (r,) and the aggregate (n, r)."""
    rb = paper_like()
    out, ex = FastEngine(rb).evaluate({"zncc": [0.1, 0.95], "depth": [0.2, 3.9]}, explain=True)
    assert isinstance(ex, Explanation)
    assert ex.firing.shape == (2, 25)
    assert ex.universe["step"].shape == (rb.methods.resolution,)
    assert ex.aggregate["step"].shape == (2, rb.methods.resolution)
    assert ex.fired(0)[0][0] == "rules.table[0][0]"  # very near, very low -> diverge much
    u, agg = ex.universe["step"], ex.aggregate["step"]
    # the centroid of the sampled aggregate is the output, to the sampling error
    dx = np.diff(u)
    area = (0.5 * dx * (agg[:, :-1] + agg[:, 1:])).sum(axis=1)
    mom = (
        dx * (u[:-1] * (2 * agg[:, :-1] + agg[:, 1:]) + u[1:] * (agg[:, :-1] + 2 * agg[:, 1:]))
    ).sum(axis=1) / 6
    np.testing.assert_allclose(mom / area, out["step"], atol=1e-3)


def test_convenience_and_package_export():
    """fuzzytune.evaluate is the one-shot engine (the one engine choice), with overrides."""
    from fuzzytune.engines import choice

    rb = tri_system()
    assert fuzzytune.evaluate is choice.evaluate
    assert choice.evaluate(rb, {"x": 4.0, "y": 0.3}) == evaluate(rb, {"x": 4.0, "y": 0.3})
    a = evaluate(rb, {"x": 4.0, "y": 0.3}, aggregation="sum", defuzzification="bisector")
    b = FastEngine(rb, aggregation="sum", defuzzification="bisector").evaluate({"x": 4.0, "y": 0.3})
    assert a == b


def test_memberships_in_unit_interval_and_match_mf_kinds():
    """Vectorized term blocks equal fuzzytune.rulebase.mf_kinds.evaluate_mf."""
    from fuzzytune.rulebase.mf_kinds import evaluate_mf

    rb = tri_system()
    x = np.column_stack([np.linspace(0, 10, 101), np.linspace(-1, 1, 101)])
    m = FastEngine(rb).memberships(x)
    for var_i, var in enumerate(rb.inputs):
        for t in var.terms:
            np.testing.assert_allclose(
                m[(var.name, t.name)], evaluate_mf(t.kind, t.params, x[:, var_i]), atol=1e-15
            )


def test_bundled_paper_rulebase_within_1e3_deg_of_fine_reference():
    """rulebases/vergence-paper.toml: <= 1e-3 deg against a 0.0005-deg brute-force grid."""
    rb = load_rulebase(RULEBASES / "vergence-paper.toml")
    rng = np.random.default_rng(42)
    x = np.concatenate([rng.uniform([0, 0], [1, 4], (20, 2)), [[0, 0], [1, 4], [0.5, 2.0]]])
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    ref = np.array([dense_reference(rb, {"zncc": a, "depth": b}, 0.0005)["step"] for a, b in x])
    assert np.abs(ours - ref).max() <= 1e-3


@pytest.mark.parametrize(
    "path", sorted(p.name for p in RULEBASES.glob("*.toml") if ".tune." not in p.name)
)
def test_every_bundled_rulebase_evaluates(path):
    """Every bundled rule file evaluates to finite outputs inside their ranges."""
    rb = load_rulebase(RULEBASES / path)
    rng = np.random.default_rng(1)
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    y = FastEngine(rb).evaluate_array(rng.uniform(lo, hi, (200, len(lo))))
    for o, var in enumerate(rb.outputs):
        assert np.isfinite(y[:, o]).all()
        assert (y[:, o] >= var.range[0] - 1e-9).all() and (y[:, o] <= var.range[1] + 1e-9).all()


def test_400_rule_system_matches_brute_force():
    """A 400-rule grid system (the benchmark's largest) evaluates like the brute force."""
    from _systems import many_rules

    rb = many_rules(400)
    x = np.array([[0.13, 0.7], [0.5, 2.0], [0.91, 3.6]])
    ours = FastEngine(rb).evaluate_array(x)[:, 0]
    ref = [dense_reference(rb, {"zncc": a, "depth": b}, 0.001)["step"] for a, b in x]
    np.testing.assert_allclose(ours, ref, atol=1e-4)
