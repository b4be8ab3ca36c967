"""The conformance checker (issue 34 item 2): every built-in passes it; each deliberately broken
component below fails it with one line naming its problem."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from components.sdk.check import CheckFailed, check_component
from components.sdk.protocol import Causality, Component, ComponentDescription, Variable
from components.sdk.runner import load_class
from orchestrator.scenario import BUILTIN_COMPONENTS

P, I, O = Causality.PARAMETER, Causality.INPUT, Causality.OUTPUT

#: small images and no texture cache: the renderer (headless EGL) and vision stay fast
FAST = {
    "renderer": {
        "width": 64,
        "height": 64,
        "cube_face_px": 32,
        "texels_per_m": 8.0,
        "texture_cache": "none",
    },
    "vision": {"lens_width": 64, "lens_height": 64, "n_receptors": 16},
}
#: a value out of range per built-in with ranges: each must be refused before set-up
REFUSED = {
    "renderer": {"fov_deg": 400.0},
    "vision": {"translation_s": -1.0},
    "dynamics": {"physics_step": 0.0},
    "walknet": {"step_length": -0.1},
}


@pytest.mark.parametrize("name", sorted(BUILTIN_COMPONENTS))
def test_every_builtin_passes(name):
    report = check_component(
        load_class(BUILTIN_COMPONENTS[name]), FAST.get(name), refused=REFUSED.get(name)
    )
    assert report.name == name
    assert report.steps == 3
    assert report.outputs == len(
        load_class(BUILTIN_COMPONENTS[name]).describe(FAST.get(name)).outputs
    )
    assert report.setup_s >= 0.0 and report.mean_step_s >= 0.0


class Steer(Component):
    """A well-behaved steering law: turn = gain (right - left) of a 4-sector nearness, plus
    seeded noise; ``gain`` must be > 0."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "steer",
            (
                Variable("gain", P, unit="rad/s", start=1.0),
                Variable("noise", P, unit="rad/s", start=0.1),
                Variable("nearness", I, shape=(4,), unit="1/m", start=[0.1, 0.2, 0.3, 0.4]),
                Variable("command", O, shape=(2,), unit="m/s, rad/s", start=[0.0, 0.0]),
                Variable("balance", O, unit="1/m", start=0.0),
            ),
            50_000_000,
        )

    @classmethod
    def check_parameters(cls, parameters) -> list[str]:
        return [] if parameters["gain"] > 0 else [f"gain must be > 0, got {parameters['gain']}"]

    def setup(self, parameters, seed, start_ns, world=None):
        self.gain, self.noise = parameters["gain"], parameters["noise"]
        self.rng = np.random.default_rng(seed)

    def balance(self, nearness: np.ndarray) -> float:
        return float(nearness[2:].sum() - nearness[:2].sum())

    def step(self, t_ns, dt_ns, inputs):
        balance = self.balance(inputs["nearness"])
        turn = self.gain * balance + self.rng.normal(0.0, self.noise)
        return {"command": np.array([0.2, turn]), "balance": balance}


class MissingOutput(Steer):
    def step(self, t_ns, dt_ns, inputs):
        return {"command": super().step(t_ns, dt_ns, inputs)["command"]}


class ExtraOutput(Steer):
    def step(self, t_ns, dt_ns, inputs):
        return {**super().step(t_ns, dt_ns, inputs), "debug": 1.0}


class WrongDtype(Steer):
    def step(self, t_ns, dt_ns, inputs):
        outputs = super().step(t_ns, dt_ns, inputs)
        return {**outputs, "command": outputs["command"].astype(np.float32)}


class WrongShape(Steer):
    def step(self, t_ns, dt_ns, inputs):
        outputs = super().step(t_ns, dt_ns, inputs)
        return {**outputs, "command": outputs["command"].reshape(2, 1)}


_calls = itertools.count()


class ImpureDescribe(Steer):
    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        description = Steer.describe(parameters)
        return ComponentDescription("steer", description.variables, 10_000_000 * (1 + next(_calls)))


