"""
An image SAC policy whose actor and critics share one encoder, trained by the critic loss only.

* :class:`ImageTouchExtractor`: an SB3 features extractor for ``Dict`` observations of channel-first
  ``uint8`` images and vectors: each image goes through a :class:`~sb3_toc.networks.ConvEncoder`
  followed by a layer norm, each vector through ``symlog(x) = sign(x) log(1 + |x|)`` (MiniTouch's
  forces are in newtons, up to 200), and everything is concatenated. ``Box`` observations work too.
* :class:`SharedEncoderSACPolicy`: SB3's :class:`~stable_baselines3.sac.policies.SACPolicy` with one
  extractor shared by the actor and the critics, optimised with the critics (the actor's optimizer
  excludes it) and read by the actor as detached features, as in SAC-AE and DrQ; the target critics
  keep their own, Polyak-averaged copy. Train it with :class:`sb3_toc.SharedEncoderSAC`, which encodes
  each sampled frame once per network that needs it (SB3's own ``SAC.train`` would run the encoder
  five times per update and, with a shared extractor, train it with the actor loss instead).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space, preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, SACPolicy
from torch import nn

from sb3_toc.networks import LIGHT_CNN_CHANNELS, ConvEncoder, SmallConvEncoder, fits_conv_encoder, fused_adam_kwargs


def symlog(x: th.Tensor) -> th.Tensor:
    """
    :param x: any tensor
    :return: ``sign(x) * log(1 + |x|)``: the identity near 0, logarithmic for large magnitudes
    """
    return th.sign(x) * th.log1p(th.abs(x))


#: ``log(sqrt(2 pi))``, the Gaussian log-density's constant, as ``torch.distributions.Normal.log_prob`` computes it.
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def squashed_gaussian_sample(mean: th.Tensor, log_std: th.Tensor, epsilon: float = 1e-6) -> tuple[th.Tensor, th.Tensor]:
    """
    A reparametrised sample of SAC's tanh-squashed diagonal Gaussian and its log-probability: the values, the
    gradients and the random draw of SB3's ``SquashedDiagGaussianDistribution.log_prob_from_params`` (the same
    operations in the same order, on the same ``normal_()`` draw), without building a
    ``torch.distributions.Normal``, whose construction and argument checks cost more than the arithmetic on
    small batches.

    :param mean: the Gaussian's mean ``(B, action_dim)``
    :param log_std: its log standard deviation, broadcastable to ``mean``
    :param epsilon: SB3's ``epsilon`` of the squashing correction ``log(1 - tanh(u)^2 + epsilon)``
    :return: the squashed actions ``tanh(u)`` ``(B, action_dim)`` and their log-probabilities ``(B,)``
    """
    std = th.ones_like(mean) * log_std.exp()
    gaussian = mean + th.empty_like(mean).normal_() * std
    log_prob = -((gaussian - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI
    actions = th.tanh(gaussian)
    log_prob = log_prob.sum(dim=1) - th.sum(th.log(1 - actions**2 + epsilon), dim=1)
    return actions, log_prob


class ImageTouchExtractor(BaseFeaturesExtractor):
    """
    Features of ``Dict`` (or ``Box``) observations: images (SB3's channel-first ``uint8`` image spaces)
    through a convolutional encoder (:class:`~sb3_toc.networks.SmallConvEncoder` for an image the paper's kernels do
    not fit) and a layer norm, vectors through :func:`symlog`, concatenated in
    the order of the keys. Like SB3's extractors it reads observations as the policy preprocesses
    them (``policy.extract_features``: images already scaled to [0, 1]).

    :param observation_space: the observation space (as SB3 hands it to the policy)
    :param cnn_output_dim: size of each image's features
    :param cnn_channels: output channels of the convolutions (1 to 4; the paper's kernels and strides)
    :param keys: the keys of a ``Dict`` observation to read (``None``: all of them); the others are ignored
    :param bf16: run the image encoders under bfloat16 autocast (:class:`~sb3_toc.networks.ConvEncoder`)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        cnn_output_dim: int = 256,
        cnn_channels: Sequence[int] = LIGHT_CNN_CHANNELS,
        keys: Sequence[str] | None = None,
        bf16: bool = False,
    ) -> None:
        if isinstance(observation_space, spaces.Dict):
            subspaces = dict(observation_space.spaces)
            if keys is not None:
                unknown = [key for key in keys if key not in subspaces]
                if unknown or not keys:
                    raise ValueError(f"keys {list(keys)} must be a non-empty subset of {list(subspaces)}")
                subspaces = {key: subspaces[key] for key in subspaces if key in keys}
        elif isinstance(observation_space, spaces.Box):
            subspaces = {"": observation_space}
        else:
            raise ValueError(f"ImageTouchExtractor accepts Dict or Box observation spaces, got {observation_space}")
        features_dim = 0
        encoders: dict[str, nn.Module] = {}
        for key, subspace in subspaces.items():
            if not isinstance(subspace, spaces.Box):
                raise ValueError(f"ImageTouchExtractor accepts Box sub-spaces, got {subspace} for key {key!r}")
            if is_image_space(subspace, check_channels=False, normalized_image=False):
                # SB3's policies scale images to [0, 1] (preprocess_obs) before the extractor. An image too small for
                # the paper's kernels (MiniGrid's 7 x 7 view) goes through three padded 3x3 convolutions instead.
                if fits_conv_encoder(subspace.shape, cnn_channels):
                    conv = ConvEncoder(subspace, cnn_output_dim, cnn_channels, scale_input=False, bf16=bf16)
                else:
                    conv = SmallConvEncoder(subspace, cnn_output_dim, scale_input=False)
                encoders[key] = nn.Sequential(conv, nn.LayerNorm(cnn_output_dim))
                features_dim += cnn_output_dim
            else:
                encoders[key] = nn.Flatten()
                features_dim += int(th.Size(subspace.shape).numel())
        super().__init__(observation_space, features_dim)
        self.image_keys = [key for key, encoder in encoders.items() if not isinstance(encoder, nn.Flatten)]
        # ModuleDict keys cannot be empty strings: the Box case is stored under "observation".
        self.encoders = nn.ModuleDict({key or "observation": encoder for key, encoder in encoders.items()})
        self.keys = list(encoders)

    def forward(self, observations: PyTorchObs) -> th.Tensor:
        """
        :param observations: a batch of observations (a dict of tensors for ``Dict`` spaces)
        :return: the concatenated features ``(B, features_dim)``
        """
        if not isinstance(observations, dict):
            observations = {"": observations}
        features = []
        for key in self.keys:
            encoder = self.encoders[key or "observation"]
            value = observations[key]
            features.append(encoder(value) if key in self.image_keys else symlog(encoder(value.float())))
        return th.cat(features, dim=1)


class SharedEncoderSACPolicy(SACPolicy):
    """
    SAC policy (actor, twin critics, target critics) with one features extractor shared by the actor
    and the critics and trained by the critic loss (see the module docstring). Defaults: LeakyReLU
    MLPs of two layers of 128 (the paper's SAC table) on :class:`ImageTouchExtractor` features.
    Parameters as SB3's ``SACPolicy``; ``share_features_extractor`` is always true and
    ``use_sde`` is not supported.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.LeakyReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = ImageTouchExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if kwargs.pop("share_features_extractor", True) is not True:
            raise ValueError(
                "SharedEncoderSACPolicy always shares its features extractor: drop share_features_extractor"
            )
        if kwargs.get("use_sde", False):
            raise ValueError("SharedEncoderSACPolicy does not support gSDE (use_sde=True): use SB3's SACPolicy")
        kwargs["optimizer_kwargs"] = fused_adam_kwargs(
            kwargs.get("optimizer_class", th.optim.Adam), kwargs.get("optimizer_kwargs")
        )
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=[128, 128] if net_arch is None else net_arch,
            activation_fn=activation_fn,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            share_features_extractor=True,
            **kwargs,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor = self.make_actor()
        self.critic = self.make_critic(features_extractor=self.actor.features_extractor)
        heads = [param for name, param in self.actor.named_parameters() if not name.startswith("features_extractor.")]
        self.actor.optimizer = self.optimizer_class(heads, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        # The critic's parameters include the shared extractor: the critic loss trains it.
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(),
            lr=lr_schedule(1),
            **self.optimizer_kwargs,  # type: ignore[call-arg]
        )
        self.critic_target = self.make_critic(features_extractor=None)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.set_training_mode(False)

    def set_training_mode(self, mode: bool) -> None:
        """
        Put the actor and the critics in training (``True``) or evaluation mode, as SB3's ``SACPolicy`` does;
        a no-op when they already are (SB3 calls this before every action and every update, and walking the
        module tree costs more than the action's arithmetic).

        :param mode: training mode
        """
        if self.training is mode and self.actor.training is mode and self.critic.training is mode:
            return
        # What SB3's SACPolicy.set_training_mode does (nn.Module.train on the actor, the critics and the policy),
        # over a list of the modules made once: nn.Module.train walks the tree and goes through nn.Module's
        # __setattr__ for each module, about 0.6 ms per call here, and collection and updates alternate the mode
        # twice every train_freq env steps. The target critics stay in evaluation mode, as in SB3.
        modules = self.__dict__.get("_mode_modules")
        if modules is None:
            modules = [*self.actor.modules(), *self.critic.modules(), self]
            self.__dict__["_mode_modules"] = modules
        for module in modules:
            object.__setattr__(module, "training", mode)

    def preprocess(self, observations: PyTorchObs) -> PyTorchObs:
        """
        :param observations: a batch of observations as the replay buffer gives them
        :return: the batch as the features extractors read it (SB3's ``preprocess_obs``: images scaled to [0, 1])
        """
        return preprocess_obs(observations, self.observation_space, normalize_images=self.normalize_images)

    def extractors_are_functions(self) -> bool:
        """
        :return: whether the online and the target extractors compute the same function of the observations
            whatever the training: both :class:`ImageTouchExtractor` without images (vectors through symlog, no
            parameters or buffers), so one pass serves both
        """
        extractors = (self.critic.features_extractor, self.critic_target.features_extractor)
        cached = self.__dict__.get("_extractors_are_functions")
        if cached is not None and cached[0] is extractors[0] and cached[1] is extractors[1]:
            return cached[2]
        answer = self._check_extractors_are_functions(extractors)
        self.__dict__["_extractors_are_functions"] = (*extractors, answer)
        return answer

    @staticmethod
    def _check_extractors_are_functions(extractors: tuple[BaseFeaturesExtractor, BaseFeaturesExtractor]) -> bool:
        if any(getattr(extractor, "keys", None) != getattr(extractors[0], "keys", None) for extractor in extractors):
            return False
        return all(
            type(extractor) is ImageTouchExtractor
            and not extractor.image_keys
            and not any(True for _ in extractor.parameters())
            and not any(True for _ in extractor.buffers())
            for extractor in extractors
        )

    @property
    def encoder(self) -> BaseFeaturesExtractor:
        """:return: the shared features extractor (online; the target critics hold their own copy)"""
        return self.critic.features_extractor

    def action_dist_params(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        :param features: extractor features of a batch of observations
        :return: the actor's Gaussian before squashing: mean and clamped log standard deviation, ``(B, action_dim)``
        """
        latent = self.actor.latent_pi(features)
        log_std = th.clamp(self.actor.log_std(latent), LOG_STD_MIN, LOG_STD_MAX)  # type: ignore[operator]
        return self.actor.mu(latent), log_std

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        """
        The actor's action, as SB3's ``Actor.forward`` gives it (``tanh`` of the Gaussian's mean, or of a sample from
        it drawn with the same ``normal_()``), without building a ``torch.distributions.Normal`` per call.

        :param observation: a batch of observations (as ``policy.predict`` makes them tensors)
        :param deterministic: the mean's action instead of a sample
        :return: squashed actions in [-1, 1]
        """
        features = self.actor.extract_features(observation, self.actor.features_extractor)
        mean, log_std = self.action_dist_params(features)
        if deterministic:
            return th.tanh(mean)
        std = th.ones_like(mean) * log_std.exp()
        return th.tanh(mean + th.empty_like(mean).normal_() * std)

    def actor_from_features(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        :param features: extractor features of a batch of observations
        :return: actions sampled by the actor (squashed, in [-1, 1]) and their log-probabilities ``(B,)``, as SB3's
            ``action_dist.log_prob_from_params`` gives them (:func:`squashed_gaussian_sample`)
        """
        return squashed_gaussian_sample(*self.action_dist_params(features), self.actor.action_dist.epsilon)

    @staticmethod
    def q_from_features(critic: nn.Module, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param critic: :attr:`critic` or :attr:`critic_target`
        :param features: that critic's extractor features of a batch of observations
        :param actions: a batch of actions
        :return: the Q-values of every critic network, ``(B, n_critics)``
        """
        q_input = th.cat([features, actions], dim=1)
        return th.cat([q_net(q_input) for q_net in critic.q_networks], dim=1)
