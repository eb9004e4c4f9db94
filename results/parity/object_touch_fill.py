"""
What ``object_touch_interaction``'s zero fill does on MiniTouch v2's joint sensor, whose free-air reading is about
-0.98 N on two components (``results/notes.md``, "``object_touch_interaction`` on v2's joint sensor").

.. code-block:: bash

    python results/parity/object_touch_fill.py [--episodes 5]

Per task (the state ids: the image ids' physics and touch without the camera) and policy (random actions, the
scripted solver of :func:`minitouch_envs.scripted.controller_for`), seeded episodes 0..N-1: the metric as
:class:`sb3_toc.lab.EpisodeMetrics` computes it (the steps that do not touch the object set to 0), and its
difference from the same variance with those steps set to the episode's median reading of the steps that touch
neither the object nor the table. Prints a Markdown table.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import minitouch_envs  # noqa: F401  (registers the envs)
from minitouch_envs.scripted import controller_for
from sb3_toc.lab import EpisodeMetrics

TASKS = ("Opening", "Pushing")


def episode(env: gym.Env, seed: int, scripted: bool) -> tuple[float, float]:
    """:return: the episode's object touch interaction (zero fill) and its difference from the median fill"""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    controller = controller_for(env.unwrapped) if scripted else None
    metrics = EpisodeMetrics()
    forces, contact, free = [], [], []
    done = False
    while not done:
        action = controller(env.unwrapped) if controller is not None else env.action_space.sample()
        _, _, terminated, truncated, info = env.step(action)
        metrics.add(info)
        forces.append(np.asarray(info["force_torque"], dtype=np.float64))
        contact.append(bool(info["contact"]))
        if not info["contact"] and not info.get("table_contact"):
            free.append(forces[-1])
        done = terminated or truncated
    zero_fill = metrics.summary()["object_touch_interaction"]
    baseline = np.median(free, axis=0) if free else np.zeros_like(forces[0])
    median_fill = np.where(np.array(contact)[:, None], np.array(forces), baseline)
    return zero_fill, zero_fill - float(np.var(median_fill, axis=0).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=5, help="seeded episodes per task and policy")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    print("| task, policy | metric, median (N^2) | zero fill minus median fill: median, largest in size (N^2) |")
    print("| --- | ---: | --- |")
    for task in TASKS:
        env = gym.make(f"MiniTouch/{task}State-v2")
        for policy in ("random", "scripted"):
            values, differences = zip(*(episode(env, seed, policy == "scripted") for seed in range(args.episodes)))
            largest = differences[int(np.argmax(np.abs(differences)))]
            print(f"| {task}, {policy} | {np.median(values):,.1f} | {np.median(differences):.2f}, {largest:.2f} |")
        env.close()


if __name__ == "__main__":
    main()
