"""The component protocol: a static, FMU-style self-description plus an FMI co-simulation life cycle.

Every block of the co-simulation (dynamics, renderer, vision, walknet, an external FMU, a test
component) is one class that subclasses :class:`Component`. The class knows nothing about the
transport: the shared runner (:mod:`components.sdk.runner`) serves it on the bus, the orchestrator
drives it, and unit tests call it directly with numpy arrays.

Life cycle (FMI 2.0 co-simulation, simplified)::

    component = ComponentClass()                                   # instantiate
    initial_outputs = component.setup(parameters, seed, start_ns, world)
    outputs = component.step(t_ns, dt_ns, inputs)                  # repeated
    component.terminate()

Time is integer nanoseconds. ``step(t, dt, inputs)`` receives the input values at time ``t``.

* A component with ``feedthrough=False`` (the FMI ``doStep`` convention, e.g. dynamics) returns
  its outputs at the *end* of the step, time ``t + dt``.
* A component with ``feedthrough=True`` (an instantaneous map such as the renderer: the image at
  ``t`` is the view from the pose at ``t``) returns its outputs at time ``t``. The orchestrator
  then has to step the producer before its consumers within one tick, and a closed loop made only
  of such direct connections is an algebraic loop that needs an explicit delay.

Port kinds (``Variable.kind``):

* ``tensor``: an n-dimensional numeric array (``dtype``, ``shape``); a scalar has shape ``()``.
* ``image``: a 2-D array ``(height, width)`` of ``uint8``, ``uint16`` or ``float32``; on the bus
  it is a ``foxglove.RawImage`` so that a recording opens in Foxglove as a picture.
* ``pose``: float64 ``(7,)`` = position x, y, z [m] and unit quaternion qx, qy, qz, qw (scalar
  last) in the world frame; on the bus a ``foxglove.PoseInFrame``.

Parameters are plain JSON values (float, int, bool, str, or lists of them) given in the scenario.
The host resolves and checks them once (:func:`host_parameters`: defaults, types, NaN/inf, the
class's ``check_parameters``) before ``setup``, which receives only checked values; to set a
component up by hand, use :func:`set_up`. :mod:`components.sdk.check` checks a class against this
protocol (``hector check-component``).
"""

from __future__ import annotations

import abc
import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from components.sdk.problems import did_you_mean

#: dtypes a port may carry; parameters may additionally be ``str``.
PORT_DTYPES = (
    "float64",
    "float32",
    "int32",
    "uint8",
    "uint16",
    "uint32",
    "int64",
    "uint64",
    "bool",
)
PARAMETER_DTYPES = PORT_DTYPES + ("str",)
IMAGE_DTYPES = ("uint8", "uint16", "float32")
KINDS = ("tensor", "image", "pose")

NS_PER_S = 1_000_000_000


class Causality(enum.StrEnum):
    """FMI causality of a variable."""

    PARAMETER = "parameter"
    INPUT = "input"
    OUTPUT = "output"


