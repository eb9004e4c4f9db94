"""
Aggregate statistics of many runs: ``sb3-toc report DIR...`` and :func:`report`.

A run's score for a metric is the mean of the metric over the episodes of one phase (``explore`` or ``adapt``)
in its ``metrics.csv``. Runs are grouped by env, method and every other setting of ``config.json`` that differs
between the runs reported (an ablation value such as ``forward_weight``; not the seed). Per group and metric:
the mean, the median and the interquartile mean (IQM: the mean of the middle 50% of the scores, Agarwal et al.
2021) over the seeds, each with a 95% bootstrap confidence interval, and the probability of improvement over
SAC of the same env and settings (the probability that a random run of the method scores better than a random
SAC run, ties counting half; "better" is lower for ``episode_steps`` and ``steps_to_success``). The intervals are
percentile bootstraps over the seeds (``reps`` resamples; rliable's stratified bootstrap reduces to it for one
task, and rliable itself is not used: its ``arch`` dependency fails to import with current pandas), computed with
SciPy. A run without a finite score for a metric (``steps_to_success`` when no episode succeeded) is left out of
that metric; ``n`` says how many runs count.

Only finished runs count (:func:`~sb3_toc.lab.run_reader.read_runs`): a whole ``final/model.zip``, or in the copy of a
run's small files in ``results/`` the ``evaluation.json`` of its final model or rows that reach its total steps
(:func:`~sb3_toc.lab.run_reader.part_way_reason`), the runs a sweep's own summary counts. A part-way run, and a run
not started, is left out with a warning naming its folder and why; ``include_unfinished=True``
(``--include-unfinished``) counts the part-way runs as seeds, and the table then says how many of each group's runs
are part-way (a ``part_way`` column in ``summary.csv``, the method marked in ``summary.md``). A metric cell that is
not a finite number (``inf``, text) is an error naming its file, line and column; ``nan`` or an empty cell is an
episode without that value.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_toc.lab.episode_metrics import METRIC_NAMES
from sb3_toc.lab.plotting import plot_runs, present_metrics
from sb3_toc.lab.run_folder import CONFIG_FILE
from sb3_toc.lab.run_reader import LeftOutRunWarning, Run, read_runs
from sb3_toc.lab.stats import (  # noqa: F401  (interquartile_mean and wilson_interval: names this module gave before stats)
    STATISTICS,
    estimates,
    interquartile_mean,
    probability_of_improvement,
    wilson_interval,
)

#: The metrics reported by default (those of the paper and the returns).
REPORT_METRICS: tuple[str, ...] = (
    "success",
    "episode_steps",
    "steps_to_success",
    "touch_interaction",
    "object_touch_interaction",
    "touch_contacts",
    "object_movement",
    "object_displacement_mm",
    "task_return",
)
#: Metrics for which lower is better (the probability of improvement compares the other way).
LOWER_IS_BETTER = frozenset({"episode_steps", "steps_to_success"})
#: The settings of ``config.json`` that are not ablation values.
_NOT_SETTINGS = frozenset({"env", "method", "seed", "resolved"})
#: The statistics of each metric, in column order.
SUMMARY_CSV = "summary.csv"
SUMMARY_MD = "summary.md"


def run_score(run: Run, phase: str, metric: str) -> float:
    """:return: the mean of ``metric`` over the phase's episodes with a finite value (NaN if none)"""
    values = run.phases.get(phase, {}).get(metric, np.array([]))
    finite = values[np.isfinite(values)]
    return float(np.mean(finite)) if len(finite) else math.nan


def late_window(timesteps: np.ndarray, start: int, end: int) -> np.ndarray:
    """
    :param timesteps: the env step each episode ended at (a phase's ``"timestep"``)
    :param start: the step the steps counted start after (0; ``explore_steps`` for the downstream phase)
    :param end: the last step (``total_steps``; ``explore_steps`` for the exploration phase)
    :return: per episode, whether it ended in the last quarter of the steps ``start`` to ``end``: after step
        ``end - (end - start) // 4``
    """
    return np.asarray(timesteps) > end - (end - start) // 4


