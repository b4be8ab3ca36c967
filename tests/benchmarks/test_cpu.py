"""The benchmarks' per-thread CPU accounting (benchmarks/cpu.py) puts each thread's time under
the kind it is: the interpreter's threads as Python, Zenoh's runtimes as Zenoh."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks.cpu import process_cpu_seconds, thread_cpu_seconds  # noqa: E402
from components import bus  # noqa: E402


def busy(seconds: float) -> None:
    until = time.thread_time() + seconds
    while time.thread_time() < until:
        pass


def test_python_work_counts_as_python_and_the_kinds_add_up_to_the_process():
    before = thread_cpu_seconds(os.getpid())
    busy(0.3)
    after = thread_cpu_seconds(os.getpid())
    assert after["python"] - before.get("python", 0.0) >= 0.25
    assert after.get("zenoh", 0.0) - before.get("zenoh", 0.0) < 0.05
    # the kinds split the process's own figure (threads that ended are the difference)
    assert sum(after.values()) <= process_cpu_seconds(os.getpid()) + 0.05


def test_zenoh_runtime_threads_count_as_zenoh():
    session = bus.open_session(listen=[f"tcp/127.0.0.1:{bus.free_loopback_port()}"])
    try:
        kinds = thread_cpu_seconds(os.getpid())
        assert "zenoh" in kinds  # its runtime threads (app-0, net-0, acc-0, ...) are there
        names = {(task / "comm").read_text().strip() for task in Path("/proc/self/task").iterdir()}
        assert {"app-0", "net-0"} <= names
    finally:
        session.close()
