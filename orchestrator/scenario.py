"""Scenario files: YAML -> one validated, typed :class:`Scenario`.

Every problem is collected and reported at once, one line each, with the file, the field, what is
wrong and how to fix it (:class:`components.sdk.problems.ProblemsError`); no traceback for user error.
The file is read as UTF-8 YAML with a loader that rejects a key given twice; every duration
(``base_step``, ``stop_time``, the timeouts, ``period``, ``delay``) must be a whole number of
nanoseconds in int64 and every seed an integer 0 .. 2**63 - 1 (``components.sdk.problems``); FMU files
are checked by ``components.fmu.check`` and mesh files by ``components.world``. The fields of
every mapping are the tables below (``TOP_LEVEL_FIELDS`` ..., ``components.sdk.problems.Field``), which
``orchestrator.schema`` also writes as the format's JSON Schema (``hector schema``).

Scenario YAML::

    name: single_cylinder          # optional, defaults to the file name
    description: ...
    seed: 0                        # run seed 0 .. 2**63 - 1 (overridden by --seed)
    base_step: 0.01                # [s] every period and delay is a multiple of it
    stop_time: 120.0               # [s] simulated time limit
    step_timeout: 10.0             # [s] per-step deadline of each component
    startup_timeout: 60.0          # [s] for all processes to come up and set up
    execution: bus                 # bus (a process per component, Zenoh) or in_process
    world: {...}                   # components.world (room, cylinders, start, goal, ...)
    components:
      dyn:                         # instance name
        component: dynamics        # built-in (python -m components.dynamics), or
        # class: package.module:Class   any Component subclass, or
        # fmu: path/to/model.fmu        an FMI 2.0 or 3.0 co-simulation FMU
        period: 0.01               # [s] optional, default from the component's description
        parameters: {...}
    connections:
      - {from: dyn.camera_pose, to: cam.camera_pose}
      - {from: vision.command, to: walknet.command, delay: 0.05}   # [s], explicit loop delay
    stop_when:
      - {signal: dyn.collision, op: "==", value: true}
    record:                         # what goes into recording.mcap (default: every output)
      images: true                  # false: leave out image outputs (frames, distances, maps)
      exclude: [renderer.distance]  # outputs not written
      every: {vision.nearness: 4}   # write every n-th sample of an output
      zstd_level: 1                 # chunk compression, 1 (fast, the default) to 19 (small)
    robot:                          # what the run metrics (summary, plot) read
      body_pose: dyn.body_pose
      camera_pose: dyn.camera_pose
      contact: dyn.collision        # optional physical-contact flag
      stop_on_goal: true
      stop_on_collision: true
"""

from __future__ import annotations

import copy
import dataclasses
import operator
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from components.fmu.check import check_fmu
from components.sdk.problems import (
    Field,
    Problem,
    ProblemsError,
    check_duration,
    check_seed,
    number_fix,
)
from components.world import World
from components.world.reader import WORLD_FIELDS, parse_world
from orchestrator import registry
from orchestrator.recording import ZSTD_LEVEL, ZSTD_LEVELS, zstd_level_problem

#: Component types a scenario names with ``component: NAME``: type name -> class spec
#: (``module:Class``), the entry points of group ``hector.components`` (this project's, declared
#: in its pyproject.toml, and those of every other installed package; orchestrator.registry).
BUILTIN_COMPONENTS: dict[str, str] = registry.component_types()
#: Built-ins that have a package of their own, served with ``python -m components.<name>``.
PACKAGED = ("dynamics", "renderer", "vision", "walknet")

OPERATORS = {
    "==": operator.eq,
    "!=": operator.ne,
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
}
#: How a scenario's components are executed (``execution``; ``hector run --in-process``).
EXECUTIONS = ("bus", "in_process")
#: What a component instance is: exactly one of these keys.
COMPONENT_KINDS = ("component", "class", "fmu")

