"""Build the bundled vergence dataset ``datasets/vergence/`` from real images via fuzzytune.sim.

Deterministic (fixed seeds, no clock in the output): running it twice on one machine gives
byte-identical files. The rendered frames go through OpenCV's warps, whose rounding depends on
the CPU's SIMD path, so another machine may render a few pixels differently; the logged
measurements do not depend on the machine: they are computed from the stored frames by
fuzzytune's own float64 code (``fuzzytune.vision``), so on any machine the stored frames
reproduce them to round-off. Usage::

    .venv/bin/python datasets/build_dataset.py             # rebuild datasets/vergence
    .venv/bin/python datasets/build_dataset.py --out DIR   # somewhere else
    .venv/bin/python datasets/build_dataset.py --remeasure # keep the frames, re-measure the
                                                           # logged columns from them

What it makes (see datasets/README.md): eight distinct binocular HEADS (focal lengths 150 to
2000 px, baselines 0.06 to 0.30 m, images 160x120 to 1280x960, left and right cameras with
different intrinsics, unmodelled faults: vertical offset, roll, gain/gamma, noise). Each head
looks at the paper's scene types (a person, objects, "infinity"), a target framed by a near
occluder, or is a real stereo pair. One SWEEP recording per (head, scene): the head verges
from 0 to the head's ``theta_max_deg`` in steps of ``step_px`` pixels of disparity (per head,
so a 2000 px head is sampled as finely in pixels as a 150 px one); and a few closed-loop RUN
recordings driven by the reference-[5]-style hill climb below. The split is BY HEAD
(``HEADS[...].split``): tuning on ``train`` never sees a test head.

Every frame stores only what a controller needs: the left camera's central window and a
horizontal search strip of the right camera (rows of the right central window, +- the head's
search range ``max_disparity_px = ceil(f tan(2 theta_max) + 4)`` around the zero-disparity
position), both in full-image pixel coordinates described by the metadata. Only those two
rectangles are rendered (``Rig.render_region``); ``zncc``, ``zncc_raw``, ``disparity_px`` and
the match flags are measured with fuzzytune.vision on full-size images holding them (zero
elsewhere), so the stored frames reproduce every logged number exactly.
"""

from __future__ import annotations

import argparse
import logging
import math
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fuzzytune.observation import HeadGeometry, strip_region_px
from fuzzytune.recordings.catalog import open_dataset, write_manifest
from fuzzytune.recordings.format import RecordingWriter
from fuzzytune.sim.scenes import make_scene
from fuzzytune.sim.servo import Servo, ServoConfig
from fuzzytune.vision.depth import depth_from_angle_m
from fuzzytune.vision.disparity import central_disparity
from fuzzytune.vision.zncc import central_window, window_origin, zncc

log = logging.getLogger("build_dataset")

HERE = Path(__file__).resolve().parent
OUT = HERE / "vergence"
SEED = 20_261_218
FRAME_PERIOD_S = 0.04
WINDOW_PX = 32
PNG_LEVEL = 9
SIZE_LIMIT_MB = 30.0
#: Extra columns of the search range beyond f tan(2 theta_max): the sub-pixel fit needs a
#: neighbour on each side of the extreme disparity (the observation module's margin).
SEARCH_MARGIN_PX = 4
#: Rows and columns stored around the right strip beyond what the search reads (see
#: :func:`strip_region`).
STRIP_MARGIN_PX = 1

#: The paper-like head's sensors: noise, a photometric mismatch, blur, 0.6 px vertical
#: misalignment and +-0.15 deg roll (the pairs are not perfectly rectified).
SENSOR_LEFT = {
    "noise_std": 2.0,
    "gain": 1.0,
    "offset": 0.0,
    "gamma": 1.0,
    "blur_sigma_px": 0.6,
    "vertical_shift_px": 0.3,
    "roll_deg": 0.15,
}
SENSOR_RIGHT = {
    "noise_std": 2.0,
    "gain": 0.92,
    "offset": 6.0,
    "gamma": 1.05,
    "blur_sigma_px": 0.7,
    "vertical_shift_px": -0.3,
    "roll_deg": -0.15,
}

