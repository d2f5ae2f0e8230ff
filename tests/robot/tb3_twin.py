"""A TurtleBot3 twin as the stack sees it through zenoh-bridge-ros2dds, for end-to-end tests of
``mesa-deploy robot``.

What it presents, as the bridge would: its own zenoh session listening on loopback (the bridge's
``tcp/…:7447``), keys = ROS topic names without the leading ``/`` under the robot's namespace, raw CDR
payloads serialised by rclpy (``rclpy.serialization``; ``tf`` / ``tf_static`` by rosbags' stock
typestore: tf2_msgs has no Jazzy wheel), ``tf_static`` through an AdvancedPublisher cache (the
bridge's transient-local route), robot clocks offset from the host's.

What it does, as the robot would: a unicycle driven at 50 Hz by the command the firmware holds,
changing speed at once (the bring-up's ``motors.profile_acceleration`` is 0: no profile).
The command path is the documented set-up: the stack's ``mesa/cmd_vel`` → the robot-side watchdog's
rule (:class:`mesa_cmd_watchdog.core.CmdWatchdog`, 0.3 s, checked every 20 ms like the node) →
``turtlebot3_node`` (int32 of x·100) → the OpenCR clamps → kept until replaced (the firmware has no
``cmd_vel`` timeout). A shadow robot fed the same commands without the watchdog records how far the
bare firmware would have gone blind. Odometry drifts (scale and yaw-rate bias); LiDAR scans are
ray-cast in the map with the LDS-01 (hls_lfcd_lds_driver) or LDS-02 (ld08_driver) header layout.

``link(False)`` cuts the WiFi: no sample in either direction until ``link(True)``.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from dataclasses import dataclass
from typing import Self

import numpy as np
import zenoh
import zenoh.ext
from mesa_cmd_watchdog.core import CmdWatchdog, WatchdogConfig, limits_for
from rosbags.typesys import Stores, get_typestore

from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.raycast import raycast
from mesa_deploy.nodes.sim import firmware_command

NS = 1_000_000_000
SCAN_IN_BASE_LINK_M = (-0.032, 0.0, 0.172)  # burger URDF
BASE_LINK_Z_M = 0.010


@dataclass(frozen=True)
class TwinConfig:
    distro: str = "humble"  # humble: cmd_vel is Twist; jazzy: TwistStamped
    namespace: str = "tb3"
    lidar: str = "lds01"  # lds01 | lds02
    start: tuple[float, float, float] = (4.0, 0.0, 0.0)  # true pose in the map [m, m, rad]
    watchdog_s: float | None = 0.3  # None: the bare firmware
    odom_v_scale: float = 1.02  # odometry drift: wheel-radius error
    odom_w_bias_radps: float = 0.01  # and a yaw-rate bias
    clock_offset_s: float = 37.0  # robot clock − host clock
    seed: int = 0


@dataclass
class TrackPoint:
    t: float  # host monotonic [s]
    x: float
    y: float
    v: float  # applied linear speed [m/s]
    shadow_v: float  # the bare firmware's
    link: bool


class TB3Twin:
    def __init__(self, cfg: TwinConfig, grid: OccupancyMap, port: int) -> None:
        self.cfg, self.grid, self.port = cfg, grid, port
        self.rng = np.random.default_rng(cfg.seed)
        self.pose = np.array(cfg.start, dtype=np.float64)
        self.odom = np.zeros(3)
        self.applied = (0.0, 0.0)  # the firmware's held command
        self.shadow_cmd = (0.0, 0.0)  # what the bare firmware would hold
        self.wd = CmdWatchdog(WatchdogConfig(cfg.watchdog_s)) if cfg.watchdog_s else None
        self.track: list[TrackPoint] = []
        self.received: list[tuple[float, float, float]] = []  # (t, v, w) at the watchdog's input
        self.direct_cmds = 0  # samples on cmd_vel itself (the stack should not bypass the watchdog)
        self._link = True
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ts = get_typestore(Stores.ROS2_JAZZY if cfg.distro == "jazzy" else Stores.ROS2_HUMBLE)

    # ------------------------------------------------------------------ bridge side
    def key(self, topic: str) -> str:
        return f"{self.cfg.namespace}/{topic}" if self.cfg.namespace else topic

    def __enter__(self) -> Self:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{self.port}"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("timestamping/enabled", "true")  # as the bridge: its AdvancedPublishers need it
        self.session = zenoh.open(conf)
        self.session.declare_subscriber(self.key("mesa/cmd_vel"), self._on_cmd)
        self.session.declare_subscriber(self.key("cmd_vel"), self._on_direct)
        cdr = zenoh.Encoding.APPLICATION_CDR
        self.pubs = {
            t: self.session.declare_publisher(self.key(t), encoding=cdr) for t in ("scan", "odom", "tf")
        }
        self.tf_static = zenoh.ext.declare_advanced_publisher(
            self.session, self.key("tf_static"), encoding=cdr, cache=zenoh.ext.CacheConfig(max_samples=1),
            publisher_detection=True,
        )  # fmt: skip
        self.tf_static.put(self._tf_static_cdr())
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)
        self.session.close()

    def link(self, up: bool) -> None:
        with self._lock:
            self._link = up

    def _on_direct(self, sample: zenoh.Sample) -> None:
        self.direct_cmds += 1

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        from geometry_msgs.msg import Twist, TwistStamped
        from rclpy.serialization import deserialize_message

        now = time.monotonic()
        with self._lock:
            if not self._link:
                return
            msg = deserialize_message(
                sample.payload.to_bytes(), TwistStamped if self.cfg.distro == "jazzy" else Twist
            )
            tw = msg.twist if self.cfg.distro == "jazzy" else msg
            v, w = float(tw.linear.x), float(tw.angular.z)
            self.received.append((now, v, w))
            self.shadow_cmd = (v, w)
            out = self.wd.command(v, w, now) if self.wd else (v, w)
            self.applied = firmware_command("burger", out)

    # ------------------------------------------------------------------ robot side
    def _stamp(self) -> int:
        return time.time_ns() + int(self.cfg.clock_offset_s * NS)

    def _run(self) -> None:
        dt, k, t_prev = 0.02, 0, time.monotonic()
        scan_every = 10 if self.cfg.lidar == "lds01" else 8  # 5 Hz LDS-01, ~6 Hz LDS-02
        while not self._stop.wait(max(0.0, t_prev + dt - time.monotonic())):
            now = time.monotonic()
            step, t_prev = now - t_prev, now
            with self._lock:
                if self.wd is not None and self.wd.tick(now) is not None:
                    self.applied = (0.0, 0.0)
                v, w = self.applied
                sv = firmware_command("burger", self.shadow_cmd)[0]
                self.pose = _integrate(self.pose, v, w, step)
                self.odom = _integrate(
                    self.odom, v * self.cfg.odom_v_scale, w + self.cfg.odom_w_bias_radps, step
                )
                link = self._link
                self.track.append(TrackPoint(now, float(self.pose[0]), float(self.pose[1]), v, sv, link))
            if link and k % 2 == 0:
                stamp = self._stamp()
                self.pubs["odom"].put(self._odom_cdr(stamp, v, w))
                self.pubs["tf"].put(self._tf_cdr(stamp))
            if link and k % scan_every == 0:
                self.pubs["scan"].put(self._scan_cdr(self._stamp()))
            k += 1

    def _scan_cdr(self, stamp_ns: int) -> bytes:
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import LaserScan

        x, y, yaw = self.pose
        ox, oy, _ = SCAN_IN_BASE_LINK_M
        sensor = np.array(
            [x + ox * math.cos(yaw) - oy * math.sin(yaw), y + ox * math.sin(yaw) + oy * math.cos(yaw), yaw]
        )
        m = LaserScan()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, NS)
        m.header.frame_id = "base_scan"
        if self.cfg.lidar == "lds01":  # hls_lfcd_lds_driver: 360 beams from 0, 0 = no return, 0.12-3.5 m
            inc = 2.0 * math.pi / 360.0
            n, a0, a1, rmin, rmax = 360, 0.0, 2.0 * math.pi - inc, 0.12, 3.5
            m.time_increment, m.scan_time = 0.0, 0.2
        else:  # ld08_driver: first/last point angle, increment = speed / 2300 deg, count = ceil(span / inc)
            speed_dps = 360.0 * 6.0 + self.rng.uniform(-40.0, 40.0)
            inc = math.radians(speed_dps / 2300.0)
            a0 = math.radians(self.rng.uniform(0.0, 0.9))
            a1 = a0 + math.radians(self.rng.uniform(358.3, 359.0))
            n = math.ceil((a1 - a0) / inc)
            rmin, rmax = 0.0, 100.0
            m.time_increment, m.scan_time = (360.0 / speed_dps) / ((a1 - a0) / inc), 360.0 / speed_dps
        m.angle_min, m.angle_max, m.angle_increment, m.range_min, m.range_max = a0, a1, inc, rmin, rmax
        r = raycast(self.grid, sensor, a0 + inc * np.arange(n), 3.5 if self.cfg.lidar == "lds01" else 8.0)
        fin = np.isfinite(r)
        r[fin] += self.rng.normal(0.0, 0.01, int(fin.sum()))
        r[~fin] = 0.0 if self.cfg.lidar == "lds01" else np.nan
        if self.cfg.lidar == "lds02":  # a few beams got no point in this revolution
            r[self.rng.random(n) < 0.03] = np.nan
        m.ranges = r.astype(np.float32).tolist()
        m.intensities = [100.0] * n
        return bytes(serialize_message(m))

    def _odom_cdr(self, stamp_ns: int, v: float, w: float) -> bytes:
        from nav_msgs.msg import Odometry
        from rclpy.serialization import serialize_message

        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, NS)
        m.header.frame_id, m.child_frame_id = "odom", "base_footprint"
        x, y, yaw = self.odom
        m.pose.pose.position.x, m.pose.pose.position.y = float(x), float(y)
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        m.twist.twist.linear.x, m.twist.twist.angular.z = v * self.cfg.odom_v_scale, w
        return bytes(serialize_message(m))

    def _transform(
        self, stamp_ns: int, parent: str, child: str, xyz: tuple[float, ...], yaw: float
    ) -> object:
        t = self._ts.types
        g = "geometry_msgs/msg/"
        sec, nsec = divmod(stamp_ns, NS)
        return t[g + "TransformStamped"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=parent),
            child_frame_id=child,
            transform=t[g + "Transform"](
                translation=t[g + "Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                rotation=t[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
            ),
        )  # fmt: skip

    def _tf_cdr(self, stamp_ns: int) -> bytes:
        x, y, yaw = self.odom
        tr = self._transform(stamp_ns, "odom", "base_footprint", (x, y, 0.0), float(yaw))
        msg = self._ts.types["tf2_msgs/msg/TFMessage"](transforms=[tr])
        return bytes(self._ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))

    def _tf_static_cdr(self) -> bytes:
        s = self._stamp()
        msg = self._ts.types["tf2_msgs/msg/TFMessage"](transforms=[
            self._transform(s, "base_footprint", "base_link", (0.0, 0.0, BASE_LINK_Z_M), 0.0),
            self._transform(s, "base_link", "base_scan", SCAN_IN_BASE_LINK_M, 0.0),
        ])  # fmt: skip
        return bytes(self._ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))

    # ------------------------------------------------------------------ measurements
    def snapshot(self) -> list[TrackPoint]:
        with self._lock:
            return list(self.track)

    def moving_time(self) -> float:
        """Seconds the robot has driven forward so far."""
        tr = self.snapshot()
        return sum(b.t - a.t for a, b in itertools.pairwise(tr) if a.v > 0.0)

    def blind_travel(self, t0: float) -> tuple[float, float]:
        """From ``t0`` (link cut, node killed): the path length [m] until the robot first stood still,
        and the time that took [s]."""
        tr = [p for p in self.snapshot() if p.t >= t0]
        dist = 0.0
        for a, b in itertools.pairwise(tr):
            if a.v == 0.0:
                return dist, a.t - t0
            dist += math.hypot(b.x - a.x, b.y - a.y)
        return dist, math.inf

    def shadow_blind_travel(self, t0: float, t1: float) -> float:
        """What the bare firmware (no watchdog) would have driven between ``t0`` and ``t1`` [m]."""
        tr = [p for p in self.snapshot() if t0 <= p.t <= t1]
        return sum(a.shadow_v * (b.t - a.t) for a, b in itertools.pairwise(tr))


def _integrate(pose: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    x, y, yaw = pose
    mid = yaw + 0.5 * w * dt
    return np.array(
        [x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), math.remainder(yaw + w * dt, 2 * math.pi)]
    )


__all__ = ["TB3Twin", "TrackPoint", "TwinConfig", "limits_for"]
