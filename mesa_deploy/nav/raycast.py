"""Synthetic LiDAR: ray casting against an occupancy grid and discs (for tests and benchmarks).

Grid rays are marched at ``step = resolution / 4`` and stop at the first occupied cell (accuracy
≈ step); disc hits are exact (ray–circle intersection). Pure numpy; the physics world has its own
LiDAR (pybullet ray tests).
"""

from __future__ import annotations

import numpy as np

from ..se2 import compose
from .map_file import OCCUPIED_MIN, OccupancyMap
from .scan import ScanData


def raycast(
    grid: OccupancyMap | None,
    sensor_xy_yaw: np.ndarray,
    angles_rad: np.ndarray,
    range_max_m: float,
    circles_xyr: np.ndarray | None = None,
    occupied_threshold: int = OCCUPIED_MIN,
) -> np.ndarray:
    """(B,) ranges [m] (``inf`` = nothing within ``range_max_m``) for beams at ``angles_rad`` (sensor frame).

    Args:
        grid: static map (None: no walls).
        sensor_xy_yaw: (3,) sensor pose in the map frame.
        angles_rad: (B,) beam angles relative to the sensor heading.
        range_max_m: maximum range [m].
        circles_xyr: optional (C, 3) discs (x, y, radius) [m] in the map frame.
    """
    sx, sy, syaw = (float(v) for v in sensor_xy_yaw)
    a = syaw + np.asarray(angles_rad, dtype=np.float64)
    dx, dy = np.cos(a), np.sin(a)
    best = np.full(len(a), np.inf)
    if grid is not None:
        step = grid.resolution_m / 4.0
        t = np.arange(step, range_max_m + step, step)
        px = sx + dx[:, None] * t[None, :]
        py = sy + dy[:, None] * t[None, :]
        rc = grid.world_to_cell(np.stack([px, py], axis=-1))
        inside = grid.in_bounds(rc)
        occ = np.zeros(px.shape, bool)
        occ[inside] = grid.data[rc[..., 0][inside], rc[..., 1][inside]] >= occupied_threshold
        hit = occ.any(axis=1)
        first = np.argmax(occ, axis=1)
        best = np.where(hit, t[first], np.inf)
    if circles_xyr is not None and len(circles_xyr):
        c = np.asarray(circles_xyr, dtype=np.float64)
        ox = sx - c[:, 0]
        oy = sy - c[:, 1]
        # |o + t d|² = r²  →  t² + 2 (o·d) t + |o|² - r² = 0
        b = dx[:, None] * ox[None, :] + dy[:, None] * oy[None, :]
        cc = (ox * ox + oy * oy - c[:, 2] ** 2)[None, :]
        disc = b * b - cc
        with np.errstate(invalid="ignore"):
            t_hit = -b - np.sqrt(disc)
        t_hit = np.where((disc >= 0) & (t_hit > 0), t_hit, np.inf)
        best = np.minimum(best, t_hit.min(axis=1))
    return np.where(best <= range_max_m, best, np.inf)


def synthetic_scan(
    grid: OccupancyMap | None,
    robot_xy_yaw: np.ndarray,
    *,
    n_beams: int = 360,
    range_min_m: float = 0.12,
    range_max_m: float = 3.5,
    sensor_offset: np.ndarray = (0.0, 0.0, 0.0),
    circles_xyr: np.ndarray | None = None,
    noise_std_m: float = 0.0,
    rng: np.random.Generator | None = None,
    stamp_ns: int = 0,
) -> ScanData:
    """A 360° :class:`ScanData` seen from ``robot_xy_yaw`` (TurtleBot3 LDS-01-like defaults).

    ``noise_std_m`` adds Gaussian range noise (needs ``rng``).
    """
    inc = 2 * np.pi / n_beams
    angles = np.arange(n_beams) * inc
    sensor = compose(np.asarray(robot_xy_yaw, dtype=np.float64), np.asarray(sensor_offset, dtype=np.float64))
    r = raycast(grid, sensor, angles, range_max_m, circles_xyr)
    if noise_std_m > 0:
        assert rng is not None, "noise needs an rng"
        fin = np.isfinite(r)
        r[fin] += rng.normal(0.0, noise_std_m, fin.sum())
    return ScanData(
        angle_min_rad=0.0,
        angle_increment_rad=inc,
        range_min_m=range_min_m,
        range_max_m=range_max_m,
        ranges=r.astype(np.float32),
        stamp_ns=stamp_ns,
    )


def synthetic_room(source: str = "synthetic-room") -> OccupancyMap:
    """4 m x 10 m room at 5 cm with a few asymmetric features (walls 10 cm thick): the map the nav tests
    and benchmarks localise and detect in."""
    d = np.zeros((80, 200), np.int8)
    d[:2, :] = d[-2:, :] = 100
    d[:, :2] = d[:, -2:] = 100
    d[0:20, 60:64] = 100
    d[50:80, 120:124] = 100
    d[30:36, 150:160] = 100
    return OccupancyMap(data=d, resolution_m=0.05, source=source)
