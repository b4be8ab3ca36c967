"""The bus execution of the lockstep loop: every component its own OS process, stepped over
Zenoh, tick by tick or in batches of ticks (``batch_ticks``; ``hector run``'s default:
:func:`default_batch_ticks`), the same steps and recording either way.

The roles, each in a module of its own:

* the clock, the schedule and where every sample goes (:mod:`orchestrator.engine.lockstep`, shared
  with the in-process execution), and the samples each consumer is given
  (:mod:`orchestrator.engine.history`);
* the control plane, signed life-cycle queries and verified replies (:mod:`orchestrator.engine.control`);
* the process supervisor and its watchdog (:mod:`orchestrator.engine.supervisor`);
* the recorder (:mod:`orchestrator.recording.mcap_file`).

This module adds what only the bus has: the session, the component processes' command lines,
the data plane (large samples go producer -> consumer on their output keys, the recorder
subscribes to those it records: ``docs/protocol.md``), batches of ticks (``batch_ticks``: one
query per component for several ticks, the components taking each other's outputs from the
bus), the external (free-running) blocks, and the shutdown that always reaps every child and
finishes the recording.

Faults: a component process that exits is detected at once; one that is stopped while a query
to it is outstanding within ``STOPPED_GRACE_S`` + one watchdog period; any other hang at its
per-step deadline (``step_timeout``: zenoh's query timeout, or with batches of ticks the
watchdog's, which kills the process) or when its zenoh lease expires. Each raises
:class:`ComponentFault` naming the component and what happened; the run ends non-zero, every
child is reaped, and the recording written so far is finished and readable.
"""

from __future__ import annotations

import os
import queue
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import zenoh

from components.sdk import auth, bus, wire
from components.sdk.runner import CACHE_SAMPLES, PARENT_PID_ENV
from components.sdk.samples import Sample, SampleStore
from orchestrator.engine.control import ControlPlane
from orchestrator.engine.faults import ComponentFault, _Unanswered  # noqa: F401 - re-exported
from orchestrator.engine.history import (  # noqa: F401 - re-exported
    LARGE_BYTES,
    RECORD_WAIT_S,
    History,
    Published,
    is_large,
    setup_request,
    start_payloads,
    start_samples,
    world_to_json,
)
from orchestrator.engine.lockstep import LockstepEngine, RunResult, request_stop  # noqa: F401
from orchestrator.engine.supervisor import (  # noqa: F401 - re-exported
    POLL_S,
    STOPPED_GRACE_S,
    WATCHDOG_PERIOD_S,
    Supervisor,
    process_state,
)
from orchestrator.scenario.graph import Plan

#: the most ticks per batch: a producer runs at most two batches ahead of a consumer, and
#: keeps :data:`components.sdk.runner.CACHE_SAMPLES` samples for one that missed a publication
MAX_BATCH_TICKS = CACHE_SAMPLES // 2
#: zenoh's own timeout of a batch query [s] (the steps' deadlines are the watchdog's)
BATCH_QUERY_TIMEOUT_S = 3600.0
#: ticks per query of ``hector run`` on the bus where nothing rules batches out
#: (:func:`default_batch_ticks`): 1.3-1.4 x the tick-by-tick speed of the single-cylinder loop
#: on 2 cores (``benchmarks/closed_loop.py``), the same recording
DEFAULT_BATCH_TICKS = 8


def batches_refused(
    realtime_speed: float | None, external: list[str] | None, remote: list[str] | None
) -> tuple[str, str] | None:
    """Why a run on the bus cannot step in batches of more than one tick, and what to leave
    out; None when it can. The one place of the rule: :func:`default_batch_ticks`, the
    :class:`Orchestrator` and ``hector run``'s checks all ask here."""
    if realtime_speed is not None or external:
        return (
            "batches run ahead of the wall clock and of outside blocks: not with realtime "
            "pacing or external components",
            "leave out --realtime and --external, or --batch-ticks",
        )
    if remote:
        return (
            "a step's deadline in a batch is kept by ending the hung process, which a remote "
            "component is not: not with remote components",
            "leave out --remote or --batch-ticks",
        )
    return None


