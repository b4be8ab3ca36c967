"""hector.env: the closed loop as a Gymnasium environment (orchestrator/learning).

Real parts throughout: the DART walker, the OpenGL renderer (llvmpipe), the EMD vision block
and Walknet in one process; episodes of a few simulated seconds.
"""

from __future__ import annotations

import json
import math
import threading
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hector
from hector.env import make_env, paper_policy
from orchestrator.learning.env import Reward
from orchestrator.learning.wiring import wire_agent

SINGLE = "scenarios/single_cylinder.yaml"
CLUTTERED = "scenarios/cluttered.yaml"
SECONDS = 3.0


def drive(env, policy, seed=0, steps=None):
    """Observations, rewards and the final info of one episode (or ``steps`` steps)."""
    observation, info = env.reset(seed=seed)
    observations, rewards, done, count = [observation], [], False, 0
    while not done and (steps is None or count < steps):
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        observations.append(observation)
        rewards.append(reward)
        done = terminated or truncated
        count += 1
    return observations, rewards, info, (terminated, truncated)


@pytest.fixture(scope="module")
def paper_episode():
    """The paper's steering law through the environment, SECONDS s, seed 0."""
    env = make_env(SINGLE, set={"stop_time": SECONDS}, signals=["vision.command"])
    try:
        observations, rewards, info, ends = drive(env, paper_policy)
        yield env.trajectory, observations, rewards, info, ends
    finally:
        env.close()


def test_the_papers_policy_walks_the_path_of_hector_run(paper_episode):
    trajectory, _, _, info, (terminated, truncated) = paper_episode
    with hector.run(SINGLE, seed=0, set={"stop_time": SECONDS}) as result:
        t, pose = result.signals("dynamics.body_pose")
        summary = result.summary
    assert len(trajectory) == len(t) == 301
    assert np.array_equal(trajectory.t_s, t)
    assert np.array_equal(trajectory.x_m, pose[:, 0])  # bit for bit
    assert np.array_equal(trajectory.y_m, pose[:, 1])
    assert info["outcome"] == summary["outcome"] == "time_limit"
    assert info["path_length_m"] == summary["path_length_m"]
    assert (terminated, truncated) == (False, True)  # stop_time truncates


def test_steps_are_camera_frames_with_the_goal_and_progress_reward(paper_episode):
    _, observations, rewards, info, _ = paper_episode
    assert len(observations) == 60  # 3 s / 50 ms: frames 0, 0.05, ..., 2.95
    assert info["t_s"] == pytest.approx(2.95)
    first = observations[0]
    assert first["nearness"].shape == (116, 116) and first["nearness"].dtype == np.float32
    direction, distance = first["goal"]
    assert distance == pytest.approx(10.0, abs=0.01) and abs(direction) < 0.01  # G ahead
    gained = observations[0]["goal"][1] - observations[-1]["goal"][1]
    assert 0.4 < gained < 0.7  # 0.2 m/s for ~3 s, the gait starting
    # reward = progress - 0.001 per step, summed: the distance gained less the steps' cost
    assert sum(rewards) == pytest.approx(gained - 0.001 * len(rewards), abs=1e-9)
    assert all(np.array_equal(o["vision.command"], [0.2, 0.0]) for o in observations[1:])


def test_check_env_passes():
    env = make_env(SINGLE, set={"stop_time": 1.0})
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env, skip_render_check=True)
        # the only remarks: unbounded nearness and goal distance
        assert {"infinity" in str(w.message) for w in caught} <= {True}
    finally:
        env.close()


def test_the_same_seed_and_actions_give_the_same_observations():
    env = make_env(SINGLE, set={"stop_time": 1.0}, observation=("nearness", "image"))
    try:
        runs = []
        for _ in range(2):
            env.action_space.seed(7)
            actions = iter([env.action_space.sample() for _ in range(12)])
            observations, *_ = drive(env, lambda o, a=actions: next(a), seed=5, steps=12)
            runs.append(observations)
        other, *_ = drive(env, lambda o: np.array([0.2, 0.0]), seed=5, steps=12)
    finally:
        env.close()
    for a, b in zip(*runs, strict=True):
        assert a.keys() == b.keys()
        assert all(np.array_equal(a[k], b[k]) for k in a)  # bit for bit
    assert not np.array_equal(runs[0][-1]["nearness"], other[-1]["nearness"])  # actions matter


