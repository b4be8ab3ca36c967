"""Shared fixtures: write a scenario YAML, check it, run it through real processes and Zenoh."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from mcap.stream_reader import StreamReader

from orchestrator.engine.bus import Orchestrator
from orchestrator.recording.mcap_file import read_signals
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def write_scenario(tmp_path):
    """write_scenario(text, name="s.yaml") -> Path of a dedented YAML file in tmp_path."""

    def write(text: str, name: str = "s.yaml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path

    return write


def run_plan(path: Path, out: Path, overrides=None, seed=None, **kwargs):
    """Load, check and run a scenario file; returns (orchestrator, result)."""
    plan = check(load_scenario(path, overrides or [], seed))
    orchestrator = Orchestrator(plan, out, **kwargs)
    result = orchestrator.run()
    return orchestrator, result


@pytest.fixture
def run_scenario_file():
    return run_plan


@pytest.fixture
def read_recording():
    return read_signals


def run_hector_cli(*args, timeout=120, cwd=ROOT):
    """``hector ARGS...`` in a fresh Python process from ``cwd`` (the repository root); the
    completed process with its stdout and stderr as text."""
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )


@pytest.fixture
def hector():
    """hector(*args, timeout=120) -> subprocess.CompletedProcess of the CLI (text output)."""
    return run_hector_cli


def reap_process(process: subprocess.Popen) -> None:
    """SIGTERM the child's process group (it was started with start_new_session), wait up to
    20 s, then SIGKILL it; always waited for, so nothing is left behind."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


@pytest.fixture
def reap():
    """reap(process): stop and reap a child started with start_new_session."""
    return reap_process


def spawn_logged(argv, log_path, **options) -> subprocess.Popen:
    """Start ``argv`` in its own process group (start_new_session: :func:`reap_process` can
    stop all of it), stdin closed, stdout and stderr into ``log_path``."""
    with open(log_path, "wb") as log:
        return subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True, **options,
        )  # fmt: skip


@pytest.fixture(scope="session")
def spawn():
    """spawn(argv, log_path, **Popen options): a child in its own process group, logged."""
    return spawn_logged


#: MCAP records that hold file offsets (they move with the metadata's length) or a CRC
OFFSET_RECORDS = ("ChunkIndex", "MetadataIndex", "SummaryOffset", "Footer", "DataEnd")


def records_of(path) -> list:
    """Every record of an MCAP file in file order, as comparable tuples; offset and CRC records
    left out, and the ``run`` metadata without its run id and execution mode."""
    records = []
    with open(path, "rb") as stream:
        for record in StreamReader(stream).records:
            kind = type(record).__name__
            if kind in OFFSET_RECORDS:
                continue
            if kind == "Metadata" and record.name == "run":
                fields = {
                    k: v for k, v in record.metadata.items() if k not in ("run_id", "execution")
                }
                records.append((kind, record.name, sorted(fields.items())))
                continue
            records.append((kind, sorted(vars(record).items())))
    return records


@pytest.fixture(scope="session")
def mcap_records():
    """mcap_records(path): an MCAP file's records as comparable tuples (:func:`records_of`)."""
    return records_of
