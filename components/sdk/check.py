"""A conformance check of a component class against the protocol, in the spirit of
Gymnasium's ``check_env``: run it before a block is used in a scenario
(``hector check-component package.module:Class``; from Python :func:`check_component`).

What is checked, in order (the first violation ends the check, named in one line):

1. ``describe`` returns a :class:`ComponentDescription`, leaves the parameters it is given
   alone and gives the same description each time (it is pure);
2. every variable has a unit; every start value reads as its variable's dtype and shape;
   every output has a start value unless ``setup`` returns it (a parameter without one must be
   set, an input without one must be connected: the steps here give it zeros);
3. the defaults pass the class's own ``check_parameters``; every ``PARAMETER_CHOICES`` entry
   names a string parameter whose default is one of its choices, and a value not among them is
   refused before ``setup``; each of the ``refused`` values the caller names is refused too;
4. ``setup`` (given the host's checked values, :func:`components.sdk.protocol.host_parameters`)
   returns declared outputs only, each of its exact dtype and shape;
5. each ``step`` returns every output and nothing else, each of its exact dtype and shape
   (a numpy array of the declared dtype and shape, or for a scalar a numpy scalar of the
   declared dtype or a Python float / int / bool of the same kind), leaves its input arrays
   alone and does not write into the arrays it returned before;
6. a second instance set up with the same seed and stepped on the same inputs gives the same
   outputs, bit for bit (NaN equal to NaN).

The inputs of the steps are the inputs' start values (fresh writable copies each step), at
times ``start_ns + k period`` with ``dt`` = the description's period; or, where the caller
gives ``inputs`` (one mapping per step, e.g. what a slot of a scenario received in a short run:
:mod:`orchestrator.check_component`), fresh copies of those, an input missing from them at its
start value. The report says which (``on``) and gives the wall time of set-up and of each step
(``time.perf_counter``), for information only.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from components.sdk.protocol import (
    Component,
    ComponentDescription,
    Variable,
    coerce,
    host_parameters,
)

#: steps per instance: enough for filters and delays to show a seed's effect, few for speed
STEPS = 3
#: what the steps are given by default
START_VALUES = "the inputs' start values"
#: a value no string parameter takes, for the choices check
NOT_A_CHOICE = "__not_one_of_the_choices__"


class CheckFailed(ValueError):
    """A component broke the protocol; ``str()`` is one line naming the problem."""

    def __init__(self, check: str, message: str):
        self.check = check
        self.message = message
        super().__init__(f"{check}: {message}")


@dataclass(frozen=True)
class CheckReport:
    """The outcome of a passed check. Times are wall seconds (``time.perf_counter``)."""

    name: str
    outputs: int
    steps: int
    setup_s: float
    first_step_s: float
    mean_step_s: float  # over the steps after the first
    on: str = START_VALUES  # what the steps were given

    def line(self) -> str:
        return (
            f"{self.name}: ok ({self.outputs} outputs, {self.steps} steps x 2 instances on "
            f"{self.on}; set-up "
            f"{self.setup_s * 1e3:.1f} ms, first step {self.first_step_s * 1e3:.2f} ms, then "
            f"{self.mean_step_s * 1e3:.2f} ms per step)"
        )


def _text(description: ComponentDescription) -> str:
    """A description as comparable text (NaN start values compare equal as text)."""
    return json.dumps(description.to_dict(), sort_keys=True, default=str)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    a, b = np.asarray(a), np.asarray(b)
    return (
        a.dtype == b.dtype
        and a.shape == b.shape
        and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
    )


def _exact(value: Any, variable: Variable) -> str | None:
    """Why ``value`` is not exactly of ``variable``'s dtype and shape (None if it is)."""
    declared = variable.type_signature()
    if isinstance(value, np.ndarray):
        if value.dtype == variable.dtype and value.shape == variable.shape:
            return None
        dims = "x".join(str(s) for s in value.shape)
        return f"is {value.dtype}[{dims}], declared {declared}"
    if variable.shape:
        return f"is {type(value).__name__}, declared {declared} (return a numpy array)"
    if isinstance(value, np.generic):
        if value.dtype == variable.dtype:
            return None
        return f"is {value.dtype}, declared {declared}"
    kind = np.dtype(variable.dtype).kind
    python = {"b": bool, "i": int, "u": int, "f": float}.get(kind)
    if python is not None and type(value) is python:  # bool is not an int here
        return None
    return f"is {type(value).__name__}, declared {declared}"


def _copy(values: Mapping[str, Any]) -> dict[str, Any]:
    return {name: np.array(value, copy=True) for name, value in values.items()}


