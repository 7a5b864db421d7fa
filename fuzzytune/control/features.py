"""Named controller features computed from the observation and the episode's history.

A rule file's input variables are matched to features *by name*: an input called ``zncc`` is
fed the ZNCC fusion index, ``depth`` the depth from the encoders, ``dzncc`` the change of ZNCC
since the previous image, and so on. The paper's Section IV third, history-based input ("whether
the current or the old angle has higher similarity") is the feature ``zncc_minus_best`` (or
``theta_minus_best_deg``): a rule file that declares it just works, without engine changes.

Every feature is vectorized over episodes: ``func(batch, history) -> (n,)``. Infinite values
(the depth at ``theta = 0``) saturate to the end of the input variable's range; NaN is passed
on to the engine, whose policy refuses it (:class:`~fuzzytune.errors.EngineError`).

========================  =====  =============================================================
feature                   unit   meaning
========================  =====  =============================================================
zncc                      1      fusion index (1 + r) / 2 in [0, 1]
zncc_raw                  1      raw correlation r in [-1, 1]
depth (depth_m)           m      b / (2 tan theta); inf saturates to the range top
theta_deg (theta)         deg    per-camera angle
vergence_deg (vergence)   deg    2 theta (paper eq. 3)
disparity_px (disparity)  px     signed disparity of the central window (needs a measurement)
zncc_prev                 1      ZNCC of the previous image (the current one at the first)
dzncc                     1      zncc - zncc_prev (0 at the first image)
step_prev (step_prev_deg) deg    previous output step (0 at the first image)
best_zncc_so_far          1      highest ZNCC of the earlier images (current one at the first)
zncc_minus_best           1      zncc - best_zncc_so_far (<= 0 unless improving; 0 at first)
theta_minus_best_deg      deg    theta - angle of best_zncc_so_far (0 at the first image)
iteration                 1      images seen before this one (0, 1, 2, ...)
textureless               1      1.0 when the windows had no texture, else 0.0
disparity_deg             deg    per-camera angle correction of the central window's match,
                                 from each camera's own calibration (> 0 = verge; ideal step
                                 = -disparity_deg; 0 within the 0.75-px deadband)
match_score               1      best ZNCC r of the disparity search, [-1, 1]
match_confidence          1      trust in the match, [0, 1] (score, ambiguity, texture, limit)
match_ambiguous           1      1.0 when a separate second peak scores >= 0.9 of the best
match_textureless         1      1.0 when the left window has (almost) no texture
match_at_limit            1      1.0 when the best shift is at an end of the search range
target_jump_deg           deg    |change| of the estimated target angle theta +
                                 disparity_deg since the previous image (0 at the first)
========================  =====  =============================================================

The match features (``disparity_deg`` .. ``target_jump_deg``, and ``disparity_px``) come from
:mod:`fuzzytune.observation` — the same function on the head and in the replay — and mean
the same on every head: angles, not pixels; their ``needs_disparity`` flag makes the replay
measure them on the recorded frames (and the head loop grab full frames). ``zncc`` also
answers to ``similarity``.

New features can be added with :func:`register_feature`. A feature marked ``per_frame``
depends only on the recorded frame (not on the encoder angle between frames or on the
history); a controller whose inputs are all ``per_frame`` is a function of the frame, which
lets the sweep replay evaluate it once per frame instead of once per step.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.control.base import ObservationBatch
from fuzzytune.errors import EngineError, SpecError
from fuzzytune.rulebase.model import Variable

__all__ = [
    "Feature",
    "FEATURES",
    "History",
    "register_feature",
    "resolve_features",
    "feature_matrix",
    "known_features",
    "lookup_feature",
]


class History:
    """Per-episode memory of earlier images and steps (arrays ``(n,)``).

    ``seen`` is the number of images processed so far; all other arrays are meaningful only
    where ``seen > 0``.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.seen = np.zeros(n, dtype=np.int64)
        self.zncc_prev = np.zeros(n)
        self.theta_prev_deg = np.zeros(n)
        self.step_prev_deg = np.zeros(n)
        self.best_zncc = np.full(n, -np.inf)
        self.best_theta_deg = np.zeros(n)
        self.target_prev_deg = np.full(n, np.nan)

    def update(self, batch: ObservationBatch, step_deg: FloatArray) -> None:
        """Remember the current image and the step taken (active episodes only)."""
        a = batch.active
        better = a & (batch.zncc > self.best_zncc)
        self.best_zncc[better] = batch.zncc[better]
        self.best_theta_deg[better] = batch.theta_deg[better]
        self.zncc_prev[a] = batch.zncc[a]
        self.theta_prev_deg[a] = batch.theta_deg[a]
        self.step_prev_deg[a] = np.asarray(step_deg, dtype=float)[a]
        target = batch.theta_deg + np.asarray(batch.disparity_deg, dtype=float)
        self.target_prev_deg[a] = target[a]
        self.seen[a] += 1


