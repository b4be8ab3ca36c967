"""How the variables of an FMU's ``modelDescription.xml`` become the ports of the FMU slot
(:class:`components.fmu.component.FmuComponent`), and the checks on the values that cross.

Types (:data:`FMI2_TYPES`, :data:`FMI3_TYPES`): Float64 / Real -> float64, Float32 ->
float32, Int8 / Int16 / Int32 / Integer -> int32 (lossless), UInt8 -> uint8, UInt16 -> uint16,
UInt32 -> uint32, Int64 -> int64, UInt64 -> uint64, Enumeration -> int64 (FMI 3.0, read and
written with the Int64 accessors) / int32 (FMI 2.0, the Integer accessors), Boolean -> bool;
String is a parameter only. A variable of any other type (Binary, Clock, a String input or
output) cannot be a port: :func:`unsupported` names it, and the slot's description refuses the
FMU with it (``hector validate``).

Kinds: an FMI 3.0 variable whose ``declaredType`` is one of this project's export's
(``hector.<kind>.<dtype>``, :func:`components.sdk.fmi.block.declared_type`) is read back as that
kind and dtype (``hector.pose.float64`` is a pose, ``hector.image.uint16`` an image, an Int32
holding uint16 counts); else a 2-D UInt8 / UInt16 array is an image, and so is a 2-D integer
array declared within 0..255 or 0..65535 (an older export); every other variable is a tensor.

Ranges: a value set into the FMU must fit its FMI type (300 is no Int8) and lie within the
variable's declared ``min`` / ``max`` (its own, else its declared type's);
:func:`range_problem` says why not in one line naming the variable and the value.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from components.sdk.fmi.block import read_declared_type
from components.sdk.protocol import KINDS

#: FMI 2.0 type -> port dtype (Integer parameters are int64, ports int32)
FMI2_TYPES = {
    "Real": "float64",
    "Integer": "int32",
    "Enumeration": "int32",
    "Boolean": "bool",
    "String": "str",
}
#: FMI 3.0 type -> port dtype; the narrow signed integers travel as int32 (lossless)
FMI3_TYPES = {
    "Float64": "float64",
    "Float32": "float32",
    "Int8": "int32",
    "Int16": "int32",
    "Int32": "int32",
    "UInt8": "uint8",
    "UInt16": "uint16",
    "UInt32": "uint32",
    "Int64": "int64",
    "UInt64": "uint64",
    "Enumeration": "int64",
    "Boolean": "bool",
    "String": "str",
}
#: FMI 2.0 accessor name part of each type
ACCESSORS2 = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
#: the range of each FMI integer type (inclusive)
INTEGER_RANGES = {
    "Int8": (-(2**7), 2**7 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "Integer": (-(2**31), 2**31 - 1),
    "UInt8": (0, 2**8 - 1),
    "UInt16": (0, 2**16 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}
#: dtypes that only parameters may have (components.sdk.protocol.PARAMETER_DTYPES)
PARAMETER_ONLY = ("str",)
#: FMI types the slot maps onto the ports' dtypes (every other is named, not mapped)
MAPPED = set(FMI2_TYPES) | set(FMI3_TYPES)


@dataclass(frozen=True)
class Port:
    """How one mapped variable is read and written: FMI type, value reference, the port's
    dtype, shape and kind, and its declared range (None where it declares none)."""

    name: str
    fmi_type: str
    reference: int
    dtype: str
    shape: tuple[int, ...]
    causality: str
    kind: str = "tensor"
    low: float | None = None
    high: float | None = None

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1

    def accessor(self, fmi3: bool) -> str:
        """The fmpy accessor's type part: ``Float64``, ``Int64`` (an FMI 3.0 Enumeration),
        ``Integer`` (an FMI 2.0 Enumeration)."""
        if fmi3:
            return "Int64" if self.fmi_type == "Enumeration" else self.fmi_type
        return ACCESSORS2[self.fmi_type]


def _bound(variable, name: str) -> float | None:
    """The variable's declared ``min`` or ``max``, else its declared type's (None if neither)."""
    text = getattr(variable, name, None)
    if text is None and variable.declaredType is not None:
        text = getattr(variable.declaredType, name, None)
    try:
        return None if text is None else float(text)
    except (TypeError, ValueError):
        return None


def unsupported(model) -> list[str]:
    """The parameters, inputs and outputs of ``model`` that cannot be ports, each as
    ``'name' (Binary input)``."""
    fmi3 = model.fmiVersion.startswith("3")
    types = FMI3_TYPES if fmi3 else FMI2_TYPES
    found = []
    for v in model.modelVariables:
        if v.causality not in ("parameter", "input", "output"):
            continue
        dtype = types.get(v.type)
        if dtype is None or (v.causality != "parameter" and dtype in PARAMETER_ONLY):
            found.append(f"{v.name!r} ({v.type} {v.causality})")
    return found


def ports(model) -> list[tuple[Any, Port]]:
    """The mapped variables of ``model``: (fmpy's variable, how to access it)."""
    fmi3 = model.fmiVersion.startswith("3")
    types = FMI3_TYPES if fmi3 else FMI2_TYPES
    found = []
    for v in model.modelVariables:
        if v.causality not in ("parameter", "input", "output") or v.type not in types:
            continue
        dtype = types[v.type]
        if v.causality == "parameter" and dtype == "int32" and not fmi3:
            dtype = "int64"
        if v.causality != "parameter" and dtype in PARAMETER_ONLY:
            continue
        shape = tuple(int(s) for s in (v.shape or ())) if fmi3 else ()
        kind = "tensor"
        if v.causality != "parameter":
            dtype, kind = _kind(v, dtype, shape)
        low, high = _bound(v, "min"), _bound(v, "max")
        found.append(
            (
                v,
                Port(
                    v.name,
                    v.type,
                    int(v.valueReference),
                    dtype,
                    shape,
                    v.causality,
                    kind,
                    low,
                    high,
                ),
            )
        )
    return found


def _kind(variable, dtype: str, shape: tuple[int, ...]) -> tuple[str, str]:
    """(dtype, kind) of an input or output (the module docstring's rules)."""
    declared = read_declared_type(getattr(variable.declaredType, "name", None))
    if declared is not None and declared[0] in KINDS:
        kind, exported = declared
        if _carries(dtype, exported):
            return exported, kind
    if len(shape) == 2 and dtype == "int32":
        dtype = _image_dtype(variable) or dtype
    if len(shape) == 2 and dtype in ("uint8", "uint16"):
        return dtype, "image"
    return dtype, "tensor"


def _carries(fmi_dtype: str, dtype: str) -> bool:
    """Whether a variable of ``fmi_dtype`` holds every value of ``dtype`` exactly (how an
    export widens: float32 in Float64, uint8 / uint16 in Int32)."""
    if fmi_dtype == dtype:
        return True
    return (fmi_dtype, dtype) in {
        ("float64", "float32"),
        ("int32", "uint8"),
        ("int32", "uint16"),
        ("int64", "uint32"),
    }


def _image_dtype(variable) -> str | None:
    """uint8 / uint16 for a 2-D integer array whose declared range is 0..255 / 0..65535, else
    None."""
    low, high = _bound(variable, "min"), _bound(variable, "max")
    if low is None or high is None or low < 0:
        return None
    return "uint8" if high <= 255 else "uint16" if high <= 65535 else None


def range_problem(port: Port, value: Any, what: str) -> str | None:
    """Why ``value`` cannot be set into ``port`` (outside its FMI integer type, or its
    declared min / max), one line naming ``what`` (``input 'u'``) and the value; None if it
    can."""
    array = np.asarray(value)
    if array.dtype.kind not in "iuf" or array.size == 0:
        return None
    limits = INTEGER_RANGES.get(port.fmi_type)
    if limits is not None:
        low, high = limits
        outside = (array < low) | (array > high)
        if outside.any():
            bad = array[outside].reshape(-1)[0].item()
            return f"{what} = {bad} is outside {port.fmi_type} ({low}..{high})"
    if port.low is not None and (array < port.low).any():
        bad = array[array < port.low].reshape(-1)[0].item()
        return f"{what} = {bad} is below its declared min {port.low:g}"
    if port.high is not None and (array > port.high).any():
        bad = array[array > port.high].reshape(-1)[0].item()
        return f"{what} = {bad} is above its declared max {port.high:g}"
    return None
