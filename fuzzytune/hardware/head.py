"""Head driver interface (template method) and the two backends without CAN: sim and dry-run.

:class:`HeadDriver` does the checks, state bookkeeping and logging once; a backend implements
the underscore methods (``_open``, ``_enable``, ``_read``, ``_command``, ``_stop``,
``_disable``, ``_close``), as :class:`can.BusABC` does with ``recv``/``_recv_internal``.

Backends
--------
- :class:`SimHead` — the virtual head: each axis follows its command with a first-order lag,
  no CAN at all (tests, benchmarks, the tuner's simulations).
- :class:`DryRunHead` — the default of ``fuzzytune run``: logs every command and moves
  nothing. It may read the encoders of a real head (``reader``) without ever enabling it.
- :class:`~fuzzytune.hardware.canopen_head.CanopenHead` — CiA 402 drives over CANopen.

:func:`fuzzytune.hardware.backends.make_head` builds the one a head file asks for (this module
imports no backend: ``canopen_head`` imports it, not the other way round).

All angles are in degrees, project convention (per-camera ``theta_deg`` positive inward),
keyed by axis name (:data:`~fuzzytune.hardware.config.AXES`).
"""

from __future__ import annotations

import enum
import logging
import math
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import cast

from fuzzytune.errors import HeadError, HeadFaultError
from fuzzytune.hardware.config import AXES, HeadConfig

__all__ = [
    "HeadState",
    "Encoders",
    "HeadHealth",
    "HeadDriver",
    "SimHead",
    "DryRunHead",
]

log = logging.getLogger(__name__)


class HeadState(enum.Enum):
    """Life cycle of a :class:`HeadDriver`."""

    CLOSED = "closed"  #: not connected yet
    DISABLED = "disabled"  #: connected, encoders readable, power stage off
    ENABLED = "enabled"  #: drives in Operation Enabled, commands accepted
    STOPPED = "stopped"  #: halted and holding position; ``enable()`` again to move
    FAULT = "fault"  #: a drive reported a fault; ``reset_fault()`` then ``enable()``
    SHUT_DOWN = "shut down"  #: drives disabled, bus closed; final


@dataclass(frozen=True)
class Encoders:
    """One reading of the four encoders.

    Attributes
    ----------
    angles_deg : dict[str, float]
        Axis → angle, deg (project convention).
    time_s : dict[str, float]
        Axis → :func:`time.monotonic` time the value was received, s.
    """

    angles_deg: dict[str, float]
    time_s: dict[str, float]

    @property
    def theta_left_deg(self) -> float:
        """Left camera's vergence angle, deg (positive inward)."""
        return self.angles_deg["left"]

    @property
    def theta_right_deg(self) -> float:
        """Right camera's vergence angle, deg (positive inward)."""
        return self.angles_deg["right"]

    def age_s(self, now_s: float | None = None) -> float:
        """Age of the oldest axis value, s (monotonic clock)."""
        now_s = time.monotonic() if now_s is None else now_s
        return now_s - min(self.time_s.values())


@dataclass
class HeadHealth:
    """Counters a backend keeps for the guard and the report.

    Attributes
    ----------
    lost_frames : dict[str, int]
        Axis → encoder frames that never arrived.
    emcy : list[str]
        Readable text of every emergency message received, oldest first.
    heartbeat_age_s : dict[str, float]
        Axis → seconds since the last heartbeat (empty when the backend has none).
    warnings : dict[str, list[str]]
        Axis → EMCY warnings (e.g. CAN error passive) the drive has not reset yet.
    """

    lost_frames: dict[str, int] = field(default_factory=dict)
    emcy: list[str] = field(default_factory=list)
    heartbeat_age_s: dict[str, float] = field(default_factory=dict)
    warnings: dict[str, list[str]] = field(default_factory=dict)

    @property
    def total_lost_frames(self) -> int:
        """Sum of lost frames over all axes."""
        return sum(self.lost_frames.values())


