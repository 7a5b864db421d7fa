"""Safety guard below the controller: limits, watchdog, plausibility, lost frames, arming.

The guard sits between the control loop and the :class:`~fuzzytune.hardware.head.HeadDriver`
and is the only way the loop moves the head (:meth:`SafetyGuard.command`). It

- clips every target to the axis limits — vergence axes never below 0 (the head may not
  diverge past parallel axes, paper Section IV) — and to the axis rate limit
  (``max_rate_deg_s`` × time since the last command);
- refuses to move a real (CANopen) head unless it was built with ``arm=True``;
- stops (raises :class:`~fuzzytune.errors.SafetyStop`) when an encoder frame or an image is
  older than the watchdog deadline, when an encoder reads outside its limits (plus a margin)
  or jumps implausibly, when a commanded axis' encoder stays bit-identical over several fresh
  frames (stuck encoder), or when too many encoder frames were lost.

Drive faults (EMCY) and heartbeat loss are raised by the driver itself
(:class:`~fuzzytune.errors.HeadFaultError`, :class:`~fuzzytune.errors.HeadTimeoutError`);
the loop turns every :class:`~fuzzytune.errors.HeadError` into a controlled stop.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from fuzzytune.errors import SafetyStop
from fuzzytune.hardware.config import AXES, VERGENCE_AXES, HeadConfig
from fuzzytune.hardware.head import Encoders, HeadDriver, HeadHealth

__all__ = ["SafetyGuard", "Limited"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Limited:
    """A target after the guard.

    Attributes
    ----------
    target_deg : dict[str, float]
        What is sent to the head, deg.
    clipped : bool
        Some axis was changed by a position or rate limit.
    reasons : tuple of str
        One text per change (``"left: below 0 deg (-0.400 → 0.000)"``).
    """

    target_deg: dict[str, float]
    clipped: bool
    reasons: tuple[str, ...] = ()


@dataclass
class _AxisWatch:
    last_deg: float | None = None
    last_t: float | None = None
    same_count: int = 0


@dataclass
class SafetyGuard:
    """Per-axis limits and the watchdog for one run.

    Parameters
    ----------
    config : HeadConfig
        Limits (``[axes.*]``) and thresholds (``[guard]``).
    arm : bool
        Allow real motion (a CANopen head). Without it only sim and dry-run heads move.
    clock : callable
        Monotonic clock, s.
    """

    config: HeadConfig
    arm: bool = False
    clock: Callable[[], float] = time.monotonic
    clipped_count: int = 0
    lost_frames: int = 0
    _watch: dict[str, _AxisWatch] = field(default_factory=dict)
    _last_target: dict[str, float] | None = None
    _last_command_t: float | None = None
    _last_image_t: float | None = None

    def __post_init__(self) -> None:
        self._watch = {a: _AxisWatch() for a in AXES}

    # ------------------------------------------------------------------ commands
    def limit(self, target_deg: Mapping[str, float], current: Encoders) -> Limited:
        """Clip a target to position and rate limits.

        Parameters
        ----------
        target_deg : mapping axis → deg
            Wanted targets (axes left out are not touched).
        current : Encoders
            Present reading; the rate limit is taken from the last target sent (or from the
            reading for the first command).
        """
        now = self.clock()
        dt_s = None if self._last_command_t is None else max(0.0, now - self._last_command_t)
        out: dict[str, float] = {}
        reasons: list[str] = []
        for axis, want in target_deg.items():
            a = self.config.axes[axis]
            if not math.isfinite(want):
                raise SafetyStop(f"guard: {axis}: commanded angle is not finite ({want!r})")
            value = want
            lo, hi = a.floor_deg, a.max_deg
            if value < lo:
                why = (
                    "below 0 deg (no divergence past parallel)"
                    if lo == 0 and a.name in VERGENCE_AXES
                    else f"below min_deg {lo:g}"
                )
                reasons.append(f"{axis}: {why} ({want:.3f} -> {lo:.3f})")
                value = lo
            elif value > hi:
                reasons.append(f"{axis}: above max_deg {hi:g} ({want:.3f} -> {hi:.3f})")
                value = hi
            g = self.config.guard
            if axis in VERGENCE_AXES and math.isfinite(g.max_step_deg):
                ref = (self._last_target or {}).get(axis, current.angles_deg[axis])
                if abs(value - ref) > g.max_step_deg:
                    limited = ref + math.copysign(g.max_step_deg, value - ref)
                    reasons.append(
                        f"{axis}: step above max_step_deg {g.max_step_deg:g}"
                        f" ({value:.3f} -> {limited:.3f})"
                    )
                    value = limited
            if dt_s is not None:
                ref = (self._last_target or {}).get(axis, current.angles_deg[axis])
                max_step = a.max_rate_deg_s * dt_s
                if abs(value - ref) > max_step:
                    limited = ref + math.copysign(max_step, value - ref)
                    reasons.append(
                        f"{axis}: rate above {a.max_rate_deg_s:g} deg/s"
                        f" ({value:.3f} -> {limited:.3f})"
                    )
                    value = limited
            out[axis] = value
        if reasons:
            self.clipped_count += 1
            log.info("guard: %s", "; ".join(reasons))
        return Limited(out, bool(reasons), tuple(reasons))

    def command(
        self, head: HeadDriver, target_deg: Mapping[str, float], current: Encoders
    ) -> Limited:
        """Limit ``target_deg`` and send it to ``head`` (the loop's only way to move it)."""
        if head.backend == "canopen" and not self.arm:
            raise SafetyStop(
                "guard: refusing to move a real head without arm=True (fuzzytune run --arm)"
            )
        limited = self.limit(target_deg, current)
        head.command(limited.target_deg)
        if head.backend != "dry-run":  # a dry run moves nothing: no target to track
            self._last_target = {**(self._last_target or {}), **limited.target_deg}
            self._last_command_t = self.clock()
        return limited

    # ------------------------------------------------------------------ watchdog
    def note_image(self, time_s: float | None = None) -> None:
        """Record that a fresh image pair arrived (monotonic time, s)."""
        self._last_image_t = self.clock() if time_s is None else time_s

    def check_image(self, requested_s: float) -> None:
        """Stop unless an image pair arrived within the watchdog deadline of ``requested_s``.

        Parameters
        ----------
        requested_s : float
            Monotonic time the grab was asked for, s.
        """
        deadline = self.config.guard.watchdog_s
        if self._last_image_t is None or self._last_image_t < requested_s:
            waited = self.clock() - requested_s
            raise SafetyStop(f"guard: watchdog: no image {waited:.3f} s after the grab request")
        late = self._last_image_t - requested_s
        if late > deadline:
            raise SafetyStop(
                f"guard: watchdog: the image pair took {late:.3f} s (deadline {deadline:g} s)"
            )

    def check_encoders(self, enc: Encoders, health: HeadHealth | None = None) -> None:
        """Stop on a stale, implausible, jumping or stuck encoder, or too many lost frames.

        Raises
        ------
        SafetyStop
            ``reason`` names the axis and the numbers.
        """
        g = self.config.guard
        now = self.clock()
        for axis in AXES:
            a = self.config.axes[axis]
            value = enc.angles_deg[axis]
            t = enc.time_s[axis]
            age = now - t
            if age > g.watchdog_s:
                raise SafetyStop(
                    f"guard: watchdog: no fresh encoder frame from {axis} for {age:.3f} s"
                    f" (deadline {g.watchdog_s:g} s)"
                )
            lo = min(a.floor_deg, a.min_deg) if axis in VERGENCE_AXES else a.min_deg
            if not math.isfinite(value) or not (
                lo - g.limit_margin_deg <= value <= a.max_deg + g.limit_margin_deg
            ):
                raise SafetyStop(
                    f"guard: implausible encoder {axis} = {value:.3f} deg (limits"
                    f" [{lo:g}, {a.max_deg:g}] ± {g.limit_margin_deg:g} deg)"
                )
            w = self._watch[axis]
            if w.last_t is not None and w.last_deg is not None and t != w.last_t:  # a fresh frame
                if abs(value - w.last_deg) > g.max_encoder_jump_deg:
                    raise SafetyStop(
                        f"guard: implausible encoder jump on {axis}: {w.last_deg:.3f} ->"
                        f" {value:.3f} deg (max {g.max_encoder_jump_deg:g} deg)"
                    )
                target = (self._last_target or {}).get(axis)
                if (
                    target is not None
                    and value == w.last_deg
                    and abs(target - value) > g.stuck_tolerance_deg
                ):
                    w.same_count += 1
                    if w.same_count >= g.stuck_reads:
                        raise SafetyStop(
                            f"guard: stuck encoder on {axis}: {value:.3f} deg for"
                            f" {w.same_count} frames while commanded to {target:.3f} deg"
                        )
                else:
                    w.same_count = 0
            w.last_deg, w.last_t = value, t
        if health is not None:
            self.lost_frames = health.total_lost_frames
            if self.lost_frames > g.max_lost_frames:
                raise SafetyStop(
                    f"guard: {self.lost_frames} encoder frames lost"
                    f" (max {g.max_lost_frames}): {health.lost_frames}"
                )
