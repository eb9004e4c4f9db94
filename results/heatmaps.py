"""One figure of the object and hand x-y heat maps, early and late in exploration, per method (seeds summed).

    python results/heatmaps.py runs/results/Playing-v0__* --out results/playing_heatmaps.png

Reads each run's ``heatmaps_explore.npz`` (written by ``sb3_toc.MetricsCallback``: counts of positions over the
first and the last ``heatmap_steps`` env steps of the phase) and ``config.json``. Each panel shows the share of
steps per bin, on a log colour scale.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

PANELS = ("object_early", "object_late", "hand_early", "hand_late")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--out", required=True)
    parser.add_argument("--phase", default="explore")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    counts: dict[str, dict[str, np.ndarray]] = defaultdict(dict)
    seeds: dict[str, int] = defaultdict(int)
    edges = None
    for run_dir in map(Path, args.run_dirs):
        method = json.loads((run_dir / "config.json").read_text())["method"]
        with np.load(run_dir / f"heatmaps_{args.phase}.npz") as saved:
            edges = (saved["x_edges"], saved["y_edges"])
            for panel in PANELS:
                counts[method][panel] = counts[method].get(panel, 0) + saved[panel]
        seeds[method] += 1
    assert edges is not None
    methods = sorted(counts, key=lambda name: (name != "sac", name))
    figure, axes = plt.subplots(len(methods), len(PANELS), figsize=(3.2 * len(PANELS), 3.0 * len(methods)))
    axes = np.atleast_2d(axes)
    extent = (edges[1][0], edges[1][-1], edges[0][0], edges[0][-1])
    for row, method in enumerate(methods):
        for column, panel in enumerate(PANELS):
            share = counts[method][panel] / max(counts[method][panel].sum(), 1)
            axis = axes[row, column]
            axis.imshow(
                np.ma.masked_equal(share, 0), origin="lower", extent=extent, norm=LogNorm(1e-4, 1), cmap="viridis"
            )
            axis.set_title(f"{method} ({seeds[method]} seeds): {panel.replace('_', ', ')}", fontsize=9)
            axis.set_xlabel("y (m)")
            axis.set_ylabel("x (m)")
    figure.tight_layout()
    figure.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
