"""One observation path: (frames, encoders, calibration) -> the controller's measurements.

Everything that turns the head's images into controller inputs lives here and nowhere else:
the replay's sweep tables (:func:`observe_recording`, and through them the tuner), the head
loop (``fuzzytune run``, :mod:`fuzzytune.hardware.loop`) and the dataset builders call the same
:func:`observe`, so what is tuned offline is exactly what runs on the robot.

One observation (:class:`Measurement`) of a stereo pair at encoder angles
``(theta_left_deg, theta_right_deg)`` of a head with calibration :class:`HeadGeometry`:

* ``zncc``, ``zncc_raw``, ``textureless``: the ZNCC fusion index of the two central windows,
  each centred on its own camera's principal point (:mod:`fuzzytune.vision.zncc`).
* ``depth_m``: ``b / (2 tan theta)`` of the mean encoder angle (inf at ``theta <= 0``).
* The match of the left central window along the right image (1-D ZNCC search,
  :func:`fuzzytune.vision.disparity.search`), with each camera's own calibration:

  - rows: the right rows at the same *vertical angle* as the left window
    (``y_r = cy_r + fy_r (y_l - cy_l) / fy_l``, rounded);
  - zero disparity: the right column at the same horizontal angle as the left window's centre
    (``x_z = cx_r + f_r (x_l - cx_l) / f_l``);
  - cameras whose focal lengths differ: the right strip is first resampled (bilinear) to a
    virtual right camera with the left's ``f``/``fy`` and the right's principal point, so the
    window and the strip have the same scale (a 15 % focal-length difference otherwise costs
    ~0.3 of ZNCC score on a 32-px window); with equal focal lengths the strip is sliced as it
    is (no interpolation);
  - ``disparity_px = x_z - x_match`` in the searched image's pixels (the left camera's scale;
    with equal focal lengths the classic ``(x_l - cx_l) - (x_r - cx_r)``, positive = verge);
  - ``disparity_deg = (atan((x_l - cx_l) / f_l) - atan((x_match - cx_r) / f_r)) / 2`` in
    degrees: half the *angular* disparity, i.e. the per-camera angle correction. It is exact
    for a pinhole head verging symmetrically: a point of angular disparity ``alpha`` lies on
    the Vieth-Mueller circle of vergence ``2 theta + alpha``, so turning each camera by
    ``alpha / 2`` fixates its depth. Positive = verge: the ideal step is ``-disparity_deg``
    (``theta_next = theta + disparity_deg``). A match within ``deadband_px`` of zero
    disparity gives exactly 0 (see *Bias at infinity*);
  - the search range comes from the head (:func:`search_range_px`), not a constant;
  - ``match_score`` (best ZNCC ``r`` in [-1, 1]), ``match_second`` (best separate secondary
    peak), ``texture_std`` (grey-level standard deviation of the left window), the flags
    ``match_ambiguous``, ``match_textureless``, ``match_at_limit`` and
    ``match_confidence`` in [0, 1] (:func:`match_confidence`).

Bias at infinity
----------------
At ``theta = 0`` facing a scene at infinity the true correction is 0 and the head cannot
diverge further; a small positive measurement bias (sub-pixel rounding, calibration) would
otherwise make a controller verge a little, re-measure, and settle a bias's worth off 0. The
``deadband_px`` (default :data:`DEADBAND_PX` = 0.75 px, in *pixels*, so it means the same on
every head) zeroes ``disparity_deg`` for matches closer than that to zero disparity; outside
the deadband the value is unchanged (no shrinkage). A fixated head therefore ends within
0.75 px of residual disparity, inside the project's 1-px success criterion. ``disparity_px``
is left raw.

No-match values
---------------
A textureless left window (or strip) gives ``disparity_px = disparity_deg = 0``,
``match_score = 0``, ``match_confidence = 0`` and ``match_textureless = 1``. Observations
made without a match (``match=False``, windows only) carry NaN in every match field.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import cv2
import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.errors import DatasetError, VisionError
from fuzzytune.vision.disparity import AMBIGUITY_RATIO, search
from fuzzytune.vision.zncc import central_window, window_origin, zncc

__all__ = [
    "Camera",
    "HeadGeometry",
    "Measurement",
    "MEASUREMENT_FIELDS",
    "MATCH_FIELDS",
    "DEFAULT_WINDOW_PX",
    "DEADBAND_PX",
    "MARGIN_PX",
    "search_range_px",
    "strip_region_px",
    "match_confidence",
    "observe",
    "observe_windows",
    "observe_recording",
    "measurement_columns",
]

log = logging.getLogger(__name__)

DEFAULT_WINDOW_PX = 32
#: Matches closer than this to zero disparity give ``disparity_deg = 0`` (px).
DEADBAND_PX = 0.75
#: Extra disparity searched beyond what the head's angle range allows (px, each side).
MARGIN_PX = 4.0
#: The largest angular disparity searched, deg (keeps ``tan`` finite on a head whose range
#: reaches 45 deg per camera).
_MAX_ALPHA_DEG = 80.0

#: Confidence model (:func:`match_confidence`). Score ``r``: 0 at or below SCORE_LOW, 1 at or
#: above SCORE_HIGH.
SCORE_LOW = 0.5
SCORE_HIGH = 0.9
#: Second peak / best peak: 1 at or below DISTINCT_RATIO, 0 at AMBIGUITY_RATIO (the flag).
DISTINCT_RATIO = 0.6
#: Grey-level standard deviation of the left window (0..255 scale; 16-bit frames are scaled
#: to it, float images are taken as 0..255 like the conventions' grey levels): 0 at or below
#: TEXTURE_LOW_STD (also the ``match_textureless`` flag), 1 at or above TEXTURE_HIGH_STD.
TEXTURE_LOW_STD = 2.0
TEXTURE_HIGH_STD = 8.0
#: Factor applied to the confidence of a match at an end of the search range.
AT_LIMIT_FACTOR = 0.5


@dataclass(frozen=True)
class Camera:
    """Pinhole calibration of one camera (px).

    ``fy_px`` defaults to ``f_px`` (square pixels); ``width_px``/``height_px`` are optional
    (they bound the search to the image when known).
    """

    f_px: float
    cx_px: float
    cy_px: float
    fy_px: float | None = None
    width_px: int | None = None
    height_px: int | None = None

    def __post_init__(self) -> None:
        for name in ("f_px", "cx_px", "cy_px", "fy_px"):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise VisionError(f"camera: {name} must be a number, got {v!r}")
            if not math.isfinite(float(v)) or (name in ("f_px", "fy_px") and v <= 0):
                raise VisionError(f"camera: {name} must be finite (and > 0 for f), got {v!r}")
        if self.fy_px is None:
            object.__setattr__(self, "fy_px", float(self.f_px))

    @property
    def fy(self) -> float:
        """Vertical focal length, px."""
        return float(self.fy_px if self.fy_px is not None else self.f_px)

    @classmethod
    def from_any(cls, cam: Any) -> Camera:
        """From a :class:`Camera`, a mapping (``f_px, cx_px, cy_px[, fy_px, width_px,
        height_px]``) or any object with those attributes (``CameraIntrinsics``)."""
        if isinstance(cam, Camera):
            return cam

        def get(name: str) -> Any:
            if isinstance(cam, Mapping):
                return cam.get(name)
            return getattr(cam, name, None)

        missing = [k for k in ("f_px", "cx_px", "cy_px") if get(k) is None]
        if missing:
            raise VisionError(f"camera calibration lacks {', '.join(missing)}")
        w, h = get("width_px"), get("height_px")
        return cls(
            f_px=float(get("f_px")),
            cx_px=float(get("cx_px")),
            cy_px=float(get("cy_px")),
            fy_px=None if get("fy_px") is None else float(get("fy_px")),
            width_px=None if w is None else int(w),
            height_px=None if h is None else int(h),
        )


@dataclass(frozen=True)
class HeadGeometry:
    """Calibration of a stereo head: both cameras, the baseline and the vergence range.

    Attributes
    ----------
    left, right : Camera
    baseline_m : float
    theta_min_deg, theta_max_deg : float
        Per-camera angle range of the head; ``theta_max_deg`` None = unknown (the search
        then spans the whole image row).
    """

    left: Camera
    right: Camera
    baseline_m: float = math.nan
    theta_min_deg: float = 0.0
    theta_max_deg: float | None = None

    @property
    def f_mean_px(self) -> float:
        """Mean horizontal focal length: a per-camera error ``d`` deg is a residual disparity
        of ``2 f_mean tan d`` px (``f_l tan d + f_r tan d``)."""
        return 0.5 * (self.left.f_px + self.right.f_px)

    @classmethod
    def from_meta(cls, meta: Mapping[str, Any]) -> HeadGeometry:
        """From a recording's metadata (``head.cameras.{left,right}``, ``head.baseline_m``,
        ``head.theta_min_deg``/``theta_max_deg``)."""
        head = meta.get("head") or {}
        cams = head.get("cameras") or {}
        tmax = head.get("theta_max_deg")
        return cls(
            left=Camera.from_any(cams.get("left") or {}),
            right=Camera.from_any(cams.get("right") or {}),
            baseline_m=float(head.get("baseline_m", math.nan)),
            theta_min_deg=max(0.0, float(head.get("theta_min_deg", 0.0) or 0.0)),
            theta_max_deg=None if tmax is None else float(tmax),
        )

    @classmethod
    def from_intrinsics(
        cls,
        intrinsics: Mapping[str, Mapping[str, Any]],
        *,
        baseline_m: float,
        theta_min_deg: float = 0.0,
        theta_max_deg: float | None = None,
    ) -> HeadGeometry:
        """From ``{"left": {...}, "right": {...}}`` (the head loop's ``cameras.intrinsics``)."""
        return cls(
            left=Camera.from_any(intrinsics["left"]),
            right=Camera.from_any(intrinsics["right"]),
            baseline_m=float(baseline_m),
            theta_min_deg=max(0.0, float(theta_min_deg)),
            theta_max_deg=None if theta_max_deg is None else float(theta_max_deg),
        )


@dataclass(frozen=True)
class Measurement:
    """What one stereo pair tells the controller (see the module docstring).

    Flags are stored as floats 0.0/1.0 (NaN when no match was made), so every field is a
    number a rule file can use.
    """

    theta_deg: float
    zncc: float
    zncc_raw: float
    textureless: bool
    depth_m: float
    disparity_px: float = math.nan
    disparity_deg: float = math.nan
    match_score: float = math.nan
    match_second: float = math.nan
    match_confidence: float = math.nan
    match_ambiguous: float = math.nan
    match_textureless: float = math.nan
    match_at_limit: float = math.nan
    texture_std: float = math.nan

    def as_dict(self) -> dict[str, float | bool]:
        """Every field by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: Field names of :class:`Measurement`, in order.
MEASUREMENT_FIELDS = tuple(f.name for f in fields(Measurement))
#: The fields that come from the match (NaN without one).
MATCH_FIELDS = MEASUREMENT_FIELDS[MEASUREMENT_FIELDS.index("disparity_px") :]


def search_range_px(
    camera: Camera | Mapping[str, Any] | Any,
    theta_max_deg: float,
    *,
    theta_deg: float | None = None,
    theta_min_deg: float = 0.0,
    left_angle_deg: float = 0.0,
    margin_px: float = MARGIN_PX,
) -> tuple[float, float]:
    """Disparity range (px, right camera) a head can produce, ``(min_px, max_px)``.

    A symmetric head at per-camera angle ``theta`` whose range is
    ``[theta_min_deg, theta_max_deg]`` can only fixate points whose angular disparity is
    ``alpha = 2 (theta_t - theta)`` with ``theta_t`` in that range, so

        alpha_min = 2 (theta_min - theta),   alpha_max = 2 (theta_max - theta)

    (``theta`` unknown: the worst case over the range, ``alpha = -+2 (theta_max -
    theta_min)``), capped at +-80 deg. A point at angular disparity ``alpha`` seen by the left
    window at horizontal angle ``a_l`` (``left_angle_deg``, 0 for a window on the principal
    point) lies at right angle ``a_l - alpha``, i.e. at disparity

        d(alpha) = f_r (tan a_l - tan(a_l - alpha))   (~ f_r tan alpha)

    The range is ``[d(alpha_min) - margin_px, d(alpha_max) + margin_px]``: the margin keeps a
    target at the end of the head's range inside the search (with neighbours for the
    sub-pixel fit); a best match at an end of this range is flagged ``match_at_limit``.

    Parameters
    ----------
    camera : Camera, mapping or intrinsics
        The right camera (its ``f_px``).
    theta_max_deg : float
        Highest per-camera angle of the head, deg.
    theta_deg : float, optional
        The current per-camera angle (mean of the encoders), deg.
    theta_min_deg : float
        Lowest per-camera angle, deg (0: no divergence past parallel).
    left_angle_deg : float
        Horizontal angle of the left window's centre from the left optical axis, deg.
    margin_px : float
        Added on both sides, px (>= 0).
    """
    cam = Camera.from_any(camera)
    for name, v in (
        ("theta_max_deg", theta_max_deg),
        ("theta_min_deg", theta_min_deg),
        ("left_angle_deg", left_angle_deg),
        ("margin_px", margin_px),
    ):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise VisionError(f"search_range_px: {name} must be a finite number, got {v!r}")
    if theta_max_deg < theta_min_deg:
        raise VisionError(
            f"search_range_px: theta_max_deg {theta_max_deg:g} < theta_min_deg {theta_min_deg:g}"
        )
    if margin_px < 0:
        raise VisionError(f"search_range_px: margin_px must be >= 0, got {margin_px:g}")
    if theta_deg is None:
        span = 2.0 * (theta_max_deg - theta_min_deg)
        a_lo, a_hi = -span, span
    else:
        if not math.isfinite(float(theta_deg)):
            raise VisionError(f"search_range_px: theta_deg must be finite, got {theta_deg!r}")
        t = min(max(float(theta_deg), theta_min_deg), theta_max_deg)
        a_lo, a_hi = 2.0 * (theta_min_deg - t), 2.0 * (theta_max_deg - t)
    a_lo, a_hi = max(a_lo, -_MAX_ALPHA_DEG), min(a_hi, _MAX_ALPHA_DEG)
    al = math.radians(left_angle_deg)

    def d(alpha_deg: float) -> float:
        return cam.f_px * (math.tan(al) - math.tan(al - math.radians(alpha_deg)))

    return d(a_lo) - margin_px, d(a_hi) + margin_px


def strip_region_px(
    head: HeadGeometry, *, window_px: int = DEFAULT_WINDOW_PX, margin_px: float = MARGIN_PX
) -> tuple[int, int, int, int]:
    """The rectangle of the right image that :func:`observe` reads at any angle of the head:
    ``(x0_px, y0_px, width_px, height_px)`` in right-image pixels.

    What a recorder must store of the right frame (``frames.right`` as a ``"strip"``) for the
    replay to measure exactly what the head loop measures: the rows at the left window's
    vertical angle (more than ``window_px`` of them when ``fy_right > fy_left``, plus one for
    the bilinear resampling when the focal lengths differ) and the columns of the widest
    search range (:func:`search_range_px` with ``theta`` unknown), clipped to the image when
    its size is known.
    """
    cl, cr = head.left, head.right
    x0, y0, w, h = window_origin(cl.cx_px, cl.cy_px, window_px)
    xc_l, yc_l = x0 + (w - 1) / 2.0, y0 + (h - 1) / 2.0
    u_l = xc_l - cl.cx_px
    kx, ky = cr.f_px / cl.f_px, cr.fy / cl.fy
    resample = abs(kx - 1.0) > 1e-9 or abs(ky - 1.0) > 1e-9
    f_search = cl.f_px if resample else cr.f_px
    W = cr.width_px if cr.width_px is not None else None
    H = cr.height_px if cr.height_px is not None else None
    if head.theta_max_deg is not None:
        lo_d, hi_d = search_range_px(
            Camera(f_search, cr.cx_px, cr.cy_px),
            max(head.theta_max_deg, head.theta_min_deg),
            theta_min_deg=head.theta_min_deg,
            left_angle_deg=math.degrees(math.atan2(u_l, cl.f_px)),
            margin_px=margin_px,
        )
    else:
        if W is None:
            raise VisionError("strip_region_px: needs theta_max_deg or the right image width")
        lo_d, hi_d = -float(W), float(W)
    if not resample:
        yr0 = int(np.round(cr.cy_px + (yc_l - cl.cy_px) - (h - 1) / 2.0))
        xz = cr.cx_px + u_l
        c0 = int(np.floor(xz - hi_d - (w - 1) / 2.0))
        c1 = int(np.ceil(xz - lo_d + (w - 1) / 2.0)) + 1
        r0, r1 = yr0, yr0 + h
    else:
        xz = xc_l
        v0 = int(np.floor(xz - hi_d - (w - 1) / 2.0))
        v1 = int(np.ceil(xz - lo_d + (w - 1) / 2.0)) + 1
        xs = cr.cx_px + kx * (np.array([v0, v1 - 1], dtype=float) - cl.cx_px)
        ys = cr.cy_px + ky * (np.array([y0, y0 + h - 1], dtype=float) - cl.cy_px)
        c0, c1 = int(np.floor(xs[0])), int(np.ceil(xs[1])) + 1
        r0, r1 = int(np.floor(ys[0])), int(np.ceil(ys[1])) + 1
    c0 = max(c0, 0)
    r0 = max(r0, 0)
    if W is not None:
        c1 = min(c1, W)
    if H is not None:
        r1 = min(r1, H)
    return c0, r0, c1 - c0, r1 - r0


def match_confidence(
    score: FloatArray | float,
    second: FloatArray | float,
    texture_std: FloatArray | float,
    at_limit: FloatArray | float,
) -> FloatArray:
    """Trust in a match, in [0, 1]: the product of four terms, each in [0, 1].

    * score ``r``: ``(r - SCORE_LOW) / (SCORE_HIGH - SCORE_LOW)`` clipped (0.5 -> 0, 0.9 -> 1);
    * distinctiveness, from ``q = second / best`` (``second`` = best separate secondary
      peak): ``(AMBIGUITY_RATIO - q) / (AMBIGUITY_RATIO - DISTINCT_RATIO)`` clipped
      (q <= 0.6 -> 1, q >= 0.9, the ambiguity flag -> 0); a second peak <= 0 counts as none;
    * texture: ``(std - TEXTURE_LOW_STD) / (TEXTURE_HIGH_STD - TEXTURE_LOW_STD)`` clipped
      (2 grey levels -> 0, 8 -> 1) of the left window's grey-level standard deviation;
    * ``AT_LIMIT_FACTOR`` (0.5) when the best shift is at an end of the search range.

    Returns 0 for a score <= 0 (no correlation). Vectorized.
    """
    s = np.asarray(score, dtype=float)
    q = np.where(s > 0, np.maximum(np.asarray(second, dtype=float), 0.0) / np.where(s > 0, s, 1), 1)
    t_score = np.clip((s - SCORE_LOW) / (SCORE_HIGH - SCORE_LOW), 0.0, 1.0)
    t_dist = np.clip((AMBIGUITY_RATIO - q) / (AMBIGUITY_RATIO - DISTINCT_RATIO), 0.0, 1.0)
    std = np.asarray(texture_std, dtype=float)
    t_tex = np.clip((std - TEXTURE_LOW_STD) / (TEXTURE_HIGH_STD - TEXTURE_LOW_STD), 0.0, 1.0)
    lim = np.where(np.asarray(at_limit, dtype=float) > 0, AT_LIMIT_FACTOR, 1.0)
    return t_score * t_dist * t_tex * lim


def _confidence(score: float, second: float, std: float, at_limit: float) -> float:
    """Scalar :func:`match_confidence` (the observation's hot path; same formula)."""
    if score <= 0:
        return 0.0
    q = max(second, 0.0) / score
    t_score = min(max((score - SCORE_LOW) / (SCORE_HIGH - SCORE_LOW), 0.0), 1.0)
    t_dist = min(max((AMBIGUITY_RATIO - q) / (AMBIGUITY_RATIO - DISTINCT_RATIO), 0.0), 1.0)
    t_tex = min(max((std - TEXTURE_LOW_STD) / (TEXTURE_HIGH_STD - TEXTURE_LOW_STD), 0.0), 1.0)
    return t_score * t_dist * t_tex * (AT_LIMIT_FACTOR if at_limit > 0 else 1.0)


def _theta(theta_left_deg: float, theta_right_deg: float) -> float:
    for name, v in (("theta_left_deg", theta_left_deg), ("theta_right_deg", theta_right_deg)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise VisionError(f"observe: {name} must be a number, got {v!r}")
        if not math.isfinite(float(v)):
            raise VisionError(f"observe: {name} must be finite, got {v!r}")
    return 0.5 * (float(theta_left_deg) + float(theta_right_deg))


def _depth(theta_deg: float, baseline_m: float) -> float:
    if not math.isfinite(baseline_m) or baseline_m <= 0 or theta_deg <= 0:
        return math.inf
    # eq. 2, as vision.depth.depth_from_angle_m (without its array checks: the hot path)
    return baseline_m / (2.0 * math.tan(math.radians(theta_deg)))


def observe_windows(
    left_window: np.ndarray,
    right_window: np.ndarray,
    theta_left_deg: float,
    theta_right_deg: float,
    head: HeadGeometry,
) -> Measurement:
    """ZNCC and depth of a pair of central windows (no match: the match fields are NaN)."""
    theta = _theta(theta_left_deg, theta_right_deg)
    res = zncc(left_window, right_window)
    return Measurement(
        theta_deg=theta,
        zncc=float(res.index),
        zncc_raw=float(res.r),
        textureless=bool(res.textureless),
        depth_m=_depth(theta, head.baseline_m),
    )


def observe(
    left: np.ndarray,
    right: np.ndarray,
    theta_left_deg: float,
    theta_right_deg: float,
    head: HeadGeometry,
    *,
    window_px: int = DEFAULT_WINDOW_PX,
    match: bool = True,
    deadband_px: float = DEADBAND_PX,
    margin_px: float = MARGIN_PX,
    right_region: tuple[int, int, int, int] | None = None,
) -> Measurement:
    """The full observation of a stereo pair (see the module docstring).

    Parameters
    ----------
    left, right : ndarray, shape (H, W)
        Grey images in full-image pixel coordinates. Only the left central window and the
        right search strip are read, so a stored window/strip pasted at its place (a
        recording's ``frame(i, full=True)``) gives the same result as the full image.
    theta_left_deg, theta_right_deg : float
        Encoder angles, deg.
    head : HeadGeometry
    window_px : int
        Side of the central windows, px.
    match : bool
        Also search the left window along the right row (the match fields); False gives
        :func:`observe_windows` of the central windows.
    deadband_px : float
        ``disparity_deg`` is 0 for matches within this of zero disparity (px, >= 0).
    margin_px : float
        Search margin of :func:`search_range_px`.
    right_region : (x0_px, y0_px, width_px, height_px), optional
        The part of ``right`` that holds image data (a recording's stored strip); the
        search stays inside it.

    Raises
    ------
    VisionError
        Bad images or calibration, or a search strip that does not fit the right image.
    """
    left = np.asarray(left)
    right = np.asarray(right)
    if left.ndim != 2 or right.ndim != 2:
        raise VisionError(
            f"observe: images must be 2-D (H, W), got shapes {left.shape} and {right.shape}"
        )
    if not (isinstance(deadband_px, int | float) and deadband_px >= 0):
        raise VisionError(f"observe: deadband_px must be a number >= 0, got {deadband_px!r}")
    cl, cr = head.left, head.right
    wl = central_window(left, cl.cx_px, cl.cy_px, window_px)
    wr = central_window(right, cr.cx_px, cr.cy_px, window_px)
    base = observe_windows(wl, wr, theta_left_deg, theta_right_deg, head)
    if not match:
        return base
    theta = base.theta_deg
    x0, y0, w, h = window_origin(cl.cx_px, cl.cy_px, window_px)
    xc_l, yc_l = x0 + (w - 1) / 2.0, y0 + (h - 1) / 2.0
    u_l = xc_l - cl.cx_px
    H, W = right.shape
    rx0, ry0, rx1, ry1 = 0, 0, W, H
    if right_region is not None:
        rx0, ry0 = max(0, int(right_region[0])), max(0, int(right_region[1]))
        rx1 = min(W, int(right_region[0]) + int(right_region[2]))
        ry1 = min(H, int(right_region[1]) + int(right_region[3]))
    kx, ky = cr.f_px / cl.f_px, cr.fy / cl.fy
    resample = abs(kx - 1.0) > 1e-9 or abs(ky - 1.0) > 1e-9
    # search in "left pixels": the right image as a camera with the left's focal lengths
    # (resampled when they differ), so the window and the strip have the same scale
    f_search = cl.f_px if resample else cr.f_px
    if head.theta_max_deg is not None:
        lo_d, hi_d = search_range_px(
            Camera(f_search, cr.cx_px, cr.cy_px),
            max(head.theta_max_deg, head.theta_min_deg),
            theta_deg=theta,
            theta_min_deg=head.theta_min_deg,
            left_angle_deg=math.degrees(math.atan2(u_l, cl.f_px)),
            margin_px=margin_px,
        )
    else:
        lo_d, hi_d = -float(W), float(W)
    if not resample:
        # right rows at the same vertical offset from its principal point, zero disparity
        # at the same horizontal offset: plain slicing, sub-pixel cx handled by the search
        yr0 = int(np.round(cr.cy_px + (yc_l - cl.cy_px) - (h - 1) / 2.0))
        xz = cr.cx_px + u_l
        s0 = max(rx0, int(np.floor(xz - hi_d - (w - 1) / 2.0)))
        s1 = min(rx1, int(np.ceil(xz - lo_d + (w - 1) / 2.0)) + 1)
        if yr0 < ry0 or yr0 + h > ry1 or s1 - s0 < w:
            raise VisionError(
                f"observe: the {w}x{h} search strip at row {yr0} (columns {s0}..{s1 - 1}) "
                f"does not fit the right image's data (columns {rx0}..{rx1 - 1}, rows "
                f"{ry0}..{ry1 - 1})"
            )
        strip = right[yr0 : yr0 + h, s0:s1]
    else:
        # virtual right pixel (x', y') <- right pixel (cx_r + kx (x' - cx_l), cy_r + ky (y' - cy_l))
        xz = xc_l
        ys = cr.cy_px + ky * (np.arange(y0, y0 + h, dtype=float) - cl.cy_px)
        v0 = math.ceil(cl.cx_px + (rx0 - cr.cx_px) / kx - 1e-9)
        v1 = math.floor(cl.cx_px + (rx1 - 1 - cr.cx_px) / kx + 1e-9) + 1
        s0 = max(v0, int(np.floor(xz - hi_d - (w - 1) / 2.0)))
        s1 = min(v1, int(np.ceil(xz - lo_d + (w - 1) / 2.0)) + 1)
        if ys[0] < ry0 or ys[-1] > ry1 - 1 or s1 - s0 < w:
            raise VisionError(
                f"observe: the search strip (right rows {ys[0]:.1f}..{ys[-1]:.1f}, "
                f"{s1 - s0} columns for a {w}-px window) does not fit the right image's data "
                f"(columns {rx0}..{rx1 - 1}, rows {ry0}..{ry1 - 1})"
            )
        xs = cr.cx_px + kx * (np.arange(s0, s1, dtype=float) - cl.cx_px)
        map_x, map_y = np.meshgrid(xs.astype(np.float32), ys.astype(np.float32))
        strip = cv2.remap(
            np.asarray(right, dtype=np.float32),
            map_x,
            map_y,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
    res = search(
        wl,
        strip,
        zero_disparity_x_px=xz - s0,
        min_disparity_px=lo_d,
        max_disparity_px=hi_d,
    )
    std = float(np.asarray(wl, dtype=np.float64).std())
    if left.dtype == np.uint16:
        std *= 255.0 / 65535.0  # texture thresholds are on the 8-bit grey scale
    flat = bool(res.textureless) or std <= TEXTURE_LOW_STD
    if res.textureless:
        d_px, d_deg, score, second, at_limit, amb, conf = 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0
    else:
        d_px = float(res.disparity_px)
        x_match = xz - d_px
        if resample:
            x_match = cr.cx_px + kx * (x_match - cl.cx_px)
        alpha = math.atan2(u_l, cl.f_px) - math.atan2(x_match - cr.cx_px, cr.f_px)
        d_deg = 0.0 if abs(d_px) <= deadband_px else math.degrees(alpha) / 2.0
        score, second = float(res.score), float(res.second_score)
        at_limit, amb = float(res.at_limit), float(res.ambiguous)
        conf = _confidence(score, second, std, at_limit)
    return Measurement(
        theta_deg=theta,
        zncc=base.zncc,
        zncc_raw=base.zncc_raw,
        textureless=base.textureless,
        depth_m=base.depth_m,
        disparity_px=d_px,
        disparity_deg=d_deg,
        match_score=score,
        match_second=second,
        match_confidence=conf,
        match_ambiguous=amb,
        match_textureless=float(flat),
        match_at_limit=at_limit,
        texture_std=std,
    )


def measurement_columns(measurements: Sequence[Measurement]) -> dict[str, np.ndarray]:
    """Field name -> ``(n,)`` array over a sequence of measurements (``textureless`` bool)."""
    out: dict[str, np.ndarray] = {}
    for name in MEASUREMENT_FIELDS:
        vals = [getattr(m, name) for m in measurements]
        out[name] = np.array(vals, dtype=bool if name == "textureless" else float)
    return out


_REC_CACHE: dict[tuple[Any, ...], dict[str, np.ndarray]] = {}


def observe_recording(
    rec: Any, *, match: bool = True, window_px: int | None = None
) -> dict[str, np.ndarray]:
    """:func:`observe` of every row of a recording with frames: field -> ``(n_rows,)``.

    The head geometry comes from the recording's metadata (each camera's own ``f_px``,
    ``fy_px``, principal point; ``head.theta_min_deg``/``theta_max_deg`` for the search
    range), the window from ``meta["zncc"]["window_px"]`` (default 32 px), the encoder angles
    from the step table. Cached per process (path, rows, files' modification time).

    Raises
    ------
    DatasetError
        No frames, a row without a frame pair, or frames that do not hold the window/strip
        (one line naming the recording and the row).
    """
    if not getattr(rec, "has_frames", False):
        raise DatasetError(f"{rec.path}: no frames to observe")
    if window_px is None:
        window_px = int((rec.meta.get("zncc") or {}).get("window_px", DEFAULT_WINDOW_PX))
    try:
        stamp = (rec.path / "recording.json").stat().st_mtime
    except (OSError, TypeError, AttributeError):
        stamp = 0.0
    key = (str(rec.path), len(rec.steps), stamp, bool(match), int(window_px))
    if key in _REC_CACHE:
        return _REC_CACHE[key]
    head = HeadGeometry.from_meta(rec.meta)
    steps = rec.steps
    tl = steps["theta_left_deg"].to_numpy(float)
    tr = steps["theta_right_deg"].to_numpy(float)
    g = rec.frame_geometry("right")
    region = (g.x0_px, g.y0_px, g.width_px, g.height_px)
    out: list[Measurement] = []
    for i in range(len(steps)):
        left, right = rec.frame(i, full=True)
        if left is None or right is None:
            raise DatasetError(f"{rec.path}: row {i} has no frame pair")
        try:
            out.append(
                observe(
                    left,
                    right,
                    float(tl[i]),
                    float(tr[i]),
                    head,
                    window_px=window_px,
                    right_region=region,
                )
                if match
                else observe_windows(
                    central_window(left, head.left.cx_px, head.left.cy_px, window_px),
                    central_window(right, head.right.cx_px, head.right.cy_px, window_px),
                    float(tl[i]),
                    float(tr[i]),
                    head,
                )
            )
        except VisionError as err:
            raise DatasetError(f"{rec.path}: row {i}: cannot observe the frames: {err}") from None
    cols = measurement_columns(out)
    _REC_CACHE[key] = cols
    return cols
