"""The component inside an exported FMU: what the FMI 2.0 and 3.0 slaves
(:mod:`components.sdk.fmi.slave2`, :mod:`components.sdk.fmi.slave3`) share, with no FMI library imported.

An exported FMU carries ``resources/hector_export.json`` (:class:`ExportSpec`): the component's
class (``module:Class``), the parameters given at export, the world (or none), the seed and the
step period. :class:`Block` holds one value array per variable (parameters, inputs, outputs, in
the dtype and shape of the component's description), sets the component up when the FMU leaves
initialisation mode and steps it on ``doStep``:

* set-up: the parameters as the FMU holds them then (start values, or what the importer set),
  resolved and checked by :func:`components.sdk.protocol.host_parameters` as every host does; ``setup``'s
  initial outputs replace the outputs' start values;
* ``doStep(t, h)``: ``step(round(t 1e9), round(h 1e9), inputs)``; its outputs are what the FMU
  reports after the step (at ``t + h``, the FMI convention; a feedthrough component's outputs of
  the inputs at ``t``).

Parameters whose values change the component's description (e.g. an image size) cannot be
changed in the FMU: set-up refuses a description other than the exported one.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from components.sdk.protocol import ComponentDescription, Variable, coerce, host_parameters

SPEC_FILE = "hector_export.json"


@dataclass(frozen=True)
class ExportSpec:
    """What an exported FMU runs. ``period_ns`` is the DefaultExperiment's stepSize [ns]."""

    class_spec: str  # "package.module:Class"
    parameters: dict[str, Any] = field(default_factory=dict)  # as given at export (JSON values)
    world: dict[str, Any] | None = None  # components.world.World.to_dict(), or no world
    seed: int = 0
    period_ns: int = 10_000_000
    fmi: int = 3  # 2 or 3

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1, sort_keys=True)

    @classmethod
    def read(cls, path: str | Path) -> ExportSpec:
        return cls(**json.loads(Path(path).read_text()))


def load_class(class_spec: str):
    module_name, _, class_name = class_spec.partition(":")
    return getattr(importlib.import_module(module_name), class_name)


def initial_value(variable: Variable) -> Any:
    """A variable's value before set-up: its start value, else zeros (an empty string)."""
    if variable.dtype == "str":
        return variable.start if variable.start is not None else ""
    if variable.start is not None:
        return np.array(coerce(variable.start, variable.dtype, variable.shape, variable.name))
    return np.zeros(variable.shape, dtype=variable.dtype)


class Block:
    """The exported component and one value per variable (see the module docstring)."""

    def __init__(self, resources: str | Path):
        self.spec = ExportSpec.read(Path(resources) / SPEC_FILE)
        self.component_class = load_class(self.spec.class_spec)
        self.description: ComponentDescription
        self.description, resolved = host_parameters(self.component_class, self.spec.parameters)
        self.values: dict[str, Any] = {}
        for variable in self.description.variables:
            if variable.causality.value == "parameter":
                value = resolved[variable.name]
                self.values[variable.name] = value if isinstance(value, str) else np.array(value)
            else:
                self.values[variable.name] = initial_value(variable)
        self.start_ns = 0
        self.component = None

    @property
    def variables(self) -> tuple[Variable, ...]:
        return self.description.variables

    def parameters(self) -> dict[str, Any]:
        """The parameters as JSON values, as a scenario would give them."""
        out = {}
        for name in self.description.parameters:
            value = self.values[name]
            out[name] = value if isinstance(value, str) else value.tolist()
        return out

    def setup(self) -> None:
        description, values = host_parameters(self.component_class, self.parameters())
        if _signature(description) != _signature(self.description):
            raise ValueError(
                "these parameter values change the component's ports or period; export the FMU "
                "again with them (hector export-fmu --set NAME=VALUE)"
            )
        world = None
        if self.spec.world is not None:
            from components.world import World

            world = World.from_dict(self.spec.world)
        self.component = self.component_class()
        initial = self.component.setup(values, int(self.spec.seed), self.start_ns, world)
        self._store(initial or {})

    def step(self, t: float, h: float) -> None:
        if self.component is None:
            self.setup()
        inputs = {
            name: np.array(self.values[name], dtype=v.dtype)
            for name, v in self.description.inputs.items()
        }
        outputs = self.component.step(round(t * 1e9), round(h * 1e9), inputs)
        self._store(outputs)

    def _store(self, outputs: Mapping[str, Any]) -> None:
        declared = self.description.outputs
        for name, value in outputs.items():
            variable = declared[name]
            self.values[name] = np.array(coerce(value, variable.dtype, variable.shape, name))

    def terminate(self) -> None:
        component, self.component = self.component, None
        if component is not None:
            component.terminate()


