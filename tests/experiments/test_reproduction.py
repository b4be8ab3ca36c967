"""The reproduction study's bookkeeping: resuming a study and the Fig. 3A table cells."""

import csv
import sys
from pathlib import Path

import hector
from orchestrator.sweep import FIELDS

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # experiments/ is not installed: the study's modules from here
    sys.path.insert(0, str(ROOT))

from experiments.study import (  # noqa: E402
    clutter,
    figure3,
    panels,
    plumbing,
    run_folders,
    single_cylinder,
)


def write_results(path: Path, run_dirs: list[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = list(plumbing.COLUMNS) + list(plumbing.FIELDS) + ["run_dir", "error"]
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=keys)
        writer.writeheader()
        for run_dir in run_dirs:
            writer.writerow({"study": "grid", "outcome": "goal_reached", "run_dir": run_dir})


def test_a_study_resumes_from_a_results_file_written_in_another_checkout(tmp_path, monkeypatch):
    # rows written by a checkout at /elsewhere: the runs they name are done here too
    write_results(
        tmp_path / "grid" / "results.csv",
        ["/elsewhere/runs/reproduction/grid/g1_n12/seed0", "/elsewhere/runs/grid/g2_n4/seed1"],
    )
    jobs = [
        {"run_dir": tmp_path / "grid" / "g1_n12" / "seed0"},
        {"run_dir": tmp_path / "grid" / "g2_n4" / "seed1"},
        {"run_dir": tmp_path / "grid" / "g2_n4" / "seed0"},
        {"run_dir": tmp_path / "grid" / "g1_n12" / "seed1"},
    ]
    study = plumbing.Study(tmp_path, "grid")
    todo_rows = []
    monkeypatch.setattr(
        plumbing.Study,
        "_one",
        lambda self, job: (
            todo_rows.append(job["run_dir"])
            or {**dict.fromkeys(plumbing.COLUMNS, ""), "outcome": "goal_reached"}
        ),
    )
    study.run(jobs, workers=1)
    assert sorted(todo_rows) == sorted(
        [tmp_path / "grid" / "g2_n4" / "seed0", tmp_path / "grid" / "g1_n12" / "seed1"]
    )


def test_a_run_key_is_the_folder_below_the_last_occurrence_of_the_study_name(tmp_path):
    study = plumbing.Study(tmp_path, "grid")
    assert study.run_key("/a/grid/runs/grid/g1_n0/seed2") == ("g1_n0", "seed2")
    assert study.run_key(tmp_path / "grid" / "S1" / "seed0") == ("S1", "seed0")


def test_grid_cells_count_goals_collisions_and_time_limits():
    goal = {"outcome": "goal_reached", "path_length_m": 20.0}
    other_goal = {"outcome": "goal_reached", "path_length_m": 17.0}
    collision = {"outcome": "collision", "path_length_m": 3.0}
    limit = {"outcome": "time_limit", "path_length_m": 30.0}
    assert single_cylinder.grid_cell([goal]) == "20.0"
    assert single_cylinder.grid_cell([collision]) == "x"
    assert single_cylinder.grid_cell([limit]) == "limit"
    assert single_cylinder.grid_cell([goal, other_goal, collision], trials=3) == "18.5 (2/3) x1"
    assert single_cylinder.grid_cell([collision, collision, limit], trials=3) == "x2/3"
    assert single_cylinder.grid_cell([limit, limit], trials=3) == "limit (2)"
    assert single_cylinder.grid_cell([], trials=3) == ""


def test_grid_findings_count_regions_agreement_and_the_operating_point():
    def run(gain, threshold, seed, outcome, path=0.0):
        return {"gain": gain, "threshold": threshold, "seed": seed, "outcome": outcome,
                "path_length_m": path}  # fmt: skip

    rows = [
        run(10.0, 20.0, 0, "collision"), run(10.0, 20.0, 1, "collision"),
        run(1.0, 12.0, 0, "goal_reached", 20.4), run(1.0, 12.0, 1, "goal_reached", 17.6),
        run(2.0, 5.0, 0, "time_limit"), run(2.0, 5.0, 1, "goal_reached", 31.0),
        run(7.0, 3.0, 0, "goal_reached", 16.5),
    ]  # fmt: skip
    lines = single_cylinder.grid_findings(rows)
    assert lines[0] == "- 7 runs; 3 of 4 points have all 2 trials (seeds 0, 1)"
    assert lines[1] == "- collide in every trial: 1 points: g 10 / n0 20"
    assert lines[2] == "- every trial the same outcome: 2 of 3 complete points"
    assert lines[3] == "- seeds 0 and 1 agree at 2 of 3 points"
    table = {line.split(" | ")[0]: line for line in lines if line.startswith("| g ")}
    assert table["| g 1-2"] == "| g 1-2 | 0 / 0 / 0 | 1 / 1 / 0 | 2 / 0 / 0 | 0 / 0 / 0 |"
    assert table["| g 6-10"] == "| g 6-10 | 0 / 0 / 0 | 1 / 0 / 0 | 0 / 0 / 0 | 0 / 0 / 2 |"
    assert "- g 1 / n0 12: goal 20.4 m (seed 0), goal 17.6 m (seed 1)" in lines
    assert lines[-1] == (
        "- shortest goal paths: 16.5 m (g 7 / n0 3, seed 0), 17.6 m (g 1 / n0 12, seed 1), "
        "20.4 m (g 1 / n0 12, seed 0)"
    )


def test_every_candidate_names_its_eq2_azimuths():
    """A candidate means the same runs whatever the vision block's defaults are."""
    for name, overrides in plumbing.CANDIDATES.items():
        assert overrides["comanv_azimuth"] in ("camera", "stretched"), name
        assert "cad_reading" in overrides and "averaging" in overrides, name


def test_a_true_source_candidate_runs_a_copy_with_the_true_inputs_wired(tmp_path):
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    cluttered = plumbing.CLUTTERED
    assert plumbing.scenario_for("stretched_opposite_comanv", cluttered, tmp_path) == cluttered
    derived = plumbing.scenario_for("stretched_true_nearness", cluttered, tmp_path)
    assert derived.parent == tmp_path
    overrides = plumbing.overrides_of("stretched_true_nearness")
    scenario = load_scenario(derived, overrides)
    check(scenario)  # validates, wiring included
    targets = {str(c.target) for c in scenario.connections}
    assert {"vision.distance", "vision.camera_pose"} <= targets
    original = load_scenario(cluttered)
    assert len(scenario.connections) == len(original.connections) + 2
    assert scenario.world == original.world  # nothing else changed
    forest = plumbing.scenario_for("stretched_true_nearness", plumbing.FOREST, tmp_path)
    scenario = load_scenario(forest, overrides)
    check(scenario)  # the trunks' mesh found from the copy: the same file
    original = load_scenario(plumbing.FOREST)
    assert [m.path for m in scenario.world.meshes] == [m.path for m in original.world.meshes]


def test_collision_anatomy_names_the_obstacle_the_phase_and_the_clearance(tmp_path):
    """A run that starts 2.3 m before the cylinder's centre and walks at it (W ~ 0): it
    collides within the first translation phase, with the cylinder (r = 1 m), the camera
    inside the 0.5 m margin. The run is a study's (:func:`plumbing.run_row`: the API in a
    child process, images left out), its row the summary's fields."""
    import json

    overrides = ["world.start.position=[-2.3, 0]", "vision.threshold=1.0e+9", "stop_time=5"]
    row = plumbing.run_row(plumbing.SINGLE, tmp_path, 0, overrides)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert row == {"seed": 0, "run_dir": str(tmp_path), **{f: summary[f] for f in FIELDS}}
    assert summary["outcome"] == "collision"
    assert not any("image" in topic for topic in hector.load_run(tmp_path).topics())
    anatomy = run_folders.collision_anatomy(tmp_path)
    assert anatomy["obstacle"] == "cylinder" and anatomy["radius_m"] == 1.0
    assert anatomy["phase"] == "translation"
    assert 0.0 < anatomy["camera_clearance_m"] < 0.5
    assert anatomy["t_s"] == summary["simulated_time_s"] < 4.0


def test_collision_anatomy_names_the_obstacle_touched_not_the_nearest_one(tmp_path):
    """A physical contact (no camera margin): the obstacle is the one the dynamics reports
    touching at the end, whatever the camera came nearest to during the run (the summary's
    nearest_obstacle, replaced here by another name)."""
    import json

    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    overrides = ["world.start.position=[-2.3, 0]", "vision.threshold=1.0e+9", "stop_time=8"]
    overrides += ["record.images=false", "world.collision_margin=0.0"]
    summary = run_scenario(
        check(load_scenario(plumbing.SINGLE, overrides)), tmp_path, execution="in_process"
    )
    assert summary["outcome"] == "collision" and summary["collided_with"] == "contact"
    tampered = dict(summary, nearest_obstacle="wall_+x")
    (tmp_path / "summary.json").write_text(json.dumps(tampered))
    anatomy = run_folders.collision_anatomy(tmp_path)
    assert anatomy["obstacle"] == "cylinder" and anatomy["radius_m"] == 1.0
    assert 0.0 < anatomy["camera_clearance_m"] < 0.5


def test_a_run_that_cannot_start_is_an_error_row(tmp_path):
    row = plumbing.run_row(plumbing.SINGLE, tmp_path / "run", 0, ["vision.gian=2"])
    assert row["outcome"] == "error" and "unknown parameter 'gian'" in row["error"]
    assert not (tmp_path / "run").exists()


def test_paired_worlds_counts_the_discordant_layouts_and_mcnemar():
    def rows(goals, clearance=1.0):
        return [
            {
                "point": f"world{i}",
                "outcome": "goal_reached" if g else "collision",
                "min_camera_clearance_m": str(clearance),
            }
            for i, g in enumerate(goals)
        ]

    first = rows([1, 1, 1, 0, 0, 1])
    second = rows([1, 0, 0, 0, 1], clearance=0.3)  # world5 only in the first study
    r = clutter.paired_worlds(first, second)
    assert (r["layouts"], r["both"], r["only_first"], r["only_second"], r["neither"]) == (
        5,
        1,
        2,
        1,
        1,
    )
    assert r["p"] == 1.0  # 2 vs 1 discordant: p = 2 * (1 + 3) / 8 > 1, clipped
    camera = clutter.paired_worlds(first, second, camera_rule=True)
    assert (camera["both"], camera["only_first"], camera["only_second"]) == (0, 3, 0)
    assert camera["p"] == 0.25  # 3 vs 0: 2 / 8
    assert plumbing.exact_mcnemar(0, 10) == 2 / 1024


def test_anatomy_leaves_out_the_collisions_whose_run_folders_are_not_kept(tmp_path, capsys):
    """A study resumed from a copied csv has rows without run folders: ``anatomy`` names
    them instead of failing on the first one."""
    results = tmp_path / "worlds_x" / "results.csv"
    results.parent.mkdir(parents=True)
    keys = list(plumbing.COLUMNS) + list(plumbing.FIELDS) + ["run_dir", "error"]
    with open(results, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=keys)
        writer.writeheader()
        for point in ("world3", "world7"):
            writer.writerow(
                {
                    "study": "worlds_x",
                    "point": point,
                    "outcome": "collision",
                    "run_dir": f"/elsewhere/runs/reproduction/worlds_x/c/{point}",
                }
            )
    args = type("Args", (), {"out": tmp_path, "study": "worlds_x"})()
    run_folders.cmd_anatomy(args)
    printed = capsys.readouterr().out
    assert "0 collisions" in printed
    assert "left out 2 collision runs whose run folder is not under" in printed
    assert "world3, world7" in printed


def test_figure3_saves_only_the_fresh_paths_of_the_committed_runs(tmp_path):
    """A fresh study's paths are kept (downsampled) only for the runs whose outcome, path length
    and simulated time equal the committed csv's row; the figure then draws them."""
    import json

    import numpy as np

    committed = tmp_path / "docs"
    committed.mkdir()
    fresh = tmp_path / "runs"
    keys = list(plumbing.COLUMNS) + list(FIELDS) + ["run_dir", "error"]
    name = panels.FIG3_STUDIES["claims"]
    rows = {}
    for seed, path_m in ((0, 11.5), (1, 11.2)):
        rows[seed] = {
            "study": name, "candidate": panels.FIG3_CANDIDATE, "scenario": "single_cylinder",
            "point": "D", "seed": seed, "outcome": "goal_reached", "path_length_m": path_m,
            "simulated_time_s": 68.0, "run_dir": f"/elsewhere/{name}/D/seed{seed}",
        }  # fmt: skip
    for kind, study in panels.FIG3_STUDIES.items():
        with open(committed / f"{study}.csv", "w", newline="") as stream:
            writer = csv.DictWriter(stream, fieldnames=keys, extrasaction="ignore")
            writer.writeheader()
            if kind == "claims":
                writer.writerows(rows.values())
    (fresh / name).mkdir(parents=True)
    with open(fresh / name / "results.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        for seed, row in rows.items():
            run_dir = fresh / name / "D" / f"seed{seed}"
            run_dir.mkdir(parents=True)
            t = np.arange(0.0, 2.0, 0.01)
            with open(run_dir / "trajectory.csv", "w") as out:
                out.write("t_s,x_m,y_m,yaw_rad\n")
                out.writelines(f"{v:.9g},{v - 5:.9g},{0.1 * v:.9g},0\n" for v in t)
            (run_dir / "summary.json").write_text(json.dumps({"outcome": row["outcome"]}))
            # seed 1's fresh run differs from the committed row: not saved
            fresh_row = dict(row, run_dir=str(run_dir))
            if seed == 1:
                fresh_row["path_length_m"] = 12.0
            writer.writerow(fresh_row)
    saved = tmp_path / "saved"
    data = panels.figure3_data(fresh, saved, committed_dir=committed)
    assert set(data["claims"].paths) == {("D", 0), ("D", 1)}  # both drawn from the runs
    kept = panels.read_trajectories(saved / f"{name}.csv")
    assert set(kept) == {("D", 0)}
    assert len(kept["D", 0]) == 9  # every 0.25 s of 0-1.99 s, and the last sample
    assert kept["D", 0][-1].tolist() == [1.99 - 5, 0.199]
    titles = figure3.draw_figure3(tmp_path / "fig3.png", data)
    assert titles["D"] == "D  g 1, n0 12: 2/2 reach the goal (paper: 10/10)"
    assert (tmp_path / "fig3.png").is_file()


def test_the_committed_trajectories_are_the_committed_runs_of_each_panel():
    """Every run of panels B-F has its committed path (downsampled), starting at its start and
    ending where the csv says: at the goal for a goal run, with the csv's path length."""
    import numpy as np

    data = panels.figure3_data(None)
    assert len(data["grid"]) == 630
    starts = {"S": (-5.0, 0.0)}
    for kind, runs in (("claims", 30), ("cluttered", 9), ("forest", 5)):
        panel = data[kind]
        assert len(panel.rows) == runs and len(panel.paths) == runs
        for row in panel.rows:
            xy = panel.paths[row["point"], int(row["seed"])]
            start = {"cluttered": plumbing.STARTS, "forest": {"S": "[-24.415, 0]"}}.get(kind)
            expected = (
                [float(v) for v in start[row["point"]].strip("[]").split(",")]
                if start
                else starts["S"]
            )
            assert np.hypot(*(xy[0] - expected)) < 0.05
            # the downsampled path is at most a little shorter than the run's (corners cut)
            length = np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))
            assert 0.9 * float(row["path_length_m"]) < length <= float(row["path_length_m"])


