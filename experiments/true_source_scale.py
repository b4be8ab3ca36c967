"""The scales that put the true front ends' CAN on the EMD map's (components/vision/README.md).

``nearness_source: true_nearness`` steers by ``true_nearness_scale x 1/d`` and ``true_flow`` by
``true_flow_scale x |flow|`` (1/m and rad/s) instead of the EMD map mu_r ((10-bit counts)^2).
For n0 to keep its meaning, CAN from the true map must equal the EMD's CAN in the situation
where n0 matters: approaching an object. This script measures that on the paper's arena:

1. one in-process run of ``scenarios/single_cylinder.yaml`` (seed 0) with W ~ 0
   (``vision.threshold=1e9``: gamma = alpha, so the robot walks straight at the cylinder on the
   line S -> G until the camera reaches the 1.5 m circle), recording the renderer's distance
   images, the camera pose and the EMD's CAN (the fisheye frames are left out);
2. from the recording alone, each frame's true maps (the vision block's own lens, receptor grid
   and floor mask: :class:`components.vision.true_nearness.TrueNearness`) through the same
   eq. 2 (the vision block's default readings) as the EMD map;
3. the scale = the median over translation frames of CAN_EMD / CAN_true while the camera is
   3.5 to 1.5 m from the cylinder's centre (where W must turn from ~0 to ~1 at n0 = 12), and,
   as a check, the same ratio at each 0.5 m band.

    .venv/bin/python experiments/true_source_scale.py      # ~1 minute
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from components.sdk.protocol import set_up  # noqa: E402
from components.vision.component import Vision  # noqa: E402
from components.vision.true_nearness import TrueNearness  # noqa: E402
from components.world import quaternion_matrix  # noqa: E402
from orchestrator.recording.mcap_file import read_signals  # noqa: E402
from orchestrator.runs import run_scenario  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.scenario.graph import check  # noqa: E402

SINGLE = ROOT / "scenarios" / "single_cylinder.yaml"
BANDS = ((3.5, 3.0), (3.0, 2.5), (2.5, 2.0), (2.0, 1.5))


def measure(out: Path, seed: int) -> dict[str, dict]:
    scenario = load_scenario(
        SINGLE,
        [
            "vision.threshold=1.0e+9",
            "stop_time=30",
            "record.exclude=[renderer.image]",
        ],
        seed,
    )
    summary = run_scenario(check(scenario), out, execution="in_process")
    topics = [
        "/renderer/distance",
        "/dynamics/camera_pose",
        "/vision/can_measured",
        "/vision/phase",
    ]
    signals = read_signals(out / "recording.mcap", topics)
    camera = dict(signals["/dynamics/camera_pose"])
    can_emd = dict(signals["/vision/can_measured"])
    phase = dict(signals["/vision/phase"])
    vision = Vision()
    set_up(vision, {}, seed, 0)  # the defaults: lens, receptor grid, eq. 2-3 readings
    controller = vision.controller  # eq. 2 exactly as the vision block computes it
    true = TrueNearness(vision.lens, vision.retina.config)
    ratios: dict[str, list[tuple[float, float]]] = {"true_nearness": [], "true_flow": []}
    previous = None  # (t [ns], camera pose) of the previous frame
    for t, distance in signals["/renderer/distance"]:
        pose = np.asarray(camera[t], dtype=np.float64)
        nearness = true.nearness(distance, camera_z=float(pose[2]), exclude_floor=True)
        last, previous = previous, (t, pose)
        if last is None or phase.get(t, 1) != 0 or can_emd.get(t, 0.0) <= 0.0:
            continue
        dt = (t - last[0]) / 1e9
        velocity = quaternion_matrix(pose[3:]).T @ ((pose[:3] - last[1][:3]) / dt)
        flow = true.flow_magnitude(nearness, velocity, 0.0)
        d = math.hypot(pose[0], pose[1])  # camera to the cylinder's centre (0, 0)
        for name, receptor_map in (("true_nearness", nearness), ("true_flow", flow)):
            can_true = math.hypot(*controller.comanv(receptor_map.astype(np.float32)))
            if can_true > 0.0:
                ratios[name].append((d, can_emd[t] / can_true))
    result = {"outcome": summary["outcome"], "t_end_s": summary.get("simulated_time_s")}
    for name, pairs in ratios.items():
        inside = [r for d, r in pairs if 1.5 <= d <= 3.5]
        result[name] = {
            "scale": statistics.median(inside) if inside else float("nan"),
            "frames": len(inside),
            "bands": {
                f"{high:g}-{low:g} m": statistics.median([r for d, r in pairs if low <= d < high])
                for high, low in BANDS
                if any(low <= d < high for d, _ in pairs)
            },
        }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="run folder (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "run"
        result = measure(out, args.seed)
    print(f"run: {result['outcome']} at t = {result['t_end_s']} s (seed {args.seed})")
    for name in ("true_nearness", "true_flow"):
        entry = result[name]
        bands = ", ".join(f"{band}: {value:.2f}" for band, value in entry["bands"].items())
        print(f"{name}: median CAN_EMD / CAN_true {entry['scale']:.2f} over {entry['frames']} "
              f"frames 3.5-1.5 m from the centre ({bands})")  # fmt: skip
    print(
        f"RESULT true_nearness_scale={result['true_nearness']['scale']:.2f} "
        f"true_flow_scale={result['true_flow']['scale']:.2f}"
    )


if __name__ == "__main__":
    main()
