"""The numba step kernels equal the numpy formulas they replace (world.transition, the old pref. velocity)."""

from __future__ import annotations

import numpy as np
import pytest

from mesa_deploy.crowd.scenarios import make_episode
from mesa_deploy.crowd.world import WorldConfig, human_preferred_velocity, reset, step, transition
from mesa_deploy.crowd.world_kernels import transition_kernel


def preferred_velocity_reference(cfg: WorldConfig, state) -> np.ndarray:
    """The numpy formula: goal direction at the preferred speed plus the cohesion pull, capped."""
    to_goal = state.human_goal - state.human_pos
    dist = np.hypot(to_goal[..., 0], to_goal[..., 1])
    speed = np.minimum(state.human_v_pref, dist / cfg.dt_s)
    pref = to_goal / np.maximum(dist, 1e-9)[..., None] * speed[..., None]
    if cfg.cohesion_gain_hz > 0 and state.human_pos.shape[1] > 1:
        same = (state.human_group[:, :, None] == state.human_group[:, None, :]) & state.human_active[
            :, None, :
        ]
        count = same.sum(-1, keepdims=True)
        centre = np.einsum("bij,bjk->bik", same.astype(float), state.human_pos - state.human_offset)
        slot = centre / np.maximum(count, 1) + state.human_offset
        walking = (dist > 1e-6)[..., None] & (count > 1)
        pref = pref + np.where(walking, cfg.cohesion_gain_hz * (slot - state.human_pos), 0.0)
        pnorm = np.hypot(pref[..., 0], pref[..., 1])
        pref = pref * np.minimum(1.0, state.human_v_pref / np.maximum(pnorm, 1e-9))[..., None]
    return np.where(state.human_active[..., None], pref, 0.0)


def mixed_state(seed: int):
    """A batch of grouped and corridor episodes (different N, walls), moved a few random steps."""
    cfg = WorldConfig()
    names = ["grouped-10", "corridor", "grouped-15", "circle-crossing"]
    state = reset(cfg, [make_episode(names[k % 4], seed + k) for k in range(6)])
    rng = np.random.default_rng(seed)
    for _ in range(int(rng.integers(0, 30))):
        state, _ = step(cfg, state, rng.uniform(-1, 1, (state.batch_size, 2)))
    return cfg, state, rng


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_preferred_velocity_kernel_equals_the_numpy_formula(seed):
    cfg, state, _ = mixed_state(seed)
    np.testing.assert_allclose(
        human_preferred_velocity(cfg, state), preferred_velocity_reference(cfg, state), rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_transition_kernel_equals_world_transition(seed):
    """Random robot moves, some into walls and humans: every field agrees with the numpy transition."""
    cfg, state, rng = mixed_state(seed)
    B = state.batch_size
    h_vel = rng.uniform(-1.5, 1.5, state.human_vel.shape)
    h_new = state.human_pos + h_vel * cfg.dt_s
    for scale in (0.3, 3.0):
        r_new = state.robot_pos + rng.uniform(-scale, scale, (B, 2))
        # aim some moves straight at a human so collisions occur
        r_new[::2] = state.human_pos[::2, 0] + rng.uniform(-0.2, 0.2, (len(r_new[::2]), 2))
        ref = transition(
            cfg,
            robot_pos=state.robot_pos,
            robot_new=r_new,
            robot_goal=state.robot_goal,
            human_pos=state.human_pos,
            human_new=h_new,
            human_vel=h_vel,
            human_radius=state.human_radius,
            human_active=state.human_active,
            walls=state.walls,
        )
        out = [np.empty(B), np.empty(B), np.empty(B, bool), np.empty(B, bool), np.empty(B), np.empty(B)]
        wz = cfg.warning_zone
        transition_kernel(
            state.robot_pos,
            r_new,
            state.robot_goal,
            state.human_pos,
            h_new,
            h_vel,
            state.human_radius,
            state.human_active,
            state.walls,
            cfg.robot.radius_m,
            cfg.goal_radius_m,
            wz.t_step_s,
            wz.k_step,
            wz.min_extent_m,
            wz.angle_wide_rad,
            wz.angle_decay_spm,
            wz.angle_narrow_rad,
            *out,
        )
        min_gap, min_wz, collided, reached, d_before, d_after = out
        np.testing.assert_allclose(min_gap, ref.min_gap, rtol=0, atol=1e-12)
        np.testing.assert_allclose(min_wz, ref.min_wz_gap, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(collided, ref.collided)
        np.testing.assert_array_equal(reached, ref.reached)
        np.testing.assert_allclose(d_before, ref.goal_dist_before, rtol=0, atol=1e-12)
        np.testing.assert_allclose(d_after, ref.goal_dist_after, rtol=0, atol=1e-12)
    assert ref.collided.any() and not ref.collided.all()
