"""The camera frames of MiniTouch beside the reference MiniTouch's, at a shared pose: grey levels and differing pixels.

Like ``reference_parity.py``, the reference runs in a scratch virtual environment of its own, from a local checkout,
as a subprocess of this script::

    python benchmarks/reference_frames.py --reference /tmp/MiniTouch --reference-python /tmp/refvenv/bin/python \
        --version v3 --out results/parity

Per task and side, the scene is put at one pose, the same on both sides, and the observation camera's 84 x 84
grayscale frame is rendered (the reference's own ``get_all_sides_image``, whose top frame is its observation):

- the arm's seven joints at the task's start (:data:`START_JOINTS`) and both fingers at :data:`FINGER_POSITION`;
- Playing and Pick-up: the object at :data:`OBJECT_XY` (Pick-up: ``random_urdfs`` shape 000 on both sides), at the
  height where it rests on the table, unrotated; Pushing: the cube and the target at :data:`PUSHING_XY`; Opening:
  the door shut.

It prints, per task, the mean grey level of each side, their difference and the share of pixels whose grey levels
differ by more than 20, and writes ``frames_<version>.npz`` (both sides' frames) and ``frames_<version>.png`` (the
reference's frames above ours, with the difference below) into ``--out``.

The side of the reference (``--side reference``) imports only the standard library, NumPy and the reference.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

TASKS = ("playing", "pushing", "opening", "picking")
SIZE = 84
#: The arm's joints at the pose: the reference's joint start (Playing, Pushing, Pick-up) and Opening's start.
START_JOINTS = {
    "playing": (-0.028, 0.853, -0.016, -1.547, 0.017, 2.4, 2.305),
    "pushing": (-0.028, 0.853, -0.016, -1.547, 0.017, 2.4, 2.305),
    "picking": (-0.028, 0.853, -0.016, -1.547, 0.017, 2.4, 2.305),
    "opening": (-0.77, 1.50, 0.98, -2.18, 2.83, 1.66, -0.25),
}
FINGER_POSITION = 0.02
#: Where the object of Playing and Pick-up is put (x, y).
OBJECT_XY = (0.60, 0.10)
#: Where Pushing's cube and target are put (x, y).
PUSHING_XY = ((0.33, 0.03), (0.45, 0.10))
#: Grey levels further apart than this count as a differing pixel.
DIFFERENCE = 20


# ------------------------------------------------------------------------------------------------ reference side
def reference_frame(task: str) -> np.ndarray:
    """:return: the reference's 84 x 84 grayscale frame of ``task`` at the pose (float, its own grey weights)."""
    import random

    import pybullet as p

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from reference_parity import REFERENCE_KWARGS  # this folder's script: the reference's registered arguments

    random.seed(0)
    np.random.seed(0)
    if task == "playing":
        from minitouch.env.panda.haptics_exploration_multi import HapticsExplorationMulti as cls
    elif task == "pushing":
        from minitouch.env.panda.move_cube_easy import MoveCubeEasy as cls
    elif task == "opening":
        from minitouch.env.panda.door import DoorEnv as cls
    else:
        from minitouch.env.panda.grasp import Grasp as cls
    env = cls(debug=False, **REFERENCE_KWARGS[task])
    if task == "picking":
        root = env._urdfRoot
        env._get_random_object = lambda num_objects: [os.path.join(root, "objects/random_urdfs/000/000.urdf")]
    env.reset()
    arm = env.pandaUid
    for joint, angle in enumerate(START_JOINTS[task]):
        p.resetJointState(arm, joint, angle)
    for joint in (env.left_finger_idx, env.right_finger_idx):
        p.resetJointState(arm, joint, FINGER_POSITION)
    if task in ("playing", "picking"):
        _rest(p, env.last_cube_id, OBJECT_XY)
    elif task == "pushing":
        _rest(p, env.objectUid, PUSHING_XY[0])
        position = p.getBasePositionAndOrientation(env.targetUid)[0]
        p.resetBasePositionAndOrientation(env.targetUid, [*PUSHING_XY[1], position[2]], [0, 0, 0, 1])
    frame = np.asarray(env.get_all_sides_image(SIZE, SIZE), dtype=np.float64).reshape(SIZE, SIZE)
    p.disconnect()
    return frame


def _rest(p, body: int, xy: tuple[float, float]) -> None:
    """Put ``body`` unrotated at ``xy``, its lowest point on the reference's table top (z -0.025)."""
    p.resetBasePositionAndOrientation(body, [xy[0], xy[1], 1.0], [0, 0, 0, 1])
    low = p.getAABB(body)[0][2]
    p.resetBasePositionAndOrientation(body, [xy[0], xy[1], 1.0 - low - 0.025 + 1e-4], [0, 0, 0, 1])


