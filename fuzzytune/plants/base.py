"""The plant protocol: any closed loop a rule file can drive, and what an episode measures.

A plant is anything with

``reset(seed) -> observations``
    start an episode (every random choice drawn from ``seed``: episodes are seeded one by one,
    so results are the same whatever the parallelism);
``step(actions) -> (observations, done)``
    apply the controller's outputs (a mapping output name -> value) for one period;

and the attributes ``observation_names``, ``action_names`` and ``dt_s``. Observations are a
mapping name -> float; a rule file reads the ones named like its inputs. Two observations
have a meaning of their own: ``error`` (setpoint minus controlled value: IAE, ITAE, overshoot
and settling time are computed from it) and ``reward`` (summed into the episode's return).
``max_steps`` bounds an episode.

Optional hooks (the generic sweep and tuner use them when a plant has them):

``bind(rulebase)``
    called once before the episodes of a rule base: a plant may adapt what it observes to the
    rule file (the vergence plants observe its inputs, saturated to its ranges);
``episode_metrics() -> dict``
    after an episode: the plant's own metrics of it (merged into :attr:`Episode.metrics`);
``summarize(episodes) -> dict``
    the plant's own summaries over episodes (medians, rates), next to the metric means;
``episode_seeds(split, n) -> list of int``
    the seeds of the first ``n`` episodes of ``split`` (``"train"``/``"test"``), for a plant
    with its own held-out episodes (recorded logs with their splits);
``ranking``
    ``((column, ascending), ...)``: how the sweep ranks controllers by default;
``metric_names``, ``maximize``
    the plant's own metric/summary names an objective may use, and which of them are
    maximised.

:func:`run_episode` closes the loop with any ``controller(observations) -> actions`` and
returns an :class:`Episode` with the per-episode metrics (docs/data.md):

========================  ==================================================================
``iae``                   integral of ``|error|`` over time
``itae``                  integral of ``t |error|``
``overshoot``             largest excursion of ``error`` past zero after each setpoint step,
                          as a share of that step (0 when it never crosses)
``settling_time_s``       time from the last setpoint step until ``|error|`` stays within
                          2 % of that step (the episode's length when it never settles)
``return``                sum of ``reward``
``steps``                 steps taken; ``done`` whether the plant ended the episode
========================  ==================================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from fuzzytune.errors import PlantError

__all__ = ["Plant", "Episode", "run_episode", "METRICS", "SETTLING_BAND"]

#: The metrics of an episode; lower is better for all but ``return``.
METRICS = ("iae", "itae", "overshoot", "settling_time_s", "return")
#: Settling band: |error| within this share of the last setpoint step.
SETTLING_BAND = 0.02


@runtime_checkable
class Plant(Protocol):
    """What :func:`run_episode` drives (see the module docstring)."""

    observation_names: tuple[str, ...]
    action_names: tuple[str, ...]
    dt_s: float
    max_steps: int

    def reset(self, seed: int) -> Mapping[str, float]: ...

    def step(self, actions: Mapping[str, float]) -> tuple[Mapping[str, float], bool]: ...


@dataclass
class Episode:
    """One closed-loop episode: its trajectory and metrics.

    Attributes
    ----------
    seed : int
    metrics : dict of str to float
        See the module docstring.
    time_s : ndarray, shape (steps + 1,)
    observations : dict of str to ndarray
        Every observation per step (the reset's first).
    actions : dict of str to ndarray
        Every action per step (length ``steps``).
    """

    seed: int
    metrics: dict[str, float]
    time_s: np.ndarray
    observations: dict[str, np.ndarray] = field(default_factory=dict)
    actions: dict[str, np.ndarray] = field(default_factory=dict)


def _finite(where: str, name: str, value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PlantError(f"{where}: observation {name!r} is not a number: {value!r}") from None
    if not math.isfinite(v):
        raise PlantError(f"{where}: observation {name!r} is {v} (the plant diverged?)")
    return v


def run_episode(
    plant: Plant,
    controller: Callable[[Mapping[str, float]], Mapping[str, float]],
    seed: int,
    *,
    max_steps: int | None = None,
    keep: bool = False,
    where: str = "plant",
) -> Episode:
    """Run one seeded episode of ``controller`` on ``plant``.

    Parameters
    ----------
    plant : Plant
    controller : callable
        ``controller(observations) -> actions`` (mappings by name); its ``reset()``, if it
        has one, is called first (a new episode: e.g. held outputs forget their value).
    seed : int
        Passed to ``plant.reset``.
    max_steps : int, optional
        Default ``plant.max_steps``.
    keep : bool
        Keep the whole trajectory in the result (for plots and tables).
    where : str
        Name of the plant for messages.

    Raises
    ------
    PlantError
        An observation that is not a finite number, or an action the plant does not take.
    """
    n_max = int(plant.max_steps if max_steps is None else max_steps)
    start = getattr(controller, "reset", None)
    if callable(start):  # a controller with a state (held outputs) starts each episode afresh
        start()
    obs = {k: _finite(where, k, v) for k, v in plant.reset(int(seed)).items()}
    dt = float(plant.dt_s)
    errors = [obs.get("error", math.nan)]
    setpoints = [obs.get("setpoint", math.nan)]
    total_reward = 0.0
    hist_obs: dict[str, list[float]] = {k: [v] for k, v in obs.items()} if keep else {}
    hist_act: dict[str, list[float]] = {}
    steps = 0
    done = False
    while steps < n_max and not done:
        act = controller(obs)
        if keep:
            for k, v in act.items():
                hist_act.setdefault(k, []).append(float(v))
        new, done = plant.step(act)
        obs = {k: _finite(where, k, v) for k, v in new.items()}
        steps += 1
        total_reward += obs.get("reward", 0.0)
        errors.append(obs.get("error", math.nan))
        setpoints.append(obs.get("setpoint", math.nan))
        if keep:
            for k, v in obs.items():
                hist_obs.setdefault(k, []).append(v)
    t = np.arange(steps + 1) * dt
    metrics = error_metrics(t, np.asarray(errors), np.asarray(setpoints))
    metrics["return"] = total_reward
    metrics["steps"] = float(steps)
    metrics["done"] = float(done)
    own = getattr(plant, "episode_metrics", None)
    if own is not None:
        metrics.update({k: float(v) for k, v in own().items()})
    return Episode(
        int(seed),
        metrics,
        t,
        {k: np.asarray(v) for k, v in hist_obs.items()},
        {k: np.asarray(v) for k, v in hist_act.items()},
    )


def error_metrics(t: np.ndarray, e: np.ndarray, setpoint: np.ndarray) -> dict[str, float]:
    """IAE, ITAE, overshoot and settling time of an error trajectory (see the module docstring).

    ``setpoint`` (same length, NaN when the plant does not report one) locates the setpoint
    steps; without it the episode's start is the only step and its size ``|e[0]|``.
    """
    if not np.isfinite(e).any():
        return {
            "iae": math.nan,
            "itae": math.nan,
            "overshoot": math.nan,
            "settling_time_s": math.nan,
        }
    dt = np.diff(t)
    ae = np.abs(e)
    iae = float(np.sum(0.5 * (ae[1:] + ae[:-1]) * dt))
    itae = float(np.sum(0.5 * (t[1:] * ae[1:] + t[:-1] * ae[:-1]) * dt))
    if np.isfinite(setpoint).all():
        change = np.flatnonzero(np.r_[True, np.diff(setpoint) != 0])
    else:
        change = np.array([0])
    overshoot = 0.0
    settle = 0.0
    bounds = [*change.tolist(), e.size]
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        size = (
            abs(e[a])
            if a == 0 or not np.isfinite(setpoint).all()
            else abs(setpoint[a] - setpoint[a - 1])
        )
        if size <= 0:
            continue
        seg = e[a:b] * math.copysign(1.0, e[a]) if e[a] != 0 else e[a:b]
        past = -seg.min() if seg.size else 0.0
        overshoot = max(overshoot, max(past, 0.0) / size)
        if k == len(bounds) - 2:
            outside = np.flatnonzero(np.abs(e[a:b]) > SETTLING_BAND * size)
            settle = (
                0.0 if outside.size == 0 else float(t[min(a + outside[-1] + 1, t.size - 1)] - t[a])
            )
    return {"iae": iae, "itae": itae, "overshoot": float(overshoot), "settling_time_s": settle}


def check_names(where: str, needed: Sequence[str], offered: Sequence[str], what: str) -> None:
    """One line when a rule file needs an observation (or gives an action) the plant lacks."""
    missing = [n for n in needed if n not in offered]
    if missing:
        raise PlantError(
            f"{where}: the rule file's {what} {missing[0]!r} is not one the plant has; it has "
            f"{', '.join(offered) or 'none'}"
        )
