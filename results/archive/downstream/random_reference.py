"""The random-policy reference of the downstream comparison: how often uniform random actions succeed by chance.

    python results/archive/downstream/random_reference.py --episodes 300 \
        --out results/archive/downstream/random_reference_v1.csv
    python results/archive/downstream/random_reference.py --episodes 300 \
        --tasks MiniTouch/{Pushing,Opening,Picking}-v0 \
        --out results/archive/downstream/random_reference.csv      # the reference of the runs on v0

For each task, ``--episodes`` episodes of ``gym.make(env_id)`` (200 steps, ending early on success or when the
object leaves the bounding box) with actions drawn uniformly from the action space, env and action space seeded
from ``--seed``. Writes one row per episode (task, episode, success, steps) and prints, per task, the success
rate with its 95% Wilson interval and the median steps of the successful episodes. This is the "exploration
success" a policy that learns nothing would reach (issue 15: a cube 10-20 cm from a 7 cm target is sometimes
pushed there by chance).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import gymnasium as gym
import numpy as np

import minitouch_envs  # noqa: F401  (registers the envs)
from sb3_toc.lab.report import wilson_interval

TASKS = ("MiniTouch/Pushing-v1", "MiniTouch/Opening-v1", "MiniTouch/Picking-v1")


def random_episodes(env_id: str, episodes: int, seed: int) -> list[dict[str, object]]:
    """:return: one row per episode of uniform random actions on ``env_id``"""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    rows = []
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        steps, success, done = 0, False, False
        while not done:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            steps += 1
            success = success or bool(info["is_success"])
            done = terminated or truncated
        rows.append({"task": env_id, "episode": episode, "success": int(success), "steps": steps})
    env.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/archive/downstream/random_reference_v1.csv"))
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    rows = []
    print("| task | episodes | success rate [95% Wilson] | median steps of successes |")
    print("| --- | ---: | ---: | ---: |")
    for env_id in args.tasks:
        task_rows = random_episodes(env_id, args.episodes, args.seed)
        rows += task_rows
        wins = [row["steps"] for row in task_rows if row["success"]]
        low, high = wilson_interval(len(wins), len(task_rows))
        median = f"{np.median(wins):.0f}" if wins else "-"
        rate = len(wins) / len(task_rows)
        print(f"| {env_id} | {len(task_rows)} | {rate:.3f} [{low:.3f}, {high:.3f}] | {median} |", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=["task", "episode", "success", "steps"])
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
