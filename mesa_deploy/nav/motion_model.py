"""Differential-drive odometry motion model (Thrun, Burgard & Fox, *Probabilistic Robotics*, Table 5.6).

The odometry increment between two odometry poses is decomposed into a first rotation ``δrot1``
towards the direction of travel, a translation ``δtrans`` and a second rotation ``δrot2``. Each is
perturbed with zero-mean Gaussian noise whose variance grows with the motion:

    σ²(rot1)  = α1 · rot1² + α2 · trans²
    σ²(trans) = α3 · trans² + α4 · (rot1² + rot2²)
    σ²(rot2)  = α1 · rot2² + α2 · trans²

with Nav2/AMCL's naming: α1 rotation noise from rotation, α2 rotation noise from translation,
α3 translation noise from translation, α4 translation noise from rotation. As in AMCL's ``diff``
model, driving backwards is not penalised as a half-turn: the rotation magnitudes used in the
variances are ``min(|rot|, |rot ± π|)``, and a translation below 1 cm has no ``δrot1`` (pure
rotation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..se2 import wrap


@dataclass(frozen=True)
class MotionModelConfig:
    """Noise parameters (Nav2 AMCL defaults 0.2)."""

    alpha1: float = 0.2  # rotation noise from rotation [rad²/rad²]
    alpha2: float = 0.2  # rotation noise from translation [rad²/m²]
    alpha3: float = 0.2  # translation noise from translation [m²/m²]
    alpha4: float = 0.2  # translation noise from rotation [m²/rad²]
    min_trans_for_rot1_m: float = 0.01  # below this translation δrot1 = 0 [m]

    def __post_init__(self) -> None:
        for name in ("alpha1", "alpha2", "alpha3", "alpha4", "min_trans_for_rot1_m"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"MotionModelConfig: field '{name}' must be finite and ≥ 0, got {v!r}")


def decompose(
    odom_prev: np.ndarray, odom_now: np.ndarray, min_trans_m: float = 0.01
) -> tuple[float, float, float]:
    """(δrot1 [rad], δtrans [m], δrot2 [rad]) between two (3,) odometry poses."""
    dx = float(odom_now[0] - odom_prev[0])
    dy = float(odom_now[1] - odom_prev[1])
    trans = math.hypot(dx, dy)
    rot1 = 0.0 if trans < min_trans_m else float(wrap(math.atan2(dy, dx) - odom_prev[2]))
    rot2 = float(wrap(odom_now[2] - odom_prev[2] - rot1))
    return rot1, trans, rot2


def sample(
    particles: np.ndarray,
    odom_prev: np.ndarray,
    odom_now: np.ndarray,
    config: MotionModelConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Propagate (N, 3) particle poses (map frame) by the noisy odometry increment.

    Args:
        particles: (N, 3) poses x [m], y [m], yaw [rad].
        odom_prev / odom_now: (3,) odometry poses (odom frame) at the last and current update.
        config: noise parameters; all alphas 0 gives the exact odometry increment.
        rng: random generator.
    Returns:
        (N, 3) new poses (a new array; yaw wrapped).
    """
    rot1, trans, rot2 = decompose(odom_prev, odom_now, config.min_trans_for_rot1_m)
    # noise magnitudes ignore the direction of travel (backwards motion ≠ half-turns)
    r1 = min(abs(rot1), abs(float(wrap(rot1 - math.pi))))
    r2 = min(abs(rot2), abs(float(wrap(rot2 - math.pi))))
    a1, a2, a3, a4 = config.alpha1, config.alpha2, config.alpha3, config.alpha4
    sd_rot1 = math.sqrt(a1 * r1 * r1 + a2 * trans * trans)
    sd_trans = math.sqrt(a3 * trans * trans + a4 * (r1 * r1 + r2 * r2))
    sd_rot2 = math.sqrt(a1 * r2 * r2 + a2 * trans * trans)
    n = len(particles)
    noise = rng.standard_normal((3, n)) if n else np.zeros((3, 0))
    rot1_h = rot1 - sd_rot1 * noise[0]
    trans_h = trans - sd_trans * noise[1]
    rot2_h = rot2 - sd_rot2 * noise[2]
    out = np.empty_like(particles, dtype=np.float64)
    heading = particles[:, 2] + rot1_h
    out[:, 0] = particles[:, 0] + trans_h * np.cos(heading)
    out[:, 1] = particles[:, 1] + trans_h * np.sin(heading)
    out[:, 2] = wrap(heading + rot2_h)
    return out
