"""Messages in the caller's words: the API's keywords in the API, the flags in the CLI; a folder
called a folder; the closest name offered for an unknown key, component, parameter or output;
``1e9`` read as a float, as YAML 1.2 reads it; ``hector describe`` for any block."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import hector

ROOT = Path(__file__).resolve().parents[2]
SINGLE = ROOT / "scenarios" / "single_cylinder.yaml"

WIRED = """
base_step: 0.01
stop_time: 1.0
components:
  c: {component: counter}
  g: {component: gain}
connections:
  - {from: c.cuont, to: g.u}
"""

DOUBLER = '''
from hector import Causality, Component, ComponentDescription, Variable


class Doubler(Component):
    """y(t) = k u(t)."""

    @classmethod
    def describe(cls, parameters=None):
        return ComponentDescription(
            "doubler",
            (
                Variable("u", Causality.INPUT, start=0.0, unit="m"),
                Variable("y", Causality.OUTPUT, start=0.0, unit="m"),
                Variable("k", Causality.PARAMETER, start=2.0, description="the factor"),
            ),
            period_ns=10_000_000,
            feedthrough=True,
        )

    def step(self, t_ns, dt_ns, inputs):
        return {"y": 2.0 * float(inputs["u"])}
'''


def hector_cli(*args, cwd=ROOT, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *map(str, args)],
        capture_output=True, text=True, timeout=120, cwd=cwd, env=env,
    )  # fmt: skip


def test_the_api_names_its_keywords_the_cli_its_flags():
    with pytest.raises(hector.ProblemsError) as api:
        hector.run(SINGLE, seed=-1, set={"stop_tme": 3})
    lines = str(api.value).splitlines()
    assert [line.split(": ")[1] for line in lines] == ["set['stop_tme']", "seed"]
    assert "(did you mean 'stop_time'?)" in lines[0]
    cli = hector_cli("validate", SINGLE, "--seed", "-1", "--set", "stop_tme=3")
    assert cli.returncode == 2
    assert [line.split(": ")[1] for line in cli.stderr.splitlines()] == ["--set stop_tme", "--seed"]


def test_a_folder_given_as_the_scenario_is_called_a_folder():
    problems = hector.validate(ROOT / "scenarios")
    assert [p.message for p in problems] == ["is a folder, not a scenario file"]
    assert problems[0].fix.startswith("give one of its files, e.g. ")


def test_the_closest_name_is_offered_for_parameters_outputs_and_components(tmp_path):
    (tmp_path / "s.yaml").write_text(WIRED)
    (problem,) = hector.validate(tmp_path / "s.yaml")
    assert problem.line().endswith(
        "connections[0].from: c has no output 'cuont' (did you mean 'count'?) (fix: outputs: count, step_time, seen)"
    )
    (problem,) = hector.validate(SINGLE, set={"vision.gian": 2})
    assert problem.message == "unknown parameter 'gian' (did you mean 'gain'?)"
    assert problem.fix == "its parameters, units and ranges: hector describe vision"
    (problem,) = hector.validate(SINGLE, set={"vision.zzz": 2})
    assert problem.message == "unknown parameter 'zzz'"  # nothing close: no guess
    (tmp_path / "t.yaml").write_text("components:\n  v: {component: visoin}\n")
    assert (
        "unknown component 'visoin' (did you mean 'vision'?)"
        in hector.validate(tmp_path / "t.yaml")[0].message
    )


def test_1e9_is_a_float_wherever_a_float_is():
    assert hector.validate(SINGLE, set=["stop_time=1e1", "vision.threshold=1e9"]) == []
    assert hector.load_scenario(SINGLE, set=["stop_time=1.5e1"]).stop_time_ns == 15_000_000_000
    cli = hector_cli("validate", SINGLE, "--set", "vision.threshold=1e9", "--set", "stop_time=2E0")
    assert cli.returncode == 0, cli.stderr
    from orchestrator.sweep import Axis

    assert Axis.parse("vision.threshold=1e9,2e-3").values == (1e9, 0.002)


def test_describe_lists_a_blocks_parameters_units_defaults_and_ranges(tmp_path):
    done = hector_cli("describe", "vision")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("vision (components.vision.component:Vision): vision, period 0.05 s")
    assert "  gain: float64, default 1.0, range: gain must be >= 0" in lines
    assert "  comanv_reduction: str, default 'mean', one of sum, mean" in lines
    renderer = hector_cli("describe", "renderer").stdout.splitlines()
    assert (
        "  fov_deg: float64 [deg], default 192.0, range: parameter 'fov_deg': must be in (0, 360) degrees"
        in renderer
    )
    # a block of one's own: its module in this folder needs PYTHONPATH=. (and is told so)
    (tmp_path / "my_blocks.py").write_text(DOUBLER)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    command = [str(Path(sys.executable).parent / "hector"), "describe", "my_blocks:Doubler"]
    missing = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, env=env)
    assert missing.returncode == 2
    assert missing.stderr.strip() == (
        "BLOCK: No module named 'my_blocks' (fix: my_blocks is in this folder: run with "
        "PYTHONPATH=. (e.g. PYTHONPATH=. hector ...))"
    )
    mine = hector_cli(
        "describe", "my_blocks:Doubler", cwd=tmp_path, env={**env, "PYTHONPATH": f".:{ROOT}"}
    )
    assert mine.returncode == 0, mine.stderr
    assert mine.stdout.splitlines()[3:5] == ["parameters (1):", "  k: float64, default 2.0, finite"]
    assert "  u: float64 [m], start 0.0" in mine.stdout
    checked = subprocess.run(
        [str(Path(sys.executable).parent / "hector"), "check-component", "my_blocks:Doubler"],
        capture_output=True, text=True, cwd=tmp_path, env=env,
    )  # fmt: skip
    assert checked.returncode == 2 and "run with PYTHONPATH=." in checked.stderr
    unknown = hector_cli("describe", "visoin")
    assert (
        unknown.returncode == 2
        and "unknown block 'visoin' (did you mean 'vision'?)" in unknown.stderr
    )


def test_a_sweeps_problems_name_its_keywords(tmp_path):
    walk = ROOT / "scenarios" / "walk.yaml"
    with pytest.raises(hector.ProblemsError) as scalar:
        hector.sweep(walk, {"stop_time": 5})
    assert str(scalar.value) == (
        "vary['stop_time']: must be a list of values, got 5 (fix: e.g. vary={'stop_time': [5]})"
    )
    with pytest.raises(hector.ProblemsError) as typo:
        hector.sweep(walk, {"stop_tme": [1, 2]}, trials=1, out=tmp_path / "s")
    assert "vary['stop_tme']: 'stop_tme' is neither" in str(typo.value)
    assert "(did you mean 'stop_time'?)" in str(typo.value) and "--" not in str(typo.value)
    assert not (tmp_path / "s").exists()  # nothing made before the problem