class HeadDriver(ABC):
    """The one interface to a 4-axis stereo head.

    Public methods check the life-cycle state and the inputs, log, and call the backend's
    underscore methods. A driver is a context manager; leaving the block calls
    :meth:`shutdown`, which is idempotent and leaves the drives disabled.

    Parameters
    ----------
    config : HeadConfig
        The head file (axes, limits, timing).
    """

    backend = "abstract"

    def __init__(self, config: HeadConfig) -> None:
        self.config = config
        self.state = HeadState.CLOSED
        self._lock = threading.RLock()
        self._last_command: dict[str, float] | None = None
        #: Texts of stop/disable failures already raised to the caller (shutdown logs only
        #: new ones: one cause, such as a lost bus, is said once).
        self._raised: set[str] = set()

    # ----------------------------------------------------------------- public API
    def open(self) -> None:
        """Connect (bus, NMT, PDO set-up): encoders become readable, power stays off."""
        with self._lock:
            if self.state is HeadState.SHUT_DOWN:
                raise HeadError(f"{self._name()}: head was shut down; make a new driver")
            if self.state is not HeadState.CLOSED:
                return
            log.info("%s: opening", self._name())
            self._open()
            self.state = HeadState.DISABLED

    def enable(self) -> None:
        """Power the drives up to Operation Enabled, holding their present position."""
        with self._lock:
            self.open()
            if self.state is HeadState.ENABLED:
                return
            log.info("%s: enabling", self._name())
            self._enable()
            self._last_command = None
            self.state = HeadState.ENABLED

    def read_encoders(self) -> Encoders:
        """Read the latest encoder values of the four axes.

        Raises
        ------
        HeadFaultError
            A drive is in fault (EMCY text in the message).
        HeadTimeoutError
            A drive's heartbeat or encoder frames stopped.
        """
        if self.state in (HeadState.CLOSED, HeadState.SHUT_DOWN):
            raise HeadError(
                f"{self._name()}: read_encoders() needs an open head ({self.state.value})"
            )
        try:
            return self._read()
        except HeadFaultError:
            with self._lock:
                # cast: another thread may have shut the head down since the check above
                if cast(HeadState, self.state) is not HeadState.SHUT_DOWN:
                    self.state = HeadState.FAULT  # no more commands until reset_fault()
            raise

    def command(self, angles_deg: Mapping[str, float]) -> dict[str, float]:
        """Command target angles, deg; axes left out keep their last target (or position).

        Parameters
        ----------
        angles_deg : mapping axis → float
            Targets in degrees, project convention. The safety guard sits above this call;
            the driver itself only refuses non-finite numbers and unknown axes.

        Returns
        -------
        dict[str, float]
            The full four-axis target that was sent.
        """
        with self._lock:
            if self.state is not HeadState.ENABLED:
                raise HeadError(
                    f"{self._name()}: command() needs an enabled head, state is {self.state.value}"
                )
            for axis, value in angles_deg.items():
                if axis not in AXES:
                    raise HeadError(
                        f"{self._name()}: unknown axis {axis!r}; expected one of {AXES}"
                    )
                if not isinstance(value, int | float) or not math.isfinite(value):
                    raise HeadError(
                        f"{self._name()}: command {axis}: expected a finite angle, got {value!r}"
                    )
            if self._last_command is None:
                self._last_command = dict(self._read().angles_deg)
            target = {**self._last_command, **{a: float(v) for a, v in angles_deg.items()}}
            log.debug("%s: command %s", self._name(), target)
            self._command(target)
            self._last_command = target
            return dict(target)

    def stop(self) -> None:
        """Halt every axis where it is (controlled stop); power stays on."""
        with self._lock:
            if self.state is not HeadState.ENABLED:
                return
            log.info("%s: stop", self._name())
            try:
                self._stop()
            except Exception as err:
                self._raised.add(str(err))
                raise
            self.state = HeadState.STOPPED

    def disable(self) -> None:
        """Switch the power stages off (CiA 402 Switch on disabled)."""
        with self._lock:
            if self.state in (HeadState.CLOSED, HeadState.SHUT_DOWN, HeadState.DISABLED):
                return
            log.info("%s: disable", self._name())
            try:
                self._disable()
            except Exception as err:
                self._raised.add(str(err))
                raise
            self.state = HeadState.DISABLED

    def reset_fault(self) -> None:
        """Clear a drive fault (CiA 402 fault reset); the head is disabled afterwards."""
        with self._lock:
            self.open()
            log.info("%s: fault reset", self._name())
            self._reset_fault()
            self.state = HeadState.DISABLED

    def health(self) -> HeadHealth:
        """Counters for the guard: lost frames, EMCY texts, heartbeat ages."""
        return HeadHealth()

    def info(self) -> dict[str, object]:
        """Static facts about the head and its drives (for ``fuzzytune head info``)."""
        return {"backend": self.backend, "name": self.config.name, "state": self.state.value}

    def shutdown(self) -> None:
        """Stop, disable and close; idempotent, never raises, leaves the drives disabled."""
        with self._lock:
            if self.state is HeadState.SHUT_DOWN:
                return
            if self.state is not HeadState.CLOSED:
                for step, action in (("stop", self._stop), ("disable", self._disable)):
                    if step == "stop" and self.state is not HeadState.ENABLED:
                        continue
                    try:
                        action()
                    except Exception as err:  # keep going: the drives must end disabled
                        if str(err) not in self._raised:  # the caller has it already
                            log.error("%s: shutdown: %s failed: %s", self._name(), step, err)
            try:
                self._close()
            except Exception as err:
                log.error("%s: shutdown: close failed: %s", self._name(), err)
            self.state = HeadState.SHUT_DOWN
            log.info("%s: shut down", self._name())

    def __enter__(self) -> HeadDriver:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.shutdown()

    def __del__(self) -> None:  # pragma: no cover - last resort
        try:
            if getattr(self, "state", HeadState.SHUT_DOWN) is not HeadState.SHUT_DOWN:
                self.shutdown()
        except Exception:
            pass

    # ----------------------------------------------------------------- backend hooks
    def _name(self) -> str:
        return f"{self.backend} head {self.config.name!r}"

    @abstractmethod
    def _open(self) -> None: ...

    @abstractmethod
    def _enable(self) -> None: ...

    @abstractmethod
    def _read(self) -> Encoders: ...

    @abstractmethod
    def _command(self, target_deg: dict[str, float]) -> None: ...

    @abstractmethod
    def _stop(self) -> None: ...

    @abstractmethod
    def _disable(self) -> None: ...

    def _reset_fault(self) -> None:
        return None

    @abstractmethod
    def _close(self) -> None: ...


