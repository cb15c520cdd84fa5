"""ROS map_server occupancy maps, one per level, listed by a ``ros-maps/1`` manifest, into ``agv-building/1``.

The manifest (YAML or JSON; paths relative to it)::

    format: ros-maps/1
    name: depot
    levels:
      - {level: 1, name: ground, map: depot.yaml, elevation_m: 0.0}
    connectors: [...]   # as in agv-building/1, in each map's world frame
    places: [...]       # as in agv-building/1

Each ``map`` is a map_server YAML (ROS 1 map_server, ROS 2 nav2_map_server): ``image`` (relative
to the YAML), ``resolution`` [m/cell], ``origin`` [x, y, yaw] (the pose of the lower-left cell's
lower-left corner), ``negate``, ``occupied_thresh``, ``free_thresh`` and ``mode`` (default
``trinary``). The image (PGM P5/P2, PNG, anything Pillow reads) gives a value v in 0..255 per cell:
the mean of its colour channels (16-bit images scaled to 0..255). Only free cells are free, read
as nav2_map_server reads them; occupied and unknown cells are obstacles alike:

- ``trinary``: occupancy p = (255 - v) / 255, or v / 255 with ``negate``; free iff p < free_thresh.
  An alpha channel is averaged in with the colour channels, as nav2 does.
- ``scale``: free iff p < free_thresh and the pixel is opaque; in-between values are
  probabilities of being occupied, so not free, and a (partly) transparent pixel is unknown.
- ``raw``: round(v) is the occupancy in percent: free iff round(v) <= 100 and round(v) / 100 <
  free_thresh; values above 100 are unknown. ``negate`` is ignored, as nav2 does (ROS 1 applied
  it), with a warning.

``occupied_thresh`` is checked (in [0, 1], above ``free_thresh``) but changes nothing else, since
occupied and unknown cells count alike. The grid becomes polygons with
:func:`planner_core.importers.occupancy.grid_to_floor`: every non-free cell inside an obstacle or
outside the outline, obstacles grown and the outline shrunk by at most ``tolerance_cells``.
Files are read through ``read_file(relative_path)``, so the CLI reads from disk and the HTTP
endpoint from uploaded parts with the same code.
"""

from __future__ import annotations

import io
import logging
import posixpath
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from PIL import Image

from planner_core.importers.occupancy import MapFrame, OccupancyError, grid_to_floor, simplify_step_cells
from planner_core.importers.result import ImportedBuilding, MapImportError
from planner_core.importers.yaml_source import finite_number, load_yaml, short

logger = logging.getLogger(__name__)

MANIFEST_FORMAT = "ros-maps/1"
MapMode = Literal["trinary", "scale", "raw"]
MAP_MODES: tuple[MapMode, ...] = ("trinary", "scale", "raw")
# Cells per map: about 0.1 s of tracing per million cells; 25 million is a 250 m square at 5 cm.
MAX_MAP_CELLS = 25_000_000
# Levels per manifest: with MAX_MAP_CELLS each, what one import may make the server decode.
MAX_LEVELS = 100
_MANIFEST_KEYS = ("format", "name", "description", "levels", "connectors", "places")
_LEVEL_KEYS = ("level", "name", "map", "elevation_m")
_MAP_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
# Pillow's modes of 16-bit grey images: PGM with a maxval above 255 (scaled to 0..65535) and 16-bit PNG.
_SIXTEEN_BIT_MODES = ("I", "I;16", "I;16B", "I;16L", "I;16N")

ReadFile = Callable[[str], bytes]


@dataclass(frozen=True)
class MapMetadata:
    """A map_server YAML as read: the image's path (relative to the YAML), the frame and how cells are read."""

    image: str
    frame: MapFrame
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: MapMode


@dataclass(frozen=True)
class _Level:
    """One entry of the manifest's ``levels``."""

    level: int
    name: str | None
    map_path: str
    elevation_m: float | None

    @property
    def label(self) -> str:
        """The level as messages name it: its name, else its number."""
        return self.name if self.name is not None else str(self.level)


