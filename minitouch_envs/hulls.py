"""Write the package data of simplified collision hulls of the ``random_urdfs`` shapes.

    python -m minitouch_envs.hulls

PyBullet turns a mesh into a convex hull of all its vertices (up to 1,500 here), and a contact with such a
hull costs about three times a contact with a hull of 30-80 points. The shapes are therefore simulated with the
hull of their extreme vertices along 128 directions (an inner approximation of the true hull); their visual
meshes are unchanged. Rerun this after a ``pybullet_data`` change; ``tests/test_minitouch_assets.py`` checks
the shipped file against a recomputation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from minitouch_envs import assets

#: Number of directions :func:`support_points` keeps the extreme vertex of.
HULL_DIRECTIONS = 128


def _sphere_directions(count: int) -> np.ndarray:
    """:return: ``count`` unit vectors spread evenly over the sphere (Fibonacci lattice), ``(count, 3)``."""
    index = np.arange(count) + 0.5
    polar = np.arccos(1.0 - 2.0 * index / count)
    azimuth = np.pi * (1.0 + 5.0**0.5) * index
    return np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)


def support_points(vertices: np.ndarray, directions: int = HULL_DIRECTIONS) -> np.ndarray:
    """
    Simplify a convex hull: keep the vertex that lies furthest along each of ``directions`` directions.

    The points kept are vertices of the true hull, so their hull is an inner approximation of it.

    :param vertices: mesh vertices ``(N, 3)``.
    :return: the kept vertices, in mesh order, ``(M, 3)``.
    """
    kept = np.unique(np.argmax(vertices @ _sphere_directions(directions).T, axis=0))
    return vertices[kept]


def mesh_vertices(mesh: str) -> np.ndarray:
    """:return: the vertices ``(N, 3)`` of an ``.obj`` mesh."""
    with open(mesh) as handle:
        return np.array([line.split()[1:4] for line in handle if line.startswith("v ")], dtype=np.float64)


def object_hull(index: int) -> np.ndarray:
    """:return: the simplified hull of ``random_urdfs`` object ``index`` (empty for :data:`assets.BROKEN_OBJECTS`)."""
    if index in assets.BROKEN_OBJECTS:
        return np.zeros((0, 3))
    return support_points(mesh_vertices(assets.random_object_mesh(index)[0]))


def write_hulls(path: Path = assets.HULLS_FILE) -> Path:
    """
    Compute the simplified hulls of all 1,000 shapes from ``pybullet_data`` and write them as package data.

    :return: the path written.
    """
    hulls = [object_hull(i) for i in range(assets.NUM_RANDOM_OBJECTS)]
    offsets = np.cumsum([0] + [len(hull) for hull in hulls]).astype(np.int32)
    np.savez_compressed(path, points=np.concatenate(hulls).astype(np.float32), offsets=offsets)
    return path


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Write the simplified collision hulls of the random shapes.")
    parser.add_argument("--out", type=Path, default=assets.HULLS_FILE)
    print(f"wrote {write_hulls(parser.parse_args().out)}")
