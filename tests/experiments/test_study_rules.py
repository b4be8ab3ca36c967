"""The study's rules for re-runs and folders: a re-run compared by what holds across CPUs, a
study resumed with other settings refused in one line, ``figure3 --from-runs`` drawing the
studies it is told, ``trajectories`` never writing the committed figures unless asked."""

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # experiments/ is not installed: the study's modules from here
    sys.path.insert(0, str(ROOT))

from experiments.study import figure3, panels, plumbing, run_folders  # noqa: E402

KEYS = list(plumbing.COLUMNS) + list(plumbing.FIELDS) + ["run_dir", "error"]


def _row(**values) -> dict:
    base = {"outcome": "goal_reached", "path_length_m": "11.457112345678901",
            "simulated_time_s": "68.23", "min_camera_clearance_m": "0.61234567890123"}  # fmt: skip
    return {**base, **values}


def test_a_rerun_is_the_committed_run_by_the_rule_across_cpus():
    committed = _row()
    assert panels._same_run(committed, _row())
    # another CPU: the last digits of path and clearance (1e-15 relative), the same time
    assert panels._same_run(committed, _row(path_length_m="11.457112345678915"))
    assert panels._same_run(committed, _row(min_camera_clearance_m="0.61234567890124"))
    # another run: a path 1e-6 off, another time or outcome
    assert not panels._same_run(committed, _row(path_length_m="11.457123"))
    assert not panels._same_run(committed, _row(simulated_time_s="68.24"))
    assert not panels._same_run(committed, _row(outcome="collision"))
    assert not panels._same_run(committed, _row(min_camera_clearance_m=""))