SOURCES = {
    "planar": (
        "textures from scikit-image's bundled data (skimage.data: astronaut, coffee, brick, "
        "grass, gravel, camera, coins, rocket, chelsea); scikit-image BSD-3-Clause, image "
        "terms in datasets/README.md"
    ),
    "motorcycle": (
        "Middlebury 2014 stereo 'Motorcycle' (Scharstein et al., GCPR 2014) as bundled by "
        "skimage.data.stereo_motorcycle; see datasets/README.md for its terms"
    ),
    "oakd": "stereodemo 0.7 OAK-D sample pairs (MIT), vendored in datasets/sources/oak-d",
}

EXPERIMENTS = {
    "person": "person",
    "objects": "objects",
    "infinity": "infinity",
    "occluder": "person",
    "depth-edge": "objects",
    "motorcycle": "objects",
    "oakd-selfie": "person",
    "oakd-toy": "objects",
    "oakd-desk": "objects",
}


@dataclass(frozen=True)
class Scene:
    """One scene seen by a head: the sim scene, its options and a description."""

    sim_scene: str
    description: str
    options: dict = field(default_factory=dict)
    label: str = ""

    @property
    def name(self) -> str:
        return self.label or self.sim_scene


@dataclass(frozen=True)
class Head:
    """One binocular head of the dataset.

    ``camera`` holds the planar scenes' head options (``width_px, height_px, f_px`` and
    optionally ``fy_px, cx_px, cy_px, camera_right``); real pairs bring their own calibration
    (``camera`` empty). ``step_px``: pixels of disparity per sweep row (the sweep's angle step
    is ``atan(step_px / (2 f))``). ``theta_max_deg``: the head's vergence range, which also
    fixes the search range.
    """

    name: str
    split: str
    description: str
    baseline_m: float
    theta_max_deg: float
    step_px: float
    scenes: tuple[Scene, ...]
    camera: dict = field(default_factory=dict)
    sensor_left: dict = field(default_factory=dict)
    sensor_right: dict = field(default_factory=dict)
    downsample: int = 1
    source: str = "planar"


def _sensor(noise, gain=1.0, offset=0.0, gamma=1.0, blur=0.6, shift=0.0, roll=0.0) -> dict:
    return {
        "noise_std": noise,
        "gain": gain,
        "offset": offset,
        "gamma": gamma,
        "blur_sigma_px": blur,
        "vertical_shift_px": shift,
        "roll_deg": roll,
    }


