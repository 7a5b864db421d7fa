"""The controller protocol: an observation in, a vergence step out, state between steps.

Conventions (``docs/architecture.md``): per-camera angle ``theta_deg``, positive = inward; the
controller returns ``step_deg`` with the paper's sign, **minus = verge, plus = diverge**, so the
head moves to ``theta_next_deg = theta_deg - step_deg``.

Two forms of the same protocol:

* :class:`Controller` — one episode: ``reset()``, then ``step(obs) -> float`` once per image.
* :class:`BatchController` — many independent episodes in lockstep (the replay's hot path):
  ``reset_batch(context)``, then ``step_batch(batch) -> (n,) array``. Every controller in
  :mod:`fuzzytune.control` implements both; the scalar form is the batch form with ``n = 1``,
  so both give identical numbers.

Per-episode facts that are not measurements (focal length, baseline, the sweep's best angle for
the oracle) travel in an :class:`EpisodeContext`, handed over once per reset.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.errors import FuzzytuneError, SpecError

#: Optional match fields of an observation (see :mod:`fuzzytune.observation`).
MATCH_FIELDS = (
    "disparity_deg",
    "match_score",
    "match_confidence",
    "match_ambiguous",
    "match_textureless",
    "match_at_limit",
)

__all__ = [
    "MATCH_FIELDS",
    "Observation",
    "ObservationBatch",
    "EpisodeContext",
    "Controller",
    "BatchController",
    "BatchMixin",
    "next_theta_deg",
    "option_number",
]


@dataclass(frozen=True)
class Observation:
    """What the head measures at one control step.

    Attributes
    ----------
    theta_left_deg, theta_right_deg : float
        Encoder angles of each camera, deg, positive = inward.
    zncc : float
        Fusion index ``(1 + r) / 2`` in [0, 1] of the central windows.
    zncc_raw : float
        Raw zero-mean normalised cross-correlation ``r`` in [-1, 1].
    depth_m : float
        Depth from the encoders, ``b / (2 tan theta)``; ``inf`` at ``theta = 0``.
    disparity_px : float or None
        Signed disparity of the central window (``fuzzytune.vision.disparity``), px, when
        measured: positive means the cameras must verge (see :mod:`fuzzytune.control.disparity`).
    textureless : bool
        The windows had no texture (ZNCC index 0.5 by convention).
    time_s : float
        Time stamp, s.
    left_window, right_strip : ndarray or None
        Optional image data for controllers that measure themselves.
    disparity_deg, match_score, match_confidence, match_ambiguous, match_textureless, \
