"""The batched 2D crowd world: explicit state, a pure-ish ``step`` over B episodes at once.

``reset(cfg, episodes) -> CrowdState`` stacks per-episode initial conditions (padding humans and walls);
``step(cfg, state, action) -> (CrowdState, StepInfo)`` advances every running episode by ``dt``:

1. humans pick velocities with ORCA or social force (the robot is an uncontrolled extra agent when
   ``robot.visible``), towards their goals with a weak group-cohesion term;
2. the robot's action is clamped to its kinematics (holonomic: velocity (vx, vy) with |v| ≤ v_pref;
   unicycle: (v, Δθ) with 0 ≤ v ≤ v_pref, |Δθ| ≤ ω_max·Δt, rotate then move — CrowdNav's ActionRot);
3. collisions are checked along the whole step (closest approach of the two moving discs; the robot's
   segment against every wall), the goal at the step end, the timeout after the step;
4. the reward of paper eqs. 5–9 is computed from the new positions.

Finished episodes are frozen (their reward is 0) until the caller resets them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from ..se2 import wrap
from .geometry import closest_approach, segment_segment_distance
from .orca import EMPTY_EDGES, OrcaConfig, orca_velocities_unchecked, segment_edges
from .reward import RewardConfig, RewardTerms, reward_terms
from .scenarios import Episode
from .social_force import SocialForceConfig, social_force_velocities
from .warning_zone import WarningZoneConfig, warning_zone_gap
from .world_kernels import preferred_velocity_kernel, transition_kernel

RUNNING, SUCCESS, COLLISION, TIMEOUT = 0, 1, 2, 3
OUTCOME_NAMES = {RUNNING: "running", SUCCESS: "success", COLLISION: "collision", TIMEOUT: "timeout"}


@dataclass(frozen=True)
class RobotConfig:
    radius_m: float = 0.3  # paper §IV-A [m]
    v_pref_mps: float = 1.0  # preferred = maximum speed; paper 1 m/s, TurtleBot3 burger 0.22 m/s [m/s]
    kinematics: Literal["holonomic", "unicycle"] = "holonomic"
    w_max_radps: float = 2.84  # unicycle turn-rate limit (burger) [rad/s]
    visible: bool = False  # humans see (and avoid) the robot; the benchmark keeps it invisible

    def __post_init__(self) -> None:
        for name in ("radius_m", "v_pref_mps", "w_max_radps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"robot.{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class WorldConfig:
    dt_s: float = 0.25  # decision/simulation step (paper, CrowdNav) [s]
    robot: RobotConfig = field(default_factory=RobotConfig)
    human_model: Literal["orca", "social_force"] = "orca"
    orca: OrcaConfig = field(default_factory=OrcaConfig)
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    warning_zone: WarningZoneConfig = field(default_factory=WarningZoneConfig)
    goal_radius_m: float = 0.3  # success when the robot centre ends a step this close to the goal [m]
    cohesion_gain_hz: float = 0.5  # pull of a group member towards its formation slot [1/s]
    gamma: float = 0.9  # discount, applied as gamma^(dt·v_pref) per step (paper eq. 3) [-]

    def __post_init__(self) -> None:
        if self.dt_s <= 0:
            raise ValueError(f"dt_s must be > 0, got {self.dt_s!r}")
        if self.goal_radius_m <= 0:
            raise ValueError(f"goal_radius_m must be > 0, got {self.goal_radius_m!r}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma!r}")

    @property
    def step_discount(self) -> float:
        """γ^(Δt·v_pref), the per-step discount of paper eqs. 3–4."""
        return float(self.gamma ** (self.dt_s * self.robot.v_pref_mps))


@dataclass
class CrowdState:
    """State of B episodes. Arrays are owned by the state; ``step`` returns a new one."""

    t_s: np.ndarray  # (B,) time since reset [s]
    robot_pos: np.ndarray  # (B, 2) [m]
    robot_vel: np.ndarray  # (B, 2) [m/s]
    robot_theta: np.ndarray  # (B,) heading [rad]
    robot_goal: np.ndarray  # (B, 2) [m]
    robot_start: np.ndarray  # (B, 2) [m]
    human_pos: np.ndarray  # (B, N, 2) [m]
    human_vel: np.ndarray  # (B, N, 2) [m/s]
    human_goal: np.ndarray  # (B, N, 2) [m]
    human_radius: np.ndarray  # (B, N) [m]
    human_v_pref: np.ndarray  # (B, N) [m/s]
    human_active: np.ndarray  # (B, N) bool; False = padding
    human_group: np.ndarray  # (B, N) int group id (−1 for padding)
    human_offset: np.ndarray  # (B, N, 2) formation offset [m]
    walls: np.ndarray  # (B, W, 4) segments, NaN rows = padding [m]
    time_limit_s: np.ndarray  # (B,) [s]
    outcome: np.ndarray  # (B,) int8: RUNNING, SUCCESS, COLLISION, TIMEOUT
    seed: np.ndarray  # (B,) scenario seed per episode

    @property
    def batch_size(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def done(self) -> np.ndarray:
        return self.outcome != RUNNING

    def take(self, idx: np.ndarray | list[int]) -> CrowdState:
        """Sub-batch of episodes ``idx`` (copies)."""
        idx = np.asarray(idx)
        return CrowdState(**{k: np.array(v[idx]) for k, v in self.__dict__.items()})


class StepInfo(NamedTuple):
    reward: np.ndarray  # (B,) total reward of this step (0 for already-finished episodes)
    terms: RewardTerms
    outcome: np.ndarray  # (B,) outcome after this step
    newly_done: np.ndarray  # (B,) bool: finished in this step
    min_gap: np.ndarray  # (B,) smallest surface gap to a human along the step [m] (+inf if none)
    min_wz_gap: np.ndarray  # (B,) smallest warning-zone gap after the step [m] (+inf if none)
    path_increment: np.ndarray  # (B,) distance the robot moved in this step [m]


def reset(cfg: WorldConfig, episodes: list[Episode], min_humans: int = 0, min_walls: int = 0) -> CrowdState:
    """Stack episodes into a batch state (humans padded to the largest N, walls to the largest W, at least
    ``min_humans`` / ``min_walls`` slots so rows can be swapped into a batch of that size)."""
    if not episodes:
        raise ValueError("reset needs at least one episode")
    B = len(episodes)
    N = max(max(e.n_humans for e in episodes), min_humans)
    W = max(max(e.walls.shape[0] for e in episodes), min_walls)
    hp = np.zeros((B, N, 2))
    hg = np.zeros((B, N, 2))
    hr = np.full((B, N), 0.3)
    hv = np.zeros((B, N))
    ha = np.zeros((B, N), dtype=bool)
    grp = np.full((B, N), -1, dtype=np.int64)
    off = np.zeros((B, N, 2))
    walls = np.full((B, W, 4), np.nan)
    for b, e in enumerate(episodes):
        n = e.n_humans
        hp[b, :n], hg[b, :n], hr[b, :n], hv[b, :n] = e.human_pos, e.human_goal, e.human_radius, e.human_v_pref
        ha[b, :n], grp[b, :n], off[b, :n] = True, e.human_group, e.human_offset
        walls[b, : e.walls.shape[0]] = e.walls
        # padding humans sit far away so nothing ever sees them
        hp[b, n:] = hg[b, n:] = 1e6 + 10.0 * np.arange(N - n)[:, None]
    start = np.stack([e.robot_start for e in episodes]).astype(float)
    goal = np.stack([e.robot_goal for e in episodes]).astype(float)
    d = goal - start
    return CrowdState(
        t_s=np.zeros(B),
        robot_pos=start.copy(),
        robot_vel=np.zeros((B, 2)),
        robot_theta=np.arctan2(d[:, 1], d[:, 0]),
        robot_goal=goal,
        robot_start=start,
        human_pos=hp,
        human_vel=np.zeros((B, N, 2)),
        human_goal=hg,
        human_radius=hr,
        human_v_pref=hv,
        human_active=ha,
        human_group=grp,
        human_offset=off,
        walls=walls,
        time_limit_s=np.array([e.time_limit_s for e in episodes], dtype=float),
        outcome=np.zeros(B, dtype=np.int8),
        seed=np.array([e.seed for e in episodes], dtype=np.int64),
    )


def human_preferred_velocity(cfg: WorldConfig, state: CrowdState) -> np.ndarray:
    """Preferred velocities (B, N, 2): towards each human's goal at its preferred speed (landing exactly on
    the goal), plus a cohesion pull ``cohesion_gain_hz · (slot − p)`` towards the member's formation slot (the
    group's mean centre estimate ``mean(p_j − offset_j)`` + own offset) while walking, capped at the preferred
    speed; padding humans get 0 (numba: :func:`~.world_kernels.preferred_velocity_kernel`)."""
    out = np.empty(state.human_pos.shape)
    return preferred_velocity_kernel(
        state.human_pos, state.human_goal, state.human_v_pref, state.human_active, state.human_group,
        state.human_offset, float(cfg.dt_s), float(cfg.cohesion_gain_hz), out,
    )  # fmt: skip


def human_velocities(cfg: WorldConfig, state: CrowdState) -> np.ndarray:
    """New human velocities (B, N, 2) from the configured crowd model."""
    pref = human_preferred_velocity(cfg, state)
    walls = state.walls if state.walls.shape[1] else None
    extra = {}
    if cfg.robot.visible:
        B = state.batch_size
        extra = {
            "extra_pos": state.robot_pos[:, None, :],
            "extra_vel": state.robot_vel[:, None, :],
            "extra_radius": np.full((B, 1), cfg.robot.radius_m),
            "extra_active": ~state.done[:, None],
        }
    args = (
        state.human_pos,
        state.human_vel,
        pref,
        state.human_radius,
        state.human_v_pref,
        state.human_active,
    )
    if cfg.human_model == "orca":
        edges = EMPTY_EDGES if walls is None else segment_edges(walls)
        ex = (
            tuple(extra[k] for k in ("extra_pos", "extra_vel", "extra_radius", "extra_active"))
            if extra
            else None
        )
        return orca_velocities_unchecked(*args, cfg.dt_s, cfg.orca, edges, ex)
    return social_force_velocities(*args, cfg.dt_s, cfg.social_force, walls=walls, **extra)


def robot_kinematics(
    cfg: WorldConfig, theta: np.ndarray, action: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Clamp ``action`` (..., 2) to the robot's kinematics; return (velocity (..., 2), heading (...)).

    Holonomic: ``action`` is a world-frame velocity, its norm clipped to v_pref; the heading follows the
    velocity (kept when stopped). Unicycle: ``action`` is (v, Δθ) with v ∈ [0, v_pref] and
    |Δθ| ≤ ω_max·Δt; the robot rotates, then drives (CrowdNav's ActionRot). NaN/inf become 0.
    """
    rc = cfg.robot
    action = np.asarray(action, dtype=float)
    action = np.where(np.isfinite(action), action, 0.0)
    if np.shape(theta) != action.shape[:-1]:
        theta = np.broadcast_to(theta, action.shape[:-1])
    if rc.kinematics == "holonomic":
        speed = np.hypot(action[..., 0], action[..., 1])
        vel = action * np.minimum(1.0, rc.v_pref_mps / np.maximum(speed, 1e-12))[..., None]
        moving = speed > 1e-9
        return vel, np.where(moving, np.arctan2(vel[..., 1], vel[..., 0]), theta)
    v = np.clip(action[..., 0], 0.0, rc.v_pref_mps)
    dmax = rc.w_max_radps * cfg.dt_s
    new_theta = theta + np.clip(action[..., 1], -dmax, dmax)
    new_theta = wrap(new_theta)
    return v[..., None] * np.stack([np.cos(new_theta), np.sin(new_theta)], axis=-1), new_theta


