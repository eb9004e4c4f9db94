"""
Does the hand hold still when the policy asks it to? Per MiniTouch task, ``--episodes`` episodes (seeded) of
all-zero actions (no move, fingers unchanged) and, for comparison, of uniform random actions; printed and written
per task and policy:

- ``drift_50_cm``, ``drift_200_cm``: the mean distance (cm) between the hand (``info["ee_position"]``) at the
  reset and after 50 steps / at the episode's end (an episode that ends early counts its last step);
- ``step_drift_mm``: under zero actions, the mean distance (mm) the hand moves per step; with a controller that holds
  a zero action, 0;
- ``object_moved``: the share of episodes whose object moved more than 2 mm in the table plane (tasks with an
  ``object_position``);
- ``success``: the share of episodes that succeeded.

On the ``-v0`` ids the arm is driven by inverse kinematics towards the hand's measured position plus the action's
offset (``controller="measured"``, ``minitouch_envs.robot.Panda.apply_action``); a zero action therefore re-aims at
wherever the hand is, and any error of the solution (the null-space pull towards the rest pose, which
``Panda.calibrate`` puts at the task's centre) or of the tracking adds up from step to step. The ``-v1`` ids move
the last target instead (``controller="target"``), so a zero action holds it.

    python results/archive/hand_drift.py --episodes 20 --out results/archive/hand_drift.csv
"""

from __future__ import annotations

import argparse
import csv

import gymnasium as gym
import numpy as np

import minitouch_envs  # registers the ids
from sb3_toc.lab import EpisodeMetrics

TASKS = tuple(
    f"MiniTouch/{task}-{version}"
    for version in minitouch_envs.VERSIONS
    for task in ("Playing", "Pushing", "Opening", "Picking")
)
COLUMNS = ("task", "policy", "episodes", "drift_50_cm", "drift_200_cm", "step_drift_mm", "object_moved", "success")


def run(task: str, policy: str, episodes: int, seed: int) -> dict[str, object]:
    """:return: the figures of the module docstring for one task and policy (``"zero"`` or ``"random"``)"""
    env = gym.make(task)
    env.action_space.seed(seed)
    drift_50, drift_end, per_step, moved, successes = [], [], [], [], []
    try:
        for episode in range(episodes):
            _, info = env.reset(seed=seed + episode)
            start_hand = np.asarray(info["ee_position"], dtype=np.float64)
            start_object = info.get("object_position")
            previous, done, metrics = start_hand, False, EpisodeMetrics()  # metrics: its steps and success
            while not done:
                if policy == "zero":
                    action = np.zeros(env.action_space.shape, dtype=np.float32)
                else:
                    action = env.action_space.sample()
                _, _, terminated, truncated, info = env.step(action)
                metrics.add(info)
                hand = np.asarray(info["ee_position"], dtype=np.float64)
                per_step.append(float(np.linalg.norm(hand - previous)))
                previous = hand
                if metrics.steps == 50:
                    drift_50.append(float(np.linalg.norm(hand - start_hand)))
                done = terminated or truncated
            if metrics.steps < 50:
                drift_50.append(float(np.linalg.norm(hand - start_hand)))
            drift_end.append(float(np.linalg.norm(hand - start_hand)))
            successes.append(bool(metrics.summary()["success"]))
            if start_object is not None and info.get("object_position") is not None:
                shift = np.asarray(info["object_position"])[:2] - np.asarray(start_object)[:2]
                moved.append(bool(np.linalg.norm(shift) > 0.002))
    finally:
        env.close()
    return {
        "task": task,
        "policy": policy,
        "episodes": episodes,
        "drift_50_cm": 100 * float(np.mean(drift_50)),
        "drift_200_cm": 100 * float(np.mean(drift_end)),
        "step_drift_mm": 1000 * float(np.mean(per_step)) if policy == "zero" else float("nan"),
        "object_moved": float(np.mean(moved)) if moved else float("nan"),
        "success": float(np.mean(successes)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=3_000_000, help="seed of the first episode")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--out", default=None, help="CSV file to write")
    args = parser.parse_args()
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be a positive integer, got {args.episodes}")
    rows = [run(task, policy, args.episodes, args.seed) for task in args.tasks for policy in ("zero", "random")]
    print("| " + " | ".join(COLUMNS) + " |")
    print("| --- | --- |" + " ---: |" * (len(COLUMNS) - 2))
    for row in rows:
        cells = [f"{row[key]:.3g}" if isinstance(row[key], float) else str(row[key]) for key in COLUMNS]
        print("| " + " | ".join(cells) + " |")
    if args.out is not None:
        with open(args.out, "w", newline="") as file:
            writer = csv.DictWriter(file, COLUMNS)
            writer.writeheader()
            writer.writerows(
                {key: f"{value:.4f}" if isinstance(value, float) else value for key, value in row.items()}
                for row in rows
            )
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
