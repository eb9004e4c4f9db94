"""The sb3-toc command line end to end on a MiniTouch env: train (both phases), resume, refuse, evaluate, plot."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import gymnasium as gym
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from test_sb3_toc_training import TINY_OVERRIDES

import sb3_toc
from sb3_toc.envs import TouchImageEnv
from sb3_toc.lab.cli import main, parse_overrides
from sb3_toc.lab.provenance import read_versions
from sb3_toc.lab.spec import default_env_module, run_name

minitouch_envs = pytest.importorskip("minitouch_envs")

TRAIN = [
    "train",
    "--env",
    "MiniTouch/Playing-v1",
    "--method",
    "toc",
    "--explore-steps",
    "80",
    "--total-steps",
    "120",
    "--seed",
    "0",
    "--env-kwargs",
    '{"max_episode_steps": 20}',
    "--checkpoint-freq",
    "40",
    "--no-progress-bar",
] + [item for key, value in TINY_OVERRIDES.items() for item in ("--set", f"{key}={json.dumps(value)}")]


def tags(folder) -> dict[str, list[str]]:
    accumulator = EventAccumulator(str(folder), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    accumulator.Reload()
    return accumulator.Tags()


def test_train_writes_a_complete_run_folder(tmp_path, capsys) -> None:
    assert main([*TRAIN, "--logdir", str(tmp_path)]) == 0
    run_dir = tmp_path / "Playing-v1__toc__0"
    assert f"run folder: {run_dir}" in capsys.readouterr().out
    for name in (
        "config.json",
        "metrics.csv",
        "switch/model.zip",
        "switch/replay_buffer.pkl",
        "switch/curiosity.pt",
        "final/model.zip",
        "checkpoint/model.zip",
        "heatmaps_explore.npz",
        "heatmaps_adapt.npz",
    ):
        assert (run_dir / name).exists(), name
    config = json.loads((run_dir / "config.json").read_text())
    assert config["method"] == "toc" and config["resolved"]["sac"]["buffer_size"] == 400
    rows = (run_dir / "metrics.csv").read_text().splitlines()
    phases = [row.split(",")[0] for row in rows[1:]]
    assert phases.count("explore") == 80 // 20 and phases.count("adapt") == 40 // 20
    found = tags(run_dir / "tb")
    for tag in (
        "explore/touch_interaction",
        "explore/object_movement",
        "explore/success",
        "adapt/success",
        "curiosity/touch_loss",
        "train/critic_loss",
    ):
        assert tag in found["scalars"], tag
    assert "explore/heatmap_object_early" in found["images"]
    assert any(tag.startswith("config") for tag in found["tensors"])

    # The same command again refuses the existing folder; with --resume it finds the run complete.
    with pytest.raises(SystemExit) as refused:
        main([*TRAIN, "--logdir", str(tmp_path)])
    assert refused.value.code == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main([*TRAIN, "--logdir", str(tmp_path), "--resume"]) == 0
    assert "done: 120 env steps" in capsys.readouterr().out

    evaluation = tmp_path / "evaluation.json"
    assert main(["evaluate", str(run_dir), "--episodes", "2", "--out", str(evaluation)]) == 0
    out = capsys.readouterr().out
    assert "success_rate: 0" in out and "mean_episode_steps: 20" in out
    written = json.loads(evaluation.read_text())
    assert written["success_rate"] == 0 and written["episodes"] == 2 and written["deterministic"] is True
    assert written["model"] == "final/model.zip"
    assert written["success_rate_low"] == 0 and 0.5 < written["success_rate_high"] < 1
    assert written["code"]["sb3_toc"] == sb3_toc.__version__ and written["code"]["packages"]["torch"]
    # The run was started once and then only loaded (--resume of a finished run): one line of versions.jsonl.
    assert [line["event"] for line in read_versions(run_dir)] == ["start"]

    # A video of one deterministic episode: its first frame and one per step, the touch reading beside the camera.
    imageio = pytest.importorskip("imageio.v2")
    video = tmp_path / "playing.gif"
    assert main(["evaluate", str(run_dir), "--episodes", "1", "--video", str(video)]) == 0
    assert f"wrote {video} (21 frames)" in capsys.readouterr().out
    frames = imageio.mimread(video)
    from sb3_toc.lab.video import panel_width

    assert len(frames) == 21 and frames[0].shape[:2] == (256, 256 + panel_width(6))

    assert main(["plot", str(run_dir), "--out", str(tmp_path / "plot.png")]) == 0
    assert (tmp_path / "plot.png").stat().st_size > 1_000


def test_bad_arguments_exit_with_a_message(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as bad:
        main([*TRAIN, "--logdir", str(tmp_path), "--set", "sac.batchsize=3"])
    assert bad.value.code == 2
    assert "unknown configuration key 'sac.batchsize': did you mean 'sac.batch_size'" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"group\.key=value"):
        parse_overrides(["sac.batch_size"])


def test_parse_overrides_reads_json_values() -> None:
    assert parse_overrides(["sac.batch_size=128", "adapt.ent_coef=auto", "callback.refresh_freq=null"]) == {
        "sac.batch_size": 128,
        "adapt.ent_coef": "auto",
        "callback.refresh_freq": None,
    }
    assert run_name("MiniTouch/Pushing-v1", "toc", 3) == "Pushing-v1__toc__3"


def test_python_m_sb3_toc_presets() -> None:
    result = subprocess.run([sys.executable, "-m", "sb3_toc", "presets", "paper"], capture_output=True, text=True)
    assert result.returncode == 0
    assert "sac.learning_rate = 3e-05" in result.stdout and "sac.reward_scale = 100.0" in result.stdout


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (["--forward-weight", "2"], "curiosity.forward_weight=2.0: accepted is a number in [0, 1] or null"),
        (["--set", "curiosity.forward_weight=0.5", "--forward-weight", "0.2"], "forward_weight=0.2 and the override"),
        (["--method", "icm", "--features", "learned"], "takes features ['idf', 'random']"),
        (["--method", "icm", "--forward-weight", "0.5"], "takes no forward_weight"),
        (["--env", "MiniTouch/Nothing-v0"], "cannot make env 'MiniTouch/Nothing-v0'"),
        (["--seed", "-1"], "seed must be an integer in [0"),
        (["--env-module", "not_a_module"], "env_module 'not_a_module' cannot be imported"),
        (["--device", "bogus"], "unknown device 'bogus'"),
        (["--set", "sac.gamma=2"], "sac.gamma=2: accepted is a number in [0, 1]"),
        (["--set", "sac.buffer_size=0"], "sac.buffer_size=0"),
        (["--set", "sac.batch_size=abc"], "sac.batch_size='abc'"),
        (["--set", "callback.learning_rate=fast"], "callback.learning_rate='fast'"),
        (["--set", "adapt.ent_coef=-1"], "adapt.ent_coef=-1"),
        (["--set", "adapt.learning_rate=0"], "adapt.learning_rate=0"),
        (["--checkpoint-freq", "0"], "checkpoint_freq must be a positive integer"),
        (["--run-name", "../../escaped"], "--run-name must be a folder name inside --logdir"),
        (
            ["--env", "CartPole-v1", "--method", "sac"],
            "Discrete action space, but SAC takes Box actions: use --algo ppo",
        ),
        (["--env-kwargs", '{"bogus": 1}'], "could not be made with env_kwargs {'bogus': 1}"),
    ],
)
def test_bad_input_is_refused_before_anything_is_written(tmp_path, capsys, change, message) -> None:
    arguments = [*TRAIN, "--logdir", str(tmp_path / "logs"), *change]
    with pytest.raises(SystemExit) as refused:
        main(arguments)
    assert refused.value.code == 2
    captured = capsys.readouterr()
    assert message in captured.err
    assert "run folder:" not in captured.out  # named only once the run passed its checks
    assert not (tmp_path / "logs").exists()
    assert not (tmp_path / "escaped").exists()


def test_a_folder_that_cannot_be_written_is_one_line_and_exit_1(tmp_path, capsys) -> None:
    (tmp_path / "a_file").write_text("")
    with pytest.raises(SystemExit) as refused:
        main([*TRAIN, "--logdir", str(tmp_path / "a_file" / "logs")])
    assert refused.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Not a directory" in err and "check that the folder can be written" in err


def test_device_cuda_without_cuda_is_refused(tmp_path, capsys) -> None:
    th = pytest.importorskip("torch")
    if th.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(SystemExit):
        main([*TRAIN, "--logdir", str(tmp_path / "logs"), "--device", "cuda"])
    assert "device 'cuda' is not available on this machine" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


class CamTactileEnv(gym.ObservationWrapper):
    """TouchImageEnv with its keys named as a user's env might name them."""

    def __init__(self) -> None:
        super().__init__(TouchImageEnv())
        inner = self.env.observation_space
        self.observation_space = gym.spaces.Dict({"cam": inner["image"], "tactile": inner["touch"]})

    def observation(self, observation):
        return {"cam": observation["image"], "tactile": observation["touch"]}


