"""Tests for the social force human model (mesa_deploy/crowd/social_force.py).

Tiers: closed form (relaxation, force magnitudes), equivalence (vectorised == per-agent loops, batched ==
separate runs), properties (speed limit, walls never crossed) and small end-to-end crowds.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.crowd.social_force import SocialForceConfig, social_force_velocities, social_forces
from mesa_deploy.errors import ConfigError

CFG = SocialForceConfig()
DT = 0.25


# ----------------------------------------------------------------------------- loop reference
def _ref_profile(cfg, overlap, rng):
    if cfg.linear_social_in_overlap and overlap > 0:
        return 1 + overlap / rng, 1 / rng
    v = np.exp(min(overlap, 50 * rng) / rng)
    return v, v / rng


def _ref_step(pos, vel, pref, rad, vmax, act, dt, cfg, walls=None, ep=None, ev=None, er=None, ea=None):
    """Per-agent, per-pair Python loops of the same coupled backward-Euler Newton step (module docstring)."""
    B, N, _ = pos.shape
    E = 0 if ep is None else ep.shape[1]
    k_m = cfg.body_stiffness_kg_per_s2 / cfg.mass_kg
    kappa_m = cfg.friction_kg_per_m_s / cfg.mass_kg
    h = dt / cfg.relaxation_time_s
    lam = cfg.anisotropy_lambda
    out = np.zeros((B, N, 2))
    for b in range(B):
        u = [vel[b, i].copy() if act[b, i] else np.zeros(2) for i in range(N)]
        for _ in range(cfg.implicit_iterations):
            A = np.zeros((2 * N, 2 * N))
            LK = np.zeros((2 * N, 2 * N))
            rhs = np.zeros(2 * N)
            for i in range(N):
                I = slice(2 * i, 2 * i + 2)
                A[I, I] = (1 + h) * np.eye(2)
                if not act[b, i]:
                    continue
                qi = pos[b, i] + dt * u[i]
                sp = np.hypot(*pref[b, i])
                e = pref[b, i] / sp if sp > 1e-9 else None
                F = np.zeros(2)

                def pair(n, overlap, strength, rng, e=e):
                    w = 1.0 if e is None else lam + (1 - lam) * 0.5 * (1 - np.dot(n, e))
                    val, slope = _ref_profile(cfg, overlap, rng)
                    g = max(overlap, 0.0)
                    t = np.array([-n[1], n[0]])
                    kb = dt * dt * (strength * w * slope + k_m * (overlap > 0)) * np.outer(n, n)
                    cb = dt * kappa_m * g * np.outer(t, t)
                    return (strength * w * val + k_m * g) * n, kb, cb, kappa_m * g, t

                for j in range(N + E):
                    if j == i:
                        continue
                    if j < N:
                        if not act[b, j]:
                            continue
                        qj, rj, scale = pos[b, j] + dt * u[j], rad[b, j], 1.0
                    else:
                        if not ea[b, j - N]:
                            continue
                        qj, rj = ep[b, j - N] + dt * ev[b, j - N], er[b, j - N]
                        scale = cfg.extra_responsibility
                    diff = qi - qj
                    d = np.hypot(*diff)
                    if d >= cfg.neighbor_dist_m:
                        continue
                    n = diff / d if d >= 1e-9 else np.array([1.0 if i < j else -1.0, 0.0])
                    f, kb, cb, c, t = pair(
                        n, rad[b, i] + rj - d, cfg.agent_strength_mps2 * scale, cfg.agent_range_m
                    )
                    F += f
                    A[I, I] += kb + cb
                    LK[I, I] += kb
                    if j < N:
                        J = slice(2 * j, 2 * j + 2)
                        A[I, J] -= kb + cb
                        LK[I, J] -= kb
                    else:
                        F += c * np.dot(ev[b, j - N], t) * t
                if walls is not None:
                    for seg in walls[b]:
                        if not np.all(np.isfinite(seg)):
                            continue
                        a, c2 = seg[:2], seg[2:]
                        ab = c2 - a
                        L2 = np.dot(ab, ab)
                        s = 0.0 if L2 == 0 else min(max(np.dot(qi - a, ab) / L2, 0.0), 1.0)
                        diff = qi - (a + s * ab)
                        d = np.hypot(*diff)
                        if d >= cfg.neighbor_dist_m:
                            continue
                        n = diff / d  # tests never put a centre exactly on a wall
                        f, kb, cb, _, _ = pair(n, rad[b, i] - d, cfg.wall_strength_mps2, cfg.wall_range_m)
                        F += f
                        A[I, I] += kb + cb
                        LK[I, I] += kb
                rhs[I] = vel[b, i] + h * pref[b, i] + dt * F
            rhs += LK @ np.concatenate(u)
            sol = np.linalg.solve(A, rhs).reshape(N, 2)
            u = []
            for i in range(N):
                v = sol[i] if act[b, i] else np.zeros(2)
                speed = np.hypot(*v)
                u.append(v * vmax[b, i] / speed if speed > vmax[b, i] else v)
        out[b] = np.array(u)
    return out


def _random_crowd(rng, B, N, W=3, E=1, spread=2.0):
    pos = rng.uniform(-spread, spread, (B, N, 2))
    vel = rng.uniform(-1.0, 1.0, (B, N, 2))
    pref = rng.uniform(-1.5, 1.5, (B, N, 2))
    pref[:, 0] = 0.0  # one human with no desired direction per episode (isotropic weight)
    rad = rng.uniform(0.2, 0.6, (B, N))
    vmax = rng.uniform(0.5, 1.8, (B, N))
    act = rng.random((B, N)) > 0.2
    walls = rng.uniform(-3.0, 3.0, (B, W, 4))
    walls[:, -1] = np.nan  # padding row
    ep = rng.uniform(-spread, spread, (B, E, 2))
    ev = rng.uniform(-1.0, 1.0, (B, E, 2))
    er = np.full((B, E), 0.3)
    ea = rng.random((B, E)) > 0.3
    return pos, vel, pref, rad, vmax, act, walls, ep, ev, er, ea


def _goal_pref(pos, goal, speed, dt=DT):
    d = goal - pos
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    return d / np.maximum(dist, 1e-12) * np.minimum(speed[..., None], dist / dt)


def _walk(pos, goal, radius, speed, steps, cfg=CFG, walls=None, dt=DT):
    """Roll humans towards their goals (world-style p' = p + dt v'); yields positions after each step."""
    vel = np.zeros_like(pos)
    act = np.ones(pos.shape[:2], bool)
    for _ in range(steps):
        pref = _goal_pref(pos, goal, speed, dt)
        vel = social_force_velocities(pos, vel, pref, radius, speed, act, dt, cfg, walls=walls)
        pos = pos + dt * vel
        yield pos


def _max_overlap(pos, radius):
    diff = pos[:, :, None] - pos[:, None]
    d = np.linalg.norm(diff, axis=-1)
    ov = radius[:, :, None] + radius[:, None] - d
    N = pos.shape[1]
    ov[:, np.arange(N), np.arange(N)] = -np.inf
    return ov.max()


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    "field,value",
    [
        ("relaxation_time_s", 0.0),
        ("agent_range_m", -1.0),
        ("anisotropy_lambda", 1.5),
        ("friction_kg_per_m_s", -1.0),
        ("implicit_iterations", 0),
        ("mass_kg", float("nan")),
    ],
)
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=field):
        SocialForceConfig(**{field: value})


def test_default_constants_follow_helbing_2000():
    assert CFG.agent_strength_mps2 == pytest.approx(2000.0 / 80.0)
    assert (CFG.agent_range_m, CFG.relaxation_time_s, CFG.mass_kg) == (0.08, 0.5, 80.0)
    assert (CFG.body_stiffness_kg_per_s2, CFG.friction_kg_per_m_s) == (1.2e5, 2.4e5)


def test_shape_errors_name_the_argument():
    z = np.zeros((1, 2, 2))
    with pytest.raises(ValueError, match="radius"):
        social_force_velocities(z, z, z, np.zeros((1, 3)), np.ones((1, 2)), np.ones((1, 2), bool), DT)
    with pytest.raises(ValueError, match="dt"):
        social_force_velocities(z, z, z, np.ones((1, 2)), np.ones((1, 2)), np.ones((1, 2), bool), 0.0)
    with pytest.raises(ValueError, match="walls"):
        social_force_velocities(
            z, z, z, np.ones((1, 2)), np.ones((1, 2)), np.ones((1, 2), bool), DT, walls=np.zeros((2, 1, 4))
        )


# ----------------------------------------------------------------------------- closed form
def test_lone_agent_relaxes_exponentially_with_tau():
    """v(t) = v0 + (v(0) - v0) exp(-t/tau) for a lone human (HFV 2000 eq. 1 with no interactions)."""
    dt = 2e-3
    v0 = np.array([1.2, -0.5])
    v_init = np.array([-0.3, 0.4])
    pos, vel = np.zeros((1, 1, 2)), v_init[None, None].copy()
    pref = v0[None, None]
    one = np.ones((1, 1))
    worst = 0.0
    for n in range(1, 751):
        vel = social_force_velocities(pos, vel, pref, 0.3 * one, 10 * one, one > 0, dt)
        pos = pos + dt * vel
        exact = v0 + (v_init - v0) * np.exp(-n * dt / CFG.relaxation_time_s)
        worst = max(worst, np.abs(vel[0, 0] - exact).max())
    # backward Euler's global error, to first order in dt: max_t (dt t / (2 tau^2)) e^(-t/tau) |v(0) - v0|
    # = (dt / (2 tau)) e^-1 |v(0) - v0| (at t = tau), i.e. 1.1e-3 here
    bound = dt / (2 * CFG.relaxation_time_s) * np.exp(-1) * np.abs(v_init - v0).max()
    assert worst < 1.01 * bound
    assert np.abs(vel[0, 0] - v0).max() < 0.1  # after 3 tau it is within e^-3 of v0


def test_lone_agent_matches_backward_euler_recurrence_at_world_dt():
    v0 = np.array([0.8, 0.6])
    vel = np.zeros((1, 1, 2))
    one = np.ones((1, 1))
    h = DT / CFG.relaxation_time_s
    for n in range(1, 9):
        vel = social_force_velocities(
            np.zeros((1, 1, 2)), vel, v0[None, None], 0.3 * one, 5 * one, one > 0, DT
        )
        np.testing.assert_allclose(vel[0, 0], v0 * (1 - (1 + h) ** -n), atol=1e-12)


def test_pair_social_force_magnitude_and_anisotropy():
    """|f_ij| = w A exp((r_ij - d_ij)/B) along n_ij, w = lambda + (1 - lambda)(1 + cos phi)/2."""
    d = 1.0
    pos = np.array([[[0.0, 0.0], [d * np.cos(np.pi / 3), d * np.sin(np.pi / 3)]]])
    pref = np.array([[[1.0, 0.0], [0.0, 0.0]]])  # human 0 walks along +x, human 1 stands
    rad = np.array([[0.3, 0.3]])
    f = social_forces(pos, np.zeros((1, 2, 2)), pref, rad, np.ones((1, 2), bool)).agent[0]
    lam = CFG.anisotropy_lambda
    base = 25.0 * np.exp((0.6 - 1.0) / 0.08)
    w0 = lam + (1 - lam) * (1 + 0.5) / 2  # j seen at 60 deg: cos phi = 0.5 -> w = 0.875
    assert w0 == pytest.approx(0.875)
    n01 = (pos[0, 0] - pos[0, 1]) / d
    np.testing.assert_allclose(f[0], w0 * base * n01, rtol=1e-12)
    np.testing.assert_allclose(f[1], 1.0 * base * -n01, rtol=1e-12)  # no desired direction: w = 1


@pytest.mark.parametrize("linear", [False, True])
def test_pair_contact_body_and_friction_terms(linear):
    """Overlap: (A e^{delta/B} + k delta/m) n + kappa delta/m (dv . t) t (HFV 2000 eq. 2); with the
    linear continuation the social part is A (1 + delta/B)."""
    cfg = dataclasses.replace(CFG, linear_social_in_overlap=linear)
    delta = 0.05
    pos = np.array([[[0.0, 0.0], [0.6 - delta, 0.0]]])
    vel = np.array([[[0.0, 0.5], [0.0, -0.3]]])
    f = social_forces(pos, vel, np.zeros((1, 2, 2)), np.full((1, 2), 0.3), np.ones((1, 2), bool), cfg).agent
    radial = 25.0 * ((1 + delta / 0.08) if linear else np.exp(delta / 0.08)) + 1.2e5 / 80 * delta
    tangential = 2.4e5 / 80 * delta * (-0.3 - 0.5)  # relative sliding velocity along y is -0.8 m/s
    n01, t01 = np.array([-1.0, 0.0]), np.array([0.0, -1.0])
    expected0 = radial * n01 + 2.4e5 / 80 * delta * np.dot(vel[0, 1] - vel[0, 0], t01) * t01
    np.testing.assert_allclose(f[0, 0], expected0, rtol=1e-12)
    assert expected0[1] == pytest.approx(tangential)  # friction slows the relative sliding
    np.testing.assert_allclose(f[0, 1], -expected0, rtol=1e-12)  # Newton's third law


def test_wall_force_points_away_and_decays():
    wall = np.array([[-5.0, 0.0, 5.0, 0.0], [np.nan] * 4])
    cfg = dataclasses.replace(CFG, anisotropy_lambda=1.0)
    mags = []
    for y in (0.35, 0.45, 0.6, 0.9):
        pos = np.array([[[0.3, y]]])
        f = social_forces(
            pos,
            np.zeros((1, 1, 2)),
            np.zeros((1, 1, 2)),
            np.full((1, 1), 0.3),
            np.ones((1, 1), bool),
            cfg,
            walls=wall,
        ).wall[0, 0]
        assert abs(f[0]) < 1e-12 * f[1] and f[1] > 0
        assert f[1] == pytest.approx(25.0 * np.exp((0.3 - y) / 0.08), rel=1e-12)
        mags.append(f[1])
    assert all(a > b for a, b in itertools.pairwise(mags))
    # the NaN padding row changes nothing
    f1 = social_forces(
        pos,
        np.zeros((1, 1, 2)),
        np.zeros((1, 1, 2)),
        np.full((1, 1), 0.3),
        np.ones((1, 1), bool),
        cfg,
        walls=wall[:1],
    ).wall
    f2 = social_forces(
        pos,
        np.zeros((1, 1, 2)),
        np.zeros((1, 1, 2)),
        np.full((1, 1), 0.3),
        np.ones((1, 1), bool),
        cfg,
        walls=wall,
    ).wall
    np.testing.assert_array_equal(f1, f2)


def test_wall_contact_body_force_and_friction_oppose_penetration_and_sliding():
    """HFV 2000 eq. 3 at overlap delta = 0.05 m while sliding along the wall at 1 m/s."""
    delta = 0.05
    pos = np.array([[[0.0, 0.3 - delta]]])
    vel = np.array([[[1.0, 0.0]]])
    f = social_forces(
        pos,
        vel,
        np.zeros((1, 1, 2)),
        np.full((1, 1), 0.3),
        np.ones((1, 1), bool),
        walls=np.array([[-5.0, 0.0, 5.0, 0.0]]),
    ).wall[0, 0]
    normal = 25.0 * (1 + delta / 0.08) + 1.2e5 / 80 * delta
    np.testing.assert_allclose(f, [-2.4e5 / 80 * delta * 1.0, normal], rtol=1e-12)


# ----------------------------------------------------------------------------- walls are never crossed
@settings(max_examples=25, deadline=None)
@given(
    angle=st.floats(0.05, np.pi - 0.05),
    speed=st.floats(0.5, 2.0),
    radius=st.floats(0.2, 0.6),
    start=st.floats(0.0, 2.0),
)
def test_agent_walking_into_a_wall_never_crosses_it(angle, speed, radius, start):
    """Goal 3 m behind the wall y = 0: the centre stays above it and overlap stays shallow."""
    wall = np.array([[-50.0, 0.0, 50.0, 0.0]])
    pos = np.array([[[0.0, radius + 0.01 + start]]])
    goal = pos + 4.0 * np.array([np.cos(angle), -np.sin(angle)])
    sp = np.full((1, 1), speed)
    prev = pos
    for p in _walk(pos, goal, np.full((1, 1), radius), sp, 40, walls=wall):
        assert p[0, 0, 1] > 0.0 and prev[0, 0, 1] > 0.0
        assert p[0, 0, 1] > radius - 0.05  # body overlap with the wall < 5 cm
        prev = p


def test_agent_walking_along_a_wall_stays_beside_it():
    wall = np.array([[-50.0, 0.0, 50.0, 0.0]])
    pos = np.array([[[-5.0, 0.32]]])
    goal = np.array([[[5.0, 0.25]]])  # goal slightly inside the wall's reach
    ys = [p[0, 0, 1] for p in _walk(pos, goal, np.full((1, 1), 0.3), np.full((1, 1), 1.5), 40, walls=wall)]
    assert min(ys) > 0.25
    assert max(ys) < 0.8  # it is repelled, not thrown away


# ----------------------------------------------------------------------------- small crowds
def test_head_on_pair_arrives_without_deep_overlap():
    """Two humans swap ends of an 8 m corridor-free line; +-0.02 m lateral offsets break the symmetry
    (with exact symmetry all forces are collinear and the classic model stalls face to face)."""
    pos = np.array([[[-4.0, 0.02], [4.0, -0.02]]])
    goal = np.array([[[4.0, 0.0], [-4.0, 0.0]]])
    rad = np.full((1, 2), 0.3)
    worst = -np.inf
    for p in _walk(pos, goal, rad, np.ones((1, 2)), 100):
        worst = max(worst, _max_overlap(p, rad))
    assert worst < 0.05
    assert np.linalg.norm(p - goal, axis=-1).max() < 0.05


def test_exactly_symmetric_head_on_pair_stalls():
    """Documents the classic model's known deadlock: no lateral force when perfectly aligned."""
    pos = np.array([[[-4.0, 0.0], [4.0, 0.0]]])
    goal = np.array([[[4.0, 0.0], [-4.0, 0.0]]])
    for p in _walk(pos, goal, np.full((1, 2), 0.3), np.ones((1, 2)), 100):
        pass
    assert np.abs(p[..., 1]).max() < 1e-12
    assert p[0, 0, 0] < 0.0 < p[0, 1, 0]


