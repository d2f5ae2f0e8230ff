"""ORCA (mesa_deploy.crowd.orca): closed-form geometry, brute-force LP checks, equivalence, scenarios.

Reference scenario figures were measured with the RVO2 library: radius 0.3 m,
start noise +-0.05 m, dt 0.25 s, v_max 1 m/s, CrowdNav parameters (the OrcaConfig defaults).
"Overlap" is ``r_i + r_j - distance`` (and ``r - distance`` to walls), checked at step ends and at
the closest approach along each step (positions interpolate linearly within a step).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.crowd.orca import (
    OrcaConfig,
    box_polygons,
    obstacle_edges,
    orca_velocities,
    preferred_velocities,
    segment_edges,
    simulate_orca,
)
from mesa_deploy.crowd.orca_lp import lp_2d, lp_3d, solve_velocity
from mesa_deploy.crowd.orca_planes import agent_halfplane, obstacle_lines
from mesa_deploy.errors import ConfigError

DT = 0.25
R_AGENT = 0.3


# ---------------------------------------------------------------- helpers
def circle_swap(n: int, radius: float, noise: float, seeds) -> tuple[np.ndarray, np.ndarray]:
    """CrowdNav circle crossing: starts on a circle plus uniform noise, goal = -start. (B, N, 2)."""
    angle = 2.0 * np.pi * np.arange(n) / n
    ring = radius * np.stack([np.cos(angle), np.sin(angle)], -1)
    starts = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        starts.append(ring + rng.uniform(-noise, noise, ring.shape))
    pos = np.array(starts)
    return pos, -pos


def pair_overlap(traj: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Deepest pair overlap per episode [m]: (at step ends, along steps). traj (T+1, B, N, 2)."""
    a = traj[:-1]
    dp = a[..., :, None, :] - a[..., None, :, :]  # (T, B, N, N, 2)
    dv = (traj[1:] - a)[..., :, None, :] - (traj[1:] - a)[..., None, :, :]
    vv = (dv * dv).sum(-1)
    s = np.clip(-(dp * dv).sum(-1) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
    along = np.linalg.norm(dp + s[..., None] * dv, axis=-1)
    ends = np.linalg.norm(traj[1:, ..., :, None, :] - traj[1:, ..., None, :, :], axis=-1)
    n = traj.shape[2]
    iu = np.triu_indices(n, 1)
    ov_along = (2 * radius - along[..., iu[0], iu[1]]).max(axis=(0, 2))
    ov_ends = (2 * radius - ends[..., iu[0], iu[1]]).max(axis=(0, 2))
    return ov_ends, ov_along


def point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points x (..., 2) to segments a-b (..., 2)."""
    e = b - a
    ee = (e * e).sum(-1)
    s = np.clip(((x - a) * e).sum(-1) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
    return np.linalg.norm(x - (a + s[..., None] * e), axis=-1)


def segments_intersect(p, q, a, b) -> np.ndarray:
    """Proper crossing of segments p-q and a-b (touching and collinear cases show up as distance 0
    in :func:`segment_segment_distance` through the end-point distances)."""

    def orient(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
            w[..., 0] - u[..., 0]
        )

    return (orient(p, q, a) * orient(p, q, b) < 0) & (orient(a, b, p) * orient(a, b, q) < 0)


def segment_segment_distance(p, q, a, b) -> np.ndarray:
    """Exact distance between segments p-q and a-b (broadcast over leading dims)."""
    p, q, a, b = np.broadcast_arrays(p, q, a, b)
    d = np.minimum.reduce(
        [
            point_segment_distance(p, a, b),
            point_segment_distance(q, a, b),
            point_segment_distance(a, p, q),
            point_segment_distance(b, p, q),
        ]
    )
    return np.where(segments_intersect(p, q, a, b), 0.0, d)


def wall_clearance(traj: np.ndarray, walls: np.ndarray) -> float:
    """Smallest distance [m] between any agent's path (within steps) and any wall."""
    p, q = traj[:-1], traj[1:]
    return min(segment_segment_distance(p, q, w[:2], w[2:]).min() for w in walls)


def arrival_error(traj: np.ndarray, goals: np.ndarray) -> np.ndarray:
    return np.linalg.norm(traj[-1] - goals, axis=-1)


def line_violation(lines: np.ndarray, v: np.ndarray) -> np.ndarray:
    """violation_i(v) = det(d_i, p_i - v) for lines (L, 4) and velocities (..., 2) -> (..., L)."""
    px, py, dx, dy = (lines[:, k] for k in range(4))
    return dx * (py - v[..., 1:2]) - dy * (px - v[..., 0:1])


def random_lines(rng, n: int) -> np.ndarray:
    ang = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([rng.uniform(-1.5, 1.5, (n, 2)), np.cos(ang), np.sin(ang)])


# ---------------------------------------------------------------- config and input checks
@pytest.mark.parametrize(
    "field, value",
    [
        ("neighbor_dist_m", 0.0),
        ("max_neighbors", -1),
        ("max_neighbors", 2.5),
        ("time_horizon_s", -1.0),
        ("time_horizon_obst_s", float("nan")),
        ("radius_margin_m", -0.1),
        ("extra_responsibility", 1.5),
        ("extra_responsibility", 0.0),
    ],
)
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=f"OrcaConfig.{field}"):
        OrcaConfig(**{field: value})


