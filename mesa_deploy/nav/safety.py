"""Last line of defence before ``cmd_vel``: limits, stale inputs, swept-footprint collision check (DESIGN §8).

Checks, in order (the first that fires decides the ``reason``):

1. ``invalid_command`` — a non-finite command → stop (0, 0).
2. ``stale_input`` — the policy's newest input is older than ``input_timeout_s`` (or stamped more
   than that in the future: a clock jump) → stop.
3. ``no_scan`` / ``stale_scan`` / ``bad_scan`` — no scan, a scan older than ``scan_timeout_s`` (or
   stamped that much in the future), or a scan :func:`~.scan.classify_beams` rejects (broken header,
   wrong beam count) → stop: without a usable scan the collision check cannot be made. Bad beams
   (NaN, negative, below ``range_min``) in an accepted scan count as "nothing seen" along them.
4. Clamp ``v`` to [``min_linear_mps``, ``max_linear_mps``] and ``|ω|`` to ``max_angular_radps``
   (``clamped``).
5. ``obstacle`` / ``slowed`` — a swept-footprint check of the commanded arc, as the APPROACH model of
   Nav2's ``collision_monitor`` does (parameters named after its ``time_before_collision`` and
   ``simulation_time_step``): the robot's footprint circle (``footprint_radius_m + stop_margin_m``) is
   moved along the unicycle arc of (v, ω) for ``time_before_collision_s``, sampled every
   ``simulation_time_step_s``; a LiDAR return that the footprint reaches *and approaches* (its distance
   to the robot centre is smaller than it is now) is a predicted collision. The first collision-free
   arc length ``s_free`` sets the command: ``s_free < min_approach_m`` → v = 0, ω kept (``obstacle``:
   rotating in place cannot hit anything with a circular footprint); else (v, ω) are scaled by
   ``s_free / (|v| · time_before_collision_s)`` when that is below 1 (``slowed``, the same arc at a
   lower speed, so the collision stays ``time_before_collision_s`` away). A wall beside the robot, which
   the footprint does not reach on the arc, does not stop it; a return it would hit does; driving away
   from a return is never stopped.

Whatever the inputs, the output satisfies ``min_linear ≤ v ≤ max_linear`` and ``|ω| ≤ max_angular``,
both finite (property-tested with hypothesis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..robot_description import BURGER
from .scan import ScanData, classify_beams, scan_to_points


@dataclass(frozen=True)
class SafetyConfig:
    """Safety filter limits (TurtleBot3 burger)."""

    max_linear_mps: float = 0.22  # forward speed limit [m/s]
    min_linear_mps: float = -0.22  # reverse speed limit (≤ 0) [m/s]
    max_angular_radps: float = 2.84  # yaw rate limit [rad/s]
    footprint_radius_m: float = 0.105  # Nav2 TurtleBot3 burger robot_radius [m]
    stop_margin_m: float = (
        0.02  # added to the footprint in the swept check (burger rear corners: 0.124 m) [m]
    )
    time_before_collision_s: float = 1.0  # collision_monitor APPROACH time_before_collision [s]
    simulation_time_step_s: float = 0.05  # collision_monitor simulation_time_step [s]
    min_approach_m: float = 0.02  # free arc length below which the robot stops instead of slowing [m]
    input_timeout_s: float = 0.5  # policy inputs older than this stop the robot [s]
    scan_timeout_s: float = 0.5  # scans older than this stop the robot [s]
    sensor_offset_xy_yaw: tuple[float, float, float] = BURGER.scan_xy_yaw  # base_scan in base_footprint

    def __post_init__(self) -> None:
        vals = {
            k: getattr(self, k)
            for k in (
                "max_linear_mps",
                "min_linear_mps",
                "max_angular_radps",
                "footprint_radius_m",
                "stop_margin_m",
                "time_before_collision_s",
                "simulation_time_step_s",
                "min_approach_m",
                "input_timeout_s",
                "scan_timeout_s",
            )
        }
        for k, v in vals.items():
            if not math.isfinite(v):
                raise ConfigError(f"SafetyConfig: field '{k}' must be finite, got {v!r}")
        if self.max_linear_mps < 0 or self.min_linear_mps > 0 or self.max_angular_radps < 0:
            raise ConfigError(
                f"SafetyConfig: need max_linear_mps ≥ 0 ≥ min_linear_mps and max_angular_radps ≥ 0, got "
                f"{self.max_linear_mps}, {self.min_linear_mps}, {self.max_angular_radps}"
            )
        for k in (
            "footprint_radius_m",
            "stop_margin_m",
            "min_approach_m",
            "input_timeout_s",
            "scan_timeout_s",
        ):
            if vals[k] < 0:
                raise ConfigError(f"SafetyConfig: field '{k}' must be ≥ 0, got {vals[k]!r}")
        for k in ("time_before_collision_s", "simulation_time_step_s"):
            if vals[k] <= 0:
                raise ConfigError(f"SafetyConfig: field '{k}' must be > 0, got {vals[k]!r}")


class SafetyFilter:
    """Stateless command filter (see module doc)."""

    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()

    def free_arc_m(self, points_xy: np.ndarray, v: float, w: float) -> float:
        """Arc length [m] the footprint can travel along the (v, ω) arc before it reaches a point of
        ``points_xy`` (N, 2, robot frame) that it approaches; ``inf`` if none within
        ``time_before_collision_s`` (see module doc)."""
        cfg = self.config
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0 or v == 0.0:
            return math.inf
        n = max(1, math.ceil(cfg.time_before_collision_s / cfg.simulation_time_step_s))
        t = np.arange(1, n + 1) * cfg.simulation_time_step_s
        th = w * t
        if abs(w) > 1e-9:  # exact unicycle arc from the origin, heading +x
            cx, cy = v / w * np.sin(th), v / w * (1.0 - np.cos(th))
        else:
            cx, cy = v * t, np.zeros_like(t)
        r = cfg.footprint_radius_m + cfg.stop_margin_m
        d0 = np.hypot(pts[:, 0], pts[:, 1])
        d = np.hypot(pts[None, :, 0] - cx[:, None], pts[None, :, 1] - cy[:, None])  # (T, N)
        hit = ((d < r) & (d < d0[None, :] - 1e-6)).any(axis=1)
        if not hit.any():
            return math.inf
        return abs(v) * (int(np.argmax(hit)) * cfg.simulation_time_step_s)  # the last free sample

    def filter(
        self, cmd_v: float, cmd_w: float, scan: ScanData | None, now_ns: int, last_input_ns: int
    ) -> tuple[float, float, str]:
        """Filter one command.

        Args:
            cmd_v / cmd_w: requested linear [m/s] and angular [rad/s] velocity (base frame).
            scan: the newest scan (None if none yet).
            now_ns: current time [ns] (sim or wall clock, same clock as the stamps).
            last_input_ns: stamp of the newest input the command was computed from [ns].
        Returns:
            (v [m/s], ω [rad/s], reason) — reason ∈ {'ok', 'clamped', 'invalid_command', 'stale_input',
            'no_scan', 'stale_scan', 'bad_scan', 'obstacle', 'slowed'}.
        """
        cfg = self.config
        try:
            v, w = float(cmd_v), float(cmd_w)
        except (TypeError, ValueError):
            return 0.0, 0.0, "invalid_command"
        if not (math.isfinite(v) and math.isfinite(w)):
            return 0.0, 0.0, "invalid_command"
        if abs(int(now_ns) - int(last_input_ns)) * 1e-9 > cfg.input_timeout_s:
            return 0.0, 0.0, "stale_input"
        if scan is None:
            return 0.0, 0.0, "no_scan"
        age_s = (int(now_ns) - int(scan.stamp_ns)) * 1e-9
        if abs(age_s) > cfg.scan_timeout_s:
            return 0.0, 0.0, "stale_scan"
        if classify_beams(scan)[1].rejected:
            return 0.0, 0.0, "bad_scan"
        vc = min(max(v, cfg.min_linear_mps), cfg.max_linear_mps)
        wc = min(max(w, -cfg.max_angular_radps), cfg.max_angular_radps)
        reason = "clamped" if (vc != v or wc != w) else "ok"
        if vc != 0.0:
            pts = scan_to_points(scan, (0.0, 0.0, 0.0), cfg.sensor_offset_xy_yaw).points_xy
            free = self.free_arc_m(pts, vc, wc)
            if free < cfg.min_approach_m:
                return 0.0, wc, "obstacle"
            scale = free / (abs(vc) * cfg.time_before_collision_s)
            if scale < 1.0:
                return vc * scale, wc * scale, "slowed"
        return vc, wc, reason
