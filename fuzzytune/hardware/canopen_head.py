"""CANopen backend of the head: four CiA 402 drives through the ``canopen`` package.

Bring-up (:meth:`CanopenHead.open`): python-can bus → canopen ``Network``; per axis an SDO
probe of 0x1000 (device type, must be CiA 402), NMT pre-operational, heartbeat producer time
(0x1017), PDO mapping by SDO (RPDO1 = controlword 0x6040 + target 0x607A, TPDO1 = statusword
0x6041 + position actual 0x6064 on every SYNC), NMT operational, SYNC producer, and a wait
for the first TPDO of every drive.

Enable (:meth:`CanopenHead.enable`): modes of operation 0x6060 (1 = PP, 8 = CSP), PP profile
velocity (capped at each axis' ``max_rate_deg_s``) and acceleration, **target 0x607A :=
position actual 0x6064** (otherwise a stale target would be followed the moment the drive is
enabled), then the CiA 402 power state machine
Switch on disabled → Ready to switch on → Switched on → Operation enabled through the
controlword, each transition with a deadline (``state_timeout_s``, monotonic clock) that
raises :class:`~fuzzytune.errors.HeadTimeoutError` naming the last state seen.

Run: the driver's own SYNC thread (absolute monotonic deadlines, ``sync_period_s``) sends
SYNC; targets go by RPDO — PP: a new-set-point edge with "change immediately" per command;
CSP: before every SYNC the set-point moves toward the commanded goal by at most
``max_rate_deg_s`` × period (the drive applies it at the SYNC, so it never gets a jump).
Encoders come from the TPDO cache; the heartbeat and EMCY consumers feed
:meth:`CanopenHead.read_encoders`, which raises :class:`~fuzzytune.errors.HeadFaultError`
(EMCY text from :func:`fuzzytune.hardware.cia402.emcy_text`) or ``HeadTimeoutError``. Lost
TPDOs are counted against the SYNCs sent.

Raw CAN traffic can be logged with python-can's writers: candump ``.log`` written
line-buffered (readable after SIGKILL — the safe choice), or anything ``can.Logger`` knows
(``.blf``, ``.asc``, ...; those buffer internally).

This is the only fuzzytune module besides :mod:`fuzzytune.hardware.sim_drive` that imports
``can``/``canopen``.
"""

from __future__ import annotations

import contextlib
import logging
import struct
import threading
import time
from pathlib import Path
from typing import Any

import can
import canopen
from canopen.emcy import EmcyError

from fuzzytune.errors import HeadError, HeadFaultError, HeadInitError, HeadTimeoutError
from fuzzytune.hardware.cia402 import (
    CW,
    ENABLE_PATH,
    MODES_OF_OPERATION,
    OD,
    Command,
    PowerState,
    decode_statusword,
    emcy_text,
)
from fuzzytune.hardware.config import AXES, HeadConfig
from fuzzytune.hardware.head import Encoders, HeadDriver, HeadHealth
from fuzzytune.hardware.sim_drive import build_cia402_od

__all__ = ["CanopenHead", "scan", "open_can_log"]

log = logging.getLogger(__name__)

#: Poll interval while waiting for a power-state transition, s.
STATE_POLL_S = 0.001
#: Receive-thread wake-up period, s: bounds how long closing the bus takes.
NOTIFIER_CYCLE_S = 0.05
#: Longest wait for the first TPDO of every drive after NMT start, s (at least).
FIRST_TPDO_TIMEOUT_S = 0.5

_RPDO = struct.Struct("<Hi")  # controlword, target position
_TPDO = struct.Struct("<Hi")  # statusword, position actual value


