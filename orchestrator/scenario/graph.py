"""Wiring checks and the lockstep schedule.

Stepping semantics (see also ``components.sdk.protocol``):

* Time is integer nanoseconds from 0. A component with period P steps at every multiple of P
  below the stop time: ``step(t, P, inputs at t)``.
* A signal's value at time tau is its latest sample stamped <= tau (zero-order hold); before the
  first sample it is the value from ``setup`` or else the start value.
* A connection with ``delay`` d gives the consumer at t the producer's value at t - d.
* Samples of a component without feedthrough are stamped t + P (available to everyone at later
  ticks); samples of a feedthrough component are stamped t. A connection from a feedthrough
  output with no delay is *direct*: within one tick its producer must step before its consumer.
* Within a tick the due components are grouped into waves by the direct connections; every
  component of a wave steps in parallel (Jacobi) on the values of t. A cycle of direct
  connections is an algebraic loop and is rejected with its path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import reduce

from components.sdk.problems import INT64_MAX, Problem, ProblemsError, did_you_mean, one_line
from components.sdk.protocol import ComponentDescription, Variable, parameter_report
from components.sdk.runner import load_class
from orchestrator.scenario.model import Connection, Scenario
from orchestrator.scenario.registry import import_fix


@dataclass(frozen=True)
class Plan:
    """A checked scenario: descriptions, resolved parameters, periods and the wave order."""

    scenario: Scenario
    descriptions: dict[str, ComponentDescription]
    parameters: dict[str, dict]
    periods_ns: dict[str, int]
    inputs_by_consumer: dict[str, tuple[Connection, ...]]
    direct_predecessors: dict[str, frozenset[str]]

    def due(self, t_ns: int) -> list[str]:
        return [name for name, period in self.periods_ns.items() if t_ns % period == 0]

    def waves(self, due: list[str]) -> list[list[str]]:
        """Group the due components into waves that respect direct connections."""
        remaining = list(due)
        due_set = set(due)
        waves: list[list[str]] = []
        done: set[str] = set()
        while remaining:
            wave = [c for c in remaining if not (self.direct_predecessors[c] & due_set) - done]
            if not wave:  # cannot happen after check(): loops are rejected
                raise RuntimeError(f"algebraic loop among {remaining}")
            waves.append(wave)
            done.update(wave)
            remaining = [c for c in remaining if c not in done]
        return waves

    @property
    def tick_ns(self) -> int:
        return reduce(math.gcd, self.periods_ns.values())

    def variable(self, component: str, name: str) -> Variable:
        return {v.name: v for v in self.descriptions[component].variables}[name]


#: how a check reports a problem: (field, message, fix)
Report = Callable[[str, str, str], None]


def check(scenario: Scenario) -> Plan:
    """Check the wiring against the components' descriptions; raise ProblemsError with all
    problems at once."""
    problems: list[Problem] = []

    def report(field: str, message: str, fix: str = "") -> None:
        problems.append(Problem(field, message, fix, scenario.file))

    descriptions, parameters, periods = _check_components(scenario, report)
    inputs_by_consumer, driven = _check_connections(scenario, descriptions, report)
    _check_unconnected(descriptions, driven, report)
    _check_references(scenario, descriptions, report)
    direct = _check_loops(scenario, descriptions, inputs_by_consumer, report)
    if problems:
        raise ProblemsError(problems)
    return Plan(
        scenario,
        descriptions,
        parameters,
        periods,
        {k: tuple(v) for k, v in inputs_by_consumer.items()},
        {k: frozenset(v) for k, v in direct.items()},
    )


def _check_components(
    scenario: Scenario, report: Report
) -> tuple[dict[str, ComponentDescription], dict[str, dict], dict[str, int]]:
    """Each component's description, parameters (:func:`parameter_report`, as every host
    resolves them) and period; its class is loaded once."""
    descriptions: dict[str, ComponentDescription] = {}
    parameters: dict[str, dict] = {}
    periods: dict[str, int] = {}
    for name, spec in scenario.components.items():
        where = f"components.{name}"
        try:
            component_class = load_class(spec.class_spec)
            description = component_class.describe(spec.effective_parameters())
        except ModuleNotFoundError as error:
            report(where, f"cannot import the component ({error})", import_fix(spec.class_spec))
            continue
        except Exception as error:  # a user class or a model file may raise anything
            report(
                where, f"cannot describe the component: {one_line(error)}", "check its parameters"
            )
            continue
        descriptions[name] = description
        values = _check_parameters(component_class, description, spec, where, report)
        if values is not None:
            parameters[name] = values
        period = _check_period(scenario, name, spec.period_ns or description.period_ns, report)
        if period is not None:
            periods[name] = period
    return descriptions, parameters, periods


def _check_parameters(
    component_class, description: ComponentDescription, spec, where: str, report: Report
) -> dict | None:
    """The parameters' problems, what the component's setup would reject among them too
    (checked here, before anything starts); the values, None where they do not resolve."""
    found = parameter_report(component_class, description, spec.effective_parameters())
    for message in found.unresolved:
        report(f"{where}.parameters", message, describe_hint(spec))
    rejected = found.rejected
    if found.failure is not None:
        rejected = [f"check_parameters failed: {one_line(found.failure)}"]
    for message in rejected:
        report(f"{where}.parameters", message, describe_hint(spec))
    return found.values


def describe_hint(spec) -> str:
    """Where a component's parameters are listed: ``hector describe`` of its registered type,
    its ``module:Class`` or its FMU file (:mod:`orchestrator.cli.describe`)."""
    return f"its parameters, units and ranges: hector describe {spec.target}"


def _check_period(scenario: Scenario, name: str, period, report: Report) -> int | None:
    """A component's period [ns] (the scenario's, else its own), None if it cannot be one."""
    where = f"components.{name}"
    if isinstance(period, bool) or not isinstance(period, int) or not 0 < period <= INT64_MAX:
        report(
            f"{where}.period",
            f"the component's period {period!r} ns is not a positive int64 of nanoseconds",
            "give it a period: in seconds",
        )
        return None
    if scenario.stop_time_ns > INT64_MAX - period:
        report(
            "stop_time",
            f"stop_time + the period of {name} ({period / 1e9:g} s) overflows int64 "
            "nanoseconds (the last step's outputs are stamped after stop_time)",
            "use a smaller stop_time",
        )
        return None
    if scenario.base_step_ns and period % scenario.base_step_ns:
        report(
            f"{where}.period",
            f"period {period / 1e9:g} s is not a multiple of base_step {scenario.base_step_ns / 1e9:g} s",
            "make every period an exact multiple of base_step",
        )
    return period


def _check_connections(
    scenario: Scenario, descriptions: dict[str, ComponentDescription], report: Report
) -> tuple[dict[str, list[Connection]], dict[tuple[str, str], int]]:
    """The connections of each consumer, and which connection drives each input
    (component, input) -> index."""
    inputs_by_consumer: dict[str, list[Connection]] = {name: [] for name in scenario.components}
    seen_targets: dict[tuple[str, str], int] = {}
    for i, connection in enumerate(scenario.connections):
        where = f"connections[{i}]"
        source, target = connection.source, connection.target
        if source.component not in descriptions or target.component not in descriptions:
            continue
        outputs = descriptions[source.component].outputs
        inputs = descriptions[target.component].inputs
        ok = True
        if source.variable not in outputs:
            report(
                f"{where}.from",
                f"{source.component} has no output {source.variable!r}"
                + did_you_mean(source.variable, outputs),
                f"outputs: {', '.join(outputs) or '(none)'}",
            )
            ok = False
        if target.variable not in inputs:
            report(
                f"{where}.to",
                f"{target.component} has no input {target.variable!r}"
                + did_you_mean(target.variable, inputs),
                f"inputs: {', '.join(inputs) or '(none)'}",
            )
            ok = False
        if not ok:
            continue
        out_var, in_var = outputs[source.variable], inputs[target.variable]
        if (out_var.kind, out_var.dtype, out_var.shape) != (
            in_var.kind,
            in_var.dtype,
            in_var.shape,
        ):
            report(
                where,
                f"type mismatch: {source} is {out_var.type_signature()} but {target} is {in_var.type_signature()}",
                "connect signals of the same kind, dtype and shape",
            )
            continue
        if connection.delay_ns % scenario.base_step_ns:
            report(
                f"{where}.delay", "delay is not a multiple of base_step", "round it to base_step"
            )
        key = (target.component, target.variable)
        if key in seen_targets:
            report(
                f"{where}.to",
                f"{target} is already driven by connections[{seen_targets[key]}]",
                "an input takes one connection",
            )
            continue
        seen_targets[key] = i
        inputs_by_consumer[target.component].append(connection)
    return inputs_by_consumer, seen_targets


def _check_unconnected(
    descriptions: dict[str, ComponentDescription],
    driven: dict[tuple[str, str], int],
    report: Report,
) -> None:
    for name, description in descriptions.items():
        for input_name, variable in description.inputs.items():
            if (name, input_name) not in driven and variable.start is None:
                report(
                    f"components.{name}",
                    f"input {input_name!r} is not connected and has no start value",
                    f"connect it: - {{from: <component>.<output>, to: {name}.{input_name}}}",
                )


def _check_references(
    scenario: Scenario, descriptions: dict[str, ComponentDescription], report: Report
) -> None:
    """The outputs that ``robot``, ``stop_when`` and ``record`` name exist (poses are poses)."""
    for ref_field, ref in (
        (
            ("robot.body_pose", scenario.robot.body_pose),
            ("robot.camera_pose", scenario.robot.camera_pose),
            ("robot.contact", scenario.robot.contact),
            ("robot.overlap", scenario.robot.overlap),
        )
        + tuple((f"stop_when[{i}].signal", s.signal) for i, s in enumerate(scenario.stop_when))
        + tuple((f"record.exclude[{i}]", ref) for i, ref in enumerate(scenario.record.exclude))
        + tuple((f"record.every.{ref}", ref) for ref in scenario.record.every)
    ):
        if ref is None or ref.component not in descriptions:
            continue
        outputs = descriptions[ref.component].outputs
        if ref.variable not in outputs:
            report(
                ref_field,
                f"{ref.component} has no output {ref.variable!r}"
                + did_you_mean(ref.variable, outputs),
                f"outputs: {', '.join(outputs)}",
            )
        elif ref_field.endswith("pose") and outputs[ref.variable].kind != "pose":
            report(ref_field, f"{ref} is not a pose", "name a pose output")


def _check_loops(
    scenario: Scenario,
    descriptions: dict[str, ComponentDescription],
    inputs_by_consumer: dict[str, list[Connection]],
    report: Report,
) -> dict[str, set[str]]:
    """The direct predecessors of each component; a cycle of them is an algebraic loop."""
    direct: dict[str, set[str]] = {name: set() for name in scenario.components}
    direct_edges: dict[tuple[str, str], Connection] = {}
    for consumer, connections in inputs_by_consumer.items():
        for connection in connections:
            producer = connection.source.component
            if connection.delay_ns == 0 and descriptions[producer].feedthrough:
                direct[consumer].add(producer)
                direct_edges[(producer, consumer)] = connection
    loop = find_cycle(direct)
    if loop:
        path = " -> ".join(
            f"{direct_edges[(a, b)].source} -> {direct_edges[(a, b)].target}"
            for a, b in zip(loop, loop[1:], strict=False)
        )
        report(
            "connections",
            f"algebraic loop: {path}",
            "add a delay (e.g. one period of the producer) to one connection of the loop",
        )
    return direct


def find_cycle(predecessors: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the graph given as node -> predecessors, as [a, b, ..., a] in flow order."""
    successors: dict[str, list[str]] = {n: [] for n in predecessors}
    for node, preds in predecessors.items():
        for p in sorted(preds):
            successors[p].append(node)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in successors[node]:
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(successors):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def describe_graph(plan: Plan) -> str:
    """Text rendering of components and connections (``hector graph``)."""
    lines = [f"scenario {plan.scenario.name}: base step {plan.scenario.base_step_ns / 1e9:g} s"]
    for name, description in plan.descriptions.items():
        spec = plan.scenario.components[name]
        lines.append(
            f"  [{name}] {spec.kind} {spec.target}  period {plan.periods_ns[name] / 1e9:g} s"
            + ("  (feedthrough)" if description.feedthrough else "")
        )
        for variable in description.inputs.values():
            lines.append(
                f"      in  {variable.name}: {variable.type_signature()} [{variable.unit}]"
            )
        for variable in description.outputs.values():
            lines.append(
                f"      out {variable.name}: {variable.type_signature()} [{variable.unit}]"
            )
    lines.append("connections:")
    for connection in plan.scenario.connections:
        producer = plan.descriptions[connection.source.component]
        kind = (
            "delay %g s" % (connection.delay_ns / 1e9)
            if connection.delay_ns
            else ("direct" if producer.feedthrough else "next step")
        )
        lines.append(f"  {connection.source} -> {connection.target}  ({kind})")
    return "\n".join(lines)
