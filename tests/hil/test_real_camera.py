"""The vision block on a real camera (issue 35): the same steering whatever the camera's bit
depth and frame rate, ROS 2 names as ROS 2 resolves them, every drop counted by kind, and a
restarted robot served at once. The robot side speaks the documented ROS 2 keys and CDR from
``rosbags`` (as tests/hil/test_ros2.py)."""

from __future__ import annotations

import re
import sys
import time

import cv2
import numpy as np
import pytest
import zenoh

from components.sdk import bus, ros2, wire
from components.sdk.free_running import ROS2, FreeRunner, RosGraph, SampleQueue, parse_goal
from components.vision.component import Vision, frames_at
from components.vision.synthetic import FisheyeRayCaster, Scene
from tests.hil.test_ros2 import image_message

MS = 1_000_000
T0 = 1_700_000_000 * 1_000_000_000  # ROS time: ns since the epoch
PORTS = Vision.describe()
POSE = PORTS.inputs["body_pose"]
IMAGE = PORTS.inputs["image"]


def value(output: str, payload: bytes) -> np.ndarray:
    return ros2.decode(PORTS.outputs[output], payload)[0]


@pytest.fixture(scope="module")
def walk_frames():
    """22 frames (20 Hz) of the analytic renderer walking at 0.2 m/s towards a cylinder ahead
    and a little to the left, in 10-bit counts."""
    caster = FisheyeRayCaster()
    scene = Scene.room(cylinders=[(3.5, 0.5, 1.0, 10.0)], floor_textured=False)
    return [caster.render(scene, (0.01 * k, 0.0, 0.4), 0.0) for k in range(22)]


def as_encoding(frame: np.ndarray, encoding: str, bits: int, rng) -> np.ndarray:
    """A 10-bit frame as a camera of ``encoding`` and bit depth would deliver it (colour ones
    with random red and blue: only green is used)."""
    if encoding == "mono16":
        return np.round(frame * ((2**bits - 1) / 1023)).astype(np.uint16)
    green = np.round(frame * (255 / 1023)).astype(np.uint8)
    if encoding == "mono8":
        return green
    other = rng.integers(0, 256, frame.shape + (2,), dtype=np.uint8)
    return np.stack([other[..., 0], green, other[..., 1]], axis=-1)


def first_turn(frames, encoding, bits, bit_depth) -> tuple[float, float]:
    """(turn rate of the first rotation frame [rad/s], CAN of the last translation frame) of the
    frames streamed in ``encoding`` to a block told ``bit_depth``; 1 s translations, no turn
    limit, so that the turn is 2 gamma_mean and moves with CAN through W (n0 = 12 > CAN)."""
    parameters = dict(translation_s=1.0, averaging_s=0.75, max_turn_rate=10.0, bit_depth=bit_depth)
    runner = FreeRunner(Vision, "image", parameters, world=parse_goal("10,0"), codec=ROS2,
                        outputs=["command", "can_measured"], log=lambda line: None)  # fmt: skip
    runner.on_sample("body_pose", ros2.encode(POSE, [0, 0, 0.4, 0, 0, 0, 1], T0))
    rng = np.random.default_rng(3)
    outputs = []
    for k, frame in enumerate(frames):
        pixels = as_encoding(frame, encoding, bits, rng)
        outputs.append(runner.on_sample("image", image_message(pixels, encoding, T0 + k * 50 * MS)))
    assert runner.counters.steps == len(frames)
    return float(value("command", outputs[-1]["command"])[1]), float(
        value("can_measured", outputs[-2]["can_measured"])
    )


def test_the_same_scene_steers_the_same_in_every_encoding_and_bit_depth(walk_frames):
    """mono16 at 10 bits is the renderer's own counts (the reference); 8-bit encodings are
    x 1023/255, 16-bit ones x 1023/(2^bits - 1). Tolerances: an 8-bit camera rounds to steps of
    4.01 counts, whose noise adds to the high-passed signal (measured +2.9 % turn); 12 and 16
    bits round to steps of 0.25 and 0.016 counts (measured < 0.02 %)."""
    reference, can = first_turn(walk_frames, "mono16", 10, 10)
    assert reference < -0.05 and 0.1 < can < 12  # a turn right, in W's transition (CAN < n0)
    for encoding, bits, tolerance in (
        ("mono8", 8, 0.05), ("rgb8", 8, 0.05), ("bgr8", 8, 0.05),
        ("mono16", 12, 0.002), ("mono16", 16, 0.002),
    ):  # fmt: skip
        turn, _ = first_turn(walk_frames, encoding, bits, 16 if bits == 8 else bits)
        assert turn == pytest.approx(reference, rel=tolerance), (encoding, bits)
    # the bit depth is what makes it right: a 16-bit camera taken as 10-bit counts is 64x too
    # bright, CAN 4096x, and the turn 18x as hard
    wrong, wrong_can = first_turn(walk_frames, "mono16", 16, 10)
    assert wrong < 10 * reference and wrong_can > 1000 * can