def test_ten_humans_swap_on_a_circle():
    """CrowdNav-style circle crossing, radius 6 m, 10 humans at 1 m/s, +-0.05 m start noise; 40 s limit."""
    N = 10
    ang = 2 * np.pi * np.arange(N) / N
    ring = 6.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)[None]
    rng = np.random.default_rng(3)
    pos = ring + rng.uniform(-0.05, 0.05, ring.shape)
    goal = -ring
    rad = np.full((1, N), 0.3)
    worst, arrived_at = -np.inf, None
    for k, p in enumerate(_walk(pos, goal, rad, np.ones((1, N)), int(40 / DT)), start=1):
        worst = max(worst, _max_overlap(p, rad))
        if np.linalg.norm(p - goal, axis=-1).max() < 0.2:
            arrived_at = k * DT
            break
    assert arrived_at is not None and arrived_at <= 40.0
    assert worst < 0.05


def test_heterogeneous_circle_crowds_arrive_without_deep_overlap():
    """Paper-like humans (radius U[0.2, 0.6] m, speed U[0.5, 1.8] m/s), 16 batched circle crossings."""
    B, N = 16, 10
    ang = 2 * np.pi * np.arange(N) / N
    ring = np.repeat(6.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)[None], B, axis=0)
    rng = np.random.default_rng(0)
    pos = ring + rng.uniform(-0.05, 0.05, ring.shape)
    rad = rng.uniform(0.2, 0.6, (B, N))
    speed = rng.uniform(0.5, 1.8, (B, N))
    worst = -np.inf
    for p in _walk(pos, -ring, rad, speed, int(40 / DT)):
        worst = max(worst, _max_overlap(p, rad))
    assert worst < 0.05
    assert np.linalg.norm(p + ring, axis=-1).max() < 0.3


