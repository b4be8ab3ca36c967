"""Free-running mode: a component stepped by the samples that arrive, with no orchestrator.

This is how the vision block runs against a real robot: ``hector component vision
--free-running --camera-key KEY --pose-key KEY --command-key KEY [--connect ENDPOINT]``
subscribes to the robot's camera frames (``foxglove.RawImage``) and body poses
(``foxglove.PoseInFrame``) and publishes the walking command (``hector.Tensor``), all in the
project's wire encoding (``components/wire/hector.proto``). With ``--encoding ros2`` it speaks
ROS 2 instead (``sensor_msgs/msg/Image``, ``geometry_msgs/msg/PoseStamped``,
``geometry_msgs/msg/Twist`` in CDR on ``rmw_zenoh``'s key expressions, with its attachments and
graph tokens: :mod:`components.ros2`, docs/protocol.md "On a ROS 2 robot").

:class:`FreeRunner` is the transport-free core. It steps the component once per accepted
*trigger* sample (the camera frame), with ``t`` = the frame's own time stamp and ``dt`` = the
time since the previous accepted frame (the EMD time constants are in seconds: a frame 70 ms
after the last one is a 70 ms step); the other inputs hold their latest sample (zero-order
hold). What it does with each kind of bad input (each counted, and logged once per kind):

* **duplicate** frame (same stamp as the last accepted one): dropped;
* **out-of-order** frame (older than the last accepted one): dropped;
* **late** frame / **dropped** frames (more than 1.5 nominal periods after the last one):
  stepped with the real, longer ``dt`` (the filters stay exact); counted as a gap;
* **malformed** sample (not the expected message, wrong dtype, shape or image size, not
  finite): dropped; for a hold input the previous value stays;
* a frame before any **pose** has arrived: stepped with the input's start value.

Nothing of this kind ends the process; only SIGINT/SIGTERM do.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from components import ros2, wire
from components.protocol import Component, Variable, coerce, resolve_parameters

#: a frame later than this many nominal periods after the previous one is counted as a gap
GAP_PERIODS = 1.5


@dataclass(frozen=True)
class Codec:
    """How samples are written on the wire: ``decode(variable, payload) -> (array, stamp
    [ns])`` (ValueError if malformed) and ``encode(variable, value, stamp) -> bytes``."""

    name: str
    decode: Callable[[Variable, bytes], tuple[np.ndarray, int]]
    encode: Callable[[Variable, Any, int], bytes]


#: the project's protobuf messages (components/wire)
PROTOBUF = Codec(
    "protobuf", lambda variable, payload: wire.decode_with_time(variable.kind, payload), wire.encode
)
#: ROS 2 messages in CDR (components/ros2)
ROS2 = Codec("ros2", ros2.decode, ros2.encode)
CODECS = {codec.name: codec for codec in (PROTOBUF, ROS2)}


@dataclass
class Counters:
    """How many samples of each kind the runner has seen."""

    frames: int = 0  # trigger samples received
    steps: int = 0  # steps made (= commands published)
    duplicate: int = 0
    out_of_order: int = 0
    malformed: int = 0
    gaps: int = 0  # accepted frames after a gap (late or dropped frames)
    before_hold_inputs: int = 0  # steps made before every hold input had a sample
    logged: set[str] = field(default_factory=set)


class FreeRunner:
    """Steps ``component_class`` on every accepted sample of input ``trigger``.

    ``on_sample(input_name, payload)`` takes one wire payload and returns the encoded outputs
    of the step it caused, ``{output name: payload}`` (empty if the sample was dropped or only
    held); ``log(line)`` is called once per kind of problem.
    """

    def __init__(
        self,
        component_class: type[Component],
        trigger: str,
        parameters: Mapping[str, Any] | None = None,
        seed: int = 0,
        world: Any = None,
        period_ns: int | None = None,
        log: Callable[[str], None] = print,
        outputs: list[str] | None = None,
        codec: Codec = PROTOBUF,
    ):
        self.description = component_class.describe(dict(parameters or {}))
        if trigger not in self.description.inputs:
            raise ValueError(
                f"trigger {trigger!r} is not an input of {self.description.name} "
                f"(inputs: {', '.join(self.description.inputs)})"
            )
        self.parameters = resolve_parameters(self.description, dict(parameters or {}))
        self.trigger = trigger
        unknown = sorted(set(outputs or []) - set(self.description.outputs))
        if unknown:
            raise ValueError(f"{self.description.name} has no outputs {unknown}")
        #: the outputs encoded after each step (None: all)
        self.outputs = list(outputs) if outputs is not None else list(self.description.outputs)
        self.period_ns = int(period_ns or self.description.period_ns)
        self.log = log
        self.codec = codec
        self.component = component_class()
        self.component.setup(self.parameters, seed, 0, world)
        self.held: dict[str, np.ndarray] = {}
        for name, variable in self.description.inputs.items():
            start = variable.start_array()
            if start is not None and name != trigger:
                self.held[name] = start
        self.have_sample: set[str] = set()
        self.last_stamp: int | None = None
        self.counters = Counters()

    def _once(self, kind: str, line: str) -> None:
        if kind not in self.counters.logged:
            self.counters.logged.add(kind)
            self.log(f"{line} (further ones are counted, not logged)")

    def _decode(self, name: str, payload: bytes) -> tuple[np.ndarray, int] | None:
        variable = self.description.inputs[name]
        try:
            array, stamp = self.codec.decode(variable, payload)
            array = coerce(array, variable.dtype, variable.shape, name)
            if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
                raise ValueError("not finite")
        except Exception as error:  # any decode failure is the same kind: malformed
            self.counters.malformed += 1
            self._once(f"malformed {name}", f"dropped a malformed {name} sample: {error}")
            return None
        return array, stamp

    def on_sample(self, name: str, payload: bytes) -> dict[str, bytes]:
        if name not in self.description.inputs:
            raise KeyError(f"{name!r} is not an input of {self.description.name}")
        if name == self.trigger:
            self.counters.frames += 1
        decoded = self._decode(name, payload)
        if decoded is None:
            return {}
        array, stamp = decoded
        if name != self.trigger:
            self.held[name] = array
            self.have_sample.add(name)
            return {}
        if self.last_stamp is not None and stamp <= self.last_stamp:
            last = f"last accepted {self.last_stamp / 1e9:.3f} s"
            if stamp == self.last_stamp:
                self.counters.duplicate += 1
                self._once("duplicate", f"dropped a duplicate {name} frame ({last})")
            else:
                self.counters.out_of_order += 1
                self._once(
                    "out_of_order",
                    f"dropped an out-of-order {name} frame stamped {stamp / 1e9:.3f} s ({last})",
                )
            return {}
        dt_ns = self.period_ns if self.last_stamp is None else stamp - self.last_stamp
        if dt_ns > GAP_PERIODS * self.period_ns:
            self.counters.gaps += 1
            self._once(
                "gap",
                f"{name} frame {dt_ns / 1e6:.0f} ms after the last one (nominal "
                f"{self.period_ns / 1e6:.0f} ms): stepped with the real interval",
            )
        missing = [n for n in self.held if n not in self.have_sample]
        if missing:
            self.counters.before_hold_inputs += 1
            self._once("no hold", f"stepping before a first {', '.join(missing)}: start value")
        inputs = dict(self.held)
        inputs[name] = array
        outputs = self.component.step(stamp, dt_ns, inputs)
        self.last_stamp = stamp
        self.counters.steps += 1
        encoded = {}
        for output in self.outputs:
            variable = self.description.outputs[output]
            value = coerce(outputs[output], variable.dtype, variable.shape, output)
            encoded[output] = self.codec.encode(variable, value, stamp)
        return encoded

    def summary(self) -> str:
        c = self.counters
        return (
            f"{c.frames} frames, {c.steps} steps; dropped: {c.duplicate} duplicate, "
            f"{c.out_of_order} out of order, {c.malformed} malformed; {c.gaps} after a gap"
        )

    def terminate(self) -> None:
        self.component.terminate()


@dataclass(frozen=True)
class RosGraph:
    """The ROS 2 side of a free-running block: the node it appears as and its topics,
    ``{port name: topic}`` for the subscriptions (inputs) and publications (outputs)."""

    node: ros2.Node
    description: Any  # the component's ComponentDescription
    subscriptions: Mapping[str, str]
    publications: Mapping[str, str]

    def _key(self, topic: str, variable, type_hash: str | None = None) -> str:
        node = self.node
        return ros2.topic_key(
            node.domain_id, node.topic(topic), ros2.message_type(variable), type_hash
        )

    def input_keys(self) -> dict[str, str]:
        """Subscriber keys: any type hash, so a camera on another distribution's definition
        of the same message type still arrives (and is checked by the decoder)."""
        inputs = self.description.inputs
        return {n: self._key(t, inputs[n], "*") for n, t in self.subscriptions.items()}

    def output_keys(self) -> dict[str, str]:
        outputs = self.description.outputs
        return {n: self._key(t, outputs[n]) for n, t in self.publications.items()}

    def warm_up(self) -> None:
        """Build rosbags' CDR code for every port now (~0.4 s the first time per message type),
        not on the first frame."""
        ports = [self.description.inputs[n] for n in self.subscriptions]
        ports += [self.description.outputs[n] for n in self.publications]
        for variable in ports:
            zeros = np.zeros(variable.shape, dtype=variable.dtype)
            if variable.kind == "pose":
                zeros[6] = 1.0
            ros2.decode(variable, ros2.encode(variable, zeros, 0))

    def tokens(self, zid: str) -> dict[str, str]:
        """Liveliness tokens: ``{"": node token, port name: its entity's token}``."""
        tokens = {"": self.node.node_token(zid)}
        entity = 0
        for kind, table, ports in (
            ("MS", self.subscriptions, self.description.inputs),
            ("MP", self.publications, self.description.outputs),
        ):
            for name, topic in table.items():
                entity += 1
                tokens[name] = self.node.entity_token(
                    zid, entity, kind, topic, ros2.message_type(ports[name])
                )
        return tokens


def serve_free_running(
    runner: FreeRunner,
    input_keys: Mapping[str, str],
    output_keys: Mapping[str, str],
    connect: list[str],
    listen: list[str],
    alive_key: str | None = None,
    zenoh_config: str | None = None,
    ros: RosGraph | None = None,
) -> int:
    """Subscribe to ``input_keys`` (input name -> key expression), step ``runner`` on the
    trigger, publish the ``output_keys`` outputs; until SIGINT / SIGTERM (exit 0).

    With ``ros``, the keys are its rmw_zenoh keys, the node and each subscription and
    publication declare their liveliness tokens, and every published sample carries
    rmw_zenoh's attachment: sequence number, the frame's time stamp, the publisher's GID."""
    import queue
    import signal

    from components import bus

    samples: queue.Queue = queue.Queue(maxsize=64)
    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    session = bus.open_session(listen=listen, connect=connect, config_file=zenoh_config)
    graph_tokens, gids, sequence = [], {}, {}
    if ros is not None:
        ros.warm_up()
        input_keys, output_keys = ros.input_keys(), ros.output_keys()
        tokens = ros.tokens(str(session.info.zid()))
        gids = {name: ros2.gid(tokens[name]) for name in ros.publications}
        sequence = dict.fromkeys(ros.publications, 0)
        graph_tokens = [session.liveliness().declare_token(t) for t in tokens.values()]
    subscribers = []
    for name, key in input_keys.items():

        def deliver(sample, name=name):
            try:
                samples.put_nowait((name, sample.payload.to_bytes()))
            except queue.Full:  # the model is slower than the camera: drop the oldest
                try:
                    samples.get_nowait()
                except queue.Empty:
                    pass
                samples.put_nowait((name, sample.payload.to_bytes()))

        subscribers.append(session.declare_subscriber(key, deliver))
    publishers = {name: session.declare_publisher(key) for name, key in output_keys.items()}
    listeners = []
    for key, publisher in zip(output_keys.values(), publishers.values(), strict=True):

        def on_matching(status, key=key) -> None:  # the operator sees whether anyone listens
            if status.matching:
                runner.log(f"{key}: a subscriber is listening")
            else:
                runner.log(f"{key}: no subscriber is listening any more")

        listeners.append(publisher.declare_matching_listener(on_matching))
    token = session.liveliness().declare_token(alive_key) if alive_key else None
    runner.log(
        f"free-running {runner.description.name}: stepping on {input_keys[runner.trigger]}, "
        f"publishing {', '.join(output_keys.values())}"
    )
    try:
        while not stop["now"]:
            try:
                name, payload = samples.get(timeout=0.2)
            except queue.Empty:
                continue
            for output, data in runner.on_sample(name, payload).items():
                publisher = publishers.get(output)
                if publisher is None:
                    continue
                if output in gids:
                    sequence[output] += 1
                    extra = ros2.attachment(sequence[output], runner.last_stamp, gids[output])
                    publisher.put(data, attachment=extra)
                else:
                    publisher.put(data)
    finally:
        runner.log(runner.summary())
        runner.terminate()
        if token is not None:
            token.undeclare()
        for graph_token in graph_tokens:
            graph_token.undeclare()
        for listener in listeners:
            listener.undeclare()
        for subscriber in subscribers:
            subscriber.undeclare()
        session.close()
    return 0


def parse_goal(text: str | None):
    """``X,Y`` [m] -> a world with that goal (the vision block's alpha), or None."""
    if not text:
        return None
    from components.world import Goal, World

    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--goal must be X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"--goal must be finite, got {text!r}")
    return World(goal=Goal((x, y)))
