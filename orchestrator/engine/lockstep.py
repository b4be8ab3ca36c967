"""The lockstep loop that the bus and the in-process execution share: the clock (one tick of
the base step after the other, paced to the wall clock if asked), the schedule (the components
due at a tick, wave by wave, :class:`orchestrator.scenario.graph.Plan`), the samples each
consumer is given (:mod:`orchestrator.engine.history`), and what every output sample goes to (the
recording, tick by tick; the live view; the observers). How a wave's components are stepped is the
subclass's: :class:`orchestrator.engine.bus.Orchestrator` (processes on the bus) and
:class:`orchestrator.engine.in_process.InProcessOrchestrator` (direct calls).
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from components.sdk import wire
from components.sdk.samples import Sample
from orchestrator.engine.faults import ComponentFault, RecordingError, terminated_reason
from orchestrator.engine.history import History, setup_request, start_samples, world_to_json
from orchestrator.environment import software_environment
from orchestrator.recording.mcap_file import Recorder
from orchestrator.scenario.graph import Plan


class _StopRequest:
    """Whether a stop was requested in this process: set by :func:`request_stop` (the CLI's
    Ctrl-C / SIGTERM handler), read by the lockstep loop between ticks, so an interrupted run
    ends at a tick boundary, never inside a call. A plain attribute, so setting it takes no
    lock: the handler runs in the main thread between any two of its lines, and a lock the
    interrupted code holds (``threading.Event``'s, inside its own ``wait``) would never be
    released."""

    requested: bool = False


_STOP = _StopRequest()


def stop_requested() -> bool:
    """Whether :func:`request_stop` has been called in this process."""
    return _STOP.requested


def request_stop() -> bool:
    """Ask the running lockstep loop to stop at the next tick boundary (outcome
    ``interrupted``); returns True if a stop had already been requested. Safe in a signal
    handler: it takes no lock."""
    already = _STOP.requested
    _STOP.requested = True
    return already


#: the longest a realtime run's wait sleeps at once [s]: a stop is seen within this (a signal
#: interrupts the sleep only to run its handler, and the sleep then goes on)
STOP_POLL_S = 0.05


def _wait_unless_stopped(seconds: float) -> None:
    """Sleep ``seconds`` (a realtime run's wait for its tick), waking within
    :data:`STOP_POLL_S` of :func:`request_stop` (then KeyboardInterrupt)."""
    deadline = time.monotonic() + seconds
    while not _STOP.requested:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return
        time.sleep(min(remaining, STOP_POLL_S))
    raise KeyboardInterrupt


@dataclass
class RunResult:
    run_id: str
    outcome: (
        str  # "time_limit", "goal_reached", "collision", "stop_condition", "terminated",
        # "fault", "interrupted"
    )
    reason: str
    end_time_ns: int
    steps: dict[str, int]
    wall_time_s: float
    recording: Path | None
    latest: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    component: str | None = None  # the faulty component (outcome "fault")
    worst_lag_s: float | None = None  # realtime runs: the largest lag behind the wall clock


class LockstepEngine:
    """Runs one checked :class:`Plan`: :meth:`run` (start, lockstep loop, shutdown), or
    :meth:`start`, :meth:`step_tick` / :meth:`run_loop` and :meth:`shutdown` separately.
    Subclasses start and stop the components (:meth:`start`, :meth:`shutdown`) and step them
    (:meth:`_setup_components`, :meth:`_step_wave`)."""

    #: how the components are executed, as written into the recording's metadata
    execution = "?"

    def __init__(
        self,
        plan: Plan,
        out_dir: str | Path,
        run_id: str | None = None,
        progress: Callable[[int, int], None] | None = None,
        observers: list[Callable[[str, str, int, np.ndarray], None]] | None = None,
        record: bool = True,
        on_fault: Callable[[ComponentFault], None] | None = None,
        realtime_speed: float | None = None,
        live=None,
    ):
        self.plan = plan
        self.scenario = plan.scenario
        self.out_dir = Path(out_dir)
        self.run_id = run_id or uuid.uuid4().hex[:12]
        self.progress = progress
        self.observers = list(observers or [])
        self.record = record
        #: called with the fault the moment it is detected, before the clean-up (which can
        #: take seconds: polite terminate, then signals); the CLI prints its one line there
        self.on_fault = on_fault
        #: simulated time [ns] up to which every tick has completed (the recording holds them)
        self.completed_ns = 0
        #: pace simulated time to the wall clock at this speed (None: as fast as possible)
        self.realtime_speed = realtime_speed
        self.worst_lag_s = 0.0  # the largest delay of a tick behind its wall-clock time
        #: components not stepped here (bus runs: free-running processes, robot I/O)
        self.external: list[str] = []
        #: an :class:`orchestrator.recording.live.LiveView` (or None) offered every output sample
        self.live = live
        self.recorder: Recorder | None = None
        self.steps = {name: 0 for name in plan.descriptions}
        self.latest: dict[tuple[str, str], np.ndarray] = {}
        self._watched = self._watched_signals()
        # per consumer, once: (input name, wire schema, its connection or None), in port order
        self._input_plan: dict[str, list] = {}
        for consumer, description in plan.descriptions.items():
            connected = {c.target.variable: c for c in plan.inputs_by_consumer[consumer]}
            self._input_plan[consumer] = [
                (name, wire.schema_name(variable), connected.get(name))
                for name, variable in description.inputs.items()
            ]
        #: the recording's samples of the tick being stepped (written when it completes)
        self._tick_records: list[tuple] | None = None
        self._waves: dict[tuple[str, ...], list[list[str]]] = {}  # due set -> waves
        self._recorded = self._recorded_signals()
        self._samples: dict[tuple[str, str], int] = dict.fromkeys(self._recorded, 0)

    def _open_outputs(self) -> None:
        """The output folder and the recording (with its metadata records)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "logs").mkdir(exist_ok=True)
        if self.record:
            self.recorder = Recorder(
                self.out_dir / "recording.mcap",
                self.plan.descriptions,
                set(self._recorded),
                zstd_level=self.scenario.record.zstd_level,
            )
            self._record_metadata()

    def _record_metadata(self) -> None:
        assert self.recorder is not None
        self.recorder.metadata(
            "run",
            {
                "run_id": self.run_id,
                "execution": self.execution,
                "scenario": self.scenario.name,
                "seed": str(self.scenario.seed),
                "base_step_ns": str(self.scenario.base_step_ns),
                "stop_time_ns": str(self.scenario.stop_time_ns),
            },
        )
        self.recorder.metadata(
            "scenario", {"file": self.scenario.file, "resolved": json.dumps(self.scenario.data)}
        )
        self.recorder.metadata(
            "descriptions", {n: json.dumps(d.to_dict()) for n, d in self.plan.descriptions.items()}
        )
        self.recorder.metadata("periods_ns", {n: str(p) for n, p in self.plan.periods_ns.items()})
        self.recorder.metadata("environment", software_environment())

    def _setup_all(self, deadline: float) -> None:
        world_json = world_to_json(self.scenario)
        requests = {
            name: setup_request(self.plan, name, self.run_id, world_json)
            for name in self.plan.descriptions
            if name not in self.external
        }
        self._add_data_plane(requests)
        replies = self._setup_components(requests, deadline)
        self.history: dict[tuple[str, str], History] = {}
        keep = {}
        for connections in self.plan.inputs_by_consumer.values():
            for c in connections:
                key = (c.source.component, c.source.variable)
                keep[key] = max(keep.get(key, 0), c.delay_ns)
        for name, description in self.plan.descriptions.items():
            for output in description.outputs:
                self.history[(name, output)] = History(keep.get((name, output), 0))
        for name in self.plan.descriptions:  # fixed order: deterministic recording
            self._store(name, replies.get(name, []), 0)
        self._fallbacks = {
            (consumer, name): sample
            for consumer in self._input_plan
            for name, sample in start_samples(self.plan, consumer).items()
        }

    def _add_data_plane(self, requests: dict[str, wire.SetupRequest]) -> None:
        """Bus runs: where the components' inputs are published (nothing here)."""

    def _setup_components(self, requests: dict[str, wire.SetupRequest], deadline: float):
        """Set every component up; its initial output samples, by component."""
        raise NotImplementedError

    def _step_wave(self, wave: list[str], t_ns: int) -> dict[str, list]:
        """Step the components of one wave (independent of each other) at ``t_ns``; their
        output samples, by component."""
        raise NotImplementedError

    def _due(self, t_ns: int) -> tuple[str, ...]:
        """The components stepped at ``t_ns``."""
        return tuple(self.plan.due(t_ns))

    def start(self) -> None:
        raise NotImplementedError

    def shutdown(self) -> None:
        raise NotImplementedError

    def _store(
        self, name: str, samples: list[Sample], step_t_ns: int, records: list | None = None
    ) -> None:
        """Keep, record and watch the output samples of one step of ``name`` made at
        ``step_t_ns``. Nothing is encoded or decoded here unless needed: the recorder and the
        live view take bytes, the watched signals arrays. The samples to record go to
        ``records`` if given (the in-process pipeline keeps one list per step), else to the
        tick being stepped."""
        if records is None:
            records = self._tick_records
        for sample in samples:
            port, stamp = sample.name, sample.stamp
            key = (name, port)
            self.history[key].add(stamp, sample)
            if self.live is not None:
                self.live.publish(name, port, sample.payload(), stamp)
            if self.recorder is not None and key in self._recorded:
                if self._samples[key] % self._recorded[key] == 0:
                    record = (name, port, sample, stamp, step_t_ns)
                    if records is None:
                        self.recorder.write(*record)
                    else:
                        records.append(record)
                self._samples[key] += 1
            if key in self._watched:
                array = sample.array()
                self.latest[key] = array
                for observer in self.observers:
                    observer(name, port, stamp, array)

    def _recorded_signals(self) -> dict[tuple[str, str], int]:
        """Outputs the recording holds -> write every n-th sample (scenario ``record``)."""
        settings = self.scenario.record
        excluded = {(r.component, r.variable) for r in settings.exclude}
        every = {(r.component, r.variable): n for r, n in settings.every.items()}
        recorded = {}
        for name, description in self.plan.descriptions.items():
            for variable_name, variable in description.outputs.items():
                key = (name, variable_name)
                if key in excluded or (not settings.images and variable.kind == "image"):
                    continue
                recorded[key] = every.get(key, 1)
        return recorded

    def _watched_signals(self) -> set[tuple[str, str]]:
        s = self.scenario
        refs = [c.signal for c in s.stop_when] + [
            s.robot.body_pose,
            s.robot.camera_pose,
            s.robot.contact,
            s.robot.overlap,
        ]
        return {(r.component, r.variable) for r in refs if r is not None}

    def _inputs_for(self, consumer: str, t_ns: int) -> list[tuple[str, str, Sample]]:
        """Every input of ``consumer`` at time t as (input name, wire schema, sample):
        connected ones from their producer's history (at t - delay), the others from their
        start value."""
        return [
            (name, schema, self._input_sample(consumer, name, connection, t_ns))
            for name, schema, connection in self._input_plan[consumer]
        ]

    def _input_sample(self, consumer: str, name: str, connection, t_ns: int) -> Sample:
        """Input ``name`` of ``consumer`` at time t (see :meth:`_inputs_for`)."""
        sample = None
        if connection is not None:
            source = connection.source
            history = self.history[(source.component, source.variable)]
            sample = history.at(t_ns - connection.delay_ns)
        if sample is None:
            sample = self._fallbacks.get((consumer, name))
        if sample is None:
            raise ComponentFault(
                consumer,
                f"input {consumer}.{name} has no value at t = {t_ns / 1e9:.3f} s (its producer "
                f"{connection.source if connection else '-'} has not produced one yet): "
                "give the input a start value",
            )
        return sample

    def step_tick(self, t_ns: int) -> None:
        """Step every component due at ``t_ns``, wave by wave. The tick is atomic in the
        recording: its samples are written once every wave has answered, so a run that fails
        inside a tick ends its recording with the last complete tick."""
        self._tick_records = []
        try:
            self._step_waves(t_ns)
            if self.recorder is not None and self._tick_records:
                self.recorder.write_many(self._tick_records, t_ns)  # later ticks stamp >= t
        finally:
            self._tick_records = None

    def _waves_at(self, t_ns: int) -> list[list[str]]:
        """The waves of the components due at ``t_ns``."""
        due = self._due(t_ns)
        waves = self._waves.get(due)
        if waves is None:  # the due sets repeat with the periods' least common multiple
            waves = self._waves[due] = self.plan.waves(list(due))
        return waves

    def _recorded_until(self, t_ns: int) -> int:
        """Simulated time up to which the recording holds every tick, once the tick that ends
        at ``t_ns`` has been stepped (the in-process pipeline writes some ticks later)."""
        return t_ns

    def _step_waves(self, t_ns: int) -> None:
        for wave in self._waves_at(t_ns):
            outputs = self._step_wave(wave, t_ns)
            for name in wave:  # fixed order: deterministic recording
                self._store(name, outputs[name], t_ns)
                self.steps[name] += 1

    def run_loop(self, stop_check: Callable[[int], tuple[str, str] | None]) -> tuple[str, str, int]:
        """Step tick after tick until ``stop_check(t_ns)`` (asked after every tick) gives a
        verdict (outcome, reason) or ``stop_time`` is reached; (outcome, reason, end time)."""
        return _drive(self.ticking(stop_check))

    def ticking(
        self, stop_check: Callable[[int], tuple[str, str] | None]
    ) -> Generator[Any, None, tuple[str, str, int]]:
        """:meth:`run_loop` as a generator: whatever a tick's steps yield
        (:meth:`_tick_steps`: an in-process run pausing for an agent, ``pause_for``) is
        yielded to the driver, which resumes the tick with ``next``. Returns (outcome, reason,
        end time)."""
        tick = self.plan.tick_ns
        stop = self.scenario.stop_time_ns
        t_ns = 0
        last_progress = 0.0
        wall_start = time.monotonic()
        while t_ns < stop:
            if _STOP.requested:
                raise KeyboardInterrupt
            if self.realtime_speed:  # tick t starts at its wall-clock time, without drift
                behind = time.monotonic() - (wall_start + t_ns / 1e9 / self.realtime_speed)
                if behind < 0:
                    _wait_unless_stopped(-behind)
                else:
                    self.worst_lag_s = max(self.worst_lag_s, behind)
            yield from self._tick_steps(t_ns)
            t_ns += tick
            self.completed_ns = self._recorded_until(t_ns)
            if t_ns % (tick * 64) == 0:
                for history in self.history.values():
                    history.prune(t_ns)
            verdict = stop_check(t_ns)
            if verdict is not None:
                return verdict[0], verdict[1], t_ns
            if self.progress is not None and time.monotonic() - last_progress > 0.1:
                last_progress = time.monotonic()
                self.progress(t_ns, stop)
        return "time_limit", f"reached stop_time {stop / 1e9:g} s", t_ns

    def _tick_steps(self, t_ns: int) -> Generator[Any, None, None]:
        """:meth:`step_tick` as a generator; here it yields nothing (a subclass that can
        pause inside a tick yields there)."""
        self.step_tick(t_ns)
        yield from ()

    def run(self, stop_check: Callable[[int], tuple[str, str] | None] | None = None) -> RunResult:
        """Start, step until a verdict (``stop_check``, ``stop_time``), shut down; the
        :class:`RunResult` (also kept as :attr:`result`). A component fault is raised after
        the shutdown (the result holds the run up to it)."""
        return _drive(self.running(stop_check))

    def running(
        self, stop_check: Callable[[int], tuple[str, str] | None] | None = None
    ) -> Generator[Any, None, RunResult]:
        """:meth:`run` as a generator that passes up what the ticks yield (:meth:`ticking`):
        what an environment's driver steps (``hector.env``)."""
        started = time.monotonic()
        outcome, reason, end, component = "fault", "", 0, None
        unfinished: RecordingError | None = None
        try:
            self.start()
            outcome, reason, end = yield from self.ticking(stop_check or (lambda t: None))
        except ComponentFault as fault:
            ended = terminated_reason(fault)  # a component (an FMU) ended the simulation
            outcome, reason, end, component = (
                "fault" if ended is None else "terminated",
                str(fault) if ended is None else ended,
                self.completed_ns,
                fault.component,
            )
            if ended is None:
                if self.on_fault is not None:
                    self.on_fault(fault)
                raise
        except RecordingError as error:  # a full disk: the recording ends where it could
            outcome, reason, end = "error", str(error), self.completed_ns
            raise
        except KeyboardInterrupt:
            outcome, reason, end = (
                "interrupted",
                "interrupted by the user (Ctrl-C)",
                self.completed_ns,
            )
            raise
        finally:
            try:
                self.shutdown()
            except RecordingError as error:  # the file could not be finished (a full disk)
                if outcome not in ("fault", "interrupted", "error"):
                    outcome, reason = "error", str(error)
                unfinished = error
            self.result = RunResult(
                self.run_id,
                outcome,
                reason,
                end,
                dict(self.steps),
                time.monotonic() - started,
                self.recorder.path if self.recorder else None,
                dict(self.latest),
                component,
                self.worst_lag_s if self.realtime_speed else None,
            )
        if unfinished is not None:  # the run itself ended well, its recording did not
            raise unfinished
        return self.result


def _drive(generator: Generator):
    """Drive a generator that does not pause (nothing to yield) to its return value."""
    try:
        while True:
            next(generator)
    except StopIteration as done:
        return done.value
