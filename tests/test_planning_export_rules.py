"""The Nav2 rules behind terrain_rl.planning.export, one group per rule, each value from the rule's own source.

Sources (never the exporter's output):

* nav_msgs/OccupancyGrid + MapMetaData: int8 cells, −1 unknown, 0 … 100; ``origin`` a Pose, position z 0,
  orientation the quaternion about z: (0, 0, sin(yaw/2), cos(yaw/2)).
* nav2_costmap_2d ``cost_values.hpp``: FREE_SPACE 0, MAX_NON_OBSTACLE 252, INSCRIBED_INFLATED_OBSTACLE 253,
  LETHAL_OBSTACLE 254, NO_INFORMATION 255.
* nav2_map_server ``map_io.cpp`` loadMapYaml / loadMapFromFile: a pixel's shade is the mean of its R, G, B
  quanta (plus alpha, in trinary mode, for an image with alpha) over 65535; p = 1 − shade (shade with
  negate); occupied if p > occupied_thresh, free if p < free_thresh (both strict); scale: any transparency
  unknown, else rint((p − free)/(occupied − free) · 100); raw: round(shade · 255) if 0 … 100, else unknown.
  A 16-bit sample is a Q16 quantum as it is. ``origin`` must be three numbers.
* map_io.cpp checkSaveParameters / tryWriteMapToFile (map_saver): thresholds in [0, 1] with free <
  occupied; trinary greys 0 occupied, 254 free, 205 unknown; occupancy outside 0 … 100 is unknown; scale
  writes ColorGray((100 − v)/100), unknown ColorGray(0.5) transparent.

Every image and YAML here is written by hand into tmp_path; p for 8-bit grey g is worked as (255 − g)/255.
"""

import dataclasses
import io
import json
import math
from fractions import Fraction

import numpy as np
import pytest
from PIL import Image
from planning_helpers import make_map

from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.planning.export import (
    OccupancyGrid,
    export_costmap,
    load_costmap_2d,
    load_nav2_map,
    nav2_image,
    nav2_map_yaml,
    nav2_pixel_values,
    read_image,
    read_map_yaml,
    save_costmap_2d,
    save_nav2_map,
    to_occupancy_grid,
    write_nav2_image,
)

# --------------------------------------------------------------------------------------------------------------
# Hand-written fixtures


def pgm(path, rows):
    """A binary 8-bit PGM (P5), byte by byte."""
    rows = [list(r) for r in rows]
    path.write_bytes(f"P5\n{len(rows[0])} {len(rows)}\n255\n".encode() + bytes(v for r in rows for v in r))
    return path


def map_yaml(tmp_path, image, *, name="m", mode="trinary", negate=0, occupied="0.65", free="0.196",
             origin="[1.5, -2.0, 0.0]"):
    """A map_server YAML typed out as text."""
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"image: {image}\nmode: {mode}\nresolution: 0.05\norigin: {origin}\nnegate: {negate}\n"
                    f"occupied_thresh: {occupied}\nfree_thresh: {free}\n")
    return path


def load_pixels(tmp_path, rows, **yaml_keys):
    """Occupancy of a one-row PGM map, left to right."""
    image = pgm(tmp_path / "px.pgm", rows)
    return load_nav2_map(map_yaml(tmp_path, image.name, **yaml_keys)).data.tolist()


def one_row_map():
    """Cost 0 passable, lethal, unknown; origin (−2, 3) so that x and y differ."""
    return make_map(np.array([[0.0, 1.0, np.nan]]), np.array([[1.0, 0.0, np.nan]]), origin=(-2.0, 3.0))