# ----------------------------------------------------------------------------- properties
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 8))
def test_speed_never_exceeds_max(seed, n):
    rng = np.random.default_rng(seed)
    pos, vel, pref, rad, vmax, act, walls, ep, ev, er, ea = _random_crowd(rng, 2, n, spread=1.0)
    vel = vel * 5.0  # even from an over-speed state
    out = social_force_velocities(
        pos,
        vel,
        pref * 3,
        rad,
        vmax,
        act,
        DT,
        walls=walls,
        extra_pos=ep,
        extra_vel=ev,
        extra_radius=er,
        extra_active=ea,
    )
    speed = np.linalg.norm(out, axis=-1)
    assert np.all(np.isfinite(out))
    assert np.all(speed <= vmax * (1 + 1e-12))
    assert np.all(out[~act] == 0.0)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_vectorised_equals_loop_reference(seed):
    rng = np.random.default_rng(seed)
    pos, vel, pref, rad, vmax, act, walls, ep, ev, er, ea = _random_crowd(rng, 2, 5)
    cfg = dataclasses.replace(CFG, extra_responsibility=0.5, neighbor_dist_m=2.5)
    got = social_force_velocities(
        pos,
        vel,
        pref,
        rad,
        vmax,
        act,
        DT,
        cfg,
        walls=walls,
        extra_pos=ep,
        extra_vel=ev,
        extra_radius=er,
        extra_active=ea,
    )
    want = _ref_step(pos, vel, pref, rad, vmax, act, DT, cfg, walls, ep, ev, er, ea)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)


