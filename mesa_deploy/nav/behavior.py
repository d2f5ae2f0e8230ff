"""Navigation behaviours with recovery: a state machine after Nav2's ``navigate_to_pose`` tree (pure).

Nav2 runs the controller under a progress checker and, when it fails, a round of recovery behaviours
(clear costmaps, spin, wait, back up) before retrying, and gives up after ``number_of_retries``. This
module is that logic for one TurtleBot3, step by step, with plain inputs and outputs:

=========  ==========================================================================================
mode       what the robot does
=========  ==========================================================================================
FOLLOW     the policy drives toward the planner's sub-goal (no override). Two checks run:
           *no progress* — Nav2 ``SimpleProgressChecker``: the robot must move
           ``required_movement_radius_m`` (0.5 m) within ``movement_time_allowance_s`` (10 s);
           *dead-lock* — the safety filter passes at most ``deadlock_fraction`` of the policy's forward
           command (stopped or slowed to a crawl) for ``deadlock_time_s`` in a row while the policy
           asks to drive. Neither runs while the sub-goal is within ``idle_radius_m`` (at the
           goal, or the planner holding the robot where it is).
WAIT       people block the way (a tracked human within ``block_radius_m`` ahead of the robot): stand
           still (Nav2 ``Wait``) until the way has been clear for ``wait_clear_s``, at most
           ``wait_timeout_s``; then REPLAN.
BACK_UP    Nav2 ``BackUp``: reverse ``backup_dist_m`` at ``backup_speed_mps``, at most
           ``backup_time_allowance_s``; entered only when the scan shows the swept rectangle behind the
           robot free, and stopped as soon as a return enters it.
SPIN       Nav2 ``Spin``: rotate ``spin_dist_rad`` in place at ``spin_speed_radps`` toward the sub-goal
           side, at most ``spin_time_allowance_s`` (the burger's circular footprint cannot hit anything
           by rotating in place).
REPLAN     Nav2 ``ClearEntireCostmap`` + ``ComputePathToPose``: asks the planner for a new path with
           the people as temporary cost (an alternative route if one exists) and stands still for
           ``replan_wait_s`` while it comes.
GIVE_UP    terminal: the robot stops; :attr:`BehaviorOutput.give_up` says why
           (``blocked by people at door/narrow passage (6.0, 4.3) for 60 s``, ``localisation lost``,
           ``goal in an obstacle``, ``no path to goal``, ``no progress at (x, y) after 6 recoveries``).
=========  ==========================================================================================

Recovery order on a failed check: WAIT when people block the way, else the static round
BACK_UP → SPIN → REPLAN (BACK_UP skipped when the space behind is not free). Each recovery counts
toward ``max_recoveries`` (Nav2's ``number_of_retries`` 6 in its default tree); the count resets when
the robot makes progress again. People blocking for ``blocked_give_up_s`` in total (WAIT / REPLAN
rounds without progress in between) give up with the blocking place. Localisation health and
planner errors are inputs too: unhealthy or failing for ``loc_lost_s`` / ``plan_error_s`` in a row
gives up with that reason.

Deterministic: the output is a function of the input sequence (no clocks, no randomness).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..se2 import wrap


class Mode(enum.Enum):
    FOLLOW = "follow"
    WAIT = "wait"
    BACK_UP = "back_up"
    SPIN = "spin"
    REPLAN = "replan"
    GIVE_UP = "give_up"


@dataclass(frozen=True)
class BehaviorConfig:
    """Behaviour parameters (TurtleBot3 burger; Nav2 parameter names in the comments)."""

    required_movement_radius_m: float = 0.5  # SimpleProgressChecker.required_movement_radius [m]
    movement_time_allowance_s: float = 10.0  # SimpleProgressChecker.movement_time_allowance [s]
    deadlock_time_s: float = 2.0  # filter zeroing the policy's forward command this long = dead-lock [s]
    deadlock_min_v_mps: float = 0.05  # the policy "asks to drive" above this forward speed [m/s]
    deadlock_fraction: float = 0.25  # the filter passing at most this share of it counts as dead-locked [-]
    block_radius_m: float = 1.0  # a human surface closer than this, ahead of the robot, blocks the way [m]
    block_half_angle_rad: float = math.radians(100.0)  # "ahead": within this of the sub-goal bearing [rad]
    wait_clear_s: float = 1.0  # the way must be clear this long to end a WAIT [s]
    wait_timeout_s: float = 10.0  # longest WAIT before a REPLAN (Nav2 Wait: wait_duration) [s]
    blocked_give_up_s: float = 60.0  # people blocking this long without progress → GIVE_UP [s]
    backup_dist_m: float = 0.30  # Nav2 BackUp backup_dist (default tree: 0.30 m) [m]
    backup_speed_mps: float = 0.05  # Nav2 BackUp backup_speed (default tree: 0.05 m/s) [m/s]
    backup_time_allowance_s: float = 10.0  # Nav2 BackUp time_allowance [s]
    backup_clearance_m: float = (
        0.125  # half-width of the swept rectangle behind (burger rear corners 0.124 m) [m]
    )
    spin_dist_rad: float = math.pi / 2  # Nav2 Spin spin_dist (default tree: 1.57 rad) [rad]
    spin_speed_radps: float = 1.0  # Nav2 behavior_server max_rotational_vel [rad/s]
    spin_time_allowance_s: float = 10.0  # Nav2 Spin time_allowance [s]
    replan_wait_s: float = (
        0.6  # REPLAN stands still this long: the planner replans 0.5 s after the request [s]
    )
    max_recoveries: int = 6  # Nav2 RecoveryNode number_of_retries (default tree: 6) [-]
    loc_lost_s: float = (
        20.0  # localisation LOST this long in a row → GIVE_UP (its own recovery needs ~10 s) [s]
    )
    plan_error_s: float = 5.0  # the planner failing this long → GIVE_UP with its reason [s]
    narrow_width_m: float = 1.2  # free width across the robot below this = a door or narrow passage [m]
    idle_radius_m: float = (
        0.2  # a robot this close to its sub-goal is at the goal (or told to stay): idle [m]
    )

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if name == "max_recoveries":
                if not isinstance(v, int) or v < 0:
                    raise ConfigError(f"BehaviorConfig: field 'max_recoveries' must be an int ≥ 0, got {v!r}")
                continue
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"BehaviorConfig: field '{name}' must be finite and > 0, got {v!r}")


@dataclass(frozen=True)
class BehaviorInput:
    """One control step's inputs (map frame unless said otherwise).

    Attributes:
        t_s: time of the step [s] (the scan's stamp).
        pose_xy_yaw: (3,) localised robot pose [m, rad].
        subgoal_xy: (2,) the planner's sub-goal [m].
        policy_v_mps / policy_w_radps: what the policy asked for.
        filtered_v_mps: forward speed the safety filter let through [m/s].
        filter_reason: the safety filter's reason ('ok', 'clamped', 'slowed', 'obstacle', ...).
        humans_xy: (N, 2) tracked human positions [m]; humans_radius: (N,) [m].
        scan_xy: (M, 2) LiDAR returns in the robot frame (base_footprint) [m].
        localization_ok: False while the localisation reports itself unhealthy (None: unknown).
        plan_error: the planner's current error ('' = none), e.g. 'goal in an obstacle'.
    """

    t_s: float
    pose_xy_yaw: np.ndarray
    subgoal_xy: np.ndarray
    policy_v_mps: float
    policy_w_radps: float
    filtered_v_mps: float
    filter_reason: str
    humans_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    humans_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    scan_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    localization_ok: bool | None = None
    plan_error: str = ""


@dataclass(frozen=True)
class Transition:
    """A mode change: ``from_mode`` → ``to_mode`` at ``t_s`` because of ``why``."""

    t_s: float
    from_mode: Mode
    to_mode: Mode
    why: str

    def __str__(self) -> str:
        return f"t={self.t_s:.1f} s {self.from_mode.name} -> {self.to_mode.name}: {self.why}"


@dataclass(frozen=True)
class BehaviorOutput:
    """What the behaviour decided for one step.

    Attributes:
        mode: the mode after this step.
        command: (v [m/s], ω [rad/s]) to send instead of the policy's, or None (use the policy's).
        replan: '' or a replan request for the planner ('clear': people as temporary cost).
        give_up: '' or why navigation was abandoned (set in every GIVE_UP step).
        transition: the mode change of this step, if one happened.
    """

    mode: Mode
    command: tuple[float, float] | None
    replan: str = ""
    give_up: str = ""
    transition: Transition | None = None


def _fmt_xy(xy: np.ndarray) -> str:
    return f"({float(xy[0]):.1f}, {float(xy[1]):.1f})"


def blocking_humans(pose_xy_yaw: np.ndarray, subgoal_xy: np.ndarray, humans_xy: np.ndarray,
                    humans_radius: np.ndarray, config: BehaviorConfig) -> np.ndarray:  # fmt: skip
    """Bool (N,): humans whose surface is within ``block_radius_m`` of the robot centre and whose bearing
    is within ``block_half_angle_rad`` of the direction to the sub-goal."""
    h = np.asarray(humans_xy, dtype=np.float64).reshape(-1, 2)
    if len(h) == 0:
        return np.zeros(0, bool)
    r = np.asarray(humans_radius, dtype=np.float64).reshape(-1)
    p = np.asarray(pose_xy_yaw, dtype=np.float64)[:2]
    d = h - p
    near = np.hypot(d[:, 0], d[:, 1]) - r <= config.block_radius_m
    g = np.asarray(subgoal_xy, dtype=np.float64) - p
    heading = math.atan2(g[1], g[0]) if np.hypot(*g) > 1e-6 else float(pose_xy_yaw[2])
    bearing = np.abs(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - heading))))
    return near & (bearing <= config.block_half_angle_rad)


def free_width_m(scan_xy: np.ndarray, ahead_m: float = 0.6) -> float:
    """Free width across the robot [m]: nearest return on the left plus nearest on the right, among the
    returns with ``-ahead_m ≤ x ≤ ahead_m`` (robot frame); ``inf`` when a side has none."""
    s = np.asarray(scan_xy, dtype=np.float64).reshape(-1, 2)
    band = s[np.abs(s[:, 0]) <= ahead_m]
    left, right = band[band[:, 1] > 0, 1], band[band[:, 1] < 0, 1]
    if len(left) == 0 or len(right) == 0:
        return math.inf
    return float(left.min() - right.max())


def backup_clear(scan_xy: np.ndarray, dist_m: float, half_width_m: float) -> bool:
    """True when no return lies in the rectangle swept by reversing ``dist_m`` (robot frame: x from
    ``-(half_width + dist)`` to 0, |y| ≤ half_width; the footprint circle of radius ``half_width``
    moved back by ``dist``)."""
    s = np.asarray(scan_xy, dtype=np.float64).reshape(-1, 2)
    if len(s) == 0:
        return True
    in_rect = (s[:, 0] <= 0.0) & (s[:, 0] >= -(half_width_m + dist_m)) & (np.abs(s[:, 1]) <= half_width_m)
    return not bool(in_rect.any())


class BehaviorMachine:
    """The behaviour state machine (see module doc). Call :meth:`step` once per control step; :meth:`reset`
    for a new goal."""

    def __init__(self, config: BehaviorConfig | None = None) -> None:
        self.config = config or BehaviorConfig()
        self.reset()

    def reset(self) -> None:
        self.mode = Mode.FOLLOW
        self.transitions: list[Transition] = []
        self._anchor_xy: np.ndarray | None = None
        self._anchor_t = 0.0
        self._deadlock_since: float | None = None
        self._recoveries = 0
        self._static_round = 0
        self._mode_t0 = 0.0
        self._mode_pose: np.ndarray | None = None
        self._clear_since: float | None = None
        self._blocked_since: float | None = None
        self._blocked_where = ""
        self._loc_bad_since: float | None = None
        self._plan_err_since: float | None = None
        self._spin_dir = 1.0
        self._spin_turned = 0.0
        self._give_up = ""
        self.last_trigger = ""

    # ------------------------------------------------------------------ helpers
    def _go(self, inp: BehaviorInput, to: Mode, why: str) -> Transition:
        tr = Transition(float(inp.t_s), self.mode, to, why)
        self.mode = to
        self.transitions.append(tr)
        self._mode_t0 = float(inp.t_s)
        self._mode_pose = np.asarray(inp.pose_xy_yaw, dtype=np.float64).copy()
        if to is Mode.FOLLOW:
            self._reset_progress(inp)
        return tr

    def _reset_progress(self, inp: BehaviorInput) -> None:
        self._anchor_xy = np.asarray(inp.pose_xy_yaw, dtype=np.float64)[:2].copy()
        self._anchor_t = float(inp.t_s)
        self._deadlock_since = None

    def _out(self, tr: Transition | None, replan: str = "") -> BehaviorOutput:
        cmd: tuple[float, float] | None
        if self.mode is Mode.FOLLOW:
            cmd = None
        elif self.mode is Mode.BACK_UP:
            cmd = (-self.config.backup_speed_mps, 0.0)
        elif self.mode is Mode.SPIN:
            cmd = (0.0, self._spin_dir * self.config.spin_speed_radps)
        else:
            cmd = (0.0, 0.0)
        return BehaviorOutput(self.mode, cmd, replan, self._give_up, tr)

    def _give_up_now(self, inp: BehaviorInput, reason: str) -> BehaviorOutput:
        self._give_up = reason
        return self._out(self._go(inp, Mode.GIVE_UP, reason))

    def _where(self, inp: BehaviorInput) -> str:
        narrow = free_width_m(inp.scan_xy) < self.config.narrow_width_m
        return f"{'door/narrow passage' if narrow else 'open space'} {_fmt_xy(inp.pose_xy_yaw)}"

    def _recover(self, inp: BehaviorInput, why: str, blocked: np.ndarray) -> BehaviorOutput:
        """A check failed (``why``): pick the next recovery, or give up."""
        cfg = self.config
        self.last_trigger = why
        if blocked.any():
            if self._blocked_since is None:
                self._blocked_since = float(inp.t_s)
                self._blocked_where = self._where(inp)
            if inp.t_s - self._blocked_since >= cfg.blocked_give_up_s:
                return self._give_up_now(inp, f"blocked by people at {self._blocked_where} for "
                                              f"{inp.t_s - self._blocked_since:.0f} s")  # fmt: skip
        self._recoveries += 1
        if self._recoveries > cfg.max_recoveries:
            return self._give_up_now(inp, f"{why}; no progress at {_fmt_xy(inp.pose_xy_yaw)} after "
                                          f"{cfg.max_recoveries} recoveries")  # fmt: skip
        n = f"recovery {self._recoveries}/{cfg.max_recoveries}"
        if blocked.any():
            self._clear_since = None
            return self._out(
                self._go(inp, Mode.WAIT, f"{why}; {int(blocked.sum())} people block the way ({n})")
            )
        for _ in range(3):
            choice = (Mode.BACK_UP, Mode.SPIN, Mode.REPLAN)[self._static_round % 3]
            self._static_round += 1
            if choice is Mode.BACK_UP and not backup_clear(
                inp.scan_xy, cfg.backup_dist_m, cfg.backup_clearance_m
            ):
                continue
            if choice is Mode.SPIN:
                g = np.asarray(inp.subgoal_xy, dtype=np.float64) - np.asarray(
                    inp.pose_xy_yaw[:2], dtype=np.float64
                )
                rel = wrap(math.atan2(g[1], g[0]) - float(inp.pose_xy_yaw[2]))
                self._spin_dir = 1.0 if rel >= 0 else -1.0
                self._spin_turned = 0.0
            if choice is Mode.REPLAN:
                return self._out(self._go(inp, Mode.REPLAN, f"{why}; clearing and replanning ({n})"), "clear")
            return self._out(self._go(inp, choice, f"{why} ({n})"))
        raise AssertionError("unreachable: REPLAN is always possible")

    # ------------------------------------------------------------------ step
    def step(self, inp: BehaviorInput) -> BehaviorOutput:
        """Advance one control step (see module doc)."""
        cfg = self.config
        t = float(inp.t_s)
        pose = np.asarray(inp.pose_xy_yaw, dtype=np.float64)
        if self.mode is Mode.GIVE_UP:
            return self._out(None)
        if self._anchor_xy is None:
            self._reset_progress(inp)
        # health inputs: checked in every mode
        if inp.localization_ok is False:
            self._loc_bad_since = t if self._loc_bad_since is None else self._loc_bad_since
            if t - self._loc_bad_since >= cfg.loc_lost_s:
                return self._give_up_now(
                    inp, f"localisation lost (unhealthy for {t - self._loc_bad_since:.0f} s)"
                )
        else:
            self._loc_bad_since = None
        if inp.plan_error:
            self._plan_err_since = t if self._plan_err_since is None else self._plan_err_since
            if t - self._plan_err_since >= cfg.plan_error_s:
                return self._give_up_now(inp, inp.plan_error)
        else:
            self._plan_err_since = None
        blocked = blocking_humans(pose, inp.subgoal_xy, inp.humans_xy, inp.humans_radius, cfg)
        # progress: any mode that moves the robot far enough counts (Nav2 resets the checker on success)
        assert self._anchor_xy is not None
        if np.hypot(*(pose[:2] - self._anchor_xy)) >= cfg.required_movement_radius_m:
            self._reset_progress(inp)
            self._recoveries = 0
            self._blocked_since = None
        if self.mode is Mode.FOLLOW:
            if np.hypot(*(np.asarray(inp.subgoal_xy, dtype=np.float64) - pose[:2])) <= cfg.idle_radius_m:
                self._reset_progress(inp)  # at the goal (or the planner holds the robot): nothing to check
                return self._out(None)
            if (inp.policy_v_mps > cfg.deadlock_min_v_mps
                    and inp.filtered_v_mps <= cfg.deadlock_fraction * inp.policy_v_mps):  # fmt: skip
                self._deadlock_since = t if self._deadlock_since is None else self._deadlock_since
            else:
                self._deadlock_since = None
            if self._deadlock_since is not None and t - self._deadlock_since >= cfg.deadlock_time_s:
                return self._recover(inp, f"dead-lock: the safety filter held the policy's forward command to "
                                          f"≤ {cfg.deadlock_fraction:.0%} for {t - self._deadlock_since:.1f} s", blocked)  # fmt: skip
            if t - self._anchor_t >= cfg.movement_time_allowance_s:
                return self._recover(inp, f"no progress: moved < {cfg.required_movement_radius_m:g} m in "
                                          f"{t - self._anchor_t:.0f} s", blocked)  # fmt: skip
            return self._out(None)
        elapsed = t - self._mode_t0
        if self.mode is Mode.WAIT:
            if blocked.any():
                self._clear_since = None
            else:
                self._clear_since = t if self._clear_since is None else self._clear_since
                if t - self._clear_since >= cfg.wait_clear_s:
                    return self._out(self._go(inp, Mode.FOLLOW, f"the way is clear after {elapsed:.1f} s"))
            if self._blocked_since is not None and t - self._blocked_since >= cfg.blocked_give_up_s:
                return self._give_up_now(inp, f"blocked by people at {self._blocked_where} for "
                                              f"{t - self._blocked_since:.0f} s")  # fmt: skip
            if elapsed >= cfg.wait_timeout_s:
                return self._out(self._go(inp, Mode.REPLAN, f"people still block the way after {elapsed:.0f} s: "
                                                            "replanning with people as cost"), "clear")  # fmt: skip
            return self._out(None)
        if self.mode is Mode.REPLAN:
            if elapsed >= cfg.replan_wait_s - 1e-9:
                return self._out(self._go(inp, Mode.FOLLOW, "new path requested"))
            return self._out(None)
        assert self._mode_pose is not None
        if self.mode is Mode.BACK_UP:
            moved = float(np.hypot(*(pose[:2] - self._mode_pose[:2])))
            if moved >= cfg.backup_dist_m:
                return self._out(self._go(inp, Mode.FOLLOW, f"backed up {moved:.2f} m"))
            if elapsed >= cfg.backup_time_allowance_s:
                return self._out(self._go(inp, Mode.FOLLOW, f"back-up timed out after {moved:.2f} m"))
            if not backup_clear(inp.scan_xy, cfg.backup_dist_m - moved, cfg.backup_clearance_m):
                return self._out(
                    self._go(inp, Mode.FOLLOW, f"back-up stopped after {moved:.2f} m: obstacle behind")
                )
            return self._out(None)
        # SPIN
        self._spin_turned += abs(wrap(float(pose[2] - self._mode_pose[2])))
        self._mode_pose = pose.copy()
        if self._spin_turned >= cfg.spin_dist_rad - 1e-3:
            return self._out(self._go(inp, Mode.FOLLOW, f"spun {math.degrees(self._spin_turned):.0f} deg"))
        if elapsed >= cfg.spin_time_allowance_s:
            return self._out(self._go(inp, Mode.FOLLOW, f"spin timed out after "
                                                        f"{math.degrees(self._spin_turned):.0f} deg"))  # fmt: skip
        return self._out(None)

    def status(self) -> str:
        """One line: the mode and, outside FOLLOW, why it was entered."""
        if self.mode is Mode.FOLLOW or not self.transitions:
            return self.mode.name
        return f"{self.mode.name}: {self.transitions[-1].why}"


def describe_timeout(machine: BehaviorMachine) -> str:
    """What the behaviour was doing when an episode ran out of time (for the episode summary)."""
    if machine.mode is Mode.FOLLOW and not machine.transitions:
        return "timeout while following the path (no recovery needed)"
    return f"timeout in {machine.status()}"


__all__ = [
    "BehaviorConfig",
    "BehaviorInput",
    "BehaviorMachine",
    "BehaviorOutput",
    "Mode",
    "Transition",
    "backup_clear",
    "blocking_humans",
    "describe_timeout",
    "free_width_m",
]
