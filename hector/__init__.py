"""hector-cosim's Python API: run a scenario, sweep a grid, read the results back as arrays.

    import hector

    with hector.run("scenarios/single_cylinder.yaml", seed=3, set={"stop_time": 2}) as result:
        print(result.outcome, result.path_length_m)
        t, can = result.signals("vision.can")

The implementation is :mod:`orchestrator.api` (documented there); this package is its name.
"""

from components.sdk.problems import Problem, ProblemsError
from orchestrator.api import (
    RunResult,
    Signal,
    SweepResult,
    Trajectory,
    load_run,
    load_scenario,
    run,
    sweep,
    validate,
)
from orchestrator.faults import ComponentFault

__all__ = [
    "ComponentFault",
    "Problem",
    "ProblemsError",
    "RunResult",
    "Signal",
    "SweepResult",
    "Trajectory",
    "load_run",
    "load_scenario",
    "run",
    "sweep",
    "validate",
]
