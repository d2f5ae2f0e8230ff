"""One description of each TurtleBot3 model, read from its URDF: LiDAR pose, footprint, drive limits.

Pure (stdlib XML, no pybullet): the localisation filter (``AmclConfig.sensor_offset_xy_yaw``), the
human detector, the safety filter (``SafetyConfig``), the sim's ``tf_static`` and its firmware model
all take their numbers from here, so ``--robot waffle_pi`` moves the LiDAR to −0.064 m everywhere.

From the URDF (``robots/turtlebot3_urdf/NAME.urdf``; frames as the ROS TurtleBot3 description):

* ``base_joint`` (base_footprint → base_link) and ``scan_joint`` (base_link → base_scan) origins:
  the LiDAR pose in ``base_footprint`` (:attr:`RobotDescription.scan_xy_yaw`, the planar part the
  2-D stack uses, and :attr:`RobotDescription.scan_xyz`);
* ``wheel_left_joint`` / ``wheel_right_joint`` origins and the wheel cylinder: wheel separation and
  radius;
* every link's collision geometry, placed through the joint chain: the footprint's bounding box in
  ``base_footprint`` and the radius of its bounding circle around the ``base_footprint`` origin.

Drive limits are the firmware's, not the URDF's: OpenCR ``turtlebot3_ros2``
(``TurtleBot3Core::begin``) clamps ``cmd_vel`` to ``max_linear = wheel_radius · 2π · rpm / 60`` and
``max_angular = max_linear / turning_radius`` with the Dynamixel's rpm (burger 61, waffle / waffle pi
77) and the turning radius = half the wheel separation (burger 0.080 m, waffle 0.1435 m): burger
0.2108 m/s, 2.635 rad/s; waffle pi 0.2661 m/s, 1.854 rad/s. The trained policy keeps its own
``v_pref`` (its action set); the safety filter clamps its command to these limits.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ConfigError
from .resources import urdf_file

#: Dynamixel speed the OpenCR firmware assumes per model (turtlebot3_ros2, TurtleBot3Core::begin) [rpm]
FIRMWARE_MOTOR_RPM: dict[str, float] = {"burger": 61.0, "waffle_pi": 77.0}
ROBOT_NAMES: tuple[str, ...] = tuple(FIRMWARE_MOTOR_RPM)


@dataclass(frozen=True)
class RobotDescription:
    """Geometry and limits of one TurtleBot3 (module doc). Lengths [m], angles [rad]."""

    name: str
    urdf: str  # the file it was read from
    base_link_z_m: float  # base_link above base_footprint (base_joint)
    scan_in_base_link: tuple[float, float, float, float]  # x, y, z, yaw of base_scan in base_link
    wheel_radius_m: float
    wheel_separation_m: float
    footprint_box_m: tuple[float, float, float, float]  # x_min, x_max, y_min, y_max in base_footprint
    footprint_radius_m: float  # bounding circle of the collision geometry around base_footprint
    max_linear_mps: float  # firmware clamp [m/s]
    max_angular_radps: float  # firmware clamp [rad/s]

    @property
    def scan_xyz(self) -> tuple[float, float, float]:
        """base_scan's position in base_footprint."""
        x, y, z, _ = self.scan_in_base_link
        return (x, y, z + self.base_link_z_m)

    @property
    def scan_xy_yaw(self) -> tuple[float, float, float]:
        """base_scan's planar pose in base_footprint (x, y, yaw): the 2-D stack's sensor offset."""
        x, y, _, yaw = self.scan_in_base_link
        return (x, y, yaw)


def _floats(text: str | None, n: int, where: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in (text or " ".join(["0"] * n)).split())
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{where}: expected {n} finite numbers, got {text!r}")
    return vals


def _origin(el: ET.Element | None, where: str) -> np.ndarray:
    """4x4 transform of a URDF ``<origin xyz rpy>`` (fixed-axis roll, pitch, yaw)."""
    if el is None:
        return np.eye(4)
    x, y, z = _floats(el.get("xyz"), 3, f"{where} origin xyz")
    r, p, yw = _floats(el.get("rpy"), 3, f"{where} origin rpy")
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(yw), math.sin(yw)
    t = np.eye(4)
    t[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]  # fmt: skip
    t[:3, 3] = (x, y, z)
    return t


def _outline(geom: ET.Element, where: str) -> np.ndarray:
    """(N, 3) points on the outline of a collision primitive (box corners, cylinder rims, sphere rings)."""
    a = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    if (b := geom.find("box")) is not None:
        sx, sy, sz = _floats(b.get("size"), 3, f"{where} box size")
        return np.array(
            [[i * sx, j * sy, k * sz] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)]
        )
    if (c := geom.find("cylinder")) is not None:
        (r,), (h,) = (
            _floats(c.get("radius"), 1, f"{where} radius"),
            _floats(c.get("length"), 1, f"{where} length"),
        )
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        return np.vstack([np.column_stack([ring, np.full(len(a), z)]) for z in (-h / 2, h / 2)])
    if (s := geom.find("sphere")) is not None:
        (r,) = _floats(s.get("radius"), 1, f"{where} radius")
        return np.vstack([np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], 1),
                          np.stack([r * np.cos(a), np.zeros_like(a), r * np.sin(a)], 1),
                          np.stack([np.zeros_like(a), r * np.cos(a), r * np.sin(a)], 1)])  # fmt: skip
    return np.zeros((0, 3))


