"""Scan-to-map pose refinement: Gauss–Newton on the map's distance field, with a prior on the pose.

Why: between particle-filter updates the localiser's pose is the last estimate composed with the
odometry since (``ParticleFilter.pose_at``); with imperfect wheel odometry its yaw drifts by a few
degrees (measured 1.5–1.9° RMS, peaks > 4° in ``tools/bench/nav_accuracy.py``), which moves wall
points 4 m away by 10–30 cm — beyond the detector's static tolerance, so wall remnants become
false "humans". Aligning each scan to the map before static removal removes that error.

Model (the distance-field / likelihood-field matching of Thrun et al., *Probabilistic Robotics*
§6.4, solved as a least-squares problem as in Kohlbrecher et al. 2011's Hector mapping; own
implementation): scan points ``q_i`` (robot frame) map to ``p_i(x) = t + R(θ) q_i`` for the robot
pose ``x = (t, θ)``. With ``D`` the bilinearly interpolated Euclidean distance field of the map
(distance from a point to the nearest occupied cell centre) we minimise

    Σ_i w_i · (D(p_i(x)) / σ_z)²  +  (x − x₀)ᵀ Σ₀⁻¹ (x − x₀)

where ``x₀`` is the given pose, ``Σ₀ = diag(σ_xy², σ_xy², σ_yaw²)`` its prior, ``w_i`` Huber weights
(``huber_m``) and only *inliers* ``D(p_i) < inlier_m`` take part (people and unmapped clutter are
far from the map and drop out). The prior keeps the solution at ``x₀`` along directions the scan
does not constrain (a featureless corridor's axis). Gauss–Newton, ``iterations`` steps:
``J_i = ∇D(p_i) · [I, (p_i − t)^⊥]``, ``(Σ w JᵀJ/σ_z² + Σ₀⁻¹) δ = −(Σ w J D/σ_z² + Σ₀⁻¹ (x − x₀))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .map_file import OccupancyMap


@dataclass(frozen=True)
class ScanMatchConfig:
    """Scan-matching parameters."""

    iterations: int = 5  # Gauss–Newton steps [-]
    inlier_m: float = 0.3  # points farther than this from the map are ignored [m]
    huber_m: float = 0.05  # Huber threshold of the point residual [m]
    point_std_m: float = 0.05  # σ_z of the point residual (range noise + map discretisation) [m]
    prior_xy_m: float = 0.2  # σ_xy of the prior on the given pose [m]
    prior_yaw_rad: float = math.radians(5.0)  # σ_yaw of the prior on the given pose [rad]
    max_points: int = 180  # points used (evenly subsampled) [-]
    min_inliers: int = 10  # fewer inliers: keep the given pose [-]

    def __post_init__(self) -> None:
        for name in ("inlier_m", "huber_m", "point_std_m", "prior_xy_m", "prior_yaw_rad"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"ScanMatchConfig: field '{name}' must be finite and > 0, got {v!r}")
        for name in ("iterations", "max_points", "min_inliers"):
            if getattr(self, name) < 1:
                raise ConfigError(f"ScanMatchConfig: field '{name}' must be ≥ 1, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class MatchResult:
    """Outcome of :func:`refine_pose`.

    Attributes:
        pose_xy_yaw: (3,) refined robot pose (map frame; the given pose when not ``matched``).
        n_inliers: inlier points at the last iteration.
        rms_m: RMS distance of the inliers to the map at the refined pose [m].
        matched: False when there were fewer than ``min_inliers`` inliers.
    """

    pose_xy_yaw: np.ndarray
    n_inliers: int
    rms_m: float
    matched: bool


class DistanceField:
    """Bilinearly interpolated Euclidean distance field of a map's occupied cells (value and gradient).

    Args:
        grid: the map.
        distance_m: (H, W) distance [m] of every cell centre to the nearest occupied cell centre.
    """

    def __init__(self, grid: OccupancyMap, distance_m: np.ndarray) -> None:
        self.grid = grid
        self.distance_m = np.asarray(distance_m, dtype=np.float64)
        ox, oy, yaw = grid.origin_xy_yaw
        self._o = np.array([ox, oy])
        self._c, self._s = math.cos(yaw), math.sin(yaw)

    def value_and_gradient(self, xy: np.ndarray, outside_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(M,) distances [m] and (M, 2) map-frame gradients for (M, 2) map-frame points.

        Points whose interpolation stencil leaves the grid get ``outside_m`` and a zero gradient.
        """
        res = self.grid.resolution_m
        d = xy - self._o
        gx = (self._c * d[:, 0] + self._s * d[:, 1]) / res - 0.5  # continuous column of cell centres
        gy = (-self._s * d[:, 0] + self._c * d[:, 1]) / res - 0.5
        c0 = np.floor(gx).astype(np.int64)
        r0 = np.floor(gy).astype(np.int64)
        fx, fy = gx - c0, gy - r0
        h, w = self.distance_m.shape
        ok = (c0 >= 0) & (c0 + 1 < w) & (r0 >= 0) & (r0 + 1 < h)
        c0c, r0c = np.where(ok, c0, 0), np.where(ok, r0, 0)
        f = self.distance_m
        v00, v01 = f[r0c, c0c], f[r0c, c0c + 1]
        v10, v11 = f[r0c + 1, c0c], f[r0c + 1, c0c + 1]
        val = (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)
        dgx = ((1 - fy) * (v01 - v00) + fy * (v11 - v10)) / res  # ∂D/∂(grid x) [m/m]
        dgy = ((1 - fx) * (v10 - v00) + fx * (v11 - v01)) / res
        grad = np.column_stack([self._c * dgx - self._s * dgy, self._s * dgx + self._c * dgy])
        val = np.where(ok, val, outside_m)
        grad[~ok] = 0.0
        return val, grad