def test_shape_errors_name_the_array():
    pos = np.zeros((2, 3, 2))
    ok = {
        "vel": np.zeros((2, 3, 2)),
        "pref_vel": np.zeros((2, 3, 2)),
        "radius": np.ones((2, 3)),
        "max_speed": np.ones((2, 3)),
        "active": np.ones((2, 3), bool),
        "dt": DT,
    }
    with pytest.raises(ValueError, match=r"radius must have shape \(2, 3\), got \(3,\)"):
        orca_velocities(pos, **{**ok, "radius": np.ones(3)})
    with pytest.raises(ValueError, match="walls must have shape"):
        orca_velocities(pos, **ok, walls=np.zeros((3, 1, 4)))
    with pytest.raises(ValueError, match="dt must be"):
        orca_velocities(pos, **{**ok, "dt": 0.0})
    with pytest.raises(ValueError, match="extra_pos needs extra_vel"):
        orca_velocities(pos, **ok, extra_pos=np.zeros((2, 1, 2)))


# ---------------------------------------------------------------- half-plane geometry
def _min_distance_over_horizon(p: np.ndarray, rel: np.ndarray, tau: float) -> np.ndarray:
    """min over t in [0, tau] of |p - t rel| (B at relative position p, moving with -rel)."""
    rr = (rel * rel).sum(-1)
    t = np.clip((p * rel).sum(-1) / np.where(rr > 0, rr, 1.0), 0.0, tau)
    return np.linalg.norm(p - t[..., None] * rel, axis=-1)


@settings(max_examples=300, deadline=None)
@given(
    p=st.tuples(st.floats(-6, 6), st.floats(-6, 6)),
    va=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
    vb=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
    big_r=st.floats(0.2, 1.5),
    seed=st.integers(0, 2**31),
)
def test_agent_halfplanes_are_tangent_and_reciprocally_safe(p, va, vb, big_r, seed):
    """v_rel + u lies on the boundary of VO^tau, and any pair of velocities taken from A's and B's
    half-planes is collision-free for tau (the paper's reciprocity theorem, §4)."""
    p, va, vb = np.array(p), np.array(va), np.array(vb)
    if p @ p <= (big_r + 1e-3) ** 2:
        return
    tau = 5.0
    a_line = np.array(agent_halfplane(*p, *(va - vb), *va, big_r, 1 / tau, 1 / DT, 0.5, 1.0))
    b_line = np.array(agent_halfplane(*(-p), *(vb - va), *vb, big_r, 1 / tau, 1 / DT, 0.5, -1.0))
    u = 2.0 * (a_line[:2] - va)
    # Closed form: a point on the VO boundary grazes B within the horizon: min distance == R.
    graze = _min_distance_over_horizon(p, va - vb + u, tau)
    assert graze == pytest.approx(big_r, abs=1e-9)
    # B's half-plane is A's mirrored (u_B = -u_A, n_B = -n_A).
    np.testing.assert_allclose(b_line[2:], -a_line[2:], atol=1e-12)
    np.testing.assert_allclose(b_line[:2] - vb, -(a_line[:2] - va), atol=1e-12)
    # Velocities inside both half-planes never collide within tau.
    rng = np.random.default_rng(seed)
    d = a_line[2:]
    n = np.array([-d[1], d[0]])  # A's permitted side
    wa = a_line[:2] + rng.uniform(0, 2, (64, 1)) * n + rng.uniform(-3, 3, (64, 1)) * d
    wb = b_line[:2] - rng.uniform(0, 2, (64, 1)) * n + rng.uniform(-3, 3, (64, 1)) * d
    assert _min_distance_over_horizon(p, wa - wb, tau).min() >= big_r - 1e-9


