"""
Learning curves of runs written with :class:`~sb3_toc.lab.MetricsCallback`.

A run folder holds ``config.json`` (a JSON object with at least ``"method"`` (str), ``"seed"``
(int) and ``"env"`` (str)) and ``metrics.csv`` (one row per episode, columns
:data:`~sb3_toc.lab.CSV_COLUMNS`, rows of several phases allowed). Runs of the same env and
method are the seeds of one curve (tables with confidence intervals: :mod:`sb3_toc.lab.report`).

.. code-block:: python

    from sb3_toc.lab.plotting import learning_curves, plot_runs

    plot_runs(["runs/toc_0", "runs/toc_1", "runs/icm_0", "runs/icm_1"], "curves.png", metrics=["success"])

Only finished runs are drawn (:func:`read_runs`, :func:`part_way_reason`): a folder holding a run that is part-way,
or one not started (no ``metrics.csv``), is left out with a warning naming it and why; ``include_unfinished=True``
(``--include-unfinished``) draws the part-way runs too, and the legend says how many of a line's seeds are part-way.
How a folder is read and which folders count: :mod:`sb3_toc.lab.run_reader`.

Across seeds, the standard deviation is the population one (``ddof=0``: 0 for a single seed).
Episodes whose metric is NaN (e.g. ``steps_to_success`` of a failed episode) are left out of the means.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_toc.lab.episode_metrics import METRIC_BOUNDS, METRIC_NAMES
from sb3_toc.lab.run_reader import (  # noqa: F401  (the names this module gave before run_reader)
    EVALUATION_FILE,
    TRAINING_FILES,
    LeftOutRunWarning,
    Run,
    load_distinct_runs,
    load_run,
    part_way_reason,
    read_runs,
)


def _groups(runs: list[Run], phase: str) -> dict[tuple[str, str], list[Run]]:
    """:return: the runs with episodes of ``phase``, grouped by (env, method) in order of first appearance"""
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        if phase in run.phases:
            groups.setdefault((run.env, run.method), []).append(run)
    return groups


def _nan_mean_std(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:return: mean and population std over axis 0 of the finite values (NaN where there is none)"""
    finite = np.isfinite(values)
    count = finite.sum(axis=0)
    filled = np.where(finite, values, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = filled.sum(axis=0) / count
        variance = np.where(finite, (values - mean) ** 2, 0.0).sum(axis=0) / count
    return mean, np.sqrt(variance)


def _binned_means(timesteps: np.ndarray, values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """:return: the mean of the finite values of each timestep bin (NaN for a bin without any)"""
    bins = len(edges) - 1
    indices = np.clip(np.floor((timesteps - edges[0]) / (edges[-1] - edges[0]) * bins).astype(int), 0, bins - 1)
    finite = np.isfinite(values)
    sums = np.bincount(indices[finite], weights=values[finite], minlength=bins)
    counts = np.bincount(indices[finite], minlength=bins)
    return np.where(counts > 0, sums / np.maximum(counts, 1), math.nan)


@dataclass
class Curve:
    """
    One learning curve: a metric of one (env, method) in one phase, over timestep bins.

    :param phase: the phase
    :param env: the env
    :param method: the method
    :param metric: the metric
    :param seeds: the seeds of the runs averaged (sorted)
    :param steps: the centre of each timestep bin
    :param mean: per bin, the mean across seeds of each run's mean over its episodes in the bin
        (NaN where no run has an episode with the metric)
    :param std: per bin, the std across seeds of those run means
    :param low: per bin, the 2.5th percentile of the bootstrap distribution of ``mean`` over the seeds (the run means
        resampled with replacement; NaN where fewer than two seeds have a value)
    :param high: the 97.5th percentile of that distribution
    :param part_way: how many of the runs averaged are part-way (counted with ``include_unfinished``)
    """

    phase: str
    env: str
    method: str
    metric: str
    seeds: list[int]
    steps: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    low: np.ndarray
    high: np.ndarray
    part_way: int = 0


#: Bootstrap resamples of each bin's interval, and their seed (fixed, so that the same runs draw the same bands).
BAND_RESAMPLES = 1000
BAND_SEED = 0


def _bootstrap_band(per_run: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """
    :param per_run: ``(runs, bins)`` run means (NaN: no episode of that run in the bin)
    :return: per bin, the 95% percentile-bootstrap interval of the mean over the runs with a value (NaN below two)
    """
    low = np.full(per_run.shape[1], math.nan)
    high = np.full(per_run.shape[1], math.nan)
    for column in range(per_run.shape[1]):
        values = per_run[:, column][np.isfinite(per_run[:, column])]
        if len(values) < 2:
            continue
        means = values[rng.integers(0, len(values), size=(BAND_RESAMPLES, len(values)))].mean(axis=1)
        low[column], high[column] = np.percentile(means, [2.5, 97.5])
    return low, high


def learning_curves(
    run_dirs: Sequence[str | Path],
    metrics: Sequence[str] | None = None,
    bins: int = 20,
    phase: str | None = None,
    include_unfinished: bool = False,
) -> list[Curve]:
    """
    The curves :func:`plot_runs` draws. Each run's episodes of a phase are binned by ``timestep``
    into ``bins`` equal bins over the phase's span, ``[smallest, largest]`` timestep of its
    episodes over all runs, and averaged per bin; then the runs (seeds) of each (env, method) are
    averaged per bin. The span of a first phase is about ``[0, its length]``; a phase that
    continues the timestep count of an earlier one (the adapt phase after exploring) gets all its
    bins over its own steps.

    :param run_dirs: run folders (see the module docstring)
    :param metrics: names of :data:`~sb3_toc.lab.METRIC_NAMES`; ``None``: every metric some
        episode of the reported phases has
    :param bins: number of timestep bins
    :param phase: the phase to report; ``None``: every phase found
    :param include_unfinished: average the part-way runs too (:func:`read_runs`; by default they are left out)
    :return: the curves, by phase, then metric (in the order given), then (env, method) in order
        of first appearance
    """
    _check_curve_arguments(metrics, bins)
    runs, phases = load_distinct_runs(run_dirs, phase, include_unfinished)
    return _curves(runs, phases, metrics, bins)


def _check_curve_arguments(metrics: Sequence[str] | None, bins: int) -> None:
    if bins < 1:
        raise ValueError(f"bins must be a positive integer, got {bins}")
    if metrics is not None:
        unknown = [metric for metric in metrics if metric not in METRIC_NAMES]
        if unknown or len(metrics) == 0:
            raise ValueError(f"unknown metrics {unknown or list(metrics)}; accepted: {list(METRIC_NAMES)}")


def _present_metrics(runs: list[Run], phases: list[str]) -> list[str]:
    """:return: the metrics some episode of ``phases`` has a value for, in :data:`METRIC_NAMES` order"""
    return [
        metric
        for metric in METRIC_NAMES
        if any(np.isfinite(run.phases[name][metric]).any() for run in runs for name in phases if name in run.phases)
    ]


def present_metrics(
    run_dirs: Sequence[str | Path], phase: str | None = None, include_unfinished: bool = False
) -> list[str]:
    """
    :return: the metrics some episode of the runs (of ``phase``; ``None``: any phase) has a value for, of the runs
        :func:`read_runs` counts
    """
    return _present_metrics(*load_distinct_runs(run_dirs, phase, include_unfinished))


def _curves(runs: list[Run], phases: list[str], metrics: Sequence[str] | None, bins: int) -> list[Curve]:
    """:func:`learning_curves` of loaded runs (``metrics`` checked, ``None``: those present)"""
    if metrics is None:
        metrics = _present_metrics(runs, phases)
        if not metrics:
            raise ValueError(
                f"no episode of the phases {phases} has a value for any of the metrics {list(METRIC_NAMES)}"
            )
    curves = []
    for name in phases:
        groups = _groups(runs, name)
        timesteps = np.concatenate([run.phases[name]["timestep"] for group in groups.values() for run in group])
        low, high = float(np.min(timesteps)), float(np.max(timesteps))
        edges = np.linspace(low, max(high, low + 1.0), bins + 1)
        for metric in metrics:
            for (env, method), group in groups.items():
                per_run = np.array(
                    [_binned_means(run.phases[name]["timestep"], run.phases[name][metric], edges) for run in group]
                )
                mean, std = _nan_mean_std(per_run)
                # A generator of its own per curve: a curve's band does not depend on which others are drawn.
                low, high = _bootstrap_band(per_run, np.random.default_rng(BAND_SEED))
                seeds = sorted(run.seed for run in group)
                steps = (edges[:-1] + edges[1:]) / 2
                part_way = sum(bool(run.part_way) for run in group)
                curves.append(Curve(name, env, method, metric, seeds, steps, mean, std, low, high, part_way))
    return curves


#: What :func:`plot_runs` draws by default: the paper's four metrics.
PAPER_METRICS = ("success", "episode_steps", "touch_interaction", "object_movement")
#: The bands :func:`plot_runs` draws around a mean: ± one std across seeds, or the bootstrap interval of the mean.
BANDS = ("std", "bootstrap")
#: The most panels :func:`plot_runs` puts side by side.
PANELS_PER_ROW = 4


def plot_runs(
    run_dirs: Sequence[str | Path],
    out: str | Path,
    metrics: Sequence[str] | None = None,
    bins: int = 20,
    phase: str | None = None,
    band: str = "std",
    include_unfinished: bool = False,
) -> Path:
    """
    Draw learning curves like the paper's figures (the :func:`learning_curves`): one subplot per
    metric, one row of subplots per phase, one line per (env, method) with the mean across seeds
    and a band (``band``); x is env steps. Needs matplotlib (``pip install sb3-toc[plots]``).

    :param run_dirs: run folders (see the module docstring)
    :param out: the PNG file to write (its folder is created)
    :param metrics: metrics to draw (names of :data:`~sb3_toc.lab.METRIC_NAMES`, or ``["all"]``: every metric
        some episode has); ``None``: the paper's four, :data:`PAPER_METRICS` (those some episode has). At most
        :data:`PANELS_PER_ROW` panels a row: more metrics wrap onto further rows of the same phase.
    :param bins: number of timestep bins
    :param phase: the phase to draw; ``None``: every phase found
    :param band: (drawn within the values a metric can take, :data:`~sb3_toc.lab.episode_metrics.METRIC_BOUNDS`)
        ``"std"``: ± one std across seeds; ``"bootstrap"``: the 95% percentile-bootstrap interval of the
        mean across seeds (none for a single seed)
    :param include_unfinished: draw the part-way runs too (:func:`read_runs`), the legend saying how many of each
        line's seeds are part-way; by default they are left out
    :return: the path of the PNG
    :raises ValueError: for an unknown ``band``
    """
    if band not in BANDS:
        raise ValueError(f"unknown band {band!r}: accepted are {list(BANDS)}")
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as error:
        raise ImportError(
            "plot_runs needs matplotlib: pip install 'sb3-toc[plots]' (or pip install matplotlib)"
        ) from error
    wanted = None if metrics is None or list(metrics) == ["all"] else metrics
    _check_curve_arguments(wanted, bins)
    runs, phases_found = load_distinct_runs(run_dirs, phase, include_unfinished)
    if metrics is None:  # the paper's four that the runs have, else every metric they have
        present = _present_metrics(runs, phases_found)
        wanted = [metric for metric in PAPER_METRICS if metric in present] or None
    curves = _curves(runs, phases_found, wanted, bins)
    phases = list(dict.fromkeys(curve.phase for curve in curves))
    names = list(dict.fromkeys(curve.metric for curve in curves))
    several_envs = len({curve.env for curve in curves}) > 1
    columns = min(PANELS_PER_ROW, len(names))
    rows_per_phase = -(-len(names) // columns)

    figure = Figure(figsize=(4.5 * columns, 3.2 * rows_per_phase * len(phases)), layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.subplots(rows_per_phase * len(phases), columns, squeeze=False)

    def panel(phase_name: str, metric: str) -> Any:
        index = names.index(metric)
        return grid[phases.index(phase_name) * rows_per_phase + index // columns][index % columns]

    for unused in range(len(names), rows_per_phase * columns):  # the empty panels of a row not filled
        for phase_index in range(len(phases)):
            grid[phase_index * rows_per_phase + unused // columns][unused % columns].set_visible(False)
    for curve in curves:
        ax = panel(curve.phase, curve.metric)
        method = f"{curve.method} ({curve.env})" if several_envs else curve.method
        n_seeds = len(curve.seeds)
        label = f"{method}, {n_seeds} seed{'s' * (n_seeds > 1)}"
        if curve.part_way:
            label += f", {curve.part_way} part-way"
        (line,) = ax.plot(curve.steps, curve.mean, marker="o", markersize=3, label=label)
        low, high = (curve.mean - curve.std, curve.mean + curve.std) if band == "std" else (curve.low, curve.high)
        if curve.metric in METRIC_BOUNDS:  # a rate's band stays in [0, 1], a count's above 0
            low, high = np.clip(low, *METRIC_BOUNDS[curve.metric]), np.clip(high, *METRIC_BOUNDS[curve.metric])
        ax.fill_between(curve.steps, low, high, color=line.get_color(), alpha=0.25, linewidth=0)
    for phase_name in phases:
        for metric in names:
            ax = panel(phase_name, metric)
            ax.set_title(f"{phase_name}: {metric}")
            ax.set_xlabel("env steps")
            ax.grid(alpha=0.3)
            drawn = [curve for curve in curves if (curve.phase, curve.metric) == (phase_name, metric)]
            if not any(np.isfinite(curve.mean).any() for curve in drawn):
                ax.text(0.5, 0.5, "no episode has this metric", ha="center", va="center", transform=ax.transAxes)
        panel(phase_name, names[0]).legend(fontsize="small")
    what = "± one std across seeds" if band == "std" else "band: the 95% bootstrap interval of the mean over seeds"
    figure.suptitle(f"mean over seeds of each run's mean per step bin; {what}", fontsize="medium")
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png", dpi=100)
    return path
