"""HECTOR's geometry as a controller author needs it, measured: the body's and the standing
feet's extents (from the URDF, components/robot), the camera's place on the body (the dynamics
block's ``camera_offset``) and the point the body turns about when walknet turns on the spot
(a real run of dynamics and walknet, in-process), with what that turn does to the camera.

``python examples/robot_geometry.py`` prints one line per figure (docs/writing-a-component.md,
"The robot for a controller's author"). Frames: body x forward, y left, z up, origin on the
body axis at the hind leg mounts; the world's z up.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from components.dynamics.component import Dynamics
from components.robot.model import URDF_PATH, hector
from components.world import quaternion_matrix

#: the turn on the spot measured: walknet's command [0 m/s, TURN_RATE rad/s] for TURN_S
TURN_RATE = 0.4
TURN_S = 8.0
SETTLE_S = 2.0  # the first seconds (the gait starting) are left out of the fit


@dataclass(frozen=True)
class Geometry:
    """The figures, in metres (body frame) unless named otherwise."""

    body_box: tuple[float, float, float, float]  # x min, x max, y half-width, z half-height
    feet_x: tuple[float, float]  # the standing feet's x range
    feet_y: float  # their largest |y|
    camera: tuple[float, float, float]  # the camera's position
    pivot: tuple[float, float]  # the point the body turns about on the spot (x, y)
    pivot_rms: float  # how far the fitted point wanders [m]
    yaw_rate: float  # the measured turn rate [rad/s]
    camera_speed: float  # the camera's speed over the ground during the turn [m/s]
    camera_height: float  # the camera's mean height above the ground during it [m]

    def lines(self) -> list[str]:
        x0, x1, half_y, half_z = self.body_box
        arm = self.camera[0] - self.pivot[0]
        return [
            f"body box: x {x0:.3f} .. {x1:.3f} m ({x1 - x0:.2f} m long), "
            f"{2 * half_y:.2f} m wide, {2 * half_z:.2f} m high",
            f"standing feet: x {self.feet_x[0]:.3f} .. {self.feet_x[1]:.3f} m, "
            f"|y| <= {self.feet_y:.3f} m",
            f"camera: x {self.camera[0]:.2f}, y {self.camera[1]:.2f}, z {self.camera[2]:.2f} m "
            f"({self.camera_height:.3f} m above the ground)",
            f"turning on the spot at {self.yaw_rate:.3f} rad/s: the body turns about "
            f"x {self.pivot[0]:.3f}, y {self.pivot[1]:.3f} m (wandering {self.pivot_rms:.3f} m "
            f"rms); the camera is {arm:.2f} m ahead of it and moves sideways at "
            f"{self.camera_speed:.3f} m/s ({self.camera_speed / self.yaw_rate:.2f} m per rad)",
        ]


def body_box() -> tuple[float, float, float, float]:
    """The main body's collision box from the URDF: (x min, x max, y half, z half) [m]."""
    root = ElementTree.parse(URDF_PATH).getroot()
    link = next(link for link in root.iter("link") if link.find("collision") is not None)
    collision = link.find("collision")
    size = [float(v) for v in collision.find("geometry/box").get("size").split()]
    origin = collision.find("origin")
    x = float(origin.get("xyz").split()[0]) if origin is not None else 0.0
    return x - size[0] / 2, x + size[0] / 2, size[1] / 2, size[2] / 2


def turn_on_the_spot(out: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], body poses (n, 7), camera poses (n, 7)) of walknet turning on the spot."""
    from orchestrator.recording.mcap_file import read_signals
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    walk = Path(__file__).resolve().parents[1] / "scenarios" / "walk.yaml"
    overrides = [
        f"stop_time={TURN_S}",
        f"command.values=[[0.0, {TURN_RATE}]]",
        "command.times=[0.0]",
        "robot.camera_pose=dynamics.camera_pose",
    ]
    run_scenario(check(load_scenario(walk, overrides)), out, execution="in_process")
    signals = read_signals(out / "recording.mcap")
    body = signals["/dynamics/body_pose"]
    camera = dict(signals["/dynamics/camera_pose"])
    t = np.array([stamp for stamp, _ in body]) / 1e9
    return t, np.array([v for _, v in body]), np.array([camera[s] for s, _ in body])


def pivot(poses: np.ndarray) -> tuple[np.ndarray, float]:
    """The body-frame point (x, y) that stays most still over ``poses`` (least squares: p_i +
    R(yaw_i) c = q) and the rms distance of its world positions from their mean [m]."""
    yaw = np.array([math.atan2(*_heading(q)) for q in poses[:, 3:]])
    c, s = np.cos(yaw), np.sin(yaw)
    n = len(poses)
    a = np.zeros((2 * n, 4))
    a[0::2] = np.stack([c, -s, -np.ones(n), np.zeros(n)], axis=1)
    a[1::2] = np.stack([s, c, np.zeros(n), -np.ones(n)], axis=1)
    b = -poses[:, :2].reshape(-1)
    solution = np.linalg.lstsq(a, b, rcond=None)[0]
    point = solution[:2]
    world = poses[:, :2] + np.stack([c * point[0] - s * point[1], s * point[0] + c * point[1]], 1)
    return point, float(np.sqrt(np.mean(np.sum((world - world.mean(0)) ** 2, axis=1))))


def _heading(quaternion: np.ndarray) -> tuple[float, float]:
    """(sin, cos) of the body x axis's heading in the world."""
    forward = quaternion_matrix(quaternion)[:, 0]
    return float(forward[1]), float(forward[0])


def measure() -> Geometry:
    """Every figure (one in-process run of about ``TURN_S`` simulated seconds)."""
    feet = hector().standing_foot_targets()
    camera = Dynamics.describe().parameters["camera_offset"].start
    with tempfile.TemporaryDirectory(prefix="hector_geometry_") as folder:
        t, body, eye = turn_on_the_spot(Path(folder))
    keep = t >= SETTLE_S
    point, rms = pivot(body[keep])
    yaw = np.unwrap([math.atan2(*_heading(q)) for q in body[keep, 3:]])
    rate = float(np.polyfit(t[keep], yaw, 1)[0])
    speed = np.linalg.norm(np.diff(eye[keep, :2], axis=0), axis=1) / np.diff(t[keep])
    return Geometry(
        body_box=body_box(),
        feet_x=(float(feet[:, 0].min()), float(feet[:, 0].max())),
        feet_y=float(np.abs(feet[:, 1]).max()),
        camera=tuple(float(v) for v in camera),
        pivot=(float(point[0]), float(point[1])),
        pivot_rms=rms,
        yaw_rate=rate,
        camera_speed=float(np.mean(speed)),
        camera_height=float(np.mean(eye[keep, 2])),
    )


if __name__ == "__main__":
    for line in measure().lines():
        print(line)
