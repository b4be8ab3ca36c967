"""Running a sweep on Dask: the client side (:func:`run_sweep`: the jobs, the stored rows, the
cluster or scheduler, the rows as they arrive) and the worker side (:func:`gated_sweep_task`,
one Dask task: :func:`sweep_task` in the gate's staging folder; :func:`run_one`, one
``hector run`` in its own process)."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from components.sdk.problems import ProblemsError
from components.sdk.runner import PARENT_PID_ENV
from orchestrator.options import CLI, Door
from orchestrator.progress import sweep_bar
from orchestrator.sweep.landing import (
    FAILED,
    MARKER,
    Attempt,
    Gate,
    _relocated,
    completed_row,
    land,
    remove_dead_attempts,
)
from orchestrator.sweep.planning import (
    SETTINGS,
    Axis,
    check_sweep,
    grid,
    point_name,
    point_overrides,
    run_key,
    settings_problem,
    sweep_settings,
    sweep_size_problem,
)
from orchestrator.sweep.results import FIELDS, ResultsFile, write_figures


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
    door: Door = CLI,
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

    The settings go into ``<out>/sweep.json``; a folder that holds a sweep made with other
    settings is refused (:func:`settings_problem`, a :class:`ProblemsError` in ``door``'s
    words) before anything runs.

    On KeyboardInterrupt the queued tasks are cancelled, the finished rows stay in
    ``results.csv`` and the interrupt propagates.
    """
    scenario = Path(scenario).resolve()
    if check:
        check_sweep(scenario, axes, overrides, seed, trials, door)
    elif (size := sweep_size_problem(axes, trials, door)) is not None:  # no runaway grid
        raise ProblemsError([size])
    out_dir = Path(out_dir).resolve()
    settings = sweep_settings(scenario, axes, overrides, trials, seed, record_images, bus)
    _claim(out_dir, settings, door)
    jobs = _jobs(scenario, axes, out_dir, trials, seed, overrides, record_images, bus, timeout)
    rows, todo = _stored_rows(jobs, retry_failed)
    log(f"{len(jobs)} runs: {len(rows)} already complete, {len(todo)} to run")
    results = ResultsFile(out_dir / "results.csv", axes)
    results.start([rows[i] for i in sorted(rows)])
    gate = Gate(out_dir)  # runs land in out_dir only while the sweep is there to record them
    gate.open()
    try:
        if todo:
            _run_on_dask(jobs, todo, rows, results, scheduler, workers, log, progress, gate)
    finally:
        ordered = _close(gate, jobs, todo, rows, results, log)
    write_figures(out_dir, axes, ordered, scenario)
    return ordered


def _claim(out_dir: Path, settings: dict, door: Door) -> None:
    """Create ``out_dir`` with its ``sweep.json``, or check the one there: a folder of a
    sweep made with other settings is a one-line problem."""
    stored_path = out_dir / SETTINGS
    if stored_path.is_file():
        try:
            stored = json.loads(stored_path.read_text())
        except ValueError:
            stored = None
        problem = settings_problem(stored, settings, door) if isinstance(stored, dict) else None
        if problem is not None:
            raise ProblemsError([problem])
    out_dir.mkdir(parents=True, exist_ok=True)
    stored_path.write_text(json.dumps(settings, indent=1, default=str) + "\n")


def _jobs(
    scenario: Path,
    axes: list[Axis],
    out_dir: Path,
    trials: int,
    seed: int,
    overrides: list[str] | None,
    record_images: bool,
    bus: bool,
    timeout: float | None,
) -> list[tuple[dict, int, dict]]:
    """(point, trial, job) per run, in grid order; a job is what :func:`sweep_task` takes."""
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
    return jobs


def _stored_rows(jobs: list, retry_failed: bool) -> tuple[dict[int, dict], list[int]]:
    """The rows of the runs whose folder holds their key (by job index), and the indexes of
    the jobs to run: the others, and with ``retry_failed`` the failed ones too."""
    rows: dict[int, dict] = {}
    todo = []
    for index, (point, trial, job) in enumerate(jobs):
        stored = completed_row(Path(job["run_dir"]), job["key"])
        if stored is not None and not (retry_failed and stored.get("outcome") in FAILED):
            rows[index] = {**point, "trial": trial, **stored}
        else:
            todo.append(index)
    return rows, todo


def _close(
    gate: Gate,
    jobs: list,
    todo: list[int],
    rows: dict[int, dict],
    results: ResultsFile,
    log: Callable[[str], None],
) -> list[dict]:
    """Close the gate, take the rows of the runs that landed without reaching the sweep,
    rewrite ``results.csv`` in grid order; the rows in that order."""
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
    return ordered


