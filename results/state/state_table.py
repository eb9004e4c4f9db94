"""
The issue-30 table of the state-observation grid: the paper's four metrics per method, with 95% bootstrap intervals
over seeds and P(better than SAC), beside random actions and the paper's numbers.

.. code-block:: bash

    python results/state/state_table.py results/state/opening --task opening --out results/state/opening/table.md

The metrics, from each run's ``metrics.csv`` (a run's score is its mean over the phase's episodes, as
``sb3-toc report`` computes it, through :func:`sb3_toc.lab.report.summarize`):

- **exploration success**: ``success`` over the exploration's episodes (no task reward for the curiosity methods);
- **success**: ``success`` over the downstream episodes;
- **episode steps**: ``steps_to_success`` over the downstream episodes that succeeded (the paper: "steps an episode
  needed to succeed"; a run with no downstream success has none and is left out, ``n`` says how many count);
  beside it, ``episode_steps`` over all downstream episodes (an episode ends at its success, a failure counts its
  200 steps). The paper's words fit the first and do not rule out the second, and its ICM figure of 199.3 steps at
  0.114 success reads oddly under either; the second row was added before any grid run reached its
  downstream phase, so that the table does not depend on the choice;
- **touch interaction**: ``touch_interaction`` over the exploration's episodes (the variance of each force/torque
  component over the episode, summed; the paper's definition).

Below the table, per run, **the first exploration episode that opened the door** (reached the task's success; its
number among the run's exploration episodes, and its env step), or that none did in how many episodes.

Random actions: the share of 200 seeded random-action episodes that succeeded (with its Wilson interval) and their
median touch interaction, measured on the image ids in ``results/parity/ours_<version>.json`` of the runs' env
version (``ours_v2.json`` for ``-v2`` runs, ``ours_v3.json`` for ``-v3``; the same physics and touch as the state
ids). The paper's numbers: image observations, 1M steps, 5 seeds, the reference MiniTouch.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from sb3_toc.lab.plotting import load_run
from sb3_toc.lab.report import ablation_labels, find_runs, summarize, wilson_interval

PARITY_FOLDER = Path(__file__).resolve().parent.parent / "parity"

#: (row label, phase, metric of metrics.csv, the paper's key)
ROWS = (
    ("exploration success", "explore", "success", "exploration success"),
    ("success", "adapt", "success", "success"),
    ("episode steps (downstream successes)", "adapt", "steps_to_success", "episode steps"),
    ("episode steps (all downstream episodes)", "adapt", "episode_steps", "episode steps"),
    ("touch interaction (exploration, N^2)", "explore", "touch_interaction", "touch interaction"),
)

#: The paper's Table "Touch-based future prediction" (1M steps, 5 seeds): ToC / ToC-future / ICM.
PAPER = {
    "opening": {
        "exploration success": (0.669, 0.355, 0.083),
        "success": (0.983, 0.571, 0.114),
        "episode steps": (23.34, 97.1, 199.3),
        "touch interaction": (600.1, 288.0, 43.6),
    },
    "pushing": {
        "exploration success": (0.403, 0.291, 0.187),
        "success": (0.733, 0.678, 0.597),
        "episode steps": (57.84, 87.61, 95.24),
        "touch interaction": (247.8, 210.1, 202.7),
    },
}


def _number(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"


def _cell(row: dict) -> str:
    if row["n"] == 0:
        return "- (n 0)"
    interval = (
        "(one run: no interval)" if row["n"] == 1 else f"[{_number(row['mean_low'])}, {_number(row['mean_high'])}]"
    )
    text = f"{_number(row['mean'])} {interval}; median {_number(row['median'])}; n {row['n']}"
    if math.isfinite(row["p_improvement_over_sac"]):
        text += f"; P(> SAC) {row['p_improvement_over_sac']:.2f}"
    return text


def random_reference(task: str, version: str = "v2") -> dict[str, str]:
    """:return: per paper key, the random-action figure of ``parity/ours_<version>.json`` (``-`` where it has none)"""
    figures = json.loads((PARITY_FOLDER / f"ours_{version}.json").read_text())[task]
    low, high = wilson_interval(figures["successes"], figures["episodes"])
    success = f"{figures['successes']}/{figures['episodes']} [{low:.3f}, {high:.3f}]"
    return {
        "exploration success": success,
        "success": success,
        "episode steps": "-",
        "touch interaction": f"{figures['touch_variance_median']:.1f} (median)",
    }


def state_table(run_dirs: list[str], task: str) -> str:
    """
    :param run_dirs: run folders, or folders of them
    :param task: ``"opening"`` or ``"pushing"`` (which paper numbers and random reference)
    :return: the table, in Markdown
    """
    runs = [load_run(path) for path in find_runs(run_dirs)]
    rows = summarize(runs, metrics=("success", "steps_to_success", "episode_steps", "touch_interaction"))
    labels = ablation_labels(runs)
    column = _columns([(run.method, label) for run, label in zip(runs, labels)])
    methods = list(dict.fromkeys(column[row["method"], row["ablation"]] for row in rows))
    envs = sorted({row["env"] for row in rows})
    versions = sorted({env.rsplit("-", 1)[-1] for env in envs})
    if len(versions) != 1:
        raise ValueError(f"the runs are of several env versions ({versions}): make one table per version")
    random, paper = random_reference(task, versions[0]), PAPER[task]
    header = ["metric", *methods, "random actions", "paper ToC / ToC-future / ICM"]
    lines = [
        f"{', '.join(envs)}: {len(runs)} runs; mean [95% bootstrap over seeds]; median; n runs; P(> SAC)",
        "",
        "| " + " | ".join(header) + " |",
        "| " + " | ".join("---" for _ in header) + " |",
    ]
    for label, phase, metric, key in ROWS:
        cells = []
        for method in methods:
            found = [
                row
                for row in rows
                if (row["phase"], row["metric"], column[row["method"], row["ablation"]]) == (phase, metric, method)
            ]
            cells.append(_cell(found[0]) if found else "-")
        lines.append(f"| {label} | " + " | ".join([*cells, random[key], " / ".join(map(str, paper[key]))]) + " |")
    lines += ["", "The first exploration episode that reached the task's success, per run:", ""]
    for method in methods:
        firsts = [
            first_success(run)
            for run, label in sorted(zip(runs, labels), key=lambda pair: pair[0].seed)
            if column[run.method, label] == method
        ]
        lines.append(f"- {method}: " + "; ".join(firsts))
    return "\n".join(lines) + "\n"


def _columns(groups: list[tuple[str, str]]) -> dict[tuple[str, str], str]:
    """
    :param groups: per run, its method and its ablation label (:func:`~sb3_toc.lab.report.ablation_labels`)
    :return: each (method, label)'s column: the method's name, followed by the label where the method's runs differ
        in it (an ablation's lambda: ``toc (forward_weight=1.0)``)
    """
    labels_of: dict[str, set[str]] = {}
    for method, label in groups:
        labels_of.setdefault(method, set()).add(label)
    return {
        (method, label): f"{method} ({label})" if len(labels_of[method]) > 1 and label else method
        for method, label in groups
    }


def first_success(run) -> str:
    """:return: ``seed S: episode E (step T)`` of the run's first successful exploration episode, or that none was"""
    episodes = run.phases.get("explore", {})
    successes = episodes.get("success", [])
    for index, success in enumerate(successes):
        if success > 0:
            return f"seed {run.seed}: episode {index + 1} (step {int(episodes['timestep'][index]):,})"
    return f"seed {run.seed}: none in {len(successes)} episodes"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].strip())
    parser.add_argument("runs", nargs="+", help="run folders, or folders of them")
    parser.add_argument("--task", choices=sorted(PAPER), default="opening")
    parser.add_argument("--out", type=Path, help="write the table here (default: print it)")
    args = parser.parse_args(argv)
    table = state_table(args.runs, args.task)
    if args.out is None:
        print(table, end="")
    else:
        args.out.write_text(table)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
