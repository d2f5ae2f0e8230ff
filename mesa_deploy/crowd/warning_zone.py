"""Dynamic warning zones around humans (DESIGN.md §3, after Samsani 2021 / Montero 2023).

A human's warning zone is a circular sector centred on the human, pointing along its velocity:

* radius      ``r_wz = r_i + max(k_step · step_length(s), min_extent)`` with ``step_length(s) = s · t_step``
* opening     ``θ(s) = (11π/6) · exp(−1.4 s) + π/6``  (2π when standing, → π/6 when fast)

where ``s`` is the human's speed [m/s]. The robot "enters" the zone when its disc (radius ``r_r``)
intersects the sector. The signed gap ``k_wz = dist(robot centre, sector) − r_r`` is ≤ 0 exactly when it
does; inside the angular range this is ``d_i − r_wz − r_r``, the paper's ``k_wz = d_i − r_wz − r_ih``
with our ``r_wz`` already containing ``r_i`` (see docs/reward.md for that reading).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..se2 import wrap


@dataclass(frozen=True)
class WarningZoneConfig:
    t_step_s: float = 0.5  # duration of one human step; step length = speed * t_step [s]
    k_step: float = 2.0  # how many steps ahead the zone reaches [-]
    min_extent_m: float = 0.0  # floor on the zone's reach beyond the body (0 = formula as in DESIGN.md) [m]
    angle_wide_rad: float = 11 * np.pi / 6  # θ(0) − θ(∞) [rad]
    angle_decay_spm: float = 1.4  # exponential decay of the opening with speed [s/m]
    angle_narrow_rad: float = np.pi / 6  # opening at high speed [rad]

    def __post_init__(self) -> None:
        for name in ("t_step_s", "k_step", "min_extent_m", "angle_decay_spm"):
            if getattr(self, name) < 0:
                raise ValueError(f"warning_zone.{name} must be >= 0, got {getattr(self, name)!r}")


def zone_radius(speed: np.ndarray, radius: np.ndarray, cfg: WarningZoneConfig) -> np.ndarray:
    """Sector radius ``r_wz`` [m] for human speed [m/s] and body radius [m] (broadcast)."""
    reach = np.maximum(cfg.k_step * speed * cfg.t_step_s, cfg.min_extent_m)
    return radius + reach


def zone_angle(speed: np.ndarray, cfg: WarningZoneConfig) -> np.ndarray:
    """Full opening angle θ(s) [rad] of the sector, clipped to 2π."""
    theta = cfg.angle_wide_rad * np.exp(-cfg.angle_decay_spm * speed) + cfg.angle_narrow_rad
    return np.minimum(theta, 2 * np.pi)


def distance_to_sector(
    point: np.ndarray, apex: np.ndarray, heading: np.ndarray, radius: np.ndarray, angle: np.ndarray
) -> np.ndarray:
    """Euclidean distance from ``point`` to a filled circular sector (0 inside).

    Args:
        point, apex: (..., 2) [m]. heading: (...) direction of the sector's axis [rad].
        radius: (...) sector radius [m]. angle: (...) full opening [rad] in [0, 2π].
    Returns:
        (...) distance [m].
    """
    rel = point - apex
    dist = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0]) - heading
    bearing = wrap(bearing)
    half = 0.5 * angle
    in_wedge = np.abs(bearing) <= half
    d_wedge = np.maximum(dist - radius, 0.0)
    # Outside the wedge the nearest point is on the nearer bounding radius (a segment from the apex).
    edge_bearing = np.abs(bearing) - half  # angle between the point and the nearer edge, in (0, π]
    along = dist * np.cos(edge_bearing)
    perp = dist * np.sin(edge_bearing)
    d_edge = np.where(
        along <= 0.0, dist, np.where(along >= radius, np.hypot(along - radius, perp), np.abs(perp))
    )
    return np.where(in_wedge, d_wedge, d_edge)


def warning_zone_gap(
    robot_pos: np.ndarray,
    robot_radius: np.ndarray,
    human_pos: np.ndarray,
    human_vel: np.ndarray,
    human_radius: np.ndarray,
    cfg: WarningZoneConfig,
) -> np.ndarray:
    """Signed gap ``k_wz`` [m] between the robot disc and each human's warning zone (≤ 0: intruding).

    Shapes: robot_pos (..., 2), robot_radius scalar or (...), human_pos/human_vel (..., N, 2),
    human_radius (..., N) → (..., N); leading dims broadcast. A standing human's zone is a full circle.
    """
    speed = np.hypot(human_vel[..., 0], human_vel[..., 1])
    heading = np.arctan2(human_vel[..., 1], human_vel[..., 0])
    r_wz = zone_radius(speed, human_radius, cfg)
    theta = zone_angle(speed, cfg)
    d = distance_to_sector(robot_pos[..., None, :], human_pos, heading, r_wz, theta)
    return d - np.asarray(robot_radius)[..., None]


def sector_polygon(apex: np.ndarray, heading: float, radius: float, angle: float, n: int = 32) -> np.ndarray:
    """Polygon (n+2, 2) outlining a sector, for drawing."""
    ts = heading + np.linspace(-angle / 2, angle / 2, n)
    arc = apex + radius * np.stack([np.cos(ts), np.sin(ts)], axis=-1)
    if angle >= 2 * np.pi - 1e-9:
        return arc
    return np.vstack([apex, arc, apex])
