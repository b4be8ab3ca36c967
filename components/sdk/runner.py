"""Serve any :class:`components.sdk.protocol.Component` class on Zenoh as its own OS process.

``python -m components.<name> --run-id R --name N --connect tcp/127.0.0.1:PORT`` (what the
orchestrator starts) opens a peer session, declares a liveliness token, and answers the
orchestrator's life-cycle queries (describe, setup, step, a batch of ``steps``, terminate) in
order on its main thread.
Each output of each step is published on ``hector/<run_id>/<name>/<variable>`` (before the
reply, stamped in the attachment): consumers take large samples from there (the data plane,
:class:`DataPlane`), and live observers (a viewer, a real robot's bridge) may subscribe. The process exits after ``terminate``, when the
orchestrator's liveliness token disappears, or when its parent dies.

Only the run's own orchestrator steers it: a query must carry a tag made with the run's key
(:mod:`components.sdk.auth`, handed over in the environment); one that does not is dropped without
an answer and counted (one log line per operation, a count at exit), so an outside program on
the bus can neither stop nor step the component nor fill its log.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import zenoh

from components.sdk import auth, bus, wire
from components.sdk.problems import error_line
from components.sdk.protocol import Component, ComponentDescription, coerce, host_parameters
from components.sdk.samples import (
    Sample,
    SampleEnded,
    SampleStore,
    end_attachment,
    stamp_attachment,
)
from components.world import World


class ComponentHost:
    """Transport-free adapter between wire messages and a component instance."""

    def __init__(self, component_class: type[Component], name: str):
        self.component_class = component_class
        self.name = name
        self.component: Component | None = None
        self.description: ComponentDescription | None = None
        self.parameters: dict[str, Any] = {}
        #: wall seconds inside the model's own ``step`` (the rest of a call is this adapter)
        self.model_seconds = 0.0

    def describe(self, parameters: Mapping[str, Any]) -> ComponentDescription:
        return self.component_class.describe(parameters)

    def setup_samples(self, request: wire.SetupRequest) -> list[Sample]:
        """Set the component up; its initial outputs (those it gives), stamped ``start_ns``."""
        given = json.loads(request.parameters_json or "{}")
        self.description, self.parameters = host_parameters(self.component_class, given)
        world = World.from_dict(json.loads(request.world_json)) if request.world_json else None
        self._outputs = self.description.outputs  # name -> Variable, for output_samples
        self.component = self.component_class()
        initial = self.component.setup(
            self.parameters, int(request.seed), int(request.start_ns), world
        )
        return self.output_samples(initial or {}, int(request.start_ns), partial=True)

    def step_samples(self, t_ns: int, dt_ns: int, inputs: Mapping[str, Any]) -> list[Sample]:
        """One step on input values (arrays, by input name); its outputs, stamped ``t_ns``
        (feedthrough) or ``t_ns + dt_ns``. No encoding: a sample is encoded where it is
        recorded or published."""
        return self.submit_samples(t_ns, dt_ns, inputs)()

    def output_stamp(self, t_ns: int, dt_ns: int) -> int:
        """The stamp [ns] of the outputs of a step at ``t_ns``: t for a feedthrough component,
        t + dt otherwise (the FMI ``doStep`` convention, :mod:`components.sdk.protocol`)."""
        assert self.description is not None, "setup first"
        return int(t_ns if self.description.feedthrough else t_ns + dt_ns)

    def submit_samples(
        self, t_ns: int, dt_ns: int, inputs: Mapping[str, Any]
    ) -> Callable[[], list[Sample]]:
        """:meth:`step_samples` in two halves (the model's ``step_async``): starts the step
        and returns the function that finishes it and gives its output samples."""
        assert self.component is not None and self.description is not None, "setup first"
        started = time.perf_counter()
        finish_model = self.component.step_async(int(t_ns), int(dt_ns), inputs)
        self.model_seconds += time.perf_counter() - started
        stamp = self.output_stamp(t_ns, dt_ns)

        def finish() -> list[Sample]:
            started = time.perf_counter()
            outputs = finish_model()
            self.model_seconds += time.perf_counter() - started
            return self.output_samples(outputs, stamp, partial=False)

        return finish

    def setup(self, request: wire.SetupRequest) -> list[wire.Port]:
        return [sample.port() for sample in self.setup_samples(request)]

    def step(self, request: wire.StepRequest) -> list[wire.Port]:
        """One step on a wire request (inputs as encoded ports); outputs as encoded ports."""
        assert self.description is not None, "setup first"
        inputs_desc = self.description.inputs
        inputs = {}
        for port in request.inputs:
            inputs[port.name] = Sample(inputs_desc[port.name], 0, payload=port.payload).array()
        samples = self.step_samples(int(request.t_ns), int(request.dt_ns), inputs)
        return [sample.port() for sample in samples]

    def output_samples(self, values: Mapping[str, Any], t_ns: int, partial: bool) -> list[Sample]:
        """The declared outputs among ``values``, coerced to their dtype and shape, in the
        description's order; an undeclared one (or, unless ``partial``, a missing one) is an
        error. The arrays become read-only samples: the protocol's rule that a component does
        not write into an array after returning it is then enforced by numpy."""
        assert self.description is not None
        declared = self._outputs
        if values.keys() != declared.keys():
            unknown = set(values) - set(declared)
            if unknown:
                raise ValueError(f"{self.name} returned undeclared outputs {sorted(unknown)}")
            missing = set(declared) - set(values)
            if missing and not partial:
                raise ValueError(f"{self.name} did not return outputs {sorted(missing)}")
        samples = []
        for name, variable in declared.items():
            if name not in values:
                continue
            value = values[name]
            if isinstance(value, (np.generic, float)) and not variable.shape:
                scalar = np.asarray(value)  # a scalar (np.bool_, np.int32, a float) ...
                if scalar.dtype == variable.dtype:  # ... of the output's dtype: as it is
                    value = scalar
            if not (
                isinstance(value, np.ndarray)
                and value.dtype == variable.dtype
                and value.shape == variable.shape
            ):  # an array of the right dtype and shape needs no checks
                value = coerce(value, variable.dtype, variable.shape, f"output {name!r}")
            samples.append(Sample(variable, t_ns, array=value))
        return samples

    def terminate(self) -> None:
        if self.component is not None:
            self.component.terminate()
            self.component = None


#: a parent that starts a process which must not outlive it puts its own pid here
PARENT_PID_ENV = "HECTOR_PARENT_PID"
_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Ask Linux to send ``sig`` to this process when its parent exits, however it exits
    (``PR_SET_PDEATHSIG``; SIGKILL of the parent included): no orphans.

    The parent may name itself in the environment (:data:`PARENT_PID_ENV`, removed from
    ``os.environ`` here so that our own children do not inherit it): if our parent is no longer
    that process, it died before this call (we were re-parented), and we end at once with
    ``sig``. Off Linux (no ``prctl``) nothing happens.
    """
    expected = os.environ.pop(PARENT_PID_ENV, None)
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(sig))
    except (OSError, AttributeError):
        return
    if expected is not None and str(os.getppid()) != expected.strip():
        os.kill(os.getpid(), sig)


