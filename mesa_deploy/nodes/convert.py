"""Re-packing between bus records (:mod:`mesa_deploy.bus.messages`) and the pure packages' types.

No computation beyond frame bookkeeping: physics outputs → ROS records (sim node), ROS records →
``nav`` inputs (localization, detector, planner, policy). Poses in the plane are ``(3,)`` arrays
``(x [m], y [m], yaw [rad])``; covariances of planar poses are ``(3, 3)`` over (x, y, yaw), embedded
in ROS's row-major 6×6 over (x, y, z, roll, pitch, yaw).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..bus import messages as msg
from ..bus.messages import Pose, Quat, Vec3
from ..nav.map_file import OccupancyMap
from ..nav.scan import ScanData
from ..physics import types as phys
from ..se2 import compose, inverse, wrap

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


# ------------------------------------------------------------------ odometry guard
@dataclass(frozen=True)
class OdomGuardConfig:
    """Plausibility bound of one odometry increment (TurtleBot3 burger: 0.22 m/s, 2.84 rad/s).

    An increment over ``Δt`` is a *jump* when it moves more than ``max_speed_mps · Δt + slack_m`` or
    turns more than ``max_yaw_rate_radps · Δt + slack_rad``. The bounds are ~2× the robot's limits
    (wheel slip, odometry noise and stamp jitter must not trip it); a 5 m teleport over one 0.1 s step
    is ~100× over.
    """

    max_speed_mps: float = 0.5  # [m/s]
    max_yaw_rate_radps: float = 6.0  # [rad/s]
    slack_m: float = 0.05  # [m]
    slack_rad: float = 0.2  # [rad]


class OdomGuard:
    """Gate for a node's odometry stream: drops what cannot be used, absorbs jumps.

    :meth:`check` takes the raw ``odom`` pose (3,) and its stamp and returns the pose to feed to the
    filter, or None when the sample is dropped:

    * non-finite pose or stamp → dropped (``counts['nonfinite']``);
    * stamp older than the last accepted one → dropped (``counts['stamp_backwards']``);
    * an increment above the :class:`OdomGuardConfig` bound (a teleport, an odometry reset, a wheel
      encoder glitch) → accepted, but the jump is *absorbed*: the guard re-bases its output so that this
      sample maps onto the previous output (zero motion), and every later increment is passed on
      unchanged from there (``counts['jumps']``). A particle filter fed the output therefore skips the
      motion update of that one step instead of moving every particle by the jump; if the robot really
      moved, the sensor update and random-particle recovery find it again.

    :attr:`offset_xy_yaw` is the transform ``output = offset ⊕ raw`` (identity until the first jump): a
    node that publishes ``map → odom`` from the filtered frame composes it with this offset to keep the
    ``odom`` frame of the robot's own ``/odom``.
    """

    COUNTERS = ("accepted", "jumps", "stamp_backwards", "nonfinite")

    def __init__(self, config: OdomGuardConfig | None = None) -> None:
        self.config = config or OdomGuardConfig()
        self.offset_xy_yaw = np.zeros(3)
        self.counts: dict[str, int] = dict.fromkeys(self.COUNTERS, 0)
        self._last: tuple[int, np.ndarray, np.ndarray] | None = None  # (stamp, raw, output)

    def reset(self) -> None:
        """Forget the history (new episode / re-initialised filter); the offset restarts at identity."""
        self.offset_xy_yaw = np.zeros(3)
        self._last = None

    def check(self, stamp_ns: int, odom_xy_yaw: np.ndarray) -> np.ndarray | None:
        raw = np.asarray(odom_xy_yaw, dtype=np.float64).reshape(3)
        if not np.isfinite(raw).all() or not isinstance(stamp_ns, (int, np.integer)):
            self.counts["nonfinite"] += 1
            return None
        stamp = int(stamp_ns)
        if self._last is not None:
            last_stamp, last_raw, last_out = self._last
            if stamp < last_stamp:
                self.counts["stamp_backwards"] += 1
                return None
            dt = (stamp - last_stamp) * 1e-9
            cfg = self.config
            d = math.hypot(raw[0] - last_raw[0], raw[1] - last_raw[1])
            a = abs(wrap(raw[2] - last_raw[2]))
            if d > cfg.max_speed_mps * dt + cfg.slack_m or a > cfg.max_yaw_rate_radps * dt + cfg.slack_rad:
                self.counts["jumps"] += 1
                self.offset_xy_yaw = compose(last_out, inverse(raw))
        out = compose(self.offset_xy_yaw, raw)
        self._last = (stamp, raw, out)
        self.counts["accepted"] += 1
        return out

    def check_record(self, odom: msg.Odometry) -> msg.Odometry | None:
        """:meth:`check` on a bus record: the same record with the guarded pose, or None (dropped)."""
        out = self.check(odom.stamp_ns, odom_xy_yaw(odom))
        return None if out is None else dataclasses.replace(odom, pose=xy_yaw_to_pose(out))
