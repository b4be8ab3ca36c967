"""FMUs in the component slot, through fmpy: an FMI 2.0 FMU (built here with pythonfmu) next to
a Python component; FMI 3.0 FMUs with array ports (this project's own exports) on the bus and
in-process, equal to fmpy's simulation; FMUs that end the simulation (fmi2Discard + terminated,
FMI 3.0 terminateSimulation) end the run with outcome ``terminated``, exit 0, nothing lost, one
line in the FMU's log on the bus."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from components.fmu.check import check_fmu
from components.fmu.component import FmuComponent
from components.sdk.fmi.export import export_fmu
from tests.orchestrator.c_fmu import build_image_stats
from tests.orchestrator.fmpy_run import simulate

STAIR2 = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class Stair(Fmi2Slave):
    description = "counter + 1 per step; at t_end fmi2DoStep answers fmi2Discard, terminated"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t_end = 0.05
        self.counter = 1
        self.register_variable(Real("t_end", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Integer("counter", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        if current_time >= self.t_end - 1e-12:
            self.log(f"stair reached t_end at t = {current_time:g} s", status=Fmi2Status.discard)
            return False
        self.counter += 1
        return True
"""

STAIR3 = """
from pythonfmu3 import (Fmi3Causality, Fmi3Slave, Fmi3Status, Fmi3StepResult, Fmi3Variability,
                        Float64, Boolean, Int32)


class Stair3(Fmi3Slave):
    description = "counter + 1 per step; ends the simulation at t_end (terminateSimulation)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.t_end = 0.05
        self.discard = False
        self.counter = 1
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("t_end", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.fixed, start=0.05))
        self.register_variable(Boolean("discard", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.fixed, start=False))
        self.register_variable(Int32("counter", causality=Fmi3Causality.output,
                                     variability=Fmi3Variability.discrete))

    def do_step(self, current_time, step_size):
        if current_time >= self.t_end - 1e-12:
            if self.discard:  # this step is not made
                self.log(f"stair3 discarded t = {current_time:g} s", status=Fmi3Status.discard)
                return Fmi3StepResult(status=Fmi3Status.discard, terminateSimulation=True)
            self.counter += 1  # this step is made, and it is the last
            self.log(f"stair3 ends after t = {current_time:g} s", status=Fmi3Status.warning)
            return Fmi3StepResult(terminateSimulation=True)
        self.counter += 1
        self.time = current_time + step_size
        return Fmi3StepResult()
"""


def _build(folder, name, source, module):
    (folder / f"{name}.py").write_text(source)
    subprocess.run(
        [sys.executable, "-m", module, "build", "-f", f"{name}.py", "-d", str(folder)],
        cwd=folder,
        check=True,
        capture_output=True,
        timeout=120,
    )
    return folder / f"{name}.fmu"


@pytest.fixture(scope="module")
def stairs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("stairs")
    return _build(folder, "Stair", STAIR2, "pythonfmu"), _build(
        folder, "Stair3", STAIR3, "pythonfmu3"
    )


@pytest.fixture(scope="module")
def fmi3_fmus(tmp_path_factory):
    """This project's own FMI 3.0 exports: walknet (array inputs and outputs) and the signals
    example (a 2-D Int32 image, Float64 and Boolean arrays, an Int32 scalar)."""
    folder = tmp_path_factory.mktemp("fmi3")
    walk = export_fmu("components.walknet.component:Walknet", folder / "walknet.fmu", fmi=3)
    signals = export_fmu("components.examples.component:Signals", folder / "signals.fmu", fmi=3)
    return walk, signals


def test_description_comes_from_model_description(scaler_fmu):
    description = FmuComponent.describe({"fmu": str(scaler_fmu)})
    assert set(description.inputs) == {"u"}
    assert set(description.outputs) == {"y", "total"}
    assert set(description.parameters) == {"fmu", "k"}
    assert description.parameters["k"].start == 2.0
    assert not description.feedthrough


def test_fmu_in_a_scenario_next_to_a_python_component(
    scaler_fmu, write_scenario, run_scenario_file, read_recording, tmp_path
):
    path = write_scenario(
        textwrap.dedent(
            f"""
            base_step: 0.01
            stop_time: 0.1
            components:
              source: {{component: counter}}
              scale: {{fmu: {scaler_fmu}, parameters: {{k: 3.0}}}}
            connections:
              - {{from: source.count, to: scale.u}}
            """
        )
    )
    _, result = run_scenario_file(path, tmp_path / "out")
    assert result.steps == {"source": 10, "scale": 10}
    values = read_recording(tmp_path / "out" / "recording.mcap")
    # the step at t = k * 10 ms sees u = count(t) = k and returns y(t + dt) = 3 k
    y = [(t, float(v)) for t, v in values["/scale/y"]]
    assert y[1:] == [((k + 1) * 10_000_000, 3.0 * k) for k in range(10)]
    total = float(values["/scale/total"][-1][1])
    assert total == pytest.approx(sum(range(10)) * 0.01, abs=1e-12)


