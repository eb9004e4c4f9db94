"""
The files of a run folder (see :mod:`sb3_toc.lab`) and what keeps them trustworthy.

- **Checkpoints** are written into ``<name>.partial/``, with ``state.json`` written last as the mark
  of a complete folder (the size and SHA-256 of every file in it, the phase, the step counter, the number of
  ``metrics.csv`` rows, the replay buffer's position and the SAC update count at that step), then renamed over
  ``<name>/``. A run killed at any moment
  leaves one complete checkpoint: :func:`find_checkpoint` takes ``checkpoint/``, or where a kill fell
  between the two renames, the complete ``checkpoint.partial/`` or ``checkpoint.old/``.
- :func:`verify_checkpoint` checks a checkpoint's files against its ``state.json`` (sizes and checksums) before
  anything is loaded; every file that cannot be read raises :class:`RunFolderError`, one line naming the file
  and what to do.
- :func:`rewind_metrics` cuts ``metrics.csv`` back to the rows of the checkpoint a run resumes from,
  so that the steps after it, which the resumed run trains again, are not counted twice (and a row
  cut short by a kill is dropped).
- :class:`RunLock` holds an exclusive OS lock on the run folder while a process trains the run.
- :class:`RunFolder` puts these together for one run folder: its paths, checkpoints, lock, where a resume goes on
  (:meth:`RunFolder.resume_point`) and the rewind it needs.

The pieces live in :mod:`~sb3_toc.lab.run_files` (the files' names, reading and atomic writing, checksums),
:mod:`~sb3_toc.lab.checkpoint_files` (checkpoint folders), :mod:`~sb3_toc.lab.run_metrics` (``metrics.csv`` for a
resume) and :mod:`~sb3_toc.lab.run_lock` (the lock and the stop requests); this module gives them all by name.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_toc.lab.checkpoint_files import (
    copy_checkpoint,
    find_checkpoint,
    is_complete,
    verify_checkpoint,
    write_checkpoint,
)
from sb3_toc.lab.run_files import (
    BUFFER_FILE,
    CHECKPOINT,
    CONFIG_FILE,
    CURIOSITY_FILE,
    EVALUATION_FILES,
    FINAL,
    LOCK_FILE,
    METRICS_FILE,
    MODEL_FILE,
    OLD_SUFFIX,
    PARTIAL_SUFFIX,
    RANDOM_STATE_FILE,
    RUN_FILES,
    STATE_CHECKSUM,
    STATE_FILE,
    STOP_FILE,
    SWITCH,
    TENSORBOARD,
    VERSIONS_FILE,
    RunFolderError,
    evaluated_model,
    file_sha256,
    final_model,
    heatmap_file,
    is_finished,
    load_file,
    read_json,
    record_checksum,
    save_model_atomic,
    state_checksum,
    write_synced,
    write_text_atomic,
)
from sb3_toc.lab.run_lock import (
    RunLock,
    StopRequests,
    holds_runs,
    request_stop,
)
from sb3_toc.lab.run_metrics import (
    check_metrics,
    check_metrics_text,
    count_rows,
    rewind_metrics,
)

__all__ = [
    "BUFFER_FILE",
    "CHECKPOINT",
    "CONFIG_FILE",
    "CURIOSITY_FILE",
    "EVALUATION_FILES",
    "FINAL",
    "LOCK_FILE",
    "METRICS_FILE",
    "MODEL_FILE",
    "OLD_SUFFIX",
    "PARTIAL_SUFFIX",
    "PHASES",
    "RANDOM_STATE_FILE",
    "RUN_FILES",
    "STATE_CHECKSUM",
    "STATE_FILE",
    "STOP_FILE",
    "SWITCH",
    "TENSORBOARD",
    "VERSIONS_FILE",
    "ResumePoint",
    "RunFolder",
    "RunFolderError",
    "RunLock",
    "StopRequests",
    "check_metrics",
    "check_metrics_text",
    "copy_checkpoint",
    "count_rows",
    "evaluated_model",
    "file_sha256",
    "final_model",
    "find_checkpoint",
    "heatmap_file",
    "holds_runs",
    "is_complete",
    "is_finished",
    "load_file",
    "read_json",
    "record_checksum",
    "request_stop",
    "rewind_metrics",
    "save_model_atomic",
    "state_checksum",
    "verify_checkpoint",
    "write_checkpoint",
    "write_synced",
    "write_text_atomic",
]

#: The two phases of a run, in order (checkpoints and heat maps are per phase).
PHASES = ("explore", "adapt")


@dataclass(frozen=True)
class ResumePoint:
    """
    Where a resumed run goes on (:meth:`RunFolder.resume_point`).

    :param stage: ``"finished"`` (nothing to train), ``"start"`` (no checkpoint: from the start), ``"explore"``
        (from an exploration checkpoint), ``"switch"`` (the exploration has ended: the downstream phase from the
        switch files) or ``"adapt"`` (from a downstream checkpoint)
    :param checkpoint: the checkpoint folder it goes on from (``None`` for ``"finished"`` and ``"start"``)
    :param state: that checkpoint's verified ``state.json``
    """

    stage: str
    checkpoint: Path | None = None
    state: dict[str, Any] | None = None


class RunFolder:
    """
    A run folder: its paths, its checkpoints (written, found, verified, copied to ``switch/``, dropped), where a
    resume goes on and the rewind of the metrics it needs, and its lock. Knows files, not models: what goes into a
    checkpoint is the caller's ``write_files``.

    :param run_dir: the folder
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)

    def path(self, *parts: str) -> Path:
        """:return: a path inside the run folder"""
        return self.run_dir.joinpath(*parts)

    def lock(self) -> RunLock:
        """:return: the folder's lock (a context manager: one process trains a run)"""
        return RunLock(self.run_dir)

    def holds_run(self) -> bool:
        """:return: whether the folder holds a run (its ``config.json``)"""
        return self.path(CONFIG_FILE).exists()

    def refuse_fresh_start(self) -> None:
        """:raises FileExistsError: if the folder already holds a run, or the files of one without ``config.json``"""
        if self.holds_run():
            raise FileExistsError(
                f"{self.run_dir} already holds a run: pass resume=True (--resume) to continue it, or choose "
                f"another run folder"
            )
        leftovers = [name for name in RUN_FILES if self.path(name).exists()]
        if leftovers:
            raise FileExistsError(
                f"{self.run_dir} holds the files of a run ({leftovers}) but no {CONFIG_FILE}: choose another run "
                f"folder or empty this one"
            )

    def remove_failed_start(self, remove_folder: bool) -> bool:
        """
        After a fresh start failed before training began (a network or buffer too large to allocate, an env that
        cannot be made): if it wrote no checkpoint, remove the files it wrote, so that the folder does not block the
        corrected command ("already holds a run").

        :param remove_folder: the start made the folder: remove it too if nothing else is in it
        :return: whether the files were removed (``False``: a checkpoint was written; the run can be resumed)
        """
        if any(
            is_complete(self.path(name + suffix))
            for name in (CHECKPOINT, SWITCH)
            for suffix in ("", PARTIAL_SUFFIX, OLD_SUFFIX)
        ):
            return False
        for name in (CONFIG_FILE, VERSIONS_FILE, METRICS_FILE, *(heatmap_file(phase) for phase in PHASES), LOCK_FILE):
            self.path(name).unlink(missing_ok=True)
        for name in (TENSORBOARD, CHECKPOINT, CHECKPOINT + PARTIAL_SUFFIX, CHECKPOINT + OLD_SUFFIX):
            shutil.rmtree(self.path(name), ignore_errors=True)
        if remove_folder:
            with contextlib.suppress(OSError):  # not empty: the user's files stay
                self.run_dir.rmdir()
        return True

    def write_config(self, config: dict[str, Any]) -> None:
        """Write ``config.json`` (atomically)."""
        write_text_atomic(self.path(CONFIG_FILE), json.dumps(config, indent=2, sort_keys=True))

    def metrics_rows(self) -> int:
        """:return: the number of rows of ``metrics.csv`` (0 if there is none)"""
        return count_rows(self.path(METRICS_FILE))

    def checkpoint_state(self) -> dict[str, Any] | None:
        """:return: the latest checkpoint's ``state.json`` (phase, step counter, ...), ``None`` if there is none"""
        state = self.path(CHECKPOINT, STATE_FILE)
        return read_json(state) if state.exists() else None

    def write_checkpoint(self, write_files: Callable[[Path], None], state: dict[str, Any]) -> None:
        """Write the latest checkpoint atomically (:func:`write_checkpoint`)."""
        write_checkpoint(self.path(CHECKPOINT), write_files, state)

    def save_switch(self) -> None:
        """Make ``switch/`` a copy (hard links) of the latest checkpoint: the exploration has ended."""
        copy_checkpoint(self.path(CHECKPOINT), self.path(SWITCH))

    def drop_checkpoint(self) -> None:
        """Remove a finished run's ``checkpoint/`` (and what a kill between its renames left)."""
        if not is_finished(self.run_dir):
            return
        for name in (CHECKPOINT, CHECKPOINT + PARTIAL_SUFFIX, CHECKPOINT + OLD_SUFFIX):
            shutil.rmtree(self.path(name), ignore_errors=True)

    def resume_point(self, uses_curiosity: bool, explore_steps: int, replay_buffer: bool = True) -> ResumePoint:
        """
        Find where a resumed run goes on, checking the checkpoint it would read: a final model that is not whole is
        removed (with a warning), a checkpoint that a kill left between its renames is taken, ``switch/`` stands in
        for a missing checkpoint, and an exploration that ended at its last checkpoint gets its ``switch/``.

        :param uses_curiosity: whether the run explores with curiosity (see :func:`verify_checkpoint`)
        :param explore_steps: the run's exploration length
        :param replay_buffer: whether the run's algorithm has a replay buffer (see :func:`verify_checkpoint`)
        :raises RunFolderError: for a damaged checkpoint
        """
        final = final_model(self.run_dir)
        if is_finished(self.run_dir):
            return ResumePoint("finished")
        if final.exists():
            warnings.warn(
                f"{final} is not a whole model (cut short or garbled): it is removed and rebuilt from the latest "
                f"checkpoint",
                stacklevel=4,
            )
            final.unlink()
        checkpoint = find_checkpoint(self.run_dir)
        if checkpoint is None and is_complete(self.path(SWITCH)):
            checkpoint = self.path(SWITCH)
            warnings.warn(
                f"{self.run_dir} has no checkpoint: resuming the downstream phase from {SWITCH}/", stacklevel=4
            )
        if checkpoint is None:
            return ResumePoint("start")
        state = verify_checkpoint(checkpoint, uses_curiosity, replay_buffer)
        if state["phase"] == "adapt":
            return ResumePoint("adapt", checkpoint, state)
        if state["num_timesteps"] < explore_steps:
            return ResumePoint("explore", checkpoint, state)
        if checkpoint != self.path(SWITCH):
            self._ensure_switch(checkpoint, state)  # a copy of the checkpoint just verified
        return ResumePoint("switch", checkpoint, state)

    def _ensure_switch(self, checkpoint: Path, state: dict[str, Any]) -> None:
        """The exploration ended at ``checkpoint``: make ``switch/`` its copy unless it already is."""
        switch = self.path(SWITCH)
        if is_complete(switch) and read_json(switch / STATE_FILE) == dict(state):
            return
        copy_checkpoint(checkpoint, switch)

    def check_writable(self, state: dict[str, Any] | None) -> None:
        """
        Check, reading only, what a resume from ``state`` (``None``: from the start) goes on writing: ``metrics.csv``
        and its rows to keep (:func:`check_metrics`), the heat maps, ``versions.jsonl`` and the TensorBoard folder, so
        that a resume refused for one of them has written nothing.

        :raises RunFolderError: naming the file to fix
        """
        for name in (METRICS_FILE, VERSIONS_FILE, *(heatmap_file(phase) for phase in PHASES)):
            path = self.path(name)
            if path.exists() and not path.is_file():
                raise RunFolderError(f"{path} is not a file but a run writes it: remove it, or restore the file")
        tensorboard = self.path(TENSORBOARD)
        if tensorboard.exists() and not tensorboard.is_dir():
            raise RunFolderError(f"{tensorboard} is not a folder but a run writes TensorBoard events in it: remove it")
        check_metrics(self.path(METRICS_FILE), 0 if state is None else int(state["metrics_rows"]))

    def rewind(self, checkpoint: Path | None, state: dict[str, Any] | None = None) -> None:
        """
        Cut ``metrics.csv`` back to ``checkpoint`` (``None``: to the start) and restore its heat maps, so that the
        steps a resumed run trains again are not counted twice.
        """
        rows = 0 if state is None else int(state["metrics_rows"])
        dropped = rewind_metrics(self.path(METRICS_FILE), rows)
        where = "the start" if state is None else f"step {state['num_timesteps']}"
        if dropped:
            warnings.warn(
                f"resuming {self.run_dir} from {where}: dropped {dropped} rows of {METRICS_FILE} written after it",
                stacklevel=4,
            )
        later = PHASES if state is None else PHASES[PHASES.index(state["phase"]) :]
        for phase in later:
            heatmaps = self.path(heatmap_file(phase))
            saved = None if checkpoint is None else checkpoint / heatmap_file(phase)
            if saved is not None and saved.exists():
                shutil.copyfile(saved, heatmaps)
            elif heatmaps.exists():
                heatmaps.unlink()