FeatureFunc = Callable[[ObservationBatch, History], FloatArray]


@dataclass(frozen=True)
class Feature:
    """A named controller input: ``func(batch, history) -> (n,)`` in ``unit``."""

    name: str
    func: FeatureFunc
    unit: str
    description: str
    aliases: tuple[str, ...] = ()
    needs_disparity: bool = False
    per_frame: bool = False


FEATURES: dict[str, Feature] = {}
_ALIASES: dict[str, str] = {}


def register_feature(feature: Feature, *, replace: bool = False) -> None:
    """Add a feature to the registry (``replace=True`` to override an existing name)."""
    names = (feature.name, *feature.aliases)
    if not replace:
        taken = [n for n in names if n in FEATURES or n in _ALIASES]
        if taken:
            raise SpecError(f"feature name(s) already registered: {', '.join(taken)}")
    FEATURES[feature.name] = feature
    for alias in feature.aliases:
        _ALIASES[alias] = feature.name


def lookup_feature(name: str) -> Feature | None:
    """The feature called ``name`` (or aliased so), None when there is none."""
    return FEATURES.get(_ALIASES.get(name, name))


def known_features() -> list[str]:
    """Every feature name and alias, sorted."""
    return sorted([*FEATURES, *_ALIASES])


def _first(history: History) -> np.ndarray:
    return history.seen == 0


def _zncc_prev(b: ObservationBatch, h: History) -> FloatArray:
    return np.where(_first(h), b.zncc, h.zncc_prev)


def _best(b: ObservationBatch, h: History) -> FloatArray:
    return np.where(_first(h), b.zncc, h.best_zncc)


def _theta_minus_best(b: ObservationBatch, h: History) -> FloatArray:
    return np.where(_first(h), 0.0, b.theta_deg - h.best_theta_deg)


def _target_jump(b: ObservationBatch, h: History) -> FloatArray:
    target = b.theta_deg + np.asarray(b.disparity_deg, dtype=float)
    prev = h.target_prev_deg
    # first image: no jump; a previous image without a match: no evidence of one
    jump = np.abs(target - np.where(np.isnan(prev), target, prev))
    return np.where(_first(h), np.where(np.isnan(target), np.nan, 0.0), jump)


def _match(name: str, unit: str, text: str) -> Feature:
    return Feature(
        name, lambda b, h: getattr(b, name), unit, text, needs_disparity=True, per_frame=True
    )


