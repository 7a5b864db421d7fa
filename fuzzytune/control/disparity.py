"""The disparity-search controller: measure the central window's disparity, then correct.

The left central window is searched along the right image row (1-D ZNCC,
:mod:`fuzzytune.vision.disparity`); the disparity ``d`` (px) is converted into the angle each
camera must turn. Sign convention of ``Observation.disparity_px``: ``d = u_left - u_right`` of
the fixated scene point (image x relative to each principal point), so **d > 0 means the target
is nearer than the fixation point and the head must verge**.

Two geometries:

* ``"symmetric"``: both cameras turn by ``atan(d / (2 f))`` — exact when the target sits on the
  cyclopean axis and is seen symmetrically (``u_left = -u_right = d / 2``).
* ``"exact"``: the point at the centre of the left window (``u_left = 0``) is seen in the right
  camera at ``u_right = -d``. Triangulating the two rays of a head with per-camera angles
  ``theta_l``, ``theta_r`` gives the symmetric angle that fixates its depth:
  ``tan(theta*) = (tan(theta_l) + tan(theta_r + atan(d / f))) / 2``; the baseline cancels.

Both return ``step_deg = theta - theta*`` (minus = verge). Steps below ``deadband_px`` of
disparity are 0, so the controller stops once fixated: the practical upper bound among
image-based controllers (the issue's prototype needed 1-3 moves).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.control.base import (
    BatchMixin,
    EpisodeContext,
    Observation,
    ObservationBatch,
    option_number,
)
from fuzzytune.errors import EngineError, SpecError

__all__ = ["DisparityController", "GEOMETRIES", "target_angle_deg"]

GEOMETRIES = ("symmetric", "exact")


def target_angle_deg(
    theta_deg: FloatArray | float,
    disparity_px: FloatArray | float,
    f_px: FloatArray | float,
    *,
    geometry: str = "symmetric",
) -> FloatArray:
    """The per-camera angle that fixates the measured point, deg (shapes broadcast).

    Parameters
    ----------
    theta_deg : array_like
        Current per-camera angle, deg (symmetric head: ``theta_l = theta_r``).
    disparity_px : array_like
        ``u_left - u_right``, px; positive = verge.
    f_px : array_like
        Focal length, px.
    geometry : {"symmetric", "exact"}
        See the module docstring.
    """
    theta = np.radians(np.asarray(theta_deg, dtype=float))
    d = np.asarray(disparity_px, dtype=float)
    f = np.asarray(f_px, dtype=float)
    if geometry == "symmetric":
        target = theta + np.arctan(d / (2.0 * f))
    elif geometry == "exact":
        target = np.arctan(0.5 * (np.tan(theta) + np.tan(theta + np.arctan(d / f))))
    else:
        raise SpecError(f"unknown disparity geometry {geometry!r}; known: {', '.join(GEOMETRIES)}")
    return np.degrees(target)


class DisparityController(BatchMixin):
    """Disparity search + geometric angle correction.

    Parameters
    ----------
    f_px : float, optional
        Focal length, px; default: the episode context's ``f_px``.
    geometry : {"symmetric", "exact"}
        Angle correction (module docstring).
    gain : float
        Fraction of the correction applied per move (1 = full).
    deadband_px : float
        No move when ``|d|`` is below this, px.
    name : str
        Name in result tables.
    """

    def __init__(
        self,
        *,
        f_px: float | None = None,
        geometry: str = "symmetric",
        gain: float = 1.0,
        deadband_px: float = 0.5,
        name: str = "disparity",
    ) -> None:
        who = f"{name} options"
        if geometry not in GEOMETRIES:
            raise SpecError(
                f"unknown disparity geometry {geometry!r}; known: {', '.join(GEOMETRIES)}",
                source=who,
            )
        gain = option_number(who, "gain", gain)
        deadband_px = option_number(who, "deadband_px", deadband_px)
        if f_px is not None and not option_number(who, "f_px", f_px) > 0:
            raise SpecError(f"disparity f_px must be > 0, got {f_px!r}", source=who)
        if not 0 < gain <= 2:
            raise SpecError(f"disparity gain must be in (0, 2], got {gain:g}", source=who)
        if not deadband_px >= 0:
            raise SpecError(f"disparity deadband_px must be >= 0, got {deadband_px:g}", source=who)
        self.f_px = f_px
        self.geometry = geometry
        self.gain = float(gain)
        self.deadband_px = float(deadband_px)
        self.name = name
        self._f = np.array([np.nan if f_px is None else float(f_px)])

    def reset_batch(self, context: EpisodeContext) -> None:
        """Take the focal lengths of ``context.n`` episodes."""
        if self.f_px is not None:
            self._f = np.full(context.n, float(self.f_px))
        else:
            self._f = np.asarray(context.f_px, dtype=float).copy()

    def step(self, obs: Observation) -> float:
        """One step; measures the disparity itself when the observation carries the images.

        With ``obs.disparity_px`` None but ``obs.left_window`` (the left central window) and
        ``obs.right_strip`` (right rows of the same height, centred on the right principal
        point) given, the 1-D ZNCC search of :func:`fuzzytune.vision.disparity.search` runs
        first.
        """
        if obs.disparity_px is None and obs.left_window is not None and obs.right_strip is not None:
            from fuzzytune.vision.disparity import search

            res = search(obs.left_window, obs.right_strip)
            obs = dataclasses.replace(obs, disparity_px=float(res.disparity_px))
        return super().step(obs)

    def step_batch(self, batch: ObservationBatch) -> FloatArray:
        """``theta - theta*`` (deg) per episode."""
        a = batch.active
        if np.isnan(self._f[a]).any() or not (self._f[a] > 0).all():
            raise EngineError("the disparity controller needs the focal length f_px > 0")
        d = batch.disparity_px
        if np.isnan(d[a]).any():
            raise EngineError(
                "the disparity controller needs the central window's disparity "
                "(record frames or a disparity_px column)"
            )
        d = np.where(a, d, 0.0)
        f = np.where(a, self._f, 1.0)
        target = target_angle_deg(batch.theta_deg, d, f, geometry=self.geometry)
        step = self.gain * (batch.theta_deg - target)
        return np.where(a & (np.abs(d) >= self.deadband_px), step, 0.0)
