"""Property tests of the commands on generated bad files: truncations, bit flips, empty files and wrong
extensions. Each run either succeeds (a flip can land in bytes no reader checks, such as a zip time stamp) and
writes loadable outputs, or exits 2 with one stderr line and leaves no output and no temporary file. Never a
traceback (exit 1), never a partial file."""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from terrain_rl.cli import main
from terrain_rl.costmap import CostMap
from terrain_rl.decision import build_costmap
from terrain_rl.io import write_points
from terrain_rl.rangeimage import ScanPlan
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import generate_terrain


@pytest.fixture(scope="module")
def good_files(tmp_path_factory):
    """One valid file of each kind the commands read."""
    folder = tmp_path_factory.mktemp("good")
    image = SimulatedLidar(generate_terrain(3, preset="lunar"), seed=3).scan(
        ScanPlan(lines=20, tilt_start_deg=-60, tilt_end_deg=-10))
    image.save(folder / "scan.npz")
    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(0, 4, 400), rng.uniform(0, 4, 400), rng.normal(0, 0.02, 400)])
    for suffix in (".las", ".ply", ".xyz", ".npy"):
        write_points(folder / f"cloud{suffix}", points)
    build_costmap(points, cells=8).save(folder / "map.npz")
    return {path.name: path.read_bytes() for path in folder.iterdir()}


def _corrupt(data: bytes, how: str, where: float, bit: int) -> bytes:
    if how == "empty":
        return b""
    position = min(int(where * len(data)), len(data) - 1)
    if how == "truncate":
        return data[:position]
    flipped = bytearray(data)
    flipped[position] ^= 1 << bit
    return bytes(flipped)


