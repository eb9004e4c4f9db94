"""Where an env step of SAC + ToC goes: each component timed alone, beside the updates' passes alone.

    python benchmarks/train_components.py [--env MiniTouch/Playing-v1] [--preset cpu|paper|state] [--repeats 200]
        [--threads N]

Builds the preset's SAC + ToC run (``make_sac``, the ToC module and its callback), fills the replay buffer with
``learning_starts + 200`` steps of ``learn()``, then times, each ``--repeats`` times (median, milliseconds):

* ``env step``: one ``VecEnv.step`` of the wrapped env with a random action (resets included when due);
* ``act``: ``model.predict`` on one observation (what ``collect_rollouts`` does for every env step);
* ``SAC update``: ``model.train(1, batch_size)``: sampling, the update and its optimizer steps;
* ``curiosity update``: ``callback.train()``: sampling, the module's losses and its optimizer step;
* ``labelling``: the intrinsic reward of one new transition, as the callback computes it per env step;
* ``refresh``: the refresh of every stored transition, per transition.

Below the table: the curiosity update timed again over its batch and over one row more, the marginal cost of a row
against the labelling's own pass over one (what folding the labelling into the update's pass would save).

Passes alone: the SAC update's forward and backward passes (the three encoder passes, actor, critics, target
critics, the critic and actor losses' backward) on one fixed batch, without sampling, optimizer steps or logging;
the curiosity update's likewise (the module's ``compute_loss`` and its backward on one fixed batch of the callback's
size). They still pay every operator's dispatch: the arithmetic alone (the matrix products' floating-point
operations at the machine's rate) is what ``update_profile.py`` prints. The per-env-step sum weighs each
component by how often it runs (SAC updates per env step ``gradient_steps / train_freq``, curiosity updates
``1 / callback.train_freq``, a refresh of a full buffer every ``refresh_freq`` steps) and is compared with a timed
``learn()`` of ``--steps`` steps: the difference is the per-step overhead of SB3's loop (buffer add, callbacks,
logging). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from train_throughput import WARMUP_TRAIN_STEPS, toc_env  # this folder's benchmark (run as a script)

import minitouch_envs  # noqa: F401  (registers the envs)
from sb3_toc.callback import CuriosityCallback
from sb3_toc.lab.builders import make_sac
from sb3_toc.lab.presets import apply_torch_settings, resolve_config
from sb3_toc.sac.algorithm import SharedEncoderSAC


def median_ms(function: Callable[[], Any], repeats: int) -> float:
    """:return: the median wall time of ``function()`` over ``repeats`` calls, in milliseconds"""
    function()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return 1000.0 * float(np.median(times))


def wider_update_ms(callback: CuriosityCallback, repeats: int) -> tuple[float, float]:
    """
    :return: the median wall times of the curiosity update (``callback.train()``) over its batch and over one row
        more, in milliseconds, the two sizes alternated call by call so that a host's drift moves both alike
    """
    times: dict[int, list[float]] = {0: [], 1: []}
    for index in range(2 * repeats + 2):
        extra = index % 2
        callback.batch_size += extra
        start = time.perf_counter()
        callback.train()
        elapsed = time.perf_counter() - start
        callback.batch_size -= extra
        if index >= 2:  # the first call of each size warms up
            times[extra].append(elapsed)
    return 1000.0 * float(np.median(times[0])), 1000.0 * float(np.median(times[1]))


def update_arithmetic(model: SharedEncoderSAC) -> Callable[[], None]:
    """:return: one SAC update's forward and backward passes on a fixed batch (no sampling, optimizers, logging)"""
    policy = model.policy
    batch = model.replay_buffer.sample(model.batch_size)
    ent_coef = th.exp(model.log_ent_coef.detach())

    def passes() -> None:
        features = policy.extract_features(batch.observations, policy.encoder)
        actions_pi, log_prob = policy.actor_from_features(features.detach())
        with th.no_grad():
            next_features = policy.extract_features(batch.next_observations, policy.encoder)
            next_actions, next_log_prob = policy.actor_from_features(next_features)
            target_features = policy.extract_features(batch.next_observations, model.critic_target.features_extractor)
            next_q = policy.q_from_features(model.critic_target, target_features, next_actions).min(1, keepdim=True)[0]
            target = batch.rewards + (1 - batch.dones) * model.gamma * (next_q - ent_coef * next_log_prob[:, None])
        current = policy.q_from_features(model.critic, features, batch.actions)
        critic_loss = 0.5 * ((current - target) ** 2).mean(0).sum()
        critic_loss.backward()
        min_q = policy.q_from_features(model.critic, features.detach(), actions_pi).min(1, keepdim=True)[0]
        actor_loss = (ent_coef * log_prob[:, None] - min_q).mean()
        actor_loss.backward()
        for parameter in policy.parameters():
            parameter.grad = None

    return passes


