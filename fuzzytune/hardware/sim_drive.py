"""Simulated CiA 402 position drives: canopen ``LocalNode`` objects on python-can's virtual bus.

Every protocol path of :class:`~fuzzytune.hardware.canopen_head.CanopenHead` runs against
these drives in CI, without hardware: SDO (served by canopen's ``SdoServer``), NMT, heartbeat
producer, EMCY producer, the CiA 402 power state machine, profile position (PP) and cyclic
synchronous position (CSP), RPDO reception and TPDO transmission on SYNC.

canopen's ``LocalNode`` neither applies received PDOs nor sends PDOs on SYNC by itself, so
this module subscribes to the RPDO COB-IDs and to SYNC and does both, decoding the mapping
the master wrote into 0x1400/0x1600 and 0x1800/0x1A00 (CiA 301 §7.5.2.35–38).

Like real drives they supervise their master in one of the two CiA 301 ways: a heartbeat
consumer (0x1016, §7.2.8.3.2.2: monitoring of a producer starts with its first heartbeat) or
node guarding (§7.2.8.3.2.1: they answer each guarding request, a remote frame on
0x700 + node id, with their NMT state and a toggle bit that starts at 0; life guarding starts
with the first request and fires when none came for guard time 0x100C x life time factor
0x100D). On the loss of the master they send EMCY 0x8130, react as their abort connection
option code 0x6007 says (CiA 402-2 §8.4.1: 0 = no action — the default, as in most vendors'
EDS files —, 1 = fault, 2 = disable voltage, 3 = quick stop, then switch on disabled after
:data:`QUICK_STOP_RAMP_S`), and change NMT state as 0x1029:01 says (0 = pre-operational when
operational, the default; 1 = no change; 2 = stopped). The timers run in one thread of
:class:`SimDrives`. Their object dictionary is exported as an EDS
by :func:`write_sim_eds` (``heads/drives/fuzzytune-sim-cia402.eds``, node-id relative
entries as ``$NODEID+...``), which the bundled sim head gives to the master.

The position follows its target with a first-order lag (time constant ``time_constant_s``),
capped at the profile velocity in PP; it is integrated on SYNC (and on each PDO), on the
monotonic clock. Fault injection: :meth:`SimDrive.drop_tpdos`, :meth:`SimDrive.inject_fault`
(fault + EMCY), :meth:`SimDrive.send_emcy` (an EMCY without a state change),
:meth:`SimDrive.stop_heartbeat`, :meth:`SimDrive.reset_node` (NMT reset: boot-up, power off;
optionally without the boot-up message and starting itself), :meth:`SimDrive.stick_toggle`
(guarding answers that repeat the toggle bit), :meth:`SimDrive.freeze_encoder`,
:meth:`SimDrive.refuse_power`.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Mapping
from types import TracebackType
from typing import Any

import can
import canopen
from canopen import objectdictionary as odm
from canopen.objectdictionary import datatypes as dt

from fuzzytune.errors import HeadError
from fuzzytune.hardware.cia402 import (
    ABORT_CONNECTION_OPTIONS,
    CW,
    OD,
    SW,
    Command,
    PowerState,
    decode_command,
)
from fuzzytune.hardware.config import AXES, HeadConfig

__all__ = ["build_cia402_od", "write_sim_eds", "SimDrive", "SimDrives"]

log = logging.getLogger(__name__)

#: Period of the simulated heartbeat-consumer and life-guarding timers, s.
CONSUMER_POLL_S = 0.002
#: Quick stop (0x6007 = 3): time from QUICK STOP ACTIVE to SWITCH ON DISABLED, s (0x605A = 2).
QUICK_STOP_RAMP_S = 0.02

_INT = {
    dt.INTEGER8: "b",
    dt.INTEGER16: "h",
    dt.INTEGER32: "i",
    dt.UNSIGNED8: "B",
    dt.UNSIGNED16: "H",
    dt.UNSIGNED32: "I",
}


def _var(
    name: str,
    index: int,
    sub: int,
    dtype: int,
    access: str,
    default=None,
    pdo=False,
    relative: int | None = None,
):
    """An OD variable; ``relative`` = offset from the node id (EDS ``$NODEID+0x...``)."""
    v = odm.ODVariable(name, index, sub)
    v.data_type = dtype
    v.access_type = access
    v.default = default
    v.pdo_mappable = pdo
    if relative is not None:
        v.relative = True
        # canopen sets/reads default_raw dynamically (EDS import/export) without declaring it
        v.default_raw = f"$NODEID+0x{relative:X}"  # type: ignore[attr-defined]
    return v


#: Identity of the simulated drive (0x1018, EDS [DeviceInfo]). Vendor-ID 0 = none assigned
#: by CiA: the simulator is nobody's product.
SIM_VENDOR_ID = 0x00000000
SIM_PRODUCT_CODE = 0x00000402
SIM_REVISION = 0x00010000
SIM_EDS_NAME = "fuzzytune-sim-cia402.eds"


def build_cia402_od(node_id: int, *, n_pdos: int = 4) -> odm.ObjectDictionary:
    """Object dictionary of a CiA 402 position drive (the objects fuzzytune uses).

    The same dictionary serves the simulated drive (``LocalNode``) and the master's view of
    any CiA 402 drive (``RemoteNode``): the indices are the standard ones.

    Parameters
    ----------
    node_id : int
        1..127; the predefined COB-IDs (CiA 301 Table 59) are computed from it.
    n_pdos : int
        RPDO and TPDO channels (1..4).
    """
    od = odm.ObjectDictionary()
    od.node_id = node_id
    info = od.device_information
    info.vendor_name = "fuzzytune (simulated)"
    info.vendor_number = SIM_VENDOR_ID
    info.product_name = "fuzzytune sim CiA 402 drive"
    info.product_number = SIM_PRODUCT_CODE
    info.revision_number = SIM_REVISION
    # canopen annotates these counts Optional[bool]; its EDS reader stores an int (wrong stub)
    info.nr_of_RXPDO = n_pdos  # type: ignore[assignment]
    info.nr_of_TXPDO = n_pdos  # type: ignore[assignment]
    info.allowed_baudrates = {125_000, 250_000, 500_000, 1_000_000}
    od.add_object(_var("Device type", OD.DEVICE_TYPE, 0, dt.UNSIGNED32, "ro", 0x00020192))
    od.add_object(_var("Error register", OD.ERROR_REGISTER, 0, dt.UNSIGNED8, "ro", 0, pdo=True))
    od.add_object(
        _var(
            "Manufacturer device name",
            OD.DEVICE_NAME,
            0,
            dt.VISIBLE_STRING,
            "const",
            "fuzzytune sim CiA 402 drive",
        )
    )
    consumer = odm.ODArray("Consumer heartbeat time", OD.HEARTBEAT_CONSUMER)
    consumer.add_member(
        _var("Highest sub-index supported", OD.HEARTBEAT_CONSUMER, 0, dt.UNSIGNED8, "ro", 4)
    )
    for sub in range(1, 5):
        consumer.add_member(
            _var(
                f"Consumer heartbeat time {sub}", OD.HEARTBEAT_CONSUMER, sub, dt.UNSIGNED32, "rw", 0
            )
        )
    od.add_object(consumer)
    od.add_object(_var("Producer heartbeat time", OD.HEARTBEAT_PRODUCER, 0, dt.UNSIGNED16, "rw", 0))
    od.add_object(
        _var("Communication cycle period", OD.COMM_CYCLE_PERIOD, 0, dt.UNSIGNED32, "rw", 0)
    )
    od.add_object(_var("Guard time", OD.GUARD_TIME, 0, dt.UNSIGNED16, "rw", 0))
    od.add_object(_var("Life time factor", OD.LIFE_TIME_FACTOR, 0, dt.UNSIGNED8, "rw", 0))
    behaviour = odm.ODArray("Error behavior object", OD.ERROR_BEHAVIOUR)
    behaviour.add_member(
        _var("Highest sub-index supported", OD.ERROR_BEHAVIOUR, 0, dt.UNSIGNED8, "ro", 1)
    )
    behaviour.add_member(_var("Communication error", OD.ERROR_BEHAVIOUR, 1, dt.UNSIGNED8, "rw", 0))
    od.add_object(behaviour)
    interp = odm.ODRecord("Interpolation time period", OD.INTERPOLATION_PERIOD)
    for sub, name, dtype, access, value in (
        (0, "Highest sub-index supported", dt.UNSIGNED8, "ro", 2),
        (1, "Interpolation time period value", dt.UNSIGNED8, "rw", 1),
        (2, "Interpolation time index", dt.INTEGER8, "rw", -3),
    ):
        interp.add_member(_var(name, OD.INTERPOLATION_PERIOD, sub, dtype, access, value))
    od.add_object(interp)
    ident = odm.ODRecord("Identity object", OD.IDENTITY)
    for sub, name, value, rel in (
        (0, "Highest sub-index supported", 4, None),
        (1, "Vendor-ID", SIM_VENDOR_ID, None),
        (2, "Product code", SIM_PRODUCT_CODE, None),
        (3, "Revision number", SIM_REVISION, None),
        (4, "Serial number", node_id, 0),  # serial = node id
    ):
        ident.add_member(
            _var(
                name,
                OD.IDENTITY,
                sub,
                dt.UNSIGNED8 if sub == 0 else dt.UNSIGNED32,
                "ro",
                value,
                relative=rel,
            )
        )
    od.add_object(ident)
    for n in range(n_pdos):
        for comm, mapping, base, label in (
            (OD.RPDO_COMM + n, OD.RPDO_MAP + n, 0x200, "RPDO"),
            (OD.TPDO_COMM + n, OD.TPDO_MAP + n, 0x180, "TPDO"),
        ):
            rec = odm.ODRecord(f"{label} {n + 1} communication parameter", comm)
            offset = base + 0x100 * n if n == 0 else (base + 0x100 * n) | 0x80000000
            cob = (offset + node_id) & 0xFFFFFFFF
            subs = [
                (0, "Highest sub-index supported", dt.UNSIGNED8, "ro", 5, None),
                (1, "COB-ID", dt.UNSIGNED32, "rw", cob, offset),
                (2, "Transmission type", dt.UNSIGNED8, "rw", 1 if label == "TPDO" else 255, None),
                (3, "Inhibit time", dt.UNSIGNED16, "rw", 0, None),
                (5, "Event timer", dt.UNSIGNED16, "rw", 0, None),
            ]
            for sub, name, dtype, access, value, rel in subs:
                rec.add_member(_var(name, comm, sub, dtype, access, value, relative=rel))
            od.add_object(rec)
            mrec = odm.ODRecord(f"{label} {n + 1} mapping parameter", mapping)
            if n == 0 and label == "RPDO":
                default = [(OD.CONTROLWORD << 16) | 16, (OD.TARGET_POSITION << 16) | 32]
            elif n == 0:
                default = [(OD.STATUSWORD << 16) | 16, (OD.POSITION_ACTUAL << 16) | 32]
            else:
                default = []
            mrec.add_member(
                _var("Number of mapped objects", mapping, 0, dt.UNSIGNED8, "rw", len(default))
            )
            for sub in range(1, 9):
                value = default[sub - 1] if sub <= len(default) else 0
                mrec.add_member(
                    _var(f"Mapped object {sub}", mapping, sub, dt.UNSIGNED32, "rw", value)
                )
            od.add_object(mrec)
    for index, name, dtype, access, initial in (
        (OD.ABORT_CONNECTION, "Abort connection option code", dt.INTEGER16, "rw", 0),
        (OD.ERROR_CODE, "Error code", dt.UNSIGNED16, "ro", 0),
        (OD.CONTROLWORD, "Controlword", dt.UNSIGNED16, "rw", 0),
        (OD.STATUSWORD, "Statusword", dt.UNSIGNED16, "ro", 0),
        (OD.MODES_OF_OPERATION, "Modes of operation", dt.INTEGER8, "rw", 1),
        (OD.MODES_DISPLAY, "Modes of operation display", dt.INTEGER8, "ro", 1),
        (OD.POSITION_ACTUAL, "Position actual value", dt.INTEGER32, "ro", 0),
        (OD.TARGET_POSITION, "Target position", dt.INTEGER32, "rw", 0),
        (OD.PROFILE_VELOCITY, "Profile velocity", dt.UNSIGNED32, "rw", 100_000),
        (OD.PROFILE_ACCELERATION, "Profile acceleration", dt.UNSIGNED32, "rw", 1_000_000),
        (OD.PROFILE_DECELERATION, "Profile deceleration", dt.UNSIGNED32, "rw", 1_000_000),
        (OD.SUPPORTED_MODES, "Supported drive modes", dt.UNSIGNED32, "ro", (1 << 0) | (1 << 7)),
    ):
        od.add_object(_var(name, index, 0, dtype, access, initial, pdo=True))
    return od


def write_sim_eds(path=None) -> str:
    """The simulated drive's object dictionary as an EDS (``heads/drives/`` holds it).

    Node-id dependent values are written ``$NODEID+...``, so one file serves every axis.
    """
    from fuzzytune.hardware.eds import export_eds

    return export_eds(build_cia402_od(1), path)


class SimDrive:
    """One simulated CiA 402 drive.

    Parameters
    ----------
    node_id : int
        CANopen node id.
    time_constant_s : float
        First-order position time constant, s (0 = follows the target at once, still capped
        by the profile velocity in PP).
    position_counts : int
        Start position, counts.
    od : canopen.ObjectDictionary, optional
        The drive's dictionary (:func:`fuzzytune.hardware.eds.sim_dictionary`: a vendor's
        EDS with its defaults and layout); default :func:`build_cia402_od`.
    """

    def __init__(
        self,
        node_id: int,
        *,
        time_constant_s: float = 0.01,
        position_counts: int = 0,
        od: odm.ObjectDictionary | None = None,
    ):
        self.node_id = node_id
        self.node = canopen.LocalNode(node_id, od if od is not None else build_cia402_od(node_id))
        self.time_constant_s = float(time_constant_s)
        self.state = PowerState.SWITCH_ON_DISABLED
        self.position = float(position_counts)
        self._pp_target = float(position_counts)
        self._cw = 0
        self._halt = False
        self._ack = False
        self._error_code = 0
        self._frozen: int | None = None
        self._drop_tpdos = 0
        self._heartbeat_blocked = False
        self._refuse_power = False
        self._t = time.monotonic()
        self._lock = threading.RLock()
        self._rpdo: dict[int, list[tuple[int, int, int]]] = {}
        self._tpdo: list[tuple[int, int, list[tuple[int, int, int]]]] = []
        self._sync_count = 0
        self.tpdos_sent = 0
        self.rpdos_received = 0
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self._maps_dirty = True
        #: Heartbeat consumer 0x1016: producer node id → [timeout s, last heartbeat or None].
        self._consumed: dict[int, list] = {}
        self.consumer_events: list[int] = []  # producers whose heartbeat was lost
        #: Node guarding: time of the last guarding request (None = life guarding not started),
        #: the toggle bit of the next answer, and how many life guarding events fired.
        self._guard_t: float | None = None
        self._toggle = 0
        self._stuck_toggle = False
        self.guard_requests = 0
        self.life_guard_events = 0
        self._quick_stop_t: float | None = None

    # ------------------------------------------------------------------ fault injection
    def drop_tpdos(self, n: int = 1) -> None:
        """Do not send the next ``n`` TPDOs (lost frames)."""
        with self._lock:
            self._drop_tpdos += int(n)

    def inject_fault(self, code: int = 0x2310, register: int = 0x03) -> None:
        """Go to FAULT and send an EMCY with ``code`` (default: continuous over-current)."""
        with self._lock:
            self._error_code = code
            self.state = PowerState.FAULT
            self._register = register
        self.node.emcy.send(code, register)

    def send_emcy(self, code: int, register: int = 0x11) -> None:
        """Send an EMCY without changing state (a warning such as 0x8120, or 0 = reset)."""
        if code == 0:
            self.node.emcy.reset()
        else:
            self.node.emcy.send(code, register)

    def reset_node(self, *, boot_up: bool = True, auto_start: bool = False) -> None:
        """NMT reset (as after a brown-out or a watchdog reset of the drive's firmware):
        power off, boot-up message, pre-operational; the master's settings are lost.

        ``boot_up=False``: the boot-up message is lost (e.g. the drive's transceiver came up
        after it); ``auto_start=True``: the drive starts itself into OPERATIONAL (NMT
        auto-start, as many drives can be configured), so only its guarding answers' toggle
        bit, back at 0, shows the reset."""
        with self._lock:
            self.state = PowerState.SWITCH_ON_DISABLED
            self._guard_t = None
            self._toggle = 0  # CiA 301: the first guarding answer after a reset has toggle 0
            self._stuck_toggle = False
        if boot_up:
            _nmt(self.node, 0x81)
        else:
            canopen.nmt.NmtBase.send_command(self.node.nmt, 0x81)  # the state, no message
        _nmt(self.node, 0x01 if auto_start else 0x80)

    def stick_toggle(self, stuck: bool = True) -> None:
        """Answer guarding requests with the toggle bit of the previous answer (a firmware
        fault, or a gateway replaying a stale frame): the master must call it a guarding
        error (CiA 301: the bit alternates between two consecutive answers)."""
        with self._lock:
            self._stuck_toggle = stuck

    def stop_heartbeat(self) -> None:
        """Stop producing heartbeats (as a drive that lost power or its CAN link would)."""
        self._heartbeat_blocked = True
        self.node.nmt.stop_heartbeat()

    def refuse_power(self, refuse: bool = True) -> None:
        """Ignore power-up commands past Ready to switch on (e.g. the enable input is open)."""
        with self._lock:
            self._refuse_power = refuse

    def freeze_encoder(self, frozen: bool = True) -> None:
        """Keep reporting the present position while the axis goes on moving (stuck encoder)."""
        with self._lock:
            self._frozen = int(round(self.position)) if frozen else None

    # ------------------------------------------------------------------ OD access
    @property
    def statusword(self) -> int:
        """Statusword 0x6041 of the present state."""
        sw = self.state.statusword | SW.REMOTE
        if self.state in (
            PowerState.SWITCHED_ON,
            PowerState.OPERATION_ENABLED,
            PowerState.QUICK_STOP_ACTIVE,
        ):
            sw |= SW.VOLTAGE_ENABLED
        if abs(self._current_target() - self.position) < 1.0:
            sw |= SW.TARGET_REACHED
        if self._ack:
            sw |= SW.SETPOINT_ACK
        return sw

    def _mode(self) -> int:
        raw = self.node.data_store.get(OD.MODES_OF_OPERATION, {}).get(0)
        return struct.unpack("<b", raw)[0] if raw else 1

    def _stored_target(self) -> float:
        raw = self.node.data_store.get(OD.TARGET_POSITION, {}).get(0)
        return float(struct.unpack("<i", raw)[0]) if raw else self.position

    def _current_target(self) -> float:
        if self._mode() == 8:
            return self._stored_target()
        return self._pp_target

    def reported_position(self) -> int:
        """Position actual value 0x6064 as the drive reports it, counts."""
        return self._frozen if self._frozen is not None else int(round(self.position))

    def _on_read(self, index: int, subindex: int, od) -> int | None:
        with self._lock:
            self._advance()
            if index == OD.STATUSWORD:
                return self.statusword
            if index == OD.POSITION_ACTUAL:
                return self.reported_position()
            if index == OD.MODES_DISPLAY:
                return self._mode()
            if index == OD.ERROR_CODE:
                return self._error_code
            if index == OD.ERROR_REGISTER:
                return getattr(self, "_register", 0) if self._error_code else 0
        return None

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        from fuzzytune.hardware.eds import sim_write_check

        sim_write_check(self.node, index, subindex, data)  # PDO mapping rules of a real drive
        if index == OD.CONTROLWORD:
            self._controlword(struct.unpack("<H", data)[0])
        elif 0x1400 <= index <= 0x1BFF:
            self._maps_dirty = True
        elif index == OD.HEARTBEAT_PRODUCER and self._heartbeat_blocked:
            self.node.nmt.stop_heartbeat()
        elif index == OD.HEARTBEAT_CONSUMER and subindex:
            self._configure_consumer(subindex, struct.unpack("<I", data)[0])

    # ------------------------------------------------------------------ heartbeat consumer
    def _configure_consumer(self, subindex: int, value: int) -> None:
        """0x1016:n = producer node id << 16 | time ms (CiA 301 §7.5.2.19); 0 = off.

        Monitoring of a producer starts with its first heartbeat after this (as in CiA 301).
        """
        with self._lock:
            from fuzzytune.hardware.eds import capacity

            entries: dict[int, int] = {}
            array = self.node.object_dictionary[OD.HEARTBEAT_CONSUMER]
            n_subs = capacity(array) if isinstance(array, odm.ODArray | odm.ODRecord) else 0
            for sub in range(1, max(n_subs, subindex) + 1):  # the entries this drive has
                raw = value if sub == subindex else self._read_u(OD.HEARTBEAT_CONSUMER, sub)
                node, ms = (raw >> 16) & 0x7F, raw & 0xFFFF
                if node and ms:
                    entries[node] = ms
            old = self._consumed
            self._consumed = {
                node: [ms / 1000.0, old[node][1] if node in old else None]
                for node, ms in entries.items()
            }
        net = self.node.network if self.node.has_network() else None
        if net is not None:
            for node in entries:
                if node not in old:
                    net.subscribe(0x700 + node, self._on_consumed_heartbeat)

    def _on_consumed_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            entry = self._consumed.get(can_id - 0x700)
            if entry is not None:
                entry[1] = time.monotonic()

    def _value(self, index: int, sub: int, fmt: str, default: int) -> int:
        """An object's present value (the OD default until written); ``default`` if absent."""
        try:
            return struct.unpack(fmt, self.node.get_data(index, sub))[0]
        except (KeyError, struct.error, canopen.SdoAbortedError):
            return default

    def check_consumer(self, now: float) -> None:
        """The supervision timers: heartbeat consumer deadlines and life guarding; on a loss,
        :meth:`_master_lost`. Also ends a quick stop (:data:`QUICK_STOP_RAMP_S`)."""
        lost = []
        guarding_lost = False
        with self._lock:
            for node, entry in self._consumed.items():
                if entry[1] is not None and now - entry[1] > entry[0]:
                    entry[1] = None  # re-armed by the next heartbeat
                    lost.append(node)
            life_s = self._life_time_s()
            if self._guard_t is not None and life_s and now - self._guard_t > life_s:
                self._guard_t = None  # re-armed by the next guarding request
                guarding_lost = True
                self.life_guard_events += 1
            if self._quick_stop_t is not None and now - self._quick_stop_t > QUICK_STOP_RAMP_S:
                self._quick_stop_t = None
                if self.state is PowerState.QUICK_STOP_ACTIVE:
                    self.state = PowerState.SWITCH_ON_DISABLED  # 0x605A = 2: transition 12
            self.consumer_events.extend(lost)
        if lost:
            self._master_lost(f"heartbeat of node(s) {lost} lost")
        if guarding_lost:
            self._master_lost(f"life guarding: no guarding request for {life_s:.3f} s")

    def _life_time_s(self) -> float:
        """Node life time = guard time 0x100C (ms) x life time factor 0x100D, s; 0 = off."""
        return (
            self._value(OD.GUARD_TIME, 0, "<H", 0)
            * self._value(OD.LIFE_TIME_FACTOR, 0, "<B", 0)
            / 1000.0
        )

    def _master_lost(self, why: str) -> None:
        """EMCY 0x8130, the 0x6007 reaction (CiA 402-2 §8.4.1), the 0x1029:01 NMT change."""
        option = self._value(OD.ABORT_CONNECTION, 0, "<h", 0)
        with self._lock:
            self._advance()
            s = self.state
            if option == 1 or option < 0:  # fault (negative: manufacturer-specific; a fault here)
                self._error_code = 0x8130
                self._register = 0x11
                self.state = PowerState.FAULT
            elif option == 2 and s is not PowerState.FAULT:
                self.state = PowerState.SWITCH_ON_DISABLED
            elif option == 3 and s is PowerState.OPERATION_ENABLED:
                self.state = PowerState.QUICK_STOP_ACTIVE  # transition 11: stops, then powers off
                self._pp_target = self.position
                self._quick_stop_t = time.monotonic()
            elif option == 3 and s in (PowerState.SWITCHED_ON, PowerState.READY_TO_SWITCH_ON):
                self.state = PowerState.SWITCH_ON_DISABLED
        log.info(  # the master reports the stop; this is the simulated drive's own note
            "node %d: %s: 0x6007 = %d (%s)",
            self.node_id,
            why,
            option,
            ABORT_CONNECTION_OPTIONS.get(option, "manufacturer-specific"),
        )
        if not self.node.has_network():
            return
        self.node.emcy.send(0x8130, 0x11)
        behaviour = self._value(OD.ERROR_BEHAVIOUR, 1, "<B", 0)
        if behaviour == 0 and self.node.nmt.state == "OPERATIONAL":
            _nmt(self.node, 0x80)
        elif behaviour == 2:
            _nmt(self.node, 0x02)

    # ------------------------------------------------------------------ node guarding
    def on_guard_request(self) -> None:
        """A guarding request (remote frame 0x700 + id): answer NMT state | toggle bit,
        and (re)start life guarding."""
        with self._lock:
            self._guard_t = time.monotonic()
            self.guard_requests += 1
            if self._heartbeat_blocked or not self.node.has_network():
                return  # no answer: the toggle alternates per answer sent, not per request
            toggle = self._toggle
            if not self._stuck_toggle:
                self._toggle ^= 1
            state = self.node.nmt._state  # canopen keeps the NMT state code there
        self.node.network.send_message(0x700 + self.node_id, bytes([(toggle << 7) | state]))

    # ------------------------------------------------------------------ state machine
    def _controlword(self, cw: int) -> None:
        """Apply a controlword (CiA 402-2 Table 30 transitions, PP set-point handshake)."""
        with self._lock:
            self._advance()
            prev, self._cw = self._cw, cw
            s = self.state
            if cw & CW.FAULT_RESET and not prev & CW.FAULT_RESET:
                if s is PowerState.FAULT:
                    self._error_code = 0
                    self.state = PowerState.SWITCH_ON_DISABLED  # transition 15
                    if self.node.has_network():
                        self.node.emcy.reset()  # EMCY "error reset" (code 0)
                return
            if s in (PowerState.FAULT, PowerState.FAULT_REACTION_ACTIVE):
                return
            cmd = decode_command(cw)
            new = s
            if cmd is Command.DISABLE_VOLTAGE:
                new = PowerState.SWITCH_ON_DISABLED  # 7, 9, 10, 12
            elif cmd is Command.QUICK_STOP:
                if s is PowerState.OPERATION_ENABLED:
                    new = PowerState.QUICK_STOP_ACTIVE  # 11
                elif s is not PowerState.QUICK_STOP_ACTIVE:
                    new = PowerState.SWITCH_ON_DISABLED  # 7, 10
            elif cmd is Command.SHUTDOWN:
                if s in (
                    PowerState.SWITCH_ON_DISABLED,
                    PowerState.SWITCHED_ON,
                    PowerState.OPERATION_ENABLED,
                ):
                    new = PowerState.READY_TO_SWITCH_ON  # 2, 6, 8
            elif cmd is Command.SWITCH_ON and not self._refuse_power:
                if s in (PowerState.READY_TO_SWITCH_ON, PowerState.OPERATION_ENABLED):
                    new = PowerState.SWITCHED_ON  # 3, 5
            elif cmd is Command.ENABLE_OPERATION:
                if s in (PowerState.SWITCHED_ON, PowerState.QUICK_STOP_ACTIVE):
                    new = PowerState.OPERATION_ENABLED  # 4, 16
            if new is PowerState.OPERATION_ENABLED and s is not new:
                # PP holds the present position until a new set-point; CSP follows 0x607A
                # at once — which is why the master must set it to 0x6064 before enabling.
                self._pp_target = self.position
            self.state = new
            self._halt = bool(cw & CW.HALT)
            if self._halt:
                self._pp_target = self.position
            if self.state is PowerState.OPERATION_ENABLED and self._mode() == 1:
                if cw & CW.NEW_SETPOINT and not prev & CW.NEW_SETPOINT and not self._halt:
                    self._pp_target = self._stored_target()
                    self._ack = True
                elif not cw & CW.NEW_SETPOINT:
                    self._ack = False

    def _advance(self) -> None:
        now = time.monotonic()
        dt_s = max(0.0, now - self._t)
        self._t = now
        if self.state is not PowerState.OPERATION_ENABLED or self._halt or dt_s == 0:
            return
        target = self._current_target()
        k = 1.0 if self.time_constant_s == 0 else 1.0 - math.exp(-dt_s / self.time_constant_s)
        step = (target - self.position) * k
        if self._mode() == 1:
            raw = self.node.data_store.get(OD.PROFILE_VELOCITY, {}).get(0)
            vmax = struct.unpack("<I", raw)[0] if raw else 100_000
            cap = vmax * dt_s
            step = max(-cap, min(cap, step))
        self.position += step

    # ------------------------------------------------------------------ PDOs
    def _read_u(self, index: int, sub: int) -> int:
        return int.from_bytes(self.node.get_data(index, sub), "little")

    def _rebuild_maps(self) -> None:
        rpdo: dict[int, list[tuple[int, int, int]]] = {}
        tpdo: list[tuple[int, int, list[tuple[int, int, int]]]] = []
        for n in range(4):
            for comm, mapping, is_rx in (
                (OD.RPDO_COMM + n, OD.RPDO_MAP + n, True),
                (OD.TPDO_COMM + n, OD.TPDO_MAP + n, False),
            ):
                od = self.node.object_dictionary
                if comm not in od or mapping not in od:
                    continue
                cob = self._read_u(comm, 1)
                if cob & 0x80000000:
                    continue
                entries = []
                for sub in range(1, self._read_u(mapping, 0) + 1):
                    value = self._read_u(mapping, sub)
                    entries.append((value >> 16, (value >> 8) & 0xFF, value & 0xFF))
                if is_rx:
                    rpdo[cob & 0x7FF] = entries
                else:
                    tpdo.append((cob & 0x7FF, self._read_u(comm, 2), entries))
        self._rpdo, self._tpdo = rpdo, tpdo
        self._maps_dirty = False
        net = self.node.network
        for cob in rpdo:
            net.subscribe(cob, self._on_rpdo)

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        if self._maps_dirty:
            self._rebuild_maps()
        entries = self._rpdo.get(can_id)
        if entries is None:
            return
        self.rpdos_received += 1
        offset = 0
        cw = None
        for index, sub, bits in entries:
            size = bits // 8
            chunk = bytes(data[offset : offset + size])
            offset += size
            if len(chunk) != size:
                log.warning("node %d: RPDO 0x%X too short for its mapping", self.node_id, can_id)
                return
            if index == OD.CONTROLWORD:
                cw = chunk
                continue
            self.node.set_data(index, sub, chunk)
        if cw is not None:
            self.node.set_data(OD.CONTROLWORD, 0, cw)

    def on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """SYNC: integrate the motion, then send every synchronous TPDO that is due."""
        if self.node.nmt.state != "OPERATIONAL":
            return
        if self._maps_dirty:
            self._rebuild_maps()
        with self._lock:
            self._advance()
            self._sync_count += 1
            due = [
                (cob, e)
                for cob, ttype, e in self._tpdo
                if 1 <= ttype <= 240 and self._sync_count % ttype == 0
            ]
            payloads = []
            for cob, entries in due:
                if self._drop_tpdos > 0:
                    self._drop_tpdos -= 1
                    continue
                payload = b"".join(self.node.get_data(i, s) for i, s, _ in entries)
                payloads.append((cob, payload))
        for cob, payload in payloads:
            self.node.network.send_message(cob, payload)
            self.tpdos_sent += 1


def _node_id(node: canopen.LocalNode) -> int:
    """A local node's id (canopen types it Optional: a node id is set on every sim drive)."""
    return int(node.id or 0)


def _nmt(node: canopen.LocalNode, code: int) -> None:
    """An NMT command on a simulated drive. canopen's ``NmtSlave`` reads 0x1017 when it enters
    pre-operational; a drive without a heartbeat producer (node guarding only) has none."""
    if OD.HEARTBEAT_PRODUCER in node.object_dictionary:
        node.nmt.send_command(code)
        return
    canopen.nmt.NmtBase.send_command(node.nmt, code)  # the state change alone
    if node.nmt._state == 0:
        node.network.send_message(0x700 + _node_id(node), b"\x00")  # boot-up


class _GuardRequests(can.Listener):
    """Hands each node-guarding request (remote frame on 0x700 + node id) to its drive."""

    def __init__(self, drives) -> None:
        self.by_cob = {0x700 + d.node_id: d for d in drives}

    def on_message_received(self, msg: can.Message) -> None:
        if not msg.is_remote_frame:
            return
        drive = self.by_cob.get(msg.arbitration_id)
        if drive is not None:
            try:
                drive.on_guard_request()
            except Exception as err:  # a stopping bus: never kill the receive thread
                log.debug("node %d: guarding answer not sent: %s", drive.node_id, err)


class SimDrives:
    """Several simulated drives on one python-can bus (one canopen ``Network``).

    Parameters
    ----------
    node_ids : mapping name → node id
        The drives to create (names are only for lookup, e.g. axis names).
    channel : str
        python-can channel; the master must open the same one.
    interface : str
        python-can interface, ``"virtual"`` for in-process tests.
    time_constant_s : float
        First-order time constant of every drive, s.
    start_counts : mapping name → int, optional
        Start positions, counts.
    """

    def __init__(
        self,
        node_ids: Mapping[str, int],
        *,
        channel: str = "fuzzytune",
        interface: str = "virtual",
        time_constant_s: float = 0.01,
        start_counts: Mapping[str, int] | None = None,
        options: Mapping[str, object] | None = None,
        dictionaries: Mapping[str, odm.ObjectDictionary] | None = None,
    ) -> None:
        start_counts = start_counts or {}
        dictionaries = dictionaries or {}
        self.options: dict[str, Any] = dict(options or {})  # python-can bus keyword arguments
        self._watch: threading.Thread | None = None
        self._watch_stop = threading.Event()
        self.drives = {
            name: SimDrive(
                nid,
                time_constant_s=time_constant_s,
                position_counts=int(start_counts.get(name, 0)),
                od=dictionaries.get(name),
            )
            for name, nid in node_ids.items()
        }
        self.channel = channel
        self.interface = interface
        self.network: canopen.Network | None = None

    @classmethod
    def from_config(
        cls,
        config: HeadConfig,
        *,
        start_deg: Mapping[str, float] | None = None,
        interfaces: tuple[str, ...] = ("virtual",),
    ) -> SimDrives:
        """Four drives for a head file, starting at ``start_deg`` (default ``home_deg``),
        each with the dictionary of its axis' ``eds`` (its defaults and layout: the virtual
        head rehearses the real drive) or the built-in one
        (:func:`fuzzytune.hardware.eds.sim_dictionary`).

        ``interfaces``: the python-can interfaces accepted; tests that kill a master in
        another process also allow ``"udp_multicast"`` (a bus shared between processes).
        """
        if config.bus.interface not in interfaces:
            raise HeadError(
                f"{config.source}: bus.interface: simulated drives need"
                f" {' or '.join(map(repr, interfaces))}, got {config.bus.interface!r}"
            )
        start = {a: config.axes[a].home_deg for a in AXES}
        start.update(start_deg or {})
        from fuzzytune.hardware.eds import sim_dictionary

        tau = config.sim.time_constant_s if config.sim else 0.01
        dictionaries = {a: sim_dictionary(config.axes[a].eds, config.axes[a].node_id) for a in AXES}
        return cls(
            {a: config.axes[a].node_id for a in AXES},
            channel=config.bus.channel,
            interface=config.bus.interface,
            time_constant_s=tau,
            start_counts={a: config.axes[a].to_counts(start[a]) for a in AXES},
            options=config.bus.options if config.bus.interface != "virtual" else None,
            dictionaries=dictionaries,
        )

    def __getitem__(self, name: str) -> SimDrive:
        return self.drives[name]

    def start(self) -> SimDrives:
        """Connect to the bus and boot every drive (boot-up message, pre-operational)."""
        if self.network is not None:
            return self
        bus = can.Bus(
            interface=self.interface,
            channel=self.channel,
            receive_own_messages=False,
            **self.options,
        )
        self.network = canopen.Network(bus)
        self.network.NOTIFIER_CYCLE = 0.01  # s; bounds how long stop() takes
        self.network.connect()
        # canopen's listener drops remote frames: the guarding requests need their own
        assert self.network.notifier is not None  # connect() made it
        self.network.notifier.add_listener(_GuardRequests(self.drives.values()))
        for drive in self.drives.values():
            self.network.add_node(drive.node)
            self.network.subscribe(0x80, drive.on_sync)
            drive._rebuild_maps()
            _nmt(drive.node, 0x81)  # reset: INITIALISING, sends the boot-up message
            _nmt(drive.node, 0x80)  # → PRE-OPERATIONAL, heartbeat per 0x1017
        self._watch_stop.clear()
        self._watch = threading.Thread(target=self._watch_consumers, name="sim-drives-hb-consumer")
        self._watch.daemon = True
        self._watch.start()
        return self

    def _watch_consumers(self) -> None:
        """The drives' heartbeat-consumer timers (every 2 ms, monotonic clock)."""
        while not self._watch_stop.wait(CONSUMER_POLL_S):
            now = time.monotonic()
            for drive in self.drives.values():
                try:
                    drive.check_consumer(now)
                except Exception as err:  # a stopped bus while shutting down
                    log.debug("heartbeat consumer of node %d: %s", drive.node_id, err)

    def stop(self) -> None:
        """Stop heartbeats and the bus thread; idempotent."""
        if self.network is None:
            return
        self._watch_stop.set()
        if self._watch is not None:
            self._watch.join(timeout=1.0)
            self._watch = None
        for drive in self.drives.values():
            drive.node.nmt.stop_heartbeat()
        try:
            self.network.disconnect()
        finally:
            self.network = None

    def __enter__(self) -> SimDrives:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