def test_agent_halfplane_u_is_the_shortest_way_out():
    """|u| equals the distance from v_rel to a densely sampled VO boundary (cut-off arc + legs)."""
    rng = np.random.default_rng(3)
    tau = 5.0
    checked = 0
    for _ in range(200):
        p = rng.uniform(-5, 5, 2)
        big_r = rng.uniform(0.3, 1.2)
        if p @ p <= big_r**2 * 1.01:
            continue
        va, vb = rng.uniform(-2, 2, (2, 2))
        line = agent_halfplane(*p, *(va - vb), *va, big_r, 1 / tau, 1 / DT, 0.5, 1.0)
        u_len = 2.0 * np.linalg.norm(np.array(line[:2]) - va)
        dist = np.linalg.norm(p)
        centre, rho = p / tau, big_r / tau
        phi = np.linspace(0, 2 * np.pi, 40001)
        arc = centre + rho * np.stack([np.cos(phi), np.sin(phi)], -1)
        front = arc[(arc - centre) @ (-centre) >= rho * np.linalg.norm(centre) * big_r / dist]
        legs = []
        for sign in (1.0, -1.0):
            ang = np.arctan2(p[1], p[0]) + sign * np.arcsin(big_r / dist)
            t = np.linspace(np.sqrt(dist**2 - big_r**2) / tau, 12.0, 40001)
            legs.append(t[:, None] * np.array([np.cos(ang), np.sin(ang)]))
        boundary = np.concatenate([front, *legs])
        brute = np.linalg.norm(boundary - (va - vb), axis=1).min()
        assert u_len == pytest.approx(brute, abs=2e-4)
        checked += 1
    assert checked > 150


def test_overlapping_pair_separates_within_one_step():
    """Collision case: the time step replaces tau, so two overlapping agents at rest are apart after
    one step (each takes half: 0.12 m gap / 2 / 0.25 s = 0.24 m/s < v_max)."""
    pos = np.array([[[0.0, 0.0], [0.5, 0.0]]])
    ones = np.ones((1, 2))
    v = orca_velocities(pos, np.zeros_like(pos), np.zeros_like(pos), R_AGENT * ones, ones, ones > 0, DT)
    after = pos + v * DT
    assert np.linalg.norm(after[0, 1] - after[0, 0]) == pytest.approx(2 * (R_AGENT + 0.01), abs=1e-9)
    assert v[0, 0, 0] < 0 < v[0, 1, 0]


def _lines_of(edges: np.ndarray, pos, vel, r: float, tau: float, vmax: float) -> np.ndarray:
    lines = np.empty((edges.shape[0], 4))
    scratch = np.empty(edges.shape[0])
    n = obstacle_lines(
        edges,
        pos[0],
        pos[1],
        vel[0],
        vel[1],
        r,
        tau * vmax + r,
        1 / tau,
        lines,
        scratch,
        np.empty(edges.shape[0], np.int64),
    )
    return lines[:n]


@settings(max_examples=200, deadline=None)
@given(
    shape=st.sampled_from(["segment", "box", "triangle"]),
    geo=st.tuples(*[st.floats(-3, 3)] * 4),
    v=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
    probe=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
)
def test_obstacle_lines_keep_the_disc_off_a_convex_obstacle_for_tau_obst(shape, geo, v, probe):
    """RVO2's obstacle lines (built from the current velocity ``v``): any velocity they all permit
    keeps the agent's disc off the convex obstacle for tau_obst -- swept path p + t u,
    t in [0, tau_obst], stays >= r from every edge (walls from both sides, boxes, triangles)."""
    r, tau = 0.35, 5.0
    cx, cy, w, h = geo
    if shape == "segment":
        polys = [np.array([[cx, cy], [w, h]])]
    elif shape == "box":
        polys = box_polygons([[cx, cy]], [[0.2 + abs(w) / 2, 0.2 + abs(h) / 2]], yaw=cx)
    else:
        polys = [np.array([[cx, cy], [cx + 1.5, cy + 0.2], [cx + 0.3, cy + 1.0 + abs(w)]])]
    edges = obstacle_edges(polys)
    seg_a, seg_b = edges[:, 0:2], edges[:, 2:4]
    if point_segment_distance(np.zeros(2), seg_a, seg_b).min() <= r + 1e-6:
        return  # overlapping: only "do not move deeper", tested separately
    if shape != "segment" and _inside(np.zeros(2), polys[0]):
        return
    lines = _lines_of(edges, np.zeros(2), np.array(v), r, tau, 10.0)
    u = np.array(probe)
    viol = np.array([ln[2] * (ln[1] - u[1]) - ln[3] * (ln[0] - u[0]) for ln in lines])
    if (viol > 0).any():
        return  # forbidden velocity
    end = tau * u
    assert segment_segment_distance(np.zeros(2), end, seg_a, seg_b).min() >= r - 1e-9


def _inside(p: np.ndarray, poly: np.ndarray) -> bool:
    """p strictly inside the counter-clockwise convex polygon."""
    nxt = np.roll(poly, -1, axis=0)
    e, q = nxt - poly, p - poly
    return bool((e[:, 0] * q[:, 1] - e[:, 1] * q[:, 0] > 0).all())


