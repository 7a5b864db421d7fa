"""The head driver a head file asks for: the simulated head, a dry run, or CiA 402 drives.

Kept apart from :mod:`fuzzytune.hardware.head` (the interface and the backends without CAN)
so that the interface never imports the CANopen backend that implements it.
"""

from __future__ import annotations

from pathlib import Path

from fuzzytune.errors import HeadError
from fuzzytune.hardware.config import HeadConfig
from fuzzytune.hardware.head import DryRunHead, HeadDriver, SimHead

__all__ = ["make_head"]


def make_head(
    config: HeadConfig,
    *,
    arm: bool = False,
    backend: str | None = None,
    can_log: str | Path | None = None,
) -> HeadDriver:
    """Build the driver a head file asks for.

    Parameters
    ----------
    config : HeadConfig
        The head file.
    arm : bool
        Real motion only when True; otherwise a :class:`DryRunHead` (reading the real
        encoders when the backend is CANopen).
    backend : {"canopen", "sim"}, optional
        ``"sim"`` gives a :class:`SimHead` (no CAN); default ``"canopen"``.
    can_log : path, optional
        Raw CAN traffic log (candump ``.log`` or ``.blf``) for the CANopen backend.
    """
    backend = backend or "canopen"
    if backend == "sim":
        inner: HeadDriver = SimHead(config)
        return inner if arm else DryRunHead(config)
    if backend != "canopen":
        raise HeadError(f"{config.source}: backend: expected 'canopen' or 'sim', got {backend!r}")
    from fuzzytune.hardware.canopen_head import CanopenHead  # python-can only when needed

    real = CanopenHead(config, can_log=can_log)
    return real if arm else DryRunHead(config, reader=real)
