"""The simulator as the head loop's cameras: registers the ``"sim"`` camera source.

:func:`sim_cameras` renders a :func:`fuzzytune.sim.scenes.make_scene` scene at the encoder
angles (:class:`fuzzytune.hardware.cameras.SimCameras`). Importing this module registers it
with :func:`fuzzytune.hardware.cameras.register_camera_source`; ``fuzzytune run`` and the demo
import it. It is the simulator's adapter to the hardware layer: it imports ``hardware``, never
the other way round (``tests/test_architecture.py`` puts it at the hardware's layer).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from fuzzytune.errors import HeadError
from fuzzytune.hardware.cameras import CameraSetup, SimCameras, register_camera_source
from fuzzytune.hardware.config import HeadConfig

__all__ = ["sim_cameras"]

#: Ground truth of the scenes built so far, by (scene, options). A scene's ground truth is
#: its geometry seen through the central window (``rng`` draws only the sensor noise), fixed
#: by its name and options, and takes about half a second to compute; every run rebuilds
#: its rig, so runs of the same scene (a test suite, a bench session) compute it once.
#: Only options that are plain scalars are keys; any other option (a sensor model, a
#: generator) computes it afresh.
_GROUND_TRUTH: dict[tuple, tuple[float, ...]] = {}


def _ground_truth_key(name: str, options: Mapping[str, Any]) -> tuple | None:
    items = []
    for key, value in sorted(options.items()):
        if value is not None and not isinstance(value, bool | int | float | str):
            return None
        items.append((key, type(value).__name__, value))
    return (name, tuple(items))


def sim_cameras(
    config: HeadConfig,
    *,
    scene: str | None = None,
    scene_options: Mapping[str, Any] | None = None,
) -> CameraSetup:
    """Sim cameras for a head file: ``scene`` (default ``[sim] scene``) with its options.

    Returns
    -------
    CameraSetup
        The cameras, the scene's description (``name`` = the scene) and its ground truth.
    """
    from fuzzytune.sim.scenes import make_scene

    name = scene or (config.sim.scene if config.sim else None)
    if not name:
        raise HeadError(f"{config.source}: cameras.source = 'sim' needs a scene (--sim)")
    options = dict(scene_options or {})
    rig = make_scene(name, **options)
    meta = dict(getattr(rig, "description", {}) or {})
    meta["name"] = name
    key = _ground_truth_key(name, options)
    truth = _GROUND_TRUTH.get(key) if key is not None else None
    if truth is None:
        truth = tuple(float(t) for t in rig.ground_truth_deg)
        if key is not None:
            _GROUND_TRUTH[key] = truth
    return CameraSetup(SimCameras(rig, window_px=config.cameras.window_px), meta, truth)


register_camera_source("sim", sim_cameras)
