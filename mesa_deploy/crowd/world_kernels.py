"""Numba kernels of one crowd-world step: the humans' preferred velocities and the robot's transition.

They compute exactly the formulas of :func:`~mesa_deploy.crowd.world.human_preferred_velocity` and
:func:`~mesa_deploy.crowd.world.transition` (closest approach along the step, warning-zone gap,
robot path against the walls, goal distances) in one pass over B x N, so a step of few episodes
does not pay numpy's per-call overhead dozens of times. :func:`~mesa_deploy.crowd.world.step`
uses them; the policies' lookahead keeps the broadcasting numpy :func:`transition` (many robot
moves per state). Both agree to rounding (tests/crowd/test_world_kernels.py).

:func:`running_step_kernel` is the robot's whole part of a step (kinematics, transition, time limit, outcome,
reward terms) for episodes that all run, bit for bit ``world.step``'s numbers; the gymnasium adapter
``policy.gym_env.CrowdNavEnv`` steps its one episode with it.

Numba caches each function on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

TWO_PI = 2.0 * math.pi


@numba.njit(cache=True)
def preferred_velocity_kernel(
    pos, goal, v_pref, active, group, offset, dt, gain, out
):  # pragma: no cover - numba
    """(B, N, 2) preferred velocities into ``out`` (see ``world.human_preferred_velocity``)."""
    n_batch, n = pos.shape[0], pos.shape[1]
    dist = np.empty(n)
    for b in range(n_batch):
        for i in range(n):
            gx = goal[b, i, 0] - pos[b, i, 0]
            gy = goal[b, i, 1] - pos[b, i, 1]
            d = math.hypot(gx, gy)
            dist[i] = d
            speed = min(v_pref[b, i], d / dt)
            inv = 1.0 / max(d, 1e-9)
            out[b, i, 0] = gx * inv * speed
            out[b, i, 1] = gy * inv * speed
        if gain > 0.0 and n > 1:
            for i in range(n):
                cx = 0.0
                cy = 0.0
                count = 0
                for j in range(n):
                    if group[b, j] == group[b, i] and active[b, j]:
                        cx += pos[b, j, 0] - offset[b, j, 0]
                        cy += pos[b, j, 1] - offset[b, j, 1]
                        count += 1
                px = out[b, i, 0]
                py = out[b, i, 1]
                if dist[i] > 1e-6 and count > 1:
                    px += gain * (cx / count + offset[b, i, 0] - pos[b, i, 0])
                    py += gain * (cy / count + offset[b, i, 1] - pos[b, i, 1])
                scale = min(1.0, v_pref[b, i] / max(math.hypot(px, py), 1e-9))
                out[b, i, 0] = px * scale
                out[b, i, 1] = py * scale
        for i in range(n):
            if not active[b, i]:
                out[b, i, 0] = 0.0
                out[b, i, 1] = 0.0
    return out


@numba.njit(cache=True)
def _point_segment(px, py, ax, ay, bx, by):  # pragma: no cover - numba
    abx = bx - ax
    aby = by - ay
    apx = px - ax
    apy = py - ay
    denom = abx * abx + aby * aby
    t = (apx * abx + apy * aby) / (denom if denom > 1e-12 else 1.0)
    t = min(max(t, 0.0), 1.0)
    dx = apx - t * abx
    dy = apy - t * aby
    return math.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True)
def _segment_segment(p0x, p0y, p1x, p1y, q0x, q0y, q1x, q1y):  # pragma: no cover - numba
    rx = p1x - p0x
    ry = p1y - p0y
    sx = q1x - q0x
    sy = q1y - q0y
    denom = rx * sy - ry * sx
    if abs(denom) > 1e-12:
        qpx = q0x - p0x
        qpy = q0y - p0y
        t = (qpx * sy - qpy * sx) / denom
        u = (qpx * ry - qpy * rx) / denom
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return 0.0
    return min(
        min(_point_segment(p0x, p0y, q0x, q0y, q1x, q1y), _point_segment(p1x, p1y, q0x, q0y, q1x, q1y)),
        min(_point_segment(q0x, q0y, p0x, p0y, p1x, p1y), _point_segment(q1x, q1y, p0x, p0y, p1x, p1y)),
    )


@numba.njit(cache=True)
def transition_kernel(
    robot_pos, robot_new, robot_goal, human_pos, human_new, human_vel, human_radius, human_active, walls,
    robot_radius, goal_radius, t_step, k_step, min_extent, angle_wide, angle_decay, angle_narrow,
    min_gap, min_wz, collided, reached, d_before, d_after,
):  # pragma: no cover - numba  # fmt: skip
    """``world.transition`` for (B,) robot moves against (B, N) humans and (B, W) walls, into the outputs."""
    n_batch, n = human_pos.shape[0], human_pos.shape[1]
    n_walls = walls.shape[1]
    rr = robot_radius
    for b in range(n_batch):
        p0x = robot_pos[b, 0]
        p0y = robot_pos[b, 1]
        p1x = robot_new[b, 0]
        p1y = robot_new[b, 1]
        gap_min = math.inf
        wz_min = math.inf
        for i in range(n):
            if not human_active[b, i]:
                continue
            q0x = human_pos[b, i, 0]
            q0y = human_pos[b, i, 1]
            q1x = human_new[b, i, 0]
            q1y = human_new[b, i, 1]
            # closest approach of the two linear motions over the step
            w0x = p0x - q0x
            w0y = p0y - q0y
            dwx = (p1x - p0x) - (q1x - q0x)
            dwy = (p1y - p0y) - (q1y - q0y)
            a = dwx * dwx + dwy * dwy
            s = -(w0x * dwx + w0y * dwy) / a if a > 1e-12 else 0.0
            s = min(max(s, 0.0), 1.0)
            wx = w0x + s * dwx
            wy = w0y + s * dwy
            gap = math.sqrt(wx * wx + wy * wy) - human_radius[b, i] - rr
            gap_min = min(gap_min, gap)
            # warning-zone sector of the human after the step, seen from the robot's end point
            vx = human_vel[b, i, 0]
            vy = human_vel[b, i, 1]
            speed = math.hypot(vx, vy)
            heading = math.atan2(vy, vx)
            r_wz = human_radius[b, i] + max(k_step * speed * t_step, min_extent)
            theta = min(angle_wide * math.exp(-angle_decay * speed) + angle_narrow, TWO_PI)
            relx = p1x - q1x
            rely = p1y - q1y
            dist = math.hypot(relx, rely)
            bearing = math.atan2(rely, relx) - heading
            bearing = bearing - TWO_PI * np.rint(bearing / TWO_PI)
            half = 0.5 * theta
            if abs(bearing) <= half:
                d = max(dist - r_wz, 0.0)
            else:
                edge = abs(bearing) - half
                along = dist * math.cos(edge)
                perp = dist * math.sin(edge)
                if along <= 0.0:
                    d = dist
                elif along >= r_wz:
                    d = math.hypot(along - r_wz, perp)
                else:
                    d = abs(perp)
            wz_min = min(wz_min, d - rr)
        hit = gap_min < 0.0
        if not hit:
            for w in range(n_walls):
                ax = walls[b, w, 0]
                ay = walls[b, w, 1]
                bx = walls[b, w, 2]
                by = walls[b, w, 3]
                if math.isnan(ax) or math.isnan(ay) or math.isnan(bx) or math.isnan(by):
                    continue
                if _segment_segment(p0x, p0y, p1x, p1y, ax, ay, bx, by) < rr:
                    hit = True
                    break
        min_gap[b] = gap_min
        min_wz[b] = wz_min
        collided[b] = hit
        d_before[b] = math.hypot(robot_goal[b, 0] - p0x, robot_goal[b, 1] - p0y)
        d_after[b] = math.hypot(robot_goal[b, 0] - p1x, robot_goal[b, 1] - p1y)
        reached[b] = d_after[b] < goal_radius and not hit


# indices into the ``params`` vector of :func:`running_step_kernel` (see :func:`running_step_params`)
(P_V_PREF, P_DT, P_ROBOT_RADIUS, P_GOAL_RADIUS, P_WZ_T_STEP, P_WZ_K_STEP, P_WZ_MIN_EXTENT, P_WZ_ANGLE_WIDE,
 P_WZ_ANGLE_DECAY, P_WZ_ANGLE_NARROW, P_ROUTE_GAIN, P_ROUTE_ONLY_OUTSIDE_WZ, P_DISCOMFORT_DIST,
 P_DISCOMFORT_GAIN, P_GOAL_REWARD, P_COLLISION_PENALTY, P_TIMEOUT_PENALTY, N_PARAMS) = range(18)  # fmt: skip


def running_step_params(cfg) -> np.ndarray:
    """The float constants of a :class:`~mesa_deploy.crowd.world.WorldConfig` that
    :func:`running_step_kernel` reads, as one float64 vector."""
    wz, rw = cfg.warning_zone, cfg.reward
    p = np.empty(N_PARAMS)
    p[P_V_PREF], p[P_DT] = cfg.robot.v_pref_mps, cfg.dt_s
    p[P_ROBOT_RADIUS], p[P_GOAL_RADIUS] = cfg.robot.radius_m, cfg.goal_radius_m
    p[P_WZ_T_STEP], p[P_WZ_K_STEP], p[P_WZ_MIN_EXTENT] = wz.t_step_s, wz.k_step, wz.min_extent_m
    p[P_WZ_ANGLE_WIDE], p[P_WZ_ANGLE_DECAY], p[P_WZ_ANGLE_NARROW] = (
        wz.angle_wide_rad, wz.angle_decay_spm, wz.angle_narrow_rad,
    )  # fmt: skip
    p[P_ROUTE_GAIN], p[P_ROUTE_ONLY_OUTSIDE_WZ] = rw.route_gain, float(rw.route_only_outside_wz)
    p[P_DISCOMFORT_DIST], p[P_DISCOMFORT_GAIN] = rw.discomfort_dist_m, rw.discomfort_gain
    p[P_GOAL_REWARD], p[P_COLLISION_PENALTY], p[P_TIMEOUT_PENALTY] = (
        rw.goal_reward, rw.collision_penalty, rw.timeout_penalty,
    )  # fmt: skip
    return p


@numba.njit(cache=True)
def running_step_kernel(
    action, holonomic, robot_pos, robot_goal, human_pos, human_new, human_vel, human_radius, human_active, walls,
    t_s, time_limit, outcome, params, r_vel, moving, r_new, t_new, min_gap, min_wz, collided, reached,
    d_before, d_after, terms, total, path_increment,
):  # pragma: no cover - numba  # fmt: skip
    """The robot's part of ``world.step`` for B episodes that all run: kinematics (holonomic: ``r_vel`` out,
    its heading left to the caller via ``moving``; unicycle: ``r_vel`` in), the transition, the time limit,
    the outcome (``outcome`` updated in place) and the reward terms (``terms`` (5, B) in
    ``RewardTerms`` order, ``total``) with the same operations in the same order, so the same numbers.

    The warning-zone term needs ``exp`` as numpy rounds it: where the robot intrudes (``min_wz <= 0``) the
    kernel leaves ``terms[0]`` and ``total`` for the caller to fill.
    """
    n_batch = robot_pos.shape[0]
    dt = params[P_DT]
    v_pref = params[P_V_PREF]
    for b in range(n_batch):
        if holonomic:  # world.robot_kinematics: non-finite → 0, norm clipped to v_pref
            ax = action[b, 0] if math.isfinite(action[b, 0]) else 0.0
            ay = action[b, 1] if math.isfinite(action[b, 1]) else 0.0
            speed = math.hypot(ax, ay)
            scale = min(1.0, v_pref / max(speed, 1e-12))
            r_vel[b, 0] = ax * scale
            r_vel[b, 1] = ay * scale
            moving[b] = speed > 1e-9
        r_new[b, 0] = robot_pos[b, 0] + r_vel[b, 0] * dt
        r_new[b, 1] = robot_pos[b, 1] + r_vel[b, 1] * dt
    transition_kernel(
        robot_pos, r_new, robot_goal, human_pos, human_new, human_vel, human_radius, human_active, walls,
        params[P_ROBOT_RADIUS], params[P_GOAL_RADIUS], params[P_WZ_T_STEP], params[P_WZ_K_STEP],
        params[P_WZ_MIN_EXTENT], params[P_WZ_ANGLE_WIDE], params[P_WZ_ANGLE_DECAY], params[P_WZ_ANGLE_NARROW],
        min_gap, min_wz, collided, reached, d_before, d_after,
    )  # fmt: skip
    for b in range(n_batch):
        t_new[b] = t_s[b] + dt
        timed_out = (t_new[b] + dt > time_limit[b] + 1e-9) and not collided[b] and not reached[b]
        # reward.reward_terms
        intruding = min_wz[b] <= 0.0
        route = params[P_ROUTE_GAIN] * (d_before[b] - d_after[b])
        if params[P_ROUTE_ONLY_OUTSIDE_WZ] != 0.0 and intruding:
            route = 0.0
        discomfort = 0.0
        if min_gap[b] < params[P_DISCOMFORT_DIST]:
            gap = max(min_gap[b], 0.0)
            discomfort = params[P_DISCOMFORT_GAIN] * (gap - params[P_DISCOMFORT_DIST])
        navigation = (params[P_GOAL_REWARD] if reached[b] else 0.0) + (
            params[P_COLLISION_PENALTY] if collided[b] else 0.0
        )
        timeout = params[P_TIMEOUT_PENALTY] if timed_out else 0.0
        terms[1, b] = route
        terms[2, b] = discomfort
        terms[3, b] = navigation
        terms[4, b] = timeout
        if not intruding:
            terms[0, b] = 0.0
            total[b] = 0.0 + route + discomfort + navigation + timeout
        if collided[b]:
            outcome[b] = 2  # world.COLLISION
        if reached[b]:
            outcome[b] = 1  # world.SUCCESS
        if timed_out:
            outcome[b] = 3  # world.TIMEOUT
        sx = r_new[b, 0] - robot_pos[b, 0]
        sy = r_new[b, 1] - robot_pos[b, 1]
        path_increment[b] = math.hypot(sx, sy) * 1.0
