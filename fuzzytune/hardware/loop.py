"""The closed vergence loop on a head (paper Section IV), recorded as it runs.

Each step: read the encoders → grab both images → the controller's inputs through
:mod:`fuzzytune.observation` (ZNCC of the central windows, depth from the encoder angles
(eq. 2), and the calibrated match when an input needs it: the replay's very path) → evaluate
the frozen controller → ``theta_next = theta - step``
(minus = verge) → through the :class:`~fuzzytune.hardware.guard.SafetyGuard` to the head →
wait until the vergence axes settle (or ``settle_timeout_s``) → next step. It ends when the
controller has stood still for ``converge_steps`` steps, after ``max_steps``, on Ctrl-C
(SIGINT → controlled stop) or on any exception at all — head/guard errors, bus-off, a dead
SYNC thread, a controller or camera bug (→ controlled stop: halt, then disable, each tried
whatever failed before; the reason recorded as one line).

Every run writes a recording in the project's format (``kind = "run"``, flushed each step,
central windows stored as frames) with :class:`~fuzzytune.recordings.format.RecordingWriter`,
and, on a CANopen head, the raw CAN traffic (``--can-log``: candump ``.log`` by default, or
``.asc``, both flushed per frame; ``.blf`` only complete after a clean stop): the recording
and a text CAN log read back after the process is killed.

:func:`run_head` is what ``fuzzytune run`` calls: it builds the drives (simulated ones on the
virtual bus for a sim head file), the driver, the cameras (from the factory registered for
``cameras.source``, :func:`fuzzytune.hardware.cameras.open_cameras`: the simulator registers
``"sim"`` in :mod:`fuzzytune.sim.head_cameras`, so this module never imports the simulator) and
the guard from a head file.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import logging
import math
import signal
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from fuzzytune.errors import FuzzytuneError, HeadError, SafetyStop
from fuzzytune.hardware.backends import make_head
from fuzzytune.hardware.cameras import CameraSource, open_cameras
from fuzzytune.hardware.config import VERGENCE_AXES, HeadConfig
from fuzzytune.hardware.guard import SafetyGuard
from fuzzytune.hardware.head import Encoders, HeadDriver, HeadState
from fuzzytune.observation import HeadGeometry, Measurement, observe, observe_windows
from fuzzytune.recordings.format import RecordingWriter
from fuzzytune.vision.zncc import central_window

__all__ = [
    "StepController",
    "RunResult",
    "head_geometry",
    "observe_frames",
    "run_loop",
    "run_head",
    "EXTRA_COLUMNS",
    "MATCH_COLUMNS",
]

log = logging.getLogger(__name__)

#: CAN log formats of ``fuzzytune run --can-log`` (python-can writers, chosen by suffix);
#: the first two are text flushed per frame and survive a kill, ``.blf`` does not.
LOG_SUFFIXES = (".log", ".asc", ".blf")

#: Columns the loop adds to the standard step table.
EXTRA_COLUMNS = (
    "target_left_deg",
    "target_right_deg",
    "textureless",
    "lost_frames",
    "compute_s",
)
#: Columns of the match (:mod:`fuzzytune.observation`), logged when a controller input needs it.
MATCH_COLUMNS = (
    "disparity_px",
    "disparity_deg",
    "match_score",
    "match_confidence",
    "match_ambiguous",
    "match_textureless",
    "match_at_limit",
)


class StepController(Protocol):
    """What the loop needs of a controller (a :class:`fuzzytune.frozen.FrozenController`)."""

    input_names: tuple[str, ...]

    def step(self, **inputs: float) -> float: ...


@dataclass
class RunResult:
    """How a run ended.

    Attributes
    ----------
    reason : str
        ``"converged"``, ``"max_steps"``, ``"interrupted"`` or ``"stopped"`` (guard/head).
    message : str
        One line: the guard's or driver's reason, or a summary.
    steps : int
        Steps recorded.
    final_theta_deg : float
        Mean of the two vergence encoders at the end, deg.
    recording : Path
        The recording folder.
    can_log : Path or None
        The raw CAN log.
    lost_frames : int
        Encoder frames lost during the run.
    clipped_steps : int
        Steps whose command the guard clipped.
    compute_s : list of float
        Loop overhead per step (everything but image grab, motion and recording I/O), s.
    """

    reason: str
    message: str
    steps: int
    final_theta_deg: float
    recording: Path
    can_log: Path | None = None
    lost_frames: int = 0
    clipped_steps: int = 0
    compute_s: list[float] = field(default_factory=list)

    @property
    def converged(self) -> bool:
        return self.reason == "converged"

    @property
    def ok(self) -> bool:
        """Ended without the guard or the head stopping it."""
        return self.reason in ("converged", "max_steps")


class _ControllerInputs:
    """Feeds a controller's inputs from :mod:`fuzzytune.observation` measurements.

    Every input name is a feature of :mod:`fuzzytune.control.features` (``zncc``/``similarity``,
    ``depth``, ``disparity_deg``, ``match_confidence``, history features such as ``dzncc`` or
    ``target_jump_deg``), computed by the same functions as in the replay, with a one-episode
    history updated after every step. Infinite values (the depth at ``theta = 0``) saturate to
    the controller's input range when it declares one (a frozen controller), as the replay
    does; without declared ranges the depth is capped at ``max_depth_m`` (the head file's
    ``loop.max_depth_m``).
    """

    def __init__(self, controller: StepController, *, max_depth_m: float = math.inf) -> None:
        from fuzzytune.control.features import History, known_features, lookup_feature

        self.names = tuple(controller.input_names)
        self.max_depth_m = float(max_depth_m)
        ranges = getattr(controller, "input_ranges", None)
        self.ranges: dict[str, tuple[float, float]] = dict(ranges or {})
        #: Some input needs the match of the central window (full frames).
        self.needs_disparity = False
        self._features: list[tuple[str, Any]] = []
        for name in self.names:
            feat = lookup_feature(name)
            if feat is None:
                raise HeadError(
                    f"controller input {name!r} is not a feature the head loop computes; known:"
                    f" {', '.join(known_features())}"
                )
            if feat.needs_disparity:
                self.needs_disparity = True
            self._features.append((name, feat))
        self._history = History(1)

    @staticmethod
    def _batch(m: Measurement) -> Any:
        from fuzzytune.control.base import ObservationBatch

        return ObservationBatch.from_columns({k: [v] for k, v in m.as_dict().items()})

    def __call__(self, m: Measurement) -> dict[str, float]:
        batch = self._batch(m)
        out: dict[str, float] = {}
        for name, feat in self._features:
            v = float(np.asarray(feat.func(batch, self._history))[0])
            if name in self.ranges:
                if math.isinf(v):
                    lo, hi = self.ranges[name]
                    v = hi if v > 0 else lo
            elif feat.name == "depth":
                v = min(v, self.max_depth_m)  # no declared range: the head file's cap
            out[name] = v
        return out

    def update(self, m: Measurement, step_deg: float) -> None:
        """Remember this step (history features)."""
        self._history.update(self._batch(m), np.array([step_deg]))


def head_geometry(cameras: CameraSource, config: HeadConfig) -> HeadGeometry:
    """The calibration the loop observes with: each camera's intrinsics, the baseline and the
    vergence range of the head file (also written to the run recording's ``head``)."""
    return HeadGeometry.from_intrinsics(
        cameras.intrinsics,
        baseline_m=cameras.baseline_m,
        theta_min_deg=max(0.0, config.axes["left"].floor_deg),
        theta_max_deg=min(config.axes["left"].max_deg, config.axes["right"].max_deg),
    )


def observe_frames(
    frames: Any,
    enc: Encoders,
    cameras: CameraSource,
    geometry: HeadGeometry,
    *,
    window_px: int,
    match: bool,
) -> Measurement:
    """:func:`fuzzytune.observation.observe` of one grabbed pair at the encoder angles."""
    if match:
        if frames.windowed:
            raise HeadError(
                "a controller input needs the match of the central window, but the cameras "
                "deliver central windows only (use full frames)"
            )
        return observe(
            frames.left,
            frames.right,
            enc.theta_left_deg,
            enc.theta_right_deg,
            geometry,
            window_px=window_px,
        )
    wl, wr = _windows(frames, cameras, window_px)
    return observe_windows(wl, wr, enc.theta_left_deg, enc.theta_right_deg, geometry)


@contextlib.contextmanager
def _sigint_to_flag(flag: threading.Event) -> Iterator[None]:
    """Ctrl-C (SIGINT) and SIGTERM (``kill``, systemd, docker stop) set ``flag`` (the loop
    then stops the head in order) instead of raising or killing the process."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        log.warning("%s: stopping the head", signal.Signals(signum).name)
        flag.set()

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, previous in old.items():
            signal.signal(sig, previous)


def _recording_meta(
    cameras: CameraSource,
    config: HeadConfig,
    *,
    scene: Mapping[str, Any],
    ground_truth_deg: tuple[float, ...],
    controller: StepController,
    head: HeadDriver,
    window_px: int,
) -> dict[str, Any]:
    meta: dict[str, Any] = {
        "kind": "run",
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "head": {
            "baseline_m": cameras.baseline_m,
            "theta_min_deg": max(0.0, config.axes["left"].floor_deg),
            "theta_max_deg": min(config.axes["left"].max_deg, config.axes["right"].max_deg),
            "cameras": cameras.intrinsics,
            "name": config.name,
            "backend": head.backend,
            "config": str(config.source),
        },
        "scene": dict(scene),
        "zncc": {"window_px": window_px},
        "controller": {
            "name": str(getattr(controller, "name", type(controller).__name__)),
            "source": str(getattr(controller, "source", "")),
            "input_names": list(controller.input_names),
            "sha256": str(getattr(controller, "meta", {}).get("content_sha256", "")),
        },
        "frames": {"pixel_format": "gray8"},
    }
    for side in ("left", "right"):
        cam = cameras.intrinsics[side]
        x0 = int(round(cam["cx_px"] - (window_px - 1) / 2))
        y0 = int(round(cam["cy_px"] - (window_px - 1) / 2))
        meta["frames"][side] = {
            "content": "window",
            "x0_px": x0,
            "y0_px": y0,
            "width_px": window_px,
            "height_px": window_px,
        }
    if ground_truth_deg:
        meta["ground_truth"] = {"theta_deg": [float(t) for t in ground_truth_deg]}
    return meta


def _windows(frames, cameras: CameraSource, window_px: int) -> tuple[np.ndarray, np.ndarray]:
    if frames.windowed:
        return frames.left, frames.right
    out = []
    for side, img in (("left", frames.left), ("right", frames.right)):
        cam = cameras.intrinsics[side]
        out.append(np.ascontiguousarray(central_window(img, cam["cx_px"], cam["cy_px"], window_px)))
    return out[0], out[1]


def _need_full_frames(cameras: CameraSource) -> None:
    """A disparity search needs the right image's row, not only its central window."""
    if hasattr(cameras, "full"):
        cameras.full = True  # the simulator renders full frames from now on


def _settle(
    head: HeadDriver,
    guard: SafetyGuard,
    target: Mapping[str, float],
    config: HeadConfig,
    stop_flag: threading.Event,
) -> Encoders:
    """Wait until the vergence axes reach ``target`` (or the settle timeout); guard every read."""
    tol = config.loop.settle_tolerance_deg
    deadline = time.monotonic() + config.loop.settle_timeout_s
    poll_s = min(0.002, config.canopen.sync_period_s / 2)
    while True:
        enc = head.read_encoders()
        guard.check_encoders(enc, head.health())
        if all(abs(enc.angles_deg[a] - target[a]) <= tol for a in VERGENCE_AXES):
            return enc
        if time.monotonic() > deadline or stop_flag.is_set():
            log.info(
                "settle: not within %.3f deg of the target after %.3f s",
                tol,
                config.loop.settle_timeout_s,
            )
            return enc
        if head.backend == "dry-run":
            return enc
        time.sleep(poll_s)


def run_loop(
    controller: StepController,
    head: HeadDriver,
    cameras: CameraSource,
    config: HeadConfig,
    out_dir: str | Path,
    *,
    guard: SafetyGuard | None = None,
    max_steps: int = 50,
    scene: Mapping[str, Any] | None = None,
    ground_truth_deg: tuple[float, ...] = (),
    stop_flag: threading.Event | None = None,
    can_log: Path | None = None,
) -> RunResult:
    """Run the vergence loop on an enabled-able head and record it.

    Parameters
    ----------
    controller : StepController
        ``step(**inputs) -> step_deg`` with ``input_names`` (a frozen controller).
    head : HeadDriver
        Opened or not; it is enabled here, and always stopped and disabled at the end (not
        shut down: the caller owns it).
    cameras : CameraSource
        The image pair source.
    config : HeadConfig
        Limits, loop and guard settings.
    out_dir : path
        The recording folder (created; must not hold a recording).
    guard : SafetyGuard, optional
        Default: a guard armed only for non-CANopen heads.
    max_steps : int
        Longest run, steps.
    scene : mapping, optional
        ``scene`` metadata (``name`` required by the format).
    ground_truth_deg : tuple of float
        Known target angle(s) (simulation).
    stop_flag : threading.Event, optional
        Set it (or press Ctrl-C) for a controlled stop.

    Returns
    -------
    RunResult
    """
    guard = guard or SafetyGuard(config, arm=head.backend != "canopen")
    stop_flag = stop_flag or threading.Event()
    window_px = config.cameras.window_px
    scene = dict(scene or {"name": "unknown"})
    scene.setdefault("name", "unknown")
    meta = _recording_meta(
        cameras,
        config,
        scene=scene,
        ground_truth_deg=ground_truth_deg,
        controller=controller,
        head=head,
        window_px=window_px,
    )
    gt_cols = ("gt_theta_deg",) if ground_truth_deg else ()
    # refuses unknown inputs before anything moves
    inputs = _ControllerInputs(controller, max_depth_m=config.loop.max_depth_m)
    geometry = head_geometry(cameras, config)
    match_cols = MATCH_COLUMNS if inputs.needs_disparity else ()
    if inputs.needs_disparity:
        _need_full_frames(cameras)
    writer = RecordingWriter(out_dir, meta, extra_columns=(*EXTRA_COLUMNS, *match_cols, *gt_cols))
    hold = {a: config.axes[a].home_deg for a in ("pan", "tilt")}
    still = 0
    steps = 0
    reason, message = "max_steps", f"{max_steps} steps without converging"
    compute: list[float] = []
    enc: Encoders | None = None
    t0 = time.monotonic()
    with writer, _sigint_to_flag(stop_flag):
        try:
            head.enable()
            enc = head.read_encoders()
            guard.check_encoders(enc, head.health())
            hold = {a: enc.angles_deg[a] for a in ("pan", "tilt")}
            for i in range(max_steps):
                if stop_flag.is_set():
                    reason, message = "interrupted", "interrupted (Ctrl-C or SIGTERM): head stopped"
                    break
                requested = time.monotonic()
                frames = cameras.grab(enc)
                guard.note_image(frames.time_s)
                guard.check_image(requested)
                tc = time.perf_counter()
                enc = head.read_encoders()
                guard.check_encoders(enc, head.health())
                theta = 0.5 * (enc.theta_left_deg + enc.theta_right_deg)
                wl, wr = _windows(frames, cameras, window_px)
                feats = observe_frames(
                    frames,
                    enc,
                    cameras,
                    geometry,
                    window_px=window_px,
                    match=inputs.needs_disparity,
                )
                step_deg = float(controller.step(**inputs(feats)))
                inputs.update(feats, step_deg)
                if not math.isfinite(step_deg):
                    raise SafetyStop(f"controller returned a non-finite step ({step_deg!r})")
                want = {"left": theta - step_deg, "right": theta - step_deg, **hold}
                limited = guard.command(head, want, enc)
                applied = theta - 0.5 * (limited.target_deg["left"] + limited.target_deg["right"])
                compute.append(time.perf_counter() - tc)
                row = {
                    "step": i,
                    "time_s": time.monotonic() - t0,
                    "theta_left_deg": enc.theta_left_deg,
                    "theta_right_deg": enc.theta_right_deg,
                    "command_step_deg": step_deg,
                    "applied_step_deg": applied,
                    "clipped": limited.clipped,
                    "zncc": feats.zncc,
                    "zncc_raw": feats.zncc_raw,
                    "depth_m": feats.depth_m,
                    "target_left_deg": limited.target_deg["left"],
                    "target_right_deg": limited.target_deg["right"],
                    "textureless": int(feats.textureless),
                    "lost_frames": guard.lost_frames,
                    "compute_s": compute[-1],
                }
                for col in match_cols:
                    row[col] = getattr(feats, col)
                if gt_cols:
                    row["gt_theta_deg"] = float(ground_truth_deg[0])
                writer.write_step(row, left=_u8(wl), right=_u8(wr))
                steps += 1
                still = still + 1 if abs(step_deg) < config.loop.converge_step_deg else 0
                if still >= config.loop.converge_steps:
                    reason = "converged"
                    message = f"converged at theta = {theta:.3f} deg after {steps} steps"
                    break
                enc = _settle(head, guard, limited.target_deg, config, stop_flag)
        except FuzzytuneError as err:  # SafetyStop, HeadFaultError, HeadTimeoutError, camera...
            reason, message = "stopped", _one_line(err)
            log.info("run stopped: %s", message)  # the result's message: printed by the caller
        except Exception as err:  # noqa: BLE001 - bus-off, a dying thread, a bug: stop in order
            reason, message = "stopped", _one_line(err)
            log.error("run stopped by an unexpected error: %s", message)
            log.debug("run stopped by", exc_info=True)
        finally:
            # Whatever ended the run (even KeyboardInterrupt or SystemExit): halt, then
            # disable; each step on its own, so a failing halt still sends the disable.
            for action in (head.stop, head.disable):
                try:
                    if action is head.stop and head.state is not HeadState.ENABLED:
                        continue
                    action()
                except Exception as err:  # noqa: BLE001 - the drives must end disabled
                    text = _one_line(err)
                    if text not in message:  # one cause (a lost bus) is said once
                        log.error("run: %s failed: %s", action.__name__, text)
                        message = f"{message}; {action.__name__} failed: {text}"
    final = 0.5 * (enc.theta_left_deg + enc.theta_right_deg) if enc is not None else math.nan
    return RunResult(
        reason=reason,
        message=message,
        steps=steps,
        final_theta_deg=final,
        recording=Path(out_dir),
        can_log=can_log,
        lost_frames=guard.lost_frames,
        clipped_steps=guard.clipped_count,
        compute_s=compute,
    )


def _one_line(err: BaseException) -> str:
    """An error's message on one line (a stop reason is printed as one line); errors that
    are not fuzzytune's own are prefixed with their type (``OSError: ...``)."""
    text = " ".join(str(err).split())
    if isinstance(err, FuzzytuneError):
        return text or type(err).__name__
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _u8(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.dtype != np.uint8:
        img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def run_head(
    controller: StepController,
    config: HeadConfig,
    out_dir: str | Path,
    *,
    scene: str | None = None,
    scene_options: Mapping[str, Any] | None = None,
    arm: bool = False,
    max_steps: int = 50,
    start_theta_deg: float | None = None,
    backend: str | None = None,
    stop_flag: threading.Event | None = None,
    on_ready: Any = None,
    can_log: str | Path | None = None,
) -> RunResult:
    """Everything ``fuzzytune run`` does: drives, driver, cameras, guard, loop, shutdown.

    Parameters
    ----------
    controller : StepController
        A frozen controller (``fuzzytune.frozen.load``).
    config : HeadConfig
        The head file. A virtual bus with ``[sim] drives = true`` gets four simulated CiA 402
        drives started in-process.
    out_dir : path
        Output folder: ``recording/`` and (CANopen) ``can.log`` inside; must not hold a
        recording yet.
    scene : str, optional
        Simulator scene for sim cameras (default ``[sim] scene``).
    arm : bool
        Real motion; without it the head is a :class:`~fuzzytune.hardware.head.DryRunHead`.
    max_steps : int
        Longest run, steps.
    start_theta_deg : float, optional
        Start vergence of the simulated drives, deg (default ``home_deg`` of left/right).
    backend : {"canopen", "sim"}, optional
        ``"sim"``: :class:`~fuzzytune.hardware.head.SimHead` without CAN.
    on_ready : callable, optional
        Called with ``(head, drives)`` once everything is up (tests inject faults here).
    can_log : path, optional
        The raw CAN log (CANopen backend), format by suffix (:data:`LOG_SUFFIXES`; ``.log``
        and ``.asc`` survive a kill, ``.blf`` does not); default ``OUT/can.log``.
    """
    out = Path(out_dir)
    if (out / "recording").exists() and any((out / "recording").iterdir()):
        raise HeadError(f"{out / 'recording'}: already holds a recording; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    backend = backend or "canopen"
    if config.cameras.source != "sim" and scene is not None:
        raise HeadError(f"{config.source}: --sim {scene} needs cameras.source = 'sim'")
    start = None
    if start_theta_deg is not None:
        start = {"left": float(start_theta_deg), "right": float(start_theta_deg)}
    drives = None
    log_path = Path(can_log) if can_log is not None else out / "can.log"
    if backend == "canopen" and log_path.suffix.lower() not in LOG_SUFFIXES:
        raise HeadError(
            f"{log_path}: CAN log: expected a {', '.join(LOG_SUFFIXES)} file,"
            f" got {log_path.suffix or 'no suffix'!r}"
        )
    if backend == "canopen" and (log_path.exists() or log_path.is_symlink()):
        raise HeadError(f"{log_path}: CAN log: exists; choose another --out or --can-log")
    can_log = log_path if backend == "canopen" else None
    with contextlib.ExitStack() as stack:
        setup = open_cameras(config, scene=scene, scene_options=scene_options)
        cameras = stack.enter_context(setup.cameras)
        if backend == "canopen" and config.is_virtual and config.sim and config.sim.drives:
            from fuzzytune.hardware.sim_drive import SimDrives

            drives = stack.enter_context(SimDrives.from_config(config, start_deg=start))
        if backend == "sim":
            from fuzzytune.hardware.head import SimHead

            head: HeadDriver = SimHead(config, start_deg=start)
            if not arm:
                from fuzzytune.hardware.head import DryRunHead

                head = DryRunHead(config, start_deg=start)
        else:
            head = make_head(config, arm=arm, backend=backend, can_log=can_log)
        stack.callback(head.shutdown)
        if config.cameras.source == "sim" and not arm:
            log.info("dry run on the simulator: the head will not move")
        head.open()
        if on_ready is not None:
            on_ready(head, drives)
        guard = SafetyGuard(config, arm=arm)
        result = run_loop(
            controller,
            head,
            cameras,
            config,
            out / "recording",
            guard=guard,
            max_steps=max_steps,
            scene=setup.scene,
            ground_truth_deg=setup.ground_truth_deg,
            stop_flag=stop_flag,
            can_log=can_log,
        )
    return result
