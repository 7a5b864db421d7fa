"""EDS/DCF object dictionaries: read a vendor's file with canopen's own reader, check it.

A drive's EDS (electronic data sheet, CiA 306) or DCF (a configured node's EDS) is read with
:func:`canopen.objectdictionary.import_od`, exactly as canopen users build
``RemoteNode(node_id, "drive.eds")``. A DCF's commissioned ``NodeID`` must be the axis' node
id and its ``Baudrate`` the bus bitrate (checked at bring-up); its ``ParameterValue`` entries
are not downloaded (configure the drive with the vendor's tool; fuzzytune writes only what
it needs: 0x1016, 0x1017, the PDO mapping, 0x6060 and the PP profile).

:func:`check_od` then refuses, in one line naming the file and the entry, a dictionary
that lacks an object the head needs, gives it another data type, or cannot map it into a PDO
as the head file asks. :func:`eds_identity` gives the ``[DeviceInfo]`` identity that
bring-up compares with object 0x1018 on the bus.

:func:`export_eds` writes a dictionary as an EDS (canopen's writer, fixed file dates so the
output is reproducible): the simulated drives export theirs as ``heads/drives/*.eds``.

With :mod:`fuzzytune.hardware.canopen_head` and :mod:`fuzzytune.hardware.sim_drive`, one of
the three modules that import ``canopen``.
"""

from __future__ import annotations

import configparser
import io
import logging
from collections.abc import Iterable, Mapping
from pathlib import Path

import canopen
from canopen.objectdictionary import ODRecord, ODVariable, datatypes

from fuzzytune._files import atomic_write, read_text
from fuzzytune.errors import HeadError, HeadInitError
from fuzzytune.hardware.cia402 import OD
from fuzzytune.hardware.pdo import object_label

__all__ = ["load_od", "check_od", "eds_identity", "export_eds", "MAX_EDS_BYTES", "data_type_bits"]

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

#: Objects the head uses, with the data type CiA 402-2 / CiA 301 give them.
NEEDED: dict[tuple[int, int], int] = {
    (OD.DEVICE_TYPE, 0): datatypes.UNSIGNED32,
    (OD.CONTROLWORD, 0): datatypes.UNSIGNED16,
    (OD.STATUSWORD, 0): datatypes.UNSIGNED16,
    (OD.MODES_OF_OPERATION, 0): datatypes.INTEGER8,
    (OD.MODES_DISPLAY, 0): datatypes.INTEGER8,
    (OD.POSITION_ACTUAL, 0): datatypes.INTEGER32,
    (OD.TARGET_POSITION, 0): datatypes.INTEGER32,
    (OD.HEARTBEAT_PRODUCER, 0): datatypes.UNSIGNED16,
    (OD.HEARTBEAT_CONSUMER, 1): datatypes.UNSIGNED32,
    (OD.IDENTITY, 1): datatypes.UNSIGNED32,
    (OD.IDENTITY, 2): datatypes.UNSIGNED32,
    (OD.IDENTITY, 3): datatypes.UNSIGNED32,
}
#: Only in profile position mode (0x6081, 0x6083, 0x6084).
NEEDED_PP: dict[tuple[int, int], int] = {
    (OD.PROFILE_VELOCITY, 0): datatypes.UNSIGNED32,
    (OD.PROFILE_ACCELERATION, 0): datatypes.UNSIGNED32,
    (OD.PROFILE_DECELERATION, 0): datatypes.UNSIGNED32,
}


def load_od(path: str | Path, node_id: int) -> canopen.ObjectDictionary:
    """Read an EDS or DCF with canopen's reader (``$NODEID`` resolved to ``node_id``).

    Raises
    ------
    HeadError
        One line naming the file: unreadable, not UTF-8/ASCII, too large, or not an EDS.
    """
    path = Path(path)
    if path.suffix.lower() not in (".eds", ".dcf"):
        raise HeadError(f"{path}: EDS file: expected a .eds or .dcf file, got {path.suffix!r}")
    text = read_text(path, what="EDS file", max_bytes=MAX_EDS_BYTES, error=HeadError)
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
    commissioned = _commissioned_node_id(text)
    if commissioned is not None and commissioned != node_id:
        raise HeadError(
            f"{path}: DCF [DeviceComissioning] NodeID={commissioned}, but the head file gives"
            f" node_id = {node_id}; a DCF describes one configured node"
        )
    return od


