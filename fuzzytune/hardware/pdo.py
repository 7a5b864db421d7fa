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
