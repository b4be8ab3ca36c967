"""The Walknet co-simulation component: HECTOR's decentralised walking controller at 100 Hz.

Ports (all in the canonical 18-joint order of :data:`components.robot.model.JOINT_NAMES`,
legs L1 R1 L2 R2 L3 R3):

* input ``command`` float64 (2,) = [forward speed m/s, turn rate rad/s, + = counter-clockwise],
  the velocity of the body at the twist reference point (parameter ``twist_reference_x``);
* input ``joint_angles`` float64 (18,) [rad], measured;
* input ``foot_contacts`` bool (6,), ground contact per foot;
* output ``joint_targets`` float64 (18,) [rad], motor position targets;
* output ``swing`` bool (6,), true while a leg is in its swing phase.

The logic is in :mod:`components.walknet.controller`; see its docstring for the rules and frames.
No transport imports here: the runner (``python -m components.walknet``) serves this class.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from components.robot import model as robot_model
from components.sdk.protocol import Causality, Component, ComponentDescription, Variable
from components.walknet.controller import WalknetController, WalknetParameters

PERIOD_NS = 10_000_000  # 100 Hz, the HECTOR Walknet rate
PARAM, IN, OUT = Causality.PARAMETER, Causality.INPUT, Causality.OUTPUT


def parameter_variables() -> tuple[Variable, ...]:
    """One float64 parameter per :class:`WalknetParameters` field, plus the robot description."""
    variables = [
        Variable(
            f.name,
            PARAM,
            unit=f.metadata["unit"],
            start=f.default,
            description=f.metadata["description"],
        )
        for f in dataclasses.fields(WalknetParameters)
    ]
    variables.append(
        Variable(
            "robot_description",
            PARAM,
            dtype="str",
            start="",
            description="URDF of the robot (empty: the packaged components/robot/hector.urdf)",
        )
    )
    return tuple(variables)


def controller_parameters(parameters: Mapping[str, Any]) -> WalknetParameters:
    """The controller's parameters from the component's (every one but the robot's URDF)."""
    return WalknetParameters.from_mapping(
        {name: value for name, value in parameters.items() if name != "robot_description"}
    )


def load_model(path: str) -> robot_model.RobotModel:
    """The robot model from ``path`` (empty: the packaged URDF, cached)."""
    return robot_model.parse_urdf(path) if path else robot_model.hector()


class Walknet(Component):
    """Walknet (Cruse, Schilling) for HECTOR as a co-simulation component; no feedthrough."""

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        try:
            controller_parameters(parameters).validate()
        except ValueError as error:
            return str(error).split("; ")
        return []

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        standing = robot_model.standing_posture()
        variables = parameter_variables() + (
            Variable(
                "command",
                IN,
                shape=(2,),
                unit="m/s, rad/s",
                start=[0.0, 0.0],
                description="[forward speed, turn rate (+ = counter-clockwise)] of the body",
            ),
            Variable(
                "joint_angles",
                IN,
                shape=(18,),
                unit="rad",
                start=standing.tolist(),
                description="measured joint angles, JOINT_NAMES order",
            ),
            Variable(
                "foot_contacts",
                IN,
                dtype="bool",
                shape=(6,),
                start=[True] * 6,
                description="ground contact per foot, LEG_NAMES order",
            ),
            Variable(
                "body_velocity",
                IN,
                shape=(6,),
                unit="m/s, rad/s",
                start=[math.nan] * 6,
                description="optional IMU: body linear [m/s] and angular [rad/s] velocity in the "
                "world frame; only the yaw rate (index 5) is used, for the heading hold; NaN "
                "(unconnected) = open loop",
            ),
            Variable(
                "joint_targets",
                OUT,
                shape=(18,),
                unit="rad",
                start=standing.tolist(),
                description="motor position targets, JOINT_NAMES order",
            ),
            Variable(
                "swing",
                OUT,
                dtype="bool",
                shape=(6,),
                start=[False] * 6,
                description="true while the leg is in swing, LEG_NAMES order",
            ),
        )
        return ComponentDescription(
            "walknet",
            variables,
            PERIOD_NS,
            feedthrough=False,
            description="Walknet walking controller of HECTOR (swing/stance + rules 1-3)",
        )

    def setup(
        self,
        parameters: Mapping[str, Any],
        seed: int,
        start_ns: int,
        world: Any = None,
    ) -> Mapping[str, Any] | None:
        self.parameters = controller_parameters(parameters)  # checked by the host
        self.model = load_model(parameters["robot_description"])
        self.controller = WalknetController(self.parameters, self.model)
        self._command = np.zeros(2)
        self._angles = self.controller.standing_targets()
        self._contacts = np.ones(6, dtype=bool)
        return {"joint_targets": self.controller.standing_targets(), "swing": np.zeros(6, bool)}

    def step(self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]) -> Mapping[str, Any]:
        command = inputs.get("command", self._command)
        angles = inputs.get("joint_angles", self._angles)
        contacts = inputs.get("foot_contacts", self._contacts)
        velocity = inputs.get("body_velocity")
        yaw_rate = math.nan if velocity is None else float(velocity[5])
        targets, swing = self.controller.step(dt_ns * 1e-9, command, angles, contacts, yaw_rate)
        return {"joint_targets": targets, "swing": swing}
