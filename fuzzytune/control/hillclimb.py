"""The ref. [5] baseline: keep the direction while ZNCC improves, else reverse and halve.

At the first image the controller moves ``initial_step_deg`` in ``initial_direction``
(``-1`` = verge, the paper's sign). At every later image it compares the current ZNCC with the
previous one: if it improved by more than ``min_gain`` the direction and the step size are kept,
otherwise the direction is reversed and the step size halved. When the step size drops below
``min_step_deg`` the controller stops (returns 0 from then on).

References
----------
.. [5] The correlation-comparison vergence method cited by Kyriakoulis, Gasteratos and
   Mouroutsos, "Fuzzy vergence control for an active binocular vision system" (Section IV).
"""

from __future__ import annotations

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.control.base import BatchMixin, EpisodeContext, ObservationBatch, option_number
from fuzzytune.errors import SpecError

__all__ = ["HillClimbController"]


class HillClimbController(BatchMixin):
    """Hill climb on the ZNCC (ref. [5]).

    Parameters
    ----------
    initial_step_deg : float
        First step size, deg per camera (> 0).
    min_step_deg : float
        Stop once the step size falls below this, deg (> 0).
    initial_direction : {-1, +1}
        Sign of the first ``step_deg``: -1 verges, +1 diverges.
    min_gain : float
        ZNCC must rise by more than this to count as an improvement (>= 0).
    name : str
        Name in result tables.
    """

    def __init__(
        self,
        *,
        initial_step_deg: float = 2.0,
        min_step_deg: float = 0.05,
        initial_direction: int = -1,
        min_gain: float = 0.0,
        name: str = "hillclimb",
    ) -> None:
        who = f"{name} options"
        initial_step_deg = option_number(who, "initial_step_deg", initial_step_deg)
        min_step_deg = option_number(who, "min_step_deg", min_step_deg)
        min_gain = option_number(who, "min_gain", min_gain)
        if not initial_step_deg > 0 or not min_step_deg > 0:
            raise SpecError(
                f"hillclimb needs initial_step_deg > 0 and min_step_deg > 0, got "
                f"{initial_step_deg:g} and {min_step_deg:g}",
                source=who,
            )
        if isinstance(initial_direction, bool) or initial_direction not in (-1, 1):
            raise SpecError(
                f"hillclimb initial_direction must be -1 or +1, got {initial_direction!r}",
                source=who,
            )
        if not min_gain >= 0:
            raise SpecError(f"hillclimb min_gain must be >= 0, got {min_gain:g}", source=who)
        self.initial_step_deg = float(initial_step_deg)
        self.min_step_deg = float(min_step_deg)
        self.initial_direction = int(initial_direction)
        self.min_gain = float(min_gain)
        self.name = name
        self.reset_batch(EpisodeContext.empty(1))

    def reset_batch(self, context: EpisodeContext) -> None:
        """Start ``context.n`` new episodes."""
        n = context.n
        self._dir = np.full(n, float(self.initial_direction))
        self._size = np.full(n, self.initial_step_deg)
        self._prev = np.full(n, np.nan)
        self._stopped = np.zeros(n, dtype=bool)

    def step_batch(self, batch: ObservationBatch) -> FloatArray:
        """Steps ``(n,)`` deg for the current images (minus = verge)."""
        a = batch.active
        has_prev = ~np.isnan(self._prev)
        worse = a & has_prev & ~(batch.zncc > self._prev + self.min_gain)
        self._dir[worse] = -self._dir[worse]
        self._size[worse] *= 0.5
        self._stopped |= a & (self._size < self.min_step_deg)
        self._prev[a] = batch.zncc[a]
        return np.where(self._stopped | ~a, 0.0, self._dir * self._size)