def import_ros_maps(
    manifest_text: str | bytes, read_file: ReadFile, *, manifest_name: str = "manifest", tolerance_cells: float = 1.0
) -> ImportedBuilding:
    """Read a ``ros-maps/1`` manifest and the maps it lists; :class:`MapImportError` names what it refuses."""
    simplify_step_cells(tolerance_cells)
    manifest = load_yaml(manifest_text, file=manifest_name)
    levels = _manifest_levels(manifest, manifest_name)
    known = {entry.level: entry for entry in levels}
    connectors = _checked_connectors(manifest.get("connectors", []), known, manifest_name)
    places = _checked_places(manifest.get("places", []), known, manifest_name)
    floors: list[dict[str, Any]] = []
    warnings: list[str] = []
    for entry in levels:
        floor, floor_warnings = _import_level(entry, read_file, manifest_name, tolerance_cells)
        floors.append(floor)
        warnings += floor_warnings
    document: dict[str, Any] = {
        "format": "agv-building/1",
        "name": manifest.get("name", posixpath.splitext(posixpath.basename(manifest_name))[0]),
        "source": "ROS map_server maps: " + ", ".join(entry.map_path for entry in levels),
    }
    if "description" in manifest:
        document["description"] = manifest["description"]
    document |= {"floors": floors, "connectors": connectors, "places": places}
    return ImportedBuilding(document=document, warnings=warnings)