def default_batch_ticks(
    realtime_speed: float | None, external: list[str] | None, remote: list[str] | None
) -> int:
    """``hector run``'s ticks per query on the bus when none are given: 1 (tick by tick) where
    batches cannot be kept (:func:`batches_refused`), else :data:`DEFAULT_BATCH_TICKS`."""
    if batches_refused(realtime_speed, external, remote):
        return 1
    return DEFAULT_BATCH_TICKS


class Orchestrator(LockstepEngine):
    """Runs one checked :class:`Plan` with every component its own process on the bus."""

    execution = "bus"
    #: the bus path moves large samples producer -> consumer on the output keys
    data_plane = True

    def __init__(
        self,
        plan: Plan,
        out_dir: str | Path,
        run_id: str | None = None,
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        progress: Callable[[int, int], None] | None = None,
        observers: list[Callable[[str, str, int, np.ndarray], None]] | None = None,
        record: bool = True,
        on_fault: Callable[[ComponentFault], None] | None = None,
        realtime_speed: float | None = None,
        external: list[str] | None = None,
        live=None,
        zenoh_config: str | None = None,
        remote: list[str] | None = None,
        batch_ticks: int = 1,
    ):
        super().__init__(
            plan, out_dir, run_id, progress, observers, record, on_fault, realtime_speed, live
        )
        port = bus.free_loopback_port()
        self.listen = listen or [f"tcp/127.0.0.1:{port}"]
        self.connect = list(connect or [])
        #: a Zenoh config file (TLS, user/password auth) used by this process and every child
        self.zenoh_config = str(Path(zenoh_config).resolve()) if zenoh_config else None
        #: the run's key: signs every life-cycle query, verifies every reply (components.sdk.auth);
        #: HECTOR_RUN_KEY in our environment gives it (components started by hand elsewhere)
        self.run_key = (
            auth.RunKey.from_environment() if os.environ.get(auth.ENV_VAR) else auth.RunKey.new()
        )
        #: components not started here: a free-running process (robot I/O) subscribes to its
        #: producers' output keys and publishes its outputs on its own output keys
        self.external = list(external or [])
        unknown = sorted(set(self.external) - set(plan.descriptions))
        if unknown:
            raise ValueError(f"external components {unknown} are not in the scenario")
        #: components served by hand elsewhere (``hector component NAME --run-id R``, e.g. on
        #: another host, with the run's HECTOR_RUN_KEY): not started here, set up and stepped
        #: in lockstep like the others once their liveliness token is seen
        self.remote = list(remote or [])
        #: ticks sent to the components in one query each (:meth:`_step_waves`); 1: tick by tick
        self.batch_ticks = int(batch_ticks)
        if self.batch_ticks < 1:
            raise ValueError(f"batch_ticks must be at least 1, got {batch_ticks}")
        if self.batch_ticks > MAX_BATCH_TICKS:
            raise ValueError(
                f"batch_ticks must be at most {MAX_BATCH_TICKS} (a producer keeps the last "
                f"{CACHE_SAMPLES} samples of each output for a consumer that missed one)"
            )
        refused = batches_refused(realtime_speed, self.external, self.remote)
        if self.batch_ticks > 1 and refused:
            raise ValueError(f"batch_ticks {self.batch_ticks}: {refused[0]}")
        #: the ticks sent and not taken yet -> (their waves, each component's reply stream)
        self._planned: dict[int, tuple[list[list[str]], dict[str, tuple]]] = {}
        unknown = sorted(set(self.remote) - set(plan.descriptions))
        if unknown:
            raise ValueError(f"remote components {unknown} are not in the scenario")
        both = sorted(set(self.remote) & set(self.external))
        if both:
            raise ValueError(f"components {both} cannot be both remote and external")
        self._arrivals: queue.Queue = queue.Queue()
        self._external_subscribers: list = []
        self.session: zenoh.Session | None = None
        self.control: ControlPlane | None = None
        self.supervisor = Supervisor(
            self.run_id, lambda: self.control.outstanding if self.control else None
        )
        #: data plane: outputs whose bytes the replies carry; the published samples the
        #: recorder takes (fed by its subscriptions to the other recorded outputs)
        self._replied: set[tuple[str, str]] = set()
        self.published = SampleStore()
        self._record_subscribers: list = []

    @property
    def processes(self):
        """Component name -> its process (``subprocess.Popen``)."""
        return self.supervisor.processes

    @property
    def logs(self) -> dict[str, Path]:
        return self.supervisor.logs

    @property
    def foreign_replies(self) -> int:
        """Replies on the components' control keys that did not verify (dropped)."""
        return self.control.foreign_replies if self.control else 0

    @property
    def start_up_retries(self) -> int:
        """Set-up queries sent again because nothing answered the first."""
        return self.control.start_up_retries if self.control else 0

    # ------------------------------------------------------------------ start-up
    def _component_listen(self) -> str:
        """Where a component started here listens: on loopback, unless components run on
        other hosts (``remote``): then on the address (and protocol) of our first listen
        endpoint, so that they can reach it directly for the data plane."""
        if not self.remote:
            return "tcp/127.0.0.1:0"
        protocol, _, address = self.listen[0].partition("/")
        host = address.rsplit(":", 1)[0]
        return f"{protocol}/{host}:0"

    def _component_endpoints(self) -> list[str]:
        """Where components connect: our own listen endpoints, wildcard hosts made loopback."""
        endpoints = []
        for endpoint in self.listen:
            endpoints.append(endpoint.replace("0.0.0.0", "127.0.0.1").replace("[::]", "127.0.0.1"))
        return endpoints + self.connect

    def start(self) -> None:
        self._open_outputs()
        self.session = bus.open_session(
            listen=self.listen, connect=self.connect, config_file=self.zenoh_config
        )
        self._token = self.session.liveliness().declare_token(bus.orchestrator_key(self.run_id))
        self.supervisor.attach(self.session)
        self.control = ControlPlane(
            self.session, self.run_id, self.run_key, self.supervisor.logs, self.supervisor.check
        )
        env = dict(os.environ) | self.run_key.environment()
        env[PARENT_PID_ENV] = str(os.getpid())  # a component that finds us gone ends at once
        root = str(Path(__file__).resolve().parents[2])  # the checkout
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        for name in self.external:
            for output in self.plan.descriptions[name].outputs:
                self._external_subscribers.append(
                    self.session.declare_subscriber(
                        bus.output_key(self.run_id, name, output),
                        lambda sample, n=name, o=output: self._arrivals.put(
                            (n, o, sample.payload.to_bytes())
                        ),
                    )
                )
        for name in self.remote:
            self.supervisor.expect_remote(name)
        for name, spec in self.scenario.components.items():
            if name in self.external or name in self.remote:
                continue
            command = spec.command(sys.executable) + [
                "--run-id",
                self.run_id,
                "--name",
                name,
                "--listen",
                self._component_listen(),
            ]
            for endpoint in self._component_endpoints():
                command += ["--connect", endpoint]
            if self.zenoh_config:
                command += ["--zenoh-config", self.zenoh_config]
            self.supervisor.spawn(name, command, env, self.out_dir / "logs" / f"{name}.log")
        deadline = self.supervisor.wait_until_up(self.scenario.startup_timeout_s)
        self._setup_all(deadline)

    def _add_data_plane(self, requests: dict[str, wire.SetupRequest]) -> None:
        """Tell every component where its inputs are published and which outputs' bytes its
        replies carry: every small output (a message of its own per sample would cost more
        than its bytes in the reply), the watched signals (stop conditions, the robot's poses
        and contact), and every output while the live view shows them. The large ones
        (images, arrays over :data:`LARGE_BYTES`) go from producer to consumer on their keys
        only; the recorder subscribes to those it records. A consumer subscribes to the inputs
        it may be asked to take from the bus: the large ones, and with batches of ticks every
        connected input (a small one comes in the step query otherwise)."""
        if not self.data_plane:
            return
        wanted = set(self._watched)
        for name, description in self.plan.descriptions.items():
            for output, variable in description.outputs.items():
                if self.live is not None or not is_large(variable):
                    wanted.add((name, output))
        self._replied = wanted
        for name, request in requests.items():
            request.data_plane = True
            request.reply_outputs.extend(sorted(o for n, o in wanted if n == name))
            for connection in self.plan.inputs_by_consumer[name]:
                source = connection.source
                if source.component in self.external:
                    continue  # the orchestrator hands those on (their stamps are their own)
                if (source.component, source.variable) in wanted and self.batch_ticks == 1:
                    continue  # its bytes come in the step query: no subscription to keep
                request.input_sources.add(
                    input=connection.target.variable,
                    key=bus.output_key(self.run_id, source.component, source.variable),
                )
        subscribed = (
            sorted(
                key for key in self._recorded if key not in wanted and key[0] not in self.external
            )
            if self.recorder is not None
            else []
        )
        for component, output in subscribed:
            key = bus.output_key(self.run_id, component, output)
            self._record_subscribers.append(
                self.session.declare_subscriber(
                    key, lambda sample, k=key: bus.keep_published(self.published, k, sample)
                )
            )

    def _setup_components(
        self, requests: dict[str, wire.SetupRequest], deadline: float
    ) -> dict[str, list[Sample]]:
        """Set every component up (one signed query each, retried until ``deadline`` while
        nothing answers); their initial outputs."""
        replies = self.control.call(
            "setup", requests, max(1.0, deadline - time.monotonic()), t_ns=0, retry_until=deadline
        )
        return {name: self._samples_of(name, ports, 0) for name, ports in replies.items()}

    def _samples_of(self, name: str, ports: list[wire.Port], stamp: int) -> list:
        """A reply's output ports as samples stamped ``stamp``: their bytes (not decoded), or,
        for a port without bytes, where the component published them (:class:`Published`)."""
        outputs = self.plan.descriptions[name].outputs
        samples = []
        for port in ports:
            variable = outputs[port.name]
            if port.payload or (name, port.name) in self._replied:
                samples.append(Sample(variable, stamp, payload=port.payload))
            else:
                key = bus.output_key(self.run_id, name, port.name)
                samples.append(Published(variable, stamp, key, self.published))
        return samples

    def _check_processes(self, suspect: str | None = None, grace_s: float = 0.0) -> None:
        """:meth:`Supervisor.check`: raise the fault of a component that died or hung."""
        self.supervisor.check(suspect, grace_s)

    # ------------------------------------------------------------------ stepping
    def _take_external_arrivals(self, t_ns: int) -> None:
        """Store what the external components published since the last tick (their own stamps;
        a sample that is not a valid message of its output is dropped)."""
        while True:
            try:
                name, output, payload = self._arrivals.get_nowait()
            except queue.Empty:
                return
            variable = self.plan.descriptions[name].outputs[output]
            try:
                _, stamp = wire.decode_checked(variable, payload)
            except Exception:
                continue
            self._store(name, [Sample(variable, stamp, payload=payload)], t_ns)

    def _due(self, t_ns: int) -> tuple[str, ...]:
        """The components stepped at ``t_ns``: the due ones less the external blocks, whose
        samples since the last tick are stored first."""
        due = tuple(self.plan.due(t_ns))
        if self.external:
            self._take_external_arrivals(t_ns)
            due = tuple(n for n in due if n not in self.external)
        return due

    def _step_request(self, name: str, t_ns: int) -> wire.StepRequest:
        """The step query of ``name`` at ``t_ns``: each input's bytes, or, for a sample that
        goes producer -> consumer on the bus, its key and stamp (the consumer takes it)."""
        request = wire.StepRequest(t_ns=t_ns, dt_ns=self.plan.periods_ns[name])
        for input_name, schema, sample in self._inputs_for(name, t_ns):
            if isinstance(sample, Published):  # the consumer takes it from the bus
                port = wire.Port(
                    name=input_name, schema=schema, source=sample.key, stamp_ns=sample.stamp
                )
            else:  # carried, stamped (the consumer then forgets its subscription's older ones)
                port = wire.Port(
                    name=input_name, schema=schema, payload=sample.payload(), stamp_ns=sample.stamp
                )
            request.inputs.append(port)
        return request

    def _output_stamp(self, name: str, t_ns: int) -> int:
        """The stamp of the outputs of ``name``'s step at ``t_ns`` (the protocol's rule)."""
        feedthrough = self.plan.descriptions[name].feedthrough
        return t_ns if feedthrough else t_ns + self.plan.periods_ns[name]

    def _step_wave(self, wave: list[str], t_ns: int) -> dict[str, list[Sample]]:
        """Step the components of one wave (independent of each other) at ``t_ns``: one signed
        query each, sent at once, then every reply; their output samples."""
        requests = {name: self._step_request(name, t_ns) for name in wave}
        replies = self.control.call("step", requests, self.scenario.step_timeout_s, t_ns)
        return {
            name: self._samples_of(name, replies[name], self._output_stamp(name, t_ns))
            for name in wave
        }

    def _step_waves(self, t_ns: int) -> None:
        """With ``batch_ticks`` > 1, the steps of ``batch_ticks`` ticks leave in one query per
        component (:meth:`_send_batch`), and the next batch leaves as soon as a tick of this
        one is taken, so the components step on without waiting for the orchestrator. Each
        tick takes its replies wave by wave, in the serial order: the same inputs, the same
        recording, the same first fault."""
        if self.batch_ticks == 1:
            return super()._step_waves(t_ns)
        if t_ns not in self._planned:
            self._send_batch(t_ns)
        waves, streams = self._planned.pop(t_ns)
        for wave in waves:
            for name in wave:  # fixed order: deterministic recording
                ports = self.control.batch_reply(
                    name, streams[name], t_ns, self.scenario.step_timeout_s
                )
                samples = self._samples_of(name, ports, self._output_stamp(name, t_ns))
                self._store(name, samples, t_ns)
                self.steps[name] += 1
        if self._planned and len(self._planned) < self.batch_ticks:  # one batch ahead
            self._send_batch(max(self._planned) + self.plan.tick_ns)

    def _send_batch(self, t_ns: int) -> None:
        """Plan the ticks from ``t_ns`` on (at most ``batch_ticks``, not past the stop time)
        and send every component its steps in them. A step's output stamps are known before
        it runs (``t`` or ``t + dt``), so an input that comes from a step not answered yet
        is named by its producer's key and that stamp (a placeholder in the history until
        the reply replaces it) and the consumer takes it from the producer's publication."""
        tick, stop = self.plan.tick_ns, self.scenario.stop_time_ns
        batches: dict[str, wire.StepBatch] = {}
        ticks: dict[int, list[list[str]]] = {}
        t = t_ns
        while t < stop and len(ticks) < self.batch_ticks:
            waves = ticks[t] = self._waves_at(t)
            for wave in waves:
                for name in wave:
                    batches.setdefault(name, wire.StepBatch()).steps.append(
                        self._step_request(name, t)
                    )
                for name in wave:  # what the later waves and ticks are given: where it will be
                    stamp = self._output_stamp(name, t)
                    for output, variable in self.plan.descriptions[name].outputs.items():
                        key = bus.output_key(self.run_id, name, output)
                        self.history[(name, output)].add(
                            stamp, Published(variable, stamp, key, self.published)
                        )
            t += tick
        if not ticks:
            return
        # a step's deadline is kept by the watchdog (:meth:`ControlPlane.batch_reply`), from
        # when the orchestrator waits for it; zenoh's own limit on the open query is only a
        # last resort (the query stays open while the batch before it is worked through, and
        # while the orchestrator is paused, e.g. in a debugger)
        timeout = max(BATCH_QUERY_TIMEOUT_S, 2 * self.scenario.step_timeout_s * self.batch_ticks)
        streams = self.control.send_batches(batches, timeout)
        for tick_ns, waves in ticks.items():
            self._planned[tick_ns] = (waves, streams)

    # ------------------------------------------------------------------ shutdown
    def shutdown(self) -> None:
        """Terminate components politely, then by signal; reap every child; finish the file."""
        self.supervisor.stop_watching()
        try:
            if self.session is not None and self.control is not None:
                running = {name: None for name in self.supervisor.running()}
                if running:
                    try:
                        self.control.call("terminate", running, 2.0, -1)
                    except ComponentFault:
                        pass
        finally:
            self.supervisor.reap()
            try:
                if self.recorder is not None:
                    self.recorder.close()  # takes the last published samples: session still open
            finally:
                self._close_session()

    def _close_session(self) -> None:
        if self.session is None:
            return
        try:
            for subscriber in self._external_subscribers + self._record_subscribers:
                subscriber.undeclare()
            self._external_subscribers.clear()
            self._record_subscribers.clear()
            if self.control is not None:
                self.control.close()
            self.supervisor.detach()
            self._token.undeclare()
        finally:
            self.session.close()
            self.session = None
