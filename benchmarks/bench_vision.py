"""Speed of the measurements and the virtual head, with ratios against peers in the same run.

Targets (issue 3): ZNCC on a 64x64 window <= 20 us; both central windows of a 320x240 head
rendered in <= 1 ms. Issue 10: the observation step (``fuzzytune.observation.observe``: ZNCC
of the central windows + the disparity search over the head's range + confidence) on a
640x480 pair <= 1 ms, next to OpenCV's ``matchTemplate`` on the same strip.
Run: ``.venv/bin/python benchmarks/bench_vision.py``.
"""

from __future__ import annotations

import timeit

import cv2
import numpy as np

from fuzzytune.observation import Camera, HeadGeometry, observe, search_range_px
from fuzzytune.sim.scenes import make_scene
from fuzzytune.vision.disparity import search
from fuzzytune.vision.zncc import zncc, zncc_batch


def best_us(fn, number: int = 200, repeat: int = 7) -> float:
    """Best-of-``repeat`` mean time per call, microseconds."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def numpy_zncc(a: np.ndarray, b: np.ndarray) -> float:
    """Plain numpy reference (float64 promotion, no checks)."""
    a = a.astype(np.float64) - a.mean()
    b = b.astype(np.float64) - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def main() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 255, (64, 64)).astype(np.float32)
    b = (a + rng.normal(0, 20, a.shape)).astype(np.float32)
    t_ours = best_us(lambda: zncc(a, b), 2000)
    t_np = best_us(lambda: numpy_zncc(a, b), 2000)
    t_cv = best_us(lambda: cv2.matchTemplate(a, b, cv2.TM_CCOEFF_NORMED), 2000)
    A = np.repeat(a[None], 100, axis=0)
    B = np.repeat(b[None], 100, axis=0)
    t_batch = best_us(lambda: zncc_batch(A, B), 20) / 100
    print("ZNCC 64x64 float32 (target <= 20 us)")
    print(f"  fuzzytune zncc          {t_ours:8.2f} us")
    print(f"  plain numpy             {t_np:8.2f} us   ours/numpy = {t_ours / t_np:.2f}")
    print(f"  cv2.matchTemplate 1 win {t_cv:8.2f} us   ours/cv2   = {t_ours / t_cv:.2f}")
    print(f"  zncc_batch per pair     {t_batch:8.2f} us   batch/ours = {t_batch / t_ours:.2f}")

    strip = rng.uniform(0, 255, (64, 64 + 320)).astype(np.float32)
    t_search = best_us(lambda: search(a, strip), 200)
    t_cvonly = best_us(lambda: cv2.matchTemplate(strip, a, cv2.TM_CCOEFF_NORMED), 200)

    def numpy_loop():
        return [numpy_zncc(a, strip[:, k : k + 64]) for k in range(321)]

    t_loop = best_us(numpy_loop, 5, 3)
    print("321-shift disparity search, 64x64 window")
    print(f"  fuzzytune search (cv2)  {t_search:8.1f} us")
    print(f"  raw cv2.matchTemplate   {t_cvonly:8.1f} us   search/raw  = {t_search / t_cvonly:.2f}")
    print(f"  numpy loop of zncc      {t_loop:8.1f} us   loop/search = {t_loop / t_search:.1f}")

    print("Observation step on a 640x480 pair, 32-px window (target <= 1 ms)")
    rig = make_scene("plane", width_px=640, height_px=480, f_px=640.0, distance_m=1.2)
    left, right = rig.render(1.0, 1.0)
    cam = Camera(640.0, rig.camera_left.cx_px, rig.camera_left.cy_px, width_px=640, height_px=480)
    for theta_max in (12.0, 5.0):
        head = HeadGeometry(cam, cam, rig.baseline_m, theta_min_deg=0.0, theta_max_deg=theta_max)
        t_obs = best_us(lambda head=head: observe(left, right, 1.0, 1.0, head), 300)
        lo, hi = search_range_px(cam, theta_max, theta_deg=1.0)
        x0 = int(cam.cx_px - 15.5)
        y0 = int(round(cam.cy_px - 15.5))
        s0 = max(0, int(np.floor(cam.cx_px - hi - 15.5)))
        s1 = min(640, int(np.ceil(cam.cx_px - lo + 15.5)) + 1)
        tpl = np.ascontiguousarray(left[y0 : y0 + 32, x0 : x0 + 32], dtype=np.float32)
        strip = np.ascontiguousarray(right[y0 : y0 + 32, s0:s1], dtype=np.float32)
        t_cv = best_us(lambda s=strip, t=tpl: cv2.matchTemplate(s, t, cv2.TM_CCOEFF_NORMED), 300)
        print(
            f"  theta_max {theta_max:4.1f} deg: search {lo:6.1f}..{hi:5.1f} px "
            f"({s1 - s0} px strip)   observe {t_obs:7.1f} us   "
            f"cv2.matchTemplate same strip {t_cv:6.1f} us   observe/cv2 = {t_obs / t_cv:.2f}"
        )
    cam_r = Camera(704.0, cam.cx_px + 3.3, cam.cy_px - 1.7, width_px=640, height_px=480)
    head = HeadGeometry(cam, cam_r, rig.baseline_m, theta_min_deg=0.0, theta_max_deg=12.0)
    t_rs = best_us(lambda: observe(left, right, 1.0, 1.0, head), 300)
    print(f"  f_right = 1.1 f_left (strip resampled)          observe {t_rs:7.1f} us")

    print("Rendering a 320x240 head (target: both 64x64 windows <= 1 ms)")
    cases = [
        ("plane (1 plane)", make_scene("plane", window_px=64)),
        ("person (2 planes)", make_scene("person", window_px=64)),
        ("objects (4 planes)", make_scene("objects", window_px=64)),
        (
            "person + noisy sensor",
            make_scene("person", window_px=64, rng=0, sensor={"noise_std": 2.0, "gain": 1.1}),
        ),
        ("motorcycle 741x500 (real)", make_scene("motorcycle", window_px=64)),
        (
            "oakd-selfie /2 -> 320x240",
            make_scene("oakd-selfie", window_px=64, sensor={"downsample": 2}),
        ),
    ]
    for label, rig in cases:
        t_win = best_us(lambda rig=rig: rig.render_windows(2.0, 2.0), 100)
        t_full = best_us(lambda rig=rig: rig.render(2.0, 2.0), 20)
        c = rig.camera_left
        print(
            f"  {label:27s} windows {t_win:7.1f} us   full {c.width_px}x{c.height_px} "
            f"{t_full:8.1f} us   full/windows = {t_full / t_win:5.1f}"
        )


if __name__ == "__main__":
    main()
