"""The frozen-controller runtime and artifact format, checked against hand-built artifacts and
closed-form functions (no rule engine needed)."""

from __future__ import annotations

import base64
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzytune import frozen
from fuzzytune.errors import EngineError, ExportError
from fuzzytune.export.freeze import Axis, build_table, freeze_function

# --------------------------------------------------------------------------- helpers


def hand_artifact(knots, values, *, golden_inputs, out_of_range="clip", names=None, outputs=None):
    """Write an artifact by hand from the format spec (independent of the writer)."""
    knots = [np.asarray(k, dtype=float) for k in knots]
    values = np.asarray(values, dtype=float)
    if values.ndim == len(knots):
        values = values[..., None]
    names = names or [f"x{i}" for i in range(len(knots))]
    outputs = outputs or [f"y{j}" for j in range(values.shape[-1])]
    G = np.asarray(golden_inputs, dtype=float)
    # Golden table values computed here with an independent loop-based multilinear formula.
    G_table = np.array([naive_multilinear(knots, values, g) for g in G])
    content = {
        "name": "hand",
        "inputs": [
            {"name": n, "unit": "1", "range": [float(k[0]), float(k[-1])], "knots": k.tolist()}
            for n, k in zip(names, knots)
        ],
        "outputs": [{"name": o, "unit": "deg", "range": [-100.0, 100.0]} for o in outputs],
        "interpolation": "multilinear",
        "out_of_range": out_of_range,
        "table": {
            "shape": list(values.shape),
            "dtype": "<f8",
            "order": "C",
            "encoding": "base64",
            "data": base64.b64encode(values.astype("<f8").tobytes()).decode(),
        },
        "accuracy": {"max_error": 0.0, "bound": 0.05},
        "golden": {"inputs": G.tolist(), "table": G_table.tolist(), "engine": G_table.tolist()},
        "rulebase": None,
        "provenance": {},
    }
    return {
        "format": "fuzzytune-frozen-controller",
        "version": 1,
        "content_sha256": frozen.content_sha256(content),
        "content": content,
    }


def naive_multilinear(knots, values, x):
    """Multilinear interpolation by the textbook sum over cell corners (test oracle)."""
    k = len(knots)
    idx, frac = [], []
    for a in range(k):
        v = min(max(float(x[a]), knots[a][0]), knots[a][-1])
        i = 0
        while i < len(knots[a]) - 2 and knots[a][i + 1] <= v:
            i += 1
        idx.append(i)
        frac.append((v - knots[a][i]) / (knots[a][i + 1] - knots[a][i]))
    out = np.zeros(values.shape[-1])
    for corner in range(2**k):
        w = 1.0
        at = []
        for a in range(k):
            bit = (corner >> a) & 1
            w *= frac[a] if bit else 1 - frac[a]
            at.append(idx[a] + bit)
        out += w * values[tuple(at)]
    return out


