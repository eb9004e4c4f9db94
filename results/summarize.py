"""Markdown tables of the Playing comparison from its run folders (see results/README.md).

    python results/summarize.py runs/results/Playing-v0__*

For each method: the mean ± std across seeds of each run's mean over its episodes, over all of the run's
episodes and over its last quarter (late in training), and the ratio of each method's mean to SAC's.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from sb3_toc.plotting import Run, load_run

METRICS = ("touch_interaction", "object_movement", "object_displacement_mm", "touch_contacts")
#: Share of each run's episodes, at its end, that "late in training" covers.
LATE_FRACTION = 0.25


def late_start(count: int) -> int:
    """:return: the index of the first of the last ``LATE_FRACTION`` of ``count`` episodes"""
    return round(count * (1 - LATE_FRACTION))


def run_means(runs: list[Run], late: bool) -> dict[str, dict[str, list[float]]]:
    """:return: method -> metric -> per-seed means (over all episodes, or over the late ones)"""
    means: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for run in runs:
        episodes = run.phases["explore"]
        count = len(episodes["timestep"])
        start = late_start(count) if late else 0
        for metric in METRICS:
            means[run.method][metric].append(float(np.nanmean(episodes[metric][start:])))
        means[run.method]["episodes"].append(float(count - start))
    return means


def table(means: dict[str, dict[str, list[float]]], title: str) -> str:
    header = "| method | seeds | episodes/seed | " + " | ".join(METRICS) + " |"
    lines = [f"**{title}**", "", header, "|" + " --- |" * (3 + len(METRICS))]
    baseline = means.get("sac")
    for method in sorted(means, key=lambda name: (name != "sac", name)):
        values = means[method]
        cells = []
        for metric in METRICS:
            seeds = np.array(values[metric])
            cell = f"{seeds.mean():.4g} ± {seeds.std():.2g}"
            if baseline is not None and method != "sac":
                cell += f" ({seeds.mean() / np.mean(baseline[metric]):.2f}x)"
            cells.append(cell)
        episodes = int(np.mean(values["episodes"]))
        lines.append(f"| {method} | {len(values[METRICS[0]])} | {episodes} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def per_seed(runs: list[Run]) -> str:
    """:return: one row per run: its means over all episodes and over the last quarter"""
    lines = ["**Per run (all episodes / last quarter)**", "", "| method | seed | " + " | ".join(METRICS) + " |"]
    lines.append("|" + " --- |" * (2 + len(METRICS)))
    for run in runs:
        episodes = run.phases["explore"]
        late = late_start(len(episodes["timestep"]))
        cells = [f"{np.nanmean(episodes[m]):.4g} / {np.nanmean(episodes[m][late:]):.4g}" for m in METRICS]
        lines.append(f"| {run.method} | {run.seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    runs = sorted(map(load_run, args.run_dirs), key=lambda run: (run.method != "sac", run.method, str(run.path)))
    print(table(run_means(runs, late=False), "All episodes (mean ± std across seeds; ratio to SAC)"))
    print()
    print(table(run_means(runs, late=True), "Last quarter of the episodes"))
    print()
    print(per_seed(runs))


if __name__ == "__main__":
    main()
