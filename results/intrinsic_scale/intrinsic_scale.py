"""How large is the normalised intrinsic reward per step against an env's own reward? (for ``intrinsic_coef``)

    python results/intrinsic_scale/intrinsic_scale.py --out results/intrinsic_scale/intrinsic_scale.csv  # 18 runs
    python results/intrinsic_scale/intrinsic_scale.py --summarize results/intrinsic_scale/intrinsic_scale.csv

In ``"mixed"`` mode SAC trains on ``extrinsic_coef * r_e + intrinsic_coef * r_i``, where ``r_i`` is the method's
reward divided by the running std of all its raw rewards so far. This runs SB3's SAC (``MlpPolicy``, SB3's
defaults, learning from step 500) with each vision-only method in mixed mode on low-dimensional envs, and reads
the reward ledger at the end: per transition the task reward and the intrinsic reward as labelled when it was
stored (no refresh). It writes one row per run and window: the mean and std of ``r_i`` and of ``r_e``, and the
mean ``|r_e|``, over the transitions stored before SAC learns (steps 0-500, "start"; the first 64 are not
normalised), in steps 500-1,500 ("early") and in the last 1,000 ("late"). ``--normalize rms`` runs the modules
with ``normalize_reward="rms"`` (divided by the running root mean square instead of the std).
``intrinsic_coef`` itself does not change ``r_i`` (the reward SAC sees changes, hence the policy, hence the states
visited, so the rows depend on it a little); the runs use ``--intrinsic-coef`` (default 0.1).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env

from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity

COLUMNS = ("env", "method", "seed", "steps", "intrinsic_coef", "normalize", "window", "transitions")
STATS = ("intrinsic_mean", "intrinsic_std", "intrinsic_max", "task_mean", "task_std", "task_abs_mean")
LEARNING_STARTS = 500


def measure(
    env_id: str, method: str, seed: int, steps: int, intrinsic_coef: float, normalize: str = "std"
) -> list[dict]:
    probe = gym.make(env_id)
    curiosity = make_curiosity(
        method, probe.observation_space, probe.action_space, features_dim=64, normalize_reward=normalize
    )
    probe.close()
    wrapper_kwargs = {"curiosity": curiosity, "reward_mode": "mixed", "intrinsic_coef": intrinsic_coef}
    env = make_vec_env(env_id, seed=seed, wrapper_class=CuriosityWrapper, wrapper_kwargs=wrapper_kwargs)
    model = SAC("MlpPolicy", env, learning_starts=LEARNING_STARTS, seed=seed, buffer_size=steps)
    callback = CuriosityCallback(curiosity, batch_size=128, learning_starts=LEARNING_STARTS, refresh_freq=None)
    model.learn(steps, callback=callback)
    env.close()
    ledger = callback.rewards
    assert ledger is not None
    windows = {
        "start": slice(0, LEARNING_STARTS),
        "early": slice(LEARNING_STARTS, LEARNING_STARTS + 1000),
        "late": slice(steps - 1000, steps),
    }
    rows = []
    for window, where in windows.items():
        intrinsic, task = ledger.intrinsic[where, 0], ledger.extrinsic[where, 0]
        stats = (intrinsic.mean(), intrinsic.std(), intrinsic.max(), task.mean(), task.std(), np.abs(task).mean())
        row = dict(zip(COLUMNS, (env_id, method, seed, steps, intrinsic_coef, normalize, window, len(task))))
        rows.append(row | {name: float(value) for name, value in zip(STATS, stats)})
    return rows


def summarize(path: Path) -> None:
    """Print, per env, method and window: the means over seeds (range in brackets) and r_i / |r_e|."""
    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    groups: dict[tuple[str, str, str, str], list[dict]] = {}
    order = {"start": 0, "early": 1, "late": 2}
    for row in rows:  # files written before the normalize column were all "std"
        key = (row["env"], row["method"], row.get("normalize") or "std", row["window"])
        groups.setdefault(key, []).append(row)
    print(
        "| env | method | normalize | window | seeds | mean r_i per step | max r_i per step | mean abs(r_e) per step "
        "| r_i / abs(r_e) |"
    )
    print("| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for (env_id, method, normalize, window), group in sorted(
        groups.items(), key=lambda item: (*item[0][:3], order.get(item[0][3], 3))
    ):
        intrinsic = np.array([float(row["intrinsic_mean"]) for row in group])
        task = np.array([float(row["task_abs_mean"]) for row in group])
        ratio = intrinsic / task

        def cell(values: np.ndarray) -> str:
            return f"{values.mean():.3g} [{values.min():.3g}, {values.max():.3g}]"

        top = np.array([float(row.get("intrinsic_max") or "nan") for row in group])
        cells = [
            env_id,
            method,
            normalize,
            window,
            str(len(group)),
            cell(intrinsic),
            cell(top),
            cell(task),
            cell(ratio),
        ]
        print("| " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["Pendulum-v1", "MountainCarContinuous-v0"])
    parser.add_argument("--methods", nargs="+", default=["rnd", "icm", "disagreement"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--intrinsic-coef", type=float, default=0.1)
    parser.add_argument(
        "--normalize", nargs="+", default=["std"], choices=["std", "rms"], help="the modules' normalize_reward"
    )
    parser.add_argument("--out", type=Path, help="CSV to write (one row per run and window)")
    parser.add_argument("--summarize", type=Path, help="print the table of an existing CSV and exit")
    parser.add_argument("--threads", type=int, default=1, help="PyTorch threads (one per run shares the cores)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    if args.summarize is not None:
        summarize(args.summarize)
        return
    if args.out is None:
        parser.error("give --out (or --summarize)")
    if args.steps < LEARNING_STARTS + 2000:
        parser.error(f"--steps must be at least {LEARNING_STARTS + 2000} (two windows of 1,000), got {args.steps}")
    rows = []
    for env_id, method, normalize, seed in itertools.product(args.envs, args.methods, args.normalize, args.seeds):
        start = time.perf_counter()
        rows += measure(env_id, method, seed, args.steps, args.intrinsic_coef, normalize)
        print(f"{env_id} {method} {normalize} {seed}: {time.perf_counter() - start:.0f} s", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=COLUMNS + STATS)
        writer.writeheader()
        writer.writerows(rows)
    summarize(args.out)


if __name__ == "__main__":
    main()