def test_float_frames_are_refused_and_mono8_is_not_taken_as_10_bit():
    lines = []
    runner = FreeRunner(Vision, "image", codec=ROS2, log=lines.append, period_ns=50 * MS)
    payload = image_message(np.full((400, 400), 0.5, np.float32), "32FC1", T0)
    assert runner.on_sample("image", payload) == {}
    assert runner.counters.malformed == 1 and "float encodings are not taken" in lines[0]
    flat = np.full((400, 400), 200, np.uint8)
    assert runner.on_sample("image", image_message(flat, "mono8", T0)) != {}
    assert runner.component._factors["uint8"] == pytest.approx(1023 / 255)


def drifting(hz: int, seconds: float):
    """(stamp [ns], frame) of a pattern drifting 60 px/s to the left whatever the frame rate;
    the left half of the view has 2.5x the contrast of the right (the block turns right)."""
    rng = np.random.default_rng(5)
    pattern = cv2.GaussianBlur(rng.normal(0, 1, (400, 1200)).astype(np.float32), (0, 0), 3)
    pattern /= pattern.std()
    contrast = np.where(np.arange(400) < 200, 200.0, 80.0)
    for k in range(round(seconds * hz) + 1):
        stamp = round(k * 1e9 / hz)
        view = np.roll(pattern, -round(60 * stamp / 1e9), axis=1)[:, :400]
        yield stamp, np.clip(512 + view * contrast, 0, 1023).round().astype(np.uint16)


def test_translation_lasts_4_s_at_10_20_and_30_hz_and_turns_alike():
    """No period given: the block measures it (the median of the first second) and walks 4 s
    at every rate (80 frames would be 8 s at 10 Hz and 2.7 s at 30 Hz). The turn that follows
    is 2 gamma_mean (no limit); gamma_mean averages the last 3 s, 30, 60 or 90 samples of the
    same drifting pattern at different positions: within 3 % of 20 Hz (measured 0.8 %)."""
    turns, translations = {}, {}
    for hz in (10, 20, 30):
        lines = []
        # 10 Hz is slower than the EMD model's 20 Hz: only the camera's own rate takes it
        rate = "camera" if hz == 10 else "paper"
        runner = FreeRunner(Vision, "image", {"max_turn_rate": 10.0, "emd_rate": rate},
                            world=parse_goal("10,0"), outputs=["command", "phase"],
                            log=lines.append)  # fmt: skip
        runner.on_sample("body_pose", wire.encode(POSE, [0, 0, 0.4, 0, 0, 0, 1], 0))
        for stamp, frame in drifting(hz, 4.5):
            out = runner.on_sample("image", wire.encode(IMAGE, frame, stamp))
            if wire.decode_with_time("tensor", out["phase"])[0] == 1:  # the first rotation frame
                translations[hz] = stamp / 1e9
                turns[hz] = float(wire.decode_with_time("tensor", out["command"])[0][1])
                break
        period = round(1e9 / hz)
        assert runner.period_ns in (period, period + 1) and runner.measured
        assert f"camera period {1e3 / hz:.3f} ms" in lines[0]
        assert translations[hz] == pytest.approx(4.0, abs=1.0 / hz), hz
    assert turns[20] < -0.5
    for hz in (10, 30):
        assert turns[hz] == pytest.approx(turns[20], rel=0.03)


def test_seconds_become_the_same_frames_at_the_default_period():
    assert (frames_at(4.0, 50 * MS), frames_at(3.0, 50 * MS)) == (80, 60)
    assert (frames_at(4.0, 100 * MS), frames_at(4.0, 33_333_333)) == (40, 120)
    assert frames_at(0.01, 50 * MS) == 1


