"""A component that dies, hangs or fails is detected and named; every process is reaped; the
recording written up to the fault stays readable; the CLI exits non-zero with one line."""

import json
import os
import subprocess
import sys

import pytest

from components.sdk import bus
from orchestrator.engine.bus import ComponentFault, Orchestrator
from orchestrator.recording.mcap_file import read_messages
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

SCENARIO = """
base_step: 0.01
stop_time: 5.0
step_timeout: {timeout}
components:
  healthy: {{component: counter}}
  victim: {{component: faulty, parameters: {parameters}}}
"""


def run_faulty(write_scenario, tmp_path, parameters: str, timeout: float = 1.0):
    path = write_scenario(SCENARIO.format(parameters=parameters, timeout=timeout))
    orchestrator = Orchestrator(check(load_scenario(path)), tmp_path / "out")
    with pytest.raises(ComponentFault) as caught:
        orchestrator.run()
    return orchestrator, caught.value


def recorded_until(tmp_path) -> int:
    stamps = [
        t
        for topic, _, t, _ in read_messages(tmp_path / "out" / "recording.mcap")
        if topic == "/healthy/count"
    ]
    return max(stamps)


def test_crashing_component_is_named_and_everything_reaped(
    write_scenario, tmp_path, assert_all_reaped
):
    orchestrator, fault = run_faulty(write_scenario, tmp_path, "{crash_at: 0.3}")
    assert fault.component == "victim"
    assert "component 'victim' died (exit code 3)" in str(fault)
    assert "\n" not in str(fault)
    assert_all_reaped(orchestrator)
    # every tick completed before the crash at t = 0.3 s is recorded (a tick is atomic)
    assert recorded_until(tmp_path) == 300_000_000


def test_hanging_component_misses_its_deadline(write_scenario, tmp_path, assert_all_reaped):
    orchestrator, fault = run_faulty(write_scenario, tmp_path, "{hang_at: 0.2}", timeout=1.0)
    assert fault.component == "victim"
    assert "did not answer step at t = 0.200 s within its deadline of 1 s" in str(fault)
    assert_all_reaped(orchestrator)
    assert recorded_until(tmp_path) == 200_000_000


def test_exception_in_a_component_is_reported_with_its_message(
    write_scenario, tmp_path, assert_all_reaped
):
    orchestrator, fault = run_faulty(write_scenario, tmp_path, "{fail_at: 0.1}")
    assert "component 'victim' failed in step at t = 0.100 s" in str(fault)
    assert "RuntimeError: failing on purpose at t=0.100 s" in str(fault)
    assert_all_reaped(orchestrator)


def test_component_killed_from_outside_mid_run(
    write_scenario, tmp_path, assert_all_reaped, start_in_thread
):
    path = write_scenario(
        SCENARIO.format(parameters="{}", timeout=5.0).replace("stop_time: 5.0", "stop_time: 600")
    )
    orchestrator = Orchestrator(check(load_scenario(path)), tmp_path / "out")
    thread, errors = start_in_thread(orchestrator)
    try:
        deadline_steps = 30
        while orchestrator.steps.get("victim", 0) < deadline_steps and thread.is_alive():
            thread.join(timeout=0.05)
        os.killpg(orchestrator.processes["victim"].pid, 9)
        thread.join(timeout=30)
    finally:
        assert not thread.is_alive()
    assert len(errors) == 1 and errors[0].component == "victim"
    assert "victim" in str(errors[0]) and (
        "died" in str(errors[0]) or "lost its bus" in str(errors[0])
    )
    assert_all_reaped(orchestrator)
    assert recorded_until(tmp_path) > 0


@pytest.mark.parametrize("batch_ticks", ["1", None], ids=["tick_by_tick", "default_batches"])
def test_cli_exits_non_zero_with_one_line(write_scenario, tmp_path, batch_ticks):
    path = write_scenario(SCENARIO.format(parameters="{crash_at: 0.05}", timeout=1.0))
    out = tmp_path / "cli"
    batch_option = [] if batch_ticks is None else ["--batch-ticks", batch_ticks]
    done = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "run", str(path), "--out", str(out)]
        + batch_option,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1
    assert done.stderr.strip().count("\n") == 0
    assert done.stderr.startswith("error: component 'victim' died")
    assert (out / "summary.json").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "fault" and summary["failed_component"] == "victim"
    assert "died" in summary["reason"]
    # the summary's time is the last complete tick, and the recording ends with that tick
    end_ns = round(summary["simulated_time_s"] * 1e9)
    recorded = [
        t for topic, _, t, _ in read_messages(out / "recording.mcap") if topic == "/healthy/count"
    ]
    assert max(recorded) == end_ns
    if batch_ticks == "1":
        # tick by tick, the reply of t = 0.04 s came before the step at t = 0.05 s was sent,
        # and that step never finished
        assert end_ns == 50_000_000
    else:
        # in batches, the replies the process's exit took with it are lost (at most the two
        # open batches: test_batches.py); the end is a complete tick at or before the crash
        assert 0 < end_ns <= 50_000_000 and end_ns % 10_000_000 == 0


