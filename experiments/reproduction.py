"""The reproduction study of Meyer et al. 2016, Fig. 3 (docs/reproduction.md has the results).

Every run is one :func:`hector.run` (in-process, images left out of the recording, each in a
child process of its own: ``isolate=True``); rows are appended to ``<out>/<study>/results.csv``
as runs finish, and a rerun of the same command skips the runs already in that file, so a
study cut short resumes where it stopped.

    python experiments/reproduction.py figure3 --out docs/fig3.png   # Fig. 3A-F, committed data

    python experiments/reproduction.py screen  --seeds 3     # every candidate reading at B, C, D
    python experiments/reproduction.py claims  --candidates opposite_comanv --seeds 10
    python experiments/reproduction.py grid    --candidate opposite_comanv --trials 3
    python experiments/reproduction.py cluttered --candidates opposite_comanv --trials 3
    python experiments/reproduction.py forest  --candidates opposite_comanv --trials 5
    python experiments/reproduction.py worlds  --worlds 100   # random cluttered worlds, S2
    python experiments/reproduction.py posture --seeds 20    # initial heading spread
    python experiments/reproduction.py table   --study screen   # markdown tables of a study

Points (paper Fig. 3B-D, single cylinder): B = (g 10, n0 0) must reach the goal on long,
erratic paths; C = (g 10, n0 20) must collide; D = (g 1, n0 12) must reach the goal without
collision on a short path (<= 13 m here; the direct path is 10 m).

This file is the command line only: the commands live in experiments/study/ (one module per
command group, their plumbing in experiments/study/plumbing.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from experiments.study import (  # noqa: E402
    clutter,
    figure3,
    posture,
    readings,
    run_folders,
    single_cylinder,
)

#: the subcommands, in the order ``--help`` lists them
COMMANDS = (
    single_cylinder.add_screen_and_claims,
    single_cylinder.add_grid,
    single_cylinder.add_heatmap,
    clutter.add_cluttered,
    clutter.add_forest,
    clutter.add_worlds,
    clutter.add_paired,
    readings.add_readings,
    readings.add_overlaps,
    run_folders.add_trajectories,
    run_folders.add_anatomy,
    posture.add_posture,
    clutter.add_table,
    figure3.add_figure3,
)


def parser() -> argparse.ArgumentParser:
    """The study's options (before the command) and every command's own."""
    main_parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    main_parser.add_argument("--out", type=Path, default=ROOT / "runs" / "reproduction")
    main_parser.add_argument("--workers", type=int, default=2)
    main_parser.add_argument("--seed", type=int, default=0)
    main_parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an override added to every run of the study (repeatable; name the study after it)",
    )
    main_parser.add_argument(
        "--obstacles",
        choices=("physical", "rendered"),
        help="where every run's obstacles live (world.obstacles; default: the scenario's, "
        "physical); name the study after it",
    )
    sub = main_parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return main_parser


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
