"""Shared fixtures: write a scenario YAML, check it, run it through real processes and Zenoh."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from orchestrator.engine import Orchestrator
from orchestrator.graph import check
from orchestrator.recording import read_signals
from orchestrator.scenario import load_scenario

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


def run_hector_cli(*args, timeout=120):
    """``hector ARGS...`` in a fresh Python process from the repository root; the completed
    process with its stdout and stderr as text."""
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


@pytest.fixture
def hector():
    """hector(*args, timeout=120) -> subprocess.CompletedProcess of the CLI (text output)."""
    return run_hector_cli
