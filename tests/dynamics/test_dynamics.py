"""The dynamics component with real DART physics, in-process."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.dynamics.component import Dynamics, quaternion_from_matrix
from components.robot import model as rm
from components.sdk.protocol import Causality, resolve_parameters, set_up
from components.world import Cylinder, Mesh, Pose2D, Room, World

pytest.importorskip("dartpy")

DT = 10_000_000  # 10 ms, the component's period
STANDING = rm.standing_posture()


def make(parameters=None, seed=0, world=None) -> tuple[Dynamics, dict]:
    dynamics = Dynamics()
    out = set_up(dynamics, parameters or {}, seed, 0, world)
    return dynamics, dict(out)


def run(dynamics: Dynamics, n: int, targets=None, t0: int = 0, dt: int = DT):
    """Step n times with constant (or per-step callable) targets; return the list of outputs."""
    outputs = []
    t = t0
    for i in range(n):
        value = targets(i) if callable(targets) else targets
        inputs = {} if value is None else {"joint_targets": value}
        outputs.append(dynamics.step(t, dt, inputs))
        t += dt
    return outputs


def rpy_from_quaternion(q: np.ndarray) -> tuple[float, float, float]:
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def test_description_is_consistent() -> None:
    description = Dynamics.describe()
    assert description.period_ns == 10_000_000 and description.feedthrough is False
    assert set(description.inputs) == {"joint_targets"}
    assert set(description.outputs) == {
        "body_pose",
        "body_velocity",
        "joint_angles",
        "joint_velocities",
        "foot_contacts",
        "foot_forces",
        "camera_pose",
        "collision",
        "collision_obstacle",
        "obstacle_overlap",
        "overlap_obstacle",
    }
    assert description.outputs["camera_pose"].kind == "pose"
    np.testing.assert_allclose(description.inputs["joint_targets"].start_array(), STANDING)
    params = resolve_parameters(description, {})
    assert params["physics_step"] == 0.002
    for variable in description.variables:
        if variable.causality is not Causality.PARAMETER:
            assert variable.unit


def test_standing_is_stable_for_10_s() -> None:
    """Six feet on the ground carrying the weight; height within 1 cm, no drift, camera ~0.4 m."""
    world = World(start=Pose2D((1.0, -2.0), 0.3))
    dynamics, initial = make(world=world)
    outputs = run(dynamics, 1000)  # 10 s
    z = np.array([o["body_pose"][2] for o in outputs])
    xy = np.array([o["body_pose"][:2] for o in outputs])
    # Body ~0.2 m above the ground (mount plane 0.2 m above the foot centres, 0.02 m foot radius).
    assert 0.19 < z.mean() < 0.23
    assert z.max() - z.min() < 0.01
    assert abs(z[-1] - z[100]) < 1e-3  # no sinking after the first second
    assert np.max(np.linalg.norm(xy - initial["body_pose"][:2], axis=1)) < 0.01
    np.testing.assert_allclose(initial["body_pose"][:2], (1.0, -2.0), atol=0.01)
    last = outputs[-1]
    assert last["foot_contacts"].all()
    total_mass = sum(
        dynamics.robot.getBodyNode(i).getMass() for i in range(dynamics.robot.getNumBodyNodes())
    )
    assert total_mass == pytest.approx(11.8, abs=1e-9)
    assert last["foot_forces"].sum() == pytest.approx(total_mass * 9.81, rel=0.01)
    assert np.all(last["foot_forces"] > 5.0)  # every foot carries weight
    assert np.linalg.norm(last["body_velocity"]) < 1e-3
    assert last["collision"] == np.False_ and last["collision_obstacle"] == -1
    assert 0.38 < last["camera_pose"][2] < 0.42
    np.testing.assert_allclose(last["joint_angles"], STANDING, atol=0.05)


def test_joint_step_response_matches_second_order_model() -> None:
    """Robot on a stand, no gravity: a 0.1 rad step of R2_alpha follows
    I q'' = k (target - q) - (d + k h) q' with I the joint-space inertia from DART's mass matrix
    and k h the implicit spring's numerical damping (h = physics step)."""
    dynamics, initial = make(
        {
            "fixed_base": True,
            "gravity": 0.0,
            "posture_noise": 0.0,
            "settle_time": 0.0,
            "physics_step": 0.001,  # 1 ms samples resolve the ~50 ms peak time to 2 %
        }
    )
    j = rm.JOINT_NAMES.index("R2_alpha")
    index = dynamics.dof_index[j]
    inertia = dynamics.robot.getMassMatrix()[index, index]
    k = Dynamics.describe().parameters["stiffness"].start
    d = Dynamics.describe().parameters["damping"].start
    q0 = initial["joint_angles"][j]
    targets = STANDING.copy()
    targets[j] += 0.1
    h = 0.001
    outputs = run(dynamics, round(0.4 / h), targets, dt=round(h * 1e9))  # one physics step each
    response = np.array([o["joint_angles"][j] for o in outputs]) - q0
    t = np.arange(1, len(outputs) + 1) * h
    omega = math.sqrt(k / inertia)
    # DART's implicit joint spring evaluates the spring at the end of each physics step, which
    # adds a numerical damping of k * h: 0.3 N.m.s/rad at k = 300, h = 1 ms.
    zeta = (d + k * h) / (2 * math.sqrt(k * inertia))
    omega_d = omega * math.sqrt(1 - zeta**2)
    decay = np.exp(-zeta * omega * t)
    analytic = 0.1 * (
        1 - decay * (np.cos(omega_d * t) + zeta * omega / omega_d * np.sin(omega_d * t))
    )
    peak_time = math.pi / omega_d
    assert t[np.argmax(response)] == pytest.approx(peak_time, rel=0.05)
    overshoot = response.max() / 0.1 - 1.0
    # Near critical damping (zeta ~ 0.77 at the defaults) the overshoot is a few per cent of the
    # step: compare it to within 1 % of the step (0.2 % of it in the RMS check below).
    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert overshoot == pytest.approx(expected, abs=0.01)
    assert np.sqrt(np.mean((response - analytic) ** 2)) < 0.003  # 3 % of the step
    assert response[-1] == pytest.approx(0.1, abs=1e-3)  # settle value = target
    others = [o["joint_angles"][j + 1] for o in outputs]  # R2_beta barely moves
    assert np.ptp(others) < 0.01


