"""
Which code trained a run: ``<run_dir>/versions.jsonl``, one line per training process that started or resumed it.

A run resumed after the code changed is still one run folder with one ``config.json`` (the configuration is the
same), so the code version cannot live there: each start and resume appends a line instead, and a run whose lines
name two commits says so (a branch's file begins with its source's lines). A line holds the event (``start`` or
``resume``; a finished run that is only loaded writes none), the UTC time,
the step the process went on from, and :func:`code_version`: sb3_toc's version, the git commit of the checkout it
was imported from (with ``dirty`` when tracked files differ from that commit; ``null`` outside a git checkout),
Python's and the main packages' versions.
"""

from __future__ import annotations

import datetime
import json
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

VERSIONS_FILE = "versions.jsonl"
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
    with (Path(run_dir) / VERSIONS_FILE).open("a") as file:
        file.write(json.dumps(line, sort_keys=True) + "\n")
    return line


def read_versions(run_dir: str | Path) -> list[dict[str, Any]]:
    """
    :param run_dir: a run folder
    :return: its ``versions.jsonl`` lines in order (``[]`` for a folder made before the file existed); a line cut
        short by a kill is skipped
    """
    path = Path(run_dir) / VERSIONS_FILE
    if not path.exists():
        return []
    lines = []
    for text in path.read_text().splitlines():
        try:
            lines.append(json.loads(text))
        except json.JSONDecodeError:
            continue
    return lines