HEADS: tuple[Head, ...] = (
    # ---------------------------------------------------------------- train heads
    Head(
        "webcam-160",
        "train",
        "160x120 webcam pair, f 150 px, 6 cm baseline, right camera 1.5 % longer focal length",
        baseline_m=0.06,
        theta_max_deg=10.0,
        step_px=1.5,
        camera={
            "width_px": 160,
            "height_px": 120,
            "f_px": 150.0,
            "camera_right": {"f_px": 152.0, "fy_px": 151.0, "cx_px": 80.5, "cy_px": 59.0},
        },
        sensor_left=_sensor(3.0, blur=0.5),
        sensor_right=_sensor(3.0, gain=1.08, offset=-4.0, gamma=0.95, blur=0.6, shift=0.4),
        scenes=(
            Scene("person", "astronaut picture 0.4 m ahead, brick wall 5 m", {"distance_m": 0.4}),
            Scene("objects", "three boxes, the axial one at 0.3 m", {"distance_m": 0.3}),
            Scene("infinity", "cluttered far scene, nothing near the axis", {"far_m": 1000.0}),
            Scene("occluder", "person at 0.5 m through a frame at 0.375 m", {"distance_m": 0.5}),
        ),
    ),
    Head(
        "paper-320",
        "train",
        "320x240, f 320 px, 12 cm baseline: like the paper's head",
        baseline_m=0.12,
        theta_max_deg=12.0,
        step_px=2.0,
        camera={"width_px": 320, "height_px": 240, "f_px": 320.0},
        sensor_left=SENSOR_LEFT,
        sensor_right=SENSOR_RIGHT,
        scenes=(
            Scene("person", "astronaut picture 0.8 m ahead, brick wall 5 m", {"distance_m": 0.8}),
            Scene("objects", "three boxes, the axial one at 0.6 m", {"distance_m": 0.6}),
            Scene("infinity", "cluttered far scene, nothing near the axis", {"far_m": 1000.0}),
            Scene("occluder", "person at 1 m through a frame at 0.75 m", {"distance_m": 1.0}),
            Scene(
                "depth-edge",
                "a near plane's edge across the window at 0.8 m, wall at 2 m: two targets",
                {"near_m": 0.8, "far_m": 2.0},
            ),
        ),
    ),
    Head(
        "oakd-320",
        "train",
        "real OAK-D pairs downsampled to 320x240, f 226 px, 7.5 cm baseline",
        baseline_m=0.075,
        theta_max_deg=8.0,
        step_px=1.5,
        sensor_left=_sensor(1.5, blur=0.5, shift=0.2, roll=0.1),
        sensor_right=_sensor(1.5, gain=0.95, offset=3.0, gamma=1.03, blur=0.5, shift=-0.2),
        downsample=2,
        source="oakd",
        scenes=(
            Scene("oakd-selfie", "real OAK-D pair: a person about 0.7 m away (estimated)"),
            Scene("oakd-toy", "real OAK-D pair: a toy on a table (estimated)"),
            Scene("oakd-desk", "real OAK-D pair: a desk (estimated)"),
        ),
    ),
    Head(
        "tele-960",
        "train",
        "960x720, f 1400 px, 25 cm baseline, right principal point 5 px off",
        baseline_m=0.25,
        theta_max_deg=5.0,
        step_px=4.0,
        camera={
            "width_px": 960,
            "height_px": 720,
            "f_px": 1400.0,
            "fy_px": 1404.0,
            "camera_right": {"f_px": 1392.0, "fy_px": 1395.0, "cx_px": 484.5, "cy_px": 361.0},
        },
        sensor_left=_sensor(1.5, blur=0.7),
        sensor_right=_sensor(1.5, gain=0.9, offset=5.0, gamma=1.08, blur=0.8, shift=0.5),
        scenes=(
            Scene("person", "astronaut picture 2.5 m ahead, brick wall 5 m", {"distance_m": 2.5}),
            Scene("objects", "three boxes, the axial one at 2 m", {"distance_m": 2.0}),
            Scene("infinity", "cluttered far scene, nothing near the axis", {"far_m": 1000.0}),
            Scene("occluder", "person at 3 m through a frame at 2.25 m", {"distance_m": 3.0}),
        ),
    ),
    # ---------------------------------------------------------------- test heads
    Head(
        "wide-320",
        "test",
        "320x240, f 200 px, 30 cm baseline; right camera 1 px lower and rolled 0.3 deg",
        baseline_m=0.30,
        theta_max_deg=14.0,
        step_px=1.5,
        camera={
            "width_px": 320,
            "height_px": 240,
            "f_px": 200.0,
            "camera_right": {"f_px": 203.0, "cx_px": 161.0, "cy_px": 119.0},
        },
        sensor_left=_sensor(2.0, blur=0.5),
        sensor_right=_sensor(2.5, gain=0.85, offset=10.0, gamma=1.1, blur=0.7, shift=1.0, roll=0.3),
        scenes=(
            Scene("person", "astronaut picture 1.5 m ahead, brick wall 5 m", {"distance_m": 1.5}),
            Scene("objects", "three boxes, the axial one at 1 m", {"distance_m": 1.0}),
            Scene("infinity", "cluttered far scene, nothing near the axis", {"far_m": 1000.0}),
            Scene("occluder", "person at 2 m through a frame at 1.5 m", {"distance_m": 2.0}),
        ),
    ),
    Head(
        "mismatched-640",
        "test",
        "640x480, f 600/580 px, fy 610/585 px, principal points 6 px apart, 9 cm baseline",
        baseline_m=0.09,
        theta_max_deg=7.0,
        step_px=2.0,
        camera={
            "width_px": 640,
            "height_px": 480,
            "f_px": 600.0,
            "fy_px": 610.0,
            "cx_px": 322.0,
            "cy_px": 238.0,
            "camera_right": {"f_px": 580.0, "fy_px": 585.0, "cx_px": 316.0, "cy_px": 241.0},
        },
        sensor_left=_sensor(2.0, gamma=0.9, blur=0.6, roll=-0.2),
        sensor_right=_sensor(2.0, gain=1.1, offset=-8.0, gamma=1.15, blur=0.9, shift=-0.5),
        scenes=(
            Scene("person", "astronaut picture 0.9 m ahead, brick wall 5 m", {"distance_m": 0.9}),
            Scene("objects", "three boxes, the axial one at 0.6 m", {"distance_m": 0.6}),
            Scene("infinity", "cluttered far scene, nothing near the axis", {"far_m": 1000.0}),
            Scene("occluder", "person at 1.2 m through a frame at 0.9 m", {"distance_m": 1.2}),
        ),
    ),
    Head(
        "motorcycle-741",
        "test",
        "real Middlebury Motorcycle pair at 741x500, f 995 px, 19.3 cm baseline",
        baseline_m=0.193001,
        theta_max_deg=5.0,
        step_px=3.0,
        sensor_left=_sensor(2.0, blur=0.6, shift=0.3, roll=0.1),
        sensor_right=_sensor(2.0, gain=0.93, offset=4.0, gamma=1.05, blur=0.7, shift=-0.3),
        source="motorcycle",
        scenes=(Scene("motorcycle", "real Middlebury pair: a motorcycle (true disparity)"),),
    ),
    Head(
        "hd-1280",
        "test",
        "1280x960, f 2000 px, 30 cm baseline, right camera f 1985 px and 4 px off-centre",
        baseline_m=0.30,
        theta_max_deg=5.0,
        step_px=5.0,
        camera={
            "width_px": 1280,
            "height_px": 960,
            "f_px": 2000.0,
            "fy_px": 2006.0,
            "camera_right": {"f_px": 1985.0, "fy_px": 1990.0, "cx_px": 643.5, "cy_px": 477.5},
        },
        sensor_left=_sensor(1.0, blur=0.8),
        sensor_right=_sensor(1.0, gain=0.95, offset=4.0, gamma=1.05, blur=0.9, shift=0.3),
        scenes=(
            Scene("person", "astronaut picture 3 m ahead, brick wall 6 m", {"distance_m": 3.0}),
            Scene("objects", "three boxes, the axial one at 2.5 m", {"distance_m": 2.5}),
            Scene("infinity", "cluttered far scene, nothing near the axis", {"far_m": 1000.0}),
            Scene("occluder", "person at 4 m through a frame at 3 m", {"distance_m": 4.0}),
        ),
    ),
)

