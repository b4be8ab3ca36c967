"""Real-time pacing and an external (free-running) block closing the loop over the bus."""

from __future__ import annotations

import json
import subprocess
import sys
import uuid

import pytest

from components.sdk import bus
from orchestrator.recording.mcap_file import read_signals

LOOP = """
base_step: 0.01
stop_time: 1.5
components:
  a: {component: counter}
  g: {component: gain, parameters: {gain: 0.5}}
  s: {component: sink}
connections:
  - {from: a.count, to: g.u}
  - {from: g.y, to: s.value, delay: 0.05}
"""


def hector(*args, **kwargs):
    return subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", *args],
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        **kwargs,
    )


def test_realtime_pacing_reports_its_worst_lag(write_scenario, tmp_path, reap):
    path = write_scenario(LOOP.replace("stop_time: 1.5", "stop_time: 0.6"))
    run = hector("run", str(path), "--out", str(tmp_path / "out"), "--realtime", "--speed", "2",
                 "--quiet", stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        _, stderr = run.communicate(timeout=120)
    finally:
        reap(run)
    assert run.returncode == 0, stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["simulated_time_s"] == pytest.approx(0.6)
    assert summary["wall_time_s"] >= 0.3  # paced: 0.6 simulated s at 2x take >= 0.3 s
    assert summary["realtime_worst_lag_s"] >= 0.0
    assert summary["batch_ticks"] == 1  # paced: tick by tick, not hector run's batches


def test_an_external_free_running_block_closes_the_loop(write_scenario, tmp_path, reap):
    path = write_scenario(LOOP)
    run_id = uuid.uuid4().hex[:12]
    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    with open(tmp_path / "gain.log", "wb") as log:
        gain = hector(
            "component", "gain", "--free-running", "--trigger", "u",
            "--input", f"u=hector/{run_id}/a/count", "--output", f"y=hector/{run_id}/g/y",
            "--param", "gain=0.5", "--connect", endpoint, stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        run = hector(
            "run", str(path), "--out", str(tmp_path / "out"), "--realtime", "--external", "g",
            "--listen", endpoint, "--run-id", run_id, "--quiet",
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            stdout, stderr = run.communicate(timeout=120)
        finally:
            reap(run)
        assert run.returncode == 0, stderr
        assert f"g is external: it reads hector/{run_id}/a/count" in stdout
        assert gain.poll() is None  # the free-running block is still up
    finally:
        reap(gain)
    values = read_signals(tmp_path / "out" / "recording.mcap")
    count = dict(values["/a/count"])
    y = values["/g/y"]
    assert len(y) >= 10, (tmp_path / "gain.log").read_text()  # most of 150 arrive in 1.5 s
    for stamp, value in y:  # each is the external block's answer to the count of its stamp
        assert float(value) == pytest.approx(0.5 * float(count[stamp]))
    # the sink (stepped by the orchestrator) saw the external block's outputs
    echoed = {float(v) for _, v in values["/s/echo"]}
    assert echoed & {float(v) for _, v in y}
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["steps"]["g"] == 0 and summary["realtime_worst_lag_s"] >= 0.0
    assert summary["batch_ticks"] == 1  # an outside block: tick by tick


def test_free_running_vision_drives_the_simulated_robot(tmp_path, reap):
    """The co-simulation stands in for the robot (--realtime --external vision); a
    free-running vision process on the documented keys closes the loop and the robot walks."""
    from pathlib import Path

    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "single_cylinder.yaml"
    run_id = uuid.uuid4().hex[:12]
    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    keys = [
        "--camera-key", f"hector/{run_id}/renderer/image",
        "--pose-key", f"hector/{run_id}/dynamics/body_pose",
        "--command-key", f"hector/{run_id}/vision/command",
    ]  # fmt: skip
    with open(tmp_path / "vision.log", "wb") as log:
        vision = hector("component", "vision", "--free-running", "--goal", "5,0", *keys,
                        "--connect", endpoint, stdout=log, stderr=subprocess.STDOUT)  # fmt: skip
    try:
        run = hector(
            "run", str(scenario), "--out", str(tmp_path / "out"), "--realtime",
            "--external", "vision", "--listen", endpoint, "--run-id", run_id, "--quiet",
            "--set", "stop_time=5", "--set", "record.images=false",
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            _, stderr = run.communicate(timeout=180)
        finally:
            reap(run)
        assert run.returncode == 0, stderr
    finally:
        reap(vision)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["steps"]["vision"] == 0 and summary["steps"]["renderer"] == 100
    assert summary["path_length_m"] > 0.3, (tmp_path / "vision.log").read_text()  # it walked
    commands = read_signals(tmp_path / "out" / "recording.mcap", ["/vision/command"])
    assert len(commands["/vision/command"]) >= 40  # most of the 100 frames were answered
    translating = [c for t, c in commands["/vision/command"] if t < 3_950_000_000]
    assert translating and all(float(c[0]) == pytest.approx(0.2) for c in translating)
    log_text = (tmp_path / "vision.log").read_text()
    assert "0 duplicate, 0 out of order, 0 malformed" in log_text