def _write(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=KEYS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def test_a_study_resumed_with_other_settings_is_refused_in_one_line(tmp_path, monkeypatch):
    study = plumbing.Study(tmp_path, "claims")
    ran = []
    monkeypatch.setattr(
        plumbing, "run_row", lambda scenario, run_dir, seed, overrides: ran.append(overrides) or {
            "seed": seed, "run_dir": str(run_dir), "outcome": "goal_reached"
        },
    )  # fmt: skip
    jobs = [{"scenario": plumbing.SINGLE, "run_dir": tmp_path / "claims" / "D" / f"seed{s}",
             "seed": s, "overrides": ["vision.gain=1", "world.obstacles=rendered"]} for s in (0, 1)]  # fmt: skip
    study.run(jobs, workers=1)
    assert len(ran) == 2
    made = json.loads((tmp_path / "claims" / "overrides.json").read_text())
    assert made == {"D/seed0": jobs[0]["overrides"], "D/seed1": jobs[1]["overrides"]}
    again = plumbing.Study(tmp_path, "claims")  # the same settings: nothing runs again
    again.run(jobs, workers=1)
    assert len(ran) == 2
    other = [{**job, "overrides": ["vision.gain=1"]} for job in jobs]  # without --obstacles
    with pytest.raises(SystemExit) as refused:
        plumbing.Study(tmp_path, "claims").run(other, workers=1)
    assert str(refused.value) == (
        f"error: {tmp_path / 'claims'}: its runs were made with other settings: "
        "['world.obstacles=rendered'] there, nothing more now (give the same --set and "
        "--obstacles to resume it, or another --study)"
    )
    assert len(ran) == 2


def test_trajectories_write_the_studys_own_figures_and_say_what_is_missing(tmp_path, capsys):
    args = argparse.Namespace(out=tmp_path, study="mine", figures=None)
    with pytest.raises(SystemExit, match=r"no study mine under .* \(no results.csv there\)"):
        run_folders.cmd_trajectories(args)
    run_dir = tmp_path / "mine" / "D" / "seed0"
    _write(tmp_path / "mine" / "results.csv", [
        {"candidate": "c", "point": "D", "seed": 0, "outcome": "time_limit", "run_dir": str(run_dir)},
        {"candidate": "c", "point": "D", "seed": 1, "outcome": "time_limit",
         "run_dir": str(tmp_path / "mine" / "D" / "seed1")},
    ])  # fmt: skip
    with pytest.raises(SystemExit, match="none of mine's run folders is under"):
        run_folders.cmd_trajectories(args)
    import hector

    hector.run(ROOT / "scenarios" / "walk.yaml", set={"stop_time": 0.3}, out=run_dir).close()
    run_folders.cmd_trajectories(args)
    printed = capsys.readouterr().out
    assert "left out 1 runs whose run folder is not under" in printed
    figure = tmp_path / "mine" / "figures" / "D_c.png"
    assert figure.stat().st_size > 1000 and f"wrote {figure} (1 runs)" in printed


def test_figure3_from_runs_draws_the_studies_it_is_named(tmp_path, capsys):
    committed = tmp_path / "docs"
    name = panels.FIG3_STUDIES["claims"]
    row = {"study": name, "candidate": panels.FIG3_CANDIDATE, "point": "D", "seed": 0,
           **_row(), "run_dir": f"/elsewhere/{name}/D/seed0"}  # fmt: skip
    for kind, study in panels.FIG3_STUDIES.items():
        _write(committed / f"{study}.csv", [row] if kind == "claims" else [])
    run_dir = tmp_path / "runs" / "my_claims" / "D" / "seed0"
    run_dir.mkdir(parents=True)
    t = np.arange(0.0, 2.0, 0.01)
    (run_dir / "trajectory.csv").write_text(
        "t_s,x_m,y_m,yaw_rad\n" + "".join(f"{v:.9g},{v - 5:.9g},0,0\n" for v in t)
    )
    (run_dir / "summary.json").write_text(json.dumps({"outcome": "goal_reached"}))
    fresh = {**row, "run_dir": str(run_dir), "path_length_m": "11.457112345678915"}  # another CPU
    _write(tmp_path / "runs" / "my_claims" / "results.csv", [fresh])
    studies = figure3.study_names(["claims=my_claims"])
    data = panels.figure3_data(
        tmp_path / "runs", tmp_path / "saved", committed, "physical", studies
    )
    assert set(data["claims"].paths) == {("D", 0)}
    assert set(panels.read_trajectories(tmp_path / "saved" / f"{name}.csv")) == {("D", 0)}
    printed = capsys.readouterr().out
    assert (
        f"cluttered: no study {panels.FIG3_STUDIES['cluttered']} under {tmp_path / 'runs'}"
        in printed
    )
    with pytest.raises(
        SystemExit, match="give KIND=NAME, KIND one of grid, claims, cluttered, forest"
    ):
        figure3.study_names(["claim=my_claims"])


def test_a_study_named_by_its_csv_or_a_candidate_not_in_the_csv_is_one_line(tmp_path, capsys):
    from experiments.study import clutter

    committed = ROOT / "docs" / "reproduction" / "worlds_per_object.csv"
    # --study takes a name: a csv's path was 0 layouts and p = 1, said as a result
    table = argparse.Namespace(out=tmp_path, study="docs/reproduction/worlds_stretched.csv")
    with pytest.raises(SystemExit) as refused:
        clutter.cmd_table(table)
    assert str(refused.value) == (
        f"error: no study docs/reproduction/worlds_stretched.csv under {tmp_path} (no "
        f"results.csv there); --study takes a study's name, the folder under {tmp_path}"
    )
    mine = tmp_path / "worlds_stretched" / "results.csv"
    mine.parent.mkdir()
    mine.write_text((ROOT / "docs" / "reproduction" / "worlds_stretched.csv").read_text())
    paired = argparse.Namespace(
        out=tmp_path, study="worlds_stretched", against=committed, against_candidate="nosuch"
    )
    with pytest.raises(SystemExit) as refused:
        clutter.cmd_paired(paired)
    assert str(refused.value) == (
        f"error: {committed} has no runs of --against-candidate 'nosuch' "
        "(it has: stretched_opposite_comanv)"
    )
    paired.against = tmp_path / "none.csv"
    with pytest.raises(SystemExit, match=r"none\.csv does not exist \(give a study's results"):
        clutter.cmd_paired(paired)
    # named as the docs name them: the committed pairing (docs/reproduction.md)
    paired.against, paired.against_candidate = committed, "stretched_opposite_comanv"
    clutter.cmd_paired(paired)
    assert capsys.readouterr().out.splitlines()[0] == (
        "contact rule: 100 layouts: both 56, only worlds_stretched 8, only "
        "stretched_opposite_comanv 20, neither 16; exact McNemar p = 0.0357"
    )