def write(tmp_path, doc, name="c.json"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def smooth2(X):
    """A vergence-like surface: +-22.5 deg, steep in the first input."""
    x, y = X[:, 0], X[:, 1]
    return (22.5 * np.tanh(8 * (x - 0.5)) * np.exp(-((y - 2.0) ** 2) / 2.0))[:, None]


AXES2 = [Axis("zncc", (0.0, 1.0), "1"), Axis("depth", (0.0, 4.0), "m")]
OUT1 = [Axis("step", (-22.5, 22.5), "deg")]


@pytest.fixture(scope="module")
def smooth_artifact(tmp_path_factory):
    path = tmp_path_factory.mktemp("frozen") / "smooth.json"
    result = freeze_function(
        smooth2, path, name="smooth", inputs=AXES2, outputs=OUT1, max_error=0.05, seed=3
    )
    return path, result


def one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg
    return msg


# --------------------------------------------------------------------------- interpolation


def test_hand_computed_bilinear_cell(tmp_path):
    """A 2 x 2 table gives the hand-computed bilinear value inside the cell."""
    doc = hand_artifact(
        [[0.0, 2.0], [0.0, 1.0]], [[0.0, 10.0], [20.0, 40.0]], golden_inputs=[[1.0, 0.5]]
    )
    ctrl = frozen.load(write(tmp_path, doc))
    # (x, y) = (0.5, 0.25): tx = 0.25, ty = 0.25
    # (1-tx)(1-ty)*0 + (1-tx)ty*10 + tx(1-ty)*20 + tx ty*40 = 1.875 + 3.75 + 2.5 = 8.125
    assert ctrl.step(x0=0.5, x1=0.25) == pytest.approx(8.125, abs=1e-12)
    assert ctrl.evaluate_point([0.5, 0.25]) == pytest.approx((8.125,), abs=1e-12)
    assert ctrl.evaluate([[0.5, 0.25]])[0, 0] == pytest.approx(8.125, abs=1e-12)
    assert ctrl.step(x0=2.0, x1=1.0) == pytest.approx(40.0, abs=1e-12)


def test_multilinear_functions_are_reproduced_exactly_on_any_grid():
    """Multilinear interpolation reproduces a multilinear function on a non-uniform 3-D grid."""
    rng = np.random.default_rng(1)
    knots = [np.sort(rng.random(7)) * 3 - 1, np.array([0.0, 0.1, 0.5, 2.0]), np.linspace(-2, 2, 5)]

    def f(X):
        x, y, z = X.T
        return np.stack([1 + 2 * x - 3 * y + 4 * x * y * z - z, x * y - 0.5 * x * z], axis=1)

    mesh = np.stack(np.meshgrid(*knots, indexing="ij"), axis=-1)
    values = f(mesh.reshape(-1, 3)).reshape(mesh.shape[:-1] + (2,))
    lo = np.array([k[0] for k in knots])
    hi = np.array([k[-1] for k in knots])
    X = lo + (hi - lo) * rng.random((500, 3))
    np.testing.assert_allclose(frozen.interpolate(knots, values, X), f(X), atol=1e-12)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_scalar_batch_and_step_paths_agree(tmp_path, k):
    """step(), evaluate_point() and evaluate() give the same numbers, clipping included."""
    rng = np.random.default_rng(k)
    knots = [np.concatenate([[0.0], np.sort(rng.random(5)), [1.0]]) for _ in range(k - 1)]
    knots.insert(0, np.linspace(-1.0, 3.0, 9))  # one uniform axis
    shape = [len(kn) for kn in knots]
    values = rng.normal(size=shape)
    doc = hand_artifact(knots, values, golden_inputs=rng.random((4, k)))
    ctrl = frozen.load(write(tmp_path, doc))
    X = rng.uniform(-1.5, 3.5, size=(300, k))
    batch = ctrl.evaluate(X)[:, 0]
    scalar = np.array([ctrl.evaluate_point(row)[0] for row in X])
    steps = np.array([ctrl.step(**dict(zip(ctrl.input_names, row))) for row in X.tolist()])
    oracle = np.array([naive_multilinear(knots, values[..., None], row)[0] for row in X])
    np.testing.assert_allclose(batch, oracle, atol=1e-12)
    np.testing.assert_allclose(scalar, oracle, atol=1e-12)
    np.testing.assert_allclose(steps, oracle, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.01, 1.0), min_size=1, max_size=8),
    st.lists(st.floats(0.01, 1.0), min_size=1, max_size=8),
    st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=1, max_size=20),
    st.integers(0, 2**31 - 1),
)
def test_property_2d_paths_match_oracle(widths0, widths1, points, seed):
    """On any 2-D grid the specialised step() path equals the textbook formula."""
    knots = [np.concatenate([[-1.0], -1.0 + np.cumsum(w)]) for w in (widths0, widths1)]
    values = np.random.default_rng(seed).normal(size=(knots[0].size, knots[1].size, 1))
    doc = hand_artifact(knots, values, golden_inputs=[[0.0, 0.0]])
    ctrl = frozen.from_document(doc)
    for x, y in points:
        expected = naive_multilinear(knots, values, (x, y))[0]
        assert ctrl.step(x0=x, x1=y) == pytest.approx(expected, abs=1e-9)


# --------------------------------------------------------------------------- artifact round trip


