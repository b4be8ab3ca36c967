"""Zenoh shared memory against plain TCP for the data plane's large samples, between two
processes on this machine.

Zenoh 1.x moves a put, query or reply larger than ``transport/shared_memory/
transport_optimization/message_size_threshold`` (3 kB by default) through a shared-memory
pool when both peers are on one host and shared memory is enabled (``transport/
shared_memory/enabled``, true by default): the bytes are copied once into the pool and the
peer maps them, instead of going through the TCP socket. This benchmark measures whether that
is faster here: a publisher process puts samples of the data plane's sizes (a 400 x 400
``mono16`` camera frame, 320 kB; its ``32FC1`` distance image, 640 kB; a 116 x 116 ``float32``
nearness map, 54 kB; a small tensor, 200 B) on a key, an echo process answers each with a
16-byte put, and the round trip is timed, with shared memory on and off on both sides (the
same loopback TCP link either way).

    python benchmarks/shared_memory.py   # last line: RESULT shm_over_tcp_round_trip=<ratio, 320 kB>
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from components.sdk import bus  # noqa: E402

SIZES = {"tensor 200 B": 200, "nearness 54 kB": 53_824, "frame 320 kB": 320_000,
         "distance 640 kB": 640_000}  # fmt: skip
ROUNDS = 300
WARMUP = 30


def config(listen: list[str], connect: list[str], shared_memory: bool) -> zenoh.Config:
    settings = bus.session_config(listen, connect)
    settings.insert_json5("transport/shared_memory/enabled", json.dumps(shared_memory))
    return settings


def echo(port: int, shared_memory: bool) -> None:
    """The echo process: answers every ``bench/ping`` sample with a small ``bench/pong``."""
    session = zenoh.open(config([], [f"tcp/127.0.0.1:{port}"], shared_memory))
    pong = session.declare_publisher("bench/pong", express=True)
    done = threading.Event()

    def on_ping(sample: zenoh.Sample) -> None:
        if len(sample.payload) == 1:
            done.set()
            return
        pong.put(b"0123456789abcdef")

    subscriber = session.declare_subscriber("bench/ping", on_ping)
    print("ready", flush=True)
    done.wait(120)
    subscriber.undeclare()
    session.close()


def measure(shared_memory: bool) -> dict[str, float]:
    """Median round trip [us] per payload size."""
    port = bus.free_loopback_port()
    session = zenoh.open(config([f"tcp/127.0.0.1:{port}"], [], shared_memory))
    child = subprocess.Popen(
        [sys.executable, __file__, "--echo", str(port), str(int(shared_memory))],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        arrived = threading.Semaphore(0)
        subscriber = session.declare_subscriber("bench/pong", lambda sample: arrived.release())
        ping = session.declare_publisher(
            "bench/ping", express=True, congestion_control=zenoh.CongestionControl.BLOCK
        )
        time.sleep(0.5)  # both declarations known to both sides
        medians = {}
        for name, size in SIZES.items():
            payload = os.urandom(size)
            times = []
            for k in range(ROUNDS + WARMUP):
                started = time.perf_counter()
                ping.put(payload)
                if not arrived.acquire(timeout=5.0):
                    raise RuntimeError(f"no echo for {name} (shared memory {shared_memory})")
                if k >= WARMUP:
                    times.append(time.perf_counter() - started)
            medians[name] = statistics.median(times) * 1e6
        ping.put(b"x")  # the echo process ends
        child.wait(timeout=10)
        subscriber.undeclare()
        ping.undeclare()
        return medians
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        session.close()


def main() -> None:
    tcp = measure(shared_memory=False)
    shm = measure(shared_memory=True)
    print(f"machine: {os.cpu_count()} cores; {ROUNDS} round trips per size, medians")
    print(f"{'payload':18s} {'TCP [us]':>10s} {'shared memory [us]':>20s} {'ratio':>7s}")
    for name in SIZES:
        print(f"{name:18s} {tcp[name]:10.0f} {shm[name]:20.0f} {shm[name] / tcp[name]:7.2f}")
    print(f"RESULT shm_over_tcp_round_trip={shm['frame 320 kB'] / tcp['frame 320 kB']:.2f}")


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--echo":
        echo(int(sys.argv[2]), bool(int(sys.argv[3])))
    else:
        main()
