"""ROS 2 messages and ``rmw_zenoh`` key expressions, without a ROS install.

Two uses: the free-running vision block on a ROS 2 robot (``hector component vision
--free-running --encoding ros2``, docs/protocol.md "On a ROS 2 robot") and ROS 2 bags of
recordings (``hector export-rosbag``, :mod:`orchestrator.recording.rosbag`). CDR comes from ``rosbags``
(its typestore ships the ROS 2 Jazzy message definitions and their RIHS01 type hashes).

Port kind -> ROS 2 message (:func:`message_type`):

* image -> ``sensor_msgs/msg/Image`` (``mono8``, ``mono16``, ``32FC1`` from the port's dtype);
  decoding also takes ``rgb8``/``bgr8``/``rgba8``/``bgra8`` and their 16-bit forms, keeping
  the green channel (the paper's camera input), big- or little-endian, any row ``step``;
* pose [x, y, z, qx, qy, qz, qw] -> ``geometry_msgs/msg/PoseStamped``;
* a walking command (float64 (2,), unit ``m/s, rad/s``: [forward speed, turn rate, + = left])
  -> ``geometry_msgs/msg/Twist`` (``linear.x``, ``angular.z``; the other four components 0);
* any other tensor -> ``std_msgs/msg/Float64MultiArray``: the values as float64 in C order,
  ``layout.dim[i]`` = (``dim<i>``, size of axis i, stride = product of the sizes from axis i
  on), ``data_offset`` 0; a scalar has no dims and one value.

Key expressions and attachments follow ``rmw_zenoh``'s design document (ros2/rmw_zenoh
``docs/design.md``, as of commit 2feea92, the Jazzy/Kilted/Rolling mapping):

* data: ``<domain_id>/<topic without its leading slash>/<pkg>::msg::dds_::<Type>_/<RIHS01 hash>``;
* attachment of every published sample: sequence number (int64 LE, from 1), source time stamp
  (int64 LE, ns since the epoch), the GID length (one byte, 16) and the 16-byte GID;
* graph: liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/
  <enclave>/<namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`` with ``/`` mangled to ``%``;
  the GID of an entity is the XXH3-128 of its token (low 64 bits, then high, little-endian),
  as ``rmw_zenoh`` derives it, so ``ros2 topic info --verbose`` matches samples to publishers.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from functools import cache

import numpy as np

from components.sdk.protocol import Variable

IMAGE = "sensor_msgs/msg/Image"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST = "geometry_msgs/msg/Twist"
FLOAT64_ARRAY = "std_msgs/msg/Float64MultiArray"
#: the unit that marks a float64 (2,) tensor as a walking command (vision's ``command``)
COMMAND_UNIT = "m/s, rad/s"

#: sensor_msgs/Image encodings this module reads: (dtype, channels, index of the channel kept)
_IMAGE_READ = {
    "mono8": ("uint8", 1, 0),
    "mono16": ("uint16", 1, 0),
    "32FC1": ("float32", 1, 0),
    "rgb8": ("uint8", 3, 1),
    "bgr8": ("uint8", 3, 1),
    "rgba8": ("uint8", 4, 1),
    "bgra8": ("uint8", 4, 1),
    "rgb16": ("uint16", 3, 1),
    "bgr16": ("uint16", 3, 1),
    "rgba16": ("uint16", 4, 1),
    "bgra16": ("uint16", 4, 1),
}
_IMAGE_WRITE = {"uint8": "mono8", "uint16": "mono16", "float32": "32FC1"}
_NS = 1_000_000_000


@cache
def typestore():
    """The ROS 2 Jazzy typestore of ``rosbags`` (message classes, CDR, type hashes)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def message_type(variable: Variable) -> str:
    """The ROS 2 message type a port's samples become (see the module docstring)."""
    if variable.kind == "image":
        return IMAGE
    if variable.kind == "pose":
        return POSE_STAMPED
    if variable.dtype == "float64" and variable.shape == (2,) and variable.unit == COMMAND_UNIT:
        return TWIST
    return FLOAT64_ARRAY


