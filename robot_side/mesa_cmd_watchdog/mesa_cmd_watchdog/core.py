"""The watchdog's rule, free of ROS: relay, clamp, stop on silence, and the status it reports.

Why it exists: the ROS 2 TurtleBot3 firmware keeps applying the last ``cmd_vel`` for as long as
``turtlebot3_node`` (on the robot's own computer) keeps its heartbeat going. It zeroes the command
only when that heartbeat is lost for ``HEARTBEAT_TIMEOUT_MS`` = 500 ms (OpenCR
``libraries/turtlebot3_ros2/src/turtlebot3/turtlebot3.cpp``; ``turtlebot3_node`` writes the heartbeat
from a 100 ms wall timer). A laptop that drops off the WiFi, or a stack whose policy process dies,
leaves that heartbeat running, so the robot drives on with its last command. This rule runs on the
robot, next to the firmware: a command older than ``timeout_s`` is replaced by a stop.

Times are seconds on a monotonic clock chosen by the caller (the node uses the steady clock, never
sim time).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Limits:
    """Velocity limits applied to every relayed command (symmetric: ``|v| <= max_linear_mps``)."""

    max_linear_mps: float
    max_angular_radps: float

    def __post_init__(self) -> None:
        for name in ("max_linear_mps", "max_angular_radps"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


# The firmware's own clamps (OpenCR turtlebot3_ros2, turtlebot3.cpp, TurtleBot3Core::begin):
#   max_linear = wheel_radius * 2 pi * motor_rpm / 60, max_angular = max_linear / turning_radius.
# burger: 0.033 m, 61 rpm, turning radius 0.080 m -> 0.2108 m/s, 2.635 rad/s
# waffle / waffle_pi: 0.033 m, 77 rpm, turning radius 0.1435 m -> 0.2661 m/s, 1.854 rad/s
# The defaults sit just inside them, so what the watchdog relays is what the wheels do.
MODEL_LIMITS: dict[str, Limits] = {
    "burger": Limits(0.21, 2.63),
    "waffle": Limits(0.26, 1.85),
    "waffle_pi": Limits(0.26, 1.85),
}


@dataclass(frozen=True)
class WatchdogConfig:
    """``timeout_s``: a command older than this is replaced by a stop [s]; ``stop_repeats``: how many
    zero commands are sent at each stop (one per check period, so a single lost sample does not keep
    the robot moving); ``limits``: the clamp."""

    timeout_s: float = 0.3
    limits: Limits = MODEL_LIMITS["burger"]
    stop_repeats: int = 3

    def __post_init__(self) -> None:
        if not (
            isinstance(self.timeout_s, (int, float)) and math.isfinite(self.timeout_s) and self.timeout_s > 0
        ):
            raise ValueError(f"timeout_s must be a finite number > 0, got {self.timeout_s!r}")
        if not (isinstance(self.stop_repeats, int) and self.stop_repeats >= 1):
            raise ValueError(f"stop_repeats must be an integer >= 1, got {self.stop_repeats!r}")


def limits_for(model: str) -> Limits:
    """The default limits of a TurtleBot3 model (``burger``, ``waffle``, ``waffle_pi``)."""
    try:
        return MODEL_LIMITS[model.lower()]
    except KeyError:
        raise ValueError(f"model must be one of {sorted(MODEL_LIMITS)}, got {model!r}") from None


class Level(enum.IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels used here."""

    OK = 0
    WARN = 1
    STALE = 3


class CmdWatchdog:
    """Relay with clamp and silence timeout.

    ``command(v, w, now)`` returns what to publish for an incoming command; ``tick(now)`` returns a
    stop to publish when the newest command is older than the timeout (``stop_repeats`` times, then
    nothing until the next command), else None; ``shutdown()`` is the stop sent on exit. Before the
    first command the watchdog publishes nothing (another ``cmd_vel`` source, e.g. teleop, is not
    disturbed while the stack is not running).
    """

    def __init__(self, cfg: WatchdogConfig | None = None) -> None:
        self.cfg = cfg or WatchdogConfig()
        self.received = 0  # commands relayed
        self.clamped = 0  # of them, changed by the clamp
        self.rejected = 0  # non-finite commands, relayed as a stop
        self.timeouts = 0  # stops because a moving command went stale
        self._last_rx_s: float | None = None
        self._last_out = (0.0, 0.0)
        self._stops_left = 0
        self._warn_since_report = False

    def command(self, v_mps: float, w_radps: float, now_s: float) -> tuple[float, float]:
        """The clamped command to relay now (a non-finite component makes it a stop)."""
        self.received += 1
        self._last_rx_s = now_s
        self._stops_left = self.cfg.stop_repeats
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            self.rejected += 1
            self._warn_since_report = True
            out = (0.0, 0.0)
        else:
            lim = self.cfg.limits
            out = (_clamp(v_mps, lim.max_linear_mps), _clamp(w_radps, lim.max_angular_radps))
            if out != (v_mps, w_radps):
                self.clamped += 1
                self._warn_since_report = True
        self._last_out = out
        return out

    def stale(self, now_s: float) -> bool:
        """No command yet, or the newest is older than the timeout."""
        return self._last_rx_s is None or now_s - self._last_rx_s > self.cfg.timeout_s

    def tick(self, now_s: float) -> tuple[float, float] | None:
        """A stop to publish now, or None. Call it at least every ``timeout_s / 5``."""
        if self._last_rx_s is None or not self.stale(now_s) or self._stops_left <= 0:
            return None
        if self._stops_left == self.cfg.stop_repeats and self._last_out != (0.0, 0.0):
            self.timeouts += 1
        self._stops_left -= 1
        self._last_out = (0.0, 0.0)
        return 0.0, 0.0

    def shutdown(self) -> tuple[float, float]:
        """The command sent when the watchdog exits: a stop."""
        self._last_out = (0.0, 0.0)
        return 0.0, 0.0

    def age_s(self, now_s: float) -> float | None:
        """Seconds since the newest command; None before the first."""
        return None if self._last_rx_s is None else now_s - self._last_rx_s

    def status(self, now_s: float) -> tuple[Level, str, dict[str, str]]:
        """(level, message, values) for /diagnostics; clears the "clamped or rejected since the last
        report" flag that makes a fresh stream WARN."""
        age = self.age_s(now_s)
        if age is None:
            level, msg = Level.STALE, "no command received yet"
        elif age > self.cfg.timeout_s:
            level, msg = (
                Level.STALE,
                f"no command for {age:.2f} s (timeout {self.cfg.timeout_s:g} s): robot stopped",
            )
        elif self._warn_since_report:
            level, msg = Level.WARN, "commands relayed; some clamped to the limits or rejected (non-finite)"
        else:
            level, msg = Level.OK, "commands relayed"
        self._warn_since_report = False
        lim = self.cfg.limits
        values = {
            "commands": str(self.received),
            "clamped": str(self.clamped),
            "rejected": str(self.rejected),
            "timeouts": str(self.timeouts),
            "last_command_age_s": "none" if age is None else f"{age:.3f}",
            "timeout_s": f"{self.cfg.timeout_s:g}",
            "max_linear_mps": f"{lim.max_linear_mps:g}",
            "max_angular_radps": f"{lim.max_angular_radps:g}",
        }
        return level, msg, values


def _clamp(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))
