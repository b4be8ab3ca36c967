"""examples/small_study.py runs end to end (short runs: 1 s simulated each) and says what it
did: the typo caught, four runs, the sweep's four rows equal to them, the figure written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_small_study_example_runs_end_to_end(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    done = subprocess.run(
        [sys.executable, "examples/small_study.py", "--stop-time", "1", "--out", tmp_path],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "unknown parameter 'gian'" in out
    assert out.count("| time_limit |") == 4
    assert "sweep: 4 runs, outcomes {'time_limit': 4}" in out
    assert "the sweep's path lengths equal the runs' above: True" in out
    assert (tmp_path / "paths.png").is_file() and (tmp_path / "sweep" / "results.csv").is_file()
