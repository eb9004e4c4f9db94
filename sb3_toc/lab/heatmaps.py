"""Heat maps of the object and hand x-y positions: early and late windows of a phase, and their rendering."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

#: Names of the heat maps (``<position>_<window>``), as in the TensorBoard tags and the ``.npz`` file.
HEATMAP_NAMES: tuple[str, ...] = ("object_early", "object_late", "hand_early", "hand_late")


def heatmap_image(counts: np.ndarray, scale: int = 4) -> np.ndarray:
    """
    Render a 2-D histogram as an RGB image without matplotlib: counts are divided by the largest
    count and mapped to a black-red-yellow-white scale; each bin becomes ``scale x scale`` pixels.
    Columns are x (increasing to the right), rows are y (increasing upwards).

    :param counts: histogram of shape ``(x bins, y bins)`` (as ``np.histogram2d(x, y)`` returns)
    :param scale: pixels per bin side (>= 1)
    :return: ``(y bins * scale, x bins * scale, 3)`` uint8 array (HWC)
    """
    counts = np.asarray(counts, dtype=np.float64)
    if counts.ndim != 2:
        raise ValueError(f"counts must be a 2-D histogram (x bins, y bins), got shape {counts.shape}")
    if scale < 1:
        raise ValueError(f"scale must be a positive integer, got {scale}")
    peak = counts.max(initial=0.0)
    level = counts.T[::-1] / peak if peak > 0 else np.zeros_like(counts.T)
    rgb = np.stack([np.clip(3 * level - shift, 0.0, 1.0) for shift in range(3)], axis=-1)
    image = np.round(255 * rgb).astype(np.uint8)
    return np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)


class PositionHeatmap:
    """
    2-D histograms of x-y positions in two windows of steps: "early" (the first ``window`` steps
    added) and "late" (the last ``window`` steps added, kept in a ring buffer of bin indices).
    Positions outside the range are clipped into the border bins; steps without a position (or
    with a NaN one) count in the windows' length but in no bin.

    :param window: steps in each window
    :param bins: bins along x and along y
    :param x_range: (low, high) of x
    :param y_range: (low, high) of y
    """

    def __init__(self, window: int, bins: int, x_range: tuple[float, float], y_range: tuple[float, float]) -> None:
        self.window, self.bins = window, bins
        self.x_edges = np.linspace(*x_range, bins + 1)
        self.y_edges = np.linspace(*y_range, bins + 1)
        self.early = np.zeros((bins, bins), dtype=np.int64)
        self.early_steps = 0
        self._ring = np.full(window, -1, dtype=np.int64)
        self._steps = 0

    def _bin(self, position: Any | None) -> int:
        """:return: the flat bin index of the position's x-y, -1 if there is none"""
        if position is None:
            return -1
        xy = np.asarray(position, dtype=np.float64).reshape(-1)[:2]
        if xy.size < 2 or not np.all(np.isfinite(xy)):
            return -1
        indices = []
        for value, edges in zip(xy, (self.x_edges, self.y_edges)):
            index = math.floor((value - edges[0]) / (edges[-1] - edges[0]) * self.bins)
            indices.append(min(max(index, 0), self.bins - 1))
        return indices[0] * self.bins + indices[1]

    def add(self, position: Any | None) -> None:
        """
        Add one step.

        :param position: the position (x, y, ...) at that step, or ``None`` if the env did not report one
        """
        index = self._bin(position)
        if self.early_steps < self.window:
            self.early_steps += 1
            if index >= 0:
                self.early.flat[index] += 1
        self._ring[self._steps % self.window] = index
        self._steps += 1

    @property
    def early_full(self) -> bool:
        """:return: whether the early window holds ``window`` steps"""
        return self.early_steps == self.window

    @property
    def late_steps(self) -> int:
        """:return: the number of steps in the late window"""
        return min(self._steps, self.window)

    def late(self) -> np.ndarray:
        """:return: the histogram of the last ``window`` steps, shape ``(x bins, y bins)``"""
        indices = self._ring[: self.late_steps]
        counts = np.bincount(indices[indices >= 0], minlength=self.bins * self.bins)
        return counts.reshape(self.bins, self.bins)

    def state_dict(self) -> dict[str, np.ndarray]:
        """:return: what :meth:`load_state_dict` needs to continue both windows"""
        return {
            "early": self.early.copy(),
            "early_steps": np.array(self.early_steps),
            "ring": self._ring.copy(),
            "steps": np.array(self._steps),
        }

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """
        Continue the windows of a heat map saved with :meth:`state_dict`.

        :param state: the saved state, from a heat map with the same ``window`` and ``bins``
        """
        early, ring = np.asarray(state["early"]), np.asarray(state["ring"])
        if early.shape != self.early.shape or ring.shape != self._ring.shape:
            raise ValueError(
                f"the saved heat map has {early.shape[0]} bins and a {ring.size}-step window, this one "
                f"{self.bins} bins and {self.window} steps: use the same heatmap_bins and heatmap_steps"
            )
        self.early, self._ring = early.astype(np.int64), ring.astype(np.int64)
        self.early_steps, self._steps = int(state["early_steps"]), int(state["steps"])