def _run_on_dask(jobs, todo, rows, results, scheduler, workers, log, progress, gate) -> None:
    """Run the jobs ``todo`` (indexes into ``jobs``) as Dask tasks through ``gate``; each row
    goes into ``rows`` and ``results`` as its task ends. Ctrl-C cancels the tasks left."""
    dask = _Dask(scheduler, workers)
    try:
        client = dask.connect()
        address = getattr(client.scheduler, "address", "")
        if dask.host is not None:  # named once: the local cluster's dashboard, on loopback
            log(f"Dask dashboard: {dask.host.dashboard}")
        futures = {}
        for index in todo:
            future = client.submit(
                gated_sweep_task,
                gate.staged(jobs[index][2]),
                key=f"hector-run-{index}-{jobs[index][2]['key'][:16]}",
                pure=False,
            )
            futures[future] = index
        bar = sweep_bar(len(jobs), len(jobs) - len(todo), quiet=not progress)
        try:
            _collect(futures, jobs, rows, results, bar, log, dask, address)
        except KeyboardInterrupt:
            client.cancel(list(futures))
            log("interrupted: cancelling the queued and running runs")
            raise
        finally:
            if bar is not None:
                bar.close()
    finally:
        dask.close()


class _Dask:
    """The sweep's Dask client: on a local cluster of its own (``scheduler`` None: hosted in a
    child process, :mod:`orchestrator.sweep.cluster`), on an
    existing scheduler (its address) or a given ``distributed.Client``; :meth:`close` closes
    what the sweep opened and gives distributed's loggers back their levels."""

    def __init__(self, scheduler, workers: int):
        self.scheduler = scheduler
        self.workers = workers
        self.host = self.client = None  # the local cluster's host process, where one is ours
        self.quiet: dict[str, int] = {}  # distributed's loggers silenced once the scheduler is lost

    def connect(self):
        from distributed import Client

        if self.scheduler is None:
            from orchestrator.sweep.cluster import ClusterHost

            self.host = ClusterHost(max(1, self.workers))
            self.client = Client(self.host.start(), timeout=30)
        elif isinstance(self.scheduler, str):
            self.client = Client(self.scheduler, timeout=30)
        else:
            self.client = self.scheduler
        return self.client

    def silence(self) -> None:
        """Silence distributed's loggers: the client's reconnection attempt after the scheduler
        is lost ends in a traceback, which the sweep's own line replaces."""
        for name in ("distributed", "distributed.client"):
            self.quiet[name] = logging.getLogger(name).level
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)

    def close(self) -> None:
        if self.client is not None and self.client is not self.scheduler:
            self.client.close()
        if self.host is not None:
            self.host.close()
        for name, level in self.quiet.items():
            logging.getLogger(name).setLevel(level)


def _collect(futures, jobs, rows, results, bar, log, dask: _Dask, address: str) -> None:
    """Each task's row as it ends, into ``rows`` (by job index) and ``results``; a line per
    run (on ``bar`` where there is one, only the failed runs' lines)."""
    from distributed import as_completed

    failed = sum(1 for r in rows.values() if r.get("outcome") in FAILED)
    for future in as_completed(list(futures)):
        index = futures[future]
        point, trial, job = jobs[index]
        try:
            row = future.result()
        except Exception as error:  # noqa: BLE001 - e.g. a worker that died (KilledWorker)
            row = _error_row(error, job, dask, address, log)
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


def _error_row(error: Exception, job: dict, dask: _Dask, address: str, log) -> dict:
    """The row of a task that raised ``error`` instead of returning its row (an ``error``
    row); the first task lost with the scheduler says so in one line."""
    from distributed.client import FutureCancelledError

    row = {"seed": job["seed"], "run_dir": job["run_dir"], "outcome": "error"}
    row.update(key=job["key"], error=f"{type(error).__name__}: {error}")
    if isinstance(error, FutureCancelledError) and error.reason == "scheduler-connection-lost":
        row["error"] = "the Dask scheduler was lost before the run finished"
        if not dask.quiet:
            dask.silence()
            log(
                f"error: lost the Dask scheduler {address}: "
                "the runs not finished are recorded as error"
            )
    return row


def gated_sweep_task(job: dict) -> dict:
    """One Dask task: :func:`sweep_task` in the staging folder, then the finished folder moved
    to ``final_run_dir`` through the gate (:func:`orchestrator.sweep.landing.land`); its row. A
    run that finishes after the gate closed removes its folder and lands nothing."""
    row = sweep_task(job)
    return land(Path(job["run_dir"]), Path(job["final_run_dir"]), Path(job["gate"]), row)


def sweep_task(job: dict) -> dict:
    """One Dask task: run one job (:func:`run_one`) in a fresh attempt folder, store its
    marker there, move the attempt into place as ``run_dir``; return its row.

    Dask runs a task again when its worker dies (docs/architecture.md, "Failures."); each attempt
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
