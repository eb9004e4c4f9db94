"""A sweep refuses, before any run starts, what would fail late or never end: grid files, resources, progress."""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import pytest
from test_sb3_toc_sweep import local_ray, tiny_grid  # noqa: F401 (local_ray: the sweep tests' Ray fixture)

from sb3_toc.lab.cli import main
from sb3_toc.lab.sweep import PROGRESS_INTERVALS, load_sweep, sweep

yaml = pytest.importorskip("yaml")

GiB = 2**30


def refused_by_the_cli(capsys, *argv: str) -> str:
    """:return: the one line of error that ``sb3-toc`` prints before it exits with 2"""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(list(argv))
    error = capsys.readouterr().err
    assert exit_info.value.code == 2 and error.count("\n") == 1, error
    return error


@pytest.mark.parametrize(
    ("name", "text", "where", "problem"),
    [
        ("grid.yaml", "name: tiny\ngrid:\n  seed: [0\nexplore_steps: 10\n", "line 4, column 14", "expected ',' or ']'"),
        ("grid.json", '{"name": "tiny",\n "grid": {"seed": [0,]}}\n', "line 2, column 22", "Expecting value"),
        ("grid.yaml", "name: tiny\x00\n", "line 1, column 11", "unacceptable character #x0000"),
    ],
)
def test_a_syntax_error_is_one_line_naming_the_file_line_and_column(
    tmp_path, capsys, name, text, where, problem
) -> None:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ValueError) as refused:
        load_sweep(path)
    message = str(refused.value)
    assert message.startswith(f"grid file {path}, {where}: ") and problem in message and "\n" not in message
    assert refused_by_the_cli(capsys, "sweep", str(path), "--dry-run") == f"sb3-toc sweep: error: {message}\n"


def test_a_binary_grid_file_is_refused_by_name(tmp_path, capsys) -> None:
    path = tmp_path / "grid.yaml"
    path.write_bytes(b"name: tiny\n\x89PNG\r\n\x1a\n\x00\xff")
    error = refused_by_the_cli(capsys, "sweep", str(path), "--dry-run")
    assert f"grid file {path}, line 2: not UTF-8 text (byte 0x89)" in error


@pytest.mark.parametrize(
    ("name", "text", "key", "lines"),
    [
        ("grid.yaml", "name: tiny\ngrid:\n  seed: [0]\nexplore_steps: 10\ngrid:\n  seed: [1]\n", "grid", (2, 5)),
        (
            "grid.yaml",
            "name: tiny\nset:\n  sac.batch_size: 64\n  sac.tau: 0.01\n  sac.batch_size: 128\n",
            "sac.batch_size",
            (3, 5),
        ),
        # The same key in two objects is no duplicate ("a"), one object's is ("grid").
        (
            "grid.json",
            '{"name": "tiny",\n "grid": {"seed": [0]},\n "set": {"a": 1, "b": {"a": 2}},\n "grid": {}}',
            "grid",
            (2, 4),
        ),
        (
            "grid.json",
            '{"name": "tiny",\n "set": {"sac.batch_size": 64,\n  "sac.batch_size": 128}}\n',
            "sac.batch_size",
            (2, 3),
        ),
    ],
)
def test_a_key_given_twice_is_refused_naming_the_key_the_file_and_both_lines(tmp_path, capsys, name, text, key, lines):
    path = tmp_path / name
    path.write_text(text)
    first, again = lines
    error = refused_by_the_cli(capsys, "sweep", str(path), "--dry-run")
    assert f"grid file {path}, line {again}, column " in error
    assert f"key {key!r} given twice in one " in error and f"(first at line {first}, again at line {again})" in error


def test_a_yaml_merge_may_give_a_key_again(tmp_path) -> None:
    grid = tiny_grid(tmp_path)
    del grid["grid"], grid["env_kwargs"]
    path = tmp_path / "grid.yaml"
    path.write_text(
        yaml.safe_dump(grid) + "grid:\n  env_kwargs: [&short {max_steps: 20}, {<<: *short, max_steps: 30}]\n"
    )
    plan = load_sweep(path)
    assert [run.spec.env_kwargs for run in plan.runs] == [{"max_steps": 20}, {"max_steps": 30}]


def test_a_grid_files_other_errors_name_it_too(tmp_path) -> None:
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(tiny_grid(tmp_path, gird={"seed": [0]})))
    with pytest.raises(ValueError, match=rf"^grid file {path}: unknown sweep key\(s\) \['gird'\]"):
        load_sweep(path)


