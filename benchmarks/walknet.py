"""Benchmark: cost of one Walknet control step (10 ms period), the controller alone.

Inputs are "recorded-like": a kinematic replay in which the measured joint angles are the
previous targets plus sensor noise (0.005 rad) and a foot reports contact once it is at or below
its stance height, while the command alternates between straight walking (0.2 m/s), a curve and
turning on the spot, so swing and stance logic, coordination rules and IK all run.

Prints the median (and 10/90 percentiles) of the wall-clock time per ``Walknet.step`` call; the
last line is ``RESULT walknet_ms_per_step=<median ms>``. Target: <= 0.2 ms.
"""

from __future__ import annotations

import time

import numpy as np

from components.sdk.protocol import resolve_parameters
from components.walknet.component import Walknet

DT_NS = 10_000_000
STEPS = 6000  # 60 s of simulated control
WARMUP = 300


def main() -> None:
    walknet = Walknet()
    walknet.setup(resolve_parameters(Walknet.describe(), {}), seed=0, start_ns=0)
    controller = walknet.controller
    rng = np.random.default_rng(0)
    ground = controller.kin.mount[:, 2] - controller.height
    commands = [np.array([0.2, 0.0]), np.array([0.2, 0.3]), np.array([0.0, 0.4])]
    angles = controller.standing_targets()
    times = np.empty(STEPS)
    swing_steps = 0
    for k in range(STEPS + WARMUP):
        command = commands[(k // 1000) % len(commands)]
        feet = controller.kin.forward(angles)
        contacts = feet[:, 2] <= ground + 1e-3
        measured = angles + rng.normal(0.0, 0.005, 18)
        inputs = {"command": command, "joint_angles": measured, "foot_contacts": contacts}
        start = time.perf_counter()
        outputs = walknet.step(k * DT_NS, DT_NS, inputs)
        elapsed = time.perf_counter() - start
        angles = outputs["joint_targets"]
        if k >= WARMUP:
            times[k - WARMUP] = elapsed
            swing_steps += int(outputs["swing"].any())
    ms = times * 1e3
    p10, median, p90 = np.percentile(ms, [10, 50, 90])
    print(f"steps: {STEPS}, with a leg in swing: {swing_steps / STEPS:.0%}")
    print(f"walknet step [ms]: p10 {p10:.4f}, median {median:.4f}, p90 {p90:.4f}")
    print(f"RESULT walknet_ms_per_step={median:.4f}")


if __name__ == "__main__":
    main()
