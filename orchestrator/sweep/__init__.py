"""Parameter sweeps: a grid of ``--set`` overrides x trials, one Dask task per run.

Every grid point x trial is one task on a ``dask.distributed`` cluster (by default a
``LocalCluster`` of worker processes on this machine, one thread each; or an existing
scheduler's cluster). A task is one ordinary ``hector run`` in its own process
(:func:`run_one`: ``--in-process`` unless the sweep asks for the bus; on the bus each run has
its own run id and loopback port, so runs never see each other) writing
``<out>/<point>/trial<k>/``; trial ``k`` uses seed ``seed + k`` for every grid point, so points
differ only by their parameters (the paper's trial-to-trial variability comes from the seeded
initial posture).

Outputs: the workers write each run's folder under the sweep's ``--out`` path, which must be
the same path on every worker host (a shared file system on a multi-host cluster); each task
returns its row to the client, which writes ``<out>/results.csv`` as rows arrive (so a sweep
cut short keeps what finished) and, at the end, ``<out>/heatmap.png`` for a two-parameter grid
(the layout of Meyer et al. 2016, Fig. 3A) and ``<out>/<point>/trajectories.png`` per point.

Resuming: every run has a key, the sha256 of the scenario file's content, the overrides, the
seed and the recording setting; a finished task writes ``sweep_run.json`` (key and row) into
its folder, and a rerun of the same sweep skips the runs whose folder holds their key.
Recordings of sweep runs leave out image outputs unless asked (``record_images``).

Faults: the sweep is validated before anything runs (:func:`check_sweep`); a run dies with the
worker that started it (:func:`run_one`); each attempt at a run, Dask's own after a worker
died included, writes its own folder and only a finished one is moved into place
(:class:`Attempt`).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fcntl
import hashlib
import itertools
import json
import math
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from components.sdk.problems import Problem, ProblemsError
from components.sdk.runner import PARENT_PID_ENV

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
MARKER = "sweep_run.json"  # in each run's folder: {"key": ..., "row": ...} once the run is done
FAILED = ("error", "fault")
#: the most runs (grid points x trials) one sweep takes: 16 times the paper's 630-run grid; at a
#: minute or more per run it is a week of a core, and checking an axis of that many values
#: takes about a minute (orchestrator.sweep.check_sweep, 8-9 ms per value)
MAX_SWEEP_RUNS = 10_000


@dataclass(frozen=True)
class Axis:
    """One swept override: ``key`` as in ``--set`` and the values it takes."""

    key: str
    values: tuple

    @classmethod
    def parse(cls, text: str) -> Axis:
        """``vision.gain=1,2,5`` (a list of YAML values), ``vision.threshold=0:20:4``
        (start:stop:step, stop included; integers if all three are) or, for values that
        contain commas, a ``;``-separated list: ``world.start.position=[0,0];[-1,0.5]``.
        Commas inside brackets never split, so ``[0,0],[-1,0.5]`` works as well."""
        key, sep, spec = text.partition("=")
        if not sep or not key or not spec:
            raise ProblemsError(
                [Problem("--vary", f"{text!r} is not KEY=V1,V2,... or KEY=START:STOP:STEP")]
            )
        if ";" not in spec and spec.count(":") == 2 and "[" not in spec and "{" not in spec:
            parts = spec.split(":")
            try:
                start, stop, step = (float(v) for v in parts)
            except ValueError:
                raise ProblemsError(
                    [Problem(f"--vary {key}", f"{spec!r} is not START:STOP:STEP numbers")]
                ) from None
            if not all(math.isfinite(v) for v in (start, stop, step)):
                raise ProblemsError(
                    [Problem(f"--vary {key}", f"{spec!r} is not finite numbers", "e.g. 0:20:1")]
                )
            if step <= 0 or stop < start:
                raise ProblemsError(
                    [Problem(f"--vary {key}", "needs step > 0 and stop >= start", "e.g. 0:20:1")]
                )
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if count > MAX_SWEEP_RUNS:  # before building them: 10^9 values would fill memory
                raise ProblemsError(
                    [
                        Problem(
                            f"--vary {key}",
                            f"{spec} is {count:,} values; a sweep takes at most "
                            f"{MAX_SWEEP_RUNS:,} runs",
                            "use a larger step or a shorter range",
                        )
                    ]
                )
            if all(_is_int(v) for v in parts):
                values = tuple(int(start) + i * int(step) for i in range(count))
            else:
                values = tuple(round(start + i * step, 12) for i in range(count))
        else:
            items = spec.split(";") if ";" in spec else _split_commas(spec)
            try:
                values = tuple(yaml.safe_load(v) for v in items if v.strip())
            except yaml.YAMLError as error:
                raise ProblemsError(
                    [
                        Problem(
                            f"--vary {key}", f"not a list of YAML values: {error}".splitlines()[0]
                        )
                    ]
                ) from None
            if not values:
                raise ProblemsError([Problem(f"--vary {key}", f"{spec!r} has no values")])
        return cls(key.strip(), values)


def _is_int(text: str) -> bool:
    try:
        int(text.strip())
    except ValueError:
        return False
    return True


def _split_commas(spec: str) -> list[str]:
    """Split at the commas outside brackets and braces."""
    items, depth, current = [], 0, ""
    for char in spec:
        if char in "[{":
            depth += 1
        elif char in "]}":
            depth -= 1
        if char == "," and depth <= 0:
            items.append(current)
            current = ""
        else:
            current += char
    return items + [current]


def point_name(point: dict) -> str:
    text = "_".join(f"{key}={_yaml(value)}" for key, value in point.items())
    return text.replace("/", "-").replace(" ", "")


def sweep_size_problem(axes: list[Axis], trials: int) -> Problem | None:
    """The problem of a sweep of more than :data:`MAX_SWEEP_RUNS` runs (grid points x
    trials), worked out from the axes' lengths before any point is built; None if it fits."""
    points = math.prod(len(a.values) for a in axes)
    runs = points * max(trials, 0)
    if runs <= MAX_SWEEP_RUNS:
        return None
    shape = " x ".join(str(len(a.values)) for a in axes)
    return Problem(
        "--vary/--trials",
        f"{shape} grid points x {trials:,} trials is {runs:,} runs; a sweep takes at most "
        f"{MAX_SWEEP_RUNS:,}",
        "use fewer values or trials, or split it into sweeps",
    )


