"""
Checkpoint folders: written atomically with their ``state.json`` last (:func:`write_checkpoint`), copied
(:func:`copy_checkpoint`), found where a kill left them (:func:`find_checkpoint`) and verified against their
``state.json`` before anything is loaded (:func:`verify_checkpoint`).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sb3_toc.lab.run_files import (
    BUFFER_FILE,
    CHECKPOINT,
    CURIOSITY_FILE,
    MODEL_FILE,
    OLD_SUFFIX,
    PARTIAL_SUFFIX,
    STATE_CHECKSUM,
    STATE_FILE,
    SWITCH,
    RunFolderError,
    file_sha256,
    read_json,
    state_checksum,
    write_synced,
)


def write_checkpoint(folder: Path, write_files: Callable[[Path], None], state: dict[str, Any]) -> None:
    """
    Write a checkpoint folder atomically: ``write_files(partial)`` fills ``<folder>.partial``, then
    ``state.json`` (``state`` plus the size of every file) marks it complete and it is renamed over ``folder``.

    :param folder: the checkpoint folder (e.g. ``<run_dir>/checkpoint``)
    :param write_files: writes the checkpoint's files into the folder it is given
    :param state: what ``state.json`` records besides the file sizes
    """
    partial = folder.with_name(folder.name + PARTIAL_SUFFIX)
    old = folder.with_name(folder.name + OLD_SUFFIX)
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    write_files(partial)
    paths = sorted(partial.iterdir())
    sizes = {path.name: path.stat().st_size for path in paths}
    _write_state(partial, {**state, "files": sizes, "sha256": {path.name: file_sha256(path) for path in paths}})
    shutil.rmtree(old, ignore_errors=True)
    if folder.exists():
        folder.rename(old)
    partial.rename(folder)
    shutil.rmtree(old, ignore_errors=True)


def copy_checkpoint(source: Path, destination: Path) -> None:
    """
    Make ``destination`` a complete copy of the checkpoint ``source`` (hard links where the file system
    has them, so that nothing is serialised twice and the copy outlives the source's later replacement),
    atomically: ``state.json`` last, then a rename.

    :param source: a complete checkpoint folder
    :param destination: the folder to create or replace
    """

    def link_files(partial: Path) -> None:
        for path in source.iterdir():
            if path.name != STATE_FILE:
                _link_or_copy(path, partial / path.name)

    state = read_json(source / STATE_FILE)
    kept = {key: value for key, value in state.items() if key not in ("files", "sha256", STATE_CHECKSUM)}
    write_checkpoint(destination, link_files, kept)


def is_complete(folder: Path) -> bool:
    """:return: whether ``folder`` holds a checkpoint whose ``state.json`` was written (the last file written)"""
    return (folder / STATE_FILE).is_file()


def find_checkpoint(run_dir: Path) -> Path | None:
    """
    The latest complete checkpoint of a run folder: ``checkpoint/``, else (a kill between the renames of
    :func:`write_checkpoint`) the complete ``checkpoint.partial/`` (newer) or ``checkpoint.old/``, which is
    then renamed to ``checkpoint/``.

    :param run_dir: the run folder
    :return: the checkpoint folder, ``None`` if there is none
    :raises RunFolderError: if ``checkpoint/`` exists without its ``state.json``
    """
    folder = run_dir / CHECKPOINT
    if folder.exists():
        if not is_complete(folder):
            raise RunFolderError(
                f"{folder} has no {STATE_FILE}: it is not a checkpoint written by sb3-toc; remove it to resume from "
                f"the start (or from {SWITCH}/ in the downstream phase)"
            )
        return folder
    for suffix in (PARTIAL_SUFFIX, OLD_SUFFIX):
        candidate = run_dir / (CHECKPOINT + suffix)
        if is_complete(candidate):
            candidate.rename(folder)
            return folder
    return None


def verify_checkpoint(folder: Path, uses_curiosity: bool, replay_buffer: bool = True) -> dict[str, Any]:
    """
    Check a checkpoint's ``state.json`` and its files before they are loaded.

    :param folder: the checkpoint folder
    :param uses_curiosity: whether the run explores with curiosity (an exploration checkpoint then holds
        ``curiosity.pt``; a downstream one never does)
    :param replay_buffer: whether the run's algorithm has a replay buffer (an off-policy one's checkpoints hold it)
    :return: the state (``phase``, ``num_timesteps``, ``metrics_rows``, ``files``)
    :raises RunFolderError: for a state that is not one sb3-toc writes, a missing file or a file whose size
        differs from the one recorded
    """
    path = folder / STATE_FILE
    state = read_json(path)
    remedy = f"remove {folder} to resume from the previous stage, or start the run again"
    phase = state.get("phase") if isinstance(state, dict) else None
    counters = [state.get(key) for key in ("num_timesteps", "metrics_rows")] if isinstance(state, dict) else []
    if phase not in ("explore", "adapt") or not all(isinstance(value, int) and value >= 0 for value in counters):
        raise RunFolderError(f"{path} is not a checkpoint state of this version ({state!r}): {remedy}")
    for key in (STATE_CHECKSUM, "sha256", "files"):
        if key not in state:
            raise RunFolderError(
                f"{path} has no {key!r} (edited, or written by a version of sb3-toc before {key!r} was recorded): "
                f"its files cannot be checked; {remedy}"
            )
    if state[STATE_CHECKSUM] != state_checksum(state):
        raise RunFolderError(
            f"{path} does not match its own {STATE_CHECKSUM!r} (changed after it was written): {remedy}"
        )
    expected = {MODEL_FILE} | ({BUFFER_FILE} if replay_buffer else set())
    expected |= {CURIOSITY_FILE} if phase == "explore" and uses_curiosity else set()
    files: dict[str, int] = state["files"]
    if phase == "adapt" and CURIOSITY_FILE in files:
        raise RunFolderError(
            f"{path} says phase 'adapt' but the checkpoint holds the curiosity state of an exploration checkpoint: "
            f"{remedy}"
        )
    for name in sorted(expected | set(files)):
        file = folder / name
        if name not in files:
            raise RunFolderError(f"{path} does not list {name}, which a {phase} checkpoint holds: {remedy}")
        if not file.is_file():
            raise RunFolderError(f"{file} is missing: {remedy}")
        if file.stat().st_size != files[name]:
            raise RunFolderError(
                f"{file} has {file.stat().st_size} bytes where {files[name]} were written (truncated or replaced): "
                f"{remedy}"
            )
    digests: dict[str, str] = state["sha256"]
    if set(digests) != set(files):
        raise RunFolderError(f"{path} lists other files in 'sha256' than in 'files': {remedy}")
    for name, digest in sorted(digests.items()):
        if file_sha256(folder / name) != digest:
            raise RunFolderError(
                f"{folder / name} does not match the SHA-256 recorded in {path} (changed after it was written): "
                f"{remedy}"
            )
    return state


def _write_state(folder: Path, state: dict[str, Any]) -> None:
    write_synced(folder / STATE_FILE, json.dumps({**state, STATE_CHECKSUM: state_checksum(state)}))


def _link_or_copy(source: Path, destination: Path) -> None:
    try:
        os.link(source, destination)
    except OSError:
        shutil.copy2(source, destination)
