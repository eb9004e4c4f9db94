"""The results/ scripts: the downstream comparison's (issue 15: collect_runs.py, downstream_table.py, ...) and
regenerate.py, which remakes every committed table (issue 32)."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import shutil
import sys
from pathlib import Path

import pytest

from sb3_toc.lab.plotting import load_run

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "results" / "archive" / "downstream" / "opening_v1" / "Opening-v1__toc__0"


def _script(name: str):
    """:return: the script ``<name>.py`` of ``results/`` (at its top or in its claim's folder) as a module"""
    found = [path for path in (ROOT / "results").rglob(f"{name}.py") if "minigrid" not in path.parts]
    assert len(found) == 1, found
    spec = importlib.util.spec_from_file_location(name, found[0])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # as importlib's recipe does (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


@pytest.fixture()
def run_copy(tmp_path: Path) -> Path:
    copy = tmp_path / RUN.name
    shutil.copytree(RUN, copy, ignore=shutil.ignore_patterns("*.npz"))
    return copy


def test_run_figures_read_both_evaluations(run_copy: Path):
    table = _script("downstream_table")
    figures = table.run_figures(load_run(run_copy))
    assert list(figures) == list(table.FIGURES)
    deterministic = json.loads((run_copy / "evaluation.json").read_text())["success_rate"]
    sampled = json.loads((run_copy / "evaluation_stochastic.json").read_text())["success_rate"]
    assert figures["eval_success"] == deterministic
    assert figures["eval_success_sampled"] == sampled
    assert 0.0 <= figures["exploration_success"] <= 1.0 and 0.0 <= figures["success"] <= 1.0
    # The first downstream success, counted from the switch, against metrics.csv's own rows.
    with (run_copy / "metrics.csv").open(newline="") as file:
        rows = [row for row in csv.DictReader(file) if row["phase"] == "adapt" and float(row["success"]) > 0]
    first = min(int(row["timestep"]) for row in rows)
    assert (
        figures["first_adapt_success_step"]
        == first - json.loads((run_copy / "config.json").read_text())["explore_steps"]
    )
    assert 0 < figures["first_adapt_success_step"] <= 30000


def test_run_figures_without_sampled_evaluation_is_nan(run_copy: Path):
    (run_copy / "evaluation_stochastic.json").unlink()
    figures = _script("downstream_table").run_figures(load_run(run_copy))
    assert math.isnan(figures["eval_success_sampled"])
    assert not math.isnan(figures["eval_success"])


def test_run_figures_refuse_a_deterministic_file_as_sampled(run_copy: Path):
    shutil.copy(run_copy / "evaluation.json", run_copy / "evaluation_stochastic.json")
    with pytest.raises(ValueError, match="deterministic=True"):
        _script("downstream_table").run_figures(load_run(run_copy))


def test_exploration_out_of_bounds_counts_early_ends_without_success(tmp_path: Path):
    pytest.importorskip("minitouch_envs")
    import numpy as np

    from sb3_toc.lab.plotting import Run

    table = _script("downstream_table")
    # Four exploration episodes: a time-out, an early end without success (the cube left the bounds), a success
    # (also early) and another time-out; one downstream episode that ended early does not count.
    explore = {"timestep": [200, 257, 377, 577], "episode_steps": [200, 57, 120, 200], "success": [0, 0, 1, 0]}
    adapt = {"timestep": [640], "episode_steps": [63], "success": [0]}
    phases = {
        name: {key: np.array(values, dtype=float) for key, values in columns.items()}
        for name, columns in (("explore", explore), ("adapt", adapt))
    }
    config = {"explore_steps": 600, "total_steps": 1200}
    run = Run(tmp_path, "toc", 0, "MiniTouch/Picking-v1", phases, config)
    assert table.time_limit("MiniTouch/Picking-v1") == 200
    assert table.run_figures(run)["exploration_out_of_bounds"] == 0.25
    # A run that gave gym.make its own limit (57 steps) is read against that one: two of its three episodes are
    # time-outs, not the three of three that the registered 200 steps would make them.
    short = {"timestep": [57, 87, 144], "episode_steps": [57, 30, 57], "success": [0, 0, 0]}
    short_phases = {
        "explore": {key: np.array(values, dtype=float) for key, values in short.items()},
        "adapt": phases["adapt"],
    }
    short_config = {**config, "env_kwargs": {"max_episode_steps": 57}}
    assert table.time_limit("MiniTouch/Picking-v1", short_config["env_kwargs"]) == 57
    short_run = Run(tmp_path, "toc", 0, "MiniTouch/Picking-v1", short_phases, short_config)
    assert table.run_figures(short_run)["exploration_out_of_bounds"] == 1 / 3
    # An id with no registered time limit gives NaN, not a share computed against a guessed one.
    assert math.isnan(table.time_limit("NoSuchEnv-v0"))
    unknown = Run(tmp_path, "toc", 0, "NoSuchEnv-v0", phases, config)
    assert math.isnan(table.run_figures(unknown)["exploration_out_of_bounds"])


def test_collect_runs_evaluates_both_ways_and_copies_small_files(tmp_path: Path):
    pytest.importorskip("minitouch_envs")
    from test_sb3_toc_cli import TRAIN

    from sb3_toc.lab.cli import main

    runs, out = tmp_path / "runs", tmp_path / "out"
    assert main([*TRAIN, "--logdir", str(runs)]) == 0
    collect_runs = _script("collect_runs")
    assert collect_runs.collect(runs, out, episodes=1) == ["Playing-v1__toc__0"]
    copied = out / "Playing-v1__toc__0"
    assert not (copied / "evaluation_stochastic.json").exists()
    assert json.loads((copied / "evaluation.json").read_text())["deterministic"] is True
    # The run is named by its folder, not by the path of the machine that trained it.
    assert str(tmp_path) in (runs / "Playing-v1__toc__0" / "evaluation.json").read_text()
    assert json.loads((copied / "evaluation.json").read_text())["run_dir"] == "Playing-v1__toc__0"
    assert str(tmp_path) not in (copied / "evaluation.json").read_text()
    # Again with sampled actions: the deterministic evaluation is kept, the sampled one added and copied.
    before = (copied / "evaluation.json").read_text()
    assert collect_runs.collect(runs, out, episodes=1, sampled=True) == ["Playing-v1__toc__0"]
    assert (copied / "evaluation.json").read_text() == before
    sampled = json.loads((copied / "evaluation_stochastic.json").read_text())
    assert sampled["deterministic"] is False and sampled["episodes"] == 1
    assert {path.name for path in copied.iterdir()} >= {"config.json", "metrics.csv", "heatmaps_explore.npz"}
    assert not any(path.suffix in (".zip", ".pkl", ".pt") for path in copied.rglob("*"))
    figures = _script("downstream_table").run_figures(load_run(copied))
    assert figures["eval_success_sampled"] == sampled["success_rate"]


def _runs_csv(path: Path, rows: list[dict[str, object]]) -> Path:
    columns = ["run", "method", "seed", *(name for name, *_ in _script("downstream_overview").FIGURES)]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=columns, restval="nan")
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_overview_means_and_improvement_over_sac(tmp_path: Path):
    overview = _script("downstream_overview")
    rows = [
        {"run": f"sac{seed}", "method": "sac", "seed": seed, "exploration_success": value, "success": 0.1}
        for seed, value in enumerate((0.1, 0.2, 0.3))
    ]
    rows += [
        {"run": f"toc{seed}", "method": "toc", "seed": seed, "exploration_success": value, "success": 0.1}
        for seed, value in enumerate((0.25, 0.4, 0.5))
    ]
    table = overview.task_rows(overview.read_runs(_runs_csv(tmp_path / "runs.csv", rows)))
    by = {(row["method"], row["figure"]): row for row in table}
    table = overview.task_rows(overview.read_runs(_runs_csv(tmp_path / "reversed.csv", rows[::-1])))
    assert list(dict.fromkeys(row["method"] for row in table)) == ["sac", "toc"]  # SAC first, as in every table
    toc = by[("toc", "exploration_success")]
    assert toc["n"] == 3 and toc["mean"] == pytest.approx(0.38333333) and toc["median"] == pytest.approx(0.4)
    assert toc["mean_low"] <= toc["mean"] <= toc["mean_high"]
    # 8 of the 9 (ToC, SAC) pairs have ToC above; the ninth (0.25 against 0.3) below.
    assert toc["p_over_sac"] == pytest.approx(8 / 9)
    assert by[("toc", "success")]["p_over_sac"] == pytest.approx(0.5)  # all ties count half
    assert math.isnan(by[("sac", "exploration_success")]["p_over_sac"])
    # A column the runs leave empty (no sampled evaluation): no seeds, no estimate, no comparison.
    empty = by[("toc", "eval_success_sampled")]
    assert empty["n"] == 0 and math.isnan(empty["mean"]) and math.isnan(empty["p_over_sac"])