@dataclass(frozen=True)
class Variable:
    """One variable of a component, as an FMI modelDescription ScalarVariable would describe it.

    ``shape`` is the numpy shape (``()`` for a scalar). ``start`` is the value an input takes when
    nothing is connected (and before its producer's first sample), the value an output has before
    the first step, or a parameter's default. ``unit`` is an SI-style unit string (``"m"``,
    ``"rad"``, ``"1"`` for dimensionless). A float parameter refuses NaN and infinite values
    unless ``nonfinite`` says it takes them (e.g. ``inf`` meaning "no limit").
    """

    name: str
    causality: Causality
    dtype: str = "float64"
    shape: tuple[int, ...] = ()
    unit: str = "1"
    start: Any = None
    description: str = ""
    kind: str = "tensor"
    nonfinite: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "causality", Causality(self.causality))
        object.__setattr__(self, "shape", tuple(int(s) for s in self.shape))
        allowed = PARAMETER_DTYPES if self.causality is Causality.PARAMETER else PORT_DTYPES
        if self.dtype not in allowed:
            raise ValueError(f"variable {self.name!r}: dtype {self.dtype!r} not one of {allowed}")
        if self.kind not in KINDS:
            raise ValueError(f"variable {self.name!r}: kind {self.kind!r} not one of {KINDS}")
        if self.kind == "image" and (len(self.shape) != 2 or self.dtype not in IMAGE_DTYPES):
            raise ValueError(f"image {self.name!r} must be 2-D of {IMAGE_DTYPES}")
        if self.kind == "pose" and (self.shape != (7,) or self.dtype != "float64"):
            raise ValueError(f"pose {self.name!r} must be float64 with shape (7,)")

    def start_array(self) -> np.ndarray | None:
        """The start value as an array of this variable's dtype and shape (None if unset)."""
        if self.start is None:
            return None
        return coerce(self.start, self.dtype, self.shape, self.name)

    def type_signature(self) -> str:
        """A short text such as ``float64[18]`` or ``image uint16[400x400]`` used in messages."""
        dims = "x".join(str(s) for s in self.shape)
        base = f"{self.dtype}[{dims}]" if self.shape else self.dtype
        return base if self.kind == "tensor" else f"{self.kind} {base}"

    def to_dict(self) -> dict[str, Any]:
        start = self.start
        if isinstance(start, np.ndarray):
            start = start.tolist()
        return {
            "name": self.name,
            "causality": self.causality.value,
            "dtype": self.dtype,
            "shape": list(self.shape),
            "unit": self.unit,
            "start": start,
            "description": self.description,
            "kind": self.kind,
            # only where set: the descriptions in recordings stay as they were without it
            **({"nonfinite": True} if self.nonfinite else {}),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Variable:
        return cls(
            name=data["name"],
            causality=Causality(data["causality"]),
            dtype=data.get("dtype", "float64"),
            shape=tuple(data.get("shape", ())),
            unit=data.get("unit", "1"),
            start=data.get("start"),
            description=data.get("description", ""),
            kind=data.get("kind", "tensor"),
            nonfinite=bool(data.get("nonfinite", False)),
        )


@dataclass(frozen=True)
class ComponentDescription:
    """The static description of a component (its modelDescription).

    ``period_ns`` is the component's default step period; a scenario may override it, and it must
    be an exact multiple of the scenario's base step.
    """

    name: str
    variables: tuple[Variable, ...]
    period_ns: int
    feedthrough: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "variables", tuple(self.variables))
        names = [v.name for v in self.variables]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"component {self.name!r}: duplicate variable names {duplicates}")
        if int(self.period_ns) <= 0:
            raise ValueError(f"component {self.name!r}: period_ns must be positive")

    def by_causality(self, causality: Causality) -> dict[str, Variable]:
        return {v.name: v for v in self.variables if v.causality is causality}

    @property
    def parameters(self) -> dict[str, Variable]:
        return self.by_causality(Causality.PARAMETER)

    @property
    def inputs(self) -> dict[str, Variable]:
        return self.by_causality(Causality.INPUT)

    @property
    def outputs(self) -> dict[str, Variable]:
        return self.by_causality(Causality.OUTPUT)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "period_ns": int(self.period_ns),
            "feedthrough": bool(self.feedthrough),
            "description": self.description,
            "variables": [v.to_dict() for v in self.variables],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ComponentDescription:
        return cls(
            name=data["name"],
            variables=tuple(Variable.from_dict(v) for v in data["variables"]),
            period_ns=int(data["period_ns"]),
            feedthrough=bool(data.get("feedthrough", False)),
            description=data.get("description", ""),
        )


def coerce(value: Any, dtype: str, shape: tuple[int, ...], name: str = "value") -> Any:
    """Convert ``value`` to ``dtype``/``shape``; raise ``ValueError`` with a clear message if not.

    Strings (dtype ``str``) are returned as ``str``; everything else as a numpy array (a 0-d array
    for a scalar).
    """
    if dtype == "str":
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected a string, got {value!r}")
        return value
    try:
        array = np.asarray(value)
    except Exception as error:  # ragged lists and the like
        raise ValueError(f"{name}: cannot be read as an array ({error})") from None
    if array.dtype.kind not in "biuf":
        raise ValueError(f"{name}: expected numbers, got {value!r}")
    if dtype == "bool" and array.dtype.kind != "b":
        if not np.all((array == 0) | (array == 1)):
            raise ValueError(f"{name}: expected booleans, got {value!r}")
    if np.dtype(dtype).kind in "iu" and array.dtype.kind == "f":
        if not np.all(np.isfinite(array)) or not np.all(array == np.round(array)):
            raise ValueError(f"{name}: expected integers, got {value!r}")
    if np.dtype(dtype).kind in "iu":
        info = np.iinfo(dtype)
        if array.size and (array.min() < info.min or array.max() > info.max):
            raise ValueError(f"{name}: values outside the range of {dtype}")
    if array.shape != tuple(shape):
        if array.ndim == 0 and len(shape) > 0:
            array = np.full(shape, array)
        else:
            raise ValueError(f"{name}: expected shape {tuple(shape)}, got {array.shape}")
    return np.array(array, dtype=dtype, order="C", copy=None)


