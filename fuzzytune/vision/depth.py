"""Depth from the encoders of a symmetric vergence head (paper eqs. 2-3), and angle helpers.

``Z = b / (2 tan theta)`` with ``theta`` the per-camera angle (positive inward) and ``b`` the
baseline; the vergence angle is ``2 theta``.

Saturation: ``theta = 0`` (parallel cameras) gives ``Z = inf``. A small negative ``theta`` (the
head may not diverge past 0, but encoder noise can read -0.001 deg) means the optical axes meet
*behind* the head; as a depth input that is "beyond infinity", so by default it also gives
``inf`` (``negative="inf"``); pass ``negative="error"`` to refuse it. The controller's feature
layer then clamps ``inf`` to the top of the rule base's depth range.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from fuzzytune.errors import VisionError

__all__ = [
    "depth_from_angle_m",
    "angle_for_depth_deg",
    "vergence_angle_deg",
    "residual_disparity_px",
    "delta_theta_from_disparity_deg",
    "px_per_deg",
]


def _scalar_or_array(x: np.ndarray, like) -> float | np.ndarray:
    return float(x) if np.ndim(like) == 0 else x


def _float(value: object, name: str) -> float:
    """``float(value)``, or one clear :class:`VisionError` naming ``name`` for a non-number."""
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise VisionError(f"{name} must be a number, got {value!r}") from None


def _floats(value: object, name: str) -> np.ndarray:
    """``value`` as a float64 array, or one clear :class:`VisionError` for non-numbers."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise VisionError(
            f"{name} must be a number or an array of numbers, got {value!r}"
        ) from None


def _baseline(baseline_m: float) -> float:
    b = _float(baseline_m, "baseline_m")
    if not (np.isfinite(b) and b > 0):
        raise VisionError(f"baseline_m must be finite and > 0, got {baseline_m!r}")
    return b


def depth_from_angle_m(
    theta_deg: float | np.ndarray,
    baseline_m: float,
    *,
    negative: Literal["inf", "error"] = "inf",
) -> float | np.ndarray:
    """Fixation depth of a symmetric head, ``Z = b / (2 tan theta)`` (paper eq. 2).

    Parameters
    ----------
    theta_deg : float or ndarray, shape (n,)
        Per-camera angle, degrees, positive inward; must be below 90.
    baseline_m : float
        Baseline, metres.
    negative : {"inf", "error"}
        What ``theta < 0`` gives (see the module notes).

    Returns
    -------
    float or ndarray
        Depth in metres; ``inf`` for ``theta <= 0``.

    Examples
    --------
    >>> round(depth_from_angle_m(45.0, 2.0), 12)
    1.0
    >>> depth_from_angle_m(0.0, 0.1)
    inf
    """
    b = _baseline(baseline_m)
    t = _floats(theta_deg, "depth_from_angle_m: theta_deg")
    if not np.isfinite(t).all():
        raise VisionError(f"depth_from_angle_m: theta_deg must be finite, got {theta_deg!r}")
    if (t >= 90.0).any():
        raise VisionError(f"depth_from_angle_m: theta_deg must be < 90, got {t.max()}")
    if negative == "error" and (t < 0).any():
        raise VisionError(
            f"depth_from_angle_m: theta_deg = {t.min()} < 0 (diverged past parallel); "
            "the head may not diverge past 0"
        )
    if negative not in ("inf", "error"):
        raise VisionError(
            f"depth_from_angle_m: negative must be 'inf' or 'error', got {negative!r}"
        )
    with np.errstate(divide="ignore"):
        z = np.where(t > 0, b / (2.0 * np.tan(np.radians(np.maximum(t, 0.0)))), np.inf)
    return _scalar_or_array(z, theta_deg)


def angle_for_depth_deg(depth_m: float | np.ndarray, baseline_m: float) -> float | np.ndarray:
    """Per-camera angle that fixates depth ``Z`` on the cyclopean axis, ``atan(b / (2 Z))``.

    Parameters
    ----------
    depth_m : float or ndarray
        Depth, metres, > 0; ``inf`` gives 0.
    baseline_m : float

    Returns
    -------
    float or ndarray
        Degrees, in [0, 90).
    """
    b = _baseline(baseline_m)
    z = _floats(depth_m, "angle_for_depth_deg: depth_m")
    if np.isnan(z).any() or (z <= 0).any():
        raise VisionError(
            f"angle_for_depth_deg: depth_m must be > 0 (inf allowed), got {depth_m!r}"
        )
    return _scalar_or_array(np.degrees(np.arctan(b / (2.0 * z))), depth_m)


def vergence_angle_deg(theta_deg: float | np.ndarray) -> float | np.ndarray:
    """Vergence angle between the optical axes, ``2 theta`` (paper eq. 3)."""
    return _scalar_or_array(2.0 * _floats(theta_deg, "theta_deg"), theta_deg)


def residual_disparity_px(delta_theta_deg: float | np.ndarray, f_px: float) -> float | np.ndarray:
    """Disparity of a cyclopean-axis target when each camera is ``delta`` short of it.

    With the target at per-camera angle ``theta*`` and the head at ``theta``
    (``delta = theta* - theta``), the target appears ``f tan(delta)`` right of the left
    principal point and as far left of the right one: ``d = 2 f tan(delta)``. Positive =
    must verge. Near the centre, ``2 f pi / 180`` px per degree.
    """
    f = _float(f_px, "f_px")
    if not (np.isfinite(f) and f > 0):
        raise VisionError(f"f_px must be finite and > 0, got {f_px!r}")
    d = 2.0 * f * np.tan(np.radians(_floats(delta_theta_deg, "delta_theta_deg")))
    return _scalar_or_array(d, delta_theta_deg)


def delta_theta_from_disparity_deg(
    disparity_px: float | np.ndarray, f_px: float
) -> float | np.ndarray:
    """Inverse of :func:`residual_disparity_px`: ``atan(d / (2 f))`` degrees (+ = verge more)."""
    f = _float(f_px, "f_px")
    if not (np.isfinite(f) and f > 0):
        raise VisionError(f"f_px must be finite and > 0, got {f_px!r}")
    t = np.degrees(np.arctan(_floats(disparity_px, "disparity_px") / (2.0 * f)))
    return _scalar_or_array(t, disparity_px)


def px_per_deg(f_px: float) -> float:
    """Disparity change per degree of symmetric vergence at the image centre, ``2 f pi/180``."""
    f = _float(f_px, "f_px")
    if not (np.isfinite(f) and f > 0):
        raise VisionError(f"f_px must be finite and > 0, got {f_px!r}")
    return 2.0 * f * np.pi / 180.0
