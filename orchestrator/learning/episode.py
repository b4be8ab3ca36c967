"""One episode: the in-process closed loop of a rewired scenario, paused at every frame.

:class:`Episode` drives :class:`~orchestrator.engine.in_process.InProcessOrchestrator` (the
engine of ``hector run --in-process``, pipeline included) through
:meth:`~orchestrator.engine.lockstep.LockstepEngine.running`, the lockstep loop as a generator
that pauses between ticks, with the run's own metrics and stop rules
(:class:`~orchestrator.metrics.RunMetrics`: goal, collision rules, ``stop_when``,
``stop_time``). It pauses before the tick in which the slot's deferred step for frame t must
be finished: t + min(loop delay, frame period), one camera period for the paper's loop. There
the slot's inputs are settled (the camera chain of frame t finished, having rendered while
the dynamics and Walknet stepped) and handed out as the observation; the next
:meth:`Episode.step` sets the action and runs on to the next pause. Everything runs on the
caller's thread.

An episode ended early (``reset()``, ``close()``) ends before the next tick with outcome
``truncated``. With ``folder`` the episode is a whole run folder, as ``hector run --out``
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
        #: how long after a frame's tick its observation is taken: the last tick boundary
        #: before the slot's step must be finished
        self._offset_ns = min(wiring.delay_ns, wiring.period_ns)
        self._loop = None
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
        self._loop = self.engine.running(self.metrics_verdict, self._before_tick)
        return self._advance(None)

    def step(self, action: np.ndarray) -> Handed | EpisodeEnd:
        """The action for the frame last handed out; the next frame's observation (or the
        end)."""
        self.link.action = action
        return self._advance(None)

    def metrics_verdict(self, t_ns: int) -> tuple[str, str] | None:
        return self.metrics.verdict(self.engine.latest)

    def _before_tick(self, t_ns: int) -> Handed | None:
        frame_ns = t_ns - self._offset_ns
        if frame_ns < 0 or frame_ns % self.wiring.period_ns:
            return None
        settled = self.engine.settle_inputs(self.wiring.slot)
        if settled is None or settled[0] != frame_ns:
            raise RuntimeError(
                f"the agent slot has no unfinished step of t = {frame_ns / 1e9:.3f} s at "
                f"t = {t_ns / 1e9:.3f} s"
            )
        return Handed(*settled)

    def _advance(self, ended: tuple[str, str] | None) -> Handed | EpisodeEnd:
        """Run the loop on to its next pause (or its end; ``ended``: end it now). A fault is
        raised here, the components shut down."""
        try:
            return self._loop.send(ended)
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
        """End a running episode before its next tick (outcome ``truncated``); its folder
        keeps what it recorded."""
        if self.running:
            self._advance(ABANDONED)

    def close(self) -> None:
        try:
            self.abandon()
        finally:
            self.link.close()
            if self._scratch is not None:
                shutil.rmtree(self._scratch, ignore_errors=True)