# The fields of every scenario mapping (components.sdk.problems.Field): parse_scenario takes their
# names and defaults from these tables, and orchestrator.schema writes them as the JSON Schema.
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
    "value": Field("number_or_boolean", "compared with (true = 1, false = 0)", required=True),
}
#: The collision rules every run reports (``orchestrator.metrics``); ``robot.collision_rules``
#: names those that stop a run. ``contact``: the ``robot.contact`` flag (physical contact in
#: the dynamics); ``camera_touch``: the camera's distance to an obstacle surface reaches 0;
#: ``camera_margin``: the camera within ``world.collision_margin`` of a surface (the paper's
#: Fig. 3A-D rule: 1.5 m from the r = 1 m cylinder's centre); ``body_overlap``: a robot link
#: overlaps an obstacle (``robot.overlap`` > 0, the dynamics' geometry: with
#: ``world.obstacles: rendered`` the legs and body pass through and this says how deep).
COLLISION_RULES = ("contact", "camera_touch", "camera_margin", "body_overlap")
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
        ("contact", "camera_margin"),
        choices=COLLISION_RULES,
    ),
}
RECORD_FIELDS: dict[str, Field] = {
    "images": Field("boolean", "false: leave out image outputs (frames, distances, maps)", True),
    "exclude": Field("signals", "outputs not written", nullable=True),
    "every": Field("counts", "write every n-th sample of these outputs", nullable=True),
    "zstd_level": Field(
        "integer",
        "zstd level of the file's chunks: 1 takes about half the writing CPU of zstd's "
        "default 3, for a file about 9 % larger (the same messages)",
        ZSTD_LEVEL,
        minimum=ZSTD_LEVELS[0],
        maximum=ZSTD_LEVELS[-1],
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
        "list", "which output feeds which input", fields=CONNECTION_FIELDS, nullable=True
    ),
    "stop_when": Field(
        "list", "end the run when one of these holds", fields=STOP_FIELDS, nullable=True
    ),
    "robot": Field(
        "mapping",
        "what the run metrics (summary, plot) read",
        fields=ROBOT_FIELDS,
        nullable=True,
    ),
    "record": Field(
        "mapping",
        "what goes into recording.mcap (default: every output)",
        fields=RECORD_FIELDS,
        nullable=True,
    ),
}
TOP_LEVEL = frozenset(TOP_LEVEL_FIELDS)


@dataclass(frozen=True)
class SignalRef:
    component: str
    variable: str

    def __str__(self) -> str:
        return f"{self.component}.{self.variable}"


@dataclass(frozen=True)
class ComponentSpec:
    """How to run one component instance."""

    name: str
    kind: str  # "builtin", "class" or "fmu"
    target: str  # built-in name, "module:Class", or the absolute FMU path
    parameters: dict[str, Any] = field(default_factory=dict)
    period_ns: int | None = None

    @property
    def class_spec(self) -> str:
        if self.kind == "builtin":
            return BUILTIN_COMPONENTS[self.target]
        if self.kind == "fmu":
            return "components.fmu.component:FmuComponent"
        return self.target

    def effective_parameters(self) -> dict[str, Any]:
        """Parameters as given to the component (an FMU also gets its ``fmu`` path)."""
        if self.kind == "fmu":
            return {**self.parameters, "fmu": self.target}
        return dict(self.parameters)

    def command(self, python: str) -> list[str]:
        """The command line that serves this component (runner arguments are appended)."""
        if self.kind == "builtin" and self.target in PACKAGED:
            return [python, "-m", f"components.{self.target}"]
        return [python, "-m", "components.sdk.runner", "--class", self.class_spec]


@dataclass(frozen=True)
class Connection:
    source: SignalRef
    target: SignalRef
    delay_ns: int = 0


@dataclass(frozen=True)
class StopCondition:
    signal: SignalRef
    op: str
    value: float

    def holds(self, value: float) -> bool:
        return bool(OPERATORS[self.op](value, self.value))

    def __str__(self) -> str:
        return f"{self.signal} {self.op} {self.value:g}"


@dataclass(frozen=True)
class RobotSignals:
    body_pose: SignalRef | None = None
    camera_pose: SignalRef | None = None
    contact: SignalRef | None = None
    overlap: SignalRef | None = None
    stop_on_goal: bool = True
    stop_on_collision: bool = True
    collision_rules: tuple[str, ...] = ROBOT_FIELDS["collision_rules"].default