def archive(path, *, fmt="terrain_rl.occupancy_grid", version=1, meta=None, data=None, drop=()):
    """An export archive written member by member, as a file of format version ``version``."""
    meta = {"info": {"resolution": 0.5, "width": 2, "height": 1,
                     "origin": {"position": {"x": 1.0, "y": 2.0, "z": 0.0},
                                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}} if meta is None else meta
    members = {"__format__": np.array(fmt), "__version__": np.array(version), "info": np.array(json.dumps(meta)),
               "data": np.array([0, 100], dtype=np.int8) if data is None else data}
    np.savez(path, **{k: v for k, v in members.items() if k not in drop})
    return path


# --------------------------------------------------------------------------------------------------------------
# nav_msgs/OccupancyGrid: MapMetaData


def test_origin_defaults_to_the_zero_pose():
    """An OccupancyGrid built without an origin sits at the zero pose (MapMetaData's default)."""
    grid = OccupancyGrid(np.zeros(2), 2, 1, 0.1)
    assert grid.origin == (0.0, 0.0, 0.0)
    assert grid.info()["origin"] == {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


@pytest.mark.parametrize("yaw, qz, qw", [
    (math.pi / 2, math.sqrt(0.5), math.sqrt(0.5)),  # 90°: z = sin 45°, w = cos 45°
    (math.pi / 3, 0.5, math.sqrt(3) / 2),  # 60°: z = sin 30° = 1/2, w = cos 30°
    (-math.pi / 2, -math.sqrt(0.5), math.sqrt(0.5)),
])
def test_info_orientation_is_the_quaternion_about_z(yaw, qz, qw):
    """MapMetaData.origin: position z 0; orientation (0, 0, sin(yaw/2), cos(yaw/2))."""
    info = OccupancyGrid(np.zeros(6), 3, 2, 0.25, (1.5, -2.5, yaw)).info()
    assert info["origin"]["position"] == {"x": 1.5, "y": -2.5, "z": 0.0}
    quaternion = info["origin"]["orientation"]
    assert (quaternion["x"], quaternion["y"]) == (0.0, 0.0)
    assert quaternion["z"] == pytest.approx(qz, abs=1e-12) and quaternion["w"] == pytest.approx(qw, abs=1e-12)
    assert (info["width"], info["height"], info["resolution"]) == (3, 2, 0.25)


def test_to_occupancy_grid_keeps_the_grid_origin():
    """The grid's lower-left corner (−2, 3) is the OccupancyGrid's origin, yaw 0."""
    grid = to_occupancy_grid(one_row_map())
    assert grid.origin == (-2.0, 3.0, 0.0)
    assert grid.info()["origin"]["position"] == {"x": -2.0, "y": 3.0, "z": 0.0}
    assert grid.data.tolist() == [0, 100, -1]  # costmap 0 / 254 / 255 → 0 / 100 / −1 (publisher table)


def test_save_writes_exactly_the_named_file_and_the_archive_keeps_yaw(tmp_path):
    """A bare name is written as named (numpy.savez would have appended ``.npz`` and left the name unwritten)."""
    grid = OccupancyGrid(np.array([0, 100, -1, 50], np.int8), 2, 2, 0.2, (1.0, 2.0, math.pi / 3), "odom")
    path = grid.save(tmp_path / "grid")
    assert path == tmp_path / "grid" and path.is_file() and not (tmp_path / "grid.npz").exists()
    assert grid.save(tmp_path / "named.npz") == tmp_path / "named.npz"
    back = OccupancyGrid.load(path)
    assert back.data.tolist() == [0, 100, -1, 50] and back.frame_id == "odom"
    assert back.origin == pytest.approx((1.0, 2.0, math.pi / 3))


def test_archive_without_yaw_or_frame_reads_as_yaw_0_in_map(tmp_path):
    """A version-1 archive whose identity quaternion (w = 1) is the only pose: yaw 0, frame 'map'."""
    grid = OccupancyGrid.load(archive(tmp_path / "v1.npz"))
    assert grid.origin == (1.0, 2.0, 0.0) and grid.frame_id == "map"
    assert grid.data.tolist() == [0, 100]


def test_archive_versions(tmp_path):
    """Format version 1 is this release's; a newer version is refused, naming the file."""
    assert OccupancyGrid.load(archive(tmp_path / "one.npz", version=1)).width == 2
    newer = archive(tmp_path / "two.npz", version=2)
    with pytest.raises(FileFormatError, match="newer") as err:
        OccupancyGrid.load(newer)
    assert str(newer) in str(err.value)


# --------------------------------------------------------------------------------------------------------------
# costmap_2d


def test_costmap_2d_archive_states_nav2s_cost_values(tmp_path):
    """cost_values.hpp: FREE_SPACE 0, MAX_NON_OBSTACLE 252, INSCRIBED 253, LETHAL 254, NO_INFORMATION 255."""
    path = save_costmap_2d(one_row_map(), tmp_path / "cm.npz")
    assert path == tmp_path / "cm.npz" and path.is_file()
    assert save_costmap_2d(one_row_map(), tmp_path / "bare") == tmp_path / "bare"  # exactly the named file
    values, meta = load_costmap_2d(path)
    assert meta["values"] == {"free": 0, "max_non_obstacle": 252, "inscribed": 253, "lethal": 254, "unknown": 255}
    assert values.tolist() == [[0, 254, 255]]
    assert (meta["origin_x"], meta["origin_y"]) == (-2.0, 3.0)
    assert (meta["size_x"], meta["size_y"], meta["resolution"]) == (3, 1, 0.1)


@pytest.mark.parametrize("fmt, names", [("nav2", ["map.yaml", "map.pgm"]),
                                        ("occupancy", ["map_occupancy.npz", "map_occupancy.json"]),
                                        ("costmap", ["map_costmap.npz"])])
def test_export_costmap_creates_nested_directories(tmp_path, fmt, names):
    """export_costmap makes every missing parent of its directory and writes there."""
    directory = tmp_path / "a" / "b" / "c"
    files = export_costmap(one_row_map(), directory, fmt)
    assert files == [directory / n for n in names] and all(f.is_file() for f in files)


def test_exported_nav2_map_loads_back(tmp_path):
    """The nav2 export in trinary: lethal 0, free 254, unknown 205, read back as 100 / 0 / −1."""
    yaml_path, image_path = export_costmap(one_row_map(), tmp_path / "out", "nav2")
    assert np.asarray(Image.open(image_path)).tolist() == [[254, 0, 205]]
    assert load_nav2_map(yaml_path).data.tolist() == [0, 100, -1]


# --------------------------------------------------------------------------------------------------------------
# map_server loading: shade = mean of the channels' quanta / 65535


def test_shade_is_the_mean_of_r_g_b(tmp_path):
    """Raw mode: round(mean(R, G, B)) for 8-bit channels (quanta 257·v over 65535 = v/255)."""
    rgb = np.array([[[30, 60, 90], [99, 100, 100], [99, 99, 100], [90, 60, 30]]], dtype=np.uint8)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "c.png")
    # means 60, 299/3 = 99.67 → 100, 298/3 = 99.33 → 99, 60
    assert load_nav2_map(map_yaml(tmp_path, "c.png", mode="raw")).data.tolist() == [60, 100, 99, 60]


def test_trinary_averages_alpha_in(tmp_path):
    """Trinary with alpha: a transparent black pixel has shade 0, so p = 1 > 0.65 is occupied."""
    rgba = np.array([[[0, 0, 0, 0], [0, 0, 0, 255], [254, 254, 254, 255]]], dtype=np.uint8)
    Image.fromarray(rgba, mode="RGBA").save(tmp_path / "a.png")
    # shades 0, 255/1020 = 0.25 (p = 0.75), (3·254 + 255)/1020 = 0.997 (p = 0.003)
    assert load_nav2_map(map_yaml(tmp_path, "a.png")).data.tolist() == [100, 100, 0]


@pytest.mark.parametrize("pixels, negate, occupied, free, expected, why", [
    ([0], 0, "1.0", "0.5", [-1], "p = 1 is not > occupied_thresh 1"),
    ([255], 0, "0.9", "0.0", [-1], "p = 0 is not < free_thresh 0"),
    ([50, 51, 52], 0, "0.8", "0.1", [100, -1, -1], "p = 205/255 > 0.8; p = 204/255 = 0.8 exactly is not"),
    ([51, 52], 1, "0.2", "0.1", [-1, 100], "negate: p = 51/255 = 0.2 exactly is not > 0.2"),
    ([50, 51], 1, "0.9", "0.2", [0, -1], "negate: p = 50/255 < 0.2; p = 0.2 exactly is not < 0.2"),
])
def test_thresholds_are_strict(tmp_path, pixels, negate, occupied, free, expected, why):
    """occupied if p > occupied_thresh, free if p < free_thresh: a p exactly at either is unknown."""
    assert load_pixels(tmp_path, [pixels], negate=negate, occupied=occupied, free=free) == expected, why


@pytest.mark.parametrize("pixels, occupied, free, expected, why", [
    ([51, 0, 255], "1.0", "0.0", [80, 100, 0], "p = 0.8 → rint(80); p = 1 and p = 0 sit on the thresholds"),
    ([101], "0.65", "0.196", [90], "p = 154/255: rint((0.60392 − 0.196)/0.454 · 100) = rint(89.85)"),
    ([51], "0.8", "0.8", [-1], "free = occupied = p: 0/0, which Nav2 leaves undefined; unknown claims nothing"),
])
def test_scale_ramp(tmp_path, pixels, occupied, free, expected, why):
    """Scale: between the thresholds, rint((p − free)/(occupied − free) · 100)."""
    assert load_pixels(tmp_path, [pixels], mode="scale", occupied=occupied, free=free) == expected, why


# --------------------------------------------------------------------------------------------------------------
# map_server loading: image files


def test_16_bit_samples_are_q16_quanta(tmp_path):
    """A 16-bit sample w is the quantum itself: p = 1 − w/65535 (here against occupied_thresh 0.5)."""
    samples = np.array([[32767, 32768, 0, 65535]], dtype=np.uint16)
    Image.fromarray(samples).save(tmp_path / "w.png")
    rgb, alpha = read_image(tmp_path / "w.png")
    assert rgb.shape == (1, 4, 3) and alpha is None
    # p = 32768/65535 = 0.500008 > 0.5; 32767/65535 = 0.499992 is between; 1 occupied; 0 free
    assert load_nav2_map(map_yaml(tmp_path, "w.png", occupied="0.5", free="0.1")).data.tolist() == [100, -1, 100, 0]


def test_palette_images(tmp_path):
    """A palette PNG has alpha only with a tRNS entry: opaque 205 is unknown, the transparent index too."""
    indices = np.array([[0, 1]], dtype=np.uint8)
    image = Image.fromarray(indices, mode="P")
    image.putpalette([205, 205, 205, 0, 0, 0] + [0] * 762)
    image.save(tmp_path / "plain.png")
    image.save(tmp_path / "clear.png", transparency=0)
    # no alpha: 205 → p = 50/255 = 0.19608, between; black → 100
    assert load_nav2_map(map_yaml(tmp_path, "plain.png", name="plain")).data.tolist() == [-1, 100]
    # index 0 transparent: unknown in scale mode whatever its grey; black opaque → 100
    assert load_nav2_map(map_yaml(tmp_path, "clear.png", name="clear", mode="scale")).data.tolist() == [-1, 100]


def test_read_image_splits_rgba(tmp_path):
    """read_image returns RGB (H, W, 3) and alpha (H, W) apart."""
    rgba = np.array([[[10, 20, 30, 40], [50, 60, 70, 255]]], dtype=np.uint8)
    Image.fromarray(rgba, mode="RGBA").save(tmp_path / "x.png")
    rgb, alpha = read_image(tmp_path / "x.png")
    assert rgb.tolist() == [[[10, 20, 30], [50, 60, 70]]] and alpha.tolist() == [[40, 255]]


def test_nav2_pixel_values_takes_2d_grey():
    """Grey (H, W) is R = G = B: raw mode gives the grey itself."""
    assert nav2_pixel_values(np.array([[0, 37, 100, 101]]), mode="raw").tolist() == [[0, 37, 100, -1]]


# --------------------------------------------------------------------------------------------------------------
# What map_saver writes


def test_trinary_levels_are_map_savers():
    """map_saver trinary: occupied 0, free 254, unknown 205; negate mirrors them (255 − g)."""
    occupancy = np.array([[100, 0, -1]])
    grey, alpha = nav2_image(occupancy)
    assert grey.tolist() == [[0, 254, 205]] and alpha is None
    assert nav2_image(occupancy, negate=True)[0].tolist() == [[255, 1, 50]]


def test_negated_trinary_levels_load_back(tmp_path):
    """With negate, p = g/255: 255 → 1 (occupied), 1 → 0.004 (free), 50 → 0.19608 (unknown at 0.196)."""
    assert load_pixels(tmp_path, [[255, 1, 50]], negate=1) == [100, 0, -1]


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
def test_occupancy_outside_0_to_100_is_unknown(mode):
    """nav_msgs cells are −1 or 0 … 100; map_saver writes anything else as unknown."""
    grey, alpha = nav2_image(np.array([[101, 127, -1, -100]]), mode)
    if mode == "trinary":
        assert grey.tolist() == [[205] * 4]
    elif mode == "raw":
        assert grey.tolist() == [[255] * 4]
    else:
        assert alpha.tolist() == [[0] * 4]
        # ColorGray(0.5) at 8 bits: 127 or 128, whichever way the quantum rounds
        assert set(grey.ravel().tolist()) <= {127, 128}


@pytest.mark.parametrize("negate", [False, True])
def test_scale_greys_with_thresholds_0_and_1_are_map_savers_ramp(negate):
    """With free 0 and occupied 1 the loader reads rint(p · 100), the inverse of map_saver's
    ColorGray((100 − v)/100): grey = round(255 · (100 − v)/100) (mirrored with negate)."""
    values = np.arange(101).reshape(1, -1)
    grey, alpha = nav2_image(values, "scale", negate=negate, occupied_thresh=1.0, free_thresh=0.0)
    assert alpha.tolist() == [[255] * 101]
    for v in range(101):
        if v % 20 == 10:  # 2.55 · (100 − v) ends in .5: two greys are equally close
            continue
        ramp = Fraction(255 * (v if negate else 100 - v), 100)
        assert grey[0, v] == round(ramp), v


# --------------------------------------------------------------------------------------------------------------
# Thresholds (map_saver's checkSaveParameters)


def test_thresholds_may_be_0_and_1():
    """[0, 1] is closed: free_thresh 0 and occupied_thresh 1 are accepted."""
    grey, _ = nav2_image(np.array([[0, 100]]), "raw", occupied_thresh=1.0, free_thresh=0.0)
    assert grey.tolist() == [[0, 100]]


@pytest.mark.parametrize("keys, field", [
    ({"occupied_thresh": 1.5}, "occupied_thresh"),
    ({"free_thresh": -0.5}, "free_thresh"),
    ({"occupied_thresh": True}, "occupied_thresh"),
    ({"free_thresh": "0.1"}, "free_thresh"),
])
def test_threshold_must_be_a_number_in_0_1(keys, field):
    """Raw mode ignores the thresholds, so only the range check can refuse these."""
    with pytest.raises(InputError, match=rf"{field} must be a number in \[0, 1\]"):
        nav2_image(np.array([[0]]), "raw", **keys)


@pytest.mark.parametrize("free, occupied", [(0.5, 0.5), (0.7, 0.6)])
def test_free_must_be_below_occupied(free, occupied):
    """map_saver: 'Threshold_free must be smaller than threshold_occupied' (equal is refused)."""
    with pytest.raises(InputError, match="free_thresh .* must be below occupied_thresh"):
        nav2_image(np.array([[0]]), "raw", occupied_thresh=occupied, free_thresh=free)


@pytest.mark.parametrize("keys, why", [
    ({"occupied_thresh": 1.0}, "grey 0 (p = 1) is not > 1: lethal would load as unknown"),
    ({"free_thresh": 0.0}, "grey 254 (p = 1/255) is not < 0: free would load as unknown"),
])
def test_trinary_refuses_thresholds_that_lose_one_level(keys, why):
    """Each of 0 / 254 / 205 must load back as occupied / free / unknown, even if the others do."""
    with pytest.raises(InputError, match="trinary levels"):
        nav2_image(np.array([[100, 0, -1]]), "trinary", **keys)


# --------------------------------------------------------------------------------------------------------------
# map_server YAML: errors name the file and the field


def assert_refused(path, *words):
    with pytest.raises(FileFormatError) as err:
        read_map_yaml(path)
    message = str(err.value)
    assert str(path) in message, message
    for word in words:
        assert word in message, message


def test_yaml_that_cannot_be_read(tmp_path):
    """A missing file, a directory, bytes that are not UTF-8, a YAML syntax error."""
    assert_refused(tmp_path / "none.yaml", "no such map YAML")
    (tmp_path / "dir.yaml").mkdir()
    assert_refused(tmp_path / "dir.yaml", "not a readable YAML")
    (tmp_path / "latin.yaml").write_bytes(b"image: caf\xe9.pgm\nresolution: 0.05\n")
    assert_refused(tmp_path / "latin.yaml", "not a readable YAML")
    (tmp_path / "syntax.yaml").write_text("image: [m.pgm\nresolution: 0.05\n")
    assert_refused(tmp_path / "syntax.yaml", "not a readable YAML")


def test_yaml_image_must_be_a_non_empty_name(tmp_path):
    """loadMapYaml: 'image' is a required string ('The image tag was empty')."""
    good = map_yaml(tmp_path, "m.pgm").read_text()
    (tmp_path / "noimage.yaml").write_text(good.replace("image: m.pgm\n", ""))
    assert_refused(tmp_path / "noimage.yaml", "'image'")
    (tmp_path / "list.yaml").write_text(good.replace("image: m.pgm", "image: [a.pgm, b.pgm]"))
    assert_refused(tmp_path / "list.yaml", "'image'")


@pytest.mark.parametrize("origin", ["[0.0, north, 0.0]", "[true, 0.0, 0.0]", "[0.0, 0.0, false]"])
def test_yaml_origin_must_hold_three_numbers(tmp_path, origin):
    """origin is read as std::vector<double>: a word or a bool is not a number."""
    assert_refused(map_yaml(tmp_path, "m.pgm", origin=origin), "'origin'")


@pytest.mark.parametrize("key, text", [("resolution", "true"), ("free_thresh", "yes"), ("occupied_thresh", "high")])
def test_yaml_numbers_must_be_numbers(tmp_path, key, text):
    """resolution and the thresholds are doubles; a YAML bool or word is refused, naming the key."""
    path = map_yaml(tmp_path, "m.pgm")
    lines = [f"{key}: {text}" if line.startswith(f"{key}:") else line for line in path.read_text().splitlines()]
    path.write_text("\n".join(lines) + "\n")
    assert_refused(path, f"'{key}'")


def test_save_nav2_map_yaml_suffix(tmp_path):
    """The YAML keeps a .yaml or .yml name, gets .yaml otherwise; the image sits beside it."""
    cost_map = one_row_map()
    for given, yaml_name, image_name in [("a", "a.yaml", "a.pgm"), ("b.yml", "b.yml", "b.pgm"),
                                         ("c.yaml", "c.yaml", "c.pgm")]:
        files = save_nav2_map(cost_map, tmp_path / given)
        assert (files.yaml_path, files.image_path) == (tmp_path / yaml_name, tmp_path / image_name)
        assert files.yaml_path.is_file() and files.image_path.is_file()
        assert read_map_yaml(files.yaml_path).image == str(tmp_path / image_name)


# --------------------------------------------------------------------------------------------------------------
# Export archives: errors name the file


def assert_archive_refused(path, *words):
    with pytest.raises(FileFormatError) as err:
        OccupancyGrid.load(path)
    message = str(err.value)
    assert str(path) in message, message
    for word in words:
        assert word in message, message


def test_archives_that_cannot_be_read(tmp_path):
    """Missing, a directory, empty, not numpy at all, pickled members, a missing member, broken JSON."""
    assert_archive_refused(tmp_path / "none.npz", "no such file")
    (tmp_path / "dir.npz").mkdir()
    assert_archive_refused(tmp_path / "dir.npz", "corrupt or unreadable")
    (tmp_path / "empty.npz").write_bytes(b"")
    assert_archive_refused(tmp_path / "empty.npz", "corrupt or unreadable")
    (tmp_path / "text.npz").write_bytes(b"this is not a numpy file")
    assert_archive_refused(tmp_path / "text.npz", "corrupt or unreadable")
    pickled = archive(tmp_path / "pickled.npz", data=np.array([0, None], dtype=object))
    assert_archive_refused(pickled, "corrupt or unreadable")
    assert_archive_refused(archive(tmp_path / "nodata.npz", drop=("data",)), "corrupt or unreadable")
    broken = tmp_path / "json.npz"
    np.savez(broken, __format__=np.array("terrain_rl.occupancy_grid"), __version__=np.array(1),
             info=np.array("{not json"), data=np.zeros(2, np.int8))
    assert_archive_refused(broken, "corrupt or unreadable")


def test_truncated_archive_is_a_file_format_error(tmp_path):
    """The first half of a valid archive is a corrupt file, not a crash."""
    whole = OccupancyGrid(np.zeros(64), 8, 8, 0.1).save(tmp_path / "whole.npz").read_bytes()
    (tmp_path / "half.npz").write_bytes(whole[: len(whole) // 2])
    assert_archive_refused(tmp_path / "half.npz", "corrupt or unreadable")


def test_an_archive_with_any_byte_flipped_is_refused_or_loads_the_same(tmp_path):
    """Every single-byte corruption gives FileFormatError or (the zip CRCs) the very same grid, never a crash."""
    grid = OccupancyGrid(np.arange(64) % 101, 8, 8, 0.1)
    whole = bytearray(grid.save(tmp_path / "whole.npz").read_bytes())
    for offset in range(0, len(whole), max(1, len(whole) // 131)):
        damaged = bytearray(whole)
        damaged[offset] ^= 0xFF
        (tmp_path / "damaged.npz").write_bytes(bytes(damaged))
        try:
            loaded = OccupancyGrid.load(tmp_path / "damaged.npz")
        except FileFormatError:
            continue
        np.testing.assert_array_equal(loaded.data, grid.data, err_msg=f"byte {offset} changed the data silently")


# --------------------------------------------------------------------------------------------------------------
# The API: options are keyword-only, parsed results are frozen


def test_options_are_keyword_only(tmp_path):
    """mode / negate / name can't be passed by position, so a reordered call fails loudly."""
    cost_map = one_row_map()
    with pytest.raises(TypeError):
        nav2_pixel_values(np.zeros((1, 1)), None, "raw")
    with pytest.raises(TypeError):
        nav2_image(np.zeros((1, 1)), "trinary", True)
    with pytest.raises(TypeError):
        save_nav2_map(cost_map, tmp_path / "m", "raw")
    with pytest.raises(TypeError):
        export_costmap(cost_map, tmp_path, "nav2", "other")
    with pytest.raises(TypeError):
        write_nav2_image(io.BytesIO(), cost_map, "raw")
    with pytest.raises(TypeError):
        nav2_map_yaml(cost_map, "map.pgm", "raw")
    # and by keyword they work, the image included
    assert nav2_pixel_values(rgb=np.zeros((1, 1)), alpha=None, mode="raw").tolist() == [[0]]


def test_parsed_results_are_frozen(tmp_path):
    files = save_nav2_map(one_row_map(), tmp_path / "m")
    meta = read_map_yaml(files.yaml_path)
    with pytest.raises(dataclasses.FrozenInstanceError):
        meta.mode = "raw"
    with pytest.raises(dataclasses.FrozenInstanceError):
        files.yaml_path = tmp_path / "other.yaml"