class _SafeLog(can.Listener):
    """Wraps a log writer so that a writer error never stops the bus thread.

    A channel name the format cannot store (BLF wants a number; a virtual channel is a
    string) is dropped from the frame; any other error disables the log with one error line.
    """

    def __init__(self, writer: can.Listener, path: Path) -> None:
        self.writer = writer
        self.path = path
        self.failed = False

    def on_message_received(self, msg: can.Message) -> None:
        if self.failed:
            return
        try:
            self.writer.on_message_received(msg)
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
            except Exception as err:
                self._fail(err)
        except Exception as err:
            self._fail(err)

    def _fail(self, err: Exception) -> None:
        self.failed = True
        log.error("%s: CAN log stopped: %s", self.path, err)

    def stop(self) -> None:
        self.writer.stop()


def open_can_log(path: str | Path) -> tuple[can.Listener, Any]:
    """A python-can listener writing raw CAN frames to ``path``.

    ``.log`` (candump -L format) is written line-buffered, so every frame is on disk as soon
    as it is logged and a killed process leaves a readable file; other suffixes go through
    :class:`can.Logger` (``.blf``, ``.asc``, ``.csv``, ...), which buffer internally.

    Returns
    -------
    (listener, file or None)
        Stop the listener (and close the file) when done.
    """
    path = Path(path)
    if path.suffix == ".log":
        fh = open(path, "w", buffering=1, encoding="ascii")  # noqa: SIM115 - closed in _close
        return _SafeLog(can.CanutilsLogWriter(fh, channel="can0"), path), fh
    try:
        return _SafeLog(can.Logger(str(path)), path), None
    except (ValueError, OSError) as err:
        raise HeadError(f"{path}: cannot log CAN traffic: {err}") from None


class _Cycle(threading.Thread):
    """The SYNC producer: every ``period_s`` call ``before_sync()`` (CSP set-points) and send
    SYNC (COB-ID 0x80), on absolute monotonic deadlines; a late cycle is skipped, not
    bunched."""

    def __init__(self, period_s: float, before_sync, send_sync) -> None:
        super().__init__(name="fuzzytune-canopen-sync", daemon=True)
        self.period_s = period_s
        self.before_sync = before_sync
        self.send_sync = send_sync
        self.stopped = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        next_t = time.monotonic()
        while not self.stopped.is_set():
            try:
                self.before_sync()
                self.send_sync()
            except BaseException as err:  # noqa: BLE001 - reported by the driver's next read
                self.error = err
                log.error("SYNC cycle stopped: %s", err)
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


