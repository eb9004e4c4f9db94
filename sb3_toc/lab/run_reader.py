"""
Run folders, read for the plots and the reports: :func:`load_run` reads one folder's ``config.json`` and
``metrics.csv`` into a :class:`Run`; :func:`read_runs` reads many and leaves out, with a :class:`LeftOutRunWarning`
naming it and why (:func:`part_way_reason`), each folder that does not hold a finished run.

A run folder holds ``config.json`` (a JSON object with at least ``"method"`` (str), ``"seed"`` (int) and ``"env"``
(str)) and ``metrics.csv`` (one row per episode, columns :data:`~sb3_toc.lab.CSV_COLUMNS`, rows of several phases
allowed). A cell of a metric holds a finite number, or ``nan`` or nothing for an episode without that value (what
:class:`~sb3_toc.lab.MetricsCallback` writes); any other cell (``inf``, text) is an error naming its file, line and
column. A last line without its line end is a row cut short by a kill, dropped with a warning.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_toc.lab.episode_metrics import METRIC_NAMES
from sb3_toc.lab.run_folder import (
    CHECKPOINT,
    CONFIG_FILE,
    EVALUATION_FILES,
    FINAL,
    METRICS_FILE,
    MODEL_FILE,
    OLD_SUFFIX,
    PARTIAL_SUFFIX,
    RUN_FILES,
    evaluated_model,
    is_finished,
)
from sb3_toc.lab.spec import method_label, with_added_fields

_CONFIG_TYPES: dict[str, type] = {"method": str, "seed": int, "env": str}
#: The evaluation of a run's final model, which ``results/collect_runs.py`` copies with its small files: the mark of
#: a finished run in a folder without the model.
EVALUATION_FILE = EVALUATION_FILES[True]
#: What a folder that a run trains in holds besides its small files (never copied into ``results/``).
TRAINING_FILES = (
    *(name for name in RUN_FILES if name != METRICS_FILE),
    CHECKPOINT + PARTIAL_SUFFIX,
    CHECKPOINT + OLD_SUFFIX,
)


class LeftOutRunWarning(UserWarning):
    """A run folder that a report or a plot leaves out (:func:`read_runs`), named with the reason."""


@dataclass
class Run:
    """
    One run folder, read.

    :param path: the folder
    :param method: ``config["method"]``
    :param seed: ``config["seed"]``
    :param env: ``config["env"]``
    :param phases: per phase, in order of first appearance in the CSV: ``"timestep"`` and each
        metric of :data:`~sb3_toc.lab.METRIC_NAMES` as float arrays over the phase's episodes
        (NaN where the CSV has no value)
    :param config: the whole ``config.json`` (the run's other settings, e.g. for ablation labels)
    :param part_way: why the run is part-way (:func:`part_way_reason`); ``""`` for a finished run
    """

    path: Path
    method: str
    seed: int
    env: str
    phases: dict[str, dict[str, np.ndarray]]
    config: dict[str, Any] = field(default_factory=dict)
    part_way: str = ""


def _float(text: str | None) -> float:
    """:return: the number of a cell; NaN for none (no column, an empty cell or ``nan``)"""
    return math.nan if text is None or text == "" else float(text)


def _check_number(path: Path, line: int, column: str, text: str) -> None:
    """
    :raises ValueError: naming the file, line, column and cell, for a cell that is not a number, is infinite, or
        (``timestep``) has no value
    """
    try:
        value = _float(text)
    except ValueError:
        raise ValueError(f"{path} line {line}: {column}={text!r} is not a number") from None
    if math.isinf(value) or (column == "timestep" and math.isnan(value)):
        what = "the env step the episode ended at" if column == "timestep" else "a finite number, or nan for none"
        raise ValueError(
            f"{path} line {line}: {column}={text!r} is not {what}: restore the file from the run (MetricsCallback "
            f"writes no other value)"
        )


def _read_metrics(path: Path) -> dict[str, list[dict[str, str]]]:
    """
    :return: the rows of a ``metrics.csv`` per phase, as ``{column: text}``; a last line without its line end (a
        run killed while writing it: every row written whole ends with one) is dropped with a warning, wherever in
        the row the cut fell (a resume drops it too)
    :raises ValueError: naming the file and the line, for a file that is not text, a row with another number of
        cells than the header, or a metric cell that is neither a finite number nor empty or ``nan``
        (:func:`_check_number`)
    """
    try:
        text = path.read_text()
    except UnicodeDecodeError as error:
        raise ValueError(f"{path} is not a text CSV file ({error}): restore it from the run") from error
    lines = text.splitlines()
    reader = csv.reader(lines)
    header = next(reader, None)
    missing = [column for column in ("phase", "timestep") if column not in (header or [])]
    if header is None or missing:
        raise ValueError(f"{path} lacks the columns {missing or ['phase', 'timestep']}: write it with MetricsCallback")
    numeric = {"timestep", *METRIC_NAMES}
    whole = len(lines) if text.endswith("\n") else len(lines) - 1  # the lines written to their end
    rows: dict[str, list[dict[str, str]]] = {}
    for cells in reader:
        line = reader.line_num
        if line > whole:
            warnings.warn(
                f"{path}: dropped its last line {line}, cut short (no line end: a run killed while writing it)",
                stacklevel=3,
            )
            break
        if len(cells) != len(header):
            raise ValueError(
                f"{path} line {line} has {len(cells)} cells where the header has {len(header)} (cut short or "
                f"garbled): restore the file, or resume the run to rewind it"
            )
        row = dict(zip(header, cells))
        for column in (name for name in header if name in numeric):
            _check_number(path, line, column, row[column])
        rows.setdefault(row["phase"], []).append(row)
    return rows


def load_run(run_dir: str | Path) -> Run:
    """
    Read a run folder.

    :param run_dir: a folder holding ``config.json`` and ``metrics.csv``
    :return: the run, with :attr:`Run.part_way` saying whether it is finished
    :raises FileNotFoundError: if a file is missing
    :raises ValueError: if ``config.json`` lacks a setting, ``metrics.csv`` lacks a column or holds a bad cell, or
        ``evaluation.json`` cannot be read
    """
    path = Path(run_dir)
    for name in (CONFIG_FILE, METRICS_FILE):
        if not (path / name).is_file():
            raise FileNotFoundError(
                f"run folder {path} has no {name}: a run folder holds {CONFIG_FILE} and {METRICS_FILE} "
                f"(written by MetricsCallback)"
            )
    try:
        config = json.loads((path / CONFIG_FILE).read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path / CONFIG_FILE} is not readable JSON ({error}): restore it from the run") from error
    if not isinstance(config, dict):
        raise ValueError(f"{path / CONFIG_FILE} must hold a JSON object, got {type(config).__name__}")
    for key, kind in _CONFIG_TYPES.items():
        value = config.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise ValueError(
                f"{path / CONFIG_FILE} needs {key!r} as a {kind.__name__}, got {value!r}; "
                f"required settings: {list(_CONFIG_TYPES)}"
            )
    rows = _read_metrics(path / METRICS_FILE)
    phases = {
        phase: {
            column: np.array([_float(row.get(column)) for row in phase_rows]) for column in ("timestep", *METRIC_NAMES)
        }
        for phase, phase_rows in rows.items()
    }
    reason = part_way_reason(path, config, phases)
    if "resolved" in config:  # a run of sb3-toc train: the fields added since it was written, at their value then
        config = with_added_fields(config)
    # Reported under its folder's method: prefixed by an algorithm other than SAC ("ppo-rnd").
    algo = config.get("algo", "sac")
    method = method_label(config["method"], algo) if isinstance(algo, str) else config["method"]
    return Run(path, method, config["seed"], config["env"], phases, config, reason)


def part_way_reason(run_dir: Path, config: dict[str, Any], phases: dict[str, dict[str, np.ndarray]]) -> str:
    """
    Whether a run folder holds a finished run, as a sweep tells it, also for the copy of a run's small files in
    ``results/`` (``config.json``, ``metrics.csv``, ...: never a model nor a checkpoint). Finished is:

    - a whole ``final/model.zip`` (:func:`~sb3_toc.lab.is_finished`: what a sweep skips as finished);
    - else, in a folder without the files of training (:data:`TRAINING_FILES`: a copy), an ``evaluation.json`` of
      ``final/model.zip`` (what ``sb3-toc sweep --done`` counts as a committed run);
    - else, in such a copy without ``evaluation.json`` (committed before ``results/collect_runs.py`` copied it), rows
      that reach the run's ``total_steps``: its last episode ended at most ``n_envs`` times its longest episode
      before them. Only the episodes under way when training stopped are missing, as from every finished run.

    :param run_dir: the run folder
    :param config: its ``config.json``
    :param phases: its episodes (:attr:`Run.phases`)
    :return: ``""`` for a finished run, else why it is part-way
    :raises ValueError: if ``evaluation.json`` cannot be read
    """
    if is_finished(run_dir):
        return ""
    final = f"{FINAL}/{MODEL_FILE}"
    if (run_dir / final).exists():
        return f"its {final} is not a whole zip archive (cut short or garbled): a part-way run"
    training = [name for name in TRAINING_FILES if (run_dir / name).exists()]
    if training:
        return f"no {final} beside its {', '.join(training)}: a part-way run"
    if (run_dir / EVALUATION_FILE).is_file():
        model = evaluated_model(run_dir)
        if model == final:
            return ""
        return f"its {EVALUATION_FILE} evaluates {model}, not {final}: the run had not finished when evaluated"
    total, n_envs = config.get("total_steps"), config.get("n_envs", 1)
    if not all(isinstance(value, int) and not isinstance(value, bool) for value in (total, n_envs)):
        return f"no {final}, no {EVALUATION_FILE} and no total_steps in {CONFIG_FILE}: cannot tell that it finished"
    timesteps = np.concatenate([np.array([]), *(columns["timestep"] for columns in phases.values())])
    lengths = np.concatenate([np.array([]), *(columns["episode_steps"] for columns in phases.values())])
    last = int(np.max(timesteps, initial=0))
    longest = float(np.max(lengths[np.isfinite(lengths)], initial=0))
    if total - last <= n_envs * longest:
        return ""
    return f"no {final} nor {EVALUATION_FILE}, and its episodes end at step {last:,} of {total:,}: a part-way run"


def read_runs(run_dirs: Sequence[str | Path], include_unfinished: bool = False) -> list[Run]:
    """
    The runs a report or a plot counts: the finished ones (:func:`part_way_reason`). Every folder left out is named
    in a :class:`LeftOutRunWarning` with the reason: a part-way run, and a run not started (no ``metrics.csv``:
    nothing to count).

    :param run_dirs: run folders
    :param include_unfinished: count the part-way runs too (their :attr:`Run.part_way` says why they are)
    :return: the runs counted, in order
    :raises ValueError: if every folder is left out, naming them
    """
    runs, left_out = [], []
    for run_dir in map(Path, run_dirs):
        if (run_dir / CONFIG_FILE).is_file() and not (run_dir / METRICS_FILE).is_file():
            left_out.append(f"{run_dir} (no {METRICS_FILE}: a run not started)")
            continue
        run = load_run(run_dir)
        if run.part_way and not include_unfinished:
            left_out.append(f"{run_dir} ({run.part_way})")
        else:
            runs.append(run)
    flag = "include_unfinished=True (--include-unfinished) counts the part-way runs, marked as such"
    if not runs:
        raise ValueError(f"no finished run to count, every folder was left out: {'; '.join(left_out)}. {flag}")
    for each in left_out:
        warnings.warn(f"left out {each}; {flag}", LeftOutRunWarning, stacklevel=2)
    return runs


def load_distinct_runs(
    run_dirs: Sequence[str | Path], phase: str | None, include_unfinished: bool = False
) -> tuple[list[Run], list[str]]:
    """:return: the runs (:func:`read_runs`), checked to be distinct, and the phases to report (``[phase]`` or all)"""
    if isinstance(run_dirs, (str, Path)) or len(run_dirs) == 0:
        raise ValueError(f"run_dirs must be a non-empty list of run folders, got {run_dirs!r}")
    runs = read_runs(run_dirs, include_unfinished)
    seen: dict[tuple[str, str, int], Path] = {}
    for run in runs:
        key = (run.env, run.method, run.seed)
        if key in seen:
            raise ValueError(
                f"{seen[key]} and {run.path} are both env {run.env!r}, method {run.method!r}, seed {run.seed}"
            )
        seen[key] = run.path
    phases = list(dict.fromkeys(name for run in runs for name in run.phases))
    if phase is not None and phase not in phases:
        raise ValueError(f"no run has episodes of phase {phase!r}; phases found: {phases}")
    if not phases:
        raise ValueError(f"the metrics.csv files of {[str(run.path) for run in runs]} hold no episode")
    return runs, phases if phase is None else [phase]
