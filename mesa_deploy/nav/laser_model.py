"""Likelihood-field laser model (Thrun et al., *Probabilistic Robotics*, Table 6.3), vectorised.

For a particle pose and a beam with range ``r`` at angle ``β`` the beam endpoint is projected into the
map; ``d`` is the distance from the endpoint to the nearest occupied cell (precomputed once with an
exact Euclidean distance transform, clipped at ``likelihood_max_dist_m``; endpoints off the map get
the clip value). The per-beam likelihood is

    p_z = z_hit · exp(-d² / (2 σ_hit²)) + z_rand / range_max

Beams without a valid return are skipped (the likelihood-field model has no max-range term). At most
``max_beams`` beams are used, evenly spaced over the valid returns.

Beam skipping (the idea of Nav2 AMCL's ``do_beamskip``, on by default here): a beam whose endpoint
lies within ``beam_skip_distance_m`` of the map for fewer than ``beam_skip_threshold`` of the
particles is most likely a person or other unmapped object and is left out for all particles —
unless more than ``beam_skip_error_threshold`` of the beams would go (then the filter is lost and
all are used). Without it, a crowd in the corridor pulls the estimate metres off (measured in
``tools/bench/nav_accuracy.py``, see docs/navigation.md).

Per-particle combination:

* ``"product"`` (default): ``p = Π p_z``, the textbook independent-beam likelihood;
* ``"amcl"`` (as ROS/Nav2 AMCL): ``p = 1 + Σ p_z³``, a deliberately flat, ad-hoc score.

Why ``product`` by default: on our synthetic corridor/room traverses (``tools/bench/nav_amcl.py``)
the flat AMCL score leaves the estimate drifting 5–10 cm along the corridor axis, where a 5 cm shift
changes ``1 + Σ p_z³`` by < 1 %; the product gives 2–3 cm with the same σ_hit = 0.2 m, and the
w_fast/w_slow recovery still stays at 0 while tracking (see docs/navigation.md).

:meth:`LikelihoodField.log_likelihood` returns ``log p`` per particle so both stay in range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix

from ..errors import ConfigError
from .map_file import OCCUPIED_MIN, OccupancyMap
from .scan import ScanData, classify_beams


@dataclass(frozen=True)
class LaserModelConfig:
    """Laser model parameters (Nav2 AMCL defaults)."""

    z_hit: float = 0.5  # weight of the Gaussian hit term [-]
    z_rand: float = 0.5  # weight of the uniform random term [-]
    sigma_hit_m: float = 0.2  # std of the hit term [m]
    max_beams: int = 60  # beams used per update [-]
    likelihood_max_dist_m: float = 2.0  # distance field clip [m]
    combine: Literal["amcl", "product"] = "product"  # per-particle combination (see module doc)
    beam_exponent: float = 1.0  # "product" only: p = (Π p_z)^beam_exponent (< 1 for correlated beams) [-]
    beam_skip: bool = True  # skip beams most particles cannot explain (dynamic obstacles); Nav2 default off
    beam_skip_distance_m: float = (
        0.5  # a particle "explains" a beam when its endpoint is this close to the map [m]
    )
    beam_skip_threshold: float = 0.3  # skip a beam explained by fewer than this fraction of particles [-]
    beam_skip_error_threshold: float = (
        0.9  # if more than this fraction of beams would be skipped, use all [-]
    )
    occupied_threshold: int = OCCUPIED_MIN  # map values ≥ this are obstacles

    def __post_init__(self) -> None:
        for name in ("beam_skip_threshold", "beam_skip_error_threshold"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(
                    f"LaserModelConfig: field '{name}' must be in [0, 1], got {getattr(self, name)!r}"
                )
        for name in (
            "z_hit",
            "z_rand",
            "sigma_hit_m",
            "likelihood_max_dist_m",
            "beam_exponent",
            "beam_skip_distance_m",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"LaserModelConfig: field '{name}' must be finite and ≥ 0, got {v!r}")
        if self.sigma_hit_m <= 0:
            raise ConfigError(f"LaserModelConfig: field 'sigma_hit_m' must be > 0, got {self.sigma_hit_m!r}")
        if self.z_hit + self.z_rand <= 0:
            raise ConfigError("LaserModelConfig: fields 'z_hit' + 'z_rand' must be > 0")
        if self.max_beams < 1:
            raise ConfigError(f"LaserModelConfig: field 'max_beams' must be ≥ 1, got {self.max_beams!r}")
        if self.combine not in ("amcl", "product"):
            raise ConfigError(
                f"LaserModelConfig: field 'combine' = {self.combine!r} is not one of ['amcl', 'product']"
            )


class LikelihoodField:
    """Precomputed distance field of ``grid`` and the vectorised beam model.

    Args:
        grid: the static map.
        config: model parameters.
    """

    def __init__(self, grid: OccupancyMap, config: LaserModelConfig | None = None) -> None:
        self.config = config or LaserModelConfig()
        self.grid = grid
        occ = grid.data >= self.config.occupied_threshold
        self.occupied = np.ascontiguousarray(occ)  # (H, W) bool obstacle cells (ray casting)
        if occ.any():
            dist = ndimage.distance_transform_edt(~occ) * grid.resolution_m
        else:
            dist = np.full(grid.shape, np.inf)
        self.distance_m = np.minimum(dist, self.config.likelihood_max_dist_m)
        self._flat = self.distance_m.ravel()
        ox, oy, yaw = grid.origin_xy_yaw
        self._origin = (ox, oy)
        self._cs = (math.cos(yaw), math.sin(yaw))
        self._inv_res = 1.0 / grid.resolution_m
        # per-cell values (+ an off-map entry at index H·W): distance, "near the map", and p_z / log p_z
        # for the last range_max seen (one entry: a sensor's range_max does not change)
        self._cell_dist = np.append(self._flat, self.config.likelihood_max_dist_m)
        self._near_cell = self._cell_dist < self.config.beam_skip_distance_m
        self._tables: tuple[float, np.ndarray, np.ndarray] | None = None

    def warm(self) -> None:
        """Compile (or load from numba's cache) the endpoint kernel now, not in the first update."""
        self._endpoint_cells(np.zeros((1, 3)), np.zeros(1), np.ones(1), np.zeros(3))

    def distance_at(self, xy: np.ndarray) -> np.ndarray:
        """(...,) clipped distance [m] to the nearest obstacle for map-frame points (..., 2)."""
        return self._lookup(xy[..., 0], xy[..., 1])

    def _lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        c, s = self._cs
        dx = x - self._origin[0]
        dy = y - self._origin[1]
        return self._cell_dist[
            self._flat_index((c * dx + s * dy) * self._inv_res, (-s * dx + c * dy) * self._inv_res)
        ]

    def _flat_index(self, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """Flat cell index of continuous grid coordinates (column ``gx``, row ``gy``); off the map: ``H·W``."""
        col = np.floor(gx).astype(np.int64)
        row = np.floor(gy).astype(np.int64)
        h, w = self.distance_m.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        return np.where(inside, row * w + col, h * w)

    def _endpoint_cells(
        self, particles: np.ndarray, angles: np.ndarray, ranges: np.ndarray, sensor_offset: np.ndarray
    ) -> np.ndarray:
        """(N, B) flat cell index of every beam endpoint for every particle; off the map: ``H·W``.

        The endpoint of beam j from particle i, ``t_i + R(θ_i) (o + r_j u(β_j + o_yaw))``, is affine
        in the beam's robot-frame endpoint ``b_j``; the map's grid coordinates are affine in it too,
        so per particle three numbers (offset and the two columns of the rotation, scaled by the
        resolution) and per beam the two components of ``b_j`` give both grid coordinates with two
        multiply-adds per element: no sine or cosine per (particle, beam) pair (the angle-addition
        form of the same rotation; equal to the direct form to ~1e-15 m).
        """
        ox, oy, oyaw = (float(v) for v in sensor_offset)
        cp, sp = np.cos(particles[:, 2]), np.sin(particles[:, 2])
        bx = ox + ranges * np.cos(angles + oyaw)  # (B,) robot-frame endpoints
        by = oy + ranges * np.sin(angles + oyaw)
        c, s = self._cs
        k = self._inv_res
        dx = particles[:, 0] - self._origin[0]
        dy = particles[:, 1] - self._origin[1]
        # grid column/row = inv_res · R(-map yaw) (t + R(θ) b - origin)
        cc, cs_ = (c * cp + s * sp) * k, (s * cp - c * sp) * k  # column: coefficients of bx, by
        rc, rs = (c * sp - s * cp) * k, (c * cp + s * sp) * k  # row
        h, w = self.distance_m.shape
        return _grid_cells((c * dx + s * dy) * k, cc, cs_, (c * dy - s * dx) * k, rc, rs, bx, by, h, w)

    def _cell_tables(self, range_max_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Per cell (+ one off-map entry) ``p_z`` and ``log p_z`` for scans of ``range_max_m``.

        ``d`` is a cell's value, so ``p_z(d)`` is too: computed once per map and range instead of
        once per (particle, beam) (the same expression on the same values: bit-identical).
        """
        key = float(range_max_m)
        if self._tables is None or self._tables[0] != key:
            cfg, d = self.config, self._cell_dist
            pz = cfg.z_hit * np.exp(-(d * d) / (2.0 * cfg.sigma_hit_m**2)) + cfg.z_rand / key
            self._tables = (key, pz, np.log(np.maximum(pz, 1e-300)))
        return self._tables[1], self._tables[2]

    def select_beams(self, scan: ScanData) -> tuple[np.ndarray, np.ndarray]:
        """(B,) angles [rad, sensor frame] and (B,) ranges [m] of the beams used (B ≤ max_beams)."""
        valid, _ = classify_beams(scan)
        idx = np.flatnonzero(valid)
        if len(idx) > self.config.max_beams:
            idx = idx[np.unique(np.linspace(0, len(idx) - 1, self.config.max_beams).round().astype(np.int64))]
        ranges = np.asarray(scan.ranges, dtype=np.float64)[idx]
        return scan.angle_min_rad + scan.angle_increment_rad * idx, ranges

    def log_likelihood(
        self, particles: np.ndarray, scan: ScanData, sensor_offset: np.ndarray = (0.0, 0.0, 0.0)
    ) -> np.ndarray:
        """(N,) log measurement likelihood used for the weights (see :meth:`score`)."""
        return self.score(particles, scan, sensor_offset).loglik

    def score(
        self,
        particles: np.ndarray,
        scan: ScanData,
        sensor_offset: np.ndarray = (0.0, 0.0, 0.0),
        allow_skip: bool = True,
        groups: np.ndarray | None = None,
    ) -> BeamScore:
        """Score ``scan`` for (N, 3) particle poses (map frame).

        Args:
            particles: (N, 3) robot poses x, y [m], yaw [rad].
            scan: the sweep (bad beams are skipped).
            sensor_offset: (3,) ``base_scan`` pose in the robot frame.
            allow_skip: False disables beam skipping for this call (the filter does so while it
                recovers: skipping assumes the cloud is roughly right).
            groups: optional (N,) int hypothesis label per particle: a beam is then skipped only when
                *no* group has ``beam_skip_threshold`` of its particles explaining it (a beam that
                tells two look-alike places apart is explained by one of them and must stay).
        Returns:
            :class:`BeamScore` (all zeros, no information, when no beam is valid).
        """
        cfg = self.config
        angles, ranges = self.select_beams(scan)
        n = len(particles)
        if len(ranges) == 0:
            return BeamScore(np.zeros(n), 0, np.zeros(n), 0)
        idx = self._endpoint_cells(particles, angles, ranges, sensor_offset)  # (N, B)
        pz_cell, logpz_cell = self._cell_tables(scan.range_max_m)
        keep = np.ones(len(ranges), bool)
        if cfg.beam_skip and allow_skip and n > 0:
            near = self._near_cell[idx]
            if groups is None:
                explained = near.mean(axis=0) >= cfg.beam_skip_threshold
            else:
                _, inv = np.unique(np.asarray(groups), return_inverse=True)
                inv = inv.ravel()
                member = coo_matrix((np.ones(n), (inv, np.arange(n))), shape=(int(inv.max()) + 1, n)).tocsr()
                frac = (member @ near.astype(np.float64)) / np.bincount(inv)[:, None]
                explained = (frac >= cfg.beam_skip_threshold).any(axis=0)
            if explained.mean() >= 1.0 - cfg.beam_skip_error_threshold:
                keep = explained
        if cfg.combine == "amcl":
            pz = pz_cell[idx]
            cube = pz * pz * pz
            return BeamScore(
                np.log1p(cube[:, keep].sum(axis=1)), int(keep.sum()), np.log1p(cube.sum(axis=1)), len(ranges)
            )
        logpz = logpz_cell[idx]
        return BeamScore(
            cfg.beam_exponent * logpz[:, keep].sum(axis=1), int(keep.sum()), logpz.sum(axis=1), len(ranges)
        )


@dataclass(frozen=True)
class BeamScore:
    """Per-particle scan scores.

    Attributes:
        loglik: (N,) log-likelihood over the beams kept after beam skipping (for the weights).
        n_used: beams in ``loglik``.
        loglik_all: (N,) log-likelihood over all selected beams, no skipping, no exponent (for the
            recovery statistic: a scan the map cannot explain must show there).
        n_all: beams in ``loglik_all``.
    """

    loglik: np.ndarray
    n_used: int
    loglik_all: np.ndarray
    n_all: int


@numba.njit(cache=True)
def _grid_cells(
    x0: np.ndarray,
    xa: np.ndarray,
    xb: np.ndarray,
    y0: np.ndarray,
    ya: np.ndarray,
    yb: np.ndarray,
    bx: np.ndarray,
    by: np.ndarray,
    h: int,
    w: int,
) -> np.ndarray:  # pragma: no cover - numba
    """(N, B) flat cell index of the grid point ``(x0_i + xa_i bx_j + xb_i by_j, y0_i + ya_i bx_j + yb_i by_j)``
    (column, row) for particle i and beam j; off the map (or NaN): ``h * w``.

    One pass instead of ~15 numpy passes over (N, B) temporaries (the update's largest cost at 2000
    particles). The same IEEE operations in the same order as the numpy expression it replaced, and a
    cell is inside iff ``0 <= g < size`` (the same as ``0 <= floor(g) < size``): bit-identical indices
    (tested against the numpy form).
    """
    n, m = x0.shape[0], bx.shape[0]
    out = np.empty((n, m), np.int64)
    off = h * w
    for i in range(n):
        for j in range(m):
            gx = x0[i] + xa[i] * bx[j] + xb[i] * by[j]
            gy = y0[i] + ya[i] * bx[j] + yb[i] * by[j]
            if 0.0 <= gx < w and 0.0 <= gy < h:
                out[i, j] = math.floor(gy) * w + math.floor(gx)
            else:
                out[i, j] = off
    return out
