"""Fig. 3A-D, the single cylinder: the reading screen and the claims at B, C, D (``screen``,
``claims``), the gain x threshold grid (``grid``) and its heatmap and findings (``heatmap``).

Points (paper Fig. 3B-D): B = (g 10, n0 0) must reach the goal on long, erratic paths;
C = (g 10, n0 20) must collide; D = (g 1, n0 12) must reach the goal without collision on a
short path (<= 13 m here; the direct path is 10 m).
"""

from __future__ import annotations

import statistics
from pathlib import Path

from experiments.study.plumbing import (
    CANDIDATES,
    POINTS,
    ROOT,
    SHORT_PATH_M,
    SINGLE,
    Study,
    overrides_of,
    read_rows,
    scenario_for,
    study_overrides,
    study_rows,
)


def single_cylinder_jobs(study: str, out: Path, candidates, points, seeds) -> list[dict]:
    jobs = []
    for candidate in candidates:
        for point in points:
            gain, threshold = POINTS[point]
            for seed in seeds:
                jobs.append(
                    {
                        "study": study,
                        "candidate": candidate,
                        "point": point,
                        "gain": gain,
                        "threshold": threshold,
                        "seed": seed,
                        "scenario": scenario_for(candidate, SINGLE, out / study),
                        "run_dir": out / study / candidate / point / f"seed{seed}",
                        "overrides": overrides_of(candidate)
                        + [f"vision.gain={gain}", f"vision.threshold={threshold}"],
                    }
                )
    # long runs first (B wanders for minutes, C collides early): the pool stays busy
    order = {"B": 0, "D": 1, "C": 2}
    return sorted(jobs, key=lambda j: order.get(j["point"], 3))


def score(rows: list[dict]) -> dict[str, dict]:
    """Per (candidate, point): runs, goal count, collision count, mean path of goal runs."""
    table: dict[tuple[str, str], dict] = {}
    for row in rows:
        entry = table.setdefault(
            (row["candidate"], row["point"]), {"runs": 0, "goal": 0, "collision": 0, "paths": []}
        )
        entry["runs"] += 1
        if row["outcome"] == "goal_reached":
            entry["goal"] += 1
            entry["paths"].append(float(row["path_length_m"]))
        elif row["outcome"] == "collision":
            entry["collision"] += 1
    return table


def claims_met(table, candidate: str) -> dict[str, bool]:
    def get(point):
        return table.get((candidate, point))

    b, c, d = get("B"), get("C"), get("D")
    result = {}
    if b:
        result["B"] = b["goal"] == b["runs"]
    if c:
        result["C"] = c["collision"] == c["runs"]
    if d:
        result["D"] = (
            d["goal"] == d["runs"] and bool(d["paths"]) and max(d["paths"]) <= SHORT_PATH_M
        )
    return result


def print_table(rows: list[dict]) -> None:
    table = score(rows)
    candidates = sorted({c for c, _ in table}, key=list(CANDIDATES).index)
    print("| candidate | B: g 10, n0 0 | C: g 10, n0 20 | D: g 1, n0 12 | claims met |")
    print("| --- | --- | --- | --- | --- |")
    for candidate in candidates:
        cells = []
        for point in ("B", "C", "D"):
            entry = table.get((candidate, point))
            if entry is None:
                cells.append("-")
                continue
            paths = entry["paths"]
            path = (
                f", {statistics.median(paths):.1f} m ({min(paths):.1f}-{max(paths):.1f})"
                if paths
                else ""
            )
            other = entry["runs"] - entry["goal"] - entry["collision"]
            cells.append(
                f"{entry['goal']}/{entry['runs']} goal{path}, {entry['collision']} coll."
                + (f", {other} limit" if other else "")
            )
        met = claims_met(table, candidate)
        cells.append(" ".join(p for p, ok in met.items() if ok) or "none")
        print(f"| {candidate} | " + " | ".join(cells) + " |")


def cmd_screen(args) -> None:
    seeds = range(args.seed, args.seed + args.seeds)
    candidates = args.candidates or list(CANDIDATES)
    jobs = single_cylinder_jobs(args.study, args.out, candidates, args.points, seeds)
    if args.stop_time is not None:  # a longer limit than the scenario's 240 s (claim B)
        for job in jobs:
            job["overrides"] = job["overrides"] + [f"stop_time={args.stop_time:g}"]
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)
    print_table(read_rows(study.results))