def _value_key(value) -> tuple:
    """What makes two swept values the same value: numbers by value (1 and 1.0), booleans
    apart from numbers, anything else by its JSON text."""
    if isinstance(value, bool):
        return ("bool", value)
    if isinstance(value, int | float):
        return ("number", float(value))
    return ("json", json.dumps(value, sort_keys=True))


def grid(axes: list[Axis]) -> list[dict]:
    """Every combination of the axes' values, first axis slowest."""
    return [
        dict(zip([a.key for a in axes], values, strict=True))
        for values in itertools.product(*[a.values for a in axes])
    ]


def point_overrides(point: dict, overrides: list[str] | None = None) -> list[str]:
    """A grid point's ``--set`` list: ``overrides`` first, then the point's values."""
    return list(overrides or []) + [f"{k}={_yaml(v)}" for k, v in point.items()]


def check_sweep(
    scenario: Path,
    axes: list[Axis],
    overrides: list[str] | None = None,
    seed: int | None = None,
    trials: int = 1,
) -> None:
    """Validate a sweep before anything runs; raise :class:`ProblemsError` (exit 2 in the
    CLI, one line per problem) where it is wrong.

    The scenario with ``overrides`` (``--set``), then with each value of each axis on top of
    them (the axis alone), goes through ``hector validate``'s checks
    (:func:`orchestrator.scenario.load_scenario` and :func:`orchestrator.graph.check`); a
    problem that every value of an axis has (an unknown key) is one line for the axis, one
    that some values have names them. Also: no key varied twice or also given with ``--set``,
    no two grid points that would write the same folder, at least one run and at most
    :data:`MAX_SWEEP_RUNS` (checked first). Combinations of values of different axes are not
    checked together (a pair that is only wrong together is an ``error`` row)."""
    from orchestrator.graph import check
    from orchestrator.scenario import load_scenario

    def problems_of(items: list[str]) -> list[Problem]:
        try:
            check(load_scenario(scenario, items, seed))
        except ProblemsError as error:
            return error.problems
        return []

    size = sweep_size_problem(axes, trials)
    if size is not None:  # before checking each value (8-9 ms each) or building a point
        raise ProblemsError([size])
    base = list(overrides or [])
    problems = problems_of(base)
    if problems:  # every run has them: report them as `hector validate` does
        raise ProblemsError(problems)
    problems = _key_problems(axes, base)
    first: dict[str, Axis] = {}  # a key varied twice: its first axis
    for axis in axes:
        first.setdefault(axis.key, axis)
    for axis in first.values():
        problems += _value_problems(
            axis, [problems_of(point_overrides({axis.key: v}, base)) for v in axis.values]
        )
    problems += _grid_problems(axes, trials)
    if problems:
        raise ProblemsError(problems)


