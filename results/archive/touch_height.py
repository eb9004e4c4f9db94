"""Where the force readings of a run come from: the share of steps with a non-zero force reading, and how many of
those have the hand at its lowest height (fingertips at the table), early and late in the run.

    python results/archive/touch_height.py runs/results/Playing-v0__*

Reads each run's replay buffer saved at the end of exploration (``switch/replay_buffer.pkl``, a
``FrameOnceDictReplayBuffer`` holding the whole 20k-step run); the touch vector holds the hand position (0:3) and
the force readings (5:11).
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np

#: Hand heights below this are at the bottom of the workspace (1 cm is the lowest): fingertips at the table.
LOW_HAND_Z = 0.02
WINDOW = 5_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    print("| run | steps | force > 0, first 5k | force > 0, last 5k | of those late: hand z < 2 cm |")
    print("| --- | --- | --- | --- | --- |")
    for run_dir in map(Path, args.run_dirs):
        with (run_dir / "switch" / "replay_buffer.pkl").open("rb") as file:
            buffer = pickle.load(file)
        touch = buffer.observations["touch"][: buffer.size(), 0]
        pressed = np.abs(touch[:, 5:]).sum(axis=1) > 0
        low = touch[:, 2] < LOW_HAND_Z
        late = slice(len(touch) - WINDOW, len(touch))
        print(
            f"| {run_dir.name} | {len(touch)} | {pressed[:WINDOW].mean():.3f} | {pressed[late].mean():.3f} | "
            f"{(pressed[late] & low[late]).sum() / max(pressed[late].sum(), 1):.2f} |"
        )


if __name__ == "__main__":
    main()
