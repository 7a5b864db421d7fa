"""PDO mapping: which objects travel in which RPDO/TPDO, and how a PDO's bytes are packed.

Pure data (no CAN I/O), shared by the head file reader (:mod:`fuzzytune.hardware.config`,
``[canopen.pdo]``) and the CANopen backend, which writes the mapping by SDO at bring-up,
reads it back, and then packs/unpacks PDOs with :class:`PdoLayout` built from the mapping
*read back from the drive* (CiA 301 §7.5.2.35-38: a mapping entry is ``index << 16 |
subindex << 8 | bit length``).

Objects are named in the head file by a short name (:data:`OBJECT_NAMES`) or as
``"0xIIII"`` / ``"0xIIII:SS"`` (hexadecimal index, optional sub-index).
"""

from __future__ import annotations

import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from fuzzytune.hardware.cia402 import OD

__all__ = [
    "OBJECT_NAMES",
    "DEFAULT_RPDO",
    "DEFAULT_TPDO",
    "MAX_PDO_BITS",
    "parse_object",
    "object_label",
    "PdoEntry",
    "PdoLayout",
    "COB_ID_INVALID",
    "mapping_entry",
    "mapping_writes",
]

#: Short names of the objects a head file may map (CiA 301 / CiA 402-2 indices).
OBJECT_NAMES: dict[str, tuple[int, int]] = {
    "controlword": (OD.CONTROLWORD, 0),
    "statusword": (OD.STATUSWORD, 0),
    "target_position": (OD.TARGET_POSITION, 0),
    "position_actual": (OD.POSITION_ACTUAL, 0),
    "modes_of_operation": (OD.MODES_OF_OPERATION, 0),
    "modes_display": (OD.MODES_DISPLAY, 0),
    "error_code": (OD.ERROR_CODE, 0),
    "error_register": (OD.ERROR_REGISTER, 0),
    "profile_velocity": (OD.PROFILE_VELOCITY, 0),
}
_BY_INDEX = {v: k for k, v in OBJECT_NAMES.items()}

#: Default mapping (CiA 402 practice): RPDO1 = controlword + target position,
#: TPDO1 = statusword + position actual value.
DEFAULT_RPDO: dict[int, tuple[tuple[int, int], ...]] = {
    1: ((OD.CONTROLWORD, 0), (OD.TARGET_POSITION, 0))
}
DEFAULT_TPDO: dict[int, tuple[tuple[int, int], ...]] = {
    1: ((OD.STATUSWORD, 0), (OD.POSITION_ACTUAL, 0))
}
#: A classic CAN frame carries 8 bytes.
MAX_PDO_BITS = 64

#: COB-ID bit 31: the PDO is not valid (switched off), CiA 301 Table 71.
COB_ID_INVALID = 0x80000000

_HEX = re.compile(r"^0x([0-9A-Fa-f]{1,4})(?::(?:0x)?([0-9A-Fa-f]{1,2}))?$")


def parse_object(text: str) -> tuple[int, int] | None:
    """``"statusword"`` or ``"0x6041"`` / ``"0x6041:00"`` → ``(index, subindex)``; None if
    it is neither a known name nor that hexadecimal form."""
    if text in OBJECT_NAMES:
        return OBJECT_NAMES[text]
    m = _HEX.match(text.strip())
    if not m:
        return None
    index = int(m.group(1), 16)
    sub = int(m.group(2), 16) if m.group(2) else 0
    return (index, sub) if index > 0 else None


def object_label(index: int, sub: int = 0) -> str:
    """``0x6041 statusword`` / ``0x2100:02``: how messages name an object."""
    name = _BY_INDEX.get((index, sub))
    where = f"0x{index:04X}" if sub == 0 else f"0x{index:04X}:{sub:02X}"
    return f"{where} {name}" if name else where


@dataclass(frozen=True)
class PdoEntry:
    """One mapped object: index, sub-index, size in bits and struct code (``<`` order)."""

    index: int
    sub: int
    bits: int
    code: str  # struct code ("B", "h", "i", ...) or "" for raw bytes


_CODES = {(8, False): "B", (16, False): "H", (32, False): "I", (64, False): "Q"}
_CODES.update({(8, True): "b", (16, True): "h", (32, True): "i", (64, True): "q"})