def test_vectorised_equals_loop_reference_in_contact_with_coincident_centres():
    rng = np.random.default_rng(7)
    pos, vel, pref, rad, vmax, act, walls, ep, ev, er, ea = _random_crowd(rng, 1, 6, spread=0.5)
    act[:] = True
    pos[0, 3] = pos[0, 2]  # same centre and same predicted centre -> fixed fallback directions
    vel[0, 3] = vel[0, 2]
    got = social_force_velocities(
        pos,
        vel,
        pref,
        rad,
        vmax,
        act,
        DT,
        walls=walls,
        extra_pos=ep,
        extra_vel=ev,
        extra_radius=er,
        extra_active=ea,
    )
    want = _ref_step(pos, vel, pref, rad, vmax, act, DT, CFG, walls, ep, ev, er, ea)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    assert np.all(np.isfinite(got))


def test_batched_equals_separate_runs():
    rng = np.random.default_rng(11)
    pos, vel, pref, rad, vmax, act, walls, ep, ev, er, ea = _random_crowd(rng, 4, 6)
    kw = {"walls": walls, "extra_pos": ep, "extra_vel": ev, "extra_radius": er, "extra_active": ea}
    batched = social_force_velocities(pos, vel, pref, rad, vmax, act, DT, **kw)
    for b in range(4):
        one = {k: v[b : b + 1] for k, v in kw.items()}
        single = social_force_velocities(
            pos[b : b + 1],
            vel[b : b + 1],
            pref[b : b + 1],
            rad[b : b + 1],
            vmax[b : b + 1],
            act[b : b + 1],
            DT,
            **one,
        )
        np.testing.assert_allclose(batched[b : b + 1], single, rtol=0, atol=1e-12)