def test_round_trip_error_bound_holds_on_fresh_points(smooth_artifact):
    """The stated error bound holds on fresh random points the writer never saw."""
    path, result = smooth_artifact
    ctrl = frozen.load(path)
    assert 0 < result.max_error <= 0.05
    assert ctrl.max_error == pytest.approx(result.max_error)
    X = np.random.default_rng(12345).random((20_000, 2)) * [1.0, 4.0]
    err = np.abs(ctrl.evaluate(X) - smooth2(X)).max()
    assert err <= 0.05
    assert ctrl.input_names == ("zncc", "depth")
    assert ctrl.output_names == ("step",)
    assert ctrl.input_ranges == {"zncc": (0.0, 1.0), "depth": (0.0, 4.0)}
    assert ctrl.meta["content_sha256"] == result.content_sha256
    assert ctrl.meta["accuracy"]["bound"] == 0.05
    assert ctrl.meta["provenance"]["fuzzytune_version"]


def test_golden_vectors_hold_the_function_values(smooth_artifact):
    """Stored golden engine outputs are the function's values at the golden inputs."""
    path, _ = smooth_artifact
    doc = json.loads(path.read_text())
    G = np.array(doc["content"]["golden"]["inputs"])
    np.testing.assert_allclose(np.array(doc["content"]["golden"]["engine"]), smooth2(G))
    assert len(G) >= 6  # four corners, the centre and the worst point at least


def test_hash_is_stable_through_parse_and_dump(smooth_artifact):
    """Parsing and re-serialising the content gives the same SHA-256."""
    path, result = smooth_artifact
    doc = json.loads(path.read_text())
    assert frozen.content_sha256(json.loads(json.dumps(doc["content"]))) == result.content_sha256
    assert doc["content_sha256"] == result.content_sha256


def test_one_input_controller(tmp_path):
    """A 1-D controller freezes, loads and steps."""
    path = tmp_path / "one.json"
    freeze_function(
        lambda X: np.sin(3 * X),
        path,
        name="one",
        inputs=[Axis("u", (0.0, 2.0))],
        outputs=[Axis("v", (-1.0, 1.0))],
        max_error=1e-3,
    )
    ctrl = frozen.load(path)
    u = np.linspace(0, 2, 1001)
    assert np.abs(ctrl.evaluate(u[:, None])[:, 0] - np.sin(3 * u)).max() <= 1e-3
    assert ctrl.step(u=0.3) == pytest.approx(math.sin(0.9), abs=1e-3)


def test_three_inputs_round_trip(tmp_path):
    """A smooth 3-input function freezes within its bound, checked on fresh random points."""
    path = tmp_path / "three.json"

    def f(X):
        return (np.sin(2 * X[:, 0]) * np.cos(X[:, 1]) + 0.5 * X[:, 2] ** 2)[:, None]

    axes = [Axis("a", (0.0, 2.0)), Axis("b", (-1.0, 1.0)), Axis("c", (0.0, 1.0))]
    result = freeze_function(
        f, path, name="three", inputs=axes, outputs=[Axis("y", (-2.0, 2.0))], max_error=0.01
    )
    ctrl = frozen.load(path)
    X = np.random.default_rng(99).random((5000, 3)) * [2, 2, 1] - [0, 1, 0]
    assert np.abs(ctrl.evaluate(X) - f(X)).max() <= 0.01
    assert result.max_error <= 0.01 and len(ctrl.table_shape) == 4
    assert ctrl.step(a=1.0, b=0.0, c=0.5) == pytest.approx(math.sin(2) + 0.125, abs=0.01)


def test_two_outputs_and_step_refuses(tmp_path):
    """With two outputs evaluate_point returns both and step() refuses in one line."""
    path = tmp_path / "two.json"

    def f(X):
        return np.stack([X[:, 0] + X[:, 1], X[:, 0] * X[:, 1]], axis=1)

    freeze_function(
        f,
        path,
        name="two",
        inputs=[Axis("a", (0.0, 1.0)), Axis("b", (0.0, 1.0))],
        outputs=[Axis("s", (0.0, 2.0)), Axis("p", (0.0, 1.0))],
    )
    ctrl = frozen.load(path)
    assert ctrl.evaluate_point([0.25, 0.5]) == pytest.approx((0.75, 0.125), abs=1e-12)
    with pytest.raises(EngineError) as err:
        ctrl.step(a=0.1, b=0.2)
    assert "evaluate_point" in one_line(err)


