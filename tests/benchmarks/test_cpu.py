"""The benchmarks' per-thread CPU accounting (benchmarks/cpu.py) puts each thread's time under
the kind it is: the interpreter's threads as Python, Zenoh's runtimes as Zenoh."""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks.cpu import process_cpu_seconds, thread_cpu_seconds, thread_kind  # noqa: E402
from components.sdk import bus  # noqa: E402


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


def test_thread_names_give_their_kinds():
    for name in ("rx-0", "tx-1", "net-0", "acc-0", "app-0", "rx-12"):
        assert thread_kind(name) == "zenoh", name
    for name in ("llvmpipe-0", "llvmpipe-15"):
        assert thread_kind(name) == "llvmpipe", name
    assert thread_kind("mcap-writer") == "recorder"
    for name in ("python", "python3.11", "ThreadPoolExecutor-0_0", "tx", "prefix-rx-0"):
        assert thread_kind(name) == "python", name


def test_the_recorders_writer_thread_counts_as_recorder(tmp_path):
    """The MCAP writer names itself in the OS, so its compression is not counted as the
    process's Python."""
    import numpy as np

    from components.sdk.protocol import Causality, ComponentDescription, Variable
    from components.sdk.samples import Sample
    from orchestrator.recording.mcap_file import Recorder

    field = Variable("field", Causality.OUTPUT, dtype="float32", shape=(512, 512))
    rng = np.random.default_rng(0)
    recorder = Recorder(tmp_path / "r.mcap", {"c": ComponentDescription("c", (field,), 10**7)})
    try:
        for i in range(40):  # 42 MB of noise: ten 4 MB chunks to encode and compress
            array = rng.normal(size=(512, 512)).astype(np.float32)
            recorder.write("c", "field", Sample(field, i, array=array), i, i)
        names = {(task / "comm").read_text().strip() for task in Path("/proc/self/task").iterdir()}
        assert "mcap-writer" in names
        deadline = time.monotonic() + 20.0  # the writer works through the queue meanwhile
        while thread_cpu_seconds(os.getpid()).get("recorder", 0.0) < 0.05:
            assert time.monotonic() < deadline, thread_cpu_seconds(os.getpid())
            time.sleep(0.02)
    finally:
        recorder.close()


def test_a_zenoh_sessions_runtime_threads_count_as_zenoh():
    """Zenoh's runtimes are process-wide and number their threads with one counter each, so
    which numbers are alive depends on what ran before (a pool thread that idled out leaves a
    gap, e.g. net-1 without net-0): the test looks for each runtime's prefix, not a number."""

    def names() -> set[str]:
        return {(task / "comm").read_text().strip() for task in Path("/proc/self/task").iterdir()}

    def runtime_threads() -> list[str]:
        return [name for name in names() if re.fullmatch(r"(app|net)-\d+", name)]

    def runtimes_seen() -> set[str]:
        return {name.split("-")[0] for name in runtime_threads()}

    session = bus.open_session(listen=[f"tcp/127.0.0.1:{bus.free_loopback_port()}"])
    try:
        # the runtime threads take their names when they first run: wait for them (bounded)
        deadline = time.monotonic() + 10.0
        while runtimes_seen() != {"app", "net"} and time.monotonic() < deadline:
            time.sleep(0.05)
        assert runtimes_seen() == {"app", "net"}, sorted(names())
        # every thread of the session's runtimes is counted as zenoh
        assert all(thread_kind(n) == "zenoh" for n in runtime_threads()), sorted(names())
        assert "zenoh" in thread_cpu_seconds(os.getpid())
    finally:
        session.close()
