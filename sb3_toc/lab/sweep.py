"""
Sweeps on Ray: a grid of two-phase runs from one file, on this machine or a cluster, resumable.

.. code-block:: yaml

    name: playing            # the sweep's folder under logdir
    logdir: runs/sweeps
    grid:                    # the cross product of these lists
      env: [MiniTouch/Playing-v1]
      method: [sac, toc-pure, toc, icm]
      seed: [0, 1, 2]
    explore_steps: 30000     # any other `sb3-toc train` option, by its long name with _ for -
    total_steps: 30000
    preset: cpu
    set:                     # the --set overrides
      callback.refresh_freq: 1000
    checkpoint_freq: 5000
    keep_checkpoint: false   # remove each run's checkpoint/ once it has finished (up to 0.7 GB each at the cpu preset)

``sb3-toc sweep GRID.yaml [--address ADDRESS] [--max-concurrent N] [--done DIR] [--dry-run]`` or :func:`sweep`.
Every key of ``grid`` takes a list (``env``, ``algo``, ``method``, ``seed``, ``forward_weight``, ``features``,
``explore_steps``, ...; ``set`` takes a mapping of lists: ``set: {sac.batch_size: [64, 128]}``). Each grid point is one
run folder ``<logdir>/<name>/<env>__<method>__<seed>`` (``sb3-toc train``'s name, ``<env>__<algo>-<method>__<seed>``
for another algorithm than SAC), followed by ``__<key>=<value>`` for the
other grid keys with more than one value. A grid file is YAML, or JSON when its name ends in ``.json``; an error in
it is one line naming the file, and the line and column where the reader tells them (:mod:`sb3_toc.lab.grid_file`).

``resources`` (default ``{cpus: 1, gpus: 0}``) is what each run asks Ray for: ``cpus``, ``gpus``, ``memory`` (bytes)
and custom resources by name; PyTorch gets as many threads as CPUs (``torch.num_threads``, unless ``set`` gives it).
Runs that no node can hold are refused before any run starts (:mod:`sb3_toc.lab.resources`).

Each run is one Ray task, retried from its checkpoint when its worker dies (``max_retries``, default 3: a killed
process, a lost node); a run that raises (a bad value found late, a NaN) is reported and not retried, and the
others go on. A sweep started again with the same file skips the finished runs (``final/model.zip``), resumes the
unfinished ones from their checkpoints (their ``metrics.csv`` and TensorBoard logs stay one timeline) and starts
the rest. ``sb3-toc stop <logdir>/<name>`` (:func:`sb3_toc.lab.request_stop`) stops a sweep without losing steps:
each running run writes its checkpoint at its next episode end and stops, and no run is started after it; the
sweep reports them (:attr:`SweepResult.stopped`, :attr:`SweepResult.not_started`) and the same command goes on.

``--done DIR`` (``sweep(..., done=DIR)``) also skips the runs already committed to the results folder ``DIR``, so
that a machine without the sweep's folder goes on where the repository stands. A run is committed when
``DIR/<run folder name>`` holds its ``config.json``, its ``metrics.csv`` and the ``evaluation.json`` of its final
model (``"model": "final/model.zip"``): what ``results/state/collect_runs.py`` copies from a finished run (never its
checkpoints). ``metrics.csv`` alone cannot tell, as its last row is the last finished episode, short of the total
steps by the episode under way at the end. A ``config.json`` there of another configuration than the grid point's
(compared as a resume compares them) is an error naming both folders, before any run starts. ``--dry-run`` lists
the committed runs as skipped, and says what a folder of a run's name lacks; the progress counts committed runs
as done and the report includes them (from ``DIR``).

Everything (keys, values, every point's configuration, a changed file over existing run folders, the resources
against the nodes) is checked before the first run starts. A progress line comes every ``--progress-interval``
seconds (a second to a day; a minute by default). At the end the sweep writes ``summary.csv`` / ``summary.md``
(:mod:`sb3_toc.lab.report`) and ``learning_curves.png`` (with matplotlib) into its folder.

Needs the ``sweep`` extra (``pip install -e ".[sweep]"``: ray, pyyaml, rliable).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_toc.lab.phases import RunStopped
from sb3_toc.lab.resources import check_resources, cluster_nodes, cluster_words, dry_run_resources
from sb3_toc.lab.run_folder import (
    CONFIG_FILE,
    StopRequests,
)
from sb3_toc.lab.sweep_plan import (
    RUN_OPTIONS,
    SWEEP_OPTIONS,
    Sweep,
    SweepRun,
    last_logged_step,
    load_sweep,
)

__all__ = [
    "PROGRESS_INTERVALS",
    "RUN_OPTIONS",
    "SWEEP_OPTIONS",
    "Sweep",
    "SweepResult",
    "SweepRun",
    "last_logged_step",
    "load_sweep",
    "sweep",
]

#: The accepted seconds between progress lines (``--progress-interval``): from a second to a day.
PROGRESS_INTERVALS = (1.0, 86_400.0)


@dataclass
class SweepResult:
    """
    What a sweep did: the runs finished before (in its folder), those committed to the results folder ``done`` (and
    not finished in its folder), those it trained, those that failed (name -> error), those that stopped on request
    (``sb3-toc stop``) and those it did not start because of that request.
    """

    folder: Path
    skipped: list[str] = field(default_factory=list)
    committed: list[str] = field(default_factory=list)
    trained: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    stopped: list[str] = field(default_factory=list)
    not_started: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """:return: whether every run is finished"""
        return not (self.failed or self.stopped or self.not_started)


def _train_run(run: SweepRun) -> tuple[str, int]:
    """The Ray task: train (or resume) one run folder; :return: ``"finished"`` or ``"stopped"``, and its env steps."""
    resume = (run.run_dir / CONFIG_FILE).exists()
    try:
        model = run.trainer().train(resume=resume)
    except RunStopped as stopped:
        return "stopped", stopped.num_timesteps
    return "finished", int(model.num_timesteps)


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    minutes = round(seconds / 60)
    return f"{minutes // 60}h{minutes % 60:02d}m" if minutes >= 60 else f"{minutes}m"


def _steps(sweep: Sweep, committed: Collection[str], logged: bool) -> int:
    """:return: the env steps of the sweep's runs so far (a committed run's all; ``logged``: to the last episode)"""
    return sum(
        run.spec.total_steps if run.name in committed else run.steps_logged() if logged else run.steps_done()
        for run in sweep.runs
    )


def _progress(
    sweep: Sweep, done: int, committed: Collection[str], start_steps: int, start_time: float, width: int = 20
) -> str:
    # Per episode rather than per checkpoint, so that the rate and the time left do not jump at each checkpoint.
    steps = _steps(sweep, committed, logged=True)
    rate = (steps - start_steps) / max(time.monotonic() - start_time, 1e-9)
    left = (sweep.total_steps - steps) / rate if rate > 0 else math.inf
    filled = int(width * steps / max(sweep.total_steps, 1))
    return (
        f"[{'#' * filled}{'-' * (width - filled)}] {done}/{len(sweep.runs)} runs, {steps:,}/{sweep.total_steps:,} "
        f"env steps, about {_duration(left)} left"
    )


def sweep(
    grid: str | Path | Mapping[str, Any],
    address: str | None = None,
    max_concurrent: int | None = None,
    dry_run: bool = False,
    progress_interval: float = 60.0,
    print_fn: Callable[[str], None] = print,
    done: str | Path | None = None,
) -> SweepResult:
    """
    Run a grid of two-phase runs on Ray (see the module docstring).

    .. code-block:: python

        result = sb3_toc.lab.sweep("results/archive/playing.yaml", max_concurrent=2)
        assert result.ok

    :param grid: the grid file (YAML, or JSON for a ``.json`` file) or its mapping
    :param address: a Ray cluster's address (``ray start --head`` prints it; ``"auto"``: the cluster this machine
        belongs to); ``None``: a local Ray with this machine's CPUs (or the cluster of ``RAY_ADDRESS``, as for Ray)
    :param max_concurrent: at most this many runs at a time (``None``: as many as Ray's resources allow)
    :param dry_run: list the runs and their env steps, check the resources each run asks for against this machine
        (a local Ray's) or the Ray this process is connected to (given an ``address``, the sweep checks that cluster's
        nodes as it starts), and return without training
    :param progress_interval: seconds between progress lines, within :data:`PROGRESS_INTERVALS` (a second to a day)
    :param print_fn: where the lines go
    :param done: a results folder: skip the runs committed there too (:meth:`SweepRun.committed_in`)
    :return: what was skipped, trained and failed
    :raises FileNotFoundError: if ``done`` is not a folder
    :raises ValueError: for a bad grid or ``progress_interval``, a run committed to ``done`` with another
        configuration, or resources that no node has (:func:`~sb3_toc.lab.resources.check_resources`; no run is
        started)
    :raises ConnectionError: if Ray cannot start a local node or reach ``address`` (no run is started)
    """
    shortest, longest = PROGRESS_INTERVALS
    if (
        isinstance(progress_interval, bool)
        or not isinstance(progress_interval, (int, float))
        or not shortest <= progress_interval <= longest
    ):
        raise ValueError(
            f"progress_interval (--progress-interval) must be a number of seconds from {shortest:g} to {longest:g} "
            f"(a day), got {progress_interval!r}"
        )
    if max_concurrent is not None and (isinstance(max_concurrent, bool) or max_concurrent < 1):
        raise ValueError(f"max_concurrent must be a positive integer or None, got {max_concurrent!r}")
    done = None if done is None else Path(done)
    if done is not None and not done.is_dir():
        raise FileNotFoundError(
            f"the results folder {done} (--done) is not a folder: give the folder the grid's finished runs are "
            f"committed to (commit it with the grid's plan before the first run, so that it exists in every clone)"
        )
    plan = load_sweep(grid)
    result = SweepResult(plan.folder)
    todo = []
    for run in plan.runs:
        finished = run.finished()
        committed, why = run.committed_in(done) if done is not None else (False, "")
        if dry_run:
            status = run.status(finished)
            if committed and not finished:
                status = f"{why}: skipped"
            elif why and not committed:
                status += f"; not committed: {why}"
            print_fn(f"{run.name}: {run.spec.total_steps:,} env steps ({status})")
        if finished:
            result.skipped.append(run.name)
        elif committed:
            result.committed.append(run.name)
        else:
            todo.append(run)
    in_done = f"{len(result.committed)} committed in {done}, " if done is not None else ""
    print_fn(
        f"sweep {plan.name}: {len(plan.runs)} runs, {plan.total_steps:,} env steps in {plan.folder} "
        f"({len(result.skipped)} finished, {in_done}{len(todo)} to train)"
    )
    if dry_run:
        if todo:
            print_fn(dry_run_resources(plan.resources, address))
        return result
    if todo:
        _run_on_ray(plan, todo, result, address, max_concurrent, progress_interval, print_fn)
    _write_report(plan, [done / name for name in result.committed] if done is not None else [], print_fn)
    return result


def _run_on_ray(
    plan: Sweep,
    todo: list[SweepRun],
    result: SweepResult,
    address: str | None,
    max_concurrent: int | None,
    progress_interval: float,
    print_fn: Callable[[str], None],
) -> None:
    try:
        import ray
    except ImportError as error:
        raise ImportError('sweeps run on Ray: pip install -e ".[sweep]"') from error
    started_ray = not ray.is_initialized()
    if started_ray:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level="WARNING")
        except Exception as error:  # Ray raises a bare Exception when its local node does not start in time
            where = "start a local Ray node" if address is None else f"connect to the Ray cluster at {address!r}"
            raise ConnectionError(
                f"could not {where} ({type(error).__name__}: {error}); no run was started. On a busy machine a "
                "local node can time out at startup: run the same command again, or start a node once with "
                "`ray start --head` and pass --address auto"
            ) from error
    try:
        check_resources(plan.resources, cluster_nodes(ray), cluster_words(address, connected=not started_ray))
        plan.folder.mkdir(parents=True, exist_ok=True)
        task = ray.remote(**plan.task_options())(_train_run)
        queue, pending = list(todo), {}
        start_time, start_steps = time.monotonic(), _steps(plan, result.committed, logged=False)  # where runs resume
        stop_requests = StopRequests((plan.folder,))  # the requests made from here on
        done = len(result.skipped) + len(result.committed)
        while queue or pending:
            request = stop_requests.pending() if queue else None
            if request is not None:
                result.not_started.extend(run.name for run in queue)
                print_fn(f"stop requested ({request}): {len(queue)} run(s) not started")
                queue.clear()
            while queue and (max_concurrent is None or len(pending) < max_concurrent):
                run = queue.pop(0)
                pending[task.remote(run)] = run
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=progress_interval)
            for ref in ready:
                run = pending.pop(ref)
                done += 1
                try:
                    status, steps = ray.get(ref)
                except Exception as error:  # the run's error (RayTaskError) or a worker lost beyond max_retries
                    cause = getattr(error, "cause", None) or error
                    result.failed[run.name] = f"{type(cause).__name__}: {cause}"
                    print_fn(f"FAILED {run.name}: {result.failed[run.name]}")
                    continue
                if status == "stopped":
                    result.stopped.append(run.name)
                    print_fn(f"stopped {run.name} at step {steps:,} (on request; its checkpoint holds every step)")
                else:
                    result.trained.append(run.name)
                    print_fn(f"finished {run.name}: {steps:,} env steps")
            print_fn(_progress(plan, done, result.committed, start_steps, start_time))
    finally:
        if started_ray:
            ray.shutdown()


def _write_report(plan: Sweep, committed: list[Path], print_fn: Callable[[str], None]) -> None:
    """The summary of the finished and the committed runs, and their learning curves when matplotlib is there."""
    from sb3_toc.lab.report import report

    finished = [run.run_dir for run in plan.runs if run.finished()] + committed
    if not finished:
        return
    csv_path, md_path = report(finished, out_dir=plan.folder)
    print_fn(f"wrote {csv_path} and {md_path}")
    try:
        from sb3_toc.lab.report import report_figure

        print_fn(f"wrote {report_figure(finished, out_dir=plan.folder)}")
    except ImportError:
        print_fn('no learning curves: matplotlib is not installed (pip install -e ".[plots]")')
