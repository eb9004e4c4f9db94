"""
Collect the state grid's runs that finished since the last collection, in one command (issue 30;
``results/state/README.md``).

.. code-block:: bash

    python results/state/collect_state_grid.py runs/state/state_opening results/state/opening --episodes 20

A finished run (``final/model.zip``) of the grid's folder is collected when ``OUT`` lacks any of its files: its
folder with both evaluations, its rows of ``door_angles.csv`` and ``door_angles_stochastic.csv``, or its rows of
``entropy_balance.csv``. For those runs, in this order:

1. ``collect_runs.py GRID OUT --episodes N --sampled``: each finished run's evaluations (mean and sampled actions,
   where missing) and small files;
2. ``door_angles.py RUN... --model switch final --episodes N --merge``, with and without ``--stochastic``;
3. ``entropy_balance.py GRID --phase all --merge`` (every finished run of the grid's folder);
4. ``sb3-toc report OUT`` and ``state_table.py OUT --task TASK``: ``summary.md`` and ``table.md`` of every run in
   ``OUT``.

The files made from run folders keep the rows of runs whose folders are gone (``--merge``): a run collected earlier
(SAC seed 0 of ``results/state/opening``) may live only in ``OUT``. ``--dry-run`` lists what would be collected.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from sb3_toc.lab import EVALUATION_FILES, is_finished
from sb3_toc.lab.cli import main as sb3_toc_main
from sb3_toc.lab.report import find_runs

HERE = Path(__file__).resolve().parent
#: The files of OUT that hold a row per run, by the column naming the run.
ROW_FILES = ("door_angles.csv", "door_angles_stochastic.csv", "entropy_balance.csv")


def sibling(name: str) -> ModuleType:
    """:return: the script ``<name>.py`` beside this one as a module"""
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # as importlib's recipe does (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


def runs_in(path: Path) -> set[str]:
    """:return: the runs a results CSV has rows of (none if it does not exist)"""
    if not path.exists():
        return set()
    with path.open(newline="") as file:
        return {row["run"] for row in csv.DictReader(file)}


def pending(grid: Path, out: Path) -> dict[str, list[str]]:
    """:return: the finished runs of ``grid`` that ``out`` lacks files of, with those files"""
    rows = {name: runs_in(out / name) for name in ROW_FILES}
    todo = {}
    for run_dir in filter(is_finished, find_runs([grid])):
        run = run_dir.name
        lacking = [name for name in EVALUATION_FILES.values() if not (out / run / name).is_file()]
        lacking += [name for name in ROW_FILES if run not in rows[name]]
        if lacking:
            todo[run] = lacking
    return todo


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("grid", type=Path, help="the grid's folder of run folders (e.g. runs/state/state_opening)")
    parser.add_argument("out", type=Path, help="the results folder (e.g. results/state/opening)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes of each evaluation and door-angle play")
    parser.add_argument("--task", default="opening", help="state_table.py's --task")
    parser.add_argument("--dry-run", action="store_true", help="list the runs to collect, collect nothing")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    try:
        todo = pending(args.grid, args.out)
    except ValueError as error:  # find_runs: not a folder of run folders
        raise SystemExit(str(error)) from None
    for name, lacking in todo.items():
        print(f"{name}: finished, {args.out} lacks {', '.join(lacking)}")
    if not todo:
        print(f"nothing to collect: every finished run of {args.grid} is in {args.out}")
    if args.dry_run or not todo:
        return
    sibling("collect_runs").collect(args.grid, args.out, args.episodes, sampled=True)
    door_angles = sibling("door_angles")
    plays = [*(str(args.grid / name) for name in todo), "--model", "switch", "final", "--episodes", str(args.episodes)]
    door_angles.main([*plays, "--out", str(args.out / "door_angles.csv"), "--merge"])
    door_angles.main([*plays, "--stochastic", "--out", str(args.out / "door_angles_stochastic.csv"), "--merge"])
    sibling("entropy_balance").main(
        [str(args.grid), "--phase", "all", "--out", str(args.out / "entropy_balance.csv"), "--merge"]
    )
    if sb3_toc_main(["report", str(args.out), "--out", str(args.out), "--no-figure"]) != 0:
        raise SystemExit(f"sb3-toc report {args.out} failed")
    sibling("state_table").main([str(args.out), "--task", args.task, "--out", str(args.out / "table.md")])
    left = pending(args.grid, args.out)
    if left:
        raise SystemExit(f"still not collected: {left}")
    print(f"collected {', '.join(todo)} into {args.out}")


if __name__ == "__main__":
    main()
