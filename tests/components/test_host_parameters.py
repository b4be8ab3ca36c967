"""The host owns the parameters (issue 34 item 1): every path that sets a component up (the bus
runner and the in-process engine through ComponentHost, the replay, the free-running block, an
exported FMU) resolves and checks them once, with components.sdk.protocol.host_parameters; setup
receives checked values and re-resolves nothing."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from components.sdk import wire
from components.sdk.fmi.block import SPEC_FILE, Block, ExportSpec
from components.sdk.free_running import FreeRunner
from components.sdk.protocol import (
    Causality,
    Component,
    ComponentDescription,
    ParameterReport,
    Variable,
    parameter_report,
)
from components.sdk.runner import ComponentHost
from components.walknet.component import Walknet

ROOT = Path(__file__).resolve().parents[2]
P, I, O = Causality.PARAMETER, Causality.INPUT, Causality.OUTPUT


class Strict(Component):
    """Takes ``level`` in 0..1 (checked by check_parameters) and keeps what setup receives."""

    received: dict | None = None

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "strict",
            (
                Variable("level", P, start=0.5),
                Variable("size", P, "int64", start=3),
                Variable("u", I, start=0.0),
                Variable("y", O, start=0.0),
            ),
            10_000_000,
        )

    @classmethod
    def check_parameters(cls, parameters) -> list[str]:
        level = parameters["level"]
        return [] if 0.0 <= level <= 1.0 else [f"level must be in 0..1, got {level!r}"]

    def setup(self, parameters, seed, start_ns, world=None):
        if not 0.0 <= parameters["level"] <= 1.0:  # what a host must never hand over
            raise AssertionError(f"setup got an unchecked level {parameters['level']!r}")
        Strict.received = dict(parameters)

    def step(self, t_ns, dt_ns, inputs):
        return {"y": float(inputs["u"]) * 2.0}


def host_setup(component_class, parameters: dict) -> ComponentHost:
    host = ComponentHost(component_class, "c")
    host.setup_samples(wire.SetupRequest(parameters_json=json.dumps(parameters)))
    return host


def test_the_runner_host_checks_ranges_before_setup_and_hands_over_typed_values():
    with pytest.raises(ValueError, match=r"^strict: level must be in 0\.\.1, got 2\.0$"):
        host_setup(Strict, {"level": 2.0})
    host_setup(Strict, {"size": 7.0})  # 7.0 is an integer: coerced to int
    assert Strict.received == {"level": 0.5, "size": 7}
    assert type(Strict.received["size"]) is int and type(Strict.received["level"]) is float
    # the resolution's own messages are as they were (no prefix), NaN included
    with pytest.raises(ValueError, match=r"^parameter 'level' must be a finite number, got nan$"):
        host_setup(Strict, {"level": float("nan")})
    with pytest.raises(ValueError, match=r"^parameter 'level' is given no value$"):
        host_setup(Strict, {"level": None})


def test_the_free_running_block_checks_ranges_before_setup():
    with pytest.raises(ValueError, match=r"^strict: level must be in 0\.\.1, got 1\.5$"):
        FreeRunner(Strict, "u", {"level": 1.5}, log=lambda line: None)
    Strict.received = None
    FreeRunner(Strict, "u", {"level": 0.25}, log=lambda line: None)
    assert Strict.received == {"level": 0.25, "size": 3}


def test_walknet_ranges_are_the_hosts_in_every_path(tmp_path):
    """Walknet's ranges (WalknetParameters.validate) are checked by the host: the same line
    from the runner's host, the free-running block and an exported FMU's block, before any
    controller is built."""
    expected = r"^walknet: step_length must be > 0$"
    with pytest.raises(ValueError, match=expected):
        host_setup(Walknet, {"step_length": -0.1})
    with pytest.raises(ValueError, match=expected):
        FreeRunner(Walknet, "command", {"step_length": -0.1}, log=lambda line: None)
    spec = ExportSpec("components.walknet.component:Walknet", {"step_length": -0.1})
    (tmp_path / SPEC_FILE).write_text(spec.to_json())
    with pytest.raises(ValueError, match=expected):
        Block(tmp_path)
    assert Walknet.check_parameters(Walknet.checked_parameters({})) == []


def test_no_component_resolves_its_parameters_again():
    """The built-ins' set-ups take the host's values: no component module calls the
    resolution itself."""
    pattern = re.compile(r"\b(resolve_parameters|checked_parameters|host_parameters)\(")
    offenders = [
        f"{path.relative_to(ROOT)}:{number}"
        for path in sorted((ROOT / "components").glob("*/component.py"))
        for number, line in enumerate(path.read_text().splitlines(), start=1)
        if pattern.search(line)
    ]
    assert offenders == []


class FailingCheck(Strict):
    @classmethod
    def check_parameters(cls, parameters) -> list[str]:
        raise RuntimeError("the check itself fails")


def test_one_report_of_the_resolution_and_the_check_for_hosts_and_validate():
    """parameter_report is what host_parameters raises from and what `hector validate`
    reports (orchestrator.scenario.graph.check): the resolution's messages one by one, the
    check's, or the exception of a check that fails (raised as it is by a host)."""
    description = Strict.describe({})
    assert parameter_report(Strict, description, {"level": 0.25}) == ParameterReport(
        {"level": 0.25, "size": 3}
    )
    found = parameter_report(Strict, description, {"level": "x", "zz": 1})
    assert found.values is None and found.rejected == []
    assert found.unresolved == (
        "unknown parameter 'zz'",
        "parameter 'level': expected numbers, got 'x'",
    )
    assert parameter_report(Strict, description, {"level": 3.0}).rejected == [
        "level must be in 0..1, got 3.0"
    ]
    failed = parameter_report(FailingCheck, description, {})
    assert isinstance(failed.failure, RuntimeError) and failed.values == {"level": 0.5, "size": 3}
    with pytest.raises(RuntimeError, match="^the check itself fails$"):
        host_setup(FailingCheck, {})
