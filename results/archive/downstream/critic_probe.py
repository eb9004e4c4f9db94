"""
Which way a run's critic and policy want the hand to move on Pushing, against where the cube is (issue 15;
results/archive/downstream/README.md, "Why SAC falls below random actions on Pushing").

For every step of a few episodes driven by uniform random actions (the states random actions visit, the same
for every run given the seed), the run's model (final, else latest checkpoint) scores eight horizontal moves of
the hand (full length, at 45-degree steps, no vertical move, fingers unchanged) with its critic, min(Q1, Q2).
Printed and written per run:

- ``cos_critic_cube``: cosine between the best-scored move and the direction from the hand to the cube;
  with a 95% bootstrap interval over episodes (``cos_critic_cube_low``, ``cos_critic_cube_high``);
- ``cos_critic_push``: cosine between it and the direction from the cube to the target;
- ``cos_policy_cube``: cosine between the deterministic policy's horizontal move and the hand-to-cube direction;
- ``action_gap``: per state, the best minus the worst of the eight scores (median over states), against
  ``state_spread``, the standard deviation over states of their mean score;
- ``modal_share``: the share of states whose best move is the most common best move (1/8 if the critic's choice
  followed no single direction, 1 if it were the same everywhere).

A critic that has learned the task prefers moving towards the cube (cosine near 1 far from it); one that has not
scores the moves alike (small gap) and prefers one direction everywhere (high modal share).

    python results/archive/downstream/critic_probe.py runs/downstream/pushing_cpu --episodes 20 \
        --out results/archive/downstream/pushing_cpu/critic_probe.csv
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch as th

from sb3_toc.lab.evaluation import find_model, load_run_spec
from sb3_toc.lab.report import estimates, find_runs
from sb3_toc.lab.spec import RunSpec
from sb3_toc.sac.algorithm import SharedEncoderSAC

DIRECTIONS = np.array([[np.cos(angle), np.sin(angle)] for angle in np.arange(8) * np.pi / 4])
COLUMNS = (
    "run",
    "method",
    "seed",
    "model_step",
    "states",
    "cos_critic_cube",
    "cos_critic_cube_low",
    "cos_critic_cube_high",
    "cos_critic_push",
    "cos_policy_cube",
    "action_gap",
    "state_spread",
    "modal_share",
)


def unit(vector: np.ndarray) -> np.ndarray:
    """:return: ``vector`` scaled to length 1 (zero stays zero)"""
    norm = float(np.linalg.norm(vector))
    return vector / norm if norm > 0 else vector


def probe(run_dir: Path, spec: RunSpec, episodes: int, seed: int) -> dict[str, float]:
    """:return: the figures of the module docstring for one run (``spec``: its definition)"""
    model = SharedEncoderSAC.load(find_model(run_dir), device="cpu")
    env = spec.make_env()
    env.action_space.seed(seed)
    critic_cube, critic_push, policy_cube, gaps, means, best, episode_of = [], [], [], [], [], [], []
    try:
        for episode in range(episodes):
            observation, info = env.reset(seed=seed + episode)
            done = False
            while not done:
                tensor, _ = model.policy.obs_to_tensor(observation)
                with th.no_grad():
                    policy_action = model.policy.actor(tensor, deterministic=True)[0].numpy()
                    moves = np.repeat(policy_action[None], len(DIRECTIONS), axis=0)
                    moves[:, :2] = DIRECTIONS
                    moves[:, 2] = 0.0
                    batch = {key: value.expand(len(DIRECTIONS), *value.shape[1:]) for key, value in tensor.items()}
                    scores = th.min(*model.policy.critic(batch, th.as_tensor(moves, dtype=th.float32)))
                scores = scores.squeeze(-1).numpy()
                hand, cube = np.asarray(info["ee_position"])[:2], np.asarray(info["object_position"])[:2]
                to_cube, push = unit(cube - hand), unit(np.asarray(info["goal_position"])[:2] - cube)
                choice = int(np.argmax(scores))
                critic_cube.append(float(DIRECTIONS[choice] @ to_cube))
                critic_push.append(float(DIRECTIONS[choice] @ push))
                policy_cube.append(float(unit(policy_action[:2]) @ to_cube))
                gaps.append(float(scores.max() - scores.min()))
                means.append(float(scores.mean()))
                best.append(choice)
                episode_of.append(episode)
                observation, _, terminated, truncated, info = env.step(env.action_space.sample())
                done = terminated or truncated
    finally:
        env.close()
    counts = np.bincount(best, minlength=len(DIRECTIONS))
    # The states of one episode share its cube and target: the interval resamples whole episodes.
    per_episode = [np.mean(np.array(critic_cube)[np.array(episode_of) == index]) for index in range(episodes)]
    _, low, high = estimates(np.array(per_episode))["mean"]
    return {
        "model_step": model.num_timesteps,
        "states": len(best),
        "cos_critic_cube": float(np.mean(critic_cube)),
        "cos_critic_cube_low": low,
        "cos_critic_cube_high": high,
        "cos_critic_push": float(np.mean(critic_push)),
        "cos_policy_cube": float(np.mean(policy_cube)),
        "action_gap": float(np.median(gaps)),
        "state_spread": float(np.std(means)),
        "modal_share": float(counts.max() / counts.sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+", type=Path, help="run folders or folders holding them")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=2_000_000, help="seed of the first episode")
    parser.add_argument("--out", default=None, help="CSV file to write")
    args = parser.parse_args()
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be a positive integer, got {args.episodes}")
    th.set_num_threads(1)
    try:
        run_dirs = find_runs(args.run_dirs)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    rows = []
    for run_dir in run_dirs:
        spec = load_run_spec(run_dir)
        figures = probe(run_dir, spec, args.episodes, args.seed)
        row = {"run": run_dir.name, "method": spec.method, "seed": spec.seed, **figures}
        rows.append(row)
        print(
            ", ".join(
                f"{key} {value:.3f}" if isinstance(value, float) else f"{key} {value}" for key, value in row.items()
            )
        )
    if args.out is not None:
        with open(args.out, "w", newline="") as file:
            writer = csv.DictWriter(file, COLUMNS)
            writer.writeheader()
            for row in rows:
                writer.writerow(
                    {key: f"{value:.4f}" if isinstance(value, float) else value for key, value in row.items()}
                )
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