#: Closed-loop runs: (head, scene, start angle in degrees).
RUNS: tuple[tuple[str, str, float], ...] = (
    ("paper-320", "person", 0.0),
    ("paper-320", "objects", 2.0),
    ("webcam-160", "objects", 1.0),
    ("tele-960", "person", 1.0),
    ("wide-320", "person", 2.0),
    ("hd-1280", "person", 1.0),
)


# ------------------------------------------------------------------------ geometry


def focal_px(head_rig) -> float:
    """The larger focal length of the two cameras (sets the angle step and the search)."""
    return max(head_rig.camera_left.f_px, head_rig.camera_right.f_px)


def search_range_px(f_px: float, theta_max_deg: float) -> int:
    """Disparity search range of a head: the largest residual over its angle range.

    Any start in ``[0, theta_max]`` and any target in it differ by at most ``theta_max`` per
    camera, an angular disparity of ``2 theta_max``: ``f tan(2 theta_max)`` pixels.
    """
    d = f_px * math.tan(math.radians(2.0 * theta_max_deg))
    return int(math.ceil(d + SEARCH_MARGIN_PX))


def strip_region(rig, size_px: int, max_disparity_px: int) -> tuple[int, int, int, int]:
    """Right-image rectangle holding every column ``central_disparity`` reads and the window.

    Mirrors the range computation of :func:`fuzzytune.vision.disparity.central_disparity`,
    plus ``STRIP_MARGIN_PX`` on every side: a search that resamples the right strip to the
    left camera's scale and rows (different ``f``/``fy``, principal points a fraction of a
    pixel apart, as :mod:`fuzzytune.observation` does) reads a pixel or two beyond it.
    """
    cl, cr = rig.camera_left, rig.camera_right
    x0, y0, w, h = window_origin(cl.cx_px, cl.cy_px, size_px)
    yr0 = y0 + int(np.round(cr.cy_px - cl.cy_px))
    xz = cr.cx_px + (x0 + (w - 1) / 2.0 - cl.cx_px)
    s0 = int(np.floor(xz - max_disparity_px - (w - 1) / 2.0)) - 1
    s1 = int(np.ceil(xz + max_disparity_px + (w - 1) / 2.0)) + 2
    rx0, ry0, rw, rh = window_origin(cr.cx_px, cr.cy_px, size_px)
    s0, s1 = min(s0, rx0) - STRIP_MARGIN_PX, max(s1, rx0 + rw) + STRIP_MARGIN_PX
    top = min(yr0, ry0) - STRIP_MARGIN_PX
    bottom = max(yr0 + h, ry0 + rh) + STRIP_MARGIN_PX
    s0, s1 = max(0, s0), min(cr.width_px, s1)
    top, bottom = max(0, top), min(cr.height_px, bottom)
    return s0, top, s1 - s0, bottom - top


