"""Label mappings from a file's class codes (ASPRS LAS classification) to the classifier's class names.

A mapping file is JSON or YAML: ``{"2": "ground", "3": "vegetation", "4": "vegetation", "5": "vegetation",
"6": "building"}``. Codes it does not name (noise, unclassified, water …) are left out of training and testing.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, InputError

#: The default ASPRS mapping: ground, vegetation (low, medium, high), building.
ASPRS_DEFAULT = {2: "ground", 3: "vegetation", 4: "vegetation", 5: "vegetation", 6: "building"}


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
    def load(cls, path) -> LabelMapping:
        """Read a JSON (.json) or YAML (.yaml/.yml) mapping file."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise FileFormatError(f"{path}: cannot read the label mapping ({exc})") from exc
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
