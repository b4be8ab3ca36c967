"""Zenoh session configuration and key names shared by the runner and the orchestrator.

Isolation: every run has its own key prefix ``hector/<run_id>`` and its own loopback port. Zenoh
runs in peer mode with multicast scouting off; by default every endpoint is on 127.0.0.1, so
nothing listens beyond this machine. Spanning hosts is a matter of explicit ``--listen`` /
``--connect`` endpoints (or a zenoh router), not of code.

Keys (``<c>`` = component instance name, ``<v>`` = variable name)::

    hector/<run_id>/<c>/<v>           every output sample, as published by the component
    hector/<run_id>/<c>/_ctl/<op>     life-cycle queries: describe, setup, step, terminate
    hector/<run_id>/<c>/_alive        liveliness token of the component process
    hector/<run_id>/_orchestrator     liveliness token of the orchestrator
"""

from __future__ import annotations

import json
import re
import socket
import threading
import time
from collections.abc import Sequence

import zenoh

from components.sdk.samples import attachment_end, attachment_stamp, sample_ended, sample_timeout

CONTROL_OPS = ("describe", "setup", "step", "steps", "terminate")


def batch_step_op(t_ns: int) -> str:
    """What a reply to one step of a ``steps`` batch is signed for: the operation and the
    step's time, so that no reply of a batch can stand in for another one's."""
    return f"steps@{int(t_ns)}"


def run_prefix(run_id: str) -> str:
    return f"hector/{run_id}"


def output_key(run_id: str, component: str, variable: str) -> str:
    return f"hector/{run_id}/{component}/{variable}"


def output_component(run_id: str, key: str) -> str | None:
    """The component whose output ``key`` (:func:`output_key`) is; None for another key."""
    prefix = run_prefix(run_id) + "/"
    if not key.startswith(prefix):
        return None
    return key[len(prefix) :].split("/", 1)[0]


def token_answers(session, key: str, timeout_s: float) -> bool:
    """Whether a liveliness token of ``key`` answers a liveliness get within ``timeout_s``.
    The check behind every liveliness DELETE acted on: a DELETE can also come from an outside
    session that declared and dropped a token of the same key."""
    return bool(list(session.liveliness().get(key, timeout=timeout_s)))


def control_key(run_id: str, component: str, op: str) -> str:
    return f"hector/{run_id}/{component}/_ctl/{op}"


def alive_key(run_id: str, component: str) -> str:
    return f"hector/{run_id}/{component}/_alive"


def orchestrator_key(run_id: str) -> str:
    return f"hector/{run_id}/_orchestrator"


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def session_config(
    listen: Sequence[str] = ("tcp/127.0.0.1:0",),
    connect: Sequence[str] = (),
    config_file: str | None = None,
) -> zenoh.Config:
    """A peer-mode config with multicast scouting off and explicit endpoints only.

    ``config_file`` (a Zenoh JSON5 config, e.g. with ``transport/auth/usrpwd`` or the TLS
    certificates under ``transport/link/tls``) is read first; the mode, the endpoints and the
    scouting settings here are then set on top of it, so the run stays isolated and its
    processes find each other whatever the file says about those."""
    settings = {
        "mode": "peer",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        # large puts, queries and replies (> 3 kB) between processes on one host go through
        # a shared-memory pool instead of the socket: 0.57 x the round trip of a 320 kB
        # camera frame, 0.33 x at 640 kB (benchmarks/shared_memory.py); Zenoh's default,
        # made explicit; across hosts the link carries the bytes as before
        "transport/shared_memory/enabled": True,
    }
    config = read_zenoh_config(config_file) if config_file else zenoh.Config()
    for key, value in settings.items():
        config.insert_json5(key, json.dumps(value))
    return config


class ZenohConfigError(ValueError):
    """A ``--zenoh-config`` file that cannot be read or is not a valid Zenoh config."""


def read_zenoh_config(path: str) -> zenoh.Config:
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as error:  # zenoh raises ZError with the parser's (multi-line) message
        raise ZenohConfigError(
            f"{path}: not a usable Zenoh config ({_parser_message(error)})"
        ) from None


def _parser_message(error: BaseException) -> str:
    """Zenoh's config error as one line: where (line:column) and what, without the Rust
    source location it appends."""
    text = re.sub(r" at /\S+\.rs:\d+\.?$", "", str(error).strip())
    lines = [line.strip() for line in text.splitlines()]
    where = next((line[4:] for line in lines if line.startswith("--> ")), None)
    what = [line.lstrip("= ") for line in lines if line.startswith("=")] or [lines[-1]]
    message = "; ".join(what) if lines else type(error).__name__
    return f"line:column {where}: {message}" if where else message