def test_torque_limit_caps_spring_deflection() -> None:
    dynamics, initial = make({"fixed_base": True, "posture_noise": 0.0, "torque_limit": 5.0})
    targets = STANDING.copy()
    targets[0] += 1.0
    dynamics.step(0, DT, {"joint_targets": targets})
    q = initial["joint_angles"][0]
    k = Dynamics.describe().parameters["stiffness"].start
    assert dynamics.rest[0] == pytest.approx(q + 5.0 / k)


def test_collision_with_cylinder_reports_its_index() -> None:
    """Standing free: no collision. Driven forward into the second cylinder: its index."""
    world = World(
        room=Room((14.0, 14.0, 10.0)),
        cylinders=(
            Cylinder((0.0, 4.0), 0.5, 10.0, "left"),
            Cylinder((1.35, 0.0), 0.5, 10.0, "ahead"),
            Cylinder((-3.0, -3.0), 0.5, 10.0, "far"),
        ),
        start=Pose2D((0.0, 0.0), 0.0),
    )
    dynamics, initial = make(world=world)
    assert world.obstacle_names()[1] == "ahead"
    outputs = run(dynamics, 30)
    assert not any(bool(o["collision"]) for o in outputs)
    assert all(int(o["collision_obstacle"]) == -1 for o in outputs)
    # Drive the body forward at 0.5 m/s (FreeJoint velocity: angular, then linear, body axes).
    hit = _drive_forward(dynamics, 100)
    assert hit is not None, "never touched the cylinder"
    assert int(hit["collision_obstacle"]) == 1
    # Body front (x = 0.77 m in the body frame) at the cylinder surface x = 0.85 m.
    assert 0.0 < hit["body_pose"][0] < 0.2


