"""Steps per second and reset time of every MiniTouch task, single process (camera on, but for the *State ids).

    python benchmarks/env_throughput.py [--steps 2000] [--resets 200] [--repeats 3] [--env-kwargs '{"ik_every": 1}']

Random actions (seeded); an episode that ends is reset. ``steps/s`` counts only ``env.step`` time, ``reset ms``
is the mean over ``--resets`` back-to-back resets plus the resets of the rollout. Each env is measured
``--repeats`` times in a fresh process state (a new env, so random shapes are created anew); the table gives the
median of the repeats and, in brackets, the lowest and highest: shared 2-core machines vary by tens of percent
from run to run. Prints a Markdown table; for v2 it also gives the mean physics steps per action (its arm settles at
each action, :class:`minitouch_envs.settling_robot.SettlingPanda`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import gymnasium as gym
import numpy as np

import minitouch_envs

TASK_IDS = ["MiniTouch/Playing-v2", "MiniTouch/Pushing-v2", "MiniTouch/Opening-v2", "MiniTouch/Picking-v2"]


def measure(env_id: str, steps: int, resets: int, seed: int = 0, env_kwargs: dict | None = None) -> dict[str, float]:
    """:return: steps/s, mean and 95th-percentile reset time (ms) and physics steps per action of one env."""
    env = gym.make(env_id, **(env_kwargs or {}))
    env.action_space.seed(seed)
    env.reset(seed=seed)
    robot = env.unwrapped.robot
    reset_times, step_time, physics_steps = [], 0.0, 0
    for _ in range(steps):
        action = env.action_space.sample()
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        step_time += time.perf_counter() - start
        physics_steps += getattr(robot, "settle_steps", 24)
        if terminated or truncated:
            start = time.perf_counter()
            env.reset()
            reset_times.append(time.perf_counter() - start)
    for _ in range(resets):
        start = time.perf_counter()
        env.reset()
        reset_times.append(time.perf_counter() - start)
    env.close()
    reset_ms = 1000 * np.array(reset_times)
    return {
        "steps_per_s": steps / step_time,
        "reset_ms": reset_ms.mean(),
        "reset_p95_ms": np.percentile(reset_ms, 95),
        "physics_steps": physics_steps / steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--resets", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--env", nargs="*", default=TASK_IDS, choices=minitouch_envs.ENV_IDS)
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON keyword arguments of gym.make")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    print(
        f"{args.steps} random-action steps and {args.resets} extra resets per env, 84 x 84 camera on; "
        f"median [min-max] of {args.repeats} repeats; gym.make keyword arguments: {args.env_kwargs}\n"
    )
    print("| env | steps/s | reset ms (mean) | reset ms (p95) | physics steps / action |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for env_id in args.env:
        runs = [measure(env_id, args.steps, args.resets, repeat, args.env_kwargs) for repeat in range(args.repeats)]
        cells = []
        for key, digits in (("steps_per_s", 0), ("reset_ms", 2), ("reset_p95_ms", 2), ("physics_steps", 1)):
            values = np.array([run[key] for run in runs])
            cells.append(f"{np.median(values):.{digits}f} [{values.min():.{digits}f}-{values.max():.{digits}f}]")
        print(f"| {env_id} | {' | '.join(cells)} |")


if __name__ == "__main__":
    main()
