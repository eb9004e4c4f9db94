"""
What ToC and its variants share (:class:`TouchCuriosity`): the touch target of the touch vector, its running
standardisation, and the touch decoder, forward model and reward built on the latent image features.

Touch normalisation (``normalize_touch=True``, the default): the touch term predicts its target
standardised per entry by running statistics, ``(h - mean) / std`` clipped to
``[-TOUCH_CLIP, TOUCH_CLIP]`` (as RND standardises its observations); ToC-future's touch forward
model also reads the touch vector of ``s_t`` standardised by statistics of its own. Why: the paper
does not say how the forces are scaled, and raw forces are in the sensor's units. MiniTouch reports
newtons clipped to ±50 N (±200 N in Pick-up), which puts ``L_touch`` around 80 against an ``L_fdm`` of
order 1 (the forward model predicts layer-normalised features), so ``forward_weight`` would barely
matter and ToC would behave as ToC-Pure. Standardised, both terms are of order 1 and
``forward_weight`` weighs them as the paper's ``lambda`` ablation intends.

The touch statistics are fitted to the training batches: :meth:`~CuriosityModule.compute_loss`
(``update_stats=True``, as ``CuriosityCallback.train`` calls it) folds each batch in before computing
its losses; rewards, of new transitions or recomputed, do not change them. Until
``TOUCH_NORM_MIN_COUNT`` readings have been seen the std is 1 (the target is only centred), and
before the first training batch the touch is used as it is. A batch with NaN / inf touch readings (or
features) is not folded into any statistic (its loss is then non-finite and ``compute_loss`` raises as
before). The statistics are buffers: they follow the module's device and are saved in its
``state_dict()``. ``normalize_touch=False`` predicts the raw touch.

The touch decoder, like the forward model, reads the image features standardised per dimension by
running statistics fitted the same way (see :mod:`sb3_toc.curiosity.features`).
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import REWARD_NORM_MIN_COUNT, CuriosityModule, TensorObs
from sb3_toc.curiosity.features import ForwardModel, LatentFeatureModule, LatentFeatures
from sb3_toc.curiosity.normalizer import RunningMeanStd
from sb3_toc.networks import PAPER_CNN_CHANNELS

#: ``forward_weight`` (the paper's lambda) of ToC and ToC-future when none is given.
DEFAULT_FORWARD_WEIGHT = 0.5
#: Default touch target: the last 6 entries of the touch vector (MiniTouch: force/torque, indices 5:11).
DEFAULT_TOUCH_TARGET = slice(-6, None)
#: Clip range of the standardised touch (RND's default observation clip).
TOUCH_CLIP = 5.0
#: Readings seen before the running touch std is used (as many as for the reward's).
TOUCH_NORM_MIN_COUNT = REWARD_NORM_MIN_COUNT
#: Prefix of the touch target statistics in the ``state_dict()``.
_TOUCH_RMS_PREFIX = "touch_rms."


def touch_statistics(shape: tuple[int, ...], normalize_touch: bool) -> RunningMeanStd | None:
    return RunningMeanStd(shape, min_count=TOUCH_NORM_MIN_COUNT) if normalize_touch else None


def standardize_touch(touch: th.Tensor, rms: RunningMeanStd | None) -> th.Tensor:
    """
    :param touch: a batch of touch readings ``(B, D)``
    :param rms: their running statistics (``None``: no normalisation)
    :return: the readings standardised by ``rms`` and clipped to ``[-TOUCH_CLIP, TOUCH_CLIP]``, NaN and
        inf readings left as they are so that the checks of the losses and rewards still see them
    """
    if rms is None:
        return touch
    standardised = (touch - rms.mean_as()) / rms.std_as()
    return th.where(standardised.isfinite(), standardised.clamp(-TOUCH_CLIP, TOUCH_CLIP), standardised)


def resolve_touch_target(touch_target: slice | Sequence[int], touch_dim: int) -> list[int]:
    """
    :param touch_target: a slice or a list of indices of the touch vector
    :param touch_dim: size of the touch vector
    :return: the selected indices
    :raises ValueError: if the selection is empty or out of range, or a slice reaches past the vector's ends (the
        default, the last 6 entries, on a touch vector of fewer: Python would clip it to the whole vector)
    """
    if isinstance(touch_target, slice):
        outside = [bound for bound in (touch_target.start, touch_target.stop) if bound is not None]
        if any(not -touch_dim <= int(bound) <= touch_dim for bound in outside):
            raise ValueError(
                f"touch_target {touch_target!r} reaches past the {touch_dim} entries of the touch vector (the "
                f"default asks for the last 6, the fingers' forces): pass touch_target, e.g. slice(None) for all "
                f"{touch_dim} entries or the indices to predict"
            )
        indices = list(range(touch_dim))[touch_target]
    else:
        indices = [int(index) for index in touch_target]
    if not indices or any(not -touch_dim <= index < touch_dim for index in indices):
        raise ValueError(
            f"touch_target {touch_target!r} must select at least one of the {touch_dim} touch entries "
            f"(indices 0..{touch_dim - 1})"
        )
    return [index % touch_dim for index in indices]


class TouchCuriosity(LatentFeatureModule, CuriosityModule):
    """
    What ToC and ToC-future share: the visual features, the touch target, the visual forward term
    and the weighting of the two terms. Subclasses define the touch term (:meth:`_touch_error`).
    """

    requires_touch = True
    touch_loss_name = "touch_loss"
    #: The ``forward_weight`` the method fixes (ToC-Pure's 0), which it then does not take as a parameter;
    #: ``None``: a parameter (:data:`DEFAULT_FORWARD_WEIGHT` when not given).
    fixed_forward_weight: ClassVar[float | None] = None

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        forward_weight: float | None,
        features: str,
        touch_target: slice | Sequence[int] = DEFAULT_TOUCH_TARGET,
        vision_key: str = "image",
        touch_key: str = "touch",
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
        normalize_reward: bool | str = True,
        intrinsic_scale: float = 1.0,
        normalize_touch: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            vision_key=vision_key,
            touch_key=touch_key,
            normalize_reward=normalize_reward,
            intrinsic_scale=intrinsic_scale,
        )
        if self.fixed_forward_weight is not None:
            if forward_weight is not None:
                raise ValueError(
                    f"{self.name} fixes forward_weight at {self.fixed_forward_weight} and takes none: "
                    f"drop forward_weight={forward_weight}"
                )
            forward_weight = self.fixed_forward_weight
        elif forward_weight is None:
            forward_weight = DEFAULT_FORWARD_WEIGHT
        if not 0.0 <= forward_weight <= 1.0:
            raise ValueError(f"forward_weight must be in [0, 1], got {forward_weight}")
        self.check_features(features)
        self.forward_weight = float(forward_weight)
        self.touch_indices: th.Tensor
        indices = resolve_touch_target(touch_target, self.touch_dim)
        self.register_buffer("touch_indices", th.tensor(indices))
        # Consecutive indices (the default, the last 6) are read as a view instead of a gather.
        consecutive = indices == list(range(indices[0], indices[0] + len(indices)))
        self._touch_slice = slice(indices[0], indices[0] + len(indices)) if consecutive else None
        self.normalize_touch = normalize_touch
        #: Running per-entry statistics of the touch target (``None`` without ``normalize_touch``).
        self.touch_rms = touch_statistics((len(self.touch_indices),), normalize_touch)
        self.features = LatentFeatures(
            self.vision_space,
            self.action_dim,
            features=features,
            features_dim=features_dim,
            hidden_dims=hidden_dims,
            cnn_channels=cnn_channels,
            encoder_class=encoder_class,
            encoder_kwargs=encoder_kwargs,
            action_groups=self.action_groups,
        )
        self.forward_model = (
            ForwardModel(features_dim, self.action_dim, hidden_dims) if self.forward_weight > 0 else None
        )

    @classmethod
    def parameter_names(cls) -> list[str]:
        """:return: the constructor parameters after the two spaces, ``forward_weight`` only where it is not fixed"""
        names = super().parameter_names()
        return names if cls.fixed_forward_weight is None else [name for name in names if name != "forward_weight"]

    def raw_touch_target(self, observations: TensorObs) -> th.Tensor:
        """
        :param observations: a batch of observations
        :return: the selected entries of their touch vectors, in the touch vector's units
        """
        touch = self.touch(observations)
        return touch[:, self.touch_indices] if self._touch_slice is None else touch[:, self._touch_slice]

    def touch_target(self, observations: TensorObs) -> th.Tensor:
        """
        :param observations: a batch of observations
        :return: what the touch term predicts: :meth:`raw_touch_target`, standardised with ``normalize_touch``
        """
        return standardize_touch(self.raw_touch_target(observations), self.touch_rms)

    def _training_batches(
        self, observations: TensorObs, next_observations: TensorObs, next_features: th.Tensor | None
    ) -> list[tuple[RunningMeanStd, th.Tensor]]:
        """The feature statistics, and each touch statistic with the raw readings it is kept over."""
        batches = super()._training_batches(observations, next_observations, next_features)
        if self.touch_rms is not None:
            batches.append((self.touch_rms, self.raw_touch_target(next_observations)))
        return batches

    def load_checkpoint_state(self, method: str, state_dict: dict[str, th.Tensor]) -> None:
        """
        :param method: the method name stored with ``state_dict``
        :param state_dict: weights and statistics from ``state_dict()``
        :raises ValueError: if ``method`` is not this module's method, or if the checkpoint was saved
            with another ``normalize_touch`` setting
        """
        saved_with_stats = any(key.startswith(_TOUCH_RMS_PREFIX) for key in state_dict)
        if method == self.name and saved_with_stats != self.normalize_touch:
            raise ValueError(
                f"the checkpoint was saved by a {method!r} module with normalize_touch={saved_with_stats}, "
                f"this module has normalize_touch={self.normalize_touch}: build it with "
                f"normalize_touch={saved_with_stats} to load the checkpoint"
            )
        super().load_checkpoint_state(method, state_dict)

    @abstractmethod
    def _touch_error(
        self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs, next_z: th.Tensor
    ) -> th.Tensor:
        """Per-sample error of the touch term ``(B,)``; ``next_z`` are the features of ``x_{t+1}``."""

    def _terms(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        next_z: th.Tensor,
        with_inverse: bool,
    ) -> tuple[dict[str, th.Tensor], th.Tensor | None]:
        """
        Per-sample errors of the touch and forward terms, and the features of ``x_t`` (if needed);
        ``next_z`` are the features of ``x_{t+1}``.
        """
        terms = {self.touch_loss_name: self._touch_error(observations, actions, next_observations, next_z)}
        z = None
        if self.forward_model is not None or with_inverse:
            # Only the inverse model trains the encoder through z_t (the forward model detaches it).
            with th.set_grad_enabled(with_inverse and th.is_grad_enabled()):
                z = self.features(self.vision(observations))
        if self.forward_model is not None:
            terms["forward_loss"] = self.forward_model.error(z, actions, next_z)
        return terms, z

    def _losses(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        next_features: th.Tensor | None,
    ) -> dict[str, th.Tensor]:
        assert next_features is not None
        with_inverse = self.features.features == "idf"
        next_z = self.features.standardize(next_features)
        terms, z = self._terms(observations, actions, next_observations, next_z, with_inverse)
        losses = {name: error.mean() for name, error in terms.items()}
        if with_inverse:
            losses["inverse_loss"] = self.features.inverse_loss(z, next_z, actions)
        losses["loss"] = th.stack(list(losses.values())).sum()
        return losses

    def _surprise(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> th.Tensor:
        next_z = self.features(self.vision(next_observations))
        terms, _ = self._terms(observations, actions, next_observations, next_z, with_inverse=False)
        reward = (1.0 - self.forward_weight) * terms[self.touch_loss_name]
        if self.forward_model is not None:
            reward = reward + self.forward_weight * terms["forward_loss"]
        return reward
