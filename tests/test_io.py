import numpy as np
import pytest

from terrain_rl import FileFormatError, build_costmap
from terrain_rl.io import SUPPORTED_SUFFIXES, load_points, read_points, write_points
from terrain_rl.rangeimage import RangeImage, Reason


@pytest.mark.parametrize("suffix", [".npy", ".npz", ".xyz", ".csv", ".txt", ".ply", ".las", ".laz"])
def test_roundtrip_every_format(tmp_path, rng, suffix):
    points = np.round(rng.uniform([6e5, 4e6, 100], [6e5 + 50, 4e6 + 50, 120], (200, 3)), 4)
    fields = {} if suffix == ".npy" else {"classification": rng.integers(0, 7, 200)}
    path = tmp_path / f"cloud{suffix}"
    write_points(path, points, fields)
    cloud = read_points(path)
    np.testing.assert_allclose(cloud.points, points, rtol=0, atol=1e-6)  # LAS stores 0.1 mm integers
    if fields:
        np.testing.assert_array_equal(cloud.fields["classification"], fields["classification"])


def test_real_las_file_has_classes_and_intensity(data_dir):
    cloud = read_points(data_dir / "laspy-simple.las")
    assert len(cloud) == 1065
    assert set(np.unique(cloud.fields["classification"])) == {1, 2}
    assert cloud.fields["intensity"].shape == (1065,)
    # coordinates by the LAS formula from the integer records: X · scale + offset (projected, ~6.4e5 m)
    import laspy

    las = laspy.read(str(data_dir / "laspy-simple.las"))
    records = np.column_stack([np.asarray(las.X), np.asarray(las.Y), np.asarray(las.Z)]).astype(np.float64)
    np.testing.assert_allclose(cloud.points, records * las.header.scales + las.header.offsets, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cloud.points.min(axis=0), las.header.mins, rtol=0, atol=las.header.scales.max())
    np.testing.assert_allclose(cloud.points.max(axis=0), las.header.maxs, rtol=0, atol=las.header.scales.max())
    np.testing.assert_array_equal(cloud.fields["intensity"], np.asarray(las.intensity))
    cost_map = build_costmap(cloud.points, cells=20)
    assert cost_map.metadata["points_used"] == 1065


def test_text_with_header_and_comma(tmp_path):
    path = tmp_path / "pts.csv"
    path.write_text("# exported\nX,Y,Z,intensity\n1,2,3,10\n4,5,6,20\n")
    cloud = read_points(path)
    np.testing.assert_array_equal(cloud.points, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(cloud.fields["intensity"], [10, 20])
    plain = tmp_path / "pts.xyz"
    plain.write_text("1 2 3\n4 5 6\n")
    np.testing.assert_array_equal(read_points(plain).points, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize("text", ["1;2;3\n4;5;6\n", "x;y;z\n1;2;3\n4;5;6\n", "1\t2\t3\n4\t5\t6\n",
                                  "1,2,3\r\n4,5,6\r\n", "1 2 3\n4 5 6\n"])
def test_text_clouds_separated_by_semicolons_commas_tabs_or_spaces_read_alike(tmp_path, text):
    path = tmp_path / "pts.csv"
    path.write_text(text)
    np.testing.assert_array_equal(read_points(path).points, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize("name, text, message", [
    ("ragged.xyz", "0 0 0\n1 0\n", r"line 2 has 2 columns where the rows before it have 3"),
    ("words.xyz", "# x y z\n0 0 0\n1 0 zero\n", r"line 3 is not numbers separated by spaces: '1 0 zero'"),
    # a European spreadsheet's export: the first row is data, not a header to drop
    ("comma.csv", "0,5;1;2\n1;0;0\n", r"line 1 is not numbers separated by semicolons.*decimal commas"),
    ("half.csv", "1.5,x,2\n1,2,3\n", r"line 1 is not numbers separated by commas"),
])
def test_a_text_row_that_is_not_numbers_is_named_by_its_line(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(FileFormatError, match=message) as info:
        read_points(path)
    assert "usecols" not in str(info.value)  # numpy's advice on its own API


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("cloud.obj", b"v 1 2 3", "unknown point-cloud format"),
        ("cloud.las", b"not a las file at all", "not a readable .las"),
        ("cloud.ply", b"ply\nformat nonsense\n", "not a readable .ply"),
        ("cloud.xyz", b"1 2\n3 4 five\n", "numbers"),
        ("cloud.xyz", b"", "no points"),
        ("cloud.npy", b"\x93NUMPY garbage", "not a readable .npy"),
    ],
)
def test_unreadable_files_name_the_file_and_formats(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(FileFormatError, match=message) as info:
        read_points(path)
    assert name in str(info.value)
    if "format" in message:
        assert all(s in str(info.value) for s in SUPPORTED_SUFFIXES)


def test_missing_file_and_wrong_shapes(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_points(tmp_path / "none.las")
    np.save(tmp_path / "flat.npy", np.zeros((4, 2)))
    with pytest.raises(FileFormatError, match="x, y, z"):
        read_points(tmp_path / "flat.npy")
    np.savez(tmp_path / "bad.npz", values=np.zeros(3))
    with pytest.raises(FileFormatError, match="'points'"):
        read_points(tmp_path / "bad.npz")


def test_load_points_reads_a_range_image_in_the_base_frame_and_a_cloud_as_it_is(tmp_path):
    # a range image .npz becomes its valid samples' points (one echo at 2 m straight ahead, level: x = 2 m
    # beyond the pivot); any other .npz is a point cloud
    ranges = np.array([[2.0, np.nan]])
    reasons = np.array([[Reason.OK, Reason.NO_ECHO]])
    image = RangeImage(ranges, reasons, beam_angles=np.radians([90.0, 91.0]), tilt_angles=[0.0],
                       timestamps=[0.0])
    image.save(tmp_path / "scan.npz")
    points, description = load_points(tmp_path / "scan.npz")
    np.testing.assert_allclose(points, [image.mount.pivot + [2.0, 0.0, 0.0]], rtol=0, atol=1e-12)
    assert description == "range image scan.npz (1 × 2)"
    cloud = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    write_points(tmp_path / "cloud.npz", cloud)
    points, description = load_points(tmp_path / "cloud.npz")
    np.testing.assert_array_equal(points, cloud)
    assert description == "point cloud cloud.npz (metres, assumed: .npz files carry no CRS)"
    with pytest.raises(FileFormatError, match="no such file"):
        load_points(tmp_path / "none.npz")
