"""One episode: the in-process closed loop of a rewired scenario, paused at every frame.

:class:`Episode` drives :class:`~orchestrator.engine.in_process.InProcessOrchestrator` (the
engine of ``hector run --in-process``, pipeline included) through
:meth:`~orchestrator.engine.lockstep.LockstepEngine.running`, the lockstep loop as a generator
that pauses between ticks, with the run's own metrics and stop rules
(:class:`~orchestrator.metrics.RunMetrics`: goal, collision rules, ``stop_when``,
``stop_time``). The engine pauses (``pause_for`` the slot) where the slot's deferred step of
frame t is about to be finished, i.e. where its consumer first asks for the action, one loop
delay later: the schedule is exactly that of ``hector run --in-process``, the camera chain of
frame t having rendered while the dynamics and Walknet stepped. There the slot's inputs, now
settled, are handed out as the observation; the next :meth:`Episode.step` sets the action and
runs on to the next pause. Everything runs on the caller's thread.

An episode ended early (``reset()``, ``close()``) ends at the end of the tick it paused in,
with outcome ``truncated``. With ``folder`` the episode is a whole run folder, as ``hector run --out``
writes it: recording.mcap (Foxglove opens it), summary.json, trajectory.csv and .png
(:func:`orchestrator.runs.write_run_outputs`); without, nothing is written (a temporary folder
holds the components' logs and is removed).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.engine.in_process import InProcessOrchestrator
from orchestrator.engine.lockstep import RunResult
from orchestrator.learning.slot import AgentLink, Handed
from orchestrator.learning.wiring import Wiring
from orchestrator.metrics import RunMetrics

#: the outcome of an episode that the environment ended before its stop rules did
ABANDONED = ("truncated", "the environment ended the episode (reset() or close())")

#: the process in which an episode last ran (and so made a GL context), or None
_EPISODES_RAN_IN: int | None = None


@dataclass(frozen=True)
class EpisodeEnd:
    """How an episode ended: the engine's result, the run's summary (as summary.json) and the
    observation of the latest frame."""

    result: RunResult
    summary: dict
    last: Handed | None


class Episode:
    """The closed loop of ``wiring`` for one episode (the module's docstring)."""

    def __init__(self, wiring: Wiring, link: AgentLink, folder: Path | None):
        self.wiring, self.link, self.folder = wiring, link, folder
        self._scratch = None if folder is not None else Path(tempfile.mkdtemp(prefix="hector-env-"))
        self.metrics = RunMetrics(wiring.scenario)
        self.engine = InProcessOrchestrator(
            wiring.plan,
            folder if folder is not None else self._scratch,
            observers=[self.metrics.observe],
            record=folder is not None,
            pipeline=True,
        )
        self.engine.pause_for = wiring.slot
        self._loop = None
        self._abandoned = False
        self.end: EpisodeEnd | None = None

    @property
    def running(self) -> bool:
        return self._loop is not None and self.end is None

    def start(self) -> Handed | EpisodeEnd:
        """Start the loop; its first observation (or its end)."""
        global _EPISODES_RAN_IN
        if _EPISODES_RAN_IN is not None and _EPISODES_RAN_IN != os.getpid():
            raise RuntimeError(
                "this process was forked from one that had run an episode, and an OpenGL "
                "context made after such a fork hangs: start the environments' processes "
                "with spawn, e.g. gymnasium.vector.AsyncVectorEnv(env_fns, context='spawn')"
            )
        _EPISODES_RAN_IN = os.getpid()
        self._loop = self.engine.running(self._stop_check)
        return self._advance()

    def step(self, action: np.ndarray) -> Handed | EpisodeEnd:
        """The action for the frame last handed out; the next frame's observation (or the
        end)."""
        self.link.action = action
        return self._advance()

    def _stop_check(self, t_ns: int) -> tuple[str, str] | None:
        if self._abandoned:
            return ABANDONED
        return self.metrics.verdict(self.engine.latest)

    def _advance(self) -> Handed | EpisodeEnd:
        """Run the loop on to its next pause, or its end. A fault is raised here, the
        components shut down."""
        try:
            return Handed(*next(self._loop))
        except StopIteration as done:
            self.end = self._ended(done.value)
            return self.end
        except BaseException:
            self.end = EpisodeEnd(getattr(self.engine, "result", None), {}, self.link.last)
            raise

    def _ended(self, result: RunResult) -> EpisodeEnd:
        summary = self.metrics.summary(result)
        summary["execution"] = "in_process"
        if self.folder is not None:
            from orchestrator.runs import write_run_outputs

            write_run_outputs(self.folder, self.wiring.plan, self.metrics, summary, result.outcome)
        return EpisodeEnd(result, summary, self.link.last)

    def abandon(self) -> None:
        """End a running episode at the end of the tick it paused in (outcome
        ``truncated``; the paused step keeps the last action); its folder keeps what it
        recorded."""
        self._abandoned = True
        while self.running:  # the stop check ends it after this tick: no further pause
            self._advance()

    def close(self) -> None:
        try:
            self.abandon()
        finally:
            self.link.close()
            if self._scratch is not None:
                shutil.rmtree(self._scratch, ignore_errors=True)
