"""Where MiniTouch finds its models: package data, ``pybullet_data`` and the unseen-shapes split.

The Franka Panda comes from ``pybullet_data/franka_panda``. Its visual meshes have about 100k faces and make one
84 x 84 TinyRenderer image cost about 20 ms even when only part of the arm is in view, so MiniTouch loads a
low-poly variant whose visual geometry is the URDF's own collision meshes (about 3.4k faces, about 1 ms per image).
PyBullet resolves mesh files only relative to the URDF file or as absolute paths, so the variant is written once per
``pybullet_data`` installation into a cache folder, with absolute mesh paths.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet_data

ASSETS_DIR = Path(__file__).resolve().parent / "assets"

#: Number of procedurally generated objects in ``pybullet_data/random_urdfs``.
NUM_RANDOM_OBJECTS = 1000

#: Package data: simplified collision hulls of the ``random_urdfs`` shapes (see :mod:`minitouch_envs.hulls`).
HULLS_FILE = ASSETS_DIR / "random_object_hulls.npz"
#: Objects of ``random_urdfs`` that are left out of every set: the mesh of 168 has only NaN vertices.
BROKEN_OBJECTS = (168,)

#: The accepted values of ``object_set``.
OBJECT_SETS = ("cube", "train", "test", "all", "reference")
#: The ways the shapes are split into a training and a test set (:func:`object_indices`): ``"v1"`` (the ``-v0`` to
#: ``-v2`` ids) and ``"reference"`` (``-v3``: on the reference MiniTouch's folders).
OBJECT_SPLITS = ("v1", "reference")


def data_path() -> Path:
    """:return: the ``pybullet_data`` folder."""
    return Path(pybullet_data.getDataPath())


def cabinet_urdf() -> str:
    """:return: the path of the cabinet (body, hinged door, handle) shipped with the package."""
    return str(ASSETS_DIR / "cabinet.urdf")


def cabinet_v2_urdf() -> str:
    """:return: the path of MiniTouch v2's cabinet (the reference's, measured; in world coordinates)."""
    return str(ASSETS_DIR / "cabinet_v2.urdf")


@functools.cache
def _private_cache_dir() -> Path:
    """
    :return: a folder only this user can write: ``$XDG_CACHE_HOME/minitouch_envs`` (default
        ``~/.cache/minitouch_envs``), created with mode 0700; where that is not possible, or the folder is not
        this user's or others can write it, a new private folder of the temp dir (``tempfile.mkdtemp``).
    """
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = root / "minitouch_envs"
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = folder.stat()
        owned = not hasattr(os, "getuid") or info.st_uid == os.getuid()
        if owned and not info.st_mode & 0o022 and os.access(folder, os.W_OK):
            return folder
    except OSError:
        pass
    return Path(tempfile.mkdtemp(prefix="minitouch_envs_"))


def lowpoly_panda_urdf(cache_dir: str | None = None) -> str:
    """
    Return the path of a Panda URDF whose visual meshes are its collision meshes.

    :param cache_dir: folder to write the URDF into; default: a per-user cache folder (:func:`_private_cache_dir`).
        A file already there is used only if it holds exactly the URDF this function writes (else it is rewritten),
        so nothing planted in the folder is ever loaded.
    :return: the path of the URDF file (written atomically on first use).
    """
    panda_dir = data_path() / "franka_panda"
    source = (panda_dir / "panda.urdf").read_text()
    collision_dir = (panda_dir / "meshes" / "collision").as_posix()
    text = re.sub(r"package://meshes/visual/(\w+)\.obj", rf"{collision_dir}/\1.obj", source)
    text = text.replace("package://meshes/collision/", f"{collision_dir}/")
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    folder = Path(cache_dir) if cache_dir is not None else _private_cache_dir()
    target = folder / f"panda_lowpoly_{digest}.urdf"
    try:
        current = target.read_text() if target.is_file() and not target.is_symlink() else None
    except (OSError, UnicodeDecodeError):
        current = None
    if current != text:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(dir=folder, suffix=".urdf")
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
        os.replace(tmp_name, target)
    return str(target)


def object_indices(object_set: str, split: str = "v1") -> list[int]:
    """
    Indices of ``pybullet_data/random_urdfs`` objects in a set.

    Both splits are deterministic and spread over the whole collection; :data:`BROKEN_OBJECTS` are left out of
    every set.

    * ``split="v1"`` (the ``-v0`` to ``-v2`` ids): object ``i`` is in the test set when ``i % 5 == 4`` (200 objects:
      004, 009, ..., 999) and in the train set otherwise (800, of which 799 are used).
    * ``split="reference"`` (the ``-v3`` ids): defined on the reference MiniTouch's folders. Its Pick-up draws from
      the 100 folders whose name ends in 0 (``grasp.py``, ``test=True``: ``"reference"`` here) and names the other
      900 its training shapes; the paper's unseen-objects split has 800 and 200. So the test set is the reference's
      100 and the 100 folders ending in 5 (``i % 5 == 0``: 000, 005, ..., 995), and the train set the 800 others
      (799 used): a shape the reference evaluates on is never trained on.

    :param object_set: ``"train"``, ``"test"``, ``"all"`` or ``"reference"`` (the reference's Pick-up shapes, the
        folders ending in 0, whatever the split).
    :param split: ``"v1"`` or ``"reference"``.
    :return: sorted object indices.
    """
    if split not in OBJECT_SPLITS:
        raise ValueError(f"split={split!r} is not known; accepted: {', '.join(map(repr, OBJECT_SPLITS))}")
    usable = [i for i in range(NUM_RANDOM_OBJECTS) if i not in BROKEN_OBJECTS]
    in_test = (lambda i: i % 5 == 4) if split == "v1" else (lambda i: i % 5 == 0)
    if object_set == "train":
        return [i for i in usable if not in_test(i)]
    if object_set == "test":
        return [i for i in usable if in_test(i)]
    if object_set == "all":
        return usable
    if object_set == "reference":
        return [i for i in usable if i % 10 == 0]
    raise ValueError(f"object_set={object_set!r} has no random objects; accepted: 'train', 'test', 'all', 'reference'")


def random_object_urdf(index: int) -> str:
    """:return: the URDF path of object ``index`` (0..999) of ``pybullet_data/random_urdfs``."""
    if not 0 <= index < NUM_RANDOM_OBJECTS:
        raise ValueError(f"random object index {index} out of range; accepted: 0..{NUM_RANDOM_OBJECTS - 1}")
    return str(data_path() / "random_urdfs" / f"{index:03d}" / f"{index:03d}.urdf")


def random_object_mesh(index: int) -> tuple[str, float]:
    """
    Read the collision mesh of a ``random_urdfs`` object from its URDF.

    :param index: object index, 0..999.
    :return: the path of the ``.obj`` mesh and its scale in the URDF.
    """
    urdf = Path(random_object_urdf(index))
    mesh = ET.parse(urdf).getroot().find("link/collision/geometry/mesh")
    if mesh is None:
        raise ValueError(f"{urdf} has no collision mesh")
    scale = float(mesh.get("scale", "1").split()[0])
    return str(urdf.parent / mesh.get("filename")), scale


@functools.lru_cache(maxsize=1)
def _hulls() -> tuple[np.ndarray, np.ndarray]:
    with np.load(HULLS_FILE) as data:
        return data["points"], data["offsets"]


def random_object_hull(index: int) -> np.ndarray:
    """
    :param index: object index, 0..999, not in :data:`BROKEN_OBJECTS`.
    :return: the simplified collision hull of a ``random_urdfs`` object in its mesh's units (before the URDF's
        scale), ``(M, 3)`` float32, from the package data written by ``python -m minitouch_envs.hulls``.
    """
    random_object_urdf(index)  # validates the index
    if index in BROKEN_OBJECTS:
        raise ValueError(f"random object {index} has no valid geometry (its mesh's vertices are NaN); it is not used")
    points, offsets = _hulls()
    return points[offsets[index] : offsets[index + 1]]
