"""Camera sensor model applied after the geometric warp: optics, sampling and photometry.

Pipeline for one camera (the order of a real camera):

1. geometry folded into the warp: a small roll about the optical axis (``roll_deg``) and a
   vertical misalignment (``vertical_shift_px``, output pixels, positive = image content moves
   down), so a "rectified" pair becomes as imperfect as the paper's unrectified one;
2. optical blur: Gaussian, ``blur_sigma_px`` in native (render) pixels;
3. downsampling: integer area averaging by ``downsample`` (intrinsics follow,
   :meth:`~fuzzytune.sim.camera.Intrinsics.downsampled`);
4. photometry on the 0..255 scale: ``gain * 255 * (x / 255) ** gamma + offset``;
5. additive Gaussian noise ``noise_std`` (grey levels), clipping to [0, 255] and, unless
   ``quantize=False``, rounding to uint8.

Randomness enters only through the ``rng`` argument of :meth:`SensorModel.photometric`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from fuzzytune.errors import SimError
from fuzzytune.sim.camera import Intrinsics, roll_matrix

__all__ = ["SensorModel", "IDEAL"]


_NUMERIC_FIELDS = (
    "noise_std",
    "gain",
    "offset",
    "gamma",
    "blur_sigma_px",
    "downsample",
    "vertical_shift_px",
    "roll_deg",
)


@dataclass(frozen=True)
class SensorModel:
    """Per-camera sensor parameters (all default to an ideal camera).

    Attributes
    ----------
    noise_std : float
        Standard deviation of additive Gaussian noise, grey levels (0..255 scale).
    gain, offset : float
        Photometric gain (> 0) and offset (grey levels).
    gamma : float
        Exponent applied to the normalised intensity (> 0; 1 = linear).
    blur_sigma_px : float
        Gaussian optical blur, native pixels (0 = none).
    downsample : int
        Integer area-downsampling factor (1 = none).
    vertical_shift_px : float
        Vertical misalignment in output pixels (positive = content moves down).
    roll_deg : float
        Roll about the optical axis, degrees (positive turns +x toward +y).
    quantize : bool
        Round to uint8 (True) or keep float32 (False, for tests).
    """

    noise_std: float = 0.0
    gain: float = 1.0
    offset: float = 0.0
    gamma: float = 1.0
    blur_sigma_px: float = 0.0
    downsample: int = 1
    vertical_shift_px: float = 0.0
    roll_deg: float = 0.0
    quantize: bool = True

    def __post_init__(self) -> None:
        for name in _NUMERIC_FIELDS:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise SimError(f"SensorModel.{name} must be a number, got {v!r}")
        checks = [
            ("noise_std", self.noise_std >= 0, ">= 0"),
            ("gain", self.gain > 0, "> 0"),
            ("gamma", self.gamma > 0, "> 0"),
            ("blur_sigma_px", self.blur_sigma_px >= 0, ">= 0"),
            ("roll_deg", abs(self.roll_deg) < 45, "within (-45, 45)"),
        ]
        for name, ok, want in checks:
            value = getattr(self, name)
            if not (math.isfinite(float(value)) and ok):
                raise SimError(f"SensorModel.{name} must be finite and {want}, got {value!r}")
        for name in ("offset", "vertical_shift_px"):
            if not math.isfinite(float(getattr(self, name))):
                raise SimError(f"SensorModel.{name} must be finite, got {getattr(self, name)!r}")
        if int(self.downsample) != self.downsample or self.downsample < 1:
            raise SimError(
                f"SensorModel.downsample must be an integer >= 1, got {self.downsample!r}"
            )
        object.__setattr__(self, "downsample", int(self.downsample))

    @classmethod
    def from_options(cls, options: SensorModel | dict | None) -> SensorModel:
        """Build from a SensorModel, a dict of its fields, or None (ideal)."""
        if options is None:
            return cls()
        if isinstance(options, SensorModel):
            return options
        if isinstance(options, dict):
            known = set(cls.__dataclass_fields__)
            unknown = sorted(set(options) - known)
            if unknown:
                raise SimError(
                    f"unknown sensor option(s) {unknown}; known: {', '.join(sorted(known))}"
                )
            return cls(**options)
        raise SimError(
            f"sensor must be a SensorModel, a dict or None, got {type(options).__name__}"
        )

    def to_dict(self) -> dict:
        """Plain dict of the parameters (for recording metadata)."""
        return asdict(self)

    @property
    def margin_px(self) -> int:
        """Native pixels a window must be padded with so the blur sees real neighbours."""
        return int(math.ceil(4.0 * self.blur_sigma_px)) + 1 if self.blur_sigma_px > 0 else 0

    def geometry_homography(self, native: Intrinsics) -> np.ndarray:
        """Roll about the principal point then vertical shift, native pixels, shape (3, 3)."""
        H = np.eye(3)
        if self.roll_deg:
            H = native.K @ roll_matrix(math.radians(self.roll_deg)) @ native.K_inv
        if self.vertical_shift_px:
            T = np.eye(3)
            T[1, 2] = self.vertical_shift_px * self.downsample
            H = T @ H
        return H

    def optical(self, img: np.ndarray, margin_px: int = 0) -> np.ndarray:
        """Blur, remove ``margin_px`` on every side, then area-downsample.

        Parameters
        ----------
        img : ndarray, shape (h + 2m, w + 2m), float32
            Native-resolution render with the margin.
        margin_px : int
            ``m``; usually :attr:`margin_px`.

        Returns
        -------
        ndarray, shape (h // k, w // k), float32
        """
        out = img
        if self.blur_sigma_px > 0:
            out = cv2.GaussianBlur(
                out, (0, 0), sigmaX=self.blur_sigma_px, borderType=cv2.BORDER_REFLECT
            )
        if margin_px:
            out = out[margin_px:-margin_px, margin_px:-margin_px]
        k = self.downsample
        if k > 1:
            h, w = out.shape[0] // k, out.shape[1] // k
            out = out[: h * k, : w * k].reshape(h, k, w, k).mean(axis=(1, 3), dtype=np.float32)
        return out

    def photometric(self, img: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Gain, offset, gamma, noise, clipping and quantisation of a 0..255 float image.

        Returns
        -------
        ndarray, same shape
            uint8 when :attr:`quantize`, otherwise float32.
        """
        out = np.asarray(img, dtype=np.float32)
        if self.gamma != 1.0:
            out = 255.0 * np.power(np.clip(out, 0.0, 255.0) / 255.0, self.gamma, dtype=np.float32)
        if self.gain != 1.0 or self.offset != 0.0:
            out = out * np.float32(self.gain) + np.float32(self.offset)
        if self.noise_std > 0:
            if rng is None:
                raise SimError("SensorModel: noise_std > 0 needs an rng")
            noise = rng.standard_normal(out.shape, dtype=np.float32)
            out = out + noise * np.float32(self.noise_std)
        if self.quantize:
            # clip below, then OpenCV rounds to nearest and saturates above 255
            return cv2.convertScaleAbs(np.maximum(out, 0.0, dtype=np.float32))
        return np.clip(out, 0.0, 255.0).astype(np.float32, copy=False)

    def valid_optical(self, valid: np.ndarray, margin_px: int = 0) -> np.ndarray:
        """Validity after :meth:`optical`: an output pixel is valid when all its inputs are."""
        out: np.ndarray = valid
        if margin_px:
            r = margin_px
            out = cv2.erode(out.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8))
            out = out[margin_px:-margin_px, margin_px:-margin_px].astype(bool)
        k = self.downsample
        if k > 1:
            h, w = out.shape[0] // k, out.shape[1] // k
            out = np.asarray(out[: h * k, : w * k].reshape(h, k, w, k).all(axis=(1, 3)))
        return out


IDEAL = SensorModel(quantize=True)
