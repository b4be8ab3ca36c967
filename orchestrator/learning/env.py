"""hector-cosim as a Gymnasium environment: a learned steering law in the paper's closed loop.

:class:`HectorEnv` is a :class:`gymnasium.Env` over the in-process co-simulation of any
scenario file (real DART walker, OpenGL fisheye renderer, the EMD front end, Walknet), in which
the agent takes the steering law's place (:mod:`orchestrator.learning.wiring`).

**Step.** ``step(action)`` advances the closed loop by one period of the replaced block (the
vision block's camera frame, 50 ms): the action is the walking command that frame's steering
law would have given; it reaches Walknet with the scenario's loop delay (one frame), as on the
robot. The observation is that of the next frame.

**Action.** A Box of the target input's shape and dtype (float64): for ``walknet.command``
``[forward speed m/s, turn rate rad/s, + = counter-clockwise / left]``, bounds by default
``[0, -0.4]`` to ``[0.2, 0.4]`` (the paper's 0.2 m/s walk and the vision block's turn-rate
limit, the range Walknet is tuned for). An action outside the bounds is clipped to them.

**Observation** (a Dict): the named observations asked for (``observation``):

* ``nearness``: the vision block's EMD nearness map mu_r (116 x 116 float32, (counts)^2,
  row 0 = top, column 0 = left, ``components/vision/README.md``); the default;
* ``true_nearness``: the true nearness on the same receptor grid, ``true_nearness_scale / d``
  (the same units, so W(n0) means the same), from a second vision block fed the renderer's
  distance image;
* ``image``: the camera frame (uint16 10-bit counts, 400 x 400 equisolid fisheye), area-
  averaged to ``image_shape`` (rows, columns) when given;

always ``goal``: ``[direction rad, distance m]``, the goal's direction relative to the body's
heading (+ = left, (-pi, pi]) and its distance from the body centre; and each block output
named in ``signals`` (``"vision.can"``, ``"dynamics.body_pose"``, an FMU's or one's own
block's output) under its name, as the block gives it (booleans as 0/1 int8).

**Reward** (:class:`Reward`): ``progress x`` the goal distance gained since the last step [m],
``- step`` every step, ``- collision`` once when a collision rule ends the episode.

**Termination** by the scenario's own rules (``RunMetrics``): ``terminated`` when the goal is
reached, a collision rule in ``robot.collision_rules`` holds, a ``stop_when`` condition holds or
a block ends the simulation; ``truncated`` at ``stop_time``. ``info`` holds ``t_s`` and
``goal_distance_m`` every step, and at the end ``outcome``, ``reason``, ``path_length_m``,
``clearance_m`` and ``collided_with`` as the run's summary words them.

**Seeds.** ``reset(seed=s)`` runs the scenario with seed ``s`` (``hector run --seed s``); with
``random_layout=True`` (worlds made with ``world.random_cylinders``) each reset also draws the
layout's seed from the environment's generator, so a seed gives the same layout and another
seed another; ``options={"layout_seed": k}`` picks one. The same seed and actions give the same
observations bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from components.sdk.problems import Problem, ProblemsError
from components.sdk.protocol import Variable
from components.world import goal_direction
from orchestrator.learning.episode import Episode, EpisodeEnd
from orchestrator.learning.slot import AgentLink, Handed
from orchestrator.learning.wiring import NAMED_OBSERVATIONS, Wiring, wire_agent
from orchestrator.runs import new_run_folder

#: the default action bounds of a ``[forward speed, turn rate]`` command [m/s, rad/s]
COMMAND_LOW = (0.0, -0.4)
COMMAND_HIGH = (0.2, 0.4)
#: the outcomes that end an episode as terminated (the rest: truncated)
TERMINAL_OUTCOMES = ("goal_reached", "collision", "stop_condition", "terminated")
#: the largest layout seed drawn for ``random_layout`` (exclusive)
LAYOUT_SEEDS = 2**31


@dataclass(frozen=True)
class Reward:
    """The reward's weights: ``progress`` per m of goal distance gained, ``step`` subtracted
    every step, ``collision`` subtracted once when a collision ends the episode."""

    progress: float = 1.0
    step: float = 0.001
    collision: float = 10.0


class HectorEnv(gymnasium.Env):
    """A scenario's closed loop with an agent as its steering law (the module's docstring).

    ``scenario``: a scenario file; ``set``: overrides as :func:`hector.run` takes them.
    ``observation``: names from ``nearness``, ``true_nearness``, ``image``; ``signals``: block
    outputs by ``component.output``; ``image_shape``: (rows, columns) of the ``image``
    observation. ``action_target``: the input the action drives (the connection into it is
    the one replaced); ``action_low`` / ``action_high``: the action's bounds. ``record_dir``:
    write every episode as a run folder there (``001``, ``002``, ...: recording.mcap,
    summary.json, trajectory)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str | Path,
        *,
        set: Mapping[str, Any] | Sequence[str] | None = None,
        observation: Sequence[str] = ("nearness",),
        signals: Sequence[str] = (),
        image_shape: tuple[int, int] | None = None,
        action_target: str = "walknet.command",
        action_low: Sequence[float] | None = None,
        action_high: Sequence[float] | None = None,
        reward: Reward = Reward(),
        random_layout: bool = False,
        record_dir: str | Path | None = None,
    ):
        from orchestrator.api import load_scenario, overrides_list

        self.scenario_file = Path(scenario)
        self.overrides = overrides_list(set)
        self.observation_names = tuple(observation)
        self.signal_names = tuple(signals)
        self.image_shape = None if image_shape is None else tuple(int(n) for n in image_shape)
        self.action_target = action_target
        self.reward_weights = reward
        self.random_layout = bool(random_layout)
        self.record_dir = None if record_dir is None else Path(record_dir)
        self._load = load_scenario
        base = load_scenario(self.scenario_file, set=self.overrides)
        world_data = base.data.get("world")
        if self.random_layout and not (
            isinstance(world_data, dict) and "random_cylinders" in world_data
        ):
            raise ProblemsError(
                [
                    Problem(
                        "random_layout",
                        "the scenario's world has no random_cylinders to draw a layout of",
                        "use a world with random_cylinders, or random_layout=False",
                        str(self.scenario_file),
                    )
                ]
            )
        if self.image_shape is not None and (
            len(self.image_shape) != 2 or min(self.image_shape) < 1
        ):
            raise ValueError(f"image_shape must be (rows, columns) >= 1, got {image_shape!r}")
        link = AgentLink()  # to describe the spaces: a wiring of the base scenario
        try:
            self._wiring = wire_agent(
                base, self.observation_names, self.signal_names, action_target, link.token
            )
        finally:
            link.close()
        self.action_space = _action_space(self._wiring.action, action_low, action_high)
        self.observation_space = self._observation_space(self._wiring)
        self._episode: Episode | None = None
        self._last_distance = math.nan
        self.last_summary: dict | None = None  #: the last ended episode's summary

    # --------------------------------------------------------------------- Gymnasium
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._close_episode()
        options = dict(options or {})
        run_seed = seed if seed is not None else int(self.np_random.integers(2**63 - 1))
        overrides = list(self.overrides)
        if self.random_layout or "layout_seed" in options:
            layout = options.pop("layout_seed", None)
            if layout is None:
                layout = int(self.np_random.integers(LAYOUT_SEEDS))
            overrides.append(f"world.random_cylinders.seed={int(layout)}")
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}: the one is layout_seed")
        scenario = self._load(self.scenario_file, set=overrides, seed=run_seed)
        link = AgentLink()
        wiring = wire_agent(
            scenario, self.observation_names, self.signal_names, self.action_target, link.token
        )
        folder = new_run_folder(self.record_dir) if self.record_dir is not None else None
        self._episode = Episode(wiring, link, folder)
        handed = self._episode.start()
        if isinstance(handed, EpisodeEnd):
            raise RuntimeError(f"the episode ended before its first frame: {handed.result.reason}")
        observation = self._observe(handed)
        self._last_distance = float(observation["goal"][1])
        return observation, self._info(handed, observation)

    def step(self, action):
        if self._episode is None or not self._episode.running:
            raise RuntimeError("the episode has ended: call reset() first")
        command = np.asarray(action, dtype=self.action_space.dtype)
        if command.shape != self.action_space.shape:
            raise ValueError(
                f"action must have shape {self.action_space.shape}, got {command.shape}"
            )
        command = np.clip(command, self.action_space.low, self.action_space.high)
        handed = self._episode.step(command)  # a fault is raised, the episode then over
        end = handed if isinstance(handed, EpisodeEnd) else None
        if end is not None:
            self.last_summary = end.summary
            handed = end.last
        observation = self._observe(handed)
        distance = float(observation["goal"][1])
        weights = self.reward_weights
        reward = weights.progress * (self._last_distance - distance) - weights.step
        self._last_distance = distance
        info = self._info(handed, observation)
        terminated = truncated = False
        if end is not None:
            outcome = end.result.outcome
            terminated = outcome in TERMINAL_OUTCOMES
            truncated = not terminated
            if outcome == "collision":
                reward -= weights.collision
            info.update(_end_info(end))
        return observation, float(reward), terminated, truncated, info

    def close(self) -> None:
        self._close_episode()
        super().close()

    # -------------------------------------------------------------------- the episode
    @property
    def trajectory(self):
        """The current (or last) episode's body path as :class:`hector.Trajectory` (one row
        per body-pose sample, as the run's trajectory.csv); None before the first reset."""
        from orchestrator.api import Trajectory

        if self._episode is None:
            return None
        rows = np.array(self._episode.metrics.trajectory, dtype=float).reshape(-1, 4)
        return Trajectory(rows[:, 0] / 1e9, rows[:, 1], rows[:, 2], rows[:, 3])

    @property
    def world(self):
        """The current (or last) episode's :class:`components.world.World` (with
        ``random_layout``, the layout drawn at its reset); the scenario's before the first."""
        return self._episode_wiring().scenario.world

    @property
    def episode_folder(self) -> Path | None:
        """The current (or last) episode's run folder (with ``record_dir``), else None."""
        return None if self._episode is None else self._episode.folder

    def _close_episode(self) -> None:
        if self._episode is not None:
            self._episode.close()

    # -------------------------------------------------------------------- observations
    def _observe(self, handed: Handed) -> dict[str, Any]:
        wiring, inputs = self._episode_wiring(), handed.inputs
        observation: dict[str, Any] = {}
        for key, input_name in wiring.observed.items():
            value = np.array(inputs[input_name])  # the caller's own copy
            if key == "image" and self.image_shape is not None:
                value = _downsample(value, self.image_shape)
            if value.dtype == np.bool_:
                value = int(value) if value.ndim == 0 else value.astype(np.int8)
            observation[key] = value
        observation["goal"] = goal_vector(wiring.scenario.world, inputs[wiring.goal_input])
        return observation

    def _episode_wiring(self) -> Wiring:
        return self._episode.wiring if self._episode is not None else self._wiring

    def _info(self, handed: Handed, observation: dict) -> dict[str, Any]:
        return {"t_s": handed.t_ns / 1e9, "goal_distance_m": float(observation["goal"][1])}

    def _observation_space(self, wiring: Wiring) -> spaces.Dict:
        ports = {
            v.name: v for v in wiring.plan.descriptions[wiring.slot].variables
        }  # the slot's inputs
        entries: dict[str, spaces.Space] = {}
        for key, input_name in wiring.observed.items():
            variable = ports[input_name]
            if key == "image" and self.image_shape is not None:
                variable = replace(variable, shape=self.image_shape)
            entries[key] = _space(variable, nonnegative=key in NAMED_OBSERVATIONS)
        entries["goal"] = spaces.Box(
            np.array([-math.pi, 0.0]), np.array([math.pi, np.inf]), dtype=np.float64
        )
        return spaces.Dict(entries)


