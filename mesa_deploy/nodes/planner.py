"""planner node: global path (Dijkstra on the inflated map) and the sub-goal ahead on it (paper Alg. 1).

Subscribes ``map`` (once), ``goal_pose`` and ``amcl_pose``. For every pose it advances the robot along
the path (:class:`mesa_deploy.nav.subgoal.Navigator`, replanning on a new goal, deviation or a blocked
path) and publishes ``subgoal`` (PointStamped, map frame, the pose's stamp) and, whenever the path was
(re)computed, ``plan``. When planning fails (:class:`~mesa_deploy.errors.PlanningError`) the node reports
it in its diagnostics and publishes the robot's own position as the sub-goal, so the robot stops there
instead of following a stale path; the value ``plan_error`` of its diagnostics status (published at once
when it changes) names the failure for the behaviour layer: ``goal in an obstacle``, ``no path to
goal``, ``goal outside the map``, ``start in an obstacle`` (usually a lost localisation) or
``start outside the map``.

Replan requests come from the behaviour layer (:mod:`.behavior_node`): a ``policy/behavior`` status on
``diagnostics`` with ``replan`` = ``clear`` makes the first pose stamped ``REPLAN_DELAY_S`` (0.5 s) or
more after the request replan with its ``people`` as temporary cost (a fixed sim-time delay, so a
lockstep run replans at the same step whenever the request arrives) (:meth:`~mesa_deploy.nav.subgoal.Navigator.request_replan`). Every replan and every change of the
planning error is one line in the node's log.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..bus.messages import DiagnosticArray, Path, PointStamped, PoseStamped, Vec3
from ..errors import PlanningError
from ..nav.costmap import InflationConfig, inflate
from ..nav.planner import GoalOccupied, GoalOutsideMap, StartOccupied, StartOutsideMap, Unreachable
from ..nav.pose_input import check_pose_input
from ..nav.subgoal import Navigator, SubgoalConfig
from .base import StampedNode
from .behavior_node import REPLAN_DELAY_S, STATUS_NAME, parse_people, stamp_value
from .convert import grid_from_record, pose_to_xy_yaw


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--lookahead", type=float, default=SubgoalConfig.lookahead_m,
                   help="longest sub-goal distance along the path (shorter when the line of sight needs it) [m]")  # fmt: skip
    p.add_argument("--robot-radius", type=float, default=InflationConfig.robot_radius_m,
                   help="footprint radius for inflation [m]")  # fmt: skip
    p.add_argument("--goal", type=float, nargs=2, default=None, metavar=("X", "Y"),
                   help="initial goal in the map frame (else wait for goal_pose)")  # fmt: skip


def path_record(stamp_ns: int, points_xy: np.ndarray) -> Path:
    """(N, 2) path → nav_msgs/Path with each pose facing the next point."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    d = np.zeros_like(pts)
    if len(pts) > 1:
        d[:-1] = pts[1:] - pts[:-1]
        d[-1] = d[-2]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    rows = np.zeros((len(pts), 7))
    rows[:, :2] = pts
    rows[:, 5], rows[:, 6] = np.sin(0.5 * yaw), np.cos(0.5 * yaw)
    return Path(stamp_ns=stamp_ns, frame_id="map", poses=rows)


PLAN_ERRORS = ((GoalOccupied, "goal in an obstacle"), (Unreachable, "no path to goal"),
               (GoalOutsideMap, "goal outside the map"), (StartOccupied, "start in an obstacle"),
               (StartOutsideMap, "start outside the map"))  # fmt: skip


def plan_error_reason(exc: PlanningError) -> str:
    """The behaviour layer's give-up reason for a planning failure."""
    for cls, reason in PLAN_ERRORS:
        if isinstance(exc, cls):
            return reason
    return f"planning failed: {exc}"


