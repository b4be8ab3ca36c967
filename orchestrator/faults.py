"""What ends a run early: a component that died, hung or failed (:class:`ComponentFault`)."""

from __future__ import annotations


class ComponentFault(RuntimeError):
    """A component died, hung, or reported an error; ``component`` names it."""

    def __init__(self, component: str, message: str):
        self.component = component
        super().__init__(message)


class _Unanswered(ComponentFault):
    """A control query closed without any verified answer before its deadline: nothing of the
    component's took it (it went away, or is not on the bus yet)."""
