"""Vectorised 2D geometry used by the crowd world: closest approach along a step, segment distances.

All functions broadcast over leading dimensions; the last axis holds (x, y) [m].
"""

from __future__ import annotations

import numpy as np


def closest_approach(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Minimum distance between two points moving linearly from p0→p1 and q0→q1 over the same interval.

    The relative position is ``w(s) = (p0 - q0) + s·((p1 - p0) - (q1 - q0))`` for s ∈ [0, 1]; its norm is
    minimised in closed form (CrowdNav checks collisions the same way, "closest approach over the step").

    Shapes broadcast: ``(..., 2)`` → ``(...)`` [m].

    >>> float(closest_approach(np.array([-1.0, 0]), np.array([1.0, 0]), np.array([0.0, 0.5]), np.array([0.0, 0.5])))
    0.5
    """
    w0 = p0 - q0
    dw = (p1 - p0) - (q1 - q0)
    a = np.sum(dw * dw, axis=-1)
    b = np.sum(w0 * dw, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(a > 1e-12, -b / np.where(a > 1e-12, a, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    w = w0 + s[..., None] * dw
    return np.sqrt(np.sum(w * w, axis=-1))


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``a``–``b`` (broadcast ``(..., 2)`` → ``(...)``) [m]."""
    ab = b - a
    ap = p - a
    denom = np.sum(ab * ab, axis=-1)
    t = np.clip(np.sum(ap * ab, axis=-1) / np.where(denom > 1e-12, denom, 1.0), 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt(np.sum(d * d, axis=-1))


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def segments_intersect(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """True where segment p0–p1 properly crosses or touches segment q0–q1 (broadcast, (..., 2) → (...))."""
    r = p1 - p0
    s = q1 - q0
    denom = _cross(r, s)
    qp = q0 - p0
    with np.errstate(invalid="ignore", divide="ignore"):
        t = _cross(qp, s) / denom
        u = _cross(qp, r) / denom
    return (np.abs(denom) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)


def segment_segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Minimum distance between segments p0–p1 and q0–q1 (broadcast ``(..., 2)`` → ``(...)``) [m].

    Zero when they intersect; otherwise the minimum of the four endpoint-to-segment distances (exact for
    non-intersecting segments in 2D).
    """
    d = np.minimum(
        np.minimum(point_segment_distance(p0, q0, q1), point_segment_distance(p1, q0, q1)),
        np.minimum(point_segment_distance(q0, p0, p1), point_segment_distance(q1, p0, p1)),
    )
    return np.where(segments_intersect(p0, p1, q0, q1), 0.0, d)
