"""Markdown tables of the Playing comparison from its committed run files (see results/archive/README.md).

    python results/archive/summarize.py results/archive/playing/Playing-v0__*

Each run's value of a metric is the mean over its episodes (all of them, or those of the last quarter of the
run's steps). Per method: the mean over seeds with a 95% bootstrap confidence interval (10,000 resamples of the
seeds, percentile interval), the median over seeds, and the ratio of the method's median to SAC's; then every
run's row; then what curiosity paid for: the mean stored reward of steps touching the cube, touching the table and
touching neither, early (the first 5,000 steps after learning starts) and late (the last 5,000) in each run.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from sb3_toc.lab.plotting import Run, load_run

METRICS = (
    "touch_interaction",
    "object_touch_interaction",
    "touch_contacts",
    "object_movement",
    "object_displacement_mm",
    "table_contacts",
)
REWARDS = ("reward_object_contact", "reward_table_contact", "reward_free_motion")
#: The share of each run's steps, at its end, that "late in training" covers.
LATE_FRACTION = 0.25
#: Steps before learning starts (the cpu preset's learning_starts) and the width of the early / late windows.
LEARNING_STARTS, WINDOW = 1_000, 5_000
BOOTSTRAP_SAMPLES = 10_000


def episodes_of(run: Run) -> dict[str, np.ndarray]:
    return run.phases["explore"]


def run_value(run: Run, metric: str, late: bool) -> float:
    """:return: the run's mean of ``metric`` over its episodes, or over those ending in the last quarter of its steps"""
    episodes = episodes_of(run)
    steps = episodes["timestep"]
    keep = steps > steps.max() * (1 - LATE_FRACTION) if late else np.ones(len(steps), dtype=bool)
    return float(np.nanmean(episodes[metric][keep]))


def bootstrap_interval(values: np.ndarray, seed: int = 0) -> tuple[float, float]:
    """:return: the 95% percentile bootstrap interval of the mean of ``values`` (resampling them)"""
    rng = np.random.default_rng(seed)
    means = rng.choice(values, size=(BOOTSTRAP_SAMPLES, len(values)), replace=True).mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


def method_table(runs: list[Run], late: bool, title: str) -> str:
    values: dict[str, dict[str, np.ndarray]] = defaultdict(dict)
    by_method: dict[str, list[Run]] = defaultdict(list)
    for run in runs:
        by_method[run.method].append(run)
    for method, group in by_method.items():
        for metric in METRICS:
            values[method][metric] = np.array([run_value(run, metric, late) for run in group])
    lines = [
        f"**{title}**",
        "",
        "| method | seeds | " + " | ".join(METRICS) + " |",
        "|" + " --- |" * (2 + len(METRICS)),
    ]
    for method in sorted(by_method, key=lambda name: (name != "sac", name)):
        cells = []
        for metric in METRICS:
            seeds = values[method][metric]
            low, high = bootstrap_interval(seeds)
            cell = f"{seeds.mean():.4g} [{low:.4g}, {high:.4g}]; median {np.median(seeds):.4g}"
            baseline = np.median(values["sac"][metric]) if "sac" in values else 0.0
            if method != "sac" and baseline != 0:
                cell += f" ({np.median(seeds) / baseline:.2f}x)"
            cells.append(cell)
        lines.append(f"| {method} | {len(by_method[method])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def per_run(runs: list[Run]) -> str:
    lines = ["**Per run (all episodes / last quarter)**", "", "| method | seed | " + " | ".join(METRICS) + " |"]
    lines.append("|" + " --- |" * (2 + len(METRICS)))
    for run in runs:
        cells = [f"{run_value(run, m, False):.4g} / {run_value(run, m, True):.4g}" for m in METRICS]
        lines.append(f"| {run.method} | {run.seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def rewards_paid(runs: list[Run]) -> str:
    """The mean over episodes of each episode's mean stored reward per kind of step, early and late."""
    lines = [
        "**What curiosity paid for: mean stored reward of steps touching the cube / the table / neither "
        f"(episodes ending in steps {LEARNING_STARTS:,}-{LEARNING_STARTS + WINDOW:,}, and in the last {WINDOW:,})**",
        "",
        "| method | seed | early: cube | early: table | early: free | late: cube | late: table | late: free |",
        "|" + " --- |" * 8,
    ]
    for run in runs:
        if run.method == "sac":
            continue
        episodes = episodes_of(run)
        steps = episodes["timestep"]
        windows = (
            (steps > LEARNING_STARTS) & (steps <= LEARNING_STARTS + WINDOW),
            steps > steps.max() - WINDOW,
        )
        cells = []
        for window in windows:
            for name in REWARDS:
                chosen = episodes[name][window]
                cells.append("-" if np.all(np.isnan(chosen)) else f"{np.nanmean(chosen):.3g}")
        lines.append(f"| {run.method} | {run.seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    runs = sorted(map(load_run, args.run_dirs), key=lambda run: (run.method != "sac", run.method, run.seed))
    steps = sorted({int(episodes_of(run)["timestep"].max()) for run in runs})
    print(f"{len(runs)} runs, last episode at step {steps}")
    print()
    print(method_table(runs, False, "All episodes: mean over seeds [95% bootstrap CI]; median (median / SAC's)"))
    print()
    print(method_table(runs, True, "Last quarter of the steps"))
    print()
    print(per_run(runs))
    print()
    print(rewards_paid(runs))


if __name__ == "__main__":
    main()
