"""ORCA humans for the crowd world: batched reciprocal n-body collision avoidance.

Own implementation of van den Berg, Guy, Lin, Manocha, "Reciprocal n-body collision avoidance"
(ISRR 2011), written from the paper's maths:

* every neighbour B within ``neighbor_dist_m`` (at most ``max_neighbors``, nearest first) gives a
  half-plane ORCA_A|B from the velocity obstacle truncated at ``time_horizon_s``; the overlap case
  uses the time step (:mod:`.orca_planes`, paper §4);
* obstacles are polygons, as in the RVO2 library (paper §5.2): each front-facing edge within
  ``time_horizon_obst_s * v_max + r`` gives at most one hard half-plane, the boundary of its
  velocity obstacle (horizon ``time_horizon_obst_s``) nearest to the agent's current velocity,
  with RVO2's vertex cases (:func:`.orca_planes.obstacle_halfplane`); obstacle lines are built
  first, nearest edge first, then the agent lines. Walls given as segments are two-vertex
  polygons (seen from both sides); :func:`obstacle_edges` turns polygons, :func:`box_polygons`
  boxes into the edge table the kernel reads. Against RVO2 itself (``pyrvo``) trajectories with
  walls, corners and convex obstacles agree to 3e-7..5e-5 m mean, < 1e-3 m worst
  (``tests/crowd/test_orca_rvo2_walls.py``; RVO2 computes in float32);
* the new velocity is the one closest to the preferred velocity inside all half-planes and the
  max-speed disc (2D LP), or, when they are infeasible, the one that minimises the largest
  violation of the agent half-planes with the obstacle half-planes kept hard (3D LP) (:mod:`.orca_lp`).

One :func:`orca_velocities` call handles B episodes x N humans in one numba loop (single thread,
deterministic, no randomness). Humans share avoidance 1/2 with each other (classic ORCA) and take
``extra_responsibility`` of it w.r.t. "extra" agents they see but that do not run ORCA here (the
robot when it is visible).

Behaviour measured with :func:`simulate_orca` (radius 0.3 m, dt 0.25 s, v_max 1 m/s, default
config; CrowdNav circle crossing: start noise +-0.05 m, goal = -start; reproduce with
``tools/bench/orca_step.py --quality``; RVO2 figures in brackets). "Overlap" is
``r_i + r_j - distance`` at the closest approach along each step:

* 10 agents, ring radius 6 m, 40 seeds: all arrive (everyone at the goal after 15-20 s); overlap
  median none (clearance 0.017 m), 37/40 seeds <= 0.01 m, worst 0.098 m (seed 18: a crush in the
  centre where the 2D LP is infeasible) [RVO2: <= 0.01 m]. The tests use seeds 0-2.
* 20 agents, ring radius 8 m, 40 seeds: all arrive (22-35 s); overlap median 0.124 m, p90
  0.171 m, worst 0.232 m, 32/40 seeds <= 0.15 m [RVO2: 0.11 m]. ORCA is collision-free only
  while its LP is feasible; here it is not from the first steps on for several agents (every
  agent sees the whole ring ahead), and the 3D LP then trades overlap between neighbours.
* Perfectly symmetric swap without noise: no crash, no NaN, no overlap, but a permanent deadlock
  as in RVO2: the 10-agent ring contracts to ~1.0 m radius, mean speed < 0.02 m/s after 20 s and
  < 1e-3 m/s after 40 s, and stays there (checked to 500 s). Likewise an exactly symmetric
  head-on pair starting at rest on one axis: every constraint is axial (cut-off case), nobody
  turns, they brake and end face to face 0.02 m apart (the two radius margins) after ~40 s, for
  good. Any asymmetry (1 mm lateral offset) resolves it; a caller that wants to break symmetry
  can perturb ``pref_vel`` deterministically.

Numba note: ``cache=True`` does not notice edits in the callees in :mod:`.orca_lp` and
:mod:`.orca_planes`; after editing those, delete ``mesa_deploy/crowd/__pycache__/orca*.nb?``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ConfigError
from .orca_lp import solve_velocity
from .orca_planes import agent_halfplane, obstacle_lines

__all__ = [
    "OrcaConfig",
    "box_polygons",
    "obstacle_edges",
    "orca_velocities",
    "orca_velocities_unchecked",
    "preferred_velocities",
    "segment_edges",
    "simulate_orca",
]


@dataclass(frozen=True)
class OrcaConfig:
    """ORCA parameters (defaults: CrowdNav's values for humans)."""

    neighbor_dist_m: float = 10.0  # centre distance within which other agents are considered [m]
    max_neighbors: int = 10  # at most this many nearest agents (humans and extras) are considered
    time_horizon_s: float = 5.0  # tau of the agent velocity obstacles [s]
    time_horizon_obst_s: float = 5.0  # tau of the wall velocity obstacles [s]
    radius_margin_m: float = 0.01  # added to every agent radius inside ORCA (CrowdNav: r + 0.01) [m]
    extra_responsibility: float = 0.5  # share (0, 1] of avoidance a human takes w.r.t. an extra agent [-]

    def __post_init__(self) -> None:
        positive = ("neighbor_dist_m", "time_horizon_s", "time_horizon_obst_s")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"OrcaConfig.{name} must be a finite number > 0, got {value!r}")
        if isinstance(self.max_neighbors, bool) or not isinstance(self.max_neighbors, (int, np.integer)):
            raise ConfigError(f"OrcaConfig.max_neighbors must be an integer, got {self.max_neighbors!r}")
        if self.max_neighbors < 0:
            raise ConfigError(f"OrcaConfig.max_neighbors must be >= 0, got {self.max_neighbors!r}")
        margin = self.radius_margin_m
        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
            raise ConfigError(f"OrcaConfig.radius_margin_m must be a finite number >= 0, got {margin!r}")
        resp = self.extra_responsibility
        if not (isinstance(resp, (int, float)) and 0.0 < resp <= 1.0):
            # 0 would still forbid going deeper into the velocity obstacle than now (eq. 5 with
            # w = 0); an unseen robot is extra_active=False instead.
            raise ConfigError(f"OrcaConfig.extra_responsibility must be in (0, 1], got {resp!r}")


