"""
Collect the finished runs of a sweep (or of branches) into ``results/``: evaluate each one that has no
``evaluation.json`` yet, then copy its small files (never checkpoints or buffers) into ``OUT/<run>/``.

    python results/state/collect_runs.py runs/downstream/pushing results/archive/downstream/pushing --episodes 50

A run is finished when it holds ``final/model.zip``; the others are listed and skipped, so a sweep part-way can be
collected again later. An ``evaluation.json`` that cannot be read (cut short by a full disk) is evaluated again. The
evaluation is ``sb3-toc evaluate RUN --episodes N --device cpu --out RUN/evaluation.json`` (deterministic, episodes
seeded from 1,000,000), the one every table in ``results/archive/downstream/`` reads. With ``--sampled`` each run also
gets ``evaluation_stochastic.json``: the same episodes with actions sampled from the policy (``--stochastic``). Copied:
``config.json``, ``metrics.csv``, ``evaluation.json`` and, where the run has them, ``evaluation_stochastic.json``,
``versions.jsonl`` (the code that trained it) and ``branch.json`` (their ``run_dir`` and ``source`` as folder names,
not a machine's paths); and each phase's heat maps
(``heatmaps_explore.npz``, ``heatmaps_adapt.npz``) without the windows' resume state, compressed (a few kB instead
of 214 kB), which ``results/state/heatmap_figures.py`` reads.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from sb3_toc.lab import EVALUATION_FILES, PHASES, heatmap_file, is_finished
from sb3_toc.lab.cli import main as sb3_toc_main
from sb3_toc.lab.heatmaps import HEATMAP_NAMES
from sb3_toc.lab.report import find_runs
from sb3_toc.lab.run_folder import RunFolderError, read_json

#: The evaluation files: (name, extra ``sb3-toc evaluate`` arguments).
EVALUATIONS = {EVALUATION_FILES[True]: (), EVALUATION_FILES[False]: ("--stochastic",)}
FILES = ("config.json", "metrics.csv", *EVALUATIONS, "versions.jsonl", "branch.json")
REQUIRED = ("config.json", "metrics.csv", EVALUATION_FILES[True])
HEATMAP_KEYS = ("x_edges", "y_edges", "early_steps", "late_steps", *HEATMAP_NAMES)


def copy_heatmaps(source: Path, target: Path) -> None:
    """Write ``source``'s counts and edges to ``target``, compressed, without the windows' resume state."""
    with np.load(source) as saved:
        np.savez_compressed(target, **{key: saved[key] for key in HEATMAP_KEYS})


def has_evaluation(run: Path, name: str = EVALUATION_FILES[True]) -> bool:
    """:return: whether ``run`` holds a readable evaluation file ``name`` (one cut short by a full disk is not)"""
    try:
        saved = read_json(run / name)
    except RunFolderError:  # missing, unreadable or not JSON
        return False
    return isinstance(saved, dict) and "success_rate" in saved


def collect(runs: Path, out: Path, episodes: int, sampled: bool = False) -> list[str]:
    """:return: the names of the runs collected (``sampled``: evaluate with sampled actions as well)"""
    collected = []
    for run in find_runs([runs]):
        if not is_finished(run):
            print(f"{run.name}: not finished, skipped")
            continue
        for name, extra in EVALUATIONS.items():
            if has_evaluation(run, name) or (extra and not sampled):
                continue
            print(f"{run.name}: evaluating {episodes} episodes{' with sampled actions' if extra else ''}")
            arguments = ["evaluate", str(run), "--episodes", str(episodes), "--device", "cpu", *extra]
            if sb3_toc_main([*arguments, "--out", str(run / name)]) != 0:
                raise SystemExit(f"the evaluation of {run} ({name}) failed")
        target = out / run.name
        target.mkdir(parents=True, exist_ok=True)
        for name in FILES:
            if (run / name).is_file():
                shutil.copyfile(run / name, target / name)
                _relative_paths(target / name, run)
            elif name in REQUIRED:
                raise SystemExit(f"{run / name} is missing")
        for name in map(heatmap_file, PHASES):
            if (run / name).is_file():
                copy_heatmaps(run / name, target / name)
        collected.append(run.name)
        print(f"{run.name}: copied to {target}")
    return collected


#: The path-valued keys of the copied JSON files: where the run was, on the machine that trained it.
PATH_KEYS = ("run_dir", "source")


def _relative_paths(copied: Path, run: Path) -> None:
    """Name the run (and a branch's source) in a copied JSON file by its folder's name, not a machine's path."""
    if copied.suffix != ".json":
        return
    data = read_json(copied)
    if not isinstance(data, dict) or not any(isinstance(data.get(key), str) for key in PATH_KEYS):
        return
    for key in PATH_KEYS:
        if isinstance(data.get(key), str):
            data[key] = Path(data[key]).name
    copied.write_text(json.dumps(data, indent=2) + "\n")


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, help="the folder holding the run folders (a sweep's or branches')")
    parser.add_argument("out", type=Path, help="where their files go, one folder per run")
    parser.add_argument("--episodes", type=int, default=50, help="episodes of each evaluation")
    parser.add_argument(
        "--sampled", action="store_true", help="also evaluate with sampled actions (evaluation_stochastic.json)"
    )
    return parser.parse_args()


if __name__ == "__main__":
    arguments = parse_args()
    if arguments.episodes < 1:
        raise SystemExit(f"--episodes must be a positive integer, got {arguments.episodes}")
    try:
        names = collect(arguments.runs, arguments.out, arguments.episodes, arguments.sampled)
    except ValueError as error:  # find_runs: not a run folder nor a folder of them
        raise SystemExit(str(error)) from None
    print(f"{len(names)} finished runs collected into {arguments.out}")