#: what the FMU's description adds for a feedthrough component
FEEDTHROUGH_NOTE = (
    "feedthrough block: the outputs after doStep(t, h) are those of the inputs at t, which an "
    "FMI importer reports at t + h (one step later than the block in a scenario)"
)


def fmu_description(description: ComponentDescription) -> str:
    """The FMU's ``description``: the component's, and for a feedthrough component the
    period's lag an FMI importer gives it (:data:`FEEDTHROUGH_NOTE`)."""
    text = description.description or description.name
    return f"{text} ({FEEDTHROUGH_NOTE})" if description.feedthrough else text


def python_type(dtype: str) -> type:
    """The Python type an FMI getter returns for a port of ``dtype``: float, bool or int."""
    if dtype.startswith("float"):
        return float
    return bool if dtype == "bool" else int


def variable_text(variable: Variable) -> str:
    """A variable's FMI description with its unit and type, e.g. ``measured joint angle [rad]
    (float64[18])``."""
    unit = f" [{variable.unit}]" if variable.unit not in ("", "1") else ""
    return f"{variable.description}{unit} ({variable.type_signature()})".strip()


def add_unit_definitions(root, units) -> None:
    """Declare ``units`` (names, as the variables use them) in the modelDescription ``root``'s
    ``<UnitDefinitions>``, which the schemas place right after ``<CoSimulation>``. The units
    are names only (no ``<BaseUnit>``): the project's units are SI-style strings."""
    names = sorted(set(units))
    if not names:
        return
    definitions = root.makeelement("UnitDefinitions", {})
    for name in names:
        definitions.append(definitions.makeelement("Unit", {"name": name}))
    position = [child.tag for child in root].index("CoSimulation") + 1
    root.insert(position, definitions)


#: the prefix of the declared types that carry a port's kind and dtype through an FMI 3.0 export
DECLARED_TYPE_PREFIX = "hector."
#: dtypes an FMI 3.0 export widens (float32 -> Float64, uint8 / uint16 -> Int32, uint32 -> Int64)
WIDENED_DTYPES = ("float32", "uint8", "uint16", "uint32")


def declared_type(variable: Variable) -> str | None:
    """The FMI 3.0 ``declaredType`` that carries a port's kind and dtype through an export:
    ``hector.<kind>.<dtype>`` (``hector.pose.float64``, ``hector.image.uint16``,
    ``hector.tensor.float32``) for an input or output that is not a tensor of its FMI type's
    own dtype; None for the others (a float64 tensor is a Float64 as it is) and parameters."""
    if variable.causality.value == "parameter":
        return None
    if variable.kind == "tensor" and variable.dtype not in WIDENED_DTYPES:
        return None
    return f"{DECLARED_TYPE_PREFIX}{variable.kind}.{variable.dtype}"


def read_declared_type(name: str | None) -> tuple[str, str] | None:
    """``(kind, dtype)`` of a :func:`declared_type` name, None for any other name."""
    if not name or not name.startswith(DECLARED_TYPE_PREFIX):
        return None
    kind, _, dtype = name[len(DECLARED_TYPE_PREFIX) :].partition(".")
    return (kind, dtype) if kind and dtype else None


def add_type_definitions(root, types: Mapping[str, str]) -> None:
    """Declare ``types`` (declared type name -> element, e.g. ``Float64Type``) in the FMI 3.0
    modelDescription ``root``'s ``<TypeDefinitions>``, which the schema places after
    ``<UnitDefinitions>`` and before ``<LogCategories>``, ``<DefaultExperiment>`` and
    ``<ModelVariables>``."""
    if not types:
        return
    definitions = root.makeelement("TypeDefinitions", {})
    for name in sorted(types):
        definitions.append(definitions.makeelement(types[name], {"name": name}))
    tags = [child.tag for child in root]
    later = ("LogCategories", "DefaultExperiment", "Annotations", "ModelVariables")
    root.insert(next(tags.index(t) for t in later if t in tags), definitions)


def double_text(value: float) -> str:
    """An xs:double that reads back as exactly ``value``: the shortest round-trip ``repr``, and
    XML Schema's spelling of the special values (``NaN``, ``INF``, ``-INF``)."""
    value = float(value)
    if value != value:
        return "NaN"
    if value in (float("inf"), float("-inf")):
        return "INF" if value > 0 else "-INF"
    return repr(value)


def _signature(description: ComponentDescription) -> str:
    """A description as comparable text (NaN start values compare equal as text)."""
    return json.dumps(description.to_dict(), sort_keys=True)
