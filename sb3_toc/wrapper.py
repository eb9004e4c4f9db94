"""The env side of curiosity: :class:`CuriosityWrapper` keeps the task reward and says how to mix it."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym

from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.curiosity.factory import make_curiosity
from sb3_toc.replay.ledger import (
    EXTRINSIC_COEF_KEY,
    EXTRINSIC_REWARD_KEY,
    INTRINSIC_COEF_KEY,
    REWARD_MODES,
    mix_rewards,
    reward_coefficients,
)

__all__ = [
    "EXTRINSIC_COEF_KEY",
    "EXTRINSIC_REWARD_KEY",
    "INTRINSIC_COEF_KEY",
    "REWARD_MODES",
    "CuriosityWrapper",
    "reward_coefficients",
]


class CuriosityWrapper(gym.Wrapper):
    """
    Prepare an env for curiosity-driven training with :class:`sb3_toc.CuriosityCallback`.

    Observations pass through unchanged. Each step records the env's own reward as
    ``info["extrinsic_reward"]`` and the weights of the two rewards as ``info["extrinsic_coef"]`` and
    ``info["intrinsic_coef"]``, and returns ``extrinsic_coef * extrinsic_reward`` as the reward. The
    callback adds ``intrinsic_coef * intrinsic_reward`` before the transition is stored: the
    intrinsic reward needs the module that the callback trains, on the model's device, batched over
    the envs (so it also works in ``SubprocVecEnv`` workers, which hold no module).

    Reward modes: ``"intrinsic"`` (exploration phase: intrinsic only), ``"extrinsic"`` (task
    reward only) and ``"mixed"`` (``extrinsic_coef * r_e + intrinsic_coef * r_i``). To switch phases
    during training, call :meth:`sb3_toc.CuriosityCallback.set_reward_mode`: it sets the mode of every
    wrapped env (this class's :meth:`set_reward_mode`, for the new transitions) and relabels the stored
    ones from its reward ledger, the one home of the env's rewards.

    .. code-block:: python

        curiosity = make_curiosity("toc", env.observation_space, env.action_space)
        env = CuriosityWrapper(env, curiosity, vision_key="image", touch_key="touch")

    :param env: the env to wrap
    :param curiosity: the module that will reward this env (its spaces must be the env's), or a method name
        (``"toc"``, ``"rnd"``, ...) to build one with :func:`sb3_toc.make_curiosity` on the env's spaces, as a
        YAML configuration (rl-zoo3's ``env_wrapper``) gives it; a :class:`~sb3_toc.CuriosityCallback` made
        without a module then trains the one of the first env
    :param curiosity_kwargs: the method's arguments when ``curiosity`` is a name (``features``, ``forward_weight``,
        ``cnn_channels``, ...)
    :param vision_key: if given, checked against the module's vision key
    :param touch_key: if given, checked against the module's touch key
    :param reward_mode: ``"intrinsic"``, ``"extrinsic"`` or ``"mixed"``
    :param extrinsic_coef: weight of the env's reward in ``"mixed"`` mode
    :param intrinsic_coef: weight of the intrinsic reward in ``"mixed"`` mode
    """

    def __init__(
        self,
        env: gym.Env,
        curiosity: CuriosityModule | str,
        vision_key: str | None = None,
        touch_key: str | None = None,
        reward_mode: str = "intrinsic",
        extrinsic_coef: float = 1.0,
        intrinsic_coef: float = 1.0,
        curiosity_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(env)
        if isinstance(curiosity, str):
            keys = {name: key for name, key in (("vision_key", vision_key), ("touch_key", touch_key)) if key}
            curiosity = make_curiosity(
                curiosity, env.observation_space, env.action_space, **keys, **dict(curiosity_kwargs or {})
            )
        elif curiosity_kwargs:
            raise ValueError("curiosity_kwargs apply to a curiosity given by name: build the module with them instead")
        if not isinstance(curiosity, CuriosityModule):
            raise ValueError(
                f"curiosity must be a CuriosityModule (see make_curiosity) or a method name, got {type(curiosity)}"
            )
        for name, space in (("observation", env.observation_space), ("action", env.action_space)):
            expected = getattr(curiosity, f"{name}_space")
            if space != expected:
                raise ValueError(
                    f"the env's {name} space {space} is not the curiosity module's {expected}: "
                    f"build the module with make_curiosity(method, env.observation_space, env.action_space)"
                )
        keys = list(getattr(env.observation_space, "spaces", {}))
        for role, key, module_key in (
            ("vision_key", vision_key, curiosity.vision_key),
            ("touch_key", touch_key, curiosity.touch_key),
        ):
            if key is None:
                continue
            if key not in keys:
                raise ValueError(f"{role} {key!r} is not in the observation, whose keys are {keys}")
            if key != module_key:
                raise ValueError(
                    f"{role} {key!r} differs from the curiosity module's {module_key!r}: "
                    f"pass {role}={key!r} to make_curiosity"
                )
        self.curiosity_method = curiosity.name
        #: The module (a CuriosityCallback made without one trains the module of the first env's wrapper).
        self.curiosity = curiosity
        self._callback_attached = False
        self._warned_no_callback = False
        self._extrinsic_coef = 0.0
        self._intrinsic_coef = 1.0
        self._reward_mode = "intrinsic"
        self.set_reward_mode(reward_mode, extrinsic_coef, intrinsic_coef)

    @property
    def reward_mode(self) -> str:
        """:return: the current reward mode"""
        return self._reward_mode

    @property
    def extrinsic_coef(self) -> float:
        """:return: the current weight of the env's reward"""
        return self._extrinsic_coef

    @property
    def intrinsic_coef(self) -> float:
        """:return: the current weight of the intrinsic reward"""
        return self._intrinsic_coef

    def set_reward_mode(self, reward_mode: str, extrinsic_coef: float = 1.0, intrinsic_coef: float = 1.0) -> None:
        """
        :param reward_mode: ``"intrinsic"`` (weights 0 and 1), ``"extrinsic"`` (weights 1 and 0)
            or ``"mixed"`` (the weights given)
        :param extrinsic_coef: weight of the env's reward in ``"mixed"`` mode
        :param intrinsic_coef: weight of the intrinsic reward in ``"mixed"`` mode
        """
        self._extrinsic_coef, self._intrinsic_coef = reward_coefficients(reward_mode, extrinsic_coef, intrinsic_coef)
        self._reward_mode = reward_mode

    def attach_callback(self) -> None:
        """Called by :class:`~sb3_toc.CuriosityCallback` when it starts training with this env: it adds the reward."""
        self._callback_attached = True

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """
        :param action: the action
        :return: the env's step, with the reward weighted by ``extrinsic_coef`` and the info
            extended by the extrinsic reward and both weights
        :raises FloatingPointError: if the env's reward is NaN or infinite

        The curiosity reward is the callback's to add: stepped to the end of an episode with a non-zero
        ``intrinsic_coef`` and no :class:`~sb3_toc.CuriosityCallback` attached, the wrapper warns (once) that the
        agent is training on ``extrinsic_coef * r_task`` alone (0 in ``"intrinsic"`` mode).
        """
        observation, reward, terminated, truncated, info = self.env.step(action)
        if not math.isfinite(float(reward)):
            raise FloatingPointError(
                f"the env returned a non-finite reward {reward!r}, which would reach the replay buffer (in every "
                f"reward mode: 0 * nan is nan): fix the env's reward"
            )
        info = {
            **info,
            EXTRINSIC_REWARD_KEY: float(reward),
            EXTRINSIC_COEF_KEY: self._extrinsic_coef,
            INTRINSIC_COEF_KEY: self._intrinsic_coef,
        }
        unrewarded = self._intrinsic_coef and not (self._callback_attached or self._warned_no_callback)
        if (terminated or truncated) and unrewarded:
            self._warned_no_callback = True
            warnings.warn(
                f"CuriosityWrapper ({self.curiosity_method}, reward_mode={self._reward_mode!r}) finished an episode "
                f"without a CuriosityCallback: the rewards it returns are {self._extrinsic_coef:g} x the task reward "
                f"only, with no curiosity reward, which CuriosityCallback adds. Pass "
                f"callback=CuriosityCallback(curiosity) to model.learn(), or reward_mode='extrinsic' to roll out "
                f"on the task reward",
                RuntimeWarning,
                stacklevel=2,
            )
        # The task part of the mix; the callback adds the intrinsic part before the transition is stored.
        return observation, mix_rewards(float(reward), 0.0, self._extrinsic_coef, 0.0), terminated, truncated, info