# ------------------------------------------------------- Fig. 3 under either obstacle reading

#: the rule columns' cells of a run, as a study's results.csv holds them
RULE_COLUMNS = ("contact", "camera_touch", "camera_margin", "body_overlap")


def fig3_row(study, point, seed, outcome, **cells):
    gain, threshold = plumbing.POINTS.get(point, (1.0, 12.0))
    row = {"study": study, "candidate": panels.FIG3_CANDIDATE, "point": point, "gain": gain,
           "threshold": threshold, "seed": seed, "outcome": outcome, "path_length_m": 12.0}  # fmt: skip
    return {**row, **cells}


def write_study(folder: Path, name: str, rows: list[dict], rule_columns: bool = True) -> None:
    """``folder/<name>.csv`` as the committed csvs are; without the rule columns where
    ``rule_columns`` is false (a csv from before they were reported)."""
    keys = list(plumbing.COLUMNS) + list(FIELDS) + ["run_dir", "error"]
    if not rule_columns:
        keys = [k for k in keys if k not in RULE_COLUMNS]
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"{name}.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def write_fig3_studies(docs: Path) -> None:
    """Small studies of both readings: physical without forest and with an older cluttered csv
    (no rule columns, S1 ended by a contact); rendered without grid and D, its cluttered and forest rows reporting
    every rule but contact (no physics), one forest row without body_overlap."""
    physical, rendered = panels.FIG3_READINGS["physical"], panels.FIG3_READINGS["rendered"]
    grid = [{"study": physical["grid"], "candidate": panels.FIG3_CANDIDATE, "gain": 1.0,
             "threshold": n0, "seed": seed, "outcome": outcome, "path_length_m": 11.0}
            for n0, seed, outcome in ((0.0, 0, "goal_reached"), (0.0, 1, "goal_reached"),
                                      (20.0, 0, "collision"), (20.0, 1, "goal_reached"))]  # fmt: skip
    write_study(docs, physical["grid"], grid)
    claims = physical["claims"]
    write_study(docs, claims, [
        fig3_row(claims, "B", 0, "goal_reached"), fig3_row(claims, "B", 1, "goal_reached"),
        fig3_row(claims, "C", 0, "collision"), fig3_row(claims, "C", 1, "time_limit"),
        fig3_row(claims, "D", 0, "goal_reached"),
    ])  # fmt: skip
    cluttered = physical["cluttered"]
    write_study(docs, cluttered, [
        fig3_row(cluttered, "S1", 0, "collision", min_camera_clearance_m=0.1,
                 collided_with="contact"),
        fig3_row(cluttered, "S2", 0, "goal_reached", min_camera_clearance_m=0.8),
        fig3_row(cluttered, "S3", 0, "goal_reached", min_camera_clearance_m=0.3),
    ], rule_columns=False)  # fmt: skip
    claims = rendered["claims"]
    write_study(docs, claims, [
        fig3_row(claims, "B", 0, "goal_reached"), fig3_row(claims, "B", 1, "time_limit"),
        fig3_row(claims, "C", 0, "collision"), fig3_row(claims, "C", 1, "collision"),
    ])  # fmt: skip
    cluttered = rendered["cluttered"]
    write_study(docs, cluttered, [
        fig3_row(cluttered, "S1", 0, "goal_reached", obstacles="rendered", contact="", camera_touch=False,
                 camera_margin=True, body_overlap=True, min_camera_clearance_m=0.2),
        fig3_row(cluttered, "S2", 0, "goal_reached", obstacles="rendered", contact="", camera_touch=False,
                 camera_margin=False, body_overlap=False, min_camera_clearance_m=0.7),
        fig3_row(cluttered, "S3", 0, "collision", obstacles="rendered", contact="", camera_touch=True,
                 camera_margin=True, body_overlap=False, min_camera_clearance_m=0.0),
    ])  # fmt: skip
    forest = rendered["forest"]
    write_study(docs, forest, [
        fig3_row(forest, "S", 0, "goal_reached", obstacles="rendered", contact="", camera_touch=False,
                 camera_margin=False, body_overlap="", min_camera_clearance_m=0.6),
        fig3_row(forest, "S", 1, "goal_reached", obstacles="rendered", contact="", camera_touch=False,
                 camera_margin=False, body_overlap=False, min_camera_clearance_m=0.9),
    ])  # fmt: skip


