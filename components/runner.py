"""Serve any :class:`components.protocol.Component` class on Zenoh as its own OS process.

``python -m components.<name> --run-id R --name N --connect tcp/127.0.0.1:PORT`` (what the
orchestrator starts) opens a peer session, declares a liveliness token, and answers the
orchestrator's life-cycle queries (describe, setup, step, terminate) in order on its main thread.
Each output of each step is also published on ``hector/<run_id>/<name>/<variable>`` for live
observers (a viewer, a real robot's bridge). The process exits after ``terminate``, when the
orchestrator's liveliness token disappears, or when its parent dies.

Only the run's own orchestrator steers it: a query must carry a tag made with the run's key
(:mod:`components.auth`, handed over in the environment); one that does not is dropped without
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
from collections.abc import Mapping
from typing import Any

import numpy as np
import zenoh

from components import auth, bus, wire
from components.protocol import Component, ComponentDescription, coerce, resolve_parameters
from components.samples import Sample
from components.world import world_from_dict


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
        self.description = self.component_class.describe(given)
        self.parameters = resolve_parameters(self.description, given)
        world = world_from_dict(json.loads(request.world_json)) if request.world_json else None
        self.component = self.component_class()
        initial = self.component.setup(
            self.parameters, int(request.seed), int(request.start_ns), world
        )
        return self.output_samples(initial or {}, int(request.start_ns), partial=True)

    def step_samples(self, t_ns: int, dt_ns: int, inputs: Mapping[str, Any]) -> list[Sample]:
        """One step on input values (arrays, by input name); its outputs, stamped ``t_ns``
        (feedthrough) or ``t_ns + dt_ns``. No encoding: a sample is encoded where it is
        recorded or published."""
        assert self.component is not None and self.description is not None, "setup first"
        started = time.perf_counter()
        outputs = self.component.step(int(t_ns), int(dt_ns), inputs)
        self.model_seconds += time.perf_counter() - started
        stamp = t_ns if self.description.feedthrough else t_ns + dt_ns
        return self.output_samples(outputs, int(stamp), partial=False)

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
        declared = self._declared_outputs()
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
            if not (
                isinstance(value, np.ndarray)
                and value.dtype == variable.dtype
                and value.shape == variable.shape
            ):  # an array of the right dtype and shape needs no checks
                value = coerce(value, variable.dtype, variable.shape, f"output {name!r}")
            samples.append(Sample(variable, t_ns, array=value))
        return samples

    def _declared_outputs(self) -> dict[str, Any]:
        """The description's outputs (name -> Variable), built once per setup."""
        cached = getattr(self, "_outputs_of", None)
        if cached is None or cached[0] is not self.description:
            cached = self._outputs_of = (self.description, self.description.outputs)
        return cached[1]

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

    def orchestrator_gone() -> None:
        # a DELETE can also come from an outside session that declared and dropped a token of
        # the same key: exit only if no orchestrator token answers any more
        if not list(session.liveliness().get(bus.orchestrator_key(run_id), timeout=2.0)):
            os.kill(os.getpid(), signal.SIGTERM)

    def on_orchestrator(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:  # orchestrator gone: no orphans
            threading.Thread(target=orchestrator_gone, daemon=True).start()

    watcher = session.liveliness().declare_subscriber(bus.orchestrator_key(run_id), on_orchestrator)
    token = session.liveliness().declare_token(bus.alive_key(run_id, name))
    publishers: dict[str, zenoh.Publisher] = {}
    last_sequence = 0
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
            reply = wire.Reply(ok=True)
            try:
                if op == "step":
                    ports = host.step(wire.StepRequest.FromString(payload))
                    reply.outputs.extend(ports)
                elif op == "setup":
                    reply.outputs.extend(host.setup(wire.SetupRequest.FromString(payload)))
                    for variable in host.description.outputs:
                        publishers[variable] = session.declare_publisher(
                            bus.output_key(run_id, name, variable)
                        )
                elif op == "describe":
                    given = json.loads(payload.decode() or "{}")
                    reply.description_json = json.dumps(host.describe(given).to_dict())
                elif op == "terminate":
                    host.terminate()
                else:
                    raise ValueError(f"unknown control operation {op!r}")
            except Exception as error:  # reported to the orchestrator, which names us
                reply = wire.Reply(ok=False, error=_one_line(error))
                traceback.print_exc(file=sys.stderr)
            answer = reply.SerializeToString()
            query.reply(
                query.key_expr,
                answer,
                express=True,
                attachment=key.sign_reply(run_id, name, op, sequence, answer),
            )
            query.drop()
            if reply.ok:
                for port in reply.outputs:
                    publisher = publishers.get(port.name)
                    if publisher is not None:
                        publisher.put(port.payload)
            if op == "terminate":
                return 0
    finally:
        if ignored:
            counts = ", ".join(f"{op} {count}" for op, count in sorted(ignored.items()))
            print(f"{name}: ignored queries from outside the run: {counts}", file=sys.stderr)
        host.terminate()
        token.undeclare()
        watcher.undeclare()
        control.undeclare()
        session.close()


def _one_line(error: BaseException) -> str:
    frame = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" ({os.path.basename(frame.filename)}:{frame.lineno})" if frame else ""
    return f"{type(error).__name__}: {error}{where}".replace("\n", " ")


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
        raise TypeError(f"{spec} is not a components.protocol.Component subclass")
    return component_class


def main(argv: list[str] | None = None) -> None:
    """``python -m components.runner --class pkg.mod:Class ...`` serves any component class."""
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