def _commissioned_node_id(text: str) -> int | None:
    """``NodeID`` of a DCF's ``[DeviceComissioning]`` (canopen ignores it when a node id is
    given), or None."""
    parser = configparser.RawConfigParser(inline_comment_prefixes=(";",), strict=False)
    # configparser documents assigning optionxform; typeshed types it as a method
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    try:
        parser.read_string(text)
        value = parser.get("DeviceComissioning", "NodeID", fallback=None)
        return int(value, 0) if value not in (None, "") else None
    except (configparser.Error, ValueError):
        return None


class _NamedText(io.StringIO):
    """Text with a ``name``: canopen picks the reader by the name's suffix."""

    name = ""


def _entry(od: canopen.ObjectDictionary, index: int, sub: int) -> ODVariable | None:
    if index not in od:
        return None
    obj = od[index]
    if isinstance(obj, ODVariable):
        return obj if sub == 0 else None
    try:
        return obj[sub]
    except KeyError:
        return None


def data_type_bits(od: canopen.ObjectDictionary, index: int, sub: int) -> tuple[int, bool] | None:
    """``(bits, signed)`` of an integer object, or None if it is absent or not an integer."""
    var = _entry(od, index, sub)
    if var is None or var.data_type not in _BITS:
        return None
    return _BITS[var.data_type], var.data_type in datatypes.SIGNED_TYPES


def check_od(
    od: canopen.ObjectDictionary,
    source: str,
    *,
    mode: str,
    rpdo: Mapping[int, Iterable[tuple[int, int]]],
    tpdo: Mapping[int, Iterable[tuple[int, int]]],
) -> None:
    """Refuse a dictionary the head cannot drive, in one line naming ``source`` and the entry.

    Checks every object of :data:`NEEDED` (and :data:`NEEDED_PP` in ``"pp"`` mode) exists with
    its CiA data type, and that every PDO of the mapping has its communication and mapping
    objects and maps only PDO-mappable integer objects, 64 bits at most.
    """
    needed = dict(NEEDED)
    if mode == "pp":
        needed.update(NEEDED_PP)
    for (index, sub), dtype in needed.items():
        var = _entry(od, index, sub)
        name = object_label(index, sub)
        if var is None:
            raise HeadInitError(f"{source}: entry {name}: missing; fuzzytune needs it")
        if var.data_type != dtype:
            got = _TYPE_NAMES.get(var.data_type, "other") if var.data_type is not None else "other"
            raise HeadInitError(
                f"{source}: entry {name}: data type 0x{var.data_type or 0:04X}"
                f" ({got}), expected {_TYPE_NAMES[dtype]}"
            )
    for kind, comm0, map0, mapping in (
        ("RPDO", OD.RPDO_COMM, OD.RPDO_MAP, rpdo),
        ("TPDO", OD.TPDO_COMM, OD.TPDO_MAP, tpdo),
    ):
        for n, objs in mapping.items():
            for index in (comm0 + n - 1, map0 + n - 1):
                if not isinstance(od.get(index), ODRecord | canopen.objectdictionary.ODArray):
                    raise HeadInitError(
                        f"{source}: entry 0x{index:04X}: missing; needed for {kind}{n}"
                        " (canopen.pdo in the head file)"
                    )
            bits = 0
            for index, sub in objs:
                var = _entry(od, index, sub)
                name = object_label(index, sub)
                if var is None:
                    raise HeadInitError(
                        f"{source}: entry {name}: missing; the head file maps it in {kind}{n}"
                    )
                if not var.pdo_mappable:
                    raise HeadInitError(
                        f"{source}: entry {name}: not PDO-mappable (PDOMapping=0); the head file"
                        f" maps it in {kind}{n}"
                    )
                size = data_type_bits(od, index, sub)
                if size is None:
                    raise HeadInitError(
                        f"{source}: entry {name}: data type 0x{var.data_type or 0:04X} is not an"
                        f" integer; fuzzytune maps integers only ({kind}{n})"
                    )
                bits += size[0]
            if bits > 64:
                raise HeadInitError(
                    f"{source}: {kind}{n}: {bits} bits mapped; a PDO carries at most 64"
                )


def eds_identity(od: canopen.ObjectDictionary) -> dict[str, int]:
    """Identity from ``[DeviceInfo]``: ``vendor_id``, ``product_code``, ``revision`` (those
    given)."""
    info = od.device_information
    out = {}
    for key, attr in (
        ("vendor_id", "vendor_number"),
        ("product_code", "product_number"),
        ("revision", "revision_number"),
    ):
        value = getattr(info, attr, None)
        if isinstance(value, int) and not isinstance(value, bool):
            out[key] = value
    return out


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
        lines.append(f"{key}={_FILE_INFO[key]}" if key in _FILE_INFO and "=" in line else line)
    text = "\n".join(lines) + "\n"
    if path is not None:
        atomic_write(path, text, what="EDS file", error=HeadError)
    return text
