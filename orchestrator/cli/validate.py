"""``hector validate``: every problem of a scenario file and its wiring, one line each."""

from __future__ import annotations

from orchestrator.cli.common import add_scenario_arguments, load


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("validate", help="check a scenario file and its wiring")
    add_scenario_arguments(parser, True)
    parser.set_defaults(func=cmd_validate)


def cmd_validate(args) -> int:
    scenario, plan = load(args)
    print(
        f"{scenario.file}: ok ({len(plan.descriptions)} components, "
        f"{len(scenario.connections)} connections, stop_time {scenario.stop_time_ns / 1e9:g} s)"
    )
    return 0
