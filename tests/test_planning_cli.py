import json
import os
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from planning_helpers import make_map

from terrain_rl.cli import main
from terrain_rl.planning import Inflation, plan_path
from terrain_rl.planning.export import OccupancyGrid, load_costmap_2d, load_nav2_map


def _map():
    passable = np.ones((40, 60))
    passable[0:30, 30] = 0
    return make_map(np.where(passable == 1, 0.1, 1.0), passable)


def write_map(tmp_path):
    path = tmp_path / "map.npz"
    _map().save(path)
    return path


def test_plan_smooth_prints_the_shortcut_path(tmp_path, capsys):
    path = write_map(tmp_path)
    printed = {}
    for flags in ([], ["--smooth"]):
        assert main(["plan", str(path), "--start", "0.5,0.5", "--goal", "5.5,0.5", "--inscribed-radius", "0.15",
                     "--inflation-radius", "0.3", *flags]) == 0
        lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line}
        printed[bool(flags)] = (float(lines["length"].split()[1]), float(lines["cost"].split()[1]), lines["length"])
    grid_plan = plan_path(_map(), (0.5, 0.5), (5.5, 0.5),
                          inflation=Inflation(inflation_radius=0.3, inscribed_radius=0.15))
    # shorter and cheaper round the same wall
    assert printed[True][0] < printed[False][0] and printed[True][1] < printed[False][1]
    assert "straight legs" in printed[True][2] and "cells" in printed[False][2]
    assert printed[False][:2] == (round(grid_plan.length, 3), round(grid_plan.cost, 3))