def test_camera_stays_level_while_body_rolls_and_pitches() -> None:
    world = World(start=Pose2D((0.0, 0.0), 0.7))
    dynamics, _ = make(world=world)
    targets = STANDING.copy().reshape(6, 3)
    targets[0::2, 1] -= 0.25  # left femurs down -> left side up: roll
    targets[0:2, 2] -= 0.4  # front tibias folded -> nose down: pitch
    outputs = run(dynamics, 100, targets.ravel())
    roll, pitch, yaw = rpy_from_quaternion(outputs[-1]["body_pose"][3:])
    assert abs(roll) > math.radians(3) and abs(pitch) > math.radians(2)
    for out in outputs[::10]:
        body_roll, body_pitch, body_yaw = rpy_from_quaternion(out["body_pose"][3:])
        cam_roll, cam_pitch, cam_yaw = rpy_from_quaternion(out["camera_pose"][3:])
        assert abs(cam_roll) < 1e-12 and abs(cam_pitch) < 1e-12
        assert cam_yaw == pytest.approx(body_yaw, abs=1e-9)
        assert np.linalg.norm(out["camera_pose"][3:]) == pytest.approx(1.0)
    assert yaw == pytest.approx(0.7, abs=0.05)
    # Camera position: the offset rigidly attached to the body.
    q = outputs[-1]["body_pose"][3:]
    x, y, z, w = q
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    np.testing.assert_allclose(quaternion_from_matrix(rotation), q, atol=1e-12)
    offset = np.array(Dynamics.describe().parameters["camera_offset"].start)
    np.testing.assert_allclose(
        outputs[-1]["camera_pose"][:3], outputs[-1]["body_pose"][:3] + rotation @ offset, atol=1e-9
    )


def _trajectory(seed: int) -> tuple[np.ndarray, list[dict]]:
    dynamics, initial = make(seed=seed, parameters={"settle_time": 0.2})
    phase = np.array([0.0, np.pi, np.pi, 0.0, 0.0, np.pi])

    def targets(i: int) -> np.ndarray:
        wave = np.zeros((6, 3))
        wave[:, 0] = 0.2 * np.sin(2 * np.pi * i * 0.01 + phase)
        return STANDING + wave.ravel()

    return dynamics.initial_posture, [initial] + run(dynamics, 50, targets)


def test_same_seed_same_trajectory_other_seed_other_posture() -> None:
    posture_a, run_a = _trajectory(7)
    posture_b, run_b = _trajectory(7)
    posture_c, run_c = _trajectory(8)
    np.testing.assert_array_equal(posture_a, posture_b)
    for out_a, out_b in zip(run_a, run_b, strict=True):
        for name in out_a:
            assert np.array_equal(out_a[name], out_b[name]), name
    assert not np.array_equal(posture_a, posture_c)
    assert 0.005 < np.std(posture_a - STANDING) < 0.05  # posture_noise = 0.02 rad
    assert not np.array_equal(run_a[-1]["body_pose"], run_c[-1]["body_pose"])


def test_bad_inputs_raise_clear_errors() -> None:
    dynamics, _ = make({"settle_time": 0.0})
    with pytest.raises(ValueError, match="multiple of physics_step"):
        dynamics.step(0, 1_500_000, {})
    with pytest.raises(ValueError, match="shape"):
        dynamics.step(0, DT, {"joint_targets": np.zeros(17)})
    with pytest.raises(ValueError, match="NaN"):
        dynamics.step(0, DT, {"joint_targets": np.full(18, np.nan)})
    with pytest.raises(ValueError, match="model is at"):
        dynamics.step(5 * DT, DT, {})
    with pytest.raises(ValueError, match="physics_step"):
        set_up(Dynamics(), {"physics_step": 0.0}, 0, 0, None)
    with pytest.raises(ValueError, match="collision_detector"):
        set_up(Dynamics(), {"collision_detector": "nope"}, 0, 0, None)


def _drive_forward(dynamics: Dynamics, steps: int, speed: float = 0.5) -> dict | None:
    """Push the body forward at ``speed`` [m/s] each step; the first output with a collision."""
    t = dynamics.t_ns
    for _ in range(steps):
        velocities = dynamics.robot.getVelocities()
        velocities[:6] = [0, 0, 0, speed, 0, 0]
        dynamics.robot.setVelocities(velocities)
        out = dynamics.step(t, DT, {})
        t += DT
        if out["collision"]:
            return out
    return None


