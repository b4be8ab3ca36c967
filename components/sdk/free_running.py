"""Free-running mode: a component stepped by the samples that arrive, with no orchestrator.

This is how the vision block runs against a real robot: ``hector component vision
--free-running --camera-key KEY --pose-key KEY --command-key KEY [--connect ENDPOINT]``
subscribes to the robot's camera frames (``foxglove.RawImage``) and body poses
(``foxglove.PoseInFrame``) and publishes the walking command (``hector.Tensor``), all in the
project's wire encoding (``components/sdk/wire/hector.proto``). With ``--encoding ros2`` it speaks
ROS 2 instead (``sensor_msgs/msg/Image``, ``geometry_msgs/msg/PoseStamped``,
``geometry_msgs/msg/Twist`` in CDR on ``rmw_zenoh``'s key expressions, with its attachments and
graph tokens: :mod:`components.sdk.ros2`, docs/protocol.md "On a ROS 2 robot").

:class:`FreeRunner` is the transport-free core. It steps the component once per accepted
*trigger* sample (the camera frame), with ``t`` = the frame's own time stamp and ``dt`` = the
time since the previous accepted frame (the EMD time constants are in seconds: a frame 70 ms
after the last one is a 70 ms step); the other inputs hold their latest sample (zero-order
hold).

**The period.** With ``period_ns`` given (``--period``) it is fixed, and accepted intervals off
it by more than 10 % are reported once, then counted. Without it the runner measures the
camera: the median interval of the first second of accepted frames becomes the period (logged;
before that the component's own period stands), and a lasting change later (the median of the
last intervals, a second's worth at the period in force, more than 10 % off) is logged once and
followed. A component with a
``set_period(period_ns)`` method (the vision block: its frame counts in seconds) is told each
period.

**Sessions.** A new robot session starts when the trigger's samples come from a new publisher
(the GID of their rmw_zenoh attachment changes) or a frame's stamp jumps back by more than
``session_reset_ns`` (a restarted robot with its clock reset): the component is set up afresh,
the stamp rule and the period measurement start over (logged once, then counted).

What it does with each kind of bad input (each counted, and each reason logged once):

* **queue full** (the component is slower than the samples arrive; :class:`SampleQueue`): the
  oldest waiting sample is dropped;
* **duplicate** frame (same stamp as the last accepted one): dropped;
* **out-of-order** frame (older than the last accepted one, by at most ``session_reset_ns``):
  dropped;
* **lost** samples: gaps in the sequence numbers of a publisher's rmw_zenoh attachments
  (samples the robot sent that never arrived);
* **late** frame / **dropped** frames (more than 1.5 periods after the last one): stepped with
  the real, longer ``dt`` (the filters stay exact); counted as a gap;
* **malformed** sample (not the expected message, wrong dtype, shape or image size, a float
  image for an integer port, not finite): dropped; for a hold input the previous value stays;
  each distinct reason is logged once;
* a frame before any **pose** has arrived: stepped with the input's start value.

An image sample in a narrower unsigned dtype than the port's (a ``mono8`` frame for the vision
block's uint16 port) is passed in its own dtype: the component tells 8-bit from 16-bit counts
by it.

Nothing of this kind ends the process; only SIGINT/SIGTERM do.
"""

from __future__ import annotations

import math
import queue
import re
import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from components.sdk import ros2, wire
from components.sdk.protocol import Component, Variable, coerce, host_parameters

#: a frame later than this many nominal periods after the previous one is counted as a gap
GAP_PERIODS = 1.5


@dataclass(frozen=True)
class Codec:
    """How samples are written on the wire: ``decode(variable, payload) -> (array, stamp
    [ns])`` (ValueError if malformed) and ``encode(variable, value, stamp) -> bytes``."""

    name: str
    decode: Callable[[Variable, bytes], tuple[np.ndarray, int]]
    encode: Callable[[Variable, Any, int], bytes]


#: the project's protobuf messages (components/sdk/wire)
PROTOBUF = Codec(
    "protobuf", lambda variable, payload: wire.decode_with_time(variable.kind, payload), wire.encode
)
#: ROS 2 messages in CDR (components/sdk/ros2)
ROS2 = Codec("ros2", ros2.decode, ros2.encode)
CODECS = {codec.name: codec for codec in (PROTOBUF, ROS2)}


#: a lasting change of the camera's interval: the recent median off the period by this fraction
PERIOD_TOLERANCE = 0.10
#: how long the runner measures the camera before taking its period [ns]
MEASURE_NS = 1_000_000_000
#: default stamp jump backwards that starts a new robot session [ns]
SESSION_RESET_NS = 1_000_000_000