def test_fmi3_description_keeps_array_shapes_and_types(fmi3_fmus):
    walk, signals = fmi3_fmus
    described = FmuComponent.describe({"fmu": str(walk)})
    command = described.inputs["command"]
    assert (command.dtype, command.shape) == ("float64", (2,))
    assert described.inputs["foot_contacts"].dtype == "bool"
    assert described.outputs["joint_targets"].shape == (18,)
    assert described.period_ns == 10_000_000  # the DefaultExperiment's stepSize
    outputs = FmuComponent.describe({"fmu": str(signals)}).outputs
    # a uint16 image travels as Int32 with min 0, max 65535, and reads back as that image
    image = outputs["image"]
    assert (image.kind, image.dtype, image.shape) == ("image", "uint16", (4, 6))
    assert (outputs["flags"].dtype, outputs["flags"].shape) == ("bool", (2,))
    assert (outputs["index"].dtype, outputs["index"].shape) == ("int32", ())


def test_fmi3_fmus_on_the_bus_and_in_process_equal_fmpys_simulation(
    fmi3_fmus, write_scenario, run_scenario_file, read_recording, mcap_records, tmp_path
):
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    walk, signals = fmi3_fmus
    path = write_scenario(
        textwrap.dedent(
            f"""
            base_step: 0.01
            stop_time: 0.5
            components:
              src:
                component: schedule
                parameters: {{times: [0.0, 0.2], values: [[0.2, 0.0], [0.0, 0.3]]}}
              walk: {{fmu: {walk}}}
              sig: {{fmu: {signals}}}
            connections:
              - {{from: src.value, to: walk.command}}
            """
        )
    )
    run_scenario_file(path, tmp_path / "bus")
    run_scenario(check(load_scenario(path)), tmp_path / "ip", execution="in_process")
    bus, in_process = tmp_path / "bus" / "recording.mcap", tmp_path / "ip" / "recording.mcap"
    assert mcap_records(bus) == mcap_records(in_process)
    values = read_recording(bus)
    # fmpy's own simulation of the same FMUs with the schedule's command as input
    t = np.round(np.arange(51) * 0.01, 12)
    command = np.zeros(51, dtype=[("time", float), ("command", float, (2,))])
    command["time"] = t
    command["command"] = [[0.2, 0.0] if x < 0.2 - 1e-9 else [0.0, 0.3] for x in t]
    fmpy_walk = simulate(
        str(walk), stop_time=0.5, output_interval=0.01, input=command, output=["joint_targets"]
    )
    recorded = values["/walk/joint_targets"]
    assert [stamp for stamp, _ in recorded] == [k * 10_000_000 for k in range(51)]
    targets = np.array([v for _, v in recorded])
    assert np.array_equal(targets, fmpy_walk["joint_targets"])
    assert np.ptp(targets, axis=0).max() > 0.01  # walknet moved its legs
    fmpy_signals = simulate(
        str(signals), stop_time=0.5, output_interval=0.01, output=["image", "flags", "vector"]
    )
    for name in ("image", "flags", "vector"):
        recorded = np.array([v for _, v in values[f"/sig/{name}"]])
        assert np.array_equal(recorded, fmpy_signals[name]), name
    assert np.array([v for _, v in values["/sig/image"]])[-1, 3, 5] == (23 * 40 + 49) % 1024


def test_a_terminating_fmi2_fmu_ends_the_run_at_its_last_good_step_exit_0(
    stairs, hector, read_recording, mcap_records, tmp_path
):
    stair, _ = stairs
    path = tmp_path / "stair.yaml"
    path.write_text(
        "base_step: 0.01\nstop_time: 1\n"
        f"components:\n  stair: {{fmu: {stair}}}\n  count: {{component: counter}}\n"
    )
    for flag, out in (((), "bus"), (("--in-process",), "ip")):
        done = hector("run", path, "--out", tmp_path / out, *flag)
        assert done.returncode == 0, done.stderr
        assert "terminated: stair reached t_end at t = 0.05 s" in done.stdout
        summary = json.loads((tmp_path / out / "summary.json").read_text())
        assert summary["outcome"] == "terminated"
        assert summary["reason"] == "stair reached t_end at t = 0.05 s"
        assert summary["simulated_time_s"] == 0.05
        assert summary["steps"] == {"stair": 5, "count": 5}
    bus, in_process = tmp_path / "bus" / "recording.mcap", tmp_path / "ip" / "recording.mcap"
    assert mcap_records(bus) == mcap_records(in_process)
    counter = [(t, int(v)) for t, v in read_recording(bus)["/stair/counter"]]
    # fmpy ends at the same last good step, t = 0.05 s with counter 6
    reference = simulate(str(stair), stop_time=1.0, output_interval=0.01)
    assert reference["time"][-1] == 0.05 and reference["counter"][-1] == 6
    assert counter == [(k * 10_000_000, k + 1) for k in range(6)]


