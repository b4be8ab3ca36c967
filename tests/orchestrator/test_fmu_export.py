"""``hector export-fmu`` for any component: every built-in exports as FMI 3.0 and validates;
what FMI 2.0 cannot hold is one line naming the port; fmpy simulates exported blocks with the
component's own outputs; and the vision block exported as FMI 3.0 (from the scenario it ran
in) reproduces a recorded closed-loop run's outputs bit for bit in fmpy, fed its recorded
camera images and body poses."""

from bisect import bisect_right
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from components.sdk.fmi.export import export_fmu
from components.sdk.problems import ProblemsError
from components.sdk.protocol import resolve_parameters
from orchestrator.fmu_export import export_component
from orchestrator.runs import run_scenario
from orchestrator.scenario import BUILTIN_COMPONENTS, load_scenario
from orchestrator.scenario.graph import check
from tests.orchestrator.fmpy_run import simulate

SINGLE_CYLINDER = Path(__file__).resolve().parents[2] / "scenarios" / "single_cylinder.yaml"
#: a short closed loop that reaches the rotation phase: 20 frames of translation, then turning
LOOP = ["stop_time=1.5", "vision.translation_frames=10", "vision.averaging_frames=5"]


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    """One in-process run of single_cylinder.yaml with its camera images recorded."""
    out = tmp_path_factory.mktemp("loop")
    run_scenario(check(load_scenario(SINGLE_CYLINDER, LOOP)), out, execution="in_process")
    return out / "recording.mcap"


@pytest.mark.parametrize("name", sorted(BUILTIN_COMPONENTS))
def test_every_builtin_exports_as_a_valid_fmi3_fmu(name, tmp_path):
    path = export_component(name, tmp_path / f"{name}.fmu", fmi=3)
    assert validate_fmu(str(path)) == []
    model = read_model_description(str(path))
    described = load_class_description(BUILTIN_COMPONENTS[name])
    assert float(model.defaultExperiment.stepSize) * 1e9 == described.period_ns
    names = {v.name for v in model.modelVariables}
    assert set(described.inputs) | set(described.outputs) <= names
    # every numeric start value reads back as the component's own value, element for element
    resolved = resolve_parameters(described, {})
    starts = {v.name: v.start for v in model.modelVariables if v.start is not None}
    checked = 0
    for variable in described.variables:
        if variable.dtype == "str" or variable.name not in starts:
            continue
        if variable.causality.value == "parameter":
            expected = np.asarray(resolved[variable.name])
        else:
            expected = np.asarray(variable.start_array() if variable.start is not None else 0)
        expected = np.broadcast_to(expected, variable.shape).reshape(-1)
        words = starts[variable.name].split()
        if expected.dtype.kind == "b":
            parsed = np.array([w == "true" for w in words])
        else:
            parsed = np.array([float(w) for w in words])
        assert np.array_equal(parsed, expected.astype(parsed.dtype), equal_nan=True), variable.name
        checked += 1
    assert checked >= len(described.inputs)


@pytest.mark.parametrize("name", sorted(BUILTIN_COMPONENTS))
def test_every_builtin_exports_as_fmi2_or_names_each_port_fmi2_cannot_hold(name, tmp_path):
    described = load_class_description(BUILTIN_COMPONENTS[name])
    images = [
        f"'{v.name}' ({v.type_signature()})" for v in described.variables if v.kind == "image"
    ]
    if not images:
        path = export_component(name, tmp_path / f"{name}.fmu", fmi=2)
        assert validate_fmu(str(path)) == []
        assert read_model_description(str(path)).fmiVersion == "2.0"
        return
    with pytest.raises(ProblemsError) as refused:
        export_component(name, tmp_path / f"{name}.fmu", fmi=2)
    lines = str(refused.value).splitlines()
    assert len(lines) == len(images)
    for line, image in zip(lines, images, strict=True):
        assert f"{image} is an image: FMI 2.0 has no array variables" in line
    assert not (tmp_path / f"{name}.fmu").exists()


def load_class_description(class_spec):
    from components.sdk.fmi.block import load_class

    return load_class(class_spec).describe({})


