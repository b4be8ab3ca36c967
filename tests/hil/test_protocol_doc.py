"""docs/protocol.md stays true: its free-running command and its Python robot-side example run
against each other (the example's code is taken from the document as it is)."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import subprocess
import time
from pathlib import Path

import pytest

from components.sdk import bus

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", DOC.read_text(), flags=re.S)


@pytest.mark.parametrize("encoding", ["protobuf", "ros2"])
def test_the_documented_example_talks_to_the_documented_command(tmp_path, reap, encoding):
    ros = encoding == "ros2"
    (command_text,) = [
        b for b in blocks("bash") if "--free-running" in b and ("--encoding ros2" in b) == ros
    ]
    (example,) = [b for b in blocks("python") if ("rosbags" in b) == ros]
    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    argv = shlex.split(command_text.replace("\\\n", " "))
    argv = [endpoint if a == "tcp/127.0.0.1:7447" else a for a in argv]
    assert argv[0] == ".venv/bin/hector" and "tcp/127.0.0.1:7447" not in argv
    root = DOC.parents[1]
    argv[0] = str(root / ".venv" / "bin" / "hector")
    if not Path(argv[0]).exists():  # a venv elsewhere: the same CLI through this interpreter
        import sys

        argv[:1] = [sys.executable, "-m", "orchestrator.cli"]
    argv += ["--alive-key", "doc/alive"]
    with open(tmp_path / "vision.log", "wb") as log:
        child = subprocess.Popen(
            argv, cwd=root, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
    try:
        probe = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[endpoint])
        deadline = time.monotonic() + 60
        while not list(probe.liveliness().get("doc/alive", timeout=1.0)):
            assert child.poll() is None, (tmp_path / "vision.log").read_text()
            assert time.monotonic() < deadline, "the free-running vision block did not come up"
        probe.close()
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(example, str(DOC), "exec"), {"ENDPOINT": endpoint})  # noqa: S102
    finally:
        reap(child)
    match = re.match(
        r"(\d+) (commands|twists), the last stamped (\d+) ns: forward (\S+) m/s",
        printed.getvalue(),
    )
    assert match, printed.getvalue()
    count, stamp, forward = int(match[1]), int(match[3]), float(match[4])
    assert match[2] == ("twists" if ros else "commands")
    assert child.returncode == 0
    log = (tmp_path / "vision.log").read_text()
    if ros:  # a 12-bit camera at 30 Hz: converted by its bit depth, 4 s translations
        t0 = 1_700_000_000_000_000_000
        assert 45 <= count <= 60 and float(forward) == 0.2
        assert stamp in {t0 + round(k * 1e9 / 30) for k in range(60)}  # a frame's own time
        assert "16-bit ones (mono16, rgb16, ...) at bit depth 12 x 0.249817" in log
        assert "camera period 33.333 ms (30.00 Hz)" in log
        assert re.search(r"\d+ frames, \d+ steps; dropped: 0 duplicate, 0 out of order, 0 "
                         r"malformed, 0 queue full; 0 lost on the way", log)  # fmt: skip
        assert "period 33.333 ms (measured)" in log.strip().splitlines()[-1]
    else:
        assert 30 <= count <= 40 and float(forward) == 0.2
        assert stamp >= 1_000_000_000 and stamp % 50_000_000 == 0  # a frame's own time
        assert "at bit depth 10 x 1 " in log