# ---------------------------------------------------------------- linear programs vs brute force
def _lp2_brute(lines: np.ndarray, radius: float, pref: np.ndarray) -> tuple[float, np.ndarray | None]:
    """Closest feasible point to pref by enumerating every candidate of the convex projection."""
    cands = [pref, pref * min(1.0, radius / max(np.linalg.norm(pref), 1e-300))]
    for px, py, dx, dy in lines:
        p, d = np.array([px, py]), np.array([dx, dy])
        cands.append(p + d * (d @ (pref - p)))
        pd = p @ d
        disc = pd * pd + radius * radius - p @ p
        if disc >= 0:
            cands += [p + d * (-pd - np.sqrt(disc)), p + d * (-pd + np.sqrt(disc))]
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            m = np.array([[lines[i, 2], -lines[j, 2]], [lines[i, 3], -lines[j, 3]]])
            if abs(np.linalg.det(m)) > 1e-12:
                t = np.linalg.solve(m, lines[j, :2] - lines[i, :2])
                cands.append(lines[i, :2] + t[0] * lines[i, 2:])
    cands = np.array(cands)
    feasible = (line_violation(lines, cands).max(-1) <= 1e-9) & (
        np.linalg.norm(cands, axis=-1) <= radius + 1e-9
    )
    if not feasible.any():
        return np.inf, None
    dist = np.linalg.norm(cands[feasible] - pref, axis=-1)
    return dist.min(), cands[feasible][dist.argmin()]


def test_lp2_finds_the_closest_permitted_velocity():
    rng = np.random.default_rng(7)
    n_feasible = n_infeasible = 0
    for _ in range(600):
        lines = random_lines(rng, int(rng.integers(1, 8)))
        pref = rng.uniform(-2, 2, 2)
        n_ok, x, y = lp_2d(lines, len(lines), 1.0, pref[0], pref[1], False)
        best, _ = _lp2_brute(lines, 1.0, pref)
        if n_ok == len(lines):
            n_feasible += 1
            v = np.array([x, y])
            assert line_violation(lines, v).max() <= 1e-9 and np.linalg.norm(v) <= 1.0 + 1e-12
            assert np.linalg.norm(v - pref) <= best + 1e-9
        else:
            n_infeasible += 1
            # Reported infeasible: no candidate point may be feasible either.
            assert best == np.inf
    assert n_feasible > 100 and n_infeasible > 100


def test_lp3_minimises_the_largest_violation_and_keeps_hard_lines():
    """Infeasible sets: our velocity's worst soft violation is <= the best of a dense grid over the
    disc restricted to the hard lines (the grid cannot beat the optimum), hard lines hold."""
    rng = np.random.default_rng(11)
    xs = np.linspace(-1, 1, 401)
    grid = np.stack(np.meshgrid(xs, xs), -1).reshape(-1, 2)
    grid = grid[np.linalg.norm(grid, axis=-1) <= 1.0]
    done = 0
    for _ in range(400):
        n_hard = int(rng.integers(0, 3))
        hard = random_lines(rng, n_hard)
        hard[:, :2] *= 0.3  # keep the hard set non-empty near the origin
        soft = random_lines(rng, int(rng.integers(2, 8)))
        lines = np.concatenate([hard, soft])
        pref = rng.uniform(-1, 1, 2)
        n_ok, _x, _y = lp_2d(lines, len(lines), 1.0, *pref, False)
        if n_ok == len(lines):
            continue
        hard_ok_grid = (
            line_violation(hard, grid).max(-1, initial=-np.inf) <= 0.0 if n_hard else np.ones(len(grid), bool)
        )
        if n_ok < n_hard or not hard_ok_grid.any():
            continue
        vx, vy = solve_velocity(lines, len(lines), n_hard, 1.0, *pref, np.empty_like(lines))
        v = np.array([vx, vy])
        ours = line_violation(soft, v).max()
        best_grid = line_violation(soft, grid[hard_ok_grid]).max(-1).min()
        assert ours <= best_grid + 1e-9
        if n_hard:
            assert line_violation(hard, v).max() <= 1e-9
        assert np.linalg.norm(v) <= 1.0 + 1e-12
        done += 1
        if done == 120:
            break
    assert done == 120


def test_lp3_on_two_opposing_lines_is_the_midline():
    """Closed form: {v_x >= 0.5} and {v_x <= -0.5} conflict; the min-max point has v_x = 0 and both
    violations equal 0.5."""
    lines = np.array([[0.5, 0.0, 0.0, -1.0], [-0.5, 0.0, 0.0, 1.0]])
    assert line_violation(lines[:1], np.array([1.0, 0.0]))[0] < 0  # sign convention check
    x, y = lp_3d(lines, 2, 0, 1, 1.0, 0.5, 0.0, np.empty_like(lines))
    assert x == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(line_violation(lines, np.array([x, y])), [0.5, 0.5], atol=1e-12)


# ---------------------------------------------------------------- scenarios
def test_circle_swap_10_agents_arrive_without_overlap():
    pos, goals = circle_swap(10, 6.0, 0.05, seeds=[0, 1, 2])
    traj = simulate_orca(pos, goals, R_AGENT, 1.0, 160, DT)
    assert arrival_error(traj, goals).max() < 1e-9
    ov_ends, ov_along = pair_overlap(traj, R_AGENT)
    assert ov_ends.max() <= 0.01 and ov_along.max() <= 0.01