@dataclass(frozen=True)
class RecordSettings:
    """Which output samples the MCAP recording holds (all of them by default)."""

    images: bool = True
    exclude: tuple[SignalRef, ...] = ()
    every: dict[SignalRef, int] = field(default_factory=dict)
    zstd_level: int = ZSTD_LEVEL  # of the chunks (orchestrator.recording.ZSTD_LEVELS)


@dataclass(frozen=True)
class Scenario:
    name: str
    file: str
    seed: int
    base_step_ns: int
    stop_time_ns: int
    step_timeout_s: float
    startup_timeout_s: float
    world: World | None
    components: dict[str, ComponentSpec]
    connections: tuple[Connection, ...]
    stop_when: tuple[StopCondition, ...] = ()
    robot: RobotSignals = field(default_factory=RobotSignals)
    record: RecordSettings = field(default_factory=RecordSettings)
    execution: str = "bus"
    description: str = ""
    source_text: str = ""
    data: dict[str, Any] = field(default_factory=dict)


def _duration_ns(report, data, key, default, field_name, positive=True) -> int:
    """``data[key]`` [s] as integer nanoseconds (see :func:`components.sdk.problems.check_duration`);
    0 after reporting a problem."""
    ns, message, fix = check_duration(data.get(key, default), allow_zero=not positive)
    if ns is None:
        report(field_name, message, fix)
        return 0
    return ns


