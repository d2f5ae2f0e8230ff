"""detector node: humans from LiDAR (mesa_deploy.nav.detection) tracked over time (mesa_deploy.nav.tracking).

Subscribes ``map`` (once), ``scan``, ``amcl_pose`` and ``initialpose`` (a new episode or a re-localised
robot: the tracker, with its static-obstacle memory, starts afresh). A scan and the pose the
localization node computed for it carry the same stamp and are joined on it; the pose's covariance
widens the static-map tolerance (``HumanDetector.detect``'s ``pose_std_m``). The result is published on
``humans`` (mesa_msgs/TrackedHumans, map frame, confirmed tracks only) and ``humans/markers`` (a disc
and a velocity arrow per human).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ..bus.messages import (
    LaserScan,
    Marker,
    MarkerArray,
    Pose,
    PoseWithCovarianceStamped,
    Quat,
    TrackedHumans,
    Vec3,
)
from ..nav.detection import DetectorConfig, HumanDetector
from ..nav.scan import ScanGuard
from ..nav.tracking import MultiTracker, TrackedHuman, TrackerConfig
from ..robot_description import BURGER, robot_description
from .base import StampedNode
from .convert import grid_from_record, pose_to_xy_yaw, scan_data

SENSOR_OFFSET = BURGER.scan_xy_yaw  # base_scan in base_footprint, TurtleBot3 burger URDF [m, rad]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-range", type=float, default=DetectorConfig.max_range_m, help="ignore returns beyond [m]"
    )


def position_std(p: PoseWithCovarianceStamped) -> float:
    """Largest position standard deviation [m] of a pose's covariance (0 when absent or invalid)."""
    cov = np.asarray(p.covariance, dtype=np.float64).reshape(-1)
    if cov.size != 36 or not np.isfinite(cov).all():
        return 0.0
    xy = cov.reshape(6, 6)[:2, :2]
    return float(math.sqrt(max(np.linalg.eigvalsh(0.5 * (xy + xy.T)).max(), 0.0)))


def humans_record(stamp_ns: int, tracks: list[TrackedHuman]) -> TrackedHumans:
    n = len(tracks)
    return TrackedHumans(
        stamp_ns=stamp_ns, frame_id="map", ids=np.array([t.id for t in tracks], np.uint32),
        positions_m=np.array([t.position_xy for t in tracks], np.float64).reshape(n, 2),
        velocities_mps=np.array([t.velocity_xy for t in tracks], np.float64).reshape(n, 2),
        radii_m=np.array([t.radius_m for t in tracks], np.float64),
    )  # fmt: skip


def markers_record(stamp_ns: int, tracks: list[TrackedHuman]) -> MarkerArray:
    """One DELETEALL, then per human a cylinder (radius) and an arrow (velocity, 1 s long)."""
    ms = [Marker(ns="humans", id=0, action=Marker.DELETEALL)]
    n = len(tracks)
    if n:
        # Runs at 10 Hz for ~15 humans, so: one numpy call per quantity for all humans (elementwise
        # the same values as per-human scalar calls), plain floats from tolist(), the yaw quaternion
        # with Quat.from_yaw's formula inline, and the immutable position / identity rotation shared
        # by a human's two markers.
        vel = np.array([t.velocity_xy for t in tracks], np.float64).reshape(n, 2)
        yaws = np.arctan2(vel[:, 1], vel[:, 0]).tolist()
        speeds = np.hypot(vel[:, 0], vel[:, 1]).tolist()
        xys = np.array([t.position_xy for t in tracks], np.float64).reshape(n, 2).tolist()
        upright = Quat(0.0, 0.0, 0.0, 1.0)  # Quat.from_yaw(0.0)
        for t, (x, y), yaw, speed in zip(tracks, xys, yaws, speeds):
            at = Vec3(x, y, 0.0)
            d = 2 * t.radius_m
            ms.append(
                Marker(ns="humans", id=2 * t.id, type=Marker.CYLINDER, pose=Pose(at, upright),
                       scale_m=Vec3(d, d, 1.7), color_rgba=(0.9, 0.5, 0.2, 0.6))
            )  # fmt: skip
            half = 0.5 * yaw
            ms.append(
                Marker(ns="humans", id=2 * t.id + 1, type=Marker.ARROW,
                       pose=Pose(at, Quat(0.0, 0.0, math.sin(half), math.cos(half))),
                       scale_m=Vec3(max(speed, 0.01), 0.05, 0.05), color_rgba=(1, 0, 0, 1))
            )  # fmt: skip
    return MarkerArray(stamp_ns=stamp_ns, frame_id="map", markers=tuple(ms))


class DetectorNode(StampedNode):
    name = "detector"
    inputs = ("scan", "amcl_pose")
    outputs = ("humans", "humans/markers")
    add_arguments = staticmethod(add_arguments)

    def setup(self) -> None:
        grid = grid_from_record(self.ctx.wait_for_map())
        self.detector = HumanDetector(grid, DetectorConfig(max_range_m=self.args.max_range))
        self.tracker = MultiTracker(TrackerConfig())
        self.guard = ScanGuard()  # counts bad scans; a rejected scan yields no detections (the tracks coast)
        self.sensor_offset = np.array(robot_description(self.args.robot).scan_xy_yaw)  # --robot
        self.detections = self.tracks = 0
        self.subscribe("initialpose", self.on_initialpose)

    def on_inputs(self, got: dict, stamp_ns: int) -> list | None:
        scan: LaserScan = got["scan"]
        data = scan_data(scan)
        if self.guard.check(data) == "stamp_backwards":
            return None
        pose = pose_to_xy_yaw(got["amcl_pose"].pose)
        dets = self.detector.detect(data, pose, self.sensor_offset, pose_std_m=position_std(got["amcl_pose"]))
        tracks = self.tracker.update(dets)
        self.detections, self.tracks = len(dets.radii_m), len(tracks)
        self.ctx.health.ok("tracking")
        return [self.send(self.pub["humans"].publish, humans_record(stamp_ns, tracks)),
                self.send(self.pub["humans/markers"].publish, markers_record(stamp_ns, tracks))]  # fmt: skip

    def health_values(self) -> dict:
        return {"detections": self.detections, "tracks": self.tracks,
                **{f"scan_{k}": v for k, v in self.guard.counts.items()}}  # fmt: skip

    def on_initialpose(self, _: PoseWithCovarianceStamped) -> None:
        """A new episode or a re-localised robot: the tracker, with its static-obstacle memory, starts afresh."""
        self.tracker = MultiTracker(TrackerConfig())
        self.guard.reset()
        self.reset_inputs()


setup, main = DetectorNode.start, DetectorNode.main  # the node-module contract (nodes/runtime.py)


if __name__ == "__main__":
    sys.exit(main())
