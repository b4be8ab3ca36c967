"""``hector check-component NAME``: :func:`components.sdk.check.check_component` from the command
line. ``NAME`` is a registered type (``vision``, an installed package's) or ``module:Class``;
``--set NAME=VALUE`` gives a parameter (the value read as YAML, as ``hector run --set`` does);
``--refuse NAME=VALUE`` a value the component must refuse before set-up. Bad input (no such
class, a ``--set`` that is not NAME=VALUE) is one line per problem (ProblemsError, exit 2); a
failed check is one line naming the problem (exit 1).

By default the steps get the inputs' start values (an all-zero image), three steps. With
``--scenario FILE --slot NAME`` they get what the slot ``NAME`` of that scenario receives
instead (:func:`slot_inputs`): the scenario runs in-process as it stands (its own block in
the slot) for ``--steps`` periods of the class (:data:`SCENARIO_STEPS` by default, 2 s at
20 Hz: enough for a history of frames), and the class is stepped at each ``k period`` on the
latest sample of each connected input's producer stamped at or before ``k period - delay``,
exactly the orchestrator's lookup; the inputs the slot has no connection to keep their start
values. The class gets the scenario's world and, where it is the slot's own class, the slot's
parameters under ``--set``. The report says how many steps on which inputs.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from components.sdk.check import STEPS, CheckFailed, CheckReport, check_component
from components.sdk.problems import Problem, ProblemsError
from components.sdk.protocol import Component
from components.sdk.runner import load_class
from orchestrator.scenario import registry

#: steps on a scenario's inputs by default: 2 s at 20 Hz, long enough for a history of frames
SCENARIO_STEPS = 40


def resolve_class(name: str) -> tuple[str, type[Component]]:
    """``(module:Class, the class)`` of a registered type or a ``module:Class``."""
    spec = registry.component_types().get(name, name)
    if ":" not in spec:
        raise ProblemsError(
            [
                Problem(
                    "component",
                    f"{name!r} is neither a registered type nor module:Class",
                    f"use one of {', '.join(registry.component_types())} or package.module:Class",
                )
            ]
        )
    try:
        return spec, load_class(spec)
    except (ImportError, AttributeError, TypeError, ValueError) as error:
        raise ProblemsError(
            [Problem("component", f"cannot load {spec}: {error}", registry.import_fix(spec, error))]
        ) from None


def _assignments(items: list[str], option: str) -> dict[str, Any]:
    values, problems = {}, []
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            problems.append(Problem(option, f"{item!r} is not NAME=VALUE", f"e.g. {option} gain=2"))
            continue
        try:
            values[key] = yaml.safe_load(text)
        except yaml.YAMLError:
            values[key] = text
    if problems:
        raise ProblemsError(problems)
    return values


@dataclass(frozen=True)
class SlotInputs:
    """What a slot of a scenario received: the input values of each step (by input name, at
    ``k period_ns``) and where each connected input came from (``image`` -> ``renderer.image``,
    with its delay)."""

    scenario: str
    slot: str
    period_ns: int
    steps: list[dict[str, np.ndarray]]
    sources: dict[str, str]
    world: Any

    def text(self) -> str:
        """``the inputs vision gets in 2 s of single_cylinder.yaml (image from renderer.image,
        ...)``: the report's ``on``."""
        seconds = len(self.steps) * self.period_ns / 1e9
        where = ", ".join(f"{name} from {source}" for name, source in self.sources.items())
        return (
            f"the inputs {self.slot} gets in {seconds:g} s of {Path(self.scenario).name} "
            f"({where or 'no connection: start values'})"
        )


