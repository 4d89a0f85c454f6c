"""The CMU Oakland .xyz_label_conf format and the label mappings that ship with the package."""

from pathlib import Path

import numpy as np
import pytest

from terrain_rl.classify.datasets import read_labelled
from terrain_rl.classify.labels import LabelMapping, shipped_mappings
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.io import read_points, write_points

DATA = Path(__file__).parent / "data" / "oakland"
AI = DATA / "oakland_part2_ai_crop.xyz_label_conf"
AJ = DATA / "oakland_part2_aj_crop.xyz_label_conf"


def _parse_by_hand(path):
    rows = [line.split() for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    return np.array([[float(v) for v in row[:3]] for row in rows]), np.array([int(row[3]) for row in rows]), \
        np.array([float(row[4]) for row in rows])


def test_an_oakland_file_reads_with_its_label_ids_and_confidences():
    cloud = read_points(AI)
    xyz, labels, confidence = _parse_by_hand(AI)
    np.testing.assert_array_equal(cloud.points, xyz)
    np.testing.assert_array_equal(cloud.fields["classification"], labels)
    np.testing.assert_array_equal(cloud.fields["confidence"], confidence)
    assert cloud.fields["classification"].dtype == np.int64 and len(cloud) == 4821


def test_an_oakland_file_round_trips(tmp_path):
    cloud = read_points(AJ)
    write_points(tmp_path / "again.xyz_label_conf", cloud.points, cloud.fields)
    again = read_points(tmp_path / "again.xyz_label_conf")
    np.testing.assert_array_equal(again.points, cloud.points)
    np.testing.assert_array_equal(again.fields["classification"], cloud.fields["classification"])


@pytest.mark.parametrize("text, message", [
    ("# header\n1 2 3 1200\n", "5 columns"),
    ("1 2 3 1200.5 2\n", "integers"),
    ("# only a header\n", "no points"),
    ("1 2 3 x 2\n", "x y z label_id confidence"),
])
def test_a_malformed_oakland_file_is_named_with_what_is_wrong(tmp_path, text, message):
    path = tmp_path / "bad.xyz_label_conf"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=message) as info:
        read_points(path)
    assert "bad.xyz_label_conf" in str(info.value)


def test_the_shipped_mappings_are_the_published_groupings():
    assert shipped_mappings() == ("asprs", "oakland-3class", "oakland-5class")
    three = LabelMapping.named("oakland-3class").mapping
    assert {c for c, n in three.items() if n == "linear"} == {1002, 1100, 1101, 1102, 1105}
    assert {c for c, n in three.items() if n == "scatter"} == {1004, 1300, 1301, 1304, 1306}
    assert {c for c, n in three.items() if n == "surface"} == set(range(1200, 1208)) | set(range(1400, 1413))
    five = LabelMapping.load("oakland-5class").mapping  # a bare name loads the shipped file too
    assert {c for c, n in five.items() if n == "pole_trunk"} == {1103, 1107, 1110, 1302, 1303}
    assert {c for c, n in five.items() if n == "facade"} == set(range(1400, 1414))
    assert {c for c, n in five.items() if n == "ground"} == set(range(1200, 1207))
    assert LabelMapping.named("asprs").mapping == LabelMapping.default().mapping


def test_an_unknown_mapping_name_lists_the_shipped_ones():
    with pytest.raises(InputError, match="asprs, oakland-3class, oakland-5class"):
        LabelMapping.named("oakland-7class")


def test_read_labelled_groups_an_oakland_file_by_a_mapping():
    points, names, mapped = read_labelled(AI, LabelMapping.named("oakland-3class"))
    codes = read_points(AI).fields["classification"]
    assert len(points) == len(codes) == len(names)
    wires = np.isin(codes, [1002, 1100, 1101, 1102, 1105])
    assert np.all(names[wires] == "linear") and wires.sum() == 47
    assert not mapped[codes == 1001].any()  # "undet" is left out


def test_a_mapping_that_leaves_a_training_class_empty_is_refused():
    codes = read_points(AI).fields["classification"]
    mapping = LabelMapping.named("oakland-3class")
    mapping.check_training(codes)
    no_wires = codes[~np.isin(codes, [1002, 1100, 1101, 1102, 1105])]
    with pytest.raises(InputError, match="linear have no points"):
        mapping.check_training(no_wires, source="ai without its wires")