#: how long a component waits for an input sample to arrive by its subscription before it
#: asks the producer's cache for it, and how long in all before the step fails
INPUT_WAIT_S = 1.0
INPUT_DEADLINE_S = 30.0
#: samples of each output a producer keeps to answer a consumer that missed a publication
CACHE_SAMPLES = 32


class DataPlane:
    """A served component's side of the data plane: its outputs go on its output keys (before
    the reply, stamped in the attachment), its inputs come from its producers' keys; the
    orchestrator's step query only names the stamps. Without ``data_plane`` in the set-up
    request (an older orchestrator, the replay), every value travels in the control messages
    as before."""

    def __init__(self, session: zenoh.Session, run_id: str, name: str):
        self.session = session
        self.run_id = run_id
        self.name = name
        self.enabled = False
        self.store = SampleStore()
        #: the input subscriptions, read on the main thread (:class:`bus.InputChannels`)
        self.channels = bus.InputChannels(session, self.store)
        self.publishers: dict[str, zenoh.Publisher] = {}
        self.reply_outputs: set[str] = set()
        self.input_keys: dict[str, str] = {}  # input -> the key it is subscribed to
        self._declared: list = []  # subscribers and queryables, undeclared at close
        #: output -> its last published samples {stamp: bytes}, for :meth:`_answer_cache`
        self._cache: dict[str, dict[int, bytes]] = {}
        self._cache_lock = threading.Lock()

    def setup(self, request: wire.SetupRequest, outputs) -> None:
        """Declare a publisher per output (and its cache's queryable) and, with the data
        plane, a subscriber per input source."""
        self.enabled = bool(request.data_plane)
        for variable in outputs:
            key = bus.output_key(self.run_id, self.name, variable)
            # consumers and the recorder need every sample: block rather than drop when the
            # link is congested (zenoh's default for a put is to drop)
            options = {"congestion_control": zenoh.CongestionControl.BLOCK} if self.enabled else {}
            self.publishers[variable] = self.session.declare_publisher(key, **options)
        if not self.enabled:
            return
        self.reply_outputs = set(request.reply_outputs)
        for variable in outputs:
            self._cache[variable] = {}
            self._declared.append(
                self.session.declare_queryable(
                    bus.output_key(self.run_id, self.name, variable) + "/_cache",
                    lambda query, v=variable: self._answer_cache(v, query),
                )
            )
        self.input_keys = {source.input: source.key for source in request.input_sources}
        producers: dict[str, list[str]] = {}
        for key in sorted(set(self.input_keys.values())):
            self._declared.append(self.channels.subscribe(key))
            producer = bus.output_component(self.run_id, key)
            if producer is not None:
                producers.setdefault(producer, []).append(key)
        for producer, keys in producers.items():  # a producer gone ends its keys at once
            self._declared.append(
                self.session.liveliness().declare_subscriber(
                    bus.alive_key(self.run_id, producer),
                    lambda token, p=producer, k=tuple(keys): self._on_token(token, p, k),
                )
            )

    def _on_token(self, token: zenoh.Sample, producer: str, keys: tuple[str, ...]) -> None:
        if token.kind == zenoh.SampleKind.DELETE:  # confirmed off zenoh's callback thread
            threading.Thread(target=self._end_if_gone, args=(producer, keys), daemon=True).start()
        else:  # (re)declared: its samples may come again
            for key in keys:
                self.store.resume(key)

    def _end_if_gone(self, producer: str, keys: tuple[str, ...]) -> None:
        """End ``producer``'s keys in the store (a step waiting for one of its samples fails
        at once instead of at :data:`INPUT_DEADLINE_S`) if no token of it answers
        (:func:`components.sdk.bus.token_answers`)."""
        try:
            if bus.token_answers(self.session, bus.alive_key(self.run_id, producer), 2.0):
                return
        except Exception:  # the session is closing: nothing waits any more
            return
        for key in keys:
            self.store.gone(key, f"'{producer}' is gone")
        for key in keys:  # a step waiting for one of its samples looks again
            self.channels.wake(key)

    def end_outputs(self, stamp: int, reason: str) -> None:
        """Tell the consumers that no output at or after ``stamp`` [ns] will come (the first
        output stamp of a step that failed): an end notice on every output key
        (:func:`components.sdk.samples.end_attachment`)."""
        if not self.enabled:
            return
        for publisher in self.publishers.values():
            publisher.put(reason.encode(), attachment=end_attachment(stamp))

    def _answer_cache(self, variable: str, query: zenoh.Query) -> None:
        try:
            stamp = int(dict(query.parameters).get("stamp", ""))
        except ValueError:
            return
        with self._cache_lock:
            payload = self._cache.get(variable, {}).get(stamp)
        if payload is not None:
            query.reply(query.key_expr, payload, attachment=stamp_attachment(stamp))

    def inputs(self, request: wire.StepRequest, description: ComponentDescription) -> dict:
        """The step's input arrays: carried in the request, or taken by key and stamp from
        the subscription (then, if it missed the publication, from the producer's cache)."""
        declared = description.inputs
        inputs = {}
        oldest: dict[str, int] = {}
        for port in request.inputs:
            variable = declared[port.name]
            if port.source:
                payload = self._take(port.source, port.stamp_ns)
                key = port.source
            else:  # carried; its subscription (batches of ticks) still has to be emptied
                payload = port.payload
                key = self.input_keys.get(port.name)
            if key is not None:
                if not port.source and key in self.channels:  # what it queued meanwhile
                    self.channels.drain(key)
                oldest[key] = min(oldest.get(key, port.stamp_ns), port.stamp_ns)
            inputs[port.name] = Sample(variable, port.stamp_ns, payload=payload).array()
        for key, stamp in oldest.items():  # stamps only grow: the older ones are not needed
            self.store.forget_before(key, stamp)
        return inputs

    def _take(self, key: str, stamp: int) -> bytes:
        subscribed = key in self.channels
        if subscribed:
            try:
                return self.channels.take(key, stamp, INPUT_WAIT_S)
            except TimeoutError:
                pass
        for reply in self.session.get(f"{key}/_cache?stamp={stamp}", timeout=INPUT_WAIT_S):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
        left = INPUT_DEADLINE_S - 2 * INPUT_WAIT_S
        if subscribed:
            return self.channels.take(key, stamp, left)
        # not subscribed (the orchestrator named a key it did not give at set-up): no sample
        # will come; the wait ends at the deadline as for one that did not arrive
        return self.store.take(key, stamp, left, False)

    def publish(self, samples: list[Sample], stamped: bool = True) -> None:
        """Put every output sample on its key, stamped (data plane: kept in the cache too).
        ``stamped=False`` (the set-up outputs): without the stamp attachment and not cached,
        so that no consumer takes one for a step's sample of the same stamp (a feedthrough
        step at the start time); the orchestrator hands the set-up values on itself."""
        for sample in samples:
            publisher = self.publishers.get(sample.name)
            if publisher is None:
                continue
            payload = sample.payload()
            if not stamped:
                publisher.put(payload)
                continue
            if self.enabled:
                with self._cache_lock:
                    cache = self._cache[sample.name]
                    cache[sample.stamp] = payload
                    while len(cache) > CACHE_SAMPLES:
                        del cache[min(cache)]
            publisher.put(payload, attachment=stamp_attachment(sample.stamp))

    def reply_ports(self, samples: list[Sample]) -> list[wire.Port]:
        """The reply's ports: every output's bytes without the data plane; with it, the bytes
        of the outputs the orchestrator asked for, the others by stamp only."""
        ports = []
        for sample in samples:
            if not self.enabled or sample.name in self.reply_outputs:
                port = sample.port()
            else:
                port = wire.Port(name=sample.name, schema=wire.schema_name(sample.variable))
            port.stamp_ns = sample.stamp
            ports.append(port)
        return ports

    def close(self) -> None:
        self.channels.close()
        for declared in self._declared + list(self.publishers.values()):
            try:
                declared.undeclare()
            except Exception:  # the session may be closing already
                pass
        self._declared.clear()
        self.publishers.clear()


