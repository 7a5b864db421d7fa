"""Servo model of the two vergence axes: limits, encoders, lag and a simulated clock.

One :class:`Servo` drives both cameras symmetrically, as the paper's head does: a step
``step_deg`` (minus = verge, plus = diverge) moves each camera's target angle to
``theta - step_deg``. Per step:

1. the step is limited to ``|step| <= max_step_deg`` (``clipped``);
2. each camera's target is kept inside ``[theta_min_deg, theta_max_deg]``: with
   ``on_limit="clip"`` it is clipped (``clipped``), with ``on_limit="return"`` the head goes
   back to the angles of the last :meth:`Servo.reset` (``returned``; the paper's "programmed
   to return to its initial position"). ``theta_min_deg`` defaults to 0: the head may not
   diverge past parallel;
3. the clock advances by the move time (``|applied| / speed_deg_per_s + settle_s`` when the
   head moves) plus ``frame_period_s`` (capture and compute of the next frame);
4. the true angle follows the target exactly, or, with ``lag_tau_s > 0``, by a first-order lag
   over that elapsed time: ``theta += (target - theta) * (1 - exp(-dt / tau))``;
5. the encoders read the true angle plus Gaussian noise ``encoder_noise_deg``, quantised to
   ``encoder_resolution_deg`` (0 = no quantisation).

Randomness (encoder noise) comes only from the ``rng`` given to the constructor.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Literal, NamedTuple

import numpy as np

from fuzzytune.errors import SimError

__all__ = ["ServoConfig", "ServoStep", "Servo"]


_NUMERIC_FIELDS = (
    "theta_min_deg",
    "theta_max_deg",
    "max_step_deg",
    "encoder_resolution_deg",
    "encoder_noise_deg",
    "lag_tau_s",
    "speed_deg_per_s",
    "settle_s",
    "frame_period_s",
)


@dataclass(frozen=True)
class ServoConfig:
    """Servo parameters (angles in degrees, times in seconds).

    Attributes
    ----------
    theta_min_deg, theta_max_deg : float
        Per-camera angle range (positive inward).
    max_step_deg : float
        Largest ``|step|`` applied per control step.
    encoder_resolution_deg : float
        Encoder quantum (0 = continuous).
    encoder_noise_deg : float
        Standard deviation of encoder noise.
    lag_tau_s : float
        First-order lag time constant (0 = the axis reaches its target every step).
    speed_deg_per_s : float
        Slew speed used for the move time (``inf`` = instantaneous).
    settle_s : float
        Extra time per move.
    frame_period_s : float
        Time to capture and process one frame.
    on_limit : {"clip", "return"}
        What a target outside the range does.
    """

    theta_min_deg: float = 0.0
    theta_max_deg: float = 20.0
    max_step_deg: float = 22.5
    encoder_resolution_deg: float = 0.0
    encoder_noise_deg: float = 0.0
    lag_tau_s: float = 0.0
    speed_deg_per_s: float = 60.0
    settle_s: float = 0.0
    frame_period_s: float = 1.0 / 30.0
    on_limit: Literal["clip", "return"] = "clip"

    def __post_init__(self) -> None:
        for name in _NUMERIC_FIELDS:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise SimError(f"ServoConfig.{name} must be a number, got {v!r}")
        nonneg = (
            "encoder_resolution_deg",
            "encoder_noise_deg",
            "lag_tau_s",
            "settle_s",
            "frame_period_s",
        )
        for name in nonneg:
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise SimError(f"ServoConfig.{name} must be finite and >= 0, got {v!r}")
        for name in ("max_step_deg", "speed_deg_per_s"):
            v = float(getattr(self, name))
            if math.isnan(v) or v <= 0:
                raise SimError(f"ServoConfig.{name} must be > 0, got {v!r}")
        lo, hi = float(self.theta_min_deg), float(self.theta_max_deg)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi and hi < 80):
            raise SimError(
                f"ServoConfig: need finite theta_min_deg < theta_max_deg < 80, got [{lo}, {hi}]"
            )
        if self.on_limit not in ("clip", "return"):
            raise SimError(
                f"ServoConfig.on_limit must be 'clip' or 'return', got {self.on_limit!r}"
            )

    def to_dict(self) -> dict:
        """Plain dict (for recording metadata)."""
        return asdict(self)


class ServoStep(NamedTuple):
    """What one control step did.

    Attributes
    ----------
    command_step_deg : float
        The step asked for (minus = verge).
    applied_step_deg : float
        The step actually applied to the targets (mean of both cameras).
    clipped : bool
        The step or a target was limited.
    returned : bool
        A limit was hit under ``on_limit="return"`` and the head went back to its start.
    theta_left_deg, theta_right_deg : float
        Encoder readings after the step.
    time_s : float
        Simulated time at which those readings (and the next frame) are taken.
    move_time_s : float
        Time the move took.
    """

    command_step_deg: float
    applied_step_deg: float
    clipped: bool
    returned: bool
    theta_left_deg: float
    theta_right_deg: float
    time_s: float
    move_time_s: float


class Servo:
    """Symmetric vergence servo with two axes and a simulated clock.

    Parameters
    ----------
    config : ServoConfig, optional
    theta_deg : float
        Initial angle of both cameras.
    rng : numpy Generator, int or None
        Encoder noise.
    **overrides
        Fields of :class:`ServoConfig` replacing those of ``config``.

    Examples
    --------
    >>> s = Servo(theta_max_deg=10.0, theta_deg=2.0)
    >>> r = s.step(-1.5)           # verge by 1.5 deg
    >>> r.theta_left_deg, r.clipped
    (3.5, False)
    >>> s.step(5.0).theta_left_deg  # diverging past 0 is clipped
    0.0
    """

    def __init__(
        self,
        config: ServoConfig | None = None,
        *,
        theta_deg: float = 0.0,
        rng: np.random.Generator | int | None = None,
        **overrides,
    ) -> None:
        cfg = config or ServoConfig()
        if overrides:
            unknown = sorted(set(overrides) - set(ServoConfig.__dataclass_fields__))
            if unknown:
                raise SimError(
                    f"unknown servo option(s) {unknown}; known: "
                    f"{', '.join(ServoConfig.__dataclass_fields__)}"
                )
            cfg = replace(cfg, **overrides)
        self.config = cfg
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.reset(theta_deg)

    def reset(
        self, theta_deg: float = 0.0, *, theta_right_deg: float | None = None, time_s: float = 0.0
    ) -> None:
        """Put both axes at rest at the given angle(s) (also the ``"return"`` position)."""
        try:
            left = float(theta_deg)
            right = left if theta_right_deg is None else float(theta_right_deg)
            time_s = float(time_s)
        except (TypeError, ValueError):
            raise SimError(
                "Servo.reset: theta_deg, theta_right_deg and time_s must be numbers, got "
                f"{theta_deg!r}, {theta_right_deg!r}, {time_s!r}"
            ) from None
        c = self.config
        for name, v in (("theta_deg", left), ("theta_right_deg", right)):
            if not (math.isfinite(v) and c.theta_min_deg <= v <= c.theta_max_deg):
                raise SimError(
                    f"Servo.reset: {name} = {v} is outside [{c.theta_min_deg}, {c.theta_max_deg}]"
                )
        self._true = np.array([left, right])
        self._target = self._true.copy()
        self._home = self._true.copy()
        self.time_s = float(time_s)

    @property
    def true_deg(self) -> tuple[float, float]:
        """True ``(left, right)`` angles (what the renderer should use)."""
        return float(self._true[0]), float(self._true[1])

    @property
    def target_deg(self) -> tuple[float, float]:
        """Commanded ``(left, right)`` target angles."""
        return float(self._target[0]), float(self._target[1])

    def read_encoders(self) -> tuple[float, float]:
        """Encoder readings ``(left, right)``: true angle + noise, quantised."""
        c = self.config
        v = self._true.copy()
        if c.encoder_noise_deg > 0:
            v = v + self.rng.normal(0.0, c.encoder_noise_deg, size=2)
        if c.encoder_resolution_deg > 0:
            v = np.round(v / c.encoder_resolution_deg) * c.encoder_resolution_deg
        return float(v[0]), float(v[1])

    def step(self, step_deg: float) -> ServoStep:
        """Apply one control output (minus = verge, plus = diverge) and advance the clock."""
        try:
            cmd = float(step_deg)
        except (TypeError, ValueError):
            raise SimError(f"Servo.step: step_deg must be a number, got {step_deg!r}") from None
        if not math.isfinite(cmd):
            raise SimError(f"Servo.step: step_deg must be finite, got {step_deg!r}")
        c = self.config
        clipped = False
        returned = False
        s = cmd
        if abs(s) > c.max_step_deg:
            s = math.copysign(c.max_step_deg, s)
            clipped = True
        new = self._target - s
        if np.any(new < c.theta_min_deg) or np.any(new > c.theta_max_deg):
            clipped = True
            if c.on_limit == "return":
                new = self._home.copy()
                returned = True
            else:
                new = np.clip(new, c.theta_min_deg, c.theta_max_deg)
        applied = self._target - new
        moved = float(np.max(np.abs(new - self._true)))
        move_time = 0.0
        if moved > 0:
            move_time = (
                moved / c.speed_deg_per_s if math.isfinite(c.speed_deg_per_s) else 0.0
            ) + c.settle_s
        dt = move_time + c.frame_period_s
        self._target = new
        if c.lag_tau_s > 0:
            self._true = self._true + (new - self._true) * (1.0 - math.exp(-dt / c.lag_tau_s))
        else:
            self._true = new.copy()
        self.time_s += dt
        enc = self.read_encoders()
        return ServoStep(
            command_step_deg=cmd,
            applied_step_deg=float(np.mean(applied)),
            clipped=clipped,
            returned=returned,
            theta_left_deg=enc[0],
            theta_right_deg=enc[1],
            time_s=self.time_s,
            move_time_s=move_time,
        )
