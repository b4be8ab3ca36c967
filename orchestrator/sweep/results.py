"""A sweep's results: the columns of a run's row (:data:`FIELDS`), ``results.csv``
(:class:`ResultsFile`), and the figures: ``heatmap.png`` of a two-parameter grid (the layout of
Meyer et al. 2016, Fig. 3A) and each point's ``trajectories.png``."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import yaml

from orchestrator.sweep.landing import FAILED
from orchestrator.sweep.planning import Axis, _yaml, grid, point_name

FIELDS = (
    "outcome",
    "path_length_m",
    "simulated_time_s",
    "wall_time_s",
    "min_camera_clearance_m",
    "final_goal_distance_m",
    "collided_with",
    "obstacles",
    "contact",
    "camera_touch",
    "camera_margin",
    "body_overlap",
    "body_overlap_max_m",
    "body_overlap_s",
)
#: a row's columns after the varied keys, in results.csv's order
ROW_COLUMNS = ("trial", "seed", *FIELDS, "run_dir", "error", "key", "host")


class ResultsFile:
    """``results.csv``: the stored rows first, then one row appended (and flushed) per
    finished run; rewritten in grid order at the end."""

    def __init__(self, path: Path, axes: list[Axis]):
        self.path = Path(path)
        self.keys = [a.key for a in axes] + list(ROW_COLUMNS)

    def _write(self, rows: list[dict], path: Path) -> None:
        with open(path, "w", newline="") as stream:
            writer = csv.DictWriter(stream, fieldnames=self.keys, extrasaction="ignore")
            writer.writeheader()
            writer.writerows([self._cells(r) for r in rows])

    def _cells(self, row: dict) -> dict:
        return {k: _yaml(v) if isinstance(v, list | dict) else v for k, v in row.items()}

    def start(self, rows: list[dict]) -> None:
        self._write(rows, self.path)

    def append(self, row: dict) -> None:
        with open(self.path, "a", newline="") as stream:
            writer = csv.DictWriter(stream, fieldnames=self.keys, extrasaction="ignore")
            writer.writerow(self._cells(row))

    def rewrite(self, rows: list[dict]) -> None:
        partial = self.path.with_suffix(".csv.partial")
        self._write(rows, partial)
        partial.replace(self.path)


def write_results(out_dir: Path, axes: list[Axis], rows: list[dict]) -> None:
    """``results.csv`` and the figures of finished ``rows``."""
    ResultsFile(Path(out_dir) / "results.csv", axes).rewrite(rows)
    write_figures(Path(out_dir), axes, rows)


def write_figures(
    out_dir: Path, axes: list[Axis], rows: list[dict], scenario: Path | None = None
) -> None:
    """Per point ``trajectories.png`` (where the run folders are readable here) and, for a
    two-parameter grid, ``heatmap.png``."""
    for point in grid(axes):
        members = [r for r in rows if all(r.get(k) == v for k, v in point.items())]
        plot_point_trajectories(out_dir / point_name(point), members, point)
    if len(axes) == 2:
        units = [axis_unit(scenario, a.key) for a in axes] if scenario else ["", ""]
        plot_heatmap(out_dir / "heatmap.png", axes, rows, units)


KNOWN_UNITS = {"stop_time": "s", "base_step": "s", "yaw": "deg", "position": "m", "radius": "m"}


def axis_unit(scenario: Path, key: str) -> str:
    """The unit of a swept key where known: a component parameter's declared unit, or the
    unit of a known scenario field (best effort; "" when unknown)."""
    parts = key.split(".")
    try:
        data = yaml.safe_load(Path(scenario).read_text())
        spec = (data.get("components") or {}).get(parts[0])
        if isinstance(spec, dict) and len(parts) == 2:
            from components.sdk.runner import load_class
            from orchestrator.scenario import BUILTIN_COMPONENTS

            name = spec.get("component", "")
            cls = load_class(BUILTIN_COMPONENTS.get(name, name))
            for variable in cls.describe(spec.get("parameters") or {}).variables:
                if variable.name == parts[1]:
                    return "" if variable.unit in (None, "", "1") else variable.unit  # 1: none
            return ""
    except Exception:  # noqa: BLE001 - a label without unit, never a failed sweep
        return ""
    return KNOWN_UNITS.get(parts[-1], "")


def point_outcomes(axes: list[Axis], rows: list[dict]) -> dict[tuple[int, int], str]:
    """Per cell of a two-axis grid: "goal" (every run reached the goal), "collision" (any run
    collided), "failed" (any run failed: error or fault), "no_goal" (time limit or another
    stop) or "missing" (no runs)."""
    a, b = axes
    cells = {}
    for i, va in enumerate(a.values):
        for j, vb in enumerate(b.values):
            outcomes = {r.get("outcome") for r in rows if r[a.key] == va and r[b.key] == vb}
            if not outcomes:
                cells[i, j] = "missing"
            elif "collision" in outcomes:
                cells[i, j] = "collision"
            elif outcomes & set(FAILED):
                cells[i, j] = "failed"
            elif outcomes == {"goal_reached"}:
                cells[i, j] = "goal"
            else:
                cells[i, j] = "no_goal"
    return cells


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


def plot_heatmap(
    path: Path, axes: list[Axis], rows: list[dict], units: list[str] | None = None
) -> None:
    """Fig. 3A: x = the second axis (threshold n0), y = the first (gain g), colour = mean path
    length of the goal-reaching runs [m]; collision cells white with a black x, failed cells
    white with a red square, time-limit (no goal) cells white with a grey circle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = units or ["", ""]
    table = mean_path_lengths(axes, rows)
    cells = point_outcomes(axes, rows)
    figure, axis = plt.subplots(figsize=(7.5, 5), dpi=120)
    colours = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    image = axis.imshow(
        np.ma.masked_invalid(table), origin="lower", aspect="auto", cmap=colours
    )  # fmt: skip
    styles = {
        "collision": {"marker": "x", "color": "black", "label": "collision"},
        "failed": {"marker": "s", "color": "red", "mfc": "none", "label": "failed (error, fault)"},
        "no_goal": {"marker": "o", "color": "0.4", "mfc": "none", "label": "time limit, no goal"},
    }
    for kind, style in styles.items():
        where = [(j, i) for (i, j), cell in cells.items() if cell == kind]
        if where:
            xs, ys = zip(*where, strict=True)
            axis.plot(xs, ys, ls="none", ms=8, mew=1.5, **style)
    axis.set_xlim(-0.5, len(axes[1].values) - 0.5)
    axis.set_ylim(-0.5, len(axes[0].values) - 0.5)
    axis.set_yticks(range(len(axes[0].values)), [_yaml(v) for v in axes[0].values])
    axis.set_xticks(range(len(axes[1].values)), [_yaml(v) for v in axes[1].values])
    axis.set_ylabel(axes[0].key + (f" [{units[0]}]" if units[0] else ""))
    axis.set_xlabel(axes[1].key + (f" [{units[1]}]" if units[1] else ""))
    axis.set_title("mean path length of goal-reaching runs")
    figure.colorbar(image, ax=axis, label="mean path length [m]")
    if any(cell in styles for cell in cells.values()):
        axis.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)


def plot_point_trajectories(folder: Path, rows: list[dict], point: dict) -> None:
    """Overlay the body paths of one grid point's trials (as Fig. 3B-D)."""
    from orchestrator.metrics import read_trajectory
    from orchestrator.recording.mcap_file import read_metadata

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

    from components.world.reader import parse_world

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