# ------------------------------------------------------------------------------------------------ our side
def our_frame(task: str, version: str) -> np.ndarray:
    """:return: our 84 x 84 grayscale observation frame of ``task`` at the pose (uint8 as observed)."""
    import gymnasium as gym

    import minitouch_envs  # noqa: F401  (registers the ids)
    from minitouch_envs.robot import ARM_JOINTS, FINGER_JOINTS

    name = {"playing": "Playing", "pushing": "Pushing", "opening": "Opening", "picking": "Picking"}[task]
    env = gym.make(f"MiniTouch/{name}-{version}")
    inner = env.unwrapped
    if task == "picking":
        inner.task.object.indices = [0]
    env.reset(seed=0)
    sim = inner.sim
    joints = list(ARM_JOINTS) + list(FINGER_JOINTS)
    sim.reset_joints(inner.robot.body, joints, [*START_JOINTS[task], FINGER_POSITION, FINGER_POSITION])
    if task in ("playing", "picking"):
        inner.task.object.reset(np.random.default_rng(0), np.array(OBJECT_XY))
        sim.set_base_pose(inner.task.object.body, [*OBJECT_XY, inner.task.object.position[2]])
    elif task == "pushing":
        inner.task.object.reset(np.random.default_rng(0), np.array(PUSHING_XY[0]))
        sim.set_base_pose(inner.task.target, [*PUSHING_XY[1], 0.02])
    frame = inner._observation()["image"][0].astype(np.float64)
    env.close()
    return frame


# ------------------------------------------------------------------------------------------------ comparison
def compare(reference: dict[str, np.ndarray], ours: dict[str, np.ndarray]) -> str:
    """:return: the Markdown table of the frames' grey levels and differing pixels, per task."""
    lines = [
        "| task | mean grey, reference | mean grey, ours | difference | pixels differing by > 20 levels |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for task in TASKS:
        if task not in reference or task not in ours:
            continue
        ref, our = reference[task], ours[task]
        differing = float(np.mean(np.abs(ref - our) > DIFFERENCE))
        lines.append(
            f"| {task} | {ref.mean():.1f} | {our.mean():.1f} | {our.mean() - ref.mean():+.1f} | {differing:.3f} |"
        )
    return "\n".join(lines)


def picture(reference: dict[str, np.ndarray], ours: dict[str, np.ndarray], path: Path) -> None:
    """Write the reference's frames (top row), ours (middle) and their absolute difference (bottom) as one PNG."""
    import imageio.v3 as iio

    tasks = [task for task in TASKS if task in reference and task in ours]
    gap = np.full((SIZE, 4), 255.0)
    rows = []
    for images in (
        [reference[t] for t in tasks],
        [ours[t] for t in tasks],
        [np.abs(reference[t] - ours[t]) for t in tasks],
    ):
        row = []
        for image in images:
            row += [image, gap]
        rows += [np.concatenate(row[:-1], axis=1), np.full((4, len(tasks) * (SIZE + 4) - 4), 255.0)]
    grid = np.concatenate(rows[:-1], axis=0)
    big = np.kron(np.clip(grid, 0, 255), np.ones((3, 3))).astype(np.uint8)
    iio.imwrite(path, big)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, help="a local checkout of ServiceNow/MiniTouch")
    parser.add_argument("--reference-python", default=sys.executable, help="the Python of the reference's venv")
    parser.add_argument("--side", choices=("ours", "reference"), help="render one side and print its frames (JSON)")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--version", default="v3", help="the MiniTouch id version of our side")
    parser.add_argument("--out", type=Path, help="folder for frames_<version>.npz and .png")
    args = parser.parse_args()
    if args.side is not None:
        render = reference_frame if args.side == "reference" else lambda task: our_frame(task, args.version)
        print(json.dumps({task: render(task).tolist() for task in args.tasks}))
        return
    if args.reference is None:
        parser.error("--reference (a checkout of ServiceNow/MiniTouch) is needed to compare with it")
    env = {**os.environ, "PYTHONPATH": str(args.reference / "src")}
    command = [args.reference_python, __file__, "--side", "reference", "--tasks", *args.tasks]
    printed = subprocess.run(command, env=env, capture_output=True, text=True, check=True).stdout.splitlines()[-1]
    reference = {task: np.array(frame) for task, frame in json.loads(printed).items()}
    ours = {task: our_frame(task, args.version) for task in args.tasks}
    print(compare(reference, ours))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            args.out / f"frames_{args.version}.npz",
            **{f"reference_{t}": reference[t] for t in reference},
            **{f"ours_{t}": ours[t] for t in ours},
        )
        picture(reference, ours, args.out / f"frames_{args.version}.png")
        print(f"wrote {args.out / f'frames_{args.version}.npz'} and .png")


if __name__ == "__main__":
    main()
