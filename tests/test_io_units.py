"""Units: a LAS file's CRS (GeoTIFF keys or WKT) says feet or US survey feet and the points become metres;
a file with no CRS is taken as metres and says so; --units overrides; degrees are refused."""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np
import pytest

from terrain_rl.cli import main
from terrain_rl.crs import US_SURVEY_FOOT, parse_wkt
from terrain_rl.errors import InputError
from terrain_rl.io import load_points, read_points

DATA = Path(__file__).parent / "data"
# A 10 × 10 ft crop of laspy's ground/vegetation/building sample: NAD83(2011) / Nebraska (ftUS), whose GeoTIFF
# keys give ProjLinearUnits = VerticalUnits = 9003 (US survey foot) and whose WKT says UNIT["Foot_US", …].
FEET = DATA / "laspy-ground-veg-building-crop.las"


def _raw(path):
    las = laspy.read(str(path))
    return np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])


def test_us_survey_feet_from_the_geotiff_keys_become_metres():
    cloud = read_points(FEET)
    np.testing.assert_allclose(cloud.points, _raw(FEET) * 1200 / 3937, rtol=0, atol=1e-9)
    assert cloud.units.horizontal == cloud.units.vertical == "US survey foot"
    assert "from the GeoTIFF keys" in cloud.units.describe()
    # the crop is 10 ft across: about 3.05 m
    assert 3.0 < np.ptp(cloud.points[:, 0]) < 3.1


def test_a_file_with_no_crs_is_metres_and_says_so():
    cloud = read_points(DATA / "laspy-simple.las")
    np.testing.assert_array_equal(cloud.points, _raw(DATA / "laspy-simple.las"))
    assert cloud.units.describe() == "metres, assumed: the file states no CRS"


@pytest.mark.parametrize("units, factor", [("m", 1.0), ("ft", 0.3048), ("us-ft", US_SURVEY_FOOT)])
def test_units_option_overrides_the_file(units, factor):
    np.testing.assert_allclose(read_points(FEET, units=units).points, _raw(FEET) * factor, rtol=0, atol=1e-9)
    np.testing.assert_allclose(read_points(DATA / "laspy-simple.las", units=units).points,
                               _raw(DATA / "laspy-simple.las") * factor, rtol=0, atol=1e-9)


def _with_wkt(tmp_path, wkt: str, name="wkt.las"):
    header = laspy.LasHeader(point_format=3, version="1.4")
    header.offsets, header.scales = np.zeros(3), np.full(3, 0.01)
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(wkt))
    las = laspy.LasData(header)
    las.x, las.y, las.z = [0.0, 10.0, 20.0], [0.0, 5.0, 10.0], [1.0, 2.0, 3.0]
    las.write(str(tmp_path / name))
    return tmp_path / name


def test_wkt_units_horizontal_and_vertical_apart(tmp_path):
    wkt = ('COMPD_CS["x",PROJCS["NAD83 / Texas ftUS",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],'
           'UNIT["US survey foot",0.304800609601219,AUTHORITY["EPSG","9003"]]],'
           'VERT_CS["NAVD88 height",VERT_DATUM["North American Vertical Datum 1988",2005],UNIT["metre",1]]]')
    cloud = read_points(_with_wkt(tmp_path, wkt))
    np.testing.assert_allclose(cloud.points[:, 0], [0.0, 10 * 0.304800609601219, 20 * 0.304800609601219])
    np.testing.assert_allclose(cloud.points[:, 2], [1.0, 2.0, 3.0])
    assert cloud.units.describe() == "x, y in US survey foot, z in metre → m, from the WKT"


def test_wkt2_axis_units(tmp_path):
    wkt = ('PROJCRS["x",BASEGEOGCRS["g",DATUM["d",ELLIPSOID["e",6378137,298.257]]],CONVERSION["c",METHOD["m"]],'
           'CS[Cartesian,2],AXIS["easting",east,LENGTHUNIT["foot",0.3048]],AXIS["northing",north,'
           'LENGTHUNIT["foot",0.3048]]]')
    cloud = read_points(_with_wkt(tmp_path, wkt))
    np.testing.assert_allclose(cloud.points[:, 1], [0.0, 5 * 0.3048, 10 * 0.3048])
    np.testing.assert_allclose(cloud.points[:, 2], [0.3048, 2 * 0.3048, 3 * 0.3048])  # z follows x, y


def test_geographic_degrees_are_refused(tmp_path):
    wkt = 'GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],UNIT["degree",0.01745]]'
    with pytest.raises(InputError, match="geographic.*reproject"):
        read_points(_with_wkt(tmp_path, wkt))


def test_wkt_parser_keeps_the_tree():
    tree = parse_wkt('A["n",B[1.5,"s"],C["q""uote"]]')
    assert tree == [("A", ["n", ("B", [1.5, "s"]), ("C", ['q"uote'])])]
    with pytest.raises(ValueError):
        parse_wkt('A["n",B[1]')


def test_costmap_states_the_conversion_and_a_range_image_refuses_units(tmp_path, capsys):
    assert main(["costmap", str(FEET), "-o", str(tmp_path / "m.npz"), "--resolution", "0.25"]) == 0
    out = capsys.readouterr().out
    assert "US survey foot → m (x, y and z), from the GeoTIFF keys" in out
    assert "13 × 13 cells of 0.25 m" in out  # 10 ft = 3.05 m at 0.25 m a cell, not 41 cells for 10 "m"
    _, description = load_points(DATA / "laspy-simple.las")
    assert description == "point cloud laspy-simple.las (metres, assumed: the file states no CRS)"
    from terrain_rl.rangeimage import ScanPlan
    from terrain_rl.sim.lidar import SimulatedLidar
    from terrain_rl.sim.presets import flat_terrain

    SimulatedLidar(flat_terrain(), seed=0).scan(ScanPlan(lines=4, tilt_start_deg=-40, tilt_end_deg=-20)).save(
        tmp_path / "scan.npz")
    assert main(["costmap", str(tmp_path / "scan.npz"), "-o", str(tmp_path / "s.npz"), "--units", "ft"]) == 2
    assert "range image, whose ranges are metres" in capsys.readouterr().err