class Transition(NamedTuple):
    """What one robot move does, given where the humans go (shapes: leading dims ``...``)."""

    min_gap: np.ndarray  # smallest surface gap to a human along the move [m] (+inf if no humans)
    min_wz_gap: np.ndarray  # smallest warning-zone gap k_wz at the end [m] (+inf if no humans)
    collided: np.ndarray  # bool: touched a human (closest approach) or a wall during the move
    reached: np.ndarray  # bool: ends within goal_radius of the goal without colliding
    goal_dist_before: np.ndarray  # [m]
    goal_dist_after: np.ndarray  # [m]


def transition(
    cfg: WorldConfig,
    *,
    robot_pos: np.ndarray,
    robot_new: np.ndarray,
    robot_goal: np.ndarray,
    human_pos: np.ndarray,
    human_new: np.ndarray,
    human_vel: np.ndarray,
    human_radius: np.ndarray,
    human_active: np.ndarray,
    walls: np.ndarray,
) -> Transition:
    """Collision / goal / warning-zone quantities of robot moves ``robot_pos → robot_new``.

    Shared by :func:`step` and the policies' one-step lookahead, so both price a move identically.
    Shapes: robot_* (..., 2); human_pos/new/vel (..., N, 2); human_radius/active (..., N);
    walls (..., W, 4) NaN-padded. The leading dims ``...`` must broadcast (e.g. (B, A) robot moves against
    (B, 1) humans).
    """
    rr = cfg.robot.radius_m
    if human_pos.shape[-2]:
        approach = closest_approach(robot_pos[..., None, :], robot_new[..., None, :], human_pos, human_new)
        gaps = np.where(human_active, approach - human_radius - rr, np.inf)
        min_gap = gaps.min(axis=-1)
        wz = warning_zone_gap(robot_new, rr, human_new, human_vel, human_radius, cfg.warning_zone)
        min_wz = np.where(human_active, wz, np.inf).min(axis=-1)
    else:
        shape = np.broadcast_shapes(robot_pos.shape, robot_new.shape)[:-1]
        min_gap = np.full(shape, np.inf)
        min_wz = np.full(shape, np.inf)
    collided = min_gap < 0.0
    if walls.shape[-2]:
        wd = segment_segment_distance(
            robot_pos[..., None, :], robot_new[..., None, :], walls[..., 0:2], walls[..., 2:4]
        )
        wd = np.where(np.isnan(wd), np.inf, wd)
        collided = collided | (wd.min(axis=-1) < rr)
    d_before = np.hypot(robot_goal[..., 0] - robot_pos[..., 0], robot_goal[..., 1] - robot_pos[..., 1])
    d_after = np.hypot(robot_goal[..., 0] - robot_new[..., 0], robot_goal[..., 1] - robot_new[..., 1])
    d_before = np.broadcast_to(d_before, d_after.shape)
    reached = (d_after < cfg.goal_radius_m) & ~collided
    return Transition(min_gap, min_wz, collided, reached, d_before, d_after)


