"""The lockstep orchestrator: starts every component as its own process, steps them over Zenoh,
routes outputs to inputs, records everything, decides when the run ends, and cleans up.

Faults: a component process that exits is detected at once (zenoh closes the pending query
when its session goes; the liveliness token goes with it); one whose process is stopped (state
``T``: SIGSTOP, a job-control stop) while a query to it is outstanding is detected by the
process watchdog within ``STOPPED_GRACE_S`` + one watchdog period and is then killed so that the
pending query returns; any other hang (a busy loop, a deadlock, a stopped process on another
machine) is caught at its per-step deadline (``step_timeout``) or when its zenoh lease expires,
whichever comes first. Each raises :class:`ComponentFault` naming the component and what
happened; the run ends non-zero, every child is reaped, and the recording written so far is
finished and readable. A process stopped by a debugger (state ``t``) is left alone: only the
step deadline applies to it.
"""

from __future__ import annotations

import bisect
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from components import auth, bus, wire
from components.runner import PARENT_PID_ENV
from components.samples import Sample, SampleStore, attachment_stamp
from orchestrator.environment import software_environment
from orchestrator.graph import Plan
from orchestrator.recording import Recorder

POLL_S = 0.05
#: a component process stopped (state T) this long while a query to it is outstanding is hung
STOPPED_GRACE_S = 1.0
#: how often the watchdog looks at the component processes' states
WATCHDOG_PERIOD_S = 0.2

#: set by :func:`request_stop` (the CLI's Ctrl-C / SIGTERM handler); the lockstep loop checks
#: it between ticks, so an interrupted run ends at a tick boundary, never inside a call
_STOP_REQUESTED = threading.Event()


def request_stop() -> bool:
    """Ask the running lockstep loop to stop at the next tick boundary (outcome
    ``interrupted``); returns True if a stop had already been requested."""
    already = _STOP_REQUESTED.is_set()
    _STOP_REQUESTED.set()
    return already


class ComponentFault(RuntimeError):
    """A component died, hung, or reported an error; ``component`` names it."""

    def __init__(self, component: str, message: str):
        self.component = component
        super().__init__(message)


class _Unanswered(ComponentFault):
    """A control query closed without any verified answer before its deadline: nothing of the
    component's took it (it went away, or is not on the bus yet)."""


@dataclass
class RunResult:
    run_id: str
    outcome: (
        str  # "time_limit", "goal_reached", "collision", "stop_condition", "fault", "interrupted"
    )
    reason: str
    end_time_ns: int
    steps: dict[str, int]
    wall_time_s: float
    recording: Path | None
    latest: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    component: str | None = None  # the faulty component (outcome "fault")
    worst_lag_s: float | None = None  # realtime runs: the largest lag behind the wall clock


class History:
    """Samples of one output: sorted stamps and payloads, with zero-order-hold lookup."""

    __slots__ = ("stamps", "payloads", "keep_ns")

    def __init__(self, keep_ns: int):
        self.stamps: list[int] = []
        self.payloads: list[bytes] = []
        self.keep_ns = keep_ns

    def add(self, stamp: int, payload: bytes) -> None:
        if self.stamps and stamp <= self.stamps[-1]:
            # the same stamp again (e.g. setup value then a feedthrough step at t0): replace
            index = bisect.bisect_left(self.stamps, stamp)
            if index < len(self.stamps) and self.stamps[index] == stamp:
                self.payloads[index] = payload
                return
            self.stamps.insert(index, stamp)
            self.payloads.insert(index, payload)
            return
        self.stamps.append(stamp)
        self.payloads.append(payload)

    def at(self, t_ns: int) -> bytes | None:
        index = bisect.bisect_right(self.stamps, t_ns) - 1
        return self.payloads[index] if index >= 0 else None

    def prune(self, now_ns: int) -> None:
        """Forget samples no consumer can still ask for (keeps the last one before the horizon)."""
        horizon = now_ns - self.keep_ns
        index = bisect.bisect_right(self.stamps, horizon) - 1
        if index > 0:
            del self.stamps[:index]
            del self.payloads[:index]