def refine_pose(field: DistanceField, points_xy: np.ndarray, pose_xy_yaw: np.ndarray,
                config: ScanMatchConfig | None = None) -> MatchResult:
    """Align scan points to the map around ``pose_xy_yaw`` (see module doc).

    Args:
        field: distance field of the static map.
        points_xy: (M, 2) scan endpoints in the map frame *computed with* ``pose_xy_yaw``.
        pose_xy_yaw: (3,) robot pose (map frame) the points were computed with.
        config: parameters.
    Returns:
        :class:`MatchResult`; the points at the refined pose are
        ``t' + R(θ' − θ) (p − t)`` (see :func:`move_points`).
    """
    cfg = config or ScanMatchConfig()
    x0 = np.asarray(pose_xy_yaw, dtype=np.float64).reshape(3)
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) > cfg.max_points:
        pts = pts[np.linspace(0, len(pts) - 1, cfg.max_points).round().astype(np.int64)]
    prior_inv = np.diag([cfg.prior_xy_m**-2, cfg.prior_xy_m**-2, cfg.prior_yaw_rad**-2])
    x = x0.copy()
    n_in, rms = 0, 0.0
    for it in range(cfg.iterations + 1):
        p = move_points(pts, x0, x)
        d, g = field.value_and_gradient(p, outside_m=cfg.inlier_m + 1.0)
        inl = d < cfg.inlier_m
        n_in = int(inl.sum())
        if n_in < cfg.min_inliers:
            return MatchResult(x0.copy(), n_in, 0.0, False)
        rms = float(math.sqrt(np.mean(d[inl] ** 2)))
        if it == cfg.iterations:
            break
        d, g, p = d[inl], g[inl], p[inl]
        w = np.minimum(1.0, cfg.huber_m / np.maximum(np.abs(d), 1e-12)) / cfg.point_std_m**2
        rel = p - x[:2]
        jac = np.column_stack([g[:, 0], g[:, 1], -g[:, 0] * rel[:, 1] + g[:, 1] * rel[:, 0]])  # (M, 3)
        dx = x - x0
        dx[2] = math.atan2(math.sin(dx[2]), math.cos(dx[2]))
        hess = (jac * w[:, None]).T @ jac + prior_inv
        rhs = -(jac.T @ (w * d) + prior_inv @ dx)
        step = np.linalg.solve(hess, rhs)
        x = x + step
        if np.abs(step[:2]).max() < 1e-4 and abs(step[2]) < 1e-5:
            p = move_points(pts, x0, x)
            d, _ = field.value_and_gradient(p, outside_m=cfg.inlier_m + 1.0)
            inl = d < cfg.inlier_m
            n_in = int(inl.sum())
            rms = float(math.sqrt(np.mean(d[inl] ** 2))) if n_in else 0.0
            break
    x[2] = math.atan2(math.sin(x[2]), math.cos(x[2]))
    return MatchResult(x, n_in, rms, True)


