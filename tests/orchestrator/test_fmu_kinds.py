"""Port kinds survive an FMI 3.0 export: the signals example (a pose, a uint16 and a float32
image, bool and int32 tensors) reads back port for port as it was, and the vision block
exported from ``single_cylinder.yaml`` goes back into that scenario's vision slot and runs the
closed loop, one period late (the FMI convention: the outputs of the inputs at t are reported
at t + P), bit for bit the vision block's own outputs of the same inputs."""

from bisect import bisect_right
from pathlib import Path

import numpy as np
import pytest
import yaml

from components.fmu.component import FmuComponent
from components.sdk.fmi.block import FEEDTHROUGH_NOTE
from components.sdk.fmi.export import export_fmu
from components.sdk.protocol import set_up
from components.vision.component import Vision
from orchestrator.fmu_export import export_component
from orchestrator.runs import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

SINGLE_CYLINDER = Path(__file__).resolve().parents[2] / "scenarios" / "single_cylinder.yaml"
#: a short loop: translation phases of 10 frames
GAZE = {"translation_frames": 10, "averaging_frames": 5}
STOP_S = 1.0
PERIOD_NS = 50_000_000


def _ports(description):
    return {
        v.name: (v.causality.value, v.kind, v.dtype, v.shape)
        for v in description.variables
        if v.causality.value != "parameter"
    }


def test_every_kind_and_dtype_reads_back_as_exported(tmp_path):
    from components.examples.component import Signals

    path = export_fmu("components.examples.component:Signals", tmp_path / "signals.fmu")
    assert _ports(FmuComponent.describe({"fmu": str(path)})) == _ports(Signals.describe())


@pytest.fixture(scope="module")
def fmu_loop(tmp_path_factory):
    """The vision block exported from single_cylinder.yaml, run in that scenario's vision slot
    (in-process, ``STOP_S``): (the FMU, the run's folder, its scenario)."""
    folder = tmp_path_factory.mktemp("fmu_loop")
    fmu = export_component(
        "vision", folder / "vision.fmu", overrides=[], scenario_file=str(SINGLE_CYLINDER)
    )
    scenario = yaml.safe_load(SINGLE_CYLINDER.read_text())
    scenario["stop_time"] = STOP_S
    scenario["components"]["vision"] = {"fmu": str(fmu), "parameters": dict(GAZE)}
    path = folder / "fmu_loop.yaml"
    path.write_text(yaml.safe_dump(scenario))
    loaded = load_scenario(path)
    summary = run_scenario(check(loaded), folder / "run", execution="in_process")
    return fmu, folder / "run", loaded, summary


def test_the_exported_vision_block_keeps_its_image_and_pose_kinds(fmu_loop):
    fmu, _, _, _ = fmu_loop
    described = FmuComponent.describe({"fmu": str(fmu)})
    native = Vision.describe()
    assert _ports(described) == _ports(native)
    assert described.inputs["body_pose"].kind == "pose"
    assert described.inputs["image"].type_signature() == "image uint16[400x400]"
    assert not described.feedthrough  # the FMI convention: outputs after doStep, at t + P
    assert described.description.endswith(f"({FEEDTHROUGH_NOTE})")  # the FMU says so


def test_the_exported_vision_block_runs_the_closed_loop_one_period_late(fmu_loop, read_recording):
    _, out, scenario, summary = fmu_loop
    assert summary["outcome"] == "time_limit"
    assert summary["simulated_time_s"] == STOP_S
    values = read_recording(out / "recording.mcap")
    commands = values["/vision/command"]
    images, poses = values["/renderer/image"], values["/dynamics/body_pose"]
    native = Vision()
    set_up(native, {"gain": 1.0, "threshold": 12.0, **GAZE}, 0, 0, scenario.world)
    steps = [(t, c) for t, c in commands if t > 0]
    assert [t for t, _ in steps] == [(k + 1) * PERIOD_NS for k in range(len(steps))]
    assert len(steps) == round(STOP_S * 1e9 / PERIOD_NS)
    for t_ns, command in steps:
        t = t_ns - PERIOD_NS  # reported at t + P: the step on the inputs at t
        inputs = {"image": _latest(images, t), "body_pose": _latest(poses, t)}
        expected = native.step(t, PERIOD_NS, inputs)["command"]
        assert np.array_equal(command, expected), t_ns
    assert all(float(c[0]) == 0.2 for _, c in steps[:10])  # the translation phase walks


def _latest(series, t_ns):
    """The value of a recorded (stamp, value) series at ``t_ns``: the last stamped <= it."""
    stamps = [s for s, _ in series]
    return series[bisect_right(stamps, t_ns) - 1][1]