class _ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader that rejects a key given twice in one mapping (PyYAML keeps the last
    one silently) and reads timestamps as plain strings (a scenario has no dates; a ``date``
    would not survive the JSON the run sends to components)."""

    def construct_document(self, node):
        self.duplicates = []
        self._find_duplicates(node, "", set())
        if self.duplicates:
            raise _DuplicateKeys(self.duplicates)
        return super().construct_document(node)

    def _find_duplicates(self, node, path: str, seen: set[int]) -> None:
        if id(node) in seen:  # an alias of a node checked already
            return
        seen.add(id(node))
        if isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._find_duplicates(item, f"{path}[{i}]", seen)
        elif isinstance(node, yaml.MappingNode):
            first: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":  # << merges: overriding is allowed
                    continue
                if isinstance(key_node, yaml.ScalarNode):
                    try:
                        key = self.construct_object(key_node)
                        hash(key)
                    except (yaml.YAMLError, TypeError):
                        key = (key_node.tag, key_node.value)
                    name = str(key_node.value)
                else:
                    key, name = (key_node.tag, id(key_node)), "?"
                where = f"{path}.{name}" if path else name
                if key in first:
                    self.duplicates.append((where, first[key].start_mark, key_node.start_mark))
                else:
                    first[key] = key_node
                self._find_duplicates(value_node, where, seen)


_ScenarioLoader.add_constructor("tag:yaml.org,2002:timestamp", yaml.SafeLoader.construct_yaml_str)


class _DuplicateKeys(yaml.YAMLError):
    def __init__(self, duplicates):
        self.duplicates = duplicates
        super().__init__(f"{len(duplicates)} duplicate keys")


def _duplicate_problems(error: _DuplicateKeys, file: str, prefix: str = "") -> list[Problem]:
    def at(mark, other) -> str:
        column = f", column {mark.column + 1}" if mark.line == other.line else ""
        return f"line {mark.line + 1}{column}"

    return [
        Problem(
            f"{prefix}: {where}" if prefix else where,
            f"key given twice, on {at(one, two)} and {at(two, one)} (YAML would keep only the "
            "last)",
            "remove or rename one of them",
            file,
        )
        for where, one, two in error.duplicates
    ]


def read_yaml(text: str, file: str = "") -> Any:
    """Parse YAML text (a scenario, a ``--set`` value) with :class:`_ScenarioLoader`; every
    problem (syntax, a key given twice, a character YAML does not allow) is a ProblemsError."""
    try:
        return yaml.load(text, Loader=_ScenarioLoader)  # a SafeLoader subclass: safe
    except _DuplicateKeys as error:
        raise ProblemsError(_duplicate_problems(error, file)) from None
    except yaml.reader.ReaderError as error:
        offset = len(text[: error.position].encode("utf-8", "surrogatepass"))
        line = text.count("\n", 0, error.position) + 1
        code = error.character if isinstance(error.character, int) else ord(error.character)
        raise ProblemsError(
            [
                Problem(
                    "(file)",
                    f"not YAML text: character {code:#06x} at byte offset {offset} "
                    f"(line {line}) is not allowed in YAML",
                    "a scenario is a UTF-8 YAML text file",
                    file,
                )
            ]
        ) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(yaml)"
        reason = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ProblemsError(
            [Problem(where, f"invalid YAML: {reason}", "fix the syntax", file)]
        ) from None
    except RecursionError:
        raise ProblemsError(
            [Problem("(yaml)", "nested too deeply", "flatten the structure", file)]
        ) from None


def read_scenario_text(path: Path) -> str:
    """The text of a scenario file: UTF-8, else a one-line problem naming the byte offset."""
    file = str(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise ProblemsError(
            [Problem("(file)", f"cannot read the file: {error.strerror or error}", "", file)]
        ) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as error:
        line = raw.count(b"\n", 0, error.start) + 1
        raise ProblemsError(
            [
                Problem(
                    "(file)",
                    f"not UTF-8 text: byte {raw[error.start]:#04x} at byte offset {error.start} "
                    f"(line {line}) is invalid UTF-8 ({error.reason})",
                    "a scenario is a UTF-8 YAML text file; re-save it as UTF-8",
                    file,
                )
            ]
        ) from None


def apply_overrides(data: dict[str, Any], overrides: list[str], file: str) -> list[Problem]:
    """Apply ``--set KEY=VALUE`` overrides in place. ``a.b=v`` with ``a`` a component instance
    sets its parameter ``b``; otherwise the dotted key is a path into the top level."""
    problems = []
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            problems.append(
                Problem("--set", f"{item!r} is not KEY=VALUE", "e.g. --set stop_time=5", file)
            )
            continue
        try:
            value = yaml.load(text, Loader=_ScenarioLoader)  # a SafeLoader subclass: safe
        except _DuplicateKeys as error:
            problems.extend(_duplicate_problems(error, file, f"--set {key}"))
            continue
        except (yaml.YAMLError, RecursionError):
            value = text  # not YAML: the text as a string (validation says what is wrong)
        parts = key.split(".")
        components = data.get("components") if isinstance(data.get("components"), dict) else {}
        if len(parts) >= 2 and parts[0] in components:
            spec = components[parts[0]]
            if not isinstance(spec, dict):
                continue  # reported by validation
            if spec.get("parameters") is None:
                spec["parameters"] = {}
            target = spec["parameters"]
            if not isinstance(target, dict):
                continue  # reported by validation
            for i, part in enumerate(parts[1:-1], start=1):
                target = target.setdefault(part, {})
                if not isinstance(target, dict):
                    problems.append(
                        Problem(
                            f"--set {key}",
                            f"{'.'.join(parts[: i + 1])} is {target!r}, not a mapping",
                            f"set {'.'.join(parts[: i + 1])} itself",
                            file,
                        )
                    )
                    break
            else:
                target[parts[-1]] = value
            continue
        if parts[0] not in TOP_LEVEL:
            problems.append(
                Problem(
                    f"--set {key}",
                    f"{parts[0]!r} is neither a top-level field nor a component",
                    f"use one of {', '.join(sorted(TOP_LEVEL))} or a component name",
                    file,
                )
            )
            continue
        target = data
        for part in parts[:-1]:
            if not isinstance(target.get(part), dict):
                target[part] = {}
            target = target[part]
        target[parts[-1]] = value
    return problems


def load_scenario(
    path: str | Path, overrides: list[str] | None = None, seed: int | None = None
) -> Scenario:
    """Read and validate a scenario file (wiring is checked separately, see ``graph``)."""
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise ProblemsError([Problem("(file)", "scenario file not found", "check the path", file)])
    text = read_scenario_text(path)
    data = read_yaml(text, file)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProblemsError(
            [Problem("(top level)", "must be a mapping", "write key: value pairs", file)]
        )
    data = copy.deepcopy(data)
    problems = apply_overrides(data, overrides or [], file)
    seed_override = None
    if seed is not None:
        seed_override, message, fix = check_seed(_integer_text(seed))
        if seed_override is None:
            problems.append(Problem("--seed", message, fix, file))
    scenario = parse_scenario(data, file=file, base_dir=path.parent, problems=problems, text=text)
    if seed_override is not None:
        scenario = dataclasses.replace(scenario, seed=seed_override)
    return scenario


def _integer_text(value: Any) -> Any:
    """``--seed`` as given on the command line (a string): an int if it is one, else as is."""
    if isinstance(value, str):
        try:
            return int(value.strip(), 10)
        except ValueError:
            return value
    return value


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


def parse_scenario(
    data: dict[str, Any],
    file: str = "",
    base_dir: str | Path = ".",
    problems: list[Problem] | None = None,
    text: str = "",
) -> Scenario:
    problems = list(problems or [])

    def report(field_name: str, message: str, fix: str = "") -> None:
        problems.append(Problem(field_name, message, fix, file))

    for key in data:
        if key not in TOP_LEVEL:
            report(key, "unknown top-level field", f"use one of {', '.join(sorted(TOP_LEVEL))}")
    name = data.get("name", Path(file).stem if file else "scenario")
    if not isinstance(name, str) or not name:
        report("name", f"must be a non-empty string, got {name!r}")
        name = "scenario"
    top = TOP_LEVEL_FIELDS
    seed, message, fix = check_seed(data.get("seed", top["seed"].default))
    if seed is None:
        report("seed", message, fix)
        seed = 0
    base_step_ns = _duration_ns(report, data, "base_step", top["base_step"].default, "base_step")
    stop_time_ns = _duration_ns(report, data, "stop_time", top["stop_time"].default, "stop_time")
    # timeouts are wall-clock seconds, checked like every duration (finite, whole ns, int64)
    step_timeout = (
        _duration_ns(report, data, "step_timeout", top["step_timeout"].default, "step_timeout")
        / 1e9
    )
    startup_timeout = (
        _duration_ns(
            report, data, "startup_timeout", top["startup_timeout"].default, "startup_timeout"
        )
        / 1e9
    )

    execution = data.get("execution", top["execution"].default)
    if execution not in EXECUTIONS:
        report(
            "execution",
            f"must be one of {', '.join(EXECUTIONS)}, got {execution!r}",
            "bus: one process per component over Zenoh; in_process: direct calls, one process",
        )
        execution = "bus"

    world, world_problems = parse_world(data.get("world"), base_dir=base_dir, file=file)
    problems.extend(world_problems)

    components: dict[str, ComponentSpec] = {}
    raw_components = data.get("components")
    if not isinstance(raw_components, dict) or not raw_components:
        report(
            "components",
            "must be a mapping of at least one component",
            "add components: {name: {component: ...}}",
        )
        raw_components = {}
    for instance, spec in raw_components.items():
        where = f"components.{instance}"
        if not isinstance(instance, str) or not instance.replace("_", "a").isalnum():
            report(where, "instance names must be letters, digits and _", "rename it")
            continue
        if not isinstance(spec, dict):
            report(where, "must be a mapping", "write {component: NAME, parameters: {...}}")
            continue
        for key in spec:
            if key not in COMPONENT_FIELDS:
                report(
                    f"{where}.{key}", "unknown field", "use component/class/fmu, period, parameters"
                )
        chosen = [k for k in COMPONENT_KINDS if k in spec]
        if len(chosen) != 1:
            report(
                where, "needs exactly one of component, class or fmu", "e.g. component: dynamics"
            )
            continue
        kind_key = chosen[0]
        target = spec[kind_key]
        if not isinstance(target, str):
            report(f"{where}.{kind_key}", f"must be a string, got {target!r}")
            continue
        if kind_key == "component":
            kind = "builtin"
            if target not in BUILTIN_COMPONENTS:
                report(
                    f"{where}.component",
                    f"unknown component {target!r}",
                    f"use one of the registered types ({registry.GROUP} entry points: "
                    f"{registry.listing()}) or class: module:Class",
                )
                continue
        elif kind_key == "class":
            kind = "class"
            if re.search(COMPONENT_FIELDS["class"].pattern, target) is None:
                report(
                    f"{where}.class",
                    f"{target!r} is not module:Class",
                    "e.g. mypkg.model:MyComponent",
                )
                continue
        else:
            kind = "fmu"
            fmu_path = Path(target)
            if not fmu_path.is_absolute():
                fmu_path = Path(base_dir) / fmu_path
            if not fmu_path.is_file():
                report(f"{where}.fmu", f"FMU file not found: {fmu_path}", "check the path")
                continue
            fmu_problem = check_fmu(str(fmu_path))
            if fmu_problem is not None:
                report(f"{where}.fmu", f"{fmu_path}: {fmu_problem[0]}", fmu_problem[1])
                continue
            target = str(fmu_path.resolve())
        parameters = spec.get("parameters") or {}
        if not isinstance(parameters, dict):
            report(f"{where}.parameters", "must be a mapping", "write name: value pairs")
            parameters = {}
        period_ns = None
        if "period" in spec:
            period_ns = _duration_ns(report, spec, "period", None, f"{where}.period")
        components[instance] = ComponentSpec(instance, kind, target, dict(parameters), period_ns)

    def signal(text: Any, field_name: str) -> SignalRef | None:
        if not isinstance(text, str) or text.count(".") != 1:
            report(field_name, f"must be component.variable, got {text!r}", "e.g. dyn.body_pose")
            return None
        component, variable = text.split(".")
        if not raw_components:
            return None  # no components at all: reported once, not for every reference
        if component not in raw_components:
            report(
                field_name,
                f"unknown component {component!r}",
                f"use one of {', '.join(map(str, raw_components))}",
            )
            return None
        return SignalRef(component, variable)

    connections: list[Connection] = []
    raw_connections = data.get("connections") or []
    if not isinstance(raw_connections, list):
        report("connections", "must be a list", "write - {from: a.out, to: b.in}")
        raw_connections = []
    for i, c in enumerate(raw_connections):
        where = f"connections[{i}]"
        if not isinstance(c, dict):
            report(where, "must be a mapping", "write {from: a.out, to: b.in}")
            continue
        for key in c:
            if key not in CONNECTION_FIELDS:
                report(f"{where}.{key}", "unknown field", f"use {', '.join(CONNECTION_FIELDS)}")
        source = signal(c.get("from"), f"{where}.from")
        target = signal(c.get("to"), f"{where}.to")
        delay = CONNECTION_FIELDS["delay"].default
        delay_ns = _duration_ns(report, c, "delay", delay, f"{where}.delay", positive=False)
        if source and target:
            connections.append(Connection(source, target, delay_ns))

    stop_when: list[StopCondition] = []
    raw_stop = data.get("stop_when") or []
    if not isinstance(raw_stop, list):
        report("stop_when", "must be a list", "write - {signal: a.b, op: '>', value: 1}")
        raw_stop = []
    for i, s in enumerate(raw_stop):
        where = f"stop_when[{i}]"
        if not isinstance(s, dict):
            report(where, "must be a mapping", "write {signal: a.b, op: '>', value: 1}")
            continue
        for key in s:
            if key not in STOP_FIELDS:
                report(f"{where}.{key}", "unknown field", f"use {', '.join(STOP_FIELDS)}")
        ref = signal(s.get("signal"), f"{where}.signal")
        op = s.get("op", STOP_FIELDS["op"].default)
        known_op = isinstance(op, str) and op in OPERATORS  # a list or mapping is no operator
        if not known_op:
            report(f"{where}.op", f"unknown operator {op!r}", f"use one of {' '.join(OPERATORS)}")
        value = s.get("value")
        if not isinstance(value, int | float) or value != value:  # value != value: NaN
            report(
                f"{where}.value",
                f"must be a number or true/false, got {value!r}",
                number_fix(value, "e.g. value: 1.5"),
            )
        elif ref and known_op:
            stop_when.append(StopCondition(ref, op, float(value)))

    robot = RobotSignals()
    raw_robot = data.get("robot")
    if raw_robot is not None:
        if not isinstance(raw_robot, dict):
            report("robot", "must be a mapping", "write {body_pose: dyn.body_pose}")
        else:
            for key in raw_robot:
                if key not in ROBOT_FIELDS:
                    report(f"robot.{key}", "unknown field", f"use {', '.join(ROBOT_FIELDS)}")
            refs = {
                key: signal(raw_robot[key], f"robot.{key}") if key in raw_robot else None
                for key in ("body_pose", "camera_pose", "contact", "overlap")
            }
            flags = {}
            for key in ("stop_on_goal", "stop_on_collision"):
                flags[key] = raw_robot.get(key, ROBOT_FIELDS[key].default)
                if not isinstance(flags[key], bool):
                    report(f"robot.{key}", f"must be true or false, got {flags[key]!r}")
                    flags[key] = True
            rules = raw_robot.get("collision_rules", ROBOT_FIELDS["collision_rules"].default)
            if isinstance(rules, str):
                rules = [rules]
            fix = f"a list of {', '.join(COLLISION_RULES)}, e.g. [contact, camera_margin]"
            if not isinstance(rules, list | tuple) or not all(isinstance(r, str) for r in rules):
                report("robot.collision_rules", f"must be a list of rule names, got {rules!r}", fix)
                rules = ROBOT_FIELDS["collision_rules"].default
            unknown = [r for r in rules if r not in COLLISION_RULES]
            if unknown:
                report("robot.collision_rules", f"unknown rule {unknown[0]!r}", fix)
                rules = [r for r in rules if r in COLLISION_RULES]
            if len(set(rules)) != len(rules):
                report("robot.collision_rules", f"names a rule twice: {list(rules)}", fix)
            robot = RobotSignals(**refs, **flags, collision_rules=tuple(dict.fromkeys(rules)))

    record = RecordSettings()
    raw_record = data.get("record")
    if raw_record is not None:
        if not isinstance(raw_record, dict):
            report("record", "must be a mapping", "write {images: false, exclude: [a.b]}")
        else:
            for key in raw_record:
                if key not in RECORD_FIELDS:
                    report(f"record.{key}", "unknown field", f"use {', '.join(RECORD_FIELDS)}")
            images = raw_record.get("images", RECORD_FIELDS["images"].default)
            if not isinstance(images, bool):
                report("record.images", f"must be true or false, got {images!r}")
                images = True
            raw_exclude = raw_record.get("exclude") or []
            if not isinstance(raw_exclude, list):
                report("record.exclude", "must be a list", "write [renderer.distance]")
                raw_exclude = []
            exclude = [signal(text, f"record.exclude[{i}]") for i, text in enumerate(raw_exclude)]
            raw_every = raw_record.get("every") or {}
            if not isinstance(raw_every, dict):
                report("record.every", "must be a mapping", "write {vision.nearness: 4}")
                raw_every = {}
            every = {}
            for text, n in raw_every.items():
                ref = signal(text, f"record.every.{text}")
                if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                    report(f"record.every.{text}", f"must be an integer >= 1, got {n!r}")
                elif ref is not None:
                    every[ref] = n
            zstd_level = raw_record.get("zstd_level", RECORD_FIELDS["zstd_level"].default)
            problem = zstd_level_problem(zstd_level)
            if problem is not None:
                report(
                    "record.zstd_level",
                    problem,
                    "write 1 (fast, the default) or up to 19 (a smaller file, slower to write)",
                )
                zstd_level = ZSTD_LEVEL
            record = RecordSettings(images, tuple(r for r in exclude if r), every, zstd_level)

    reported = {p.field for p in problems}
    for where, value in _not_json(data):
        if where in reported:
            continue
        report(where, f"{value!r} is not a plain YAML value", "use numbers, strings, lists, maps")
    if problems:
        raise ProblemsError(problems)
    return Scenario(
        name=name,
        file=file,
        seed=int(seed),
        base_step_ns=base_step_ns,
        stop_time_ns=stop_time_ns,
        step_timeout_s=float(step_timeout),
        startup_timeout_s=float(startup_timeout),
        world=world,
        components=components,
        connections=tuple(connections),
        stop_when=tuple(stop_when),
        robot=robot,
        record=record,
        execution=execution,
        description=str(data.get("description", top["description"].default)),
        source_text=text,
        data=data,
    )
