"""Markdown tables of the Playing comparison from its run folders (see results/README.md).

    python results/summarize.py runs/results/Playing-v0__*

For each method: the mean ± std across seeds of each run's mean over its episodes, over all of the run's
episodes and over its last quarter (late in training), and the ratio of each method's mean to SAC's.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from sb3_toc.plotting import load_run

METRICS = ("touch_interaction", "object_movement", "object_displacement_mm", "touch_contacts")


def run_means(run_dirs: list[str], late_fraction: float | None) -> dict[str, dict[str, list[float]]]:
    """:return: method -> metric -> per-seed means (over all episodes, or the last ``late_fraction`` of them)"""
    means: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for run_dir in run_dirs:
        run = load_run(run_dir)
        episodes = run.phases["explore"]
        count = len(episodes["timestep"])
        start = 0 if late_fraction is None else round(count * (1 - late_fraction))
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


def per_seed(run_dirs: list[str]) -> str:
    """:return: one row per run: its means over all episodes and over the last quarter"""
    lines = ["**Per run (all episodes / last quarter)**", "", "| method | seed | " + " | ".join(METRICS) + " |"]
    lines.append("|" + " --- |" * (2 + len(METRICS)))
    for run_dir in sorted(run_dirs, key=lambda path: (load_run(path).method != "sac", load_run(path).method, path)):
        run = load_run(run_dir)
        episodes = run.phases["explore"]
        late = round(len(episodes["timestep"]) * 0.75)
        cells = [f"{np.nanmean(episodes[m]):.4g} / {np.nanmean(episodes[m][late:]):.4g}" for m in METRICS]
        lines.append(f"| {run.method} | {run.seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    print(table(run_means(args.run_dirs, None), "All episodes (mean ± std across seeds; ratio to SAC)"))
    print()
    print(table(run_means(args.run_dirs, 0.25), "Last quarter of the episodes"))
    print()
    print(per_seed(args.run_dirs))


if __name__ == "__main__":
    main()
