"""A sweep's local Dask cluster, hosted in a process of its own.

A ``LocalCluster`` made in the caller's process starts its worker processes with
multiprocessing's ``spawn``, which re-imports the caller's ``__main__``: a script without an
``if __name__ == "__main__":`` guard would run its sweep again in every worker, and code read
from stdin cannot be re-imported at all. The cluster is therefore made in a child process,
``python -m orchestrator.sweep.cluster WORKERS`` (its ``__main__`` is this module, guarded), and
the caller's client connects to it by address: a sweep runs from a guard-free script, stdin,
``python -c`` or a notebook kernel alike, and the caller's ``__main__`` is never imported again.

The host process prints one line, ``ready <scheduler address> <dashboard address>``, when the
cluster is up, and closes the cluster when its stdin closes (:meth:`ClusterHost.close`); it
dies with its parent however that ends (SIGKILL included), and its workers with it. It runs in
a session of its own, so a terminal's Ctrl-C reaches only the caller, which cancels the runs
and closes the cluster. The scheduler's and workers' dashboards listen on free loopback ports
(never a fixed one: no "port 8787 is already in use").
"""

from __future__ import annotations

import logging
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from components.sdk.runner import PARENT_PID_ENV

#: how long the caller waits for the cluster to come up [s]
START_TIMEOUT_S = 120.0
#: how long closing waits for the host to stop its workers before it is killed [s]
CLOSE_TIMEOUT_S = 30.0
#: every dashboard on a free port of the loopback interface
LOOPBACK_FREE_PORT = "127.0.0.1:0"


@dataclass
class ClusterHost:
    """The child process that hosts a ``LocalCluster`` of ``workers`` processes (one thread
    each); :meth:`start` returns the scheduler's address, :meth:`close` ends the cluster."""

    workers: int
    process: subprocess.Popen | None = None
    dashboard: str = ""  #: the scheduler's dashboard, ``http://127.0.0.1:PORT/status``

    def start(self, timeout_s: float = START_TIMEOUT_S) -> str:
        """Start the host and wait until its cluster is up; the scheduler's address. A host
        that fails to start is a ``RuntimeError`` with the tail of its error output."""
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        env[PARENT_PID_ENV] = str(os.getpid())
        self._stderr = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "orchestrator.sweep.cluster", str(self.workers)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            env=env,
            start_new_session=True,  # Ctrl-C in a terminal is the caller's alone
        )
        line = self._ready_line(timeout_s)
        _, address, dashboard = line.split()
        self.dashboard = f"http://{dashboard}/status"
        return address

    def _ready_line(self, timeout_s: float) -> str:
        assert self.process is not None and self.process.stdout is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.process.stdout], [], [], 0.2)
            if ready:
                line = self.process.stdout.readline().decode()
                if line.startswith("ready "):
                    return line
                if not line:  # the host ended
                    break
            elif self.process.poll() is not None:
                break
        self.close()
        raise RuntimeError(f"the local Dask cluster did not start: {self._error_tail()}")

    def _error_tail(self) -> str:
        self._stderr.seek(0)
        lines = self._stderr.read().decode(errors="replace").strip().splitlines()
        return lines[-1] if lines else "no output"

    def close(self) -> None:
        """Close the host's stdin (the host closes its cluster and exits); kill it if it has
        not exited within :data:`CLOSE_TIMEOUT_S`."""
        if self.process is None:
            return
        try:
            if self.process.stdin is not None:
                self.process.stdin.close()
            self.process.wait(CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
        finally:
            if self.process.stdout is not None:
                self.process.stdout.close()
            self._stderr.close()
            self.process = None


def host(workers: int) -> None:
    """The host process: a ``LocalCluster`` of ``workers`` processes, up until stdin closes."""
    import warnings

    from components.sdk.runner import die_with_parent

    die_with_parent(signal.SIGKILL)  # the nannies in this process, so their workers, go too
    warnings.simplefilter("ignore")  # Dask's warnings are no concern of the sweep's caller
    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=max(1, workers),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=LOOPBACK_FREE_PORT,
        worker_dashboard_address=LOOPBACK_FREE_PORT,
        silence_logs=logging.ERROR,
    )
    try:
        port = cluster.scheduler.http_server.port
        print(f"ready {cluster.scheduler_address} 127.0.0.1:{port}", flush=True)
        sys.stdin.buffer.read()  # until the caller closes it, or dies
    finally:
        cluster.close()


if __name__ == "__main__":
    host(int(sys.argv[1]))
