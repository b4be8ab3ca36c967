"""The component registry (issue 34 item 4): the entry points of group ``hector.components``.
The built-ins are this project's own entry points; an installed package adds ``component: NAME``
without editing this project. Here the package is a module and a ``.dist-info`` with an
``entry_points.txt`` on a folder that the ``hector`` processes get through PYTHONPATH (an
installed package as importlib.metadata sees it; the venv stays as it is)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from orchestrator.recording.mcap_file import read_signals
from orchestrator.scenario import BUILTIN_COMPONENTS, registry

ROOT = Path(__file__).resolve().parents[2]

BLOCK = '''
from components.sdk.protocol import Causality, Component, ComponentDescription, Variable


class Tripler(Component):
    """y(t) = 3 u(t), an outside package's block."""

    @classmethod
    def describe(cls, parameters=None):
        return ComponentDescription(
            "tripler",
            (
                Variable("u", Causality.INPUT, start=0.0),
                Variable("y", Causality.OUTPUT, start=0.0),
            ),
            10_000_000,
            feedthrough=True,
        )

    def step(self, t_ns, dt_ns, inputs):
        return {"y": 3.0 * float(inputs["u"])}
'''

SCENARIO = """
base_step: 0.01
stop_time: 0.1
components:
  count: {component: counter}
  triple: {component: my_block}
connections:
  - {from: count.count, to: triple.u}
"""


def install_package(site: Path) -> None:
    """``my-blocks`` 0.1 as pip would leave it: the module and its metadata."""
    (site / "my_blocks.py").write_text(BLOCK)
    info = site / "my_blocks-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-blocks\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[hector.components]\nmy_block = my_blocks:Tripler\n")


def hector(*args, site: Path | None, cwd: Path):
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if site is not None:
        env["PYTHONPATH"] = str(site)
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
        env=env,
    )


def test_the_builtins_are_this_projects_entry_points():
    own = [r for r in registry.registrations() if r.distribution == registry.PROJECT]
    assert [r.name for r in own][:4] == ["dynamics", "renderer", "vision", "walknet"]
    assert BUILTIN_COMPONENTS["vision"] == "components.vision.component:Vision"
    assert set(BUILTIN_COMPONENTS) == {r.name for r in own}  # nothing else installed here


def test_an_installed_package_adds_a_type_that_runs_by_name_on_the_bus(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    install_package(site)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(textwrap.dedent(SCENARIO))

    # without the package: one line naming the type and what is registered, exit 2
    missing = hector("validate", scenario, site=None, cwd=tmp_path)
    assert missing.returncode == 2, missing.stderr
    lines = missing.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "components.triple.component: unknown component 'my_block'" in lines[0]
    assert "hector.components entry points: dynamics (hector-cosim)" in lines[0]

    (tmp_path / "bad.yaml").write_text(SCENARIO.replace("my_block", "my_blok"))
    listed = hector("validate", tmp_path / "bad.yaml", site=site, cwd=tmp_path)
    assert listed.returncode == 2
    assert "sink (hector-cosim), my_block (my-blocks)" in listed.stderr

    done = hector("run", scenario, "--out", tmp_path / "run", "--quiet", site=site, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    signals = read_signals(tmp_path / "run" / "recording.mcap")
    counts = {t: float(v) for t, v in signals["/count/count"]}
    tripled = signals["/triple/y"]
    assert len(tripled) == 10  # t = 0 .. 0.09 s at 10 ms (steps before stop_time)
    assert [float(v) for _, v in tripled] == [3.0 * counts[t] for t, _ in tripled]
    assert float(tripled[-1][1]) == 27.0  # the count is 9 at t = 0.09 s