class _Axis:
    """Per-axis bookkeeping (filled by the bus thread, read by the loop)."""

    __slots__ = (
        "name",
        "node",
        "cfg",
        "tpdo_cob",
        "rpdo_cob",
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
    )

    def __init__(self, name: str, node: canopen.RemoteNode, cfg) -> None:
        self.name = name
        self.node = node
        self.cfg = cfg
        self.tpdo_cob = 0x180 + cfg.node_id
        self.rpdo_cob = 0x200 + cfg.node_id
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
    """

    backend = "canopen"

    def __init__(
        self,
        config: HeadConfig,
        *,
        network: canopen.Network | None = None,
        can_log: str | Path | None = None,
    ) -> None:
        super().__init__(config)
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
        try:
            obj = ax.node.sdo[index] if sub is None else ax.node.sdo[index][sub]
            return obj.raw
        except canopen.SdoCommunicationError:
            raise HeadTimeoutError(
                f"{ax.label()}: no SDO response reading 0x{index:04X} within"
                f" {self.config.canopen.sdo_timeout_s:g} s (drive powered? node id right?)"
            ) from None
        except canopen.SdoAbortedError as err:
            raise HeadInitError(f"{ax.label()}: SDO read of 0x{index:04X} aborted: {err}") from None

    def _sdo_write(self, ax: _Axis, index: int, value: int, sub: int | None = None) -> None:
        try:
            obj = ax.node.sdo[index] if sub is None else ax.node.sdo[index][sub]
            obj.raw = value
        except canopen.SdoCommunicationError:
            raise HeadTimeoutError(
                f"{ax.label()}: no SDO response writing 0x{index:04X} within"
                f" {self.config.canopen.sdo_timeout_s:g} s (drive powered? node id right?)"
            ) from None
        except canopen.SdoAbortedError as err:
            raise HeadInitError(
                f"{ax.label()}: SDO write of 0x{index:04X} = {value} aborted: {err}"
            ) from None

    def _send_rpdo(self, ax: _Axis, controlword: int, target_counts: int) -> None:
        self.network.send_message(ax.rpdo_cob, _RPDO.pack(controlword, target_counts))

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

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        ax = self._by_cob.get(can_id)
        if ax is None or len(data) < _TPDO.size:
            return
        sw, counts = _TPDO.unpack_from(data)
        now = time.monotonic()
        with self._rx_lock:
            k = self._syncs
            if ax.sync_index is not None:
                # A TPDO answers the latest SYNC; a skipped SYNC index is a lost frame (a late
                # frame counts once and is given back when the next one is on time).
                ax.lost_acc += k - ax.sync_index - 1
            ax.sync_index = k
            ax.received += 1
            ax.statusword = sw
            ax.counts = counts
            ax.t_rx = now

    def _on_heartbeat(self, ax: _Axis):
        def callback(can_id: int, data: bytearray, timestamp: float) -> None:
            ax.t_heartbeat = time.monotonic()
            ax.nmt_state = data[0] & 0x7F if data else None

        return callback

    def _on_emcy(self, ax: _Axis):
        def callback(entry: EmcyError) -> None:
            text = emcy_text(entry.code, entry.register)
            self._emcy.append(f"{ax.label()}: {text}")
            if entry.code & 0xFF00:
                ax.fault = (entry.code, text)
                log.error("%s: EMCY %s", ax.label(), text)
            else:
                log.info("%s: EMCY error reset", ax.label())

        return callback

    # ------------------------------------------------------------------ template hooks
    def _open(self) -> None:
        cfg = self.config
        if self._network is None:
            bus_kwargs = dict(cfg.bus.options)
            bus_kwargs.update(
                interface=cfg.bus.interface,
                channel=cfg.bus.channel,
                bitrate=cfg.bus.bitrate,
                receive_own_messages=cfg.bus.receive_own_messages,
            )
            try:
                bus = can.Bus(**bus_kwargs)
            except (can.CanError, OSError, ValueError, ImportError) as err:
                raise HeadInitError(
                    f"{cfg.source}: bus: cannot open {cfg.bus.interface!r} channel"
                    f" {cfg.bus.channel!r}: {err}"
                ) from None
            self._network = canopen.Network(bus)
            self._network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
            self._network.connect()
        try:
            self._bring_up()
        except BaseException:
            self._close()
            raise

    def _bring_up(self) -> None:
        cfg = self.config
        net = self.network
        if self._can_log is not None:
            self._log_listener, self._log_file = open_can_log(self._can_log)
            net.notifier.add_listener(self._log_listener)
        for name in AXES:
            acfg = cfg.axes[name]
            node = canopen.RemoteNode(acfg.node_id, build_cia402_od(acfg.node_id))
            net.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = cfg.canopen.sdo_timeout_s
            ax = _Axis(name, node, acfg)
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
            ax.node.nmt.state = "PRE-OPERATIONAL"
            self._sdo_write(
                ax, OD.HEARTBEAT_PRODUCER, max(1, round(cfg.canopen.heartbeat_period_s * 1000))
            )
            self._setup_pdos(ax)
        for ax in self._axes.values():
            self._by_cob[ax.tpdo_cob] = ax
            net.subscribe(ax.tpdo_cob, self._on_tpdo)
            ax.node.nmt.state = "OPERATIONAL"
        self._cycle = _Cycle(cfg.canopen.sync_period_s, self._csp_tick, self._send_sync)
        self._cycle.start()
        timeout_s = max(FIRST_TPDO_TIMEOUT_S, 20 * cfg.canopen.sync_period_s)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(ax.counts is not None for ax in self._axes.values()):
                break
            time.sleep(min(0.002, cfg.canopen.sync_period_s))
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

    def _setup_pdos(self, ax: _Axis) -> None:
        pp = self.config.canopen.mode == "pp"
        try:
            if self.config.canopen.configure_pdos:
                tp = ax.node.tpdo[1]
                tp.clear()
                tp.add_variable(OD.STATUSWORD)
                tp.add_variable(OD.POSITION_ACTUAL)
                tp.cob_id = ax.tpdo_cob
                tp.trans_type = 1  # synchronous, every SYNC
                tp.enabled = True
                tp.save()
                rp = ax.node.rpdo[1]
                rp.clear()
                rp.add_variable(OD.CONTROLWORD)
                rp.add_variable(OD.TARGET_POSITION)
                rp.cob_id = ax.rpdo_cob
                rp.trans_type = 255 if pp else 1  # PP: act on reception; CSP: on SYNC
                rp.enabled = True
                rp.save()
            else:
                for pdo, want in (
                    (ax.node.tpdo[1], (OD.STATUSWORD, OD.POSITION_ACTUAL)),
                    (ax.node.rpdo[1], (OD.CONTROLWORD, OD.TARGET_POSITION)),
                ):
                    pdo.read()
                    got = tuple(v.index for v in pdo.map)
                    if got != want or not pdo.enabled:
                        raise HeadInitError(
                            f"{ax.label()}: {pdo.name} maps {[f'0x{i:04X}' for i in got]};"
                            f" expected {[f'0x{i:04X}' for i in want]} (or set"
                            " canopen.configure_pdos = true)"
                        )
                    if pdo is ax.node.tpdo[1]:
                        ax.tpdo_cob = pdo.cob_id
                    else:
                        ax.rpdo_cob = pdo.cob_id
        except canopen.SdoCommunicationError:
            raise HeadTimeoutError(f"{ax.label()}: no SDO response while mapping PDOs") from None
        except canopen.SdoAbortedError as err:
            raise HeadInitError(f"{ax.label()}: PDO mapping refused: {err}") from None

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
            if cmd is None or transitions > 6:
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
        cfg = self.config
        mode = cfg.mode_code
        with self._csp_lock:  # no cyclic RPDO may interfere with the state machine
            self._csp_active = False
        for ax in self._axes.values():
            self._check_axis(ax, time.monotonic())
            self._sdo_write(ax, OD.MODES_OF_OPERATION, mode)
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
        timeout_s = self.config.canopen.heartbeat_timeout_s
        if ax.t_heartbeat is not None and now - ax.t_heartbeat > timeout_s:
            raise HeadTimeoutError(
                f"{ax.label()}: heartbeat lost: none for {now - ax.t_heartbeat:.3f} s"
                f" (timeout {timeout_s:g} s); last NMT state {ax.nmt_state}"
            )

    def _read(self) -> Encoders:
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
        if self._cycle is not None and self._cycle.error is not None:
            raise HeadError(f"{self._name()}: SYNC cycle stopped: {self._cycle.error}")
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
        with self._csp_lock:
            self._csp_active = False
            for ax in self._axes.values():
                counts = int(round(ax.setpoint)) if ax.setpoint is not None else int(ax.counts or 0)
                ax.goal = ax.setpoint = float(counts)
                self._send_rpdo(ax, self._cw_base | CW.HALT, counts)

    def _disable(self) -> None:
        errors = []
        with self._csp_lock:
            self._csp_active = False
        self._cw_base = Command.DISABLE_VOLTAGE.controlword
        for ax in self._axes.values():
            try:
                self._send_rpdo(ax, self._cw_base, int(ax.counts or 0))
                self._sdo_write(ax, OD.CONTROLWORD, Command.DISABLE_VOLTAGE.controlword)
                sw, state = self._statusword_sdo(ax)
                if state not in (PowerState.SWITCH_ON_DISABLED, PowerState.FAULT):
                    errors.append(f"{ax.label()}: still {state} after disable voltage")
            except HeadError as err:
                errors.append(str(err))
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
        if self._cycle is not None:
            self._cycle.stop()
            self._cycle = None
        for ax in self._axes.values():
            try:
                ax.node.nmt.state = "PRE-OPERATIONAL"  # PDOs off; power already disabled
            except Exception as err:  # bus may be gone
                log.warning("%s: NMT pre-operational failed: %s", ax.label(), err)
        if self._own_network:
            net.disconnect()
        else:  # leave the caller's network as we found it
            subs: list[tuple[int, Any]] = [(cob, self._on_tpdo) for cob in self._by_cob]
            for name, ax in self._axes.items():
                if name in self._hb_callbacks:
                    subs.append((0x700 + ax.cfg.node_id, self._hb_callbacks[name]))
                for pdo in (ax.node.tpdo[1], ax.node.rpdo[1]):
                    if pdo.cob_id is not None:
                        subs.append((pdo.cob_id, pdo.on_message))
            for can_id, callback in subs:
                with contextlib.suppress(KeyError, ValueError):
                    net.unsubscribe(can_id, callback)
            for ax in self._axes.values():
                if ax.cfg.node_id in net:
                    del net[ax.cfg.node_id]
            if self._log_listener is not None and net.notifier is not None:
                net.notifier.remove_listener(self._log_listener)
        if self._log_listener is not None:
            self._log_listener.stop()
            self._log_listener = None
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        self._network = None

    # ------------------------------------------------------------------ extras
    def health(self) -> HeadHealth:
        now = time.monotonic()
        return HeadHealth(
            lost_frames={n: max(0, ax.lost_acc) for n, ax in self._axes.items()},
            emcy=list(self._emcy),
            heartbeat_age_s={
                n: now - ax.t_heartbeat for n, ax in self._axes.items() if ax.t_heartbeat
            },
        )

    def info(self) -> dict[str, object]:
        out: dict[str, object] = dict(super().info())
        out["bus"] = f"{self.config.bus.interface}:{self.config.bus.channel}"
        out["mode"] = MODES_OF_OPERATION[self.config.mode_code]
        axes = {}
        for name, ax in self._axes.items():
            sw, state = self._statusword_sdo(ax)
            axes[name] = {
                "node_id": ax.cfg.node_id,
                "device_type": f"0x{int(self._sdo_read(ax, OD.DEVICE_TYPE)):08X}",
                "device_name": str(self._sdo_read(ax, OD.DEVICE_NAME)),
                "statusword": f"0x{sw:04X}",
                "state": state.name if state else "unknown",
                "error": emcy_text(int(self._sdo_read(ax, OD.ERROR_CODE))),
                "position_deg": round(
                    ax.cfg.to_deg(int(self._sdo_read(ax, OD.POSITION_ACTUAL))), 4
                ),
            }
        out["axes"] = axes
        return out


def scan(config: HeadConfig, *, wait_s: float = 0.3, limit: int = 127) -> list[int]:
    """Node ids answering an SDO request on the configured bus (``fuzzytune head scan``).

    Parameters
    ----------
    config : HeadConfig
        Only ``[bus]`` is used.
    wait_s : float
        How long to collect answers after the requests, s.
    limit : int
        Highest node id probed.
    """
    try:
        bus = can.Bus(
            interface=config.bus.interface,
            channel=config.bus.channel,
            bitrate=config.bus.bitrate,
            **config.bus.options,
        )
    except (can.CanError, OSError, ValueError, ImportError) as err:
        raise HeadInitError(
            f"{config.source}: bus: cannot open {config.bus.interface!r} channel"
            f" {config.bus.channel!r}: {err}"
        ) from None
    net = canopen.Network(bus)
    net.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
    net.connect()
    try:
        net.scanner.search(limit)
        time.sleep(wait_s)
        return sorted(net.scanner.nodes)
    finally:
        net.disconnect()
