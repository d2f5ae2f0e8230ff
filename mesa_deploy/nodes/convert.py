"""Re-packing between bus records (:mod:`mesa_deploy.bus.messages`) and the pure packages' types.

No computation beyond frame bookkeeping: physics outputs → ROS records (sim node), ROS records →
``nav`` inputs (localization, detector, planner, policy). Poses in the plane are ``(3,)`` arrays
``(x [m], y [m], yaw [rad])``; covariances of planar poses are ``(3, 3)`` over (x, y, yaw), embedded
in ROS's row-major 6×6 over (x, y, z, roll, pitch, yaw).
"""

from __future__ import annotations

import numpy as np

from ..bus import messages as msg
from ..bus.messages import Pose, Quat, Vec3
from ..nav.map_file import OccupancyMap
from ..nav.scan import ScanData
from ..physics import types as phys

_PLANAR = (0, 1, 5)  # x, y, yaw rows/cols of the 6×6 ROS covariance
_UNUSED_VARIANCE = 1e6  # z, roll, pitch of a planar estimate (what TurtleBot3 odometry reports)


def cov3_to_ros(cov3: np.ndarray) -> np.ndarray:
    """(3, 3) planar covariance → (36,) ROS covariance (z/roll/pitch variances 1e6)."""
    full = np.zeros((6, 6))
    full[2, 2] = full[3, 3] = full[4, 4] = _UNUSED_VARIANCE
    full[np.ix_(_PLANAR, _PLANAR)] = np.asarray(cov3, dtype=np.float64).reshape(3, 3)
    return full.ravel()


def cov3_from_ros(cov36: np.ndarray) -> np.ndarray:
    """(36,) ROS covariance → (3, 3) over (x, y, yaw)."""
    return np.asarray(cov36, dtype=np.float64).reshape(6, 6)[np.ix_(_PLANAR, _PLANAR)].copy()


def pose_to_xy_yaw(pose: Pose) -> np.ndarray:
    return np.array([pose.position_m.x, pose.position_m.y, pose.yaw_rad])


def xy_yaw_to_pose(xy_yaw: np.ndarray) -> Pose:
    x, y, yaw = (float(v) for v in xy_yaw)
    return Pose.from_xy_yaw(x, y, yaw)


# ------------------------------------------------------------------ physics → bus (sim node)
def scan_record(scan: phys.LaserScan) -> msg.LaserScan:
    return msg.LaserScan(
        stamp_ns=scan.stamp_ns, frame_id=scan.frame_id, angle_min_rad=scan.angle_min_rad,
        angle_max_rad=scan.angle_max_rad, angle_increment_rad=scan.angle_increment_rad,
        time_increment_s=scan.time_increment_s, scan_time_s=scan.scan_time_s, range_min_m=scan.range_min_m,
        range_max_m=scan.range_max_m, ranges_m=np.asarray(scan.ranges, np.float32),
        intensities=np.asarray(scan.intensities, np.float32),
    )  # fmt: skip


def odom_record(odom: phys.Odometry) -> msg.Odometry:
    return msg.Odometry(
        stamp_ns=odom.stamp_ns, frame_id=odom.frame_id, child_frame_id=odom.child_frame_id,
        pose=Pose.from_xy_yaw(odom.x_m, odom.y_m, odom.yaw_rad), linear_mps=Vec3(odom.v_mps, 0.0, 0.0),
        angular_radps=Vec3(0.0, 0.0, odom.omega_radps), pose_covariance=np.diag(odom.pose_cov_diag).ravel(),
        twist_covariance=np.diag(odom.twist_cov_diag).ravel(),
    )  # fmt: skip


def odom_transform(odom: phys.Odometry) -> msg.TransformStamped:
    """``odom → base_footprint`` from wheel odometry."""
    return msg.TransformStamped(odom.stamp_ns, odom.frame_id, odom.child_frame_id,
                                Vec3(odom.x_m, odom.y_m, 0.0), Quat.from_yaw(odom.yaw_rad))  # fmt: skip


def truth_pose_record(robot: phys.RobotTruth) -> msg.Odometry:
    """Ground-truth robot pose in ``map`` as nav_msgs/Odometry (twist in the body frame)."""
    return msg.Odometry(
        stamp_ns=robot.stamp_ns, frame_id="map", child_frame_id="base_footprint",
        pose=Pose.from_xy_yaw(robot.x_m, robot.y_m, robot.yaw_rad), linear_mps=Vec3(robot.v_mps, 0.0, 0.0),
        angular_radps=Vec3(0.0, 0.0, robot.omega_radps),
    )  # fmt: skip


def truth_humans_record(humans: phys.HumansTruth) -> msg.TrackedHumans:
    return msg.TrackedHumans(
        stamp_ns=humans.stamp_ns, frame_id="map", ids=np.asarray(humans.ids, np.uint32),
        positions_m=np.asarray(humans.positions, np.float64).reshape(-1, 2),
        velocities_mps=np.asarray(humans.velocities, np.float64).reshape(-1, 2),
        radii_m=np.asarray(humans.radii, np.float64).reshape(-1),
    )  # fmt: skip


# ------------------------------------------------------------------ bus → nav
def scan_data(scan: msg.LaserScan) -> ScanData:
    """Bus scan → :class:`ScanData`, with ``angle_max`` so that a wrong beam count is rejected downstream."""
    return ScanData(angle_min_rad=float(scan.angle_min_rad), angle_increment_rad=float(scan.angle_increment_rad),
                    range_min_m=float(scan.range_min_m), range_max_m=float(scan.range_max_m),
                    ranges=np.asarray(scan.ranges_m, np.float32), stamp_ns=int(scan.stamp_ns),
                    angle_max_rad=float(scan.angle_max_rad))  # fmt: skip


def odom_xy_yaw(odom: msg.Odometry) -> np.ndarray:
    return pose_to_xy_yaw(odom.pose)


def grid_record(grid: OccupancyMap, stamp_ns: int = 0) -> msg.OccupancyGrid:
    return msg.OccupancyGrid(stamp_ns=stamp_ns, frame_id="map", resolution_m=grid.resolution_m,
                             origin=xy_yaw_to_pose(grid.origin_xy_yaw), data=np.asarray(grid.data, np.int8),
                             map_load_time_ns=stamp_ns)  # fmt: skip


def grid_from_record(rec: msg.OccupancyGrid, source: str = "topic 'map'") -> OccupancyMap:
    """Raises MapError (bad values) like a map file would."""
    return OccupancyMap(
        np.asarray(rec.data, np.int8),
        rec.resolution_m,
        tuple(float(v) for v in pose_to_xy_yaw(rec.origin)),
        source,
    )  # type: ignore[arg-type]


def pose_cov_record(stamp_ns: int, xy_yaw: np.ndarray, cov3: np.ndarray) -> msg.PoseWithCovarianceStamped:
    return msg.PoseWithCovarianceStamped(stamp_ns=stamp_ns, frame_id="map", pose=xy_yaw_to_pose(xy_yaw),
                                         covariance=cov3_to_ros(cov3))  # fmt: skip


def humans_arrays(rec: msg.TrackedHumans) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ids (N,), positions (N, 2), velocities (N, 2), radii (N,)) as float64/int64 arrays."""
    return (
        np.asarray(rec.ids, np.int64).reshape(-1),
        np.asarray(rec.positions_m, np.float64).reshape(-1, 2),
        np.asarray(rec.velocities_mps, np.float64).reshape(-1, 2),
        np.asarray(rec.radii_m, np.float64).reshape(-1),
    )
