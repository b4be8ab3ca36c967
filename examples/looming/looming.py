"""A looming detector with a history of frames, as a hector-cosim block.

An approaching obstacle grows in the view: the EMD nearness summed over the view rises. The
block keeps the mean nearness of the last ``history`` frames and reads the looming rate as
their relative growth per second, ``(m_now - m_first) / (m_first (n - 1) dt)`` [1/s] (0 until
the history is full); above ``threshold`` it turns on the spot (left), otherwise it walks
towards the goal. An example of inputs with a history, not a tuned controller.

Convention: turn rate positive counter-clockwise (to the left), as the walking command's.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np

from components.lens import EquisolidLens
from components.vision.emd import EMDArray
from components.vision.retina import Retina
from components.world import goal_direction
from hector import Causality, Component, ComponentDescription, Variable

P, I, O = Causality.PARAMETER, Causality.INPUT, Causality.OUTPUT


class Looming(Component):
    """Walk to the goal; turn on the spot while the view's mean nearness grows faster than
    ``threshold`` per second over the last ``history`` frames."""

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        return ComponentDescription(
            "looming",
            (
                Variable("history", P, "int64", unit="1", start=10, description="frames kept"),
                Variable("threshold", P, unit="1/s", start=0.5, description="looming to turn"),
                Variable("forward_speed", P, unit="m/s", start=0.2),
                Variable("turn_rate", P, unit="rad/s", start=0.3),
                Variable("image", I, "uint16", (400, 400), start=0, kind="image"),
                Variable(
                    "body_pose", I, shape=(7,), unit="m, 1", start=[0.0] * 6 + [1.0], kind="pose"
                ),
                Variable("command", O, shape=(2,), unit="m/s, rad/s", start=[0.0, 0.0]),
                Variable("looming", O, unit="1/s", start=0.0, description="relative growth"),
            ),
            50_000_000,
            feedthrough=True,
            description="turns away while the view's EMD nearness grows (looming)",
        )

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        return [] if parameters["history"] >= 2 else ["history must be >= 2 frames"]

    def setup(self, parameters, seed, start_ns, world=None):
        self.p = dict(parameters)  # checked by the host
        self.retina = Retina(EquisolidLens())
        self.emd = EMDArray((self.retina.config.n_receptors,) * 2)
        self.means: deque[float] = deque(maxlen=parameters["history"])  # the frame history
        goal = getattr(world, "goal", None)
        self.goal_xy = None if goal is None else tuple(goal.position[:2])

    def looming(self, dt_s: float) -> float:
        """The relative growth per second of the mean nearness over the history [1/s]."""
        if len(self.means) < self.means.maxlen:
            return 0.0
        first, last = self.means[0], self.means[-1]
        return (last - first) / (first * (len(self.means) - 1) * dt_s) if first > 0 else 0.0

    def step(self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]) -> Mapping[str, Any]:
        nearness = self.emd.step(self.retina(inputs["image"]), dt_ns * 1e-9)
        self.means.append(float(nearness.mean()))
        looming = self.looming(dt_ns * 1e-9)
        if looming > self.p["threshold"]:
            command = [0.0, self.p["turn_rate"]]
        else:
            alpha = goal_direction(inputs["body_pose"], self.goal_xy)
            turn = float(np.clip(alpha, -self.p["turn_rate"], self.p["turn_rate"]))
            command = [self.p["forward_speed"], turn]
        return {"command": np.array(command), "looming": np.float64(looming)}