def test_a_fixed_period_reports_intervals_off_it_and_a_lasting_change_is_followed():
    lines = []
    runner = FreeRunner(Vision, "image", log=lines.append, period_ns=50 * MS)
    frame = np.zeros((400, 400), np.uint16)
    for stamp in (0, 50, 100, 160, 210, 280):  # 60 and 70 ms: off by more than 10 %
        runner.on_sample("image", wire.encode(IMAGE, frame, stamp * MS))
    assert runner.counters.off_period == 2 and runner.period_ns == 50 * MS
    assert sum("more than 10 % off the fixed period 50.0 ms" in line for line in lines) == 1
    lines.clear()
    runner = FreeRunner(Vision, "image", {"emd_rate": "camera"}, log=lines.append)  # 10 Hz
    stamps = [k * 50 for k in range(21)] + [1000 + k * 100 for k in range(1, 26)]
    for stamp in stamps:  # 20 Hz for 1 s, then 10 Hz for 2.5 s
        runner.on_sample("image", wire.encode(IMAGE, frame, stamp * MS))
    assert runner.period_ns == 100 * MS and runner.component.gaze.config.translation_frames == 40
    assert [line.split(" (")[0] for line in lines if line.startswith("camera period")] == [
        "camera period 50.000 ms",
        "camera period changed from 50.000 ms to 100.000 ms",
    ]


RESOLVED = [  # (name, namespace, node) -> fully qualified name, after ROS 2's name design
    ("/cmd_vel", "/", "hector_vision", "/cmd_vel"),
    ("cmd_vel", "/", "hector_vision", "/cmd_vel"),
    ("cmd_vel", "/robot1", "hector_vision", "/robot1/cmd_vel"),
    ("base/cmd_vel", "/robot1", "v", "/robot1/base/cmd_vel"),
    ("/robot2/pose", "/robot1", "v", "/robot2/pose"),
    ("~", "/robot1", "hector_vision", "/robot1/hector_vision"),
    ("~/cmd", "/", "hector_vision", "/hector_vision/cmd"),
    ("~/cmd", "/robot1/left", "eye", "/robot1/left/eye/cmd"),
    ("_private_ok/x1", "/", "n", "/_private_ok/x1"),
]
ILLEGAL = [  # (name, what the one-line error says)
    ("", "is empty"),
    ("/cmd__vel", "repeated _"),
    ("cmd/", "ends with a /"),
    ("/", "ends with a /"),
    ("/a//b", "repeated /"),
    ("/1abc", "starting with a digit"),
    ("a/2b", "starting with a digit"),
    ("~cmd", "separate the ~"),
    ("/a/~/b", "~ other than as its first"),
    ("/a b", "contains ' '"),
    ("/a-b", "contains '-'"),
    ("/a.b", "contains '.'"),
    ("{node}/x", "substitution"),
    ("/" + "a" * 250, "at most 247"),
]


@pytest.mark.parametrize(("name", "namespace", "node", "full"), RESOLVED)
def test_names_resolve_as_in_ros_2(name, namespace, node, full):
    assert ros2.resolve_topic(name, namespace, node) == full


@pytest.mark.parametrize(("name", "why"), ILLEGAL)
def test_illegal_names_are_one_line_errors(name, why):
    with pytest.raises(ValueError, match=re.escape(why)) as error:
        ros2.resolve_topic(name)
    assert "\n" not in str(error.value)


def test_namespaces_and_node_names_follow_the_rules():
    for namespace in ("robot1", "/robot1/", "/ro__bot", "/~/x", "/1a"):
        with pytest.raises(ValueError):
            ros2.check_namespace(namespace)
    for node in ("1node", "my-node", "a__b", ""):
        with pytest.raises(ValueError):
            ros2.check_node_name(node)


def test_private_and_relative_topics_in_keys_and_graph_tokens():
    node = ros2.Node(0, "hector_vision", "/robot1")
    graph = RosGraph(node, PORTS, {"image": "camera/image_raw", "body_pose": "/pose"},
                     {"command": "~/cmd"})  # fmt: skip
    assert graph.output_keys()["command"].startswith(
        "0/robot1/hector_vision/cmd/geometry_msgs::msg::dds_::Twist_/RIHS01_"
    )
    assert graph.input_keys()["image"].startswith("0/robot1/camera/image_raw/sensor_msgs")
    assert graph.input_keys()["body_pose"].startswith("0/pose/geometry_msgs")
    tokens = graph.tokens("0123")
    assert "/%robot1%hector_vision%cmd/geometry_msgs" in tokens["command"]


