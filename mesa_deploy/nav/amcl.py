"""AMCL-like particle filter: adaptive (KLD) Monte Carlo localisation with random-pose recovery.

Algorithm (Thrun et al., *Probabilistic Robotics*: MCL Table 8.2, Augmented MCL Table 8.3, KLD
sampling Table 8.4), organised like ROS/Nav2 AMCL:

1. **Gating** — the filter is updated only after the odometry moved ``update_min_d_m`` or turned
   ``update_min_a_rad`` since the last update (or on the first scan after an (re)initialisation).
2. **Motion** — every particle is moved by the odometry increment through the sampled diff-drive
   model (:mod:`.motion_model`).
3. **Sensor** — weights are multiplied by the likelihood-field score (:mod:`.laser_model`, the cloud
   scored by :mod:`.beam_model`) and normalised. The mean score ``w_avg = Σ w_prior · p`` drives two
   exponential filters ``w_slow`` (rate ``recovery_alpha_slow``) and ``w_fast``
   (``recovery_alpha_fast``). With the ``product`` laser model ``p`` spans hundreds of orders of
   magnitude between scans, so there the filters run on the per-beam geometric mean ``w_avg^(1/B)`` (B
   beams used) — the scale of AMCL's per-beam score — otherwise a kidnapping would take hundreds of
   updates to show. By default ``w_avg`` uses the beams kept by beam skipping (as AMCL): people in the
   scan then do not trigger random particles, at the price of a weak kidnap signal (a wrong pose that
   explains the beams it keeps looks fine). Options, both measured worse for tracking in a crowd
   (docs/navigation.md): ``recovery_on_all_beams`` (w_avg over all beams) and
   ``beam_skip_max_random_fraction`` (suspend beam skipping while the recovery probability is above it).
4. **Resampling** (every ``resample_interval`` updates) — *low-variance* (systematic) resampling;
   while the health is not OK each new particle is replaced by a random pose with probability
   ``max(0, 1 - w_fast / w_slow)`` (recovery from kidnapping / bad convergence; see below). The number of
   particles comes from the KLD bound: with ``k`` occupied histogram bins (``bin_xy_m`` ×
   ``bin_xy_m`` × ``bin_yaw_rad``),
   ``n(k) = (k-1)/(2ε) · (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) · z)³`` clamped to
   [``min_particles``, ``max_particles``] (``ε = kld_err``, ``z = kld_z`` used directly as the normal
   quantile, as AMCL does). Vectorised: ``max_particles`` candidates are drawn and shuffled; ``n`` is
   the shortest prefix whose bin count satisfies the bound; then ``n`` particles are drawn
   afresh by low-variance resampling.
5. **Estimate** — particles are clustered by connected occupied histogram bins (26-neighbourhood,
   yaw wraps); the cluster with the largest weight gives the pose (weighted mean, circular mean yaw)
   and covariance (3 × 3, yaw deviations taken about the circular mean).

Initialisation: :meth:`ParticleFilter.set_pose` samples ``max_particles`` from a Gaussian (pose,
covariance). A particle outside free space (a wall, unknown or off-map cell — where the robot
cannot be) has its weight multiplied by ``non_free_weight``; AMCL only draws its random poses in
free space.

Global localisation (:meth:`ParticleFilter.global_localise`), ``global_init``:

* ``"scan_match"`` (default; not in AMCL, whose global localisation is the uniform cloud below):
  the cloud is uniform until the first scan, which is matched against the whole map
  (:func:`.global_loc.scan_hypotheses`: exhaustive coarse search, Gauss–Newton polish, laser model
  + see-through score). ``particles_per_hypothesis`` particles go around each hypothesis and the
  filter enters the **mixture phase** (Vermaak et al. 2003's mixture particle filter idea): every
  particle carries its hypothesis label; within a hypothesis the weights follow MCL; a hypothesis'
  mass follows its *profile* likelihood (the scan at its scan-matched mean pose, tempered by
  ``mass_tempering``) plus ``see_through_loglik`` per beam that passes through a mapped wall there;
  beam skipping drops only beams that no hypothesis explains (a beam telling look-alikes apart
  stays); resampling is per hypothesis with a floor of ``min_particles_per_hypothesis``
  (:func:`.mixture.mixture_allocation`), dropping hypotheses ``kill_nats`` below the best. The
  estimate is the heaviest hypothesis. With one hypothesis left (or after ``max_mixture_updates``)
  the filter is plain AMCL again. No random-particle recovery during the mixture phase.
* ``"uniform"`` (AMCL's way, the behaviour before): ``global_max_particles`` uniform particles
  kept as the cap while the sensor model is *annealed* (Deutscher et al. 2000's annealed particle
  filter idea: the log-likelihood is scaled by ``global_anneal_start``, ×``global_anneal_growth``
  per update until 1), then KLD and ``max_particles`` again.

**Beam rejection, health and recovery** (tracking; :mod:`.loc_health`): before the sensor update
the beams ending on detected people (``update(..., people=...)``) or on unknown cells are set aside,
and, unless LOST, those ending far from the map at the predicted pose; with fewer than
``min_scored_beams`` left the update is odometry only (``n_skipped``). After it the health monitor
judges the estimate (``health``: OK / DEGRADED / LOST from the scan-match score, the see-through
share and the covariance). While not OK: scan-matching relocalisation in a window around the
odometry track since the last OK estimate (``n_local_relocalisations``); augmented MCL's random
particles (``max(0, 1 - w_fast/w_slow)``) are drawn only then, in that window; and when the estimate stays suspect (beams through walls or lost evidence) for
``global_after_updates`` updates over ``global_after_m`` of driving with no local candidate, the
next update re-seeds globally (``n_relocalisations``, :meth:`ParticleFilter.relocalise_globally`)
with the odometry track as one more hypothesis that carries a prior bonus and that the estimate
follows unless another hypothesis out-weighs it by ``switch_nats``: a 180°-rotated twin of a
point-symmetric room scores the same as the truth and so never wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import ConfigError
from ..robot_description import BURGER
from ..se2 import compose, inverse, wrap
from .beam_model import recovery_average, score_cloud, track_averages
from .global_loc import GlobalLocConfig, coarse_table, see_through
from .laser_model import LaserModelConfig, LikelihoodField
from .loc_health import Health, HealthConfig, HealthMonitor, HealthSample, hit_score, reject_beams
from .loc_recovery import DivergenceRecovery, RecoveryConfig
from .map_file import OccupancyMap
from .mixture import Mixture, MixturePhase
from .motion_model import MotionModelConfig, sample
from .resampling import kld_bound, low_variance_resample
from .scan import ScanData
from .scan_match import DistanceField


@dataclass(frozen=True)
class AmclConfig:
    """Particle filter parameters (Nav2 AMCL defaults unless noted)."""

    min_particles: int = 500  # [-]
    max_particles: int = 2000  # [-]
    kld_err: float = 0.05  # ε: max KL error between true and sampled distribution [-]
    kld_z: float = 0.99  # z: upper normal quantile in the KLD bound (AMCL's pf_z) [-]
    bin_xy_m: float = 0.5  # KLD / cluster histogram cell size [m]
    bin_yaw_rad: float = math.radians(10.0)  # KLD / cluster histogram yaw bin [rad]
    update_min_d_m: float = 0.25  # translation needed before a filter update [m]
    update_min_a_rad: float = 0.2  # rotation needed before a filter update [rad]
    resample_interval: int = 1  # filter updates between resamplings [-]
    recovery_alpha_slow: float = 0.001  # slow average rate (ROS AMCL suggested value; Nav2 ships 0 = off) [-]
    recovery_alpha_fast: float = 0.1  # fast average rate (ROS AMCL suggested value; Nav2 ships 0 = off) [-]
    beam_skip_max_random_fraction: float = (
        1.0  # suspend beam skipping above this recovery probability (1 = never) [-]
    )
    recovery_on_all_beams: bool = False  # w_avg over all beams (True) or the beams kept by beam skipping [-]
    global_anneal_start: float = 0.02  # after global_localise: first likelihood exponent (1 = off) [-]
    global_anneal_growth: float = 1.8  # ... multiplied by this each update until it reaches 1 [-]
    global_max_particles: int = 10000  # particles of global_localise, kept as the cap while annealing [-]
    global_init: Literal["uniform", "scan_match"] = (
        "scan_match"  # how the first scan after global_localise seeds [-]
    )
    global_loc: GlobalLocConfig = field(
        default_factory=GlobalLocConfig
    )  # scan_match seeding, mixture, consistency
    health: HealthConfig = field(default_factory=HealthConfig)  # beam rejection, health states
    recovery: RecoveryConfig = field(
        default_factory=RecoveryConfig
    )  # divergence recovery (:mod:`.loc_recovery`)
    non_free_weight: float = (
        1e-6  # weight factor of a particle outside free space (wall / unknown cell; 1 = off) [-]
    )
    sensor_offset_xy_yaw: tuple[float, float, float] = (
        BURGER.scan_xy_yaw
    )  # base_scan in base_footprint (robot_description)
    motion: MotionModelConfig = field(default_factory=MotionModelConfig)
    laser: LaserModelConfig = field(default_factory=LaserModelConfig)

    def __post_init__(self) -> None:
        if not 1 <= self.min_particles <= self.max_particles:
            raise ConfigError(
                f"AmclConfig: need 1 ≤ min_particles ≤ max_particles, got {self.min_particles}, {self.max_particles}"
            )
        if not 0 < self.global_anneal_start <= 1 or not self.global_anneal_growth > 1:
            raise ConfigError(
                f"AmclConfig: need 0 < global_anneal_start ≤ 1 and global_anneal_growth > 1, got "
                f"{self.global_anneal_start}, {self.global_anneal_growth}"
            )
        if self.global_max_particles < self.min_particles:
            raise ConfigError(
                f"AmclConfig: field 'global_max_particles' must be ≥ min_particles, got "
                f"{self.global_max_particles}"
            )
        if self.global_init not in ("uniform", "scan_match"):
            raise ConfigError(
                f"AmclConfig: field 'global_init' = {self.global_init!r} is not one of "
                f"['uniform', 'scan_match']"
            )
        if not 0.0 < self.non_free_weight <= 1.0:
            raise ConfigError(
                f"AmclConfig: field 'non_free_weight' must be in (0, 1], got {self.non_free_weight!r}"
            )
        for name in ("kld_err", "kld_z", "bin_xy_m", "bin_yaw_rad"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"AmclConfig: field '{name}' must be finite and > 0, got {v!r}")
        for name in ("update_min_d_m", "update_min_a_rad", "recovery_alpha_slow", "recovery_alpha_fast"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"AmclConfig: field '{name}' must be finite and ≥ 0, got {v!r}")
        if self.resample_interval < 1:
            raise ConfigError(
                f"AmclConfig: field 'resample_interval' must be ≥ 1, got {self.resample_interval}"
            )


@dataclass(frozen=True)
class PoseEstimate:
    """Filter output at the last update.

    Attributes:
        pose_xy_yaw: (3,) robot pose in the map frame (x, y [m], yaw [rad]).
        covariance: (3, 3) covariance of (x, y, yaw) [m², m·rad, rad²].
        n_particles: particle count.
        n_clusters: number of pose hypotheses (clusters).
        odom_xy_yaw: (3,) odometry pose the estimate belongs to.
    """

    pose_xy_yaw: np.ndarray
    covariance: np.ndarray
    n_particles: int
    n_clusters: int
    odom_xy_yaw: np.ndarray


# (26, 3) offsets (dx, dy, dyaw) of a histogram bin's neighbours (faces, edges and corners)
_NEIGHBOUR_OFFSETS = np.array(
    [
        (dx, dy, dt)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dt in (-1, 0, 1)
        if (dx, dy, dt) != (0, 0, 0)
    ],
    dtype=np.int64,
)


class ParticleFilter(MixturePhase):
    """AMCL-like localiser on one static map (see module doc).

    Args:
        grid: the static map.
        config: parameters.
        seed: random seed (every draw comes from one generator).
    """

    def __init__(self, grid: OccupancyMap, config: AmclConfig | None = None, seed: int = 0) -> None:
        self.config = config or AmclConfig()
        self.rng = np.random.default_rng(seed)
        self.set_map(grid)
        self.particles = np.zeros((0, 3))
        self.weights = np.zeros(0)
        self.w_slow = 0.0
        self.w_fast = 0.0
        self._odom_last: np.ndarray | None = None
        self._force = True
        self._n_updates = 0
        self._estimate: PoseEstimate | None = None
        self._anneal = 1.0
        self._global_phase = False
        self._seed_pending = False
        self._candidates: np.ndarray | None = None
        self._coarse_table: np.ndarray | None = None
        self._mixture: Mixture | None = None
        self.hypotheses = None  # global_loc.Hypotheses of the last scan-matched seeding (None: none yet)
        self.see_through_fraction = float("nan")  # share of checked beams through walls at the last estimate
        self.n_relocalisations = 0  # global re-seedings (lost, no local candidate)
        self.n_skipped = 0  # updates without a measurement (fewer than min_scored_beams left)
        self.n_coasted = (
            0  # updates without a measurement (not OK and the map hidden: RecoveryConfig.coast_score)
        )
        self.beams_on_people = 0  # beams not scored: on a detected person (total)
        self.beams_on_unknown = 0  # beams not scored: on an unknown cell (total)
        self.beams_unmapped = 0  # beams not scored: far from the map at a trusted predicted pose (total)
        self.monitor = HealthMonitor(self.config.health)
        self.recovery = DivergenceRecovery(
            self.config.recovery, self.config.health, self.config.global_loc, self.config.sensor_offset_xy_yaw
        )
        self._track_label: int | None = None  # mixture phase: label of the odometry-track hypothesis
        self._reseed_extra = False

    def reseed(self, seed: int | np.random.SeedSequence) -> None:
        """Restart the random generator (every later draw is a function of ``seed``; per episode)."""
        self.rng = np.random.default_rng(seed)

    @property
    def n_local_relocalisations(self) -> int:
        """Clouds moved to a confirmed local scan-match candidate (:mod:`.loc_recovery`)."""
        return self.recovery.n_local_relocalisations

    @property
    def health(self) -> Health:
        """Current localisation health (:mod:`.loc_health`)."""
        return self.monitor.state

    # ------------------------------------------------------------------ setup
    def set_map(self, grid: OccupancyMap) -> None:
        """Use a new static map (likelihood field and free cells are recomputed)."""
        self.grid = grid
        self.field = LikelihoodField(grid, self.config.laser)
        self._dfield = DistanceField(grid, self.field.distance_m)
        self._candidates = None
        self._coarse_table = None
        self._free_rc = np.argwhere(grid.data == 0)
        if len(self._free_rc) == 0:
            raise ConfigError(f"{grid.source}: map has no free cell to localise in")

    def in_free_space(self, poses: np.ndarray) -> np.ndarray:
        """(N,) bool: the (N, 3) poses lie in a free map cell (not occupied, not unknown, not off the map)."""
        rc = self.grid.world_to_cell(np.asarray(poses, dtype=np.float64)[:, :2])
        ok = self.grid.in_bounds(rc)
        out = np.zeros(len(rc), bool)
        out[ok] = self.grid.data[rc[ok, 0], rc[ok, 1]] == 0
        return out

    def _uniform_poses(self, n: int) -> np.ndarray:
        rc = self._free_rc[self.rng.integers(0, len(self._free_rc), n)].astype(np.float64)
        rc += self.rng.random((n, 2)) - 0.5  # anywhere inside the cell
        xy = self.grid.cell_to_world(rc)
        return np.column_stack([xy, self.rng.uniform(-math.pi, math.pi, n)])

    def _reset(self, particles: np.ndarray, anneal: float = 1.0) -> None:
        self._anneal = anneal
        self._global_phase = False
        self._seed_pending = False
        self._mixture = None
        self.monitor.reset()
        self.recovery.reset()
        self.see_through_fraction = float("nan")
        self.particles = particles
        self.weights = np.full(len(particles), 1.0 / len(particles))
        self.w_slow = self.w_fast = 0.0
        self._force = True
        self._n_updates = 0
        self._estimate = None

    def set_pose(self, pose_xy_yaw: np.ndarray, covariance: np.ndarray) -> None:
        """(Re)initialise around a pose (3,) with a (3, 3) covariance (``initialpose``)."""
        cov = np.asarray(covariance, dtype=np.float64).reshape(3, 3)
        cov = 0.5 * (cov + cov.T)
        vals, vecs = np.linalg.eigh(cov)
        if vals.min() < -1e-9 or not np.all(np.isfinite(vals)):
            raise ConfigError(
                f"initial pose covariance must be positive semi-definite, got eigenvalues {vals}"
            )
        z = self.rng.standard_normal((self.config.max_particles, 3))
        p = np.asarray(pose_xy_yaw, dtype=np.float64) + (z * np.sqrt(np.maximum(vals, 0.0))) @ vecs.T
        p[:, 2] = wrap(p[:, 2])
        self._reset(p)

    def global_localise(self) -> None:
        """(Re)initialise with ``max_particles`` uniform over free space (unknown pose)."""
        self._reset(self._uniform_poses(self.config.global_max_particles), self.config.global_anneal_start)
        self._global_phase = True
        self._seed_pending = self.config.global_init == "scan_match"
        self.monitor.state = Health.DEGRADED  # pose unknown but being found (LOST: a track given up)

    def relocalise_globally(self, keep_track: bool = True) -> None:
        """Re-seed from the next scan by global scan matching (``global_init: scan_match``), keeping the
        odometry track as one more hypothesis with a prior bonus when ``keep_track`` (what the filter
        does itself when lost; :mod:`.loc_health`)."""
        self.n_relocalisations += 1
        self._seed_pending = True
        self._reseed_extra = keep_track
        self._force = True

    # ------------------------------------------------------------------ update
    def update(self, odom_xy_yaw: np.ndarray, scan: ScanData, people: np.ndarray | None = None) -> bool:
        """Feed one odometry pose (odom frame) and the scan taken there.

        Args:
            odom_xy_yaw: (3,) odometry pose.
            scan: the sweep.
            people: optional (K, 3) detected people (x, y, radius [m], map frame, at the scan time):
                beams ending on them are not scored (:func:`.loc_health.reject_beams`).
        Returns:
            True when the filter was updated (gating passed), False when the motion was too small.
        Raises:
            ConfigError: called before :meth:`set_pose` / :meth:`global_localise`.
        """
        if len(self.particles) == 0:
            raise ConfigError("ParticleFilter.update: not initialised (call set_pose or global_localise)")
        odom = np.asarray(odom_xy_yaw, dtype=np.float64).reshape(3)
        if self._odom_last is not None and not self._force:
            d = math.hypot(odom[0] - self._odom_last[0], odom[1] - self._odom_last[1])
            a = abs(float(wrap(odom[2] - self._odom_last[2])))
            if d < self.config.update_min_d_m and a < self.config.update_min_a_rad:
                return self._idle_check(odom, scan, people, d, a)
            self.particles = sample(self.particles, self._odom_last, odom, self.config.motion, self.rng)
            self.recovery.moved(d, a)
        self._force = False
        predicted = self.pose_at(odom) if self._estimate is not None else self._mean_pose()
        self._odom_last = odom.copy()
        off = np.asarray(self.config.sensor_offset_xy_yaw)
        hc = self.config.health
        # health is judged on the beams left after people and unknown cells; the update also drops the
        # unmapped beams while the track is trusted (not LOST, not relocalising globally)
        checked, n_people, n_unknown, _ = reject_beams(
            self.grid, self.field.distance_m, scan, predicted, off, people, hc
        )
        trusted = (
            self._estimate is not None
            and self._mixture is None
            and not self._global_phase
            and self.monitor.state != Health.LOST
        )
        scan, _, _, n_far = (
            reject_beams(
                self.grid, self.field.distance_m, checked, predicted, off, None, hc, unmapped=trusted
            )
            if trusted
            else (checked, 0, 0, 0)
        )
        self.beams_on_people += n_people
        self.beams_on_unknown += n_unknown
        self.beams_unmapped += n_far
        r = np.asarray(scan.ranges)
        with np.errstate(invalid="ignore"):
            n_valid = int(
                np.count_nonzero(np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m))
            )
        if n_people + n_unknown + n_far and n_valid < hc.min_scored_beams:
            self.n_skipped += 1  # too few beams left to trust: odometry only
            self._estimate = self._compute_estimate(odom)
            self._n_updates += 1
            return True
        if self._coast(checked, predicted):
            self.n_coasted += 1  # the map hidden while unhealthy: odometry only, the recovery still runs
            self._estimate = self._compute_estimate(odom)
            self._n_updates += 1
            self._check_health(checked, odom, coasted=True)
            return True
        if self._seed_pending:
            self._seed_pending = False
            extra = self._track_pose(odom) if self._reseed_extra else None
            self._reseed_extra = False
            self._seed_from_scan(scan, extra)
        self._sensor_update(scan)
        self._estimate = self._compute_estimate(odom)
        self._n_updates += 1
        self._check_health(checked, odom)
        if self._n_updates % self.config.resample_interval == 0:
            self._resample()
        return True

    def _coast(self, checked: ScanData, predicted: np.ndarray) -> bool:
        """While not OK, with a track and no re-seeding pending: the scan (people and unknown cells
        rejected) explains less than ``RecoveryConfig.coast_score`` of its beams at the predicted pose."""
        rc = self.config.recovery
        if (
            rc.coast_score <= 0
            or self.monitor.state == Health.OK
            or self._estimate is None
            or self._mixture is not None
            or self._global_phase
            or self._seed_pending
            or self.recovery.good is None
        ):
            return False
        score, n = hit_score(
            self.field.distance_at,
            checked,
            predicted,
            np.asarray(self.config.sensor_offset_xy_yaw),
            self.config.health.hit_m,
        )
        return n > 0 and score < rc.coast_score

    def _idle_check(
        self, odom: np.ndarray, scan: ScanData, people: np.ndarray | None, d: float, a: float
    ) -> bool:
        """A robot standing still gets no filter update (gating); every ``idle_check_scans``-th such
        scan still runs the health check (and, when it is bad, the local relocalisation) on it, without
        particle weighting, so a robot pushed while waiting is noticed and found again without motion.
        True when that moved the cloud."""
        if self._estimate is None or self._mixture is not None:
            self.recovery.n_idle = 0
            return False
        if not self.recovery.idle_due(d, a):
            return False
        checked, _, _, _ = reject_beams(
            self.grid,
            self.field.distance_m,
            scan,
            self.pose_at(odom),
            np.asarray(self.config.sensor_offset_xy_yaw),
            people,
            self.config.health,
        )
        before = self.n_local_relocalisations
        self._check_health(checked, self._odom_last)
        return self.n_local_relocalisations > before

    def _mean_pose(self) -> np.ndarray:
        w = self.weights
        p = self.particles
        yaw = math.atan2(float(w @ np.sin(p[:, 2])), float(w @ np.cos(p[:, 2])))
        return np.array([float(w @ p[:, 0]), float(w @ p[:, 1]), yaw])

    def _track_pose(self, odom: np.ndarray) -> np.ndarray | None:
        """The last OK estimate carried by the odometry since (:meth:`.loc_recovery.DivergenceRecovery.track_pose`)."""
        return self.recovery.track_pose(odom, None if self._estimate is None else self._estimate.pose_xy_yaw)

    # ------------------------------------------------------------------ health and recovery
    def _check_health(self, scan: ScanData, odom: np.ndarray, coasted: bool = False) -> None:
        """Health sample at the estimate; while it is bad the divergence recovery (:mod:`.loc_recovery`):
        local relocalisation, global re-seeding when lost."""
        if self._mixture is not None or self._estimate is None:
            return
        hc, g = self.config.health, self.config.global_loc
        off = np.asarray(self.config.sensor_offset_xy_yaw)
        est = self._estimate.pose_xy_yaw
        through, checked = see_through(self.field, est, scan, off, g)
        frac = float(through[0] / checked[0]) if checked[0] >= g.min_checked_beams else float("nan")
        self.see_through_fraction = frac
        score, _ = hit_score(self.field.distance_at, scan, est, off, hc.hit_m)
        std = math.sqrt(max(float(np.linalg.eigvalsh(self._estimate.covariance[:2, :2]).max()), 0.0))
        sample_ = HealthSample(score, frac, std)
        state = self.monitor.update(sample_)

        def search() -> np.ndarray | None:
            return self.recovery.local_search(
                self.field,
                self._dfield,
                self.coarse_table,
                self.in_free_space,
                scan,
                est,
                odom,
                self.monitor.last,
            )

        verdict = self.recovery.after_sample(
            sample_, self.monitor, state == Health.OK, est, odom, search, coasted
        )
        if verdict.relocalise_to is not None:
            self._redraw_around(verdict.relocalise_to, odom)
        if verdict.go_global and self.config.global_init == "scan_match":
            self.relocalise_globally(keep_track=True)  # at the next scan, whatever the motion

    @property
    def coarse_table(self) -> np.ndarray:
        """Global localisation's per-cell coarse score table of this map (built on first use)."""
        if self._coarse_table is None:
            self._coarse_table = coarse_table(self.field, self.config.global_loc)
        return self._coarse_table

    def _redraw_around(self, pose: np.ndarray, odom: np.ndarray) -> None:
        """A confirmed local relocalisation: the cloud redrawn around ``pose``, the recovery average reset."""
        g = self.config.global_loc
        z = self.rng.standard_normal((self.config.max_particles, 3))
        p = pose + z * [g.spread_xy_m, g.spread_xy_m, g.spread_yaw_rad]
        p[:, 2] = wrap(p[:, 2])
        self.particles = p
        self.weights = np.full(len(p), 1.0 / len(p))
        self.w_fast = self.w_slow
        self._estimate = self._compute_estimate(odom)

    def _sensor_update(self, scan: ScanData) -> None:
        allow_skip = self.random_fraction <= self.config.beam_skip_max_random_fraction
        off = self.config.sensor_offset_xy_yaw
        if self._mixture is None:
            cloud = score_cloud(self.field, self.particles, scan, off, allow_skip)
        else:  # score the refined hypothesis poses with the particles: same beams kept for both
            hyp_pose, hyp_label = self._refined_hypotheses(scan)
            cloud = score_cloud(
                self.field, self.particles, scan, off, allow_skip, self._mixture.labels, hyp_pose, hyp_label
            )
        sc = cloud.particles
        logprior = np.log(np.maximum(self.weights, 1e-300))
        logw = logprior + self._anneal * sc.loglik
        if self.config.non_free_weight < 1.0:
            logw = logw + math.log(self.config.non_free_weight) * ~self.in_free_space(self.particles)
        if self._mixture is not None:
            logw = self._mixture_weights(logprior, logw, cloud.hyp_loglik, cloud.hyp_pose, scan)
        self._anneal = min(1.0, self._anneal * self.config.global_anneal_growth)
        w = np.exp(logw - logw.max())
        self.weights = w / w.sum()
        w_avg = recovery_average(logprior, sc, self.config.laser, self.config.recovery_on_all_beams)
        self.w_slow, self.w_fast = track_averages(
            self.w_slow, self.w_fast, w_avg, self.config.recovery_alpha_slow, self.config.recovery_alpha_fast
        )

    def _bin_keys(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) int64 histogram bin indices and (N,) int64 scalar keys."""
        cfg = self.config
        n_yaw = max(1, round(2 * math.pi / cfg.bin_yaw_rad))
        ix = np.floor(poses[:, 0] / cfg.bin_xy_m).astype(np.int64)
        iy = np.floor(poses[:, 1] / cfg.bin_xy_m).astype(np.int64)
        it = np.floor((wrap(poses[:, 2]) + math.pi) / (2 * math.pi) * n_yaw).astype(np.int64) % n_yaw
        b = np.column_stack([ix, iy, it])
        return b, self._encode(ix, iy, it)

    @staticmethod
    def _encode(ix: np.ndarray, iy: np.ndarray, it: np.ndarray) -> np.ndarray:
        off = 1 << 20
        return ((ix + off) << 27) | ((iy + off) << 6) | it

    def _resample(self) -> None:
        cfg = self.config
        if self._mixture is not None:
            self._resample_mixture(self._mixture)
            return
        cap = cfg.global_max_particles if self._global_phase else cfg.max_particles
        if self._global_phase and self._anneal >= 1.0:
            self._global_phase = False  # annealing over: back to the tracking particle budget
        cand = low_variance_resample(self.weights, cap, self.rng)
        cand = cand[self.rng.permutation(len(cand))]
        _, keys = self._bin_keys(self.particles[cand])
        _, first = np.unique(keys, return_index=True)
        first.sort()
        count = np.arange(1, len(cand) + 1)
        k = np.searchsorted(first, count - 1, side="right")  # bins among the first `count` candidates
        need = np.clip(np.maximum(kld_bound(k, cfg.kld_err, cfg.kld_z), cfg.min_particles), None, cap)
        ok = np.flatnonzero(count >= need)
        n = int(count[ok[0]]) if len(ok) else cap
        new = self.particles[low_variance_resample(self.weights, n, self.rng)]
        p_random = self.random_fraction if self.monitor.state != Health.OK else 0.0
        if p_random > 0:
            swap = self.rng.random(n) < p_random
            if swap.any():
                new[swap] = self._random_poses(int(swap.sum()))
        self.particles = new
        self.weights = np.full(n, 1.0 / n)

    def _random_poses(self, n: int) -> np.ndarray:
        """Augmented MCL's random particles, drawn in the local window around the odometry track (a
        symmetric look-alike far away cannot enter: one uniform particle on the 180° twin of a
        point-symmetric room can take the whole weight); uniform over free space only without a
        track. Far-away poses are the job of the global relocalisation, which keeps the track."""
        track = self._track_pose(self._odom_last) if self._odom_last is not None else None
        if track is None:
            return self._uniform_poses(n)
        return self.recovery.random_poses(n, self.rng, track)

    @property
    def random_fraction(self) -> float:
        """Current recovery probability ``max(0, 1 - w_fast/w_slow)``."""
        return max(0.0, 1.0 - self.w_fast / self.w_slow) if self.w_slow > 0 else 0.0

    # ------------------------------------------------------------------ estimate
    def clusters(self) -> tuple[np.ndarray, int]:
        """(N,) cluster label of each particle and the cluster count (connected histogram bins)."""
        cfg = self.config
        n_yaw = max(1, round(2 * math.pi / cfg.bin_yaw_rad))
        bins, keys = self._bin_keys(self.particles)
        ukeys, first, inv = np.unique(keys, return_index=True, return_inverse=True)
        ub = bins[first]
        # the 26 neighbour bins of every occupied bin, all at once: (26, U) keys looked up in one call
        d = _NEIGHBOUR_OFFSETS
        nk = self._encode(
            ub[None, :, 0] + d[:, 0, None],
            ub[None, :, 1] + d[:, 1, None],
            (ub[None, :, 2] + d[:, 2, None]) % n_yaw,
        )
        j = np.minimum(np.searchsorted(ukeys, nk), len(ukeys) - 1)
        hit = ukeys[j] == nk
        r = np.broadcast_to(np.arange(len(ukeys)), nk.shape)[hit]
        c = j[hit]
        adj = coo_matrix((np.ones(len(r)), (r, c)), shape=(len(ukeys), len(ukeys)))
        n_comp, label = connected_components(adj, directed=False)
        return label[inv.ravel()], int(n_comp)

    def _compute_estimate(self, odom: np.ndarray) -> PoseEstimate:
        if (
            self._mixture is not None
        ):  # mixture phase: the heaviest hypothesis (the track unless clearly beaten)
            label = self._mixture.labels
            wsum = np.bincount(label, weights=self.weights)
            n_comp = int(np.count_nonzero(wsum))
            pick = self.mixture_choice(wsum)
        else:
            label, n_comp = self.clusters()
            wsum = np.bincount(label, weights=self.weights, minlength=n_comp)
            pick = int(np.argmax(wsum))
        best = label == pick
        p = self.particles[best]
        w = self.weights[best] / self.weights[best].sum()
        mean_xy = w @ p[:, :2]
        yaw = math.atan2(float(w @ np.sin(p[:, 2])), float(w @ np.cos(p[:, 2])))
        dev = np.column_stack([p[:, :2] - mean_xy, wrap(p[:, 2] - yaw)])
        cov = (dev * w[:, None]).T @ dev
        return PoseEstimate(
            pose_xy_yaw=np.array([mean_xy[0], mean_xy[1], yaw]),
            covariance=cov,
            n_particles=len(self.particles),
            n_clusters=n_comp,
            odom_xy_yaw=odom.copy(),
        )

    def mixture_choice(self, mass: np.ndarray) -> int:
        """Hypothesis the estimate follows: the heaviest, but the odometry track's (if alive) unless
        another out-weighs it by ``switch_nats`` (a look-alike must be clearly better, not just lucky)."""
        best = int(np.argmax(mass))
        t = self._track_label
        if t is None or t >= len(mass) or mass[t] <= 0:
            return best
        return best if math.log(mass[best]) - math.log(mass[t]) > self.config.recovery.switch_nats else t

    @property
    def estimate(self) -> PoseEstimate | None:
        """Estimate at the last filter update (None before the first)."""
        return self._estimate

    def map_to_odom(self) -> np.ndarray:
        """(3,) ``map → odom`` transform implied by the last estimate (identity before the first)."""
        if self._estimate is None:
            return np.zeros(3)
        return compose(self._estimate.pose_xy_yaw, inverse(self._estimate.odom_xy_yaw))

    def pose_at(self, odom_xy_yaw: np.ndarray) -> np.ndarray:
        """(3,) current map-frame robot pose: last ``map → odom`` composed with the current odometry."""
        return compose(self.map_to_odom(), np.asarray(odom_xy_yaw, dtype=np.float64))
