"""
One run of the MiniGrid grid (issue 45): PPO, or PPO + RND with one value head or two, on MiniGrid's image view.

.. code-block:: bash

    python results/minigrid/train.py --config rnd_two_heads --seed 0 --out runs/minigrid [--steps 1000000]

Writes ``OUT/<env>__<config>__<seed>/``: ``config.json`` (the settings, the code's version), ``metrics.csv`` (one row
per training episode: the env step at its end, the env, its task return, length and success, and for the curiosity
configurations the sum of its intrinsic rewards) and, at the end, ``evaluation.json`` (``--eval-episodes`` episodes
of the final policy with sampled actions, reset with seeds 1,000,000 + i). The settings are the plan's
(``results/minigrid/README.md``); every one of them is in :data:`PPO_SETTINGS` and :data:`CURIOSITY_SETTINGS`.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env

from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.lab.provenance import code_version
from sb3_toc.replay.ledger import EXTRINSIC_COEF_KEY, EXTRINSIC_REWARD_KEY, INTRINSIC_COEF_KEY, TRAINED_REWARD_KEY

ENV_ID = "MiniGrid-DoorKey-8x8-v0"
CONFIGS = ("ppo", "rnd_one_head", "rnd_two_heads")
#: PPO's settings, the same for every configuration (not tuned to this task; rl-zoo3's MiniGrid values where it has
#: them: 8 envs, 128 steps per rollout, gamma 0.99, lambda 0.95, clip 0.2).
PPO_SETTINGS: dict[str, Any] = {
    "n_envs": 8,
    "n_steps": 128,
    "batch_size": 256,
    "n_epochs": 4,
    "learning_rate": 2.5e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.01,
}
#: The curiosity configurations' settings: RND with its defaults (the small convolution on the 7 x 7 view, rewards
#: by the running std), task and intrinsic weights 2 and 1 (RND's PPO), the module trained on each rollout.
CURIOSITY_SETTINGS: dict[str, Any] = {
    "method": "rnd",
    "extrinsic_coef": 2.0,
    "intrinsic_coef": 1.0,
    "callback": {"batch_size": 256, "learning_starts": 1024, "gradient_steps": 1, "learning_rate": 1e-4},
    "intrinsic_gamma": 0.99,
}
FIRST_EVAL_SEED = 1_000_000
COLUMNS = ("timestep", "env", "task_return", "episode_steps", "success", "intrinsic_return")


def make_env(env_id: str) -> gym.Env:
    """:return: the MiniGrid env with its 7 x 7 x 3 egocentric image as the observation"""
    import minigrid  # noqa: F401  (registers the envs)
    from minigrid.wrappers import ImgObsWrapper

    return ImgObsWrapper(gym.make(env_id))


class EpisodeRows(BaseCallback):
    """One row per finished training episode, written as it ends (after the curiosity callback, if any)."""

    def __init__(self, path: Path, n_envs: int) -> None:
        super().__init__()
        self.file = path.open("w", newline="")
        self.writer = csv.writer(self.file)
        self.writer.writerow(COLUMNS)
        self.intrinsic = np.zeros(n_envs)

    def _on_step(self) -> bool:
        for index, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"])):
            # The curiosity callback leaves the step's trained reward, extrinsic_coef * r_e + intrinsic_coef * r_i.
            extrinsic, coefficient = info.get(EXTRINSIC_REWARD_KEY), info.get(INTRINSIC_COEF_KEY)
            trained = info.get(TRAINED_REWARD_KEY)
            if extrinsic is not None and trained is not None and coefficient:
                self.intrinsic[index] += (trained - info.get(EXTRINSIC_COEF_KEY, 0.0) * extrinsic) / coefficient
            if done and "episode" in info:
                episode = info["episode"]
                intrinsic = self.intrinsic[index] if extrinsic is not None else float("nan")
                row = (self.num_timesteps, index, episode["r"], episode["l"], int(episode["r"] > 0), intrinsic)
                self.writer.writerow(row)
                self.file.flush()  # a run cut short keeps its rows
                self.intrinsic[index] = 0.0
        return True

    def _on_training_end(self) -> None:
        self.file.close()


def evaluate(model: PPO, env_id: str, episodes: int) -> dict[str, float]:
    """:return: the final policy's success rate, mean task return and episode length, with sampled actions"""
    env = make_env(env_id)
    returns, lengths = [], []
    for index in range(episodes):
        observation, _ = env.reset(seed=FIRST_EVAL_SEED + index)
        total, length, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(observation, deterministic=False)
            observation, reward, terminated, truncated, _ = env.step(action)
            total, length, done = total + float(reward), length + 1, terminated or truncated
        returns.append(total)
        lengths.append(length)
    env.close()
    return {
        "episodes": episodes,
        "success_rate": float(np.mean(np.asarray(returns) > 0)),
        "mean_return": float(np.mean(returns)),
        "mean_episode_steps": float(np.mean(lengths)),
    }


