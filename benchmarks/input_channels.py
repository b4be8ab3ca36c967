"""How a component takes its inputs from the bus: Zenoh FIFO channels read on the stepping
thread (``components.sdk.bus.InputChannels``, what the runner does) against a Python callback per
subscription that fills a ``SampleStore`` the stepping thread waits on (what it did before).

Two processes play a producer-consumer ping-pong the way two components exchange samples in a
batch (dynamics' joint angles, walknet's targets): each publishes its sample at stamp k (a
200 B payload, stamped in the attachment) and then takes the other's sample at stamp k from
its subscription. The round trip and each side's CPU time per round trip are measured for
both ways of taking, in rounds ordered A B B A A B ... (the VM's speed drifts).

    python benchmarks/input_channels.py  # last line: RESULT input_channels_over_callback_round_trip=<ratio>
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from components.sdk import bus  # noqa: E402
from components.sdk.samples import SampleStore, stamp_attachment  # noqa: E402

MODES = ("callback", "channels")
ROUNDS = 5  # per mode
TRIPS = 2000  # round trips per round
WARMUP = 200
PAYLOAD = bytes(200)
TIMEOUT_S = 10.0


def cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


class Taker:
    """Takes stamped samples of one key, by ``mode``."""

    def __init__(self, session: zenoh.Session, key: str, mode: str):
        self.store = SampleStore()
        self.key = key
        if mode == "channels":
            self.channels = bus.InputChannels(session, self.store)
            self.subscriber = self.channels.subscribe(key)
        else:
            self.channels = None
            self.subscriber = session.declare_subscriber(
                key, lambda sample: bus.keep_published(self.store, key, sample)
            )

    def take(self, stamp: int, timeout_s: float = TIMEOUT_S) -> bytes:
        if self.channels is not None:
            return self.channels.take(self.key, stamp, timeout_s)
        return self.store.take(self.key, stamp, timeout_s, forget_older=False)

    def forget_before(self, stamp: int) -> None:  # the take emptied the channel up to stamp
        self.store.forget_before(self.key, stamp)

    def close(self) -> None:
        if self.channels is not None:
            self.channels.close()
        self.subscriber.undeclare()


def play(session: zenoh.Session, mode: str, out_key: str, in_key: str, first: bool):
    """``TRIPS + WARMUP`` round trips; (wall s, CPU s) of the last ``TRIPS``. Stamp 0 is the
    handshake: each side publishes it until it has the other's (the subscriptions are then
    known on both sides)."""
    publisher = session.declare_publisher(out_key, congestion_control=zenoh.CongestionControl.BLOCK)
    taker = Taker(session, in_key, mode)
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        publisher.put(PAYLOAD, attachment=stamp_attachment(0))
        try:
            taker.take(0, timeout_s=0.05)
            break
        except TimeoutError:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no handshake from the other process ({mode})") from None
    publisher.put(PAYLOAD, attachment=stamp_attachment(0))  # the other side may need one more
    started = cpu = 0.0
    for stamp in range(1, TRIPS + WARMUP + 1):
        if stamp == WARMUP + 1:
            started, cpu = time.perf_counter(), cpu_seconds()
        if first:
            publisher.put(PAYLOAD, attachment=stamp_attachment(stamp))
            taker.take(stamp)
        else:
            taker.take(stamp)
            publisher.put(PAYLOAD, attachment=stamp_attachment(stamp))
        taker.forget_before(stamp)
    wall, cpu = time.perf_counter() - started, cpu_seconds() - cpu
    taker.close()
    publisher.undeclare()
    return wall, cpu


def answer(port: int) -> None:
    """The second process: plays every round the first one names on its stdin."""
    session = bus.open_session(listen=[], connect=[f"tcp/127.0.0.1:{port}"])
    try:
        print("ready", flush=True)
        for line in sys.stdin:
            mode, round_index = line.split()
            _, cpu = play(session, mode, f"bench/b/{round_index}", f"bench/a/{round_index}", False)
            print(f"{cpu}", flush=True)
    finally:
        session.close()


def main() -> None:
    port = bus.free_loopback_port()
    session = bus.open_session(listen=[f"tcp/127.0.0.1:{port}"])
    child = subprocess.Popen(
        [sys.executable, __file__, "--answer", str(port)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    results: dict[str, list[tuple[float, float, float]]] = {mode: [] for mode in MODES}
    try:
        assert child.stdin is not None and child.stdout is not None
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("the second process did not start")
        for index in range(ROUNDS * len(MODES)):
            mode = MODES[(index + index // 2) % 2]  # A B B A A B ...: drift cancels
            child.stdin.write(f"{mode} {index}\n")
            child.stdin.flush()
            wall, cpu = play(session, mode, f"bench/a/{index}", f"bench/b/{index}", True)
            other_cpu = float(child.stdout.readline())
            results[mode].append((wall / TRIPS, cpu / TRIPS, other_cpu / TRIPS))
        child.stdin.close()
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        session.close()
    print(
        f"machine: {os.cpu_count()} cores; {TRIPS} round trips of a {len(PAYLOAD)} B stamped "
        f"sample per round, {ROUNDS} rounds per mode, A B B A ..."
    )
    medians = {}
    for mode in MODES:
        trips = results[mode]
        medians[mode] = statistics.median(t[0] for t in trips) * 1e6
        rounds = " / ".join(f"{t[0] * 1e6:.0f}" for t in trips)
        cpu = statistics.median(t[1] for t in trips) * 1e6
        other = statistics.median(t[2] for t in trips) * 1e6
        print(
            f"{mode:9s} round trip {rounds} us (median {medians[mode]:.0f}); CPU per round "
            f"trip, medians: first process {cpu:.0f} us, second {other:.0f} us"
        )
    ratio = medians["channels"] / medians["callback"]
    print(f"RESULT input_channels_over_callback_round_trip={ratio:.2f}")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--answer":
        answer(int(sys.argv[2]))
    else:
        main()