#: an output at least this big [bytes] (and every image) goes from producer to consumer on
#: its key only (the data plane); smaller ones travel in the replies and step queries
LARGE_BYTES = 16384


def is_large(variable) -> bool:
    """Whether samples of ``variable`` take the data plane (see :data:`LARGE_BYTES`)."""
    size = int(np.prod(variable.shape, dtype=np.int64)) * np.dtype(variable.dtype).itemsize
    return variable.kind == "image" or size >= LARGE_BYTES


#: how long the recorder waits for a published sample of a completed tick to arrive
RECORD_WAIT_S = 10.0


class Published:
    """An output sample that went from its producer onto the bus, not through the
    orchestrator (the data plane): its variable, stamp and key. Its bytes, where the
    orchestrator needs them (the recorder), come from its own subscription to the key."""

    __slots__ = ("variable", "stamp", "key", "store")

    def __init__(self, variable, stamp: int, key: str, store: SampleStore):
        self.variable, self.stamp, self.key, self.store = variable, int(stamp), key, store

    @property
    def name(self) -> str:
        return self.variable.name

    def payload(self) -> bytes:
        """The sample's bytes, as published (waits up to :data:`RECORD_WAIT_S` for them)."""
        return self.store.take(self.key, self.stamp, RECORD_WAIT_S)


def world_to_json(scenario) -> str:
    """The scenario's world as the JSON a setup request carries ("" without a world)."""
    return json.dumps(scenario.world.to_dict()) if scenario.world else ""


def setup_request(plan: Plan, name: str, run_id: str, world_json: str) -> wire.SetupRequest:
    """The setup request of component ``name`` of ``plan`` (parameters, seed, world, period)."""
    return wire.SetupRequest(
        run_id=run_id,
        seed=plan.scenario.seed,
        start_ns=0,
        parameters_json=json.dumps(plan.scenario.components[name].effective_parameters()),
        world_json=world_json,
        period_ns=plan.periods_ns[name],
    )


def start_samples(plan: Plan, consumer: str) -> dict[str, Sample]:
    """Start values of ``consumer``'s inputs (stamp 0), used until their producer's first
    sample: the input's own start value, else its producer's output start value."""
    connected = {c.target.variable: c for c in plan.inputs_by_consumer[consumer]}
    samples = {}
    for name, variable in plan.descriptions[consumer].inputs.items():
        start = variable.start_array()
        connection = connected.get(name)
        if start is None and connection is not None:
            source = connection.source
            start = plan.variable(source.component, source.variable).start_array()
        if start is not None:
            samples[name] = Sample(variable, 0, array=start)
    return samples


def start_payloads(plan: Plan, consumer: str) -> dict[str, bytes]:
    """:func:`start_samples` encoded."""
    return {name: sample.payload() for name, sample in start_samples(plan, consumer).items()}


