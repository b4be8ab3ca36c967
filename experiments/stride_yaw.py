"""How much of the EMD signal in translation is the stride-coupled yaw (issue 18's last
candidate)?

The paper compensates the camera's roll and pitch but, like a walking blowfly, not its yaw
(sec. 2.2, "Head Stabilisation"), so every stride rocks the view left and right and the EMDs see
that rotational flow on top of the translational flow that carries the nearness. This script
runs the first translation phase (80 frames at 0.2 m/s straight ahead, t = 0-3.95 s; the
command is the same constant in every run, so the body walks the same steps bit for bit) twice
per start, in process, with the default front end:

* ``camera_yaw_smoothing = 0``: the camera's yaw is the body's (the paper, the default);
* ``camera_yaw_smoothing = 0.3`` s: the camera's yaw through a first-order low-pass (a yaw
  stabiliser: the stride's 3-20 Hz rocking taken out, slow turns followed).

and prints, per start: the camera's yaw-rate RMS [deg/s] over the averaging window (frames
20-79, the last 3 s, what the heading is averaged over), the mean CAN over the window, the
RMS of the nearness map, the RMS of the difference of the two runs' maps relative to the
rigid run's (how much of the map the rocking makes), and the direction of the window's mean
COMANV (eq. 2), whose opposite steers the robot, in both runs.

    .venv/bin/python experiments/stride_yaw.py        # ~1 minute
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from components.world import yaw_from_pose  # noqa: E402
from orchestrator.recording.mcap_file import read_signals  # noqa: E402
from orchestrator.runs import run_scenario  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.scenario.graph import check  # noqa: E402

#: (label, scenario, overrides): the single cylinder's D and the three starts of Fig. 3E
STARTS = (
    ("single cylinder, D", "single_cylinder.yaml", []),
    ("cluttered, S1", "cluttered.yaml", ["world.start.position=[-10, 7.5]"]),
    ("cluttered, S2", "cluttered.yaml", ["world.start.position=[-10, 0]"]),
    ("cluttered, S3", "cluttered.yaml", ["world.start.position=[-10, -7.5]"]),
)
TAUS = (0.0, 0.3)
WINDOW = slice(20, 80)  # frames of the averaging window (the last 60 of the 80)


def first_phase(scenario: str, overrides: list[str], tau: float, out: Path) -> dict:
    plan = check(
        load_scenario(
            ROOT / "scenarios" / scenario,
            [*overrides, "stop_time=3.95", f"dynamics.camera_yaw_smoothing={tau}"],
        )
    )  # fmt: skip
    run_scenario(plan, out, execution="in_process")
    signals = read_signals(out / "recording.mcap")
    poses = signals["/dynamics/camera_pose"]
    yaw = np.unwrap([yaw_from_pose(p) for _, p in poses])
    times = np.array([t for t, _ in poses]) / 1e9
    in_window = (times >= 1.0) & (times <= 3.95)
    rate = np.diff(yaw) / np.diff(times)
    return {
        "yaw_rate_rms": math.degrees(float(np.sqrt(np.mean(rate[in_window[1:]] ** 2)))),
        "can": np.array([v for _, v in signals["/vision/can_measured"]])[WINDOW],
        "nearness": np.stack([v for _, v in signals["/vision/nearness"]])[WINDOW],
        "comanv": np.stack([v for _, v in signals["/vision/comanv"]])[WINDOW],
        "phase": np.array([v for _, v in signals["/vision/phase"]]),
    }


def main() -> None:
    print(
        "| start | camera yaw-rate RMS [deg/s] rigid / smoothed | mean CAN rigid / smoothed | "
        "map difference / map RMS | mean COMANV direction [deg] rigid / smoothed |"
    )
    print("| --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as folder:
        for label, scenario, overrides in STARTS:
            runs = {
                tau: first_phase(scenario, overrides, tau, Path(folder) / f"{label}{tau}")
                for tau in TAUS
            }
            rigid, smoothed = runs[TAUS[0]], runs[TAUS[1]]
            assert np.all(rigid["phase"][:80] == 0) and np.all(smoothed["phase"][:80] == 0)
            difference = rigid["nearness"] - smoothed["nearness"]
            share = float(
                np.sqrt(np.mean(difference**2)) / np.sqrt(np.mean(rigid["nearness"] ** 2))
            )
            directions = [
                math.degrees(math.atan2(*np.mean(r["comanv"], axis=0)[::-1]))
                for r in (rigid, smoothed)
            ]
            print(
                f"| {label} | {rigid['yaw_rate_rms']:.2f} / {smoothed['yaw_rate_rms']:.2f} | "
                f"{rigid['can'].mean():.1f} / {smoothed['can'].mean():.1f} | {share:.2f} | "
                f"{directions[0]:+.1f} / {directions[1]:+.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
