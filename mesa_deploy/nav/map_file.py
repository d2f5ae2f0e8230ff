"""map_server map files: ``NAME.yaml`` + ``NAME.pgm`` ↔ :class:`OccupancyMap` (pure numpy).

Semantics follow the ROS ``map_server`` / Nav2 ``map_io`` description of the map YAML:

- ``image``: path of the image, relative to the YAML file's folder (absolute allowed).
- ``resolution``: metres per cell (> 0).
- ``origin``: ``[x, y, yaw]`` pose of the lower-left corner of the lower-left cell in the map frame.
- ``negate``: 0/1 (or false/true); inverts the meaning of grey levels.
- ``occupied_thresh`` / ``free_thresh``: in [0, 1], ``free < occupied``.
- ``mode``: ``trinary`` (default), ``scale`` or ``raw``.

For a grey value ``x`` in [0, 255] the occupancy probability is ``p = (255 - x) / 255`` (or
``x / 255`` when ``negate``). ``trinary``: ``p > occupied_thresh`` → 100, ``p < free_thresh`` → 0,
else -1. ``scale``: like trinary at both ends, in between ``round(100 (p - free) / (occ - free))``
clipped to [1, 99]. ``raw``: the cell value is the grey value itself (after negate); values above
100 are unknown (-1). Defaults when a key is absent: ``negate`` 0, ``occupied_thresh`` 0.65,
``free_thresh`` 0.196, ``mode`` trinary (the values ``map_saver`` writes). ``image``,
``resolution`` and ``origin`` are required.

Images: binary (P5) and ASCII (P2) PGM, and P6/P3 PPM (channels averaged), maxval ≤ 65535
(rescaled to 0..255). Row 0 of the image is the TOP of the map; in :class:`OccupancyMap` row 0 is the
BOTTOM (the ROS ``OccupancyGrid`` convention), so loading flips the rows.

Every problem raises :class:`~mesa_deploy.errors.MapError` naming the file, the field and the value.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import MapError

UNKNOWN = -1
FREE = 0
OCCUPIED = 100

_KNOWN_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
_MODES = ("trinary", "scale", "raw")
DEFAULT_OCCUPIED_THRESH = 0.65
# The one occupied/free split of cell values for every consumer (physics walls, humans' spawn check, costmap,
# laser model, ray casts, visibility, detection, pose checks): a value ≥ this is an obstacle. Trinary maps
# (0 / 100 / -1) are unaffected by its exact value; for percentage grids (``raw`` mode, a SLAM node's
# OccupancyGrid) it is map_server's default ``occupied_thresh`` 0.65, so the world the physics simulates
# and the world the navigation plans in never disagree about a cell.
OCCUPIED_MIN = 65
DEFAULT_FREE_THRESH = 0.196


@dataclass(frozen=True)
class OccupancyMap:
    """A 2D occupancy grid in the ROS ``nav_msgs/OccupancyGrid`` convention.

    Attributes:
        data: (H, W) int8, -1 unknown, 0 free, 100 occupied (1..99 allowed from ``scale``/``raw``);
            ``data[row, col]``, row 0 = the cell row at the map origin (the BOTTOM row of the PGM).
            Stored read-only.
        resolution_m: cell edge length [m].
        origin_xy_yaw: (x [m], y [m], yaw [rad]) pose of cell (0, 0)'s lower-left corner in the map
            frame; the grid's column axis points along ``yaw``.
        source: file path (or a label) used in messages.

    Raises:
        MapError: ``data`` not 2D / not int8-compatible, resolution ≤ 0, origin not 3 finite numbers.
    """

    data: np.ndarray
    resolution_m: float
    origin_xy_yaw: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = "<memory>"

    def __post_init__(self) -> None:
        arr = np.asarray(self.data)
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
            raise MapError(f"{self.source}: field 'data' must be a non-empty 2D grid, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise MapError(f"{self.source}: field 'data' must be integer, got dtype {arr.dtype}")
        if arr.size and (arr.min() < -1 or arr.max() > 100):
            raise MapError(
                f"{self.source}: field 'data' values must be in [-1, 100], got [{arr.min()}, {arr.max()}]"
            )
        arr = np.array(arr, dtype=np.int8, copy=True)
        arr.setflags(write=False)
        object.__setattr__(self, "data", arr)
        res = self.resolution_m
        if isinstance(res, bool) or not isinstance(res, (int, float)) or not math.isfinite(res) or res <= 0:
            raise MapError(f"{self.source}: field 'resolution' must be a number > 0, got {res!r}")
        object.__setattr__(self, "resolution_m", float(res))
        origin = tuple(self.origin_xy_yaw)
        if len(origin) != 3 or not all(
            not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) for v in origin
        ):
            raise MapError(
                f"{self.source}: field 'origin' must be 3 finite numbers [x, y, yaw], got {origin!r}"
            )
        object.__setattr__(self, "origin_xy_yaw", tuple(float(v) for v in origin))

    # ------------------------------------------------------------------ geometry helpers
    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) = (rows, cols)."""
        return self.data.shape  # type: ignore[return-value]

    @property
    def width_m(self) -> float:
        """Extent along the column axis [m]."""
        return self.data.shape[1] * self.resolution_m

    @property
    def height_m(self) -> float:
        """Extent along the row axis [m]."""
        return self.data.shape[0] * self.resolution_m

    def occupied(self, threshold: int = OCCUPIED_MIN) -> np.ndarray:
        """(H, W) bool: cells with value ≥ ``threshold`` (unknown cells are not occupied)."""
        return self.data >= threshold

    def free(self) -> np.ndarray:
        """(H, W) bool: cells with value 0."""
        return self.data == FREE

    def unknown(self) -> np.ndarray:
        """(H, W) bool: cells with value -1."""
        return self.data == UNKNOWN

    def solid(self, threshold: int = OCCUPIED_MIN, unknown_solid: bool = True) -> np.ndarray:
        """(H, W) bool: cells nothing passes: occupied (≥ ``threshold``) and, with ``unknown_solid``, unknown
        (a SLAM map's unseen space is treated as wall by the physics, the LiDAR models and the costmap)."""
        occ = self.occupied(threshold)
        return occ | self.unknown() if unknown_solid else occ

    def _to_grid_frame(self, xy: np.ndarray) -> np.ndarray:
        ox, oy, yaw = self.origin_xy_yaw
        d = np.asarray(xy, dtype=np.float64) - np.array([ox, oy])
        c, s = math.cos(yaw), math.sin(yaw)
        # rotate by -yaw: grid frame has x along columns, y along rows
        gx = c * d[..., 0] + s * d[..., 1]
        gy = -s * d[..., 0] + c * d[..., 1]
        return np.stack([gx, gy], axis=-1)

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Map-frame points → integer cell indices.

        Args:
            xy: (..., 2) points [m] in the map frame.
        Returns:
            (..., 2) int64 ``[row, col]`` (floor; may lie outside the grid, see :meth:`in_bounds`).
        """
        g = self._to_grid_frame(xy) / self.resolution_m
        col = np.floor(g[..., 0]).astype(np.int64)
        row = np.floor(g[..., 1]).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """Cell indices ``[row, col]`` (..., 2) → (..., 2) map-frame [m] centres of those cells."""
        rc = np.asarray(rc, dtype=np.float64)
        gx = (rc[..., 1] + 0.5) * self.resolution_m
        gy = (rc[..., 0] + 0.5) * self.resolution_m
        ox, oy, yaw = self.origin_xy_yaw
        c, s = math.cos(yaw), math.sin(yaw)
        return np.stack([ox + c * gx - s * gy, oy + s * gx + c * gy], axis=-1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        """(...,) bool: whether ``[row, col]`` indices (..., 2) lie inside the grid."""
        rc = np.asarray(rc)
        h, w = self.data.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)


# ---------------------------------------------------------------------- PGM / PPM
_TOKEN = re.compile(rb"\s*(?:#[^\n]*\n\s*)*(\S+)")


def _read_netpbm(path: Path) -> np.ndarray:
    """Read a P2/P5 (grey) or P3/P6 (RGB, averaged) image → (H, W) float64 grey in [0, 255], top row first."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MapError(f"{path}: field 'image': cannot read image ({exc.strerror or exc})") from exc
    pos = 0
    tokens: list[bytes] = []
    for _ in range(4):
        m = _TOKEN.match(raw, pos)
        if m is None:
            raise MapError(f"{path}: field 'image': garbled PGM header (truncated)")
        tokens.append(m.group(1))
        pos = m.end()
    magic = tokens[0]
    if magic not in (b"P2", b"P5", b"P3", b"P6"):
        raise MapError(
            f"{path}: field 'image': not a PGM/PPM file (magic {magic[:8]!r}; only P2/P5/P3/P6 are supported)"
        )
    try:
        width, height, maxval = (int(t) for t in tokens[1:])
    except ValueError as exc:
        raise MapError(f"{path}: field 'image': garbled PGM header {tokens!r}") from exc
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapError(
            f"{path}: field 'image': bad PGM size/maxval width={width} height={height} maxval={maxval}"
        )
    channels = 3 if magic in (b"P3", b"P6") else 1
    count = width * height * channels
    if magic in (b"P5", b"P6"):
        pos += 1  # exactly one whitespace byte after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = count * dtype.itemsize
        body = raw[pos : pos + need]
        if len(body) < need:
            raise MapError(
                f"{path}: field 'image': garbled PGM: {len(body)} data bytes for {width}x{height} "
                f"(need {need})"
            )
        values = np.frombuffer(body, dtype=dtype).astype(np.float64)
    else:
        try:
            values = np.array([int(t) for t in raw[pos:].split()], dtype=np.float64)
        except ValueError as exc:
            raise MapError(f"{path}: field 'image': garbled ASCII PGM data") from exc
        if values.size < count:
            raise MapError(
                f"{path}: field 'image': garbled PGM: {values.size} values for {width}x{height} (need {count})"
            )
        values = values[:count]
    if values.max(initial=0) > maxval:
        raise MapError(f"{path}: field 'image': garbled PGM: value {values.max():.0f} > maxval {maxval}")
    img = values.reshape(height, width, channels).mean(axis=2)
    if maxval != 255:
        img = img * (255.0 / maxval)
    return img


