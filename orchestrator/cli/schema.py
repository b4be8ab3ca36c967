"""``hector schema``: the JSON Schema of scenario files, for editors."""

from __future__ import annotations

import sys
from pathlib import Path

from components.sdk.problems import Problem, ProblemsError


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "schema",
        help="print the JSON Schema (draft 2020-12) of scenario files, for editors",
        description="Print the JSON Schema of the scenario format (built from the validator's "
        "own definitions and the built-in components' parameters). Scenarios that start with "
        "'# yaml-language-server: $schema=PATH' are checked by any yaml-language-server "
        "editor (VS Code's YAML extension); hector validate checks more.",
    )
    parser.add_argument("--out", metavar="FILE", help="write it to FILE instead of printing it")
    parser.set_defaults(func=cmd_schema)


def cmd_schema(args) -> int:
    from orchestrator.scenario.schema import schema_text

    text = schema_text()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text, encoding="utf-8")
    except OSError as error:
        raise ProblemsError(
            [
                Problem(
                    "--out",
                    f"cannot write {args.out}: {error.strerror or error}",
                    "name a writable file",
                )
            ]
        ) from None
    print(f"wrote {args.out}")
    return 0
