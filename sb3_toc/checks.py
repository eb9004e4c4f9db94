"""What :class:`~sb3_toc.CuriosityCallback` checks: its arguments, and the model it trains beside, before a step."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.wrapper import CuriosityWrapper


def check_arguments(
    curiosity: Any, episodic: Any, learning_rate: float, positive: Mapping[str, int], non_negative: Mapping[str, int]
) -> None:
    """
    :param curiosity: a module, or ``None``
    :param episodic: ``True``, ``False`` or ``None``
    :param learning_rate: the module's learning rate
    :param positive: the sizes that must be at least 1, by name
    :param non_negative: the counts that must be at least 0, by name
    :raises ValueError: naming the first bad value and what is accepted
    """
    if episodic is not None and not isinstance(episodic, bool):
        raise ValueError(f"episodic must be True, False or None (the model's default), got {episodic!r}")
    if curiosity is not None and not isinstance(curiosity, CuriosityModule):
        raise ValueError(
            f"curiosity must be a CuriosityModule (see make_curiosity) or None (the module of the first env's "
            f"CuriosityWrapper), got {type(curiosity)}"
        )
    for name, value in positive.items():
        if value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value}")
    for name, value in non_negative.items():
        if value < 0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    if not learning_rate > 0:
        raise ValueError(f"learning_rate must be positive, got {learning_rate}")


def check_model(model: BaseAlgorithm, curiosity: CuriosityModule, training_env: VecEnv) -> None:
    """
    The checks every model gets.

    :raises ValueError: under VecNormalize, for a model observation space that is not the module's, or if an env is
        not wrapped in :class:`~sb3_toc.CuriosityWrapper`
    """
    if model.get_vec_normalize_env() is not None:
        raise ValueError(
            "CuriosityCallback does not support VecNormalize: the curiosity modules normalise their own "
            "rewards (normalize_reward) and RND its observations; remove the VecNormalize wrapper"
        )
    if model.observation_space != curiosity.model_observation_space:
        raise ValueError(
            f"the model's observation space {model.observation_space} is not the one the curiosity module "
            f"expects, {curiosity.model_observation_space} (the env's {curiosity.observation_space} "
            f"with channel-last images transposed, as SB3 does): build the module on the training env's space"
        )
    wrapped = training_env.env_is_wrapped(CuriosityWrapper)
    if not all(wrapped):
        raise ValueError(f"every training env must be wrapped in CuriosityWrapper, got env_is_wrapped={wrapped}")


def check_replay_buffer(model: BaseAlgorithm, episodic: bool) -> ReplayBuffer:
    """
    :return: an off-policy model's replay buffer
    :raises ValueError: for a model without a ``ReplayBuffer``, a ``HerReplayBuffer``, or a non-episodic curiosity on
        a buffer that does not store time-outs
    """
    buffer = getattr(model, "replay_buffer", None)
    if not isinstance(buffer, ReplayBuffer):
        raise ValueError(
            f"CuriosityCallback needs an off-policy model with a ReplayBuffer (SAC, TD3, ...), "
            f"got {type(model).__name__} with {type(buffer).__name__}"
        )
    if isinstance(buffer, HerReplayBuffer):
        raise ValueError(
            "CuriosityCallback does not support HerReplayBuffer: HER relabels sampled transitions with the env's "
            "compute_reward, so its relabelled transitions would carry no intrinsic reward and the stored ones no "
            "task reward (a silent mix); use a ReplayBuffer / DictReplayBuffer, or HER without curiosity"
        )
    if not episodic and not getattr(buffer, "handle_timeout_termination", False):
        raise ValueError(
            "a non-episodic curiosity (episodic=False) stores terminations as time-outs, which needs a replay "
            "buffer with handle_timeout_termination=True (SB3's default); or pass episodic=True"
        )
    return buffer


def check_on_policy(model: BaseAlgorithm, episodic: bool | None, two_value_heads: bool) -> None:
    """
    :raises ValueError: for ``episodic=False`` on an on-policy model with one critic, whose returns are computed
        within episodes, or ``episodic=True`` with two value heads, whose intrinsic return is non-episodic
    """
    if episodic is False and not two_value_heads:
        raise ValueError(
            f"episodic=False (a non-episodic intrinsic return) on {type(model).__name__} needs two_value_heads=True "
            f"(a critic of its own for it): with one critic the returns and advantages are computed within episodes; "
            f"pass two_value_heads=True, or episodic=True or None"
        )
    if episodic is True and two_value_heads:
        raise ValueError(
            "episodic=True with two value heads: their intrinsic return is non-episodic (RND's); pass "
            "two_value_heads=False for an episodic intrinsic return mixed into the task's, or leave episodic None"
        )


def check_two_value_heads(two_value_heads: bool | None, intrinsic_gamma: float) -> None:
    """:raises ValueError: for a ``two_value_heads`` that is not ``None`` or a bool, or a discount outside [0, 1)"""
    if two_value_heads is not None and not isinstance(two_value_heads, bool):
        raise ValueError(f"two_value_heads must be True, False or None (for RND), got {two_value_heads!r}")
    if (
        isinstance(intrinsic_gamma, bool)
        or not isinstance(intrinsic_gamma, (int, float))
        or not (0.0 <= intrinsic_gamma < 1.0)
    ):
        raise ValueError(f"intrinsic_gamma must be a number in [0, 1), got {intrinsic_gamma!r}")


def check_wrapped_module(curiosity: CuriosityModule, training_env: VecEnv) -> None:
    """
    Warn, in one line, when a callback given its module trains another than the one its envs'
    :class:`~sb3_toc.CuriosityWrapper` holds (in-process envs: another object; envs in subprocesses, whose modules are
    copies: another method): the callback rewards with its own, and the wrappers' module, which a user may read,
    stays untrained.
    """
    indices = [index for index, flag in enumerate(training_env.env_is_wrapped(CuriosityWrapper)) if flag]
    if not indices:
        return
    base = training_env
    while isinstance(base, VecEnvWrapper):
        base = base.venv
    if isinstance(base, DummyVecEnv):
        modules = training_env.get_attr("curiosity", indices)
        others = [index for index, module in zip(indices, modules) if module is not curiosity]
        what = "another module"
    else:
        methods = training_env.get_attr("curiosity_method", indices)
        others = [index for index, method in zip(indices, methods) if method != curiosity.name]
        what = f"a module of another method than {curiosity.name!r}"
    if others:
        warnings.warn(
            f"the CuriosityCallback trains and rewards with its own module, not the one its envs' CuriosityWrapper "
            f"holds (envs {others} hold {what}, which stays untrained): give the callback the wrapper's module, or "
            f"none (CuriosityCallback() takes the wrapper's)",
            stacklevel=3,
        )
