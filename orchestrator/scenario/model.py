"""A scenario as typed data: :class:`Scenario` and its parts (component instances, connections,
stop conditions, the robot's signals, the recording's settings) and the names they are made of
(the registered component types, the operators, the executions, the collision rules).

Nothing here reads or checks a file: :mod:`orchestrator.scenario.reader` makes a
:class:`Scenario` from a file's data, with every problem reported, and
:mod:`orchestrator.scenario.graph` checks its wiring.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field
from typing import Any

from components.world import World
from orchestrator.recording.mcap_file import ZSTD_LEVEL
from orchestrator.scenario.registry import component_types

#: Component types a scenario names with ``component: NAME``: type name -> class spec
#: (``module:Class``), the entry points of group ``hector.components`` (this project's, declared
#: in its pyproject.toml, and those of every other installed package; orchestrator.scenario.
#: registry).
BUILTIN_COMPONENTS: dict[str, str] = component_types()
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

#: The collision rules every run reports (``orchestrator.metrics``); ``robot.collision_rules``
#: names those that stop a run. ``contact``: the ``robot.contact`` flag (physical contact in
#: the dynamics); ``camera_touch``: the camera's distance to an obstacle surface reaches 0;
#: ``camera_margin``: the camera within ``world.collision_margin`` of a surface (the paper's
#: Fig. 3A-D rule: 1.5 m from the r = 1 m cylinder's centre); ``body_overlap``: a robot link
#: overlaps an obstacle (``robot.overlap`` > 0, the dynamics' geometry: with
#: ``world.obstacles: rendered`` the legs and body pass through and this says how deep).
COLLISION_RULES = ("contact", "camera_touch", "camera_margin", "body_overlap")
#: the rules that end a run when ``robot.collision_rules`` is left out
DEFAULT_COLLISION_RULES = ("contact", "camera_margin")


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
    collision_rules: tuple[str, ...] = DEFAULT_COLLISION_RULES


@dataclass(frozen=True)
class RecordSettings:
    """Which output samples the MCAP recording holds (all of them by default)."""

    images: bool = True
    exclude: tuple[SignalRef, ...] = ()
    every: dict[SignalRef, int] = field(default_factory=dict)
    zstd_level: int = ZSTD_LEVEL  # of the chunks (orchestrator.recording.mcap_file.ZSTD_LEVELS)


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
