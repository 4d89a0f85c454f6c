"""Terrains on disk: saved and loaded back equal in every field, shared through the cache folder, a torn file
replaced by a fresh generation, and the cache off or unwritable never failing a run."""

import dataclasses
import warnings

import numpy as np
import pytest

from terrain_rl.sim import terrain_store
from terrain_rl.sim.presets import PRESETS, generate_terrain
from terrain_rl.sim.terrain_store import CACHE_ENV, cached_terrain, load_terrain, save_terrain


def _assert_same(a, b):
    for field in dataclasses.fields(a):
        if field.name.startswith("_"):
            continue
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name == "layers":
            assert sorted(x) == sorted(y)
            for name in x:
                np.testing.assert_array_equal(x[name], y[name])
                assert x[name].dtype == y[name].dtype
        elif field.name == "heightfield":
            assert (x.pos, x.size) == (y.pos, y.size)
            np.testing.assert_array_equal(x.data, y.data)
            assert x.data.dtype == y.data.dtype == np.float32
        elif isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
            assert x.dtype == y.dtype, field.name
        else:
            assert x == y, field.name


@pytest.mark.parametrize("preset", PRESETS)
def test_a_saved_terrain_loads_back_equal_and_casts_the_same(preset, tmp_path):
    terrain = generate_terrain(5, size_m=12.0, resolution=0.125, preset=preset)
    assert terrain.primitives or preset == "lunar"  # lunar rocks are heightfield; the others carry primitives
    loaded = load_terrain(save_terrain(terrain, tmp_path / "t.npz"))
    _assert_same(terrain, loaded)
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(500, 3))
    directions[:, 2] = -np.abs(directions[:, 2])
    for a, b in zip(terrain.cast_rays(np.array([0.0, 0.0, 1.5]), directions),
                    loaded.cast_rays(np.array([0.0, 0.0, 1.5]), directions), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(terrain.hazards(), loaded.hazards(), strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_cache_generates_once_and_then_loads(tmp_path, monkeypatch):
    first = cached_terrain(3, 8.0, 0.125, "field", folder=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1 and terrain_store.generator_version() in files[0].name
    monkeypatch.setattr(terrain_store, "generate_terrain", lambda *a, **k: pytest.fail("generated again"))
    _assert_same(first, cached_terrain(3, 8.0, 0.125, "field", folder=tmp_path))
    # another seed, size, resolution or preset is another file
    monkeypatch.undo()
    cached_terrain(3, 8.0, 0.125, "lunar", folder=tmp_path)
    cached_terrain(4, 8.0, 0.125, "field", folder=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 3


def test_a_torn_cache_file_is_generated_again_with_a_warning(tmp_path):
    terrain = cached_terrain(2, 8.0, 0.125, "lunar", folder=tmp_path)
    path, = tmp_path.glob("*.npz")
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.warns(UserWarning, match="could not be read.*generating the terrain again"):
        again = cached_terrain(2, 8.0, 0.125, "lunar", folder=tmp_path)
    _assert_same(terrain, again)
    _assert_same(terrain, load_terrain(path))  # the whole file is back


def test_the_cache_off_writes_nothing_and_an_unwritable_folder_only_warns(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, "off")
    assert terrain_store.cache_folder() is None
    cached_terrain(1, 8.0, 0.125, "lunar")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    assert terrain_store.cache_folder() == tmp_path / "cache"
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    with pytest.warns(UserWarning, match="could not save the terrain"):
        terrain = cached_terrain(1, 8.0, 0.125, "lunar", folder=blocked / "sub")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _assert_same(terrain, generate_terrain(1, size_m=8.0, resolution=0.125, preset="lunar"))