def dds_type_name(msgtype: str) -> str:
    """``sensor_msgs/msg/Image`` -> ``sensor_msgs::msg::dds_::Image_`` (the name in keys)."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def type_hash(msgtype: str) -> str:
    """The RIHS01 type hash of a message type (REP-2016), from the Jazzy definitions."""
    return typestore().hash_rihs01(msgtype)


def _time(t_ns: int):
    types = typestore().types
    if t_ns < 0:
        raise ValueError(f"a ROS 2 time stamp cannot be negative ({t_ns} ns)")
    sec, nanosec = divmod(int(t_ns), _NS)
    return types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(t_ns: int, frame_id: str):
    return typestore().types["std_msgs/msg/Header"](stamp=_time(t_ns), frame_id=frame_id)


def _stamp_ns(header) -> int:
    sec, nanosec = int(header.stamp.sec), int(header.stamp.nanosec)
    if sec < 0 or not 0 <= nanosec < _NS:
        raise ValueError(f"invalid header stamp {sec} s {nanosec} ns")
    return sec * _NS + nanosec


def encode(variable: Variable, value, t_ns: int, frame_id: str = "") -> bytes:
    """One sample of ``variable`` as the CDR bytes of its ROS 2 message (with the header time
    ``t_ns`` where the message has a header; ``frame_id`` defaults to ``world`` for poses and
    to the port's name for images)."""
    store = typestore()
    types = store.types
    msgtype = message_type(variable)
    array = np.asarray(value)
    if msgtype == IMAGE:
        height, width = array.shape
        data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
        message = types[IMAGE](
            header=_header(t_ns, frame_id or variable.name),
            height=height,
            width=width,
            encoding=_IMAGE_WRITE[str(array.dtype)],
            is_bigendian=0,
            step=width * array.dtype.itemsize,
            data=data.view(np.uint8).ravel(),
        )
    elif msgtype == POSE_STAMPED:
        x, y, z, qx, qy, qz, qw = (float(v) for v in array)
        pose = types["geometry_msgs/msg/Pose"](
            position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
            orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        )
        message = types[POSE_STAMPED](header=_header(t_ns, frame_id or "world"), pose=pose)
    elif msgtype == TWIST:
        vector = types["geometry_msgs/msg/Vector3"]
        forward, turn = (float(v) for v in array)
        message = types[TWIST](
            linear=vector(x=forward, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=turn)
        )
    else:
        message = _float64_array(array)
    return bytes(store.serialize_cdr(message, msgtype))


def _float64_array(array: np.ndarray):
    types = typestore().types
    dims, stride = [], int(array.size)
    for axis, size in enumerate(array.shape):
        dims.append(
            types["std_msgs/msg/MultiArrayDimension"](
                label=f"dim{axis}", size=int(size), stride=int(stride)
            )
        )
        stride //= max(int(size), 1)
    layout = types["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
    return types[FLOAT64_ARRAY](
        layout=layout, data=np.ascontiguousarray(array, dtype=np.float64).ravel()
    )


def decode(variable: Variable, payload: bytes) -> tuple[np.ndarray, int]:
    """CDR bytes of ``variable``'s ROS 2 message -> (array, header time [ns]); 0 for messages
    without a header (Twist, Float64MultiArray). ValueError for anything malformed."""
    msgtype = message_type(variable)
    try:
        message = typestore().deserialize_cdr(bytes(payload), msgtype)
    except Exception as error:  # rosbags raises several kinds for truncated or garbled data
        raise ValueError(f"not a CDR {msgtype}: {error}") from None
    if msgtype == IMAGE:
        return image_array(message), _stamp_ns(message.header)
    if msgtype == POSE_STAMPED:
        p, q = message.pose.position, message.pose.orientation
        values = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
        return np.array(values, dtype=np.float64), _stamp_ns(message.header)
    if msgtype == TWIST:
        return np.array([message.linear.x, message.angular.z], dtype=np.float64), 0
    shape = tuple(int(d.size) for d in message.layout.dim)
    data = np.asarray(message.data, dtype=np.float64)[int(message.layout.data_offset) :]
    return data[: int(np.prod(shape))].reshape(shape), 0


def image_array(message) -> np.ndarray:
    """A ``sensor_msgs/msg/Image`` as a (height, width) array in native byte order: the one
    channel of mono/32FC1 images, the green channel of colour ones."""
    encoding = str(message.encoding)
    if encoding not in _IMAGE_READ:
        raise ValueError(f"image encoding {encoding!r} not one of {sorted(_IMAGE_READ)}")
    dtype_name, channels, keep = _IMAGE_READ[encoding]
    dtype = np.dtype(dtype_name).newbyteorder(">" if message.is_bigendian else "<")
    height, width, step = int(message.height), int(message.width), int(message.step)
    row = width * channels * dtype.itemsize
    data = np.asarray(message.data, dtype=np.uint8)
    if step < row or data.size != step * height:
        raise ValueError(
            f"{encoding} image {width}x{height}: step {step} and {data.size} bytes of data "
            f"do not fit (rows need {row} bytes)"
        )
    rows = data.reshape(height, step)[:, :row]
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width, channels)
    return pixels[:, :, keep].astype(dtype.newbyteorder("="))


# --- rmw_zenoh ---------------------------------------------------------------------------


def topic_key(domain_id: int, topic: str, msgtype: str, hash_: str | None = None) -> str:
    """The Zenoh key expression of a ROS 2 topic; ``hash_='*'`` matches any type hash (a
    subscriber that takes the samples of any distribution's definition of the type)."""
    if not topic.startswith("/"):
        raise ValueError(f"{topic!r} is not fully qualified (resolve it with Node.topic)")
    name = check_topic(topic).strip("/")
    return f"{domain_id}/{name}/{dds_type_name(msgtype)}/{hash_ or type_hash(msgtype)}"


#: the longest fully qualified topic name ROS 2 takes (rmw's RMW_TOPIC_MAX_NAME_LENGTH)
MAX_TOPIC_LENGTH = 255 - 8


def name_problem(name: str) -> str | None:
    """What makes ``name`` an illegal ROS 2 topic name (the rules of ROS 2's "Topic and Service
    name mapping" design article, as rcl's name validation applies them), or None if legal.

    Legal: tokens of letters, digits and ``_`` separated by single ``/``; absolute (``/a/b``),
    relative (``a/b``) or private (``~`` alone or ``~/a/b``). Substitutions (``{node}``) are
    not taken."""
    if not name:
        return "is empty"
    if "{" in name or "}" in name:
        return "uses a substitution ({...}), which this block does not expand"
    bad = sorted(set(re.sub(r"[A-Za-z0-9_/~]", "", name)))
    if bad:
        return f"contains {' '.join(repr(c) for c in bad)} (only letters, digits, _, / and ~)"
    if "~" in name[1:]:
        return "has a ~ other than as its first character"
    if name.startswith("~") and name != "~" and not name.startswith("~/"):
        return "must separate the ~ from the rest with a / (~/name)"
    if name.endswith("/"):
        return "ends with a /"
    if "//" in name:
        return "contains repeated / (an empty token)"
    if "__" in name:
        return "contains repeated _ (__ is reserved)"
    tokens = [t for t in name.lstrip("~").split("/") if t]
    digit = next((t for t in tokens if t[0].isdigit()), None)
    if digit is not None:
        return f"has a token starting with a digit ({digit!r})"
    return None


def check_topic(topic: str) -> str:
    """``topic`` if it is a legal ROS 2 topic name (:func:`name_problem`); else ValueError."""
    problem = name_problem(topic)
    if problem is not None:
        raise ValueError(f"{topic!r} is not a ROS 2 topic name: it {problem}")
    return topic


def check_namespace(namespace: str) -> str:
    """A node namespace: absolute, ``/`` or a legal name without ``~`` or a trailing ``/``."""
    if namespace == "/":
        return namespace
    problem = name_problem(namespace)
    if problem is None and not namespace.startswith("/"):
        problem = "does not start with / (a namespace is absolute)"
    if problem is None and "~" in namespace:
        problem = "contains ~"
    if problem is not None:
        raise ValueError(f"namespace {namespace!r} is not a ROS 2 namespace: it {problem}")
    return namespace


def check_node_name(name: str) -> str:
    """A node name: letters, digits and ``_``, not starting with a digit, no ``__``."""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) or "__" in name:
        raise ValueError(
            f"{name!r} is not a ROS 2 node name (letters, digits and _, not starting with a "
            "digit, no __)"
        )
    return name