class Component(abc.ABC):
    """Base class of every co-simulation component. No transport imports allowed here.

    Subclasses implement :meth:`describe` (static, may depend on parameter values, e.g. an image
    size) and :meth:`step`; :meth:`setup` and :meth:`terminate` are optional.
    ``PARAMETER_CHOICES`` names the string parameters that take one of a few values, and
    :meth:`check_parameters` what else setup would reject, so that ``hector validate`` (and the
    JSON Schema) catch it before anything starts.
    """

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        """Problems that :meth:`setup` would raise for these parameter values (defaults filled
        in, types coerced), found without setting anything up; one message per problem."""
        return [
            f"parameter {name!r} must be one of {', '.join(allowed)}, got {parameters[name]!r}"
            for name, allowed in cls.PARAMETER_CHOICES.items()
            if name in parameters and parameters[name] not in allowed
        ]

    @classmethod
    def checked_parameters(cls, parameters: Mapping[str, Any] | None) -> dict[str, Any]:
        """``parameters`` as :meth:`setup` receives them from every host
        (:func:`host_parameters`)."""
        return host_parameters(cls, parameters)[1]

    #: String parameters that take one of a few values: name -> the values. ``hector validate``
    #: checks them (``orchestrator.scenario.graph.check``) and the scenario schema lists them as
    #: an enum.
    PARAMETER_CHOICES: ClassVar[Mapping[str, tuple[str, ...]]] = {}

    @classmethod
    @abc.abstractmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        """Return the static description; ``parameters`` are the scenario's values (may be partial)."""

    def setup(
        self,
        parameters: Mapping[str, Any],
        seed: int,
        start_ns: int,
        world: Any = None,
    ) -> Mapping[str, Any] | None:
        """Initialise from parameter values, the run's seed, the start time and the scenario's
        :class:`components.world.World` (None if the scenario has none).

        ``parameters`` are checked values (:func:`host_parameters`): every declared parameter
        is present, of its declared type (a scalar as a Python number, an array as a numpy
        array), finite unless declared ``nonfinite``, and passed :meth:`check_parameters`.
        The host resolves them; a component does not resolve them again. To set a component up
        by hand (a test, a notebook), call :func:`set_up`.

        Returns the initial values of (some of) the outputs at ``start_ns``, or None to use the
        outputs' start values.
        """
        return None

    @abc.abstractmethod
    def step(self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]) -> Mapping[str, Any]:
        """Advance from ``t_ns`` by ``dt_ns`` using the inputs at ``t_ns``; return every output."""

    def step_async(
        self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]
    ) -> Callable[[], Mapping[str, Any]]:
        """:meth:`step` in two halves: start the step and return a function that finishes it
        and returns its outputs. A component whose step waits for work done elsewhere (the
        renderer: OpenGL draws on the driver's own threads) starts that work here and waits
        for it in the returned function, so that the caller can do other work in between (the
        in-process pipeline, :mod:`orchestrator.engine.in_process`). The caller makes no other call
        on this component until it has called the returned function, exactly once, on the same
        thread. The default does the whole step here."""
        outputs = self.step(t_ns, dt_ns, inputs)
        return lambda: outputs

    def terminate(self) -> None:
        """Release resources. Called once at the end of a run, also after an error."""