@numba.njit(cache=True)
def _orca_kernel(
    pos, vel, pref, radius, max_speed, active, dt,
    edges, extra_pos, extra_vel, extra_radius, extra_active,
    neighbor_dist, max_neighbors, tau, tau_obst, margin, extra_resp, out,
):  # fmt: skip
    """All B x N new velocities; arrays as in :func:`orca_velocities`, ``edges`` (1 or B, E, 12)."""
    n_batch, n_agents = pos.shape[0], pos.shape[1]
    n_edges = edges.shape[1]
    n_extra = extra_pos.shape[1]
    shared_edges = edges.shape[0] == 1
    n_max_lines = n_edges + max_neighbors
    lines = np.empty((n_max_lines, 4))
    work = np.empty((n_max_lines, 4))
    nb_d2 = np.empty(max_neighbors + 1)
    nb_id = np.empty(max_neighbors + 1, np.int64)
    ob_d2 = np.empty(n_edges)
    ob_id = np.empty(n_edges, np.int64)
    inv_tau = 1.0 / tau
    inv_tau_obst = 1.0 / tau_obst
    inv_dt = 1.0 / dt
    range2 = neighbor_dist * neighbor_dist
    for b in range(n_batch):
        eb = 0 if shared_edges else b
        for i in range(n_agents):
            if not active[b, i]:
                out[b, i, 0] = 0.0
                out[b, i, 1] = 0.0
                continue
            xi = pos[b, i, 0]
            yi = pos[b, i, 1]
            vxi = vel[b, i, 0]
            vyi = vel[b, i, 1]
            ri = radius[b, i] + margin
            vmax = max_speed[b, i]
            # Obstacle lines first (hard): RVO2's obstacle neighbours, nearest first.
            n_lines = obstacle_lines(
                edges[eb], xi, yi, vxi, vyi, ri, tau_obst * vmax + ri, inv_tau_obst, lines, ob_d2, ob_id
            )
            n_hard = n_lines
            # Nearest max_neighbors agents (ids >= n_agents are extras), insertion-sorted; ties
            # keep the lower id first.
            k = 0
            if max_neighbors > 0:
                for j in range(n_agents + n_extra):
                    if j < n_agents:
                        if j == i or not active[b, j]:
                            continue
                        dx = pos[b, j, 0] - xi
                        dy = pos[b, j, 1] - yi
                    else:
                        m = j - n_agents
                        if not extra_active[b, m]:
                            continue
                        dx = extra_pos[b, m, 0] - xi
                        dy = extra_pos[b, m, 1] - yi
                    d2 = dx * dx + dy * dy
                    if d2 >= range2:
                        continue
                    if k == max_neighbors and d2 >= nb_d2[k - 1]:
                        continue
                    slot = k if k < max_neighbors else k - 1
                    while slot > 0 and nb_d2[slot - 1] > d2:
                        nb_d2[slot] = nb_d2[slot - 1]
                        nb_id[slot] = nb_id[slot - 1]
                        slot -= 1
                    nb_d2[slot] = d2
                    nb_id[slot] = j
                    if k < max_neighbors:
                        k += 1
            for s in range(k):
                j = nb_id[s]
                if j < n_agents:
                    px = pos[b, j, 0] - xi
                    py = pos[b, j, 1] - yi
                    vrx = vxi - vel[b, j, 0]
                    vry = vyi - vel[b, j, 1]
                    rr = ri + radius[b, j] + margin
                    resp = 0.5
                    tie = 1.0 if i < j else -1.0
                else:
                    m = j - n_agents
                    px = extra_pos[b, m, 0] - xi
                    py = extra_pos[b, m, 1] - yi
                    vrx = vxi - extra_vel[b, m, 0]
                    vry = vyi - extra_vel[b, m, 1]
                    rr = ri + extra_radius[b, m] + margin
                    resp = extra_resp
                    tie = 1.0
                lpx, lpy, ldx, ldy = agent_halfplane(
                    px, py, vrx, vry, vxi, vyi, rr, inv_tau, inv_dt, resp, tie
                )
                lines[n_lines, 0] = lpx
                lines[n_lines, 1] = lpy
                lines[n_lines, 2] = ldx
                lines[n_lines, 3] = ldy
                n_lines += 1
            vx, vy = solve_velocity(lines, n_lines, n_hard, vmax, pref[b, i, 0], pref[b, i, 1], work)
            # The LPs keep |v| <= vmax up to rounding; make it exact for the caller's checks.
            speed2 = vx * vx + vy * vy
            if speed2 > vmax * vmax:
                scale = vmax / math.sqrt(speed2)
                vx *= scale
                vy *= scale
            out[b, i, 0] = vx
            out[b, i, 1] = vy
    return out


