"""Planar rigid transforms SE(2): poses and offsets as (..., 3) arrays (x [m], y [m], yaw [rad]).

One convention for the whole package:

* :func:`wrap` maps an angle to [-π, π] as the IEEE remainder by 2π (``math.remainder``): an angle
  already in range comes back bit for bit, and a wrapped angle differs from the input by a multiple of
  the float 2π only. Every other formula (``(a + π) % 2π − π``, ``atan2(sin a, cos a)``) perturbs
  in-range angles by an ulp, which makes seeded runs depend on where a wrap was written.
* :func:`compose` is ``a ⊕ b`` (b expressed in a's frame, carried into a's parent frame),
  :func:`inverse` is ``⊖a`` with ``compose(a, inverse(a)) = 0``, :func:`between` is ``⊖a ⊕ b`` (b seen
  from a). All broadcast over leading dimensions.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TWO_PI", "between", "compose", "inverse", "wrap"]

TWO_PI = 2.0 * math.pi


def wrap(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) [rad] → [-π, π]; a Python float in, a float out; arrays keep their shape.

    In range, the input is returned unchanged (exact); ties at ±π round half to even, as IEEE does.
    """
    if isinstance(a, (float, int)) and not isinstance(a, bool):
        return math.remainder(float(a), TWO_PI)
    x = np.asarray(a, dtype=np.float64)
    return x - TWO_PI * np.round(x / TWO_PI)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a ⊕ b`` for (..., 3) poses; the yaw wrapped to [-π, π]."""
    p = np.asarray(a, dtype=np.float64)
    o = np.asarray(b, dtype=np.float64)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    x = p[..., 0] + c * o[..., 0] - s * o[..., 1]
    y = p[..., 1] + s * o[..., 0] + c * o[..., 1]
    yaw = wrap(p[..., 2] + o[..., 2])
    return np.stack(np.broadcast_arrays(x, y, yaw), axis=-1)


def inverse(a: np.ndarray) -> np.ndarray:
    """``⊖a`` for (..., 3) poses: ``compose(a, inverse(a)) = compose(inverse(a), a) = 0``."""
    p = np.asarray(a, dtype=np.float64)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    x = -c * p[..., 0] - s * p[..., 1]
    y = s * p[..., 0] - c * p[..., 1]
    return np.stack(np.broadcast_arrays(x, y, wrap(-p[..., 2])), axis=-1)


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``⊖a ⊕ b``: pose b expressed in the frame of pose a (the odometry increment from a to b)."""
    return compose(inverse(a), b)