def parse_urdf(path: Path | str, name: str) -> RobotDescription:
    """Read a TurtleBot3 URDF (module doc). Raises ConfigError naming the file and the missing part."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"{path}: cannot read the robot description: {exc}") from None
    joints = {j.get("name"): j for j in root.findall("joint")}

    def joint(jname: str) -> ET.Element:
        if jname not in joints:
            raise ConfigError(f"{path}: joint {jname!r} not found (TurtleBot3 frame names expected)")
        return joints[jname]

    # link poses in base_footprint through the joint tree
    parent_of = {j.find("child").get("link"): j for j in joints.values() if j.find("child") is not None}  # type: ignore[union-attr]
    poses: dict[str, np.ndarray] = {}

    def pose(link: str, depth: int = 0) -> np.ndarray:
        if link == "base_footprint" or depth > 32:
            return np.eye(4)
        if link not in poses:
            j = parent_of.get(link)
            if j is None:
                raise ConfigError(f"{path}: link {link!r} is not connected to base_footprint")
            poses[link] = pose(j.find("parent").get("link"), depth + 1) @ _origin(
                j.find("origin"), f"{path}: joint {j.get('name')!r}"
            )  # type: ignore[union-attr,arg-type]
        return poses[link]

    base = _origin(joint("base_joint").find("origin"), f"{path}: joint 'base_joint'")
    scan = _origin(joint("scan_joint").find("origin"), f"{path}: joint 'scan_joint'")
    wl = _origin(joint("wheel_left_joint").find("origin"), f"{path}: joint 'wheel_left_joint'")
    wr = _origin(joint("wheel_right_joint").find("origin"), f"{path}: joint 'wheel_right_joint'")
    wheel_link = root.find("link[@name='wheel_left_link']")
    cyl = wheel_link.find("collision/geometry/cylinder") if wheel_link is not None else None
    if cyl is None:
        cyl = wheel_link.find("visual/geometry/cylinder") if wheel_link is not None else None
    if cyl is None:
        raise ConfigError(f"{path}: link 'wheel_left_link' has no cylinder geometry (the wheel radius)")
    (wheel_r,) = _floats(cyl.get("radius"), 1, f"{path}: wheel_left_link radius")
    pts = []
    for link in root.findall("link"):
        lname = link.get("name", "")
        for col in link.findall("collision"):
            geom = col.find("geometry")
            if geom is None:
                continue
            where = f"{path}: link {lname!r} collision"
            local = _outline(geom, where)
            t = pose(lname) @ _origin(col.find("origin"), where)
            pts.append(local @ t[:3, :3].T + t[:3, 3])
    xy = np.vstack(pts)[:, :2] if pts else np.zeros((1, 2))
    sep = float(wl[1, 3] - wr[1, 3])
    if wheel_r <= 0 or sep <= 0:
        raise ConfigError(f"{path}: wheel radius {wheel_r!r} / separation {sep!r} must be > 0")
    rpm = FIRMWARE_MOTOR_RPM[name]
    v_max = wheel_r * 2.0 * math.pi * rpm / 60.0  # OpenCR TurtleBot3Core::begin
    yaw = math.atan2(scan[1, 0], scan[0, 0])
    return RobotDescription(
        name=name, urdf=str(path), base_link_z_m=float(base[2, 3]),
        scan_in_base_link=(float(scan[0, 3]), float(scan[1, 3]), float(scan[2, 3]), yaw),
        wheel_radius_m=wheel_r, wheel_separation_m=sep,
        footprint_box_m=(float(xy[:, 0].min()), float(xy[:, 0].max()), float(xy[:, 1].min()), float(xy[:, 1].max())),
        footprint_radius_m=float(np.hypot(xy[:, 0], xy[:, 1]).max()),
        max_linear_mps=v_max, max_angular_radps=v_max / (sep / 2.0),
    )  # fmt: skip


@functools.cache
def robot_description(name: str = "burger") -> RobotDescription:
    """The description of a shipped model (``burger``, ``waffle_pi``); ConfigError naming the known ones."""
    if name not in FIRMWARE_MOTOR_RPM:
        raise ConfigError(f"robot {name!r} is not one of {list(ROBOT_NAMES)}")
    return parse_urdf(urdf_file(f"{name}.urdf"), name)


BURGER = robot_description("burger")


def safety_limits(name: str = "burger") -> dict[str, object]:
    """``SafetyConfig`` fields for a model: the firmware's clamps (both directions) and the LiDAR offset."""
    d = robot_description(name)
    return {"max_linear_mps": d.max_linear_mps, "min_linear_mps": -d.max_linear_mps,
            "max_angular_radps": d.max_angular_radps, "sensor_offset_xy_yaw": d.scan_xy_yaw}  # fmt: skip
