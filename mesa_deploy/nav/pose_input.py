"""Validation of the operator's pose inputs: ``initialpose`` (re-localise) and ``goal_pose`` (navigate).

Either one redirects the robot, so a node applies one only when it is plausible (:func:`check_pose_input`):

* once the node has seen the stack's data (``newest_ns``), the stamp is set (not 0) and not more than
  ``max_future_s`` ahead of the newest stamp it has (RViz stamps both with the current time); an
  ``initialpose`` is also at most ``max_age_s`` older (a pose estimate of long ago is wrong now; a goal
  stays a goal, and the launcher re-sends the episode's goal to a restarted planner). Before any data
  a zero stamp is accepted: the sim's first episode starts at stamp 0;
* the frame is ``map`` (a goal or pose in ``odom`` or ``base_link`` would be read as a map pose);
* position and heading are finite;
* the position lies on the map and not in an occupied cell (an initial pose in a wall makes the
  filter's particles all wrong; a goal there is unreachable). Unknown cells are refused for a goal
  (nothing can be planned through them) and accepted for an initial pose (the sensor may see more).

A refused input is dropped and counted by the node, with the reason in its diagnostics and log.
Pure: no bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .map_file import OCCUPIED_MIN, OccupancyMap

NS = 1_000_000_000


@dataclass(frozen=True)
class PoseInputConfig:
    """Limits for :func:`check_pose_input`."""

    frame_id: str = "map"
    max_age_s: float = 30.0  # older than the node's newest stamp by more: refused [s]
    max_future_s: float = 5.0  # ahead of it by more: refused (the sim's next episode starts 1 s on) [s]
    occupied_threshold: int = OCCUPIED_MIN  # map values ≥ this are obstacles

    def __post_init__(self) -> None:
        for name in ("max_age_s", "max_future_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"PoseInputConfig: field '{name}' must be a finite number > 0 s, got {v!r}")


def check_pose_input(kind: str, stamp_ns: int, frame_id: str, x_m: float, y_m: float, yaw_rad: float,
                     newest_ns: int | None, grid: OccupancyMap | None,
                     cfg: PoseInputConfig = PoseInputConfig()) -> str:  # fmt: skip
    """``""`` when the ``kind`` (``"initialpose"`` or ``"goal_pose"``) input may be applied, else why not.

    ``newest_ns``: the newest stamp of the stack's data the node has seen (None: none yet, no stamp
    check); ``grid``: the map (None: no map check).
    """
    if newest_ns is not None and int(stamp_ns) <= 0 < int(newest_ns):
        return f"{kind}: stamp {stamp_ns} is not set"
    if newest_ns is not None:
        age_s = (int(newest_ns) - int(stamp_ns)) / NS
        if kind == "initialpose" and age_s > cfg.max_age_s:
            return f"{kind}: stamp {stamp_ns} is {age_s:.1f} s older than the newest data (limit {cfg.max_age_s:g} s)"
        if -age_s > cfg.max_future_s:
            return (f"{kind}: stamp {stamp_ns} is {-age_s:.1f} s ahead of the newest data "
                    f"(limit {cfg.max_future_s:g} s)")  # fmt: skip
    if frame_id.lstrip("/") != cfg.frame_id:
        return f"{kind}: frame {frame_id!r} is not {cfg.frame_id!r}"
    if not all(math.isfinite(float(v)) for v in (x_m, y_m, yaw_rad)):
        return f"{kind}: pose ({x_m}, {y_m}, {yaw_rad}) is not finite"
    if grid is not None:
        rc = grid.world_to_cell(np.array([float(x_m), float(y_m)]))
        if not bool(grid.in_bounds(rc)):
            return f"{kind}: ({x_m:.2f}, {y_m:.2f}) is outside the map"
        value = int(grid.data[int(rc[0]), int(rc[1])])
        if value >= cfg.occupied_threshold:
            return f"{kind}: ({x_m:.2f}, {y_m:.2f}) is in an occupied map cell"
        if value < 0 and kind == "goal_pose":
            return f"{kind}: ({x_m:.2f}, {y_m:.2f}) is in unknown space"
    return ""
