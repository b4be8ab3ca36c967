"""``hector check-component NAME``: :func:`components.sdk.check.check_component` from the command
line. ``NAME`` is a registered type (``vision``, an installed package's) or ``module:Class``;
``--set NAME=VALUE`` gives a parameter (the value read as YAML, as ``hector run --set`` does);
``--refuse NAME=VALUE`` a value the component must refuse before set-up. Bad input (no such
class, a ``--set`` that is not NAME=VALUE) is one line per problem (ProblemsError, exit 2); a
failed check is one line naming the problem (exit 1)."""

from __future__ import annotations

from typing import Any

import yaml

from components.sdk.check import STEPS, CheckReport, check_component
from components.sdk.problems import Problem, ProblemsError
from components.sdk.protocol import Component
from components.sdk.runner import load_class
from orchestrator.scenario import registry


def resolve_class(name: str) -> tuple[str, type[Component]]:
    """``(module:Class, the class)`` of a registered type or a ``module:Class``."""
    spec = registry.component_types().get(name, name)
    if ":" not in spec:
        raise ProblemsError(
            [
                Problem(
                    "component",
                    f"{name!r} is neither a registered type nor module:Class",
                    f"use one of {', '.join(registry.component_types())} or package.module:Class",
                )
            ]
        )
    try:
        return spec, load_class(spec)
    except (ImportError, AttributeError, TypeError, ValueError) as error:
        raise ProblemsError(
            [Problem("component", f"cannot load {spec}: {error}", "check the module and class")]
        ) from None


def _assignments(items: list[str], option: str) -> dict[str, Any]:
    values, problems = {}, []
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            problems.append(Problem(option, f"{item!r} is not NAME=VALUE", f"e.g. {option} gain=2"))
            continue
        try:
            values[key] = yaml.safe_load(text)
        except yaml.YAMLError:
            values[key] = text
    if problems:
        raise ProblemsError(problems)
    return values


def run_check(
    name: str,
    sets: list[str] | None = None,
    refuse: list[str] | None = None,
    seed: int = 0,
    steps: int = STEPS,
) -> tuple[str, CheckReport]:
    """Check ``name`` (see the module docstring); ``(module:Class, the report)``, or
    :class:`components.sdk.check.CheckFailed`."""
    if steps < 1:
        raise ProblemsError([Problem("--steps", f"must be >= 1, got {steps}", "e.g. --steps 3")])
    spec, component_class = resolve_class(name)
    parameters = _assignments(sets or [], "--set")
    refused = _assignments(refuse or [], "--refuse")
    report = check_component(component_class, parameters, seed=seed, steps=steps, refused=refused)
    return spec, report