def _write_pgm(path: Path, img: np.ndarray) -> None:
    """Write an (H, W) uint8 image (top row first) as binary P5."""
    h, w = img.shape
    header = f"P5\n# CREATOR: mesa_deploy.nav.map_file\n{w} {h}\n255\n".encode()
    path.write_bytes(header + np.ascontiguousarray(img, dtype=np.uint8).tobytes())


# ---------------------------------------------------------------------- YAML
def _number(source: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MapError(f"{source}: field '{key}' must be a finite number, got {value!r}")
    return float(value)


def grey_to_occupancy(
    grey: np.ndarray,
    *,
    negate: bool = False,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
    mode: str = "trinary",
) -> np.ndarray:
    """Grey levels (any shape, 0..255) → int8 occupancy values by map_server rules (see module doc)."""
    grey = np.asarray(grey, dtype=np.float64)
    if mode == "raw":
        v = np.rint(255.0 - grey if negate else grey)
        return np.where(v <= 100, v, UNKNOWN).astype(np.int8)
    p = grey / 255.0 if negate else (255.0 - grey) / 255.0
    out = np.full(p.shape, UNKNOWN, dtype=np.int8)
    if mode == "scale":
        mid = np.clip(np.rint(100.0 * (p - free_thresh) / (occupied_thresh - free_thresh)), 1, 99)
        out = mid.astype(np.int8)
    out[p > occupied_thresh] = OCCUPIED
    out[p < free_thresh] = FREE
    return out


def load_map(yaml_path: str | Path) -> OccupancyMap:
    """Load a map_server ``NAME.yaml`` (+ its image) into an :class:`OccupancyMap`.

    Raises:
        MapError: unreadable/invalid YAML, unknown key, missing required key, wrong type, resolution
            ≤ 0, thresholds outside [0, 1] or ``free_thresh >= occupied_thresh``, origin not 3
            numbers, unknown mode, missing or garbled image. The message names file, field, value.
    """
    path = Path(yaml_path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MapError(f"{src}: cannot read map YAML ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise MapError(
            f"{src}: map YAML is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
        ) from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"{src}: invalid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise MapError(f"{src}: map YAML must be a mapping, got {doc!r}")
    unknown = sorted(str(k) for k in doc if k not in _KNOWN_KEYS)
    if unknown:
        raise MapError(f"{src}: unknown field(s) {unknown}; known: {list(_KNOWN_KEYS)}")
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise MapError(f"{src}: missing required field '{key}'")

    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise MapError(f"{src}: field 'image' must be a file name, got {image!r}")
    resolution = _number(src, "resolution", doc["resolution"])
    if resolution <= 0:
        raise MapError(f"{src}: field 'resolution' must be > 0, got {doc['resolution']!r}")
    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise MapError(f"{src}: field 'origin' must be 3 numbers [x, y, yaw], got {origin!r}")
    origin_t = tuple(_number(src, "origin", v) for v in origin)
    negate = doc.get("negate", 0)
    if negate not in (0, 1) or (not isinstance(negate, (bool, int))):
        raise MapError(f"{src}: field 'negate' must be 0 or 1, got {negate!r}")
    occ = _number(src, "occupied_thresh", doc.get("occupied_thresh", DEFAULT_OCCUPIED_THRESH))
    free = _number(src, "free_thresh", doc.get("free_thresh", DEFAULT_FREE_THRESH))
    for key, val in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= val <= 1.0:
            raise MapError(f"{src}: field '{key}' must be in [0, 1], got {val!r}")
    if free >= occ:
        raise MapError(f"{src}: field 'free_thresh' = {free!r} must be < occupied_thresh = {occ!r}")
    mode = doc.get("mode", "trinary")
    if mode not in _MODES:
        raise MapError(f"{src}: field 'mode' = {mode!r} is not one of {list(_MODES)}")

    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    if not image_path.is_file():
        raise MapError(f"{src}: field 'image': file {str(image_path)!r} not found")
    grey = _read_netpbm(image_path)
    data = grey_to_occupancy(grey, negate=bool(negate), occupied_thresh=occ, free_thresh=free, mode=mode)
    return OccupancyMap(
        data=data[::-1].copy(),
        resolution_m=resolution,
        origin_xy_yaw=origin_t,
        source=src,  # type: ignore[arg-type]
    )


def save_map(occ_map: OccupancyMap, yaml_path: str | Path) -> Path:
    """Write ``NAME.yaml`` + ``NAME.pgm`` (P5) next to each other; returns the PGM path.

    Grids holding only {-1, 0, 100} are written like ``map_saver`` (trinary: 0 black = occupied,
    254 = free, 205 = unknown, thresholds 0.65 / 0.196); grids with intermediate values use
    ``mode: raw`` (grey = value, 255 = unknown) so that ``load_map(save_map(m))`` reproduces
    ``m.data`` exactly in both cases.
    """
    path = Path(yaml_path)
    if path.suffix not in (".yaml", ".yml"):
        raise MapError(f"{path}: map YAML path must end in .yaml, got suffix {path.suffix!r}")
    pgm = path.with_suffix(".pgm")
    data = occ_map.data
    trinary = bool(np.isin(data, (UNKNOWN, FREE, OCCUPIED)).all())
    if trinary:
        img = np.full(data.shape, 205, dtype=np.uint8)
        img[data == FREE] = 254
        img[data == OCCUPIED] = 0
        mode = "trinary"
    else:
        img = np.where(data == UNKNOWN, 255, data).astype(np.uint8)
        mode = "raw"
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_pgm(pgm, img[::-1])
    ox, oy, yaw = occ_map.origin_xy_yaw
    doc = {
        "image": pgm.name,
        "mode": mode,
        "resolution": occ_map.resolution_m,
        "origin": [ox, oy, yaw],
        "negate": 0,
        "occupied_thresh": DEFAULT_OCCUPIED_THRESH,
        "free_thresh": DEFAULT_FREE_THRESH,
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return pgm