def test_what_fmi2_cannot_hold_is_one_line_naming_the_port(hector, tmp_path):
    done = hector("export-fmu", "vision", "--fmi", "2", "--out", tmp_path / "v.fmu")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 2
    assert "input 'image' (image uint16[400x400]) is an image: FMI 2.0 has no array" in lines[0]
    assert "output 'nearness' (image float32[116x116])" in lines[1]
    assert all("--fmi 3" in line for line in lines)
    assert not (tmp_path / "v.fmu").exists()
    done = hector("export-fmu", "nothing", "--out", tmp_path / "n.fmu")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.count("\n") == 1 and "'nothing' is neither a built-in" in done.stderr
    with pytest.raises(ProblemsError, match="unknown parameter 'nope'"):
        export_component("gain", tmp_path / "g.fmu", overrides=["nope=1"])


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmpy_simulates_an_exported_block_with_the_components_outputs(tmp_path, fmi):
    from components.examples.component import Counter

    path = export_fmu(
        "components.examples.component:Counter",
        tmp_path / "counter.fmu",
        fmi=fmi,
        parameters={"initial": 0.1, "noise": 0.25},
        seed=7,
    )
    assert validate_fmu(str(path)) == []
    counter = Counter()
    description = Counter.describe()
    counter.setup(resolve_parameters(description, {"initial": 0.1, "noise": 0.25}), 7, 0)
    increments = np.linspace(0.5, 2.0, 20)
    expected = [
        counter.step(k * 10_000_000, 10_000_000, {"increment": np.float64(u)})["count"]
        for k, u in enumerate(increments)
    ]
    signal = np.zeros(21, dtype=[("time", float), ("increment", float)])
    signal["time"] = np.round(np.arange(21) * 0.01, 12)
    signal["increment"] = np.append(increments, increments[-1])
    result = simulate(
        str(path), stop_time=0.2, output_interval=0.01, input=signal, output=["count"]
    )
    assert np.array_equal(result["count"][1:], expected)
    assert result["count"][0] == 0.1  # set-up's output: the parameter, not the start value


def _latest(samples, t_ns):
    """The last recorded sample stamped <= t (the orchestrator's lookup)."""
    stamps = [t for t, _ in samples]
    return samples[bisect_right(stamps, t_ns) - 1][1]


def test_vision_exported_as_fmi3_reproduces_the_recorded_run_bit_for_bit(
    closed_loop, read_recording, tmp_path
):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    path = export_component(
        "vision", tmp_path / "vision.fmu", fmi=3, overrides=LOOP, scenario_file=SINGLE_CYLINDER
    )
    assert validate_fmu(str(path)) == []
    model = read_model_description(str(path))
    variables = {v.name: v for v in model.modelVariables}
    assert variables["image"].type == "Int32" and variables["image"].shape == (400, 400)
    assert model.defaultExperiment.stepSize == "0.05"
    values = read_recording(closed_loop)
    images, poses = values["/renderer/image"], values["/dynamics/body_pose"]
    fmu = FMU3Slave(
        guid=model.guid,
        unzipDirectory=extract(str(path)),
        modelIdentifier=model.coSimulation.modelIdentifier,
        instanceName="vision",
    )
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    names = [name for name in ("command", "can", "w", "gamma", "comanv", "nearness", "phase")]
    produced = {name: [] for name in names}
    for k, (t_ns, _) in enumerate(values["/vision/command"]):
        assert t_ns == k * 50_000_000  # feedthrough: the frame at t gives the command at t
        image = _latest(images, t_ns)
        fmu.setInt32([variables["image"].valueReference], image.reshape(-1).tolist())
        fmu.setFloat64([variables["body_pose"].valueReference], _latest(poses, t_ns).tolist())
        fmu.doStep(currentCommunicationPoint=t_ns * 1e-9, communicationStepSize=0.05)
        for name in names:
            variable = variables[name]
            size = int(np.prod(variable.shape)) if variable.shape else 1
            getter = fmu.getInt32 if variable.type == "Int32" else fmu.getFloat64
            produced[name].append(getter([variable.valueReference], nValues=size))
    fmu.terminate()
    fmu.freeInstance()
    for name in names:
        recorded = np.array([v for _, v in values[f"/vision/{name}"]])
        mine = np.array(produced[name], dtype=recorded.dtype).reshape(recorded.shape)
        assert np.array_equal(mine, recorded), name
    commands = np.array([v for _, v in values["/vision/command"]])
    assert len(commands) == 30
    assert np.array_equal(commands[0], [0.2, 0.0]) and commands[-1][1] != 0.0  # it turned
    assert len(np.unique(np.array(produced["can"]))) > 10  # CAN changed from frame to frame


