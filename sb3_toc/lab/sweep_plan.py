"""
A sweep's plan: its grid file read and checked (:func:`load_sweep`), one :class:`SweepRun` per grid point with the
run it trains, and what a run folder or a results folder holds of it (:meth:`SweepRun.finished`,
:meth:`SweepRun.committed_in`). Running the plan is :func:`sb3_toc.lab.sweep.sweep`'s (the grid file's format: its
module docstring).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_toc.lab.grid_file import grid_file_location, read_grid_file
from sb3_toc.lab.phases import TwoPhaseRun
from sb3_toc.lab.resources import run_resources
from sb3_toc.lab.run_folder import (
    CHECKPOINT,
    CONFIG_FILE,
    EVALUATION_FILES,
    FINAL,
    METRICS_FILE,
    MODEL_FILE,
    STATE_FILE,
    evaluated_model,
    is_finished,
    read_json,
)
from sb3_toc.lab.spec import RunSpec, default_env_module, env_module_option, option_suffix, run_name

#: The options of a run (``sb3-toc train``'s long names with ``_``), allowed at the top and under ``grid``.
RUN_OPTIONS = (
    "env",
    "method",
    "seed",
    "explore_steps",
    "total_steps",
    "preset",
    "features",
    "forward_weight",
    "n_envs",
    "env_kwargs",
    "env_module",
    "env_wrappers",
    "algo",
    "checkpoint_freq",
    "keep_checkpoint",
    "device",
    "set",
)
#: The sweep's own keys.
SWEEP_OPTIONS = ("name", "logdir", "grid", "resources", "max_retries")
_REQUIRED = ("env", "explore_steps", "total_steps")


@dataclass
class SweepRun:
    """One grid point: the run's definition and folder."""

    name: str
    run_dir: Path
    spec: RunSpec
    checkpoint_freq: int = 10_000
    device: str = "auto"
    keep_checkpoint: bool = True

    def trainer(self) -> TwoPhaseRun:
        """:return: the run's :class:`TwoPhaseRun`, as ``sb3-toc train`` builds it (its values are checked)"""
        return TwoPhaseRun(
            self.spec,
            self.run_dir,
            device=self.device,
            checkpoint_freq=self.checkpoint_freq,
            keep_checkpoint=self.keep_checkpoint,
        )

    def finished(self) -> bool:
        """:return: whether the run folder holds the final model"""
        return is_finished(self.run_dir)

    def status(self, finished: bool) -> str:
        """:return: ``"finished"``, ``"resume at N"`` (the steps of its checkpoint) or ``"new"`` (no run folder)"""
        return "finished" if finished else f"resume at {self.steps_done():,}" if self.run_dir.exists() else "new"

    def committed_in(self, done: Path) -> tuple[bool, str]:
        """
        Whether the run's files are committed to the results folder ``done`` (see the module docstring).

        :param done: the results folder
        :return: whether ``done/<name>`` holds this run's ``config.json``, ``metrics.csv`` and the ``evaluation.json``
            of its final model, and if not, what it lacks (``""`` when there is no such folder)
        :raises ValueError: if ``done/<name>`` holds a run of another configuration, or a damaged ``evaluation.json``
        """
        folder = done / self.name
        if not folder.is_dir():
            return False, ""
        if not (folder / CONFIG_FILE).is_file():
            return False, f"{folder} holds no {CONFIG_FILE}"
        differing = TwoPhaseRun(self.spec, folder).config_differences()  # compared as a resume compares it
        if differing:
            raise ValueError(
                f"{folder} holds a committed run of another configuration than the grid's {self.run_dir} (differing: "
                f"{differing}): --done must be the results folder of this grid's runs, or the grid file changed since "
                f"they were committed (give the sweep another name and another results folder)"
            )
        if not (folder / METRICS_FILE).is_file():
            return False, f"{folder} holds no {METRICS_FILE}"
        evaluation_file = folder / EVALUATION_FILES[True]
        model = evaluated_model(folder)
        final = f"{FINAL}/{MODEL_FILE}"
        if not model:
            return False, f"{folder} holds no {EVALUATION_FILES[True]} (the files of a part-way run)"
        if model != final:
            return False, f"{evaluation_file} evaluates {model}, not {final}: the run had not finished when committed"
        return True, f"committed in {folder}"

    def steps_done(self) -> int:
        """:return: the env steps the run folder holds (its latest checkpoint's; all of them when finished)"""
        if self.finished():
            return self.spec.total_steps
        state = self.run_dir / CHECKPOINT / STATE_FILE
        try:
            return int(read_json(state)["num_timesteps"]) if state.exists() else 0
        except (ValueError, KeyError, TypeError):
            return 0

    def steps_logged(self) -> int:
        """
        :return: the env step of the last episode in ``metrics.csv`` (written as each episode ends, so it runs
            ahead of the checkpoints; 0 without one), or :meth:`steps_done` where that is further on
        """
        return max(self.steps_done(), last_logged_step(self.run_dir / METRICS_FILE))


