"""How long one Ctrl-C takes to end a realtime run that is waiting for its next tick.

``hector run scenarios/walk.yaml --realtime --in-process`` at ``--speed 1e-6`` (the next tick is
due 10^4 s later: the run is inside its wait) and, as the baseline, at ``--speed 1`` (a wait of
at most one 10 ms tick): SIGINT once the recording has started, then the time until the process
has exited (its clean-up, summary and plot included). The difference of the medians is what
the wait adds; the target is 0.2 s.

    python benchmarks/realtime_interrupt.py   # last line: RESULT realtime_interrupt_extra_s=...
"""

from __future__ import annotations

import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 3


def time_to_exit(speed: str, signum: int, folder: Path) -> float:
    """Seconds from ``signum`` to the exit of a realtime walk run at ``speed``."""
    out = folder / f"run-{speed}-{time.monotonic_ns()}"
    child = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(ROOT / "scenarios" / "walk.yaml"),
         "--realtime", "--speed", speed, "--in-process", "--quiet", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    recording = out / "recording.mcap"
    while not (recording.exists() and recording.stat().st_size):
        if child.poll() is not None:
            raise RuntimeError(f"the run at --speed {speed} ended by itself")
        time.sleep(0.01)
    time.sleep(0.5)  # well inside the run: at 1e-6 in its wait, at 1 stepping
    sent = time.monotonic()
    child.send_signal(signum)
    try:
        child.wait(timeout=60)
    except subprocess.TimeoutExpired:
        child.kill()  # never left behind: a run that did not end is the benchmark's failure
        child.wait()
        raise RuntimeError(
            f"the run at --speed {speed} did not end within 60 s of {signum!r}"
        ) from None
    return time.monotonic() - sent


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        results = {}
        for signum in (signal.SIGINT, signal.SIGTERM):
            for speed in ("1e-6", "1"):
                times = [time_to_exit(speed, signum, Path(folder)) for _ in range(REPEATS)]
                results[(signum, speed)] = statistics.median(times)
                print(
                    f"{signal.Signals(signum).name} at --speed {speed}: median "
                    f"{results[(signum, speed)]:.3f} s to exit over {REPEATS} runs"
                )
    extra = max(results[(s, "1e-6")] - results[(s, "1")] for s in (signal.SIGINT, signal.SIGTERM))
    print(f"RESULT realtime_interrupt_extra_s={extra:.3f}")


if __name__ == "__main__":
    main()
