"""versions.jsonl: which code trained a run (sb3_toc.lab.provenance)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
import torch as th

import sb3_toc
from sb3_toc.lab.provenance import VERSIONS_FILE, code_version, git_commit, read_versions, record_version
from sb3_toc.lab.run_folder import RunFolderError

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def git(folder: Path, *args: str) -> str:
    command = ["git", "-C", str(folder), "-c", "user.name=t", "-c", "user.email=t@t", *args]
    return subprocess.run(command, capture_output=True, text=True, check=True).stdout.strip()


@needs_git
def test_git_commit_names_the_checkout_and_whether_tracked_files_changed(tmp_path) -> None:
    git(tmp_path, "init", "-q")
    (tmp_path / "a.py").write_text("x = 1\n")
    git(tmp_path, "add", "a.py")
    git(tmp_path, "commit", "-q", "-m", "one")
    head = git(tmp_path, "rev-parse", "HEAD")
    assert git_commit(tmp_path) == {"commit": head, "dirty": False}
    (tmp_path / "untracked.txt").write_text("run outputs are not code\n")
    assert git_commit(tmp_path) == {"commit": head, "dirty": False}
    (tmp_path / "a.py").write_text("x = 2\n")
    assert git_commit(tmp_path) == {"commit": head, "dirty": True}


def test_git_commit_outside_a_checkout_is_none(tmp_path) -> None:
    assert git_commit(tmp_path) is None


@needs_git
def test_code_version_of_this_checkout() -> None:
    version = code_version()
    assert version["sb3_toc"] == sb3_toc.__version__
    assert version["packages"]["torch"] == th.__version__ and version["packages"]["stable-baselines3"]
    package_dir = Path(sb3_toc.__file__).resolve().parent
    try:
        head = git(package_dir, "rev-parse", "HEAD")
    except subprocess.CalledProcessError:
        assert version["git"] is None  # installed outside a checkout
    else:
        assert version["git"]["commit"] == head and len(head) == 40


def test_record_and_read_versions(tmp_path) -> None:
    assert read_versions(tmp_path) == []  # a folder made before the file existed
    first = record_version(tmp_path, "start", 0)
    second = record_version(tmp_path, "resume", 5000)
    assert read_versions(tmp_path) == [first, second]
    assert (second["event"], second["num_timesteps"]) == ("resume", 5000) and second["time"].endswith("+00:00")
    assert len(first["sha256"]) == 64
    with (tmp_path / VERSIONS_FILE).open("a") as file:
        file.write(json.dumps(first)[:20])  # a line cut short (a kill while it was written, or a truncated file)
    with pytest.raises(RunFolderError, match=r"versions\.jsonl line 3 is cut short \(no line end: a kill"):
        read_versions(tmp_path)  # refused, never read as a record without it


@pytest.mark.parametrize(
    ("event", "step", "match"), [("branch", 0, "event must be one of"), ("start", -1, "at least 0")]
)
def test_record_version_refuses_bad_values(tmp_path, event, step, match) -> None:
    with pytest.raises(ValueError, match=match):
        record_version(tmp_path, event, step)
    assert not (tmp_path / VERSIONS_FILE).exists()