class IgnoresSeed(Steer):
    def setup(self, parameters, seed, start_ns, world=None):
        super().setup(parameters, seed, start_ns, world)
        self.rng = np.random.default_rng()  # fresh entropy: not the run's seed


class MutatesInput(Steer):
    def balance(self, nearness):
        nearness -= nearness.mean()  # in place: the producer's array
        return float(nearness[2:].sum() - nearness[:2].sum())


class ReusesOutput(Steer):
    def setup(self, parameters, seed, start_ns, world=None):
        super().setup(parameters, seed, start_ns, world)
        self.buffer = np.zeros(2)

    def step(self, t_ns, dt_ns, inputs):
        outputs = super().step(t_ns, dt_ns, inputs)
        self.buffer[:] = outputs["command"] + t_ns * 1e-9  # overwrites the last step's array
        return {**outputs, "command": self.buffer}


class NoUnit(Steer):
    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        variables = [
            Variable("balance", O, unit="", start=0.0) if v.name == "balance" else v
            for v in Steer.describe(parameters).variables
        ]
        return ComponentDescription("steer", tuple(variables), 50_000_000)


class NoStartValue(Steer):
    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        variables = [
            Variable("balance", O, unit="1/m") if v.name == "balance" else v
            for v in Steer.describe(parameters).variables
        ]
        return ComponentDescription("steer", tuple(variables), 50_000_000)


class NoRangeCheck(Steer):
    @classmethod
    def check_parameters(cls, parameters) -> list[str]:
        return []  # gain <= 0 reaches setup


BROKEN = [
    (MissingOutput, "step: did not return outputs ['balance']"),
    (ExtraOutput, "step: returned undeclared outputs ['debug']"),
    (WrongDtype, "outputs.command: is float32[2], declared float64[2]"),
    (WrongShape, "outputs.command: is float64[2x1], declared float64[2]"),
    (ImpureDescribe, "describe: gave two different descriptions for the same parameters"),
    (IgnoresSeed, "outputs.command: not reproducible: two instances set up with seed 0 differ"),
    (MutatesInput, "inputs.nearness: was changed by step (copy it first)"),
    (ReusesOutput, "outputs.command: an array returned by one step was changed by the next"),
    (NoUnit, 'outputs.balance: has no unit (use "1" for a dimensionless value)'),
    (NoStartValue, "outputs.balance: has no start value and setup does not return it"),
    (NoRangeCheck, "parameters.gain: -1 is not refused before setup"),
]


def test_the_well_behaved_steering_law_passes():
    report = check_component(Steer, refused={"gain": -1})
    assert (report.name, report.outputs, report.steps) == ("steer", 2, 3)


@pytest.mark.parametrize(("broken", "expected"), BROKEN, ids=[b.__name__ for b, _ in BROKEN])
def test_each_broken_component_is_named_in_one_line(broken, expected):
    with pytest.raises(CheckFailed) as caught:
        check_component(broken, refused={"gain": -1})
    line = str(caught.value)
    assert "\n" not in line
    assert line.startswith(expected), line


def test_the_cli_prints_the_report_or_one_line(hector):
    good = hector("check-component", "walknet", "--refuse", "step_length=-0.1")
    assert good.returncode == 0, good.stderr
    assert good.stdout.startswith("components.walknet.component:Walknet: walknet: ok (2 outputs")
    assert "ms per step" in good.stdout
    broken = hector("check-component", "components.vision.component:Vision", "--refuse", "gain=2")
    assert broken.returncode == 1
    assert broken.stderr.strip() == (
        "check-component: components.vision.component:Vision: parameters.gain: 2 is not "
        "refused before setup (report it from check_parameters)"
    )
    missing = hector("check-component", "no_such_block")
    assert missing.returncode == 2
    assert missing.stderr.strip().startswith(
        "component: 'no_such_block' is neither a registered type nor module:Class"
    )
