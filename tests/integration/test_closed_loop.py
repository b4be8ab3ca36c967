"""The full closed loop of scenarios/single_cylinder.yaml: dynamics, walknet, renderer and
vision as four processes over Zenoh. Short runs: the first translation phase (80 frames at
0.2 m/s) and the switch to rotation; determinism of the whole loop; the in-process execution of
the same loop writes the same recording."""

from pathlib import Path

import numpy as np
import pytest

from components.world import yaw_from_pose
from orchestrator.recording.mcap_file import read_messages, read_metadata
from orchestrator.runs import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

SINGLE_CYLINDER = Path(__file__).resolve().parents[2] / "scenarios" / "single_cylinder.yaml"
MS = 1_000_000


def run(out, stop_time, seed=None, execution=None, parallel=False, pipeline=True, batch_ticks=1):
    scenario = load_scenario(SINGLE_CYLINDER, [f"stop_time={stop_time}"], seed)
    return run_scenario(
        check(scenario),
        out,
        execution=execution,
        parallel=parallel,
        pipeline=pipeline,
        batch_ticks=batch_ticks,
    )


@pytest.fixture(scope="module")
def first_phase(tmp_path_factory):
    out = tmp_path_factory.mktemp("loop")
    return out, run(out, 5.0)


def test_every_component_steps_at_its_rate(first_phase):
    out, summary = first_phase
    assert summary["outcome"] == "time_limit"
    assert summary["steps"] == {"dynamics": 500, "walknet": 500, "renderer": 100, "vision": 100}
    assert (out / "summary.json").is_file() and (out / "trajectory.png").is_file()


def test_translation_phase_then_rotation(first_phase, read_recording):
    out, summary = first_phase
    values = read_recording(out / "recording.mcap")
    phase = [(t, int(p)) for t, p in values["/vision/phase"]]
    commands = {t: c for t, c in values["/vision/command"]}
    # 80 frames of translation at 0.2 m/s straight ahead, then the rotation phase starts
    translation = [t for t, p in phase if p == 0]
    assert translation[:80] == [k * 50 * MS for k in range(80)]
    assert phase[80][1] == 1 or abs(commands[phase[80][0]][1]) < 1e-12  # rotating, or centred
    assert all(np.array_equal(commands[t], [0.2, 0.0]) for t in translation[:80])
    # the command reached the robot: it walked ~0.2 m/s for most of the 4 s
    _, start = values["/dynamics/body_pose"][0]
    at_4s = dict(values["/dynamics/body_pose"])[4000 * MS]
    assert 0.5 < at_4s[0] - start[0] < 0.9
    # CAN, W and gamma are recorded for every frame
    for signal in ("can", "w", "gamma", "cad", "alpha"):
        assert len(values[f"/vision/{signal}"]) == 100  # feedthrough: stamped 0 .. 4.95 s
    assert np.all(np.isfinite([v for _, v in values["/vision/can"]]))
    _, nearness = values["/vision/nearness"][-1]
    assert nearness.shape == (116, 116) and nearness.max() > 0


def test_same_seed_same_bytes_through_the_whole_loop(tmp_path):
    run(tmp_path / "a", 1.0, seed=5)
    run(tmp_path / "b", 1.0, seed=5)

    def payloads(folder):
        return [(topic, t, data) for topic, _, t, data in read_messages(folder / "recording.mcap")]

    first, second = payloads(tmp_path / "a"), payloads(tmp_path / "b")
    assert len(first) > 1000
    assert first == second


