"""How far before an abrupt crash a run in batches of ticks ends its recording.

A component that exits in its step (``os._exit``, no clean-up: as a segfault or an OOM kill)
may take with it the replies it had not sent yet; in batches of N ticks the recording then
ends up to 2 N ticks before the tick it died in (README, "Two ways to execute"). This runs
the multi-rate chain of ``tests/orchestrator/test_batches.py`` with its ``victim`` exiting at
its step at 0.3 s, ``RUNS`` times tick by tick and in batches of 4, 8 and 16 ticks (the kinds
alternating), and counts the ticks each recording ends before the tick-by-tick run's end.

    python benchmarks/batch_crash.py     # last line: RESULT batch_crash_ticks_lost_worst=<n>
"""

from __future__ import annotations

import collections
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "orchestrator"))

from test_batches import MULTI_RATE  # noqa: E402

from orchestrator.engine.bus import ComponentFault, Orchestrator  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.scenario.graph import check  # noqa: E402

RUNS = 10
BATCHES = (1, 4, 8, 16)
CRASH_AT_S = 0.3
TICK_NS = 10_000_000


def scenario_text() -> str:
    """The tests' multi-rate chain (fast -> camera -> g -> fast, and g -> victim)."""
    return MULTI_RATE.replace("VICTIM", f"{{crash_at: {CRASH_AT_S}}}").replace("TIMEOUT", "5.0")


def completed_ns(plan, out: Path, batch_ticks: int) -> int:
    """The time up to which the run's recording holds every tick, after the victim's crash."""
    orchestrator = Orchestrator(plan, out, batch_ticks=batch_ticks)
    try:
        orchestrator.run()
    except ComponentFault as fault:
        if fault.component != "victim":
            raise
    else:
        raise RuntimeError("the victim did not crash")
    return orchestrator.completed_ns


def main() -> None:
    ends: dict[int, list[int]] = collections.defaultdict(list)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "crash.yaml"
        path.write_text(scenario_text())
        plan = check(load_scenario(path))
        for run in range(RUNS):
            for batch_ticks in BATCHES:
                out = Path(folder) / f"run{run}_batch{batch_ticks}"
                ends[batch_ticks].append(completed_ns(plan, out, batch_ticks))
    reference = max(ends[1])
    if len(set(ends[1])) != 1:
        print(f"tick by tick the recordings end at {sorted(set(ends[1]))} ns: not one tick")
    worst = 0
    for batch_ticks in BATCHES:
        lost = collections.Counter((reference - end) // TICK_NS for end in ends[batch_ticks])
        worst = max(worst, *lost)
        counts = ", ".join(
            f"{n} run(s) {ticks} tick(s) earlier" for ticks, n in sorted(lost.items())
        )
        print(f"batches of {batch_ticks:2d} ticks ({RUNS} crashes at {CRASH_AT_S} s): {counts}")
    print(f"(bound: 2 N ticks; tick by tick the recording ends at {reference / 1e9:.2f} s)")
    print(f"RESULT batch_crash_ticks_lost_worst={worst}")


if __name__ == "__main__":
    main()