@pytest.mark.parametrize("interval", [-1, 0, 0.5, math.nan, math.inf, 86_401, True, "60"])
def test_a_bad_progress_interval_is_refused_before_anything_starts(tmp_path, monkeypatch, interval) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # a sweep that got as far as Ray would raise ImportError
    lines: list[str] = []
    with pytest.raises(
        ValueError, match=r"progress_interval \(--progress-interval\) must be a number of seconds from 1 to 86400"
    ):
        sweep(tiny_grid(tmp_path), progress_interval=interval, print_fn=lines.append)
    assert lines == [] and not (tmp_path / "sweeps").exists()


def test_the_command_line_says_and_checks_the_progress_intervals(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(tiny_grid(tmp_path)))
    error = refused_by_the_cli(capsys, "sweep", str(path), "--progress-interval", "0")
    assert "must be a number of seconds from 1 to 86400 (a day), got 0.0" in error
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    shortest, longest = PROGRESS_INTERVALS
    assert f"seconds between progress lines, from {shortest:g} to {longest:g}" in " ".join(
        capsys.readouterr().out.split()
    )


@pytest.fixture
def small_machine(monkeypatch) -> None:
    """This machine as a local Ray would see it: 2 CPUs, no GPU, 16 GiB of memory; no Ray running or to be had."""
    import torch

    sysconf = os.sysconf
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 0)
    monkeypatch.setattr(
        os, "sysconf", lambda name: {"SC_PAGE_SIZE": 4096, "SC_PHYS_PAGES": 4 * 2**20}.get(name) or sysconf(name)
    )
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setitem(sys.modules, "ray", None)


@pytest.mark.parametrize(
    ("resources", "beyond"),
    [
        ({"gpus": 1}, "gpus=1 (the largest node has gpus=0)"),
        ({"cpus": 4}, "cpus=4 (the largest node has cpus=2)"),
        ({"memory": 32 * GiB}, "memory=32 GiB (the largest node has memory=16 GiB)"),
        ({"tpu": 1}, "tpu=1 (the largest node has tpu=0)"),  # a custom resource
    ],
)
def test_a_dry_run_refuses_resources_this_machine_lacks(tmp_path, capsys, small_machine, resources, beyond) -> None:
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(tiny_grid(tmp_path, resources=resources)))
    error = refused_by_the_cli(capsys, "sweep", str(path), "--dry-run")
    assert (
        f"each run asks Ray for {beyond}, which no node of the local Ray (this machine) has (this machine: cpus=2, "
        f"gpus=0, memory=16 GiB)" in error
    )
    assert not (tmp_path / "sweeps").exists()


def test_a_dry_run_says_which_resources_fit_and_where_it_cannot_tell(tmp_path, monkeypatch, small_machine) -> None:
    lines: list[str] = []
    assert sweep(tiny_grid(tmp_path, resources={"cpus": 2, "memory": GiB}), dry_run=True, print_fn=lines.append).ok
    assert lines[-1] == "resources of each run (cpus=2, memory=1 GiB): the local Ray (this machine) has them"
    asks_a_gpu = tiny_grid(tmp_path, resources={"gpus": 1})
    assert sweep(asks_a_gpu, address="head:6379", dry_run=True, print_fn=lines.append).ok
    assert lines[-1] == (
        "resources of each run (cpus=1, gpus=1): the sweep checks them against the nodes of the Ray cluster at "
        "'head:6379' when it starts, before any run (a dry run does not connect)"
    )
    monkeypatch.setenv("RAY_ADDRESS", "other:6379")  # where ray.init goes without an address
    assert sweep(asks_a_gpu, dry_run=True, print_fn=lines.append).ok
    assert "against the nodes of the Ray cluster at 'other:6379' when it starts" in lines[-1]


class Submitted(Exception):
    """What :class:`FakeRay` raises when a sweep asks it for a Ray task."""


class FakeRay:
    """Ray connected to a cluster of these nodes (``ray.nodes()``'s), recording what a sweep asks of it."""

    def __init__(self, nodes: list[dict[str, Any]]) -> None:
        self.node_list = nodes
        self.calls: list[str] = []
        self.task_options: dict[str, Any] | None = None

    def is_initialized(self) -> bool:
        return False

    def init(self, **kwargs: Any) -> None:
        self.calls.append("init")

    def nodes(self) -> list[dict[str, Any]]:
        return self.node_list

    def remote(self, **options: Any) -> None:
        self.task_options = options
        raise Submitted

    def shutdown(self) -> None:
        self.calls.append("shutdown")


