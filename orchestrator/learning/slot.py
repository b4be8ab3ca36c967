"""The agent's place in the closed loop: a block whose output is the action a learner chose.

:class:`AgentSlot` takes the place of the steering law's output in an in-process run. Its
inputs are the signals the environment observes (connected from their producers, delay 0);
its one output is the action (the replaced connection's target input, e.g. walknet's
``command``). Each step hands its inputs to the environment's thread through an
:class:`AgentLink` and waits for the action, which becomes the step's output: the lockstep
engine runs on its own thread and is, between two ``env.step`` calls, blocked inside this
block's step. The hand-over is strict (one side runs at a time), so a run is as deterministic
as ``hector run``.

The slot is stepped at the period of the block it replaces (the vision block's 50 ms) and is
feedthrough: the action chosen from the frame at t is stamped t and reaches its consumer with
the replaced connection's delay, exactly as the steering law's command would.
"""

from __future__ import annotations

import json
import queue
import threading
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from components.sdk.protocol import Causality, Component, ComponentDescription, Variable


@dataclass(frozen=True)
class Handed:
    """What the engine's thread hands the environment's: an observation (``inputs`` by slot
    input name, at simulated time ``t_ns``), the episode's end (``result``) or its failure
    (``error``)."""

    t_ns: int = 0
    inputs: Mapping[str, np.ndarray] | None = None
    result: Any = None
    error: BaseException | None = None


class AgentLink:
    """The hand-over between the engine's thread (the slot's step) and the environment's.

    ``ended`` is set once the run's stop rule has decided (or the environment abandons the
    episode): later slot steps (the pipeline finishing the steps it deferred) keep the last
    action without asking, and only their inputs are kept as :attr:`last`."""

    #: live links by token: the slot finds its link from its ``link`` parameter
    open_links: ClassVar[dict[str, AgentLink]] = {}
    _lock: ClassVar[threading.Lock] = threading.Lock()

    def __init__(self) -> None:
        self.token = uuid.uuid4().hex
        self._to_agent: queue.SimpleQueue[Handed] = queue.SimpleQueue()
        self._to_engine: queue.SimpleQueue[np.ndarray] = queue.SimpleQueue()
        self.ended = False
        self.abandoned = False
        self.last: Handed | None = None  # the latest observation the slot saw
        self.action: np.ndarray | None = None  # the latest action given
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

    # ------------------------------------------------------------- the engine's thread
    def ask(self, t_ns: int, inputs: Mapping[str, np.ndarray], start: np.ndarray) -> np.ndarray:
        """The action for the observation ``inputs`` at ``t_ns`` (the slot's step): hand them
        over and wait; after the end, the last action (``start`` before any)."""
        handed = Handed(t_ns, {name: np.array(value) for name, value in inputs.items()})
        self.last = handed
        if self.ended:
            return self.action if self.action is not None else start
        self._to_agent.put(handed)
        return self._to_engine.get()

    def finish(self, result: Any) -> None:
        """The episode ended (``result``: what the episode's thread returns)."""
        self._to_agent.put(Handed(result=result))

    def fail(self, error: BaseException) -> None:
        self._to_agent.put(Handed(error=error))

    # -------------------------------------------------------- the environment's thread
    def answer(self, action: np.ndarray) -> None:
        """Give the action the slot waits for."""
        self.action = action
        self._to_engine.put(action)

    def receive(self) -> Handed:
        """The next observation, or the episode's end or failure."""
        return self._to_agent.get()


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
        return {self.output["name"]: self.link.ask(t_ns, inputs, self.start)}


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
