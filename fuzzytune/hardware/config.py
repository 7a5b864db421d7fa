"""Head configuration file (TOML): bus, the four axes, CANopen timing, guard, cameras.

A head file maps the four axes of the stereo head (``pan``, ``tilt``, ``left``, ``right``)
to CANopen node ids, encoder units and limits, and says how to reach the bus and the cameras.
It is read with :mod:`tomllib`; every problem is reported as one line
``file:line: key.path: expected ..., got ...`` in a :class:`~fuzzytune.errors.HeadError`
(all problems of a file at once, one per line). See ``heads/sim-head.toml`` and
``heads/example-canopen.toml`` for commented examples, and ``docs/robot.md``.

Angles are in the project convention (``docs/architecture.md``): per-camera vergence angle
``theta_deg`` positive inward. ``direction`` (+1/-1) and ``counts_per_deg`` convert them to
the drive's position counts: ``counts = round(direction * counts_per_deg * (angle_deg -
zero_deg))``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fuzzytune._files import parse_toml, read_text
from fuzzytune.errors import HeadError
from fuzzytune.hardware.cia402 import OD
from fuzzytune.hardware.pdo import (
    DEFAULT_RPDO,
    DEFAULT_TPDO,
    OBJECT_NAMES,
    object_label,
    parse_object,
)

__all__ = [
    "AXES",
    "VERGENCE_AXES",
    "AxisConfig",
    "BusConfig",
    "CanopenConfig",
    "GuardConfig",
    "CameraConfig",
    "SimConfig",
    "HeadConfig",
    "load_head_config",
    "loads_head_config",
]

#: The four axes of the head, in this order everywhere (commands, encoders, recordings).
AXES: tuple[str, ...] = ("pan", "tilt", "left", "right")
#: The axes the vergence loop moves (symmetrically).
VERGENCE_AXES: tuple[str, ...] = ("left", "right")

MODES = {"pp": 1, "csp": 8}

#: Fixed-width limits the head file's numbers reach on the bus.
INT32_MAX = 2**31 - 1
UINT32_MAX = 2**32 - 1
#: Heartbeat producer 0x1017 / consumer 0x1016 times are UNSIGNED16 milliseconds.
MAX_HEARTBEAT_S = 65.535
#: SYNC sources (``canopen.sync``): python-can's ``bus.send_periodic`` where the interface
#: sends periodic frames natively, else fuzzytune's cycle thread ("auto"), or one of them.
SYNC_SOURCES: tuple[str, ...] = ("auto", "thread", "periodic")
#: How a drive may supervise fuzzytune (``supervision``).
SUPERVISIONS: tuple[str, ...] = ("auto", "heartbeat", "node_guarding")
#: Abort connection option codes 0x6007 accepted (CiA 402-2); 0 = no reaction is refused.
ABORT_CONNECTION_OPTIONS: dict[int, str] = {1: "fault", 2: "disable voltage", 3: "quick stop"}
#: How far the revision 0x1018:03 is compared (``revision_match``).
REVISION_MATCHES: tuple[str, ...] = ("major", "exact", "none")
#: Life time factor 0x100D is UNSIGNED8.
MAX_LIFE_TIME_FACTOR = 255
#: Longest timeout accepted (threading waits overflow far beyond), s.
MAX_TIMEOUT_S = 3600.0
#: Smallest counts_per_deg: one count per 1000 deg.
MIN_COUNTS_PER_DEG = 1e-3
#: A head file is a page of settings: larger files are refused before parsing.
MAX_HEAD_FILE_BYTES = 1 << 20
#: Deepest table/array nesting accepted in a head file (the format uses 3).
MAX_DEPTH = 8


@dataclass(frozen=True)
class AxisConfig:
    """One axis: where it is on the bus, its units and its limits.

    Attributes
    ----------
    name : str
        ``pan``, ``tilt``, ``left`` or ``right``.
    node_id : int
        CANopen node id, 1..127.
    counts_per_deg : float
        Encoder/target counts per degree of the axis (> 0).
    direction : int
        +1 or -1: sign between the project's angle convention and the drive's counts.
    zero_deg : float
        Angle (project convention) at which the drive reads 0 counts.
    min_deg, max_deg : float
        Position limits, deg. For ``left``/``right`` the guard never goes below 0 whatever
        ``min_deg`` says (the head may not diverge past parallel axes).
    max_rate_deg_s : float
        Rate limit the guard enforces on commands, deg/s.
    home_deg : float
        Angle held by axes the loop does not move (pan, tilt) and the start of the sim.
    eds : Path or None
        The drive's EDS or DCF file (resolved against the head file's folder); None = the
        built-in CiA 402 dictionary (:func:`fuzzytune.hardware.sim_drive.build_cia402_od`).
    rpdo, tpdo : dict or None
        This axis' PDO mapping (``[axes.X.pdo]``, same form as ``[canopen.pdo]``) for a drive
        model that needs another one; None = the head's.
    vendor_id, product_code, revision, serial : int or None
        Expected identity object 0x1018 (sub 1..4); None = take vendor, product and
        revision from the EDS ``[DeviceInfo]`` when it gives a value other than 0 (vendors
        fill placeholders 0), else do not check.
    revision_match : str
        How far the revision is compared: ``"major"`` (default: the high 16 bits, CiA 301's
        major revision; a newer minor revision = a firmware build is fine), ``"exact"`` or
        ``"none"``.
    supervision : str
        How the drive watches fuzzytune: ``"heartbeat"`` (its consumer 0x1016 watches
        fuzzytune's heartbeat), ``"node_guarding"`` (guard time 0x100C x life time factor
        0x100D; fuzzytune sends the guarding requests) or ``"auto"`` (default: heartbeat when
        the dictionary has 0x1016 and 0x1017, else node guarding; see
        :func:`fuzzytune.hardware.eds.supervision_for`).
    abort_connection_option : int
        Written to 0x6007 (abort connection option code, CiA 402): the drive's reaction when
        it loses fuzzytune. 2 = disable voltage (default), 3 = quick stop, 1 = fault; 0 (no
        reaction) is refused.
    guard_time_s : float
        Node guarding: guard time 0x100C (UNSIGNED16 ms); default the heartbeat period.
    life_time_factor : int
        Node guarding: life time factor 0x100D (UNSIGNED8); the drive reacts after
        ``guard_time_s * life_time_factor`` without a guarding request. Default: the factor
        that makes that the heartbeat timeout (at least 2).
    """

    name: str
    node_id: int
    counts_per_deg: float
    direction: int = 1
    zero_deg: float = 0.0
    min_deg: float = -90.0
    max_deg: float = 90.0
    max_rate_deg_s: float = 200.0
    home_deg: float = 0.0
    eds: Path | None = None
    rpdo: dict[int, tuple[tuple[int, int], ...]] | None = None
    tpdo: dict[int, tuple[tuple[int, int], ...]] | None = None
    vendor_id: int | None = None
    product_code: int | None = None
    revision: int | None = None
    serial: int | None = None
    revision_match: str = "major"
    supervision: str = "auto"
    abort_connection_option: int = 2
    guard_time_s: float = 0.05
    life_time_factor: int = 6

    def to_counts(self, angle_deg: float) -> int:
        """Angle (deg, project convention) → drive position counts."""
        return int(round(self.direction * self.counts_per_deg * (angle_deg - self.zero_deg)))

    def to_deg(self, counts: int) -> float:
        """Drive position counts → angle (deg, project convention)."""
        return self.zero_deg + counts / (self.direction * self.counts_per_deg)

    def pdo_mapping(self, canopen: CanopenConfig) -> tuple[dict, dict]:
        """``(rpdo, tpdo)`` of this axis: its own ``[axes.X.pdo]``, else the head's."""
        if self.rpdo is not None and self.tpdo is not None:
            return self.rpdo, self.tpdo
        return canopen.rpdo, canopen.tpdo

    @property
    def floor_deg(self) -> float:
        """Lowest angle the guard allows: ``min_deg``, and never below 0 on vergence axes."""
        return max(self.min_deg, 0.0) if self.name in VERGENCE_AXES else self.min_deg


