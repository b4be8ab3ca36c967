"""Fig. 3's data and counts: which studies feed each panel under either reading of where the
obstacles live, their rows and committed trajectories, and the per-panel counts and titles
(pure: no drawing; :mod:`experiments.study.figure3` draws them).

Panels A-D count a run by the scenario's own rule (the run's outcome: the camera within 1.5 m
of the cylinder's centre). Panels E and F count it by one of :data:`RULES`, from the csv's
rule columns (``contact``, ``camera_touch``, ``camera_margin``, ``body_overlap``) where the
row has them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

import hector
from experiments.study.plumbing import POINTS, ROOT, Study, read_rows

#: the default reading's candidate, in every panel's study
FIG3_CANDIDATE = "stretched_opposite_comanv"
#: the studies behind each panel with physical obstacles (docs/reproduction/<study>.csv)
FIG3_STUDIES = {
    "grid": "grid_stretched",
    "claims": "claims_stretched",
    "cluttered": "cluttered_stretched",
    "forest": "forest_stretched",
}
#: where the obstacles live (``world.obstacles``) -> the studies behind each panel
FIG3_READINGS = {
    "physical": FIG3_STUDIES,
    "rendered": {
        "grid": "grid_rendered",
        "claims": "claims_rendered",
        "cluttered": "cluttered_rendered",
        "forest": "forest_rendered",
    },
}
#: the paper's most likely set-up: a geometric collision rule from the camera's position, a
#: renderer fed with the robot simulation's poses and a laser-scan forest
DEFAULT_READING = "rendered"
READING_TEXT = {"physical": "obstacles physical", "rendered": "obstacles rendered only"}
#: the collision rules panels E and F can count a run by -> the figure's words for them
RULES = {
    "contact_or_touch": "contact or camera touching",
    "camera_margin": "camera within 0.5 m of a surface",
    "body_overlap": "a link overlapping an obstacle",
}
#: the runs' own stop rule (:data:`~experiments.study.plumbing.CLUTTER_RULES`)
DEFAULT_RULE = "contact_or_touch"
#: Fig. 3A-D's margin [m] from an obstacle's surface, for rows without a camera_margin column
CAMERA_MARGIN_M = 0.5
FAILED_OUTCOMES = ("error", "fault")
DOCS = ROOT / "docs" / "reproduction"
#: the committed trajectories: docs/reproduction/trajectories/<study>.csv (point, seed, t, x, y)
TRAJECTORIES = DOCS / "trajectories"
#: the committed trajectories' sample spacing [s] (the body pose is sampled every 10 ms)
TRAJECTORY_STEP_S = 0.25
#: what the paper reports per panel (Meyer et al. 2016, Fig. 3 and its text)
PAPER = {"B": "10/10", "C": "10/10", "D": "10/10", "E": "9/9", "F": "5/5"}
#: panels E and F: letter -> (study kind, label)
CLUTTER_PANELS = {"E": ("cluttered", "cluttered room"), "F": ("forest", "forest stand-in")}


class PanelData(NamedTuple):
    """One trajectory panel's runs: the csv rows and the paths that exist for them."""

    rows: list[dict]  #: the study's rows of this panel (one per run)
    paths: dict[tuple[str, int], np.ndarray]  #: (point, seed) -> (n, 2) body x, y [m]


def downsample(t_s: np.ndarray, xy: np.ndarray, step_s: float = TRAJECTORY_STEP_S) -> np.ndarray:
    """Rows (t [s], x [m], y [m]) of a path at ``step_s`` spacing, its last sample kept."""
    if len(t_s) == 0:
        return np.zeros((0, 3))
    index = np.unique(
        np.append(np.searchsorted(t_s, np.arange(t_s[0], t_s[-1], step_s)), len(t_s) - 1)
    )
    return np.column_stack([t_s[index], xy[index]])


def read_trajectories(path: Path) -> dict[tuple[str, int], np.ndarray]:
    """A committed trajectories file: (point, seed) -> (n, 2) x, y [m]."""
    out: dict[tuple[str, int], list] = {}
    for row in read_rows(path):
        out.setdefault((row["point"], int(row["seed"])), []).append(
            (float(row["x_m"]), float(row["y_m"]))
        )
    return {key: np.array(points) for key, points in out.items()}


