"""Write docs/cli.md, every ``hector`` command and flag, from the CLI's own argparse parser.

    .venv/bin/python scripts/make_cli_doc.py          # rewrite docs/cli.md
    .venv/bin/python scripts/make_cli_doc.py --check  # exit 1 if docs/cli.md is stale

The text is argparse's own help of each command (``hector COMMAND --help``) at 100 columns,
so the page cannot drift from the parser: tests/docs/test_cli_doc.py fails when it does.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "cli.md"
WIDTH = "100"  # argparse wraps at $COLUMNS - 2: the same text on every terminal

HEADER = """# The `hector` command line

Every command and flag, as `hector COMMAND --help` prints them. This page is generated from
the parser (`orchestrator/cli/`) by `python scripts/make_cli_doc.py`; do not edit it by hand
(`tests/docs/test_cli_doc.py` fails when it is stale). The README has the commands a newcomer
needs; the Python API (`import hector`) does the same from a script or a notebook.

Exit codes: 0 the run finished (goal, collision, time limit or a stop condition: see
`summary.json`), 1 a component fault (named in one line), 2 invalid input (one line per
problem: file, field, what is wrong, the fix), 130 interrupted (Ctrl-C). A sweep: 0 every run
finished, 1 any run ended in `fault` or `error` (every row is written all the same), 2, 130.
"""


def cli_markdown() -> str:
    """docs/cli.md's text: the header, the command list, then each command's help."""
    os.environ["COLUMNS"] = WIDTH
    sys.path.insert(0, str(ROOT))
    from orchestrator.cli import build_parser

    parser = build_parser()
    parser.prog = "hector"
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {choice.dest: choice.help or "" for choice in subparsers._choices_actions}
    lines = [HEADER, "| command | what it does |", "| --- | --- |"]
    for name in subparsers.choices:
        lines.append(f"| [`hector {name}`](#hector-{name}) | {helps.get(name, '')} |")
    lines += ["", "```text", parser.format_help().rstrip(), "```", ""]
    for name, sub in subparsers.choices.items():
        sub.prog = f"hector {name}"
        lines += [f"## hector {name}", ""]
        if helps.get(name):
            lines += [helps[name][0].upper() + helps[name][1:] + ".", ""]
        lines += ["```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(lines)


def main() -> int:
    check = "--check" in sys.argv[1:]
    text = cli_markdown()
    if check:
        if not OUT.is_file() or OUT.read_text(encoding="utf-8") != text:
            print(f"{OUT.relative_to(ROOT)} is stale: run python scripts/make_cli_doc.py")
            return 1
        print(f"{OUT.relative_to(ROOT)} is current")
        return 0
    OUT.write_text(text, encoding="utf-8")
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
