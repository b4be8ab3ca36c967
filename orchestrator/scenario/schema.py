"""The scenario format as a JSON Schema (draft 2020-12), for editors: ``hector schema``.

Built from the validator's own definitions, never a second list of field names: the field tables
of :mod:`orchestrator.scenario.reader` and :mod:`components.world.reader`
(:class:`components.sdk.problems.Field`: kind, default, unit, bounds), the built-in components
(``BUILTIN_COMPONENTS``) and, per built-in component type, its parameters from its
``describe()`` (dtype and shape as the type, the default as ``default``, unit and default in
``description``, ``PARAMETER_CHOICES`` as an ``enum``), selected with ``if``/``then`` on
``component:``. An ``fmu:`` or ``class:`` component takes any parameters (its description is
only known by importing it or reading its file). The committed copy is
``docs/scenario.schema.json``; every shipped scenario points an editor at it with a first line
``# yaml-language-server: $schema=../docs/scenario.schema.json``.

The schema uses only keywords that mean the same in draft-07, the draft the YAML language server
(VS Code's YAML extension) implements: no ``prefixItems``, ``unevaluated*`` or ``dependent*``,
and no keyword beside a ``$ref`` (draft-07 ignores those).

What ``hector validate`` checks and this schema cannot say (an editor shows no error for these;
``hector validate`` does):

* the YAML itself: a key given twice, UTF-8, YAML-only values (``!!binary``, ``!!set``), and
  the YAML version: PyYAML reads YAML 1.1 (``1e300`` is a string, ``yes`` is true), an editor
  YAML 1.2 unless told ``yaml.yamlVersion: "1.1"``;
* NaN (``.nan``) where a number must be finite, and ``.inf`` where no maximum bounds it;
* a duration that is not a whole number of nanoseconds (``1e-12``, ``0.0100000001``); the
  int64-nanosecond maximum (about 292 years) is the largest float not above it;
* a float with an integral value (``3.0``) where an integer is required (a seed, a count, an
  ``octaves``): JSON Schema's ``integer`` accepts it, the validator does not;
* anything across fields or files: that a signal's component exists and has that output, that
  an input is connected at most once and inputs without a start value are, matching port
  types, periods and delays that are multiples of ``base_step``, algebraic loops,
  ``random_cylinders.radius`` min <= max and that the cylinders fit, ``region`` being required
  without a room, the start and goal inside the room, an FMU or mesh file that exists and reads,
  a ``class:`` that imports, and an FMU's or a custom class's parameters;
* ranges of component parameters, which a component checks in ``describe()`` (the renderer's
  ``width`` and ``height`` in 8..8192) or in ``check_parameters()`` (the renderer's
  ``fov_deg`` in (0, 360), dynamics' ``stiffness`` > 0, vision's time constants > 0):
  ``hector validate`` reports them;
* shapes of the example components' (``counter``, ``schedule``, ...) array parameters, which
  depend on the other parameters: the schema checks their nesting depth and element type.

Where it differs on purpose it is stricter (an editor flags what the validator lets through):
a boolean is no number and a number no boolean for a component parameter (the validator
coerces ``true`` to 1 and 0 / 1 to booleans); a null list item of ``world.cylinders`` (read as
a cylinder with every default); an empty value other than null (``''``, ``0``, ``false``) where
a list or mapping may be left out (``connections``, ``record.exclude``, ``parameters``, ...).
An instance name is ``\\w+``: any Unicode letter or digit and ``_`` in Python's regular
expressions (the validator's rule), ASCII only in an editor's (ECMA-262); an instance name YAML
reads as a number (``1:``) is rejected by the validator but is a string to an editor.
"""

from __future__ import annotations

import json
import math
from decimal import Decimal
from typing import Any

import numpy as np

from components.sdk.problems import INT64_MAX, SEED_MAX, Field
from orchestrator.scenario.model import BUILTIN_COMPONENTS, COMPONENT_KINDS, PACKAGED
from orchestrator.scenario.reader import TOP_LEVEL_FIELDS

DRAFT = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_ID = "urn:hector-cosim:scenario.schema.json"
#: ``component.output``: exactly one dot (orchestrator.scenario's signal references)
SIGNAL_PATTERN = r"^[^.]+\.[^.]+$"
#: instance names: letters, digits and _ (``\w`` is Unicode in Python, ASCII in ECMA-262)
INSTANCE_PATTERN = r"^\w+$"


def _max_seconds() -> float:
    """The largest float number of seconds whose nanoseconds fit in int64."""
    limit = float(Decimal(INT64_MAX) / 10**9)
    while Decimal(repr(limit)) * 10**9 > INT64_MAX:
        limit = math.nextafter(limit, 0.0)
    return limit


