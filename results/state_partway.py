"""
Keep the record of a grid's part-way runs in the repository, so that a machine replaced between sessions takes
their steps but not what they logged (issue 30; ``results/state/README.md``, "Session of 2026-12-22").

.. code-block:: bash

    python results/state_partway.py save /work/runs/state/state_opening results/state/opening_partway
    python results/state_partway.py check /work/runs/state/state_opening results/state/opening_partway

The state grid's runs take 5-16 hours of a core each and a session gives them under 3; twice the machine holding
their run folders was replaced between sessions, and each time the runs started again from step 0 (their
checkpoints and buffers are too large to commit). Their ``metrics.csv`` rows are small, so they are kept here:

- ``save``: for each run of GRID that has not finished (no whole ``final/model.zip``; a finished run is collected
  by ``collect_state_grid.py`` instead), copies ``config.json`` and the complete lines of ``metrics.csv`` (a line
  still being written is left out) to ``OUT/<run>/`` and records in ``OUT/partway.json`` the rows kept, the phase
  and env step of the last, the file's SHA-256 and when it was saved.
- The runs are deterministic (a seed and an exact resume give the same rows byte for byte), so a run that starts
  again after a lost machine should repeat the saved rows. ``save`` therefore compares before it writes: a live
  file that extends the saved one replaces it; one that is shorter and is the saved file's start keeps the saved
  rows (reported as "identical so far"); one that differs on a common row, or a different ``config.json``, is
  refused naming the first row that differs, and nothing is written for that run (``--replace`` writes it anyway,
  for a run deliberately started again with other code).
- ``check``: the same comparison, writing nothing; it exits 1 if a run differs.

Nothing here is a result: a part-way run's rows say how far it got, not how it ends.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from sb3_toc.lab import is_finished
from sb3_toc.lab.report import find_runs

MANIFEST = "partway.json"


def complete_lines(path: Path) -> list[bytes]:
    """:return: the lines of ``path`` that end in a newline, with it (a line still being written is left out)"""
    lines = path.read_bytes().splitlines(keepends=True)
    return lines if not lines or lines[-1].endswith(b"\n") else lines[:-1]


def row_count(lines: list[bytes]) -> int:
    """:return: the rows of a ``metrics.csv`` given as its lines, without the header"""
    return max(len(lines) - 1, 0)


@dataclass(frozen=True)
class Comparison:
    """How a live run's rows stand against the ones saved of it."""

    #: "new" (nothing saved), "extends", "identical so far", "same" or "differs"
    verdict: str
    live_rows: int
    saved_rows: int
    detail: str = ""

    @property
    def writes(self) -> bool:
        """:return: whether ``save`` writes the live file over the saved one"""
        return self.verdict in ("new", "extends") and self.live_rows > 0


def compare(live: Path, rows: list[bytes], saved: Path) -> Comparison:
    """
    :param live: a run folder of the grid
    :param rows: the complete lines of its ``metrics.csv`` (:func:`complete_lines`)
    :param saved: its copy under OUT (it need not exist)
    :return: how the live ``metrics.csv`` and ``config.json`` stand against the saved ones
    """
    live_rows = row_count(rows)
    if not (saved / "metrics.csv").is_file():
        return Comparison("new", live_rows, 0)
    kept = complete_lines(saved / "metrics.csv")
    saved_rows = row_count(kept)
    if not (saved / "config.json").is_file():
        return Comparison("differs", live_rows, saved_rows, f"{saved / 'config.json'} is missing")
    if (live / "config.json").read_bytes() != (saved / "config.json").read_bytes():
        return Comparison("differs", live_rows, saved_rows, "config.json differs")
    for index, (mine, theirs) in enumerate(zip(rows, kept)):
        if mine != theirs:
            where = "the header" if index == 0 else f"row {index}"
            return Comparison("differs", live_rows, saved_rows, f"{where} differs")
    if live_rows > saved_rows:
        return Comparison("extends", live_rows, saved_rows)
    return Comparison("same" if live_rows == saved_rows else "identical so far", live_rows, saved_rows)


def last_row(lines: list[bytes]) -> dict[str, str]:
    """:return: the last row of a ``metrics.csv`` given as its lines, by column (empty without rows)"""
    if len(lines) < 2:
        return {}
    header = lines[0].decode().rstrip("\r\n").split(",")
    return dict(zip(header, lines[-1].decode().rstrip("\r\n").split(",")))


def save_run(live: Path, lines: list[bytes], saved: Path) -> dict[str, object]:
    """
    Copy a run's ``config.json`` and the complete lines of its ``metrics.csv`` to ``saved``.

    :param lines: those lines, as :func:`compare` compared them (the live file may have grown since)
    :return: the run's entry of the manifest
    """
    saved.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(live / "config.json", saved / "config.json")
    data = b"".join(lines)
    (saved / "metrics.csv").write_bytes(data)
    last = last_row(lines)
    return {
        "rows": row_count(lines),
        "phase": last.get("phase"),
        "timestep": int(float(last["timestep"])) if "timestep" in last else None,
        "sha256": hashlib.sha256(data).hexdigest(),
        "saved": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def part_way_runs(grid: Path) -> tuple[list[Path], list[Path]]:
    """:return: the runs of ``grid`` with a ``metrics.csv`` that have not finished, and those that have"""
    runs = [run for run in find_runs([grid]) if (run / "metrics.csv").is_file()]
    finished = [run for run in runs if is_finished(run)]
    return [run for run in runs if run not in finished], finished


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("command", choices=("save", "check"), help="save: copy and record; check: compare only")
    parser.add_argument("grid", type=Path, help="the grid's folder of run folders")
    parser.add_argument("out", type=Path, help="where the copies are kept (e.g. results/state/opening_partway)")
    parser.add_argument(
        "--replace", action="store_true", help="save: write a run whose rows differ from the saved ones anyway"
    )
    args = parser.parse_args(argv)
    if args.replace and args.command != "save":
        parser.error("--replace goes with save only")
    try:
        runs, finished = part_way_runs(args.grid)
    except ValueError as error:  # find_runs: not a folder of run folders
        raise SystemExit(str(error)) from None
    for run in finished:
        print(f"{run.name}: finished; collect it with results/collect_state_grid.py (its part-way copy is not updated)")
    manifest_path = args.out / MANIFEST
    manifest = json.loads(manifest_path.read_text()) if manifest_path.is_file() else {}
    differing = []
    for run in runs:
        lines = complete_lines(run / "metrics.csv")
        comparison = compare(run, lines, args.out / run.name)
        counts = f"{comparison.live_rows} rows live, {comparison.saved_rows} saved"
        detail = f": {comparison.detail}" if comparison.detail else ""
        print(f"{run.name}: {comparison.verdict} ({counts}){detail}")
        if comparison.verdict == "differs":
            differing.append(run.name)
        if args.command == "save" and (comparison.writes or (args.replace and comparison.verdict == "differs")):
            manifest[run.name] = save_run(run, lines, args.out / run.name)
    if args.command == "save":
        args.out.mkdir(parents=True, exist_ok=True)
        manifest_path.write_text(json.dumps(dict(sorted(manifest.items())), indent=2) + "\n")
    if differing and not (args.command == "save" and args.replace):
        print(f"differs from the saved rows, not written: {', '.join(differing)} (--replace writes them anyway)")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
