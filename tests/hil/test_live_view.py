"""hector run --live: a Foxglove WebSocket client sees the run's channels while it runs and
decodes its messages with the advertised schemas."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from components.sdk import bus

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


BLOB = '''
import numpy as np

from components.sdk.protocol import Causality, Component, ComponentDescription, Variable


class Blob(Component):
    """A 256 x 256 uint8 image every 10 ms (64 KiB a sample): fills a socket in a moment."""

    @classmethod
    def describe(cls, parameters=None):
        image = Variable("image", Causality.OUTPUT, "uint8", (256, 256), start=0, kind="image")
        return ComponentDescription("blob", (image,), 10_000_000)

    def step(self, t_ns, dt_ns, inputs):
        return {"image": np.full((256, 256), t_ns // 10_000_000 % 256, dtype=np.uint8)}
'''

IMAGES = """
base_step: 0.01
stop_time: {stop_time}
components:
  b: {{class: "blob_component:Blob"}}
"""


def blob_run(tmp_path, stop_time, *flags) -> tuple[subprocess.Popen, int]:
    """``hector run --live`` of the Blob component for ``stop_time`` [s] simulated, in its own
    process group, on a free loopback port; (run, port)."""
    (tmp_path / "blob_component.py").write_text(BLOB)
    (tmp_path / "blob.yaml").write_text(IMAGES.format(stop_time=stop_time))
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(root)])}
    port = bus.free_loopback_port()
    run = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(tmp_path / "blob.yaml"),
         "--out", str(tmp_path / "out"), *flags, "--live", "--live-port", str(port), "--quiet"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, env=env, cwd=root,
    )  # fmt: skip
    return run, port


def masked_text_frame(text: str) -> bytes:
    """One client-to-server WebSocket text frame (masked, as RFC 6455 requires)."""
    data, mask = text.encode(), os.urandom(4)
    assert len(data) < 65536
    head = b"\x81" + (bytes([0x80 | len(data)]) if len(data) < 126 else
                      bytes([0x80 | 126]) + struct.pack(">H", len(data)))  # fmt: skip
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data))


def stalled_viewer(run, port, topic) -> socket.socket:
    """A raw TCP client with a 4 KiB receive buffer: it opens the WebSocket, subscribes to
    ``topic`` and from then on reads nothing, so the server's socket to it fills."""
    deadline = time.monotonic() + 60
    while True:
        client = socket.socket()
        client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        client.settimeout(10)
        try:
            client.connect(("127.0.0.1", port))
            break
        except OSError:
            client.close()
            assert run.poll() is None, run.communicate()
            assert time.monotonic() < deadline, "the live view did not come up"
            time.sleep(0.05)
    key = base64.b64encode(os.urandom(16)).decode()
    client.sendall(
        f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
        "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n".encode()
    )
    received = b""
    while f'"topic":"{topic}"'.encode() not in received:  # the advertise lists it
        chunk = client.recv(65536)
        assert chunk, received
        received += chunk
    assert received.startswith(b"HTTP/1.1 101"), received[:200]
    before = received[: received.index(f'"topic":"{topic}"'.encode())]
    channel = int(re.findall(rb'"id":(\d+)', before)[-1])
    client.sendall(masked_text_frame(json.dumps(
        {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel}]})))  # fmt: skip
    return client


def test_a_viewer_that_stops_reading_does_not_keep_the_run_from_exiting(tmp_path):
    """A client subscribes to a 64 KiB image channel and reads nothing more: the run (20 s
    simulated, not paced) still ends with its outcome, its "wrote" line and exit code 0 (the
    close cuts the connection instead of waiting on it), and stderr has at most one line
    about that client."""
    run, port = blob_run(tmp_path, 20.0, "--in-process")
    client = None
    try:
        client = stalled_viewer(run, port, "/b/image")
        stdout, stderr = run.communicate(timeout=60)  # hung for ever before (SDK stop())
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
        if client is not None:
            client.close()
    print(stdout, stderr)
    assert run.returncode == 0, stderr
    assert "time_limit: reached stop_time 20 s at t = 20.00 s" in stdout
    assert f"wrote {tmp_path / 'out'}/recording.mcap" in stdout
    assert "subprotocol foxglove.sdk.v1" in stdout.splitlines()[0]
    assert len([line for line in stderr.splitlines() if "client" in line]) <= 1, stderr


