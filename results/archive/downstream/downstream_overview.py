"""
The three MiniTouch v1 downstream grids side by side, with the paper's numbers beside them (issue 15).

    python results/archive/downstream/downstream_overview.py [--out results/archive/downstream/overview_v1]

Reads the committed per-run tables ``results/archive/downstream/{pushing,opening,picking}_v1/runs.csv`` (written by
``results/archive/downstream/downstream_table.py``; one row per finished run) and the random-policy reference
``results/archive/downstream/random_reference_v1.csv``. The three grids share one scale (30k exploration + 30k
downstream steps, cpu preset, lr 3e-4, reward scale 1, ``adapt.ent_coef`` 0.01), so their rows compare. Per task and
method it
gives the mean over seeds with its 95% percentile-bootstrap interval (:func:`sb3_toc.lab.report.estimates`),
the median, and P(a run of the method scores above a run of SAC)
(:func:`sb3_toc.lab.report.probability_of_improvement`); every run's own row is in its folder's ``summary.md``.
Writes ``OUT.md`` and ``OUT.csv`` and prints the Markdown. A folder without ``runs.csv`` is left out with a note.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

from sb3_toc.lab.report import estimates, probability_of_improvement
from sb3_toc.lab.spec import import_env_module

# The results/ scripts are no package: the sibling is imported from its file, as --env-module imports a .py path.
import_env_module(str(Path(__file__).resolve().parent / "downstream_table.py"))
random_rates = sys.modules["downstream_table"].random_rates  # the random reference's rates and Wilson bounds

ROOT = Path(__file__).resolve().parents[3]  # the repository root (this file is results/archive/downstream/...)
DOWNSTREAM = ROOT / "results" / "archive" / "downstream"
#: (task id, folder under results/archive/downstream/) of the v1 grids, in the paper's order.
TASKS = (
    ("MiniTouch/Pushing-v1", "pushing_v1"),
    ("MiniTouch/Opening-v1", "opening_v1"),
    ("MiniTouch/Picking-v1", "picking_v1"),
)
RANDOM = DOWNSTREAM / "random_reference_v1.csv"
#: (column of runs.csv, heading, number format, whether P(> SAC) is given).
FIGURES = (
    ("exploration_success", "exploration success", ".3f", True),
    ("success", "downstream success", ".3f", True),
    ("late_success", "late success (last quarter)", ".3f", True),
    ("first_adapt_success_step", "steps to first downstream success", ".0f", False),
    ("touch_interaction", "touch (explore)", ".0f", True),
    ("object_movement", "object movement (explore)", ".2e", True),
    ("exploration_out_of_bounds", "explore episodes ended with the object out of bounds", ".3f", True),
    ("eval_success", "final policy, deterministic", ".3f", False),
    ("eval_success_sampled", "final policy, sampled", ".3f", False),
)
#: The paper's numbers (Table "Touch-based future prediction", 1M steps, 5 seeds; ../shared/docs/minitouch_spec.md):
#: task -> figure -> method -> value. ToC-future is not among this project's grids; the paper's ToC-Pure, SAC, RND
#: and Disagreement appear only in its figures.
PAPER = {
    "Pushing": {
        "exploration_success": {"toc": 0.403, "toc-future": 0.291, "icm": 0.187},
        "success": {"toc": 0.733, "toc-future": 0.678, "icm": 0.597},
    },
    "Opening": {
        "exploration_success": {"toc": 0.669, "toc-future": 0.355, "icm": 0.083},
        "success": {"toc": 0.983, "toc-future": 0.571, "icm": 0.114},
    },
    "Picking": {
        "exploration_success": {"toc": 0.063, "toc-future": 0.051, "icm": 0.013},
        "success": {"toc": 0.891, "toc-future": 0.825, "icm": 0.780},
    },
}
#: Methods in table order; any other method in runs.csv follows these.
ORDER = ("sac", "toc", "toc-pure", "icm", "rnd", "disagreement")


def read_runs(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """:return: method -> column -> one value per run (NaN where runs.csv leaves it empty or 'nan')"""
    by_method: dict[str, dict[str, list[float]]] = {}
    with path.open(newline="") as file:
        for row in csv.DictReader(file):
            columns = by_method.setdefault(row["method"], {name: [] for name, *_ in FIGURES})
            for name, *_ in FIGURES:
                columns[name].append(float(row[name]) if row.get(name) not in (None, "") else math.nan)
    return {
        method: {name: np.array(values) for name, values in columns.items()} for method, columns in by_method.items()
    }


def _number(value: float, form: str) -> str:
    return "-" if not math.isfinite(value) else f"{value:{form}}"


def task_rows(runs: dict[str, dict[str, np.ndarray]]) -> list[dict[str, object]]:
    """:return: one row per (method, figure): n, seeds' mean with bounds, median, P(> SAC) (NaN where not given)"""
    rows = []
    methods = sorted(runs, key=lambda name: (ORDER.index(name) if name in ORDER else len(ORDER), name))
    for method in methods:
        for name, _, _, compare in FIGURES:
            scores = runs[method][name][np.isfinite(runs[method][name])]
            row: dict[str, object] = {"method": method, "figure": name, "n": len(scores)}
            found = estimates(scores) if len(scores) else {}
            mean, low, high = found.get("mean", (math.nan,) * 3)
            row.update(mean=mean, mean_low=low, mean_high=high, median=found.get("median", (math.nan,))[0])
            baseline = runs.get("sac", {}).get(name, np.array([]))
            baseline = baseline[np.isfinite(baseline)]
            better = compare and method != "sac" and len(scores) and len(baseline)
            row["p_over_sac"] = probability_of_improvement(scores, baseline) if better else math.nan
            rows.append(row)
    return rows