match_at_limit : float
        The calibrated match of :mod:`fuzzytune.observation` (NaN when not measured): the
        per-camera angle correction (positive = verge), the best ZNCC of the search, the
        confidence in [0, 1] and the 0/1 flags.
    """

    theta_left_deg: float
    theta_right_deg: float
    zncc: float
    zncc_raw: float = math.nan
    depth_m: float = math.inf
    disparity_px: float | None = None
    textureless: bool = False
    time_s: float = 0.0
    left_window: np.ndarray | None = field(default=None, repr=False, compare=False)
    right_strip: np.ndarray | None = field(default=None, repr=False, compare=False)
    disparity_deg: float = math.nan
    match_score: float = math.nan
    match_confidence: float = math.nan
    match_ambiguous: float = math.nan
    match_textureless: float = math.nan
    match_at_limit: float = math.nan

    @property
    def theta_deg(self) -> float:
        """Symmetric per-camera angle: the mean of both encoders, deg."""
        return 0.5 * (self.theta_left_deg + self.theta_right_deg)


@dataclass
class ObservationBatch:
    """Observations of ``n`` episodes at the same step index (arrays of shape ``(n,)``).

    ``disparity_px`` is all-NaN when not measured. ``active`` marks episodes still running;
    controllers must still return a value (any finite number) for inactive ones. The match
    fields of :mod:`fuzzytune.observation` (:data:`MATCH_FIELDS`: ``disparity_deg,
    match_score, match_confidence, match_ambiguous, match_textureless, match_at_limit``) are
    optional: left out (None) they are all-NaN.
    """

    theta_deg: FloatArray
    zncc: FloatArray
    zncc_raw: FloatArray
    depth_m: FloatArray
    disparity_px: FloatArray
    textureless: np.ndarray
    active: np.ndarray
    disparity_deg: FloatArray | None = None
    match_score: FloatArray | None = None
    match_confidence: FloatArray | None = None
    match_ambiguous: FloatArray | None = None
    match_textureless: FloatArray | None = None
    match_at_limit: FloatArray | None = None

    def __post_init__(self) -> None:
        n = self.n
        for name in MATCH_FIELDS:
            v = getattr(self, name)
            setattr(self, name, np.full(n, np.nan) if v is None else np.asarray(v, dtype=float))

    @property
    def n(self) -> int:
        return int(self.theta_deg.shape[0])

    @classmethod
    def from_columns(
        cls, cols: Mapping[str, Any], *, active: np.ndarray | None = None
    ) -> ObservationBatch:
        """A batch from ``name -> (n,)`` arrays (``theta_deg, zncc`` required; the rest
        default to NaN/False; e.g. :func:`fuzzytune.observation.measurement_columns`)."""
        theta = np.asarray(cols["theta_deg"], dtype=float)
        n = theta.shape[0]

        def get(name: str, fill: float) -> FloatArray:
            v = cols.get(name)
            return np.full(n, fill) if v is None else np.asarray(v, dtype=float)

        tex = cols.get("textureless")
        return cls(
            theta_deg=theta,
            zncc=get("zncc", np.nan),
            zncc_raw=get("zncc_raw", np.nan),
            depth_m=get("depth_m", np.inf),
            disparity_px=get("disparity_px", np.nan),
            textureless=np.zeros(n, bool) if tex is None else np.asarray(tex, dtype=bool),
            active=np.ones(n, bool) if active is None else np.asarray(active, dtype=bool),
            **{name: get(name, np.nan) for name in MATCH_FIELDS},
        )

    @classmethod
    def from_observation(cls, obs: Observation) -> ObservationBatch:
        """A batch of one from a scalar :class:`Observation`."""
        d = math.nan if obs.disparity_px is None else float(obs.disparity_px)
        return cls(
            theta_deg=np.array([obs.theta_deg], dtype=float),
            zncc=np.array([obs.zncc], dtype=float),
            zncc_raw=np.array([obs.zncc_raw], dtype=float),
            depth_m=np.array([obs.depth_m], dtype=float),
            disparity_px=np.array([d], dtype=float),
            textureless=np.array([bool(obs.textureless)]),
            active=np.array([True]),
            **{name: np.array([float(getattr(obs, name))]) for name in MATCH_FIELDS},
        )


@dataclass
class EpisodeContext:
    """Facts about each of ``n`` episodes that a controller may need (arrays ``(n,)``).

    Attributes
    ----------
    f_px : ndarray
        Focal length, px (NaN when unknown).
    baseline_m : ndarray
        Stereo baseline, m (NaN when unknown).
    sweep_best_deg : ndarray
        Angle of the sweep's highest ZNCC (for the oracle; NaN outside sweep replay).
    """

    f_px: FloatArray
    baseline_m: FloatArray
    sweep_best_deg: FloatArray

    @property
    def n(self) -> int:
        return int(self.f_px.shape[0])

    @classmethod
    def empty(cls, n: int = 1) -> EpisodeContext:
        """``n`` episodes about which nothing is known."""
        nan = np.full(n, np.nan)
        return cls(f_px=nan.copy(), baseline_m=nan.copy(), sweep_best_deg=nan.copy())

    @classmethod
    def single(
        cls,
        *,
        f_px: float = math.nan,
        baseline_m: float = math.nan,
        sweep_best_deg: float = math.nan,
    ) -> EpisodeContext:
        """The context of one episode."""
        return cls(
            f_px=np.array([f_px], dtype=float),
            baseline_m=np.array([baseline_m], dtype=float),
            sweep_best_deg=np.array([sweep_best_deg], dtype=float),
        )


@runtime_checkable
class Controller(Protocol):
    """One episode at a time: ``reset()``, then ``step(obs)`` per image."""

    name: str

    def reset(self) -> None: ...

    def step(self, obs: Observation) -> float: ...


@runtime_checkable
class BatchController(Protocol):
    """Many episodes in lockstep."""

    name: str

    def reset_batch(self, context: EpisodeContext) -> None: ...

    def step_batch(self, batch: ObservationBatch) -> FloatArray: ...


class BatchMixin:
    """Gives a batch controller the scalar :class:`Controller` form (a batch of one).

    Subclasses implement ``reset_batch`` and ``step_batch``; ``context`` passed to
    :meth:`reset` (or set by ``set_context``) is used for the scalar form.
    """

    _scalar_context: EpisodeContext | None = None

    def set_context(self, context: EpisodeContext) -> None:
        """Context (``n = 1``) used by the scalar :meth:`reset`."""
        if context.n != 1:
            raise FuzzytuneError(
                f"the scalar controller needs a context of one episode, got {context.n}"
            )
        self._scalar_context = context

    def reset(self) -> None:
        """Start a new scalar episode."""
        self.reset_batch(self._scalar_context or EpisodeContext.empty(1))  # type: ignore[attr-defined]

    def step(self, obs: Observation) -> float:
        """One step of the scalar episode: ``step_deg`` (minus = verge)."""
        out = self.step_batch(ObservationBatch.from_observation(obs))  # type: ignore[attr-defined]
        return float(out[0])


def next_theta_deg(theta_deg: float | FloatArray, step_deg: float | FloatArray) -> FloatArray:
    """Where a step leads, before any servo limit: ``theta - step`` (deg)."""
    return np.asarray(theta_deg, dtype=float) - np.asarray(step_deg, dtype=float)


def option_number(owner: str, name: str, value: object) -> float:
    """A controller option as a finite float, or a :class:`SpecError` naming it.

    The message reads ``"<owner>: <name> must be a finite number, got <value>"``.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise SpecError(f"{name} must be a finite number, got {value!r}", source=owner)
    v = float(value)
    if not math.isfinite(v):
        raise SpecError(f"{name} must be a finite number, got {value!r}", source=owner)
    return v
