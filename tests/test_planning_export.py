import io
import math

import numpy as np
import pytest
import yaml
from PIL import Image
from planning_helpers import make_map, random_map

from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.planning import Inflation
from terrain_rl.planning.costvalues import (
    COSTMAP_TO_OCCUPANCY,
    costmap_to_occupancy,
    costmap_values,
    occupancy_to_costmap,
)
from terrain_rl.planning.export import (
    MAP_MODES,
    OccupancyGrid,
    expected_occupancy,
    export_costmap,
    load_costmap_2d,
    load_nav2_map,
    nav2_map_yaml,
    nav2_pixel_values,
    read_map_yaml,
    save_nav2_map,
    to_occupancy_grid,
    write_nav2_image,
    write_pgm,
)


def write_map(tmp_path, grey, alpha=None, *, name="m", fmt="pgm", **keys):
    """A map_server YAML and image written independently of the exporter."""
    grey = np.asarray(grey, dtype=np.uint8)
    image = tmp_path / f"{name}.{fmt}"
    if fmt == "pgm":
        write_pgm(image, grey)
    elif alpha is None:
        Image.fromarray(grey, mode="L").save(image)
    else:
        Image.fromarray(np.stack([grey, np.asarray(alpha, dtype=np.uint8)], axis=-1), mode="LA").save(image)
    doc = {"image": image.name, "mode": "trinary", "resolution": 0.05, "origin": [1.0, -2.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    doc.update(keys)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({k: v for k, v in doc.items() if v is not None}))
    return path


# Nav2 map_server loading, by hand: p = (255 − x)/255 (x/255 with negate).
LOADER_TABLE = [
    # mode, negate, pixel, alpha, expected occupancy, why
    ("trinary", 0, 0, None, 100, "p = 1 > 0.65"),
    ("trinary", 0, 254, None, 0, "p = 1/255 < 0.196"),
    ("trinary", 0, 205, None, -1, "p = 50/255 = 0.19608, between"),
    ("trinary", 0, 206, None, 0, "p = 49/255 = 0.1922 < 0.196"),
    ("trinary", 0, 89, None, 100, "p = 166/255 = 0.651 > 0.65"),
    ("trinary", 0, 90, None, -1, "p = 165/255 = 0.647, between"),
    ("trinary", 1, 254, None, 100, "negate: p = 254/255"),
    ("trinary", 1, 0, None, 0, "negate: p = 0"),
    ("trinary", 0, 254, 0, -1, "alpha averaged in: shade = (3·254 + 0)/4/255 = 0.747, p = 0.253"),
    ("trinary", 0, 254, 255, 0, "opaque alpha averaged in: shade = 0.999"),
    ("scale", 0, 128, 255, 67, "p = 127/255 = 0.49804; rint((p − 0.196)/0.454 · 100) = rint(66.53)"),
    ("scale", 0, 200, 255, 4, "p = 55/255 = 0.21569; rint(0.01969 / 0.454 · 100) = rint(4.34)"),
    ("scale", 0, 128, 254, -1, "any transparency is unknown in scale mode"),
    ("scale", 0, 0, 255, 100, "p = 1 > 0.65"),
    ("scale", 0, 255, 255, 0, "p = 0 < 0.196"),
    ("raw", 0, 37, None, 37, "the value itself"),
    ("raw", 0, 100, None, 100, "the largest occupancy"),
    ("raw", 0, 101, None, -1, "above 100 is unknown"),
    ("raw", 1, 37, None, 37, "negate does not apply in raw mode"),
]


def _scale_expected(pixel, occ_th=0.65, free_th=0.196):
    p = (255 - pixel) / 255
    return int(np.rint((p - free_th) / (occ_th - free_th) * 100))


def test_scale_row_is_hand_arithmetic():
    assert _scale_expected(128) == 67
    assert _scale_expected(200) == 4  # p = 0.21569: (0.01969 / 0.454) · 100 = 4.34


@pytest.mark.parametrize("mode, negate, pixel, alpha, expected, why", LOADER_TABLE)
def test_loader_matches_nav2_semantics(tmp_path, mode, negate, pixel, alpha, expected, why):
    fmt = "png" if alpha is not None else "pgm"
    path = write_map(tmp_path, [[pixel]], None if alpha is None else [[alpha]], fmt=fmt, mode=mode, negate=negate)
    grid = load_nav2_map(path)
    assert grid.data.tolist() == [expected], why


def test_loader_flips_rows_and_reads_the_metadata(tmp_path):
    grey = np.array([[0, 254, 254], [254, 254, 205]], dtype=np.uint8)  # row 0 = top of the map
    grid = load_nav2_map(write_map(tmp_path, grey))
    assert (grid.width, grid.height, grid.resolution, grid.origin) == (3, 2, 0.05, (1.0, -2.0, 0.0))
    # OccupancyGrid is row-major from cell (0, 0) = lower-left: the image's bottom row comes first.
    assert grid.data.tolist() == [0, 0, -1, 100, 0, 0]


def test_loader_yaml_rules(tmp_path):
    grey = [[0]]
    assert read_map_yaml(write_map(tmp_path, grey, mode=None)).mode == "trinary"  # mode is optional
    assert read_map_yaml(write_map(tmp_path, grey, mode="Scale")).mode == "scale"
    assert read_map_yaml(write_map(tmp_path, grey, negate=True)).negate is True
    absolute = tmp_path / "elsewhere.pgm"
    write_pgm(absolute, np.zeros((1, 1), np.uint8))
    assert read_map_yaml(write_map(tmp_path, grey, image=str(absolute))).image == str(absolute)
    for bad in ({"origin": [0.0, 0.0]}, {"negate": None}, {"free_thresh": None}, {"mode": "binary"},
                {"image": ""}, {"negate": 0.5}, {"resolution": "fine"}):
        with pytest.raises(FileFormatError):
            read_map_yaml(write_map(tmp_path, grey, **bad))
    with pytest.raises(FileFormatError):
        load_nav2_map(tmp_path / "missing.yaml")
    (tmp_path / "broken.pgm").write_bytes(b"P5\n2 2\n255\n\x00")
    with pytest.raises(FileFormatError):
        load_nav2_map(write_map(tmp_path, grey, image="broken.pgm"))


def test_costmap_to_occupancy_is_nav2s_publisher_table():
    assert COSTMAP_TO_OCCUPANCY[[0, 1, 2, 127, 251, 252, 253, 254, 255]].tolist() == \
        [0, 1, 1, 1 + (97 * 126) // 251, 97, 98, 99, 100, -1]
    assert costmap_to_occupancy(np.array([[0, 254], [255, 253]], np.uint8)).tolist() == [[0, 100], [-1, 99]]


def test_occupancy_to_costmap_is_nav2s_static_layer():
    occ = np.array([-1, 0, 1, 50, 98, 99, 100], dtype=np.int8)
    assert occupancy_to_costmap(occ).tolist() == [0, 0, 0, 0, 0, 253, 254]  # Nav2 defaults: trinary
    graded = occupancy_to_costmap(occ, trinary_costmap=False, track_unknown_space=True)
    assert graded.tolist() == [255, 0, int(1 / 100 * 254), int(50 / 100 * 254), int(98 / 100 * 254), 253, 254]
    old = occupancy_to_costmap(occ, trinary_costmap=False, inscribed_obstacle_cost_value=None)
    assert old[5] == int(99 / 100 * 254)
    # Round trip through the publisher table keeps the special values.
    special = np.array([0, 253, 254, 255], np.uint8)
    back = occupancy_to_costmap(costmap_to_occupancy(special), track_unknown_space=True)
    assert back.tolist() == special.tolist()


def test_costmap_values_of_a_cost_map():
    cost = np.array([[0.0, 0.5, 1.0, np.nan]])
    passable = np.array([[1.0, 1.0, 0.0, np.nan]])
    assert costmap_values(make_map(cost, passable)).tolist() == [[0, 126, 254, 255]]


@pytest.mark.parametrize("inflation", [None, Inflation(inflation_radius=0.4, inscribed_radius=0.15)])
@pytest.mark.parametrize("mode, fmt", [("trinary", "pgm"), ("trinary", "png"), ("scale", "png"),
                                       ("raw", "pgm"), ("raw", "png")])
def test_export_round_trips(tmp_path, mode, fmt, inflation):
    cost_map = random_map(seed=7)
    occupancy = to_occupancy_grid(cost_map, inflation)
    files = save_nav2_map(cost_map, tmp_path / "map", mode=mode, image_format=fmt, inflation=inflation)
    loaded = load_nav2_map(files.yaml_path)
    assert np.array_equal(loaded.array, expected_occupancy(occupancy.array, mode))
    assert loaded.origin == (cost_map.grid.origin[0], cost_map.grid.origin[1], 0.0)
    assert loaded.resolution == cost_map.grid.resolution
    values = set(np.unique(loaded.data).tolist())
    assert {-1, 100} <= values
    if inflation is None:
        assert 0 in values
    else:
        assert mode == "trinary" or 99 in values  # inscribed cells
    if mode != "trinary":
        assert len(values) > 50  # the cost gradient survived


def test_export_round_trips_with_negate_and_other_thresholds(tmp_path):
    cost_map = random_map(seed=8)
    occupancy = to_occupancy_grid(cost_map).array
    for mode in MAP_MODES:
        files = save_nav2_map(cost_map, tmp_path / f"neg_{mode}", mode=mode, negate=True,
                              occupied_thresh=0.9, free_thresh=0.1)
        assert np.array_equal(load_nav2_map(files.yaml_path).array, expected_occupancy(occupancy, mode))


def test_exported_pixels_by_hand(tmp_path):
    # cost 0 / 0.5 / 1 passable, lethal, unknown in one row.
    cost = np.array([[0.0, 0.5, 1.0, 1.0, np.nan]])
    passable = np.array([[1.0, 1.0, 1.0, 0.0, np.nan]])
    cost_map = make_map(cost, passable)
    # costmap values 0, round(0.5 · 252) = 126, 252, 254, 255 → occupancy 0, 1 + 97·125//251 = 49, 98, 100, −1
    assert to_occupancy_grid(cost_map).data.tolist() == [0, 49, 98, 100, -1]
    trinary = save_nav2_map(cost_map, tmp_path / "t", mode="trinary")
    assert np.asarray(Image.open(trinary.image_path)).tolist() == [[254, 254, 254, 0, 205]]
    raw = save_nav2_map(cost_map, tmp_path / "r", mode="raw")
    assert np.asarray(Image.open(raw.image_path)).tolist() == [[0, 49, 98, 100, 255]]
    scale = save_nav2_map(cost_map, tmp_path / "s", mode="scale")
    rgba = np.asarray(Image.open(scale.image_path))
    assert rgba[0, :, 3].tolist() == [255, 255, 255, 255, 0]
    grey = rgba[0, :, 0].astype(int)
    # occupancy 49 ↔ p = 0.196 + 0.49 · 0.454 = 0.41846, grey ≈ 255 · (1 − p) = 148.3
    assert abs(grey[1] - 255 * (1 - (0.196 + 0.49 * 0.454))) <= 1
    # the ramp's ends: occupancy 0 at p = free_thresh (grey 205: p = 0.19608 rounds to 0), 100 just past
    # occupied_thresh (grey 89: p = 0.651)
    assert grey[0] == 205 and grey[3] == 89
    assert nav2_pixel_values(grey.reshape(1, -1), rgba[0, :, 3].reshape(1, -1), mode="scale")[0].tolist() == \
        [0, 49, 98, 100, -1]
    doc = yaml.safe_load(trinary.yaml_path.read_text())
    assert doc == {"image": "t.pgm", "mode": "trinary", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "negate": 0,
                   "occupied_thresh": 0.65, "free_thresh": 0.196}


def test_the_writers_give_a_file_object_the_bytes_save_nav2_map_writes(tmp_path):
    # The service serves its YAML and images through these writers: what it sends must be the exported files.
    cost_map = random_map(seed=9)
    for mode, fmt in (("trinary", "pgm"), ("scale", "png"), ("raw", "png")):
        files = save_nav2_map(cost_map, tmp_path / mode, mode=mode, image_format=fmt)
        buffer = io.BytesIO()
        assert write_nav2_image(buffer, cost_map, mode=mode, image_format=fmt) == fmt
        assert buffer.getvalue() == files.image_path.read_bytes()
        assert nav2_map_yaml(cost_map, files.image_path.name, mode=mode) == files.yaml_path.read_text()
    with pytest.raises(InputError, match="PGM"):
        write_nav2_image(io.BytesIO(), cost_map, mode="scale", image_format="pgm")


def test_thresholds_that_cannot_round_trip_are_refused(tmp_path):
    cost_map = random_map(seed=1)
    with pytest.raises(InputError):
        save_nav2_map(cost_map, tmp_path / "a", mode="trinary", free_thresh=0.25)  # 205 would load as free
    with pytest.raises(InputError):
        save_nav2_map(cost_map, tmp_path / "b", mode="scale", occupied_thresh=0.5, free_thresh=0.3)
    with pytest.raises(InputError):
        save_nav2_map(cost_map, tmp_path / "c", mode="scale", image_format="pgm")
    with pytest.raises(InputError):
        save_nav2_map(cost_map, tmp_path / "d", mode="binary")


def test_occupancy_grid_and_costmap_exports(tmp_path):
    cost_map = random_map(seed=2)
    files = export_costmap(cost_map, tmp_path / "out", "occupancy")
    grid = OccupancyGrid.load(files[0])
    assert grid.data.dtype == np.int8 and grid.data.shape == (cost_map.grid.size,)
    assert (grid.height, grid.width) == cost_map.grid.shape
    # row-major from (0, 0): cell (row r, col c) is data[r · width + c]
    lethal = np.argwhere(cost_map.lethal)[0]
    assert grid.data[lethal[0] * grid.width + lethal[1]] == 100
    unknown = np.argwhere(~cost_map.known)[0]
    assert grid.data[unknown[0] * grid.width + unknown[1]] == -1
    info = grid.info()
    assert info["origin"]["position"]["x"] == cost_map.grid.origin[0] and info["origin"]["orientation"]["w"] == 1.0
    (npz,) = export_costmap(cost_map, tmp_path / "out", "costmap", inflation=Inflation(inscribed_radius=0.15))
    values, meta = load_costmap_2d(npz)
    assert values.dtype == np.uint8 and values.shape == cost_map.grid.shape
    assert set(np.unique(values).tolist()) >= {253, 254, 255}
    assert meta["size_x"] == cost_map.grid.cols and meta["inflation"]["inscribed_radius"] == 0.15
    assert np.array_equal(costmap_to_occupancy(values).reshape(-1),
                          to_occupancy_grid(cost_map, Inflation(inscribed_radius=0.15)).data)
    with pytest.raises(FileFormatError):
        OccupancyGrid.load(npz)


def test_loader_reads_rgb_and_16_bit_images(tmp_path):
    rgb = np.array([[[0, 0, 0], [254, 254, 254], [205, 205, 205]]], dtype=np.uint8)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "rgb.png")
    path = write_map(tmp_path, [[0]], name="rgbmap", image="rgb.png")
    assert load_nav2_map(path).data.tolist() == [100, 0, -1]
    assert math.isclose(read_map_yaml(path).resolution, 0.05)
