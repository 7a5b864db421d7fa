"""Controller features: registry, saturation, history-based inputs, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzytune.control.base import ObservationBatch
from fuzzytune.control.features import (
    FEATURES,
    Feature,
    History,
    feature_matrix,
    known_features,
    register_feature,
    resolve_features,
)
from fuzzytune.errors import EngineError, SpecError
from fuzzytune.rulebase.model import Variable


def _batch(theta, zncc, depth=None, disparity=None, active=None):
    n = len(theta)
    return ObservationBatch(
        theta_deg=np.asarray(theta, float),
        zncc=np.asarray(zncc, float),
        zncc_raw=2 * np.asarray(zncc, float) - 1,
        depth_m=np.asarray(depth if depth is not None else np.ones(n), float),
        disparity_px=np.asarray(disparity if disparity is not None else np.full(n, np.nan)),
        textureless=np.zeros(n, bool),
        active=np.ones(n, bool) if active is None else np.asarray(active, bool),
    )


def test_unknown_input_lists_the_features():
    """An input named after no feature is one SpecError naming it and listing the features."""
    with pytest.raises(SpecError) as err:
        resolve_features([Variable("sharpness", (0.0, 1.0))], source="x.toml")
    msg = str(err.value)
    assert "x.toml" in msg and "inputs.sharpness" in msg and "'sharpness'" in msg
    for name in ("zncc", "depth", "dzncc", "zncc_minus_best", "disparity_px"):
        assert name in msg
    assert "\n" not in msg


def test_aliases_and_feature_map():
    """Aliases (depth_m) and an explicit map (similarity -> zncc) resolve to features."""
    feats = resolve_features(
        [Variable("similarity", (0, 1)), Variable("depth_m", (0, 4))],
        {"similarity": "zncc"},
    )
    assert [f.name for f in feats] == ["zncc", "depth"]


def test_depth_inf_saturates_to_the_range_top():
    """theta = 0 gives depth inf, fed to the engine as the top of the depth range."""
    inputs = [Variable("zncc", (0.0, 1.0)), Variable("depth", (0.0, 4.0))]
    feats = resolve_features(inputs)
    X = feature_matrix(feats, inputs, _batch([0.0, 2.0], [0.5, 0.7], [np.inf, 1.5]), History(2))
    np.testing.assert_allclose(X, [[0.5, 4.0], [0.7, 1.5]])


def test_history_features_by_hand():
    """zncc_prev, dzncc, step_prev, best so far and theta - best over three images."""
    names = ["zncc_prev", "dzncc", "step_prev", "best_zncc_so_far", "zncc_minus_best"]
    names += ["theta_minus_best_deg", "iteration"]
    inputs = [Variable(n, (-10.0, 10.0)) for n in names]
    feats = resolve_features(inputs)
    h = History(1)
    rows = []
    for theta, z, step in [(1.0, 0.6, -1.0), (2.0, 0.8, -0.5), (2.5, 0.7, 0.2)]:
        b = _batch([theta], [z])
        rows.append(feature_matrix(feats, inputs, b, h)[0])
        h.update(b, np.array([step]))
    np.testing.assert_allclose(
        rows,
        [
            [0.6, 0.0, 0.0, 0.6, 0.0, 0.0, 0.0],
            [0.6, 0.2, -1.0, 0.6, 0.2, 1.0, 1.0],
            [0.8, -0.1, -0.5, 0.8, -0.1, 0.5, 2.0],
        ],
        atol=1e-12,
    )


def test_inactive_episodes_keep_their_history():
    """An inactive episode's history is not updated and its inputs stay finite."""
    inputs = [Variable("zncc_prev", (0.0, 1.0)), Variable("disparity_px", (-50.0, 50.0))]
    feats = resolve_features(inputs)
    h = History(2)
    b = _batch([1.0, 1.0], [0.4, 0.9], disparity=[3.0, np.nan], active=[True, False])
    X = feature_matrix(feats, inputs, b, h)
    assert np.isfinite(X).all()
    h.update(b, np.array([1.0, 1.0]))
    assert list(h.seen) == [1, 0]


def test_missing_disparity_is_an_engine_error():
    """A disparity input without a measurement is refused, not guessed."""
    inputs = [Variable("disparity", (-50.0, 50.0))]
    with pytest.raises(EngineError, match="disparity"):
        feature_matrix(resolve_features(inputs), inputs, _batch([1.0], [0.5]), History(1))


def test_register_a_new_feature():
    """A new feature registered by name feeds an input of that name; names are unique."""
    name = "zncc_squared_test"
    if name not in FEATURES:
        register_feature(Feature(name, lambda b, h: b.zncc**2, "1", "test"))
    assert name in known_features()
    inputs = [Variable(name, (0.0, 1.0))]
    X = feature_matrix(resolve_features(inputs), inputs, _batch([1.0], [0.5]), History(1))
    assert X[0, 0] == pytest.approx(0.25)
    with pytest.raises(SpecError, match="already registered"):
        register_feature(Feature("zncc", lambda b, h: b.zncc, "1", "dup"))


def test_match_features_and_target_jump_by_hand():
    """The calibrated match fields pass through; target_jump_deg = |(theta + disparity_deg)
    - the previous estimate| (0 at the first image; a previous image without a match gives
    no jump); a missing match is an EngineError naming the feature."""
    names = ["disparity_deg", "match_confidence", "match_ambiguous", "target_jump_deg"]
    inputs = [Variable(n, (-20.0, 20.0)) for n in names]
    feats = resolve_features(inputs)
    assert all(f.needs_disparity for f in feats)
    assert [f.per_frame for f in feats] == [True, True, True, False]
    h = History(1)
    rows = []
    seq = [(1.0, 2.0, 0.9, 0.0), (3.0, 0.1, 0.8, 0.0), (3.1, 4.0, 0.2, 1.0)]
    for theta, d_deg, conf, amb in seq:
        b = ObservationBatch.from_columns(
            {
                "theta_deg": [theta],
                "zncc": [0.9],
                "disparity_deg": [d_deg],
                "match_confidence": [conf],
                "match_ambiguous": [amb],
            }
        )
        rows.append(feature_matrix(feats, inputs, b, h)[0])
        h.update(b, np.array([-d_deg]))
    # targets 3.0, 3.1, 7.1
    np.testing.assert_allclose(
        rows, [[2.0, 0.9, 0.0, 0.0], [0.1, 0.8, 0.0, 0.1], [4.0, 0.2, 1.0, 4.0]], atol=1e-12
    )
    empty = _batch([1.0], [0.5])
    assert np.isnan(empty.match_confidence).all() and empty.match_confidence.shape == (1,)
    with pytest.raises(EngineError, match=r"needs the match .*\(match_confidence\)"):
        feature_matrix(feats[1:2], inputs[1:2], empty, History(1))
    assert resolve_features([Variable("similarity", (0.0, 1.0))])[0].name == "zncc"
