"""
Random Encoders for Efficient Exploration (RE3; Seo et al., 2021): a state-entropy bonus measured in the embedding of
an encoder frozen at its random initialisation. The reward of a transition is ``log(1 + d_k)``, where ``d_k`` is the
distance from the embedding of its next observation to its k-th nearest neighbour among the embeddings of recently
visited states: high where few visited states are near, so maximising it spreads the visits out (a k-nearest-neighbour
estimate of the state distribution's entropy). Nothing is trained: RE3 needs no representation learning.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import CuriosityModule, TensorObs
from sb3_toc.networks import PAPER_CNN_CHANNELS, make_encoder

#: RE3's number of neighbours (the paper's k = 3).
DEFAULT_NEIGHBOURS = 3
#: How many recently visited states the neighbours are looked for among.
DEFAULT_MEMORY_SIZE = 10_000


class RE3(CuriosityModule):
    """
    RE3: reward ``log(1 + ||y' - y'_(k)||)``, with ``y' = f(x')`` the frozen random embedding of the next observation
    and ``y'_(k)`` its k-th nearest neighbour among the last ``memory_size`` embeddings of newly collected next
    observations (a ring, in the module's ``state_dict``, so saved and resumed with it).

    Each new transition's next observation enters the memory before its reward is computed (the base's order: the
    statistics first), so its own embedding is in the memory at distance 0, and the neighbours counted are the k others
    nearest; a stored transition whose state has left the ring since (a refresh of an old reward) has no such zero
    among its distances and is measured to its (k+1)-th neighbour, which is within the ring's other states. Until the
    memory holds ``neighbours + 1`` embeddings the farthest one stands in for the k-th.

    Where this differs from the paper: there the neighbours are looked for within each sampled minibatch (off-policy)
    or rollout (on-policy) and the bonus's weight decays over training; here a ring of recent states is the reference
    set, so that each transition's reward is a function of it and the rewards the buffer stores can be refreshed, and
    the weight is fixed (``intrinsic_scale``). The encoder is the one :func:`~sb3_toc.networks.make_encoder` gives
    the space (the paper's CNN for images, the small one for small images, an MLP for vectors), frozen.

    :param observation_space: the env's observation space (``Box``, or ``Dict`` with ``vision_key``)
    :param action_space: the env's action space (not used)
    :param vision_key: key of the visual / vector input in a ``Dict`` observation
    :param touch_key: the touch key of a ``Dict`` observation (unused; accepted so that a method sweep can share keys)
    :param features_dim: size of the embedding
    :param hidden_dims: hidden widths of a vector encoder
    :param cnn_channels: widths of the convolutions of an image encoder
    :param encoder_class: the encoder to build instead of the default one (see :func:`~sb3_toc.networks.make_encoder`)
    :param encoder_kwargs: the keyword arguments of ``encoder_class``
    :param neighbours: the k of the k-th nearest neighbour
    :param memory_size: how many recent embeddings are kept
    :param normalize_reward: divide the reward by its running std (see :class:`CuriosityModule`)
    :param intrinsic_scale: factor applied to the reward
    """

    name = "re3"
    trains = False

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        vision_key: str = "image",
        touch_key: str = "touch",
        features_dim: int = 128,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
        neighbours: int = DEFAULT_NEIGHBOURS,
        memory_size: int = DEFAULT_MEMORY_SIZE,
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
        for label, value in (("neighbours", neighbours), ("memory_size", memory_size)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{label} must be a positive integer, got {value!r}")
        if memory_size <= neighbours:
            raise ValueError(f"memory_size ({memory_size}) must be larger than neighbours ({neighbours})")
        self.neighbours = neighbours
        self.encoder = make_encoder(
            self.vision_space, features_dim, cnn_channels, hidden_dims, encoder_class, encoder_kwargs
        )
        self.encoder.requires_grad_(False)
        self.memory: th.Tensor
        self.memory_count: th.Tensor
        self.register_buffer("memory", th.zeros(memory_size, features_dim))
        #: Embeddings written so far (the ring holds the last ``memory_size`` of them).
        self.register_buffer("memory_count", th.zeros((), dtype=th.long))

    @th.no_grad()
    def embed(self, observations: TensorObs) -> th.Tensor:
        """:return: the frozen random embeddings of a batch of observations ``(B, features_dim)``"""
        return self.encoder(self.vision(observations)).float()

    def observe(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> None:
        """Write the new next observations' embeddings into the ring (the oldest ones go first)."""
        embeddings = self.embed(next_observations)
        if not th.isfinite(embeddings).all():
            return  # a NaN observation: its reward raises; the memory stays clean
        size = len(self.memory)
        positions = (self.memory_count + th.arange(len(embeddings), device=self.memory.device)) % size
        self.memory[positions[-size:]] = embeddings[-size:]
        self.memory_count += len(embeddings)

    def _surprise(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> th.Tensor:
        embeddings = self.embed(next_observations)
        filled = int(min(int(self.memory_count), len(self.memory)))
        if filled == 0:  # nothing visited yet: no bonus (NaN for a NaN observation, which the base names)
            return 0.0 * embeddings.sum(dim=-1)
        distances = th.cdist(embeddings, self.memory[:filled])
        # Its own embedding counts as the nearest (at 0) for a state in the ring: the k-th other one is at index k.
        nearest = distances.topk(min(self.neighbours + 1, filled), dim=1, largest=False).values
        return th.log1p(nearest[:, -1])

    def _losses(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        next_features: th.Tensor | None,
    ) -> dict[str, th.Tensor]:
        # Nothing to train: the loss is 0, times the embeddings' mean so that a NaN or inf observation is named.
        return {"loss": 0.0 * self.embed(next_observations).mean()}