def find_runs(paths: Sequence[str | Path]) -> list[Path]:
    """
    :param paths: run folders, or folders holding run folders (a sweep folder)
    :return: the run folders (those with a ``config.json``), in order
    :raises ValueError: if a path holds no run folder
    """
    runs: list[Path] = []
    for path in map(Path, paths):
        if (path / CONFIG_FILE).is_file():
            runs.append(path)
            continue
        found = sorted(child for child in path.iterdir() if (child / CONFIG_FILE).is_file()) if path.is_dir() else []
        if not found:
            raise ValueError(f"{path} is neither a run folder (no {CONFIG_FILE}) nor a folder of run folders")
        runs.extend(found)
    return runs


def kept_rows(
    path: str | Path, keys: Collection[tuple[str, ...]], key: Sequence[str], keep: bool, columns: Sequence[str]
) -> list[dict[str, str]]:
    """
    The rows a results CSV keeps when it is written again from some runs (a grid's table, made again as its runs
    finish, when the run folders of the earlier runs may be gone): those of the other runs, only when asked.

    :param path: the CSV file (it need not exist)
    :param keys: the ``key`` values of the rows written now (strings), whose old rows are replaced
    :param key: the columns that name a run's rows (e.g. ``("run", "model")``)
    :param keep: keep the file's rows whose key is not in ``keys``; ``False``: refuse if there are any
    :param columns: the columns of the rows written now, which the file must have
    :return: the file's rows of the other runs, as it has them (strings), in its order
    :raises ValueError: if the file has other columns; if it holds rows of other runs and ``keep`` is false, naming
        them
    """
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as file:
        reader = csv.DictReader(file)
        old = list(reader)
        found = list(reader.fieldnames or [])
    if found != list(columns):
        raise ValueError(f"{path} has the columns {found}, the new rows {list(columns)}: write another file")
    others = [row for row in old if tuple(row[name] for name in key) not in keys]
    if others and not keep:
        lost = sorted({tuple(row[name] for name in key) for row in others})
        raise ValueError(
            f"{path} holds rows of {len(lost)} run(s) not read this time ({', '.join('/'.join(k) for k in lost)}): "
            "keep them beside the new rows with --merge, or remove the file to write only the new ones"
        )
    return others


def _flat_settings(config: dict[str, Any]) -> dict[str, str]:
    """:return: every setting but env, method and seed, as ``name -> JSON text`` (overrides one by one)"""
    settings = {}
    for key, value in config.items():
        if key in _NOT_SETTINGS:
            continue
        if key == "overrides" and isinstance(value, dict):
            settings.update({f"set.{name}": json.dumps(item, sort_keys=True) for name, item in value.items()})
        else:
            settings[key] = json.dumps(value, sort_keys=True)
    return settings


def ablation_labels(runs: Sequence[Run]) -> list[str]:
    """
    :return: per run, the settings that differ between runs of the same env and method (``"forward_weight=0.2"``,
        several joined by ``", "``; ``""`` when none does)
    """
    settings = [_flat_settings(run.config) for run in runs]
    varying: set[str] = set()
    by_group: dict[tuple[str, str], list[dict[str, str]]] = {}
    for run, values in zip(runs, settings):
        by_group.setdefault((run.env, run.method), []).append(values)
    for members in by_group.values():
        for key in {key for values in members for key in values}:
            if len({values.get(key) for values in members}) > 1:
                varying.add(key)
    return [", ".join(f"{key}={values[key]}" for key in sorted(varying) if key in values) for values in settings]


