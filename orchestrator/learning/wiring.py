"""A scenario rewired for an agent: the steering law's output replaced by :class:`AgentSlot`.

:func:`wire_agent` takes a checked scenario and returns it with

* the connection into the action's target input (``walknet.command`` by default: the vision
  block's command, delay 0.05 s) replaced by ``agent.<target input> -> target`` with the same
  delay, where ``agent`` is an :class:`~orchestrator.learning.slot.AgentSlot` stepped at the
  replaced block's period;
* every observed signal connected to one input of the slot (delay 0), and the robot's body
  pose always (the goal's direction and distance);
* for the ``true_nearness`` observation, a second vision block ``truth`` with
  ``nearness_source: true_nearness`` on the same frames (renderer ``distance`` and the camera
  pose added): its ``nearness`` output is the true nearness 1/d on the receptor grid, in the
  EMD map's units (``true_nearness_scale``, ``components/vision/README.md``).

Everything else (world, other blocks, their parameters, stop rules, recording settings) is the
scenario's own, so the vision block still runs and computes its command, only nobody consumes
it unless the agent observes it (``vision.command``: the paper's steering law as a policy).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from components.sdk.problems import Problem, ProblemsError
from components.sdk.protocol import Variable
from orchestrator.learning.slot import AgentSlot, port_table
from orchestrator.scenario import Scenario
from orchestrator.scenario.graph import Plan, check
from orchestrator.scenario.model import Connection, SignalRef
from orchestrator.scenario.reader import parse_scenario

#: the slot's class, as a scenario names it
SLOT_CLASS = f"{AgentSlot.__module__}:{AgentSlot.__name__}"
#: the observations that name a place in the loop rather than a signal
NAMED_OBSERVATIONS = ("nearness", "true_nearness", "image")


@dataclass(frozen=True)
class Wiring:
    """The rewired scenario and what the environment needs to read its slot.

    ``observed``: observation key (a named observation or ``component.output``) -> the slot's
    input that carries it; ``goal_input``: the slot input with the body pose; ``action``: the
    target input's variable (dtype, shape, unit of the action); ``period_ns``: the slot's
    period (one environment step)."""

    scenario: Scenario
    plan: Plan
    slot: str
    observed: dict[str, str]
    goal_input: str
    action: Variable
    target: SignalRef
    period_ns: int


def wire_agent(
    base: Scenario,
    observation: tuple[str, ...],
    signals: tuple[str, ...],
    action_target: str,
    link_token: str,
) -> Wiring:
    """``base`` rewired for an agent (the module's docstring); every problem at once as a
    :class:`ProblemsError` in the environment's words (``observation``, ``signals``,
    ``action_target``)."""
    plan = check(base)
    problems: list[Problem] = []
    target, replaced = _replaced_connection(base, plan, action_target, problems)
    truth = _free_name(base.components, "truth")
    sources = _sources(base, plan, observation, signals, truth, problems)
    body_pose = base.robot.body_pose
    if body_pose is None or base.world is None or base.world.goal is None:
        problems.append(
            Problem(
                "robot.body_pose",
                "an environment needs the robot's body pose and a world with a goal",
                "add robot.body_pose and world.goal (the reward is progress to the goal)",
                base.file,
            )
        )
    if problems:
        raise ProblemsError(problems)
    data = copy.deepcopy(base.data)
    data["seed"] = base.seed
    slot = _free_name(data["components"], "agent")
    connections = [
        entry
        for entry, connection in zip(data["connections"], base.connections, strict=True)
        if connection is not replaced
    ]
    vision = _vision_instance(base)
    if "true_nearness" in observation:
        connections += _add_truth(data, base, vision, truth)
    inputs = {key: _input_name(ref) for key, ref in sources.items()}
    goal_input = _input_name(body_pose)
    wired = {**{inputs[key]: ref for key, ref in sources.items()}, goal_input: body_pose}
    ports = {  # the truth block is the vision block's type
        name: plan.variable(vision if ref.component == truth else ref.component, ref.variable)
        for name, ref in wired.items()
    }
    action = plan.variable(target.component, target.variable)
    period_ns = plan.periods_ns[replaced.source.component]
    data["components"][slot] = {
        "class": SLOT_CLASS,
        "parameters": {
            "link": link_token,
            "ports": port_table(ports),
            "action": port_table({target.variable: action}),
            "period": period_ns / 1e9,
        },
    }
    connections += [{"from": str(ref), "to": f"{slot}.{name}"} for name, ref in wired.items()]
    connections.append(
        {"from": f"{slot}.{target.variable}", "to": str(target), "delay": replaced.delay_ns / 1e9}
    )
    data["connections"] = connections
    scenario = parse_scenario(
        data, file=base.file, base_dir=Path(base.file).parent, text=base.source_text
    )
    return Wiring(
        scenario,
        check(scenario),
        slot,
        inputs,
        goal_input,
        action,
        target,
        period_ns,
    )


def _replaced_connection(
    base: Scenario, plan: Plan, action_target: str, problems: list[Problem]
) -> tuple[SignalRef | None, Connection | None]:
    """The action's target input and the connection into it, or problems."""
    target = _signal(action_target, "action_target", plan, "input", problems)
    replaced = next((c for c in base.connections if target and c.target == target), None)
    if target is not None and replaced is None:
        problems.append(
            Problem(
                "action_target",
                f"no connection drives {action_target} in this scenario",
                "name the input that the steering law's output drives (e.g. walknet.command)",
                base.file,
            )
        )
    return target, replaced


