"""sb3_toc.steps: what the curiosity callback reads off each step."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from sb3_toc.steps import RecentValues


def test_recent_values_are_the_mean_and_std_of_the_last_window() -> None:
    """Against a deque of the same window fed the same stream, in chunks of every size (longer than it, too)."""
    rng = np.random.default_rng(0)
    recent, reference = RecentValues(50), deque(maxlen=50)
    assert np.isnan(recent.mean()) and np.isnan(recent.std()) and len(recent) == 0
    for size in (1, 3, 20, 1, 49, 50, 120, 7, 1, 1):
        values = rng.normal(size=size)
        recent.extend(values)
        reference.extend(values.tolist())
        assert len(recent) == len(reference)
        assert recent.mean() == pytest.approx(np.mean(reference), rel=1e-12, abs=1e-12)
        assert recent.std() == pytest.approx(np.std(reference), rel=1e-12, abs=1e-12)


def test_recent_values_need_a_positive_window() -> None:
    with pytest.raises(ValueError, match="window must be a positive integer, got 0"):
        RecentValues(0)