class SimHead(HeadDriver):
    """The virtual head without CAN: each axis follows its target with a first-order lag.

    Parameters
    ----------
    config : HeadConfig
        Axes and limits (``home_deg`` is the start position unless ``start_deg`` says).
    time_constant_s : float
        Lag of every axis, s; 0 moves instantly. Defaults to ``config.sim.time_constant_s``.
    start_deg : mapping, optional
        Axis → start angle, deg.
    clock : callable
        Monotonic clock in seconds (inject a simulated one in tests).
    """

    backend = "sim"

    def __init__(
        self,
        config: HeadConfig,
        *,
        time_constant_s: float | None = None,
        start_deg: Mapping[str, float] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(config)
        if time_constant_s is None:
            time_constant_s = config.sim.time_constant_s if config.sim else 0.0
        if time_constant_s < 0:
            raise HeadError(f"SimHead: time_constant_s: expected >= 0, got {time_constant_s}")
        self.time_constant_s = float(time_constant_s)
        self._clock = clock
        start = {a: config.axes[a].home_deg for a in AXES}
        start.update(start_deg or {})
        self._pos = dict(start)
        self._target = dict(start)
        self._t = clock()
        self._powered = False

    def _advance(self) -> float:
        now = self._clock()
        dt = max(0.0, now - self._t)
        self._t = now
        if self._powered:
            k = 1.0 if self.time_constant_s == 0 else 1.0 - math.exp(-dt / self.time_constant_s)
            for a in AXES:
                self._pos[a] += (self._target[a] - self._pos[a]) * k
        return now

    def _open(self) -> None:
        self._t = self._clock()

    def _enable(self) -> None:
        self._advance()
        self._target = dict(self._pos)
        self._powered = True

    def _read(self) -> Encoders:
        now = self._advance()
        return Encoders(dict(self._pos), dict.fromkeys(AXES, now))

    def _command(self, target_deg: dict[str, float]) -> None:
        self._advance()
        self._target = dict(target_deg)

    def _stop(self) -> None:
        self._advance()
        self._target = dict(self._pos)

    def _disable(self) -> None:
        self._advance()
        self._powered = False

    def _close(self) -> None:
        self._powered = False


class DryRunHead(HeadDriver):
    """Logs every command and moves nothing (the default of ``fuzzytune run``).

    Parameters
    ----------
    config : HeadConfig
        The head file.
    reader : HeadDriver, optional
        A real backend whose encoders are read; it is opened but never enabled. Without
        it the encoders stay at each axis's ``home_deg`` (or ``start_deg``).
    start_deg : mapping, optional
        Axis → angle reported when there is no reader, deg.
    """

    backend = "dry-run"

    def __init__(
        self,
        config: HeadConfig,
        *,
        reader: HeadDriver | None = None,
        start_deg: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__(config)
        self.reader = reader
        self._pos = {a: config.axes[a].home_deg for a in AXES}
        self._pos.update(start_deg or {})
        self.commands: list[dict[str, float]] = []

    def _open(self) -> None:
        if self.reader is not None:
            self.reader.open()

    def _enable(self) -> None:
        log.warning("%s: dry run: drives are NOT enabled; commands are only logged", self._name())

    def _read(self) -> Encoders:
        if self.reader is not None:
            return self.reader.read_encoders()
        return Encoders(dict(self._pos), dict.fromkeys(AXES, time.monotonic()))

    def _command(self, target_deg: dict[str, float]) -> None:
        self.commands.append(dict(target_deg))
        log.info(
            "%s: dry run: would command %s",
            self._name(),
            ", ".join(f"{a}={v:.3f} deg" for a, v in target_deg.items()),
        )

    def _stop(self) -> None:
        log.info("%s: dry run: stop", self._name())

    def _disable(self) -> None:
        return None

    def _close(self) -> None:
        if self.reader is not None:
            self.reader.shutdown()

    def health(self) -> HeadHealth:
        return self.reader.health() if self.reader is not None else HeadHealth()
