"""Which humans a LiDAR can see: the one visibility rule of detection scores (metrics and benchmarks).

A human (disc ``(x, y, r)``) is **visible** from a sensor pose when

1. its centre is within ``max_range_m`` (5 m) of the sensor,
2. at least ``min_beams`` (3) beams of the scan *first* hit its body — a beam's first return is the
   nearest of the map's solid cells (occupied or unknown, as the physics world builds its walls) and
   every human's disc, up to the LiDAR's ``range_max_m`` — so a human behind a wall or behind another
   human gets no beams, and
3. those beams are at least ``min_visible_fraction`` (½) of the beams that would hit it if it were
   alone in an empty world (a sliver of a person behind another is not required).

The geometry is the ground truth's: exact ray–circle intersections for the discs, the grid ray march
of :func:`mesa_deploy.nav.raycast.raycast` for the walls (marched only along beams that hit a disc and
only up to that disc), so the rule does not depend on sensor noise. With ``grid=None`` nothing but the
humans occludes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .map_file import OCCUPIED_MIN, OccupancyMap


@dataclass(frozen=True)
class VisibilityConfig:
    """The visibility rule's constants (module doc)."""

    max_range_m: float = 5.0  # farther humans are not visible [m]
    min_beams: int = 3  # fewest first-hit beams on the body [-]
    min_visible_fraction: float = 0.5  # of the beams that would hit it unoccluded [-]
    occupied_threshold: int = OCCUPIED_MIN  # map values ≥ this are solid [-]
    unknown_blocks: bool = True  # unknown cells (-1) are solid too (the physics world's walls) [-]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_range_m) and self.max_range_m > 0):
            raise ConfigError(
                f"VisibilityConfig: field 'max_range_m' must be finite and > 0, got {self.max_range_m!r}"
            )
        if self.min_beams < 1:
            raise ConfigError(f"VisibilityConfig: field 'min_beams' must be ≥ 1, got {self.min_beams!r}")
        if not 0 <= self.min_visible_fraction <= 1:
            raise ConfigError("VisibilityConfig: field 'min_visible_fraction' must be in [0, 1], "
                              f"got {self.min_visible_fraction!r}")  # fmt: skip


def solid_cells(
    grid: OccupancyMap, occupied_threshold: int = OCCUPIED_MIN, unknown_blocks: bool = True
) -> np.ndarray:
    """(H, W) bool: cells a LiDAR beam stops at (occupied ≥ threshold, and unknown when ``unknown_blocks``)."""
    return grid.solid(occupied_threshold, unknown_solid=unknown_blocks)


def _wall_blocks(
    grid: OccupancyMap, solid: np.ndarray, sx: float, sy: float, dirs: np.ndarray, t_stop: np.ndarray
) -> np.ndarray:
    """(K,) bool: a solid cell lies on the ray from (sx, sy) along ``dirs`` (K, 2) before ``t_stop`` (K,)."""
    if len(dirs) == 0:
        return np.zeros(0, bool)
    step = grid.resolution_m / 4.0
    t = np.arange(step, float(t_stop.max()) + step, step)
    px = sx + dirs[:, 0, None] * t[None, :]
    py = sy + dirs[:, 1, None] * t[None, :]
    rc = grid.world_to_cell(np.stack([px, py], axis=-1))
    inside = grid.in_bounds(rc)
    hit = np.zeros(px.shape, bool)
    hit[inside] = solid[rc[..., 0][inside], rc[..., 1][inside]]
    hit &= t[None, :] < t_stop[:, None]
    return hit.any(axis=1)


def human_beam_counts(
    grid: OccupancyMap | None,
    sensor_xy_yaw: np.ndarray,
    angles_rad: np.ndarray,
    range_max_m: float,
    humans_xy: np.ndarray,
    radii_m: np.ndarray,
    occupied_threshold: int = OCCUPIED_MIN,
    unknown_blocks: bool = True,
    solid: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Beams on each human: (H,) first hits (the beam's first return is this body) and (H,) free hits (beams
    that would hit it alone in an empty world), both within ``range_max_m``.

    Args:
        grid: the map (None: no walls); sensor_xy_yaw: (3,) sensor pose in the map frame; angles_rad: (B,)
            beam angles in the sensor frame; humans_xy: (H, 2); radii_m: (H,); solid: precomputed
            :func:`solid_cells` of ``grid`` (saves the threshold pass per call).
    """
    hp = np.asarray(humans_xy, dtype=np.float64).reshape(-1, 2)
    hr = np.asarray(radii_m, dtype=np.float64).reshape(-1)
    n_h = len(hp)
    if n_h == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    sx, sy, syaw = (float(v) for v in np.asarray(sensor_xy_yaw, dtype=np.float64).reshape(3))
    a = syaw + np.asarray(angles_rad, dtype=np.float64).reshape(-1)
    dirs = np.column_stack([np.cos(a), np.sin(a)])
    ox, oy = sx - hp[:, 0], sy - hp[:, 1]
    # |o + t d|² = r²  →  t² + 2 (o·d) t + |o|² − r² = 0; the near root, in front of the sensor
    b = dirs[:, 0, None] * ox[None, :] + dirs[:, 1, None] * oy[None, :]
    c = (ox * ox + oy * oy - hr * hr)[None, :]
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        t_hit = -b - np.sqrt(disc)
    t_hit = np.where((disc >= 0) & (t_hit > 0) & (t_hit <= range_max_m), t_hit, np.inf)  # (B, H)
    free = np.isfinite(t_hit).sum(axis=0)
    first = np.argmin(t_hit, axis=1)
    t_first = t_hit[np.arange(len(a)), first]
    beam = np.flatnonzero(np.isfinite(t_first))
    if grid is not None and len(beam):
        if solid is None:
            solid = solid_cells(grid, occupied_threshold, unknown_blocks)
        beam = beam[~_wall_blocks(grid, solid, sx, sy, dirs[beam], t_first[beam])]
    hits = np.bincount(first[beam], minlength=n_h).astype(np.int64)
    return hits, free.astype(np.int64)


def visible_humans(
    grid: OccupancyMap | None,
    sensor_xy_yaw: np.ndarray,
    angles_rad: np.ndarray,
    range_max_m: float,
    humans_xy: np.ndarray,
    radii_m: np.ndarray,
    config: VisibilityConfig | None = None,
    solid: np.ndarray | None = None,
) -> np.ndarray:
    """(H,) bool: the humans the rule of the module doc calls visible from ``sensor_xy_yaw``."""
    cfg = config or VisibilityConfig()
    hp = np.asarray(humans_xy, dtype=np.float64).reshape(-1, 2)
    if len(hp) == 0:
        return np.zeros(0, bool)
    sensor = np.asarray(sensor_xy_yaw, dtype=np.float64).reshape(3)
    hr = np.asarray(radii_m, dtype=np.float64).reshape(-1)
    dist = np.hypot(hp[:, 0] - sensor[0], hp[:, 1] - sensor[1])
    out = np.zeros(len(hp), bool)
    if not (dist <= cfg.max_range_m).any():
        return out
    # a human whose near surface lies beyond every candidate's centre hides none of them: not cast
    cast = dist - hr <= cfg.max_range_m
    hits, free = human_beam_counts(grid, sensor, angles_rad, range_max_m, hp[cast], hr[cast], cfg.occupied_threshold,
                                   cfg.unknown_blocks, solid)  # fmt: skip
    out[cast] = (hits >= cfg.min_beams) & (hits >= cfg.min_visible_fraction * np.maximum(free, 1))
    return out & (dist <= cfg.max_range_m)
