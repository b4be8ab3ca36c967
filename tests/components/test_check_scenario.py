"""``hector check-component CLASS --scenario S --slot NAME``: the class stepped on what the slot
receives in a short in-process run of S. The looming example keeps a history of 10 frames: it
passes on single_cylinder's vision inputs (its looming rate moves once the history is full),
and a copy whose history code reaches one frame too far back passes on start values (3 steps
never fill the history) but fails on the scenario's. The report says how many steps on which
inputs; the default says start values."""

import textwrap
from pathlib import Path

import numpy as np
import pytest

from components.sdk.check import CheckFailed, check_component
from components.sdk.problems import ProblemsError
from components.sdk.protocol import set_up
from examples.looming.looming import Looming
from orchestrator.check_component import run_check, slot_inputs

ROOT = Path(__file__).resolve().parents[2]
SINGLE_CYLINDER = str(ROOT / "scenarios" / "single_cylinder.yaml")
LOOMING = "examples.looming.looming:Looming"
BROKEN = """
from examples.looming.looming import Looming


class BrokenLooming(Looming):
    def looming(self, dt_s):
        if len(self.means) < self.means.maxlen:
            return 0.0
        first = self.means[-len(self.means) - 1]  # one frame too far back
        return (self.means[-1] - first) / (first * (len(self.means) - 1) * dt_s)
"""


@pytest.fixture(scope="module")
def received():
    """What single_cylinder's vision slot gets in its first 2 s (40 frames)."""
    return slot_inputs(SINGLE_CYLINDER, "vision", 50_000_000, 40)


@pytest.fixture
def broken(tmp_path, monkeypatch):
    (tmp_path / "broken_looming.py").write_text(BROKEN)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "broken_looming:BrokenLooming"


def test_the_slot_gets_the_renderers_frames_and_the_bodys_pose(received):
    assert received.sources == {"image": "renderer.image", "body_pose": "dynamics.body_pose"}
    assert len(received.steps) == 40
    images = np.array([step["image"] for step in received.steps])
    assert images.dtype == np.uint16 and images.shape == (40, 400, 400)
    assert images[0].max() > 0 and not np.array_equal(images[0], images[-1])  # it walks
    x = [float(step["body_pose"][0]) for step in received.steps]
    assert x[0] == pytest.approx(-5.0, abs=0.05) and x[-1] > x[0]


def test_the_history_block_passes_on_the_slots_inputs_and_its_history_works(received):
    report = check_component(Looming, inputs=received.steps, world=received.world)
    assert report.steps == 40
    block = Looming()
    set_up(block, world=received.world)
    looming = [
        float(block.step(k * 50_000_000, 50_000_000, inputs)["looming"])
        for k, inputs in enumerate(received.steps)
    ]
    assert looming[:10] == [0.0] * 10  # the history fills over 10 frames (and starts at 0)
    assert all(value != 0.0 for value in looming[11:])  # then it reads the growth


def test_check_component_with_a_scenario_says_how_many_steps_on_which_inputs():
    spec, report = run_check(LOOMING, scenario=SINGLE_CYLINDER, slot="vision")
    assert spec == LOOMING and report.steps == 40
    assert report.line().startswith(
        "looming: ok (2 outputs, 40 steps x 2 instances on the inputs vision gets in 2 s of "
        "single_cylinder.yaml (image from renderer.image, body_pose from dynamics.body_pose); "
    )
    _, default = run_check(LOOMING)
    assert "3 steps x 2 instances on the inputs' start values; " in default.line()


def test_broken_history_code_passes_on_start_values_and_fails_on_the_scenarios(broken):
    _, report = run_check(broken)
    assert report.steps == 3
    with pytest.raises(CheckFailed) as failed:
        run_check(broken, scenario=SINGLE_CYLINDER, slot="vision")
    assert str(failed.value) == (
        "step: step 10 (t = 0.45 s) raised IndexError: deque index out of range"
    )


def test_a_class_that_does_not_fit_the_slot_and_a_missing_slot_are_one_line(hector):
    with pytest.raises(CheckFailed) as failed:
        run_check("counter", scenario=SINGLE_CYLINDER, slot="vision", steps=2)
    assert str(failed.value).startswith(
        "inputs.image: the slot vision gets image from renderer.image, which "
    )
    with pytest.raises(ProblemsError, match="no component 'eye'"):
        run_check(LOOMING, scenario=SINGLE_CYLINDER, slot="eye", steps=2)
    with pytest.raises(ProblemsError, match="--scenario and --slot go together"):
        run_check(LOOMING, slot="vision")
    done = hector(
        "check-component", "vision", "--scenario", SINGLE_CYLINDER, "--slot", "vision",
        "--steps", "12",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert textwrap.shorten(done.stdout, 200).startswith(
        "components.vision.component:Vision: vision: ok (11 outputs, 12 steps x 2 instances on "
        "the inputs vision gets in 0.6 s of single_cylinder.yaml"
    )
