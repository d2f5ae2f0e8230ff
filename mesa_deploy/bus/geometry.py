"""Small geometry records shared by the bus message records, and their rosbags conversions.

Frames follow REP 105 (``map`` → ``odom`` → ``base_footprint``); quaternions are (x, y, z, w).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import CodecError
from .codec import Codec

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Vec3:
    """A 3-vector (point [m], velocity [m/s] or angular velocity [rad/s], by context)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


@dataclass(frozen=True)
class Quat:
    """A unit quaternion (x, y, z, w); the default is the identity."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0

    @staticmethod
    def from_yaw(yaw_rad: float) -> Quat:
        """Rotation by ``yaw_rad`` about +z."""
        return Quat(0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad))

    @property
    def yaw_rad(self) -> float:
        """Heading about +z in (-π, π] (ZYX Euler yaw)."""
        return math.atan2(
            2.0 * (self.w * self.z + self.x * self.y), 1.0 - 2.0 * (self.y * self.y + self.z * self.z)
        )


@dataclass(frozen=True)
class Pose:
    """Position [m] + orientation."""

    position_m: Vec3 = field(default_factory=Vec3)
    orientation: Quat = field(default_factory=Quat)

    @staticmethod
    def from_xy_yaw(x_m: float, y_m: float, yaw_rad: float) -> Pose:
        """Planar pose on z = 0."""
        return Pose(Vec3(x_m, y_m, 0.0), Quat.from_yaw(yaw_rad))

    @property
    def yaw_rad(self) -> float:
        return self.orientation.yaw_rad

    def as_row(self) -> np.ndarray:
        """``(7,)`` float64 ``[x, y, z, qx, qy, qz, qw]``."""
        p, q = self.position_m, self.orientation
        return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w])


def as_array(values: Any, dtype: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``values`` as a C-contiguous array of ``dtype``; ``-1`` in ``shape`` matches any length.

    Raises:
        CodecError: naming ``name`` and the actual shape when it does not match.
    """
    try:
        arr = np.ascontiguousarray(values, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise CodecError(f"{name}: cannot convert to {np.dtype(dtype).name}: {exc}") from exc
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ")"
        raise CodecError(f"{name}: expected shape {want}, got {arr.shape}")
    return arr


def header(codec: Codec, stamp_ns: int, frame_id: str) -> Any:
    """std_msgs/Header from integer nanoseconds; raises CodecError outside ROS Time's int32 seconds."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not -(2**31) <= sec < 2**31:
        raise CodecError(f"stamp_ns={stamp_ns} is outside ROS time (int32 seconds)")
    t = codec.typestore.types
    return t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
    )


def stamp_from_ros(stamp: Any) -> int:
    """builtin_interfaces/Time → integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def vec3_to_ros(codec: Codec, v: Vec3) -> Any:
    return codec.typestore.types["geometry_msgs/msg/Vector3"](x=float(v.x), y=float(v.y), z=float(v.z))


def vec3_from_ros(msg: Any) -> Vec3:
    return Vec3(float(msg.x), float(msg.y), float(msg.z))


def pose_to_ros(codec: Codec, pose: Pose) -> Any:
    t = codec.typestore.types
    p, q = pose.position_m, pose.orientation
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(p.x), y=float(p.y), z=float(p.z)),
        orientation=t["geometry_msgs/msg/Quaternion"](x=float(q.x), y=float(q.y), z=float(q.z), w=float(q.w)),
    )


def pose_from_ros(msg: Any) -> Pose:
    p, q = msg.position, msg.orientation
    return Pose(
        Vec3(float(p.x), float(p.y), float(p.z)), Quat(float(q.x), float(q.y), float(q.z), float(q.w))
    )


def poses_to_ros(codec: Codec, poses: Any, name: str) -> list[Any]:
    """``(N, 7)`` rows → list of geometry_msgs/Pose."""
    arr = as_array(poses, np.float64, (-1, 7), name)
    t = codec.typestore.types
    point, quat, pose = (
        t["geometry_msgs/msg/Point"],
        t["geometry_msgs/msg/Quaternion"],
        t["geometry_msgs/msg/Pose"],
    )
    return [
        pose(position=point(x=r[0], y=r[1], z=r[2]), orientation=quat(x=r[3], y=r[4], z=r[5], w=r[6]))
        for r in arr.tolist()
    ]


def poses_from_ros(msgs: list[Any]) -> np.ndarray:
    """List of geometry_msgs/Pose → ``(N, 7)`` float64."""
    rows = [
        (
            m.position.x,
            m.position.y,
            m.position.z,
            m.orientation.x,
            m.orientation.y,
            m.orientation.z,
            m.orientation.w,
        )
        for m in msgs
    ]
    return np.array(rows, dtype=np.float64).reshape(len(rows), 7)
