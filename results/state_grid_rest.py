"""
The rest of the registered state grid (``results/state_opening.yaml``, issue 30) after the machine that held its
run folders was replaced, in the issue's order: SAC and ToC first, then ICM.

On 2026-12-21 ``/work/runs`` was gone, with ToC seed 0 at about 480k of its 1M steps and ICM seed 0 at about 70k.
SAC seed 0 had finished and its files are in ``results/state/opening/``; its run folder and final model went with
the machine, so ``sb3-toc sweep results/state_opening.yaml`` would train it again. This script reads the same
registered grid file, leaves out the runs whose files are committed (:data:`COMMITTED`), and hands the rest to the
sweep loop of ``sb3_toc.lab.sweep`` (Ray, two at a time, checkpoints, resumes, retries) in :data:`ORDER`. The
settings, run folders and names are the grid file's; only the order of the runs differs from the registered
seed-major one, and no run of the new order had finished when it was chosen. The runs left train on ``main``'s code
frozen in its own clone: at 4927928 from 2026-12-21, at d844b31 (the same training code; 4927928 never landed) from
2026-12-22 06:53 (``results/state/README.md``, "Session of 2026-12-21" and "Session of 2026-12-22, 06:53 on").

Run it, resume it (it skips finished runs and resumes the others) and stop it at a session's end:

.. code-block:: bash

    cd /work/grid-main
    nohup .venv/bin/python results/state_grid_rest.py >> /work/runs/state_grid.log 2>&1 &
    .venv/bin/sb3-toc stop /work/runs/state/state_opening   # a checkpoint at each run's next episode end

``--dry-run`` lists the runs in their order with their state.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

sweeps = importlib.import_module("sb3_toc.lab.sweep")  # the module (sb3_toc.lab.sweep, the attribute, is its function)

GRID_FILE = Path(__file__).resolve().parent / "state_opening.yaml"
#: Runs whose files are committed under results/state/opening/ although their run folders are lost.
COMMITTED = ("OpeningState-v2__sac__0",)
#: The issue's order ("SAC and ToC first, then ICM"), seed by seed.
ORDER = (
    "OpeningState-v2__toc__0",
    "OpeningState-v2__sac__1",
    "OpeningState-v2__toc__1",
    "OpeningState-v2__sac__2",
    "OpeningState-v2__toc__2",
    "OpeningState-v2__icm__0",
    "OpeningState-v2__icm__1",
    "OpeningState-v2__icm__2",
)


def ordered_runs(plan: sweeps.Sweep) -> list[sweeps.SweepRun]:
    """
    :param plan: the registered grid (:data:`GRID_FILE`, read by ``load_sweep``)
    :return: its runs in :data:`ORDER`, without :data:`COMMITTED`
    :raises ValueError: if the grid's runs are not exactly :data:`ORDER` and :data:`COMMITTED`
    """
    by_name = {run.name: run for run in plan.runs}
    expected = set(ORDER) | set(COMMITTED)
    if set(by_name) != expected:
        raise ValueError(
            f"the grid has the runs {sorted(by_name)}, this script orders {sorted(expected)}: update ORDER"
        )
    return [by_name[name] for name in ORDER]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--max-concurrent", type=int, default=2, help="at most this many runs at a time")
    parser.add_argument("--dry-run", action="store_true", help="list the runs in their order, train nothing")
    args = parser.parse_args()

    plan = sweeps.load_sweep(GRID_FILE)
    runs = ordered_runs(plan)
    finished = {run.name: run.finished() for run in runs}
    for run in runs:
        print(f"{run.name}: {run.spec.total_steps:,} env steps ({run.status(finished[run.name])})")
    print(f"left out, committed under results/state/opening/: {', '.join(COMMITTED)}")
    if args.dry_run:
        return
    plan.runs = runs  # the progress line counts these runs only
    result = sweeps.SweepResult(plan.folder)
    result.skipped = [run.name for run in runs if finished[run.name]]
    todo = [run for run in runs if not finished[run.name]]
    if todo:
        sweeps._run_on_ray(plan, todo, result, None, args.max_concurrent, 60.0, print)
    sweeps._write_report(plan, print)
    if result.failed:
        raise SystemExit(f"failed: {result.failed}")


if __name__ == "__main__":
    main()
