"""``hector export-fmu NAME``: which component, with which parameters, world and seed.

* ``NAME`` a built-in component type (``walknet``, ``vision``, ``counter``, ...) or a class
  ``package.module:Class``; ``--set KEY=VALUE`` sets its parameter ``KEY`` (a YAML value);
  no world, seed 0, the description's period.
* ``--scenario FILE``: ``NAME`` is a component instance of the scenario; its parameters, the
  scenario's world and seed and the instance's period (``--set`` and ``--seed`` as for
  ``hector run``) are what the FMU gets. This is how a block that needs the world (the vision
  block's goal direction) is exported as it runs in that scenario.

The FMU itself is :func:`components.sdk.fmi.export.export_fmu`'s.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from components.sdk.fmi.export import DEFAULT_FMI, export_fmu
from components.sdk.problems import Problem, ProblemsError


@dataclass(frozen=True)
class ExportTarget:
    """What one export builds: the class, its parameters, world, seed and period [ns]."""

    class_spec: str
    parameters: dict[str, Any]
    world: dict[str, Any] | None
    seed: int
    period_ns: int | None
    name: str


def _builtin(name: str) -> str | None:
    from orchestrator import scenario

    table = getattr(scenario, "BUILTIN_COMPONENTS", {})
    return table.get(name) if isinstance(table, dict) else None


def resolve_target(
    name: str,
    overrides: list[str] | None = None,
    scenario_file: str | None = None,
    seed: int | None = None,
) -> ExportTarget:
    """The :class:`ExportTarget` of ``hector export-fmu NAME [--scenario FILE] [--set ...]``;
    :class:`ProblemsError` (one line each) for a name or setting that does not work."""
    overrides = list(overrides or [])
    if scenario_file is not None:
        from orchestrator.scenario import load_scenario
        from orchestrator.scenario.graph import check

        scenario = load_scenario(scenario_file, overrides, seed)
        plan = check(scenario)
        spec = scenario.components.get(name)
        if spec is None:
            raise ProblemsError(
                [
                    Problem(
                        "NAME",
                        f"no component {name!r} in the scenario",
                        f"use one of {', '.join(scenario.components)}",
                        str(scenario_file),
                    )
                ]
            )
        if spec.kind == "fmu":
            raise ProblemsError(
                [Problem("NAME", f"{name!r} is an FMU already", "use the FMU file", scenario_file)]
            )
        world = scenario.world.to_dict() if scenario.world is not None else None
        return ExportTarget(
            spec.class_spec,
            dict(spec.effective_parameters()),
            world,
            int(scenario.seed),
            plan.periods_ns[name],
            name,
        )
    class_spec = _builtin(name) or (name if ":" in name else None)
    if class_spec is None:
        from orchestrator import scenario

        known = ", ".join(sorted(getattr(scenario, "BUILTIN_COMPONENTS", {})))
        raise ProblemsError(
            [
                Problem(
                    "NAME",
                    f"{name!r} is neither a built-in component nor package.module:Class",
                    f"use one of {known}, a class, or --scenario FILE with an instance",
                )
            ]
        )
    parameters, problems = {}, []
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            problems.append(Problem("--set", f"{item!r} is not KEY=VALUE", "e.g. --set gain=2"))
            continue
        try:
            parameters[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            parameters[key.strip()] = text
    if problems:
        raise ProblemsError(problems)
    short = class_spec.rpartition(":")[2].lower() if ":" in name else name
    return ExportTarget(class_spec, parameters, None, int(seed or 0), None, short)


def export_component(
    name: str,
    out: str | Path,
    fmi: int = DEFAULT_FMI,
    overrides: list[str] | None = None,
    scenario_file: str | None = None,
    seed: int | None = None,
) -> Path:
    """Resolve ``name`` (see the module docstring) and write its FMU at ``out``."""
    target = resolve_target(name, overrides, scenario_file, seed)
    return export_fmu(
        target.class_spec,
        out,
        fmi=fmi,
        parameters=target.parameters,
        world=target.world,
        seed=target.seed,
        period_ns=target.period_ns,
        name=target.name,
    )