def test_circle_swap_20_agents_arrive_with_shallow_overlap():
    pos, goals = circle_swap(20, 8.0, 0.05, seeds=[0, 1, 2])
    traj = simulate_orca(pos, goals, R_AGENT, 1.0, 200, DT)
    assert arrival_error(traj, goals).max() < 1e-9
    ov_ends, ov_along = pair_overlap(traj, R_AGENT)
    assert ov_ends.max() <= 0.15 and ov_along.max() <= 0.15


def test_symmetric_swap_without_noise_is_a_documented_deadlock():
    """No crash, no NaN, no overlap; like RVO2 the perfectly symmetric ring stalls for good (module
    docstring): nobody arrives, the ring stops ~1 m from the centre."""
    pos, goals = circle_swap(10, 6.0, 0.0, seeds=[0])
    traj = simulate_orca(pos, goals, R_AGENT, 1.0, 400, DT)
    assert np.isfinite(traj).all()
    speed = np.linalg.norm(np.diff(traj, axis=0), axis=-1) / DT
    assert speed.max() <= 1.0 + 1e-12
    assert pair_overlap(traj, R_AGENT)[1].max() <= 0.0
    assert arrival_error(traj, goals).min() > 5.0
    assert speed[240:].max() < 1e-3
    np.testing.assert_allclose(np.linalg.norm(traj[-1, 0], axis=-1), 1.0, atol=0.05)


@pytest.mark.parametrize("offset_m", [1e-3, 0.05, -0.2])
def test_head_on_pair_passes(offset_m):
    pos = np.array([[[-4.0, 0.0], [4.0, offset_m]]])
    goals = np.array([[[4.0, 0.0], [-4.0, offset_m]]])
    traj = simulate_orca(pos, goals, R_AGENT, 1.0, 60, DT)
    assert arrival_error(traj, goals).max() < 1e-9
    assert pair_overlap(traj, R_AGENT)[1].max() <= 0.0


def test_exactly_symmetric_head_on_pair_is_a_documented_deadlock():
    """From rest on one axis every constraint is axial (cut-off case, normal along x), so nothing
    ever turns: the pair brakes to a stop face to face (module docstring)."""
    pos = np.array([[[-4.0, 0.0], [4.0, 0.0]]])
    traj = simulate_orca(pos, -pos, R_AGENT, 1.0, 400, DT)
    assert (traj[..., 1] == 0.0).all()
    assert pair_overlap(traj, R_AGENT)[1].max() <= 0.0
    gap = np.linalg.norm(traj[-1, 0, 1] - traj[-1, 0, 0]) - 2 * R_AGENT
    assert gap == pytest.approx(0.02, abs=1e-6)  # stopped, touching up to the radius margins
    assert np.abs(traj[-1] - traj[-41]).max() < 1e-6


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 8),
    n_walls=st.integers(0, 3),
    n_extra=st.integers(0, 2),
    seed=st.integers(0, 2**31),
    dt=st.sampled_from([0.1, 0.25]),
)
def test_speeds_never_exceed_max_speed(n, n_walls, n_extra, seed, dt):
    rng = np.random.default_rng(seed)
    b = 2
    pos = rng.uniform(-3, 3, (b, n, 2))
    vel = rng.uniform(-2, 2, (b, n, 2))
    pref = rng.uniform(-3, 3, (b, n, 2))
    radius = rng.uniform(0.1, 0.6, (b, n))
    vmax = rng.uniform(0.0, 2.0, (b, n))
    active = rng.random((b, n)) < 0.8
    walls = rng.uniform(-3, 3, (b, n_walls, 4))
    extra = {
        "extra_pos": rng.uniform(-3, 3, (b, n_extra, 2)),
        "extra_vel": rng.uniform(-1, 1, (b, n_extra, 2)),
        "extra_radius": rng.uniform(0.2, 0.4, (b, n_extra)),
        "extra_active": rng.random((b, n_extra)) < 0.7,
    }
    cfg = OrcaConfig(max_neighbors=int(rng.integers(0, 6)), extra_responsibility=float(rng.uniform(0.01, 1)))
    v = orca_velocities(pos, vel, pref, radius, vmax, active, dt, cfg, walls, **extra)
    assert np.isfinite(v).all()
    assert (np.linalg.norm(v, axis=-1) <= vmax * (1 + 1e-12) + 1e-15).all()
    assert (v[~active] == 0.0).all()
    np.testing.assert_array_equal(
        v, orca_velocities(pos, vel, pref, radius, vmax, active, dt, cfg, walls, **extra)
    )


