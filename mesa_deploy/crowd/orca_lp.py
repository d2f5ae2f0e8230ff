"""The small linear programs of ORCA (van den Berg, Guy, Lin, Manocha 2011, §5.2), numba-compiled.

Every ORCA constraint is a half-plane in velocity space, stored as one row of a ``lines`` array
(float64, shape (L, 4)): ``[p_x, p_y, d_x, d_y]`` = a point on the boundary line [m/s] and the
line's unit direction. The permitted side is on the *left* of the direction:

    permitted(v)  <=>  det(d, v - p) >= 0,       det(a, b) = a_x b_y - a_y b_x,

so ``violation(v) = det(d, p - v)`` is the signed distance [m/s] by which ``v`` lies on the wrong
side (> 0 means violated).

Three programs, all deterministic (lines are taken in the given order; no random shuffling, the
paper's expected-linear-time argument does not matter for ~20 lines):

* :func:`lp_on_line` -- 1D program on one boundary line under all earlier lines and the
  max-speed disc ``|v| <= radius``.
* :func:`lp_2d` -- incremental 2D program (paper eq. 7): the permitted velocity closest to a target
  (the preferred velocity), or the one furthest along a direction. When the optimum so far violates
  line k, the new optimum lies on line k (convexity), found by :func:`lp_on_line`.
* :func:`lp_3d` -- the fallback when the 2D program is infeasible (paper §5.2, "dense
  situations"): minimise the largest violation of the *soft* lines (agents) while keeping the
  first ``n_hard`` lines (obstacles) and the disc hard. It is the 3D program over ``(v, delta)``
  solved incrementally: when line i is violated by more than the current ``delta``, the new
  optimum makes line i the most violated one, so it lies in every half-plane
  ``violation_j(v) <= violation_i(v)`` (j < i soft), which is a 2D program in direction of the
  inward normal of line i.

All three return plain tuples so the caller can run them inside an njit loop without allocation.

Numba caches each function on disk (``cache=True``) but a cached caller (``orca._orca_kernel``)
does not see edits here: delete ``mesa_deploy/crowd/__pycache__/orca*.nb?`` after changing this file.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Two unit directions whose cross product is below this are treated as parallel [-].
PARALLEL_EPS = 1e-12


@numba.njit(cache=True)
def det2(ax: float, ay: float, bx: float, by: float) -> float:
    """2D cross product ``a_x b_y - a_y b_x``."""
    return ax * by - ay * bx


@numba.njit(cache=True)
def lp_on_line(
    lines: np.ndarray, k: int, radius: float, opt_x: float, opt_y: float, direction_opt: bool
) -> tuple[bool, float, float]:
    """Optimise on boundary line ``k`` subject to ``lines[:k]`` and ``|v| <= radius``.

    Points on the line are ``p + t d``. The disc gives ``t`` in ``[-p.d - s, -p.d + s]`` with
    ``s^2 = (p.d)^2 + radius^2 - |p|^2``; an earlier line j (point q, direction e) requires
    ``det(e, p - q) - t det(d, e) >= 0``, a bound on ``t`` whose side is the sign of ``det(d, e)``.

    Args:
        lines: (L, 4) half-planes, see module docstring.
        k: index of the line to optimise on; lines ``0..k-1`` are constraints.
        radius: max-speed disc radius [m/s], >= 0.
        opt_x, opt_y: target velocity [m/s] (``direction_opt`` False: closest point to it) or a
            unit direction (``direction_opt`` True: furthest point along it).
        direction_opt: which objective.

    Returns:
        ``(feasible, v_x, v_y)``; ``v`` is meaningless when ``feasible`` is False.
    """
    px = lines[k, 0]
    py = lines[k, 1]
    dx = lines[k, 2]
    dy = lines[k, 3]
    pd = px * dx + py * dy
    disc = pd * pd + radius * radius - (px * px + py * py)
    if disc < 0.0:
        return False, 0.0, 0.0  # the line misses the max-speed disc
    s = math.sqrt(disc)
    t_lo = -pd - s
    t_hi = -pd + s
    for j in range(k):
        qx = lines[j, 0]
        qy = lines[j, 1]
        ex = lines[j, 2]
        ey = lines[j, 3]
        denom = det2(dx, dy, ex, ey)
        numer = det2(ex, ey, px - qx, py - qy)
        if abs(denom) <= PARALLEL_EPS:
            if numer < 0.0:
                return False, 0.0, 0.0  # parallel and entirely on the forbidden side of line j
            continue
        t = numer / denom
        if denom > 0.0:
            t_hi = min(t_hi, t)
        elif t > t_lo:
            t_lo = t
        if t_lo > t_hi:
            return False, 0.0, 0.0
    if direction_opt:
        t = t_hi if opt_x * dx + opt_y * dy > 0.0 else t_lo
    else:
        t = dx * (opt_x - px) + dy * (opt_y - py)
        if t < t_lo:
            t = t_lo
        elif t > t_hi:
            t = t_hi
    return True, px + t * dx, py + t * dy


@numba.njit(cache=True)
def lp_2d(
    lines: np.ndarray, n: int, radius: float, opt_x: float, opt_y: float, direction_opt: bool
) -> tuple[int, float, float]:
    """Incremental 2D program over ``lines[:n]`` and the disc ``|v| <= radius`` (paper eq. 7).

    Args:
        lines: (L >= n, 4) half-planes.
        n: number of lines used.
        radius: max speed [m/s].
        opt_x, opt_y: target velocity [m/s], or a unit direction when ``direction_opt``.
        direction_opt: maximise along the direction instead of minimising the distance.

    Returns:
        ``(n_ok, v_x, v_y)``: ``n_ok == n`` on success with the optimum ``v``; otherwise line
        ``n_ok`` made the program infeasible and ``v`` is the optimum over ``lines[:n_ok]``.
    """
    if direction_opt:
        x = opt_x * radius
        y = opt_y * radius
    else:
        norm2 = opt_x * opt_x + opt_y * opt_y
        if norm2 > radius * radius:
            scale = radius / math.sqrt(norm2)
            x = opt_x * scale
            y = opt_y * scale
        else:
            x = opt_x
            y = opt_y
    for k in range(n):
        if det2(lines[k, 2], lines[k, 3], x - lines[k, 0], y - lines[k, 1]) < 0.0:
            ok, nx, ny = lp_on_line(lines, k, radius, opt_x, opt_y, direction_opt)
            if not ok:
                return k, x, y
            x = nx
            y = ny
    return n, x, y


@numba.njit(cache=True)
def lp_3d(
    lines: np.ndarray,
    n: int,
    n_hard: int,
    begin: int,
    radius: float,
    x: float,
    y: float,
    work: np.ndarray,
) -> tuple[float, float]:
    """Minimise the largest violation of the soft lines ``lines[n_hard:n]`` (paper §5.2).

    Lines ``0..n_hard-1`` and the disc stay hard. ``v = (x, y)`` must satisfy ``lines[:begin]``
    (it is what :func:`lp_2d` returned when it failed at ``begin``).

    For soft lines i, j the set ``violation_j(v) <= violation_i(v)`` is the half-plane
    ``det(d_j - d_i, v) >= -(det(d_i, p_i) - det(d_j, p_j))``; it is empty or everything when
    ``d_i == d_j`` and is then skipped (the current optimum already decides it).

    Args:
        lines: (L >= n, 4) half-planes, hard ones first.
        n: number of lines.
        n_hard: number of leading hard lines.
        begin: first line that may be violated.
        radius: max speed [m/s].
        x, y: start velocity [m/s].
        work: (L, 4) scratch array.

    Returns:
        the velocity ``(v_x, v_y)`` [m/s].
    """
    delta = 0.0
    for i in range(begin, n):
        pxi = lines[i, 0]
        pyi = lines[i, 1]
        dxi = lines[i, 2]
        dyi = lines[i, 3]
        if det2(dxi, dyi, pxi - x, pyi - y) <= delta:
            continue
        m = 0
        for j in range(n_hard):
            work[m, 0] = lines[j, 0]
            work[m, 1] = lines[j, 1]
            work[m, 2] = lines[j, 2]
            work[m, 3] = lines[j, 3]
            m += 1
        ci = det2(dxi, dyi, pxi, pyi)
        for j in range(n_hard, i):
            ddx = lines[j, 2] - dxi
            ddy = lines[j, 3] - dyi
            length = math.sqrt(ddx * ddx + ddy * ddy)
            if length <= PARALLEL_EPS:
                continue
            c = ci - det2(lines[j, 2], lines[j, 3], lines[j, 0], lines[j, 1])
            s = -c / (length * length)  # point s * (-dd_y, dd_x) has det(dd, point) = -c
            work[m, 0] = -s * ddy
            work[m, 1] = s * ddx
            work[m, 2] = ddx / length
            work[m, 3] = ddy / length
            m += 1
        # Move as far as possible along the inward normal of line i (its left normal).
        n_ok, tx, ty = lp_2d(work, m, radius, -dyi, dxi, True)
        if n_ok == m:  # otherwise only rounding failed it: keep the previous optimum
            x = tx
            y = ty
        delta = det2(dxi, dyi, pxi - x, pyi - y)
    return x, y


@numba.njit(cache=True)
def solve_velocity(
    lines: np.ndarray,
    n: int,
    n_hard: int,
    radius: float,
    pref_x: float,
    pref_y: float,
    work: np.ndarray,
) -> tuple[float, float]:
    """ORCA's choice of velocity: closest to ``pref`` inside all half-planes and ``|v| <= radius``.

    Falls back to :func:`lp_3d` when that set is empty, with the obstacle lines hard (RVO2's
    ``linearProgram3(lines, numObstLines, ...)``). Obstacle lines always admit ``v = 0`` (an
    overlapping agent only gets "do not move deeper", a line through the origin), so the hard set
    is feasible; should rounding make it fail, the optimum over the lines before the failing one
    is kept, as in RVO2.

    Args:
        lines: (L >= n, 4) half-planes, the ``n_hard`` hard (obstacle) lines first.
        n, n_hard: numbers of lines.
        radius: max speed [m/s].
        pref_x, pref_y: preferred velocity [m/s].
        work: (L, 4) scratch array.

    Returns:
        the new velocity ``(v_x, v_y)`` [m/s].
    """
    n_ok, x, y = lp_2d(lines, n, radius, pref_x, pref_y, False)
    if n_ok < n:
        x, y = lp_3d(lines, n, n_hard, n_ok, radius, x, y, work)
    return x, y