def test_plan_prints_length_cost_time_and_draws(tmp_path, capsys):
    path = write_map(tmp_path)
    rc = main(["plan", str(path), "--start", "0.5,0.5", "--goal", "5.5,0.5", "--inscribed-radius", "0.15",
               "--inflation-radius", "0.3", "--figure", str(tmp_path / "plan.png")])
    out = capsys.readouterr().out
    assert rc == 0
    lines = {line.split()[0]: line for line in out.splitlines() if line}
    length = float(lines["length"].split()[1])
    cost = float(lines["cost"].split()[1])
    # what the planner returns for the same map and options, to the printed 3 decimals
    planned = plan_path(_map(), (0.5, 0.5), (5.5, 0.5),
                        inflation=Inflation(inflation_radius=0.3, inscribed_radius=0.15))
    assert (length, cost) == (round(planned.length, 3), round(planned.cost, 3))
    # Between cell centres (0.55, 0.55) and (5.55, 0.55), around the wall (x = 3.05, rows 0 … 29): a centre within
    # 0.15 m of the top lethal centre (3.05, 2.95) is blocked, so the path crosses x = 3.05 at y ≥ 3.15 and is at
    # least 2 · |(2.5, 2.6)| long; every cell costs at least 0.1, so cost ≥ (1 + 5 · 0.1) · length.
    assert 2 * np.hypot(2.5, 2.6) <= length and cost >= 1.5 * length - 1e-3
    assert "ms planning" in lines["time"]
    assert (tmp_path / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_failure_and_bad_arguments(tmp_path, capsys):
    path = write_map(tmp_path)
    assert main(["plan", str(path), "--start", "0.5,0.5", "--goal", "50,0.5"]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "error: no plan (goal_off_map)" in err[0] and "no plan" not in captured.out
    assert main(["plan", str(path), "--start", "0.5;0.5", "--goal", "5,0.5"]) == 2
    assert "--start must be X,Y" in capsys.readouterr().err


def test_plan_with_a_goal_tolerance_ends_beside_a_blocked_goal(tmp_path, capsys):
    path = write_map(tmp_path)
    goal = ["--goal", "3.05,1.0"]  # on the wall
    common = ["plan", str(path), "--start", "0.5,0.5", "--inscribed-radius", "0.15", "--inflation-radius", "0.3"]
    assert main([*common, *goal]) == 2
    assert "goal_blocked" in capsys.readouterr().err
    assert main([*common, *goal, "--goal-tolerance", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "m from the goal (within the tolerance of 0.3 m)" in out
    assert main([*common, *goal, "--goal-tolerance", "-1"]) == 2
    assert "goal_tolerance must be a distance" in capsys.readouterr().err


def test_export_every_format(tmp_path, capsys):
    path = write_map(tmp_path)
    out = tmp_path / "out"
    for fmt in ("nav2", "occupancy", "costmap"):
        assert main(["export", str(path), "--format", fmt, "-o", str(out)]) == 0
    assert main(["export", str(path), "--format", "nav2", "--mode", "scale", "--name", "scaled", "-o", str(out)]) == 0
    assert load_nav2_map(out / "map.yaml").array[0, 30] == 100
    assert load_nav2_map(out / "scaled.yaml").array[0, 0] == 1 + (97 * (25 - 1)) // 251  # cost 0.1 → 25 → 10
    grid = OccupancyGrid.load(out / "map_occupancy.npz")
    assert grid.data.reshape(40, 60)[0, 30] == 100
    assert json.loads((out / "map_occupancy.json").read_text())["info"]["width"] == 60
    values, _ = load_costmap_2d(out / "map_costmap.npz")
    assert values[0, 30] == 254 and values[0, 0] == 25
    # -o naming the YAML, as map_server's yaml_filename does: the YAML there, its image beside it, no folder
    assert main(["export", str(path), "--format", "nav2", "-o", str(tmp_path / "site.yaml")]) == 0
    assert (tmp_path / "site.yaml").is_file() and (tmp_path / "site.pgm").is_file()
    assert load_nav2_map(tmp_path / "site.yaml").array[0, 30] == 100
    assert main(["export", str(path), "--format", "nav2", "-o", str(tmp_path / "b.yaml"), "--name", "c"]) == 2


@pytest.mark.parametrize("fmt, flags, says", [
    ("occupancy", ["--mode", "raw"], "--mode apply to --format nav2"),
    ("costmap", ["--occupied-thresh", "0.8", "--free-thresh", "0.1"], "--occupied-thresh, --free-thresh apply to"),
    ("occupancy", ["--image-format", "png"], "--image-format apply to --format nav2"),
    ("nav2", ["--frame-id", "odom"], "--frame-id applies to --format occupancy, mcap and rosbag2, not nav2"),
])
def test_an_export_option_another_format_would_not_read_is_refused(tmp_path, capsys, fmt, flags, says):
    path = write_map(tmp_path)
    assert main(["export", str(path), "--format", fmt, "-o", str(tmp_path / "out"), *flags]) == 2
    assert says in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_an_occupancy_export_carries_the_frame_it_is_given(tmp_path):
    path = write_map(tmp_path)
    assert main(["export", str(path), "--format", "occupancy", "-o", str(tmp_path / "out"), "--frame-id",
                 "odom"]) == 0
    assert json.loads((tmp_path / "out" / "map_occupancy.json").read_text())["frame_id"] == "odom"
    assert OccupancyGrid.load(tmp_path / "out" / "map_occupancy.npz").frame_id == "odom"
    assert main(["export", str(path), "--format", "occupancy", "-o", str(tmp_path / "plain")]) == 0
    assert OccupancyGrid.load(tmp_path / "plain" / "map_occupancy.npz").frame_id == "map"


def _signal_masks(pid) -> str:
    """The blocked and ignored signal masks of a process (Linux), for a failure message."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return "?"
    return " ".join(line.replace("\t", " ") for line in lines if line.startswith(("SigBlk", "SigIgn")))


def _as_from_a_shell():
    # a shell starts a command with SIGINT at its default and unblocked; a child inherits both from the test
    # process, where an earlier test's library may have left them otherwise
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_serve_answers_a_real_client_and_stops_on_sigint(tmp_path):
    path = write_map(tmp_path)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    process = subprocess.Popen(
        [sys.executable, "-m", "terrain_rl.cli", "serve", "--port", "0", "--source", f"file:{path}",
         "--maps-dir", str(tmp_path / "served"), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, preexec_fn=_as_from_a_shell)
    parent_masks, server_masks = _signal_masks("self"), "?"
    try:
        first = process.stdout.readline()
        assert "serving cost maps" in first, first + process.stderr.read()
        url = first.split(" at ")[1].split()[0]
        request = urllib.request.Request(url + "/scan", data=b"{}", method="POST")
        with urllib.request.urlopen(request, timeout=30) as response:
            assert json.loads(response.read())["map_id"] == 1
        body = json.dumps({"start": [0.5, 0.5], "goal": [5.5, 0.5], "inflation": None}).encode()
        with urllib.request.urlopen(urllib.request.Request(url + "/plan", data=body, method="POST"),
                                    timeout=30) as response:
            assert json.loads(response.read())["success"] is True
        assert len(list((tmp_path / "served").glob("costmap-*-000001.npz"))) == 1
    finally:
        server_masks = _signal_masks(process.pid)
        process.send_signal(signal.SIGINT)
        # communicate, not wait: it drains both pipes, so a server with more than a pipe's worth of output cannot
        # block writing it while we wait for it to exit
        try:
            out, err = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            out, err = process.communicate()
    assert process.returncode == 0, (f"exit {process.returncode}; stdout {out[-2000:]!r}; stderr {err[-4000:]!r}; "
                                     f"server {server_masks}; test process {parent_masks}")
    assert out.strip().endswith("stopped")


def test_serve_refuses_public_address_without_token(tmp_path):
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "serve", "--host", "0.0.0.0", "--port", "0",
                             "--maps-dir", str(tmp_path / "m")], capture_output=True, text=True, timeout=60,
                            env={k: v for k, v in os.environ.items() if k != "TERRAIN_RL_TOKEN"})
    assert result.returncode == 2
    assert "pass a token" in result.stderr and "Traceback" not in result.stderr


def test_a_failed_plan_says_what_to_do_about_it_in_the_commands_flags(tmp_path, capsys):
    passable = np.ones((40, 60))
    passable[0:30, 30] = 0  # a wall, open at the top
    passable[2, 2] = np.nan  # a cell no point fell in
    passable[34:39, 50] = passable[34:39, 54] = passable[34, 50:55] = passable[38, 50:55] = 0  # a walled-in yard
    path = tmp_path / "map.npz"
    make_map(np.where(passable == 1, 0.1, 1.0), passable).save(path)
    footprint = ["--inscribed-radius", "0.15", "--inflation-radius", "0.3"]

    def error(*flags):
        assert main(["plan", str(path), *footprint, *flags]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1
        return lines[0]

    assert "inside the map's extent" in error("--start", "0.5,0.5", "--goal", "50,0.5")
    unseen = error("--start", "0.25,0.25", "--goal", "5.5,0.5")  # the cell (2, 2)
    assert "start_blocked" in unseen and "--unknown free" in unseen and "goal-tolerance" not in unseen
    assert main(["plan", str(path), *footprint, "--start", "0.25,0.25", "--goal", "5.5,0.5", "--unknown", "free"]) == 0
    on_wall = error("--start", "0.5,0.5", "--goal", "3.05,1.0")
    assert "pick a passable goal" in on_wall and "--goal-tolerance" in on_wall
    beside_wall = error("--start", "2.95,1.0", "--goal", "0.5,0.5")  # one cell from the wall, inside 0.15 m
    assert "inscribed radius" in beside_wall and "--no-inflation" in beside_wall and "tolerance" not in beside_wall
    walled_in = error("--start", "0.5,0.5", "--goal", "5.25,3.65")
    assert "no_path" in walled_in and "wall the goal off" in walled_in
    capsys.readouterr()
