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
    rig = make_scene(name, **dict(scene_options or {}))
    meta = dict(getattr(rig, "description", {}) or {})
    meta["name"] = name
    return CameraSetup(
        SimCameras(rig, window_px=config.cameras.window_px),
        meta,
        tuple(float(t) for t in rig.ground_truth_deg),
    )


register_camera_source("sim", sim_cameras)
