"""CANopen backend of the head: four CiA 402 drives through the ``canopen`` package.

Bring-up (:meth:`CanopenHead.open`): python-can bus (``bus.options`` checked against the
interface, :func:`check_bus_options`) → canopen ``Network``; per axis its object dictionary
(the axis' EDS/DCF through :mod:`fuzzytune.hardware.eds`, or the built-in one) checked for
what the head needs, then an SDO probe of 0x1000 (device type, must be CiA 402), identity
0x1018 against the head file or the EDS, supported modes 0x6502 (canopen's
``BaseNode402.is_op_mode_supported``), NMT pre-operational, heartbeat producer time (0x1017),
the PDO mapping of ``[canopen.pdo]`` written by SDO and read back (default RPDO1 =
controlword 0x6040 + target 0x607A, TPDO1 = statusword 0x6041 + position actual 0x6064 on
every SYNC); the loop packs and unpacks PDOs with :class:`~fuzzytune.hardware.pdo.PdoLayout`
built from the read-back mapping.

The fail-safe is set, not assumed: each drive's reaction to losing its master, the abort
connection option code 0x6007 (CiA 402-2 §8.4.1; vendors ship 0 = "no action"), is written
with the axis' ``abort_connection_option`` (default 2, disable voltage) and read back, and
0x1029:01 (communication error behaviour, where the drive has it) is set to 0 (NMT
pre-operational); a drive on which either cannot be set is refused in one line. Then how the
drive supervises fuzzytune (``supervision``, :func:`fuzzytune.hardware.eds.check_axis_od`):
a heartbeat consumer 0x1016:01 on the master's heartbeat (0x700 + ``master_node_id``), or node
guarding, guard time 0x100C and life time factor 0x100D, fuzzytune sending the guarding
requests; both read back. Cycle timing: 0x1006 (communication cycle period, µs) and, in CSP,
0x60C2 (interpolation time period, mantissa x 10^index s) from ``sync_period_s``, read back.
Then the cycle starts, supervision is armed, NMT operational, and a wait for the first TPDO
of every drive.

SYNC (COB-ID 0x80) comes from python-can's ``bus.send_periodic`` where the interface
implements it natively (socketcan: a kernel broadcast-manager task, timed by the kernel, not
by Python) and from fuzzytune's own cycle thread elsewhere (``sync="auto"``; ``"thread"`` and
``"periodic"`` force one; ``benchmarks/bench_head_loop.py`` measures both). The master's
heartbeat and the guarding requests always come from fuzzytune's cycle thread, and only while
the control loop is alive: a powered head whose loop has not called the driver for
``LOOP_SILENCE_WATCHDOGS`` x ``guard.watchdog_s`` withholds them, so a hung loop (or a stopped
or killed process) is seen by every drive within its supervision timeout after that — a
kernel-timed heartbeat would outlive it. That is
also why the guarding requests are not canopen's ``NmtMaster.start_node_guarding`` (a
``bus.send_periodic`` task: on socketcan the kernel goes on guarding a drive for a process
that hangs or is stopped with Ctrl-Z); the answers arrive on 0x700 + node id as heartbeats
do, and canopen's ``NmtMaster`` records them as for a heartbeat.

Enable (:meth:`CanopenHead.enable`): modes of operation 0x6060 (1 = PP, 8 = CSP), PP profile
velocity (capped at each axis' ``max_rate_deg_s``) and acceleration, **target 0x607A :=
position actual 0x6064** (otherwise a stale target would be followed the moment the drive is
enabled), then the CiA 402 power state machine
Switch on disabled → Ready to switch on → Switched on → Operation enabled through the
controlword, each transition with a deadline (``state_timeout_s``, monotonic clock) that
raises :class:`~fuzzytune.errors.HeadTimeoutError` naming the last state seen.

Why the state machine is ours and not ``canopen.profiles.p402.BaseNode402.state``: its
timeouts are class constants, not the head file's; a timeout is a bare ``RuntimeError``
without axis, state or controlword; a drive in FAULT is waited on until that timeout instead
of reported with its EMCY text; the statusword comes from the TPDO cache (ours is read by SDO
during transitions, fresh by construction); it does not set the target to the actual
position before enabling; its ``reset_from_fault`` is marked FIXME (always runs into its
timeout). The nodes *are* ``BaseNode402`` objects, used for the supported-modes check, and
its ``State402`` tables are the tests' oracle for :mod:`fuzzytune.hardware.cia402`.

Run: the cycle thread (absolute monotonic deadlines, ``sync_period_s``) sends the CSP
set-points (and SYNC in the thread variant); targets go by RPDO — PP: a new-set-point edge
with "change immediately" per command; CSP: every cycle the set-point moves toward the
commanded goal by at most ``max_rate_deg_s`` x period (the drive applies the latest at each
SYNC, so it never gets a jump; with the periodic SYNC the two are not phase-locked, and a
drive may see one step twice or two steps at once). Encoders come from the TPDO cache; the
heartbeat and EMCY consumers feed :meth:`CanopenHead.read_encoders`, which raises
:class:`~fuzzytune.errors.HeadFaultError` (EMCY text from
:func:`fuzzytune.hardware.cia402.emcy_text`) or ``HeadTimeoutError``, and
:class:`~fuzzytune.errors.HeadError` once the cycle thread has died. Lost TPDOs are counted
against the SYNCs sent (periodic SYNC: against the SYNC periods elapsed).

Faults mean what they say: an EMCY is classified by :func:`~fuzzytune.hardware.cia402.emcy_severity`
(0x0000 error reset clears the warnings; a warning such as 0x8120 CAN error passive is logged
and kept in :meth:`CanopenHead.health`; any other code, or a statusword in FAULT, stops the
run naming the drive and the code); a heartbeat (or guarding answer) whose NMT state is not
OPERATIONAL after start-up (a drive reset: boot-up; pre-operational; stopped) stops the run at
once with its own line; a lost bus is one short line, once (the receive thread's errors are
handled by a listener, never a thread traceback).

Fail safe: halt and disable try every axis whatever fails on the way (a bus error ends the
attempt: the bus is gone, said once); if fuzzytune falls silent (bus-off, a dead thread, a
hung loop, SIGKILL) the drives' supervision stops them with their 0x6007 reaction. A clean
close clears the supervision first.

Raw CAN traffic is logged with python-can's :class:`can.Logger` (:func:`open_can_log`):
``.log``/``.asc`` flushed after every frame (readable after SIGKILL), ``.blf`` buffered
(complete only after a clean stop).

With :mod:`fuzzytune.hardware.sim_drive` and :mod:`fuzzytune.hardware.eds`, the only
fuzzytune modules that import ``can``/``canopen``.
"""

from __future__ import annotations

import contextlib
import difflib
import importlib
import inspect
import logging
import math
import re
import struct
import threading
import time
from pathlib import Path
from typing import Any, cast

import can
import canopen
from canopen.emcy import EmcyError
from canopen.profiles.p402 import BaseNode402

from fuzzytune.errors import HeadError, HeadFaultError, HeadInitError, HeadTimeoutError
from fuzzytune.hardware.cia402 import (
    ABORT_CONNECTION_OPTIONS,
    CW,
    ENABLE_PATH,
    MODES_OF_OPERATION,
    NMT_STATES,
    OD,
    Command,
    PowerState,
    decode_statusword,
    emcy_severity,
    emcy_text,
    interpolation_period,
)
from fuzzytune.hardware.config import AXES, SYNC_SOURCES, AxisConfig, HeadConfig
from fuzzytune.hardware.eds import (
    check_axis_od,
    data_type_bits,
    eds_identity,
    load_od,
    transmission_type,
    writable,
)
from fuzzytune.hardware.head import Encoders, HeadDriver, HeadHealth, HeadState
from fuzzytune.hardware.pdo import PdoLayout, mapping_writes, object_label
from fuzzytune.hardware.sim_drive import build_cia402_od

__all__ = [
    "CanopenHead",
    "scan",
    "scan_nodes",
    "identity_problems",
    "open_can_log",
    "check_bus_options",
    "native_periodic",
    "native_periodic_interface",
    "sync_plan",
    "LOG_FORMATS",
    "KILL_SAFE_LOG_FORMATS",
]

log = logging.getLogger(__name__)

#: Poll interval while waiting for a power-state transition, s.
STATE_POLL_S = 0.001
#: Receive-thread wake-up period, s: bounds how long closing the bus takes.
NOTIFIER_CYCLE_S = 0.05
#: Longest wait for the first TPDO of every drive after NMT start, s (at least).
FIRST_TPDO_TIMEOUT_S = 0.5

_CW = (OD.CONTROLWORD, 0)
_SW = (OD.STATUSWORD, 0)
_TARGET = (OD.TARGET_POSITION, 0)
_POSITION = (OD.POSITION_ACTUAL, 0)
_MODE = (OD.MODES_OF_OPERATION, 0)
#: NMT state byte of the master's own heartbeat: 0x05 = operational.
MASTER_HEARTBEAT_STATE = 0x05
#: 0x1029:01 communication error behaviour written where a drive has it: 0 = NMT
#: pre-operational (PDOs stop) when the drive loses its master (CiA 301 §7.5.2.32).
COMM_ERROR_BEHAVIOUR = 0
#: A powered head whose control loop has not called the driver for this many
#: ``guard.watchdog_s`` withholds the master's heartbeat and guarding requests. Twice the
#: guard's own deadline: a loop that comes back is stopped by the guard anyway; this is for
#: one that does not come back, and must not fire on a loop merely starved by a busy machine.
LOOP_SILENCE_WATCHDOGS = 2.0
#: CAN log formats ``--can-log`` accepts (python-can writers) and those that survive a kill:
#: ``.log`` and ``.asc`` are text written line by line (flushed per frame here); ``.blf``
#: compresses frames into containers written when full and finishes the header on close, so
#: a killed process leaves a file ``can.LogReader`` cannot read to the end.
LOG_FORMATS = (".log", ".asc", ".blf")
KILL_SAFE_LOG_FORMATS = (".log", ".asc")