def test_refinement_concentrates_knots_where_the_function_bends():
    """Knots cluster where the function curves (the steep middle), not where it is flat."""
    table = build_table(smooth2, AXES2, 1, max_error=0.05, seed=0)
    kx = table.knots[0]
    middle = np.sum((kx > 0.4) & (kx < 0.6))
    edge = np.sum(kx < 0.2)
    assert middle > 2 * edge
    assert table.max_error <= 0.05


def test_discontinuous_function_is_refused():
    """A step function cannot be tabulated within the bound: one clear line, no table."""
    with pytest.raises(ExportError) as err:
        build_table(
            lambda X: (X[:, :1] > 0.3001) * 10.0,
            [Axis("x", (0.0, 1.0)), Axis("y", (0.0, 1.0))],
            1,
            max_error=0.05,
            max_table_points=20_000,
        )
    msg = one_line(err)
    assert "cannot reach max error" in msg


def test_size_limits_name_the_binding_limit_and_a_bound_that_fits():
    """A kink along the diagonal (it moves with the other input): the table limit and the
    check-point limit each give one line with the bound the last table reaches, and that
    bound is then accepted within the same limit."""
    from fuzzytune.errors import TableSizeError

    def f(X):
        return 10.0 * np.abs(X[:, :1] - X[:, 1:2])

    axes = [Axis("x", (0.0, 1.0)), Axis("y", (0.0, 1.0))]
    with pytest.raises(TableSizeError) as err:
        build_table(f, axes, 1, max_error=0.001, max_table_points=2_000, n_random=500)
    msg = one_line(err)
    assert "within 2000 table points" in msg and "a larger max_table_points" in msg
    assert "kinks" in msg and f"a bound of about {err.value.reachable_bound:g}" in msg
    assert math.prod(err.value.table_shape) <= 2_000
    table = build_table(
        f, axes, 1, max_error=err.value.reachable_bound, max_table_points=2_000, n_random=500
    )
    assert table.max_error <= err.value.reachable_bound
    with pytest.raises(TableSizeError) as err:
        build_table(
            f,
            axes,
            1,
            max_error=0.001,
            max_table_points=10**9,
            max_check_points=5_000,
            n_random=500,
        )
    msg = one_line(err)
    assert "within 5000 check points" in msg and "max_table_points" not in msg


def test_infinite_range_is_refused_with_a_hint():
    """An infinite input range asks for a finite table range instead of guessing."""
    with pytest.raises(ExportError) as err:
        build_table(smooth2, [Axis("zncc", (0, 1)), Axis("depth", (0, math.inf))], 1, max_error=1)
    assert "depth" in one_line(err) and "--range" in str(err.value)


# --------------------------------------------------------------------------- input policies


def test_clipping_is_counted_and_inf_saturates(smooth_artifact):
    """Out-of-range inputs (inf too) clip to the range edge and are counted per input."""
    ctrl = frozen.load(smooth_artifact[0])
    top = ctrl.step(zncc=0.3, depth=4.0)
    assert ctrl.clip_counts == {"zncc": 0, "depth": 0}
    assert ctrl.step(zncc=0.3, depth=math.inf) == top
    assert ctrl.step(zncc=0.3, depth=9.0) == top
    assert ctrl.step(zncc=-1.0, depth=2.0) == ctrl.step(zncc=0.0, depth=2.0)
    assert ctrl.clip_counts == {"zncc": 1, "depth": 2}
    ctrl.evaluate_point([0.5, -math.inf])
    ctrl.evaluate(np.array([[2.0, 5.0], [0.5, 1.0], [0.5, np.inf]]))
    assert ctrl.clip_counts == {"zncc": 2, "depth": 5}
    ctrl.reset_counts()
    assert ctrl.clip_counts == {"zncc": 0, "depth": 0}


