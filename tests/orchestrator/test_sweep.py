"""Parameter sweeps: the grid, seeds per trial, parallel runs through the real CLI, results."""

import csv
import math
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from components.sdk import bus
from components.sdk.problems import ProblemsError
from orchestrator.recording.mcap_file import read_metadata
from orchestrator.sweep import Axis, grid, mean_path_lengths, run_sweep
from tests.scenarios import counting

COUNTING = counting(stop_at=5)


def test_axis_parsing():
    assert Axis.parse("vision.gain=1,2,5").values == (1, 2, 5)
    assert Axis.parse("vision.threshold=0:20:5").values == (0.0, 5.0, 10.0, 15.0, 20.0)
    assert Axis.parse("g.x=0.1:0.3:0.1").values == (0.1, 0.2, 0.3)
    for bad in ("nothing", "a.b=", "a.b=3:1:1", "a.b=0:x:1"):
        with pytest.raises(ProblemsError):
            Axis.parse(bad)
    points = grid([Axis("a", (1, 2)), Axis("b", (3, 4, 5))])
    assert points[:2] == [{"a": 1, "b": 3}, {"a": 1, "b": 4}] and len(points) == 6


def test_sweep_runs_every_point_and_trial_in_parallel(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    rows = run_sweep(
        path,
        [Axis("c.initial", (0.0, 2.0)), Axis("c.noise", (0.0,))],
        tmp_path / "sweep",
        trials=2,
        seed=10,
        workers=2,
        log=lambda line: None,
    )
    assert len(rows) == 4
    assert sorted((r["c.initial"], r["trial"], r["seed"]) for r in rows) == [
        (0.0, 0, 10), (0.0, 1, 11), (2.0, 0, 10), (2.0, 1, 11)
    ]  # fmt: skip
    for row in rows:
        assert row["outcome"] == "stop_condition"
        # count(t) = initial + t / 10 ms reaches 5 after (5 - initial) steps
        assert row["simulated_time_s"] == pytest.approx((5 - row["c.initial"]) * 0.01)
    with open(tmp_path / "sweep" / "results.csv") as stream:
        table = list(csv.DictReader(stream))
    assert len(table) == 4 and {"c.initial", "trial", "seed", "outcome"} <= set(table[0])
    assert (tmp_path / "sweep" / "heatmap.png").is_file()
    for row in rows:  # in-process runs by default
        metadata = read_metadata(f"{row['run_dir']}/recording.mcap")
        assert metadata["run"]["execution"] == "in_process"


def test_sweep_over_the_bus_gives_the_same_rows(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    axes = [Axis("c.initial", (1.0,))]
    local = run_sweep(path, axes, tmp_path / "local", trials=1, log=lambda line: None)
    bus = run_sweep(path, axes, tmp_path / "bus", trials=1, log=lambda line: None, bus=True)
    assert read_metadata(f"{bus[0]['run_dir']}/recording.mcap")["run"]["execution"] == "bus"
    keys = ("outcome", "simulated_time_s", "path_length_m", "seed")
    assert [r.get(k) for r in bus for k in keys] == [r.get(k) for r in local for k in keys]


def test_an_invalid_point_is_refused_before_anything_runs(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    with pytest.raises(ProblemsError) as caught:
        run_sweep(
            path, [Axis("c.initial", ("oops", 1.0))], tmp_path / "s", trials=1,
            log=lambda line: None,
        )  # fmt: skip
    (line,) = str(caught.value).splitlines()
    assert "--vary c.initial=oops:" in line and "parameter 'initial'" in line
    assert not (tmp_path / "s").exists()


def test_heatmap_table_blanks_points_with_any_failed_trial():
    axes = [Axis("g", (1, 10)), Axis("n0", (0, 12))]
    rows = [
        {"g": 1, "n0": 0, "outcome": "goal_reached", "path_length_m": 12.0},
        {"g": 1, "n0": 0, "outcome": "goal_reached", "path_length_m": 14.0},
        {"g": 1, "n0": 12, "outcome": "goal_reached", "path_length_m": 11.0},
        {"g": 1, "n0": 12, "outcome": "collision", "path_length_m": 3.0},
        {"g": 10, "n0": 0, "outcome": "time_limit", "path_length_m": 30.0},
    ]
    table = mean_path_lengths(axes, rows)
    assert table[0, 0] == 13.0
    assert all(math.isnan(v) for v in (table[0, 1], table[1, 0], table[1, 1]))
    assert np.isfinite(table).sum() == 1


FAULTY = COUNTING.replace("components:\n", "components:\n  f: {component: faulty}\n")
GRID = [Axis("c.initial", (0.0, 2.0)), Axis("c.noise", (0.0, 0.5))]


def _rows(path):
    with open(path) as stream:
        return list(csv.DictReader(stream))


def test_list_values_on_the_command_line():
    assert Axis.parse("world.start.position=[0,0];[-1,0.5]").values == ([0, 0], [-1, 0.5])
    assert Axis.parse("world.start.position=[0,0],[-1,0.5]").values == ([0, 0], [-1, 0.5])
    assert Axis.parse("world.start.position=[0,0];").values == ([0, 0],)
    assert Axis.parse("world.random_cylinders.seed=0:3:1").values == (0, 1, 2, 3)
    assert all(isinstance(v, int) for v in Axis.parse("s=0:99:1").values)


def test_local_cluster_grid_resumes_by_run_key(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    out = tmp_path / "sweep"
    lines = []
    rows = run_sweep(path, GRID, out, trials=1, workers=2, log=lines.append)
    assert lines[0] == "4 runs: 0 already complete, 4 to run"
    assert [r["outcome"] for r in rows] == ["stop_condition"] * 4
    table = _rows(out / "results.csv")
    assert len(table) == 4 and all(len(r["key"]) == 64 for r in table)
    assert {"c.initial", "c.noise", "trial", "seed", "path_length_m", "wall_time_s"} <= set(
        table[0]
    )
    assert (out / "heatmap.png").is_file()
    markers = {
        r["run_dir"]: (Path(r["run_dir"]) / "sweep_run.json").stat().st_mtime_ns for r in rows
    }

    lines.clear()  # the same sweep again: nothing runs
    again = run_sweep(path, GRID, out, trials=1, workers=2, log=lines.append)
    assert lines == ["4 runs: 4 already complete, 0 to run"]
    assert [r["key"] for r in again] == [r["key"] for r in rows]
    assert all((Path(d) / "sweep_run.json").stat().st_mtime_ns == t for d, t in markers.items())
    assert _rows(out / "results.csv") == table

    shutil.rmtree(rows[1]["run_dir"])  # one run's output gone: exactly that one reruns
    lines.clear()
    third = run_sweep(path, GRID, out, trials=1, workers=2, log=lines.append)
    assert lines[0] == "4 runs: 3 already complete, 1 to run"
    assert len(lines) == 3 and lines[1].startswith("Dask dashboard: http://127.0.0.1:")
    assert "c.noise=0.5 trial 0" in lines[2]
    assert [r["outcome"] for r in third] == ["stop_condition"] * 4
    changed = [
        d for d, t in markers.items() if (Path(d) / "sweep_run.json").stat().st_mtime_ns != t
    ]
    assert changed == [rows[1]["run_dir"]]

    with pytest.raises(ProblemsError) as refused:  # other settings: refused, nothing runs
        run_sweep(path, GRID[:1], out, trials=1, workers=1, log=lines.append)
    assert len(refused.value.problems) == 1
    assert str(refused.value).startswith("--out: holds a sweep made with other settings: --vary")
    path.write_text(counting(stop_time=2.0, stop_at=5))  # new content: new keys
    lines.clear()
    run_sweep(path, GRID, out, trials=1, workers=1, log=lines.append)
    assert lines[0] == "4 runs: 0 already complete, 4 to run"


def test_a_failing_run_is_a_row_and_the_others_finish(write_scenario, tmp_path):
    path = write_scenario(FAULTY)
    rows = run_sweep(
        path, [Axis("f.fail_at", (-1.0, 0.02))], tmp_path / "s", trials=2, workers=2,
        log=lambda line: None,
    )  # fmt: skip
    by_value = {(r["f.fail_at"], r["trial"]): r for r in rows}
    for trial in (0, 1):
        assert by_value[-1.0, trial]["outcome"] == "stop_condition", by_value[-1.0, trial]
        assert by_value[0.02, trial]["outcome"] == "fault"
        assert "failing on purpose" in by_value[0.02, trial]["error"]
    table = _rows(tmp_path / "s" / "results.csv")
    assert sorted(r["outcome"] for r in table) == ["fault", "fault", "stop_condition"] + [
        "stop_condition"
    ]
    assert all(r["error"] for r in table if r["outcome"] == "fault")


def test_a_separate_scheduler_and_worker_give_the_local_rows(write_scenario, tmp_path, reap):
    from distributed import Client

    path = write_scenario(COUNTING)
    local = run_sweep(path, GRID, tmp_path / "local", trials=1, workers=1, log=lambda line: None)
    port = bus.free_loopback_port()
    address = f"tcp://127.0.0.1:{port}"
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    common = {"cwd": root, "env": env, "start_new_session": True, "stdout": subprocess.DEVNULL,
              "stderr": subprocess.DEVNULL}  # fmt: skip
    processes = []  # every port on loopback (--no-dashboard still listens on 0.0.0.0:8787)
    try:
        processes.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
             "--port", str(port), "--dashboard-address", "127.0.0.1:0"], **common,
        ))  # fmt: skip
        processes.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
             "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0",
             "--local-directory", str(tmp_path / "scratch")], **common,
        ))  # fmt: skip
        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
            remote = run_sweep(
                path, GRID, tmp_path / "remote", trials=1, scheduler=address, log=lambda line: None
            )
            assert client.scheduler_info()["workers"]
    finally:
        for process in reversed(processes):
            reap(process)
    keys = ("c.initial", "c.noise", "trial", "seed", "outcome", "path_length_m", "simulated_time_s")
    assert [[r[k] for k in keys] for r in remote] == [[r[k] for k in keys] for r in local]
    assert [r["key"] for r in remote] == [r["key"] for r in local]
    strip = ("run_dir", "wall_time_s", "host")
    files = [
        [{k: v for k, v in r.items() if k not in strip} for r in _rows(d / "results.csv")]
        for d in (tmp_path / "local", tmp_path / "remote")
    ]
    assert files[0] == files[1]


