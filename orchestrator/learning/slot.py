"""The agent's place in the closed loop: a block whose output is the action a learner chose.

:class:`AgentSlot` takes the place of the steering law's output in an in-process run. Its
inputs are the signals the environment observes (connected from their producers, delay 0);
its one output is the action (the replaced connection's target input, e.g. walknet's
``command``), stepped at the period of the block it replaces (the vision block's 50 ms) and
feedthrough: the action chosen from the frame at t is stamped t and reaches its consumer with
the replaced connection's delay, exactly as the steering law's command would.

The slot decides nothing itself. With the in-process pipeline its step at t is deferred until
its consumer asks for the action (one loop delay later); in between, at a tick boundary, the
environment takes the step's inputs as the observation (``InProcessOrchestrator.
settle_inputs``) and puts the agent's action on the slot's :class:`AgentLink`, which the step
then returns. Everything runs on the caller's thread, one tick after the other, so an
episode is as deterministic as ``hector run``.
"""

from __future__ import annotations

import json
import threading
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from components.sdk.protocol import Causality, Component, ComponentDescription, Variable


@dataclass(frozen=True)
class Handed:
    """One step's inputs (by slot input name) at simulated time ``t_ns``: an observation."""

    t_ns: int
    inputs: Mapping[str, np.ndarray]


class AgentLink:
    """What an environment and its slot share: the action the slot's next step returns
    (:attr:`action`; the output's start value before the first) and the inputs of the slot's
    latest step (:attr:`last`: the observation of the latest frame, also after the end)."""

    #: live links by token: the slot finds its link from its ``link`` parameter
    open_links: ClassVar[dict[str, AgentLink]] = {}
    _lock: ClassVar[threading.Lock] = threading.Lock()

    def __init__(self) -> None:
        self.token = uuid.uuid4().hex
        self.action: np.ndarray | None = None
        self.last: Handed | None = None
        with self._lock:
            self.open_links[self.token] = self

    def close(self) -> None:
        with self._lock:
            self.open_links.pop(self.token, None)

    @classmethod
    def find(cls, token: str) -> AgentLink:
        with cls._lock:
            link = cls.open_links.get(token)
        if link is None:
            raise RuntimeError(
                "the agent slot runs only inside a hector.env environment (no link "
                f"{token!r}): make one with hector.env.make_env"
            )
        return link


def port_table(variables: Mapping[str, Variable]) -> str:
    """The slot's ``ports`` parameter: its input ports (by slot input name) as JSON."""
    return json.dumps(
        [
            {
                "name": name,
                "dtype": variable.dtype,
                "shape": list(variable.shape),
                "kind": variable.kind,
                "unit": variable.unit,
                "start": _plain(variable.start),
            }
            for name, variable in variables.items()
        ]
    )


class AgentSlot(Component):
    """A block whose output is the action of an agent outside the loop (:class:`AgentLink`).

    Parameters: ``link`` (the token of its :class:`AgentLink`), ``ports`` (its inputs, JSON:
    name, dtype, shape, kind, unit; :func:`port_table`), ``action`` (its output, the same form
    with one entry), ``period`` [s] (the replaced block's period)."""

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        parameters = parameters or {}
        variables = [
            Variable("link", Causality.PARAMETER, "str", (), "1", "", "the AgentLink's token"),
            Variable("ports", Causality.PARAMETER, "str", (), "1", "[]", "the inputs, JSON"),
            Variable("action", Causality.PARAMETER, "str", (), "1", "[]", "the output, JSON"),
            Variable("period", Causality.PARAMETER, "float64", (), "s", 0.05, "step period"),
        ]
        for port in json.loads(parameters.get("ports", "[]")):
            variables.append(_port(port, Causality.INPUT))
        for port in json.loads(parameters.get("action", "[]")):
            variables.append(_port(port, Causality.OUTPUT))
        period_ns = round(float(parameters.get("period", 0.05)) * 1e9)
        return ComponentDescription(
            "agent",
            tuple(variables),
            period_ns,
            feedthrough=True,
            description="the action of an agent outside the loop (hector.env)",
        )

    def setup(self, parameters, seed, start_ns, world=None):
        self.link = AgentLink.find(parameters["link"])
        (self.output,) = json.loads(parameters["action"])
        self.start = _port(self.output, Causality.OUTPUT).start_array()
        return None

    def step(self, t_ns, dt_ns, inputs):
        self.link.last = Handed(t_ns, inputs)
        action = self.link.action
        return {self.output["name"]: self.start if action is None else action}


def _port(port: Mapping[str, Any], causality: Causality) -> Variable:
    return Variable(
        port["name"],
        causality,
        port["dtype"],
        tuple(port["shape"]),
        port.get("unit", "1"),
        port.get("start"),
        kind=port.get("kind", "tensor"),
    )


def _plain(value: Any) -> Any:
    """A start value as JSON holds it."""
    return value.tolist() if isinstance(value, np.ndarray) else value
