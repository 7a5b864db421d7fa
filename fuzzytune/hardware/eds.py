"""EDS/DCF object dictionaries: read a vendor's file with canopen's own reader, check it.

A drive's EDS (electronic data sheet, CiA 306) or DCF (a configured node's EDS) is read with
:func:`canopen.objectdictionary.import_od`, exactly as canopen users build
``RemoteNode(node_id, "drive.eds")``. A DCF's commissioned ``NodeID`` must be the axis' node
id and its ``Baudrate`` the bus bitrate; its ``ParameterValue`` entries are not downloaded
(configure the drive with the vendor's tool; fuzzytune writes only what it needs).

:func:`od_problems` lists, one :class:`OdProblem` each (``file: entry 0xIIII:SS name: what
was expected``), every reason a dictionary cannot drive an axis as the head file asks:
objects, data types, access types, PDO-mappable flags, mapping-record capacities, PDO
counts, the CiA 402 objects of the mode, the supervision (heartbeat or node guarding,
:func:`supervision_for`) and the fail-safe object 0x6007. :func:`check_axis_od` raises them
at bring-up; :func:`check_head` runs them for a whole head file without a bus (``fuzzytune
head validate``). :func:`eds_identity` gives the ``[DeviceInfo]`` identity (0 = a
placeholder, not an identity).

:func:`sim_dictionary` gives a simulated drive the dictionary of the axis' EDS (or the
built-in one with 0x6007 = 0), and :func:`sim_write_check` makes it refuse PDO-mapping
writes as a CiA 301 device does. :func:`export_eds` writes a dictionary as an EDS
(canopen's writer, fixed file dates so the output is reproducible): the simulated drives
export theirs as ``heads/drives/*.eds``.

With :mod:`fuzzytune.hardware.canopen_head` and :mod:`fuzzytune.hardware.sim_drive`, one of
the three modules that import ``canopen``.
"""

from __future__ import annotations

import configparser
import copy
import hashlib
import io
import logging
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import canopen
from canopen.objectdictionary import ODArray, ODRecord, ODVariable, datatypes

from fuzzytune._files import atomic_write, read_text
from fuzzytune.errors import HeadError, HeadInitError
from fuzzytune.hardware.cia402 import OD
from fuzzytune.hardware.config import (
    AXES,
    MODES,
    AxisConfig,
    CanopenConfig,
    HeadConfig,
)
from fuzzytune.hardware.pdo import MAX_PDO_BITS, object_label

__all__ = [
    "load_od",
    "od_problems",
    "check_axis_od",
    "check_od",
    "check_head",
    "dictionary_report",
    "supervision_for",
    "writable",
    "capacity",
    "transmission_type",
    "eds_identity",
    "export_eds",
    "sim_dictionary",
    "sim_write_check",
    "OdProblem",
    "Need",
    "MAX_EDS_BYTES",
    "data_type_bits",
]

log = logging.getLogger(__name__)

#: Vendor EDS files run to a few hundred kB; larger is refused before parsing.
MAX_EDS_BYTES = 8 << 20

_TYPE_NAMES = {
    datatypes.INTEGER8: "INTEGER8",
    datatypes.INTEGER16: "INTEGER16",
    datatypes.INTEGER32: "INTEGER32",
    datatypes.UNSIGNED8: "UNSIGNED8",
    datatypes.UNSIGNED16: "UNSIGNED16",
    datatypes.UNSIGNED32: "UNSIGNED32",
}
_BITS = {
    datatypes.BOOLEAN: 8,
    datatypes.INTEGER8: 8,
    datatypes.UNSIGNED8: 8,
    datatypes.INTEGER16: 16,
    datatypes.UNSIGNED16: 16,
    datatypes.INTEGER32: 32,
    datatypes.UNSIGNED32: 32,
    datatypes.REAL32: 32,
    datatypes.INTEGER64: 64,
    datatypes.UNSIGNED64: 64,
    datatypes.REAL64: 64,
}


#: Dictionaries already read, by (file name, SHA-256 of the text, node id), most recent last.
#: Bring-up, the simulated drives and ``head validate``/``head info`` read the same files
#: several times (four axes often share one), and canopen's reader takes tens of ms a file;
#: every caller gets its own deep copy, so changing one never changes another.
_OD_CACHE: OrderedDict[tuple[str, str, int], canopen.ObjectDictionary] = OrderedDict()
_OD_CACHE_SIZE = 32
_OD_CACHE_LOCK = threading.Lock()


def load_od(path: str | Path, node_id: int) -> canopen.ObjectDictionary:
    """Read an EDS or DCF with canopen's reader (``$NODEID`` resolved to ``node_id``).

    The file is read every time; a text already parsed for that node id (same name, same
    bytes) is not parsed again: the caller gets a deep copy of that dictionary.

    Raises
    ------
    HeadError
        One line naming the file: unreadable, not UTF-8/ASCII, too large, or not an EDS.
    """
    path = Path(path)
    if path.suffix.lower() not in (".eds", ".dcf"):
        raise HeadError(f"{path}: EDS file: expected a .eds or .dcf file, got {path.suffix!r}")
    text = read_text(path, what="EDS file", max_bytes=MAX_EDS_BYTES, error=HeadError)
    key = (path.name, hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest(), node_id)
    with _OD_CACHE_LOCK:
        cached = _OD_CACHE.get(key)
        if cached is not None:
            _OD_CACHE.move_to_end(key)
            return copy.deepcopy(cached)
    od = _parse_od(path, text, node_id)
    with _OD_CACHE_LOCK:
        _OD_CACHE[key] = copy.deepcopy(od)
        while len(_OD_CACHE) > _OD_CACHE_SIZE:
            _OD_CACHE.popitem(last=False)
    return od


