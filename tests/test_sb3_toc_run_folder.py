"""The run folder's files: atomic checkpoints, their recovery and verification, the metrics rewind, the lock."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import subprocess
import sys
import zipfile
from collections.abc import Iterator

import pytest

from sb3_toc.lab.episode_metrics import CSV_COLUMNS, METRIC_NAMES
from sb3_toc.lab.plotting import load_run
from sb3_toc.lab.run_folder import (
    RunFolderError,
    RunLock,
    check_metrics,
    copy_checkpoint,
    count_rows,
    final_model,
    find_checkpoint,
    is_finished,
    load_file,
    read_json,
    rewind_metrics,
    state_checksum,
    verify_checkpoint,
    write_checkpoint,
    write_text_atomic,
)

STATE = {"phase": "explore", "num_timesteps": 40, "metrics_rows": 2}
HEADER = ",".join(CSV_COLUMNS)


def row(step: int) -> str:
    """:return: a metrics row of episode ``step`` (every metric 0, steps_to_success empty)"""
    metrics = ["" if name == "steps_to_success" else "0" for name in METRIC_NAMES]
    return ",".join(["explore", str(step), str(step), "0", *metrics])


def write_files(folder) -> None:
    (folder / "model.zip").write_bytes(b"model")
    (folder / "replay_buffer.pkl").write_bytes(b"buffer!")
    (folder / "curiosity.pt").write_bytes(b"c")


def test_write_checkpoint_records_state_and_sizes_and_replaces_the_folder(tmp_path) -> None:
    folder = tmp_path / "checkpoint"
    write_checkpoint(folder, write_files, STATE)
    write_checkpoint(folder, write_files, {**STATE, "num_timesteps": 80})
    state = read_json(folder / "state.json")
    sums = {name: hashlib.sha256(data).hexdigest() for name, data in (("curiosity.pt", b"c"), ("model.zip", b"model"),
            ("replay_buffer.pkl", b"buffer!"))}  # fmt: skip
    files = {"curiosity.pt": 1, "model.zip": 5, "replay_buffer.pkl": 7}
    content = {**STATE, "num_timesteps": 80, "files": files, "sha256": sums}
    assert state == {**content, "state_sha256": state_checksum(content)}
    assert sorted(path.name for path in tmp_path.iterdir()) == ["checkpoint"]
    assert verify_checkpoint(folder, uses_curiosity=True) == state


def test_copy_checkpoint_links_the_files(tmp_path) -> None:
    write_checkpoint(tmp_path / "checkpoint", write_files, STATE)
    copy_checkpoint(tmp_path / "checkpoint", tmp_path / "switch")
    assert read_json(tmp_path / "switch" / "state.json") == read_json(tmp_path / "checkpoint" / "state.json")
    write_checkpoint(tmp_path / "checkpoint", write_files, {**STATE, "num_timesteps": 80})
    assert (tmp_path / "switch" / "model.zip").read_bytes() == b"model"  # outlives the checkpoint's replacement


@pytest.mark.parametrize("survivor", ["checkpoint.partial", "checkpoint.old"])
def test_find_checkpoint_recovers_a_kill_between_the_renames(tmp_path, survivor) -> None:
    write_checkpoint(tmp_path / "checkpoint", write_files, STATE)
    (tmp_path / "checkpoint").rename(tmp_path / survivor)
    assert find_checkpoint(tmp_path) == tmp_path / "checkpoint"
    assert read_json(tmp_path / "checkpoint" / "state.json")["num_timesteps"] == 40


def test_find_checkpoint_ignores_an_incomplete_partial_and_refuses_a_foreign_folder(tmp_path) -> None:
    (tmp_path / "checkpoint.partial").mkdir()
    (tmp_path / "checkpoint.partial" / "model.zip").write_bytes(b"half")
    assert find_checkpoint(tmp_path) is None
    (tmp_path / "checkpoint").mkdir()
    with pytest.raises(RunFolderError, match=r"has no state\.json"):
        find_checkpoint(tmp_path)


@pytest.mark.parametrize(
    ("state", "uses_curiosity", "match"),
    [
        ({**STATE, "phase": "later"}, True, "not a checkpoint state"),
        ({**STATE, "num_timesteps": -1}, True, "not a checkpoint state"),
        ({**STATE, "phase": "adapt"}, True, "says phase 'adapt'"),
        ({**STATE, "files": {"model.zip": 5, "replay_buffer.pkl": 7}}, True, "does not list curiosity.pt"),
        ({**STATE, "files": {"model.zip": 4, "replay_buffer.pkl": 7, "curiosity.pt": 1}}, True, "5 bytes where 4"),
    ],
)
def test_verify_checkpoint_refuses_inconsistent_states(tmp_path, state, uses_curiosity, match) -> None:
    write_checkpoint(tmp_path / "checkpoint", write_files, STATE)
    recorded = read_json(tmp_path / "checkpoint" / "state.json")
    changed = {**recorded, **state}
    changed["state_sha256"] = state_checksum(changed)  # consistent with itself: only the other checks can see it
    (tmp_path / "checkpoint" / "state.json").write_text(json.dumps(changed))
    with pytest.raises(RunFolderError, match=match):
        verify_checkpoint(tmp_path / "checkpoint", uses_curiosity)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda state: {**state, "metrics_rows": 1}, "does not match its own 'state_sha256'"),
        (lambda state: {**state, "num_timesteps": 39}, "does not match its own 'state_sha256'"),
        (lambda state: {key: value for key, value in state.items() if key != "sha256"}, "has no 'sha256'"),
        (lambda state: {key: value for key, value in state.items() if key != "state_sha256"}, "has no 'state_sha256'"),
    ],
)
def test_a_hand_edited_state_is_refused(tmp_path, edit, match) -> None:
    write_checkpoint(tmp_path / "checkpoint", write_files, STATE)
    path = tmp_path / "checkpoint" / "state.json"
    path.write_text(json.dumps(edit(read_json(path))))
    with pytest.raises(RunFolderError, match=match):
        verify_checkpoint(tmp_path / "checkpoint", uses_curiosity=True)


def test_verify_checkpoint_refuses_a_missing_file(tmp_path) -> None:
    write_checkpoint(tmp_path / "checkpoint", write_files, STATE)
    (tmp_path / "checkpoint" / "replay_buffer.pkl").unlink()
    with pytest.raises(RunFolderError, match=r"replay_buffer\.pkl is missing"):
        verify_checkpoint(tmp_path / "checkpoint", uses_curiosity=True)


H, R1, R2, R3 = HEADER, row(1), row(2), row(3)


@pytest.mark.parametrize(
    ("text", "rows", "kept", "dropped"),
    [
        (f"{H}\n{R1}\n{R2}\n{R3}\n", 3, f"{H}\n{R1}\n{R2}\n{R3}\n", 0),
        (f"{H}\n{R1}\n{R2}\n{R3}\n", 1, f"{H}\n{R1}\n", 2),
        (f"{H}\n{R1}\n{R2}\n{R3}", 2, f"{H}\n{R1}\n{R2}\n", 1),  # a row cut short by a kill
        (f"{H}\n{R1}\n{R2[:-3]}", 1, f"{H}\n{R1}\n", 1),
        (f"{H}\n{R1}\n", 0, f"{H}\n", 1),
        ("pha", 0, "", 1),  # a header cut short
    ],
)
def test_rewind_metrics(tmp_path, text, rows, kept, dropped) -> None:
    path = tmp_path / "metrics.csv"
    path.write_text(text)
    assert rewind_metrics(path, rows) == dropped
    assert path.read_text() == kept
    assert count_rows(path) == max(kept.count("\n") - 1, 0)


def test_rewind_metrics_refuses_a_file_shorter_than_the_checkpoint(tmp_path) -> None:
    path = tmp_path / "metrics.csv"
    path.write_text(f"{H}\n{R1}\n")
    with pytest.raises(RunFolderError, match="holds 1 complete rows but the checkpoint counted 3"):
        rewind_metrics(path, 3)
    path.write_bytes(b"\x80\xff\n\x01\n\x02\n")  # garbage with enough lines
    with pytest.raises(RunFolderError, match=r"metrics\.csv is not a text CSV file"):
        rewind_metrics(path, 2)
    path.write_text("1,2\n3,4\n")
    with pytest.raises(RunFolderError, match=r"line 1 has the columns \['1', '2'\], not the metrics columns"):
        rewind_metrics(path, 1)
    with pytest.raises(RunFolderError, match="is missing"):
        rewind_metrics(tmp_path / "none.csv", 1)
    assert rewind_metrics(tmp_path / "none.csv", 0) == 0


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (R2.replace("explore,2,2,0,0", "explore,2,2,0,abc", 1), r"line 3: success='abc' is not a finite number"),
        (R2.replace("explore,2,2,0,0", "explore,2,2,0,inf", 1), r"line 3: success='inf' is not a finite number"),
        (R2.replace("explore,2,2,0,0", "explore,2,2,0,-inf", 1), r"line 3: success='-inf' is not a finite number"),
        (R2.replace("explore,2,2", "explore,2.5,2", 1), r"line 3: timestep='2\.5' is not a whole number"),
        (R2 + ",1", r"line 3 has \d+ cells where the header has"),
    ],
)
def test_a_resume_refuses_kept_rows_that_are_not_metrics_and_writes_nothing(tmp_path, bad, match) -> None:
    path = tmp_path / "metrics.csv"
    text = f"{H}\n{R1}\n{bad}\n{R3}\n"
    path.write_text(text)
    with pytest.raises(RunFolderError, match=match):
        check_metrics(path, 2)
    with pytest.raises(RunFolderError, match=match):
        rewind_metrics(path, 2)
    assert path.read_text() == text  # refused before anything was written
    assert rewind_metrics(path, 1) == 2  # the bad row is among those dropped: no refusal
    assert path.read_text() == f"{H}\n{R1}\n"


@pytest.mark.parametrize("nan", ["nan", "NaN", ""])
def test_nan_and_empty_metric_cells_are_kept(tmp_path, nan: str) -> None:
    """Every spelling of no value the plots and reports read (plotting.load_run) is kept by a resume too."""
    path = tmp_path / "metrics.csv"
    text = f"{H}\n{R1.replace('explore,1,1,0,0,', f'explore,1,1,0,{nan},', 1)}\n{R2}\n"
    path.write_text(text)
    assert rewind_metrics(path, 2) == 0 and path.read_text() == text
    (tmp_path / "config.json").write_text(json.dumps({"method": "toc", "seed": 0, "env": "E", "steps": 2}))
    assert math.isnan(load_run(tmp_path).phases["explore"]["success"][0])  # and the plots read it as no value


def test_is_finished_reads_the_final_model_only(tmp_path) -> None:
    assert final_model(tmp_path) == tmp_path / "final" / "model.zip"
    write_checkpoint(tmp_path / "checkpoint", write_files, STATE)
    (tmp_path / "final").mkdir()
    assert not is_finished(tmp_path) and not is_finished(tmp_path / "absent")  # a checkpoint, an empty final/
    (tmp_path / "final" / "model.zip").mkdir()
    assert not is_finished(tmp_path)  # not a file
    (tmp_path / "final" / "model.zip").rmdir()
    (tmp_path / "final" / "model.zip").write_bytes(b"model")
    assert not is_finished(tmp_path)  # not a zip archive
    with zipfile.ZipFile(tmp_path / "final" / "model.zip", "w") as archive:
        archive.writestr("data", "{}" * 500)
        archive.writestr("policy.pth", bytes(range(256)) * 40)
    assert is_finished(tmp_path) and is_finished(str(tmp_path))
    whole = (tmp_path / "final" / "model.zip").read_bytes()
    (tmp_path / "final" / "model.zip").write_bytes(whole[: len(whole) // 2])
    assert not is_finished(tmp_path)  # cut short
    garbled = bytearray(whole)
    garbled[len(whole) // 3] ^= 0xFF
    (tmp_path / "final" / "model.zip").write_bytes(bytes(garbled))
    assert not is_finished(tmp_path)  # garbled at the same size: a member's CRC fails


def test_write_text_atomic_leaves_the_old_file_when_a_write_fails(tmp_path, monkeypatch) -> None:
    target = tmp_path / "evaluation.json"
    write_text_atomic(target, '{"success_rate": 0.5}\n')
    assert target.read_text() == '{"success_rate": 0.5}\n'
    write_text_atomic(str(target), "new")  # replaces, from a str path too
    assert target.read_text() == "new"

    def full_disk(descriptor: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left"):
        write_text_atomic(target, "cut short")
    assert target.read_text() == "new"  # neither truncated nor half written
    assert sorted(path.name for path in tmp_path.iterdir()) == ["evaluation.json"]  # no partial file left
    with pytest.raises(OSError):
        write_text_atomic(tmp_path / "fresh.json", "cut short")
    assert not (tmp_path / "fresh.json").exists()


def test_read_json_and_load_file_name_the_file(tmp_path) -> None:
    (tmp_path / "config.json").write_text("{")
    with pytest.raises(RunFolderError, match=r"config\.json is unreadable"):
        read_json(tmp_path / "config.json")

    def explode(path):
        raise MemoryError("garbage length")

    with pytest.raises(RunFolderError, match=r"buffer\.pkl could not be loaded \(MemoryError: garbage length\): redo"):
        load_file(tmp_path / "buffer.pkl", explode, "redo")


@contextlib.contextmanager
def lock_held_elsewhere(folder) -> Iterator[None]:
    """Hold ``folder``'s RunLock in another process while the block runs; kill that process after it."""
    holder = (
        "import sys, time\nfrom sb3_toc.lab.run_folder import RunLock\n"
        "with RunLock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(30)"
    )
    process = subprocess.Popen([sys.executable, "-c", holder, str(folder)], stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == "held"
        yield
    finally:
        process.kill()
        process.wait()


def test_run_lock_excludes_another_process(tmp_path) -> None:
    with lock_held_elsewhere(tmp_path):
        with pytest.raises(RunFolderError, match="being trained by another process"), RunLock(tmp_path):
            pass
    with RunLock(tmp_path):  # released when its holder died
        pass
