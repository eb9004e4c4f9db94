"""
Branches: a downstream phase trained again from another run's switch with other downstream settings, without
exploring again.

The paper's exploration does not depend on the downstream task or its settings: only ``adapt.ent_coef``,
``adapt.learning_rate`` and the downstream length change what happens after the switch. :func:`branch_run` makes a
new run folder from a finished exploration (``switch/`` of ``source``): the same ``config.json`` but for the
downstream settings given, the switch files (hard links where the file system has them), the exploration's rows
of ``metrics.csv`` and its TensorBoard events; then trains the downstream phase there, as :meth:`TwoPhaseRun.train`
with ``resume=True`` goes on from a switch. A branch with no change trains what the source trained after its
switch (same seed; ``tests/test_sb3_toc_branch.py``). A branch is an ordinary run folder: it resumes, evaluates
and reports as any other; ``branch.json`` records where it came from.

    sb3-toc branch runs/opening/Opening-v1__toc__0 --set adapt.ent_coef=auto --set adapt.learning_rate=3e-4
"""

from __future__ import annotations

import json
import shutil
import warnings
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_toc.lab.evaluation import load_run_spec
from sb3_toc.lab.phases import TwoPhaseRun
from sb3_toc.lab.provenance import VERSIONS_FILE, read_versions
from sb3_toc.lab.run_folder import (
    CHECKPOINT,
    CONFIG_FILE,
    FINAL,
    METRICS_FILE,
    SWITCH,
    check_metrics,
    copy_checkpoint,
    is_complete,
    rewind_metrics,
    verify_checkpoint,
)
from sb3_toc.lab.spec import RunSpec, option_suffix

#: The file of a branch that names its source run and the switch it started from.
BRANCH_FILE = "branch.json"
#: What a branch may change: the settings that act after the switch only.
BRANCH_GROUP = "adapt"


def branch_name(source: str | Path, overrides: Mapping[str, Any], total_steps: int | None = None) -> str:
    """:return: the default folder name: the source's, then ``__<key>=<value>`` for each change (as sweeps name them)"""
    changes = dict(overrides)
    if total_steps is not None:
        changes["total_steps"] = total_steps
    return "__".join([Path(source).name, *(option_suffix(key, value) for key, value in sorted(changes.items()))])


def branch_spec(source: str | Path, overrides: Mapping[str, Any], total_steps: int | None = None) -> RunSpec:
    """
    :param source: a run folder whose exploration has finished
    :param overrides: ``adapt.*`` values to change
    :param total_steps: env steps of both phases (``None``: the source's)
    :return: the branch's definition: the source's, with the changes
    :raises ValueError: for a key outside ``adapt`` or a ``total_steps`` not above the exploration's steps
    """
    spec = load_run_spec(source)
    outside = sorted(key for key in overrides if key.split(".")[0] != BRANCH_GROUP)
    if outside:
        raise ValueError(
            f"a branch can change only the downstream settings ({BRANCH_GROUP}.*), got {outside}: the exploration "
            f"it starts from was made with the source's other settings; train a new run to change them"
        )
    if total_steps is not None and (
        isinstance(total_steps, bool) or not isinstance(total_steps, int) or total_steps <= spec.explore_steps
    ):
        raise ValueError(
            f"total_steps must be an integer above the exploration's {spec.explore_steps} steps, got {total_steps!r}"
        )
    return replace(
        spec,
        overrides={**spec.overrides, **overrides},
        total_steps=spec.total_steps if total_steps is None else total_steps,
    )


