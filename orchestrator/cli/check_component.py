"""``hector check-component``: a component class checked against the protocol."""

from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "check-component",
        help="check a component class against the protocol (as Gymnasium's check_env does)",
        description="Describe, set up and step a component (two instances, the same seed) and "
        "check it against the protocol: a pure describe, units and start values, every output "
        "of its exact dtype and shape and nothing else, inputs left alone, the same outputs "
        "for the same seed, bad parameters refused before setup. The steps get the inputs' "
        "start values, or with --scenario and --slot what that slot receives in a short run "
        "of the scenario. Prints how many steps on which inputs and the step's wall time; "
        "exit 1 with one line naming the first problem.",
    )
    parser.add_argument("name", help="registered type (vision, ...) or package.module:Class")
    parser.add_argument(
        "--set", action="append", metavar="NAME=VALUE", help="a parameter value (YAML)"
    )
    parser.add_argument(
        "--refuse",
        action="append",
        metavar="NAME=VALUE",
        help="a parameter value the component must refuse before setup (out of range)",
    )
    parser.add_argument("--seed", type=int, default=0, help="the seed both instances get (0)")
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="steps per instance (3 on start values, 40 with --scenario)",
    )
    parser.add_argument(
        "--scenario",
        metavar="FILE",
        help="step on the inputs that --slot receives in a short in-process run of FILE",
    )
    parser.add_argument(
        "--slot", metavar="NAME", help="the component of --scenario whose inputs the steps get"
    )
    parser.set_defaults(func=cmd_check_component)


def cmd_check_component(args) -> int:
    from components.sdk.check import CheckFailed
    from orchestrator.check_component import run_check

    try:
        spec, report = run_check(
            args.name, args.set, args.refuse, args.seed, args.steps, args.scenario, args.slot
        )
    except CheckFailed as failed:
        print(f"check-component: {args.name}: {failed}", file=sys.stderr)
        return 1
    print(f"{spec}: {report.line()}")
    return 0
