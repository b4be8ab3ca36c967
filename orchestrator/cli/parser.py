"""The ``hector`` parser, assembled from each command's module (its arguments and its
``cmd_*``), the commands in the order ``hector --help`` lists them."""

from __future__ import annotations

import argparse

from orchestrator.cli import (
    check_component,
    component,
    describe,
    export_fmu,
    export_rosbag,
    graph,
    recover,
    replay,
    run,
    schema,
    sweep,
    validate,
)

#: the commands' modules, in the order of ``hector --help``
COMMANDS = (
    validate,
    schema,
    describe,
    graph,
    run,
    sweep,
    replay,
    component,
    recover,
    export_rosbag,
    export_fmu,
    check_component,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hector",
        description="Co-simulation of the hexapod robot HECTOR (dynamics, renderer, vision, walknet).",
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(subparsers)
    return parser
