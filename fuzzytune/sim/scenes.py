"""Named scene catalogue: ``make_scene(name, **options) -> Rig``.

Real stereo pairs (backend 1, :class:`~fuzzytune.sim.rig.StereoPairRig`):

``motorcycle``
    Middlebury 2014 "Motorcycle" (quarter size, 741x500) from ``skimage.data.stereo_motorcycle``:
    f = 994.978 px, left cx = 311.193, right cx = 311.193 + doffs (31.086) = 342.279,
    cy = 254.877, baseline 193.001 mm; ground truth from its true disparity map
    (raw ``D``; unknown pixels are inf there).
``oakd-<pair>`` for pair in ``OAKD_PAIRS``
    Rectified OAK-D pairs vendored from the MIT-licensed ``stereodemo`` package into
    ``datasets/sources/oak-d/`` (f = 451.034 px, cx = 299.038, cy = 255.165, 640x480,
    baseline 75 mm). No true disparity: the ground truth is *estimated* with our own ZNCC
    disparity search on the unrotated pair.

Planar scenes (backend 2, :class:`~fuzzytune.sim.rig.PlanarRig`), textures from
``skimage.data`` (bundled offline), any head geometry (options ``width_px``, ``height_px``,
``f_px``, ``cx_px``, ``cy_px``, ``baseline_m``):

``plane``       one textured plane at ``distance_m`` (``lateral_m``, ``yaw_deg``, ``texture``).
``person``      a person-sized picture (astronaut) at ``distance_m`` (0.5-3 m typical) in front
                of a brick wall at ``wall_m`` (default ``max(5, distance_m + 2)``).
``objects``     three objects near the cyclopean axis at different depths (0.7 d + 0.3, d and
                1.4 d), the one on the axis at ``distance_m`` = d; wall behind (default
                ``max(4, 1.4 d + 1.5)``).
``infinity``    clutter far away and off-axis, a background "at infinity" (``far_m``); no near
                target, so the head should end parallel.
``depth-edge``  a near plane whose edge crosses the central window in front of a far one:
                two ground-truth angles.
``occluder``    the person target at ``distance_m`` seen through a near textured frame
                (``occluder_m``, ``aperture``): off the target, the frame captures the window.

Planar heads may have two different cameras: ``fy_px`` (left vertical focal length) and
``camera_right`` (a table of ``f_px``, ``fy_px``, ``cx_px``, ``cy_px`` for the right camera).

Common options: ``sensor`` (both cameras) or ``sensor_left``/``sensor_right`` (a
:class:`~fuzzytune.sim.sensor.SensorModel` or dict), ``window_px``, ``rng``.
"""

from __future__ import annotations

import inspect
import json
import logging
import math
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import cast

import cv2
import numpy as np

from fuzzytune.errors import SimError
from fuzzytune.sim.camera import Intrinsics
from fuzzytune.sim.rig import PlanarRig, Plane, Rig, StereoPairRig
from fuzzytune.sim.sensor import SensorModel

__all__ = [
    "SCENES",
    "OAKD_PAIRS",
    "TEXTURES",
    "make_scene",
    "scene_options",
    "load_texture",
    "oakd_dir",
    "MOTORCYCLE",
]

log = logging.getLogger(__name__)

#: Middlebury 2014 Motorcycle calibration at the size skimage ships (quarter resolution).
MOTORCYCLE = {
    "f_px": 994.978,
    "cx_left_px": 311.193,
    "cx_right_px": 311.193 + 31.086,
    "cy_px": 254.877,
    "doffs_px": 31.086,
    "baseline_m": 0.193001,
}

#: Vendored OAK-D pairs (file stems in datasets/sources/oak-d/).
OAKD_PAIRS = ("selfie", "toy", "donkey_toy", "desk", "corridor", "living_room")

#: skimage.data textures usable by name (all bundled with scikit-image, no download).
TEXTURES = (
    "astronaut",
    "coffee",
    "brick",
    "grass",
    "gravel",
    "camera",
    "rocket",
    "chelsea",
    "moon",
    "coins",
)

