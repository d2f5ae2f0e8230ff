"""sim node: the pybullet world (mesa_deploy.physics) on the bus, standing in for a TurtleBot3.

Publishes per control step ``scan``, ``odom``, ``tf`` (odom → base_footprint), ``clock``,
``ground_truth/pose`` and ``ground_truth/humans``; once ``tf_static`` (base_footprint → base_link →
base_scan); at each episode start ``initialpose`` (the scenario's start pose, as an operator would set
it in RViz) and ``goal_pose``. Subscribes ``cmd_vel``.

Modes:

* ``lockstep`` (default): after publishing step k the sim waits for the ``cmd_vel`` answering it, then
  steps. The message sequence is a function of the seed (tests, evaluation), and the run goes as fast
  as the slowest node allows. A command is paired with the step by the stamp of the scan it answers
  (:mod:`.lockstep`; on Humble the stamp rides as a zenoh attachment, :mod:`mesa_deploy.bus.stamp_tag`):
  duplicates, commands for stamps never published and commands without a stamp are dropped, counted
  (``cmd_duplicates``, ``cmd_unexpected``, ``cmd_unstamped`` in the episode status) and reported on
  stderr. If no answer comes within the adaptive resend timeout (smoothed answer latency + 4
  deviations, at least 50 ms; after 4 resends of a step doubling per resend up to ``--cmd-timeout``:
  a sample lost, a node being restarted) the step's scan and odometry are sent again; every node re-sends its answer
  for a stamp it already handled (:mod:`.sync`). After ``--max-resends`` resends of one step the sim
  gives up: the reason goes to stderr and as an ERROR ``sim/episode`` status (event ``gave_up``) on
  ``diagnostics``, and the node exits 3.
* ``realtime``: steps paced at ``control_period / --realtime-factor`` of wall time with the newest
  command (a factor > 1 is faster than real time); the policy's own watchdog covers stalls.

The robot side is modelled as the documented TurtleBot3 set-up has it (docs/hardware.md):

* **Firmware** (OpenCR ``turtlebot3_ros2``, every mode): ``turtlebot3_node`` writes ``cmd_vel`` to the
  board as integers of 0.01 m/s and 0.01 rad/s (``static_cast<int32_t>(x * 100)``, truncation), and
  the board clamps them to its limits (:data:`FIRMWARE_LIMITS`). It keeps the last command for as long
  as ``turtlebot3_node``'s heartbeat runs (``HEARTBEAT_TIMEOUT_MS`` = 500 ms applies to that heartbeat,
  not to ``cmd_vel``): with ``--watchdog 0`` the sim drives on with the last command, as the bare
  robot does when the stack dies or the link drops.
* **Watchdog** (``robot_side/mesa_cmd_watchdog``, realtime mode, ``--watchdog 0.3`` by default): a
  command is not applied beyond 0.3 s of sim time after it arrived (checked at the end of the step
  about to run). This is what stops the robot when the policy node itself is killed. The episode's
  end status reports ``cmd_timeout_steps`` and ``cmd_age_max_s`` (the oldest command that still drove
  the robot, sim s).

Time: ``stamp = time offset + sim time``; each episode starts 1 s after the previous one ended so stamps
never go back (``--time-offset-ns`` continues after a restart). In realtime mode at factor 1 an episode's
offset is at least the wall clock at its start, so stamps are wall-clock time, as a robot's synchronised
clock gives them, and the nodes judge a sample's age on its stamp (``--stamp-clock wall``). Episode events are published on
``diagnostics`` as status ``sim/episode`` (values: episode, seed, outcome, time_s, collisions, ...);
the node exits 0 after the last episode.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..bus.messages import (
    Clock,
    DiagnosticArray,
    DiagnosticStatus,
    Pose,
    PoseStamped,
    Quat,
    TFMessage,
    TransformStamped,
    Vec3,
)
from ..bus.stamp_tag import attachment_stamp
from ..physics.scenario import load_sim
from ..physics.types import StepResult
from ..physics.world import PhysicsWorld
from ..robot_description import BURGER, ROBOT_NAMES, robot_description
from .behavior_node import stamp_value
from .convert import (
    odom_record,
    odom_transform,
    pose_cov_record,
    scan_record,
    truth_humans_record,
    truth_pose_record,
)
from .lockstep import AnswerBook, ResendTimer
from .runtime import NodeContext, run_node

NS = 1_000_000_000
EPISODE_GAP_NS = NS  # stamps of consecutive episodes are this far apart
# TurtleBot3 burger fixed frames (robots/turtlebot3_urdf/burger.urdf, mesa_deploy.robot_description): base_link
# 0.010 m above the footprint, base_scan at (-0.032, 0, 0.172) in base_link; tf_static uses the scenario's model.
BASE_LINK_Z_M = BURGER.base_link_z_m
SCAN_IN_BASE_LINK_M = BURGER.scan_in_base_link[:3]
# OpenCR turtlebot3_ros2 (turtlebot3.cpp, TurtleBot3Core::begin): max_linear = wheel_radius * 2 pi *
# motor_rpm / 60, max_angular = max_linear / turning_radius; burger 0.033 m, 61 rpm, 0.080 m; waffle(_pi)
# 0.033 m, 77 rpm, 0.1435 m. [m/s], [rad/s]
FIRMWARE_LIMITS = {  # burger 0.2108, 2.635; waffle_pi 0.2661, 1.854 (from the URDFs' wheels)
    n: (robot_description(n).max_linear_mps, robot_description(n).max_angular_radps) for n in ROBOT_NAMES
}
WATCHDOG_TIMEOUT_S = 0.3  # mesa_cmd_watchdog's default timeout_s
INITIAL_POSE_COV = np.diag([0.05**2, 0.05**2, 0.05**2])


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="corridor", help="sim/NAME.yaml or a path (default corridor)")
    p.add_argument("--episodes", type=int, default=1, help="episodes to run before exiting")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (episode i: seed + i)")
    p.add_argument(
        "--sim-mode",
        choices=("lockstep", "pipelined", "realtime"),
        default="lockstep",
        help="lockstep: step k waits for the answer to scan k; pipelined: for the answer to scan "
        "k-1 (one control period of actuation delay, physics and pipeline overlap); "
        "realtime: paced by wall time",
    )
    p.add_argument(
        "--realtime-factor", type=float, default=1.0, help="realtime mode: sim seconds per wall second"
    )
    p.add_argument("--gui", action="store_true", help="open the pybullet GUI")
    p.add_argument("--start-file", default=None, help="wait until this file exists before the first step")
    p.add_argument("--time-offset-ns", type=int, default=0, help="stamp of t = 0 of the first episode [ns]")
    p.add_argument(
        "--cmd-timeout", type=float, default=2.0, help="lockstep: resend a step after this [s wall]"
    )
    p.add_argument(
        "--humans-see-robot",
        action="store_true",
        help="humans avoid the robot (ORCA) whatever the scenario's humans.robot_visible says",
    )
    p.add_argument(
        "--max-resends", type=int, default=30, help="lockstep: give up after this many resends of one step"
    )
    p.add_argument("--watchdog", "--cmd-vel-timeout", dest="watchdog", type=float, default=WATCHDOG_TIMEOUT_S,
                   help="realtime: model the robot-side watchdog: a cmd_vel older than this stops the robot [s sim]; "
                   "0 = the bare TB3 firmware, which keeps the last command")  # fmt: skip


class EpisodeStats:
    """What the sim itself knows about an episode (contacts are physics events, not on a topic)."""

    def __init__(self, index: int, seed: int) -> None:
        self.index, self.seed = index, seed
        self.collided_ids: set[int] = set()
        self.contact_steps = 0
        self.wall_contact_steps = 0
        self.steps = 0
        self.resends = 0
        self.time_s = 0.0
        self.outcome = "running"
        self.latency_s: list[float] = []  # scan published → its cmd_vel received [s wall]
        self.unanswered_scans = 0  # realtime: scans with no cmd_vel before the next scan
        self.cmd_timeout_steps = (
            0  # realtime: steps run with (0, 0) because cmd_vel was older than the timeout
        )
        self.cmd_age_max_s = 0.0  # realtime: oldest moving command applied, at the end of its step [s sim]
        self.last_scan_ns = 0  # stamp of the episode's last scan: the last stamp the pipeline answers
        self.mismatch: dict[str, int] = {}  # lockstep: commands dropped (AnswerBook.counters, this episode)
        self.reason = (
            ""  # why the episode ended early: the behaviour layer's give-up (nodes/behavior_node.py)
        )

    def add(self, res: StepResult) -> None:
        self.steps += 1
        self.time_s = res.stamp_ns / NS
        if res.collisions:
            self.collided_ids.update(res.collisions)
            self.contact_steps += 1
        self.wall_contact_steps += int(res.wall_contact)
        if res.reached_goal:
            self.outcome = "success"
        elif res.timed_out:
            self.outcome = "timeout"

    def status(self, event: str) -> DiagnosticStatus:
        values = (("event", event), ("episode", str(self.index)), ("seed", str(self.seed)), ("outcome", self.outcome),
                  ("time_s", f"{self.time_s:.3f}"), ("collisions", str(len(self.collided_ids))),
                  ("contact_steps", str(self.contact_steps)), ("wall_contact_steps", str(self.wall_contact_steps)),
                  ("steps", str(self.steps)), ("resends", str(self.resends)),
                  ("cmd_timeout_steps", str(self.cmd_timeout_steps)), ("cmd_age_max_s", f"{self.cmd_age_max_s:.3f}"),
                  ("last_scan_ns", str(self.last_scan_ns)), ("reason", self.reason))  # fmt: skip
        values += tuple((k, str(v)) for k, v in self.mismatch.items())
        if self.latency_s:
            p50, p99 = np.percentile(np.asarray(self.latency_s) * 1e3, [50, 99])
            values += (("latency_p50_ms", f"{p50:.2f}"), ("latency_p99_ms", f"{p99:.2f}"),
                       ("latency_max_ms", f"{max(self.latency_s) * 1e3:.2f}"),
                       ("unanswered_scans", str(self.unanswered_scans)))  # fmt: skip
        return DiagnosticStatus(DiagnosticStatus.OK, "sim/episode", event, "mesa-deploy", values)


class CommandLog:
    """Every ``cmd_vel`` received, in order, with its arrival time (commands are matched to scans by
    count: the pipeline answers each scan exactly once; a Humble Twist has no stamp)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._cmds: list[tuple[float, float]] = []
        self._arrival: list[float] = []

    def add(self, v_mps: float, w_radps: float) -> None:
        with self._cond:
            self._cmds.append((v_mps, w_radps))
            self._arrival.append(time.perf_counter())
            self._cond.notify_all()

    def wait_for(self, n: int, timeout_s: float) -> bool:
        """Block until at least ``n`` commands have arrived; False after ``timeout_s``."""
        with self._cond:
            return self._cond.wait_for(lambda: len(self._cmds) >= n, timeout_s)

    def get(self, i: int) -> tuple[float, float]:
        with self._cond:
            return self._cmds[i]

    def latest(self) -> tuple[float, float]:
        with self._cond:
            return self._cmds[-1] if self._cmds else (0.0, 0.0)

    def latest_timed(self) -> tuple[tuple[float, float], float | None]:
        """The newest command and its arrival time (``time.perf_counter()``; None before any)."""
        with self._cond:
            return (self._cmds[-1], self._arrival[-1]) if self._cmds else ((0.0, 0.0), None)

    def latencies(self, pub_times: list[float], first: int) -> list[float]:
        """Scan i published → command i received [s], for scans ``first`` .. (answered ones only)."""
        with self._cond:
            n = min(len(pub_times), len(self._arrival))
            return [self._arrival[i] - pub_times[i] for i in range(first, n)]

    def window_latencies(self, pub_times: list[float], first: int) -> tuple[list[float], int]:
        """Realtime mode: scan i published → the first command that arrived before scan i + 1 [s].

        Commands are not counted against scans here: a best-effort scan may be lost, and the policy
        may skip a step, which would shift a count. Matching by window is exact while the pipeline
        answers within one scan period (at 10 Hz and factor F, 100 ms / F); a later answer falls in the
        next window and is taken for that scan's, and a stop from the policy's stale-input watchdog
        counts as an answer too, so this is a measurement for the paced modes with a running pipeline,
        far from that limit. Returns the latencies and the number of scans that got no command in
        their window (the last scan's window ends now).
        """
        with self._cond:
            arrival = np.asarray(self._arrival, dtype=np.float64)
        pubs = np.asarray(pub_times[first:], dtype=np.float64)
        j, got = first_in_window(arrival, pubs)
        lat = arrival[j[got]] - pubs[got]
        return lat.tolist(), int((~got).sum())


