"""Linear units of a point cloud's coordinate reference system, so that every threshold is applied in metres.

Airborne LAS/LAZ tiles are often in feet: the international foot (0.3048 m) or the US survey foot
(1200/3937 m), horizontally, vertically or both. A LAS file states its CRS in one of two ways, both read here
without a projection library:

* **GeoTIFF keys** (the ``LASF_Projection`` 34735 record): ``ProjLinearUnitsGeoKey`` (3076) for x and y and
  ``VerticalUnitsGeoKey`` (4099) for z, as EPSG unit codes (9001 metre, 9002 foot, 9003 US survey foot, …);
* **OGC WKT** (record 2112): the ``UNIT``/``LENGTHUNIT`` of the projected CRS and of the vertical CRS, each with
  its factor to metres.

Keys are read first (they are what LAS 1.0–1.3 writers fill in); WKT where they name no unit. A file with
neither says nothing, and metres are assumed — the summary says so, and ``--units m|ft|us-ft`` overrides. A
projected CRS whose unit is not stated (an EPSG code alone) would need the EPSG database to resolve, so it is
reported as unknown and treated as metres, with a warning. Geographic coordinates (degrees) cannot be turned
into metres by a factor and are refused.
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from dataclasses import dataclass

from .errors import FileFormatError, InputError

US_SURVEY_FOOT = 1200.0 / 3937.0
#: The names ``--units`` takes, and their length in metres.
UNIT_CHOICES = {"m": ("metre", 1.0), "ft": ("foot", 0.3048), "us-ft": ("US survey foot", US_SURVEY_FOOT)}
#: EPSG linear unit codes (the GeoTIFF keys' values) and their length in metres.
EPSG_LINEAR_UNITS = {
    9001: ("metre", 1.0),
    9002: ("foot", 0.3048),
    9003: ("US survey foot", US_SURVEY_FOOT),
    9005: ("Clarke's foot", 0.3047972654),
    9014: ("fathom", 1.8288),
    9030: ("nautical mile", 1852.0),
    9036: ("kilometre", 1000.0),
    9093: ("statute mile", 1609.344),
}
_PROJ_LINEAR_UNITS, _VERTICAL_UNITS, _PROJECTED_CS, _GEOGRAPHIC_TYPE = 3076, 4099, 3072, 2048
_MODEL_TYPE = 1024  # 1 projected, 2 geographic, 3 geocentric


@dataclass(frozen=True)
class Units:
    """The horizontal and vertical linear units of a cloud, their length in metres, and where they came from."""

    horizontal: str = "metre"
    horizontal_m: float = 1.0
    vertical: str = "metre"
    vertical_m: float = 1.0
    source: str = "assumed: the file states no CRS"
    epsg: int | None = None  #: the projected CRS's EPSG code, when the GeoTIFF keys give one
    wkt: str = ""  #: the CRS's WKT, when the file carries one

    @property
    def is_metres(self) -> bool:
        return self.horizontal_m == 1.0 and self.vertical_m == 1.0

    def crs_metadata(self) -> dict | None:
        """The CRS as cost-map metadata (``epsg``, ``wkt``, and ``horizontal_m``: metres per CRS unit, to lay a
        raster in the CRS's own units), or None when the file named none."""
        if self.epsg is None and not self.wkt:
            return None
        return {"epsg": self.epsg, "wkt": self.wkt, "horizontal_m": self.horizontal_m}

    def describe(self) -> str:
        """e.g. ``"US survey foot → m (x, y and z), from the GeoTIFF keys"`` or ``"metres, assumed: …"``."""
        if self.is_metres:
            return f"metres, {self.source}"
        if self.horizontal == self.vertical:
            what = f"{self.horizontal} → m (x, y and z)"
        else:
            what = f"x, y in {self.horizontal}, z in {self.vertical} → m"
        return f"{what}, {self.source}"


def units_option(name: str | None) -> Units | None:
    """The :class:`Units` of a ``--units`` value (``m``, ``ft``, ``us-ft``), or None for "read the file's"."""
    if name is None:
        return None
    if name not in UNIT_CHOICES:
        raise InputError(f"--units must be one of {', '.join(UNIT_CHOICES)}, got {name!r}")
    label, metres = UNIT_CHOICES[name]
    return Units(label, metres, label, metres, f"from --units {name}")


def las_units(header, path="") -> Units:
    """The linear units a LAS/LAZ header's CRS states (GeoTIFF keys, else WKT), or metres, assumed; with the
    CRS itself (its EPSG code and WKT) for exports that georeference the map."""
    keys = _geo_keys(header)
    code = keys.get(_PROJECTED_CS)
    return dataclasses.replace(_linear_units(header, path), epsg=None if code in (None, 0, 32767) else code,
                               wkt=_wkt(header) if _names_a_crs(_wkt(header)) else "")


def _linear_units(header, path) -> Units:
    keys = _geo_keys(header)
    wkt = _wkt(header)
    if keys.get(_MODEL_TYPE) == 2 and _PROJ_LINEAR_UNITS not in keys:
        raise InputError(f"{path}: the coordinates are geographic (longitude and latitude in degrees), which no "
                         "factor turns into metres; reproject the file to a projected CRS (e.g. UTM) first")
    horizontal = _epsg_unit(keys.get(_PROJ_LINEAR_UNITS), path)
    vertical = _epsg_unit(keys.get(_VERTICAL_UNITS), path)
    source = "from the GeoTIFF keys"
    if horizontal is None and wkt:
        horizontal, vertical_wkt = _wkt_units(wkt, path)
        vertical = vertical or vertical_wkt
        source = "from the WKT"
    elif vertical is None and wkt:
        vertical = _wkt_units(wkt, path)[1]
    if horizontal is None:
        if _PROJECTED_CS in keys or _names_a_crs(wkt):
            warnings.warn(f"{path}: its CRS (EPSG:{keys.get(_PROJECTED_CS, '?')}) names no linear unit; assuming "
                          "metres (give --units m|ft|us-ft if that is wrong)", stacklevel=3)
            return Units(source="assumed: the CRS names no unit")
        return Units()
    # A vertical unit left unstated follows the horizontal one, as LAS writers intend.
    vertical = vertical or horizontal
    return Units(horizontal[0], horizontal[1], vertical[0], vertical[1], source)


def _names_a_crs(wkt: str) -> bool:
    try:
        return _find(parse_wkt(wkt), _PROJECTED + _VERTICAL + _GEOGRAPHIC) is not None
    except ValueError:
        return False


def _geo_keys(header) -> dict[int, int]:
    keys = {}
    for vlr in getattr(header, "vlrs", []):
        for key in getattr(vlr, "geo_keys", []) or []:
            if key.tiff_tag_location == 0 and key.count == 1:
                keys[int(key.id)] = int(key.value_offset)
    return keys


def _wkt(header) -> str:
    for vlr in getattr(header, "vlrs", []):
        text = getattr(vlr, "string", None)
        if isinstance(text, (str, bytes)) and text:
            return text.decode("utf-8", "replace").rstrip("\0") if isinstance(text, bytes) else text.rstrip("\0")
    return ""


def _epsg_unit(code, path):
    if code is None or code == 32767:  # 32767: "user defined", stated elsewhere (WKT)
        return None
    if code == 9102 or code == 9122:
        raise InputError(f"{path}: the linear unit key names degrees (EPSG {code}); reproject the file to a "
                         "projected CRS first")
    if code not in EPSG_LINEAR_UNITS:
        raise FileFormatError(f"{path}: unknown linear unit EPSG {code} in the GeoTIFF keys; give --units m|ft|us-ft")
    return EPSG_LINEAR_UNITS[code]


_TOKEN = re.compile(r'\s*(?:"((?:[^"]|"")*)"|([A-Za-z_][A-Za-z0-9_]*)\s*[\[(]|([\])])|(,)|([^,\[\]()"]+))')


def parse_wkt(text: str):
    """A WKT string as nested ``(keyword, [arguments])``; quoted strings stay str, numbers become float."""
    stack = [("", [])]
    for quoted, keyword, close, _comma, bare in _TOKEN.findall(text):
        if keyword:
            stack.append((keyword.upper(), []))
        elif close:
            if len(stack) == 1:
                raise ValueError("unbalanced ']'")
            node = stack.pop()
            stack[-1][1].append(node)
        elif quoted or (bare and bare.strip()):
            value = quoted.replace('""', '"') if quoted else bare.strip()
            if not quoted:
                try:
                    value = float(value)
                except ValueError:
                    pass
            stack[-1][1].append(value)
    if len(stack) != 1:
        raise ValueError("unbalanced '['")
    return stack[0][1]


_PROJECTED = ("PROJCS", "PROJCRS", "PROJECTEDCRS")
_VERTICAL = ("VERT_CS", "VERTCRS", "VERTICALCRS")
_GEOGRAPHIC = ("GEOGCS", "GEOGCRS", "GEOGRAPHICCRS", "GEODCRS")
_UNITS = ("UNIT", "LENGTHUNIT")


def _find(nodes, names):
    for node in nodes:
        if isinstance(node, tuple):
            if node[0] in names:
                return node
            found = _find(node[1], names)
            if found is not None:
                return found
    return None


def _own_unit(node):
    """The unit stated directly in a CRS node (WKT1), or on its axes (WKT2's CS … AXIS[…, LENGTHUNIT])."""
    for child in node[1]:
        if isinstance(child, tuple) and child[0] in _UNITS:
            return child
    for child in node[1]:
        if isinstance(child, tuple) and child[0] == "AXIS":
            for grandchild in child[1]:
                if isinstance(grandchild, tuple) and grandchild[0] in _UNITS:
                    return grandchild
    return None


def _wkt_units(text: str, path):
    try:
        tree = parse_wkt(text)
    except ValueError as exc:
        raise FileFormatError(f"{path}: its WKT coordinate system does not parse ({exc}); give --units") from None
    projected, vertical = _find(tree, _PROJECTED), _find(tree, _VERTICAL)
    if projected is None:
        if _find(tree, _GEOGRAPHIC) is not None:
            raise InputError(f"{path}: the coordinates are geographic (degrees), which no factor turns into metres; "
                             "reproject the file to a projected CRS (e.g. UTM) first")
        return None, None
    return _unit_of(_own_unit(projected), path), _unit_of(_own_unit(vertical) if vertical else None, path)


def _unit_of(node, path):
    if node is None:
        return None
    args = node[1]
    name = next((a for a in args if isinstance(a, str)), "unit")
    factor = next((a for a in args if isinstance(a, float)), None)
    if factor is None or not factor > 0:
        raise FileFormatError(f"{path}: the WKT unit {name!r} has no factor to metres; give --units")
    return name, factor
