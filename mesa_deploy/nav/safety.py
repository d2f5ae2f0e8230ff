"""Last line of defence before ``cmd_vel``: limits, stale inputs, LiDAR proximity (DESIGN §8).

Checks, in order (the first that fires decides the ``reason``):

1. ``invalid_command`` — a non-finite command → stop (0, 0).
2. ``stale_input`` — the policy's newest input is older than ``input_timeout_s`` (or stamped more
   than that in the future: a clock jump) → stop.
3. ``no_scan`` / ``stale_scan`` / ``bad_scan`` — no scan, a scan older than ``scan_timeout_s`` (or
   stamped that much in the future), or a scan :func:`~.scan.classify_beams` rejects (broken header,
   wrong beam count) → stop: without a usable scan the proximity check cannot be made. Bad beams
   (NaN, negative, below ``range_min``) in an accepted scan count as "nothing seen" along them.
4. Clamp ``v`` to [``min_linear_mps``, ``max_linear_mps``] and ``|ω|`` to ``max_angular_radps``
   (``clamped``).
5. ``obstacle`` — a LiDAR return closer than ``footprint_radius_m + stop_margin_m`` to the robot
   centre (``base_footprint``) lies within ``±ahead_half_angle_rad`` of the direction of travel
   (forward for v > 0, backward for v < 0) → v = 0; rotating in place stays allowed (the footprint is
   a circle), and driving away from the obstacle too.

Whatever the inputs, the output satisfies ``min_linear ≤ v ≤ max_linear`` and ``|ω| ≤ max_angular``,
both finite (property-tested with hypothesis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .scan import ScanData, classify_beams, scan_to_points


@dataclass(frozen=True)
class SafetyConfig:
    """Safety filter limits (TurtleBot3 burger)."""

    max_linear_mps: float = 0.22  # forward speed limit [m/s]
    min_linear_mps: float = -0.22  # reverse speed limit (≤ 0) [m/s]
    max_angular_radps: float = 2.84  # yaw rate limit [rad/s]
    footprint_radius_m: float = 0.11  # robot footprint bounding circle [m]
    stop_margin_m: float = 0.10  # extra distance at which a return stops the robot [m]
    ahead_half_angle_rad: float = math.pi / 2  # half-width of the "ahead" sector [rad]
    input_timeout_s: float = 0.5  # policy inputs older than this stop the robot [s]
    scan_timeout_s: float = 0.5  # scans older than this stop the robot [s]
    sensor_offset_xy_yaw: tuple[float, float, float] = (-0.032, 0.0, 0.0)  # base_scan in base_footprint

    def __post_init__(self) -> None:
        vals = {k: getattr(self, k) for k in ("max_linear_mps", "min_linear_mps", "max_angular_radps",
                                              "footprint_radius_m", "stop_margin_m", "ahead_half_angle_rad",
                                              "input_timeout_s", "scan_timeout_s")}
        for k, v in vals.items():
            if not math.isfinite(v):
                raise ConfigError(f"SafetyConfig: field '{k}' must be finite, got {v!r}")
        if self.max_linear_mps < 0 or self.min_linear_mps > 0 or self.max_angular_radps < 0:
            raise ConfigError(
                f"SafetyConfig: need max_linear_mps ≥ 0 ≥ min_linear_mps and max_angular_radps ≥ 0, got "
                f"{self.max_linear_mps}, {self.min_linear_mps}, {self.max_angular_radps}"
            )
        for k in ("footprint_radius_m", "stop_margin_m", "input_timeout_s", "scan_timeout_s"):
            if vals[k] < 0:
                raise ConfigError(f"SafetyConfig: field '{k}' must be ≥ 0, got {vals[k]!r}")


class SafetyFilter:
    """Stateless command filter (see module doc)."""

    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()

    def nearest_ahead_m(self, scan: ScanData, direction: float) -> float:
        """Distance [m] from the robot centre to the nearest return in the sector around ``direction``
        (+1 forward, -1 backward); ``inf`` if none."""
        cfg = self.config
        pts = scan_to_points(scan, (0.0, 0.0, 0.0), cfg.sensor_offset_xy_yaw).points_xy
        if len(pts) == 0:
            return math.inf
        d = np.hypot(pts[:, 0], pts[:, 1])
        bearing = np.arctan2(pts[:, 1], pts[:, 0] * direction)
        ahead = np.abs(bearing) <= cfg.ahead_half_angle_rad
        return float(d[ahead].min()) if ahead.any() else math.inf

    def filter(self, cmd_v: float, cmd_w: float, scan: ScanData | None, now_ns: int,
               last_input_ns: int) -> tuple[float, float, str]:
        """Filter one command.

        Args:
            cmd_v / cmd_w: requested linear [m/s] and angular [rad/s] velocity (base frame).
            scan: the newest scan (None if none yet).
            now_ns: current time [ns] (sim or wall clock, same clock as the stamps).
            last_input_ns: stamp of the newest input the command was computed from [ns].
        Returns:
            (v [m/s], ω [rad/s], reason) — reason ∈ {'ok', 'clamped', 'invalid_command', 'stale_input',
            'no_scan', 'stale_scan', 'bad_scan', 'obstacle'}.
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
            near = self.nearest_ahead_m(scan, 1.0 if vc > 0 else -1.0)
            if near < cfg.footprint_radius_m + cfg.stop_margin_m:
                return 0.0, wc, "obstacle"
        return vc, wc, reason
