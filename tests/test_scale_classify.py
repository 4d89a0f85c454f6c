"""`terrain-rl classify TILES... -o FOLDER [--workers N]`: one labels file per tile, on Dask workers the same as
one tile at a time; unreadable tiles named. Tiles are two real Oakland crops and a LAS file."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from terrain_rl.cli import main
from terrain_rl.errors import InputError
from terrain_rl.scale import MissingTilesError, classify_tiles

DATA = Path(__file__).parent / "data"
TILES = [DATA / "oakland" / "oakland_part2_ai_crop.xyz_label_conf",
         DATA / "oakland" / "oakland_part2_aj_crop.xyz_label_conf", DATA / "pdal-warsaw-small.las"]


def single(tmp_path, tile) -> dict:
    out = tmp_path / "single" / f"{tile.stem}.npz"
    assert main(["classify", str(tile), "-o", str(out), "--model", "oakland-3class", "--no-progress"]) == 0
    with np.load(out, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def test_tiles_on_two_workers_are_labelled_as_one_at_a_time(tmp_path, capsys):
    rc = main(["classify", *map(str, TILES), "-o", str(tmp_path / "labels"), "--model", "oakland-3class",
               "--workers", "2"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "wrote 3 labels files" in out and "dashboard http" in out
    for tile in TILES:
        with np.load(tmp_path / "labels" / f"{tile.stem}.labels.npz", allow_pickle=False) as data:
            got = {k: data[k] for k in data.files}
        want = single(tmp_path, tile)
        assert sorted(got) == sorted(want)
        for key in want:
            np.testing.assert_array_equal(got[key], want[key])


def test_a_missing_tile_is_named_or_listed(tmp_path):
    gone = tmp_path / "gone.las"
    with pytest.raises(MissingTilesError, match="gone.las"):
        classify_tiles([TILES[0], gone], "oakland-3class", tmp_path / "labels")
    kept = classify_tiles([TILES[0], gone], "oakland-3class", tmp_path / "labels", allow_missing=True)
    assert [p for p, _ in kept.failed] == [str(gone)] and len(kept.written) == 1
    assert kept.points == sum(kept.counts.values())


def test_bad_requests_are_refused_before_any_tile_is_read(tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    twin = other / TILES[2].name
    shutil.copy(TILES[2], twin)
    with pytest.raises(InputError, match="same labels file"):
        classify_tiles([TILES[2], twin], "oakland-3class", tmp_path / "labels")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        classify_tiles(TILES[:2], "oakland-3class", tmp_path / "afile")
    with pytest.raises(InputError):
        classify_tiles(TILES[:2], "no-such-model", tmp_path / "labels")
    assert not (tmp_path / "labels").exists()
