"""One episode: the in-process closed loop of a rewired scenario on a thread of its own.

:class:`Episode` starts :class:`~orchestrator.engine.in_process.InProcessOrchestrator` (the
engine of ``hector run --in-process``, pipeline included) on a thread, with the run's own
metrics and stop rules (:class:`~orchestrator.metrics.RunMetrics`: goal, collision rules,
``stop_when``, ``stop_time``). Every engine call (the GL context too) stays on that thread; the
environment's thread talks to it only through the slot's :class:`AgentLink`, one side running
at a time. An episode ended early (``reset()``, ``close()``) stops at the end of the tick in
progress with outcome ``truncated``.

With ``folder`` the episode is a whole run folder, as ``hector run --out`` writes it:
recording.mcap (Foxglove opens it), summary.json, trajectory.csv and .png
(:func:`orchestrator.runs.write_run_outputs`); without, nothing is written (a temporary folder
holds the components' logs and is removed).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

from orchestrator.engine.in_process import InProcessOrchestrator
from orchestrator.engine.lockstep import RunResult
from orchestrator.learning.slot import AgentLink, Handed
from orchestrator.learning.wiring import Wiring
from orchestrator.metrics import RunMetrics

#: the process in which an episode last ran (and so made a GL context), or None
_EPISODES_RAN_IN: int | None = None

#: the outcome of an episode that the environment ended before its stop rules did
ABANDONED = ("truncated", "the environment ended the episode (reset() or close())")


@dataclass(frozen=True)
class EpisodeEnd:
    """How an episode ended: the engine's result and the run's summary (as summary.json)."""

    result: RunResult
    summary: dict


class Episode:
    """The closed loop of ``wiring`` for one episode, stepped through ``link``."""

    def __init__(self, wiring: Wiring, link: AgentLink, folder: Path | None, pipeline: bool):
        self.wiring, self.link = wiring, link
        self.folder = folder
        self._scratch = None if folder is not None else Path(tempfile.mkdtemp(prefix="hector-env-"))
        self.metrics = RunMetrics(wiring.scenario)
        self.engine = InProcessOrchestrator(
            wiring.plan,
            folder if folder is not None else self._scratch,
            observers=[self.metrics.observe],
            record=folder is not None,
            pipeline=pipeline,
        )
        self._thread = threading.Thread(target=self._run, name="hector-env-episode", daemon=True)
        self.running = False

    def start(self) -> Handed:
        """Start the loop; its first observation (or its end or failure)."""
        global _EPISODES_RAN_IN
        if _EPISODES_RAN_IN is not None and _EPISODES_RAN_IN != os.getpid():
            raise RuntimeError(
                "this process was forked from one that had run an episode, and an OpenGL "
                "context made after such a fork hangs: start the environments' processes "
                "with spawn, e.g. gymnasium.vector.AsyncVectorEnv(env_fns, context='spawn')"
            )
        _EPISODES_RAN_IN = os.getpid()
        self.running = True
        self._thread.start()
        return self.receive()

    def receive(self) -> Handed:
        handed = self.link.receive()
        if handed.inputs is None:  # ended or failed: the thread is finishing
            self._thread.join()
            self.running = False
        return handed

    def _stop_check(self, t_ns: int) -> tuple[str, str] | None:
        verdict = self.metrics.verdict(self.engine.latest)
        if verdict is None and self.link.abandoned:
            verdict = ABANDONED
        if verdict is not None or t_ns >= self.wiring.scenario.stop_time_ns:
            self.link.ended = True  # the pipeline's last steps take no more actions
        return verdict

    def _run(self) -> None:
        try:
            result = self.engine.run(self._stop_check)
            summary = self.metrics.summary(result)
            summary["execution"] = "in_process"
            if self.folder is not None:
                from orchestrator.runs import write_run_outputs

                write_run_outputs(
                    self.folder, self.wiring.plan, self.metrics, summary, result.outcome
                )
            self.link.finish(EpisodeEnd(result, summary))
        except BaseException as error:  # handed to the environment's thread, raised there
            self.link.fail(error)

    def abandon(self) -> None:
        """End a running episode at the end of the tick in progress (outcome ``truncated``)
        and wait for its thread; its folder keeps what it recorded."""
        if self.running:
            self.link.abandoned = self.link.ended = True
            start = self.link.action
            self.link.answer(start if start is not None else self._start_action())
            while self.receive().inputs is not None:  # cannot happen: ended takes no actions
                pass

    def _start_action(self):
        return self.wiring.action.start_array()

    def close(self) -> None:
        self.abandon()
        self.link.close()
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)
