"""Fig. 3A-F in one figure (``figure3``), under either reading of where the obstacles live
(``--obstacles``: the studies of :data:`~experiments.study.panels.FIG3_READINGS`) and with the
collision rule of panels E and F (``--rule``: :data:`~experiments.study.panels.RULES`), from
the committed csvs and trajectories (seconds) or from a fresh run of the B-F studies."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import hector
from experiments.study.clutter import cmd_cluttered, cmd_forest
from experiments.study.panels import (
    CLUTTER_PANELS,
    DEFAULT_READING,
    DEFAULT_RULE,
    FIG3_CANDIDATE,
    FIG3_READINGS,
    FIG3_STUDIES,
    RULES,
    TRAJECTORIES,
    PanelData,
    classify,
    figure3_data,
    figure3_titles,
    grid_table,
)
from experiments.study.plumbing import CLUTTERED, FOREST, ROOT, SINGLE, STARTS
from experiments.study.single_cylinder import cmd_screen

COMMAND = "python experiments/reproduction.py"
#: each trajectory panel's scenario and starts (the label the trajectories' point names)
PANEL_SCENES = {
    "claims": (SINGLE, {"S": "[-5, 0]"}),
    "cluttered": (CLUTTERED, STARTS),
    "forest": (FOREST, {"S": "[-24.415, 0]"}),
}


def _draw_heatmap(axis, figure, rows: list[dict]) -> None:
    """Fig. 3A: mean path length of the goal-reaching runs per (g, n0) (a point counts when
    every trial reached the goal, as orchestrator.sweep's heatmap); collision points white
    with a black x (any trial collided), time-limit points white with a grey circle."""
    import matplotlib

    from orchestrator.sweep import mean_path_lengths, point_outcomes

    axes, table_rows = grid_table(rows)
    gains, thresholds = axes[0].values, axes[1].values
    table = mean_path_lengths(axes, table_rows)
    cells = point_outcomes(axes, table_rows)
    colours = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    image = axis.imshow(np.ma.masked_invalid(table), origin="lower", aspect="auto", cmap=colours)
    for kind, style in {
        "collision": {"marker": "x", "color": "black", "ms": 4},
        "no_goal": {"marker": "o", "color": "0.4", "mfc": "none", "ms": 4},
        "failed": {"marker": "s", "color": "red", "mfc": "none", "ms": 4},
    }.items():
        where = [(j, i) for (i, j), cell in cells.items() if cell == kind]
        if where:
            xs, ys = zip(*where, strict=True)
            axis.plot(xs, ys, ls="none", mew=1.0, **style)
    axis.set_xticks(range(0, len(thresholds), 4), [f"{t:g}" for t in thresholds[::4]])
    axis.set_yticks(range(len(gains)), [f"{g:g}" for g in gains])
    axis.set_xlabel("threshold n0")
    axis.set_ylabel("gain g")
    figure.colorbar(image, ax=axis, label="mean path to the goal [m]", fraction=0.046)


def _draw_world(axis, scenario: Path, overrides: list[str] | None = None) -> None:
    """The scene from above: room, cylinders (and the camera's collision circle where the
    scenario has a margin), the forest's trunks (their vertices within 0.3 m of the ground),
    start S and goal G."""
    from matplotlib.patches import Circle, Rectangle

    from components.world import mesh_vertices_world

    world = hector.load_scenario(scenario, set=overrides).world
    if world.room is not None:
        hx, hy = world.room.half_extents
        cx, cy = world.room.center
        axis.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fill=False, lw=1.0))
    for cylinder in world.cylinders:
        axis.add_patch(Circle(cylinder.center, cylinder.radius, color="0.35", lw=0))
        if world.collision_margin > 0:
            margin = cylinder.radius + world.collision_margin
            axis.add_patch(Circle(cylinder.center, margin, fill=False, ls="--", lw=0.8))
    for mesh in world.meshes:
        vertices = mesh_vertices_world(mesh)
        low = vertices[vertices[:, 2] < 0.3]
        axis.plot(low[:, 0], low[:, 1], ",", color="0.35")
    if world.goal is not None:
        axis.plot(*world.goal.position, "k*", ms=9)
        axis.annotate("G", world.goal.position, xytext=(4, 4), textcoords="offset points")
    axis.set_aspect("equal")
    axis.tick_params(labelsize=7)


def _draw_paths(axis, panel: PanelData, starts: dict[str, str], rule: str | None) -> int:
    """Each run's body path by :func:`~experiments.study.panels.classify` under ``rule`` (goal:
    solid; collision: dotted, ending in an x where the collision stopped the run; otherwise
    dashed); the start of each point; the number of paths drawn."""
    colours = matplotlib_colours(len(panel.rows))
    drawn = 0
    for index, row in enumerate(sorted(panel.rows, key=lambda r: (r["point"], int(r["seed"])))):
        xy = panel.paths.get((row["point"], int(row["seed"])))
        if xy is None or not len(xy):
            continue
        style = {"goal": "-", "collision": ":"}.get(classify(row, rule), "--")
        axis.plot(xy[:, 0], xy[:, 1], style, lw=1.0, color=colours[index])
        if row["outcome"] == "collision":
            axis.plot(*xy[-1], "x", color=colours[index], ms=5)
        drawn += 1
    for label, text in starts.items():
        x, y = (float(v) for v in text.strip("[]").split(","))
        axis.plot(x, y, "ks", ms=4)
        axis.annotate(label, (x, y), xytext=(-4, 5), textcoords="offset points", ha="right")
    return drawn


def matplotlib_colours(n: int) -> list:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def _missing(axis, what: str, how: str) -> None:
    axis.text(
        0.5,
        0.5,
        f"{what} not in the repository:\n{how}",
        transform=axis.transAxes,
        ha="center",
        va="center",
        fontsize=7,
        bbox={"facecolor": "white", "edgecolor": "0.5"},
    )


def fresh_hint(obstacles: str) -> str:
    """The command that runs a reading's B-F studies and draws them."""
    flag = "" if obstacles == DEFAULT_READING else f" --obstacles {obstacles}"
    return f"{COMMAND} figure3{flag} --fresh\n(runs the study, then draws it)"