def _key_problems(axes: list[Axis], overrides: list[str]) -> list[Problem]:
    """A key varied twice, or varied and also given in ``overrides``."""
    problems, seen = [], set()
    set_keys = {item.partition("=")[0].strip() for item in overrides}
    for axis in axes:
        if axis.key in seen:
            fix = "give all its values in one --vary"
            problems.append(Problem(f"--vary {axis.key}", "is given twice", fix))
        elif axis.key in set_keys:
            message = "is also given with --set (the swept values would replace it)"
            problems.append(Problem(f"--vary {axis.key}", message, "drop one of them"))
        seen.add(axis.key)
    return problems


def _value_problems(axis: Axis, found: list[list[Problem]]) -> list[Problem]:
    """One line per distinct problem of ``axis``'s values (``found[i]``: those of value
    ``i``), naming the axis where every value has it (an unknown key), else those values."""
    values_of: dict[str, tuple[Problem, list]] = {}  # line -> (the problem, values with it)
    for value, problems in zip(axis.values, found, strict=True):
        for problem in problems:
            values_of.setdefault(problem.line(), (problem, []))[1].append(value)
    lines = []
    for problem, values in values_of.values():
        label = axis.key
        if len(values) < len(axis.values):
            label += "=" + ",".join(_yaml(v) for v in values)
        message = problem.message
        if problem.field not in (axis.key, f"--set {axis.key}"):
            message = f"{problem.field}: {message}"
        lines.append(Problem(f"--vary {label}", message, problem.fix, problem.file))
    return lines


def _grid_problems(axes: list[Axis], trials: int) -> list[Problem]:
    """One value written two ways (``1,1.0``); grid points that would share a folder (a value
    given twice); a sweep without runs (its size is checked first, by :func:`check_sweep`)."""
    problems = []
    for axis in axes:
        seen: dict[tuple, object] = {}
        for value in axis.values:
            earlier = seen.setdefault(_value_key(value), value)
            if earlier is not value and _yaml(earlier) != _yaml(value):  # (same text: below)
                message = f"{_yaml(earlier)} and {_yaml(value)} are the same value"
                problems.append(Problem(f"--vary {axis.key}", message, "give each value once"))
    points = grid(axes)
    if len({a.key for a in axes}) == len(axes):  # (a key varied twice collapses the points)
        names: dict[str, int] = {}
        for point in points:
            names[point_name(point)] = names.get(point_name(point), 0) + 1
        for name, count in names.items():
            if count > 1:
                message = (
                    f"{count} grid points would write the same folder {name}/ (a value "
                    "given twice, or values that differ only in '/' or spaces)"
                )
                problems.append(Problem("--vary", message, "give each value once"))
    if not points or trials < 1:
        fix = "give values and --trials >= 1"
        problems.append(Problem("--vary/--trials", "the sweep has no runs", fix))
    return problems


