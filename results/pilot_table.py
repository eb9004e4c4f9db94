"""One row per run folder: the Playing metrics over all episodes and over the last quarter of the steps.

    python results/pilot_table.py results/playing/Playing-v0__toc-pure__0 results/playing_pilot/*

For runs of one method and seed that differ in one setting (results/run_playing_pilot.sh), where
``results/summarize.py`` would pool them as seeds. Reads each folder's ``config.json`` and ``metrics.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

METRICS = ("object_touch_interaction", "touch_contacts", "object_displacement_mm", "table_contacts")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+", type=Path)
    args = parser.parse_args()
    print("| run | what differs | episodes | " + " | ".join(f"{name} (all / last quarter)" for name in METRICS) + " |")
    print("| --- | --- | ---: |" + " ---: |" * len(METRICS))
    for run_dir in args.run_dirs:
        config = json.loads((run_dir / "config.json").read_text())
        with (run_dir / "metrics.csv").open(newline="") as file:
            rows = list(csv.DictReader(file))
        total = config["total_steps"]
        late = [row for row in rows if int(row["timestep"]) > total - total // 4]
        cells = []
        for name in METRICS:
            values = [np.mean([float(row[name]) for row in subset]) for subset in (rows, late)]
            cells.append(" / ".join(f"{value:.3g}" for value in values))
        differs = ", ".join(f"{key}={value}" for key, value in config["overrides"].items() if key not in _COMMON)
        print(f"| {run_dir.name} | {differs or config['env']} | {len(rows)} | " + " | ".join(cells) + " |")


#: The overrides every run of the pilot shares.
_COMMON = ("torch.num_threads", "sac.buffer_size", "callback.refresh_freq")

if __name__ == "__main__":
    main()
