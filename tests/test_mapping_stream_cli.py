"""The world map fed line by line from the drivers (emulated LMS200 + tilt unit on ptys), and `terrain-rl map`."""

import math
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from terrain_rl import CostMap
from terrain_rl.cli import main
from terrain_rl.drivers.emulate import emulated_scan
from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.io import write_points
from terrain_rl.mapping import TerrainMap
from terrain_rl.mapping.stream import LineFuser
from terrain_rl.rangeimage import Mount, Pose, ScanPlan, to_points
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import generate_terrain

PLAN = ScanPlan(lines=24, tilt_start_deg=-60, tilt_end_deg=10, fov_deg=100, resolution_deg=1.0)
GRID = GridSpec(origin=(-2.0, -10.0), resolution=0.2, shape=(100, 60))


def test_lines_fused_as_they_arrive_equal_the_whole_image_fused_afterwards(tmp_path):
    terrain = generate_terrain(2, size_m=20.0, preset="lunar")
    pose = Pose(x=0.0, y=0.0, z=0.0, yaw=0.0)
    streamed = TerrainMap(GRID)
    fuser = LineFuser(streamed, Mount(), np.radians(PLAN.beam_angles_deg()), pose)
    image = emulated_scan(PLAN, SimulatedLidar(terrain, seed=2), seed=2, out_dir=tmp_path, on_line=fuser)
    assert fuser.lines == PLAN.lines and fuser.points == int(image.valid.sum())
    image.pose = pose
    whole = TerrainMap(GRID)
    whole.integrate_image(image)
    np.testing.assert_array_equal(streamed.count, whole.count)
    np.testing.assert_allclose(streamed.stats().mean[streamed.count.reshape(GRID.shape) > 0],
                               whole.stats().mean[whole.count.reshape(GRID.shape) > 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(streamed.upper, whole.upper, rtol=0, atol=1e-9)
    assert np.isfinite(streamed.upper).sum() > 100  # the no-echo beams and the echoes' rays were walked


def test_a_line_callback_that_fails_stops_the_scan_and_keeps_the_recorded_lines(tmp_path):
    seen = []

    def fails_on_the_fifth(line):
        seen.append(line.line)
        if len(seen) == 5:
            raise InputError("the map refused line 5")

    terrain = generate_terrain(2, size_m=20.0, preset="lunar")
    with pytest.raises(InputError, match="refused line 5"):
        emulated_scan(PLAN, SimulatedLidar(terrain, seed=2), seed=2, out_dir=tmp_path, on_line=fails_on_the_fifth)
    from terrain_rl.drivers.acquisition import read_record

    _, records = read_record(tmp_path / "scan.lines")
    assert [r[1] for r in records] == [0, 1, 2, 3, 4] and seen == [0, 1, 2, 3, 4]


def test_a_line_fuser_needs_a_pose():
    with pytest.raises(InputError, match="Pose"):
        LineFuser(TerrainMap(GRID), Mount(), np.radians(PLAN.beam_angles_deg()), None)


def _two_images(tmp_path):
    terrain = generate_terrain(5, size_m=20.0, preset="lunar")
    paths = []
    for k, (x, yaw) in enumerate(((0.0, 0.0), (2.0, 0.4))):
        image = SimulatedLidar(terrain, pose=(x, 0.0, yaw), seed=k).scan(PLAN)
        image.save(tmp_path / f"scan{k}.npz")
        paths.append(tmp_path / f"scan{k}.npz")
    return terrain, paths


def test_map_command_fuses_range_images_and_point_clouds_and_draws_the_visibility(tmp_path, capsys):
    terrain, paths = _two_images(tmp_path)
    from terrain_rl.rangeimage import RangeImage

    second = RangeImage.load(paths[1])
    write_points(tmp_path / "cloud.npy", to_points(second))  # the second scan again, as a base-frame cloud
    pose = second.pose
    rc = main(["map", str(paths[0]), str(paths[1]), "-o", str(tmp_path / "w.npz"), "--resolution", "0.25",
               "--bounds=-2,-8,12,8", "--figure", str(tmp_path / "w.png")])
    assert rc == 0
    both = CostMap.load(tmp_path / "w.npz")
    assert both.grid.shape == (64, 56) and both.grid.resolution == 0.25
    assert {"visibility", "upper_bound", "max_height", "elevation_std", "certainty"} <= set(both.layers)
    assert Image.open(tmp_path / "w.png").size == (1980, 1100)  # six panels, 18 × 10 in at 110 dpi
    pose_text = f"{pose.x},{pose.y},{pose.z},{math.degrees(pose.yaw)}"
    rc = main(["map", str(paths[0]), str(tmp_path / "cloud.npy"), "--pose", "0,0,0,0", "--pose", pose_text,
               "-o", str(tmp_path / "w2.npz"), "--resolution", "0.25", "--bounds=-2,-8,12,8"])
    assert rc == 0
    mixed = CostMap.load(tmp_path / "w2.npz")
    # the same points either way; the cloud's rays start at the mount's pivot, so the walk may differ a little
    np.testing.assert_array_equal(mixed["certainty"], both["certainty"])
    out = capsys.readouterr().out
    assert "2 scans fused on 64 × 56 cells of 0.25 m" in out
    # the lethal cells no point fell in (an obstacle's hidden side, a deep shadow) are counted apart: guesses
    decision = [line for line in out.splitlines() if line.startswith("decision")]
    lethal = both.passable == 0
    unseen = int((lethal & (both["visibility"] < 2)).sum())
    assert 0 < unseen < lethal.sum()
    assert decision[0] == (f"decision    {int((both.passable == 1).sum())} passable, {int(lethal.sum())} lethal "
                           f"({unseen} of them unseen ground: the hidden side of an obstacle, or a shadow deeper "
                           f"than a step), {int(np.isnan(both.passable).sum())} unknown")


@pytest.mark.parametrize("extra, message", [
    (["--pose", "0,0,0,0"], "once per INPUT"),
    (["--pose", "0,0,0"], None),
    (["--bounds", "5,0,1,1"], "XMAX > XMIN"),
    (["--resolution", "-1"], "positive"),
])
def test_map_command_refuses_bad_arguments_in_one_line(tmp_path, extra, message):
    _, paths = _two_images(tmp_path)
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "map", str(paths[0]), str(paths[1]),
                             "-o", str(tmp_path / "w.npz"), *extra], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    if message:
        assert message in result.stderr
    assert not (tmp_path / "w.npz").exists()


def test_map_command_needs_a_pose_for_a_point_cloud_among_range_images(tmp_path):
    _, paths = _two_images(tmp_path)
    write_points(tmp_path / "cloud.npy", np.random.default_rng(0).uniform(0, 5, (500, 3)))
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "map", str(paths[0]), str(tmp_path / "cloud.npy"),
                             "-o", str(tmp_path / "w.npz")], capture_output=True, text=True)
    assert result.returncode == 2 and "--pose" in result.stderr and "cloud.npy" in result.stderr