def observed_region(rig, theta_max_deg: float) -> tuple[int, int, int, int]:
    """The right-image rectangle :func:`fuzzytune.observation.observe` reads on this head
    (:func:`fuzzytune.observation.strip_region_px`): stored, the replay measures the
    calibrated match features exactly as the head loop does."""
    cams = {
        side: {**c.to_dict(), "fy_px": c.fy_px}
        for side, c in (("left", rig.camera_left), ("right", rig.camera_right))
    }
    meta = {
        "head": {
            "baseline_m": rig.baseline_m,
            "theta_min_deg": 0.0,
            "theta_max_deg": theta_max_deg,
            "cameras": cams,
        }
    }
    return strip_region_px(HeadGeometry.from_meta(meta), window_px=WINDOW_PX)


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]):
    x0, y0 = min(a[0], b[0]), min(a[1], b[1])
    x1, y1 = max(a[0] + a[2], b[0] + b[2]), max(a[1] + a[3], b[1] + b[3])
    return x0, y0, x1 - x0, y1 - y0


def measure(rig, left: np.ndarray, right: np.ndarray, max_disparity_px: int) -> dict:
    """ZNCC of the central windows and the central disparity, from full-size images."""
    cl, cr = rig.camera_left, rig.camera_right
    z = zncc(
        central_window(left, cl.cx_px, cl.cy_px, WINDOW_PX),
        central_window(right, cr.cx_px, cr.cy_px, WINDOW_PX),
    )
    d = central_disparity(
        left,
        right,
        cx_left_px=cl.cx_px,
        cy_left_px=cl.cy_px,
        cx_right_px=cr.cx_px,
        cy_right_px=cr.cy_px,
        window_px=WINDOW_PX,
        max_disparity_px=max_disparity_px,
    )
    return {
        "zncc": float(z.index),
        "zncc_raw": float(z.r),
        "textureless": int(bool(z.textureless)),
        "disparity_px": float(d.disparity_px),
        "disparity_score": float(d.score),
        "disparity_second_score": float(d.second_score),
        "disparity_ambiguous": int(bool(d.ambiguous)),
        "disparity_at_limit": int(bool(d.at_limit)),
    }


def paste(shape: tuple[int, int], part: np.ndarray, region: tuple[int, int, int, int]):
    x0, y0, w, h = region
    out = np.zeros(shape, dtype=part.dtype)
    out[y0 : y0 + h, x0 : x0 + w] = part
    return out


# ------------------------------------------------------------------------ recordings


