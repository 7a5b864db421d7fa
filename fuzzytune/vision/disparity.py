"""Signed disparity of the central window by a 1-D ZNCC search along the row.

Sign convention (docs/conventions.md): disparity is ``(x_left - cx_left) - (x_right - cx_right)``,
the horizontal offset of a scene point from each camera's principal point, left minus right.
**Positive = the target is nearer than the fixation point = the head must verge** (with
parallel cameras every finite-depth point has positive disparity ``f b / Z``); negative = the
target is farther = diverge. For a target on the cyclopean axis the per-camera angle error is
``atan(d / (2 f))`` (see :func:`fuzzytune.vision.depth.delta_theta_from_disparity_deg`).

The search slides the left window along a right strip of the same height, scores every shift
by its ZNCC (zero-mean normalised cross-correlation, :func:`zncc_scores`), takes the best integer
shift and refines it with a parabola through the scores at the shift and its two neighbours
(sub-pixel, clamped to +-0.5 px).

The scores are computed in float64 by this module, not by ``cv2.matchTemplate``: OpenCV
accumulates ``TM_CCOEFF_NORMED`` in float32 as a raw correlation minus ``mean(T) * sum(I)``, a
cancellation whose error grows with ``mean / std`` of the windows. Measured on the bundled
dataset its scores move by up to 1e-3 from the exact value, and by 2e-4 to 4e-4 between OpenCV's
SIMD paths on one machine (``cv2.setUseOptimized``), enough to move a parabola's sub-pixel
step and to make a replay depend on the CPU it runs on. Here every window sum is exact for
integer images (sums of integers below 2**53) and the correlation is a float64 dot product, so
two machines agree to round-off (~1e-13 relative), whatever their SIMD.
"""

from __future__ import annotations

import logging
from typing import Literal, NamedTuple, overload

import numpy as np

from fuzzytune.errors import VisionError
from fuzzytune.vision.zncc import TEXTURELESS_RTOL, central_window, window_origin

__all__ = ["DisparityResult", "search", "central_disparity", "zncc_scores", "AMBIGUITY_RATIO"]

log = logging.getLogger(__name__)

#: A second peak scoring at least this fraction of the best one (and farther than
#: ``AMBIGUITY_MIN_SEPARATION_PX``) makes the match ambiguous.
AMBIGUITY_RATIO = 0.9
AMBIGUITY_MIN_SEPARATION_PX = 3


class DisparityResult(NamedTuple):
    """Outcome of a 1-D disparity search.

    Attributes
    ----------
    disparity_px : float
        Signed disparity (positive = nearer than fixation = verge), sub-pixel; 0.0 when
        ``textureless``.
    score : float
        ZNCC ``r`` in [-1, 1] at the best integer shift (the confidence).
    textureless : bool
        The left window (or every candidate in the strip) has no texture; nothing was matched.
    ambiguous : bool
        Another, separate peak scores within ``AMBIGUITY_RATIO`` of the best (repetitive
        texture): treat the match as unreliable.
    at_limit : bool
        The best shift is at an end of the search range (the true match may lie beyond).
    second_score : float
        Score of the best separate secondary peak (-1 when none).
    scores : ndarray, shape (n_shifts,)
        ZNCC per integer shift, ordered by increasing disparity.
    disparities_px : ndarray, shape (n_shifts,)
        The disparity of each entry of ``scores``.
    """

    disparity_px: float
    score: float
    textureless: bool
    ambiguous: bool
    at_limit: bool
    second_score: float
    scores: np.ndarray
    disparities_px: np.ndarray


