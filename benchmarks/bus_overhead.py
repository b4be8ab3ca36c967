"""Bus overhead of the lockstep orchestrator.

N null components (each its own process, one scalar output) step in lockstep for K steps; the
per-step overhead per component is the stepping loop's wall time / (K * N). For comparison, the
same run measures a bare Zenoh query round trip (Python, empty payload) to a child process,
and the same loop with ``BATCH_TICKS`` ticks per query (``--batch-ticks``).

    python benchmarks/bus_overhead.py        # last line: RESULT lockstep_tick_over_round_trip=...
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.cpu import thread_cpu_seconds  # noqa: E402
from components.sdk import bus  # noqa: E402
from orchestrator.engine.bus import Orchestrator  # noqa: E402
from orchestrator.scenario import parse_scenario  # noqa: E402
from orchestrator.scenario.graph import check  # noqa: E402

N_COMPONENTS = 4
K_STEPS = 2000
ROUND_TRIPS = 2000
BATCH_TICKS = 8

ECHO_SERVER = """
import sys, zenoh, threading
from components.sdk import bus
session = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[sys.argv[1]])
def reply(query):
    query.reply(query.key_expr, b"")
q = session.declare_queryable("bench/echo", reply)
token = session.liveliness().declare_token("bench/echo_alive")
sys.stdin.read()
q.undeclare()
token.undeclare()
session.close()
"""


def bare_round_trip_us() -> float:
    port = bus.free_loopback_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    session = bus.open_session(listen=[endpoint])
    root = str(Path(__file__).resolve().parent.parent)
    child = subprocess.Popen(
        [sys.executable, "-c", ECHO_SERVER, endpoint],
        stdin=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": root},
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 20
        while not list(session.liveliness().get("bench/echo_alive", timeout=1.0)):
            if time.monotonic() > deadline:
                raise RuntimeError("echo server did not come up")
        for _ in range(200):  # warm-up
            list(session.get("bench/echo", timeout=2.0))
        samples = []
        for _ in range(ROUND_TRIPS):
            start = time.perf_counter()
            replies = list(session.get("bench/echo", timeout=2.0))
            samples.append(time.perf_counter() - start)
            assert replies
        return statistics.median(samples) * 1e6
    finally:
        child.stdin.close()
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, 9)
            child.wait()
        session.close()


def lockstep_us_per_component_step(
    batch_ticks: int = 1,
) -> tuple[float, float, dict[str, dict[str, float]]]:
    """(wall us per component step, wall us per tick, CPU us per tick of each process by
    thread kind: the orchestrator's and the components' Python and Zenoh threads)."""
    scenario = parse_scenario(
        {
            "base_step": 0.01,
            "stop_time": K_STEPS * 0.01,
            "components": {f"n{i}": {"component": "null"} for i in range(N_COMPONENTS)},
        }
    )
    plan = check(scenario)
    with tempfile.TemporaryDirectory() as out:
        orchestrator = Orchestrator(plan, out, record=False, batch_ticks=batch_ticks)
        try:
            orchestrator.start()
            for t in range(50):  # warm-up ticks before the measured loop
                orchestrator.step_tick(-(50 - t) * 10_000_000)
            pids = {n: p.pid for n, p in orchestrator.processes.items()}
            pids["orchestrator"] = os.getpid()
            before = {n: thread_cpu_seconds(pid) for n, pid in pids.items()}
            start = time.perf_counter()
            orchestrator.run_loop(lambda t: None)
            elapsed = time.perf_counter() - start
            cpu = {}
            for n, pid in pids.items():
                after = thread_cpu_seconds(pid)
                cpu[n] = {k: (v - before[n].get(k, 0.0)) / K_STEPS * 1e6 for k, v in after.items()}
        finally:
            orchestrator.shutdown()
    per_tick = elapsed / K_STEPS * 1e6
    return per_tick / N_COMPONENTS, per_tick, cpu


def cpu_line(cpu: dict[str, dict[str, float]]) -> str:
    """CPU us per tick: the orchestrator's and the mean component's, Python and Zenoh threads."""
    components = [kinds for name, kinds in cpu.items() if name != "orchestrator"]

    def split(kinds_list) -> str:
        python = sum(k.get("python", 0.0) for k in kinds_list) / len(kinds_list)
        zenoh = sum(k.get("zenoh", 0.0) for k in kinds_list) / len(kinds_list)
        return f"{python + zenoh:.0f} (Python {python:.0f}, Zenoh's threads {zenoh:.0f})"

    total = sum(sum(kinds.values()) for kinds in cpu.values())
    return (
        f"CPU us per tick: {total:.0f} in all = orchestrator {split([cpu['orchestrator']])}"
        f" + {len(components)} x component {split(components)}"
    )


def main() -> None:
    round_trip = bare_round_trip_us()
    per_component, per_tick, cpu = lockstep_us_per_component_step()
    _, per_tick_batched, cpu_batched = lockstep_us_per_component_step(BATCH_TICKS)
    print(f"machine: {os.cpu_count()} cores; {N_COMPONENTS} null components x {K_STEPS} steps")
    print(f"bare zenoh query round trip (median): {round_trip:.1f} us")
    print(f"lockstep tick (all {N_COMPONENTS} components, parallel): {per_tick:.1f} us")
    print(
        f"per component step: {per_component:.1f} us = {per_component / round_trip:.2f} x bare round trip"
    )
    print(
        f"lockstep tick = {per_tick / round_trip:.2f} x bare round trip "
        "(1 = the parallel steps cost one round trip)"
    )
    print(f"  {cpu_line(cpu)}")
    print(
        f"lockstep tick in batches of {BATCH_TICKS} ticks (--batch-ticks): {per_tick_batched:.1f} us"
        f" = {per_tick_batched / round_trip:.2f} x bare round trip"
    )
    print(f"  {cpu_line(cpu_batched)}")
    print(f"RESULT lockstep_tick_over_round_trip_batched={per_tick_batched / round_trip:.2f}")
    print(f"RESULT bus_overhead_us_per_component_step={per_component:.1f}")
    print(f"RESULT lockstep_tick_over_round_trip={per_tick / round_trip:.2f}")


if __name__ == "__main__":
    main()