class HeadScene:
    """A head looking at one scene: the rig, its regions, search range and sweep grid."""

    def __init__(self, head: Head, scene: Scene, seed: int) -> None:
        self.head, self.scene = head, scene
        sl = {**head.sensor_left, "downsample": head.downsample}
        sr = {**head.sensor_right, "downsample": head.downsample}
        opts = dict(scene.options)
        if head.source == "planar":
            opts.update(head.camera)
            opts["baseline_m"] = head.baseline_m
        self.rig = make_scene(
            scene.sim_scene,
            sensor_left=sl,
            sensor_right=sr,
            window_px=WINDOW_PX,
            rng=seed,
            **opts,
        )
        self.options = opts
        f = focal_px(self.rig)
        self.max_disparity_px = search_range_px(f, head.theta_max_deg)
        self.step_deg = math.degrees(math.atan(head.step_px / (2.0 * f)))
        cl = self.rig.camera_left
        self.regions = {
            "left": window_origin(cl.cx_px, cl.cy_px, WINDOW_PX),
            "right": _union(
                strip_region(self.rig, WINDOW_PX, self.max_disparity_px),
                observed_region(self.rig, head.theta_max_deg),
            ),
        }
        self.name = f"{head.name}-{scene.name}"

    def observe(self, theta_left_deg: float, theta_right_deg: float):
        """Render the two stored rectangles and measure on full-size images holding them."""
        rig = self.rig
        lp = rig.render_region("left", theta_left_deg, self.regions["left"])
        rp = rig.render_region("right", theta_right_deg, self.regions["right"])
        cl, cr = rig.camera_left, rig.camera_right
        left = paste((cl.height_px, cl.width_px), lp, self.regions["left"])
        right = paste((cr.height_px, cr.width_px), rp, self.regions["right"])
        return lp, rp, measure(rig, left, right, self.max_disparity_px)

    def metadata(self, kind: str, extra: dict | None = None) -> dict:
        rig, head, scene = self.rig, self.head, self.scene
        gt, support = rig.ground_truth_for_window(WINDOW_PX)
        depths = [depth_from_angle_m(g, rig.baseline_m) for g in gt]
        cams = {
            side: {
                "f_px": c.f_px,
                "fy_px": c.fy_px,
                "cx_px": c.cx_px,
                "cy_px": c.cy_px,
                "width_px": c.width_px,
                "height_px": c.height_px,
            }
            for side, c in (("left", rig.camera_left), ("right", rig.camera_right))
        }
        frames = {"pixel_format": "gray8"}
        for side, content in (("left", "window"), ("right", "strip")):
            x0, y0, w, h = self.regions[side]
            frames[side] = {
                "content": content,
                "x0_px": x0,
                "y0_px": y0,
                "width_px": w,
                "height_px": h,
            }
        meta = {
            "kind": kind,
            "generator": "datasets/build_dataset.py",
            "head": {
                "name": head.name,
                "description": head.description,
                "baseline_m": rig.baseline_m,
                "theta_min_deg": 0.0,
                "theta_max_deg": head.theta_max_deg,
                "cameras": cams,
            },
            "scene": {
                "name": self.name,
                "head": head.name,
                "experiment": EXPERIMENTS[scene.sim_scene],
                "description": scene.description,
                "sim_scene": scene.sim_scene,
                "options": {k: v for k, v in scene.options.items()},
                "source": SOURCES[head.source],
                "sim": rig.description,
            },
            "ground_truth": {
                "theta_deg": [float(g) for g in gt],
                "depth_m": [float(d) for d in depths],
                "support": [float(s) for s in support],
                "window_px": WINDOW_PX,
                "method": str(rig.description.get("ground_truth", "")),
            },
            "frames": frames,
            "zncc": {"window_px": WINDOW_PX, "index": "(1 + r) / 2, central windows"},
            "disparity": {
                "window_px": WINDOW_PX,
                "max_disparity_px": self.max_disparity_px,
                "range": "ceil(f tan(2 theta_max_deg) + 4), f the larger focal length",
                "method": "fuzzytune.vision.disparity.central_disparity on the full images",
            },
        }
        if extra:
            meta.update(extra)
        return meta


EXTRA_COLUMNS = (
    "textureless",
    "disparity_px",
    "disparity_score",
    "disparity_second_score",
    "disparity_ambiguous",
    "disparity_at_limit",
    "gt_theta_deg",
    "gt_depth_m",
)


def write_row(w, hs: HeadScene, obs, enc_deg, k: int, t: float, cmd, applied, clipped):
    """Write one row: the observation ``obs``, encoder angles ``enc_deg`` (left, right) and
    the step decided from it."""
    lp, rp, m = obs
    theta_l, theta_r = enc_deg
    rig = hs.rig
    gt = rig.ground_truth_deg
    row = {
        "step": k,
        "time_s": t,
        "theta_left_deg": theta_l,
        "theta_right_deg": theta_r,
        "command_step_deg": cmd,
        "applied_step_deg": applied,
        "clipped": clipped,
        "depth_m": depth_from_angle_m(0.5 * (theta_l + theta_r), rig.baseline_m),
        "gt_theta_deg": gt[0] if gt else None,
        "gt_depth_m": depth_from_angle_m(gt[0], rig.baseline_m) if gt else None,
        **m,
    }
    w.write_step(row, left=lp, right=rp)


def servo_config(head: Head, f_px: float) -> ServoConfig:
    """The head's servo: encoders of a quarter pixel of disparity, 60 deg/s, 25 frames/s."""
    res = round(math.degrees(math.atan(0.25 / (2.0 * f_px))), 5)
    return ServoConfig(
        theta_min_deg=0.0,
        theta_max_deg=head.theta_max_deg,
        max_step_deg=22.5,
        encoder_resolution_deg=res,
        encoder_noise_deg=0.5 * res,
        lag_tau_s=0.0,
        speed_deg_per_s=60.0,
        settle_s=0.01,
        frame_period_s=FRAME_PERIOD_S,
        on_limit="clip",
    )


