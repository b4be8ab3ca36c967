"""The registered environment ids and their scenarios (light: imports nothing heavy, so that
``import hector`` can register them with Gymnasium without loading the co-simulation)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: the repository's scenarios (the registered environments' files)
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

#: the registered ids -> (scenario file in :data:`SCENARIOS`, the environment's options)
ENVIRONMENTS: dict[str, tuple[str, dict[str, Any]]] = {
    "hector/SingleCylinder-v0": ("single_cylinder.yaml", {}),
    "hector/Cluttered-v0": ("cluttered.yaml", {}),
    "hector/RandomWorlds-v0": ("cluttered.yaml", {"random_layout": True}),
}

#: what ``gymnasium.make`` calls (with ``env_id`` and the caller's options)
ENTRY_POINT = "hector.env:make_registered"


def register_environments() -> None:
    """Register :data:`ENVIRONMENTS` with Gymnasium (a no-op for ids already there)."""
    from gymnasium.envs.registration import register, registry

    for env_id in ENVIRONMENTS:
        if env_id not in registry:
            register(env_id, entry_point=ENTRY_POINT, kwargs={"env_id": env_id})
