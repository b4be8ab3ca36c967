"""Fig. 3E/F and the random worlds: the cluttered room (``cluttered``), the forest stand-in
(``forest``), the cluttered room's random layouts (``worlds``) and two of those studies paired
layout by layout (``paired``), and the markdown table of any study (``table``).

These runs stop on physical contact or the camera touching an obstacle
(:data:`~experiments.study.plumbing.CLUTTER_RULES`); every other collision rule is reported.
"""

from __future__ import annotations

import math
from pathlib import Path

from experiments.study.plumbing import (
    CANDIDATES,
    CLUTTER_RULES,
    CLUTTERED,
    FOREST,
    STARTS,
    Study,
    csv_rows,
    num,
    overrides_of,
    read_rows,
    scenario_for,
    study_overrides,
    study_rows,
    wilson_interval,
)
from experiments.study.readings import paired_readings
from experiments.study.single_cylinder import print_table


def cmd_cluttered(args) -> None:
    """Fig. 3E: starts S1-S3 x trials; the run stops on physical contact or the camera touching
    an obstacle (:data:`CLUTTER_RULES`); every other rule is reported."""
    jobs = []
    for candidate in args.candidates or ["negated_gamma"]:
        for start, position in STARTS.items():
            for trial in range(args.trials):
                seed = args.seed + trial
                jobs.append(
                    {
                        "study": args.study,
                        "candidate": candidate,
                        "point": start,
                        "gain": 1.0,
                        "threshold": 12.0,
                        "start": start,
                        "seed": seed,
                        "scenario": scenario_for(candidate, CLUTTERED, args.out / args.study),
                        "run_dir": args.out / args.study / candidate / start / f"seed{seed}",
                        "overrides": overrides_of(candidate)
                        + [f"world.start.position={position}", CLUTTER_RULES],
                    }
                )
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_cluttered(read_rows(study.results))


def cmd_forest(args) -> None:
    """Fig. 3F stand-in: trials from the one start; contact-only stop, as for cluttered."""
    jobs = []
    for candidate in args.candidates or ["opposite_comanv"]:
        for trial in range(args.trials):
            seed = args.seed + trial
            jobs.append(
                {
                    "study": args.study,
                    "candidate": candidate,
                    "point": "S",
                    "gain": 1.0,
                    "threshold": 12.0,
                    "start": "S",
                    "seed": seed,
                    "scenario": scenario_for(candidate, FOREST, args.out / args.study),
                    "run_dir": args.out / args.study / candidate / f"seed{seed}",
                    "overrides": overrides_of(candidate) + [CLUTTER_RULES],
                }
            )
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_cluttered(read_rows(study.results))


def cmd_worlds(args) -> None:
    """Random cluttered worlds: the cluttered room with layout seeds 0..N-1 (start S2), one run
    each, for every candidate; contact-only stop, camera rule from the clearance."""
    jobs = []
    for candidate in args.candidates or ["negated_gamma", "opposite_comanv"]:
        for world_seed in range(args.first, args.first + args.worlds):
            jobs.append(
                {
                    "study": args.study,
                    "candidate": candidate,
                    "point": f"world{world_seed}",
                    "gain": 1.0,
                    "threshold": 12.0,
                    "start": "S2",
                    "seed": args.seed,
                    "scenario": scenario_for(candidate, CLUTTERED, args.out / args.study),
                    "run_dir": args.out / args.study / candidate / f"world{world_seed}",
                    "overrides": overrides_of(candidate)
                    + [f"world.random_cylinders.seed={world_seed}", CLUTTER_RULES],
                }
            )
    # interleave the candidates so that a study cut short has both
    jobs.sort(key=lambda j: (j["point"], j["candidate"]))
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_worlds(read_rows(study.results))


def print_worlds(rows: list[dict]) -> None:
    print("| candidate | worlds | goal (contact rule) | 95 % CI | goal (camera rule) | 95 % CI |")
    print("| --- | --- | --- | --- | --- | --- |")
    for candidate in sorted({r["candidate"] for r in rows}, key=list(CANDIDATES).index):
        mine = [r for r in rows if r["candidate"] == candidate]
        contact = sum(r["outcome"] == "goal_reached" for r in mine)
        camera = sum(
            r["outcome"] == "goal_reached" and float(r["min_camera_clearance_m"]) >= 0.5
            for r in mine
        )
        n = len(mine)
        cells = []
        for k in (contact, camera):
            low, high = wilson_interval(k, n)
            cells += [f"{k}/{n} = {100 * k / n:.0f} %", f"{100 * low:.0f}-{100 * high:.0f} %"]
        print(f"| {candidate} | {n} | " + " | ".join(cells) + " |")