def build_sweep(out: Path, hs: HeadScene) -> str:
    name = f"sweep-{hs.name}"
    head = hs.head
    n = int(math.floor(head.theta_max_deg / hs.step_deg + 1e-9)) + 1
    dt = FRAME_PERIOD_S + hs.step_deg / 60.0 + 0.01
    extra = {
        "sweep": {
            "step_deg": hs.step_deg,
            "step_px": head.step_px,
            "period_s": dt,
            "encoders": "exact (the sweep grid)",
        }
    }
    meta = hs.metadata("sweep", extra)
    with RecordingWriter(
        out / name, meta, extra_columns=EXTRA_COLUMNS, compress_level=PNG_LEVEL
    ) as w:
        for k in range(n):
            theta = round(k * hs.step_deg, 10)
            last = k == n - 1
            cmd = None if last else -hs.step_deg
            obs = hs.observe(theta, theta)
            write_row(w, hs, obs, (theta, theta), k, k * dt, cmd, cmd, False)
    log.info(
        "%s: %d steps of %.4f deg, search +-%d px, ground truth %s",
        name,
        n,
        hs.step_deg,
        hs.max_disparity_px,
        tuple(round(g, 3) for g in hs.rig.ground_truth_deg),
    )
    return name


#: Hill climb after reference [5] of the paper: compare the correlation with the previous one;
#: if it dropped, reverse and halve the step. It stops below half a pixel of disparity.
HILL_START_STEP_DEG = 1.0
HILL_MAX_STEPS = 40


def build_run(out: Path, hs: HeadScene, start_deg: float, seed: int, index: int) -> str:
    """A closed-loop episode: the hill climb drives the simulated servo from ``start_deg``."""
    f = focal_px(hs.rig)
    servo_cfg = servo_config(hs.head, f)
    servo = Servo(servo_cfg, theta_deg=start_deg, rng=seed + 7)
    min_step = math.degrees(math.atan(0.5 / (2.0 * f)))
    name = f"run-{hs.name}-{index}"
    controller = {
        "name": "hill-climb-ref5",
        "description": "reverse and halve the step when the ZNCC index drops (paper ref. [5])",
        "start_deg": start_deg,
        "start_step_deg": HILL_START_STEP_DEG,
        "min_step_deg": min_step,
        "max_steps": HILL_MAX_STEPS,
    }
    extra = {"controller": controller, "servo": servo_cfg.to_dict()}
    meta = hs.metadata("run", extra)
    direction = -1.0  # minus = verge
    step = HILL_START_STEP_DEG
    prev = None
    enc = servo.read_encoders()
    t = servo.time_s
    with RecordingWriter(
        out / name, meta, extra_columns=EXTRA_COLUMNS, compress_level=PNG_LEVEL
    ) as w:
        for k in range(HILL_MAX_STEPS):
            true_l, true_r = servo.true_deg
            obs = hs.observe(true_l, true_r)
            z = obs[2]["zncc"]
            if prev is not None and z < prev:
                direction, step = -direction, 0.5 * step
            done = step < min_step or k == HILL_MAX_STEPS - 1
            if done:
                write_row(w, hs, obs, enc, k, t, None, None, False)
                break
            cmd = direction * step
            moved = servo.step(cmd)
            write_row(w, hs, obs, enc, k, t, cmd, moved.applied_step_deg, moved.clipped)
            prev = z
            enc = (moved.theta_left_deg, moved.theta_right_deg)
            t = moved.time_s
    log.info(
        "%s: start %.2f deg -> end %.3f deg (ground truth %s)",
        name,
        start_deg,
        servo.true_deg[0],
        hs.rig.ground_truth_deg,
    )
    return name


