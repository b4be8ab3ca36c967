"""What ends a run early: a component that died, hung or failed (:class:`ComponentFault`)."""

from __future__ import annotations

import re

#: how a step that ended the simulation is worded in a fault, on the bus and in-process alike
#: (the exception's name in ``runner._one_line``: components.fmu.component.SimulationTerminated)
TERMINATED = "SimulationTerminated: "


class ComponentFault(RuntimeError):
    """A component died, hung, or reported an error; ``component`` names it."""

    def __init__(self, component: str, message: str):
        self.component = component
        super().__init__(message)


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
