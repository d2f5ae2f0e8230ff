"""Plain message records for the bus: one frozen dataclass per ROS 2 message type the stack uses.

Nodes build and read these records; only :mod:`mesa_deploy.bus` touches rosbags objects. Each
record class has ``MSGTYPE`` (its ROS 2 type), ``to_ros(codec)`` and ``from_ros(msg)``; the one
encode/decode pair for every type is :func:`encode` / :func:`decode`::

    payload = encode(LaserScan(stamp_ns=..., ranges_m=ranges, ...))   # CDR bytes, Humble
    scan = decode(LaserScan, payload)                                 # raises CodecError

A record may also have ``to_cdr(distro)`` / ``from_cdr(payload, distro)``: a fast serialiser with
byte-identical output (:mod:`mesa_deploy.bus.fastcdr`) that encode/decode use first; where one
returns None the rosbags path decides.

Conventions: times are integer nanoseconds (``stamp_ns``: ROS ``builtin_interfaces/Time`` as
``sec * 1e9 + nanosec``); lengths in metres, angles in radians, speeds in m/s and rad/s; a pose is
position + unit quaternion (x, y, z, w); pose lists are ``(N, 7)`` float64 arrays
``[x, y, z, qx, qy, qz, qw]``. Where a record is narrower than its ROS type, the loss is named in
the class docstring (e.g. :class:`CmdVel` keeps only ``linear.x`` and ``angular.z``).

cmd_vel is ``geometry_msgs/msg/Twist`` on Humble and ``geometry_msgs/msg/TwistStamped`` on Jazzy
(TurtleBot3's Jazzy bring-up expects the stamped form); :class:`CmdVel` and :func:`encode_cmd_vel`
hide the difference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

import numpy as np

from ..errors import CodecError
from . import fastcdr
from .codec import Codec, Distro, get_codec
from .geometry import (
    Pose,
    Quat,
    Vec3,
    as_array,
    header,
    pose_from_ros,
    pose_to_ros,
    poses_from_ros,
    poses_to_ros,
    stamp_from_ros,
    vec3_from_ros,
    vec3_to_ros,
)  # fmt: skip
from .messages_misc import DiagnosticArray, DiagnosticStatus, Marker, MarkerArray, TrackedHumans

R = TypeVar("R")


@dataclass(frozen=True)
class Clock:
    """rosgraph_msgs/msg/Clock: the simulation time."""

    MSGTYPE: ClassVar[str] = "rosgraph_msgs/msg/Clock"
    stamp_ns: int = 0

    def to_ros(self, codec: Codec) -> Any:
        return codec.msg_class(self.MSGTYPE)(clock=header(codec, self.stamp_ns, "").stamp)

    @classmethod
    def from_ros(cls, msg: Any) -> Clock:
        return cls(stamp_from_ros(msg.clock))


@dataclass(frozen=True, eq=False)
class LaserScan:
    """sensor_msgs/msg/LaserScan. ``ranges_m``/``intensities``: float32 ``(n_beams,)``; inf = no return."""

    MSGTYPE: ClassVar[str] = "sensor_msgs/msg/LaserScan"
    stamp_ns: int = 0
    frame_id: str = "base_scan"
    angle_min_rad: float = 0.0
    angle_max_rad: float = 0.0
    angle_increment_rad: float = 0.0
    time_increment_s: float = 0.0
    scan_time_s: float = 0.0
    range_min_m: float = 0.0
    range_max_m: float = 0.0
    ranges_m: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    intensities: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))

    def to_ros(self, codec: Codec) -> Any:
        return codec.msg_class(self.MSGTYPE)(
            header=header(codec, self.stamp_ns, self.frame_id),
            angle_min=self.angle_min_rad, angle_max=self.angle_max_rad,
            angle_increment=self.angle_increment_rad, time_increment=self.time_increment_s,
            scan_time=self.scan_time_s, range_min=self.range_min_m, range_max=self.range_max_m,
            ranges=as_array(self.ranges_m, np.float32, (-1,), "LaserScan.ranges_m"),
            intensities=as_array(self.intensities, np.float32, (-1,), "LaserScan.intensities"),
        )  # fmt: skip

    @classmethod
    def from_ros(cls, msg: Any) -> LaserScan:
        return cls(
            stamp_from_ros(msg.header.stamp), msg.header.frame_id, msg.angle_min, msg.angle_max,
            msg.angle_increment, msg.time_increment, msg.scan_time, msg.range_min, msg.range_max,
            np.asarray(msg.ranges, np.float32), np.asarray(msg.intensities, np.float32),
        )  # fmt: skip


def _cov(values: Any, name: str) -> np.ndarray:
    return as_array(values, np.float64, (36,), name)


@dataclass(frozen=True, eq=False)
class Odometry:
    """nav_msgs/msg/Odometry: pose in ``frame_id`` (odom), twist in ``child_frame_id`` (base_footprint)."""

    MSGTYPE: ClassVar[str] = "nav_msgs/msg/Odometry"
    stamp_ns: int = 0
    frame_id: str = "odom"
    child_frame_id: str = "base_footprint"
    pose: Pose = field(default_factory=Pose)
    linear_mps: Vec3 = field(default_factory=Vec3)
    angular_radps: Vec3 = field(default_factory=Vec3)
    pose_covariance: np.ndarray = field(default_factory=lambda: np.zeros(36))
    twist_covariance: np.ndarray = field(default_factory=lambda: np.zeros(36))

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        return t[self.MSGTYPE](
            header=header(codec, self.stamp_ns, self.frame_id),
            child_frame_id=self.child_frame_id,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose_to_ros(codec, self.pose),
                covariance=_cov(self.pose_covariance, "Odometry.pose_covariance"),
            ),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](
                    linear=vec3_to_ros(codec, self.linear_mps), angular=vec3_to_ros(codec, self.angular_radps)
                ),
                covariance=_cov(self.twist_covariance, "Odometry.twist_covariance"),
            ),
        )

    @classmethod
    def from_ros(cls, msg: Any) -> Odometry:
        return cls(
            stamp_from_ros(msg.header.stamp), msg.header.frame_id, msg.child_frame_id,
            pose_from_ros(msg.pose.pose), vec3_from_ros(msg.twist.twist.linear),
            vec3_from_ros(msg.twist.twist.angular), np.asarray(msg.pose.covariance, np.float64),
            np.asarray(msg.twist.covariance, np.float64),
        )  # fmt: skip


@dataclass(frozen=True)
class TransformStamped:
    """geometry_msgs/msg/TransformStamped: pose of ``child_frame_id`` expressed in ``frame_id``."""

    stamp_ns: int = 0
    frame_id: str = "odom"
    child_frame_id: str = "base_footprint"
    translation_m: Vec3 = field(default_factory=Vec3)
    rotation: Quat = field(default_factory=Quat)


@dataclass(frozen=True)
class TFMessage:
    """tf2_msgs/msg/TFMessage: a batch of transforms."""

    MSGTYPE: ClassVar[str] = "tf2_msgs/msg/TFMessage"
    transforms: tuple[TransformStamped, ...] = ()

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        out = []
        for tr in self.transforms:
            q = tr.rotation
            out.append(
                t["geometry_msgs/msg/TransformStamped"](
                    header=header(codec, tr.stamp_ns, tr.frame_id), child_frame_id=tr.child_frame_id,
                    transform=t["geometry_msgs/msg/Transform"](
                        translation=vec3_to_ros(codec, tr.translation_m),
                        rotation=t["geometry_msgs/msg/Quaternion"](x=q.x, y=q.y, z=q.z, w=q.w),
                    ),
                )
            )  # fmt: skip
        return t[self.MSGTYPE](transforms=out)

    @classmethod
    def from_ros(cls, msg: Any) -> TFMessage:
        return cls(tuple(
            TransformStamped(
                stamp_from_ros(m.header.stamp), m.header.frame_id, m.child_frame_id,
                vec3_from_ros(m.transform.translation),
                Quat(m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z, m.transform.rotation.w),
            )
            for m in msg.transforms
        ))  # fmt: skip


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """nav_msgs/msg/OccupancyGrid. ``data``: int8 ``(height, width)``, row 0 at ``origin`` (ROS order);
    values -1 unknown, 0 free … 100 occupied."""

    MSGTYPE: ClassVar[str] = "nav_msgs/msg/OccupancyGrid"
    stamp_ns: int = 0
    frame_id: str = "map"
    resolution_m: float = 0.05
    origin: Pose = field(default_factory=Pose)
    data: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int8))
    map_load_time_ns: int = 0

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        grid = as_array(self.data, np.int8, (-1, -1), "OccupancyGrid.data")
        info = t["nav_msgs/msg/MapMetaData"](
            map_load_time=header(codec, self.map_load_time_ns, "").stamp, resolution=self.resolution_m,
            width=grid.shape[1], height=grid.shape[0], origin=pose_to_ros(codec, self.origin),
        )  # fmt: skip
        return t[self.MSGTYPE](
            header=header(codec, self.stamp_ns, self.frame_id), info=info, data=grid.ravel()
        )

    @classmethod
    def from_ros(cls, msg: Any) -> OccupancyGrid:
        w, h = int(msg.info.width), int(msg.info.height)
        flat = np.asarray(msg.data, np.int8)
        if flat.size != w * h:
            raise CodecError(
                f"OccupancyGrid: data has {flat.size} cells but width*height = {w}*{h} = {w * h}"
            )
        return cls(
            stamp_from_ros(msg.header.stamp), msg.header.frame_id, float(msg.info.resolution),
            pose_from_ros(msg.info.origin), flat.reshape(h, w), stamp_from_ros(msg.info.map_load_time),
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class PoseWithCovarianceStamped:
    """geometry_msgs/msg/PoseWithCovarianceStamped (amcl_pose, initialpose). Covariance row-major 6×6
    over (x, y, z, roll, pitch, yaw)."""

    MSGTYPE: ClassVar[str] = "geometry_msgs/msg/PoseWithCovarianceStamped"
    stamp_ns: int = 0
    frame_id: str = "map"
    pose: Pose = field(default_factory=Pose)
    covariance: np.ndarray = field(default_factory=lambda: np.zeros(36))

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        pwc = t["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose_to_ros(codec, self.pose),
            covariance=_cov(self.covariance, "PoseWithCovarianceStamped.covariance"),
        )
        return t[self.MSGTYPE](header=header(codec, self.stamp_ns, self.frame_id), pose=pwc)

    @classmethod
    def from_ros(cls, msg: Any) -> PoseWithCovarianceStamped:
        return cls(
            stamp_from_ros(msg.header.stamp), msg.header.frame_id, pose_from_ros(msg.pose.pose),
            np.asarray(msg.pose.covariance, np.float64),
        )  # fmt: skip


@dataclass(frozen=True)
class PoseStamped:
    """geometry_msgs/msg/PoseStamped (goal_pose)."""

    MSGTYPE: ClassVar[str] = "geometry_msgs/msg/PoseStamped"
    stamp_ns: int = 0
    frame_id: str = "map"
    pose: Pose = field(default_factory=Pose)

    def to_ros(self, codec: Codec) -> Any:
        return codec.msg_class(self.MSGTYPE)(
            header=header(codec, self.stamp_ns, self.frame_id), pose=pose_to_ros(codec, self.pose)
        )

    @classmethod
    def from_ros(cls, msg: Any) -> PoseStamped:
        return cls(stamp_from_ros(msg.header.stamp), msg.header.frame_id, pose_from_ros(msg.pose))


@dataclass(frozen=True, eq=False)
class PoseArray:
    """geometry_msgs/msg/PoseArray (particle_cloud). ``poses``: ``(N, 7)`` ``[x, y, z, qx, qy, qz, qw]``."""

    MSGTYPE: ClassVar[str] = "geometry_msgs/msg/PoseArray"
    stamp_ns: int = 0
    frame_id: str = "map"
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))

    def to_ros(self, codec: Codec) -> Any:
        return codec.msg_class(self.MSGTYPE)(
            header=header(codec, self.stamp_ns, self.frame_id),
            poses=poses_to_ros(codec, self.poses, "PoseArray.poses"),
        )

    @classmethod
    def from_ros(cls, msg: Any) -> PoseArray:
        return cls(stamp_from_ros(msg.header.stamp), msg.header.frame_id, poses_from_ros(msg.poses))

    # Vectorised CDR (same bytes as rosbags, ~100x faster for particle clouds): see fastcdr.py.
    # PoseArray is the same on every distro, so ``distro`` is unused.
    def to_cdr(self, distro: Distro) -> bytes:
        return fastcdr.encode_pose_array(self.stamp_ns, self.frame_id, self.poses)

    @classmethod
    def from_cdr(cls, payload: bytes, distro: Distro) -> PoseArray:
        return cls(*fastcdr.decode_pose_array(payload))


@dataclass(frozen=True, eq=False)
class Path:
    """nav_msgs/msg/Path (plan). ``poses``: ``(N, 7)``; every pose is sent with the path's header, and
    per-pose headers are dropped on decode."""

    MSGTYPE: ClassVar[str] = "nav_msgs/msg/Path"
    stamp_ns: int = 0
    frame_id: str = "map"
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        hdr = header(codec, self.stamp_ns, self.frame_id)
        stamped = [
            t["geometry_msgs/msg/PoseStamped"](header=hdr, pose=p)
            for p in poses_to_ros(codec, self.poses, "Path.poses")
        ]
        return t[self.MSGTYPE](header=hdr, poses=stamped)

    @classmethod
    def from_ros(cls, msg: Any) -> Path:
        return cls(
            stamp_from_ros(msg.header.stamp), msg.header.frame_id, poses_from_ros([p.pose for p in msg.poses])
        )


@dataclass(frozen=True)
class PointStamped:
    """geometry_msgs/msg/PointStamped (subgoal)."""

    MSGTYPE: ClassVar[str] = "geometry_msgs/msg/PointStamped"
    stamp_ns: int = 0
    frame_id: str = "map"
    point_m: Vec3 = field(default_factory=Vec3)

    def to_ros(self, codec: Codec) -> Any:
        p = self.point_m
        return codec.msg_class(self.MSGTYPE)(
            header=header(codec, self.stamp_ns, self.frame_id),
            point=codec.msg_class("geometry_msgs/msg/Point")(x=p.x, y=p.y, z=p.z),
        )

    @classmethod
    def from_ros(cls, msg: Any) -> PointStamped:
        return cls(stamp_from_ros(msg.header.stamp), msg.header.frame_id, vec3_from_ros(msg.point))


@dataclass(frozen=True)
class CmdVel:
    """Velocity command on ``cmd_vel``: Twist (Humble) or TwistStamped (Jazzy).

    Only ``linear.x`` (``v_mps``) and ``angular.z`` (``w_radps``) are kept: the TurtleBot3 is a
    differential drive. ``stamp_ns``/``frame_id`` are sent only on Jazzy and read as 0/"" from a Twist.
    """

    MSGTYPE: ClassVar[str] = "geometry_msgs/msg/Twist"  # Humble; see msgtype_for()
    v_mps: float = 0.0
    w_radps: float = 0.0
    stamp_ns: int = 0
    frame_id: str = "base_footprint"

    @staticmethod
    def msgtype_for(distro: Distro) -> str:
        return "geometry_msgs/msg/TwistStamped" if distro is Distro.JAZZY else "geometry_msgs/msg/Twist"

    def to_ros(self, codec: Codec) -> Any:
        t = codec.typestore.types
        twist = t["geometry_msgs/msg/Twist"](
            linear=vec3_to_ros(codec, Vec3(self.v_mps, 0.0, 0.0)),
            angular=vec3_to_ros(codec, Vec3(0.0, 0.0, self.w_radps)),
        )
        if codec.distro is Distro.JAZZY:
            return t["geometry_msgs/msg/TwistStamped"](
                header=header(codec, self.stamp_ns, self.frame_id), twist=twist
            )
        return twist

    @classmethod
    def from_ros(cls, msg: Any) -> CmdVel:
        if hasattr(msg, "header"):  # TwistStamped
            return cls(
                msg.twist.linear.x, msg.twist.angular.z, stamp_from_ros(msg.header.stamp), msg.header.frame_id
            )
        return cls(msg.linear.x, msg.angular.z, 0, "")


def encode_cmd_vel(
    v_mps: float, w_radps: float, stamp_ns: int, distro: str | Distro = Distro.HUMBLE
) -> bytes:
    """cmd_vel payload for ``distro`` (Twist on Humble, TwistStamped on Jazzy), frame base_footprint."""
    return encode(CmdVel(v_mps, w_radps, stamp_ns), get_codec(distro))


def decode_cmd_vel(payload: bytes, distro: str | Distro = Distro.HUMBLE) -> CmdVel:
    """Inverse of :func:`encode_cmd_vel`; raises CodecError."""
    return decode(CmdVel, payload, get_codec(distro))


def msgtype_of(cls: type, codec: Codec) -> str:
    """ROS 2 type of record class ``cls`` under ``codec``'s distro."""
    return cls.msgtype_for(codec.distro) if cls is CmdVel else cls.MSGTYPE  # type: ignore[attr-defined]


