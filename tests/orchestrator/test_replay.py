"""hector replay: a recording's inputs fed into a fresh component, outputs compared bit for bit."""

import subprocess
import sys
from pathlib import Path

import pytest

from components.sdk.problems import ProblemsError
from orchestrator.recording.mcap_file import read_messages
from orchestrator.recording.replay import replay
from orchestrator.runs import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

SINGLE_CYLINDER = Path(__file__).resolve().parents[2] / "scenarios" / "single_cylinder.yaml"

NOISY = """
base_step: 0.01
stop_time: 0.5
seed: 3
components:
  a: {component: counter, parameters: {noise: 0.5}}
  b: {component: counter, period: 0.02, parameters: {noise: 1.0}}
  g: {component: gain, parameters: {gain: 0.5}}
connections:
  - {from: a.count, to: g.u}
  - {from: g.y, to: b.increment}
  - {from: b.count, to: a.increment, delay: 0.02}
"""


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    out = tmp_path_factory.mktemp("loop")
    scenario = load_scenario(SINGLE_CYLINDER, ["stop_time=1.0"])
    run_scenario(check(scenario), out, execution="in_process")
    return out / "recording.mcap"


def test_vision_replayed_from_a_closed_loop_is_bit_identical(closed_loop, tmp_path):
    report = replay(closed_loop, "vision", tmp_path)
    assert report.identical and report.steps == 20
    assert report.outputs["command"].compared == 20
    assert report.outputs["nearness"].identical == 20
    replayed = [m for m in read_messages(tmp_path / "replay.mcap")]
    recorded = [m for m in read_messages(closed_loop) if m[0].startswith("/vision/")]
    assert replayed == recorded  # the replay's recording is the same messages


def test_changed_parameters_are_reported_per_output(closed_loop, tmp_path):
    done = cli(
        "replay", str(closed_loop), "--component", "vision", "--out", str(tmp_path),
        "--set", "vision.gain=2",
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    lines = {line.split(":")[0]: line for line in done.stdout.splitlines()}
    assert "differ, first at t = " in lines["w"]  # W depends on g
    assert "all identical" in lines["nearness"]  # the EMD map does not
    assert done.stdout.splitlines()[-1].startswith("DIFFERENT: 20 steps of vision")


def test_a_non_feedthrough_component_of_a_multi_rate_loop(write_scenario, tmp_path):
    path = write_scenario(NOISY)
    run_scenario(check(load_scenario(path)), tmp_path / "run", execution="in_process")
    for name in ("a", "b", "g"):
        report = replay(tmp_path / "run" / "recording.mcap", name, tmp_path / name)
        assert report.identical, report.lines()
    assert replay(tmp_path / "run" / "recording.mcap", "b", tmp_path / "b").steps == 25


def test_missing_inputs_and_bad_arguments_are_one_line_problems(tmp_path):
    scenario = load_scenario(SINGLE_CYLINDER, ["stop_time=0.2", "record.images=false"])
    run_scenario(check(scenario), tmp_path / "run", execution="in_process")
    recording = tmp_path / "run" / "recording.mcap"
    with pytest.raises(ProblemsError, match="producer renderer.image is not in the recording"):
        replay(recording, "vision", tmp_path / "r")
    for args, text in (
        (["--component", "nope"], "no component 'nope' in the recorded scenario"),
        (["--component", "vision"], "vision.image: its producer renderer.image"),
    ):
        done = cli("replay", str(recording), "--out", str(tmp_path / "x"), *args)
        assert done.returncode == 2 and "Traceback" not in done.stderr
        assert text in done.stderr and done.stderr.strip().count("\n") == 0
    done = cli("replay", str(tmp_path / "none.mcap"), "--component", "a", "--out", str(tmp_path))
    assert done.returncode == 2 and "file not found" in done.stderr
