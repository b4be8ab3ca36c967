"""Shared by the hardware-in-the-loop tests: stop and reap a child started in its own session."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest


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
    return reap_process
