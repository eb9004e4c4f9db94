"""
The algorithms a two-phase run trains (``RunSpec.algo``, ``sb3-toc train --algo``): the paper's SAC
(:class:`~sb3_toc.SharedEncoderSAC`) and SB3's TD3, PPO, A2C and DQN, and sb3-contrib's QR-DQN where it is installed.

What the two phases do differs with the kind of algorithm:

* **off-policy** (SAC, TD3, DQN, QR-DQN): the replay buffer is saved at the switch, reloaded and relabelled with the
  task reward, as the paper does for SAC; the downstream learning rate is ``adapt.learning_rate`` (and for SAC the
  entropy coefficient ``adapt.ent_coef``);
* **on-policy** (PPO, A2C): there is no replay buffer; the downstream phase keeps the policy (its actor, its critic
  and their optimizer) and collects fresh rollouts on the task reward, at ``adapt.learning_rate``. The exploration's
  curiosity runs with two value heads when ``callback.episodic`` is false (the presets'), a non-episodic intrinsic
  return beside the task one (:mod:`sb3_toc.intrinsic_value`), and with one, episodic, when it is true.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_toc.lab.settings import (
    BATCH,
    CLOSED_UNIT,
    GRADIENT_STEPS,
    NON_NEGATIVE,
    POSITIVE,
    STEPS,
    Group,
    OffPolicySettings,
    OnPolicySettings,
    accepts,
)

__all__ = [
    "ALGORITHMS",
    "A2CSettings",
    "Algorithm",
    "DQNSettings",
    "PPOSettings",
    "QRDQNSettings",
    "TD3Settings",
    "algorithm",
    "algorithm_names",
]


@dataclass(frozen=True)
class TD3Settings(OffPolicySettings):
    """
    The ``td3`` group: SB3 ``TD3``'s arguments; ``action_noise`` is the std of its Gaussian exploration noise (as a
    fraction of the action range's half-width; 0: none, SB3's default).
    """

    group: ClassVar[str] = "td3"

    policy_delay: int = accepts(STEPS, help="critic updates per actor update")
    target_policy_noise: float = accepts(NON_NEGATIVE, help="std of the noise on the target action")
    target_noise_clip: float = accepts(NON_NEGATIVE, help="the target noise's clip")
    action_noise: float = accepts(
        NON_NEGATIVE,
        help="std of the Gaussian exploration noise, a fraction of the action range's half-width (0: none)",
    )


@dataclass(frozen=True)
class PPOSettings(OnPolicySettings):
    """The ``ppo`` group: SB3 ``PPO``'s arguments (``n_steps`` per env)."""

    group: ClassVar[str] = "ppo"

    batch_size: int = accepts(BATCH, help="minibatch of each gradient step")
    n_epochs: int = accepts(GRADIENT_STEPS, help="passes over a rollout")
    clip_range: float = accepts(POSITIVE, help="PPO's clip of the probability ratio")


@dataclass(frozen=True)
class A2CSettings(OnPolicySettings):
    """The ``a2c`` group: SB3 ``A2C``'s arguments (``n_steps`` per env)."""

    group: ClassVar[str] = "a2c"


@dataclass(frozen=True)
class DQNSettings(OffPolicySettings):
    """The ``dqn`` group: SB3 ``DQN``'s arguments."""

    group: ClassVar[str] = "dqn"

    target_update_interval: int = accepts(STEPS, help="env steps between two target updates")
    exploration_fraction: float = accepts(CLOSED_UNIT, help="share of the run over which epsilon decays")
    exploration_initial_eps: float = accepts(CLOSED_UNIT, help="epsilon at the start")
    exploration_final_eps: float = accepts(CLOSED_UNIT, help="epsilon at the end of its decay")
    max_grad_norm: float = accepts(POSITIVE, help="gradient norm clip")


@dataclass(frozen=True)
class QRDQNSettings(DQNSettings):
    """The ``qrdqn`` group: sb3-contrib ``QRDQN``'s arguments (DQN's)."""

    group: ClassVar[str] = "qrdqn"


@dataclass(frozen=True)
class Algorithm:
    """
    What a run needs to know of an algorithm.

    :param name: its name (``RunSpec.algo``, its group in a configuration)
    :param module: where its class is, ``"module:Class"``
    :param on_policy: whether it learns from rollouts (no replay buffer)
    :param actions: the action spaces it takes
    :param extra: the package extra that brings it (``None``: always installed)
    :param settings: its settings group (:mod:`sb3_toc.lab.presets` holds SAC's)
    """

    name: str
    module: str
    on_policy: bool
    actions: tuple[type[spaces.Space], ...]
    extra: str | None = None
    settings: type[Group] | None = None

    @property
    def cls(self) -> type[BaseAlgorithm]:
        """:return: its class (imports sb3-contrib for QR-DQN)"""
        module, _, attribute = self.module.partition(":")
        return getattr(importlib.import_module(module), attribute)

    @property
    def installed(self) -> bool:
        """:return: whether its package can be imported"""
        return importlib.util.find_spec(self.module.partition(":")[0].split(".")[0]) is not None

    @property
    def action_names(self) -> str:
        """:return: the action spaces it takes, in words"""
        return " or ".join(f"{space.__name__}" for space in self.actions)


#: Every algorithm a run may train, by name.
ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType(
    {
        "sac": Algorithm("sac", "sb3_toc.sac.algorithm:SharedEncoderSAC", False, (spaces.Box,)),
        "td3": Algorithm("td3", "stable_baselines3:TD3", False, (spaces.Box,), settings=TD3Settings),
        "ppo": Algorithm("ppo", "stable_baselines3:PPO", True, (spaces.Box, spaces.Discrete), settings=PPOSettings),
        "a2c": Algorithm("a2c", "stable_baselines3:A2C", True, (spaces.Box, spaces.Discrete), settings=A2CSettings),
        "dqn": Algorithm("dqn", "stable_baselines3:DQN", False, (spaces.Discrete,), settings=DQNSettings),
        "qrdqn": Algorithm(
            "qrdqn", "sb3_contrib:QRDQN", False, (spaces.Discrete,), extra="contrib", settings=QRDQNSettings
        ),
    }
)


def algorithm_names() -> tuple[str, ...]:
    """:return: the algorithms installed here (QR-DQN only with sb3-contrib)"""
    return tuple(name for name, item in ALGORITHMS.items() if item.extra is None or item.installed)


def algorithm(name: str) -> Algorithm:
    """
    :param name: an algorithm's name
    :return: its description
    :raises ValueError: for an unknown one, or one whose package is not installed (naming the extra)
    """
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algo {name!r}: accepted are {list(algorithm_names())}")
    item = ALGORITHMS[name]
    if not item.installed:
        raise ValueError(f"algo {name!r} needs sb3-contrib: pip install 'sb3-toc[{item.extra}]'")
    return item