for _f in (
    Feature(
        "zncc",
        lambda b, h: b.zncc,
        "1",
        "ZNCC fusion index (1 + r) / 2",
        ("similarity",),
        per_frame=True,
    ),
    Feature("zncc_raw", lambda b, h: b.zncc_raw, "1", "raw correlation r", per_frame=True),
    Feature(
        "depth", lambda b, h: b.depth_m, "m", "depth from encoders", ("depth_m",), per_frame=True
    ),
    Feature("theta_deg", lambda b, h: b.theta_deg, "deg", "per-camera angle", ("theta",)),
    Feature("vergence_deg", lambda b, h: 2.0 * b.theta_deg, "deg", "vergence angle", ("vergence",)),
    Feature(
        "disparity_px",
        lambda b, h: b.disparity_px,
        "px",
        "signed disparity of the central window",
        ("disparity",),
        needs_disparity=True,
        per_frame=True,
    ),
    Feature("zncc_prev", _zncc_prev, "1", "ZNCC of the previous image"),
    Feature("dzncc", lambda b, h: b.zncc - _zncc_prev(b, h), "1", "change of ZNCC"),
    Feature(
        "step_prev",
        lambda b, h: np.where(_first(h), 0.0, h.step_prev_deg),
        "deg",
        "previous step",
        ("step_prev_deg",),
    ),
    Feature("best_zncc_so_far", _best, "1", "best ZNCC of the earlier images"),
    Feature("zncc_minus_best", lambda b, h: b.zncc - _best(b, h), "1", "zncc - best earlier zncc"),
    Feature(
        "theta_minus_best_deg",
        _theta_minus_best,
        "deg",
        "theta - angle of the best earlier zncc",
    ),
    Feature("iteration", lambda b, h: h.seen.astype(float), "1", "images seen before"),
    Feature(
        "textureless",
        lambda b, h: b.textureless.astype(float),
        "1",
        "no texture flag",
        per_frame=True,
    ),
    _match("disparity_deg", "deg", "per-camera angle correction of the central window's match"),
    _match("match_score", "1", "best ZNCC r of the disparity search"),
    _match("match_confidence", "1", "trust in the match, [0, 1]"),
    _match("match_ambiguous", "1", "ambiguous match flag"),
    _match("match_textureless", "1", "textureless window flag (match)"),
    _match("match_at_limit", "1", "match at the search range's end flag"),
    Feature(
        "target_jump_deg",
        _target_jump,
        "deg",
        "change of the estimated target angle theta + disparity_deg",
        needs_disparity=True,
    ),
):
    register_feature(_f)
del _f


def resolve_features(
    inputs: Sequence[Variable],
    feature_map: Mapping[str, str] | None = None,
    *,
    source: str = "",
) -> list[Feature]:
    """The feature feeding each input variable, in input order.

    Parameters
    ----------
    inputs : sequence of Variable
        The rule base's input variables.
    feature_map : mapping, optional
        Input name -> feature name, for inputs not named after a feature.
    source : str
        Rule-file name, for messages.

    Raises
    ------
    SpecError
        An input names no known feature (the message lists them).
    """
    feature_map = dict(feature_map or {})
    out: list[Feature] = []
    for var in inputs:
        wanted = feature_map.get(var.name, var.name)
        name = _ALIASES.get(wanted, wanted)
        if name not in FEATURES:
            raise SpecError(
                f"input {var.name!r} is not a controller feature"
                + (f" (mapped to {wanted!r})" if wanted != var.name else "")
                + f"; known features: {', '.join(known_features())}",
                path=f"inputs.{var.name}",
                source=source,
            )
        out.append(FEATURES[name])
    return out


def feature_matrix(
    features: Sequence[Feature],
    inputs: Sequence[Variable],
    batch: ObservationBatch,
    history: History,
) -> FloatArray:
    """The engine's input matrix ``X (n, k)`` for a batch, infinities saturated to the ranges.

    Raises
    ------
    EngineError
        A disparity feature is needed but an active episode has no disparity measurement.
    """
    n = batch.n
    X = np.empty((n, len(features)))
    for j, (feat, var) in enumerate(zip(features, inputs)):
        col = np.asarray(feat.func(batch, history), dtype=float)
        if feat.needs_disparity and np.isnan(col[batch.active]).any():
            raise EngineError(
                f"input {var.name!r} needs the match of the central window "
                f"({feat.name}), but the observation has none (record frames, or the "
                "recording's disparity columns)"
            )
        lo, hi = var.range
        col = np.where(col == np.inf, hi, np.where(col == -np.inf, lo, col))
        X[:, j] = col
    # inactive episodes: any finite value keeps the engine's NaN policy quiet
    if not batch.active.all():
        lows = np.array([v.range[0] for v in inputs], dtype=float)
        X[~batch.active] = lows
    return X
