"""Camera sources for the head loop, and the registry the loop gets them from.

Every source returns a :class:`StereoFrames` of 8-bit grey images. :class:`OpenCvCameras` opens
two USB cameras by index or any two paths/URLs OpenCV can read (a video file works as a
camera, which is how the tests exercise it); a failed grab is retried ``grab_retries`` times,
then :class:`~fuzzytune.errors.HeadError` is raised and the loop stops cleanly.
:class:`SimCameras` renders a rig at the encoder angles (any object with the rig's
``render``/``render_windows``/``camera_left``/``camera_right``/``baseline_m``; the simulator's
scenes are such rigs) — only the central windows, the fast path, unless ``full=True``.

The head loop opens its cameras with :func:`open_cameras`, which looks the head file's
``cameras.source`` up in a registry of factories (:func:`register_camera_source`).
``"opencv"`` is registered here; ``"sim"`` by the simulator, in
:mod:`fuzzytune.sim.head_cameras` (imported by ``fuzzytune run`` and the demo): the hardware
layer never imports the simulator.
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import numpy as np

from fuzzytune.errors import HeadError
from fuzzytune.hardware.config import CameraConfig, HeadConfig
from fuzzytune.hardware.head import Encoders

__all__ = [
    "StereoFrames",
    "CameraSource",
    "CameraSetup",
    "OpenCvCameras",
    "SimCameras",
    "register_camera_source",
    "camera_sources",
    "open_cameras",
]

log = logging.getLogger(__name__)

#: Pause between two grab attempts, s.
RETRY_PAUSE_S = 0.01


@dataclass(frozen=True)
class StereoFrames:
    """One image pair.

    Attributes
    ----------
    left, right : ndarray, shape (h, w), uint8
        Grey images (full frames, or the central windows when ``windowed``).
    time_s : float
        :func:`time.monotonic` time of the grab, s.
    windowed : bool
        The images are already the central windows.
    """

    left: np.ndarray
    right: np.ndarray
    time_s: float
    windowed: bool = False


class CameraSource(ABC):
    """Two cameras; a context manager (``close`` is idempotent)."""

    #: Intrinsics of each camera for recordings: ``f_px, cx_px, cy_px, width_px, height_px``.
    intrinsics: dict[str, dict[str, float]]
    baseline_m: float

    @abstractmethod
    def grab(self, encoders: Encoders | None = None) -> StereoFrames:
        """Grab both images (the simulator renders them at ``encoders``' angles)."""

    def close(self) -> None:  # noqa: B027 - optional hook, nothing to release by default
        """Release the devices."""

    def describe(self) -> dict[str, Any]:
        """JSON-able description for the recording metadata."""
        return {}

    def __enter__(self) -> CameraSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class OpenCvCameras(CameraSource):
    """Two OpenCV ``VideoCapture`` sources (device indices, device paths, files or URLs).

    Parameters
    ----------
    config : CameraConfig
        ``left``/``right`` sources, ``grab_retries``, ``baseline_m``, ``f_px`` (and
        optional ``cx_px``/``cy_px``).
    """

    def __init__(self, config: CameraConfig) -> None:
        import cv2

        self._cv2 = cv2
        self.config = config
        self.grab_retries = config.grab_retries
        self._caps: dict[str, Any] = {}
        try:
            for side, src in (("left", config.left), ("right", config.right)):
                cap = cv2.VideoCapture(src)
                if not cap.isOpened():
                    raise HeadError(
                        f"cameras.{side} = {src!r}: OpenCV cannot open this camera (expected a"
                        " connected device index, a device path such as /dev/video0, or a"
                        " video file)"
                    )
                self._caps[side] = cap
            w, h = self._size()
        except BaseException:
            self.close()
            raise
        self.baseline_m = float(config.baseline_m or 0.0)
        f = float(config.f_px or 0.0)
        cx = (w - 1) / 2 if config.cx_px is None else config.cx_px
        cy = (h - 1) / 2 if config.cy_px is None else config.cy_px
        self.intrinsics = {
            side: {"f_px": f, "cx_px": cx, "cy_px": cy, "width_px": w, "height_px": h}
            for side in ("left", "right")
        }

    def _size(self) -> tuple[int, int]:
        """Frame size (width, height) px: as OpenCV reports it, else from a first grab."""
        cv2 = self._cv2
        sizes = {
            (int(c.get(cv2.CAP_PROP_FRAME_WIDTH)), int(c.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            for c in self._caps.values()
        }
        if len(sizes) == 1 and min(next(iter(sizes))) > 0:
            return next(iter(sizes))
        first = self._grab_once()
        if first is None:
            raise HeadError(
                f"cameras ({self.config.left!r}, {self.config.right!r}): no first frame"
            )
        if first.left.shape != first.right.shape:
            raise HeadError(
                f"cameras: left is {first.left.shape[1]}x{first.left.shape[0]} px, right"
                f" {first.right.shape[1]}x{first.right.shape[0]} px; expected the same size"
            )
        return first.left.shape[1], first.left.shape[0]

    def _gray(self, img: np.ndarray) -> np.ndarray:
        if img.ndim == 3:
            img = self._cv2.cvtColor(img, self._cv2.COLOR_BGR2GRAY)
        if img.dtype != np.uint8:
            img = np.clip(img, 0, 255).astype(np.uint8)
        return img

    def _grab_once(self) -> StereoFrames | None:
        # grab both first (closest in time), then decode
        if not all(cap.grab() for cap in self._caps.values()):
            return None
        out = {}
        for side, cap in self._caps.items():
            ok, img = cap.retrieve()
            if not ok or img is None:
                return None
            out[side] = self._gray(img)
        return StereoFrames(out["left"], out["right"], time.monotonic())

    def grab(self, encoders: Encoders | None = None) -> StereoFrames:
        """Grab a pair; retry ``grab_retries`` times, then raise :class:`HeadError`."""
        for attempt in range(self.grab_retries + 1):
            frames = self._grab_once()
            if frames is not None:
                return frames
            log.warning(
                "cameras: grab failed (attempt %d of %d)", attempt + 1, self.grab_retries + 1
            )
            time.sleep(RETRY_PAUSE_S)
        raise HeadError(
            f"cameras ({self.config.left!r}, {self.config.right!r}): grab failed"
            f" {self.grab_retries + 1} times"
        )

    def close(self) -> None:
        for cap in self._caps.values():
            cap.release()
        self._caps = {}

    def describe(self) -> dict[str, Any]:
        return {"source": "opencv", "left": str(self.config.left), "right": str(self.config.right)}


class SimCameras(CameraSource):
    """The simulator as a camera pair: renders ``rig`` at the encoder angles.

    Parameters
    ----------
    rig : fuzzytune.sim.rig.Rig
        A scene from :func:`fuzzytune.sim.scenes.make_scene`.
    window_px : int
        Central window size, px.
    full : bool
        Render full frames instead of only the central windows.
    """

    def __init__(self, rig: Any, *, window_px: int = 64, full: bool = False) -> None:
        self.rig = rig
        self.window_px = int(window_px)
        self.full = full
        self.baseline_m = float(rig.baseline_m)
        self.intrinsics = {}
        for side, cam in (("left", rig.camera_left), ("right", rig.camera_right)):
            self.intrinsics[side] = {
                "f_px": float(cam.f_px),
                "cx_px": float(cam.cx_px),
                "cy_px": float(cam.cy_px),
                "width_px": int(cam.width_px),
                "height_px": int(cam.height_px),
            }

    def grab(self, encoders: Encoders | None = None) -> StereoFrames:
        if encoders is None:
            raise HeadError("sim cameras: grab() needs the encoder angles to render at")
        tl = max(0.0, encoders.theta_left_deg)
        tr = max(0.0, encoders.theta_right_deg)
        if self.full:
            left, right = self.rig.render(tl, tr)
        else:
            left, right = self.rig.render_windows(tl, tr, self.window_px)
        return StereoFrames(
            np.asarray(left), np.asarray(right), time.monotonic(), windowed=not self.full
        )

    def describe(self) -> dict[str, Any]:
        return {"source": "sim", "scene": getattr(self.rig, "name", "?")}


@dataclass(frozen=True)
class CameraSetup:
    """What a camera factory gives the loop.

    Attributes
    ----------
    cameras : CameraSource
        The open pair (the loop closes it).
    scene : dict
        The recording's ``scene`` metadata (``name`` at least).
    ground_truth_deg : tuple of float
        Known target angle(s), deg (a simulated scene; empty for real cameras).
    """

    cameras: CameraSource
    scene: dict[str, Any] = field(default_factory=lambda: {"name": "live"})
    ground_truth_deg: tuple[float, ...] = ()


#: A camera factory: ``factory(config, *, scene, scene_options) -> CameraSetup``.
CameraFactory = Callable[..., CameraSetup]

_FACTORIES: dict[str, CameraFactory] = {}


def register_camera_source(kind: str, factory: CameraFactory) -> None:
    """Make ``cameras.source = kind`` open cameras with ``factory`` (the last one wins).

    Parameters
    ----------
    kind : str
        The head file's ``cameras.source`` value.
    factory : callable
        ``factory(config: HeadConfig, *, scene: str | None, scene_options: Mapping)``
        returning a :class:`CameraSetup`; raises :class:`~fuzzytune.errors.HeadError` with one
        line on bad input.
    """
    _FACTORIES[kind] = factory


def camera_sources() -> tuple[str, ...]:
    """The registered ``cameras.source`` kinds."""
    return tuple(sorted(_FACTORIES))


def open_cameras(
    config: HeadConfig,
    *,
    scene: str | None = None,
    scene_options: Mapping[str, Any] | None = None,
) -> CameraSetup:
    """The cameras of a head file, from the factory registered for ``cameras.source``."""
    kind = config.cameras.source
    factory = _FACTORIES.get(kind)
    if factory is None:
        hint = (
            " (the simulator registers it: import fuzzytune.sim.head_cameras; fuzzytune run does)"
            if kind == "sim"
            else ""
        )
        raise HeadError(
            f"{config.source}: cameras.source = {kind!r}: no camera source of that kind is"
            f" registered{hint}; registered: {', '.join(camera_sources()) or 'none'}"
        )
    return factory(config, scene=scene, scene_options=dict(scene_options or {}))


def _opencv_cameras(
    config: HeadConfig, *, scene: str | None = None, scene_options: Mapping[str, Any]
) -> CameraSetup:
    if scene is not None:
        raise HeadError(f"{config.source}: --sim {scene} needs cameras.source = 'sim'")
    return CameraSetup(OpenCvCameras(config.cameras))


register_camera_source("opencv", _opencv_cameras)