def _input_values(
    description: ComponentDescription, given: Mapping[str, Any] | None = None
) -> dict[str, np.ndarray]:
    """Each input's value in ``given``, else its start value (zeros where it has none), as a
    fresh writable array."""
    values = {}
    for name, variable in description.inputs.items():
        start = None if given is None else given.get(name)
        if start is None:
            start = variable.start_array()
        if start is None:
            start = np.zeros(variable.shape, dtype=variable.dtype)
        values[name] = np.array(start, copy=True)
    return values


def check_component(
    component_class: type[Component],
    parameters: Mapping[str, Any] | None = None,
    world: Any = None,
    seed: int = 0,
    steps: int = STEPS,
    refused: Mapping[str, Any] | None = None,
    start_ns: int = 0,
    inputs: Sequence[Mapping[str, Any]] | None = None,
    on: str = START_VALUES,
    period_ns: int | None = None,
) -> CheckReport:
    """Check ``component_class`` against the protocol (the module docstring lists the checks)
    with the scenario-style ``parameters`` and ``world``; raise :class:`CheckFailed` at the
    first problem. ``refused`` maps parameter names to values that must be refused before
    set-up (out of range, say). ``inputs``: the input values of each step (then as many steps
    as there are), described by ``on`` in the report; ``period_ns``: the steps' period (default:
    the description's)."""
    if not (isinstance(component_class, type) and issubclass(component_class, Component)):
        raise CheckFailed("class", f"{component_class!r} is not a Component subclass")
    given = dict(parameters or {})
    description = _check_describe(component_class, given)
    _check_variables(description)
    _check_parameters(component_class, description, given, dict(refused or {}))
    try:
        description, values = host_parameters(component_class, given)
    except ValueError as error:
        raise CheckFailed("parameters", f"the parameters given are refused: {error}") from None
    period = int(period_ns or description.period_ns)
    count = len(inputs) if inputs is not None else max(1, int(steps))
    times = [int(start_ns) + k * period for k in range(count)]
    given = list(inputs) if inputs is not None else [None] * count
    runs, timing = [], None
    for _ in range(2):  # two instances, the same seed
        outputs, seconds = _run(
            component_class, description, values, seed, world, times, start_ns, given, period
        )
        runs.append(outputs)
        timing = timing or seconds
    for k, (first, second) in enumerate(zip(runs[0], runs[1], strict=True)):
        for name in description.outputs:
            if name in first and not _same(first[name], second[name]):
                when = "setup" if k == 0 else f"step {k} (t = {times[k - 1] / 1e9:g} s)"
                raise CheckFailed(
                    f"outputs.{name}",
                    f"not reproducible: two instances set up with seed {seed} differ at {when} "
                    "(draw random numbers only from the seed setup gets)",
                )
    setup_s, step_s = timing
    later = step_s[1:] or step_s
    return CheckReport(
        name=description.name,
        outputs=len(description.outputs),
        steps=len(times),
        setup_s=setup_s,
        first_step_s=step_s[0],
        mean_step_s=float(np.mean(later)),
        on=on,
    )


def _check_describe(
    component_class: type[Component], given: dict[str, Any]
) -> ComponentDescription:
    kept = copy.deepcopy(given)
    try:
        first = component_class.describe(given)
    except Exception as error:
        raise CheckFailed("describe", f"raised {type(error).__name__}: {error}") from None
    if not isinstance(first, ComponentDescription):
        raise CheckFailed(
            "describe", f"returned {type(first).__name__}, not a ComponentDescription"
        )
    if not all(_same(given.get(k), kept.get(k)) for k in set(given) | set(kept)):
        raise CheckFailed("describe", "changed the parameters it was given (copy them instead)")
    second = component_class.describe(dict(given))
    if _text(first) != _text(second):
        raise CheckFailed("describe", "gave two different descriptions for the same parameters")
    return first


def _check_variables(description: ComponentDescription) -> None:
    for variable in description.variables:
        where = f"{variable.causality.value}s.{variable.name}"
        if not isinstance(variable.unit, str) or not variable.unit.strip():
            raise CheckFailed(where, 'has no unit (use "1" for a dimensionless value)')
        if variable.start is None:  # a parameter that must be set, an input that must be
            continue  # connected (stepped here on zeros); an output: checked at set-up
        try:
            coerce(variable.start, variable.dtype, variable.shape, "start")
        except ValueError as error:
            raise CheckFailed(
                where, f"start value does not read as {variable.type_signature()}: {error}"
            ) from None


