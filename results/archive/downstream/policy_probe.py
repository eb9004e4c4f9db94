"""
Where do the final policies take the hand? For each run folder (its final model, else its latest checkpoint's; all
on one task: Playing, Pushing or another task with a cube), and for a uniformly random policy, run ``--episodes``
episodes with sampled actions (the behaviour that collected the data) and print per policy: on tasks that report
success, the share of episodes that succeeded; the mean x-y distance between the hand and the cube over the
episodes' steps, the share of steps with the hand within 5 cm of the cube, cube contacts per episode (onsets), the
share of steps touching the cube, the share of steps with the hand within 1 cm of an x-y bound of its workspace,
and, for the trained policies, the share of steps whose squashed mean action is beyond 0.95 in magnitude on the x or
y axis (a saturated actor: ``tanh`` of the actor's mean output), the actor's mean standard deviation before
squashing, and the drift: the norm of the x-y squashed mean action averaged over all steps (0 for a policy without a
preferred direction; a hand moved by a constant bias ends at a bound), with its x and y components (signed), and
the hand's mean x over the steps. ``--model switch`` probes the policy each run had at the end of its exploration
(``switch/``) instead of its final one.

    python results/archive/downstream/policy_probe.py runs/results/Playing-v0__* --episodes 10
    python results/archive/downstream/policy_probe.py runs/downstream/pushing_cpu/Pushing-v0__* --episodes 20
    python results/archive/downstream/policy_probe.py runs/downstream/pushing_v1/Pushing-v1__* --episodes 20 \
        --model switch

The episodes are built as each run's ``config.json`` says (the first run's: the runs must share their env).

The models are not in the repository (the run folders are not committed); this prints what a run folder holds.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th

import minitouch_envs  # noqa: F401 - registers the ids
from sb3_toc import SharedEncoderSAC
from sb3_toc.lab import EpisodeMetrics, find_model, load_run_spec
from sb3_toc.lab.run_folder import MODEL_FILE, SWITCH


def probe(policy, make_env: Callable[[], gym.Env], episodes: int, seed: int) -> dict[str, float]:
    env = make_env()
    task = env.unwrapped.task
    th.manual_seed(seed)  # the trained policies sample with torch's generator
    distances, near, contacts, touching, at_bound, saturated, stds, means, hand_x = [], [], [], [], [], [], [], [], []
    successes: list[bool] = []  # per episode, on tasks that report success
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        metrics, done, succeeded = EpisodeMetrics(), False, None  # metrics: the cube contacts' onsets
        while not done:
            action, mean, std = policy(observation, env)
            if mean is not None:
                saturated.append(bool(np.any(np.abs(np.tanh(mean[:2])) > 0.95)))
                means.append(np.tanh(mean[:2]))
                stds.append(float(np.mean(std)))
            observation, _, terminated, truncated, info = env.step(action)
            metrics.add(info)
            hand, cube = info["ee_position"][:2], info["object_position"][:2]
            distance = float(np.linalg.norm(hand - cube))
            distances.append(distance)
            hand_x.append(float(hand[0]))
            near.append(distance < 0.05)
            touching.append(info["contact"])
            margin = np.minimum(hand - task.hand_low[:2], task.hand_high[:2] - hand)
            at_bound.append(bool(np.any(margin < 0.01)))
            if "is_success" in info:
                succeeded = bool(succeeded) or bool(info["is_success"])
            done = terminated or truncated
        contacts.append(metrics.summary()["touch_contacts"])
        if succeeded is not None:
            successes.append(succeeded)
    env.close()
    drift = np.mean(means, axis=0) if means else np.full(2, np.nan)
    success = {"success_rate": float(np.mean(successes))} if successes else {}
    return {
        **success,
        "hand_cube_distance_cm": 100 * float(np.mean(distances)),
        "steps_within_5cm": float(np.mean(near)),
        "contacts_per_episode": float(np.mean(contacts)),
        "steps_touching": float(np.mean(touching)),
        "steps_at_a_bound": float(np.mean(at_bound)),
        "steps_saturated_xy": float(np.mean(saturated)) if saturated else float("nan"),
        "actor_std": float(np.mean(stds)) if stds else float("nan"),
        "mean_drift_xy": float(np.linalg.norm(drift)),
        "mean_drift_x": float(drift[0]),
        "mean_drift_y": float(drift[1]),
        "hand_x": float(np.mean(hand_x)),
    }


def model_policy(model: SharedEncoderSAC):
    """:return: a policy sampling the model's actions, also returning the actor's mean and std before squashing"""

    def act(observation, env):
        action = model.predict(observation)[0]
        with th.no_grad():
            tensor, _ = model.policy.obs_to_tensor(observation)
            mean, log_std = (
                value[0].numpy() for value in model.policy.action_dist_params(model.policy.encoder(tensor))
            )
        return action, mean, np.exp(log_std)

    return act


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=2_000_000, help="seed of the first probe episode")
    parser.add_argument(
        "--model",
        choices=("final", "switch"),
        default="final",
        help="final: each run's final model (else its latest checkpoint's); switch: its model at the switch",
    )
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    policies = {"random": lambda observation, env: (rng.uniform(-1, 1, env.action_space.shape), None, None)}
    run_dirs = sorted(args.run_dirs)
    specs = [load_run_spec(run_dir) for run_dir in run_dirs]
    envs = {spec.env for spec in specs}
    if len(envs) != 1:
        raise SystemExit(f"the runs must share their env to be probed on the same episodes; they use {sorted(envs)}")
    make_env = specs[0].make_env
    for run_dir in run_dirs:
        path = find_model(run_dir) if args.model == "final" else Path(run_dir) / SWITCH / MODEL_FILE
        if not path.exists():
            raise SystemExit(f"{run_dir} holds no {path.relative_to(run_dir)}: has its exploration finished?")
        model = SharedEncoderSAC.load(path, device="cpu")
        policies[Path(run_dir).name] = model_policy(model)
    columns = None
    for name, policy in policies.items():
        row = probe(policy, make_env, args.episodes, args.seed)
        if columns is None:
            columns = list(row)
            print("| policy | " + " | ".join(columns) + " |")
            print("| --- | " + " | ".join("---:" for _ in columns) + " |")
        print(f"| {name} | " + " | ".join(f"{row[column]:.3g}" for column in columns) + " |", flush=True)


if __name__ == "__main__":
    main()
