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
from ..se2 import wrap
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
        The bilinear patch of a cell is written as ``v00 + fx a1 + fy a2 + fx fy a3`` (the four corners
        taken from the flat field), so the value and both partial derivatives share the corner
        differences.
        """
        inv_res = 1.0 / self.grid.resolution_m
        f = self.distance_m
        h, w = f.shape
        dx = xy[:, 0] - self._o[0]
        dy = xy[:, 1] - self._o[1]
        gx = (self._c * dx + self._s * dy) * inv_res - 0.5  # continuous column of cell centres
        gy = (self._c * dy - self._s * dx) * inv_res - 0.5
        c0, r0 = np.floor(gx), np.floor(gy)
        fx, fy = gx - c0, gy - r0
        ok = (c0 >= 0) & (c0 < w - 1) & (r0 >= 0) & (r0 < h - 1)
        idx = np.where(ok, r0 * w + c0, 0).astype(np.intp)
        flat = f.reshape(-1)
        v00, v01 = flat.take(idx), flat.take(idx + 1)
        v10, v11 = flat.take(idx + w), flat.take(idx + (w + 1))
        a1, a2 = v01 - v00, v10 - v00
        a3 = v11 - v10 - a1
        val = v00 + fx * a1 + fy * (a2 + fx * a3)
        dgx = (a1 + fy * a3) * inv_res  # ∂D/∂(grid x) [m/m]
        dgy = (a2 + fx * a3) * inv_res
        grad = np.empty((len(val), 2))
        grad[:, 0] = self._c * dgx - self._s * dgy
        grad[:, 1] = self._s * dgx + self._c * dgy
        val[~ok] = outside_m
        grad[~ok] = 0.0
        return val, grad


_SUBSAMPLE: dict[tuple[int, int], np.ndarray] = {}  # (points, max_points) -> evenly spaced indices


def _subsample(n: int, m: int) -> np.ndarray:
    sel = _SUBSAMPLE.get((n, m))
    if sel is None:
        if len(_SUBSAMPLE) > 64:
            _SUBSAMPLE.clear()
        sel = _SUBSAMPLE[(n, m)] = np.linspace(0, n - 1, m).round().astype(np.int64)
    return sel


def refine_pose(
    field: DistanceField,
    points_xy: np.ndarray,
    pose_xy_yaw: np.ndarray,
    config: ScanMatchConfig | None = None,
) -> MatchResult:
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
        pts = pts[_subsample(len(pts), cfg.max_points)]
    prior_xy, prior_yaw = cfg.prior_xy_m**-2, cfg.prior_yaw_rad**-2  # Σ₀⁻¹ (diagonal)
    inv_var = cfg.point_std_m**-2
    outside = cfg.inlier_m + 1.0
    rel0 = pts - x0[:2]  # points relative to the given position; at pose x: t + R(θ - θ₀) rel0
    x, y, th = float(x0[0]), float(x0[1]), float(x0[2])
    p = np.empty_like(pts)
    converged = False  # the last step was tiny: evaluate the pose it reached, then stop
    for it in range(cfg.iterations + 1):
        a = th - x0[2]
        ca, sa = math.cos(a), math.sin(a)
        rx = ca * rel0[:, 0] - sa * rel0[:, 1]  # p - t
        ry = sa * rel0[:, 0] + ca * rel0[:, 1]
        p[:, 0], p[:, 1] = rx + x, ry + y
        d, g = field.value_and_gradient(p, outside_m=outside)
        inl = d < cfg.inlier_m
        n_in = int(np.count_nonzero(inl))
        if n_in < cfg.min_inliers and not converged:
            return MatchResult(x0.copy(), n_in, 0.0, False)
        d = d[inl]
        if it == cfg.iterations or converged:
            break
        # J_i = [∂D/∂x, ∂D/∂y, ∇D · (p_i − t)^⊥]; the 3 x 3 normal equations as scalar sums
        gx, gy = g[inl, 0], g[inl, 1]
        gt = gy * rx[inl] - gx * ry[inl]
        w = np.minimum(1.0, cfg.huber_m / np.maximum(np.abs(d), 1e-12)) * inv_var
        wx, wy, wt = w * gx, w * gy, w * gt
        h00, h01, h02 = float(wx @ gx) + prior_xy, float(wx @ gy), float(wx @ gt)
        h11, h12, h22 = float(wy @ gy) + prior_xy, float(wy @ gt), float(wt @ gt) + prior_yaw
        b0 = -(float(wx @ d) + prior_xy * (x - x0[0]))
        b1 = -(float(wy @ d) + prior_xy * (y - x0[1]))
        b2 = -(float(wt @ d) + prior_yaw * wrap(a))
        s0, s1, s2 = _solve_sym3(h00, h01, h02, h11, h12, h22, b0, b1, b2)
        x, y, th = x + s0, y + s1, th + s2
        converged = max(abs(s0), abs(s1)) < 1e-4 and abs(s2) < 1e-5
    rms = math.sqrt(float(d @ d) / n_in) if n_in else 0.0
    return MatchResult(np.array([x, y, wrap(th)]), n_in, rms, True)


def _solve_sym3(
    h00: float, h01: float, h02: float, h11: float, h12: float, h22: float, b0: float, b1: float, b2: float
) -> tuple[float, float, float]:
    """Solve the symmetric 3 x 3 system ``H s = b`` by its adjugate (H is positive definite: the prior)."""
    c00, c01, c02 = h11 * h22 - h12 * h12, h02 * h12 - h01 * h22, h01 * h12 - h02 * h11
    c11, c12, c22 = h00 * h22 - h02 * h02, h01 * h02 - h00 * h12, h00 * h11 - h01 * h01
    det = h00 * c00 + h01 * c01 + h02 * c02
    return ((c00 * b0 + c01 * b1 + c02 * b2) / det, (c01 * b0 + c11 * b1 + c12 * b2) / det,
            (c02 * b0 + c12 * b1 + c22 * b2) / det)  # fmt: skip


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


def refine_poses(
    field: DistanceField,
    points_robot_xy: np.ndarray,
    poses_xy_yaw: np.ndarray,
    config: ScanMatchConfig | None = None,
) -> BatchMatch:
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
        q = q[_subsample(len(q), cfg.max_points)]
    m_poses, n_pts = len(x0), len(q)
    prior_inv = np.array([cfg.prior_xy_m**-2, cfg.prior_xy_m**-2, cfg.prior_yaw_rad**-2])
    x = x0.copy()

    def residuals(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, s = np.cos(x[:, 2])[:, None], np.sin(x[:, 2])[:, None]
        rel = np.stack(
            [c * q[None, :, 0] - s * q[None, :, 1], s * q[None, :, 0] + c * q[None, :, 1]], axis=-1
        )
        d, g = field.value_and_gradient((rel + x[:, None, :2]).reshape(-1, 2), outside_m=cfg.inlier_m + 1.0)
        return d.reshape(m_poses, n_pts), g.reshape(m_poses, n_pts, 2), rel

    for _ in range(cfg.iterations):
        d, g, rel = residuals(x)
        inl = d < cfg.inlier_m
        w = (
            np.where(inl, np.minimum(1.0, cfg.huber_m / np.maximum(np.abs(d), 1e-12)), 0.0)
            / cfg.point_std_m**2
        )
        jac = np.concatenate([g, (-g[..., 0] * rel[..., 1] + g[..., 1] * rel[..., 0])[..., None]], axis=-1)
        hess = np.einsum("mpi,mp,mpj->mij", jac, w, jac) + np.diag(prior_inv)[None]
        dx = x - x0
        dx[:, 2] = wrap(dx[:, 2])
        rhs = -(np.einsum("mpi,mp->mi", jac, w * d) + prior_inv[None] * dx)
        step = np.linalg.solve(hess, rhs[..., None])[..., 0]
        step[inl.sum(axis=1) < cfg.min_inliers] = 0.0
        x = x + step
    d, _, _ = residuals(x)
    inl = d < cfg.inlier_m
    n_in = inl.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(n_in > 0, np.sqrt(np.where(inl, d * d, 0.0).sum(axis=1) / np.maximum(n_in, 1)), np.inf)
    x[:, 2] = wrap(x[:, 2])
    return BatchMatch(x, n_in, rms)
