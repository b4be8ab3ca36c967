"""The FMI 3.0 co-simulation slave (pythonfmu3) of an exported component: every port is one FMI
3.0 variable, an array port an array variable with one ``<Dimension start="n"/>`` per axis
(row-major, the numpy order), e.g. the vision block's ``image`` input ``Int32[400][400]``.

Types: float64 -> Float64; float32 -> Float64 (exact); int32 -> Int32; uint8, uint16 -> Int32
with ``min="0"`` and ``max`` 255 / 65535 (lossless; the slot reads a 2-D one back as an
image); uint32 -> Int64 (lossless); int64 -> Int64; uint64 -> UInt64; bool -> Boolean; str (parameters) -> String. A port
whose kind is not ``tensor`` (an image, a pose) or whose dtype was widened (float32, uint8,
uint16) names both in a ``declaredType`` ``hector.<kind>.<dtype>`` (``hector.pose.float64``,
``hector.image.uint16``), a ``<TypeDefinitions>`` entry, so that this project's slot reads the
port back as it was (:func:`components.sdk.fmi.block.declared_type`). The
widening is pythonfmu3's: its binary implements the accessors of Float64, Int32, Int64, UInt64,
Boolean and String only. Parameters are ``fixed``, inputs carry their start values (every
element), outputs are ``calculated``; start values are written as the shortest text that reads
back as the same number (``repr``), the DefaultExperiment's stepSize is the component's period.
See :mod:`components.sdk.fmi.block` for what set-up and ``doStep`` do.
"""

from __future__ import annotations

import numpy as np
from pythonfmu3 import (
    Boolean,
    DefaultExperiment,
    Dimension,
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3Slave,
    Fmi3Variability,
    Int32,
    Int64,
    String,
    UInt64,
)

from components.sdk.fmi.block import (
    Block,
    add_type_definitions,
    add_unit_definitions,
    declared_type,
    double_text,
    fmu_description,
    python_type,
    variable_text,
)

#: port dtype -> pythonfmu3 variable class (the FMI 3.0 type)
TYPES = {
    "float64": Float64,
    "float32": Float64,
    "int32": Int32,
    "uint8": Int32,
    "uint16": Int32,
    "uint32": Int64,
    "int64": Int64,
    "uint64": UInt64,
    "bool": Boolean,
    "str": String,
}


def start_text(values: np.ndarray) -> str:
    """An FMI 3.0 start attribute (every element, row-major) that parses back exactly."""
    flat = np.asarray(values).reshape(-1)
    if flat.dtype.kind == "b":
        return " ".join("true" if v else "false" for v in flat.tolist())
    if flat.dtype.kind == "f":
        return " ".join(double_text(v) for v in flat.tolist())
    return " ".join(str(int(v)) for v in flat.tolist())


class ComponentSlave3(Fmi3Slave):
    """A component as an FMI 3.0 slave; its class and settings come from resources/."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.block = Block(self.resources)
        description = self.block.description
        self.description = fmu_description(description)
        self.author = "hector-cosim"
        self.default_experiment = DefaultExperiment(
            start_time=0.0, step_size=self.block.spec.period_ns / 1e9
        )
        # FMI 3.0 wants exactly one independent variable: the communication point [s]
        taken = {v.name for v in self.block.variables}
        self.time_name = next(n for n in ("time", "t", "hector_time") if n not in taken)
        self.time = 0.0
        self.register_variable(
            Float64(
                self.time_name,
                causality=Fmi3Causality.independent,
                variability=Fmi3Variability.continuous,
                description="simulated time [s]",
                getter=lambda: self.time,
            )
        )
        for variable in self.block.variables:
            kind = TYPES[variable.dtype]
            causality = Fmi3Causality[variable.causality.value]
            options = {"causality": causality, "description": variable_text(variable)}
            if causality is Fmi3Causality.parameter:
                options["variability"] = Fmi3Variability.fixed
            elif kind is not Float64:
                options["variability"] = Fmi3Variability.discrete
            else:
                options["variability"] = Fmi3Variability.continuous
            if causality is Fmi3Causality.output:
                options["initial"] = Fmi3Initial.calculated
            if variable.shape:
                options["dimensions"] = [Dimension(start=str(n)) for n in variable.shape]
            getter, setter = self._accessors(variable)
            self.register_variable(kind(variable.name, getter=getter, setter=setter, **options))

    def _accessors(self, variable):
        values, name = self.block.values, variable.name
        if variable.dtype == "str":
            return (lambda: values[name]), (lambda v: values.__setitem__(name, str(v)))
        python = python_type(variable.dtype)
        shape, dtype = variable.shape, variable.dtype
        if shape:

            def get():
                return values[name].reshape(-1).astype(python).tolist()

            def set_(value):
                values[name] = np.array(value, dtype=dtype).reshape(shape)

        else:

            def get():
                return python(values[name])

            def set_(value):
                values[name] = np.array(value, dtype=dtype)

        return get, (None if variable.causality.value == "output" else set_)

    def exit_initialization_mode(self):
        self.block.setup()

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.block.step(current_time, step_size)
        self.time = current_time + step_size
        return True

    def terminate(self):
        self.block.terminate()

    def to_xml(self, model_options=dict()):  # noqa: B006 (pythonfmu3's signature)
        root = super().to_xml(model_options)
        by_name = {v.name: v for v in self.block.variables}
        units, types = [], {}
        for element in root.find("ModelVariables"):
            variable = by_name.get(element.get("name"))
            if variable is None:
                continue
            if "start" in element.attrib:
                element.set("start", start_text(self.block.values[variable.name]))
            if variable.dtype in ("uint8", "uint16", "uint32"):  # wider integers: their range
                element.set("min", "0")
                element.set("max", str(np.iinfo(variable.dtype).max))
            if element.tag == "Float64" and variable.unit not in ("", "1"):
                element.set("unit", variable.unit)
                units.append(variable.unit)
            kind = declared_type(variable)
            if kind is not None:  # the port's kind and dtype, for an importer to read back
                element.set("declaredType", kind)
                types[kind] = f"{element.tag}Type"
        add_unit_definitions(root, units)
        add_type_definitions(root, types)
        return root