_DEFAULT_OAKD_DIR = Path(__file__).resolve().parents[2] / "datasets" / "sources" / "oak-d"


def oakd_dir() -> Path:
    """Folder of the vendored OAK-D pairs (the checkout's, or the installed copy)."""
    if _DEFAULT_OAKD_DIR.is_dir():
        return _DEFAULT_OAKD_DIR
    from fuzzytune.resources import example_path

    return example_path("datasets/sources/oak-d")


def _gray(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img)
    if a.dtype == bool:
        a = a.astype(np.uint8) * 255
    if a.ndim == 3:
        a = cv2.cvtColor(a[:, :, :3].astype(np.uint8), cv2.COLOR_RGB2GRAY)
    return a.astype(np.float32)


@lru_cache(maxsize=16)
def _texture_cached(name: str) -> np.ndarray:
    from skimage import data

    return _gray(getattr(data, name)())


def load_texture(name: str) -> np.ndarray:
    """A grey float32 texture (0..255) from ``skimage.data`` by name (see ``TEXTURES``)."""
    if name not in TEXTURES:
        raise SimError(f"unknown texture {name!r}; known: {', '.join(TEXTURES)}")
    return _texture_cached(name).copy()


def _sensors(sensor, sensor_left, sensor_right) -> tuple[SensorModel, SensorModel]:
    base = SensorModel.from_options(sensor)
    left = SensorModel.from_options(sensor_left) if sensor_left is not None else base
    right = SensorModel.from_options(sensor_right) if sensor_right is not None else base
    return left, right


