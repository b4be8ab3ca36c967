"""docs/writing-a-component.md runs (issue 34 item 3): its controller is the file it names and
passes check-component, its unit test runs as it stands, its scenario is single_cylinder with
only the vision block swapped, and its run and comparison commands run in the closed loop (with
a 2 s stop_time and one seed: seconds)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from orchestrator.recording.mcap_file import read_signals

ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "writing-a-component.md"
EXAMPLE = ROOT / "examples" / "centring"
LOOMING = ROOT / "examples" / "looming" / "looming.py"


def guide_blocks(language: str) -> list[str]:
    text = GUIDE.read_text(encoding="utf-8")
    return re.findall(rf"^```{language}\n(.*?)^```", text, re.S | re.M)


def block(language: str, contains: str) -> str:
    (found,) = [b for b in guide_blocks(language) if contains in b]
    return found


def shell(text: str, timeout: int = 180) -> subprocess.CompletedProcess:
    """A guide command from the repository root, as a reader pastes it (a venv elsewhere: the
    same commands through this interpreter)."""
    if not (ROOT / ".venv" / "bin" / "hector").exists():
        text = text.replace(".venv/bin/hector", f"{sys.executable} -m orchestrator.cli")
        text = text.replace(".venv/bin/python", sys.executable)
    return subprocess.run(
        ["bash", "-euo", "pipefail", "-c", text],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ),
    )


def test_the_guides_controller_is_the_example_file():
    assert block("python", "class Centring") == (EXAMPLE / "centring.py").read_text()


def test_the_guides_check_passes_and_reports_the_step_time():
    done = shell(block("bash", "--refuse forward_speed=0"))
    assert done.returncode == 0, done.stderr
    line = done.stdout.strip()
    assert line.startswith(
        "examples.centring.centring:Centring: centring: ok (2 outputs, 3 steps x 2 instances on "
        "the inputs' start values; "
    )
    assert re.search(r"then \d+\.\d\d ms per step\)$", line), line


def test_the_guides_unit_test_runs_as_it_stands():
    done = subprocess.run(
        [sys.executable, "-c", block("python", "set_up(block")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, done.stderr
    *command, balance = done.stdout.replace("[", " ").replace("]", " ").split()
    assert float(command[0]) == 0.2  # forward_speed
    assert -1.0 <= float(balance) <= 1.0 and float(balance) != 0.0


def test_the_scenario_is_single_cylinder_with_the_vision_block_swapped():
    ours = yaml.safe_load((EXAMPLE / "single_cylinder.yaml").read_text())
    paper = yaml.safe_load((ROOT / "scenarios" / "single_cylinder.yaml").read_text())
    assert ours["components"].pop("vision") == {"class": "examples.centring.centring:Centring"}
    assert paper["components"].pop("vision")["component"] == "vision"
    for data in (ours, paper):
        del data["name"], data["description"]
    assert ours == paper
    assert yaml.safe_load(block("yaml", "examples.centring.centring:Centring")) == {
        "components": {"vision": {"class": "examples.centring.centring:Centring"}}
    }


def test_the_guides_run_steers_the_closed_loop(tmp_path):
    command = block("bash", "hector run").strip().replace("runs/centring", str(tmp_path / "run"))
    done = shell(command + " --set stop_time=2 --quiet")
    assert done.returncode == 0, done.stderr
    signals = read_signals(tmp_path / "run" / "recording.mcap")
    balance = np.array([float(v) for _, v in signals["/vision/balance"]])
    commands = np.array([v for _, v in signals["/vision/command"]])
    assert len(balance) == 40  # 2 s at 20 Hz
    assert np.all(commands[1:, 0] == 0.2) and np.any(commands[:, 1] != 0.0)
    # the command reaches walknet: the body walks forward
    x = [float(v[0]) for _, v in signals["/dynamics/body_pose"]]
    assert x[-1] - x[0] > 0.2


def test_the_guides_comparison_prints_one_table(tmp_path):
    command = block("bash", "compare.py").strip().replace("--seeds 3", "--seeds 1 --stop-time 2")
    done = shell(command, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert lines[0] == (
        "| controller | seed | outcome | path [m] | min clearance [m] | to goal [m] | time [s] |"
    )
    rows = [line.split(" | ") for line in lines[2:]]
    assert [(r[0], r[1], r[2]) for r in rows] == [
        ("| vision (paper, g=1, n0=12)", "0", "time_limit"),
        ("| centring (this guide)", "0", "time_limit"),
    ]
    assert all(float(r[3]) > 0.2 and r[-1] == "2.0 |" for r in rows)
    # the guide's table: both controllers, seeds 0-2, in the same columns
    guide = GUIDE.read_text().splitlines()
    start = guide.index(lines[0])
    rows = [line for line in guide[start + 2 : start + 8] if line.startswith("| ")]
    assert len(rows) == 6 and not guide[start + 8].startswith("| ")  # header, rule, 6 rows


def _printed(contains: str) -> str:
    """The guide's ``text`` block that contains ``contains`` (what a command prints)."""
    return block("text", contains).strip()


def test_the_guides_history_block_is_the_example_file():
    assert block("python", "class Looming") == LOOMING.read_text()


def test_the_guides_check_on_a_scenarios_inputs_prints_what_it_shows():
    done = shell(block("bash", "--slot vision"))
    assert done.returncode == 0, done.stderr
    line = done.stdout.strip()
    documented = _printed("looming: ok")
    cut = documented.index("; set-up")  # the wall times differ from run to run
    assert line[:cut] == documented[:cut]
    assert re.search(r"then \d+\.\d\d ms per step\)$", line), line


def test_the_guides_robot_geometry_is_what_the_measurement_prints():
    done = shell(block("bash", "robot_geometry.py"))
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == _printed("standing feet:")
    # the figures the guide's text draws on
    assert "the body turns about x 0.251" in done.stdout
    assert "the camera is 0.40 m ahead of it and moves sideways at 0.197 m/s" in done.stdout
