"""Human detection from one LiDAR scan: static-map removal, segmentation, split/merge, circle fit.

Pipeline (after the ``obstacle_detector`` package's idea of grouping scan points and fitting circles;
own implementation):

1. **Map frame** — scan returns are converted to map-frame points (:func:`~.scan.scan_to_points`)
   with the localiser's pose; points beyond ``max_range_m`` are dropped. With ``refine_pose`` the
   pose is first aligned to the map (:mod:`.scan_match`): between filter updates the localiser's
   pose carries the odometry's yaw drift (degrees), which would turn distant wall points into
   false detections.
2. **Static removal** — a point within ``static_tolerance_m`` (+ the localisation margin, below) of a
   solid map cell is explained by the map (exact Euclidean distance transform of the map, computed
   once). Solid = occupied (≥ ``occupied_threshold``) and, with ``unknown_is_static``, unknown (-1): a
   SLAM map is unknown outside its ragged walls and inside pillars, and the world there is solid. The
   localisation margin is ``min(pose_std_gain · σ, max_pose_margin_m)`` for the position standard
   deviation ``σ`` the caller passes (the localiser's covariance): a pose known to ±5 cm places wall
   points up to ~10 cm off the wall.
3. **Segmentation** — consecutive remaining points (in beam order) belong to one group while their
   distance is below ``group_distance_m + group_beam_factor · r · angle_increment`` (the spacing of
   two neighbouring beams at range ``r`` grows linearly with ``r``) *and* their beams are at most
   ``max_beam_gap`` apart: a beam in between that hit the map (removed as static), returned nothing
   or lay beyond ``max_range_m`` saw *through* the gap, so the points on either side belong to
   different objects (two people walking side by side in front of a wall). On a full 360° scan the
   last and the first group are joined when close.
4. **Split** — a group is split at the point ``j`` maximising the *concavity depth*
   ``r_j - max(min r left of j, min r right of j)`` when it exceeds ``split_depth_m``: a convex arc
   (one person) has depth 0 everywhere, two people side by side form a "W" whose middle point lies
   deeper than both arcs. Applied recursively.
5. **Circle fit** — algebraic least squares (Kåsa: ``x² + y² + D x + E y + F = 0``), accepted when its
   centre lies behind the arc (seen from the sensor) and its radius is within
   [``min_radius_m``, ``max_radius_m``]; otherwise (too few or nearly collinear points) the radius is
   ``clip(half chord, min, max)`` and the centre is the point mean pushed away from the sensor by it.
6. **Merge** — circles whose centres are closer than ``max(r1, r2)`` are merged (points pooled, refit).
7. **Reject** — fewer than ``min_points`` points; a chord longer than ``2 · max_radius_m`` (walls,
   furniture absent from the map); an extent ``chord + r · angle_increment`` (the chord plus one beam
   spacing, what the points can under-measure) below ``2 · min_radius_m`` (table legs, poles); a centre
   closer than ``centre_clearance_m`` to a solid map cell (a person's centre is at least its radius,
   ≥ 0.2 m, from any wall; a circle centred in or at a wall is a remnant of the wall or of a mapped
   pillar the map draws slightly smaller than it is).

Static round obstacles that the map does *not* explain (a pillar or bin absent from the map) are
recognised over time by the tracker (:mod:`.tracking`, static-obstacle memory).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from ..errors import ConfigError
from .map_file import OCCUPIED_MIN, OccupancyMap
from .scan import ScanData, scan_to_points
from .scan_match import DistanceField, ScanMatchConfig, move_points, refine_pose


@dataclass(frozen=True)
class DetectorConfig:
    """Detection parameters (humans of radius 0.2–0.6 m as in the paper's simulation)."""

    max_range_m: float = 5.6  # ignore returns farther than this [m]
    static_tolerance_m: float = 0.15  # a point this close to a map obstacle is static [m]
    group_distance_m: float = 0.10  # base neighbour distance inside a group [m]
    group_beam_factor: float = 1.0  # + this many beam spacings at the point's range [-]
    split_depth_m: float = 0.05  # concavity depth that splits a group [m]
    min_points: int = 3  # fewer points: no detection [-]
    min_radius_m: float = 0.1  # smallest human radius accepted [m]
    max_radius_m: float = 0.6  # largest human radius accepted [m]
    occupied_threshold: int = OCCUPIED_MIN  # map values ≥ this are obstacles
    max_beam_gap: int = 1  # consecutive points of a group are at most this many beams apart (0: no limit) [-]
    refine_pose: bool = True  # align the scan to the map before static removal (needs a map) [-]
    unknown_is_static: bool = True  # unknown map cells (-1) explain scan points like occupied ones [-]
    pose_std_gain: float = 2.0  # localisation margin = gain x position std (2 σ) [-]
    max_pose_margin_m: float = 0.10  # cap of the localisation margin [m]
    centre_clearance_m: float = 0.10  # a circle centred closer than this to a solid cell is the map's [m]
    scan_match: ScanMatchConfig = field(default_factory=ScanMatchConfig)

    def __post_init__(self) -> None:
        if self.max_beam_gap < 0:
            raise ConfigError(f"DetectorConfig: field 'max_beam_gap' must be ≥ 0, got {self.max_beam_gap}")
        for name in (
            "max_range_m",
            "static_tolerance_m",
            "group_distance_m",
            "group_beam_factor",
            "split_depth_m",
            "min_radius_m",
            "max_radius_m",
            "pose_std_gain",
            "max_pose_margin_m",
            "centre_clearance_m",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"DetectorConfig: field '{name}' must be finite and ≥ 0, got {v!r}")
        if self.min_radius_m > self.max_radius_m:
            raise ConfigError(
                f"DetectorConfig: min_radius_m {self.min_radius_m} > max_radius_m {self.max_radius_m}"
            )
        if self.min_points < 2:
            raise ConfigError(f"DetectorConfig: field 'min_points' must be ≥ 2, got {self.min_points}")


@dataclass(frozen=True)
class Detections:
    """Circles found in one scan (map frame).

    Attributes:
        centers_xy: (D, 2) circle centres [m].
        radii_m: (D,) radii [m].
        n_points: (D,) points supporting each circle.
        stamp_ns: the scan's stamp.
        n_dynamic_points: points left after static removal (for diagnostics).
        pose_xy_yaw: (3,) robot pose the points were placed with (after ``refine_pose``); None when
            not recorded.
        pose_refined: whether scan matching changed the given pose.
    """

    centers_xy: np.ndarray
    radii_m: np.ndarray
    n_points: np.ndarray
    stamp_ns: int
    n_dynamic_points: int = 0
    pose_xy_yaw: np.ndarray | None = None
    pose_refined: bool = False


def fit_circle(
    points: np.ndarray, sensor_xy: np.ndarray, min_radius_m: float, max_radius_m: float
) -> tuple[np.ndarray, float, bool]:
    """Fit a circle to (n, 2) arc points seen from ``sensor_xy`` (:func:`fit_circles` of one group).

    Returns:
        centre (2,), radius [m], and whether the algebraic fit was used (False: fallback, see module).
    """
    c, r, algebraic = fit_circles(points, [np.arange(len(points))], sensor_xy, min_radius_m, max_radius_m)
    return c[0], float(r[0]), bool(algebraic[0])


def fit_circles(
    points: np.ndarray,
    groups: list[np.ndarray],
    sensor_xy: np.ndarray,
    min_radius_m: float,
    max_radius_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Circles through every group of row indices into ``points`` (M, 2) at once (one set of sums).

    Kåsa's least squares in coordinates centred on each group's mean: there Σu = Σv = 0, so the normal
    equations of x² + y² + D x + E y + F = 0 split into a 2 x 2 system for (D, E) and F = -mean(z) (the
    same solution as lstsq on [x y 1] for a full-rank fit, without an SVD per group). Accepted when the
    system is not singular (collinear points: a wall, a straight edge), the centre lies behind the
    points (seen from the sensor) and the radius is within bounds; otherwise the fallback: radius
    ``clip(half chord)``, centre the mean pushed away from the sensor by it.

    Returns:
        centres (G, 2), radii (G,) and whether the algebraic fit was used (G,) bool. Groups must not
        be empty.
    """
    n = np.array([len(g) for g in groups], dtype=np.int64)
    if len(n) == 0:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool)
    starts = np.r_[0, np.cumsum(n)[:-1]]
    pts = points[np.concatenate(groups)]
    mean = np.add.reduceat(pts, starts, axis=0) / n[:, None]
    u, v = (pts - np.repeat(mean, n, axis=0)).T
    z = u * u + v * v
    suu, suv, svv, suz, svz = np.add.reduceat(np.stack([u * u, u * v, v * v, u * z, v * z]), starts, axis=1)
    det = suu * svv - suv * suv
    algebraic = (n >= 3) & (det > 1e-12 * np.maximum(suu * svv, 1e-300))
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(algebraic, -(suz * svv - svz * suv) / det, 0.0)
        e = np.where(algebraic, -(svz * suu - suz * suv) / det, 0.0)
    centre = mean - 0.5 * np.column_stack([d, e])
    radius = np.sqrt(0.25 * (d * d + e * e) + np.add.reduceat(z, starts) / n)
    behind = np.hypot(*(centre - sensor_xy).T) > np.hypot(*(mean - sensor_xy).T)
    algebraic &= behind & (radius >= min_radius_m) & (radius <= max_radius_m)
    chord = np.hypot(*(pts[starts + n - 1] - pts[starts]).T)
    r_fb = np.clip(0.5 * chord, min_radius_m, max_radius_m)
    away = mean - sensor_xy
    norm = np.hypot(away[:, 0], away[:, 1])
    away = np.where(norm[:, None] > 0, away / np.where(norm > 0, norm, 1.0)[:, None], [1.0, 0.0])
    centre = np.where(algebraic[:, None], centre, mean + r_fb[:, None] * away)
    return centre, np.where(algebraic, radius, r_fb), algebraic


Circle = tuple[np.ndarray, float, np.ndarray]  # centre (2,), radius [m], point indices


def merge_overlapping(circles: list[Circle], refit: Callable[[np.ndarray], Circle]) -> list[Circle]:
    """Repeatedly pool the first pair ``(i, j)``, ``i < j`` in list order, whose centres are closer than the
    larger radius: ``circles[i] = refit(indices_i ++ indices_j)``, ``circles[j]`` removed. Until no pair
    overlaps. One distance matrix per merge instead of a Python loop over pairs.
    """
    circles = list(circles)
    while len(circles) > 1:
        cs = np.array([c[0] for c in circles])
        rs = np.array([c[1] for c in circles])
        dist = np.hypot(cs[:, None, 0] - cs[None, :, 0], cs[:, None, 1] - cs[None, :, 1])
        close = np.triu(dist < np.maximum(rs[:, None], rs[None, :]), 1)
        if not close.any():
            break
        i, j = np.argwhere(close)[0]  # row-major: smallest i, then smallest j
        circles[i] = refit(np.r_[circles[i][2], circles[j][2]])
        circles.pop(j)
    return circles


def _split(ranges: np.ndarray, depth_m: float) -> list[tuple[int, int]]:
    """Recursive concavity split of one group → list of [start, stop) index ranges."""
    n = len(ranges)
    if n < 5:
        return [(0, n)]
    left = np.minimum.accumulate(ranges)
    right = np.minimum.accumulate(ranges[::-1])[::-1]
    depth = ranges[1:-1] - np.maximum(left[:-2], right[2:])
    j = int(np.argmax(depth)) + 1
    if depth[j - 1] <= depth_m:
        return [(0, n)]
    a = _split(ranges[:j], depth_m)
    b = _split(ranges[j + 1 :], depth_m)
    return a + [(s + j + 1, e + j + 1) for s, e in b]


class HumanDetector:
    """Per-scan human detector on one static map (see module doc).

    Args:
        grid: static map (its obstacles explain scan points); None: nothing is static.
        config: parameters.
    """

    def __init__(self, grid: OccupancyMap | None, config: DetectorConfig | None = None) -> None:
        self.config = config or DetectorConfig()
        self.grid = grid
        self._field: DistanceField | None = None
        if grid is not None:
            occ = grid.solid(self.config.occupied_threshold, unknown_solid=self.config.unknown_is_static)
            self._dist = (
                ndimage.distance_transform_edt(~occ) * grid.resolution_m
                if occ.any()
                else np.full(grid.shape, np.inf)
            )
            self._field = DistanceField(grid, self._dist) if occ.any() else None

    def static_distance(self, xy: np.ndarray) -> np.ndarray:
        """(M,) distance [m] of map-frame points (M, 2) to the nearest map obstacle (inf off the map)."""
        if self.grid is None:
            return np.full(len(xy), np.inf)
        rc = self.grid.world_to_cell(xy)
        ok = self.grid.in_bounds(rc)
        out = np.full(len(xy), np.inf)
        out[ok] = self._dist[rc[ok, 0], rc[ok, 1]]
        return out

    def detect(
        self,
        scan: ScanData,
        robot_pose_xy_yaw: np.ndarray,
        sensor_offset: np.ndarray = (0.0, 0.0, 0.0),
        pose_std_m: float = 0.0,
    ) -> Detections:
        """Detect humans in ``scan`` taken at ``robot_pose_xy_yaw`` (3,) (map frame); ``pose_std_m``: the
        position standard deviation of that pose (widens the static tolerance, module doc step 2)."""
        cfg = self.config
        sigma = float(pose_std_m) if math.isfinite(pose_std_m) and pose_std_m > 0 else 0.0
        tolerance = cfg.static_tolerance_m + min(cfg.pose_std_gain * sigma, cfg.max_pose_margin_m)
        pose = np.asarray(robot_pose_xy_yaw, dtype=np.float64).reshape(3)
        pts = scan_to_points(scan, pose, sensor_offset)
        keep = pts.range_m <= cfg.max_range_m
        xy, rng_m, beam = pts.points_xy[keep], pts.range_m[keep], pts.beam_index[keep]
        origin = pts.origin_xy
        refined = False
        if cfg.refine_pose and self.grid is not None and self._field is not None and len(xy):
            m = refine_pose(self._field, xy, pose, cfg.scan_match)
            if m.matched:
                xy = move_points(xy, pose, m.pose_xy_yaw)
                origin = move_points(origin[None], pose, m.pose_xy_yaw)[0]
                pose, refined = m.pose_xy_yaw, True
        dyn = self.static_distance(xy) > tolerance
        xy, rng_m, beam = xy[dyn], rng_m[dyn], beam[dyn]
        empty = Detections(
            np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), scan.stamp_ns, len(xy), pose, refined
        )
        if len(xy) == 0:
            return empty
        inc = abs(scan.angle_increment_rad)
        n_beams = len(scan.ranges)
        gap = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        thresh = cfg.group_distance_m + cfg.group_beam_factor * inc * np.maximum(rng_m[:-1], rng_m[1:])
        cut = gap > thresh
        if cfg.max_beam_gap:
            cut |= np.diff(beam) > cfg.max_beam_gap
        breaks = np.flatnonzero(cut) + 1
        bounds = list(zip(np.r_[0, breaks], np.r_[breaks, len(xy)]))
        groups = [np.arange(s, e) for s, e in bounds]
        full_circle = n_beams * inc >= 2 * math.pi - 1.5 * inc
        if full_circle and len(groups) > 1:
            d = np.linalg.norm(xy[-1] - xy[0])
            wrap_gap = int(beam[0]) + n_beams - int(beam[-1])
            if d <= cfg.group_distance_m + cfg.group_beam_factor * inc * max(rng_m[0], rng_m[-1]) and (
                not cfg.max_beam_gap or wrap_gap <= cfg.max_beam_gap
            ):
                groups[0] = np.r_[groups[-1], groups[0]]
                groups.pop()
        # split
        parts: list[np.ndarray] = []
        for g in groups:
            for s, e in _split(rng_m[g], cfg.split_depth_m):
                parts.append(g[s:e])
        # fit (all parts at once), merge overlapping circles
        parts = [g for g in parts if len(g) >= cfg.min_points]
        centres, radii, _ = fit_circles(xy, parts, origin, cfg.min_radius_m, cfg.max_radius_m)
        circles = [(centres[k], float(radii[k]), g) for k, g in enumerate(parts)]

        def refit(g: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
            g = g[np.argsort(beam[g], kind="stable")]
            c, r, _ = fit_circle(xy[g], origin, cfg.min_radius_m, cfg.max_radius_m)
            return c, r, g

        circles = merge_overlapping(circles, refit)
        out = []
        for c, r, g in circles:
            chord = math.dist(xy[g[-1]], xy[g[0]])
            if chord > 2 * cfg.max_radius_m or chord + inc * float(rng_m[g].max()) < 2 * cfg.min_radius_m:
                continue
            out.append((c, r, len(g)))
        if out and self.grid is not None:
            clear = self.static_distance(np.array([o[0] for o in out])) >= cfg.centre_clearance_m
            out = [o for o, ok in zip(out, clear) if ok]
        if not out:
            return empty
        return Detections(
            centers_xy=np.array([o[0] for o in out]),
            radii_m=np.array([o[1] for o in out]),
            n_points=np.array([o[2] for o in out], dtype=np.int64),
            stamp_ns=scan.stamp_ns,
            n_dynamic_points=len(xy),
            pose_xy_yaw=pose,
            pose_refined=refined,
        )