def _parse_od(path: Path, text: str, node_id: int) -> canopen.ObjectDictionary:
    """:func:`load_od` without the cache."""
    source = _NamedText(text)
    source.name = path.name
    try:
        od = canopen.objectdictionary.import_od(source, node_id)
    except configparser.Error as err:
        first = str(err).splitlines()[0]
        raise HeadError(f"{path}: EDS file: not an EDS/DCF (INI syntax): {first}") from None
    except (ValueError, KeyError, TypeError, AttributeError, IndexError, LookupError) as err:
        raise HeadError(f"{path}: EDS file: cannot read an entry: {err!r}") from None
    except canopen.objectdictionary.ObjectDictionaryError as err:
        raise HeadError(f"{path}: EDS file: inconsistent object dictionary: {err}") from None
    if not len(od):
        raise HeadError(f"{path}: EDS file: no object dictionary entries ([1000] ... sections)")
    parser = _raw_parser(text)
    _mark_compact_arrays(od, parser)
    commissioned = _commissioned_node_id(parser)
    if commissioned is not None and commissioned != node_id:
        raise HeadError(
            f"{path}: DCF [DeviceComissioning] NodeID={commissioned}, but the head file gives"
            f" node_id = {node_id}; a DCF describes one configured node"
        )
    return od


def _raw_parser(text: str) -> configparser.RawConfigParser | None:
    """The EDS as plain INI (for what canopen's reader does not keep), or None."""
    parser = configparser.RawConfigParser(inline_comment_prefixes=(";",), strict=False)
    # configparser documents assigning optionxform; typeshed types it as a method
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    try:
        parser.read_string(text)
    except configparser.Error:
        return None
    return parser


def _commissioned_node_id(parser: configparser.RawConfigParser | None) -> int | None:
    """``NodeID`` of a DCF's ``[DeviceComissioning]`` (canopen ignores it when a node id is
    given), or None."""
    if parser is None:
        return None
    try:
        value = parser.get("DeviceComissioning", "NodeID", fallback=None)
        return int(value, 0) if value not in (None, "") else None
    except (configparser.Error, ValueError):
        return None


#: Attribute set on an ``ODArray`` read from ``CompactSubObj=n``: its n entries (canopen
#: keeps only the first and makes up any other sub-index on demand).
_COMPACT = "fuzzytune_compact_entries"


def _mark_compact_arrays(
    od: canopen.ObjectDictionary, parser: configparser.RawConfigParser | None
) -> None:
    if parser is None:
        return
    for index in od:
        obj = od[index]
        if not isinstance(obj, ODArray):
            continue
        value = parser.get(f"{index:04X}", "CompactSubObj", fallback=None)
        if value is None:
            value = parser.get(f"{index:04x}", "CompactSubObj", fallback=None)
        try:
            count = int(value, 0) if value else 0
        except ValueError:
            count = 0
        if count > 0:
            setattr(obj, _COMPACT, min(count, 254))


class _NamedText(io.StringIO):
    """Text with a ``name``: canopen picks the reader by the name's suffix."""

    name = ""


def _entry(od: canopen.ObjectDictionary, index: int, sub: int) -> ODVariable | None:
    """The variable ``index:sub`` the dictionary defines (an ARRAY's sub-indices only as far
    as the file lists them, or its ``CompactSubObj`` count), or None."""
    if index not in od:
        return None
    obj = od[index]
    if isinstance(obj, ODVariable):
        return obj if sub == 0 else None
    if sub in obj.subindices:
        return obj.subindices[sub]
    if isinstance(obj, ODArray) and 0 < sub <= capacity(obj):
        return obj[sub]
    return None


def capacity(obj: ODRecord | ODArray) -> int:
    """Entries of a RECORD/ARRAY: the sub-indices 1, 2, ... the file defines without a gap
    (an ARRAY given as ``CompactSubObj=n``: n)."""
    compact = getattr(obj, _COMPACT, 0)
    if compact:
        return int(compact)
    n = 0
    while n + 1 in obj.subindices:
        n += 1
    return n


def data_type_bits(od: canopen.ObjectDictionary, index: int, sub: int) -> tuple[int, bool] | None:
    """``(bits, signed)`` of an integer object, or None if it is absent or not an integer."""
    var = _entry(od, index, sub)
    if var is None or var.data_type not in _BITS:
        return None
    return _BITS[var.data_type], var.data_type in datatypes.SIGNED_TYPES


# ----------------------------------------------------------------------------- checks

#: CiA 301 objects the head may use that :class:`~fuzzytune.hardware.cia402.OD` does not name.
COMM_CYCLE_PERIOD = 0x1006
GUARD_TIME = 0x100C
LIFE_TIME_FACTOR = 0x100D
ERROR_BEHAVIOUR = 0x1029
INTERPOLATION_PERIOD = 0x60C2

_U8, _U16, _U32 = datatypes.UNSIGNED8, datatypes.UNSIGNED16, datatypes.UNSIGNED32
_I8, _I16, _I32 = datatypes.INTEGER8, datatypes.INTEGER16, datatypes.INTEGER32