def curiosity_arithmetic(model: SharedEncoderSAC, callback: CuriosityCallback) -> Callable[[], None]:
    """:return: one curiosity update's forward and backward passes on a fixed batch (no sampling, optimizer, logging)"""
    batch = model.replay_buffer.sample(callback.batch_size)
    curiosity = callback.curiosity

    def passes() -> None:
        curiosity.compute_loss(batch.observations, batch.actions, batch.next_observations)["loss"].backward()
        for parameter in curiosity.parameters():
            parameter.grad = None

    return passes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/Playing-v1")
    parser.add_argument("--preset", default="cpu", choices=["cpu", "paper", "state"])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--steps", type=int, default=1000, help="env steps of the timed learn()")
    parser.add_argument("--threads", type=int, default=None, help="PyTorch threads (default: PyTorch's choice)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    config = resolve_config(args.preset, {"torch.num_threads": args.threads})
    threads = apply_torch_settings(config)
    th.manual_seed(args.seed)
    env, callback = toc_env(args.env, config, args.seed)
    model = make_sac(env, config, seed=args.seed)
    model.learn(config["sac"]["learning_starts"] + WARMUP_TRAIN_STEPS, callback=callback)

    start = time.perf_counter()
    model.learn(args.steps, callback=callback, reset_num_timesteps=False)
    measured_ms = 1000.0 * (time.perf_counter() - start) / args.steps

    observation = env.reset()

    def env_step() -> None:
        env.step(np.array([env.action_space.sample()]))

    buffer = model.replay_buffer
    stored = buffer.size()
    slot = np.array([stored - 1])
    obs, actions, next_obs = buffer.transitions(slot, np.zeros(1, dtype=int))

    def label() -> None:
        callback._reward(obs, actions, next_obs, new=True)

    refresh_ms = median_ms(callback.refresh_rewards, max(3, args.repeats // 50)) / stored
    label_ms = median_ms(label, args.repeats)
    sac, cb = config["sac"], config["callback"]
    rows = [
        ("env step", median_ms(env_step, args.repeats), 1.0),
        ("act (predict one observation)", median_ms(lambda: model.predict(observation), args.repeats), 1.0),
        ("SAC update", median_ms(lambda: model.train(1, sac["batch_size"]), args.repeats), 1 / sac["train_freq"]),
        ("curiosity update", median_ms(callback.train, args.repeats), cb["gradient_steps"] / cb["train_freq"]),
        ("labelling (one new transition)", label_ms, 1.0),
        ("refresh (per stored transition)", refresh_ms, sac["buffer_size"] / cb["refresh_freq"]),
    ]
    arithmetic = median_ms(update_arithmetic(model), args.repeats)
    curiosity_floor = median_ms(curiosity_arithmetic(model, callback), args.repeats)
    update_ms, wider_ms = wider_update_ms(callback, 3 * args.repeats)
    env.close()

    device = "cuda" if th.cuda.is_available() else "cpu"
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, device {device}")
    print(f"env: {args.env}; preset {args.preset}; PyTorch threads: {threads}; median of {args.repeats}\n")
    print("| component | ms per call | calls per env step | ms per env step |")
    print("| --- | ---: | ---: | ---: |")
    total = 0.0
    for name, ms, per_step in rows:
        total += ms * per_step
        print(f"| {name} | {ms:.3f} | {per_step:g} | {ms * per_step:.2f} |")
    print(f"| sum of the components | | | {total:.2f} |")
    print(f"| timed learn() of {args.steps} steps | | | {measured_ms:.2f} ({1000 / measured_ms:.1f} env steps/s) |")
    print(f"| overhead of the loop (learn() - sum) | | | {measured_ms - total:.2f} |")
    print(
        f"| SAC update's passes alone (fixed batch) | {arithmetic:.3f} | {1 / sac['train_freq']:g} | "
        f"{arithmetic / sac['train_freq']:.2f} |"
    )
    print(
        f"| curiosity update's passes alone (fixed batch) | {curiosity_floor:.3f} | {1 / cb['train_freq']:g} | "
        f"{curiosity_floor / cb['train_freq']:.2f} |"
    )
    print(
        f"\nThe curiosity update over {cb['batch_size'] + 1} rows: {wider_ms:.3f} ms against {update_ms:.3f} over "
        f"{cb['batch_size']} (alternated, call by call): one more row costs {wider_ms - update_ms:.3f} ms, the "
        f"labelling's own pass {label_ms:.3f}; folding the labelling into the update's pass would save about "
        f"{label_ms - (wider_ms - update_ms):.3f} ms per labelled step."
    )


if __name__ == "__main__":
    main()
