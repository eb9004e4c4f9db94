"""Env steps per second including learning: plain SAC against SAC + ToC, with the same preset.

    python benchmarks/train_throughput.py [--env MiniTouch/Playing-v1] [--presets cpu paper state]
        [--steps 2000] [--paper-steps 200] [--state-env MiniTouch/OpeningState-v2] [--state-steps 1000]
        [--baseline] [--overlap] [--bf16] [--threads N] [--repeats N]

For each preset, both runs use :func:`sb3_toc.lab.builders.make_sac` (``SharedEncoderSAC``, frame-once replay
buffer); SAC + ToC adds the ToC module and its callback with the preset's sizes and update ratio. Each run
first collects the preset's ``learning_starts`` steps and trains for 200 more (untimed warm-up), then times
``--steps`` env steps of ``learn()``: collection, SAC updates, curiosity updates and reward labelling. The
``state`` preset (the paper's SAC table on MLPs) runs on ``--state-env``, a state-observation id, for
``--state-steps`` steps; the image presets run on ``--env``.

The refresh of the stored intrinsic rewards (every ``callback.refresh_freq`` steps) rarely falls in a short
window, so it is timed apart: one refresh at the end, scaled linearly to a full replay buffer and spread over
``refresh_freq`` steps, is added to SAC + ToC's time (``toc+refresh``: the worst case, a full buffer).
``--repeats N`` measures every variant N times, interleaved, and prints the median [min-max] of the rates and
of the time ratios to plain SAC (a shared 2-core machine varies by tens of percent between runs).

``--overlap`` also times both with ``SharedEncoderSAC(overlap_env_steps=True)`` on a ``SubprocVecEnv``: the
env steps in a worker process while the updates run (a one-round policy lag, see :mod:`sb3_toc.sac.algorithm`).
``--bf16`` also times both with ``torch.bf16=true`` (the image encoders of SAC and ToC under bfloat16 autocast:
:class:`sb3_toc.networks.ConvEncoder`).
``--baseline`` also times SB3's own ``SAC("MultiInputPolicy")`` with the preset's values: once with this
project's extractor (the preset's encoder, unshared between actor and critics) and frame-once buffer, which
isolates the effect of ``SharedEncoderSAC``'s update, and once as SB3 ships it (NatureCNN, ``DictReplayBuffer``).
With the ``state`` preset the light baseline's extractor reads ``state`` alone, as the preset's policy does, and
the shipped one is ``CombinedExtractor`` (``state`` and ``touch`` flattened) on a ``DictReplayBuffer``; both get the
preset's 2 x 128 LeakyReLU layers, which are the paper's settings.
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv

import minitouch_envs  # noqa: F401  (registers the envs)
from sb3_toc import (
    CuriosityCallback,
    CuriosityWrapper,
    FrameOnceDictReplayBuffer,
    ImageTouchExtractor,
    make_curiosity,
)
from sb3_toc.lab.builders import curiosity_kwargs, make_curiosity_callback, make_sac
from sb3_toc.lab.presets import apply_torch_settings, resolve_config
from sb3_toc.networks import set_bf16

WARMUP_TRAIN_STEPS = 200


def timed_learn(model: Any, steps: int, callback: Any = None) -> float:
    """:return: seconds taken by ``model.learn(steps)`` continuing the run."""
    start = time.perf_counter()
    model.learn(steps, callback=callback, reset_num_timesteps=False)
    return time.perf_counter() - start


def toc_env(
    env_id: str, config: dict, seed: int, vec_env_cls: type[VecEnv] | None = None
) -> tuple[VecEnv, CuriosityCallback]:
    """:return: the preset's ToC setup: the env wrapped with a ToC module, and the callback that trains it"""
    probe = gym.make(env_id)
    curiosity = make_curiosity("toc", probe.observation_space, probe.action_space, **curiosity_kwargs(config))
    set_bf16(curiosity, config["torch"]["bf16"])
    probe.close()
    wrapper_kwargs = {"curiosity": curiosity}
    env = make_vec_env(
        env_id, seed=seed, wrapper_class=CuriosityWrapper, wrapper_kwargs=wrapper_kwargs, vec_env_cls=vec_env_cls
    )
    return env, make_curiosity_callback(curiosity, config)


