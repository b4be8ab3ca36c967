"""Parameter sweeps: a grid of ``--set`` overrides x trials, run locally in parallel.

Each run is an ordinary ``hector run`` in its own process tree (``--in-process`` unless the
sweep asks for the bus; on the bus each run has its own run id and loopback port, so runs never
see each other) writing ``<out>/<point>/trial<k>/``; trial ``k`` uses seed
``seed + k`` for every grid point, so points differ only by their parameters (the paper's
trial-to-trial variability comes from the seeded initial posture). Results go to
``<out>/results.csv`` (one row per run) and, for a two-parameter grid, ``<out>/heatmap.png``:
the mean path length of the runs that reached the goal, blank where any run collided or failed
(the layout of Meyer et al. 2016, Fig. 3A), plus ``<out>/<point>/trajectories.png`` per point.
Recordings of sweep runs leave out image outputs unless asked (``record_images``).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from components.problems import Problem, ProblemsError

FIELDS = (
    "outcome",
    "path_length_m",
    "simulated_time_s",
    "wall_time_s",
    "min_camera_clearance_m",
    "final_goal_distance_m",
    "collided_with",
)


@dataclass(frozen=True)
class Axis:
    """One swept override: ``key`` as in ``--set`` and the values it takes."""

    key: str
    values: tuple

    @classmethod
    def parse(cls, text: str) -> Axis:
        """``vision.gain=1,2,5`` (a list) or ``vision.threshold=0:20:4`` (start:stop:step,
        stop included)."""
        key, sep, spec = text.partition("=")
        if not sep or not key or not spec:
            raise ProblemsError(
                [Problem("--vary", f"{text!r} is not KEY=V1,V2,... or KEY=START:STOP:STEP")]
            )
        if spec.count(":") == 2:
            try:
                start, stop, step = (float(v) for v in spec.split(":"))
            except ValueError:
                raise ProblemsError(
                    [Problem(f"--vary {key}", f"{spec!r} is not START:STOP:STEP numbers")]
                ) from None
            if step <= 0 or stop < start:
                raise ProblemsError(
                    [Problem(f"--vary {key}", "needs step > 0 and stop >= start", "e.g. 0:20:1")]
                )
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            values = tuple(round(start + i * step, 12) for i in range(count))
        else:
            values = tuple(yaml.safe_load(v) for v in spec.split(","))
        return cls(key.strip(), values)


def point_name(point: dict) -> str:
    return "_".join(f"{key}={value}" for key, value in point.items()).replace("/", "-")


def grid(axes: list[Axis]) -> list[dict]:
    """Every combination of the axes' values, first axis slowest."""
    return [
        dict(zip([a.key for a in axes], values, strict=True))
        for values in itertools.product(*[a.values for a in axes])
    ]


