"""The ``hector`` command line: validate, graph and run scenarios; serve a component; export an FMU.

Exit codes: 0 run finished (whatever its outcome: goal, collision, time limit), 1 a component
fault, 2 invalid input (scenario problems are printed one per line), 130 interrupted. A sweep:
0 every run finished, 1 any run ended in ``fault`` or ``error`` (all rows written), 2, 130.

One module per command (:mod:`orchestrator.cli.run`, ...) owns its arguments and its
``cmd_*``; :mod:`orchestrator.cli.parser` assembles them. Importing the package stays cheap
(``hector --help``): the commands import what they run when they run it.
"""

from __future__ import annotations

import os
import signal
import sys
import warnings

from components.sdk.problems import ProblemsError, SalvageWarning
from orchestrator.cli.parser import build_parser
from orchestrator.engine.faults import ComponentFault, OutputsError, RecordingError

__all__ = ["build_parser", "main"]


def _terminate_as_interrupt(signum, frame):
    raise KeyboardInterrupt


_warned: set[str] = set()


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one line on stderr (``warning: ...``), not Python's two-line form; each
    text once (a recording read three times by one command is said once)."""
    if str(message) not in _warned:
        _warned.add(str(message))
        print(f"warning: {message}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    warnings.simplefilter("always", SalvageWarning)  # _warning_line says each text once
    warnings.showwarning = _warning_line
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        code = args.func(args)
    except ProblemsError as error:
        print(str(error), file=sys.stderr)
        code = 2
    except ComponentFault as fault:
        if not getattr(fault, "reported", False):
            print(f"error: {fault}", file=sys.stderr)
        if getattr(fault, "unwritten", ""):
            print(f"error: could not write {fault.unwritten}", file=sys.stderr)
        code = 1
    except RecordingError as error:  # a full disk, a file system gone read-only
        unwritten = getattr(error, "unwritten", "")
        also = f"; could not write {unwritten} either" if unwritten else ""
        print(
            f"error: {error}{also} (free space there and run again; hector recover makes a "
            "complete file of what the recording holds)",
            file=sys.stderr,
        )
        code = 1
    except OutputsError as error:
        print(f"error: {error} (free space there and run again)", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        stopped = "all components stopped" if args.command == "run" else "nothing left running"
        print(f"interrupted: {stopped}", file=sys.stderr)
        code = 130
    except BrokenPipeError:  # `hector ... | head`: the reader left; no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # for the exit flush
        code = 128 + signal.SIGPIPE
    sys.exit(code)