def last_logged_step(metrics_file: Path, tail_bytes: int = 8192) -> int:
    """:return: the ``timestep`` of the last complete row of a ``metrics.csv`` (0 if none can be read)"""
    try:
        with metrics_file.open("rb") as file:
            header = file.readline().decode(errors="replace").strip().split(",")
            file.seek(0, 2)
            size = file.tell()
            file.seek(max(size - tail_bytes, 0))
            lines = file.read().decode(errors="replace").split("\n")
    except OSError:
        return 0
    if "timestep" not in header:
        return 0
    column = header.index("timestep")
    for line in reversed(lines[1:] if size > tail_bytes else lines):  # the first piece may be a partial row
        cells = line.strip().split(",")
        if len(cells) == len(header) and cells != header:
            try:
                return int(float(cells[column]))
            except ValueError:
                return 0
    return 0


@dataclass
class Sweep:
    """
    A parsed grid file: the sweep's folder, its runs and what each asks Ray for (``memory`` in bytes, and the custom
    resources of the nodes by name).
    """

    name: str
    folder: Path
    runs: list[SweepRun]
    cpus: float = 1.0
    gpus: float = 0.0
    max_retries: int = 3
    memory: float = 0.0
    custom_resources: dict[str, float] = field(default_factory=dict)

    @property
    def total_steps(self) -> int:
        """:return: the env steps of all runs"""
        return sum(run.spec.total_steps for run in self.runs)

    @property
    def resources(self) -> dict[str, float]:
        """:return: what each run asks for, by the grid file's names (``cpus``, ``gpus``, ``memory``, custom ones)"""
        return {"cpus": self.cpus, "gpus": self.gpus, "memory": self.memory, **self.custom_resources}

    def task_options(self) -> dict[str, Any]:
        """:return: the options of ``ray.remote`` for one run: its resources and retries"""
        return {
            "num_cpus": self.cpus,
            "num_gpus": self.gpus,
            "memory": int(self.memory) or None,
            "resources": dict(self.custom_resources) or None,
            "max_retries": self.max_retries,
        }


def _check_keys(where: str, keys: Any, accepted: tuple[str, ...]) -> None:
    unknown = sorted(str(key) for key in keys if key not in accepted)
    if unknown:
        raise ValueError(f"unknown {where} key(s) {unknown}: accepted are {list(accepted)}")


def _grid_axes(grid: Any) -> list[tuple[str, list[Any]]]:
    """:return: ``(key, values)`` per axis of the grid (``set.<group.key>`` for the overrides)"""
    if not isinstance(grid, dict) or not grid:
        raise ValueError(f"grid must be a non-empty mapping of option -> list of values, got {grid!r}")
    _check_keys("grid", grid, RUN_OPTIONS)
    axes = []
    for key, values in grid.items():
        if key == "set":
            if not isinstance(values, dict) or not values:
                raise ValueError(f"grid.set must be a non-empty mapping of group.key -> list of values, got {values!r}")
            axes += [(f"set.{name}", choices) for name, choices in values.items()]
        else:
            axes.append((key, values))
    for key, values in axes:
        if not isinstance(values, list) or not values:
            raise ValueError(f"grid.{key} must be a non-empty list of values, got {values!r}")
        if len({json.dumps(value, sort_keys=True) for value in values}) != len(values):
            raise ValueError(f"grid.{key} lists a value twice: {values!r}")
    return axes


def load_sweep(source: str | Path | Mapping[str, Any]) -> Sweep:
    """
    Read and check a grid (a YAML file, a JSON one, or its mapping); every point's probe env and curiosity module are
    built, as ``sb3-toc train`` builds them before it writes anything.

    :param source: the grid file or mapping
    :return: the sweep
    :raises ValueError: naming the key, value or grid point at fault, and the grid file (with the line and column of
        a syntax error or of a key given twice)
    """
    if isinstance(source, Mapping):
        return _plan(dict(source))
    path = Path(source)
    grid_file = read_grid_file(path)
    try:
        return _plan(grid_file)
    except ValueError as error:
        raise ValueError(f"{grid_file_location(path)}: {error}") from error