def resolve_topic(name: str, namespace: str = "/", node: str = "hector_vision") -> str:
    """The fully qualified name ROS 2 gives topic ``name`` of node ``node`` in ``namespace``:
    absolute names stay, relative ones go under the namespace, private ones (``~``, ``~/x``)
    under the namespace and the node's name. ValueError (one line) for an illegal name."""
    check_topic(name)
    check_namespace(namespace)
    check_node_name(node)
    base = namespace.rstrip("/")
    if name.startswith("/"):
        full = name
    elif name.startswith("~"):
        full = f"{base}/{node}{name[1:]}"
    else:
        full = f"{base}/{name}"
    if len(full) > MAX_TOPIC_LENGTH:
        raise ValueError(
            f"{name!r} resolves to {len(full)} characters ({full[:40]}...); ROS 2 takes at "
            f"most {MAX_TOPIC_LENGTH}"
        )
    return full


def mangle(name: str) -> str:
    return name.replace("/", "%")


#: rmw_zenoh's QoS field of a liveliness token: reliable, volatile, keep-last 10 (rmw_zenoh
#: writes a field equal to its default, keep-last 42 and infinite durations, as empty)
QOS_KEEP_LAST_10 = "::,10:,:,:,,"


@dataclass(frozen=True)
class Node:
    """The ROS 2 node a free-running block appears as: ``domain_id``, ``name``, namespace."""

    domain_id: int = 0
    name: str = "hector_vision"
    namespace: str = "/"

    def topic(self, name: str) -> str:
        """The fully qualified topic name (:func:`resolve_topic`): absolute names as they are,
        relative ones under the namespace, private ones (``~/x``) under namespace/node."""
        return resolve_topic(name, self.namespace, self.name)

    def node_token(self, zid: str, node_id: int = 0) -> str:
        return (
            f"@ros2_lv/{self.domain_id}/{zid}/{node_id}/{node_id}/NN/%/"
            f"{mangle(self.namespace)}/{self.name}"
        )

    def entity_token(
        self, zid: str, entity_id: int, kind: str, topic: str, msgtype: str, node_id: int = 0
    ) -> str:
        """``kind`` ``MP`` (publisher) or ``MS`` (subscription) on ``topic``."""
        if kind not in ("MP", "MS"):
            raise ValueError(f"entity kind {kind!r} is not MP or MS")
        return (
            f"@ros2_lv/{self.domain_id}/{zid}/{node_id}/{entity_id}/{kind}/%/"
            f"{mangle(self.namespace)}/{self.name}/{mangle(self.topic(topic))}/"
            f"{dds_type_name(msgtype)}/{type_hash(msgtype)}/{QOS_KEEP_LAST_10}"
        )


def gid(token: str) -> bytes:
    """The 16-byte GID rmw_zenoh derives from an entity's liveliness token."""
    import xxhash

    value = xxhash.xxh3_128_intdigest(token.encode())
    return struct.pack("<QQ", value & (2**64 - 1), value >> 64)


def attachment(sequence_number: int, source_timestamp_ns: int, source_gid: bytes) -> bytes:
    """The attachment rmw_zenoh puts on every published sample (33 bytes)."""
    if len(source_gid) != 16:
        raise ValueError("a GID has 16 bytes")
    return struct.pack("<qqB", sequence_number, source_timestamp_ns, 16) + bytes(source_gid)


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source time stamp [ns], GID) of an rmw_zenoh attachment."""
    if len(data) != 33 or data[16] != 16:
        raise ValueError(f"not an rmw_zenoh attachment ({len(data)} bytes)")
    sequence, stamp, _ = struct.unpack_from("<qqB", data)
    return sequence, stamp, bytes(data[17:])