@dataclass(frozen=True)
class Need:
    """An object the head reads (``access = "r"``) or writes (``"w"``), with the data types
    CiA 301 / CiA 402-2 give it (the first is the standard one) and what it is for."""

    index: int
    sub: int
    types: tuple[int, ...]
    access: str
    why: str

    @property
    def label(self) -> str:
        return object_label(self.index, self.sub)


#: Objects every axis needs, in every mode and supervision.
CORE: tuple[Need, ...] = (
    Need(OD.DEVICE_TYPE, 0, (_U32,), "r", "bring-up checks for a CiA 402 device"),
    Need(OD.CONTROLWORD, 0, (_U16,), "w", "the CiA 402 power state machine"),
    Need(OD.STATUSWORD, 0, (_U16,), "r", "the CiA 402 power state machine"),
    Need(OD.MODES_OF_OPERATION, 0, (_I8,), "w", "bring-up sets the mode"),
    Need(OD.MODES_DISPLAY, 0, (_I8,), "r", "bring-up checks the mode"),
    Need(OD.POSITION_ACTUAL, 0, (_I32,), "r", "the encoder"),
    Need(OD.TARGET_POSITION, 0, (_I32,), "w", "the set-point; bring-up sets it to 0x6064"),
    Need(OD.IDENTITY, 1, (_U32,), "r", "the identity check"),
    Need(OD.IDENTITY, 2, (_U32,), "r", "the identity check"),
    Need(OD.IDENTITY, 3, (_U32,), "r", "the identity check"),
    Need(
        OD.ABORT_CONNECTION,
        0,
        (_I16, _U16),
        "w",
        "abort connection option code: the drive's reaction when it loses fuzzytune",
    ),
)
#: Profile position: velocity and acceleration are written; 0x6084 only where the drive has
#: it (CiA 402-2 lets a drive decelerate with 0x6083).
PP: tuple[Need, ...] = (
    Need(OD.PROFILE_VELOCITY, 0, (_U32,), "w", "the profile position move"),
    Need(OD.PROFILE_ACCELERATION, 0, (_U32,), "w", "the profile position move"),
)
PP_OPTIONAL: tuple[Need, ...] = (
    Need(OD.PROFILE_DECELERATION, 0, (_U32,), "w", "the profile position move"),
)
#: Objects used when present; a wrong data type is still refused.
OPTIONAL: tuple[Need, ...] = (
    Need(OD.ERROR_CODE, 0, (_U16,), "r", "fault texts"),
    Need(OD.SUPPORTED_MODES, 0, (_U32,), "r", "the supported-modes check"),
    Need(ERROR_BEHAVIOUR, 1, (_U8,), "w", "the reaction to a communication error"),
    Need(COMM_CYCLE_PERIOD, 0, (_U32,), "w", "CSP: the SYNC period"),
    Need(INTERPOLATION_PERIOD, 1, (_U8,), "w", "CSP: interpolation time period value"),
    Need(INTERPOLATION_PERIOD, 2, (_I8,), "w", "CSP: interpolation time index"),
)
#: Master supervision by heartbeat (the drive's consumer watches fuzzytune; fuzzytune watches
#: the drive's heartbeat) or by node guarding (CiA 301 §7.2.8.3.2.1).
HEARTBEAT: tuple[Need, ...] = (
    Need(OD.HEARTBEAT_CONSUMER, 1, (_U32,), "w", "the drive watches fuzzytune's heartbeat"),
    Need(OD.HEARTBEAT_PRODUCER, 0, (_U16,), "w", "fuzzytune watches the drive's heartbeat"),
)
NODE_GUARDING: tuple[Need, ...] = (
    Need(GUARD_TIME, 0, (_U16,), "w", "node guarding: guard time"),
    Need(LIFE_TIME_FACTOR, 0, (_U8,), "w", "node guarding: life time factor"),
)

_MODE_NAMES = {1: ("profile position", 0), 8: ("cyclic synchronous position", 7)}


@dataclass(frozen=True)
class OdProblem:
    """One reason the head cannot drive a dictionary: ``file: place: what was expected``."""

    source: str
    place: str
    message: str

    def __str__(self) -> str:
        return f"{self.source}: {self.place}: {self.message}"


def _type_name(dtype: int | None) -> str:
    return _TYPE_NAMES.get(dtype or 0, "other")


def _fault(od: canopen.ObjectDictionary, need: Need) -> str | None:
    """What is wrong with ``need`` in ``od`` (``"missing"``, a data type, an access type), or
    None."""
    var = _entry(od, need.index, need.sub)
    if var is None:
        return "missing"
    if var.data_type not in need.types:
        return (
            f"data type 0x{var.data_type or 0:04X} ({_type_name(var.data_type)}),"
            f" expected {_type_name(need.types[0])}"
        )
    return _access_fault(var, need.access)


def _access_fault(var: ODVariable, access: str) -> str | None:
    if access == "w" and not var.writable:
        return f"access type {var.access_type!r}, expected a writable one (rw, wo, rww)"
    if access == "r" and not var.readable:
        return f"access type {var.access_type!r}, expected a readable one (ro, rw, const, rwr)"
    return None


def writable(od: canopen.ObjectDictionary, index: int, sub: int = 0) -> bool:
    """True when the dictionary has ``index:sub`` and its access type lets a master write it."""
    var = _entry(od, index, sub)
    return var is not None and var.writable


