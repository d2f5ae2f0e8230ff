"""Bus records for tracked humans, RViz markers and diagnostics (see :mod:`mesa_deploy.bus.messages`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from . import fastcdr
from .codec import Codec, Distro
from .geometry import (
    Pose,
    Vec3,
    as_array,
    header,
    pose_from_ros,
    pose_to_ros,
    stamp_from_ros,
    vec3_from_ros,
    vec3_to_ros,
)


@dataclass(frozen=True, eq=False)
class TrackedHumans:
    """mesa_msgs/msg/TrackedHumans (docs/msg/TrackedHumans.msg), on ``humans`` and ``ground_truth/humans``.

    Arrays over N humans: ``ids`` uint32 ``(N,)``, ``positions_m`` ``(N, 2)``, ``velocities_mps``
    ``(N, 2)``, ``radii_m`` ``(N,)`` — the per-human part of the paper's joint state (eq. 1), in
    ``frame_id`` (normally ``map``). The ROS message is 3D; z is sent as 0 and ignored on decode.
    """

    MSGTYPE: ClassVar[str] = "mesa_msgs/msg/TrackedHumans"
    stamp_ns: int = 0
    frame_id: str = "map"
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    positions_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    velocities_mps: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    radii_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return int(np.asarray(self.ids).shape[0])

    def to_ros(self, codec: Codec) -> Any:
        ids = as_array(self.ids, np.uint32, (-1,), "TrackedHumans.ids")
        n = ids.shape[0]
        pos = as_array(self.positions_m, np.float64, (n, 2), "TrackedHumans.positions_m")
        vel = as_array(self.velocities_mps, np.float64, (n, 2), "TrackedHumans.velocities_mps")
        rad = as_array(self.radii_m, np.float64, (n,), "TrackedHumans.radii_m")
        t = codec.typestore.types
        human, point, vec = (
            t["mesa_msgs/msg/TrackedHuman"],
            t["geometry_msgs/msg/Point"],
            t["geometry_msgs/msg/Vector3"],
        )
        humans = [
            human(id=i, position=point(x=p[0], y=p[1], z=0.0), velocity=vec(x=v[0], y=v[1], z=0.0), radius=r)
            for i, p, v, r in zip(ids.tolist(), pos.tolist(), vel.tolist(), rad.tolist())
        ]
        return t[self.MSGTYPE](header=header(codec, self.stamp_ns, self.frame_id), humans=humans)

    @classmethod
    def from_ros(cls, msg: Any) -> TrackedHumans:
        hs = msg.humans
        return cls(
            stamp_from_ros(msg.header.stamp), msg.header.frame_id,
            np.array([h.id for h in hs], np.uint32),
            np.array([(h.position.x, h.position.y) for h in hs], np.float64).reshape(len(hs), 2),
            np.array([(h.velocity.x, h.velocity.y) for h in hs], np.float64).reshape(len(hs), 2),
            np.array([h.radius for h in hs], np.float64),
        )  # fmt: skip


@dataclass(frozen=True)
class Marker:
    """The subset of visualization_msgs/msg/Marker the stack draws (discs, arrows, text).

    ``type``/``action`` use the ROS constants (CYLINDER = 3, ARROW = 0, TEXT_VIEW_FACING = 9; ADD = 0,
    DELETE = 2, DELETEALL = 3); ``color_rgba`` in [0, 1]. Points, meshes and textures are not carried.
    """

    CYLINDER: ClassVar[int] = 3
    ARROW: ClassVar[int] = 0
    TEXT_VIEW_FACING: ClassVar[int] = 9
    ADD: ClassVar[int] = 0
    DELETEALL: ClassVar[int] = 3

    ns: str = ""
    id: int = 0
    type: int = 3
    action: int = 0
    pose: Pose = field(default_factory=Pose)
    scale_m: Vec3 = field(default_factory=lambda: Vec3(1.0, 1.0, 1.0))
    color_rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    lifetime_ns: int = 0
    text: str = ""


@dataclass(frozen=True)
class MarkerArray:
    """visualization_msgs/msg/MarkerArray (humans/markers). Every marker is sent with the array's
    ``stamp_ns``/``frame_id``; on decode they are taken from the first marker (0/"" when empty)."""

    MSGTYPE: ClassVar[str] = "visualization_msgs/msg/MarkerArray"
    stamp_ns: int = 0
    frame_id: str = "map"
    markers: tuple[Marker, ...] = ()

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        out = []
        for m in self.markers:
            r, g, b, a = (float(c) for c in m.color_rgba)
            life = header(codec, m.lifetime_ns, "").stamp
            out.append(
                codec.new(
                    "visualization_msgs/msg/Marker", header=header(codec, self.stamp_ns, self.frame_id),
                    ns=m.ns, id=int(m.id), type=int(m.type), action=int(m.action), pose=pose_to_ros(codec, m.pose),
                    scale=vec3_to_ros(codec, m.scale_m), color=t["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a),
                    lifetime=t["builtin_interfaces/msg/Duration"](sec=life.sec, nanosec=life.nanosec), text=m.text,
                )
            )  # fmt: skip
        return t[self.MSGTYPE](markers=out)

    @classmethod
    def from_ros(cls, msg: Any) -> MarkerArray:
        ms = msg.markers
        stamp, frame = (stamp_from_ros(ms[0].header.stamp), ms[0].header.frame_id) if ms else (0, "")
        return cls(stamp, frame, tuple(
            Marker(
                m.ns, int(m.id), int(m.type), int(m.action), pose_from_ros(m.pose), vec3_from_ros(m.scale),
                (float(m.color.r), float(m.color.g), float(m.color.b), float(m.color.a)),
                stamp_from_ros(m.lifetime), m.text,
            )
            for m in ms
        ))  # fmt: skip

    # Struct-packed CDR with the same bytes as to_ros + rosbags (fastcdr.py): ~20x faster to encode,
    # ~4x to decode (building the records is most of what is left). None means "not decided here"
    # (a value struct cannot pack as given; a payload with points, meshes or textures from another
    # node): encode()/decode() then take the rosbags path.
    def to_cdr(self, distro: Distro) -> bytes | None:
        return fastcdr.encode_marker_array(self.stamp_ns, self.frame_id, self.markers, distro)

    @classmethod
    def from_cdr(cls, payload: bytes, distro: Distro) -> MarkerArray | None:
        got = fastcdr.decode_marker_array(payload, distro)
        if got is None:
            return None
        stamp_ns, frame_id, fields = got
        return cls(stamp_ns, frame_id, tuple([Marker(*f) for f in fields]))


@dataclass(frozen=True)
class DiagnosticStatus:
    """diagnostic_msgs/msg/DiagnosticStatus: one component's health. ``level``: 0 OK, 1 WARN, 2 ERROR, 3 STALE."""

    OK: ClassVar[int] = 0
    WARN: ClassVar[int] = 1
    ERROR: ClassVar[int] = 2
    STALE: ClassVar[int] = 3

    level: int = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class DiagnosticArray:
    """diagnostic_msgs/msg/DiagnosticArray on ``diagnostics`` (node health)."""

    MSGTYPE: ClassVar[str] = "diagnostic_msgs/msg/DiagnosticArray"
    stamp_ns: int = 0
    statuses: tuple[DiagnosticStatus, ...] = ()

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        kv, st = t["diagnostic_msgs/msg/KeyValue"], t["diagnostic_msgs/msg/DiagnosticStatus"]
        status = [
            st(level=int(s.level), name=s.name, message=s.message, hardware_id=s.hardware_id,
               values=[kv(key=k, value=v) for k, v in s.values])
            for s in self.statuses
        ]  # fmt: skip
        return t[self.MSGTYPE](header=header(codec, self.stamp_ns, ""), status=status)

    @classmethod
    def from_ros(cls, msg: Any) -> DiagnosticArray:
        return cls(stamp_from_ros(msg.header.stamp), tuple(
            DiagnosticStatus(int(s.level), s.name, s.message, s.hardware_id, tuple((v.key, v.value) for v in s.values))
            for s in msg.status
        ))  # fmt: skip
