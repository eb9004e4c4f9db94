"""
The memory a two-phase run will allocate, checked against the machine's before anything is written.

A run allocates its replay buffer whole when SAC is made (``numpy.zeros`` of ``sac.buffer_size`` slots: the
system hands the pages out as they are filled, but refuses at once a single allocation larger than its memory and
swap), fills at most ``total_steps`` of its slots, and holds its networks (with their gradients and Adam's two
moments), its target networks and ``n_envs`` envs. :func:`run_memory` estimates each from the observation and
action spaces, the configuration and the probe env the run builds anyway (the networks are built on PyTorch's
``meta`` device: their sizes without their memory), and :func:`check_memory` refuses, in one line naming the
setting to change, a run that the machine cannot hold. The figures are estimates (a run's activations and Python's
own objects come on top); they exist to refuse a typo like ``sac.buffer_size=99999999999999`` in a second, not to
plan a machine.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.vec_env import VecTransposeImage
from torch import nn

from sb3_toc.lab.algorithms import ALGORITHMS
from sb3_toc.lab.builders import features_extractor_kwargs, image_keys
from sb3_toc.lab.presets import Config

#: Bytes per replay slot besides the observations and the action: reward, done and timeout (float32) and the
#: frame-once buffer's flag, with room for the curiosity callback's reward ledger (two float64 per slot).
SLOT_OVERHEAD = 32
#: Bytes PyTorch holds per trained parameter (float32 weight, gradient and Adam's two moments).
TRAINED_PARAMETER_BYTES = 16


@dataclass(frozen=True)
class RunMemory:
    """
    What a run allocates, in bytes.

    :param buffer_capacity: the replay buffer's arrays, every slot (allocated when SAC is made)
    :param buffer_filled: the part of them the run fills (at most ``total_steps`` slots)
    :param networks: SAC's and the curiosity module's networks, their training state and their target copies
    :param envs: the envs stepped together (each as much as the probe env took)
    :param algo: the algorithm, whose group holds the buffer's size (on-policy: its rollout buffer's ``n_steps``)
    """

    buffer_capacity: int
    buffer_filled: int
    networks: int
    envs: int
    algo: str = "sac"

    @property
    def needed(self) -> int:
        """:return: the bytes in use once the buffer is full: the filled slots, the networks and the envs"""
        return self.buffer_filled + self.networks + self.envs


def gigabytes(size: float) -> str:
    """:return: a size in bytes in the unit that reads best, e.g. ``"7.1 GB"``, ``"6.47 TB"``, ``"1.44 MB"``"""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size / 1e6:.3g} MB"


def space_bytes(space: spaces.Space) -> int:
    """:return: the bytes of one observation or action of ``space`` as a buffer stores it"""
    if isinstance(space, spaces.Dict):
        return sum(space_bytes(subspace) for subspace in space.spaces.values())
    if isinstance(space, spaces.Discrete):
        return 8
    shape = space.shape if space.shape is not None else ()
    dtype = np.dtype(space.dtype if space.dtype is not None else np.float32)
    return int(np.prod(shape, dtype=np.float64)) * dtype.itemsize


def slot_bytes(observation_space: spaces.Space, action_space: spaces.Space) -> int:
    """
    :return: the bytes of one replay slot: the observation, the next one (the frame-once buffer of ``Dict``
        observations stores each image frame once), the action (float32) and :data:`SLOT_OVERHEAD`
    """
    observation = space_bytes(observation_space)
    if isinstance(observation_space, spaces.Dict):
        images = image_keys(observation_space)
        next_observation = observation - sum(space_bytes(observation_space[key]) for key in images)
    else:
        next_observation = observation
    action = int(np.prod(action_space.shape or (1,), dtype=np.float64)) * 4
    return observation + next_observation + action + SLOT_OVERHEAD


def parameter_count(build: Callable[[], nn.Module]) -> int:
    """:return: the number of parameters of the module ``build()`` makes, made on the ``meta`` device (no memory)"""
    with th.device("meta"):
        module = build()
    return sum(parameter.numel() for parameter in module.parameters())


def _mlp_count(sizes: list[int]) -> int:
    return sum(inputs * outputs + outputs for inputs, outputs in zip(sizes[:-1], sizes[1:]))


def _as_sb3_sees_it(space: spaces.Space) -> spaces.Space:
    """:return: ``space`` with channel-last images made channel-first, as SB3's ``VecTransposeImage`` gives SAC them"""
    if isinstance(space, spaces.Dict):
        return spaces.Dict({key: _as_sb3_sees_it(subspace) for key, subspace in space.spaces.items()})
    if is_image_space(space, check_channels=False) and not is_image_space_channels_first(space):
        return VecTransposeImage.transpose_space(space)
    return space


