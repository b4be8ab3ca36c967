"""What ends a run early: a component that died, hung or failed (:class:`ComponentFault`), a
recording that could not be written (:class:`RecordingError`); and a run's files that could not
be (:class:`OutputsError`)."""

from __future__ import annotations

import re
from pathlib import Path

#: how a step that ended the simulation is worded in a fault, on the bus and in-process alike
#: (the exception's name in ``components.sdk.problems.error_line``: components.fmu.component.SimulationTerminated)
TERMINATED = "SimulationTerminated: "


class ComponentFault(RuntimeError):
    """A component died, hung, or reported an error; ``component`` names it."""

    def __init__(self, component: str, message: str):
        self.component = component
        super().__init__(message)


class RecordingError(RuntimeError):
    """The recording could not be written (a full disk, a file system gone read-only): the run
    ends at the last complete tick with outcome ``error``. The message names the file and the
    system's reason, e.g. ``writing runs/x/recording.mcap failed: No space left on device``."""


class OutputsError(RuntimeError):
    """Some of a finished run's files could not be written: ``unwritten`` maps each file name
    to the system's reason (e.g. ``No space left on device``). Nothing half-written is left:
    each file is written beside its place and moved there whole."""

    def __init__(self, out_dir: Path, unwritten: dict[str, str]):
        self.out_dir, self.unwritten = Path(out_dir), dict(unwritten)
        super().__init__(f"could not write {describe_unwritten(out_dir, unwritten)}")


def describe_unwritten(out_dir: Path, unwritten: dict[str, str]) -> str:
    """``summary.json, trajectory.csv in DIR (No space left on device)``: one phrase."""
    reasons = sorted(set(unwritten.values()))
    return f"{', '.join(unwritten)} in {out_dir} ({'; '.join(reasons)})"


class _Unanswered(ComponentFault):
    """A control query closed without any verified answer before its deadline: nothing of the
    component's took it (it went away, or is not on the bus yet)."""


def terminated_reason(fault: ComponentFault) -> str | None:
    """The reason of a fault that is a component ending the simulation (outcome
    ``terminated``: the run ends there, exit 0), else None. The reason is the component's own
    text, without the ``(file:line)`` that a fault's one line carries."""
    text = str(fault)
    at = text.find(TERMINATED)
    if at < 0:
        return None
    return re.sub(r" \([^()]*:\d+\)$", "", text[at + len(TERMINATED) :])
