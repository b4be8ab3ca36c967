"""An external FMI 2.0 or FMI 3.0 co-simulation FMU in the component slot, through fmpy.

Its variables come from the FMU's ``modelDescription.xml``: every variable with causality
``parameter``, ``input`` or ``output`` becomes a port (or parameter) of the same name, with the
dtype, shape and kind :mod:`components.fmu.ports` maps it to (a variable of a type that cannot
be a port refuses the FMU, naming it). FMI 2.0 variables are scalars; FMI 3.0 variables keep
their ``<Dimension>`` shape. The default step period is the FMU's ``DefaultExperiment stepSize``
(else 10 ms). The extra parameter ``fmu`` is the FMU file path (the scenario's ``fmu:`` field).
Parameters and inputs are checked against their FMI type and declared min / max: a parameter
out of range is refused before set-up (``check_parameters``), an input out of range is a
one-line fault of the step.

Stepping, the FMI convention: ``step(t, dt)`` sets the inputs at ``t``, calls ``doStep(t, dt)``
and returns the outputs, which are at ``t + dt`` (no feedthrough). An FMU whose ModelStructure
declares an output depending on an input (``<Output dependencies="...">`` naming an input) is a
feedthrough component instead: set-up leaves it in initialisation mode, and each step sets the
inputs at ``t`` (the first also leaves initialisation mode, so that the connected inputs are set
before it, as fmpy initialises), reads the outputs at ``t`` and then calls ``doStep(t, dt)``.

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
from functools import lru_cache
from typing import Any

import numpy as np

from components.fmu.check import check_fmu
from components.fmu.ports import Port, ports, range_problem, unsupported
from components.sdk.protocol import Causality, Component, ComponentDescription, Variable


class SimulationTerminated(RuntimeError):
    """A component asks the run to end here (an FMU answered doStep with terminate): the run
    ends with outcome ``terminated`` and this reason, keeping every step before this one."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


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


def feedthrough(model) -> bool:
    """Whether an output of ``model`` depends directly on an input: its ModelStructure lists an
    input among an ``<Output>``'s ``dependencies``. An output without the attribute is taken as
    the FMI convention's (its value after ``doStep(t, h)`` is at ``t + h``)."""
    for unknown in model.outputs:
        if any(d.causality == "input" for d in unknown.dependencies or ()):
            return True
    return False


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
        cannot = unsupported(model)
        if cannot:
            raise ValueError(
                f"{path}: variables of types the FMU slot cannot carry: {', '.join(cannot)} "
                "(ports are numbers and booleans; strings are parameters only)"
            )
        variables = [
            Variable("fmu", Causality.PARAMETER, "str", start=path, description="FMU file")
        ]
        for v, port in ports(model):
            variables.append(
                Variable(
                    v.name,
                    Causality(v.causality),
                    port.dtype,
                    port.shape,
                    unit=v.unit or (v.declaredType.unit if v.declaredType else None) or "1",
                    start=_parse_start(v.start, port.dtype, port.shape),
                    description=v.description or "",
                    kind=port.kind,
                )
            )
        step = None
        if model.defaultExperiment is not None and model.defaultExperiment.stepSize:
            step = float(model.defaultExperiment.stepSize)
        return ComponentDescription(
            model.modelName,
            tuple(variables),
            round((step or 0.01) * 1e9),
            feedthrough=feedthrough(model),
            description=model.description or "",
        )

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        """Each parameter outside its FMI type or its declared min / max, one line each."""
        path = parameters.get("fmu")
        if not isinstance(path, str) or check_fmu(path) is not None:
            return []  # describe names what is wrong with the file
        problems = []
        for _, port in ports(_model_description(path)):
            if port.causality == "parameter" and port.name in parameters:
                why = range_problem(port, parameters[port.name], f"parameter {port.name!r}")
                if why is not None:
                    problems.append(why)
        return problems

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
        self._ports = {port.name: port for _, port in ports(model)}
        for name, value in parameters.items():
            if name != "fmu" and name in self._ports:
                self._set(self._ports[name], value)
        if self._fmi3:
            self._fmu.enterInitializationMode(startTime=start_ns * 1e-9)
        else:
            self._fmu.enterInitializationMode()
        description = self.describe(parameters)
        self._inputs = [self._ports[name] for name in description.inputs]
        self._outputs = [self._ports[name] for name in description.outputs]
        self._feedthrough = description.feedthrough
        if self._feedthrough:  # initialised at the first step, with the inputs at start_ns set
            self._initialised = False
            return None
        self._fmu.exitInitializationMode()
        self._initialised = True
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
    def _set(self, port: Port, value) -> None:
        if port.dtype == "str":
            self._fmu.setString([port.reference], [str(value)])
            return
        why = range_problem(port, value, f"{port.causality} {port.name!r}")
        if why is not None:
            raise ValueError(why)
        kind = float if port.dtype.startswith("float") else bool if port.dtype == "bool" else int
        values = [kind(x) for x in np.asarray(value).reshape(-1).tolist()]
        getattr(self._fmu, f"set{port.accessor(self._fmi3)}")([port.reference], values)

    def _get(self, port: Port):
        fmu = self._fmu
        getter = getattr(fmu, f"get{port.accessor(self._fmi3)}")
        if not self._fmi3:
            return np.array(getter([port.reference])[0], dtype=port.dtype)
        values = getter([port.reference], nValues=port.size)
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
        t, h = t_ns * 1e-9, dt_ns * 1e-9
        if not self._feedthrough:
            self._messages.clear()
            self._do_step(t, h)
            return self._read_outputs()
        if not self._initialised:  # the inputs at the start are set: as fmpy initialises
            self._fmu.exitInitializationMode()
            self._initialised = True
        outputs = self._read_outputs()  # at t, of the inputs at t
        self._messages.clear()
        try:
            self._do_step(t, h)
        except SimulationTerminated as ended:  # the outputs at t stand; the run ends next step
            self._pending = ended.reason
        return outputs

    def _do_step(self, t: float, h: float) -> None:
        if self._fmi3:
            self._do_step3(t, h)
        else:
            self._do_step2(t, h)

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
