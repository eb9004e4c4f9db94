"""
The last mile of reliability: refusals that write nothing and name the file, a run's memory checked before it
starts, stop requests recognised by what they hold, a lock no file deletion opens, the plugin's files named.
"""

from __future__ import annotations

import json
import os
import shutil

import pytest
import torch as th
from test_sb3_toc_run_folder import lock_held_elsewhere
from test_sb3_toc_training import Killed, kill_at_step, tiny_spec

import sb3_toc.callback as callback_module
import sb3_toc.lab.phases as phases
from sb3_toc import CuriosityCallback, make_curiosity
from sb3_toc.envs import TouchImageEnv
from sb3_toc.lab import TwoPhaseRun, branch_run, evaluate_run, request_stop
from sb3_toc.lab.cli import main
from sb3_toc.lab.evaluation import load_run_spec
from sb3_toc.lab.memory import RunMemory, check_memory, gigabytes, run_memory, slot_bytes
from sb3_toc.lab.presets import resolve_config
from sb3_toc.lab.provenance import read_versions
from sb3_toc.lab.run_folder import RunFolderError, RunLock, StopRequests

pytest.importorskip("minitouch_envs")


def files_of(folder) -> dict:
    return {path.relative_to(folder): path.read_bytes() for path in folder.rglob("*") if path.is_file()}


# -- a run's memory and its bounds, before anything is written ---------------------------------------------------


def test_the_memory_estimate_counts_the_buffer_the_networks_and_the_envs() -> None:
    env = TouchImageEnv()
    config = resolve_config("cpu", {"sac.buffer_size": 1_000})
    slot = slot_bytes(env.observation_space, env.action_space)
    image = int(th.tensor(env.observation_space["image"].shape).prod())
    assert slot >= image + 4 * env.action_space.shape[0]  # the frame once, the action
    memory = run_memory(env.observation_space, env.action_space, config, 300, 2, 10_000)
    assert (memory.buffer_capacity, memory.buffer_filled, memory.envs) == (1_000 * slot, 300 * slot, 20_000)
    wider = run_memory(env.observation_space, env.action_space, resolve_config("cpu", {"policy.net_arch": [512, 512]}),
                       300, 2, 10_000)  # fmt: skip
    assert wider.networks > memory.networks > 0


def test_sizes_read_in_their_unit() -> None:
    assert [gigabytes(size) for size in (6.47e12, 7.1e9, 1.44e6, 2e3)] == ["6.47 TB", "7.1 GB", "1.44 MB", "0.002 MB"]


def test_check_memory_refuses_in_one_line_naming_the_setting() -> None:
    fits = RunMemory(buffer_capacity=10**9, buffer_filled=10**6, networks=10**6, envs=10**6)
    check_memory(fits, 1_000, 1, machine=(10**8, 2 * 10**9))
    with pytest.raises(ValueError, match=r"^sac\.buffer_size allocates 1 GB .* more than this machine's 500 MB"):
        check_memory(fits, 1_000, 1, machine=(10**8, 5 * 10**8))
    envs = RunMemory(buffer_capacity=10, buffer_filled=10, networks=10, envs=3 * 10**9)
    with pytest.raises(
        ValueError, match=r"needs about 3 GB .* has 1 GB available: make the 4 env\(s\) smaller"
    ) as error:
        check_memory(envs, 1_000, 4, machine=(10**9, 10**10))
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"sac.buffer_size": 99_999_999_999_999}, r"sac\.buffer_size=99999999999999: accepted is an integer in"),
        ({"policy.cnn_channels": [16, 99_999_999]}, r"policy\.cnn_channels=\[16, 99999999\]: accepted is a list"),
        # Within the bounds, but more than any machine here holds: the memory check.
        ({"sac.buffer_size": 10**9}, r"sac\.buffer_size allocates .* more than this machine's"),
    ],
)
def test_a_run_too_large_is_refused_before_anything_is_written(tmp_path, overrides, match) -> None:
    spec = tiny_spec()
    spec.overrides.update(overrides)
    with pytest.raises(ValueError, match=match):
        TwoPhaseRun(spec, tmp_path / "run").train()
    assert not (tmp_path / "run").exists()