def test_nan_is_refused_on_every_path(smooth_artifact):
    """NaN never produces a command: step, evaluate_point and evaluate all raise one line."""
    ctrl = frozen.load(smooth_artifact[0])
    for call in (
        lambda: ctrl.step(zncc=math.nan, depth=1.0),
        lambda: ctrl.step(zncc=0.5, depth=float("nan")),
        lambda: ctrl.evaluate_point([0.5, math.nan]),
        lambda: ctrl.evaluate(np.array([[0.5, 1.0], [np.nan, 1.0]])),
    ):
        with pytest.raises(EngineError) as err:
            call()
        assert "NaN" in one_line(err)
    assert ctrl.clip_counts == {"zncc": 0, "depth": 0}


def test_bad_names_and_values_are_refused(smooth_artifact):
    """Missing, unknown and non-numeric inputs raise EngineError naming them."""
    ctrl = frozen.load(smooth_artifact[0])
    with pytest.raises(EngineError, match="missing depth"):
        ctrl.step(zncc=0.5)
    with pytest.raises(EngineError, match="unknown dpth"):
        ctrl.step(zncc=0.5, dpth=1.0)
    with pytest.raises(EngineError, match="'depth' must be a number"):
        ctrl.step(zncc=0.5, depth="far")
    with pytest.raises(EngineError, match="shape"):
        ctrl.evaluate(np.zeros((3, 3)))
    with pytest.raises(EngineError, match="expected 2 input values"):
        ctrl.evaluate_point([0.5])


def test_error_policy_refuses_out_of_range(tmp_path):
    """Under out_of_range = "error" an out-of-range input raises instead of clipping."""
    doc = hand_artifact(
        [[0.0, 1.0], [0.0, 1.0]], [[0, 1], [2, 3]], golden_inputs=[[0.5, 0.5]], out_of_range="error"
    )
    ctrl = frozen.load(write(tmp_path, doc))
    assert ctrl.step(x0=1.0, x1=0.0) == 2.0
    for call in (
        lambda: ctrl.step(x0=1.5, x1=0.0),
        lambda: ctrl.evaluate_point([0.5, -0.1]),
        lambda: ctrl.evaluate([[0.5, math.inf]]),
    ):
        with pytest.raises(EngineError) as err:
            call()
        assert "outside its range" in one_line(err)


@pytest.mark.parametrize("policy", ["clip", "error"])
def test_three_input_step_refuses_bad_inputs_in_one_line(tmp_path, policy):
    """The specialised 3-input step(): NaN, names, non-numbers, range policy and clip counts."""
    knots = [[0.0, 0.5, 1.0], [0.0, 1.0], [-1.0, 0.0, 1.0]]
    values = np.arange(18.0).reshape(3, 2, 3)
    doc = hand_artifact(knots, values, golden_inputs=[[0.2, 0.3, 0.4]], out_of_range=policy)
    ctrl = frozen.load(write(tmp_path, doc))
    corner = naive_multilinear([np.asarray(k) for k in knots], values[..., None], [1, 0, -1])[0]
    assert ctrl.step(x0=1.0, x1=0.0, x2=-1.0) == corner == values[2, 0, 0]
    for call, text in (
        (lambda: ctrl.step(x0=0.5, x1=0.5, x2=math.nan), "NaN"),
        (lambda: ctrl.step(x0=0.5, x1=0.5), "missing x2"),
        (lambda: ctrl.step(x0=0.5, x1=0.5, x3=0.0), "unknown x3"),
        (lambda: ctrl.step(x0=0.5, x1=0.5, x2=0.0, x3=0.0), "unknown x3"),
        (lambda: ctrl.step(x0=0.5, x1="far", x2=0.0), "'x1' must be a number"),
    ):
        with pytest.raises(EngineError) as err:
            call()
        assert text in one_line(err)
    if policy == "error":
        with pytest.raises(EngineError) as err:
            ctrl.step(x0=0.5, x1=0.5, x2=math.inf)
        assert "outside its range" in one_line(err)
    else:
        assert ctrl.step(x0=0.5, x1=0.5, x2=math.inf) == ctrl.step(x0=0.5, x1=0.5, x2=1.0)
        assert ctrl.clip_counts == {"x0": 0, "x1": 0, "x2": 1}


