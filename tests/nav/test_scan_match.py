"""Scan-to-map refinement: distance-field gradient, pose recovery, prior along unconstrained directions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.raycast import synthetic_scan
from mesa_deploy.nav.scan import scan_to_points
from mesa_deploy.nav.scan_match import DistanceField, ScanMatchConfig, move_points, refine_pose


def room() -> OccupancyMap:
    d = np.zeros((120, 160), np.int8)  # 8 m x 6 m with two pillars (all directions constrained)
    d[:2, :] = d[-2:, :] = 100
    d[:, :2] = d[:, -2:] = 100
    d[30:40, 50:60] = 100
    d[70:90, 110:114] = 100
    return OccupancyMap(data=d, resolution_m=0.05, origin_xy_yaw=(-1.0, 0.5, 0.0), source="room")


def field_of(m: OccupancyMap) -> DistanceField:
    occ = m.data >= 65
    return DistanceField(m, ndimage.distance_transform_edt(~occ) * m.resolution_m)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 6.5), st.floats(1.0, 5.5))
def test_gradient_matches_finite_differences(x, y):
    f = field_of(room())
    p = np.array([[x, y]])
    _, g = f.value_and_gradient(p, 9.0)
    h = 1e-4
    num = [
        (f.value_and_gradient(p + e, 9.0)[0] - f.value_and_gradient(p - e, 9.0)[0])[0] / (2 * h)
        for e in (np.array([[h, 0.0]]), np.array([[0.0, h]]))
    ]
    # bilinear interpolation is piecewise smooth: compare away from cell-centre lines only
    gx = (x + 1.0) / 0.05 - 0.5
    gy = (y - 0.5) / 0.05 - 0.5
    if min(abs(gx - round(gx)), abs(gy - round(gy))) > 0.01:
        assert g[0] == pytest.approx(num, abs=1e-5)


def test_refine_recovers_a_perturbed_pose_with_people_in_view():
    m = room()
    true = np.array([2.0, 3.0, 0.4])
    people = np.array([[3.0, 3.5, 0.25], [1.0, 2.0, 0.3], [4.0, 2.0, 0.25]])
    s = synthetic_scan(
        m, true, range_max_m=5.6, circles_xyr=people, noise_std_m=0.01, rng=np.random.default_rng(0)
    )
    wrong = true + np.array([0.12, -0.08, math.radians(3.0)])
    pts = scan_to_points(s, wrong).points_xy
    r = refine_pose(field_of(m), pts, wrong)
    assert r.matched
    assert np.linalg.norm(r.pose_xy_yaw[:2] - true[:2]) < 0.02
    assert abs(r.pose_xy_yaw[2] - true[2]) < math.radians(0.3)
    before = refine_pose(field_of(m), pts, wrong, ScanMatchConfig(iterations=1)).rms_m
    assert r.rms_m < before


def test_prior_holds_the_unconstrained_direction_of_a_corridor():
    d = np.zeros((60, 400), np.int8)  # 20 m long corridor, walls only along x: x is not observable
    d[:2, :] = d[-2:, :] = 100
    m = OccupancyMap(data=d, resolution_m=0.05, source="corridor")
    true = np.array([10.0, 1.4, 0.0])
    s = synthetic_scan(m, true, range_max_m=5.6)
    given_pose = true + np.array([0.3, 0.1, math.radians(2.0)])
    r = refine_pose(field_of(m), scan_to_points(s, given_pose).points_xy, given_pose)
    assert abs(r.pose_xy_yaw[1] - true[1]) < 0.02 and abs(r.pose_xy_yaw[2]) < math.radians(0.3)
    assert r.pose_xy_yaw[0] == pytest.approx(given_pose[0], abs=0.02)  # stays at the prior, no drift


def test_too_few_inliers_keep_the_given_pose_and_move_points_is_rigid():
    m = room()
    pose = np.array([2.0, 3.0, 0.0])
    far = np.array([[2.5, 3.0], [2.6, 3.1]])  # mid-room points, no wall near: no inliers
    r = refine_pose(field_of(m), far, pose)
    assert not r.matched and np.array_equal(r.pose_xy_yaw, pose)
    pts = np.random.default_rng(1).normal(size=(10, 2))
    moved = move_points(pts, pose, pose + np.array([1.0, -2.0, 0.7]))
    dist = lambda p: np.linalg.norm(p[:, None] - p[None], axis=-1)
    assert np.allclose(dist(moved), dist(pts))
    assert np.allclose(move_points(moved, pose + np.array([1.0, -2.0, 0.7]), pose), pts)
    with pytest.raises(ConfigError, match="inlier_m"):
        ScanMatchConfig(inlier_m=0.0)


@settings(max_examples=15, deadline=None)
@given(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(-0.08, 0.08))
def test_batched_refinement_equals_the_single_pose_loop(dx, dy, dyaw):
    """refine_poses (vectorised over poses, robot-frame points) = refine_pose per pose (map-frame points)."""
    from mesa_deploy.nav.scan_match import refine_poses

    m = room()
    f = field_of(m)
    true = np.array([2.0, 3.0, 0.4])
    s = synthetic_scan(m, true, range_max_m=5.6, noise_std_m=0.01, rng=np.random.default_rng(3))
    starts = np.array([true + [dx, dy, dyaw], true - [dy, dx, dyaw], true + [dx, -dy, 0.5 * dyaw]])
    cfg = ScanMatchConfig(iterations=8)
    batch = refine_poses(f, scan_to_points(s).points_xy, starts, cfg)
    for k, x0 in enumerate(starts):
        one = refine_pose(f, scan_to_points(s, x0).points_xy, x0, cfg)
        assert np.allclose(batch.poses_xy_yaw[k], one.pose_xy_yaw, atol=2e-4)
        assert batch.n_inliers[k] == one.n_inliers
        assert batch.rms_m[k] == pytest.approx(one.rms_m, abs=1e-4)


def _reference_refine(f: DistanceField, pts: np.ndarray, x0: np.ndarray, cfg: ScanMatchConfig) -> np.ndarray:
    """The module doc's Gauss–Newton in matrix form (np.linalg.solve on the 3 x 3 normal equations)."""
    prior_inv = np.diag([cfg.prior_xy_m**-2, cfg.prior_xy_m**-2, cfg.prior_yaw_rad**-2])
    x = x0.copy()
    for _ in range(cfg.iterations):
        p = move_points(pts, x0, x)
        d, g = f.value_and_gradient(p, outside_m=cfg.inlier_m + 1.0)
        inl = d < cfg.inlier_m
        d, g, p = d[inl], g[inl], p[inl]
        w = np.minimum(1.0, cfg.huber_m / np.maximum(np.abs(d), 1e-12)) / cfg.point_std_m**2
        rel = p - x[:2]
        jac = np.column_stack([g[:, 0], g[:, 1], -g[:, 0] * rel[:, 1] + g[:, 1] * rel[:, 0]])
        dx = x - x0
        dx[2] = math.atan2(math.sin(dx[2]), math.cos(dx[2]))
        step = np.linalg.solve((jac * w[:, None]).T @ jac + prior_inv, -(jac.T @ (w * d) + prior_inv @ dx))
        x = x + step
        if np.abs(step[:2]).max() < 1e-4 and abs(step[2]) < 1e-5:
            break
    x[2] = math.atan2(math.sin(x[2]), math.cos(x[2]))
    return x


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(-0.07, 0.07), st.integers(0, 3))
def test_refine_pose_equals_the_matrix_form_gauss_newton(dx, dy, dyaw, seed):
    """The scalar-sum normal equations and the adjugate solve give the matrix-form iteration's pose."""
    m = room()
    f = field_of(m)
    true = np.array([2.0, 3.0, 0.4])
    s = synthetic_scan(m, true, range_max_m=5.6, noise_std_m=0.01, rng=np.random.default_rng(seed))
    wrong = true + np.array([dx, dy, dyaw])
    pts = scan_to_points(s, wrong).points_xy
    cfg = ScanMatchConfig()
    sub = pts[np.linspace(0, len(pts) - 1, cfg.max_points).round().astype(int)]  # refine_pose's subsample
    want = _reference_refine(f, sub, wrong, cfg)
    np.testing.assert_allclose(refine_pose(f, sub, wrong, cfg).pose_xy_yaw, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(refine_pose(f, pts, wrong, cfg).pose_xy_yaw, want, rtol=0, atol=1e-9)


def test_distance_field_value_is_bilinear_interpolation_on_a_rotated_map():
    """Value = scipy's order-1 map_coordinates at the point's continuous cell-centre coordinates (any map
    yaw); points whose 2 x 2 stencil leaves the grid get ``outside_m`` and a zero gradient."""
    d = np.zeros((50, 70), np.int8)
    d[10:14, 20:40] = d[30:45, 50:53] = 100
    yaw = 0.6
    m = OccupancyMap(data=d, resolution_m=0.05, origin_xy_yaw=(1.0, -2.0, yaw), source="rotated")
    occ = m.data >= 65
    dist = ndimage.distance_transform_edt(~occ) * m.resolution_m
    f = DistanceField(m, dist)
    rng = np.random.default_rng(7)
    gxy = np.column_stack(
        [rng.uniform(-3, 72, 400), rng.uniform(-3, 52, 400)]
    )  # continuous (col, row) of centres
    local = (gxy + 0.5) * m.resolution_m
    c, s_ = math.cos(yaw), math.sin(yaw)
    xy = np.column_stack(
        [1.0 + c * local[:, 0] - s_ * local[:, 1], -2.0 + s_ * local[:, 0] + c * local[:, 1]]
    )
    val, grad = f.value_and_gradient(xy, outside_m=-1.0)
    inside = (gxy[:, 0] >= 0) & (gxy[:, 0] < 69) & (gxy[:, 1] >= 0) & (gxy[:, 1] < 49)
    want = ndimage.map_coordinates(dist, [gxy[inside, 1], gxy[inside, 0]], order=1)
    np.testing.assert_allclose(val[inside], want, rtol=0, atol=1e-12)
    assert np.all(val[~inside] == -1.0) and np.all(grad[~inside] == 0.0) and (~inside).sum() > 20
