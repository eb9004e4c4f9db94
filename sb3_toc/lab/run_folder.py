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
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import hashlib
import io
import json
import math
import os
import shutil
import uuid
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from sb3_toc.lab.episode_metrics import CSV_COLUMNS, CSV_INDEX_COLUMNS

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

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
#: sampled: ``sb3-toc evaluate RUN [--stochastic] --out RUN/<file>`` (results/collect_runs.py writes both).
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


class RunLock:
    """
    An exclusive, non-blocking lock on the run folder itself (``fcntl.flock`` on the folder, opened read-only;
    released when the process ends, however it ends). The folder is what the lock guards and what stays while a run
    trains in it: no file can be deleted to let a second trainer in, as one could while the lock was a ``.lock``
    file. Where a file system refuses locks on folders (some network file systems), the lock falls back to
    ``<run_dir>/.lock``, checked to be the file still at that path once it is held. Used as a context manager.

    :param run_dir: the run folder (created if needed)
    :raises RunFolderError: on entering, if another process holds the lock
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE  # the fallback's file
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if fcntl is None:  # pragma: no cover - Windows
            return self
        fd = os.open(self.run_dir, os.O_RDONLY)
        try:
            self._flock(fd)
        except BlockingIOError:
            os.close(fd)
            raise self._held() from None
        except OSError:  # the file system locks no folders: lock the fallback file
            os.close(fd)
            fd = self._lock_file()
        self._fd = fd
        return self

    def _flock(self, fd: int) -> None:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def _lock_file(self) -> int:
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                self._flock(fd)
            except BlockingIOError:
                os.close(fd)
                raise self._held() from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                return fd
            os.close(fd)  # the file was replaced or removed while it was locked: lock the one there now

    def _held(self) -> RunFolderError:
        return RunFolderError(
            f"{self.run_dir} is being trained by another process (it holds the folder's lock): wait for it to end, or "
            f"stop it, before starting or resuming this run"
        )

    def __exit__(self, *exc_info: object) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the flock
            self._fd = None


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


def file_sha256(path: Path) -> str:
    """:return: the SHA-256 of a file's bytes, hex (about 1 GB/s here: 0.66 s for a 0.7 GB replay buffer)"""
    digest = hashlib.sha256()
    with path.open("rb") as file:
        for chunk in iter(lambda: file.read(1 << 22), b""):
            digest.update(chunk)
    return digest.hexdigest()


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


def holds_runs(folder: Path) -> bool:
    """:return: whether ``folder`` is a run folder (its ``config.json``) or holds one (a sweep's folder)"""
    if (folder / CONFIG_FILE).is_file():
        return True
    try:
        return any((child / CONFIG_FILE).is_file() for child in folder.iterdir())
    except OSError:
        return False