def _sources(
    base: Scenario,
    plan: Plan,
    observation: tuple[str, ...],
    signals: tuple[str, ...],
    truth: str,
    problems: list[Problem],
) -> dict[str, SignalRef]:
    """Observation key -> the output that carries it (``truth``: the true-nearness block)."""
    vision = _vision_instance(base)
    sources: dict[str, SignalRef] = {}
    for name in observation:
        if name not in NAMED_OBSERVATIONS:
            problems.append(
                Problem(
                    "observation",
                    f"unknown observation {name!r}",
                    f"use {', '.join(NAMED_OBSERVATIONS)}; any block output goes in signals",
                    base.file,
                )
            )
        elif vision is None:
            problems.append(
                Problem(
                    "observation",
                    f"{name!r} needs a vision block (component: vision) in the scenario",
                    "observe the blocks' outputs by name instead (signals=[...])",
                    base.file,
                )
            )
        elif name == "nearness":
            sources[name] = SignalRef(vision, "nearness")
        elif name == "true_nearness":
            sources[name] = SignalRef(truth, "nearness")
        elif (image := _source_of(base, SignalRef(vision, "image"))) is not None:
            sources[name] = image
        else:
            problems.append(
                Problem(
                    "observation",
                    f"'image' needs the vision block's image connected ({vision}.image)",
                    "connect a renderer's image to it",
                    base.file,
                )
            )
    for text in signals:
        ref = _signal(text, "signals", plan, "output", problems)
        if ref is not None:
            sources[text] = ref
    return sources


def _signal(
    text: str, field: str, plan: Plan, causality: str, problems: list[Problem]
) -> SignalRef | None:
    """``component.variable`` naming an input or output of a block of ``plan``."""
    component, _, variable = str(text).partition(".")
    description = plan.descriptions.get(component)
    ports = {} if description is None else getattr(description, f"{causality}s")
    if variable in ports:
        return SignalRef(component, variable)
    known = ", ".join(f"{component}.{name}" for name in ports) if ports else ""
    fix = (
        f"{component}'s {causality}s are {known}"
        if known
        else (f"the blocks are {', '.join(plan.descriptions)}")
    )
    problems.append(
        Problem(field, f"{text!r} is no {causality} of a block", fix, plan.scenario.file)
    )
    return None


def _vision_instance(scenario: Scenario) -> str | None:
    """The first instance of the built-in vision block."""
    for name, spec in scenario.components.items():
        if spec.kind == "builtin" and spec.target == "vision":
            return name
    return None


def _source_of(scenario: Scenario, target: SignalRef) -> SignalRef | None:
    for connection in scenario.connections:
        if connection.target == target:
            return connection.source
    return None


def _input_name(ref: SignalRef) -> str:
    return f"{ref.component}__{ref.variable}"


def _free_name(taken, name: str) -> str:
    candidate, number = name, 1
    while candidate in taken:
        number += 1
        candidate = f"{name}{number}"
    return candidate


def _add_truth(data: dict, base: Scenario, vision: str, truth: str) -> list[dict]:
    """A second vision block ``truth`` on the same frames with the true nearness as its map
    (added to ``data``); its connections."""
    image = _source_of(base, SignalRef(vision, "image"))
    body_pose = _source_of(base, SignalRef(vision, "body_pose"))
    camera_pose = image and _source_of(base, SignalRef(image.component, "camera_pose"))
    if image is None or body_pose is None or camera_pose is None:
        raise ProblemsError(
            [
                Problem(
                    "observation",
                    "'true_nearness' needs the vision block's image from a renderer that is "
                    "given the camera pose, and its body pose connected",
                    "connect renderer.image, dynamics.body_pose and renderer.camera_pose",
                    base.file,
                )
            ]
        )
    spec = copy.deepcopy(data["components"][vision])
    spec.setdefault("parameters", {})["nearness_source"] = "true_nearness"
    data["components"][truth] = spec
    return [
        {"from": str(image), "to": f"{truth}.image"},
        {"from": str(body_pose), "to": f"{truth}.body_pose"},
        {"from": f"{image.component}.distance", "to": f"{truth}.distance"},
        {"from": str(camera_pose), "to": f"{truth}.camera_pose"},
    ]
