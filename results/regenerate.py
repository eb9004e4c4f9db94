"""
Regenerate every committed table of ``results/`` that the committed files can remake, in one command (issue 32).

    python results/regenerate.py              # remake them and write back the ones that changed
    python results/regenerate.py --check      # remake them in a scratch copy; report which differ from the committed
    python results/regenerate.py --list       # print the commands, run nothing
    python results/regenerate.py --only parity --check   # the steps whose name contains a word

Each step is one command of the READMEs, run from the repository root with the arguments that made the committed
output, reading only committed small files (``config.json``, ``metrics.csv``, ``evaluation*.json``,
``heatmaps_*.npz``, ``runs.csv``, the parity JSON files, the CSV files). The commands run in a scratch copy of
``results/`` (and of ``benchmarks/reference_parity.py``), so nothing they write beside their committed outputs
(a ``learning_curves.png``, a ``summary.csv`` that is not committed) reaches the checkout; without ``--check`` the
committed outputs that came out different are then copied back (``git diff`` shows them), with ``--check`` they
are only compared, byte for byte (a CSV or Markdown file: its exact text). A command that prints its table instead
of writing it (``summarize.py``, ``pilot_table.py``, ``intrinsic_scale.py --summarize``, ``classic_control/run.py
--table``) is checked by looking up every table row it prints, verbatim, in the README that shows the table.
``--check`` exits with 1 when an output or a row does not reproduce.

The steps (``--list`` prints each command):

- ``parity``: ``benchmarks/reference_parity.py --table results/parity`` -> ``parity/table.md``;
- ``downstream``: every folder of ``archive/downstream/`` with runs, the commands of
  ``results/archive/downstream/regenerate_downstream.py`` (``downstream_table.py`` -> ``runs.csv``, ``summary.md``,
  ``success_windows.csv``, ``success.png``; ``sb3-toc report`` -> ``report/summary.{csv,md}``;
  ``heatmap_figures.py`` -> ``heatmaps*.png``, ``hand_range*.csv``), then ``downstream_overview.py`` ->
  ``overview_v1.{md,csv}``;
- ``playing``: ``sb3-toc report`` of ``archive/playing/`` and ``archive/playing_lr/`` -> their ``summary.{csv,md}``
  (the commands of ``archive/playing.yaml``; ``playing_lr``'s summary was written by its sweep, which runs the same
  report); ``heatmap_figures.py`` -> ``archive/playing_heatmaps.png``; ``sb3-toc plot`` ->
  ``archive/playing_metrics.png`` (the README's command names the run folders ``runs/results/Playing-v0__*``, which
  are not committed; the committed ``archive/playing/Playing-v0__*`` hold the same ``config.json`` and
  ``metrics.csv``, all that the plot reads);
  ``summarize.py`` and ``pilot_table.py``: the tables of ``archive/README.md``;
- ``state``: ``sb3-toc report results/state/pilot`` -> ``state/pilot/summary.md`` (written by the pilot's sweep,
  which runs the same report over the same two runs; its ``summary.csv`` is not committed); ``state_table.py`` ->
  ``state/pilot/table.md`` (the paper's four metrics beside random actions and the paper's numbers), and of the
  grid's finished runs, ``sb3-toc report results/state/opening`` -> ``state/opening/summary.md`` and
  ``state/opening/table.md``;
- ``opening v3`` and ``playing v3``: ``sb3-toc report`` -> ``opening_v3/summary.md``, ``playing_v3/summary.md``;
  ``state_table.py`` -> ``opening_v3/table.md``; ``heatmap_figures.py`` -> ``playing_v3/heatmaps.png``,
  ``playing_v3/hand_range.csv``;
- ``opening v3 lambda``: ``sb3-toc report`` and ``state_table.py`` -> ``opening_v3_lambda/summary.md`` and
  ``table.md`` (the lambda grid's runs), and ``state_table.py`` over grid 1's SAC and ToC seeds 0-2 with them ->
  ``opening_v3_lambda/ablation.md``;
- ``minigrid``: ``minigrid/table.py results/minigrid`` -> ``minigrid/table.md``, ``minigrid/runs.csv``;
- ``intrinsic_scale``: ``intrinsic_scale.py --summarize`` of both CSV files: the tables of ``results/README.md``;
- ``classic_control``: ``classic_control/run.py --table`` of its three folders: the tables of its README.

Every ``sb3-toc report`` runs with ``--no-figure``: no committed report folder holds its ``learning_curves.png``.

**Not regenerated**, because their scripts play the env or train, or read what is not committed:

- ``archive/downstream/random_reference*.csv`` (``random_reference.py``: 300 episodes of random actions per task),
  ``archive/hand_drift.csv`` and its table (``hand_drift.py``: env rollouts), ``notes.md``'s table from
  ``object_touch_fill.py`` (env rollouts), ``door_angles.py``'s tables (the run folders' models, env rollouts),
  the parity JSON files and the speed figures (``benchmarks/reference_parity.py --side``,
  ``benchmarks/env_throughput.py``: env rollouts, the reference's in its own venv), ``notes.md``'s tables from
  ``touch_fidelity.py`` and ``pickup_graspable.py`` (env rollouts);
- ``intrinsic_scale.csv``, ``intrinsic_scale_normalize.csv`` (``intrinsic_scale.py --out``: trains SAC, 18 and 12
  runs), the run folders of every grid (training), ``reproducibility/metrics.csv`` (training;
  ``tests/test_reproduction.py --runslow`` remakes it);
- ``archive/downstream/entropy_balance.*``, ``archive/downstream/pushing_v1/entropy_balance.*``,
  ``opening_v3/entropy_balance.*``, ``playing_v3/entropy_balance.*`` (TensorBoard logs),
  ``policy_probe*.md``, ``critic_probe.csv``, the policy-probe tables and ``reward_by_state.py``'s and
  ``touch_height.py``'s tables of ``archive/README.md`` (the run folders' models and replay buffers), and the first
  Playing comparison's tables and ``*_old_env.png`` figures (its run files were never committed);
- ``state/README.md``'s notes from runs that did not finish (read from run folders that are gone; the rows kept of
  two of them are in ``archive/state_opening_partway/``);
- the tables the READMEs quote from the outputs above (``archive/downstream/README.md``, ``state/README.md``,
  ``parity/README.md``): their sources are the files this script checks.
"""

