"""Progress bars where a person watches: a run's in simulated seconds, a sweep's in runs.

A bar is drawn on a terminal (the stream is a tty) or in a notebook (an IPython kernel, whose
output cells show tqdm's text bar), never into a file, a pipe or a test's captured output, and
never when the caller asks for quiet. Every bar is :mod:`tqdm`'s text bar on that stream.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import IO, Any

#: ``progress(t_ns, stop_ns)``: how a run reports how far it got [ns of simulated time]
RunProgress = Callable[[int, int], None]


def in_notebook() -> bool:
    """True inside a Jupyter (IPython) kernel, whose output cells a person reads."""
    shell = sys.modules.get("IPython")
    if shell is None or not hasattr(shell, "get_ipython"):
        return False
    ip = shell.get_ipython()
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


def watched(stream: IO[str] | None) -> bool:
    """Whether a person watches ``stream``: a terminal, or a notebook's output."""
    if stream is None:
        return False
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):  # closed or not a file
        tty = False
    return tty or in_notebook()


def run_bar(stop_time_ns: int, quiet: bool = False, stream: IO[str] | None = None):
    """A run's bar in simulated seconds and the progress callback that moves it; (None,
    None) with ``quiet`` or where nobody watches ``stream`` (default: stderr)."""
    stream = sys.stderr if stream is None else stream
    if quiet or not watched(stream):
        return None, None
    from tqdm import tqdm

    bar = tqdm(
        total=stop_time_ns / 1e9,
        unit="sim s",
        file=stream,
        **_size(stream),
        bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}]",
    )

    def progress(t_ns: int, stop_ns: int) -> None:
        bar.n = t_ns / 1e9
        bar.refresh()

    return bar, progress


def sweep_bar(total: int, initial: int, quiet: bool = False, stream: IO[str] | None = None) -> Any:
    """A sweep's bar in runs (``initial`` of ``total`` done already); None with ``quiet`` or
    where nobody watches ``stream`` (default: stderr)."""
    stream = sys.stderr if stream is None else stream
    if quiet or not watched(stream):
        return None
    from tqdm import tqdm

    return tqdm(
        total=total, initial=initial, unit="run", desc="sweep", file=stream, **_size(stream)
    )


def _size(stream: IO[str]) -> dict:
    """Nothing (tqdm measures the terminal) where the terminal has a size, else 80 x 24: on a
    terminal of unknown size (0 x 0, as a fresh pseudo-terminal or a notebook) tqdm would draw
    no bar at all."""
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, OSError, ValueError):
        size = os.terminal_size((0, 0))
    return {} if size.columns > 0 and size.lines > 0 else {"ncols": 80, "nrows": 24}