def test_in_process_run_records_the_same_bytes_as_the_bus_run(tmp_path, mcap_records):
    """Bus (tick by tick, and in batches of 8 ticks), in-process with the pipeline (the
    default: the camera chain finished when walknet needs the command), in-process serial
    (every step at its place) and in-process with a wave's components on their own threads
    at once: one recording."""
    bus_summary = run(tmp_path / "bus", 1.0, seed=3)
    batched_summary = run(tmp_path / "batched", 1.0, seed=3, batch_ticks=8)
    local_summary = run(tmp_path / "local", 1.0, seed=3, execution="in_process")
    serial_summary = run(tmp_path / "serial", 1.0, seed=3, execution="in_process", pipeline=False)
    threads_summary = run(tmp_path / "threads", 1.0, seed=3, execution="in_process", parallel=True)
    assert local_summary["steps"] == bus_summary["steps"] == threads_summary["steps"]
    assert batched_summary["steps"] == bus_summary["steps"]
    assert serial_summary["steps"] == local_summary["steps"]
    stepped = [(s["execution"], s.get("batch_ticks")) for s in (bus_summary, batched_summary)]
    assert stepped == [("bus", 1), ("bus", 8)]  # as asked (run_scenario does not pick)
    assert (local_summary["execution"], local_summary.get("batch_ticks")) == ("in_process", None)
    bus_records = mcap_records(tmp_path / "bus" / "recording.mcap")
    local_records = mcap_records(tmp_path / "local" / "recording.mcap")
    assert mcap_records(tmp_path / "threads" / "recording.mcap") == local_records
    assert mcap_records(tmp_path / "serial" / "recording.mcap") == local_records
    kinds = [r[0] for r in bus_records]
    assert kinds.count("Message") > 1000
    metadata_names = [r[1] if r[1] == "run" else dict(r[1])["name"] for r in bus_records
                      if r[0] == "Metadata"]  # fmt: skip
    assert metadata_names == ["run", "scenario", "descriptions", "periods_ns", "environment"]
    assert local_records == bus_records  # schemas, channels, every message, its times and bytes
    assert mcap_records(tmp_path / "batched" / "recording.mcap") == bus_records
    # written in log-time order (mcap doctor --strict-message-order), the same in all five
    log_times = [dict(r[1])["log_time"] for r in bus_records if r[0] == "Message"]
    assert log_times == sorted(log_times)
    run_metadata = {
        name: read_metadata(tmp_path / name / "recording.mcap")["run"] for name in ("bus", "local")
    }
    assert run_metadata["bus"]["execution"] == "bus"
    assert run_metadata["local"]["execution"] == "in_process"
    assert run_metadata["bus"]["run_id"] != run_metadata["local"]["run_id"]


def test_head_on_approach_turns_away_before_the_collision_circle(tmp_path, read_recording):
    """The paper's operating point (g = 1, n0 = 12) with the default readings, a short head-on
    approach: the body starts 3.6 m in front of the cylinder's centre (camera ~3 m), facing it.
    The first decision (after 4 s, camera ~2.2 m away) must turn the robot away, and the camera
    must stay outside the 1.5 m collision circle (paper, Fig. 3)."""
    scenario = load_scenario(
        SINGLE_CYLINDER,
        ["stop_time=14", "record.images=false", "world.start.position=[-3.6, 0]"],
    )
    summary = run_scenario(check(scenario), tmp_path, execution="in_process")
    assert summary["outcome"] == "time_limit"  # no collision (the run stops on one)
    values = read_recording(tmp_path / "recording.mcap")
    camera = np.array([v[:2] for _, v in values["/dynamics/camera_pose"]])
    assert np.hypot(camera[:, 0], camera[:, 1]).min() > 1.5
    first_turn = dict(values["/vision/gamma_mean"])[80 * 50 * MS - 50 * MS]  # set at frame 80
    assert abs(np.degrees(float(first_turn))) > 20.0
    poses = values["/dynamics/body_pose"]
    start_yaw, end_yaw = (yaw_from_pose(poses[i][1]) for i in (0, -1))
    assert abs(np.degrees(end_yaw - start_yaw)) > 20.0  # it walked on in a new direction


def test_the_default_walks_around_the_cylinder_from_the_papers_start(tmp_path, read_recording):
    """scenarios/single_cylinder.yaml as shipped (S = (-5, 0) facing G = (5, 0) behind the
    cylinder, g = 1, n0 = 12, the default readings), its first 30 s: the robot turns off the
    line S -> G before the 1.5 m circle and walks around the cylinder, close to it (the paper's
    Fig. 3D: "almost directly approached the goal"), not away into the room."""
    scenario = load_scenario(SINGLE_CYLINDER, ["stop_time=30", "record.images=false"])
    summary = run_scenario(check(scenario), tmp_path, execution="in_process")
    assert summary["outcome"] == "time_limit"  # no collision in 30 s (the run stops on one)
    values = read_recording(tmp_path / "recording.mcap")
    camera = np.array([v[:2] for _, v in values["/dynamics/camera_pose"]])
    from_centre = np.hypot(camera[:, 0], camera[:, 1])
    assert from_centre.min() > 1.5  # outside the collision circle
    assert from_centre.min() < 2.5  # ... yet passing close: a short path
    _, body = values["/dynamics/body_pose"][-1]
    assert abs(body[1]) > 1.0  # off the line S -> G, beside the cylinder
    assert -1.5 < body[0] < 0.5  # and level with it after 30 s at 0.2 m/s (~5 m walked)
    # most of the walk went towards the goal (10 m away at the start): 4.1 m here, where the
    # camera-azimuth reading's zig-zag gets 2.9 m closer in the same 30 s
    assert 10.0 - np.hypot(5.0 - body[0], body[1]) > 3.6


