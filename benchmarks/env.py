"""Speed of the Gymnasium environment (hector.env) against the in-process closed loop.

On ``scenarios/single_cylinder.yaml`` (seed 0, the first ``SIM_SECONDS`` of simulated time,
before the robot reaches the cylinder), nothing recorded in either:

* the closed loop: :class:`InProcessOrchestrator` with the pipeline, as ``hector run
  --in-process`` steps it, with the run's metrics and stop rules; its camera frames per wall
  second over the stepping loop (start-up left out);
* one environment (``hector.env.make_env``, default observation: the nearness map and the
  goal, plus ``vision.command``) driven by the paper's own steering law
  (``hector.env.paper_policy``), so both walk the same path bit for bit (checked); its steps
  (= camera frames) per wall second over the steps (``reset`` left out);
* two environments in a ``gymnasium.vector.AsyncVectorEnv`` (a process each, started with
  spawn: this process has rendered), the policy the same: environment steps per wall second,
  both together.

After an untimed warm-up run of each, the closed loop and the single environment run
``PAIRS`` times back to back, in alternating order (the VM's speed drifts by up to 2 x within
minutes), and their figures are medians; ``env_over_closed_loop`` is
the median of the pairs' own ratios.

    python benchmarks/env.py     # last lines: RESULT env_steps_per_s (one environment),
        RESULT env_steps_per_s_vector2 (two in a vector), RESULT env_over_closed_loop
"""

from __future__ import annotations

import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

from hector.env import make_env, paper_policy  # noqa: E402
from orchestrator.engine.in_process import InProcessOrchestrator  # noqa: E402
from orchestrator.metrics import RunMetrics  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.scenario.graph import check  # noqa: E402

SCENARIO = ROOT / "scenarios" / "single_cylinder.yaml"
SIM_SECONDS = 12.0
PAIRS = 4
#: simulated seconds of the untimed warm-up run of each kind (imports, caches, GL driver)
WARM_UP_SECONDS = 2.0
VECTOR_STEPS = 120
FRAME_S = 0.05


def closed_loop_frames_per_s(seconds: float = SIM_SECONDS) -> tuple[float, np.ndarray]:
    """The in-process closed loop's camera frames per wall second; its body path (x, y)."""
    scenario = load_scenario(SCENARIO, [f"stop_time={seconds}"], 0)
    plan = check(scenario)
    metrics = RunMetrics(scenario)
    folder = Path(tempfile.mkdtemp(prefix="hector-bench-env-"))
    engine = InProcessOrchestrator(plan, folder, observers=[metrics.observe], record=False)
    try:
        engine.start()
        started = time.perf_counter()
        engine.run_loop(lambda t_ns: metrics.verdict(engine.latest))
        wall = time.perf_counter() - started
    finally:
        engine.shutdown()
        shutil.rmtree(folder, ignore_errors=True)
    path = np.array([(x, y) for _, x, y, _ in metrics.trajectory])
    return seconds / FRAME_S / wall, path


def env_steps_per_s(seconds: float = SIM_SECONDS) -> tuple[float, np.ndarray]:
    """One environment's steps per wall second under the paper's policy; its body path."""
    env = make_env(SCENARIO, set={"stop_time": seconds}, signals=["vision.command"])
    try:
        observation, _ = env.reset(seed=0)
        steps, done = 0, False
        started = time.perf_counter()
        while not done:
            observation, _, terminated, truncated, _ = env.step(paper_policy(observation))
            steps += 1
            done = terminated or truncated
        wall = time.perf_counter() - started
        return steps / wall, env.trajectory.xy
    finally:
        env.close()


def _make_vector_member():
    return make_env(SCENARIO, set={"stop_time": SIM_SECONDS}, signals=["vision.command"])


def vector_steps_per_s(count: int = 2) -> float:
    """Environment steps per wall second of ``count`` environments in an AsyncVectorEnv."""
    vector = gymnasium.vector.AsyncVectorEnv([_make_vector_member] * count, context="spawn")
    try:
        observation, _ = vector.reset(seed=list(range(count)))
        started = time.perf_counter()
        for _ in range(VECTOR_STEPS):
            observation, *_ = vector.step(observation["vision.command"])
        wall = time.perf_counter() - started
    finally:
        vector.close()
    return count * VECTOR_STEPS / wall


def main() -> None:
    closed_loop_frames_per_s(WARM_UP_SECONDS)
    env_steps_per_s(WARM_UP_SECONDS)
    pairs = []
    for index in range(PAIRS):
        order = ("loop", "env") if index % 2 == 0 else ("env", "loop")
        figures = {}
        for kind in order:
            figures[kind] = closed_loop_frames_per_s() if kind == "loop" else env_steps_per_s()
        (loop, loop_path), (env, env_path) = figures["loop"], figures["env"]
        same = loop_path.shape == env_path.shape and np.array_equal(loop_path, env_path)
        print(
            f"pair {index + 1} ({' then '.join(order)}): closed loop {loop:.1f} frames/s, "
            f"environment {env:.1f} steps/s, ratio {env / loop:.3f}; same path: {same}"
        )
        if not same:
            raise SystemExit("the environment under the paper's policy walked another path")
        pairs.append((loop, env))
    loop = statistics.median(p[0] for p in pairs)
    env = statistics.median(p[1] for p in pairs)
    ratio = statistics.median(e / lp for lp, e in pairs)
    vector = vector_steps_per_s(2)
    print(
        f"{SIM_SECONDS:g} s simulated ({SIM_SECONDS / FRAME_S:.0f} frames), medians of "
        f"{PAIRS} pairs: closed loop {loop:.1f} frames/s ({loop * FRAME_S:.2f} x real time), "
        f"environment {env:.1f} steps/s; two environments in an AsyncVectorEnv: {vector:.1f} "
        f"steps/s together ({VECTOR_STEPS} steps each)"
    )
    print(f"RESULT env_steps_per_s={env:.1f}")
    print(f"RESULT env_steps_per_s_vector2={vector:.1f}")
    print(f"RESULT env_over_closed_loop={ratio:.3f}")


if __name__ == "__main__":
    main()