def test_agents_pushed_towards_a_wall_never_cross_it():
    walls = np.array([[-5.0, 0.0, 5.0, 0.0]])
    starts = np.array([[-3, 2], [-1, 1], [0, 0.5], [1.0, 1.5], [3, 2], [4.5, 0.6]])
    goals = np.array([[-3, -2], [-1, -3], [0, -1], [3, -0.4], [6.5, -2], [4.6, -1.0]])
    traj = simulate_orca(starts, goals, R_AGENT, 1.0, 200, DT, walls=walls)
    assert not segments_intersect(traj[:-1], traj[1:], walls[0, :2], walls[0, 2:]).any()
    assert wall_clearance(traj[:, 0], walls) >= R_AGENT - 1e-9
    err = arrival_error(traj, goals[None])[0]
    assert (err[4:] < 1e-9).all()  # these two go around the wall's end vertex
    assert ((traj[-1, 0, :3, 1] > R_AGENT + 0.01) & (traj[-1, 0, :3, 1] < R_AGENT + 0.011)).all()  # pressed
    # Closed form for the agent heading straight at the wall: its speed bound (gap / tau_obst) is
    # below its preferred speed, so the gap shrinks by exactly (1 - dt / tau_obst) per step.
    gap = traj[:, 0, 2, 1] - (R_AGENT + 0.01)
    np.testing.assert_allclose(gap, (0.5 - 0.31) * (1 - DT / 5.0) ** np.arange(201), rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj[:, 0, 2, 0], 0.0, atol=1e-15)


def test_walls_stay_hard_when_the_lp_is_infeasible():
    """A human at the end of a dead-end channel, a passive robot (responsibility 1) driving in: no
    velocity avoids the robot, so the 3D LP runs; it gives way on the robot but never on a wall."""
    walls = np.array([[0.0, 0.0, 5.0, 0.0], [0.0, 0.7, 5.0, 0.7], [0.0, 0.0, 0.0, 0.7]])
    h_pos = np.array([[[0.5, 0.35]]])
    r_pos = np.array([[[4.0, 0.35]]])
    r_vel = np.array([[[-0.7, 0.0]]])
    vel = np.zeros_like(h_pos)
    ones = np.ones((1, 1))
    cfg = OrcaConfig(extra_responsibility=1.0)
    path = [h_pos[0, 0]]
    for _ in range(20):
        vel = orca_velocities(
            h_pos,
            vel,
            np.zeros_like(vel),
            R_AGENT * ones,
            ones,
            ones > 0,
            DT,
            cfg,
            walls,
            r_pos,
            r_vel,
            R_AGENT * ones,
        )
        h_pos, r_pos = h_pos + vel * DT, r_pos + r_vel * DT
        path.append(h_pos[0, 0])
    assert np.linalg.norm(h_pos - r_pos) < 2 * R_AGENT - 0.3  # the robot did push in: LP infeasible
    assert wall_clearance(np.array(path)[:, None], walls) >= R_AGENT - 1e-9


@pytest.mark.parametrize("wall_x_m", [1.0, 4.0, 5.3, 5.4, 20.0])
def test_wall_speed_bound_is_gap_over_horizon(wall_x_m):
    """Closed form (v_opt = 0): heading straight at a wall, the speed towards it is capped at
    (distance - r - margin) / tau_obst; walls that cannot bind (cap >= v_max) change nothing."""
    pos = np.zeros((1, 1, 2))
    pref = np.array([[[1.0, 0.0]]])
    ones = np.ones((1, 1))
    wall = np.array([[wall_x_m, -3.0, wall_x_m, 3.0]])
    v = orca_velocities(pos, pref, pref, R_AGENT * ones, ones, ones > 0, DT, walls=wall)[0, 0]
    cap = (wall_x_m - 0.31) / 5.0
    np.testing.assert_allclose(v, [min(cap, 1.0), 0.0], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("pref", "expect"), [((0.0, -1.0), (0.0, 0.0)), ((0.6, -0.8), (0.6, 0.0)), ((0.0, 1.0), (0.0, 1.0))]
)
def test_agent_overlapping_a_wall_does_not_move_deeper(pref, expect):
    """Overlap case for walls (RVO2): the line through the origin along the wall, so the agent
    keeps any motion along or away from the wall but none into it."""
    pos = np.array([[[0.0, 0.2]]])
    ones = np.ones((1, 1))
    v = orca_velocities(
        pos,
        np.zeros_like(pos),
        np.array([[pref]]),
        R_AGENT * ones,
        ones,
        ones > 0,
        DT,
        walls=np.array([[-5.0, 0.0, 5.0, 0.0]]),
    )
    np.testing.assert_allclose(v[0, 0], expect, atol=1e-12)


