"""In-process execution: the same component classes and the same schedule, with direct calls.

:class:`InProcessOrchestrator` is the lockstep loop of :mod:`orchestrator.engine.lockstep` (the one
the bus execution, :mod:`orchestrator.engine.bus`, runs too) with direct calls: every component is a :class:`components.sdk.runner.ComponentHost` in this process (the
very adapter that serves it on the bus), and a life-cycle call is a method call instead of a
Zenoh query. A port's value goes from producer to consumer as the array it is (a read-only
:class:`components.sdk.samples.Sample`) and is encoded only where it is recorded or published, in
the same bytes as on the bus; the schedule is the same :class:`orchestrator.scenario.graph.Plan`,
and a wave's outputs are stored in the wave's fixed order, so the recording is byte-identical to
the bus run of the same scenario and seed (only the ``run`` metadata's ``run_id`` and
``execution`` differ).

What the bus adds and this mode does not have: process isolation (a component that crashes the
interpreter ends the run), deadline supervision (``step_timeout`` is not enforced: a model that
hangs hangs the run) and the live ``hector/<run_id>/...`` output topics. It is the fast path for
sweeps and the one to use in a debugger (every component's code runs on this thread).

**The pipeline** (on by default, ``pipeline=False`` / ``hector run --no-pipeline`` to step
every component at its place in the schedule). A step whose outputs no consumer needs yet is
started at its place in the schedule and finished when the first consumer asks for its
outputs: the camera chain of the closed loop (renderer -> vision -> walknet, with the command's
one-frame delay) is finished one camera period later, and in between the GL driver renders the
frame on its own threads (llvmpipe) or the GPU while this thread steps the dynamics and the
walking controller (a component's ``step_async``, :class:`components.sdk.protocol.Component`).
Every step still runs on this thread, with the inputs it has in the serial order, and a
component's steps run one at a time in order; a step is deferred only if no stop condition or
robot signal watches its outputs. The recording is the serial run's byte for byte: each step's
samples go to its place in its tick, and a tick is written once all its steps have finished.
On a fault the recording ends where the serial run's ends (the ticks before the failing step;
an earlier deferred step that fails is the one reported); the watched signals (the summary's
path) may then include up to one camera period more than the serial run's.
"""

from __future__ import annotations

import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor

from components.sdk.problems import error_line
from components.sdk.runner import ComponentHost, load_class
from components.sdk.samples import Sample
from orchestrator.engine.faults import ComponentFault
from orchestrator.engine.lockstep import LockstepEngine, stop_requested

#: the pipeline finishes a deferred step at the latest when its tick is this many ticks old
#: (a step whose outputs no consumer takes would otherwise hold every later tick's records)
MAX_UNWRITTEN_TICKS = 64
#: a time after every tick (the pipeline's "no limit")
_NEVER = 2**63 - 1