class Orchestrator:
    """Runs one checked :class:`Plan`: :meth:`run` (start, lockstep loop, shutdown), or
    :meth:`start`, :meth:`step_tick` / :meth:`run_loop` and :meth:`shutdown` separately."""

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
    ):
        self.plan = plan
        self.scenario = plan.scenario
        self.out_dir = Path(out_dir)
        self.run_id = run_id or uuid.uuid4().hex[:12]
        port = bus.free_loopback_port()
        self.listen = listen or [f"tcp/127.0.0.1:{port}"]
        self.connect = list(connect or [])
        #: a Zenoh config file (TLS, user/password auth) used by this process and every child
        self.zenoh_config = str(Path(zenoh_config).resolve()) if zenoh_config else None
        #: the run's key: signs every life-cycle query, verifies every reply (components.auth);
        #: HECTOR_RUN_KEY in our environment gives it (components started by hand elsewhere)
        self.run_key = (
            auth.RunKey.from_environment() if os.environ.get(auth.ENV_VAR) else auth.RunKey.new()
        )
        self._sequence: dict[str, int] = {}  # component -> number of its last query
        self.foreign_replies = 0  # replies that did not verify (an outside queryable), dropped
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
        #: components not started here: a free-running process (robot I/O) subscribes to its
        #: producers' output keys and publishes its outputs on its own output keys
        self.external = list(external or [])
        unknown = sorted(set(self.external) - set(plan.descriptions))
        if unknown:
            raise ValueError(f"external components {unknown} are not in the scenario")
        self._arrivals: queue.Queue = queue.Queue()
        #: an :class:`orchestrator.live.LiveView` (or None) offered every output sample
        self.live = live
        self._external_subscribers: list = []
        self.processes: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self._events: queue.Queue = queue.Queue()
        self._dead: set[str] = set()
        self.session: zenoh.Session | None = None
        #: start-up queries sent again because nothing answered the first (e.g. a liveliness
        #: token declared by someone else before the component was up)
        self.start_up_retries = 0
        self._queriers: dict[tuple[str, str, float], zenoh.Querier] = {}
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
        #: the query outstanding now, for the watchdog: (operation, t_ns, the components that
        #: have not answered yet, when it was sent [monotonic s])
        self._outstanding: tuple[str, int, frozenset[str], float] | None = None
        #: components the watchdog found stopped and killed -> what it saw
        self._hung: dict[str, str] = {}
        self._watchdog_stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        #: the recording's samples of the tick being stepped (written when it completes)
        self._tick_records: list[tuple] | None = None
        self._waves: dict[tuple[str, ...], list[list[str]]] = {}  # due set -> waves
        self._recorded = self._recorded_signals()
        #: data plane: outputs whose bytes the replies carry; the published samples the
        #: recorder takes (fed by its subscriptions to the other recorded outputs)
        self._replied: set[tuple[str, str]] = set()
        self.published = SampleStore()
        self._record_subscribers: list = []
        self._samples: dict[tuple[str, str], int] = dict.fromkeys(self._recorded, 0)

    # ------------------------------------------------------------------ start-up
    def _component_endpoints(self) -> list[str]:
        """Where components connect: our own listen endpoints, wildcard hosts made loopback."""
        endpoints = []
        for endpoint in self.listen:
            endpoints.append(endpoint.replace("0.0.0.0", "127.0.0.1").replace("[::]", "127.0.0.1"))
        return endpoints + self.connect

    #: how the components are executed, as written into the recording's metadata
    execution = "bus"

    def _open_outputs(self) -> None:
        """The output folder and the recording (with its metadata records)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "logs").mkdir(exist_ok=True)
        if self.record:
            self.recorder = Recorder(
                self.out_dir / "recording.mcap", self.plan.descriptions, set(self._recorded)
            )
            self._record_metadata()

    def start(self) -> None:
        self._open_outputs()
        self.session = bus.open_session(
            listen=self.listen, connect=self.connect, config_file=self.zenoh_config
        )
        self._token = self.session.liveliness().declare_token(bus.orchestrator_key(self.run_id))
        self._alive: set[str] = set()
        self._liveliness = self.session.liveliness().declare_subscriber(
            f"hector/{self.run_id}/*/_alive", self._on_liveliness
        )
        env = dict(os.environ) | self.run_key.environment()
        env[PARENT_PID_ENV] = str(os.getpid())  # a component that finds us gone ends at once
        root = str(Path(__file__).resolve().parent.parent)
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
        for name, spec in self.scenario.components.items():
            if name in self.external:
                continue
            command = spec.command(sys.executable) + [
                "--run-id",
                self.run_id,
                "--name",
                name,
                "--listen",
                "tcp/127.0.0.1:0",
            ]
            for endpoint in self._component_endpoints():
                command += ["--connect", endpoint]
            if self.zenoh_config:
                command += ["--zenoh-config", self.zenoh_config]
            log_path = self.out_dir / "logs" / f"{name}.log"
            self.logs[name] = log_path
            with open(log_path, "wb") as log:
                self.processes[name] = subprocess.Popen(
                    command,
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env,
                    start_new_session=True,  # own process group: we always reap it ourselves
                )
        self._watchdog = threading.Thread(target=self._watch_processes, daemon=True)
        self._watchdog.start()
        deadline = time.monotonic() + self.scenario.startup_timeout_s
        while set(self.processes) - self._alive:
            self._check_processes()
            if time.monotonic() > deadline:
                missing = sorted(set(self.processes) - self._alive)
                raise ComponentFault(
                    missing[0],
                    f"component {missing[0]!r} did not come up within "
                    f"{self.scenario.startup_timeout_s:g} s (log: {self.logs[missing[0]]})",
                )
            try:
                self._events.get(timeout=POLL_S)
            except queue.Empty:
                pass
        self._setup_all(deadline)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).split("/")[-2]
        if sample.kind == zenoh.SampleKind.PUT:
            self._alive.add(name)
        else:
            self._dead.add(name)
        self._events.put(("liveliness", name))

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

    #: the bus path moves samples producer -> consumer on the output keys (False: through the
    #: control messages, as the in-process path's direct calls do with arrays)
    data_plane = True

    def _add_data_plane(self, requests: dict[str, wire.SetupRequest]) -> None:
        """Tell every component where its inputs are published and which outputs' bytes its
        replies carry: every small output (a message of its own per sample would cost more
        than its bytes in the reply), the watched signals (stop conditions, the robot's poses
        and contact), and every output while the live view shows them. The large ones
        (images, arrays over :data:`LARGE_BYTES`) go from producer to consumer on their keys
        only; the recorder subscribes to those it records."""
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
                    key, lambda sample, k=key: self._published_arrived(k, sample)
                )
            )

    def _published_arrived(self, key: str, sample: zenoh.Sample) -> None:
        attachment = sample.attachment
        stamp = attachment_stamp(attachment.to_bytes() if attachment is not None else None)
        if stamp is not None:
            self.published.put(key, stamp, sample.payload.to_bytes())

    def _setup_components(
        self, requests: dict[str, wire.SetupRequest], deadline: float
    ) -> dict[str, list[Sample]]:
        """Set every component up (one signed query each, retried until ``deadline`` while
        nothing answers); their initial outputs."""
        replies = self._call(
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

    # ------------------------------------------------------------------ stepping
    def _watch_processes(self) -> None:
        """Watchdog thread: a component process that stays stopped (state T) for
        ``STOPPED_GRACE_S`` while a query to it is outstanding cannot answer; kill it, so that
        zenoh closes the pending query at once, and remember why for the fault message."""
        stopped_since: dict[str, float] = {}
        while not self._watchdog_stop.wait(WATCHDOG_PERIOD_S):
            now = time.monotonic()
            for name, process in list(self.processes.items()):
                if process_state(process.pid) == "T":
                    stopped_since.setdefault(name, now)
                else:
                    stopped_since.pop(name, None)
            outstanding = self._outstanding
            if outstanding is None:
                continue
            op, t_ns, names, sent = outstanding
            for name in sorted(names & set(stopped_since)):
                stopped_s = now - max(stopped_since[name], sent)
                if stopped_s >= STOPPED_GRACE_S and name not in self._hung:
                    self._hung[name] = (
                        f"component {name!r} did not answer {op} at t = {t_ns / 1e9:.3f} s: its "
                        f"process {self.processes[name].pid} is stopped (state T, e.g. SIGSTOP) "
                        f"for {stopped_s:.1f} s; killed it (log: {self.logs[name]})"
                    )
                    _signal_group(self.processes[name], signal.SIGKILL)

    def _check_processes(self, suspect: str | None = None, grace_s: float = 0.0) -> None:
        """Raise ComponentFault for a component the watchdog found hung, a component process
        that has exited or whose liveliness token is gone; first give ``suspect`` up to
        ``grace_s`` to finish exiting."""
        for name, message in list(self._hung.items()):  # the watchdog may add one meanwhile
            raise ComponentFault(name, message)
        if suspect is not None and grace_s > 0:
            try:
                self.processes[suspect].wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                pass
        for name, message in list(self._hung.items()):  # found while we waited
            raise ComponentFault(name, message)
        for name, process in self.processes.items():
            code = process.poll()
            if code is not None:
                raise ComponentFault(
                    name, f"component {name!r} died (exit code {code}) (log: {self.logs[name]})"
                )
        for name in self.processes:
            if name in self._dead and not self._still_alive(name):
                raise ComponentFault(
                    name, f"component {name!r} lost its bus connection (log: {self.logs[name]})"
                )

    def _still_alive(self, name: str) -> bool:
        """Whether ``name``'s liveliness token still answers (a DELETE can also come from an
        outside session that declared and dropped a token of the same key)."""
        if self.session is None:
            return False
        key = bus.alive_key(self.run_id, name)
        if list(self.session.liveliness().get(key, timeout=0.5)):
            self._dead.discard(name)
            return True
        return False

    def _call(
        self,
        op: str,
        requests: dict[str, object],
        timeout_s: float,
        t_ns: int,
        retry_until: float | None = None,
    ) -> dict[str, list[wire.Port]]:
        """Send one control query to each named component at once, then collect every reply
        (each component's output ports).

        ``requests`` maps a component to its request message (``SetupRequest``,
        ``StepRequest``; ``None`` for ``terminate``), serialised here for the bus.

        Each wait blocks in zenoh's reply channel (no Python thread in between) and is bounded:
        the query times out after ``timeout_s`` (a hung component), and zenoh closes it at once
        when the component's session goes away (a dead process).

        ``retry_until`` (a ``time.monotonic()`` value; start-up only): a query that closes
        without any verified answer while the component's process runs is sent again until
        then. A component's liveliness token is only a hint that it is up (anyone on the bus
        can declare one); its signed answer is the proof.
        """
        assert self.session is not None
        sent = time.monotonic()
        self._outstanding = (op, t_ns, frozenset(requests), sent)
        try:
            pending = {
                name: self._send(name, op, request, timeout_s) for name, request in requests.items()
            }
            results: dict[str, list[wire.Port]] = {}
            for name in pending:
                while name not in results:
                    sequence, replies, sent_at = pending[name]
                    try:
                        results[name] = self._authentic_reply(
                            name, op, sequence, replies, timeout_s, t_ns, sent_at
                        )
                    except _Unanswered:
                        if retry_until is None or time.monotonic() >= retry_until:
                            raise
                        self.start_up_retries += 1
                        time.sleep(POLL_S)  # not on the bus yet: ask again
                        pending[name] = self._send(name, op, requests[name], timeout_s)
                # answered: the watchdog leaves it alone from now on
                self._outstanding = (op, t_ns, frozenset(requests.keys() - results.keys()), sent)
            return results
        finally:
            self._outstanding = None

    def _send(self, name: str, op: str, request, timeout_s: float):
        """Sign and send one control query; (sequence number, reply channel, time sent)."""
        payload = b"" if request is None else request.SerializeToString()
        sequence = self._sequence[name] = self._sequence.get(name, 0) + 1
        attachment = self.run_key.sign_query(self.run_id, name, op, sequence, payload)
        querier = self._querier(name, op, timeout_s)
        return sequence, querier.get(payload=payload, attachment=attachment), time.monotonic()

    def _authentic_reply(
        self, name: str, op: str, sequence: int, replies, timeout_s: float, t_ns: int, sent: float
    ) -> list[wire.Port]:
        """The first reply to query ``sequence`` that verifies with the run's key. Replies from
        anything else answering on the component's control key are dropped and counted, error
        replies included: zenoh's own "Timeout" cannot be told from a forged one, so the
        deadline is decided when the query closes without a verified reply (zenoh closes it at
        the deadline), by the time elapsed since it was sent."""
        timed_out = False
        while True:
            try:
                reply = replies.recv()
            except zenoh.ZError:  # closed without a verified reply
                if timed_out and time.monotonic() - sent >= 0.9 * timeout_s:
                    self._check_processes()
                    raise ComponentFault(
                        name,
                        f"component {name!r} did not answer {op} at t = {t_ns / 1e9:.3f} s "
                        f"within its deadline of {timeout_s:g} s (log: {self.logs[name]})",
                    ) from None
                self._check_processes(suspect=name, grace_s=1.0)  # the component went away
                raise _Unanswered(
                    name,
                    f"component {name!r} vanished from the bus during {op} at "
                    f"t = {t_ns / 1e9:.3f} s (log: {self.logs[name]})",
                ) from None
            if reply.ok is None:  # our components answer errors as verified replies
                error = reply.err.payload.to_string() if reply.err is not None else ""
                timed_out = timed_out or error == "Timeout"
                self.foreign_replies += error != "Timeout"
                continue
            answer = reply.ok.payload.to_bytes()
            attachment = reply.ok.attachment
            attachment = attachment.to_bytes() if attachment is not None else None
            if not self.run_key.verify_reply(self.run_id, name, op, sequence, answer, attachment):
                self.foreign_replies += 1
                continue
            message = wire.Reply.FromString(answer)
            if not message.ok:
                raise ComponentFault(
                    name,
                    f"component {name!r} failed in {op} at t = {t_ns / 1e9:.3f} s: {message.error}",
                )
            return message.outputs

    def _querier(self, name: str, op: str, timeout_s: float) -> zenoh.Querier:
        """A querier per (component, operation), declared once: cheaper than session.get.
        No reply consolidation (a reply is delivered as soon as it arrives), express sending."""
        key = (name, op, timeout_s)
        querier = self._queriers.get(key)
        if querier is None:
            querier = self.session.declare_querier(
                bus.control_key(self.run_id, name, op),
                consolidation=zenoh.ConsolidationMode.NONE,
                # every matching queryable, not the "best" one: an outside queryable declared
                # complete would otherwise take the component's queries away from it
                target=zenoh.QueryTarget.ALL,
                timeout=timeout_s,
                express=True,
            )
            self._queriers[key] = querier
        return querier

    def _store(self, name: str, samples: list[Sample], step_t_ns: int) -> None:
        """Keep, record and watch the output samples of one step of ``name`` made at
        ``step_t_ns``. Nothing is encoded or decoded here unless needed: the recorder and the
        live view take bytes, the watched signals arrays."""
        for sample in samples:
            port, stamp = sample.name, sample.stamp
            key = (name, port)
            self.history[key].add(stamp, sample)
            if self.live is not None:
                self.live.publish(name, port, sample.payload(), stamp)
            if self.recorder is not None and key in self._recorded:
                if self._samples[key] % self._recorded[key] == 0:
                    record = (name, port, sample, stamp, step_t_ns)
                    if self._tick_records is None:
                        self.recorder.write(*record)
                    else:
                        self._tick_records.append(record)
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
        ]
        return {(r.component, r.variable) for r in refs if r is not None}

    def _inputs_for(self, consumer: str, t_ns: int) -> list[tuple[str, str, Sample]]:
        """Every input of ``consumer`` at time t as (input name, wire schema, sample):
        connected ones from their producer's history (at t - delay), the others from their
        start value."""
        inputs = []
        for name, schema, connection in self._input_plan[consumer]:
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
            inputs.append((name, schema, sample))
        return inputs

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

    def step_tick(self, t_ns: int) -> None:
        """Step every component due at ``t_ns``, wave by wave. The tick is atomic in the
        recording: its samples are written once every wave has answered, so a run that fails
        inside a tick ends its recording with the last complete tick."""
        self._tick_records = []
        try:
            self._step_waves(t_ns)
            if self.recorder is not None and self._tick_records:
                self.recorder.write_many(self._tick_records)
        finally:
            self._tick_records = None

    def _step_waves(self, t_ns: int) -> None:
        due = tuple(self.plan.due(t_ns))
        if self.external:
            self._take_external_arrivals(t_ns)
            due = tuple(n for n in due if n not in self.external)
        waves = self._waves.get(due)
        if waves is None:  # the due sets repeat with the periods' least common multiple
            waves = self._waves[due] = self.plan.waves(list(due))
        for wave in waves:
            outputs = self._step_wave(wave, t_ns)
            for name in wave:  # fixed order: deterministic recording
                self._store(name, outputs[name], t_ns)
                self.steps[name] += 1

    def _step_wave(self, wave: list[str], t_ns: int) -> dict[str, list[Sample]]:
        """Step the components of one wave (independent of each other) at ``t_ns``: one signed
        query each, sent at once, then every reply; their output samples."""
        requests = {}
        for name in wave:
            request = wire.StepRequest(t_ns=t_ns, dt_ns=self.plan.periods_ns[name])
            for input_name, schema, sample in self._inputs_for(name, t_ns):
                if isinstance(sample, Published):  # the consumer takes it from the bus
                    port = wire.Port(
                        name=input_name, schema=schema, source=sample.key, stamp_ns=sample.stamp
                    )
                else:
                    port = wire.Port(name=input_name, schema=schema, payload=sample.payload())
                request.inputs.append(port)
            requests[name] = request
        replies = self._call("step", requests, self.scenario.step_timeout_s, t_ns)
        outputs = {}
        for name in wave:
            period = self.plan.periods_ns[name]
            stamp = t_ns if self.plan.descriptions[name].feedthrough else t_ns + period
            outputs[name] = self._samples_of(name, replies[name], stamp)
        return outputs

    def run_loop(self, stop_check: Callable[[int], tuple[str, str] | None]) -> tuple[str, str, int]:
        tick = self.plan.tick_ns
        stop = self.scenario.stop_time_ns
        t_ns = 0
        last_progress = 0.0
        wall_start = time.monotonic()
        while t_ns < stop:
            if _STOP_REQUESTED.is_set():
                raise KeyboardInterrupt
            if self.realtime_speed:  # tick t starts at its wall-clock time, without drift
                behind = time.monotonic() - (wall_start + t_ns / 1e9 / self.realtime_speed)
                if behind < 0:
                    time.sleep(-behind)
                else:
                    self.worst_lag_s = max(self.worst_lag_s, behind)
            self.step_tick(t_ns)
            t_ns += tick
            self.completed_ns = t_ns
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

    # ------------------------------------------------------------------ shutdown
    def shutdown(self) -> None:
        """Terminate components politely, then by signal; reap every child; finish the file."""
        self._watchdog_stop.set()
        if self._watchdog is not None:
            self._watchdog.join()
        try:
            if self.session is not None:
                live = {
                    n: None
                    for n, p in self.processes.items()
                    if p.poll() is None and n not in self._dead
                }
                if live:
                    try:
                        self._call("terminate", live, 2.0, -1)
                    except ComponentFault:
                        pass
        finally:
            deadline = time.monotonic() + 2.0
            for process in self.processes.values():
                try:
                    process.wait(timeout=max(0.05, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    _signal_group(process, signal.SIGTERM)
            for process in self.processes.values():
                try:
                    process.wait(timeout=2.0)
                except subprocess.TimeoutExpired:
                    _signal_group(process, signal.SIGKILL)
                    process.wait()
            try:
                if self.recorder is not None:
                    self.recorder.close()  # takes the last published samples: session still open
            finally:
                self._close_session()

    def _close_session(self) -> None:
        if self.session is not None:
            try:
                for subscriber in self._external_subscribers + self._record_subscribers:
                    subscriber.undeclare()
                self._external_subscribers.clear()
                self._record_subscribers.clear()
                for querier in self._queriers.values():
                    querier.undeclare()
                self._queriers.clear()
                self._liveliness.undeclare()
                self._token.undeclare()
            finally:
                self.session.close()
                self.session = None

    def run(self, stop_check: Callable[[int], tuple[str, str] | None] | None = None) -> RunResult:
        started = time.monotonic()
        outcome, reason, end, component = "fault", "", 0, None
        try:
            self.start()
            outcome, reason, end = self.run_loop(stop_check or (lambda t: None))
        except ComponentFault as fault:
            outcome, reason, end, component = (
                "fault",
                str(fault),
                self.completed_ns,
                fault.component,
            )
            if self.on_fault is not None:
                self.on_fault(fault)
            raise
        except KeyboardInterrupt:
            outcome, reason, end = (
                "interrupted",
                "interrupted by the user (Ctrl-C)",
                self.completed_ns,
            )
            raise
        finally:
            self.shutdown()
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
        return self.result


def process_state(pid: int) -> str | None:
    """The one-letter state of a Linux process (``R``, ``S``, ``T`` stopped, ``t`` traced,
    ``Z`` zombie ...) from ``/proc/<pid>/stat``; None where it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as stream:
            stat = stream.read()
    except OSError:
        return None
    return stat[stat.rfind(b")") + 2 :][:1].decode() or None


def _signal_group(process: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(process.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
