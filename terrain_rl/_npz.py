"""Reading terrain_rl's own versioned ``.npz`` files (cost maps, range images) with one set of error rules."""

from __future__ import annotations

import json
import tokenize
import zipfile
import zlib
from contextlib import contextmanager

import numpy as np

from .errors import FileFormatError

#: What numpy, zipfile and json raise on a truncated, corrupt or foreign file.
#: (zlib.error: a damaged deflate stream; NotImplementedError: a damaged header naming no known compression;
#: tokenize.TokenError: a damaged .npy header, which numpy, failing to read it as Python literals, retokenises
#: (version 1 and 2 headers) without catching what the tokeniser raises.)
CORRUPT_FILE_ERRORS = (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile, json.JSONDecodeError,
                       zlib.error, NotImplementedError, tokenize.TokenError)


#: What a NumPy archive (.npz: a zip file, empty or not) or array (.npy) begins with.
NUMPY_MAGICS = (b"PK\x03\x04", b"PK\x05\x06", b"\x93NUMPY")


def load_npz(path):
    """``np.load(path, allow_pickle=False)``, but a file that begins as no NumPy file does raises a ValueError that
    says so: numpy takes any such file for a pickle and answers with advice to load it unsafely, which no file
    terrain_rl reads should ever be (a pickle can run code)."""
    with open(path, "rb") as handle:
        head = handle.read(6)
    if head and not head.startswith(NUMPY_MAGICS):
        raise ValueError(f"not a NumPy .npz or .npy file (it begins {head!r})")
    return np.load(path, allow_pickle=False)


#: terrain_rl's own .npz files by their format tag: what each is, and which commands take it. Held here, below
#: every room, because each file's reader names the others when it is handed one (the tags are the writers'
#: constants, which this module may not import: tests/test_npz_files.py holds the two lists equal).
TERRAIN_RL_FILES = {
    "terrain_rl.costmap": "a terrain_rl cost map: plan on it with `terrain-rl plan` or export it with "
                          "`terrain-rl export`",
    "terrain_rl.range_image": "a terrain_rl range image: `terrain-rl costmap`, `map` and `classify` take it as "
                              "it is",
    "terrain_rl.policy-weights": "a terrain_rl policy weights file: `terrain-rl evaluate-policy` and "
                                 "`export-policy` take it",
    "terrain_rl.occupancy_grid": "a terrain_rl OccupancyGrid export (for ROS; `terrain-rl export` wrote it from "
                                 "a cost map, which is the file the other commands take)",
    "terrain_rl.costmap_2d": "a terrain_rl costmap_2d export (for Nav2; `terrain-rl export` wrote it from a cost "
                             "map, which is the file the other commands take)",
    "terrain_rl.classifier": "a terrain_rl classifier: `terrain-rl classify --model` takes it",
    "terrain_rl.boosted_classifier": "a terrain_rl boosted classifier: `terrain-rl classify --model` takes it",
    "terrain_rl.contextual_point_classifier": "a terrain_rl contextual point classifier: `terrain-rl classify "
                                              "--model` takes it",
}


def format_tag(data) -> str | None:
    """The format tag of an opened .npz (``__format__``, or a range image's ``format``), if it has one."""
    for key in ("__format__", "format"):
        if key in data.files:
            value = data[key]
            if value.shape == () and value.dtype.kind == "U":
                return str(value)
    return None


def describe_npz(data) -> str:
    """What an opened .npz is, for an error that names the file handed over in place of another."""
    tag = format_tag(data)
    if tag in TERRAIN_RL_FILES:
        return TERRAIN_RL_FILES[tag]
    if tag is not None:
        return f"a file of format {tag!r}"
    if "points" in data.files or {"x", "y", "z"} <= set(data.files):
        return "a point cloud: `terrain-rl costmap` builds a cost map of it"
    return f"an .npz of arrays {sorted(data.files)}"


@contextmanager
def read_versioned_npz(path, *, format_key: str, version_key: str, expected_format: str, max_version: int,
                       kind: str, writer: str):
    """Open ``path`` (never unpickling) and yield its arrays after checking its format tag and version.

    Any failure inside the ``with`` block as well — a missing array, bad JSON — becomes a
    :class:`FileFormatError` that names the file and the ``kind`` of file expected.
    """
    try:
        loaded = load_npz(path)
        if not hasattr(loaded, "files"):  # a bare .npy array, not an archive of named arrays
            raise FileFormatError(f"{path}: a single array, not a terrain_rl {kind} (expected an .npz written by "
                                  f"{writer})")
        with loaded as data:
            if format_key not in data.files or str(data[format_key]) != expected_format:
                raise FileFormatError(f"{path}: not a terrain_rl {kind} (expected an .npz written by {writer}); "
                                      f"it is {describe_npz(data)}")
            version = int(data[version_key])
            if version > max_version:
                raise FileFormatError(f"{path}: {kind} format version {version} is newer than this terrain_rl "
                                      f"reads ({max_version}); upgrade terrain_rl")
            yield data
    except FileFormatError:
        raise
    except FileNotFoundError as exc:
        raise FileFormatError(f"{path}: no such file") from exc
    except CORRUPT_FILE_ERRORS as exc:
        raise FileFormatError(f"{path}: corrupt or unreadable {kind} ({exc})") from exc
