"""CiA 402 / CiA 301 tables: power states, controlword commands, object indices, error codes.

Pure data and decoding, no CAN I/O, shared by the CANopen backend and the simulated drive.

References: CiA 402-2 (IEC 61800-7-201) §7.3 "Device control": Table 30 (state machine
transitions), statusword 0x6041 bits (Figure 14 / Table 33 "state coding"), controlword 0x6040
bits (Table 31 "command coding"); CiA 301 §7.2.7.1 (EMCY, Table 21 "emergency error codes")
and §7.5.2.2 (error register 0x1001).
"""

from __future__ import annotations

import enum

__all__ = [
    "OD",
    "PowerState",
    "decode_statusword",
    "Command",
    "CW",
    "SW",
    "EMCY_CODES",
    "emcy_text",
    "EMCY_WARNINGS",
    "emcy_severity",
    "ABORT_CONNECTION_OPTIONS",
    "NMT_STATES",
    "interpolation_period",
    "MODES_OF_OPERATION",
]


class OD:
    """Object dictionary indices used (CiA 301 communication, CiA 402 drive profile)."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    COMM_CYCLE_PERIOD = 0x1006
    DEVICE_NAME = 0x1008
    GUARD_TIME = 0x100C
    LIFE_TIME_FACTOR = 0x100D
    HEARTBEAT_CONSUMER = 0x1016
    HEARTBEAT_PRODUCER = 0x1017
    IDENTITY = 0x1018
    ERROR_BEHAVIOUR = 0x1029
    RPDO_COMM = 0x1400
    RPDO_MAP = 0x1600
    TPDO_COMM = 0x1800
    TPDO_MAP = 0x1A00
    ABORT_CONNECTION = 0x6007
    ERROR_CODE = 0x603F
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    MODES_OF_OPERATION = 0x6060
    MODES_DISPLAY = 0x6061
    POSITION_ACTUAL = 0x6064
    TARGET_POSITION = 0x607A
    PROFILE_VELOCITY = 0x6081
    PROFILE_ACCELERATION = 0x6083
    PROFILE_DECELERATION = 0x6084
    INTERPOLATION_PERIOD = 0x60C2
    SUPPORTED_MODES = 0x6502


#: 0x6060 values used here (CiA 402-2 Table 51).
MODES_OF_OPERATION = {1: "profile position", 8: "cyclic synchronous position"}


class PowerState(enum.Enum):
    """CiA 402 power states; value = (statusword mask, statusword value), Table 33."""

    NOT_READY_TO_SWITCH_ON = (0x004F, 0x0000)
    SWITCH_ON_DISABLED = (0x004F, 0x0040)
    READY_TO_SWITCH_ON = (0x006F, 0x0021)
    SWITCHED_ON = (0x006F, 0x0023)
    OPERATION_ENABLED = (0x006F, 0x0027)
    QUICK_STOP_ACTIVE = (0x006F, 0x0007)
    FAULT_REACTION_ACTIVE = (0x004F, 0x000F)
    FAULT = (0x004F, 0x0008)

    @property
    def statusword(self) -> int:
        """The state bits a drive in this state reports."""
        return self.value[1]


def decode_statusword(statusword: int) -> PowerState | None:
    """Statusword 0x6041 → :class:`PowerState`, or None for a bit pattern no state has."""
    for state in PowerState:
        mask, value = state.value
        if statusword & mask == value:
            return state
    return None


class SW:
    """Statusword 0x6041 bits (CiA 402-2 Figure 14)."""

    READY_TO_SWITCH_ON = 1 << 0
    SWITCHED_ON = 1 << 1
    OPERATION_ENABLED = 1 << 2
    FAULT = 1 << 3
    VOLTAGE_ENABLED = 1 << 4
    QUICK_STOP = 1 << 5
    SWITCH_ON_DISABLED = 1 << 6
    WARNING = 1 << 7
    REMOTE = 1 << 9
    TARGET_REACHED = 1 << 10
    INTERNAL_LIMIT = 1 << 11
    SETPOINT_ACK = 1 << 12  # PP: set-point acknowledge; CSP: drive follows the target
    FOLLOWING_ERROR = 1 << 13


class CW:
    """Controlword 0x6040 bits (CiA 402-2 Table 31 and the PP/CSP mode bits)."""

    SWITCH_ON = 1 << 0
    ENABLE_VOLTAGE = 1 << 1
    QUICK_STOP = 1 << 2  # active low: 0 = quick stop
    ENABLE_OPERATION = 1 << 3
    NEW_SETPOINT = 1 << 4  # PP: rising edge takes the new target
    CHANGE_IMMEDIATELY = 1 << 5  # PP: abort the running move for the new one
    ABS_REL = 1 << 6  # PP: 0 = absolute target
    FAULT_RESET = 1 << 7  # rising edge
    HALT = 1 << 8


class Command(enum.Enum):
    """Device-control commands: value = (controlword mask, value), CiA 402-2 Table 31."""

    SHUTDOWN = (0x0087, 0x0006)
    SWITCH_ON = (0x008F, 0x0007)
    DISABLE_VOLTAGE = (0x0082, 0x0000)
    QUICK_STOP = (0x0086, 0x0002)
    DISABLE_OPERATION = (0x008F, 0x0007)
    ENABLE_OPERATION = (0x008F, 0x000F)

    @property
    def controlword(self) -> int:
        """Controlword that issues this command (mode bits 4..6, 8 cleared)."""
        return self.value[1]


def decode_command(controlword: int) -> Command | None:
    """Controlword → the device-control command it encodes (fault reset handled apart).

    ``SWITCH_ON`` and ``DISABLE_OPERATION`` share a bit pattern; ``SWITCH_ON`` is returned.
    """
    for cmd in (
        Command.DISABLE_VOLTAGE,
        Command.QUICK_STOP,
        Command.SHUTDOWN,
        Command.SWITCH_ON,
        Command.ENABLE_OPERATION,
    ):
        mask, value = cmd.value
        if controlword & mask == value:
            return cmd
    return None


#: The path from each state to Operation Enabled: state → command to send (Table 30).
ENABLE_PATH: dict[PowerState, Command] = {
    PowerState.SWITCH_ON_DISABLED: Command.SHUTDOWN,  # transition 2
    PowerState.READY_TO_SWITCH_ON: Command.SWITCH_ON,  # transition 3
    PowerState.SWITCHED_ON: Command.ENABLE_OPERATION,  # transition 4
    PowerState.QUICK_STOP_ACTIVE: Command.DISABLE_VOLTAGE,  # transition 12
}

#: CiA 301 Table 21 (generic classes) and CiA 402-2 Annex (drive-specific codes).
EMCY_CODES: dict[int, str] = {
    0x0000: "error reset or no error",
    0x1000: "generic error",
    0x2000: "current",
    0x2100: "current, device input side",
    0x2200: "current inside the device",
    0x2300: "current, device output side",
    0x2310: "continuous over-current",
    0x2320: "short circuit / earth leakage",
    0x3000: "voltage",
    0x3100: "mains voltage",
    0x3200: "voltage inside the device",
    0x3210: "DC link over-voltage",
    0x3220: "DC link under-voltage",
    0x3300: "output voltage",
    0x4000: "temperature",
    0x4100: "ambient temperature",
    0x4200: "device temperature",
    0x4210: "excess temperature device",
    0x4310: "excess temperature drive",
    0x5000: "device hardware",
    0x5530: "data storage (EEPROM) error",
    0x6000: "device software",
    0x6100: "internal software",
    0x6200: "user software",
    0x6300: "data set",
    0x6320: "parameter error",
    0x7000: "additional modules",
    0x7100: "power",
    0x7121: "motor blocked",
    0x7300: "sensor",
    0x7305: "incremental sensor 1 fault (encoder)",
    0x7310: "speed",
    0x7320: "position",
    0x8000: "monitoring",
    0x8100: "communication",
    0x8110: "CAN overrun (objects lost)",
    0x8120: "CAN in error passive mode",
    0x8130: "life guard error or heartbeat error",
    0x8140: "recovered from bus off",
    0x8150: "CAN-ID collision",
    0x8200: "protocol error",
    0x8210: "PDO not processed due to length error",
    0x8220: "PDO length exceeded",
    0x8400: "velocity speed controller (deviation)",
    0x8611: "following error (position deviation too large)",
    0x8612: "reference limit (position limit switch)",
    0x9000: "external error",
    0xF000: "additional functions",
    0xFF00: "device specific",
}

#: EMCY codes that report a condition, not a failure (CiA 301 Table 21, communication class):
#: the drive goes on working (no FAULT), so a run goes on; each is logged and kept in the
#: head's health. ``0x0000`` (error reset) clears them.
EMCY_WARNINGS: dict[int, str] = {
    0x8110: "CAN overrun (objects lost)",
    0x8120: "CAN in error passive mode",
    0x8140: "recovered from bus off",
}

#: Abort connection option code 0x6007 (CiA 402-2 §8.4.1): the drive's reaction when it
#: loses its master (heartbeat consumer or life guarding event); negative values are
#: manufacturer-specific.
ABORT_CONNECTION_OPTIONS = {
    0: "no action",
    1: "fault signal",
    2: "disable voltage",
    3: "quick stop",
}

#: NMT states as a heartbeat or a node-guarding answer carries them (CiA 301 Table 49).
NMT_STATES = {0: "boot-up", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}


def emcy_severity(code: int) -> str:
    """How an EMCY is to be taken: ``"reset"`` (0x0000, error reset / no error: clears the
    warnings), ``"warning"`` (:data:`EMCY_WARNINGS`: the drive works on) or ``"error"``
    (everything else: the run stops, naming the drive and the code).

    >>> emcy_severity(0x0000), emcy_severity(0x8120), emcy_severity(0x2310)
    ('reset', 'warning', 'error')
    """
    if code == 0:
        return "reset"
    return "warning" if code in EMCY_WARNINGS else "error"


def interpolation_period(period_s: float) -> tuple[int, int]:
    """0x60C2 interpolation time period (CiA 402-2 §9.2: sub 1 mantissa UNSIGNED8, sub 2
    index INTEGER8, period = mantissa x 10^index s) of ``period_s``: the finest exponent
    in -6..0 whose mantissa fits 1..255.

    >>> interpolation_period(0.005), interpolation_period(0.0025), interpolation_period(0.1)
    ((50, -4), (250, -5), (100, -3))

    Raises
    ------
    ValueError
        ``period_s`` is not representable (below 1 µs or above 255 s).
    """
    for exponent in range(-6, 1):
        mantissa = round(period_s / 10.0**exponent)
        if 1 <= mantissa <= 255:
            return mantissa, exponent
    raise ValueError(f"interpolation period {period_s!r} s: expected 1e-6 s to 255 s")


#: CiA 301 error register 0x1001 bits.
ERROR_REGISTER_BITS = {
    0: "generic",
    1: "current",
    2: "voltage",
    3: "temperature",
    4: "communication",
    5: "device profile specific",
    7: "manufacturer specific",
}


def emcy_text(code: int, register: int | None = None) -> str:
    """Readable text of an emergency error code: the exact entry, else its class.

    >>> emcy_text(0x2310)
    '0x2310 continuous over-current'
    >>> emcy_text(0x2330)
    '0x2330 current, device output side'
    """
    text = EMCY_CODES.get(code)
    if text is None:
        for mask in (0xFFF0, 0xFF00, 0xF000):
            text = EMCY_CODES.get(code & mask)
            if text is not None:
                break
    text = f"0x{code:04X} {text or 'unknown error code'}"
    if register:
        bits = [name for bit, name in ERROR_REGISTER_BITS.items() if register & (1 << bit)]
        text += f" (error register 0x{register:02X}: {', '.join(bits) or 'reserved bits'})"
    return text
