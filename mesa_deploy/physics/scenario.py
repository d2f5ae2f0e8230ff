"""Schema of the physics-world scenario files ``sim/<map>.yaml`` (loaded with mesa_deploy.config).

A file names its map, the robot's start and goal, and the human flows: humans spawn in groups in a
``spawn`` rectangle at ``groups_per_min`` (Poisson arrivals), walk through optional ``waypoints``
to a point in the ``goal`` rectangle and leave the world there. Unknown keys and wrong types raise
:class:`~mesa_deploy.errors.ConfigError` naming the file and field (see :func:`load_sim`).

Example (``sim/corridor.yaml`` is the reference)::

    map: ../maps/corridor.yaml
    time_limit_s: 120
    robot: {model: burger, start: [3.0, 0.0, 0.0], goal: [11.0, 0.0]}
    humans:
      max_humans: 15
      flows:
        - {name: eastbound, spawn: [0.6, -1.1, 1.6, 1.1], goal: [14.4, -1.1, 15.4, 1.1]}
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..config import from_mapping, load_yaml
from ..crowd.orca import OrcaConfig
from ..errors import ConfigError
from ..nav.map_file import load_map
from ..resources import data_dir, scenario_file, shipped_map
from .odometry import OdometryErrorConfig
from .placement import check_scenario
from .robot import DriveConfig, robot_model

Rect = tuple[float, float, float, float]


def _check_rect(flow: str, name: str, rect: Rect) -> None:
    x0, y0, x1, y1 = rect
    if not (x0 < x1 and y0 < y1):
        raise ValueError(
            f"flow {flow!r}: field '{name}' must be [xmin, ymin, xmax, ymax] with min < max, got {list(rect)}"
        )


def _check_range(flow: str, name: str, lo_hi: tuple[float, float], lo_bound: float) -> None:
    lo, hi = lo_hi
    if not (lo_bound <= lo <= hi):
        raise ValueError(
            f"flow {flow!r}: field '{name}' must be [low, high] with {lo_bound} <= low <= high, got {list(lo_hi)}"
        )


@dataclass(frozen=True)
class FlowConfig:
    """One stream of human groups."""

    name: str
    spawn: Rect  # [xmin, ymin, xmax, ymax] where group centres appear [m, map frame]
    goal: Rect  # [xmin, ymin, xmax, ymax] where group centres leave the world [m]
    waypoints: tuple[tuple[float, float], ...] = ()  # route points between spawn and goal [m]
    groups_per_min: float = 4.0  # mean arrival rate of groups (Poisson) [1/min]
    group_size: tuple[int, int] = (1, 3)  # members per group, uniform in [low, high]
    speed_mps: tuple[float, float] = (0.3, 0.8)  # preferred walking speed, uniform per group [m/s]
    radius_m: tuple[float, float] = (0.2, 0.3)  # body radius, uniform per human [m]
    initial_groups: int = 0  # groups already on the route (uniformly along it) at reset

    def __post_init__(self) -> None:
        _check_rect(self.name, "spawn", self.spawn)
        _check_rect(self.name, "goal", self.goal)
        if not (math.isfinite(self.groups_per_min) and self.groups_per_min >= 0):
            raise ValueError(
                f"flow {self.name!r}: field 'groups_per_min' must be >= 0, got {self.groups_per_min!r}"
            )
        _check_range(self.name, "group_size", self.group_size, 1)  # type: ignore[arg-type]
        _check_range(self.name, "speed_mps", self.speed_mps, 0.05)
        _check_range(self.name, "radius_m", self.radius_m, 0.05)
        if self.initial_groups < 0:
            raise ValueError(
                f"flow {self.name!r}: field 'initial_groups' must be >= 0, got {self.initial_groups!r}"
            )


@dataclass(frozen=True)
class HumansConfig:
    """Humans as kinematic bodies driven by ORCA (mesa_deploy.crowd.orca) with the map's walls."""

    max_humans: int = 15  # at most this many humans at once (spawns wait while full)
    robot_visible: bool = False  # humans avoid the robot (as an ORCA "extra" agent)
    robot_responsibility: float = 1.0  # share (0, 1] of the avoidance humans take w.r.t. the robot [-]
    flows: tuple[FlowConfig, ...] = ()
    crowd_dt_s: float = 0.1  # ORCA update period; positions are interpolated in between [s]
    height_m: float = 1.7  # cylinder height (only needs to reach the scan plane) [m]
    group_gap_m: float = 0.15  # gap between neighbouring group members [m]
    waypoint_tolerance_m: float = 0.5  # a route point counts as reached within this distance [m]
    stuck_timeout_s: float = 30.0  # a human slower than 0.05 m/s for this long leaves the world [s]
    spawn_clearance_m: float = 0.1  # extra gap to walls/humans when spawning [m]
    orca: OrcaConfig = field(default_factory=OrcaConfig)

    def __post_init__(self) -> None:
        if self.max_humans < 0:
            raise ValueError(f"field 'humans.max_humans' must be >= 0, got {self.max_humans!r}")
        for name in ("crowd_dt_s", "height_m", "waypoint_tolerance_m", "stuck_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"field 'humans.{name}' must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.robot_responsibility <= 1:
            raise ValueError(
                f"field 'humans.robot_responsibility' must be in (0, 1], got {self.robot_responsibility!r}"
            )
        names = [f.name for f in self.flows]
        if len(set(names)) != len(names):
            raise ValueError(f"field 'humans.flows': flow names must be unique, got {names}")


@dataclass(frozen=True)
class RobotConfig:
    """The TurtleBot3, its episode start and goal."""

    model: str = "burger"  # burger | waffle_pi
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x [m], y [m], yaw [rad] in the map frame
    goal: tuple[float, float] = (1.0, 0.0)  # x, y [m]
    goal_tolerance_m: float = 0.25  # distance at which the goal counts as reached [m]
    drive: DriveConfig = field(default_factory=DriveConfig)
    odometry: OdometryErrorConfig = field(default_factory=OdometryErrorConfig)

    def __post_init__(self) -> None:
        if self.model not in ("burger", "waffle_pi"):
            raise ValueError(f"field 'robot.model' = {self.model!r} is not one of ['burger', 'waffle_pi']")
        if not self.goal_tolerance_m > 0:
            raise ValueError(f"field 'robot.goal_tolerance_m' must be > 0, got {self.goal_tolerance_m!r}")


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulator settings."""

    physics_hz: float = 240.0  # Bullet fixed time step rate [Hz]
    control_period_s: float = 0.1  # one PhysicsWorld.step [s]
    lidar: str = "hokuyo"  # hokuyo | lds01 (mesa_deploy.physics.lidar)
    lidar_noise_std_m: float | None = None  # override the profile's range noise σ [m]
    wall_height_m: float = 1.0  # extrusion height of occupied cells [m]
    solver_iterations: int = 50  # Bullet constraint solver iterations [-]
    human_rays: str = "analytic"  # LiDAR vs humans: analytic (closed form) | bullet (ray cast bodies)
    wall_rays: str = "analytic"  # LiDAR vs wall boxes: analytic (slab test) | bullet (p.rayTestBatch)

    def __post_init__(self) -> None:
        if not 30.0 <= self.physics_hz <= 2000.0:
            raise ValueError(f"field 'physics.physics_hz' must be in [30, 2000], got {self.physics_hz!r}")
        substeps = self.control_period_s * self.physics_hz
        if not (
            self.control_period_s > 0 and abs(substeps - round(substeps)) < 1e-6 and round(substeps) >= 1
        ):
            raise ValueError(
                f"field 'physics.control_period_s' = {self.control_period_s!r} must be a positive multiple "
                f"of 1/physics_hz = {1.0 / self.physics_hz!r}"
            )
        if self.lidar not in ("hokuyo", "lds01"):
            raise ValueError(f"field 'physics.lidar' = {self.lidar!r} is not one of ['hokuyo', 'lds01']")
        for name in ("human_rays", "wall_rays"):
            if getattr(self, name) not in ("analytic", "bullet"):
                raise ValueError(
                    f"field 'physics.{name}' = {getattr(self, name)!r} is not one of ['analytic', 'bullet']"
                )
        if self.lidar_noise_std_m is not None and self.lidar_noise_std_m < 0:
            raise ValueError(
                f"field 'physics.lidar_noise_std_m' must be >= 0, got {self.lidar_noise_std_m!r}"
            )
        if not self.wall_height_m > 0 or self.solver_iterations < 1:
            raise ValueError(
                f"fields 'physics.wall_height_m' / 'physics.solver_iterations' must be > 0, "
                f"got {self.wall_height_m!r} / {self.solver_iterations!r}"
            )


@dataclass(frozen=True)
class SimConfig:
    """A physics-world scenario: ``sim/<map>.yaml``."""

    map: str  # map_server YAML, relative to this file (or absolute)
    time_limit_s: float = 120.0  # episode time limit [s]
    robot: RobotConfig = field(default_factory=RobotConfig)
    humans: HumansConfig = field(default_factory=HumansConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    source: str = "<memory>"  # file the config came from (set by load_sim; not a YAML key)

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError(f"field 'time_limit_s' must be > 0, got {self.time_limit_s!r}")

    def map_path(self) -> Path:
        """The map YAML path, resolved against the scenario file's folder."""
        path = Path(self.map)
        if path.is_absolute() or self.source.startswith("<"):
            return path
        return Path(self.source).parent / path


SIM_DIR = data_dir("sim")


def shipped_names() -> list[str]:
    """Names that have both a shipped map and a shipped scenario, sorted."""
    return sorted(p.stem for p in SIM_DIR.glob("*.yaml") if shipped_map(p.stem).is_file())


def resolve_map_arg(name: str | Path) -> Path:
    """A ``--map`` value: a bare name that is no file → the shipped map; anything else a path."""
    path = Path(name)
    if path.suffix == "" and not path.exists():
        return shipped_map(str(name))
    return path


def resolve_scenario_arg(name: str | Path) -> Path:
    """A ``--scenario`` value: a bare name that is no file → the shipped scenario; anything else a path."""
    path = Path(name)
    if path.suffix == "" and not path.exists():
        return scenario_file(str(name))
    return path


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same file (``os.path.samefile``; resolved paths when one is missing)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


def load_sim(path: str | Path, *, validate: bool = True) -> SimConfig:
    """Load and validate ``sim/<map>.yaml``; a bare name (``"corridor"``) means the shipped file.

    With ``validate`` (default) the start, goal and human flows are checked against the map
    (:func:`~.placement.check_scenario`: finite, on the map, free for the robot's footprint, the goal
    reachable; flows' regions on free cells).

    Raises:
        ConfigError: unreadable file, unknown key, wrong type or bad value (names file and field); a
            ``map`` that does not load (missing or invalid map YAML/image: the map's own error is quoted);
            a map_server map YAML given instead of a scenario; a start, goal or flow region the map does
            not allow.
    """
    path = resolve_scenario_arg(path)
    data = load_yaml(path)
    if isinstance(data, dict) and "source" in data:
        raise ConfigError(f"{path}: unknown field(s) ['source'] for SimConfig")
    if isinstance(data, dict) and "image" in data and "map" not in data:
        raise ConfigError(
            f"{path}: this is a map_server map YAML, not a sim scenario (a scenario names its map in "
            f"field 'map'; see sim/corridor.yaml)"
        )
    if isinstance(data, dict):
        data = {**data, "source": str(path)}
    cfg = from_mapping(SimConfig, data, source=str(path))
    try:  # the map is a user file too: validate it before anything starts
        occ_map = load_map(cfg.map_path())
    except ConfigError as exc:
        raise ConfigError(f"{path}: field 'map' = {cfg.map!r}: {exc}") from exc
    if validate:
        check_scenario(cfg, occ_map, robot_model(cfg.robot.model, str(path)).radius_m)
    return cfg
