"""Every message type round-trips through the wire encoding, and the schema that MCAP stores
is enough to decode it without the Python classes (as Foxglove or a C++ reader would)."""

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from components.sdk import wire
from components.sdk.protocol import Causality, Variable

O = Causality.OUTPUT

CASES = [
    (Variable("scalar", O), 3.25),
    (Variable("vector", O, "float64", (18,)), np.linspace(-1, 1, 18)),
    (Variable("matrix32", O, "float32", (3, 4)), np.arange(12, dtype=np.float32).reshape(3, 4) / 7),
    (Variable("flags", O, "bool", (6,)), np.array([1, 0, 1, 1, 0, 0], bool)),
    (Variable("index", O, "int32"), np.int32(-7)),
    (Variable("bytes", O, "uint8", (5,)), np.array([0, 1, 2, 254, 255], np.uint8)),
    (Variable("image16", O, "uint16", (3, 5), kind="image"), np.arange(15, dtype=np.uint16) * 68),
    (Variable("image8", O, "uint8", (2, 3), kind="image"), np.arange(6, dtype=np.uint8) * 40),
    (
        Variable("depth", O, "float32", (2, 2), "m", kind="image"),
        np.array([[0.5, 1e3], [0, 7.25]], np.float32),
    ),
    (
        Variable("pose", O, "float64", (7,), "m", kind="pose"),
        np.array([1.0, -2.0, 0.4, 0, 0, 0.6, 0.8]),
    ),
]


@pytest.mark.parametrize("variable,value", CASES, ids=[c[0].name for c in CASES])
def test_round_trip_is_exact(variable, value):
    value = np.asarray(value).reshape(variable.shape).astype(variable.dtype)
    payload = wire.encode(variable, value, t_ns=1_234_567_890_123)
    decoded = wire.decode(variable, payload)
    assert decoded.dtype == np.dtype(variable.dtype)
    assert decoded.shape == variable.shape
    np.testing.assert_array_equal(decoded, value)
    _, stamp = wire.decode_with_time(variable.kind, payload)
    assert stamp == 1_234_567_890_123


def test_decode_rejects_a_payload_of_another_shape():
    small = Variable("v", O, "float64", (3,))
    big = Variable("v", O, "float64", (4,))
    with pytest.raises(ValueError, match="expected float64"):
        wire.decode(small, wire.encode(big, np.zeros(4), 0))


@pytest.mark.parametrize(
    "schema,expected_fields",
    [
        (wire.TENSOR, {"timestamp_ns", "dtype", "shape", "values", "data"}),
        (wire.RAW_IMAGE, {"timestamp", "frame_id", "width", "height", "encoding", "step", "data"}),
        (wire.POSE_IN_FRAME, {"timestamp", "frame_id", "pose"}),
    ],
)
def test_schema_blob_decodes_messages_without_the_generated_classes(schema, expected_fields):
    """Build a message class only from the FileDescriptorSet stored in MCAP and decode."""
    descriptor_set = descriptor_pb2.FileDescriptorSet.FromString(wire.file_descriptor_set(schema))
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_set.file:
        pool.Add(file)
    message_class = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema))
    assert {f.name for f in message_class.DESCRIPTOR.fields} == expected_fields
    variable = {
        wire.TENSOR: Variable("v", O, "float64", (2,)),
        wire.RAW_IMAGE: Variable("i", O, "uint16", (2, 2), kind="image"),
        wire.POSE_IN_FRAME: Variable("p", O, "float64", (7,), kind="pose"),
    }[schema]
    value = np.array([0.5, 0.25, 1, 0, 0, 0, 1])[: int(np.prod(variable.shape))].reshape(
        variable.shape
    )
    message = message_class.FromString(wire.encode(variable, value.astype(variable.dtype), 5))
    if schema == wire.TENSOR:
        assert list(message.values) == [0.5, 0.25]
    elif schema == wire.RAW_IMAGE:
        assert (message.width, message.height, message.encoding, message.step) == (
            2,
            2,
            "mono16",
            4,
        )
        assert np.frombuffer(message.data, "<u2").tolist() == [0, 0, 1, 0]
    else:
        assert (message.pose.position.x, message.pose.orientation.w, message.frame_id) == (
            0.5,
            1.0,
            "world",
        )


def test_control_messages_round_trip():
    request = wire.StepRequest(t_ns=50_000_000, dt_ns=10_000_000)
    request.inputs.add(name="u", schema=wire.TENSOR, payload=b"\x01\x02")
    assert wire.StepRequest.FromString(request.SerializeToString()) == request
    reply = wire.Reply(ok=False, error="boom")
    assert wire.Reply.FromString(reply.SerializeToString()).error == "boom"
    setup = wire.SetupRequest(
        run_id="r", seed=3, start_ns=0, parameters_json='{"k": 1}', period_ns=7
    )
    assert wire.SetupRequest.FromString(setup.SerializeToString()) == setup