def test_segment_edges_are_two_vertex_obstacles():
    """A wall is RVO2's two-vertex obstacle: edges a->b and b->a, both vertices convex, each
    edge's neighbours are the reverse edge; a point segment keeps one row; NaN rows stay padding."""
    e = segment_edges(np.array([[0.0, 0.0, 2.0, 0.0], [1.0, 1.0, 1.0, 1.0], [np.nan] * 4]))
    assert e.shape == (6, 12)
    np.testing.assert_array_equal(e[0], [0, 0, 2, 0, 1, 0, -1, 0, -1, 0, 1, 1])
    np.testing.assert_array_equal(e[1], [2, 0, 0, 0, -1, 0, 1, 0, 1, 0, 1, 1])
    np.testing.assert_array_equal(e[2, :4], [1, 1, 1, 1])
    assert np.isnan(e[2, 4:10]).all() and np.isnan(e[3]).all() and np.isnan(e[4:]).all()
    np.testing.assert_array_equal(obstacle_edges([np.array([[0.0, 0.0], [2.0, 0.0]])]), e[:2])
    square = obstacle_edges(box_polygons([[0.0, 0.0]], [[1.0, 1.0]]))
    np.testing.assert_allclose(square[:, :2], [[-1, -1], [1, -1], [1, 1], [-1, 1]])  # counter-clockwise
    assert (square[:, 10:] == 1).all()
    notch = obstacle_edges([np.array([[0.0, 0.0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]])])
    np.testing.assert_array_equal(notch[:, 10], [1, 1, 1, 0, 1, 1])  # (1, 1) is the reflex vertex


def test_corridor_counterflow_stays_between_the_walls():
    walls = np.array([[-10.0, -1.5, 10.0, -1.5], [-10.0, 1.5, 10.0, 1.5]])
    rng = np.random.default_rng(0)
    starts = np.array([[-8, -0.8], [-8, 0], [-8, 0.8], [8, -0.8], [8, 0], [8, 0.8], [-6, 0.3], [6, -0.3]])
    starts = starts + rng.uniform(-0.05, 0.05, starts.shape)
    goals = starts * np.array([-1.0, 1.0])
    traj = simulate_orca(starts, goals, R_AGENT, 1.0, 240, DT, walls=walls)
    assert wall_clearance(traj[:, 0], walls) >= R_AGENT - 1e-9
    assert (np.abs(traj[..., 1]) < 1.5).all()
    assert arrival_error(traj, goals[None]).max() < 1e-9
    assert pair_overlap(traj, R_AGENT)[1].max() <= 0.0


def test_batched_equals_separate_runs():
    """Episodes with different agent counts (inactive padding), wall counts (NaN padding) and
    extras give bitwise the same velocities batched as one by one without padding."""
    rng = np.random.default_rng(5)
    b, n, w, m = 4, 7, 3, 2
    pos = rng.uniform(-4, 4, (b, n, 2))
    vel = rng.uniform(-1, 1, (b, n, 2))
    pref = rng.uniform(-1, 1, (b, n, 2))
    radius = rng.uniform(0.2, 0.5, (b, n))
    vmax = rng.uniform(0.5, 1.5, (b, n))
    active = np.ones((b, n), bool)
    active[1, 5:] = False
    active[2, 0] = False
    walls = rng.uniform(-4, 4, (b, w, 4))
    walls[0, 1:] = np.nan
    walls[3, :] = np.nan
    ex_pos = rng.uniform(-4, 4, (b, m, 2))
    ex_vel = rng.uniform(-1, 1, (b, m, 2))
    ex_r = rng.uniform(0.2, 0.4, (b, m))
    ex_act = np.array([[True, True], [False, True], [False, False], [True, False]])
    cfg = OrcaConfig(max_neighbors=4, neighbor_dist_m=5.0)
    for _ in range(5):  # a few steps so velocities and overlaps vary
        batched = orca_velocities(
            pos, vel, pref, radius, vmax, active, DT, cfg, walls, ex_pos, ex_vel, ex_r, ex_act
        )
        for k in range(b):
            a, e = active[k], ex_act[k]
            wk = walls[k][~np.isnan(walls[k]).any(-1)]
            single = orca_velocities(
                pos[k, a][None],
                vel[k, a][None],
                pref[k, a][None],
                radius[k, a][None],
                vmax[k, a][None],
                np.ones((1, a.sum()), bool),
                DT,
                cfg,
                wk,
                ex_pos[k, e][None],
                ex_vel[k, e][None],
                ex_r[k, e][None],
            )
            np.testing.assert_array_equal(batched[k, a], single[0])
            assert (batched[k, ~a] == 0).all()
        pos, vel = pos + batched * DT, batched
    shared = orca_velocities(pos, vel, pref, radius, vmax, active, DT, cfg, walls[0, :1])
    np.testing.assert_array_equal(
        shared,
        orca_velocities(pos, vel, pref, radius, vmax, active, DT, cfg, np.repeat(walls[:1, :1], b, axis=0)),
    )