def test_a_cam_tactile_env_in_mixed_mode_through_the_cli(tmp_path) -> None:
    if "CamTactile-v0" not in gym.registry:
        gym.register("CamTactile-v0", entry_point=CamTactileEnv, max_episode_steps=10)
    tiny = [item for key, value in TINY_OVERRIDES.items() for item in ("--set", f"{key}={json.dumps(value)}")]
    keys = ["--set", "curiosity.vision_key=cam", "--set", "curiosity.touch_key=tactile"]
    mixed = ["--set", "curiosity.reward_mode=mixed", "--set", "curiosity.intrinsic_coef=0.5"]
    arguments = ["train", "--env", "CamTactile-v0", "--explore-steps", "60", "--total-steps", "80"]
    assert main([*arguments, "--logdir", str(tmp_path), "--no-progress-bar", *tiny, *keys, *mixed]) == 0
    run_dir = tmp_path / "CamTactile-v0__toc__0"
    config = json.loads((run_dir / "config.json").read_text())
    assert config["env_module"] is None  # not MiniTouch: nothing imported for it
    with open(run_dir / "metrics.csv", newline="") as file:
        rows = [row for row in csv.DictReader(file) if row["phase"] == "explore"]
    # Mixed: the trained return is the task's plus half the intrinsic rewards (which are positive).
    assert rows and all(float(row["trained_return"]) > float(row["task_return"]) > 0 for row in rows)