EDGE_COLUMNS = 12  # x1 y1 x2 y2 | ux uy | prev ux uy | next ux uy | convex1 convex2
_EMPTY_EDGES = np.empty((1, 0, EDGE_COLUMNS))
EMPTY_EDGES = _EMPTY_EDGES  # no obstacles, for orca_velocities_unchecked


def _normalise(d: np.ndarray) -> np.ndarray:
    length = np.hypot(d[..., 0], d[..., 1])[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(length > 0.0, d / length, np.nan)


def segment_edges(segments) -> np.ndarray:
    """Edge table of two-sided walls: each segment is RVO2's two-vertex obstacle (two edges).

    Args:
        segments: (..., W, 4) ``[x1, y1, x2, y2]`` [m]; rows containing NaN are padding; a
            zero-length segment is a point obstacle (one edge row, the other is padding).

    Returns:
        (..., 2 W, 12) edge table (see :func:`obstacle_edges`).
    """
    seg = np.ascontiguousarray(segments, dtype=np.float64)
    flat = seg.reshape(-1, 4)
    out = _segment_edges_kernel(flat, np.empty((2 * flat.shape[0], EDGE_COLUMNS)))
    return out.reshape(seg.shape[:-2] + (2 * seg.shape[-2], EDGE_COLUMNS))


@numba.njit(cache=True)
def _segment_edges_kernel(seg, out):  # pragma: no cover - numba
    """Rows 2k, 2k + 1 of ``out``: the two edges a->b, b->a of segment k (see :func:`segment_edges`)."""
    nan = math.nan
    for k in range(seg.shape[0]):
        ax, ay, bx, by = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]
        f = 2 * k
        if math.isnan(ax) or math.isnan(ay) or math.isnan(bx) or math.isnan(by):
            out[f, :] = nan
            out[f + 1, :] = nan
            continue
        length = math.hypot(bx - ax, by - ay)
        ux = (bx - ax) / length if length > 0.0 else nan
        uy = (by - ay) / length if length > 0.0 else nan
        out[f, 0], out[f, 1], out[f, 2], out[f, 3] = ax, ay, bx, by
        out[f, 4], out[f, 5], out[f, 6], out[f, 7], out[f, 8], out[f, 9] = ux, uy, -ux, -uy, -ux, -uy
        out[f, 10] = 1.0
        out[f, 11] = 1.0
        if length > 0.0:
            out[f + 1, 0], out[f + 1, 1], out[f + 1, 2], out[f + 1, 3] = bx, by, ax, ay
            out[f + 1, 4], out[f + 1, 5], out[f + 1, 6], out[f + 1, 7] = -ux, -uy, ux, uy
            out[f + 1, 8], out[f + 1, 9], out[f + 1, 10], out[f + 1, 11] = ux, uy, 1.0, 1.0
        else:
            out[f + 1, :] = nan  # a point obstacle is one edge
    return out


