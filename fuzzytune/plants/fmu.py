"""FMUs (FMI 2.0 co-simulation) as plants through FMPy (the only module that imports ``fmpy``).

``FmuPlant("tank.fmu")`` reads the model description, extracts the FMU once and instantiates
it per episode. The FMU's real *input* variables are the actions, its real *outputs* the
observations (by their names); each ``step`` sets the inputs and calls ``doStep`` over one
communication step ``dt_s`` (default: the experiment's ``stepSize``, else 0.1 s). ``reset``
re-initialises the FMU; a parameter named ``seed`` (when the FMU has one) receives the
episode's seed, and ``start`` values given as ``parameters`` are set before initialisation.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fuzzytune.errors import PlantError

__all__ = ["FmuPlant"]


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


class FmuPlant:
    """An FMI 2.0 co-simulation FMU behind the plant protocol (see the module docstring)."""

    def __init__(
        self,
        path: str | Path,
        *,
        dt_s: float | None = None,
        max_steps: int | None = None,
        parameters: Mapping[str, float] | None = None,
    ) -> None:
        try:
            from fmpy import extract, read_model_description
        except ModuleNotFoundError:
            raise PlantError(
                f"fmu:{path} needs FMPy, which is not installed: pip install 'fuzzytune[plants]'"
            ) from None
        self.path = Path(path)
        if not self.path.is_file():
            raise PlantError(f"{self.path}: no such FMU file")
        try:
            md = read_model_description(str(self.path))
        except Exception as err:  # FMPy raises plain exceptions on bad archives and XML
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise PlantError(f"{self.path}: not a readable FMU: {msg}") from None
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise PlantError(
                f"{self.path}: expected an FMI 2.0 co-simulation FMU, got FMI {md.fmiVersion}"
                f"{'' if md.coSimulation else ' without co-simulation'}"
            )
        self._md = md
        reals = [v for v in md.modelVariables if v.type == "Real"]
        self._vr = {v.name: v.valueReference for v in md.modelVariables}
        self.action_names = tuple(v.name for v in reals if v.causality == "input")
        self.observation_names = tuple(v.name for v in reals if v.causality == "output")
        if not self.observation_names:
            raise PlantError(f"{self.path}: the FMU has no real output to observe")
        exp = md.defaultExperiment
        step = dt_s if dt_s is not None else (float(exp.stepSize) if exp and exp.stepSize else 0.1)
        self.dt_s = float(step)
        stop = float(exp.stopTime) if exp and exp.stopTime else 100 * self.dt_s
        self.max_steps = (
            int(max_steps) if max_steps is not None else max(1, round(stop / self.dt_s))
        )
        self._parameters = dict(parameters or {})
        for name in self._parameters:
            if name not in self._vr:
                raise PlantError(f"{self.path}: no variable {name!r} to set")
        self._dir = extract(str(self.path))
        self._fmu: Any = None
        self._t = 0.0

    def _free(self) -> None:
        if self._fmu is not None:
            try:
                self._fmu.terminate()
            finally:
                self._fmu.freeInstance()
            self._fmu = None

    def close(self) -> None:
        """Free the instance and delete the extracted files."""
        self._free()
        shutil.rmtree(self._dir, ignore_errors=True)

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def _read(self) -> dict[str, float]:
        values = self._fmu.getReal([self._vr[n] for n in self.observation_names])
        return dict(zip(self.observation_names, map(float, values)))

    def reset(self, seed: int) -> dict[str, float]:
        try:
            return self._reset(seed)
        except PlantError:
            raise
        except Exception as err:  # FMPy raises plain exceptions (a missing binary, FMI errors)
            raise PlantError(f"{self.path}: cannot start the FMU: {_one_line(err)}") from None

    def _reset(self, seed: int) -> dict[str, float]:
        from fmpy.fmi2 import FMU2Slave

        self._free()
        md = self._md
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self._dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="fuzzytune",
        )
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        params = dict(self._parameters)
        if "seed" in self._vr:
            params["seed"] = float(seed)
        for name, value in params.items():
            var = next(v for v in md.modelVariables if v.name == name)
            if var.type == "Integer":
                fmu.setInteger([var.valueReference], [int(value)])
            else:
                fmu.setReal([var.valueReference], [float(value)])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self._fmu = fmu
        self._t = 0.0
        return self._read()

    def step(self, actions: Mapping[str, float]) -> tuple[dict[str, float], bool]:
        try:
            u = [float(actions[k]) for k in self.action_names]
        except KeyError as err:
            raise PlantError(
                f"{self.path}: no action {err.args[0]!r}; the FMU's inputs are "
                f"{', '.join(self.action_names)}"
            ) from None
        if self._fmu is None:
            raise PlantError(f"{self.path}: step before reset")
        try:
            if u:
                self._fmu.setReal([self._vr[k] for k in self.action_names], u)
            self._fmu.doStep(currentCommunicationPoint=self._t, communicationStepSize=self.dt_s)
            values = self._read()
        except Exception as err:  # fmpy.fmi2.FMICallException and the like
            raise PlantError(
                f"{self.path}: the FMU failed at t = {self._t:g} s: {_one_line(err)}"
            ) from None
        self._t += self.dt_s
        return values, False
