"""Localisation health (OK / DEGRADED / LOST) and beam rejection for the particle filter.

**Beam rejection** (:func:`reject_beams`): before a filter update the scan's beams are projected from
the predicted pose (last ``map → odom`` composed with the odometry). A beam is not scored when its
endpoint lies on a detected person (within the person's radius + ``person_margin_m`` of a track
centre predicted to the scan time) or on an unknown map cell (value -1, 205 in a trinary PGM) farther
than ``unknown_margin_m`` from an occupied cell (an endpoint on the unknown rim right behind a wall is
a wall hit and is kept). Unless the filter is LOST (or relocalising globally), the update also drops
beams ending ``unmapped_m`` or more from the map at the predicted pose (people the detector missed),
unless that would be more than ``unmapped_max_fraction`` of them (at a wrong pose most beams look
unmapped: then none are dropped); health is judged without this step. Rejected beams become NaN, i.e.
invalid for every later stage (likelihood field, see-through check, scan matching). With fewer than ``min_scored_beams`` valid beams left the
filter skips the measurement update (odometry only) instead of trusting a handful of beams.

**Health** (:class:`HealthMonitor`): after every update three numbers at the estimate:

* ``score`` — the share of the scored beams whose endpoint lies within ``hit_m`` of the map (the
  scan-match score of the mean pose; people not rejected lower it, so it alone never declares LOST);
* ``through`` — the share of checkable beams that pass *through* mapped walls
  (:func:`.global_loc.see_through`; people only shorten beams, so a crowd cannot raise it);
* ``std_xy_m`` — the position standard deviation of the estimate's cluster (√ of the largest
  eigenvalue of the x/y covariance).

An update is *bad* when ``score < degraded_score`` or ``through > degraded_through`` or
``std_xy_m > degraded_std_m``, and carries *lost evidence* when ``score < lost_score`` or
``through > lost_through``. The state is DEGRADED after ``degraded_updates`` bad updates in a row,
LOST after ``lost_updates`` updates with lost evidence in a row, and OK again after
``recover_updates`` good updates in a row (hysteresis both ways).

What the filter does while the health is not OK (local relocalisation, random particles, global
re-seeding) is the divergence recovery, :mod:`.loc_recovery`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

from ..errors import ConfigError
from ..se2 import compose
from .map_file import OccupancyMap
from .scan import ScanData


class Health(str, Enum):
    """Localisation health states (the node publishes the value as diagnostics value ``health``)."""

    OK = "OK"
    DEGRADED = "DEGRADED"
    LOST = "LOST"


@dataclass(frozen=True)
class HealthConfig:
    """Health thresholds and beam rejection parameters."""

    hit_m: float = (
        0.2  # a scored beam "hits" the map when its endpoint is this close to it at the estimate [m]
    )
    degraded_score: float = 0.5  # bad update below this hit share [-]
    degraded_through: float = 0.08  # ... or above this see-through share [-]
    degraded_std_m: float = 0.5  # ... or above this position std [m]
    lost_score: float = 0.2  # lost evidence below this hit share [-]
    lost_through: float = 0.2  # ... or above this see-through share [-]
    degraded_updates: int = 2  # bad updates in a row → DEGRADED [-]
    lost_updates: int = 5  # updates with lost evidence in a row → LOST [-]
    recover_updates: int = 3  # good updates in a row → OK [-]
    person_margin_m: float = 0.15  # beams ending within a person's radius + this are not scored [m]
    person_radius_m: float = 0.3  # radius used for a track without one [m]
    max_track_age_s: float = 1.0  # tracks older than this (at the scan time) are ignored [s]
    unknown_margin_m: float = (
        0.1  # an endpoint on an unknown cell farther than this from a wall is not scored [m]
    )
    min_scored_beams: int = 40  # fewer valid beams left after rejection: odometry-only update [-]
    unmapped_m: float = (
        0.3  # unless LOST: an endpoint this far from the map at the predicted pose is not scored (0 off) [m]
    )
    unmapped_max_fraction: float = (
        0.7  # ... unless more than this share of the beams would go (then none go) [-]
    )

    def __post_init__(self) -> None:
        for name in (
            "hit_m",
            "degraded_score",
            "degraded_through",
            "degraded_std_m",
            "lost_score",
            "lost_through",
            "person_margin_m",
            "person_radius_m",
            "max_track_age_s",
            "unknown_margin_m",
            "unmapped_m",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"HealthConfig: field '{name}' must be finite and ≥ 0, got {v!r}")
        for name in ("degraded_updates", "lost_updates", "recover_updates"):
            if getattr(self, name) < 1:
                raise ConfigError(f"HealthConfig: field '{name}' must be ≥ 1, got {getattr(self, name)!r}")
        if not 0.0 <= self.unmapped_max_fraction <= 1.0:
            raise ConfigError(
                f"HealthConfig: field 'unmapped_max_fraction' must be in [0, 1], got "
                f"{self.unmapped_max_fraction!r}"
            )
        if self.min_scored_beams < 0:
            raise ConfigError(
                f"HealthConfig: field 'min_scored_beams' must be ≥ 0, got {self.min_scored_beams!r}"
            )


@dataclass(frozen=True)
class HealthSample:
    """The numbers of one update (see module doc); NaN where not computable."""

    score: float
    through: float
    std_xy_m: float


class HealthMonitor:
    """Counts bad / lost / good updates and keeps the state (module doc)."""

    def __init__(self, config: HealthConfig | None = None) -> None:
        self.config = config or HealthConfig()
        self.reset()

    def reset(self) -> None:
        self.state = Health.OK
        self.n_bad = self.n_lost = self.n_good = 0
        self.last = HealthSample(float("nan"), float("nan"), float("nan"))

    def bad(self, s: HealthSample) -> bool:
        c = self.config
        return bool(
            s.score < c.degraded_score or s.through > c.degraded_through or s.std_xy_m > c.degraded_std_m
        )

    def lost_evidence(self, s: HealthSample) -> bool:
        c = self.config
        return bool(s.score < c.lost_score or s.through > c.lost_through)

    def update(self, sample: HealthSample) -> Health:
        """Feed one update's numbers (NaN compares False: no verdict from that number)."""
        c = self.config
        self.last = sample
        bad = self.bad(sample)
        self.n_bad, self.n_good = (self.n_bad + 1, 0) if bad else (0, self.n_good + 1)
        self.n_lost = self.n_lost + 1 if self.lost_evidence(sample) else 0
        if self.n_lost >= c.lost_updates:
            self.state = Health.LOST
        elif self.n_bad >= c.degraded_updates and self.state == Health.OK:
            self.state = Health.DEGRADED
        elif self.n_good >= c.recover_updates:
            self.state = Health.OK
        elif self.state == Health.LOST and self.n_lost == 0:
            self.state = Health.DEGRADED
        return self.state


