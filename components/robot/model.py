"""HECTOR's leg kinematics read from ``hector.urdf`` with numpy and the standard library only.

No DART import: walknet and tests use this module for forward/inverse kinematics in the body
frame (x forward, y left, z up, origin at the hind leg mounts, metres, radians).

The 18-vectors on every port use :data:`JOINT_NAMES` order: leg-major in :data:`LEG_NAMES`
order, joints alpha (coxa), beta (femur), gamma (tibia) within a leg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

URDF_PATH = Path(__file__).with_name("hector.urdf")
LEG_NAMES: tuple[str, ...] = ("L1", "R1", "L2", "R2", "L3", "R3")
JOINT_SUFFIXES: tuple[str, ...] = ("alpha", "beta", "gamma")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in JOINT_SUFFIXES)
N_JOINTS = len(JOINT_NAMES)

#: Standing foot points relative to each leg's mount, in body axes [m]: ``STANCE_X`` along x
#: (the HECTOR walknet's mid-stance, AEP - step length / 2: front 0.04, middle 0.0, hind -0.08),
#: ``STANCE_WIDTH`` outwards along +-y and ``STANCE_HEIGHT`` below the mount plane.
STANCE_X: tuple[float, ...] = (0.04, 0.04, 0.0, 0.0, -0.08, -0.08)
STANCE_WIDTH = 0.243
STANCE_HEIGHT = 0.20


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_angle_matrices(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about the unit ``axis`` by ``angles`` (...) [rad]."""
    angles = np.asarray(angles, dtype=float)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angles)[..., None, None]
    c = np.cos(angles)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


@dataclass(frozen=True)
class JointModel:
    """One revolute joint: its fixed origin (4x4, child joint frame in the parent link frame),
    unit axis in the joint frame, position limits [rad], effort [N m] and speed [rad/s] limits."""

    name: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    effort: float
    velocity: float


@dataclass(frozen=True)
class LegModel:
    """The fixed kinematic chain body -> coxa -> femur -> tibia of one leg."""

    name: str
    joints: tuple[JointModel, JointModel, JointModel]
    foot: np.ndarray  # foot point (foot sphere centre) in the tibia frame [m]
    foot_radius: float  # [m]

    @property
    def mount(self) -> np.ndarray:
        """Position of the alpha joint in the body frame [m]."""
        return self.joints[0].origin[:3, 3].copy()

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    def forward_kinematics(self, angles: np.ndarray) -> np.ndarray:
        """Foot point in the body frame [m] for joint angles (..., 3) [rad]; returns (..., 3)."""
        angles = np.asarray(angles, dtype=float)
        rotation = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3))
        position = np.zeros(angles.shape[:-1] + (3,))
        for i, joint in enumerate(self.joints):
            position = position + rotation @ joint.origin[:3, 3]
            rotation = (
                rotation @ joint.origin[:3, :3] @ axis_angle_matrices(joint.axis, angles[..., i])
            )
        return position + rotation @ self.foot

    def jacobian(self, angles: np.ndarray, eps: float = 1e-7) -> np.ndarray:
        """d foot / d angles (3, 3) by central differences [m/rad]."""
        angles = np.asarray(angles, dtype=float)
        steps = np.eye(3) * eps
        plus = self.forward_kinematics(angles + steps)
        minus = self.forward_kinematics(angles - steps)
        return ((plus - minus) / (2 * eps)).T

    def inverse_kinematics(
        self, target: np.ndarray, initial: np.ndarray | None = None, tol: float = 1e-10
    ) -> np.ndarray:
        """Joint angles [rad] putting the foot at ``target`` (body frame [m]), by damped Newton
        iterations from ``initial`` (default a standing-like guess), clipped to the limits.
        Raises ``ValueError`` if the target is not reached within 1e-6 m."""
        q = np.array([0.0, 0.0, -1.8]) if initial is None else np.array(initial, dtype=float)
        target = np.asarray(target, dtype=float)
        for _ in range(100):
            error = target - self.forward_kinematics(q)
            if np.linalg.norm(error) < tol:
                break
            jac = self.jacobian(q)
            step = np.linalg.solve(jac.T @ jac + 1e-9 * np.eye(3), jac.T @ error)
            q = np.clip(q + step, self.lower, self.upper)
        miss = float(np.linalg.norm(target - self.forward_kinematics(q)))
        if miss > 1e-6:
            raise ValueError(
                f"leg {self.name}: target {target.tolist()} unreachable ({miss:.3g} m)"
            )
        return q


