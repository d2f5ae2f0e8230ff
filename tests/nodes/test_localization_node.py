"""Localization node helpers: odometry interpolated to a scan's stamp; particle cloud rows."""

from __future__ import annotations

import math

import numpy as np

from mesa_deploy.bus.messages import Odometry, Pose, Quat
from mesa_deploy.nodes.convert import odom_xy_yaw
from mesa_deploy.nodes.localization import odom_at, particles_to_poses


def odom(stamp: int, x: float, y: float, yaw: float) -> Odometry:
    return Odometry(stamp_ns=stamp, pose=Pose.from_xy_yaw(x, y, yaw))


def test_odom_is_interpolated_between_its_neighbours_and_across_the_yaw_wrap():
    buf = [odom(0, 0.0, 0.0, 3.0), odom(100, 1.0, 2.0, -3.0), odom(200, 3.0, 2.0, -3.0)]
    o = odom_at(buf, 50)
    x, y, yaw = odom_xy_yaw(o)
    assert o.stamp_ns == 50 and math.isclose(x, 0.5) and math.isclose(y, 1.0)
    # from 3.0 to -3.0 the short way round crosses ±π: halfway is π (not 0)
    assert math.isclose(abs(yaw), math.pi, abs_tol=1e-9)
    assert np.allclose(odom_xy_yaw(odom_at(buf, 100)), [1.0, 2.0, -3.0])
    assert np.allclose(odom_xy_yaw(odom_at(buf, 175)), [2.5, 2.0, -3.0])


def test_outside_the_buffer_the_nearest_odometry_is_used():
    buf = [odom(100, 1.0, 0.0, 0.0), odom(200, 2.0, 0.0, 0.0)]
    assert odom_at(buf, 10) is buf[0] and odom_at(buf, 999) is buf[1]


def test_particles_become_unit_quaternion_rows():
    rows = particles_to_poses(np.array([[1.0, 2.0, math.pi / 2], [0.0, 0.0, -math.pi]]))
    assert rows.shape == (2, 7) and np.allclose(rows[:, :2], [[1, 2], [0, 0]])
    assert np.allclose(np.linalg.norm(rows[:, 3:], axis=1), 1.0)
    assert math.isclose(Pose(orientation=Quat(*rows[0, 3:])).yaw_rad, math.pi / 2)


# ------------------------------------------------------------------ bad input through the node logic
def _room():
    from nav_maps import make_room  # tests/nav/nav_maps.py (on the pythonpath)

    return make_room()


def _scan_record(grid, pose, stamp):
    from mesa_deploy.bus.messages import LaserScan
    from mesa_deploy.nav.raycast import synthetic_scan

    s = synthetic_scan(grid, pose, stamp_ns=stamp)
    n = len(s.ranges)
    return LaserScan(
        stamp_ns=stamp,
        angle_min_rad=0.0,
        angle_max_rad=(n - 1) * s.angle_increment_rad,
        angle_increment_rad=s.angle_increment_rad,
        range_min_m=s.range_min_m,
        range_max_m=s.range_max_m,
        ranges_m=s.ranges,
    )


def _drive(loc, grid, teleport_at=None, bad_scan_at=None, steps=30):
    """Robot drives +x at 0.2 m/s from (2, 2); odometry = truth (+5 m after ``teleport_at``)."""
    import dataclasses as dc

    from mesa_deploy.se2 import compose

    errs, outs = [], []
    for k in range(steps):
        stamp = (k + 1) * 100_000_000
        truth = np.array([2.0 + 0.02 * k, 2.0, 0.0])
        raw = truth + (np.array([5.0, 0.0, 0.0]) if teleport_at is not None and k >= teleport_at else 0.0)
        scan = _scan_record(grid, truth, stamp)
        if k == bad_scan_at:
            scan = dc.replace(scan, ranges_m=scan.ranges_m[:100])  # wrong beam count
        out = dict(loc.step(scan, odom(stamp, *raw)))
        outs.append(out)
        est = pose_to_xy_yaw_(out["amcl_pose"].pose)
        errs.append(float(np.hypot(*(est[:2] - truth[:2]))))
        tf = out["tf"].transforms[0]
        m2o = np.array([tf.translation_m.x, tf.translation_m.y, tf.rotation.yaw_rad])
        # map → odom is published for the robot's own odom frame: composed with the raw odometry it is the pose
        assert np.allclose(compose(m2o, raw), est, atol=1e-6)
    return np.array(errs), outs


def pose_to_xy_yaw_(pose):
    from mesa_deploy.nodes.convert import pose_to_xy_yaw

    return pose_to_xy_yaw(pose)


def _localizer(grid):
    from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
    from mesa_deploy.nodes.localization import Localizer

    loc = Localizer(ParticleFilter(grid, AmclConfig(), seed=0))
    loc.set_pose(np.array([2.0, 2.0, 0.0]), np.diag([0.05**2, 0.05**2, 0.02**2]))
    return loc


