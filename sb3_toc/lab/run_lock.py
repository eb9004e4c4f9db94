"""
One process per run folder (:class:`RunLock`, an exclusive OS lock) and the stop requests of ``sb3-toc stop``
(:func:`request_stop`, :class:`StopRequests`).
"""

from __future__ import annotations

import datetime
import os
import uuid
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

from sb3_toc.lab.run_files import CONFIG_FILE, LOCK_FILE, STOP_FILE, RunFolderError, write_text_atomic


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
