"""CPU instructions per SAC update, curiosity update and new transition's label, counted by valgrind's callgrind.

    valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file=DUMPS/callgrind.out \\
        python benchmarks/update_instructions.py --dumps DUMPS [--env MiniTouch/OpeningState-v2] [--preset state]
        [--updates 40]

A wall-clock timing on a shared machine moves by tens of percent from one minute to the next (``train_components.py``
beside itself); an instruction count does not: it is the same for the same code, inputs and build, whatever else runs
on the machine, so two code trees compare to the last per cent (run the script from another folder with
``PYTHONPATH=<tree>`` to count an earlier commit's code). The run is built as ``train_components.py`` builds it
(the preset's SAC + ToC, ``learning_starts + 200`` steps of ``learn()``, with callgrind's instrumentation off: about
ten times slower than without valgrind); then, for each of ``model.train(1, batch_size)``, ``callback.train()`` and
the labelling of one transition, instrumentation is switched on (``callgrind_control -i on``), the call is made
``--updates`` times, and the counters are dumped and read (``callgrind_control -d``). Instructions are not time:
they leave out cache misses and the matrix kernels' vector width, so read them beside the timings, for what the
Python and PyTorch dispatch around the arithmetic costs.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch as th
from train_components import WARMUP_TRAIN_STEPS  # this folder's benchmark (run as a script)
from train_throughput import toc_env

import minitouch_envs  # noqa: F401  (registers the envs)
from sb3_toc.lab.builders import make_sac
from sb3_toc.lab.presets import apply_torch_settings, resolve_config


def callgrind(command: str, *arguments: str) -> str:
    """:return: what ``callgrind_control <command> <arguments> <this process>`` printed"""
    result = subprocess.run(
        ["callgrind_control", command, *arguments, str(os.getpid())], capture_output=True, text=True, check=True
    )
    return result.stdout


def counted(function: Callable[[], None], calls: int, dump_folder: Path) -> int:
    """:return: the instructions ``calls`` calls of ``function`` executed, as callgrind counted them"""
    function()  # warm-up, uncounted
    callgrind("-z")
    callgrind("-i", "on")
    for _ in range(calls):
        function()
    callgrind("-i", "off")
    before = set(dump_folder.iterdir())
    callgrind("-d")
    for _ in range(100):  # the dump is written when valgrind next looks at its commands
        dumps = set(dump_folder.iterdir()) - before
        if dumps:
            break
        time.sleep(0.1)
    text = max(dumps, key=lambda path: path.stat().st_mtime).read_text()
    return int(re.search(r"^(?:summary|totals): (\d+)", text, re.MULTILINE).group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/OpeningState-v2")
    parser.add_argument("--preset", default="state", choices=["cpu", "paper", "state"])
    parser.add_argument("--updates", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dumps", type=Path, required=True, help="the folder of valgrind's --callgrind-out-file")
    args = parser.parse_args()
    try:
        callgrind("-s")  # the status of this process: refused unless it runs under callgrind
    except (OSError, subprocess.CalledProcessError) as error:
        message = f"run this under valgrind --tool=callgrind --instr-atstart=no (see the docstring): {error}"
        raise SystemExit(message) from error

    config = resolve_config(args.preset, {"torch.num_threads": 1})
    apply_torch_settings(config)
    th.manual_seed(args.seed)
    env, callback = toc_env(args.env, config, args.seed)
    model = make_sac(env, config, seed=args.seed)
    model.learn(config["sac"]["learning_starts"] + WARMUP_TRAIN_STEPS, callback=callback)
    buffer = model.replay_buffer
    obs, actions, next_obs = buffer.transitions(np.array([buffer.size() - 1]), np.zeros(1, dtype=int))
    batch_size = config["sac"]["batch_size"]
    parts = {
        "SAC update": lambda: model.train(1, batch_size),
        "curiosity update": callback.train,
        "labelling (one new transition)": lambda: callback._reward(obs, actions, next_obs, new=True),
    }
    print(f"env: {args.env}; preset {args.preset}; {args.updates} calls each\n")
    print("| call | instructions per call (millions) |\n| --- | ---: |")
    for name, function in parts.items():
        print(f"| {name} | {counted(function, args.updates, args.dumps) / args.updates / 1e6:.2f} |", flush=True)
    env.close()


if __name__ == "__main__":
    main()