def _supervision(od: canopen.ObjectDictionary, requested: str) -> tuple[str | None, str | None]:
    """``(chosen, problem)``: the supervision a dictionary allows for ``requested``."""

    def faults(needs: tuple[Need, ...]) -> list[str]:
        return [f"{n.label} {f}" for n in needs if (f := _fault(od, n)) is not None]

    hb, ng = faults(HEARTBEAT), faults(NODE_GUARDING)
    if requested == "heartbeat":
        if hb:
            return None, f"supervision = 'heartbeat' needs {'; '.join(hb)}"
        return "heartbeat", None
    if requested == "node_guarding":
        if ng:
            return None, f"supervision = 'node_guarding' needs {'; '.join(ng)}"
        return "node_guarding", None
    if not hb:
        return "heartbeat", None
    if not ng:
        return "node_guarding", None
    return None, (
        f"neither heartbeat ({'; '.join(hb)}) nor node guarding ({'; '.join(ng)}): the drive"
        " could not stop by itself when fuzzytune dies"
    )


def supervision_for(od: canopen.ObjectDictionary, axis: AxisConfig, source: str = "") -> str:
    """``"heartbeat"`` or ``"node_guarding"``: how this axis' drive watches fuzzytune.

    ``axis.supervision = "auto"`` picks heartbeat when the dictionary has a writable heartbeat
    consumer 0x1016:01 and producer 0x1017, else node guarding when it has guard time 0x100C
    and life time factor 0x100D.

    Raises
    ------
    HeadInitError
        Neither (or not the one the head file asks for), naming the missing objects.
    """
    chosen, problem = _supervision(od, axis.supervision)
    if chosen is None:
        raise HeadInitError(f"{source or 'dictionary'}: supervision: {problem}")
    return chosen


def _mapping_value(od: canopen.ObjectDictionary, index: int, sub: int) -> int | None:
    """CiA 301 mapping entry ``index << 16 | sub << 8 | bits`` of an integer object."""
    size = data_type_bits(od, index, sub)
    return None if size is None else (index << 16) | (sub << 8) | size[0]


def _pdo_counts(od: canopen.ObjectDictionary) -> dict[str, int | None]:
    info = od.device_information
    out: dict[str, int | None] = {}
    for kind, attr in (("RPDO", "nr_of_RXPDO"), ("TPDO", "nr_of_TXPDO")):
        value = getattr(info, attr, None)
        # canopen stores the [DeviceInfo] count as an int (its stub says bool)
        out[kind] = value if isinstance(value, int) and not isinstance(value, bool) else None
    return out


def transmission_type(kind: str, mode: str) -> int:
    """The transmission type fuzzytune writes: TPDOs every SYNC (1); RPDOs act on reception
    in PP (255) and at the next SYNC in CSP (1)."""
    return 1 if kind == "TPDO" or mode != "pp" else 255


def _pdo_problems(
    od: canopen.ObjectDictionary,
    add: Callable[[str, str], None],
    kind: str,
    n: int,
    objs: tuple[tuple[int, int], ...],
    *,
    mode: str,
    configure: bool,
    count: int | None,
) -> None:
    comm_i, map_i = (
        (OD.RPDO_COMM + n - 1, OD.RPDO_MAP + n - 1)
        if kind == "RPDO"
        else (OD.TPDO_COMM + n - 1, OD.TPDO_MAP + n - 1)
    )
    declared = f"; the EDS declares NrOf{kind[0]}XPDO={count}" if count is not None else ""
    records = {}
    for index in (comm_i, map_i):
        obj = od.get(index)
        if not isinstance(obj, ODRecord | ODArray):
            add(
                f"entry 0x{index:04X}",
                f"missing; needed for {kind}{n} (canopen.pdo in the head file){declared}",
            )
            return
        records[index] = obj
    if count is not None and 0 < count < n:
        add(f"{kind}{n}", f"the head file maps {kind}{n}{declared}")
    wanted = [_mapping_value(od, i, s) for i, s in objs]
    bits = 0
    for (index, sub), value in zip(objs, wanted, strict=True):
        var = _entry(od, index, sub)
        name = f"entry {object_label(index, sub)}"
        if var is None:
            add(name, f"missing; the head file maps it in {kind}{n}")
            continue
        if not var.pdo_mappable:
            add(name, f"not PDO-mappable (PDOMapping=0); the head file maps it in {kind}{n}")
            continue
        if value is None:
            add(
                name,
                f"data type 0x{var.data_type or 0:04X} is not an integer; fuzzytune maps"
                f" integers only ({kind}{n})",
            )
            continue
        access = _access_fault(var, "w" if kind == "RPDO" else "r")
        if access:
            add(name, f"{access}; the head file maps it in {kind}{n}")
        bits += value & 0xFF
    if bits > MAX_PDO_BITS:
        add(f"{kind}{n}", f"{bits} bits mapped; a PDO carries at most {MAX_PDO_BITS}")
    if not configure:
        return
    mrec = records[map_i]
    hint = "set canopen.configure_pdos = false to use the drive's own mapping"
    cob = _entry(od, comm_i, 1)
    if cob is None:
        add(f"entry 0x{comm_i:04X}:01", f"missing; the COB-ID of {kind}{n}")
    elif not cob.writable:
        add(
            f"entry 0x{comm_i:04X}:01",
            f"access type {cob.access_type!r}: fuzzytune switches {kind}{n} off and on while"
            f" mapping it; {hint}",
        )
    tt = _entry(od, comm_i, 2)
    want_tt = transmission_type(kind, mode)
    if tt is None:
        add(f"entry 0x{comm_i:04X}:02", f"missing; the transmission type of {kind}{n}")
    elif not tt.writable and tt.default != want_tt:
        add(
            f"entry 0x{comm_i:04X}:02",
            f"access type {tt.access_type!r} with transmission type {tt.default}; fuzzytune"
            f" needs {want_tt} for {kind}{n} ({'every SYNC' if want_tt == 1 else 'on reception'})",
        )
    cap = capacity(mrec)
    if len(objs) > cap:
        add(
            f"entry 0x{map_i:04X}",
            f"the {kind}{n} mapping parameter holds {cap} object{'s' if cap != 1 else ''}"
            f" (sub-indices 1..{cap}), the head file maps {len(objs)}",
        )
        return
    fixed_ok = all(
        (e := _entry(od, map_i, s)) is not None and e.default == w
        for s, w in enumerate(wanted, start=1)
    )
    sub0 = _entry(od, map_i, 0)
    if sub0 is None:
        add(f"entry 0x{map_i:04X}:00", f"missing; the number of objects {kind}{n} maps")
    elif not sub0.writable and not (fixed_ok and sub0.default == len(objs)):
        add(
            f"entry 0x{map_i:04X}:00",
            f"access type {sub0.access_type!r}: the {kind}{n} mapping is fixed and is not the"
            f" head file's; {hint}",
        )
    for s, (obj, w) in enumerate(zip(objs, wanted, strict=True), start=1):
        entry = _entry(od, map_i, s)
        if entry is None:  # a gap; capacity() counts only the entries without one
            add(f"entry 0x{map_i:04X}:{s:02X}", f"missing; {kind}{n} maps {len(objs)} objects")
        elif entry.data_type != _U32:
            add(
                f"entry 0x{map_i:04X}:{s:02X}",
                f"data type 0x{entry.data_type or 0:04X} ({_type_name(entry.data_type)}),"
                " expected UNSIGNED32",
            )
        elif not entry.writable and w is not None and entry.default != w:
            fixed = f"0x{entry.default:08X}" if isinstance(entry.default, int) else "nothing"
            add(
                f"entry 0x{map_i:04X}:{s:02X}",
                f"access type {entry.access_type!r} fixes {fixed}; the head file maps"
                f" {object_label(*obj)} there ({kind}{n}); {hint}",
            )