@pytest.mark.parametrize(("topic", "why"), [("/cmd__vel", "repeated _"), ("cmd/", "ends with a /")])
def test_the_cli_refuses_an_illegal_topic_in_one_line(hector, topic, why):
    done = hector("component", "vision", "--free-running", "--encoding", "ros2",
                  "--camera-topic", "/camera/image_raw", "--pose-topic", "/pose",
                  "--command-topic", topic)  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and why in done.stderr


def test_a_full_queue_drops_the_oldest_and_counts_it():
    dropped = []
    samples = SampleQueue(2, dropped.append)
    for k in range(5):
        samples.put(("image" if k % 2 else "body_pose", k, None))
    assert dropped == ["body_pose", "image", "body_pose"]
    assert [samples.get(0.1)[1] for _ in range(2)] == [3, 4]
    lines = []
    runner = FreeRunner(Vision, "image", log=lines.append)
    for name in dropped:
        runner.count_queue_full(name)
    assert runner.counters.queue_full == 3 and len(lines) == 1
    assert "3 queue full" in runner.summary()


def test_sequence_gaps_and_each_malformed_reason_are_counted():
    lines = []
    runner = FreeRunner(Vision, "image", codec=ROS2, log=lines.append, period_ns=50 * MS)
    gid = bytes(range(16))
    frame = np.zeros((400, 400), np.uint16)
    for sequence in (1, 2, 5, 6, 9):  # 3, 4, 7 and 8 never arrived
        payload = image_message(frame, "mono16", T0 + sequence * 50 * MS)
        runner.on_sample("image", payload, ros2.attachment(sequence, 0, gid))
    assert runner.counters.lost == 4 and runner.counters.steps == 5
    bad = [
        image_message(np.zeros((4, 4), np.uint16), "mono16", T0),  # wrong size
        image_message(np.zeros((8, 8), np.uint16), "mono16", T0),  # the same reason
        image_message(np.zeros((400, 400), np.uint16), "yuv422", T0),
        b"\x00\x01\x00\x00garbage",
    ]
    for payload in bad:
        runner.on_sample("image", payload)
    malformed = [line for line in lines if "malformed" in line]
    assert runner.counters.malformed == 4 and len(malformed) == 3
    summary = runner.summary()
    assert "4 malformed" in summary and "4 lost on the way" in summary


def test_a_restarted_robot_starts_a_new_session():
    """Its clock reset (stamps 1.5 s back, the same GID): stepped at once and the gaze starts
    afresh; a step back within --session-reset is out of order; a new GID is a new session."""
    lines = []
    runner = FreeRunner(Vision, "image", codec=ROS2, log=lines.append, outputs=["phase"])
    gid = bytes(16)
    frame = np.zeros((400, 400), np.uint16)

    def send(stamp_ms, source=gid, sequence=1):
        payload = image_message(frame, "mono16", T0 + stamp_ms * MS)
        return runner.on_sample("image", payload, ros2.attachment(sequence, 0, source))

    for k in range(31):
        send(50 * k)
    assert runner.component.gaze.frames_in_phase == 31
    assert send(1000) == {} and runner.counters.out_of_order == 1  # 0.5 s back
    assert send(0) != {} and runner.counters.sessions == 2  # 1.5 s back: a new session
    assert runner.component.gaze.frames_in_phase == 1 and runner.last_stamp == T0
    assert send(20, source=bytes(range(16))) != {} and runner.counters.sessions == 3
    assert send(10, source=bytes(range(16))) == {}  # the new session's own rule
    assert sum("a new robot session" in line for line in lines) == 1
    assert "3 robot sessions" in runner.summary()


