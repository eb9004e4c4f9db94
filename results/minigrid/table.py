"""
The MiniGrid grid's table (issue 45), recomputed from the committed run folders.

.. code-block:: bash

    python results/minigrid/table.py results/minigrid [--out results/minigrid]

For each run folder (``config.json``, ``metrics.csv``, ``evaluation.json`` of ``results/minigrid/train.py``):

* ``eval_success``: the final policy's success rate over its evaluation episodes (sampled actions);
* ``late_success``: the share of the training episodes ending in the last 20% of the run's steps that reached the
  goal; ``late_steps``: their mean length (the env's limit is 640 steps);
* ``first_success``: the env step at the end of the first training episode that reached the goal (NaN: none);
* ``late_intrinsic_per_step``: the mean intrinsic reward per step of those late episodes (curiosity runs).

Writes ``runs.csv`` (every run's row) and ``table.md`` (per configuration: the mean, median and IQM over seeds of
each figure with 95% percentile-bootstrap intervals, and the number of runs); a run without ``evaluation.json`` (not
finished) is left out and named.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np

from sb3_toc.lab.report import estimates

LATE_SHARE = 0.2
FIGURES = ("eval_success", "late_success", "late_steps", "first_success", "late_intrinsic_per_step")
CONFIG_ORDER = ("ppo", "rnd_one_head", "rnd_two_heads")


def run_row(run_dir: Path) -> dict[str, object]:
    """:return: the run's settings and figures (see the module docstring)"""
    config = json.loads((run_dir / "config.json").read_text())
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    with (run_dir / "metrics.csv").open(newline="") as file:
        rows = list(csv.DictReader(file))
    timestep = np.array([int(row["timestep"]) for row in rows], dtype=float)
    success = np.array([int(row["success"]) for row in rows], dtype=float)
    length = np.array([float(row["episode_steps"]) for row in rows])
    intrinsic = np.array([float(row["intrinsic_return"]) for row in rows])
    late = timestep > (1 - LATE_SHARE) * config["steps"]
    nan = math.nan
    return {
        "run": run_dir.name,
        "config": config["config"],
        "seed": config["seed"],
        "steps": config["steps"],
        "episodes": len(rows),
        "eval_success": evaluation["success_rate"],
        "late_success": float(success[late].mean()) if late.any() else nan,
        "late_steps": float(length[late].mean()) if late.any() else nan,
        "first_success": float(timestep[success > 0][0]) if (success > 0).any() else nan,
        "late_intrinsic_per_step": float(intrinsic[late].sum() / length[late].sum()) if late.any() else nan,
    }


def _format(value: float) -> str:
    if math.isnan(value):
        return "nan"
    return f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3f}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="the MiniGrid grid's table")
    parser.add_argument("runs", type=Path, help="the folder holding the run folders")
    parser.add_argument("--out", type=Path, default=None, help="where runs.csv and table.md go (default: runs)")
    args = parser.parse_args(argv)
    out = args.out or args.runs
    folders = sorted(path.parent for path in args.runs.glob("*/config.json"))
    unfinished = [folder.name for folder in folders if not (folder / "evaluation.json").is_file()]
    rows = [run_row(folder) for folder in folders if folder.name not in unfinished]
    if not rows:
        raise SystemExit(f"{args.runs} holds no finished run (config.json, metrics.csv and evaluation.json)")
    rows.sort(key=lambda row: (CONFIG_ORDER.index(str(row["config"])), int(row["seed"])))  # type: ignore[call-overload]
    with (out / "runs.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = [
        "| configuration | runs | figure | mean [95% CI] | median [95% CI] | IQM [95% CI] |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for config in CONFIG_ORDER:
        group = [row for row in rows if row["config"] == config]
        if not group:
            continue
        for figure in FIGURES:
            scores = np.array([float(row[figure]) for row in group])  # type: ignore[arg-type]
            finite = scores[np.isfinite(scores)]
            cells = []
            for statistic in ("mean", "median", "iqm"):
                if len(finite) == 0:
                    cells.append("nan")
                    continue
                point, low, high = estimates(finite)[statistic]
                cells.append(f"{_format(point)} [{_format(low)}, {_format(high)}]")
            counted = f"{len(finite)} of {len(group)}" if len(finite) < len(group) else str(len(group))
            lines.append(f"| {config} | {counted} | {figure} | " + " | ".join(cells) + " |")
    if unfinished:
        lines += ["", f"Left out, not finished (no evaluation.json): {', '.join(unfinished)}."]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
