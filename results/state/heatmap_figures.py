"""One figure of the object and hand x-y heat maps, early and late in exploration, per method (seeds summed).

    python results/state/heatmap_figures.py runs/results/Playing-v0__* --out results/archive/playing_heatmaps.png
    python results/state/heatmap_figures.py results/archive/downstream/opening --out heatmaps.png --table hand_range.csv

Reads each run's ``heatmaps_explore.npz`` (written by ``sb3_toc.lab.MetricsCallback``: counts of positions over the
first and the last ``heatmap_steps`` env steps of the phase; ``results/state/collect_runs.py`` copies them without
their resume state) and ``config.json``. Each panel shows the share of steps per bin, on a log colour scale; a
panel with no counts in any run (Opening records no object position) is left out. ``--table`` writes, per run and
window, how widely the hand ranged: the entropy (nats) of its bin distribution, the fewest bins that hold 90%
of its steps (a hand held at one place: 0 nats, 1 bin), and its mean x and y (from the bin centres); and prints
them per method (mean [min, max] over runs).
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from sb3_toc.lab import heatmap_file
from sb3_toc.lab.heatmaps import HEATMAP_NAMES
from sb3_toc.lab.report import find_runs
from sb3_toc.lab.run_folder import CONFIG_FILE, read_json


def hand_range(counts: np.ndarray) -> tuple[float, int]:
    """:return: the entropy (nats) of the distribution of ``counts`` over bins, and the fewest bins holding 90%"""
    share = np.sort(counts.ravel())[::-1] / max(counts.sum(), 1)
    nonzero = share[share > 0]
    entropy = float(-(nonzero * np.log(nonzero)).sum()) + 0.0  # not -0.0
    bins = int(np.searchsorted(np.cumsum(share), 0.9 - 1e-12) + 1) if nonzero.size else 0
    return entropy, bins


def mean_position(counts: np.ndarray, x_edges: np.ndarray, y_edges: np.ndarray) -> tuple[float, float]:
    """:return: the mean x and y (m) of the positions counted in ``counts`` (bin centres; nan if none)"""
    total = counts.sum()
    if total == 0:
        return math.nan, math.nan
    x_centres, y_centres = (x_edges[:-1] + x_edges[1:]) / 2, (y_edges[:-1] + y_edges[1:]) / 2
    return float(counts.sum(axis=1) @ x_centres / total), float(counts.sum(axis=0) @ y_centres / total)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+", type=Path, help="run folders or folders holding them")
    parser.add_argument("--out", required=True)
    parser.add_argument("--phase", default="explore")
    parser.add_argument("--table", default=None, help="CSV of the hand's range per run and window")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    counts: dict[str, dict[str, np.ndarray]] = defaultdict(dict)
    seeds: dict[str, int] = defaultdict(int)
    edges = None
    rows = []
    try:
        run_dirs = find_runs(args.run_dirs)
    except ValueError as error:  # neither a run folder nor a folder of them
        raise SystemExit(str(error)) from None
    for run_dir in run_dirs:
        config = read_json(run_dir / CONFIG_FILE)
        method = config["method"]
        with np.load(run_dir / heatmap_file(args.phase)) as saved:
            edges = (saved["x_edges"], saved["y_edges"])
            for panel in HEATMAP_NAMES:
                counts[method][panel] = counts[method].get(panel, 0) + saved[panel]
            for window in ("early", "late"):
                entropy, bins = hand_range(saved[f"hand_{window}"])
                x, y = mean_position(saved[f"hand_{window}"], *edges)
                rows.append((run_dir.name, method, config["seed"], window, entropy, bins, x, y))
        seeds[method] += 1
    if edges is None:
        raise SystemExit("no run folders given")
    if args.table is not None:
        with open(args.table, "w", newline="") as file:
            writer = csv.writer(file)
            header = ("run", "method", "seed", "window", "hand_entropy_nats", "hand_bins_90", "hand_x", "hand_y")
            writer.writerow(header)
            writer.writerows((*row[:4], f"{row[4]:.3f}", row[5], f"{row[6]:.3f}", f"{row[7]:.3f}") for row in rows)
        print(f"wrote {args.table}")
        for method in sorted({row[1] for row in rows}, key=lambda name: (name != "sac", name)):
            for window in ("early", "late"):
                picked = [row for row in rows if row[1] == method and row[3] == window]
                entropies, bins = [row[4] for row in picked], [row[5] for row in picked]
                xs, ys = [row[6] for row in picked], [row[7] for row in picked]
                print(
                    f"{method} {window}: hand entropy {np.mean(entropies):.2f} nats [{min(entropies):.2f}, "
                    f"{max(entropies):.2f}], bins holding 90% {np.mean(bins):.0f} [{min(bins)}, {max(bins)}], "
                    f"mean x {np.mean(xs):.3f} m [{min(xs):.3f}, {max(xs):.3f}], mean y {np.mean(ys):.3f} m "
                    f"[{min(ys):.3f}, {max(ys):.3f}] ({len(picked)} runs)"
                )
    panels = [panel for panel in HEATMAP_NAMES if any(counts[method][panel].sum() > 0 for method in counts)]
    methods = sorted(counts, key=lambda name: (name != "sac", name))
    figure, axes = plt.subplots(len(methods), len(panels), figsize=(3.2 * len(panels), 3.0 * len(methods)))
    axes = np.atleast_2d(axes)
    extent = (edges[1][0], edges[1][-1], edges[0][0], edges[0][-1])
    for row, method in enumerate(methods):
        for column, panel in enumerate(panels):
            share = counts[method][panel] / max(counts[method][panel].sum(), 1)
            axis = axes[row, column]
            image = axis.imshow(
                np.ma.masked_equal(share, 0), origin="lower", extent=extent, norm=LogNorm(1e-4, 1), cmap="viridis"
            )
            figure.colorbar(image, ax=axis, label="share of steps", shrink=0.85)
            axis.set_title(f"{method} ({seeds[method]} seeds): {panel.replace('_', ', ')}", fontsize=9)
            axis.set_xlabel("y (m)")
            axis.set_ylabel("x (m)")
    figure.tight_layout()
    figure.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
