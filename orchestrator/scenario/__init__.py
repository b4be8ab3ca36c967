"""Scenario files: YAML -> one validated, typed :class:`Scenario` -> its checked wiring.

The package, by role:

* :mod:`~orchestrator.scenario.model`: the :class:`Scenario` dataclasses and the names they use;
* :mod:`~orchestrator.scenario.reader`: the field tables and :func:`parse_scenario` (data ->
  Scenario, every problem reported);
* :mod:`~orchestrator.scenario.load`: :func:`load_scenario` (a file, ``--set``, ``--seed``);
* :mod:`~orchestrator.scenario.graph`: the wiring check and the lockstep schedule (``Plan``);
* :mod:`~orchestrator.scenario.schema`: the field tables as a JSON Schema (``hector schema``);
* :mod:`~orchestrator.scenario.registry`: the registered component types.

This package re-exports the model, the tables and the loading functions; the graph and the
schema are imported from their modules (they import the components' classes).

Every problem is collected and reported at once, one line each, with the file, the field, what is
wrong and how to fix it (:class:`components.sdk.problems.ProblemsError`); no traceback for user
error. The file is read as UTF-8 YAML with a loader that rejects a key given twice; every duration
(``base_step``, ``stop_time``, the timeouts, ``period``, ``delay``) must be a whole number of
nanoseconds in int64 and every seed an integer 0 .. 2**63 - 1 (``components.sdk.problems``); FMU
files are checked by ``components.fmu.check`` and mesh files by ``components.world.reader``. The
fields of every mapping are the reader's tables (``TOP_LEVEL_FIELDS`` ...,
``components.sdk.problems.Field``), which the schema also writes as the format's JSON Schema.

Scenario YAML::

    name: single_cylinder          # optional, defaults to the file name
    description: ...
    seed: 0                        # run seed 0 .. 2**63 - 1 (overridden by --seed)
    base_step: 0.01                # [s] every period and delay is a multiple of it
    stop_time: 120.0               # [s] simulated time limit
    step_timeout: 10.0             # [s] per-step deadline of each component
    startup_timeout: 60.0          # [s] for all processes to come up and set up
    execution: bus                 # bus (a process per component, Zenoh) or in_process
    world: {...}                   # components.world.reader (room, cylinders, start, ...)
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

from orchestrator.scenario.load import (
    apply_overrides,
    load_scenario,
    read_scenario_text,
    read_yaml,
)
from orchestrator.scenario.model import (
    BUILTIN_COMPONENTS,
    COLLISION_RULES,
    COMPONENT_KINDS,
    DEFAULT_COLLISION_RULES,
    EXECUTIONS,
    OPERATORS,
    PACKAGED,
    ComponentSpec,
    Connection,
    RecordSettings,
    RobotSignals,
    Scenario,
    SignalRef,
    StopCondition,
)
from orchestrator.scenario.reader import (
    COMPONENT_FIELDS,
    CONNECTION_FIELDS,
    RECORD_FIELDS,
    ROBOT_FIELDS,
    STOP_FIELDS,
    TOP_LEVEL,
    TOP_LEVEL_FIELDS,
    parse_scenario,
)

__all__ = [
    "BUILTIN_COMPONENTS",
    "COLLISION_RULES",
    "COMPONENT_FIELDS",
    "COMPONENT_KINDS",
    "CONNECTION_FIELDS",
    "DEFAULT_COLLISION_RULES",
    "EXECUTIONS",
    "OPERATORS",
    "PACKAGED",
    "RECORD_FIELDS",
    "ROBOT_FIELDS",
    "STOP_FIELDS",
    "TOP_LEVEL",
    "TOP_LEVEL_FIELDS",
    "ComponentSpec",
    "Connection",
    "RecordSettings",
    "RobotSignals",
    "Scenario",
    "SignalRef",
    "StopCondition",
    "apply_overrides",
    "load_scenario",
    "parse_scenario",
    "read_scenario_text",
    "read_yaml",
]
