"""How soon `hector run` names a killed or stopped component, on a loaded machine.

The paper's closed loop runs through the CLI (images not recorded, step_timeout 60 s so the
deadline cannot be what reports a stop); once it steps, one component is sent SIGKILL or
SIGSTOP while two busy-looping processes load the CPUs, and the time from the signal to the
error line on the CLI's stderr is measured. Four runs per stepping: each component once, kill
and stop alternating; in batches of ticks (`hector run`'s default) and tick by tick
(`--batch-ticks 1`). Target (issue 13): <= 2 s for each.

    python benchmarks/fault_report.py     # RESULT fault_report_latency_s=<worst of all eight>
"""

from __future__ import annotations

import multiprocessing
import os
import selectors
import signal
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "integration"))

from test_component_faults import component_pids, start_run, wait_until_stepping  # noqa: E402

from components.sdk import bus  # noqa: E402

CASES = (("vision", "kill"), ("walknet", "stop"), ("dynamics", "kill"), ("renderer", "stop"))
#: (label, --batch-ticks): None = hector run's default (batches of ticks)
STEPPINGS = (("batched", None), ("tick by tick", 1))


def burn() -> None:
    while True:
        pass


def first_stderr_line(process, timeout_s: float) -> tuple[str, float]:
    """The first line on the process's stderr and when it arrived (monotonic)."""
    selector = selectors.DefaultSelector()
    selector.register(process.stderr, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    buffer = b""
    while time.monotonic() < deadline:
        if selector.select(timeout=0.01):
            chunk = os.read(process.stderr.fileno(), 65536)
            if not chunk:
                break
            buffer += chunk
            if b"\n" in buffer:
                return buffer.split(b"\n", 1)[0].decode(), time.monotonic()
    return buffer.decode(), float("nan")


def measure(victim: str, how: str, folder: Path, batch_ticks: int | None) -> tuple[float, str]:
    run_id = f"bench{uuid.uuid4().hex[:8]}"
    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    out = folder / f"{victim}_{how}_{batch_ticks or 'default'}"
    process = start_run(out, run_id, endpoint, text=False, batch_ticks=batch_ticks)
    hogs = []
    try:
        wait_until_stepping(run_id, endpoint)
        pid = component_pids(run_id)[victim]
        hogs = [multiprocessing.Process(target=burn, daemon=True) for _ in range(2)]
        for hog in hogs:
            hog.start()
        time.sleep(0.5)
        sent = time.monotonic()
        os.killpg(pid, signal.SIGKILL if how == "kill" else signal.SIGSTOP)
        line, arrived = first_stderr_line(process, 60)
        process.wait(timeout=60)
        return arrived - sent, line
    finally:
        for hog in hogs:
            hog.kill()
            hog.join()
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        for pid in component_pids(run_id).values():
            os.kill(pid, signal.SIGKILL)


def main() -> None:
    worst: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as folder:
        for label, batch_ticks in STEPPINGS:
            for victim, how in CASES:
                latency, line = measure(victim, how, Path(folder), batch_ticks)
                worst[label] = max(worst.get(label, 0.0), latency)
                print(
                    f"{label:12s} {how:4s} {victim:8s}: error line after {latency:.2f} s: "
                    f"{line[:100]}"
                )
    print("worst: " + ", ".join(f"{label} {seconds:.2f} s" for label, seconds in worst.items()))
    print(f"RESULT fault_report_latency_s={max(worst.values()):.2f}")


if __name__ == "__main__":
    main()
