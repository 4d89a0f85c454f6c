"""Point clouds in and out: ``.npy``, ``.npz``, ``.xyz``/``.csv``/``.txt``, ``.ply``, ``.las``/``.laz`` and the CMU
Oakland dataset's ``.xyz_label_conf`` (its label ids as ``classification``).

:func:`read_points` returns a :class:`PointCloud`: the (N, 3) float64 coordinates plus whatever per-point
fields the file has (``classification`` and ``intensity`` for LAS, any extra PLY vertex properties or
``.npz`` arrays). :func:`write_points` writes the same formats back. Coordinates are kept in float64
throughout, so projected LAS coordinates (10^5–10^6 m) lose nothing. :func:`load_points` is what the commands
and the service read an input with: a point cloud, or a range image ``.npz`` turned into base-frame points.
"""

from __future__ import annotations

import dataclasses
import io as _io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._atomic import atomic_path
from ._npz import CORRUPT_FILE_ERRORS, describe_npz, load_npz
from .crs import Units, las_units, units_option
from .errors import FileFormatError, InputError
from .grid import as_points
from .rangeimage import RANGE_IMAGE_FORMAT, RangeImage, to_points

TEXT_SUFFIXES = (".xyz", ".csv", ".txt")
#: The CMU Oakland 3-D point cloud files: ``x y z label_id confidence`` per line, ``#`` header lines.
OAKLAND_SUFFIX = ".xyz_label_conf"
SUPPORTED_SUFFIXES = (".npy", ".npz", *TEXT_SUFFIXES, OAKLAND_SUFFIX, ".ply", ".las", ".laz")
_SUPPORTED = ", ".join(SUPPORTED_SUFFIXES)


@dataclass
class PointCloud:
    """Points (N, 3) in metres and optional per-point fields of length N; ``units`` says what the file's
    coordinates were in and how they became metres (see :mod:`terrain_rl.crs`)."""

    points: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    units: Units = field(default_factory=Units)

    def __post_init__(self):
        self.points = as_points(self.points)
        for name, values in self.fields.items():
            if len(values) != len(self.points):
                raise InputError(f"field {name!r} has {len(values)} values for {len(self.points)} points")

    def __len__(self) -> int:
        return len(self.points)


def _suffix(path: Path) -> str:
    return path.suffix.lower()


#: The names ``--format`` takes: a reader chosen by name instead of by the file's extension.
FORMATS = tuple(s.lstrip(".") for s in SUPPORTED_SUFFIXES)


def read_points(path, units: str | None = None, format: str | None = None) -> PointCloud:  # noqa: A002
    """Read a point cloud, choosing the reader by file extension, with its coordinates in metres.

    A LAS/LAZ file's coordinates are converted from the linear units its CRS states (feet, US survey feet, …);
    other formats, and LAS files that state no CRS, are taken as metres. ``units`` (``"m"``, ``"ft"``,
    ``"us-ft"``) overrides what the file says. ``cloud.units.describe()`` says which applied.

    Raises :class:`FileFormatError` naming the file and the supported formats when the extension is unknown,
    the file is missing, or its content does not parse as the format its name claims. ``format`` (one of
    :data:`FORMATS`, e.g. ``"xyz"``) reads the file as that format whatever its extension.
    """
    override = units_option(units)
    path = Path(path)
    if format is not None and format.lower().lstrip(".") not in FORMATS:
        raise InputError(f"--format must be one of {', '.join(FORMATS)}, got {format!r}")
    suffix = "." + format.lower().lstrip(".") if format is not None else _suffix(path)
    if suffix not in SUPPORTED_SUFFIXES:
        raise FileFormatError(f"{path}: unknown point-cloud format {suffix or '(no extension)'}; "
                              f"supported formats are {_SUPPORTED} (--format xyz|csv|… reads a file under "
                              "another name)")
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file")
    reader = {".npy": _read_npy, ".npz": _read_npz, ".ply": _read_ply, ".las": _read_las, ".laz": _read_las,
              OAKLAND_SUFFIX: _read_oakland}
    try:
        cloud = reader.get(suffix, _read_text)(path)
    except (FileFormatError, InputError):
        raise
    except Exception as exc:  # every third-party parser has its own error types; name the file instead
        raise FileFormatError(f"{path}: not a readable {suffix} point cloud ({type(exc).__name__}: {exc}); "
                              f"supported formats are {_SUPPORTED}") from exc
    if suffix not in (".las", ".laz"):
        cloud.units = Units(source=f"assumed: {suffix} files carry no CRS")
    if override is not None and override != cloud.units:  # the reader converted by the file's own units
        stated = cloud.units
        cloud.points = cloud.points * (np.array([override.horizontal_m] * 2 + [override.vertical_m])
                                       / np.array([stated.horizontal_m] * 2 + [stated.vertical_m]))
        # the CRS stays only if --units agrees with its unit: otherwise the file's CRS is what is in doubt
        agrees = override.horizontal_m == stated.horizontal_m
        cloud.units = dataclasses.replace(override, epsg=stated.epsg, wkt=stated.wkt) if agrees else override
    return cloud


