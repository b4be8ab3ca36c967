"""The vision block on a ROS 2 robot: CDR messages from rosbags, rmw_zenoh's key expressions,
attachments and graph tokens, and a robot-side session of plain eclipse-zenoh that streams
frames and a pose to the free-running block and reads its Twist commands."""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np
import pytest
import zenoh

from components.sdk import bus, ros2, wire
from components.sdk.free_running import ROS2, FreeRunner, parse_goal
from components.sdk.protocol import Causality, Variable
from components.vision.component import Vision

MS = 1_000_000
IMAGE = Variable("image", Causality.INPUT, "uint16", (400, 400), kind="image")
POSE = Variable("body_pose", Causality.INPUT, "float64", (7,), kind="pose")
COMMAND = Variable("command", Causality.OUTPUT, "float64", (2,), "m/s, rad/s")


def image_message(pixels: np.ndarray, encoding: str, t_ns: int, big_endian=False, pad=0):
    """A sensor_msgs/msg/Image as a camera driver would fill it (rows padded by ``pad``)."""
    types = ros2.typestore().types
    height, width = pixels.shape[:2]
    order = ">" if big_endian else "<"
    rows = np.ascontiguousarray(pixels, dtype=pixels.dtype.newbyteorder(order))
    rows = rows.reshape(height, -1).view(np.uint8)
    rows = np.hstack([rows, np.zeros((height, pad), np.uint8)])
    sec, nanosec = divmod(t_ns, 1_000_000_000)
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="cam"
    )
    message = types[ros2.IMAGE](
        header=header, height=height, width=width, encoding=encoding,
        is_bigendian=int(big_endian), step=rows.shape[1], data=rows.ravel(),
    )  # fmt: skip
    return bytes(ros2.typestore().serialize_cdr(message, ros2.IMAGE))


def test_images_decode_in_every_camera_encoding():
    rng = np.random.default_rng(0)
    mono16 = rng.integers(0, 1024, (6, 5)).astype(np.uint16)
    t_ns = 1_700_000_000_123_456_789
    for big_endian in (False, True):
        for pad in (0, 3):
            payload = image_message(mono16, "mono16", t_ns, big_endian, pad)
            array, stamp = ros2.decode(IMAGE, payload)
            assert stamp == t_ns and array.dtype == np.uint16
            np.testing.assert_array_equal(array, mono16)
    rgb = rng.integers(0, 256, (6, 5, 3)).astype(np.uint8)
    for encoding in ("rgb8", "bgr8"):  # the green channel either way (the paper's input)
        array, _ = ros2.decode(IMAGE, image_message(rgb, encoding, t_ns))
        np.testing.assert_array_equal(array, rgb[:, :, 1])
    rgba16 = rng.integers(0, 65536, (4, 3, 4)).astype(np.uint16)
    array, _ = ros2.decode(IMAGE, image_message(rgba16, "rgba16", t_ns, big_endian=True))
    np.testing.assert_array_equal(array, rgba16[:, :, 1])
    # our own encoding round-trips with the stamp
    array, stamp = ros2.decode(IMAGE, ros2.encode(IMAGE, mono16, 42))
    assert stamp == 42
    np.testing.assert_array_equal(array, mono16)


def test_malformed_ros_messages_are_value_errors():
    good = image_message(np.zeros((4, 4), np.uint16), "mono16", 0)
    for payload in (b"", b"\x00\x01\x00\x00garbage", good[:-5]):
        with pytest.raises(ValueError):
            ros2.decode(IMAGE, payload)
    with pytest.raises(ValueError, match="encoding 'yuv422'"):
        ros2.decode(IMAGE, image_message(np.zeros((4, 4), np.uint16), "yuv422", 0))
    with pytest.raises(ValueError, match="negative"):
        ros2.encode(POSE, [0, 0, 0, 0, 0, 0, 1], -1)


def test_messages_for_each_port_kind():
    pose, stamp = ros2.decode(POSE, ros2.encode(POSE, [1, 2, 3, 0, 0, 0.6, 0.8], 7 * MS))
    assert pose.tolist() == [1, 2, 3, 0, 0, 0.6, 0.8] and stamp == 7 * MS
    assert ros2.message_type(COMMAND) == ros2.TWIST
    twist = ros2.typestore().deserialize_cdr(ros2.encode(COMMAND, [0.05, -0.3], 0), ros2.TWIST)
    assert (twist.linear.x, twist.linear.y, twist.angular.z) == (0.05, 0.0, -0.3)
    nearness = Variable("nearness", Causality.OUTPUT, "float32", (2, 3), kind="image")
    assert ros2.message_type(nearness) == ros2.IMAGE
    comanv = Variable("comanv", Causality.OUTPUT, "float64", (2,), "(counts)^2")
    assert ros2.message_type(comanv) == ros2.FLOAT64_ARRAY  # not a command: its unit
    table = Variable("table", Causality.OUTPUT, "int32", (2, 3))
    message = ros2.typestore().deserialize_cdr(
        ros2.encode(table, np.arange(6).reshape(2, 3), 0), ros2.FLOAT64_ARRAY
    )
    dims = [(d.label, d.size, d.stride) for d in message.layout.dim]
    assert dims == [("dim0", 2, 6), ("dim1", 3, 3)] and message.layout.data_offset == 0
    assert message.data.tolist() == [0, 1, 2, 3, 4, 5]


