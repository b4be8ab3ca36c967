"""hector-cosim as a Gymnasium environment: the agent in the steering law's place.

    import gymnasium
    import hector

    env = gymnasium.make("hector/SingleCylinder-v0")
    observation, info = env.reset(seed=0)
    observation, reward, terminated, truncated, info = env.step([0.2, 0.0])

or any scenario file: ``hector.env.make_env("scenarios/cluttered.yaml", signals=["vision.can"])``.
Spaces, reward, termination and seeds: :mod:`orchestrator.learning.env` and docs/learning.md.
The registered ids (:data:`ENVIRONMENTS`) are registered by ``import hector``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.learning.env import COMMAND_HIGH, COMMAND_LOW, HectorEnv, Reward, goal_vector
from orchestrator.learning.registry import ENVIRONMENTS, SCENARIOS, register_environments


def make_env(scenario: str | Path, **options: Any) -> HectorEnv:
    """A :class:`HectorEnv` over ``scenario`` (a scenario file); ``options`` as HectorEnv
    takes them (``set``, ``observation``, ``signals``, ``image_shape``, ``action_target``,
    ``action_low``, ``action_high``, ``reward``, ``random_layout``, ``record_dir``,
    ``pipeline``)."""
    return HectorEnv(scenario, **options)


def make_registered(*, env_id: str, **options: Any) -> HectorEnv:
    """The environment of a registered id (:data:`ENVIRONMENTS`), ``options`` over its own."""
    file, defaults = ENVIRONMENTS[env_id]
    path = SCENARIOS / file
    if not path.is_file():
        raise FileNotFoundError(
            f"{env_id} runs {path}, which this installation lacks: install hector-cosim from "
            "its repository (pip install -e .), or use make_env with a scenario file"
        )
    return HectorEnv(path, **{**defaults, **options})


def paper_policy(observation: dict[str, np.ndarray]) -> np.ndarray:
    """The paper's steering law as a policy: the vision block's own command for this frame.
    Needs ``signals=["vision.command"]``; driving an environment with it gives the path of
    ``hector run`` for the same scenario and seed, bit for bit."""
    try:
        return observation["vision.command"]
    except KeyError:
        raise KeyError(
            "paper_policy reads the vision block's command: make the environment with "
            'signals=["vision.command"]'
        ) from None


__all__ = [
    "COMMAND_HIGH",
    "COMMAND_LOW",
    "ENVIRONMENTS",
    "HectorEnv",
    "Reward",
    "goal_vector",
    "make_env",
    "make_registered",
    "paper_policy",
    "register_environments",
    "SCENARIOS",
]