class InProcessOrchestrator(LockstepEngine):
    """Runs a :class:`~orchestrator.scenario.graph.Plan` with every component in this process.

    By default every call is made on the calling thread, with the pipeline (the module's
    docstring): steps whose outputs are not needed yet are finished when they are;
    ``pipeline=False`` makes every step at its place, one after the other (the one to use to
    step through the schedule in a debugger). ``parallel=True``: the components of one wave are stepped at the same
    time, each on a thread of its own that makes every call of that component (an OpenGL
    context stays on the thread that made it); the wave's outputs are stored in the wave's
    fixed order once all have returned, so the recording is the serial run's, byte for byte.
    Threads gain only where the models release the GIL for long stretches; on the 2-core VM
    without a GPU they lose (docs/performance.md, "Where the closed loop's time goes": a wave's steps are
    short Python calls that convoy on the GIL), hence one thread by default."""

    execution = "in_process"

    #: engine options that only mean something on the bus
    BUS_ONLY = ("listen", "connect", "external", "zenoh_config")

    def __init__(self, plan, out_dir, parallel: bool = False, pipeline: bool = True, **options):
        """``options`` as for :class:`Orchestrator`, less the bus-only ones (:data:`BUS_ONLY`).
        ``pipeline``: defer steps whose outputs are not needed yet (the module's docstring;
        not with ``parallel``)."""
        given = sorted(k for k in self.BUS_ONLY if options.get(k))
        if given:
            raise ValueError(f"an in-process run has no bus: {', '.join(given)} need the bus")
        for name in self.BUS_ONLY:
            options.pop(name, None)
        super().__init__(plan, out_dir, **options)
        #: no component processes (the same attribute as a bus run's)
        self.processes: dict = {}
        self.parallel = bool(parallel)
        self.hosts: dict[str, ComponentHost] = {}
        #: one thread per component (parallel runs): every call of the component runs there
        self._threads: dict[str, ThreadPoolExecutor] = {}
        #: wall seconds spent in each component's life-cycle calls (model + adapter)
        self.call_seconds: dict[str, float] = dict.fromkeys(plan.descriptions, 0.0)
        #: of those, the seconds inside each model's own step (filled in at shutdown)
        self.model_seconds: dict[str, float] = {}
        self.pipeline = bool(pipeline) and not self.parallel
        #: pipeline: the components whose steps may be deferred, each one's unfinished step,
        #: the ticks not written yet (tick time, its steps' records in schedule order) and the
        #: time up to which the recording holds every tick
        self._deferrable: set[str] = set()
        self._jobs: dict[str, _Job] = {}
        self._unwritten: deque[tuple[int, list]] = deque()
        self._written_until = 0
        self._fault_t_ns: int | None = None  # the tick of the call that failed last
        #: a deferrable component whose deferred step pauses the run (:meth:`running`) just
        #: before it is finished, its inputs given (an agent's step: ``hector.env``)
        self.pause_for: str | None = None
        self._paused_job: _Job | None = None

    def start(self) -> None:
        self._open_outputs()
        for name, spec in self.scenario.components.items():
            try:
                component_class = load_class(spec.class_spec)
            except Exception as error:
                raise ComponentFault(name, f"component {name!r}: {error_line(error)}") from error
            self.hosts[name] = ComponentHost(component_class, name)
            if self.parallel:
                self._threads[name] = ThreadPoolExecutor(1, thread_name_prefix=f"hector-{name}")
        self._setup_all(deadline=float("inf"))
        watched = {name for name, _ in self._watched}
        self._deferrable = set(self.hosts) - watched if self.pipeline else set()

    def _setup_components(self, requests, deadline):
        return self._run_calls(
            "setup",
            {name: (self.hosts[name].setup_samples, (r,)) for name, r in requests.items()},
            0,
        )

    def _step_wave(self, wave: list[str], t_ns: int) -> dict[str, list[Sample]]:
        calls = {}
        for name in wave:
            inputs = {input_name: s.array() for input_name, _, s in self._inputs_for(name, t_ns)}
            calls[name] = (
                self.hosts[name].step_samples,
                (t_ns, self.plan.periods_ns[name], inputs),
            )
        return self._run_calls("step", calls, t_ns)

    def _run_calls(self, op: str, calls: dict, t_ns: int) -> dict[str, object]:
        """Make each component's call (function, arguments): at once on the components' own
        threads (parallel) or one after the other here; the results by component, or the
        first failure in the given order, as the bus path words it."""
        if self._threads:  # all submitted first, then waited for: they run at once
            futures = {
                name: self._threads[name].submit(self._timed, name, function, arguments)
                for name, (function, arguments) in calls.items()
            }
            outcomes = {name: future.result() for name, future in futures.items()}
        else:
            outcomes = {
                name: self._timed(name, function, arguments)
                for name, (function, arguments) in calls.items()
            }
        results = {}
        for name, (result, error) in outcomes.items():
            if error is not None:
                raise self._fault(name, op, t_ns, error) from error
            results[name] = result
        return results

    def _fault(self, name: str, op: str, t_ns: int, error: BaseException) -> ComponentFault:
        """The fault of a failed call, in the bus path's words."""
        self._fault_t_ns = t_ns
        return ComponentFault(
            name,
            f"component {name!r} failed in {op} at t = {t_ns / 1e9:.3f} s: {error_line(error)}",
        )

    def _call(self, name: str, t_ns: int, function, *arguments):
        """One step call (or half of one) on this thread, timed; a failure is its fault."""
        result, error = self._timed(name, function, arguments)
        if error is not None:
            raise self._fault(name, "step", t_ns, error) from error
        return result

    # ------------------------------------------------------------------------ the pipeline
    def step_tick(self, t_ns: int) -> None:
        if not self.pipeline:
            return super().step_tick(t_ns)
        for _ in self._tick_steps(t_ns):  # a pause (pause_for) needs running(): not here
            raise RuntimeError("step_tick cannot pause: step a run with pause_for by running()")

    def _tick_steps(self, t_ns: int):
        if not self.pipeline:
            yield from super()._tick_steps(t_ns)
            return
        self._fault_t_ns = None
        try:
            yield from self._pipeline_tick(t_ns)
            self._write_finished_ticks()
            if len(self._unwritten) > MAX_UNWRITTEN_TICKS:  # a step nobody asks for: finish it
                self._finish_steps_of(self._unwritten[0][1])
                self._write_finished_ticks()
        except ComponentFault as fault:
            raise self._recorded_fault(fault, t_ns) from None

    def _recorded_fault(self, fault: ComponentFault, t_ns: int) -> ComponentFault:
        """The fault to raise for ``fault`` of a call in tick ``t_ns``, the recording ended
        as the serial run's: that run would have finished and recorded every tick before the
        failing call's, so those are finished (a deferred step among them that fails came
        first and is the one returned); the failing tick and what came after it are never
        written."""
        failed_at = self._fault_t_ns if self._fault_t_ns is not None else t_ns
        earlier = self._settle(before_ns=failed_at)
        self._unwritten.clear()
        self.completed_ns = self._written_until
        return earlier or fault

    def _pipeline_tick(self, t_ns: int):
        """Step the components due at ``t_ns`` in schedule order: a deferrable one is started
        (or only given its inputs, if one of them is itself unfinished) and left unfinished;
        the others are stepped at once. A generator: it yields where :attr:`pause_for`'s
        step is about to be finished (:meth:`_pause_point`)."""
        entries: list = []  # per step, in schedule order: its records, or its job
        self._unwritten.append((t_ns, entries))
        for wave in self._waves_at(t_ns):
            stepped = []  # (name, its samples, its records) of the wave's undeferred steps
            for name in wave:
                if self.pause_for is not None and (paused := self._pause_point(name, t_ns)):
                    yield paused
                previous = self._jobs.get(name)
                if previous is not None:  # a component's steps run one at a time, in order
                    self._finish(previous)
                host, dt_ns = self.hosts[name], self.plan.periods_ns[name]
                inputs = self._pipeline_inputs(name, t_ns, deferred=name in self._deferrable)
                if name in self._deferrable:
                    feedthrough = self.plan.descriptions[name].feedthrough
                    job = _Job(name, t_ns, dt_ns, t_ns if feedthrough else t_ns + dt_ns, inputs)
                    if not any(isinstance(v, _Pending) for v in inputs.values()):
                        job.finish = self._call(
                            name, t_ns, host.submit_samples, t_ns, dt_ns, inputs
                        )
                    self._jobs[name] = job
                    entries.append(job)
                    continue
                records: list = []
                samples = self._call(name, t_ns, host.step_samples, t_ns, dt_ns, inputs)
                stepped.append((name, samples, records))
                entries.append(records)
            for name, samples, records in stepped:  # as serial: once the whole wave answered
                self._store(name, samples, t_ns, records)
                self.steps[name] += 1

    def _pipeline_inputs(self, consumer: str, t_ns: int, deferred: bool) -> dict:
        """The inputs of ``consumer`` at ``t_ns`` as the serial run gives them. An input whose
        sample is the output of an unfinished step: that step is finished first, or, for a
        deferred consumer, the input refers to it (:class:`_Pending`)."""
        inputs = {}
        for name, _, connection in self._input_plan[consumer]:
            if connection is not None:
                job = self._jobs.get(connection.source.component)
                if job is not None and job.stamp <= t_ns - connection.delay_ns:
                    if deferred:
                        inputs[name] = _Pending(job, connection.source.variable)
                        continue
                    self._finish(job)
            inputs[name] = self._input_sample(consumer, name, connection, t_ns).array()
        return inputs

    def _finish(self, job: _Job) -> None:
        """Finish a deferred step (and first the unfinished steps it takes inputs from)."""
        if job.samples is not None:
            return
        name = job.name
        for input_name, value in job.inputs.items():
            if isinstance(value, _Pending):
                self._finish(value.job)
                job.inputs[input_name] = value.job.samples[value.variable].array()
        if job.finish is None:
            host = self.hosts[name]
            job.finish = self._call(
                name, job.t_ns, host.submit_samples, job.t_ns, job.dt_ns, job.inputs
            )
        samples = self._call(name, job.t_ns, job.finish)
        self._store(name, samples, job.t_ns, job.records)
        job.samples = {sample.name: sample for sample in samples}
        job.inputs = {}
        self.steps[name] += 1
        if self._jobs.get(name) is job:
            del self._jobs[name]

    def _finish_steps_of(self, entries: list) -> None:
        """Finish the deferred steps among one tick's entries."""
        for entry in entries:
            if isinstance(entry, _Job):
                self._finish(entry)

    def _write_finished_ticks(self, before_ns: int = _NEVER) -> None:
        """Write the oldest ticks (before ``before_ns``) whose steps have all finished, in
        order."""
        while self._unwritten:
            t_ns, entries = self._unwritten[0]
            if t_ns >= before_ns or any(isinstance(e, _Job) and e.samples is None for e in entries):
                return
            self._unwritten.popleft()
            if self.recorder is not None:
                records = [r for e in entries for r in (e.records if isinstance(e, _Job) else e)]
                if records:
                    self.recorder.write_many(records, t_ns)  # later ticks stamp >= t
            self._written_until = t_ns + self.plan.tick_ns

    def _settle(self, before_ns: int = _NEVER) -> ComponentFault | None:
        """Finish and write every tick before ``before_ns``; the fault of a step among them
        that fails (the ticks from its own on stay unwritten), else None."""
        while self._unwritten and self._unwritten[0][0] < before_ns:
            try:
                self._finish_steps_of(self._unwritten[0][1])
            except ComponentFault as fault:
                return fault
            self._write_finished_ticks(before_ns)
        return None

    def _drain(self) -> None:
        """Finish every deferred step and write every tick (the end of a run)."""
        fault = self._settle()
        self.completed_ns = self._written_until
        if fault is not None:
            self._unwritten.clear()
            raise fault

    def _recorded_until(self, t_ns: int) -> int:
        return self._written_until if self.pipeline else t_ns

    def ticking(self, stop_check):
        if not self.pipeline:
            return (yield from super().ticking(stop_check))
        try:
            verdict = yield from super().ticking(stop_check)
        except KeyboardInterrupt:
            if stop_requested():  # stopped at a tick boundary: the ticks stepped count
                self._drain()
            raise
        self._drain()
        return verdict

    def _pause_point(self, name: str, t_ns: int) -> tuple[int, dict] | None:
        """Whether stepping ``name`` at ``t_ns`` finishes :attr:`pause_for`'s deferred step
        (``name`` takes its output, or is that component's next step): then that step's
        inputs, its producers' unfinished steps finished first, as (its time [ns], its
        inputs by name); the pause is taken once per step. Else None."""
        job = self._jobs.get(self.pause_for)
        if job is None or job.samples is not None or job is self._paused_job:
            return None
        if name != self.pause_for and not any(
            connection is not None
            and connection.source.component == self.pause_for
            and job.stamp <= t_ns - connection.delay_ns
            for _, _, connection in self._input_plan[name]
        ):
            return None
        for input_name, value in job.inputs.items():
            if isinstance(value, _Pending):
                self._finish(value.job)
                job.inputs[input_name] = value.job.samples[value.variable].array()
        self._paused_job = job
        return job.t_ns, dict(job.inputs)

    def _timed(self, name: str, function, arguments) -> tuple[object, BaseException | None]:
        """(result, None) or (None, the exception) of one call; its wall time is counted."""
        started = time.perf_counter()
        try:
            return function(*arguments), None
        except Exception as error:
            return None, error
        finally:
            self.call_seconds[name] += time.perf_counter() - started

    def shutdown(self) -> None:
        """Terminate every component that was set up (each once, on its own thread), then
        finish the file."""
        try:
            for name, host in self.hosts.items():
                thread = self._threads.get(name)
                try:
                    if thread is not None:
                        thread.submit(host.terminate).result()
                    else:
                        host.terminate()
                except Exception as error:  # one failing terminate must not leak the others
                    print(f"warning: {name}.terminate failed: {error_line(error)}")
        finally:
            self.model_seconds = {name: host.model_seconds for name, host in self.hosts.items()}
            for thread in self._threads.values():
                thread.shutdown(wait=True)
            self._threads.clear()
            self.hosts.clear()
            if self.recorder is not None:
                self.recorder.close()


class _Job:
    """A deferred step of the pipeline: component ``name`` stepped from ``t_ns`` by ``dt_ns``
    on ``inputs`` (arrays, or :class:`_Pending` references); ``finish`` once started,
    ``samples`` (by output name) once finished; ``records``: its samples to record, in its
    tick's place."""

    __slots__ = ("name", "t_ns", "dt_ns", "stamp", "inputs", "finish", "samples", "records")

    def __init__(self, name: str, t_ns: int, dt_ns: int, stamp: int, inputs: dict):
        self.name, self.t_ns, self.dt_ns, self.inputs = name, t_ns, dt_ns, inputs
        self.stamp = stamp  # of its outputs: t_ns (feedthrough) or t_ns + dt_ns
        self.finish = None
        self.samples: dict[str, Sample] | None = None
        self.records: list = []


class _Pending:
    """An input of a deferred step: output ``variable`` of the unfinished step ``job``."""

    __slots__ = ("job", "variable")

    def __init__(self, job: _Job, variable: str):
        self.job, self.variable = job, variable