def test_inactive_agents_get_zero_and_do_not_influence_others():
    rng = np.random.default_rng(5)
    pos, vel, pref, rad, vmax, act, walls, *_ = _random_crowd(rng, 2, 5, spread=1.0)
    act[:] = True
    base = social_force_velocities(pos, vel, pref, rad, vmax, act, DT, walls=walls)
    # add 3 inactive humans in the middle of the crowd, with NaN garbage in every field
    pad = lambda a, fill: np.concatenate([a, np.full((2, 3) + a.shape[2:], fill)], axis=1)
    pos2 = pad(pos, np.nan)
    pos2[:, 5:] = pos[:, :3] + 0.01  # or overlapping positions: must still be ignored
    out = social_force_velocities(
        pos2,
        pad(vel, np.nan),
        pad(pref, np.nan),
        pad(rad, 0.5),
        pad(vmax, 1.0),
        pad(act, False),
        DT,
        walls=walls,
    )
    np.testing.assert_array_equal(out[:, 5:], 0.0)
    np.testing.assert_allclose(out[:, :5], base, rtol=0, atol=1e-12)
    # an inactive extra agent (the robot when the episode is done) is ignored too
    out_x = social_force_velocities(
        pos,
        vel,
        pref,
        rad,
        vmax,
        act,
        DT,
        walls=walls,
        extra_pos=pos[:, :1],
        extra_vel=vel[:, :1],
        extra_radius=rad[:, :1],
        extra_active=np.zeros((2, 1), bool),
    )
    np.testing.assert_allclose(out_x, base, rtol=0, atol=1e-12)