class _SafeLog(can.Listener):
    """Wraps a log writer so that a writer error never stops the bus thread.

    A channel name the format cannot store (BLF wants a number; a virtual channel is a
    string) is dropped from the frame; any other error disables the log with one error line.
    """

    def __init__(self, writer: can.Listener, path: Path, *, flush: bool = False) -> None:
        self.writer = writer
        self.path = path
        self.failed = False
        self.stopped = False
        self._file = getattr(writer, "file", None) if flush else None

    def on_message_received(self, msg: can.Message) -> None:
        if self.failed:
            return
        try:
            self.writer.on_message_received(msg)
            if self._file is not None:
                self._file.flush()  # on disk before the next frame: survives a kill
        except (struct.error, OverflowError, ValueError, TypeError):
            try:
                plain = can.Message(
                    timestamp=msg.timestamp,
                    arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id,
                    is_remote_frame=msg.is_remote_frame,
                    is_error_frame=msg.is_error_frame,
                    is_rx=msg.is_rx,
                    dlc=msg.dlc,
                    data=msg.data,
                )
                self.writer.on_message_received(plain)
                if self._file is not None:
                    self._file.flush()
            except Exception as err:
                self._fail(err)
        except Exception as err:
            self._fail(err)

    def _fail(self, err: Exception) -> None:
        self.failed = True
        log.error("%s: CAN log stopped: %s", self.path, err)

    def stop(self) -> None:
        """Idempotent: the notifier stops its listeners on disconnect, the driver again."""
        if not self.stopped:
            self.stopped = True
            self.writer.stop()


def open_can_log(path: str | Path) -> tuple[can.Listener, Any]:
    """A python-can :class:`can.Logger` writing raw CAN frames to ``path`` (suffix = format).

    ``.log`` (candump -L) and ``.asc`` (Vector ASCII) are text: the writer's file is flushed
    after every frame, so a killed process leaves a file :class:`can.LogReader` reads up to
    the last frame. ``.blf`` (binary, compressed) collects frames in containers written when
    full and completes its header on a clean stop only: not safe against a kill.

    Returns
    -------
    (listener, None)
        Stop the listener when done (the second item is kept for callers that closed a file).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in LOG_FORMATS:
        raise HeadError(
            f"{path}: CAN log: expected a {', '.join(LOG_FORMATS)} file,"
            f" got {suffix or 'no suffix'!r}"
        )
    if path.exists() or path.is_symlink():
        raise HeadError(f"{path}: CAN log: exists; choose another file")
    try:
        writer = can.Logger(str(path))
    except (ValueError, OSError) as err:
        raise HeadError(f"{path}: CAN log: cannot write: {err}") from None
    return _SafeLog(writer, path, flush=suffix in KILL_SAFE_LOG_FORMATS), None


class _Cycle(threading.Thread):
    """fuzzytune's cycle: every ``period_s``, on absolute monotonic deadlines (a late cycle is
    skipped, not bunched), call ``tick()`` (CSP set-points), ``send_sync()`` (the thread
    variant of SYNC; None when python-can sends it) and ``supervise()`` (the master's
    heartbeat and the guarding requests, each when due and only while the loop is alive).
    One thread for all on purpose: if it dies, the supervision stops too, and the drives stop
    themselves."""

    def __init__(self, period_s: float, tick, send_sync, supervise, on_error=None) -> None:
        super().__init__(name="fuzzytune-canopen-sync", daemon=True)
        self.period_s = period_s
        self.tick = tick
        self.send_sync = send_sync
        self.supervise = supervise
        self.on_error = on_error
        self.stopped = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        next_t = time.monotonic()
        while not self.stopped.is_set():
            try:
                self.supervise(time.monotonic())
                self.tick()
                if self.send_sync is not None:
                    self.send_sync()
            except BaseException as err:  # noqa: BLE001 - reported by the driver's next read
                self.error = err
                if self.on_error is not None:
                    self.on_error(err)
                else:
                    log.error("SYNC cycle stopped: %s", _one_line(err))
                return
            next_t += self.period_s
            now = time.monotonic()
            if next_t < now:  # late: skip the missed cycles
                next_t = now + self.period_s - ((now - next_t) % self.period_s)
            self.stopped.wait(next_t - now)

    def stop(self) -> None:
        self.stopped.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout=1.0)


class _RxErrors(can.Listener):
    """Handles the errors of python-can's receive thread (:class:`can.Notifier` calls
    ``on_error`` and goes on; without a handler it re-raises, ending the thread with a
    traceback on stderr). The first error is kept for the driver, which reports it once;
    retries are paced at the notifier's cycle so a dead bus does not spin a core."""

    def __init__(self, on_error) -> None:
        self._report = on_error

    def on_message_received(self, msg: can.Message) -> None:
        return None

    def on_error(self, exc: Exception) -> None:
        self._report(exc)
        time.sleep(NOTIFIER_CYCLE_S)


