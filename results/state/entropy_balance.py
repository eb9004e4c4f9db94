"""
How large SAC's entropy bonus was against the reward it trained on, per run and 5k-step window of the exploration
phase, from each run's TensorBoard logs (issue 15; results/archive/downstream/README.md, "The entropy term outweighed
every reward").

    python results/state/entropy_balance.py runs/downstream/opening runs/downstream/pushing \
        --out results/archive/downstream/entropy_balance.csv

SB3's SAC logs the entropy coefficient ``train/ent_coef`` (alpha) and, while alpha is learned, its loss
``train/ent_coef_loss = -log(alpha) * (log_pi + target_entropy)`` averaged over the minibatch, with
``target_entropy = -dim(action)``. So the minibatch's mean log-probability of the policy's own actions is
``log_pi = -ent_coef_loss / log(alpha) - target_entropy`` (undefined where alpha is 1, at the first update; runs
made since ``SharedEncoderSAC`` logs ``train/entropy`` give ``log_pi = -train/entropy`` directly). The
soft value of a step then carries the entropy bonus ``-alpha * log_pi`` beside the reward times
``sac.reward_scale``; the intrinsic reward's mean and std are ``curiosity/intrinsic_reward_mean`` and ``_std``
(the normalised reward the wrapper hands to SAC). ``log_pi_uniform = -dim(action) * log 2`` is the log-density of
uniform random actions in the ``[-1, 1]`` box: the largest entropy a policy can have there.

Per window the first table gives the means of alpha, log_pi, the entropy bonus, the scaled intrinsic reward's mean
and std (``reward_scale`` times the logged ones; empty for SAC, which trains on the sparse task reward), the scaled
task reward of one success (``reward_scale * 25``, MiniTouch's success reward), and ``q_policy``, the critic's mean
score of the policy's own actions, ``min(Q1, Q2)``: SB3's actor loss is ``alpha * log_pi - min(Q1, Q2)`` averaged
over the minibatch, so ``q_policy = alpha * log_pi - train/actor_loss`` at each logged step. By default only the
exploration phase; ``--phase all`` adds the downstream phase's windows, for runs that log ``train/entropy`` (the
downstream phase may fix alpha, ``adapt.ent_coef``, and then logs no loss to read ``log_pi`` from). The second table
averages each folder's task and method's runs per window (runs of one method whose names differ after the seed,
a grid's settings such as ``forward_weight=0.0``, apart). ``--out`` writes the first table as CSV and both, as
printed, to the same path with ``.md``; an ``--out`` file that already holds rows of other runs or phases (a grid's
earlier runs, whose logs may be gone) is refused, naming them, unless ``--merge`` keeps those rows (as the CSV has
them, to 3 significant digits) in both tables, beside the rows read this time. Branches (``sb3-toc branch``) copy
their source's exploration logs: for the exploration give the sources' folders, not the branches' (a branch's
downstream windows are its own).

Only finished runs are read, unless ``--part-way``: then a run still training (a grid's live run folder) is read
too, up to the last step its logs reach; its last window ends there (``window_end``), and its windows beyond are
left out. A part-way run's rows describe the run so far, as ``state_progress.py``'s do.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import warnings
from pathlib import Path

import numpy as np

from minitouch_envs.tasks.base import SUCCESS_REWARD
from sb3_toc.lab import is_finished, load_run_spec
from sb3_toc.lab.report import find_runs, kept_rows
from sb3_toc.lab.run_folder import CONFIG_FILE, read_json

WINDOW = 5_000
COLUMNS = (
    "folder",
    "run",
    "phase",
    "window_start",
    "window_end",
    "alpha",
    "log_pi",
    "log_pi_uniform",
    "entropy_bonus",
    "intrinsic_mean",
    "intrinsic_std",
    "success_reward",
    "q_policy",
)


def scalars(tb_dir: Path) -> dict[str, dict[int, float]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    logging.getLogger("tensorboard").setLevel(logging.ERROR)  # the resume's purge notices
    events = EventAccumulator(str(tb_dir), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: {event.step: event.value for event in events.Scalars(tag)} for tag in events.Tags()["scalars"]}


def window_mean(series: dict[int, float], start: int, end: int) -> float:
    values = [value for step, value in series.items() if start < step <= end and math.isfinite(value)]
    return float(np.mean(values)) if values else math.nan


def run_rows(run_dir: Path, phase: str = "explore", part_way: bool = False) -> list[dict[str, object]]:
    """
    :return: the run's rows per window of its exploration (``phase="all"``: and of its downstream phase);
        ``part_way``: only the windows its logs reach, the last one ending at its last logged step
    """
    config = read_json(run_dir / CONFIG_FILE)
    explore_steps, total_steps = int(config["explore_steps"]), int(config["total_steps"])
    reward_scale = float(config["resolved"]["sac"]["reward_scale"])
    env = load_run_spec(run_dir).make_env()
    action_dim = int(np.prod(env.action_space.shape))  # 4, and 5 where the task controls the yaw (Opening)
    env.close()
    logged = scalars(run_dir / "tb")
    alpha, loss = logged.get("train/ent_coef", {}), logged.get("train/ent_coef_loss", {})
    if "train/entropy" in logged:  # logged directly by runs made since SharedEncoderSAC logs it
        log_pi = {step: -value for step, value in logged["train/entropy"].items()}
        end_steps = total_steps if phase == "all" else explore_steps
    else:
        log_pi = {
            step: -loss[step] / math.log(alpha[step]) + action_dim
            for step in loss
            if step in alpha and step <= explore_steps and abs(math.log(alpha[step])) > 1e-4
        }
        end_steps = explore_steps
    bonus = {step: -alpha[step] * value for step, value in log_pi.items() if step in alpha}
    actor_loss = logged.get("train/actor_loss", {})
    q_policy = {
        step: alpha[step] * value - actor_loss[step]
        for step, value in log_pi.items()
        if step in alpha and step in actor_loss
    }
    if part_way:
        end_steps = min(end_steps, max(alpha, default=0))
    rows = []
    for start in range(0, end_steps, WINDOW):
        end = min(start + WINDOW, explore_steps if start < explore_steps else end_steps, end_steps)
        mean_alpha, mean_log_pi = window_mean(alpha, start, end), window_mean(log_pi, start, end)
        intrinsic_mean = window_mean(logged.get("curiosity/intrinsic_reward_mean", {}), start, end)
        intrinsic_std = window_mean(logged.get("curiosity/intrinsic_reward_std", {}), start, end)
        rows.append(
            {
                "folder": run_dir.parent.name,
                "run": run_dir.name,
                "phase": "explore" if start < explore_steps else "adapt",
                "window_start": start,
                "window_end": end,
                "alpha": mean_alpha,
                "log_pi": mean_log_pi,
                "log_pi_uniform": -action_dim * math.log(2.0),
                "entropy_bonus": window_mean(bonus, start, end),
                "intrinsic_mean": reward_scale * intrinsic_mean,
                "intrinsic_std": reward_scale * intrinsic_std,
                "success_reward": reward_scale * SUCCESS_REWARD,
                "q_policy": window_mean(q_policy, start, end),
            }
        )
    return rows


def read_back(row: dict[str, str]) -> dict[str, object]:
    """:return: a row of an ``--out`` CSV with its numbers as numbers (an empty cell: NaN)"""
    values: dict[str, object] = {key: row[key] for key in COLUMNS[:3]}
    values.update({key: int(row[key]) for key in ("window_start", "window_end")})
    values.update({key: float(row[key]) if row[key] else math.nan for key in COLUMNS[5:]})
    return values


def fmt(value: object) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.3g}"
    return str(value)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="folders of run folders (each with config.json, tb/)")
    parser.add_argument("--out", type=Path, default=None, help="CSV file to write (and its tables beside it, .md)")
    parser.add_argument(
        "--phase", choices=("explore", "all"), default="explore", help="all: the downstream phase's windows too"
    )
    parser.add_argument(
        "--part-way", action="store_true", help="also runs still training, up to the last step their logs reach"
    )
    parser.add_argument(
        "--merge", action="store_true", help="keep the rows --out holds of other runs and phases, in both tables"
    )
    arguments = parser.parse_args(argv)
    if arguments.merge and arguments.out is None:
        parser.error("--merge keeps the rows of an --out file: give --out")
    rows = []
    for run_dir in find_runs(arguments.folders):
        if (arguments.part_way or is_finished(run_dir)) and (run_dir / "tb").is_dir():
            rows.extend(run_rows(run_dir, arguments.phase, arguments.part_way))
    if not rows:
        which = "run" if arguments.part_way else "finished run (--part-way: runs still training too)"
        raise SystemExit(f"no {which} with TensorBoard logs under {[str(f) for f in arguments.folders]}")
    if arguments.out:
        key = ("folder", "run", "phase")
        keys = {tuple(str(row[name]) for name in key) for row in rows}
        try:
            kept = kept_rows(arguments.out, keys, key=key, keep=arguments.merge, columns=COLUMNS)
        except ValueError as error:
            raise SystemExit(f"nothing written: {error}") from None
        rows = [*map(read_back, kept), *rows]
        with arguments.out.open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows({key: fmt(value) for key, value in row.items()} for row in rows)
    text = table(COLUMNS, [[row[key] for key in COLUMNS] for row in rows])
    text += "\n" + table(("folder: task and method", "runs", *SUMMARY), summary(rows))
    print(text, end="")
    if arguments.out:
        arguments.out.with_suffix(".md").write_text(text)


#: The columns of the summary (means over a task and method's runs, per window).
SUMMARY = (
    "window_end",
    "alpha",
    "log_pi",
    "log_pi_uniform",
    "entropy_bonus",
    "intrinsic_std",
    "success_reward",
    "q_policy",
)


def summary(rows: list[dict[str, object]]) -> list[list[object]]:
    """
    :return: per folder, task, method and ablation (the fields of the run names ``<env>__<method>__<seed>[__<key>=
        <value>...]`` but the seed: a sweep's grid of settings or a branch stays apart) and window, the means over
        its runs
    """
    groups: dict[tuple[str, int], list[dict[str, object]]] = {}
    for row in rows:
        fields = str(row["run"]).split("__")
        name = " ".join([*fields[:2], *fields[3:]])
        groups.setdefault((f"{row['folder']}: {name}", int(row["window_end"])), []).append(row)
    table = []
    for (name, end), members in sorted(groups.items()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # SAC's intrinsic columns: all NaN
            means = [float(np.nanmean([float(m[key]) for m in members])) for key in SUMMARY[1:]]
        table.append([name, len(members), end, *means])
    return table


def table(header: tuple[str, ...], rows: list[list[object]]) -> str:
    """:return: a Markdown table, one line per row"""
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(fmt(value) for value in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