def load_points(path, units: str | None = None, format: str | None = None) -> tuple[np.ndarray, str]:  # noqa: A002
    """Points (N, 3) in metres from a point-cloud file (see :func:`read_points` for ``units``), or from a range
    image ``.npz`` (:meth:`RangeImage.save`), converted with :func:`~terrain_rl.rangeimage.to_points` in the
    base frame.

    Returns ``(points, description)``, the description naming the file, what it held and its units.
    """
    cloud, description = load_cloud(path, units=units, format=format)
    return cloud.points, description


def load_cloud(path, units: str | None = None, format: str | None = None) -> tuple[PointCloud, str]:  # noqa: A002
    """:func:`load_points` with the cloud's per-point fields kept (a range image's cloud has none)."""
    path = Path(path)
    if format is None and is_range_image(path):
        if units not in (None, "m"):
            raise InputError(f"{path} is a range image, whose ranges are metres; --units applies to point "
                             "clouds")
        image = RangeImage.load(path)
        return PointCloud(to_points(image)), f"range image {path.name} ({image.shape[0]} × {image.shape[1]})"
    cloud = read_points(path, units=units, format=format)
    return cloud, f"point cloud {path.name} ({cloud.units.describe()})"


def is_range_image(path) -> bool:
    """Whether ``path`` is a range image ``.npz`` (:meth:`RangeImage.save`) rather than a point cloud; raises
    :class:`FileFormatError` for an ``.npz`` that cannot be opened."""
    path = Path(path)
    if _suffix(path) != ".npz" or not path.is_file():
        return False
    try:
        with load_npz(path) as data:
            return "format" in data.files and str(data["format"]) == RANGE_IMAGE_FORMAT
    except CORRUPT_FILE_ERRORS as exc:
        raise FileFormatError(f"{path}: an empty, truncated or corrupt .npz ({type(exc).__name__}: {exc}); "
                              "write it again, or give the original point cloud or range image") from exc


def _columns_to_cloud(path: Path, array: np.ndarray) -> PointCloud:
    if array.ndim != 2 or array.shape[1] < 3:
        raise FileFormatError(f"{path}: expected rows of at least x, y, z, got an array of shape {array.shape}")
    return PointCloud(array[:, :3].astype(np.float64), {})


def _read_npy(path: Path) -> PointCloud:
    try:
        array = load_npz(path)
    except ValueError as exc:
        if "pickle" in str(exc):
            raise FileFormatError(f"{path}: holds pickled objects, which are never loaded; save a plain "
                                  "(N, 3) float array") from exc
        raise FileFormatError(f"{path}: not a readable .npy point cloud ({exc}); supported formats are "
                              f"{_SUPPORTED}") from exc
    return _columns_to_cloud(path, np.asarray(array, dtype=np.float64))


def _what_npz_is(data) -> str:
    """What a terrain_rl file read as a point cloud holds instead, and where it goes."""
    return f"this .npz is not a point cloud: it is {describe_npz(data)}"


def _read_npz(path: Path) -> PointCloud:
    with load_npz(path) as data:
        files = data.files
        if "points" in files:
            points = data["points"]
        elif {"x", "y", "z"} <= set(files):
            points = np.stack([data["x"], data["y"], data["z"]], axis=1)
        elif "__format__" in files or "format" in files:
            raise FileFormatError(f"{path}: {_what_npz_is(data)}")
        else:
            raise FileFormatError(f"{path}: an .npz point cloud needs an array 'points' (N, 3) or arrays x, y, z; "
                                  f"found {files}")
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise FileFormatError(f"{path}: 'points' must have shape (N, 3), got {points.shape}")
        fields = {name: data[name] for name in files
                  if name not in ("points", "x", "y", "z") and data[name].shape[:1] == (len(points),)}
    return PointCloud(points, fields)


