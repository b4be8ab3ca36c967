"""``hector export-rosbag RECORDING --out DIR``: a run's recording as a ROS 2 bag.

The bag is rosbag2's format (``metadata.yaml`` + one MCAP storage file, written by
``rosbags``), CDR-serialised, one topic per recorded channel with the recording's topic name
(``/<component>/<variable>``) and the message type :func:`components.sdk.ros2.message_type`
gives: ``sensor_msgs/msg/Image`` for images (``mono16`` camera frames, ``32FC1`` nearness and
distance maps), ``geometry_msgs/msg/PoseStamped`` for poses (frame ``world``),
``geometry_msgs/msg/Twist`` for the walking command, and ``std_msgs/msg/Float64MultiArray``
for every other signal (values as float64 in C order; ``layout.dim[i]`` = ``dim<i>``, the size
of axis i and the product of the sizes from axis i on; a scalar has no dims and one value).

Times: each message's bag time stamp is the recording's ``log_time`` (the sample's simulated
time, ns), and messages with a header carry the sample's own stamp in ``header.stamp``; both
to the nanosecond. ``ros2 bag info DIR`` lists it, ``ros2 bag play DIR`` replays it, and
``rosbags`` reads it back (:func:`read_bag`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from components.sdk import ros2, wire
from orchestrator.recording.mcap_file import descriptions_from_recording, read_messages


@dataclass
class ExportReport:
    """What was written: ``messages`` per topic, each topic's ROS 2 type."""

    bag: Path
    types: dict[str, str] = field(default_factory=dict)
    messages: Counter = field(default_factory=Counter)

    def describe(self) -> str:
        total = sum(self.messages.values())
        return f"wrote {self.bag}: {total} messages on {len(self.types)} topics"


def export_rosbag(recording: str | Path, out: str | Path) -> ExportReport:
    """Write ``recording`` (an MCAP file of ``hector run``) as a ROS 2 bag in directory
    ``out``, which must not exist yet (ValueError otherwise, or for a file that is not a
    recording of this project)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    recording, out = Path(recording), Path(out)
    if not recording.is_file():
        raise ValueError(f"{recording}: no such recording")
    if out.exists():
        raise ValueError(f"{out} exists: give a new directory for the bag")
    try:
        descriptions = descriptions_from_recording(recording)
    except Exception as error:  # not MCAP at all, or a truncated file
        raise ValueError(f"{recording}: not a readable MCAP recording ({error})") from None
    if not descriptions:
        raise ValueError(f"{recording}: no component descriptions (not a hector recording)")
    store = ros2.typestore()
    report = ExportReport(out)
    connections = {}
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, _, log_time, payload in read_messages(recording):
            component, variable_name = topic[1:].split("/", 1)
            variable = descriptions[component].outputs[variable_name]
            if topic not in connections:
                msgtype = ros2.message_type(variable)
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
                report.types[topic] = msgtype
            value, stamp = wire.decode_with_time(variable.kind, payload)
            writer.write(connections[topic], log_time, ros2.encode(variable, value, stamp))
            report.messages[topic] += 1
    _as_rosbag2_writes(out)
    return report


#: the ROS 2 distribution whose message definitions and RIHS01 type hashes the bag uses (the
#: typestore of :func:`components.sdk.ros2.typestore`)
ROS_DISTRO = "jazzy"


def _as_rosbag2_writes(bag: Path) -> None:
    """What rosbag2's own MCAP storage writes and ``rosbags`` leaves out: each channel's
    ``topic_type_hash`` (the RIHS01 hash that metadata.yaml gives as its topic's
    ``type_description_hash``) and ``ros_distro`` naming the distribution of those hashes,
    in metadata.yaml and in the MCAP file's ``rosbag2`` metadata record. The MCAP file is
    rewritten record for record otherwise (header, schemas, channels, messages, metadata)."""
    import yaml
    from mcap.writer import CompressionType

    from orchestrator.recording.mcap_file import copy_mcap

    metadata_path = bag / "metadata.yaml"
    metadata = yaml.safe_load(metadata_path.read_text())
    information = metadata["rosbag2_bagfile_information"]
    information["ros_distro"] = ROS_DISTRO
    hashes = {
        entry["topic_metadata"]["name"]: entry["topic_metadata"].get("type_description_hash", "")
        for entry in information["topics_with_message_count"]
    }
    text = yaml.safe_dump(metadata, sort_keys=False)

    def stored(name: str, data: dict[str, str]) -> dict[str, str]:
        if name == "rosbag2" and "serialized_metadata" in data:
            return {**data, "serialized_metadata": text}
        return data

    for name in information["relative_file_paths"]:
        source = bag / name
        partial = source.with_name(f".{source.name}.partial")
        with open(partial, "wb") as target:
            writer, _ = copy_mcap(
                source,
                target,
                CompressionType.NONE,  # as rosbags writes it
                channel_metadata=lambda topic: {"topic_type_hash": hashes.get(topic, "")},
                metadata=stored,
            )
            writer.finish()
        partial.replace(source)
    metadata_path.write_text(text)


def read_bag(path: str | Path):
    """Yield (topic, message type, bag time stamp [ns], deserialised message) of a bag."""
    from rosbags.rosbag2 import Reader

    store = ros2.typestore()
    with Reader(path) as reader:
        for connection, timestamp, data in reader.messages():
            message = store.deserialize_cdr(data, connection.msgtype)
            yield connection.topic, connection.msgtype, timestamp, message
