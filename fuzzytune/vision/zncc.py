"""ZNCC fusion index between the central windows of the left and right images (paper eq. 1).

Mapping to [0, 1]
-----------------
The paper prints eq. (1) as ``ZNCC = 1 - r`` with ``r`` the zero-mean normalised
cross-correlation, yet its text says the index "is normalized into [0 1]", that high values
mean good fusion and that a verged head reads "about 0.92". ``1 - r`` lies in [0, 2] and is
*low* when fused, so it contradicts all three statements. fuzzytune uses the affine map

    index = (1 + r) / 2

which lies in [0, 1], grows with similarity (1 = identical up to gain and offset, 0 = inverted
contrast) and puts uncorrelated windows (r = 0) at 0.5, the middle of the range where the paper
places three of its five ZNCC terms. The raw ``r`` in [-1, 1] is always returned as well.

Textureless windows
-------------------
When either window has (numerically) zero variance, r is undefined (0/0). fuzzytune then
returns ``r = 0`` (index 0.5, "no evidence either way") and ``textureless = True``; it never
returns NaN. A window counts as textureless when its standard deviation is at most
``TEXTURELESS_RTOL`` times its largest absolute value (relative, so the decision does not depend
on the image's gain; a window of exact zeros is textureless too).
"""

from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np

from fuzzytune.errors import VisionError

__all__ = [
    "TEXTURELESS_RTOL",
    "ZnccResult",
    "ZnccBatch",
    "zncc",
    "zncc_batch",
    "zncc_index",
    "central_window",
    "window_origin",
]

log = logging.getLogger(__name__)

#: Relative standard deviation below which a window is called textureless.
TEXTURELESS_RTOL = 1e-6


class ZnccResult(NamedTuple):
    """ZNCC of one pair of windows.

    Attributes
    ----------
    index : float
        Fusion index ``(1 + r) / 2`` in [0, 1]; 0.5 when textureless.
    r : float
        Raw zero-mean normalised cross-correlation in [-1, 1]; 0 when textureless.
    textureless : bool
        True when either window has zero variance (then ``r`` is set to 0).
    """

    # the field shadows tuple.index(); mypy flags any NamedTuple field named like a tuple method
    index: float  # type: ignore[assignment]
    r: float
    textureless: bool


class ZnccBatch(NamedTuple):
    """ZNCC of a batch of window pairs: ``index (n,)``, ``r (n,)``, ``textureless (n,) bool``."""

    index: np.ndarray  # type: ignore[assignment]  # shadows tuple.index(), as above
    r: np.ndarray
    textureless: np.ndarray


def zncc_index(r: float | np.ndarray) -> float | np.ndarray:
    """Map a raw correlation ``r`` in [-1, 1] to the fusion index ``(1 + r) / 2`` in [0, 1]."""
    if np.ndim(r):
        return (1.0 + np.asarray(r, dtype=np.float64)) * 0.5
    return (1.0 + float(r)) * 0.5


def _check_pair(a: np.ndarray, b: np.ndarray, batched: bool) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a)
    b = np.asarray(b)
    want = 3 if batched else 2
    if a.ndim != want or b.ndim != want:
        raise VisionError(
            f"zncc: windows must be {want}-D arrays"
            f"{' (n, height, width)' if batched else ' (height, width)'}, "
            f"got a.ndim={a.ndim}, b.ndim={b.ndim}"
        )
    if a.shape != b.shape:
        raise VisionError(f"zncc: window shapes differ: a {a.shape} vs b {b.shape}")
    if a.size == 0:
        raise VisionError(f"zncc: empty windows of shape {a.shape}")
    if a.dtype.kind not in "uif" or b.dtype.kind not in "uif":
        raise VisionError(f"zncc: windows must be numeric, got {a.dtype} and {b.dtype}")
    return a, b


def _nonfinite(a: np.ndarray, b: np.ndarray) -> VisionError:
    which = "a" if not np.isfinite(a).all() else "b"
    return VisionError(f"zncc: window {which} contains NaN or inf")