def _values_written(
    axis: AxisConfig, co: CanopenConfig, supervision: str | None
) -> list[tuple[int, int, int, str]]:
    """``(index, sub, value, head-file key)`` bring-up writes from the head file alone."""
    out = [(OD.ABORT_CONNECTION, 0, axis.abort_connection_option, "abort_connection_option")]
    if supervision == "heartbeat":
        out.append(
            (OD.HEARTBEAT_PRODUCER, 0, round(co.heartbeat_period_s * 1000), "heartbeat_period_s")
        )
    elif supervision == "node_guarding":
        out.append((GUARD_TIME, 0, round(axis.guard_time_s * 1000), "guard_time_s"))
        out.append((LIFE_TIME_FACTOR, 0, axis.life_time_factor, "life_time_factor"))
    if co.mode == "pp":
        velocity = min(co.profile_velocity_deg_s, axis.max_rate_deg_s)
        acceleration = max(1, round(co.profile_acceleration_deg_s2 * axis.counts_per_deg))
        out.append(
            (
                OD.PROFILE_VELOCITY,
                0,
                max(1, round(velocity * axis.counts_per_deg)),
                "canopen.profile_velocity_deg_s x counts_per_deg",
            )
        )
        key = "canopen.profile_acceleration_deg_s2 x counts_per_deg"
        out.append((OD.PROFILE_ACCELERATION, 0, acceleration, key))
        out.append((OD.PROFILE_DECELERATION, 0, acceleration, key))
    return out


