"""LiDAR: ranges to walls at known distances, REP 117 out-of-range values, human visibility."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from physics_helpers import room_sim, with_flow, with_physics

from mesa_deploy.errors import ConfigError
from mesa_deploy.physics.lidar import (
    HOKUYO,
    LDS01,
    LidarProfile,
    ranges_from_hits,
    ray_box_distances,
    ray_circle_distances,
)
from mesa_deploy.physics.scenario import load_sim
from mesa_deploy.physics.walls import boxes_to_world
from mesa_deploy.physics.world import PhysicsWorld


def _expected(world: PhysicsWorld, res) -> dict[float, float]:
    """Distances from base_scan to the room walls ([0, 6] x [0, 4]) along ±x, ±y."""
    off = world.robot.scan_offset
    c, s = math.cos(res.robot.yaw_rad), math.sin(res.robot.yaw_rad)
    sx = res.robot.x_m + c * off[0] - s * off[1]
    sy = res.robot.y_m + s * off[0] + c * off[1]
    return {0.0: 6.0 - sx, math.pi / 2: 4.0 - sy, -math.pi: sx, -math.pi / 2: sy}


def _beam(scan, angle: float) -> int:
    return round((angle - scan.angle_min_rad) / scan.angle_increment_rad) % len(scan.ranges)


def test_range_to_walls_within_noise(room) -> None:
    with PhysicsWorld(room_sim(), room) as world:
        res = world.reset(seed=1)
        scans = [res.scan] + [world.step((0.0, 0.0)).scan for _ in range(9)]
        assert all(s is not None for s in scans)
        expected = _expected(world, res)
        for angle, dist in expected.items():
            vals = np.array([s.ranges[_beam(s, angle)] for s in scans], dtype=np.float64)
            assert np.all(np.abs(vals - dist) < 4 * HOKUYO.noise_std_m), (angle, dist, vals)
            assert abs(vals.mean() - dist) < 2 * HOKUYO.noise_std_m
        noise = np.concatenate([s.ranges[_beam(s, 0.0) : _beam(s, 0.0) + 1] for s in scans]) - expected[0.0]
        assert noise.std() > 0  # noise is on


def test_scan_fields_and_rate(room) -> None:
    with PhysicsWorld(room_sim(), room) as world:
        scan = world.reset(0).scan
        assert scan.ranges.dtype == np.float32 and scan.ranges.shape == (360,)
        assert scan.frame_id == "base_scan"
        assert scan.angle_min_rad == pytest.approx(-math.pi)
        assert scan.angle_increment_rad == pytest.approx(2 * math.pi / 360)
        assert scan.angle_max_rad == pytest.approx(math.pi - 2 * math.pi / 360)
        assert (scan.range_min_m, scan.range_max_m, scan.scan_time_s) == (0.06, 5.6, 0.1)
        assert scan.time_increment_s == pytest.approx(0.1 / 360)
        stamps = [world.step((0.0, 0.0)).scan.stamp_ns for _ in range(3)]
        assert np.diff(stamps).tolist() == [100_000_000, 100_000_000]


def test_lds01_profile_rate_and_inf_beyond_range(room) -> None:
    sim = with_physics(room_sim(), lidar="lds01", lidar_noise_std_m=0.0)
    with PhysicsWorld(sim, room) as world:
        res = world.reset(0)
        scans = [world.step((0.0, 0.0)).scan for _ in range(4)]
        assert [s is not None for s in scans] == [False, True, False, True]  # 5 Hz with 0.1 s steps
        scan = scans[1]
        assert (scan.range_min_m, scan.range_max_m, scan.angle_min_rad) == (0.12, 3.5, 0.0)
        expected = _expected(world, res)
        assert expected[0.0] > 3.5 and scan.ranges[_beam(scan, 0.0)] == np.inf  # wall 4 m away: no return
        assert scan.ranges[_beam(scan, -math.pi)] == pytest.approx(expected[-math.pi], abs=2e-3)


def test_ranges_from_hits_rep117() -> None:
    prof = LidarProfile(range_min_m=0.1, range_max_m=2.0, noise_std_m=0.0)
    out = ranges_from_hits(np.array([True, True, False, True]), np.array([0.5, 0.01, 1.0, 0.999]), prof, None)
    np.testing.assert_array_equal(out, np.array([1.0, -np.inf, np.inf, 1.998], dtype=np.float32))


def test_ray_circle_closed_form() -> None:
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    t = ray_circle_distances(np.zeros(2), dirs, np.array([[3.0, 0.0], [0.0, 2.0]]), np.array([0.5, 1.0]))
    np.testing.assert_allclose(t, [2.5, 1.0, np.inf])
    t = ray_circle_distances(np.zeros(2), dirs, np.array([[0.1, 0.0]]), np.array([0.5]))
    np.testing.assert_allclose(t, [0.0, 0.0, 0.0])  # origin inside


def test_humans_visible_analytic_equals_bullet_cast(room) -> None:
    base = with_flow(room_sim(start=(2.0, 0.6, 0.0)), initial_groups=3, groups_per_min=0.0)
    scans = {}
    for mode in ("analytic", "bullet"):
        sim = with_physics(base, human_rays=mode, lidar_noise_std_m=0.0)
        with PhysicsWorld(sim, room) as world:
            res = world.reset(seed=3)
            scans[mode] = res.scan.ranges
            humans = res.humans
            x, y, _, yaw = world.robot.pose()
            off = world.robot.scan_offset
            sensor = np.array([x + math.cos(yaw) * off[0] - math.sin(yaw) * off[1],
                               y + math.sin(yaw) * off[0] + math.cos(yaw) * off[1]])  # fmt: skip
            angles = yaw + world.lidar_profile.angles()
    assert len(humans.ids) >= 2
    # the humans shadow part of the walls ...
    walls_only = PhysicsWorld(with_physics(room_sim(start=(2.0, 0.6, 0.0)), lidar_noise_std_m=0.0), room)
    empty = walls_only.reset(seed=3).scan.ranges
    walls_only.close()
    shadowed = scans["analytic"] < empty - 0.05
    assert shadowed.sum() >= 5
    # ... and the closed-form hits agree with Bullet's cast against the capsule bodies, except beams
    # that graze a human's circle (tangent within 5 mm: Bullet's hit tolerance decides either way)
    a, b = scans["analytic"].astype(np.float64), scans["bullet"].astype(np.float64)
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    diff = np.zeros_like(a)
    diff[np.isfinite(a)] = np.abs(a - b)[np.isfinite(a)]
    bad = np.flatnonzero(diff > 5e-3)
    assert bad.size <= 2
    for i in bad:
        u = np.array([math.cos(angles[i]), math.sin(angles[i])])
        rel = humans.positions - sensor
        miss = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0]) - humans.radii  # beam line to circle edge [m]
        assert np.min(np.abs(miss)) < 5e-3, (i, a[i], b[i])


def test_profile_validation() -> None:
    with pytest.raises(ConfigError, match="range_min_m < range_max_m"):
        LidarProfile(range_min_m=3.0, range_max_m=2.0)
    with pytest.raises(ConfigError, match="'beams' must be in"):
        dataclasses.replace(LDS01, beams=0)


def test_ray_box_closed_form() -> None:
    # unit square centred at (2, 0); a 45° grid yaw turns it into a diamond with corners on the axes
    d = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [math.sqrt(0.5), math.sqrt(0.5)]])
    t = ray_box_distances(np.zeros(2), d, np.array([[2.0, 0.0]]), np.array([[0.5, 0.5]]), 0.0)
    np.testing.assert_allclose(t[:2], [1.5, np.inf])
    assert t[2] == np.inf
    assert t[3] == np.inf  # y = x stays above the square (y ≤ 0.5 only for x ≤ 0.5 < 1.5)
    rot = ray_box_distances(np.zeros(2), d[:1], np.array([[2.0, 0.0]]), np.array([[0.5, 0.5]]), math.pi / 4)
    np.testing.assert_allclose(rot, [2.0 - math.sqrt(0.5)])  # the diamond's left corner
    inside = ray_box_distances(np.array([2.1, 0.0]), d, np.array([[2.0, 0.0]]), np.array([[0.5, 0.5]]), 0.3)
    np.testing.assert_array_equal(inside, 0.0)
    assert ray_box_distances(np.zeros(2), d, np.zeros((0, 2)), np.zeros((0, 2)), 0.0).tolist() == [np.inf] * 4


@pytest.mark.parametrize("name", ["corridor", "office"])
def test_analytic_wall_rays_equal_bullet_cast(name: str) -> None:
    """Closed-form wall hits equal Bullet's ray batch, except beams grazing a box corner (< 4 cm away:
    Bullet rounds box corners by its 0.04 m collision margin)."""
    sim = load_sim(name)
    sweeps: dict[str, list] = {}
    for mode in ("analytic", "bullet"):
        cfg = dataclasses.replace(
            sim, physics=dataclasses.replace(sim.physics, wall_rays=mode, lidar_noise_std_m=0.0),
            humans=dataclasses.replace(sim.humans, max_humans=0),
        )  # fmt: skip
        with PhysicsWorld(cfg) as world:
            res = world.reset(seed=3)
            out = []
            for _ in range(20):
                x, y, _, yaw = world.robot.pose()
                off = world.robot.scan_offset
                sensor = np.array([x + math.cos(yaw) * off[0] - math.sin(yaw) * off[1],
                                   y + math.sin(yaw) * off[0] + math.cos(yaw) * off[1]])  # fmt: skip
                out.append((res.scan.ranges.astype(np.float64), sensor, yaw + world.lidar_profile.angles()))
                res = world.step((0.2, 0.6))
            corners = _box_corners(world)
        sweeps[mode] = out
    n_beams = bad = 0
    for (ra, sensor, ang), (rb, _, _) in zip(sweeps["analytic"], sweeps["bullet"]):
        assert np.array_equal(np.isfinite(ra), np.isfinite(rb))
        fin = np.isfinite(ra)
        n_beams += int(fin.sum())
        diff = np.zeros_like(ra)
        diff[fin] = np.abs(ra[fin] - rb[fin])
        for i in np.flatnonzero(diff > 5e-3):
            bad += 1
            near = min(ra[i], rb[i])
            hit = sensor + near * np.array([math.cos(ang[i]), math.sin(ang[i])])
            assert np.min(np.hypot(*(corners - hit).T)) < 0.04, (i, ra[i], rb[i])
    assert n_beams > 5000 and bad <= n_beams * 1e-3


def _box_corners(world: PhysicsWorld) -> np.ndarray:
    centres, half, yaw = boxes_to_world(world.map, world.solid_boxes)
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for sx, sy in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
        lx, ly = sx * half[:, 0], sy * half[:, 1]
        out.append(centres + np.stack([c * lx - s * ly, s * lx + c * ly], axis=-1))
    return np.concatenate(out)
