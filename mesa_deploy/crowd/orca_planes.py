"""ORCA half-planes (van den Berg, Guy, Lin, Manocha 2011, §4 and §5.2), numba-compiled.

Each constraint is one half-plane ``(p_x, p_y, d_x, d_y)`` in the convention of
:mod:`mesa_deploy.crowd.orca_lp` (point on the boundary [m/s], unit direction, permitted side on
the left). All positions are relative to the agent A that is choosing its velocity, world axes.

Agent-agent (paper §4, eqs. 3-5). With relative position ``p = p_B - p_A``, relative velocity
``v_rel = v_A - v_B`` and combined radius ``R``, the truncated velocity obstacle
``VO^tau = {v | exists t in [0, tau]: |t v - p| < R}`` is the cone of apex 0 around the disc
``D(p / tau, R / tau)`` cut off by that disc. ``u`` is the vector from ``v_rel`` to the closest point
of the boundary of VO, ``n`` the outward normal there, and

    ORCA_A|B = {v | (v - (v_A + w u)) . n >= 0}             (eq. 5, responsibility w; w = 1/2)

Which part of the boundary is closest: with ``c = v_rel - p / tau`` (from the cut-off centre), the
cut-off arc is closest iff ``c . p < 0`` and ``(c . p)^2 > R^2 |c|^2`` (the angle between ``c`` and
``-p`` is smaller than the angle ``acos(R / |p|)`` at which the legs touch the disc); otherwise the
nearer leg (by the side of ``p`` on which ``v_rel`` lies). The legs are the tangents from 0 to the
disc: ``p`` rotated by ``+-asin(R / |p|)``.

Already overlapping (``|p| <= R``): no horizon can avoid the collision, so the cut-off disc for the
time step, ``D(p / dt, R / dt)``, is used instead: the agents separate within one step.

Obstacles (paper §5.2, as the RVO2 library builds them: :func:`obstacle_halfplane`). An obstacle is
a polygon, counter-clockwise, given edge by edge (an *edge table* row, see
:func:`mesa_deploy.crowd.orca.obstacle_edges`); a two-vertex polygon is a wall seen from both sides.
Only edges that have A strictly on their right (outside) are used. Obstacles do not move, so A
takes full responsibility and the half-plane is the boundary of the edge's velocity obstacle
``VO^tau_obst`` nearest to A's *current* velocity: the cut-off line (the edge scaled by 1 / tau_obst
and shifted by r / tau_obst), the cut-off circle of an end vertex, or a leg (tangent from the origin
to a vertex's cut-off circle). Near vertices RVO2's special cases apply: an edge seen so obliquely
that one vertex defines the whole velocity obstacle uses both legs of that vertex; a non-convex
vertex extends the cut-off line instead of a leg and an edge whose defining vertex is non-convex is
skipped; a leg of a convex vertex that would point into the neighbouring edge is replaced by that
edge's direction ("foreign" leg) and gives no constraint (the neighbouring edge gives it); an edge
whose two cut-off circles already lie beyond an earlier obstacle line (by r / tau_obst) is skipped.
An agent already overlapping an edge or a convex vertex only gets "do not move deeper" (a line
through the origin). A zero-length edge is a point obstacle: both legs of its single vertex.

Numba caches each function on disk (``cache=True``) but a cached caller (``orca._orca_kernel``)
does not see edits here: delete ``mesa_deploy/crowd/__pycache__/orca*.nb?`` after changing this file.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# RVO2's RVO_EPSILON: slack of the "already covered" test of obstacle edges [m/s].
COVERED_EPS = 1e-5


@numba.njit(cache=True)
def agent_halfplane(
    px: float,
    py: float,
    vrx: float,
    vry: float,
    vax: float,
    vay: float,
    combined_radius: float,
    inv_tau: float,
    inv_dt: float,
    responsibility: float,
    tie_sign: float,
) -> tuple[float, float, float, float]:
    """ORCA half-plane of agent A induced by agent B (paper eq. 5).

    Args:
        px, py: ``p_B - p_A`` [m].
        vrx, vry: ``v_A - v_B`` [m/s].
        vax, vay: A's current velocity, the optimisation velocity ``v_A^opt`` [m/s].
        combined_radius: ``r_A + r_B`` (margins included) [m], > 0.
        inv_tau: 1 / time horizon [1/s].
        inv_dt: 1 / time step [1/s], used when the agents already overlap.
        responsibility: share ``w`` of ``u`` that A takes (1/2 reciprocal, 1 for passive B).
        tie_sign: +1 or -1, picks the push direction only for exactly coincident centres with
            ``v_rel == 0`` (the two agents of a pair must pass opposite signs).

    Returns:
        ``(p_x, p_y, d_x, d_y)`` of the half-plane [m/s], [-].
    """
    dist2 = px * px + py * py
    r2 = combined_radius * combined_radius
    if dist2 > r2:
        cx = vrx - px * inv_tau
        cy = vry - py * inv_tau
        c2 = cx * cx + cy * cy
        cp = cx * px + cy * py
        if cp < 0.0 and cp * cp > r2 * c2:
            # Closest boundary point is on the cut-off arc: normal points from the disc centre.
            cl = math.sqrt(c2)
            nx = cx / cl
            ny = cy / cl
            ul = combined_radius * inv_tau - cl
            ux = ul * nx
            uy = ul * ny
            dx = ny
            dy = -nx
        else:
            leg = math.sqrt(dist2 - r2)
            if px * cy - py * cx > 0.0:
                # Left leg: p rotated counter-clockwise; VO on its right, permitted on its left.
                dx = (px * leg - py * combined_radius) / dist2
                dy = (px * combined_radius + py * leg) / dist2
            else:
                # Right leg: p rotated clockwise; VO on its left, so the line runs inwards.
                dx = -(px * leg + py * combined_radius) / dist2
                dy = -(py * leg - px * combined_radius) / dist2
            along = vrx * dx + vry * dy
            ux = along * dx - vrx
            uy = along * dy - vry
    else:
        # Overlapping: leave the disc D(p / dt, R / dt) within this step.
        cx = vrx - px * inv_dt
        cy = vry - py * inv_dt
        cl = math.sqrt(cx * cx + cy * cy)
        if cl > 0.0:
            nx = cx / cl
            ny = cy / cl
        elif dist2 > 0.0:
            dist = math.sqrt(dist2)
            nx = -px / dist
            ny = -py / dist
        else:
            nx = tie_sign
            ny = 0.0
        ul = combined_radius * inv_dt - cl
        ux = ul * nx
        uy = ul * ny
        dx = ny
        dy = -nx
    return vax + responsibility * ux, vay + responsibility * uy, dx, dy


@numba.njit(cache=True)
def _push(lines: np.ndarray, n: int, px: float, py: float, dx: float, dy: float) -> int:
    lines[n, 0] = px
    lines[n, 1] = py
    lines[n, 2] = dx
    lines[n, 3] = dy
    return n + 1


@numba.njit(cache=True)
def obstacle_halfplane(
    edges: np.ndarray,
    e: int,
    ax: float,
    ay: float,
    vx: float,
    vy: float,
    radius: float,
    inv_tau_obst: float,
    lines: np.ndarray,
    n_lines: int,
) -> int:
    """Append the half-plane of one obstacle edge to ``lines`` (at most one row), RVO2's way.

    Args:
        edges, e: the edge table and the row of this edge (12 floats: vertex 1, vertex 2 [m], the
            edge's unit direction, the unit directions of the previous and of the next edge, and
            whether vertex 1 and vertex 2 are convex, 1.0 / 0.0; directions are NaN for a point
            obstacle).
        ax, ay: position of agent A [m] (world).
        vx, vy: A's current velocity [m/s].
        radius: A's radius (margin included) [m].
        inv_tau_obst: 1 / obstacle time horizon [1/s].
        lines: (L, 4) half-planes; rows ``0..n_lines-1`` are this agent's earlier obstacle lines.
        n_lines: number of rows in use.

    Returns:
        the new number of rows (``n_lines`` or ``n_lines + 1``).
    """
    p1x = edges[e, 0] - ax
    p1y = edges[e, 1] - ay
    p2x = edges[e, 2] - ax
    p2y = edges[e, 3] - ay
    ux = edges[e, 4]
    uy = edges[e, 5]
    r_tau = radius * inv_tau_obst
    # Already covered: both cut-off circles lie beyond an earlier line.
    c1x = inv_tau_obst * p1x
    c1y = inv_tau_obst * p1y
    c2x = inv_tau_obst * p2x
    c2y = inv_tau_obst * p2y
    for j in range(n_lines):
        qx = lines[j, 0]
        qy = lines[j, 1]
        ex = lines[j, 2]
        ey = lines[j, 3]
        if (c1x - qx) * ey - (c1y - qy) * ex - r_tau >= -COVERED_EPS and (c2x - qx) * ey - (
            c2y - qy
        ) * ex - r_tau >= -COVERED_EPS:
            return n_lines
    d1 = p1x * p1x + p1y * p1y
    d2 = p2x * p2x + p2y * p2y
    r2 = radius * radius
    ox = p2x - p1x
    oy = p2y - p1y
    len2 = ox * ox + oy * oy
    convex1 = edges[e, 10] != 0.0
    convex2 = edges[e, 11] != 0.0
    point = len2 == 0.0
    if point:
        if d1 <= r2:  # overlapping a pillar: do not move deeper
            n = math.sqrt(d1)
            if n == 0.0:
                return n_lines
            return _push(lines, n_lines, 0.0, 0.0, -p1y / n, p1x / n)
        s = 0.0
        dist_line = d1
    else:
        s = -(p1x * ox + p1y * oy) / len2
        lx = -p1x - s * ox
        ly = -p1y - s * oy
        dist_line = lx * lx + ly * ly
        if s < 0.0 and d1 <= r2:
            # Overlapping the first vertex: ignored when it is not convex.
            if convex1:
                n = math.sqrt(d1)
                n_lines = _push(lines, n_lines, 0.0, 0.0, -p1y / n, p1x / n)
            return n_lines
        if s > 1.0 and d2 <= r2:
            # Overlapping the second vertex: ignored when non-convex or when the next edge covers it.
            if convex2 and p2x * edges[e, 9] - p2y * edges[e, 8] >= 0.0:
                n = math.sqrt(d2)
                n_lines = _push(lines, n_lines, 0.0, 0.0, -p2y / n, p2x / n)
            return n_lines
        if s >= 0.0 and s < 1.0 and dist_line <= r2:
            # Overlapping the edge itself: do not move further into it.
            return _push(lines, n_lines, 0.0, 0.0, -ux, -uy)
    # No overlap. The legs (left / right as seen from A) and the data of the vertices that
    # define the velocity obstacle: left vertex (wx1, wy1), right vertex (wx2, wy2), the
    # direction of the edge before the left vertex (for the foreign-leg test) and of the edge
    # after the right vertex, and the direction of the "first" edge (cut-off line).
    single = False
    if point or (s < 0.0 and dist_line <= r2):
        # Seen so obliquely that the first vertex defines the velocity obstacle.
        if not convex1:
            return n_lines
        single = True
        wx1, wy1, wx2, wy2 = p1x, p1y, p1x, p1y
        cvx_l = convex1
        cvx_r = convex1
        nbx, nby = edges[e, 6], edges[e, 7]  # edge before vertex 1
        rdx, rdy = ux, uy  # "obstacle2" is this edge
        leg = math.sqrt(d1 - r2)
        llx = (p1x * leg - p1y * radius) / d1
        lly = (p1x * radius + p1y * leg) / d1
        rlx = (p1x * leg + p1y * radius) / d1
        rly = (-p1x * radius + p1y * leg) / d1
        cdx, cdy = ux, uy
    elif s > 1.0 and dist_line <= r2:
        # Seen so obliquely that the second vertex defines the velocity obstacle.
        if not convex2:
            return n_lines
        single = True
        wx1, wy1, wx2, wy2 = p2x, p2y, p2x, p2y
        cvx_l = convex2
        cvx_r = convex2
        nbx, nby = ux, uy  # "obstacle1" is the next edge; the edge before it is this one
        rdx, rdy = edges[e, 8], edges[e, 9]
        leg = math.sqrt(d2 - r2)
        llx = (p2x * leg - p2y * radius) / d2
        lly = (p2x * radius + p2y * leg) / d2
        rlx = (p2x * leg + p2y * radius) / d2
        rly = (-p2x * radius + p2y * leg) / d2
        cdx, cdy = edges[e, 8], edges[e, 9]
    else:
        wx1, wy1, wx2, wy2 = p1x, p1y, p2x, p2y
        cvx_l = convex1
        cvx_r = convex2
        nbx, nby = edges[e, 6], edges[e, 7]
        rdx, rdy = edges[e, 8], edges[e, 9]
        cdx, cdy = ux, uy
        if convex1:
            leg = math.sqrt(d1 - r2)
            llx = (p1x * leg - p1y * radius) / d1
            lly = (p1x * radius + p1y * leg) / d1
        else:  # non-convex left vertex: the left leg extends the cut-off line
            llx = -ux
            lly = -uy
        if convex2:
            leg = math.sqrt(d2 - r2)
            rlx = (p2x * leg + p2y * radius) / d2
            rly = (-p2x * radius + p2y * leg) / d2
        else:
            rlx = ux
            rly = uy
    # A convex vertex's leg must not point into the neighbouring edge: use that edge instead.
    left_foreign = False
    right_foreign = False
    if cvx_l and llx * (-nby) - lly * (-nbx) >= 0.0:
        llx = -nbx
        lly = -nby
        left_foreign = True
    if cvx_r and rlx * rdy - rly * rdx <= 0.0:
        rlx = rdx
        rly = rdy
        right_foreign = True
    lcx = inv_tau_obst * wx1
    lcy = inv_tau_obst * wy1
    rcx = inv_tau_obst * wx2
    rcy = inv_tau_obst * wy2
    cvecx = rcx - lcx
    cvecy = rcy - lcy
    if single:
        t = 0.5
    else:
        t = ((vx - lcx) * cvecx + (vy - lcy) * cvecy) / (cvecx * cvecx + cvecy * cvecy)
    t_left = (vx - lcx) * llx + (vy - lcy) * lly
    t_right = (vx - rcx) * rlx + (vy - rcy) * rly
    if (t < 0.0 and t_left < 0.0) or (single and t_left < 0.0 and t_right < 0.0):
        # Nearest to the left cut-off circle.
        wx = vx - lcx
        wy = vy - lcy
        wl = math.sqrt(wx * wx + wy * wy)
        wx /= wl
        wy /= wl
        return _push(lines, n_lines, lcx + r_tau * wx, lcy + r_tau * wy, wy, -wx)
    if t > 1.0 and t_right < 0.0:
        wx = vx - rcx
        wy = vy - rcy
        wl = math.sqrt(wx * wx + wy * wy)
        wx /= wl
        wy /= wl
        return _push(lines, n_lines, rcx + r_tau * wx, rcy + r_tau * wy, wy, -wx)
    inf = math.inf
    if t < 0.0 or t > 1.0 or single:
        dist_cut = inf
    else:
        ex = vx - (lcx + t * cvecx)
        ey = vy - (lcy + t * cvecy)
        dist_cut = ex * ex + ey * ey
    if t_left < 0.0:
        dist_left = inf
    else:
        ex = vx - (lcx + t_left * llx)
        ey = vy - (lcy + t_left * lly)
        dist_left = ex * ex + ey * ey
    if t_right < 0.0:
        dist_right = inf
    else:
        ex = vx - (rcx + t_right * rlx)
        ey = vy - (rcy + t_right * rly)
        dist_right = ex * ex + ey * ey
    if dist_cut <= dist_left and dist_cut <= dist_right:
        dx = -cdx
        dy = -cdy
        return _push(lines, n_lines, lcx - r_tau * dy, lcy + r_tau * dx, dx, dy)
    if dist_left <= dist_right:
        if left_foreign:
            return n_lines
        return _push(lines, n_lines, lcx - r_tau * lly, lcy + r_tau * llx, llx, lly)
    if right_foreign:
        return n_lines
    dx = -rlx
    dy = -rly
    return _push(lines, n_lines, rcx - r_tau * dy, rcy + r_tau * dx, dx, dy)


@numba.njit(cache=True)
def obstacle_lines(
    edges: np.ndarray,
    ax: float,
    ay: float,
    vx: float,
    vy: float,
    radius: float,
    reach: float,
    inv_tau_obst: float,
    lines: np.ndarray,
    ob_d2: np.ndarray,
    ob_id: np.ndarray,
) -> int:
    """All obstacle half-planes of agent A, written to ``lines[0:n]``; returns ``n``.

    The edges used are RVO2's obstacle neighbours: edges with A strictly on their right (a point
    obstacle is seen from everywhere) whose distance to A is below ``reach`` (RVO2:
    ``tau_obst * v_max + r``), nearest first (equal distances keep the lower edge index first);
    each gives at most one line (:func:`obstacle_halfplane`), later ones may be skipped as covered.

    Args:
        edges: (E, 12) edge table, NaN rows are padding.
        ax, ay, vx, vy: A's position [m] and current velocity [m/s].
        radius: A's radius, margin included [m].
        reach: distance beyond which edges are ignored [m].
        inv_tau_obst: 1 / obstacle time horizon [1/s].
        lines: (>= E, 4) output rows; ob_d2, ob_id: (>= E,) scratch arrays.
    """
    reach2 = reach * reach
    k_obs = 0
    for e in range(edges.shape[0]):
        x1 = edges[e, 0]
        if math.isnan(x1):
            continue  # padding row
        p1x = x1 - ax
        p2x = edges[e, 2] - ax
        if p1x * p2x > 0.0 and abs(p1x) >= reach and abs(p2x) >= reach:
            continue  # both vertices beyond reach on the same side: cannot be a neighbour
        p1y = edges[e, 1] - ay
        ox = p2x - p1x
        oy = edges[e, 3] - ay - p1y
        len2 = ox * ox + oy * oy
        if len2 > 0.0:
            if p1x * oy - p1y * ox >= 0.0:
                continue  # A on the inner side of the edge's line, or on it: back-facing
            s = -(p1x * ox + p1y * oy) / len2  # RVO2's distSqPointLineSegment
            if s < 0.0:
                d2 = p1x * p1x + p1y * p1y
            elif s > 1.0:
                d2 = (p1x + ox) * (p1x + ox) + (p1y + oy) * (p1y + oy)
            else:
                qx = p1x + s * ox
                qy = p1y + s * oy
                d2 = qx * qx + qy * qy
        else:
            d2 = p1x * p1x + p1y * p1y
        if d2 >= reach2:
            continue
        slot = k_obs
        while slot > 0 and ob_d2[slot - 1] > d2:
            ob_d2[slot] = ob_d2[slot - 1]
            ob_id[slot] = ob_id[slot - 1]
            slot -= 1
        ob_d2[slot] = d2
        ob_id[slot] = e
        k_obs += 1
    n_lines = 0
    for k in range(k_obs):
        n_lines = obstacle_halfplane(edges, ob_id[k], ax, ay, vx, vy, radius, inv_tau_obst, lines, n_lines)
    return n_lines
