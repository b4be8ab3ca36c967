"""Kill -9 or SIGSTOP each component of the paper's closed loop mid-run, through the CLI.

The runs of two victims step tick by tick, the others' in hector run's default batches of
ticks. Every case: exit code 1, one error line naming the component and what happened (a stopped
process is named as stopped, found by the orchestrator's process watchdog, not by the step
deadline or the zenoh lease), no process of the run left, a readable recording up to the last
complete tick, and a summary that gives that tick, the outcome, the component and the reason.
How fast the line comes is measured by ``benchmarks/fault_report.py`` (no timing asserted here).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from mcap.reader import make_reader

from components.sdk import bus
from orchestrator.engine.bus import DEFAULT_BATCH_TICKS
from orchestrator.recording.mcap_file import read_messages

ROOT = Path(__file__).resolve().parents[2]
SINGLE_CYLINDER = ROOT / "scenarios" / "single_cylinder.yaml"
COMPONENTS = ("dynamics", "renderer", "vision", "walknet")


def component_pids(run_id: str) -> dict[str, int]:
    """name -> pid of every running component process of the run (from its command line)."""
    listing = subprocess.run(
        ["ps", "-eww", "-o", "pid=,args="], capture_output=True, text=True
    ).stdout
    pids = {}
    for line in listing.splitlines():
        pid, _, args = line.strip().partition(" ")
        words = args.split()
        if f"--run-id={run_id}" in words or run_id in words:
            if "--name" in words:
                pids[words[words.index("--name") + 1]] = int(pid)
    return pids


def start_run(
    out: Path, run_id: str, endpoint: str, text: bool = True, batch_ticks: int | None = None
) -> subprocess.Popen:
    # step_timeout 60 s: far beyond the zenoh lease (10 s), so only the watchdog can name a
    # stopped process within the run's first seconds; batch_ticks None: hector run's default
    stepping = [] if batch_ticks is None else ["--batch-ticks", str(batch_ticks)]
    return subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(SINGLE_CYLINDER), "--out", str(out),
         "--quiet", "--run-id", run_id, "--listen", endpoint, *stepping,
         "--set", "stop_time=120", "--set", "record.images=false", "--set", "step_timeout=60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=text,
        start_new_session=True,
    )  # fmt: skip


def wait_until_stepping(run_id: str, endpoint: str, samples_wanted: int = 40) -> None:
    """Until the walking controller has published ``samples_wanted`` commands (seen on the bus)."""
    observer = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[endpoint])
    samples = []
    try:
        subscriber = observer.declare_subscriber(
            f"hector/{run_id}/walknet/*", lambda sample: samples.append(1)
        )
        deadline = time.monotonic() + 90
        while len(samples) < samples_wanted and time.monotonic() < deadline:
            time.sleep(0.05)
        subscriber.undeclare()
    finally:
        observer.close()
    assert len(samples) >= samples_wanted, "the closed loop did not step"


#: the victims whose runs step tick by tick (``--batch-ticks 1``); the others' runs step in
#: hector run's default batches, so that both ways meet a kill and a stop of real processes
TICK_BY_TICK = ("renderer", "walknet")


@pytest.mark.parametrize("how", ["kill", "stop"])
@pytest.mark.parametrize("victim", COMPONENTS)
def test_a_killed_or_stopped_component_is_named_and_the_run_ends_cleanly(tmp_path, victim, how):
    run_id = f"fault{uuid.uuid4().hex[:8]}"
    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    out = tmp_path / "run"
    process = start_run(out, run_id, endpoint, batch_ticks=1 if victim in TICK_BY_TICK else None)
    try:
        wait_until_stepping(run_id, endpoint)
        pids = component_pids(run_id)
        assert set(pids) == set(COMPONENTS), pids
        os.killpg(pids[victim], signal.SIGKILL if how == "kill" else signal.SIGSTOP)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        for pid in component_pids(run_id).values():  # never leave a stopped child behind
            os.kill(pid, signal.SIGKILL)
    assert process.returncode == 1, stderr
    line = stderr.strip()
    assert "\n" not in line and "Traceback" not in line, stderr
    if how == "kill":
        assert line.startswith(f"error: component {victim!r} died (exit code -9)"), line
    else:
        assert line.startswith(f"error: component {victim!r} did not answer step at t = "), line
        assert "is stopped (state T, e.g. SIGSTOP)" in line and "killed it" in line, line
    assert component_pids(run_id) == {}, "a component process outlived the run"

    summary = json.loads((out / "summary.json").read_text())
    assert summary["batch_ticks"] == (1 if victim in TICK_BY_TICK else DEFAULT_BATCH_TICKS)
    assert summary["outcome"] == "fault"
    assert summary["failed_component"] == victim
    assert summary["reason"] == line.removeprefix("error: ")
    last_tick_ns = round(summary["simulated_time_s"] * 1e9)
    assert last_tick_ns > 0
    # the recording is readable and holds every tick up to the last complete one and nothing
    # of the tick that failed (publish time = the tick's time); dynamics steps every tick
    # (1 ms) and stamps its outputs at the end of its step
    with open(out / "recording.mcap", "rb") as stream:
        ticks = [message.publish_time for _, _, message in make_reader(stream).iter_messages()]
    assert max(ticks) < last_tick_ns
    body = [
        t for _, _, t, _ in read_messages(out / "recording.mcap", topics=["/dynamics/body_pose"])
    ]
    assert body[-1] == last_tick_ns