def run_sweep(
    scenario: Path,
    axes: list[Axis],
    out_dir: Path,
    trials: int = 3,
    seed: int = 0,
    workers: int = 1,
    overrides: list[str] | None = None,
    log: Callable[[str], None] = print,
    record_images: bool = False,
    bus: bool = False,
) -> list[dict]:
    """Run the grid; return one row per run (axis values, trial, seed and the summary fields).

    Every run is its own ``hector run`` process; by default it executes its components
    in-process (direct calls: faster, the same recording), with ``bus`` over Zenoh.

    Image outputs are left out of the runs' recordings unless ``record_images`` (a 3-minute
    single-cylinder run records ~1.6 GB of fisheye frames, distance images and nearness maps).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [
        (point, trial) for point in grid(axes) for trial in range(trials)
    ]  # fmt: skip

    def one(job) -> dict:
        point, trial = job
        row = run_one(
            scenario,
            out_dir / point_name(point) / f"trial{trial}",
            seed + trial,
            list(overrides or []) + [f"{k}={_yaml(v)}" for k, v in point.items()],
            record_images=record_images,
            bus=bus,
        )
        row = {**point, "trial": trial, **row}
        log(f"{point_name(point)} trial {trial}: {row['outcome']}")
        return row

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        rows = list(pool.map(one, jobs))
    write_results(out_dir, axes, rows)
    return rows


def run_one(
    scenario: Path,
    run_dir: Path,
    seed: int,
    overrides: list[str],
    record_images: bool = False,
    bus: bool = False,
) -> dict:
    """One ``hector run`` of ``scenario`` in its own process, writing ``run_dir``; returns the
    row: seed, run_dir, the summary fields (:data:`FIELDS`) and, if it failed, ``error``.

    Image outputs stay out of the recording unless ``record_images``; the components run
    in-process unless ``bus``.
    """
    command = [
        sys.executable, "-m", "orchestrator.cli", "run", str(scenario),
        "--out", str(run_dir), "--seed", str(seed), "--quiet",
    ]  # fmt: skip
    if not bus:
        command.append("--in-process")
    settings = [] if record_images else ["record.images=false"]
    for item in settings + list(overrides):
        command += ["--set", item]
    done = subprocess.run(command, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    row = {"seed": seed, "run_dir": str(run_dir)}
    summary_path = Path(run_dir) / "summary.json"
    if summary_path.is_file():
        summary = json.loads(summary_path.read_text())
        row.update({f: summary.get(f) for f in FIELDS})
    else:
        row["outcome"] = "error"
    if done.returncode != 0:  # 1: a component fault (summary says so), 2: invalid input
        row["error"] = (done.stderr.strip().splitlines() or ["?"])[-1]
        if row.get("outcome") != "fault":
            row["outcome"] = "error"
    return row


def _yaml(value) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


def write_results(out_dir: Path, axes: list[Axis], rows: list[dict]) -> None:
    keys = [a.key for a in axes] + ["trial", "seed", *FIELDS, "run_dir", "error"]
    with open(out_dir / "results.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    for point in grid(axes):
        members = [r for r in rows if all(r[k] == v for k, v in point.items())]
        plot_point_trajectories(out_dir / point_name(point), members, point)
    if len(axes) == 2:
        plot_heatmap(out_dir / "heatmap.png", axes, rows)


def mean_path_lengths(axes: list[Axis], rows: list[dict]) -> np.ndarray:
    """(len(axis0), len(axis1)) mean path length of goal-reaching runs; NaN where any run of
    the point did not reach the goal (collision, time limit, fault)."""
    a, b = axes
    table = np.full((len(a.values), len(b.values)), np.nan)
    for i, va in enumerate(a.values):
        for j, vb in enumerate(b.values):
            members = [r for r in rows if r[a.key] == va and r[b.key] == vb]
            if members and all(r.get("outcome") == "goal_reached" for r in members):
                table[i, j] = float(np.mean([r["path_length_m"] for r in members]))
    return table


def plot_heatmap(path: Path, axes: list[Axis], rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = mean_path_lengths(axes, rows)
    figure, axis = plt.subplots(figsize=(7, 4.5), dpi=120)
    image = axis.imshow(np.ma.masked_invalid(table), origin="lower", aspect="auto", cmap="viridis")
    axis.set_yticks(range(len(axes[0].values)), [str(v) for v in axes[0].values])
    axis.set_xticks(range(len(axes[1].values)), [str(v) for v in axes[1].values])
    axis.set_ylabel(axes[0].key)
    axis.set_xlabel(axes[1].key)
    axis.set_title("mean path length to goal [m] (blank: collision or no goal)")
    figure.colorbar(image, ax=axis)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)


def plot_point_trajectories(folder: Path, rows: list[dict], point: dict) -> None:
    """Overlay the body paths of one grid point's trials (as Fig. 3B-D)."""
    from orchestrator.metrics import read_trajectory
    from orchestrator.recording import read_metadata

    paths = []
    scenario_data = None
    for row in rows:
        run_dir = Path(row["run_dir"])
        if not (run_dir / "trajectory.csv").is_file() or not (run_dir / "recording.mcap").is_file():
            continue
        scenario_data = json.loads(
            read_metadata(run_dir / "recording.mcap")["scenario"]["resolved"]
        )
        xy = read_trajectory(run_dir / "trajectory.csv")[:, 1:3]
        if len(xy):
            paths.append((row, xy))
    if not paths:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from components.world import parse_world

    figure, axis = plt.subplots(figsize=(5, 5), dpi=110)
    world, _ = parse_world(scenario_data.get("world"))
    if world is not None:
        if world.room is not None:
            hx, hy = world.room.half_extents
            cx, cy = world.room.center
            axis.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fill=False))
        for cylinder in world.cylinders:
            axis.add_patch(Circle(cylinder.center, cylinder.radius, color="0.3"))
            axis.add_patch(
                Circle(
                    cylinder.center, cylinder.radius + world.collision_margin, fill=False, ls="--"
                )
            )
        if world.goal is not None:
            axis.plot(*world.goal.position, "g*", ms=12)
        axis.plot(*world.start.position, "ks")
    for row, xy in paths:
        style = "-" if row.get("outcome") == "goal_reached" else ":"
        axis.plot(
            xy[:, 0], xy[:, 1], style, lw=1.2, label=f"seed {row['seed']}: {row.get('outcome')}"
        )
    axis.set_aspect("equal")
    axis.legend(fontsize=7, loc="upper left")
    axis.set_title(", ".join(f"{k} = {v}" for k, v in point.items()), fontsize=9)
    figure.tight_layout()
    figure.savefig(folder / "trajectories.png")
    plt.close(figure)