def test_max_neighbors_keeps_the_nearest_and_range_cuts_off():
    pos = np.array([[[0.0, 0.0], [1.0, 0.1], [3.0, -0.1], [12.0, 0.0]]])
    vel = np.array([[[1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]]])
    ones = np.ones((1, 4))

    def v_of_agent0(cfg, act):
        return orca_velocities(pos, vel, vel, 0.3 * ones, ones, act, DT, cfg)[0, 0]

    all_on = np.ones((1, 4), bool)
    only = lambda *idx: np.isin(np.arange(4), idx)[None]
    np.testing.assert_array_equal(
        v_of_agent0(OrcaConfig(max_neighbors=1), all_on), v_of_agent0(OrcaConfig(), only(0, 1))
    )
    np.testing.assert_array_equal(v_of_agent0(OrcaConfig(), all_on), v_of_agent0(OrcaConfig(), only(0, 1, 2)))
    assert not np.array_equal(v_of_agent0(OrcaConfig(), only(0, 1, 2)), v_of_agent0(OrcaConfig(), only(0, 1)))
    np.testing.assert_array_equal(v_of_agent0(OrcaConfig(max_neighbors=0), all_on), vel[0, 0])


def _robot_crossing(cfg: OrcaConfig | None, steps: int = 40) -> float:
    """A human walks +x; a robot (extra agent, never reacting) crosses its path at 1 m/s going +y.
    Returns the deepest human-robot overlap along the steps [m] (robot invisible when cfg is None)."""
    h_pos = np.array([[[-4.0, 0.0]]])
    goal = np.array([[[4.0, 0.0]]])
    r_pos = np.array([[[0.0, -4.0]]])
    r_vel = np.array([[[0.0, 1.0]]])
    vel = np.zeros_like(h_pos)
    ones = np.ones((1, 1))
    worst = -np.inf
    for _ in range(steps):
        pref = preferred_velocities(h_pos, goal, ones, DT)
        extra = {} if cfg is None else {"extra_pos": r_pos, "extra_vel": r_vel, "extra_radius": 0.3 * ones}
        vel = orca_velocities(h_pos, vel, pref, 0.3 * ones, ones, ones > 0, DT, cfg or OrcaConfig(), **extra)
        rel0, rel1 = h_pos - r_pos, (h_pos + vel * DT) - (r_pos + r_vel * DT)
        worst = max(worst, 0.6 - point_segment_distance(np.zeros(2), rel0[0, 0], rel1[0, 0]))
        h_pos, r_pos = h_pos + vel * DT, r_pos + r_vel * DT
    return worst


def test_humans_avoid_a_visible_extra_agent():
    invisible = _robot_crossing(None)
    assert invisible > 0.5  # on a collision course when the robot is not seen
    # ORCA re-plans every step, so even half the responsibility keeps clear of a passive robot.
    assert _robot_crossing(OrcaConfig(extra_responsibility=0.5)) <= 0.0
    assert _robot_crossing(OrcaConfig(extra_responsibility=1.0)) <= 0.0


def test_extra_responsibility_scales_the_velocity_change():
    """eq. 5: with pref = current velocity, one binding leg constraint and a loose speed limit,
    the change of velocity is w * u, so w = 1 moves exactly twice as far as w = 0.5."""
    pos = np.array([[[0.0, 0.0]]])
    vel = np.array([[[1.0, 0.0]]])
    ones = np.ones((1, 1))
    extra = {
        "extra_pos": np.array([[[3.0, 0.4]]]),
        "extra_vel": np.array([[[-1.0, 0.0]]]),
        "extra_radius": 0.3 * ones,
    }
    dv = {
        w: orca_velocities(
            pos, vel, vel, 0.3 * ones, 3 * ones, ones > 0, DT, OrcaConfig(extra_responsibility=w), **extra
        )[0, 0]
        - vel[0, 0]
        for w in (0.5, 1.0)
    }
    assert np.linalg.norm(dv[0.5]) > 0.05
    np.testing.assert_allclose(dv[1.0], 2 * dv[0.5], rtol=0, atol=1e-12)


def test_compiled_kernel_equals_pure_python_run():
    """The same code run by the Python interpreter (NUMBA_DISABLE_JIT=1) gives the compiled result."""
    script = textwrap.dedent(
        """
        import numpy as np, sys
        from mesa_deploy.crowd.orca import OrcaConfig, simulate_orca
        rng = np.random.default_rng(2)
        pos = rng.uniform(-3, 3, (2, 6, 2)); goals = -pos
        walls = np.array([[-4.0, -1.0, 4.0, -1.2], [0.5, 2.0, 0.5, 2.0]])
        traj = simulate_orca(pos, goals, 0.3, 1.0, 30, 0.25, OrcaConfig(max_neighbors=3), walls)
        np.save(sys.argv[1], traj)
        """
    )
    out = {}
    for jit in ("0", "1"):
        path = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"orca_jit_{os.getpid()}_{jit}.npy")
        env = {**os.environ, "NUMBA_DISABLE_JIT": "0" if jit == "1" else "1"}
        subprocess.run([sys.executable, "-c", script, path], check=True, env=env, timeout=300)
        out[jit] = np.load(path)
        os.remove(path)
    np.testing.assert_allclose(out["1"], out["0"], rtol=0, atol=1e-12)