# --------------------------------------------------------------------------- tampering


def _tamper_table(doc, fn):
    content = doc["content"]
    shape = content["table"]["shape"]
    values = np.frombuffer(base64.b64decode(content["table"]["data"]), "<f8").copy()
    fn(values.reshape(shape))
    content["table"]["data"] = base64.b64encode(values.tobytes()).decode()


def test_changed_table_value_is_refused(smooth_artifact, tmp_path):
    """Changing one table value breaks the content hash."""
    doc = json.loads(smooth_artifact[0].read_text())
    _tamper_table(doc, lambda v: v.__setitem__((5, 5, 0), v[5, 5, 0] + 0.5))
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert "SHA-256 mismatch" in one_line(err) and str(tmp_path) in str(err.value)


def test_changed_table_with_recomputed_hash_fails_golden_check(smooth_artifact, tmp_path):
    """A consistent-looking edit (hash recomputed) under a golden vector is still refused."""
    doc = json.loads(smooth_artifact[0].read_text())
    # Every table value near the golden corner (0, 0) moves: the corner's golden fails.
    _tamper_table(doc, lambda v: v.__setitem__((0, 0, 0), v[0, 0, 0] + 1.0))
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert "golden vector" in one_line(err) and "refusing to load" in str(err.value)


def test_changed_golden_vector_is_refused(smooth_artifact, tmp_path):
    """Changing a golden output breaks the hash; with the hash recomputed the check fails."""
    doc = json.loads(smooth_artifact[0].read_text())
    doc["content"]["golden"]["table"][2][0] += 0.01
    with pytest.raises(ExportError, match="SHA-256 mismatch"):
        frozen.load(write(tmp_path, doc))
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert "golden vector 2" in one_line(err)


def test_golden_engine_value_beyond_stated_error_is_refused(smooth_artifact, tmp_path):
    """A golden engine output farther from the table than the stated error is refused."""
    doc = json.loads(smooth_artifact[0].read_text())
    doc["content"]["golden"]["engine"][0][0] += 1.0
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert "stated max_error" in one_line(err)


@pytest.mark.parametrize("version", [4, 0, "1", None, 1.0, True, 2.0, 3.0])
def test_unknown_version_is_refused(smooth_artifact, tmp_path, version):
    """Any version but 1 (tables), 2 and 3 (rule bases) is refused in one line that says which
    versions this runtime reads."""
    doc = json.loads(smooth_artifact[0].read_text())
    doc["version"] = version
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert "unknown frozen-controller format version" in one_line(err)
    assert "reads version 1, 2, 3" in str(err.value)


def test_a_table_labelled_as_a_rule_base_is_refused(smooth_artifact, tmp_path):
    """Version 2 is the rule-base artifact: a table's content under it is one line, no guess."""
    doc = json.loads(smooth_artifact[0].read_text())
    doc["version"] = 2
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert "content: missing key(s) evaluator" in one_line(err)


def test_truncated_file_is_refused(smooth_artifact, tmp_path):
    """A truncated file is refused with the JSON position, not a traceback."""
    data = smooth_artifact[0].read_bytes()
    path = tmp_path / "cut.json"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ExportError) as err:
        frozen.load(path)
    assert "truncated or corrupted" in one_line(err) and "line" in str(err.value)


