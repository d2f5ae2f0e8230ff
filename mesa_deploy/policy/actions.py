"""Discrete action spaces (DESIGN.md §4, CrowdNav style).

* holonomic: stop + 5 speeds × 16 headings = 81. Speeds are exponentially spaced,
  ``v_k = (e^{k/5} − 1)/(e − 1) · v_pref`` for k = 1..5; headings are relative to the direction to the goal
  (``2π j / 16``), so "straight at the goal" is always available.
* unicycle: stop + 5 speeds × 16 rotations ``Δθ ∈ linspace(−ω_max Δt, ω_max Δt, 16)`` = 81
  (CrowdNav's ActionRot: rotate by Δθ, then drive at v).

``table`` holds (speed [m/s], angle [rad]) per action; :meth:`ActionSpace.to_env` turns indices into the
crowd world's ``(B, 2)`` action (holonomic: world-frame velocity; unicycle: (v, Δθ)).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class ActionSpace:
    kinematics: str  # "holonomic" | "unicycle"
    v_pref_mps: float
    w_max_radps: float = 2.84
    dt_s: float = 0.25
    n_speeds: int = 5
    n_headings: int = 16

    def __post_init__(self) -> None:
        if self.kinematics not in ("holonomic", "unicycle"):
            raise ValueError(f"kinematics must be 'holonomic' or 'unicycle', got {self.kinematics!r}")

    @property
    def n(self) -> int:
        return 1 + self.n_speeds * self.n_headings

    @cached_property
    def table(self) -> np.ndarray:
        """(A, 2): action 0 is stop; then speed-major (speed k, angle j). Built once, read-only."""
        k = np.arange(1, self.n_speeds + 1)
        speeds = (np.exp(k / self.n_speeds) - 1.0) / (np.e - 1.0) * self.v_pref_mps
        if self.kinematics == "holonomic":
            angles = 2 * np.pi * np.arange(self.n_headings) / self.n_headings
        else:
            dmax = self.w_max_radps * self.dt_s
            angles = np.linspace(-dmax, dmax, self.n_headings)
        grid = np.stack(np.meshgrid(speeds, angles, indexing="ij"), axis=-1).reshape(-1, 2)
        table = np.vstack([[0.0, 0.0], grid])
        table.flags.writeable = False
        return table

    def to_env(self, idx: np.ndarray, robot_pos: np.ndarray, robot_goal: np.ndarray) -> np.ndarray:
        """Action indices (B,) → crowd-world actions (B, 2)."""
        tab = self.table[np.asarray(idx)]
        if self.kinematics == "unicycle":
            return tab
        d = robot_goal - robot_pos
        ang = np.arctan2(d[..., 1], d[..., 0]) + tab[..., 1]
        return tab[..., :1] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    def all_to_env(self, robot_pos: np.ndarray, robot_goal: np.ndarray) -> np.ndarray:
        """Every action for every episode: (B, A, 2) crowd-world actions."""
        B = robot_pos.shape[0]
        idx = np.broadcast_to(np.arange(self.n), (B, self.n))
        return self.to_env(idx, robot_pos[:, None], robot_goal[:, None])

    def nearest(
        self,
        env_action: np.ndarray,
        robot_pos: np.ndarray,
        robot_goal: np.ndarray,
        robot_theta: np.ndarray | None = None,
    ) -> np.ndarray:
        """Index (B,) of the discrete action closest to a continuous crowd-world action (demonstrations).

        Holonomic: nearest velocity vector. Unicycle: ``env_action`` is (v, Δθ); nearest in (v, Δθ·v_pref).
        """
        cand = self.all_to_env(robot_pos, robot_goal)
        if self.kinematics == "unicycle":
            scale = np.array([1.0, self.v_pref_mps])
            d = (cand - env_action[:, None]) * scale
        else:
            d = cand - env_action[:, None]
        return np.argmin(np.sum(d * d, axis=-1), axis=-1)
