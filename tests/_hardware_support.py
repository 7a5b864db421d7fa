"""Shared helpers of the hardware tests: the leak check and small head files."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

from fuzzytune.hardware.config import HeadConfig, load_head_config

ROOT = Path(__file__).resolve().parents[1]
SIM_HEAD = ROOT / "heads" / "sim-head.toml"


def fast_config(**overrides) -> HeadConfig:
    """The bundled sim head with a fresh virtual channel and CI-friendly timing."""
    cfg = load_head_config(SIM_HEAD)
    channel = f"test-{time.monotonic_ns()}"
    canopen = dataclasses.replace(cfg.canopen, **overrides.pop("canopen", {}))
    guard = dataclasses.replace(cfg.guard, **overrides.pop("guard", {}))
    loop = dataclasses.replace(cfg.loop, **overrides.pop("loop", {}))
    bus = dataclasses.replace(cfg.bus, channel=channel)
    return dataclasses.replace(cfg, bus=bus, canopen=canopen, guard=guard, loop=loop, **overrides)


def leak_check():
    """Generator body of an autouse fixture: every bus thread started by a test must end."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 2.0
    while True:
        extra = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not extra or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not extra, f"threads leaked by the test: {[t.name for t in extra]}"
    import can.interfaces.virtual as virtual

    leftover = [
        ch for ch in virtual.channels if str(ch).startswith("test-") and virtual.channels[ch]
    ]
    assert not leftover, f"virtual CAN channels still open: {leftover}"


def freeze_creeping(path: Path) -> Path:
    """Write a frozen controller that always verges by 0.05 deg: it never converges, so a run
    lasts until it is stopped (for the kill and interrupt tests). Returns ``path``."""
    import numpy as np

    from fuzzytune.export.freeze import Axis, freeze_function

    freeze_function(
        lambda X: np.full((len(X), 1), -0.05),
        path,
        name="creep",
        inputs=[Axis("zncc", (0.0, 1.0)), Axis("depth", (0.0, 4.0), "m")],
        outputs=[Axis("step", (-1.0, 1.0), "deg")],
        n_random=200,
        n_golden=4,
    )
    return path