def write_trajectories(path: Path, runs: dict[tuple[str, int], np.ndarray]) -> None:
    """``runs``: (point, seed) -> (n, 3) t, x, y rows (:func:`downsample`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as stream:
        stream.write("point,seed,t_s,x_m,y_m\n")
        for (point, seed), rows in sorted(runs.items()):
            for t, x, y in rows:
                stream.write(f"{point},{seed},{t:.2f},{x:.4f},{y:.4f}\n")


#: how far a re-run's path length and clearance may lie from the committed row's, relative:
#: on another CPU (same pinned versions) the last one or two of 16 digits differ (about 1e-15;
#: a run that went another way differs by 1e-6 or more); on the same CPU they are equal
ACROSS_CPUS_RTOL = 1e-12


def _same_run(a: dict, b: dict) -> bool:
    """Two rows of one run agree by the rule that holds across CPUs (docs/reproduction.md,
    "Exact where"): the same outcome and simulated time, exactly; path length and camera
    clearance within :data:`ACROSS_CPUS_RTOL` (on one CPU they are bit for bit)."""
    if a["outcome"] != b["outcome"] or _number(a, "simulated_time_s") != _number(
        b, "simulated_time_s"
    ):
        return False
    for key in ("path_length_m", "min_camera_clearance_m"):
        x, y = _number(a, key), _number(b, key)
        if math.isnan(x) != math.isnan(y):
            return False
        if not math.isnan(x) and not math.isclose(x, y, rel_tol=ACROSS_CPUS_RTOL, abs_tol=0.0):
            return False
    return True


def _number(row: dict, key: str) -> float:
    try:
        return float(row.get(key) or "nan")
    except ValueError:
        return float("nan")


def figure3_data(
    source: Path | None,
    save_to: Path | None = None,
    committed_dir: Path | None = None,
    obstacles: str = "physical",
    studies: dict[str, str] | None = None,
) -> dict[str, PanelData | list[dict]]:
    """Each panel's rows and paths for one reading (:data:`FIG3_READINGS`): from the committed
    csvs and trajectories (``source`` None; ``committed_dir``, default :data:`DOCS`), or from
    the studies' run folders under ``source`` (a fresh study), named by ``studies`` (kind ->
    study name; default the reading's own names); a panel whose study is not under ``source``
    is drawn from the committed csv, and a line says so. ``save_to``: a folder
    (:data:`TRAJECTORIES`) for the fresh paths of the runs that agree with the committed rows
    (by :func:`_same_run`'s rule), so that the figure draws from the repository next time. A
    study with no csv gives a panel without rows."""
    committed_dir = DOCS if committed_dir is None else committed_dir
    data: dict[str, PanelData | list[dict]] = {}
    for kind, name in FIG3_READINGS[obstacles].items():
        committed = [
            r for r in read_rows(committed_dir / f"{name}.csv") if r["candidate"] == FIG3_CANDIDATE
        ]
        fresh = (studies or {}).get(kind, name)
        fresh_csv = source / fresh / "results.csv" if source is not None else None
        rows = committed
        paths: dict[tuple[str, int], np.ndarray] = {}
        if fresh_csv is not None and fresh_csv.is_file():
            rows, paths = _fresh_panel(source, fresh, kind == "grid", committed, save_to, name)
        else:
            if fresh_csv is not None:
                print(
                    f"{kind}: no study {fresh} under {source}: drawn from the committed {name}.csv"
                )
            if (committed_dir / "trajectories" / f"{name}.csv").is_file():
                paths = read_trajectories(committed_dir / "trajectories" / f"{name}.csv")
        data[kind] = rows if kind == "grid" else PanelData(rows, paths)
    return data


def _fresh_panel(
    source: Path,
    name: str,
    grid: bool,
    committed: list[dict],
    save_to: Path | None,
    committed_name: str,
) -> tuple[list[dict], dict[tuple[str, int], np.ndarray]]:
    """A fresh study ``name``'s rows and paths (none for the grid), and, into ``save_to``
    under the committed study's name, the downsampled paths of the runs that are the committed
    rows' runs."""
    study = Study(source, name)
    rows = [r for r in read_rows(study.results) if r["candidate"] == FIG3_CANDIDATE]
    paths: dict[tuple[str, int], np.ndarray] = {}
    keep = {}
    for row in rows:
        folder = study.folder.joinpath(*study.run_key(row["run_dir"]))
        if grid or not (folder / "trajectory.csv").is_file():
            continue
        trajectory = hector.load_run(folder).trajectory
        key = (row["point"], int(row["seed"]))
        paths[key] = trajectory.xy
        match = [c for c in committed if (c["point"], int(c["seed"])) == key]
        if match and _same_run(match[0], row):
            keep[key] = downsample(trajectory.t_s, trajectory.xy)
        else:
            print(
                f"{name} {key}: not the committed run (its outcome or time differs, or its path "
                f"or clearance by more than {ACROSS_CPUS_RTOL:g}): not saved"
            )
    if save_to is not None and keep:
        write_trajectories(save_to / f"{committed_name}.csv", keep)
        print(f"wrote {save_to / f'{committed_name}.csv'} ({len(keep)} runs)")
    return rows, paths


# ------------------------------------------------------------------ the per-panel counts (pure)


def _flag(row: dict, column: str) -> bool | None:
    """A rule column's cell: True or False, None where the row has no value (an older csv
    without the column, or a rule the run could not tell, e.g. contact without physics)."""
    return {"true": True, "false": False}.get(str(row.get(column) or "").strip().lower())


def rule_hit(row: dict, rule: str) -> bool | None:
    """Whether ``rule`` (:data:`RULES`) counts the run as a collision; None where its row
    cannot tell. ``contact_or_touch``: the contact or camera_touch column, else (an older csv)
    the run's outcome, which that rule decided; ``camera_margin``: its column, else
    min_camera_clearance_m < 0.5 m; ``body_overlap``: its column, else (an older csv: physical
    obstacles, runs stopped on contact) whether a contact ended the run."""
    if rule == "contact_or_touch":
        flags = [_flag(row, "contact"), _flag(row, "camera_touch")]
        if any(flag is not None for flag in flags):
            return any(flags)
        return row.get("outcome") == "collision"
    if rule == "camera_margin":
        flag = _flag(row, "camera_margin")
        if flag is not None:
            return flag
        clearance = row.get("min_camera_clearance_m")
        return None if clearance in (None, "") else float(clearance) < CAMERA_MARGIN_M
    if rule == "body_overlap":
        flag = _flag(row, "body_overlap")
        if flag is None and not row.get("obstacles") and row.get("outcome"):
            # an older csv, from physical obstacles and runs that stop on contact: a link
            # overlaps an obstacle exactly when it touches one, which ended the run
            return row.get("collided_with") == "contact"
        return flag
    raise ValueError(f"unknown collision rule {rule!r} (one of {', '.join(RULES)})")


def classify(row: dict, rule: str | None = None) -> str:
    """A run in a panel: ``goal`` (reached the goal, no collision by ``rule``), ``collision``
    (``rule`` holds), ``other`` (time limit, another stop, a failed run) or ``unknown`` (its row
    does not report ``rule``). ``rule`` None: the run's outcome (the scenario's own rule)."""
    outcome = row.get("outcome")
    if rule is None or outcome in FAILED_OUTCOMES:
        return {"goal_reached": "goal", "collision": "collision"}.get(outcome, "other")
    hit = rule_hit(row, rule)
    if hit is None:
        return "unknown"
    if hit:
        return "collision"
    return "goal" if outcome == "goal_reached" else "other"


class Count(NamedTuple):
    """One trajectory panel's runs by :func:`classify`."""

    runs: int
    goal: int
    collision: int
    unknown: int = 0


def count(rows: list[dict], rule: str | None = None) -> Count:
    classes = [classify(row, rule) for row in rows]
    return Count(len(rows), *(classes.count(c) for c in ("goal", "collision", "unknown")))


def panel_counts(data: dict, rule: str = DEFAULT_RULE) -> dict[str, Count]:
    """B-D by the run's outcome (the scenario's rule), E and F by ``rule`` (:data:`RULES`)."""
    claims: PanelData = data["claims"]
    counts = {p: count([r for r in claims.rows if r["point"] == p]) for p in ("B", "C", "D")}
    for letter, (kind, _) in CLUTTER_PANELS.items():
        counts[letter] = count(data[kind].rows, rule)
    return counts


class GridCount(NamedTuple):
    """Panel A: runs, (g, n0) points, trials, points reaching the goal in every trial."""

    runs: int
    points: int
    trials: int
    goal_points: int


def grid_table(rows: list[dict]) -> tuple[list, list[dict]]:
    """A grid study's rows as :mod:`orchestrator.sweep`'s heatmap takes them, and its axes."""
    from orchestrator.sweep import Axis

    table_rows = [
        {
            "gain": float(r["gain"]),
            "threshold": float(r["threshold"]),
            "outcome": r["outcome"],
            "path_length_m": float(r["path_length_m"] or "nan"),
        }
        for r in rows
    ]
    gains = sorted({r["gain"] for r in table_rows})
    thresholds = sorted({r["threshold"] for r in table_rows})
    return [Axis("gain", tuple(gains)), Axis("threshold", tuple(thresholds))], table_rows


def grid_count(rows: list[dict]) -> GridCount:
    """Panel A's count: a point reaches the goal when every trial did (as the heatmap)."""
    from orchestrator.sweep import point_outcomes

    axes, table_rows = grid_table(rows)
    cells = point_outcomes(axes, table_rows)
    goal = sum(cell == "goal" for cell in cells.values())
    return GridCount(len(rows), len(cells), len({r["seed"] for r in rows}), goal)


def figure3_titles(
    data: dict, obstacles: str = "physical", rule: str = DEFAULT_RULE
) -> dict[str, str]:
    """Each panel's title (A-F) with its count, and the figure's (``suptitle``: the reading
    and the rule of E/F). A panel without runs names the study it lacks."""
    studies = FIG3_READINGS[obstacles]
    titles = {}
    if data["grid"]:
        g = grid_count(data["grid"])
        titles["A"] = (
            f"A  {g.runs} runs ({g.points} points x {g.trials} trials): {g.goal_points} points "
            "reach\nthe goal in every trial (colour); x: a trial collided"
        )
    else:
        titles["A"] = f"A  gain x threshold grid: no runs ({studies['grid']})"
    counts = panel_counts(data, rule)
    for point in ("B", "C", "D"):
        gain, threshold = POINTS[point]
        c = counts[point]
        if not c.runs:
            text = f"no runs ({studies['claims']})"
        elif point == "C":
            text = f"{c.collision}/{c.runs} collide"
        else:
            text = f"{c.goal}/{c.runs} reach the goal"
        titles[point] = f"{point}  g {gain:g}, n0 {threshold:g}: {text} (paper: {PAPER[point]})"
    for letter, (kind, label) in CLUTTER_PANELS.items():
        text = _clutter_count_text(counts[letter], rule, studies[kind])
        titles[letter] = f"{letter}  {label}: {text} (paper: {PAPER[letter]})"
    titles["suptitle"] = figure3_suptitle(obstacles, rule)
    return titles


def _clutter_count_text(c: Count, rule: str, study: str) -> str:
    if not c.runs:
        return f"no runs ({study})"
    if c.unknown == c.runs:
        return f"{c.runs} runs, none of their rows reports {rule}"
    known = c.runs - c.unknown
    if c.unknown:
        return f"{c.goal}/{known} reach the goal ({c.unknown} rows without {rule})"
    return f"{c.goal}/{known} reach the goal"


def figure3_suptitle(obstacles: str, rule: str) -> str:
    return (
        f"Meyer et al. 2016, Fig. 3, {READING_TEXT[obstacles]}; E/F collision: {RULES[rule]}\n"
        "hector-cosim's default reading (g gain, n0 threshold; solid: goal, dotted: collision, "
        "x where it stopped the run; dashed: time limit)"
    )