class _NoTraceback(logging.Filter):
    """python-can's thread-based cyclic task logs a send error with ``log.exception``
    before it calls ``on_error``: keep the line, drop the traceback (the driver reports the
    cause once)."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.exc_info = None
        record.exc_text = None
        return True


logging.getLogger("can.broadcastmanager").addFilter(_NoTraceback())


def native_periodic(bus: can.BusABC) -> bool:
    """The interface sends periodic frames itself (socketcan's kernel broadcast manager, some
    vendors' adapters), not python-can's fallback thread."""
    return type(bus)._send_periodic_internal is not can.BusABC._send_periodic_internal


def native_periodic_interface(interface: str) -> bool | None:
    """:func:`native_periodic` read from a python-can interface's class, without a bus; None
    when the interface cannot be imported here (unknown name, vendor library missing)."""
    try:
        module_name, class_name = can.interfaces.BACKENDS[interface]
        cls = getattr(importlib.import_module(module_name), class_name)
    except (KeyError, ImportError, AttributeError, OSError) as err:
        log.debug("interface %r not inspected: %s", interface, err)
        return None
    return cls._send_periodic_internal is not can.BusABC._send_periodic_internal


def sync_plan(config: HeadConfig) -> dict[str, object]:
    """Who will send SYNC for a head file, and why, without a bus (``head validate``,
    ``head info``): ``canopen.sync`` as written, the source it resolves to (``"thread"``,
    ``"periodic"``, or None when "auto" cannot tell because the interface cannot be
    imported here), the period and one line of explanation."""
    co = config.canopen
    interface = config.bus.interface
    if co.sync != "auto":
        source: str | None = co.sync
        why = "as canopen.sync says"
    else:
        native = native_periodic_interface(interface)
        if native is None:
            source, why = (
                None,
                f"auto: interface {interface!r} not importable here, decided at bring-up",
            )
        elif native:
            source, why = "periodic", f"auto: {interface!r} sends periodic frames natively"
        else:
            source = "thread"
            why = f"auto: {interface!r} has no native periodic send (python-can's is a thread)"
    text = {
        "thread": "fuzzytune's cycle thread",
        "periodic": "python-can's bus.send_periodic",
        None: "the interface's native periodic send, else fuzzytune's cycle thread",
    }[source]
    return {
        "sync": co.sync,
        "source": source,
        "sync_period_s": co.sync_period_s,
        "line": (
            f"SYNC every {co.sync_period_s * 1000:g} ms from {text} (canopen.sync ="
            f" {co.sync!r}; {why})"
        ),
    }


def _sdo_entry(node: canopen.RemoteNode, index: int, sub: int | None):
    """The SDO variable of ``index`` (a plain variable when ``sub`` is None or 0 and the
    object is one) or of ``index:sub``."""
    obj = node.sdo[index]
    if sub is None or (sub == 0 and hasattr(obj, "raw")):
        return obj
    return obj[sub]


def _one_line(err: BaseException) -> str:
    """``Type: message`` on one line (what a log line or a stop reason shows)."""
    text = " ".join(str(err).split()) or "(no message)"
    return text if isinstance(err, HeadError) else f"{type(err).__name__}: {text}"


class _Axis:
    """Per-axis bookkeeping (filled by the bus thread, read by the loop)."""

    __slots__ = (
        "name",
        "node",
        "cfg",
        "counts",
        "statusword",
        "t_rx",
        "t_heartbeat",
        "nmt_state",
        "fault",
        "sync_index",
        "lost_acc",
        "received",
        "goal",
        "setpoint",
        "od_source",
        "identity",
        "tpdos",
        "rpdos",
        "rpdo_values",
        "supervision",
        "supervision_timeout_s",
        "guard_period_s",
        "next_guard",
        "nmt_change",
        "toggle",
        "guard_error",
        "warnings",
    )

    def __init__(self, name: str, node: BaseNode402, cfg) -> None:
        self.name = name
        self.node = node
        self.cfg = cfg
        self.counts: int | None = None
        self.statusword = 0
        self.t_rx = 0.0
        self.t_heartbeat: float | None = None
        self.nmt_state: int | None = None
        self.fault: tuple[int, str] | None = None
        self.sync_index: int | None = None
        self.lost_acc = 0
        self.received = 0
        self.goal: float | None = None  # CSP: where the axis is going, counts
        self.setpoint: float | None = None  # CSP: the interpolated target sent at SYNC, counts
        self.od_source = "built-in CiA 402 dictionary"
        self.identity: dict[str, int | None] = {}
        self.tpdos: dict[int, PdoLayout] = {}  # COB-ID → layout, as read back from the drive
        self.rpdos: list[PdoLayout] = []  # controlword's PDO last
        self.rpdo_values: dict[tuple[int, int], int] = {}
        self.supervision = "heartbeat"  # or "node_guarding" (check_axis_od)
        self.supervision_timeout_s = 0.0  # the master's: no answer for this long -> stop
        self.guard_period_s = 0.0  # node guarding: seconds between guarding requests
        self.next_guard: float | None = None  # None: no guarding requests (yet, or any more)
        self.nmt_change: int | None = None  # NMT state of a heartbeat that was not OPERATIONAL
        self.toggle: int | None = None  # node guarding: toggle bit of the last answer
        self.guard_error: str | None = None  # node guarding: an answer that broke the protocol
        self.warnings: dict[int, str] = {}  # EMCY warnings not reset yet

    def label(self) -> str:
        return f"axis {self.name} (node {self.cfg.node_id})"


class CanopenHead(HeadDriver):
    """Four CiA 402 drives on a CAN bus.

    Parameters
    ----------
    config : HeadConfig
        Bus, node ids, units, limits, timing (``[bus]``, ``[canopen]``, ``[axes.*]``).
    network : canopen.Network, optional
        An already connected network (injected transport); default: open ``config.bus``.
    can_log : path, optional
        Write the raw CAN traffic there (see :func:`open_can_log`).
    sync : {"auto", "thread", "periodic"}, optional
        SYNC source: python-can's ``bus.send_periodic`` (``"periodic"``), fuzzytune's cycle
        thread (``"thread"``), or the first where the interface sends periodic frames natively
        (``"auto"``, :func:`native_periodic`). Default: the head file's ``canopen.sync``.
    """

    backend = "canopen"

    def __init__(
        self,
        config: HeadConfig,
        *,
        network: canopen.Network | None = None,
        can_log: str | Path | None = None,
        sync: str | None = None,
    ) -> None:
        super().__init__(config)
        sync = config.canopen.sync if sync is None else sync
        if sync not in SYNC_SOURCES:
            raise HeadError(f"CanopenHead: sync: expected one of {SYNC_SOURCES}, got {sync!r}")
        self.sync = sync
        #: The SYNC source in use once open: "thread" or "periodic".
        self.sync_source: str | None = None
        self._sync_task: Any = None
        self._sync_t0 = 0.0
        self._fed_t = time.monotonic()  # the control loop's last call into the driver
        self._withheld = False
        self._next_hb = 0.0
        self._rx_errors: _RxErrors | None = None
        self._bus_lost: str | None = None
        self._watch_nmt = False
        self._network = network
        self._own_network = network is None
        self._can_log = Path(can_log) if can_log is not None else None
        self._log_listener: can.Listener | None = None
        self._log_file = None
        self._axes: dict[str, _Axis] = {}
        self._by_cob: dict[int, _Axis] = {}
        self._syncs = 0
        self._emcy: list[str] = []
        self._cw_base = Command.DISABLE_VOLTAGE.controlword
        self._rx_lock = threading.Lock()
        self._cycle: _Cycle | None = None
        self._csp_lock = threading.Lock()  # CSP goals/set-points (the SYNC thread reads them)
        self._csp_active = False
        self._hb_callbacks: dict[str, Any] = {}

    # ------------------------------------------------------------------ helpers
    @property
    def network(self) -> canopen.Network:
        if self._network is None:
            raise HeadError(f"{self._name()}: not connected")
        return self._network

    def _sdo_read(self, ax: _Axis, index: int, sub: int | None = None) -> Any:
        self._feed()  # a long SDO sequence (enable, info) is the loop making progress
        try:
            return _sdo_entry(ax.node, index, sub).raw
        except canopen.SdoCommunicationError:
            raise HeadTimeoutError(
                f"{ax.label()}: no SDO response reading 0x{index:04X} within"
                f" {self.config.canopen.sdo_timeout_s:g} s (drive powered? node id right?)"
            ) from None
        except can.CanError as err:
            raise HeadError(self._note_bus_lost(err)) from None
        except KeyError:
            raise HeadInitError(
                f"{ax.label()}: 0x{index:04X}{f':{sub:02X}' if sub else ''} is not in"
                f" {ax.od_source} (reading)"
            ) from None
        except canopen.SdoAbortedError as err:
            raise HeadInitError(f"{ax.label()}: SDO read of 0x{index:04X} aborted: {err}") from None

    def _sdo_write(self, ax: _Axis, index: int, value: int, sub: int | None = None) -> None:
        self._feed()
        try:
            entry = _sdo_entry(ax.node, index, sub)
            try:
                data = entry.od.encode_raw(value)
            except (ValueError, OverflowError, struct.error, TypeError):
                raise HeadError(
                    f"{ax.label()}: 0x{index:04X} = {value!r} does not fit its data type"
                    f" (0x{entry.od.data_type or 0:04X}); check the head file's units"
                ) from None
            entry.data = data
        except canopen.SdoCommunicationError:
            raise HeadTimeoutError(
                f"{ax.label()}: no SDO response writing 0x{index:04X} within"
                f" {self.config.canopen.sdo_timeout_s:g} s (drive powered? node id right?)"
            ) from None
        except can.CanError as err:
            raise HeadError(self._note_bus_lost(err)) from None
        except KeyError:
            raise HeadInitError(
                f"{ax.label()}: 0x{index:04X}{f':{sub:02X}' if sub else ''} is not in"
                f" {ax.od_source} (writing)"
            ) from None
        except canopen.SdoAbortedError as err:
            raise HeadInitError(
                f"{ax.label()}: SDO write of 0x{index:04X} = {value} aborted: {err}"
            ) from None

    def _send_rpdo(self, ax: _Axis, controlword: int, target_counts: int) -> None:
        """Send every RPDO that maps the controlword or the target (the controlword's last,
        so a PP new-set-point edge sees the new target), packed as the drive maps them."""
        values = ax.rpdo_values
        values[_CW] = controlword
        values[_TARGET] = target_counts
        for layout in ax.rpdos:
            try:
                data = layout.pack(values)
            except ValueError as err:
                raise HeadError(f"{ax.label()}: RPDO 0x{layout.cob_id:X}: {err}") from None
            try:
                self.network.send_message(layout.cob_id, data)
            except can.CanError as err:
                raise HeadError(self._note_bus_lost(err)) from None

    def _note_bus_lost(self, err: BaseException) -> str:
        """The one line a lost bus gives (the first cause; logged once)."""
        if self._bus_lost is None:
            self._bus_lost = (
                f"{self._name()}: CAN bus lost: {_one_line(err)}; the drives stop themselves"
                " (their supervision of fuzzytune)"
            )
            log.info("%s", self._bus_lost)  # raised to the caller: its one line
        return self._bus_lost

    def _on_rx_error(self, exc: Exception) -> None:
        self._note_bus_lost(exc)

    def _cycle_failed(self, err: BaseException) -> None:
        """The cycle thread died: a bus error is the lost bus (said once); anything else
        is logged here and raised by the next read."""
        if isinstance(err, can.CanError):
            self._note_bus_lost(err)
        elif self._bus_lost is None or str(err) != self._bus_lost:
            log.error("%s: SYNC cycle stopped: %s", self._name(), _one_line(err))

    def _feed(self) -> None:
        """The control loop is alive (it called the driver)."""
        self._fed_t = time.monotonic()

    def _supervise(self, now: float) -> None:
        """Cycle thread: the master's heartbeat (every ``heartbeat_period_s``) and each
        node-guarded drive's guarding request (every guard time), only while the control loop
        is alive (an enabled head whose loop has not called the driver — nor made progress
        in a call: every SDO transfer counts — for :data:`LOOP_SILENCE_WATCHDOGS` x
        ``guard.watchdog_s`` withholds them, also a halted one, still powered: the drives'
        supervision then stops them)."""
        quiet_s = now - self._fed_t
        powered = self.state in (HeadState.ENABLED, HeadState.STOPPED)
        if powered and quiet_s > LOOP_SILENCE_WATCHDOGS * self.config.guard.watchdog_s:
            if not self._withheld:
                self._withheld = True
                log.error(
                    "%s: the control loop has not called the driver for %.3f s: heartbeat and"
                    " guarding withheld, the drives stop themselves",
                    self._name(),
                    quiet_s,
                )
            return
        self._withheld = False
        net = self.network
        if now >= self._next_hb:
            net.send_message(
                0x700 + self.config.canopen.master_node_id, bytes([MASTER_HEARTBEAT_STATE])
            )
            self._next_hb += self.config.canopen.heartbeat_period_s
            if self._next_hb < now:
                self._next_hb = now + self.config.canopen.heartbeat_period_s
        for ax in self._axes.values():
            if ax.next_guard is not None and now >= ax.next_guard:
                # CiA 301 node guarding request: a remote frame, DLC 1, on 0x700 + node id
                msg = can.Message(
                    arbitration_id=0x700 + ax.cfg.node_id,
                    is_extended_id=False,
                    is_remote_frame=True,
                    dlc=1,
                )
                bus = net.bus
                if bus is None:
                    raise HeadError(f"{self._name()}: not connected")
                with net.send_lock:
                    bus.send(msg)
                ax.next_guard = max(ax.next_guard + ax.guard_period_s, now)

    # ------------------------------------------------------------------ bus callbacks
    def _csp_tick(self) -> None:
        """Before each SYNC (CSP): move every set-point toward its goal, at most
        ``max_rate_deg_s`` × period, and send it (applied by the drives at the SYNC)."""
        if not self._csp_active:
            return
        period = self.config.canopen.sync_period_s
        with self._csp_lock:
            for ax in self._axes.values():
                if ax.goal is None or ax.setpoint is None:
                    continue
                step = ax.cfg.max_rate_deg_s * ax.cfg.counts_per_deg * period
                delta = max(-step, min(step, ax.goal - ax.setpoint))
                ax.setpoint += delta
                self._send_rpdo(ax, self._cw_base, int(round(ax.setpoint)))

    def _send_sync(self) -> None:
        with self._rx_lock:
            self._syncs += 1  # counted before sending: the TPDOs answering it come after
        self.network.send_message(0x80, b"")

    def _start_sync(self) -> None:
        """SYNC from python-can's ``bus.send_periodic`` or from the cycle thread (``sync``)."""
        bus = self.network.bus
        source = self.sync
        if source == "auto":
            source = "periodic" if bus is not None and native_periodic(bus) else "thread"
        self.sync_source = source
        if source == "thread" or bus is None:
            return
        msg = can.Message(arbitration_id=0x80, is_extended_id=False, data=b"")
        self._sync_t0 = time.monotonic()
        self._sync_task = bus.send_periodic(msg, self.config.canopen.sync_period_s)
        if hasattr(self._sync_task, "on_error"):  # python-can's fallback thread: no re-raise
            self._sync_task.on_error = self._on_sync_task_error

    def _on_sync_task_error(self, exc: Exception) -> bool:
        self._note_bus_lost(exc)
        return False  # stop the task: the bus is gone

    def _stop_sync(self) -> None:
        task, self._sync_task = self._sync_task, None
        if task is not None:
            try:
                task.stop()
            except Exception as err:  # a bus already gone
                log.debug("%s: stopping the periodic SYNC: %s", self._name(), _one_line(err))

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        ax = self._by_cob.get(can_id)
        if ax is None:
            return
        values = ax.tpdos[can_id].unpack(data)
        if values is None:
            return
        now = time.monotonic()
        with self._rx_lock:
            if _SW in values:
                ax.statusword = values[_SW]
            if _POSITION not in values:
                return
            k = self._syncs
            if self._sync_task is not None:  # periodic SYNC: the SYNC periods elapsed
                k = int((now - self._sync_t0) / self.config.canopen.sync_period_s)
            if ax.sync_index is not None:
                # A TPDO answers the latest SYNC; a skipped SYNC index is a lost frame (a late
                # frame counts once and is given back when the next one is on time).
                ax.lost_acc += k - ax.sync_index - 1
            ax.sync_index = k
            ax.received += 1
            ax.counts = values[_POSITION]
            ax.t_rx = now

    def _on_heartbeat(self, ax: _Axis):
        """A heartbeat or a node-guarding answer (same COB-ID; bit 7 is the guarding toggle):
        once the head runs, an NMT state other than OPERATIONAL is kept for the next read.

        Node guarding (CiA 301 §7.2.8.3.2.1): the toggle bit of a drive's answers alternates;
        an answer with the toggle bit of the answer before is a guarding error — a drive that
        was reset (its toggle starts again at 0; with NMT auto-start and a lost boot-up
        message nothing else shows it) or a stale frame — kept for the next read. canopen's
        ``NmtMaster.on_heartbeat`` masks the bit off and checks nothing (canopen 2.4.1).
        The first answer after arming may carry either value (a drive guarded before, and
        not reset since, goes on from where it was)."""

        def callback(can_id: int, data: bytearray, timestamp: float) -> None:
            ax.t_heartbeat = time.monotonic()
            ax.nmt_state = data[0] & 0x7F if data else None
            if ax.supervision == "node_guarding" and data:
                if ax.nmt_state == 0:  # a boot-up message, not an answer: the toggle restarts
                    ax.toggle = None
                else:
                    toggle = data[0] >> 7
                    if ax.toggle == toggle and ax.guard_error is None:
                        ax.guard_error = (
                            f"{ax.label()}: node guarding: two answers in a row with toggle bit"
                            f" {toggle} (CiA 301: it alternates): the drive was reset or the"
                            " answer is stale; its PDOs cannot be trusted"
                        )
                        log.error("%s", ax.guard_error)
                    ax.toggle = toggle
            if self._watch_nmt and ax.nmt_state != 0x05 and ax.nmt_change is None:
                ax.nmt_change = ax.nmt_state
                log.error(
                    "%s: NMT %s in its heartbeat",
                    ax.label(),
                    NMT_STATES.get(ax.nmt_state or 0, ax.nmt_state),
                )

        return callback

    def _on_emcy(self, ax: _Axis):
        """EMCY by :func:`~fuzzytune.hardware.cia402.emcy_severity`: an error stops the run,
        a warning is kept until the drive's error reset (code 0) clears it."""

        def callback(entry: EmcyError) -> None:
            text = emcy_text(entry.code, entry.register)
            self._emcy.append(f"{ax.label()}: {text}")
            severity = emcy_severity(entry.code)
            if severity == "reset":
                ax.warnings.clear()
                log.info("%s: EMCY error reset", ax.label())
            elif severity == "warning":
                ax.warnings[entry.code] = text
                log.warning("%s: EMCY warning %s", ax.label(), text)
            else:
                if ax.fault is None:
                    ax.fault = (entry.code, text)
                log.error("%s: EMCY %s", ax.label(), text)

        return callback

    # ------------------------------------------------------------------ template hooks
    def _open(self) -> None:
        cfg = self.config
        if self._network is None:
            bus = _open_bus(cfg, receive_own_messages=cfg.bus.receive_own_messages)
            self._network = canopen.Network(bus)
            self._network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
            self._network.connect()
        if self._network.notifier is not None:  # python-can's receive errors: ours to handle
            self._rx_errors = _RxErrors(self._on_rx_error)
            self._network.notifier.add_listener(self._rx_errors)
        try:
            self._bring_up()
        except BaseException:
            self._close()
            raise

    def _bring_up(self) -> None:
        cfg = self.config
        co = cfg.canopen
        net = self.network
        self._feed()
        if self._can_log is not None:
            self._log_listener, self._log_file = open_can_log(self._can_log)
            if net.notifier is None:  # canopen.Network.connect() makes one; never None here
                raise HeadError(f"{self._name()}: not connected")
            net.notifier.add_listener(self._log_listener)
        for name in AXES:
            acfg = cfg.axes[name]
            if acfg.eds is not None:
                od = load_od(acfg.eds, acfg.node_id)
                source = str(acfg.eds)
            else:
                od = build_cia402_od(acfg.node_id)
                source = "built-in CiA 402 dictionary"
            supervision = check_axis_od(od, source, acfg, co)
            if acfg.eds is not None and od.bitrate and od.bitrate != cfg.bus.bitrate:
                raise HeadInitError(
                    f"{acfg.eds}: DCF [DeviceComissioning] Baudrate={od.bitrate // 1000} kbit/s,"
                    f" but bus.bitrate = {cfg.bus.bitrate} bit/s"
                )
            # canopen's CiA 402 node class: used for what it does well (supported modes);
            # the power state machine is ours (see the module docstring for why)
            node = BaseNode402(acfg.node_id, od)
            net.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = co.sdo_timeout_s
            ax = _Axis(name, node, acfg)
            ax.od_source = source
            ax.supervision = supervision
            if supervision == "node_guarding":
                ax.guard_period_s = acfg.guard_time_s
                ax.supervision_timeout_s = acfg.guard_time_s * acfg.life_time_factor
            else:
                ax.supervision_timeout_s = co.heartbeat_timeout_s
            self._axes[name] = ax
            node.emcy.add_callback(self._on_emcy(ax))
            self._hb_callbacks[name] = self._on_heartbeat(ax)
            net.subscribe(0x700 + acfg.node_id, self._hb_callbacks[name])
        for ax in self._axes.values():
            device_type = self._sdo_read(ax, OD.DEVICE_TYPE)
            if device_type & 0xFFFF != 402:
                raise HeadInitError(
                    f"{ax.label()}: device type 0x{device_type:08X} is not a CiA 402 drive"
                    " (expected profile 402 = 0x0192 in the low 16 bits of 0x1000)"
                )
            self._check_identity(ax)
            self._check_mode_supported(ax)
            ax.node.nmt.state = "PRE-OPERATIONAL"
            if ax.supervision == "heartbeat":
                self._sdo_write(ax, OD.HEARTBEAT_PRODUCER, round(co.heartbeat_period_s * 1000))
            elif OD.HEARTBEAT_PRODUCER in ax.node.object_dictionary:
                # CiA 301: a drive whose heartbeat producer time is not 0 does not guard
                self._sdo_write(ax, OD.HEARTBEAT_PRODUCER, 0)
            self._set_fail_safe(ax)
            self._set_cycle_timing(ax)
            self._setup_pdos(ax)
        for ax in self._axes.values():
            for cob in ax.tpdos:
                self._by_cob[cob] = ax
                net.subscribe(cob, self._on_tpdo)
        # The master's heartbeat starts before the consumers are armed: a consumer starts
        # monitoring with the first heartbeat it receives (CiA 301 7.2.8.3.2.2).
        self._start_sync()
        self._next_hb = time.monotonic()
        self._cycle = _Cycle(
            co.sync_period_s,
            self._csp_tick,
            self._send_sync if self.sync_source == "thread" else None,
            self._supervise,
            self._cycle_failed,
        )
        self._cycle.start()
        for ax in self._axes.values():
            self._arm_supervision(ax)
            ax.node.nmt.state = "OPERATIONAL"
        timeout_s = max(FIRST_TPDO_TIMEOUT_S, 20 * co.sync_period_s)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(ax.counts is not None for ax in self._axes.values()):
                break
            time.sleep(min(0.002, co.sync_period_s))
        missing = [ax.label() for ax in self._axes.values() if ax.counts is None]
        if missing:
            raise HeadInitError(
                f"{self._name()}: no TPDO within {timeout_s:g} s after NMT start from "
                + ", ".join(missing)
            )
        now = time.monotonic()
        for ax in self._axes.values():
            ax.t_heartbeat = ax.t_heartbeat or now  # the consumer starts counting now
            ax.lost_acc = 0
            ax.nmt_change = None
        # Every heartbeat sent before a drive's first TPDO has been processed (one FIFO):
        # from here on, a state other than OPERATIONAL is news.
        self._watch_nmt = True
        self._feed()

    def _set_fail_safe(self, ax: _Axis) -> None:
        """0x6007 := the axis' ``abort_connection_option`` and 0x1029:01 :=
        :data:`COMM_ERROR_BEHAVIOUR` where the drive has it, each read back; refused in one
        line when the drive cannot be set (it would keep its power on without fuzzytune)."""
        want = ax.cfg.abort_connection_option
        what = ABORT_CONNECTION_OPTIONS.get(want, "manufacturer-specific")
        od = ax.node.object_dictionary
        tail = "the drive would not stop itself when fuzzytune can no longer reach it"
        if OD.ABORT_CONNECTION not in od:
            raise HeadInitError(
                f"{ax.label()}: abort connection option code 0x6007 is not in {ax.od_source};"
                f" {tail}"
            )
        try:
            self._sdo_write(ax, OD.ABORT_CONNECTION, want)
            got = int(self._sdo_read(ax, OD.ABORT_CONNECTION))
        except HeadInitError as err:
            raise HeadInitError(
                f"{ax.label()}: abort connection option code 0x6007 cannot be set to {want}"
                f" ({what}): {str(err).split(': ', 1)[-1]}; {tail}"
            ) from None
        if got != want:
            raise HeadInitError(
                f"{ax.label()}: abort connection option code 0x6007 reads {got} after writing"
                f" {want} ({what}); {tail}"
            )
        behaviour = od.get(OD.ERROR_BEHAVIOUR)
        entry = None
        if behaviour is not None and not hasattr(behaviour, "raw"):
            try:
                entry = behaviour[1]
            except KeyError:
                entry = None
        if entry is None:
            return
        if "w" not in (entry.access_type or ""):
            log.info("%s: 0x1029:01 is %s: left as the drive has it", ax.label(), entry.access_type)
            return
        try:
            self._sdo_write(ax, OD.ERROR_BEHAVIOUR, COMM_ERROR_BEHAVIOUR, 1)
            got = int(self._sdo_read(ax, OD.ERROR_BEHAVIOUR, 1))
        except HeadInitError as err:
            raise HeadInitError(
                f"{ax.label()}: error behaviour 0x1029:01 cannot be set to"
                f" {COMM_ERROR_BEHAVIOUR} (pre-operational): {str(err).split(': ', 1)[-1]}"
            ) from None
        if got != COMM_ERROR_BEHAVIOUR:
            raise HeadInitError(
                f"{ax.label()}: error behaviour 0x1029:01 reads {got} after writing"
                f" {COMM_ERROR_BEHAVIOUR} (pre-operational)"
            )

    def _write_checked(self, ax: _Axis, index: int, sub: int | None, value: int, what: str):
        """Write, read back, refuse a mismatch in one line."""
        self._sdo_write(ax, index, value, sub)
        got = int(self._sdo_read(ax, index, sub))
        if got != value:
            label = f"0x{index:04X}" + (f":{sub:02X}" if sub else "")
            raise HeadInitError(f"{ax.label()}: {what} {label} reads {got} after writing {value}")

    def _set_cycle_timing(self, ax: _Axis) -> None:
        """0x1006 communication cycle period (µs) and, in CSP, 0x60C2 interpolation time
        period (mantissa, index) from ``sync_period_s``, where the drive has them; read back."""
        co = self.config.canopen
        od = ax.node.object_dictionary
        if OD.COMM_CYCLE_PERIOD in od:
            us = round(co.sync_period_s * 1e6)
            self._write_checked(ax, OD.COMM_CYCLE_PERIOD, None, us, "communication cycle period")
        if co.mode != "csp":
            return
        if OD.INTERPOLATION_PERIOD not in od:
            log.warning(
                "%s: no interpolation time period 0x60C2 in %s: the drive must know the"
                " %g s SYNC period by itself",
                ax.label(),
                ax.od_source,
                co.sync_period_s,
            )
            return
        mantissa, exponent = interpolation_period(co.sync_period_s)
        what = "interpolation time period"
        self._write_checked(ax, OD.INTERPOLATION_PERIOD, 1, mantissa, what)
        self._write_checked(ax, OD.INTERPOLATION_PERIOD, 2, exponent, what)

    def _read_identity(self, ax: _Axis) -> dict[str, int | None]:
        """Identity object 0x1018 (sub 4, the serial number, is optional in CiA 301)."""
        out: dict[str, int | None] = {}
        for sub, key in ((1, "vendor_id"), (2, "product_code"), (3, "revision"), (4, "serial")):
            try:
                out[key] = int(self._sdo_read(ax, OD.IDENTITY, sub))
            except HeadInitError:  # SDO abort: sub-index absent
                if sub < 4:
                    raise
                out[key] = None
        return out

    def _check_identity(self, ax: _Axis) -> None:
        """0x1018 on the bus against the head file or the EDS (:func:`identity_problems`)."""
        ident = self._read_identity(ax)
        ax.identity = ident
        from_eds = eds_identity(ax.node.object_dictionary) if ax.cfg.eds is not None else {}
        problems = identity_problems(ident, ax.cfg, from_eds)
        if problems:
            raise HeadInitError(
                f"{ax.label()}: identity 0x1018 does not match: {'; '.join(problems)}"
                " (wrong node id, or another drive than the head file describes)"
            )

    def _check_mode_supported(self, ax: _Axis) -> None:
        """Supported drive modes 0x6502 (when the dictionary has it), through canopen's
        ``BaseNode402.is_op_mode_supported``."""
        if OD.SUPPORTED_MODES not in ax.node.object_dictionary:
            return
        name = {1: "PROFILED POSITION", 8: "CYCLIC SYNCHRONOUS POSITION"}[self.config.mode_code]
        try:
            ok = ax.node.is_op_mode_supported(name)
        except canopen.SdoCommunicationError:
            raise HeadTimeoutError(f"{ax.label()}: no SDO response reading 0x6502") from None
        except canopen.SdoAbortedError:
            return  # listed in the EDS but not readable: the mode display check still runs
        except can.CanError as err:
            raise HeadError(self._note_bus_lost(err)) from None
        if not ok:
            raise HeadInitError(
                f"{ax.label()}: supported drive modes 0x6502 = 0x{ax.node._op_mode_support:08X}"
                f" lack {name.lower()} (canopen.mode = {self.config.canopen.mode!r})"
            )

    def _arm_supervision(self, ax: _Axis) -> None:
        """Heartbeat: consumer 0x1016:1 = master node id << 16 | timeout ms (written 0 first:
        CiA 301 lets a drive refuse a change of an active entry). Node guarding: guard time
        0x100C (ms) and life time factor 0x100D; the guarding requests start now. Read back."""
        co = self.config.canopen
        if ax.supervision == "node_guarding":
            guard_ms = round(ax.cfg.guard_time_s * 1000)
            what = "node guarding"
            self._write_checked(ax, OD.GUARD_TIME, None, guard_ms, f"{what}: guard time")
            factor = ax.cfg.life_time_factor
            self._write_checked(ax, OD.LIFE_TIME_FACTOR, None, factor, f"{what}: life time factor")
            ax.toggle = None  # the first answer may carry either toggle bit
            ax.next_guard = time.monotonic()  # life guarding starts with the first request
            return
        value = (co.master_node_id << 16) | round(co.heartbeat_timeout_s * 1000)
        self._sdo_write(ax, OD.HEARTBEAT_CONSUMER, 0, 1)
        self._sdo_write(ax, OD.HEARTBEAT_CONSUMER, value, 1)
        got = int(self._sdo_read(ax, OD.HEARTBEAT_CONSUMER, 1))
        if got != value:
            raise HeadInitError(
                f"{ax.label()}: heartbeat consumer 0x1016:01 reads 0x{got:08X} after writing"
                f" 0x{value:08X}; without it the drive cannot stop itself when fuzzytune dies"
            )

    def _disarm_supervision(self, ax: _Axis) -> None:
        if ax.supervision == "node_guarding":
            self._sdo_write(ax, OD.GUARD_TIME, 0)  # guard time 0: life guarding off
            ax.next_guard = None
        else:
            self._sdo_write(ax, OD.HEARTBEAT_CONSUMER, 0, 1)

    def _layout(self, ax: _Axis, pdo) -> PdoLayout:
        entries = []
        od = ax.node.object_dictionary
        for var in pdo.map:
            size = data_type_bits(od, var.index, var.subindex)
            signed = size[1] if size is not None and size[0] == var.length else None
            entries.append((var.index, var.subindex, var.length, signed))
        return PdoLayout(pdo.cob_id, entries)

    def _setup_pdos(self, ax: _Axis) -> None:
        """Write the head file's mapping by SDO (or keep the drive's), read it back, and build
        the layouts the loop packs and unpacks with."""
        co = self.config.canopen
        od = ax.node.object_dictionary
        rpdo, tpdo = ax.cfg.pdo_mapping(co)
        kinds = (("TPDO", ax.node.tpdo, tpdo), ("RPDO", ax.node.rpdo, rpdo))
        try:
            if co.configure_pdos:
                for kind, maps, wanted in kinds:
                    for n in maps:
                        pdo = maps[n]
                        if n not in wanted:
                            # unused channel: COB-ID "not valid" (one SDO write)
                            try:
                                pdo.com_record[1].raw = (pdo.predefined_cob_id or 0) | 0x80000000
                            except canopen.SdoAbortedError as err:
                                log.warning("%s: cannot disable %s: %s", ax.label(), pdo.name, err)
                            continue
                        # entry by entry, not pdo.save(): canopen 2.4.1's save() writes
                        # nothing into an ARRAY (ObjectType 8) mapping parameter (see
                        # fuzzytune.hardware.pdo.mapping_writes)
                        comm_i = (OD.TPDO_COMM if kind == "TPDO" else OD.RPDO_COMM) + n - 1
                        map_i = (OD.TPDO_MAP if kind == "TPDO" else OD.RPDO_MAP) + n - 1
                        now = int(pdo.com_record[1].raw)
                        cob = (pdo.predefined_cob_id or now) & 0x7FF | now & 0x40000000
                        entries = []
                        for index, sub in wanted[n]:
                            size = data_type_bits(od, index, sub)  # checked: an integer
                            entries.append((index, sub, size[0] if size else 0))
                        # TPDO: synchronous, every SYNC; RPDO: PP acts on reception, CSP at SYNC
                        tt = transmission_type(kind, co.mode) if writable(od, comm_i, 2) else None
                        for index, sub, value in mapping_writes(
                            comm_i, map_i, cob, entries, trans_type=tt
                        ):
                            if index == map_i and not writable(od, index, sub):
                                continue  # a const entry/count: the check found it as wanted
                            try:
                                _sdo_entry(ax.node, index, sub).raw = value
                            except canopen.SdoAbortedError as err:
                                raise HeadInitError(
                                    f"{ax.label()}: {kind}{n}: the drive refused"
                                    f" 0x{index:04X}:{sub:02X} = 0x{value:08X}: {err}"
                                ) from None
            layouts: dict[str, list[tuple[int, PdoLayout, int]]] = {"TPDO": [], "RPDO": []}
            for kind, maps, wanted in kinds:
                for n in maps:
                    if co.configure_pdos and n not in wanted:
                        continue
                    pdo = maps[n]
                    pdo.read()  # read back by SDO: the loop uses what the drive holds
                    if not pdo.enabled:
                        if co.configure_pdos:
                            raise HeadInitError(
                                f"{ax.label()}: {kind}{n} still disabled after save"
                            )
                        continue
                    got = tuple((v.index, v.subindex) for v in pdo.map)
                    if co.configure_pdos and got != tuple(wanted[n]):
                        raise HeadInitError(
                            f"{ax.label()}: {kind}{n} reads back"
                            f" [{', '.join(object_label(*o) for o in got)}] after writing"
                            f" [{', '.join(object_label(*o) for o in wanted[n])}]"
                        )
                    layouts[kind].append((n, self._layout(ax, pdo), pdo.trans_type))
        except canopen.SdoCommunicationError:
            raise HeadTimeoutError(f"{ax.label()}: no SDO response while mapping PDOs") from None
        except canopen.SdoAbortedError as err:
            raise HeadInitError(f"{ax.label()}: PDO mapping refused: {err}") from None
        except can.CanError as err:
            raise HeadError(f"{ax.label()}: CAN bus error while mapping PDOs: {err}") from None
        hint = "set canopen.configure_pdos = true, or map it on the drive"
        for kind, objs in (("TPDO", (_SW, _POSITION)), ("RPDO", (_CW, _TARGET))):
            for obj in objs:
                holders = [(n, lay, tt) for n, lay, tt in layouts[kind] if obj in lay]
                if not holders:
                    raise HeadInitError(
                        f"{ax.label()}: no enabled {kind} maps {object_label(*obj)} ({hint})"
                    )
                entry = next(e for e in holders[0][1].entries if (e.index, e.sub) == obj)
                if not entry.code:
                    raise HeadInitError(
                        f"{ax.label()}: {kind}{holders[0][0]} maps {object_label(*obj)} with"
                        f" {entry.bits} bits, not its data type's size ({hint})"
                    )
                if kind == "TPDO" and obj == _POSITION and holders[0][2] != 1:
                    raise HeadInitError(
                        f"{ax.label()}: TPDO{holders[0][0]} (position) has transmission type"
                        f" {holders[0][2]}; expected 1 (every SYNC) ({hint})"
                    )
        ax.tpdos = {lay.cob_id: lay for _, lay, _ in layouts["TPDO"]}
        rpdos = [lay for _, lay, _ in layouts["RPDO"] if _CW in lay or _TARGET in lay]
        ax.rpdos = sorted(rpdos, key=lambda lay: _CW in lay)  # controlword's PDO last
        ax.rpdo_values = {}
        for lay in rpdos:  # other mapped objects start at the drive's present values
            for e in lay.entries:
                if (e.index, e.sub) not in (_CW, _TARGET) and e.code:
                    with contextlib.suppress(HeadError):
                        ax.rpdo_values[(e.index, e.sub)] = int(self._sdo_read(ax, e.index, e.sub))

    def _statusword_sdo(self, ax: _Axis) -> tuple[int, PowerState | None]:
        sw = int(self._sdo_read(ax, OD.STATUSWORD))
        # Every TPDO sent before this SDO answer was processed before it (one FIFO), so the
        # answer is the freshest statusword: keep it, or a stale TPDO value (e.g. FAULT just
        # before a fault reset) would linger until the next SYNC.
        with self._rx_lock:
            ax.statusword = sw
        return sw, decode_statusword(sw)

    def _fault_text(self, ax: _Axis) -> tuple[int, str]:
        if ax.fault is not None:
            return ax.fault
        try:
            code = int(self._sdo_read(ax, OD.ERROR_CODE))
        except HeadError:
            code = 0
        return code, emcy_text(code)

    def _goto(self, ax: _Axis, want: PowerState, path: dict[PowerState, Command]) -> None:
        """Walk the power state machine to ``want`` with one deadline per transition."""
        timeout_s = self.config.canopen.state_timeout_s
        sw, state = self._statusword_sdo(ax)
        transitions = 0
        while state is not want:
            if state is PowerState.FAULT or state is PowerState.FAULT_REACTION_ACTIVE:
                code, text = self._fault_text(ax)
                raise HeadFaultError(
                    f"{ax.label()}: drive in FAULT: {text}; run 'fuzzytune head reset-fault'",
                    code=code,
                    text=text,
                )
            cmd = path.get(state) if state is not None else None
            if state is None or cmd is None or transitions > 6:
                raise HeadInitError(
                    f"{ax.label()}: no way from {state.name if state else f'0x{sw:04X}'}"
                    f" to {want.name}"
                )
            self._sdo_write(ax, OD.CONTROLWORD, cmd.controlword)
            transitions += 1
            before = state
            deadline = time.monotonic() + timeout_s
            while True:
                sw, state = self._statusword_sdo(ax)
                if state is not before:
                    break
                if time.monotonic() > deadline:
                    raise HeadTimeoutError(
                        f"{ax.label()}: still {before.name} (statusword 0x{sw:04X}) {timeout_s:g} s"
                        f" after {cmd.name} (controlword 0x{cmd.controlword:04X}); wanted"
                        f" {want.name}"
                    )
                time.sleep(STATE_POLL_S)

    def _enable(self) -> None:
        self._feed()
        cfg = self.config
        mode = cfg.mode_code
        with self._csp_lock:  # no cyclic RPDO may interfere with the state machine
            self._csp_active = False
        for ax in self._axes.values():
            self._check_axis(ax, time.monotonic())
            self._sdo_write(ax, OD.MODES_OF_OPERATION, mode)
            ax.rpdo_values[_MODE] = mode  # an RPDO that maps 0x6060 carries it from now on
            if mode == 1:
                cpd = ax.cfg.counts_per_deg
                # PP moves run at the profile velocity whatever the guard clips a target to,
                # so it is capped at the axis rate limit (also for the very first command).
                velocity = min(cfg.canopen.profile_velocity_deg_s, ax.cfg.max_rate_deg_s)
                if velocity < cfg.canopen.profile_velocity_deg_s:
                    log.info(
                        "%s: PP profile velocity capped at max_rate_deg_s %g deg/s",
                        ax.label(),
                        velocity,
                    )
                self._sdo_write(ax, OD.PROFILE_VELOCITY, max(1, round(velocity * cpd)))
                acc = max(1, round(cfg.canopen.profile_acceleration_deg_s2 * cpd))
                self._sdo_write(ax, OD.PROFILE_ACCELERATION, acc)
                # 0x6084 is optional (CiA 402 lets a drive decelerate with 0x6083)
                if writable(ax.node.object_dictionary, OD.PROFILE_DECELERATION):
                    self._sdo_write(ax, OD.PROFILE_DECELERATION, acc)
            actual = int(self._sdo_read(ax, OD.POSITION_ACTUAL))
            # Target := actual BEFORE enabling: the drive must not jump to a stale target.
            self._sdo_write(ax, OD.TARGET_POSITION, actual)
            self._send_rpdo(ax, Command.SHUTDOWN.controlword, actual)
            ax.counts = actual
            self._goto(ax, PowerState.OPERATION_ENABLED, ENABLE_PATH)
            shown = int(self._sdo_read(ax, OD.MODES_DISPLAY))
            if shown != mode:
                raise HeadInitError(
                    f"{ax.label()}: modes of operation display 0x6061 = {shown}, expected {mode}"
                    f" ({MODES_OF_OPERATION[mode]})"
                )
        with self._csp_lock:
            self._cw_base = Command.ENABLE_OPERATION.controlword
            for ax in self._axes.values():
                ax.goal = ax.setpoint = float(ax.counts or 0)
                self._send_rpdo(ax, self._cw_base, int(ax.counts or 0))
            self._csp_active = mode == 8
        self._feed()  # enabled from now on: the loop's calls keep the supervision going

    def _check_axis(self, ax: _Axis, now: float) -> None:
        if ax.fault is not None or decode_statusword(ax.statusword) is PowerState.FAULT:
            if ax.fault is not None:
                code, text = ax.fault
            else:  # the statusword came before the EMCY (or there is none): ask 0x603F
                try:
                    code = int(self._sdo_read(ax, OD.ERROR_CODE))
                    text = f"{emcy_text(code)} (error code 0x603F; no EMCY received)"
                except HeadError:
                    code, text = 0, "statusword reports FAULT (no EMCY, 0x603F unreadable)"
            raise HeadFaultError(f"{ax.label()}: drive fault: {text}", code=code, text=text)
        if ax.nmt_change is not None:
            state = ax.nmt_change
            why = (
                "boot-up: the drive was reset (its boot-up message says so)"
                if state == 0
                else f"NMT {NMT_STATES.get(state, f'state {state}')}: the drive left OPERATIONAL"
                + (
                    " (its node guarding answer says so)"
                    if ax.supervision == "node_guarding"
                    else " (its heartbeat says so)"
                )
            )
            raise HeadError(f"{ax.label()}: {why}; its PDOs stopped")
        if ax.guard_error is not None:
            raise HeadError(ax.guard_error)
        timeout_s = ax.supervision_timeout_s or self.config.canopen.heartbeat_timeout_s
        if ax.t_heartbeat is not None and now - ax.t_heartbeat > timeout_s:
            what = "node guarding answer" if ax.supervision == "node_guarding" else "heartbeat"
            raise HeadTimeoutError(
                f"{ax.label()}: {what} lost: none for {now - ax.t_heartbeat:.3f} s"
                f" (timeout {timeout_s:g} s); last NMT state {ax.nmt_state}"
            )

    def _check_cycle(self) -> None:
        if self._bus_lost is not None:
            raise HeadError(self._bus_lost)
        cycle = self._cycle
        if cycle is not None and cycle.error is not None:
            if isinstance(cycle.error, can.CanError):
                raise HeadError(self._note_bus_lost(cycle.error))
            raise HeadError(
                f"{self._name()}: SYNC/heartbeat cycle stopped: {_one_line(cycle.error)}"
            )

    def _read(self) -> Encoders:
        self._feed()
        self._check_cycle()
        now = time.monotonic()
        angles: dict[str, float] = {}
        times: dict[str, float] = {}
        for name, ax in self._axes.items():
            self._check_axis(ax, now)
            if ax.counts is None:
                raise HeadTimeoutError(f"{ax.label()}: no encoder frame received yet")
            angles[name] = ax.cfg.to_deg(ax.counts)
            times[name] = ax.t_rx
        return Encoders(angles, times)

    def _command(self, target_deg: dict[str, float]) -> None:
        self._feed()
        self._check_cycle()
        if self._csp_active:  # the SYNC cycle interpolates toward the new goals
            with self._csp_lock:
                for name, ax in self._axes.items():
                    ax.goal = float(ax.cfg.to_counts(target_deg[name]))
            return
        base = self._cw_base | CW.CHANGE_IMMEDIATELY
        for name, ax in self._axes.items():
            counts = ax.cfg.to_counts(target_deg[name])
            # PP: a rising edge of "new set-point" (bit 4) takes the target at once (bit 5)
            self._send_rpdo(ax, base, counts)
            self._send_rpdo(ax, base | CW.NEW_SETPOINT, counts)

    def _stop(self) -> None:
        self._feed()
        with self._csp_lock:
            self._csp_active = False
        errors = []
        for ax in self._axes.values():
            if self._bus_lost is not None:  # one cause, said once: not once per axis
                raise HeadError(self._bus_lost)
            try:
                sp = ax.setpoint
                counts = int(round(sp)) if sp is not None and math.isfinite(sp) else None
                counts = counts if counts is not None else int(ax.counts or 0)
                ax.goal = ax.setpoint = float(counts)
                self._send_rpdo(ax, self._cw_base | CW.HALT, counts)
            except Exception as err:  # keep going: every axis gets its halt
                errors.append(f"{ax.label()}: halt: {_one_line(err)}")
        if self._bus_lost is not None:
            raise HeadError(self._bus_lost)
        if errors:
            raise HeadError("; ".join(errors))

    def _disable(self) -> None:
        """Disable voltage on every drive, by RPDO and by SDO, whatever fails on the way."""
        self._feed()
        errors = []
        with self._csp_lock:
            self._csp_active = False
        self._cw_base = Command.DISABLE_VOLTAGE.controlword
        for ax in self._axes.values():
            if self._bus_lost is not None:  # the drives' supervision disables them; said once
                raise HeadError(self._bus_lost)
            try:
                self._send_rpdo(ax, self._cw_base, int(ax.counts or 0))
            except Exception as err:
                log.warning("%s: disable by RPDO failed: %s", ax.label(), _one_line(err))
            try:
                self._sdo_write(ax, OD.CONTROLWORD, Command.DISABLE_VOLTAGE.controlword)
                sw, state = self._statusword_sdo(ax)
                if state not in (PowerState.SWITCH_ON_DISABLED, PowerState.FAULT):
                    errors.append(f"{ax.label()}: still {state} after disable voltage")
            except Exception as err:
                errors.append(_one_line(err))
        if self._bus_lost is not None:
            raise HeadError(self._bus_lost)
        if errors:
            raise HeadError("; ".join(errors))

    def _reset_fault(self) -> None:
        with self._csp_lock:
            self._csp_active = False
            self._cw_base = Command.DISABLE_VOLTAGE.controlword
        for ax in self._axes.values():
            sw, state = self._statusword_sdo(ax)
            if state in (PowerState.FAULT, PowerState.FAULT_REACTION_ACTIVE):
                self._sdo_write(ax, OD.CONTROLWORD, 0)
                self._sdo_write(ax, OD.CONTROLWORD, CW.FAULT_RESET)
                self._sdo_write(ax, OD.CONTROLWORD, 0)
                deadline = time.monotonic() + self.config.canopen.state_timeout_s
                while state is not PowerState.SWITCH_ON_DISABLED:
                    if time.monotonic() > deadline:
                        code, text = self._fault_text(ax)
                        raise HeadFaultError(
                            f"{ax.label()}: fault does not clear: {text}", code=code, text=text
                        )
                    time.sleep(STATE_POLL_S)
                    sw, state = self._statusword_sdo(ax)
            ax.fault = None
        self._cw_base = Command.DISABLE_VOLTAGE.controlword

    def _close(self) -> None:
        net = self._network
        if net is None:
            return
        self._csp_active = False
        self._watch_nmt = False
        error = self._cycle.error if self._cycle is not None else None
        if isinstance(error, can.CanError):
            self._note_bus_lost(error)
        # Supervision off before the master's heartbeat stops: a clean close is no fault.
        for ax in self._axes.values():
            if self._bus_lost is not None:
                break
            try:
                self._disarm_supervision(ax)
            except Exception as err:  # bus may be gone
                log.warning("%s: supervision not cleared: %s", ax.label(), _one_line(err))
        self._stop_sync()
        if self._cycle is not None:
            self._cycle.stop()
            self._cycle = None
        for ax in self._axes.values():
            if self._bus_lost is not None:
                break
            try:
                ax.node.nmt.state = "PRE-OPERATIONAL"  # PDOs off; power already disabled
            except Exception as err:  # bus may be gone
                log.warning("%s: NMT pre-operational failed: %s", ax.label(), _one_line(err))
                break
        if self._own_network:
            try:
                net.disconnect()
            except Exception as err:
                log.warning("%s: closing the bus: %s", self._name(), _one_line(err))
        else:  # leave the caller's network as we found it
            subs: list[tuple[int, Any]] = [(cob, self._on_tpdo) for cob in self._by_cob]
            for name, ax in self._axes.items():
                if name in self._hb_callbacks:
                    subs.append((0x700 + ax.cfg.node_id, self._hb_callbacks[name]))
                for maps in (ax.node.tpdo, ax.node.rpdo):
                    for n in maps:
                        pdo = maps[n]
                        if pdo.cob_id is not None:
                            subs.append((pdo.cob_id, pdo.on_message))
            for can_id, callback in subs:
                with contextlib.suppress(KeyError, ValueError):
                    net.unsubscribe(can_id, callback)
            for ax in self._axes.values():
                if ax.cfg.node_id in net:
                    del net[ax.cfg.node_id]
            for listener in (self._log_listener, self._rx_errors):
                if listener is not None and net.notifier is not None:
                    with contextlib.suppress(ValueError):
                        net.notifier.remove_listener(listener)
        if self._log_listener is not None:
            try:
                self._log_listener.stop()
            except Exception as err:
                log.warning("%s: closing the CAN log: %s", self._can_log, _one_line(err))
            self._log_listener = None
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        self._network = None
        self._rx_errors = None

    # ------------------------------------------------------------------ extras
    def health(self) -> HeadHealth:
        now = time.monotonic()
        return HeadHealth(
            lost_frames={n: max(0, ax.lost_acc) for n, ax in self._axes.items()},
            emcy=list(self._emcy),
            heartbeat_age_s={
                n: now - ax.t_heartbeat for n, ax in self._axes.items() if ax.t_heartbeat
            },
            warnings={n: list(ax.warnings.values()) for n, ax in self._axes.items() if ax.warnings},
        )

    def _optional(self, ax: _Axis, index: int, convert) -> Any:
        """An object some drives lack: None when absent from the EDS or the SDO aborts."""
        if index not in ax.node.object_dictionary:
            return None
        try:
            return convert(self._sdo_read(ax, index))
        except HeadInitError:
            return None

    def info(self) -> dict[str, object]:
        out: dict[str, object] = dict(super().info())
        out["bus"] = f"{self.config.bus.interface}:{self.config.bus.channel}"
        out["mode"] = MODES_OF_OPERATION[self.config.mode_code]
        out["sync"] = self.sync_source
        out["sync_setting"] = self.sync  # canopen.sync, or the CanopenHead argument
        out["sync_period_s"] = self.config.canopen.sync_period_s
        axes = {}
        for name, ax in self._axes.items():
            sw, state = self._statusword_sdo(ax)
            axes[name] = {
                "node_id": ax.cfg.node_id,
                "identity": _identity_json(ax.identity),
                "object_dictionary": ax.od_source,
                "supervision": ax.supervision,
                "supervision_timeout_s": ax.supervision_timeout_s,
                "abort_connection_option": ax.cfg.abort_connection_option,
                "tpdo": {f"0x{cob:X}": _layout_json(lay) for cob, lay in ax.tpdos.items()},
                "rpdo": {f"0x{lay.cob_id:X}": _layout_json(lay) for lay in ax.rpdos},
                "device_type": f"0x{int(self._sdo_read(ax, OD.DEVICE_TYPE)):08X}",
                "device_name": self._optional(ax, OD.DEVICE_NAME, str),  # 0x1008 is optional
                "statusword": f"0x{sw:04X}",
                "state": state.name if state else "unknown",
                "error": self._optional(ax, OD.ERROR_CODE, lambda v: emcy_text(int(v))),
                "position_deg": round(
                    ax.cfg.to_deg(int(self._sdo_read(ax, OD.POSITION_ACTUAL))), 4
                ),
            }
        out["axes"] = axes
        return out


def identity_problems(
    ident: dict[str, int | None], acfg: AxisConfig, from_eds: dict[str, int]
) -> list[str]:
    """Differences between an identity read from 0x1018 and what the axis expects.

    Each field comes from the head file first (``vendor_id``, ``product_code``, ``revision``,
    ``serial``), else from the EDS ``[DeviceInfo]`` (``from_eds``:
    :func:`~fuzzytune.hardware.eds.eds_identity`, which leaves out placeholder zeros). The
    revision is compared as ``acfg.revision_match`` says: ``"major"`` (the high 16 bits; a
    different minor revision is only logged), ``"exact"`` or ``"none"``.
    """
    problems = []
    for key, label in (
        ("vendor_id", "vendor-ID"),
        ("product_code", "product code"),
        ("revision", "revision"),
        ("serial", "serial number"),
    ):
        got = ident.get(key)
        want = getattr(acfg, key)
        source = "the head file"
        if want is None and key in from_eds:
            want, source = from_eds[key], str(acfg.eds)
        if want is None or (key == "revision" and acfg.revision_match == "none"):
            continue
        exact = key != "revision" or acfg.revision_match == "exact"
        if got is None:
            problems.append(f"{label}: none on the bus, 0x{want:08X} expected ({source})")
        elif exact and got != want:
            problems.append(f"{label} 0x{got:08X} on the bus, 0x{want:08X} expected ({source})")
        elif not exact and got >> 16 != want >> 16:
            problems.append(
                f"{label} 0x{got:08X} on the bus, major 0x{want >> 16:04X} expected ({source};"
                " revision_match = 'major')"
            )
        elif not exact and got != want:
            log.info("node %d: revision 0x%08X, %s gives 0x%08X", acfg.node_id, got, source, want)
    return problems


def _identity_json(ident: dict[str, int | None]) -> dict[str, str | None]:
    return {k: (f"0x{v:08X}" if v is not None else None) for k, v in ident.items()}


def _layout_json(layout: PdoLayout) -> list[str]:
    return [object_label(e.index, e.sub) for e in layout.entries]


#: Keyword arguments every python-can bus takes (``can.BusABC`` and ``can.Bus``).
_COMMON_BUS_KWARGS = frozenset(
    {"can_filters", "fd", "data_bitrate", "timing", "auto_reset", "app_name", "config_context"}
)
_KWARG_USE = re.compile(
    r"""kwargs(?:\.get|\.pop|\.setdefault)?\(\s*["'](\w+)["']|kwargs\[["'](\w+)["']\]"""
)


def bus_option_names(interface: str) -> frozenset[str] | None:
    """The keyword options a python-can interface accepts: its ``__init__`` parameters and
    the ``kwargs`` keys its module reads; None if the interface cannot be inspected."""
    try:
        module_name, class_name = can.interfaces.BACKENDS[interface]
        module = importlib.import_module(module_name)
        cls = getattr(module, class_name)
        params = inspect.signature(cls.__init__).parameters
        source = inspect.getsource(module)
    except (KeyError, ImportError, AttributeError, OSError, TypeError, ValueError) as err:
        log.debug("bus options of %r not checked: %s", interface, err)
        return None
    names = {
        n
        for n, prm in params.items()
        if n != "self" and prm.kind not in (prm.VAR_KEYWORD, prm.VAR_POSITIONAL)
    }
    names.update(a or b for a, b in _KWARG_USE.findall(source))
    return frozenset(names | _COMMON_BUS_KWARGS)


def check_bus_options(config: HeadConfig) -> None:
    """Refuse ``bus.options`` keys the interface does not take (python-can ignores unknown
    keywords silently), with a did-you-mean; the main keys belong in ``[bus]`` itself."""
    main = {"interface", "channel", "bitrate", "receive_own_messages"}
    known = bus_option_names(config.bus.interface)
    problems = []
    for key in config.bus.options:
        if key in main:
            problems.append(f"bus.options.{key}: set it as bus.{key}, not in bus.options")
            continue
        if known is None or key in known:
            continue
        near = difflib.get_close_matches(key, sorted(known | main), n=1, cutoff=0.7)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        problems.append(
            f"bus.options.{key}: unknown option for interface {config.bus.interface!r}{hint};"
            f" expected one of {', '.join(sorted(known))}"
        )
    if problems:
        raise HeadError("\n".join(f"{config.source}: {p}" for p in problems))


def _open_bus(config: HeadConfig, *, receive_own_messages: bool) -> can.BusABC:
    check_bus_options(config)
    kwargs = dict(config.bus.options)
    kwargs.update(
        interface=config.bus.interface,
        channel=config.bus.channel,
        bitrate=config.bus.bitrate,
        receive_own_messages=receive_own_messages,
    )
    try:
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError, ImportError, TypeError) as err:
        raise HeadInitError(
            f"{config.source}: bus: cannot open {config.bus.interface!r} channel"
            f" {config.bus.channel!r}: {_one_line(err)}"
        ) from None


