"""Label mappings from a file's class codes (ASPRS LAS classification, Oakland label ids) to class names.

A mapping file is JSON or YAML: ``{"2": "ground", "3": "vegetation", "4": "vegetation", "5": "vegetation",
"6": "building"}``. Codes it does not name (noise, unclassified, water …) are left out of training and testing.

Three ship with the package (``LabelMapping.named`` or a ``LabelMapping.load`` of the bare name), in
``terrain_rl/classify/mappings/``:

* ``asprs``: ASPRS LAS ground (2), vegetation (3, 4, 5), building (6);
* ``oakland-3class``: Vandapel's geometric classes on the CMU Oakland label ids: scatter (1004, 1300, 1301,
  1304, 1306), linear (1002, 1100, 1101, 1102, 1105), surface (1200–1207, 1400–1412);
* ``oakland-5class``: Munoz et al.'s classes: wire (1100–1102, 1105), pole_trunk (1103, 1107, 1110, 1302,
  1303), facade (1400–1413), ground (1200–1206), vegetation (1300, 1301, 1305, 1306).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, InputError

#: The default ASPRS mapping: ground, vegetation (low, medium, high), building.
ASPRS_DEFAULT = {2: "ground", 3: "vegetation", 4: "vegetation", 5: "vegetation", 6: "building"}
#: The folder of the mappings that ship with the package.
MAPPINGS_DIR = Path(__file__).parent / "mappings"


class LabelMapping:
    """Class code → class name."""

    def __init__(self, mapping: dict):
        if not mapping:
            raise InputError("a label mapping must name at least one class code")
        self.mapping = {}
        for code, name in mapping.items():
            try:
                key = int(code)
            except (TypeError, ValueError):
                raise InputError(f"label mapping keys must be integer class codes, got {code!r}") from None
            if not isinstance(name, str) or not name:
                raise InputError(f"label mapping values must be class names, got {name!r} for code {code}")
            self.mapping[key] = name

    @classmethod
    def default(cls) -> LabelMapping:
        return cls(ASPRS_DEFAULT)

    @classmethod
    def named(cls, name: str) -> LabelMapping:
        """One of the mappings that ship with the package (``asprs``, ``oakland-3class``, ``oakland-5class``)."""
        path = MAPPINGS_DIR / f"{name}.json"
        if not path.is_file():
            raise InputError(f"no shipped label mapping {name!r}; choose one of {', '.join(shipped_mappings())} "
                             "or give a .json/.yaml mapping file")
        return cls.load(path)

    @classmethod
    def load(cls, path) -> LabelMapping:
        """Read a JSON (.json) or YAML (.yaml/.yml) mapping file, or a shipped mapping by its bare name."""
        if isinstance(path, str) and path in shipped_mappings():
            return cls.named(path)
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            hint = "" if path.suffix else f"; or name a shipped mapping: {', '.join(shipped_mappings())}"
            raise FileFormatError(f"{path}: cannot read the label mapping ({exc}){hint}") from exc
        try:
            if path.suffix.lower() in (".yaml", ".yml"):
                import yaml

                data = yaml.safe_load(text)
            else:
                data = json.loads(text)
        except Exception as exc:  # json and yaml each have their own error types
            raise FileFormatError(f"{path}: not a valid label mapping ({type(exc).__name__}: {exc})") from exc
        if not isinstance(data, dict):
            raise FileFormatError(f"{path}: a label mapping is an object of code → class name")
        try:
            return cls(data)
        except InputError as exc:
            raise FileFormatError(f"{path}: {exc}") from exc

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(sorted(set(self.mapping.values())))

    def apply(self, codes, source: str = "the data"):
        """(names (N,) object array, mask of mapped points). Raises if no named code occurs in ``codes``."""
        codes = np.asarray(codes).astype(np.int64)
        names = np.full(codes.shape, "", dtype=object)
        mapped = np.zeros(codes.shape, dtype=bool)
        for code, name in self.mapping.items():
            hit = codes == code
            names[hit] = name
            mapped |= hit
        if not mapped.any():
            present = sorted(int(c) for c in np.unique(codes))
            raise InputError(f"the label mapping names the classes {sorted(self.mapping)}, but {source} has only "
                             f"the classes {present}; none of them is mapped — fix the mapping")
        return names, mapped

    def to_dict(self) -> dict:
        return {str(k): v for k, v in self.mapping.items()}

    def check_training(self, codes, source: str = "the training data") -> None:
        """Refuse a mapping that leaves one of its classes without a single training point: a classifier cannot
        learn a class it has never seen, and would silently never predict it."""
        present = set(int(c) for c in np.unique(np.asarray(codes).astype(np.int64)))
        empty = [name for name in self.names if not any(code in present for code, n in self.mapping.items()
                                                        if n == name)]
        if empty:
            raise InputError(f"the label mapping's class(es) {', '.join(empty)} have no points in {source}; add "
                             "training files that contain them, or drop them from the mapping")


def shipped_mappings() -> tuple[str, ...]:
    """The names of the mappings that ship with the package."""
    return tuple(sorted(p.stem for p in MAPPINGS_DIR.glob("*.json")))
