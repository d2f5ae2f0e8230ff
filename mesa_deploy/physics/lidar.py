"""360° 2D LiDAR by pybullet batch ray casting, with ROS ``LaserScan`` output.

Profiles: ``hokuyo`` (the paper's real robot, §VI: a Hokuyo scanner, 5.6 m, 360 beams; we model
0.06–5.6 m at 10 Hz, the URG-04LX figures) and ``lds01`` (the TurtleBot3's stock LDS-01: 360 beams,
0.12–3.5 m, 5 Hz, angle_min 0 as the ROBOTIS driver publishes). All beams of a sweep are cast at
one instant (no motion skew). Ranges get N(0, σ²) noise; out-of-range values follow REP 117:
``+inf`` = nothing within ``range_max``, ``-inf`` = closer than ``range_min``. Rays never hit the
robot itself (collision filter groups).

Walls: the map's walls are vertical boxes (``walls.merge_cells``, every box rotated by the grid's yaw)
that span the scan plane, so a beam meets one exactly where it meets the box's rectangle. By default
(``wall_rays="analytic"``) wall hits are computed in closed form (slab test per box,
:func:`ray_box_distances`, ~0.2 ms per 360-beam sweep against ~30 boxes instead of ~2–3 ms for
``p.rayTestBatch`` plus its list conversions); ``"bullet"`` casts with ``p.rayTestBatch`` against every
static body (kept for checking; tests/physics/test_lidar.py compares the two). Humans are vertical cylinders that
span the scan plane, so a beam meets one exactly where it meets the circle of the cylinder's
cross-section: by default (``human_rays="analytic"``) human hits are computed in closed form
(ray–circle intersection, :func:`ray_circle_distances`) and merged with the Bullet hits (nearest
wins). This gives the same ranges as casting against the cylinder bodies (``"bullet"``, kept for
checking, see tests/physics/test_lidar.py) but Bullet's convex cast against cylinders costs about
0.5 ms per human per 360-beam sweep, which would break the real-time budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ConfigError
from .bullet import p
from .robot import HUMAN_GROUP, WORLD_GROUP
from .types import LaserScan


@dataclass(frozen=True)
class LidarProfile:
    """Sensor parameters."""

    name: str = "hokuyo"
    beams: int = 360  # beams per sweep [-]
    angle_min_rad: float = -math.pi  # first beam angle in base_scan [rad]
    fov_rad: float = 2.0 * math.pi  # angular span; a full circle has beams*inc == 2π [rad]
    range_min_m: float = 0.06
    range_max_m: float = 5.6
    rate_hz: float = 10.0
    noise_std_m: float = 0.01  # Gaussian range noise σ [m]

    def __post_init__(self) -> None:
        if self.beams < 1 or self.beams > 16384:
            raise ConfigError(f"lidar: field 'beams' must be in [1, 16384], got {self.beams!r}")
        if not 0 <= self.range_min_m < self.range_max_m:
            raise ConfigError(
                f"lidar: need 0 <= range_min_m < range_max_m, got {self.range_min_m!r}, {self.range_max_m!r}"
            )
        if not (0 < self.fov_rad <= 2 * math.pi and self.rate_hz > 0 and self.noise_std_m >= 0):
            raise ConfigError(
                f"lidar: bad fov_rad={self.fov_rad!r} / rate_hz={self.rate_hz!r} / noise_std_m={self.noise_std_m!r}"
            )

    @property
    def angle_increment_rad(self) -> float:
        full = math.isclose(self.fov_rad, 2 * math.pi)
        return self.fov_rad / (self.beams if full else max(self.beams - 1, 1))

    def angles(self) -> np.ndarray:
        """(beams,) beam angles [rad] in base_scan."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.beams)


HOKUYO = LidarProfile()
LDS01 = LidarProfile("lds01", 360, 0.0, 2.0 * math.pi, 0.12, 3.5, 5.0, 0.01)
LIDAR_PROFILES: dict[str, LidarProfile] = {"hokuyo": HOKUYO, "lds01": LDS01}


def lidar_profile(name: str, source: str = "<config>") -> LidarProfile:
    try:
        return LIDAR_PROFILES[name]
    except KeyError:
        raise ConfigError(
            f"{source}: field 'lidar' = {name!r} is not one of {sorted(LIDAR_PROFILES)}"
        ) from None