def scan_nodes(
    config: HeadConfig, *, wait_s: float = 0.3, limit: int = 127
) -> list[dict[str, object]]:
    """Every node answering an SDO request, with its identity 0x1018 and device type 0x1000
    (``fuzzytune head scan``); ``axis`` names the head file's axis at that node id."""
    bus = _open_bus(config, receive_own_messages=False)
    net = canopen.Network(bus)
    net.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
    net.connect()
    axes = {a.node_id: name for name, a in config.axes.items()}
    out: list[dict[str, object]] = []
    try:
        net.scanner.search(limit)
        time.sleep(wait_s)
        for nid in sorted(net.scanner.nodes):
            node = canopen.RemoteNode(nid, build_cia402_od(nid))
            net.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = config.canopen.sdo_timeout_s
            row: dict[str, object] = {"node_id": nid, "axis": axes.get(nid)}
            raw: dict[str, int | None] = {}
            for key, index, sub in (
                ("device_type", OD.DEVICE_TYPE, 0),
                ("vendor_id", OD.IDENTITY, 1),
                ("product_code", OD.IDENTITY, 2),
                ("revision", OD.IDENTITY, 3),
                ("serial", OD.IDENTITY, 4),
            ):
                try:
                    raw[key] = int(_sdo_entry(node, index, sub).raw)
                except (canopen.SdoAbortedError, canopen.SdoCommunicationError, can.CanError):
                    raw[key] = None
                row[key] = f"0x{raw[key]:08X}" if raw[key] is not None else None
            axis = axes.get(nid)
            if axis is not None:  # what bring-up would refuse, said at the bench already
                acfg = config.axes[axis]
                from_eds = eds_identity(load_od(acfg.eds, nid)) if acfg.eds is not None else {}
                row["mismatch"] = identity_problems(raw, acfg, from_eds)
            out.append(row)
    finally:
        net.disconnect()
    return out


def scan(config: HeadConfig, *, wait_s: float = 0.3, limit: int = 127) -> list[int]:
    """Node ids answering an SDO request on the configured bus (see :func:`scan_nodes`)."""
    return [
        int(cast(int, row["node_id"])) for row in scan_nodes(config, wait_s=wait_s, limit=limit)
    ]
