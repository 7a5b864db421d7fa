"""Shared helpers of the hardware tests: the leak check and small head files."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

import fuzzytune.sim.head_cameras  # noqa: F401 - registers cameras.source = "sim" (run_head)
from fuzzytune.hardware.config import HeadConfig, load_head_config

ROOT = Path(__file__).resolve().parents[1]
SIM_HEAD = ROOT / "heads" / "sim-head.toml"


def fast_config(**overrides) -> HeadConfig:
    """The bundled sim head with a fresh virtual channel and CI-friendly timing (SDO timeout
    1 s unless ``canopen`` overrides it)."""
    cfg = load_head_config(SIM_HEAD)
    channel = f"test-{time.monotonic_ns()}"
    # SDO: 1 s (the head file's 0.3 s is tight when 8 jobs share 2 cores; a timeout only
    # costs time when a test provokes one, and those set their own)
    canopen = {"sdo_timeout_s": 1.0, **overrides.pop("canopen", {})}
    canopen = dataclasses.replace(cfg.canopen, **canopen)
    guard = dataclasses.replace(cfg.guard, **overrides.pop("guard", {}))
    loop = dataclasses.replace(cfg.loop, **overrides.pop("loop", {}))
    bus = dataclasses.replace(cfg.bus, channel=channel)
    return dataclasses.replace(cfg, bus=bus, canopen=canopen, guard=guard, loop=loop, **overrides)


#: A vendor-like drive supervised by node guarding only (no 0x1016/0x1017).
NODE_GUARDING_EDS = ROOT / "tests" / "data" / "eds" / "node-guarding.eds"


def supervised_config(supervision: str, mode: str, **overrides) -> HeadConfig:
    """:func:`fast_config` whose drives supervise fuzzytune by ``"heartbeat"`` (the bundled
    sim dictionary) or ``"node_guarding"`` (every axis on :data:`NODE_GUARDING_EDS`, chosen
    by what that EDS offers)."""
    canopen = {"mode": mode, **overrides.pop("canopen", {})}
    cfg = fast_config(canopen=canopen, **overrides)
    if supervision == "node_guarding":
        axes = {a: dataclasses.replace(x, eds=NODE_GUARDING_EDS) for a, x in cfg.axes.items()}
        cfg = dataclasses.replace(cfg, axes=axes)
    return cfg


def supervision_timeout_s(cfg: HeadConfig) -> float:
    """The longest time a drive of ``cfg`` waits before it reacts to a silent master, s."""
    node_guarded = any(a.eds == NODE_GUARDING_EDS for a in cfg.axes.values())
    if node_guarded:
        return max(a.guard_time_s * a.life_time_factor for a in cfg.axes.values())
    return cfg.canopen.heartbeat_timeout_s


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
