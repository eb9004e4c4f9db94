"""
Curiosity beside the same algorithm without it, on classic sparse-reward tasks (issue 33): PPO and PPO + RND on
MountainCarContinuous-v0, and DQN and DQN + RND on MountainCar-v0 (discrete actions), seeds 0-2, each run's
episodes to ``OUT/<run>/metrics.csv`` with its ``config.json``.

    python results/classic_control/run.py --out results/classic_control/mountaincar --steps 100000
    python results/classic_control/run.py --variants dqn dqn_rnd --out results/classic_control/mountaincar_dqn

MountainCar-v0 pays -1 per step and ends at the flag (or after 200 steps); DQN runs with SB3's defaults but a
100k buffer and learning from step 1,000, DQN + RND on ``r_task + intrinsic_coef * r_rnd`` as PPO + RND does.

MountainCarContinuous pays 100 for reaching the flag (position >= 0.45, the episode ends) and -0.1 a^2 per step;
its 999-step episodes end by the time limit otherwise. PPO alone tends to learn to stand still (the action
penalty) before it ever reaches the flag. PPO + RND trains on ``r_task + intrinsic_coef * r_rnd`` (the
``"mixed"`` mode of :class:`sb3_toc.CuriosityWrapper`; RND's reward is normalised to unit std) with
:class:`sb3_toc.CuriosityCallback` (on-policy: each step's reward labelled before the rollout buffer stores it).
Both use SB3's PPO defaults but ``n_steps=1024`` and ``batch_size=64`` (a rollout spans about one episode), one
env, one PyTorch thread. Per episode: the task return, its length and whether it reached the flag. ``--table``
reads the run folders and prints, per variant, the runs that reached the flag at all, the episodes that did
(Wilson 95% interval over each variant's pooled episodes) and the median first episode to reach it.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import gymnasium as gym
import torch as th
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import set_random_seed

from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.lab.report import wilson_interval

ENVS = {"ppo": "MountainCarContinuous-v0", "ppo_rnd": "MountainCarContinuous-v0", "dqn": "MountainCar-v0",
        "dqn_rnd": "MountainCar-v0"}  # fmt: skip
VARIANTS = tuple(ENVS)
PPO_KWARGS = {"n_steps": 1024, "batch_size": 64}
DQN_KWARGS = {"buffer_size": 100_000, "learning_starts": 1_000}


class Episodes(BaseCallback):
    """Each finished episode's task return (``info["episode"]`` from Monitor: the env's own reward), length, goal."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict] = []

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"]):
            if done and "episode" in info:
                reached = not info.get("TimeLimit.truncated", False)  # both envs end an episode early only at the flag
                self.rows.append({"timestep": self.num_timesteps, "episode": len(self.rows),
                                  "task_return": info["episode"]["r"], "length": info["episode"]["l"],
                                  "reached": int(reached)})  # fmt: skip
        return True


def run(variant: str, seed: int, steps: int, out: Path, intrinsic_coef: float) -> None:
    env_id = ENVS[variant]
    folder = out / f"{env_id}__{variant}__{seed}"
    if (folder / "metrics.csv").exists():
        print(f"{folder.name}: done already")
        return
    th.set_num_threads(1)
    set_random_seed(seed)
    callbacks: list[BaseCallback] = [Episodes()]
    if variant.endswith("_rnd"):
        probe = gym.make(env_id)
        curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, features_dim=64)
        probe.close()
        wrapper = {"curiosity": curiosity, "reward_mode": "mixed", "intrinsic_coef": intrinsic_coef}
        env = make_vec_env(env_id, seed=seed, wrapper_class=CuriosityWrapper, wrapper_kwargs=wrapper)
        callbacks.append(CuriosityCallback(curiosity, batch_size=64, learning_starts=1024))
    else:
        env = make_vec_env(env_id, seed=seed)
    if variant.startswith("ppo"):
        model = PPO("MlpPolicy", env, seed=seed, device="cpu", **PPO_KWARGS)
    else:
        model = DQN("MlpPolicy", env, seed=seed, device="cpu", **DQN_KWARGS)
    model.learn(steps, callback=CallbackList(callbacks))
    folder.mkdir(parents=True, exist_ok=True)
    config = {"env": env_id, "variant": variant, "seed": seed, "steps": steps,
              "algorithm": PPO_KWARGS if variant.startswith("ppo") else DQN_KWARGS,
              "intrinsic_coef": intrinsic_coef if variant.endswith("_rnd") else None}  # fmt: skip
    (folder / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    rows = callbacks[0].rows
    with (folder / "metrics.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, ["timestep", "episode", "task_return", "length", "reached"])
        writer.writeheader()
        writer.writerows(rows)
    print(f"{folder.name}: {len(rows)} episodes, {sum(row['reached'] for row in rows)} reached the flag")


def table(out: Path) -> None:
    print("| variant | runs that reached the flag | episodes that reached it [95% Wilson] | first episode with it |")
    print("| --- | ---: | ---: | --- |")
    for variant in VARIANTS:
        runs = sorted(out.glob(f"{ENVS[variant]}__{variant}__*"))
        if not runs:
            continue
        per_run = []
        for folder in runs:
            with (folder / "metrics.csv").open() as file:
                per_run.append([int(row["reached"]) for row in csv.DictReader(file)])
        reached, episodes = sum(map(sum, per_run)), sum(map(len, per_run))
        low, high = wilson_interval(reached, episodes)
        first = [next((i for i, hit in enumerate(hits) if hit), None) for hits in per_run]
        shown = ", ".join("never" if index is None else str(index) for index in first)
        runs_hit = sum(index is not None for index in first)
        print(f"| {variant} | {runs_hit} of {len(runs)} | {reached}/{episodes} = {reached / episodes:.3f} "
              f"[{low:.3f}, {high:.3f}] | {shown} |")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results/classic_control/mountaincar"))
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", default=["ppo", "ppo_rnd"], choices=VARIANTS)
    parser.add_argument("--intrinsic-coef", type=float, default=1.0)
    parser.add_argument("--table", action="store_true", help="print the table of the runs in --out, train nothing")
    args = parser.parse_args()
    if not args.table:
        for seed in args.seeds:
            for variant in args.variants:
                run(variant, seed, args.steps, args.out, args.intrinsic_coef)
    table(args.out)


if __name__ == "__main__":
    main()
