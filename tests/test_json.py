"""The one JSON fallback: numpy values and paths become plain JSON, anything else is refused."""

import json
from pathlib import Path

import numpy as np
import pytest

from terrain_rl import CostMap, GridSpec
from terrain_rl._json import json_default


def test_numpy_values_and_paths_become_plain_json():
    document = {"count": np.int64(3), "share": np.float32(0.5), "flag": np.bool_(True),
                "cells": np.arange(4).reshape(2, 2), "file": Path("maps") / "a.npz"}
    assert json.loads(json.dumps(document, default=json_default)) == {
        "count": 3, "share": 0.5, "flag": True, "cells": [[0, 1], [2, 3]], "file": str(Path("maps") / "a.npz")}


def test_anything_else_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match="set.*not JSON-serialisable"):
        json.dumps({"a": {1, 2}}, default=json_default)


def test_cost_map_metadata_goes_through_it(tmp_path):
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(1, 2))
    cost_map = CostMap(grid, {"cost": [[0.0, 1.0]], "passable": [[1.0, 0.0]]},
                       {"points": np.int32(7), "source": tmp_path / "scan.npz"})
    cost_map.save(tmp_path / "map.npz")
    loaded = CostMap.load(tmp_path / "map.npz")
    assert loaded.metadata["points"] == 7 and loaded.metadata["source"] == str(tmp_path / "scan.npz")
