"""Scenario texts that several test modules share."""

from __future__ import annotations


def counting(stop_time: float = 1.0, stop_at: float | None = None, blocks: str = "") -> str:
    """A one-block scenario, no camera and no physics: block ``c`` counts from its ``initial``
    up by 1 per 10 ms base step (count(t) = initial + t / 10 ms) until ``stop_time`` [s], or
    until the count reaches ``stop_at`` (a ``stop_when`` rule). ``blocks``: YAML lines of more
    components, e.g. ``"  f: {component: faulty}\\n"``."""
    text = f"base_step: 0.01\nstop_time: {stop_time}\ncomponents:\n  c: {{component: counter}}\n"
    text += blocks
    if stop_at is not None:
        text += f'stop_when:\n  - {{signal: c.count, op: ">=", value: {stop_at:g}}}\n'
    return text
