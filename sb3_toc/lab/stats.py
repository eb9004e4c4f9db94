"""
The statistics over seeds that the reports and the results' tables give: the mean, median and interquartile mean
with 95% percentile-bootstrap intervals (:func:`estimates`), the probability of improvement
(:func:`probability_of_improvement`) and the Wilson interval of a success rate (:func:`wilson_interval`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from statistics import NormalDist
from typing import Any

import numpy as np


def interquartile_mean(scores: np.ndarray, axis: int = -1) -> np.ndarray | float:
    """:return: the mean of the middle 50% of the scores (``scipy.stats.trim_mean`` cutting 25% at each end)"""
    from scipy.stats import trim_mean

    return trim_mean(scores, 0.25, axis=axis)


#: The statistics of each metric, as functions of the scores over runs (along ``axis``).
_FUNCTIONS: dict[str, Callable[..., Any]] = {"mean": np.mean, "median": np.median, "iqm": interquartile_mean}
#: The statistics of each metric, in column order.
STATISTICS = tuple(_FUNCTIONS)


def estimates(scores: np.ndarray, reps: int = 2000, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """
    :param scores: one score per run
    :param reps: bootstrap resamples
    :param seed: seed of the bootstrap
    :return: ``statistic -> (point, low, high)``: the mean, median and IQM with the 2.5 and 97.5 percentiles of
        the statistic over ``reps`` resamples of the runs with replacement (SciPy's percentile bootstrap; NaN
        bounds for a single run)
    """
    from scipy.stats import bootstrap

    scores = np.asarray(scores, dtype=np.float64)
    result = {}
    for name, function in _FUNCTIONS.items():
        low = high = math.nan
        if len(scores) > 1:
            interval = bootstrap(
                (scores,),
                function,
                n_resamples=reps,
                confidence_level=0.95,
                method="percentile",
                vectorized=True,
                rng=np.random.default_rng(seed),
            ).confidence_interval
            low, high = float(interval.low), float(interval.high)
        result[name] = (float(function(scores, axis=-1)), low, high)
    return result


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """
    :param successes: successful trials (e.g. episodes that reached the goal)
    :param trials: all trials
    :param confidence: coverage of the interval, in (0, 1)
    :return: the Wilson score interval of the success probability: unlike the normal approximation it stays in
        [0, 1] and is not empty at 0 or ``trials`` successes (0 of 20 gives [0, 0.161] at 95%)
    :raises ValueError: for no trials, successes outside [0, trials] or a confidence outside (0, 1)
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need trials >= 1 and 0 <= successes <= trials, got {successes} of {trials}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    rate = successes / trials
    centre = (rate + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(rate * (1 - rate) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    # At 0 (or ``trials``) successes the bound is 0 (or 1) exactly; computed, it is off by a rounding error.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    return low, 1.0 if successes == trials else min(1.0, centre + half)


def probability_of_improvement(scores: np.ndarray, baseline: np.ndarray) -> float:
    """
    :param scores: one score per run of the method
    :param baseline: one score per run of the baseline
    :return: P(a random run of the method scores above a random run of the baseline), ties counting half (the
        Mann-Whitney U statistic over the number of pairs, as rliable's ``probability_of_improvement``)
    """
    scores, baseline = np.asarray(scores, dtype=np.float64), np.asarray(baseline, dtype=np.float64)
    above = (scores[:, None] > baseline[None, :]).mean()
    ties = (scores[:, None] == baseline[None, :]).mean()
    return float(above + 0.5 * ties)