def test_wrong_hash_is_refused(smooth_artifact, tmp_path):
    """A stored hash that does not match the content is refused."""
    doc = json.loads(smooth_artifact[0].read_text())
    doc["content_sha256"] = "0" * 64
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert "SHA-256 mismatch" in one_line(err)


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d.update(format="something-else"), "not a fuzzytune frozen controller"),
        (lambda d: d.pop("content"), "missing key 'content'"),
        (lambda d: d.update(content_sha256=None), "content_sha256: expected a hex string"),
        (lambda d: d["content"]["inputs"][0]["knots"].reverse(), "knots must increase"),
        (lambda d: d["content"]["table"].update(shape=[3, 3, 1]), "table.data: expected"),
        (lambda d: d["content"].update(out_of_range="wrap"), "out_of_range: expected one of"),
        (lambda d: d["content"]["golden"].update(inputs=[[0.5]]), "golden.inputs[0]"),
        (lambda d: d["content"]["accuracy"].update(max_error=1.0), "max_error <= bound"),
    ],
)
def test_malformed_fields_are_refused_with_their_key_path(
    smooth_artifact, tmp_path, mutate, expected
):
    """A malformed field (hash recomputed, so validation itself is reached) names its key path."""
    doc = json.loads(smooth_artifact[0].read_text())
    mutate(doc)
    if isinstance(doc.get("content"), dict) and isinstance(doc.get("content_sha256"), str):
        doc["content_sha256"] = frozen.content_sha256(doc["content"])
    with pytest.raises(ExportError) as err:
        frozen.load(write(tmp_path, doc))
    assert expected in one_line(err)


def test_not_json_and_missing_file(tmp_path):
    """Garbage and a missing file are refused in one line naming the file."""
    bad = tmp_path / "bad.json"
    bad.write_bytes(b"\x00\x01 not json")
    with pytest.raises(ExportError) as err:
        frozen.load(bad)
    assert str(bad) in one_line(err)
    with pytest.raises(ExportError) as err:
        frozen.load(tmp_path / "absent.json")
    assert "cannot read" in one_line(err)
    with pytest.raises(ExportError, match="expected a JSON object"):
        frozen.loads("[1, 2]")


# --------------------------------------------------------------------------- numpy only


def test_runtime_imports_numpy_only(smooth_artifact):
    """fuzzytune.frozen loads and runs with scikit-fuzzy, scipy, tomlkit and pandas blocked."""
    script = textwrap.dedent(
        f"""
        import importlib.abc, sys
        BLOCKED = ("skfuzzy", "scipy", "tomlkit", "pandas", "matplotlib", "networkx", "cv2")

        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCKED:
                    raise ImportError("blocked: " + name)
                return None

        sys.meta_path.insert(0, Block())
        for name in BLOCKED:
            sys.modules[name] = None
        import fuzzytune.frozen as frozen
        ctrl = frozen.load({str(smooth_artifact[0])!r})
        print(ctrl.step(zncc=0.5, depth=1.0))
        ours = sorted(m for m in sys.modules if m.startswith("fuzzytune"))
        print(",".join(ours))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=60
    )
    value, modules = out.stdout.split()
    assert math.isfinite(float(value))
    assert modules.split(",") == ["fuzzytune", "fuzzytune.errors", "fuzzytune.frozen"]


def test_frozen_source_imports_only_numpy_and_stdlib():
    """The runtime's import statements name numpy, the standard library and errors only."""
    import ast

    tree = ast.parse(Path(frozen.__file__).read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    third = {n for n in names if n.split(".")[0] not in sys.stdlib_module_names}
    # the engine's spec-free kernel and sampled reading, for rule-base artifacts only (imported
    # when one loads)
    assert third <= {
        "numpy",
        "fuzzytune.errors",
        "fuzzytune.engines._kernels",
        "fuzzytune.engines._samples",
    }
    assert {"numpy", "fuzzytune.errors", "fuzzytune.engines._kernels"} <= third


def test_check_needs_a_rule_description(smooth_artifact):
    """An artifact frozen from a plain function cannot be checked without a rule base."""
    from fuzzytune.export.freeze import check_artifact

    with pytest.raises(ExportError) as err:
        check_artifact(smooth_artifact[0], points=10)
    assert "no rule-base description" in one_line(err)


def test_too_many_inputs_for_a_dense_table_is_refused():
    """Eight inputs at nine knots each would need 17**8 check points: refused up front."""
    axes = [Axis(f"x{i}", (0.0, 1.0)) for i in range(8)]
    with pytest.raises(ExportError) as err:
        build_table(lambda X: X[:, :1], axes, 1, max_error=0.1)
    assert "check points from the start" in one_line(err)
