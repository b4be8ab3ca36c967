"""docs/learning.md stays true: its quick start runs as written, and so does the worked
example's short form (the full training is the same script with its defaults, minutes long)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "learning.md"


def snippet(language: str, contains: str) -> str:
    """The fenced ``language`` block of docs/learning.md that contains ``contains``."""
    for match in re.finditer(rf"```{language}\n(.*?)```", DOC.read_text(), re.S):
        if contains in match.group(1):
            return match.group(1)
    raise AssertionError(f"docs/learning.md has no {language} block with {contains!r}")


def test_the_quick_start_runs_as_written():
    code = snippet("python", "gymnasium.make")
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    # the observation's parts, a line per step (t, reward), the outcome and the path
    assert lines[0] == "goal (2,) nearness (116, 116)"
    steps = lines[1:-1]
    assert len(steps) == 19 and steps[0].startswith("0.05 ") and steps[-1].startswith("0.95 ")
    outcome, path, unit = lines[-1].split()
    assert outcome == "time_limit" and 0.05 < float(path) < 0.3 and unit == "m"


def test_the_worked_examples_short_form_runs(tmp_path):
    command = snippet("bash", "--iterations 1").strip().replace("/tmp/learned", str(tmp_path))
    done = subprocess.run(
        command, shell=True, cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    table = (tmp_path / "comparison.md").read_text().splitlines()
    assert len(table) == 2 + 2  # header, rule, the paper's row and the learned one
    assert table[2].startswith("| 0 | paper | time_limit |")
    assert (tmp_path / "policy.json").is_file()
