"""
Exploration via Elliptical Episodic Bonuses (E3B; Henaff et al., 2022): the bonus of a state is how far its features
lie outside the ellipse of the features seen so far in the episode, ``phi^T C^-1 phi`` with ``C = lambda I + sum of
phi phi^T`` over the episode's earlier states, in features learned by inverse dynamics. It generalises an episodic
count to continuous features: a state like none of the episode's is worth a large bonus, a revisit almost none.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import CuriosityModule, TensorObs
from sb3_toc.curiosity.features import LatentFeatureModule, LatentFeatures
from sb3_toc.networks import PAPER_CNN_CHANNELS

#: The ridge of the episode's covariance, ``C_0 = ridge * I`` (the paper's lambda = 0.1).
DEFAULT_RIDGE = 0.1


class E3B(LatentFeatureModule, CuriosityModule):
    """
    E3B: reward ``phi(x')^T C_t^-1 phi(x')`` for a new transition of env ``i``, ``C_t`` the ridge plus the outer
    products of the features of the next observations that env's episode has had so far; then ``C`` takes ``phi(x')``
    in (a Sherman-Morrison update of the inverse). ``phi`` is the standardised output of an encoder trained by
    inverse dynamics (predict ``a_t`` from ``phi(x_t), phi(x_{t+1})``), as in the paper.

    The bonus is episodic, a function of the episode's history and not of the transition alone, so:

    * the rows of a batch of new transitions are the envs, in order (as :class:`~sb3_toc.CuriosityCallback` gives
      them), each with its own ``C``; :meth:`episode_ends` (the callback calls it after each step) resets the ``C`` of
      the envs whose episode ended;
    * a stored reward cannot be recomputed later (``refreshable = False``: the callback keeps each reward as it was
      labelled and does not refresh them); :meth:`intrinsic_reward` of transitions that are not new measures them
      against the envs' current ellipses, one row per env, and is refused for another batch size;
    * the envs' ``C^-1`` are kept in the module's ``state_dict`` (its extra state), so a saved run resumes them.

    :param observation_space: the env's observation space (``Box``, or ``Dict`` with ``vision_key``)
    :param action_space: the env's action space
    :param vision_key: key of the visual / vector input in a ``Dict`` observation
    :param touch_key: the touch key of a ``Dict`` observation (unused; accepted so that a method sweep can share keys)
    :param features_dim: size of ``phi``
    :param hidden_dims: hidden widths of the inverse model and of a vector encoder
    :param cnn_channels: widths of the convolutions of an image encoder
    :param encoder_class: the encoder to build instead of the default one (see :func:`~sb3_toc.networks.make_encoder`)
    :param encoder_kwargs: the keyword arguments of ``encoder_class``
    :param ridge: ``lambda`` of ``C_0 = lambda I``
    :param normalize_reward: divide the reward by its running std (see :class:`CuriosityModule`)
    :param intrinsic_scale: factor applied to the reward
    """

    name = "e3b"
    refreshable = False

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        vision_key: str = "image",
        touch_key: str = "touch",
        features_dim: int = 64,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
        ridge: float = DEFAULT_RIDGE,
        normalize_reward: bool | str = True,
        intrinsic_scale: float = 1.0,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            vision_key=vision_key,
            touch_key=touch_key,
            normalize_reward=normalize_reward,
            intrinsic_scale=intrinsic_scale,
        )
        if isinstance(ridge, bool) or not isinstance(ridge, (int, float)) or not ridge > 0 or not np.isfinite(ridge):
            raise ValueError(f"ridge must be a positive number, got {ridge!r}")
        self.ridge = float(ridge)
        self.features_dim = features_dim
        self.features = LatentFeatures(
            self.vision_space,
            self.action_dim,
            features="idf",
            features_dim=features_dim,
            hidden_dims=hidden_dims,
            cnn_channels=cnn_channels,
            encoder_class=encoder_class,
            encoder_kwargs=encoder_kwargs,
            action_groups=self.action_groups,
        )
        #: Per env, the inverse of its episode's ``C`` ``(n_envs, D, D)``; ``None`` until the first new transitions.
        self.inverse_covariance: th.Tensor | None = None
        self._bonuses: th.Tensor | None = None

    def _phi(self, observations: TensorObs) -> th.Tensor:
        with th.no_grad():
            return self.features(self.vision(observations)).float()

    def _fresh(self, n_envs: int, device: th.device) -> th.Tensor:
        return th.eye(self.features_dim, device=device).expand(n_envs, -1, -1) / self.ridge

    def observe(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> None:
        """
        The new transitions of the envs (one row each, in order): each one's bonus against its episode's ellipse so
        far, kept for :meth:`_surprise`; then the ellipse takes the next observation's features in.
        """
        phi = self._phi(next_observations)
        inverse = self.inverse_covariance
        if inverse is None or inverse.shape[0] != len(phi):  # the first new transitions, or another number of envs
            inverse = self._fresh(len(phi), phi.device)
        inverse = inverse.to(phi.device)
        projected = th.einsum("nij,nj->ni", inverse, phi)  # C^-1 phi
        bonuses = (phi * projected).sum(dim=-1)
        self._bonuses = bonuses
        if th.isfinite(bonuses).all():
            self.inverse_covariance = (
                inverse - th.einsum("ni,nj->nij", projected, projected) / (1 + bonuses)[:, None, None]
            )

    def episode_ends(self, dones: np.ndarray) -> None:
        """Reset the ellipse of each env whose episode ended at this step (``dones``: one flag per env)."""
        if self.inverse_covariance is None:
            return
        ended = th.as_tensor(np.asarray(dones, dtype=bool), device=self.inverse_covariance.device)
        if len(ended) != len(self.inverse_covariance):
            raise ValueError(f"E3B keeps {len(self.inverse_covariance)} envs' ellipses, got {len(ended)} done flags")
        if ended.any():
            fresh = self._fresh(int(ended.sum()), self.inverse_covariance.device)
            self.inverse_covariance = self.inverse_covariance.clone()
            self.inverse_covariance[ended] = fresh

    def _surprise(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> th.Tensor:
        if self._bonuses is not None:  # the new transitions observe() just measured
            bonuses, self._bonuses = self._bonuses, None
            return bonuses
        phi = self._phi(next_observations)
        inverse = None if self.inverse_covariance is None else self.inverse_covariance.to(phi.device)
        if inverse is None or len(inverse) != len(phi):
            held = 0 if inverse is None else len(inverse)
            raise ValueError(
                f"E3B's bonus is episodic: it is measured against each env's ellipse ({held} envs), one row per env; "
                f"got a batch of {len(phi)} (its stored rewards are not recomputed: refreshable is False)"
            )
        return (phi * th.einsum("nij,nj->ni", inverse, phi)).sum(dim=-1)

    def _losses(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        next_features: th.Tensor | None,
    ) -> dict[str, th.Tensor]:
        assert next_features is not None
        z = self.features(self.vision(observations))
        next_z = self.features.standardize(next_features)
        loss = self.features.inverse_loss(z, next_z, actions)
        return {"inverse_loss": loss, "loss": loss}

    def get_extra_state(self) -> dict[str, Any]:
        """:return: the envs' ellipses, saved in ``state_dict()``"""
        return {"inverse_covariance": self.inverse_covariance}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        """Restore the envs' ellipses from ``state_dict()``."""
        self.inverse_covariance = state["inverse_covariance"]