def test_visible_robot_pushes_humans_and_responsibility_scales_it():
    pos = np.array([[[0.0, 0.0]]])
    robot = np.array([[[0.8, 0.0]]])
    args = (
        pos,
        np.zeros((1, 1, 2)),
        np.zeros((1, 1, 2)),
        np.full((1, 1), 0.3),
        np.ones((1, 1)),
        np.ones((1, 1), bool),
        DT,
    )
    kw = {"extra_pos": robot, "extra_vel": np.zeros((1, 1, 2)), "extra_radius": np.full((1, 1), 0.3)}
    alone = social_force_velocities(*args)
    pushed = social_force_velocities(*args, **kw)
    half = social_force_velocities(*args, dataclasses.replace(CFG, extra_responsibility=0.5), **kw)
    np.testing.assert_array_equal(alone, 0.0)
    assert pushed[0, 0, 0] < half[0, 0, 0] < 0.0 and abs(pushed[0, 0, 1]) < 1e-15


def test_deterministic():
    rng = np.random.default_rng(2)
    data = _random_crowd(rng, 3, 7)
    pos, vel, pref, rad, vmax, act, walls, ep, *_ = data
    a = social_force_velocities(pos, vel, pref, rad, vmax, act, DT, walls=walls, extra_pos=ep)
    b = social_force_velocities(
        pos.copy(), vel.copy(), pref.copy(), rad, vmax, act, DT, walls=walls, extra_pos=ep.copy()
    )
    np.testing.assert_array_equal(a, b)


