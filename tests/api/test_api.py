"""The Python API (hector, orchestrator.api): the same run as ``hector run``, signals read back bit for
bit, the CLI's problems as exceptions and as data, temporary folders that leave nothing behind,
and sweeps as a table. One short closed-loop run per module, shared by the tests that read it."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import make_reader

import hector
from components.sdk.problems import ProblemsError
from components.sdk.wire.hector_pb2 import Tensor
from orchestrator.metrics import read_trajectory
from tests.scenarios import counting

ROOT = Path(__file__).resolve().parents[2]
SINGLE = ROOT / "scenarios" / "single_cylinder.yaml"
#: a short closed loop: 2 s of the paper's scene, seed 3, another gain
SEED = 3
SETTINGS = {"vision.gain": 2, "stop_time": 2}
#: summary fields that differ between any two runs (the run's id, its wall clock, its folder)
PER_RUN = ("run_id", "wall_time_s", "real_time_factor", "recording")

COUNTING = counting(stop_at=5)


def hector_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def api_run():
    """The short run through the API (out=None: a temporary folder the result owns)."""
    result = hector.run(SINGLE, seed=SEED, set=SETTINGS, execution="in_process")
    yield result
    result.close()


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """The same run through ``hector run --in-process`` in a fresh process: its folder."""
    out = tmp_path_factory.mktemp("cli") / "run"
    sets = [a for k, v in SETTINGS.items() for a in ("--set", f"{k}={v}")]
    done = hector_cli("run", SINGLE, "--in-process", "--out", out, "--seed", SEED, "--quiet", *sets)
    assert done.returncode == 0, done.stderr
    return out


def test_a_run_equals_the_clis_summary_and_trajectory(api_run, cli_run):
    cli = json.loads((cli_run / "summary.json").read_text())
    api = api_run.summary
    assert {k: v for k, v in api.items() if k not in PER_RUN} == {
        k: v for k, v in cli.items() if k not in PER_RUN
    }
    assert api["seed"] == SEED and api["simulated_time_s"] == 2.0
    assert api_run.outcome == cli["outcome"] == "time_limit"
    assert api_run.path_length_m == cli["path_length_m"] > 0.0
    assert api_run.min_camera_clearance_m == cli["min_camera_clearance_m"]
    assert api_run.simulated_time_s == cli["simulated_time_s"]
    t, x, y, yaw = read_trajectory(cli_run / "trajectory.csv").T
    trajectory = api_run.trajectory
    assert len(trajectory) == len(t) > 100
    for mine, theirs in ((trajectory.t_s, t), (trajectory.x_m, x), (trajectory.y_m, y)):
        assert np.array_equal(mine, theirs)
    assert np.array_equal(trajectory.yaw_rad, yaw)
    assert trajectory.xy.shape == (len(t), 2)
    assert api_run.recording == api_run.folder / "recording.mcap" and api_run.recording.is_file()


def raw_messages(path: Path, topic: str) -> list:
    with open(path, "rb") as stream:
        return [
            (message.log_time, message.data)
            for _, _, message in make_reader(stream).iter_messages(topics=[topic])
        ]


def test_signals_are_the_recorded_values_bit_for_bit(api_run):
    for topic in ("/vision/can", "/vision/command", "/walknet/joint_targets"):
        messages = raw_messages(api_run.recording, topic)
        signal = api_run.signals(topic)
        assert len(signal) == len(messages) > 0
        assert signal.t_ns.tolist() == [log_time for log_time, _ in messages]
        expected = np.array([Tensor.FromString(data).values for _, data in messages])
        assert signal.values.dtype == np.float64
        assert signal.values.reshape(len(messages), -1).tobytes() == expected.tobytes()
    # a pose: foxglove.PoseInFrame, position then orientation; the CLI's names work too
    t, pose = api_run.signals("dynamics.body_pose")
    messages = raw_messages(api_run.recording, "/dynamics/body_pose")
    first = PoseInFrame.FromString(messages[0][1]).pose
    assert t[0] == messages[0][0] / 1e9
    assert pose[0].tolist() == [
        first.position.x, first.position.y, first.position.z,
        first.orientation.x, first.orientation.y, first.orientation.z, first.orientation.w,
    ]  # fmt: skip
    # no camera frames unless asked (record_images=True): every other signal is there
    assert "/vision/can" in api_run.topics() and "/renderer/image" not in api_run.topics()


def test_a_topic_not_recorded_is_a_problem_naming_those_that_are(api_run):
    with pytest.raises(ProblemsError, match=r"topic: 'vision\.cann' is not recorded .*/vision/can"):
        api_run.signals("vision.cann")
    with pytest.raises(ProblemsError, match=r"recording.mcap \(did you mean '/vision/can'\?\)"):
        api_run.signals("vision.cann")


def test_a_bad_override_is_the_clis_one_line_problem(tmp_path):
    out = tmp_path / "run"
    done = hector_cli("run", SINGLE, "--in-process", "--out", out, "--set", "vision.gian=2")
    assert done.returncode == 2
    with pytest.raises(ProblemsError) as raised:
        hector.run(SINGLE, set={"vision.gian": 2}, out=out)
    assert str(raised.value) == done.stderr.strip()
    assert "unknown parameter 'gian'" in str(raised.value)
    assert len(str(raised.value).splitlines()) == 1
    assert not out.exists()  # nothing made before the problem
    # the same problem as data, and a sound scenario has none
    problems = hector.validate(SINGLE, set=["vision.gian=2"])
    assert [p.line() for p in problems] == [done.stderr.strip()]
    assert hector.validate(SINGLE, set={"vision.gain": 2}) == []
    scenario = hector.load_scenario(SINGLE, set={"stop_time": 5}, seed=7)
    assert scenario.stop_time_ns == 5_000_000_000 and scenario.seed == 7
    with pytest.raises(ProblemsError, match="execution: must be 'in_process' or 'bus'"):
        hector.run(SINGLE, execution="threads")


def test_out_none_leaves_nothing_behind(write_scenario, tmp_path, monkeypatch):
    path = write_scenario(COUNTING)
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))
    # closed by its with block
    with hector.run(path) as result:
        assert result.owned and result.folder.parent == temporary
        assert result.outcome == "stop_condition" and result.signals("c.count").values[-1] >= 5
    assert list(temporary.iterdir()) == []
    assert result.closed
    with pytest.raises(ValueError, match="closed"):
        result.signals("c.count")
    # collected: the last reference dropped
    result = hector.run(path)
    assert len(list(temporary.iterdir())) == 1
    del result
    gc.collect()
    assert list(temporary.iterdir()) == []
    # a run that fails to start (a bad seed) makes no folder at all
    with pytest.raises(ProblemsError, match=r"yaml: seed: must be an integer") as raised:
        hector.run(path, seed=-1)  # the API's keyword, not the CLI's --seed
    assert "--" not in str(raised.value)
    assert list(temporary.iterdir()) == []
    # a folder given is the caller's: closing keeps it
    with hector.run(path, out=tmp_path / "kept") as result:
        pass
    assert (tmp_path / "kept" / "summary.json").is_file()
    assert hector.load_run(tmp_path / "kept").summary == result.summary


def test_an_isolated_run_gives_the_same_result(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    with hector.run(path, set={"c.initial": 1.0}) as here:
        with hector.run(path, set={"c.initial": 1.0}, isolate=True) as child:
            assert {k: v for k, v in child.summary.items() if k not in PER_RUN} == {
                k: v for k, v in here.summary.items() if k not in PER_RUN
            }
            assert np.array_equal(child.signals("c.count").values, here.signals("c.count").values)


def test_a_sweep_returns_its_results_table(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    with hector.sweep(path, {"c.initial": [0.0, 2.0]}, trials=2, seed=4) as result:
        assert result.keys == ("c.initial",) and len(result) == 4
        assert [(r["c.initial"], r["seed"]) for r in result.rows] == [
            (0.0, 4), (0.0, 5), (2.0, 4), (2.0, 5)
        ]  # fmt: skip
        assert result.counts() == {"stop_condition": 4}
        # count(t) = initial + t / 10 ms reaches 5 after (5 - initial) steps
        assert result.column("simulated_time_s").tolist() == pytest.approx([0.05, 0.05, 0.03, 0.03])
        assert result.column("outcome").tolist() == ["stop_condition"] * 4
        assert result.results_csv.is_file()
        assert result.run(2).summary["seed"] == 4
        folder = result.folder
    assert not folder.exists()
    with pytest.raises(ProblemsError, match=r"vary\['c\.speed'\]: .*unknown parameter 'speed'"):
        hector.sweep(path, ["c.speed=1,2"], trials=1)
    with pytest.raises(ProblemsError, match="trials: must be >= 1"):
        hector.sweep(path, {"c.initial": [0.0]}, trials=0)


def test_set_values_are_written_as_yaml():
    from orchestrator.api import overrides_list

    assert overrides_list(
        {"vision.gain": 2, "world.start.position": [-5, 0.5], "x": 1e300, "v.r": "camera"}
    ) == ["vision.gain=2", "world.start.position=[-5, 0.5]", "x=1.0e+300", "v.r=camera"]
    assert overrides_list(["stop_time=5"]) == ["stop_time=5"] and overrides_list(None) == []


def test_a_bus_run_gives_the_in_process_result(write_scenario):
    path = write_scenario(COUNTING)
    with hector.run(path, execution="bus") as bus, hector.run(path) as here:
        assert bus.summary["execution"] == "bus" and here.summary["execution"] == "in_process"
        skip = (*PER_RUN, "execution", "batch_ticks")
        assert {k: v for k, v in bus.summary.items() if k not in skip} == {
            k: v for k, v in here.summary.items() if k not in skip
        }
        assert np.array_equal(bus.signals("c.count").values, here.signals("c.count").values)


def test_an_out_that_holds_another_run_is_refused_unless_forced(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    out = tmp_path / "run"
    hector.run(path, out=out).close()
    first = (out / "summary.json").read_text()
    with pytest.raises(hector.ProblemsError) as caught:
        hector.run(path, out=out, seed=4)
    (problem,) = caught.value.problems
    assert problem.line().startswith(f"out: {out} holds another run (recording.mcap, summary")
    assert "force=True" in problem.line() and (out / "summary.json").read_text() == first
    with hector.run(path, out=out, seed=4, force=True) as again:
        assert again.summary["seed"] == 4 and again.folder == out