def _run(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, err.getvalue()


CORRUPTION = st.tuples(st.sampled_from(["empty", "truncate", "flip"]), st.floats(0.0, 1.0), st.integers(0, 7))
COMMANDS = {
    "costmap": lambda bad, out: ["costmap", str(bad), "-o", str(out / "m.npz"), "--figure", str(out / "m.png"),
                                 "--cells", "8"],
    "map": lambda bad, out: ["map", str(bad), "--pose", "0,0,0,0", "-o", str(out / "w.npz"), "--resolution", "0.5",
                             "--bounds=-1,-1,5,5"],
    "export": lambda bad, out: ["export", str(bad), "--format", "nav2", "-o", str(out / "exported")],
    "plan": lambda bad, out: ["plan", str(bad), "--start", "0.5,0.5", "--goal", "3,3", "--figure",
                              str(out / "p.png")],
}
INPUTS = {"costmap": ["scan.npz", "cloud.las", "cloud.ply", "cloud.xyz", "cloud.npy"],
          "map": ["scan.npz", "cloud.las", "cloud.ply"], "export": ["map.npz"], "plan": ["map.npz"]}


def _check(command: str, name: str, data: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        bad, out = folder / name, folder / "out"
        bad.write_bytes(data)
        code, err = _run(COMMANDS[command](bad, out))
        written = sorted(p.name for p in out.rglob("*")) if out.exists() else []
        if code == 0:
            for path in out.rglob("*.npz"):
                CostMap.load(path)
            assert not [n for n in written if n.endswith(".tmp") or n.startswith(".")], written
        else:
            assert code == 2, (command, name, code, err)
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith(f"terrain-rl {command}: error: "), err
            assert written == [], (command, name, written)


@pytest.mark.parametrize("command", ["costmap", "map"])
def test_a_scan_whose_array_header_is_damaged_exits_2(good_files, tmp_path, command):
    # a bit flip the property test below once drew: a byte of an array's .npy header damaged, which numpy's
    # header parser met with a tokenizer error of its own, not one of the errors it wraps
    with np.load(io.BytesIO(good_files["scan.npz"]), allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    stored = io.BytesIO()
    np.savez(stored, **arrays)  # stored, not deflated: the header's bytes lie in the file as they are
    raw = stored.getvalue()
    at = raw.index(b"False", raw.index(b"ranges.npy"))
    bad = tmp_path / "scan.npz"
    bad.write_bytes(raw[:at] + b"Fal{e" + raw[at + 5:])
    code, err = _run(COMMANDS[command](bad, tmp_path / "out"))
    assert code == 2, err
    assert err.strip().splitlines() == [err.strip()] and "corrupt or unreadable range image" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", sorted(COMMANDS))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(corruption=CORRUPTION, which=st.integers(0, 4))
def test_a_corrupt_input_exits_2_with_one_line_and_writes_nothing(good_files, command, corruption, which):
    name = INPUTS[command][which % len(INPUTS[command])]
    _check(command, name, _corrupt(good_files[name], *corruption))


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("source", ["scan.npz", "cloud.las", "cloud.ply", "map.npz"])
@pytest.mark.parametrize("suffix", [".npz", ".las", ".ply", ".xyz", ".npy", ".txt"])
def test_a_file_under_the_wrong_extension_exits_2_or_reads_as_what_it_is(good_files, command, source, suffix):
    if Path(source).suffix == suffix:
        return
    _check(command, f"renamed{suffix}", good_files[source])


def test_output_that_fails_late_leaves_no_map_behind(good_files, tmp_path, monkeypatch):
    """A figure that cannot be drawn must not leave the cost map it was to go with."""
    import terrain_rl.plotting as plotting

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plotting, "paper_panels", broken)
    (tmp_path / "scan.npz").write_bytes(good_files["scan.npz"])
    code, err = _run(["costmap", str(tmp_path / "scan.npz"), "-o", str(tmp_path / "out" / "m.npz"), "--figure",
                      str(tmp_path / "out" / "m.png")])
    assert code == 2 and "No space left" in err
    assert not (tmp_path / "out").exists() or list((tmp_path / "out").iterdir()) == []


def test_refused_export_options_create_no_folder(good_files, tmp_path):
    (tmp_path / "map.npz").write_bytes(good_files["map.npz"])
    for extra in (["--name", "../escape"], ["--name", "a/b"], ["--mode", "scale", "--image-format", "pgm"],
                  ["--occupied-thresh", "0.1"]):
        code, err = _run(["export", str(tmp_path / "map.npz"), "--format", "nav2", "-o", str(tmp_path / "new"),
                          *extra])
        assert code == 2 and len(err.strip().splitlines()) == 1, (extra, err)
        assert not (tmp_path / "new").exists() and not (tmp_path / "escape.yaml").exists()


def test_an_output_that_is_one_of_the_inputs_is_refused_and_the_input_kept(good_files, tmp_path):
    """``-o`` naming the file a command reads (directly, through ``..`` or a symbolic link) would replace the data
    with what is made from it: refused before any work, the input byte for byte as it was."""
    scan = tmp_path / "scan.npz"
    scan.write_bytes(good_files["scan.npz"])
    cloud = tmp_path / "cloud.npy"
    cloud.write_bytes(good_files["cloud.npy"])
    (tmp_path / "sub").mkdir()
    link = tmp_path / "link.npz"
    link.symlink_to(scan)
    cases = [["costmap", str(scan), "-o", str(scan)],
             ["costmap", str(link), "-o", str(scan)],
             ["map", str(scan), "-o", str(tmp_path / "sub" / ".." / "scan.npz")],
             ["classify", str(cloud), "-o", str(cloud.with_suffix(".npz")), "--model", "oakland-3class"]]
    for argv in cases[:3]:
        code, err = _run(argv)
        assert code == 2 and "is the input" in err and "another path" in err, (argv, err)
        assert scan.read_bytes() == good_files["scan.npz"]
    code, err = _run(cases[3])  # a different file (.npz beside .npy) is not the input: it is written
    assert code == 0, err
    labels = tmp_path / "labels.npz"
    labels.write_bytes(good_files["cloud.npy"])
    code, err = _run(["classify", str(labels), "-o", str(labels), "--model", "oakland-3class", "--format", "npy"])
    assert code == 2 and "is the input" in err and labels.read_bytes() == good_files["cloud.npy"], err
    code, err = _run(["scan", "--emulate", "-o", str(tmp_path / "s.npz"), "--map", str(tmp_path / "s.npz")])
    assert code == 2 and "--map" in err and not (tmp_path / "s.npz").exists(), err


@pytest.mark.parametrize(("command", "name", "says"), [
    ("costmap", "map.npz", ["a terrain_rl cost map", "terrain-rl plan", "terrain-rl export"]),
    ("classify", "map.npz", ["a terrain_rl cost map", "terrain-rl plan"]),
    ("evaluate", "scan.npz", ["a terrain_rl range image", "terrain-rl costmap"]),
])
def test_a_terrain_rl_file_where_a_point_cloud_belongs_is_named_for_what_it_is(good_files, tmp_path, command,
                                                                                 name, says):
    (tmp_path / name).write_bytes(good_files[name])
    (tmp_path / f"test_{name}").write_bytes(good_files[name])
    argv = {"costmap": ["costmap", str(tmp_path / name), "-o", str(tmp_path / "out.npz")],
            "classify": ["classify", str(tmp_path / name), "-o", str(tmp_path / "out.npz"), "--model",
                         "oakland-3class"],
            "evaluate": ["evaluate", "--train", str(tmp_path / name), "--test", str(tmp_path / f"test_{name}"),
                         "--labels", "asprs", "--json", str(tmp_path / "out.json")]}[command]
    code, err = _run(argv)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert all(text in err for text in says), err
    assert not (tmp_path / "out.npz").exists()


@pytest.mark.parametrize(("command", "name", "says"), [
    ("plan", "scan.npz", ["not a terrain_rl cost map", "a terrain_rl range image", "terrain-rl costmap"]),
    ("export", "scan.npz", ["not a terrain_rl cost map", "a terrain_rl range image", "terrain-rl costmap"]),
    ("plan", "points.npz", ["not a terrain_rl cost map", "a point cloud", "terrain-rl costmap"]),
    ("export-policy", "map.npz", ["not a terrain_rl policy weights file", "a terrain_rl cost map", "terrain-rl plan"]),
    ("plan", "other.npz", ["not a terrain_rl cost map", "arrays ['counts']"]),
])
def test_a_terrain_rl_file_where_another_belongs_is_named_for_what_it_is(good_files, tmp_path, command, name, says):
    path = tmp_path / name
    if name == "points.npz":
        np.savez(path, points=np.zeros((4, 3)))
    elif name == "other.npz":
        np.savez(path, counts=np.zeros(4))
    else:
        path.write_bytes(good_files[name])
    argv = {"plan": ["plan", str(path), "--start", "0,0", "--goal", "1,1"],
            "export": ["export", str(path), "--format", "nav2", "-o", str(tmp_path / "out")],
            "export-policy": ["export-policy", str(path), "-o", str(tmp_path / "out.onnx")]}[command]
    code, err = _run(argv)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert all(text in err for text in says), err
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.onnx").exists()
