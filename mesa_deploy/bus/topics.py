"""The deployment topic table (DESIGN §7) as data, and the ROS topic ↔ zenoh key mapping.

Key = ROS 2 topic name without the leading ``/`` — the mapping zenoh-bridge-ros2dds uses — with an
optional namespace prefix: topic ``/scan`` in namespace ``robot1`` is key ``robot1/scan``, which a
bridge with no namespace of its own exposes for the ROS topic ``/robot1/scan``.

QoS intent is recorded as ROS terms (reliability, durability, depth) so it can be written into
MCAP channel metadata and mapped onto zenoh options by :mod:`mesa_deploy.bus.node_io`:
best-effort topics drop samples under congestion, reliable ones block, and transient-local
("latched") topics are also served by a queryable so late joiners can ``get`` them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from ..errors import ConfigError
from .codec import Distro, get_codec, parse_distro
from .messages import CmdVel, msgtype_of, record_class


@dataclass(frozen=True)
class Qos:
    """ROS 2 QoS intent of a topic."""

    reliability: Literal["reliable", "best_effort"] = "reliable"
    durability: Literal["volatile", "transient_local"] = "volatile"
    depth: int = 10
    express: bool = False  # send at once, no batching (small, latency-critical commands)

    @property
    def latched(self) -> bool:
        return self.durability == "transient_local"


SENSOR = Qos("best_effort", "volatile", 5)
RELIABLE = Qos("reliable", "volatile", 10)
LATCHED = Qos("reliable", "transient_local", 1)
COMMAND = Qos("reliable", "volatile", 1, express=True)


@dataclass(frozen=True)
class Topic:
    """One row of the topic table. ``name`` has no leading slash (e.g. ``"scan"``)."""

    name: str
    msgtype: str
    qos: Qos
    publisher: str  # node that publishes it (documentation; "*" for every node)

    @property
    def ros_name(self) -> str:
        return "/" + self.name

    @property
    def record(self) -> type:
        """The :mod:`mesa_deploy.bus.messages` record class for this topic's type."""
        return record_class(self.msgtype)


# name, humble msgtype, qos, publisher. cmd_vel's type is distro dependent (see topic_table).
_ROWS: tuple[tuple[str, str, Qos, str], ...] = (
    ("cmd_vel", CmdVel.MSGTYPE, COMMAND, "policy"),
    ("scan", "sensor_msgs/msg/LaserScan", SENSOR, "sim"),
    ("odom", "nav_msgs/msg/Odometry", RELIABLE, "sim"),
    ("tf", "tf2_msgs/msg/TFMessage", RELIABLE, "sim"),
    ("tf_static", "tf2_msgs/msg/TFMessage", LATCHED, "sim"),
    ("clock", "rosgraph_msgs/msg/Clock", SENSOR, "sim"),
    ("ground_truth/pose", "nav_msgs/msg/Odometry", RELIABLE, "sim"),
    ("ground_truth/humans", "mesa_msgs/msg/TrackedHumans", RELIABLE, "sim"),
    ("map", "nav_msgs/msg/OccupancyGrid", LATCHED, "map"),
    ("initialpose", "geometry_msgs/msg/PoseWithCovarianceStamped", RELIABLE, "user"),
    ("amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", RELIABLE, "localization"),
    ("particle_cloud", "geometry_msgs/msg/PoseArray", SENSOR, "localization"),
    ("humans", "mesa_msgs/msg/TrackedHumans", RELIABLE, "detector"),
    ("humans/markers", "visualization_msgs/msg/MarkerArray", RELIABLE, "detector"),
    ("goal_pose", "geometry_msgs/msg/PoseStamped", RELIABLE, "user"),
    ("plan", "nav_msgs/msg/Path", RELIABLE, "planner"),
    ("subgoal", "geometry_msgs/msg/PointStamped", RELIABLE, "planner"),
    ("diagnostics", "diagnostic_msgs/msg/DiagnosticArray", RELIABLE, "*"),
)


def topic_table(distro: str | Distro = Distro.HUMBLE) -> dict[str, Topic]:
    """All topics of the stack by name, with cmd_vel's type for ``distro``."""
    d = parse_distro(distro)
    table = {}
    for name, msgtype, qos, pub in _ROWS:
        if name == "cmd_vel":
            msgtype = msgtype_of(CmdVel, get_codec(d))
        table[name] = Topic(name, msgtype, qos, pub)
    return table


def get_topic(name: str, distro: str | Distro = Distro.HUMBLE) -> Topic:
    """The row for ``name`` (a leading ``/`` is ignored); ConfigError naming the known topics otherwise."""
    table = topic_table(distro)
    try:
        return table[name.lstrip("/")]
    except KeyError:
        raise ConfigError(f"unknown topic {name!r}; known: {sorted(table)}") from None


_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def normalize_namespace(namespace: str) -> str:
    """``"/robot1/"`` → ``"robot1"``; ``""`` or ``"/"`` → ``""``.

    Raises:
        ConfigError: not a valid ROS namespace (letters, digits, ``_`` and ``/`` separators).
    """
    ns = (namespace or "").strip("/")
    if ns and not _NAME_RE.match(ns):
        raise ConfigError(f"namespace {namespace!r} is not a valid ROS namespace (e.g. 'robot1')")
    return ns


def key_for(topic: Topic | str, namespace: str = "") -> str:
    """Zenoh key for a topic: ``"scan"`` → ``"scan"``, in namespace ``robot1`` → ``"robot1/scan"``."""
    name = (topic.name if isinstance(topic, Topic) else topic).strip("/")
    if not _NAME_RE.match(name):
        raise ConfigError(f"topic name {name!r} is not a valid ROS topic name")
    ns = normalize_namespace(namespace)
    return f"{ns}/{name}" if ns else name


# rmw_zenoh data key <domain>/<topic>/<pkg>::msg::dds_::<Name>_/<type hash> (mesa_deploy.bus.rmw_zenoh)
_RMW_KEY_RE = re.compile(r"^\d+/(?P<topic>.+)/[A-Za-z0-9_]+::msg::dds_::[A-Za-z0-9_]+_/[^/]+$")


def topic_for_key(key: str, namespace: str = "") -> str | None:
    """Inverse of :func:`key_for`: ``"robot1/scan"`` in ``robot1`` → ``"/scan"``; None if outside it.

    An rmw_zenoh key (``0/robot1/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_…``) maps the same way,
    so a recorder reads both key schemes."""
    m = _RMW_KEY_RE.match(key)
    if m:
        key = m.group("topic")
    ns = normalize_namespace(namespace)
    if ns:
        if not key.startswith(ns + "/"):
            return None
        key = key[len(ns) + 1 :]
    return "/" + key