@dataclass(frozen=True)
class BusConfig:
    """How to open the CAN bus with python-can (``can.Bus(**kwargs)``).

    ``receive_own_messages`` puts the frames fuzzytune sends into the CAN log too;
    ``options`` are passed to ``can.Bus`` as they are (interface-specific settings).
    """

    interface: str = "virtual"
    channel: str = "fuzzytune"
    bitrate: int = 1_000_000
    receive_own_messages: bool = True
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CanopenConfig:
    """CANopen / CiA 402 timing and mode.

    Attributes
    ----------
    mode : str
        ``"pp"`` (profile position, 0x6060 = 1, default) or ``"csp"`` (cyclic synchronous
        position, 0x6060 = 8).
    sync_period_s : float
        SYNC producer period; TPDOs (statusword + position) come on every SYNC.
    sync : str
        Who sends SYNC: ``"auto"`` (default: python-can's ``bus.send_periodic`` where the
        interface sends periodic frames natively, e.g. socketcan's kernel broadcast manager;
        fuzzytune's cycle thread elsewhere), ``"thread"`` or ``"periodic"`` (python-can's
        ``bus.send_periodic`` whatever implements it). See
        :class:`~fuzzytune.hardware.canopen_head.CanopenHead`.
    heartbeat_period_s : float
        Heartbeat producer time written to each drive (0x1017).
    heartbeat_timeout_s : float
        Heartbeat consumer: a drive silent for longer is lost (→ stop).
    sdo_timeout_s : float
        Timeout of one SDO transfer.
    state_timeout_s : float
        Timeout of one CiA 402 power-state transition.
    configure_pdos : bool
        Write the PDO mapping by SDO at bring-up (True), or use the drive's own (False).
    profile_velocity_deg_s, profile_acceleration_deg_s2 : float
        Profile-position move parameters (0x6081, 0x6083/0x6084), written at bring-up.
    master_node_id : int
        Node id of fuzzytune's own heartbeat (COB-ID 0x700 + id, every
        ``heartbeat_period_s``); each drive's heartbeat consumer 0x1016 watches it with
        ``heartbeat_timeout_s``, so a silent master disables the drives by themselves.
    rpdo, tpdo : dict PDO number → tuple of (index, subindex)
        PDO mapping (``[canopen.pdo]`` in the head file); default RPDO1 = controlword +
        target position, TPDO1 = statusword + position actual value.
    supervision, abort_connection_option, revision_match : str, int, str
        Defaults of the axes' keys of the same name (see :class:`AxisConfig`).
    guard_time_s, life_time_factor : float or None, int or None
        Defaults of the axes' node guarding timing; None = derived from the heartbeat
        timing (:class:`AxisConfig`).
    """

    mode: str = "pp"
    sync_period_s: float = 0.01
    sync: str = "auto"
    heartbeat_period_s: float = 0.05
    heartbeat_timeout_s: float = 0.3
    sdo_timeout_s: float = 0.5
    state_timeout_s: float = 0.8
    configure_pdos: bool = True
    profile_velocity_deg_s: float = 200.0
    profile_acceleration_deg_s2: float = 2000.0
    master_node_id: int = 127
    rpdo: dict[int, tuple[tuple[int, int], ...]] = field(default_factory=lambda: dict(DEFAULT_RPDO))
    tpdo: dict[int, tuple[tuple[int, int], ...]] = field(default_factory=lambda: dict(DEFAULT_TPDO))
    supervision: str = "auto"
    abort_connection_option: int = 2
    revision_match: str = "major"
    guard_time_s: float | None = None
    life_time_factor: int | None = None


