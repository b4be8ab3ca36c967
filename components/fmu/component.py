"""An external FMI 2.0 or FMI 3.0 co-simulation FMU in the component slot, through fmpy.

Its variables come from the FMU's ``modelDescription.xml``. Every variable with causality
``parameter``, ``input`` or ``output`` of a type in :data:`FMI2_TYPES` / :data:`FMI3_TYPES`
becomes a port (or parameter) of the same name: FMI 2.0 variables are scalars; FMI 3.0 variables
keep their ``<Dimension>`` shape (fixed ``start`` dimensions, or a structural parameter's start
value); a 2-D UInt8 or UInt16 array is an image port (it connects to a camera's image), and so
is a 2-D integer array declared within 0..255 or 0..65535 (an image this project exported as
Int32); every other array is a tensor. Strings are parameters only; other types are not mapped. The default step
period is the FMU's ``DefaultExperiment stepSize`` (else 10 ms). ``step(t, dt)`` sets the
inputs, calls ``doStep(t, dt)`` and returns the outputs, which are at ``t + dt`` (no
feedthrough, the FMI convention). The extra parameter ``fmu`` is the FMU file path (the scenario's ``fmu:`` field).

An FMU that ends the simulation ends the run (:class:`SimulationTerminated`, outcome
``terminated``): FMI 2.0 ``fmi2DoStep`` answering ``fmi2Discard`` with the status
``fmi2Terminated`` true (the Reference FMU ``Stair``), FMI 3.0 ``fmi3DoStep`` with
``terminateSimulation`` set. A discarded step's outputs are never returned, so the run keeps
exactly the steps before it; a step that completed (FMI 3.0 ``fmi3OK``) and asked to terminate
is returned, and the run ends at the next step. The reason is the FMU's last log message of
that step, if it logged one.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from components.fmu.check import check_fmu
from components.sdk.protocol import Causality, Component, ComponentDescription, Variable

#: FMI 2.0 type -> port dtype (Integer parameters are int64, ports int32)
FMI2_TYPES = {"Real": "float64", "Integer": "int32", "Boolean": "bool", "String": "str"}
#: FMI 3.0 type -> port dtype; the narrow integers travel as int32 (lossless)
FMI3_TYPES = {
    "Float64": "float64",
    "Float32": "float32",
    "Int8": "int32",
    "Int16": "int32",
    "Int32": "int32",
    "UInt8": "uint8",
    "UInt16": "uint16",
    "Int64": "int64",
    "Boolean": "bool",
    "String": "str",
}
_SETTERS2 = {"Real": "setReal", "Integer": "setInteger", "Boolean": "setBoolean"}
#: dtypes that only parameters may have (components.sdk.protocol.PARAMETER_DTYPES)
PARAMETER_ONLY = ("int64", "str")


class SimulationTerminated(RuntimeError):
    """A component asks the run to end here (an FMU answered doStep with terminate): the run
    ends with outcome ``terminated`` and this reason, keeping every step before this one."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


@dataclass(frozen=True)
class _Port:
    """How one mapped variable is read and written: FMI type, value reference, shape."""

    name: str
    fmi_type: str
    reference: int
    dtype: str
    shape: tuple[int, ...]
    causality: str

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1


@lru_cache(maxsize=16)
def _model_description(path: str):
    from fmpy import read_model_description

    return read_model_description(path, validate=True)


def _parse_start(text: Any, dtype: str, shape: tuple[int, ...]):
    """A variable's start attribute as a value of ``dtype`` (an array's whitespace-separated
    list, or one value for every element)."""
    if text is None:
        return None
    if dtype == "str":
        return str(text)
    words = str(text).split() if shape else [str(text)]

    def one(word: str):
        if dtype == "bool":
            return word.lower() in ("true", "1")
        return float(word) if dtype in ("float64", "float32") else int(word)

    values = [one(w) for w in words]
    if not shape:
        return values[0]
    size = int(np.prod(shape))
    if len(values) == 1:
        values = values * size
    if len(values) != size:
        return None  # a start that does not fill the array is no usable start value
    return np.array(values, dtype=dtype).reshape(shape).tolist()


