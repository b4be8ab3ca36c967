"""The dynamics component: HECTOR in DART (rigid bodies, contacts, serial elastic actuators).

Frames: world frame z up, ground plane z = 0 (see :mod:`components.world`). Body frame: x forward,
y left, z up, origin on the body axis at the hind leg mounts (see ``hector.urdf``). Joint vectors
use :data:`components.robot.model.JOINT_NAMES` order. Time in integer nanoseconds; the
physics runs in fixed substeps of ``physics_step`` inside :meth:`Dynamics.step` (FMI ``doStep``:
the outputs are those at ``t + dt``).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dartpy as dart
import numpy as np

from components.robot import model as rm
from components.sdk.protocol import (
    NS_PER_S,
    Causality,
    Component,
    ComponentDescription,
    Variable,
    coerce,
    seconds_to_ns,
)
from components.world import WALL_NAMES, World

N_LEGS = len(rm.LEG_NAMES)
N_JOINTS = rm.N_JOINTS
WALL_THICKNESS = 0.2  # [m] room walls are boxes this thick, outside the room's inner faces
GROUND_THICKNESS = 1.0  # [m] the ground is a box whose top face is z = 0
DETECTORS = ("fcl", "bullet", "ode")


@dataclass(frozen=True)
class DynamicsConfig:
    """Resolved parameters (SI units)."""

    physics_step_ns: int  # [ns] DART time step
    stiffness: float  # [N m / rad] series spring per joint
    damping: float  # [N m s / rad] joint damping
    torque_limit: float  # [N m] maximum spring torque per joint
    posture_noise: float  # [rad] std of the initial joint posture variation
    camera_offset: np.ndarray  # (3,) [m] camera position in the body frame
    settle_time: float  # [s] settling of the initial posture before t = start
    fixed_base: bool  # weld the body in the air (a robot on a stand) for tests
    gravity: float  # [m/s^2]
    obstacle_friction: float  # Coulomb friction coefficient robot vs obstacles
    collision_detector: str  # DART collision backend
    camera_yaw_smoothing: float  # [s] low-pass time constant of the camera's yaw (0: body yaw)

    @classmethod
    def from_parameters(cls, p: Mapping[str, Any]) -> DynamicsConfig:
        physics_step_ns = seconds_to_ns(p["physics_step"])
        if physics_step_ns <= 0:
            raise ValueError(f"physics_step must be > 0 s, got {p['physics_step']}")
        for name in ("stiffness", "torque_limit"):
            if not p[name] > 0:
                raise ValueError(f"{name} must be > 0, got {p[name]}")
        for name in (
            "damping",
            "posture_noise",
            "settle_time",
            "gravity",
            "obstacle_friction",
            "camera_yaw_smoothing",
        ):
            if not p[name] >= 0:
                raise ValueError(f"{name} must be >= 0, got {p[name]}")
        if p["collision_detector"] not in DETECTORS:
            raise ValueError(
                f"collision_detector must be one of {DETECTORS}, got {p['collision_detector']!r}"
            )
        return cls(
            physics_step_ns=physics_step_ns,
            stiffness=float(p["stiffness"]),
            damping=float(p["damping"]),
            torque_limit=float(p["torque_limit"]),
            posture_noise=float(p["posture_noise"]),
            camera_offset=np.asarray(p["camera_offset"], dtype=float).copy(),
            settle_time=float(p["settle_time"]),
            fixed_base=bool(p["fixed_base"]),
            gravity=float(p["gravity"]),
            obstacle_friction=float(p["obstacle_friction"]),
            collision_detector=str(p["collision_detector"]),
            camera_yaw_smoothing=float(p["camera_yaw_smoothing"]),
        )


# ----------------------------------------------------------------------------- small helpers
def quaternion_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion [qx, qy, qz, qw] (qw >= 0) of a 3x3 rotation matrix."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    quaternion = np.array(q)
    quaternion /= np.linalg.norm(quaternion)
    return -quaternion if quaternion[3] < 0 else quaternion


def yaw_of(rotation: np.ndarray) -> float:
    """Heading [rad] of the frame's x axis projected on the ground plane."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _isometry(rotation: np.ndarray, translation: np.ndarray) -> dart.math.Isometry3:
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = translation
    return dart.math.Isometry3(transform)


def _detector(name: str) -> dart.collision.CollisionDetector:
    if name == "bullet":
        return dart.collision.BulletCollisionDetector()
    if name == "ode":
        return dart.collision.OdeCollisionDetector()
    return dart.collision.FCLCollisionDetector()


