"""
Does touch mean the object? For each MiniTouch task with a cube or shape on the table, a random policy that
mostly pushes down (dz drawn from [-1, 0.2]) runs for ``--steps`` steps; per step we record whether the force
reading is non-zero, whether the robot touched the object and whether it touched the table (both in the reading's
window). Printed per task and touch window (1: the last physics step of the action, the default; 24: the whole
action, the earlier behaviour): steps reading force, of those the share with no object contact, table-contact
steps, and how well the hand's final height separates readings with and without force.

    python results/parity/touch_fidelity.py --steps 1000
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import minitouch_envs  # noqa: F401 - registers the ids


def measure(env_id: str, steps: int, window: int, seed: int) -> dict[str, float]:
    env = gym.make(env_id, touch_window=window)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    force, object_contact, table_contact, heights = [], [], [], []
    for _ in range(steps):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        action[2] = rng.uniform(-1.0, 0.2)
        _, _, terminated, truncated, info = env.step(action)
        force.append(bool(np.any(info["force_torque"] != 0)))
        object_contact.append(info["contact"])
        table_contact.append(info["table_contact"])
        heights.append(info["ee_position"][2])
        if terminated or truncated:
            env.reset()
    env.close()
    force, object_contact, table_contact = map(np.array, (force, object_contact, table_contact))
    heights = np.array(heights)
    without_object = force & ~object_contact
    return {
        "force_steps": int(force.sum()),
        "force_without_object": int(without_object.sum()),
        "table_contact_steps": int(table_contact.sum()),
        "object_contact_steps": int(object_contact.sum()),
        "lowest_hand_z_mm": float(heights.min() * 1000),
        "median_z_mm_force_without_object": float(np.median(heights[without_object]) * 1000)
        if without_object.any()
        else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--windows", type=int, nargs="+", default=[1, 24])
    parser.add_argument(
        "--envs", nargs="+", default=["MiniTouch/Playing-v0", "MiniTouch/Pushing-v0", "MiniTouch/Picking-v0"]
    )
    args = parser.parse_args()
    columns = [
        "force_steps",
        "force_without_object",
        "table_contact_steps",
        "object_contact_steps",
        "lowest_hand_z_mm",
        "median_z_mm_force_without_object",
    ]
    print("| env | touch window | " + " | ".join(columns) + " |")
    print("| --- | ---: | " + " | ".join("---:" for _ in columns) + " |")
    for env_id in args.envs:
        for window in args.windows:
            row = measure(env_id, args.steps, window, args.seed)
            cells = [f"{row[name]:.1f}" if isinstance(row[name], float) else str(row[name]) for name in columns]
            print(f"| {env_id} | {window} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
