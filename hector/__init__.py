"""hector-cosim's Python API: run a scenario, sweep a grid, read the results back as arrays.

    import hector

    with hector.run("scenarios/single_cylinder.yaml", seed=3, set={"stop_time": 2}) as result:
        print(result.outcome, result.path_length_m)
        t, can = result.signals("vision.can")

    table = hector.sweep("scenarios/walk.yaml", {"stop_time": [1, 2]}, trials=2, workers=2)
    frame = table.to_pandas()  # one row per run; hector.load_sweep(folder) reads one back

A sweep needs no ``if __name__ == "__main__":`` guard: its workers never import the caller's
script (a plain script, stdin, ``python -c`` and a notebook all work).

The co-simulation as a Gymnasium environment, the agent in the steering law's place::

    env = gymnasium.make("hector/SingleCylinder-v0")   # or hector.env.make_env(scenario_file)

A block of one's own is written against the same contract the built-in blocks use::

    from hector import Causality, Component, ComponentDescription, Variable

The API's implementation is :mod:`orchestrator.api` and :mod:`orchestrator.api_sweep`
(documented there), the block contract's
:mod:`components.sdk.protocol`; this package is their name. Importing it starts nothing: no
Zenoh session, no GL context, no physics.
"""

from components.sdk.problems import Problem, ProblemsError
from components.sdk.protocol import (
    Causality,
    Component,
    ComponentDescription,
    Variable,
    set_up,
)
from orchestrator.api import (
    RunResult,
    Signal,
    Trajectory,
    load_run,
    load_scenario,
    run,
    validate,
)
from orchestrator.api_sweep import SweepResult, load_sweep, sweep
from orchestrator.engine.faults import ComponentFault
from orchestrator.learning.registry import register_environments

register_environments()  # gymnasium.make("hector/SingleCylinder-v0"): hector.env


def __getattr__(name: str):
    """``hector.env`` loaded when first used (it imports the co-simulation and Gymnasium)."""
    if name == "env":
        import importlib

        return importlib.import_module("hector.env")
    raise AttributeError(f"module 'hector' has no attribute {name!r}")


__all__ = [
    "Causality",
    "Component",
    "ComponentDescription",
    "ComponentFault",
    "Problem",
    "ProblemsError",
    "RunResult",
    "Signal",
    "SweepResult",
    "Trajectory",
    "Variable",
    "load_run",
    "load_scenario",
    "load_sweep",
    "run",
    "set_up",
    "sweep",
    "validate",
]
