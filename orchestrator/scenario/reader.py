"""A scenario's data (a file read as YAML, ``--set`` applied) -> one validated, typed
:class:`orchestrator.scenario.model.Scenario`, with every problem found reported at once.

The fields of every mapping are the tables below (``TOP_LEVEL_FIELDS`` ...,
:class:`components.sdk.problems.Field`), the world's are ``components.world.reader``'s; both are
read through one :class:`components.sdk.fields.FieldReader`, and
``orchestrator.scenario.schema`` writes the same tables as the format's JSON Schema (``hector
schema``). Each section has its own function here; FMU files are checked by
``components.fmu.check``, mesh files by ``components.world.reader``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from components.fmu.check import check_fmu
from components.sdk.fields import FieldReader
from components.sdk.problems import Field, Problem, ProblemsError, did_you_mean
from components.world.reader import WORLD_FIELDS, parse_world
from orchestrator.recording.mcap_file import ZSTD_LEVEL, ZSTD_LEVELS, zstd_level_problem
from orchestrator.scenario.model import (
    BUILTIN_COMPONENTS,
    COLLISION_RULES,
    COMPONENT_KINDS,
    DEFAULT_COLLISION_RULES,
    EXECUTIONS,
    OPERATORS,
    ComponentSpec,
    Connection,
    RecordSettings,
    RobotSignals,
    Scenario,
    SignalRef,
    StopCondition,
)
from orchestrator.scenario.registry import GROUP, listing

# The fields of every scenario mapping (components.sdk.problems.Field): parse_scenario takes their
# names, defaults and rules from these tables, and orchestrator.scenario.schema writes them as the
# JSON Schema.
COMPONENT_FIELDS: dict[str, Field] = {
    "component": Field(
        "choice",
        "a built-in component (python -m components.<name> or the runner)",
        choices=tuple(BUILTIN_COMPONENTS),
    ),
    "class": Field(
        "string", "any Component subclass, module:Class (on the PYTHONPATH)", pattern=":"
    ),
    "fmu": Field("string", "an FMI 2.0 or 3.0 co-simulation FMU file, relative to the scenario"),
    "period": Field(
        "duration",
        "step period, a multiple of base_step (default: the component's own)",
        unit="s",
    ),
    "parameters": Field(
        "mapping",
        "parameter values (see `hector graph` / the component's README)",
        nullable=True,
        fix="write name: value pairs",
    ),
}
CONNECTION_FIELDS: dict[str, Field] = {
    "from": Field("signal", "the producer's output, component.output", required=True),
    "to": Field("signal", "the consumer's input, component.input", required=True),
    "delay": Field(
        "duration",
        "the consumer at t gets the producer's value at t - delay (a multiple of "
        "base_step; breaks an algebraic loop)",
        0,
        "s",
        minimum=0,
    ),
}
STOP_FIELDS: dict[str, Field] = {
    "signal": Field("signal", "the output compared, component.output", required=True),
    "op": Field("choice", "comparison", "==", choices=tuple(OPERATORS)),
    "value": Field(
        "number_or_boolean",
        "compared with (true = 1, false = 0)",
        required=True,
        fix="e.g. value: 1.5",
    ),
}
ROBOT_FIELDS: dict[str, Field] = {
    "body_pose": Field("signal", "the robot body's pose output (trajectory, goal)"),
    "camera_pose": Field("signal", "the camera's pose output (clearance, collision margin)"),
    "contact": Field("signal", "a physical-contact flag output"),
    "overlap": Field(
        "signal", "an output of how deep a robot link overlaps an obstacle (0: none)", unit="m"
    ),
    "stop_on_goal": Field("boolean", "end the run when the goal is reached", True),
    "stop_on_collision": Field("boolean", "end the run at a collision", True),
    "collision_rules": Field(
        "choices",
        "the collision rules that end the run (stop_on_collision); every rule is reported",
        DEFAULT_COLLISION_RULES,
        choices=COLLISION_RULES,
        fix=f"a list of {', '.join(COLLISION_RULES)}, e.g. [contact, camera_margin]",
    ),
}
RECORD_FIELDS: dict[str, Field] = {
    "images": Field("boolean", "false: leave out image outputs (frames, distances, maps)", True),
    "exclude": Field(
        "signals", "outputs not written", nullable=True, fix="write [renderer.distance]"
    ),
    "every": Field(
        "counts",
        "write every n-th sample of these outputs",
        nullable=True,
        fix="write {vision.nearness: 4}",
    ),
    "zstd_level": Field(
        "integer",
        "zstd level of the file's chunks: 1 takes about half the writing CPU of zstd's "
        "default 3, for a file about 9 % larger (the same messages)",
        ZSTD_LEVEL,
        minimum=ZSTD_LEVELS[0],
        maximum=ZSTD_LEVELS[-1],
        fix="write 1 (fast, the default) or up to 19 (a smaller file, slower to write)",
    ),
}
TOP_LEVEL_FIELDS: dict[str, Field] = {
    "name": Field("name", "the scenario's name (default: the file name without .yaml)"),
    "description": Field("any", "what the scenario is", ""),
    "seed": Field("seed", "run seed (--seed overrides it)", 0),
    "base_step": Field("duration", "every period and delay is a multiple of it", 0.01, "s"),
    "stop_time": Field("duration", "simulated time limit", 10.0, "s"),
    "step_timeout": Field("duration", "wall-clock deadline of each component step", 10.0, "s"),
    "startup_timeout": Field(
        "duration", "wall-clock limit for every process to come up and set up", 60.0, "s"
    ),
    "execution": Field(
        "choice",
        "bus: a process per component over Zenoh; in_process: direct calls, one "
        "process (the same recording)",
        "bus",
        choices=EXECUTIONS,
        fix="bus: one process per component over Zenoh; in_process: direct calls, one process",
    ),
    "world": Field(
        "mapping",
        "the world shared by dynamics, renderer and the metrics (components.world)",
        fields=WORLD_FIELDS,
        nullable=True,
    ),
    "components": Field(
        "instances",
        "component instances by name (letters, digits and _)",
        required=True,
        fields=COMPONENT_FIELDS,
    ),
    "connections": Field(
        "list",
        "which output feeds which input",
        fields=CONNECTION_FIELDS,
        nullable=True,
        fix="write - {from: a.out, to: b.in}",
    ),
    "stop_when": Field(
        "list",
        "end the run when one of these holds",
        fields=STOP_FIELDS,
        nullable=True,
        fix="write - {signal: a.b, op: '>', value: 1}",
    ),
    "robot": Field(
        "mapping",
        "what the run metrics (summary, plot) read",
        fields=ROBOT_FIELDS,
        nullable=True,
        fix="write {body_pose: dyn.body_pose}",
    ),
    "record": Field(
        "mapping",
        "what goes into recording.mcap (default: every output)",
        fields=RECORD_FIELDS,
        nullable=True,
        fix="write {images: false, exclude: [a.b]}",
    ),
}
TOP_LEVEL = frozenset(TOP_LEVEL_FIELDS)


def _not_json(value: Any, path: str = ""):
    """(field, value) of every value or key in ``value`` that JSON cannot carry (the run sends
    the scenario's data and the parameters to components as JSON), e.g. ``!!binary`` or ``!!set``."""
    if isinstance(value, dict):
        for key, item in value.items():
            where = f"{path}.{key}" if path else str(key)
            if not isinstance(key, str | int | float | bool) and key is not None:
                yield where, key
            else:
                yield from _not_json(item, where)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _not_json(item, f"{path}[{i}]")
    elif not isinstance(value, str | int | float | bool) and value is not None:
        yield path or "(top level)", value


#: a signal reference read where it is given: (the value, its field path) -> the reference
Signals = Callable[[Any, str], SignalRef | None]


def parse_scenario(
    data: dict[str, Any],
    file: str = "",
    base_dir: str | Path = ".",
    problems: list[Problem] | None = None,
    text: str = "",
) -> Scenario:
    """The scenario of ``data`` (from ``file``; relative FMU and mesh paths are resolved in
    ``base_dir``); ``problems`` found before (``--set``, ``--seed``) come first. Raises one
    :class:`ProblemsError` with every problem, in the order of the sections."""
    reader = FieldReader(file, problems=list(problems or []))
    reader.unknown(data, TOP_LEVEL_FIELDS, "", "unknown top-level field")
    top = _read_top(reader, data, file)
    world, world_problems = parse_world(data.get("world"), base_dir=base_dir, file=file)
    reader.problems.extend(world_problems)
    components, instances = _read_components(reader, data.get("components"), base_dir)

    def signal(value: Any, where: str) -> SignalRef | None:
        found = reader.signal(value, where, instances)
        return SignalRef(*found) if found is not None else None

    connections = _read_connections(reader, data, signal)
    stop_when = _read_stop_when(reader, data, signal)
    robot = _read_robot(reader, data, signal)
    record = _read_record(reader, data, signal)
    reported = {p.field for p in reader.problems}
    for where, value in _not_json(data):
        if where not in reported:
            reader.problem(
                where, f"{value!r} is not a plain YAML value", "use numbers, strings, lists, maps"
            )
    if reader.problems:
        raise ProblemsError(reader.problems)
    return Scenario(
        **top,
        file=file,
        world=world,
        components=components,
        connections=tuple(connections),
        stop_when=tuple(stop_when),
        robot=robot,
        record=record,
        description=str(data.get("description", TOP_LEVEL_FIELDS["description"].default)),
        source_text=text,
        data=data,
    )


def _read_top(reader: FieldReader, data: Mapping, file: str) -> dict[str, Any]:
    """The top level's own values: name, seed, the durations and the execution."""
    top = TOP_LEVEL_FIELDS
    stem = Path(file).stem if file else "scenario"
    values = {
        "name": reader.read(data, top, "name", default=stem, fallback="scenario"),
        "seed": reader.read(data, top, "seed"),
        "base_step_ns": reader.read(data, top, "base_step"),
        "stop_time_ns": reader.read(data, top, "stop_time"),
        # timeouts are wall-clock seconds, checked like every duration (finite, whole ns, int64)
        "step_timeout_s": reader.read(data, top, "step_timeout") / 1e9,
        "startup_timeout_s": reader.read(data, top, "startup_timeout") / 1e9,
    }
    values["execution"] = reader.read(data, top, "execution")
    return values


def _read_components(
    reader: FieldReader, raw: Any, base_dir: str | Path
) -> tuple[dict[str, ComponentSpec], Mapping]:
    """The component instances, and the instance names that signals may name (every key of
    ``components``, also those whose instance has a problem)."""
    if not isinstance(raw, Mapping) or not raw:
        reader.problem(
            "components",
            "must be a mapping of at least one component",
            "add components: {name: {component: ...}}",
        )
        return {}, {}
    components = {}
    for instance, spec in raw.items():
        component = _read_component(reader, instance, spec, base_dir)
        if component is not None:
            components[instance] = component
    return components, raw


def _read_component(
    reader: FieldReader, instance: Any, spec: Any, base_dir: str | Path
) -> ComponentSpec | None:
    where = f"components.{instance}"
    if not isinstance(instance, str) or not instance.replace("_", "a").isalnum():
        reader.problem(where, "instance names must be letters, digits and _", "rename it")
        return None
    spec = reader.section(spec, where, "write {component: NAME, parameters: {...}}", nullable=False)
    if spec is None:
        return None
    reader.unknown(
        spec, COMPONENT_FIELDS, f"{where}.", fix="use component/class/fmu, period, parameters"
    )
    chosen = [k for k in COMPONENT_KINDS if k in spec]
    if len(chosen) != 1:
        reader.problem(
            where, "needs exactly one of component, class or fmu", "e.g. component: dynamics"
        )
        return None
    target = _read_target(reader, where, chosen[0], spec[chosen[0]], base_dir)
    if target is None:
        return None
    parameters = reader.read(spec, COMPONENT_FIELDS, "parameters", f"{where}.")
    period_ns = None
    if "period" in spec:
        period_ns = reader.read(spec, COMPONENT_FIELDS, "period", f"{where}.")
    return ComponentSpec(instance, *target, dict(parameters), period_ns)


def _read_target(
    reader: FieldReader, where: str, key: str, target: Any, base_dir: str | Path
) -> tuple[str, str] | None:
    """What an instance is, ``component:``, ``class:`` or ``fmu:`` (``key``), as (kind,
    target): a registered type, ``module:Class`` or the FMU file's absolute path."""
    if not isinstance(target, str):
        reader.problem(f"{where}.{key}", f"must be a string, got {target!r}")
        return None
    if key == "component":
        if target not in BUILTIN_COMPONENTS:
            reader.problem(
                f"{where}.component",
                f"unknown component {target!r}" + did_you_mean(target, BUILTIN_COMPONENTS),
                f"use one of the registered types ({GROUP} entry points: {listing()}) "
                "or class: module:Class",
            )
            return None
        return "builtin", target
    if key == "class":
        if re.search(COMPONENT_FIELDS["class"].pattern, target) is None:
            reader.problem(
                f"{where}.class", f"{target!r} is not module:Class", "e.g. mypkg.model:MyComponent"
            )
            return None
        return "class", target
    fmu_path = Path(target)
    if not fmu_path.is_absolute():
        fmu_path = Path(base_dir) / fmu_path
    if not fmu_path.is_file():
        reader.problem(f"{where}.fmu", f"FMU file not found: {fmu_path}", "check the path")
        return None
    fmu_problem = check_fmu(str(fmu_path))
    if fmu_problem is not None:
        reader.problem(f"{where}.fmu", f"{fmu_path}: {fmu_problem[0]}", fmu_problem[1])
        return None
    return "fmu", str(fmu_path.resolve())


def _read_connections(reader: FieldReader, data: Mapping, signal: Signals) -> list[Connection]:
    connections = []
    for i, raw in enumerate(reader.read(data, TOP_LEVEL_FIELDS, "connections")):
        where = f"connections[{i}]"
        c = reader.section(raw, where, "write {from: a.out, to: b.in}", nullable=False)
        if c is None:
            continue
        reader.unknown(c, CONNECTION_FIELDS, f"{where}.", fix=f"use {', '.join(CONNECTION_FIELDS)}")
        source = signal(c.get("from"), f"{where}.from")
        target = signal(c.get("to"), f"{where}.to")
        delay_ns = reader.read(c, CONNECTION_FIELDS, "delay", f"{where}.")
        if source and target:
            connections.append(Connection(source, target, delay_ns))
    return connections


def _read_stop_when(reader: FieldReader, data: Mapping, signal: Signals) -> list[StopCondition]:
    stop_when = []
    for i, raw in enumerate(reader.read(data, TOP_LEVEL_FIELDS, "stop_when")):
        where = f"stop_when[{i}]"
        s = reader.section(raw, where, "write {signal: a.b, op: '>', value: 1}", nullable=False)
        if s is None:
            continue
        reader.unknown(s, STOP_FIELDS, f"{where}.", fix=f"use {', '.join(STOP_FIELDS)}")
        ref = signal(s.get("signal"), f"{where}.signal")
        op = s.get("op", STOP_FIELDS["op"].default)
        known_op = isinstance(op, str) and op in OPERATORS  # a list or mapping is no operator
        if not known_op:
            reader.problem(
                f"{where}.op", f"unknown operator {op!r}", f"use one of {' '.join(OPERATORS)}"
            )
        value = reader.read(s, STOP_FIELDS, "value", f"{where}.")
        if value is not None and ref and known_op:
            stop_when.append(StopCondition(ref, op, float(value)))
    return stop_when


def _read_robot(reader: FieldReader, data: Mapping, signal: Signals) -> RobotSignals:
    robot = reader.read(data, TOP_LEVEL_FIELDS, "robot")
    if not robot:  # left out, empty or not a mapping (reported): the defaults
        return RobotSignals()
    reader.unknown(robot, ROBOT_FIELDS, "robot.", fix=f"use {', '.join(ROBOT_FIELDS)}")
    refs = {
        key: signal(robot[key], f"robot.{key}") if key in robot else None
        for key in ("body_pose", "camera_pose", "contact", "overlap")
    }
    flags = {
        key: reader.read(robot, ROBOT_FIELDS, key, "robot.")
        for key in ("stop_on_goal", "stop_on_collision")
    }
    rules = reader.read(robot, ROBOT_FIELDS, "collision_rules", "robot.", noun="rule")
    return RobotSignals(**refs, **flags, collision_rules=rules)


def _read_record(reader: FieldReader, data: Mapping, signal: Signals) -> RecordSettings:
    record = reader.read(data, TOP_LEVEL_FIELDS, "record")
    if not record:  # left out, empty or not a mapping (reported): the defaults
        return RecordSettings()
    fields = RECORD_FIELDS
    reader.unknown(record, fields, "record.", fix=f"use {', '.join(fields)}")
    images = reader.read(record, fields, "images", "record.")
    exclude = [
        signal(text, f"record.exclude[{i}]")
        for i, text in enumerate(reader.read(record, fields, "exclude", "record."))
    ]
    every = {}
    for text, n in reader.read(record, fields, "every", "record.").items():
        ref = signal(text, f"record.every.{text}")
        n = reader.integer(n, f"record.every.{text}", minimum=1, fallback=None)
        if n is not None and ref is not None:
            every[ref] = n
    zstd_level = record.get("zstd_level", fields["zstd_level"].default)
    problem = zstd_level_problem(zstd_level)  # the recorder's own rule
    if problem is not None:
        reader.problem("record.zstd_level", problem, fields["zstd_level"].fix)
        zstd_level = ZSTD_LEVEL
    return RecordSettings(images, tuple(r for r in exclude if r), every, zstd_level)