def test_keys_and_tokens_are_rmw_zenohs_documented_ones():
    """The examples of rmw_zenoh's docs/design.md (commit 2feea92), character for character."""
    string = "std_msgs/msg/String"
    assert ros2.topic_key(0, "/chatter", string) == (
        "0/chatter/std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    assert ros2.topic_key(0, "/robot1/chatter", string).startswith("0/robot1/chatter/")
    listener = ros2.Node(2, "listener")
    assert listener.node_token("aac3178e146ba6f1fc6e6a4085e77f21") == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    )
    assert listener.entity_token(
        "aac3178e146ba6f1fc6e6a4085e77f21", 10, "MS", "/chatter", string
    ) == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
        "std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
    )
    assert ros2.Node(0, "n", "/robot1").topic("cmd_vel") == "/robot1/cmd_vel"
    for bad in ("", "/", "/a//b", "/1abc", "/a b", "/a/*"):
        with pytest.raises(ValueError):
            ros2.check_topic(bad)
    gid = ros2.gid("@ros2_lv/0/x/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/h/::,10:,:,:,,")
    data = ros2.attachment(3, 1_000_000_007, gid)
    assert len(data) == 33 and data[:8] == (3).to_bytes(8, "little") and data[16] == 16
    assert ros2.parse_attachment(data) == (3, 1_000_000_007, gid)


def ros_robot_frames(texture):
    """(input, CDR payload) as a robot would publish them, with one duplicate, one out of
    order and one malformed frame among 14; the same frames in protobuf alongside."""
    t0 = 1_700_000_000 * 1_000_000_000  # ROS time: ns since the epoch
    frames = [("body_pose", ros2.encode(POSE, [0, 0, 0.3, 0, 0, 0, 1], t0), "pose")]
    protobuf = [("body_pose", wire.encode(POSE, [0, 0, 0.3, 0, 0, 0, 1], t0))]
    t_ns = t0
    for k, shift in enumerate([50] * 8 + [0, -20, None] + [50] * 3):
        if shift is None:
            frames.append(("image", b"\x00\x01\x00\x00not an image", "image"))
            protobuf.append(("image", b"not a frame"))
            continue
        stamp = t_ns + shift * MS
        t_ns = max(t_ns, stamp)
        pixels = np.roll(texture, 2 * k, axis=1)
        frames.append(("image", image_message(pixels, "mono16", stamp), "image"))
        protobuf.append(("image", wire.encode(IMAGE, pixels, stamp)))
    return frames, protobuf


