"""
What the stored intrinsic rewards pay for, read from each run's replay buffer at the switch (the rewards as the
final curiosity module computes them: the buffer is refreshed at the end of exploration). Per run: the share of
transitions and their mean / median reward by the state they lead to: the hand within 1 cm of an x-y bound of
Playing's workspace or inside it, a non-zero force reading or none; and, for the first, middle and last 5,000
transitions, the share that end at a bound with the mean reward there and inside.

    python results/archive/reward_by_state.py runs/results/Playing-v0__toc-pure__0 ...

The buffers are not in the repository (the run folders are not committed); this prints what a run folder holds.
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np

#: Playing's hand x-y bounds (minitouch_envs.tasks.playing.Playing).
LOW, HIGH = np.array([0.50, -0.20]), np.array([0.75, 0.25])
WINDOW = 5_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    print("| run | next state | share | mean reward | median reward |")
    print("| --- | --- | ---: | ---: | ---: |")
    windows = []
    for run_dir in sorted(args.run_dirs):
        with (Path(run_dir) / "switch" / "replay_buffer.pkl").open("rb") as file:
            buffer = pickle.load(file)
        count = buffer.size()
        touch, rewards = buffer.observations["touch"][:count, 0], buffer.rewards[:count, 0]
        # Transition i leads to the observation in slot i + 1 (one env, stored in order), except at the 1 in 200
        # transitions that end an episode, where slot i + 1 starts the next one: an approximation there.
        hand, reward = touch[1:, :2], rewards[:-1]
        at_bound = np.minimum(hand - LOW, HIGH - hand).min(axis=1) < 0.01
        force = np.abs(touch[1:, 5:]).sum(axis=1) > 0
        name = Path(run_dir).name
        for label, mask in (("at a bound", at_bound), ("inside", ~at_bound), ("force", force), ("no force", ~force)):
            print(
                f"| {name} | {label} | {mask.mean():.3f} | {reward[mask].mean():.4g} | {np.median(reward[mask]):.3g} |"
            )
        for start in (0, (count - WINDOW) // 2, count - 1 - WINDOW):
            part = slice(start, start + WINDOW)
            mask, values = at_bound[part], reward[part]
            windows.append(
                f"| {name} | {start:,}-{start + WINDOW:,} | {mask.mean():.2f} | {values[mask].mean():.4g} | "
                f"{values[~mask].mean():.4g} |"
            )
    print()
    print("| run | transitions | share ending at a bound | mean reward there | mean reward inside |")
    print("| --- | --- | ---: | ---: | ---: |")
    print("\n".join(windows))


if __name__ == "__main__":
    main()
