"""TurtleBot3 models: published limits, URDF loading and differential drive through wheel motors.

Numbers from the ROBOTIS TurtleBot3 e-Manual (specifications page): burger wheel radius 0.033 m,
separation 0.160 m, 0.22 m/s, 2.84 rad/s; waffle pi separation 0.287 m, 0.26 m/s, 1.82 rad/s.
The drive is physical: ``cmd_vel`` → clamped (v, ω) → slew-limited → wheel angular velocities
``φ̇_{l,r} = (v ∓ ω b / 2) / r`` (inverse diff-drive kinematics) sent to pybullet velocity motors
with a bounded torque, so wheel slip, inertia and contact with humans/walls act on the motion.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..resources import data_dir
from .bullet import p

URDF_DIR = data_dir("robots") / "turtlebot3_urdf"

#: collision filter groups (bits): static world (ground, walls), robot links, human bodies.
#: The robot collides with world and humans; LiDAR rays never hit the robot. A pair is tested only
#: if each one's group is in the other's mask; pybullet's ray queries carry group RAY_GROUP
#: (Bullet's DefaultFilter, bit 1), so a body that rays must hit has that bit in its mask.
RAY_GROUP = 1
ROBOT_GROUP = 2
HUMAN_GROUP = 4
WORLD_GROUP = 8


@dataclass(frozen=True)
class RobotModel:
    """Geometry and limits of one TurtleBot3 model."""

    name: str
    urdf_file: str  # file name in robots/turtlebot3_urdf/
    wheel_radius_m: float
    wheel_separation_m: float
    max_speed_mps: float
    max_yaw_rate_radps: float
    radius_m: float  # radius of the footprint's bounding circle around base_footprint [m]
    mass_kg: float  # nominal total mass [kg] (the URDF's link masses add up to it)

    @property
    def urdf_path(self) -> Path:
        return URDF_DIR / self.urdf_file


# burger radius_m: the collision box's rear corners (-0.102, ±0.070) are 0.124 m from base_footprint
# (robot_description.BURGER.footprint_radius_m); Nav2's 0.105 m robot_radius leaves them out
BURGER = RobotModel("burger", "burger.urdf", 0.033, 0.160, 0.22, 2.84, 0.124, 1.0)
WAFFLE_PI = RobotModel("waffle_pi", "waffle_pi.urdf", 0.033, 0.287, 0.26, 1.82, 0.22, 1.8)
ROBOT_MODELS: dict[str, RobotModel] = {m.name: m for m in (BURGER, WAFFLE_PI)}


def robot_model(name: str, source: str = "<config>") -> RobotModel:
    """Look up a model by name; unknown names raise :class:`ConfigError`."""
    try:
        return ROBOT_MODELS[name]
    except KeyError:
        raise ConfigError(
            f"{source}: field 'robot.model' = {name!r} is not one of {sorted(ROBOT_MODELS)}"
        ) from None


@dataclass(frozen=True)
class DriveConfig:
    """Motor model of the differential drive."""

    max_accel_mps2: float = 1.0  # slew limit of the linear speed target [m/s²]
    max_alpha_radps2: float = 8.0  # slew limit of the yaw-rate target [rad/s²]
    wheel_torque_nm: float = 1.0  # max motor torque per wheel (XL430-W250 stall ≈ 1.4 N·m) [N·m]
    wheel_friction: float = 1.0  # lateral friction coefficient of the tyres [-]

    def __post_init__(self) -> None:
        for name in ("max_accel_mps2", "max_alpha_radps2", "wheel_torque_nm", "wheel_friction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"drive: field '{name}' must be > 0, got {v!r}")


def clamp_cmd(model: RobotModel, v_mps: float, omega_radps: float) -> tuple[float, float]:
    """Clamp a ``cmd_vel`` to the model's limits; NaN/inf commands become 0 (stop)."""
    v = float(v_mps) if math.isfinite(v_mps) else 0.0
    w = float(omega_radps) if math.isfinite(omega_radps) else 0.0
    return (
        min(max(v, -model.max_speed_mps), model.max_speed_mps),
        min(max(w, -model.max_yaw_rate_radps), model.max_yaw_rate_radps),
    )


def wheel_rates(model: RobotModel, v_mps: float, omega_radps: float) -> tuple[float, float]:
    """Inverse diff-drive kinematics: (v, ω) → (φ̇_left, φ̇_right) [rad/s]."""
    half = 0.5 * model.wheel_separation_m * omega_radps
    return (v_mps - half) / model.wheel_radius_m, (v_mps + half) / model.wheel_radius_m


def slew(current: float, target: float, max_step: float) -> float:
    """Move ``current`` towards ``target`` by at most ``max_step``."""
    return current + min(max(target - current, -max_step), max_step)