def test_random_worlds_draw_a_layout_per_seed():
    env = make_env(CLUTTERED, set={"stop_time": 0.2}, random_layout=True)
    layouts = []
    try:
        for seed in (0, 1, 0):
            env.reset(seed=seed)
            world = env.world
            layouts.append(tuple((c.center, c.radius) for c in world.cylinders))
        env.reset(seed=0, options={"layout_seed": 1})  # the scenario's own layout
        fixed = tuple((c.center, c.radius) for c in env.world.cylinders)
    finally:
        env.close()
    assert len(layouts[0]) == 30
    assert layouts[0] == layouts[2] and layouts[0] != layouts[1]
    base = hector.load_scenario(CLUTTERED).world
    assert fixed == tuple((c.center, c.radius) for c in base.cylinders)


def test_registered_ids_make_environments():
    for env_id in ("hector/SingleCylinder-v0", "hector/Cluttered-v0", "hector/RandomWorlds-v0"):
        assert env_id in gymnasium.registry
    env = gymnasium.make("hector/SingleCylinder-v0", set={"stop_time": 0.2})
    try:
        observation, info = env.reset(seed=0)
        assert set(observation) == {"nearness", "goal"} and info["t_s"] == 0.0
        assert env.unwrapped.random_layout is False
    finally:
        env.close()
    assert gymnasium.spec("hector/RandomWorlds-v0").kwargs == {"env_id": "hector/RandomWorlds-v0"}


def test_a_vector_of_two_matches_single_environments():
    make = [lambda: make_env(SINGLE, set={"stop_time": 0.5})] * 2
    vector = gymnasium.vector.AsyncVectorEnv(make, context="spawn")
    try:
        observation, _ = vector.reset(seed=[0, 1])
        for _ in range(4):
            observation, reward, *_ = vector.step(np.tile([0.2, 0.05], (2, 1)))
    finally:
        vector.close()
    assert observation["nearness"].shape == (2, 116, 116)
    env = make_env(SINGLE, set={"stop_time": 0.5})
    try:
        for index, seed in enumerate((0, 1)):
            single, *_ = drive(env, lambda o: np.array([0.2, 0.05]), seed=seed, steps=4)
            assert np.array_equal(single[-1]["nearness"], observation["nearness"][index])
    finally:
        env.close()


def test_named_observations_and_signals():
    env = make_env(
        SINGLE,
        set={"stop_time": 0.2},
        observation=("nearness", "true_nearness", "image"),
        image_shape=(50, 40),
        signals=["vision.can", "dynamics.camera_pose", "dynamics.foot_contacts"],
    )
    try:
        observation, _ = env.reset(seed=0)
        assert env.observation_space.contains(observation)
    finally:
        env.close()
    assert observation["image"].shape == (50, 40) and observation["image"].dtype == np.uint16
    assert observation["vision.can"].shape == ()
    assert observation["dynamics.foot_contacts"].dtype == np.int8  # booleans as 0/1
    # true nearness = 154 (counts)^2 m / d: the cylinder's surface straight ahead of the camera
    camera_x = observation["dynamics.camera_pose"][0]
    ahead = observation["true_nearness"][56:60, 56:60]
    assert float(np.median(ahead)) == pytest.approx(154.0 / (-1.0 - camera_x), rel=0.03)


def test_a_collision_terminates_with_its_penalty():
    # walk straight at the cylinder: the camera comes within 1.5 m of its centre at ~x = -2.1
    env = make_env(SINGLE, set={"stop_time": 25.0}, reward=Reward(collision=5.0))
    try:
        _, rewards, info, (terminated, truncated) = drive(env, lambda o: np.array([0.2, 0.0]))
    finally:
        env.close()
    assert (terminated, truncated) == (True, False)
    assert info["outcome"] == "collision" and info["collided_with"] == "cylinder"
    assert rewards[-1] < -4.9  # progress of one frame less the penalty


def test_recorded_episodes_are_run_folders(tmp_path):
    env = make_env(SINGLE, set={"stop_time": 0.5}, record_dir=tmp_path)
    try:
        drive(env, lambda o: np.array([0.1, 0.0]))
        first = env.episode_folder
        env.reset(seed=1)
        env.step([0.2, 0.0])
        second = env.episode_folder
    finally:
        env.close()  # ends the second episode early
    assert not env._episode.engine.hosts  # every block terminated (the GL context released)
    assert (first.name, second.name) == ("001", "002")
    assert json.loads((first / "summary.json").read_text())["outcome"] == "time_limit"
    assert json.loads((second / "summary.json").read_text())["outcome"] == "truncated"
    with hector.load_run(first) as run:
        assert run.outcome == "time_limit"
        t, commands = run.signals("agent.command")  # the agent's actions, recorded
    assert len(t) == 10 and np.array_equal(commands[1:], np.tile([0.1, 0.0], (9, 1)))
    assert not [t for t in threading.enumerate() if "hector" in t.name]


