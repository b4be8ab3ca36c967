"""``hector export-fmu``: an FMI 3.0 (or 2.0) co-simulation FMU of any component."""

from __future__ import annotations

from pathlib import Path


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "export-fmu", help="write an FMI 3.0 (or 2.0) co-simulation FMU of any component"
    )
    parser.add_argument(
        "name",
        help="built-in type (walknet, vision, ...), package.module:Class, or an "
        "instance of --scenario",
    )
    parser.add_argument("--out", required=True, help="FMU file or directory")
    parser.add_argument(
        "--fmi",
        choices=["2", "3"],
        default="3",
        help="FMI version: 3 (default; arrays, images) or 2 (one scalar per array element)",
    )
    parser.add_argument("--scenario", help="take NAME's parameters, world, seed and period from it")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="a parameter (with --scenario: as for hector run, e.g. vision.gain=2)",
    )
    parser.add_argument("--seed", type=int, help="the seed setup gets (with --scenario: its seed)")
    parser.set_defaults(func=cmd_export_fmu)


def cmd_export_fmu(args) -> int:
    from orchestrator.fmu_export import export_component

    path = export_component(
        args.name, Path(args.out), int(args.fmi), args.set or [], args.scenario, args.seed
    )
    print(f"wrote {path} (FMI {args.fmi}.0 co-simulation)")
    return 0