def od_problems(
    od: canopen.ObjectDictionary, source: str, axis: AxisConfig, co: CanopenConfig
) -> tuple[list[OdProblem], str | None]:
    """Every reason ``od`` cannot drive ``axis`` as the head file asks, and the supervision
    it allows (None with a problem when it allows none).

    Checks, each problem one :class:`OdProblem`: the objects of :data:`CORE` (and :data:`PP`
    in profile position) exist with their CiA data type and access type (the objects
    fuzzytune writes must be writable, the ones it reads readable); :data:`OPTIONAL` and
    :data:`PP_OPTIONAL` objects have their data type where present; the supported drive
    modes 0x6502 (its EDS default, where not 0) include the mode; the supervision
    (:func:`supervision_for`); and every PDO the head file maps: communication and mapping
    parameters present (and the ``[DeviceInfo]`` PDO counts), mapped objects present,
    PDO-mappable, integers, writable (RPDO) / readable (TPDO), 64 bits at most, and with
    ``canopen.configure_pdos`` the record's capacity, writable COB-ID, transmission type,
    sub-index 0 and entries (a ``const`` entry only where it already holds the head file's
    object).
    """
    problems: list[OdProblem] = []

    def add(place: str, message: str) -> None:
        if place.startswith("entry ") and any(p.place == place for p in problems):
            return  # one line per object, even when several checks find the same fault
        problems.append(OdProblem(source, place, message))

    needs = CORE + (PP if co.mode == "pp" else ())
    for need in needs:
        fault = _fault(od, need)
        if fault == "missing":
            add(f"entry {need.label}", f"missing; fuzzytune needs it ({need.why})")
        elif fault is not None and fault.startswith("access"):
            verb = "writes" if need.access == "w" else "reads"
            add(f"entry {need.label}", f"{fault}; fuzzytune {verb} it ({need.why})")
        elif fault is not None:
            add(f"entry {need.label}", f"{fault} ({need.why})")
    for need in OPTIONAL + (PP_OPTIONAL if co.mode == "pp" else ()):
        var = _entry(od, need.index, need.sub)
        if var is not None and var.data_type not in need.types:
            add(
                f"entry {need.label}",
                f"data type 0x{var.data_type or 0:04X} ({_type_name(var.data_type)}),"
                f" expected {_type_name(need.types[0])} ({need.why})",
            )
    code = MODES[co.mode]
    modes = _entry(od, OD.SUPPORTED_MODES, 0)
    if modes is not None and isinstance(modes.default, int) and modes.default:
        name, bit = _MODE_NAMES[code]
        if not modes.default >> bit & 1:
            add(
                f"entry {object_label(OD.SUPPORTED_MODES)}",
                f"default 0x{modes.default:08X} lacks {name} (bit {bit});"
                f" canopen.mode = {co.mode!r}",
            )
    chosen, problem = _supervision(od, axis.supervision)
    if problem is not None:
        add("supervision", problem)
    for index, sub, value, key in _values_written(axis, co, chosen):
        var = _entry(od, index, sub)
        low, high = (var.min, var.max) if var is not None else (None, None)
        if (low is not None and value < low) or (high is not None and value > high):
            allowed = f"{'' if low is None else low}..{'' if high is None else high}"
            add(
                f"entry {object_label(index, sub)}",
                f"the EDS allows {allowed} (LowLimit..HighLimit), fuzzytune writes {value} ({key})",
            )
    counts = _pdo_counts(od)
    rpdo, tpdo = axis.pdo_mapping(co)
    for kind, mapping in (("RPDO", rpdo), ("TPDO", tpdo)):
        for n, objs in sorted(mapping.items()):
            _pdo_problems(
                od,
                add,
                kind,
                n,
                tuple(objs),
                mode=co.mode,
                configure=co.configure_pdos,
                count=counts[kind],
            )
    return problems, chosen


def check_axis_od(
    od: canopen.ObjectDictionary, source: str, axis: AxisConfig, co: CanopenConfig
) -> str:
    """Refuse a dictionary the head cannot drive (:func:`od_problems`): one line per problem
    in one :class:`~fuzzytune.errors.HeadInitError`. Returns the supervision to use
    (``"heartbeat"`` or ``"node_guarding"``)."""
    problems, chosen = od_problems(od, source, axis, co)
    if problems or chosen is None:
        raise HeadInitError("\n".join(map(str, problems)))
    return chosen


def check_od(
    od: canopen.ObjectDictionary,
    source: str,
    *,
    mode: str,
    rpdo: Mapping[int, Iterable[tuple[int, int]]],
    tpdo: Mapping[int, Iterable[tuple[int, int]]],
) -> None:
    """:func:`check_axis_od` for a dictionary alone (an axis with the default keys, PDOs
    written by SDO, ``mode`` and the mapping given)."""
    axis = AxisConfig(
        name="axis",
        node_id=od.node_id or 1,
        counts_per_deg=1.0,
        rpdo={n: tuple(o) for n, o in rpdo.items()},
        tpdo={n: tuple(o) for n, o in tpdo.items()},
    )
    check_axis_od(od, source, axis, CanopenConfig(mode=mode))


def eds_identity(od: canopen.ObjectDictionary) -> dict[str, int]:
    """Identity from ``[DeviceInfo]``: ``vendor_id``, ``product_code``, ``revision`` (those
    given and not 0: vendors fill placeholders 0 where the value is not fixed)."""
    info = od.device_information
    out = {}
    for key, attr in (
        ("vendor_id", "vendor_number"),
        ("product_code", "product_number"),
        ("revision", "revision_number"),
    ):
        value = getattr(info, attr, None)
        if isinstance(value, int) and not isinstance(value, bool) and value != 0:
            out[key] = value
    return out


def _object_state(od: canopen.ObjectDictionary, index: int, sub: int = 0) -> dict[str, object]:
    var = _entry(od, index, sub)
    default = var.default if var is not None and isinstance(var.default, int) else None
    return {
        "present": var is not None,
        "writable": bool(var is not None and var.writable),
        "default": default,
    }


def _timing(chosen: str | None, axis: AxisConfig, co: CanopenConfig) -> dict[str, object]:
    """What bring-up writes for the supervision, in the objects' units."""
    if chosen == "heartbeat":
        return {
            "heartbeat_producer_ms": round(co.heartbeat_period_s * 1000),
            "heartbeat_consumer_ms": round(co.heartbeat_timeout_s * 1000),
        }
    if chosen == "node_guarding":
        return {
            "guard_time_ms": round(axis.guard_time_s * 1000),
            "life_time_factor": axis.life_time_factor,
            "life_time_ms": round(axis.guard_time_s * 1000) * axis.life_time_factor,
        }
    return {}