def build(out: Path) -> None:
    if out.exists():
        if not (out / "manifest.json").exists() and any(out.iterdir()):
            raise SystemExit(
                f"{out} exists and is not a dataset built by this script; not removing it"
            )
        shutil.rmtree(out)
    out.mkdir(parents=True)
    split: dict[str, str] = {}
    heads = {h.name: h for h in HEADS}
    seed = SEED
    made: dict[tuple[str, str], HeadScene] = {}
    for head in HEADS:
        for scene in head.scenes:
            hs = HeadScene(head, scene, seed)
            seed += 1
            made[(head.name, scene.name)] = hs
            split[build_sweep(out, hs)] = head.split
    for j, (head_name, scene_name, start) in enumerate(RUNS):
        head = heads[head_name]
        scene = next(s for s in head.scenes if s.name == scene_name)
        hs = HeadScene(head, scene, SEED + 1000 + j)
        index = sum(1 for h, s, _ in RUNS[:j] if (h, s) == (head_name, scene_name))
        split[build_run(out, hs, start, SEED + 1000 + j, index)] = head.split
    comment = (
        "Train/test split of the bundled vergence dataset (written by datasets/build_dataset.py).\n"
        "Split by HEAD: every recording of a head shares its split, so tuning on train never\n"
        "sees a test head (its focal length, baseline, image size or faults). [heads] is the\n"
        "split; [split] lists the recordings it puts on each side."
    )
    write_manifest(
        out,
        split,
        heads={h.name: h.split for h in HEADS},
        description="fuzzytune bundled vergence dataset: 8 heads (see datasets/README.md)",
        split_comment=comment,
    )
    ds = open_dataset(out, verify=True)
    total = sum(p.stat().st_size for p in HERE.rglob("*") if p.is_file())
    log.info(
        "%d recordings (%d train) of %d heads, datasets/ holds %.1f MB",
        len(ds),
        len(ds.names("train")),
        len(ds.heads()),
        total / 1e6,
    )
    if total > SIZE_LIMIT_MB * 1e6:
        raise SystemExit(f"datasets/ is {total / 1e6:.1f} MB, over the {SIZE_LIMIT_MB} MB budget")


#: The logged columns :func:`measure` computes from the frames, and how each is written.
MEASURED_COLUMNS = {
    "zncc": float,
    "zncc_raw": float,
    "textureless": int,
    "disparity_px": float,
    "disparity_score": float,
    "disparity_second_score": float,
    "disparity_ambiguous": int,
    "disparity_at_limit": int,
}


def remeasure(root: Path) -> int:
    """Re-measure the logged columns of every recording under ``root`` from its stored frames.

    The frames, the commands and every other column stay as they are; ``steps.csv`` files and
    the manifest are rewritten where a measured value changed (e.g. after a change to
    :mod:`fuzzytune.vision`). Returns the number of recordings rewritten.
    """
    import csv

    from fuzzytune.recordings.catalog import SPLIT_FILE

    ds = open_dataset(root)
    changed = 0
    for name in ds.names():
        rec = ds.open(name)
        dmax = int(rec.meta["disparity"]["max_disparity_px"])
        path = ds[name].path / "steps.csv"
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        header, body = rows[0], rows[1:]
        cols = {c: header.index(c) for c in MEASURED_COLUMNS if c in header}
        rig = _RecordedRig(rec)
        for i, row in enumerate(body):
            left, right = rec.frame(i, full=True)
            if left is None or right is None:
                continue
            got = measure(rig, left, right, dmax)
            for c, j in cols.items():
                row[j] = repr(float(got[c])) if MEASURED_COLUMNS[c] is float else str(got[c])
        text = "".join(",".join(_csv_cell(v) for v in r) + "\n" for r in [header, *body])
        if text != path.read_text():
            path.write_text(text)
            changed += 1
    if changed:
        split_text = (root / SPLIT_FILE).read_text()
        comment = "\n".join(line[2:] for line in split_text.splitlines() if line.startswith("# "))
        write_manifest(
            root,
            {e.name: e.split for e in ds},
            heads=ds.split_by_head or None,
            description=str(ds.manifest.get("description", "")),
            split_comment=comment,
        )
    return changed


def _csv_cell(value: str) -> str:
    return f'"{value}"' if any(ch in value for ch in ',"\n') else value


class _RecordedRig:
    """What :func:`measure` reads of a rig, from a recording's metadata."""

    def __init__(self, rec) -> None:
        self.camera_left = rec.camera_left
        self.camera_right = rec.camera_right


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=OUT, help="output folder (default: %(default)s)"
    )
    parser.add_argument(
        "--remeasure",
        action="store_true",
        help="keep the frames of the dataset in --out; re-measure its logged columns from them",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.remeasure:
        log.info("%s: %d recordings re-measured", args.out, remeasure(args.out))
        return 0
    build(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
