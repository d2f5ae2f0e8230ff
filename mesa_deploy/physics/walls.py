"""Walls from an occupancy map (pure numpy/numba): merged boxes for physics, outline segments for ORCA.

- :func:`blocked_cells`: what the physics treats as solid: occupied cells *and* unknown cells (-1). A
  SLAM map is unknown outside its walls and in the shadows of obstacles; a robot (or a human) must not
  drive into space nobody has seen, so the simulated world is solid there.
- :func:`merge_cells` covers a mask exactly with few disjoint axis-aligned boxes by greedy maximal
  rectangles (numba, a pass in scan order; at every uncovered cell the larger of "widest run, then
  as many rows as fit" and "tallest run, then as many columns as fit" is taken; the pass is made from
  each of the four corners and the fewest boxes kept). Ragged SLAM walls and unknown regions merge
  into a few boxes per jag instead of one box per cell.
- :func:`boundary_boxes`: the boxes that touch a passable cell. A ray or a body starting in passable
  space meets a box enclosed by other boxes only after one of these, so the physics needs no other.
- :func:`outline_segments` returns the boundary between blocked and passable cells (and the grid's
  edge next to passable cells) as maximal straight segments, the obstacle input ORCA needs (van den
  Berg et al. 2011 treat obstacles as line segments).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..nav.map_file import OCCUPIED_MIN, OccupancyMap


def blocked_cells(occ_map: OccupancyMap, occupied_threshold: int = OCCUPIED_MIN) -> np.ndarray:
    """(H, W) bool: cells that are solid in the simulated world (occupied ≥ threshold, or unknown)."""
    return occ_map.solid(occupied_threshold)


@numba.njit(cache=True)
def _cell(mask: np.ndarray, used: np.ndarray, i: int, j: int, transposed: bool) -> bool:  # pragma: no cover
    """Cell (i, j) is blocked and not yet covered; ``transposed`` swaps the axes."""
    if transposed:
        return mask[j, i] and not used[j, i]
    return mask[i, j] and not used[i, j]


@numba.njit(cache=True)
def _run_then_grow(
    mask: np.ndarray, used: np.ndarray, r: int, c: int, transposed: bool
) -> tuple[int, int]:  # pragma: no cover - numba
    """From (r, c): the longest run along the second axis, then as many lines of the first axis as fit.

    Returns the half-open ends (end along axis 0, end along axis 1) of the box in ``transposed`` axes.
    """
    n0, n1 = (mask.shape[1], mask.shape[0]) if transposed else (mask.shape[0], mask.shape[1])
    i, j = (c, r) if transposed else (r, c)
    j1 = j
    while j1 < n1 and _cell(mask, used, i, j1, transposed):
        j1 += 1
    i1 = i + 1
    while i1 < n0:
        for jj in range(j, j1):
            if not _cell(mask, used, i1, jj, transposed):
                return i1, j1
        i1 += 1
    return i1, j1


@numba.njit(cache=True)
def _greedy_rectangles(mask: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    h, w = mask.shape
    used = np.zeros((h, w), dtype=np.bool_)
    out = np.empty((1024, 4), dtype=np.int64)
    k = 0
    for r in range(h):
        for c in range(w):
            if not mask[r, c] or used[r, c]:
                continue
            ra, c1 = _run_then_grow(mask, used, r, c, False)  # widest run in the row, grown over rows
            cb, r1 = _run_then_grow(mask, used, r, c, True)  # tallest run in the column, grown over columns
            if (ra - r) * (c1 - c) >= (r1 - r) * (cb - c):
                box_r1, box_c1 = ra, c1
            else:
                box_r1, box_c1 = r1, cb
            used[r:box_r1, c:box_c1] = True
            if k == out.shape[0]:
                bigger = np.empty((2 * k, 4), dtype=np.int64)
                bigger[:k] = out
                out = bigger
            out[k, 0] = r
            out[k, 1] = c
            out[k, 2] = box_r1
            out[k, 3] = box_c1
            k += 1
    return out[:k].copy()


def merge_cells(mask: np.ndarray) -> np.ndarray:
    """Cover ``mask`` (H, W) bool exactly with disjoint boxes (greedy maximal rectangles, see module doc).

    Returns:
        (K, 4) int64 ``[row0, col0, row1, col1]``, half-open (cells ``row0 ≤ r < row1``,
        ``col0 ≤ c < col1``), sorted by ``(row0, col0)``.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2 or mask.size == 0:
        return np.zeros((0, 4), dtype=np.int64)
    h, w = mask.shape
    best = None
    for flip_r in (False, True):  # the greedy pass from each corner; the fewest boxes win
        for flip_c in (False, True):
            m = mask[::-1] if flip_r else mask
            m = m[:, ::-1] if flip_c else m
            b = _greedy_rectangles(np.ascontiguousarray(m)).reshape(-1, 4)
            if flip_r:
                b = np.stack([h - b[:, 2], b[:, 1], h - b[:, 0], b[:, 3]], axis=1)
            if flip_c:
                b = np.stack([b[:, 0], w - b[:, 3], b[:, 2], w - b[:, 1]], axis=1)
            if best is None or len(b) < len(best):
                best = b
    order = np.lexsort((best[:, 1], best[:, 0]))
    return np.ascontiguousarray(best[order])


