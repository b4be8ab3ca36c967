"""The reproduction study of Meyer et al. 2016, Fig. 3 (docs/reproduction.md has the results).

Every run is one :func:`hector.run` (in-process, images left out of the recording, each in a
child process of its own: ``isolate=True``); rows are appended to ``<out>/<study>/results.csv``
as runs finish, and a rerun of the same command skips the runs already in that file, so a
study cut short resumes where it stopped.

    python experiments/reproduction.py figure3 --out docs/fig3.png   # Fig. 3A-F, committed data

    python experiments/reproduction.py screen  --seeds 3     # every candidate reading at B, C, D
    python experiments/reproduction.py claims  --candidates opposite_comanv --seeds 10
    python experiments/reproduction.py grid    --candidate opposite_comanv --trials 3
    python experiments/reproduction.py cluttered --candidates opposite_comanv --trials 3
    python experiments/reproduction.py forest  --candidates opposite_comanv --trials 5
    python experiments/reproduction.py worlds  --worlds 100   # random cluttered worlds, S2
    python experiments/reproduction.py posture --seeds 20    # initial heading spread
    python experiments/reproduction.py table   --study screen   # markdown tables of a study

Points (paper Fig. 3B-D, single cylinder): B = (g 10, n0 0) must reach the goal on long,
erratic paths; C = (g 10, n0 20) must collide; D = (g 1, n0 12) must reach the goal without
collision on a short path (<= 13 m here; the direct path is 10 m).
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
import statistics
import sys
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import hector  # noqa: E402
from orchestrator.sweep import FIELDS  # noqa: E402

SINGLE = ROOT / "scenarios" / "single_cylinder.yaml"
CLUTTERED = ROOT / "scenarios" / "cluttered.yaml"
FOREST = ROOT / "scenarios" / "forest.yaml"

#: the readings of the paper's ambiguous text, as vision parameter overrides. Every candidate
#: names each reading option explicitly (the camera-azimuth ones included), so a candidate
#: means the same runs whatever the component's defaults are.
_CAMERA = {"comanv_azimuth": "camera"}
_STRETCHED = {"comanv_azimuth": "stretched"}
CANDIDATES: dict[str, dict[str, str]] = {
    "negated_gamma": {"cad_reading": "negated_scaled", "averaging": "gamma_circular", **_CAMERA},
    "negated_comanv": {"cad_reading": "negated_scaled", "averaging": "comanv", **_CAMERA},
    "opposite_gamma": {"cad_reading": "opposite_scaled", "averaging": "gamma_circular", **_CAMERA},
    "opposite_comanv": {"cad_reading": "opposite_scaled", "averaging": "comanv", **_CAMERA},
    "negated_gamma_recursive": {
        "cad_reading": "negated_scaled",
        "averaging": "gamma_circular",
        "filters": "recursive",
        **_CAMERA,
    },
    "opposite_comanv_recursive": {
        "cad_reading": "opposite_scaled",
        "averaging": "comanv",
        "filters": "recursive",
        **_CAMERA,
    },
    "unscaled_opposite_comanv": {"cad_reading": "opposite", "averaging": "comanv", **_CAMERA},
    # the field of view spread over a full circle before eq. 2 (BIVAC's EMD.py, Bertrand et al.)
    "stretched_opposite_comanv": {
        "cad_reading": "opposite_scaled",
        "averaging": "comanv",
        **_STRETCHED,
    },
    "stretched_opposite_gamma": {
        "cad_reading": "opposite_scaled",
        "averaging": "gamma_circular",
        **_STRETCHED,
    },
    # perception out of the question: the same controller on the true nearness / ideal flow
    "stretched_true_nearness": {
        "cad_reading": "opposite_scaled",
        "averaging": "comanv",
        "nearness_source": "true_nearness",
        **_STRETCHED,
    },
    "stretched_true_flow": {
        "cad_reading": "opposite_scaled",
        "averaging": "comanv",
        "nearness_source": "true_flow",
        **_STRETCHED,
    },
}
#: the connections the true front ends (``nearness_source``) add to a scenario
TRUE_SOURCE_CONNECTIONS = (
    {"from": "renderer.distance", "to": "vision.distance"},
    {"from": "dynamics.camera_pose", "to": "vision.camera_pose"},
)
#: Fig. 3E starts of scenarios/cluttered.yaml (goal (10, 0))
STARTS = {"S1": "[-10, 7.5]", "S2": "[-10, 0]", "S3": "[-10, -7.5]"}
#: the paper's three single-cylinder claims: name -> (gain g, threshold n0)
POINTS = {"B": (10.0, 0.0), "C": (10.0, 20.0), "D": (1.0, 12.0)}
COLUMNS = ("study", "candidate", "scenario", "point", "gain", "threshold", "start", "seed")
SHORT_PATH_M = 13.0


def overrides_of(candidate: str) -> list[str]:
    return [f"vision.{key}={value}" for key, value in CANDIDATES[candidate].items()]


@functools.cache
def scenario_for(candidate: str, scenario: Path, folder: Path) -> Path:
    """The scenario file a candidate runs: ``scenario`` itself, or, for a true front end, a copy
    in ``folder`` with :data:`TRUE_SOURCE_CONNECTIONS` added (nothing else changed; relative
    mesh paths are made absolute, since the copy lives elsewhere: the same files). Written once
    per (candidate, scenario, folder), however many jobs of a study use it."""
    if CANDIDATES[candidate].get("nearness_source", "emd") == "emd":
        return scenario
    import yaml

    data = yaml.safe_load(scenario.read_text())
    for mesh in data.get("world", {}).get("meshes", []):
        mesh["path"] = str((scenario.parent / mesh["path"]).resolve())
    data["connections"] = list(data["connections"]) + [dict(c) for c in TRUE_SOURCE_CONNECTIONS]
    data["name"] = f"{data['name']}_{CANDIDATES[candidate]['nearness_source']}"
    folder.mkdir(parents=True, exist_ok=True)
    derived = folder / f"{scenario.stem}_{CANDIDATES[candidate]['nearness_source']}.yaml"
    derived.write_text(
        f"# {scenario.name} with the true front end's connections added "
        "(experiments/reproduction.py scenario_for)\n" + yaml.safe_dump(data, sort_keys=False)
    )
    return derived


class Study:
    """Runs jobs in parallel and appends each finished run to ``results.csv`` at once."""

    def __init__(self, out: Path, name: str, extra_overrides: list[str] | None = None):
        """``extra_overrides``: ``--set`` items added to every run of the study (a variant of
        the candidates, e.g. ``vision.translation_frames=40``; name the study after it)."""
        self.extra_overrides = list(extra_overrides or [])
        self.folder = out / name
        self.folder.mkdir(parents=True, exist_ok=True)
        self.results = self.folder / "results.csv"
        self.lock = threading.Lock()
        self.keys = list(COLUMNS) + list(FIELDS) + ["run_dir", "error"]
        self.done = {self.run_key(row["run_dir"]) for row in read_rows(self.results)}

    def run_key(self, run_dir) -> tuple[str, ...]:
        """A run's folder relative to the study's folder: what identifies a run in
        ``results.csv`` wherever the repository (or the copied csv) lives now."""
        parts = Path(run_dir).parts
        if self.folder.name not in parts:
            return parts
        last = len(parts) - 1 - parts[::-1].index(self.folder.name)
        return parts[last + 1 :]

    def run(self, jobs: list[dict], workers: int) -> None:
        todo = [j for j in jobs if self.run_key(j["run_dir"]) not in self.done]
        print(f"{self.folder.name}: {len(jobs)} runs, {len(jobs) - len(todo)} already done")
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(self._one, job): job for job in todo}
            for index, future in enumerate(as_completed(futures), 1):
                row = future.result()
                print(
                    f"[{index}/{len(todo)}] {row['candidate']} {row['point']} seed {row['seed']}: "
                    f"{row['outcome']} path {_num(row.get('path_length_m'))} m "
                    f"t {_num(row.get('simulated_time_s'))} s "
                    f"clearance {_num(row.get('min_camera_clearance_m'))} m",
                    flush=True,
                )

    def _one(self, job: dict) -> dict:
        overrides = job["overrides"] + self.extra_overrides
        row = run_row(job["scenario"], Path(job["run_dir"]), job["seed"], overrides)
        row = {**{k: job.get(k, "") for k in COLUMNS}, **row}
        row["scenario"] = Path(job["scenario"]).stem
        with self.lock:
            new = not self.results.is_file()
            with open(self.results, "a", newline="") as stream:
                writer = csv.DictWriter(stream, fieldnames=self.keys, extrasaction="ignore")
                if new:
                    writer.writeheader()
                writer.writerow(row)
        return row


def run_row(scenario: Path, run_dir: Path, seed: int, overrides: list[str]) -> dict:
    """One study run through the API, as ``results.csv`` holds it: seed, run_dir, the summary
    fields (:data:`orchestrator.sweep.FIELDS`) and, for a failed run, ``error`` (a fault's
    one line; a run that could not start is outcome ``error``)."""
    row: dict = {"seed": seed, "run_dir": str(run_dir)}
    try:
        result = hector.run(  # a run the study does again replaces its folder
            scenario,
            seed=seed,
            set=overrides,
            out=run_dir,
            record_images=False,
            isolate=True,
            force=True,
        )
    except hector.ComponentFault as fault:
        result = getattr(fault, "result", None)
        row["error"] = str(fault).splitlines()[0] if str(fault) else type(fault).__name__
        if result is None:
            return {**row, "outcome": "error"}
    except Exception as error:  # noqa: BLE001 - one run's failure is its row, not the study's
        message = str(error).splitlines()[-1] if str(error) else ""
        return {**row, "outcome": "error", "error": f"{type(error).__name__}: {message}"}
    row.update({field: result.summary.get(field) for field in FIELDS})
    return row


#: the runs of Fig. 3E/F and the random worlds stop on physical contact or the camera touching
#: an obstacle; the scenario's 0.5 m margin (Fig. 3A-D's rule) and the body's overlap are
#: reported for every run (summary ``collision_rules``, csv columns)
CLUTTER_RULES = "robot.collision_rules=[contact, camera_touch]"


def study_overrides(args) -> list[str]:
    """The overrides every run of a study gets: ``--obstacles`` (where the obstacles live,
    ``world.obstacles``), then the ``--set`` items."""
    obstacles = getattr(args, "obstacles", None)
    return ([f"world.obstacles={obstacles}"] if obstacles else []) + list(args.set)


def _num(value) -> str:
    try:
        return f"{float(value):.2f}"
    except (TypeError, ValueError):
        return "-"


def read_rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def single_cylinder_jobs(study: str, out: Path, candidates, points, seeds) -> list[dict]:
    jobs = []
    for candidate in candidates:
        for point in points:
            gain, threshold = POINTS[point]
            for seed in seeds:
                jobs.append(
                    {
                        "study": study,
                        "candidate": candidate,
                        "point": point,
                        "gain": gain,
                        "threshold": threshold,
                        "seed": seed,
                        "scenario": scenario_for(candidate, SINGLE, out / study),
                        "run_dir": out / study / candidate / point / f"seed{seed}",
                        "overrides": overrides_of(candidate)
                        + [f"vision.gain={gain}", f"vision.threshold={threshold}"],
                    }
                )
    # long runs first (B wanders for minutes, C collides early): the pool stays busy
    order = {"B": 0, "D": 1, "C": 2}
    return sorted(jobs, key=lambda j: order.get(j["point"], 3))


def score(rows: list[dict]) -> dict[str, dict]:
    """Per (candidate, point): runs, goal count, collision count, mean path of goal runs."""
    table: dict[tuple[str, str], dict] = {}
    for row in rows:
        entry = table.setdefault(
            (row["candidate"], row["point"]), {"runs": 0, "goal": 0, "collision": 0, "paths": []}
        )
        entry["runs"] += 1
        if row["outcome"] == "goal_reached":
            entry["goal"] += 1
            entry["paths"].append(float(row["path_length_m"]))
        elif row["outcome"] == "collision":
            entry["collision"] += 1
    return table


def claims_met(table, candidate: str) -> dict[str, bool]:
    def get(point):
        return table.get((candidate, point))

    b, c, d = get("B"), get("C"), get("D")
    result = {}
    if b:
        result["B"] = b["goal"] == b["runs"]
    if c:
        result["C"] = c["collision"] == c["runs"]
    if d:
        result["D"] = (
            d["goal"] == d["runs"] and bool(d["paths"]) and max(d["paths"]) <= SHORT_PATH_M
        )
    return result


def print_table(rows: list[dict]) -> None:
    table = score(rows)
    candidates = sorted({c for c, _ in table}, key=list(CANDIDATES).index)
    print("| candidate | B: g 10, n0 0 | C: g 10, n0 20 | D: g 1, n0 12 | claims met |")
    print("| --- | --- | --- | --- | --- |")
    for candidate in candidates:
        cells = []
        for point in ("B", "C", "D"):
            entry = table.get((candidate, point))
            if entry is None:
                cells.append("-")
                continue
            paths = entry["paths"]
            path = (
                f", {statistics.median(paths):.1f} m ({min(paths):.1f}-{max(paths):.1f})"
                if paths
                else ""
            )
            other = entry["runs"] - entry["goal"] - entry["collision"]
            cells.append(
                f"{entry['goal']}/{entry['runs']} goal{path}, {entry['collision']} coll."
                + (f", {other} limit" if other else "")
            )
        met = claims_met(table, candidate)
        cells.append(" ".join(p for p, ok in met.items() if ok) or "none")
        print(f"| {candidate} | " + " | ".join(cells) + " |")


def cmd_screen(args) -> None:
    seeds = range(args.seed, args.seed + args.seeds)
    candidates = args.candidates or list(CANDIDATES)
    jobs = single_cylinder_jobs(args.study, args.out, candidates, args.points, seeds)
    if args.stop_time is not None:  # a longer limit than the scenario's 240 s (claim B)
        for job in jobs:
            job["overrides"] = job["overrides"] + [f"stop_time={args.stop_time:g}"]
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_table(read_rows(study.results))


def cmd_grid(args) -> None:
    gains = [float(g) for g in range(1, 11)] if not args.gains else args.gains
    thresholds = [float(n) for n in range(0, 21)] if not args.thresholds else args.thresholds
    jobs = []
    for gain in gains:
        for threshold in thresholds:
            for trial in range(args.trials):
                seed = args.seed + trial
                point = f"g{gain:g}_n{threshold:g}"
                jobs.append(
                    {
                        "study": args.study,
                        "candidate": args.candidate,
                        "point": point,
                        "gain": gain,
                        "threshold": threshold,
                        "seed": seed,
                        "scenario": scenario_for(args.candidate, SINGLE, args.out / args.study),
                        "run_dir": args.out / args.study / point / f"seed{seed}",
                        "overrides": overrides_of(args.candidate)
                        + [f"vision.gain={gain}", f"vision.threshold={threshold}"],
                    }
                )
    # coarse to fine, trial by trial, so that a study cut short has the whole grid's shape;
    # n0 = 0 (W = 1 whatever the gain: the same run at every g) last
    jobs.sort(key=lambda j: grid_priority(j["gain"], j["threshold"], j["seed"] - args.seed))
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)


#: coarse to fine: the coarse grid first (g 1, 4, 7, 10 x n0 0, 4, ..., 20), then the points
#: between
GAIN_ORDER = [1.0, 10.0, 4.0, 7.0, 2.0, 5.0, 8.0, 3.0, 6.0, 9.0]
THRESHOLD_ORDER = [float(n) for n in (0, 20, 4, 8, 12, 16, 2, 6, 10, 14, 18)] + [
    float(n) for n in range(1, 21, 2)
]


def grid_priority(gain: float, threshold: float, trial: int) -> tuple:
    g = GAIN_ORDER.index(gain) if gain in GAIN_ORDER else len(GAIN_ORDER)
    n = THRESHOLD_ORDER.index(threshold) if threshold in THRESHOLD_ORDER else len(THRESHOLD_ORDER)
    return (trial, threshold == 0.0, max(g, n), g + n, gain, threshold)


def cmd_heatmap(args) -> None:
    """Fig. 3A from a grid study's results.csv: the heatmap (orchestrator.sweep.plot_heatmap)
    and a markdown table of the points run (goal path [m], or the outcome)."""
    from orchestrator.sweep import Axis, plot_heatmap

    rows = [
        {
            "gain": float(r["gain"]),
            "threshold": float(r["threshold"]),
            "outcome": r["outcome"],
            "path_length_m": float(r["path_length_m"] or "nan"),
            "seed": int(r["seed"]),
        }
        for r in read_rows(args.out / args.study / "results.csv")
        if args.seeds is None or int(r["seed"]) in args.seeds
    ]
    if not rows:
        raise SystemExit(
            f"{args.study}: no runs" + (f" with seeds {args.seeds}" if args.seeds else "")
        )
    gains = sorted({r["gain"] for r in rows})
    thresholds = sorted({r["threshold"] for r in rows})
    trials = len({r["seed"] for r in rows})

    def ticks(values):  # 1 rather than 1.0 on the axes
        return tuple(int(v) if v.is_integer() else v for v in values)

    axes = [Axis("gain", ticks(gains)), Axis("threshold", ticks(thresholds))]
    plot_heatmap(args.figure, axes, rows, units=["", ""])
    print(f"wrote {args.figure} ({len(rows)} runs, {len(gains)} gains x {len(thresholds)} n0)")
    print("| g \\ n0 | " + " | ".join(f"{t:g}" for t in thresholds) + " |")
    print("| --- " * (len(thresholds) + 1) + "|")
    for gain in gains:
        cells = []
        for threshold in thresholds:
            members = [r for r in rows if r["gain"] == gain and r["threshold"] == threshold]
            cells.append(grid_cell(members, trials))
        print(f"| g = {gain:g} | " + " | ".join(cells) + " |")
    if trials > 1:
        print()
        print("\n".join(grid_findings(rows)))


#: Fig. 3A regions for the outcome counts of grid_findings: name -> (gains, thresholds)
GAIN_BANDS = {"g 1-2": (1, 2), "g 3-5": (3, 5), "g 6-10": (6, 10)}
THRESHOLD_BANDS = {"n0 0": (0, 0), "n0 1-10": (1, 10), "n0 11-14": (11, 14), "n0 15-20": (15, 20)}


def grid_findings(rows: list[dict]) -> list[str]:
    """What a several-trial Fig. 3A grid says, as markdown lines: which points collide in every
    trial, how often the trials agree, the outcome counts per region (goal / time limit /
    collision), the paper's operating point (g 1, n0 12) and the shortest goal paths. ``rows``
    as cmd_heatmap builds them (gain, threshold, outcome, path_length_m, seed)."""
    seeds = sorted({r["seed"] for r in rows})
    points: dict[tuple[float, float], dict[int, dict]] = {}
    for r in rows:
        points.setdefault((r["gain"], r["threshold"]), {})[r["seed"]] = r
    complete = {p: runs for p, runs in points.items() if len(runs) == len(seeds)}
    lines = [f"- {len(rows)} runs; {len(complete)} of {len(points)} points have all "
             f"{len(seeds)} trials (seeds {', '.join(map(str, seeds))})"]  # fmt: skip
    always = sorted(p for p, runs in complete.items()
                    if all(r["outcome"] == "collision" for r in runs.values()))  # fmt: skip
    lines.append(
        f"- collide in every trial: {len(always)} points: "
        + (", ".join(f"g {g:g} / n0 {n:g}" for g, n in always) or "none")
    )
    agree = sum(len({r["outcome"] for r in runs.values()}) == 1 for runs in complete.values())
    lines.append(f"- every trial the same outcome: {agree} of {len(complete)} complete points")
    if len(seeds) >= 2:
        first, second = seeds[:2]
        both = [runs for runs in points.values() if first in runs and second in runs]
        same = sum(runs[first]["outcome"] == runs[second]["outcome"] for runs in both)
        lines.append(f"- seeds {first} and {second} agree at {same} of {len(both)} points")
    lines.append("")
    lines.append("| region (goal / limit / collision) | " + " | ".join(THRESHOLD_BANDS) + " |")
    lines.append("| --- " * (len(THRESHOLD_BANDS) + 1) + "|")
    for band, (g_low, g_high) in GAIN_BANDS.items():
        cells = []
        for n_low, n_high in THRESHOLD_BANDS.values():
            members = [r for r in rows if g_low <= r["gain"] <= g_high
                       and n_low <= r["threshold"] <= n_high]  # fmt: skip
            counts = [sum(r["outcome"] == o for r in members)
                      for o in ("goal_reached", "time_limit", "collision")]  # fmt: skip
            cells.append(" / ".join(map(str, counts)))
        lines.append(f"| {band} | " + " | ".join(cells) + " |")
    lines.append("")
    operating = points.get((1.0, 12.0), {})
    if operating:
        lines.append(
            "- g 1 / n0 12: "
            + ", ".join(_outcome_text(operating[seed]) for seed in sorted(operating))
        )
    goals = sorted((r for r in rows if r["outcome"] == "goal_reached"),
                   key=lambda r: r["path_length_m"])  # fmt: skip
    lines.append(
        "- shortest goal paths: "
        + ", ".join(
            f"{r['path_length_m']:.1f} m (g {r['gain']:g} / n0 {r['threshold']:g}, "
            f"seed {r['seed']})"
            for r in goals[:3]
        )  # fmt: skip
    )
    return lines


def _outcome_text(row: dict) -> str:
    if row["outcome"] == "goal_reached":
        return f"goal {row['path_length_m']:.1f} m (seed {row['seed']})"
    return f"{row['outcome']} (seed {row['seed']})"


def grid_cell(members: list[dict], trials: int = 1) -> str:
    """One grid point's table cell. One trial per point: its goal path [m], ``x`` (collision)
    or ``limit`` (240 s without the goal). Several (``trials`` > 1): the mean goal path with
    goals/trials run, then ``xK`` for K collisions; ``limit (n)`` when none of the n trials run
    reached the goal or collided."""
    if not members:
        return ""
    goals = [r["path_length_m"] for r in members if r["outcome"] == "goal_reached"]
    collisions = sum(r["outcome"] == "collision" for r in members)
    if trials == 1:
        return f"{goals[0]:.1f}" if goals else ("x" if collisions else "limit")
    parts = [f"{statistics.mean(goals):.1f} ({len(goals)}/{len(members)})"] if goals else []
    if collisions:
        parts.append(f"x{collisions}/{len(members)}" if not goals else f"x{collisions}")
    return " ".join(parts) or f"limit ({len(members)})"


def cmd_cluttered(args) -> None:
    """Fig. 3E: starts S1-S3 x trials; the run stops on physical contact or the camera touching
    an obstacle (:data:`CLUTTER_RULES`); every other rule is reported."""
    jobs = []
    for candidate in args.candidates or ["negated_gamma"]:
        for start, position in STARTS.items():
            for trial in range(args.trials):
                seed = args.seed + trial
                jobs.append(
                    {
                        "study": args.study,
                        "candidate": candidate,
                        "point": start,
                        "gain": 1.0,
                        "threshold": 12.0,
                        "start": start,
                        "seed": seed,
                        "scenario": scenario_for(candidate, CLUTTERED, args.out / args.study),
                        "run_dir": args.out / args.study / candidate / start / f"seed{seed}",
                        "overrides": overrides_of(candidate)
                        + [f"world.start.position={position}", CLUTTER_RULES],
                    }
                )
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_cluttered(read_rows(study.results))


def cmd_forest(args) -> None:
    """Fig. 3F stand-in: trials from the one start; contact-only stop, as for cluttered."""
    jobs = []
    for candidate in args.candidates or ["opposite_comanv"]:
        for trial in range(args.trials):
            seed = args.seed + trial
            jobs.append(
                {
                    "study": args.study,
                    "candidate": candidate,
                    "point": "S",
                    "gain": 1.0,
                    "threshold": 12.0,
                    "start": "S",
                    "seed": seed,
                    "scenario": scenario_for(candidate, FOREST, args.out / args.study),
                    "run_dir": args.out / args.study / candidate / f"seed{seed}",
                    "overrides": overrides_of(candidate) + [CLUTTER_RULES],
                }
            )
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_cluttered(read_rows(study.results))


def cmd_worlds(args) -> None:
    """Random cluttered worlds: the cluttered room with layout seeds 0..N-1 (start S2), one run
    each, for every candidate; contact-only stop, camera rule from the clearance."""
    jobs = []
    for candidate in args.candidates or ["negated_gamma", "opposite_comanv"]:
        for world_seed in range(args.first, args.first + args.worlds):
            jobs.append(
                {
                    "study": args.study,
                    "candidate": candidate,
                    "point": f"world{world_seed}",
                    "gain": 1.0,
                    "threshold": 12.0,
                    "start": "S2",
                    "seed": args.seed,
                    "scenario": scenario_for(candidate, CLUTTERED, args.out / args.study),
                    "run_dir": args.out / args.study / candidate / f"world{world_seed}",
                    "overrides": overrides_of(candidate)
                    + [f"world.random_cylinders.seed={world_seed}", CLUTTER_RULES],
                }
            )
    # interleave the candidates so that a study cut short has both
    jobs.sort(key=lambda j: (j["point"], j["candidate"]))
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_worlds(read_rows(study.results))


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def print_worlds(rows: list[dict]) -> None:
    print("| candidate | worlds | goal (contact rule) | 95 % CI | goal (camera rule) | 95 % CI |")
    print("| --- | --- | --- | --- | --- | --- |")
    for candidate in sorted({r["candidate"] for r in rows}, key=list(CANDIDATES).index):
        mine = [r for r in rows if r["candidate"] == candidate]
        contact = sum(r["outcome"] == "goal_reached" for r in mine)
        camera = sum(
            r["outcome"] == "goal_reached" and float(r["min_camera_clearance_m"]) >= 0.5
            for r in mine
        )
        n = len(mine)
        cells = []
        for k in (contact, camera):
            low, high = wilson_interval(k, n)
            cells += [f"{k}/{n} = {100 * k / n:.0f} %", f"{100 * low:.0f}-{100 * high:.0f} %"]
        print(f"| {candidate} | {n} | " + " | ".join(cells) + " |")


def exact_mcnemar(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value of the discordant pairs (binomial, p = 1/2)."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(only_a, only_b) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def paired_worlds(rows_a: list[dict], rows_b: list[dict], camera_rule: bool = False) -> dict:
    """Goal outcomes of two random-world studies on their common layouts (``point``):
    counts of layouts where both, only the first, only the second or neither reached the goal
    (contact rule, or also keeping the 0.5 m camera margin), and the exact McNemar p."""

    def goals(rows):
        return {
            r["point"]: r["outcome"] == "goal_reached"
            and (not camera_rule or float(r["min_camera_clearance_m"]) >= 0.5)
            for r in rows
        }

    a, b = goals(rows_a), goals(rows_b)
    common = sorted(set(a) & set(b))
    both = sum(a[p] and b[p] for p in common)
    only_a = sum(a[p] and not b[p] for p in common)
    only_b = sum(b[p] and not a[p] for p in common)
    return {
        "layouts": len(common),
        "both": both,
        "only_first": only_a,
        "only_second": only_b,
        "neither": len(common) - both - only_a - only_b,
        "p": exact_mcnemar(only_a, only_b),
    }


def cmd_paired(args) -> None:
    """Pair a random-world study's runs (``--study``, one candidate) with another's
    (``--against`` csv, its ``--against-candidate``) layout by layout."""
    mine = read_rows(args.out / args.study / "results.csv")
    other = [r for r in read_rows(args.against) if r["candidate"] == args.against_candidate]
    for rule, camera in (("contact rule", False), ("camera rule", True)):
        r = paired_worlds(mine, other, camera)
        print(
            f"{rule}: {r['layouts']} layouts: both {r['both']}, only {args.study} "
            f"{r['only_first']}, only {args.against_candidate} {r['only_second']}, neither "
            f"{r['neither']}; exact McNemar p = {r['p']:.3g}"
        )


def print_cluttered(rows: list[dict]) -> None:
    print("| candidate | start | seed | outcome (contact rule) | camera rule (0.5 m) | path [m] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for row in rows:
        clearance = float(row["min_camera_clearance_m"] or math.inf)
        camera = "collision" if clearance < 0.5 else row["outcome"]
        print(
            f"| {row['candidate']} | {row['point']} | {row['seed']} | {row['outcome']} | "
            f"{camera} (min {clearance:.2f} m) | {_num(row['path_length_m'])} |"
        )


def cmd_table(args) -> None:
    rows = read_rows(args.out / args.study / "results.csv")
    if rows and rows[0]["point"].startswith("world"):
        print_worlds(rows)
    elif rows and rows[0]["scenario"].startswith(("cluttered", "forest")):
        print_cluttered(rows)
    else:
        print_table(rows)


def collision_anatomy(run_dir: Path) -> dict:
    """What a collision run hit and how: the obstacle and its radius, the vision phase at the
    end (translation or rotation on the spot), the camera's clearance from that obstacle's
    surface then, the simulated time and path. From the run's summary and recording alone.
    The obstacle is the one the camera rule names, or, for a physical contact, the one the
    dynamics reports touching at the end (``collision_obstacle``), which need not be the one
    the camera came nearest to during the run."""
    import json

    from components.sdk.problems import ProblemsError
    from components.world import parse_world
    from orchestrator.recording import read_metadata

    run = hector.load_run(run_dir)
    summary = run.summary
    scenario = read_metadata(run.recording)["scenario"]
    resolved = json.loads(scenario["resolved"])
    # meshes (the forest's trunks) are named relative to the scenario's folder
    world, problems = parse_world(resolved["world"], base_dir=Path(scenario["file"]).parent)
    if problems:
        raise ProblemsError(problems)
    name = summary.get("collided_with")
    if name in (None, "", "contact"):  # physical contact: what the dynamics touched last
        touched = run.signals("dynamics.collision_obstacle").values
        index = int(np.ravel(touched[-1])[0]) if len(touched) else -1
        name = world.obstacle_names()[index] if index >= 0 else summary.get("nearest_obstacle")
    cylinder = next((c for c in world.cylinders if c.name == name), None)
    camera = run.signals("dynamics.camera_pose").values[-1]
    clearance = (
        math.hypot(camera[0] - cylinder.center[0], camera[1] - cylinder.center[1]) - cylinder.radius
        if cylinder is not None
        else float("nan")
    )
    phase = [int(value) for value in np.ravel(run.signals("vision.phase").values)]
    return {
        "obstacle": name,
        "radius_m": cylinder.radius if cylinder is not None else float("nan"),
        "phase": "rotation" if phase and phase[-1] == 1 else "translation",
        "camera_clearance_m": clearance,
        "t_s": summary["simulated_time_s"],
        "path_m": summary["path_length_m"],
    }


def cmd_anatomy(args) -> None:
    """Per collision run of a study: obstacle, radius, phase, camera clearance (markdown), and
    the counts: collisions while turning on the spot, and with a thin cylinder (r < 0.5 m)."""
    study = Study(args.out, args.study)
    rows = [r for r in read_rows(study.results) if r["outcome"] == "collision"]
    print("| candidate | point | seed | obstacle (r) | phase | camera clearance | t | path |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    anatomies = []
    missing = []  # rows whose run folder is not here (only the csv was kept or copied)
    for row in rows:
        run_dir = study.folder.joinpath(*study.run_key(row["run_dir"]))
        if not (run_dir / "summary.json").is_file() or not (run_dir / "recording.mcap").is_file():
            missing.append(row["point"] if row["point"] else row["seed"])
            continue
        a = collision_anatomy(run_dir)
        anatomies.append(a)
        print(
            f"| {row['candidate']} | {row['point']} | {row['seed']} | {a['obstacle']} "
            f"({a['radius_m']:.2f} m) | {a['phase']} | {a['camera_clearance_m']:.2f} m | "
            f"{a['t_s']:.1f} s | {a['path_m']:.1f} m |"
        )
    rotating = sum(a["phase"] == "rotation" for a in anatomies)
    thin = sum(a["radius_m"] < 0.5 for a in anatomies)
    print(
        f"\n{len(anatomies)} collisions: {rotating} while turning on the spot, "
        f"{thin} with a cylinder of r < 0.5 m"
    )
    if missing:
        print(
            f"left out {len(missing)} collision runs whose run folder is not under "
            f"{study.folder} (only their csv rows are): {', '.join(missing)}"
        )


def cmd_trajectories(args) -> None:
    """One figure per (candidate, point) of a study: its trials' body paths (as Fig. 3B-F),
    ``<figures>/<point>_<candidate>.png``."""
    import shutil
    import tempfile

    from orchestrator.sweep import plot_point_trajectories

    study = Study(args.out, args.study)
    groups: dict[tuple[str, str], list[dict]] = {}
    for row in read_rows(study.results):
        row = {**row, "run_dir": str(study.folder.joinpath(*study.run_key(row["run_dir"])))}
        groups.setdefault((row["candidate"], row["point"]), []).append(row)
    args.figures.mkdir(parents=True, exist_ok=True)
    for (candidate, point), rows in sorted(groups.items()):
        rows.sort(key=lambda r: int(r["seed"]))
        with tempfile.TemporaryDirectory() as tmp:
            plot_point_trajectories(Path(tmp), rows, {"candidate": candidate, "point": point})
            target = args.figures / f"{point}_{candidate}.png"
            shutil.copyfile(Path(tmp) / "trajectories.png", target)
        print(f"wrote {target} ({len(rows)} runs)")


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


# --------------------------------------------------------------------------- Fig. 3 as one figure

#: the default reading's studies behind each panel of Fig. 3 (docs/reproduction/<study>.csv)
FIG3_CANDIDATE = "stretched_opposite_comanv"
FIG3_STUDIES = {
    "grid": "grid_stretched",
    "claims": "claims_stretched",
    "cluttered": "cluttered_stretched",
    "forest": "forest_stretched",
}
DOCS = ROOT / "docs" / "reproduction"
#: the committed trajectories: docs/reproduction/trajectories/<study>.csv (point, seed, t, x, y)
TRAJECTORIES = DOCS / "trajectories"
#: the committed trajectories' sample spacing [s] (the body pose is sampled every 10 ms)
TRAJECTORY_STEP_S = 0.25
#: what the paper reports per panel (Meyer et al. 2016, Fig. 3 and its text)
PAPER = {"B": "10/10", "C": "10/10", "D": "10/10", "E": "9/9", "F": "5/5"}
FRESH = "python experiments/reproduction.py figure3 --fresh"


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


def _same_run(a: dict, b: dict) -> bool:
    """Two rows of one run agree on what the study measured (outcome, path, time)."""
    if a["outcome"] != b["outcome"]:
        return False
    return all(
        float(a[key] or "nan") == float(b[key] or "nan")
        for key in ("path_length_m", "simulated_time_s")
    )


def figure3_data(
    source: Path | None, save_to: Path | None = None, committed_dir: Path = DOCS
) -> dict[str, PanelData | list[dict]]:
    """Each panel's rows and paths: from the committed csvs and trajectories (``source`` None),
    or from the studies' run folders under ``source`` (a fresh study). ``save_to``: a folder
    (:data:`TRAJECTORIES`) for the fresh paths of the runs that agree with the committed rows
    (outcome, path length and time to the last digit), so that the figure draws from the
    repository next time."""
    data: dict[str, PanelData | list[dict]] = {}
    for kind, name in FIG3_STUDIES.items():
        committed = [
            r for r in read_rows(committed_dir / f"{name}.csv") if r["candidate"] == FIG3_CANDIDATE
        ]
        fresh_csv = source / name / "results.csv" if source is not None else None
        rows = committed
        paths: dict[tuple[str, int], np.ndarray] = {}
        if fresh_csv is not None and fresh_csv.is_file():
            study = Study(source, name)
            rows = [r for r in read_rows(fresh_csv) if r["candidate"] == FIG3_CANDIDATE]
            keep = {}
            for row in rows:
                folder = study.folder.joinpath(*study.run_key(row["run_dir"]))
                if kind == "grid" or not (folder / "trajectory.csv").is_file():
                    continue
                trajectory = hector.load_run(folder).trajectory
                key = (row["point"], int(row["seed"]))
                paths[key] = trajectory.xy
                match = [c for c in committed if (c["point"], int(c["seed"])) == key]
                if match and _same_run(match[0], row):
                    keep[key] = downsample(trajectory.t_s, trajectory.xy)
                else:
                    print(f"{name} {key}: not the committed run (its row differs): not saved")
            if save_to is not None and keep:
                write_trajectories(save_to / f"{name}.csv", keep)
                print(f"wrote {save_to / f'{name}.csv'} ({len(keep)} runs)")
        elif (committed_dir / "trajectories" / f"{name}.csv").is_file():
            paths = read_trajectories(committed_dir / "trajectories" / f"{name}.csv")
        data[kind] = rows if kind == "grid" else PanelData(rows, paths)
    return data


def _draw_heatmap(axis, figure, rows: list[dict]) -> None:
    """Fig. 3A: mean path length of the goal-reaching runs per (g, n0) (a point counts when
    every trial reached the goal, as orchestrator.sweep's heatmap); collision points white
    with a black x (any trial collided), time-limit points white with a grey circle."""
    import matplotlib

    from orchestrator.sweep import Axis, mean_path_lengths, point_outcomes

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
    axes = [Axis("gain", tuple(gains)), Axis("threshold", tuple(thresholds))]
    table = mean_path_lengths(axes, table_rows)
    cells = point_outcomes(axes, table_rows)
    colours = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    image = axis.imshow(np.ma.masked_invalid(table), origin="lower", aspect="auto", cmap=colours)
    for kind, style in {
        "collision": {"marker": "x", "color": "black", "ms": 4},
        "no_goal": {"marker": "o", "color": "0.4", "mfc": "none", "ms": 4},
        "failed": {"marker": "s", "color": "red", "mfc": "none", "ms": 4},
    }.items():
        where = [(j, i) for (i, j), cell in cells.items() if cell == kind]
        if where:
            xs, ys = zip(*where, strict=True)
            axis.plot(xs, ys, ls="none", mew=1.0, **style)
    axis.set_xticks(range(0, len(thresholds), 4), [f"{t:g}" for t in thresholds[::4]])
    axis.set_yticks(range(len(gains)), [f"{g:g}" for g in gains])
    axis.set_xlabel("threshold n0")
    axis.set_ylabel("gain g")
    figure.colorbar(image, ax=axis, label="mean path to the goal [m]", fraction=0.046)
    points = len(cells)
    goal = sum(cell == "goal" for cell in cells.values())
    trials = len({r["seed"] for r in rows})
    axis.set_title(
        f"A  {len(rows)} runs ({points} points x {trials} trials): {goal} points reach\n"
        "the goal in every trial (colour); x: a trial collided",
        fontsize=9,
        loc="left",
    )


def _draw_world(axis, scenario: Path, overrides: list[str] | None = None) -> None:
    """The scene from above: room, cylinders (and the camera's collision circle where the
    scenario has a margin), the forest's trunks (their vertices within 0.3 m of the ground),
    start S and goal G."""
    from matplotlib.patches import Circle, Rectangle

    from components.world import mesh_vertices_world

    world = hector.load_scenario(scenario, set=overrides).world
    if world.room is not None:
        hx, hy = world.room.half_extents
        cx, cy = world.room.center
        axis.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fill=False, lw=1.0))
    for cylinder in world.cylinders:
        axis.add_patch(Circle(cylinder.center, cylinder.radius, color="0.35", lw=0))
        if world.collision_margin > 0:
            margin = cylinder.radius + world.collision_margin
            axis.add_patch(Circle(cylinder.center, margin, fill=False, ls="--", lw=0.8))
    for mesh in world.meshes:
        vertices = mesh_vertices_world(mesh)
        low = vertices[vertices[:, 2] < 0.3]
        axis.plot(low[:, 0], low[:, 1], ",", color="0.35")
    if world.goal is not None:
        axis.plot(*world.goal.position, "k*", ms=9)
        axis.annotate("G", world.goal.position, xytext=(4, 4), textcoords="offset points")
    axis.set_aspect("equal")
    axis.tick_params(labelsize=7)


def _draw_paths(axis, panel: PanelData, points: list[str], starts: dict[str, str]) -> int:
    """Each run's body path (goal: solid; collision: dotted, ending in an x; time limit:
    dashed); the start of each point; the number of paths drawn."""
    colours = matplotlib_colours(len(panel.rows))
    drawn = 0
    for index, row in enumerate(sorted(panel.rows, key=lambda r: (r["point"], int(r["seed"])))):
        xy = panel.paths.get((row["point"], int(row["seed"])))
        if xy is None or not len(xy):
            continue
        style = {"goal_reached": "-", "collision": ":"}.get(row["outcome"], "--")
        axis.plot(xy[:, 0], xy[:, 1], style, lw=1.0, color=colours[index])
        if row["outcome"] == "collision":
            axis.plot(*xy[-1], "x", color=colours[index], ms=5)
        drawn += 1
    for label, text in starts.items():
        x, y = (float(v) for v in text.strip("[]").split(","))
        axis.plot(x, y, "ks", ms=4)
        axis.annotate(label, (x, y), xytext=(-4, 5), textcoords="offset points", ha="right")
    return drawn


def matplotlib_colours(n: int) -> list:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def _missing(axis, what: str) -> None:
    axis.text(
        0.5,
        0.5,
        f"{what} not in the repository:\n{FRESH}\n(runs the study, then draws it)",
        transform=axis.transAxes,
        ha="center",
        va="center",
        fontsize=7,
        bbox={"facecolor": "white", "edgecolor": "0.5"},
    )


def draw_figure3(path: Path, data: dict) -> dict[str, str]:
    """Fig. 3 as the paper lays it out (A the grid; B-D the single cylinder; E the cluttered
    room; F the forest stand-in), each title with its count; returns the titles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, grid = plt.subplots(2, 3, figsize=(15, 10), dpi=100)
    a, b, c, d, e, f = grid.ravel()
    titles = {}
    if data["grid"]:
        _draw_heatmap(a, figure, data["grid"])
        titles["A"] = a.get_title(loc="left")
    else:
        _missing(a, "the grid study")
    claims: PanelData = data["claims"]
    single_start = {"S": "[-5, 0]"}
    for axis, point in ((b, "B"), (c, "C"), (d, "D")):
        gain, threshold = POINTS[point]
        panel = PanelData([r for r in claims.rows if r["point"] == point], claims.paths)
        _draw_world(axis, SINGLE)
        drawn = _draw_paths(axis, panel, [point], single_start)
        n = len(panel.rows)
        if point == "C":
            count = f"{sum(r['outcome'] == 'collision' for r in panel.rows)}/{n} collide"
        else:
            count = f"{sum(r['outcome'] == 'goal_reached' for r in panel.rows)}/{n} reach the goal"
        titles[point] = f"{point}  g {gain:g}, n0 {threshold:g}: {count} (paper: {PAPER[point]})"
        if n and not drawn:
            _missing(axis, f"the {n} trajectories")
    for axis, kind, letter, scenario, starts, label in (
        (e, "cluttered", "E", CLUTTERED, STARTS, "cluttered room"),
        (f, "forest", "F", FOREST, {"S": "[-24.415, 0]"}, "forest stand-in"),
    ):
        panel: PanelData = data[kind]
        _draw_world(axis, scenario, ["world.collision_margin=0.0"])
        drawn = _draw_paths(axis, panel, list(starts), starts)
        n = len(panel.rows)
        goals = sum(r["outcome"] == "goal_reached" for r in panel.rows)
        titles[letter] = f"{letter}  {label}: {goals}/{n} reach the goal (paper: {PAPER[letter]})"
        if n and not drawn:
            _missing(axis, f"the {n} trajectories")
    for axis, letter in ((b, "B"), (c, "C"), (d, "D"), (e, "E"), (f, "F")):
        axis.set_title(titles[letter], fontsize=9, loc="left")
    figure.suptitle(
        "Meyer et al. 2016, Fig. 3, with hector-cosim's default reading "
        "(g gain, n0 threshold; solid: goal, dotted + x: collision, dashed: time limit)",
        fontsize=10,
    )
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    plt.close(figure)
    return titles