def test_map_command_takes_point_clouds_without_poses_as_survey_tiles(tmp_path):
    """Clouds with no --pose and no range image are tiles already in the world frame: binned, no rays."""
    write_points(tmp_path / "cloud.npy", np.random.default_rng(0).uniform(0, 5, (500, 3)))
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "map", str(tmp_path / "cloud.npy"), "-o",
                             str(tmp_path / "w.npz"), "--resolution", "0.5"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "1 tiles mapped on" in result.stdout and "500 fused" in result.stdout
    assert CostMap.load(tmp_path / "w.npz")["certainty"].sum() == 500


@pytest.mark.parametrize("how", ["same name", "relative path", "symbolic link", "survey tile"])
def test_map_command_refuses_a_file_given_twice(tmp_path, monkeypatch, how):
    """Fused twice, a scan's points would count twice: cells would cross the decision's point minimum."""
    _, paths = _two_images(tmp_path)
    first, again = str(paths[0]), str(paths[0])
    if how == "relative path":
        monkeypatch.chdir(tmp_path)
        again = paths[0].name
    elif how == "symbolic link":
        (tmp_path / "link.npz").symlink_to(paths[0])
        again = str(tmp_path / "link.npz")
    elif how == "survey tile":
        write_points(tmp_path / "tile.npy", np.random.default_rng(0).uniform(0, 5, (500, 3)))
        first = again = str(tmp_path / "tile.npy")
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "map", first, str(paths[1]), again,
                             "-o", str(tmp_path / "w.npz")] if how != "survey tile" else
                            [sys.executable, "-m", "terrain_rl.cli", "map", first, again, "-o",
                             str(tmp_path / "w.npz")], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "is the same file as" in result.stderr and "give each scan once" in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "w.npz").exists()


def test_scan_command_fuses_the_lines_into_a_world_map_as_they_arrive(tmp_path, capsys):
    rc = main(["scan", "--emulate", "--lines", "12", "--tilt-start", "-60", "--tilt-end", "0", "-o",
               str(tmp_path / "s.npz"), "--map", str(tmp_path / "w.npz"), "--pose", "1,2,0,90", "--no-progress"])
    assert rc == 0
    world = CostMap.load(tmp_path / "w.npz")
    from terrain_rl.rangeimage import RangeImage

    image = RangeImage.load(tmp_path / "s.npz")
    assert image.pose == Pose(x=1.0, y=2.0, z=0.0, yaw=math.radians(90.0))  # the image carries where it was taken
    again = TerrainMap(world.grid)
    again.integrate_image(image)
    np.testing.assert_array_equal(world["certainty"], again.count.reshape(world.grid.shape))
    assert "12 lines fused as they arrived" in capsys.readouterr().out
