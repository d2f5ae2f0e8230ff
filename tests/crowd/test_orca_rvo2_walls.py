"""ORCA with obstacles against the RVO2 library (``pyrvo``, RVO2's C++ with add_obstacle /
process_obstacles) as the oracle: walls, corners (a non-convex polygon) and convex obstacles.

Both simulators run the same agents (radius 0.3 m + the 0.01 m margin, v_max 1 m/s, dt 0.25 s,
CrowdNav's ORCA parameters) from the same starts; each step the preferred velocity is computed from
each simulator's own positions. RVO2 computes in float32, our kernel in float64, so the trajectories
agree to rounding only while no decision is a tie: exactly symmetric configurations (a head-on
swap, agents mirrored about a wall's axis) are decided by float rounding in either direction. Every
case therefore starts from positions with seeded uniform noise (+-0.05 m), which removes the exact
symmetries; no case is filtered after the fact.
"""

from __future__ import annotations

import numpy as np
import pytest

from mesa_deploy.crowd.orca import OrcaConfig, box_polygons, obstacle_edges, simulate_orca

pyrvo = pytest.importorskip("pyrvo")

DT = 0.25
R = 0.3
VMAX = 1.0
CFG = OrcaConfig()


def rvo2_run(starts: np.ndarray, goals: np.ndarray, polygons: list[np.ndarray], steps: int) -> np.ndarray:
    """(T + 1, N, 2) positions from RVO2 (pyrvo), preferred velocity as preferred_velocities."""
    sim = pyrvo.RVOSimulator(
        DT,
        CFG.neighbor_dist_m,
        CFG.max_neighbors,
        CFG.time_horizon_s,
        CFG.time_horizon_obst_s,
        R + CFG.radius_margin_m,
        VMAX,
    )
    ids = [sim.add_agent((float(x), float(y))) for x, y in starts]
    for poly in polygons:
        sim.add_obstacle([(float(x), float(y)) for x, y in poly])
    sim.process_obstacles()
    traj = [np.asarray(starts, dtype=float)]
    for _ in range(steps):
        for k, i in enumerate(ids):
            p = np.array(sim.get_agent_position(i).to_tuple())
            d = goals[k] - p
            dist = float(np.hypot(*d))
            pref = d / dist * min(VMAX, dist / DT) if dist > 0 else np.zeros(2)
            sim.set_agent_pref_velocity(i, (float(pref[0]), float(pref[1])))
        sim.do_step()
        traj.append(np.array([sim.get_agent_position(i).to_tuple() for i in ids]))
    return np.array(traj)


def noisy(points, seed: int) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    return pts + np.random.default_rng(seed).uniform(-0.05, 0.05, pts.shape)


def ring(n: int, radius: float, phase: float) -> np.ndarray:
    a = phase + 2 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(a), np.sin(a)], -1)


CORRIDOR = [np.array([[-10.0, -1.5], [10.0, -1.5]]), np.array([[10.0, 1.5], [-10.0, 1.5]])]
L_BUILDING = [np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [1.0, 1.0], [1.0, 4.0], [0.0, 4.0]])]
# a corridor bend: two L-shaped blocks, the inner one convex at the corner, the outer one reflex
BEND = [
    np.array([[-6.0, -6.0], [1.0, -6.0], [1.0, 1.0], [0.0, 1.0], [0.0, -5.0], [-6.0, -5.0]]),
    np.array([[-6.0, -3.0], [-3.0, -3.0], [-3.0, 1.0], [-4.0, 1.0], [-4.0, -2.0], [-6.0, -2.0]]),
]
_starts_corridor = noisy(
    [[-8, -0.8], [-8, 0], [-8, 0.8], [8, -0.8], [8, 0], [8, 0.8], [-6, 0.3], [6, -0.3]], 0
)
_starts_box = noisy(ring(8, 5.0, 0.1), 1)
_starts_hex = noisy(ring(10, 5.0, 0.3), 2)
HEXAGON = [ring(6, 1.2, 0.2) + np.array([0.3, -0.2])]

CASES = {
    # name: (starts, goals, polygons, steps)
    "corridor-walls": (_starts_corridor, _starts_corridor * np.array([-1.0, 1.0]), CORRIDOR, 120),
    "convex-box": (_starts_box, -_starts_box, box_polygons([[0.0, 0.0]], [[1.0, 1.0]], yaw=0.3), 120),
    "convex-hexagon": (_starts_hex, -_starts_hex, HEXAGON, 120),
    "l-building-corners": (
        noisy([[5.5, -1.0], [6.0, -1.5], [-1.5, 5.0], [-1.0, 6.0], [2.5, 2.5], [3.0, 3.5]], 3),
        np.array([[-1.5, 5.0], [-1.0, 6.5], [5.5, -1.0], [6.5, -1.0], [6.0, 3.0], [-2.0, 2.0]]),
        L_BUILDING,
        120,
    ),
    "corridor-bend": (
        noisy([[-5.5, -4.0], [-5.5, -3.6], [-1.5, 0.5], [-2.0, 0.8]], 4),
        np.array([[-1.5, 0.5], [-2.0, 1.5], [-5.5, -4.2], [-5.5, -3.5]]),
        BEND,
        120,
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_trajectories_match_rvo2_with_obstacles(name):
    starts, goals, polygons, steps = CASES[name]
    ref = rvo2_run(starts, goals, polygons, steps)
    ours = simulate_orca(starts, goals, R, VMAX, steps, DT, obstacles=obstacle_edges(polygons))[:, 0]
    dev = np.linalg.norm(ours - ref, axis=-1)
    assert dev.mean() <= 0.01, f"{name}: mean deviation {dev.mean():.4f} m"
    assert dev.max() <= 0.05, f"{name}: max deviation {dev.max():.4f} m"
    # the obstacles are in the way: the agents do not walk straight (would be a vacuous comparison)
    straight = (
        starts[None]
        + np.clip(
            np.arange(steps + 1)[:, None, None]
            * DT
            * VMAX
            / np.maximum(np.linalg.norm(goals - starts, axis=-1), 1e-9)[None, :, None],
            0,
            1,
        )
        * (goals - starts)[None]
    )
    assert np.linalg.norm(ref - straight, axis=-1).max() > 0.3


def test_walls_given_as_segments_equal_two_vertex_polygons():
    """``walls=`` segments are RVO2's two-vertex obstacles: the same trajectories as the polygons."""
    starts, goals, polygons, _ = CASES["corridor-walls"]
    segs = np.array([np.concatenate([p[0], p[1]]) for p in polygons])
    a = simulate_orca(starts, goals, R, VMAX, 40, DT, walls=segs)
    b = simulate_orca(starts, goals, R, VMAX, 40, DT, obstacles=obstacle_edges(polygons))
    np.testing.assert_array_equal(a, b)


def test_agents_only_match_rvo2():
    """Without obstacles (the agent-agent part): a noisy 10-agent circle swap."""
    starts = noisy(ring(10, 4.0, 0.0), 5)
    ref = rvo2_run(starts, -starts, [], 100)
    ours = simulate_orca(starts, -starts, R, VMAX, 100, DT)[:, 0]
    assert np.linalg.norm(ours - ref, axis=-1).mean() <= 1e-3