def grid_hint(obstacles: str) -> str:
    """The commands that run a reading's grid study (not part of ``--fresh``) and draw it."""
    run_flag = "" if obstacles == "physical" else f" --obstacles {obstacles}"
    draw_flag = "" if obstacles == DEFAULT_READING else f" --obstacles {obstacles}"
    return (
        f"{COMMAND}{run_flag} grid\n--candidate {FIG3_CANDIDATE} --trials 3 "
        f"--study {FIG3_READINGS[obstacles]['grid']}\n(about 2.3 h at 2 workers), then "
        f"figure3{draw_flag} --from-runs"
    )


def _draw_trajectory_panel(axis, panel: PanelData, kind: str, rule, obstacles: str) -> None:
    """One of B-F: the scene, the paths, and a note where the study or its paths are missing.
    ``rule`` None: the scenario's own rule (B-D)."""
    scenario, starts = PANEL_SCENES[kind]
    if kind == "claims":
        _draw_world(axis, scenario)
    else:  # the 0.5 m margin drawn only where it is the rule counted
        _draw_world(
            axis, scenario, [] if rule == "camera_margin" else ["world.collision_margin=0.0"]
        )
    drawn = _draw_paths(axis, panel, starts, rule)
    n = len(panel.rows)
    if not n:
        _missing(axis, f"the {FIG3_READINGS[obstacles][kind]} study", fresh_hint(obstacles))
    elif not drawn:
        _missing(axis, f"the {n} trajectories", fresh_hint(obstacles))


