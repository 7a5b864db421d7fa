"""Plants from a command-line spec (``--plant SPEC``) or a plant description.

========================  ==============================================================
``tank``                  the water tank (:mod:`fuzzytune.plants.tank`, python-control);
                          ``tank?hold_s=20&n_steps=6`` sets its options
``gymnasium:ENV-ID``      a gymnasium environment (:mod:`fuzzytune.plants.gym`)
``control:MOD:FUNC``      ``MOD.FUNC()`` returns a ``control.NonlinearIOSystem`` (or a
                          ready :class:`~fuzzytune.plants.lti.ControlPlant`); options
                          ``dt_s``, ``max_steps``
``fmu:PATH``              an FMI 2.0 co-simulation FMU through FMPy
``python:MOD:FUNC``       ``MOD.FUNC(**options)`` returns any object of the plant protocol
``stereo-head``           the simulated stereo head (:mod:`fuzzytune.plants.stereo_head`):
                          a scene of :mod:`fuzzytune.sim`, optionally a target moving in
                          depth (``stereo-head?scene=plane&amplitude_m=0.3&period_s=8``)
``replay:DATASET``        recorded sweeps, closed loop (:mod:`fuzzytune.evaluation.
                          replay_plant`; registered when :mod:`fuzzytune.evaluation.generic`
                          is imported, as every ``--plant`` command does)
========================  ==============================================================

Other modules add kinds with :func:`register_plant_kind` (a kind's factory takes the target
and the options).

Options follow a ``?`` as ``key=value`` pairs joined by ``&`` (numbers where they parse).
Modules are imported by name (never a file executed by path): ``MOD`` must be importable,
e.g. from the working directory. A bad spec is one :class:`~fuzzytune.errors.PlantError` line.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fuzzytune.errors import PlantError
from fuzzytune.plants.base import Plant

__all__ = ["make_plant", "parse_spec", "register_plant_kind", "KINDS"]

KINDS = ("tank", "gymnasium", "control", "fmu", "python", "stereo-head")
#: Kinds that take no target after ``kind:``.
_NO_TARGET = {"tank", "stereo-head"}
#: Registered kinds: kind -> (factory(target, **options), description).
_REGISTERED: dict[str, tuple[Callable[..., Any], str]] = {}


def register_plant_kind(kind: str, factory: Callable[..., Any], description: str = "") -> None:
    """Add a plant kind: ``kind:TARGET?options`` builds ``factory(TARGET, **options)``."""
    if kind in KINDS:
        raise PlantError(f"plant kind {kind!r} is built in")
    _REGISTERED[kind] = (factory, description)


def _kinds() -> tuple[str, ...]:
    return (*KINDS, *_REGISTERED)


def parse_spec(spec: str) -> tuple[str, str, dict[str, Any]]:
    """``"kind:target?k=v&..."`` -> ``(kind, target, options)``."""
    if not isinstance(spec, str) or not spec.strip():
        raise PlantError(f"--plant: expected a plant spec ({', '.join(_kinds())}), got {spec!r}")
    head, _, query = spec.strip().partition("?")
    kind, _, target = head.partition(":")
    if kind not in _kinds():
        raise PlantError(
            f"--plant {spec}: unknown plant kind {kind!r}; expected one of {', '.join(_kinds())} "
            "(e.g. tank, gymnasium:MountainCarContinuous-v0, python:mymodule:make_plant)"
        )
    options: dict[str, Any] = {}
    for pair in filter(None, query.split("&")):
        key, eq, value = pair.partition("=")
        if not eq or not key.isidentifier():
            raise PlantError(f"--plant {spec}: option {pair!r} is not key=value")
        options[key] = _number(value)
    if kind not in _NO_TARGET and not target:
        raise PlantError(f"--plant {spec}: {kind} needs a target after '{kind}:'")
    return kind, target, options


def _number(text: str) -> Any:
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def _callable(spec: str, target: str) -> Any:
    module, _, func = target.rpartition(":")
    if not module or not func:
        raise PlantError(f"--plant {spec}: expected MODULE:FUNCTION, got {target!r}")
    if "" not in sys.path and str(Path.cwd()) not in sys.path:
        sys.path.insert(0, str(Path.cwd()))
    try:
        mod = importlib.import_module(module)
    except ImportError as err:
        raise PlantError(f"--plant {spec}: cannot import {module!r}: {err}") from None
    fn = getattr(mod, func, None)
    if not callable(fn):
        raise PlantError(f"--plant {spec}: {module} has no callable {func!r}")
    return fn


def make_plant(spec: str) -> Plant:
    """Build the plant a spec names (see the module docstring)."""
    kind, target, options = parse_spec(spec)
    try:
        if kind == "tank":
            from fuzzytune.plants.tank import TankPlant

            plant: Any = TankPlant(**options)
        elif kind == "stereo-head":
            from fuzzytune.plants.stereo_head import StereoHeadPlant

            plant = StereoHeadPlant(**options)
        elif kind in _REGISTERED:
            plant = _REGISTERED[kind][0](target, **options)
        elif kind == "gymnasium":
            from fuzzytune.plants.gym import GymPlant

            plant = GymPlant(target, **options)
        elif kind == "fmu":
            from fuzzytune.plants.fmu import FmuPlant

            plant = FmuPlant(target, **options)
        elif kind == "control":
            from fuzzytune.plants.lti import ControlPlant

            made = _callable(spec, target)()
            if isinstance(made, ControlPlant):
                plant = made
            else:
                dt_s = float(options.pop("dt_s", 0.1))
                max_steps = int(options.pop("max_steps", 200))
                plant = ControlPlant(
                    made, _zeros(made), dt_s=dt_s, max_steps=max_steps, name=spec, **options
                )
        else:
            plant = _callable(spec, target)(**options)
    except TypeError as err:
        raise PlantError(f"--plant {spec}: {err}") from None
    for attr in ("reset", "step", "observation_names", "action_names", "dt_s", "max_steps"):
        if not hasattr(plant, attr):
            raise PlantError(
                f"--plant {spec}: the plant has no {attr!r} (docs/data.md: the plant protocol)"
            )
    return plant


def _zeros(system: Any) -> Any:
    import numpy as np

    return np.zeros(int(getattr(system, "nstates", 0)))
