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
from .convert import grid_from_record, pose_to_xy_yaw, scan_data
from .runtime import NodeContext, run_node
from .sync import AnswerCache, StampJoin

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


def setup(ctx: NodeContext) -> None:
    grid = grid_from_record(ctx.wait_for_map())
    detector = HumanDetector(grid, DetectorConfig(max_range_m=ctx.args.max_range))
    state = {"tracker": MultiTracker(TrackerConfig())}
    pub_h, pub_m = ctx.bus.publisher("humans"), ctx.bus.publisher("humans/markers")
    join = StampJoin(("scan", "amcl_pose"))
    cache = AnswerCache()
    guard = ScanGuard()  # counts bad scans; a rejected scan yields no detections (the tracks coast)
    sensor_offset = np.array(robot_description(ctx.args.robot).scan_xy_yaw)  # --robot (runtime.base_parser)

    def handle(name: str, stamp_ns: int, item: object) -> None:
        st = cache.check(stamp_ns)
        if st == "repeat":  # any repeated input: the lockstep sim pairs by stamp and drops duplicates
            cache.replay()
        if st != "new":
            return
        got = join.add(name, stamp_ns, item)
        if got is None:
            return
        scan: LaserScan = got["scan"]
        pose = pose_to_xy_yaw(got["amcl_pose"].pose)
        data = scan_data(scan)
        if guard.check(data) == "stamp_backwards":
            return
        dets = detector.detect(data, pose, sensor_offset, pose_std_m=position_std(got["amcl_pose"]))
        tracks = state["tracker"].update(dets)
        answers = [(pub_h.publish, pub_h.publish(humans_record(stamp_ns, tracks))),
                   (pub_m.publish, pub_m.publish(markers_record(stamp_ns, tracks)))]  # fmt: skip
        cache.remember(stamp_ns, answers)
        ctx.health.values.update(detections=len(dets.radii_m), tracks=len(tracks), replays=cache.replays,
                                 **{f"scan_{k}": v for k, v in guard.counts.items()})
        ctx.health.ok("tracking")

    def on_initialpose(_: PoseWithCovarianceStamped) -> None:
        state["tracker"] = MultiTracker(TrackerConfig())
        guard.reset()
        join.reset()
        cache.reset()

    ctx.subscribe("initialpose", on_initialpose)
    ctx.subscribe("scan", lambda s: handle("scan", s.stamp_ns, s))
    ctx.subscribe("amcl_pose", lambda p: handle("amcl_pose", p.stamp_ns, p))


def main(argv: list[str] | None = None) -> int:
    return run_node("detector", argv, add_arguments, setup)


if __name__ == "__main__":
    sys.exit(main())
