"""The downstream comparison's tables, recomputed from committed run folders (issue 15; the MiniTouch v0 / v1 grids of
results/archive/downstream/README.md).

    python results/archive/downstream/downstream_table.py results/archive/downstream/opening \
        --random results/archive/downstream/random_reference.csv [--out results/archive/downstream/opening]

Reads every run folder (``config.json``, ``metrics.csv`` and, when present, ``evaluation.json`` written by
``sb3-toc evaluate RUN --out RUN/evaluation.json`` and ``evaluation_stochastic.json`` written by
``sb3-toc evaluate RUN --stochastic --out RUN/evaluation_stochastic.json``) under the given folders. Per run it
computes:

* ``exploration_success``: share of the exploration phase's episodes that reached the goal (the paper's
  "exploration success": no task reward is used in that phase, except by SAC, which trains on it throughout);
* ``success``: share of the downstream phase's episodes that reached the goal (the paper's "success");
* ``late_success``: the same over the downstream phase's last quarter of env steps;
* ``first_success_step``: the env step at the end of the first successful episode (either phase; NaN if none); with
  the same seeds every method acts at random until SAC's learning starts, so an early one measures that warm-up;
* ``first_adapt_success_step``: env steps after the switch until the end of the first successful downstream episode
  (NaN if none): how soon the task reward's policy succeeds;
* ``episode_steps``: mean episode length in the downstream phase (200 for an episode that never succeeds);
* ``touch_interaction``, ``object_touch_interaction``, ``object_movement`` (the variance of the door angle, rad^2,
  on Opening; of the object's position on the other tasks): means over the exploration phase's episodes;
* ``exploration_out_of_bounds``: share of the exploration phase's episodes that ended before the env's time limit
  without success. A MiniTouch episode ends early only on success or, on Pushing and Pick-up, when the object
  leaves the hand's x-y bounds (``minitouch_envs/tasks``), so this is the share in which the object was pushed out
  of reach (0 on Opening, whose episodes end early only on success; an object leaving on the last step counts as a
  time-out; the limit is the run's ``env_kwargs["max_episode_steps"]`` if it set one); NaN for an env without a
  registered time limit;
* ``eval_success``: the deterministic evaluation's success rate, when ``evaluation.json`` exists;
* ``eval_success_sampled``: the same with actions sampled from the policy, when ``evaluation_stochastic.json``
  exists (SAC's deterministic action is the mean of its squashed Gaussian, which can stop short of what its
  samples do).

and per task and method the mean, median and IQM over seeds with 95% percentile-bootstrap intervals
(:func:`sb3_toc.lab.report.estimates`), beside the random policy's success rate with its Wilson interval.
Writes ``runs.csv`` (one row per run), ``summary.md``, ``success_windows.csv`` (each run's success rate per twelfth
of its env steps) and ``success.png`` (those rates over env steps of both phases, the switch marked) to ``--out``
and prints the Markdown.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import gymnasium
import numpy as np

import minitouch_envs  # noqa: F401  (registers the MiniTouch ids, whose time limits are read)
from sb3_toc.lab import EVALUATION_FILES, is_finished
from sb3_toc.lab.plotting import Run, load_run
from sb3_toc.lab.report import estimates, find_runs, late_window, run_score, wilson_interval
from sb3_toc.lab.run_folder import read_json

#: Per-run figures, in column order.
FIGURES = (
    "exploration_success",
    "success",
    "late_success",
    "first_success_step",
    "first_adapt_success_step",
    "episode_steps",
    "touch_interaction",
    "object_touch_interaction",
    "object_movement",
    "exploration_out_of_bounds",
    "eval_success",
    "eval_success_sampled",
)
#: How a figure is printed in summary.md (the default: 3 decimals).
FORMATS = {
    "first_success_step": ".0f",
    "first_adapt_success_step": ".0f",
    "episode_steps": ".0f",
    "touch_interaction": ".0f",
    "object_touch_interaction": ".0f",
    "object_movement": ".2e",
    "exploration_out_of_bounds": ".3f",
}


def time_limit(env_id: str, env_kwargs: dict | None = None) -> float:
    """
    :return: the episode step limit a run's env had: ``env_kwargs["max_episode_steps"]`` where the run gave one to
        ``gym.make``, else the registered ``max_episode_steps`` (NaN for an id without one or not registered)
    """
    steps = (env_kwargs or {}).get("max_episode_steps")
    if steps is None:
        try:
            steps = gymnasium.spec(env_id).max_episode_steps
        except gymnasium.error.Error:
            return math.nan
    return math.nan if steps is None else float(steps)


def run_figures(run: Run) -> dict[str, float]:
    """:return: the per-run figures of :data:`FIGURES` (NaN where a phase or file is missing)"""
    figures = {
        "exploration_success": run_score(run, "explore", "success"),
        "success": run_score(run, "adapt", "success"),
        "episode_steps": run_score(run, "adapt", "episode_steps"),
        "touch_interaction": run_score(run, "explore", "touch_interaction"),
        "object_touch_interaction": run_score(run, "explore", "object_touch_interaction"),
        "object_movement": run_score(run, "explore", "object_movement"),
    }
    adapt = run.phases.get("adapt", {})
    empty = np.array([])
    late = late_window(adapt.get("timestep", empty), run.config["explore_steps"], run.config["total_steps"])
    figures["late_success"] = float(np.nanmean(adapt["success"][late])) if late.any() else math.nan
    steps = np.concatenate([phase["timestep"][phase["success"] > 0] for phase in run.phases.values()])
    figures["first_success_step"] = float(steps.min()) if len(steps) else math.nan
    explore = run.phases.get("explore", {})
    lengths, successes = explore.get("episode_steps", empty), explore.get("success", empty)
    limit = time_limit(run.env, run.config.get("env_kwargs"))
    figures["exploration_out_of_bounds"] = (
        float(np.mean((lengths < limit) & (successes <= 0))) if len(lengths) and math.isfinite(limit) else math.nan
    )
    adapt_steps = adapt.get("timestep", empty)[adapt.get("success", empty) > 0]
    figures["first_adapt_success_step"] = (
        float(adapt_steps.min() - run.config["explore_steps"]) if len(adapt_steps) else math.nan
    )
    for name, deterministic in (("eval_success", True), ("eval_success_sampled", False)):
        evaluation = run.path / EVALUATION_FILES[deterministic]
        found = read_json(evaluation) if evaluation.exists() else {"success_rate": math.nan}
        if found.get("deterministic", deterministic) != deterministic:
            raise ValueError(
                f"{evaluation} has deterministic={found['deterministic']}; this file must hold "
                f"deterministic={deterministic} (sb3-toc evaluate{'' if deterministic else ' --stochastic'})"
            )
        figures[name] = found["success_rate"]
    return {name: figures[name] for name in FIGURES}


def random_rates(path: Path) -> dict[str, tuple[float, float, float, int]]:
    """:return: per task id, the random policy's success rate, its 95% Wilson interval and the episode count"""
    by_task: dict[str, list[int]] = {}
    with path.open(newline="") as file:
        for row in csv.DictReader(file):
            by_task.setdefault(row["task"], []).append(int(row["success"]))
    rates = {}
    for task, successes in by_task.items():
        low, high = wilson_interval(sum(successes), len(successes))
        rates[task] = (sum(successes) / len(successes), low, high, len(successes))
    return rates


