"""The options of a run and of a sweep, and the one place of the rules about which go together.

``hector run``'s flags and :func:`hector.run`'s keywords are both translated into a call of
:func:`run_options` (``hector sweep`` and :func:`hector.sweep` into :func:`sweep_options`),
which checks them and returns one frozen object the engine is started from. A problem is one
line in the words of the front door that gave the option: a :class:`Door` is its phrasebook
(:data:`CLI`: ``--batch-ticks``, :data:`API`: ``batch_ticks``), so a rule is written once and
reads the same from either door but for the names.

Importing this module is cheap (``hector --help`` imports it): the engine's limits are read
where a rule needs them.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from components.sdk.auth import ENV_VAR as RUN_KEY_ENV
from components.sdk.auth import RunKey, RunKeyError
from components.sdk.problems import SEED_MAX, Problem, ProblemsError

#: the executions a run has: every component in this process, or each its own over Zenoh
EXECUTIONS = ("in_process", "bus")
#: the fastest pacing a realtime run takes [simulated s per wall s]; faster is an unpaced run
MAX_SPEED = 1e6


@dataclass(frozen=True)
class Door:
    """How a front door words its options in a problem: each field is an option's name as the
    problem's field (``out``: ``--out``), or a phrase that gives an option (``speed_of``:
    ``--speed {:g}``, formatted with the value)."""

    out: str
    force: str
    speed: str
    external: str
    remote: str
    parallel: str
    pipeline: str
    batch_ticks: str
    bus: str  #: the bus's own options (listen, connect, zenoh config) together
    realtime: str  #: giving realtime pacing
    speed_of: str  #: giving a speed
    in_process: str  #: giving the in-process execution
    out_dir: str  #: giving an out folder
    on_bus: str  #: how to run on the bus
    trials: str
    trials_of: str
    seed: str
    workers: str
    workers_of: str
    scheduler: str
    timeout: str
    set: str  #: the overrides
    set_of: str  #: one override, formatted with its key
    set_example: str  #: an override written out
    vary: str  #: the swept values
    vary_of: str  #: one swept key, formatted with it
    record_images: str  #: recording the images
    bus_runs: str  #: a sweep's runs on the bus


#: the command line's words: its flags
CLI = Door(
    out="--out",
    force="--force",
    speed="--speed",
    external="--external",
    remote="--remote",
    parallel="--parallel",
    pipeline="--no-pipeline",
    batch_ticks="--batch-ticks",
    bus="--listen/--connect/--zenoh-config",
    realtime="--realtime",
    speed_of="--speed {:g}",
    in_process="--in-process",
    out_dir="--out DIR",
    on_bus="no --in-process, execution: bus",
    trials="--trials",
    trials_of="--trials {}",
    seed="--seed",
    workers="--workers",
    workers_of="{}",
    scheduler="--scheduler",
    timeout="--run-timeout",
    set="--set",
    set_of="--set {}",
    set_example="--set stop_time=5",
    vary="--vary",
    vary_of="--vary {}",
    record_images="--record-images",
    bus_runs="--bus",
)

#: the Python API's words: its keyword arguments
API = Door(
    out="out",
    force="force",
    speed="speed",
    external="external",
    remote="remote",
    parallel="parallel",
    pipeline="pipeline",
    batch_ticks="batch_ticks",
    bus="listen/connect/zenoh_config",
    realtime="realtime=True",
    speed_of="speed={:g}",
    in_process="execution='in_process'",
    out_dir="out=DIR",
    on_bus="execution='bus'",
    trials="trials",
    trials_of="trials={}",
    seed="seed",
    workers="workers",
    workers_of="workers={}",
    scheduler="scheduler",
    timeout="timeout",
    set="set",
    set_of="set[{!r}]",
    set_example="set={'stop_time': 5}",
    vary="vary",
    vary_of="vary[{!r}]",
    record_images="record_images",
    bus_runs="bus",
)


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class RunOptions:
    """How one run is made, checked (:func:`run_options`): the same for either front door."""

    execution: str  #: ``"in_process"`` or ``"bus"``
    out: Path | None = None  #: the run's folder; None: the front door's default one
    force: bool = False  #: clear another run's files in ``out`` first
    realtime_speed: float | None = None  #: simulated s per wall s; None: unpaced
    external: tuple[str, ...] = ()  #: components not started: free-running outside blocks
    remote: tuple[str, ...] = ()  #: components not started: served elsewhere, in lockstep
    parallel: bool = False  #: in-process: a wave's components at once, on threads
    pipeline: bool = True  #: in-process: the steps needed later finished when needed
    batch_ticks: int = 1  #: bus: ticks of steps per query
    listen: tuple[str, ...] = ()  #: zenoh endpoints to listen on (bus)
    connect: tuple[str, ...] = ()  #: zenoh endpoints to connect to (bus)
    zenoh_config: str | None = None  #: a Zenoh config file (bus)
    run_id: str | None = None  #: the key prefix; None: a random one

    def engine_arguments(self) -> dict:
        """The keywords of :func:`orchestrator.runs.run_scenario` these options give."""
        return {
            "listen": list(self.listen) or None,
            "connect": list(self.connect) or None,
            "zenoh_config": self.zenoh_config,
            "execution": self.execution,
            "realtime_speed": self.realtime_speed,
            "external": list(self.external),
            "remote": list(self.remote),
            "run_id": self.run_id,
            "parallel": self.parallel,
            "pipeline": self.pipeline,
            "batch_ticks": self.batch_ticks,
        }


def run_options(
    door: Door,
    execution: str,
    components: Iterable[str] = (),
    *,
    out: str | Path | None = None,
    force: bool = False,
    realtime: bool = False,
    speed: float | None = None,
    external: Iterable[str] = (),
    remote: Iterable[str] = (),
    parallel: bool = False,
    pipeline: bool = True,
    batch_ticks: int | None = None,
    listen: Iterable[str] = (),
    connect: Iterable[str] = (),
    zenoh_config: str | None = None,
    run_id: str | None = None,
) -> RunOptions:
    """Check a run's options and return them as :class:`RunOptions`; every problem at once, one
    line each in ``door``'s words, as a :class:`ProblemsError`.

    ``execution``: the run's (the command line: ``in_process`` with ``--in-process``, else the
    scenario's); ``components``: the scenario's component names (``external`` and ``remote``
    must name them); ``speed``: with ``realtime``, its pacing (default 1); ``batch_ticks``:
    None for the default (8 on the bus where batches can be kept, else 1). A component served
    elsewhere (``remote``), and any bus run where it is set, needs the run's key
    ``HECTOR_RUN_KEY`` of this process's environment.

    The rules come in three groups, each told once the one before holds: how the run is
    stepped, then ``force`` without ``out``, then bus options on an in-process run."""
    if execution not in EXECUTIONS:
        message = f"must be 'in_process' or 'bus', got {execution!r}"
        _raise([Problem("execution", message, "")])
    external, remote = tuple(external), tuple(remote)
    problems = _speed_problems(door, realtime, speed)
    speed = (1.0 if speed is None else speed) if realtime else None  # None: unpaced
    problems += _component_problems(door, execution, list(components), external, remote)
    problems += _key_problems(door, execution, external, remote)
    problems += _stepping_problems(door, execution, speed, external, parallel, pipeline)
    problems += _batch_problems(door, execution, batch_ticks, speed, external, remote)
    _raise(problems)
    if force and out is None:
        _raise(
            [Problem(door.force, f"clears the folder given by {door.out}", f"add {door.out_dir}")]
        )
    listen, connect = tuple(listen or ()), tuple(connect or ())
    if execution == "in_process" and (listen or connect or zenoh_config):
        fix = f"drop them, or run on the bus ({door.on_bus})"
        _raise([Problem(door.bus, "an in-process run has no bus", fix)])
    if external or remote:
        run_id = run_id or uuid.uuid4().hex[:12]
    if batch_ticks is None:
        batch_ticks = _default_batch_ticks(execution, speed, external, remote)
    return RunOptions(
        execution=execution,
        out=None if out is None else Path(out),
        force=force,
        realtime_speed=speed,
        external=external,
        remote=remote,
        parallel=parallel,
        pipeline=pipeline,
        batch_ticks=batch_ticks,
        listen=listen,
        connect=connect,
        zenoh_config=zenoh_config,
        run_id=run_id,
    )


def _raise(problems: list[Problem]) -> None:
    if problems:
        raise ProblemsError(problems)


def _speed_problems(door: Door, realtime: bool, speed: float | None) -> list[Problem]:
    """A speed without realtime pacing, or one out of range (``speed``: as given)."""
    if speed is not None and not realtime:
        fix = f"add {door.realtime} {door.speed_of.format(speed)}"
        return [Problem(door.speed, f"only paces a {door.realtime} run", fix)]
    if realtime and speed is not None and not (speed > 0 and speed < MAX_SPEED):
        return [
            Problem(
                door.speed,
                f"must be a factor above 0 and below {MAX_SPEED:g} simulated s per wall s, "
                f"got {speed:g}",
                f"e.g. {door.speed_of.format(0.5)} (half real time); leave out "
                f"{door.realtime} to run unpaced",
            )
        ]
    return []


def _component_problems(
    door: Door, execution: str, names: list[str], external: tuple, remote: tuple
) -> list[Problem]:
    """External and remote components the scenario does not have, or on an in-process run."""
    problems = []
    for flag, given in ((door.external, external), (door.remote, remote)):
        for name in given:
            if name not in names:
                problems.append(
                    Problem(flag, f"no component {name!r}", f"use one of {', '.join(names)}")
                )
        if given and execution == "in_process":
            problems.append(Problem(flag, "needs the bus", f"drop {door.in_process}"))
    return problems


def _key_problems(door: Door, execution: str, external: tuple, remote: tuple) -> list[Problem]:
    """A bad run key on the bus; a remote component without a key, or also external."""
    problems = []
    key = os.environ.get(RUN_KEY_ENV)
    if execution == "bus" and key:
        try:
            RunKey.from_environment()
        except RunKeyError as error:
            problems.append(Problem(RUN_KEY_ENV, str(error), "unset it, or give 64 hex digits"))
    for name in remote:
        if name in external:
            problems.append(
                Problem(door.remote, f"{name!r} is also {door.external}", "give one of them")
            )
    if remote and not key:
        problems.append(
            Problem(
                door.remote,
                "a component served elsewhere needs the run's key",
                f"export the same {RUN_KEY_ENV} (64 hex digits) here and where it runs",
            )
        )
    return problems


def _stepping_problems(
    door: Door,
    execution: str,
    speed: float | None,
    external: tuple,
    parallel: bool,
    pipeline: bool,
) -> list[Problem]:
    """An outside block without realtime pacing; in-process stepping options on the bus."""
    problems = []
    if external and speed is None:
        fix = f"add {door.realtime}"
        problems.append(Problem(door.external, "an outside block runs on the wall clock", fix))
    for flag, given in ((door.parallel, parallel), (door.pipeline, not pipeline)):
        if given and execution != "in_process":
            fix = f"add {door.in_process}"
            problems.append(Problem(flag, "only means something in-process", fix))
    return problems


def _batch_problems(
    door: Door,
    execution: str,
    batch_ticks: int | None,
    speed: float | None,
    external: tuple,
    remote: tuple,
) -> list[Problem]:
    """Ticks per query out of range, in-process, or where batches cannot be kept."""
    if batch_ticks is None:
        return []  # the default: below
    from orchestrator.engine.bus import MAX_BATCH_TICKS, batches_refused

    if not 1 <= batch_ticks <= MAX_BATCH_TICKS:
        return [Problem(door.batch_ticks, f"must be 1 to {MAX_BATCH_TICKS}", "give e.g. 8")]
    if batch_ticks == 1:
        return []  # tick by tick: goes with everything
    if execution == "in_process":
        fix = f"leave out {door.in_process}"
        return [Problem(door.batch_ticks, "only means something on the bus", fix)]
    refused = batches_refused(speed, list(external), list(remote))
    return [Problem(door.batch_ticks, *refused)] if refused else []


def _default_batch_ticks(
    execution: str, speed: float | None, external: tuple, remote: tuple
) -> int:
    """Ticks per query where none are given: the engine's default on the bus, else 1."""
    if execution != "bus":
        return 1
    from orchestrator.engine.bus import default_batch_ticks

    return default_batch_ticks(speed, list(external), list(remote))


