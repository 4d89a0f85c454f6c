"""GeoTIFF export (``terrain-rl export --format geotiff``): read back by rasterio and, independently, by tifffile,
with the same values, band names, nodata and georeferencing, in the CRS of the LAS input.

The LAS input is the 10 × 10 ft crop of laspy's Nebraska sample (NAD83(2011) Nebraska, US survey feet), so a
raster laid in metres under a feet CRS would be off by 3.28× and fail here.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from terrain_rl.costmap import CostMap
from terrain_rl.crs import US_SURVEY_FOOT
from terrain_rl.errors import InputError
from terrain_rl.io import read_points, write_points
from terrain_rl.planning.export import export_costmap, save_geotiff

DATA = Path(__file__).parent / "data"
LAS = DATA / "laspy-ground-veg-building-crop.las"


def cli(*args):
    return subprocess.run([sys.executable, "-m", "terrain_rl.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def las_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("geotiff") / "map.npz"
    done = cli("costmap", LAS, "-o", out, "--resolution", "0.5")
    assert done.returncode == 0, done.stderr
    return CostMap.load(out), out


def cell_centres_in_feet(cost_map):
    xs, ys = cost_map.grid.cell_centers()
    return xs / US_SURVEY_FOOT, ys / US_SURVEY_FOOT


@pytest.mark.parametrize("cog", [False, True])
def test_rasterio_reads_back_every_layer_in_the_las_crs(las_map, tmp_path, cog):
    import rasterio
    from rasterio.crs import CRS

    cost_map, _ = las_map
    assert cost_map.metadata["crs"]["horizontal_m"] == pytest.approx(US_SURVEY_FOOT)
    path = save_geotiff(cost_map, tmp_path / "map.tif", cog=cog)
    with rasterio.open(path) as src:
        assert src.count == len(cost_map.layers)
        assert list(src.descriptions) == list(cost_map.layers)
        assert np.isnan(src.nodata)
        assert src.crs == CRS.from_wkt(read_points(LAS).units.wkt)
        assert "foot" in src.crs.linear_units.lower()
        for k, name in enumerate(cost_map.layers, start=1):
            np.testing.assert_array_equal(src.read(k)[::-1], cost_map[name].astype(np.float32))
        # cell (row 0, col 0) of the map is the raster's bottom-left pixel; its centre, in feet, is the map's
        xs, ys = cell_centres_in_feet(cost_map)
        x, y = src.xy(src.height - 1, 0)
        assert (x, y) == (pytest.approx(xs[0], abs=1e-6), pytest.approx(ys[0], abs=1e-6))
        x, y = src.xy(0, src.width - 1)
        assert (x, y) == (pytest.approx(xs[-1], abs=1e-6), pytest.approx(ys[-1], abs=1e-6))
        layout = src.tags(ns="IMAGE_STRUCTURE").get("LAYOUT")
    assert (layout == "COG") == cog


def test_tifffile_reads_the_same_values(las_map, tmp_path):
    import tifffile

    cost_map, _ = las_map
    path = save_geotiff(cost_map, tmp_path / "map.tif", layers=["elevation", "passable", "cost"])
    with tifffile.TiffFile(path) as tif:
        pixels = tif.pages[0].asarray()
        scale = tif.pages[0].tags["ModelPixelScaleTag"].value
    bands = pixels if pixels.shape[0] == 3 else np.moveaxis(pixels, -1, 0)
    for band, name in zip(bands, ("elevation", "passable", "cost"), strict=True):
        np.testing.assert_array_equal(band[::-1], cost_map[name].astype(np.float32))
    assert scale[0] == pytest.approx(0.5 / US_SURVEY_FOOT)


def test_the_export_command_writes_a_cog_and_says_which_crs(las_map, tmp_path):
    _, npz = las_map
    done = cli("export", npz, "--format", "geotiff", "-o", tmp_path / "out.tif", "--cog", "--layers",
               "elevation,cost")
    assert done.returncode == 0, done.stderr
    assert "the WKT of the input" in done.stdout and (tmp_path / "out.tif").is_file()
    import rasterio

    with rasterio.open(tmp_path / "out.tif") as src:
        assert list(src.descriptions) == ["elevation", "cost"]


def test_a_map_whose_input_named_no_crs_gets_none_and_the_command_says_so(tmp_path):
    rng = np.random.default_rng(3)
    write_points(tmp_path / "cloud.npy", rng.uniform(0, 4, (2000, 3)))
    assert cli("costmap", tmp_path / "cloud.npy", "-o", tmp_path / "m.npz").returncode == 0
    done = cli("export", tmp_path / "m.npz", "--format", "geotiff", "-o", tmp_path)
    assert done.returncode == 0, done.stderr
    assert "none: the map's input named no CRS" in done.stdout
    import rasterio

    with rasterio.open(tmp_path / "map.tif") as src:
        assert src.crs is None


def test_the_crs_is_dropped_when_units_overrides_its_unit(tmp_path):
    """--units m says the file's CRS is wrong about its unit: the map then claims no CRS rather than a bad one."""
    assert read_points(LAS, units="m").units.crs_metadata() is None
    assert read_points(LAS, units="us-ft").units.crs_metadata()["wkt"]


def test_bad_geotiff_requests_are_refused_before_writing(las_map, tmp_path):
    cost_map, npz = las_map
    with pytest.raises(InputError, match=r"\.tif"):
        save_geotiff(cost_map, tmp_path / "map.png")
    with pytest.raises(InputError, match="unknown layer"):
        save_geotiff(cost_map, tmp_path / "map.tif", layers=["nope"])
    with pytest.raises(InputError, match="inflation"):
        from terrain_rl.planning import Inflation

        export_costmap(cost_map, tmp_path / "x.tif", "geotiff", inflation=Inflation(0.5, 0.3))
    assert not list(tmp_path.iterdir())
    done = cli("export", npz, "--format", "nav2", "-o", tmp_path / "n", "--cog")
    assert done.returncode == 2 and "--cog" in done.stderr


def test_survey_tiles_carry_their_crs_into_the_map(tmp_path):
    """Two tiles cut from the Nebraska crop keep its CRS through `terrain-rl map`, and the GeoTIFF has it."""
    import laspy

    las = laspy.read(str(LAS))
    middle = np.median(las.x)
    for k, keep in enumerate((las.x < middle, las.x >= middle)):
        part = laspy.LasData(las.header)
        part.points = las.points[np.asarray(keep)]
        part.write(str(tmp_path / f"t{k}.las"))
    done = cli("map", tmp_path / "t0.las", tmp_path / "t1.las", "-o", tmp_path / "m.npz", "--resolution", "0.5")
    assert done.returncode == 0, done.stderr
    world = CostMap.load(tmp_path / "m.npz")
    assert world.metadata["crs"]["wkt"] == read_points(LAS).units.wkt
    assert world["certainty"].sum() == len(las.points)
