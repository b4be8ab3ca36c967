"""What several commands share: a scenario's arguments, and the scenario loaded with them."""

from __future__ import annotations

import argparse


def add_scenario_arguments(parser: argparse.ArgumentParser, with_seed: bool = False) -> None:
    """``SCENARIO`` and ``--set`` (and ``--seed``, for the commands that run or check one)."""
    parser.add_argument("scenario", help="scenario YAML file")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override: stop_time=5 (top-level field) or vision.gain=2 (parameter of a component)",
    )
    if with_seed:  # checked with the scenario (an integer 0 .. 2**63 - 1), one line if not
        parser.add_argument("--seed", help="run seed (default: the scenario's seed)")


def load(args: argparse.Namespace) -> tuple:
    """The scenario of ``args`` (with its ``--set`` and ``--seed``) and its checked plan; every
    problem at once as a ProblemsError."""
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    scenario = load_scenario(
        args.scenario, getattr(args, "set", None) or [], getattr(args, "seed", None)
    )
    return scenario, check(scenario)