def network_parameters(
    observation_space: spaces.Space, action_space: spaces.Space, config: Config, algo: str = "sac"
) -> tuple[int, int]:
    """
    :param algo: the algorithm (:func:`~sb3_toc.lab.builders.make_model`'s networks)
    :return: the parameters SAC trains (its shared encoder, the actor's head and the twin critics) and those of its
        target copies (encoder and critics), for the networks :func:`~sb3_toc.lab.builders.make_sac` builds; for another
        algorithm, its networks' (TD3: an encoder each for the actor and the critics, and their targets; PPO, A2C:
        one encoder, the actor and the critic; DQN, QR-DQN: the Q-network and its target)
    """
    from sb3_toc.sac import ImageTouchExtractor

    observation_space = _as_sb3_sees_it(observation_space)
    kwargs = features_extractor_kwargs(observation_space, config)
    features = {}

    def extractor() -> nn.Module:
        module = ImageTouchExtractor(observation_space, **kwargs)
        features["dim"] = module.features_dim
        return module

    encoder = parameter_count(extractor)
    discrete = isinstance(action_space, spaces.Discrete)
    actions = int(action_space.n) if discrete else int(np.prod(action_space.shape or (1,)))  # type: ignore[attr-defined]
    hidden = [int(size) for size in config["policy"]["net_arch"]]
    if algo in ("dqn", "qrdqn"):
        quantiles = 200 if algo == "qrdqn" else 1  # QR-DQN's default n_quantiles
        q_network = encoder + _mlp_count([features["dim"], *hidden, actions * quantiles])
        return q_network, q_network
    if algo in ("ppo", "a2c"):
        return encoder + _mlp_count([features["dim"], *hidden, actions]) + _mlp_count([features["dim"], *hidden, 1]), 0
    critics = 2 * _mlp_count([features["dim"] + actions, *hidden, 1])
    if algo == "td3":
        actor = encoder + _mlp_count([features["dim"], *hidden, actions])
        return actor + encoder + critics, actor + encoder + critics
    actor = _mlp_count([features["dim"], *hidden]) + 2 * _mlp_count([hidden[-1], actions])
    return encoder + actor + critics, encoder + critics


def run_memory(
    observation_space: spaces.Space,
    action_space: spaces.Space,
    config: Config,
    total_steps: int,
    n_envs: int,
    env_bytes: int,
    curiosity: Callable[[], nn.Module] | None = None,
) -> RunMemory:
    """
    :param observation_space: one env's observation space
    :param action_space: its action space
    :param config: the run's resolved configuration
    :param total_steps: the run's env steps (the most slots it fills)
    :param n_envs: the envs stepped together
    :param env_bytes: what one env takes (the probe env's growth of the process)
    :param curiosity: builds the curiosity module (``None``: plain SAC)
    :return: the estimate
    """
    slot = slot_bytes(observation_space, action_space)
    algo = next(group for group in config if group in ALGORITHMS)
    # An on-policy algorithm's rollout buffer holds n_steps x n_envs transitions (one observation each).
    on_policy = ALGORITHMS[algo].on_policy
    capacity = int(config[algo]["n_steps"]) * n_envs if on_policy else int(config[algo]["buffer_size"])
    trained, targets = network_parameters(observation_space, action_space, config, algo)
    if curiosity is not None:
        trained += parameter_count(curiosity)
    return RunMemory(
        algo=algo,
        buffer_capacity=capacity * slot,
        buffer_filled=capacity * slot if on_policy else min(capacity, total_steps) * slot,
        networks=trained * TRAINED_PARAMETER_BYTES + targets * 4,
        envs=n_envs * env_bytes,
    )


def machine_memory() -> tuple[int | None, int | None]:
    """
    :return: the memory available now (``MemAvailable``) and the most a single allocation may take (memory and
        swap), in bytes, from ``/proc/meminfo``; elsewhere the physical memory for both; ``None`` where unknown
    """
    try:
        with open("/proc/meminfo") as file:
            fields = {line.split(":")[0]: int(line.split()[1]) * 1024 for line in file if len(line.split()) >= 2}
    except (OSError, ValueError):
        fields = {}
    if "MemAvailable" in fields and "MemTotal" in fields:
        return fields["MemAvailable"], fields["MemTotal"] + fields.get("SwapTotal", 0)
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None, None
    return physical, physical


def process_memory() -> int:
    """:return: this process's resident memory in bytes (0 where ``/proc/self/statm`` is missing)"""
    try:
        with open("/proc/self/statm") as file:
            return int(file.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return 0


def check_memory(
    memory: RunMemory,
    total_steps: int,
    n_envs: int,
    machine: tuple[int | None, int | None] | None = None,
) -> None:
    """
    Refuse a run the machine cannot hold.

    :param memory: the run's estimate (:func:`run_memory`)
    :param total_steps: the run's env steps (for the message)
    :param n_envs: its envs (for the message)
    :param machine: (available, largest allocation) in bytes (``None``: :func:`machine_memory`)
    :raises ValueError: in one line, naming what is too large and what the machine has
    """
    available, largest = machine_memory() if machine is None else machine
    if largest is not None and memory.buffer_capacity > largest:
        raise ValueError(
            f"{memory.algo}.buffer_size allocates {gigabytes(memory.buffer_capacity)} for its replay buffer, more than "
            f"this machine's {gigabytes(largest)} (memory and swap): lower {memory.algo}.buffer_size (this run fills "
            f"at most {total_steps:,} slots, {gigabytes(memory.buffer_filled)})"
        )
    if available is not None and memory.needed > available:
        if ALGORITHMS[memory.algo].on_policy:
            buffer_name = f"rollout buffer ({memory.algo}.n_steps x --n-envs)"
        else:
            buffer_name = f"replay buffer ({memory.algo}.buffer_size, the steps)"
        parts: Mapping[str, int] = {
            buffer_name: memory.buffer_filled,
            "networks (policy.*, curiosity.*)": memory.networks,
            f"{n_envs} env(s) (--n-envs)": memory.envs,
        }
        largest_part = max(parts, key=lambda name: parts[name])
        listed = ", ".join(f"{name} {gigabytes(size)}" for name, size in parts.items())
        raise ValueError(
            f"this run needs about {gigabytes(memory.needed)} ({listed}) but the machine has "
            f"{gigabytes(available)} available: make the {largest_part.split(' (')[0]} smaller"
        )