def test_figure3_counts_each_reading_and_panels_e_f_by_the_rule(tmp_path):
    """B-D count by the run's outcome whatever the rule; E and F by the rule: from its column,
    from the camera's clearance (< 0.5 m) for an older csv without camera_margin, and not at
    all where the rows do not report body_overlap."""
    write_fig3_studies(tmp_path)
    Count = panels.Count
    physical = panels.figure3_data(None, committed_dir=tmp_path, obstacles="physical")
    rendered = panels.figure3_data(None, committed_dir=tmp_path, obstacles="rendered")
    assert panels.grid_count(physical["grid"]) == panels.GridCount(4, 2, 2, 1)
    assert rendered["grid"] == []
    for rule in panels.RULES:
        counts = panels.panel_counts(physical, rule)
        assert counts["B"] == Count(2, 2, 0) and counts["D"] == Count(1, 1, 0)
        assert counts["C"] == Count(2, 0, 1)
        assert counts["F"] == Count(0, 0, 0)
        counts = panels.panel_counts(rendered, rule)
        assert (counts["B"], counts["C"], counts["D"]) == (
            Count(2, 1, 0),
            Count(2, 0, 2),
            Count(0, 0, 0),
        )
    by_rule = {rule: panels.panel_counts(physical, rule)["E"] for rule in panels.RULES}
    assert by_rule == {
        "contact_or_touch": Count(3, 2, 1),  # the outcome: the csv has no rule columns
        "camera_margin": Count(3, 1, 2),  # S3 reached the goal 0.3 m from a surface
        # an older physical csv: a link overlaps an obstacle exactly when a contact ends the run
        "body_overlap": Count(3, 2, 1),
    }
    by_rule = {
        rule: (panels.panel_counts(rendered, rule)["E"], panels.panel_counts(rendered, rule)["F"])
        for rule in panels.RULES
    }
    assert by_rule == {
        "contact_or_touch": (Count(3, 2, 1), Count(2, 2, 0)),
        "camera_margin": (Count(3, 1, 2), Count(2, 2, 0)),
        # S1 reached the goal through a cylinder; S3 stopped on a touch, its body clear
        "body_overlap": (Count(3, 1, 1), Count(2, 1, 0, unknown=1)),
    }


