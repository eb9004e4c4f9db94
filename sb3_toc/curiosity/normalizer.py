"""Running mean and variance kept in module buffers, so they follow the module's device and ``state_dict``."""

from __future__ import annotations

import torch as th
from torch import nn


class RunningMeanStd(nn.Module):
    """
    Running mean and variance of a stream of batches (parallel Welford update), as used by RND and
    the large-scale curiosity study to normalise intrinsic rewards and observations.

    The statistics are buffers: they move with ``.to(device)`` and are part of ``state_dict()``.

    :param shape: shape of one sample (``()`` for scalars such as rewards)
    :param epsilon: added to the variance before taking the square root
    :param min_count: number of samples before :attr:`std` is used; until then it is 1, so that the
        first, nearly constant, samples are not blown up by a tiny variance
    """

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-8, min_count: int = 2) -> None:
        super().__init__()
        if min_count < 2:
            raise ValueError(f"min_count must be at least 2 (a variance needs two samples), got {min_count}")
        self.epsilon = epsilon
        self.min_count = min_count
        self.mean: th.Tensor
        self.var: th.Tensor
        self.count: th.Tensor
        self.register_buffer("mean", th.zeros(shape, dtype=th.float64))
        self.register_buffer("var", th.ones(shape, dtype=th.float64))
        self.register_buffer("count", th.zeros((), dtype=th.float64))

    @th.no_grad()
    def update(self, batch: th.Tensor) -> None:
        """
        Fold a batch of samples into the statistics.

        :param batch: tensor of shape ``(B, *shape)``
        """
        batch = batch.detach().to(th.float64)
        batch_count = batch.shape[0]
        if batch_count == 0:
            return
        batch_mean = batch.mean(dim=0)
        batch_var = batch.var(dim=0, unbiased=False)
        if self.count == 0:
            self.mean.copy_(batch_mean)
            self.var.copy_(batch_var)
            self.count.fill_(batch_count)
            return
        total = self.count + batch_count
        delta = batch_mean - self.mean
        m2 = self.var * self.count + batch_var * batch_count + delta.square() * self.count * batch_count / total
        self.mean.add_(delta * batch_count / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    @property
    def std(self) -> th.Tensor:
        """:return: the running standard deviation, 1 until ``min_count`` samples have been seen"""
        if self.count < self.min_count:
            return th.ones_like(self.var)
        return th.sqrt(self.var + self.epsilon)

    @property
    def rms(self) -> th.Tensor:
        """:return: the running root mean square, ``sqrt(var + mean^2)``: 1 until ``min_count`` samples are seen"""
        if self.count < self.min_count:
            return th.ones_like(self.var)
        return th.sqrt(self.var + self.mean.square() + self.epsilon)