class PdoLayout:
    """Packs and unpacks one PDO of a given mapping.

    Parameters
    ----------
    cob_id : int
        The PDO's 11-bit CAN identifier.
    entries : sequence of (index, sub, bits, signed)
        In mapping order; ``signed`` None for objects that are not integers (kept as raw
        bytes, sent as zeros).
    """

    def __init__(self, cob_id: int, entries: Sequence[tuple[int, int, int, bool | None]]):
        self.cob_id = int(cob_id)
        self.entries = tuple(
            PdoEntry(i, s, b, _CODES.get((b, sig), "") if sig is not None else "")
            for i, s, b, sig in entries
        )
        self.bits = sum(e.bits for e in self.entries)
        self.objects = frozenset((e.index, e.sub) for e in self.entries)

    def __contains__(self, obj: tuple[int, int]) -> bool:
        return obj in self.objects

    def pack(self, values: Mapping[tuple[int, int], int]) -> bytes:
        """The PDO's data: ``values[(index, sub)]`` for each entry (missing ones = 0).

        Raises
        ------
        ValueError
            A value does not fit its object's type (message names the object).
        """
        out = bytearray()
        for e in self.entries:
            value = values.get((e.index, e.sub), 0)
            if e.code:
                try:
                    out += struct.pack("<" + e.code, int(value))
                except struct.error:
                    raise ValueError(
                        f"{object_label(e.index, e.sub)} = {value} does not fit {e.bits} bits"
                        f" ({'signed' if e.code.islower() else 'unsigned'})"
                    ) from None
            else:
                out += bytes(e.bits // 8)
        return bytes(out)

    def unpack(self, data: bytes | bytearray) -> dict[tuple[int, int], int] | None:
        """``{(index, sub): value}`` of the integer entries; None if ``data`` is too short."""
        if len(data) * 8 < self.bits:
            return None
        out: dict[tuple[int, int], int] = {}
        offset = 0
        for e in self.entries:
            size = e.bits // 8
            if e.code:
                out[(e.index, e.sub)] = struct.unpack_from("<" + e.code, data, offset)[0]
            offset += size
        return out


def mapping_entry(index: int, sub: int, bits: int) -> int:
    """CiA 301 mapping entry of one object: ``index << 16 | sub << 8 | bits``."""
    return (index << 16) | (sub << 8) | bits


def mapping_writes(
    comm_index: int,
    map_index: int,
    cob_id: int,
    entries: Sequence[tuple[int, int, int]],
    *,
    trans_type: int | None,
) -> list[tuple[int, int, int]]:
    """The SDO writes ``(index, sub, value)`` that map one PDO, in the order CiA 301
    §7.5.2.35-38 prescribes: switch the PDO off (COB-ID bit 31), set the transmission type
    (None = leave it), set the number of mapped objects to 0, write each entry, set the
    number, switch the PDO on.

    Written entry by entry, whatever the mapping parameter's object type: canopen 2.4.1's
    ``PdoMap.save()`` writes nothing into a mapping parameter declared as ARRAY (ObjectType
    8) (it clears sub-index 0, then iterates an ``SdoArray`` whose length it reads live from
    that sub-index, now 0), so fuzzytune does not use it.

    Parameters
    ----------
    comm_index, map_index : int
        The PDO's communication (0x1400.., 0x1800..) and mapping (0x1600.., 0x1A00..) index.
    cob_id : int
        The COB-ID to set (bit 30, RTR not allowed, as the drive has it; bit 31 clear).
    entries : sequence of (index, sub, bits)
        The objects in mapping order.
    trans_type : int or None
        Transmission type for sub-index 2.
    """
    cob_id &= ~COB_ID_INVALID & 0xFFFFFFFF
    out = [(comm_index, 1, cob_id | COB_ID_INVALID)]
    if trans_type is not None:
        out.append((comm_index, 2, trans_type))
    out.append((map_index, 0, 0))
    out += [(map_index, n, mapping_entry(*e)) for n, e in enumerate(entries, start=1)]
    out.append((map_index, 0, len(entries)))
    out.append((comm_index, 1, cob_id))
    return out
