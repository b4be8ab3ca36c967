"""Real-time factor of the dynamics component (physics alone, in-process, no transport).

Runs the standing robot and a walking-like joint pattern (sinusoidal targets, tripod phase) for a
few simulated seconds each with the component's default parameters (2 ms physics step, 10 ms
component step) and prints simulated seconds per wall-clock second. The last line is
``RESULT dynamics_real_time_factor=<walking-like value>``.

Usage: ``.venv/bin/python benchmarks/dynamics.py``
"""

from __future__ import annotations

import time

import numpy as np

from components.dynamics.component import Dynamics
from components.robot import model as rm
from components.sdk.protocol import set_up

DT_NS = 10_000_000  # the component's default period
SIM_SECONDS = 10.0
TRIPOD_PHASE = np.array([0.0, np.pi, np.pi, 0.0, 0.0, np.pi])  # L1 R1 L2 R2 L3 R3
STANDING = rm.standing_posture()


def walking_targets(t: float, frequency: float = 1.0) -> np.ndarray:
    """Tripod-like pattern [rad]: alpha swings +-0.25 rad; the femur lifts 0.3 rad in the half
    cycle where alpha moves forwards (swing), so three feet are on the ground at a time."""
    phase = 2 * np.pi * frequency * t + TRIPOD_PHASE
    wave = np.zeros((6, 3))
    wave[:, 0] = -0.25 * np.cos(phase)
    wave[:, 1] = 0.3 * np.clip(np.sin(phase), 0.0, None)
    return STANDING + wave.ravel()


def real_time_factor(pattern: str, parameters: dict | None = None) -> tuple[float, np.ndarray]:
    dynamics = Dynamics()
    out = set_up(dynamics, parameters or {}, 0, 0, None)
    start = out["body_pose"][:3].copy()
    steps = round(SIM_SECONDS * 1e9 / DT_NS)
    t_ns = 0
    wall = time.perf_counter()
    for _ in range(steps):
        targets = STANDING if pattern == "standing" else walking_targets(t_ns * 1e-9)
        out = dynamics.step(t_ns, DT_NS, {"joint_targets": targets})
        t_ns += DT_NS
    wall = time.perf_counter() - wall
    dynamics.terminate()
    return SIM_SECONDS / wall, out["body_pose"][:3] - start


def main() -> None:
    step_ms = Dynamics.describe().parameters["physics_step"].start * 1e3
    standing, _ = real_time_factor("standing")
    print(f"standing: {standing:.1f} simulated s per wall s (default physics_step {step_ms:g} ms)")
    walking, moved = real_time_factor("walking")
    print(
        f"walking-like (tripod sine targets): {walking:.1f} simulated s per wall s "
        f"(physics_step {step_ms:g} ms; body moved {np.round(moved, 3).tolist()} m in {SIM_SECONDS} s)"
    )
    fine, _ = real_time_factor("walking", {"physics_step": 0.001})
    print(f"walking-like with physics_step 1 ms (for comparison): {fine:.1f}")
    print(f"RESULT dynamics_real_time_factor={walking:.2f}")


if __name__ == "__main__":
    main()
