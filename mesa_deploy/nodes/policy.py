"""policy node: MeSA (``mesa-tb3``) on the localised robot, tracked humans and sub-goal → safe ``cmd_vel``.

Subscribes ``amcl_pose``, ``humans``, ``subgoal`` and ``scan`` (joined on their common stamp: all four
derive from one scan) and ``odom`` (newest: the robot's forward speed). Each complete set gives one
decision (:mod:`mesa_deploy.policy.stack_policy`) published on ``cmd_vel`` — Twist on Humble,
TwistStamped (stamped with the scan's time) on Jazzy.

Outside ``--lockstep`` a watchdog publishes a stop every ``--watchdog-period`` seconds while the
newest decision is older than ``input_timeout_s − watchdog_period`` (the safety filter's stale-input
rule on wall time): it checks once per period, so the first stop leaves at most ``input_timeout_s``
(0.5 s) after the last complete input set, not one period later. A robot whose pipeline stalls (a
node killed, samples lost) stops within 0.5 s; measured in docs/reliability.md. A stop for stale inputs
holds until an input set stamped after it arrives (:meth:`PolicyNode.hold`): a set that was already under
way does not drive the robot between two stops. While the newest
decision is fresh, the same thread re-sends it once per period: the robot-side watchdog's 0.3 s
timeout must not fire between two decisions of a slow LiDAR (LDS-01 at 5 Hz leaves 0.2 s between
scans, and a loaded computer more), so the watchdog stops the robot only when this node or the link
is gone, not when the pipeline is merely slower than 3.3 Hz. In lockstep the sim
waits for each command instead. If this node itself dies, the robot-side watchdog stops the robot
(``robot_side/mesa_cmd_watchdog``: no command for 0.3 s → zero; the sim models it, ``--watchdog``): the
TurtleBot3 firmware alone keeps the last command. ``--cmd-topic`` names the topic the command goes
on (robot mode: the watchdog's input, ``mesa/cmd_vel``).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import sys
import time

import numpy as np

from ..bus.messages import (
    CmdVel,
    LaserScan,
    Odometry,
    PointStamped,
    PoseStamped,
    PoseWithCovarianceStamped,
    TrackedHumans,
)
from ..bus.stamp_tag import stamp_attachment
from ..bus.topics import Topic, key_for
from ..nav.behavior import BehaviorConfig
from ..nav.safety import SafetyConfig
from ..policy.stack_policy import PolicyCore, crowd_state, load_policy_network
from ..robot_description import safety_limits
from .base import StampedNode
from .behavior_node import BehaviorWiring
from .convert import humans_arrays, pose_to_xy_yaw, scan_data


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--checkpoint",
        default=None,
        help="policy checkpoint (default: the mesa-tb3 model), or 'straight-line' (no network)",
    )
    p.add_argument(
        "--head", action="store_true", help="use MeSA's one-pass policy head instead of the lookahead"
    )
    p.add_argument(
        "--watchdog-period", type=float, default=0.1, help="stop-command period when inputs are stale [s]"
    )
    p.add_argument("--warm-humans", type=int, default=20,
                   help="trace the network for 1..N tracked humans at start-up (no first-trace delay later)")  # fmt: skip
    p.add_argument("--input-timeout", type=float, default=SafetyConfig.input_timeout_s,
                   help="inputs older than this stop the robot [s]")  # fmt: skip
    p.add_argument("--threads", type=int, default=1,
                   help="torch intra-op threads for the network (default 1: the nodes share the cores)")  # fmt: skip
    p.add_argument("--movement-time-allowance", type=float, default=BehaviorConfig.movement_time_allowance_s,
                   help="behaviour: no progress when the robot moved < --required-movement-radius in this time "
                        "(Nav2 SimpleProgressChecker) [s]")  # fmt: skip
    p.add_argument("--required-movement-radius", type=float, default=BehaviorConfig.required_movement_radius_m,
                   help="behaviour: progress radius (Nav2 SimpleProgressChecker) [m]")  # fmt: skip
    p.add_argument("--max-recoveries", type=int, default=BehaviorConfig.max_recoveries,
                   help="behaviour: recoveries without progress before giving up (Nav2 number_of_retries)")  # fmt: skip
    p.add_argument("--cmd-topic", default="cmd_vel",
                   help="topic of the command (robot mode: the robot-side watchdog's input, mesa/cmd_vel)")  # fmt: skip


def cmd_topic(row: Topic, name: str) -> Topic:
    """The ``cmd_vel`` row (its type and QoS) under the name ``name`` (ConfigError for a bad name)."""
    key_for(name)  # validates the ROS name
    return dataclasses.replace(row, name=name.strip("/"))


class PolicyNode(StampedNode):
    name = "policy"
    inputs = ("amcl_pose", "humans", "subgoal", "scan")
    add_arguments = staticmethod(add_arguments)

    def setup(self) -> None:
        ctx, a = self.ctx, self.args
        torch_threads(a.threads)
        net, desc = load_policy_network(a.checkpoint)
        self.core = PolicyCore(
            net,
            mode="head" if a.head else "lookahead",
            safety=SafetyConfig(input_timeout_s=a.input_timeout, scan_timeout_s=a.input_timeout,
                                **safety_limits(a.robot)),
        )  # fmt: skip
        t0 = time.perf_counter()
        self.core.warm(range(1, a.warm_humans + 1))
        ctx.health.values["warm_ms"] = round((time.perf_counter() - t0) * 1e3)
        self.cmd = ctx.bus.publisher(cmd_topic(ctx.bus.topic("cmd_vel"), a.cmd_topic))
        self.v, self.odom_ns = 0.0, 0
        self.decisions = self.stops = self.resends = 0
        self.compute_ms = 0.0
        self.last_cmd: tuple | None = None  # (send, record) of the newest decision
        self.last_stamp_ns: int | None = None  # its input stamp (the watchdog judges its age)
        self.sent_ns = 0
        # stamp-clock time of the first stop for stale inputs (None: not stopped for staleness); see hold()
        self.stale_since_ns: int | None = None
        self.reasons: dict[str, int] = {}
        self.mode, self.transitions = "-", 0
        ctx.health.values["policy"] = desc
        bcfg = BehaviorConfig(
            movement_time_allowance_s=a.movement_time_allowance,
            required_movement_radius_m=a.required_movement_radius,
            max_recoveries=a.max_recoveries,
        )
        self.behavior = BehaviorWiring(
            ctx.publish_diag, ctx.log, self.core.safety.config.sensor_offset_xy_yaw, bcfg
        )
        ctx.log(f"policy {desc}; behaviour layer on (nav.behavior)")
        ctx.at_exit.append(
            lambda: self.cmd.publish(CmdVel(0.0, 0.0, time.time_ns()))
        )  # leave the robot stopped
        self.subscribe("odom", self.on_odom, stamped=True)
        self.subscribe("goal_pose", self.on_goal)
        self.subscribe("diagnostics", self.behavior.on_diagnostics)
        if not self.lockstep:
            # checked once per period: stopping at age > timeout − period puts the first stop at most
            # `input_timeout` after the newest decision's data (else it could be up to one period later)
            self.stale_after_s = max(0.0, a.input_timeout - a.watchdog_period)
            self.resend_s = (
                0.9 * a.watchdog_period
            )  # a decision older than one period is re-sent at the next check
            self.every(a.watchdog_period, self.watchdog, "watchdog")

    def now_ns(self, stamp_ns: int) -> int:
        """ "Now" for the safety filter's stale-input rule: the newest stamp this node has (odometry comes
        straight from the robot; the joined set went through the pipeline) and, outside lockstep, the stamp
        clock (:class:`~.sync.StampClock`), so a set delayed past the input timeout stops the robot."""
        now = max(stamp_ns, self.odom_ns)
        if not self.lockstep:
            now = max(now, self.clock.now_ns() or 0)
        return now

    def on_inputs(self, got: dict, stamp_ns: int) -> list:
        ctx, core = self.ctx, self.core
        pose: PoseWithCovarianceStamped = got["amcl_pose"]
        humans: TrackedHumans = got["humans"]
        sub: PointStamped = got["subgoal"]
        scan: LaserScan = got["scan"]
        t0 = time.perf_counter()
        _, pos, vel, rad = humans_arrays(humans)
        subgoal = np.array([sub.point_m.x, sub.point_m.y])
        cs = crowd_state(pose_to_xy_yaw(pose.pose), self.v, subgoal, pos, vel, rad)
        # the answered scan's stamp rides along as an attachment (Humble's Twist has none): the
        # lockstep sim pairs by it (mesa_deploy.bus.stamp_tag)
        send = functools.partial(self.cmd.publish, attachment=stamp_attachment(stamp_ns))
        try:
            sd = scan_data(scan)
            d = core.decide(cs, sd, self.now_ns(stamp_ns), stamp_ns)
            # the behaviour layer (nodes/behavior_node.py): a recovery overrides the policy's command,
            # through the same safety filter
            b = self.behavior.step(stamp_ns, pose_to_xy_yaw(pose.pose), subgoal, (d.v_raw_mps, d.w_raw_radps),
                                   d.v_mps, d.reason, pos, rad, sd)  # fmt: skip
            v_out, w_out = d.v_mps, d.w_radps
            if b.command is not None and d.reason != "invalid_input":
                v_out, w_out, _ = core.safety.filter(b.command[0], b.command[1], sd, stamp_ns, stamp_ns)
            if d.reason in ("stale_input", "stale_scan"):
                self.stopped_stale()
            if self.hold(stamp_ns) and (v_out != 0.0 or w_out != 0.0):
                v_out, w_out = 0.0, 0.0
                self.reasons["stale_hold"] = self.reasons.get("stale_hold", 0) + 1
        except Exception as exc:  # noqa: BLE001  # never leave the robot (or the lockstep sim) without an answer
            self.reasons["error"] = self.reasons.get("error", 0) + 1
            ctx.health.error(f"policy error, stopping: {type(exc).__name__}: {exc}")
            ctx.log(f"policy error at stamp {stamp_ns}, stopping: {type(exc).__name__}: {exc}")
            return [self.send(send, CmdVel(0.0, 0.0, stamp_ns))]
        rec = CmdVel(v_mps=v_out, w_radps=w_out, stamp_ns=stamp_ns)
        answer = [self.send(send, rec)]
        self.sent_ns = time.monotonic_ns()
        self.last_cmd, self.last_stamp_ns = (send, rec), stamp_ns
        self.decisions += 1
        self.compute_ms = round((time.perf_counter() - t0) * 1e3, 2)
        self.reasons[d.reason] = self.reasons.get(d.reason, 0) + 1
        self.mode, self.transitions = b.mode.name, len(self.behavior.machine.transitions)
        if b.give_up:
            ctx.health.error(f"gave up: {b.give_up}")
        elif b.command is not None:
            ctx.health.warn(f"recovering: {self.behavior.machine.status()}")
        else:
            ctx.health.ok("driving")
        return answer

    def health_values(self) -> dict:
        return {"decisions": self.decisions, "compute_ms": self.compute_ms, "stops": self.stops,
                "resends": self.resends, "behavior": self.mode, "behavior_transitions": self.transitions,
                **{f"safety/{k}": v for k, v in self.reasons.items()}}  # fmt: skip

    def stopped_stale(self) -> None:
        """A stop for stale inputs went out (watchdog or decision): hold it from now (:meth:`hold`)."""
        if not self.lockstep and self.stale_since_ns is None:
            self.stale_since_ns = self.clock.now_ns()

    def hold(self, stamp_ns: int) -> bool:
        """True while a stop for stale inputs holds: until an input set stamped after its first stop.

        The watchdog judges the newest decided set's age, and a latency spike (the sim or a node starved
        of CPU, such as a restarted process starting up) can take it past the stale threshold while a newer
        set is already on its way or waiting for its last input. That set was captured before the stop:
        sending it would drive between two stops while the pipeline's inputs are stale. Only data stamped
        after the stop (the pipeline produced it since) lets the robot move again; a live pipeline delivers
        it one latency and at most one scan period later, so the hold cannot keep it stopped."""
        if self.stale_since_ns is None:
            return False
        if stamp_ns > self.stale_since_ns:
            self.stale_since_ns = None
            return False
        return True

    def watchdog(self) -> None:
        """Outside lockstep, every ``--watchdog-period``: stop while the newest decision's data (its own stamp,
        on the stamp clock) is older than ``input_timeout − period``; else re-send it (module docstring)."""
        now_ns = time.monotonic_ns()
        age_s = self.clock.age_s(self.last_stamp_ns) if self.last_stamp_ns is not None else math.inf
        if age_s > self.stale_after_s:
            self.cmd.publish(CmdVel(0.0, 0.0, time.time_ns()))
            self.stopped_stale()
            self.stops += 1
            self.ctx.health.values["stops"] = self.stops
            self.ctx.health.warn("inputs stale: stopping")
        elif self.last_cmd is not None and (now_ns - self.sent_ns) * 1e-9 >= self.resend_s:
            send, rec = self.last_cmd  # fresh decision, no newer one yet: keep the robot-side watchdog fed
            send(rec)
            self.sent_ns = now_ns
            self.resends += 1

    def on_odom(self, o: Odometry) -> None:
        self.v = float(o.linear_mps.x)
        self.odom_ns = max(self.odom_ns, int(o.stamp_ns))

    def on_goal(self, g: PoseStamped) -> None:
        self.behavior.reset(f"new goal ({g.pose.position_m.x:.2f}, {g.pose.position_m.y:.2f})")


def torch_threads(n: int = 1) -> None:
    """``n`` intra-op threads (default one: seven processes share the machine's cores)."""
    import torch

    if n < 1:
        from ..errors import ConfigError

        raise ConfigError(f"policy: --threads must be >= 1, got {n}")
    torch.set_num_threads(n)


setup, main = PolicyNode.start, PolicyNode.main  # the node-module contract (nodes/runtime.py)


if __name__ == "__main__":
    sys.exit(main())