# --------------------------------------------------------------------------- a sweep


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep's runs are made and spread, checked (:func:`sweep_options`)."""

    trials: int  #: runs per grid point; trial k has seed ``seed + k``
    seed: int  #: trial 0's seed
    workers: int  #: processes of a local cluster (unused with ``scheduler``)
    scheduler: object = None  #: an existing cluster's address or client; None: a local one
    timeout: float | None = None  #: wall-time limit of one run [s]
    record_images: bool = False  #: keep image outputs in the runs' recordings
    bus: bool = False  #: each run over the bus (else in-process)
    retry_failed: bool = False  #: rerun the stored runs that failed

    def sweep_arguments(self) -> dict:
        """The keywords of :func:`orchestrator.sweep.run_sweep` these options give."""
        return {
            "trials": self.trials,
            "seed": self.seed,
            "workers": self.workers,
            "scheduler": self.scheduler,
            "timeout": self.timeout,
            "record_images": self.record_images,
            "bus": self.bus,
            "retry_failed": self.retry_failed,
        }


def sweep_options(
    door: Door,
    *,
    trials: int,
    seed: int,
    workers: int | None = None,
    scheduler: object = None,
    timeout: float | None = None,
    record_images: bool = False,
    bus: bool = False,
    retry_failed: bool = False,
    check_scheduler: Callable[[object], Problem | None] | None = None,
) -> SweepOptions:
    """Check a sweep's options and return them as :class:`SweepOptions`; every problem at
    once, one line each in ``door``'s words, as a :class:`ProblemsError`.

    ``seed``: trial 0's (the scenario's, checked); ``workers``: None for one per CPU core (and
    nothing to conflict with ``scheduler``'s own workers); ``check_scheduler(scheduler)``: a
    problem of the scheduler itself (the command line's: empty, or nothing listening)."""
    problems = []
    if trials < 1:
        problems.append(
            Problem(door.trials, f"must be >= 1, got {trials}", f"e.g. {door.trials_of.format(3)}")
        )
    elif seed + trials - 1 > SEED_MAX:
        problems.append(
            Problem(
                door.seed,
                f"trial seeds {seed} .. {seed} + {trials - 1} go past 2**63 - 1",
                f"use a smaller {door.seed}",
            )
        )
    if workers is not None and workers < 1:
        fix = f"e.g. {door.workers_of.format(2)}"
        problems.append(Problem(door.workers, f"must be >= 1, got {workers}", fix))
    if scheduler is not None and workers is not None:
        problems.append(
            Problem(
                door.workers,
                f"the cluster of {door.scheduler} has its own workers",
                f"drop {door.workers}",
            )
        )
    if scheduler is not None and check_scheduler is not None:
        problem = check_scheduler(scheduler)
        if problem is not None:
            problems.append(problem)
    if timeout is not None and not timeout > 0:
        problems.append(Problem(door.timeout, f"must be > 0, got {timeout}", "e.g. 600"))
    _raise(problems)
    return SweepOptions(
        trials=trials,
        seed=seed,
        workers=workers if workers is not None else (os.cpu_count() or 1),
        scheduler=scheduler,
        timeout=timeout,
        record_images=record_images,
        bus=bus,
        retry_failed=retry_failed,
    )