def _ports(model) -> list[tuple[Any, _Port]]:
    """The mapped variables of ``model``: (fmpy's variable, how to access it)."""
    fmi3 = model.fmiVersion.startswith("3")
    types = FMI3_TYPES if fmi3 else FMI2_TYPES
    ports = []
    for v in model.modelVariables:
        if v.causality not in ("parameter", "input", "output") or v.type not in types:
            continue
        dtype = types[v.type]
        if v.causality == "parameter" and dtype == "int32" and not fmi3:
            dtype = "int64"
        if v.causality != "parameter" and dtype in PARAMETER_ONLY:
            continue
        shape = tuple(int(s) for s in (v.shape or ())) if fmi3 else ()
        if len(shape) == 2 and dtype == "int32" and v.causality != "parameter":
            dtype = _image_dtype(v) or dtype
        port = _Port(v.name, v.type, int(v.valueReference), dtype, shape, v.causality)
        ports.append((v, port))
    return ports


def _image_dtype(variable) -> str | None:
    """uint8 / uint16 for a 2-D integer array whose declared range is 0..255 / 0..65535 (how
    this project's FMI 3.0 export writes an image: Int32 with min and max), else None."""
    try:
        low, high = int(variable.min), int(variable.max)
    except (TypeError, ValueError):
        return None
    if low < 0:
        return None
    return "uint8" if high <= 255 else "uint16" if high <= 65535 else None


