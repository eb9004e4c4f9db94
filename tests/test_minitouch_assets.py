import os

import pytest

from minitouch_envs import assets


def test_split_is_800_train_200_test_disjoint_and_complete():
    train, test = assets.object_indices("train"), assets.object_indices("test")
    assert len(train) == 800 and len(test) == 200
    assert not set(train) & set(test)
    assert sorted(train + test) == assets.object_indices("all") == list(range(1000))
    assert test[:3] == [4, 9, 14] and test[-1] == 999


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


def test_cabinet_asset_ships_with_package():
    assert os.path.isfile(assets.cabinet_urdf())
