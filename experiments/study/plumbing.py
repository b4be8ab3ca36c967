"""The reproduction study's plumbing: the candidate readings, the scenarios, running a study
(:class:`Study`, one :func:`hector.run` per row of ``<out>/<study>/results.csv``), reading its
rows back, and the statistics the tables use.

Every run is one :func:`hector.run` (in-process, images left out of the recording, each in a
child process of its own: ``isolate=True``); rows are appended to ``<out>/<study>/results.csv``
as runs finish, and a rerun of the same command skips the runs already in that file, so a
study cut short resumes where it stopped.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import hector
from orchestrator.sweep import FIELDS

ROOT = Path(__file__).resolve().parents[2]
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
        "(experiments/study/plumbing.py scenario_for)\n" + yaml.safe_dump(data, sort_keys=False)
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

    @property
    def settings_file(self) -> Path:
        """``overrides.json``: each run's overrides (by its key), as it was made."""
        return self.folder / "overrides.json"

    def _made_with(self) -> dict[str, list[str]]:
        try:
            made = json.loads(self.settings_file.read_text())
        except (OSError, ValueError):
            return {}
        return made if isinstance(made, dict) else {}

    def check_resume(self, jobs: list[dict]) -> None:
        """End with one line if a run already done was made with other overrides than its job
        now gives (a study resumed without its original ``--set`` or ``--obstacles``): the
        items only there and only here. Runs of a study from before ``overrides.json`` are
        taken as they are."""
        made = self._made_with()
        for job in jobs:
            key = "/".join(self.run_key(job["run_dir"]))
            if key in made and self.run_key(job["run_dir"]) in self.done:
                before, now = made[key], list(job["overrides"]) + self.extra_overrides
                if before != now:
                    there = [o for o in before if o not in now] or "nothing more"
                    here = [o for o in now if o not in before] or "nothing more"
                    raise SystemExit(
                        f"error: {self.folder}: its runs were made with other settings: "
                        f"{there} there, {here} now (give the same --set and --obstacles to "
                        "resume it, or another --study)"
                    )

    def run(self, jobs: list[dict], workers: int) -> None:
        self.check_resume(jobs)
        todo = [j for j in jobs if self.run_key(j["run_dir"]) not in self.done]
        print(f"{self.folder.name}: {len(jobs)} runs, {len(jobs) - len(todo)} already done")
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(self._one, job): job for job in todo}
            for index, future in enumerate(as_completed(futures), 1):
                row = future.result()
                print(
                    f"[{index}/{len(todo)}] {row['candidate']} {row['point']} seed {row['seed']}: "
                    f"{row['outcome']} path {num(row.get('path_length_m'))} m "
                    f"t {num(row.get('simulated_time_s'))} s "
                    f"clearance {num(row.get('min_camera_clearance_m'))} m",
                    flush=True,
                )

    def _one(self, job: dict) -> dict:
        overrides = job["overrides"] + self.extra_overrides
        row = run_row(job["scenario"], Path(job["run_dir"]), job["seed"], overrides)
        row = {**{k: job.get(k, "") for k in COLUMNS}, **row}
        row["scenario"] = Path(job["scenario"]).stem
        with self.lock:
            made = self._made_with()
            made["/".join(self.run_key(job["run_dir"]))] = overrides
            self.settings_file.write_text(json.dumps(made, indent=1) + "\n")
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


def num(value) -> str:
    """``value`` with two decimals, ``-`` where it is not a number (a failed run's cell)."""
    try:
        return f"{float(value):.2f}"
    except (TypeError, ValueError):
        return "-"


def read_rows(path: Path) -> list[dict]:
    """The rows of a results csv; none if there is no such file (a study not begun)."""
    if not path.is_file():
        return []
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def study_rows(out: Path, name: str) -> list[dict]:
    """The rows of the study ``name`` under ``out`` (``out/name/results.csv``); a study that is
    not there ends in one line (a csv's path given as the name included)."""
    path = out / name / "results.csv"
    if not path.is_file():
        hint = ""
        if name.endswith(".csv") or "/" in name:
            hint = f"; --study takes a study's name, the folder under {out}"
        raise SystemExit(f"error: no study {name} under {out} (no results.csv there){hint}")
    return read_rows(path)


def csv_rows(path: Path) -> list[dict]:
    """The rows of a results csv named on the command line; a missing file ends in one line."""
    if not path.is_file():
        raise SystemExit(f"error: {path} does not exist (give a study's results csv)")
    return read_rows(path)


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def exact_mcnemar(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value of the discordant pairs (binomial, p = 1/2)."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(only_a, only_b) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)
