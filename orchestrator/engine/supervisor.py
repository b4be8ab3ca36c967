"""The component processes of a bus run: started each in its own process group, watched, and
always reaped.

A component process that exits is found at once (its exit status; zenoh also closes a pending
query when the component's session goes, and its liveliness token goes with it); one whose
process is stopped (state ``T``: SIGSTOP, a job-control stop) while a query to it is
outstanding is found by the watchdog thread within ``STOPPED_GRACE_S`` + one watchdog period and
killed, so that the pending query returns. A process stopped by a debugger (state ``t``) is left
alone: only the step deadline applies to it. :meth:`Supervisor.check` raises
:class:`~orchestrator.engine.faults.ComponentFault` naming the component and what happened.
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import zenoh

from components.sdk import bus
from orchestrator.engine.faults import ComponentFault

POLL_S = 0.05
#: a component process stopped (state T) this long while a query to it is outstanding is hung
STOPPED_GRACE_S = 1.0
#: how often the watchdog looks at the component processes' states
WATCHDOG_PERIOD_S = 0.2


class Supervisor:
    """Starts, watches and reaps the component processes of run ``run_id``.

    ``outstanding()`` tells the watchdog which query is waiting now: (operation, t_ns, the
    components that have not answered, since when [monotonic s], a deadline [s] to keep or
    None) or None. A component process still not answering at that deadline is killed, so
    that the pending query returns, and named for it.
    """

    def __init__(self, run_id: str, outstanding: Callable[[], tuple | None]):
        self.run_id = run_id
        self.outstanding = outstanding
        self.processes: dict[str, subprocess.Popen] = {}
        #: components served elsewhere (another host): watched by their liveliness token only
        self.remote: set[str] = set()
        self.logs: dict[str, Path] = {}
        self.session: zenoh.Session | None = None
        self._events: queue.Queue = queue.Queue()
        self._alive: set[str] = set()
        self._dead: set[str] = set()
        #: components the watchdog found stopped and killed -> what it saw
        self._hung: dict[str, str] = {}
        self._watchdog_stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        self._liveliness = None

    @property
    def alive(self) -> frozenset[str]:
        """The components whose liveliness token has been seen (a hint, not a proof: anyone
        on the bus can declare one)."""
        return frozenset(self._alive)

    def attach(self, session: zenoh.Session) -> None:
        """Follow the components' liveliness tokens on ``session``."""
        self.session = session
        self._liveliness = session.liveliness().declare_subscriber(
            f"hector/{self.run_id}/*/_alive", self._on_liveliness
        )

    def spawn(self, name: str, command: list[str], env: dict[str, str], log_path: Path) -> None:
        """Start component ``name``'s process in its own process group, output to ``log_path``."""
        self.logs[name] = log_path
        with open(log_path, "wb") as log:
            self.processes[name] = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,  # own process group: we always reap it ourselves
            )

    def expect_remote(self, name: str) -> None:
        """``name`` is served by a process elsewhere (``hector component NAME --run-id R``):
        wait for its liveliness token, and name it the moment the token goes."""
        self.remote.add(name)
        self.logs.setdefault(name, Path(f"<{name}: served elsewhere, its own log>"))

    def wait_until_up(self, timeout_s: float) -> float:
        """Start the watchdog; wait until every process's liveliness token is there; the
        deadline (monotonic s) the set-up must also keep."""
        self._watchdog = threading.Thread(target=self._watch, daemon=True)
        self._watchdog.start()
        deadline = time.monotonic() + timeout_s
        while (set(self.processes) | self.remote) - self._alive:
            self.check()
            if time.monotonic() > deadline:
                missing = sorted((set(self.processes) | self.remote) - self._alive)
                where = (
                    "start it with hector component NAME --run-id RUN_ID and the run's "
                    "HECTOR_RUN_KEY, connected to this run's endpoint"
                    if missing[0] in self.remote
                    else f"log: {self.logs[missing[0]]}"
                )
                raise ComponentFault(
                    missing[0],
                    f"component {missing[0]!r} did not come up within {timeout_s:g} s ({where})",
                )
            try:
                self._events.get(timeout=POLL_S)
            except queue.Empty:
                pass
        return deadline

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).split("/")[-2]
        if sample.kind == zenoh.SampleKind.PUT:
            self._alive.add(name)
        else:
            self._dead.add(name)
        self._events.put(("liveliness", name))

    def _watch(self) -> None:
        """Watchdog thread: a component process that stays stopped (state T) for
        ``STOPPED_GRACE_S`` while a query to it is outstanding cannot answer; kill it, so that
        zenoh closes the pending query at once, and remember why for the fault message."""
        stopped_since: dict[str, float] = {}
        while not self._watchdog_stop.wait(WATCHDOG_PERIOD_S):
            now = time.monotonic()
            for name, process in list(self.processes.items()):
                if process_state(process.pid) == "T":
                    stopped_since.setdefault(name, now)
                else:
                    stopped_since.pop(name, None)
            outstanding = self.outstanding()
            if outstanding is None:
                continue
            op, t_ns, names, sent, deadline_s = outstanding
            if deadline_s is not None and now - sent >= deadline_s:
                for name in sorted(names & set(self.processes)):
                    if name not in self._hung:
                        self._hung[name] = (
                            f"component {name!r} did not answer {op} at t = {t_ns / 1e9:.3f} s "
                            f"within its deadline of {deadline_s:g} s; killed it "
                            f"(log: {self.logs[name]})"
                        )
                        signal_group(self.processes[name], signal.SIGKILL)
            for name in sorted(names & set(stopped_since)):
                stopped_s = now - max(stopped_since[name], sent)
                if stopped_s >= STOPPED_GRACE_S and name not in self._hung:
                    self._hung[name] = (
                        f"component {name!r} did not answer {op} at t = {t_ns / 1e9:.3f} s: its "
                        f"process {self.processes[name].pid} is stopped (state T, e.g. SIGSTOP) "
                        f"for {stopped_s:.1f} s; killed it (log: {self.logs[name]})"
                    )
                    signal_group(self.processes[name], signal.SIGKILL)

    def check(self, suspect: str | None = None, grace_s: float = 0.0) -> None:
        """Raise ComponentFault for a component the watchdog found hung, a component process
        that has exited or whose liveliness token is gone; first give ``suspect`` up to
        ``grace_s`` to finish exiting."""
        for name, message in list(self._hung.items()):  # the watchdog may add one meanwhile
            raise ComponentFault(name, message)
        if suspect in self.processes and grace_s > 0:
            try:
                self.processes[suspect].wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                pass
        elif suspect in self.remote and grace_s > 0:  # its token's withdrawal on its way
            deadline = time.monotonic() + grace_s
            while suspect not in self._dead and time.monotonic() < deadline:
                time.sleep(POLL_S)
        for name, message in list(self._hung.items()):  # found while we waited
            raise ComponentFault(name, message)
        for name, process in self.processes.items():
            code = process.poll()
            if code is not None:
                raise ComponentFault(
                    name, f"component {name!r} died (exit code {code}) (log: {self.logs[name]})"
                )
        for name in self.processes:
            if name in self._dead and not self._still_alive(name):
                raise ComponentFault(
                    name, f"component {name!r} lost its bus connection (log: {self.logs[name]})"
                )
        for name in sorted(self.remote):
            if name in self._dead and not self._still_alive(name):
                raise ComponentFault(
                    name,
                    f"component {name!r} (served elsewhere) is gone: its liveliness token "
                    "was withdrawn (the process ended, or the link to its host broke)",
                )

    def _still_alive(self, name: str) -> bool:
        """Whether ``name``'s liveliness token still answers (a DELETE can also come from an
        outside session that declared and dropped a token of the same key)."""
        if self.session is None:
            return False
        if bus.token_answers(self.session, bus.alive_key(self.run_id, name), 0.5):
            self._dead.discard(name)
            return True
        return False

    def running(self) -> list[str]:
        """The components whose process runs (or, served elsewhere, whose token is up) and
        whose token has not gone."""
        local = [n for n, p in self.processes.items() if p.poll() is None and n not in self._dead]
        return local + sorted(n for n in self.remote if n in self._alive and n not in self._dead)

    def stop_watching(self) -> None:
        self._watchdog_stop.set()
        if self._watchdog is not None:
            self._watchdog.join()

    def reap(self, polite_s: float = 2.0) -> None:
        """Wait up to ``polite_s`` for every process to exit, then SIGTERM its group, then
        SIGKILL it; every child is reaped."""
        deadline = time.monotonic() + polite_s
        for process in self.processes.values():
            try:
                process.wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                signal_group(process, signal.SIGTERM)
        for process in self.processes.values():
            try:
                process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                signal_group(process, signal.SIGKILL)
                process.wait()

    def detach(self) -> None:
        if self._liveliness is not None:
            self._liveliness.undeclare()
            self._liveliness = None
        self.session = None


def process_state(pid: int) -> str | None:
    """The one-letter state of a Linux process (``R``, ``S``, ``T`` stopped, ``t`` traced,
    ``Z`` zombie ...) from ``/proc/<pid>/stat``; None where it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as stream:
            stat = stream.read()
    except OSError:
        return None
    return stat[stat.rfind(b")") + 2 :][:1].decode() or None


def signal_group(process: subprocess.Popen, sig: int) -> None:
    """Send ``sig`` to the process group of ``process`` (gone already: nothing)."""
    try:
        os.killpg(process.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
