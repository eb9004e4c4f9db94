"""A first hour with the sb3-toc command line: what the install brings, what a refusal prints, help, --version."""

from __future__ import annotations

import argparse
import configparser
import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from test_sb3_toc_plotting import RUNS, write_run

from sb3_toc.lab.cli import MODULE_EXTRAS, main, missing_package_message
from sb3_toc.lab.cli_parser import build_parser
from sb3_toc.lab.phases import TwoPhaseRun
from sb3_toc.version import __version__

ROOT = Path(__file__).resolve().parents[1]
#: A run that passes every check without PyBullet: SAC on a Box-action env, the state preset.
PENDULUM = ["train", "--env", "Pendulum-v1", "--method", "sac", "--preset", "state", "--no-progress-bar"]
STEPS = ["--explore-steps", "10", "--total-steps", "20"]


def hide(monkeypatch: pytest.MonkeyPatch, package: str) -> None:
    """Make ``import package`` (and of its submodules) fail as it does where the package is not installed."""
    for name in [package, *(name for name in sys.modules if name.startswith(f"{package}."))]:
        monkeypatch.setitem(sys.modules, name, None)


def refused(arguments: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[str, str]:
    """:return: the stdout and stderr of a command that must exit with status 2"""
    with pytest.raises(SystemExit) as stopped:
        main(arguments)
    assert stopped.value.code == 2
    captured = capsys.readouterr()
    return captured.out, captured.err


# -- what the first set-up command installs, and what a missing extra says ---------------------------------------------


def test_scipy_is_a_requirement_not_an_extra() -> None:
    """sb3-toc report needs SciPy: the README's first install (minitouch and plots extras) must bring it."""
    setup = configparser.ConfigParser()
    setup.read(ROOT / "setup.cfg")
    requirements = setup["options"]["install_requires"].split()
    assert any(requirement.startswith("scipy") for requirement in requirements)


@pytest.mark.parametrize(("module", "package_and_extra"), list(MODULE_EXTRAS.items()))
def test_a_missing_package_is_named_with_its_install(module: str, package_and_extra: tuple[str, str]) -> None:
    package, extra = package_and_extra
    try:
        try:
            raise ModuleNotFoundError(f"No module named {module!r}", name=f"{module}.submodule")
        except ImportError as missing:
            raise ImportError(f"this command needs {package}") from missing
    except ImportError as error:
        message = missing_package_message(error)
    assert package in message
    assert (f'pip install -e ".[{extra}]"' if extra else "pip install -e .") in message


def test_an_import_error_of_another_module_keeps_its_message() -> None:
    assert missing_package_message(ModuleNotFoundError("No module named 'mine'", name="mine")) == (
        "No module named 'mine'"
    )


def test_plot_without_matplotlib_names_the_plots_extra(tmp_path: Path, monkeypatch, capsys) -> None:
    run_dir = write_run(tmp_path / "toc_0", "toc", 0)
    hide(monkeypatch, "matplotlib")
    _, err = refused(["plot", str(run_dir), "--out", str(tmp_path / "plot.png")], capsys)
    assert "matplotlib" in err and "[plots]" in err  # the plots extra, in the error plot_runs raises itself
    assert not (tmp_path / "plot.png").exists()


def test_report_without_scipy_names_the_install(tmp_path: Path, monkeypatch, capsys) -> None:
    run_dirs = [str(write_run(tmp_path / f"{method}_{seed}", method, seed)) for method, seed in RUNS]
    hide(monkeypatch, "scipy")
    _, err = refused(["report", *run_dirs, "--out", str(tmp_path / "out"), "--no-figure", "--reps", "10"], capsys)
    assert "scipy is a requirement of sb3-toc" in err and "pip install -e ." in err


def test_a_yaml_sweep_without_pyyaml_names_the_sweep_extra(tmp_path: Path, monkeypatch, capsys) -> None:
    grid = tmp_path / "grid.yaml"
    grid.write_text("name: first\n")
    hide(monkeypatch, "yaml")
    _, err = refused(["sweep", str(grid), "--dry-run"], capsys)
    assert "pyyaml" in err and 'pip install -e ".[sweep]"' in err


# -- train names its run folder only once the run passed its checks ----------------------------------------------------


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (["--env", "CartPole-v1"], "has a Discrete action space"),
        (["--env", "NoSuch/Env-v0"], "cannot make env 'NoSuch/Env-v0'"),
        (["--env", "Pendulum-v1", "--env-kwargs", '{"bogus": 1}'], "could not be made with env_kwargs"),
    ],
)
def test_a_refused_run_prints_no_run_folder(tmp_path: Path, capsys, change: list[str], message: str) -> None:
    out, err = refused([*PENDULUM, *STEPS, "--logdir", str(tmp_path / "logs"), *change], capsys)
    assert message in err
    assert "run folder:" not in out
    assert not (tmp_path / "logs").exists()