def encode(record: Any, codec: Codec | None = None) -> bytes:
    """Plain record → CDR payload (with header). Raises CodecError (bad shape, value out of range)."""
    codec = codec or get_codec()
    if hasattr(record, "to_cdr"):  # a fast serialiser with identical output; None: not decided there
        payload = record.to_cdr(codec.distro)
        if payload is not None:
            return payload  # type: ignore[no-any-return]
    try:
        msg = record.to_ros(codec)
    except CodecError:
        raise
    except AttributeError as exc:
        raise CodecError(f"{type(record).__name__} is not a bus message record: {exc}") from exc
    except (TypeError, ValueError, OverflowError) as exc:
        raise CodecError(f"cannot encode {type(record).__name__}: {exc}") from exc
    return codec.encode(msgtype_of(type(record), codec), msg)


def decode(cls: type[R], payload: bytes | memoryview, codec: Codec | None = None) -> R:
    """CDR payload → record of class ``cls``. Raises CodecError for any malformed payload."""
    codec = codec or get_codec()
    if hasattr(cls, "from_cdr") and bytes(payload[:2]) == b"\x00\x01":  # little endian: fast path
        rec = cls.from_cdr(bytes(payload), codec.distro)  # type: ignore[attr-defined]
        if rec is not None:  # None: a payload the fast path does not handle (rosbags decides)
            return rec  # type: ignore[no-any-return]
    msg = codec.decode(msgtype_of(cls, codec), payload)
    try:
        return cls.from_ros(msg)  # type: ignore[attr-defined,no-any-return]
    except CodecError:
        raise
    except Exception as exc:
        raise CodecError(f"cannot convert {msgtype_of(cls, codec)} to {cls.__name__}: {exc}") from exc


