"""In-process execution: the same component classes and the same schedule, with direct calls.

:class:`InProcessOrchestrator` is the lockstep loop of :mod:`orchestrator.lockstep` (the one
the bus execution, :mod:`orchestrator.engine`, runs too) with direct calls: every component is a :class:`components.runner.ComponentHost` in this process (the
very adapter that serves it on the bus), and a life-cycle call is a method call instead of a
Zenoh query. A port's value goes from producer to consumer as the array it is (a read-only
:class:`components.samples.Sample`) and is encoded only where it is recorded or published, in
the same bytes as on the bus; the schedule is the same :class:`orchestrator.graph.Plan`, and a
wave's outputs are stored in the wave's fixed order, so the recording is byte-identical to the
bus run of the same scenario and seed (only the ``run`` metadata's ``run_id`` and
``execution`` differ).

What the bus adds and this mode does not have: process isolation (a component that crashes the
interpreter ends the run), deadline supervision (``step_timeout`` is not enforced: a model that
hangs hangs the run) and the live ``hector/<run_id>/...`` output topics. It is the fast path for
sweeps and the one to use in a debugger (every component's code runs on this thread).
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

from components.runner import ComponentHost, _one_line, load_class
from components.samples import Sample
from orchestrator.faults import ComponentFault
from orchestrator.lockstep import LockstepEngine


class InProcessOrchestrator(LockstepEngine):
    """Runs a :class:`~orchestrator.graph.Plan` with every component in this process.

    By default every call is made on the calling thread, one after the other (the one to use
    in a debugger). ``parallel=True``: the components of one wave are stepped at the same
    time, each on a thread of its own that makes every call of that component (an OpenGL
    context stays on the thread that made it); the wave's outputs are stored in the wave's
    fixed order once all have returned, so the recording is the serial run's, byte for byte.
    Threads gain only where the models release the GIL for long stretches; on the 2-core VM
    without a GPU they lose (README, "Where the closed loop's time goes": a wave's steps are
    short Python calls that convoy on the GIL), hence serial by default."""

    execution = "in_process"

    #: engine options that only mean something on the bus
    BUS_ONLY = ("listen", "connect", "external", "zenoh_config")

    def __init__(self, plan, out_dir, parallel: bool = False, **options):
        """``options`` as for :class:`Orchestrator`, less the bus-only ones (:data:`BUS_ONLY`)."""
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

    def start(self) -> None:
        self._open_outputs()
        for name, spec in self.scenario.components.items():
            try:
                component_class = load_class(spec.class_spec)
            except Exception as error:
                raise ComponentFault(name, f"component {name!r}: {_one_line(error)}") from error
            self.hosts[name] = ComponentHost(component_class, name)
            if self.parallel:
                self._threads[name] = ThreadPoolExecutor(1, thread_name_prefix=f"hector-{name}")
        self._setup_all(deadline=float("inf"))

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
            if error is not None:  # the bus path's message, word for word
                raise ComponentFault(
                    name,
                    f"component {name!r} failed in {op} at t = {t_ns / 1e9:.3f} s: "
                    f"{_one_line(error)}",
                ) from error
            results[name] = result
        return results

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
                    print(f"warning: {name}.terminate failed: {_one_line(error)}")
        finally:
            self.model_seconds = {name: host.model_seconds for name, host in self.hosts.items()}
            for thread in self._threads.values():
                thread.shutdown(wait=True)
            self._threads.clear()
            self.hosts.clear()
            if self.recorder is not None:
                self.recorder.close()
