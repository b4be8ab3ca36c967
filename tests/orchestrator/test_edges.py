"""The edges of the command line: non-finite parameters, misleading messages, a start inside an
obstacle, ``--speed`` without ``--realtime``, and run folders (a new numbered one by default,
another run's folder refused unless ``--force``). Each is one line and exit 2 before anything
starts, or a run that writes where it says."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from components.sdk import bus
from components.sdk.problems import ProblemsError
from components.sdk.protocol import Causality, ComponentDescription, Variable, resolve_parameters
from orchestrator.runs import RUN_FILES, clear_run_files, new_run_folder, run_files_in
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

ROOT = Path(__file__).resolve().parents[2]
CYLINDER = ROOT / "scenarios" / "single_cylinder.yaml"
COUNTERS = """
stop_time: 0.03
components:
  a: {component: counter}
"""


def one_problem(overrides, path=CYLINDER) -> str:
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(path, list(overrides)))
    (problem,) = caught.value.problems
    return problem.line()


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf", ".NaN"])
def test_a_non_finite_float_parameter_is_refused(value):
    text = one_problem([f"vision.gain={value}"])
    assert "components.vision.parameters: parameter 'gain' must be a finite number" in text


def test_non_finite_values_inside_a_float_array_parameter_are_refused():
    variable = Variable("limits", Causality.PARAMETER, shape=(2,), start=[0.0, 1.0])
    described = ComponentDescription("x", (variable,), 10_000_000)
    with pytest.raises(ValueError, match="'limits' must be a finite number"):
        resolve_parameters(described, {"limits": [0.0, float("nan")]})
    assert resolve_parameters(described, {"limits": [0.0, 2.0]})["limits"].tolist() == [0, 2]


def test_a_parameter_that_takes_non_finite_values_says_so_and_keeps_them():
    unlimited = Variable("limit", Causality.PARAMETER, start=float("inf"), nonfinite=True)
    described = ComponentDescription("x", (unlimited,), 10_000_000)
    assert resolve_parameters(described, {})["limit"] == float("inf")
    assert Variable.from_dict(unlimited.to_dict()).nonfinite
    # a variable without it serialises as before (recorded descriptions unchanged)
    assert "nonfinite" not in Variable("gain", Causality.PARAMETER, start=1.0).to_dict()


def test_an_empty_override_says_it_has_no_value_not_no_default():
    text = one_problem(["vision.gain="])
    assert "parameter 'gain' is given no value" in text and "no default" not in text


def test_components_that_are_not_a_mapping_are_one_line_not_one_per_reference():
    assert "components: must be a mapping of at least one component" in one_problem(
        ["components=5"]
    )


def test_a_start_inside_an_obstacle_is_refused_and_one_beside_it_is_not():
    text = one_problem(["world.start.position=[0.5,0.2]"])
    assert "world.start.position: [0.5, 0.2] lies inside the obstacle" in text
    assert "radius 1 m" in text
    check(load_scenario(CYLINDER, ["world.start.position=[1.01,0]"]))  # outside: valid


def test_speed_without_realtime_and_out_of_range_are_one_line(hector, tmp_path):
    done = hector("run", CYLINDER, "--speed", "3", "--out", tmp_path / "a")
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith("--speed: only paces a --realtime run")
    done = hector("run", CYLINDER, "--realtime", "--speed", "1e9", "--out", tmp_path / "a")
    assert done.returncode == 2 and "below 1e+06 simulated s per wall s, got 1e+09" in done.stderr
    assert not (tmp_path / "a").exists()


def test_run_folders_numbered_by_default_refused_when_taken_cleared_with_force(
    hector, write_scenario, tmp_path
):
    path = write_scenario(COUNTERS)
    first = hector("run", path, "--in-process", "--quiet", cwd=tmp_path)
    second = hector("run", path, "--in-process", "--quiet", cwd=tmp_path)
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert first.stdout.splitlines()[0] == "run folder: runs/s/001"
    assert second.stdout.splitlines()[0] == "run folder: runs/s/002"
    run = tmp_path / "runs" / "s" / "001"
    assert json.loads((run / "summary.json").read_text())["outcome"] == "time_limit"
    (run / "notes.txt").write_text("mine")
    old = (run / "summary.json").read_text()
    refused = hector("run", path, "--in-process", "--out", run, cwd=tmp_path)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
    assert "holds another run (recording.mcap, summary.json" in refused.stderr
    assert (run / "summary.json").read_text() == old  # untouched
    forced = hector(
        "run", path, "--in-process", "--quiet", "--out", run, "--force", "--seed", "5",
        cwd=tmp_path,
    )  # fmt: skip
    assert forced.returncode == 0, forced.stderr
    assert json.loads((run / "summary.json").read_text())["seed"] == 5
    assert (run / "notes.txt").read_text() == "mine"  # --force clears the run's files only
    alone = hector("run", path, "--force", cwd=tmp_path)
    assert alone.returncode == 2 and alone.stderr.startswith("--force: ")


def test_run_folder_helpers(tmp_path):
    assert new_run_folder(tmp_path / "r").name == "001"
    (tmp_path / "r" / "007").mkdir()
    (tmp_path / "r" / "notes").mkdir()
    assert new_run_folder(tmp_path / "r").name == "008"
    folder = tmp_path / "r" / "008"
    for name in RUN_FILES[:-1]:
        (folder / name).write_text("x")
    (folder / "logs").mkdir()
    (folder / "logs" / "a.log").write_text("x")
    (folder / "keep.txt").write_text("x")
    assert run_files_in(folder) == list(RUN_FILES)
    clear_run_files(folder)
    assert run_files_in(folder) == [] and (folder / "keep.txt").exists()


@pytest.mark.parametrize(
    "signum,flags", [(signal.SIGINT, ["--in-process"]), (signal.SIGTERM, [])], ids=["int", "term"]
)
def test_a_realtime_run_waiting_for_its_next_tick_ends_on_the_first_signal(tmp_path, signum, flags):
    """At --speed 1e-6 the second tick is due 10^4 s after the first: the run waits, and one
    Ctrl-C (or SIGTERM) ends it there, with its summary (the wait used to sleep through it)."""
    out = tmp_path / "run"
    child = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(ROOT / "scenarios" / "walk.yaml"),
         "--realtime", "--speed", "1e-6", "--quiet", "--out", str(out), *flags],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not (out / "recording.mcap").exists() or not (out / "recording.mcap").stat().st_size:
            assert child.poll() is None and time.monotonic() < deadline, child.communicate()
            time.sleep(0.05)
        child.send_signal(signum)
        stdout, stderr = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
    assert child.returncode == 130, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["simulated_time_s"] <= 0.01


def test_a_free_running_blocks_flags_are_checked_before_its_endpoint_is_probed(hector):
    """A bad ROS 2 name is said at once, not hidden behind the 3 s probe of an endpoint where
    nothing listens yet (the robot's side may start later)."""
    nowhere = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    done = hector(
        "component", "vision", "--free-running", "--encoding", "ros2", "--camera-topic",
        "/camera/image_raw", "--command-topic", "/cmd__vel", "--connect", nowhere,
    )  # fmt: skip
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith("command topic: '/cmd__vel' is not a ROS 2 topic name")


#: the realtime wait with a stop requested between every two lines the main thread runs (where
#: a signal handler may run): it must end with KeyboardInterrupt, never wait on itself
STOP_BETWEEN_EVERY_LINE = """
import sys
from orchestrator.engine import lockstep

def stop_between_lines(frame, event, arg):
    if event == "line":
        lockstep.request_stop()
    return stop_between_lines

sys.settrace(stop_between_lines)
try:
    lockstep._wait_unless_stopped(5.0)
except KeyboardInterrupt:
    sys.settrace(None)
    print("interrupted")
"""


def test_a_stop_requested_at_any_line_of_the_realtime_wait_ends_it():
    """The Ctrl-C handler requests the stop in the main thread, between any two of its lines,
    including those of the wait it interrupts: a request that took the wait's own lock
    (threading.Event.set while Event.wait held it) hung the run for good, about once in a
    hundred Ctrl-Cs."""
    done = subprocess.run(
        [sys.executable, "-c", STOP_BETWEEN_EVERY_LINE],
        cwd=ROOT, capture_output=True, text=True, timeout=20,
    )  # fmt: skip
    assert (done.returncode, done.stdout) == (0, "interrupted\n"), done.stderr
