"""``hector graph``: a scenario's components and connections."""

from __future__ import annotations

from orchestrator.cli.common import add_scenario_arguments, load


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("graph", help="print components and connections")
    add_scenario_arguments(parser, True)
    parser.set_defaults(func=cmd_graph)


def cmd_graph(args) -> int:
    from orchestrator.scenario.graph import describe_graph

    _, plan = load(args)
    print(describe_graph(plan))
    return 0
