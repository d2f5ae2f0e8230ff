"""Social force human model (Helbing & Molnár 1995; Helbing, Farkas & Vicsek 2000), batched in numpy.

Equation of motion of human i (HFV 2000, eqs. 1-3; anisotropy after Helbing & Molnár 1995 in the smooth
form of Helbing et al. 2005)::

    dv_i/dt = (v0_i - v_i)/tau                                            driving force
            + sum_j [ w_ij A exp((r_ij - d_ij)/B) + k/m g(r_ij - d_ij) ] n_ij           agent forces
            + sum_j  kappa/m g(r_ij - d_ij) ((v_j - v_i) . t_ij) t_ij
            + sum_W [ w_iW A_W exp((r_i - d_iW)/B_W) + k/m g(r_i - d_iW) ] n_iW         wall forces
            - sum_W  kappa/m g(r_i - d_iW) (v_i . t_iW) t_iW

with r_ij = r_i + r_j, d_ij = |p_i - p_j|, n_ij = (p_i - p_j)/d_ij (from j to i), t_ij = n_ij rotated
by +90 deg, g(x) = max(x, 0) (contact only), and the field-of-view weight
``w = lambda + (1 - lambda)(1 + cos phi)/2`` where ``cos phi = -n_ij . e_i`` and ``e_i`` is the desired
direction of motion (``pref_vel`` normalised; w = 1 for a human with no desired direction).
``v0_i = pref_vel_i``. Forces are per unit mass here (m/s^2); HFV's N and kg/s^2 are divided by mass.
By default the social term is continued linearly once bodies overlap (``linear_social_in_overlap``).

Integration (why it is not plain Euler): at the crowd world's dt = 0.25 s the contact terms are far too
stiff for explicit Euler (k/m = 1500 s^-2 gives omega*dt ~ 14; kappa/m = 3000 s^-1 gives a damping
factor dt*kappa/m ~ 750), and the social range B = 0.08 m is shorter than one step (0.25-0.45 m).
We solve the backward (implicit) Euler equation in velocity for all humans of an episode at once::

    u = v + dt * [ (v0 - u)/tau + F(p + dt u, u) ]           (u = new velocities, all humans)

where the world then moves each human by ``p' = p + dt u`` (semi-implicit Euler, as crowd/world.py
does) and F holds the agent and wall forces. ``implicit_iterations`` Newton iterations, starting from
the current velocities: iteration k evaluates F at the predicted positions ``q_k = p + dt u_k`` (extras
move at their given velocity, walls are static), linearises
``F(q_k + dt (u - u_k), u) ~ F_radial(q_k) - dt L_K (u - u_k) - L_C u (+ extras' friction)`` and solves
the coupled (2N x 2N per episode, dense) system::

    [(1 + dt/tau) I + dt^2 L_K + dt L_C] u = v + dt v0/tau + dt F_radial(q_k) + dt^2 L_K u_k (+ ...)

L_K (1/s^2) is the position Jacobian of the radial forces restricted to its normal part (pair blocks
``(w A/B exp(.) + k/m [overlap]) n n^T``, with row i using i's own weight w_ij; the tangential geometric
part, which is destabilising, is dropped), L_C (1/s) the friction Laplacian with pair blocks
``kappa/m g t t^T``. L_K cancels at the fixed point, so approximating it changes the convergence rate,
never the solution; should a matrix be exactly singular (K_ij != K_ji through the weights), the
iteration is redone with the symmetrised (SPD) L_K. Measured on 64 heterogeneous circle crossings
(radius U[0.2, 0.6] m, speed U[0.5, 1.8] m/s): 1 iteration lets bodies overlap by up to 0.35 m, 2 by
0.002 m, 3 (default) keep every pair apart; the pure exponential needs 5. After each iteration
speeds are clipped to ``max_speed`` (the world moves humans by the clipped velocity). A lone human gets
u = (v + dt v0/tau)/(1 + dt/tau), the backward-Euler relaxation, tending to the exponential as dt -> 0.
Near contact dt^2 K is large, so approach velocities are divided by it: no tunnelling through walls or
bodies at dt = 0.25 s. Backward Euler is dissipative: humans keep larger gaps than in the continuous
model. Head-on pair at 1 m/s, r = 0.3 m, 2 cm lateral offsets: closest surface gap 0.126 m at dt = 0.25 s,
0.091 m at 0.05 s, 0.059 m at 0.01 s, 0.050 m at 0.002 s; 10 humans swapping on a 6 m circle arrive
after 24.25 s at dt = 0.25 s vs 22.4 s at dt = 0.01 s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError

_EPS_M = 1e-9  # below this distance two points are treated as coincident [m]


@dataclass(frozen=True)
class SocialForceConfig:
    """Constants of the social force model; every value has units and a literature source."""

    relaxation_time_s: float = 0.5  # tau, driving-force relaxation (HM 1995; HFV 2000: 0.5 s) [s]
    agent_strength_mps2: float = 25.0  # A_i / m: HFV 2000 A_i = 2e3 N over m = 80 kg [m/s^2]
    agent_range_m: float = 0.08  # B_i, HFV 2000 [m]
    wall_strength_mps2: float = 25.0  # A_W / m, HFV 2000 uses the same A for walls [m/s^2]
    wall_range_m: float = 0.08  # B_W, HFV 2000 [m]
    body_stiffness_kg_per_s2: float = 1.2e5  # k, body force on overlap, HFV 2000 [kg/s^2]
    friction_kg_per_m_s: float = 2.4e5  # kappa, sliding friction on overlap, HFV 2000 [kg/(m s)]
    # lambda in [0, 1]: weight of interactions from behind; 1 = isotropic (HFV 2000). 0.5 is the smooth
    # counterpart of HM 1995's weight c = 0.5 outside the field of view [-]
    anisotropy_lambda: float = 0.5
    neighbor_dist_m: float = 10.0  # centre distance beyond which agents/walls are ignored [m]
    mass_kg: float = 80.0  # m, HFV 2000 [kg]
    # scale on the social (exponential) force from extra agents (the visible robot); 1 = treated as a
    # human. Contact forces are physical and not scaled. Kept for parity with ORCA's field [-]
    extra_responsibility: float = 1.0
    implicit_iterations: int = 3  # Newton iterations of the backward-Euler step (>= 1) [-]
    # True: once bodies overlap, the social term A exp(overlap/B) is continued by its tangent
    # A (1 + overlap/B). HFV's exponential then grows e-fold per 8 cm where the body force already
    # dominates; its runaway growth makes the implicit step's Newton iterations creep back by only ~B
    # per iteration from a deeply predicted overlap. False = the pure exponential of HFV 2000.
    linear_social_in_overlap: bool = True

    def __post_init__(self) -> None:
        positive = ("relaxation_time_s", "agent_range_m", "wall_range_m", "neighbor_dist_m", "mass_kg")
        for name in positive:
            value = getattr(self, name)
            if not value > 0:
                raise ConfigError(f"SocialForceConfig: field '{name}' must be > 0, got {value!r}")
        nonneg = (
            "agent_strength_mps2",
            "wall_strength_mps2",
            "body_stiffness_kg_per_s2",
            "friction_kg_per_m_s",
            "extra_responsibility",
        )
        for name in nonneg:
            value = getattr(self, name)
            if not value >= 0:
                raise ConfigError(f"SocialForceConfig: field '{name}' must be >= 0, got {value!r}")
        if (
            isinstance(self.implicit_iterations, bool)
            or not isinstance(self.implicit_iterations, int)
            or self.implicit_iterations < 1
        ):
            raise ConfigError(
                f"SocialForceConfig: field 'implicit_iterations' must be an integer >= 1, "
                f"got {self.implicit_iterations!r}"
            )
        if not 0.0 <= self.anisotropy_lambda <= 1.0:
            raise ConfigError(
                f"SocialForceConfig: field 'anisotropy_lambda' must be in [0, 1], got {self.anisotropy_lambda!r}"
            )


class SocialForces(NamedTuple):
    """Accelerations (B, N, 2) [m/s^2] on each human at the current state (explicit evaluation)."""

    driving: np.ndarray  # (v0 - v)/tau
    agent: np.ndarray  # social + body + friction forces from humans and extra agents
    wall: np.ndarray  # social + body + friction forces from walls


class _Pairs(NamedTuple):
    """Interaction of each human (B, N) with M others (humans + extras, or walls); zero where masked."""

    nx: np.ndarray  # (B, N, M) unit vector from the other to the human, x component
    ny: np.ndarray  # (B, N, M) ... y component
    radial: np.ndarray  # (B, N, M) social + body force along n [m/s^2]
    stiff: np.ndarray  # (B, N, M) -d(radial)/d(distance): normal stiffness [1/s^2]
    fric: np.ndarray  # (B, N, M) kappa/m * overlap: sliding friction coefficient [1/s]


class _Crowd(NamedTuple):
    """Validated inputs; inactive rows zeroed (they may hold NaN). 'Others' = N humans then E extras."""

    pos: np.ndarray  # (B, N, 2)
    vel: np.ndarray  # (B, N, 2)
    pref_vel: np.ndarray  # (B, N, 2)
    radius: np.ndarray  # (B, N)
    active: np.ndarray  # (B, N)
    e: np.ndarray  # (B, N, 2) desired direction (0 where none)
    has_dir: np.ndarray  # (B, N)
    walls: np.ndarray | None  # (B, W, 4), None when there are none
    extra_pos: np.ndarray  # (B, E, 2)
    extra_vel: np.ndarray  # (B, E, 2)
    o_rad: np.ndarray  # (B, N + E)
    o_active: np.ndarray  # (B, N + E)
    o_scale: np.ndarray  # (B, N + E) strength scale of the social force exerted by each other agent


def _along(coef: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """sum_m coef * (x, y): (B, N, M) arrays -> (B, N, 2)."""
    return np.stack([np.sum(coef * x, axis=2), np.sum(coef * y, axis=2)], axis=-1)


def _weight(c: _Crowd, nx: np.ndarray, ny: np.ndarray, lam: float) -> np.ndarray:
    """Field-of-view weight w = lam + (1-lam)(1+cos phi)/2, cos phi = -n.e (Helbing et al. 2005);
    w = 1 for a human without a desired direction (e = 0 there, so cos phi = 0 is corrected)."""
    cos_phi = -(c.e[:, :, None, 0] * nx + c.e[:, :, None, 1] * ny)
    w = lam + (1.0 - lam) * 0.5 * (1.0 + cos_phi)
    return np.where(c.has_dir[:, :, None], w, 1.0)


def _profile(cfg: SocialForceConfig, overlap: np.ndarray, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Social repulsion profile exp(overlap/B) [-] and its derivative d/d(overlap) [1/m]."""
    if cfg.linear_social_in_overlap:
        value = np.where(overlap > 0.0, 1.0 + overlap / range_m, np.exp(np.minimum(overlap, 0.0) / range_m))
        slope = np.where(overlap > 0.0, 1.0, value) / range_m
    else:
        value = np.exp(np.minimum(overlap, 50.0 * range_m) / range_m)  # cap only against overflow
        slope = value / range_m
    return value, slope


