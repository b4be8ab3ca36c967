"""hector run --live: a Foxglove WebSocket client sees the run's channels while it runs and
decodes its messages with the advertised schemas."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import signal
import struct
import subprocess
import sys
import time

from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from websockets.sync.client import connect

from components import bus

COUNTING = """
base_step: 0.01
stop_time: 4.0
components:
  c: {component: counter}
"""


def message_class(channel):
    pool = descriptor_pool.DescriptorPool()
    for file in FileDescriptorSet.FromString(base64.b64decode(channel["schema"])).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def live_run(scenario, out, *flags) -> tuple[subprocess.Popen, int]:
    """``hector run SCENARIO --live`` on a free port, in its own process group; (run, port)."""
    port = bus.free_loopback_port()
    run = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out", str(out),
         *flags, "--live", "--live-port", str(port), "--quiet"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    return run, port


@contextlib.contextmanager
def viewer(run, port, retry_s: float, **options):
    """A Foxglove WebSocket client of the run's live view once it listens (bounded wait), and
    the channels it advertised, by topic, once ``/c/count`` is among them; closed on exit."""
    deadline = time.monotonic() + 60
    while True:
        try:
            socket = connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=5,
                **options,
            )  # fmt: skip
            break
        except OSError:
            assert run.poll() is None, run.communicate()
            assert time.monotonic() < deadline, "the live view did not come up"
            time.sleep(retry_s)
    with socket:
        channels = {}
        while "/c/count" not in channels:
            message = json.loads(socket.recv(timeout=10))
            if message["op"] == "advertise":
                channels.update({c["topic"]: c for c in message["channels"]})
        yield socket, channels


def test_a_websocket_client_follows_the_run(write_scenario, tmp_path):
    run, port = live_run(write_scenario(COUNTING), tmp_path / "out", "--realtime")
    try:
        with viewer(run, port, 0.1) as (socket, channels):
            count = channels["/c/count"]
            assert count["encoding"] == "protobuf" and count["schemaName"] == "hector.Tensor"
            socket.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 7, "channelId": count["id"]}]}))  # fmt: skip
            Tensor = message_class(count)
            samples = []
            while len(samples) < 5:
                frame = socket.recv(timeout=10)
                if isinstance(frame, bytes) and frame[0] == 1:  # message data
                    subscription, stamp = struct.unpack_from("<IQ", frame, 1)
                    assert subscription == 7
                    decoded = Tensor.FromString(frame[13:])
                    samples.append((stamp, decoded.timestamp_ns, decoded.values[0]))
        for stamp, inner_stamp, value in samples:  # count(t) = t / 10 ms, stamped t
            assert stamp == inner_stamp and abs(value - stamp / 10_000_000) < 1e-9
        assert samples == sorted(samples)
        _, stderr = run.communicate(timeout=60)
        assert run.returncode == 0, stderr
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()


FAST_COUNTING = """
base_step: 0.001
stop_time: 20.0
components:
  c: {component: counter}
"""


def test_a_viewer_that_never_reads_does_not_hold_the_run_back(write_scenario, tmp_path):
    """A client subscribes to a channel and then reads nothing while the run (not paced, 20000
    ticks) publishes as fast as it steps: the run ends normally, and what the client finds
    afterwards is far fewer samples than were published (the server dropped them instead of
    blocking the loop)."""
    run, port = live_run(write_scenario(FAST_COUNTING), tmp_path / "out", "--in-process")
    try:
        with viewer(run, port, 0.01, max_size=None, max_queue=None) as (socket, channels):
            socket.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 1, "channelId": channels["/c/count"]["id"]}]}))  # fmt: skip
            _, stderr = run.communicate(timeout=120)  # we read nothing meanwhile
            assert run.returncode == 0, stderr
            received = 0
            try:
                while True:
                    frame = socket.recv(timeout=2)
                    received += isinstance(frame, bytes) and frame[0] == 1
            except Exception:  # drained (TimeoutError), or the server closed at the end
                pass
        print(f"received {received} of 20000")
        assert 0 < received < 20000 // 2, received
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