def obstacle_edges(polygons) -> np.ndarray:
    """Edge table of obstacles given as polygons, as RVO2's ``addObstacle`` builds it.

    Args:
        polygons: iterable of (K, 2) vertex arrays [m], counter-clockwise (the obstacle's inside on
            the left of each edge); K = 2 is a wall seen from both sides, K = 1 a point obstacle.
            A vertex is convex when its neighbours turn left or go straight (RVO2's ``leftOf >= 0``;
            two-vertex obstacles are convex).

    Returns:
        (E, 12) float64: per edge vertex 1, vertex 2 [m], the unit direction, the unit directions
        of the previous and of the next edge of the same polygon, convex flags of vertex 1 and 2.

    Raises:
        ValueError: a polygon with a non-finite vertex or the wrong shape.
    """
    rows = []
    for poly in polygons:
        v = np.asarray(poly, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 1 or not np.isfinite(v).all():
            raise ValueError(
                f"obstacle_edges: each polygon must be a finite (K >= 1, 2) array, got {v.shape}"
            )
        k = v.shape[0]
        if k <= 2:
            e = segment_edges(np.concatenate([v[0], v[-1]])[None])
            rows.append(e[~np.isnan(e[:, 0])])
            continue
        nxt = np.roll(v, -1, axis=0)
        prv = np.roll(v, 1, axis=0)
        u = _normalise(nxt - v)
        # leftOf(prev, this, next) = det(prev - next, this - prev) >= 0
        a, c = prv - nxt, v - prv
        convex = (a[:, 0] * c[:, 1] - a[:, 1] * c[:, 0] >= 0.0).astype(np.float64)
        rows.append(
            np.concatenate(
                [
                    v,
                    nxt,
                    u,
                    np.roll(u, 1, axis=0),
                    np.roll(u, -1, axis=0),
                    convex[:, None],
                    np.roll(convex, -1)[:, None],
                ],
                axis=-1,
            )
        )
    if not rows:
        return np.zeros((0, EDGE_COLUMNS))
    return np.concatenate(rows, axis=0)


def box_polygons(centres, half_extents, yaw: float = 0.0) -> list[np.ndarray]:
    """Rotated boxes as counter-clockwise 4-vertex polygons (for :func:`obstacle_edges`).

    Args:
        centres: (K, 2) [m]; half_extents: (K, 2) along the box's own axes [m]; yaw: rotation of
            every box [rad].
    """
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    half = np.asarray(half_extents, dtype=np.float64).reshape(-1, 2)
    corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    local = corners[None] * half[:, None, :]  # (K, 4, 2)
    return list(centres[:, None, :] + local @ rot.T)


def _as_array(name: str, value, shape: tuple[int | None, ...], dtype=np.float64) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=dtype)
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"orca_velocities: {name} must have shape {want}, got {arr.shape}")
    return arr


