import os
from pathlib import Path

import numpy as np
import pytest

from minitouch_envs import assets, hulls


def test_split_is_800_train_200_test_disjoint_without_the_broken_shape():
    train, test = assets.object_indices("train"), assets.object_indices("test")
    assert assets.BROKEN_OBJECTS == (168,)
    assert len(train) == 799 and len(test) == 200  # 800 training shapes less the broken one
    assert not set(train) & set(test)
    assert sorted(train + test) == assets.object_indices("all") == [i for i in range(1000) if i != 168]
    assert test[:3] == [4, 9, 14] and test[-1] == 999


def test_the_left_out_shape_really_is_broken():
    vertices = hulls.mesh_vertices(assets.random_object_mesh(168)[0])
    assert len(vertices) > 0 and np.all(np.isnan(vertices))
    with pytest.raises(ValueError, match="NaN"):
        assets.random_object_hull(168)


def test_shipped_hulls_match_a_recomputation_and_are_valid():
    for index in [0, 4, 123, 500, 997, 999]:
        np.testing.assert_allclose(assets.random_object_hull(index), hulls.object_hull(index), rtol=1e-6)
    for index in assets.object_indices("all"):
        hull = assets.random_object_hull(index)
        assert len(hull) >= 4 and np.all(np.isfinite(hull))


def test_support_points_are_extreme_vertices():
    rng = np.random.default_rng(0)
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    inside = rng.uniform(-0.5, 0.5, (200, 3))
    kept = hulls.support_points(np.concatenate([inside, cube]))
    assert sorted(map(tuple, kept)) == sorted(map(tuple, cube))


def test_every_object_file_exists():
    missing = [i for i in range(assets.NUM_RANDOM_OBJECTS) if not os.path.exists(assets.random_object_urdf(i))]
    assert missing == []


@pytest.mark.parametrize("bad", ["cube", "validation", ""])
def test_unknown_object_set_is_rejected(bad):
    with pytest.raises(ValueError, match="accepted"):
        assets.object_indices(bad)


def test_random_object_index_out_of_range():
    with pytest.raises(ValueError, match=r"0\.\.999"):
        assets.random_object_urdf(1000)


def test_lowpoly_panda_uses_collision_meshes(tmp_path):
    path = assets.lowpoly_panda_urdf(cache_dir=str(tmp_path))
    text = open(path).read()
    assert "meshes/visual" not in text and "package://" not in text
    assert text.count("meshes/collision/") >= 20
    assert assets.lowpoly_panda_urdf(cache_dir=str(tmp_path)) == path  # cached, same file


def test_a_planted_urdf_is_never_loaded(tmp_path, monkeypatch):
    path = Path(assets.lowpoly_panda_urdf(cache_dir=str(tmp_path)))
    genuine = path.read_text()
    path.write_text("<robot name='planted'/>")  # someone wrote the expected name first
    assert Path(assets.lowpoly_panda_urdf(cache_dir=str(tmp_path))).read_text() == genuine
    elsewhere = tmp_path / "elsewhere.urdf"
    elsewhere.write_text("<robot name='planted'/>")
    path.unlink()
    path.symlink_to(elsewhere)
    assert Path(assets.lowpoly_panda_urdf(cache_dir=str(tmp_path))).read_text() == genuine
    assert not path.is_symlink() and elsewhere.read_text() == "<robot name='planted'/>"


def test_the_default_cache_is_private_to_the_user(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assets._private_cache_dir.cache_clear()
    try:
        path = Path(assets.lowpoly_panda_urdf())
        assert path.parent == tmp_path / "cache" / "minitouch_envs"
        assert path.parent.stat().st_mode & 0o777 == 0o700
        shared = tmp_path / "shared"
        (shared / "minitouch_envs").mkdir(parents=True)
        (shared / "minitouch_envs").chmod(0o777)  # a folder others can write is not used
        monkeypatch.setenv("XDG_CACHE_HOME", str(shared))
        assets._private_cache_dir.cache_clear()
        other = Path(assets.lowpoly_panda_urdf())
        assert other.parent != shared / "minitouch_envs" and other.parent.stat().st_mode & 0o777 == 0o700
    finally:
        assets._private_cache_dir.cache_clear()


def test_cabinet_asset_ships_with_package():
    assert os.path.isfile(assets.cabinet_urdf())