def test_bad_input_is_one_line_each():
    with pytest.raises(hector.ProblemsError) as error:
        make_env(SINGLE, observation=("nearnes",), signals=["vision.cam"], action_target="x.y")
    fields = [problem.field for problem in error.value.problems]
    assert fields == ["action_target", "observation", "signals"]
    assert "'x.y' is no input of a block" in str(error.value)
    assert "unknown observation 'nearnes'" in str(error.value)
    assert "vision's outputs are vision.command" in str(error.value)
    env = make_env(SINGLE, set={"stop_time": 0.2})
    try:
        with pytest.raises(RuntimeError, match="call reset"):
            env.step([0.2, 0.0])
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"shape \(2,\)"):
            env.step([0.2])
    finally:
        env.close()
    with pytest.raises(hector.ProblemsError, match="no random_cylinders"):
        make_env(SINGLE, random_layout=True)


def test_an_action_outside_the_bounds_is_clipped():
    env = make_env(SINGLE, set={"stop_time": 0.5}, signals=["walknet.swing"])
    try:
        env.reset(seed=0)
        for _ in range(3):
            env.step([5.0, -9.0])
        assert np.array_equal(env.unwrapped._episode.link.action, [0.2, -0.4])
    finally:
        env.close()
    assert math.isclose(env.action_space.high[1], 0.4)


def test_wiring_replaces_only_the_steering_connection():
    base = hector.load_scenario(SINGLE)
    wiring = wire_agent(base, ("nearness",), (), "walknet.command", "token")
    connections = {(str(c.source), str(c.target)): c.delay_ns for c in wiring.scenario.connections}
    assert ("vision.command", "walknet.command") not in connections
    assert connections[("agent.command", "walknet.command")] == 50_000_000
    assert connections[("vision.nearness", "agent.vision__nearness")] == 0
    kept = {(str(c.source), str(c.target)) for c in base.connections} - {
        ("vision.command", "walknet.command")
    }
    assert kept <= set(connections)
    assert wiring.period_ns == 50_000_000 and wiring.action.shape == (2,)


# gymnasium reports the worker's error as warnings before it raises it: that error is the test's
@pytest.mark.filterwarnings(
    "ignore:.*(Received the following error|Traceback|Raising the last):UserWarning"
)
def test_a_fork_after_an_episode_is_refused_in_one_line(paper_episode):
    # this process has rendered (paper_episode): a forked child's GL context would hang
    vector = gymnasium.vector.AsyncVectorEnv(
        [lambda: make_env(SINGLE, set={"stop_time": 0.2})], context="fork"
    )
    try:
        with pytest.raises(RuntimeError, match="context='spawn'"):
            vector.reset(seed=0)
    finally:
        vector.close(terminate=True)


def test_a_scenario_with_a_block_of_ones_own_serves_as_an_environment():
    # the guide's centring block in the vision slot: its command is an observed signal, and
    # driving with it walks the path of hector run for that scenario
    scenario = "examples/centring/single_cylinder.yaml"
    env = make_env(scenario, observation=(), signals=["vision.command"], set={"stop_time": 1.0})
    try:
        observations, *_ = drive(env, lambda o: o["vision.command"], seed=2)
        trajectory = env.trajectory
    finally:
        env.close()
    assert set(observations[0]) == {"vision.command", "goal"}
    with hector.run(scenario, seed=2, set={"stop_time": 1.0}) as result:
        _, pose = result.signals("dynamics.body_pose")
    assert np.array_equal(trajectory.xy, pose[:, :2])


def test_a_loop_without_delay_pauses_inside_the_tick(tmp_path):
    # the command at t drives Walknet at t: the pause falls between the vision block's and
    # Walknet's steps of one tick, and the paper's policy still walks hector run's path
    undelayed = tmp_path / "undelayed.yaml"
    text = Path(SINGLE).read_text().replace("walknet.command, delay: 0.05}", "walknet.command}")
    undelayed.write_text(text.replace("../docs/", "../../docs/"))
    env = make_env(undelayed, set={"stop_time": 1.0}, signals=["vision.command"])
    try:
        observations, *_ = drive(env, paper_policy)
        trajectory = env.trajectory
    finally:
        env.close()
    with hector.run(undelayed, set={"stop_time": 1.0}) as result:
        _, pose = result.signals("dynamics.body_pose")
    # frames 0 .. 0.95, and at the end the last frame's observation again (its tick ran)
    assert len(observations) == 21 and observations[-1]["goal"][1] == observations[-2]["goal"][1]
    assert np.array_equal(trajectory.xy, pose[:, :2])
