"""Measurements of every sweep frame from the stored images: disparity, and ZNCC if missing.

The left central window (size ``meta["zncc"]["window_px"]``, default 32 px, centred on the
left principal point as at record time) is searched along the right frame's stored rectangle,
rows at the same offset from the right principal point (within
``meta["disparity"]["max_disparity_px"]`` when given), with
:func:`fuzzytune.vision.disparity.search`; the result follows the vision convention
(``u_left - u_right``, positive = verge). Results are cached per process per recording.

:func:`zncc_columns` computes the ZNCC fusion index of the two central windows (each centred
on its camera's principal point, :func:`fuzzytune.vision.zncc.zncc`) for recordings whose
logger did not compute it online.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.errors import DatasetError, VisionError
from fuzzytune.vision.disparity import search
from fuzzytune.vision.zncc import central_window, window_origin, zncc

__all__ = ["disparity_column", "zncc_columns"]

log = logging.getLogger(__name__)

_CACHE: dict[tuple[str, int], FloatArray] = {}
DEFAULT_WINDOW_PX = 32


def disparity_column(rec: Any, table: Any) -> FloatArray | None:
    """Disparity (px) per row of ``table`` (sorted by angle), or None without usable frames.

    Parameters
    ----------
    rec : Recording
        The sweep recording the table was built from.
    table : SweepTable
    """
    if not getattr(rec, "has_frames", False):
        return None
    key = (str(rec.path), len(rec.steps))
    if key not in _CACHE:
        try:
            _CACHE[key] = _compute(rec)
        except (VisionError, DatasetError) as err:
            log.warning("%s: no disparity from the frames: %s", rec.path, err)
            return None
    per_row = _CACHE[key]
    theta = rec.theta_deg()
    order = {float(t): i for i, t in reversed(list(enumerate(theta)))}
    rows = np.array([order[float(t)] for t in table.theta_deg])
    return per_row[rows]


def _compute(rec: Any) -> FloatArray:
    window = int((rec.meta.get("zncc") or {}).get("window_px", DEFAULT_WINDOW_PX))
    cl, cr = rec.camera_left, rec.camera_right
    g = rec.frame_geometry("right")
    x0, y0, w, h = window_origin(cl.cx_px, cl.cy_px, window)
    yr0 = y0 + int(np.round(cr.cy_px - cl.cy_px))
    if yr0 < g.y0_px or yr0 + h > g.y0_px + g.height_px:
        raise VisionError(
            f"the right frames (rows {g.y0_px}..{g.y0_px + g.height_px - 1}) do not hold the "
            f"search rows {yr0}..{yr0 + h - 1}"
        )
    xz = cr.cx_px + (x0 + (w - 1) / 2.0 - cl.cx_px)
    max_d = (rec.meta.get("disparity") or {}).get("max_disparity_px")
    lim: dict[str, float] = {}
    if isinstance(max_d, int | float) and max_d > 0:
        lim = {"min_disparity_px": -float(max_d), "max_disparity_px": float(max_d)}
    out = np.full(len(rec.steps), np.nan)
    for i in range(len(rec.steps)):
        left, right = rec.frame(i, full=True)
        if left is None or right is None:
            raise DatasetError(f"{rec.path}: row {i} has no frame pair")
        tpl = central_window(left, cl.cx_px, cl.cy_px, window)
        strip = right[yr0 : yr0 + h, g.x0_px : g.x0_px + g.width_px]
        res = search(tpl, strip, zero_disparity_x_px=xz - g.x0_px, **lim)
        out[i] = res.disparity_px
    return out


def zncc_columns(rec: Any) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """``(zncc, zncc_raw, textureless)`` per row of the recording, from its frames.

    Raises
    ------
    DatasetError
        The recording has no frames, or they do not hold both central windows.
    """
    if not getattr(rec, "has_frames", False):
        raise DatasetError(f"{rec.path}: no zncc column and no frames to compute it from")
    window = int((rec.meta.get("zncc") or {}).get("window_px", DEFAULT_WINDOW_PX))
    cl, cr = rec.camera_left, rec.camera_right
    n = len(rec.steps)
    index, raw, flat = np.empty(n), np.empty(n), np.zeros(n, dtype=bool)
    for i in range(n):
        left, right = rec.frame(i, full=True)
        if left is None or right is None:
            raise DatasetError(f"{rec.path}: row {i} has no zncc and no frame pair")
        try:
            res = zncc(
                central_window(left, cl.cx_px, cl.cy_px, window),
                central_window(right, cr.cx_px, cr.cy_px, window),
            )
        except VisionError as err:
            raise DatasetError(f"{rec.path}: row {i}: cannot compute the ZNCC: {err}") from None
        index[i], raw[i], flat[i] = res.index, res.r, res.textureless
    return index, raw, flat
