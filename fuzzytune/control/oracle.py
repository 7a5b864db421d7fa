"""The oracle: jumps to the sweep's best angle (to normalise scores).

In sweep replay the best angle comes from the episode context
(:attr:`~fuzzytune.control.base.EpisodeContext.sweep_best_deg`, the angle of the sweep's highest
ZNCC); a fixed ``target_deg`` overrides it.
"""

from __future__ import annotations

import math

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.control.base import BatchMixin, EpisodeContext, ObservationBatch, option_number
from fuzzytune.errors import FuzzytuneError

__all__ = ["OracleController"]


class OracleController(BatchMixin):
    """Returns ``theta - best`` so that the head lands on the best angle in one move.

    Parameters
    ----------
    target_deg : float, optional
        Fixed target angle, deg; default: the context's ``sweep_best_deg``.
    name : str
        Name in result tables.
    """

    def __init__(self, *, target_deg: float | None = None, name: str = "oracle") -> None:
        if target_deg is not None:
            target_deg = option_number(f"{name} options", "target_deg", target_deg)
        self.target_deg = target_deg
        self.name = name
        self._target = np.array([math.nan if target_deg is None else float(target_deg)])

    def reset_batch(self, context: EpisodeContext) -> None:
        """Take the targets of ``context.n`` episodes."""
        if self.target_deg is not None:
            self._target = np.full(context.n, float(self.target_deg))
        else:
            self._target = np.asarray(context.sweep_best_deg, dtype=float).copy()

    def step_batch(self, batch: ObservationBatch) -> FloatArray:
        """``theta - target`` (deg) per episode."""
        if np.isnan(self._target[batch.active]).any():
            raise FuzzytuneError(
                "the oracle needs a target: give target_deg or replay it against a sweep"
            )
        return np.where(batch.active, batch.theta_deg - self._target, 0.0)
