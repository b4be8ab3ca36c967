"""Free-running mode: a component stepped by arriving samples with their own time stamps, bad
samples dropped and counted, on real Zenoh sessions for the vision block."""

from __future__ import annotations

import sys
import time
import uuid
from collections.abc import Mapping

import numpy as np
import pytest
import zenoh

from components.sdk import bus, wire
from components.sdk.free_running import FreeRunner, parse_goal
from components.sdk.protocol import Causality, Component, ComponentDescription, Variable
from components.vision.component import Vision

MS = 1_000_000


class StepLog(Component):
    """Outputs the dt of each step and the held input it saw."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "steplog",
            (
                Variable("x", Causality.INPUT, start=0.0),
                Variable("hold", Causality.INPUT, start=-1.0),
                Variable("dt", Causality.OUTPUT, unit="s", start=0.0),
                Variable("seen_hold", Causality.OUTPUT, start=0.0),
            ),
            50 * MS,
            feedthrough=True,
        )

    def setup(self, parameters: Mapping, seed, start_ns, world=None):
        return None

    def step(self, t_ns, dt_ns, inputs):
        return {"dt": dt_ns / 1e9, "seen_hold": float(inputs["hold"])}


def scalar(value, t_ns, name="x"):
    return wire.encode(Variable(name, Causality.INPUT), np.float64(value), t_ns)


def decoded(payload):
    return wire.decode_with_time("tensor", payload)


def test_each_frame_steps_with_its_own_interval_and_bad_ones_are_dropped():
    lines = []
    runner = FreeRunner(StepLog, "x", log=lines.append)
    out = runner.on_sample("x", scalar(1.0, 1000 * MS))  # first frame: nominal dt
    assert decoded(out["dt"]) == (pytest.approx(0.05), 1000 * MS)
    assert decoded(out["seen_hold"])[0] == -1.0  # no hold sample yet: its start value
    assert runner.on_sample("hold", scalar(7.0, 1010 * MS, "hold")) == {}
    out = runner.on_sample("x", scalar(2.0, 1070 * MS))  # 70 ms later: a 70 ms step
    assert decoded(out["dt"])[0] == pytest.approx(0.070)
    assert decoded(out["seen_hold"])[0] == 7.0
    assert runner.on_sample("x", scalar(3.0, 1070 * MS)) == {}  # duplicate
    assert runner.on_sample("x", scalar(3.0, 1060 * MS)) == {}  # out of order
    assert runner.on_sample("x", b"\x08\xff garbage") == {}  # malformed
    assert runner.on_sample("hold", b"\x01\x02") == {}  # malformed hold: keeps 7
    out = runner.on_sample("x", scalar(4.0, 1300 * MS))  # 230 ms gap: stepped, counted
    assert decoded(out["dt"])[0] == pytest.approx(0.230)
    assert decoded(out["seen_hold"])[0] == 7.0
    for _ in range(3):  # more of the same kinds: counted, not logged again
        runner.on_sample("x", scalar(5.0, 1300 * MS))
        runner.on_sample("x", b"junk")
    c = runner.counters
    assert (c.steps, c.duplicate, c.out_of_order, c.malformed, c.gaps) == (3, 4, 1, 5, 1)
    assert c.frames == 3 + 4 + 1 + 4
    # one line per kind: no hold yet, duplicate, out of order, malformed x, malformed hold, gap
    assert len(lines) == 6, lines
    assert sum("dropped a duplicate x frame" in line for line in lines) == 1
    assert sum("dropped an out-of-order x frame" in line for line in lines) == 1
    assert sum("malformed x" in line for line in lines) == 1
    assert sum("malformed hold" in line for line in lines) == 1
    assert "3 steps" in runner.summary() and "4 duplicate" in runner.summary()


def test_vision_filters_use_the_frame_interval():
    """The same two frames 50 ms and 100 ms apart give different EMD outputs: dt reaches the
    filters (a constant-rate stepper would give the same)."""
    rng = np.random.default_rng(0)
    first = rng.integers(100, 900, (400, 400)).astype(np.uint16)
    image = Variable("image", Causality.INPUT, "uint16", (400, 400), kind="image")
    results = []
    for gap_ms in (50, 100):  # the same four frames (moving 2 px each), 50 or 100 ms apart
        runner = FreeRunner(Vision, "image", log=lambda line: None, outputs=["can_measured"])
        for k in range(4):
            frame = np.roll(first, 2 * k, axis=1)
            out = runner.on_sample("image", wire.encode(image, frame, k * gap_ms * MS))
        results.append(decoded(out["can_measured"])[0])
    assert results[0] > 0 and results[1] > 0 and results[0] != results[1]


def test_free_running_vision_on_the_bus(tmp_path, reap, spawn):
    """A stand-in robot publishes frames in wall-clock time (one duplicate, one out of order,
    one malformed, one late): the block answers every accepted frame, stamped with it, with
    exactly the command a local block fed the same frames computes."""
    prefix = f"test/{uuid.uuid4().hex[:8]}"
    port = bus.free_loopback_port()
    log_path = tmp_path / "vision.log"
    command = [
        sys.executable, "-m", "orchestrator.cli", "component", "vision", "--free-running",
        "--camera-key", f"{prefix}/camera", "--pose-key", f"{prefix}/pose",
        "--command-key", f"{prefix}/command", "--goal", "10,0",
        "--listen", f"tcp/127.0.0.1:{port}", "--alive-key", f"{prefix}/alive",
    ]  # fmt: skip
    child = spawn(command, log_path)
    session = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[f"tcp/127.0.0.1:{port}"])
    commands = []
    subscriber = session.declare_subscriber(
        f"{prefix}/command", lambda s: commands.append(s.payload.to_bytes())
    )
    image = Variable("image", Causality.INPUT, "uint16", (400, 400), kind="image")
    pose = Variable("body_pose", Causality.INPUT, "float64", (7,), kind="pose")
    texture = np.random.default_rng(1).integers(100, 900, (400, 400)).astype(np.uint16)
    sent = []  # (input, payload) in the order published
    try:
        deadline = time.monotonic() + 60
        while not list(session.liveliness().get(f"{prefix}/alive", timeout=1.0)):
            assert child.poll() is None, log_path.read_text()
            assert time.monotonic() < deadline, "free-running vision did not come up"
        # the stand-in robot must not lose a frame on a loaded machine (zenoh's default
        # congestion control drops samples when the link's queue is full): block instead
        block = zenoh.CongestionControl.BLOCK
        camera = session.declare_publisher(f"{prefix}/camera", congestion_control=block)
        poses = session.declare_publisher(f"{prefix}/pose", congestion_control=block)
        while not (camera.matching_status.matching and poses.matching_status.matching):
            assert time.monotonic() < deadline, "the block's subscribers were not matched"
            time.sleep(0.02)
        # and the block's command publisher has seen our subscriber (else the first command
        # can be published before the route to us exists, on a loaded machine)
        while f"{prefix}/command: a subscriber is listening" not in log_path.read_text():
            assert time.monotonic() < deadline, "the block never saw our command subscriber"
            time.sleep(0.02)
        payload = wire.encode(pose, [0, 0, 0.3, 0, 0, 0, 1], 0)
        poses.put(payload)
        sent.append(("body_pose", payload))
        time.sleep(0.1)  # the pose before the first frame (two publishers, two streams)
        t_ns = 0
        shifts = [50] * 8 + [0, -20, None, 120] + [50] * 4  # ms after the last frame
        for k, shift in enumerate(shifts):
            if shift is None:
                payload = b"not a frame"
            else:
                payload = wire.encode(image, np.roll(texture, 2 * k, axis=1), t_ns + shift * MS)
                t_ns = max(t_ns, t_ns + shift * MS)
            camera.put(payload)
            sent.append(("image", payload))
            time.sleep(0.05)
        accepted = sum(1 for s in shifts if s is not None and s > 0)
        while len(commands) < accepted and time.monotonic() < deadline:
            time.sleep(0.05)
        assert child.poll() is None  # bad frames did not kill it
    finally:
        subscriber.undeclare()
        session.close()
        reap(child)
    local = FreeRunner(Vision, "image", world=parse_goal("10,0"), log=lambda line: None,
                       outputs=["command"])  # fmt: skip
    expected = [out["command"] for name, p in sent if (out := local.on_sample(name, p))]
    assert len(expected) == accepted == 13
    assert commands == expected  # byte for byte, stamps included
    assert child.returncode == 0
    text = log_path.read_text()
    assert text.count("dropped a duplicate") == 1 and text.count("dropped an out-of-order") == 1
    assert text.count("malformed image") == 1 and "after the last one" in text
    assert "1 duplicate, 1 out of order, 1 malformed" in text.splitlines()[-1]