def request_stop(folder: str | Path) -> Path:
    """
    Ask the runs training in a run folder, or in the run folders of a sweep's folder, to stop: each writes a
    checkpoint at its next episode end and stops (``RunStopped``); a sweep starts no more runs.

    The request is what ``STOP`` holds: a new token (random, with the time it was made, for a reader) each time, so a
    run tells a request made after it started from one that was there before by the file's content, never by its
    modification time against this machine's clock (:class:`StopRequests`).

    :param folder: a run folder or a sweep's folder
    :return: the request's file (``<folder>/STOP``, written now)
    :raises FileNotFoundError: if ``folder`` is not a folder
    :raises ValueError: if it neither is a run folder nor holds one (nothing is written)
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} is not a folder: give a run folder or the folder of a sweep's run folders")
    if not holds_runs(folder):
        raise ValueError(
            f"{folder} holds no run (no {CONFIG_FILE} in it or in its folders): give a run folder or the folder of a "
            f"sweep's run folders; nothing was written"
        )
    path = folder / STOP_FILE
    made = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    write_text_atomic(path, f"stop requested {made} {uuid.uuid4().hex}\n")
    return path


def _stop_token(path: Path) -> bytes | None:
    """:return: what a ``STOP`` file holds (its request), ``None`` if there is none"""
    try:
        with path.open("rb") as file:
            return file.read(4096)
    except OSError:  # none, or not a file
        return None


class StopRequests:
    """
    The stop requests (:func:`request_stop`) made for some folders after this object was made: a ``STOP`` file that
    was not there then, or that holds another request than it held then. A file left by an earlier request (or a
    request made before a run started) is not one, whatever its time.

    :param folders: the folders whose ``STOP`` files count (a run folder and the sweep's folder above it)
    """

    def __init__(self, folders: tuple[Path, ...]) -> None:
        self.folders = tuple(Path(folder) for folder in folders)
        self._before = {folder: _stop_token(folder / STOP_FILE) for folder in self.folders}

    def pending(self) -> Path | None:
        """:return: the first ``STOP`` file holding a request made since, if any"""
        for folder in self.folders:
            token = _stop_token(folder / STOP_FILE)
            if token is not None and token != self._before[folder]:
                return folder / STOP_FILE
        return None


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


def count_rows(path: Path) -> int:
    """:return: the number of complete rows (lines after the header) of a CSV file, 0 if it does not exist"""
    if not path.exists():
        return 0
    with path.open("rb") as file:
        lines = sum(chunk.count(b"\n") for chunk in iter(lambda: file.read(1 << 20), b""))
    return max(lines - 1, 0)


def _kept_metrics(path: Path, rows: int) -> tuple[list[bytes], int, bool]:
    """
    :return: the complete lines of a metrics CSV, how many of them a rewind to ``rows`` rows keeps (the header
        and the rows, checked: :func:`check_metrics_text`) and whether a last line was cut short, reading only
    :raises RunFolderError: if the file holds fewer complete rows than ``rows`` or a kept line is not a metrics row
    """
    if not path.exists():
        if rows:
            raise RunFolderError(f"{path} is missing but the checkpoint counted {rows} rows in it: restore it")
        return [], 0, False
    if not path.is_file():
        raise RunFolderError(f"{path} is not a file: remove it (and resume from the start) or restore the file")
    *complete, tail = path.read_bytes().split(b"\n")  # the text after the last newline is empty or a row cut short
    kept = rows + 1 if complete or rows else 0  # the header and the rows; an empty file keeps nothing
    if len(complete) < kept:
        raise RunFolderError(
            f"{path} holds {max(len(complete) - 1, 0)} complete rows but the checkpoint counted {rows}: restore it"
        )
    try:
        text = b"\n".join(complete[:kept]).decode("utf-8")
    except UnicodeDecodeError as error:
        raise RunFolderError(f"{path} is not a text CSV file ({error}): restore it") from error
    if kept:
        check_metrics_text(path, text)
    return complete, kept, bool(tail)


def check_metrics(path: Path, rows: int) -> None:
    """
    Check, reading only, that a rewind of ``path`` to ``rows`` rows (:func:`rewind_metrics`) would succeed.

    :raises RunFolderError: naming the file, and the line where a kept line is not a metrics row
    """
    _kept_metrics(path, rows)


def rewind_metrics(path: Path, rows: int) -> int:
    """
    Keep the header and the first ``rows`` rows of a metrics CSV (one row per line), dropping the rows
    written after the checkpoint a run resumes from and any row cut short by a kill. The rows kept are checked
    first (:func:`check_metrics_text`): a refusal writes nothing.

    :param path: the CSV file
    :param rows: the number of rows to keep
    :return: the number of rows dropped
    :raises RunFolderError: if the file holds fewer complete rows than ``rows``, or a kept line is not a metrics row
    """
    complete, kept, cut = _kept_metrics(path, rows)
    dropped = len(complete) - kept + cut
    if dropped:
        temporary = path.with_name(path.name + PARTIAL_SUFFIX)
        temporary.write_bytes(b"".join(line + b"\n" for line in complete[:kept]))
        os.replace(temporary, path)
    return dropped


def check_metrics_text(path: Path, text: str) -> None:
    """
    Check the complete rows of a ``metrics.csv`` that a resume keeps: the header is the metrics columns
    (:data:`~sb3_toc.lab.episode_metrics.CSV_COLUMNS`), each row has their number of cells, its step, episode and env
    are whole numbers and each metric is a finite number or empty/``nan`` (no value, e.g. ``steps_to_success`` of a
    failed episode).

    :param path: the file, for the messages
    :param text: its header and the rows kept, one per line
    :raises RunFolderError: naming the file, the line and the cell
    """
    header, *rows = csv.reader(io.StringIO(text, newline=""))
    if tuple(header) != CSV_COLUMNS:
        raise RunFolderError(
            f"{path} line 1 has the columns {header}, not the metrics columns {list(CSV_COLUMNS)}: restore the file"
        )
    counters = CSV_INDEX_COLUMNS[1:]
    for line, cells in enumerate(rows, 2):
        if len(cells) != len(CSV_COLUMNS):
            raise RunFolderError(
                f"{path} line {line} has {len(cells)} cells where the header has {len(CSV_COLUMNS)}: restore the file"
            )
        for column, cell in zip(CSV_COLUMNS, cells):
            if column == "phase":
                good, kind = bool(cell), "a phase name"
            elif column in counters:
                good, kind = cell.isdigit(), "a whole number"
            else:
                good, kind = _is_metric(cell), "a finite number or empty"
            if not good:
                raise RunFolderError(f"{path} line {line}: {column}={cell!r} is not {kind}: restore the file")


def _is_metric(cell: str) -> bool:
    """:return: whether a cell is a finite number, or no value (empty or NaN, in any spelling float() reads), as the
    plots and reports read it (:func:`sb3_toc.lab.plotting.load_run`)"""
    if cell == "":
        return True
    try:
        value = float(cell)
    except ValueError:
        return False
    return math.isfinite(value) or math.isnan(value)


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
        _write_synced(partial, text)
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


def _write_state(folder: Path, state: dict[str, Any]) -> None:
    _write_synced(folder / STATE_FILE, json.dumps({**state, STATE_CHECKSUM: state_checksum(state)}))


def _write_synced(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` and flush it to the disk before returning."""
    with path.open("w") as file:
        file.write(text)
        file.flush()
        os.fsync(file.fileno())


def _link_or_copy(source: Path, destination: Path) -> None:
    try:
        os.link(source, destination)
    except OSError:
        shutil.copy2(source, destination)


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
