"""gymnasium environments as plants (the only module that imports ``gymnasium``).

``GymPlant("MountainCarContinuous-v0")`` makes the environment; ``reset(seed)`` passes the seed
to ``env.reset(seed=...)``, so every episode is reproducible on its own. Observations are named
per environment where their meaning is documented (:data:`NAMES`), else ``obs0, obs1, ...``;
actions likewise (``action0, ...``). Box spaces only (one float per name); a discrete action
space takes the rule file's output rounded to the nearest action index. ``reward`` is an
observation, summed into the episode's return; ``done`` is ``terminated or truncated``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fuzzytune.errors import PlantError

__all__ = ["GymPlant", "NAMES"]

#: Documented observation and action names of some classic-control environments.
NAMES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "MountainCarContinuous": (("position", "velocity"), ("force",)),
    "MountainCar": (("position", "velocity"), ("push",)),
    "Pendulum": (("cos_theta", "sin_theta", "theta_dot"), ("torque",)),
    "CartPole": (("cart_position", "cart_velocity", "pole_angle", "pole_velocity"), ("push",)),
    "Acrobot": (
        ("cos_theta1", "sin_theta1", "cos_theta2", "sin_theta2", "theta1_dot", "theta2_dot"),
        ("torque",),
    ),
}


class GymPlant:
    """A gymnasium environment behind the plant protocol (see the module docstring)."""

    def __init__(self, env_id: str, **kwargs: Any) -> None:
        try:
            import gymnasium as gym
        except ModuleNotFoundError:
            raise PlantError(
                f"gymnasium:{env_id} needs gymnasium, which is not installed: "
                "pip install 'fuzzytune[plants]'"
            ) from None
        try:
            self.env = gym.make(env_id, **kwargs)
        except Exception as err:  # gymnasium raises its own error types
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise PlantError(f"gymnasium:{env_id}: cannot make the environment: {msg}") from None
        self.env_id = env_id
        obs_space: Any = self.env.observation_space
        act_space: Any = self.env.action_space
        if not hasattr(obs_space, "shape") or obs_space.shape is None or len(obs_space.shape) != 1:
            raise PlantError(f"gymnasium:{env_id}: only flat Box observations are supported")
        base = env_id.split("/")[-1].split("-v")[0]
        obs_names, act_names = NAMES.get(base, ((), ()))
        n_obs = int(obs_space.shape[0])
        self._discrete = not hasattr(act_space, "low")
        n_act = 1 if self._discrete else int(np.prod(act_space.shape))
        self.observation_names = (
            obs_names if len(obs_names) == n_obs else tuple(f"obs{i}" for i in range(n_obs))
        ) + ("reward",)
        self.action_names = (
            act_names if len(act_names) == n_act else tuple(f"action{i}" for i in range(n_act))
        )
        spec = self.env.spec
        self.max_steps = int(spec.max_episode_steps) if spec and spec.max_episode_steps else 1000
        self.dt_s = float(getattr(self.env.unwrapped, "dt", 1.0) or 1.0)
        self._act_space = act_space

    def _obs(self, o: Any, reward: float) -> dict[str, float]:
        values = np.asarray(o, dtype=float).reshape(-1)
        out = dict(zip(self.observation_names, map(float, values)))
        out["reward"] = float(reward)
        return out

    def reset(self, seed: int) -> dict[str, float]:
        o, _ = self.env.reset(seed=int(seed))
        return self._obs(o, 0.0)

    def step(self, actions: Mapping[str, float]) -> tuple[dict[str, float], bool]:
        try:
            a = [float(actions[k]) for k in self.action_names]
        except KeyError as err:
            raise PlantError(
                f"gymnasium:{self.env_id}: no action {err.args[0]!r}; it takes "
                f"{', '.join(self.action_names)}"
            ) from None
        if self._discrete:
            n = int(self._act_space.n)
            act: Any = int(np.clip(round(a[0]), 0, n - 1))
        else:
            act = np.clip(
                np.asarray(a, dtype=self._act_space.dtype),
                self._act_space.low,
                self._act_space.high,
            )
        o, r, term, trunc, _ = self.env.step(act)
        return self._obs(o, float(r)), bool(term or trunc)
