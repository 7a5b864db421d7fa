"""Image measurements do not depend on the CPU's code path: OpenCV's optimisations and threads.

A different CPU runs different SIMD kernels in OpenCV (and in numpy). This file runs the
measurements that are compared with stored numbers under ``cv2.setUseOptimized(False)`` and with
1 and 2 OpenCV threads, so the scalar path and the threaded path are exercised on every machine,
and checks each result against the bound of what that path computes:

- the disparity search and ZNCC are fuzzytune's own float64 code (no OpenCV): identical to the
  logged columns within round-off (``MEASURE_ATOL`` of test_recordings_catalog) on every path;
- ``fuzzytune.observation`` resamples the right strip of two different cameras with
  ``cv2.remap`` (bilinear, float32): ``REMAP_SCORE_ATOL`` below.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest
from test_recordings_catalog import MEASURE_ATOL

from fuzzytune import observation
from fuzzytune.recordings.catalog import open_dataset
from fuzzytune.vision.disparity import central_disparity

#: One bilinear sample in float32 is a sum of 4 weighted pixels (weights summing to 1): its
#: rounding is at most ~4 eps32 of the grey scale (255). A ZNCC score moves by at most
#: max|dI| / std(I) of the strip window, and a window is matched only above
#: ``observation.TEXTURE_LOW_STD`` (grey levels): so a score moves by at most this much.
REMAP_SCORE_ATOL = 4 * float(np.finfo(np.float32).eps) * 255.0 / observation.TEXTURE_LOW_STD
#: The sub-pixel parabola turns a score change ds into at most 3 ds / c, c = |s- - 2 s0 + s+|
#: its curvature: with c >= MIN_CURVATURE (checked below on the same frames), 3 ds / c.
MIN_CURVATURE = 1e-3
REMAP_DISPARITY_ATOL_PX = 3 * REMAP_SCORE_ATOL / MIN_CURVATURE

PATHS = list(itertools.product((True, False), (1, 2)))  # (optimised, threads)


@pytest.fixture
def cv2_path():
    """Set OpenCV's code path for one test and restore it afterwards."""
    optimised, threads = cv2.useOptimized(), cv2.getNumThreads()

    def set_path(opt: bool, n: int) -> None:
        cv2.setUseOptimized(opt)
        cv2.setNumThreads(n)
        observation._REC_CACHE.clear()

    yield set_path
    cv2.setUseOptimized(optimised)
    cv2.setNumThreads(threads)
    observation._REC_CACHE.clear()


def _different_cameras(ds):
    for name in ds.names(kind="sweep"):
        rec = ds.open(name)
        a, b = rec.camera_left, rec.camera_right
        if (a.f_px, a.fy_px) != (b.f_px, b.fy_px):
            return rec
    pytest.fail("the bundled dataset has no sweep of two different cameras")


def test_search_reproduces_the_log_on_every_opencv_path(cv2_path):
    ds = open_dataset()
    rec = ds.open("sweep-hd-1280-occluder")
    cl, cr = rec.camera_left, rec.camera_right
    w, dmax = rec.meta["zncc"]["window_px"], rec.meta["disparity"]["max_disparity_px"]
    rows = range(0, len(rec), max(1, len(rec) // 8))
    frames = [rec.frame(i, full=True) for i in rows]
    curvatures = []
    for opt, n in PATHS:
        cv2_path(opt, n)
        for i, (left, right) in zip(rows, frames):
            d = central_disparity(
                left,
                right,
                cx_left_px=cl.cx_px,
                cy_left_px=cl.cy_px,
                cx_right_px=cr.cx_px,
                cy_right_px=cr.cy_px,
                window_px=w,
                max_disparity_px=dmax,
            )
            row = rec.steps.iloc[i]
            assert d.score == pytest.approx(row["disparity_score"], abs=MEASURE_ATOL)
            assert d.disparity_px == pytest.approx(row["disparity_px"], abs=MEASURE_ATOL)
            j = int(np.argmax(d.scores))
            if not d.textureless and 0 < j < d.scores.size - 1:
                s = d.scores[j - 1 : j + 2]
                curvatures.append(abs(s[0] - 2 * s[1] + s[2]))
    assert min(curvatures) >= MIN_CURVATURE


def test_resampled_strips_agree_on_every_opencv_path(cv2_path):
    ds = open_dataset()
    rec = _different_cameras(ds)
    got = {}
    for opt, n in PATHS:
        cv2_path(opt, n)
        got[(opt, n)] = observation.observe_recording(rec)
    ref = got[PATHS[0]]
    matched = ref["match_score"] > 0
    assert matched.sum() >= 10
    for path, cols in got.items():
        for name, atol in (
            ("match_score", REMAP_SCORE_ATOL),
            ("disparity_px", REMAP_DISPARITY_ATOL_PX),
        ):
            diff = np.abs(cols[name][matched] - ref[name][matched])
            assert diff.max() <= atol, (path, name, diff.max(), atol)
