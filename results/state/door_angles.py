"""
How far a run's policy opens MiniTouch's door: the largest door angle of each seeded episode, for the model at the
end of the exploration (``switch``) or of the run (``final``). The state grid's plan (``results/state/README.md``)
names the door angles reached as evidence of why a method does or does not open the door.

.. code-block:: bash

    python results/state/door_angles.py runs/state/state_opening --model switch final --episodes 20 \
        [--stochastic] [--out results/state/opening/door_angles.csv [--merge]]

Episodes are reset with seeds 1,000,000 + i, as ``sb3-toc evaluate`` resets them; actions are the policy's mean, or
sampled with ``--stochastic``. Per run and model, one row: the episodes, how many succeeded (the door past 30
degrees, which ends the episode), the median and the largest of the episodes' largest angles, and the share of
episodes whose largest angle passed 0.1 rad and 0.3 rad (the success threshold is 0.524 rad). ``--out`` writes
every episode's row as CSV. A run without the requested model (a run still exploring has no ``switch``) is listed
and skipped. An ``--out`` file that already holds rows of other runs or models (a grid's earlier runs, whose run
folders may be gone) is refused, naming them, unless ``--merge`` keeps them beside the new rows; the rows of the
runs and models played this time are replaced. The refusal comes before any episode is played.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from sb3_toc.lab.evaluation import FIRST_EPISODE_SEED, episode_steps, load_model, load_run_spec
from sb3_toc.lab.report import find_runs, kept_rows
from sb3_toc.lab.run_folder import FINAL, MODEL_FILE, SWITCH

MODELS = {"switch": SWITCH, "final": FINAL}
#: Angles (rad) whose share of episodes is reported.
THRESHOLDS = (0.1, 0.3)


def largest_angles(run_dir: Path, model_name: str, episodes: int, deterministic: bool) -> list[dict[str, float]]:
    """
    :return: per episode, its seed, largest door angle (rad), length and success
    :raises FileNotFoundError: if the run has no such model
    :raises ValueError: if the env reports no ``door_angle`` (not an Opening task)
    """
    path = run_dir / MODELS[model_name] / MODEL_FILE
    if not path.exists():
        raise FileNotFoundError(f"{run_dir} has no {MODELS[model_name]}/{MODEL_FILE}")
    model = load_model(path, device="cpu")
    env = load_run_spec(run_dir).make_env()
    rows = []
    try:
        for seed in range(FIRST_EPISODE_SEED, FIRST_EPISODE_SEED + episodes):
            largest, length, success = -np.inf, 0, False
            for _, info in episode_steps(model, env, seed, deterministic):
                if "door_angle" not in info:
                    raise ValueError(f"{run_dir}: the env reports no door_angle in its info (an Opening task does)")
                largest = max(largest, float(info["door_angle"]))
                length += 1
                success = success or bool(info.get("is_success", False))
            rows.append({"seed": seed, "largest_angle": largest, "steps": length, "success": success})
    finally:
        env.close()
    return rows


def summary_row(run: str, model_name: str, rows: list[dict[str, float]]) -> str:
    """:return: the Markdown row of one run and model"""
    angles = np.array([row["largest_angle"] for row in rows])
    shares = " | ".join(f"{np.mean(angles > threshold):.2f}" for threshold in THRESHOLDS)
    successes = sum(bool(row["success"]) for row in rows)
    return (
        f"| {run} | {model_name} | {len(rows)} | {successes} | {np.median(angles):.3f} | {angles.max():.3f} | "
        f"{shares} |"
    )


COLUMNS = ("run", "model", "seed", "largest_angle", "steps", "success")


def kept_or_exit(out: Path, keys: set[tuple[str, str]], merge: bool) -> list[dict[str, str]]:
    """:return: the rows of ``out`` to keep (:func:`~sb3_toc.lab.report.kept_rows`); exits naming the others"""
    try:
        return kept_rows(out, keys, key=("run", "model"), keep=merge, columns=COLUMNS)
    except ValueError as error:
        raise SystemExit(f"nothing written: {error}") from None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="run folders, or folders holding them")
    parser.add_argument("--model", nargs="+", choices=list(MODELS), default=["switch", "final"])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--stochastic", action="store_true", help="sample the actions (default: the policy's mean)")
    parser.add_argument("--out", type=Path, help="CSV file of every episode")
    parser.add_argument("--merge", action="store_true", help="keep the rows --out holds of other runs and models")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    if args.merge and args.out is None:
        parser.error("--merge keeps the rows of an --out file: give --out")
    shares = " | ".join(f"share > {threshold} rad" for threshold in THRESHOLDS)
    print(f"| run | model | episodes | successes | median largest angle (rad) | largest (rad) | {shares} |")
    print("| --- | --- | ---: | ---: | ---: | ---: |" + " ---: |" * len(THRESHOLDS))
    runs = find_runs(args.runs)
    if args.out is not None:  # refuse before playing anything
        planned = {(run_dir.name, model_name) for run_dir in runs for model_name in args.model}
        kept_or_exit(args.out, planned, args.merge)
    every = []
    for run_dir in runs:
        for model_name in args.model:
            try:
                rows = largest_angles(run_dir, model_name, args.episodes, not args.stochastic)
            except FileNotFoundError as error:
                print(f"| {run_dir.name} | {model_name} | skipped: {error} | | | | |" + " |" * len(THRESHOLDS))
                continue
            print(summary_row(run_dir.name, model_name, rows), flush=True)
            every += [{"run": run_dir.name, "model": model_name, **row} for row in rows]
    if args.out is not None and every:
        every = [*kept_or_exit(args.out, {(row["run"], row["model"]) for row in every}, args.merge), *every]
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(every[0]))
            writer.writeheader()
            writer.writerows(every)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