def test_the_cli_refuses_huge_values_with_exit_2_and_writes_nothing(tmp_path, capsys) -> None:
    base = ["train", "--env", "MiniTouch/Pushing-v1", "--logdir", str(tmp_path), "--run-name", "run",
            "--explore-steps", "20", "--total-steps", "40"]  # fmt: skip
    for extra, match in (
        (["--set", "sac.buffer_size=99999999999999"], "sac.buffer_size=99999999999999: accepted is an integer in"),
        (["--n-envs", "100000"], "n_envs must be an integer in [1, 1024]"),
    ):
        with pytest.raises(SystemExit) as exited:
            main(base + extra)
        assert exited.value.code == 2
        error = capsys.readouterr().err
        assert match in error and error.count("\n") == 1, error
        assert not (tmp_path / "run").exists()


def test_a_start_that_crashes_before_its_first_step_leaves_no_folder_in_the_way(tmp_path, monkeypatch) -> None:
    with monkeypatch.context() as patch:

        def out_of_memory(*args, **kwargs):
            raise RuntimeError("DefaultCPUAllocator: not enough memory")

        patch.setattr(phases, "make_model", out_of_memory)
        with pytest.warns(UserWarning, match="failed before its first step"), pytest.raises(RuntimeError):
            TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path / "run").train()
    assert not (tmp_path / "run").exists()
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "notes.txt").write_text("the user's")
    with monkeypatch.context() as patch:
        patch.setattr(phases, "make_model", out_of_memory)
        with pytest.warns(UserWarning), pytest.raises(RuntimeError):
            TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path / "kept").train()
    assert sorted(path.name for path in (tmp_path / "kept").iterdir()) == ["notes.txt"]  # only what the start wrote
    assert TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path / "run").train().num_timesteps == 40


def test_a_crash_while_training_keeps_the_run_to_resume(tmp_path, monkeypatch) -> None:
    with monkeypatch.context() as patch:
        kill_at_step(patch, 15)  # before the first checkpoint, after steps were trained
        with pytest.raises(Killed):
            TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path / "run", checkpoint_freq=50).train()
    assert (tmp_path / "run" / "config.json").is_file()
    assert TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path / "run").train(resume=True).num_timesteps == 40


# -- refused resumes write nothing and name the file ---------------------------------------------------------------


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    """A ToC run killed at step 125, with checkpoints at 50 and 100 and rows written after 100."""
    run_dir = tmp_path_factory.mktemp("killed") / "run"
    spec = tiny_spec(explore=150, total=160)
    spec.env_kwargs = {"max_episode_steps": 10}
    threads = th.get_num_threads()
    th.set_num_threads(1)
    patch = pytest.MonkeyPatch()
    try:
        kill_at_step(patch, 125)
        with pytest.raises(Killed):
            TwoPhaseRun(spec, run_dir, checkpoint_freq=50).train()
    finally:
        patch.undo()
        th.set_num_threads(threads)
    return spec, run_dir


def replace_line(path, number: int, text: str) -> None:
    lines = path.read_text().splitlines(keepends=True)
    lines[number - 1] = text
    path.write_text("".join(lines))


def bad_header(run) -> None:
    replace_line(run / "metrics.csv", 1, "phase,timestep,episode\n")


def short_row(run) -> None:
    replace_line(run / "metrics.csv", 3, "explore,x,1\n")


def bad_cell(run) -> None:
    first = (run / "metrics.csv").read_text().splitlines()[1].split(",")
    first[2] = "oops"  # the episode number
    replace_line(run / "metrics.csv", 2, ",".join(first) + "\n")


def versions_folder(run) -> None:
    (run / "versions.jsonl").unlink()
    (run / "versions.jsonl").mkdir()


def versions_cut(run) -> None:
    (run / "versions.jsonl").write_bytes((run / "versions.jsonl").read_bytes()[:-9])


def versions_binary(run) -> None:
    (run / "versions.jsonl").write_bytes(b"\x80\x81\xfe\n")


def versions_edited(run) -> None:
    (run / "versions.jsonl").write_text((run / "versions.jsonl").read_text().replace('"start"', '"resume"'))


def versions_foreign(run) -> None:
    (run / "versions.jsonl").write_text('{"event": "start"}\n')