def goal_vector(world, body_pose: np.ndarray) -> np.ndarray:
    """``[direction rad, distance m]`` of the goal from the body: the direction relative to
    the heading (+ = left, in (-pi, pi]; the vision block's alpha), the distance as the run
    metrics measure it."""
    x, y = float(body_pose[0]), float(body_pose[1])
    return np.array([goal_direction(body_pose, world.goal.position), world.goal_distance((x, y))])


def _end_info(end: EpisodeEnd) -> dict[str, Any]:
    summary = end.summary
    return {
        "outcome": end.result.outcome,
        "reason": end.result.reason,
        "path_length_m": summary.get("path_length_m"),
        "clearance_m": summary.get("min_camera_clearance_m"),
        "collided_with": summary.get("collided_with"),
    }


def _action_space(variable: Variable, low, high) -> spaces.Box:
    shape = variable.shape
    if low is None and high is None and shape == (2,):
        low, high = COMMAND_LOW, COMMAND_HIGH
    if low is None or high is None:
        raise ValueError(
            f"give action_low and action_high for the action {variable.name} "
            f"({variable.type_signature()})"
        )
    low = np.broadcast_to(np.asarray(low, dtype=np.float64), shape).copy()
    high = np.broadcast_to(np.asarray(high, dtype=np.float64), shape).copy()
    if not np.all(low <= high):
        raise ValueError(f"action_low must be <= action_high, got {low} and {high}")
    return spaces.Box(low, high, shape, dtype=np.float64)


def _space(variable: Variable, nonnegative: bool) -> spaces.Space:
    """The observation space of one port as the environment gives it."""
    dtype = np.dtype(variable.dtype)
    if dtype == np.bool_:
        return spaces.Discrete(2) if not variable.shape else spaces.MultiBinary(variable.shape)
    if dtype.kind in "iu":
        info = np.iinfo(dtype)
        return spaces.Box(info.min, info.max, variable.shape, dtype=dtype)
    low = 0.0 if nonnegative else -np.inf
    return spaces.Box(low, np.inf, variable.shape, dtype=dtype)


def _downsample(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``image`` area-averaged to ``shape`` (rows, columns)."""
    import cv2

    return cv2.resize(image, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