def test_overview_names_a_missing_folder_and_reads_the_random_reference(tmp_path: Path, monkeypatch):
    overview = _script("downstream_overview")
    _runs_csv(tmp_path / "pushing_v1" / "runs.csv", [{"run": "a", "method": "sac", "seed": 0, "success": 0.5}])
    reference = tmp_path / "random.csv"
    reference.write_text("task,episode,success,steps\nMiniTouch/Pushing-v1,0,1,9\nMiniTouch/Pushing-v1,1,0,200\n")
    monkeypatch.setattr(overview, "DOWNSTREAM", tmp_path)
    monkeypatch.setattr(overview, "RANDOM", reference)
    monkeypatch.setattr("sys.argv", ["downstream_overview.py", "--out", str(tmp_path / "overview")])
    overview.main()
    text = (tmp_path / "overview.md").read_text()
    assert "No `opening_v1/runs.csv` yet." in text and "No `picking_v1/runs.csv` yet." in text
    assert "| random actions | 2 episodes | 0.500 [Wilson" in text
    assert "exploration success toc 0.403" in text  # the paper's Pushing number beside ours
    with (tmp_path / "overview.csv").open(newline="") as file:
        written = list(csv.DictReader(file))
    assert {row["task"] for row in written} == {"MiniTouch/Pushing-v1"}
    assert float(next(row for row in written if row["figure"] == "success")["mean"]) == 0.5
    assert "MiniTouch/Opening-v1" not in overview.random_rates(reference)


def test_regenerate_downstream_all_outputs_for_a_new_folder(tmp_path: Path, monkeypatch):
    tables = _script("regenerate_downstream")
    folder = tables.DOWNSTREAM / "new_grid"
    shutil.copytree(RUN, tmp_path / folder / RUN.name, ignore=shutil.ignore_patterns("*.npz"))
    shutil.copy(ROOT / tables.DOWNSTREAM / "random_reference_v1.csv", tmp_path / tables.DOWNSTREAM)
    monkeypatch.setattr(tables, "ROOT", tmp_path)
    (table,) = tables.commands(folder)  # a new folder has no report/ nor heat maps yet: its tables only
    assert Path(table[1]).name == "downstream_table.py" and table[2] == str(folder)
    assert table[table.index("--random") + 1] == str(tables.DOWNSTREAM / "random_reference_v1.csv")
    table_again, report, heatmaps, heatmaps_adapt = tables.commands(folder, all_outputs=True)
    assert table_again == table
    assert report[1:] == ["-m", "sb3_toc", "report", str(folder), "--out", str(folder / "report")]
    assert Path(heatmaps[1]).name == "heatmap_figures.py" and "--phase" not in heatmaps
    assert heatmaps[heatmaps.index("--out") + 1] == str(folder / "heatmaps.png")
    assert heatmaps_adapt[3:5] == ["--phase", "adapt"]
    assert heatmaps_adapt[heatmaps_adapt.index("--table") + 1] == str(folder / "hand_range_adapt.csv")


