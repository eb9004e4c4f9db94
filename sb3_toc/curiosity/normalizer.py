"""Running mean and variance kept in module buffers, so they follow the module's device and ``state_dict``."""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from torch import nn

#: A batch's statistics as :meth:`RunningMeanStd.moments` computes them: mean, variance (both float64) and count.
Moments = tuple[th.Tensor, th.Tensor, int]


class RunningMeanStd(nn.Module):
    """
    Running mean and variance of a stream of batches (parallel Welford update), as used by RND and
    the large-scale curiosity study to normalise intrinsic rewards and observations.

    The statistics are buffers: they move with ``.to(device)`` and are part of ``state_dict()``. Their float32 (or
    other dtype) copies that the modules compute with (:meth:`mean_as`, :meth:`std_as`, :meth:`rms_as`) are kept
    until a buffer changes (an update, ``load_state_dict``, any in-place write or a move to another device), so
    that reading them costs no operation between two updates.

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
        # ((the buffers, their versions), {(name, dtype): tensor}): the derived tensors of the buffers as they were.
        self._derived: tuple[tuple[tuple, tuple], dict] = (((), ()), {})

    @staticmethod
    @th.no_grad()
    def moments(batch: th.Tensor) -> Moments:
        """
        :param batch: tensor of shape ``(B, *shape)``
        :return: its mean and variance over the first dimension in float64 (the variance by two passes, as
            exact as one Welford pass), and ``B``; NaN or inf samples make the mean non-finite
        """
        batch = batch.detach().to(th.float64)
        batch_mean = batch.mean(dim=0)
        return batch_mean, (batch - batch_mean).square().mean(dim=0), batch.shape[0]

    @th.no_grad()
    def apply(self, moments: Moments) -> None:
        """
        Fold a batch's :meth:`moments` into the statistics.

        :param moments: what :meth:`moments` returned for the batch
        """
        batch_mean, batch_var, batch_count = moments
        if batch_count == 0:
            return
        count = self.count.item()
        if count == 0:
            self.mean.copy_(batch_mean)
            self.var.copy_(batch_var)
            self.count.fill_(batch_count)
            return
        total = count + batch_count
        if self.mean.dim() == 0:
            # Scalar statistics (the rewards'): the same float64 operations in the same order, on Python floats.
            mean, var = self.mean.item(), self.var.item()
            delta = batch_mean.item() - mean
            m2 = var * count + batch_var.item() * batch_count + delta * delta * count * batch_count / total
            self.mean.fill_(mean + delta * batch_count / total)
            self.var.fill_(m2 / total)
        else:
            delta = batch_mean - self.mean
            m2 = self.var * count + batch_var * batch_count + delta.square() * count * batch_count / total
            self.mean.add_(delta * batch_count / total)
            self.var.copy_(m2 / total)
        self.count.fill_(total)

    def update(self, batch: th.Tensor) -> None:
        """
        Fold a batch of samples into the statistics.

        :param batch: tensor of shape ``(B, *shape)``
        """
        self.apply(self.moments(batch))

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

    def _as(self, name: str, dtype: th.dtype) -> th.Tensor:
        """:return: :attr:`mean`, :attr:`std` or :attr:`rms` (``name``) as ``dtype``, computed once per state"""
        buffers = (self.mean, self.var, self.count)
        versions = tuple(buffer._version for buffer in buffers)
        (cached_buffers, cached_versions), derived = self._derived
        if cached_versions != versions or any(cached is not buffer for cached, buffer in zip(cached_buffers, buffers)):
            derived = {}
            self._derived = ((buffers, versions), derived)
        value = derived.get((name, dtype))
        if value is None:
            value = derived[(name, dtype)] = getattr(self, name).to(dtype)
        return value

    def mean_as(self, dtype: th.dtype = th.float32) -> th.Tensor:
        """:return: :attr:`mean` as ``dtype`` (kept until the statistics change; do not write to it)"""
        return self._as("mean", dtype)

    def std_as(self, dtype: th.dtype = th.float32) -> th.Tensor:
        """:return: :attr:`std` as ``dtype`` (kept until the statistics change; do not write to it)"""
        return self._as("std", dtype)

    def rms_as(self, dtype: th.dtype = th.float32) -> th.Tensor:
        """:return: :attr:`rms` as ``dtype`` (kept until the statistics change; do not write to it)"""
        return self._as("rms", dtype)


def apply_if_finite(pairs: Sequence[tuple[RunningMeanStd, th.Tensor]]) -> bool:
    """
    Fold each batch into its statistics if no batch holds a NaN or inf sample, else change none of them.

    :param pairs: statistics and the batch for each
    :return: whether the batches were folded in
    """
    moments = [rms.moments(batch) for rms, batch in pairs]
    means = [mean.reshape(-1) for mean, _, count in moments if count > 0]
    if means and not bool(th.isfinite(th.cat(means)).all()):
        return False
    for (rms, _), batch_moments in zip(pairs, moments):
        rms.apply(batch_moments)
    return True