def run_key(scenario: Path, overrides: list[str], seed: int, record_images: bool) -> str:
    """sha256 of what decides a run's outputs: the scenario file's content, the overrides
    (in order), the seed and whether images are recorded."""
    content = hashlib.sha256(Path(scenario).read_bytes()).hexdigest()
    text = json.dumps(
        {"scenario": content, "overrides": list(overrides), "seed": seed, "images": record_images},
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def completed_row(run_dir: Path, key: str) -> dict | None:
    """The stored row of a run folder whose marker holds ``key`` (else None)."""
    try:
        marker = json.loads((Path(run_dir) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict) or marker.get("key") != key:
        return None
    if (
        not (Path(run_dir) / "summary.json").is_file()
        and marker.get("row", {}).get("outcome") not in FAILED
    ):
        return None  # the outputs were deleted
    return marker.get("row")


def sweep_task(job: dict) -> dict:
    """One Dask task: run one job (:func:`run_one`) in a fresh attempt folder, store its
    marker there, move the attempt into place as ``run_dir``; return its row.

    Dask runs a task again when its worker dies (see the README, "Failures"); each attempt
    writes its own folder (:class:`Attempt`), so two attempts never share one, and only a
    finished attempt becomes ``run_dir``; the folders of attempts whose worker died are
    removed then. The paths the run wrote into its summary and row name ``run_dir``, where
    the files end up.

    ``job``: scenario, run_dir, seed, overrides, record_images, bus, key, timeout."""
    run_dir = Path(job["run_dir"])
    with Attempt(run_dir) as attempt:
        try:
            row = run_one(
                Path(job["scenario"]),
                attempt.folder,
                job["seed"],
                job["overrides"],
                record_images=job["record_images"],
                bus=job["bus"],
                timeout=job.get("timeout"),
            )
        except Exception as error:  # noqa: BLE001 - a run's failure is its row, never the sweep's
            row = {"seed": job["seed"], "outcome": "error"}
            row["error"] = f"{type(error).__name__}: {error}"
        row = _relocated(row, str(attempt.folder), str(run_dir))
        row.update(run_dir=str(run_dir), key=job["key"], host=os.uname().nodename)
        summary_path = attempt.folder / "summary.json"
        if summary_path.is_file():
            from orchestrator.metrics import write_summary

            summary = json.loads(summary_path.read_text())
            write_summary(summary_path, _relocated(summary, str(attempt.folder), str(run_dir)))
        (attempt.folder / MARKER).write_text(
            json.dumps({"key": job["key"], "row": row}, default=str)
        )
        attempt.move_into_place()
    return row


class Attempt:
    """One attempt at a run's folder ``run_dir``: a fresh hidden folder beside it,
    ``.<name>.attempt-<12 hex>``, that only this attempt writes, moved into place once done.

    While the attempt is under way its process holds an exclusive ``flock`` on the folder's
    lock file (:data:`Attempt.LOCK`): the kernel lets go of it when the process ends, however
    it ends, so an attempt folder whose lock can be taken is one whose worker died (its run
    died with it, see :func:`run_one`), and only those are removed."""

    LOCK = ".attempt.lock"

    def __init__(self, run_dir: Path):
        self.run_dir = Path(run_dir)
        self.prefix = f".{self.run_dir.name}.attempt-"
        self.folder = self.run_dir.with_name(f"{self.prefix}{uuid.uuid4().hex[:12]}")
        self._lock: int | None = None

    def __enter__(self) -> Attempt:
        self.folder.mkdir(parents=True)
        fresh = self.folder / f"{self.LOCK}.new"  # named LOCK only once locked
        self._lock = os.open(fresh, os.O_CREAT | os.O_EXCL | os.O_RDWR)
        fcntl.flock(self._lock, fcntl.LOCK_EX)
        fresh.rename(self.folder / self.LOCK)
        return self

    def __exit__(self, *exc) -> None:
        self._release()

    def _release(self) -> None:
        """Remove the lock file, then let go of the lock (in this order: whoever gets the
        lock afterwards sees the file gone, so never takes this folder for a dead one)."""
        if self._lock is not None:
            with contextlib.suppress(FileNotFoundError):
                (self.folder / self.LOCK).unlink()
            os.close(self._lock)
            self._lock = None

    def move_into_place(self) -> None:
        """Rename the finished attempt's folder to ``run_dir`` (one rename: the folder appears
        complete, marker included, or not at all); a folder already there (an older run of the
        same point: another key, ``--retry-failed``, an attempt that finished too) is renamed
        aside first and removed after. Then remove the folders of dead attempts."""
        self._release()
        replaced: list[Path] = []
        try:
            for _ in range(3):  # a concurrent finisher can put a folder back in between (rare)
                try:
                    os.rename(self.folder, self.run_dir)
                    break
                except OSError as error:
                    if error.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                        raise
                aside = f".{self.run_dir.name}.replaced-{uuid.uuid4().hex[:12]}"
                replaced.append(self.run_dir.with_name(aside))
                with contextlib.suppress(FileNotFoundError):
                    os.rename(self.run_dir, replaced[-1])
            else:
                raise OSError(
                    errno.EEXIST, f"cannot move {self.folder} into place", str(self.run_dir)
                )
        finally:
            for folder in replaced:
                shutil.rmtree(folder, ignore_errors=True)
        remove_dead_attempts(self.run_dir)


def remove_dead_attempts(run_dir: Path) -> None:
    """Remove the folders of ``run_dir``'s attempts whose process ended without finishing
    (:func:`_is_dead_attempt`; those under way are left alone)."""
    prefix = f".{run_dir.name}.attempt-"
    with contextlib.suppress(FileNotFoundError):
        for other in run_dir.parent.iterdir():
            if other.name.startswith(prefix) and _is_dead_attempt(other):
                shutil.rmtree(other, ignore_errors=True)


def _is_dead_attempt(folder: Path) -> bool:
    """Whether ``folder``'s attempt ended without finishing: its lock file is there and its
    lock free (a folder without one is starting, or finished and being moved: not dead)."""
    try:
        descriptor = os.open(folder / Attempt.LOCK, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False  # held: the attempt is under way
    else:
        return os.fstat(descriptor).st_nlink > 0  # 0: removed by an attempt that finished
    finally:
        os.close(descriptor)


def _relocated(value, old: str, new: str):
    """``value`` (JSON-like: dicts, lists, strings) with ``old`` replaced by ``new`` in every
    string (the attempt folder's path by the run folder's)."""
    if isinstance(value, str):
        return value.replace(old, new)
    if isinstance(value, dict):
        return {k: _relocated(v, old, new) for k, v in value.items()}
    if isinstance(value, list):
        return [_relocated(v, old, new) for v in value]
    return value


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
    scheduler=None,
    progress: bool = False,
    retry_failed: bool = False,
    timeout: float | None = None,
    check: bool = True,
) -> list[dict]:
    """Run the grid on Dask; return one row per run (axis values, trial, seed, key and the
    summary fields), in grid order.

    ``scheduler``: None for a ``LocalCluster`` of ``workers`` processes (one thread each),
    a scheduler address (``tcp://host:8786``) or a ``distributed.Client``. Runs whose folder
    holds their key (:func:`run_key`) are not run again (failed ones are with
    ``retry_failed``). Every run is its own ``hector run`` process; by default it executes
    its components in-process (direct calls: faster, the same recording), with ``bus`` over
    Zenoh; ``timeout`` limits a run's wall time (seconds).

    Image outputs are left out of the runs' recordings unless ``record_images`` (a 3-minute
    single-cylinder run records ~1.6 GB of fisheye frames, distance images and nearness maps).

    Before anything runs (no folder is written) the sweep is validated (:func:`check_sweep`,
    a :class:`ProblemsError`) unless ``check`` is False (the caller did it).

    On KeyboardInterrupt the queued tasks are cancelled, the finished rows stay in
    ``results.csv`` and the interrupt propagates.
    """
    scenario = Path(scenario).resolve()
    if check:
        check_sweep(scenario, axes, overrides, seed, trials)
    elif (size := sweep_size_problem(axes, trials)) is not None:  # never build a runaway grid
        raise ProblemsError([size])
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for point in grid(axes):
        for trial in range(trials):
            run_overrides = point_overrides(point, overrides)
            run_dir = out_dir / point_name(point) / f"trial{trial}"
            job = {
                "scenario": str(scenario),
                "run_dir": str(run_dir),
                "seed": seed + trial,
                "overrides": run_overrides,
                "record_images": record_images,
                "bus": bus,
                "timeout": timeout,
            }
            job["key"] = run_key(scenario, run_overrides, seed + trial, record_images)
            jobs.append((point, trial, job))
    rows: dict[int, dict] = {}
    todo = []
    for index, (point, trial, job) in enumerate(jobs):
        stored = completed_row(Path(job["run_dir"]), job["key"])
        if stored is not None and not (retry_failed and stored.get("outcome") in FAILED):
            rows[index] = {**point, "trial": trial, **stored}
        else:
            todo.append(index)
    log(f"{len(jobs)} runs: {len(rows)} already complete, {len(todo)} to run")
    results = ResultsFile(out_dir / "results.csv", axes)
    results.start([rows[i] for i in sorted(rows)])
    from orchestrator.sweep.landing import Gate

    gate = Gate(out_dir)  # runs land in out_dir only while the sweep is there to record them
    gate.open()
    try:
        if todo:
            _run_on_dask(jobs, todo, rows, results, scheduler, workers, log, progress, gate)
    finally:
        # from here on no run folder lands (a run still going on a worker cut off from a lost
        # scheduler removes its own): the scan below is the final word
        left_running = gate.close()
        if left_running:
            log(
                f"{len(left_running)} runs still going on workers the sweep lost were "
                "abandoned: they land nothing in the output folder"
            )
        # a run that finished while the sweep was being stopped (Ctrl-C: its task could not
        # be cancelled in time) has its folder in place: its row is taken from there, so
        # results.csv and the folders agree
        for index in todo:
            if index not in rows:
                point, trial, job = jobs[index]
                stored = completed_row(Path(job["run_dir"]), job["key"])
                if stored is not None:
                    rows[index] = {**point, "trial": trial, **stored}
                remove_dead_attempts(Path(job["run_dir"]))  # of runs stopped with their worker
        ordered = [rows[i] for i in sorted(rows)]
        results.rewrite(ordered)
    write_figures(out_dir, axes, ordered, scenario)
    return ordered


def _run_on_dask(jobs, todo, rows, results, scheduler, workers, log, progress, gate) -> None:
    import logging

    from distributed import Client, LocalCluster, as_completed
    from distributed.client import FutureCancelledError

    from orchestrator.sweep.landing import gated_sweep_task

    cluster = client = None
    quiet: dict[str, int] = {}  # distributed's loggers silenced once the scheduler is lost
    try:
        if scheduler is None:
            import signal

            # the worker processes inherit an ignored SIGINT: a terminal's Ctrl-C (sent to the
            # whole process group) is answered here, by stopping them, not by each of them
            # with a traceback
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                cluster = LocalCluster(
                    n_workers=max(1, workers),
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            finally:
                signal.signal(signal.SIGINT, previous)
            client = Client(cluster)
        elif isinstance(scheduler, str):
            client = Client(scheduler, timeout=30)
        else:
            client = scheduler
        address = getattr(client.scheduler, "address", "")
        futures = {}
        for index in todo:
            future = client.submit(
                gated_sweep_task,
                gate.staged(jobs[index][2]),
                key=f"hector-run-{index}-{jobs[index][2]['key'][:16]}",
                pure=False,
            )
            futures[future] = index
        bar = _progress_bar(len(jobs), len(jobs) - len(todo), progress)
        failed = sum(1 for r in rows.values() if r.get("outcome") in FAILED)
        try:
            for future in as_completed(list(futures)):
                index = futures[future]
                point, trial, job = jobs[index]
                try:
                    row = future.result()
                except Exception as error:  # noqa: BLE001 - e.g. a worker that died (KilledWorker)
                    row = {"seed": job["seed"], "run_dir": job["run_dir"], "outcome": "error"}
                    row.update(key=job["key"], error=f"{type(error).__name__}: {error}")
                    if (
                        isinstance(error, FutureCancelledError)
                        and error.reason == "scheduler-connection-lost"
                    ):
                        row["error"] = "the Dask scheduler was lost before the run finished"
                        if not quiet:
                            # the client's reconnection attempt ends in a traceback: this
                            # line says it instead
                            for name in ("distributed", "distributed.client"):
                                quiet[name] = logging.getLogger(name).level
                                logging.getLogger(name).setLevel(logging.CRITICAL + 1)
                            log(
                                f"error: lost the Dask scheduler {address}: "
                                "the runs not finished are recorded as error"
                            )
                row = {**point, "trial": trial, **row}
                rows[index] = row
                results.append(row)
                failed += row.get("outcome") in FAILED
                line = f"{point_name(point)} trial {trial}: {row['outcome']}"
                if row.get("error"):
                    line += f" ({row['error']})"
                if bar is not None:
                    if row.get("outcome") in FAILED:
                        bar.write(line)
                    remaining = len(jobs) - len(rows)
                    bar.set_postfix_str(
                        f"done {len(rows) - failed}, failed {failed}, remaining {remaining}",
                        refresh=False,
                    )
                    bar.update(1)
                else:
                    log(line)
        except KeyboardInterrupt:
            client.cancel(list(futures))
            log("interrupted: cancelling the queued and running runs")
            raise
        finally:
            if bar is not None:
                bar.close()
    finally:
        if client is not None and client is not scheduler:
            client.close()
        if cluster is not None:
            cluster.close()
        for name, level in quiet.items():
            logging.getLogger(name).setLevel(level)


def _progress_bar(total: int, initial: int, progress: bool):
    if not progress or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="run", desc="sweep", dynamic_ncols=True)


class ResultsFile:
    """``results.csv``: the stored rows first, then one row appended (and flushed) per
    finished run; rewritten in grid order at the end."""

    def __init__(self, path: Path, axes: list[Axis]):
        self.path = Path(path)
        self.keys = [a.key for a in axes] + [
            "trial", "seed", *FIELDS, "run_dir", "error", "key", "host"
        ]  # fmt: skip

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


def run_one(
    scenario: Path,
    run_dir: Path,
    seed: int,
    overrides: list[str],
    record_images: bool = False,
    bus: bool = False,
    timeout: float | None = None,
) -> dict:
    """One ``hector run`` of ``scenario`` in its own process, writing ``run_dir``; returns the
    row: seed, run_dir, the summary fields (:data:`FIELDS`) and, if it failed, ``error``.

    Image outputs stay out of the recording unless ``record_images``; the components run
    in-process unless ``bus``; ``timeout`` (seconds) ends a run that takes longer (an error
    row). The run imports this checkout's packages (``PYTHONPATH``), whatever the cwd.

    The run dies with this process, however it ends (SIGKILL included): the run asks Linux for
    a SIGKILL when its parent exits (:func:`components.sdk.runner.die_with_parent`, told our pid
    in ``HECTOR_PARENT_PID``), and a bus run's components die with the run the same way. A
    worker that dies thus leaves no run behind to write into a folder Dask gives to the retry.
    To Linux the parent is the thread that started the run; this call waits for the run on
    that thread, so the run ends with the thread too (as with a Dask task's or a pool's).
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
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    env[PARENT_PID_ENV] = str(os.getpid())  # the run ends with this process (its worker)
    row = {"seed": seed, "run_dir": str(run_dir)}
    try:
        done = subprocess.run(
            command,
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
            env=env,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        row.update(outcome="error", error=f"the run took longer than {timeout:g} s (--run-timeout)")
        return row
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
