"""Divergence recovery of the particle filter: local relocalisation, the recovery window and the global trigger.

The component :class:`.amcl.ParticleFilter` consults after every health sample (:mod:`.loc_health`)
while the estimate is not OK. It keeps the **track**: the last OK estimate and the odometry pose it
belongs to; the *track pose* is that estimate composed with the odometry since.

**Local relocalisation** (:meth:`DivergenceRecovery.local_search`): scan matching in a window around
the track pose whose radius grows with the distance driven since the last OK update
(``local_radius_m`` + ``local_growth`` · d, at most ``local_max_m``; yaw ``local_yaw_rad`` +
``local_yaw_growth`` · d): candidates on a ``local_step_m`` grid × ``local_yaw_n`` headings
(:func:`local_candidates`), ranked by global localisation's coarse table, the best ``local_refine``
after suppression polished by Gauss–Newton and scored with the laser model (all beams) plus the
see-through penalty. A candidate replaces the estimate only when it beats the estimate's own score
by ``local_margin_nats`` per beam on ``confirm_updates`` consecutive updates, each time within
``confirm_xy_m`` of the previous candidate carried by odometry, and when its health ``score`` is not
lower and its ``through`` not higher than the estimate's (people the detector missed can make a wrong
pose's likelihood larger; a pose with too few checkable beams does not pass), at least
``local_clearance_m`` from an occupied cell. A look-alike place far from the track (the 180°-rotated
twin of a point-symmetric room) is never inside the window, so it cannot win on one lucky scan.

**Random particles** (augmented MCL, Probabilistic Robotics Table 8.3; Nav2 ``recovery_alpha_slow`` /
``recovery_alpha_fast``): drawn in the same window around the track (:meth:`random_poses`), uniformly
over free space only without a track.

**Global trigger** (:meth:`after_sample`): when the estimate stays *suspect* (``through`` above the
health's ``degraded_through`` or lost evidence) for ``global_after_updates`` updates over
``global_after_m`` of driving (or ``global_max_updates`` updates whatever the driving) with no local
candidate, the filter re-seeds by global scan matching with the track as one more hypothesis
(prior bonus ``track_prior_nats``; the estimate follows it unless another hypothesis out-weighs it
by ``switch_nats``).

**Standing still** (:meth:`idle_due`): gating gives a still robot no filter update, so every
``idle_check_scans``-th scan within ``idle_max_d_m`` / ``idle_max_a_rad`` of the last update runs the
health check (and the local search when it is bad): a robot pushed while it waits is put back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..se2 import compose, inverse, wrap
from .global_loc import GlobalLocConfig, coarse_scores, see_through, suppress
from .laser_model import LikelihoodField
from .loc_health import HealthConfig, HealthMonitor, HealthSample, hit_score
from .scan import ScanData, scan_to_points
from .scan_match import DistanceField, refine_poses


@dataclass(frozen=True)
class RecoveryConfig:
    """Divergence recovery parameters (module doc)."""

    local_radius_m: float = 0.5  # local relocalisation window: radius at the track pose [m]
    local_growth: float = 0.1  # ... plus this per metre driven since the last OK estimate [m/m]
    local_max_m: float = 1.5  # ... at most [m]
    local_yaw_rad: float = math.radians(20.0)  # yaw half-window [rad]
    local_yaw_growth: float = math.radians(5.0)  # ... plus this per metre driven [rad/m]
    local_yaw_turn_growth: float = 0.05  # ... plus this per radian turned (spinning in place) [rad/rad]
    coast_score: float = (
        0.5  # while not OK: hit share at the predicted pose below this → not scored (0 off) [-]
    )
    hold_window: bool = True  # while not OK the estimate may not leave the window: redrawn at the track [-]
    local_step_m: float = 0.1  # candidate grid spacing [m]
    local_yaw_n: int = 9  # candidate headings over the yaw window [-]
    local_refine: int = 8  # candidates polished by Gauss–Newton [-]
    local_margin_nats: float = 0.1  # candidate must beat the estimate by this per scored beam [nat]
    confirm_updates: int = 2  # ... on this many consecutive updates [-]
    local_clearance_m: float = (
        0.1  # ... and lie at least this far from an occupied cell (the robot's body) [m]
    )
    confirm_xy_m: float = 0.2  # consecutive candidates agree within this (odometry carried) [m]
    idle_check_scans: int = (
        5  # standing still: health check (+ local search if bad) every this many scans [-]
    )
    idle_max_d_m: float = 0.05  # ... "still": odometry within this of the last update [m]
    idle_max_a_rad: float = 0.05  # ... and within this rotation [rad]
    global_after_updates: int = 4  # suspect this many updates in a row with no local candidate ... [-]
    global_after_m: float = 1.0  # ... and over this much driving → global relocalisation [m]
    global_max_updates: int = 30  # ... or suspect this many updates whatever the driving [-]
    switch_nats: float = (
        10.0  # global relocalisation: another hypothesis must out-weigh the track by this [nat]
    )
    track_prior_nats: float = 15.0  # global relocalisation: prior log-mass bonus of the odometry track [nat]

    def __post_init__(self) -> None:
        for name in (
            "local_radius_m",
            "local_growth",
            "local_max_m",
            "local_yaw_rad",
            "local_yaw_growth",
            "local_yaw_turn_growth",
            "coast_score",
            "local_step_m",
            "local_margin_nats",
            "confirm_xy_m",
            "track_prior_nats",
            "global_after_m",
            "switch_nats",
            "idle_max_d_m",
            "idle_max_a_rad",
            "local_clearance_m",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"RecoveryConfig: field '{name}' must be finite and ≥ 0, got {v!r}")
        if self.local_step_m <= 0:
            raise ConfigError(f"RecoveryConfig: field 'local_step_m' must be > 0, got {self.local_step_m!r}")
        for name in (
            "local_yaw_n",
            "local_refine",
            "confirm_updates",
            "global_after_updates",
            "global_max_updates",
            "idle_check_scans",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"RecoveryConfig: field '{name}' must be ≥ 1, got {getattr(self, name)!r}")


def local_candidates(
    center_xy_yaw: np.ndarray,
    radius_m: float,
    yaw_half_rad: float,
    config: RecoveryConfig,
    free: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """(K, 3) poses on a grid (``local_step_m``) within ``radius_m`` of the centre × ``local_yaw_n``
    headings within ± ``yaw_half_rad``; ``free``: optional callable (K, 3) → (K,) bool filter."""
    c = np.asarray(center_xy_yaw, dtype=np.float64).reshape(3)
    n = math.floor(radius_m / config.local_step_m)
    g = np.arange(-n, n + 1) * config.local_step_m
    gx, gy = np.meshgrid(g, g, indexing="ij")
    keep = gx**2 + gy**2 <= radius_m**2 + 1e-12
    xy = np.column_stack([gx[keep], gy[keep]]) + c[:2]
    yaw = c[2] + np.linspace(-yaw_half_rad, yaw_half_rad, config.local_yaw_n)
    poses = np.column_stack([np.repeat(xy, len(yaw), axis=0), np.tile(yaw, len(xy))])
    poses[:, 2] = wrap(poses[:, 2])
    if free is not None and len(poses):
        poses = poses[free(poses)]
    return poses


@dataclass(frozen=True)
class Verdict:
    """What the filter does after a health sample.

    Attributes:
        relocalise_to: (3,) confirmed local candidate: redraw the cloud around it (None: keep the cloud).
        go_global: re-seed by global scan matching at the next scan, keeping the track.
    """

    relocalise_to: np.ndarray | None = None
    go_global: bool = False


class DivergenceRecovery:
    """Track keeping, local relocalisation, recovery window and global trigger (module doc).

    Args:
        config: recovery parameters.
        health: the health thresholds (``degraded_through``, lost evidence) and ``min_scored_beams``.
        global_loc: scan-matching parameters shared with global localisation (refinement, see-through).
        sensor_offset_xy_yaw: ``base_scan`` in ``base_footprint``.
    """

    def __init__(
        self,
        config: RecoveryConfig,
        health: HealthConfig,
        global_loc: GlobalLocConfig,
        sensor_offset_xy_yaw: tuple[float, float, float],
    ) -> None:
        self.config = config
        self.health = health
        self.global_loc = global_loc
        self.offset = np.asarray(sensor_offset_xy_yaw, dtype=np.float64)
        self.n_local_relocalisations = 0  # clouds moved to a confirmed local scan-match candidate
        self.n_track_resets = 0  # clouds redrawn at the track: the estimate had left the window while not OK
        self.n_idle = 0  # gated scans in a row while not OK (idle checks)
        self.step_m = 0.0  # odometry distance of the last update [m]
        self.reset()

    def reset(self) -> None:
        """Forget the track (a new initial pose or global localisation)."""
        self.good: tuple[np.ndarray, np.ndarray] | None = None  # (pose, odom) of the last OK update
        self.driven_m = 0.0  # odometry distance since the last OK update [m]
        self.turned_rad = 0.0  # odometry rotation since the last OK update [rad]
        self.cand: tuple[np.ndarray, np.ndarray, int] | None = None  # (pose, odom, confirmations)
        self.n_suspect = 0
        self.suspect_m = 0.0  # odometry distance over the current run of suspect updates [m]

    def moved(self, d_m: float, a_rad: float = 0.0) -> None:
        """The filter integrated ``d_m`` and ``a_rad`` (absolute) of odometry in this update."""
        self.driven_m += d_m
        self.turned_rad += abs(a_rad)
        self.step_m = d_m

    def idle_due(self, d_m: float, a_rad: float) -> bool:
        """A gated scan ``d_m`` / ``a_rad`` from the last update: True when it is the one to check."""
        c = self.config
        if d_m > c.idle_max_d_m or a_rad > c.idle_max_a_rad:
            self.n_idle = 0
            return False
        self.n_idle += 1
        if self.n_idle % c.idle_check_scans:
            return False
        self.step_m = 0.0  # no driving: the global trigger's distance does not grow
        return True

    def track_pose(self, odom: np.ndarray, estimate_pose: np.ndarray | None) -> np.ndarray | None:
        """The last OK estimate carried by the odometry since; before the first OK update the current
        estimate (None without one)."""
        if self.good is None:
            return None if estimate_pose is None else np.asarray(estimate_pose, dtype=np.float64).copy()
        pose, odom_then = self.good
        return compose(pose, compose(inverse(odom_then), odom))

    def window(self) -> tuple[float, float]:
        """(radius [m], yaw half-width [rad]) of the window around the track pose."""
        c = self.config
        return min(
            c.local_max_m, c.local_radius_m + c.local_growth * self.driven_m
        ), c.local_yaw_rad + c.local_yaw_growth * self.driven_m + c.local_yaw_turn_growth * self.turned_rad

    def random_poses(self, n: int, rng: np.random.Generator, track: np.ndarray) -> np.ndarray:
        """(n, 3) augmented MCL random particles, uniform in the window around ``track``."""
        radius, yaw_half = self.window()
        rho = radius * np.sqrt(rng.random(n))
        phi = rng.uniform(-math.pi, math.pi, n)
        out = np.column_stack(
            [
                track[0] + rho * np.cos(phi),
                track[1] + rho * np.sin(phi),
                track[2] + rng.uniform(-yaw_half, yaw_half, n),
            ]
        )
        out[:, 2] = wrap(out[:, 2])
        return out

    def after_sample(
        self,
        sample: HealthSample,
        monitor: HealthMonitor,
        ok: bool,
        estimate_pose: np.ndarray,
        odom: np.ndarray,
        search: Callable[[], np.ndarray | None],
        coasted: bool = False,
    ) -> Verdict:
        """One health sample at the estimate: keep the track when OK (and the sample good), else run
        the local ``search`` (returns a confirmed pose or None) and count toward the global trigger.
        ``coasted``: the update scored no scan (the map hidden); then only beams through walls make the
        estimate suspect, a low hit share is the crowd's, not evidence of a wrong pose."""
        if ok and not monitor.bad(sample):
            self.good = (np.asarray(estimate_pose, dtype=np.float64).copy(), odom.copy())
            self.driven_m = 0.0
            self.turned_rad = 0.0
            self.cand = None
            self.n_suspect = 0
            return Verdict()
        found = search()
        suspect = sample.through > self.health.degraded_through or (
            not coasted and monitor.lost_evidence(sample)
        )
        if found is not None or not suspect:
            self.n_suspect, self.suspect_m = 0, 0.0
        else:
            self.n_suspect += 1
            self.suspect_m += self.step_m
        c = self.config
        go = (
            self.n_suspect >= c.global_after_updates and self.suspect_m >= c.global_after_m
        ) or self.n_suspect >= c.global_max_updates
        if go:
            self.n_suspect, self.suspect_m = 0, 0.0
        if found is None and c.hold_window and self.good is not None:
            track = self.track_pose(odom, estimate_pose)
            radius, yaw_half = self.window()
            off = math.hypot(*(np.asarray(estimate_pose[:2]) - track[:2]))
            if off > radius or abs(float(wrap(estimate_pose[2] - track[2]))) > yaw_half:
                self.n_track_resets += 1
                found = track
        return Verdict(relocalise_to=found, go_global=go)

    def local_search(
        self,
        field: LikelihoodField,
        dfield: DistanceField,
        coarse_table: np.ndarray,
        free: Callable[[np.ndarray], np.ndarray],
        scan: ScanData,
        estimate_pose: np.ndarray,
        odom: np.ndarray,
        last: HealthSample,
    ) -> np.ndarray | None:
        """Scan matching around the track pose (module doc). Returns the candidate once it is confirmed
        on ``confirm_updates`` consecutive updates (then counted in ``n_local_relocalisations``), else None.

        ``last``: the health sample at the estimate (the candidate must not be worse on it)."""
        c, hc, g, off = self.config, self.health, self.global_loc, self.offset
        est = estimate_pose
        track = self.track_pose(odom, est)
        if track is None:
            return None
        pts = scan_to_points(scan, np.zeros(3), off).points_xy
        if len(pts) < hc.min_scored_beams:
            return None
        radius, yaw_half = self.window()
        cand = local_candidates(track, radius, yaw_half, c, free)
        q = pts[np.unique(np.linspace(0, len(pts) - 1, g.coarse_beams).round().astype(np.int64))]
        if len(cand):
            coarse = coarse_scores(field, q, cand, g, coarse_table)
            order = np.argsort(-coarse, kind="stable")[: 20 * c.local_refine]
            top = cand[suppress(cand, order, c.local_refine, 0.5 * g.nms_xy_m, 0.5 * g.nms_yaw_rad)]
        else:
            top = np.zeros((0, 3))
        refined = refine_poses(dfield, pts, np.vstack([est[None], top]), g.match).poses_xy_yaw
        poses = np.vstack([est[None], refined])  # index 0: the estimate itself, unrefined
        sc = field.score(poses, scan, off, allow_skip=False)
        through, checked = see_through(field, poses, scan, off, g)
        ll = sc.loglik_all + g.see_through_loglik * through
        # the candidate must stay in the window around the track (refinement may walk out of it)
        inside = np.hypot(poses[:, 0] - track[0], poses[:, 1] - track[1]) <= radius + c.local_step_m
        inside[0] = True
        ll = np.where(inside, ll, -np.inf)
        best = int(np.argmax(ll))
        margin = c.local_margin_nats * max(sc.n_all, 1)
        moved = (
            math.hypot(*(poses[best, :2] - est[:2])) > 0.05
            or abs(float(wrap(poses[best, 2] - est[2]))) > 0.02
        )
        if best == 0 or ll[best] < ll[0] + margin or not moved:
            self.cand = None
            return None
        pose = poses[best]
        # the health numbers must not get worse there (a crowd can make a wrong pose's likelihood larger)
        score_c, _ = hit_score(field.distance_at, scan, pose, off, hc.hit_m)
        frac_c = through[best] / checked[best] if checked[best] >= g.min_checked_beams else float("nan")
        through_worse = math.isfinite(last.through) and not frac_c <= last.through  # NaN: not checkable there
        inside_wall = float(field.distance_at(pose[None, :2])[0]) < c.local_clearance_m
        if score_c < last.score or through_worse or inside_wall:
            self.cand = None
            return None
        n = 1
        if self.cand is not None:
            prev_pose, prev_odom, k = self.cand
            carried = compose(prev_pose, compose(inverse(prev_odom), odom))
            if math.hypot(*(carried[:2] - pose[:2])) <= c.confirm_xy_m:
                n = k + 1
        if n < c.confirm_updates:
            self.cand = (pose.copy(), odom.copy(), n)
            return None
        self.cand = None
        self.n_local_relocalisations += 1
        return pose