def test_an_odometry_teleport_does_not_move_the_estimate():
    grid = _room()
    loc = _localizer(grid)
    errs, _ = _drive(loc, grid, teleport_at=10)
    assert loc.counters()["odom_jumps"] == 1
    assert errs.max() < 0.15  # without the guard the estimate jumps 5 m with the odometry


def test_a_scan_with_a_wrong_beam_count_still_gets_a_pose_but_no_sensor_update():
    grid = _room()
    loc = _localizer(grid)
    errs, outs = _drive(loc, grid, bad_scan_at=5, steps=10)
    assert loc.counters()["scan_rejected"] == 1
    assert "amcl_pose" in outs[5] and "particle_cloud" not in outs[5]
    assert errs.max() < 0.15


def test_a_scan_stamped_before_the_last_one_is_dropped():
    grid = _room()
    loc = _localizer(grid)
    truth = np.array([2.0, 2.0, 0.0])
    assert loc.step(_scan_record(grid, truth, 200), odom(200, *truth))
    assert loc.step(_scan_record(grid, truth, 100), odom(100, *truth)) == []
    assert loc.counters()["scan_stamp_backwards"] == 1


# ------------------------------------------------------------------ per-episode seeds, tracks
def _episode(loc, grid, start_stamp, seed, first="initialpose", steps=12):
    """One episode through the node logic: the sim's start (initialpose + sim/episode seed, same stamp,
    in either order), then scans while driving; returns the published (x, y, yaw) per scan."""
    start = np.array([2.0, 2.0, 0.1])
    cov = np.diag([0.25**2, 0.25**2, 0.2**2])
    if first == "initialpose":
        loc.initial_pose(start_stamp, start, cov)
        loc.episode_seed(start_stamp, seed)
    else:
        loc.episode_seed(start_stamp, seed)
        loc.initial_pose(start_stamp, start, cov)
    poses = []
    for k in range(steps):
        stamp = start_stamp + (k + 1) * 100_000_000
        truth = np.array([2.0 + 0.05 * k, 2.0, 0.1 + 0.1 * k])
        out = dict(loc.step(_scan_record(grid, truth, stamp), odom(stamp, *truth)))
        poses.append(pose_to_xy_yaw_(out["amcl_pose"].pose))
    return np.array(poses)


def test_an_episode_is_a_function_of_its_own_seed():
    """Episode with seed 5 after another episode equals the same episode run alone in a fresh node
    started with another --seed, whichever of initialpose / sim/episode comes first."""
    from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
    from mesa_deploy.nodes.localization import Localizer

    grid = _room()
    a = Localizer(ParticleFilter(grid, AmclConfig(), seed=0))
    _episode(a, grid, 1_000_000_000, seed=4)
    in_run = _episode(a, grid, 9_000_000_000, seed=5)
    b = Localizer(ParticleFilter(grid, AmclConfig(), seed=123))
    alone = _episode(b, grid, 1_000_000_000, seed=5, first="sim/episode")
    assert np.array_equal(in_run, alone)
    c = Localizer(ParticleFilter(grid, AmclConfig(), seed=0))
    other = _episode(c, grid, 1_000_000_000, seed=6)
    assert not np.array_equal(in_run, other)  # the seed matters


def test_tracks_are_predicted_to_the_scan_and_their_beams_not_scored():
    import dataclasses as dc

    from mesa_deploy.bus.messages import TrackedHumans
    from mesa_deploy.nav.raycast import synthetic_scan

    grid = _room()
    loc = _localizer(grid)
    truth = np.array([2.0, 2.0, 0.0])
    loc.step(_scan_record(grid, truth, 100_000_000), odom(100_000_000, *truth))
    tracks = TrackedHumans(
        stamp_ns=100_000_000,
        frame_id="map",
        ids=np.array([1], np.uint32),
        positions_m=np.array([[2.7, 2.0]]),
        velocities_mps=np.array([[1.0, 0.0]]),
        radii_m=np.array([0.25]),
    )
    stamp = 1_100_000_000  # 1 s later (0.3 m in 0.1 s would be an odometry jump)
    assert np.allclose(loc.people(tracks, 200_000_000), [[2.8, 2.0, 0.25]])  # 0.1 s at 1 m/s
    moved = np.array([2.3, 2.0, 0.0])
    person = np.array([[2.8, 2.0, 0.25]])
    tracks = dc.replace(tracks, velocities_mps=np.zeros((1, 2)), positions_m=person[:, :2])
    rec = dc.replace(
        _scan_record(grid, moved, stamp), ranges_m=synthetic_scan(grid, moved, circles_xyr=person).ranges
    )
    pending = loc.prepare(rec, odom(stamp, *moved))
    assert pending is not None and pending.good_scan
    loc.finish(pending, tracks)
    assert loc.updates == 2 and loc.pf.beams_on_people > 10
    assert loc.previous_stamp_ns == stamp