def open_session(
    listen: Sequence[str] = ("tcp/127.0.0.1:0",),
    connect: Sequence[str] = (),
    config_file: str | None = None,
):
    return zenoh.open(session_config(listen, connect, config_file))


class EndpointError(ValueError):
    """A ``--listen`` / ``--connect`` endpoint Zenoh refuses; ``flag`` names the option."""

    def __init__(self, flag: str, message: str, fix: str):
        self.flag, self.fix = flag, fix
        super().__init__(message)


def _protocol(endpoint: str) -> str:
    return endpoint.split("/", 1)[0]


def probe_listen(listen: Sequence[str], config_file: str | None = None) -> None:
    """Open and close a session that listens on ``listen``: raise :class:`EndpointError`
    naming the endpoint where Zenoh cannot listen (a busy port, an unknown protocol, an
    address not on this machine), before anything of a run is started."""
    if not listen:
        return
    try:
        open_session(listen=listen, connect=(), config_file=config_file).close()
    except zenoh.ZError as error:
        text = _parser_message(error)
        culprit = next((e for e in listen if e in text), None)
        if culprit is None:
            culprit = next((e for e in listen if f" {_protocol(e)} protocol" in text), listen[0])
        if "Address already in use" in text:
            message, fix = f"{culprit} is in use", "pick a free port, or stop what holds it"
        elif "not supported" in text:
            message = f"{culprit}: Zenoh has no protocol {_protocol(culprit)!r}"
            fix = "use tcp/<host>:<port> (or tls/, udp/, quic/)"
        elif "Cannot assign requested address" in text:
            message, fix = f"{culprit}: not an address of this machine", "listen on one it has"
        else:
            message, fix = f"{culprit}: Zenoh cannot listen there ({text})", "check the endpoint"
        raise EndpointError("--listen", message, fix) from None


def unreachable(connect: Sequence[str], timeout_s: float, config_file: str | None = None):
    """The ``connect`` endpoints behind which no Zenoh peer answered within ``timeout_s``
    (each tried on its own probe session)."""
    missing = []
    for endpoint in connect:
        try:
            session = open_session(listen=(), connect=[endpoint], config_file=config_file)
        except zenoh.ZError:
            missing.append(endpoint)
            continue
        try:
            deadline = time.monotonic() + timeout_s
            while not list(session.info.peers_zid()) and not list(session.info.routers_zid()):
                if time.monotonic() > deadline:
                    missing.append(endpoint)
                    break
                time.sleep(0.05)
        finally:
            session.close()
    return missing


def keep_published(store, key: str, sample: zenoh.Sample) -> None:
    """A data-plane sample into ``store`` (a :class:`components.sdk.samples.SampleStore`): a
    published sample's bytes under its stamp, read from the attachment; an end notice (the
    producer's step failed) ends the key from its stamp; a sample with neither (the empty one
    :meth:`InputChannels.wake` puts) is not a run's output and is left out. The orchestrator's
    recorder subscriptions call it as their callback, a component's :class:`InputChannels`
    on the thread that empties the channel."""
    attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
    stamp = attachment_stamp(attachment)
    if stamp is not None:
        store.put(key, stamp, sample.payload.to_bytes())
        return
    ended = attachment_end(attachment)
    if ended is not None:
        store.end(key, ended, sample.payload.to_bytes().decode("utf-8", "replace"))


#: samples one key's channel holds; past it, Zenoh's network thread waits until the channel
#: has room (back-pressure: nothing is dropped, but the link from that producer stalls
#: meanwhile, for every key). A take empties its key's channel, and the watchdog empties
#: every channel no take is using every :data:`WAKE_PERIOD_S`, so a channel holds at most
#: what arrives in that time, or while its consumer waits for another key: 4096 is 0.4 s of
#: a 10 kHz output
INPUT_CHANNEL_CAPACITY = 4096
#: how often the watchdog empties the idle channels and looks at the blocked takes'
#: deadlines [s]
WAKE_PERIOD_S = 0.1


