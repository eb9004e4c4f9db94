"""Curiosity on your own Gymnasium env: wrap it in ``CuriosityWrapper`` and train SB3's SAC with ``CuriosityCallback``.

    python examples/custom_env.py --steps 3000

``Pendulum-v1`` stands for an env of yours: nothing in it knows about this project. It has no touch sensor, so
the method is a vision-only one (RND here; ICM and Disagreement work the same way) reading the observation
vector. The reward SAC trains on is the ``"mixed"`` one: ``extrinsic_coef * task reward + intrinsic_coef *
curiosity``; ``info["extrinsic_reward"]`` keeps the task reward, and the callback's reward ledger keeps both for
every stored transition. The script prints the mean task return of the first and the last 5 episodes.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import set_random_seed

from sb3_toc import METHODS, CuriosityCallback, CuriosityWrapper, make_curiosity


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Pendulum-v1", help="any Gymnasium env id with a Box action space")
    vision_only = [name for name, module in METHODS.items() if not module.requires_touch]
    parser.add_argument("--method", default="rnd", choices=vision_only)
    parser.add_argument("--steps", type=int, default=3_000)
    parser.add_argument("--intrinsic-coef", type=float, default=0.1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--logdir", default="runs")
    args = parser.parse_args()

    set_random_seed(args.seed)  # before the curiosity module draws its initial weights: --seed gives one run
    probe = gym.make(args.env)
    curiosity = make_curiosity(args.method, probe.observation_space, probe.action_space, features_dim=64)
    probe.close()
    wrapper_kwargs = {"curiosity": curiosity, "reward_mode": "mixed", "intrinsic_coef": args.intrinsic_coef}
    env = make_vec_env(args.env, seed=args.seed, wrapper_class=CuriosityWrapper, wrapper_kwargs=wrapper_kwargs)
    model = SAC("MlpPolicy", env, learning_starts=500, seed=args.seed, tensorboard_log=args.logdir)
    callback = CuriosityCallback(curiosity, batch_size=128, learning_starts=500)
    model.learn(args.steps, callback=callback, tb_log_name=f"{args.env}__{args.method}__{args.seed}")

    assert callback.rewards is not None
    returns = [info["r"] for info in model.ep_info_buffer]  # Monitor: the env's own (task) return
    print(f"{args.method} on {args.env}: {args.steps} steps, {callback.n_updates} curiosity updates")
    print(f"mean task return, first 5 episodes: {np.mean(returns[:5]):.1f}; last 5: {np.mean(returns[-5:]):.1f}")
    env.close()


if __name__ == "__main__":
    main()