def zncc(a: np.ndarray, b: np.ndarray) -> ZnccResult:
    """Zero-mean normalised cross-correlation of two equal-size windows.

    Parameters
    ----------
    a, b : ndarray, shape (h, w)
        Grey-level windows (uint8, float32 or float64; any units of intensity). Accumulation is
        in float64 whatever the input type.

    Returns
    -------
    ZnccResult
        ``index = (1 + r) / 2`` in [0, 1], raw ``r`` in [-1, 1], and the ``textureless`` flag.

    Raises
    ------
    VisionError
        Windows not 2-D, of different shapes, empty, non-numeric or containing NaN/inf.

    Notes
    -----
    ``r = sum(da * db) / sqrt(sum(da**2) * sum(db**2))`` with ``da = a - mean(a)``; it is
    invariant to a positive gain and any offset applied to either window, and symmetric in
    ``a`` and ``b``. Rounding is clipped so that ``|r| <= 1`` exactly.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.arange(16.0).reshape(4, 4)
    >>> zncc(a, 3 * a + 7).index
    1.0
    >>> zncc(a, np.full((4, 4), 9.0))
    ZnccResult(index=0.5, r=0.0, textureless=True)
    """
    a, b = _check_pair(a, b, batched=False)
    fa = a.astype(np.float64).ravel()
    fb = b.astype(np.float64).ravel()
    n = fa.size
    ma = fa.sum() / n
    mb = fb.sum() / n
    fa -= ma
    fb -= mb
    saa = float(fa @ fa)
    sbb = float(fb @ fb)
    sab = float(fa @ fb)
    if not np.isfinite(saa + sbb + sab):  # NaN/inf anywhere propagates here (cheap check)
        raise _nonfinite(a, b)
    prod = saa * sbb
    # the product of tiny sums may underflow: take the roots separately then
    den = np.sqrt(prod) if prod > 1e-290 else np.sqrt(saa) * np.sqrt(sbb)
    if den == 0.0 or _flat(saa, ma, n, a) or _flat(sbb, mb, n, b):
        return ZnccResult(0.5, 0.0, True)
    r = sab / den
    r = min(1.0, max(-1.0, r))
    return ZnccResult((1.0 + r) * 0.5, r, False)


def _flat(sxx: float, mean: float, n: int, x: np.ndarray) -> bool:
    """True when std <= TEXTURELESS_RTOL * max|x| (the max only computed when it can matter).

    ``max|x| <= |mean| + sqrt(sxx)``, so a window whose variance beats that bound is textured
    without looking at its maximum.
    """
    tol = n * TEXTURELESS_RTOL**2
    if sxx > tol * (abs(mean) + np.sqrt(sxx)) ** 2:
        return False
    return sxx <= tol * float(np.abs(x).max()) ** 2


