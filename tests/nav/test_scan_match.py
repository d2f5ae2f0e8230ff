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
    num = [(f.value_and_gradient(p + e, 9.0)[0] - f.value_and_gradient(p - e, 9.0)[0])[0] / (2 * h)
           for e in (np.array([[h, 0.0]]), np.array([[0.0, h]]))]
    # bilinear interpolation is piecewise smooth: compare away from cell-centre lines only
    gx = (x + 1.0) / 0.05 - 0.5
    gy = (y - 0.5) / 0.05 - 0.5
    if min(abs(gx - round(gx)), abs(gy - round(gy))) > 0.01:
        assert g[0] == pytest.approx(num, abs=1e-5)


def test_refine_recovers_a_perturbed_pose_with_people_in_view():
    m = room()
    true = np.array([2.0, 3.0, 0.4])
    people = np.array([[3.0, 3.5, 0.25], [1.0, 2.0, 0.3], [4.0, 2.0, 0.25]])
    s = synthetic_scan(m, true, range_max_m=5.6, circles_xyr=people, noise_std_m=0.01,
                       rng=np.random.default_rng(0))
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
