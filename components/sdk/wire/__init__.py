"""The one wire encoding of hector-cosim: protobuf messages, identical on the bus and in MCAP.

* ``tensor`` ports -> ``hector.Tensor`` (see ``hector.proto`` beside this file);
* ``image`` ports -> ``foxglove.RawImage`` (``mono8`` / ``mono16`` little-endian / ``32FC1``);
* ``pose`` ports -> ``foxglove.PoseInFrame`` in frame ``world``.

Every payload carries its sample time (``timestamp``) in simulated nanoseconds. The bytes a
component puts on the bus are the bytes the orchestrator records, so a recording is a copy and a
replay is a re-publish. :func:`file_descriptor_set` gives the self-describing schema blob MCAP
stores for each message type.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import FileDescriptor

from components.sdk.protocol import Variable
from components.sdk.wire.hector_pb2 import (
    Port,
    Reply,
    SetupRequest,
    StepBatch,
    StepRequest,
    Tensor,
)

__all__ = [
    "Port",
    "Reply",
    "SetupRequest",
    "StepBatch",
    "StepRequest",
    "Tensor",
    "decode",
    "decode_checked",
    "encode",
    "file_descriptor_set",
    "schema_name",
]

TENSOR = "hector.Tensor"
RAW_IMAGE = "foxglove.RawImage"
POSE_IN_FRAME = "foxglove.PoseInFrame"
WORLD_FRAME = "world"

_IMAGE_ENCODING = {"uint8": "mono8", "uint16": "mono16", "float32": "32FC1"}
_IMAGE_DTYPE = {v: k for k, v in _IMAGE_ENCODING.items()}
_MESSAGE_CLASSES = {
    TENSOR: Tensor,
    RAW_IMAGE: RawImage,
    POSE_IN_FRAME: PoseInFrame,
    "hector.Port": Port,
    "hector.Reply": Reply,
    "hector.SetupRequest": SetupRequest,
    "hector.StepRequest": StepRequest,
}


def schema_name(variable: Variable) -> str:
    """The protobuf message name that carries values of ``variable``."""
    return {"tensor": TENSOR, "image": RAW_IMAGE, "pose": POSE_IN_FRAME}[variable.kind]


def _set_time(stamp, t_ns: int) -> None:
    stamp.seconds, stamp.nanos = divmod(int(t_ns), 1_000_000_000)


def encode(variable: Variable, value, t_ns: int, frame_id: str = "") -> bytes:
    """Encode one value of ``variable`` sampled at simulated time ``t_ns`` [ns].

    ``value`` must already have the variable's dtype and shape (see ``protocol.coerce``).
    """
    array = np.asarray(value)
    if variable.kind == "tensor":
        message = Tensor(timestamp_ns=int(t_ns), dtype=variable.dtype, shape=array.shape)
        if variable.dtype == "float64":
            message.values[:] = array.ravel()
        else:
            message.data = np.ascontiguousarray(
                array, dtype=array.dtype.newbyteorder("<")
            ).tobytes()
        return message.SerializeToString()
    if variable.kind == "image":
        height, width = array.shape
        message = RawImage(
            frame_id=frame_id or variable.name,
            width=width,
            height=height,
            encoding=_IMAGE_ENCODING[variable.dtype],
            step=width * array.dtype.itemsize,
            data=np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).tobytes(),
        )
        _set_time(message.timestamp, t_ns)
        return message.SerializeToString()
    message = PoseInFrame(frame_id=WORLD_FRAME)
    _set_time(message.timestamp, t_ns)
    x, y, z, qx, qy, qz, qw = (float(v) for v in array)
    position, orientation = message.pose.position, message.pose.orientation
    position.x, position.y, position.z = x, y, z
    orientation.x, orientation.y, orientation.z, orientation.w = qx, qy, qz, qw
    return message.SerializeToString()


def decode(variable: Variable, payload: bytes) -> np.ndarray:
    """Decode bytes produced by :func:`encode` back to an array of the variable's dtype/shape."""
    return decode_checked(variable, payload)[0]


def decode_checked(variable: Variable, payload: bytes) -> tuple[np.ndarray, int]:
    """(array, sample time [ns]) of a payload of ``variable``; ValueError unless the array has
    the variable's dtype and shape."""
    array, t_ns = decode_with_time(variable.kind, payload)
    if array.dtype != np.dtype(variable.dtype) or array.shape != variable.shape:
        raise ValueError(
            f"{variable.name}: received {array.dtype}{list(array.shape)}, "
            f"expected {variable.type_signature()}"
        )
    return array, t_ns


def decode_with_time(kind: str, payload: bytes) -> tuple[np.ndarray, int]:
    """Decode a payload of port kind ``kind``; returns (array, sample time [ns])."""
    if kind == "tensor":
        message = Tensor.FromString(payload)
        shape = tuple(message.shape)
        if message.dtype == "float64":
            array = np.array(message.values, dtype=np.float64).reshape(shape)
        else:
            dtype = np.dtype(message.dtype).newbyteorder("<")
            array = np.frombuffer(message.data, dtype=dtype).astype(message.dtype).reshape(shape)
        return array, int(message.timestamp_ns)
    if kind == "image":
        message = RawImage.FromString(payload)
        dtype = np.dtype(_IMAGE_DTYPE[message.encoding]).newbyteorder("<")
        array = np.frombuffer(message.data, dtype=dtype).astype(dtype.newbyteorder("="))
        array = array.reshape(message.height, message.width)
        t_ns = message.timestamp.seconds * 1_000_000_000 + message.timestamp.nanos
        return array, int(t_ns)
    message = PoseInFrame.FromString(payload)
    p, q = message.pose.position, message.pose.orientation
    t_ns = message.timestamp.seconds * 1_000_000_000 + message.timestamp.nanos
    return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], dtype=np.float64), int(t_ns)


def message_class(name: str):
    """The protobuf class for a full message name (the wire schemas and control messages)."""
    return _MESSAGE_CLASSES[name]


@cache
def file_descriptor_set(name: str) -> bytes:
    """Serialized ``google.protobuf.FileDescriptorSet`` for message ``name`` and its imports,
    dependencies first: what MCAP stores as a protobuf schema."""
    root: FileDescriptor = message_class(name).DESCRIPTOR.file
    ordered: list[FileDescriptor] = []
    seen: set[str] = set()

    def visit(file: FileDescriptor) -> None:
        if file.name in seen:
            return
        seen.add(file.name)
        for dependency in file.dependencies:
            visit(dependency)
        ordered.append(file)

    visit(root)
    descriptor_set = descriptor_pb2.FileDescriptorSet()
    for file in ordered:
        proto = descriptor_set.file.add()
        file.CopyToProto(proto)
    return descriptor_set.SerializeToString()
