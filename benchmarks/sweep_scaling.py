"""Scaling of ``hector sweep`` on Dask: the same small grid with 1 and with 2 workers.

The grid: scenarios/walk.yaml (Dynamics + Walknet, in-process, no images) with stop_time 4 s,
two grid points x 2 trials = 4 runs of a few seconds each. Each worker count gets its own
LocalCluster (worker processes, one thread each), started and warmed up before the clock
starts; the time is from submitting the first run to the last row. Efficiency is the speedup
over 1 worker divided by the number of workers (1.0: perfect scaling). On a machine with
fewer free cores than workers (another job running) it cannot reach 1.

    python benchmarks/sweep_scaling.py     # last line: RESULT sweep_scaling_efficiency=...
"""

from __future__ import annotations

import logging
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.sweep import Axis, run_sweep  # noqa: E402

SCENARIO = ROOT / "scenarios" / "walk.yaml"
AXES = [Axis("stop_time", (4.0, 4.5))]
TRIALS = 2
WORKERS = (1, 2)


def _warm_up() -> int:
    import orchestrator.sweep  # noqa: F401 - what the tasks import

    return os.getpid()


def timed_sweep(workers: int, out: Path) -> tuple[float, list[dict]]:
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        client.wait_for_workers(workers, timeout=60)
        client.run(_warm_up)
        start = time.perf_counter()
        rows = run_sweep(
            SCENARIO, AXES, out, trials=TRIALS, scheduler=client, log=lambda line: None
        )
        return time.perf_counter() - start, rows


def main() -> None:
    print(f"{len(AXES[0].values) * TRIALS} runs of {SCENARIO.name} (stop_time 4-4.5 s, in-process)")
    print(f"cpu cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}")
    times = {}
    with tempfile.TemporaryDirectory() as folder:
        for workers in WORKERS:
            wall, rows = timed_sweep(workers, Path(folder) / f"w{workers}")
            outcomes = sorted({r["outcome"] for r in rows})
            times[workers] = wall
            print(f"{workers} worker(s): {wall:.2f} s wall ({', '.join(outcomes)})")
    speedup = times[1] / times[2]
    print(f"speedup with 2 workers: {speedup:.2f}x")
    print(f"RESULT sweep_scaling_efficiency={speedup / 2:.3f}")


if __name__ == "__main__":
    main()
