"""The wall time of whole ``sb3-toc train`` commands against the env's own time for the same steps, one at a time.

    python benchmarks/train_blackbox.py [--env MiniTouch/OpeningState-v2] [--preset state] [--explore-steps 2200]
        [--total-steps 2400] [--seed 0] [--repeats 3] [--methods sac toc] [--tree NAME=DIR ...]

Each repeat runs, one process after the other (nothing else of this script at the same time):

* ``env``: a Python process that makes the env (``gym.make``), resets it with the seed and takes ``--total-steps``
  random actions (``action_space.sample()``, resets at episode ends): the env's own time with an interpreter's
  start and the env's import and construction;
* for each code tree and method: ``sb3-toc train --env ENV --preset PRESET --method METHOD --explore-steps E
  --total-steps T --seed S --no-progress-bar`` into a fresh folder: everything the command does (imports, the run
  folder, both phases, their checkpoints, the final evaluation files).

``--tree NAME=DIR`` (repeatable) names the code trees to run: each process runs from a scratch folder with
``PYTHONPATH=DIR``, so that ``sb3_toc`` and ``minitouch_envs`` are imported from ``DIR`` (e.g. a ``git worktree`` of
an earlier commit, for a before/after comparison in one run); the default is this checkout, as ``current``. The env
process runs with the first tree.

Each process is also run for 2 steps (the train command with 1 exploring; the env process with 2 random actions):
its fixed cost, the interpreter's start, the imports (PyTorch alone takes seconds; ``torch.optim`` imports
``torch._dynamo`` at the first optimizer), the env's construction, the run folder and its last files. The
``net`` columns subtract it: the time of the steps themselves, which a longer run scales.

It prints each process's wall time, then per tree and method the median [min-max] over the repeats of the wall
time, of its ratio to the same tree's ``sac`` in the same repeat and of its ratio to that repeat's ``env``, and the
size of the run folder. The repeats interleave the commands, so that a machine whose speed drifts moves all of them
alike.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ENV_ONLY = """
import sys
import gymnasium as gym
import minitouch_envs  # noqa: F401
env = gym.make(sys.argv[1])
env.action_space.seed(int(sys.argv[3]))
env.reset(seed=int(sys.argv[3]))
for _ in range(int(sys.argv[2])):
    _, _, terminated, truncated, _ = env.step(env.action_space.sample())
    if terminated or truncated:
        env.reset()
env.close()
"""


def timed(command: list[str], env: dict[str, str], cwd: Path) -> float:
    """:return: the wall time of ``command`` in seconds; :raises RuntimeError: if it fails"""
    start = time.perf_counter()
    result = subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed ({result.returncode}):\n{result.stderr[-2000:]}")
    return elapsed


def train_command(args: argparse.Namespace, method: str, logdir: Path, explore: int, total: int) -> list[str]:
    """:return: the ``sb3-toc train`` command of ``method`` (run as a module: the tree's code, not the entry point)"""
    return [
        sys.executable, "-m", "sb3_toc.lab.cli", "train", "--env", args.env, "--preset", args.preset,
        "--method", method, "--explore-steps", str(explore), "--total-steps", str(total), "--seed", str(args.seed),
        "--logdir", str(logdir), "--no-progress-bar",
    ]  # fmt: skip


def folder_mb(folder: Path) -> float:
    """:return: the size of the files under ``folder`` in MB"""
    return sum(path.stat().st_size for path in folder.rglob("*") if path.is_file()) / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/OpeningState-v2")
    parser.add_argument("--preset", default="state")
    parser.add_argument("--explore-steps", type=int, default=2200)
    parser.add_argument("--total-steps", type=int, default=2400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--methods", nargs="+", default=["sac", "toc"])
    parser.add_argument("--tree", action="append", default=[], metavar="NAME=DIR", help="a code tree to run")
    args = parser.parse_args()
    if "sac" not in args.methods:
        raise SystemExit(f"--methods must include sac (the ratios' baseline), got {args.methods}")
    trees = {}
    for item in args.tree or [f"current={Path(__file__).resolve().parent.parent}"]:
        name, _, folder = item.partition("=")
        if not name or not (Path(folder) / "sb3_toc").is_dir():
            raise SystemExit(f"--tree takes NAME=DIR with DIR a checkout holding sb3_toc/, got {item!r}")
        trees[name] = str(Path(folder).resolve())

    scratch = Path(tempfile.mkdtemp(prefix="train_blackbox_"))
    environments = {
        name: {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": folder} for name, folder in trees.items()
    }
    runs = [(tree, method) for tree in trees for method in args.methods]
    times: dict[tuple[str, str], list[float]] = {("", "env"): [], **{run: [] for run in runs}}
    startups: dict[tuple[str, str], list[float]] = {key: [] for key in times}
    sizes: dict[tuple[str, str], float] = {}
    print(
        f"env {args.env}, preset {args.preset}, {args.total_steps} steps ({args.explore_steps} exploring), "
        f"seed {args.seed}, {args.repeats} repeats\n"
    )
    print("| repeat | process | wall s | fixed cost s (2 steps) |\n| --- | --- | ---: | ---: |")
    try:
        for repeat in range(args.repeats):
            fixed = {}
            for steps in (args.total_steps, 2):
                command = [sys.executable, "-c", ENV_ONLY, args.env, str(steps), str(args.seed)]
                fixed[steps] = timed(command, next(iter(environments.values())), scratch)
            times[("", "env")].append(fixed[args.total_steps])
            startups[("", "env")].append(fixed[2])
            print(f"| {repeat} | env | {fixed[args.total_steps]:.1f} | {fixed[2]:.1f} |", flush=True)
            for tree, method in runs:
                for explore, total in ((args.explore_steps, args.total_steps), (1, 2)):
                    logdir = scratch / f"{tree}_{method}_{repeat}_{total}"
                    command = train_command(args, method, logdir, explore, total)
                    fixed[total] = timed(command, environments[tree], scratch)
                    if total == args.total_steps:
                        sizes[(tree, method)] = folder_mb(logdir)
                    shutil.rmtree(logdir)
                times[(tree, method)].append(fixed[args.total_steps])
                startups[(tree, method)].append(fixed[2])
                print(f"| {repeat} | {tree}: {method} | {fixed[args.total_steps]:.1f} | {fixed[2]:.1f} |", flush=True)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)

    def summary(values: np.ndarray) -> str:
        return f"{np.median(values):.3f} [{values.min():.3f}-{values.max():.3f}]"

    print(
        "\n| process | wall s | / the tree's sac | / env | net s (minus the fixed cost) | net / the tree's sac | "
        "net / env | run folder MB |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    env_times = np.array(times[("", "env")])
    env_net = env_times - np.array(startups[("", "env")])
    print(f"| env ({args.total_steps} random actions) | {summary(env_times)} | | 1 | {summary(env_net)} | | 1 | |")
    for tree, method in runs:
        run_times, sac_times = np.array(times[(tree, method)]), np.array(times[(tree, "sac")])
        run_net = run_times - np.array(startups[(tree, method)])
        sac_net = sac_times - np.array(startups[(tree, "sac")])
        print(
            f"| {tree}: sb3-toc train --method {method} | {summary(run_times)} | {summary(run_times / sac_times)} | "
            f"{summary(run_times / env_times)} | {summary(run_net)} | {summary(run_net / sac_net)} | "
            f"{summary(run_net / env_net)} | {sizes[(tree, method)]:.2f} |"
        )


if __name__ == "__main__":
    main()
