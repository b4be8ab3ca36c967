"""Opt-in (``-m slow``: the first build takes minutes): the Rust robot-side client in
examples/rust_client (zenoh crate pinned to the Python package's version, TCP only, prost
messages) talks to a free-running vision block: frames out, commands back."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from components.sdk import bus

CLIENT = Path(__file__).resolve().parents[2] / "examples" / "rust_client"


@pytest.mark.slow
def test_rust_client_gets_a_command_for_every_frame(tmp_path, reap):
    cargo = shutil.which("cargo") or str(Path.home() / ".cargo" / "bin" / "cargo")
    if not Path(cargo).exists():
        pytest.fail("cargo is not installed: install Rust (rustup) to run this opt-in test")
    build = subprocess.run(
        [cargo, "build", "--release", "--quiet"], cwd=CLIENT, capture_output=True, text=True,
        timeout=1800,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-3000:]
    binary = CLIENT / "target" / "release" / "hector-camera-client"
    prefix = f"robot/{uuid.uuid4().hex[:8]}"
    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    with open(tmp_path / "vision.log", "wb") as log:
        vision = subprocess.Popen(
            [sys.executable, "-m", "orchestrator.cli", "component", "vision", "--free-running",
             "--camera-key", f"{prefix}/camera", "--pose-key", f"{prefix}/pose",
             "--command-key", f"{prefix}/command", "--goal", "10,0", "--listen", endpoint,
             "--alive-key", f"{prefix}/alive"],
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
    try:
        probe = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[endpoint])
        deadline = time.monotonic() + 60
        while not list(probe.liveliness().get(f"{prefix}/alive", timeout=1.0)):
            assert vision.poll() is None and time.monotonic() < deadline
        probe.close()
        run = subprocess.run(
            [str(binary), endpoint, f"{prefix}/camera", f"{prefix}/pose", f"{prefix}/command",
             "40"], capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        reap(vision)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[-1] == "40 commands for 40 frames", run.stdout
    stamps = [int(m) for m in re.findall(r"command t=(\d+) ns forward=0.2 m/s", run.stdout)]
    assert stamps == [1_000_000_000 + k * 50_000_000 for k in range(40)]