def run(env_id: str, preset: str, variant: str, steps: int, threads: int | None, seed: int = 0) -> dict[str, float]:
    """:return: the timed window's steps/s (and, for ToC, the refresh cost) of one variant."""
    config = resolve_config(preset, {"torch.num_threads": threads, "torch.bf16": variant.endswith("-bf16")})
    apply_torch_settings(config)
    th.manual_seed(seed)
    warmup = config["sac"]["learning_starts"] + WARMUP_TRAIN_STEPS
    callback = None
    overlap = variant.endswith("-overlap")
    vec_env_cls = SubprocVecEnv if overlap else None
    if variant.startswith("toc"):
        env, callback = toc_env(env_id, config, seed, vec_env_cls)
    else:
        env = make_vec_env(env_id, seed=seed, vec_env_cls=vec_env_cls)
    if variant.startswith("sb3-sac"):
        sac = {key: value for key, value in config["sac"].items() if key != "reward_scale"}
        kwargs: dict[str, Any] = {}
        policy = config["policy"]
        layers = {"net_arch": list(policy["net_arch"]), "activation_fn": th.nn.LeakyReLU}
        if variant == "sb3-sac-light":
            # SB3's SAC.train (unshared encoders, five passes per update) on this project's extractor and buffer.
            extractor_kwargs: dict[str, Any] = {
                "cnn_channels": tuple(policy["cnn_channels"]),
                "cnn_output_dim": policy["cnn_output_dim"],
            }
            if policy["input"] == "state":
                extractor_kwargs["keys"] = ["state"]
            kwargs["policy_kwargs"] = {
                **layers,
                "features_extractor_class": ImageTouchExtractor,
                "features_extractor_kwargs": extractor_kwargs,
            }
            kwargs["replay_buffer_class"] = FrameOnceDictReplayBuffer
        elif policy["input"] == "state":
            # As shipped (CombinedExtractor, DictReplayBuffer), with the paper's layers.
            kwargs["policy_kwargs"] = layers
        model = SAC("MultiInputPolicy", env, seed=seed, device="auto", **sac, **kwargs)
    else:
        model = make_sac(env, config, seed=seed)
        model.overlap_env_steps = overlap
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
    parser.add_argument("--env", default="MiniTouch/Playing-v1")
    parser.add_argument("--presets", nargs="+", default=["cpu", "paper"], choices=["cpu", "paper", "state"])
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps with the cpu preset")
    parser.add_argument("--paper-steps", type=int, default=200, help="timed env steps with the paper preset")
    parser.add_argument("--state-env", default="MiniTouch/OpeningState-v2", help="the state preset's env")
    parser.add_argument("--state-steps", type=int, default=1000, help="timed env steps with the state preset")
    parser.add_argument("--baseline", action="store_true", help="also time SB3's SAC('MultiInputPolicy')")
    parser.add_argument("--threads", type=int, default=None, help="PyTorch threads (default: PyTorch's choice)")
    parser.add_argument("--repeats", type=int, default=1, help="measure every variant this many times")
    parser.add_argument("--overlap", action="store_true", help="also time overlapped env steps (SubprocVecEnv)")
    parser.add_argument("--bf16", action="store_true", help="also time the encoders under bfloat16 autocast")
    args = parser.parse_args()

    device = "cuda" if th.cuda.is_available() else "cpu"
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, device {device}")
    envs = {preset: args.state_env if preset == "state" else args.env for preset in args.presets}
    print(f"env: {', '.join(sorted(set(envs.values())))}; PyTorch threads: {args.threads or th.get_num_threads()}\n")
    print("| preset | variant | timed steps | env steps/s | time / plain SAC time |")
    print("| --- | --- | --- | --- | --- |")
    for preset in args.presets:
        steps = {"cpu": args.steps, "paper": args.paper_steps, "state": args.state_steps}[preset]
        variants = ["sac", "toc"] + (["sac-overlap", "toc-overlap"] if args.overlap else [])
        variants += ["sac-bf16", "toc-bf16"] if args.bf16 else []
        variants += ["sb3-sac-light", "sb3-sac"] if args.baseline else []
        # Repeats interleave the variants, so that a slow phase of a shared machine hits them alike.
        env_id = envs[preset]
        repeats = [{v: run(env_id, preset, v, steps, args.threads) for v in variants} for _ in range(args.repeats)]
        rates = {v: [r[v]["steps_per_s"] for r in repeats] for v in variants}
        for variant in [v for v in variants if v.startswith("toc")]:
            rates[variant.replace("toc", "toc+refresh", 1)] = [r[variant]["with_refresh"] for r in repeats]
        ratios = {v: [r["sac"]["steps_per_s"] / rate for r, rate in zip(repeats, rates[v])] for v in rates}
        names = {
            "sac": "SAC (SharedEncoderSAC)",
            "toc": "SAC + ToC",
            "toc+refresh": "SAC + ToC, refresh at full buffer",
            "sac-overlap": "SAC, env steps overlapped (SubprocVecEnv)",
            "toc-overlap": "SAC + ToC, env steps overlapped (SubprocVecEnv)",
            "toc+refresh-overlap": "SAC + ToC, overlapped, refresh at full buffer",
            "sac-bf16": "SAC, encoders in bfloat16",
            "toc-bf16": "SAC + ToC, encoders in bfloat16",
            "toc+refresh-bf16": "SAC + ToC, bfloat16, refresh at full buffer",
            "sb3-sac-light": "SB3 SAC, same extractor and buffer",
            "sb3-sac": "SB3 SAC MultiInputPolicy (CombinedExtractor)"
            if preset == "state"
            else "SB3 SAC MultiInputPolicy (NatureCNN)",
        }
        for variant, name in names.items():
            if variant in rates:
                print(f"| {preset} | {name} | {steps} | {spread(rates[variant], 1)} | {spread(ratios[variant], 2)}x |")
        refresh = np.median([r["toc"]["refresh_s_full_buffer"] for r in repeats])
        print(
            f"| {preset} | (refresh of a full buffer: {refresh:.1f} s, "
            f"every {resolve_config(preset)['callback']['refresh_freq']} steps) | | | |",
            flush=True,
        )


def spread(values: list[float], digits: int) -> str:
    """:return: the median of ``values`` and, with several, their range in brackets"""
    median = f"{np.median(values):.{digits}f}"
    return median if len(values) == 1 else f"{median} [{min(values):.{digits}f}-{max(values):.{digits}f}]"


if __name__ == "__main__":
    main()