MAX_SECONDS = _max_seconds()


def _json_value(value: Any) -> Any:
    """A default as JSON: tuples and arrays as lists, numpy scalars as Python numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple | list):
        return [_json_value(v) for v in value]
    return value


def _text(description: str, unit: str = "", default: Any = None, kind: str = "") -> str:
    """``description [unit]. Type kind. Default: value.`` (unit "1", dimensionless, left out)"""
    text = description.rstrip(".")
    if unit and unit != "1":
        text += f" [{unit}]"
    text += "."
    if kind:
        text += f" Type {kind}."
    if default is not None:
        text += f" Default: {json.dumps(_json_value(default))}."
    return text


def _nullable(schema: dict[str, Any], nullable: bool) -> dict[str, Any]:
    if nullable:
        schema["type"] = [schema["type"], "null"]
    return schema


def _bounds(schema: dict[str, Any], field: Field) -> dict[str, Any]:
    if field.minimum is not None:
        schema["minimum"] = field.minimum
    if field.exclusive_minimum is not None:
        schema["exclusiveMinimum"] = field.exclusive_minimum
    if field.maximum is not None:
        schema["maximum"] = field.maximum
    return schema


def _vector(field: Field) -> dict[str, Any]:
    return {
        "type": "array",
        "items": _bounds({"type": "number"}, field),
        "minItems": field.length,
        "maxItems": field.length,
    }


def _value_schema(field: Field, path: str) -> dict[str, Any]:
    """The schema of a field's value, without its description."""
    kind = field.kind
    if kind == "any":
        return {}
    if kind == "name":
        return {"type": "string", "minLength": 1}
    if kind == "string":
        return {"type": "string", **({"pattern": field.pattern} if field.pattern else {})}
    if kind == "boolean":
        return {"type": "boolean"}
    if kind == "number":
        return _bounds({"type": "number"}, field)
    if kind == "integer":
        return _bounds({"type": "integer"}, field)
    if kind == "number_or_boolean":
        return {"type": ["number", "boolean"]}
    if kind == "seed":
        return {"type": "integer", "minimum": 0, "maximum": SEED_MAX}
    if kind == "duration":
        schema: dict[str, Any] = {"type": "number"}
        if field.minimum == 0:
            schema["minimum"] = 0
        else:
            schema["exclusiveMinimum"] = 0
        schema["maximum"] = MAX_SECONDS
        return schema
    if kind == "choice":
        return {"enum": list(field.choices)}
    if kind == "choices":
        return {"type": "array", "items": {"enum": list(field.choices)}, "uniqueItems": True}
    if kind == "vector":
        return _vector(field)
    if kind == "vectors":
        return _nullable({"type": "array", "items": _vector(field)}, field.nullable)
    if kind == "signal":
        return {"type": "string", "pattern": SIGNAL_PATTERN}
    if kind == "signals":
        schema = {"type": "array", "items": {"type": "string", "pattern": SIGNAL_PATTERN}}
        return _nullable(schema, field.nullable)
    if kind == "counts":
        schema = {
            "type": "object",
            "propertyNames": {"pattern": SIGNAL_PATTERN},
            "additionalProperties": {"type": "integer", "minimum": 1},
        }
        return _nullable(schema, field.nullable)
    if kind == "mapping":
        if field.fields is None:  # open: its keys depend on something else (parameters)
            return _nullable({"type": "object"}, field.nullable)
        return _nullable(_object(field.fields, path), field.nullable)
    if kind == "list":
        schema = {"type": "array", "items": _object(field.fields, f"{path}[]")}
        return _nullable(schema, field.nullable)
    if kind == "instances":
        return {
            "type": "object",
            "minProperties": 1,
            "propertyNames": {"pattern": INSTANCE_PATTERN},
            "additionalProperties": {"$ref": "#/$defs/component"},  # the one instances field
        }
    raise ValueError(f"{path}: no schema for a field of kind {kind!r}")  # a new kind: add it


def _field_schema(field: Field, path: str) -> dict[str, Any]:
    schema = {"description": _text(field.description, field.unit, field.default)}
    schema.update(_value_schema(field, path))
    if field.default is not None:
        schema["default"] = _json_value(field.default)
    return schema


def _object(fields: dict[str, Field], path: str) -> dict[str, Any]:
    """A mapping of exactly these fields (the validator reports any other as unknown)."""
    schema: dict[str, Any] = {
        "type": "object",
        "properties": {
            name: _field_schema(field, f"{path}.{name}" if path else name)
            for name, field in fields.items()
        },
        "additionalProperties": False,
    }
    required = [name for name, field in fields.items() if field.required]
    if required:
        schema["required"] = required
    return schema


