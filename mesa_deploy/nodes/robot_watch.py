"""What ``mesa-deploy robot`` tells its user while it runs, and the checks that stop a wrong set-up.

The launcher's hub session runs a :class:`RobotWatch` in robot mode. It prints, on the console:

* ``robot: connecting to tcp/…`` at once, then ``robot: router connected (zenoh id …)`` when the
  robot's zenoh router (zenoh-bridge-ros2dds or rmw_zenoh's zenohd) is linked, and every 5 s until
  then ``robot: no zenoh router answers at …``;
* ``robot: topics seen: …`` for every robot-side ROS publisher / subscriber announced by a liveliness
  token (zenoh-bridge-ros2dds: ``@/<zid>/@ros2_lv/MP|MS/<key>/<type>/<qos>``, ``/`` written ``§``,
  zenoh-plugin-ros2dds ``liveliness_mgt.rs``; rmw_zenoh: :func:`~mesa_deploy.bus.rmw_zenoh.parse_entity_token`);
* ``robot: waiting for the robot's scan on key '…' (no publisher seen)`` every 5 s until the first
  scan, then ``robot: first scan: N beams …``; ``robot: warning: no scan for 1.0 s`` when scans stop
  for :data:`SCAN_GAP_S`, and ``robot: scans back`` when they resume;
* ``robot: localised at x y yaw`` at the first pose estimate, and each change of the planner's,
  the policy's and the localisation's status message (``goal reached``, ``gave up: …``, …).

Checks. The robot's subscriber of the command topic announces its message type: if it is not the
type ``--ros-distro`` sends (Humble ``geometry_msgs/msg/Twist``, Jazzy ``TwistStamped``) the robot
would silently drop every command (the CDR bytes of one do not decode as the other), so the watch
sets :attr:`RobotWatch.fatal` with the fix, and the launcher stops with that message. The stack
refuses rather than follows the robot's type: ``--ros-distro`` also selects the other message
definitions, and a robot whose distro differs from the one its owner named is a set-up error
worth a clear stop. A robot ``scan`` / ``odom`` publisher of an unexpected type is a warning, and so is
a robot ``tf_static`` whose ``base_scan`` differs from the ``--robot`` description by more than 5 mm.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from ..bus import rmw_zenoh
from ..bus.messages import CmdVel, msgtype_of
from ..bus.topics import normalize_namespace
from ..robot_description import robot_description

SCAN_GAP_S = 1.0  # warn when no scan arrived for this long [s]
REPEAT_S = 5.0  # repeat a "waiting for …" line this often [s]
OFFSET_TOL_M = 0.005  # robot tf_static vs --robot description [m]
BRIDGE_SLASH = "§"  # zenoh-plugin-ros2dds liveliness_mgt.rs SLASH_REPLACEMSNT_CHAR


def parse_bridge_token(key: str) -> tuple[str, str, str] | None:
    """``@/<zid>/@ros2_lv/MS/<ke>/<type>/<qos>`` → ``("MS", ke, type)`` with ``§`` back to ``/``; None otherwise."""
    parts = key.split("/")
    if len(parts) < 6 or parts[0] != "@" or parts[2] != "@ros2_lv" or parts[3] not in ("MP", "MS"):
        return None
    return parts[3], parts[4].replace(BRIDGE_SLASH, "/"), parts[5].replace(BRIDGE_SLASH, "/")


def ros_type_of_dds(name: str) -> str:
    """``geometry_msgs::msg::dds_::Twist_`` → ``geometry_msgs/msg/Twist`` (a ROS name passes unchanged)."""
    if "::dds_::" in name and name.endswith("_"):
        pkg, rest = name.split("::msg::dds_::", 1) if "::msg::" in name else (name, "")
        return f"{pkg}/msg/{rest[:-1]}" if rest else name
    return name


def command_type_error(topic: str, robot_type: str, distro: str, our_type: str) -> str:
    """The message that stops the stack when the robot's command subscriber has another type ('' if none)."""
    if robot_type == our_type:
        return ""
    fix = (
        "jazzy" if robot_type.endswith("TwistStamped") else "humble" if robot_type.endswith("/Twist") else ""
    )
    hint = f"; start with --ros-distro {fix}" if fix and fix != distro else ""
    return (f"the robot's /{topic} subscriber takes {robot_type}, but --ros-distro {distro} sends {our_type}: "
            f"the robot would drop every command{hint}")  # fmt: skip


