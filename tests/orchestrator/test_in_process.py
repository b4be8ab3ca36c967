"""In-process execution: the same schedule and the same recorded bytes as the bus, with direct
calls (multi-rate lockstep with a delayed loop, an FMU next to a Python component, a failing
component named as on the bus, the CLI flag and the scenario field)."""

import subprocess
import sys

import pytest

from orchestrator.engine.bus import ComponentFault, Orchestrator
from orchestrator.engine.in_process import MAX_UNWRITTEN_TICKS, InProcessOrchestrator
from orchestrator.recording.mcap_file import read_messages, read_metadata
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

MULTI_RATE = """
base_step: 0.01
stop_time: 0.5
seed: 4
components:
  a: {component: counter, parameters: {noise: 0.5}}
  b: {component: counter, period: 0.02, parameters: {noise: 1.0}}
  g: {component: gain, parameters: {gain: 0.5}}
connections:
  - {from: a.count, to: g.u}
  - {from: g.y, to: b.increment}
  - {from: b.count, to: a.increment, delay: 0.02}
"""


def messages(folder):
    return list(read_messages(folder / "recording.mcap"))


def both(path, tmp_path):
    plan = check(load_scenario(path))
    bus = Orchestrator(plan, tmp_path / "bus")
    bus.run()
    local = InProcessOrchestrator(plan, tmp_path / "local")
    local.run()
    return bus, local


def test_multi_rate_loop_gives_the_bus_runs_samples(write_scenario, tmp_path):
    bus, local = both(write_scenario(MULTI_RATE), tmp_path)
    assert local.result.steps == bus.result.steps == {"a": 50, "b": 25, "g": 50}
    recorded = messages(tmp_path / "local")
    assert len(recorded) > 100
    assert recorded == messages(tmp_path / "bus")
    assert local.processes == {}  # nothing was started
    assert read_metadata(tmp_path / "local" / "recording.mcap")["run"]["execution"] == "in_process"


def test_fmu_works_in_process(scaler_fmu, write_scenario, tmp_path):
    path = write_scenario(
        f"""
        base_step: 0.01
        stop_time: 0.1
        components:
          source: {{component: counter}}
          scale: {{fmu: {scaler_fmu}, parameters: {{k: 3.0}}}}
        connections:
          - {{from: source.count, to: scale.u}}
        """
    )
    bus, local = both(path, tmp_path)
    assert local.result.steps == {"source": 10, "scale": 10}
    y = [m for m in messages(tmp_path / "local") if m[0] == "/scale/y"]
    assert len(y) == 11
    assert messages(tmp_path / "local") == messages(tmp_path / "bus")


def test_a_failing_component_is_named_as_on_the_bus(write_scenario, tmp_path):
    path = write_scenario(
        """
        base_step: 0.01
        stop_time: 5.0
        components:
          healthy: {component: counter}
          victim: {component: faulty, parameters: {fail_at: 0.1}}
        """
    )
    orchestrator = InProcessOrchestrator(check(load_scenario(path)), tmp_path / "out")
    with pytest.raises(ComponentFault) as caught:
        orchestrator.run()
    assert caught.value.component == "victim"
    assert "component 'victim' failed in step at t = 0.100 s" in str(caught.value)
    assert "RuntimeError: failing on purpose at t=0.100 s" in str(caught.value)
    assert orchestrator.result.outcome == "fault"
    assert orchestrator.hosts == {}  # every component terminated
    stamps = [t for topic, _, t, _ in messages(tmp_path / "out") if topic == "/healthy/count"]
    assert max(stamps) == 100_000_000  # the recording is finished and readable


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )


def test_cli_flag_and_scenario_field(write_scenario, tmp_path):
    path = write_scenario(MULTI_RATE)
    done = run_cli("run", str(path), "--out", str(tmp_path / "flag"), "--in-process", "--quiet")
    assert done.returncode == 0, done.stderr
    assert read_metadata(tmp_path / "flag" / "recording.mcap")["run"]["execution"] == "in_process"
    field = write_scenario(MULTI_RATE + "execution: in_process\n", "field.yaml")
    done = run_cli("run", str(field), "--out", str(tmp_path / "field"), "--quiet")
    assert done.returncode == 0, done.stderr
    assert messages(tmp_path / "field") == messages(tmp_path / "flag")
    bad = write_scenario(MULTI_RATE + "execution: threads\n", "bad.yaml")
    done = run_cli("validate", str(bad))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "execution: must be one of bus, in_process, got 'threads'" in done.stderr
    done = run_cli(
        "run", str(path), "--out", str(tmp_path / "x"), "--in-process", "--listen", "tcp/1.2.3.4:1"
    )
    assert done.returncode == 2 and "an in-process run has no bus" in done.stderr


