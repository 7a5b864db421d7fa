"""Build the bundled vergence dataset ``datasets/vergence/`` from real images via fuzzytune.sim.

Deterministic (fixed seeds, no clock in the output): running it twice gives byte-identical
files. Usage::

    .venv/bin/python datasets/build_dataset.py            # rebuild datasets/vergence
    .venv/bin/python datasets/build_dataset.py --out DIR  # somewhere else

What it makes (see datasets/README.md): one SWEEP recording per scene (the head verges from
0 to THETA_MAX_DEG in SWEEP_STEP_DEG steps over a static scene) and a few closed-loop RUN
recordings driven by the reference-[5]-style hill climb below, for the paper's three
experiments: (1) a person at a fixed position at several distances, (2) objects near the
cyclopean axis, (3) "infinity" (no near target: the head should end parallel). Sensor noise,
photometric differences, blur, vertical misalignment and roll are on.

Every frame stores only what a controller needs: the left camera's central window and a
horizontal search strip of the right camera (rows of the right central window, +-
MAX_DISPARITY_PX columns around the zero-disparity position), both in full-image pixel
coordinates described by the metadata. ``zncc``, ``zncc_raw``, ``depth_m``, ``disparity_px``
are computed at record time with fuzzytune.vision on the full rendered images, and the script
checks, row by row, that the stored window and strip reproduce them exactly.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
SEED = 20_261_213
THETA_MAX_DEG = 12.0
SWEEP_STEP_DEG = 0.1
FRAME_PERIOD_S = 0.04
WINDOW_PX = 32
MAX_DISPARITY_PX = 160
PNG_LEVEL = 9
#: Servo of the runs (fuzzytune.sim.servo): 0.01 deg encoders with noise, 60 deg/s, 25 fps.
SERVO = ServoConfig(
    theta_min_deg=0.0,
    theta_max_deg=THETA_MAX_DEG,
    max_step_deg=22.5,
    encoder_resolution_deg=0.01,
    encoder_noise_deg=0.005,
    lag_tau_s=0.0,
    speed_deg_per_s=60.0,
    settle_s=0.01,
    frame_period_s=FRAME_PERIOD_S,
    on_limit="clip",
)
#: Time between sweep rows: one frame plus moving SWEEP_STEP_DEG, as the servo would take.
SWEEP_DT_S = FRAME_PERIOD_S + SWEEP_STEP_DEG / SERVO.speed_deg_per_s + SERVO.settle_s
SIZE_LIMIT_MB = 30.0

#: Per-camera sensors: noise, a photometric mismatch, blur, 0.6 px vertical misalignment, roll.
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


@dataclass(frozen=True)
class Scene:
    """One scene of the dataset: a sim scene with options, its experiment and split."""

    name: str
    sim_scene: str
    experiment: str
    split: str
    description: str
    options: dict = field(default_factory=dict)
    downsample: int = 1
    source: str = "planar"


SCENES: tuple[Scene, ...] = (
    # experiment 1: a person at a fixed position, several distances
    Scene(
        "person-0.5m",
        "person",
        "person",
        "train",
        "astronaut picture 0.5 m ahead, brick wall 5 m",
        {"distance_m": 0.5},
    ),
    Scene(
        "person-0.8m",
        "person",
        "person",
        "train",
        "astronaut picture 0.8 m ahead, brick wall 5 m",
        {"distance_m": 0.8},
    ),
    Scene(
        "person-1.2m",
        "person",
        "person",
        "test",
        "astronaut picture 1.2 m ahead, brick wall 5 m",
        {"distance_m": 1.2},
    ),
    Scene(
        "person-2m",
        "person",
        "person",
        "train",
        "astronaut picture 2 m ahead, brick wall 5 m",
        {"distance_m": 2.0},
    ),
    Scene(
        "person-3m",
        "person",
        "person",
        "test",
        "astronaut picture 3 m ahead, brick wall 6 m",
        {"distance_m": 3.0, "wall_m": 6.0},
    ),
    Scene(
        "person-0.9m-offaxis",
        "person",
        "person",
        "train",
        "astronaut picture 0.9 m ahead, 5 cm left of the cyclopean axis",
        {"distance_m": 0.9, "lateral_m": -0.05},
    ),
    Scene(
        "oakd-selfie",
        "oakd-selfie",
        "person",
        "train",
        "real OAK-D pair: a person about 0.7 m away (ground truth estimated)",
        downsample=2,
        source="oakd",
    ),
    # experiment 2: objects near the cyclopean axis
    Scene(
        "objects-0.6m",
        "objects",
        "objects",
        "train",
        "three boxes, the axial one at 0.6 m",
        {"distance_m": 0.6},
    ),
    Scene(
        "objects-0.9m",
        "objects",
        "objects",
        "test",
        "three boxes, the axial one at 0.9 m",
        {"distance_m": 0.9},
    ),
    Scene(
        "objects-1.5m",
        "objects",
        "objects",
        "train",
        "three boxes, the axial one at 1.5 m",
        {"distance_m": 1.5},
    ),
    Scene(
        "motorcycle",
        "motorcycle",
        "objects",
        "train",
        "real Middlebury pair: a motorcycle in a workshop (true disparity map)",
        downsample=2,
        source="motorcycle",
    ),
    Scene(
        "oakd-toy",
        "oakd-toy",
        "objects",
        "test",
        "real OAK-D pair: a toy on a table",
        downsample=2,
        source="oakd",
    ),
    Scene(
        "depth-edge",
        "depth-edge",
        "objects",
        "train",
        "a near plane's edge across the central window, a wall behind: two targets",
        {"near_m": 0.8, "far_m": 2.0},
    ),
    # experiment 3: "infinity", no near target
    Scene(
        "infinity",
        "infinity",
        "infinity",
        "train",
        "cluttered far scene, nothing near the cyclopean axis",
        {"far_m": 1000.0},
    ),
    Scene(
        "infinity-b",
        "infinity",
        "infinity",
        "test",
        "the same clutter seen by a wider head (baseline 0.2 m)",
        {"far_m": 1000.0, "baseline_m": 0.2},
    ),
)

#: Closed-loop runs: (scene name, start angle in degrees).
RUNS: tuple[tuple[str, float], ...] = (
    ("person-0.8m", 0.0),
    ("person-0.8m", 3.0),
    ("person-0.8m", 9.0),
    ("person-1.2m", 1.0),
    ("objects-0.6m", 2.0),
    ("objects-0.9m", 8.0),
    ("motorcycle", 6.0),
    ("infinity", 5.0),
    ("infinity-b", 3.0),
)


# ------------------------------------------------------------------------ geometry


def strip_region(rig, size_px: int, max_disparity_px: int) -> tuple[int, int, int, int]:
    """Right-image rectangle holding every column ``central_disparity`` reads and the window.

    Mirrors the range computation of :func:`fuzzytune.vision.disparity.central_disparity`;
    :func:`check_row` verifies on every row that the stored strip reproduces its result.
    """
    cl, cr = rig.camera_left, rig.camera_right
    x0, y0, w, h = window_origin(cl.cx_px, cl.cy_px, size_px)
    yr0 = y0 + int(np.round(cr.cy_px - cl.cy_px))
    xz = cr.cx_px + (x0 + (w - 1) / 2.0 - cl.cx_px)
    s0 = int(np.floor(xz - max_disparity_px - (w - 1) / 2.0)) - 1
    s1 = int(np.ceil(xz + max_disparity_px + (w - 1) / 2.0)) + 2
    rx0, ry0, rw, rh = window_origin(cr.cx_px, cr.cy_px, size_px)
    s0, s1 = min(s0, rx0), max(s1, rx0 + rw)
    top, bottom = min(yr0, ry0), max(yr0 + h, ry0 + rh)
    s0, s1 = max(0, s0), min(cr.width_px, s1)
    return s0, top, s1 - s0, bottom - top


def measure(rig, left: np.ndarray, right: np.ndarray) -> dict:
    """ZNCC of the central windows and the central disparity, from full images."""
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
        max_disparity_px=MAX_DISPARITY_PX,
    )
    return {
        "zncc": float(z.index),
        "zncc_raw": float(z.r),
        "textureless": int(bool(z.textureless)),
        "disparity_px": float(d.disparity_px),
        "disparity_score": float(d.score),
    }


def cut(img: np.ndarray, region: tuple[int, int, int, int]) -> np.ndarray:
    x0, y0, w, h = region
    return np.ascontiguousarray(img[y0 : y0 + h, x0 : x0 + w])


def paste(shape: tuple[int, int], part: np.ndarray, region: tuple[int, int, int, int]):
    x0, y0, w, h = region
    out = np.zeros(shape, dtype=part.dtype)
    out[y0 : y0 + h, x0 : x0 + w] = part
    return out


def check_row(rig, regions, left_part, right_part, m: dict, where: str) -> None:
    """The stored window and strip must reproduce the measurements of the full images."""
    cl, cr = rig.camera_left, rig.camera_right
    left = paste((cl.height_px, cl.width_px), left_part, regions["left"])
    right = paste((cr.height_px, cr.width_px), right_part, regions["right"])
    again = measure(rig, left, right)
    for key, value in m.items():
        if again[key] != value:
            raise SystemExit(f"{where}: {key} from the stored frames {again[key]} != {value}")


# ------------------------------------------------------------------------ recordings


def make_rig(scene: Scene, seed: int):
    sl = {**SENSOR_LEFT, "downsample": scene.downsample}
    sr = {**SENSOR_RIGHT, "downsample": scene.downsample}
    return make_scene(
        scene.sim_scene,
        sensor_left=sl,
        sensor_right=sr,
        window_px=WINDOW_PX,
        rng=seed,
        **scene.options,
    )


def metadata(scene: Scene, rig, kind: str, regions, extra: dict | None = None) -> dict:
    gt, support = rig.ground_truth_for_window(WINDOW_PX)
    depths = [depth_from_angle_m(g, rig.baseline_m) for g in gt]
    cams = {
        side: {
            "f_px": c.f_px,
            "cx_px": c.cx_px,
            "cy_px": c.cy_px,
            "width_px": c.width_px,
            "height_px": c.height_px,
        }
        for side, c in (("left", rig.camera_left), ("right", rig.camera_right))
    }
    frames = {"pixel_format": "gray8"}
    for side, content in (("left", "window"), ("right", "strip")):
        x0, y0, w, h = regions[side]
        frames[side] = {"content": content, "x0_px": x0, "y0_px": y0, "width_px": w, "height_px": h}
    meta = {
        "kind": kind,
        "generator": "datasets/build_dataset.py",
        "head": {
            "baseline_m": rig.baseline_m,
            "theta_min_deg": 0.0,
            "theta_max_deg": THETA_MAX_DEG,
            "cameras": cams,
        },
        "scene": {
            "name": scene.name,
            "experiment": scene.experiment,
            "description": scene.description,
            "sim_scene": scene.sim_scene,
            "options": scene.options,
            "source": SOURCES[scene.source],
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
            "max_disparity_px": MAX_DISPARITY_PX,
            "method": "fuzzytune.vision.disparity.central_disparity on the full images",
        },
    }
    if extra:
        meta.update(extra)
    return meta


EXTRA_COLUMNS = ("textureless", "disparity_px", "disparity_score", "gt_theta_deg", "gt_depth_m")


def observe(rig, theta_deg: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """Render the head at ``theta_deg`` (both cameras) and measure ZNCC and disparity."""
    left, right = rig.render(theta_deg, theta_deg)
    return left, right, measure(rig, left, right)


def write_row(w, rig, regions, obs, enc_deg, k: int, t: float, cmd, applied, clipped):
    """Write one row: the observation ``obs``, encoder angles ``enc_deg`` (left, right) and
    the step decided from it."""
    left, right, m = obs
    theta_l, theta_r = enc_deg
    lp, rp = cut(left, regions["left"]), cut(right, regions["right"])
    check_row(rig, regions, lp, rp, m, f"{w.path.name}: step {k}")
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


def build_sweep(out: Path, scene: Scene, seed: int) -> str:
    rig = make_rig(scene, seed)
    regions = {
        "left": window_origin(rig.camera_left.cx_px, rig.camera_left.cy_px, WINDOW_PX),
        "right": strip_region(rig, WINDOW_PX, MAX_DISPARITY_PX),
    }
    name = f"sweep-{scene.name}"
    n = int(round(THETA_MAX_DEG / SWEEP_STEP_DEG)) + 1
    extra = {
        "sweep": {
            "step_deg": SWEEP_STEP_DEG,
            "period_s": SWEEP_DT_S,
            "encoders": "exact (the sweep grid)",
        }
    }
    meta = metadata(scene, rig, "sweep", regions, extra)
    with RecordingWriter(
        out / name, meta, extra_columns=EXTRA_COLUMNS, compress_level=PNG_LEVEL
    ) as w:
        for k in range(n):
            theta = round(k * SWEEP_STEP_DEG, 10)
            last = k == n - 1
            cmd = None if last else -SWEEP_STEP_DEG
            obs = observe(rig, theta)
            write_row(w, rig, regions, obs, (theta, theta), k, k * SWEEP_DT_S, cmd, cmd, False)
    log.info("%s: %d steps, ground truth %s", name, n, rig.ground_truth_deg)
    return name


#: Hill climb after reference [5] of the paper: compare the correlation with the previous one;
#: if it dropped, reverse and halve the step.
HILL_START_STEP_DEG = 1.0
HILL_MIN_STEP_DEG = 0.06
HILL_MAX_STEPS = 40


def build_run(out: Path, scene: Scene, start_deg: float, seed: int, index: int) -> str:
    """A closed-loop episode: the hill climb drives the simulated servo from ``start_deg``."""
    rig = make_rig(scene, seed)
    servo = Servo(SERVO, theta_deg=start_deg, rng=seed + 7)
    regions = {
        "left": window_origin(rig.camera_left.cx_px, rig.camera_left.cy_px, WINDOW_PX),
        "right": strip_region(rig, WINDOW_PX, MAX_DISPARITY_PX),
    }
    name = f"run-{scene.name}-{index}"
    controller = {
        "name": "hill-climb-ref5",
        "description": "reverse and halve the step when the ZNCC index drops (paper ref. [5])",
        "start_deg": start_deg,
        "start_step_deg": HILL_START_STEP_DEG,
        "min_step_deg": HILL_MIN_STEP_DEG,
        "max_steps": HILL_MAX_STEPS,
    }
    extra = {"controller": controller, "servo": SERVO.to_dict()}
    meta = metadata(scene, rig, "run", regions, extra)
    meta["head"]["theta_max_deg"] = SERVO.theta_max_deg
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
            left, right = rig.render(true_l, true_r)
            obs = (left, right, measure(rig, left, right))
            z = obs[2]["zncc"]
            if prev is not None and z < prev:
                direction, step = -direction, 0.5 * step
            done = step < HILL_MIN_STEP_DEG or k == HILL_MAX_STEPS - 1
            if done:
                write_row(w, rig, regions, obs, enc, k, t, None, None, False)
                break
            cmd = direction * step
            moved = servo.step(cmd)
            write_row(w, rig, regions, obs, enc, k, t, cmd, moved.applied_step_deg, moved.clipped)
            prev = z
            enc = (moved.theta_left_deg, moved.theta_right_deg)
            t = moved.time_s
    log.info(
        "%s: start %.2f deg -> end %.3f deg (ground truth %s)",
        name,
        start_deg,
        servo.true_deg[0],
        rig.ground_truth_deg,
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
    by_name = {s.name: s for s in SCENES}
    for i, scene in enumerate(SCENES):
        split[build_sweep(out, scene, SEED + i)] = scene.split
    for j, (scene_name, start) in enumerate(RUNS):
        scene = by_name[scene_name]
        index = sum(1 for s, _ in RUNS[:j] if s == scene_name)
        split[build_run(out, scene, start, SEED + 1000 + j, index)] = scene.split
    comment = (
        "Train/test split of the bundled vergence dataset (written by datasets/build_dataset.py).\n"
        "Split by SCENE: a scene's sweep and its runs share a split, so tuning on train never\n"
        "sees a test scene. Every experiment (person, objects, infinity) has train and test scenes."
    )
    write_manifest(
        out,
        split,
        description="fuzzytune bundled vergence dataset (see datasets/README.md)",
        split_comment=comment,
    )
    ds = open_dataset(out, verify=True)
    total = sum(p.stat().st_size for p in HERE.rglob("*") if p.is_file())
    log.info(
        "%d recordings (%d train), datasets/ holds %.1f MB",
        len(ds),
        len(ds.names("train")),
        total / 1e6,
    )
    if total > SIZE_LIMIT_MB * 1e6:
        raise SystemExit(f"datasets/ is {total / 1e6:.1f} MB, over the {SIZE_LIMIT_MB} MB budget")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=OUT, help="output folder (default: %(default)s)"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    build(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