def test_the_recording_exports_to_a_ros2_bag_message_for_message(first_phase, tmp_path, hector):
    """hector export-rosbag: every message of the closed loop's recording in the bag, on its
    topic, with the right ROS 2 type, its time stamps to the nanosecond and its values."""
    from components.sdk import ros2, wire
    from orchestrator.recording.mcap_file import descriptions_from_recording
    from orchestrator.recording.rosbag import read_bag

    out, _ = first_phase
    recording = out / "recording.mcap"
    done = hector("export-rosbag", recording, "--out", tmp_path / "bag")
    assert done.returncode == 0, done.stderr
    descriptions = descriptions_from_recording(recording)
    expected: dict[str, list] = {}
    for topic, _, log_time, payload in read_messages(recording):
        component, name = topic[1:].split("/")
        variable = descriptions[component].outputs[name]
        expected.setdefault(topic, []).append((log_time, variable, payload))
    seen: dict[str, list] = {}
    for topic, msgtype, stamp, message in read_bag(tmp_path / "bag"):
        seen.setdefault(topic, []).append((msgtype, stamp, message))
    assert seen.keys() == expected.keys()
    assert "/renderer/image" in seen and "/vision/command" in seen
    for topic, messages in expected.items():
        assert len(seen[topic]) == len(messages), topic
        for (log_time, variable, payload), (msgtype, stamp, message) in zip(
            messages, seen[topic], strict=True
        ):
            assert msgtype == ros2.message_type(variable) and stamp == log_time
            value, own_stamp = wire.decode_with_time(variable.kind, payload)
            if msgtype == ros2.IMAGE:
                assert message.encoding == {"uint16": "mono16", "float32": "32FC1"}[variable.dtype]
                np.testing.assert_array_equal(ros2.image_array(message), value)
            elif msgtype == ros2.POSE_STAMPED:
                p, q = message.pose.position, message.pose.orientation
                assert [p.x, p.y, p.z, q.x, q.y, q.z, q.w] == value.tolist()
            elif msgtype == ros2.TWIST:
                assert [message.linear.x, message.angular.z] == value.tolist()
            else:
                assert message.data.tolist() == np.ravel(value).astype(np.float64).tolist()
                assert [d.size for d in message.layout.dim] == list(variable.shape)
            if msgtype in (ros2.IMAGE, ros2.POSE_STAMPED):
                header = message.header.stamp
                assert header.sec * 1_000_000_000 + header.nanosec == own_stamp
    types = {topic: m[0][0] for topic, m in seen.items()}
    # as rosbag2's own MCAP storage writes it: each channel's RIHS01 hash, the distribution
    import yaml
    from mcap.reader import make_reader

    (bag_file,) = (tmp_path / "bag").glob("*.mcap")
    with open(bag_file, "rb") as stream:
        bag_reader = make_reader(stream)
        channels = bag_reader.get_summary().channels.values()
        assert {c.topic: c.metadata["topic_type_hash"] for c in channels} == {
            topic: ros2.type_hash(msgtype) for topic, msgtype in types.items()
        }
        (stored,) = [m for m in bag_reader.iter_metadata() if m.name == "rosbag2"]
    for text in (
        stored.metadata["serialized_metadata"],
        (tmp_path / "bag/metadata.yaml").read_text(),
    ):
        assert yaml.safe_load(text)["rosbag2_bagfile_information"]["ros_distro"] == "jazzy"
    assert types["/vision/command"] == ros2.TWIST
    assert types["/dynamics/body_pose"] == ros2.POSE_STAMPED
    assert types["/vision/gamma"] == ros2.FLOAT64_ARRAY
    again = hector("export-rosbag", recording, "--out", tmp_path / "bag")
    assert again.returncode == 2 and "exists" in again.stderr and "Traceback" not in again.stderr
    missing = hector("export-rosbag", tmp_path / "none.mcap", "--out", tmp_path / "b2")
    assert missing.returncode == 2 and "no such recording" in missing.stderr
