"""An external FMI 2.0 co-simulation FMU in the component slot, through fmpy.

Its variables come from the FMU's ``modelDescription.xml``: every scalar variable with causality
``parameter``, ``input`` or ``output`` of type Real (float64), Integer (int32) or Boolean (bool)
becomes a scalar port of the same name. The default step period is the FMU's
``DefaultExperiment stepSize`` (else 10 ms). ``step(t, dt)`` sets the inputs, calls
``fmi2DoStep(t, dt)`` and returns the outputs, which are at ``t + dt`` (no feedthrough).
The extra parameter ``fmu`` is the FMU file path (the scenario's ``fmu:`` field).
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np

from components.fmu.check import check_fmu
from components.protocol import Causality, Component, ComponentDescription, Variable

_TYPES = {"Real": "float64", "Integer": "int32", "Boolean": "bool"}


@lru_cache(maxsize=16)
def _model_description(path: str):
    from fmpy import read_model_description

    return read_model_description(path, validate=True)


def _start(variable, dtype: str):
    if variable.start is None:
        return None
    if dtype == "bool":
        return str(variable.start).lower() in ("true", "1")
    return float(variable.start) if dtype == "float64" else int(variable.start)


class FmuComponent(Component):
    """Wraps one FMU instance; see the module docstring for the port mapping."""

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        path = (parameters or {}).get("fmu")
        if not isinstance(path, str):
            raise ValueError("an FMU component needs the parameter 'fmu' (path to the .fmu file)")
        problem = check_fmu(path)
        if problem is not None:
            raise ValueError(f"{path}: {problem[0]}")
        model = _model_description(path)
        variables = [
            Variable("fmu", Causality.PARAMETER, "str", start=path, description="FMU file")
        ]
        for v in model.modelVariables:
            if v.causality not in ("parameter", "input", "output") or v.type not in _TYPES:
                continue
            dtype = _TYPES[v.type]
            if v.causality == "parameter" and dtype == "int32":
                dtype = "int64"
            variables.append(
                Variable(
                    v.name,
                    Causality(v.causality),
                    dtype,
                    (),
                    unit=v.unit or (v.declaredType.unit if v.declaredType else None) or "1",
                    start=_start(v, dtype),
                    description=v.description or "",
                )
            )
        step = None
        if model.defaultExperiment is not None and model.defaultExperiment.stepSize:
            step = float(model.defaultExperiment.stepSize)
        return ComponentDescription(
            model.modelName,
            tuple(variables),
            round((step or 0.01) * 1e9),
            description=model.description or "",
        )

    def setup(self, parameters, seed, start_ns, world=None):
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        path = parameters["fmu"]
        model = _model_description(path)
        self._unzipped = extract(path)
        self._fmu = FMU2Slave(
            guid=model.guid,
            unzipDirectory=self._unzipped,
            modelIdentifier=model.coSimulation.modelIdentifier,
            instanceName="hector",
        )
        self._fmu.instantiate()
        self._fmu.setupExperiment(startTime=start_ns * 1e-9)
        self._refs = {
            v.name: (v.valueReference, _TYPES[v.type])
            for v in model.modelVariables
            if v.type in _TYPES
        }
        for name, value in parameters.items():
            if name != "fmu" and name in self._refs:
                self._set(name, value)
        self._fmu.enterInitializationMode()
        self._fmu.exitInitializationMode()
        description = self.describe(parameters)
        self._inputs = list(description.inputs)
        self._outputs = list(description.outputs)
        return self._read_outputs()

    def _set(self, name: str, value) -> None:
        reference, dtype = self._refs[name]
        if dtype == "float64":
            self._fmu.setReal([reference], [float(value)])
        elif dtype == "int32":
            self._fmu.setInteger([reference], [int(value)])
        else:
            self._fmu.setBoolean([reference], [bool(value)])

    def _read_outputs(self) -> dict[str, np.ndarray]:
        out = {}
        for name in self._outputs:
            reference, dtype = self._refs[name]
            if dtype == "float64":
                out[name] = np.float64(self._fmu.getReal([reference])[0])
            elif dtype == "int32":
                out[name] = np.int32(self._fmu.getInteger([reference])[0])
            else:
                out[name] = np.bool_(self._fmu.getBoolean([reference])[0])
        return out

    def step(self, t_ns, dt_ns, inputs):
        for name in self._inputs:
            self._set(name, inputs[name])
        status = self._fmu.doStep(
            currentCommunicationPoint=t_ns * 1e-9, communicationStepSize=dt_ns * 1e-9
        )
        if status not in (None, 0):
            raise RuntimeError(f"fmi2DoStep returned status {status}")
        return self._read_outputs()

    def terminate(self) -> None:
        fmu = getattr(self, "_fmu", None)
        if fmu is not None:
            self._fmu = None
            fmu.terminate()
            fmu.freeInstance()
            shutil.rmtree(self._unzipped, ignore_errors=True)