def orca_velocities(
    pos,
    vel,
    pref_vel,
    radius,
    max_speed,
    active,
    dt: float,
    cfg: OrcaConfig = OrcaConfig(),
    walls=None,
    extra_pos=None,
    extra_vel=None,
    extra_radius=None,
    extra_active=None,
    obstacles=None,
) -> np.ndarray:
    """New ORCA velocities for B episodes x N agents (the caller integrates ``pos += v * dt``).

    Args:
        pos, vel, pref_vel: (B, N, 2) positions [m], current and preferred velocities [m/s], world.
        radius, max_speed: (B, N) [m], [m/s].
        active: (B, N) bool; inactive agents are no neighbours and get velocity 0.
        dt: time step [s], > 0 (used for the overlap case).
        cfg: :class:`OrcaConfig`.
        walls: None, (W, 4) shared by all episodes or (B, W, 4); segments ``[x1, y1, x2, y2]``
            [m]; rows containing NaN are padding. Each is a two-sided wall (RVO2's two-vertex
            obstacle).
        extra_pos, extra_vel: (B, M, 2) agents humans see but that are not controlled here.
        extra_radius: (B, M) [m]; required with ``extra_pos``.
        extra_active: (B, M) bool, default all True.
        obstacles: None, (E, 12) shared or (B, E, 12): an edge table from :func:`obstacle_edges`
            (polygons); used together with ``walls``.

    Returns:
        (B, N, 2) float64 new velocities [m/s], ``|v| <= max_speed``.

    Raises:
        ValueError: on array shapes that do not match, or ``dt <= 0``.
    """
    pos = _as_array("pos", pos, (None, None, 2))
    n_batch, n_agents = pos.shape[:2]
    vel = _as_array("vel", vel, (n_batch, n_agents, 2))
    pref_vel = _as_array("pref_vel", pref_vel, (n_batch, n_agents, 2))
    radius = _as_array("radius", radius, (n_batch, n_agents))
    max_speed = _as_array("max_speed", max_speed, (n_batch, n_agents))
    active = _as_array("active", active, (n_batch, n_agents), np.bool_)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"orca_velocities: dt must be a finite number > 0, got {dt!r}")
    edges = _EMPTY_EDGES
    if walls is not None:
        walls = np.asarray(walls, dtype=np.float64)
        if walls.ndim == 2:
            walls = walls[None]
        walls = _as_array("walls", walls, (None, None, 4))
        if walls.shape[0] not in (1, n_batch):
            raise ValueError(
                f"orca_velocities: walls must have shape (W, 4) or ({n_batch}, W, 4), got {walls.shape}"
            )
        edges = segment_edges(walls)
    if obstacles is not None:
        obstacles = np.asarray(obstacles, dtype=np.float64)
        if obstacles.ndim == 2:
            obstacles = obstacles[None]
        obstacles = _as_array("obstacles", obstacles, (None, None, EDGE_COLUMNS))
        if obstacles.shape[0] not in (1, n_batch):
            raise ValueError(
                f"orca_velocities: obstacles must have shape (E, {EDGE_COLUMNS}) or "
                f"({n_batch}, E, {EDGE_COLUMNS}), got {obstacles.shape}"
            )
        if edges.shape[1] == 0:
            edges = obstacles
        else:
            rows = max(edges.shape[0], obstacles.shape[0])
            edges = np.concatenate(
                [
                    np.broadcast_to(edges, (rows,) + edges.shape[1:]),
                    np.broadcast_to(obstacles, (rows,) + obstacles.shape[1:]),
                ],
                axis=1,
            )
    if extra_pos is None:
        if extra_vel is not None or extra_radius is not None or extra_active is not None:
            raise ValueError("orca_velocities: extra_vel/extra_radius/extra_active given without extra_pos")
        extra_pos = np.empty((n_batch, 0, 2))
        extra_vel = extra_pos
        extra_radius = np.empty((n_batch, 0))
        extra_active = np.empty((n_batch, 0), np.bool_)
    else:
        extra_pos = _as_array("extra_pos", extra_pos, (n_batch, None, 2))
        n_extra = extra_pos.shape[1]
        if extra_vel is None or extra_radius is None:
            raise ValueError("orca_velocities: extra_pos needs extra_vel and extra_radius")
        extra_vel = _as_array("extra_vel", extra_vel, (n_batch, n_extra, 2))
        extra_radius = _as_array("extra_radius", extra_radius, (n_batch, n_extra))
        if extra_active is None:
            extra_active = np.ones((n_batch, n_extra), np.bool_)
        extra_active = _as_array("extra_active", extra_active, (n_batch, n_extra), np.bool_)
    out = np.empty((n_batch, n_agents, 2))
    return _orca_kernel(
        pos, vel, pref_vel, radius, max_speed, active, float(dt),
        edges, extra_pos, extra_vel, extra_radius, extra_active,
        float(cfg.neighbor_dist_m), int(cfg.max_neighbors), float(cfg.time_horizon_s),
        float(cfg.time_horizon_obst_s), float(cfg.radius_margin_m), float(cfg.extra_responsibility), out,
    )  # fmt: skip