def tensorboard_file(run) -> None:
    shutil.rmtree(run / "tb")
    (run / "tb").write_text("x")


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (bad_header, r"metrics\.csv line 1 has the columns"),
        (short_row, r"metrics\.csv line 3 has 3 cells"),
        (bad_cell, r"metrics\.csv line 2: episode='oops' is not a whole number"),
        (versions_folder, r"versions\.jsonl is not a file"),
        (versions_cut, r"versions\.jsonl line 1 is cut short"),
        (versions_binary, r"versions\.jsonl is not a text file"),
        (versions_edited, r"versions\.jsonl line 1 does not match its 'sha256'"),
        (versions_foreign, r"versions\.jsonl line 1 is not a provenance line of this version"),
        (tensorboard_file, r"tb is not a folder"),
    ],
)
def test_a_refused_resume_writes_nothing_and_names_the_file(killed_run, tmp_path, damage, match) -> None:
    spec, source = killed_run
    run_dir = tmp_path / "run"
    shutil.copytree(source, run_dir)
    damage(run_dir)
    before = files_of(run_dir)
    folders = sorted(path for path in run_dir.rglob("*") if path.is_dir())
    with pytest.raises(RunFolderError, match=match):
        TwoPhaseRun(spec, run_dir, checkpoint_freq=50).train(resume=True)
    assert files_of(run_dir) == before
    assert sorted(path for path in run_dir.rglob("*") if path.is_dir()) == folders


def test_a_hand_edited_state_is_refused_on_resume(killed_run, tmp_path) -> None:
    spec, source = killed_run
    run_dir = tmp_path / "run"
    shutil.copytree(source, run_dir)
    path = run_dir / "checkpoint" / "state.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "metrics_rows": 1}))  # would drop rows before it
    before = files_of(run_dir)
    with pytest.raises(RunFolderError, match=r"state\.json does not match its own 'state_sha256'"):
        TwoPhaseRun(spec, run_dir, checkpoint_freq=50).train(resume=True)
    assert files_of(run_dir) == before


def test_versions_lines_carry_a_checksum_and_read_back(killed_run) -> None:
    _, run_dir = killed_run
    (line,) = read_versions(run_dir)
    assert line["event"] == "start" and len(line["sha256"]) == 64


# -- branch and evaluate name the file -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    threads = th.get_num_threads()
    th.set_num_threads(1)
    try:
        TwoPhaseRun(tiny_spec("toc", explore=40, total=60), run_dir, checkpoint_freq=50).train()
    finally:
        th.set_num_threads(threads)
    return run_dir


def test_a_branch_refused_for_its_source_names_the_source_and_leaves_no_partial(finished_run, tmp_path) -> None:
    source = tmp_path / "source"
    shutil.copytree(finished_run, source)
    replace_line(source / "metrics.csv", 2, "explore,1,2\n")
    with pytest.raises(RunFolderError, match=rf"{source / 'metrics.csv'} line 2 has 3 cells"):
        branch_run(source, tmp_path / "branch", {"adapt.learning_rate": 1e-3})
    assert sorted(path.name for path in tmp_path.iterdir()) == ["source"]  # no branch, no branch.partial


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (
            lambda config: {**config, "bogus": 1},
            r"config\.json holds keys a run definition does not have \(\['bogus'\]",
        ),
        (
            lambda config: {key: value for key, value in config.items() if key != "env"},
            r"config\.json is not a run definition this version reads \(.*'env'",
        ),
        (lambda config: {**config, "seed": "zero"}, r"config\.json is not a run .* \(seed must be an integer"),
    ],
)
def test_branch_and_evaluate_name_a_config_they_cannot_read(finished_run, tmp_path, edit, match) -> None:
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir)
    path = run_dir / "config.json"
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))
    with pytest.raises(RunFolderError, match=match):
        load_run_spec(run_dir)
    with pytest.raises(RunFolderError, match=match):
        evaluate_run(run_dir, episodes=1)
    with pytest.raises(RunFolderError, match=match):
        branch_run(run_dir, tmp_path / "branch", {})


