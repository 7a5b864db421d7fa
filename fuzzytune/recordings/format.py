"""Recording folders of the stereo head: versioned metadata, step table, lazy PNG frames.

A recording is a folder (full specification in ``docs/recording-format.md``)::

    my-recording/
      recording.json     metadata: format name and version, kind, head geometry, scene,
                         ground truth, units, what the frames contain and where they sit
      steps.csv          one row per step (header first, every row ends with a newline);
                         a finished recording may hold steps.parquet instead (same columns)
      frames/            PNG frames named by the steps table (any relative path inside
                         the folder is allowed)

The metadata is JSON (not TOML) because every logger, C++ included, has a JSON writer and
the standard library reads and writes it; a TOML writer would need a third-party package.

:func:`read_recording` validates everything but the pixels eagerly and loads frames lazily
(:meth:`Recording.frame`, with a small LRU cache). :class:`RecordingWriter` writes the
metadata first, then appends and flushes one row per step after that step's frames, so a
killed process leaves a recording readable up to its last complete step; a torn last line
(no final newline) is dropped with a warning. Every malformed recording raises
:class:`~fuzzytune.errors.DatasetError` with one line naming the file and the row.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import posixpath
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np
import pandas as pd

from fuzzytune import _files
from fuzzytune.errors import DatasetError
from fuzzytune.recordings import _png

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "META_FILE",
    "STEPS_FILE",
    "PARQUET_FILE",
    "STEP_COLUMNS",
    "REQUIRED_COLUMNS",
    "KINDS",
    "FRAME_CONTENTS",
    "CameraIntrinsics",
    "FrameGeometry",
    "Recording",
    "RecordingWriter",
    "read_recording",
    "check_recording",
    "validate_meta",
    "check_calibration",
    "FOV_LIMITS_DEG",
    "FOV_USUAL_DEG",
]

log = logging.getLogger(__name__)

FORMAT_NAME = "fuzzytune-recording"
FORMAT_VERSION = "1.1"
SUPPORTED_MAJOR = 1
KNOWN_MINOR = 1
META_FILE = "recording.json"
STEPS_FILE = "steps.csv"
PARQUET_FILE = "steps.parquet"
KINDS = ("sweep", "run")
FRAME_CONTENTS = ("full", "window", "strip", "region")
CAMERAS = ("left", "right")
UNITS = {"angle": "deg", "length": "m", "time": "s", "image": "px"}

#: Columns every steps table has, in this order (values of some may be empty).
STEP_COLUMNS: tuple[str, ...] = (
    "step",
    "time_s",
    "theta_left_deg",
    "theta_right_deg",
    "command_step_deg",
    "applied_step_deg",
    "clipped",
    "zncc",
    "zncc_raw",
    "depth_m",
    "frame_left",
    "frame_right",
)
REQUIRED_COLUMNS = STEP_COLUMNS
_FLOAT_OPTIONAL = ("command_step_deg", "applied_step_deg", "zncc", "zncc_raw", "depth_m")
_FRAME_COLUMNS = {"left": "frame_left", "right": "frame_right"}
#: Limits checked before parsing (``fuzzytune._files``): metadata size and nesting depth,
#: steps table size and longest line (a steps row is a few hundred bytes).
MAX_META_BYTES = 16 * 1024 * 1024
MAX_META_DEPTH = 32
MAX_STEPS_BYTES = 1024 * 1024 * 1024
MAX_LINE_BYTES = 64 * 1024
#: Largest integer accepted in the metadata (pixel sizes, offsets, downsampling factors).
MAX_METADATA_INT = 2**31 - 1
#: Encoder angles may leave the head's declared ``[theta_min_deg, theta_max_deg]`` by this
#: much (encoder noise and quantisation at the limits) before a recording is refused.
THETA_RANGE_SLACK_DEG = 0.5
_TRUE = {"1", "true", "True", "TRUE"}
_FALSE = {"0", "false", "False", "FALSE"}


# --------------------------------------------------------------------------- metadata


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of one camera of the head, full sensor resolution.

    Attributes
    ----------
    f_px : float
        Focal length in pixels (horizontal).
    cx_px, cy_px : float
        Principal point, pixels from the top-left pixel's centre.
    width_px, height_px : int
        Image size of the camera (the frame geometry refers to these pixels).
    fy_px : float
        Vertical focal length in pixels (format 1.1; defaults to ``f_px``).
    """

    f_px: float
    cx_px: float
    cy_px: float
    width_px: int
    height_px: int
    fy_px: float | None = None

    def __post_init__(self) -> None:
        if self.fy_px is None:
            object.__setattr__(self, "fy_px", float(self.f_px))


