"""The control plane of a bus run: the life-cycle queries (setup, step, terminate) to the
components, each signed with the run's key, and their replies, each verified.

A query goes to every queryable on the component's control key; only a reply whose tag
verifies with the run's key counts (anything else answering there is dropped and counted in
``foreign_replies``). A query that closes without a verified reply is a fault: the component
did not answer within its deadline, or went away (``check_processes`` is asked which).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import zenoh

from components.sdk import auth, bus, wire
from orchestrator.engine.faults import ComponentFault, _Unanswered
from orchestrator.engine.supervisor import POLL_S


class ControlPlane:
    """Signed life-cycle queries of run ``run_id`` on ``session``."""

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str,
        run_key: auth.RunKey,
        logs: dict[str, Path],
        check_processes: Callable[..., None],
    ):
        self.session = session
        self.run_id = run_id
        self.run_key = run_key
        self.logs = logs
        #: asked what happened when a query closes unanswered (raises the component's fault)
        self.check_processes = check_processes
        self._sequence: dict[str, int] = {}  # component -> number of its last query
        self.foreign_replies = 0  # replies that did not verify (an outside queryable), dropped
        #: start-up queries sent again because nothing answered the first (e.g. a liveliness
        #: token declared by someone else before the component was up)
        self.start_up_retries = 0
        self._queriers: dict[tuple[str, str, float], zenoh.Querier] = {}
        #: the query outstanding now, for the watchdog: (operation, t_ns, the components that
        #: have not answered yet, since when [monotonic s], and the deadline [s] the watchdog
        #: keeps, or None where zenoh's query timeout is the deadline)
        self.outstanding: tuple[str, int, frozenset[str], float, float | None] | None = None

    def call(
        self,
        op: str,
        requests: dict[str, object],
        timeout_s: float,
        t_ns: int,
        retry_until: float | None = None,
    ) -> dict[str, list[wire.Port]]:
        """Send one control query to each named component at once, then collect every reply
        (each component's output ports).

        ``requests`` maps a component to its request message (``SetupRequest``,
        ``StepRequest``; ``None`` for ``terminate``), serialised here for the bus.

        Each wait blocks in zenoh's reply channel (no Python thread in between) and is bounded:
        the query times out after ``timeout_s`` (a hung component), and zenoh closes it at once
        when the component's session goes away (a dead process).

        ``retry_until`` (a ``time.monotonic()`` value; start-up only): a query that closes
        without any verified answer while the component's process runs is sent again until
        then. A component's liveliness token is only a hint that it is up (anyone on the bus
        can declare one); its signed answer is the proof.
        """
        sent = time.monotonic()
        self.outstanding = (op, t_ns, frozenset(requests), sent, None)
        try:
            pending = {
                name: self._send(name, op, request, timeout_s) for name, request in requests.items()
            }
            results: dict[str, list[wire.Port]] = {}
            for name in pending:
                while name not in results:
                    sequence, replies, sent_at = pending[name]
                    try:
                        results[name] = self._authentic_reply(
                            name, op, sequence, replies, timeout_s, t_ns, sent_at
                        )
                    except _Unanswered:
                        if retry_until is None or time.monotonic() >= retry_until:
                            raise
                        self.start_up_retries += 1
                        time.sleep(POLL_S)  # not on the bus yet: ask again
                        pending[name] = self._send(name, op, requests[name], timeout_s)
                # answered: the watchdog leaves it alone from now on
                left = frozenset(requests.keys() - results.keys())
                self.outstanding = (op, t_ns, left, sent, None)
            return results
        finally:
            self.outstanding = None

    def send_batches(
        self, batches: dict[str, wire.StepBatch], timeout_s: float
    ) -> dict[str, tuple[int, object, float, float]]:
        """Send each component its batch of steps (operation ``steps``, one signed query that
        zenoh closes after ``timeout_s``); the open reply streams, read step by step with
        :meth:`batch_reply`."""
        return {
            name: (*self._send(name, "steps", batch, timeout_s), timeout_s)
            for name, batch in batches.items()
        }

    def batch_reply(
        self, name: str, stream: tuple[int, object, float, float], t_ns: int, step_timeout_s: float
    ) -> list[wire.Port]:
        """The output ports of ``name``'s step at ``t_ns`` from its open batch ``stream`` (the
        replies come step by step, in order); a fault as for :meth:`call`. Every reply this
        step depends on has been taken before it, so the wait is the step's own: the watchdog
        ends a component process that is not answering after ``step_timeout_s``
        (:class:`orchestrator.engine.supervisor.Supervisor`); the batch query's own timeout is only
        a last resort."""
        sequence, replies, sent, batch_timeout_s = stream
        self.outstanding = ("step", t_ns, frozenset((name,)), time.monotonic(), step_timeout_s)
        try:
            return self._authentic_reply(
                name,
                "step",
                sequence,
                replies,
                batch_timeout_s,
                t_ns,
                sent,
                bus.batch_step_op(t_ns),
            )
        finally:
            self.outstanding = None

    def _send(self, name: str, op: str, request, timeout_s: float):
        """Sign and send one control query; (sequence number, reply channel, time sent)."""
        payload = b"" if request is None else request.SerializeToString()
        sequence = self._sequence[name] = self._sequence.get(name, 0) + 1
        attachment = self.run_key.sign_query(self.run_id, name, op, sequence, payload)
        querier = self._querier(name, op, timeout_s)
        return sequence, querier.get(payload=payload, attachment=attachment), time.monotonic()

    def _authentic_reply(
        self,
        name: str,
        op: str,
        sequence: int,
        replies,
        timeout_s: float,
        t_ns: int,
        sent: float,
        signed_op: str | None = None,
    ) -> list[wire.Port]:
        """The first reply to query ``sequence`` that verifies with the run's key (signed for
        ``signed_op``, by default ``op``: a batch's step replies are signed for their time).
        Replies from
        anything else answering on the component's control key are dropped and counted, error
        replies included: zenoh's own "Timeout" cannot be told from a forged one, so the
        deadline is decided when the query closes without a verified reply (zenoh closes it at
        the deadline), by the time elapsed since it was sent."""
        timed_out = False
        while True:
            try:
                reply = replies.recv()
            except zenoh.ZError:  # closed without a verified reply
                if timed_out and time.monotonic() - sent >= 0.9 * timeout_s:
                    self.check_processes()
                    raise ComponentFault(
                        name,
                        f"component {name!r} did not answer {op} at t = {t_ns / 1e9:.3f} s "
                        f"within its deadline of {timeout_s:g} s (log: {self.logs.get(name, '-')})",
                    ) from None
                self.check_processes(suspect=name, grace_s=1.0)  # the component went away
                raise _Unanswered(
                    name,
                    f"component {name!r} vanished from the bus during {op} at "
                    f"t = {t_ns / 1e9:.3f} s (log: {self.logs.get(name, '-')})",
                ) from None
            if reply.ok is None:  # our components answer errors as verified replies
                error = reply.err.payload.to_string() if reply.err is not None else ""
                timed_out = timed_out or error == "Timeout"
                self.foreign_replies += error != "Timeout"
                continue
            answer = reply.ok.payload.to_bytes()
            attachment = reply.ok.attachment
            attachment = attachment.to_bytes() if attachment is not None else None
            if not self.run_key.verify_reply(
                self.run_id, name, signed_op or op, sequence, answer, attachment
            ):
                self.foreign_replies += 1
                continue
            message = wire.Reply.FromString(answer)
            if not message.ok:
                raise ComponentFault(
                    name,
                    f"component {name!r} failed in {op} at t = {t_ns / 1e9:.3f} s: {message.error}",
                )
            return message.outputs

    def _querier(self, name: str, op: str, timeout_s: float) -> zenoh.Querier:
        """A querier per (component, operation), declared once: cheaper than session.get.
        No reply consolidation (a reply is delivered as soon as it arrives), express sending."""
        key = (name, op, timeout_s)
        querier = self._queriers.get(key)
        if querier is None:
            querier = self.session.declare_querier(
                bus.control_key(self.run_id, name, op),
                consolidation=zenoh.ConsolidationMode.NONE,
                # every matching queryable, not the "best" one: an outside queryable declared
                # complete would otherwise take the component's queries away from it
                target=zenoh.QueryTarget.ALL,
                timeout=timeout_s,
                express=True,
            )
            self._queriers[key] = querier
        return querier

    def close(self) -> None:
        for querier in self._queriers.values():
            querier.undeclare()
        self._queriers.clear()