def train(config: str, seed: int, steps: int, out: Path, env_id: str = ENV_ID, eval_episodes: int = 100) -> Path:
    """
    :return: the run folder, holding ``config.json``, ``metrics.csv`` and ``evaluation.json``
    :raises ValueError: for an unknown configuration, or a run folder that already exists
    """
    if config not in CONFIGS:
        raise ValueError(f"unknown configuration {config!r}: accepted are {list(CONFIGS)}")
    run_dir = Path(out) / f"{env_id.removeprefix('MiniGrid-')}__{config}__{seed}"
    if run_dir.exists():
        raise ValueError(f"{run_dir} already exists: remove it to start the run again")
    run_dir.mkdir(parents=True)
    th.set_num_threads(1)
    settings = dict(PPO_SETTINGS)
    n_envs = settings.pop("n_envs")
    curiosity = None if config == "ppo" else CURIOSITY_SETTINGS
    record = {"env": env_id, "config": config, "seed": seed, "steps": steps, "ppo": PPO_SETTINGS}
    record |= {"curiosity": curiosity, "eval_episodes": eval_episodes, "code": code_version()}
    (run_dir / "config.json").write_text(json.dumps(record, indent=2) + "\n")
    th.manual_seed(seed)
    callbacks: list[BaseCallback] = []
    if curiosity is None:
        env = make_vec_env(lambda: make_env(env_id), n_envs=n_envs, seed=seed)
    else:
        probe = make_env(env_id)
        module = make_curiosity(curiosity["method"], probe.observation_space, probe.action_space)
        weights = {"reward_mode": "mixed", "extrinsic_coef": curiosity["extrinsic_coef"]}
        weights["intrinsic_coef"] = curiosity["intrinsic_coef"]
        env = make_vec_env(lambda: make_env(env_id), n_envs=n_envs, seed=seed, wrapper_class=CuriosityWrapper,
                           wrapper_kwargs={"curiosity": module, **weights})  # fmt: skip
        two_heads = config == "rnd_two_heads"
        callback_settings = {"two_value_heads": two_heads, "intrinsic_gamma": curiosity["intrinsic_gamma"]}
        callbacks.append(CuriosityCallback(module, **callback_settings, **curiosity["callback"]))
    callbacks.append(EpisodeRows(run_dir / "metrics.csv", n_envs))
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", **settings)
    start = time.perf_counter()
    model.learn(steps, callback=CallbackList(callbacks))
    seconds = time.perf_counter() - start
    evaluation = evaluate(model, env_id, eval_episodes) | {"train_seconds": round(seconds, 1)}
    (run_dir / "evaluation.json").write_text(json.dumps(evaluation, indent=2) + "\n")
    return run_dir


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    parser.add_argument("--config", required=True, choices=CONFIGS, help="PPO alone, or PPO + RND with 1 or 2 heads")
    parser.add_argument("--seed", type=int, required=True, help="the run's seed")
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps of training (all envs together)")
    parser.add_argument("--out", type=Path, required=True, help="the folder the run's folder is made in")
    parser.add_argument("--env", default=ENV_ID, help="the MiniGrid env id")
    parser.add_argument("--eval-episodes", type=int, default=100, help="episodes of the final evaluation")
    args = parser.parse_args(argv)
    run_dir = train(args.config, args.seed, args.steps, args.out, args.env, args.eval_episodes)
    print(f"{run_dir}: {json.loads((run_dir / 'evaluation.json').read_text())}")


if __name__ == "__main__":
    main()