def test_default_env_module() -> None:
    assert default_env_module("MiniTouch/Playing-v1") == "minitouch_envs"
    assert default_env_module("Pendulum-v1") is None


def test_touch_panel_draws_each_component_with_its_scale_and_labels() -> None:
    import numpy as np

    from sb3_toc.lab.video import _BAR_COLOURS, _BAR_WIDTH, _FOOTER, _HEADER, _bar_left, panel_width, touch_panel

    height = 100
    panel = touch_panel([50.0, 0, 0, 0, -25.0, 80.0], height=height, scale=50.0)
    assert panel.shape == (height, panel_width(6), 3) and panel.dtype.name == "uint8"
    top, bottom = _HEADER + 4, height - _FOOTER
    middle, half = (top + bottom) // 2, (bottom - top) // 2
    left_x = panel[:, _bar_left(0) + _BAR_WIDTH // 2]
    right_y = panel[:, _bar_left(4) + _BAR_WIDTH // 2]
    right_z = panel[:, _bar_left(5) + _BAR_WIDTH // 2]
    assert (left_x[middle - half + 1 : middle] == _BAR_COLOURS[0]).all()  # +50 N: full height upwards
    assert (right_y[middle + 1 : middle + half // 2] == _BAR_COLOURS[1]).all()  # -25 N: half height downwards
    assert not (right_y[middle + half // 2 + 2 : bottom] == _BAR_COLOURS[1]).all(axis=1).any()
    assert (right_z[middle - half - 1] == 255).all()  # 80 N is beyond the scale: a white cap at its end
    # The header (unit), the scale's numbers and the axis and finger names are drawn as text (light pixels).
    assert (panel[:_HEADER, :] > 150).any() and (panel[bottom:, :] > 150).any()
    assert (panel[:, : _bar_left(0) - 2] > 150).any()  # "+50", "0", "-50" left of the bars
    empty = touch_panel(None, height=height, scale=50.0)
    assert not (empty[top:bottom, _bar_left(0) :][..., None, :] == np.array(_BAR_COLOURS)).all(-1).any()
    with pytest.raises(ValueError, match=r"need height >= 64 and scale > 0, got 32 and 50\.0"):
        touch_panel([0.0] * 6, height=32, scale=50.0)