def test_regenerate_check_remakes_the_committed_parity_table():
    # One cheap step on committed files (the parity JSON files; numpy only), run in a scratch copy: its table.md is
    # the committed one byte for byte, and nothing is written into the checkout.
    regenerate = _script("regenerate")
    (step,) = [step for step in regenerate.steps() if step.name == "parity"]
    assert step.command == ("python", "benchmarks/reference_parity.py", "--table", "results/parity")
    committed = (ROOT / "results" / "parity" / "table.md").read_bytes()
    (outcome,) = regenerate.run([step], check=True)
    assert outcome.outputs == {"results/parity/table.md": "same"} and outcome.reproduced
    assert (ROOT / "results" / "parity" / "table.md").read_bytes() == committed


def test_regenerate_reports_a_changed_output_and_writes_it_back_without_check(tmp_path: Path):
    regenerate = _script("regenerate")
    shutil.copytree(ROOT / "results" / "parity", tmp_path / "results" / "parity")
    (tmp_path / "benchmarks").mkdir()
    shutil.copy(ROOT / "benchmarks" / "reference_parity.py", tmp_path / "benchmarks")
    table = tmp_path / "results" / "parity" / "table.md"
    table.write_text(table.read_text().replace("28/200 = 0.140", "28/200 = 0.141"))
    edited = table.read_text()
    command = ("python", "benchmarks/reference_parity.py", "--table", "results/parity")
    step = regenerate.Step("parity", command, ("results/parity/table.md",))
    (outcome,) = regenerate.run([step], root=tmp_path, check=True)
    assert outcome.outputs["results/parity/table.md"].startswith("differs: -1 +1") and not outcome.reproduced
    assert table.read_text() == edited  # --check writes nothing
    regenerate.run([step], root=tmp_path)
    assert table.read_bytes() == (ROOT / "results" / "parity" / "table.md").read_bytes()
    # A command that prints its table is checked row by row against the README that shows it.
    readme = tmp_path / "results" / "README.md"
    readme.write_text("| a | b |\n")
    printing = regenerate.Step(
        "echo", ("python", "-c", "print('| a | b |'); print('| c | d |')"), table_in="results/README.md"
    )
    (printed,) = regenerate.run([printing], root=tmp_path, check=True)
    assert printed.rows == 2 and printed.missing == ["| c | d |"] and not printed.reproduced


class _TouchEnv:
    """A stand-in for a MiniTouch task (no physics): the hand moves by the action, the cube jitters, contacts come from
    a seeded coin, success while the hand is near the cube, an early end now and then; the info keys the probing
    scripts read. ``episodes`` keeps, per episode, the reset's info and the infos of its steps."""

    def __init__(self, report_success: bool = True) -> None:
        import gymnasium as gym
        import numpy as np

        self.report_success = report_success
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.task = type("Task", (), {"hand_low": np.array([-0.1, -0.1, 0.0]), "hand_high": np.array([0.1, 0.1, 0.2])})
        self.unwrapped = self
        self.episodes: list[tuple[dict, list[dict]]] = []

    def reset(self, seed: int | None = None, options: dict | None = None):
        import numpy as np

        self.rng = np.random.default_rng(seed)
        self.hand, self.cube, self.steps = self.rng.uniform(-0.1, 0.1, 3), self.rng.uniform(-0.1, 0.1, 3), 0
        info = {"ee_position": self.hand.copy(), "object_position": self.cube.copy()}
        self.episodes.append((info, []))
        return self.hand.astype(np.float32), info

    def step(self, action):
        import numpy as np

        self.steps += 1
        self.hand = np.clip(self.hand + 0.02 * np.asarray(action, dtype=np.float64)[:3], -0.1, 0.2)
        self.cube = self.cube + self.rng.normal(0.0, 0.001, 3)
        info = {
            "ee_position": self.hand.copy(),
            "object_position": self.cube.copy(),
            "contact": bool(self.rng.random() < 0.4),
            "table_contact": bool(self.rng.random() < 0.2),
            "force_torque": self.rng.normal(0.0, 1.0, 6),
        }
        if self.report_success:
            info["is_success"] = bool(np.linalg.norm(self.hand[:2] - self.cube[:2]) < 0.05)
        self.episodes[-1][1].append(info)
        terminated = bool(self.rng.random() < 0.03)
        return self.hand.astype(np.float32), 0.0, terminated, self.steps >= 60, info

    def close(self) -> None:
        pass


def _onsets(flags: list[bool]) -> int:
    """:return: the steps where a flag turned true (the first step counts if it is)"""
    return sum(now and not before for before, now in zip([False, *flags], flags))


@pytest.mark.parametrize("report_success", [True, False])
def test_policy_probe_counts_contact_onsets_and_success_per_episode(report_success: bool):
    pytest.importorskip("minitouch_envs")
    import numpy as np

    probe = _script("policy_probe")
    envs: list[_TouchEnv] = []

    def make_env() -> _TouchEnv:
        envs.append(_TouchEnv(report_success))
        return envs[-1]

    rng = np.random.default_rng(0)
    row = probe.probe(lambda observation, env: (rng.uniform(-1, 1, 4), None, None), make_env, 6, seed=11)
    episodes = [infos for _, infos in envs[0].episodes]
    contacts = [_onsets([info["contact"] for info in infos]) for infos in episodes]
    assert row["contacts_per_episode"] == np.mean(contacts) and max(contacts) > 1
    assert row["steps_touching"] == np.mean([info["contact"] for infos in episodes for info in infos])
    if report_success:
        successes = [any(info["is_success"] for info in infos) for infos in episodes]
        assert row["success_rate"] == np.mean(successes) and 0 < row["success_rate"] < 1
    else:  # an env that reports no success gets no success rate (not 0)
        assert "success_rate" not in row
    assert math.isnan(row["actor_std"])  # a policy without a mean and std