@pytest.mark.parametrize("discard", [True, False])
def test_a_terminating_fmi3_fmu_ends_the_run(stairs, write_scenario, tmp_path, discard):
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    _, stair3 = stairs
    path = write_scenario(
        "base_step: 0.01\nstop_time: 1\n"
        f"components:\n  s: {{fmu: {stair3}, parameters: {{discard: {str(discard).lower()}}}}}\n"
    )
    summary = run_scenario(check(load_scenario(path)), tmp_path / "ip", execution="in_process")
    assert summary["outcome"] == "terminated"
    if discard:  # the step at 0.05 s was refused: the run keeps the steps before it
        assert summary["reason"] == "stair3 discarded t = 0.05 s"
        assert summary["simulated_time_s"] == 0.05 and summary["steps"] == {"s": 5}
    else:  # the step at 0.05 s was made (its output at 0.06 s kept); the run ends after it
        assert summary["reason"] == "stair3 ends after t = 0.05 s"
        assert summary["simulated_time_s"] == 0.06 and summary["steps"] == {"s": 6}


def test_unusable_fmi3_fmus_are_one_line_each(fmi3_fmus, tmp_path):
    import zipfile

    walk, _ = fmi3_fmus

    def copy(name, xml=lambda x: x, drop=lambda n: False):
        target = tmp_path / name
        with zipfile.ZipFile(walk) as zin, zipfile.ZipFile(target, "w") as zout:
            for item in zin.infolist():
                if drop(item.filename):
                    continue
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = xml(data.decode()).encode()
                zout.writestr(item.filename, data)
        return str(target)

    nobin = copy("nobin.fmu", drop=lambda n: n.startswith("binaries/x86_64-linux/"))
    assert check_fmu(nobin)[0].startswith("has no binary for this platform (x86_64-linux)")
    schema = copy("schema.fmu", xml=lambda x: x.replace(' instantiationToken="', ' token="'))
    assert check_fmu(schema)[0].startswith(
        "modelDescription.xml does not follow the FMI 3.0 schema: "
    )
    assert check_fmu(str(walk)) is None


@pytest.fixture(scope="module")
def image_stats(tmp_path_factory):
    """An FMI 3.0 FMU written in C (tests/orchestrator/c_fmu.py): UInt16[4][6] in, Float32."""
    return build_image_stats(tmp_path_factory.mktemp("c_fmu"))


def test_a_c_written_fmi3_fmu_takes_a_uint16_image_and_gives_float32(
    image_stats, write_scenario, run_scenario_file, read_recording, mcap_records, tmp_path
):
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    described = FmuComponent.describe({"fmu": str(image_stats)})
    image = described.inputs["image"]
    assert (image.kind, image.dtype, image.shape) == ("image", "uint16", (4, 6))
    assert described.parameters["scale"].dtype == "float32"
    assert described.outputs["row_means"].dtype == "float32"
    path = write_scenario(
        "base_step: 0.01\nstop_time: 0.1\ncomponents:\n  sig: {component: signals}\n"
        f"  stats: {{fmu: {image_stats}, parameters: {{scale: 0.25}}}}\n"
        "connections:\n  - {from: sig.image, to: stats.image}\n"
    )
    run_scenario_file(path, tmp_path / "bus")
    run_scenario(check(load_scenario(path)), tmp_path / "ip", execution="in_process")
    bus = tmp_path / "bus" / "recording.mcap"
    assert mcap_records(bus) == mcap_records(tmp_path / "ip" / "recording.mcap")
    values = read_recording(bus)
    images = {t: v for t, v in values["/sig/image"]}
    totals = dict(values["/stats/total"])
    rows = dict(values["/stats/row_means"])
    peaks = dict(values["/stats/peak"])
    for k in range(1, 10):  # the step at t = k dt saw the camera's frame stamped t
        frame = images[k * 10_000_000].astype(np.float64)
        stamp = (k + 1) * 10_000_000
        assert totals[stamp] == np.float32(0.25) * frame.sum()
        assert np.array_equal(rows[stamp], (frame.sum(axis=1) / 6.0).astype(np.float32))
        assert peaks[stamp] == frame.max() and peaks[stamp].dtype == np.uint16
    assert totals[20_000_000] == 0.25 * sum(range(24)) * 40


def test_a_c_written_fmi3_fmu_that_ends_the_simulation(image_stats, write_scenario, tmp_path):
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    path = write_scenario(
        f"base_step: 0.01\nstop_time: 1\ncomponents:\n  stats: {{fmu: {image_stats}, "
        "parameters: {t_end: 0.05}}\n"
    )
    summary = run_scenario(check(load_scenario(path)), tmp_path / "run", execution="bus")
    assert summary["outcome"] == "terminated"
    assert summary["reason"] == "ImageStats reached t_end = 0.05 s"
    assert summary["simulated_time_s"] == 0.05 and summary["steps"] == {"stats": 5}
    log = (tmp_path / "run" / "logs" / "stats.log").read_text()  # a normal end: one line
    assert "Traceback" not in log
    ended = [line for line in log.splitlines() if "ImageStats reached t_end" in line]
    assert ended == ["stats: ended the simulation: ImageStats reached t_end = 0.05 s"], log
