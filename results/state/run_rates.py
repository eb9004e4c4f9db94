"""
Env steps per second of runs, from the wall times of their TensorBoard logs: how long a run of a given length takes.

.. code-block:: bash

    python results/state/run_rates.py RUN [RUN ...] [--block 10000] [--project EXPLORE DOWNSTREAM]

For each run folder (``sb3-toc train``'s, with ``tb/``), the per-episode scalars ``<phase>/episode_steps`` give the
env step and the wall time at each episode's end. It prints, per run and phase, the env steps per second over each
block of ``--block`` steps and over the whole phase, and with ``--project E D`` the minutes a run of ``E``
exploration and ``D`` downstream steps would take at the rates measured (each phase at its own rate; a phase not
reached yet at SAC's downstream rate is not guessed: it says so). Steps before the first logged episode (the run's
start, its random steps) are left out of the rates.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

PHASES = ("explore", "adapt")


def episode_ends(run_dir: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """
    :param run_dir: a run folder with TensorBoard logs under ``tb/``
    :return: per phase present, the env steps and wall times (s) of its episode ends, in order of steps
    :raises FileNotFoundError: if the folder has no ``tb/`` logs
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    folder = Path(run_dir) / "tb"
    if not folder.is_dir() or not any(folder.rglob("events.out.tfevents.*")):
        raise FileNotFoundError(f"{run_dir} has no TensorBoard logs (tb/events.out.tfevents.*)")
    accumulator = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    accumulator.Reload()
    tags = set(accumulator.Tags()["scalars"])
    ends = {}
    for phase in PHASES:
        tag = f"{phase}/episode_steps"
        if tag in tags:
            events = sorted(accumulator.Scalars(tag), key=lambda event: event.step)
            ends[phase] = (
                np.array([event.step for event in events], dtype=float),
                np.array([event.wall_time for event in events], dtype=float),
            )
    return ends


def block_rates(steps: np.ndarray, times: np.ndarray, block: int) -> list[tuple[int, int, float]]:
    """
    :return: ``(first step, last step, env steps per second)`` between the episode ends that close each block of
        ``block`` steps (the last block may be shorter)
    """
    if block < 1:
        raise ValueError(f"block={block!r} must be a positive number of env steps")
    rates, start = [], 0
    for index in range(1, len(steps)):
        if steps[index] - steps[start] >= block or index == len(steps) - 1:
            seconds = times[index] - times[start]
            if seconds > 0:
                rates.append((int(steps[start]), int(steps[index]), float((steps[index] - steps[start]) / seconds)))
            start = index
    return rates


def phase_rate(steps: np.ndarray, times: np.ndarray) -> float:
    """:return: env steps per second from the phase's first to its last episode end (NaN with fewer than two)"""
    if len(steps) < 2 or times[-1] <= times[0]:
        return float("nan")
    return float((steps[-1] - steps[0]) / (times[-1] - times[0]))


def report(run_dirs: list[str], block: int, project: tuple[int, int] | None) -> str:
    """:return: the printed report (see the module docstring)"""
    lines = []
    for run_dir in run_dirs:
        ends = episode_ends(run_dir)
        lines.append(f"{Path(run_dir).name}:")
        rates = {}
        for phase, (steps, times) in ends.items():
            rates[phase] = phase_rate(steps, times)
            pieces = block_rates(steps, times, block)
            blocks = ", ".join(f"{first:,}-{last:,}: {rate:.1f}" for first, last, rate in pieces)
            lines.append(f"  {phase}: {rates[phase]:.1f} env steps/s over steps {int(steps[0]):,}-{int(steps[-1]):,}")
            lines.append(f"    per block of {block:,}: {blocks}")
        if project is not None:
            explore, downstream = project
            missing = [phase for phase, count in zip(PHASES, project) if count > 0 and not rates.get(phase, 0) > 0]
            if missing:
                lines.append(f"  projection: no measured rate for {', '.join(missing)}")
            else:
                minutes = sum(count / rates[phase] for phase, count in zip(PHASES, project) if count > 0) / 60
                lines.append(f"  projection: {explore:,} + {downstream:,} steps in {minutes:.0f} min at these rates")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="run folders")
    parser.add_argument("--block", type=int, default=10_000, help="env steps per block (default 10,000)")
    parser.add_argument("--project", type=int, nargs=2, metavar=("EXPLORE", "DOWNSTREAM"), help="a run's length")
    args = parser.parse_args(argv)
    if args.project is not None and min(args.project) < 0:
        parser.error(f"--project takes two step counts >= 0, got {args.project}")
    print(report(args.runs, args.block, tuple(args.project) if args.project else None))


if __name__ == "__main__":
    main()
