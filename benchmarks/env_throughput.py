"""Steps per second and reset time of every MiniTouch task, single process, camera on.

    python benchmarks/env_throughput.py [--steps 2000] [--resets 200] [--repeats 3]

Random actions (seeded); an episode that ends is reset. ``steps/s`` counts only ``env.step`` time, ``reset ms``
is the mean over ``--resets`` back-to-back resets plus the resets of the rollout. Each env is measured
``--repeats`` times in a fresh process state (a new env, so random shapes are created anew); the table gives the
median of the repeats and, in brackets, the lowest and highest: shared 2-core machines vary by tens of percent
from run to run. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import minitouch_envs

TASK_IDS = ["MiniTouch/Playing-v1", "MiniTouch/Pushing-v1", "MiniTouch/Opening-v1", "MiniTouch/Picking-v1"]


def measure(env_id: str, steps: int, resets: int, seed: int = 0) -> dict[str, float]:
    """:return: steps/s, mean and 95th-percentile reset time (ms) of one env."""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    reset_times, step_time = [], 0.0
    for _ in range(steps):
        action = env.action_space.sample()
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        step_time += time.perf_counter() - start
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
    return {"steps_per_s": steps / step_time, "reset_ms": reset_ms.mean(), "reset_p95_ms": np.percentile(reset_ms, 95)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--resets", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--env", nargs="*", default=TASK_IDS, choices=minitouch_envs.ENV_IDS)
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    print(
        f"{args.steps} random-action steps and {args.resets} extra resets per env, 84 x 84 camera on; "
        f"median [min-max] of {args.repeats} repeats\n"
    )
    print("| env | steps/s | reset ms (mean) | reset ms (p95) |")
    print("| --- | ---: | ---: | ---: |")
    for env_id in args.env:
        runs = [measure(env_id, args.steps, args.resets, seed=repeat) for repeat in range(args.repeats)]
        cells = []
        for key, digits in (("steps_per_s", 0), ("reset_ms", 2), ("reset_p95_ms", 2)):
            values = np.array([run[key] for run in runs])
            cells.append(f"{np.median(values):.{digits}f} [{values.min():.{digits}f}-{values.max():.{digits}f}]")
        print(f"| {env_id} | {' | '.join(cells)} |")


if __name__ == "__main__":
    main()