def test_free_running_vision_on_ros2_keys(tmp_path, reap, spawn):
    """A robot-side session (plain zenoh, rosbags' CDR) on rmw_zenoh's keys: the block shows up
    in the ROS graph, answers every accepted frame with one Twist stamped (in the attachment)
    with the frame's time, and its commands are exactly the protobuf mode's for the same
    frames."""
    domain = 7
    port = bus.free_loopback_port()
    log_path = tmp_path / "vision.log"
    command = [
        sys.executable, "-m", "orchestrator.cli", "component", "vision", "--free-running",
        "--encoding", "ros2", "--camera-topic", "/camera/image_raw",
        "--pose-topic", "/robot/pose", "--command-topic", "/cmd_vel", "--goal", "10,0",
        "--ros-domain-id", str(domain), "--listen", f"tcp/127.0.0.1:{port}",
    ]  # fmt: skip
    child = spawn(command, log_path)
    session = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[f"tcp/127.0.0.1:{port}"])
    received = []  # (CDR payload, attachment bytes)
    twist_key = ros2.topic_key(domain, "/cmd_vel", ros2.TWIST)
    subscriber = session.declare_subscriber(
        twist_key,
        lambda s: received.append((s.payload.to_bytes(), s.attachment.to_bytes())),
    )
    texture = np.random.default_rng(1).integers(100, 900, (400, 400)).astype(np.uint16)
    frames, protobuf = ros_robot_frames(texture)
    try:
        deadline = time.monotonic() + 60
        graph = []
        while not any("/NN/%/%/hector_vision" in t for t in graph):
            assert child.poll() is None, log_path.read_text()
            assert time.monotonic() < deadline, "the block's ROS node never appeared"
            replies = session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=1.0)
            graph = [str(r.ok.key_expr) for r in replies if r.ok is not None]
        block = zenoh.CongestionControl.BLOCK
        publishers = {
            "image": session.declare_publisher(
                ros2.topic_key(domain, "/camera/image_raw", ros2.IMAGE), congestion_control=block
            ),
            "pose": session.declare_publisher(
                ros2.topic_key(domain, "/robot/pose", ros2.POSE_STAMPED), congestion_control=block
            ),
        }
        while not all(p.matching_status.matching for p in publishers.values()):
            assert time.monotonic() < deadline, "the block's subscriptions were not matched"
            time.sleep(0.02)
        while "/cmd_vel/geometry_msgs::msg::dds_::Twist_/" not in log_path.read_text() or (
            "a subscriber is listening" not in log_path.read_text()
        ):
            assert time.monotonic() < deadline, "the block never saw our Twist subscriber"
            time.sleep(0.02)
        robot_gid = ros2.gid(f"@ros2_lv/{domain}/robot/0/1/MP/%/%/robot/%camera%image_raw")
        for sequence, (_, payload, topic) in enumerate(frames, start=1):
            publishers[topic].put(payload, attachment=ros2.attachment(sequence, 0, robot_gid))
            time.sleep(0.1 if topic == "pose" else 0.05)
        accepted = 11
        while len(received) < accepted and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)  # nothing more may come
        assert child.poll() is None  # bad frames did not kill it
        replies = session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=2.0)
        graph = [str(r.ok.key_expr) for r in replies if r.ok is not None]
    finally:
        subscriber.undeclare()
        session.close()
        reap(child)
    assert child.returncode == 0
    publisher_tokens = [t for t in graph if "/MP/" in t]
    assert (
        len(publisher_tokens) == 1
        and "/%cmd_vel/geometry_msgs::msg::dds_::Twist_/" in (publisher_tokens[0])
    )
    subscriptions = sorted(t.split("/")[9] for t in graph if "/MS/" in t)
    assert subscriptions == ["%camera%image_raw", "%robot%pose"]
    local = FreeRunner(Vision, "image", world=parse_goal("10,0"), log=lambda line: None,
                       outputs=["command"])  # fmt: skip
    expected = [(out["command"], local.last_stamp) for name, p in protobuf
                if (out := local.on_sample(name, p))]  # fmt: skip
    assert len(received) == len(expected) == accepted
    for sequence, ((payload, extra), (protobuf_command, stamp)) in enumerate(
        zip(received, expected, strict=True), start=1
    ):
        twist = ros2.typestore().deserialize_cdr(payload, ros2.TWIST)
        value, _ = wire.decode_with_time("tensor", protobuf_command)
        assert np.array([twist.linear.x, twist.angular.z]).tobytes() == value.tobytes()
        assert (twist.linear.y, twist.linear.z, twist.angular.x, twist.angular.y) == (0,) * 4
        number, source_stamp, gid = ros2.parse_attachment(extra)
        assert (number, source_stamp, gid) == (sequence, stamp, ros2.gid(publisher_tokens[0]))
    forward = [ros2.typestore().deserialize_cdr(p, ros2.TWIST).linear.x for p, _ in received]
    assert max(forward) > 0  # walking forward in translation: real commands, not zeros
    text = log_path.read_text()
    assert "11 steps; dropped: 1 duplicate, 1 out of order, 1 malformed" in text


def test_ros2_runner_matches_protobuf_runner_in_process():
    """Transport-free: the ROS 2 codec's runner steps exactly as the protobuf one."""
    texture = np.random.default_rng(2).integers(100, 900, (400, 400)).astype(np.uint16)
    frames, protobuf = ros_robot_frames(texture)
    ros_runner = FreeRunner(Vision, "image", world=parse_goal("10,0"), log=lambda line: None,
                            outputs=["command", "can_measured"], codec=ROS2)  # fmt: skip
    pb_runner = FreeRunner(Vision, "image", world=parse_goal("10,0"), log=lambda line: None,
                           outputs=["command", "can_measured"])  # fmt: skip
    steps = 0
    for (name, ros_payload, _), (_, pb_payload) in zip(frames, protobuf, strict=True):
        ros_out, pb_out = (
            ros_runner.on_sample(name, ros_payload),
            pb_runner.on_sample(name, pb_payload),
        )
        assert ros_out.keys() == pb_out.keys()
        if ros_out:
            steps += 1
            for output in ros_out:
                ros_value, _ = ros2.decode(Vision.describe().outputs[output], ros_out[output])
                pb_value, _ = wire.decode_with_time("tensor", pb_out[output])
                assert ros_value.tobytes() == np.asarray(pb_value, np.float64).tobytes()
    assert steps == 11
    # the same counts (the malformed reasons' texts differ between the two encodings)
    assert replace(ros_runner.counters, logged=set()) == replace(pb_runner.counters, logged=set())
