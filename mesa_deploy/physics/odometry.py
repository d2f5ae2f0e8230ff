"""Wheel odometry from encoder angles (pure numpy), with systematic and random error.

Dead reckoning of a differential drive (e.g. Siegwart & Nourbakhsh, *Autonomous Mobile Robots*,
§5.2.4): per update, wheel arc lengths ``d_l = r_l Δφ_l``, ``d_r = r_r Δφ_r``,
``Δs = (d_l + d_r) / 2``, ``Δθ = (d_r − d_l) / b`` and the pose advances along the exact arc
(midpoint heading, ``sinc`` chord factor), which is exact for constant wheel speeds.

Error model (Borenstein & Feng 1996 "UMBmark" classes):
- systematic: the integrator believes wheel radii ``r (1 + e_l)``, ``r (1 + e_r)`` and
  separation ``b (1 + e_b)`` while the physics uses the true values;
- random: each wheel's arc length gets Gaussian noise with variance ``k² |d|`` (``k`` in √m), so
  the error variance grows linearly with the distance each wheel rolled.
The reported covariance propagates only the random part (first order, see :meth:`update`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..se2 import wrap

#: variance reported for the unobserved z / roll / pitch of a planar robot
UNOBSERVED_VAR = 1.0e6


@dataclass(frozen=True)
class OdometryErrorConfig:
    """Odometry error parameters (all zero = perfect encoders)."""

    radius_error_left: float = 0.0  # relative error of the believed left wheel radius (0.01 = +1 %)
    radius_error_right: float = 0.0  # relative error of the believed right wheel radius
    separation_error: float = 0.0  # relative error of the believed wheel separation
    noise_k_sqrt_m: float = 0.0  # random arc-length noise std per √m rolled, per wheel [√m]
    min_pose_var: float = 1.0e-6  # floor of the reported x/y/yaw variances [m², rad²]
    twist_var: float = 1.0e-4  # reported variance of v and ω [(m/s)², (rad/s)²]

    def __post_init__(self) -> None:
        for name in ("radius_error_left", "radius_error_right", "separation_error"):
            if not -0.5 < getattr(self, name) < 0.5:
                raise ConfigError(
                    f"odometry: field '{name}' must be in (-0.5, 0.5), got {getattr(self, name)!r}"
                )
        for name in ("noise_k_sqrt_m", "min_pose_var", "twist_var"):
            if getattr(self, name) < 0:
                raise ConfigError(f"odometry: field '{name}' must be >= 0, got {getattr(self, name)!r}")


class WheelOdometry:
    """Integrates wheel encoder angles into an ``odom``-frame pose.

    Args:
        wheel_radius_m: true wheel radius [m]; wheel_separation_m: true separation [m].
        errors: :class:`OdometryErrorConfig`; rng: generator for the random part.
    """

    def __init__(
        self,
        wheel_radius_m: float,
        wheel_separation_m: float,
        errors: OdometryErrorConfig = OdometryErrorConfig(),
        rng: np.random.Generator | None = None,
    ) -> None:
        self.errors = errors
        self.r_left = wheel_radius_m * (1.0 + errors.radius_error_left)
        self.r_right = wheel_radius_m * (1.0 + errors.radius_error_right)
        self.separation = wheel_separation_m * (1.0 + errors.separation_error)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.reset(0.0, 0.0)

    def reset(self, phi_left_rad: float, phi_right_rad: float) -> None:
        """Restart at the ``odom`` origin with the given encoder angles as the reference."""
        self.x = 0.0
        self.y = 0.0
        self.yaw = 0.0
        self.var_s = 0.0  # accumulated variance along the path [m²]
        self.var_yaw = 0.0  # accumulated yaw variance [rad²]
        self.distance_m = 0.0
        self._phi = (float(phi_left_rad), float(phi_right_rad))

    def update(self, phi_left_rad: float, phi_right_rad: float) -> None:
        """Advance with new absolute encoder angles [rad] (positive = forward)."""
        d_l = (phi_left_rad - self._phi[0]) * self.r_left
        d_r = (phi_right_rad - self._phi[1]) * self.r_right
        self._phi = (float(phi_left_rad), float(phi_right_rad))
        k = self.errors.noise_k_sqrt_m
        if k > 0.0:
            d_l += self.rng.normal(0.0, k * math.sqrt(abs(d_l)))
            d_r += self.rng.normal(0.0, k * math.sqrt(abs(d_r)))
            # first-order propagation of the wheel variances k²|d| into Δs and Δθ
            var_l, var_r = k * k * abs(d_l), k * k * abs(d_r)
            self.var_s += 0.25 * (var_l + var_r)
            self.var_yaw += (var_l + var_r) / (self.separation * self.separation)
        ds = 0.5 * (d_l + d_r)
        dth = (d_r - d_l) / self.separation
        half = 0.5 * dth
        chord = ds * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
        heading = self.yaw + half
        self.x += chord * math.cos(heading)
        self.y += chord * math.sin(heading)
        self.yaw = wrap(self.yaw + dth)
        self.distance_m += abs(ds)

    def twist(self, omega_left_radps: float, omega_right_radps: float) -> tuple[float, float]:
        """Body twist (v [m/s], ω [rad/s]) the integrator believes from wheel rates [rad/s]."""
        v_l = omega_left_radps * self.r_left
        v_r = omega_right_radps * self.r_right
        return 0.5 * (v_l + v_r), (v_r - v_l) / self.separation

    def pose_cov_diag(self) -> tuple[float, float, float, float, float, float]:
        """Variances of (x, y, z, roll, pitch, yaw): along-path + heading-induced lateral part."""
        floor = self.errors.min_pose_var
        lateral = self.distance_m * self.distance_m * self.var_yaw
        var_xy = max(floor, self.var_s + lateral)
        return (var_xy, var_xy, UNOBSERVED_VAR, UNOBSERVED_VAR, UNOBSERVED_VAR, max(floor, self.var_yaw))

    def twist_cov_diag(self) -> tuple[float, float, float, float, float, float]:
        """Variances of (vx, vy, vz, wx, wy, wz)."""
        t = self.errors.twist_var
        return (t, t, UNOBSERVED_VAR, UNOBSERVED_VAR, UNOBSERVED_VAR, t)