def binned_success(run: Run, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    :return: the share of the run's episodes (both phases) that succeeded in each window of env steps between
        ``edges`` (by the step an episode ends at; NaN for a window with no episode end), and the episodes per window
    """
    steps = np.concatenate([phase["timestep"] for phase in run.phases.values()])
    success = np.concatenate([phase["success"] for phase in run.phases.values()])
    which = np.clip(np.digitize(steps, edges) - 1, 0, len(edges) - 2)
    counts = np.bincount(which, minlength=len(edges) - 1)
    totals = np.bincount(which, weights=success, minlength=len(edges) - 1)
    return np.where(counts > 0, totals / np.maximum(counts, 1), np.nan), counts


def write_windows(runs: list[Run], out: Path, bins: int = 12) -> None:
    """``success_windows.csv``: each run's success rate per window of env steps (:func:`binned_success`)."""
    with out.open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(("run", "method", "seed", "window_start", "window_end", "phase", "episodes", "success"))
        for run in runs:
            edges = np.linspace(0, run.config["total_steps"], bins + 1)
            rates, counts = binned_success(run, edges)
            for start, end, rate, count in zip(edges[:-1], edges[1:], rates, counts):
                phase = "explore" if end <= run.config["explore_steps"] else "adapt"
                writer.writerow(
                    (run.path.name, run.method, run.seed, int(start), int(end), phase, count, f"{rate:.4f}")
                )


def plot_success(
    runs: list[Run], out: Path, random: dict[str, tuple[float, float, float, int]], bins: int = 12
) -> None:
    """
    Success rate over env steps across both phases, per env and method (mean over seeds of each run's binned
    success rate; a band from the lowest to the highest seed), the switch to the task reward marked, beside the
    random policy's rate. Needs matplotlib.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    envs = sorted({run.env for run in runs})
    figure = Figure(figsize=(5.5 * len(envs), 3.6), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(1, len(envs), squeeze=False)[0]
    for ax, env in zip(axes, envs):
        members = [run for run in runs if run.env == env]
        total = max(run.config["total_steps"] for run in members)
        edges = np.linspace(0, total, bins + 1)
        for method in sorted({run.method for run in members}, key=lambda name: (name != "sac", name)):
            curves = np.array([binned_success(run, edges)[0] for run in members if run.method == method])
            centres = (edges[:-1] + edges[1:]) / 2
            (line,) = ax.plot(
                centres, np.nanmean(curves, axis=0), marker="o", markersize=3, label=f"{method} ({len(curves)} seeds)"
            )
            ax.fill_between(
                centres,
                np.nanmin(curves, axis=0),
                np.nanmax(curves, axis=0),
                color=line.get_color(),
                alpha=0.2,
                linewidth=0,
            )
        switch = members[0].config["explore_steps"]
        ax.axvline(switch, color="black", linestyle="--", linewidth=1)
        ax.text(switch, ax.get_ylim()[1], " switch to the task reward", va="top", fontsize="small")
        if env in random:
            ax.axhline(random[env][0], color="grey", linestyle=":", label="random policy")
        ax.set_title(f"{env}: success rate per episode")
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, format="png", dpi=100)


def _cell(point: float, low: float, high: float, form: str = ".3f") -> str:
    if math.isnan(point):
        return "-"
    if math.isnan(low):
        return f"{point:{form}}"
    return f"{point:{form}} [{low:{form}}, {high:{form}}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=Path, help="run folders or folders holding them")
    parser.add_argument(
        "--random", type=Path, default=None, help="results/archive/downstream/random_reference.py's CSV"
    )
    parser.add_argument("--out", type=Path, default=None, help="folder for runs.csv, summary.md and success.png")
    args = parser.parse_args()
    runs = []
    for path in find_runs(args.folders):
        # A run counts once it has finished (its final model is written last; a committed copy has no model, but
        # its evaluation.json names the model evaluated); a run part-way is never reported.
        evaluation = path / EVALUATION_FILES[True]
        evaluated_final = evaluation.exists() and read_json(evaluation).get("model", "").startswith("final")
        if is_finished(path) or evaluated_final:
            runs.append(load_run(path))
        else:
            print(f"skipping {path}: not finished (no final/model.zip)")
    if not runs:
        parser.error(f"no finished run folder under {[str(folder) for folder in args.folders]}")
    rows = []
    for run in runs:
        scale = f"{run.config['explore_steps']} + {run.config['total_steps'] - run.config['explore_steps']}"
        rows.append(
            {
                "run": run.path.name,
                "env": run.env,
                "method": run.method,
                "seed": run.seed,
                "steps": scale,
                **run_figures(run),
            }
        )
    lines = [
        "| run | steps (explore + adapt) | " + " | ".join(FIGURES) + " |",
        "| --- | --- |" + " ---: |" * len(FIGURES),
    ]
    for row in rows:
        cells = " | ".join("-" if math.isnan(row[name]) else f"{row[name]:.3g}" for name in FIGURES)
        lines.append(f"| {row['run']} | {row['steps']} | {cells} |")
    lines += ["", "Mean [95% bootstrap interval] over seeds; median; IQM (for 3 seeds the IQM is the mean):", ""]
    lines += [
        "| env | method | seeds | figure | mean | median | IQM |",
        "| --- | --- | ---: | --- | ---: | ---: | ---: |",
    ]
    groups: dict[tuple[str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["env"], row["method"]), []).append(row)
    for (env, method), members in sorted(
        groups.items(), key=lambda item: (item[0][0], item[0][1] != "sac", item[0][1])
    ):
        for name in FIGURES:
            scores = np.array([row[name] for row in members], dtype=np.float64)
            scores = scores[np.isfinite(scores)]
            if not len(scores):
                continue
            found = estimates(scores)
            cells = [_cell(*found[statistic], FORMATS.get(name, ".3f")) for statistic in ("mean", "median", "iqm")]
            lines.append(f"| {env} | {method} | {len(scores)} | {name} | " + " | ".join(cells) + " |")
    if args.random is not None:
        lines += ["", "Random policy (uniform actions; results/archive/downstream/random_reference.py):", ""]
        lines += ["| task | episodes | success rate [95% Wilson] |", "| --- | ---: | ---: |"]
        for task, (rate, low, high, n) in random_rates(args.random).items():
            lines.append(f"| {task} | {n} | {_cell(rate, low, high)} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        with (args.out / "runs.csv").open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        (args.out / "summary.md").write_text(text)
        write_windows(runs, args.out / "success_windows.csv")
        plot_success(runs, args.out / "success.png", random_rates(args.random) if args.random else {})


if __name__ == "__main__":
    main()
