"""The water tank: MATLAB's ``sltank`` plant, as a python-control system, with setpoint steps.

The level ``h`` (m) of a tank of cross-section ``A`` fills through a valve of opening ``v`` in
[0, 1] and drains through an outlet (outflow proportional to the square root of the level)::

    A dh/dt = b v - a sqrt(h)          (A = 20 m^2, b = 5 m^3/s, a = 2 m^2.5/s, as in sltank)
    dv/dt   = valve                    (the action: the valve's opening rate, 1/s, limited to
                                        +-1/s, and the opening kept within [0, 1])

An episode holds the level at random setpoints (``n_steps`` levels drawn from ``levels_m``,
each for ``hold_s`` seconds, the first from a random start level at equilibrium). The
observations are the ones MATLAB's and fuzzylite's tank rule files read: ``level`` = setpoint
minus level (m; positive = too low), ``rate`` = dh/dt (m/s), and ``error`` (= ``level``),
``setpoint``, ``h``, ``valve_opening``. The controller's action is ``valve`` (the rate).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from fuzzytune.plants.lti import ControlPlant, nonlinear_system

__all__ = ["TankPlant", "tank_system", "TANK_AREA_M2", "INFLOW_M3_S", "OUTFLOW"]

TANK_AREA_M2 = 20.0
INFLOW_M3_S = 5.0
OUTFLOW = 2.0
MAX_VALVE_RATE = 1.0


def _update(t: float, x: Any, u: Any, params: Mapping[str, float]) -> list[float]:
    h, v = max(float(x[0]), 0.0), float(x[1])
    rate = min(max(float(u[0]), -MAX_VALVE_RATE), MAX_VALVE_RATE)
    if (v <= 0.0 and rate < 0.0) or (v >= 1.0 and rate > 0.0):
        rate = 0.0  # the valve is at its stop
    dh = (params["b"] * min(max(v, 0.0), 1.0) - params["a"] * math.sqrt(h)) / params["A"]
    if h <= 0.0 and dh < 0.0:
        dh = 0.0
    return [dh, rate]


def _output(t: float, x: Any, u: Any, params: Mapping[str, float]) -> list[float]:
    h, v = max(float(x[0]), 0.0), min(max(float(x[1]), 0.0), 1.0)
    return [h, v, (params["b"] * v - params["a"] * math.sqrt(h)) / params["A"]]


def tank_system() -> Any:
    """The tank as a ``control.NonlinearIOSystem``: states (h, v), input valve, outputs h,
    valve_opening, rate."""
    return nonlinear_system(
        _update,
        _output,
        states=["h", "v"],
        inputs=["valve"],
        outputs=["h", "valve_opening", "rate"],
        name="tank",
        params={"A": TANK_AREA_M2, "b": INFLOW_M3_S, "a": OUTFLOW},
    )


class TankPlant:
    """The tank with a seeded setpoint schedule (see the module docstring).

    Parameters
    ----------
    levels_m : (float, float)
        Range the setpoints are drawn from.
    n_steps : int
        Setpoints per episode.
    hold_s : float
        How long each setpoint holds.
    dt_s : float
        Control period.
    """

    def __init__(
        self,
        *,
        levels_m: tuple[float, float] = (0.4, 1.6),
        n_steps: int = 3,
        hold_s: float = 20.0,
        dt_s: float = 0.5,
    ) -> None:
        self.levels_m = (float(levels_m[0]), float(levels_m[1]))
        self.n_steps = int(n_steps)
        self.hold_s = float(hold_s)
        self.dt_s = float(dt_s)
        self.max_steps = int(round(self.n_steps * self.hold_s / self.dt_s))
        # 5 RK4 steps per period: the valve's stops are kinks in the dynamics
        self._sys = ControlPlant(
            tank_system(), np.zeros(2), dt_s=dt_s, max_steps=self.max_steps, substeps=5, name="tank"
        )
        self.observation_names = ("level", "rate", "error", "setpoint", "h", "valve_opening")
        self.action_names = ("valve",)
        self._setpoints = np.zeros(self.n_steps)
        self._k = 0

    def _equilibrium_valve(self, h: float) -> float:
        return OUTFLOW * math.sqrt(h) / INFLOW_M3_S

    def reset(self, seed: int) -> dict[str, float]:
        rng = np.random.default_rng(int(seed))
        lo, hi = self.levels_m
        start = float(rng.uniform(lo, hi))
        self._setpoints = rng.uniform(lo, hi, self.n_steps)
        self._sys._x0 = np.array([start, self._equilibrium_valve(start)])
        self._k = 0
        return self._obs(self._sys.reset(int(seed)))

    def _setpoint(self) -> float:
        i = min(int(self._k * self.dt_s // self.hold_s), self.n_steps - 1)
        return float(self._setpoints[i])

    def _obs(self, y: Mapping[str, float]) -> dict[str, float]:
        sp = self._setpoint()
        e = sp - y["h"]
        return {
            "level": e,
            "rate": y["rate"],
            "error": e,
            "setpoint": sp,
            "h": y["h"],
            "valve_opening": y["valve_opening"],
        }

    def step(self, actions: Mapping[str, float]) -> tuple[dict[str, float], bool]:
        y, _ = self._sys.step(actions)
        self._k += 1
        return self._obs(y), self._k >= self.max_steps

    #: The baseline a tuning run measures next to the rule file, tuned on the same episodes.
    baseline_name = "PID (tuned)"
    #: Bounds of the baseline's parameters (kp, ki, kd).
    baseline_bounds = ((0.0, 40.0), (0.0, 10.0), (0.0, 5.0))

    def baseline(self, params: Any) -> PidController:
        """A :class:`PidController` with gains ``params = (kp, ki, kd)``."""
        kp, ki, kd = (float(p) for p in params)
        return PidController(kp, ki, kd, dt_s=self.dt_s)


class PidController:
    """A PID on the tank's level error, in velocity form: it commands the valve's opening rate.

    ``valve = kp de/dt + ki e + kd d2e/dt2`` (the derivative of the positional PID
    ``kp e + ki integral(e) + kd de/dt``), clipped to the valve's rate limit. The velocity
    form reads what the rule file reads (the level error and its change) and commands the same
    actuator (the opening rate), and it cannot wind up: the valve's stops hold the opening.
    """

    def __init__(self, kp: float, ki: float, kd: float, *, dt_s: float) -> None:
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.dt_s = float(dt_s)
        self.reset()

    def reset(self) -> None:
        self._e1: float | None = None
        self._d1: float | None = None

    def __call__(self, obs: Mapping[str, float]) -> dict[str, float]:
        e = obs["error"]
        d = 0.0 if self._e1 is None else (e - self._e1) / self.dt_s
        dd = 0.0 if self._d1 is None else (d - self._d1) / self.dt_s
        self._e1, self._d1 = e, d
        rate = self.kp * d + self.ki * e + self.kd * dd
        return {"valve": float(np.clip(rate, -MAX_VALVE_RATE, MAX_VALVE_RATE))}