def draw_figure3(
    path: Path, data: dict, obstacles: str = "physical", rule: str = DEFAULT_RULE
) -> dict[str, str]:
    """Fig. 3 as the paper lays it out (A the grid; B-D the single cylinder; E the cluttered
    room; F the forest stand-in) for ``data`` of one reading (``obstacles``), E and F counted
    by ``rule``; each title with its count (:func:`~experiments.study.panels.figure3_titles`);
    returns the titles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    titles = figure3_titles(data, obstacles, rule)
    figure, grid = plt.subplots(2, 3, figsize=(15, 10), dpi=100)
    axes = dict(zip("ABCDEF", grid.ravel(), strict=True))
    if data["grid"]:
        _draw_heatmap(axes["A"], figure, data["grid"])
    else:
        _missing(axes["A"], "the grid study", grid_hint(obstacles))
    claims: PanelData = data["claims"]
    for point in ("B", "C", "D"):
        panel = PanelData([r for r in claims.rows if r["point"] == point], claims.paths)
        _draw_trajectory_panel(axes[point], panel, "claims", None, obstacles)
    for letter, (kind, _) in CLUTTER_PANELS.items():
        _draw_trajectory_panel(axes[letter], data[kind], kind, rule, obstacles)
    for letter, axis in axes.items():
        axis.set_title(titles[letter], fontsize=9, loc="left")
    figure.suptitle(titles["suptitle"], fontsize=10)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    plt.close(figure)
    return titles


def run_fresh(args, obstacles: str) -> None:
    """Run one reading's B-F studies under ``args.out`` (about 25 min at 2 workers), named as
    ``--study KIND=NAME`` names them (default: the reading's own names)."""
    studies = {**FIG3_READINGS[obstacles], **study_names(args.study)}
    # physical is the scenarios' own reading: no override unless the main --obstacles names it
    runs_obstacles = obstacles if (args.obstacles or obstacles != "physical") else None
    base = {
        **vars(args),
        "obstacles": runs_obstacles,
        "candidates": [FIG3_CANDIDATE],
        "stop_time": None,
    }
    cmd_screen(
        argparse.Namespace(
            **{**base, "points": ["B", "C", "D"], "seeds": 10, "study": studies["claims"]}
        )
    )
    cmd_cluttered(argparse.Namespace(**{**base, "trials": 3, "study": studies["cluttered"]}))
    cmd_forest(argparse.Namespace(**{**base, "trials": 5, "study": studies["forest"]}))


def cmd_figure3(args) -> None:
    """Fig. 3A-F in one figure, from the committed csvs and trajectories (seconds), or with
    ``--fresh`` from a new run of the reading's B-F studies under ``--out`` (about 25 min at 2
    workers; A stays the committed grid unless ``--out`` holds the reading's grid study)."""
    obstacles = args.figure_obstacles or args.obstacles or DEFAULT_READING
    if args.fresh:
        run_fresh(args, obstacles)
    source = args.out if args.fresh or args.from_runs else None
    save_to = TRAJECTORIES if args.save_trajectories else None
    data = figure3_data(source, save_to, obstacles=obstacles, studies=study_names(args.study))
    titles = draw_figure3(args.figure, data, obstacles, args.rule)
    print(f"wrote {args.figure}")
    print(titles["suptitle"].splitlines()[0])
    for letter in "ABCDEF":
        print(titles[letter])


def study_names(items: list[str] | None) -> dict[str, str]:
    """``--study KIND=NAME`` items as {kind: name}; a kind that is none of the panels' or an
    item without ``=`` ends the command with one line."""
    names = {}
    for item in items or []:
        kind, sep, name = item.partition("=")
        if not sep or kind not in FIG3_STUDIES or not name:
            kinds = ", ".join(FIG3_STUDIES)
            raise SystemExit(f"error: --study {item!r}: give KIND=NAME, KIND one of {kinds}")
        names[kind] = name
    return names


def add_figure3(sub) -> None:
    p = sub.add_parser("figure3", help="Fig. 3A-F in one figure (committed data: seconds)")
    p.add_argument(
        "--out",
        dest="figure",
        type=Path,
        default=ROOT / "runs" / "fig3.png",
        help="the figure (default runs/fig3.png; the committed one: docs/fig3.png)",
    )
    p.add_argument(
        "--obstacles",
        dest="figure_obstacles",
        choices=tuple(FIG3_READINGS),
        help="which reading's studies the panels draw: physical ("
        + ", ".join(FIG3_READINGS["physical"].values())
        + ") or rendered ("
        + ", ".join(FIG3_READINGS["rendered"].values())
        + f"); default: the main --obstacles, else {DEFAULT_READING}",
    )
    p.add_argument(
        "--rule",
        choices=tuple(RULES),
        default=DEFAULT_RULE,
        help="what counts a run of panels E and F as a collision: contact_or_touch (the runs' "
        "stop rule: physical contact or the camera touching a surface; default), camera_margin "
        "(the camera within 0.5 m of a surface, Fig. 3A-D's rule) or body_overlap (a link "
        "overlapping an obstacle)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="first run the reading's B-F studies under the main --out (~25 min)",
    )
    p.add_argument(
        "--from-runs",
        action="store_true",
        help="draw from the studies' run folders under the main --out instead of the csvs",
    )
    p.add_argument(
        "--study",
        action="append",
        metavar="KIND=NAME",
        help="with --fresh or --from-runs: the study under the main --out that a panel runs "
        "or draws, by kind ("
        + ", ".join(FIG3_STUDIES)
        + "; repeatable), e.g. claims=my_claims; default: the reading's own study names",
    )
    p.add_argument(
        "--save-trajectories",
        action="store_true",
        help="with --fresh/--from-runs: write the runs' downsampled paths that agree with the "
        "committed rows to docs/reproduction/trajectories/",
    )
    p.set_defaults(func=cmd_figure3)
