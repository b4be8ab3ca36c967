"""An FMI 2.0 co-simulation FMU (built here with pythonfmu) in a scenario, through fmpy, wired
to a Python component over the bus."""

import textwrap

import pytest

from components.fmu.component import FmuComponent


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