class RobotWatch:
    """Console progress and set-up checks for ``mesa-deploy robot`` (module doc); runs on the hub bus.

    zenoh callbacks only record; :meth:`poll` (the launcher's loop, every ~50 ms) prints and checks.
    """

    def __init__(self, bus: Any, *, endpoints: tuple[str, ...], cmd_topic: str = "cmd_vel", robot: str = "burger",
                 log: Callable[[str], None] = print, clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        self.bus = bus
        self.log = log
        self.clock = clock
        s = bus.settings
        self.rmw = s.rmw
        self.ns = normalize_namespace(s.namespace)
        self.distro = s.distro
        self.endpoints = endpoints
        self.cmd_topic = cmd_topic.strip("/")
        self.cmd_type = msgtype_of(CmdVel, bus.codec)
        self.description = robot_description(robot)
        self.fatal = ""
        self._lock = threading.Lock()
        self._t0 = clock()
        self._connected = False
        self._next_wait = self._t0
        self._seen: dict[tuple[str, str], str] = {}  # (kind, topic) → type
        self._new_seen: list[tuple[str, str, str]] = []
        self._first_scan: Any = None
        self._last_scan_t: float | None = None
        self._scan_gap = False
        self._pose: Any = None
        self._pose_logged = False
        self._status: dict[str, str] = {}
        self._tf_offset: tuple[float, float] | None = None
        self._tf_checked = False
        self._subs: list[Any] = []
        self.log(f"robot: connecting to {', '.join(endpoints) or '(no endpoint)'} ({self._scheme()})")

    def _scheme(self) -> str:
        return (f"rmw_zenoh, domain {self.bus.settings.domain_id}" if self.rmw == "zenoh"
                else "zenoh-bridge-ros2dds") + (f", namespace {self.ns}" if self.ns else "")  # fmt: skip

    # ------------------------------------------------------------------ wiring (hub bus)
    def start(self) -> RobotWatch:
        sess = self.bus.session
        pattern = f"@ros2_lv/{self.bus.settings.domain_id}/**" if self.rmw == "zenoh" else "@/*/@ros2_lv/**"
        self._subs.append(sess.liveliness().declare_subscriber(pattern, self._on_token, history=True))
        self.bus.subscribe("scan", self._on_scan)
        self.bus.subscribe("amcl_pose", self._on_pose)
        self.bus.subscribe("tf_static", self._on_tf_static)
        return self

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs.clear()

    # ------------------------------------------------------------------ zenoh threads: record only
    def _on_token(self, sample: Any) -> None:
        if str(getattr(sample, "kind", "PUT")).endswith("DELETE"):
            return
        key = str(sample.key_expr)
        if self.rmw == "zenoh":
            p = rmw_zenoh.parse_entity_token(key)
            if p is None or p["zid"] == str(self.bus.session.info.zid()) or p["node"].startswith("mesa_"):
                return  # not an entity, or the stack's own
            kind, topic, typ = p["kind"], p["topic"].strip("/"), ros_type_of_dds(p["type"])
            if self.ns:
                if not topic.startswith(self.ns + "/"):
                    return
                topic = topic[len(self.ns) + 1 :]
        else:
            parsed = parse_bridge_token(key)
            if parsed is None:
                return
            kind, ke, typ = parsed
            prefix = self.ns + "/" if self.ns else ""
            if prefix and not ke.startswith(prefix):
                return
            topic = ke[len(prefix) :]
        with self._lock:
            if (kind, topic) not in self._seen:
                self._seen[(kind, topic)] = typ
                self._new_seen.append((kind, topic, typ))

    def _on_scan(self, scan: Any) -> None:
        with self._lock:
            if self._first_scan is None:
                self._first_scan = scan
            self._last_scan_t = self.clock()

    def _on_pose(self, pose: Any) -> None:
        with self._lock:
            self._pose = pose

    def _on_tf_static(self, tf: Any) -> None:
        for t in tf.transforms:
            if t.child_frame_id.split("/")[-1] == "base_scan" and t.frame_id.split("/")[-1] == "base_link":
                with self._lock:
                    self._tf_offset = (float(t.translation_m.x), float(t.translation_m.y))

    def on_status(self, name: str, message: str) -> None:
        """A node's diagnostics status (the launcher forwards them): its changes are printed."""
        if name not in ("planner", "policy", "localization"):
            return
        with self._lock:
            if self._status.get(name) == message:
                return
            first = name not in self._status
            self._status[name] = message
        if not (first and message in ("running", "starting")):
            self.log(f"robot: {name}: {message}")

    # ------------------------------------------------------------------ launcher thread: print, check
    def poll(self) -> None:
        now = self.clock()
        info = self.bus.session.info
        routers = [str(z) for z in info.routers_zid()] + [str(z) for z in info.peers_zid()]
        if not self._connected and routers and self.endpoints:
            self._connected = True
            self.log(f"robot: router connected (zenoh id {routers[0]})")
        with self._lock:
            new, self._new_seen = self._new_seen, []
            first_scan, last_t, pose, tf_off = (
                self._first_scan,
                self._last_scan_t,
                self._pose,
                self._tf_offset,
            )
        if new:
            self.log("robot: topics seen: " + ", ".join(
                f"{t} ({'publisher' if k == 'MP' else 'subscriber'}, {typ})" for k, t, typ in new))  # fmt: skip
            for kind, topic, typ in new:
                self._check(kind, topic, typ)
        if first_scan is None and now >= self._next_wait:
            self._next_wait = now + REPEAT_S
            if not self._connected and self.endpoints and now - self._t0 >= REPEAT_S:
                self.log(f"robot: no zenoh router answers at {', '.join(self.endpoints)} yet "
                         f"(is the bridge / zenohd running and reachable?)")  # fmt: skip
            if now - self._t0 >= REPEAT_S:
                pub = self._seen.get(("MP", "scan"))
                seen = f"publisher seen, {pub}, but no data" if pub else "no publisher seen"
                self.log(f"robot: waiting for the robot's scan on key {self.bus.key('scan')!r} ({seen})")
        if first_scan is not None and not getattr(self, "_first_logged", False):
            self._first_logged = True
            n = len(first_scan.ranges_m)
            self.log(f"robot: first scan: {n} beams, angle {first_scan.angle_min_rad:.3f}..{first_scan.angle_max_rad:.3f}"
                     f" rad, range {first_scan.range_min_m:.2f}-{first_scan.range_max_m:.2f} m, frame '{first_scan.frame_id}'")  # fmt: skip
        if last_t is not None:
            gap = now - last_t
            if gap >= SCAN_GAP_S and not self._scan_gap:
                self._scan_gap = True
                self.log(
                    f"robot: warning: no scan for {SCAN_GAP_S:.1f} s (the robot is stopped by the safety filter)"
                )
            elif gap < SCAN_GAP_S and self._scan_gap:
                self._scan_gap = False
                self.log("robot: scans back")
        if pose is not None and not self._pose_logged:
            self._pose_logged = True
            q = pose.pose
            self.log(f"robot: localised at x={q.position_m.x:.2f} y={q.position_m.y:.2f} "
                     f"yaw={math.degrees(q.yaw_rad):.0f} deg")  # fmt: skip
        if tf_off is not None and not self._tf_checked:
            self._tf_checked = True
            ours = self.description.scan_in_base_link
            if math.hypot(tf_off[0] - ours[0], tf_off[1] - ours[1]) > OFFSET_TOL_M:
                self.log(f"robot: warning: the robot's tf_static puts base_scan at x={tf_off[0]:.3f} y={tf_off[1]:.3f} m "
                         f"in base_link, --robot {self.description.name} assumes x={ours[0]:.3f} y={ours[1]:.3f} m")  # fmt: skip

    def _check(self, kind: str, topic: str, typ: str) -> None:
        if kind == "MS" and topic == self.cmd_topic:
            err = command_type_error(topic, typ, self.distro, self.cmd_type)
            if err and not self.fatal:
                self.fatal = err
        expected = {"scan": "sensor_msgs/msg/LaserScan", "odom": "nav_msgs/msg/Odometry"}.get(topic)
        if kind == "MP" and expected and typ != expected:
            self.log(f"robot: warning: the robot's /{topic} is {typ}, the stack reads {expected}")


def cmd_topic_of(extra_policy_args: list[str]) -> str:
    """The ``--cmd-topic`` value among the policy node's extra flags (default ``cmd_vel``)."""
    if "--cmd-topic" in extra_policy_args:
        i = extra_policy_args.index("--cmd-topic")
        if i + 1 < len(extra_policy_args):
            return extra_policy_args[i + 1]
    return "cmd_vel"
