"""The FMU slot at its edges, with C-written FMUs built here: FMI 3.0 ``Edges``
(tests/orchestrator/c_fmu_edges.py), a direct-feedthrough FMU initialised on its connected
inputs (t = 0 outputs equal fmpy's); UInt32, Int64, UInt64 and Enumeration ports; a value
outside an input's type or declared range a one-line fault naming port and value; a parameter
beyond its declared max refused at validate; a type no port carries, or a binary that is no
library, named at validate. FMI 2.0 ``Gain2`` (tests/orchestrator/c_fmu2.py): feedthrough
declared by dependency index, and the one-period lag without it (test_fmu.py: a normally
terminating FMU is one line in its log)."""

import numpy as np
import pytest

from components.fmu.check import check_fmu
from components.fmu.component import FmuComponent
from components.sdk.protocol import set_up
from tests.orchestrator.c_fmu2 import build_gain2
from tests.orchestrator.c_fmu_edges import BINARY_VARIABLE, build_edges, model_description, variant
from tests.orchestrator.fmpy_run import simulate


@pytest.fixture(scope="module")
def edges(tmp_path_factory):
    return build_edges(tmp_path_factory.mktemp("edges"))


@pytest.fixture(scope="module")
def gain2(tmp_path_factory):
    return build_gain2(tmp_path_factory.mktemp("gain2"))


def _run_in_process(path, out):
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    return run_scenario(check(load_scenario(path)), out, execution="in_process")


def test_the_ports_keep_every_integer_width_and_the_feedthrough(edges):
    described = FmuComponent.describe({"fmu": str(edges)})
    assert described.feedthrough  # y depends on u in the ModelStructure
    dtypes = {name: v.dtype for name, v in described.inputs.items()}
    assert dtypes == {
        "u": "float64",
        "i8": "int32",
        "i16": "int32",
        "u32": "uint32",
        "i64": "int64",
        "u64": "uint64",
        "mode": "int64",
    }
    block = FmuComponent()
    assert set_up(block, {"fmu": str(edges)}) is None  # initialised at the first step
    inputs = {
        "u": np.float64(-0.35),
        "i8": np.int32(-128),
        "i16": np.int32(32767),
        "u32": np.uint32(2**32 - 2),
        "i64": np.int64(-(2**62)),
        "u64": np.uint64(2**64 - 1),
        "mode": np.int64(3),
    }
    try:
        out = block.step(0, 10_000_000, inputs)
        later = block.step(10_000_000, 10_000_000, inputs)
    finally:
        block.terminate()
    assert out["y"] == 0.5 * -0.35  # k u of the inputs at t
    assert (out["o_i8"], out["o_i16"]) == (-128, 32767)
    assert out["o_u32"] == 2**32 - 1 and out["o_u32"].dtype == np.uint32
    assert out["o_i64"] == -(2**62) - 1 and out["o_i64"].dtype == np.int64
    assert out["o_u64"] == 2**64 - 1 and out["o_u64"].dtype == np.uint64
    assert out["o_mode"] == 3
    assert (out["n"], later["n"]) == (0, 1)  # steps made before each read


def _fed_by_the_counter(fmu, write_scenario, read_recording, out) -> dict[int, float]:
    """The FMU's y by stamp [ns], its u fed the counter from -0.35 (count(t) = -0.35 + t /
    10 ms) for 50 ms, in-process."""
    path = write_scenario(
        "base_step: 0.01\nstop_time: 0.05\ncomponents:\n"
        "  src: {component: counter, parameters: {initial: -0.35}}\n"
        f"  block: {{fmu: {fmu}}}\n"
        "connections:\n  - {from: src.count, to: block.u}\n"
    )
    assert _run_in_process(path, out)["outcome"] == "time_limit"
    return {t: float(y) for t, y in read_recording(out / "recording.mcap")["/block/y"]}


