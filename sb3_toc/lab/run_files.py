"""
The names of a run folder's files, its error, and the reading and atomic writing of its files (their checksums
included): what every part of the run folder (:mod:`sb3_toc.lab.run_folder`) shares.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

CONFIG_FILE = "config.json"
MODEL_FILE = "model.zip"
BUFFER_FILE = "replay_buffer.pkl"
CURIOSITY_FILE = "curiosity.pt"
STATE_FILE = "state.json"
#: The random generators' states and the env's last reset, for an exact resume (``sb3_toc.lab.exact_resume``).
RANDOM_STATE_FILE = "random_state.json"
METRICS_FILE = "metrics.csv"
#: Which code trained the run (:mod:`sb3_toc.lab.provenance`).
VERSIONS_FILE = "versions.jsonl"
#: The run's TensorBoard folder.
TENSORBOARD = "tb"
LOCK_FILE = ".lock"
#: The files a run folder keeps an evaluation in, by whether its actions were deterministic (the policy's mean) or
#: sampled: ``sb3-toc evaluate RUN [--stochastic] --out RUN/<file>`` (results/state/collect_runs.py writes both).
EVALUATION_FILES = {True: "evaluation.json", False: "evaluation_stochastic.json"}
#: The key of ``state.json`` that holds the SHA-256 of the rest of it (:func:`state_checksum`).
STATE_CHECKSUM = "state_sha256"
CHECKPOINT = "checkpoint"
SWITCH = "switch"
FINAL = "final"
PARTIAL_SUFFIX = ".partial"
OLD_SUFFIX = ".old"
#: Asks the runs of a folder to stop at their next episode end (``sb3-toc stop``): in a run folder, or in the folder
#: holding a sweep's run folders. Only a request made after a run's process started training counts
#: (:class:`StopRequests`).
STOP_FILE = "STOP"
#: Files of a run folder besides ``config.json``: a folder holding one of them holds a run.
RUN_FILES = (METRICS_FILE, CHECKPOINT, SWITCH, FINAL, TENSORBOARD)

T = TypeVar("T")


class RunFolderError(ValueError):
    """A file of a run folder is missing, damaged or inconsistent (the message names it and what to do)."""


def read_json(path: Path) -> Any:
    """
    :param path: a JSON file of a run folder
    :return: its content
    :raises RunFolderError: if it cannot be read or parsed
    """
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise RunFolderError(f"{path} is unreadable ({error}): restore it or remove the run folder") from error


def load_file(path: Path, loader: Callable[[Path], T], remedy: str) -> T:
    """
    Load a file of a run folder, turning any failure into one clear error.

    :param path: the file
    :param loader: reads it
    :param remedy: what the user can do, for the error message
    :return: what ``loader`` returned
    :raises RunFolderError: naming the file, the failure and the remedy
    """
    try:
        return loader(path)
    except Exception as error:
        reason = (str(error).strip().splitlines() or [""])[0][:200]
        raise RunFolderError(f"{path} could not be loaded ({type(error).__name__}: {reason}): {remedy}") from error


def file_sha256(path: Path) -> str:
    """:return: the SHA-256 of a file's bytes, hex (about 1 GB/s here: 0.66 s for a 0.7 GB replay buffer)"""
    digest = hashlib.sha256()
    with path.open("rb") as file:
        for chunk in iter(lambda: file.read(1 << 22), b""):
            digest.update(chunk)
    return digest.hexdigest()


def final_model(run_dir: str | Path) -> Path:
    """:return: where a run folder's final model is (``final/model.zip``, written last: the run has finished)"""
    return Path(run_dir) / FINAL / MODEL_FILE


def heatmap_file(phase: str) -> str:
    """:return: the name of a phase's heat-map file in a run folder (and in its checkpoints)"""
    return f"heatmaps_{phase}.npz"


def is_finished(run_dir: str | Path) -> bool:
    """
    :return: whether ``run_dir`` holds a finished run: its final model, a whole zip archive (every member's CRC
        checked, SB3's ``data`` among them). A final model cut short or garbled is not a finished run.
    """
    path = final_model(run_dir)
    if not path.is_file():
        return False
    try:
        with zipfile.ZipFile(path) as archive:
            return "data" in archive.namelist() and archive.testzip() is None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError):
        return False


def save_model_atomic(model: Any, path: Path) -> None:
    """
    Save an SB3 model to ``path`` atomically: into ``<path>.partial``, flushed to the disk, then a rename, so
    that a kill or a full disk never leaves a cut file at ``path`` (which would count as a finished run).

    :param model: the model (``model.save``)
    :param path: the ``.zip`` file to create or replace
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + PARTIAL_SUFFIX)
    try:
        model.save(partial)
        with partial.open("rb+") as file:
            os.fsync(file.fileno())
        partial.replace(path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def evaluated_model(folder: Path) -> str | None:
    """
    :param folder: a run folder, or the copy of its small files in ``results/``
    :return: the model its ``evaluation.json`` evaluated (``final/model.zip`` once the run had finished; what tells a
        finished run in a copy without the model), ``None`` without the file or a model named in it
    :raises RunFolderError: if the file cannot be read
    """
    path = folder / EVALUATION_FILES[True]
    if not path.is_file():
        return None
    evaluation = read_json(path)
    model = evaluation.get("model") if isinstance(evaluation, dict) else None
    return model if isinstance(model, str) and model else None


def write_text_atomic(path: str | Path, text: str) -> None:
    """
    Write ``text`` to ``path`` atomically: into ``<path>.partial``, then a rename. A write that fails (a full
    disk) leaves ``path`` as it was, never a truncated file that a later reader would take for a result.

    :param path: the file to create or replace
    :param text: its new content
    """
    path = Path(path)
    partial = path.with_name(path.name + PARTIAL_SUFFIX)
    try:
        write_synced(partial, text)
        partial.replace(path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def record_checksum(record: dict[str, Any], key: str) -> str:
    """:return: the SHA-256 of a JSON record's content: all of it but ``key``, the entry that holds the checksum"""
    content = {name: value for name, value in record.items() if name != key}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def state_checksum(state: dict[str, Any]) -> str:
    """:return: the SHA-256 of a checkpoint state's content (all of it but :data:`STATE_CHECKSUM` itself)"""
    return record_checksum(state, STATE_CHECKSUM)


def write_synced(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` and flush it to the disk before returning."""
    with path.open("w") as file:
        file.write(text)
        file.flush()
        os.fsync(file.fileno())
