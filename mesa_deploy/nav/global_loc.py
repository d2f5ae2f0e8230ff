"""Global localisation helpers: scan-matched pose hypotheses and a map-consistency (see-through) check.

**Hypotheses from one scan** ("global scan matching", as in the branch-and-bound / correlative
matchers of Olson 2009 and Hess et al. 2016's Cartographer, here as a plain exhaustive search —
own implementation): candidate robot poses on a regular grid over the free space (``candidate_xy_m``
apart, ``candidate_yaw_n`` headings, at least ``min_clearance_m`` from the nearest obstacle) are
scored with a *smoothed* likelihood field, ``Σ_i log(exp(-D(p_i)²/(2σ_c²)) + ε)`` over
``coarse_beams`` beams (``σ_c = coarse_sigma_m`` about the grid spacing so that a candidate next to
the right pose scores well, ``ε = coarse_floor``; an endpoint in unknown space farther than
``coarse_unknown_m`` from a wall counts as unexplained — the beam went through a wall; all of it
precomputed per cell, :func:`coarse_table`); the best ``n_refine`` after non-maximum
suppression are polished by Gauss–Newton on the distance field (:func:`.scan_match.refine_poses`)
and re-scored with the filter's own laser model over all beams plus ``see_through_loglik`` for every
beam that passes through a wall (below); non-maximum suppression again
leaves at most ``max_hypotheses`` poses within ``keep_loglik_per_beam`` · B nats of the best.
The particle filter puts a small Gaussian cloud around each (``ParticleFilter.global_localise``).

**Map consistency** (negative information, the "free space" half of the beam model in Thrun et al.
*Probabilistic Robotics* §6.3 that the likelihood field leaves out): at a pose, a beam whose
measured range exceeds the range ray-cast in the map by more than ``see_through_margin_m`` passed
*through* a mapped wall. People and other unmapped objects only ever *shorten* beams, so this count
is immune to crowds, unlike the per-beam likelihood (which a person lowers as much as a wrong pose
does). :func:`see_through_fraction` is the share of such beams among the beams with a map hit
within range; at the true pose it is near 0 (map errors, glass), at a look-alike place facing a
different layout it is large. It scores hypotheses during global localisation and flags wrong
convergence afterwards (``ParticleFilter.see_through_fraction``, :mod:`.loc_health`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ..errors import ConfigError
from ..se2 import compose, wrap
from .laser_model import LikelihoodField
from .map_file import OccupancyMap
from .scan import ScanData, scan_to_points
from .scan_match import DistanceField, ScanMatchConfig, refine_poses


@dataclass(frozen=True)
class GlobalLocConfig:
    """Scan-matched global initialisation and the see-through check."""

    candidate_xy_m: float = 0.2  # grid spacing of candidate positions [m]
    candidate_yaw_n: int = 72  # candidate headings per position (5° apart) [-]
    min_clearance_m: float = 0.1  # candidates at least this far from an obstacle [m]
    coarse_beams: int = 36  # beams used for the coarse score [-]
    coarse_sigma_m: float = 0.25  # σ of the smoothed coarse likelihood [m]
    coarse_unknown_m: float = (
        0.1  # coarse: an endpoint in unknown space this far from walls is unexplained (0 off) [m]
    )
    coarse_floor: float = 0.05  # ε added to the coarse per-beam likelihood (robust to people) [-]
    n_refine: int = 150  # candidates polished by Gauss–Newton [-]
    nms_xy_m: float = 0.4  # non-maximum suppression radius (position) [m]
    nms_yaw_rad: float = math.radians(20.0)  # non-maximum suppression radius (yaw) [rad]
    max_hypotheses: int = 24  # hypotheses kept [-]
    keep_loglik_per_beam: float = 0.5  # keep hypotheses within this · B nats of the best [nat/beam]
    match: ScanMatchConfig = field(
        default_factory=lambda: ScanMatchConfig(
            iterations=8,
            inlier_m=0.5,
            huber_m=0.1,
            prior_xy_m=0.3,
            prior_yaw_rad=math.radians(8.0),
            max_points=120,
        )
    )
    particles_per_hypothesis: int = 250  # seeding: particles around each hypothesis [-]
    spread_xy_m: float = 0.1  # seeding: std of those particles (position) [m]
    spread_yaw_rad: float = 0.05  # seeding: std of those particles (yaw) [rad]
    min_particles_per_hypothesis: int = 100  # mixture phase: every live hypothesis keeps this many [-]
    mixture_budget: int = 2000  # mixture phase: further particles shared in proportion to the masses [-]
    mass_tempering: float = 0.5  # mixture phase: weight of a hypothesis' profile log-likelihood [-]
    kill_nats: float = 25.0  # mixture phase: a hypothesis this far below the best (log mass) is dropped [nat]
    max_mixture_updates: int = 40  # mixture phase ends after this many updates (best hypothesis kept) [-]
    see_through_margin_m: float = 0.3  # a beam longer than the map's ray by this went through a wall [m]
    see_through_beams: int = 90  # beams ray-cast for the check [-]
    see_through_loglik: float = -3.0  # log-likelihood of one beam through a wall (hypothesis evidence) [nat]
    min_checked_beams: int = 20  # fewer checkable beams: no verdict for that update [-]

    def __post_init__(self) -> None:
        for name in (
            "candidate_xy_m",
            "coarse_sigma_m",
            "coarse_floor",
            "nms_xy_m",
            "nms_yaw_rad",
            "keep_loglik_per_beam",
            "see_through_margin_m",
            "spread_xy_m",
            "spread_yaw_rad",
            "kill_nats",
            "mass_tempering",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"GlobalLocConfig: field '{name}' must be finite and > 0, got {v!r}")
        if self.mixture_budget < 0:
            raise ConfigError(
                f"GlobalLocConfig: field 'mixture_budget' must be ≥ 0, got {self.mixture_budget!r}"
            )
        for name in ("min_clearance_m", "coarse_unknown_m", "min_checked_beams"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"GlobalLocConfig: field '{name}' must be finite and ≥ 0, got {v!r}")
        if not math.isfinite(self.see_through_loglik) or self.see_through_loglik > 0:
            raise ConfigError(
                f"GlobalLocConfig: field 'see_through_loglik' must be finite and ≤ 0, got "
                f"{self.see_through_loglik!r}"
            )
        for name in (
            "candidate_yaw_n",
            "coarse_beams",
            "n_refine",
            "max_hypotheses",
            "see_through_beams",
            "particles_per_hypothesis",
            "min_particles_per_hypothesis",
            "max_mixture_updates",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"GlobalLocConfig: field '{name}' must be ≥ 1, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Hypotheses:
    """Pose hypotheses for one scan, best first.

    Attributes:
        poses_xy_yaw: (H, 3) robot poses in the map frame.
        loglik: (H,) log-likelihood of the scan at each pose: the filter's laser model over all beams
            plus ``see_through_loglik`` per beam through a wall.
        n_candidates: candidate poses scored.
    """

    poses_xy_yaw: np.ndarray
    loglik: np.ndarray
    n_candidates: int


def candidate_poses(grid: OccupancyMap, distance_m: np.ndarray, config: GlobalLocConfig) -> np.ndarray:
    """(K, 3) candidate robot poses: free cells ``candidate_xy_m`` apart with the clearance, × headings.

    ``distance_m``: (H, W) distance of every cell to the nearest obstacle [m] (the likelihood field's).
    """
    stride = max(1, round(config.candidate_xy_m / grid.resolution_m))
    ok = (grid.data == 0) & (distance_m >= config.min_clearance_m)
    sub = np.zeros_like(ok)
    sub[stride // 2 :: stride, stride // 2 :: stride] = True
    rc = np.argwhere(ok & sub).astype(np.float64)
    if len(rc) == 0:
        rc = np.argwhere(grid.data == 0).astype(np.float64)
    xy = grid.cell_to_world(rc)
    yaw = -math.pi + (np.arange(config.candidate_yaw_n) + 0.5) * (2 * math.pi / config.candidate_yaw_n)
    return np.column_stack([np.repeat(xy, len(yaw), axis=0), np.tile(yaw, len(xy))])


def suppress(poses: np.ndarray, order: np.ndarray, n_max: int, xy_m: float, yaw_rad: float) -> np.ndarray:
    """Greedy non-maximum suppression: indices (into ``poses``) of at most ``n_max`` poses taken in
    ``order`` (best first), skipping any within ``xy_m`` and ``yaw_rad`` of one already taken."""
    taken: list[int] = []
    for i in order:
        if taken:
            t = poses[taken]
            close = (np.hypot(t[:, 0] - poses[i, 0], t[:, 1] - poses[i, 1]) < xy_m) & (
                np.abs(wrap(t[:, 2] - poses[i, 2])) < yaw_rad
            )
            if close.any():
                continue
        taken.append(int(i))
        if len(taken) >= n_max:
            break
    return np.array(taken, dtype=np.int64)


def coarse_table(field_: LikelihoodField, config: GlobalLocConfig) -> np.ndarray:
    """(H·W + 1,) float32 per-cell coarse log-likelihood ``log(exp(-D²/(2σ_c²)) + ε)`` (row-major;
    the last entry is for endpoints off the map). A cell of unknown space farther than
    ``coarse_unknown_m`` from a wall scores as an unexplained endpoint (``D`` = the field's clip): an
    endpoint there means the beam passed through a wall."""
    clip = field_.config.likelihood_max_dist_m
    d = field_.distance_m.astype(np.float64)
    if config.coarse_unknown_m > 0:
        d = np.where((field_.grid.data < 0) & (d > config.coarse_unknown_m), clip, d)
    inv2s2 = 0.5 / config.coarse_sigma_m**2
    cell = np.log(np.exp(-d * d * inv2s2) + config.coarse_floor)
    off = math.log(math.exp(-clip * clip * inv2s2) + config.coarse_floor)
    return np.append(cell.ravel(), off).astype(np.float32)


def coarse_scores(
    field_: LikelihoodField,
    points_robot_xy: np.ndarray,
    candidates: np.ndarray,
    config: GlobalLocConfig,
    table: np.ndarray | None = None,
) -> np.ndarray:
    """(K,) coarse score ``Σ_i table[cell(p_i)]`` of (P, 2) robot-frame endpoints at (K, 3) poses,
    in chunks of 20 000 poses (memory). ``table``: :func:`coarse_table` (computed when None)."""
    if table is None:
        table = coarse_table(field_, config)
    grid = field_.grid
    h, w = grid.shape
    ox, oy, oyaw = grid.origin_xy_yaw
    c0, s0, inv = math.cos(oyaw), math.sin(oyaw), 1.0 / grid.resolution_m
    q = np.asarray(points_robot_xy, dtype=np.float64)
    out = np.empty(len(candidates))
    for a in range(0, len(candidates), 20000):
        c = candidates[a : a + 20000]
        cs, sn = np.cos(c[:, 2:3]), np.sin(c[:, 2:3])
        ex = c[:, 0:1] + cs * q[None, :, 0] - sn * q[None, :, 1] - ox
        ey = c[:, 1:2] + sn * q[None, :, 0] + cs * q[None, :, 1] - oy
        col = np.floor((c0 * ex + s0 * ey) * inv).astype(np.int64)
        row = np.floor((-s0 * ex + c0 * ey) * inv).astype(np.int64)
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out[a : a + 20000] = table[np.where(inside, row * w + col, h * w)].sum(axis=1, dtype=np.float64)
    return out


def scan_hypotheses(
    field_: LikelihoodField,
    scan: ScanData,
    sensor_offset: np.ndarray,
    config: GlobalLocConfig | None = None,
    candidates: np.ndarray | None = None,
    table: np.ndarray | None = None,
) -> Hypotheses:
    """Pose hypotheses for ``scan`` anywhere on the map (see module doc).

    Args:
        field_: the filter's likelihood field (its distance field and laser model are used).
        scan: the sweep.
        sensor_offset: (3,) ``base_scan`` pose in the robot frame.
        config: parameters.
        candidates: (K, 3) candidate poses (default: :func:`candidate_poses`).
        table: :func:`coarse_table` of ``field_`` (computed when None; the filter caches it).
    Returns:
        :class:`Hypotheses` (empty when the scan has no valid return).
    """
    cfg = config or GlobalLocConfig()
    grid = field_.grid
    if candidates is None:
        candidates = candidate_poses(grid, field_.distance_m, cfg)
    pts = scan_to_points(scan, np.zeros(3), sensor_offset).points_xy  # robot frame
    if len(pts) == 0 or len(candidates) == 0:
        return Hypotheses(np.zeros((0, 3)), np.zeros(0), len(candidates))
    q = pts[np.unique(np.linspace(0, len(pts) - 1, cfg.coarse_beams).round().astype(np.int64))]
    coarse = coarse_scores(field_, q, candidates, cfg, table)
    n_top = min(len(coarse), 50 * cfg.n_refine)
    order = np.argpartition(-coarse, n_top - 1)[:n_top]
    order = order[np.argsort(-coarse[order], kind="stable")]
    top = suppress(candidates, order, cfg.n_refine, 0.5 * cfg.nms_xy_m, 0.5 * cfg.nms_yaw_rad)
    dfield = DistanceField(grid, field_.distance_m)
    refined = refine_poses(dfield, pts, candidates[top], cfg.match).poses_xy_yaw
    sc = field_.score(refined, scan, sensor_offset, allow_skip=False)
    through, _ = see_through(field_, refined, scan, sensor_offset, cfg)
    ll = sc.loglik_all + cfg.see_through_loglik * through
    order = np.argsort(-ll, kind="stable")
    keep = suppress(refined, order, cfg.max_hypotheses, cfg.nms_xy_m, cfg.nms_yaw_rad)
    keep = keep[ll[keep] >= ll[keep[0]] - cfg.keep_loglik_per_beam * max(sc.n_all, 1)]
    return Hypotheses(refined[keep], ll[keep], len(candidates))


@numba.njit(cache=True)
def _march(
    occ: np.ndarray,
    ox: float,
    oy: float,
    c: float,
    s: float,
    inv_res: float,
    sensors: np.ndarray,
    angles: np.ndarray,
    range_max: float,
    step: float,
) -> np.ndarray:  # pragma: no cover (numba)
    # int(...) around math.floor/ceil on purpose: numba's nopython typing of them is not relied on
    h, w = occ.shape
    out = np.full((sensors.shape[0], angles.shape[0]), np.inf)
    n_steps = int(math.ceil(range_max / step)) + 1  # noqa: RUF046  (as raycast's arange(step, range_max + step, step))
    for p in range(sensors.shape[0]):
        for b in range(angles.shape[0]):
            a = sensors[p, 2] + angles[b]
            dx, dy = math.cos(a), math.sin(a)
            for k in range(1, n_steps + 1):
                t = k * step
                x = sensors[p, 0] + t * dx - ox
                y = sensors[p, 1] + t * dy - oy
                col = int(math.floor((c * x + s * y) * inv_res))  # noqa: RUF046
                row = int(math.floor((-s * x + c * y) * inv_res))  # noqa: RUF046
                if 0 <= row < h and 0 <= col < w and occ[row, col]:
                    if t <= range_max:
                        out[p, b] = t
                    break
    return out


def cast_rays(
    field_: LikelihoodField, sensor_xy_yaw: np.ndarray, angles_rad: np.ndarray, range_max_m: float
) -> np.ndarray:
    """(P, B) ranges [m] to the first occupied cell along beams at ``angles_rad`` (B,) from each of
    (P, 3) sensor poses (``inf``: nothing within ``range_max_m``).

    The same marching as :func:`.raycast.raycast` (quarter-cell steps, the first sample inside an
    occupied cell; the tests compare the two) in a numba loop that stops each ray at its hit — the
    vectorised version marches every ray to the end, ~5 ms per pose here against tens of µs.
    """
    grid = field_.grid
    ox, oy, yaw = grid.origin_xy_yaw
    sensors = np.ascontiguousarray(np.asarray(sensor_xy_yaw, dtype=np.float64).reshape(-1, 3))
    return _march(
        field_.occupied,
        float(ox),
        float(oy),
        math.cos(yaw),
        math.sin(yaw),
        1.0 / grid.resolution_m,
        sensors,
        np.ascontiguousarray(np.asarray(angles_rad, dtype=np.float64)),
        float(range_max_m),
        grid.resolution_m / 4.0,
    )


def see_through(
    field_: LikelihoodField,
    poses_xy_yaw: np.ndarray,
    scan: ScanData,
    sensor_offset: np.ndarray,
    config: GlobalLocConfig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Beams that pass through a mapped wall at each of (P, 3) robot poses (module doc).

    Beams used: ``see_through_beams`` evenly over the scan, ray-cast with :func:`cast_rays`. A beam
    *can be checked* when the map's ray hits a wall between ``range_min`` and ``range_max −
    see_through_margin_m`` (a shorter map ray — the sensor pose at or in a wall cell — says nothing) and
    the measurement is a valid return or a no-return (beyond ``range_max``; NaN and too-short beams
    are ignored); it *went through* when it is a no-return or longer than the map's ray by more than
    the margin.

    Returns:
        (P,) int64 beams that went through and (P,) int64 beams that could be checked.
    """
    cfg = config or GlobalLocConfig()
    poses = np.asarray(poses_xy_yaw, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    if len(r) == 0 or len(poses) == 0:
        return np.zeros(len(poses), np.int64), np.zeros(len(poses), np.int64)
    idx = np.unique(np.linspace(0, len(r) - 1, min(cfg.see_through_beams, len(r))).round().astype(np.int64))
    meas = r[idx]
    angles = scan.angle_min_rad + scan.angle_increment_rad * idx
    with np.errstate(invalid="ignore"):
        no_return = ~np.isnan(meas) & (meas > scan.range_max_m)
        usable = no_return | (np.isfinite(meas) & (meas >= scan.range_min_m) & (meas <= scan.range_max_m))
    sensor = compose(poses, np.asarray(sensor_offset, dtype=np.float64))
    expect = cast_rays(field_, sensor, angles, scan.range_max_m)
    with np.errstate(invalid="ignore"):
        hit = (
            usable[None]
            & np.isfinite(expect)
            & (expect >= scan.range_min_m)
            & (expect < scan.range_max_m - cfg.see_through_margin_m)
        )
        through = hit & (no_return[None] | (meas[None] > expect + cfg.see_through_margin_m))
    return through.sum(axis=1).astype(np.int64), hit.sum(axis=1).astype(np.int64)


def see_through_fraction(
    field_: LikelihoodField,
    poses_xy_yaw: np.ndarray,
    scan: ScanData,
    sensor_offset: np.ndarray,
    config: GlobalLocConfig | None = None,
) -> np.ndarray:
    """(P,) share of the checkable beams that went through a wall (:func:`see_through`; 0 when none)."""
    through, checked = see_through(field_, poses_xy_yaw, scan, sensor_offset, config)
    return np.where(checked > 0, through / np.maximum(checked, 1), 0.0)