def markdown(task: str, folder: str, rows: list[dict[str, object]], random: tuple | None) -> list[str]:
    """:return: the task's section: one line per method, each figure as mean [95% interval] (median; P > SAC)"""
    forms = {name: form for name, _, form, _ in FIGURES}
    lines = [f"## {task} (`{folder}/`, every run's row in its `summary.md`)", ""]
    lines += ["| method | seeds | " + " | ".join(heading for _, heading, _, _ in FIGURES) + " |"]
    lines += ["| --- | ---: |" + " ---: |" * len(FIGURES)]
    by_method: dict[str, dict[str, dict[str, object]]] = {}
    for row in rows:
        by_method.setdefault(str(row["method"]), {})[str(row["figure"])] = row
    for method, figures in by_method.items():
        cells = []
        for name, _, _, _ in FIGURES:
            row, form = figures[name], forms[name]
            if not row["n"]:
                cells.append("-")
                continue
            cell = _number(row["mean"], form)
            if math.isfinite(row["mean_low"]):
                cell += f" [{_number(row['mean_low'], form)}, {_number(row['mean_high'], form)}]"
            extra = [f"median {_number(row['median'], form)}"]
            if math.isfinite(row["p_over_sac"]):
                extra.append(f"P {row['p_over_sac']:.2f}")
            cells.append(f"{cell} ({'; '.join(extra)})")
        seeds = max(int(row["n"]) for row in figures.values())
        lines.append(f"| {method} | {seeds} | " + " | ".join(cells) + " |")
    if random is not None:
        rate, low, high, episodes = random
        lines.append(
            f"| random actions | {episodes} episodes | {rate:.3f} [Wilson {low:.3f}, {high:.3f}] |"
            + " |" * (len(FIGURES) - 1)
        )
    paper = PAPER[task.split("/")[-1].split("-")[0]]
    described = "; ".join(
        f"{name.replace('_', ' ')} " + ", ".join(f"{method} {value:.3f}" for method, value in paper[name].items())
        for name in ("exploration_success", "success")
    )
    lines += ["", f"The paper (1M steps, 5 seeds): {described}.", ""]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--out", type=Path, default=DOWNSTREAM / "overview_v1", help="OUT.md and OUT.csv (default %(default)s)"
    )
    args = parser.parse_args()
    lines = [
        "# MiniTouch v1 downstream grids side by side (issue 15)",
        "",
        "30k exploration + 30k downstream steps per run, cpu preset, lr 3e-4, reward scale 1, `adapt.ent_coef` 0.01; "
        "the paper used 1M steps and 5 seeds. Each cell: mean over seeds [95% percentile bootstrap] (median; P = "
        "P(a run of the method above a run of SAC), ties half). Regenerated by "
        "`python results/archive/downstream/downstream_overview.py` "
        "from each folder's `runs.csv`. Late success is the downstream phase's last quarter; steps to first downstream "
        "success count from the switch (a run with none is left out of that cell's seeds); touch and object movement "
        "are means over the exploration phase's episodes; the final policy's rates are over 50 evaluation episodes "
        "per run.",
        "",
    ]
    random = random_rates(RANDOM) if RANDOM.exists() else {}
    table = []
    for task, folder in TASKS:
        path = DOWNSTREAM / folder / "runs.csv"
        if not path.exists():
            lines += [f"## {task}", "", f"No `{folder}/runs.csv` yet.", ""]
            continue
        rows = task_rows(read_runs(path))
        lines += markdown(task, folder, rows, random.get(task))
        table += [{"task": task, **row} for row in rows]
    text = "\n".join(lines)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(text)
    with args.out.with_suffix(".csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(table[0]) if table else ["task"])
        writer.writeheader()
        writer.writerows(table)


if __name__ == "__main__":
    main()
