"""In-process execution: the same schedule and the same recorded bytes as the bus, with direct
calls (multi-rate lockstep with a delayed loop, an FMU next to a Python component, a failing
component named as on the bus, the CLI flag and the scenario field)."""

import subprocess
import sys

import pytest

from orchestrator.engine import ComponentFault, Orchestrator
from orchestrator.graph import check
from orchestrator.in_process import InProcessOrchestrator
from orchestrator.recording import read_messages, read_metadata
from orchestrator.scenario import load_scenario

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
