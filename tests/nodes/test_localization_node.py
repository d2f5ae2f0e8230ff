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
    return LaserScan(stamp_ns=stamp, angle_min_rad=0.0, angle_max_rad=(n - 1) * s.angle_increment_rad,
                     angle_increment_rad=s.angle_increment_rad, range_min_m=s.range_min_m,
                     range_max_m=s.range_max_m, ranges_m=s.ranges)


def _drive(loc, grid, teleport_at=None, bad_scan_at=None, steps=30):
    """Robot drives +x at 0.2 m/s from (2, 2); odometry = truth (+5 m after ``teleport_at``)."""
    import dataclasses as dc

    from mesa_deploy.nav.scan import compose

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