def import_ros_maps_file(path: str | Path, **options: Any) -> ImportedBuilding:
    """:func:`import_ros_maps` of a manifest on disk, its maps read beside it."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as error:
        raise MapImportError(f"cannot read the file: {error.strerror or error}", file=path.name) from error
    return import_ros_maps(text, lambda relative: (path.parent / relative).read_bytes(), manifest_name=path.name, **options)


def read_map_metadata(text: str | bytes, *, file: str, level: str | None = None) -> MapMetadata:
    """A map_server YAML's fields, checked; :class:`MapImportError` naming ``file`` and ``level`` when one is missing or wrong."""
    data = load_yaml(text, file=file, level=level)

    def fail(message: str) -> MapImportError:
        return MapImportError(message, file=file, level=level)

    if not isinstance(data, dict):
        raise fail("a map YAML must be a mapping of image, resolution, origin, negate, occupied_thresh, free_thresh and mode")
    missing = [key for key in _MAP_KEYS if key not in data]
    if missing:
        raise fail("missing " + ", ".join(missing))
    image = data["image"]
    if not isinstance(image, str) or not image.strip() or posixpath.isabs(image):
        raise fail(f"image must be a file name relative to the map YAML, not {short(image)}")
    resolution_m = _number(data["resolution"], "resolution", fail)
    if resolution_m <= 0:
        raise fail(f"resolution must be positive, not {resolution_m:g}")
    origin = data["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise fail(f"origin must be [x, y, yaw], not {short(origin)}")
    x_m, y_m, yaw_rad = (_number(value, f"origin[{index}]", fail) for index, value in enumerate(origin))
    if data["negate"] not in (0, 1):  # also true and false
        raise fail(f"negate must be 0 or 1, not {short(data['negate'])}")
    free_thresh = _number(data["free_thresh"], "free_thresh", fail)
    occupied_thresh = _number(data["occupied_thresh"], "occupied_thresh", fail)
    for key, value in (("free_thresh", free_thresh), ("occupied_thresh", occupied_thresh)):
        if not 0 <= value <= 1:
            raise fail(f"{key} must be within [0, 1], not {value:g}")
    if free_thresh >= occupied_thresh:
        raise fail(f"free_thresh ({free_thresh:g}) must be below occupied_thresh ({occupied_thresh:g})")
    mode = data.get("mode", "trinary")
    if mode not in MAP_MODES:
        raise fail(f"mode must be one of {', '.join(MAP_MODES)}, not {short(mode)}")
    return MapMetadata(
        image=image,
        frame=MapFrame(resolution_m=resolution_m, origin_x_m=x_m, origin_y_m=y_m, yaw_rad=yaw_rad),
        negate=bool(data["negate"]),
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        mode=mode,
    )


def read_not_free(image_bytes: bytes, metadata: MapMetadata, *, file: str, level: str | None = None) -> np.ndarray:
    """The image's cells as ``not_free[j, i]`` (row 0 at the bottom); :class:`MapImportError` when it cannot be decoded."""
    try:
        with Image.open(io.BytesIO(image_bytes)) as image:
            if image.width * image.height > MAX_MAP_CELLS:
                raise MapImportError(
                    f"the image has {image.width} x {image.height} cells, more than {MAX_MAP_CELLS}", file=file, level=level
                )
            image.load()
            value, alpha = _pixel_values(image)
    except (OSError, ValueError, Image.DecompressionBombError) as error:
        raise MapImportError(f"cannot decode the image: {error}", file=file, level=level) from error
    return np.flipud(~free_cells(value, alpha, metadata))


def free_cells(value: np.ndarray, alpha: np.ndarray | None, metadata: MapMetadata) -> np.ndarray:
    """Which pixels are free, from their values v and alphas (0..255; None without an alpha channel); see the module."""
    if metadata.mode == "raw":
        percent = np.rint(value)
        return (percent <= 100) & (percent / 100 < metadata.free_thresh)
    if metadata.mode == "trinary" and alpha is not None:
        value = (3 * value + alpha) / 4
    occupancy = value / 255 if metadata.negate else (255 - value) / 255
    free = occupancy < metadata.free_thresh
    if metadata.mode == "scale" and alpha is not None:
        free &= alpha == 255
    return free


def _pixel_values(image: Image.Image) -> tuple[np.ndarray, np.ndarray | None]:
    """Per pixel, the mean of the colour channels and the alpha, both 0..255 (alpha None when the image has none)."""
    # One float array per image at most (8 bytes a cell): the channels stay 8-bit until averaged.
    if image.mode in _SIXTEEN_BIT_MODES:
        return np.asarray(image, dtype=np.float64) / 257, None
    if image.mode == "L":
        return np.asarray(image, dtype=np.float64), None
    has_alpha = "A" in image.getbands() or "transparency" in image.info
    channels = np.asarray(image.convert("RGBA" if has_alpha else "RGB"))
    return channels[..., :3].mean(axis=2, dtype=np.float64), channels[..., 3].astype(np.float64) if has_alpha else None


def _import_level(entry: _Level, read_file: ReadFile, manifest_name: str, tolerance_cells: float) -> tuple[dict[str, Any], list[str]]:
    """One manifest level: its floor (agv-building/1) and the warnings, each naming the map."""
    label = entry.label
    map_text = _read(read_file, entry.map_path, file=manifest_name, level=label, element=f"map '{entry.map_path}'")
    metadata = read_map_metadata(map_text, file=entry.map_path, level=label)
    image_path = posixpath.normpath(posixpath.join(posixpath.dirname(entry.map_path), metadata.image))
    image_bytes = _read(read_file, image_path, file=entry.map_path, level=label, element=f"image '{metadata.image}'")
    started_s = time.perf_counter()
    not_free = read_not_free(image_bytes, metadata, file=image_path, level=label)
    try:
        geometry = grid_to_floor(not_free, metadata.frame, tolerance_cells=tolerance_cells)
    except OccupancyError as error:
        raise MapImportError(str(error), file=image_path, level=label) from error
    logger.info(
        "level '%s' (%s): %d x %d cells, outline of %d vertices, %d obstacles of %d vertices, in %.2f s",
        label,
        entry.map_path,
        not_free.shape[1],
        not_free.shape[0],
        len(geometry.outline),
        len(geometry.obstacles),
        sum(map(len, geometry.obstacles)),
        time.perf_counter() - started_s,
    )
    warnings = geometry.warnings.copy()
    if metadata.mode == "raw" and metadata.negate:
        warnings.insert(0, "negate is ignored in raw mode, as nav2_map_server does")
    x_min, y_min, x_max, y_max = geometry.bounds
    floor: dict[str, Any] = {"level": entry.level}
    if entry.name is not None:
        floor["name"] = entry.name
    if entry.elevation_m is not None:
        floor["elevation_m"] = entry.elevation_m
    floor |= {
        "bounds": {"x_min": x_min, "y_min": y_min, "x_max": x_max, "y_max": y_max},
        "outline": [list(point) for point in geometry.outline],
        "obstacles": [
            {"id": f"cells-{index}", "polygon": [list(point) for point in polygon]} for index, polygon in enumerate(geometry.obstacles, 1)
        ],
    }
    return floor, [f"{entry.map_path} (level '{label}'): {warning}" for warning in warnings]


def _manifest_levels(manifest: Any, file: str) -> list[_Level]:
    """The manifest's levels, its top-level keys and format checked."""
    if not isinstance(manifest, dict):
        raise MapImportError("a manifest must be a mapping with format, name, levels, connectors and places", file=file)
    unknown = [str(key) for key in manifest if key not in _MANIFEST_KEYS]
    if unknown:
        raise MapImportError(f"unknown keys {', '.join(unknown)} (known: {', '.join(_MANIFEST_KEYS)})", file=file)
    if manifest.get("format") != MANIFEST_FORMAT:
        raise MapImportError(f"format must be '{MANIFEST_FORMAT}', not {short(manifest.get('format'))}", file=file)
    if not isinstance(manifest.get("name", ""), str):
        raise MapImportError(f"name must be a string, not {short(manifest['name'])}", file=file)
    entries = manifest.get("levels")
    if not isinstance(entries, list) or not entries:
        raise MapImportError("levels must be a non-empty list of {level, name, map, elevation_m}", file=file)
    if len(entries) > MAX_LEVELS:
        raise MapImportError(f"{len(entries)} levels, more than {MAX_LEVELS}", file=file)
    levels: list[_Level] = []
    for index, entry in enumerate(entries):
        level = _manifest_level(entry, index, file)
        if any(other.level == level.level for other in levels):
            raise MapImportError(f"level {level.level} is listed twice", file=file, level=level.label, element=f"levels[{index}]")
        levels.append(level)
    return levels


def _manifest_level(entry: Any, index: int, file: str) -> _Level:
    """One entry of ``levels``, checked."""
    element = f"levels[{index}]"
    if not isinstance(entry, dict):
        raise MapImportError(f"a level must be a mapping of {', '.join(_LEVEL_KEYS)}, not {short(entry)}", file=file, element=element)
    name = entry.get("name")
    label = name if isinstance(name, str) else None

    def fail(message: str) -> MapImportError:
        return MapImportError(message, file=file, level=label, element=element)

    unknown = [str(key) for key in entry if key not in _LEVEL_KEYS]
    if unknown:
        raise fail(f"unknown keys {', '.join(unknown)} (known: {', '.join(_LEVEL_KEYS)})")
    level = entry.get("level")
    if not isinstance(level, int) or isinstance(level, bool):
        raise fail(f"level must be an integer, not {short(level)}")
    if name is not None and not (isinstance(name, str) and name):
        raise fail(f"name must be a non-empty string, not {short(name)}")
    map_path = entry.get("map")
    if not isinstance(map_path, str) or not map_path.strip() or posixpath.isabs(map_path):
        raise fail(f"map must be a map YAML's path relative to the manifest, not {short(map_path)}")
    elevation = entry.get("elevation_m")
    elevation_m = None if elevation is None else _number(elevation, "elevation_m", fail)
    return _Level(level=level, name=name, map_path=posixpath.normpath(map_path), elevation_m=elevation_m)


def _checked_connectors(connectors: Any, levels: dict[int, _Level], file: str) -> list[Any]:
    """The connectors as given, once every stop is on a level of the manifest (the rest is the building model's to check)."""
    if not isinstance(connectors, list):
        raise MapImportError("connectors must be a list", file=file)
    for index, connector in enumerate(connectors):
        element = f"connector '{connector.get('id')}'" if isinstance(connector, dict) else f"connectors[{index}]"
        stops = connector.get("stops") if isinstance(connector, dict) else None
        if not isinstance(stops, list):
            raise MapImportError("a connector must be a mapping with a list of stops", file=file, element=element)
        for stop in stops:
            level = stop.get("level") if isinstance(stop, dict) else None
            if not _is_known_level(level, levels):
                raise MapImportError(f"has a stop on level {short(level)}, which the manifest does not list", file=file, element=element)
    return connectors


def _checked_places(places: Any, levels: dict[int, _Level], file: str) -> list[Any]:
    """The places as given, once each is on a level of the manifest and no name repeats."""
    if not isinstance(places, list):
        raise MapImportError("places must be a list", file=file)
    names: set[Any] = set()
    for index, place in enumerate(places):
        name = place.get("name") if isinstance(place, dict) else None
        element = f"place '{name}'" if isinstance(name, str) else f"places[{index}]"
        if not isinstance(name, str):
            raise MapImportError("a place must be a mapping with a name", file=file, element=element)
        if not _is_known_level(place.get("level"), levels):
            raise MapImportError(f"is on level {short(place.get('level'))}, which the manifest does not list", file=file, element=element)
        if name in names:
            raise MapImportError("the name is used by two places", file=file, element=element)
        names.add(name)
    return places


def _is_known_level(value: Any, levels: dict[int, _Level]) -> bool:
    """Whether ``value`` is the number (an integer, not a boolean) of a level of the manifest."""
    return isinstance(value, int) and not isinstance(value, bool) and value in levels


def _read(read_file: ReadFile, path: str, *, file: str, level: str, element: str) -> bytes:
    """``read_file(path)``; a missing or unreadable file is a :class:`MapImportError` naming the file that refers to it."""
    try:
        return read_file(path)
    except FileNotFoundError as error:
        reason = error.args[0] if error.args and isinstance(error.args[0], str) and error.args[0] != path else None
        message = f"'{path}' not found" + (f" ({reason})" if reason else "")
        raise MapImportError(message, file=file, level=level, element=element) from error
    except OSError as error:
        raise MapImportError(f"cannot read '{path}': {error.strerror or error}", file=file, level=level, element=element) from error


def _number(value: Any, key: str, fail: Callable[[str], MapImportError]) -> float:
    """A finite JSON/YAML number (not a boolean) as a float."""
    number = finite_number(value)
    if number is None:
        raise fail(f"{key} must be a finite number, not {short(value)}")
    return number
