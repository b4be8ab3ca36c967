"""What a study's run folders hold beyond its csv rows: the collisions' anatomy (``anatomy``:
the obstacle, its radius, the vision phase and the camera's clearance at the end) and each
point's trajectories (``trajectories``: one figure per candidate and point)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import hector
from experiments.study.plumbing import Study, read_rows, study_rows


def collision_anatomy(run_dir: Path) -> dict:
    """What a collision run hit and how: the obstacle and its radius, the vision phase at the
    end (translation or rotation on the spot), the camera's clearance from that obstacle's
    surface then, the simulated time and path. From the run's summary and recording alone.
    The obstacle is the one the camera rule names, or, for a physical contact, the one the
    dynamics reports touching at the end (``collision_obstacle``), which need not be the one
    the camera came nearest to during the run."""
    import json

    from components.sdk.problems import ProblemsError
    from components.world.reader import parse_world
    from orchestrator.recording.mcap_file import read_metadata

    run = hector.load_run(run_dir)
    summary = run.summary
    scenario = read_metadata(run.recording)["scenario"]
    resolved = json.loads(scenario["resolved"])
    # meshes (the forest's trunks) are named relative to the scenario's folder
    world, problems = parse_world(resolved["world"], base_dir=Path(scenario["file"]).parent)
    if problems:
        raise ProblemsError(problems)
    name = summary.get("collided_with")
    if name in (None, "", "contact"):  # physical contact: what the dynamics touched last
        touched = run.signals("dynamics.collision_obstacle").values
        index = int(np.ravel(touched[-1])[0]) if len(touched) else -1
        name = world.obstacle_names()[index] if index >= 0 else summary.get("nearest_obstacle")
    cylinder = next((c for c in world.cylinders if c.name == name), None)
    camera = run.signals("dynamics.camera_pose").values[-1]
    clearance = (
        math.hypot(camera[0] - cylinder.center[0], camera[1] - cylinder.center[1]) - cylinder.radius
        if cylinder is not None
        else float("nan")
    )
    phase = [int(value) for value in np.ravel(run.signals("vision.phase").values)]
    return {
        "obstacle": name,
        "radius_m": cylinder.radius if cylinder is not None else float("nan"),
        "phase": "rotation" if phase and phase[-1] == 1 else "translation",
        "camera_clearance_m": clearance,
        "t_s": summary["simulated_time_s"],
        "path_m": summary["path_length_m"],
    }


def cmd_anatomy(args) -> None:
    """Per collision run of a study: obstacle, radius, phase, camera clearance (markdown), and
    the counts: collisions while turning on the spot, and with a thin cylinder (r < 0.5 m)."""
    study = Study(args.out, args.study)
    rows = [r for r in read_rows(study.results) if r["outcome"] == "collision"]
    print("| candidate | point | seed | obstacle (r) | phase | camera clearance | t | path |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    anatomies = []
    missing = []  # rows whose run folder is not here (only the csv was kept or copied)
    for row in rows:
        run_dir = study.folder.joinpath(*study.run_key(row["run_dir"]))
        if not (run_dir / "summary.json").is_file() or not (run_dir / "recording.mcap").is_file():
            missing.append(row["point"] if row["point"] else row["seed"])
            continue
        a = collision_anatomy(run_dir)
        anatomies.append(a)
        print(
            f"| {row['candidate']} | {row['point']} | {row['seed']} | {a['obstacle']} "
            f"({a['radius_m']:.2f} m) | {a['phase']} | {a['camera_clearance_m']:.2f} m | "
            f"{a['t_s']:.1f} s | {a['path_m']:.1f} m |"
        )
    rotating = sum(a["phase"] == "rotation" for a in anatomies)
    thin = sum(a["radius_m"] < 0.5 for a in anatomies)
    print(
        f"\n{len(anatomies)} collisions: {rotating} while turning on the spot, "
        f"{thin} with a cylinder of r < 0.5 m"
    )
    if missing:
        print(
            f"left out {len(missing)} collision runs whose run folder is not under "
            f"{study.folder} (only their csv rows are): {', '.join(missing)}"
        )


def cmd_trajectories(args) -> None:
    """One figure per (candidate, point) of a study: its trials' body paths (as Fig. 3B-F),
    ``<figures>/<point>_<candidate>.png`` (default: the study's folder's ``figures/``, so the
    committed ones in docs/reproduction/ change only when ``--figures`` names that folder). A
    study without results, or whose run folders are not here, is one line."""
    import shutil
    import tempfile

    from orchestrator.sweep import plot_point_trajectories

    rows = study_rows(args.out, args.study)
    study = Study(args.out, args.study)
    groups: dict[tuple[str, str], list[dict]] = {}
    missing = 0
    for row in rows:
        row = {**row, "run_dir": str(study.folder.joinpath(*study.run_key(row["run_dir"])))}
        if not all(
            (Path(row["run_dir"]) / f).is_file() for f in ("trajectory.csv", "recording.mcap")
        ):
            missing += 1
            continue
        groups.setdefault((row["candidate"], row["point"]), []).append(row)
    if missing:
        print(f"left out {missing} runs whose run folder is not under {study.folder}")
    if not groups:
        raise SystemExit(f"error: none of {args.study}'s run folders is under {study.folder}")
    figures = args.figures if args.figures is not None else study.folder / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    for (candidate, point), rows in sorted(groups.items()):
        rows.sort(key=lambda r: int(r["seed"]))
        with tempfile.TemporaryDirectory() as tmp:
            plot_point_trajectories(Path(tmp), rows, {"candidate": candidate, "point": point})
            target = figures / f"{point}_{candidate}.png"
            shutil.copyfile(Path(tmp) / "trajectories.png", target)
        print(f"wrote {target} ({len(rows)} runs)")


def add_trajectories(sub) -> None:
    p = sub.add_parser("trajectories")
    p.add_argument("--study", required=True)
    p.add_argument(
        "--figures",
        type=Path,
        help="the folder of the figures (default: the study's figures/; the committed ones: "
        "docs/reproduction)",
    )
    p.set_defaults(func=cmd_trajectories)


def add_anatomy(sub) -> None:
    p = sub.add_parser("anatomy")
    p.add_argument("--study", required=True)
    p.set_defaults(func=cmd_anatomy)
