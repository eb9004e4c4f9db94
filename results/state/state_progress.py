"""
Where each run of a grid stands, read from its ``metrics.csv`` while it trains (or from the rows kept of a run that
stopped part-way, ``results/archive/state_opening_partway/``).

.. code-block:: bash

    python results/state/state_progress.py runs/state/state_opening [--window 100] [--curves 200] [--correlate 50]

Per run folder (any folder below the given paths holding ``config.json`` and ``metrics.csv``), one row:

- the phase and env step of its last logged episode (an episode is logged when it ends, so a run is up to one
  episode further on; a resumed run rewrites the rows after its checkpoint);
- per phase, how many episodes succeeded out of how many, and how many of the phase's last ``--window``;
- per phase, the mean ``touch_interaction`` of its first and last ``--window`` episodes.

With ``--curves K``, a second table per run and consecutive block of K episodes: the block's last logged step,
its successes, and the means of ``touch_interaction``, ``touch_contacts``, ``reward_object_contact`` and
``reward_free_motion`` (the mean stored reward of the steps touching the object and of those touching nothing:
what the run's reward paid for; the curiosity methods store the normalised intrinsic reward during the
exploration, before ``sac.reward_scale``).

With ``--correlate K``, per run and phase, over consecutive blocks of K episodes (those with a step touching the
object): the Spearman correlation between a block's successes and its mean ``reward_object_contact``, and between
its successes and that reward of the block before. Neighbouring blocks of one run are not independent: these
describe a run, they test nothing.

Nothing here is a result: a part-way run's figures say how far it got, not how it ends.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from sb3_toc.lab.plotting import Run, load_run
from sb3_toc.lab.report import find_runs

PHASES = ("explore", "adapt")


def phase_cells(run: Run, phase: str, window: int) -> list[str]:
    """:return: the phase's successes (all and last ``window``) and touch interaction (first and last ``window``)"""
    values = run.phases.get(phase)
    if values is None or len(values["timestep"]) == 0:
        return ["-", "-"]
    success = values["success"]
    touch = values["touch_interaction"]
    late = success[-window:]
    successes = f"{int(np.nansum(success)):,} / {len(success):,} ({int(np.nansum(late))} / {len(late)})"
    if np.all(np.isnan(touch)):
        return [successes, "-"]
    return [successes, f"{np.nanmean(touch[:window]):,.0f} / {np.nanmean(touch[-window:]):,.0f}"]


def progress_table(paths: list[str | Path], window: int) -> list[str]:
    """:return: the Markdown table's lines, one row per run folder found below ``paths``"""
    if window < 1:
        raise ValueError(f"window={window!r} must be a positive number of episodes")
    header = ["run", "phase", "last logged step"]
    for phase in PHASES:
        header += [f"{phase}: successes (last {window})", f"{phase}: touch, first / last {window} (N^2)"]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(["---"] * len(header)) + " |"]
    for folder in find_runs(paths):
        run = load_run(folder)
        logged = [(phase, values["timestep"]) for phase, values in run.phases.items() if len(values["timestep"])]
        phase, steps = logged[-1] if logged else ("-", np.array([0]))
        cells = [folder.name, phase, f"{int(steps[-1]):,}"]
        for name in PHASES:
            cells += phase_cells(run, name, window)
        lines.append("| " + " | ".join(cells) + " |")
    return lines


#: (column, metric of metrics.csv, format) of the ``--curves`` table; ``success`` is summed, the others averaged.
CURVE_COLUMNS = (
    ("successes", "success", "{:.0f}"),
    ("touch interaction (N^2)", "touch_interaction", "{:,.0f}"),
    ("contact onsets", "touch_contacts", "{:.1f}"),
    ("reward touching the object", "reward_object_contact", "{:.3f}"),
    ("reward touching nothing", "reward_free_motion", "{:.3f}"),
)


def curve_table(paths: list[str | Path], block: int) -> list[str]:
    """:return: the Markdown lines of the per-block table (one row per run, phase and block of ``block`` episodes)"""
    if block < 1:
        raise ValueError(f"block={block!r} must be a positive number of episodes")
    header = ["run", "phase", "episodes", "last step", *(name for name, _, _ in CURVE_COLUMNS)]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(["---"] * len(header)) + " |"]
    for folder in find_runs(paths):
        run = load_run(folder)
        for phase, values in run.phases.items():
            for start in range(0, len(values["timestep"]), block):
                window = slice(start, start + block)
                episodes = len(values["timestep"][window])
                cells = [
                    folder.name,
                    phase,
                    f"{start + 1}-{start + episodes}",
                    f"{int(values['timestep'][window][-1]):,}",
                ]
                for _, metric, form in CURVE_COLUMNS:
                    numbers = values[metric][window]
                    finite = numbers[~np.isnan(numbers)]
                    value = finite.sum() if metric == "success" else finite.mean() if len(finite) else math.nan
                    cells.append("-" if math.isnan(value) else form.format(value))
                lines.append("| " + " | ".join(cells) + " |")
    return lines


def correlation_table(paths: list[str | Path], block: int) -> list[str]:
    """
    :return: the Markdown lines of the ``--correlate`` table: per run and phase, the number of blocks of ``block``
        episodes and the Spearman correlations of their successes with their reward touching the object, in the
        same block and in the block before (``-`` where fewer than 3 blocks, or a constant series, give none)
    """
    from scipy.stats import spearmanr

    if block < 2:
        raise ValueError(f"block={block!r} must be at least 2 episodes")
    header = ["run", "phase", "blocks", "successes vs reward touching the object", "vs that of the block before"]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(["---"] * len(header)) + " |"]
    for folder in find_runs(paths):
        run = load_run(folder)
        for phase, values in run.phases.items():
            successes, rewards = [], []
            for start in range(0, len(values["timestep"]) - block + 1, block):  # whole blocks only
                window = slice(start, start + block)
                reward = values["reward_object_contact"][window]
                successes.append(np.nansum(values["success"][window]))
                rewards.append(np.nanmean(reward) if np.any(~np.isnan(reward)) else math.nan)
            successes_array, rewards_array = np.array(successes), np.array(rewards)

            def rho(x: np.ndarray, y: np.ndarray) -> str:
                keep = ~np.isnan(y)
                if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
                    return "-"
                return f"{spearmanr(x[keep], y[keep]).statistic:.2f}"

            same = rho(successes_array, rewards_array)
            before = rho(successes_array[1:], rewards_array[:-1])
            lines.append(f"| {folder.name} | {phase} | {len(successes)} | {same} | {before} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("paths", nargs="+", help="run folders, or folders holding them")
    parser.add_argument("--window", type=int, default=100, help="episodes in the first and last windows")
    parser.add_argument("--curves", type=int, default=None, metavar="K", help="also a table per block of K episodes")
    parser.add_argument(
        "--correlate", type=int, default=None, metavar="K", help="also successes against the reward, per K episodes"
    )
    args = parser.parse_args()
    print("\n".join(progress_table(args.paths, args.window)))
    if args.curves is not None:
        print("\n" + "\n".join(curve_table(args.paths, args.curves)))
    if args.correlate is not None:
        print("\n" + "\n".join(correlation_table(args.paths, args.correlate)))


if __name__ == "__main__":
    main()
