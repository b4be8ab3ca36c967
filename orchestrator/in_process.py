"""In-process execution: the same component classes and the same schedule, with direct calls.

:class:`InProcessOrchestrator` is the lockstep engine of :mod:`orchestrator.engine` with the bus
taken out: every component is a :class:`components.runner.ComponentHost` in this process (the
very adapter that serves it on the bus), and a life-cycle call is a method call instead of a
Zenoh query. Requests, replies and output payloads are the same protobuf messages and bytes, the
schedule is the same :class:`orchestrator.graph.Plan`, and a wave's components are stepped in the
wave's fixed order on the values of t, so the recording is byte-identical to the bus run of the
same scenario and seed (only the ``run`` metadata's ``run_id`` and ``execution`` differ).

What the bus adds and this mode does not have: process isolation (a component that crashes the
interpreter ends the run), deadline supervision (``step_timeout`` is not enforced: a model that
hangs hangs the run) and the live ``hector/<run_id>/...`` output topics. It is the fast path for
sweeps and the one to use in a debugger (every component's code runs on this thread).
"""

from __future__ import annotations

import time

from components import wire
from components.runner import ComponentHost, _one_line, load_class
from orchestrator.engine import ComponentFault, Orchestrator


class InProcessOrchestrator(Orchestrator):
    """Runs a :class:`~orchestrator.graph.Plan` with every component in this process."""

    execution = "in_process"

    #: engine options that only mean something on the bus
    BUS_ONLY = ("listen", "connect", "external", "zenoh_config")

    def __init__(self, plan, out_dir, **options):
        """``options`` as for :class:`Orchestrator`, less the bus-only ones (:data:`BUS_ONLY`)."""
        given = sorted(k for k in self.BUS_ONLY if options.get(k))
        if given:
            raise ValueError(f"an in-process run has no bus: {', '.join(given)} need the bus")
        super().__init__(plan, out_dir, **options)
        self.hosts: dict[str, ComponentHost] = {}
        #: wall seconds spent in each component's life-cycle calls (model + its encode/decode)
        self.call_seconds: dict[str, float] = dict.fromkeys(plan.descriptions, 0.0)

    def start(self) -> None:
        self._open_outputs()
        for name, spec in self.scenario.components.items():
            try:
                component_class = load_class(spec.class_spec)
            except Exception as error:
                raise ComponentFault(name, f"component {name!r}: {_one_line(error)}") from error
            self.hosts[name] = ComponentHost(component_class, name)
        self._setup_all(deadline=float("inf"))

    def _call(
        self,
        op: str,
        requests: dict[str, object],
        timeout_s: float,
        t_ns: int,
        retry_until: float | None = None,
    ) -> dict[str, list[wire.Port]]:
        """One life-cycle call per named component, in the given order (the wave's).
        ``retry_until`` has no use here: a hosted component always answers."""
        results: dict[str, list[wire.Port]] = {}
        clock = time.perf_counter
        for name, request in requests.items():
            host = self.hosts[name]
            started = clock()
            try:
                if op == "step":
                    results[name] = host.step(request)
                elif op == "setup":
                    results[name] = host.setup(request)
                elif op == "terminate":
                    host.terminate()
                    results[name] = []
                else:
                    raise ValueError(f"unknown control operation {op!r}")
            except Exception as error:  # the bus path's message, word for word
                raise ComponentFault(
                    name,
                    f"component {name!r} failed in {op} at t = {t_ns / 1e9:.3f} s: "
                    f"{_one_line(error)}",
                ) from error
            self.call_seconds[name] += clock() - started
        return results

    def _check_processes(self, suspect: str | None = None, grace_s: float = 0.0) -> None:
        """Nothing to check: there are no component processes."""

    def shutdown(self) -> None:
        """Terminate every component that was set up (each once), then finish the file."""
        try:
            for name, host in self.hosts.items():
                try:
                    host.terminate()
                except Exception as error:  # one failing terminate must not leak the others
                    print(f"warning: {name}.terminate failed: {_one_line(error)}")
        finally:
            self.hosts.clear()
            if self.recorder is not None:
                self.recorder.close()
