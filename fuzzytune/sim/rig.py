"""The virtual binocular head: one rig interface, two rendering backends.

* :class:`StereoPairRig` turns a real rectified (parallel) stereo pair into a verging head: a
  camera turning about its optical centre sees exactly ``H = K R(theta)^T K^-1`` applied to its
  rest image, whatever the scene depth. Pixels that would come from outside the original view
  are filled with the source mean and marked invalid.
* :class:`PlanarRig` renders textured planes exactly through plane-induced homographies
  (texture -> image, ``K R^T [e1 e2 c]``), painter-ordered far to near, for any baseline, focal
  length, image size and target distance.

Both render at "native" resolution into the region needed only, then apply the per-camera
:class:`~fuzzytune.sim.sensor.SensorModel` (roll and vertical misalignment are folded into the
warp; blur, downsampling, photometry and noise follow). ``render_windows`` renders just the two
central windows through a translated homography and returns the same pixels as cutting
:func:`fuzzytune.vision.zncc.central_window` out of :meth:`Rig.render` (noise aside).

Ground truth
------------
For symmetric vergence the two optical axes meet on the cyclopean axis, and a scene point
``(X, Z)`` (head frame) has zero horizontal disparity when each camera is turned by

    phi = (atan((X + b/2) / Z) - atan((X - b/2) / Z)) / 2

(independent of Y, because the cameras only yaw). When the left camera is at ``theta`` its
central window sees a set of scene points; the window is fused at ``theta`` when many of them
have ``phi`` close to ``theta``. ``support(theta)`` is the fraction of window samples with
``|phi - theta| <= tol`` (``tol`` = the angle of ``GT_TOL_DISPARITY_PX`` native pixels of
disparity). The ground-truth angles are the local maxima of ``support`` above
``GT_MIN_SUPPORT``, refined to the median ``phi`` of the supporting samples and sorted by
support (dominant first). A window across a depth edge yields several. Angles are scanned
from 0 up to the fixation of ``GT_MIN_DEPTH_M``. A real pair without a true disparity map
estimates its targets by search instead (:func:`_estimate_ground_truth`).
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import NamedTuple, cast

import cv2
import numpy as np

from fuzzytune.errors import SimError
from fuzzytune.sim.camera import (
    Intrinsics,
    camera_centre_m,
    camera_rotation,
    rotation_homography,
    yaw_matrix,
)
from fuzzytune.sim.sensor import SensorModel
from fuzzytune.vision.zncc import window_origin

__all__ = [
    "Frames",
    "Rig",
    "StereoPairRig",
    "Plane",
    "PlanarRig",
    "GT_TOL_DISPARITY_PX",
    "GT_MIN_SUPPORT",
    "zero_disparity_angle_deg",
]

log = logging.getLogger(__name__)

#: Half-width of the ground-truth support band, in native pixels of disparity.
GT_TOL_DISPARITY_PX = 1.0
#: Minimum fraction of the central window that must be fused for an angle to count as target.
GT_MIN_SUPPORT = 0.2
#: Nearest depth the ground-truth search considers, metres (a head does not fixate nearer;
#: unrelated patches can correlate at such extreme angles).
GT_MIN_DEPTH_M = 0.25


class Frames(NamedTuple):
    """A rendered stereo frame: images (uint8 or float32) and validity masks (bool)."""

    left: np.ndarray
    right: np.ndarray
    valid_left: np.ndarray
    valid_right: np.ndarray


def zero_disparity_angle_deg(x_m: np.ndarray, z_m: np.ndarray, baseline_m: float) -> np.ndarray:
    """Per-camera angle at which a symmetric head has zero disparity on point(s) ``(X, Z)``.

    Parameters
    ----------
    x_m, z_m : array_like
        Lateral and forward coordinates in the head frame, metres (``z_m > 0``).
    baseline_m : float

    Returns
    -------
    ndarray
        Degrees; ``atan(b / (2 Z))`` on the cyclopean axis, 0 at infinity.
    """
    x = np.asarray(x_m, dtype=np.float64)
    z = np.asarray(z_m, dtype=np.float64)
    h = 0.5 * baseline_m
    return np.degrees(0.5 * (np.arctan2(x + h, z) - np.arctan2(x - h, z)))


def _check_angle(name: str, theta_deg: float) -> float:
    try:
        t = float(theta_deg)
    except (TypeError, ValueError):
        raise SimError(f"render: {name} must be a number (deg), got {theta_deg!r}") from None
    if not math.isfinite(t):
        raise SimError(f"render: {name} must be finite, got {theta_deg!r}")
    if abs(t) >= 80.0:
        raise SimError(f"render: {name} = {t} deg is outside the renderable range (-80, 80)")
    return t


def _translate(dx: float, dy: float) -> np.ndarray:
    T = np.eye(3)
    T[0, 2] = dx
    T[1, 2] = dy
    return T


class Rig(ABC):
    """A virtual binocular head (the interface of both backends).

    Attributes
    ----------
    name : str
        Scene name.
    baseline_m : float
        Distance between the optical centres, metres.
    native_left, native_right : Intrinsics
        Render-resolution cameras (before the sensor's downsampling).
    camera_left, camera_right : Intrinsics
        The cameras of the output images (after downsampling).
    sensor_left, sensor_right : SensorModel
    window_px : int
        Central window size (output pixels) used for the ground truth.
    description : dict
        JSON-able scene description for recording metadata.
    """

    name: str
    baseline_m: float
    native_left: Intrinsics
    native_right: Intrinsics
    sensor_left: SensorModel
    sensor_right: SensorModel
    window_px: int
    description: dict

    def _init_common(
        self,
        *,
        name: str,
        baseline_m: float,
        native_left: Intrinsics,
        native_right: Intrinsics,
        sensor_left: SensorModel | dict | None,
        sensor_right: SensorModel | dict | None,
        window_px: int,
        rng: np.random.Generator | int | None,
        description: dict | None,
    ) -> None:
        if not (math.isfinite(baseline_m) and baseline_m > 0):
            raise SimError(f"{name}: baseline_m must be finite and > 0, got {baseline_m!r}")
        self.name = name
        self.baseline_m = float(baseline_m)
        self.native_left = native_left
        self.native_right = native_right
        self.sensor_left = SensorModel.from_options(sensor_left)
        self.sensor_right = SensorModel.from_options(sensor_right)
        if int(window_px) < 3:
            raise SimError(f"{name}: window_px must be >= 3, got {window_px!r}")
        self.window_px = int(window_px)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.description = dict(description or {})
        self._cameras = (
            native_left.downsampled(self.sensor_left.downsample),
            native_right.downsampled(self.sensor_right.downsample),
        )
        self._gt_cache: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        self.gt_min_depth_m = GT_MIN_DEPTH_M

    @property
    def gt_max_deg(self) -> float:
        """Largest per-camera angle the ground-truth search scans (depth ``gt_min_depth_m``)."""
        return math.degrees(math.atan(0.5 * self.baseline_m / self.gt_min_depth_m))

    # ------------------------------------------------------------------ geometry
    @property
    def camera_left(self) -> Intrinsics:
        """Output intrinsics of the left camera."""
        return self._cameras[0]

    @property
    def camera_right(self) -> Intrinsics:
        """Output intrinsics of the right camera."""
        return self._cameras[1]

    def _native(self, side: str) -> tuple[Intrinsics, SensorModel]:
        if side == "left":
            return self.native_left, self.sensor_left
        return self.native_right, self.sensor_right

    @abstractmethod
    def _warp(
        self, side: str, theta_deg: float, post: np.ndarray, size: tuple[int, int]
    ) -> np.ndarray:
        """Render one camera turned by ``theta_deg`` (float32, 0..255).

        ``post`` maps the camera's native pixels to output-buffer pixels (sensor geometry and
        the region's translation); ``size`` is the buffer's ``(width, height)``.
        """

    @abstractmethod
    def _valid(
        self, side: str, theta_deg: float, post: np.ndarray, size: tuple[int, int]
    ) -> np.ndarray:
        """Validity (bool, shape (h, w)) of the buffer pixels rendered by :meth:`_warp`."""

    @abstractmethod
    def _window_phi_deg(self, theta_deg: float, size_px: int) -> np.ndarray:
        """Zero-disparity angles of the scene samples the left central window sees at theta.

        Unknown samples are NaN.
        """

    # ------------------------------------------------------------------ rendering
    def _render_region(
        self,
        side: str,
        theta_deg: float,
        region: tuple[int, int, int, int],
        want_valid: bool,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        native, sensor = self._native(side)
        x0, y0, w, h = region
        k = sensor.downsample
        m = sensor.margin_px
        nx0, ny0 = x0 * k - m, y0 * k - m
        size = (w * k + 2 * m, h * k + 2 * m)
        post = _translate(-nx0, -ny0) @ sensor.geometry_homography(native)
        img = self._warp(side, theta_deg, post, size)
        img = sensor.optical(img, m)
        out = sensor.photometric(img, self.rng)
        valid = None
        if want_valid:
            v = self._valid(side, theta_deg, post, size)
            valid = sensor.valid_optical(v, m)
        return out, valid

    def render_frames(self, theta_left_deg: float, theta_right_deg: float) -> Frames:
        """Render both full images and their validity masks.

        Returns
        -------
        Frames
            ``left``/``right`` uint8 (float32 when the sensor does not quantise), shape
            ``(camera.height_px, camera.width_px)``; ``valid_*`` bool, same shape.
        """
        tl = _check_angle("theta_left_deg", theta_left_deg)
        tr = _check_angle("theta_right_deg", theta_right_deg)
        cl, cr = self.camera_left, self.camera_right
        left, vl = self._render_region("left", tl, (0, 0, cl.width_px, cl.height_px), True)
        right, vr = self._render_region("right", tr, (0, 0, cr.width_px, cr.height_px), True)
        assert vl is not None and vr is not None  # want_valid=True
        return Frames(left, right, vl, vr)

    def render(
        self, theta_left_deg: float, theta_right_deg: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Render both cameras turned inward by the given angles (degrees).

        Returns
        -------
        (left, right) : ndarray, shape (height_px, width_px), uint8
        """
        tl = _check_angle("theta_left_deg", theta_left_deg)
        tr = _check_angle("theta_right_deg", theta_right_deg)
        cl, cr = self.camera_left, self.camera_right
        left, _ = self._render_region("left", tl, (0, 0, cl.width_px, cl.height_px), False)
        right, _ = self._render_region("right", tr, (0, 0, cr.width_px, cr.height_px), False)
        return left, right

    def render_region(
        self, side: str, theta_deg: float, region: tuple[int, int, int, int]
    ) -> np.ndarray:
        """Render one rectangle ``(x0, y0, w, h)`` of one camera's output image.

        The pixels equal those of :meth:`render` at the same place (noise aside: each call
        draws its own), at the cost of the rectangle only: what a logger storing windows and
        search strips of a 1280x960 head needs.
        """
        if side not in ("left", "right"):
            raise SimError(f"camera side must be 'left' or 'right', got {side!r}")
        t = _check_angle(f"theta_{side}_deg", theta_deg)
        cam = self.camera_left if side == "left" else self.camera_right
        x0, y0, w, h = (int(v) for v in region)
        if w < 1 or h < 1 or x0 < 0 or y0 < 0 or x0 + w > cam.width_px or y0 + h > cam.height_px:
            raise SimError(
                f"{self.name}: region {(x0, y0, w, h)} is not inside the "
                f"{cam.width_px}x{cam.height_px} {side} image"
            )
        out, _ = self._render_region(side, t, (x0, y0, w, h), False)
        return out

    def window_region(
        self, side: str, size_px: int | tuple[int, int] | None = None
    ) -> tuple[int, int, int, int]:
        """``(x0, y0, w, h)`` of the central window in the output image of ``side``."""
        if side not in ("left", "right"):
            raise SimError(f"camera side must be 'left' or 'right', got {side!r}")
        cam = self.camera_left if side == "left" else self.camera_right
        x0, y0, w, h = window_origin(
            cam.cx_px, cam.cy_px, self.window_px if size_px is None else size_px
        )
        if x0 < 0 or y0 < 0 or x0 + w > cam.width_px or y0 + h > cam.height_px:
            raise SimError(
                f"{self.name}: a {w}x{h} central window does not fit the "
                f"{cam.width_px}x{cam.height_px} {side} image"
            )
        return x0, y0, w, h

    def render_windows(
        self,
        theta_left_deg: float,
        theta_right_deg: float,
        size_px: int | tuple[int, int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Render only the central windows (fast path).

        Parameters
        ----------
        theta_left_deg, theta_right_deg : float
            Per-camera angles, positive inward.
        size_px : int or (width, height), optional
            Window size in output pixels; default :attr:`window_px`.

        Returns
        -------
        (left_window, right_window) : ndarray, shape (h, w)
            Identical to ``central_window(render(...)[i], cx, cy, size_px)`` (noise aside).
        """
        tl = _check_angle("theta_left_deg", theta_left_deg)
        tr = _check_angle("theta_right_deg", theta_right_deg)
        left, _ = self._render_region("left", tl, self.window_region("left", size_px), False)
        right, _ = self._render_region("right", tr, self.window_region("right", size_px), False)
        return left, right

    def render_strips(
        self,
        theta_left_deg: float,
        theta_right_deg: float,
        size_px: int | None = None,
        max_disparity_px: int = 32,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Render the left central window and a right search strip for :mod:`disparity`.

        Returns
        -------
        left_window : ndarray, shape (s, s)
        right_strip : ndarray, shape (s, s + 2 * max_disparity_px)
        zero_disparity_x_px : float
            Strip x-coordinate of a window-centre match at zero disparity; pass it to
            ``fuzzytune.vision.disparity.search(..., zero_disparity_x_px=...)``.
        """
        tl = _check_angle("theta_left_deg", theta_left_deg)
        tr = _check_angle("theta_right_deg", theta_right_deg)
        size = self.window_px if size_px is None else int(size_px)
        D = int(max_disparity_px)
        xl, yl, w, h = self.window_region("left", size)
        left, _ = self._render_region("left", tl, (xl, yl, w, h), False)
        cr, cl = self.camera_right, self.camera_left
        # right strip centred (to the rounding) where a zero-disparity match lies
        xr_centre = cr.cx_px + (xl + (w - 1) / 2.0 - cl.cx_px)
        xr0 = int(round(xr_centre - (w - 1) / 2.0)) - D
        yr0 = int(round(cr.cy_px + (yl + (h - 1) / 2.0 - cl.cy_px) - (h - 1) / 2.0))
        if D < 0 or xr0 < 0 or yr0 < 0 or xr0 + w + 2 * D > cr.width_px or yr0 + h > cr.height_px:
            raise SimError(
                f"{self.name}: a {w + 2 * D}x{h} search strip (window {w}, max_disparity_px {D}) "
                f"does not fit the {cr.width_px}x{cr.height_px} right image"
            )
        right, _ = self._render_region("right", tr, (xr0, yr0, w + 2 * D, h), False)
        return left, right, xr_centre - xr0

    # ------------------------------------------------------------------ ground truth
    def support_deg(self, theta_deg: np.ndarray, size_px: int | None = None) -> np.ndarray:
        """Fraction of the central window fused at each per-camera angle (see module notes).

        Parameters
        ----------
        theta_deg : array_like, shape (n,)
        size_px : int, optional

        Returns
        -------
        ndarray, shape (n,), in [0, 1]
        """
        size = self.window_px if size_px is None else int(size_px)
        tol = math.degrees(math.atan(GT_TOL_DISPARITY_PX / (2.0 * self.native_left.f_px)))
        out = []
        for t in np.atleast_1d(np.asarray(theta_deg, dtype=np.float64)):
            phi = self._window_phi_deg(float(t), size)
            n = phi.size
            known = phi[np.isfinite(phi)]
            out.append(np.count_nonzero(np.abs(known - t) <= tol) / n if n else 0.0)
        return np.asarray(out)

    def ground_truth_for_window(
        self, size_px: int | None = None
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Target per-camera angles for a central window, and their support.

        Returns
        -------
        angles_deg : tuple of float
            Dominant first; empty when nothing in the scene can be fused.
        support : tuple of float
            Fraction of the window fused at each angle.
        """
        size = self.window_px if size_px is None else int(size_px)
        if size in self._gt_cache:
            return self._gt_cache[size]
        tol = math.degrees(math.atan(GT_TOL_DISPARITY_PX / (2.0 * self.native_left.f_px)))
        step = tol / 4.0
        grid = np.arange(0.0, self.gt_max_deg + step, step)
        sup = self.support_deg(grid, size)
        found: list[tuple[float, float]] = []
        for i in range(grid.size):
            s = sup[i]
            if s < GT_MIN_SUPPORT:
                continue
            lo, hi = max(0, i - 4), min(grid.size, i + 5)
            if s < sup[lo:hi].max() or (i > lo and sup[i - 1] == s):
                continue  # not a (first) local maximum within +-tol
            phi = self._window_phi_deg(float(grid[i]), size)
            near = phi[np.isfinite(phi) & (np.abs(phi - grid[i]) <= tol)]
            found.append((float(np.median(near)), float(s)))
        found.sort(key=lambda p: -p[1])
        merged: list[tuple[float, float]] = []
        for a, s in found:  # one target per +-tol (plateaus give several maxima)
            if all(abs(a - m) > tol for m, _ in merged):
                merged.append((a, s))
        # a surface under the cyclopean axis: its exact fixation angle replaces the median
        for axis in self._axis_targets_deg():
            for k, (a, s) in enumerate(merged):
                if abs(a - axis) <= tol:
                    merged[k] = (axis, s)
        result = (tuple(a for a, _ in merged), tuple(s for _, s in merged))
        self._gt_cache[size] = result
        return result

    @property
    def ground_truth_deg(self) -> tuple[float, ...]:
        """Target per-camera angle(s) for the central window of :attr:`window_px`, degrees."""
        return self.ground_truth_for_window()[0]

    def _axis_targets_deg(self) -> tuple[float, ...]:
        """Exact fixation angles of what the cyclopean axis meets (empty when unknown)."""
        return ()

    def _left_window_rest_px(self, theta_deg: float, size_px: int, n: int = 16) -> np.ndarray:
        """Rest-image (native, unrotated, no sensor geometry) pixels under the left window."""
        x0, y0, w, h = self.window_region("left", size_px)
        k = self.sensor_left.downsample
        us = (np.arange(n) + 0.5) / n * w - 0.5 + x0
        vs = (np.arange(n) + 0.5) / n * h - 0.5 + y0
        U, V = np.meshgrid((us + 0.5) * k - 0.5, (vs + 0.5) * k - 0.5)
        p = np.stack([U.ravel(), V.ravel(), np.ones(U.size)])
        K = self.native_left.K
        Hinv = K @ camera_rotation(theta_deg, "left") @ self.native_left.K_inv
        q = Hinv @ p
        return (q[:2] / q[2]).T

    def __repr__(self) -> str:
        c = self.camera_left
        return (
            f"{type(self).__name__}(name={self.name!r}, baseline_m={self.baseline_m:g}, "
            f"f_px={c.f_px:g}, size={c.width_px}x{c.height_px})"
        )


# ====================================================================== backend 1
class StereoPairRig(Rig):
    """A verging head made from a real rectified parallel stereo pair.

    Parameters
    ----------
    left, right : ndarray, shape (H, W)
        Rest (parallel) images, grey levels 0..255 (uint8 or float).
    intr_left, intr_right : Intrinsics
        Their intrinsics (rectified: same f and cy; cx may differ, e.g. Middlebury ``doffs``).
    baseline_m : float
    disparity_px : ndarray, shape (H, W), optional
        Left-image disparity ``x_left - x_right`` in raw pixel coordinates (NaN/inf unknown),
        used for the ground truth. Without it the ground truth is estimated with
        :func:`fuzzytune.vision.disparity.search` on the unrotated pair.
    sensor_left, sensor_right : SensorModel or dict, optional
    window_px : int
        Central window (output pixels) for the ground truth.
    fill : float, optional
        Grey level of pixels from outside the original view; default the image's mean.
    rng : numpy Generator, int or None
        Sensor noise.
    name : str
    description : dict, optional
    """

    def __init__(
        self,
        left: np.ndarray,
        right: np.ndarray,
        intr_left: Intrinsics,
        intr_right: Intrinsics,
        baseline_m: float,
        *,
        disparity_px: np.ndarray | None = None,
        sensor_left: SensorModel | dict | None = None,
        sensor_right: SensorModel | dict | None = None,
        window_px: int = 64,
        fill: float | None = None,
        rng: np.random.Generator | int | None = None,
        name: str = "stereo-pair",
        description: dict | None = None,
    ) -> None:
        imgs = []
        for label, img, intr in (("left", left, intr_left), ("right", right, intr_right)):
            a = np.asarray(img)
            if a.ndim != 2:
                raise SimError(f"{name}: {label} image must be grey (H, W), got shape {a.shape}")
            if a.shape != (intr.height_px, intr.width_px):
                raise SimError(
                    f"{name}: {label} image is {a.shape[1]}x{a.shape[0]} but its intrinsics say "
                    f"{intr.width_px}x{intr.height_px}"
                )
            a = a.astype(np.float32)
            if not np.isfinite(a).all():
                raise SimError(f"{name}: {label} image contains NaN or inf")
            imgs.append(np.ascontiguousarray(a))
        if abs(intr_left.f_px - intr_right.f_px) > 1e-6 * intr_left.f_px:
            raise SimError(
                f"{name}: a rectified pair needs equal focal lengths, got "
                f"{intr_left.f_px} and {intr_right.f_px}"
            )
        self._src = {"left": imgs[0], "right": imgs[1]}
        self._fill = {
            "left": float(imgs[0].mean()) if fill is None else float(fill),
            "right": float(imgs[1].mean()) if fill is None else float(fill),
        }
        self._disparity = None
        if disparity_px is not None:
            d = np.asarray(disparity_px, dtype=np.float64)
            if d.shape != imgs[0].shape:
                raise SimError(
                    f"{name}: disparity map shape {d.shape} differs from the image {imgs[0].shape}"
                )
            self._disparity = np.where(np.isfinite(d), d, np.nan)
        self._init_common(
            name=name,
            baseline_m=baseline_m,
            native_left=intr_left,
            native_right=intr_right,
            sensor_left=sensor_left,
            sensor_right=sensor_right,
            window_px=window_px,
            rng=rng,
            description=description,
        )

    @property
    def has_disparity_map(self) -> bool:
        """True when the ground truth comes from a true disparity map."""
        return self._disparity is not None

    def _matrix(self, side: str, theta_deg: float, post: np.ndarray) -> np.ndarray:
        native, _ = self._native(side)
        return post @ rotation_homography(native, theta_deg, side)  # type: ignore[arg-type]

    def _warp(self, side, theta_deg, post, size):
        M = self._matrix(side, theta_deg, post)
        return cv2.warpPerspective(
            self._src[side],
            M,
            size,
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=self._fill[side],
        )

    def _valid(self, side, theta_deg, post, size):
        M = self._matrix(side, theta_deg, post)
        w, h = size
        U, V = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        q = np.linalg.inv(M) @ np.stack([U.ravel(), V.ravel(), np.ones(U.size)])
        x, y = q[0] / q[2], q[1] / q[2]
        H, W = self._src[side].shape
        ok = (q[2] > 0) & (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)
        return ok.reshape(h, w)

    def _phi_from_disparity(self, rest_px: np.ndarray, disp: np.ndarray) -> np.ndarray:
        """Zero-disparity angles of rest-left pixels with raw disparities ``disp``."""
        L, R = self.native_left, self.native_right
        xl = rest_px[:, 0]
        xr = xl - disp
        aL = np.arctan((xl - L.cx_px) / L.f_px)
        aR = np.arctan((xr - R.cx_px) / R.f_px)
        return np.degrees(0.5 * (aL - aR))

    def ground_truth_for_window(self, size_px=None):
        """Target angles and support; estimated by search when there is no disparity map.

        With a true disparity map see :meth:`Rig.ground_truth_for_window`; without one,
        :func:`_estimate_ground_truth` (support = match score).
        """
        if self._disparity is not None:
            return super().ground_truth_for_window(size_px)
        size = self.window_px if size_px is None else int(size_px)
        if size not in self._gt_cache:
            self._gt_cache[size] = _estimate_ground_truth(self, size)
        return self._gt_cache[size]

    def _window_phi_deg(self, theta_deg, size_px):
        if self._disparity is None:
            raise SimError(
                f"{self.name}: no true disparity map, so no per-pixel support; the ground truth "
                "is estimated by search instead (see ground_truth_for_window)"
            )
        rest = self._left_window_rest_px(theta_deg, size_px)
        dmap = self._disparity
        H, W = dmap.shape
        xi = np.rint(rest[:, 0]).astype(int)
        yi = np.rint(rest[:, 1]).astype(int)
        inside = (xi >= 0) & (xi < W) & (yi >= 0) & (yi < H)
        d = np.full(rest.shape[0], np.nan)
        d[inside] = dmap[yi[inside], xi[inside]]
        return self._phi_from_disparity(rest, d)


def _estimate_ground_truth(
    rig: StereoPairRig, size_px: int, min_score: float = 0.5
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Target angles of a pair without true disparity, from our own search on the rest pair.

    For each candidate angle ``theta`` (grid of one pixel of disparity), the rest-image left
    window the rotated left camera would centre on (``x = cx + f tan(theta)``) is matched along
    the right image's row with :func:`fuzzytune.vision.disparity.search`, over disparities
    within 3 deg of ``2 f tan(theta)``. Its zero-disparity angle ``phi(theta)`` gives
    ``g = phi - theta``; targets are the continuous downward zero crossings of ``g`` (stable
    fixation points, where a vergence controller converges), linearly interpolated, with
    confident matches on both sides. The "support" returned is the match score ``r``.
    """
    from fuzzytune.vision.disparity import search

    L, R = rig.native_left, rig.native_right
    left, right = rig._src["left"], rig._src["right"]
    H, W = left.shape
    w = size_px * rig.sensor_left.downsample
    f = L.f_px
    step = math.degrees(math.atan(1.0 / (2.0 * f)))
    band = 2.0 * f * math.tan(math.radians(3.0))
    rows = []
    for t in np.arange(0.0, rig.gt_max_deg + step, step):
        xc = L.cx_px + f * math.tan(math.radians(t))
        x0, y0, ww, hh = window_origin(xc, L.cy_px, w)
        if x0 < 0 or y0 < 0 or x0 + ww > W or y0 + hh > H:
            break
        xcl = x0 + (ww - 1) / 2.0  # actual window centre
        d_expect = 2.0 * f * math.tan(math.radians(t))
        # right-image x of the window centre at zero principal-point disparity
        xz = R.cx_px + (xcl - L.cx_px)
        s0 = max(0, int(math.floor(xz - d_expect - band - (ww - 1) / 2.0)))
        s1 = min(W, int(math.ceil(xz - d_expect + band + (ww - 1) / 2.0)) + 1)
        if s1 - s0 < ww + 2:
            break
        res = search(
            left[y0 : y0 + hh, x0 : x0 + ww],
            right[y0 : y0 + hh, s0:s1],
            zero_disparity_x_px=xz - s0,
        )
        ok = not (res.textureless or res.ambiguous or res.at_limit) and res.score >= min_score
        aL = math.atan((xcl - L.cx_px) / f)
        aR = math.atan((xcl - L.cx_px - res.disparity_px) / f)
        phi = math.degrees(0.5 * (aL - aR))
        rows.append((t, phi - t, ok, res.score))
    found: list[tuple[float, float]] = []
    for (t0, g0, ok0, s0_), (t1, g1, ok1, s1_) in zip(rows, rows[1:]):
        if ok0 and ok1 and g0 > 0 >= g1 and (g0 - g1) <= 4.0 * step:
            t = t0 + (t1 - t0) * g0 / (g0 - g1)
            found.append((float(t), float(min(s0_, s1_))))
    log.info(
        "%s: ground truth estimated by ZNCC search on the unrotated pair: %s",
        rig.name,
        [round(a, 3) for a, _ in found],
    )
    found.sort(key=lambda p: -p[1])
    return tuple(a for a, _ in found), tuple(s for _, s in found)


# ====================================================================== backend 2
@dataclass(frozen=True, eq=False)
class Plane:
    """A textured rectangle in the head frame.

    Attributes
    ----------
    texture : ndarray, shape (th, tw)
        Grey levels 0..255.
    centre_m : tuple of float
        ``(X, Y, Z)`` of the rectangle's centre, metres (Z forward, > 0).
    width_m, height_m : float
        Size of the rectangle.
    yaw_deg : float
        Rotation about the vertical axis (0 = fronto-parallel, facing the head).
    name : str
    """

    texture: np.ndarray = field(repr=False)
    centre_m: tuple[float, float, float]
    width_m: float
    height_m: float
    yaw_deg: float = 0.0
    name: str = "plane"

    def __post_init__(self) -> None:
        t = np.asarray(self.texture)
        if t.ndim != 2 or min(t.shape) < 2:
            raise SimError(f"plane {self.name!r}: texture must be a 2-D grey image, got {t.shape}")
        c = tuple(float(v) for v in self.centre_m)
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise SimError(f"plane {self.name!r}: centre_m must be 3 finite numbers, got {c}")
        if c[2] <= 0:
            raise SimError(f"plane {self.name!r}: centre must be in front (Z > 0), got Z={c[2]}")
        for k in ("width_m", "height_m"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v > 0):
                raise SimError(f"plane {self.name!r}: {k} must be > 0, got {v}")
        object.__setattr__(self, "centre_m", c)
        object.__setattr__(self, "texture", np.ascontiguousarray(t, dtype=np.float32))

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors ``(e1 along width, e2 along height (down), normal toward the head)``."""
        R = yaw_matrix(math.radians(self.yaw_deg))
        return R[:, 0], R[:, 1], -R[:, 2]

    def corners_m(self) -> np.ndarray:
        """The four corners, shape (4, 3), head frame."""
        e1, e2, _ = self.axes
        c = np.asarray(self.centre_m)
        hw, hh = 0.5 * self.width_m, 0.5 * self.height_m
        return np.array(
            [c + sx * hw * e1 + sy * hh * e2 for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        )

    def texture_to_head(self) -> np.ndarray:
        """Map homogeneous texture pixels ``(s, t, 1)`` to head-frame points, shape (3, 3)."""
        th, tw = self.texture.shape
        e1, e2, _ = self.axes
        a1 = e1 * self.width_m / tw
        a2 = e2 * self.height_m / th
        a3 = (
            np.asarray(self.centre_m)
            + (0.5 / tw - 0.5) * self.width_m * e1
            + (0.5 / th - 0.5) * self.height_m * e2
        )
        return np.stack([a1, a2, a3], axis=1)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Ray parameter of the hit with this rectangle (inf where missed), shape (n,)."""
        e1, e2, n = self.axes
        c = np.asarray(self.centre_m)
        denom = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            s = ((c - origin) @ n) / denom
        P = origin + s[:, None] * dirs
        u = (P - c) @ e1
        v = (P - c) @ e2
        hit = (s > 0) & (np.abs(u) <= 0.5 * self.width_m) & (np.abs(v) <= 0.5 * self.height_m)
        return np.where(hit, s, np.inf)


class PlanarRig(Rig):
    """A verging head looking at textured planes, rendered exactly by homographies.

    Parameters
    ----------
    planes : sequence of Plane
        Drawn far to near (painter's order by centre distance).
    camera : Intrinsics
        Native intrinsics of both cameras (``camera_right`` may differ via ``camera_right``).
    baseline_m : float
    camera_right : Intrinsics, optional
    background : float
        Grey level where no plane is seen.
    sensor_left, sensor_right, window_px, rng, name, description
        As :class:`StereoPairRig`.
    """

    def __init__(
        self,
        planes: list[Plane] | tuple[Plane, ...],
        camera: Intrinsics,
        baseline_m: float,
        *,
        camera_right: Intrinsics | None = None,
        background: float = 128.0,
        sensor_left: SensorModel | dict | None = None,
        sensor_right: SensorModel | dict | None = None,
        window_px: int = 32,
        rng: np.random.Generator | int | None = None,
        name: str = "planar",
        description: dict | None = None,
    ) -> None:
        if not planes:
            raise SimError(f"{name}: a planar scene needs at least one plane")
        self._init_common(
            name=name,
            baseline_m=baseline_m,
            native_left=camera,
            native_right=camera_right or camera,
            sensor_left=sensor_left,
            sensor_right=sensor_right,
            window_px=window_px,
            rng=rng,
            description=description,
        )
        self.background = float(background)
        ordered = sorted(planes, key=lambda p: -float(np.linalg.norm(p.centre_m)))
        self.planes = tuple(self._prefilter(p) for p in ordered)
        self._stacks = [
            np.ascontiguousarray(np.dstack([p.texture, np.ones_like(p.texture)]), dtype=np.float32)
            for p in self.planes
        ]
        # per-plane constants of the hot path
        self._tex2head = [p.texture_to_head() for p in self.planes]
        self._corners = [p.corners_m() for p in self.planes]

    def move_plane(self, name: str, distance_m: float) -> None:
        """Move the plane called ``name`` along the head's Z axis to ``distance_m``.

        A target moving in depth (``fuzzytune.plants.stereo_head``): its X, Y, size, yaw and
        (already prefiltered) texture are kept; the painter's order is sorted again, and the
        ground-truth cache is cleared. Nothing else of the rig changes.
        """
        hits = [i for i, p in enumerate(self.planes) if p.name == name]
        if not hits:
            raise SimError(
                f"{self.name}: no plane {name!r}; planes: {', '.join(p.name for p in self.planes)}"
            )
        d = float(distance_m)
        if not (math.isfinite(d) and d > 0):
            raise SimError(f"{self.name}: plane {name!r} needs a distance > 0, got {distance_m!r}")
        i = hits[0]
        p = self.planes[i]
        moved = Plane(
            p.texture, (p.centre_m[0], p.centre_m[1], d), p.width_m, p.height_m, p.yaw_deg, p.name
        )
        planes = list(self.planes)
        planes[i] = moved
        stacks = list(self._stacks)
        order = sorted(range(len(planes)), key=lambda k: -float(np.linalg.norm(planes[k].centre_m)))
        self.planes = tuple(planes[k] for k in order)
        self._stacks = [stacks[k] for k in order]
        self._tex2head = [q.texture_to_head() for q in self.planes]
        self._corners = [q.corners_m() for q in self.planes]
        cache = getattr(self, "_gt_cache", None)
        if isinstance(cache, dict):
            cache.clear()

    def _prefilter(self, plane: Plane) -> Plane:
        """Area-reduce a texture whose texels would be smaller than a native pixel."""
        th, tw = plane.texture.shape
        z = float(np.linalg.norm(plane.centre_m))
        texel_px = self.native_left.f_px * (plane.width_m / tw) / z
        if texel_px >= 1.0:
            return plane
        scale = max(texel_px, 2.0 / min(th, tw))
        nw, nh = max(2, int(round(tw * scale))), max(2, int(round(th * scale)))
        small = cv2.resize(plane.texture, (nw, nh), interpolation=cv2.INTER_AREA)
        return Plane(
            small, plane.centre_m, plane.width_m, plane.height_m, plane.yaw_deg, plane.name
        )

    def _plane_matrix(self, i: int, side: str, theta_deg: float, post: np.ndarray) -> np.ndarray:
        native, _ = self._native(side)
        plane = self.planes[i]
        R = camera_rotation(theta_deg, side)  # type: ignore[arg-type]
        c = camera_centre_m(self.baseline_m, side)  # type: ignore[arg-type]
        depth = (self._corners[i] - c) @ R[:, 2]
        if np.any(depth <= 1e-6):
            raise SimError(
                f"{self.name}: plane {plane.name!r} reaches behind the {side} camera at "
                f"theta={theta_deg:g} deg; move it further or make it smaller"
            )
        A = self._tex2head[i].copy()
        A[:, 2] -= c
        return post @ native.K @ R.T @ A

    def _warp(self, side, theta_deg, post, size):
        w, h = size
        out = np.full((h, w), self.background, dtype=np.float32)
        for i, stack in enumerate(self._stacks):
            M = self._plane_matrix(i, side, theta_deg, post)
            warped = cv2.warpPerspective(
                stack,
                M,
                size,
                flags=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=0,
            )
            alpha = warped[:, :, 1]
            out += alpha * (warped[:, :, 0] - out)
        return out

    def _valid(self, side, theta_deg, post, size):
        w, h = size
        return np.ones((h, w), dtype=bool)

    def _axis_targets_deg(self):
        origin = np.zeros(3)
        axis = np.array([[0.0, 0.0, 1.0]])
        hits = [float(p.intersect(origin, axis)[0]) for p in self.planes]
        z = min(hits)
        if not math.isfinite(z):
            return ()
        return (math.degrees(math.atan(0.5 * self.baseline_m / z)),)

    def _window_phi_deg(self, theta_deg, size_px):
        rest = self._left_window_rest_px(theta_deg, size_px)
        L = self.native_left
        dirs = np.stack(
            [
                (rest[:, 0] - L.cx_px) / L.f_px,
                (rest[:, 1] - L.cy_px) / cast(float, L.fy_px),
                np.ones(len(rest)),
            ],
            axis=1,
        )
        origin = camera_centre_m(self.baseline_m, "left")
        s = np.full(len(rest), np.inf)
        for p in self.planes:
            s = np.minimum(s, p.intersect(origin, dirs))
        P = origin + np.where(np.isfinite(s), s, np.nan)[:, None] * dirs
        return zero_disparity_angle_deg(P[:, 0], P[:, 2], self.baseline_m)