def test_hand_drift_reads_the_hand_at_step_50_and_counts_success(monkeypatch):
    pytest.importorskip("minitouch_envs")
    import numpy as np

    drift = _script("hand_drift")
    envs: list[_TouchEnv] = []

    def make(task: str) -> _TouchEnv:
        envs.append(_TouchEnv())
        return envs[-1]

    monkeypatch.setattr(drift.gym, "make", make)
    for policy in ("zero", "random"):
        row = drift.run("Test/Touch-v0", policy, 8, seed=5)
        episodes = envs[-1].episodes
        lengths = [len(infos) for _, infos in episodes]
        assert min(lengths) < 50 < max(lengths)  # episodes ending before step 50 count their last step
        at_50 = [
            np.linalg.norm(infos[min(50, len(infos)) - 1]["ee_position"] - reset["ee_position"])
            for reset, infos in episodes
        ]
        assert row["drift_50_cm"] == 100 * float(np.mean(at_50))
        successes = [any(info["is_success"] for info in infos) for _, infos in episodes]
        assert row["success"] == np.mean(successes)


def test_late_window_is_the_last_quarter_of_the_steps():
    import numpy as np

    from sb3_toc.lab.report import late_window

    # The downstream phase of 600 + 600 steps: its last quarter is after step 1,050; all steps of 1,001: after 751.
    ends = np.array([600, 1049, 1050, 1051, 1200])
    assert late_window(ends, 600, 1200).tolist() == [False, False, False, True, True]
    assert late_window(np.array([750, 751, 752]), 0, 1001).tolist() == [False, False, True]
    assert late_window(np.array([]), 0, 100).shape == (0,)


def test_no_script_needs_pythonpath_or_a_sys_path_hack():
    # A script that imports a sibling imports it from its file (sb3_toc.lab.spec.import_env_module), so each runs
    # from the repository root as `python results/<folder>/<script>.py`, with no PYTHONPATH=results.
    scripts = list((ROOT / "results").rglob("*.py"))
    assert len(scripts) > 20
    hacks = [str(path.relative_to(ROOT)) for path in scripts if "sys.path" in path.read_text()]
    assert hacks == []


def test_the_top_of_results_holds_no_script_but_regenerate():
    """Each script lives in the folder of the claim it serves (issue 46)."""
    top = sorted(path.name for path in (ROOT / "results").iterdir() if path.suffix in (".py", ".sh"))
    assert top == ["regenerate.py"]


def test_state_table_of_the_pilot_is_the_committed_one_and_reads_the_runs():
    state_table = _script("state_table")
    pilot = ROOT / "results" / "state" / "pilot"
    table = state_table.state_table([str(pilot)], "opening")
    assert table == (pilot / "table.md").read_text()
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ")[1:] for line in table.splitlines() if "|" in line}
    # ToC opened the door in 11 of 257 exploration episodes and 3 of 251 downstream ones (results/state/README.md).
    assert rows["exploration success"][1].startswith("0.0428 (one run: no interval)")
    assert rows["success"][1].startswith("0.012 ") and "P(> SAC) 1.00" in rows["success"][1]
    assert rows["episode steps (downstream successes)"][0] == "- (n 0)"  # SAC had no downstream success
    assert rows["exploration success"][2] == "0/200 [0.000, 0.019]"  # random actions on Opening-v2
    assert rows["touch interaction (exploration, N^2)"][3].rstrip(" |") == "600.1 / 288.0 / 43.6"
    # The first exploration episode that opened the door: ToC's 149th (of 257), SAC none of its 250.
    assert "- toc: seed 0: episode 149 (step 29,754)" in table.splitlines()
    assert "- sac: seed 0: none in 250 episodes" in table.splitlines()


def test_state_table_refuses_runs_of_two_env_versions(tmp_path):
    state_table = _script("state_table")
    pilot = ROOT / "results" / "state" / "pilot"
    for name in ("OpeningState-v2__sac__0", "OpeningState-v2__toc__0"):
        shutil.copytree(pilot / name, tmp_path / name)
    config = json.loads((tmp_path / "OpeningState-v2__toc__0" / "config.json").read_text())
    config["env"] = "MiniTouch/OpeningState-v3"
    (tmp_path / "OpeningState-v2__toc__0" / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="several env versions"):
        state_table.state_table([str(tmp_path)], "opening")


def test_state_table_gives_an_ablations_runs_their_own_column(tmp_path):
    """The lambda ablation (results/opening_v3_lambda): ToC runs of one seed and two lambdas are two columns."""
    state_table = _script("state_table")
    pilot = ROOT / "results" / "state" / "pilot"
    for name in ("OpeningState-v2__sac__0", "OpeningState-v2__toc__0"):
        shutil.copytree(pilot / name, tmp_path / name)
    shutil.copytree(pilot / "OpeningState-v2__toc__0", tmp_path / "OpeningState-v2__toc__0__forward_weight=1.0")
    config_file = tmp_path / "OpeningState-v2__toc__0__forward_weight=1.0" / "config.json"
    config = json.loads(config_file.read_text())
    config["forward_weight"] = 1.0
    config_file.write_text(json.dumps(config))
    table = state_table.state_table([str(tmp_path)], "opening")
    header = next(line for line in table.splitlines() if line.startswith("| metric"))
    # summarize's order: SAC first, then by method and label (null: the method's default lambda, 0.5).
    assert header.split(" | ")[1:4] == ["sac", "toc (forward_weight=1.0)", "toc (forward_weight=null)"]
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ")[1:] for line in table.splitlines() if "|" in line}
    # The copy holds the same episodes: both columns give the pilot's ToC figure.
    assert rows["exploration success"][1].startswith("0.0428 ") and rows["exploration success"][2].startswith("0.0428 ")
    assert "- toc (forward_weight=1.0): seed 0: episode 149 (step 29,754)" in table.splitlines()
    assert "- toc (forward_weight=null): seed 0: episode 149 (step 29,754)" in table.splitlines()