def test_a_restarted_ros_client_gets_commands_at_once(tmp_path, reap, spawn):
    """Over Zenoh: a robot streams 30 frames (one sequence number skipped) and leaves; it comes
    back as a new session (a new GID) with its clock reset and gets a Twist for every frame
    from the first; the status and exit lines count the loss and the sessions."""
    domain = 5
    port = bus.free_loopback_port()
    log_path = tmp_path / "vision.log"
    command = [
        sys.executable, "-m", "orchestrator.cli", "component", "vision", "--free-running",
        "--encoding", "ros2", "--camera-topic", "/camera/image_raw", "--pose-topic", "pose",
        "--command-topic", "~/cmd", "--ros-namespace", "/robot1", "--ros-domain-id",
        str(domain), "--listen", f"tcp/127.0.0.1:{port}", "--status-every", "0.5",
        "--bit-depth", "10",
    ]  # fmt: skip
    child = spawn(command, log_path)
    texture = np.random.default_rng(1).integers(100, 900, (400, 400)).astype(np.uint16)
    twist_key = ros2.topic_key(domain, "/robot1/hector_vision/cmd", ros2.TWIST)
    camera_key = ros2.topic_key(domain, "/camera/image_raw", ros2.IMAGE)
    stamps_back = []
    deadline = time.monotonic() + 90

    def robot_session(gid: bytes, stamps_ns: list[int], skip: int | None) -> None:
        session = bus.open_session(listen=[], connect=[f"tcp/127.0.0.1:{port}"])
        subscriber = session.declare_subscriber(
            twist_key, lambda s: stamps_back.append(ros2.parse_attachment(s.attachment.to_bytes())[1])
        )  # fmt: skip
        camera = session.declare_publisher(
            camera_key, congestion_control=zenoh.CongestionControl.BLOCK
        )
        try:
            while not camera.matching_status.matching:
                assert child.poll() is None, log_path.read_text()
                assert time.monotonic() < deadline, "the block's subscription was not matched"
                time.sleep(0.02)
            before = len(stamps_back)
            # the block's Twist publisher must have seen us before the first frame
            while log_path.read_text().count("a subscriber is listening") <= len(sessions):
                assert time.monotonic() < deadline, "the block never saw our Twist subscriber"
                time.sleep(0.02)
            for k, stamp in enumerate(stamps_ns):
                sequence = k + 1 + (skip is not None and k >= skip)
                pixels = np.roll(texture, 2 * k, axis=1)
                extra = ros2.attachment(sequence, stamp, gid)
                camera.put(image_message(pixels, "mono16", stamp), attachment=extra)
                time.sleep(0.05)
            while len(stamps_back) < before + len(stamps_ns) and time.monotonic() < deadline:
                time.sleep(0.05)
        finally:
            subscriber.undeclare()
            session.close()

    sessions = []
    try:
        first = [T0 + k * 50 * MS for k in range(30)]
        robot_session(bytes(range(16)), first, skip=10)
        sessions.append(1)
        time.sleep(0.6)  # a status line falls in the pause
        second = [2_000 * MS + k * 50 * MS for k in range(20)]  # its clock reset
        robot_session(bytes(range(16, 32)), second, skip=None)
        assert child.poll() is None
    finally:
        reap(child)
    assert child.returncode == 0
    assert stamps_back == first + second  # every frame answered, the restart's first included
    text = log_path.read_text()
    assert text.count("a new robot session (a new publisher of image") == 1
    status = [line for line in text.splitlines() if line.startswith("status: ")]
    assert status and "1 lost on the way" in status[-1]
    last = text.strip().splitlines()[-1]
    assert "50 frames, 50 steps" in last and "1 lost on the way" in last
    assert "2 robot sessions" in last and "0 out of order" in last
    assert "intensities to 10-bit counts" in text and "at bit depth 10 x 1" in text
    assert "EMD rate: the paper's 20 Hz (emd_rate paper): the frame nearest each 50 ms" in text


@pytest.mark.parametrize(
    ("flags", "why"),
    [
        (["--bit-depth", "17"], "bit_depth must be in 1..16, got 17"),
        (["--bit-depth", "12", "--param", "bit_depth=10"], "also given as --param bit_depth"),
        (["--period", "0"], "--period: must be a number of seconds > 0"),
        (["--session-reset", "-1"], "--session-reset: must be a number of seconds > 0"),
    ],
)
def test_bad_camera_flags_are_one_line_exit_2(hector, flags, why):
    done = hector("component", "vision", "--free-running", "--camera-key", "c", "--pose-key",
                  "p", "--command-key", "k", *flags)  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and why in done.stderr