def branch_run(
    source: str | Path,
    run_dir: str | Path,
    overrides: Mapping[str, Any],
    total_steps: int | None = None,
    resume: bool = False,
    **run_kwargs: Any,
) -> BaseAlgorithm:
    """
    Make ``run_dir`` a branch of ``source`` at its switch and train its downstream phase (see the module docstring).

    :param source: a run folder whose exploration has finished (it holds a complete ``switch/``)
    :param run_dir: the new run folder (must not exist, unless ``resume``)
    :param overrides: ``adapt.*`` values to change, e.g. ``{"adapt.ent_coef": "auto"}``
    :param total_steps: env steps of both phases (``None``: the source's)
    :param resume: go on with a branch made earlier in ``run_dir`` (its configuration must be this branch's)
    :param run_kwargs: arguments of :class:`TwoPhaseRun` (``device``, ``checkpoint_freq``, ``progress_bar``, ...)
    :return: the trained model
    :raises FileNotFoundError: if ``source`` has no finished exploration, or ``resume`` and ``run_dir`` holds no run
    :raises FileExistsError: if ``run_dir`` exists and ``resume`` is false
    :raises ValueError: as :func:`branch_spec`, or if resuming a folder that is another branch or run
    """
    source, run_dir = Path(source), Path(run_dir)
    spec = branch_spec(source, overrides, total_steps)
    run = TwoPhaseRun(spec, run_dir, **run_kwargs)
    if resume:
        return _train_from_switch(run)
    if not is_complete(source / SWITCH):
        raise FileNotFoundError(
            f"{source / SWITCH} is missing or incomplete: the source's exploration has not finished; resume it first"
        )
    if run_dir.exists():
        raise FileExistsError(f"{run_dir} already exists: choose another folder, or pass resume to go on with it")
    run.validate()
    # Sizes and checksums, before anything is made.
    state = verify_checkpoint(source / SWITCH, run.uses_curiosity, run.replay_buffer)
    check_metrics(source / METRICS_FILE, int(state["metrics_rows"]))  # the rows the branch copies
    read_versions(source)  # the record the branch's file begins with
    partial = run_dir.with_name(run_dir.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)  # left by a branch killed while it was being made
    try:
        _make_branch(source, partial, spec, state, overrides, run.config)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)  # a full disk, a kill: no half-made copy left
        raise
    partial.rename(run_dir)
    try:
        return _train_from_switch(run)
    except Exception:
        if not any((run_dir / name).exists() for name in (CHECKPOINT, FINAL)):
            # Nothing trained yet (the switch did not load, the env failed, ...): leave no half-made branch, so
            # that the same command can be run again once the cause is fixed.
            shutil.rmtree(run_dir, ignore_errors=True)
        raise


def _make_branch(
    source: Path,
    partial: Path,
    spec: RunSpec,
    state: Mapping[str, Any],
    overrides: Mapping[str, Any],
    config: Mapping[str, Any],
) -> None:
    """Fill ``partial`` with the branch's files: the source's switch, metrics to the switch, provenance, events."""
    partial.mkdir(parents=True)
    copy_checkpoint(source / SWITCH, partial / SWITCH)
    shutil.copyfile(source / METRICS_FILE, partial / METRICS_FILE)
    if (source / VERSIONS_FILE).exists():
        shutil.copyfile(source / VERSIONS_FILE, partial / VERSIONS_FILE)  # the code of the exploration it reuses
    rewind_metrics(partial / METRICS_FILE, int(state["metrics_rows"]))
    if (source / "tb").is_dir():
        shutil.copytree(source / "tb", partial / "tb")  # the adapt phase's events are purged when it starts
    (partial / BRANCH_FILE).write_text(
        json.dumps(
            {
                "source": str(source),
                "switch_step": int(state["num_timesteps"]),
                "overrides": dict(overrides),
                "total_steps": spec.total_steps,
            },
            indent=2,
            sort_keys=True,
        )
        + "\n"
    )
    (partial / CONFIG_FILE).write_text(json.dumps(config, indent=2, sort_keys=True))


def _train_from_switch(run: TwoPhaseRun) -> BaseAlgorithm:
    with warnings.catch_warnings():
        # Starting the downstream phase from switch/ is what a branch is for, not a lost checkpoint.
        warnings.filterwarnings("ignore", message=".*has no checkpoint: resuming the downstream phase from")
        return run.train(resume=True)