# Edges is FMI 3.0 (y's dependencies by value reference), Gain2 FMI 2.0 (by variable index)
@pytest.mark.parametrize("fmu", ["edges", "gain2"])
def test_a_feedthrough_fmu_starts_on_its_connected_inputs_as_fmpy_does(
    fmu, request, write_scenario, read_recording, tmp_path
):
    path = request.getfixturevalue(fmu)
    assert FmuComponent.describe({"fmu": str(path)}).feedthrough
    y = _fed_by_the_counter(path, write_scenario, read_recording, tmp_path / "run")
    count = np.zeros(1, dtype=[("time", float), ("u", float)])
    count[0] = (0.0, -0.35)
    reference = simulate(str(path), stop_time=0.01, output_interval=0.01, input=count)
    assert reference["time"][0] == 0.0 and reference["y"][0] == -0.175
    assert y[0] == reference["y"][0]  # was 0.0, the input's start value, before
    # later: y(t) = k u(t), the counter's count at t (-0.35 + k)
    assert [y[k * 10_000_000] for k in range(1, 5)] == [0.5 * (-0.35 + k) for k in range(1, 5)]


def test_an_fmi2_output_without_dependencies_lags_one_period(
    tmp_path, write_scenario, read_recording
):
    """The same model without the dependencies attribute: the FMI convention, y after
    doStep(t, h) at t + h, so y(t + 10 ms) = k u(t)."""
    plain = build_gain2(tmp_path / "fmu", dependencies=False)
    assert not FmuComponent.describe({"fmu": str(plain)}).feedthrough
    y = _fed_by_the_counter(plain, write_scenario, read_recording, tmp_path / "run")
    assert [y[(k + 1) * 10_000_000] for k in range(4)] == [0.5 * (-0.35 + k) for k in range(4)]


def test_an_integer_outside_its_fmi_type_is_a_one_line_fault(edges, write_scenario, tmp_path):
    path = write_scenario(
        "base_step: 0.01\nstop_time: 1.4\ncomponents:\n  sig: {component: signals}\n"
        f"  edges: {{fmu: {edges}}}\n"
        "connections:\n  - {from: sig.index, to: edges.i8}\n"
    )
    from orchestrator.engine.faults import ComponentFault

    with pytest.raises(ComponentFault) as fault:
        _run_in_process(path, tmp_path / "run")
    message = str(fault.value)
    assert "\n" not in message
    # the signals block's index 128 is stamped 1.29 s (made by its step at 1.28 s)
    assert message.startswith(
        "component 'edges' failed in step at t = 1.290 s: ValueError: "
        "input 'i8' = 128 is outside Int8 (-128..127)"
    ), message


def test_declared_ranges_are_enforced(edges):
    assert FmuComponent.check_parameters({"fmu": str(edges), "k": 1.0}) == []
    assert FmuComponent.check_parameters({"fmu": str(edges), "k": 2.0}) == [
        "parameter 'k' = 2.0 is above its declared max 1"
    ]
    block = FmuComponent()
    set_up(block, {"fmu": str(edges)})
    described = FmuComponent.describe({"fmu": str(edges)}).inputs
    inputs = {name: v.start_array() for name, v in described.items()}  # as a host gives them
    try:
        with pytest.raises(ValueError, match=r"^input 'u' = -12.5 is below its declared min -10$"):
            block.step(0, 10_000_000, {**inputs, "u": np.float64(-12.5)})
        with pytest.raises(ValueError, match=r"^input 'i16' = 70000 is outside Int16 \(-32768"):
            block.step(0, 10_000_000, {**inputs, "i16": np.int32(70000)})
    finally:
        block.terminate()


def test_validate_names_a_parameter_beyond_its_max_an_unportable_type_and_a_bad_binary(
    edges, hector, tmp_path
):
    binary = variant(edges, tmp_path / "binary.fmu", xml=model_description(BINARY_VARIABLE))
    broken = variant(edges, tmp_path / "broken.fmu", binary=b"not a shared library\n")
    assert check_fmu(str(broken))[0] == (
        "its binary binaries/x86_64-linux/Edges.so does not load: Edges.so: file too short"
    )
    cases = {
        f"{{fmu: {edges}, parameters: {{k: 2.0}}}}": "parameter 'k' = 2.0 is above its declared max 1",
        f"{{fmu: {binary}}}": "'blob' (Binary output)",
        f"{{fmu: {broken}}}": "does not load: Edges.so: file too short",
    }
    for k, (spec, expected) in enumerate(cases.items()):
        path = tmp_path / f"s{k}.yaml"
        path.write_text(f"base_step: 0.01\nstop_time: 0.1\ncomponents:\n  edges: {spec}\n")
        done = hector("validate", path)
        assert done.returncode == 2, (spec, done.stdout, done.stderr)
        assert expected in done.stdout + done.stderr, (spec, done.stdout, done.stderr)
        assert "Traceback" not in done.stdout + done.stderr
