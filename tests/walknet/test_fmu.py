"""The exported Walknet FMU, FMI 2.0 and FMI 3.0: fmpy validation, a DefaultExperiment with the
100 Hz step, start values that read back as the exact doubles, and bit for bit the Python
component's outputs over 300 steps.

The FMU is run in a fresh interpreter (cwd outside the repository) so that it imports the copy
of the walknet modules packaged in its resources/, not the repository's.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from components.sdk.protocol import resolve_parameters
from components.walknet.component import Walknet
from components.walknet.fmu import export_fmu

RUNNER = textwrap.dedent(
    """
    import json, sys
    from fmpy import extract, read_model_description

    path, inputs_file = sys.argv[1], sys.argv[2]
    steps = json.load(open(inputs_file))
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    common = dict(guid=md.guid, unzipDirectory=extract(path),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="walknet")
    if md.fmiVersion == "2.0":
        from fmpy.fmi2 import FMU2Slave
        fmu = FMU2Slave(**common)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        refs = lambda name, n: [vr[f"{name}[{i + 1}]"] for i in range(n)]
        set_real = lambda name, v: fmu.setReal(refs(name, len(v)), v)
        set_bool = lambda name, v: fmu.setBoolean(refs(name, len(v)), v)
        get_real = lambda name, n: fmu.getReal(refs(name, n))
        get_bool = lambda name, n: fmu.getBoolean(refs(name, n))
    else:
        from fmpy.fmi3 import FMU3Slave
        fmu = FMU3Slave(**common)
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=0.0)
        set_real = lambda name, v: fmu.setFloat64([vr[name]], v)
        set_bool = lambda name, v: fmu.setBoolean([vr[name]], v)
        get_real = lambda name, n: fmu.getFloat64([vr[name]], nValues=n)
        get_bool = lambda name, n: fmu.getBoolean([vr[name]], nValues=n)
    fmu.exitInitializationMode()
    out = {"initial": get_real("joint_targets", 18), "targets": [], "swing": []}
    for k, step in enumerate(steps):
        set_real("command", step["command"])
        set_real("joint_angles", step["joint_angles"])
        set_bool("foot_contacts", step["foot_contacts"])
        fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
        out["targets"].append(get_real("joint_targets", 18))
        out["swing"].append([bool(b) for b in get_bool("swing", 6)])
    import components
    out["components"] = components.__file__
    fmu.terminate()
    fmu.freeInstance()
    print(json.dumps(out))
    """
)


@pytest.fixture(scope="module")
def reference():
    """300 steps of the Python component on noisy inputs: (inputs, initial, targets, swing)."""
    walknet = Walknet()
    description = Walknet.describe()
    initial = walknet.setup(resolve_parameters(description, {}), 0, 0)
    velocity = description.inputs["body_velocity"].start_array()
    rng = np.random.default_rng(0)
    angles = initial["joint_targets"].copy()
    steps, targets, swing = [], [], []
    for k in range(300):
        command = [0.3, 0.2] if k < 150 else [0.0, 0.4]
        contacts = (rng.random(6) < 0.8).tolist()
        measured = angles + rng.normal(0.0, 0.01, 18)
        steps.append(
            {"command": command, "joint_angles": measured.tolist(), "foot_contacts": contacts}
        )
        inputs = {
            "command": np.array(command),
            "joint_angles": measured,
            "foot_contacts": np.array(contacts),
            "body_velocity": velocity,
        }
        out = walknet.step(k * 10_000_000, 10_000_000, inputs)
        targets.append(out["joint_targets"].copy())
        swing.append(out["swing"].copy())
        angles = out["joint_targets"]
    return steps, initial["joint_targets"], np.array(targets), np.array(swing)


@pytest.mark.parametrize("fmi", [2, 3])
def test_exported_fmu_validates_and_matches_the_component_bit_for_bit(tmp_path, reference, fmi):
    path = export_fmu(tmp_path / "walknet.fmu", fmi=fmi)
    assert validate_fmu(str(path)) == []
    model = read_model_description(str(path))
    assert model.fmiVersion == f"{fmi}.0"
    assert model.defaultExperiment.stepSize == "0.01"
    steps, initial, targets, swing = reference
    inputs_file = tmp_path / "inputs.json"
    inputs_file.write_text(json.dumps(steps))
    result = subprocess.run(
        [sys.executable, "-c", RUNNER, str(path), str(inputs_file)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    fmu = json.loads(result.stdout.strip().splitlines()[-1])
    assert "resources" in fmu["components"], f"FMU used {fmu['components']}"
    assert np.array_equal(fmu["initial"], initial)
    assert np.array_equal(np.array(fmu["targets"]), targets)
    assert np.array_equal(np.array(fmu["swing"]), swing)
    assert swing.any() and np.ptp(targets[:, 0]) > 0.05  # the comparison covered walking


@pytest.mark.parametrize("fmi", [2, 3])
def test_start_values_read_back_as_the_exact_doubles(tmp_path, fmi):
    """Every float start value of the FMU parses back to the component's own double (the
    standing posture's joint angles need 17 significant digits; 16 lose most of them)."""
    model = read_model_description(str(export_fmu(tmp_path / "w.fmu", fmi=fmi)))
    description = Walknet.describe()
    starts = {v.name: v.start for v in model.modelVariables if v.start is not None}
    checked = 0
    for variable in description.variables:
        if variable.dtype != "float64" or variable.start is None:
            continue
        expected = np.asarray(variable.start_array(), dtype=float).reshape(-1)
        if fmi == 2:
            names = (
                [variable.name]
                if not variable.shape
                else [f"{variable.name}[{i + 1}]" for i in range(expected.size)]
            )
            texts = [starts[n] for n in names if n in starts]
        else:
            texts = starts[variable.name].split() if variable.name in starts else []
        if not texts:
            continue  # an output: calculated, no start value
        parsed = np.array([float(t) for t in texts])
        assert np.array_equal(parsed, expected, equal_nan=True), variable.name
        checked += len(texts)
    angles = np.asarray(description.inputs["joint_angles"].start, dtype=float)
    assert sum(float(f"{a:.16g}") != a for a in angles) >= 10  # 16 digits would not do
    assert checked >= 18 + 2 + 6  # joint angles, command, body velocity and the parameters