def dictionary_report(
    od: canopen.ObjectDictionary, source: str, axis: AxisConfig, co: CanopenConfig
) -> dict[str, object]:
    """What fuzzytune makes of one axis' dictionary (``head validate`` / ``head info``): the
    supervision, the fail-safe objects, the PDO records, the identity it gives, and every
    problem (:func:`od_problems`) as one line."""
    problems, chosen = od_problems(od, source, axis, co)
    records: dict[str, object] = {}
    rpdo, tpdo = axis.pdo_mapping(co)
    for kind, base, mapping in (("RPDO", OD.RPDO_MAP, rpdo), ("TPDO", OD.TPDO_MAP, tpdo)):
        for n in sorted(mapping):
            obj = od.get(base + n - 1)
            if isinstance(obj, ODRecord | ODArray):
                records[f"{kind}{n}"] = {
                    "mapping": f"0x{base + n - 1:04X}",
                    "object_type": "ARRAY" if isinstance(obj, ODArray) else "RECORD",
                    "capacity": capacity(obj),
                }
    optional = {
        "profile_deceleration_0x6084": _object_state(od, OD.PROFILE_DECELERATION),
        "communication_cycle_period_0x1006": _object_state(od, COMM_CYCLE_PERIOD),
        "interpolation_time_period_0x60C2": _object_state(od, INTERPOLATION_PERIOD, 1),
        "supported_modes_0x6502": _object_state(od, OD.SUPPORTED_MODES),
    }
    return {
        "axis": axis.name,
        "node_id": axis.node_id,
        "dictionary": source,
        "supervision": chosen,
        "supervision_timing": _timing(chosen, axis, co),
        "abort_connection_option": axis.abort_connection_option,
        "abort_connection_option_0x6007": _object_state(od, OD.ABORT_CONNECTION),
        "error_behaviour_0x1029": _object_state(od, ERROR_BEHAVIOUR, 1),
        "heartbeat_consumer_0x1016": _object_state(od, OD.HEARTBEAT_CONSUMER, 1),
        "heartbeat_producer_0x1017": _object_state(od, OD.HEARTBEAT_PRODUCER),
        "guard_time_0x100C": _object_state(od, GUARD_TIME),
        "life_time_factor_0x100D": _object_state(od, LIFE_TIME_FACTOR),
        "optional": optional,
        "pdo_records": records,
        "identity_from_eds": {k: f"0x{v:08X}" for k, v in eds_identity(od).items()},
        "problems": [str(p) for p in problems],
    }


def check_head(config: HeadConfig) -> list[dict[str, object]]:
    """Every axis' dictionary read and checked against the head file, without a bus.

    Returns one :func:`dictionary_report` per axis (``AXES`` order); an EDS/DCF that cannot
    be read, or a DCF commissioned for another bitrate, is a problem of that axis.
    """
    from fuzzytune.hardware.sim_drive import build_cia402_od

    out = []
    shared: dict[Path, canopen.ObjectDictionary] = {}
    for name in AXES:
        axis = config.axes[name]
        if axis.eds is None:
            od, source = build_cia402_od(axis.node_id), BUILT_IN
        else:
            source = str(axis.eds)
            try:
                # an EDS shared by several axes is read once (no check depends on $NODEID);
                # a DCF is read per axis (its NodeID must be the axis')
                od = shared.get(axis.eds) or load_od(axis.eds, axis.node_id)
                if axis.eds.suffix.lower() == ".eds":
                    shared[axis.eds] = od
            except HeadError as err:
                out.append(
                    {
                        "axis": name,
                        "node_id": axis.node_id,
                        "dictionary": source,
                        "supervision": None,
                        "problems": [str(err)],
                    }
                )
                continue
        report = dictionary_report(od, source, axis, config.canopen)
        if od.bitrate and od.bitrate != config.bus.bitrate:
            problems = cast(list, report["problems"])
            problems.append(
                f"{source}: DCF [DeviceComissioning] Baudrate={od.bitrate // 1000} kbit/s,"
                f" but bus.bitrate = {config.bus.bitrate} bit/s"
            )
        out.append(report)
    return out


#: How messages name fuzzytune's own dictionary (an axis without ``eds``).
BUILT_IN = "built-in CiA 402 dictionary"


# ----------------------------------------------------------------------------- simulated drives


class _BoundedArray(ODArray):
    """An ARRAY that has only the sub-indices its EDS gives (canopen's ``ODArray`` makes up
    any sub-index 1..255 from the first entry, so a simulated drive would accept a fourth
    mapping entry in a 3-entry record)."""

    def __getitem__(self, subindex: int | str) -> ODVariable:
        if isinstance(subindex, int) and subindex not in self.subindices:
            if not 0 < subindex <= capacity(self):
                raise KeyError(f"Subindex 0x{subindex:02X} was not found")
        return super().__getitem__(subindex)

    def __contains__(self, subindex: object) -> bool:
        try:
            self[subindex]  # type: ignore[index]
        except (KeyError, TypeError):
            return False
        return True


def sim_dictionary(eds_path: Path | None, node_id: int) -> canopen.ObjectDictionary:
    """The object dictionary of a simulated drive: the axis' EDS/DCF (its defaults and
    layout: ARRAY mapping records, absent heartbeat objects, 0x6007 = 0, records of any
    capacity), or fuzzytune's built-in CiA 402 dictionary with 0x6007 = 0 (no reaction, the
    value vendors ship) when ``eds_path`` is None, so the fail-safe is what bring-up sets.

    ARRAY objects answer only the sub-indices the file defines (:class:`_BoundedArray`).
    """
    from fuzzytune.hardware.sim_drive import build_cia402_od

    if eds_path is None:
        od = build_cia402_od(node_id)
        abort = od.get(OD.ABORT_CONNECTION)
        if isinstance(abort, ODVariable):
            abort.default = 0
    else:
        od = load_od(eds_path, node_id)
    for index in list(od):
        obj = od[index]
        if isinstance(obj, ODArray) and not isinstance(obj, _BoundedArray):
            bounded = _BoundedArray(obj.name, obj.index)
            bounded.storage_location = obj.storage_location
            if getattr(obj, _COMPACT, 0):
                setattr(bounded, _COMPACT, getattr(obj, _COMPACT))
                if 0 in obj.subindices and obj.subindices[0].default is None:
                    obj.subindices[0].default = getattr(obj, _COMPACT)
            for member in obj.subindices.values():
                bounded.add_member(member)
            del od.indices[index]
            od.names.pop(obj.name, None)
            od.add_object(bounded)
    return od