def _read_oakland(path: Path) -> PointCloud:
    """An Oakland ``.xyz_label_conf`` file: its label ids become ``classification``, and ``confidence`` is kept
    (2 marks ground truth)."""
    text = path.read_text(encoding="utf-8", errors="strict")
    if not any(line.strip() and not line.lstrip().startswith("#") for line in text.splitlines()):
        raise FileFormatError(f"{path}: the file holds no points")
    try:
        array = np.loadtxt(_io.StringIO(text), comments="#", ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise FileFormatError(f"{path}: an Oakland .xyz_label_conf file has rows 'x y z label_id confidence' "
                              f"({exc})") from exc
    if array.shape[1] != 5:
        raise FileFormatError(f"{path}: an Oakland .xyz_label_conf file has 5 columns (x y z label_id "
                              f"confidence), this one has {array.shape[1]}")
    labels = array[:, 3]
    if not np.all(np.isfinite(labels)) or np.any(labels != np.round(labels)):
        raise FileFormatError(f"{path}: the label ids (4th column) must be integers")
    return PointCloud(array[:, :3], {"classification": labels.astype(np.int64),
                                     "confidence": array[:, 4]})


#: Column separators a text cloud may use, by the name an error calls them (whitespace when none of them).
#: Semicolons first: a file with both separates by semicolons and writes decimal commas.
TEXT_DELIMITERS = {";": "semicolons", ",": "commas", "\t": "tabs"}


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _first_bad_row(numbered, split, separated: str) -> str:
    """Where a text cloud stops being rows of numbers, as an error names it (numpy's own message offers its API)."""
    width = None
    for lineno, line in numbered:
        values = split(line)
        if not all(_is_number(v) for v in values):
            return (f"line {lineno} is not numbers separated by {separated}: {line.strip()[:60]!r}" +
                    ("; decimal commas are not read, write decimal points" if separated == "semicolons" and ","
                     in line else ""))
        if width is None:
            width = len(values)
        elif len(values) != width:
            return f"line {lineno} has {len(values)} columns where the rows before it have {width}"
    return f"rows must be numbers separated by {separated}"


def _read_text(path: Path) -> PointCloud:
    text = path.read_text(encoding="utf-8", errors="strict")
    numbered = [(k, line) for k, line in enumerate(text.splitlines(), start=1)
                if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise FileFormatError(f"{path}: the file holds no points")
    head = " ".join(line for _, line in numbered[:2])
    delimiter = next((d for d in TEXT_DELIMITERS if d in head), None)
    separated = TEXT_DELIMITERS.get(delimiter, "spaces")

    def split(line):
        return [v.strip() for v in (line.split(delimiter) if delimiter else line.split())]

    header = None
    first = split(numbered[0][1])
    if not any(_is_number(v) for v in first):  # a header names every column; a row with one number is data
        header = [h.strip().strip('"').lower() for h in first]
        numbered = numbered[1:]
        if not numbered:
            raise FileFormatError(f"{path}: the file has a header but no points") from None
    try:
        array = np.loadtxt(_io.StringIO("\n".join(line for _, line in numbered)), delimiter=delimiter, ndmin=2,
                           dtype=np.float64)
    except ValueError:
        raise FileFormatError(f"{path}: {_first_bad_row(numbered, split, separated)}") from None
    if header is None:
        return _columns_to_cloud(path, array)
    if len(header) != array.shape[1]:
        raise FileFormatError(f"{path}: the header names {len(header)} columns, rows have {array.shape[1]}")
    try:
        xyz = [header.index(axis) for axis in ("x", "y", "z")]
    except ValueError:
        if array.shape[1] < 3:
            raise FileFormatError(f"{path}: need x, y, z columns, header is {header}") from None
        xyz = [0, 1, 2]
    fields = {name: array[:, i] for i, name in enumerate(header) if i not in xyz}
    if "classification" in fields:
        fields["classification"] = fields["classification"].astype(np.int64)
    return PointCloud(array[:, xyz], fields)


def _read_ply(path: Path) -> PointCloud:
    from plyfile import PlyData

    ply = PlyData.read(str(path))
    if "vertex" not in ply:
        raise FileFormatError(f"{path}: a PLY point cloud needs a 'vertex' element")
    vertex = ply["vertex"].data
    names = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise FileFormatError(f"{path}: PLY vertices need x, y, z properties, found {names}")
    points = np.stack([np.asarray(vertex[a], dtype=np.float64) for a in ("x", "y", "z")], axis=1)
    fields = {name: np.asarray(vertex[name]) for name in names if name not in ("x", "y", "z")}
    return PointCloud(points, fields)


def _read_las(path: Path) -> PointCloud:
    import laspy

    las = laspy.read(str(path))
    units = las_units(las.header, path)
    # Scaled coordinates straight from the integer records keep full float64 precision; then into metres.
    points = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1).astype(np.float64, copy=False)
    fields = {}
    dims = set(las.point_format.dimension_names)
    if "classification" in dims:
        fields["classification"] = np.asarray(las.classification, dtype=np.int64)
    if "intensity" in dims:
        fields["intensity"] = np.asarray(las.intensity, dtype=np.float64)
    scale = np.array([units.horizontal_m, units.horizontal_m, units.vertical_m])
    return PointCloud(points * scale if not units.is_metres else points, fields, units)


def _ply_type(values: np.ndarray) -> str:
    """PLY has no 64-bit integers: narrow them when the values fit, else store float64."""
    kind = values.dtype.kind
    if kind == "b":
        return "u1"
    if kind in "iu" and values.dtype.itemsize == 8:
        info = np.iinfo(np.int32 if kind == "i" else np.uint32)
        if values.size == 0 or (values.min() >= info.min and values.max() <= info.max):
            return "i4" if kind == "i" else "u4"
        return "f8"
    return values.dtype.newbyteorder("<").str.lstrip("<|")


def write_points(path, points, fields: dict | None = None) -> None:
    """Write points (and optional per-point fields) in the format the extension names, atomically: the file
    appears complete or not at all."""
    path = Path(path)
    cloud = PointCloud(points, dict(fields or {}))
    suffix = _suffix(path)
    if suffix not in SUPPORTED_SUFFIXES:
        raise FileFormatError(f"{path}: cannot write {suffix or '(no extension)'}; supported formats are {_SUPPORTED}")
    with atomic_path(path) as temporary:
        _write_points(temporary, suffix, cloud)


def _write_points(path: Path, suffix: str, cloud: PointCloud) -> None:
    if suffix == ".npy":
        with open(path, "wb") as handle:  # a file object: np.save would append .npy to a bare name
            np.save(handle, cloud.points)
    elif suffix == ".npz":
        with open(path, "wb") as handle:
            np.savez_compressed(handle, points=cloud.points, **cloud.fields)
    elif suffix in TEXT_SUFFIXES:
        names = ["x", "y", "z", *cloud.fields]
        columns = np.column_stack([cloud.points, *[np.asarray(v, dtype=np.float64) for v in cloud.fields.values()]])
        delimiter = "," if suffix == ".csv" else " "
        np.savetxt(path, columns, delimiter=delimiter, header=delimiter.join(names), comments="", fmt="%.17g")
    elif suffix == OAKLAND_SUFFIX:
        if "classification" not in cloud.fields:
            raise InputError("an Oakland .xyz_label_conf file needs a 'classification' field (the label ids)")
        confidence = np.asarray(cloud.fields.get("confidence", np.full(len(cloud), 2.0)), dtype=np.float64)
        with open(path, "w", encoding="utf-8") as out:
            out.write("#File format: x y z label_id confidence\n#  Ground truth => confidence = 2\n")
            for (x, y, z), label, conf in zip(cloud.points, np.asarray(cloud.fields["classification"]), confidence,
                                              strict=True):
                out.write(f"{x:.17g} {y:.17g} {z:.17g} {int(label)} {conf:g}\n")
    elif suffix == ".ply":
        from plyfile import PlyData, PlyElement

        dtype = [("x", "f8"), ("y", "f8"), ("z", "f8")]
        dtype += [(name, _ply_type(np.asarray(v))) for name, v in cloud.fields.items()]
        vertex = np.empty(len(cloud), dtype=dtype)
        for i, axis in enumerate("xyz"):
            vertex[axis] = cloud.points[:, i]
        for name, values in cloud.fields.items():
            vertex[name] = values
        PlyData([PlyElement.describe(vertex, "vertex")]).write(str(path))
    elif suffix in (".las", ".laz"):
        import laspy

        header = laspy.LasHeader(point_format=3, version="1.2")
        finite = cloud.points[np.isfinite(cloud.points).all(axis=1)]
        if finite.size == 0:
            raise InputError("cannot write an empty or all-NaN cloud to LAS")
        header.offsets = np.floor(finite.min(axis=0))
        header.scales = np.array([1e-4, 1e-4, 1e-4])
        las = laspy.LasData(header)
        las.x, las.y, las.z = cloud.points[:, 0], cloud.points[:, 1], cloud.points[:, 2]
        if "classification" in cloud.fields:
            las.classification = np.asarray(cloud.fields["classification"], dtype=np.uint8)
        if "intensity" in cloud.fields:
            las.intensity = np.asarray(cloud.fields["intensity"], dtype=np.uint16)
        las.write(str(path))
