"""
The interface every curiosity module implements, and what they share: reading the vision and
touch parts of an observation, checking losses and rewards for NaN / inf, and normalising the
intrinsic reward.
"""

from __future__ import annotations

import inspect
import math
import warnings
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Union

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.normalizer import RunningMeanStd, apply_if_finite
from sb3_toc.curiosity.observation_spaces import model_observation_space, observation_keys

TensorObs = Union[th.Tensor, dict[str, th.Tensor]]
#: The constructor parameters of every module that :meth:`CuriosityModule.parameter_names` leaves out.
_SPACES = ("observation_space", "action_space")

#: Samples seen before the running reward std is used (the reward is not scaled before that).
REWARD_NORM_MIN_COUNT = 64
#: ``normalize_reward``'s values: by the running std (``True`` is ``"std"``), by the running root mean square, centred
#: and by the running std, or none.
REWARD_NORMALIZERS = (True, "std", "rms", "centred", False)


class CuriosityModule(nn.Module, ABC):
    """
    Base class of the intrinsic reward modules.

    A module is fed SB3-style batches: observations as a tensor or a dict of tensors (images
    ``uint8`` channel-first, as stored in the replay buffer) and the buffer's actions (scaled to
    [-1, 1]). :meth:`compute_loss` gives the losses to minimise; :meth:`intrinsic_reward` gives
    the reward of each transition ``(s_t, a_t, s_{t+1})``, optionally normalised by the running
    standard deviation of the rewards seen so far (as in RND and the large-scale curiosity study)
    and multiplied by ``intrinsic_scale``.

    The vision input is ``obs[vision_key]`` for ``Dict`` observations and the whole observation for
    ``Box`` ones; the touch input is ``obs[touch_key]``. Methods that need touch
    (``requires_touch``) reject observation spaces without it. The constructor parameters after the
    two spaces are keyword-only.

    Channel-last ``uint8`` images (``(H, W, C)``, as Gymnasium's image envs and CarRacing give them) are accepted:
    the module is built on the env's space (which :class:`~sb3_toc.CuriosityWrapper` checks) and reads the
    observations as the SB3 model sees them, transposed to ``(C, H, W)`` by SB3's ``VecTransposeImage``
    (:attr:`model_observation_space`, which :class:`~sb3_toc.CuriosityCallback` checks against the model's).

    :param observation_space: the env's observation space
    :param action_space: the env's action space (a ``Box``: SAC's continuous actions)
    :param vision_key: key of the visual (or state vector) input in a ``Dict`` observation
    :param touch_key: key of the touch vector in a ``Dict`` observation
    :param normalize_reward: ``True`` or ``"std"``: divide the reward by the running std of the raw rewards (RND's
        and the large-scale curiosity study's normaliser; not centred, so while the raw error is large against its
        spread, as an untrained module's on slowly changing observations is, the normalised reward is large too:
        hundreds per step); ``"rms"``: divide it by the running root mean square of the raw rewards instead, which
        keeps the rewards' mean square at 1 whatever their spread; ``"centred"``: subtract the running mean of the raw
        rewards, then divide by their running std (mean 0, std 1: no survival bonus in an episodic return mixed with
        the task's, where an always-positive reward pays for staying alive); ``False``: the raw reward
    :param intrinsic_scale: factor applied to the (normalised) reward (called ``reward_scale`` before 0.2.0, a name
        that now means only SAC's critic-target scale; :func:`~sb3_toc.make_curiosity` still reads it, with a warning)
    """

    #: Name under which :func:`sb3_toc.make_curiosity` builds the module.
    name: ClassVar[str]
    #: Whether the method needs a touch signal in the observation.
    requires_touch: ClassVar[bool] = False
    #: Feature types the method accepts (see :mod:`sb3_toc.curiosity.features`), the default first.
    feature_types: ClassVar[tuple[str, ...]] = ()
    #: Whether the module has weights to train (RE3's frozen encoder has none: the callback then makes no optimizer).
    trains: ClassVar[bool] = True
    #: Whether a stored transition's reward can be recomputed from the transition alone (E3B's episodic bonus
    #: cannot: the callback then keeps the rewards as labelled and does not refresh them).
    refreshable: ClassVar[bool] = True
    #: Every subclass that names itself (``name`` in its own body), by name, in the order defined: the built-in
    #: methods and any a user adds. Read to word errors; :data:`sb3_toc.METHODS` is the built-in registry.
    defined: ClassVar[dict[str, type[CuriosityModule]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            CuriosityModule.defined[cls.name] = cls

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        vision_key: str = "image",
        touch_key: str = "touch",
        normalize_reward: bool | str = True,
        intrinsic_scale: float = 1.0,
    ) -> None:
        super().__init__()
        if not isinstance(action_space, (spaces.Box, spaces.Discrete, spaces.MultiDiscrete)):
            raise ValueError(
                f"{self.name} accepts Box (continuous: SAC, TD3, PPO), Discrete and MultiDiscrete (DQN, PPO) action "
                f"spaces, got {action_space}"
            )
        if not np.isfinite(intrinsic_scale):
            raise ValueError(f"intrinsic_scale must be a finite number, got {intrinsic_scale}")
        self.observation_space = observation_space
        self.action_space = action_space
        #: The sizes of the one-hot groups discrete actions are encoded as (``None``: continuous actions).
        self.action_groups: tuple[int, ...] | None = None
        if isinstance(action_space, spaces.Discrete):
            self.action_groups = (int(action_space.n),)
        elif isinstance(action_space, spaces.MultiDiscrete):
            self.action_groups = tuple(int(n) for n in np.asarray(action_space.nvec).flatten())
        #: The size of an action as the networks read it (:meth:`encode_actions`).
        self.action_dim = int(np.prod(action_space.shape)) if self.action_groups is None else sum(self.action_groups)
        if normalize_reward not in REWARD_NORMALIZERS:
            raise ValueError(
                f"normalize_reward must be one of {list(REWARD_NORMALIZERS)} (True means 'std'), "
                f"got {normalize_reward!r}"
            )
        self.normalize_reward = normalize_reward
        self.intrinsic_scale = float(intrinsic_scale)
        keys = observation_keys(observation_space)
        if isinstance(observation_space, spaces.Dict):
            if vision_key not in keys:
                raise ValueError(
                    f"{self.name}: vision_key {vision_key!r} is not in the observation, whose keys are {keys}"
                )
            self.vision_key: str | None = vision_key
        elif isinstance(observation_space, spaces.Box):
            self.vision_key = None
        else:
            raise ValueError(f"{self.name} accepts Box or Dict observation spaces, got {observation_space}")
        #: The space the SB3 model sees, whose observations the module reads: SB3 transposes channel-last images
        #: (``VecTransposeImage``), so the module's encoders are built on the channel-first images too.
        self.model_observation_space = model_observation_space(observation_space)
        self.vision_space = (
            self.model_observation_space
            if self.vision_key is None
            else self.model_observation_space.spaces[self.vision_key]
        )
        self.touch_key: str | None = touch_key if touch_key in keys else None
        if self.requires_touch and self.touch_key is None:
            vision_only = ", ".join(
                sorted(name for name, module in CuriosityModule.defined.items() if not module.requires_touch)
            )
            raise ValueError(
                f"{self.name} needs a touch signal: the observation must be a Dict with the touch_key "
                f"{touch_key!r}, but its keys are {keys} ({type(observation_space).__name__} space); "
                f"pass touch_key= or use a vision-only method ({vision_only})"
            )
        if self.touch_key is not None:
            touch_space = observation_space.spaces[self.touch_key]
            if not isinstance(touch_space, spaces.Box) or len(touch_space.shape) != 1:
                raise ValueError(f"touch observation {self.touch_key!r} must be a 1-d Box, got {touch_space}")
            self.touch_dim = int(touch_space.shape[0])
        self.reward_rms = RunningMeanStd((), min_count=REWARD_NORM_MIN_COUNT)
        #: The losses of the last :meth:`compute_loss` as floats, by name (for logs: read without another sync).
        self.last_loss_values: dict[str, float] = {}

    @classmethod
    def parameter_names(cls) -> list[str]:
        """
        :return: the names of the constructor parameters after the two spaces: those
            :func:`~sb3_toc.make_curiosity` accepts for the method
        """
        return [name for name in inspect.signature(cls).parameters if name not in _SPACES]

    def check_features(self, features: str) -> None:
        """
        :param features: a feature type
        :raises ValueError: if the method does not accept it
        """
        if features not in self.feature_types:
            raise ValueError(f"{self.name} accepts features {self.feature_types}, got {features!r}")

    @property
    def reward_scale(self) -> float:
        """:return: :attr:`intrinsic_scale`, under its name before 0.2.0 (deprecated)"""
        warnings.warn(
            "CuriosityModule.reward_scale is now intrinsic_scale (reward_scale means SAC's critic-target scale)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.intrinsic_scale

    @property
    def device(self) -> th.device:
        """:return: the device of the module's buffers and parameters"""
        return self.reward_rms.mean.device

    def vision(self, observations: TensorObs) -> th.Tensor:
        """
        :param observations: a batch of observations
        :return: their visual (or state vector) part
        """
        if self.vision_key is None:
            assert isinstance(observations, th.Tensor)
            return observations
        assert isinstance(observations, dict)
        return observations[self.vision_key]

    def touch(self, observations: TensorObs) -> th.Tensor:
        """
        :param observations: a batch of ``Dict`` observations
        :return: their touch vectors as float ``(B, touch_dim)``
        """
        if self.touch_key is None or not isinstance(observations, dict):
            raise ValueError(f"{self.name}: the observations have no touch signal")
        return observations[self.touch_key].float()

    @abstractmethod
    def _losses(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        next_features: th.Tensor | None,
    ) -> dict[str, th.Tensor]:
        """
        Scalar losses; ``"loss"`` is the total to minimise, the others are its named parts.
        ``next_features``: :meth:`_training_features` of ``next_observations``.
        """

    @abstractmethod
    def _surprise(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> th.Tensor:
        """Raw (unnormalised) per-transition intrinsic reward ``(B,)``."""

    def observe(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> None:
        """
        Update input statistics with newly collected transitions (RND's observation normaliser).
        Called by :meth:`intrinsic_reward` with ``update_stats=True``; nothing to do by default.

        :param observations: batch of ``s_t``
        :param actions: batch of ``a_t``
        :param next_observations: batch of ``s_{t+1}``
        """

    def episode_ends(self, dones: np.ndarray) -> None:
        """
        Called by :class:`~sb3_toc.CuriosityCallback` after each step's new transitions were rewarded, with one flag per
        env: whose episode ended at this step. For episodic bonuses (E3B); nothing to do by default.

        :param dones: per env, whether its episode ended
        """

    def _training_features(self, next_observations: TensorObs) -> th.Tensor | None:
        """
        The raw latent features (encoder output, with its gradient) of a training batch's next
        observations: computed once by :meth:`compute_loss`, for the feature statistics and the losses.
        ``None`` for a method without latent features.
        """
        return None

    def _training_batches(
        self, observations: TensorObs, next_observations: TensorObs, next_features: th.Tensor | None
    ) -> list[tuple[RunningMeanStd, th.Tensor]]:
        """
        Each statistic fitted to the training batches (features, touch) with this batch's samples for it;
        ``next_features``: :meth:`_training_features` of ``next_observations``.
        """
        return []

    def _observe_training_batch(
        self, observations: TensorObs, next_observations: TensorObs, next_features: th.Tensor | None
    ) -> None:
        """
        Update the statistics fitted to the training batches (the latent-feature normaliser of
        :mod:`sb3_toc.curiosity.features`, ToC's touch normaliser) with a training batch. Called by
        :meth:`compute_loss` with ``update_stats=True``, before the losses. A batch with a NaN / inf
        sample changes none of them (its loss is then non-finite and :meth:`compute_loss` raises).

        :param observations: batch of ``s_t``
        :param next_observations: batch of ``s_{t+1}``
        :param next_features: :meth:`_training_features` of ``next_observations``
        """
        apply_if_finite(self._training_batches(observations, next_observations, next_features))

    def encode_actions(self, actions: th.Tensor) -> th.Tensor:
        """
        :param actions: a batch of actions as SB3 stores them: ``(B, *shape)`` for a ``Box`` (scaled to [-1, 1]),
            ``(B,)`` or ``(B, 1)`` integers for a ``Discrete`` space, ``(B, k)`` for a ``MultiDiscrete`` one
        :return: ``(B, action_dim)`` floats: ``Box`` actions flattened; discrete ones one-hot (one group per
            dimension of a ``MultiDiscrete`` space, concatenated)
        """
        flat = actions.reshape(actions.shape[0], -1)
        if self.action_groups is None:
            return flat.float()
        starts = np.asarray(getattr(self.action_space, "start", 0)).flatten()  # Gymnasium's offsets of the values
        indices = flat.long() - th.as_tensor(starts, dtype=th.long, device=flat.device)
        return th.cat(
            [nn.functional.one_hot(indices[:, i], n) for i, n in enumerate(self.action_groups)], dim=-1
        ).float()

    def compute_loss(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        update_stats: bool = True,
    ) -> dict[str, th.Tensor]:
        """
        :param observations: batch of ``s_t``
        :param actions: batch of ``a_t`` (buffer actions; see :meth:`encode_actions`)
        :param next_observations: batch of ``s_{t+1}``
        :param update_stats: fold this training batch into the running statistics fitted to the
            training batches (the feature and touch statistics) first; pass ``False`` to evaluate the
            losses without changing the module
        :return: scalar losses: ``"loss"`` (the total to minimise) and the method's named parts,
            e.g. ``"touch_loss"`` and ``"forward_loss"``; their values as floats are also left in
            :attr:`last_loss_values`
        :raises FloatingPointError: if a loss is NaN or infinite
        """
        actions = self.encode_actions(actions)
        # The next images go through the encoder once: the feature statistics and the losses share its output.
        next_features = self._training_features(next_observations)
        if update_stats:
            self._observe_training_batch(observations, next_observations, next_features)
        losses = self._losses(observations, actions, next_observations, next_features)
        with th.no_grad():  # one read of all the losses, for the check and for the callers' logs
            values = th.stack([value.reshape(()) for value in losses.values()]).tolist()
        self.last_loss_values = dict(zip(losses, values))
        bad = {key: value for key, value in self.last_loss_values.items() if not math.isfinite(value)}
        if bad:
            raise FloatingPointError(
                f"{self.name}: non-finite curiosity loss {bad}; check the observations for NaN / inf "
                f"or lower the curiosity learning rate"
            )
        return losses

    @th.no_grad()
    def intrinsic_reward(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        update_stats: bool = False,
    ) -> th.Tensor:
        """
        The intrinsic reward of each transition: the raw surprise, divided by the running reward
        std (or root mean square: ``normalize_reward``), times ``intrinsic_scale``.

        :param observations: batch of ``s_t``
        :param actions: batch of ``a_t`` (buffer actions)
        :param next_observations: batch of ``s_{t+1}``
        :param update_stats: fold these transitions into the running statistics first (do this once
            per newly collected transition, not when recomputing stored ones)
        :return: rewards ``(B,)`` on the module's device
        :raises FloatingPointError: if a reward is NaN or infinite
        """
        actions = self.encode_actions(actions)
        if update_stats:
            self.observe(observations, actions, next_observations)
        raw = self._surprise(observations, actions, next_observations)
        if not th.isfinite(raw).all():
            raise FloatingPointError(
                f"{self.name}: {int((~th.isfinite(raw)).sum())} of {raw.numel()} intrinsic rewards are NaN or inf; "
                f"check the observations for NaN / inf"
            )
        if update_stats:
            self.reward_rms.update(raw)
        if self.normalize_reward == "rms":
            raw = raw / self.reward_rms.rms_as(raw.dtype)
        elif self.normalize_reward == "centred":
            raw = (raw - self.reward_rms.mean_as(raw.dtype)) / self.reward_rms.std_as(raw.dtype)
        elif self.normalize_reward:
            raw = raw / self.reward_rms.std_as(raw.dtype)
        return raw * self.intrinsic_scale

    def load_checkpoint_state(self, method: str, state_dict: dict[str, th.Tensor]) -> None:
        """
        :param method: the method name stored with ``state_dict``
        :param state_dict: weights and statistics from ``state_dict()``
        :raises ValueError: if ``method`` is not this module's method
        """
        if method != self.name:
            raise ValueError(f"the checkpoint holds a {method!r} module, this module is {self.name!r}")
        self.load_state_dict(state_dict)