@dataclass(frozen=True)
class GuardConfig:
    """Safety-guard parameters (see :mod:`fuzzytune.hardware.guard`).

    Attributes
    ----------
    watchdog_s : float
        Deadline for a fresh encoder frame or image; older → stop.
    max_encoder_jump_deg : float
        Largest plausible change of an encoder between two reads; larger → stop.
    limit_margin_deg : float
        How far outside its limits an encoder may read before it is implausible.
    stuck_reads : int
        Consecutive reads with an axis commanded away (by more than ``stuck_tolerance_deg``)
        but its encoder value bit-identical → stuck encoder → stop.
    stuck_tolerance_deg : float
        See ``stuck_reads``.
    max_lost_frames : int
        Lost TPDO frames tolerated per run before stopping (0 = stop on the first).
    max_step_deg : float
        Largest change of a vergence target per command, deg (inf = only the rate limit).
    """

    watchdog_s: float = 0.5
    max_encoder_jump_deg: float = 30.0
    limit_margin_deg: float = 2.0
    stuck_reads: int = 5
    stuck_tolerance_deg: float = 0.2
    max_lost_frames: int = 50
    max_step_deg: float = math.inf


@dataclass(frozen=True)
class CameraConfig:
    """Camera sources.

    Attributes
    ----------
    source : str
        ``"sim"`` (render the simulator's scene at the encoder angles) or ``"opencv"``.
    left, right : int or str
        OpenCV device index or a path/URL (a video file works as a camera).
    grab_retries : int
        Failed grabs retried this many times before the loop stops.
    window_px : int
        Side of the central window the ZNCC is computed on, px.
    baseline_m : float or None
        Distance between the optical centres, m (needed for ``opencv``; the sim knows it).
    f_px : float or None
        Focal length, px (needed for ``opencv``: recordings store it).
    cx_px, cy_px : float or None
        Principal point, px; default the image centre.
    """

    source: str = "sim"
    left: int | str = 0
    right: int | str = 1
    grab_retries: int = 3
    window_px: int = 64
    baseline_m: float | None = None
    f_px: float | None = None
    cx_px: float | None = None
    cy_px: float | None = None


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings used when the head is virtual.

    Attributes
    ----------
    scene : str
        Default scene of :func:`fuzzytune.sim.scenes.make_scene` (``--sim`` overrides).
    drives : bool
        Start simulated CiA 402 drives in-process on the virtual bus.
    time_constant_s : float
        First-order position time constant of a simulated drive, s.
    baseline_m : float or None
        Override of the scene's camera baseline, m.
    """

    scene: str = "default"
    drives: bool = True
    time_constant_s: float = 0.01
    baseline_m: float | None = None


@dataclass(frozen=True)
class LoopConfig:
    """Closed-loop settings.

    Attributes
    ----------
    settle_tolerance_deg : float
        The move is done when every vergence encoder is this close to its target, deg.
    settle_timeout_s : float
        Longest wait for a move; then the loop goes on from where the head is.
    converge_step_deg : float
        ``|step_deg|`` below this counts as "the controller stands still", deg.
    converge_steps : int
        Consecutive still steps that mean converged.
    max_depth_m : float
        Depth fed to the controller is capped here (theta = 0 gives inf), m.
    """

    settle_tolerance_deg: float = 0.05
    settle_timeout_s: float = 1.0
    converge_step_deg: float = 0.01
    converge_steps: int = 3
    max_depth_m: float = 100.0


@dataclass(frozen=True)
class HeadConfig:
    """A whole head file."""

    name: str
    axes: dict[str, AxisConfig]
    bus: BusConfig = field(default_factory=BusConfig)
    canopen: CanopenConfig = field(default_factory=CanopenConfig)
    guard: GuardConfig = field(default_factory=GuardConfig)
    cameras: CameraConfig = field(default_factory=CameraConfig)
    sim: SimConfig | None = None
    loop: LoopConfig = field(default_factory=LoopConfig)
    source: str = "<string>"

    @property
    def mode_code(self) -> int:
        """Modes of operation code for 0x6060 (1 = PP, 8 = CSP)."""
        return MODES[self.canopen.mode]

    @property
    def is_virtual(self) -> bool:
        """True when the bus is python-can's in-process ``virtual`` interface."""
        return self.bus.interface == "virtual"