def boundary_boxes(boxes: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """(K,) bool: which boxes of a cover of ``blocked`` touch a passable cell (8-neighbourhood).

    A box all of whose neighbouring cells are blocked lies inside the solid region: no ray from and no
    body in passable space reaches it before a boundary box.
    """
    boxes = np.asarray(boxes, dtype=np.int64).reshape(-1, 4)
    passable = ~np.asarray(blocked, dtype=bool)
    h, w = passable.shape
    # summed-area table of passable cells: any passable cell in the box grown by one cell
    sat = np.zeros((h + 1, w + 1), dtype=np.int64)
    sat[1:, 1:] = np.cumsum(np.cumsum(passable, axis=0), axis=1)
    r0 = np.clip(boxes[:, 0] - 1, 0, h)
    c0 = np.clip(boxes[:, 1] - 1, 0, w)
    r1 = np.clip(boxes[:, 2] + 1, 0, h)
    c1 = np.clip(boxes[:, 3] + 1, 0, w)
    count = sat[r1, c1] - sat[r0, c1] - sat[r1, c0] + sat[r0, c0]
    return count > 0


def rasterize_boxes(boxes: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`merge_cells`: (K, 4) cell boxes → (H, W) bool mask."""
    mask = np.zeros(shape, dtype=bool)
    for r0, c0, r1, c1 in np.asarray(boxes, dtype=np.int64):
        mask[r0:r1, c0:c1] = True
    return mask


def boxes_to_world(occ_map: OccupancyMap, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Cell boxes → map-frame box centres and half extents.

    Returns:
        centres (K, 2) [m], half_extents (K, 2) [m] along the grid's column/row axes, and the
        grid yaw [rad] (every box is rotated by it).
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    res = occ_map.resolution_m
    ox, oy, yaw = occ_map.origin_xy_yaw
    gx = 0.5 * (boxes[:, 1] + boxes[:, 3]) * res
    gy = 0.5 * (boxes[:, 0] + boxes[:, 2]) * res
    c, s = math.cos(yaw), math.sin(yaw)
    centres = np.stack([ox + c * gx - s * gy, oy + s * gx + c * gy], axis=-1)
    half = np.stack([(boxes[:, 3] - boxes[:, 1]) * res / 2, (boxes[:, 2] - boxes[:, 0]) * res / 2], axis=-1)
    return centres, half, yaw


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    padded = np.concatenate(([False], flags, [False]))
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[0::2], edges[1::2])]


def _horizontal_faces(occ: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Faces between rows r-1 and r of ``occ`` (H, W) bool as (x1, y1, x2, y2) runs, blocked side on the left."""
    segs = []
    passable = ~occ
    for r in range(1, occ.shape[0]):
        # blocked below, passable above: a wall's top face; with the wall on the left one walks -x
        segs += [(b, r, a, r) for a, b in _runs(occ[r - 1] & passable[r])]
        segs += [(a, r, b, r) for a, b in _runs(passable[r - 1] & occ[r])]
    return segs


def outline_segments(occ_map: OccupancyMap, *, occupied_threshold: int = OCCUPIED_MIN) -> np.ndarray:
    """Blocked/passable boundary as maximal segments in the map frame.

    A cell is blocked when it is occupied (value ≥ ``occupied_threshold``) or unknown (-1), as in
    :func:`blocked_cells`; outside the grid counts as blocked, so passable cells on the grid's edge get
    a segment there too. Faces between two blocked cells are not segments (nobody walks there).

    Returns:
        (S, 4) float64 ``[x1, y1, x2, y2]`` [m]. Segments are oriented with the blocked side on
        the left (counter-clockwise around each obstacle), which ORCA implementations may use.
    """
    occ = np.pad(blocked_cells(occ_map, occupied_threshold), 1, constant_values=True)
    # in cell-corner grid coords (col, row) of the padded grid; horizontal faces (grid line y = r), then the
    # vertical ones as the horizontal faces of the transposed grid, mirrored back (x ↔ y, which reverses the
    # direction, so it is flipped to keep the blocked side on the left)
    segs = _horizontal_faces(occ)
    segs += [(y2, x2, y1, x1) for x1, y1, x2, y2 in _horizontal_faces(occ.T)]
    if not segs:
        return np.zeros((0, 4))
    g = (np.array(segs, dtype=np.float64) - 1.0) * occ_map.resolution_m  # undo the padding
    ox, oy, yaw = occ_map.origin_xy_yaw
    cs, sn = math.cos(yaw), math.sin(yaw)
    out = np.empty_like(g)
    for i in (0, 2):
        out[:, i] = ox + cs * g[:, i] - sn * g[:, i + 1]
        out[:, i + 1] = oy + sn * g[:, i] + cs * g[:, i + 1]
    return out


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances from points (N, 2) to segments (S, 4).

    Returns:
        dist (N, S) [m] and closest points (N, S, 2).
    """
    p = np.asarray(points, dtype=np.float64)[:, None, :]
    a = segments[None, :, 0:2]
    b = segments[None, :, 2:4]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=-1), 1e-18)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1), closest


def push_out_of_walls(
    positions: np.ndarray, radii: np.ndarray, segments: np.ndarray, *, iterations: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """Move discs that overlap wall segments out along the contact normal (a hard guard after ORCA).

    Args:
        positions (N, 2) [m], radii (N,) [m], segments (S, 4).
    Returns:
        corrected positions (N, 2) and (N,) bool: which discs were moved.
    """
    pos = np.array(positions, dtype=np.float64, copy=True)
    moved = np.zeros(pos.shape[0], dtype=bool)
    if pos.shape[0] == 0 or segments.shape[0] == 0:
        return pos, moved
    for _ in range(iterations):
        dist, closest = point_segment_distance(pos, segments)
        pen = radii[:, None] - dist  # > 0: overlapping
        j = np.argmax(pen, axis=1)
        rows = np.arange(pos.shape[0])
        worst = pen[rows, j]
        hit = worst > 1e-9
        if not hit.any():
            break
        cp = closest[rows, j]
        normal = pos - cp
        n = np.linalg.norm(normal, axis=-1, keepdims=True)
        seg = segments[j]
        # centre exactly on the segment: use the segment's left normal (the free side is on the right)
        tangent = seg[:, 2:4] - seg[:, 0:2]
        right = np.stack([tangent[:, 1], -tangent[:, 0]], axis=-1)
        right /= np.maximum(np.linalg.norm(right, axis=-1, keepdims=True), 1e-12)
        normal = np.where(n > 1e-9, normal / np.maximum(n, 1e-12), right)
        pos[hit] += (worst[hit, None] + 1e-6) * normal[hit]
        moved |= hit
    return pos, moved
