"""The simulated stereo head as a plant: ``--plant stereo-head`` (docs/data.md).

A vergence rule file closes the loop on the virtual head of :mod:`fuzzytune.sim`: every step
renders the two cameras at the current angle, observes them with
:mod:`fuzzytune.observation` (ZNCC and depth; the match of the central window when a rule-file
input needs it, from full frames as on the head), feeds the rule file's inputs (the features of
:mod:`fuzzytune.control.features`, :mod:`fuzzytune.plants._vergence`) and applies its ``step``
output (deg, minus = verge) within the servo limits.

Episodes (seed ``s``: every random choice from ``numpy.random.default_rng(s)``)
    The target (a textured plane; scene ``plane`` or ``person`` of
    :mod:`fuzzytune.sim.scenes`) stands at a depth ``z0`` drawn in ``[near_m, far_m]``; the
    head starts at a random symmetric angle in ``[0, theta_max_deg]``. With ``amplitude_m > 0``
    the target moves in depth (pursuit): ``Z(t) = z0 + amplitude_m * w(2 pi t / period_s +
    phase)``, ``w`` a sine (``motion=sine``) or a triangle wave (``motion=ramp``: constant speed
    ``4 amplitude_m / period_s`` back and forth), the phase drawn per episode; ``z0`` is drawn so
    that ``Z`` stays in ``[near_m, far_m]``. Each step takes ``frame_s`` seconds.
Stop
    A static target: the replay's rule (``|move| < stop_deg`` twice in a row) or
    ``max_steps``; a moving one: always ``max_steps`` (pursuit is measured over the episode).
Metrics (per episode; ``e`` = the residual disparity in px, ``f_l tan d + f_r tan d`` for a
per-camera error ``d`` = angle minus the target's zero-disparity angle)
    ``within_1px``: share of the episode's images with ``|e| <= 1``; ``iters_1px``: images
    before the first one within 1 px (NaN when never); ``settling_time_s``: time from which
    ``|e|`` stays within 1 px (the episode's length when it never does); ``pursuit_error_px``:
    mean ``|e|`` from the first image within 1 px on (NaN when never); ``final_error_px``,
    ``success`` (final ``|e| <= 1``), ``iae`` (``sum |e| frame_s``, px s).
    Summaries: ``success_rate``, ``within_1px`` (mean), ``iters_1px_median``,
    ``pursuit_error_px`` (mean over episodes that reached 1 px), ``final_error_px_median``.
    Ranking: ``within_1px`` (highest first), then ``pursuit_error_px``, then
    ``iters_1px_median``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fuzzytune.errors import PlantError, SimError
from fuzzytune.observation import HeadGeometry, measurement_columns, observe, observe_windows
from fuzzytune.plants._vergence import VergenceInputs, one_batch
from fuzzytune.rulebase.model import RuleBase

__all__ = ["StereoHeadPlant", "RANKING", "SCENES", "MOTIONS"]

#: Scenes whose target plane can move in depth: scene -> the target plane's name.
SCENES = {"plane": "astronaut", "person": "person"}
MOTIONS = ("sine", "ramp")
#: How the sweep ranks controllers on the head: (summary column, ascending).
RANKING = (
    ("within_1px", False),
    ("pursuit_error_px", True),
    ("iters_1px_median", True),
)
TOLERANCE_PX = 1.0


class StereoHeadPlant:
    """The simulated stereo head behind the plant protocol (see the module docstring).

    Parameters
    ----------
    scene : {"plane", "person"}
    near_m, far_m : float
        Range of the target's depth.
    amplitude_m, period_s : float
        Motion in depth (``amplitude_m = 0``: a static target).
    motion : {"sine", "ramp"}
    frame_s : float
        Time per step (capture, compute, move), s.
    max_steps : int
    max_step_deg, theta_max_deg : float
        Servo limits: largest move per step, widest per-camera angle (0 is the narrowest).
    stop_deg : float
        Static target: a move smaller than this counts as standing still.
    window_px, width_px, height_px, f_px, baseline_m : scene options
    match : int
        1: always measure the match (full frames), also when no rule-file input needs it
        (for other controllers of the plant protocol).
    """

    ranking = RANKING
    metric_names = (
        "within_1px",
        "pursuit_error_px",
        "iters_1px_median",
        "success_rate",
        "final_error_px_median",
    )
    maximize = ("within_1px", "success_rate")

    def __init__(
        self,
        *,
        scene: str = "plane",
        near_m: float = 0.5,
        far_m: float = 2.0,
        amplitude_m: float = 0.0,
        period_s: float = 4.0,
        motion: str = "sine",
        frame_s: float = 0.1,
        max_steps: int = 40,
        max_step_deg: float = 5.0,
        theta_max_deg: float = 20.0,
        stop_deg: float = 0.05,
        window_px: int = 32,
        width_px: int = 320,
        height_px: int = 240,
        f_px: float = 320.0,
        baseline_m: float = 0.12,
        match: int = 0,
    ) -> None:
        self.where = "stereo-head"
        if scene not in SCENES:
            raise PlantError(
                f"{self.where}: scene {scene!r}: expected one of {', '.join(SCENES)} "
                "(a target plane that can move in depth)"
            )
        if motion not in MOTIONS:
            raise PlantError(f"{self.where}: motion {motion!r}: expected {' or '.join(MOTIONS)}")
        nums = {
            "near_m": near_m,
            "far_m": far_m,
            "period_s": period_s,
            "frame_s": frame_s,
            "max_step_deg": max_step_deg,
            "theta_max_deg": theta_max_deg,
            "baseline_m": baseline_m,
            "f_px": f_px,
        }
        for k, v in nums.items():
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v <= 0
            ):
                raise PlantError(f"{self.where}: {k} must be a number > 0, got {v!r}")
        a = float(amplitude_m)
        if not (math.isfinite(a) and a >= 0 and near_m + 2 * a <= far_m):
            raise PlantError(
                f"{self.where}: amplitude_m must be >= 0 with near_m + 2 amplitude_m <= far_m, "
                f"got amplitude_m={amplitude_m!r} in [{near_m}, {far_m}]"
            )
        if int(max_steps) < 1:
            raise PlantError(f"{self.where}: max_steps must be >= 1, got {max_steps!r}")
        self.scene, self.motion = scene, motion
        self.near_m, self.far_m, self.amplitude_m = float(near_m), float(far_m), a
        self.period_s, self.dt_s = float(period_s), float(frame_s)
        self.max_steps = int(max_steps)
        self.max_step_deg, self.theta_max_deg = float(max_step_deg), float(theta_max_deg)
        self.stop_deg = float(stop_deg)
        self.window_px = int(window_px)
        self._scene_options = {
            "width_px": int(width_px),
            "height_px": int(height_px),
            "f_px": float(f_px),
            "baseline_m": float(baseline_m),
            "window_px": int(window_px),
        }
        self._inputs = VergenceInputs()
        self.match = bool(match)
        self.action_names = ("step",)
        self._rig: Any = None
        self._target = SCENES[scene]
        self._t = -1

    # -- hooks -------------------------------------------------------------------------------
    @property
    def observation_names(self) -> tuple[str, ...]:
        return self._inputs.names

    def bind(self, rb: RuleBase) -> None:
        """Observe ``rb``'s inputs (the match from full frames when one needs it)."""
        self._inputs.bind(rb, self.where)
        self.action_names = (self._inputs.output,)

    def summarize(self, episodes: Sequence[Any]) -> dict[str, float]:
        def col(name: str) -> np.ndarray:
            return np.array([e.metrics.get(name, math.nan) for e in episodes], dtype=float)

        def nan_stat(f: Any, v: np.ndarray) -> float:
            v = v[np.isfinite(v)]
            return float(f(v)) if v.size else math.nan

        return {
            "success_rate": float(np.mean(col("success"))),
            "within_1px": float(np.mean(col("within_1px"))),
            "iters_1px_median": nan_stat(np.median, col("iters_1px")),
            "pursuit_error_px": nan_stat(np.mean, col("pursuit_error_px")),
            "final_error_px_median": nan_stat(np.median, col("final_error_px")),
        }

    # -- the protocol ------------------------------------------------------------------------
    def _depth_m(self, t_s: float) -> float:
        if self.amplitude_m == 0:
            return self._z0
        u = 2 * math.pi * t_s / self.period_s + self._phase
        if self.motion == "sine":
            w = math.sin(u)
        else:  # triangle wave in [-1, 1] with the sine's phase convention
            w = 2.0 / math.pi * math.asin(math.sin(u))
        return self._z0 + self.amplitude_m * w

    def reset(self, seed: int) -> dict[str, float]:
        from fuzzytune.sim.scenes import make_scene

        rng = np.random.default_rng(int(seed))
        a = self.amplitude_m
        self._z0 = float(rng.uniform(self.near_m + a, self.far_m - a))
        self._phase = float(rng.uniform(0.0, 2 * math.pi))
        self._theta = [float(rng.uniform(0.0, self.theta_max_deg))]
        try:
            self._rig = make_scene(self.scene, distance_m=self._z0, **self._scene_options)
        except SimError as err:
            raise PlantError(f"{self.where}: {err}") from None
        rig = self._rig
        cams = {
            side: {
                "f_px": float(c.f_px),
                "cx_px": float(c.cx_px),
                "cy_px": float(c.cy_px),
                "width_px": int(c.width_px),
                "height_px": int(c.height_px),
            }
            for side, c in (("left", rig.camera_left), ("right", rig.camera_right))
        }
        self._geometry = HeadGeometry.from_intrinsics(
            cams,
            baseline_m=float(rig.baseline_m),
            theta_min_deg=0.0,
            theta_max_deg=self.theta_max_deg,
        )
        self._f = (float(rig.camera_left.f_px), float(rig.camera_right.f_px))
        self._t = 0
        self._still = 0
        self._err_px: list[float] = []
        self._inputs.reset()
        return self._observe()

    def _target_deg(self, z_m: float) -> float:
        return math.degrees(math.atan(0.5 * float(self._rig.baseline_m) / z_m))

    def _observe(self) -> dict[str, float]:
        z = self._depth_m(self._t * self.dt_s)
        if self.amplitude_m > 0:
            self._rig.move_plane(self._target, z)
        th = self._theta[-1]
        d = math.radians(th - self._target_deg(z))
        self._err_px.append((self._f[0] + self._f[1]) * math.tan(d))
        if self.match or self._inputs.needs_disparity:
            left, right = self._rig.render(th, th)
            m = observe(left, right, th, th, self._geometry, window_px=self.window_px)
        else:
            wl, wr = self._rig.render_windows(th, th, self.window_px)
            m = observe_windows(wl, wr, th, th, self._geometry)
        cols = {k: v for k, v in measurement_columns([m]).items() if k != "theta_deg"}
        self._batch = one_batch(cols, th)
        return self._inputs.observe(self._batch)

    def step(self, actions: Mapping[str, float]) -> tuple[dict[str, float], bool]:
        if self._t < 0:
            raise PlantError(f"{self.where}: step before reset")
        s = self._inputs.take_step(actions, self._batch, self.where)
        cur = self._theta[-1]
        s = min(max(s, -self.max_step_deg), self.max_step_deg)
        target = min(max(cur - s, 0.0), self.theta_max_deg)
        self._theta.append(target)
        self._t += 1
        self._still = self._still + 1 if abs(cur - target) < self.stop_deg else 0
        obs = self._observe()
        done = self._t >= self.max_steps or (self.amplitude_m == 0 and self._still >= 2)
        return obs, done

    def episode_metrics(self) -> dict[str, float]:
        """The vergence metrics of the episode just run (module docstring)."""
        e = np.abs(np.asarray(self._err_px, dtype=float))
        ok = e <= TOLERANCE_PX
        first = int(np.argmax(ok)) if ok.any() else -1
        bad = np.flatnonzero(~ok)
        settle = 0.0 if bad.size == 0 else float(min(bad[-1] + 1, e.size - 1)) * self.dt_s
        if bad.size and bad[-1] == e.size - 1:
            settle = float(e.size - 1) * self.dt_s  # never settled: the episode's length
        return {
            "within_1px": float(ok.mean()),
            "iters_1px": float(first) if first >= 0 else math.nan,
            "settling_time_s": settle,
            "pursuit_error_px": float(e[first:].mean()) if first >= 0 else math.nan,
            "final_error_px": float(e[-1]),
            "success": float(ok[-1]),
            "iae": float(np.sum(e[1:]) * self.dt_s),
        }
