"""hector sweep on a real Dask cluster (``dask scheduler`` + ``dask worker`` processes on
loopback) whose scheduler is lost mid-run: results.csv and the run folders agree at exit and
after the runs left on the worker have ended."""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from components.sdk import bus
from tests.scenarios import counting

ROOT = Path(__file__).resolve().parents[2]

COUNTING = counting()


def _agreement(out: Path) -> tuple[dict, dict]:
    """({stop_time: outcome} of results.csv, {stop_time: outcome} of the run folders in place,
    read from their markers); run folders are ``stop_time=<v>/trial0``."""
    with open(out / "results.csv") as stream:
        table = {row["stop_time"]: row["outcome"] for row in csv.DictReader(stream)}
    folders = {}
    for marker in out.glob("stop_time=*/trial0/sweep_run.json"):
        folders[marker.parent.parent.name.split("=", 1)[1]] = json.loads(marker.read_text())["row"][
            "outcome"
        ]
    return table, folders


@pytest.mark.parametrize("kill", [signal.SIGTERM, signal.SIGKILL])
def test_a_lost_scheduler_leaves_results_and_folders_in_agreement(
    write_scenario, tmp_path, kill, reap
):
    """One quick run finishes, two long ones (~10 s) are under way on the worker when the
    scheduler is killed: the sweep exits 1 at once with one line about the scheduler (no
    traceback); results.csv holds the quick run as finished and the two as errors, and no
    folder of theirs is in place, neither at exit nor once the worker has finished them."""
    from distributed import Client

    path = write_scenario(COUNTING)
    out = tmp_path / "sweep"
    port = bus.free_loopback_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    common = {"cwd": ROOT, "env": env, "start_new_session": True, "stdin": subprocess.DEVNULL}
    processes = []
    try:
        scheduler = subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
             "--port", str(port), "--dashboard-address", "127.0.0.1:0"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **common,
        )  # fmt: skip
        processes.append(scheduler)
        worker = subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nthreads", "2",
             "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0",
             "--local-directory", str(tmp_path / "scratch")],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **common,
        )  # fmt: skip
        processes.append(worker)
        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        sweep = subprocess.Popen(
            [sys.executable, "-m", "orchestrator.cli", "sweep", str(path), "--out", str(out),
             "--vary", "stop_time=0.05,1000,1001", "--trials", "1", "--scheduler", address],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **common,
        )  # fmt: skip
        processes.append(sweep)
        deadline = time.monotonic() + 120
        results = out / "results.csv"
        while not (results.is_file() and len(results.read_text().splitlines()) >= 2):
            assert sweep.poll() is None, sweep.communicate()
            assert time.monotonic() < deadline, "the quick run did not finish"
            time.sleep(0.1)
        time.sleep(1.0)  # the long runs are under way
        assert list(out.rglob(".trial0.attempt-*")), "the long runs did not start"
        os.killpg(scheduler.pid, kill)
        stdout, stderr = sweep.communicate(timeout=120)
        at_exit = _agreement(out)
        worker.wait(timeout=120)  # it ends once the long runs are over (~10 s)
        after = _agreement(out)
    finally:
        for process in reversed(processes):
            reap(process)
    print(stdout, stderr)
    table = {"0.05": "time_limit", "1000": "error", "1001": "error"}
    assert at_exit == (table, {"0.05": "time_limit"}), at_exit
    assert after == at_exit, after  # before: the long runs landed as time_limit meanwhile
    assert sweep.returncode == 1, stderr
    assert "Traceback" not in stdout + stderr, stderr
    assert (stdout + stderr).count("lost the Dask scheduler") == 1, stdout
    assert not (out / ".staging").exists()  # the abandoned runs removed their own folders


def _listening(group: int) -> list[tuple[str, int]]:
    """(address, port) of every listening TCP socket of the processes in process group
    ``group`` (from /proc: each process's socket inodes, matched in /proc/net/tcp{,6})."""
    inodes = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) != group:  # the 5th field of stat: the process group
                continue
            for fd in (entry / "fd").iterdir():
                link = os.readlink(fd)
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue  # gone meanwhile
    found = []
    for table, width in (("/proc/net/tcp", 4), ("/proc/net/tcp6", 16)):
        for line in Path(table).read_text().splitlines()[1:]:
            parts = line.split()
            if parts[3] != "0A" or parts[9] not in inodes:  # 0A: LISTEN
                continue
            address, port = parts[1].split(":")
            raw = bytes.fromhex(address)
            if width == 4:
                host = socket.inet_ntop(socket.AF_INET, raw[::-1])
            else:  # four little-endian 32-bit words
                words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                host = socket.inet_ntop(socket.AF_INET6, words)
            found.append((host, int(port, 16)))
    return found


def _recipe_lines() -> list[str]:
    """The ``dask`` commands of docs/cluster.md's loopback block, continuation lines joined."""
    text = (ROOT / "docs" / "cluster.md").read_text()
    block = text.split("## On one machine, on loopback", 1)[1].split("```bash\n", 1)[1]
    block = block.split("```", 1)[0].replace("\\\n", " ")
    return [line.strip().rstrip("&").strip() for line in block.splitlines() if " dask " in
            f" {line.replace('.venv/bin/', '')}"]  # fmt: skip


def test_the_loopback_recipe_listens_on_loopback_only(tmp_path, reap):
    """docs/cluster.md's scheduler and worker lines (its ports replaced by free ones): every
    listening socket of theirs (scheduler, dashboards, nannies, workers) is on 127.0.0.1."""
    from distributed import Client

    scheduler_line, worker_line = _recipe_lines()
    port, dashboard = bus.free_loopback_port(), bus.free_loopback_port()
    common = {"cwd": ROOT, "env": {**os.environ, "PYTHONPATH": str(ROOT)},
              "start_new_session": True, "stdin": subprocess.DEVNULL,
              "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}  # fmt: skip

    def command(line: str) -> list[str]:
        line = line.replace("8786", str(port)).replace("8787", str(dashboard))
        line = line.replace("/tmp/dask-hector", str(tmp_path / "scratch"))
        words = line.split()
        assert words[0] == ".venv/bin/dask", line
        return [sys.executable, "-m", "dask", *words[1:]]

    processes = []
    try:
        processes.append(subprocess.Popen(command(scheduler_line), **common))
        processes.append(subprocess.Popen(command(worker_line), **common))
        with Client(f"tcp://127.0.0.1:{port}", timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        listening = {process.pid: _listening(process.pid) for process in processes}
    finally:
        for process in reversed(processes):
            reap(process)
    print(listening)
    scheduler, workers = listening[processes[0].pid], listening[processes[1].pid]
    assert {p for _, p in scheduler} >= {port, dashboard}, scheduler
    # 2 nannies and 2 workers, each worker with its dashboard: 6 sockets at least
    assert len(workers) >= 6, workers
    assert {host for host, _ in scheduler + workers} == {"127.0.0.1"}, listening
