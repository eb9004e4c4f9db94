"""
Regenerate every table and figure of ``results/archive/downstream/`` from the committed run files (issue 15).

    python results/archive/downstream/regenerate_downstream.py              # every folder of it with runs
    python results/archive/downstream/regenerate_downstream.py pushing_v1   # some of them
    python results/archive/downstream/regenerate_downstream.py picking_v1 --all-outputs   # a new folder: all

For each folder that holds collected runs (``<run>/config.json``, ``metrics.csv``, ``evaluation.json``, from
``results/state/collect_runs.py``) it runs what the folder's outputs come from, with the commands given in
``results/archive/downstream/README.md``:

- ``results/archive/downstream/downstream_table.py FOLDER --random REFERENCE --out FOLDER`` (``runs.csv``,
  ``summary.md``, ``success.png``, ``success_windows.csv``), against the random-policy reference of the runs'
  MiniTouch version
  (``random_reference.csv`` for ``-v0`` ids, ``random_reference_<version>.csv`` for later ones);
- ``sb3-toc report FOLDER --out FOLDER/report [--no-figure]`` where the folder has a ``report/`` (its
  ``learning_curves.png`` only where the folder's ``report/`` has one, or with ``--all-outputs``);
- ``results/state/heatmap_figures.py FOLDER [--phase adapt] --out ... --table ...`` where it has ``heatmaps.png`` or
  ``heatmaps_adapt.png`` (with ``hand_range.csv`` / ``hand_range_adapt.csv``);

with ``--all-outputs``, the report and both heat maps whether or not the folder has them yet (for a folder just
collected). Last, ``results/archive/downstream/downstream_overview.py`` rewrites ``overview_v1.md`` / ``.csv`` from
the v1 grids' ``runs.csv``.

Outputs computed from the run folders themselves (``entropy_balance``, ``policy_probe``, ``critic_probe``) need
the models and TensorBoard logs, which are not committed; their commands are in the README. ``git status`` after
this script shows any output that its committed files no longer reproduce. ``python results/regenerate.py`` runs
these commands with every other table of ``results/``; its ``--check`` compares them with the committed files.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from sb3_toc.lab.report import find_runs
from sb3_toc.lab.run_folder import CONFIG_FILE, read_json

ROOT = Path(__file__).resolve().parents[3]  # the repository root (this file is results/archive/downstream/...)
RESULTS = Path("results")  # relative to ROOT, where the commands run, as the README gives them
DOWNSTREAM = RESULTS / "archive" / "downstream"


def run_folders(folder: Path) -> list[Path]:
    """:return: the collected runs in ``folder`` (relative to ``ROOT``; ``sb3_toc.lab.report.find_runs``)"""
    return [run.relative_to(ROOT) for run in find_runs([ROOT / folder])]


def holds_runs(folder: Path) -> bool:
    """:return: whether ``folder`` holds collected runs"""
    try:
        return bool(run_folders(folder))
    except ValueError:  # find_runs: neither a run folder nor a folder of them
        return False


def random_reference(runs: list[Path]) -> Path:
    """:return: the random-policy reference of the runs' MiniTouch version (one version per folder)"""
    versions = {read_json(ROOT / run / CONFIG_FILE)["env"].rsplit("-", 1)[-1] for run in runs}
    if len(versions) != 1:
        raise SystemExit(f"{runs[0].parent} mixes env versions {sorted(versions)}: one random reference per folder")
    (version,) = versions
    reference = DOWNSTREAM / ("random_reference.csv" if version == "v0" else f"random_reference_{version}.csv")
    if not (ROOT / reference).exists():
        raise SystemExit(
            f"no random reference for {version}: run results/archive/downstream/random_reference.py --out {reference}"
        )
    return reference


def commands(folder: Path, all_outputs: bool = False) -> list[list[str]]:
    """:return: the commands that regenerate ``folder``'s outputs (all of them with ``all_outputs``)"""
    runs = run_folders(folder)
    reference = str(random_reference(runs))
    found = [
        [
            sys.executable,
            str(DOWNSTREAM / "downstream_table.py"),
            str(folder),
            "--random",
            reference,
            "--out",
            str(folder),
        ]
    ]
    if all_outputs or (ROOT / folder / "report").is_dir():
        report = [sys.executable, "-m", "sb3_toc", "report", str(folder), "--out", str(folder / "report")]
        if not (all_outputs or (ROOT / folder / "report" / "learning_curves.png").exists()):
            report.append("--no-figure")  # the committed report/ folders hold summary.csv and summary.md only
        found.append(report)
    for suffix, phase in (("", []), ("_adapt", ["--phase", "adapt"])):
        if all_outputs or (ROOT / folder / f"heatmaps{suffix}.png").exists():
            figure, table = folder / f"heatmaps{suffix}.png", folder / f"hand_range{suffix}.csv"
            found.append(
                [
                    sys.executable,
                    str(RESULTS / "state" / "heatmap_figures.py"),
                    str(folder),
                    *phase,
                    "--out",
                    str(figure),
                    "--table",
                    str(table),
                ]
            )
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "folders", nargs="*", help="folder names under results/archive/downstream/ (default: all with runs)"
    )
    parser.add_argument(
        "--all-outputs", action="store_true", help="also make the report/ and heat maps a folder does not have yet"
    )
    arguments = parser.parse_args()
    if arguments.folders:
        folders = [DOWNSTREAM / name for name in arguments.folders]
        empty = [str(folder) for folder in folders if not holds_runs(folder)]
        if empty:
            raise SystemExit(f"no collected runs in {empty}")
    else:
        folders = [folder.relative_to(ROOT) for folder in sorted((ROOT / DOWNSTREAM).iterdir())]
        folders = [folder for folder in folders if holds_runs(folder)]
    found = [command for folder in folders for command in commands(folder, arguments.all_outputs)]
    found.append([sys.executable, str(DOWNSTREAM / "downstream_overview.py")])  # reads the v1 folders' runs.csv
    for command in found:
        print("$", " ".join(Path(part).name if part == sys.executable else part for part in command), flush=True)
        subprocess.run(command, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


if __name__ == "__main__":
    main()
