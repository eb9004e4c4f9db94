"""Env steps per second including learning: plain SAC against SAC + ToC, with the same preset.

    python benchmarks/train_throughput.py [--env MiniTouch/Playing-v0] [--presets cpu paper]
        [--steps 2000] [--paper-steps 200] [--baseline] [--threads N]

For each preset, both runs use :func:`sb3_toc.presets.make_sac` (``SharedEncoderSAC``, frame-once replay
buffer); SAC + ToC adds the ToC module and its callback with the preset's sizes and update ratio. Each run
first collects the preset's ``learning_starts`` steps and trains for 200 more (untimed warm-up), then times
``--steps`` env steps of ``learn()``: collection, SAC updates, curiosity updates and reward labelling.

The refresh of the stored intrinsic rewards (every ``callback.refresh_freq`` steps) rarely falls in a short
window, so it is timed apart: one refresh at the end, scaled linearly to a full replay buffer and spread over
``refresh_freq`` steps, is added to SAC + ToC's time (``toc+refresh``: the worst case, a full buffer).
``--baseline`` also times SB3's own ``SAC("MultiInputPolicy")`` with the preset's values (its default
NatureCNN, unshared encoders, SB3's ``DictReplayBuffer``). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env

import minitouch_envs  # noqa: F401  (registers the envs)
from sb3_toc import CuriosityWrapper, make_curiosity
from sb3_toc.presets import (
    apply_torch_settings,
    curiosity_kwargs,
    make_curiosity_callback,
    make_sac,
    resolve_config,
)

WARMUP_TRAIN_STEPS = 200


def timed_learn(model: Any, steps: int, callback: Any = None) -> float:
    """:return: seconds taken by ``model.learn(steps)`` continuing the run."""
    start = time.perf_counter()
    model.learn(steps, callback=callback, reset_num_timesteps=False)
    return time.perf_counter() - start


def run(env_id: str, preset: str, variant: str, steps: int, threads: int | None, seed: int = 0) -> dict[str, float]:
    """:return: the timed window's steps/s (and, for ToC, the refresh cost) of one variant."""
    config = resolve_config(preset, {"torch.num_threads": threads})
    apply_torch_settings(config)
    th.manual_seed(seed)
    warmup = config["sac"]["learning_starts"] + WARMUP_TRAIN_STEPS
    callback = None
    if variant == "toc":
        probe = gym.make(env_id)
        curiosity = make_curiosity("toc", probe.observation_space, probe.action_space, **curiosity_kwargs(config))
        probe.close()
        env = make_vec_env(env_id, seed=seed, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": curiosity})
        callback = make_curiosity_callback(curiosity, config)
    else:
        env = make_vec_env(env_id, seed=seed)
    if variant == "sb3-sac":
        sac = {key: value for key, value in config["sac"].items() if key != "reward_scale"}
        model = SAC("MultiInputPolicy", env, seed=seed, device="auto", **sac)
    else:
        model = make_sac(env, config, seed=seed)
    model.learn(warmup, callback=callback)
    elapsed = timed_learn(model, steps, callback)
    result = {"steps_per_s": steps / elapsed, "seconds": elapsed}
    if callback is not None:
        start = time.perf_counter()
        callback.refresh_rewards()
        refresh = time.perf_counter() - start
        stored = model.replay_buffer.size() * model.replay_buffer.n_envs
        full = refresh * config["sac"]["buffer_size"] / stored
        result["refresh_s_full_buffer"] = full
        result["with_refresh"] = steps / (elapsed + full * steps / config["callback"]["refresh_freq"])
    env.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/Playing-v0")
    parser.add_argument("--presets", nargs="+", default=["cpu", "paper"], choices=["cpu", "paper"])
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps with the cpu preset")
    parser.add_argument("--paper-steps", type=int, default=200, help="timed env steps with the paper preset")
    parser.add_argument("--baseline", action="store_true", help="also time SB3's SAC('MultiInputPolicy')")
    parser.add_argument("--threads", type=int, default=None, help="PyTorch threads (default: PyTorch's choice)")
    args = parser.parse_args()

    device = "cuda" if th.cuda.is_available() else "cpu"
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, device {device}")
    print(f"env: {args.env}; PyTorch threads: {args.threads or th.get_num_threads()}\n")
    print("| preset | variant | timed steps | env steps/s | time vs plain SAC |")
    print("| --- | --- | --- | --- | --- |")
    for preset in args.presets:
        steps = args.steps if preset == "cpu" else args.paper_steps
        variants = ["sac", "toc"] + (["sb3-sac"] if args.baseline else [])
        results = {variant: run(args.env, preset, variant, steps, args.threads) for variant in variants}
        base = results["sac"]["steps_per_s"]
        rows = [("SAC (SharedEncoderSAC)", results["sac"]["steps_per_s"])]
        rows.append(("SAC + ToC", results["toc"]["steps_per_s"]))
        rows.append(("SAC + ToC, refresh at full buffer", results["toc"]["with_refresh"]))
        if args.baseline:
            rows.append(("SB3 SAC MultiInputPolicy", results["sb3-sac"]["steps_per_s"]))
        for name, rate in rows:
            print(f"| {preset} | {name} | {steps} | {rate:.1f} | {base / rate:.2f}x |")
        print(
            f"| {preset} | (refresh of a full buffer: {results['toc']['refresh_s_full_buffer']:.1f} s, "
            f"every {resolve_config(preset)['callback']['refresh_freq']} steps) | | | |",
            flush=True,
        )


if __name__ == "__main__":
    main()