NODES = [
    {
        "NodeManagerAddress": "10.0.0.1",
        "Alive": True,
        "Resources": {"CPU": 8.0, "memory": 32.0 * GiB, "node:10.0.0.1": 1.0},
    },
    {
        "NodeManagerAddress": "10.0.0.2",
        "Alive": True,
        "Resources": {"CPU": 2.0, "GPU": 1.0, "memory": 8.0 * GiB, "tpu": 4.0},
    },
    {"NodeManagerAddress": "10.0.0.3", "Alive": False, "Resources": {"CPU": 64.0, "GPU": 8.0, "memory": 512.0 * GiB}},
]


@pytest.mark.parametrize(
    ("resources", "asks"),
    [
        ({"gpus": 2}, "gpus=2 (the largest node has gpus=1)"),  # the dead node's 8 GPUs do not count
        ({"cpus": 4, "gpus": 1}, "cpus=4 and gpus=1 on one node"),  # each on some node, both on none
        ({"tpu": 8}, "tpu=8 (the largest node has tpu=4)"),
    ],
)
def test_a_sweep_refuses_resources_no_node_has_before_any_run(tmp_path, monkeypatch, resources, asks) -> None:
    ray = FakeRay(NODES)
    monkeypatch.setitem(sys.modules, "ray", ray)
    with pytest.raises(ValueError) as refused:
        sweep(tiny_grid(tmp_path, resources=resources), address="head:6379", print_fn=lambda line: None)
    assert str(refused.value).startswith(
        f"each run asks Ray for {asks}, which no node of the Ray cluster at 'head:6379' has (10.0.0.1: cpus=8, gpus=0, "
        f"memory=32 GiB; 10.0.0.2: cpus=2, gpus=1, memory=8 GiB, tpu=4), so Ray would keep the runs waiting for ever"
    )
    assert ray.calls == ["init", "shutdown"] and ray.task_options is None and not (tmp_path / "sweeps").exists()


def test_the_runs_ask_ray_for_their_resources(tmp_path, monkeypatch) -> None:
    real_ray = pytest.importorskip("ray")
    ray = FakeRay(NODES)
    monkeypatch.setitem(sys.modules, "ray", ray)
    resources = {"cpus": 2, "gpus": 1, "memory": GiB, "tpu": 1}
    with pytest.raises(Submitted):
        sweep(tiny_grid(tmp_path, resources=resources), address="head:6379", print_fn=lambda line: None)
    assert ray.task_options == {
        "num_cpus": 2.0,
        "num_gpus": 1.0,
        "memory": GiB,
        "resources": {"tpu": 1.0},
        "max_retries": 3,
    }
    assert ray.calls == ["init", "shutdown"]
    real_ray.remote(**ray.task_options)(lambda: None)  # options Ray accepts


@pytest.mark.parametrize(
    ("resources", "match"),
    [
        ({"gpu": 1}, r"unknown resources key\(s\) \['gpu'\]: Ray's CPUs, GPUs and memory \(bytes\) are cpus, gpus and"),
        ({"num_cpus": 1, "CPU": 1}, r"unknown resources key\(s\) \['CPU', 'num_cpus'\]"),
        ({"tpu": -1}, r"resources.tpu must be a non-negative number, got -1"),
        ({"memory": "8GB"}, r"resources.memory must be a non-negative number, got '8GB'"),
    ],
)
def test_misnamed_or_bad_resources_are_refused(tmp_path, resources, match) -> None:
    with pytest.raises(ValueError, match=match):
        load_sweep(tiny_grid(tmp_path, resources=resources))


@pytest.mark.parametrize("dry_run", [True, False])
def test_resources_are_checked_against_the_ray_this_process_is_connected_to(
    tmp_path,
    local_ray,  # noqa: F811
    dry_run,
) -> None:
    grid = tiny_grid(tmp_path, resources={"cpus": 3})
    message = r"cpus=3 \(the largest node has cpus=2\), which no node of the Ray cluster this process is connected to"
    with pytest.raises(ValueError, match=message):
        sweep(grid, dry_run=dry_run, print_fn=lambda line: None)
    assert local_ray.is_initialized() and not (tmp_path / "sweeps").exists()