_NO_EXTRA_CACHE: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}


def orca_velocities_unchecked(
    pos: np.ndarray,
    vel: np.ndarray,
    pref_vel: np.ndarray,
    radius: np.ndarray,
    max_speed: np.ndarray,
    active: np.ndarray,
    dt: float,
    cfg: OrcaConfig,
    edges: np.ndarray,
    extra: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """:func:`orca_velocities` without argument checks, for callers whose arrays are already float64
    (bool ``active``) of the documented shapes (the crowd world's state); ``edges`` is an edge table
    (1 or B, E, 12), ``extra`` is ``(extra_pos, extra_vel, extra_radius, extra_active)`` or None."""
    n_batch = pos.shape[0]
    if extra is None:
        extra = _NO_EXTRA_CACHE.get(n_batch)
        if extra is None:
            extra = (
                np.empty((n_batch, 0, 2)),
                np.empty((n_batch, 0, 2)),
                np.empty((n_batch, 0)),
                np.empty((n_batch, 0), np.bool_),
            )
            _NO_EXTRA_CACHE[n_batch] = extra
    out = np.empty(pos.shape)
    return _orca_kernel(
        pos, vel, pref_vel, radius, max_speed, active, float(dt), edges, *extra,
        float(cfg.neighbor_dist_m), int(cfg.max_neighbors), float(cfg.time_horizon_s),
        float(cfg.time_horizon_obst_s), float(cfg.radius_margin_m), float(cfg.extra_responsibility), out,
    )  # fmt: skip


def preferred_velocities(pos: np.ndarray, goals: np.ndarray, max_speed: np.ndarray, dt: float) -> np.ndarray:
    """Unit vector to the goal times ``max_speed``, shortened to land on the goal within one step.

    Args:
        pos, goals: (..., 2) [m]; max_speed: (...) [m/s]; dt: step [s].

    Returns:
        (..., 2) preferred velocities [m/s] (zero at the goal).
    """
    to_goal = np.asarray(goals, dtype=np.float64) - pos
    dist = np.linalg.norm(to_goal, axis=-1)
    speed = np.minimum(max_speed, dist / dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(dist > 0.0, speed / dist, 0.0)
    return to_goal * scale[..., None]


def simulate_orca(
    pos0,
    goals,
    radius,
    max_speed,
    steps: int,
    dt: float,
    cfg: OrcaConfig = OrcaConfig(),
    walls=None,
    obstacles=None,
) -> np.ndarray:
    """Run ORCA agents (all active, starting at rest) towards their goals.

    Args:
        pos0, goals: (B, N, 2) start and goal positions [m] ((N, 2) is taken as B = 1).
        radius, max_speed: (B, N) or scalars [m], [m/s].
        steps: number of steps T.
        dt: step [s].
        cfg: :class:`OrcaConfig`.
        walls, obstacles: as in :func:`orca_velocities`.

    Returns:
        (T + 1, B, N, 2) positions [m]; entry 0 is ``pos0``.
    """
    pos = np.array(pos0, dtype=np.float64)
    if pos.ndim == 2:
        pos = pos[None]
    goals = np.broadcast_to(np.asarray(goals, dtype=np.float64), pos.shape)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), pos.shape[:2])
    max_speed = np.broadcast_to(np.asarray(max_speed, dtype=np.float64), pos.shape[:2])
    active = np.ones(pos.shape[:2], dtype=bool)
    vel = np.zeros_like(pos)
    traj = np.empty((steps + 1,) + pos.shape)
    traj[0] = pos
    for t in range(steps):
        pref = preferred_velocities(pos, goals, max_speed, dt)
        vel = orca_velocities(pos, vel, pref, radius, max_speed, active, dt, cfg, walls, obstacles=obstacles)
        pos = pos + vel * dt
        traj[t + 1] = pos
    return traj