def fixed_offset(urdf_path: Path, parent: str, child: str) -> np.ndarray:
    """Position (3,) [m] of link ``child`` in link ``parent`` along a chain of fixed joints (pure URDF parse).

    Raises:
        ConfigError: no chain of fixed joints from ``parent`` to ``child``.
    """
    joints = {}
    for j in ET.parse(urdf_path).getroot().findall("joint"):
        if j.get("type") == "fixed":
            o = j.find("origin")
            xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            joints[j.find("child").get("link")] = (j.find("parent").get("link"), np.array(xyz), rpy)  # type: ignore[union-attr]
    pos, link = np.zeros(3), child
    while link != parent:
        if link not in joints:
            raise ConfigError(f"{urdf_path}: no fixed joint chain from {parent!r} to {child!r}")
        up, xyz, rpy = joints[link]
        rot = np.array(p.getMatrixFromQuaternion(p.getQuaternionFromEuler(rpy))).reshape(3, 3)
        pos = xyz + rot @ pos  # child frame → parent frame
        link = up
    return pos


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout, file descriptor 1 (pybullet's URDF importer prints every merged link)."""
    fd = 1
    try:
        sys.stdout.flush()
        saved = os.dup(fd)
    except OSError:  # no fd 1: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


class RobotBody:
    """A loaded TurtleBot3 in one pybullet client (ids, joint indices, motor commands).

    The URDF is loaded with ``URDF_MERGE_FIXED_LINKS``: every link attached by a fixed joint
    (base_link, casters, imu_link, base_scan) becomes part of one rigid base body (compound
    collision shape, combined mass and inertia), which is what fixed joints mean physically, and
    leaves Bullet two articulated links (the wheels) instead of six: a 240 Hz sub-step costs
    ~20 µs instead of ~110 µs. The merged base is frictionless (the casters' ``<contact>``
    values; the base's other shapes only touch humans and walls), the wheels keep the drive's
    friction. ``base_scan``'s pose comes from the URDF (:func:`fixed_offset`).
    """

    def __init__(
        self, client: int, model: RobotModel, drive: DriveConfig, xy_yaw: tuple[float, float, float]
    ) -> None:
        self.client = client
        self.model = model
        self.drive = drive
        x, y, yaw = xy_yaw
        with _quiet_stdout():
            self.body = p.loadURDF(
                str(model.urdf_path),
                [x, y, 0.0],
                p.getQuaternionFromEuler([0.0, 0.0, yaw]),
                flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MERGE_FIXED_LINKS,
                physicsClientId=client,
            )
        self.links: dict[str, int] = {}
        self.joints: dict[str, int] = {}
        base_name = p.getBodyInfo(self.body, physicsClientId=client)[0].decode()
        self.links[base_name] = -1
        for j in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, j, physicsClientId=client)
            self.joints[info[1].decode()] = j
            self.links[info[12].decode()] = j
        for required in ("wheel_left_joint", "wheel_right_joint"):
            if required not in self.joints:
                raise ConfigError(
                    f"{model.urdf_path}: joint {required!r} missing; joints: {sorted(self.joints)}"
                )
        self.left = self.joints["wheel_left_joint"]
        self.right = self.joints["wheel_right_joint"]
        for link in self.links.values():
            p.setCollisionFilterGroupMask(
                self.body, link, ROBOT_GROUP, WORLD_GROUP | HUMAN_GROUP, physicsClientId=client
            )
        for wheel in (self.left, self.right):
            p.changeDynamics(
                self.body, wheel, lateralFriction=drive.wheel_friction, rollingFriction=0.0,
                spinningFriction=0.0, physicsClientId=client,
            )  # fmt: skip
        # the merged base carries the ball casters: frictionless
        p.changeDynamics(
            self.body,
            -1,
            lateralFriction=0.0,
            rollingFriction=0.0,
            spinningFriction=0.0,
            physicsClientId=client,
        )
        # fixed offset of base_scan in base_footprint (the URDF's fixed joints)
        self.scan_offset = fixed_offset(model.urdf_path, base_name, "base_scan")
        self.cmd = (0.0, 0.0)  # slewed (v, ω) actually sent to the motors
        self.set_wheels(0.0, 0.0)

    def set_wheels(self, v_mps: float, omega_radps: float) -> None:
        """Send (v, ω) as wheel velocity-motor targets (no clamping here)."""
        wl, wr = wheel_rates(self.model, v_mps, omega_radps)
        p.setJointMotorControlArray(
            self.body, [self.left, self.right], p.VELOCITY_CONTROL, targetVelocities=[wl, wr],
            forces=[self.drive.wheel_torque_nm] * 2, physicsClientId=self.client,
        )  # fmt: skip

    def apply(self, target: tuple[float, float], dt: float) -> None:
        """Slew the motor command towards ``target`` (already clamped) over ``dt`` and send it."""
        v = slew(self.cmd[0], target[0], self.drive.max_accel_mps2 * dt)
        w = slew(self.cmd[1], target[1], self.drive.max_alpha_radps2 * dt)
        if (v, w) != self.cmd:
            self.cmd = (v, w)
            self.set_wheels(v, w)

    def encoders(self) -> tuple[float, float, float, float]:
        """(φ_left, φ_right [rad], φ̇_left, φ̇_right [rad/s]) from the wheel joints."""
        (pl, vl, _, _), (pr, vr, _, _) = p.getJointStates(
            self.body, [self.left, self.right], physicsClientId=self.client
        )
        return pl, pr, vl, vr

    def pose(self) -> tuple[float, float, float, float]:
        """(x, y, z [m], yaw [rad]) of base_footprint in the world (= map) frame."""
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        x, y, z, w = orn
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return pos[0], pos[1], pos[2], yaw

    def velocity(self) -> tuple[float, float, float]:
        """(vx, vy [m/s] in the world frame, ω [rad/s]) of the base."""
        lin, ang = p.getBaseVelocity(self.body, physicsClientId=self.client)
        return lin[0], lin[1], ang[2]
