"""Behaviour state machine: blocked door → wait → replan → give up; no progress / dead-lock → recovery;
success path stays FOLLOW; health inputs give up with their reason."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.behavior import (
    BehaviorConfig,
    BehaviorInput,
    BehaviorMachine,
    Mode,
    backup_clear,
    blocking_humans,
    free_width_m,
)

DT = 0.1
DOOR_WALLS = np.array([[x, y] for x in np.linspace(-0.6, 0.6, 13) for y in (0.4, -0.4)])  # 0.8 m door


def inp(t, xy=(0.0, 0.0), yaw=0.0, sub=(1.0, 0.0), v=0.22, fv=None, reason="ok", humans=(), scan=None, **kw):
    h = np.asarray(humans, dtype=np.float64).reshape(-1, 2)
    return BehaviorInput(
        t_s=t, pose_xy_yaw=np.array([*xy, yaw]), subgoal_xy=np.asarray(sub, float), policy_v_mps=v,
        policy_w_radps=0.0, filtered_v_mps=v if fv is None else fv, filter_reason=reason, humans_xy=h,
        humans_radius=np.full(len(h), 0.3), scan_xy=np.zeros((0, 2)) if scan is None else scan, **kw,
    )  # fmt: skip


def run(m, steps, t0=0.0, **kw):
    outs = []
    for k in range(steps):
        outs.append(m.step(inp(t0 + k * DT, **kw)))
    return outs


def test_driving_with_progress_stays_follow():
    m = BehaviorMachine()
    for k in range(600):  # 60 s at 0.22 m/s along x
        out = m.step(inp(k * DT, xy=(0.022 * k, 0.0), sub=(0.022 * k + 1.0, 0.0)))
        assert out.mode is Mode.FOLLOW and out.command is None and not out.replan and out.transition is None
    assert m.transitions == []


def test_no_progress_triggers_back_up_then_spin_then_replan():
    m = BehaviorMachine()
    outs = run(m, 101, fv=0.22)  # the policy drives but the robot does not move (e.g. pushing at a box)
    assert outs[99].mode is Mode.FOLLOW
    assert outs[100].mode is Mode.BACK_UP and outs[100].command == (-0.05, 0.0)
    assert "no progress" in outs[100].transition.why
    # backing up 0.30 m at 0.05 m/s: simulate the motion, then FOLLOW again
    t, x = 10.0, 0.0
    while m.mode is Mode.BACK_UP:
        t += DT
        x -= 0.05 * DT
        out = m.step(inp(t, xy=(x, 0.0)))
    assert (
        out.mode is Mode.FOLLOW and "backed up" in out.transition.why and x == pytest.approx(-0.3, abs=0.01)
    )
    # stuck again: next recovery is SPIN toward the sub-goal side (sub-goal to the left → positive ω)
    out = None
    for k in range(1, 200):
        out = m.step(inp(t + k * DT, xy=(x, 0.0), sub=(x, 1.0)))
        if out.mode is not Mode.FOLLOW:
            break
    assert out.mode is Mode.SPIN and out.command == (0.0, 1.0)
    yaw, t = 0.0, t + k * DT
    while m.mode is Mode.SPIN:
        t += DT
        yaw += 1.0 * DT
        out = m.step(inp(t, xy=(x, 0.0), yaw=yaw, sub=(x, 1.0)))
    assert out.mode is Mode.FOLLOW and yaw == pytest.approx(math.pi / 2, abs=0.11)
    for k in range(1, 200):
        out = m.step(inp(t + k * DT, xy=(x, 0.0), yaw=yaw))
        if out.mode is not Mode.FOLLOW:
            break
    assert out.mode is Mode.REPLAN and out.replan == "clear" and out.command == (0.0, 0.0)
    t_replan, t = t + k * DT, t + k * DT
    while m.mode is Mode.REPLAN:  # stands still while the planner's new path comes
        t += DT
        out = m.step(inp(t, xy=(x, 0.0), yaw=yaw))
        assert not out.replan and (out.mode is Mode.FOLLOW or out.command == (0.0, 0.0))
    assert out.mode is Mode.FOLLOW and t - t_replan == pytest.approx(0.6, abs=1e-6)


def test_deadlock_against_the_filter_recovers_within_deadlock_time():
    m = BehaviorMachine()
    outs = run(m, 25, fv=0.0, reason="obstacle")
    modes = [o.mode for o in outs]
    assert modes[:20] == [Mode.FOLLOW] * 20  # 2.0 s of dead-lock = 20 steps of 0.1 s
    assert modes[20] is Mode.BACK_UP and "dead-lock" in outs[20].transition.why


def test_back_up_is_refused_when_something_is_behind():
    behind = np.array([[-0.2, 0.0]])
    assert not backup_clear(behind, 0.3, 0.125)
    assert backup_clear(np.array([[-0.2, 0.3], [0.3, 0.0]]), 0.3, 0.125)  # beside and ahead: clear
    m = BehaviorMachine()
    outs = run(m, 21, fv=0.0, reason="obstacle", scan=behind)
    assert outs[20].mode is Mode.SPIN  # BACK_UP skipped


def test_back_up_stops_when_an_obstacle_appears_behind():
    m = BehaviorMachine()
    run(m, 21, fv=0.0, reason="obstacle")
    assert m.mode is Mode.BACK_UP
    out = m.step(inp(2.2, xy=(-0.02, 0.0), scan=np.array([[-0.25, 0.05]])))
    assert out.mode is Mode.FOLLOW and "obstacle behind" in out.transition.why


def test_blocked_door_waits_then_replans_then_gives_up_with_the_place():
    m = BehaviorMachine()
    t, out, seen = 0.0, None, []
    while t < 120 and m.mode is not Mode.GIVE_UP:
        out = m.step(
            inp(
                t,
                xy=(6.0, 4.3),
                sub=(7.0, 4.3),
                humans=[(6.9, 4.3)],
                fv=0.0,
                reason="obstacle",
                scan=DOOR_WALLS,
            )
        )
        if out.transition is not None:
            seen.append(out.transition.to_mode)
        t += DT
    assert seen[0] is Mode.WAIT and Mode.REPLAN in seen
    assert seen.index(Mode.REPLAN) > 0 and seen[-1] is Mode.GIVE_UP
    assert out.give_up.startswith("blocked by people at door/narrow passage (6.0, 4.3) for 6")
    assert out.command == (0.0, 0.0) and 60.0 <= t <= 75.0
    # GIVE_UP is terminal
    later = m.step(inp(t + 1, xy=(6.0, 4.3)))
    assert later.mode is Mode.GIVE_UP and later.give_up == out.give_up and later.transition is None


def test_wait_ends_when_the_way_is_clear():
    m = BehaviorMachine()
    run(m, 21, fv=0.0, reason="obstacle", humans=[(0.8, 0.1)])
    assert m.mode is Mode.WAIT
    outs = run(m, 11, t0=2.1, humans=[(5.0, 5.0)])  # the person walked on
    assert outs[-1].mode is Mode.FOLLOW and "clear" in outs[-1].transition.why
    assert all(o.command == (0.0, 0.0) for o in outs[:-1])


def test_humans_behind_do_not_block():
    cfg = BehaviorConfig()
    pose = np.array([0.0, 0.0, 0.0])
    h = np.array([[-0.8, 0.0], [0.8, 0.0], [3.0, 0.0]])
    assert blocking_humans(pose, np.array([1.0, 0.0]), h, np.full(3, 0.3), cfg).tolist() == [
        False,
        True,
        False,
    ]


def test_free_width_sees_a_door():
    assert free_width_m(DOOR_WALLS) == pytest.approx(0.8)
    assert free_width_m(np.array([[0.0, 1.0]])) == math.inf


def test_localisation_lost_and_planner_errors_give_up_with_their_reason():
    m = BehaviorMachine()
    outs = [
        m.step(inp(k * DT, xy=(0.022 * k, 0.0), sub=(0.022 * k + 1, 0.0), localization_ok=not 10 <= k < 150))
        for k in range(300)
    ]  # driving; lost for 14 s, then recovered
    assert all(o.mode is Mode.FOLLOW for o in outs)
    m = BehaviorMachine()
    outs = [
        m.step(inp(k * DT, xy=(0.022 * k, 0.0), sub=(0.022 * k + 1, 0.0), localization_ok=k < 10))
        for k in range(220)
    ]
    assert outs[208].mode is Mode.FOLLOW and outs[210].mode is Mode.GIVE_UP
    assert outs[210].give_up.startswith("localisation lost")
    m = BehaviorMachine()
    outs = [m.step(inp(k * DT, plan_error="goal in an obstacle")) for k in range(60)]
    assert outs[-1].give_up == "goal in an obstacle"
    m.reset()
    assert m.mode is Mode.FOLLOW and m.step(inp(0.0)).give_up == ""


def test_too_many_recoveries_give_up():
    m = BehaviorMachine(BehaviorConfig(max_recoveries=2))
    t = 0.0
    while m.mode is not Mode.GIVE_UP and t < 100:
        m.step(inp(t, fv=0.0, reason="obstacle", scan=np.array([[-0.2, 0.0]])))  # nothing moves
        t += DT
    assert m.mode is Mode.GIVE_UP and "after 2 recoveries" in m.transitions[-1].why


def test_progress_resets_the_recovery_count():
    m = BehaviorMachine(BehaviorConfig(max_recoveries=1))
    run(m, 21, fv=0.0, reason="obstacle", scan=np.array([[-0.2, 0.0]]))
    assert m.mode is Mode.SPIN
    m.step(inp(2.2, yaw=math.pi / 2 + 0.01))
    assert m.mode is Mode.FOLLOW
    m.step(inp(2.3, xy=(0.6, 0.0)))  # progress: the recovery budget is restored
    outs = run(m, 21, t0=2.4, xy=(0.6, 0.0), fv=0.0, reason="obstacle", scan=np.array([[-0.2, 0.0]]))
    assert outs[-1].mode is not Mode.GIVE_UP


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="wait_timeout_s"):
        BehaviorConfig(wait_timeout_s=-1.0)
    with pytest.raises(ConfigError, match="max_recoveries"):
        BehaviorConfig(max_recoveries=-1)
    with pytest.raises(ConfigError, match="spin_dist_rad"):
        BehaviorConfig(spin_dist_rad=float("nan"))


def test_people_value_round_trips_for_the_planner():
    from mesa_deploy.nodes.behavior_node import parse_people, people_value

    xy, r = np.array([[1.0, 2.5], [-3.25, 0.125]]), np.array([0.3, 0.25])
    got_xy, got_r = parse_people(people_value(xy, r))
    assert np.allclose(got_xy, xy) and np.allclose(got_r, r)
    assert parse_people("")[0].shape == (0, 2) and len(parse_people("1,2;x,y,z;1,2,nan")[0]) == 0


def test_standing_at_the_goal_is_not_a_failure():
    m = BehaviorMachine()
    outs = run(m, 300, sub=(0.1, 0.0), v=0.0, fv=0.0)  # 30 s at the goal (sub-goal = goal, 0.1 m away)
    assert all(o.mode is Mode.FOLLOW and o.command is None for o in outs) and m.transitions == []