def test_a_folder_refused_by_its_contents_prints_no_run_folder(tmp_path: Path, capsys) -> None:
    logdir = tmp_path / "logs"
    (logdir / "Pendulum-v1__sac__0").mkdir(parents=True)
    out, err = refused([*PENDULUM, *STEPS, "--logdir", str(logdir), "--resume"], capsys)  # nothing to resume
    assert "nothing to resume" in err and "run folder:" not in out
    (logdir / "Pendulum-v1__sac__0" / "config.json").write_text("{}")
    out, err = refused([*PENDULUM, *STEPS, "--logdir", str(logdir)], capsys)  # a fresh start over a run
    assert "already holds a run" in err and "run folder:" not in out


def test_an_accepted_run_prints_its_folder_before_training(tmp_path: Path, monkeypatch, capsys) -> None:
    printed_before: list[bool] = []

    def train(run: TwoPhaseRun, resume: bool = False) -> SimpleNamespace:
        printed_before.append(f"run folder: {run.run_dir}" in capsys.readouterr().out)
        return SimpleNamespace(num_timesteps=20)

    monkeypatch.setattr(TwoPhaseRun, "train", train)
    assert main([*PENDULUM, *STEPS, "--logdir", str(tmp_path)]) == 0
    assert printed_before == [True]
    assert "done: 20 env steps" in capsys.readouterr().out


# -- help, --version and the nearest known --set key -------------------------------------------------------------------


def subcommands() -> dict[str, argparse.ArgumentParser]:
    [commands] = [action for action in build_parser()._actions if isinstance(action, argparse._SubParsersAction)]
    return dict(commands.choices)


@pytest.mark.parametrize("command", list(subcommands()))
def test_every_argument_of_every_subcommand_has_help(command: str) -> None:
    parser = subcommands()[command]
    missing = [action.dest for action in parser._actions if not action.help or action.help == argparse.SUPPRESS]
    assert not missing, f"sb3-toc {command}: no help for {missing}"


def test_the_env_example_is_a_v3_id() -> None:
    [env] = [action for action in subcommands()["train"]._actions if "--env" in action.option_strings]
    assert "-v3" in env.help and "-v1" not in env.help


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["--version"])
    assert stopped.value.code == 0
    assert capsys.readouterr().out == f"sb3-toc {__version__}\n"


def test_an_unknown_set_key_names_the_nearest_first(tmp_path: Path, capsys) -> None:
    _, err = refused([*PENDULUM, *STEPS, "--logdir", str(tmp_path), "--set", "sac.learnig_rate=0.001"], capsys)
    assert "unknown configuration key 'sac.learnig_rate': did you mean 'sac.learning_rate'" in err
    assert err.index("did you mean") < err.index("accepted are")
    _, err = refused([*PENDULUM, *STEPS, "--logdir", str(tmp_path), "--set", "zzz.qqq=1"], capsys)
    assert "did you mean" not in err and "accepted are ['sac.learning_rate'" in err


# -- evaluate on an env without touch or success -----------------------------------------------------------------------


def test_evaluate_on_an_env_without_success_or_touch_says_so(tmp_path: Path, capsys) -> None:
    """Pendulum reports no success and gives no touch reading: no success rate, and a video of its camera alone."""
    short = ["--env-kwargs", '{"max_episode_steps": 6}']
    assert main([*PENDULUM, *STEPS, *short, "--logdir", str(tmp_path)]) == 0
    run_dir = tmp_path / "Pendulum-v1__sac__0"
    evaluation = tmp_path / "evaluation.json"
    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--episodes", "2", "--device", "cpu", "--out", str(evaluation)]) == 0
    out = capsys.readouterr().out
    assert "success_rate" not in out and "steps_to_success" not in out
    assert "success: none of the env's steps reports one (no info['is_success']), so no success rate" in out
    assert "mean_episode_steps: 6" in out and "mean_return: -" in out
    written = json.loads(evaluation.read_text())
    assert written["reports_success"] == 0.0 and math.isnan(written["success_rate"])
    assert math.isnan(written["success_rate_low"]) and math.isnan(written["success_rate_high"])

    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("pygame")  # Pendulum's rgb_array camera
    video = tmp_path / "pendulum.gif"
    assert main(["evaluate", str(run_dir), "--episodes", "1", "--device", "cpu", "--video", str(video)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {video} (7 frames)" in out
    assert "touch: the env gives no reading (info['force_torque']), so the video shows its camera alone" in out
    frames = imageio.mimread(video)
    assert len(frames) == 7 and frames[0].shape[:2] == (500, 500)  # Pendulum's own frame, no panel beside it
