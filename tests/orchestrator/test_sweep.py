"""Parameter sweeps: the grid, seeds per trial, parallel runs through the real CLI, results."""

import csv
import math

import numpy as np
import pytest

from components.problems import ProblemsError
from orchestrator.recording import read_metadata
from orchestrator.sweep import Axis, grid, mean_path_lengths, run_sweep

COUNTING = """
base_step: 0.01
stop_time: 1.0
components:
  c: {component: counter}
stop_when:
  - {signal: c.count, op: ">=", value: 5}
"""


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


def test_a_failing_point_is_reported_not_fatal(write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    rows = run_sweep(
        path, [Axis("c.initial", ("oops", 1.0))], tmp_path / "s", trials=1, log=lambda line: None
    )
    by_value = {r["c.initial"]: r for r in rows}
    assert by_value["oops"]["outcome"] == "error"
    assert "parameter 'initial'" in by_value["oops"]["error"]
    assert by_value[1.0]["outcome"] == "stop_condition"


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