@dataclass(frozen=True)
class FrameGeometry:
    """Where a camera's stored frames sit in its full image.

    The stored PNG is the rectangle ``[x0_px, x0_px + width_px) x [y0_px, y0_px + height_px)``
    of the full image, reduced by the integer factor ``downsample`` (block subsampling by the
    logger), so its size is ``(height_px // downsample, width_px // downsample)``.

    Attributes
    ----------
    content : str
        ``"full"``, ``"window"`` (the central window around the principal point),
        ``"strip"`` (a horizontal search strip) or ``"region"`` (any other rectangle).
    x0_px, y0_px : int
        Top-left corner of the rectangle in full-image pixels.
    width_px, height_px : int
        Size of the rectangle in full-image pixels (multiples of ``downsample``).
    downsample : int
        Reduction factor (1 = stored at full resolution).
    """

    content: str
    x0_px: int
    y0_px: int
    width_px: int
    height_px: int
    downsample: int = 1

    @property
    def stored_shape_hw(self) -> tuple[int, int]:
        """``(height, width)`` of the stored PNG in pixels."""
        return (self.height_px // self.downsample, self.width_px // self.downsample)

    def contains(self, x0_px: int, y0_px: int, width_px: int, height_px: int) -> bool:
        """Whether a full-image rectangle lies inside the stored rectangle."""
        return (
            x0_px >= self.x0_px
            and y0_px >= self.y0_px
            and x0_px + width_px <= self.x0_px + self.width_px
            and y0_px + height_px <= self.y0_px + self.height_px
        )


def _type_name(value: Any) -> str:
    return "null" if value is None else type(value).__name__


def _number(meta: Mapping, key: str, where: str, *, positive: bool = False) -> float:
    value = meta.get(key) if isinstance(meta, Mapping) else None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DatasetError(f"{where}.{key}: expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise DatasetError(f"{where}.{key}: expected a positive number, got {value!r}")
    return float(value)


def _integer(
    meta: Mapping, key: str, where: str, *, minimum: int = 0, maximum: int = MAX_METADATA_INT
) -> int:
    value = meta.get(key)
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise DatasetError(f"{where}.{key}: expected an integer, got {_short(value)}")
    if not minimum <= value <= maximum:
        raise DatasetError(
            f"{where}.{key}: expected an integer >= {minimum} and <= {maximum}, got {_short(value)}"
        )
    return value


def _short(value: Any) -> str:
    """``repr`` of a value, shortened for huge integers and long strings."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**30:
        digits = len(str(abs(value))) if abs(value) < 10**4000 else "thousands of"
        return f"an integer of {digits} digits"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


@overload
def _section(meta: Mapping, key: str, where: str) -> Mapping: ...
@overload
def _section(meta: Mapping, key: str, where: str, *, required: Literal[True]) -> Mapping: ...
@overload
def _section(meta: Mapping, key: str, where: str, *, required: bool) -> Mapping | None: ...
def _section(meta: Mapping, key: str, where: str, *, required: bool = True) -> Mapping | None:
    value = meta.get(key)
    if value is None and not required:
        return None
    if not isinstance(value, Mapping):
        what = "missing" if value is None else f"a {_type_name(value)}"
        raise DatasetError(f"{where}{key}: expected a table (JSON object), got {what}")
    return value


def _check_version(meta: Mapping, where: str) -> tuple[int, int]:
    if meta.get("format") != FORMAT_NAME:
        raise DatasetError(
            f"{where}format: expected {FORMAT_NAME!r}, got {meta.get('format')!r} "
            "(is this a fuzzytune recording?)"
        )
    version = meta.get("version")
    if version is None:
        raise DatasetError(f'{where}version: missing; expected "MAJOR.MINOR", e.g. "1.0"')
    parts = str(version).split(".") if isinstance(version, str) else []
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise DatasetError(f'{where}version: expected "MAJOR.MINOR" (e.g. "1.0"), got {version!r}')
    major, minor = int(parts[0]), int(parts[1])
    if major != SUPPORTED_MAJOR:
        raise DatasetError(
            f"{where}version: unknown version {version!r}; this reader supports "
            f"{SUPPORTED_MAJOR}.x (written by fuzzytune {FORMAT_VERSION})"
        )
    if minor > KNOWN_MINOR:
        log.warning(
            "%sversion %s is newer than %s: unknown keys and columns are kept but not interpreted",
            where,
            version,
            FORMAT_VERSION,
        )
    return major, minor


#: Field of view (degrees, each axis) a pinhole camera's ``f_px`` must imply with its image
#: size: ``fov = 2 atan(size_px / (2 f_px))``. Outside ``FOV_LIMITS_DEG`` the calibration is
#: refused (for a 160 px wide image: f_px below 0.7 or above 18,300); outside
#: ``FOV_USUAL_DEG`` (a strong telephoto or an extreme wide angle, which a real head may
#: have) it is a warning.
FOV_LIMITS_DEG = (0.5, 179.0)
FOV_USUAL_DEG = (2.0, 150.0)


def _fov_deg(size_px: float, f_px: float) -> float:
    return math.degrees(2.0 * math.atan(size_px / (2.0 * f_px)))


def check_calibration(camera: Mapping[str, Any], where: str) -> list[str]:
    """Check that a camera calibration is physically plausible; return the warnings.

    ``camera`` holds ``f_px`` (and optionally ``fy_px``), ``cx_px``, ``cy_px``,
    ``width_px``, ``height_px`` (already type-checked). Refused with one line naming
    ``where`` and the key: a focal length whose field of view is outside
    :data:`FOV_LIMITS_DEG`, a principal point outside the image
    (``0 <= cx_px <= width_px``, ``0 <= cy_px <= height_px``; the intrinsics describe the
    full sensor image, a crop is the frame geometry's business). Warned: a field of view
    outside :data:`FOV_USUAL_DEG`.

    Raises
    ------
    DatasetError
        An implausible calibration.
    """
    width, height = float(camera["width_px"]), float(camera["height_px"])
    lo, hi = FOV_LIMITS_DEG
    usual_lo, usual_hi = FOV_USUAL_DEG
    warnings: list[str] = []
    axes = [("f_px", width, "horizontal", "width_px")]
    axes.append(("fy_px" if "fy_px" in camera else "f_px", height, "vertical", "height_px"))
    for key, size, axis, size_key in axes:
        f = float(camera[key])
        fov = _fov_deg(size, f)
        f_min = size / (2.0 * math.tan(math.radians(hi) / 2.0))
        f_max = size / (2.0 * math.tan(math.radians(lo) / 2.0))
        if not lo <= fov <= hi:
            raise DatasetError(
                f"{where}.{key}: {f:g} px gives a {axis} field of view of {fov:.3g} deg with "
                f"{size_key} {size:g}; expected {lo:g} to {hi:g} deg (f_px from {f_min:.3g} to "
                f"{f_max:.3g} px): is it in pixels, of this image size?"
            )
        if not usual_lo <= fov <= usual_hi:
            warnings.append(
                f"{where}.{key}: {f:g} px gives a {axis} field of view of {fov:.3g} deg "
                f"({size_key} {size:g}), outside the usual {usual_lo:g} to {usual_hi:g} deg; "
                "check the calibration"
            )
    for key, size, size_key in (("cx_px", width, "width_px"), ("cy_px", height, "height_px")):
        value = float(camera[key])
        if not 0.0 <= value <= size:
            raise DatasetError(
                f"{where}.{key}: the principal point {value:g} px is outside the image "
                f"({size_key} {size:g}); expected 0 to {size:g} px"
            )
    return warnings


def validate_meta(meta: Mapping, *, source: str = META_FILE) -> dict[str, Any]:
    """Check a metadata table and return it as a plain dict.

    Parameters
    ----------
    meta : mapping
        The parsed ``recording.json`` (see ``docs/recording-format.md``).
    source : str
        File name used in messages.

    Returns
    -------
    dict
        ``meta`` unchanged (a shallow copy).

    Raises
    ------
    DatasetError
        On the first problem, naming ``source`` and the key path.
    """
    where = f"{source}: "
    if not isinstance(meta, Mapping):
        raise DatasetError(f"{where}expected a JSON object at top level, got {_type_name(meta)}")
    _check_version(meta, where)
    kind = meta.get("kind")
    if kind not in KINDS:
        raise DatasetError(f"{where}kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    units = meta.get("units")
    if units is not None:
        if not isinstance(units, Mapping):
            raise DatasetError(f"{where}units: expected a table, got {_type_name(units)}")
        for key, unit in units.items():
            if key in UNITS and unit != UNITS[key]:
                raise DatasetError(
                    f"{where}units.{key}: this format stores {key} in {UNITS[key]!r}, got {unit!r}"
                )
    head = _section(meta, "head", where)
    _number(head, "baseline_m", f"{where}head", positive=True)
    for key in ("theta_min_deg", "theta_max_deg"):
        if key in head:
            _number(head, key, f"{where}head")
    if "theta_min_deg" in head and "theta_max_deg" in head:
        if head["theta_min_deg"] >= head["theta_max_deg"]:
            raise DatasetError(
                f"{where}head.theta_min_deg: expected < theta_max_deg "
                f"({head['theta_max_deg']!r}), got {head['theta_min_deg']!r}"
            )
    cams = _section(head, "cameras", f"{where}head.")
    for cam in CAMERAS:
        c = _section(cams, cam, f"{where}head.cameras.")
        path = f"{where}head.cameras.{cam}"
        _number(c, "f_px", path, positive=True)
        if "fy_px" in c:
            _number(c, "fy_px", path, positive=True)
        _number(c, "cx_px", path)
        _number(c, "cy_px", path)
        _integer(c, "width_px", path, minimum=1)
        _integer(c, "height_px", path, minimum=1)
        for warning in check_calibration(c, path):
            log.warning("%s", warning)
    scene = _section(meta, "scene", where)
    if not isinstance(scene.get("name"), str) or not scene.get("name"):
        raise DatasetError(
            f"{where}scene.name: expected a non-empty string, got {scene.get('name')!r}"
        )
    gt = _section(meta, "ground_truth", where, required=False)
    if gt is not None:
        for key in ("theta_deg", "depth_m"):
            values = gt.get(key, [])
            if not isinstance(values, list):
                raise DatasetError(
                    f"{where}ground_truth.{key}: expected a list of numbers, got {values!r}"
                )
            for i, v in enumerate(values):
                ok = isinstance(v, int | float) and not isinstance(v, bool)
                if key == "depth_m" and v == "inf":
                    continue
                if key == "theta_deg" and (not ok or not math.isfinite(v)):
                    raise DatasetError(
                        f"{where}ground_truth.theta_deg[{i}]: expected a finite number, got {v!r}"
                    )
                if key == "theta_deg" and not _within_head(head, v):
                    raise DatasetError(
                        f"{where}ground_truth.theta_deg[{i}]: {v!r} deg is outside the head's "
                        f"declared range [{head.get('theta_min_deg', '-inf')}, "
                        f"{head.get('theta_max_deg', 'inf')}] deg"
                    )
                if key == "depth_m" and (not ok or math.isnan(v) or v <= 0):
                    raise DatasetError(
                        f"{where}ground_truth.depth_m[{i}]: expected a positive number or "
                        f'"inf", got {v!r}'
                    )
    frames = _section(meta, "frames", where, required=False)
    if frames is not None:
        fmt = frames.get("pixel_format", "gray8")
        if fmt not in _png.PIXEL_FORMATS:
            raise DatasetError(
                f"{where}frames.pixel_format: expected one of {', '.join(_png.PIXEL_FORMATS)}, "
                f"got {fmt!r}"
            )
        for cam in CAMERAS:
            _geometry_from(meta, cam, source)
    return dict(meta)


def _head_range(head: Mapping) -> tuple[float, float]:
    lo = head.get("theta_min_deg", -math.inf) if isinstance(head, Mapping) else -math.inf
    hi = head.get("theta_max_deg", math.inf) if isinstance(head, Mapping) else math.inf
    return float(lo) - THETA_RANGE_SLACK_DEG, float(hi) + THETA_RANGE_SLACK_DEG


def _within_head(head: Mapping, theta_deg: float) -> bool:
    lo, hi = _head_range(head)
    return lo <= theta_deg <= hi


def _camera_from(meta: Mapping, cam: str) -> CameraIntrinsics:
    c = meta["head"]["cameras"][cam]
    return CameraIntrinsics(
        f_px=float(c["f_px"]),
        cx_px=float(c["cx_px"]),
        cy_px=float(c["cy_px"]),
        width_px=int(c["width_px"]),
        height_px=int(c["height_px"]),
        fy_px=float(c["fy_px"]) if "fy_px" in c else None,
    )


def _geometry_from(meta: Mapping, cam: str, source: str) -> FrameGeometry:
    where = f"{source}: frames.{cam}"
    g = meta["frames"].get(cam)
    if not isinstance(g, Mapping):
        raise DatasetError(f"{where}: expected a table describing the {cam} frames, got {g!r}")
    content = g.get("content")
    if content not in FRAME_CONTENTS:
        raise DatasetError(
            f"{where}.content: expected one of {', '.join(FRAME_CONTENTS)}, got {content!r}"
        )
    camera = _camera_from(meta, cam)
    down = _integer(g, "downsample", where, minimum=1) if "downsample" in g else 1
    if content == "full" and not {"x0_px", "y0_px", "width_px", "height_px"} & set(g):
        x0, y0, w, h = 0, 0, camera.width_px, camera.height_px
    else:
        x0 = _integer(g, "x0_px", where)
        y0 = _integer(g, "y0_px", where)
        w = _integer(g, "width_px", where, minimum=1)
        h = _integer(g, "height_px", where, minimum=1)
    if x0 + w > camera.width_px or y0 + h > camera.height_px:
        raise DatasetError(
            f"{where}: rectangle x0={x0} y0={y0} {w}x{h} px leaves the {cam} image "
            f"({camera.width_px}x{camera.height_px} px)"
        )
    if content == "full" and (x0, y0, w, h) != (0, 0, camera.width_px, camera.height_px):
        raise DatasetError(
            f"{where}: content 'full' must cover the whole {camera.width_px}x{camera.height_px} "
            f"image, got x0={x0} y0={y0} {w}x{h}"
        )
    if w % down or h % down:
        raise DatasetError(
            f"{where}: width_px {w} and height_px {h} must be multiples of downsample {down}"
        )
    return FrameGeometry(content, x0, y0, w, h, down)


def _load_meta(folder: Path) -> dict[str, Any]:
    path = folder / META_FILE
    if not folder.exists():
        raise DatasetError(f"{folder}: recording folder does not exist")
    if not folder.is_dir():
        raise DatasetError(f"{folder}: expected a recording folder, got a file")
    if not path.exists() and not path.is_symlink():
        raise DatasetError(f"{path}: missing metadata file {META_FILE}")
    # Size, file type, UTF-8 and nesting depth are checked before the JSON parser runs.
    meta = _files.load_json(
        path,
        what="metadata",
        max_bytes=MAX_META_BYTES,
        max_depth=MAX_META_DEPTH,
        int_bits=64,
        error=DatasetError,
    )
    return validate_meta(meta, source=str(path))


# --------------------------------------------------------------------------- steps table


def _check_frame_path(
    value: str, folder: Path, where: str, cache: dict[str, str] | None = None
) -> str:
    """Refuse frame paths that leave the recording folder; return the normalised path.

    ``cache`` (one dict per table) memoises the real path of the folder and of each frame
    directory, so a table of thousands of frames costs a few ``realpath`` calls, not one each.
    """
    if any(ord(c) < 32 or c == "\x7f" for c in value):
        raise DatasetError(
            f"{where}: frame path {_short(value)} holds a control character (NUL?); expected "
            "a relative path like frames/000000_left.png"
        )
    if "\\" in value:
        raise DatasetError(f"{where}: frame path {value!r} uses '\\'; use '/' separators")
    if value.startswith("/") or (len(value) > 1 and value[1] == ":"):
        raise DatasetError(
            f"{where}: frame path {value!r} is absolute; paths must be relative to the folder"
        )
    if ".." in value.split("/"):
        raise DatasetError(f"{where}: frame path {value!r} leaves the recording folder ('..')")
    norm = posixpath.normpath(value)
    cache = {} if cache is None else cache
    root = cache.get("")
    if root is None:
        root = cache[""] = os.path.realpath(folder)
    parent, name = posixpath.split(norm)
    real_parent = cache.get("/" + parent)
    if real_parent is None:
        real_parent = cache["/" + parent] = os.path.realpath(os.path.join(folder, parent))
    full = os.path.join(real_parent, name)
    if os.path.islink(full):
        full = os.path.realpath(full)
    if not (full == root or full.startswith(root.rstrip(os.sep) + os.sep)):
        raise DatasetError(
            f"{where}: frame path {value!r} resolves outside the recording folder (symlink?)"
        )
    return norm


def _parse_float(text: str, col: str, where: str) -> float:
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise DatasetError(f"{where}: column {col}: expected a number, got {text!r}") from None


def _read_steps(folder: Path, meta: Mapping) -> tuple[pd.DataFrame, list[str]]:
    path = folder / STEPS_FILE
    if not path.exists() and (folder / PARQUET_FILE).exists():
        return _read_parquet_steps(folder, meta)
    if not path.exists() and not path.is_symlink():
        raise DatasetError(f"{path}: missing steps table {STEPS_FILE} (or {PARQUET_FILE})")
    # Bounded read (at most MAX_STEPS_BYTES + 1 bytes), regular files only, strict UTF-8
    # without NUL bytes: a 2 GB file or a FIFO is refused before any parsing.
    raw = _files.read_bytes(path, what="steps table", max_bytes=MAX_STEPS_BYTES, error=DatasetError)
    _check_line_lengths(raw, path)
    text = _files.decode_text(raw, source=str(path), what="steps table", error=DatasetError)
    del raw
    if text.startswith("\ufeff"):
        text = text[1:]
    physical = text.split("\n")
    torn = physical.pop()  # "" when the file ends with a newline
    if not physical:
        raise DatasetError(f"{path}:1: missing header line (expected {', '.join(STEP_COLUMNS)})")
    if torn:
        log.warning(
            "%s:%d: last line is incomplete (no final newline; the writer was interrupted?): "
            "ignored, the recording is read up to line %d",
            path,
            len(physical) + 1,
            len(physical),
        )
    header = next(csv.reader([physical[0].rstrip("\r")]))
    header = [h.strip() for h in header]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise DatasetError(
            f"{path}:1: missing column(s) {', '.join(missing)} in header (got {', '.join(header)})"
        )
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise DatasetError(f"{path}:1: duplicate column(s) {', '.join(dup)}")
    data: dict[str, list] = {h: [] for h in header}
    lines: list[int] = []
    # a header without any step (a logger killed before its first step) is an empty table
    body = "\n".join(physical[1:]) + "\n" if len(physical) > 1 else ""
    reader = csv.reader(io.StringIO(body))
    lineno = 1
    try:
        for lineno, fields in enumerate(reader, start=2):  # noqa: B007 - used in except
            _row(path, lineno, fields, header, data, lines)
    except csv.Error as err:
        raise DatasetError(f"{path}:{lineno + 1}: malformed CSV ({err})") from None
    locs = [f"{path}:{ln} (row {i})" for i, ln in enumerate(lines)]
    return _build_frame(path, folder, header, data, locs, meta), locs


def _check_line_lengths(raw: bytes, path: Path) -> None:
    """Refuse a line longer than :data:`MAX_LINE_BYTES` (one huge field) before parsing."""
    start = 0
    lineno = 1
    size = len(raw)
    while start < size:
        end = raw.find(b"\n", start)
        if end < 0:
            end = size
        if end - start > MAX_LINE_BYTES:
            raise DatasetError(
                f"{path}:{lineno}: line is {end - start} bytes long; expected at most "
                f"{MAX_LINE_BYTES} bytes per row"
            )
        start = end + 1
        lineno += 1


def _row(
    path: Path,
    lineno: int,
    fields: list[str],
    header: list[str],
    data: dict[str, list],
    lines: list[int],
) -> None:
    n = len(header)
    if not fields:
        raise DatasetError(f"{path}:{lineno}: empty line inside the steps table")
    if len(fields) != n:
        raise DatasetError(
            f"{path}:{lineno}: truncated or malformed row: {len(fields)} field(s), "
            f"expected {n} ({', '.join(header)})"
        )
    for h, v in zip(header, fields):
        data[h].append(v.strip())
    lines.append(lineno)


def _cell_text(value: Any) -> str:
    if value is None or value is pd.NA:
        return ""
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, float | np.floating):
        return "" if math.isnan(value) else repr(float(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    return str(value)


def _read_parquet_steps(folder: Path, meta: Mapping) -> tuple[pd.DataFrame, list[str]]:
    """Read ``steps.parquet`` (a finished recording converted from CSV) with the same checks."""
    path = folder / PARQUET_FILE
    # a FIFO or device would block or never end inside pyarrow: refuse it first
    _files.check_file(path, what="steps table", max_bytes=MAX_STEPS_BYTES, error=DatasetError)
    try:
        table = pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several unrelated types for broken files
        raise DatasetError(
            f"{path}: unreadable Parquet file ({type(err).__name__}: {err})"
        ) from None
    header = [str(c) for c in table.columns]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise DatasetError(
            f"{path}: missing column(s) {', '.join(missing)} (got {', '.join(header)})"
        )
    data = {h: [_cell_text(v) for v in table[h].tolist()] for h in header}
    locs = [f"{path} (row {i})" for i in range(len(table))]
    return _build_frame(path, folder, header, data, locs, meta), locs


def _build_frame(
    path: Path,
    folder: Path,
    header: list[str],
    data: dict[str, list[str]],
    locs: list[str],
    meta: Mapping,
) -> pd.DataFrame:
    n = len(locs)
    out: dict[str, Any] = {}

    def where(i: int) -> str:
        return locs[i]

    steps = np.empty(n, dtype=np.int64)
    for i, v in enumerate(data["step"]):
        try:
            steps[i] = int(v)
        except ValueError:
            raise DatasetError(
                f"{where(i)}: column step: expected an integer, got {_short(v)}"
            ) from None
        except OverflowError:
            raise DatasetError(
                f"{where(i)}: column step: expected an integer < 2**63, got {_short(v)}"
            ) from None
        if steps[i] < 0:
            raise DatasetError(f"{where(i)}: column step: expected >= 0, got {v}")
        if i and steps[i] <= steps[i - 1]:
            raise DatasetError(
                f"{where(i)}: column step: {steps[i]} does not increase (previous {steps[i - 1]})"
            )
    out["step"] = steps
    for col in ("time_s", "theta_left_deg", "theta_right_deg"):
        arr = np.array([_parse_float(v, col, where(i)) for i, v in enumerate(data[col])])
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise DatasetError(
                f"{where(i)}: column {col}: expected a finite number, got {data[col][i]!r}"
            )
        out[col] = arr
    lo, hi = _head_range(meta.get("head", {}))
    for col in ("theta_left_deg", "theta_right_deg"):
        arr = out[col]
        bad = np.flatnonzero((arr < lo) | (arr > hi))
        if bad.size:
            i = int(bad[0])
            head = meta.get("head", {})
            raise DatasetError(
                f"{where(i)}: column {col}: {float(arr[i])!r} deg is outside the head's "
                "declared range "
                f"[{head.get('theta_min_deg', '-inf')}, {head.get('theta_max_deg', 'inf')}] deg "
                f"({META_FILE} head.theta_min_deg/theta_max_deg)"
            )
    t = out["time_s"]
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0]) + 1
        now, before = float(t[i]), float(t[i - 1])
        raise DatasetError(
            f"{where(i)}: column time_s: time goes backwards ({now!r} s after {before!r} s)"
        )
    for col in _FLOAT_OPTIONAL:
        out[col] = np.array([_parse_float(v, col, where(i)) for i, v in enumerate(data[col])])
    clipped = np.empty(n, dtype=bool)
    for i, v in enumerate(data["clipped"]):
        if v in _TRUE:
            clipped[i] = True
        elif v in _FALSE:
            clipped[i] = False
        else:
            raise DatasetError(
                f"{where(i)}: column clipped: expected 0, 1, true or false, got {v!r}"
            )
    out["clipped"] = clipped
    _check_range(out["zncc"], 0.0, 1.0, "zncc", where)
    _check_range(out["zncc_raw"], -1.0, 1.0, "zncc_raw", where)
    depth = out["depth_m"]
    bad = np.flatnonzero(depth <= 0)
    if bad.size:
        raise DatasetError(
            f"{where(int(bad[0]))}: column depth_m: expected > 0 or inf, got {depth[bad[0]]}"
        )
    has_frames = "frames" in meta
    path_cache: dict[str, str] = {}
    for col in _FRAME_COLUMNS.values():
        values = []
        for i, v in enumerate(data[col]):
            if v:
                if not has_frames:
                    raise DatasetError(
                        f"{where(i)}: column {col} names a frame but {META_FILE} has no 'frames' "
                        "table describing them"
                    )
                v = _check_frame_path(v, folder, where(i), path_cache)
                if not os.path.isfile(os.path.join(folder, v)):
                    raise DatasetError(f"{where(i)}: column {col}: frame file {v!r} is missing")
            values.append(v)
        out[col] = values
    for col in header:
        if col in out:
            continue
        values = data[col]
        if col.startswith("gt_"):
            out[col] = np.array([_parse_float(v, col, where(i)) for i, v in enumerate(values)])
            continue
        try:
            out[col] = np.array([float(v) if v != "" else math.nan for v in values])
        except ValueError:
            out[col] = values
    df = pd.DataFrame({c: out[c] for c in header})
    df = df[list(STEP_COLUMNS) + [c for c in header if c not in STEP_COLUMNS]]
    return df


def _check_range(arr: np.ndarray, lo: float, hi: float, col: str, where) -> None:
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero((arr < lo) | (arr > hi) | np.isinf(arr))
    if bad.size:
        i = int(bad[0])
        raise DatasetError(
            f"{where(i)}: column {col}: expected a value in [{lo:g}, {hi:g}], got {arr[i]}"
        )


# --------------------------------------------------------------------------- reader


class Recording:
    """A recording read from its folder: metadata, step table and lazily loaded frames.

    Use :func:`read_recording` to create one.

    Attributes
    ----------
    path : Path
        The recording folder.
    meta : dict
        The parsed ``recording.json``.
    kind : str
        ``"sweep"`` or ``"run"``.
    steps : DataFrame
        One row per step, columns :data:`STEP_COLUMNS` then any extra ones (``gt_*``, ...);
        float columns are float64 (empty cells are NaN), ``step`` int64, ``clipped`` bool,
        frame columns str (empty = no frame).
    camera_left, camera_right : CameraIntrinsics
        Intrinsics of the two cameras.
    """

    def __init__(
        self,
        path: Path,
        meta: dict[str, Any],
        steps: pd.DataFrame,
        locations: Sequence[str],
        *,
        cache_size: int = 64,
    ) -> None:
        self.path = path
        self.meta = meta
        self.kind: str = meta["kind"]
        self.steps = steps
        self._locs = list(locations)
        self.camera_left = _camera_from(meta, "left")
        self.camera_right = _camera_from(meta, "right")
        self._geometry = (
            {cam: _geometry_from(meta, cam, str(path / META_FILE)) for cam in CAMERAS}
            if "frames" in meta
            else {}
        )
        self.pixel_format: str = meta.get("frames", {}).get("pixel_format", "gray8")
        self._cache: OrderedDict[int, tuple[np.ndarray | None, np.ndarray | None]] = OrderedDict()
        self._cache_size = int(cache_size)

    # -- geometry --------------------------------------------------------------------
    @property
    def baseline_m(self) -> float:
        """Baseline between the two optical centres in metres."""
        return float(self.meta["head"]["baseline_m"])

    @property
    def f_px(self) -> float:
        """Focal length of the left camera in pixels (see ``camera_right`` for the other)."""
        return self.camera_left.f_px

    @property
    def ground_truth_deg(self) -> tuple[float, ...]:
        """Target per-camera angle(s) in degrees; empty when unknown."""
        gt = self.meta.get("ground_truth") or {}
        return tuple(float(v) for v in gt.get("theta_deg", []))

    @property
    def ground_truth_depth_m(self) -> tuple[float, ...]:
        """Target depth(s) in metres (``inf`` for "infinity"); empty when unknown."""
        gt = self.meta.get("ground_truth") or {}
        return tuple(float(v) for v in gt.get("depth_m", []))

    @property
    def scene(self) -> dict[str, Any]:
        """The scene description table (at least ``name``)."""
        return dict(self.meta["scene"])

    @property
    def has_frames(self) -> bool:
        """Whether the metadata declares frames."""
        return bool(self._geometry)

    def frame_geometry(self, camera: str) -> FrameGeometry:
        """Geometry of the stored frames of ``camera`` (``"left"`` or ``"right"``)."""
        if camera not in CAMERAS:
            raise DatasetError(f"{self.path}: unknown camera {camera!r}; known: left, right")
        if not self._geometry:
            raise DatasetError(f"{self.path / META_FILE}: the recording declares no frames")
        return self._geometry[camera]

    def theta_deg(self) -> np.ndarray:
        """Per-camera angle of each step, mean of left and right encoders, shape (n,), deg."""
        return 0.5 * (
            self.steps["theta_left_deg"].to_numpy() + self.steps["theta_right_deg"].to_numpy()
        )

    def summary(self) -> dict[str, Any]:
        """Plain-data summary (kind, steps, time, angle/ZNCC/depth ranges, ground truth, frames).

        Ranges are ``[min, max]`` over the non-NaN values, ``None`` when there are none.
        """
        s = self.steps

        def rng(col: str) -> list[float] | None:
            v = s[col].to_numpy(dtype=np.float64) if col in s else np.array([])
            v = v[~np.isnan(v)]
            return [float(v.min()), float(v.max())] if v.size else None

        zncc = s["zncc"].to_numpy(dtype=np.float64)
        best = None
        if np.isfinite(zncc).any():
            i = int(np.nanargmax(zncc))
            best = {"zncc": float(zncc[i]), "theta_deg": float(self.theta_deg()[i]), "row": i}
        n_frames = int((s["frame_left"] != "").sum() + (s["frame_right"] != "").sum())
        frames = None
        if self._geometry:
            frames = {"pixel_format": self.pixel_format, "files": n_frames}
            for cam, g in self._geometry.items():
                frames[cam] = {
                    "content": g.content,
                    "x0_px": g.x0_px,
                    "y0_px": g.y0_px,
                    "width_px": g.width_px,
                    "height_px": g.height_px,
                    "downsample": g.downsample,
                }
        return {
            "path": str(self.path),
            "kind": self.kind,
            "version": self.meta["version"],
            "scene": self.scene,
            "steps": len(s),
            "time_s": rng("time_s"),
            "baseline_m": self.baseline_m,
            "cameras": {
                "left": dict(self.meta["head"]["cameras"]["left"]),
                "right": dict(self.meta["head"]["cameras"]["right"]),
            },
            "theta_left_deg": rng("theta_left_deg"),
            "theta_right_deg": rng("theta_right_deg"),
            "zncc": rng("zncc"),
            "zncc_raw": rng("zncc_raw"),
            "best_zncc": best,
            "depth_m": rng("depth_m"),
            "clipped_steps": int(s["clipped"].sum()),
            "ground_truth_deg": list(self.ground_truth_deg),
            "ground_truth_depth_m": list(self.ground_truth_depth_m),
            "gt_columns": [c for c in s.columns if c.startswith("gt_")],
            "frames": frames,
        }

    def __len__(self) -> int:
        return len(self.steps)

    def __repr__(self) -> str:
        return f"Recording({str(self.path)!r}, kind={self.kind!r}, steps={len(self)})"

    # -- frames ----------------------------------------------------------------------
    def _where(self, i: int) -> str:
        return self._locs[i]

    def _load(self, i: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        pair: list[np.ndarray | None] = []
        for cam, col in _FRAME_COLUMNS.items():
            name = self.steps[col].iat[i]
            if not name:
                pair.append(None)
                continue
            g = self._geometry[cam]
            pair.append(
                _png.read_png(
                    self.path / name, self.pixel_format, g.stored_shape_hw, self._where(i)
                )
            )
        result = (pair[0], pair[1])
        self._cache[i] = result
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return result

    def frame(self, i: int, *, full: bool = False) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Frames of row ``i`` (positional, 0-based), loaded on demand.

        Parameters
        ----------
        i : int
            Row index into :attr:`steps` (not the ``step`` value).
        full : bool
            ``False``: the stored arrays, shape ``FrameGeometry.stored_shape_hw``. ``True``:
            full-size images ``(height_px, width_px)`` of each camera with the stored
            rectangle pasted at its place (upsampled by pixel repetition when downsampled)
            and 0 elsewhere; :meth:`valid_mask` tells which pixels are real. Windows and
            strips are then cut in full-image coordinates, exactly as at record time.

        Returns
        -------
        (left, right) : tuple of ndarray or None
            Read-only arrays (``None`` where the row has no frame).
        """
        n = len(self.steps)
        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise DatasetError(f"{self.path / STEPS_FILE}: row index must be an integer, got {i!r}")
        if not -n <= i < n:
            raise DatasetError(f"{self.path / STEPS_FILE}: row {i} out of range (0..{n - 1})")
        i = int(i) % n
        left, right = self._load(i)
        if not full:
            return left, right
        return self._full(left, "left"), self._full(right, "right")

    def _full(self, img: np.ndarray | None, cam: str) -> np.ndarray | None:
        if img is None:
            return None
        g = self._geometry[cam]
        c = self.camera_left if cam == "left" else self.camera_right
        if g.downsample > 1:
            img = np.repeat(np.repeat(img, g.downsample, axis=0), g.downsample, axis=1)
        out = np.zeros((c.height_px, c.width_px, *img.shape[2:]), dtype=img.dtype)
        out[g.y0_px : g.y0_px + g.height_px, g.x0_px : g.x0_px + g.width_px] = img
        out.setflags(write=False)
        return out

    def valid_mask(self, camera: str) -> np.ndarray:
        """Boolean mask ``(height_px, width_px)`` of the pixels ``frame(i, full=True)`` stores."""
        g = self.frame_geometry(camera)
        c = self.camera_left if camera == "left" else self.camera_right
        mask = np.zeros((c.height_px, c.width_px), dtype=bool)
        mask[g.y0_px : g.y0_px + g.height_px, g.x0_px : g.x0_px + g.width_px] = True
        return mask

    def crop(
        self, i: int, camera: str, x0_px: int, y0_px: int, width_px: int, height_px: int
    ) -> np.ndarray:
        """Cut a full-image rectangle out of row ``i``'s stored frame of ``camera``.

        Raises :class:`DatasetError` when the rectangle is not inside the stored one or the
        row has no frame. Returns shape ``(height_px, width_px)`` (at full resolution).
        """
        g = self.frame_geometry(camera)
        if not g.contains(x0_px, y0_px, width_px, height_px):
            raise DatasetError(
                f"{self.path / META_FILE}: frames.{camera}: rectangle x0={x0_px} y0={y0_px} "
                f"{width_px}x{height_px} px is not inside the stored {g.content} "
                f"(x0={g.x0_px} y0={g.y0_px} {g.width_px}x{g.height_px} px)"
            )
        img = self.frame(i, full=True)[0 if camera == "left" else 1]
        if img is None:
            raise DatasetError(f"{self._where(i % len(self))}: no {camera} frame in this row")
        return img[y0_px : y0_px + height_px, x0_px : x0_px + width_px]

    def check_frames(self) -> None:
        """Load every frame once (bypassing the cache) and check it; raise on the first bad one."""
        for i in range(len(self.steps)):
            for cam, col in _FRAME_COLUMNS.items():
                name = self.steps[col].iat[i]
                if name:
                    g = self._geometry[cam]
                    _png.read_png(
                        self.path / name, self.pixel_format, g.stored_shape_hw, self._where(i)
                    )


def read_recording(path: str | os.PathLike[str], *, cache_size: int = 64) -> Recording:
    """Read and validate a recording folder; frames are loaded lazily.

    Parameters
    ----------
    path : path-like
        The recording folder (or its ``recording.json``).
    cache_size : int
        Number of frame pairs kept in memory by :meth:`Recording.frame`.

    Returns
    -------
    Recording

    Raises
    ------
    DatasetError
        One line naming the file and the row (or key) at fault: missing/unknown version,
        missing columns, truncated rows, NaN angles, time going backwards, frame paths
        leaving the folder, missing frame files. Unreadable frames and frames whose size
        differs from the metadata are reported when loaded (:meth:`Recording.frame`,
        :meth:`Recording.check_frames`).
    """
    folder = Path(path)
    if folder.name == META_FILE and folder.is_file():
        folder = folder.parent
    meta = _load_meta(folder)
    steps, locations = _read_steps(folder, meta)
    return Recording(folder, meta, steps, locations, cache_size=cache_size)


def check_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording and load every frame: the complete validation, for tools and CI."""
    rec = read_recording(path)
    rec.check_frames()
    return rec


# --------------------------------------------------------------------------- writer


def _format_value(value: Any, col: str) -> str:
    if value is None:
        return ""
    if col == "clipped":
        return "1" if bool(value) else "0"
    if col == "step":
        return str(int(value))
    if col in ("frame_left", "frame_right"):
        return str(value)
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return ""
        return repr(v)
    return str(value)


def _json_problem(value: Any, where: str) -> str | None:
    """The first key path of ``value`` that strict JSON cannot hold, with why; else None."""
    here = where or "metadata"
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return None
    if isinstance(value, float):
        if math.isfinite(value):
            return None
        return f'{here}: {value!r} is not valid JSON (write infinity as the string "inf")'
    if isinstance(value, Mapping):
        for k, v in value.items():
            if not isinstance(k, str):
                return f"{here}: key {k!r} is not a string"
            found = _json_problem(v, f"{where}.{k}" if where else k)
            if found:
                return found
        return None
    if isinstance(value, list | tuple):
        for i, v in enumerate(value):
            found = _json_problem(v, f"{here}[{i}]")
            if found:
                return found
        return None
    return f"{here}: a {type(value).__name__} is not JSON (use numbers, strings, lists, objects)"


class RecordingWriter:
    """Write a recording step by step so that it survives the writer being killed.

    The metadata is validated and written first (atomically), then the CSV header; each
    :meth:`write_step` writes the row's frames (PNG, atomically renamed) and then appends
    and flushes the row (and fsyncs it with ``fsync=True``).

    Parameters
    ----------
    path : path-like
        The recording folder; created. Refused when it already holds a recording.
    meta : mapping
        Metadata (``docs/recording-format.md``); ``format`` and ``version`` are filled in
        when absent.
    extra_columns : sequence of str
        Columns after :data:`STEP_COLUMNS` (e.g. ``gt_theta_deg``, ``disparity_px``).
    fsync : bool
        fsync every row and frame (slower; survives power loss, not only a killed process).
    compress_level : int
        PNG zlib level 0-9.

    Examples
    --------
    >>> with RecordingWriter(folder, meta) as w:          # doctest: +SKIP
    ...     w.write_step({"time_s": 0.0, "theta_left_deg": 1.0, "theta_right_deg": 1.0},
    ...                  left=img_l, right=img_r)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        meta: Mapping[str, Any],
        *,
        extra_columns: Sequence[str] = (),
        fsync: bool = False,
        compress_level: int = 6,
    ) -> None:
        self.path = Path(path)
        full = {"format": FORMAT_NAME, "version": FORMAT_VERSION, **dict(meta)}
        full.setdefault("units", dict(UNITS))
        gt = full.get("ground_truth")
        if isinstance(gt, Mapping) and isinstance(gt.get("depth_m"), list | tuple):
            # JSON has no infinity: "infinity" (theta = 0) is written as the string "inf"
            depths = ["inf" if isinstance(v, float) and v == math.inf else v for v in gt["depth_m"]]
            full["ground_truth"] = {**gt, "depth_m": depths}
        if isinstance(gt, Mapping) and isinstance(gt.get("theta_deg"), tuple):
            full["ground_truth"] = {**full["ground_truth"], "theta_deg": list(gt["theta_deg"])}
        self.meta = validate_meta(full, source=f"{self.path / META_FILE} (writer)")
        bad = [c for c in extra_columns if c in STEP_COLUMNS or not c or "," in c or '"' in c]
        if bad or len(set(extra_columns)) != len(extra_columns):
            raise DatasetError(
                f"{self.path}: extra_columns {list(extra_columns)!r}: names must be unique, "
                "non-empty, without ',' or '\"', and not standard columns"
            )
        self.columns = (*STEP_COLUMNS, *extra_columns)
        self._fsync = fsync
        self._compress = int(compress_level)
        self._geometry = (
            {cam: _geometry_from(self.meta, cam, str(self.path / META_FILE)) for cam in CAMERAS}
            if "frames" in self.meta
            else {}
        )
        self._pixel_format = self.meta.get("frames", {}).get("pixel_format", "gray8")
        if (self.path / META_FILE).exists() or (self.path / STEPS_FILE).exists():
            raise DatasetError(f"{self.path}: already holds a recording; refusing to overwrite it")
        problem = _json_problem(self.meta, "")
        if problem:
            raise DatasetError(f"{self.path / META_FILE} (writer): {problem}")
        text = json.dumps(self.meta, indent=2, allow_nan=False) + "\n"
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            if self._geometry:
                (self.path / "frames").mkdir(exist_ok=True)
            # O_EXCL | O_NOFOLLOW: a file or symlink planted at steps.csv is never written
            # through; recording.json goes through a unique temporary file and a rename.
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
            fd = os.open(self.path / STEPS_FILE, flags, 0o666)
            # unbuffered: each row goes down in one write of whole lines (see _write_line)
            self._fh = os.fdopen(fd, "wb", buffering=0)
            self._size = 0
            _files.atomic_write(
                self.path / META_FILE, text, what="metadata", fsync=fsync, error=DatasetError
            )
        except FileExistsError:
            raise DatasetError(
                f"{self.path / STEPS_FILE}: already exists; refusing to overwrite a recording"
            ) from None
        except OSError as err:
            raise DatasetError(f"{self.path}: cannot create the recording ({err})") from None
        self._write_line(",".join(self.columns))
        self._last_step: int | None = None
        self._last_time: float | None = None
        self.n_steps = 0

    def _write_line(self, line: str) -> None:
        """Append one whole line. A write that fails part-way (a full disk, ``ulimit -f``) is
        cut back to the previous line end, so ``steps.csv`` never ends in a torn row, and is
        one line naming the file."""
        data = (line + "\n").encode("utf-8")
        fd = self._fh.fileno()
        start = self._size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            if self._fsync:
                os.fsync(fd)
        except OSError as err:
            try:
                os.ftruncate(fd, start)
            except OSError:
                pass
            raise DatasetError(
                f"{self.path / STEPS_FILE}: cannot append a row: {err.strerror or err}; "
                f"{getattr(self, 'n_steps', 0)} rows kept, none torn"
            ) from None
        self._size = start + len(data)

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the steps file (idempotent)."""
        if not self._fh.closed:
            self._fh.close()

    def write_step(
        self,
        row: Mapping[str, Any],
        left: np.ndarray | None = None,
        right: np.ndarray | None = None,
    ) -> int:
        """Append one step.

        Parameters
        ----------
        row : mapping
            Column name -> value. ``time_s``, ``theta_left_deg`` and ``theta_right_deg`` are
            required; ``step`` defaults to the previous step + 1 (0 first); ``clipped`` to
            False; other columns to empty. ``frame_left``/``frame_right`` are filled in when
            frames are given.
        left, right : ndarray, optional
            Stored frames, shape ``FrameGeometry.stored_shape_hw`` of each camera.

        Returns
        -------
        int
            The step number written.
        """
        if self._fh.closed:
            raise DatasetError(f"{self.path}: writer is closed")
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            raise DatasetError(
                f"{self.path / STEPS_FILE}: unknown column(s) {', '.join(unknown)}; declare them "
                "with extra_columns"
            )
        values = dict(row)
        step = values.get("step")
        step = (0 if self._last_step is None else self._last_step + 1) if step is None else step
        lineno = self.n_steps + 2
        where = f"{self.path / STEPS_FILE}:{lineno} (row {self.n_steps})"
        integral = isinstance(step, int | np.integer) or (
            isinstance(step, float | np.floating) and float(step).is_integer()
        )
        if isinstance(step, bool) or not integral or step < 0:
            raise DatasetError(f"{where}: column step: expected an integer >= 0, got {step!r}")
        step = int(step)
        values["step"] = step
        values.setdefault("clipped", False)
        if self._last_step is not None and step <= self._last_step:
            raise DatasetError(
                f"{where}: step {step} does not increase (previous {self._last_step})"
            )
        for col in ("time_s", "theta_left_deg", "theta_right_deg"):
            v = values.get(col)
            if (
                v is None
                or isinstance(v, bool)
                or not isinstance(v, int | float | np.integer | np.floating)
                or not math.isfinite(float(v))
            ):
                raise DatasetError(f"{where}: column {col}: expected a finite number, got {v!r}")
        t = float(values["time_s"])
        if self._last_time is not None and t < self._last_time:
            raise DatasetError(
                f"{where}: column time_s: time goes backwards ({t!r} s after {self._last_time!r} s)"
            )
        for col, lo, hi in (
            ("zncc", 0.0, 1.0),
            ("zncc_raw", -1.0, 1.0),
            ("depth_m", 0.0, math.inf),
        ):
            v = values.get(col)
            if v is None or (isinstance(v, float | np.floating) and math.isnan(v)):
                continue
            ok = isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
            if not ok or not lo <= float(v) <= hi or (col == "depth_m" and float(v) <= 0.0):
                raise DatasetError(
                    f"{where}: column {col}: expected a number in [{lo:g}, {hi:g}]"
                    f"{' (> 0)' if col == 'depth_m' else ''} or None, got {v!r}"
                )
        for col in ("command_step_deg", "applied_step_deg"):
            v = values.get(col)
            if v is not None and (
                isinstance(v, bool) or not isinstance(v, int | float | np.number)
            ):
                raise DatasetError(f"{where}: column {col}: expected a number or None, got {v!r}")
        for col in _FRAME_COLUMNS.values():
            if values.get(col):
                _check_frame_path(str(values[col]), self.path, where)
        for cam, img in (("left", left), ("right", right)):
            if img is None:
                continue
            if not self._geometry:
                raise DatasetError(
                    f"{where}: a {cam} frame was given but the metadata has no 'frames' table"
                )
            g = self._geometry[cam]
            _png.check_array(img, self._pixel_format, g.stored_shape_hw, f"{where}: {cam} frame")
        for cam, img in (("left", left), ("right", right)):
            if img is None:
                continue
            name = f"frames/{step:06d}_{cam}.png"
            _png.write_png(
                self.path / name,
                img,
                self._pixel_format,
                compress_level=self._compress,
                fsync=self._fsync,
            )
            values[_FRAME_COLUMNS[cam]] = name
        buf = io.StringIO()
        csv.writer(buf, lineterminator="").writerow(
            [_format_value(values.get(c), c) for c in self.columns]
        )
        self._write_line(buf.getvalue())
        self._last_step = step
        self._last_time = t
        self.n_steps += 1
        return step
