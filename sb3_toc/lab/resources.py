"""
What each run of a sweep (:mod:`sb3_toc.lab.sweep`) asks Ray for, and whether a node can hold it.

``resources`` in a grid file (default ``{cpus: 1, gpus: 0}``) is what each run asks Ray for: ``cpus``, ``gpus``,
``memory`` (bytes, a reservation: ``memory: 8000000000``) and any custom resource of the nodes by its name
(``ray start --resources``). Runs that no node can hold would wait for ever, so they are refused, naming the
resource, what was asked and what each node has: ``--dry-run`` checks this machine (its CPUs, CUDA GPUs and memory:
the local Ray a sweep without ``--address`` starts), and with ``--address`` says that the sweep checks the cluster's
nodes as it starts, which it does once Ray is up (the nodes of ``ray.nodes()``), before any run.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any

#: What a run asks Ray for unless ``resources`` says otherwise (``memory`` in bytes; 0: no reservation).
_RESOURCES = {"cpus": 1.0, "gpus": 0.0, "memory": 0.0}
#: Ray's names of those resources; any other key of ``resources`` is a custom resource, under its own name.
_RAY_NAMES = {"cpus": "CPU", "gpus": "GPU", "memory": "memory"}


def run_resources(resources: Any) -> dict[str, float]:
    """
    :param resources: the ``resources`` mapping of a grid file
    :return: what each run asks Ray for: ``resources`` with the defaults, as floats, checked
    :raises ValueError: for a key that misnames Ray's CPUs, GPUs or memory (``gpu``, ``num_cpus``, ``CPU``), a value
        that is not a non-negative number, or no CPU
    """
    if not isinstance(resources, dict):
        raise ValueError(f"resources must be a mapping such as {{cpus: 1, gpus: 0.25}}, got {resources!r}")
    misnamed = sorted(
        str(key)
        for key in resources
        if key not in _RESOURCES and str(key).lower().removeprefix("num_").rstrip("s") in ("cpu", "gpu", "memory")
    )
    if misnamed:
        raise ValueError(
            f"unknown resources key(s) {misnamed}: Ray's CPUs, GPUs and memory (bytes) are cpus, gpus and memory; any "
            f"other key is a custom resource of the cluster's nodes"
        )
    asked = {**_RESOURCES, **resources}
    for key, value in asked.items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"resources keys must be resource names (cpus, gpus, memory, custom ones), got {key!r}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
            raise ValueError(f"resources.{key} must be a non-negative number, got {value!r}")
    if asked["cpus"] <= 0:
        raise ValueError(f"resources.cpus must be positive (a run needs a CPU), got {asked['cpus']!r}")
    return {key: float(value) for key, value in asked.items()}


def _this_machine() -> list[tuple[str, dict[str, float]]]:
    """
    :return: the one node a local Ray would start here, by Ray's resource names: this machine's CPUs
        (``os.cpu_count()``), CUDA GPUs (``torch.cuda.device_count()``) and memory in bytes (all of it; a local Ray
        offers its runs less, and ``inf`` where the platform does not tell), and no custom resource
    """
    import torch

    try:
        memory = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows): left to the check at the sweep's start
        memory = math.inf
    return [
        ("this machine", {"CPU": float(os.cpu_count() or 1), "GPU": float(torch.cuda.device_count()), "memory": memory})
    ]


def cluster_nodes(ray: Any) -> list[tuple[str, dict[str, float]]]:
    """:return: the address and the resources (Ray's names) of each live node of the cluster ``ray`` is connected to"""
    return [(node["NodeManagerAddress"], dict(node["Resources"])) for node in ray.nodes() if node["Alive"]]


def _quantity(key: str, value: float) -> str:
    return f"{key}={value / 2**30:.3g} GiB" if key == "memory" else f"{key}={value:g}"


def _describe(resources: Mapping[str, float]) -> str:
    """:return: a node's resources by the grid file's names, its custom ones (not the ``node:`` ones) after those"""
    ray_names = {ray_name: key for key, ray_name in _RAY_NAMES.items()}
    shown = {key: resources.get(ray_name, 0.0) for ray_name, key in ray_names.items()}
    shown.update(
        (key, value)
        for key, value in sorted(resources.items())
        if key not in ray_names and key != "object_store_memory" and not key.startswith("node:")
    )
    return ", ".join(_quantity(key, value) for key, value in shown.items())


def check_resources(asked: Mapping[str, float], nodes: Sequence[tuple[str, Mapping[str, float]]], where: str) -> None:
    """
    Refuse runs that no node can hold: Ray would keep them waiting for such a node, for ever.

    :param asked: what each run asks for, by the grid file's names (:attr:`sb3_toc.lab.sweep.Sweep.resources`:
        ``cpus``, ``gpus``, ``memory`` in bytes, custom resources)
    :param nodes: the name and resources of each node, by Ray's names (``CPU``, ``GPU``, ``memory`` in bytes, custom
        ones), as ``ray.nodes()`` gives them
    :param where: the cluster in words, for the message
    :raises ValueError: if no node has every resource asked for, naming those beyond the largest node and what each
        node has
    """
    wanted = {key: value for key, value in asked.items() if value > 0}

    def has(node: Mapping[str, float], key: str) -> float:
        return node.get(_RAY_NAMES.get(key, key), 0.0)

    if any(all(has(node, key) >= value for key, value in wanted.items()) for _, node in nodes):
        return
    largest = {key: max((has(node, key) for _, node in nodes), default=0.0) for key in wanted}
    beyond = [
        f"{_quantity(key, value)} (the largest node has {_quantity(key, largest[key])})"
        for key, value in wanted.items()
        if value > largest[key]
    ]
    asks = ", ".join(beyond) if beyond else " and ".join(_quantity(key, value) for key, value in wanted.items())
    listed = "; ".join(f"{name}: {_describe(node)}" for name, node in nodes[:10]) or "no live node"
    more = f"; and {len(nodes) - 10} more nodes" if len(nodes) > 10 else ""
    raise ValueError(
        f"each run asks Ray for {asks}{'' if beyond else ' on one node'}, which no node of {where} has ({listed}"
        f"{more}), so Ray would keep the runs waiting for ever: lower resources in the grid file, or run the sweep on "
        f"a cluster with such a node (--address; an autoscaling cluster: start one first); no run was started"
    )


def cluster_words(address: str | None, connected: bool) -> str:
    """:return: the cluster of a sweep in words: the one this process is connected to, or where ``ray.init`` goes"""
    if connected:
        return "the Ray cluster this process is connected to"
    address = address or os.environ.get("RAY_ADDRESS")  # as ray.init reads it
    return f"the Ray cluster at {address!r}" if address else "the local Ray (this machine)"


def dry_run_resources(asked: Mapping[str, float], address: str | None) -> str:
    """
    Check the runs' resources where a dry run can without starting Ray: the cluster this process is connected to,
    else, for a local Ray, this machine.

    :param asked: what each run asks for, by the grid file's names (as for :func:`check_resources`)
    :param address: the sweep's ``address`` (``None``: a local Ray, or the cluster of ``RAY_ADDRESS``)
    :return: a line saying so, or that the sweep checks them against the cluster of ``address`` when it starts
    :raises ValueError: if they fit no node (:func:`check_resources`)
    """
    asks = ", ".join(_quantity(key, value) for key, value in asked.items() if value > 0)
    ray = sys.modules.get("ray")  # imported, and connected, by a caller of sweep() that started Ray itself
    connected = ray is not None and ray.is_initialized()
    where = cluster_words(address, connected)
    if connected:
        nodes = cluster_nodes(ray)
    elif not (address or os.environ.get("RAY_ADDRESS")):  # the local Ray that a sweep without --address starts
        nodes = _this_machine()
    else:
        return (
            f"resources of each run ({asks}): the sweep checks them against the nodes of {where} when it starts, "
            f"before any run (a dry run does not connect)"
        )
    check_resources(asked, nodes, where)
    return f"resources of each run ({asks}): {where} has them"