def test_state_progress_counts_the_pilots_successes_per_phase():
    state_progress = _script("state_progress")
    lines = state_progress.progress_table([str(ROOT / "results" / "state" / "pilot")], window=50)
    rows = {line.split(" | ")[0].lstrip("| "): line.rstrip(" |").split(" | ")[1:] for line in lines[2:]}
    # ToC: 11 of 257 exploration and 3 of 251 downstream episodes opened the door (results/state/README.md).
    toc, sac = rows["OpeningState-v2__toc__0"], rows["OpeningState-v2__sac__0"]
    assert (toc[0], toc[2], toc[4]) == ("adapt", "11 / 257 (1 / 50)", "3 / 251 (3 / 50)")
    assert toc[3] == "522 / 1,929"  # mean touch interaction of its first and last 50 exploration episodes
    assert sac[1] == "100,000"
    assert sac[2] == sac[4] == "0 / 250 (0 / 50)"
    with pytest.raises(ValueError, match="window=0"):
        state_progress.progress_table([str(ROOT / "results" / "state" / "pilot")], window=0)


def test_state_progress_curves_split_each_phase_into_blocks():
    state_progress = _script("state_progress")
    lines = state_progress.curve_table([str(ROOT / "results" / "state" / "pilot")], block=100)
    rows = [line.rstrip(" |").split(" | ") for line in lines[2:]]
    toc = [row for row in rows if row[0].endswith("toc__0")]
    assert [(row[1], row[2]) for row in toc] == [
        ("explore", "1-100"),
        ("explore", "101-200"),
        ("explore", "201-257"),
        ("adapt", "1-100"),
        ("adapt", "101-200"),
        ("adapt", "201-251"),
    ]
    assert sum(int(row[4]) for row in toc if row[1] == "explore") == 11  # its 11 exploration successes
    assert [row[4] for row in toc if row[1] == "adapt"] == ["0", "0", "3"]
    # ToC stored more intrinsic reward for the steps touching the door than for those touching nothing.
    assert all(float(row[7]) > float(row[8]) for row in toc if row[1] == "explore")
    # SAC's exploration trains on the task reward, 0 in every one of its steps.
    assert {row[7] for row in rows if row[0].endswith("sac__0") and row[1] == "explore"} == {"0.000"}
    with pytest.raises(ValueError, match="block=0"):
        state_progress.curve_table([str(ROOT / "results" / "state" / "pilot")], block=0)