def _pairs(
    cfg: SocialForceConfig,
    c: _Crowd,
    nx: np.ndarray,
    ny: np.ndarray,
    overlap: np.ndarray,
    mask: np.ndarray,
    strength: np.ndarray,
    range_m: float,
) -> _Pairs:
    """Radial force, stiffness and friction for pairs with unit vectors n and overlap r - d [m]."""
    k_m = cfg.body_stiffness_kg_per_s2 / cfg.mass_kg
    kappa_m = cfg.friction_kg_per_m_s / cfg.mass_kg
    overlap = np.where(mask, overlap, -np.inf)
    value, slope = _profile(cfg, overlap, range_m)
    a = np.where(mask, strength * _weight(c, nx, ny, cfg.anisotropy_lambda), 0.0)
    g = np.maximum(overlap, 0.0)
    radial = a * value + k_m * g
    stiff = a * slope + k_m * (overlap > 0.0)
    return _Pairs(nx, ny, radial, stiff, kappa_m * g)


def _agent_pairs(cfg: SocialForceConfig, c: _Crowd, pos: np.ndarray, o_pos: np.ndarray) -> _Pairs:
    """Human i at pos (B, N, 2) vs every other agent at o_pos (B, N + E, 2)."""
    N, M = pos.shape[1], o_pos.shape[1]
    dx = pos[:, :, None, 0] - o_pos[:, None, :, 0]
    dy = pos[:, :, None, 1] - o_pos[:, None, :, 1]
    dist = np.sqrt(dx * dx + dy * dy)
    close = dist < _EPS_M
    inv = 1.0 / np.where(close, 1.0, dist)
    nx, ny = dx * inv, dy * inv
    if np.any(close):  # coincident centres: +-x, opposite for the two members of a pair (deterministic)
        sign = np.where(np.arange(N)[:, None] < np.arange(M)[None, :], 1.0, -1.0)
        nx = np.where(close, sign, nx)
        ny = np.where(close, 0.0, ny)
    not_self = np.ones((N, M), bool)
    not_self[np.arange(N), np.arange(N)] = False
    mask = c.active[:, :, None] & c.o_active[:, None, :] & not_self & (dist < cfg.neighbor_dist_m)
    overlap = c.radius[:, :, None] + c.o_rad[:, None, :] - dist
    strength = cfg.agent_strength_mps2 * c.o_scale[:, None, :]
    return _pairs(cfg, c, nx, ny, overlap, mask, strength, cfg.agent_range_m)