def serve(
    component_class: type[Component],
    run_id: str,
    name: str,
    connect: list[str],
    listen: list[str],
    zenoh_config: str | None = None,
) -> int:
    try:
        key = auth.RunKey.from_environment()
    except auth.RunKeyError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    host = ComponentHost(component_class, name)
    session = bus.open_session(listen=listen, connect=connect, config_file=zenoh_config)
    # The main thread blocks in zenoh's own channel (no GIL hand-off on the network thread):
    # every life-cycle call runs on this thread, in order (OpenGL contexts are thread-bound).
    control = session.declare_queryable(f"hector/{run_id}/{name}/_ctl/*")

    def orchestrator_gone() -> None:  # exit only if no orchestrator token answers any more
        if not bus.token_answers(session, bus.orchestrator_key(run_id), 2.0):
            os.kill(os.getpid(), signal.SIGTERM)

    def on_orchestrator(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:  # orchestrator gone: no orphans
            threading.Thread(target=orchestrator_gone, daemon=True).start()

    watcher = session.liveliness().declare_subscriber(bus.orchestrator_key(run_id), on_orchestrator)
    token = session.liveliness().declare_token(bus.alive_key(run_id, name))
    data = DataPlane(session, run_id, name)
    last_sequence = 0
    failed: str | None = None  # why no batch is stepped any more (a step of one failed)
    ignored: dict[str, int] = {}  # operation -> queries without the run's key
    try:
        while True:
            query = control.recv()
            op = str(query.key_expr).rsplit("/", 1)[-1]
            payload = query.payload.to_bytes() if query.payload is not None else b""
            attachment = query.attachment.to_bytes() if query.attachment is not None else None
            sequence = key.verify_query(run_id, name, op, attachment, payload)
            if sequence is None or sequence <= last_sequence:  # not from our orchestrator
                kind = op if op in bus.CONTROL_OPS else "other"  # the sender picks the key
                ignored[kind] = ignored.get(kind, 0) + 1
                if ignored[kind] == 1:
                    print(
                        f"{name}: ignored a {kind!r} query without this run's key (or a "
                        "replayed one), sent from outside the run; further ones are only counted",
                        file=sys.stderr,
                        flush=True,
                    )
                query.drop()
                continue
            last_sequence = sequence
            signed = (key, run_id, name, sequence)  # what every reply to this query is signed with
            if op == "steps":  # a batch: one signed reply per step, in order
                for request in wire.StepBatch.FromString(payload).steps:
                    if failed is not None:  # the batch sent ahead: no step after a failure
                        reply = wire.Reply(ok=False, error=f"not stepped: {failed}")
                    else:
                        try:
                            reply = _step(host, data, request)
                        except Exception as error:  # reported for this step; no more steps
                            reply = wire.Reply(ok=False, error=error_line(error))
                            failed = f"its step at t = {request.t_ns / 1e9:.3f} s failed"
                            _log_failure(name, error)
                            # the consumers stepping ahead in their batches stop waiting for
                            # this step's outputs and all later ones
                            first = host.output_stamp(request.t_ns, request.dt_ns)
                            data.end_outputs(first, f"'{name}': {failed}")
                    _answer(query, reply, bus.batch_step_op(request.t_ns), *signed)
                    if not reply.ok:
                        break
                query.drop()
                continue
            reply = wire.Reply(ok=True)
            try:
                if op == "step":
                    reply = _step(host, data, wire.StepRequest.FromString(payload))
                elif op == "setup":
                    request = wire.SetupRequest.FromString(payload)
                    samples = host.setup_samples(request)
                    data.setup(request, host.description.outputs)
                    data.publish(samples, stamped=False)
                    reply.outputs.extend(sample.port() for sample in samples)  # all bytes
                elif op == "describe":
                    given = json.loads(payload.decode() or "{}")
                    reply.description_json = json.dumps(host.describe(given).to_dict())
                elif op == "terminate":
                    host.terminate()
                else:
                    raise ValueError(f"unknown control operation {op!r}")
            except Exception as error:  # reported to the orchestrator, which names us
                reply = wire.Reply(ok=False, error=error_line(error))
                _log_failure(name, error)
            _answer(query, reply, op, *signed)
            query.drop()
            if op == "terminate":
                return 0
    finally:
        if ignored:
            counts = ", ".join(f"{op} {count}" for op, count in sorted(ignored.items()))
            print(f"{name}: ignored queries from outside the run: {counts}", file=sys.stderr)
        host.terminate()
        data.close()
        token.undeclare()
        watcher.undeclare()
        control.undeclare()
        session.close()


def _answer(
    query: zenoh.Query,
    reply: wire.Reply,
    op: str,
    key: auth.RunKey,
    run_id: str,
    name: str,
    sequence: int,
) -> None:
    """Send ``reply`` to ``query``, signed for ``op`` (a batch's steps: each its own)."""
    message = reply.SerializeToString()
    attachment = key.sign_reply(run_id, name, op, sequence, message)
    query.reply(query.key_expr, message, express=True, attachment=attachment)


def _log_failure(name: str, error: Exception) -> None:
    """A failed call in the component's log: one line for a producer's fault (``SampleEnded``)
    and for a component that ended the simulation (an FMU's ``SimulationTerminated``, a normal
    end of the run), the traceback for anything else."""
    if isinstance(error, SampleEnded):
        print(f"{name}: {error}", file=sys.stderr, flush=True)
    elif type(error).__name__ == "SimulationTerminated":
        print(f"{name}: ended the simulation: {error}", file=sys.stderr, flush=True)
    else:
        traceback.print_exc(file=sys.stderr)


def _step(host: ComponentHost, data: DataPlane, request: wire.StepRequest) -> wire.Reply:
    """One step on the bus: the inputs (carried, or taken by key and stamp), the model's step,
    its outputs published (before the reply: the consumers are asked next), the reply."""
    assert host.description is not None, "setup first"
    inputs = data.inputs(request, host.description)
    samples = host.step_samples(request.t_ns, request.dt_ns, inputs)
    data.publish(samples)
    return wire.Reply(ok=True, outputs=data.reply_ports(samples))


def parse_args(argv: list[str] | None = None, extra=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="Serve a hector-cosim component on Zenoh.")
    parser.add_argument(
        "--run-id", required=True, help="key prefix of the run: hector/<run-id>/..."
    )
    parser.add_argument("--name", required=True, help="component instance name in the scenario")
    parser.add_argument(
        "--connect", action="append", default=[], help="zenoh endpoint to connect to"
    )
    parser.add_argument(
        "--listen",
        action="append",
        default=None,
        help="zenoh endpoint to listen on (default tcp/127.0.0.1:0)",
    )
    parser.add_argument(
        "--zenoh-config",
        help="a Zenoh config file (JSON5) for TLS / user-password authentication on the bus",
    )
    if extra is not None:
        extra(parser)
    return parser.parse_args(argv)


def serve_main(component_class: type[Component], argv: list[str] | None = None) -> None:
    """Entry point of ``python -m components.<name>``."""
    args = parse_args(argv)
    die_with_parent()
    sys.exit(
        serve(
            component_class,
            args.run_id,
            args.name,
            args.connect,
            args.listen or ["tcp/127.0.0.1:0"],
            args.zenoh_config,
        )
    )


def load_class(spec: str) -> type[Component]:
    """Import ``package.module:ClassName``."""
    import importlib

    module_name, _, class_name = spec.partition(":")
    if not class_name:
        raise ValueError(f"class spec {spec!r} must look like package.module:ClassName")
    component_class = getattr(importlib.import_module(module_name), class_name)
    if not (isinstance(component_class, type) and issubclass(component_class, Component)):
        raise TypeError(f"{spec} is not a components.sdk.protocol.Component subclass")
    return component_class


def main(argv: list[str] | None = None) -> None:
    """``python -m components.sdk.runner --class pkg.mod:Class ...`` serves any component class."""
    args = parse_args(argv, lambda p: p.add_argument("--class", dest="class_spec", required=True))
    die_with_parent()
    sys.exit(
        serve(
            load_class(args.class_spec),
            args.run_id,
            args.name,
            args.connect,
            args.listen or ["tcp/127.0.0.1:0"],
            args.zenoh_config,
        )
    )


if __name__ == "__main__":
    main()