# ----------------------------------------------------------------------------- the component
class Dynamics(Component):
    """HECTOR's rigid-body dynamics with DART.

    Each joint is an ideal position motor (the ``joint_targets`` input) behind a series
    spring-damper: tau = k (target - q) - d qdot, with |k (target - q)| <= ``torque_limit``
    (the target is clamped to within ``torque_limit / k`` of the joint angle at the start of each
    step; see README). The spring and damper act through DART's implicit joint springs, so the
    substeps run entirely in C++.
    """

    NAME = "dynamics"
    PARAMETER_CHOICES = {"collision_detector": DETECTORS}

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        try:
            DynamicsConfig.from_parameters(parameters)
        except (ValueError, KeyError) as error:
            return [str(error)]
        return []

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        standing = rm.standing_posture()
        P, I, O = Causality.PARAMETER, Causality.INPUT, Causality.OUTPUT
        variables = (
            Variable("physics_step", P, "float64", (), "s", 0.002, "DART time step (substep)"),
            Variable("stiffness", P, "float64", (), "N.m/rad", 300.0, "series spring per joint"),
            Variable("damping", P, "float64", (), "N.m.s/rad", 4.0, "joint damping"),
            Variable("torque_limit", P, "float64", (), "N.m", 60.0, "maximum spring torque"),
            Variable(
                "posture_noise", P, "float64", (), "rad", 0.02,
                "std of the seeded variation of the initial joint posture",
            ),
            Variable(
                "camera_offset", P, "float64", (3,), "m", [0.65, 0.0, 0.19],
                "camera position in the body frame (x forward, y left, z up)",
            ),
            Variable(
                "settle_time", P, "float64", (), "s", 1.0,
                "physics run before the start time so the robot starts at rest",
            ),
            Variable(
                "fixed_base", P, "bool", (), "1", False,
                "weld the body in the air (robot on a stand), for tests and controller checks",
            ),
            Variable("gravity", P, "float64", (), "m/s2", 9.81, "gravitational acceleration"),
            Variable(
                "obstacle_friction", P, "float64", (), "1", 0.5,
                "Coulomb friction robot vs walls, cylinders and meshes",
            ),
            Variable(
                "collision_detector", P, "str", (), "1", "fcl",
                f"DART collision backend, one of {', '.join(DETECTORS)}",
            ),
            Variable(
                "camera_yaw_smoothing", P, "float64", (), "s", 0.0,
                "time constant of a first-order low-pass on the camera's yaw: 0 = the body's "
                "yaw, as in the paper (roll and pitch compensated, yaw not); > 0 = a yaw "
                "stabiliser that takes out the stride-coupled yaw (a diagnostic option)",
            ),
            Variable(
                "joint_targets", I, "float64", (N_JOINTS,), "rad", standing.tolist(),
                "motor positions (spring rest angles), JOINT_NAMES order",
            ),
            Variable(
                "body_pose", O, "float64", (7,), "m", None,
                "body frame in the world: x, y, z, qx, qy, qz, qw", kind="pose",
            ),
            Variable(
                "body_velocity", O, "float64", (6,), "m/s", None,
                "body origin velocity vx, vy, vz [m/s] and angular velocity wx, wy, wz [rad/s], "
                "world frame",
            ),
            Variable("joint_angles", O, "float64", (N_JOINTS,), "rad", None, "joint angles"),
            Variable(
                "joint_velocities", O, "float64", (N_JOINTS,), "rad/s", None, "joint speeds"
            ),
            Variable(
                "foot_contacts", O, "bool", (N_LEGS,), "1", None,
                "foot sphere touches the ground, LEG_NAMES order",
            ),
            Variable(
                "foot_forces", O, "float64", (N_LEGS,), "N", None,
                "normal ground contact force per foot, LEG_NAMES order",
            ),
            Variable(
                "camera_pose", O, "float64", (7,), "m", None,
                "camera frame (x = optical axis forward, y left, z up), head-stabilised: "
                "level, yaw = body yaw", kind="pose",
            ),
            Variable(
                "collision", O, "bool", (), "1", None,
                "a robot link touches an obstacle (walls, cylinders, meshes; not the ground) "
                "at the end of the step",
            ),
            Variable(
                "collision_obstacle", O, "int32", (), "1", None,
                "index into world.obstacle_names() of the obstacle touched, -1 if none",
            ),
            Variable(
                "obstacle_overlap", O, "float64", (), "m", None,
                "deepest penetration of a robot link into an obstacle at the end of the step, "
                "0 if none: the physics' contacts (world.obstacles: physical) or, with "
                "world.obstacles: rendered, the same shapes checked without a physical effect",
            ),
            Variable(
                "overlap_obstacle", O, "int32", (), "1", None,
                "index into world.obstacle_names() of the obstacle overlapped deepest, -1 if none",
            ),
        )  # fmt: skip
        return ComponentDescription(
            name=cls.NAME,
            variables=variables,
            period_ns=10_000_000,
            feedthrough=False,
            description="HECTOR hexapod rigid-body dynamics (DART) with serial elastic actuators",
        )

    # --------------------------------------------------------------------------- life cycle
    def __init__(self) -> None:
        self.config: DynamicsConfig | None = None
        self.world: dart.simulation.World | None = None
        self.robot: dart.dynamics.Skeleton | None = None
        self.t_ns = 0
        self.obstacle_names: list[str] = []

    def setup(
        self,
        parameters: Mapping[str, Any],
        seed: int,
        start_ns: int,
        world: World | None = None,
    ) -> Mapping[str, Any]:
        description = self.describe(parameters)
        config = DynamicsConfig.from_parameters(parameters)  # checked by the host
        self.config = config
        self.scene = world if world is not None else World()
        self.obstacle_names = self.scene.obstacle_names()
        self.model = rm.hector()
        self.t_ns = int(start_ns)
        self.targets = np.asarray(description.inputs["joint_targets"].start, dtype=float)
        self.lower, self.upper = self.model.lower, self.model.upper

        self.world = dart.simulation.World()
        self._environment = None
        self._roles: dict[Any, tuple[str, int]] = {}
        self.world.setGravity([0.0, 0.0, -config.gravity])
        self.world.setTimeStep(config.physics_step_ns / NS_PER_S)
        self.world.getConstraintSolver().setCollisionDetector(_detector(config.collision_detector))
        self._build_robot()
        self._build_ground()
        self._overlap_check = None
        if self.scene.physical_obstacles:
            self._build_obstacles(self._environment_body())
        else:
            self._build_rendered_obstacles()

        rng = np.random.default_rng(int(seed) & 0xFFFF_FFFF_FFFF_FFFF)  # any int64 seed
        initial = self.targets + rng.normal(0.0, config.posture_noise, N_JOINTS)
        initial = np.clip(initial, self.lower, self.upper)
        self.initial_posture = initial
        self._place_robot(initial)
        self._apply_targets(initial)
        for _ in range(round(config.settle_time * NS_PER_S / config.physics_step_ns)):
            self.world.step()
        self._camera_yaw: float | None = None  # the smoothed yaw, set by the first output
        return self._outputs(0)

    def step(self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]) -> dict[str, Any]:
        if self.world is None or self.config is None:
            raise RuntimeError("dynamics: step() before setup()")
        if dt_ns <= 0 or dt_ns % self.config.physics_step_ns:
            raise ValueError(
                f"dynamics: dt = {dt_ns} ns is not a positive multiple of physics_step = "
                f"{self.config.physics_step_ns} ns"
            )
        if t_ns != self.t_ns:
            raise ValueError(f"dynamics: step at t = {t_ns} ns but the model is at {self.t_ns} ns")
        if "joint_targets" in inputs:
            targets = coerce(inputs["joint_targets"], "float64", (N_JOINTS,), "joint_targets")
            if not np.all(np.isfinite(targets)):
                raise ValueError("dynamics: joint_targets contains NaN or inf")
            self.targets = np.array(targets, dtype=float)
        self._apply_targets(self.targets)
        for _ in range(dt_ns // self.config.physics_step_ns):
            self.world.step()
        self.t_ns += dt_ns
        return self._outputs(dt_ns)

    def terminate(self) -> None:
        self.world = None
        self.robot = None

    # --------------------------------------------------------------------------- building
    def _build_robot(self) -> None:
        config = self.config
        loader = dart.utils.DartLoader()
        if config.fixed_base:
            options = loader.getOptions()
            options.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED
            loader.setOptions(options)
        robot = loader.parseSkeleton(str(rm.URDF_PATH.resolve()))
        if robot is None:
            raise RuntimeError(f"dynamics: DART could not load {rm.URDF_PATH}")
        self.robot = robot
        self.dof_index = np.array(
            [robot.getDof(name).getIndexInSkeleton() for name in rm.JOINT_NAMES]
        )
        self.joints = [robot.getJoint(name) for name in rm.JOINT_NAMES]
        for joint in self.joints:
            joint.setSpringStiffness(0, config.stiffness)
            joint.setDampingCoefficient(0, config.damping)
            joint.setLimitEnforcement(True)
        self.body = robot.getBodyNode("body")
        self.robot_shape_names: set[str] = set()
        self.foot_names = {f"{leg}_foot_collision": i for i, leg in enumerate(rm.LEG_NAMES)}
        for b in range(robot.getNumBodyNodes()):
            for node in robot.getBodyNode(b).getShapeNodes():
                if node.hasCollisionAspect():
                    self.robot_shape_names.add(node.getName())
                    # DART uses the smaller of the two coefficients: let the ground's and the
                    # obstacles' values decide.
                    node.getDynamicsAspect().setFrictionCoeff(1e3)
        self.world.addSkeleton(robot)

    def _environment_body(self) -> dart.dynamics.BodyNode:
        """The one static body holding the ground and every obstacle shape: DART skips
        collision checks between shapes of one body, so static pairs (a cylinder standing on the
        ground) cost nothing."""
        if getattr(self, "_environment", None) is None:
            skeleton = dart.dynamics.Skeleton("environment")
            _, body = skeleton.createWeldJointAndBodyNodePair()
            body.setName("environment")
            self.world.addSkeleton(skeleton)
            self._environment = body
        return self._environment

    def _add_shape(
        self,
        body: dart.dynamics.BodyNode,
        shape: dart.dynamics.Shape,
        name: str,
        transform: dart.math.Isometry3,
        friction: float,
    ) -> None:
        node = body.createShapeNode(shape)
        node.setName(name)
        node.setRelativeTransform(transform)
        node.createCollisionAspect()
        node.createDynamicsAspect()
        node.getDynamicsAspect().setFrictionCoeff(friction)

    def _build_ground(self) -> None:
        scene = self.scene
        if scene.room is not None:
            cx, cy = scene.room.center
            size = max(scene.room.size[0], scene.room.size[1]) + 10.0
        else:
            cx, cy = scene.start.position
            size = 200.0
        body = self._environment_body()
        self._add_shape(
            body,
            dart.dynamics.BoxShape([size, size, GROUND_THICKNESS]),
            "ground",
            _isometry(np.eye(3), np.array([cx, cy, -GROUND_THICKNESS / 2])),
            scene.ground_friction,
        )

    def _build_rendered_obstacles(self) -> None:
        """``world.obstacles: rendered``: the obstacle shapes on a body outside the simulated
        world (nothing collides with them), and two collision groups, robot and obstacles,
        that :meth:`_rendered_overlaps` checks against each other after a step."""
        skeleton = dart.dynamics.Skeleton("rendered_obstacles")
        _, body = skeleton.createWeldJointAndBodyNodePair()
        body.setName("rendered_obstacles")
        self._rendered_skeleton = skeleton  # keeps the shapes alive
        self._build_obstacles(body)
        detector = self.world.getConstraintSolver().getCollisionDetector()
        robot_group = detector.createCollisionGroup()
        robot_group.addShapeFramesOf(self.robot)
        obstacle_group = detector.createCollisionGroup()
        obstacle_group.addShapeFramesOf(body)
        option = dart.collision.CollisionOption(True, 1000)
        self._overlap_check = (
            robot_group,
            obstacle_group,
            option,
            dart.collision.CollisionResult(),
        )

    def _rendered_overlaps(self) -> list[tuple[float, int]]:
        """(depth [m], obstacle index) of every contact of a robot shape with a rendered-only
        obstacle now."""
        robot_group, obstacle_group, option, result = self._overlap_check
        result.clear()
        robot_group.collide(obstacle_group, option, result)
        overlaps = []
        for contact in result.getContacts():
            role1 = self._role(contact.collisionObject1)
            other = self._role(contact.collisionObject2) if role1[0] in ("foot", "robot") else role1
            if other[0] == "obstacle":
                overlaps.append((_overlap_depth(contact), other[1]))
        return overlaps

    def _build_obstacles(self, body: dart.dynamics.BodyNode) -> None:
        """Static collision shapes on ``body``, named ``obstacle:<index into
        world.obstacle_names()>:<shape>``: on the environment body (physical obstacles) or on
        one outside the simulated world (rendered-only, for the overlap check)."""
        scene = self.scene
        friction = self.config.obstacle_friction
        index = {name: i for i, name in enumerate(self.obstacle_names)}
        self.obstacle_shape_index: dict[str, int] = {}

        def add(shape, obstacle: str, transform) -> None:
            shape_name = f"obstacle:{index[obstacle]}:{len(self.obstacle_shape_index)}"
            self._add_shape(body, shape, shape_name, transform, friction)
            self.obstacle_shape_index[shape_name] = index[obstacle]

        for cylinder in scene.cylinders:
            add(
                dart.dynamics.CylinderShape(cylinder.radius, cylinder.height),
                cylinder.name,
                _isometry(np.eye(3), np.array([*cylinder.center, cylinder.height / 2])),
            )
        for mesh in scene.meshes:
            add(
                _load_mesh_shape(mesh.path, mesh.scale),
                mesh.name,
                _isometry(_rot_z(mesh.yaw), np.asarray(mesh.position, dtype=float)),
            )
        if scene.room is not None:
            lx, ly, lz = scene.room.size
            cx, cy = scene.room.center
            t = WALL_THICKNESS
            walls = {
                "wall_+x": ([t, ly + 2 * t, lz], [cx + lx / 2 + t / 2, cy]),
                "wall_-x": ([t, ly + 2 * t, lz], [cx - lx / 2 - t / 2, cy]),
                "wall_+y": ([lx + 2 * t, t, lz], [cx, cy + ly / 2 + t / 2]),
                "wall_-y": ([lx + 2 * t, t, lz], [cx, cy - ly / 2 - t / 2]),
            }
            for name in WALL_NAMES:
                size, (x, y) = walls[name]
                add(
                    dart.dynamics.BoxShape(size),
                    name,
                    _isometry(np.eye(3), np.array([x, y, lz / 2])),
                )

    def _place_robot(self, posture: np.ndarray) -> None:
        """Body level at the start pose, lowest foot 1 mm above the ground, at rest."""
        config = self.config
        feet = self.model.forward_kinematics(posture)
        foot_radius = self.model.legs[0].foot_radius
        lift = 0.3 if config.fixed_base else 0.0
        height = -float(feet[:, 2].min()) + foot_radius + 0.001 + lift
        start = self.scene.start
        transform = _isometry(_rot_z(start.yaw), np.array([*start.position, height]))
        positions = np.zeros(self.robot.getNumDofs())
        if config.fixed_base:
            self.robot.getRootJoint().setTransformFromParentBodyNode(transform)
        else:
            positions[:6] = dart.dynamics.FreeJoint.convertToPositions(transform)
        positions[self.dof_index] = posture
        self.robot.setPositions(positions)
        self.robot.setVelocities(np.zeros(self.robot.getNumDofs()))

    # --------------------------------------------------------------------------- actuation
    def _apply_targets(self, targets: np.ndarray) -> None:
        """Set the spring rest angles: the targets, clipped to the joint limits and to within
        ``torque_limit / stiffness`` of the current joint angles."""
        config = self.config
        q = self.robot.getPositions()[self.dof_index]
        reach = config.torque_limit / config.stiffness
        rest = np.clip(np.clip(targets, self.lower, self.upper), q - reach, q + reach)
        for joint, value in zip(self.joints, rest, strict=True):
            joint.setRestPosition(0, float(value))
        self.rest = rest

    # --------------------------------------------------------------------------- outputs
    def _role(self, collision_object: dart.collision.CollisionObject) -> tuple[str, int]:
        """What a collision object is: ("foot", leg), ("robot", -1), ("ground", -1),
        ("obstacle", index into world.obstacle_names()) or ("other", -1). Cached per object
        (pybind11 hands out the same Python wrapper for a live C++ object)."""
        role = self._roles.get(collision_object)
        if role is None:
            name = collision_object.getShapeFrame().getName()
            if name in self.foot_names:
                role = ("foot", self.foot_names[name])
            elif name in self.robot_shape_names:
                role = ("robot", -1)
            elif name == "ground":
                role = ("ground", -1)
            elif name in self.obstacle_shape_index:
                role = ("obstacle", self.obstacle_shape_index[name])
            else:
                role = ("other", -1)
            self._roles[collision_object] = role
        return role

    def _smoothed_camera_yaw(self, body_yaw: float, dt_ns: int) -> float:
        """The camera's yaw [rad]: the body's, or with ``camera_yaw_smoothing`` = tau > 0 the
        body's through a first-order low-pass (exact for a held input over the step, on the
        unwrapped angle: ``yaw += (1 - exp(-dt / tau)) * wrap(body_yaw - yaw)``)."""
        tau = self.config.camera_yaw_smoothing
        if tau <= 0.0 or self._camera_yaw is None:
            self._camera_yaw = body_yaw
            return body_yaw
        gain = 1.0 - math.exp(-dt_ns / NS_PER_S / tau)
        error = math.remainder(body_yaw - self._camera_yaw, 2.0 * math.pi)
        self._camera_yaw = math.remainder(self._camera_yaw + gain * error, 2.0 * math.pi)
        return self._camera_yaw

    def _outputs(self, dt_ns: int) -> dict[str, Any]:
        """Every output from the state after the last physics substep (contacts and forces are
        those of the last substep's collision result)."""
        config = self.config
        robot = self.robot
        positions = robot.getPositions()
        velocities = robot.getVelocities()
        transform = self.body.getWorldTransform().matrix()
        rotation, position = transform[:3, :3], transform[:3, 3]
        body_velocity = np.concatenate(
            [self.body.getLinearVelocity(), self.body.getAngularVelocity()]
        )
        camera_position = position + rotation @ config.camera_offset
        camera_yaw = self._smoothed_camera_yaw(yaw_of(rotation), dt_ns)
        camera_quaternion = np.array(
            [0.0, 0.0, math.sin(camera_yaw / 2.0), math.cos(camera_yaw / 2.0)]
        )

        foot_contacts = np.zeros(N_LEGS, dtype=bool)
        foot_forces = np.zeros(N_LEGS)
        obstacle = -1
        overlaps: list[tuple[float, int]] = []  # (depth [m], obstacle index) per contact
        for contact in self.world.getLastCollisionResult().getContacts():
            role1 = self._role(contact.collisionObject1)
            role2 = self._role(contact.collisionObject2)
            for own, other in ((role1, role2), (role2, role1)):
                if own[0] == "foot" and other[0] == "ground":
                    foot_contacts[own[1]] = True
                    foot_forces[own[1]] += abs(float(np.dot(contact.force, contact.normal)))
                elif own[0] in ("foot", "robot") and other[0] == "obstacle":
                    if obstacle < 0:
                        obstacle = other[1]
                    overlaps.append((_overlap_depth(contact), other[1]))
        if self._overlap_check is not None:
            overlaps += self._rendered_overlaps()
        # the deepest; of equal depths the first reported
        overlap, overlapped = max(overlaps, key=lambda pair: pair[0], default=(0.0, -1))
        return {
            "body_pose": np.concatenate([position, quaternion_from_matrix(rotation)]),
            "body_velocity": body_velocity,
            "joint_angles": positions[self.dof_index].copy(),
            "joint_velocities": velocities[self.dof_index].copy(),
            "foot_contacts": foot_contacts,
            "foot_forces": foot_forces,
            "camera_pose": np.concatenate([camera_position, camera_quaternion]),
            "collision": np.bool_(obstacle >= 0),
            "collision_obstacle": np.int32(obstacle),
            "obstacle_overlap": np.float64(overlap),
            "overlap_obstacle": np.int32(overlapped),
        }


def _overlap_depth(contact: dart.collision.Contact) -> float:
    """How deep [m] a contact's shapes overlap, as the detector reports it; a touch (depth 0)
    counts as 1e-9 m, so that any contact shows as an overlap."""
    return max(float(contact.penetrationDepth), 1e-9)


def _load_mesh_shape(path: str, scale: float) -> dart.dynamics.MeshShape:
    """A DART mesh shape from a mesh file (loaded through DART's URDF loader and assimp; formats
    assimp cannot read are converted to OBJ with trimesh first)."""
    source = Path(path)
    if source.suffix.lower() not in (".obj", ".stl", ".ply", ".dae", ".glb", ".gltf", ".off"):
        import trimesh

        converted = Path(tempfile.mkdtemp(prefix="hector_mesh_")) / (source.stem + ".obj")
        trimesh.load(path, force="mesh").export(converted)
        source = converted
    urdf = (
        '<robot name="mesh"><link name="mesh"><collision><geometry>'
        f'<mesh filename="{source.resolve().as_uri()}" scale="{scale} {scale} {scale}"/>'
        "</geometry></collision></link></robot>"
    )
    loader = dart.utils.DartLoader()
    skeleton = loader.parseSkeletonString(urdf, dart.common.Uri(source.resolve().as_uri()))
    if skeleton is None:
        raise ValueError(f"dynamics: DART could not load the mesh {path}")
    shape = skeleton.getBodyNode(0).getShapeNode(0).getShape()
    return shape
