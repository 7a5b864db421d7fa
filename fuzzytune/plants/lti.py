"""python-control nonlinear I/O systems as plants (the only module that imports ``control``).

:class:`ControlPlant` wraps a ``control.NonlinearIOSystem`` (``control.nlsys``): continuous
systems are integrated over each control period with fixed-step RK4 (``substeps`` per period,
the input held), discrete ones advance one step of their update function per period. The
system's outputs are the observations (by their ``output_labels``), its inputs the actions
(``input_labels``). Setpoints and derived observations are the job of a wrapper (see
:mod:`fuzzytune.plants.tank`), or of a ``module:function`` returning a ready plant.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from fuzzytune.errors import PlantError

__all__ = ["ControlPlant", "nonlinear_system"]


def _control() -> Any:
    try:
        import control
    except ModuleNotFoundError:
        raise PlantError(
            "python-control plants need the 'control' package, which is not installed: "
            "pip install 'fuzzytune[plants]'"
        ) from None
    return control


def nonlinear_system(
    update: Callable[..., Any],
    output: Callable[..., Any] | None,
    *,
    states: list[str],
    inputs: list[str],
    outputs: list[str],
    dt: float | bool = 0,
    name: str = "plant",
    params: Mapping[str, float] | None = None,
) -> Any:
    """``control.nlsys(update, output, ...)``: a python-control nonlinear I/O system."""
    ct = _control()
    return ct.nlsys(
        update,
        output,
        states=states,
        inputs=inputs,
        outputs=outputs,
        dt=dt,
        name=name,
        params=dict(params or {}),
    )


class ControlPlant:
    """A python-control ``NonlinearIOSystem`` stepped at ``dt_s`` (see the module docstring).

    Parameters
    ----------
    system : control.NonlinearIOSystem
    x0 : callable or array
        Initial state, or ``x0(rng) -> state`` (drawn from the episode's seed).
    dt_s : float
        Control period, s.
    max_steps : int
    substeps : int
        RK4 steps per period of a continuous system.
    name : str
    """

    def __init__(
        self,
        system: Any,
        x0: Callable[[np.random.Generator], Any] | Any,
        *,
        dt_s: float,
        max_steps: int,
        substeps: int = 2,
        name: str = "python-control system",
    ) -> None:
        ct = _control()
        if not isinstance(system, ct.NonlinearIOSystem):
            raise PlantError(
                f"{name}: expected a control.NonlinearIOSystem, got {type(system).__name__}"
            )
        if not dt_s > 0 or int(max_steps) < 1 or int(substeps) < 1:
            raise PlantError(f"{name}: needs dt_s > 0, max_steps >= 1 and substeps >= 1")
        self.system = system
        self.name = name
        self._x0 = x0
        self.dt_s = float(dt_s)
        self.max_steps = int(max_steps)
        self.substeps = int(substeps)
        self.observation_names = tuple(system.output_labels)
        self.action_names = tuple(system.input_labels)
        self._discrete = bool(system.isdtime(strict=True))
        # The system's own update/output functions with its parameters: python-control's
        # ``dynamics``/``output`` wrappers cost ~75 us a call (argument checks), 20x the model.
        params = dict(getattr(system, "params", {}) or {})
        upd, out = getattr(system, "updfcn", None), getattr(system, "outfcn", None)
        self._f = (lambda t, x, u: upd(t, x, u, params)) if upd else system.dynamics
        self._g = (lambda t, x, u: out(t, x, u, params)) if out else system.output
        self.t_s = 0.0
        self.x: list[float] = [0.0] * int(system.nstates)

    def reset(self, seed: int) -> dict[str, float]:
        rng = np.random.default_rng(int(seed))
        x0 = self._x0(rng) if callable(self._x0) else self._x0
        self.x = [float(v) for v in np.asarray(x0, dtype=float).reshape(self.system.nstates)]
        self.t_s = 0.0
        return self._observe([0.0] * int(self.system.ninputs))

    def _u(self, actions: Mapping[str, float]) -> list[float]:
        try:
            return [float(actions[k]) for k in self.action_names]
        except KeyError as err:
            raise PlantError(
                f"{self.name}: no action {err.args[0]!r}; the system's inputs are "
                f"{', '.join(self.action_names)}"
            ) from None

    def _observe(self, u: Any) -> dict[str, float]:
        y = np.asarray(self._g(self.t_s, self.x, u), dtype=float).reshape(-1)
        return dict(zip(self.observation_names, map(float, y)))

    def step(self, actions: Mapping[str, float]) -> tuple[dict[str, float], bool]:
        u = [float(v) for v in self._u(actions)]
        f = self._f
        if self._discrete:
            self.x = [float(v) for v in np.asarray(f(self.t_s, self.x, u), dtype=float).reshape(-1)]
            self.t_s += self.dt_s
        else:
            # classic RK4 on plain floats: a plant's state is a handful of numbers, and numpy's
            # per-operation cost would dominate
            h = self.dt_s / self.substeps
            x, t = [float(v) for v in self.x], self.t_s
            for _ in range(self.substeps):
                k1 = [float(v) for v in f(t, x, u)]
                k2 = [float(v) for v in f(t + h / 2, [a + h / 2 * b for a, b in zip(x, k1)], u)]
                k3 = [float(v) for v in f(t + h / 2, [a + h / 2 * b for a, b in zip(x, k2)], u)]
                k4 = [float(v) for v in f(t + h, [a + h * b for a, b in zip(x, k3)], u)]
                x = [
                    a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                    for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)
                ]
                t += h
            self.x, self.t_s = x, t
        if not all(math.isfinite(v) for v in self.x):
            raise PlantError(f"{self.name}: the state is not finite at t = {self.t_s:g} s")
        return self._observe(u), False