from __future__ import annotations

import argparse
import difflib
import glob
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent  # where sb3_toc is, and the default root

#: The files a scratch copy needs besides ``results/``.
EXTRA_INPUTS = ("benchmarks/reference_parity.py",)
#: The interpreter, in a step's command.
PYTHON = "python"


@dataclass(frozen=True)
class Step:
    """One command: its arguments (relative to the repository root; globs are expanded), what it writes, or where the
    table it prints is shown."""

    name: str
    command: tuple[str, ...]
    outputs: tuple[str, ...] = ()
    table_in: str | None = None


@dataclass
class Outcome:
    """What one step gave: per output, ``same``, ``differs: ...``, ``not committed`` or ``not written``; for a printed
    table, the rows found in its README and the rows missing."""

    step: Step
    outputs: dict[str, str] = field(default_factory=dict)
    rows: int = 0
    missing: list[str] = field(default_factory=list)

    @property
    def reproduced(self) -> bool:
        return all(status == "same" for status in self.outputs.values()) and not self.missing


def _report(folder: str, out: str | None = None) -> tuple[str, ...]:
    return (PYTHON, "-m", "sb3_toc", "report", folder, "--out", out or folder, "--no-figure")


def _outputs_of(command: list[str]) -> tuple[str, ...]:
    """The committed files one of ``regenerate_downstream.py``'s commands writes."""

    def after(flag: str) -> str:
        return command[command.index(flag) + 1]

    script = Path(command[1]).name
    if script == "downstream_table.py":
        names = ("runs.csv", "summary.md", "success_windows.csv", "success.png")
        return tuple(f"{after('--out')}/{name}" for name in names)
    if command[1:4] == ["-m", "sb3_toc", "report"]:
        return tuple(f"{after('--out')}/{name}" for name in ("summary.csv", "summary.md"))
    if script == "heatmap_figures.py":
        return (after("--out"), after("--table"))
    if script == "downstream_overview.py":
        return ("results/archive/downstream/overview_v1.md", "results/archive/downstream/overview_v1.csv")
    raise ValueError(f"no known outputs for {command}")