def _wall_pairs(cfg: SocialForceConfig, c: _Crowd, pos: np.ndarray) -> _Pairs:
    """Humans at pos (B, N, 2) vs wall segments (B, W, 4); NaN rows are padding."""
    walls = c.walls
    valid = np.all(np.isfinite(walls), axis=-1)  # (B, W)
    w = np.where(valid[..., None], walls, 0.0)[:, None, :, :]  # (B, 1, W, 4)
    ax, ay = w[..., 0], w[..., 1]
    abx, aby = w[..., 2] - ax, w[..., 3] - ay
    px, py = pos[:, :, None, 0], pos[:, :, None, 1]
    denom = abx * abx + aby * aby
    s = np.clip(((px - ax) * abx + (py - ay) * aby) / np.where(denom > 0.0, denom, 1.0), 0.0, 1.0)
    dx, dy = px - (ax + s * abx), py - (ay + s * aby)  # from the closest wall point to the human
    dist = np.sqrt(dx * dx + dy * dy)
    close = dist < _EPS_M
    inv = 1.0 / np.where(close, 1.0, dist)
    nx, ny = dx * inv, dy * inv
    if np.any(close):  # centre exactly on the wall: the segment's left normal (+x for a point wall)
        seg_len = np.sqrt(denom)
        has_len = seg_len > 0
        inv_len = 1.0 / np.where(has_len, seg_len, 1.0)
        nx = np.where(close, np.where(has_len, -aby * inv_len, 1.0), nx)
        ny = np.where(close, np.where(has_len, abx * inv_len, 0.0), ny)
    mask = c.active[:, :, None] & valid[:, None, :] & (dist < cfg.neighbor_dist_m)
    overlap = c.radius[:, :, None] - dist
    return _pairs(cfg, c, nx, ny, overlap, mask, np.asarray(cfg.wall_strength_mps2), cfg.wall_range_m)


