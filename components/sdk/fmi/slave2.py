"""The FMI 2.0 co-simulation slave (pythonfmu) of an exported component: every element of a
fixed-size array port is one scalar variable, named in the structured convention with Modelica's
1-based indices (``joint_angles[1]`` .. ``joint_angles[18]``, ``m[1,2]``).

Types: float64 and float32 -> Real; int32, int64, uint8, uint16 -> Integer; bool -> Boolean;
str (parameters) -> String. Parameters have variability ``fixed`` (set before initialisation),
inputs carry their start values, outputs are ``calculated`` (listed in InitialUnknowns); every
start value is written as the shortest text that reads back as the same number (``repr``). The
DefaultExperiment has the component's step period as its stepSize. See
:mod:`components.sdk.fmi.block` for what set-up and ``doStep`` do.
"""

from __future__ import annotations

import numpy as np
from pythonfmu import (
    Boolean,
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Initial,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)

from components.sdk.fmi.block import (
    Block,
    add_unit_definitions,
    double_text,
    fmu_description,
    python_type,
    variable_text,
)

#: port dtype -> pythonfmu variable class (the FMI 2.0 type)
TYPES = {
    "float64": Real,
    "float32": Real,
    "int32": Integer,
    "int64": Integer,
    "uint8": Integer,
    "uint16": Integer,
    "bool": Boolean,
    "str": String,
}


def element_names(name: str, shape: tuple[int, ...]):
    """(FMI 2.0 name, numpy index) of every element of a variable, in row-major order."""
    if not shape:
        yield name, ()
        return
    for index in np.ndindex(*shape):
        yield f"{name}[{','.join(str(i + 1) for i in index)}]", index


def start_text(value) -> str:
    """An FMI start attribute that parses back to exactly ``value``."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return double_text(value)
    return str(int(value))


class ComponentSlave2(Fmi2Slave):
    """A component as an FMI 2.0 slave; its class and settings come from resources/."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.block = Block(self.resources)
        description = self.block.description
        self.description = fmu_description(description)
        self.author = "hector-cosim"
        self.default_experiment = DefaultExperiment(
            start_time=0.0, step_size=self.block.spec.period_ns / 1e9
        )
        self._getters = {}  # FMI name -> getter (for the start values)
        self._units = {}  # FMI name -> unit (Real variables with a unit other than "1")
        for variable in self.block.variables:
            kind = TYPES[variable.dtype]
            causality = Fmi2Causality[variable.causality.value]
            options = {"causality": causality, "description": variable_text(variable)}
            if causality is Fmi2Causality.parameter:
                options["variability"] = Fmi2Variability.fixed
            elif kind is not Real:
                options["variability"] = Fmi2Variability.discrete
            if causality is Fmi2Causality.output:
                options["initial"] = Fmi2Initial.calculated
            for fmi_name, index in element_names(variable.name, variable.shape):
                getter, setter = self._accessors(variable, index)
                self._getters[fmi_name] = getter
                if variable.unit not in ("", "1"):
                    self._units[fmi_name] = variable.unit
                self.register_variable(kind(fmi_name, getter=getter, setter=setter, **options))

    def _accessors(self, variable, index):
        values, name = self.block.values, variable.name
        if variable.dtype == "str":
            return (lambda: values[name]), (lambda v: values.__setitem__(name, str(v)))
        python = python_type(variable.dtype)

        def get():
            return python(values[name][index])

        def set_(value):
            values[name][index] = value

        return get, (None if variable.causality.value == "output" else set_)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.block.start_ns = round(start_time * 1e9)

    def exit_initialization_mode(self):
        self.block.setup()

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.block.step(current_time, step_size)
        return True

    def terminate(self):
        self.block.terminate()

    def to_xml(self, model_options=dict()):  # noqa: B006 (pythonfmu's signature)
        root = super().to_xml(model_options)
        variables = root.find("ModelVariables")
        outputs, units = [], []
        for position, scalar in enumerate(variables, start=1):
            typed = scalar[0]
            if "start" in typed.attrib and typed.tag != "String":
                typed.set("start", start_text(self._getters[scalar.get("name")]()))
            unit = self._units.get(scalar.get("name"))
            if typed.tag == "Real" and unit:
                typed.set("unit", unit)
                units.append(unit)
            if scalar.get("causality") == "output":
                outputs.append(position)
        add_unit_definitions(root, units)
        structure = root.find("ModelStructure")
        if outputs:
            unknowns = structure.makeelement("InitialUnknowns", {})
            for position in outputs:
                unknowns.append(unknowns.makeelement("Unknown", {"index": str(position)}))
            structure.append(unknowns)
        return root