def _as_f64(name: str, a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 2:
        raise VisionError(f"disparity.search: {name} must be 2-D (H, W), got shape {a.shape}")
    if a.dtype.kind not in "uif":
        raise VisionError(f"disparity.search: {name} must be numeric, got {a.dtype}")
    a = a.astype(np.float64, copy=False)
    if not np.isfinite(a).all():
        raise VisionError(f"disparity.search: {name} contains NaN or inf")
    return a


#: A strip window whose variance is below this share of its mean square is flat: its score is 0
#: (as OpenCV's ``TM_CCOEFF_NORMED`` gives for a constant window), not a ratio of round-off.
FLAT_RTOL = 1e-12


def zncc_scores(window: np.ndarray, strip: np.ndarray) -> np.ndarray:
    """ZNCC of ``window`` with every same-size window of ``strip``, left to right, in float64.

    Parameters
    ----------
    window : ndarray, shape (h, w)
        The template (the left central window).
    strip : ndarray, shape (h, W), W >= w
        The rows searched.

    Returns
    -------
    ndarray, shape (W - w + 1,)
        ``r`` in [-1, 1] per shift: ``sum((T - mean T)(I - mean I)) / sqrt(sum((T - mean T)^2)
        sum((I - mean I)^2))``. A flat strip window (variance below ``FLAT_RTOL`` of its mean
        square) scores 0; a flat template scores 0 everywhere.

    Notes
    -----
    The window sums ``sum I`` and ``sum I^2`` come from cumulative column sums, exact for
    integer-valued images; the correlation ``sum((T - mean T) I)`` is one float64 dot product
    per shift (``(T - mean T)`` sums to zero, so the strip's mean need not be subtracted; its
    round-off residue is corrected). Results agree between machines to ~1e-13 relative.
    """
    t = np.asarray(window, dtype=np.float64)
    s = np.asarray(strip, dtype=np.float64)
    h, w = t.shape
    n = h * w
    t = t - t.mean()
    t_norm2 = float(np.dot(t.ravel(), t.ravel()))
    views = np.lib.stride_tricks.sliding_window_view(s, (h, w))[0]  # (shifts, h, w)
    num = np.einsum("sij,ij->s", views, t)
    col1 = np.concatenate(([0.0], np.cumsum(s.sum(axis=0))))
    col2 = np.concatenate(([0.0], np.cumsum((s * s).sum(axis=0))))
    sum1 = col1[w:] - col1[:-w]
    sum2 = col2[w:] - col2[:-w]
    num -= sum1 * (float(t.sum()) / n)
    var = sum2 - sum1 * sum1 / n
    flat = var <= FLAT_RTOL * sum2
    den = np.sqrt(np.where(flat, 1.0, var) * t_norm2)
    if t_norm2 == 0.0:
        return np.zeros(num.shape)
    r = np.where(flat, 0.0, num / den)
    return np.clip(r, -1.0, 1.0)


def search(
    left_window: np.ndarray,
    right_strip: np.ndarray,
    *,
    zero_disparity_x_px: float | None = None,
    min_disparity_px: float | None = None,
    max_disparity_px: float | None = None,
) -> DisparityResult:
    """Find where the left window lies along a right-image strip.

    Parameters
    ----------
    left_window : ndarray, shape (h, w)
        The left central window.
    right_strip : ndarray, shape (h, W), W >= w
        Right-image rows covering the search range.
    zero_disparity_x_px : float, optional
        Strip x-coordinate where the window's *centre* would match at zero disparity (the
        right principal point plus the window-centre offset from the left principal point).
        Default: the strip's centre ``(W - 1) / 2``, i.e. a strip centred on the right
        principal point with a window centred on the left one.
    min_disparity_px, max_disparity_px : float, optional
        Restrict the shifts searched (default: everything the strip allows).

    Returns
    -------
    DisparityResult
        A match at strip x-coordinate ``xc`` (window centre) has disparity
        ``zero_disparity_x_px - xc``.

    Raises
    ------
    VisionError
        Bad shapes, NaN/inf, or a range that leaves no shift.
    """
    tpl = _as_f64("left_window", left_window)
    strip = _as_f64("right_strip", right_strip)
    h, w = tpl.shape
    if strip.shape[0] != h or strip.shape[1] < w:
        raise VisionError(
            f"disparity.search: right_strip {strip.shape} must have the window's height {h} "
            f"and at least its width {w}"
        )
    W = strip.shape[1]
    zero_disparity_x_px = _number("disparity.search", "zero_disparity_x_px", zero_disparity_x_px)
    min_disparity_px = _number("disparity.search", "min_disparity_px", min_disparity_px)
    max_disparity_px = _number("disparity.search", "max_disparity_px", max_disparity_px)
    z = (W - 1) / 2.0 if zero_disparity_x_px is None else zero_disparity_x_px
    if not np.isfinite(z):
        raise VisionError(f"disparity.search: zero_disparity_x_px must be finite, got {z}")
    centres = np.arange(W - w + 1) + (w - 1) / 2.0
    disp = z - centres  # decreasing with the shift
    keep = np.ones(disp.size, dtype=bool)
    if min_disparity_px is not None:
        keep &= disp >= float(min_disparity_px) - 1e-9
    if max_disparity_px is not None:
        keep &= disp <= float(max_disparity_px) + 1e-9
    if not keep.any():
        raise VisionError(
            f"disparity.search: no shift in the strip satisfies the disparity range "
            f"[{min_disparity_px}, {max_disparity_px}] (strip gives {disp.min():g}..{disp.max():g})"
        )
    empty = np.empty(0)
    std = float(tpl.std(dtype=np.float64))
    if std <= TEXTURELESS_RTOL * float(np.abs(tpl).max()):
        return DisparityResult(0.0, 0.0, True, False, False, -1.0, empty, empty)
    raw = zncc_scores(tpl, strip)
    idx = np.flatnonzero(keep)
    # order by increasing disparity
    idx = idx[::-1]
    scores = raw[idx]
    d_sorted = disp[idx]
    if np.ptp(scores) == 0.0 and scores[0] == 0.0:
        return DisparityResult(0.0, 0.0, True, False, False, -1.0, scores, d_sorted)
    j = int(np.argmax(scores))
    best = float(scores[j])
    n = scores.size
    at_limit = n > 1 and (j == 0 or j == n - 1)
    frac = 0.0
    if 0 < j < n - 1:
        s_m, s_0, s_p = scores[j - 1], scores[j], scores[j + 1]
        den = s_m - 2.0 * s_0 + s_p
        if den < 0:
            frac = float(np.clip(0.5 * (s_m - s_p) / den, -0.5, 0.5))
    step = d_sorted[1] - d_sorted[0] if n > 1 else 1.0
    d = float(d_sorted[j] + frac * step)
    # secondary peak: best local maximum at least AMBIGUITY_MIN_SEPARATION_PX away
    second = -1.0
    if n >= 3:
        # local maxima (and both ends) at least AMBIGUITY_MIN_SEPARATION_PX from the best
        cand = np.zeros(n, dtype=bool)
        cand[1:-1] = (scores[1:-1] >= scores[:-2]) & (scores[1:-1] >= scores[2:])
        cand[0] = cand[-1] = True
        cand[max(0, j - AMBIGUITY_MIN_SEPARATION_PX + 1) : j + AMBIGUITY_MIN_SEPARATION_PX] = False
        if cand.any():
            second = float(scores[cand].max())
    ambiguous = best > 0 and second >= AMBIGUITY_RATIO * best
    return DisparityResult(
        d, best, False, bool(ambiguous), bool(at_limit), second, scores, d_sorted
    )


@overload
def _number(where: str, name: str, value: object, *, optional: Literal[False]) -> float: ...
@overload
def _number(where: str, name: str, value: object, *, optional: bool = True) -> float | None: ...
def _number(where: str, name: str, value: object, *, optional: bool = True) -> float | None:
    """``value`` as a finite float (None passes when ``optional``), else one VisionError."""
    if value is None and optional:
        return None
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    if not ok or not np.isfinite(float(value)):  # type: ignore[arg-type]
        raise VisionError(f"{where}: {name} must be a finite number, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def central_disparity(
    left: np.ndarray,
    right: np.ndarray,
    *,
    cx_left_px: float,
    cy_left_px: float,
    cx_right_px: float,
    cy_right_px: float | None = None,
    window_px: int = 32,
    max_disparity_px: float = 64,
    min_disparity_px: float | None = None,
) -> DisparityResult:
    """Signed disparity of the left central window, searched along the right image's row.

    Parameters
    ----------
    left, right : ndarray, shape (H, W)
        Full grey images.
    cx_left_px, cy_left_px, cx_right_px, cy_right_px : float
        Principal points (``cy_right_px`` defaults to ``cy_left_px``).
    window_px : int
        Window side, pixels.
    max_disparity_px : int
        Search ``[-max, +max]`` (or ``[min_disparity_px, max]``); clipped to the image.

    Returns
    -------
    DisparityResult
        Disparity relative to the principal points (sub-pixel principal points handled
        exactly: the window's rounding offset is accounted for).
    """
    left = np.asarray(left)
    right = np.asarray(right)
    if left.ndim != 2 or right.ndim != 2:
        raise VisionError("central_disparity: images must be 2-D (H, W)")
    tpl = central_window(left, cx_left_px, cy_left_px, window_px)
    x0, y0, w, h = window_origin(cx_left_px, cy_left_px, window_px)
    where = "central_disparity"
    cx_right_px = _number(where, "cx_right_px", cx_right_px, optional=False)
    cy_right_px = _number(where, "cy_right_px", cy_right_px)
    max_disparity_px = _number(where, "max_disparity_px", max_disparity_px, optional=False)
    min_disparity_px = _number(where, "min_disparity_px", min_disparity_px)
    if min_disparity_px is None and max_disparity_px < 0:
        raise VisionError(
            f"{where}: max_disparity_px must be >= 0 (the search is [-max, +max]), "
            f"got {max_disparity_px:g}"
        )
    if min_disparity_px is not None and min_disparity_px > max_disparity_px:
        raise VisionError(
            f"{where}: min_disparity_px {min_disparity_px:g} > max_disparity_px "
            f"{max_disparity_px:g}"
        )
    cyr = cy_left_px if cy_right_px is None else cy_right_px
    # rows: same offset from the principal point in the right image
    yr0 = y0 + int(np.round(cyr - cy_left_px))
    # zero disparity: window centre at the same offset from the right principal point
    xz = cx_right_px + (x0 + (w - 1) / 2.0 - cx_left_px)
    lo_d = -max_disparity_px if min_disparity_px is None else min_disparity_px
    s0 = int(np.floor(xz - max_disparity_px - (w - 1) / 2.0))
    s1 = int(np.ceil(xz - lo_d + (w - 1) / 2.0)) + 1
    H, W = right.shape
    s0, s1 = max(0, s0), min(W, s1)
    if yr0 < 0 or yr0 + h > H or s1 - s0 < w:
        raise VisionError(
            f"central_disparity: the {w}x{h} search strip at row {yr0} does not fit the "
            f"{W}x{H} right image"
        )
    strip = right[yr0 : yr0 + h, s0:s1]
    return search(
        tpl,
        strip,
        zero_disparity_x_px=xz - s0,
        min_disparity_px=lo_d,
        max_disparity_px=max_disparity_px,
    )
