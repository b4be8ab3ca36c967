"""Learn a steering law on the EMD nearness map with the cross-entropy method (numpy only), then
compare it with the paper's controller on the same seeds (docs/learning.md).

The policy is linear in four numbers, a Braitenberg vehicle with a goal: the elevation-mean
nearness map is pooled into four azimuth sectors (far left, left, right, far right) and
log-compressed; the features are the far-left less the far-right sector, the left less the
right one, the goal's direction [rad] and a constant. It walks at the paper's 0.2 m/s and
turns at ``clip(theta . features, +-0.4)`` rad/s (+ = left). The cross-entropy method samples ``--population`` parameter vectors around a mean,
runs one training episode each (``--episode-time`` s of ``hector/SingleCylinder-v0``, the
iteration's seed, the same for every candidate), and moves the mean and spread to the best
``--elite``. Training seeds (1000 + iteration) are not evaluation seeds (0 .. ``--seeds`` - 1).

    python examples/learn_steering.py --out runs/learned       # 12.5 min on 2 cores
    python examples/learn_steering.py --iterations 1 --population 2 --episode-time 1 \\
        --seeds 1 --eval-time 1 --out /tmp/learned            # seconds: the pipeline only

Writes ``policy.json`` (the mean parameters, the training curve) and ``comparison.md`` (one
row per seed and policy: outcome, path length, clearance) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium
import numpy as np

import hector  # noqa: F401  (registers hector/SingleCylinder-v0)
from hector.env import paper_policy

#: turn-rate limit [rad/s] and walking speed [m/s] of the learned policy (the paper's)
MAX_TURN, SPEED = 0.4, 0.2
SECTORS = 4


def features(observation: dict) -> np.ndarray:
    """From the elevation-mean nearness in four azimuth sectors (column 0 = left), log1p:
    far left less far right, left less right; the goal's direction [rad] (+ = left); 1."""
    profile = observation["nearness"].mean(axis=0)
    far_left, left, right, far_right = np.log1p(
        [float(s.mean()) for s in np.array_split(profile, SECTORS)]
    )
    return np.array([far_left - far_right, left - right, observation["goal"][0], 1.0])


def linear_policy(theta: np.ndarray):
    def act(observation: dict) -> np.ndarray:
        turn = float(np.clip(theta @ features(observation), -MAX_TURN, MAX_TURN))
        return np.array([SPEED, turn])

    return act


def episode(env, policy, seed: int) -> dict:
    """One episode under ``policy``: its return and the end's info."""
    observation, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total += reward
        done = terminated or truncated
    return {"return": total, **info}


def train(args) -> tuple[np.ndarray, list[dict]]:
    """The cross-entropy method's mean parameters after ``args.iterations`` and its curve."""
    rng = np.random.default_rng(args.seed)
    size = 4
    mean, spread = np.zeros(size), np.full(size, args.spread)
    curve = []
    env = gymnasium.make(
        "hector/SingleCylinder-v0", set={"stop_time": args.episode_time}, signals=[]
    )
    try:
        for iteration in range(args.iterations):
            started = time.perf_counter()
            candidates = mean + spread * rng.standard_normal((args.population, size))
            seed = 1000 + iteration
            returns = np.array([episode(env, linear_policy(c), seed)["return"] for c in candidates])
            elite = candidates[np.argsort(returns)[::-1][: args.elite]]
            mean, spread = elite.mean(axis=0), elite.std(axis=0) + args.spread_floor
            curve.append(
                {
                    "iteration": iteration,
                    "seed": seed,
                    "best_return": float(returns.max()),
                    "mean_return": float(returns.mean()),
                    "wall_s": round(time.perf_counter() - started, 1),
                }
            )
            print(
                f"iteration {iteration}: best {returns.max():.3f}, mean {returns.mean():.3f} "
                f"({curve[-1]['wall_s']} s)",
                flush=True,
            )
    finally:
        env.close()
    return mean, curve


def compare(theta: np.ndarray, args) -> list[dict]:
    """Both policies on seeds 0 .. args.seeds - 1 of the whole scenario (or ``eval_time``)."""
    options = {"signals": ["vision.command"]}
    if args.eval_time:
        options["set"] = {"stop_time": args.eval_time}
    env = gymnasium.make("hector/SingleCylinder-v0", **options)
    rows = []
    try:
        for seed in range(args.seeds):
            for name, policy in (("paper", paper_policy), ("learned", linear_policy(theta))):
                info = episode(env, policy, seed)
                rows.append({"seed": seed, "policy": name, **info})
                print(
                    f"seed {seed} {name}: {info['outcome']} at {info['t_s']:.2f} s, path "
                    f"{info['path_length_m']:.2f} m, clearance {info['clearance_m']:.2f} m",
                    flush=True,
                )
    finally:
        env.close()
    return rows


def table(rows: list[dict]) -> str:
    lines = [
        "| seed | policy | outcome | t [s] | path [m] | clearance [m] | return |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['seed']} | {r['policy']} | {r['outcome']} | {r['t_s']:.2f} | "
            f"{r['path_length_m']:.2f} | {r['clearance_m']:.2f} | {r['return']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the results")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--elite", type=int, default=2)
    parser.add_argument("--spread", type=float, default=0.5, help="initial spread per number")
    parser.add_argument("--spread-floor", type=float, default=0.02)
    parser.add_argument("--episode-time", type=float, default=60.0, help="training episode [s]")
    parser.add_argument("--seeds", type=int, default=10, help="evaluation seeds 0 .. N-1")
    parser.add_argument("--eval-time", type=float, default=None, help="evaluation stop_time")
    parser.add_argument("--seed", type=int, default=0, help="the method's own generator")
    args = parser.parse_args(argv)
    args.elite = min(args.elite, args.population)
    args.out.mkdir(parents=True, exist_ok=True)
    theta, curve = train(args)
    (args.out / "policy.json").write_text(
        json.dumps({"theta": theta.tolist(), "curve": curve, "arguments": vars(args)}, default=str)
        + "\n"
    )
    rows = compare(theta, args)
    (args.out / "comparison.md").write_text(table(rows))
    print(table(rows), end="")


if __name__ == "__main__":
    main()
