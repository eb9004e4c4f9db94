"""MiniTouch beside the reference MiniTouch (ServiceNow/MiniTouch): the same protocol played in both, side by side.

The reference is never a dependency of this project: it runs in a scratch virtual environment of its own (old
``gym``, PyBullet), from a local checkout, as a subprocess of this script::

    python -m venv /tmp/refvenv && /tmp/refvenv/bin/pip install pybullet==3.2.7 gym==0.26.2 "numpy<2"
    git clone https://github.com/ServiceNow/MiniTouch /tmp/MiniTouch
    python benchmarks/reference_parity.py --reference /tmp/MiniTouch --reference-python /tmp/refvenv/bin/python \
        --episodes 200 --out results/parity

    python benchmarks/reference_parity.py --episodes 200 --out results/parity   # our side only (no reference)
    python benchmarks/reference_parity.py --table results/parity                # the table from saved sides

Per task and side it plays, with the time limit of 200 steps:

- ``--episodes`` episodes of uniform random actions (the episode ends early on the task's end: success, or the
  object out of its bounds); actions from ``numpy.random.default_rng(seed)``, the reference's own ``random``,
  ``np.random`` and spaces seeded from the same seed (it has no seeding of its own);
- a zero-action hold: 200 steps of zero actions from a reset, and how far the hand drifts (cm);
- our scripted solvers (``minitouch_envs.scripted``), on our side only: the reference ships none.

and prints, per task: the random-action success rate with its 95% Wilson interval, the share of steps in which
the robot touches the object and the share in which a finger's force reading exceeds 1 N (the norm of its 3-d
force in the touch vector), quantiles of that reading over all steps, the object's x-y displacement per episode
(the largest door angle on Opening), the hand's drift under zero actions, env steps/s and the reset time.
Rendering is skipped on the reference's side (its camera costs 18-57 ms a frame and is not what is compared);
our side renders its observation as usual, so its steps/s is the real cost.

The side of the reference (``--side reference``) imports only the standard library, NumPy and the reference, so
that it runs in the reference's environment; it is started by this script with ``PYTHONPATH=<reference>/src``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

TASKS = ("playing", "pushing", "opening", "picking")
EPISODE_STEPS = 200
HOLD_STEPS = 200
#: A finger "reads force" when the norm of its 3-d reading exceeds this (N): the reference's free air reads
#: 0.98 N (the finger's weight on its joint); our contact sensor reads 0 there.
FORCE_THRESHOLD = 1.0
QUANTILES = (0.5, 0.9, 0.99)
#: Steps of each finger command in the probe of its sign.
FINGER_PROBE_STEPS = 6
#: The bound both sides clip ``info``'s force readings to (N; the reference's ``haptics_upper_bound``).
FORCE_BOUNDS = {"playing": 50.0, "pushing": 50.0, "opening": 50.0, "picking": 200.0}

# ------------------------------------------------------------------------------------------------ reference side
#: The keyword arguments the reference registers its ids with (``minitouch/env/__init__.py``), minus ``debug``.
REFERENCE_KWARGS = {
    "playing": {
        "min_num_cube": 1, "max_num_cube": 1, "min_scale": 1.1, "max_scale": 1.1, "min_mass": 50, "max_mass": 50,
        "randomize_color": False, "randomize_cube_pos": True, "max_z": 0.1, "haptics_upper_bound": 50,
        "lf_force": 25, "rf_force": 20,
    },
    "pushing": {
        "cube_spawn_distance": 0.2, "sparse_reward_scale": 25, "random_side": True, "haptics_upper_bound": 50,
        "lf_force": 25, "rf_force": 20,
    },
    "opening": {
        "discrete_grasp": True, "grasp_threshold": 0.4, "threshold_found": 0.58, "haptics_upper_bound": 50,
        "lf_force": 25, "rf_force": 20,
    },
    "picking": {
        "test": True, "min_num_cube": 1, "max_num_cube": 1, "min_scale": 0.8, "max_scale": 0.8, "min_mass": 10,
        "max_mass": 10, "randomize_color": False, "randomize_cube_pos": True, "max_z": 0.15,
        "haptics_upper_bound": 200, "lf_force": 350, "rf_force": 400, "discrete_grasp": False, "lift_threshold": 0.05,
    },
}  # fmt: skip


class ReferenceSide:
    """One task of the reference, driven through its own classes, with its camera replaced by a blank frame."""

    def __init__(self, task: str) -> None:
        import pybullet as p  # the reference's process-wide client

        if task == "playing":
            from minitouch.env.panda.haptics_exploration_multi import HapticsExplorationMulti as cls
        elif task == "pushing":
            from minitouch.env.panda.move_cube_easy import MoveCubeEasy as cls
        elif task == "opening":
            from minitouch.env.panda.door import DoorEnv as cls
        else:
            from minitouch.env.panda.grasp import Grasp as cls
        self.p, self.task = p, task
        self.env = cls(debug=False, **REFERENCE_KWARGS[task])
        self.env.get_all_sides_image = lambda width, height: np.zeros((1, height, width), dtype=np.uint8)
        self.action_size = 5 if task == "opening" else 4
        self.force_bound = FORCE_BOUNDS[task]
        if task == "picking":  # record the folder of each shape it draws
            draw = self.env._get_random_object

            def recorded(num_objects: int) -> list[str]:
                paths = draw(num_objects)
                self._last_shape = int(os.path.basename(os.path.dirname(paths[0])))
                return paths

            self.env._get_random_object = recorded

    def seed(self, seed: int) -> None:
        random.seed(seed)
        np.random.seed(seed)
        distribution = getattr(self.env, "cube_pos_distribution", None)
        if distribution is not None:
            distribution.seed(seed)

    def _body(self) -> int:
        attribute = {"pushing": "objectUid", "opening": "door"}.get(self.task, "last_cube_id")
        return getattr(self.env, attribute)

    def reset(self) -> None:
        self.env.reset()

    def step(self, action: np.ndarray) -> tuple[bool, dict]:
        state, _, done, info = self.env.step(np.array(action, dtype=np.float64))  # it edits the array in place
        vector = state[1] if isinstance(state, tuple) and len(state) == 2 else state  # (image, vector)
        # The vector the agent sees: finger positions (2), left and right forces (3 + 3), end effector (3).
        return bool(done), {**self._reading(info), "observed_forces": np.asarray(vector[2:8], dtype=np.float64)}

    def object_index(self) -> int | None:
        """:return: the ``random_urdfs`` folder of the shape of the last reset (Pick-up), else ``None``."""
        return getattr(self, "_last_shape", None)

    def _reading(self, info: dict) -> dict:
        env, p = self.env, self.p
        body = self._body()
        forces = np.asarray(info["haptics"], dtype=np.float64)
        touching = len(p.getContactPoints(bodyA=env.pandaUid, bodyB=body)) > 0
        if self.task == "opening":
            angle = float(env._get_door_angle())
            state = {"door_angle": angle, "success": angle > env.treshold_found}
        else:
            position = np.asarray(p.getBasePositionAndOrientation(body)[0])
            if self.task == "pushing":
                success = env.get_distance(position, env.target_cube_pos) < env.treshold_found
            elif self.task == "picking":
                success = position[2] > env.max_z / 2
            else:
                success = False
            state = {"object_position": position, "success": bool(success)}
        hand = np.asarray(env.get_end_effector_pos())
        return {
            "forces": forces,
            "touching": touching,
            "hand": hand,
            "finger": float(env.get_fingers_pos()[0]),
            **state,
        }

    def observe(self) -> dict:
        """:return: the reading of the state after a reset (its step has not run)."""
        env, p = self.env, self.p
        reading = {"hand": np.asarray(env.get_end_effector_pos()), "finger": float(env.get_fingers_pos()[0])}
        if self.task == "opening":
            reading["door_angle"] = float(env._get_door_angle())
        else:
            reading["object_position"] = np.asarray(p.getBasePositionAndOrientation(self._body())[0])
        return reading

    def close(self) -> None:
        self.p.disconnect()


# ------------------------------------------------------------------------------------------------ our side
class OurSide:
    """One task of MiniTouch (``minitouch_envs``), through ``gymnasium.make``."""

    def __init__(self, task: str, version: str, env_kwargs: dict) -> None:
        import gymnasium as gym

        import minitouch_envs  # noqa: F401  (registers the ids)

        name = {"playing": "Playing", "pushing": "Pushing", "opening": "Opening", "picking": "Picking"}[task]
        self.id = f"MiniTouch/{name}-{version}"
        self.env_kwargs = env_kwargs
        self.env = gym.make(self.id, max_episode_steps=10 * EPISODE_STEPS, **env_kwargs)
        self.inner = self.env.unwrapped
        self.task = task
        self.action_size = self.env.action_space.shape[0]
        self.force_bound = FORCE_BOUNDS[task]
        self._seed: int | None = None

    def seed(self, seed: int) -> None:
        self._seed = seed

    def reset(self) -> None:
        self.env.reset(seed=self._seed)
        self._seed = None

    def step(self, action: np.ndarray) -> tuple[bool, dict]:
        observation, _, terminated, _, info = self.env.step(action.astype(np.float32))
        observed = np.asarray(observation["touch"][5:11], dtype=np.float64)
        return bool(terminated), {**self._reading(info), "observed_forces": observed}

    def object_index(self) -> int | None:
        """:return: the ``random_urdfs`` index of the shape of the last reset (Pick-up), else ``None``."""
        return self.inner.task.object.object_index if self.task == "picking" else None

    def _reading(self, info: dict) -> dict:
        forces = np.asarray(info["force_torque"], dtype=np.float64)
        return {"forces": forces, "touching": bool(info["contact"]), **self.observe(), "success": info["is_success"]}

    def observe(self) -> dict:
        inner = self.inner
        # The left finger's joint position (m), as the reference's get_fingers_pos()[0].
        reading = {"hand": np.asarray(inner.robot.ee_position), "finger": float(inner.robot.finger_openings[0]) * 0.04}
        if self.task == "opening":
            reading["door_angle"] = float(inner.task.door_angle(inner.sim))
        else:
            reading["object_position"] = np.asarray(inner.task.object.position)
        return reading

    def scripted(self, episodes: int, seed: int) -> dict:
        from minitouch_envs.scripted import run_episode

        results = [run_episode(self.id, seed=seed + episode, **self.env_kwargs) for episode in range(episodes)]
        return {"episodes": episodes, "successes": int(sum(r["success"] for r in results))}

    def close(self) -> None:
        self.env.close()


# ------------------------------------------------------------------------------------------------ protocol
def play(side, episodes: int, seed: int) -> dict:
    """Play the protocol on one side: random episodes, then the zero-action hold. :return: the figures."""
    rng = np.random.default_rng(seed)
    successes, steps_used, displacements, touch_variances = [], [], [], []
    readings, touching_steps, step_time, reset_time = [], 0, 0.0, 0.0
    observed, shapes = [], []
    for episode in range(episodes):
        side.seed(seed + episode)
        start = time.perf_counter()
        side.reset()
        reset_time += time.perf_counter() - start
        if side.object_index() is not None:
            shapes.append(side.object_index())
        first = side.observe()
        forces, success, largest_angle = [], False, first.get("door_angle", 0.0)
        reading = first
        for step in range(EPISODE_STEPS):  # noqa: B007 (the steps it used)
            action = rng.uniform(-1.0, 1.0, side.action_size)
            start = time.perf_counter()
            done, reading = side.step(action)
            step_time += time.perf_counter() - start
            forces.append(reading["forces"])
            observed.append(reading["observed_forces"])
            touching_steps += int(reading["touching"])
            success = success or bool(reading["success"])
            largest_angle = max(largest_angle, reading.get("door_angle", 0.0))
            if done or success:
                break
        steps_used.append(step + 1)
        successes.append(bool(success))
        stacked = np.stack(forces)
        readings.append(np.maximum(np.linalg.norm(stacked[:, :3], axis=1), np.linalg.norm(stacked[:, 3:], axis=1)))
        touch_variances.append(float(np.var(stacked, axis=0).sum()))
        if "door_angle" in first:
            displacements.append(largest_angle)
        else:
            displacements.append(float(np.linalg.norm(reading["object_position"][:2] - first["object_position"][:2])))
    norms = np.concatenate(readings)
    seen = np.stack(observed) if observed else np.zeros((0, 6))
    seen_norms = np.maximum(np.linalg.norm(seen[:, :3], axis=1), np.linalg.norm(seen[:, 3:], axis=1))
    drifts = []
    for episode in range(5):
        side.seed(seed + 10_000 + episode)
        side.reset()
        start = side.observe()["hand"]
        for _ in range(HOLD_STEPS):
            done, reading = side.step(np.zeros(side.action_size))
            if done:
                break
        drifts.append(float(np.linalg.norm(reading["hand"] - start)) * 100)
    finger_moves = []
    for probe in range(3):  # the finger command's sign: 6 steps of +1, then 6 of -1, the hand still
        side.seed(seed + 20_000 + probe)
        side.reset()
        positions = []
        for command in (1.0,) * FINGER_PROBE_STEPS + (-1.0,) * FINGER_PROBE_STEPS:
            action = np.zeros(side.action_size)
            action[3] = command
            _, reading = side.step(action)
            positions.append(reading["finger"])
        # The left finger's joint position (m) after the +1 steps less that after the -1 steps: > 0, +1 opens.
        finger_moves.append(positions[FINGER_PROBE_STEPS - 1] - positions[-1])
    total_steps = int(sum(steps_used))
    return {
        "episodes": episodes,
        "successes": int(sum(successes)),
        "steps": total_steps,
        "touching_share": touching_steps / total_steps,
        "force_share": float(np.mean(norms > FORCE_THRESHOLD)),
        "force_quantiles": [float(np.quantile(norms, q)) for q in QUANTILES],
        "force_max": float(norms.max()),
        "touch_variance_median": float(np.median(touch_variances)),
        "displacement_median": float(np.median(displacements)),
        "displacement_max": float(np.max(displacements)),
        "hold_drift_cm_median": float(np.median(drifts)),
        "observed_force_quantiles": [float(np.quantile(seen_norms, q)) for q in QUANTILES] if len(seen) else [],
        "observed_force_max": float(seen_norms.max()) if len(seen) else 0.0,
        "observed_beyond_bound": float(np.mean(np.abs(seen).max(axis=1) > side.force_bound)) if len(seen) else 0.0,
        "finger_moves_m": finger_moves,
        "shapes": shapes,
        "steps_per_second": total_steps / step_time,
        "reset_ms": 1000 * reset_time / episodes,
    }


def run_side(
    name: str, tasks: list[str], episodes: int, seed: int, version: str, scripted: int, env_kwargs: dict
) -> dict:
    """:return: the figures of :func:`play` (and our scripted solvers) per task, on one side."""
    results = {}
    for task in tasks:
        side = ReferenceSide(task) if name == "reference" else OurSide(task, version, env_kwargs)
        figures = play(side, episodes, seed) if episodes > 0 else {}
        if name != "reference" and scripted > 0:
            figures["scripted"] = side.scripted(scripted, seed)
        side.close()
        results[task] = figures
        print(f"{name} {task}: {json.dumps(figures)}", file=sys.stderr, flush=True)
    return results


# ------------------------------------------------------------------------------------------------ table
def table(sides: dict[str, dict]) -> str:
    """
    :param sides: the figures of each side (a file's name: its figures per task).
    :return: the Markdown table of the random-action protocol, a row per figure and a column per task and side that
        played it, and a line per side and task of the scripted solvers' success.
    """
    from sb3_toc.lab.report import wilson_interval  # here, not at the top: the reference's side lacks sb3_toc

    def rate(figures: dict) -> str:
        successes, episodes = figures["successes"], figures["episodes"]
        low, high = wilson_interval(successes, episodes)
        return f"{successes}/{episodes} = {successes / episodes:.3f} [{low:.3f}, {high:.3f}]"

    columns = [(task, name) for task in TASKS for name in sides if "episodes" in sides[name].get(task, {})]
    rows = {
        "random-action success [95% Wilson]": rate,
        "steps touching the object": lambda f: f"{f['touching_share']:.3f}",
        "steps reading > 1 N": lambda f: f"{f['force_share']:.3f}",
        "force reading (N): median / 90% / 99% / max": lambda f: " / ".join(
            f"{v:.2f}" for v in [*f["force_quantiles"], f["force_max"]]
        ),
        "touch variance per episode (median, N^2)": lambda f: f"{f['touch_variance_median']:.1f}",
        "object displacement per episode (m; door: largest angle, rad): median / max": lambda f: (
            f"{f['displacement_median']:.3f} / {f['displacement_max']:.3f}"
        ),
        "hand drift, 200 zero actions (cm, median of 5)": lambda f: f"{f['hold_drift_cm_median']:.3f}",
        "observed force (N), what the agent sees: median / 90% / 99% / max": lambda f: (
            _missing(f, "observed_force_max")
            or " / ".join(f"{v:.2f}" for v in [*f["observed_force_quantiles"], f["observed_force_max"]])
        ),
        "steps observing a force beyond info's clip (50 N; Pick-up 200 N)": lambda f: (
            _missing(f, "observed_beyond_bound") or f"{f['observed_beyond_bound']:.3f}"
        ),
        "a finger command of +1 (6 steps, then 6 of -1; left finger, mm)": lambda f: (
            _missing(f, "finger_moves_m") or _finger_sign(f["finger_moves_m"])
        ),
        "shapes drawn: distinct / of them the reference's 100 (folders ending in 0)": lambda f: (
            _missing(f, "shapes") or _shapes(f["shapes"])
        ),
        "env steps/s": lambda f: f"{f['steps_per_second']:.0f}",
        "reset (ms)": lambda f: f"{f['reset_ms']:.1f}",
    }
    header = [f"{task} ({name})" for task, name in columns]
    lines = ["| | " + " | ".join(header) + " |", "| --- |" + " ---: |" * len(header)]
    for label, cell in rows.items():
        lines.append(f"| {label} | " + " | ".join(cell(sides[name][task]) for task, name in columns) + " |")
    for name, figures in sides.items():
        for task in TASKS:
            scripted = figures.get(task, {}).get("scripted")
            if scripted is not None:
                successes, episodes = scripted["successes"], scripted["episodes"]
                low, high = wilson_interval(successes, episodes)
                lines.append(
                    f"\nScripted solver, {task} ({name}): {successes}/{episodes} seeded episodes "
                    f"[{low:.2f}, {high:.2f}]"
                )
    return "\n".join(lines)


def _missing(figures: dict, key: str) -> str:
    """:return: ``"-"`` when a side's file predates a figure (``""`` when it has it)."""
    return "" if key in figures else "-"


def _finger_sign(moves: list[float]) -> str:
    """:return: whether +1 opened or closed the fingers in every probe, and by how much (median, mm)."""
    median = float(np.median(moves)) * 1000
    agree = all(move > 0 for move in moves) or all(move < 0 for move in moves)
    word = "opens" if median > 0 else "closes"
    return f"{word} ({median:+.1f} mm{'' if agree else ', probes disagree'})"


def _shapes(shapes: list[int]) -> str:
    """:return: the distinct shapes drawn and how many of them are among the reference's Pick-up folders."""
    if not shapes:
        return "- (one object)"
    distinct = set(shapes)
    return f"{len(distinct)} / {sum(index % 10 == 0 for index in distinct)}"


def _side_command(args: argparse.Namespace, side: str) -> list[str]:
    command = [__file__, "--side", side, "--episodes", str(args.episodes), "--seed", str(args.seed)]
    command += ["--env-kwargs", json.dumps(args.env_kwargs)]
    return [*command, "--tasks", *args.tasks, "--version", args.version, "--scripted", str(args.scripted)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reference", type=Path, help="a local checkout of ServiceNow/MiniTouch")
    parser.add_argument("--reference-python", default=sys.executable, help="the Python of the reference's venv")
    parser.add_argument("--side", choices=("ours", "reference"), help="play one side and print its JSON")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--episodes", type=int, default=200, help="random-action episodes per task (0: none)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--version", default="v2", help="the MiniTouch id version of our side")
    parser.add_argument("--scripted", type=int, default=20, help="seeded episodes of our scripted solvers")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON keyword arguments of our envs")
    parser.add_argument("--label", help="the name of our side's file and column (default: ours_<version>)")
    parser.add_argument("--out", type=Path, help="folder for reference.json, ours_<version>.json and table.md")
    parser.add_argument("--table", type=Path, help="print the table of the sides saved in this folder")
    args = parser.parse_args()
    if args.episodes < 0 or (args.episodes == 0 and args.scripted < 1):
        parser.error(f"--episodes must be at least 1 (or 0 with --scripted), got {args.episodes}")

    if not isinstance(args.env_kwargs, dict):
        parser.error(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
    if args.side is not None:
        figures = run_side(
            args.side, args.tasks, args.episodes, args.seed, args.version, args.scripted, args.env_kwargs
        )
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            name = "reference" if args.side == "reference" else args.label or f"ours_{args.version}"
            (args.out / f"{name}.json").write_text(json.dumps({"command": sys.argv[1:], **figures}, indent=1) + "\n")
        print(json.dumps(figures))
        return
    folder = args.table or args.out
    if folder is None:
        parser.error("give --out (to play) or --table (to print a saved comparison)")
    if args.table is None:
        folder.mkdir(parents=True, exist_ok=True)
        jobs = {args.label or f"ours_{args.version}": [sys.executable, *_side_command(args, "ours")]}
        if args.reference is not None:
            source = args.reference / "src"
            if not (source / "minitouch" / "env" / "panda").is_dir():
                parser.error(f"--reference {args.reference} is not a ServiceNow/MiniTouch checkout (no src/minitouch)")
            environment = {**os.environ, "PYTHONPATH": str(source)}
            jobs["reference"] = ([args.reference_python, *_side_command(args, "reference")], environment)
        running = {}
        for name, job in jobs.items():
            command, environment = job if isinstance(job, tuple) else (job, None)
            running[name] = subprocess.Popen(command, stdout=subprocess.PIPE, env=environment, text=True)
        for name, process in running.items():
            output, _ = process.communicate()
            if process.returncode != 0:
                raise SystemExit(f"the {name} side failed (exit {process.returncode})")
            figures = json.loads(output.strip().splitlines()[-1])  # the reference prints to stdout too
            (folder / f"{name}.json").write_text(json.dumps(figures, indent=1) + "\n")
    sides = {}
    for path in sorted(folder.glob("*.json")):
        figures = json.loads(path.read_text())
        figures.pop("command", None)
        sides[path.stem] = figures
    if "reference" in sides:
        sides = {"reference": sides.pop("reference"), **sides}
    text = table(sides)
    print(text)
    (folder / "table.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
