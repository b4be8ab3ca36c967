"""Generate ``hector.urdf``, the HECTOR hexapod for the dynamics component.

Run ``python -m components.robot.make_urdf`` to rewrite the file beside this script.

Frames and conventions (also in the README):

* Body frame: x forward, y left, z up; origin on the body's longitudinal axis at the hind leg
  mounts (the HECTOR geometry file gives the mounts relative to this point).
* Leg ``L``: the coxa (``alpha``) joint frame sits at the mount (x_m, y_m, 0) and is rotated by
  the mount angles read as z-y-z Euler angles, R = Rz(phi) Ry(psi) Rz(chi): yaw phi about the
  body z axis (the leg's outward direction), then psi about the new y axis (psi = -30 deg tilts
  the leg's outward x axis 30 deg upwards and the alpha axis 30 deg inwards, towards the body),
  then chi about the tilted alpha axis (the zero of alpha: +11.5 deg turns L1 forwards, -28.3
  deg turns L3 backwards). With this reading the foot at alpha = 0 lies within ~6 deg of the
  walknet's mid-stance point of every leg. The URDF stores R as the equivalent ``rpy``.
* ``alpha`` turns about the joint frame's z axis, -z on left legs and +z on right legs, so that
  positive alpha is protraction (foot forwards) on every leg and a left/right symmetric
  posture has equal angle vectors on both sides.
* ``beta`` and ``gamma`` turn about the local -y axis, so positive beta lifts the femur and
  positive gamma lifts the tibia relative to the femur; at beta = gamma = 0 the coxa, femur and
  tibia are aligned with the joint frame's x axis.
* Foot point: the tibia tip, (0.30, 0, 0) in the tibia frame, is the centre of the foot sphere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree as ET

import numpy as np

#: Leg order used everywhere (18-vectors: leg-major, joints alpha, beta, gamma).
LEG_NAMES = ("L1", "R1", "L2", "R2", "L3", "R3")

# --- public HECTOR geometry (HECTOR simulator's geometry file) -------------------------------
COXA_LENGTH = 0.03  # [m]
FEMUR_LENGTH = 0.26  # [m]
TIBIA_LENGTH = 0.30  # [m]
COXA_MASS = 0.4  # [kg]
FEMUR_MASS = 0.05  # [kg]
TIBIA_MASS = 0.45  # [kg]
BODY_MASS = 6.4  # [kg]
MOUNT_X = {"1": 0.578, "2": 0.218, "3": 0.0}  # [m]
MOUNT_Y = 0.07  # [m], +y left
PHI_DEG = (80.0, -80.0, 90.0, -90.0, 115.0, -115.0)
PSI_DEG = -30.0
CHI_DEG = (11.5, -11.5, 0.0, 0.0, -28.3, 28.3)

# --- our modelling choices --------------------------------------------------------------------
BODY_LENGTH = 0.94  # [m] collision box along x
BODY_WIDTH = 0.21  # [m] along y
BODY_HEIGHT = 0.08  # [m] along z
BODY_CENTER_X = 0.30  # [m] box centre (and body COM) in the body frame
FOOT_RADIUS = 0.02  # [m]
SEGMENT_RADIUS = 0.015  # [m] femur/tibia collision cylinders
TIBIA_COM = 0.10  # [m] tibia COM from the knee (the drive sits near the knee)

#: Joint limits [rad], maximum torque [N m] and speed [rad/s] written into the URDF.
LIMITS = {
    "alpha": (-1.2, 1.2),
    "beta": (-1.5, 1.5),
    "gamma": (-2.6, 0.5),
}
EFFORT = 30.0
VELOCITY = 10.0


@dataclass(frozen=True)
class Inertia:
    """Principal moments about the COM [kg m^2] (axes of the link frame)."""

    ixx: float
    iyy: float
    izz: float


def box_inertia(m: float, lx: float, ly: float, lz: float) -> Inertia:
    return Inertia(
        m * (ly**2 + lz**2) / 12.0, m * (lx**2 + lz**2) / 12.0, m * (lx**2 + ly**2) / 12.0
    )


def rod_x_inertia(m: float, length: float, radius: float) -> Inertia:
    """Solid cylinder along x."""
    axial = 0.5 * m * radius**2
    transverse = m * (3.0 * radius**2 + length**2) / 12.0
    return Inertia(axial, transverse, transverse)


def mount_rpy(phi: float, psi: float, chi: float) -> tuple[float, float, float]:
    """URDF (roll, pitch, yaw) of R = Rz(phi) Ry(psi) Rz(chi) [rad]."""
    rotation = _rz(phi) @ _ry(psi) @ _rz(chi)
    pitch = math.asin(-rotation[2, 0])
    roll = math.atan2(rotation[2, 1], rotation[2, 2])
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    return roll, pitch, yaw


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _fmt(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


def _inertial(link: ET.Element, mass: float, com: tuple[float, float, float], inertia: Inertia):
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(*com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=_fmt(mass))
    ET.SubElement(
        inertial,
        "inertia",
        ixx=_fmt(inertia.ixx),
        ixy="0",
        ixz="0",
        iyy=_fmt(inertia.iyy),
        iyz="0",
        izz=_fmt(inertia.izz),
    )


def _geometry(parent: ET.Element, kind: str, **attributes: str) -> None:
    geometry = ET.SubElement(parent, "geometry")
    ET.SubElement(geometry, kind, **attributes)


def _shape(
    link: ET.Element,
    name: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float],
    kind: str,
    **attributes: str,
) -> None:
    for tag in ("visual", "collision"):
        element = ET.SubElement(link, tag, name=f"{name}_{tag}")
        ET.SubElement(element, "origin", xyz=_fmt(*xyz), rpy=_fmt(*rpy))
        _geometry(element, kind, **attributes)


def _joint(
    robot: ET.Element,
    name: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float],
    axis: tuple[float, float, float],
    limits: tuple[float, float],
) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type="revolute")
    ET.SubElement(joint, "origin", xyz=_fmt(*xyz), rpy=_fmt(*rpy))
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "axis", xyz=_fmt(*axis))
    ET.SubElement(
        joint,
        "limit",
        lower=_fmt(limits[0]),
        upper=_fmt(limits[1]),
        effort=_fmt(EFFORT),
        velocity=_fmt(VELOCITY),
    )


def build_urdf() -> str:
    """The URDF text of HECTOR."""
    robot = ET.Element("robot", name="hector")
    body = ET.SubElement(robot, "link", name="body")
    _inertial(
        body,
        BODY_MASS,
        (BODY_CENTER_X, 0.0, 0.0),
        box_inertia(BODY_MASS, BODY_LENGTH, BODY_WIDTH, BODY_HEIGHT),
    )
    _shape(
        body,
        "body",
        (BODY_CENTER_X, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        "box",
        size=_fmt(BODY_LENGTH, BODY_WIDTH, BODY_HEIGHT),
    )
    half_pi = math.pi / 2.0
    for i, leg in enumerate(LEG_NAMES):
        side = 1.0 if leg[0] == "L" else -1.0
        mount = (MOUNT_X[leg[1]], side * MOUNT_Y, 0.0)
        rpy = mount_rpy(math.radians(PHI_DEG[i]), math.radians(PSI_DEG), math.radians(CHI_DEG[i]))

        coxa = ET.SubElement(robot, "link", name=f"{leg}_coxa")
        _inertial(
            coxa, COXA_MASS, (COXA_LENGTH / 2, 0, 0), box_inertia(COXA_MASS, 0.06, 0.06, 0.08)
        )
        _shape(
            coxa, f"{leg}_coxa", (COXA_LENGTH / 2, 0, 0), (0, 0, 0), "box", size="0.04 0.05 0.05"
        )

        femur = ET.SubElement(robot, "link", name=f"{leg}_femur")
        _inertial(
            femur,
            FEMUR_MASS,
            (FEMUR_LENGTH / 2, 0, 0),
            rod_x_inertia(FEMUR_MASS, FEMUR_LENGTH, SEGMENT_RADIUS),
        )
        _shape(
            femur,
            f"{leg}_femur",
            (FEMUR_LENGTH / 2, 0, 0),
            (0, half_pi, 0),
            "cylinder",
            radius=_fmt(SEGMENT_RADIUS),
            length=_fmt(FEMUR_LENGTH - 0.02),
        )

        tibia = ET.SubElement(robot, "link", name=f"{leg}_tibia")
        # A rod of the tibia mass would put its COM at mid-length; HECTOR's knee drive sits near
        # the knee, so the COM is shifted there and the inertia taken about that point.
        rod = rod_x_inertia(TIBIA_MASS, TIBIA_LENGTH, SEGMENT_RADIUS)
        _inertial(tibia, TIBIA_MASS, (TIBIA_COM, 0, 0), rod)
        tibia_cyl = TIBIA_LENGTH - FOOT_RADIUS - 0.01 - 0.02
        _shape(
            tibia,
            f"{leg}_tibia",
            (0.02 + tibia_cyl / 2, 0, 0),
            (0, half_pi, 0),
            "cylinder",
            radius=_fmt(SEGMENT_RADIUS),
            length=_fmt(tibia_cyl),
        )
        _shape(
            tibia,
            f"{leg}_foot",
            (TIBIA_LENGTH, 0, 0),
            (0, 0, 0),
            "sphere",
            radius=_fmt(FOOT_RADIUS),
        )

        _joint(
            robot,
            f"{leg}_alpha",
            "body",
            coxa.get("name"),
            mount,
            rpy,
            (0, 0, -side),
            LIMITS["alpha"],
        )
        _joint(
            robot,
            f"{leg}_beta",
            coxa.get("name"),
            femur.get("name"),
            (COXA_LENGTH, 0, 0),
            (0, 0, 0),
            (0, -1, 0),
            LIMITS["beta"],
        )
        _joint(
            robot,
            f"{leg}_gamma",
            femur.get("name"),
            tibia.get("name"),
            (FEMUR_LENGTH, 0, 0),
            (0, 0, 0),
            (0, -1, 0),
            LIMITS["gamma"],
        )
    text = minidom.parseString(ET.tostring(robot)).toprettyxml(indent="  ")
    header = (
        "<!-- HECTOR hexapod, generated by components/robot/make_urdf.py; do not edit by hand.\n"
        "     Body frame: x forward, y left, z up, origin at the hind leg mounts.\n"
        "     <leg>_alpha origin rotation = Rz(phi) Ry(psi) Rz(chi) of the mount angles. -->\n"
    )
    lines = text.splitlines(keepends=True)
    return lines[0] + header + "".join(lines[1:])


URDF_PATH = Path(__file__).with_name("hector.urdf")


def main() -> None:
    URDF_PATH.write_text(build_urdf())
    print(f"wrote {URDF_PATH}")


if __name__ == "__main__":
    main()