def _plan(grid_file: dict[str, Any]) -> Sweep:
    """:return: the sweep a grid file's mapping defines (see :func:`load_sweep`)"""
    _check_keys("sweep", grid_file, SWEEP_OPTIONS + RUN_OPTIONS)
    name = grid_file.get("name")
    if not isinstance(name, str) or not name or any(sep in name for sep in ("/", "\\")) or name in (".", ".."):
        raise ValueError(f"name must be a folder name (no '/'), got {name!r}")
    folder = Path(grid_file.get("logdir", "runs/sweeps")) / name
    resources = run_resources(grid_file.get("resources", {}))
    cpus = resources.pop("cpus")
    max_retries = grid_file.get("max_retries", 3)
    if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
        raise ValueError(f"max_retries must be a non-negative integer, got {max_retries!r}")
    fixed_set = grid_file.get("set", {})
    if not isinstance(fixed_set, dict):
        raise ValueError(f"set must be a mapping of group.key -> value, got {fixed_set!r}")
    axes = _grid_axes(grid_file.get("grid"))
    fixed = {key: value for key, value in grid_file.items() if key in RUN_OPTIONS and key != "set"}
    clashes = sorted(key for key, _ in axes if key in fixed or (key.startswith("set.") and key[4:] in fixed_set))
    if clashes:
        raise ValueError(f"{clashes} are given both in grid and outside it: give each option once")
    naming = [key for key, values in axes if len(values) > 1 and key not in ("env", "method", "seed", "algo")]

    runs: list[SweepRun] = []
    for combination in itertools.product(*(values for _, values in axes)):
        point = dict(zip((key for key, _ in axes), combination))
        options = {**fixed, **{key: value for key, value in point.items() if not key.startswith("set.")}}
        overrides = {**fixed_set, **{key[4:]: value for key, value in point.items() if key.startswith("set.")}}
        overrides.setdefault("torch.num_threads", max(1, math.ceil(cpus)))
        label = ", ".join(f"{key}={value!r}" for key, value in point.items())
        missing = [key for key in _REQUIRED if key not in options]
        if missing:
            raise ValueError(f"grid point ({label}): {missing} must be given (at the top or under grid)")
        env = options["env"]
        method, seed, algo = options.get("method", "toc"), options.get("seed", 0), options.get("algo", "sac")
        env_module = env_module_option(
            options.get("env_module", default_env_module(env) if isinstance(env, str) else None)
        )
        try:
            spec = RunSpec(
                env=env,
                method=method,
                explore_steps=options["explore_steps"],
                total_steps=options["total_steps"],
                seed=seed,
                preset=options.get("preset", "cpu"),
                overrides=overrides,
                features=options.get("features"),
                forward_weight=options.get("forward_weight"),
                n_envs=options.get("n_envs", 1),
                env_kwargs=options.get("env_kwargs", {}),
                env_module=env_module,
                algo=algo,
                env_wrappers=options.get("env_wrappers", []),
            )
            suffix = "".join(f"__{option_suffix(key, point[key])}" for key in naming)
            run_folder = run_name(env, method, seed, algo) + suffix
            run = SweepRun(
                run_folder,
                folder / run_folder,
                spec,
                options.get("checkpoint_freq", 10_000),
                options.get("device", "auto"),
                options.get("keep_checkpoint", True),
            )
            trainer = run.trainer()
            trainer.validate()
            check_existing(run, trainer)
        except (ValueError, TypeError, FileNotFoundError, ImportError) as error:
            raise ValueError(f"grid point ({label}) would be refused by sb3-toc train: {error}") from error
        runs.append(run)
    names = [run.name for run in runs]
    if len(set(names)) != len(names):
        raise ValueError(f"grid points share a run folder name: {sorted({n for n in names if names.count(n) > 1})}")
    gpus, memory = resources.pop("gpus"), resources.pop("memory")
    return Sweep(name, folder, runs, cpus, gpus, max_retries, memory, resources)


def check_existing(run: SweepRun, trainer: TwoPhaseRun) -> None:
    """A run folder already there must hold this grid point's configuration."""
    differing = trainer.config_differences() if (run.run_dir / CONFIG_FILE).exists() else []
    if differing:
        raise ValueError(
            f"{run.run_dir} holds a run of another configuration (differing: {differing}): the grid file changed "
            f"since that run started (give the sweep another name, or remove the folder)"
        )
