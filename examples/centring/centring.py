"""The optic-flow balance ("centring") strategy of flying insects as a hector-cosim block.

Bees fly through a corridor along its middle by balancing the image motion on their two eyes
(Srinivasan et al. 1991): they turn away from the side whose flow is larger. Here the flow is
the project's EMD nearness (the vision block's front end: retina, then correlation-type EMDs),
and the steering law is one line: turn away from the side with the larger mean nearness, and
towards the goal. The robot walks all the time (no active gaze phases).

Convention: turn rate positive counter-clockwise (to the left), as the walking command's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from components.lens import EquisolidLens
from components.vision.emd import EMDArray
from components.vision.retina import Retina, RetinaConfig
from components.world import goal_direction
from hector import Causality, Component, ComponentDescription, Variable

P, I, O = Causality.PARAMETER, Causality.INPUT, Causality.OUTPUT
PERIOD_NS = 50_000_000  # 20 Hz, one camera frame


class Centring(Component):
    """turn = clip(goal_gain alpha - balance_gain (L - R) / (L + R), +-max_turn_rate), with L and
    R the mean EMD nearness of the left and right halves of the receptor array and alpha the
    goal's direction relative to the heading [rad, + left]."""

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        n = int((parameters or {}).get("n_receptors", 116))
        size = (400, 400)  # the renderer's default fisheye image
        return ComponentDescription(
            "centring",
            (
                Variable(
                    "balance_gain", P, unit="rad/s", start=0.5, description="turn per balance"
                ),
                Variable("goal_gain", P, unit="1/s", start=0.5, description="turn per rad to goal"),
                Variable("max_turn_rate", P, unit="rad/s", start=0.5),
                Variable("forward_speed", P, unit="m/s", start=0.2),
                Variable("n_receptors", P, "int64", unit="1", start=n),
                Variable("image", I, "uint16", size, start=0, kind="image"),
                Variable(
                    "body_pose", I, shape=(7,), unit="m, 1", start=[0.0] * 6 + [1.0], kind="pose"
                ),
                Variable("command", O, shape=(2,), unit="m/s, rad/s", start=[0.0, 0.0]),
                Variable("balance", O, unit="1", start=0.0, description="(L - R) / (L + R)"),
            ),
            PERIOD_NS,
            feedthrough=True,
            description="optic-flow balance (centring) steering on EMD nearness",
        )

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        return [
            f"{name} must be > 0, got {parameters[name]}"
            for name in ("max_turn_rate", "forward_speed", "n_receptors")
            if not parameters[name] > 0
        ]

    def setup(self, parameters, seed, start_ns, world=None):
        self.p = dict(parameters)  # checked by the host
        self.retina = Retina(EquisolidLens(), RetinaConfig(n_receptors=parameters["n_receptors"]))
        self.emd = EMDArray((parameters["n_receptors"],) * 2)
        goal = getattr(world, "goal", None)
        self.goal_xy = None if goal is None else tuple(goal.position[:2])

    def step(self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]) -> Mapping[str, Any]:
        nearness = self.emd.step(self.retina(inputs["image"]), dt_ns * 1e-9)
        half = nearness.shape[1] // 2  # column 0 = left
        left, right = float(nearness[:, :half].mean()), float(nearness[:, half:].mean())
        balance = (left - right) / (left + right) if left + right > 0 else 0.0
        alpha = goal_direction(inputs["body_pose"], self.goal_xy)
        turn = self.p["goal_gain"] * alpha - self.p["balance_gain"] * balance
        limit = self.p["max_turn_rate"]
        command = np.array([self.p["forward_speed"], np.clip(turn, -limit, limit)])
        return {"command": command, "balance": np.float64(balance)}
