"""``initialpose`` / ``goal_pose`` are applied only when plausible (mesa_deploy.nav.pose_input)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from mesa_deploy.bus import messages as M
from mesa_deploy.nav.map_file import OccupancyMap, load_map
from mesa_deploy.nav.pose_input import PoseInputConfig, check_pose_input
from mesa_deploy.nodes import localization, planner

ROOT = Path(__file__).resolve().parents[2]
S = 1_000_000_000
# the real nodes' setup on a stand-in session (test_fuzz_node_inputs.py: the one seam, everything above is real)
_spec = importlib.util.spec_from_file_location(
    "_fuzz_inputs", Path(__file__).with_name("test_fuzz_node_inputs.py")
)
_fuzz = importlib.util.module_from_spec(_spec)  # type: ignore[arg-type]
_spec.loader.exec_module(_fuzz)  # type: ignore[union-attr]
node_context = _fuzz.node_context


@pytest.fixture(scope="module")
def grid() -> OccupancyMap:
    return load_map(ROOT / "maps" / "corridor.yaml")


def _cells(grid: OccupancyMap, value: int) -> np.ndarray:
    rc = np.argwhere(grid.data == value)[len(np.argwhere(grid.data == value)) // 2]
    return grid.cell_to_world(rc)


def test_the_validator_names_each_reason(grid):
    free, wall = _cells(grid, 0), _cells(grid, 100)
    ok = {
        "frame_id": "map",
        "x_m": free[0],
        "y_m": free[1],
        "yaw_rad": 0.3,
        "newest_ns": 20 * S,
        "grid": grid,
    }
    assert check_pose_input("initialpose", stamp_ns=20 * S, **ok) == ""
    assert check_pose_input("goal_pose", stamp_ns=20 * S, **ok) == ""
    assert "not set" in check_pose_input("initialpose", stamp_ns=0, **ok)
    assert "older" in check_pose_input("initialpose", stamp_ns=9 * S, **{**ok, "newest_ns": 40 * S})
    assert (
        check_pose_input("goal_pose", stamp_ns=1 * S, **{**ok, "newest_ns": 40 * S}) == ""
    )  # goals do not age
    assert "ahead" in check_pose_input("goal_pose", stamp_ns=26 * S, **ok)
    assert "frame 'odom'" in check_pose_input("goal_pose", stamp_ns=20 * S, **{**ok, "frame_id": "odom"})
    for bad in ({"x_m": math.nan}, {"y_m": math.inf}, {"yaw_rad": math.nan}):
        assert "not finite" in check_pose_input("initialpose", stamp_ns=20 * S, **{**ok, **bad})
    assert "outside the map" in check_pose_input("goal_pose", stamp_ns=20 * S, **{**ok, "x_m": -1e3})
    assert "occupied" in check_pose_input(
        "goal_pose", stamp_ns=20 * S, **{**ok, "x_m": wall[0], "y_m": wall[1]}
    )
    # before any data (the sim's first episode starts at stamp 0) only the pose itself is checked
    assert check_pose_input("initialpose", stamp_ns=0, **{**ok, "newest_ns": None}) == ""
    with pytest.raises(ValueError, match="max_age_s"):
        PoseInputConfig(max_age_s=math.nan)


def _pose(stamp_ns: int, x: float, y: float, frame: str = "map") -> M.PoseStamped:
    return M.PoseStamped(stamp_ns=stamp_ns, frame_id=frame, pose=M.Pose.from_xy_yaw(x, y, 0.0))


def test_the_planner_and_localization_refuse_implausible_inputs(grid):
    wall = _cells(grid, 100)
    ctx, session = node_context(planner, "planner", [])
    for g in (
        _pose(5 * S, 6.0, 0.0, "odom"),
        _pose(5 * S, float(wall[0]), float(wall[1])),
        _pose(5 * S, math.nan, 0.0),
    ):
        session.deliver("goal_pose", M.encode(g))
    assert ctx.health.values["refused/goal_pose"] == 3 and "goal" not in ctx.health.values
    session.deliver("goal_pose", M.encode(_pose(5 * S, 6.0, 0.0)))
    assert ctx.health.values["goal"] == "6.00,0.00" and ctx.health.values["refused/goal_pose"] == 3
    ctx, session = node_context(
        localization, "localization", ["--min-particles", "100", "--max-particles", "200"]
    )
    cov = np.eye(6).ravel() * 0.01
    for x, frame in ((math.inf, "map"), (3.0, "base_link"), (-500.0, "map")):
        p = M.PoseWithCovarianceStamped(
            stamp_ns=5 * S, frame_id=frame, pose=M.Pose.from_xy_yaw(x, 0.0, 0.0), covariance=cov
        )
        session.deliver("initialpose", M.encode(p))
    assert ctx.health.values["refused/initialpose"] == 3