def cmd_grid(args) -> None:
    gains = [float(g) for g in range(1, 11)] if not args.gains else args.gains
    thresholds = [float(n) for n in range(0, 21)] if not args.thresholds else args.thresholds
    jobs = []
    for gain in gains:
        for threshold in thresholds:
            for trial in range(args.trials):
                seed = args.seed + trial
                point = f"g{gain:g}_n{threshold:g}"
                jobs.append(
                    {
                        "study": args.study,
                        "candidate": args.candidate,
                        "point": point,
                        "gain": gain,
                        "threshold": threshold,
                        "seed": seed,
                        "scenario": scenario_for(args.candidate, SINGLE, args.out / args.study),
                        "run_dir": args.out / args.study / point / f"seed{seed}",
                        "overrides": overrides_of(args.candidate)
                        + [f"vision.gain={gain}", f"vision.threshold={threshold}"],
                    }
                )
    # coarse to fine, trial by trial, so that a study cut short has the whole grid's shape;
    # n0 = 0 (W = 1 whatever the gain: the same run at every g) last
    jobs.sort(key=lambda j: grid_priority(j["gain"], j["threshold"], j["seed"] - args.seed))
    study = Study(args.out, args.study, study_overrides(args))
    study.run(jobs, args.workers)


#: coarse to fine: the coarse grid first (g 1, 4, 7, 10 x n0 0, 4, ..., 20), then the points
#: between
GAIN_ORDER = [1.0, 10.0, 4.0, 7.0, 2.0, 5.0, 8.0, 3.0, 6.0, 9.0]
THRESHOLD_ORDER = [float(n) for n in (0, 20, 4, 8, 12, 16, 2, 6, 10, 14, 18)] + [
    float(n) for n in range(1, 21, 2)
]


def grid_priority(gain: float, threshold: float, trial: int) -> tuple:
    g = GAIN_ORDER.index(gain) if gain in GAIN_ORDER else len(GAIN_ORDER)
    n = THRESHOLD_ORDER.index(threshold) if threshold in THRESHOLD_ORDER else len(THRESHOLD_ORDER)
    return (trial, threshold == 0.0, max(g, n), g + n, gain, threshold)


def cmd_heatmap(args) -> None:
    """Fig. 3A from a grid study's results.csv: the heatmap (orchestrator.sweep.plot_heatmap)
    and a markdown table of the points run (goal path [m], or the outcome)."""
    from orchestrator.sweep import Axis, plot_heatmap

    rows = [
        {
            "gain": float(r["gain"]),
            "threshold": float(r["threshold"]),
            "outcome": r["outcome"],
            "path_length_m": float(r["path_length_m"] or "nan"),
            "seed": int(r["seed"]),
        }
        for r in study_rows(args.out, args.study)
        if args.seeds is None or int(r["seed"]) in args.seeds
    ]
    if not rows:
        raise SystemExit(
            f"{args.study}: no runs" + (f" with seeds {args.seeds}" if args.seeds else "")
        )
    gains = sorted({r["gain"] for r in rows})
    thresholds = sorted({r["threshold"] for r in rows})
    trials = len({r["seed"] for r in rows})

    def ticks(values):  # 1 rather than 1.0 on the axes
        return tuple(int(v) if v.is_integer() else v for v in values)

    axes = [Axis("gain", ticks(gains)), Axis("threshold", ticks(thresholds))]
    plot_heatmap(args.figure, axes, rows, units=["", ""])
    print(f"wrote {args.figure} ({len(rows)} runs, {len(gains)} gains x {len(thresholds)} n0)")
    print("| g \\ n0 | " + " | ".join(f"{t:g}" for t in thresholds) + " |")
    print("| --- " * (len(thresholds) + 1) + "|")
    for gain in gains:
        cells = []
        for threshold in thresholds:
            members = [r for r in rows if r["gain"] == gain and r["threshold"] == threshold]
            cells.append(grid_cell(members, trials))
        print(f"| g = {gain:g} | " + " | ".join(cells) + " |")
    if trials > 1:
        print()
        print("\n".join(grid_findings(rows)))


#: Fig. 3A regions for the outcome counts of grid_findings: name -> (gains, thresholds)
GAIN_BANDS = {"g 1-2": (1, 2), "g 3-5": (3, 5), "g 6-10": (6, 10)}
THRESHOLD_BANDS = {"n0 0": (0, 0), "n0 1-10": (1, 10), "n0 11-14": (11, 14), "n0 15-20": (15, 20)}