def _is_image(port: _Port) -> bool:
    """A 2-D UInt8 / UInt16 port is an image (a camera frame: foxglove.RawImage on the bus),
    so that it connects to an image port such as the renderer's."""
    return (
        port.causality != "parameter"
        and len(port.shape) == 2
        and port.dtype
        in (
            "uint8",
            "uint16",
        )
    )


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
        for v, port in _ports(model):
            variables.append(
                Variable(
                    v.name,
                    Causality(v.causality),
                    port.dtype,
                    port.shape,
                    unit=v.unit or (v.declaredType.unit if v.declaredType else None) or "1",
                    start=_parse_start(v.start, port.dtype, port.shape),
                    description=v.description or "",
                    kind="image" if _is_image(port) else "tensor",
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

        path = parameters["fmu"]
        model = _model_description(path)
        self._fmi3 = model.fmiVersion.startswith("3")
        self._unzipped = extract(path)
        self._messages: list[str] = []  # the FMU's log messages of the current call
        self._pending: str | None = None  # a completed step asked to terminate: why
        identifier = model.coSimulation.modelIdentifier
        if self._fmi3:
            from fmpy.fmi3 import FMU3Slave

            self._fmu = FMU3Slave(
                guid=model.guid,
                unzipDirectory=self._unzipped,
                modelIdentifier=identifier,
                instanceName="hector",
            )
            self._fmu.instantiate(loggingOn=True, logMessage=self._log3)
        else:
            from fmpy.fmi2 import FMU2Slave

            self._fmu = FMU2Slave(
                guid=model.guid,
                unzipDirectory=self._unzipped,
                modelIdentifier=identifier,
                instanceName="hector",
            )
            self._fmu.instantiate(callbacks=self._callbacks2(), loggingOn=True)
            self._fmu.setupExperiment(startTime=start_ns * 1e-9)
        self._ports = {port.name: port for _, port in _ports(model)}
        for name, value in parameters.items():
            if name != "fmu" and name in self._ports:
                self._set(self._ports[name], value)
        if self._fmi3:
            self._fmu.enterInitializationMode(startTime=start_ns * 1e-9)
        else:
            self._fmu.enterInitializationMode()
        self._fmu.exitInitializationMode()
        description = self.describe(parameters)
        self._inputs = [self._ports[name] for name in description.inputs]
        self._outputs = [self._ports[name] for name in description.outputs]
        return self._read_outputs()

    # ------------------------------------------------------------------ the FMU's log
    def _log3(self, environment, status, category, message) -> None:
        if status >= 1:  # warning, discard, error, fatal: what a reason is made of
            self._messages.append(message.decode("utf-8", "replace") if message else "")

    def _callbacks2(self):
        """FMI 2.0 callbacks whose logger keeps the FMU's messages (formatted by fmpy's
        proxy, which expands the logger's printf-style arguments)."""
        from ctypes import byref

        from fmpy.fmi2 import (
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        def logger(environment, instance, status, category, message):
            if status >= 1:
                self._messages.append(message.decode("utf-8", "replace") if message else "")

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(callbacks))
        except Exception:  # no proxy on this platform: messages stay unformatted
            pass
        self._keep_callbacks = callbacks  # ctypes keeps no reference of its own
        return callbacks

    # ------------------------------------------------------------------ values
    def _set(self, port: _Port, value) -> None:
        if port.dtype == "str":
            self._fmu.setString([port.reference], [str(value)])
            return
        kind = float if port.dtype.startswith("float") else bool if port.dtype == "bool" else int
        values = [kind(x) for x in np.asarray(value).reshape(-1).tolist()]
        name = _SETTERS2[port.fmi_type] if not self._fmi3 else f"set{port.fmi_type}"
        getattr(self._fmu, name)([port.reference], values)

    def _get(self, port: _Port):
        fmu = self._fmu
        if not self._fmi3:
            getter = getattr(fmu, _SETTERS2[port.fmi_type].replace("set", "get", 1))
            return np.array(getter([port.reference])[0], dtype=port.dtype)
        values = getattr(fmu, f"get{port.fmi_type}")([port.reference], nValues=port.size)
        array = np.array(values, dtype=port.dtype)
        return array.reshape(port.shape) if port.shape else array.reshape(())

    def _read_outputs(self) -> dict[str, np.ndarray]:
        return {port.name: self._get(port) for port in self._outputs}

    # ------------------------------------------------------------------ stepping
    def step(self, t_ns, dt_ns, inputs):
        if self._pending is not None:
            raise SimulationTerminated(self._pending)
        for port in self._inputs:
            self._set(port, inputs[port.name])
        self._messages.clear()
        t, h = t_ns * 1e-9, dt_ns * 1e-9
        if self._fmi3:
            self._do_step3(t, h)
        else:
            self._do_step2(t, h)
        return self._read_outputs()

    def _reason(self, t: float, default: str) -> str:
        said = [m.strip() for m in self._messages if m.strip()]
        return said[-1] if said else f"{default} at t = {t:.9g} s"

    def _do_step2(self, t: float, h: float) -> None:
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import fmi2Discard, fmi2Terminated

        try:
            self._fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException as error:
            if error.status != fmi2Discard:
                raise RuntimeError(f"fmi2DoStep at t = {t:.9g} s: {error}") from None
            try:
                terminated = self._fmu.getBooleanStatus(fmi2Terminated)
            except FMICallException:
                terminated = False
            if terminated:
                raise SimulationTerminated(
                    self._reason(t, "the FMU ended the simulation (fmi2Terminated)")
                ) from None
            raise RuntimeError(
                f"fmi2DoStep discarded the step at t = {t:.9g} s without ending the simulation"
                " (the slot does not repeat steps)"
            ) from None

    def _do_step3(self, t: float, h: float) -> None:
        from ctypes import byref

        from fmpy.fmi1 import FMICallException
        from fmpy.fmi3 import fmi3Boolean, fmi3Discard, fmi3Float64

        event, terminate, early, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
        try:
            self._fmu.fmi3DoStep(
                self._fmu.component,
                t,
                h,
                fmi3Boolean(True),
                byref(event),
                byref(terminate),
                byref(early),
                byref(last),
            )
        except FMICallException as error:
            if error.status == fmi3Discard and terminate.value:
                raise SimulationTerminated(
                    self._reason(t, "the FMU ended the simulation (terminateSimulation)")
                ) from None
            raise RuntimeError(f"fmi3DoStep at t = {t:.9g} s: {error}") from None
        if terminate.value:  # this step completed; the run ends at the next one
            self._pending = self._reason(
                t + h, "the FMU ended the simulation (terminateSimulation)"
            )

    def terminate(self) -> None:
        fmu = getattr(self, "_fmu", None)
        if fmu is not None:
            self._fmu = None
            try:
                fmu.terminate()
            except Exception:  # e.g. after a discarded step: the instance is freed anyway
                pass
            finally:
                fmu.freeInstance()
                shutil.rmtree(self._unzipped, ignore_errors=True)
