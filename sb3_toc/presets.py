"""
Training presets: every hyper-parameter of an image SAC + curiosity run in one place.

* ``"paper"``: the paper's SAC table (Adam, learning rate 3e-5, minibatch 128, reward scale 100,
  replay buffer 1e6, two hidden layers of 128 with LeakyReLU, discount 0.99) and its encoder (four
  convolutions, 256 features) for both SAC and the curiosity module; one gradient step per env step.
  Meant for CUDA: on a 2-core CPU it runs at a few env steps per second (see the README).
* ``"cpu"``: sized for a 2-core machine. What differs from ``"paper"``, and why:

  - the encoders are the paper's first two convolutions at half width (16 and 32 channels) with 128
    features, for SAC and for the curiosity module: a forward + backward pass over 64 frames costs
    about 6 ms instead of 60 ms;
  - minibatch 64 and one SAC gradient step per **two** env steps (``train_freq=2``), one curiosity
    update per four env steps;
  - learning rate 3e-4 (SB3's default; the paper's 3e-5 is for 1M-step runs), reward scale 1 with
    the entropy coefficient tuned automatically (the intrinsic reward is already normalised to unit
    std), replay buffer of 100k frames stored once (:class:`~sb3_toc.FrameOnceDictReplayBuffer`);
  - the stored intrinsic rewards are refreshed every 10k steps (the staleness bound of
    :class:`~sb3_toc.CuriosityCallback`).

Both presets use :class:`~sb3_toc.SharedEncoderSAC` (one critic-trained encoder, read detached by
the actor). A configuration is a nested dict ``{"sac": ..., "policy": ..., "curiosity": ...,
"callback": ..., "adapt": ...}``; :func:`resolve_config` applies overrides to a preset and checks
their names, :func:`make_sac` and :func:`make_curiosity_callback` build the pieces from it.
"adapt" holds the two values the paper changes for the downstream phase: the entropy coefficient
and the learning rate.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from sb3_toc.buffers import FrameOnceDictReplayBuffer
from sb3_toc.callback import CuriosityCallback
from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.networks import LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS
from sb3_toc.sac import SharedEncoderSAC

Config = dict[str, dict[str, Any]]

_PAPER: Config = {
    "sac": {
        "learning_rate": 3e-5,
        "buffer_size": 1_000_000,
        "batch_size": 128,
        "learning_starts": 1_000,
        "train_freq": 1,
        "gradient_steps": 1,
        "gamma": 0.99,
        "tau": 0.005,
        "ent_coef": "auto",
        "reward_scale": 100.0,
    },
    "policy": {"net_arch": [128, 128], "cnn_channels": list(PAPER_CNN_CHANNELS), "cnn_output_dim": 256},
    "curiosity": {"features_dim": 256, "hidden_dims": [128, 128], "cnn_channels": list(PAPER_CNN_CHANNELS)},
    "callback": {
        "learning_rate": 1e-4,
        "batch_size": 128,
        "train_freq": 1,
        "gradient_steps": 1,
        "learning_starts": 1_000,
        "refresh_freq": 10_000,
        "refresh_batch_size": 512,
    },
    "adapt": {"ent_coef": 0.01, "learning_rate": 3e-5},
    "torch": {"num_threads": None},
}

_CPU: Config = {
    "sac": {
        **_PAPER["sac"],
        "learning_rate": 3e-4,
        "buffer_size": 100_000,
        "batch_size": 64,
        "train_freq": 2,
        "tau": 0.01,
        "reward_scale": 1.0,
    },
    "policy": {"net_arch": [128, 128], "cnn_channels": list(LIGHT_CNN_CHANNELS), "cnn_output_dim": 128},
    "curiosity": {"features_dim": 128, "hidden_dims": [128, 128], "cnn_channels": list(LIGHT_CNN_CHANNELS)},
    "callback": {**_PAPER["callback"], "batch_size": 64, "train_freq": 4},
    "adapt": {"ent_coef": 0.01, "learning_rate": 3e-4},
    "torch": {"num_threads": None},
}

#: The presets by name (read-only; :func:`preset_config` returns a copy to modify).
PRESETS: Mapping[str, Mapping[str, Mapping[str, Any]]] = MappingProxyType({"cpu": _CPU, "paper": _PAPER})


def preset_config(name: str) -> Config:
    """
    :param name: ``"cpu"`` or ``"paper"``
    :return: a deep copy of the preset's configuration
    :raises ValueError: for an unknown preset
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}: accepted are {list(PRESETS)}")
    return copy.deepcopy({group: dict(values) for group, values in PRESETS[name].items()})


