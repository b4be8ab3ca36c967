"""One scenario run with its outputs: recording.mcap, summary.json, trajectory.csv and .png."""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

from orchestrator.engine.bus import Orchestrator
from orchestrator.engine.faults import (
    ComponentFault,
    OutputsError,
    RecordingError,
    describe_unwritten,
)
from orchestrator.engine.in_process import InProcessOrchestrator
from orchestrator.metrics import RunMetrics, plot_trajectory, write_summary, write_trajectory
from orchestrator.scenario.graph import Plan

#: What a run writes into its folder (``logs`` is a folder of the components' logs). A folder
#: holding any of them holds a run: ``hector run`` refuses it unless told to clear it.
RUN_FILES = ("recording.mcap", "summary.json", "trajectory.csv", "trajectory.png", "logs")


def run_files_in(folder: Path) -> list[str]:
    """The names of :data:`RUN_FILES` that ``folder`` holds (none if it does not exist)."""
    folder = Path(folder)
    return [name for name in RUN_FILES if (folder / name).exists() or (folder / name).is_symlink()]


def clear_run_files(folder: Path) -> None:
    """Remove a previous run's files (:data:`RUN_FILES`) from ``folder``; other files stay."""
    for name in run_files_in(folder):
        path = Path(folder) / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def claim_run_folder(
    folder: Path, force: bool, field: str = "--out", force_name: str = "--force"
) -> Path:
    """``folder`` made ready for a run: created and writable, and refused (one
    :class:`ProblemsError` naming ``field``) if it holds another run's files
    (:data:`RUN_FILES`) unless ``force``, which removes those files (nothing else) first.
    ``force_name`` is how the caller spells ``force`` (``--force``, ``force=True``)."""
    from components.sdk.problems import Problem, ProblemsError, writable_folder

    found = run_files_in(folder)
    if found and not force:
        raise ProblemsError(
            [
                Problem(
                    field,
                    f"{folder} holds another run ({', '.join(found)})",
                    f"give a new folder, or {force_name} to clear that run first",
                )
            ]
        )
    path = writable_folder(folder, field)
    try:
        clear_run_files(path)
    except OSError as error:
        raise ProblemsError(
            [Problem(force_name, f"cannot clear {folder}: {error.strerror or error}")]
        ) from None
    return path


def new_run_folder(parent: Path) -> Path:
    """Create and return the next numbered run folder ``parent/001``, ``002``, ... (one past
    the highest number there; created atomically, so two runs started at once never share
    one)."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    numbers = [int(p.name) for p in parent.iterdir() if p.name.isdigit()]
    number = max(numbers, default=0) + 1
    while True:
        folder = parent / f"{number:03d}"
        try:
            folder.mkdir()
        except FileExistsError:
            number += 1
            continue
        return folder


def run_scenario(
    plan: Plan,
    out_dir: Path,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    zenoh_config: str | None = None,
    progress=None,
    run_id: str | None = None,
    execution: str | None = None,
    on_fault=None,
    realtime_speed: float | None = None,
    external: list[str] | None = None,
    live=None,
    parallel: bool = False,
    remote: list[str] | None = None,
    pipeline: bool = True,
    batch_ticks: int = 1,
) -> dict:
    """Run ``plan``; always writes the summary (also after a fault, then re-raises).

    ``realtime_speed`` paces simulated time to the wall clock (1.0 = real time); ``external``
    components are not started but bridged on the bus (see :class:`Orchestrator`); ``remote``
    components are not started either but served by hand elsewhere and stepped in lockstep.
    ``on_fault(fault)`` is called the moment a component fault is detected, before the
    clean-up, the summary and the plot (the CLI prints its one-line error there).

    ``execution``: ``"bus"`` (a process per component, Zenoh) or ``"in_process"`` (direct
    calls, :mod:`orchestrator.engine.in_process`); None = the scenario's ``execution``. Both write
    the same recording bytes for the same scenario and seed. ``parallel`` (in-process): step
    a wave's components at once, each on its own thread, instead of one after the other on
    this thread (same recording). ``pipeline`` (in-process, not with ``parallel``): defer the
    steps whose outputs are not needed yet (:mod:`orchestrator.engine.in_process`; same recording);
    False steps every component at its place in the schedule. ``batch_ticks`` (bus): send
    the components that many ticks of steps per query (:class:`Orchestrator`; same recording).
    """
    out_dir = Path(out_dir)
    metrics = RunMetrics(plan.scenario)
    execution = execution or plan.scenario.execution
    engines = {"in_process": InProcessOrchestrator, "bus": Orchestrator}
    if execution not in engines:
        raise ValueError(f"execution must be 'bus' or 'in_process', got {execution!r}")
    options = {
        "run_id": run_id,
        "progress": progress,
        "observers": [metrics.observe],
        "on_fault": on_fault,
        "realtime_speed": realtime_speed,
        "live": live,
    }
    if execution == "bus":
        options.update(
            listen=listen,
            connect=connect,
            external=external,
            zenoh_config=zenoh_config,
            remote=remote,
            batch_ticks=batch_ticks,
        )
    elif external or zenoh_config or remote or batch_ticks != 1:
        raise ValueError(
            "external and remote components, a zenoh config and batches of ticks need the bus "
            "(not --in-process)"
        )
    else:
        options["parallel"] = parallel
        options["pipeline"] = pipeline
    orchestrator = engines[execution](plan, out_dir, **options)
    failure = None
    unwritten: dict[str, str] = {}
    try:
        orchestrator.run(lambda t_ns: metrics.verdict(orchestrator.latest))
    except (ComponentFault, RecordingError) as error:
        failure = error
    finally:
        result = getattr(orchestrator, "result", None)
        if result is not None:
            summary = metrics.summary(result)
            # how the run was stepped: its wall time and real-time factor depend on it
            summary["execution"] = execution
            if execution == "bus":
                summary["batch_ticks"] = orchestrator.batch_ticks
            unwritten = write_run_outputs(out_dir, plan, metrics, summary, result.outcome)
    if failure is not None:  # what else is missing goes with it (the CLI's one line)
        failure.unwritten = describe_unwritten(out_dir, unwritten) if unwritten else ""
        raise failure
    if unwritten:
        raise OutputsError(out_dir, unwritten)
    return summary


def write_run_outputs(
    out_dir: Path, plan: Plan, metrics: RunMetrics, summary: dict, outcome: str
) -> dict[str, str]:
    """Write summary.json, trajectory.csv (where the scenario has a body pose) and
    trajectory.png, each to a hidden file beside it, then moved into place (a file is there
    whole or not at all); every one is tried. The names that could not be written, with
    the reason."""
    writers = {"summary.json": lambda path: write_summary(path, summary)}
    if plan.scenario.robot.body_pose is not None:
        writers["trajectory.csv"] = lambda path: write_trajectory(path, metrics)
    writers["trajectory.png"] = lambda path: plot_trajectory(
        path, plan.scenario, metrics, f"{plan.scenario.name}: {outcome}"
    )
    unwritten = {}
    for name, write in writers.items():
        target = out_dir / name
        partial = target.with_name(f".{target.stem}.partial{target.suffix}")  # same format
        try:
            write(partial)
            os.replace(partial, target)
        except OSError as error:
            unwritten[name] = error.strerror or str(error)
            with contextlib.suppress(OSError):
                partial.unlink(missing_ok=True)
    return unwritten