def ranges_from_hits(
    hit: np.ndarray, fraction: np.ndarray, profile: LidarProfile, rng: np.random.Generator | None
) -> np.ndarray:
    """Ray results → LaserScan ranges (pure).

    Args:
        hit: (n,) bool ray hit something; fraction: (n,) hit fraction along a ray of length
            ``range_max_m`` that starts at the sensor centre.
        rng: noise source (None = no noise).
    Returns:
        (n,) float32 ranges [m] with ``±inf`` per REP 117.
    """
    r = fraction * profile.range_max_m
    if rng is not None and profile.noise_std_m > 0:
        r = r + rng.normal(0.0, profile.noise_std_m, size=r.shape)
    out = np.where(hit, r, np.inf)
    out = np.where(hit & (out > profile.range_max_m), np.inf, out)
    out = np.where(hit & (out < profile.range_min_m), -np.inf, out)
    return out.astype(np.float32)


def ray_box_distances(
    origin: np.ndarray,
    directions: np.ndarray,
    centres: np.ndarray,
    half_extents: np.ndarray,
    yaw_rad: float,
) -> np.ndarray:
    """Distance along each ray to the nearest rectangle (pure, closed form: the slab test).

    Kay & Kajiya's slabs (1986): in a box's own axes a ray ``o + t u`` is inside the box for
    ``t ∈ [max_k t_near_k, min_k t_far_k]`` with ``t_{near,far}_k = (∓h_k − o_k) / u_k``; it hits when
    that interval is non-empty and ends at ``t ≥ 0``.

    Args:
        origin: (2,) ray origin [m]; directions: (n, 2) unit vectors (map frame).
        centres: (k, 2) box centres [m]; half_extents: (k, 2) half sizes along the boxes' axes [m];
        yaw_rad: the common rotation of the boxes' axes [rad] (the grid's yaw).
    Returns:
        (n,) distances [m], ``inf`` where a ray meets no box, ``0`` for a box containing the origin.
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, s], [-s, c]])  # map → box axes
    rel = np.ascontiguousarray((np.asarray(centres, dtype=np.float64).reshape(-1, 2) - origin) @ rot.T)
    u = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 2) @ rot.T)
    half = np.ascontiguousarray(np.asarray(half_extents, dtype=np.float64).reshape(-1, 2))
    return _slab_kernel(rel, half, u)


@numba.njit(cache=True)
def _slab_kernel(rel: np.ndarray, half: np.ndarray, u: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """Slab test of n rays from the origin against k boxes (box centres ``rel`` relative to the origin,
    in the boxes' axes); loops instead of (n, k, 2) temporaries: ~40x less time for 360 × 30."""
    n, k = u.shape[0], rel.shape[0]
    out = np.full(n, np.inf)
    for i in range(n):
        ux, uy = u[i, 0], u[i, 1]
        ix = 1.0 / ux if abs(ux) > 1e-12 else 1e12
        iy = 1.0 / uy if abs(uy) > 1e-12 else 1e12
        best = np.inf
        for j in range(k):
            ax, bx = (rel[j, 0] - half[j, 0]) * ix, (rel[j, 0] + half[j, 0]) * ix
            ay, by = (rel[j, 1] - half[j, 1]) * iy, (rel[j, 1] + half[j, 1]) * iy
            t_near = max(min(ax, bx), min(ay, by))
            t_far = min(max(ax, bx), max(ay, by))
            if t_far >= t_near and t_far >= 0.0:
                best = min(best, max(t_near, 0.0))
        out[i] = best
    return out


def ray_circle_distances(
    origin: np.ndarray, directions: np.ndarray, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Distance along each ray to the nearest circle (pure, closed form).

    Args:
        origin: (2,) ray origin [m]; directions: (n, 2) unit vectors; centres: (k, 2) [m];
        radii: (k,) [m].
    Returns:
        (n,) distances [m], ``inf`` where a ray meets no circle, ``0`` for a circle containing the
        origin.
    """
    if centres.shape[0] == 0:
        return np.full(directions.shape[0], np.inf)
    rel = centres - origin  # (k, 2)
    b = directions @ rel.T  # (n, k) projection of the centre on the ray
    c = np.sum(rel * rel, axis=-1) - radii * radii  # (k,) > 0: origin outside
    disc = b * b - c[None, :]
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    t = np.where((disc >= 0) & (t >= 0), t, np.inf)
    t = np.where(c[None, :] <= 0, 0.0, t)
    return t.min(axis=1)


class Lidar:
    """Casts sweeps from a pose in one pybullet client.

    Args:
        client: pybullet client id; profile: :class:`LidarProfile`;
        human_rays: ``"analytic"`` (humans as circles, closed form) or ``"bullet"`` (ray cast
            against the human bodies too).
        wall_rays: ``"analytic"`` (the boxes of ``walls``, closed form) or ``"bullet"`` (ray cast
            against every static body).
        walls: (centres (k, 2) [m], half extents (k, 2) [m], yaw [rad], height [m]) of the wall boxes
            standing on z = 0 (:func:`~.walls.boxes_to_world`); needed for ``wall_rays="analytic"``.
    Raises:
        ConfigError: unknown mode, or analytic wall rays without ``walls``.
    """

    def __init__(
        self,
        client: int,
        profile: LidarProfile,
        human_rays: str = "analytic",
        wall_rays: str = "bullet",
        walls: tuple[np.ndarray, np.ndarray, float, float] | None = None,
    ) -> None:
        for name, mode in (("human_rays", human_rays), ("wall_rays", wall_rays)):
            if mode not in ("analytic", "bullet"):
                raise ConfigError(f"lidar: {name} = {mode!r} is not one of ['analytic', 'bullet']")
        if wall_rays == "analytic" and walls is None:
            raise ConfigError("lidar: wall_rays = 'analytic' needs the wall boxes")
        self.client = client
        self.profile = profile
        self.human_rays = human_rays
        self.wall_rays = wall_rays
        self.walls = walls
        # what Bullet's ray batch has to hit (0: no Bullet cast at all)
        self._mask = (WORLD_GROUP if wall_rays == "bullet" else 0) | (
            HUMAN_GROUP if human_rays == "bullet" else 0
        )
        a = profile.angles()
        self._unit = np.stack([np.cos(a), np.sin(a)], axis=-1)  # (n, 2) beam directions in base_scan
        self._dirs = self._unit * profile.range_max_m

    def cast(
        self,
        xyz: np.ndarray,
        yaw_rad: float,
        stamp_ns: int,
        rng: np.random.Generator | None,
        humans: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> LaserScan:
        """One sweep from sensor position ``xyz`` (3,) [m] with heading ``yaw_rad`` (horizontal plane).

        Args:
            humans: (centres (k, 2) [m], radii (k,) [m]) of the human cylinders at the sweep time,
                used in ``"analytic"`` mode (ignored in ``"bullet"`` mode).

        Every source (analytic walls, Bullet's cast, analytic humans) gives a distance per beam; the
        nearest wins.
        """
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        d = self._unit
        n = d.shape[0]
        prof = self.profile
        unit = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=-1)  # (n, 2) map frame
        origin = np.asarray(xyz[:2], dtype=np.float64)
        t = np.full(n, np.inf)  # nearest hit along each beam [m]
        if self.wall_rays == "analytic":
            centres, half, grid_yaw, height = self.walls  # type: ignore[misc]
            if 0.0 <= float(xyz[2]) <= height:  # else the scan plane passes above (or below) every wall
                t = ray_box_distances(origin, unit, centres, half, grid_yaw)
        if self._mask:
            frm = np.empty((n, 3))
            frm[:] = xyz
            to = frm.copy()
            to[:, :2] += unit * prof.range_max_m
            res = p.rayTestBatch(
                frm.tolist(),
                to.tolist(),
                numThreads=1,
                collisionFilterMask=self._mask,
                physicsClientId=self.client,
            )
            cols = list(zip(*res))
            bt = np.where(
                np.array(cols[0]) >= 0, np.array(cols[2], dtype=np.float64) * prof.range_max_m, np.inf
            )
            t = np.minimum(t, bt)
        if self.human_rays == "analytic" and humans is not None and humans[0].shape[0]:
            t = np.minimum(t, ray_circle_distances(origin, unit, humans[0], humans[1]))
        hit = t <= prof.range_max_m
        frac = np.where(hit, t / prof.range_max_m, 1.0)
        return LaserScan(
            stamp_ns=int(stamp_ns),
            frame_id="base_scan",
            angle_min_rad=prof.angle_min_rad,
            angle_max_rad=prof.angle_min_rad + (n - 1) * prof.angle_increment_rad,
            angle_increment_rad=prof.angle_increment_rad,
            time_increment_s=1.0 / prof.rate_hz / n,
            scan_time_s=1.0 / prof.rate_hz,
            range_min_m=prof.range_min_m,
            range_max_m=prof.range_max_m,
            ranges=ranges_from_hits(hit, frac, prof, rng),
        )
