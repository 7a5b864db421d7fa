"""Pinhole camera intrinsics, vergence rotations and the homographies they induce.

Frames (see docs/conventions.md): the head frame has its origin at the cyclopean point (midway
between the optical centres), X to the right, Y down, Z forward along the cyclopean axis. The
left camera sits at ``X = -b/2``, the right one at ``X = +b/2``. Image axes: x = column (right),
y = row (down), pixel centres at integer coordinates (OpenCV). A per-camera angle ``theta_deg``
is positive INWARD: the left camera turns right (toward +X), the right camera turns left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np

from fuzzytune.errors import SimError

__all__ = [
    "Intrinsics",
    "Side",
    "yaw_matrix",
    "roll_matrix",
    "camera_rotation",
    "rotation_homography",
    "project_points",
    "camera_centre_m",
]

Side = Literal["left", "right"]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one camera (no skew, no distortion).

    Attributes
    ----------
    f_px : float
        Horizontal focal length in pixels (``fx``).
    cx_px, cy_px : float
        Principal point in pixels (x = column, y = row).
    width_px, height_px : int
        Image size in pixels.
    fy_px : float, optional
        Vertical focal length in pixels; default ``f_px`` (square pixels). A real calibration
        rarely gives ``fy == fx`` exactly, and two cameras of one head rarely agree.
    """

    f_px: float
    cx_px: float
    cy_px: float
    width_px: int
    height_px: int
    fy_px: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.f_px) and self.f_px > 0):
            raise SimError(f"Intrinsics: f_px must be finite and > 0, got {self.f_px}")
        if self.fy_px is None:
            object.__setattr__(self, "fy_px", float(self.f_px))
        fy_px = cast(float, self.fy_px)  # set just above when it was None
        if not (math.isfinite(fy_px) and fy_px > 0):
            raise SimError(f"Intrinsics: fy_px must be finite and > 0, got {self.fy_px}")
        if not (math.isfinite(self.cx_px) and math.isfinite(self.cy_px)):
            raise SimError(f"Intrinsics: principal point must be finite, got {self.cx_px}")
        if int(self.width_px) < 1 or int(self.height_px) < 1:
            raise SimError(
                f"Intrinsics: image size must be >= 1 px, got {self.width_px}x{self.height_px}"
            )
        object.__setattr__(self, "width_px", int(self.width_px))
        object.__setattr__(self, "height_px", int(self.height_px))

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the literature's name
        """Camera matrix, shape (3, 3)."""
        return np.array(
            [[self.f_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )

    @property
    def K_inv(self) -> np.ndarray:  # noqa: N802
        """Inverse camera matrix, shape (3, 3)."""
        f, fy = self.f_px, cast(float, self.fy_px)  # never None after __post_init__
        return np.array(
            [[1.0 / f, 0.0, -self.cx_px / f], [0.0, 1.0 / fy, -self.cy_px / fy], [0.0, 0.0, 1.0]]
        )

    @property
    def size(self) -> tuple[int, int]:
        """``(width_px, height_px)``, the order OpenCV wants."""
        return (self.width_px, self.height_px)

    def downsampled(self, factor: int) -> Intrinsics:
        """Intrinsics after integer area downsampling by ``factor``.

        Output pixel ``j`` averages input pixels ``j*factor .. (j+1)*factor - 1``, so a point at
        input coordinate ``x`` lands at ``(x + 0.5) / factor - 0.5``.
        """
        k = int(factor)
        if k < 1 or k != factor:
            raise SimError(f"downsampling factor must be an integer >= 1, got {factor!r}")
        return Intrinsics(
            f_px=self.f_px / k,
            cx_px=(self.cx_px + 0.5) / k - 0.5,
            cy_px=(self.cy_px + 0.5) / k - 0.5,
            width_px=self.width_px // k,
            height_px=self.height_px // k,
            fy_px=cast(float, self.fy_px) / k,  # never None after __post_init__
        )

    def to_dict(self) -> dict[str, float | int]:
        """Plain dict (for recording metadata)."""
        return {
            "f_px": float(self.f_px),
            "cx_px": float(self.cx_px),
            "cy_px": float(self.cy_px),
            "width_px": self.width_px,
            "height_px": self.height_px,
            "fy_px": float(cast(float, self.fy_px)),  # never None after __post_init__
        }


def yaw_matrix(angle_rad: float) -> np.ndarray:
    """Rotation about the head's vertical (Y, down) axis, shape (3, 3).

    ``yaw_matrix(a) @ (0, 0, 1) = (sin a, 0, cos a)``: positive ``a`` turns a forward axis to
    the right (+X).
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def roll_matrix(angle_rad: float) -> np.ndarray:
    """Rotation about the optical (Z) axis, shape (3, 3); positive turns +X toward +Y."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _side_sign(side: str) -> float:
    if side == "left":
        return 1.0
    if side == "right":
        return -1.0
    raise SimError(f"camera side must be 'left' or 'right', got {side!r}")


def camera_rotation(theta_deg: float, side: Side) -> np.ndarray:
    """Orientation of a verged camera in its rest (parallel) frame, shape (3, 3).

    Columns are the camera's axes expressed in the head frame: a point ``X_head`` relative to
    the optical centre has camera coordinates ``R.T @ X_head``. Positive ``theta_deg`` turns
    the camera inward (left camera to +X, right camera to -X).
    """
    return yaw_matrix(_side_sign(side) * math.radians(theta_deg))


def rotation_homography(intr: Intrinsics, theta_deg: float, side: Side) -> np.ndarray:
    """Homography from the rest (parallel) image to the image of the camera turned by theta.

    ``H = K R(theta)^T K^-1`` (the camera rotates about its optical centre, so the map is exact
    for any scene depth). Use it as ``cv2.warpPerspective(rest_img, H, size)``.

    Returns
    -------
    ndarray, shape (3, 3)
        Maps homogeneous rest-image pixels to rotated-image pixels.
    """
    R = camera_rotation(theta_deg, side)
    return intr.K @ R.T @ intr.K_inv


def camera_centre_m(baseline_m: float, side: Side) -> np.ndarray:
    """Optical centre of a camera in the head frame, shape (3,), metres."""
    return np.array([-0.5 * baseline_m * _side_sign(side), 0.0, 0.0])


def project_points(
    intr: Intrinsics,
    points_m: np.ndarray,
    theta_deg: float,
    side: Side,
    baseline_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Project 3-D points into a verged camera (the exact reference for the homographies).

    Parameters
    ----------
    intr : Intrinsics
    points_m : ndarray, shape (n, 3)
        Points in metres; in the head frame when ``baseline_m`` is given, otherwise relative to
        the camera's optical centre (rest orientation).
    theta_deg : float
        Per-camera angle, positive inward.
    side : {"left", "right"}
    baseline_m : float, optional

    Returns
    -------
    px : ndarray, shape (n, 2)
        Pixel coordinates (x, y).
    in_front : ndarray, shape (n,) bool
        True where the point lies in front of the camera (z > 0).
    """
    P = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if baseline_m is not None:
        P = P - camera_centre_m(baseline_m, side)
    Pc = P @ camera_rotation(theta_deg, side)  # (R.T @ p.T).T
    z = Pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = intr.f_px * Pc[:, 0] / z + intr.cx_px
        y = intr.fy_px * Pc[:, 1] / z + intr.cy_px
    return np.stack([x, y], axis=1), z > 0