def cmd_figure3(args) -> None:
    """Fig. 3A-F in one figure, from the committed csvs and trajectories (seconds), or with
    ``--fresh`` from a new run of the default reading's B-F studies under ``--out`` (about
    25 min at 2 workers; A stays the committed grid unless ``--out`` holds a grid study
    named grid_stretched)."""
    source = None
    if args.fresh:
        base = {**vars(args), "candidates": [FIG3_CANDIDATE], "stop_time": None}
        cmd_screen(
            argparse.Namespace(
                **{**base, "points": ["B", "C", "D"], "seeds": 10, "study": FIG3_STUDIES["claims"]}
            )
        )
        cmd_cluttered(
            argparse.Namespace(**{**base, "trials": 3, "study": FIG3_STUDIES["cluttered"]})
        )
        cmd_forest(argparse.Namespace(**{**base, "trials": 5, "study": FIG3_STUDIES["forest"]}))
    if args.fresh or args.from_runs:
        source = args.out
    save_to = TRAJECTORIES if args.save_trajectories else None
    titles = draw_figure3(args.figure, figure3_data(source, save_to))
    print(f"wrote {args.figure}")
    for letter in "ABCDEF":
        print(titles.get(letter, f"{letter}: no data"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "reproduction")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an override added to every run of the study (repeatable; name the study after it)",
    )
    parser.add_argument(
        "--obstacles",
        choices=("physical", "rendered"),
        help="where every run's obstacles live (world.obstacles; default: the scenario's, "
        "physical); name the study after it",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("screen", "claims"):
        p = sub.add_parser(name)
        p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
        p.add_argument("--points", nargs="*", default=["B", "C", "D"], choices=list(POINTS))
        p.add_argument("--seeds", type=int, default=3)
        p.add_argument("--study", default=name)
        p.add_argument("--stop-time", type=float, help="simulated-time limit [s] (default: 240)")
        p.set_defaults(func=cmd_screen)
    p = sub.add_parser("grid")
    p.add_argument("--candidate", required=True, choices=list(CANDIDATES))
    p.add_argument("--gains", nargs="*", type=float)
    p.add_argument("--thresholds", nargs="*", type=float)
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--study", default="grid")
    p.set_defaults(func=cmd_grid)
    p = sub.add_parser("heatmap")
    p.add_argument("--study", default="grid")
    p.add_argument("--figure", type=Path, default=ROOT / "runs" / "fig3a.png")
    p.add_argument("--seeds", nargs="*", type=int, help="only these trials' seeds (default: all)")
    p.set_defaults(func=cmd_heatmap)
    p = sub.add_parser("cluttered")
    p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--study", default="cluttered")
    p.set_defaults(func=cmd_cluttered)
    p = sub.add_parser("forest")
    p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--study", default="forest")
    p.set_defaults(func=cmd_forest)
    p = sub.add_parser("worlds")
    p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
    p.add_argument("--worlds", type=int, default=100)
    p.add_argument("--first", type=int, default=0, help="first layout seed")
    p.add_argument("--study", default="worlds")
    p.set_defaults(func=cmd_worlds)
    p = sub.add_parser("paired")
    p.add_argument("--study", required=True)
    p.add_argument("--against", type=Path, required=True, help="another study's results.csv")
    p.add_argument("--against-candidate", required=True)
    p.set_defaults(func=cmd_paired)
    p = sub.add_parser("trajectories")
    p.add_argument("--study", required=True)
    p.add_argument("--figures", type=Path, default=ROOT / "docs" / "reproduction")
    p.set_defaults(func=cmd_trajectories)
    p = sub.add_parser("anatomy")
    p.add_argument("--study", required=True)
    p.set_defaults(func=cmd_anatomy)
    p = sub.add_parser("posture")
    p.add_argument("--seeds", type=int, default=20)
    p.set_defaults(func=cmd_posture)
    p = sub.add_parser("table")
    p.add_argument("--study", required=True)
    p.set_defaults(func=cmd_table)
    p = sub.add_parser("figure3", help="Fig. 3A-F in one figure (committed data: seconds)")
    p.add_argument("--out", dest="figure", type=Path, default=ROOT / "docs" / "fig3.png")
    p.add_argument(
        "--fresh",
        action="store_true",
        help="first run the default reading's B-F studies under the main --out (~25 min)",
    )
    p.add_argument(
        "--from-runs",
        action="store_true",
        help="draw from the studies' run folders under the main --out instead of the csvs",
    )
    p.add_argument(
        "--save-trajectories",
        action="store_true",
        help="with --fresh/--from-runs: write the runs' downsampled paths that agree with the "
        "committed rows to docs/reproduction/trajectories/",
    )
    p.set_defaults(func=cmd_figure3)
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