def zncc_batch(a: np.ndarray, b: np.ndarray) -> ZnccBatch:
    """ZNCC of ``n`` window pairs at once.

    Parameters
    ----------
    a, b : ndarray, shape (n, h, w)
        Stacks of windows; pair ``i`` is ``(a[i], b[i])``.

    Returns
    -------
    ZnccBatch
        ``index (n,)``, ``r (n,)`` float64 and ``textureless (n,)`` bool, each equal to what
        :func:`zncc` returns for the pair.
    """
    a, b = _check_pair(a, b, batched=True)
    n = a.shape[0]
    m = a[0].size
    # work in cache-sized chunks of pairs (memory traffic dominates for large batches)
    chunk = max(1, 32768 // m)
    saa = np.empty(n)
    sbb = np.empty(n)
    sab = np.empty(n)
    maxa = np.empty(n)
    maxb = np.empty(n)
    for i in range(0, n, chunk):
        fa = a[i : i + chunk].reshape(-1, m).astype(np.float64)
        fb = b[i : i + chunk].reshape(-1, m).astype(np.float64)
        maxa[i : i + chunk] = np.abs(fa).max(axis=1)
        maxb[i : i + chunk] = np.abs(fb).max(axis=1)
        fa -= fa.mean(axis=1, keepdims=True)
        fb -= fb.mean(axis=1, keepdims=True)
        saa[i : i + chunk] = np.einsum("ij,ij->i", fa, fa)
        sbb[i : i + chunk] = np.einsum("ij,ij->i", fb, fb)
        sab[i : i + chunk] = np.einsum("ij,ij->i", fa, fb)
    if not np.isfinite(saa.sum() + sbb.sum() + sab.sum()):
        raise _nonfinite(a, b)
    ta = saa <= m * (TEXTURELESS_RTOL * maxa) ** 2
    tb = sbb <= m * (TEXTURELESS_RTOL * maxb) ** 2
    prod = saa * sbb
    with np.errstate(under="ignore"):
        den = np.where(prod > 1e-290, np.sqrt(prod), np.sqrt(saa) * np.sqrt(sbb))
    flat = ta | tb | (den == 0.0)
    den = np.where(flat, 1.0, den)
    r = np.where(flat, 0.0, sab / den)
    r = np.clip(r, -1.0, 1.0)
    return ZnccBatch((1.0 + r) * 0.5, r, flat)


def _size_wh(size_px: int | tuple[int, int]) -> tuple[int, int]:
    if isinstance(size_px, (int, np.integer)):
        w = h = int(size_px)
    else:
        try:
            w, h = (int(s) for s in size_px)
        except (TypeError, ValueError):
            raise VisionError(
                f"window size must be an int or (width, height), got {size_px!r}"
            ) from None
    if w < 1 or h < 1:
        raise VisionError(f"window size must be >= 1 px, got {w}x{h}")
    return w, h


def window_origin(
    cx_px: float, cy_px: float, size_px: int | tuple[int, int]
) -> tuple[int, int, int, int]:
    """Integer top-left corner and size of the window centred on ``(cx_px, cy_px)``.

    A window of width ``w`` has its centre at column ``x0 + (w - 1) / 2`` (pixel centres at
    integer coordinates, OpenCV convention). fuzzytune picks ``x0 = round(cx_px - (w - 1) / 2)``
    (round half to even), so the window centre is within 0.5 px of the principal point; the
    same for rows.

    Returns
    -------
    (x0, y0, w, h) : tuple of int
    """
    w, h = _size_wh(size_px)
    try:
        cx_px, cy_px = float(cx_px), float(cy_px)
    except (TypeError, ValueError):
        raise VisionError(
            f"window centre must be two numbers, got ({cx_px!r}, {cy_px!r})"
        ) from None
    if not (np.isfinite(cx_px) and np.isfinite(cy_px)):
        raise VisionError(f"window centre must be finite, got ({cx_px}, {cy_px})")
    x0 = int(np.round(cx_px - (w - 1) / 2.0))
    y0 = int(np.round(cy_px - (h - 1) / 2.0))
    return x0, y0, w, h


def central_window(
    img: np.ndarray, cx_px: float, cy_px: float, size_px: int | tuple[int, int]
) -> np.ndarray:
    """Cut the window of ``size_px`` centred on the principal point ``(cx_px, cy_px)``.

    Parameters
    ----------
    img : ndarray, shape (H, W)
        Grey-level image, row = y (down), column = x (right).
    cx_px, cy_px : float
        Principal point in pixels (sub-pixel allowed; see :func:`window_origin` for rounding).
    size_px : int or (width, height)
        Window size in pixels.

    Returns
    -------
    ndarray, shape (h, w)
        A view into ``img``.

    Raises
    ------
    VisionError
        The image is not 2-D or the window does not fit inside it.
    """
    img = np.asarray(img)
    if img.ndim != 2:
        raise VisionError(f"central_window: image must be 2-D (H, W), got shape {img.shape}")
    x0, y0, w, h = window_origin(cx_px, cy_px, size_px)
    H, W = img.shape
    if x0 < 0 or y0 < 0 or x0 + w > W or y0 + h > H:
        raise VisionError(
            f"central_window: {w}x{h} window at ({cx_px:.3f}, {cy_px:.3f}) spans "
            f"x {x0}..{x0 + w - 1}, y {y0}..{y0 + h - 1}, outside the {W}x{H} image"
        )
    return img[y0 : y0 + h, x0 : x0 + w]
