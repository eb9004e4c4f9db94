"""A short Touch-based Curiosity (ToC) exploration run on a MiniTouch task, logged to TensorBoard.

    python examples/toc_minitouch.py --env MiniTouch/Playing-v0 --steps 1000 --logdir runs
    tensorboard --logdir runs

SAC learns from the intrinsic reward alone (the paper's exploration phase); the task reward is kept in
``info["extrinsic_reward"]`` and never used. Networks, batch sizes and update ratios are the ``cpu`` preset's
(``sb3_toc.presets``: about 45 env steps/s on 2 cores once learning starts), with learning starting after 200
steps so that a short run trains. Besides SB3's and the curiosity module's logs (``curiosity/touch_loss``,
``curiosity/forward_loss``, ``curiosity/intrinsic_reward_mean``, ...), the run logs the paper's metrics per
episode (``explore/touch_interaction``, ``explore/object_movement``, ``explore/touch_contacts``, ...), heat maps
of the object and hand positions, and ``explore/contact_rate``: the share of steps in which the robot touched
the object. ``--device auto`` uses CUDA when present.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env

import minitouch_envs
from sb3_toc import METHODS, CuriosityWrapper, make_curiosity
from sb3_toc.metrics import MetricsCallback
from sb3_toc.presets import apply_torch_settings, curiosity_kwargs, make_curiosity_callback, make_sac, resolve_config


class ContactRate(BaseCallback):
    """Log the share of env steps in which the robot touched the task's object (``info["contact"]``)."""

    def __init__(self) -> None:
        super().__init__()
        self.contacts: list[bool] = []

    def _on_step(self) -> bool:
        self.contacts.extend(bool(info.get("contact", False)) for info in self.locals["infos"])
        return True

    def _on_rollout_end(self) -> None:
        if self.contacts:
            self.logger.record("explore/contact_rate", float(np.mean(self.contacts[-1000:])))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/Playing-v0", choices=minitouch_envs.ENV_IDS)
    parser.add_argument("--method", default="toc", choices=list(METHODS))
    parser.add_argument("--steps", type=int, default=1000, help="environment steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--logdir", default="runs", help="TensorBoard log folder")
    parser.add_argument("--device", default="auto")
    args = parser.parse_args()

    starts = min(200, args.steps // 2)
    config = resolve_config("cpu", {"sac.learning_starts": starts, "callback.learning_starts": starts})
    apply_torch_settings(config)
    probe = gym.make(args.env)
    curiosity = make_curiosity(args.method, probe.observation_space, probe.action_space, **curiosity_kwargs(config))
    probe.close()
    env = make_vec_env(
        args.env, n_envs=1, seed=args.seed, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": curiosity}
    )
    run_name = f"{args.env.split('/')[-1]}__{args.method}__{args.seed}__{int(time.time())}"
    model = make_sac(env, config, seed=args.seed, device=args.device, tensorboard_log=args.logdir)
    callback = make_curiosity_callback(curiosity, config)
    metrics = MetricsCallback(prefix="explore", log_window=10)
    start = time.perf_counter()
    model.learn(
        args.steps, callback=CallbackList([callback, metrics, ContactRate()]), tb_log_name=run_name, log_interval=1
    )
    elapsed = time.perf_counter() - start
    log_dir = Path(model.logger.get_dir())
    print(f"{args.method} on {args.env}: {args.steps} steps in {elapsed:.0f} s ({args.steps / elapsed:.1f} steps/s)")
    print(f"curiosity updates: {callback.n_updates}; TensorBoard logs in {log_dir}")
    env.close()


if __name__ == "__main__":
    main()
