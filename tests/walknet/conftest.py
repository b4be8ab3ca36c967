"""Closed-loop Walknet + DART dynamics runs shared by the walknet tests (each simulated once).

The loop is the orchestrator's Jacobi schedule done in-process: at every 10 ms tick both
components step on the values of time t (walknet on the dynamics outputs at t, dynamics on the
joint targets walknet produced for t), so the joint targets reach the robot one period late, as
they would on the bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from components.sdk.protocol import resolve_parameters

DT_NS = 10_000_000
DT = DT_NS * 1e-9


@dataclass
class Run:
    """Time series of one closed-loop run, sampled every 10 ms (index k = time k * 10 ms)."""

    command: np.ndarray  # (2,) [m/s, rad/s]
    body_pose: np.ndarray  # (n, 7) world x, y, z [m], qx, qy, qz, qw
    swing: np.ndarray  # (n, 6) bool
    contacts: np.ndarray  # (n, 6) bool
    reference_x: float  # body-frame x of the twist reference point [m]
    camera_pose: np.ndarray  # (n, 7) head-stabilised camera, world x, y, z [m], quaternion

    @property
    def yaw(self) -> np.ndarray:
        """Unwrapped heading of the body x axis [rad]."""
        x, y, z, w = self.body_pose[:, 3:].T
        return np.unwrap(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))

    @property
    def reference_xy(self) -> np.ndarray:
        """World xy [m] of the twist reference point (the point the command's speed refers to)."""
        yaw = self.yaw
        return self.body_pose[:, :2] + self.reference_x * np.stack(
            (np.cos(yaw), np.sin(yaw)), axis=1
        )


def closed_loop(
    command: tuple[float, float],
    duration: float,
    seed: int = 1,
    walknet_parameters: dict | None = None,
    gyro: bool = True,
) -> Run:
    """Walk the DART robot with Walknet for ``duration`` [s] at a constant ``command``."""
    from components.dynamics.component import Dynamics
    from components.walknet.component import Walknet

    dynamics = Dynamics()
    dyn_out = dynamics.setup(resolve_parameters(Dynamics.describe(), {}), seed, 0)
    walknet = Walknet()
    params = resolve_parameters(Walknet.describe(), walknet_parameters or {})
    walk_out = walknet.setup(params, seed, 0)
    targets = np.asarray(walk_out["joint_targets"], dtype=float)
    n = round(duration / DT)
    poses = np.zeros((n + 1, 7))
    cameras = np.zeros((n + 1, 7))
    swing = np.zeros((n + 1, 6), dtype=bool)
    contacts = np.zeros((n + 1, 6), dtype=bool)
    poses[0] = dyn_out["body_pose"]
    cameras[0] = dyn_out["camera_pose"]
    contacts[0] = dyn_out["foot_contacts"]
    cmd = np.array(command, dtype=float)
    nan6 = np.full(6, np.nan)
    for k in range(n):
        t = k * DT_NS
        walk_out = walknet.step(
            t,
            DT_NS,
            {
                "command": cmd,
                "joint_angles": dyn_out["joint_angles"],
                "foot_contacts": dyn_out["foot_contacts"],
                "body_velocity": dyn_out["body_velocity"] if gyro else nan6,
            },
        )
        dyn_out = dynamics.step(t, DT_NS, {"joint_targets": targets})
        targets = walk_out["joint_targets"]
        poses[k + 1] = dyn_out["body_pose"]
        cameras[k + 1] = dyn_out["camera_pose"]
        swing[k + 1] = walk_out["swing"]
        contacts[k + 1] = dyn_out["foot_contacts"]
    dynamics.terminate()
    return Run(cmd, poses, swing, contacts, float(params["twist_reference_x"]), cameras)


def lift_offs(swing: np.ndarray) -> list[np.ndarray]:
    """Per leg, the sample indices where a swing starts."""
    return [np.flatnonzero(swing[1:, i] & ~swing[:-1, i]) + 1 for i in range(swing.shape[1])]


def relative_phase(swing: np.ndarray, a: int, b: int) -> tuple[float, float]:
    """Circular mean and spread of leg ``b``'s lift-off phase within leg ``a``'s step cycle
    (0 = together, 0.5 = antiphase). Returns (mean phase in [0, 1), circular std in cycles)."""
    starts = lift_offs(swing)
    sa, sb = starts[a], starts[b]
    phases = []
    for t in sb:
        before = sa[sa <= t]
        after = sa[sa > t]
        if len(before) and len(after):
            phases.append((t - before[-1]) / (after[0] - before[-1]))
    if not phases:
        return math.nan, math.nan
    angles = 2 * np.pi * np.array(phases)
    z = np.mean(np.exp(1j * angles))
    mean = (np.angle(z) / (2 * np.pi)) % 1.0
    spread = math.sqrt(-2.0 * math.log(max(abs(z), 1e-12))) / (2 * np.pi)
    return float(mean), float(spread)


@pytest.fixture(scope="session")
def walk_straight() -> Run:
    """0.2 m/s straight ahead for 22 s (2 s start-up + the 20 s the requirement names)."""
    return closed_loop((0.2, 0.0), 22.0)


@pytest.fixture(scope="session")
def turn_on_spot() -> Run:
    """Turning on the spot at 0.3 rad/s counter-clockwise for 10 s."""
    return closed_loop((0.0, 0.3), 10.0)


@pytest.fixture(scope="session")
def walk_curve() -> Run:
    """0.2 m/s with 0.2 rad/s: a left curve of radius 1 m, 14 s."""
    return closed_loop((0.2, 0.2), 14.0)


@pytest.fixture(scope="session")
def walk_fast() -> Run:
    """0.4 m/s straight for 8 s (where the gait should become tripod-like)."""
    return closed_loop((0.4, 0.0), 8.0)


@pytest.fixture
def phase():
    return relative_phase


@pytest.fixture
def starts():
    return lift_offs