def downstream_steps() -> list[Step]:
    """The commands of ``results/archive/downstream/regenerate_downstream.py``: every folder of it with runs."""
    from sb3_toc.lab.spec import import_env_module

    # The results/ scripts are no package: the sibling is imported from its file, as --env-module imports a .py path.
    import_env_module(str(Path(__file__).resolve().parent / "archive" / "downstream" / "regenerate_downstream.py"))
    downstream = sys.modules["regenerate_downstream"]

    root, folder = downstream.ROOT, downstream.DOWNSTREAM
    folders = [path.relative_to(root) for path in sorted((root / folder).iterdir())]
    found = []
    for each in (path for path in folders if downstream.holds_runs(path)):
        for command in downstream.commands(each):
            command = [PYTHON if part == sys.executable else part for part in command]
            found.append(Step(f"downstream {each.name}", tuple(command), _outputs_of(command)))
    overview = [PYTHON, str(downstream.DOWNSTREAM / "downstream_overview.py")]
    found.append(Step("downstream overview", tuple(overview), _outputs_of(overview)))
    return found


def steps() -> list[Step]:
    """Every step, in the order they run (the downstream overview after the folders' ``runs.csv``)."""
    archive = "results/archive"
    playing = f"{archive}/playing/Playing-v0__*"
    plotted = ("--metrics", "object_touch_interaction", "touch_contacts", "object_movement", "object_displacement_mm")
    plotted += ("trained_return",)
    return [
        Step(
            "parity",
            (PYTHON, "benchmarks/reference_parity.py", "--table", "results/parity"),
            ("results/parity/table.md",),
        ),
        *downstream_steps(),
        Step(
            "playing report",
            _report(f"{archive}/playing"),
            (f"{archive}/playing/summary.csv", f"{archive}/playing/summary.md"),
        ),
        Step(
            "playing_lr report",
            _report(f"{archive}/playing_lr"),
            (f"{archive}/playing_lr/summary.csv", f"{archive}/playing_lr/summary.md"),
        ),
        Step(
            "playing heat maps",
            (PYTHON, "results/state/heatmap_figures.py", playing, "--out", f"{archive}/playing_heatmaps.png"),
            (f"{archive}/playing_heatmaps.png",),
        ),
        Step(
            "playing metrics figure",
            (
                PYTHON,
                "-m",
                "sb3_toc",
                "plot",
                playing,
                "--out",
                f"{archive}/playing_metrics.png",
                "--bins",
                "10",
                *plotted,
            ),
            (f"{archive}/playing_metrics.png",),
        ),
        Step("playing summarize", (PYTHON, "results/archive/summarize.py", playing), table_in=f"{archive}/README.md"),
        Step(
            "playing pilot table",
            (
                PYTHON,
                "results/archive/pilot_table.py",
                f"{archive}/playing/Playing-v0__sac__0",
                f"{archive}/playing_pilot/*",
            ),
            table_in=f"{archive}/README.md",
        ),
        Step("state pilot report", _report("results/state/pilot"), ("results/state/pilot/summary.md",)),
        Step(
            "state pilot table",
            (PYTHON, "results/state/state_table.py", "results/state/pilot", "--out", "results/state/pilot/table.md"),
            ("results/state/pilot/table.md",),
        ),
        Step("opening v3 report", _report("results/opening_v3"), ("results/opening_v3/summary.md",)),
        Step("playing v3 report", _report("results/playing_v3"), ("results/playing_v3/summary.md",)),
        Step(
            "playing v3 heat maps",
            (
                PYTHON,
                "results/state/heatmap_figures.py",
                "results/playing_v3",
                "--out",
                "results/playing_v3/heatmaps.png",
                "--table",
                "results/playing_v3/hand_range.csv",
            ),
            ("results/playing_v3/heatmaps.png", "results/playing_v3/hand_range.csv"),
        ),
        Step(
            "opening v3 table",
            (
                PYTHON,
                "results/state/state_table.py",
                "results/opening_v3",
                "--task",
                "opening",
                "--out",
                "results/opening_v3/table.md",
            ),
            ("results/opening_v3/table.md",),
        ),
        Step(
            "opening v3 lambda report", _report("results/opening_v3_lambda"), ("results/opening_v3_lambda/summary.md",)
        ),
        Step(
            "opening v3 lambda table",
            (
                PYTHON,
                "results/state/state_table.py",
                "results/opening_v3_lambda",
                "--task",
                "opening",
                "--out",
                "results/opening_v3_lambda/table.md",
            ),
            ("results/opening_v3_lambda/table.md",),
        ),
        Step(
            "opening v3 lambda ablation",
            (
                PYTHON,
                "results/state/state_table.py",
                *(
                    f"results/opening_v3/OpeningState-v3__{method}__{seed}"
                    for method in ("sac", "toc")
                    for seed in range(3)
                ),
                "results/opening_v3_lambda",
                "--task",
                "opening",
                "--out",
                "results/opening_v3_lambda/ablation.md",
            ),
            ("results/opening_v3_lambda/ablation.md",),
        ),
        Step(
            "minigrid table",
            (PYTHON, "results/minigrid/table.py", "results/minigrid"),
            ("results/minigrid/table.md", "results/minigrid/runs.csv"),
        ),
        Step("state grid report", _report("results/state/opening"), ("results/state/opening/summary.md",)),
        Step(
            "state grid table",
            (
                PYTHON,
                "results/state/state_table.py",
                "results/state/opening",
                "--task",
                "opening",
                "--out",
                "results/state/opening/table.md",
            ),
            ("results/state/opening/table.md",),
        ),
        *(
            Step(
                f"intrinsic_scale {name}",
                (
                    PYTHON,
                    "results/intrinsic_scale/intrinsic_scale.py",
                    "--summarize",
                    f"results/intrinsic_scale/{name}",
                ),
                table_in="results/README.md",
            )
            for name in ("intrinsic_scale.csv", "intrinsic_scale_normalize.csv")
        ),
        *(
            Step(
                f"classic_control {name}",
                (PYTHON, "results/classic_control/run.py", "--table", "--out", f"results/classic_control/{name}"),
                table_in="results/classic_control/README.md",
            )
            for name in ("mountaincar", "mountaincar_dqn", "mountaincar_dqn_rule")
        ),
    ]