def _abort(code: int) -> canopen.SdoAbortedError:
    return canopen.SdoAbortedError(code)


def sim_write_check(node: canopen.LocalNode, index: int, sub: int, data: bytes) -> None:
    """Refuse an SDO write to a simulated drive the way a CiA 301 device does (call it first
    in the drive's write callback; canopen's SDO server turns the exception into an abort).

    canopen's ``LocalNode`` already refuses writes to read-only/const objects (0x06010002),
    to absent objects (0x06020000) and sub-indices (0x06090011) and of a wrong length
    (0x06070010). This adds the EDS ``HighLimit`` / ``LowLimit`` of the object (0x06090031
    value too high, 0x06090032 value too low) and the PDO mapping rules of CiA 301
    §7.5.2.35-38:

    - a mapping entry (0x1600-0x17FF, 0x1A00-0x1BFF sub 1..) or sub-index 0 > 0 written while
      the PDO is valid (COB-ID bit 31 clear) or while sub-index 0 is not 0: 0x08000022 (data
      cannot be stored because of the present device state);
    - a mapping entry naming an object the dictionary lacks or that is not PDO-mappable:
      0x06040041 (object cannot be mapped to the PDO);
    - sub-index 0 above the record's entries: 0x06090030 (value range exceeded); mapped
      objects longer than 64 bits: 0x06040042 (PDO length exceeded).

    Raises
    ------
    canopen.SdoAbortedError
        With the abort code above.
    """
    od = node.object_dictionary
    var = _entry(od, index, sub)
    if var is not None and var.data_type in _BITS and (var.min is not None or var.max is not None):
        try:
            written = var.decode_raw(data)
        except Exception:  # noqa: BLE001 - a wrong length: LocalNode answers it (0x06070010)
            written = None
        if isinstance(written, int) and var.max is not None and written > var.max:
            raise _abort(0x06090031)  # value too high
        if isinstance(written, int) and var.min is not None and written < var.min:
            raise _abort(0x06090032)  # value too low
    is_rx = 0x1600 <= index <= 0x17FF
    if not (is_rx or 0x1A00 <= index <= 0x1BFF):
        return
    mrec = od.get(index)
    if not isinstance(mrec, ODRecord | ODArray):
        return
    comm = index - 0x200
    value = int.from_bytes(data, "little")

    def current(i: int, s: int) -> int:
        try:
            return int.from_bytes(node.get_data(i, s), "little")
        except canopen.SdoAbortedError:
            return 0

    valid = comm in od and not current(comm, 1) & 0x80000000
    if sub == 0:
        if value == 0:
            return
        if valid or current(index, 0):
            raise _abort(0x08000022)
        if value > capacity(mrec):
            raise _abort(0x06090030)
        bits = sum(current(index, s) & 0xFF for s in range(1, value + 1))
        if bits > MAX_PDO_BITS:
            raise _abort(0x06040042)
        return
    if valid or current(index, 0):
        raise _abort(0x08000022)
    if value == 0:
        return
    mapped = _entry(od, value >> 16, (value >> 8) & 0xFF)
    if mapped is None or not mapped.pdo_mappable:
        raise _abort(0x06040041)
    size = data_type_bits(od, mapped.index, mapped.subindex)
    if size is not None and size[0] != value & 0xFF:
        raise _abort(0x06040041)
    if is_rx and not mapped.writable or not is_rx and not mapped.readable:
        raise _abort(0x06040041)


#: Fixed [FileInfo] dates: an exported EDS is the same file every time.
_FILE_INFO = {
    "CreationDate": "01-01-2026",
    "CreationTime": "12:00AM",
    "ModificationDate": "01-01-2026",
    "ModificationTime": "12:00AM",
    "CreatedBy": "fuzzytune",
    "ModifiedBy": "fuzzytune",
}


def export_eds(od: canopen.ObjectDictionary, path: str | Path | None = None) -> str:
    """Write ``od`` as an EDS (canopen's writer); returns the text (and writes ``path``)."""
    buf = io.StringIO()
    canopen.objectdictionary.export_od(od, buf, doc_type="eds")
    text = buf.getvalue()
    # canopen stamps the present date; replace it so the file is reproducible
    lines = []
    for line in text.splitlines():
        key = line.split("=", 1)[0]
        if key == "DefaultValue" and line.startswith("DefaultValue=0x-"):
            # canopen 2.4.1 writes a negative default as "0x-3", which its own reader (and
            # int(..., 0)) cannot read back: write it "-0x3"
            line = "DefaultValue=-0x" + line[len("DefaultValue=0x-") :]
        lines.append(f"{key}={_FILE_INFO[key]}" if key in _FILE_INFO and "=" in line else line)
    text = "\n".join(lines) + "\n"
    if path is not None:
        atomic_write(path, text, what="EDS file", error=HeadError)
    return text