def test_evaluate_names_an_env_kwarg_the_env_does_not_take(finished_run, tmp_path) -> None:
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir)
    path = run_dir / "config.json"
    config = json.loads(path.read_text())
    path.write_text(json.dumps({**config, "env_kwargs": {"bogus": 1}}))
    with pytest.raises(ValueError, match=r"could not be made with env_kwargs \{'bogus': 1\}"):
        evaluate_run(run_dir, episodes=1)


# -- stop requests are what the file holds -------------------------------------------------------------------


def test_a_request_holds_a_new_token_each_time(tmp_path) -> None:
    (tmp_path / "config.json").write_text("{}")
    requests = StopRequests((tmp_path,))
    assert requests.pending() is None
    first = request_stop(tmp_path).read_text()
    assert requests.pending() == tmp_path / "STOP" and first.startswith("stop requested ")
    again = StopRequests((tmp_path,))
    assert again.pending() is None  # there before: not a request to this one
    assert request_stop(tmp_path).read_text() != first and again.pending() == tmp_path / "STOP"
    (tmp_path / "STOP").unlink()
    manual = StopRequests((tmp_path,))
    (tmp_path / "STOP").touch()  # made by hand after the run started: a request too
    assert manual.pending() == tmp_path / "STOP"


def test_stop_refuses_a_folder_that_holds_no_run(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["stop", str(tmp_path)])
    assert exited.value.code == 2
    assert "holds no run" in capsys.readouterr().err
    assert not (tmp_path / "STOP").exists()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.json").write_text("{}")
    assert main(["stop", str(tmp_path)]) == 0  # a sweep's folder
    assert (tmp_path / "STOP").is_file()


# -- the lock is an OS lock on the folder ----------------------------------------------------------------------


def test_no_file_deletion_lets_a_second_trainer_in(tmp_path) -> None:
    with lock_held_elsewhere(tmp_path):
        for path in tmp_path.iterdir():  # whatever files there are, deleted
            path.unlink()
        with pytest.raises(RunFolderError, match="being trained by another process"), RunLock(tmp_path):
            pass
        with pytest.raises(RunFolderError, match="being trained by another process"):
            TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path).train(resume=False)
    with RunLock(tmp_path):  # released with its process
        pass


def test_the_lock_falls_back_to_a_file_where_folders_cannot_be_locked(tmp_path, monkeypatch) -> None:
    import fcntl
    import stat

    real = fcntl.flock

    def no_folder_locks(fd, operation):
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(22, "Invalid argument")
        return real(fd, operation)

    monkeypatch.setattr(fcntl, "flock", no_folder_locks)
    with RunLock(tmp_path):
        assert (tmp_path / ".lock").is_file()
        with pytest.raises(RunFolderError, match="being trained by another process"), RunLock(tmp_path):
            pass


# -- the plugin's files --------------------------------------------------------------------------------------


def curiosity_callback() -> CuriosityCallback:
    env = TouchImageEnv()
    module = make_curiosity("toc", env.observation_space, env.action_space, features_dim=8, hidden_dims=(8,),
                            cnn_channels=(4, 8))  # fmt: skip
    return CuriosityCallback(module)


def test_a_full_disk_while_saving_the_curiosity_state_is_one_line_naming_the_file(tmp_path, monkeypatch) -> None:
    callback = curiosity_callback()
    path = tmp_path / "curiosity.pt"
    callback.save(str(path))
    saved = path.read_bytes()
    real_save = th.save
    monkeypatch.setattr(callback_module.th, "save", lambda obj, target: real_save(obj, "/dev/full"))  # ENOSPC
    with pytest.raises(OSError, match=rf"^{path} could not be written \(.*\): free some disk space") as error:
        callback.save(str(path))
    assert "\n" not in str(error.value)
    assert path.read_bytes() == saved and sorted(tmp_path.iterdir()) == [path]  # the old file stays, no partial


@pytest.mark.parametrize("garble", [lambda data: data[: len(data) // 2], lambda data: b"\x80\x81" * 64])
def test_loading_a_garbled_curiosity_state_names_the_file(tmp_path, garble) -> None:
    callback = curiosity_callback()
    path = tmp_path / "curiosity.pt"
    callback.save(str(path))
    path.write_bytes(garble(path.read_bytes()))
    with pytest.raises(ValueError, match=rf"^{path} is not a curiosity checkpoint \("):
        curiosity_callback().load(str(path))