def _check_parameters(
    component_class: type[Component],
    description: ComponentDescription,
    given: dict[str, Any],
    refused: dict[str, Any],
) -> None:
    declared = description.parameters
    try:
        _, values = host_parameters(component_class, given)
    except ValueError as error:
        raise CheckFailed("parameters", f"the defaults are refused: {error}") from None
    problems = component_class.check_parameters(values)
    if not isinstance(problems, list) or not all(isinstance(p, str) for p in problems):
        raise CheckFailed("check_parameters", "must return a list of messages (str)")
    for name, choices in component_class.PARAMETER_CHOICES.items():
        variable = declared.get(name)
        if variable is None or variable.dtype != "str":
            raise CheckFailed(f"PARAMETER_CHOICES.{name}", "names no string parameter")
        if variable.start is not None and variable.start not in choices:
            raise CheckFailed(
                f"parameters.{name}", f"default {variable.start!r} is not one of {list(choices)}"
            )
        refused.setdefault(name, NOT_A_CHOICE)
    for name, value in refused.items():
        if name not in declared:
            raise CheckFailed(f"parameters.{name}", "is not a parameter of the component")
        try:
            host_parameters(component_class, {**given, name: value})
        except ValueError as error:
            if name not in str(error):
                raise CheckFailed(
                    f"parameters.{name}", f"{value!r} is refused without naming it: {error}"
                ) from None
            continue
        raise CheckFailed(
            f"parameters.{name}",
            f"{value!r} is not refused before setup (report it from check_parameters)",
        )


def _run(
    component_class: type[Component],
    description: ComponentDescription,
    values: dict[str, Any],
    seed: int,
    world: Any,
    times: list[int],
    start_ns: int,
    given: list[Mapping[str, Any] | None],
    period: int,
) -> tuple[list[dict[str, Any]], tuple[float, list[float]]]:
    """One instance set up and stepped at ``times`` (on ``given``, one per step, at
    ``period``): [set-up outputs, each step's outputs] (copies) and the wall times (set-up,
    [each step])."""
    outputs = description.outputs
    component = component_class()
    kept_values = copy.deepcopy(values)
    started = time.perf_counter()
    try:
        initial = component.setup(values, int(seed), int(start_ns), world)
    except Exception as error:
        raise CheckFailed("setup", f"raised {type(error).__name__}: {error}") from None
    setup_s = time.perf_counter() - started
    initial = dict(initial or {})
    for name in initial:
        if name not in outputs:
            raise CheckFailed("setup", f"returned {name!r}, which is not a declared output")
    for name, variable in outputs.items():
        if name in initial:
            why = _exact(initial[name], variable)
            if why is not None:
                raise CheckFailed(f"outputs.{name}", f"set-up value {why}")
        elif variable.start is None:
            raise CheckFailed(f"outputs.{name}", "has no start value and setup does not return it")
    if not all(_same(values.get(k), kept_values.get(k)) for k in kept_values):
        raise CheckFailed("setup", "changed the parameter values it was given")
    record = [_copy({k: v for k, v in initial.items() if not isinstance(v, str)})]
    step_s: list[float] = []
    previous: dict[str, Any] = {}
    previous_copy: dict[str, Any] = {}
    try:
        for k, t in enumerate(times):
            inputs = _input_values(description, given[k])
            kept_inputs = _copy(inputs)
            started = time.perf_counter()
            try:
                result = component.step(t, period, inputs)
            except Exception as error:
                raise CheckFailed(
                    "step",
                    f"step {k + 1} (t = {t / 1e9:g} s) raised {type(error).__name__}: {error}",
                ) from None
            step_s.append(time.perf_counter() - started)
            if not isinstance(result, Mapping):
                raise CheckFailed("step", f"returned {type(result).__name__}, not a mapping")
            extra = sorted(set(result) - set(outputs))
            if extra:
                raise CheckFailed("step", f"returned undeclared outputs {extra}")
            missing = [name for name in outputs if name not in result]
            if missing:
                raise CheckFailed("step", f"did not return outputs {missing}")
            for name, variable in outputs.items():
                why = _exact(result[name], variable)
                if why is not None:
                    raise CheckFailed(f"outputs.{name}", why)
            for name, value in inputs.items():
                if not _same(value, kept_inputs[name]):
                    raise CheckFailed(f"inputs.{name}", "was changed by step (copy it first)")
            for name, value in previous.items():
                if not _same(value, previous_copy[name]):
                    raise CheckFailed(
                        f"outputs.{name}",
                        "an array returned by one step was changed by the next (return a new "
                        "array or a copy each step)",
                    )
            previous = {n: v for n, v in result.items() if isinstance(v, np.ndarray)}
            previous_copy = _copy(previous)
            record.append(_copy(result))
    finally:
        component.terminate()
    return record, (setup_s, step_s)
