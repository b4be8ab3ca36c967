"""A full disk: ``hector run`` ends with one line and exit 1, the recording is cut back to its
last complete chunk (which frees room for the rest), and the summary, trajectory and plot are
each written whole or not at all. The disk is a small tmpfs this module mounts (root only)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from orchestrator.engine.faults import OutputsError
from orchestrator.metrics import read_trajectory
from orchestrator.recording.mcap_file import is_finished, read_messages, salvage

ROOT = Path(__file__).resolve().parents[2]
CAMERA = ROOT / "scenarios" / "camera.yaml"


@contextlib.contextmanager
def tmpfs(folder: Path, size: str):
    """A tmpfs of ``size`` mounted at ``folder`` for the block (skipped where mount is not
    allowed: not root, or no CAP_SYS_ADMIN in a container)."""
    folder.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", f"hector-test-{uuid.uuid4().hex[:8]}",
         str(folder)],
        capture_output=True, text=True,
    )  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip() or 'mount failed'}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.mark.parametrize("execution", ["in_process", "bus"])
def test_a_run_onto_a_full_disk_ends_in_one_line_with_its_summary(tmp_path, execution):
    with tmpfs(tmp_path / "disk", "6m") as disk:
        out = disk / "run"
        flags = ["--in-process"] if execution == "in_process" else []
        done = subprocess.run(
            [sys.executable, "-m", "orchestrator.cli", "run", str(CAMERA), *flags, "--quiet",
             "--set", "stop_time=3", "--out", str(out)],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
        )  # fmt: skip
        assert done.returncode == 1, done.stderr
        (line,) = done.stderr.splitlines()
        assert line.startswith(f"error: writing {out}/recording.mcap failed: No space left")
        summary = json.loads((out / "summary.json").read_text())
        assert summary["outcome"] == "error" and "No space left on device" in summary["reason"]
        text = (out / "trajectory.csv").read_text()
        assert text.endswith("\n") and len(read_trajectory(out / "trajectory.csv")) > 10
        assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no partial file
        recording = out / "recording.mcap"
        assert not is_finished(recording)
        found = salvage(recording)
        assert found.read_bytes == recording.stat().st_size  # cut back to a complete chunk
        assert len(found.messages) > 100
        with pytest.warns(UserWarning, match="has no end"):
            times = [m[2] for m in read_messages(recording)]
        assert times == sorted(times) and times[-1] == found.through_ns


def test_outputs_that_do_not_fit_are_named_and_none_is_half_written(tmp_path):
    from orchestrator.metrics import RunMetrics
    from orchestrator.runs import write_run_outputs
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    plan = check(load_scenario(CAMERA))
    metrics = RunMetrics(plan.scenario)
    for i in range(400):  # a trajectory.csv of ~16 KB
        metrics.trajectory.append((i * 10_000_000, -5.0 + i * 1e-3, 0.001 * i, 0.0))
    summary = {"outcome": "time_limit", "reason": "reached stop_time 4 s"}
    with tmpfs(tmp_path / "disk", "64k") as disk:
        (disk / "filler").write_bytes(b"\0" * (64 * 1024 - 8 * 1024))  # two 4 KB pages left
        unwritten = write_run_outputs(disk, plan, metrics, summary, "time_limit")
        assert set(unwritten) == {"trajectory.csv", "trajectory.png"}, unwritten
        assert set(unwritten.values()) == {"No space left on device"}
        assert json.loads((disk / "summary.json").read_text()) == summary  # whole
        assert sorted(p.name for p in disk.iterdir()) == ["filler", "summary.json"]
        error = OutputsError(disk, unwritten)
        assert str(error) == (
            f"could not write trajectory.csv, trajectory.png in {disk} (No space left on device)"
        )
    # with room, the same call writes all three, whole
    unwritten = write_run_outputs(tmp_path, plan, metrics, summary, "time_limit")
    assert unwritten == {}
    written = read_trajectory(tmp_path / "trajectory.csv")
    xs = [x for _, x, _, _ in metrics.trajectory]
    np.testing.assert_allclose(written[:, 1], xs, rtol=1e-8)  # written as %.9g
