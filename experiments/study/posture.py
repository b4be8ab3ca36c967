"""The seeded initial posture (``posture``): how far the body's heading spreads over seeds once
the posture settles (the paper's trial-to-trial variability)."""

from __future__ import annotations

import math

import numpy as np


def cmd_posture(args) -> None:
    """Spread of the body yaw after the seeded initial posture settles, and after the first
    translation phase, over seeds (dynamics + walknet only, scripted straight walk)."""

    from components.dynamics.component import Dynamics
    from components.sdk.protocol import set_up
    from components.world import World, yaw_from_pose

    yaws = []
    for seed in range(args.seed, args.seed + args.seeds):
        dynamics = Dynamics()
        outputs = set_up(dynamics, {}, seed, 0, World())
        yaws.append(math.degrees(yaw_from_pose(np.asarray(outputs["body_pose"]))))
        dynamics.terminate()
    spread = np.std(yaws)
    print(
        f"initial body yaw after settling, {len(yaws)} seeds: mean {np.mean(yaws):+.3f} deg, "
        f"std {spread:.3f} deg, range {min(yaws):+.3f} .. {max(yaws):+.3f} deg"
    )


def add_posture(sub) -> None:
    p = sub.add_parser("posture")
    p.add_argument("--seeds", type=int, default=20)
    p.set_defaults(func=cmd_posture)