def test_a_stalled_viewer_reset_mid_run_costs_one_line(tmp_path):
    """A client that stopped reading is reset (RST) while the run goes on: the SDK fails one
    send per message it had queued for it (256 lines before); stderr has exactly one."""
    run, port = blob_run(tmp_path, 3.0, "--in-process", "--realtime")
    try:
        client = stalled_viewer(run, port, "/b/image")
        time.sleep(1.0)  # 100 images of 64 KiB: the sockets and the SDK's queue are full
        client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        client.close()  # with linger 0: a reset
        stdout, stderr = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    print(stderr)
    assert run.returncode == 0, stderr
    assert "time_limit" in stdout
    lost = [line for line in stderr.splitlines() if "client" in line]
    assert len(lost) == 1 and "live view: lost client 127.0.0.1:" in lost[0], stderr


def test_a_client_offering_only_the_old_subprotocol_is_refused(write_scenario, tmp_path):
    """What the start line and docs/live.md say: ``foxglove.websocket.v1`` alone gets HTTP 400,
    ``foxglove.sdk.v1`` (also after the old name) is served."""
    run, port = live_run(write_scenario(COUNTING), tmp_path / "out", "--realtime")
    try:
        answers = {}
        for offered in (["foxglove.websocket.v1"], ["foxglove.websocket.v1", "foxglove.sdk.v1"]):
            deadline = time.monotonic() + 60
            while True:
                try:
                    with connect(f"ws://127.0.0.1:{port}", subprotocols=offered,
                                 open_timeout=5) as socket_:  # fmt: skip
                        answers[offered[-1]] = socket_.subprotocol
                    break
                except InvalidStatus as refused:
                    answers[offered[-1]] = refused.response.status_code
                    break
                except OSError:
                    assert run.poll() is None, run.communicate()
                    assert time.monotonic() < deadline, "the live view did not come up"
                    time.sleep(0.1)
        assert answers == {"foxglove.websocket.v1": 400, "foxglove.sdk.v1": "foxglove.sdk.v1"}
        run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()


CLOSE_SCRIPT = """
import base64, json, os, signal, socket, sys, threading

sys.path[:0] = [sys.argv[2], sys.argv[3]]
from blob_component import Blob
from test_live_view import masked_text_frame
from orchestrator.recording.live import LiveView

live = LiveView({"b": Blob.describe()}, port=0)
live.start()
client = socket.socket()
client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
client.connect(("127.0.0.1", live.port))
key = base64.b64encode(os.urandom(16)).decode()
client.sendall(f"GET / HTTP/1.1\\r\\nHost: h\\r\\nUpgrade: websocket\\r\\nConnection: Upgrade\\r\\n"
               f"Sec-WebSocket-Key: {key}\\r\\nSec-WebSocket-Version: 13\\r\\n"
               "Sec-WebSocket-Protocol: foxglove.sdk.v1\\r\\n\\r\\n".encode())
received = b""
while b"/b/image" not in received:
    received += client.recv(65536)
client.sendall(masked_text_frame(json.dumps(
    {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 1}]})))
for k in range(400):  # 25 MiB for a client that reads nothing
    live.publish("b", "image", bytes(65536) + k.to_bytes(4, "little"), k * 10_000_000)
    threading.Event().wait(0.002)
live._cut_connections = lambda: 0  # a connection the close cannot cut: stop() never returns
if sys.argv[1] == "interrupt":
    threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()
try:
    live.close()
    print("closed", flush=True)
except KeyboardInterrupt:
    print("interrupted in close", flush=True)
"""


def test_the_close_is_bounded_and_ctrl_c_ends_it(tmp_path):
    """A live view whose stalled client cannot be cut (the SDK's stop() then never returns):
    close() still returns, saying so, and the process exits; SIGINT during the close ends it
    at once with KeyboardInterrupt (the old close sat in stop() through both)."""
    (tmp_path / "blob_component.py").write_text(BLOB)
    (tmp_path / "close.py").write_text(CLOSE_SCRIPT)
    root = Path(__file__).resolve().parents[2]
    outputs = {}
    for mode in ("wait", "interrupt"):
        process = subprocess.Popen(
            [sys.executable, str(tmp_path / "close.py"), mode, str(tmp_path),
             str(Path(__file__).parent)],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True, cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
        )  # fmt: skip
        try:
            outputs[mode] = process.communicate(timeout=60)
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        assert process.returncode == 0, outputs[mode]
    assert outputs["wait"][0] == "closed\n", outputs
    assert "did not stop within 2 s" in outputs["wait"][1], outputs
    assert outputs["interrupt"][0] == "interrupted in close\n", outputs
