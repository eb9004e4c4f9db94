"""Branches: the downstream phase trained again from a run's switch with other adapt.* settings."""

from __future__ import annotations

import csv
import json

import pytest
import torch as th
from test_sb3_toc_training import tiny_spec  # the training tests' runs of a few seconds

from sb3_toc import SharedEncoderSAC
from sb3_toc.lab import TwoPhaseRun, branch_name, branch_run, branch_spec
from sb3_toc.lab.cli import main
from sb3_toc.lab.provenance import read_versions

pytest.importorskip("minitouch_envs")


def metrics(run_dir) -> list[dict[str, str]]:
    with (run_dir / "metrics.csv").open() as file:
        return list(csv.DictReader(file))


def weights(model: SharedEncoderSAC) -> dict[str, th.Tensor]:
    return model.policy.state_dict()


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A finished ToC run: 100 exploration steps, then 60 downstream steps."""
    run_dir = tmp_path_factory.mktemp("source") / "run"
    threads = th.get_num_threads()
    th.set_num_threads(1)  # as the tests' autouse fixture, which a module-scoped fixture runs before
    try:
        TwoPhaseRun(tiny_spec("toc"), run_dir, checkpoint_freq=50).train()
    finally:
        th.set_num_threads(threads)
    return run_dir


def test_a_branch_with_no_change_trains_what_the_source_trained_after_its_switch(source, tmp_path) -> None:
    model = branch_run(source, tmp_path / "branch", {}, checkpoint_freq=50)
    assert model.num_timesteps == 160
    ours, theirs = metrics(tmp_path / "branch"), metrics(source)
    assert [row["phase"] for row in ours].count("explore") == [row["phase"] for row in theirs].count("explore") > 0
    assert ours == theirs  # the same exploration rows, copied, and the same downstream rows, trained again
    source_model = SharedEncoderSAC.load(source / "final" / "model.zip")
    for name, value in weights(model).items():
        assert th.equal(value, weights(source_model)[name]), name
    record = json.loads((tmp_path / "branch" / "branch.json").read_text())
    assert record == {"source": str(source), "switch_step": 100, "overrides": {}, "total_steps": 160}
    # Its versions.jsonl: the source's start (the exploration it reuses), then the branch's process at the switch.
    versions = read_versions(tmp_path / "branch")
    assert versions[:-1] == read_versions(source) and len(versions) == 2
    assert (versions[-1]["event"], versions[-1]["num_timesteps"]) == ("resume", 100)


def test_a_branch_changes_the_downstream_settings_only(source, tmp_path) -> None:
    changes = {"adapt.ent_coef": "auto", "adapt.learning_rate": 1e-3}
    model = branch_run(source, tmp_path / "branch", changes, total_steps=200, checkpoint_freq=50)
    assert model.num_timesteps == 200
    config = json.loads((tmp_path / "branch" / "config.json").read_text())
    saved = json.loads((source / "config.json").read_text())
    assert config["resolved"]["adapt"] == {"ent_coef": "auto", "learning_rate": 1e-3}
    assert {key: value for key, value in config["resolved"].items() if key != "adapt"} == {
        key: value for key, value in saved["resolved"].items() if key != "adapt"
    }
    assert config["total_steps"] == 200 and config["explore_steps"] == saved["explore_steps"]
    ours, theirs = metrics(tmp_path / "branch"), metrics(source)
    explore = [row for row in theirs if row["phase"] == "explore"]
    assert ours[: len(explore)] == explore
    assert int(ours[-1]["timestep"]) > int(theirs[-1]["timestep"])  # 40 more downstream steps
    assert model.ent_coef_optimizer is not None  # "auto": the coefficient is tuned again
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    # An ordinary run folder: resuming it returns its final model; the source is untouched.
    assert TwoPhaseRun(branch_spec(source, changes, 200), tmp_path / "branch").train(resume=True).num_timesteps == 200
    assert metrics(source) == theirs


def test_a_branch_killed_part_way_resumes(source, tmp_path, monkeypatch) -> None:
    class Killed(Exception):
        pass

    save = TwoPhaseRun.save_checkpoint

    def save_then_kill(self, phase, exact=False):
        save(self, phase, exact)
        raise Killed

    changes = {"adapt.ent_coef": 0.05}
    with monkeypatch.context() as patch:
        patch.setattr(TwoPhaseRun, "save_checkpoint", save_then_kill)
        with pytest.raises(Killed):
            branch_run(source, tmp_path / "branch", changes, checkpoint_freq=20)
    assert (tmp_path / "branch" / "checkpoint").is_dir() and not (tmp_path / "branch" / "final").exists()
    with pytest.raises(FileExistsError, match="already exists"):
        branch_run(source, tmp_path / "branch", changes)
    assert branch_run(source, tmp_path / "branch", changes, resume=True, checkpoint_freq=20).num_timesteps == 160
    with pytest.raises(ValueError, match="another configuration"):
        branch_run(source, tmp_path / "branch", {"adapt.ent_coef": 0.5}, resume=True)


def test_bad_branches_are_refused_before_anything_is_written(source, tmp_path) -> None:
    with pytest.raises(ValueError, match=r"only the downstream settings \(adapt\.\*\), got \['sac.learning_rate'\]"):
        branch_run(source, tmp_path / "a", {"sac.learning_rate": 1e-3})
    with pytest.raises(ValueError, match="above the exploration's 100 steps, got 100"):
        branch_run(source, tmp_path / "a", {}, total_steps=100)
    with pytest.raises(ValueError, match=r"adapt\.ent_coef"):
        branch_run(source, tmp_path / "a", {"adapt.ent_coef": -1.0})
    unfinished = tmp_path / "unfinished"
    unfinished.mkdir()
    (unfinished / "config.json").write_text((source / "config.json").read_text())
    with pytest.raises(FileNotFoundError, match="exploration has not finished"):
        branch_run(unfinished, tmp_path / "a", {})
    with pytest.raises(FileNotFoundError, match=r"config\.json does not exist"):
        branch_run(tmp_path / "nothing", tmp_path / "a", {})
    assert not (tmp_path / "a").exists() and not (tmp_path / "a.partial").exists()


def test_a_branch_that_fails_before_training_leaves_nothing_and_can_be_run_again(source, tmp_path, monkeypatch) -> None:
    class EnvFault(RuntimeError):
        pass

    def failing_adapt(self, *args, **kwargs):
        raise EnvFault("the env could not start")

    with monkeypatch.context() as patch:
        patch.setattr(TwoPhaseRun, "adapt", failing_adapt)
        with pytest.raises(EnvFault):
            branch_run(source, tmp_path / "branch", {"adapt.ent_coef": 0.05})
    assert not (tmp_path / "branch").exists() and not (tmp_path / "branch.partial").exists()
    assert branch_run(source, tmp_path / "branch", {"adapt.ent_coef": 0.05}).num_timesteps == 160  # the retry


def test_a_branch_of_a_garbled_switch_is_refused_before_anything_is_made(source, tmp_path) -> None:
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(source, copy)
    buffer = copy / "switch" / "replay_buffer.pkl"
    data = bytearray(buffer.read_bytes())
    data[len(data) // 2] ^= 0xFF  # the same size
    buffer.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"replay_buffer\.pkl does not match the SHA-256"):
        branch_run(copy, tmp_path / "branch", {})
    assert not (tmp_path / "branch").exists() and not (tmp_path / "branch.partial").exists()


def test_branch_names() -> None:
    assert branch_name("runs/x/Opening-v1__toc__0", {"adapt.ent_coef": "auto", "adapt.learning_rate": 3e-4}) == (
        "Opening-v1__toc__0__adapt.ent_coef=auto__adapt.learning_rate=0.0003"
    )
    assert branch_name("a", {}, total_steps=90_000) == "a__total_steps=90000"


def test_command_line_branch(source, tmp_path, capsys) -> None:
    logdir = tmp_path / "branches"
    argv = ["branch", str(source), "--set", "adapt.ent_coef=auto", "--logdir", str(logdir), "--no-progress-bar"]
    assert main([*argv, "--checkpoint-freq", "50"]) == 0
    assert (logdir / f"{source.name}__adapt.ent_coef=auto" / "final" / "model.zip").exists()
    assert "done: 160 env steps" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main(["branch", str(source), "--set", "sac.tau=0.1", "--logdir", str(logdir)])
    assert exit_info.value.code == 2
    refused = capsys.readouterr()
    assert "only the downstream settings" in refused.err and "run folder:" not in refused.out  # no folder named


def test_a_branch_without_keep_checkpoint_keeps_its_switch_and_final_model(source, tmp_path, capsys) -> None:
    logdir = tmp_path / "branches"
    argv = ["branch", str(source), "--set", "adapt.ent_coef=auto", "--logdir", str(logdir), "--no-progress-bar"]
    assert main([*argv, "--checkpoint-freq", "50", "--no-keep-checkpoint"]) == 0
    branch = logdir / f"{source.name}__adapt.ent_coef=auto"
    assert (branch / "final" / "model.zip").is_file() and (branch / "switch" / "replay_buffer.pkl").is_file()
    assert not (branch / "checkpoint").exists()
    assert (source / "checkpoint" / "replay_buffer.pkl").is_file()  # the source's own folder is not touched