def step(cfg: WorldConfig, state: CrowdState, action: np.ndarray) -> tuple[CrowdState, StepInfo]:
    """Advance every running episode by ``cfg.dt_s``. ``action`` is (B, 2), see :func:`robot_motion`."""
    dt = cfg.dt_s
    running = ~state.done
    masked = not running.all()  # with every episode running the masks below change nothing

    h_vel = human_velocities(cfg, state)
    if masked:
        h_vel = np.where(running[:, None, None], h_vel, 0.0)
    h_new = state.human_pos + h_vel * dt

    action = np.asarray(action, dtype=float)
    if action.shape != (state.batch_size, 2):
        raise ValueError(f"action shape must be ({state.batch_size}, 2), got {action.shape}")
    r_vel, r_theta = robot_kinematics(cfg, state.robot_theta, action)
    if masked:
        r_vel = np.where(running[:, None], r_vel, 0.0)
        r_theta = np.where(running, r_theta, state.robot_theta)
    r_new = state.robot_pos + r_vel * dt

    B = state.batch_size
    min_gap, min_wz, d_before, d_after = np.empty(B), np.empty(B), np.empty(B), np.empty(B)
    collided, reached = np.empty(B, dtype=bool), np.empty(B, dtype=bool)
    wz = cfg.warning_zone
    transition_kernel(
        state.robot_pos, r_new, state.robot_goal, state.human_pos, h_new, h_vel, state.human_radius,
        state.human_active, state.walls, float(cfg.robot.radius_m), float(cfg.goal_radius_m), float(wz.t_step_s),
        float(wz.k_step), float(wz.min_extent_m), float(wz.angle_wide_rad), float(wz.angle_decay_spm),
        float(wz.angle_narrow_rad), min_gap, min_wz, collided, reached, d_before, d_after,
    )  # fmt: skip
    t_new = state.t_s + np.where(running, dt, 0.0)
    # the last step that still ends within the limit times out, so episode time <= time limit even when the
    # limit is not a multiple of dt (identical to `t_new >= limit` when it is)
    timed_out = (t_new + dt > state.time_limit_s + 1e-9) & ~collided & ~reached
    terms = reward_terms(
        cfg.reward,
        goal_dist_before=d_before,
        goal_dist_after=d_after,
        min_gap=min_gap,
        min_wz_gap=min_wz,
        reached=reached,
        collided=collided,
        timed_out=timed_out,
    )
    if masked:
        terms = RewardTerms(*(np.where(running, t, 0.0) for t in terms))
    outcome = state.outcome.copy()
    outcome[running & collided] = COLLISION
    outcome[running & reached] = SUCCESS
    outcome[running & timed_out] = TIMEOUT
    if masked:
        r_pos = np.where(running[:, None], r_new, state.robot_pos)
        h_pos = np.where(running[:, None, None], h_new, state.human_pos)
        h_vel_kept = np.where(running[:, None, None], h_vel, state.human_vel)
        min_gap = np.where(running, min_gap, np.inf)
        min_wz = np.where(running, min_wz, np.inf)
    else:
        r_pos, h_pos, h_vel_kept = r_new, h_new, h_vel
    new_state = object.__new__(CrowdState)  # dataclasses.replace without its per-field checks
    new_state.__dict__.update(state.__dict__)
    new_state.__dict__.update(
        t_s=t_new,
        robot_pos=r_pos,
        robot_vel=r_vel,
        robot_theta=r_theta,
        human_pos=h_pos,
        human_vel=h_vel_kept,
        outcome=outcome,
    )
    step_len = r_new - state.robot_pos
    info = StepInfo(
        reward=terms.total,
        terms=terms,
        outcome=outcome,
        newly_done=running & (outcome != RUNNING),
        min_gap=min_gap,
        min_wz_gap=min_wz,
        path_increment=np.hypot(step_len[:, 0], step_len[:, 1]) * running,
    )
    return new_state, info