# The pipeline: `camera` (every 5th tick) and `g` are watched by nothing, so their steps are
# deferred until `fast` takes g's output one camera period later; `fast` and `victim` are
# watched (stop conditions), so they are stepped at their place in the schedule.
PIPELINED = """
base_step: 0.01
stop_time: 0.6
seed: 2
components:
  fast: {component: counter, parameters: {noise: 0.5}}
  camera: {component: counter, period: 0.05, parameters: {noise: 1.0}}
  g: {component: gain, period: 0.05, parameters: {gain: 0.5}}
  victim: {component: faulty, parameters: {fail_at: VICTIM}}
  late: {component: faulty, period: 0.05, parameters: {fail_at: LATE}}
connections:
  - {from: fast.count, to: camera.increment}
  - {from: camera.count, to: g.u}
  - {from: g.y, to: fast.increment, delay: 0.05}
  - {from: g.y, to: late.u}
stop_when:
  - {signal: fast.count, op: '>', value: 1.0e+9}
  - {signal: victim.steps, op: '>', value: 1.0e+9}
"""


def pipelined(write_scenario, victim=-1.0, late=-1.0):
    text = PIPELINED.replace("VICTIM", str(victim)).replace("LATE", str(late))
    return check(load_scenario(write_scenario(text, f"p_{victim}_{late}.yaml")))


def run_both_ways(plan, tmp_path):
    """The plan run in-process with and without the pipeline: (pipelined, serial, faults)."""
    runs, faults = [], []
    for pipeline in (True, False):
        orchestrator = InProcessOrchestrator(plan, tmp_path / f"p{pipeline}", pipeline=pipeline)
        try:
            orchestrator.run()
            faults.append(None)
        except ComponentFault as fault:
            faults.append(fault)
        runs.append(orchestrator)
    return runs[0], runs[1], faults


def test_the_pipeline_defers_unwatched_steps_and_records_the_serial_bytes(write_scenario, tmp_path):
    plan = pipelined(write_scenario)
    piped, serial, faults = run_both_ways(plan, tmp_path)
    assert faults == [None, None]
    assert piped._deferrable == {"camera", "g", "late"}  # fast and victim are watched
    assert serial._deferrable == set()
    assert (
        piped.result.steps
        == serial.result.steps
        == {
            "fast": 60,
            "camera": 12,
            "g": 12,
            "victim": 60,
            "late": 12,
        }
    )
    recorded = messages(tmp_path / "pTrue")
    assert len(recorded) > 300
    assert recorded == messages(tmp_path / "pFalse")
    bus = Orchestrator(plan, tmp_path / "bus")
    bus.run()
    assert messages(tmp_path / "bus") == recorded


def test_a_step_that_fails_while_a_deferred_one_is_open_ends_the_recording_as_serial(
    write_scenario, tmp_path
):
    # victim (stepped at once) fails at t = 0.33 s while camera's and g's steps of 0.30 s are
    # still open: the recording must still hold every tick before 0.33 s
    piped, serial, faults = run_both_ways(pipelined(write_scenario, victim=0.33), tmp_path)
    assert [f.component for f in faults] == ["victim", "victim"]
    assert str(faults[0]) == str(faults[1])
    assert "failed in step at t = 0.330 s" in str(faults[0])
    recorded = messages(tmp_path / "pTrue")
    assert recorded == messages(tmp_path / "pFalse")
    assert max(t for topic, _, t, _ in recorded if topic == "/g/y") == 300_000_000
    assert piped.result.end_time_ns == serial.result.end_time_ns == 330_000_000
    assert piped.result.latest == serial.result.latest  # the watched signals too


def test_a_deferred_step_that_fails_late_is_reported_as_the_serial_run_reports_it(
    write_scenario, tmp_path
):
    # late's step at 0.30 s waits for g's output of the same tick, so it runs (and fails) only
    # when the next step needs it; by then fast has gone on: the fault and the recording must
    # still be the serial run's
    piped, serial, faults = run_both_ways(pipelined(write_scenario, late=0.3), tmp_path)
    assert [f.component for f in faults] == ["late", "late"]
    assert str(faults[0]) == str(faults[1])
    assert "failed in step at t = 0.300 s" in str(faults[0])
    assert serial.result.steps["fast"] == 31  # ticks 0 .. 0.30 s (fast comes before late)
    assert piped.result.steps["fast"] > 31  # the pipeline had gone on past the failing step
    assert messages(tmp_path / "pTrue") == messages(tmp_path / "pFalse")
    assert piped.result.end_time_ns == serial.result.end_time_ns == 300_000_000


def test_a_deferred_step_nobody_asks_for_is_finished_within_64_ticks(write_scenario, tmp_path):
    # slow's output goes nowhere, so nothing asks for it: the pipeline must still finish its
    # step (and write the ticks held behind it) within MAX_UNWRITTEN_TICKS, not at its next step
    plan = check(
        load_scenario(
            write_scenario(
                """
                base_step: 0.01
                stop_time: 3.0
                components:
                  fast: {component: counter}
                  slow: {component: counter, period: 1.0}
                connections:
                  - {from: fast.count, to: slow.increment}
                stop_when:
                  - {signal: fast.count, op: '>', value: 1.0e+9}
                """
            )
        )
    )
    held = []
    piped = InProcessOrchestrator(plan, tmp_path / "piped")
    piped.run(lambda t_ns: held.append(len(piped._unwritten)))
    assert piped._deferrable == {"slow"}
    assert max(held) == MAX_UNWRITTEN_TICKS  # it did hold ticks back, and no more than that
    InProcessOrchestrator(plan, tmp_path / "serial", pipeline=False).run()
    assert messages(tmp_path / "piped") == messages(tmp_path / "serial")
