"""Build a curiosity module by name: :func:`make_curiosity`."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from gymnasium import spaces

from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.curiosity.disagreement import Disagreement
from sb3_toc.curiosity.e3b import E3B
from sb3_toc.curiosity.icm import ICM
from sb3_toc.curiosity.re3 import RE3
from sb3_toc.curiosity.rnd import RND
from sb3_toc.curiosity.toc import ToC, ToCFuture, ToCPure

#: The curiosity methods by name (read-only).
METHODS: Mapping[str, type[CuriosityModule]] = MappingProxyType(
    {module.name: module for module in (ToC, ToCPure, ToCFuture, ICM, RND, Disagreement, RE3, E3B)}
)


def make_curiosity(
    method: str,
    observation_space: spaces.Space,
    action_space: spaces.Space,
    features: str | None = None,
    **kwargs: Any,
) -> CuriosityModule:
    """
    Build a curiosity module.

    .. code-block:: python

        curiosity = make_curiosity("toc", env.observation_space, env.action_space, forward_weight=0.5)

    :param method: one of :data:`METHODS`: ``"toc"``, ``"toc-pure"``, ``"toc-future"``, ``"icm"``,
        ``"rnd"``, ``"disagreement"``, ``"re3"``, ``"e3b"``
    :param observation_space: the env's observation space
    :param action_space: the env's action space
    :param features: ``"learned"``, ``"random"`` or ``"idf"`` for the methods that take it
        (``None``: the method's default; see each class's ``feature_types``)
    :param kwargs: the method's other parameters (e.g. ``forward_weight``, ``touch_target``,
        ``normalize_touch``, ``vision_key``, ``touch_key``, ``features_dim``, ``normalize_reward``,
        ``intrinsic_scale``); see the classes in :mod:`sb3_toc.curiosity`
    :return: the module, on the CPU (``CuriosityCallback`` moves it to the model's device)
    :raises ValueError: for an unknown method, feature type or parameter (e.g. ``forward_weight`` for ICM), a
        missing observation key, or a method that needs touch on observations without it
    """
    if method not in METHODS:
        raise ValueError(f"unknown curiosity method {method!r}: accepted are {list(METHODS)}")
    module_class = METHODS[method]
    if "reward_scale" in kwargs:
        if "intrinsic_scale" in kwargs:
            raise ValueError("give intrinsic_scale only: reward_scale is its name before 0.2.0")
        warnings.warn(
            "make_curiosity(reward_scale=...) is now intrinsic_scale (reward_scale means SAC's critic-target scale)",
            DeprecationWarning,
            stacklevel=2,
        )
        kwargs["intrinsic_scale"] = kwargs.pop("reward_scale")
    accepted = module_class.parameter_names()
    unknown = sorted(set(kwargs) - set(accepted))
    if unknown:
        raise ValueError(f"{method} takes no parameter {unknown}: it accepts {accepted}")
    if features is not None:
        if not module_class.feature_types:
            raise ValueError(f"{method} takes no features argument, got features={features!r}")
        kwargs["features"] = features
    return module_class(observation_space, action_space, **kwargs)
