"""Resident memory of the free-running vision block over robot sessions that connect, stream
and leave (issue 35, item 6).

A free-running block (``hector component vision --free-running --encoding ros2``) listens on a
free loopback port; each robot session opens its own Zenoh session (peer mode, the project's
settings: shared memory on, as Zenoh's default), waits until the block's subscription is
matched, streams ``--frames`` 400 x 400 mono16 frames (320 kB each) on the documented
rmw_zenoh camera key in CDR, and closes. After each session the block's VmRSS is read from
/proc.

Where the memory goes: a Zenoh peer with shared memory on hands every new session's 16 MiB
transport pool (``/dev/shm/*.zenoh``) to a receiver that takes shared memory, which keeps it
mapped and resident after the session has gone (Zenoh's receivers never detach an attached
segment: eclipse-zenoh/zenoh issues 1700 and 2787; the amount is the sender's
``transport/shared_memory/transport_optimization/pool_size``). So the block opens its session
with ``transport/shared_memory/enabled: false`` (components/sdk/free_running.py,
BLOCK_ZENOH_SETTINGS): large payloads come over TCP and nothing is kept per session.
``--shared-memory`` runs the block with it on (``--zenoh-shared-memory``), for the comparison.

    python benchmarks/session_memory.py [--sessions 50] [--frames 10] [--shared-memory]

Last line: ``RESULT rss_growth_after_first_mb=<RSS after the last session - after the first>``.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from components.sdk import bus, ros2  # noqa: E402

DOMAIN = 3
MS = 1_000_000


def rss_mb(pid: int) -> float:
    """VmRSS of process ``pid`` [MB]."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for {pid}")


def image_cdr(pixels: np.ndarray, stamp_ns: int) -> bytes:
    types = ros2.typestore().types
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="cam"
    )
    message = types[ros2.IMAGE](
        header=header, height=400, width=400, encoding="mono16", is_bigendian=0, step=800,
        data=np.ascontiguousarray(pixels, "<u2").view(np.uint8).ravel(),
    )  # fmt: skip
    return bytes(ros2.typestore().serialize_cdr(message, ros2.IMAGE))


def robot_session(endpoint: str, key: str, frames: list[bytes], deadline: float) -> None:
    """One robot: connect, wait for the block's subscription, stream the frames, leave."""
    session = bus.open_session(listen=[], connect=[endpoint])
    try:
        camera = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        while not camera.matching_status.matching:
            if time.monotonic() > deadline:
                raise TimeoutError("the block's subscription was not matched")
            time.sleep(0.01)
        for payload in frames:
            camera.put(payload)
            time.sleep(0.02)
        camera.undeclare()
    finally:
        session.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, default=50)
    parser.add_argument("--frames", type=int, default=10, help="frames per session")
    parser.add_argument(
        "--shared-memory", action="store_true", help="the block with Zenoh shared memory on"
    )
    args = parser.parse_args()
    port = bus.free_loopback_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    command = [
        sys.executable, "-m", "orchestrator.cli", "component", "vision", "--free-running",
        "--encoding", "ros2", "--camera-topic", "/camera/image_raw", "--pose-topic", "/pose",
        "--command-topic", "/cmd_vel", "--ros-domain-id", str(DOMAIN), "--listen", endpoint,
    ]  # fmt: skip
    if args.shared_memory:
        command.append("--zenoh-shared-memory")
    with tempfile.TemporaryDirectory() as folder:
        log = open(Path(folder) / "vision.log", "wb")  # noqa: SIM115
        block = subprocess.Popen(
            command, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
        try:
            key = ros2.topic_key(DOMAIN, "/camera/image_raw", ros2.IMAGE)
            texture = np.random.default_rng(0).integers(100, 60000, (400, 400)).astype(np.uint16)
            stamp = 1_700_000_000 * 1_000_000_000
            deadline = time.monotonic() + 120
            rss = []
            for _ in range(args.sessions):
                frames = []
                for k in range(args.frames):
                    stamp += 50 * MS
                    frames.append(image_cdr(np.roll(texture, k, axis=1), stamp))
                robot_session(endpoint, key, frames, deadline)
                time.sleep(0.2)  # the block has stepped the last frames and closed the link
                if block.poll() is not None:
                    raise RuntimeError((Path(folder) / "vision.log").read_text())
                rss.append(rss_mb(block.pid))
        finally:
            if block.poll() is None:
                os.killpg(block.pid, signal.SIGTERM)
            try:
                block.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(block.pid, signal.SIGKILL)
                block.wait()
            log.close()
    steps = ", ".join(f"{v:.0f}" for v in rss[:: max(1, len(rss) // 10)])
    print(f"block RSS [MB] after sessions 1, ...: {steps}; after the last {rss[-1]:.1f}")
    growth = rss[-1] - rss[0]
    per_session = growth / max(1, len(rss) - 1)
    mode = "shared memory on" if args.shared_memory else "shared memory off (the block's default)"
    print(f"{mode}: {len(rss)} sessions of {args.frames} frames, {per_session:.2f} MB per session")
    print(f"RESULT rss_growth_after_first_mb={growth:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