# Every record class; cmd_vel's type depends on the distro (see CmdVel.msgtype_for).
RECORD_TYPES: tuple[type, ...] = (
    Clock, CmdVel, DiagnosticArray, LaserScan, MarkerArray, OccupancyGrid, Odometry, Path, PointStamped,
    PoseArray, PoseStamped, PoseWithCovarianceStamped, TFMessage, TrackedHumans,
)  # fmt: skip


def record_class(msgtype: str) -> type:
    """Record class for a ROS 2 type name (Twist and TwistStamped both give :class:`CmdVel`).

    Raises:
        CodecError: no record class exists for ``msgtype``.
    """
    for cls in RECORD_TYPES:
        if msgtype in (
            getattr(cls, "MSGTYPE", None),
            CmdVel.msgtype_for(Distro.JAZZY) if cls is CmdVel else None,
        ):
            return cls
    raise CodecError(f"no bus record for message type {msgtype!r}")


__all__ = [
    "RECORD_TYPES",
    "Clock",
    "CmdVel",
    "DiagnosticArray",
    "DiagnosticStatus",
    "LaserScan",
    "Marker",
    "MarkerArray",
    "OccupancyGrid",
    "Odometry",
    "Path",
    "PointStamped",
    "Pose",
    "PoseArray",
    "PoseStamped",
    "PoseWithCovarianceStamped",
    "Quat",
    "TFMessage",
    "TrackedHumans",
    "TransformStamped",
    "Vec3",
    "decode",
    "decode_cmd_vel",
    "encode",
    "encode_cmd_vel",
    "msgtype_of",
    "record_class",
]  # fmt: skip
