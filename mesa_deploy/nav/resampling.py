"""Resampling primitives shared by the particle filter and its mixture phase.

KLD bound: Fox 2003, *Adapting the sample size in particle filters through KLD-sampling*, eq. 12.
Low-variance (systematic) resampling: Thrun et al., *Probabilistic Robotics*, Table 4.4.
"""

from __future__ import annotations

import numpy as np


def kld_bound(k: np.ndarray, err: float, z: float) -> np.ndarray:
    """KLD sample bound for ``k`` occupied bins (any shape; 0 where ``k ≤ 1``). Fox 2003, eq. 12."""
    k = np.asarray(k, dtype=np.float64)
    km1 = np.maximum(k - 1.0, 1e-12)
    b = 2.0 / (9.0 * km1)
    n = km1 / (2.0 * err) * (1.0 - b + np.sqrt(b) * z) ** 3
    return np.where(k <= 1, 0.0, np.ceil(n))


def low_variance_resample(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) indices drawn by systematic resampling (one uniform offset, n evenly spaced pointers).

    ``weights``: (M,) non-negative, summing to > 0. Each index ``i`` appears ``⌊n w_i⌋`` or
    ``⌈n w_i⌉`` times (w normalised) — the property the tests check.
    """
    w = np.asarray(weights, dtype=np.float64)
    c = np.cumsum(w / w.sum())
    c[-1] = 1.0
    pointers = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(c, pointers, side="right"), len(w) - 1)