def test_singular_newton_matrix_falls_back_to_the_symmetrised_one(monkeypatch):
    """With lambda = 1 the stiffness is symmetric, so the fallback must reproduce the normal result."""
    rng = np.random.default_rng(4)
    pos, vel, pref, rad, vmax, act, walls, ep, ev, er, ea = _random_crowd(rng, 2, 6, spread=1.0)
    cfg = dataclasses.replace(CFG, anisotropy_lambda=1.0)
    args = (pos, vel, pref, rad, vmax, act, DT, cfg)
    kw = {"walls": walls, "extra_pos": ep, "extra_vel": ev, "extra_radius": er, "extra_active": ea}
    want = social_force_velocities(*args, **kw)
    real_solve = np.linalg.solve
    calls = []

    def flaky_solve(a, b):
        calls.append(a.shape)
        if len(calls) % 2 == 1:  # the first try of every Newton iteration "is singular"
            raise np.linalg.LinAlgError("Singular matrix")
        return real_solve(a, b)

    monkeypatch.setattr(np.linalg, "solve", flaky_solve)
    got = social_force_velocities(*args, **kw)
    assert len(calls) == 2 * CFG.implicit_iterations
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("B,N", [(2, 0), (0, 3)])
def test_empty_batches(B, N):
    z, one = np.zeros((B, N, 2)), np.ones((B, N))
    out = social_force_velocities(
        z, z, z, one, one, one > 0, DT, walls=np.zeros((1, 4)), extra_pos=np.zeros((B, 1, 2))
    )
    assert out.shape == (B, N, 2)
