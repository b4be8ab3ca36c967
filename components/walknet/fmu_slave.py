"""pythonfmu slave of the Walknet controller: the script packaged into ``walknet.fmu``.

FMI 2.0 co-simulation, scalar ports only:

* inputs ``command_forward`` [m/s], ``command_turn`` [rad/s, + = counter-clockwise],
  ``joint_angle_0`` .. ``joint_angle_17`` [rad] (JOINT_NAMES order), ``foot_contact_0`` ..
  ``foot_contact_5`` (Boolean, LEG_NAMES order);
* outputs ``joint_target_0`` .. ``joint_target_17`` [rad], ``swing_0`` .. ``swing_5`` (Boolean);
* parameters: every float parameter of :class:`components.walknet.controller.WalknetParameters`
  (fixed, set before initialisation).

``doStep(t, h)`` is :meth:`components.walknet.component.Walknet.step` with ``t_ns = round(t 1e9)``
and ``dt_ns = round(h 1e9)``: inputs at ``t``, outputs at ``t + h``. Before the first step the
outputs hold the standing posture (what ``setup`` returns).

Built by :func:`components.walknet.fmu.export_fmu`; the FMU carries its own copy of the
``components`` modules it needs (walknet, protocol, robot.model and robot/hector.urdf) in resources/.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real

from components.protocol import resolve_parameters
from components.walknet.component import Walknet
from components.walknet.controller import WalknetParameters

N_JOINTS = 18
N_LEGS = 6


class WalknetFMU(Fmi2Slave):
    """Walknet wrapped as an FMI 2.0 co-simulation slave with scalar variables."""

    author = "hector-cosim"
    description = "Walknet walking controller of the hexapod HECTOR (100 Hz, rules 1-3)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter_values = {
            f.name: float(f.default) for f in dataclasses.fields(WalknetParameters)
        }
        self.command = np.zeros(2)
        self.joint_angles = np.zeros(N_JOINTS)
        self.foot_contacts = np.ones(N_LEGS, dtype=bool)
        self.component = Walknet()
        self.joint_targets = np.zeros(N_JOINTS)
        self.swing = np.zeros(N_LEGS, dtype=bool)
        self._setup()
        self.joint_angles[:] = self.joint_targets

        for name in self.parameter_values:
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    getter=lambda n=name: self.parameter_values[n],
                    setter=lambda v, n=name: self.parameter_values.__setitem__(n, float(v)),
                )
            )
        self.register_variable(
            Real(
                "command_forward",
                causality=Fmi2Causality.input,
                description="forward speed [m/s]",
                getter=lambda: float(self.command[0]),
                setter=lambda v: self.command.__setitem__(0, v),
            )
        )
        self.register_variable(
            Real(
                "command_turn",
                causality=Fmi2Causality.input,
                description="turn rate [rad/s], + = counter-clockwise",
                getter=lambda: float(self.command[1]),
                setter=lambda v: self.command.__setitem__(1, v),
            )
        )
        for i in range(N_JOINTS):
            self.register_variable(
                Real(
                    f"joint_angle_{i}",
                    causality=Fmi2Causality.input,
                    description="measured joint angle [rad]",
                    getter=lambda i=i: float(self.joint_angles[i]),
                    setter=lambda v, i=i: self.joint_angles.__setitem__(i, v),
                )
            )
        for i in range(N_LEGS):
            self.register_variable(
                Boolean(
                    f"foot_contact_{i}",
                    causality=Fmi2Causality.input,
                    variability=Fmi2Variability.discrete,
                    description="ground contact of the foot",
                    getter=lambda i=i: bool(self.foot_contacts[i]),
                    setter=lambda v, i=i: self.foot_contacts.__setitem__(i, bool(v)),
                )
            )
        for i in range(N_JOINTS):
            self.register_variable(
                Real(
                    f"joint_target_{i}",
                    causality=Fmi2Causality.output,
                    initial=Fmi2Initial.exact,
                    description="motor position target [rad]",
                    getter=lambda i=i: float(self.joint_targets[i]),
                )
            )
        for i in range(N_LEGS):
            self.register_variable(
                Boolean(
                    f"swing_{i}",
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.discrete,
                    initial=Fmi2Initial.exact,
                    description="leg in swing",
                    getter=lambda i=i: bool(self.swing[i]),
                )
            )

    def _setup(self) -> None:
        description = Walknet.describe()
        parameters = resolve_parameters(description, self.parameter_values)
        initial = self.component.setup(parameters, 0, 0)
        self.joint_targets = np.array(initial["joint_targets"], dtype=float)
        self.swing = np.array(initial["swing"], dtype=bool)

    def exit_initialization_mode(self):
        self._setup()

    def do_step(self, current_time: float, step_size: float) -> bool:
        inputs = {
            "command": self.command,
            "joint_angles": self.joint_angles,
            "foot_contacts": self.foot_contacts,
        }
        t_ns = round(current_time * 1e9)
        dt_ns = round(step_size * 1e9)
        outputs = self.component.step(t_ns, dt_ns, inputs)
        self.joint_targets = np.asarray(outputs["joint_targets"], dtype=float)
        self.swing = np.asarray(outputs["swing"], dtype=bool)
        return True