# --------------------------------------------------------------------------- parsing


class _Checker:
    """Collects one-line problems ``file:line: key: expected ..., got ...``."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.lines = _key_lines(text)
        self.problems: list[str] = []

    def where(self, path: str) -> str:
        parts = path.split(".")
        while parts:
            line = self.lines.get(".".join(parts))
            if line is not None:
                return f"{self.source}:{line}"
            parts.pop()
        return self.source

    def add(self, path: str, message: str) -> None:
        self.problems.append(f"{self.where(path)}: {path}: {message}")

    def table(self, data: dict, key: str, *, required: bool = False) -> dict:
        value = data.get(key, {})
        if key not in data and required:
            self.add(key, "expected a table, got nothing (missing)")
            return {}
        if not isinstance(value, dict):
            self.add(key, f"expected a table, got {type(value).__name__}")
            return {}
        return value

    def get(
        self,
        table: dict,
        prefix: str,
        key: str,
        kind: str,
        default: Any,
        *,
        low: float | None = None,
        high: float | None = None,
        strict_low: bool = False,
        choices: tuple | None = None,
    ) -> Any:
        path = f"{prefix}.{key}" if prefix else key
        if key not in table:
            if default is _REQUIRED:
                self.add(path, f"expected {kind}, got nothing (missing)")
            return None if default is _REQUIRED else default
        value = table[key]
        ok = _is_kind(value, kind)
        if not ok:
            self.add(path, f"expected {kind}, got {value!r}")
            return None if default is _REQUIRED else default
        if kind == "number":
            value = float(value)
            if not math.isfinite(value):
                self.add(path, f"expected a finite number, got {value!r}")
                return None if default is _REQUIRED else default
        if low is not None and (value <= low if strict_low else value < low):
            rel = ">" if strict_low else ">="
            self.add(path, f"expected {kind} {rel} {low:g}, got {value!r}")
        if high is not None and value > high:
            self.add(path, f"expected {kind} <= {high:g}, got {value!r}")
        if choices is not None and value not in choices:
            self.add(path, f"expected one of {', '.join(map(repr, choices))}, got {value!r}")
        return value

    def unknown(self, table: dict, prefix: str, known: set[str]) -> None:
        for key in table:
            if key not in known:
                path = f"{prefix}.{key}" if prefix else key
                near = _near(key, known)
                hint = f" (did you mean {near!r}?)" if near else ""
                self.add(path, f"unknown key{hint}; expected one of {', '.join(sorted(known))}")


_REQUIRED = object()


def _is_kind(value: Any, kind: str) -> bool:
    if kind == "number":
        return isinstance(value, int | float) and not isinstance(value, bool)
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "string":
        return isinstance(value, str)
    if kind == "boolean":
        return isinstance(value, bool)
    if kind == "index or path":
        return (isinstance(value, int) and not isinstance(value, bool)) or isinstance(value, str)
    raise ValueError(kind)


def _near(key: str, known: set[str]) -> str | None:
    import difflib

    hits = difflib.get_close_matches(key, sorted(known), n=1, cutoff=0.7)
    return hits[0] if hits else None


_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-\s\"]+?)\s*\]\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")


def _key_lines(text: str) -> dict[str, int]:
    """Map ``table.key`` paths to 1-based line numbers (plain tables and keys only)."""
    lines: dict[str, int] = {}
    table = ""
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header and not line.lstrip().startswith("[["):
            table = ".".join(p.strip().strip('"') for p in header.group(1).split("."))
            lines.setdefault(table, number)
            continue
        key = _KEY.match(line)
        if key:
            path = f"{table}.{key.group(1)}" if table else key.group(1)
            lines.setdefault(path, number)
    return lines


def loads_head_config(text: str, source: str = "<string>") -> HeadConfig:
    """Parse and validate a head configuration from TOML text.

    Parameters
    ----------
    text : str
        The TOML document.
    source : str
        File name used in messages.

    Returns
    -------
    HeadConfig

    Raises
    ------
    HeadError
        One line per problem: ``file:line: key.path: expected ..., got ...``.
    """
    data = parse_toml(text, source=source, what="head file", max_depth=MAX_DEPTH, error=HeadError)
    c = _Checker(text, source)
    c.unknown(data, "", {"name", "bus", "canopen", "guard", "cameras", "sim", "loop", "axes"})
    name = c.get(data, "", "name", "string", Path(source).stem)

    b = c.table(data, "bus")
    c.unknown(b, "bus", {"interface", "channel", "bitrate", "receive_own_messages", "options"})
    options = c.table(b, "options") if "options" in b else {}
    bus = BusConfig(
        interface=c.get(b, "bus", "interface", "string", "virtual"),
        channel=str(c.get(b, "bus", "channel", "index or path", "fuzzytune")),
        bitrate=c.get(
            b, "bus", "bitrate", "integer", 1_000_000, low=1, strict_low=True, high=1_000_000
        ),
        receive_own_messages=c.get(b, "bus", "receive_own_messages", "boolean", True),
        options=dict(options),
    )

    co = c.table(data, "canopen")
    d = CanopenConfig()
    c.unknown(co, "canopen", (set(CanopenConfig.__dataclass_fields__) - {"rpdo", "tpdo"}) | {"pdo"})
    highs = {
        "sync_period_s": 1.0,
        "heartbeat_period_s": MAX_HEARTBEAT_S,
        "heartbeat_timeout_s": MAX_HEARTBEAT_S,
        "sdo_timeout_s": MAX_TIMEOUT_S,
        "state_timeout_s": MAX_TIMEOUT_S,
        "profile_velocity_deg_s": None,
        "profile_acceleration_deg_s2": None,
    }
    nums = {
        key: c.get(co, "canopen", key, "number", getattr(d, key), low=0.0, strict_low=True, high=hi)
        for key, hi in highs.items()
    }
    for key in ("heartbeat_period_s", "heartbeat_timeout_s"):
        if 0 < nums[key] < 0.001:
            c.add(f"canopen.{key}", f"expected a number >= 0.001 (1 ms), got {nums[key]!r}")
    rpdo, tpdo = _pdo_mapping(c, co)
    canopen = CanopenConfig(
        mode=c.get(co, "canopen", "mode", "string", d.mode, choices=tuple(MODES)),
        sync=c.get(co, "canopen", "sync", "string", d.sync, choices=SYNC_SOURCES),
        **nums,
        configure_pdos=c.get(co, "canopen", "configure_pdos", "boolean", d.configure_pdos),
        master_node_id=c.get(
            co, "canopen", "master_node_id", "integer", d.master_node_id, low=1, high=127
        ),
        rpdo=rpdo,
        tpdo=tpdo,
        **_supervision_keys(c, co, "canopen", d),
    )
    # fuzzytune's heartbeat goes out on the SYNC cycle, so up to one SYNC period late: the
    # drives' consumer time must leave room for both
    gap = canopen.heartbeat_period_s + canopen.sync_period_s
    in_range = canopen.heartbeat_period_s <= MAX_HEARTBEAT_S and canopen.sync_period_s <= 1.0
    if in_range and canopen.heartbeat_timeout_s <= gap:
        c.add(
            "canopen.heartbeat_timeout_s",
            f"expected a number > canopen.heartbeat_period_s + canopen.sync_period_s"
            f" ({gap:g}), got {canopen.heartbeat_timeout_s:g}",
        )

    g = c.table(data, "guard")
    dg = GuardConfig()
    c.unknown(g, "guard", set(GuardConfig.__dataclass_fields__))
    guard = GuardConfig(
        watchdog_s=c.get(
            g,
            "guard",
            "watchdog_s",
            "number",
            dg.watchdog_s,
            low=0,
            strict_low=True,
            high=MAX_TIMEOUT_S,
        ),
        max_encoder_jump_deg=c.get(
            g,
            "guard",
            "max_encoder_jump_deg",
            "number",
            dg.max_encoder_jump_deg,
            low=0,
            strict_low=True,
        ),
        limit_margin_deg=c.get(
            g, "guard", "limit_margin_deg", "number", dg.limit_margin_deg, low=0
        ),
        stuck_reads=c.get(g, "guard", "stuck_reads", "integer", dg.stuck_reads, low=2),
        stuck_tolerance_deg=c.get(
            g,
            "guard",
            "stuck_tolerance_deg",
            "number",
            dg.stuck_tolerance_deg,
            low=0,
            strict_low=True,
        ),
        max_lost_frames=c.get(g, "guard", "max_lost_frames", "integer", dg.max_lost_frames, low=0),
        max_step_deg=c.get(
            g, "guard", "max_step_deg", "number", dg.max_step_deg, low=0, strict_low=True
        ),
    )

    cam = c.table(data, "cameras")
    dc = CameraConfig()
    c.unknown(cam, "cameras", set(CameraConfig.__dataclass_fields__))
    cameras = CameraConfig(
        source=c.get(cam, "cameras", "source", "string", dc.source, choices=("sim", "opencv")),
        left=c.get(cam, "cameras", "left", "index or path", dc.left),
        right=c.get(cam, "cameras", "right", "index or path", dc.right),
        grab_retries=c.get(
            cam, "cameras", "grab_retries", "integer", dc.grab_retries, low=0, high=1000
        ),
        window_px=c.get(cam, "cameras", "window_px", "integer", dc.window_px, low=4, high=4096),
        baseline_m=c.get(cam, "cameras", "baseline_m", "number", None, low=0, strict_low=True),
        f_px=c.get(cam, "cameras", "f_px", "number", None, low=0, strict_low=True),
        cx_px=c.get(cam, "cameras", "cx_px", "number", None),
        cy_px=c.get(cam, "cameras", "cy_px", "number", None),
    )
    if cameras.source == "opencv":
        for key in ("baseline_m", "f_px"):
            if getattr(cameras, key) is None:
                c.add(f"cameras.{key}", "expected a number > 0 for opencv cameras, got nothing")

    sim = None
    if "sim" in data:
        s = c.table(data, "sim")
        ds = SimConfig()
        c.unknown(s, "sim", set(SimConfig.__dataclass_fields__))
        sim = SimConfig(
            scene=c.get(s, "sim", "scene", "string", ds.scene),
            drives=c.get(s, "sim", "drives", "boolean", ds.drives),
            time_constant_s=c.get(
                s, "sim", "time_constant_s", "number", ds.time_constant_s, low=0, high=60.0
            ),
            baseline_m=c.get(s, "sim", "baseline_m", "number", None, low=0, strict_low=True),
        )
    if cameras.source == "sim" and sim is None:
        c.add("cameras.source", "expected 'opencv' when there is no [sim] table, got 'sim'")

    lp = c.table(data, "loop")
    dl = LoopConfig()
    c.unknown(lp, "loop", set(LoopConfig.__dataclass_fields__))
    loop = LoopConfig(
        settle_tolerance_deg=c.get(
            lp,
            "loop",
            "settle_tolerance_deg",
            "number",
            dl.settle_tolerance_deg,
            low=0,
            strict_low=True,
        ),
        settle_timeout_s=c.get(
            lp,
            "loop",
            "settle_timeout_s",
            "number",
            dl.settle_timeout_s,
            low=0,
            strict_low=True,
            high=MAX_TIMEOUT_S,
        ),
        converge_step_deg=c.get(
            lp, "loop", "converge_step_deg", "number", dl.converge_step_deg, low=0
        ),
        converge_steps=c.get(lp, "loop", "converge_steps", "integer", dl.converge_steps, low=1),
        max_depth_m=c.get(
            lp, "loop", "max_depth_m", "number", dl.max_depth_m, low=0, strict_low=True
        ),
    )

    axes_t = c.table(data, "axes", required=True)
    c.unknown(axes_t, "axes", set(AXES))
    axes: dict[str, AxisConfig] = {}
    for axis in AXES:
        prefix = f"axes.{axis}"
        if axis not in axes_t:
            c.add(prefix, "expected a table for this axis, got nothing (all four axes are needed)")
            continue
        t = axes_t[axis]
        if not isinstance(t, dict):
            c.add(prefix, f"expected a table, got {type(t).__name__}")
            continue
        c.unknown(
            t, prefix, (set(AxisConfig.__dataclass_fields__) - {"name", "rpdo", "tpdo"}) | {"pdo"}
        )
        axis_rpdo, axis_tpdo = _pdo_mapping(c, t, prefix) if "pdo" in t else (None, None)
        da = AxisConfig(name=axis, node_id=1, counts_per_deg=1.0)
        node_id = c.get(t, prefix, "node_id", "integer", _REQUIRED, low=1, high=127)
        cpd = c.get(t, prefix, "counts_per_deg", "number", _REQUIRED, low=MIN_COUNTS_PER_DEG)
        direction = c.get(t, prefix, "direction", "integer", 1, choices=(1, -1))
        nums = {
            key: c.get(t, prefix, key, "number", getattr(da, key))
            for key in ("zero_deg", "min_deg", "max_deg", "home_deg")
        }
        rate = c.get(
            t, prefix, "max_rate_deg_s", "number", da.max_rate_deg_s, low=0, strict_low=True
        )
        if nums["min_deg"] >= nums["max_deg"]:
            c.add(
                f"{prefix}.max_deg",
                f"expected a number > min_deg ({nums['min_deg']:g}), got {nums['max_deg']:g}",
            )
        elif not nums["min_deg"] <= nums["home_deg"] <= nums["max_deg"]:
            c.add(
                f"{prefix}.home_deg",
                f"expected a number in [{nums['min_deg']:g}, {nums['max_deg']:g}],"
                f" got {nums['home_deg']:g}",
            )
        if axis in VERGENCE_AXES and nums["max_deg"] <= 0:
            c.add(
                f"{prefix}.max_deg",
                f"expected a number > 0 for a vergence axis, got {nums['max_deg']:g}",
            )
        ident = {
            key: c.get(t, prefix, key, "integer", None, low=0, high=UINT32_MAX)
            for key in ("vendor_id", "product_code", "revision", "serial")
        }
        eds = c.get(t, prefix, "eds", "string", None)
        eds_path = None
        if eds is not None:
            base = Path(source).parent if not source.startswith("<") else Path()
            eds_path = base / eds
            if eds_path.suffix.lower() not in (".eds", ".dcf"):
                c.add(f"{prefix}.eds", f"expected a .eds or .dcf file, got {eds!r}")
            elif not eds_path.is_file():
                c.add(
                    f"{prefix}.eds", f"expected an EDS/DCF file, got {eds!r} ({eds_path} not found)"
                )
        sup = _supervision_keys(c, t, prefix, canopen)
        sup.update(_guarding_timing(c, prefix, t, sup, canopen))
        if node_id is None or cpd is None or cpd < MIN_COUNTS_PER_DEG:
            continue
        a = AxisConfig(
            name=axis,
            node_id=node_id,
            counts_per_deg=cpd,
            direction=direction,
            max_rate_deg_s=rate,
            eds=eds_path,
            rpdo=axis_rpdo,
            tpdo=axis_tpdo,
            **nums,
            **ident,
            **sup,
        )
        _check_counts(c, a, guard)
        axes[axis] = a
    _check_profile(c, axes, canopen)
    seen: dict[int, str] = {}
    for axis, a in axes.items():
        if a.node_id in seen:
            c.add(
                f"axes.{axis}.node_id",
                f"expected a node id not used by axes.{seen[a.node_id]}, got {a.node_id}",
            )
        seen.setdefault(a.node_id, axis)
    if canopen.master_node_id in seen:
        c.add(
            "canopen.master_node_id",
            f"expected a node id no axis uses, got {canopen.master_node_id}"
            f" (axes.{seen[canopen.master_node_id]}.node_id)",
        )
    if c.problems:
        raise HeadError("\n".join(c.problems))
    return HeadConfig(
        name=name,
        axes=axes,
        bus=bus,
        canopen=canopen,
        guard=guard,
        cameras=cameras,
        sim=sim,
        loop=loop,
        source=source,
    )


def _supervision_keys(c: _Checker, t: dict, prefix: str, d: CanopenConfig) -> dict[str, Any]:
    """``supervision``, ``abort_connection_option``, ``revision_match``, ``guard_time_s``
    and ``life_time_factor`` of ``[canopen]`` (defaults ``d``) or of an axis (defaults: the
    ``[canopen]`` values)."""
    out: dict[str, Any] = {
        "supervision": c.get(
            t, prefix, "supervision", "string", d.supervision, choices=SUPERVISIONS
        ),
        "revision_match": c.get(
            t, prefix, "revision_match", "string", d.revision_match, choices=REVISION_MATCHES
        ),
    }
    option = c.get(t, prefix, "abort_connection_option", "integer", d.abort_connection_option)
    if option not in ABORT_CONNECTION_OPTIONS:
        codes = ", ".join(f"{k} ({v})" for k, v in ABORT_CONNECTION_OPTIONS.items())
        why = " (0 = no reaction: the drive would go on when fuzzytune dies)" if option == 0 else ""
        c.add(f"{prefix}.abort_connection_option", f"expected one of {codes}, got {option!r}{why}")
        option = d.abort_connection_option
    out["abort_connection_option"] = option
    out["guard_time_s"] = c.get(
        t, prefix, "guard_time_s", "number", d.guard_time_s, low=0.001, high=MAX_HEARTBEAT_S
    )
    out["life_time_factor"] = c.get(
        t,
        prefix,
        "life_time_factor",
        "integer",
        d.life_time_factor,
        low=1,
        high=MAX_LIFE_TIME_FACTOR,
    )
    return out


def _guarding_timing(
    c: _Checker, prefix: str, t: dict, sup: dict, co: CanopenConfig
) -> dict[str, Any]:
    """An axis' resolved node guarding timing: guard time default the heartbeat period, life
    time factor default ``ceil(heartbeat_timeout_s / guard_time_s)`` (at least 2); the life
    time must leave room for a guarding request one SYNC period late."""
    guard = sup["guard_time_s"] if sup["guard_time_s"] is not None else co.heartbeat_period_s
    guard = min(max(guard, 0.001), MAX_HEARTBEAT_S)
    factor = sup["life_time_factor"]
    if factor is None:
        factor = math.ceil(co.heartbeat_timeout_s / guard - 1e-9)
        factor = min(max(factor, 2), MAX_LIFE_TIME_FACTOR)
    factor = min(max(int(factor), 1), MAX_LIFE_TIME_FACTOR)
    gap = guard + co.sync_period_s
    explicit = sup["guard_time_s"] is not None or sup["life_time_factor"] is not None
    if explicit and co.sync_period_s <= 1.0 and guard * factor <= gap:
        own = "guard_time_s" in t or "life_time_factor" in t
        key = f"{prefix if own else 'canopen'}.life_time_factor"
        if any(f": {key}: " in p for p in c.problems):
            return {"guard_time_s": guard, "life_time_factor": factor}
        c.add(
            key,
            f"expected guard_time_s x life_time_factor ({guard:g} x {factor} = {guard * factor:g}"
            f" s) > guard_time_s + canopen.sync_period_s ({gap:g} s): the guarding requests go"
            " out on the SYNC cycle",
        )
    return {"guard_time_s": guard, "life_time_factor": factor}


def _pdo_mapping(c: _Checker, co: dict, where: str = "canopen") -> tuple[dict, dict]:
    """``[canopen.pdo]`` (or ``[axes.X.pdo]``): ``rpdo1..4`` / ``tpdo1..4`` = lists of object
    names or "0xIIII[:SS]".

    Given, it replaces the default mapping entirely; the objects the loop needs must be in it.
    """
    if "pdo" not in co:
        return dict(DEFAULT_RPDO), dict(DEFAULT_TPDO)
    t = c.table(co, "pdo")
    keys = {f"{kind}{n}" for kind in ("rpdo", "tpdo") for n in range(1, 5)}
    c.unknown(t, f"{where}.pdo", keys)
    out: dict[str, dict[int, tuple[tuple[int, int], ...]]] = {"rpdo": {}, "tpdo": {}}
    for key in sorted(keys & set(t)):
        path = f"{where}.pdo.{key}"
        value = t[key]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            c.add(path, f'expected a list of object names or "0xIIII[:SS]", got {value!r}')
            continue
        if len(value) > 8:
            c.add(path, f"expected at most 8 objects (a PDO is 8 bytes), got {len(value)}")
            continue
        objs = []
        for v in value:
            obj = parse_object(v)
            if obj is None:
                near = _near(v, set(OBJECT_NAMES))
                hint = f" (did you mean {near!r}?)" if near else ""
                c.add(path, f'expected an object name or "0xIIII[:SS]", got {v!r}{hint}')
            elif obj in objs:
                c.add(path, f"expected each object once, got {object_label(*obj)} twice")
            else:
                objs.append(obj)
        if objs:
            out[key[:4]][int(key[4])] = tuple(objs)
    for kind, needed in (
        ("rpdo", ((OD.CONTROLWORD, 0), (OD.TARGET_POSITION, 0))),
        ("tpdo", ((OD.STATUSWORD, 0), (OD.POSITION_ACTUAL, 0))),
    ):
        mapped = [o for objs in out[kind].values() for o in objs]
        for obj in needed:
            n = mapped.count(obj)
            if n != 1:
                got = "nothing" if n == 0 else f"{n} PDOs"
                c.add(
                    f"{where}.pdo",
                    f"expected {object_label(*obj)} in exactly one {kind.upper()}, got {got}",
                )
    return out["rpdo"], out["tpdo"]


def _check_counts(c: _Checker, a: AxisConfig, g: GuardConfig) -> None:
    """Positions reach INTEGER32 counts (0x607A, 0x6064): the limits (with the guard's
    margin) and the home angle must fit."""
    prefix = f"axes.{a.name}"
    margin = g.limit_margin_deg
    for key, deg in (
        ("min_deg", a.min_deg - margin),
        ("max_deg", a.max_deg + margin),
        ("home_deg", a.home_deg),
    ):
        counts = a.direction * a.counts_per_deg * (deg - a.zero_deg)
        if not abs(counts) <= INT32_MAX:
            c.add(
                f"{prefix}.{key}",
                f"expected a position within INTEGER32 counts (|counts| <= {INT32_MAX});"
                f" {deg:g} deg x counts_per_deg {a.counts_per_deg:g} = {counts:.4g} counts",
            )
            return


def _check_profile(c: _Checker, axes: dict[str, AxisConfig], co: CanopenConfig) -> None:
    """PP velocity/acceleration reach UNSIGNED32 counts/s (0x6081, 0x6083/0x6084): one line
    per key, naming the axes where it overflows."""
    for key, unit, value in (
        (
            "profile_velocity_deg_s",
            "counts/s",
            lambda a: min(co.profile_velocity_deg_s, a.max_rate_deg_s),
        ),
        ("profile_acceleration_deg_s2", "counts/s^2", lambda a: co.profile_acceleration_deg_s2),
    ):
        bad = {n: value(a) * a.counts_per_deg for n, a in axes.items()}
        bad = {n: v for n, v in bad.items() if not v <= UINT32_MAX}
        if bad:
            worst = max(bad.values())
            c.add(
                f"canopen.{key}",
                f"expected a value within UNSIGNED32 {unit} (<= {UINT32_MAX}) once multiplied by"
                f" counts_per_deg; got up to {worst:.4g} {unit} on axes {', '.join(bad)}",
            )


def load_head_config(path: str | Path) -> HeadConfig:
    """Read and validate a head configuration file.

    Parameters
    ----------
    path : str or Path
        A ``.toml`` head file.

    Raises
    ------
    HeadError
        The file is missing, not TOML, or invalid (one line per problem).
    """
    path = Path(path)
    text = read_text(path, what="head file", max_bytes=MAX_HEAD_FILE_BYTES, error=HeadError)
    return loads_head_config(text, source=str(path))
