"""Replay memory of SB3's DictReplayBuffer and sb3_toc's FrameOnceDictReplayBuffer for MiniTouch observations.

    python benchmarks/replay_memory.py [--env MiniTouch/Pushing-v1] [--transitions 10000] [--samples 200]

Both buffers get the same synthetic transitions (random frames of the env's observation space, action Box(4),
one env, episodes of the env's ``max_episode_steps`` ending truncated, as SAC stores them). Bytes per transition
count every array of the buffer plus the kept next frames of episode ends; the projection multiplies by 1M. The
``add`` time is the mean over all transitions, the ``sample(256)`` time the mean over ``--samples`` calls.
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer

import minitouch_envs  # noqa: F401  (registers the MiniTouch envs)
from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer

TARGET_BYTES = 8e9
BATCH_SIZE = 256


def dict_buffer_nbytes(buffer: DictReplayBuffer) -> int:
    """:return: the bytes of every array of an SB3 ``DictReplayBuffer``."""
    arrays = [*buffer.observations.values(), *buffer.next_observations.values()]
    return sum(array.nbytes for array in [*arrays, buffer.actions, buffer.rewards, buffer.dones, buffer.timeouts])


def synthetic_steps(space: spaces.Dict, n_steps: int, episode_length: int, seed: int) -> list[tuple[Any, ...]]:
    """:return: ``add()`` arguments of one env, as SAC's ``_store_transition`` builds them."""
    space.seed(seed)
    rng = np.random.default_rng(seed)

    def batch(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {key: value[None] for key, value in obs.items()}

    current, steps = space.sample(), []
    for step in range(n_steps):
        following = space.sample()
        done = (step + 1) % episode_length == 0
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": True, "terminal_observation": following} if done else {}]
        action = rng.uniform(-1, 1, size=(1, 4)).astype(np.float32)
        steps.append((batch(current), batch(following), action, rng.standard_normal(1), np.array([done]), infos))
        current = space.sample() if done else following
    return steps


def measure(buffer: DictReplayBuffer, steps: list[tuple[Any, ...]], samples: int) -> dict[str, float]:
    """:return: bytes per transition, add time (µs) and sample(256) time (ms) of a buffer fed ``steps``."""
    start = time.perf_counter()
    for args in steps:
        buffer.add(*args)
    add_us = 1e6 * (time.perf_counter() - start) / len(steps)
    np.random.seed(0)
    start = time.perf_counter()
    for _ in range(samples):
        buffer.sample(BATCH_SIZE)
    sample_ms = 1e3 * (time.perf_counter() - start) / samples
    nbytes = buffer.nbytes() if isinstance(buffer, FrameOnceDictReplayBuffer) else dict_buffer_nbytes(buffer)
    return {"bytes": nbytes / (buffer.buffer_size * buffer.n_envs), "add_us": add_us, "sample_ms": sample_ms}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/Pushing-v1")
    parser.add_argument("--transitions", type=int, default=10_000)
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    observation_space = gym.make(args.env).observation_space
    episode_length = gym.spec(args.env).max_episode_steps or 200
    action_space = spaces.Box(-1, 1, (4,), np.float32)
    steps = synthetic_steps(observation_space, args.transitions, episode_length, args.seed)
    results = {}
    for cls in (DictReplayBuffer, FrameOnceDictReplayBuffer):
        buffer = cls(args.transitions, observation_space, action_space, device="cpu", n_envs=1)
        results[cls.__name__] = measure(buffer, steps, args.samples)

    shapes = ", ".join(f"{key} {space.shape} {space.dtype}" for key, space in observation_space.spaces.items())
    print(f"{args.env}: {shapes}; {args.transitions} transitions, episodes of {episode_length} steps\n")
    print("| buffer | bytes/transition | 1M transitions (GB) | add (µs) | sample(256) (ms) |")
    print("|---|---:|---:|---:|---:|")
    for name, result in results.items():
        print(
            f"| {name} | {result['bytes']:,.0f} | {result['bytes'] * 1e6 / 1e9:.2f} | "
            f"{result['add_us']:.1f} | {result['sample_ms']:.2f} |"
        )
    reference, frame_once = results["DictReplayBuffer"], results["FrameOnceDictReplayBuffer"]
    print(
        f"| ratio (FrameOnce / Dict) | {frame_once['bytes'] / reference['bytes']:.3f} | "
        f"{frame_once['bytes'] / reference['bytes']:.3f} | {frame_once['add_us'] / reference['add_us']:.2f} | "
        f"{frame_once['sample_ms'] / reference['sample_ms']:.2f} |"
    )
    verdict = "meets" if frame_once["bytes"] * 1e6 <= TARGET_BYTES else "misses"
    print(
        f"\nFrameOnceDictReplayBuffer {verdict} the target of at most {TARGET_BYTES / 1e9:.0f} GB for 1M transitions."
    )


if __name__ == "__main__":
    main()
