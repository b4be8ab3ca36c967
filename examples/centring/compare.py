"""Run single_cylinder with the paper's vision block and with the centring controller of
docs/writing-a-component.md, the same seeds for both, and print one Markdown table of what
each run measured (summary.json of each run: outcome, path length, clearance, time).

    PYTHONPATH=. .venv/bin/python examples/centring/compare.py --seeds 3

Run it from the repository root (the centring class is ``examples.centring.centring``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import hector

ROOT = Path(__file__).resolve().parents[2]
CONTROLLERS = {
    "vision (paper, g=1, n0=12)": ROOT / "scenarios" / "single_cylinder.yaml",
    "centring (this guide)": ROOT / "examples" / "centring" / "single_cylinder.yaml",
}
COLUMNS = "| controller | seed | outcome | path [m] | min clearance [m] | to goal [m] | time [s] |"


def row(name: str, seed: int, result: hector.RunResult) -> str:
    clearance = result.min_camera_clearance_m
    to_goal = result.final_goal_distance_m
    return (
        f"| {name} | {seed} | {result.outcome} | {result.path_length_m:.2f} | "
        f"{'-' if clearance is None else f'{clearance:.2f}'} | "
        f"{'-' if to_goal is None else f'{to_goal:.2f}'} | {result.simulated_time_s:.1f} |"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. N-1 for each (3)")
    parser.add_argument("--stop-time", type=float, help="shorter runs [s] (default: 240)")
    args = parser.parse_args(argv)
    overrides = {"record.images": False}
    if args.stop_time is not None:
        overrides["stop_time"] = args.stop_time
    print(COLUMNS)
    print("|" + "---|" * COLUMNS.count(" | ") + "---|")
    for name, scenario in CONTROLLERS.items():
        for seed in range(args.seeds):
            with hector.run(scenario, seed=seed, set=overrides, isolate=True) as result:
                print(row(name, seed, result), flush=True)


if __name__ == "__main__":
    main()