def resolve_config(name: str, overrides: Mapping[str, Any] | None = None) -> Config:
    """
    A preset with some values replaced.

    .. code-block:: python

        config = resolve_config("cpu", {"sac.batch_size": 128, "callback.refresh_freq": None})

    :param name: the preset
    :param overrides: ``"group.key"`` -> value, for keys the preset has
    :return: the resolved configuration
    :raises ValueError: for an unknown preset, group or key
    """
    config = preset_config(name)
    for dotted, value in (overrides or {}).items():
        group, _, key = dotted.partition(".")
        if group not in config or key not in config[group]:
            accepted = [f"{g}.{k}" for g, values in config.items() for k in values]
            raise ValueError(f"unknown configuration key {dotted!r}: accepted are {accepted}")
        config[group][key] = value
    return config


def apply_torch_settings(config: Config) -> int:
    """
    Apply ``config["torch"]``: ``num_threads`` (``None``: PyTorch's default, one per physical core).

    :param config: a resolved configuration
    :return: the number of threads PyTorch uses
    """
    threads = config["torch"]["num_threads"]
    if threads is not None:
        if int(threads) < 1:
            raise ValueError(f"torch.num_threads must be a positive integer or None, got {threads}")
        th.set_num_threads(int(threads))
    return th.get_num_threads()


def make_sac(
    env: VecEnv,
    config: Config,
    seed: int | None = None,
    device: str = "auto",
    tensorboard_log: str | None = None,
    verbose: int = 0,
) -> SharedEncoderSAC:
    """
    :param env: the training envs (``Dict`` observations use the frame-once replay buffer)
    :param config: a resolved configuration (:func:`resolve_config`)
    :param seed: the model's seed
    :param device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``
    :param tensorboard_log: TensorBoard folder
    :param verbose: SB3 verbosity
    :return: the SAC model
    """
    policy = config["policy"]
    policy_kwargs = {
        "net_arch": list(policy["net_arch"]),
        "activation_fn": nn.LeakyReLU,
        "features_extractor_kwargs": {
            "cnn_channels": tuple(policy["cnn_channels"]),
            "cnn_output_dim": int(policy["cnn_output_dim"]),
        },
    }
    buffer_class = FrameOnceDictReplayBuffer if isinstance(env.observation_space, spaces.Dict) else None
    return SharedEncoderSAC(
        "SharedEncoderPolicy",
        env,
        replay_buffer_class=buffer_class,
        policy_kwargs=policy_kwargs,
        seed=seed,
        device=device,
        tensorboard_log=tensorboard_log,
        verbose=verbose,
        **config["sac"],
    )


def curiosity_kwargs(config: Config) -> dict[str, Any]:
    """
    :param config: a resolved configuration
    :return: the network sizes to pass to :func:`sb3_toc.make_curiosity`
    """
    values = config["curiosity"]
    return {
        "features_dim": int(values["features_dim"]),
        "hidden_dims": tuple(values["hidden_dims"]),
        "cnn_channels": tuple(values["cnn_channels"]),
    }


def make_curiosity_callback(curiosity: CuriosityModule, config: Config, verbose: int = 0) -> CuriosityCallback:
    """
    :param curiosity: the module (built with :func:`curiosity_kwargs`)
    :param config: a resolved configuration
    :param verbose: verbosity
    :return: the callback that trains it and keeps the replay rewards fresh
    """
    return CuriosityCallback(curiosity, verbose=verbose, **config["callback"])