def test_collision_with_mesh_and_wall(tmp_path) -> None:
    trimesh = pytest.importorskip("trimesh")
    path = tmp_path / "rock.obj"
    trimesh.creation.box(extents=(0.5, 2.0, 1.0)).export(path)
    world = World(
        room=Room((6.0, 6.0, 3.0)),
        meshes=(Mesh(str(path), (1.15, 0.0, 0.5), 0.0, 1.0, "rock"),),
        start=Pose2D((0.0, 0.0), 0.0),
    )
    dynamics, initial = make(world=world)
    assert not initial["collision"]
    hit = _drive_forward(dynamics, 100)
    assert hit is not None and int(hit["collision_obstacle"]) == 0
    # Body front (x = 0.77 in the body frame) at the mesh face x = 0.90.
    assert hit["body_pose"][0] == pytest.approx(0.13, abs=0.03)

    world = World(room=Room((3.0, 3.0, 3.0)), start=Pose2D((0.0, 0.0), 0.0))
    dynamics, _ = make(world=world)
    hit = _drive_forward(dynamics, 300)
    assert hit is not None
    assert world.obstacle_names()[int(hit["collision_obstacle"])] == "wall_+x"
    assert hit["body_pose"][0] == pytest.approx(1.5 - 0.77, abs=0.03)


@pytest.mark.parametrize(("friction", "slides"), [(0.1, True), (1.0, False)])
def test_ground_friction_comes_from_the_world(friction: float, slides: bool) -> None:
    """Gravity tilted by atan(3 / 9.81) = 17 deg: the robot slides only if mu < 0.31."""
    dynamics, initial = make(world=World(ground_friction=friction))
    dynamics.world.setGravity([3.0, 0.0, -9.81])
    moved = run(dynamics, 100)[-1]["body_pose"][0] - initial["body_pose"][0]
    assert (moved > 0.3) if slides else (abs(moved) < 0.01)


def test_camera_yaw_smoothing_takes_out_the_stride_coupled_yaw(tmp_path) -> None:
    """Walking straight (walknet, 4 s): with camera_yaw_smoothing = 0 the camera's yaw is the
    body's; with 0.3 s the robot walks the same steps bit for bit, while the camera's yaw rate
    over the stride loses most of its power and its yaw still follows the body's."""
    from pathlib import Path

    from components.world import yaw_from_pose
    from orchestrator.recording.mcap_file import read_signals
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    walk = Path(__file__).resolve().parents[2] / "scenarios" / "walk.yaml"
    series = {}
    for tau in (0.0, 0.3):
        plan = check(load_scenario(walk, ["stop_time=4", f"dynamics.camera_yaw_smoothing={tau}"]))
        run_scenario(plan, tmp_path / str(tau), execution="in_process")
        signals = read_signals(tmp_path / str(tau) / "recording.mcap")
        series[tau] = {
            name: np.array([yaw_from_pose(pose) for _, pose in signals[f"/dynamics/{name}"]])
            for name in ("body_pose", "camera_pose")
        }
    rigid, smoothed = series[0.0], series[0.3]
    np.testing.assert_allclose(rigid["camera_pose"], rigid["body_pose"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(smoothed["body_pose"], rigid["body_pose"])  # same walk

    def rate_rms(yaw):  # [rad/s] over 1-4 s (100 Hz samples)
        return float(np.sqrt(np.mean(np.square(np.diff(np.unwrap(yaw[100:])) / 0.01))))

    body, camera = rate_rms(rigid["body_pose"]), rate_rms(smoothed["camera_pose"])
    assert body > math.radians(1.0)  # the stride does rock the body in yaw
    print(f"yaw-rate RMS: body {math.degrees(body):.2f} deg/s, camera {math.degrees(camera):.2f}")
    assert camera < 0.5 * body, (math.degrees(body), math.degrees(camera))
    lag = np.abs(np.unwrap(smoothed["camera_pose"]) - np.unwrap(smoothed["body_pose"]))
    assert lag[100:].max() < math.radians(2.0)
