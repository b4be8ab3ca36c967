"""CPU seconds of processes and of their threads, from /proc (Linux), for the benchmarks that
say where a loop's time goes."""

from __future__ import annotations

import os
import re
from pathlib import Path

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def process_cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (threads included), from /proc/<pid>/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


#: OS thread names -> what the thread is: Zenoh's runtimes (rx-0, tx-0, net-0, acc-0, app-0),
#: Mesa's rasteriser (llvmpipe-0, ...), the orchestrator's MCAP writer (its zstd; it names
#: itself, orchestrator.recording.mcap_file.WRITER_THREAD). Every other thread counts as ``python``:
#: the interpreter's threads keep the process's name, and so do native threads nobody names
#: (OpenCV's workers, zenoh-python's own), so that kind is "the process's other threads"
THREAD_KINDS = (
    ("zenoh", re.compile(r"(rx|tx|net|acc|app)-\d+$")),
    ("llvmpipe", re.compile(r"llvmpipe")),
    ("recorder", re.compile(r"mcap-writer$")),
)


def thread_kind(name: str) -> str:
    """What an OS thread of this name is (:data:`THREAD_KINDS`, else ``python``)."""
    return next((kind for kind, pattern in THREAD_KINDS if pattern.match(name)), "python")


def thread_cpu_seconds(pid: int) -> dict[str, float]:
    """utime + stime of a process's threads [s] by kind (:data:`THREAD_KINDS`, else
    ``python``), from /proc/<pid>/task; threads that have ended are not counted."""
    seconds: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except OSError:  # the thread ended meanwhile
            continue
        name = stat.split("(", 1)[1].rsplit(")", 1)[0]
        fields = stat.rsplit(")", 1)[1].split()
        kind = thread_kind(name)
        seconds[kind] = seconds.get(kind, 0.0) + (int(fields[11]) + int(fields[12])) / CLOCK_TICKS
    return seconds