@dataclass
class Counters:
    """How many samples of each kind the runner has seen."""

    frames: int = 0  # trigger samples received
    steps: int = 0  # steps made (= commands published)
    duplicate: int = 0
    out_of_order: int = 0
    malformed: int = 0
    queue_full: int = 0  # samples dropped before the runner saw them (SampleQueue)
    lost: int = 0  # samples missing from the robot's sequence numbers
    gaps: int = 0  # accepted frames after a gap (late or dropped frames)
    off_period: int = 0  # with a fixed period: intervals off it by more than 10 %
    sessions: int = 1  # robot sessions seen (a restart or a new publisher starts one)
    before_hold_inputs: int = 0  # steps made before every hold input had a sample
    logged: set[str] = field(default_factory=set)


def _reason(error: Exception) -> str:
    """An error's kind: its text with the numbers left out (one log line per kind)."""
    return re.sub(r"\d+(\.\d+)?", "#", str(error))


def _median(values) -> int:
    return int(np.median(np.fromiter(values, np.int64)))


class FreeRunner:
    """Steps ``component_class`` on every accepted sample of input ``trigger``.

    ``on_sample(input_name, payload, attachment)`` takes one wire payload (and its rmw_zenoh
    attachment, if any) and returns the encoded outputs of the step it caused, ``{output name:
    payload}`` (empty if the sample was dropped or only held); ``log(line)`` is called once per
    kind of problem. ``period_ns`` fixes the period (None: measured from the frames' stamps);
    ``session_reset_ns`` is the stamp jump backwards that starts a new robot session.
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
        session_reset_ns: int = SESSION_RESET_NS,
    ):
        self.description, self.parameters = host_parameters(component_class, parameters)
        if trigger not in self.description.inputs:
            raise ValueError(
                f"trigger {trigger!r} is not an input of {self.description.name} "
                f"(inputs: {', '.join(self.description.inputs)})"
            )
        self.trigger = trigger
        unknown = sorted(set(outputs or []) - set(self.description.outputs))
        if unknown:
            raise ValueError(f"{self.description.name} has no outputs {unknown}")
        if period_ns is not None and period_ns <= 0:
            raise ValueError(f"the period must be > 0, got {period_ns} ns")
        if session_reset_ns <= 0:
            raise ValueError(f"the session reset must be > 0, got {session_reset_ns} ns")
        #: the outputs encoded after each step (None: all)
        self.outputs = list(outputs) if outputs is not None else list(self.description.outputs)
        self.fixed_period = period_ns is not None
        self.period_ns = int(period_ns or self.description.period_ns)
        self.session_reset_ns = int(session_reset_ns)
        self.log = log
        self.codec = codec
        self.component_class, self.seed, self.world = component_class, seed, world
        self.held: dict[str, np.ndarray] = {}
        for name, variable in self.description.inputs.items():
            start = variable.start_array()
            if start is not None and name != trigger:
                self.held[name] = start
        self.have_sample: set[str] = set()
        self.counters = Counters()
        #: the last sequence number of each (input, publisher GID)
        self._sequence: dict[tuple[str, bytes], int] = {}
        self._lock = threading.Lock()  # counters written by the transport's threads
        self._start_session()

    def _start_session(self) -> None:
        """A fresh component, stamp rule and period measurement (a new robot session)."""
        self.component = self.component_class()
        self.component.setup(self.parameters, self.seed, 0, self.world)
        self.last_stamp: int | None = None
        self.first_stamp: int | None = None
        self.publisher: bytes | None = None  # the trigger's GID, where attachments carry one
        self.measured = self.fixed_period  # the period known (fixed, or measured)
        self._intervals: deque[int] = deque()
        self._tell_period()

    def _tell_period(self) -> None:
        set_period = getattr(self.component, "set_period", None)
        if set_period is not None:
            set_period(self.period_ns)

    def _once(self, kind: str, line: str) -> None:
        if kind not in self.counters.logged:
            self.counters.logged.add(kind)
            self.log(f"{line} (further ones are counted, not logged)")

    def count_queue_full(self, name: str) -> None:
        """One sample of input ``name`` dropped from a full queue (any thread)."""
        with self._lock:
            self.counters.queue_full += 1
        self._once(
            "queue full",
            f"dropped the oldest waiting sample ({name}): the queue is full, "
            f"{self.description.name} is slower than its inputs arrive",
        )

    def _decode(self, name: str, payload: bytes) -> tuple[np.ndarray, int] | None:
        variable = self.description.inputs[name]
        try:
            array, stamp = self.codec.decode(variable, payload)
            array = self._checked(variable, np.asarray(array))
            if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
                raise ValueError("not finite")
        except Exception as error:  # any decode failure is the same kind: malformed
            self.counters.malformed += 1
            self._once(
                f"malformed {name}: {_reason(error)}", f"dropped a malformed {name} sample: {error}"
            )
            return None
        return array, stamp

    @staticmethod
    def _checked(variable: Variable, array: np.ndarray) -> np.ndarray:
        """``array`` as the port takes it; an image keeps a narrower unsigned dtype."""
        if variable.kind == "image":
            port = np.dtype(variable.dtype)
            if port.kind in "iu" and array.dtype.kind == "f":
                raise ValueError(
                    f"a float ({array.dtype}) image for an integer ({port}) input: float "
                    "encodings are not taken (mono8, mono16 or a colour encoding)"
                )
            if array.dtype.kind == "u" == port.kind and array.dtype.itemsize < port.itemsize:
                return coerce(array, array.dtype.name, variable.shape, variable.name)
        return coerce(array, variable.dtype, variable.shape, variable.name)

    def _count_sequence(self, name: str, attachment: bytes | None) -> bytes | None:
        """Count the samples missing from the publisher's sequence; its GID (None without an
        rmw_zenoh attachment)."""
        if not attachment:
            return None
        try:
            sequence, _, gid = ros2.parse_attachment(attachment)
        except ValueError:
            return None
        last = self._sequence.get((name, gid))
        if last is not None and sequence > last + 1:
            self.counters.lost += sequence - last - 1
            self._once(
                f"lost {name}",
                f"{sequence - last - 1} {name} samples missing from the robot's sequence "
                f"(after {last}, got {sequence}): lost before they reached the block",
            )
        if last is None or sequence > last:
            self._sequence[(name, gid)] = sequence
        return gid

    def _new_session(self, why: str) -> None:
        self.counters.sessions += 1
        self._once("session", f"a new robot session ({why}): the controller starts afresh")
        if not self.fixed_period:
            self.period_ns = int(self.description.period_ns)
        self._start_session()

    def _follow_period(self, name: str, stamp: int, dt_ns: int) -> None:
        """Measure the camera's period, or check the intervals against the fixed one."""
        if self.fixed_period:
            if abs(dt_ns - self.period_ns) > PERIOD_TOLERANCE * self.period_ns:
                self.counters.off_period += 1
                self._once(
                    "off period",
                    f"{name} frame {dt_ns / 1e6:.1f} ms after the last one, more than 10 % off "
                    f"the fixed period {self.period_ns / 1e6:.1f} ms",
                )
            return
        self._intervals.append(dt_ns)
        if not self.measured:
            if stamp - self.first_stamp >= MEASURE_NS:
                self.period_ns = _median(self._intervals)
                self.measured = True
                self.log(
                    f"camera period {self.period_ns / 1e6:.3f} ms ({1e9 / self.period_ns:.2f} "
                    f"Hz): the median of the first {len(self._intervals)} intervals"
                )
                self._intervals = deque(maxlen=max(3, round(MEASURE_NS / self.period_ns)))
                self._tell_period()
            return
        if len(self._intervals) == self._intervals.maxlen:
            recent = _median(self._intervals)
            if abs(recent - self.period_ns) > PERIOD_TOLERANCE * self.period_ns:
                self._once(
                    "period change",
                    f"camera period changed from {self.period_ns / 1e6:.3f} ms to "
                    f"{recent / 1e6:.3f} ms (median of the last second): following it",
                )
                self.period_ns = recent
                self._intervals = deque(maxlen=max(3, round(MEASURE_NS / self.period_ns)))
                self._tell_period()

    def on_sample(self, name: str, payload: bytes, attachment: bytes | None = None):
        if name not in self.description.inputs:
            raise KeyError(f"{name!r} is not an input of {self.description.name}")
        if name == self.trigger:
            self.counters.frames += 1
        gid = self._count_sequence(name, attachment)
        decoded = self._decode(name, payload)
        if decoded is None:
            return {}
        array, stamp = decoded
        if name != self.trigger:
            self.held[name] = array
            self.have_sample.add(name)
            return {}
        if gid is not None and self.publisher is not None and gid != self.publisher:
            self._new_session(f"a new publisher of {name}, GID {gid.hex()[:8]}...")
        elif self.last_stamp is not None and self.last_stamp - stamp > self.session_reset_ns:
            jump = (self.last_stamp - stamp) / 1e9
            self._new_session(f"{name} stamps jumped back {jump:.3f} s")
        if gid is not None:
            self.publisher = gid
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
        if self.last_stamp is None:
            dt_ns = self.period_ns
            self.first_stamp = stamp
        else:
            dt_ns = stamp - self.last_stamp
            # late against the period, or before it is measured against the intervals so far
            reference = self.period_ns if self.measured else _median(self._intervals or [dt_ns])
            if dt_ns > GAP_PERIODS * reference:
                self.counters.gaps += 1
                self._once(
                    "gap",
                    f"{name} frame {dt_ns / 1e6:.0f} ms after the last one (period "
                    f"{reference / 1e6:.0f} ms): stepped with the real interval",
                )
            self._follow_period(name, stamp, dt_ns)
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
        period = "fixed" if self.fixed_period else "measured" if self.measured else "nominal"
        return (
            f"{c.frames} frames, {c.steps} steps; dropped: {c.duplicate} duplicate, "
            f"{c.out_of_order} out of order, {c.malformed} malformed, {c.queue_full} queue full; "
            f"{c.lost} lost on the way (sequence gaps); {c.gaps} after a gap; "
            f"{c.off_period} off the period; {c.sessions} robot sessions; "
            f"period {self.period_ns / 1e6:.3f} ms ({period})"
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


class SampleQueue:
    """The bounded hand-over from the transport's threads to the stepping thread: ``put`` never
    blocks; when ``maxsize`` samples wait, the oldest is dropped and ``on_drop(its input
    name)`` called (the newest frame is the one worth stepping)."""

    def __init__(self, maxsize: int, on_drop: Callable[[str], None]):
        self._queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self._on_drop = on_drop
        self._lock = threading.Lock()  # one put at a time: drop-and-put stays one step

    def put(self, item: tuple) -> None:
        with self._lock:
            try:
                self._queue.put_nowait(item)
                return
            except queue.Full:
                pass
            try:
                dropped = self._queue.get_nowait()
            except queue.Empty:  # the stepping thread took one meanwhile
                dropped = None
            self._queue.put_nowait(item)
        if dropped is not None:
            self._on_drop(dropped[0])

    def get(self, timeout: float) -> tuple:
        """The oldest waiting sample; ``queue.Empty`` after ``timeout`` [s]."""
        return self._queue.get(timeout=timeout)


#: Zenoh settings of the free-running block's session. Shared memory off: a peer with it on
#: (Zenoh's default) hands each new session's 16 MiB transport pool to the block, which keeps
#: it mapped after that session has left, ~16 MB of resident memory per robot session
#: (benchmarks/session_memory.py); over TCP nothing is kept.
BLOCK_ZENOH_SETTINGS = {"transport/shared_memory/enabled": "false"}


def serve_free_running(
    runner: FreeRunner,
    input_keys: Mapping[str, str],
    output_keys: Mapping[str, str],
    connect: list[str],
    listen: list[str],
    alive_key: str | None = None,
    zenoh_config: str | None = None,
    ros: RosGraph | None = None,
    status_s: float = 10.0,
    queue_size: int = 64,
    start_lines: tuple[str, ...] = (),
    shared_memory: bool = False,
) -> int:
    """Subscribe to ``input_keys`` (input name -> key expression), step ``runner`` on the
    trigger, publish the ``output_keys`` outputs; until SIGINT / SIGTERM (exit 0).

    With ``ros``, the keys are its rmw_zenoh keys, the node and each subscription and
    publication declare their liveliness tokens, and every published sample carries
    rmw_zenoh's attachment: sequence number, the frame's time stamp, the publisher's GID.
    ``start_lines`` are logged with the start line; every ``status_s`` seconds (wall clock)
    in which something arrived, a status line gives the counters (as the exit line does).
    ``shared_memory`` keeps Zenoh's shared memory on (see :data:`BLOCK_ZENOH_SETTINGS`)."""
    import signal
    import time

    import zenoh

    from components.sdk import bus

    samples = SampleQueue(queue_size, runner.count_queue_full)
    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    config = bus.session_config(listen, connect, zenoh_config)
    for key, value in ({} if shared_memory else BLOCK_ZENOH_SETTINGS).items():
        config.insert_json5(key, value)
    session = zenoh.open(config)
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
            extra = sample.attachment
            samples.put((name, sample.payload.to_bytes(), extra and extra.to_bytes()))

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
    for line in start_lines:
        runner.log(line)
    next_status, seen = time.monotonic() + status_s, runner.counters.frames
    try:
        while not stop["now"]:
            if time.monotonic() >= next_status:
                next_status = time.monotonic() + status_s
                if runner.counters.frames != seen:
                    seen = runner.counters.frames
                    runner.log(f"status: {runner.summary()}")
            try:
                name, payload, extra = samples.get(timeout=min(0.2, status_s))
            except queue.Empty:
                continue
            for output, data in runner.on_sample(name, payload, extra).items():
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