def test_ctrl_c_keeps_the_finished_rows_and_exits_130(write_scenario, tmp_path):
    """One quick run finishes, the others are still running: SIGINT to the sweep's process
    group cancels them, keeps the finished row in results.csv, exits 130, leaves no run."""
    import os
    import subprocess
    import sys
    import time

    path = write_scenario(counting())
    out = tmp_path / "sweep"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "sweep", str(path), "--out", str(out),
         "--vary", "stop_time=0.05,3000,3001", "--trials", "1", "--workers", "2"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        results = out / "results.csv"
        while time.monotonic() < deadline:
            if results.is_file() and len(results.read_text().splitlines()) >= 2:
                break
            assert sweep.poll() is None, sweep.communicate()
            time.sleep(0.1)
        else:
            raise AssertionError("the quick run did not finish")
        time.sleep(1.0)  # the long runs are under way
        os.killpg(sweep.pid, signal.SIGINT)
        _, stderr = sweep.communicate(timeout=60)
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
            sweep.wait()
    assert sweep.returncode == 130, stderr
    with open(out / "results.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert [r["stop_time"] for r in rows] == ["0.05"] and rows[0]["outcome"] == "time_limit"
    leftovers = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True)
    assert leftovers.stdout.strip() == ""  # no run of this sweep is left
    # the folders agree with results.csv: no other run in place, no attempt left behind, and
    # the workers took the group's SIGINT quietly (the sweep stopped them)
    finished = sorted(str(p.parent) for p in out.glob("*/trial*/summary.json"))
    assert finished == sorted(r["run_dir"] for r in rows)
    assert not [p for p in out.glob("*/.*")], list(out.glob("*/.*"))
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
