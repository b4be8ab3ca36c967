"""Walknet as a co-simulation FMU: :func:`components.sdk.fmi.export.export_fmu` of
:class:`components.walknet.component.Walknet` (the same as ``hector export-fmu walknet``).

FMI 3.0 (default): inputs ``command`` Float64[2] (forward [m/s], turn [rad/s]),
``joint_angles`` Float64[18], ``foot_contacts`` Boolean[6], ``body_velocity``; outputs
``joint_targets`` Float64[18], ``swing`` Boolean[6]. FMI 2.0: the same, one scalar per element,
``command[1]``, ``command[2]``, ``joint_angles[1]`` .. ``joint_angles[18]`` (JOINT_NAMES order),
... Every parameter of :class:`components.walknet.controller.WalknetParameters` is a fixed FMU
parameter; the DefaultExperiment's stepSize is 0.01 s (100 Hz).
"""

from __future__ import annotations

from pathlib import Path

from components.sdk.fmi.export import DEFAULT_FMI
from components.sdk.fmi.export import export_fmu as export_component

CLASS = "components.walknet.component:Walknet"


def export_fmu(out: str | Path, fmi: int = DEFAULT_FMI) -> Path:
    """Build Walknet as an FMI ``fmi`` co-simulation FMU at ``out`` (a ``.fmu`` file, or a
    folder for ``<out>/walknet.fmu``) and return its path."""
    return export_component(CLASS, out, fmi=fmi, name="walknet")