def test_figure3_title_and_panels_follow_obstacles_and_rule(tmp_path, monkeypatch, capsys):
    """``figure3 --obstacles --rule`` draws the reading's studies (default: rendered, or the
    main --obstacles), E and F counted by the rule, and says both in the figure's title; a
    panel without its study says which it lacks."""
    import importlib

    write_fig3_studies(tmp_path / "docs")
    monkeypatch.setattr(panels, "DOCS", tmp_path / "docs")
    entry = importlib.import_module("experiments.reproduction")

    def figure(options, main_options=()):  # the printed lines after "wrote ..."
        out = tmp_path / "fig3.png"
        out.unlink(missing_ok=True)
        entry.main([*main_options, "figure3", *options, "--out", str(out)])
        assert out.is_file()
        return capsys.readouterr().out.splitlines()[1:]

    lines = figure([])
    assert lines[0] == (
        "Meyer et al. 2016, Fig. 3, obstacles rendered only; E/F collision: contact or camera "
        "touching"
    )
    assert lines[1] == "A  gain x threshold grid: no runs (grid_rendered)"
    assert lines[2:5] == [
        "B  g 10, n0 0: 1/2 reach the goal (paper: 10/10)",
        "C  g 10, n0 20: 2/2 collide (paper: 10/10)",
        "D  g 1, n0 12: no runs (claims_rendered) (paper: 10/10)",
    ]
    assert lines[5:] == [
        "E  cluttered room: 2/3 reach the goal (paper: 9/9)",
        "F  forest stand-in: 2/2 reach the goal (paper: 5/5)",
    ]
    lines = figure(["--obstacles", "rendered", "--rule", "body_overlap"])
    assert lines[0].endswith(
        "obstacles rendered only; E/F collision: a link overlapping an obstacle"
    )
    assert lines[5:] == [
        "E  cluttered room: 1/3 reach the goal (paper: 9/9)",
        "F  forest stand-in: 1/1 reach the goal (1 rows without body_overlap) (paper: 5/5)",
    ]
    lines = figure(["--obstacles", "physical", "--rule", "camera_margin"])
    assert lines[0] == (
        "Meyer et al. 2016, Fig. 3, obstacles physical; E/F collision: camera within 0.5 m of a "
        "surface"
    )
    assert lines[1] == "A  4 runs (2 points x 2 trials): 1 points reach"
    assert lines[3:6] == [
        "B  g 10, n0 0: 2/2 reach the goal (paper: 10/10)",
        "C  g 10, n0 20: 1/2 collide (paper: 10/10)",
        "D  g 1, n0 12: 1/1 reach the goal (paper: 10/10)",
    ]
    assert lines[6:] == [
        "E  cluttered room: 1/3 reach the goal (paper: 9/9)",
        "F  forest stand-in: no runs (forest_stretched) (paper: 5/5)",
    ]
    lines = figure(["--rule", "body_overlap"], main_options=["--obstacles", "physical"])
    assert lines[0].endswith("obstacles physical; E/F collision: a link overlapping an obstacle")
    # the older physical csv: the contact that ended S1 is its overlap
    assert lines[6] == "E  cluttered room: 2/3 reach the goal (paper: 9/9)"


def test_the_study_modules_import_each_other_without_a_cycle():
    """Every import statement counts, those inside functions too (grimp reads them all)."""
    import graphlib

    import grimp

    graph = grimp.build_graph("experiments.study")
    order = graphlib.TopologicalSorter(
        {m: graph.find_modules_directly_imported_by(m) for m in graph.modules}
    )
    order.static_order()  # raises graphlib.CycleError on a cycle
    assert graph.find_modules_directly_imported_by("experiments.study.plumbing") == set()