def test_fault_is_reported_before_the_clean_up(write_scenario, tmp_path, assert_all_reaped):
    """on_fault runs the moment the fault is detected: the healthy component is still alive
    then (the clean-up, summary and plot come after it)."""
    path = write_scenario(SCENARIO.format(parameters="{fail_at: 0.1}", timeout=5.0))
    seen = []

    def on_fault(fault):
        orchestrator = holder[0]
        seen.append((fault.component, orchestrator.processes["healthy"].poll()))

    holder = [Orchestrator(check(load_scenario(path)), tmp_path / "out", on_fault=on_fault)]
    with pytest.raises(ComponentFault):
        holder[0].run()
    assert seen == [("victim", None)]  # reported while 'healthy' was still running
    assert holder[0].result.end_time_ns == 100_000_000  # ticks 0 .. 90 ms completed
    assert holder[0].result.component == "victim"
    assert_all_reaped(holder[0])


def test_ctrl_c_stops_every_component_and_keeps_the_recording(write_scenario, tmp_path):
    import signal
    import time

    from orchestrator.recording.mcap_file import read_metadata

    path = write_scenario(
        SCENARIO.format(parameters="{}", timeout=5.0).replace("5.0\n", "600\n", 1)
    )
    out = tmp_path / "interrupted"
    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    process = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(path), "--out", str(out), "--quiet",
         "--listen", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    observer = None
    try:
        deadline = time.monotonic() + 60
        run_id = None
        while run_id is None and time.monotonic() < deadline:  # until the components run
            run_id = running_run_id()
            time.sleep(0.1)
        assert run_id is not None, "the components did not start"
        # until it has stepped a while (seen on the bus: robust on a loaded machine)
        samples = []
        observer = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[endpoint])
        subscriber = observer.declare_subscriber(
            f"hector/{run_id}/healthy/count", lambda sample: samples.append(1)
        )
        while len(samples) < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
        subscriber.undeclare()
        assert len(samples) >= 20, "the run did not step"
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
    finally:
        if observer is not None:
            observer.close()
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130
    assert "interrupted: all components stopped" in stderr
    leftovers = subprocess.run(["pgrep", "-f", run_id], capture_output=True, text=True).stdout
    assert leftovers.strip() == ""  # no component process of this run is left
    assert read_metadata(out / "recording.mcap")["run"]["run_id"] == run_id
    counts = [
        t for topic, _, t, _ in read_messages(out / "recording.mcap") if topic == "/healthy/count"
    ]
    # the file was finished properly and holds every step made, in order, up to the interrupt
    assert len(counts) >= 1 and counts == [k * 10_000_000 for k in range(len(counts))]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "interrupted"
    # the summary ends at the last complete tick: the last recorded count (stamped t + 10 ms)
    assert summary["simulated_time_s"] * 1e9 == pytest.approx(counts[-1], abs=10_000_000)
    assert summary["simulated_time_s"] > 0


def running_run_id() -> str | None:
    """The run id, read from the command line of a running 'victim' component, if any."""
    listing = subprocess.run(["ps", "-eww", "-o", "args"], capture_output=True, text=True).stdout
    for line in listing.splitlines():
        if "--run-id" in line and "--name victim" in line:
            return line.split("--run-id")[1].split()[0]
    return None


def test_a_component_paused_shorter_than_the_grace_is_left_alone(
    write_scenario, tmp_path, start_in_thread
):
    """SIGSTOP for 0.4 of the watchdog's grace, then SIGCONT (a user pausing a process to look at
    it): the run goes on to its end with the same recording as an undisturbed run."""
    from orchestrator.engine import bus as engine

    text = SCENARIO.format(parameters="{}", timeout=30.0).replace(
        "stop_time: 5.0", "stop_time: 2.0"
    )
    path = write_scenario(text)
    paused = Orchestrator(check(load_scenario(path)), tmp_path / "out", realtime_speed=1.0)
    thread, errors = start_in_thread(paused)
    try:
        while paused.steps.get("victim", 0) < 50 and thread.is_alive():
            thread.join(timeout=0.01)
        group = paused.processes["victim"].pid
        os.killpg(group, 19)  # SIGSTOP
        thread.join(timeout=0.4 * engine.STOPPED_GRACE_S)
        os.killpg(group, 18)  # SIGCONT
        thread.join(timeout=60)
    finally:
        assert not thread.is_alive()
    assert errors == [] and paused.result.outcome == "time_limit"
    assert paused.steps["victim"] == 200
    clean = Orchestrator(check(load_scenario(path)), tmp_path / "clean")
    clean.run()

    def samples(out):
        return [(topic, t, data) for topic, _, t, data in read_messages(out / "recording.mcap")]

    assert samples(tmp_path / "out") == samples(tmp_path / "clean")
