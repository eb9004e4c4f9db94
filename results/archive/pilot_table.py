"""One row per run folder: the Playing metrics over its exploration episodes and those of the last quarter of its steps.

    python results/archive/pilot_table.py results/archive/playing/Playing-v0__toc-pure__0 \
        results/archive/playing_pilot/*

For runs of one method and seed that differ in one setting (results/archive/run_playing_pilot.sh), where
``results/archive/summarize.py`` would pool them as seeds. Reads each folder's ``config.json`` and ``metrics.csv``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sb3_toc.lab.plotting import load_run
from sb3_toc.lab.report import late_window

METRICS = ("object_touch_interaction", "touch_contacts", "object_displacement_mm", "table_contacts")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+", type=Path)
    args = parser.parse_args()
    print("| run | what differs | episodes | " + " | ".join(f"{name} (all / last quarter)" for name in METRICS) + " |")
    print("| --- | --- | ---: |" + " ---: |" * len(METRICS))
    for run_dir in args.run_dirs:
        run = load_run(run_dir)
        episodes = run.phases["explore"]
        late = late_window(episodes["timestep"], 0, run.config["total_steps"])
        cells = []
        for name in METRICS:
            values = [np.mean(episodes[name]), np.mean(episodes[name][late])]
            cells.append(" / ".join(f"{value:.3g}" for value in values))
        overrides = run.config["overrides"].items()
        differs = ", ".join(f"{key}={value}" for key, value in overrides if key not in _COMMON)
        print(f"| {run_dir.name} | {differs or run.env} | {len(episodes['timestep'])} | " + " | ".join(cells) + " |")


#: The overrides every run of the pilot shares.
_COMMON = ("torch.num_threads", "sac.buffer_size", "callback.refresh_freq")

if __name__ == "__main__":
    main()