def move_points(points_xy: np.ndarray, pose_from: np.ndarray, pose_to: np.ndarray) -> np.ndarray:
    """(M, 2) map-frame points computed with robot pose ``pose_from`` re-expressed for ``pose_to``."""
    a = float(pose_to[2] - pose_from[2])
    c, s = math.cos(a), math.sin(a)
    rel = np.asarray(points_xy, dtype=np.float64) - np.asarray(pose_from[:2], dtype=np.float64)
    return np.column_stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]]) + pose_to[:2]


@dataclass(frozen=True)
class BatchMatch:
    """Outcome of :func:`refine_poses` for M poses.

    Attributes:
        poses_xy_yaw: (M, 3) refined robot poses (map frame; yaw wrapped).
        n_inliers: (M,) inlier points at the refined poses.
        rms_m: (M,) RMS distance of the inliers to the map [m] (``inf`` without inliers).
    """

    poses_xy_yaw: np.ndarray
    n_inliers: np.ndarray
    rms_m: np.ndarray


def refine_poses(field: DistanceField, points_robot_xy: np.ndarray, poses_xy_yaw: np.ndarray,
                 config: ScanMatchConfig | None = None) -> BatchMatch:
    """:func:`refine_pose` for many candidate poses at once (same scan), vectorised over the poses.

    The same objective and Gauss–Newton step as :func:`refine_pose`, each pose with its own prior
    centred on itself; a pose with fewer than ``min_inliers`` inliers at an iteration is not moved
    in that iteration. Used to polish global-localisation candidates (:mod:`.global_loc`).

    Args:
        field: distance field of the static map.
        points_robot_xy: (P, 2) scan endpoints in the *robot* frame (``base_footprint``) [m].
        poses_xy_yaw: (M, 3) starting robot poses (map frame).
        config: parameters (``max_points`` subsamples the points).
    Returns:
        :class:`BatchMatch`.
    """
    cfg = config or ScanMatchConfig()
    x0 = np.asarray(poses_xy_yaw, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(points_robot_xy, dtype=np.float64).reshape(-1, 2)
    if len(q) > cfg.max_points:
        q = q[np.linspace(0, len(q) - 1, cfg.max_points).round().astype(np.int64)]
    m_poses, n_pts = len(x0), len(q)
    prior_inv = np.array([cfg.prior_xy_m**-2, cfg.prior_xy_m**-2, cfg.prior_yaw_rad**-2])
    x = x0.copy()

    def residuals(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, s = np.cos(x[:, 2])[:, None], np.sin(x[:, 2])[:, None]
        rel = np.stack([c * q[None, :, 0] - s * q[None, :, 1], s * q[None, :, 0] + c * q[None, :, 1]], axis=-1)
        d, g = field.value_and_gradient((rel + x[:, None, :2]).reshape(-1, 2), outside_m=cfg.inlier_m + 1.0)
        return d.reshape(m_poses, n_pts), g.reshape(m_poses, n_pts, 2), rel

    for _ in range(cfg.iterations):
        d, g, rel = residuals(x)
        inl = d < cfg.inlier_m
        w = np.where(inl, np.minimum(1.0, cfg.huber_m / np.maximum(np.abs(d), 1e-12)), 0.0) / cfg.point_std_m**2
        jac = np.concatenate([g, (-g[..., 0] * rel[..., 1] + g[..., 1] * rel[..., 0])[..., None]], axis=-1)
        hess = np.einsum("mpi,mp,mpj->mij", jac, w, jac) + np.diag(prior_inv)[None]
        dx = x - x0
        dx[:, 2] = np.arctan2(np.sin(dx[:, 2]), np.cos(dx[:, 2]))
        rhs = -(np.einsum("mpi,mp->mi", jac, w * d) + prior_inv[None] * dx)
        step = np.linalg.solve(hess, rhs[..., None])[..., 0]
        step[inl.sum(axis=1) < cfg.min_inliers] = 0.0
        x = x + step
    d, _, _ = residuals(x)
    inl = d < cfg.inlier_m
    n_in = inl.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(n_in > 0, np.sqrt(np.where(inl, d * d, 0.0).sum(axis=1) / np.maximum(n_in, 1)), np.inf)
    x[:, 2] = np.arctan2(np.sin(x[:, 2]), np.cos(x[:, 2]))
    return BatchMatch(x, n_in, rms)
