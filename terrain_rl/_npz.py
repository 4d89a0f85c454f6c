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


@contextmanager
def read_versioned_npz(path, *, format_key: str, version_key: str, expected_format: str, max_version: int,
                       kind: str, writer: str):
    """Open ``path`` (never unpickling) and yield its arrays after checking its format tag and version.

    Any failure inside the ``with`` block as well — a missing array, bad JSON — becomes a
    :class:`FileFormatError` that names the file and the ``kind`` of file expected.
    """
    try:
        loaded = np.load(path, allow_pickle=False)
        if not hasattr(loaded, "files"):  # a bare .npy array, not an archive of named arrays
            raise FileFormatError(f"{path}: a single array, not a terrain_rl {kind} (expected an .npz written by "
                                  f"{writer})")
        with loaded as data:
            if format_key not in data.files or str(data[format_key]) != expected_format:
                raise FileFormatError(f"{path}: not a terrain_rl {kind} (expected an .npz written by {writer})")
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
