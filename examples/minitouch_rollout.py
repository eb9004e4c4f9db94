"""Roll out a MiniTouch task and save what the agent sees.

    python examples/minitouch_rollout.py --env MiniTouch/Pushing-v3 --out runs/pushing_rollout.png

Writes a grid of the 84 x 84 grayscale observations (every ``--every``-th step) and prints, per step, whether
the robot touched the object and the largest finger force it read.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import minitouch_envs
from minitouch_envs.images import frame_grid, save_png
from minitouch_envs.scripted import controller_for


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/Pushing-v3", choices=minitouch_envs.ENV_IDS)
    parser.add_argument("--policy", default="scripted", choices=["scripted", "random"])
    parser.add_argument("--steps", type=int, default=48, help="largest number of steps (the episode may end first)")
    parser.add_argument("--every", type=int, default=2, help="keep every n-th observation in the picture")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/rollout.png", help="PNG file to write")
    args = parser.parse_args()
    if args.env in minitouch_envs.STATE_IDS:
        twin = args.env.replace("State-v", "-v")
        parser.error(f"{args.env} observes no image (state observations): {twin} has the same task with its camera")

    env = gym.make(args.env)
    obs, _ = env.reset(seed=args.seed)
    env.action_space.seed(args.seed)
    inner = env.unwrapped
    controller = controller_for(inner)
    frames, contacts, peak_force, total_reward = [obs["image"]], 0, 0.0, 0.0
    for step in range(1, args.steps + 1):
        action = controller(inner) if args.policy == "scripted" else env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        total_reward += reward
        contacts += info["contact"]
        peak_force = max(peak_force, float(np.abs(info["force_torque"]).max()))
        if step % args.every == 0 or terminated or truncated:
            frames.append(obs["image"])
        if terminated or truncated:
            break
    env.close()
    path = save_png(args.out, frame_grid(frames))
    print(
        f"{args.env} ({args.policy}): {step} steps, return {total_reward:.1f}, success {info['is_success']}, "
        f"{contacts} steps touching the object, peak finger force {peak_force:.1f} N"
    )
    print(f"wrote {len(frames)} observations to {path}")


if __name__ == "__main__":
    main()