def _check(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
    if arr.shape != shape:
        raise ValueError(f"social force: {name} must have shape {shape}, got {arr.shape}")


def _prepare(
    cfg, pos, vel, pref_vel, radius, active, walls, extra_pos, extra_vel, extra_radius, extra_active
) -> _Crowd:
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise ValueError(f"social force: pos must be (B, N, 2), got shape {pos.shape}")
    B, N, _ = pos.shape
    vel = np.asarray(vel, dtype=np.float64)
    pref_vel = np.asarray(pref_vel, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    active = np.asarray(active, dtype=bool)
    _check("vel", vel, (B, N, 2))
    _check("pref_vel", pref_vel, (B, N, 2))
    _check("radius", radius, (B, N))
    _check("active", active, (B, N))
    pos, vel, pref_vel = (np.where(active[..., None], x, 0.0) for x in (pos, vel, pref_vel))
    radius = np.where(active, radius, 0.0)
    if extra_pos is None:
        ep, ev, er, ea = np.zeros((B, 0, 2)), np.zeros((B, 0, 2)), np.zeros((B, 0)), np.zeros((B, 0), bool)
    else:
        ep = np.asarray(extra_pos, dtype=np.float64)
        if ep.ndim != 3 or ep.shape[0] != B or ep.shape[2] != 2:
            raise ValueError(f"social force: extra_pos must be (B={B}, E, 2), got {ep.shape}")
        E = ep.shape[1]
        ev = np.zeros((B, E, 2)) if extra_vel is None else np.asarray(extra_vel, dtype=np.float64)
        er = np.zeros((B, E)) if extra_radius is None else np.asarray(extra_radius, dtype=np.float64)
        ea = np.ones((B, E), bool) if extra_active is None else np.asarray(extra_active, dtype=bool)
        _check("extra_vel", ev, (B, E, 2))
        _check("extra_radius", er, (B, E))
        _check("extra_active", ea, (B, E))
        ep, ev = (np.where(ea[..., None], x, 0.0) for x in (ep, ev))
        er = np.where(ea, er, 0.0)
    if walls is not None:
        walls = np.asarray(walls, dtype=np.float64)
        if walls.ndim == 2:
            walls = np.broadcast_to(walls, (B,) + walls.shape)
        if walls.ndim != 3 or walls.shape[0] != B or walls.shape[2] != 4:
            raise ValueError(f"social force: walls must be (W, 4) or (B={B}, W, 4), got {walls.shape}")
        if walls.shape[1] == 0:
            walls = None
    speed = np.sqrt(np.sum(pref_vel * pref_vel, axis=-1))
    has_dir = speed > _EPS_M
    e = pref_vel / np.where(has_dir, speed, 1.0)[..., None]
    o_scale = np.concatenate([np.ones((B, N)), np.full(ea.shape, cfg.extra_responsibility)], axis=1)
    return _Crowd(
        pos,
        vel,
        pref_vel,
        radius,
        active,
        e,
        has_dir,
        walls,
        ep,
        ev,
        np.concatenate([radius, er], axis=1),
        np.concatenate([active, ea], axis=1),
        o_scale,
    )


def social_forces(
    pos,
    vel,
    pref_vel,
    radius,
    active,
    cfg: SocialForceConfig = SocialForceConfig(),
    walls=None,
    extra_pos=None,
    extra_vel=None,
    extra_radius=None,
    extra_active=None,
) -> SocialForces:
    """Explicit accelerations at the current state: the right-hand side of HFV 2000 eq. 1 over m.

    Same arguments as :func:`social_force_velocities` (minus ``max_speed``, ``dt``). Friction uses the
    current velocities. Returns :class:`SocialForces` of (B, N, 2) arrays [m/s^2], zero for inactive rows.
    """
    c = _prepare(
        cfg, pos, vel, pref_vel, radius, active, walls, extra_pos, extra_vel, extra_radius, extra_active
    )
    ag = _agent_pairs(cfg, c, c.pos, np.concatenate([c.pos, c.extra_pos], axis=1))
    o_vel = np.concatenate([c.vel, c.extra_vel], axis=1)
    rel = o_vel[:, None, :, :] - c.vel[:, :, None, :]  # v_j - v_i
    slide = ag.fric * (rel[..., 1] * ag.nx - rel[..., 0] * ag.ny)  # kappa/m g (dv . t), t = (-n_y, n_x)
    agent = _along(ag.radial, ag.nx, ag.ny) + _along(slide, -ag.ny, ag.nx)
    wall = np.zeros_like(agent)
    if c.walls is not None:
        wp = _wall_pairs(cfg, c, c.pos)
        slide_w = wp.fric * (c.vel[:, :, None, 1] * wp.nx - c.vel[:, :, None, 0] * wp.ny)
        wall = _along(wp.radial, wp.nx, wp.ny) - _along(slide_w, -wp.ny, wp.nx)
    driving = np.where(c.active[..., None], (c.pref_vel - c.vel) / cfg.relaxation_time_s, 0.0)
    return SocialForces(driving, agent, wall)


def _blocks(pairs: _Pairs, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Entries xx, xy, yy of the symmetric pair blocks dt^2 K n n^T + dt C t t^T [-] and dt^2 K [-],
    each (B, N, M); t = (-n_y, n_x) so t t^T = [[n_y^2, -n_x n_y], [-n_x n_y, n_x^2]]."""
    k = (dt * dt) * pairs.stiff
    cc = dt * pairs.fric
    nx, ny = pairs.nx, pairs.ny
    nx2, ny2, nxy = nx * nx, ny * ny, nx * ny
    return k * nx2 + cc * ny2, (k - cc) * nxy, k * ny2 + cc * nx2, k


def _clip_speed(v: np.ndarray, vmax: np.ndarray) -> np.ndarray:
    speed = np.sqrt(np.sum(v * v, axis=-1))
    scale = np.where(speed > vmax, vmax / np.where(speed > 0, speed, 1.0), 1.0)
    return v * scale[..., None]


def social_force_velocities(
    pos,
    vel,
    pref_vel,
    radius,
    max_speed,
    active,
    dt,
    cfg: SocialForceConfig = SocialForceConfig(),
    walls=None,
    extra_pos=None,
    extra_vel=None,
    extra_radius=None,
    extra_active=None,
) -> np.ndarray:
    """New human velocities after one backward-Euler social-force step (see the module docstring).

    Args:
        pos, vel, pref_vel: (B, N, 2) float64, world frame [m], [m/s], [m/s]; pref_vel is v0_i e_i.
        radius, max_speed: (B, N) [m], [m/s]. active: (B, N) bool; inactive humans are neither
            neighbours nor moved (output 0) and may hold NaN.
        dt: time step [s], > 0. cfg: :class:`SocialForceConfig`.
        walls: None, (W, 4) or (B, W, 4) segments [x1, y1, x2, y2] [m]; rows with NaN are padding.
        extra_pos, extra_vel, extra_radius, extra_active: (B, E, 2), (B, E, 2), (B, E), (B, E) agents
            that push the humans but are not controlled (the robot when visible); they are predicted
            to keep ``extra_vel`` over the step. Missing vel/radius/active default to 0, 0, True.
    Returns:
        (B, N, 2) float64 velocities [m/s], |v| <= max_speed, 0 for inactive humans. Deterministic.
    Raises:
        ValueError: on inconsistent shapes or dt <= 0.
    """
    if not dt > 0:
        raise ValueError(f"social force: dt must be > 0, got {dt!r}")
    c = _prepare(
        cfg, pos, vel, pref_vel, radius, active, walls, extra_pos, extra_vel, extra_radius, extra_active
    )
    B, N, _ = c.pos.shape
    max_speed = np.asarray(max_speed, dtype=np.float64)
    _check("max_speed", max_speed, (B, N))
    vmax = np.where(c.active, np.maximum(np.nan_to_num(max_speed, nan=0.0), 0.0), 0.0)
    h = dt / cfg.relaxation_time_s
    base = c.vel + h * c.pref_vel  # v + dt v0/tau
    extra_end = c.extra_pos + dt * c.extra_vel
    u = c.vel  # Newton initial guess: every human keeps its current velocity
    for _ in range(cfg.implicit_iterations):
        q = c.pos + dt * u
        ag = _agent_pairs(cfg, c, q, np.concatenate([q, extra_end], axis=1))
        wp = None if c.walls is None else _wall_pairs(cfg, c, q)
        try:
            new = _newton_solve(ag, wp, c.extra_vel, u, base, dt, h)
        except np.linalg.LinAlgError:
            # The anisotropic weight makes K_ij != K_ji, so the matrix is not symmetric and, in
            # principle, could be singular. (K_ij + K_ji)/2 makes it symmetric positive definite; L_K
            # cancels at the fixed point, so only the convergence rate changes (it is slower: the exact
            # Jacobian is kept whenever it can be solved).
            k_h = ag.stiff[:, :, :N]
            k_sym = np.concatenate([0.5 * (k_h + k_h.transpose(0, 2, 1)), ag.stiff[:, :, N:]], axis=2)
            new = _newton_solve(ag._replace(stiff=k_sym), wp, c.extra_vel, u, base, dt, h)
        u = np.where(c.active[..., None], _clip_speed(new, vmax), 0.0)
    return u


def _newton_solve(
    ag: _Pairs, wp: _Pairs | None, extra_vel: np.ndarray, u: np.ndarray, base: np.ndarray, dt: float, h: float
) -> np.ndarray:
    """One Newton iteration of the backward-Euler step at iterate u (B, N, 2); returns the new iterate.

    Solves ``[(1 + h) I + dt^2 L_K + dt L_C] u' = base + dt F_radial(q) + dt^2 L_K u (+ extras' friction)``
    with one dense (2N x 2N) matrix per episode. Raises numpy.linalg.LinAlgError if one is singular.
    """
    B, N, _ = u.shape
    xx, xy, yy, k = _blocks(ag, dt)
    # radial forces; the extras' velocities are known, so their friction pull is explicit
    ex_nx, ex_ny = ag.nx[:, :, N:], ag.ny[:, :, N:]
    ev = extra_vel[:, None, :, :]
    slide_e = ag.fric[:, :, N:] * (ev[..., 1] * ex_nx - ev[..., 0] * ex_ny)
    force = _along(ag.radial, ag.nx, ag.ny) + _along(slide_e, -ex_ny, ex_nx)
    # dt^2 L_K u: pair (i, j) contributes dt^2 K_ij (n.(u_i - u_j)) n; extras and walls do not move with u
    o_u = np.concatenate([u, np.zeros_like(extra_vel)], axis=1)[:, None, :, :]
    rel_n = (u[:, :, None, 0] - o_u[..., 0]) * ag.nx + (u[:, :, None, 1] - o_u[..., 1]) * ag.ny
    lk_u = _along(k * rel_n, ag.nx, ag.ny)
    sxx, sxy, syy = xx.sum(axis=2), xy.sum(axis=2), yy.sum(axis=2)
    if wp is not None:
        wxx, wxy, wyy, wk = _blocks(wp, dt)
        force = force + _along(wp.radial, wp.nx, wp.ny)
        w_n = u[:, :, None, 0] * wp.nx + u[:, :, None, 1] * wp.ny
        lk_u = lk_u + _along(wk * w_n, wp.nx, wp.ny)
        sxx, sxy, syy = sxx + wxx.sum(axis=2), sxy + wxy.sum(axis=2), syy + wyy.sum(axis=2)
    # block (i, j) = -pair block (humans only), block (i, i) = (1 + h) I + sum of all pair blocks
    mat = np.zeros((B, 2 * N, 2 * N))
    m5 = mat.reshape(B, N, 2, N, 2)
    m5[:, :, 0, :, 0] = -xx[:, :, :N]
    m5[:, :, 0, :, 1] = -xy[:, :, :N]
    m5[:, :, 1, :, 0] = -xy[:, :, :N]
    m5[:, :, 1, :, 1] = -yy[:, :, :N]
    ix, iy = 2 * np.arange(N), 2 * np.arange(N) + 1
    mat[:, ix, ix] += 1.0 + h + sxx
    mat[:, ix, iy] += sxy
    mat[:, iy, ix] += sxy
    mat[:, iy, iy] += 1.0 + h + syy
    rhs = (base + dt * force + lk_u).reshape(B, 2 * N, 1)
    return np.linalg.solve(mat, rhs)[..., 0].reshape(B, N, 2)
