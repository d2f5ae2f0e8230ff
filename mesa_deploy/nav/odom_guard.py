"""Odometry guard: the gate a node puts on its odometry stream (drops what cannot be used, absorbs jumps).

Pure numpy; the node (:mod:`mesa_deploy.nodes.localization`) feeds it the raw ``odom`` pose and stamp.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..se2 import compose, inverse, wrap


@dataclass(frozen=True)
class OdomGuardConfig:
    """Plausibility bound of one odometry increment (TurtleBot3 burger: 0.22 m/s, 2.84 rad/s).

    An increment over ``Δt`` is a *jump* when it moves more than ``max_speed_mps · Δt + slack_m`` or
    turns more than ``max_yaw_rate_radps · Δt + slack_rad``. The bounds are ~2× the robot's limits
    (wheel slip, odometry noise and stamp jitter must not trip it); a 5 m teleport over one 0.1 s step
    is ~100× over.
    """

    max_speed_mps: float = 0.5  # [m/s]
    max_yaw_rate_radps: float = 6.0  # [rad/s]
    slack_m: float = 0.05  # [m]
    slack_rad: float = 0.2  # [rad]


class OdomGuard:
    """Gate for a node's odometry stream: drops what cannot be used, absorbs jumps.

    :meth:`check` takes the raw ``odom`` pose (3,) and its stamp and returns the pose to feed to the
    filter, or None when the sample is dropped:

    * non-finite pose or stamp → dropped (``counts['nonfinite']``);
    * stamp older than the last accepted one → dropped (``counts['stamp_backwards']``);
    * an increment above the :class:`OdomGuardConfig` bound (a teleport, an odometry reset, a wheel
      encoder glitch) → accepted, but the jump is *absorbed*: the guard re-bases its output so that this
      sample maps onto the previous output (zero motion), and every later increment is passed on
      unchanged from there (``counts['jumps']``). A particle filter fed the output therefore skips the
      motion update of that one step instead of moving every particle by the jump; if the robot really
      moved, the sensor update and random-particle recovery find it again.

    :attr:`offset_xy_yaw` is the transform ``output = offset ⊕ raw`` (identity until the first jump): a
    node that publishes ``map → odom`` from the filtered frame composes it with this offset to keep the
    ``odom`` frame of the robot's own ``/odom``.
    """

    COUNTERS = ("accepted", "jumps", "stamp_backwards", "nonfinite")

    def __init__(self, config: OdomGuardConfig | None = None) -> None:
        self.config = config or OdomGuardConfig()
        self.offset_xy_yaw = np.zeros(3)
        self.counts: dict[str, int] = dict.fromkeys(self.COUNTERS, 0)
        self._last: tuple[int, np.ndarray, np.ndarray] | None = None  # (stamp, raw, output)

    def reset(self) -> None:
        """Forget the history (new episode / re-initialised filter); the offset restarts at identity."""
        self.offset_xy_yaw = np.zeros(3)
        self._last = None

    def check(self, stamp_ns: int, odom_xy_yaw: np.ndarray) -> np.ndarray | None:
        raw = np.asarray(odom_xy_yaw, dtype=np.float64).reshape(3)
        if not np.isfinite(raw).all() or not isinstance(stamp_ns, (int, np.integer)):
            self.counts["nonfinite"] += 1
            return None
        stamp = int(stamp_ns)
        if self._last is not None:
            last_stamp, last_raw, last_out = self._last
            if stamp < last_stamp:
                self.counts["stamp_backwards"] += 1
                return None
            dt = (stamp - last_stamp) * 1e-9
            cfg = self.config
            d = math.hypot(raw[0] - last_raw[0], raw[1] - last_raw[1])
            a = abs(wrap(raw[2] - last_raw[2]))
            if d > cfg.max_speed_mps * dt + cfg.slack_m or a > cfg.max_yaw_rate_radps * dt + cfg.slack_rad:
                self.counts["jumps"] += 1
                self.offset_xy_yaw = compose(last_out, inverse(raw))
        out = compose(self.offset_xy_yaw, raw)
        self._last = (stamp, raw, out)
        self.counts["accepted"] += 1
        return out

    def check_record(self, odom: Any) -> Any:
        """:meth:`check` on an odometry record (``stamp_ns`` and a ``pose`` with ``position_m``, ``yaw_rad``
        and ``from_xy_yaw``, as nav_msgs/Odometry of :mod:`mesa_deploy.bus.messages`): the same record with
        the guarded pose, or None (dropped)."""
        p = odom.pose
        out = self.check(odom.stamp_ns, np.array([p.position_m.x, p.position_m.y, p.yaw_rad]))
        if out is None:
            return None
        return dataclasses.replace(odom, pose=p.from_xy_yaw(float(out[0]), float(out[1]), float(out[2])))
