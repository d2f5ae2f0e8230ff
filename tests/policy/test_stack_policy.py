"""Policy node logic: CrowdState from deployment inputs, action → (v, ω), safety filter, checkpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mesa_deploy.crowd.presets import tb3_world
from mesa_deploy.errors import CheckpointError
from mesa_deploy.nav.scan import ScanData
from mesa_deploy.policy.checkpoint import save_checkpoint
from mesa_deploy.policy.lookahead import current_joint_state
from mesa_deploy.policy.networks import make_network
from mesa_deploy.policy.stack_policy import PolicyCore, StraightLineValue, crowd_state, load_policy_network


def free_scan(stamp_ns: int = 0, ranges: np.ndarray | None = None) -> ScanData:
    r = np.full(360, np.inf, np.float32) if ranges is None else ranges
    return ScanData(-math.pi, 2 * math.pi / 360, 0.06, 5.6, r, stamp_ns)


def test_crowd_state_matches_the_joint_state_of_the_inputs():
    pos = np.array([[2.0, 1.0], [5.0, -1.0]])
    vel = np.array([[-0.5, 0.0], [0.0, 0.3]])
    rad = np.array([0.25, 0.3])
    cs = crowd_state(np.array([1.0, 0.0, 0.5]), 0.2, np.array([3.0, 0.0]), pos, vel, rad)
    js = current_joint_state(tb3_world(), cs)
    assert cs.batch_size == 1 and js.mask.sum() == 2
    assert math.isclose(js.robot[0, 0], 2.0, rel_tol=1e-6)  # d_g
    # robot velocity = v along the heading (0.5 rad), expressed in the goal frame (x along +x here)
    assert np.allclose(js.robot[0, 1:3], 0.2 * np.array([math.cos(0.5), math.sin(0.5)]), atol=1e-6)
    assert math.isclose(js.robot[0, 5], 0.5, rel_tol=1e-6)  # heading relative to the goal direction
    # nearest human last; its features: relative position, velocity, radius, distance, r + r_robot
    near = js.humans[0, -1]
    assert np.allclose(near[:2], [1.0, 1.0]) and np.allclose(near[2:4], [-0.5, 0.0])
    assert math.isclose(near[5], math.sqrt(2), rel_tol=1e-6) and math.isclose(
        near[6], 0.25 + 0.2, rel_tol=1e-6
    )


def test_no_humans_gives_one_masked_slot():
    cs = crowd_state(np.zeros(3), 0.0, np.array([1.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    assert cs.human_pos.shape == (1, 1, 2) and not cs.human_active.any()


def test_straight_line_policy_drives_at_full_speed_towards_a_free_goal():
    core = PolicyCore(StraightLineValue(tb3_world()))
    cs = crowd_state(
        np.array([0.0, 0.0, 0.0]), 0.2, np.array([3.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    )
    d = core.decide(cs, free_scan(), 0, 0)
    assert d.reason == "ok"
    assert math.isclose(d.v_mps, 0.22, rel_tol=1e-6)
    # no rotation-free action exists: the two smallest of the 16 are ±ω_max·Δt/15 → |ω| = 2.84/15 ≈ 0.19 rad/s
    assert abs(d.w_radps) < 0.2


def test_straight_line_policy_turns_towards_a_goal_behind_it():
    core = PolicyCore(StraightLineValue(tb3_world()))
    cs = crowd_state(
        np.array([0.0, 0.0, 0.0]), 0.0, np.array([0.0, 3.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    )
    d = core.decide(cs, free_scan(), 0, 0)
    assert d.w_radps > 2.0  # goal on the left: turn left at (close to) the full rate


def test_lidar_obstacle_ahead_stops_but_allows_turning():
    core = PolicyCore(StraightLineValue(tb3_world()))
    ranges = np.full(360, np.inf, np.float32)
    ranges[175:185] = 0.15  # a return ~0.12 m in front of the robot centre (beam 180 = forward)
    cs = crowd_state(np.zeros(3), 0.2, np.array([3.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    d = core.decide(cs, free_scan(ranges=ranges), 0, 0)
    assert d.reason == "obstacle" and d.v_mps == 0.0 and d.v_raw_mps > 0


def test_stale_inputs_stop_the_robot():
    core = PolicyCore(StraightLineValue(tb3_world()))
    cs = crowd_state(np.zeros(3), 0.2, np.array([3.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    d = core.decide(cs, free_scan(0), now_ns=2_000_000_000, input_ns=0)
    assert (d.v_mps, d.w_radps, d.reason) == (0.0, 0.0, "stale_input")


def test_a_saved_mesa_checkpoint_loads_and_gives_commands_within_limits(tmp_path):
    torch.manual_seed(0)
    net = make_network("mesa", robot_dim=6)
    path = tmp_path / "m.pt"
    save_checkpoint(path, net, policy_name="mesa-tb3", config={})
    loaded, desc = load_policy_network(str(path))
    assert "mesa-tb3" in desc
    for mode in ("lookahead", "head"):
        core = PolicyCore(loaded, mode=mode)
        cs = crowd_state(
            np.zeros(3),
            0.1,
            np.array([2.0, 1.0]),
            np.array([[1.0, 0.5]]),
            np.array([[0.0, -0.3]]),
            np.array([0.25]),
        )
        d = core.decide(cs, free_scan(), 0, 0)
        assert 0.0 <= d.v_mps <= 0.22 and abs(d.w_radps) <= 2.84 + 1e-9
        assert 0 <= d.action_index < 81


def test_holonomic_checkpoint_and_missing_file_are_refused(tmp_path):
    path = tmp_path / "h.pt"
    save_checkpoint(path, make_network("mesa", robot_dim=5), policy_name="mesa-paper", config={})
    with pytest.raises(CheckpointError, match="robot_dim is 5"):
        load_policy_network(str(path))
    with pytest.raises(CheckpointError, match="checkpoint file not found"):
        load_policy_network(str(tmp_path / "nope.pt"))