class PlannerNode(StampedNode):
    name = "planner"
    inputs = ("amcl_pose",)
    outputs = ("subgoal", "plan")
    add_arguments = staticmethod(add_arguments)

    def setup(self) -> None:
        ctx = self.ctx
        self.grid = grid_from_record(ctx.wait_for_map())
        costmap = inflate(self.grid, InflationConfig(robot_radius_m=self.args.robot_radius))
        self.nav = Navigator(costmap, SubgoalConfig(lookahead_m=self.args.lookahead))
        if self.args.goal is not None:
            self.nav.set_goal(np.array(self.args.goal))
        self.newest_ns: int | None = None  # newest pose stamp handled (goal_pose plausibility)
        self.counts = {"replans": 0, "failures": 0}
        self.last_subgoal: np.ndarray | None = None
        self.plan_error, self.request_ns = "", 0
        self.requests: list[
            tuple[int, np.ndarray, np.ndarray, str]
        ] = []  # (apply at stamp, people, radii, why)
        ctx.health.values["plan_error"] = ""
        self.subscribe("goal_pose", self.on_goal)
        self.subscribe("diagnostics", self.on_diag)
        if self.nav.goal_xy is None:
            ctx.health.warn("waiting for goal_pose")

    def set_plan_error(self, reason: str, detail: str, stamp_ns: int) -> None:
        if reason != self.plan_error:
            self.plan_error = reason
            self.ctx.health.values["plan_error"] = reason
            self.ctx.log(
                f"planning failed at stamp {stamp_ns}: {detail}" if reason else "planning works again"
            )
            self.ctx.publish_diagnostics(
                stamp_ns
            )  # at once: the behaviour layer gives up on a persistent error

    def on_inputs(self, got: dict, stamp_ns: int) -> list | None:
        if self.nav.goal_xy is None:
            return None
        ctx, nav = self.ctx, self.nav
        xy = pose_to_xy_yaw(got["amcl_pose"].pose)[:2]
        answers = []
        while self.requests and stamp_ns >= self.requests[0][0]:
            _, people, radius, why = self.requests.pop(0)
            nav.request_replan(people, radius, reason=why)
        try:
            step = nav.update(xy)
        except PlanningError as exc:
            self.counts["failures"] += 1
            ctx.health.error(f"planning failed: {exc}")
            self.set_plan_error(plan_error_reason(exc), str(exc), stamp_ns)
            sub = xy
        except Exception as exc:  # noqa: BLE001  # a bug must not stall the pipeline: keep the last sub-goal
            self.counts["failures"] += 1
            ctx.health.error(f"planner error: {type(exc).__name__}: {exc}")
            sub = self.last_subgoal if self.last_subgoal is not None else xy
        else:
            sub = step.subgoal_xy
            self.set_plan_error("", "", stamp_ns)
            if step.replanned:
                self.counts["replans"] += 1
                ctx.log(f"replanned ({step.replanned}) at stamp {stamp_ns} from ({xy[0]:.2f}, {xy[1]:.2f}): "
                        f"{step.plan.length_m:.2f} m")  # fmt: skip
                answers.append(
                    self.send(self.pub["plan"].publish, path_record(stamp_ns, step.plan.points_xy))
                )
            ctx.health.values.update(progress_m=round(step.progress_m, 3), remaining_m=round(step.remaining_m, 3),
                                     reached=step.reached, last_replan=step.replanned or "-")  # fmt: skip
            ctx.health.ok("goal reached" if step.reached else "following path")
        self.last_subgoal = sub
        rec = PointStamped(stamp_ns=stamp_ns, frame_id="map", point_m=Vec3(float(sub[0]), float(sub[1]), 0.0))
        answers.append(self.send(self.pub["subgoal"].publish, rec))
        return answers

    def health_values(self) -> dict:
        return dict(self.counts)

    def on_goal(self, g: PoseStamped) -> None:
        answered = self.gate.cache.stamp_ns if self.gate is not None else None
        self.newest_ns = max(self.newest_ns or 0, answered or 0) or None
        why = check_pose_input("goal_pose", g.stamp_ns, g.frame_id, g.pose.position_m.x, g.pose.position_m.y,
                               g.pose.yaw_rad, self.newest_ns, self.grid)  # fmt: skip
        if why:  # refused (mesa_deploy.nav.pose_input): counted, said, not applied
            self.ctx.health.values["refused/goal_pose"] = (
                self.ctx.health.values.get("refused/goal_pose", 0) + 1
            )
            self.ctx.log(f"refused {why}")
            return
        self.nav.set_goal(np.array([g.pose.position_m.x, g.pose.position_m.y]))
        self.reset_inputs()
        self.requests.clear()
        self.ctx.health.values["goal"] = f"{g.pose.position_m.x:.2f},{g.pose.position_m.y:.2f}"
        self.ctx.log(f"new goal ({g.pose.position_m.x:.2f}, {g.pose.position_m.y:.2f})")

    def on_diag(self, d: DiagnosticArray) -> None:
        """Replan requests of the behaviour layer, applied REPLAN_DELAY_S after their stamp (module doc)."""
        for st in d.statuses:
            if st.name != STATUS_NAME:
                continue
            v = dict(st.values)
            stamp = stamp_value(v)
            if v.get("replan") and stamp > self.request_ns:  # each request once (retries re-send it)
                self.request_ns = stamp
                people, radius = parse_people(v.get("people", ""))
                self.requests.append((stamp + round(REPLAN_DELAY_S * 1e9), people, radius, v["replan"]))
                self.ctx.log(
                    f"replan '{v['replan']}' requested at stamp {stamp} with {len(people)} people as cost"
                )


setup, main = PlannerNode.start, PlannerNode.main  # the node-module contract (nodes/runtime.py)


if __name__ == "__main__":
    sys.exit(main())