def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SimError(f"scene option {name} must be a number > 0, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise SimError(f"scene option {name} must be finite and > 0, got {value!r}")
    return v


# ---------------------------------------------------------------------- real pairs
@lru_cache(maxsize=1)
def _motorcycle_arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from skimage import data

    left, right, disp = data.stereo_motorcycle()
    return _gray(left), _gray(right), np.asarray(disp, dtype=np.float64)


def _motorcycle(
    *, sensor=None, sensor_left=None, sensor_right=None, window_px: int = 64, rng=None
) -> Rig:
    left, right, disp = _motorcycle_arrays()
    H, W = left.shape
    m = MOTORCYCLE
    il = Intrinsics(m["f_px"], m["cx_left_px"], m["cy_px"], W, H)
    ir = Intrinsics(m["f_px"], m["cx_right_px"], m["cy_px"], W, H)
    sl, sr = _sensors(sensor, sensor_left, sensor_right)
    return StereoPairRig(
        left,
        right,
        il,
        ir,
        m["baseline_m"],
        disparity_px=disp,
        sensor_left=sl,
        sensor_right=sr,
        window_px=window_px,
        rng=rng,
        name="motorcycle",
        description={
            "backend": "stereo-pair",
            "source": "Middlebury 2014 Motorcycle via skimage.data.stereo_motorcycle",
            "ground_truth": "true disparity map (D + doffs)",
            "sensor_left": sl.to_dict(),
            "sensor_right": sr.to_dict(),
            "window_px": int(window_px),
        },
    )


@lru_cache(maxsize=1)
def _oakd_calibration(folder: str) -> dict:
    path = Path(folder) / "calibration.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SimError(f"{path}: cannot read the OAK-D calibration: {err}") from None


def _read_gray(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SimError(f"{path}: missing or unreadable image")
    return img.astype(np.float32)


def _oakd_builder(pair: str) -> Callable[..., Rig]:
    def build(
        *, sensor=None, sensor_left=None, sensor_right=None, window_px: int = 48, rng=None
    ) -> Rig:
        folder = oakd_dir()
        cal = _oakd_calibration(str(folder))
        left = _read_gray(folder / f"{pair}_left.png")
        right = _read_gray(folder / f"{pair}_right.png")
        H, W = left.shape
        il = Intrinsics(float(cal["fx"]), float(cal["cx0"]), float(cal["cy"]), W, H)
        ir = Intrinsics(float(cal["fx"]), float(cal["cx1"]), float(cal["cy"]), W, H)
        sl, sr = _sensors(sensor, sensor_left, sensor_right)
        return StereoPairRig(
            left,
            right,
            il,
            ir,
            float(cal["baseline_meters"]),
            sensor_left=sl,
            sensor_right=sr,
            window_px=window_px,
            rng=rng,
            name=f"oakd-{pair}",
            description={
                "backend": "stereo-pair",
                "source": f"stereodemo 0.7 OAK-D pair '{pair}' (MIT), datasets/sources/oak-d",
                "ground_truth": "estimated by fuzzytune's ZNCC disparity search on the "
                "unrotated pair (no true disparity available)",
                "sensor_left": sl.to_dict(),
                "sensor_right": sr.to_dict(),
                "window_px": int(window_px),
            },
        )

    build.__doc__ = f"OAK-D pair {pair!r} (stereodemo, MIT)."
    return build


# ---------------------------------------------------------------------- planar scenes
def _head(width_px, height_px, f_px, cx_px, cy_px) -> Intrinsics:
    w, h = int(width_px), int(height_px)
    return Intrinsics(
        float(f_px),
        (w - 1) / 2.0 if cx_px is None else float(cx_px),
        (h - 1) / 2.0 if cy_px is None else float(cy_px),
        w,
        h,
    )


#: Keys of the ``camera_right`` scene option (any left out copy the left camera).
_CAMERA_KEYS = ("f_px", "fy_px", "cx_px", "cy_px")


def _heads(
    width_px, height_px, f_px, cx_px, cy_px, fy_px, camera_right
) -> tuple[Intrinsics, Intrinsics]:
    """Left and right native cameras of a planar scene.

    The right camera copies the left one except for the keys of ``camera_right`` (``f_px``,
    ``fy_px``, ``cx_px``, ``cy_px``): two cameras of one head never have identical intrinsics.
    Both share the image size.
    """
    left = _head(width_px, height_px, f_px, cx_px, cy_px)
    if fy_px is not None:
        left = Intrinsics(
            left.f_px,
            left.cx_px,
            left.cy_px,
            left.width_px,
            left.height_px,
            _positive("fy_px", fy_px),
        )
    if camera_right is None:
        return left, left
    if not isinstance(camera_right, dict):
        raise SimError(
            f"scene option camera_right must be a table of {', '.join(_CAMERA_KEYS)}, "
            f"got {camera_right!r}"
        )
    unknown = sorted(set(camera_right) - set(_CAMERA_KEYS))
    if unknown:
        raise SimError(
            f"scene option camera_right: unknown key(s) {', '.join(unknown)}; "
            f"known: {', '.join(_CAMERA_KEYS)}"
        )
    vals = {}
    for key in _CAMERA_KEYS:
        v = camera_right.get(key, getattr(left, key))
        if not _is_number(v) or not math.isfinite(float(v)):
            raise SimError(f"scene option camera_right.{key} must be a finite number, got {v!r}")
        vals[key] = float(v)
    right = Intrinsics(
        _positive("camera_right.f_px", vals["f_px"]),
        vals["cx_px"],
        vals["cy_px"],
        left.width_px,
        left.height_px,
        _positive("camera_right.fy_px", vals["fy_px"]),
    )
    return left, right


def _backdrop(
    cam: Intrinsics, depth_m: float, texture: str, name: str, margin_deg: float = 25.0
) -> Plane:
    """A fronto-parallel plane covering the field of view plus ``margin_deg`` of vergence."""
    half_w = math.atan(max(cam.cx_px, cam.width_px - cam.cx_px) / cam.f_px)
    half_h = math.atan(max(cam.cy_px, cam.height_px - cam.cy_px) / cam.f_px)
    a_w = min(math.radians(75.0), half_w + math.radians(margin_deg))
    a_h = min(math.radians(75.0), half_h + math.radians(5.0))
    width = 2.0 * depth_m * math.tan(a_w)
    height = 2.0 * depth_m * math.tan(a_h)
    # tile so one texel is at most ~1 native pixel at this depth
    tex = load_texture(texture)
    need = cam.f_px * width / depth_m
    n = max(1, min(8, int(math.ceil(need / tex.shape[1]))))
    tex = np.tile(tex, (max(1, int(math.ceil(n * height / width))), n))
    return Plane(tex, (0.0, 0.0, depth_m), width, height, 0.0, name)


def _planar(
    name: str,
    planes: list[Plane],
    cams: tuple[Intrinsics, Intrinsics],
    baseline_m: float,
    sensor,
    sensor_left,
    sensor_right,
    window_px: int,
    rng,
    extra: dict,
) -> Rig:
    sl, sr = _sensors(sensor, sensor_left, sensor_right)
    cam, cam_r = cams
    desc = {
        "backend": "planar",
        "camera_left": cam.to_dict(),
        "camera_right": cam_r.to_dict(),
        "planes": [
            {
                "name": p.name,
                "centre_m": list(p.centre_m),
                "width_m": p.width_m,
                "height_m": p.height_m,
                "yaw_deg": p.yaw_deg,
            }
            for p in planes
        ],
        "ground_truth": "exact: planes seen by the central window (see fuzzytune.sim.rig)",
        "sensor_left": sl.to_dict(),
        "sensor_right": sr.to_dict(),
        "window_px": int(window_px),
        **extra,
    }
    return PlanarRig(
        planes,
        cam,
        baseline_m,
        camera_right=cam_r,
        sensor_left=sl,
        sensor_right=sr,
        window_px=window_px,
        rng=rng,
        name=name,
        description=desc,
    )


def _plane(
    *,
    distance_m: float = 1.0,
    lateral_m: float = 0.0,
    yaw_deg: float = 0.0,
    size_m: float = 1.0,
    texture: str = "astronaut",
    background_m: float | None = None,
    baseline_m: float = 0.12,
    width_px: int = 320,
    height_px: int = 240,
    f_px: float = 320.0,
    cx_px: float | None = None,
    cy_px: float | None = None,
    fy_px: float | None = None,
    camera_right: dict | None = None,
    sensor=None,
    sensor_left=None,
    sensor_right=None,
    window_px: int = 32,
    rng=None,
) -> Rig:
    d = _positive("distance_m", distance_m)
    cam, cam_r = _heads(width_px, height_px, f_px, cx_px, cy_px, fy_px, camera_right)
    planes = [
        Plane(load_texture(texture), (float(lateral_m), 0.0, d), size_m, size_m, yaw_deg, texture)
    ]
    if background_m is not None:
        planes.append(
            _backdrop(cam, _positive("background_m", background_m), "gravel", "background")
        )
    return _planar(
        "plane",
        planes,
        (cam, cam_r),
        _positive("baseline_m", baseline_m),
        sensor,
        sensor_left,
        sensor_right,
        window_px,
        rng,
        {"distance_m": d},
    )


def _person(
    *,
    distance_m: float = 1.2,
    lateral_m: float = 0.0,
    wall_m: float | None = None,
    baseline_m: float = 0.12,
    width_px: int = 320,
    height_px: int = 240,
    f_px: float = 320.0,
    cx_px: float | None = None,
    cy_px: float | None = None,
    fy_px: float | None = None,
    camera_right: dict | None = None,
    sensor=None,
    sensor_left=None,
    sensor_right=None,
    window_px: int = 32,
    rng=None,
) -> Rig:
    d = _positive("distance_m", distance_m)
    w = max(5.0, d + 2.0) if wall_m is None else _positive("wall_m", wall_m)
    if w <= d + 0.2:
        raise SimError(f"scene person: wall_m ({w}) must be at least 0.2 m behind distance_m ({d})")
    cam, cam_r = _heads(width_px, height_px, f_px, cx_px, cy_px, fy_px, camera_right)
    planes = [
        _backdrop(cam, w, "brick", "wall"),
        Plane(load_texture("astronaut"), (float(lateral_m), 0.05, d), 0.55, 0.55, 0.0, "person"),
    ]
    return _planar(
        "person",
        planes,
        (cam, cam_r),
        _positive("baseline_m", baseline_m),
        sensor,
        sensor_left,
        sensor_right,
        window_px,
        rng,
        {"distance_m": d, "wall_m": w},
    )


def _objects(
    *,
    distance_m: float = 0.9,
    wall_m: float | None = None,
    baseline_m: float = 0.12,
    width_px: int = 320,
    height_px: int = 240,
    f_px: float = 320.0,
    cx_px: float | None = None,
    cy_px: float | None = None,
    fy_px: float | None = None,
    camera_right: dict | None = None,
    sensor=None,
    sensor_left=None,
    sensor_right=None,
    window_px: int = 32,
    rng=None,
) -> Rig:
    d = _positive("distance_m", distance_m)
    w = max(4.0, 1.4 * d + 1.5) if wall_m is None else _positive("wall_m", wall_m)
    if w <= 1.4 * d + 0.5:
        raise SimError(
            f"scene objects: wall_m ({w}) must be at least 0.5 m behind distance_m ({d})"
        )
    cam, cam_r = _heads(width_px, height_px, f_px, cx_px, cy_px, fy_px, camera_right)
    planes = [
        _backdrop(cam, w, "grass", "wall"),
        Plane(load_texture("coffee"), (0.0, 0.0, d), 0.30, 0.20, 10.0, "mug-box"),
        Plane(
            load_texture("camera"), (-0.35 * d, -0.1, 0.7 * d + 0.3), 0.25, 0.25, -15.0, "box-left"
        ),
        Plane(load_texture("coins"), (0.4 * d, 0.08, 1.4 * d), 0.3, 0.24, 20.0, "box-right"),
    ]
    return _planar(
        "objects",
        planes,
        (cam, cam_r),
        _positive("baseline_m", baseline_m),
        sensor,
        sensor_left,
        sensor_right,
        window_px,
        rng,
        {"distance_m": d, "wall_m": w},
    )


def _infinity(
    *,
    far_m: float = 1000.0,
    baseline_m: float = 0.12,
    width_px: int = 320,
    height_px: int = 240,
    f_px: float = 320.0,
    cx_px: float | None = None,
    cy_px: float | None = None,
    fy_px: float | None = None,
    camera_right: dict | None = None,
    sensor=None,
    sensor_left=None,
    sensor_right=None,
    window_px: int = 32,
    rng=None,
) -> Rig:
    far = _positive("far_m", far_m)
    cam, cam_r = _heads(width_px, height_px, f_px, cx_px, cy_px, fy_px, camera_right)
    # clutter: off-axis, far, never under the central window at any vergence angle
    planes = [
        _backdrop(cam, far, "gravel", "far"),
        Plane(load_texture("rocket"), (-9.0, 0.0, 30.0), 6.0, 6.0, 0.0, "clutter-left"),
        Plane(load_texture("chelsea"), (12.0, -2.0, 45.0), 8.0, 5.0, 0.0, "clutter-right"),
        Plane(load_texture("brick"), (0.0, 9.0, 25.0), 8.0, 3.0, 0.0, "clutter-low"),
    ]
    return _planar(
        "infinity",
        planes,
        (cam, cam_r),
        _positive("baseline_m", baseline_m),
        sensor,
        sensor_left,
        sensor_right,
        window_px,
        rng,
        {"far_m": far},
    )


def _depth_edge(
    *,
    near_m: float = 0.8,
    far_m: float = 2.0,
    edge_offset_m: float | None = None,
    baseline_m: float = 0.12,
    width_px: int = 320,
    height_px: int = 240,
    f_px: float = 320.0,
    cx_px: float | None = None,
    cy_px: float | None = None,
    fy_px: float | None = None,
    camera_right: dict | None = None,
    sensor=None,
    sensor_left=None,
    sensor_right=None,
    window_px: int = 32,
    rng=None,
) -> Rig:
    near = _positive("near_m", near_m)
    far = _positive("far_m", far_m)
    if far <= near + 0.2:
        raise SimError(
            f"scene depth-edge: far_m ({far}) must be at least 0.2 m behind near_m ({near})"
        )
    cam, cam_r = _heads(width_px, height_px, f_px, cx_px, cy_px, fy_px, camera_right)
    b = _positive("baseline_m", baseline_m)
    # The near plane covers X < e. Fixating the far plane, the left eye's ray crosses the near
    # depth at X = -(b/2)(1 - near/far); e halfway between that and the axis leaves both
    # surfaces visible to both eyes in the central window at their own angle: two targets.
    e = -0.25 * b * (1.0 - near / far) if edge_offset_m is None else float(edge_offset_m)
    half = 0.6
    planes = [
        _backdrop(cam, far, "brick", "far"),
        Plane(load_texture("astronaut"), (e - half, 0.0, near), 2 * half, 2 * half, 0.0, "near"),
    ]
    return _planar(
        "depth-edge",
        planes,
        (cam, cam_r),
        b,
        sensor,
        sensor_left,
        sensor_right,
        window_px,
        rng,
        {"near_m": near, "far_m": far, "edge_offset_m": e},
    )


def _occluder(
    *,
    distance_m: float = 1.2,
    occluder_m: float | None = None,
    aperture: float = 1.15,
    wall_m: float | None = None,
    baseline_m: float = 0.12,
    width_px: int = 320,
    height_px: int = 240,
    f_px: float = 320.0,
    cx_px: float | None = None,
    cy_px: float | None = None,
    fy_px: float | None = None,
    camera_right: dict | None = None,
    sensor=None,
    sensor_left=None,
    sensor_right=None,
    window_px: int = 32,
    rng=None,
) -> Rig:
    """The person target seen through a near, strongly textured frame (a doorway).

    The frame (two posts and two bars at ``occluder_m``, default ``0.75 distance_m``) leaves an
    aperture ``aperture`` (default 1.15) times the footprint of both central windows at the
    fixation of the target: fixated, each window sees the target only; from a parallel start
    the left window sees the post, whose match is strong and asks to fixate the frame.
    """
    d = _positive("distance_m", distance_m)
    zo = 0.75 * d if occluder_m is None else _positive("occluder_m", occluder_m)
    if not 0.15 <= zo <= d - 0.1:
        raise SimError(
            f"scene occluder: occluder_m ({zo:g}) must be within [0.15, distance_m - 0.1] m"
        )
    a = _positive("aperture", aperture)
    w = max(5.0, d + 2.0) if wall_m is None else _positive("wall_m", wall_m)
    if w <= d + 0.2:
        raise SimError(
            f"scene occluder: wall_m ({w}) must be at least 0.2 m behind distance_m ({d})"
        )
    b = _positive("baseline_m", baseline_m)
    cam, cam_r = _heads(width_px, height_px, f_px, cx_px, cy_px, fy_px, camera_right)
    sl, _ = _sensors(sensor, sensor_left, sensor_right)
    k = sl.downsample
    half_w = math.atan(0.5 * window_px * k / cam.f_px)
    half_h = math.atan(0.5 * window_px * k / cast(float, cam.fy_px))  # set by __post_init__
    # where the left window's edge rays cross the frame's depth when fixating the target
    gx = a * (0.5 * b * (1.0 - zo / d) + zo * math.tan(half_w))
    gy = a * zo * math.tan(half_h) + 0.01 * zo
    post_w = 0.6 * zo + 0.5 * b
    bar_h = 0.4 * zo
    span = 2.0 * (gx + post_w)
    planes = [
        _backdrop(cam, w, "brick", "wall"),
        Plane(load_texture("astronaut"), (0.0, 0.0, d), 0.55, 0.55, 0.0, "person"),
        Plane(load_texture("camera"), (-gx - 0.5 * post_w, 0.0, zo), post_w, span, 0.0, "post-l"),
        Plane(load_texture("coins"), (gx + 0.5 * post_w, 0.0, zo), post_w, span, 0.0, "post-r"),
        Plane(load_texture("gravel"), (0.0, -gy - 0.5 * bar_h, zo), 2 * gx, bar_h, 0.0, "bar-top"),
        Plane(load_texture("gravel"), (0.0, gy + 0.5 * bar_h, zo), 2 * gx, bar_h, 0.0, "bar-low"),
    ]
    return _planar(
        "occluder",
        planes,
        (cam, cam_r),
        b,
        sensor,
        sensor_left,
        sensor_right,
        window_px,
        rng,
        {"distance_m": d, "occluder_m": zo, "aperture": a, "wall_m": w, "gap_m": [gx, gy]},
    )


SCENES: dict[str, Callable[..., Rig]] = {
    "motorcycle": _motorcycle,
    **{f"oakd-{p}": _oakd_builder(p) for p in OAKD_PAIRS},
    "plane": _plane,
    "person": _person,
    "objects": _objects,
    "infinity": _infinity,
    "depth-edge": _depth_edge,
    "occluder": _occluder,
}


def scene_options(name: str) -> dict[str, object]:
    """The options a scene accepts, with their defaults."""
    if name not in SCENES:
        raise SimError(f"unknown scene {name!r}; known: {', '.join(SCENES)}")
    sig = inspect.signature(SCENES[name])
    return {k: p.default for k, p in sig.parameters.items()}


def make_scene(name: str, **options) -> Rig:
    """Build a named scene.

    Parameters
    ----------
    name : str
        One of ``SCENES``.
    **options
        Scene options (see the module docstring and :func:`scene_options`).

    Returns
    -------
    Rig

    Raises
    ------
    SimError
        Unknown scene or option, or an invalid option value.
    """
    known = scene_options(name)
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise SimError(
            f"scene {name!r}: unknown option(s) {', '.join(unknown)}; known: {', '.join(known)}"
        )
    _check_option_types(name, known, options)
    rig = SCENES[name](**options)
    rig.description.setdefault("scene", name)
    rig.description.setdefault("options", {k: v for k, v in options.items() if _jsonable(v)})
    return rig


#: Options that count pixels or sizes: integers (an integral float such as 320.0 is accepted).
_INTEGER_OPTIONS = ("width_px", "height_px", "window_px")
_UNIT_SUFFIXES = ("_m", "_deg", "_px", "_s")


def _is_number(v: object) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def _check_option_types(name: str, known: dict[str, object], options: dict) -> None:
    """One clear :class:`SimError` for an option of the wrong type (text for a number...)."""
    for key, value in options.items():
        default = known[key]
        if key in ("sensor", "sensor_left", "sensor_right"):
            continue  # SensorModel.from_options checks these
        if key == "rng":
            ok = (
                value is None
                or isinstance(value, np.random.Generator)
                or (isinstance(value, int | np.integer) and not isinstance(value, bool))
            )
            if not ok:
                raise SimError(
                    f"scene {name!r}: option rng must be None, an int seed or a "
                    f"numpy.random.Generator, got {value!r}"
                )
            continue
        if value is None and default is None:
            continue
        numeric = _is_number(default) or key.endswith(_UNIT_SUFFIXES)
        if numeric:
            if not _is_number(value):
                raise SimError(f"scene {name!r}: option {key} must be a number, got {value!r}")
            if key in _INTEGER_OPTIONS and not float(value).is_integer():
                raise SimError(f"scene {name!r}: option {key} must be an integer, got {value!r}")
        elif isinstance(default, str) and not isinstance(value, str):
            raise SimError(f"scene {name!r}: option {key} must be a string, got {value!r}")


def _jsonable(v) -> bool:
    return isinstance(v, (int, float, str, bool)) or v is None