def first_in_window(events: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For sorted ``starts`` (S,), the index into sorted ``events`` (E,) of the first event after each start
    and before the next start (the last window is open), and whether there is one: ``(index (S,), found (S,))``.
    Realtime scan → command matching here and in ``tools/bench/stack_rtf.py``."""
    events, starts = np.asarray(events), np.asarray(starts)
    j = np.searchsorted(events, starts, side="right")
    if len(events) == 0:
        return j, np.zeros(len(starts), dtype=bool)
    ends = np.append(starts[1:], np.inf)
    return j, (j < len(events)) & (events[np.minimum(j, len(events) - 1)] < ends)


class SimPublisher:
    """Publishes one StepResult; keeps the pipeline inputs (scan, odom) of the last step for resends.

    ``lossless_scan``: the lockstep and pipelined modes wait for the answer to every scan, so their
    scans are published reliably (:class:`~mesa_deploy.bus.node_io.Publisher`); realtime mode keeps the
    topic's best effort, as a real LiDAR driver's scans are.
    """

    def __init__(self, ctx: NodeContext, lossless_scan: bool = False) -> None:
        self.pubs = {n: ctx.bus.publisher(n) for n in (
            "odom", "tf", "tf_static", "clock", "ground_truth/pose", "ground_truth/humans", "initialpose",
            "goal_pose", "diagnostics")}  # fmt: skip
        self.pubs["scan"] = ctx.bus.publisher("scan", lossless=lossless_scan)
        self.inputs: list[tuple[str, bytes]] = []
        self.last_scan_ns = 0  # stamp of the newest scan published (the end status reports it)

    def publish(self, name: str, rec: Any) -> bytes:
        return self.pubs[name].publish(rec)  # type: ignore[no-any-return]

    def static(self, stamp_ns: int, model: str = "burger") -> None:
        d = robot_description(model)
        x, y, z, yaw = d.scan_in_base_link
        self.publish("tf_static", TFMessage((
            TransformStamped(stamp_ns, "base_footprint", "base_link", Vec3(0.0, 0.0, d.base_link_z_m), Quat()),
            TransformStamped(stamp_ns, "base_link", "base_scan", Vec3(x, y, z), Quat.from_yaw(yaw)),
        )))  # fmt: skip

    def episode_start(self, world: PhysicsWorld, stamp_ns: int) -> None:
        sx, sy, syaw = world.sim.robot.start
        gx, gy = world.sim.robot.goal
        self.publish("initialpose", pose_cov_record(stamp_ns, np.array([sx, sy, syaw]), INITIAL_POSE_COV))
        self.publish("goal_pose", PoseStamped(stamp_ns, "map", Pose.from_xy_yaw(float(gx), float(gy), 0.0)))

    def step(self, res: StepResult, offset_ns: int) -> bool:
        """Publish a step's outputs with stamps shifted by ``offset_ns``; True if it had a scan.

        The pipeline's inputs (``odom``, then ``scan``) go out first, so localization starts while the
        sim still encodes ``clock``, ``tf`` and the ground truth (which nothing on the scan → cmd_vel
        path waits for).
        """
        stamp = offset_ns + res.stamp_ns
        self.inputs = [("odom", self.publish("odom", _restamp(odom_record(res.odom), stamp)))]
        if res.scan is not None:
            self.inputs.append(("scan", self.publish("scan", _restamp(scan_record(res.scan), stamp))))
            self.last_scan_ns = stamp
        tr = odom_transform(res.odom)
        tr = TransformStamped(stamp, tr.frame_id, tr.child_frame_id, tr.translation_m, tr.rotation)
        self.publish("clock", Clock(stamp))
        self.publish("tf", TFMessage((tr,)))
        self.publish("ground_truth/pose", _restamp(truth_pose_record(res.robot), stamp))
        self.publish("ground_truth/humans", _restamp(truth_humans_record(res.humans), stamp))
        return res.scan is not None

    def resend(self) -> None:
        for name, payload in self.inputs:
            self.publish(name, payload)


def robot_command(cmds: CommandLog, timeout_s: float, realtime_factor: float,
                  stats: EpisodeStats) -> tuple[float, float]:  # fmt: skip
    """Realtime mode: the newest command, or (0, 0) when it arrived more than ``timeout_s`` of sim
    time before the end of the step about to run (the robot-side ``cmd_vel`` timeout; counted in
    ``stats``). ``timeout_s <= 0`` disables the timeout."""
    cmd, arrived = cmds.latest_timed()
    if arrived is None:
        return cmd
    age_s = (time.perf_counter() - arrived) * realtime_factor  # sim seconds: the step runs at its end time
    if timeout_s > 0 and age_s > timeout_s:
        stats.cmd_timeout_steps += int(cmd != (0.0, 0.0))
        return 0.0, 0.0
    if cmd != (0.0, 0.0):
        stats.cmd_age_max_s = max(stats.cmd_age_max_s, age_s)
    return cmd


def firmware_command(model: str, cmd: tuple[float, float]) -> tuple[float, float]:
    """What the TurtleBot3 firmware drives for ``cmd``: truncated to 0.01 m/s and 0.01 rad/s by
    ``turtlebot3_node`` (int32 of x * 100), then clamped to the board's limits (:data:`FIRMWARE_LIMITS`)."""
    v_max, w_max = FIRMWARE_LIMITS[model]
    v, w = (float(np.trunc(x * 100.0) / 100.0) if np.isfinite(x) else 0.0 for x in cmd)
    return min(max(v, -v_max), v_max), min(max(w, -w_max), w_max)


def _restamp(rec: Any, stamp_ns: int) -> Any:
    return dataclasses.replace(rec, stamp_ns=stamp_ns)


def setup(ctx: NodeContext) -> Any:
    a = ctx.args
    sim_cfg = load_sim(a.scenario)  # ConfigError names file and field
    if a.humans_see_robot:
        sim_cfg = dataclasses.replace(sim_cfg, humans=dataclasses.replace(sim_cfg.humans, robot_visible=True))
    world = PhysicsWorld(sim_cfg, gui=a.gui)
    out = SimPublisher(ctx, lossless_scan=a.sim_mode in ("lockstep", "pipelined"))
    cmds = CommandLog()
    book = AnswerBook()

    def on_cmd(c: Any, attachment: bytes | None) -> None:  # not under ctx.lock
        cmds.add(float(c.v_mps), float(c.w_radps))
        stamp = attachment_stamp(attachment)
        book.add(
            c.v_mps, c.w_radps, stamp if stamp is not None else (c.stamp_ns or None)
        )  # Jazzy: the header

    ctx.bus.subscribe("cmd_vel", on_cmd, with_attachment=True)
    gave_up: dict[int, str] = {}  # scan stamp -> the behaviour layer's give-up reason

    def on_diag(d: DiagnosticArray) -> None:  # the policy's GIVE_UP ends the episode (nodes/behavior_node.py)
        for st in d.statuses:
            if st.name == "policy/behavior" and dict(st.values).get("give_up"):
                v = dict(st.values)
                gave_up[stamp_value(v)] = v["give_up"]

    ctx.bus.subscribe("diagnostics", on_diag)
    timer = ResendTimer(max_s=a.cmd_timeout)
    ctx.health.values.update(scenario=sim_cfg.source, mode=a.sim_mode, episodes=a.episodes)
    dt = sim_cfg.physics.control_period_s
    # lockstep: step k uses the answer to scan k; pipelined: the answer to scan k - 1 (computed while
    # the physics ran), i.e. a one-period actuation delay; realtime: whatever came last.
    lag = {"lockstep": 0, "pipelined": 1}.get(a.sim_mode)

    def spin(ctx: NodeContext) -> None:
        if a.start_file:
            while not Path(a.start_file).exists():
                if ctx.stop.wait(0.05):
                    return
        out.static(a.time_offset_ns, sim_cfg.robot.model)
        offset = a.time_offset_ns
        total_resends = 0
        pub_times: list[float] = []  # wall time each scan was published (index = scan number)
        scan_stamps: list[int] = []  # its stamp
        cmd = (0.0, 0.0)
        for e in range(a.episodes):
            stats = EpisodeStats(e, a.seed + e)
            res = world.reset(stats.seed)
            if lag is None and a.realtime_factor == 1.0:  # realtime: stamps on the wall clock, as a robot's
                offset = max(offset, time.time_ns())
            out.episode_start(world, offset)
            out.publish("diagnostics", DiagnosticArray(offset, (stats.status("start"),)))
            ctx.health.ok(f"episode {e} running")
            t_wall0 = time.monotonic()
            first_scan = len(pub_times)
            book.new_episode()
            seen = book.counters()
            cmd = (0.0, 0.0)
            while not ctx.stop.is_set():
                if res.scan is not None:
                    book.expect(offset + res.stamp_ns)
                t_pub = time.perf_counter()
                if out.step(res, offset):
                    pub_times.append(t_pub)
                    scan_stamps.append(offset + res.stamp_ns)
                if stats.outcome != "running":
                    break
                world.prepare_step()  # the crowd's ORCA update runs while the pipeline computes the command
                if lag is not None:
                    need = len(pub_times) - lag  # answers needed before this step
                    if need > first_scan:  # else: no scan of this episode answered yet → keep (0, 0)
                        want = scan_stamps[need - 1]
                        step_resends, last_send = 0, 0.0
                        while not book.wait(want, timer.wait(step_resends)):
                            if ctx.stop.is_set():
                                return
                            step_resends += 1
                            stats.resends += 1
                            total_resends += 1
                            if step_resends > a.max_resends:
                                give_up(ctx, out, stats, offset + res.stamp_ns, want, pub_times[need - 1],
                                        a.max_resends, book)  # fmt: skip
                            last_send = time.perf_counter()
                            out.resend()
                        # from the last (re)send: an answer to an earlier send reads short, which errs
                        # toward resending sooner (the floor bounds it); a long wait is never learnt
                        timer.observe(book.arrival(want) - max(pub_times[need - 1], last_send))  # type: ignore[operator]
                        cmd = book.get(want)
                else:
                    wait = t_wall0 + (stats.steps + 1) * dt / a.realtime_factor - time.monotonic()
                    if wait > 0 and ctx.stop.wait(wait):
                        return
                    cmd = robot_command(cmds, a.watchdog, a.realtime_factor, stats)
                quits = [s for s in list(gave_up) if s >= offset]
                if quits:  # the behaviour layer gave up: the episode ends with its reason
                    stats.outcome, stats.reason = "aborted", gave_up[min(quits)]
                    stats.time_s = (min(quits) - offset) / NS
                    break
                res = world.step(firmware_command(sim_cfg.robot.model, cmd))
                stats.add(res)
                ctx.health.values.update(episode=e, sim_time_s=round(stats.time_s, 2), resends=total_resends)
            if lag is not None:  # wait for the answer to the episode's last scan: it belongs to this episode
                if len(pub_times) > first_scan:
                    book.wait(scan_stamps[-1], a.cmd_timeout)
                stats.latency_s = book.latencies(scan_stamps[first_scan:], pub_times[first_scan:])
                stats.mismatch = {k: v - seen[k] for k, v in book.counters().items()}
                if any(stats.mismatch.values()):
                    dropped = ", ".join(
                        f"{v} {k.removeprefix('cmd_')}" for k, v in stats.mismatch.items() if v
                    )
                    print(f"sim: episode {e}: cmd_vel not paired with a scan and dropped: {dropped}"
                          + (f" (last: {book.last_mismatch})" if book.last_mismatch else ""),
                          file=sys.stderr, flush=True)  # fmt: skip
            else:  # realtime: the last scan's answer is due within one period
                ctx.stop.wait(dt / a.realtime_factor)
                stats.latency_s, stats.unanswered_scans = cmds.window_latencies(pub_times, first_scan)
            stats.last_scan_ns = out.last_scan_ns
            out.publish("diagnostics", DiagnosticArray(offset + res.stamp_ns, (stats.status("end"),)))
            offset += res.stamp_ns + EPISODE_GAP_NS
        ctx.health.ok("all episodes done")
        time.sleep(0.3)  # let the last samples leave before the session closes
        world.close()

    return spin


def give_up(ctx: NodeContext, out: SimPublisher, stats: EpisodeStats, stamp_ns: int, want_ns: int,
            published: float, max_resends: int, book: AnswerBook) -> None:  # fmt: skip
    """Lockstep: no answer to one step after ``max_resends`` resends. Says why on stderr and on
    ``diagnostics`` (an ERROR ``sim/episode`` status, event ``gave_up``, value ``reason``), then exits 3."""
    reason = (f"no cmd_vel answering the scan stamped {want_ns} (episode {stats.index}, step {stats.steps}) "
              f"after {max_resends} resends over {time.perf_counter() - published:.1f} s "
              f"(--max-resends {max_resends} per step); dropped so far: "
              + ", ".join(f"{v} {k.removeprefix('cmd_')}" for k, v in book.counters().items()))  # fmt: skip
    st = stats.status("gave_up")
    st = DiagnosticStatus(DiagnosticStatus.ERROR, st.name, f"gave up: {reason}", st.hardware_id,
                          (*st.values, ("reason", reason)))  # fmt: skip
    ctx.health.error(f"gave up: {reason}")
    print(f"sim: error: gave up: {reason}", file=sys.stderr, flush=True)
    out.publish("diagnostics", DiagnosticArray(stamp_ns, (st,)))
    time.sleep(0.3)  # let the status leave before the session closes
    raise SystemExit(3)


def main(argv: list[str] | None = None) -> int:
    return run_node("sim", argv, add_arguments, setup)


if __name__ == "__main__":
    sys.exit(main())