def summarize(
    runs: Sequence[Run],
    metrics: Sequence[str] = REPORT_METRICS,
    reps: int = 2000,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """
    :param runs: the runs
    :param metrics: names of :data:`~sb3_toc.lab.METRIC_NAMES`
    :param reps: bootstrap resamples
    :param seed: seed of the bootstrap
    :return: one row per (phase, env, method, ablation) and metric: ``n``, ``seeds``, ``part_way`` (how many of
        the group's runs are part-way: only when some run is, :attr:`~sb3_toc.lab.run_reader.Run.part_way`), each
        statistic with its ``_low`` / ``_high`` bounds, and ``p_improvement_over_sac`` (NaN for SAC itself or without
        SAC runs)
    """
    unknown = sorted(set(metrics) - set(METRIC_NAMES))
    if unknown:
        raise ValueError(f"unknown metrics {unknown}; accepted: {list(METRIC_NAMES)}")
    labels = ablation_labels(runs)
    any_part_way = any(run.part_way for run in runs)
    groups: dict[tuple[str, str, str, str], list[Run]] = {}
    for run, label in zip(runs, labels):
        for phase in run.phases:
            groups.setdefault((phase, run.env, run.method, label), []).append(run)
    phases = list(dict.fromkeys(key[0] for key in groups))
    order = sorted(groups, key=lambda key: (phases.index(key[0]), key[1], key[2] != "sac", key[2], key[3]))
    table = []
    for phase, env, method, label in order:
        members = groups[(phase, env, method, label)]
        seeds = sorted(run.seed for run in members)
        if len(seeds) != len(set(seeds)):
            raise ValueError(f"{env} {method} {label or ''}: runs with the same seed ({seeds}); report each once")
        sac = groups.get((phase, env, "sac", _sac_label(label, groups, phase, env)))
        for metric in metrics:
            scores = np.array([run_score(run, phase, metric) for run in members])
            scores = scores[np.isfinite(scores)]
            row: dict[str, Any] = {
                "phase": phase,
                "env": env,
                "method": method,
                "ablation": label,
                "metric": metric,
                "n": len(scores),
                "seeds": " ".join(map(str, seeds)),
            }
            if any_part_way:
                row["part_way"] = sum(bool(run.part_way) for run in members)
            found = estimates(scores, reps, seed) if len(scores) else {}
            for name in STATISTICS:
                point, low, high = found.get(name, (math.nan, math.nan, math.nan))
                row.update({name: point, f"{name}_low": low, f"{name}_high": high})
            row["p_improvement_over_sac"] = math.nan
            if sac is not None and method != "sac" and len(scores):
                baseline = np.array([run_score(run, phase, metric) for run in sac])
                baseline = baseline[np.isfinite(baseline)]
                if len(baseline):
                    better, worse = (baseline, scores) if metric in LOWER_IS_BETTER else (scores, baseline)
                    row["p_improvement_over_sac"] = probability_of_improvement(better, worse)
            table.append(row)
    return table


def _sac_label(label: str, groups: dict[tuple[str, str, str, str], list[Run]], phase: str, env: str) -> str:
    """:return: the ablation label of the SAC group to compare with: the same label, else SAC's only one"""
    sac_labels = [key[3] for key in groups if key[:3] == (phase, env, "sac")]
    if label in sac_labels:
        return label
    return sac_labels[0] if len(sac_labels) == 1 else label


def _cell(row: dict[str, Any], name: str) -> str:
    point = row[name]
    if not math.isfinite(point):
        return "-"
    low, high = row[f"{name}_low"], row[f"{name}_high"]
    if not (math.isfinite(low) and math.isfinite(high)):
        return f"{point:.4g} (one run: no interval)"
    return f"{point:.4g} [{low:.4g}, {high:.4g}]"


#: Fewer runs than this in a group get a warning: 3 is the least the project reports.
FEW_RUNS = 3


def few_run_groups(table: list[dict[str, Any]]) -> list[str]:
    """:return: ``phase/env/method[/ablation] (n=k)`` of every group with fewer than :data:`FEW_RUNS` runs"""
    groups = {}
    for row in table:
        name = "/".join(part for part in (row["phase"], row["env"], row["method"], row["ablation"]) if part)
        groups[name] = max(groups.get(name, 0), int(row["n"]))
    return [f"{name} (n={n})" for name, n in groups.items() if n < FEW_RUNS]


def write_summary(table: list[dict[str, Any]], out_dir: str | Path) -> tuple[Path, Path]:
    """
    :param table: :func:`summarize`'s rows
    :param out_dir: the folder to write ``summary.csv`` and ``summary.md`` into
    :return: the two files
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / SUMMARY_CSV, out_dir / SUMMARY_MD
    columns = list(table[0]) if table else ["phase", "env", "method", "ablation", "metric", "n", "seeds"]
    with csv_path.open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=columns)
        writer.writeheader()
        writer.writerows(table)
    lines = [
        "Per phase, env, method and ablation: each metric's mean, median and IQM over seeds of the runs' means over",
        "their episodes, with 95% bootstrap confidence intervals, and the probability of improvement over SAC.",
        "",
    ]
    few = few_run_groups(table)
    if few:
        lines += [
            f"**Too few runs to read as statistics**: {', '.join(few)} (n < {FEW_RUNS}). One run has no interval,",
            "and a P(better than SAC) between single runs is one comparison (0, 0.5 or 1), not a probability.",
            "",
        ]
    if any(row.get("part_way") for row in table):
        lines += [
            "**Part-way runs counted** (include_unfinished): a method marked *(k of n part-way)* counts k runs that",
            "had not finished (no final model, or episodes that end before the run's total steps) as seeds.",
            "",
        ]
    for phase in dict.fromkeys(row["phase"] for row in table):
        lines += [
            f"## {phase}",
            "",
            "| env | method | ablation | metric | n | mean | median | IQM | P(better than SAC) |",
        ]
        lines.append("| --- | --- | --- | --- | ---: | --- | --- | --- | ---: |")
        for row in (row for row in table if row["phase"] == phase):
            p = row["p_improvement_over_sac"]
            method = row["method"]
            if row.get("part_way"):
                method += f" *({row['part_way']} of {len(row['seeds'].split())} part-way)*"
            cells = [row["env"], method, row["ablation"] or "-", row["metric"], str(row["n"])]
            cells += [_cell(row, name) for name in STATISTICS] + ["-" if not math.isfinite(p) else f"{p:.2f}"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    md_path.write_text("\n".join(lines))
    return csv_path, md_path


def report(
    paths: Sequence[str | Path],
    out_dir: str | Path | None = None,
    metrics: Sequence[str] = REPORT_METRICS,
    reps: int = 2000,
    seed: int = 0,
    include_unfinished: bool = False,
) -> tuple[Path, Path]:
    """
    Write ``summary.csv`` and ``summary.md`` for the finished runs under ``paths`` (see the module docstring).

    :param paths: run folders or folders of run folders
    :param out_dir: where to write (default: the first path, e.g. the sweep folder)
    :param metrics: the metrics to report
    :param reps: bootstrap resamples
    :param seed: seed of the bootstrap
    :param include_unfinished: count the part-way runs too, marked as such in the table
    :return: the two files
    :raises ValueError: if no run is left to count (naming the folders left out and why)
    """
    runs = read_runs(find_runs(paths), include_unfinished)  # warns of each folder left out
    table = summarize(runs, metrics, reps, seed)
    few = few_run_groups(table)
    if few:
        warnings.warn(
            f"too few runs for intervals and P(better than SAC) to mean much: {', '.join(few)}; run at least "
            f"{FEW_RUNS} seeds per group",
            stacklevel=2,
        )
    return write_summary(table, out_dir if out_dir is not None else paths[0])


#: The figure :func:`report_figure` writes beside ``summary.md``.
FIGURE_FILE = "learning_curves.png"


def report_figure(
    paths: Sequence[str | Path],
    out_dir: str | Path | None = None,
    metrics: Sequence[str] = REPORT_METRICS,
    include_unfinished: bool = False,
) -> Path:
    """
    Draw the learning curves of the reported metrics (those some episode has), one line per method with the 95%
    percentile-bootstrap interval of the mean across seeds as its band (:func:`~sb3_toc.lab.plotting.plot_runs`),
    into ``learning_curves.png``. A method with one seed gets no band, and the label says how many seeds each has.
    The runs drawn are those :func:`report` counts.

    :param paths: run folders or folders of run folders
    :param out_dir: where to write (default: the first path)
    :param metrics: the metrics to draw
    :param include_unfinished: draw the part-way runs too, the legend saying how many a line has
    :return: the PNG
    :raises ImportError: without matplotlib
    """
    runs = find_runs(paths)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LeftOutRunWarning)  # plot_runs names them, reading the same folders
        present = present_metrics(runs, include_unfinished=include_unfinished)
    chosen = [metric for metric in metrics if metric in present] or ["all"]
    out = Path(out_dir if out_dir is not None else paths[0]) / FIGURE_FILE
    return plot_runs(runs, out, chosen, band="bootstrap", include_unfinished=include_unfinished)