def paired_worlds(rows_a: list[dict], rows_b: list[dict], camera_rule: bool = False) -> dict:
    """Goal outcomes of two random-world studies on their common layouts (``point``):
    counts of layouts where both, only the first, only the second or neither reached the goal
    (contact rule, or also keeping the 0.5 m camera margin), and the exact McNemar p
    (:func:`~experiments.study.readings.paired_readings` by that rule)."""
    r = paired_readings(rows_a, rows_b, "camera_margin" if camera_rule else "contact_or_touch")
    keys = ("both", "only_first", "only_second", "neither", "p")
    return {"layouts": r["pairs"], **{key: r[key] for key in keys}}


def cmd_paired(args) -> None:
    """Pair a random-world study's runs (``--study``, one candidate) with another's
    (``--against`` csv, its ``--against-candidate``) layout by layout."""
    mine = study_rows(args.out, args.study)
    against = csv_rows(args.against)
    other = [r for r in against if r["candidate"] == args.against_candidate]
    if not other:
        found = ", ".join(sorted({r["candidate"] for r in against})) or "no runs"
        raise SystemExit(
            f"error: {args.against} has no runs of --against-candidate "
            f"{args.against_candidate!r} (it has: {found})"
        )
    for rule, camera in (("contact rule", False), ("camera rule", True)):
        r = paired_worlds(mine, other, camera)
        print(
            f"{rule}: {r['layouts']} layouts: both {r['both']}, only {args.study} "
            f"{r['only_first']}, only {args.against_candidate} {r['only_second']}, neither "
            f"{r['neither']}; exact McNemar p = {r['p']:.3g}"
        )


def print_cluttered(rows: list[dict]) -> None:
    """One line per run: the outcome by the run's own stop rule (contact or the camera
    touching), the 0.5 m camera rule, and where the csv has it, the body's overlap."""
    print(
        "| candidate | start | seed | outcome (contact or camera touching) | camera rule (0.5 m) "
        "| body overlap | path [m] |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for row in rows:
        clearance = float(row["min_camera_clearance_m"] or math.inf)
        camera = "collision" if clearance < 0.5 else row["outcome"]
        overlap = str(row.get("body_overlap") or "").lower()
        if overlap == "true":
            overlap = (
                f"{float(row['body_overlap_max_m']):.2f} m, {float(row['body_overlap_s']):.2f} s"
            )
        elif overlap == "false":
            overlap = "none"
        else:
            overlap = "-"
        print(
            f"| {row['candidate']} | {row['point']} | {row['seed']} | {row['outcome']} | "
            f"{camera} (min {clearance:.2f} m) | {overlap} | {num(row['path_length_m'])} |"
        )


def cmd_table(args) -> None:
    rows = study_rows(args.out, args.study)
    if rows and rows[0]["point"].startswith("world"):
        print_worlds(rows)
    elif rows and rows[0]["scenario"].startswith(("cluttered", "forest")):
        print_cluttered(rows)
    else:
        print_table(rows)


def add_cluttered(sub) -> None:
    p = sub.add_parser("cluttered")
    p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--study", default="cluttered")
    p.set_defaults(func=cmd_cluttered)


def add_forest(sub) -> None:
    p = sub.add_parser("forest")
    p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--study", default="forest")
    p.set_defaults(func=cmd_forest)


def add_worlds(sub) -> None:
    p = sub.add_parser("worlds")
    p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
    p.add_argument("--worlds", type=int, default=100)
    p.add_argument("--first", type=int, default=0, help="first layout seed")
    p.add_argument("--study", default="worlds")
    p.set_defaults(func=cmd_worlds)


def add_paired(sub) -> None:
    p = sub.add_parser("paired")
    p.add_argument("--study", required=True)
    p.add_argument("--against", type=Path, required=True, help="another study's results.csv")
    p.add_argument("--against-candidate", required=True)
    p.set_defaults(func=cmd_paired)


def add_table(sub) -> None:
    p = sub.add_parser("table")
    p.add_argument("--study", required=True)
    p.set_defaults(func=cmd_table)