def people_xy_r(
    tracks_xy: np.ndarray,
    tracks_v: np.ndarray | None,
    radii: np.ndarray | None,
    dt_s: float,
    config: HealthConfig,
) -> np.ndarray:
    """(K, 3) people (x, y, radius) at the scan time: positions + velocity · ``dt_s`` (constant velocity).

    Empty when the tracks are older than ``max_track_age_s`` or ``dt_s`` is negative beyond it.
    """
    xy = np.asarray(tracks_xy, dtype=np.float64).reshape(-1, 2)
    if len(xy) == 0 or not abs(dt_s) <= config.max_track_age_s:
        return np.zeros((0, 3))
    if tracks_v is not None:
        xy = xy + np.asarray(tracks_v, dtype=np.float64).reshape(-1, 2) * dt_s
    r = (
        np.full(len(xy), config.person_radius_m)
        if radii is None
        else np.asarray(radii, dtype=np.float64).reshape(-1)
    )
    r = np.where(np.isfinite(r) & (r > 0), r, config.person_radius_m)
    return np.column_stack([xy, r])


def reject_beams(
    grid: OccupancyMap,
    distance_m: np.ndarray,
    scan: ScanData,
    pose_xy_yaw: np.ndarray,
    sensor_offset: np.ndarray,
    people: np.ndarray | None,
    config: HealthConfig,
    unmapped: bool = False,
) -> tuple[ScanData, int, int, int]:
    """Scan with the beams on people or unknown cells set to NaN (module doc).

    Args:
        grid: the static map.
        distance_m: (H, W) distance of every cell to the nearest occupied cell [m] (the likelihood field's).
        scan: the sweep.
        pose_xy_yaw: (3,) predicted robot pose (map frame).
        sensor_offset: (3,) ``base_scan`` pose in the robot frame.
        people: (K, 3) x, y, radius [m] in the map frame at the scan time (None or empty: none).
        config: parameters.
        unmapped: also reject beams ending ``unmapped_m`` or more from the map (people the detector
            missed; only while the pose is trusted — at a wrong pose every beam would look unmapped),
            unless more than ``unmapped_max_fraction`` of the valid beams would go.
    Returns:
        (masked scan, beams rejected on people, on unknown cells, as unmapped).
    """
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m)
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        return scan, 0, 0, 0
    sensor = compose(np.asarray(pose_xy_yaw, dtype=np.float64), np.asarray(sensor_offset, dtype=np.float64))
    a = sensor[2] + scan.angle_min_rad + scan.angle_increment_rad * idx
    pts = np.column_stack([sensor[0] + r[idx] * np.cos(a), sensor[1] + r[idx] * np.sin(a)])
    on_person = np.zeros(len(idx), bool)
    if people is not None and len(people):
        p = np.asarray(people, dtype=np.float64).reshape(-1, 3)
        d2 = ((pts[:, None, :] - p[None, :, :2]) ** 2).sum(axis=-1)
        on_person = (d2 <= (p[None, :, 2] + config.person_margin_m) ** 2).any(axis=1)
    rc = grid.world_to_cell(pts)
    inside = grid.in_bounds(rc)
    on_unknown = np.zeros(len(idx), bool)
    rr, cc = rc[inside, 0], rc[inside, 1]
    on_unknown[inside] = (grid.data[rr, cc] < 0) & (distance_m[rr, cc] > config.unknown_margin_m)
    on_unknown &= ~on_person
    far = np.zeros(len(idx), bool)
    if unmapped and config.unmapped_m > 0:
        d = np.full(len(idx), np.inf)
        d[inside] = distance_m[rr, cc]
        far = (d >= config.unmapped_m) & ~on_person & ~on_unknown
        if far.sum() > config.unmapped_max_fraction * len(idx):
            far[:] = False
    drop = on_person | on_unknown | far
    if not drop.any():
        return scan, 0, 0, 0
    out = r.astype(np.float32, copy=True)
    out[idx[drop]] = np.nan
    return replace(scan, ranges=out), int(on_person.sum()), int(on_unknown.sum()), int(far.sum())


def hit_score(
    distance_at,
    scan: ScanData,
    pose_xy_yaw: np.ndarray,
    sensor_offset: np.ndarray,
    hit_m: float,
    max_beams: int = 90,
) -> tuple[float, int]:
    """(share of valid beams ending within ``hit_m`` of the map at the pose, beams used); NaN without beams.

    ``distance_at``: callable (M, 2) map points → (M,) distance to the nearest obstacle [m].
    """
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    with np.errstate(invalid="ignore"):
        idx = np.flatnonzero(np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m))
    if len(idx) == 0:
        return float("nan"), 0
    if len(idx) > max_beams:
        idx = idx[np.unique(np.linspace(0, len(idx) - 1, max_beams).round().astype(np.int64))]
    sensor = compose(np.asarray(pose_xy_yaw, dtype=np.float64), np.asarray(sensor_offset, dtype=np.float64))
    a = sensor[2] + scan.angle_min_rad + scan.angle_increment_rad * idx
    pts = np.column_stack([sensor[0] + r[idx] * np.cos(a), sensor[1] + r[idx] * np.sin(a)])
    return float(np.mean(distance_at(pts) <= hit_m)), len(idx)