def shown(step: Step) -> str:
    """The step's command as the READMEs give it."""
    return " ".join(shlex.quote(part) if "*" not in part else part for part in step.command)


def _expand(command: tuple[str, ...], cwd: Path) -> list[str]:
    expanded = [sys.executable if command[0] == PYTHON else command[0]]
    for part in command[1:]:
        if any(char in part for char in "*?["):
            matches = sorted(os.path.relpath(path, cwd) for path in glob.glob(os.path.join(cwd, part)))
            if not matches:
                raise SystemExit(f"{part}: no such files")
            expanded += matches
        else:
            expanded.append(part)
    return expanded


def scratch_copy(root: Path, scratch: Path) -> None:
    """Copy what the steps read and write (``results/`` and :data:`EXTRA_INPUTS`) from ``root`` to ``scratch``."""
    shutil.copytree(root / "results", scratch / "results", ignore=shutil.ignore_patterns("__pycache__"))
    for name in EXTRA_INPUTS:
        if (root / name).exists():
            (scratch / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(root / name, scratch / name)


def _compare(made: Path, committed: Path) -> str:
    if not made.exists():
        return "not written"
    if not committed.exists():
        return "not committed"
    new, old = made.read_bytes(), committed.read_bytes()
    if new == old:
        return "same"
    if new.startswith(b"\x89PNG") and old.startswith(b"\x89PNG"):
        size = [f"{int.from_bytes(data[16:20], 'big')}x{int.from_bytes(data[20:24], 'big')}" for data in (new, old)]
        return f"differs: PNG {size[0]} px against the committed {size[1]}"
    try:
        new_lines, old_lines = new.decode().splitlines(), old.decode().splitlines()
    except UnicodeDecodeError:
        return f"differs: {len(new)} bytes against {len(old)}"
    removed = added = 0
    first = None
    for tag, low, high, new_low, new_high in difflib.SequenceMatcher(None, old_lines, new_lines).get_opcodes():
        if tag != "equal":
            removed, added = removed + high - low, added + new_high - new_low
            first = low + 1 if first is None else first
    if first is None:
        return "differs: the same lines, other line ends or final newline"
    return f"differs: -{removed} +{added} of the committed {len(old_lines)} lines (the first at line {first})"


def run(selected: list[Step], root: Path = REPO, check: bool = False, show: bool = False) -> list[Outcome]:
    """
    Run ``selected`` in a scratch copy of ``root`` (the repository) and compare their outputs with ``root``'s.

    :param check: only compare; else copy every output that differs (or is new) back into ``root``
    :param show: print the tables the table steps print
    :return: one :class:`Outcome` per step
    """
    outcomes = []
    environment = {**os.environ, "MPLBACKEND": "Agg"}
    environment["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), environment.get("PYTHONPATH")]))
    with tempfile.TemporaryDirectory(prefix="regenerate-") as folder:
        scratch = Path(folder)
        scratch_copy(root, scratch)
        for step in selected:
            print("$", shown(step), flush=True)
            done = subprocess.run(
                _expand(step.command, scratch), cwd=scratch, env=environment, capture_output=True, text=True
            )
            if done.returncode != 0:
                sys.stderr.write(done.stdout[-2000:] + done.stderr[-4000:])
                raise SystemExit(f"{step.name}: exit {done.returncode}")
            outcome = Outcome(step)
            for output in step.outputs:
                status = _compare(scratch / output, root / output)
                outcome.outputs[output] = status
                if not check and status != "same" and status != "not written":
                    (root / output).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(scratch / output, root / output)
            if step.table_in is not None:
                shown_lines = {line.strip() for line in (root / step.table_in).read_text().splitlines()}
                rows = [line.strip() for line in done.stdout.splitlines() if line.strip().startswith("|")]
                outcome.rows = len(rows)
                outcome.missing = [row for row in rows if row not in shown_lines]
                if show:
                    print(done.stdout)
            outcomes.append(outcome)
            for output, status in outcome.outputs.items():
                if status != "same":
                    written = "" if check or status == "not written" else " (written)"
                    print(f"    {output}: {status}{written}")
            if step.table_in is not None:
                print(
                    f"    {outcome.rows - len(outcome.missing)} of {outcome.rows} table rows found in {step.table_in}"
                )
                for row in outcome.missing:
                    print(f"      not found: {row if len(row) <= 150 else row[:147] + '...'}")
    return outcomes


def summary(outcomes: list[Outcome], check: bool) -> str:
    files = [status for outcome in outcomes for status in outcome.outputs.values()]
    same = sum(status == "same" for status in files)
    tables = [outcome for outcome in outcomes if outcome.step.table_in is not None]
    rows = sum(outcome.rows for outcome in tables)
    found = rows - sum(len(outcome.missing) for outcome in tables)
    written = "" if check or same == len(files) else f" (the other {len(files) - same} written back)"
    text = f"{len(outcomes)} steps: {same} of {len(files)} output files made the committed bytes{written}"
    return text + (f"; {found} of {rows} printed table rows found in their READMEs" if tables else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare with the committed outputs, write nothing")
    parser.add_argument("--list", action="store_true", help="print the commands, run nothing")
    parser.add_argument("--only", nargs="+", default=None, help="the steps whose name contains one of these words")
    parser.add_argument("--show", action="store_true", help="print the tables the table steps print")
    args = parser.parse_args()
    selected = steps()
    if args.only:
        selected = [step for step in selected if any(word in step.name for word in args.only)]
        if not selected:
            parser.error(f"no step's name contains {args.only}")
    if args.list:
        for step in selected:
            print(f"[{step.name}] {shown(step)}")
        return
    outcomes = run(selected, check=args.check, show=args.show)
    print(summary(outcomes, args.check))
    if args.check and not all(outcome.reproduced for outcome in outcomes):
        sys.exit(1)


if __name__ == "__main__":
    main()
