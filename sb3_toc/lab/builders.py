"""
What a resolved configuration (:mod:`sb3_toc.lab.presets`) builds: the run's model (:func:`make_model`, SAC's
:func:`make_sac`) and its networks' inputs (:func:`features_extractor_kwargs`), and the curiosity module's, wrapper's
and callback's arguments (:func:`curiosity_kwargs`, :func:`wrapper_kwargs`, :func:`make_curiosity_callback`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from sb3_toc.callback import CuriosityCallback
from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.lab.algorithms import algorithm
from sb3_toc.lab.presets import Config
from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.compact import CompactReplayBuffer
from sb3_toc.sac.algorithm import SharedEncoderSAC


def image_keys(space: spaces.Dict) -> list[str]:
    """:return: the keys of ``space`` that hold images (SB3's ``is_image_space``, the channels not checked)"""
    return [
        key
        for key, value in space.spaces.items()
        if is_image_space(value, check_channels=False, normalized_image=False)
    ]


def features_extractor_kwargs(observation_space: spaces.Space, config: Config) -> dict[str, Any]:
    """
    :param observation_space: what SAC observes
    :param config: a resolved configuration
    :return: the arguments of SAC's :class:`~sb3_toc.sac.ImageTouchExtractor` (``policy.input``'s keys)
    :raises ValueError: if the observation lacks what ``policy.input`` reads
    """
    policy = config["policy"]
    extractor_kwargs: dict[str, Any] = {
        "cnn_channels": tuple(policy["cnn_channels"]),
        "cnn_output_dim": int(policy["cnn_output_dim"]),
        "bf16": bool(config["torch"]["bf16"]),
    }
    if policy["input"] == "state" and isinstance(observation_space, spaces.Dict):
        if "state" not in observation_space.spaces:
            raise ValueError(
                f"policy.input='state' but the observation has no 'state' key ({list(observation_space.spaces)}):"
                f" use a state env (e.g. MiniTouch/OpeningState-v3) or policy.input='image' / 'image+touch'"
            )
        extractor_kwargs["keys"] = ["state"]
    if policy["input"] == "image" and isinstance(observation_space, spaces.Dict):
        images = image_keys(observation_space)
        if not images:
            raise ValueError(
                f"policy.input='image' but the observation has no image key ({list(observation_space.spaces)}): "
                f"set policy.input='image+touch' to read every key"
            )
        extractor_kwargs["keys"] = images
    return extractor_kwargs


def policy_kwargs(observation_space: spaces.Space, config: Config) -> dict[str, Any]:
    """
    :return: the ``policy`` group's networks as SB3's ``policy_kwargs``: ``net_arch`` hidden layers with LeakyReLU
        over :class:`~sb3_toc.sac.ImageTouchExtractor`'s features of ``policy.input``
        (:func:`features_extractor_kwargs`)
    """
    return {
        "net_arch": list(config["policy"]["net_arch"]),
        "activation_fn": nn.LeakyReLU,
        "features_extractor_kwargs": features_extractor_kwargs(observation_space, config),
    }


def replay_buffer_class(observation_space: spaces.Space) -> type:
    """
    :return: the replay buffer of an off-policy model: ``Dict`` observations the frame-once buffer, others SB3's;
        both pickle their filled slots only
    """
    return FrameOnceDictReplayBuffer if isinstance(observation_space, spaces.Dict) else CompactReplayBuffer


def make_sac(
    env: VecEnv,
    config: Config,
    seed: int | None = None,
    device: str = "auto",
    tensorboard_log: str | None = None,
    verbose: int = 0,
) -> SharedEncoderSAC:
    """
    :param env: the training envs (``Dict`` observations use the frame-once replay buffer, others SB3's, pickled
        with the filled slots only as the frame-once one is)
    :param config: a resolved configuration (:func:`resolve_config`)
    :param seed: the model's seed
    :param device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``
    :param tensorboard_log: TensorBoard folder
    :param verbose: SB3 verbosity
    :return: the SAC model
    """
    return SharedEncoderSAC(
        "SharedEncoderPolicy",
        env,
        replay_buffer_class=replay_buffer_class(env.observation_space),
        policy_kwargs=policy_kwargs(env.observation_space, config),
        seed=seed,
        device=device,
        tensorboard_log=tensorboard_log,
        verbose=verbose,
        **config["sac"],
    )


def make_model(
    algo: str,
    env: VecEnv,
    config: Config,
    seed: int | None = None,
    device: str = "auto",
    tensorboard_log: str | None = None,
    verbose: int = 0,
) -> BaseAlgorithm:
    """
    The run's model: :func:`make_sac` for SAC; another algorithm (:mod:`sb3_toc.lab.algorithms`) with its group's
    arguments and the ``policy`` group's networks: ``net_arch`` hidden layers with LeakyReLU (for PPO and A2C, both
    the actor's and the critic's) over :class:`~sb3_toc.sac.ImageTouchExtractor`'s features of ``policy.input``, the
    replay buffer (off-policy) :func:`make_sac`'s.

    :param algo: the algorithm
    :param env: the training envs
    :param config: a resolved configuration of that algorithm (:func:`resolve_config`)
    :param seed: the model's seed
    :param device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``
    :param tensorboard_log: TensorBoard folder
    :param verbose: SB3 verbosity
    :return: the model
    """
    if algo == "sac":
        return make_sac(env, config, seed=seed, device=device, tensorboard_log=tensorboard_log, verbose=verbose)
    from sb3_toc.sac import ImageTouchExtractor

    item = algorithm(algo)
    arguments = dict(config[algo])
    if not item.on_policy:
        arguments["replay_buffer_class"] = replay_buffer_class(env.observation_space)
    noise = arguments.pop("action_noise", 0.0)
    if noise:
        actions = int(env.action_space.shape[0])  # type: ignore[index]
        arguments["action_noise"] = NormalActionNoise(np.zeros(actions), float(noise) * np.ones(actions))
    policy = "MultiInputPolicy" if isinstance(env.observation_space, spaces.Dict) else "MlpPolicy"
    return item.cls(
        policy,
        env,
        policy_kwargs={
            **policy_kwargs(env.observation_space, config),
            "features_extractor_class": ImageTouchExtractor,
        },
        seed=seed,
        device=device,
        tensorboard_log=tensorboard_log,
        verbose=verbose,
        **arguments,
    )


def curiosity_kwargs(config: Config) -> dict[str, Any]:
    """
    :param config: a resolved configuration
    :return: the network sizes and observation keys to pass to :func:`sb3_toc.make_curiosity`
    """
    values = config["curiosity"]
    kwargs = {
        "features_dim": int(values["features_dim"]),
        "hidden_dims": tuple(values["hidden_dims"]),
        "cnn_channels": tuple(values["cnn_channels"]),
        "vision_key": values["vision_key"],
        "touch_key": values["touch_key"],
        "normalize_reward": values["normalize_reward"],
    }
    # None: the method's default (make_curiosity's features=None; a forward_weight only for the methods with one).
    kwargs["features"] = values.get("features")
    if values.get("forward_weight") is not None:
        kwargs["forward_weight"] = float(values["forward_weight"])
    return kwargs


def wrapper_kwargs(config: Config) -> dict[str, Any]:
    """
    :param config: a resolved configuration
    :return: the exploration's reward mode and weights, for :class:`~sb3_toc.CuriosityWrapper`
    """
    values = config["curiosity"]
    return {key: values[key] for key in ("reward_mode", "extrinsic_coef", "intrinsic_coef")}


def make_curiosity_callback(
    curiosity: CuriosityModule, config: Config, verbose: int = 0, algo: str = "sac"
) -> CuriosityCallback:
    """
    :param curiosity: the module (built with :func:`curiosity_kwargs`)
    :param config: a resolved configuration
    :param verbose: verbosity
    :param algo: the run's algorithm: on an on-policy one, ``callback.episodic=False`` means two value heads (a
        non-episodic intrinsic return beside the task's, :mod:`sb3_toc.intrinsic_value`), ``True`` one
    :return: the callback that trains it and keeps the replay rewards fresh
    """
    extra = {"two_value_heads": not config["callback"]["episodic"]} if algorithm(algo).on_policy else {}
    return CuriosityCallback(curiosity, verbose=verbose, **config["callback"], **extra)