def test_state_progress_correlates_successes_with_the_reward_touching_the_object(tmp_path):
    state_progress = _script("state_progress")
    source = ROOT / "results" / "state" / "pilot" / "OpeningState-v2__toc__0"
    run = tmp_path / "runs" / source.name
    run.mkdir(parents=True)
    shutil.copy(source / "config.json", run / "config.json")
    with (source / "metrics.csv").open(newline="") as file:
        rows = list(csv.DictReader(file))
    explore = [row for row in rows if row["phase"] == "explore"]
    # Blocks of 10 exploration episodes: block b succeeds (b % 5) times and pays 1 / (1 + that) touching the door.
    for index, row in enumerate(explore):
        block, within = divmod(index, 10)
        row["success"] = "1.0" if within < block % 5 else "0.0"
        row["reward_object_contact"] = str(1.0 / (1.0 + block % 5))
    with (run / "metrics.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = state_progress.correlation_table([str(tmp_path / "runs")], block=10)
    table = {row[1]: row[2:] for row in (line.rstrip(" |").split(" | ") for line in lines[2:])}
    assert table["explore"][0] == "25"  # 257 episodes: 25 whole blocks
    assert table["explore"][1] == "-1.00"  # the more successes, the less reward: in rank, exactly
    assert float(table["explore"][2]) > -1.0  # the block before's reward: the cycle of 5 shifts it
    # The pilot's SAC never succeeded in its exploration: a constant series has no correlation.
    pilot = state_progress.correlation_table([str(ROOT / "results" / "state" / "pilot")], block=50)
    assert "| OpeningState-v2__sac__0 | explore | 5 | - | - |" in pilot
    with pytest.raises(ValueError, match="block=1"):
        state_progress.correlation_table([str(tmp_path / "runs")], block=1)


def _tiny_state_run(run_dir: Path) -> Path:
    """A finished ToC run of 30 + 30 steps on OpeningState-v2 (episodes of 25 steps), with tiny networks."""
    from sb3_toc.lab import RunSpec, TwoPhaseRun

    overrides = {
        "sac.buffer_size": 200,
        "sac.learning_starts": 20,
        "callback.learning_starts": 20,
        "policy.net_arch": [16, 16],
        "curiosity.features_dim": 8,
        "curiosity.hidden_dims": [16, 16],
    }
    spec = RunSpec(
        env="MiniTouch/OpeningState-v2",
        method="toc",
        explore_steps=30,
        total_steps=60,
        preset="state",
        overrides=overrides,
        env_kwargs={"max_episode_steps": 25},
        env_module="minitouch_envs",
    )
    TwoPhaseRun(spec, run_dir, progress_bar=False).train()
    return run_dir


def test_door_angles_play_the_switch_and_final_models(tmp_path):
    door_angles = _script("door_angles")
    run_dir = _tiny_state_run(tmp_path / "OpeningState-v2__toc__0")
    for model in ("switch", "final"):
        rows = door_angles.largest_angles(run_dir, model, episodes=2, deterministic=True)
        assert [row["seed"] for row in rows] == [1_000_000, 1_000_001]
        assert ["run", "model", *rows[0]] == list(door_angles.COLUMNS)  # what --out writes, and checks a file for
        assert all(row["steps"] == 25 and 0.0 <= row["largest_angle"] < 0.524 for row in rows)
        assert not any(row["success"] for row in rows)
    line = door_angles.summary_row(run_dir.name, "final", rows)
    assert line.startswith("| OpeningState-v2__toc__0 | final | 2 | 0 | ")
    (run_dir / "switch" / "model.zip").unlink()
    with pytest.raises(FileNotFoundError, match=r"has no switch/model\.zip"):
        door_angles.largest_angles(run_dir, "switch", episodes=1, deterministic=True)


def _logged_run(folder: Path, name: str, steps: range) -> Path:
    """A part-way run folder (no final model) of the state grid's SAC config, 10k + 10k steps, whose TensorBoard
    logs hold known scalars."""
    from torch.utils.tensorboard import SummaryWriter

    run_dir = folder / name
    run_dir.mkdir(parents=True)
    config = json.loads((ROOT / "results/state/opening/OpeningState-v2__sac__0/config.json").read_text())
    config.update(explore_steps=10_000, total_steps=20_000)
    (run_dir / "config.json").write_text(json.dumps(config))
    writer = SummaryWriter(str(run_dir / "tb"))
    for step in steps:
        writer.add_scalar("train/ent_coef", 0.5, step)
        writer.add_scalar("train/entropy", -2.0, step)  # log pi = 2
        writer.add_scalar("train/actor_loss", -9.0, step)  # q_policy = 0.5 * 2 + 9 = 10
    writer.close()
    return run_dir


def test_entropy_balance_reads_a_part_way_run_only_when_asked(tmp_path, monkeypatch, capsys):
    balance = _script("entropy_balance")
    folder = tmp_path / "grid"
    run_dir = _logged_run(folder, "OpeningState-v2__sac__0", range(1_000, 13_001, 1_000))
    monkeypatch.setattr(sys, "argv", ["entropy_balance.py", str(folder), "--phase", "all"])
    with pytest.raises(SystemExit, match=r"no finished run.*--part-way"):
        balance.main()
    rows = balance.run_rows(run_dir, "all", part_way=True)
    # The windows the logs reach: 0-5k, 5k-10k (exploration), then 10k-13k, cut at the last logged step.
    assert [(row["phase"], row["window_start"], row["window_end"]) for row in rows] == [
        ("explore", 0, 5_000),
        ("explore", 5_000, 10_000),
        ("adapt", 10_000, 13_000),
    ]
    for row in rows:
        assert row["alpha"] == pytest.approx(0.5) and row["log_pi"] == pytest.approx(2.0)
        assert row["entropy_bonus"] == pytest.approx(-1.0) and row["q_policy"] == pytest.approx(10.0)
        assert row["success_reward"] == pytest.approx(100.0 * 25)
    # Without part_way the same logs fill every window of the run's 20k steps; those past 13k have no values.
    whole = balance.run_rows(run_dir, "all")
    assert [row["window_end"] for row in whole] == [5_000, 10_000, 15_000, 20_000]
    assert math.isnan(whole[-1]["alpha"])
    monkeypatch.setattr(sys, "argv", ["entropy_balance.py", str(folder), "--phase", "all", "--part-way"])
    balance.main()
    assert "| grid | OpeningState-v2__sac__0 | adapt | 10000 | 13000 | 0.5 | 2 |" in capsys.readouterr().out


STATE_OPENING = ROOT / "results" / "state" / "opening"


def test_entropy_balance_out_keeps_rows_of_runs_whose_logs_are_gone_only_with_merge(tmp_path, monkeypatch, capsys):
    """SAC seed 0's TensorBoard logs went with the grid's first machine; its rows live only in the committed CSV."""
    balance = _script("entropy_balance")
    out = tmp_path / "entropy_balance.csv"
    shutil.copy(STATE_OPENING / "entropy_balance.csv", out)
    committed = out.read_text().splitlines()
    _logged_run(tmp_path / "state_opening", "OpeningState-v2__sac__1", range(1_000, 13_001, 1_000))
    argv = ["entropy_balance.py", str(tmp_path / "state_opening"), "--phase", "all", "--part-way", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit, match=r"nothing written: .*state_opening/OpeningState-v2__sac__0/explore.*--merge"):
        balance.main()
    assert out.read_text().splitlines() == committed
    monkeypatch.setattr(sys, "argv", [*argv, "--merge"])
    for _ in range(2):  # a second merge replaces seed 1's rows, it does not add them again
        balance.main()
        lines = out.read_text().splitlines()
        assert lines[: len(committed)] == committed
        assert len(lines) == len(committed) + 3 and all(",OpeningState-v2__sac__1," in line for line in lines[-3:])
    markdown = out.with_suffix(".md").read_text()
    old_markdown = (STATE_OPENING / "entropy_balance.md").read_text().splitlines()
    seed0 = [line for line in old_markdown if line.startswith("| state_opening | OpeningState-v2__sac__0 |")]
    assert len(seed0) == len(committed) - 1 and all(line in markdown for line in seed0)
    # The summary averages both seeds where both have a window: 0.5 for seed 1 and 0.938 for seed 0 in 0-5k.
    assert "| state_opening: OpeningState-v2 sac | 2 | 5000 | 0.719 |" in markdown
    assert "| state_opening: OpeningState-v2 sac | 1 | 1000000 |" in markdown
    monkeypatch.setattr(sys, "argv", ["entropy_balance.py", str(tmp_path / "state_opening"), "--merge"])
    with pytest.raises(SystemExit):
        balance.main()
    assert "--merge keeps the rows of an --out file" in capsys.readouterr().err


def test_entropy_balance_summary_keeps_a_grids_settings_apart():
    """A lambda grid's runs share env and method: the summary averages the seeds of each setting, not both settings."""
    balance = _script("entropy_balance")

    def row(run: str, alpha: float) -> dict[str, object]:
        values = dict.fromkeys(balance.SUMMARY[1:], 1.0)
        return {"folder": "lambda", "run": run, "window_end": 5000, **values, "alpha": alpha}

    runs = [("0", 0.0, 0.2), ("1", 0.0, 0.4), ("0", 1.0, 0.8), ("1", 1.0, 1.0)]
    rows = [row(f"OpeningState-v3__toc__{seed}__forward_weight={weight}", alpha) for seed, weight, alpha in runs]
    rows.append(row("OpeningState-v3__sac__0", 0.5))
    summary = {
        name: (count, means[balance.SUMMARY.index("alpha") - 1]) for name, count, _, *means in balance.summary(rows)
    }
    assert sorted(summary) == [
        "lambda: OpeningState-v3 sac",
        "lambda: OpeningState-v3 toc forward_weight=0.0",
        "lambda: OpeningState-v3 toc forward_weight=1.0",
    ]
    assert [summary[name][0] for name in sorted(summary)] == [1, 2, 2]
    assert [summary[name][1] for name in sorted(summary)] == pytest.approx([0.5, 0.3, 0.9])


def test_door_angles_out_keeps_rows_of_other_runs_and_models_only_with_merge(tmp_path, monkeypatch):
    door_angles = _script("door_angles")
    out = tmp_path / "door_angles.csv"
    shutil.copy(STATE_OPENING / "door_angles.csv", out)
    committed = out.read_text().splitlines()
    run_dir = tmp_path / "state_opening" / "OpeningState-v2__toc__0"
    run_dir.mkdir(parents=True)
    shutil.copy(STATE_OPENING / "OpeningState-v2__sac__0" / "config.json", run_dir / "config.json")

    played = []

    def angles(run, model_name, episodes, deterministic):
        played.append(model_name)
        angle = 0.6 if model_name == "final" else 0.2
        return [
            {"seed": 1_000_000 + i, "largest_angle": angle, "steps": 30, "success": angle > 0.524}
            for i in range(episodes)
        ]

    monkeypatch.setattr(door_angles, "largest_angles", angles)
    argv = ["door_angles.py", str(run_dir), "--episodes", "2", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit, match=r"nothing written: .*OpeningState-v2__sac__0/final.*--merge"):
        door_angles.main()
    assert out.read_text().splitlines() == committed
    assert played == []  # refused before any episode was played
    monkeypatch.setattr(sys, "argv", [*argv, "--merge"])
    door_angles.main()
    assert played == ["switch", "final"]
    lines = out.read_text().splitlines()
    assert lines[: len(committed)] == committed
    assert lines[len(committed) :] == [
        "OpeningState-v2__toc__0,switch,1000000,0.2,30,False",
        "OpeningState-v2__toc__0,switch,1000001,0.2,30,False",
        "OpeningState-v2__toc__0,final,1000000,0.6,30,True",
        "OpeningState-v2__toc__0,final,1000001,0.6,30,True",
    ]
    # Playing only the final model again keeps that run's switch rows only with --merge, and replaces its final ones.
    monkeypatch.setattr(
        sys, "argv", ["door_angles.py", str(run_dir), "--model", "final", "--episodes", "1", "--out", str(out)]
    )
    with pytest.raises(SystemExit, match=r"OpeningState-v2__toc__0/switch"):
        door_angles.main()
    monkeypatch.setattr(sys, "argv", [*sys.argv, "--merge"])
    door_angles.main()
    lines = out.read_text().splitlines()
    assert lines[len(committed) :] == [
        "OpeningState-v2__toc__0,switch,1000000,0.2,30,False",
        "OpeningState-v2__toc__0,switch,1000001,0.2,30,False",
        "OpeningState-v2__toc__0,final,1000000,0.6,30,True",
    ]


def test_kept_rows_refuses_a_file_of_other_columns_and_keeps_other_runs_when_asked(tmp_path):
    from sb3_toc.lab.report import kept_rows

    out = tmp_path / "table.csv"
    assert kept_rows(out, {("a",)}, key=("run",), keep=False, columns=("run", "value")) == []  # no file yet
    out.write_text("run,other\nb,2\n")
    with pytest.raises(ValueError, match=r"has the columns \['run', 'other'\], the new rows \['run', 'value'\]"):
        kept_rows(out, {("a",)}, key=("run",), keep=True, columns=("run", "value"))
    out.write_text("run,value\nb,2\na,0.5\n")
    with pytest.raises(ValueError, match=r"holds rows of 1 run\(s\) not read this time \(b\)"):
        kept_rows(out, {("a",)}, key=("run",), keep=False, columns=("run", "value"))
    assert kept_rows(out, {("a",)}, key=("run",), keep=True, columns=("run", "value")) == [{"run": "b", "value": "2"}]
    assert kept_rows(out, {("a",), ("b",)}, key=("run",), keep=False, columns=("run", "value")) == []


def test_collect_state_grid_collects_a_finished_run_and_keeps_the_rows_of_runs_whose_folders_are_gone(tmp_path, capsys):
    collector = _script("collect_state_grid")
    grid = tmp_path / "state_opening"
    _tiny_state_run(grid / "OpeningState-v2__toc__0")
    out = tmp_path / "opening"
    shutil.copytree(STATE_OPENING / "OpeningState-v2__sac__0", out / "OpeningState-v2__sac__0")
    row_files = ("door_angles.csv", "door_angles_stochastic.csv", "entropy_balance.csv")
    for name in row_files:
        shutil.copy(STATE_OPENING / name, out / name)
    committed = {name: (out / name).read_text().splitlines() for name in row_files}
    assert collector.pending(grid, out) == {
        "OpeningState-v2__toc__0": ["evaluation.json", "evaluation_stochastic.json", *row_files]
    }
    collector.main([str(grid), str(out), "--episodes", "1"])
    run = out / "OpeningState-v2__toc__0"
    for name in ("config.json", "metrics.csv", "evaluation.json", "evaluation_stochastic.json"):
        assert (run / name).is_file()
    assert json.loads((run / "evaluation.json").read_text())["episodes"] == 1
    assert json.loads((run / "evaluation_stochastic.json").read_text())["deterministic"] is False
    for name in row_files:
        lines = (out / name).read_text().splitlines()
        assert lines[: len(committed[name])] == committed[name]  # SAC seed 0's rows, whose run folder is gone
        assert any("OpeningState-v2__toc__0," in line for line in lines[len(committed[name]) :])
    assert [line.split(",")[:3] for line in (out / "door_angles.csv").read_text().splitlines()[-2:]] == [
        ["OpeningState-v2__toc__0", "switch", "1000000"],
        ["OpeningState-v2__toc__0", "final", "1000000"],
    ]
    table = (out / "table.md").read_text()
    assert "toc" in table and "sac" in table
    assert "toc" in (out / "summary.md").read_text()
    assert collector.pending(grid, out) == {}
    capsys.readouterr()
    collector.main([str(grid), str(out)])  # a second collection finds nothing to do and writes nothing
    assert "nothing to collect" in capsys.readouterr().out


def test_run_rates_reads_episode_ends_from_tensorboard_and_projects_a_length(tmp_path):
    from torch.utils.tensorboard import SummaryWriter

    rates = _script("run_rates")
    run = tmp_path / "OpeningState-v3__toc__0"
    writer = SummaryWriter(str(run / "tb"))
    for index in range(11):  # explore: an episode of 200 steps every 10 s (20 steps/s), adapt: every 5 s (40/s)
        writer.add_scalar("explore/episode_steps", 200, global_step=1000 + 200 * index, walltime=100.0 + 10 * index)
    for index in range(5):
        writer.add_scalar("adapt/episode_steps", 200, global_step=3200 + 200 * index, walltime=210.0 + 5 * index)
    writer.close()
    ends = rates.episode_ends(run)
    assert rates.phase_rate(*ends["explore"]) == pytest.approx(20.0)
    assert rates.phase_rate(*ends["adapt"]) == pytest.approx(40.0)
    assert rates.block_rates(*ends["explore"], block=1000) == [(1000, 2000, 20.0), (2000, 3000, 20.0)]
    text = rates.report([str(run)], block=1000, project=(6000, 2400))
    assert "projection: 6,000 + 2,400 steps in 6 min at these rates" in text  # 300 s + 60 s
    explore_only = tmp_path / "OpeningState-v3__toc__1"
    writer = SummaryWriter(str(explore_only / "tb"))
    for index in range(3):
        writer.add_scalar("explore/episode_steps", 200, global_step=1000 + 200 * index, walltime=10.0 * index)
    writer.close()
    assert "projection: no measured rate for adapt" in rates.report([str(explore_only)], 1000, (6000, 2400))
    assert "projection: 6,000 + 0 steps in 5 min" in rates.report([str(explore_only)], 1000, (6000, 0))
    with pytest.raises(FileNotFoundError, match="no TensorBoard logs"):
        rates.episode_ends(tmp_path / "missing")
    with pytest.raises(ValueError, match="block=0"):
        rates.block_rates(*ends["explore"], block=0)


def _minigrid_script(name: str):
    spec = importlib.util.spec_from_file_location(f"minigrid_{name}", ROOT / "results" / "minigrid" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_minigrid_run_and_table_scripts(tmp_path: Path, capsys):
    """A short run of each configuration on MiniGrid's small empty room, then the table made from the folders."""
    pytest.importorskip("minigrid")
    train = _minigrid_script("train")
    for config in train.CONFIGS:
        run_dir = train.train(config, 0, 1024, tmp_path, env_id="MiniGrid-Empty-5x5-v0", eval_episodes=2)
        assert run_dir.name == f"Empty-5x5-v0__{config}__0"
        saved = json.loads((run_dir / "config.json").read_text())
        assert saved["config"] == config and saved["ppo"] == train.PPO_SETTINGS and saved["code"]["sb3_toc"]
        with (run_dir / "metrics.csv").open(newline="") as file:
            rows = list(csv.DictReader(file))
        assert rows and all(int(row["episode_steps"]) <= 100 for row in rows)  # Empty-5x5 ends at 100 steps
        intrinsic = [float(row["intrinsic_return"]) for row in rows]
        assert all(math.isnan(value) for value in intrinsic) is (config == "ppo")
        evaluation = json.loads((run_dir / "evaluation.json").read_text())
        assert evaluation["episodes"] == 2 and 0.0 <= evaluation["success_rate"] <= 1.0
    with pytest.raises(ValueError, match="already exists"):
        train.train("ppo", 0, 1024, tmp_path, env_id="MiniGrid-Empty-5x5-v0", eval_episodes=2)
    (tmp_path / "cut__ppo__1").mkdir()
    (tmp_path / "cut__ppo__1" / "config.json").write_text("{}")
    _minigrid_script("table").main([str(tmp_path)])
    table = (tmp_path / "table.md").read_text()
    assert "| ppo | 1 | eval_success |" in table and "| rnd_two_heads | 1 | eval_success |" in table
    assert "| ppo | 0 of 1 | late_intrinsic_per_step | nan | nan | nan |" in table  # PPO alone has no curiosity
    assert "Left out, not finished (no evaluation.json): cut__ppo__1." in table
    with (tmp_path / "runs.csv").open(newline="") as file:
        assert [row["config"] for row in csv.DictReader(file)] == list(train.CONFIGS)