class InputChannels:
    """A consumer's subscriptions to its producers' output keys, read on the thread that
    steps it. Zenoh's network thread queues each sample in its key's channel without running
    Python; :meth:`take` moves the queued samples into ``store`` (a
    :class:`components.sdk.samples.SampleStore`, by :func:`keep_published`) when a step asks for
    a stamp, and waits in the channel itself (the GIL released) for one that has not come.
    A Python callback per sample would wake a thread of its own for every sample and then the
    waiting one: the single-cylinder loop in batches runs about 1.1 x faster without (the
    median of 12 alternating pairs on two cores; docs/performance.md, "Inputs read on the stepping
    thread").

    A watchdog thread, every :data:`WAKE_PERIOD_S`, empties the channels no take is using
    (a consumer that steps less often than its producer publishes, or waits for another key,
    never lets a channel fill) and wakes a blocked take whose deadline has passed. A take
    blocked in its channel is woken by an empty sample this session puts on the key for
    itself alone (:meth:`wake`; :func:`keep_published` leaves it out): at its deadline, and
    when the key ends from another thread (its producer gone,
    :meth:`components.sdk.samples.SampleStore.gone`). Each channel is read by one thread at a
    time (its lock)."""

    def __init__(self, session: zenoh.Session, store, capacity: int = INPUT_CHANNEL_CAPACITY):
        self.session = session
        self.store = store
        self.capacity = capacity
        self._channels: dict[str, zenoh.Subscriber] = {}
        self._locks: dict[str, threading.Lock] = {}  # key -> held while its channel is read
        self._waiting: dict[str, float] = {}  # key -> deadline of the take blocked on it
        self._closed = threading.Event()
        self._watchdog: threading.Thread | None = None

    def subscribe(self, key: str) -> zenoh.Subscriber:
        """Subscribe to ``key`` (the subscriber, for the caller to undeclare; the same one
        again for a key subscribed to before)."""
        if key in self._channels:
            return self._channels[key]
        subscriber = self.session.declare_subscriber(key, zenoh.handlers.FifoChannel(self.capacity))
        self._locks[key] = threading.Lock()
        self._channels[key] = subscriber
        if self._watchdog is None:
            self._watchdog = threading.Thread(
                target=self._watch, name="input-channels", daemon=True
            )
            self._watchdog.start()
        return subscriber

    def __contains__(self, key: str) -> bool:
        return key in self._channels

    def drain(self, key: str) -> None:
        """Move ``key``'s queued samples into the store."""
        with self._locks[key]:
            self._drain(key)

    def drain_all(self) -> None:
        for key in list(self._channels):
            self.drain(key)

    def _drain(self, key: str) -> None:  # with the key's lock held
        channel = self._channels[key]
        while (sample := channel.try_recv()) is not None:
            keep_published(self.store, key, sample)

    def take(self, key: str, stamp: int, timeout_s: float) -> bytes:
        """The bytes of ``key``'s sample at ``stamp`` [ns], waiting up to ``timeout_s`` for
        it; the key's older samples stay (``forget_older=False``: a consumer forgets them
        itself once a step has taken all its inputs). TimeoutError and
        :class:`components.sdk.samples.SampleEnded` as for the store's ``take``."""
        deadline = time.monotonic() + timeout_s
        channel = self._channels[key]
        with self._locks[key]:
            while True:
                self._drain(key)
                payload = self.store.poll(key, stamp, forget_older=False)
                if payload is not None:
                    return payload
                if time.monotonic() >= deadline:
                    raise sample_timeout(key, stamp, timeout_s)
                self._waiting[key] = deadline
                try:
                    sample = channel.recv()
                except zenoh.ZError:  # the session closed under the wait
                    raise sample_ended(key, stamp, "the bus session is closed") from None
                finally:
                    self._waiting.pop(key, None)
                keep_published(self.store, key, sample)

    def wake(self, key: str) -> None:
        """Wake a take blocked in ``key``'s channel (it looks at the store again)."""
        if key in self._channels and not self._closed.is_set():
            try:
                self.session.put(key, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)
            except zenoh.ZError:  # the session is closing: the take ends with it
                pass

    def _watch(self) -> None:
        while not self._closed.wait(WAKE_PERIOD_S):
            try:
                now = time.monotonic()
                for key, deadline in list(self._waiting.items()):
                    if now >= deadline:
                        self.wake(key)
                for key, lock in list(self._locks.items()):
                    if lock.acquire(blocking=False):  # not being read: empty it
                        try:
                            if key in self._channels:
                                self._drain(key)
                        finally:
                            lock.release()
            except zenoh.ZError:  # the session closed: nothing more will come
                return

    def close(self) -> None:
        """Stop the watchdog (the subscribers are the caller's to undeclare)."""
        self._closed.set()
        if self._watchdog is not None and self._watchdog is not threading.current_thread():
            self._watchdog.join(timeout=2 * WAKE_PERIOD_S + 1.0)
        self._channels.clear()
        self._locks.clear()