# --------------------------------------------------------------------------- components
def _element(dtype: str) -> dict[str, Any]:
    """One value of a parameter's dtype (booleans are not numbers here, see the module doc)."""
    if dtype == "str":
        return {"type": "string"}
    if dtype == "bool":
        return {"type": "boolean"}
    if np.dtype(dtype).kind in "iu":
        info = np.iinfo(dtype)
        return {"type": "integer", "minimum": int(info.min), "maximum": int(info.max)}
    return {"type": "number"}


def _parameter_schema(variable, choices, exact_shape: bool) -> dict[str, Any]:
    """A parameter from its Variable: a scalar, or (a scalar broadcast to) an array of its
    shape, as ``components.sdk.protocol.coerce`` reads it."""
    element = _element(variable.dtype)
    if variable.dtype == "str" and choices:
        element["enum"] = list(choices)
    if variable.dtype == "str" or not variable.shape:
        schema = element
    else:
        array = dict(element)
        for size in reversed(variable.shape):
            array = {"type": "array", "items": array}
            if exact_shape:
                array.update(minItems=size, maxItems=size)
        schema = {"anyOf": [element, array]}
    if not variable.shape or variable.dtype == "str":
        kind = variable.dtype
    elif exact_shape:
        kind = f"{variable.dtype}[{'x'.join(str(s) for s in variable.shape)}]"
    else:  # its shape follows other parameters: neither it nor the default is fixed
        kind = f"{variable.dtype}, a {len(variable.shape)}-D array or one value for all"
    default = variable.start if exact_shape or not variable.shape else None
    return {
        "description": _text(variable.description or variable.name, variable.unit, default, kind),
        **schema,
        **({"default": _json_value(default)} if default is not None else {}),
    }


def component_parameters(name: str) -> dict[str, Any]:
    """The schema of ``parameters`` of the built-in component ``name`` (its ``describe()``)."""
    from components.sdk.runner import load_class

    component_class = load_class(BUILTIN_COMPONENTS[name])
    description = component_class.describe({})
    choices = getattr(component_class, "PARAMETER_CHOICES", {})
    exact = name in PACKAGED  # their parameters' shapes do not depend on other parameters
    parameters = description.parameters
    schema: dict[str, Any] = {
        "description": f"Parameters of the built-in component {name}"
        + (f": {description.description}." if description.description else "."),
        "type": ["object", "null"],
        "properties": {
            parameter: _parameter_schema(variable, choices.get(parameter, ()), exact)
            for parameter, variable in parameters.items()
        },
        "additionalProperties": False,
    }
    required = [p for p, v in parameters.items() if v.start is None]
    if required:
        schema["type"] = "object"
        schema["required"] = required
    return schema


def _component(fields: dict[str, Field], parameters: dict[str, dict]) -> dict[str, Any]:
    """A component instance; ``parameters``: the parameter schema of each built-in type."""
    schema = _object(fields, "component")
    schema["description"] = (
        f"A component instance: exactly one of {', '.join(COMPONENT_KINDS)}, and its period "
        "and parameters."
    )
    schema["oneOf"] = [{"required": [kind]} for kind in COMPONENT_KINDS]
    schema["allOf"] = []
    for name, parameter_schema in parameters.items():
        condition = {"required": ["component"], "properties": {"component": {"const": name}}}
        then: dict[str, Any] = {"properties": {"parameters": {"$ref": f"#/$defs/{name}"}}}
        if "required" in parameter_schema:
            then["required"] = ["parameters"]
        schema["allOf"].append({"if": condition, "then": then})
    return schema


# --------------------------------------------------------------------------- the schema
def build_schema() -> dict[str, Any]:
    """The scenario format as a JSON Schema (a dict ready for ``json.dumps``)."""
    parameters = {name: component_parameters(name) for name in BUILTIN_COMPONENTS}
    instance_fields = TOP_LEVEL_FIELDS["components"].fields
    definitions = {"component": _component(instance_fields, parameters), **parameters}
    root = _object(TOP_LEVEL_FIELDS, "")
    return {
        "$schema": DRAFT,
        "$id": SCHEMA_ID,
        "title": "hector-cosim scenario",
        "description": (
            "A hector-cosim scenario file (YAML): the world, the component instances, their "
            "connections and when the run stops. Generated by `hector schema` from the "
            "validator's own tables; `hector validate` checks more than a schema can (wiring, "
            "files, whole nanoseconds, ...; see orchestrator/scenario/schema.py)."
        ),
        **root,
        "$defs": definitions,
    }


def schema_text() -> str:
    """The schema as ``hector schema`` prints it: JSON, indent 2, a trailing newline."""
    return json.dumps(build_schema(), indent=2, ensure_ascii=False) + "\n"
