"""The free-running block's memory stays flat over robot sessions (issue 35, item 6): a robot
that connects with Zenoh's shared memory on (its default) leaves its 16 MiB transport pool
mapped in a block that takes shared memory; the block does not."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def growth_mb(*flags: str) -> float:
    done = subprocess.run(
        [sys.executable, "benchmarks/session_memory.py", "--sessions", "6", "--frames", "3",
         *flags],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return float(re.search(r"RESULT rss_growth_after_first_mb=(\S+)", done.stdout)[1])


def test_resident_memory_is_flat_over_robot_sessions():
    assert growth_mb() < 5.0  # five sessions after the first


def test_with_shared_memory_each_session_would_keep_its_pool():
    assert growth_mb("--shared-memory") > 5 * 12.0  # ~16 MB per session