@dataclass(frozen=True)
class RobotModel:
    """All six legs, in :data:`LEG_NAMES` order."""

    legs: tuple[LegModel, ...]

    def leg(self, name: str) -> LegModel:
        return self.legs[LEG_NAMES.index(name)]

    def forward_kinematics(self, angles18: np.ndarray) -> np.ndarray:
        """Foot points (..., 6, 3) in the body frame [m] from joint angles (..., 18) [rad]."""
        angles18 = np.asarray(angles18, dtype=float)
        per_leg = angles18.reshape(angles18.shape[:-1] + (6, 3))
        return np.stack(
            [leg.forward_kinematics(per_leg[..., i, :]) for i, leg in enumerate(self.legs)], axis=-2
        )

    @property
    def lower(self) -> np.ndarray:
        return np.concatenate([leg.lower for leg in self.legs])

    @property
    def upper(self) -> np.ndarray:
        return np.concatenate([leg.upper for leg in self.legs])

    def standing_foot_targets(
        self, width: float = STANCE_WIDTH, height: float = STANCE_HEIGHT
    ) -> np.ndarray:
        """Standing foot points (6, 3) in the body frame [m]: :data:`STANCE_X` ahead of each
        mount, ``width`` outwards (+y for left legs, -y for right legs) and ``height`` below the
        mount plane."""
        targets = []
        for leg, dx in zip(self.legs, STANCE_X, strict=True):
            side = 1.0 if leg.name[0] == "L" else -1.0
            targets.append(leg.mount + np.array([dx, side * width, -height]))
        return np.array(targets)

    def inverse_kinematics(self, targets: np.ndarray) -> np.ndarray:
        """Joint angles (18,) [rad] for foot points (6, 3) in the body frame [m]."""
        return np.concatenate(
            [leg.inverse_kinematics(targets[i]) for i, leg in enumerate(self.legs)]
        )

    def standing_posture(
        self, width: float = STANCE_WIDTH, height: float = STANCE_HEIGHT
    ) -> np.ndarray:
        """The nominal standing joint angles (18,) [rad] (feet at :meth:`standing_foot_targets`)."""
        return self.inverse_kinematics(self.standing_foot_targets(width, height))


def _vector(text: str | None, default: str = "0 0 0") -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def _origin(element: ET.Element | None) -> np.ndarray:
    transform = np.eye(4)
    if element is None:
        return transform
    xyz = _vector(element.get("xyz"))
    rpy = _vector(element.get("rpy"))
    transform[:3, :3] = rpy_matrix(*rpy)
    transform[:3, 3] = xyz
    return transform


def parse_urdf(path: str | Path = URDF_PATH) -> RobotModel:
    """Read the legs' joint chains and feet from a HECTOR URDF."""
    root = ET.parse(path).getroot()
    joints: dict[str, JointModel] = {}
    for element in root.findall("joint"):
        if element.get("type") != "revolute":
            continue
        limit = element.find("limit")
        axis = _vector(element.find("axis").get("xyz"), "1 0 0")
        joints[element.get("name")] = JointModel(
            name=element.get("name"),
            parent=element.find("parent").get("link"),
            child=element.find("child").get("link"),
            origin=_origin(element.find("origin")),
            axis=axis / np.linalg.norm(axis),
            lower=float(limit.get("lower")),
            upper=float(limit.get("upper")),
            effort=float(limit.get("effort", "inf")),
            velocity=float(limit.get("velocity", "inf")),
        )
    links = {link.get("name"): link for link in root.findall("link")}
    legs = []
    for leg in LEG_NAMES:
        chain = tuple(joints[f"{leg}_{suffix}"] for suffix in JOINT_SUFFIXES)
        for parent, child in zip(chain[:-1], chain[1:], strict=True):
            if child.parent != parent.child:
                raise ValueError(f"{child.name} does not follow {parent.name} in {path}")
        tibia = links[chain[2].child]
        foot = None
        for collision in tibia.findall("collision"):
            sphere = collision.find("geometry/sphere")
            if sphere is not None:
                foot = (_origin(collision.find("origin"))[:3, 3], float(sphere.get("radius")))
        if foot is None:
            raise ValueError(f"{tibia.get('name')} has no foot sphere in {path}")
        legs.append(LegModel(name=leg, joints=chain, foot=foot[0], foot_radius=foot[1]))
    return RobotModel(legs=tuple(legs))


@lru_cache(maxsize=1)
def hector() -> RobotModel:
    """The robot model of the packaged ``hector.urdf`` (cached)."""
    return parse_urdf(URDF_PATH)


def forward_kinematics(leg: str, angles: np.ndarray) -> np.ndarray:
    """Foot point of ``leg`` in the body frame [m] for its joint angles (..., 3) [rad]."""
    return hector().leg(leg).forward_kinematics(angles)


@lru_cache(maxsize=1)
def _standing_posture() -> np.ndarray:
    return hector().standing_posture()


def standing_posture() -> np.ndarray:
    """The nominal standing joint angles (18,) [rad] of the packaged model (worked out once;
    a fresh copy each call)."""
    return _standing_posture().copy()
