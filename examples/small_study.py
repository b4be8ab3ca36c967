"""A small study with the Python API, end to end: check, run, read signals, sweep, plot.

The question: how does the gain g of the weighting function W (eq. 6) change what the robot
does in the first seconds in front of the single cylinder? Two gains x two seeds, each run's
outcome, path, clearance and mean CAN (read from the recording), the same grid as a sweep on
Dask, and one figure of the paths. examples/study.ipynb is the same kind of study in a notebook.

    .venv/bin/python examples/small_study.py                    # 20 s per run, about 2 min
    .venv/bin/python examples/small_study.py --stop-time 2      # a quick look, seconds
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import hector

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "single_cylinder.yaml"
GAINS = (1.0, 10.0)
SEEDS = (0, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0, help="simulated s per run")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "small_study")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    # 1. Check the study's settings first: problems come back as data, one line each.
    for problem in hector.validate(SCENARIO, set={"vision.gian": 2}):
        print("a typo is caught before anything runs:", problem.line())
    assert hector.validate(SCENARIO, set={"vision.gain": 10, "stop_time": args.stop_time}) == []

    # 2. One run per (gain, seed), in this process; out=None: each result owns a temporary
    # folder that goes when the result is closed (its with block ends).
    print("\n| gain | seed | outcome | path [m] | min clearance [m] | mean CAN | frames |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    paths = {}
    for gain in GAINS:
        for seed in SEEDS:
            settings = {"vision.gain": gain, "stop_time": args.stop_time}  # no frames recorded
            with hector.run(SCENARIO, seed=seed, set=settings) as result:
                t, can = result.signals("vision.can")  # [s], one value per camera frame
                paths[gain, seed] = result.trajectory.xy
                print(
                    f"| {gain:g} | {seed} | {result.outcome} | {result.path_length_m:.2f} | "
                    f"{result.min_camera_clearance_m:.2f} | {np.mean(can):.3g} | {len(t)} |"
                )

    # 3. The same grid as a sweep: each run its own process on a local Dask cluster; the
    # results table comes back as rows (and results.csv, heatmap.png under out).
    with hector.sweep(
        SCENARIO,
        {"vision.gain": list(GAINS)},
        trials=len(SEEDS),
        seed=SEEDS[0],
        set={"stop_time": args.stop_time},
        out=args.out / "sweep",
        workers=2,
    ) as table:
        print(f"\nsweep: {len(table)} runs, outcomes {table.counts()}")
        by_run = {(r["vision.gain"], r["seed"]): r["path_length_m"] for r in table.rows}
        same = all(
            np.isclose(by_run[gain, seed], np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))
            for (gain, seed), xy in paths.items()
        )
        print(f"the sweep's path lengths equal the runs' above: {same}")

    # 4. One figure: the paths over the scene.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world = hector.load_scenario(SCENARIO).world
    figure, axis = plt.subplots(figsize=(5, 5))
    cylinder = world.cylinders[0]
    axis.add_patch(plt.Circle(cylinder.center, cylinder.radius, color="0.4"))
    axis.add_patch(plt.Circle(cylinder.center, cylinder.radius + 0.5, fill=False, ls="--"))
    for (gain, seed), xy in paths.items():
        axis.plot(xy[:, 0], xy[:, 1], label=f"g {gain:g}, seed {seed}")
    axis.plot(*world.goal.position, "k*")
    axis.set_aspect("equal")
    axis.set_xlim(-6, 6)
    axis.set_ylim(-4, 4)
    axis.legend(fontsize=8)
    figure.savefig(args.out / "paths.png", dpi=100)
    print(f"wrote {args.out / 'paths.png'}")


if __name__ == "__main__":  # for importing main() elsewhere; a sweep itself needs no guard
    main()
