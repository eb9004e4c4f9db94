"""
Which code trained a run: ``<run_dir>/versions.jsonl``, one line per training process that started or resumed it.

A run resumed after the code changed is still one run folder with one ``config.json`` (the configuration is the
same), so the code version cannot live there: each start and resume appends a line instead, and a run whose lines
name two commits says so (a branch's file begins with its source's lines). A line holds the event (``start`` or
``resume``; a finished run that is only loaded writes none), the UTC time,
the step the process went on from, and :func:`code_version`: sb3_toc's version, the git commit of the checkout it
was imported from (with ``dirty`` when tracked files differ from that commit; ``null`` outside a git checkout),
Python's and the main packages' versions, and ``sha256``, the checksum of the rest of the line.

The file is checked like a checkpoint (:func:`read_versions`): a line cut short, not JSON, without its checksum or
not matching it is refused, naming the file and the line, so that a resume never appends to (or a branch copies) a
record that no longer says which code trained the run.
"""

from __future__ import annotations

import datetime
import json
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

from sb3_toc.lab.run_folder import VERSIONS_FILE, RunFolderError, record_checksum

#: The key of a line that holds the SHA-256 of the rest of it.
CHECKSUM = "sha256"
EVENTS = ("start", "resume")
#: The distributions whose versions a line records.
PACKAGES = ("stable-baselines3", "gymnasium", "torch", "pybullet", "numpy")


def _git(checkout: Path, *args: str) -> str | None:
    try:
        result = subprocess.run(
            ["git", "-C", str(checkout), *args], capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip() if result.returncode == 0 else None


def git_commit(checkout: Path | None = None) -> dict[str, Any] | None:
    """
    :param checkout: a folder inside a git work tree (default: the one sb3_toc is imported from)
    :return: ``{"commit": <40 hex digits>, "dirty": <tracked files differ from it>}``, ``None`` outside a git work
        tree or without git
    """
    if checkout is None:
        checkout = Path(__file__).resolve().parent
    commit = _git(checkout, "rev-parse", "HEAD")
    if not commit:
        return None
    changes = _git(checkout, "status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": None if changes is None else bool(changes)}


def code_version() -> dict[str, Any]:
    """:return: sb3_toc's version, its git commit (:func:`git_commit`), Python's and :data:`PACKAGES`' versions"""
    from sb3_toc.version import __version__

    packages = {}
    for name in PACKAGES:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            packages[name] = None
    return {"sb3_toc": __version__, "git": git_commit(), "python": platform.python_version(), "packages": packages}


def record_version(run_dir: str | Path, event: str, num_timesteps: int) -> dict[str, Any]:
    """
    Append one line to ``<run_dir>/versions.jsonl``.

    :param run_dir: the run folder (it must exist)
    :param event: one of :data:`EVENTS`
    :param num_timesteps: the env step the process goes on from (0 for a fresh start)
    :return: the line written
    """
    if event not in EVENTS:
        raise ValueError(f"event must be one of {EVENTS}, got {event!r}")
    if int(num_timesteps) < 0:
        raise ValueError(f"num_timesteps must be at least 0, got {num_timesteps}")
    line = {
        "event": event,
        "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "num_timesteps": int(num_timesteps),
        **code_version(),
    }
    line[CHECKSUM] = line_checksum(line)
    with (Path(run_dir) / VERSIONS_FILE).open("a") as file:
        file.write(json.dumps(line, sort_keys=True) + "\n")
    return line


def line_checksum(line: dict[str, Any]) -> str:
    """:return: the SHA-256 of a line's content (all of it but :data:`CHECKSUM`)"""
    return record_checksum(line, CHECKSUM)


def read_versions(run_dir: str | Path) -> list[dict[str, Any]]:
    """
    :param run_dir: a run folder
    :return: its ``versions.jsonl`` lines in order (``[]`` for a folder without the file)
    :raises RunFolderError: naming the file and the line, for a file that is not a text file of whole lines, or a
        line that is not a JSON object with the keys a line has and a checksum that matches it
    """
    path = Path(run_dir) / VERSIONS_FILE
    if not path.exists():
        return []
    remedy = "restore it from a copy, or remove it (the record of which code trained the run is then lost)"
    try:
        text = path.read_bytes().decode("utf-8")
    except IsADirectoryError:
        raise RunFolderError(f"{path} is a folder, not the run's provenance file: remove it") from None
    except OSError as error:
        raise RunFolderError(f"{path} cannot be read ({error}): {remedy}") from error
    except UnicodeDecodeError as error:
        raise RunFolderError(f"{path} is not a text file ({error}): {remedy}") from error
    if text and not text.endswith("\n"):
        raise RunFolderError(
            f"{path} line {text.count(chr(10)) + 1} is cut short (no line end: a kill while it was written, or a "
            f"truncated file): {remedy}"
        )
    lines = []
    for number, content in enumerate(text.splitlines(), 1):
        where = f"{path} line {number}"
        try:
            line = json.loads(content)
        except json.JSONDecodeError as error:
            raise RunFolderError(f"{where} is not a JSON line ({error.msg}): {remedy}") from None
        if not isinstance(line, dict) or line.get("event") not in EVENTS or CHECKSUM not in line:
            missing = "a JSON object" if not isinstance(line, dict) else f"an 'event' in {EVENTS} and its {CHECKSUM!r}"
            raise RunFolderError(f"{where} is not a provenance line of this version (it lacks {missing}): {remedy}")
        if line[CHECKSUM] != line_checksum(line):
            raise RunFolderError(f"{where} does not match its {CHECKSUM!r} (changed after it was written): {remedy}")
        lines.append(line)
    return lines
