"""Samples: a port's value as an array and as wire bytes, the same value either way; read-only
arrays between producer and consumers; the host's output checks."""

import numpy as np
import pytest

from components.examples.component import Signals
from components.sdk import wire
from components.sdk.protocol import Causality, Component, ComponentDescription, Variable, coerce
from components.sdk.runner import ComponentHost
from components.sdk.samples import Sample

O, I = Causality.OUTPUT, Causality.INPUT


def test_array_and_bytes_are_the_same_value_for_every_kind():
    outputs = Signals.describe().outputs
    values = {
        "pose": np.array([1.5, -0.0, np.nan, 0.0, 0.0, 0.6, 0.8]),
        "image": np.arange(24, dtype=np.uint16).reshape(4, 6) * 41,
        "depth": np.linspace(-1, 1e30, 24, dtype=np.float32).reshape(4, 6),
        "vector": np.array([np.inf, -0.0, 1e-300]),
        "flags": np.array([True, False]),
        "index": np.array(-7, dtype=np.int32),
    }
    for name, value in values.items():
        variable = outputs[name]
        from_array = Sample(variable, 123_456_789, array=value.copy())
        payload = from_array.payload()
        assert payload == wire.encode(variable, value, 123_456_789)  # the bus's bytes
        from_bytes = Sample(variable, 123_456_789, payload=payload)
        decoded = from_bytes.array()
        assert decoded.dtype == value.dtype and decoded.shape == value.shape
        assert decoded.tobytes() == value.tobytes()  # bit for bit: -0.0 and NaN kept
        assert from_bytes.payload() is payload  # bytes kept, not re-encoded


def test_sample_arrays_are_read_only_and_views_are_copied():
    variable = Variable("v", O, "float64", (3,))
    state = np.zeros(6)
    sample = Sample(variable, 0, array=state[:3])  # a view of a producer's state
    state[:] = 9.0
    assert sample.array().tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="read-only"):
        sample.array()[0] = 1.0
    decoded = Sample(variable, 0, payload=wire.encode(variable, np.ones(3), 0)).array()
    with pytest.raises(ValueError, match="read-only"):
        decoded[1] = 2.0
    with pytest.raises(ValueError):
        Sample(variable, 0)


class Keeper(Component):
    """Returns its own state array, then writes into it at the next step (against the
    protocol's rule)."""

    @classmethod
    def describe(cls, parameters=None):
        return ComponentDescription(
            "keeper",
            (Variable("u", I, start=0.0), Variable("y", O, "float64", (2,)), Variable("z", O)),
            10_000_000,
        )

    def setup(self, parameters, seed, start_ns, world=None):
        self.state = np.zeros(2)

    def step(self, t_ns, dt_ns, inputs):
        self.state += 1.0
        return {"y": self.state, "z": float(inputs["u"])}


def test_host_outputs_are_checked_and_frozen():
    host = ComponentHost(Keeper, "keeper")
    host.setup_samples(wire.SetupRequest(parameters_json="{}"))
    first = host.step_samples(0, 10_000_000, {"u": np.array(2.0)})
    assert [(s.name, s.stamp) for s in first] == [("y", 10_000_000), ("z", 10_000_000)]
    assert first[0].array().tolist() == [1.0, 1.0] and float(first[1].array()) == 2.0
    with pytest.raises(ValueError, match="read-only"):  # the component wrote into it again
        host.step_samples(10_000_000, 10_000_000, {"u": np.array(2.0)})
    with pytest.raises(ValueError, match=r"undeclared outputs \['x'\]"):
        host.output_samples({"y": np.zeros(2), "x": 1.0}, 0, partial=True)
    with pytest.raises(ValueError, match=r"did not return outputs \['z'\]"):
        host.output_samples({"y": np.zeros(2)}, 0, partial=False)
    with pytest.raises(ValueError, match="expected shape"):
        host.output_samples({"y": np.zeros(3), "z": 0.0}, 0, partial=False)
    partial = host.output_samples({"z": 4}, 0, partial=True)
    assert [s.name for s in partial] == ["z"] and partial[0].array().dtype == np.float64


class Scalars(Component):
    """Scalar outputs of three dtypes, returned as whatever the step is given."""

    @classmethod
    def describe(cls, parameters=None):
        return ComponentDescription(
            "scalars",
            (
                Variable("hit", O, "bool"),
                Variable("index", O, "int32"),
                Variable("level", O, "float64"),
            ),
            10_000_000,
        )

    def setup(self, parameters, seed, start_ns, world=None):
        pass

    def step(self, t_ns, dt_ns, inputs):
        return {}


def test_scalar_outputs_are_the_arrays_coerce_makes_and_bad_ones_still_named():
    host = ComponentHost(Scalars, "scalars")
    host.setup_samples(wire.SetupRequest(parameters_json="{}"))
    given = [
        {"hit": np.bool_(True), "index": np.int32(-3), "level": 0.25},  # of their dtypes
        {"hit": 1, "index": np.int64(7), "level": np.float32(0.1)},  # converted by coerce
    ]
    for values in given:
        samples = host.output_samples(values, 20_000_000, partial=False)
        for sample in samples:
            variable = sample.variable
            expected = coerce(values[sample.name], variable.dtype, (), sample.name)
            array = sample.array()
            assert array.shape == () and array.dtype == variable.dtype
            assert array.tobytes() == expected.tobytes()
            assert sample.payload() == wire.encode(variable, expected, 20_000_000)
    with pytest.raises(ValueError, match="output 'index': expected integers, got nan"):
        host.output_samples({"index": float("nan")}, 0, partial=True)
    with pytest.raises(
        ValueError, match=r"output .hit.: expected booleans, got np\.float64\(2\.0\)"
    ):
        host.output_samples({"hit": np.float64(2.0)}, 0, partial=True)