MASTER_C = r"""
/* A minimal FMI 3.0 co-simulation master in C (no Python of its own): y = gain * u. */
#include <dlfcn.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
typedef void *Inst;
typedef void (*Log)(void *, int, const char *, const char *);
static void logger(void *e, int s, const char *c, const char *m) { fprintf(stderr, "%s\n", m); }
int main(int argc, char **argv) {
  void *so = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!so) { printf("dlopen: %s\n", dlerror()); return 1; }
  Inst (*inst)(const char *, const char *, const char *, bool, bool, bool, bool,
               const uint32_t *, size_t, void *, Log, void *) =
      dlsym(so, "fmi3InstantiateCoSimulation");
  int (*enter)(Inst, bool, double, double, bool, double) =
      dlsym(so, "fmi3EnterInitializationMode");
  int (*leave)(Inst) = dlsym(so, "fmi3ExitInitializationMode");
  int (*set)(Inst, const uint32_t *, size_t, const double *, size_t) =
      dlsym(so, "fmi3SetFloat64");
  int (*get)(Inst, const uint32_t *, size_t, double *, size_t) = dlsym(so, "fmi3GetFloat64");
  int (*step)(Inst, double, double, bool, bool *, bool *, bool *, double *) =
      dlsym(so, "fmi3DoStep");
  Inst c = inst("gain", argv[2], argv[3], false, false, false, false, NULL, 0, NULL, logger,
                NULL);
  if (!c || enter(c, false, 0, 0, false, 0) || leave(c)) { printf("init failed\n"); return 1; }
  uint32_t u = (uint32_t)atoi(argv[4]), y = (uint32_t)atoi(argv[5]);
  bool event, terminate, early;
  double last;
  for (int k = 0; k < 3; k++) {
    double value = k + 1.5, out = 0;
    if (set(c, &u, 1, &value, 1) || step(c, k * 0.01, 0.01, true, &event, &terminate, &early,
                                         &last) || get(c, &y, 1, &out, 1)) return 1;
    printf("%.17g\n", out);
  }
  return 0;
}
"""


def test_a_c_master_runs_an_exported_fmi3_fmu_with_libpython_preloaded(tmp_path):
    """docs/fmu.md's recipe for a tool that is not Python: without libpython in the process the
    FMU's binary does not load; with it preloaded (and Python's home and packages named) it
    runs the component."""
    import os
    import site
    import subprocess
    import sys
    import sysconfig
    import zipfile

    path = export_fmu(
        "components.examples.component:Gain", tmp_path / "gain.fmu", fmi=3, parameters={"gain": 2.5}
    )
    folder = tmp_path / "gain"
    zipfile.ZipFile(path).extractall(folder)
    model = read_model_description(str(path))
    refs = {v.name: str(v.valueReference) for v in model.modelVariables}
    (tmp_path / "master.c").write_text(MASTER_C)
    subprocess.run(
        ["gcc", "-o", str(tmp_path / "master"), str(tmp_path / "master.c"), "-ldl"], check=True
    )
    argv = [
        str(tmp_path / "master"),
        str(folder / "binaries" / "x86_64-linux" / "Gain.so"),
        model.guid,
        f"{folder / 'resources'}/",
        refs["u"],
        refs["y"],
    ]
    bare = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    alone = subprocess.run(argv, capture_output=True, text=True, env=bare, cwd=tmp_path)
    assert alone.returncode == 1 and "undefined symbol" in alone.stdout
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    env = {
        **bare,
        "LD_PRELOAD": str(libpython),
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": os.pathsep.join(site.getsitepackages()),
    }
    done = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    assert [float(line) for line in done.stdout.split()] == [2.5 * 1.5, 2.5 * 2.5, 2.5 * 3.5]


DOUBLER = '''
import numpy as np

from components.sdk.protocol import Causality, Component, ComponentDescription, Variable


class Doubler(Component):
    """y = 2 u, for a 3-vector (feedthrough)."""

    @classmethod
    def describe(cls, parameters=None):
        return ComponentDescription(
            "doubler",
            (
                Variable("u", Causality.INPUT, "float64", (3,), start=[0.0, 0.0, 0.0]),
                Variable("y", Causality.OUTPUT, "float64", (3,)),
            ),
            20_000_000,
            feedthrough=True,
        )

    def step(self, t_ns, dt_ns, inputs):
        return {"y": 2.0 * np.asarray(inputs["u"])}
'''


def test_a_class_of_ones_own_outside_the_project_exports_and_runs_from_its_resources(
    tmp_path, monkeypatch
):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "my_fmu_blocks.py").write_text(DOUBLER)
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    path = export_fmu("my_fmu_blocks:Doubler", tmp_path / "doubler.fmu", fmi=3)
    assert validate_fmu(str(path)) == []
    (tmp_path / "src" / "my_fmu_blocks.py").unlink()  # the FMU runs its own copy
    signal = np.zeros(6, dtype=[("time", float), ("u", float, (3,))])
    signal["time"] = np.round(np.arange(6) * 0.02, 12)
    signal["u"] = np.arange(18.0).reshape(6, 3)
    result = simulate(str(path), input=signal, stop_time=0.1, output_interval=0.02, output=["y"])
    assert np.array_equal(result["y"][1:], 2.0 * signal["u"][:5])
