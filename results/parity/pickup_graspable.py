"""Why the scripted grasp fails on Pick-up-v2: what the fingers closed on, and how high the shape rose.

    python results/parity/pickup_graspable.py --episodes 20

v2 uses the reference's shape scale (0.8), 10 kg shapes and its fixed hand orientation (fingers down, closing along
world x); the open gripper spans 8 cm and, at the hand's floor (z 0), the fingertips are 1.4 cm above the table.
For ``--episodes`` seeded episodes of ``minitouch_envs.scripted.ReferencePickingController`` this prints one row
per episode: the shape, its extent along x and its height (from its collision hull at v2's scale), the finger
opening when the grasp had closed (0: the fingers met, nothing between them), the vertical share of the contact
normals between fingers and shape when it had closed (the mean |n_z| of the contact points: near 1, the fingertips
press on the shape's top, which a squeeze pushes down and out; near 0, they hold its sides), the highest the shape's
base rose above its start, and whether the episode succeeded. Then the successes of shapes lower and taller than
``--tall`` cm.

The reference's hand (ServiceNow/MiniTouch's Grasp, its floor z 0 as v2's) reaches exactly as low: at z 0 its
fingertips' lowest point is at z -0.0112, the same as v2's, 1.4 cm above the table top at -0.025 (measured in both).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import minitouch_envs  # noqa: F401  (registers the ids)
from minitouch_envs import assets
from minitouch_envs.scripted import ReferencePickingController
from minitouch_envs.tasks.v2 import PickingV2


def extents(index: int) -> np.ndarray:
    """:return: the x, y, z extent (m) of shape ``index`` at v2's scale, from its collision hull."""
    _, scale = assets.random_object_mesh(index)
    points = assets.random_object_hull(index) * scale * PickingV2.object_scale
    return points.max(axis=0) - points.min(axis=0)


def episode(env: gym.Env, seed: int) -> dict[str, float]:
    """:return: the figures of one scripted episode (see the module docstring)."""
    env.reset(seed=seed)
    inner = env.unwrapped
    controller = ReferencePickingController()
    start = float(inner.task.object.position[2])
    closed_opening, vertical, highest, success = float("nan"), float("nan"), 0.0, False
    for _ in range(200):
        phase = controller.phase
        _, _, terminated, truncated, info = env.step(controller(inner))
        if phase == "close" and controller.phase == "lift":
            closed_opening = float(np.mean(inner.robot.finger_openings))
            vertical = contact_verticality(inner)
        highest = max(highest, float(info["object_position"][2]) - start)
        success = bool(info["is_success"])
        if terminated or truncated:
            break
    index = int(info["object_index"])
    width, _, height = extents(index)
    return {
        "shape": index, "width": width, "height": height, "opening": closed_opening, "vertical": vertical,
        "rise": highest, "ok": success,
    }  # fmt: skip


def contact_verticality(inner: object) -> float:
    """:return: the mean |n_z| of the contact normals between the hand and the shape (NaN without contact)."""
    points = inner.sim.client.getContactPoints(bodyA=inner.robot.body, bodyB=inner.task.object.body)
    return float(np.mean([abs(point[7][2]) for point in points])) if points else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--tall", type=float, default=5.0, help="the height (cm) that splits the summary")
    args = parser.parse_args()
    env = gym.make("MiniTouch/Picking-v2")
    rows = [episode(env, seed) for seed in range(args.episodes)]
    env.close()
    print(
        "| seed | shape | x extent (cm) | height (cm) | opening when closed | contact |n_z| | highest rise (cm) "
        "| success |"
    )
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for seed, row in enumerate(rows):
        print(
            f"| {seed} | {row['shape']} | {100 * row['width']:.1f} | {100 * row['height']:.1f} | "
            f"{row['opening']:.2f} | {row['vertical']:.2f} | {100 * row['rise']:.1f} | {row['ok']} |"
        )
    print(f"successes: {sum(row['ok'] for row in rows)} of {len(rows)}")
    for name, group in (
        (f"lower than {args.tall:g} cm", [row for row in rows if 100 * row["height"] < args.tall]),
        (f"at least {args.tall:g} cm tall", [row for row in rows if 100 * row["height"] >= args.tall]),
    ):
        print(f"shapes {name}: {sum(row['ok'] for row in group)} of {len(group)} succeeded")


if __name__ == "__main__":
    main()
