"""``terrain-rl simulate`` writes a RangeImage that ``terrain-rl costmap`` reads; bad input is one line."""

import subprocess
import sys

import numpy as np

from terrain_rl import CostMap, RangeImage
from terrain_rl.cli import main
from terrain_rl.rangeimage import Reason


def test_simulate_then_costmap(tmp_path, capsys):
    scan = tmp_path / "scan.npz"
    rc = main(["simulate", "--preset", "lunar", "--seed", "3", "--size", "12", "-o", str(scan)])
    out = capsys.readouterr().out
    assert rc == 0 and "wrote" in out and "90 lines × 101 beams" in out
    image = RangeImage.load(scan)
    assert image.shape == (90, 101) and image.labels is not None
    assert image.meta["terrain"]["preset"] == "lunar" and image.meta["frame"] == "base"
    # every ray is an echo, no echo or out of range, as printed
    valid = int(image.valid.sum())
    no_echo = int((image.reasons == Reason.NO_ECHO).sum())
    out_of_range = int((image.reasons == Reason.OUT_OF_RANGE).sum())
    assert valid + no_echo + out_of_range == 90 * 101
    assert f"{valid} echoes, {no_echo} no echo, {out_of_range} out of range" in out
    rc = main(["costmap", str(scan), "-o", str(tmp_path / "map.npz"), "--cells", "50"])
    assert rc == 0
    cost = CostMap.load(tmp_path / "map.npz")
    # the 50 × 50 grid covers the scan: each echo is one point, binned, none outside, none dropped
    assert cost.grid.shape == (50, 50)
    assert cost.metadata["points_used"] == valid and cost.metadata["points_outside"] == 0
    assert np.any(cost.passable == 0) and np.any(cost.passable == 1)


def test_simulate_paper_configuration(tmp_path, capsys):
    rc = main(["simulate", "--preset", "office", "--paper", "--size", "8", "-o", str(tmp_path / "o.npz")])
    assert rc == 0
    assert RangeImage.load(tmp_path / "o.npz").shape == (360, 361)


def _run(*args):
    return subprocess.run([sys.executable, "-m", "terrain_rl.cli", "simulate", *args], capture_output=True,
                          text=True)


def test_bad_input_is_one_clear_line(tmp_path):
    out = str(tmp_path / "x.npz")
    cases = [
        (("--tilt-start", "-80", "-o", out), "-75° … 15°"),
        (("--fov", "180", "--resolution", "0.25", "-o", out), "allowed pairs are 180°/1°"),
        (("--size", "0", "-o", out), "size_m must be a positive"),
    ]
    for args, message in cases:
        result = _run(*args)
        assert result.returncode == 2
        assert message in result.stderr and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