def slot_inputs(
    scenario_file: str, slot: str, period_ns: int, steps: int, seed: int | None = None
) -> SlotInputs:
    """Run ``scenario_file`` in-process for ``steps`` periods ``period_ns`` [ns] and take the
    inputs its component ``slot`` receives (see the module docstring); :class:`ProblemsError`
    for a scenario or slot that does not work."""
    from components.sdk import wire
    from orchestrator.engine.history import History
    from orchestrator.recording.mcap_file import read_messages, topic
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    stop_s = steps * period_ns / 1e9
    scenario = load_scenario(scenario_file, [f"stop_time={stop_s!r}"], seed)
    if slot not in scenario.components:
        raise ProblemsError(
            [
                Problem(
                    "--slot",
                    f"no component {slot!r} in {scenario_file}",
                    f"use one of {', '.join(scenario.components)}",
                )
            ]
        )
    plan = check(scenario)
    connections = {c.target.variable: c for c in plan.inputs_by_consumer[slot]}
    producers = {
        name: plan.descriptions[c.source.component].outputs[c.source.variable]
        for name, c in connections.items()
    }
    with tempfile.TemporaryDirectory(prefix="hector_check_") as folder:
        run_scenario(plan, Path(folder), execution="in_process")
        topics = {
            name: topic(c.source.component, c.source.variable) for name, c in connections.items()
        }
        histories = {key: History(keep_ns=0) for key in topics.values()}
        for key, _, log_time, payload in read_messages(
            Path(folder) / "recording.mcap", sorted(histories)
        ):
            histories[key].add(log_time, payload)
    values = []
    for k in range(steps):
        at = {}
        for name, connection in connections.items():
            payload = histories[topics[name]].at(k * period_ns - connection.delay_ns)
            if payload is not None:  # before the producer's first sample: the start value
                at[name] = wire.decode(producers[name], payload)
        values.append(at)
    sources = {
        name: f"{c.source}" + (f" ({c.delay_ns / 1e9:g} s late)" if c.delay_ns else "")
        for name, c in connections.items()
    }
    world = scenario.world
    return SlotInputs(str(scenario_file), slot, int(period_ns), values, sources, world)


def _fits(spec: str, description, inputs: SlotInputs) -> None:
    """Every input the slot is connected to is an input of the class, of the same type."""
    received = inputs.steps[-1] if inputs.steps else {}
    for name, source in inputs.sources.items():
        variable = description.inputs.get(name)
        if variable is None:
            raise CheckFailed(
                f"inputs.{name}",
                f"the slot {inputs.slot} gets {name} from {source}, which {spec} has no input for",
            )
        if name in received:
            value = received[name]
            if value.dtype != np.dtype(variable.dtype) or value.shape != variable.shape:
                dims = "x".join(str(n) for n in value.shape)
                raise CheckFailed(
                    f"inputs.{name}",
                    f"the slot gets {value.dtype}[{dims}] from {source}, the class declares "
                    f"{variable.type_signature()}",
                )


def run_check(
    name: str,
    sets: list[str] | None = None,
    refuse: list[str] | None = None,
    seed: int = 0,
    steps: int | None = None,
    scenario: str | None = None,
    slot: str | None = None,
) -> tuple[str, CheckReport]:
    """Check ``name`` (see the module docstring); ``(module:Class, the report)``, or
    :class:`components.sdk.check.CheckFailed`."""
    if steps is not None and steps < 1:
        raise ProblemsError([Problem("--steps", f"must be >= 1, got {steps}", "e.g. --steps 3")])
    if (scenario is None) != (slot is None):
        raise ProblemsError(
            [
                Problem(
                    "--scenario" if scenario is None else "--slot",
                    "--scenario and --slot go together",
                    "e.g. --scenario scenarios/single_cylinder.yaml --slot vision",
                )
            ]
        )
    spec, component_class = resolve_class(name)
    parameters = _assignments(sets or [], "--set")
    refused = _assignments(refuse or [], "--refuse")
    if scenario is None:
        steps = STEPS if steps is None else steps
        report = check_component(
            component_class, parameters, seed=seed, steps=steps, refused=refused
        )
        return spec, report
    from orchestrator.scenario import load_scenario

    own = load_scenario(scenario).components.get(slot)
    if own is not None and own.class_spec == spec:  # the slot's own block: its parameters
        parameters = {**own.effective_parameters(), **parameters}
    try:
        description = component_class.describe(dict(parameters))
    except Exception as error:  # the check's first step names it
        raise CheckFailed("describe", f"raised {type(error).__name__}: {error}") from None
    period = (own.period_ns if own is not None else None) or description.period_ns
    received = slot_inputs(scenario, slot, period, SCENARIO_STEPS if steps is None else steps)
    _fits(spec, description, received)
    report = check_component(
        component_class,
        parameters,
        world=received.world,
        seed=seed,
        refused=refused,
        inputs=received.steps,
        on=received.text(),
        period_ns=period,
    )
    return spec, report