def resolve_parameters(
    description: ComponentDescription, given: Mapping[str, Any] | None
) -> dict[str, Any]:
    """Fill in defaults and coerce the scenario's parameter values to their declared types.

    Raises ``ValueError`` naming every unknown or ill-typed parameter at once; NaN and
    infinite float values count as ill-typed unless the parameter takes them
    (:attr:`Variable.nonfinite`).
    """
    given = dict(given or {})
    declared = description.parameters
    problems = [
        f"unknown parameter {name!r}" + did_you_mean(name, declared)
        for name in given
        if name not in declared
    ]
    values: dict[str, Any] = {}
    for name, variable in declared.items():
        raw = given.get(name, variable.start)
        if raw is None:
            if name in given:  # `--set vision.gain=` or `gain:` with nothing after it
                problems.append(f"parameter {name!r} is given no value")
            else:
                problems.append(f"parameter {name!r} has no default and must be set")
            continue
        try:
            value = coerce(raw, variable.dtype, variable.shape, f"parameter {name!r}")
        except ValueError as error:
            problems.append(str(error))
            continue
        if (
            isinstance(value, np.ndarray)
            and value.dtype.kind == "f"
            and not variable.nonfinite
            and not np.all(np.isfinite(value))
        ):
            problems.append(f"parameter {name!r} must be a finite number, got {raw!r}")
            continue
        if isinstance(value, np.ndarray) and value.ndim == 0:
            value = value.item()
        values[name] = value
    if problems:
        raise ValueError("; ".join(problems))
    return values


@dataclass(frozen=True)
class ParameterReport:
    """What :func:`parameter_report` found for one component: ``values`` as ``setup`` receives
    them (None where they do not resolve), the resolution's messages (``unresolved``, one per
    problem), the class's own check's (``rejected``) and the exception that check raised
    (``failure``: a user's class whose check itself fails)."""

    values: dict[str, Any] | None
    unresolved: tuple[str, ...] = ()
    rejected: list[str] = field(default_factory=list)
    failure: Exception | None = None


def parameter_report(
    component_class: type[Component],
    description: ComponentDescription,
    given: Mapping[str, Any] | None,
) -> ParameterReport:
    """The one resolution and check of a component's parameters: the scenario's values
    ``given`` for the class's ``description`` of them, with the defaults filled in, the types
    coerced and NaN/inf refused (:func:`resolve_parameters`), then checked by the class's
    :meth:`Component.check_parameters` (choices, ranges), which is not asked when they do not
    resolve. Every host sets a component up with it (:func:`host_parameters`), and ``hector
    validate`` reports it (:func:`orchestrator.scenario.graph.check`)."""
    try:
        values = resolve_parameters(description, given)
    except ValueError as error:
        return ParameterReport(None, tuple(str(error).split("; ")))
    try:
        rejected = component_class.check_parameters(values)
    except Exception as error:  # a user's class whose check itself fails
        return ParameterReport(values, failure=error)
    return ParameterReport(values, rejected=rejected)


def host_parameters(
    component_class: type[Component], given: Mapping[str, Any] | None
) -> tuple[ComponentDescription, dict[str, Any]]:
    """A component's parameters as its :meth:`setup` receives them, from every host (the bus
    runner and the in-process engine through :class:`components.sdk.runner.ComponentHost`, the
    replay, the free-running block, an exported FMU): the description for the scenario's
    values ``given``, and the values of :func:`parameter_report`.

    Raises one ``ValueError`` naming every problem: the resolution's messages as they are,
    the check's prefixed with the component's name (``"vision: gain must be ..."``); an
    exception of the check itself as it is.
    """
    given = dict(given or {})
    description = component_class.describe(given)
    report = parameter_report(component_class, description, given)
    if report.unresolved:
        raise ValueError("; ".join(report.unresolved))
    if report.failure is not None:
        raise report.failure
    if report.rejected:
        raise ValueError(f"{description.name}: " + "; ".join(report.rejected))
    return description, report.values


def set_up(
    component: Component,
    parameters: Mapping[str, Any] | None = None,
    seed: int = 0,
    start_ns: int = 0,
    world: Any = None,
) -> Mapping[str, Any] | None:
    """Set ``component`` up by hand as a host does: its parameters checked
    (:func:`host_parameters`), then ``component.setup(values, seed, start_ns, world)``;
    returns what that returns (its initial outputs, or None)."""
    _, values = host_parameters(type(component), parameters)
    return component.setup(values, seed, start_ns, world)


def seconds_to_ns(seconds: float) -> int:
    """Convert seconds to integer nanoseconds, rejecting values that are not whole nanoseconds."""
    ns = round(float(seconds) * NS_PER_S)
    if not math.isclose(ns / NS_PER_S, float(seconds), rel_tol=0, abs_tol=1e-12):
        raise ValueError(f"{seconds} s is not a whole number of nanoseconds")
    return int(ns)