def grid_findings(rows: list[dict]) -> list[str]:
    """What a several-trial Fig. 3A grid says, as markdown lines: which points collide in every
    trial, how often the trials agree, the outcome counts per region (goal / time limit /
    collision), the paper's operating point (g 1, n0 12) and the shortest goal paths. ``rows``
    as cmd_heatmap builds them (gain, threshold, outcome, path_length_m, seed)."""
    seeds = sorted({r["seed"] for r in rows})
    points: dict[tuple[float, float], dict[int, dict]] = {}
    for r in rows:
        points.setdefault((r["gain"], r["threshold"]), {})[r["seed"]] = r
    complete = {p: runs for p, runs in points.items() if len(runs) == len(seeds)}
    lines = [f"- {len(rows)} runs; {len(complete)} of {len(points)} points have all "
             f"{len(seeds)} trials (seeds {', '.join(map(str, seeds))})"]  # fmt: skip
    always = sorted(p for p, runs in complete.items()
                    if all(r["outcome"] == "collision" for r in runs.values()))  # fmt: skip
    lines.append(
        f"- collide in every trial: {len(always)} points: "
        + (", ".join(f"g {g:g} / n0 {n:g}" for g, n in always) or "none")
    )
    agree = sum(len({r["outcome"] for r in runs.values()}) == 1 for runs in complete.values())
    lines.append(f"- every trial the same outcome: {agree} of {len(complete)} complete points")
    if len(seeds) >= 2:
        first, second = seeds[:2]
        both = [runs for runs in points.values() if first in runs and second in runs]
        same = sum(runs[first]["outcome"] == runs[second]["outcome"] for runs in both)
        lines.append(f"- seeds {first} and {second} agree at {same} of {len(both)} points")
    lines.append("")
    lines.append("| region (goal / limit / collision) | " + " | ".join(THRESHOLD_BANDS) + " |")
    lines.append("| --- " * (len(THRESHOLD_BANDS) + 1) + "|")
    for band, (g_low, g_high) in GAIN_BANDS.items():
        cells = []
        for n_low, n_high in THRESHOLD_BANDS.values():
            members = [r for r in rows if g_low <= r["gain"] <= g_high
                       and n_low <= r["threshold"] <= n_high]  # fmt: skip
            counts = [sum(r["outcome"] == o for r in members)
                      for o in ("goal_reached", "time_limit", "collision")]  # fmt: skip
            cells.append(" / ".join(map(str, counts)))
        lines.append(f"| {band} | " + " | ".join(cells) + " |")
    lines.append("")
    operating = points.get((1.0, 12.0), {})
    if operating:
        lines.append(
            "- g 1 / n0 12: "
            + ", ".join(_outcome_text(operating[seed]) for seed in sorted(operating))
        )
    goals = sorted((r for r in rows if r["outcome"] == "goal_reached"),
                   key=lambda r: r["path_length_m"])  # fmt: skip
    lines.append(
        "- shortest goal paths: "
        + ", ".join(
            f"{r['path_length_m']:.1f} m (g {r['gain']:g} / n0 {r['threshold']:g}, "
            f"seed {r['seed']})"
            for r in goals[:3]
        )  # fmt: skip
    )
    return lines


def _outcome_text(row: dict) -> str:
    if row["outcome"] == "goal_reached":
        return f"goal {row['path_length_m']:.1f} m (seed {row['seed']})"
    return f"{row['outcome']} (seed {row['seed']})"


def grid_cell(members: list[dict], trials: int = 1) -> str:
    """One grid point's table cell. One trial per point: its goal path [m], ``x`` (collision)
    or ``limit`` (240 s without the goal). Several (``trials`` > 1): the mean goal path with
    goals/trials run, then ``xK`` for K collisions; ``limit (n)`` when none of the n trials run
    reached the goal or collided."""
    if not members:
        return ""
    goals = [r["path_length_m"] for r in members if r["outcome"] == "goal_reached"]
    collisions = sum(r["outcome"] == "collision" for r in members)
    if trials == 1:
        return f"{goals[0]:.1f}" if goals else ("x" if collisions else "limit")
    parts = [f"{statistics.mean(goals):.1f} ({len(goals)}/{len(members)})"] if goals else []
    if collisions:
        parts.append(f"x{collisions}/{len(members)}" if not goals else f"x{collisions}")
    return " ".join(parts) or f"limit ({len(members)})"


def add_screen_and_claims(sub) -> None:
    for name in ("screen", "claims"):
        p = sub.add_parser(name)
        p.add_argument("--candidates", nargs="*", choices=list(CANDIDATES))
        p.add_argument("--points", nargs="*", default=["B", "C", "D"], choices=list(POINTS))
        p.add_argument("--seeds", type=int, default=3)
        p.add_argument("--study", default=name)
        p.add_argument("--stop-time", type=float, help="simulated-time limit [s] (default: 240)")
        p.set_defaults(func=cmd_screen)


def add_grid(sub) -> None:
    p = sub.add_parser("grid")
    p.add_argument("--candidate", required=True, choices=list(CANDIDATES))
    p.add_argument("--gains", nargs="*", type=float)
    p.add_argument("--thresholds", nargs="*", type=float)
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--study", default="grid")
    p.set_defaults(func=cmd_grid)


def add_heatmap(sub) -> None:
    p = sub.add_parser("heatmap")
    p.add_argument("--study", default="grid")
    p.add_argument("--figure", type=Path, default=ROOT / "runs" / "fig3a.png")
    p.add_argument("--seeds", nargs="*", type=int, help="only these trials' seeds (default: all)")
    p.set_defaults(func=cmd_heatmap)
