"""Multi-target tracking of detected humans: constant-velocity Kalman filters + optimal assignment.

Per track the state is ``[x, y, vx, vy]`` (map frame, m and m/s) with the discrete white-noise
acceleration model (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, §6.3.2): over ``dt``

    F = [[I, dt·I], [0, I]],   Q = σ_a² · [[dt⁴/4 · I, dt³/2 · I], [dt³/2 · I, dt² · I]]

and a position measurement ``z = H x + v``, ``H = [I 0]``, ``R = σ_z² I``. All tracks are predicted
and updated at once (batched 4 × 4 algebra, Joseph-form covariance update).

Association: the squared Mahalanobis distance ``νᵀ S⁻¹ ν`` between every track's predicted position
and every detection, gated by ``gate_chi2`` (χ² with 2 degrees of freedom) and by ``gate_max_m``, is
minimised with :func:`scipy.optimize.linear_sum_assignment`; gated pairs are never assigned.

Track life: an unassigned detection starts a *tentative* track (velocity 0, std
``init_speed_std_mps``); it is *confirmed* after ``confirm_hits`` associated scans and deleted if it
misses ``tentative_max_misses`` scans before that; a confirmed track is deleted once it has not been
seen for ``max_coast_s`` (until then it coasts on the constant-velocity prediction, reported at its
predicted position, so a person hidden for a few scans keeps its id). Only confirmed tracks are
reported. Ids are never reused.

Static-obstacle memory (round things the map does not explain: a pillar, a bin, a post missing from
the map): a track whose every measured position has stayed within ``static_max_displacement_m`` of its
first one for ``static_after_s`` is not a person walking but a static obstacle. It is removed from the
tracks and remembered as a disc (mean measured position, largest measured radius); from then on a
detection whose centre lies within that radius + ``static_margin_m`` of a remembered disc is dropped
before association. A remembered disc that no detection has confirmed for ``static_forget_s`` is
forgotten (something that stood there moved away). A confirmed track that is lost (hidden) before it
has moved leaves a *still candidate*: a track born within ``static_max_displacement_m`` of it within
``static_forget_s`` carries its anchor and still time on (a pillar hidden by a passer-by is not learnt
anew). The price: a person who stands still from the moment
it is first seen is reported for ``static_after_s`` only; a person who walked and then stopped has moved
more than ``static_max_displacement_m`` since its first measurement and stays a track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..errors import ConfigError
from .detection import Detections


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker parameters (humans walking ≤ 1.8 m/s, LiDAR at 10 Hz)."""

    accel_std_mps2: float = 0.8  # σ_a: white acceleration noise [m/s²]
    meas_std_m: float = 0.05  # σ_z: detection position noise [m]
    init_speed_std_mps: float = 1.0  # velocity std of a new track [m/s]
    gate_chi2: float = 13.8  # Mahalanobis gate (χ²₂ 99.9 %) [-]
    gate_max_m: float = 1.0  # Euclidean gate on the innovation [m]
    confirm_hits: int = 3  # associated scans before a track is reported [-]
    tentative_max_misses: int = 1  # misses that delete a tentative track [-]
    max_coast_s: float = 0.6  # a confirmed track unseen this long is deleted [s]
    radius_smoothing: float = 0.2  # EMA weight of a new radius measurement [-]
    static_after_s: float = 8.0  # a track that has not moved for this long is a static obstacle [s]
    static_max_displacement_m: float = 0.3  # "not moved": every measurement this close to the first [m]
    static_margin_m: float = 0.10  # detections within a remembered disc's radius + this are dropped [m]
    static_forget_s: float = 10.0  # a remembered disc no detection confirmed for this long is forgotten [s]

    def __post_init__(self) -> None:
        for name in (
            "accel_std_mps2",
            "meas_std_m",
            "init_speed_std_mps",
            "gate_chi2",
            "gate_max_m",
            "max_coast_s",
            "static_after_s",
            "static_max_displacement_m",
            "static_margin_m",
            "static_forget_s",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"TrackerConfig: field '{name}' must be finite and > 0, got {v!r}")
        if self.confirm_hits < 1 or self.tentative_max_misses < 1:
            raise ConfigError("TrackerConfig: fields 'confirm_hits' and 'tentative_max_misses' must be ≥ 1")
        if not 0 < self.radius_smoothing <= 1:
            raise ConfigError(
                f"TrackerConfig: field 'radius_smoothing' must be in (0, 1], got {self.radius_smoothing}"
            )


@dataclass(frozen=True)
class TrackedHuman:
    """One tracked human (map frame).

    Attributes:
        id: track id (unique for the tracker's lifetime).
        position_xy: (2,) position [m].
        velocity_xy: (2,) velocity [m/s].
        radius_m: smoothed radius [m].
    """

    id: int
    position_xy: np.ndarray
    velocity_xy: np.ndarray
    radius_m: float


_H = np.hstack([np.eye(2), np.zeros((2, 2))])


class MultiTracker:
    """Tracks humans across scans (see module doc). Feed :meth:`update` once per scan, in time order."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.x = np.zeros((0, 4))
        self.P = np.zeros((0, 4, 4))
        self.ids = np.zeros(0, np.int64)
        self.hits = np.zeros(0, np.int64)
        self.misses = np.zeros(0, np.int64)
        self.last_seen_ns = np.zeros(0, np.int64)
        self.confirmed = np.zeros(0, bool)
        self.radius = np.zeros(0)
        self.anchor = np.zeros((0, 2))  # first measured position of each track [m]
        self.max_disp = np.zeros(0)  # largest distance of a measurement from the anchor [m]
        self.first_seen_ns = np.zeros(0, np.int64)
        self.meas_sum = np.zeros((0, 2))  # sum of measured positions (their mean is a static disc's centre)
        self.meas_n = np.zeros(0, np.int64)
        self.max_radius = np.zeros(0)  # largest measured radius [m]
        # static-obstacle memory: (S, 3) discs (x, y, r) and when a detection last confirmed each [ns]
        self.static_xyr = np.zeros((0, 3))
        self.static_seen_ns = np.zeros(0, np.int64)
        # still candidates: confirmed tracks that died (hidden) before they moved: (C, 2) anchor, when they
        # were first seen, when last [ns]; a track born on one carries its still time on
        self.still_anchor = np.zeros((0, 2))
        self.still_since_ns = np.zeros(0, np.int64)
        self.still_seen_ns = np.zeros(0, np.int64)
        self._next_id = 1
        self._stamp_ns: int | None = None

    def _predict(self, dt: float) -> None:
        if dt <= 0 or len(self.x) == 0:
            return
        q = self.config.accel_std_mps2**2
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        qm = np.zeros((4, 4))
        for i in range(2):
            qm[i, i] = dt**4 / 4
            qm[i, i + 2] = qm[i + 2, i] = dt**3 / 2
            qm[i + 2, i + 2] = dt**2
        self.x = self.x @ f.T
        self.P = f @ self.P @ f.T + q * qm

    def _keep(self, mask: np.ndarray) -> None:
        for name in (
            "x",
            "P",
            "ids",
            "hits",
            "misses",
            "last_seen_ns",
            "confirmed",
            "radius",
            "anchor",
            "max_disp",
            "first_seen_ns",
            "meas_sum",
            "meas_n",
            "max_radius",
        ):
            setattr(self, name, getattr(self, name)[mask])

    def update(self, detections: Detections) -> list[TrackedHuman]:
        """Predict to ``detections.stamp_ns``, associate, update, manage tracks; return confirmed tracks.

        A stamp older than the previous one is treated as simultaneous (no prediction).
        """
        cfg = self.config
        now = int(detections.stamp_ns)
        dt = 0.0 if self._stamp_ns is None else (now - self._stamp_ns) * 1e-9
        self._predict(dt)
        self._stamp_ns = now if self._stamp_ns is None else max(now, self._stamp_ns)
        z = np.asarray(detections.centers_xy, dtype=np.float64).reshape(-1, 2)
        radii = np.asarray(detections.radii_m, dtype=np.float64).reshape(-1)
        z, radii = self._drop_static(z, radii, now)
        n_t, n_d = len(self.x), len(z)
        r_mat = cfg.meas_std_m**2 * np.eye(2)
        assigned_t = np.zeros(n_t, bool)
        assigned_d = np.zeros(n_d, bool)
        if n_t and n_d:
            s = self.P[:, :2, :2] + r_mat  # (T, 2, 2)
            s_inv = np.linalg.inv(s)
            nu = z[None, :, :] - self.x[:, None, :2]  # (T, D, 2)
            d2 = np.einsum("tdi,tij,tdj->td", nu, s_inv, nu)
            ok = (d2 <= cfg.gate_chi2) & (np.linalg.norm(nu, axis=2) <= cfg.gate_max_m)
            cost = np.where(ok, d2, 1e9)
            rows, cols = linear_sum_assignment(cost)
            good = ok[rows, cols]
            rows, cols = rows[good], cols[good]
            if len(rows):
                p = self.P[rows]
                k = p[:, :, :2] @ s_inv[rows]  # (A, 4, 2) = P Hᵀ S⁻¹
                self.x[rows] += np.einsum("aij,aj->ai", k, nu[rows, cols])
                ikh = np.eye(4)[None] - k @ _H[None]
                self.P[rows] = ikh @ p @ ikh.transpose(0, 2, 1) + k @ r_mat @ k.transpose(0, 2, 1)
                a = cfg.radius_smoothing
                self.radius[rows] = (1 - a) * self.radius[rows] + a * radii[cols]
                self.hits[rows] += 1
                self.misses[rows] = 0
                self.max_disp[rows] = np.maximum(
                    self.max_disp[rows], np.hypot(*(z[cols] - self.anchor[rows]).T)
                )
                self.meas_sum[rows] += z[cols]
                self.meas_n[rows] += 1
                self.max_radius[rows] = np.maximum(self.max_radius[rows], radii[cols])
                self.last_seen_ns[rows] = now
                assigned_t[rows] = True
                assigned_d[cols] = True
        self.misses[~assigned_t] += 1
        self.confirmed |= self.hits >= cfg.confirm_hits
        stale = (now - self.last_seen_ns) * 1e-9 > cfg.max_coast_s
        dead = np.where(self.confirmed, stale, self.misses >= cfg.tentative_max_misses)
        static = (
            ~dead
            & ((now - self.first_seen_ns) * 1e-9 >= cfg.static_after_s)
            & (self.max_disp <= cfg.static_max_displacement_m)
        )
        if static.any():
            centre = self.meas_sum[static] / self.meas_n[static, None]
            self.static_xyr = np.vstack([self.static_xyr, np.column_stack([centre, self.max_radius[static]])])
            self.static_seen_ns = np.r_[self.static_seen_ns, self.last_seen_ns[static]]
        lost = dead & self.confirmed & (self.max_disp <= cfg.static_max_displacement_m)
        if lost.any():
            self.still_anchor = np.vstack([self.still_anchor, self.anchor[lost]])
            self.still_since_ns = np.r_[self.still_since_ns, self.first_seen_ns[lost]]
            self.still_seen_ns = np.r_[self.still_seen_ns, self.last_seen_ns[lost]]
        self._keep(~(dead | static))
        new = np.flatnonzero(~assigned_d)
        if len(new):
            m = len(new)
            x0 = np.zeros((m, 4))
            x0[:, :2] = z[new]
            p0 = np.zeros((m, 4, 4))
            p0[:, 0, 0] = p0[:, 1, 1] = cfg.meas_std_m**2
            p0[:, 2, 2] = p0[:, 3, 3] = cfg.init_speed_std_mps**2
            self.x = np.vstack([self.x, x0])
            self.P = np.concatenate([self.P, p0])
            self.ids = np.r_[self.ids, np.arange(self._next_id, self._next_id + m)]
            self._next_id += m
            self.hits = np.r_[self.hits, np.ones(m, np.int64)]
            self.misses = np.r_[self.misses, np.zeros(m, np.int64)]
            self.last_seen_ns = np.r_[self.last_seen_ns, np.full(m, now, np.int64)]
            self.confirmed = np.r_[self.confirmed, np.full(m, cfg.confirm_hits <= 1)]
            self.radius = np.r_[self.radius, radii[new]]
            anchor, since = self._still_time(z[new], now)
            self.anchor = np.vstack([self.anchor, anchor])
            self.max_disp = np.r_[self.max_disp, np.hypot(*(z[new] - anchor).T)]
            self.first_seen_ns = np.r_[self.first_seen_ns, since]
            self.meas_sum = np.vstack([self.meas_sum, z[new]])
            self.meas_n = np.r_[self.meas_n, np.ones(m, np.int64)]
            self.max_radius = np.r_[self.max_radius, radii[new]]
        return self.humans()

    def _still_time(self, z: np.ndarray, now: int) -> tuple[np.ndarray, np.ndarray]:
        """Anchor (M, 2) and still-since stamps (M,) of new tracks at ``z`` (M, 2): a still candidate within
        ``static_max_displacement_m`` hands over its anchor and time (and is used up); else ``z`` and now."""
        cfg = self.config
        anchor, since = z.copy(), np.full(len(z), now, np.int64)
        fresh = (now - self.still_seen_ns) * 1e-9 <= cfg.static_forget_s
        self.still_anchor, self.still_since_ns = self.still_anchor[fresh], self.still_since_ns[fresh]
        self.still_seen_ns = self.still_seen_ns[fresh]
        if len(self.still_anchor) == 0:
            return anchor, since
        used = np.zeros(len(self.still_anchor), bool)
        for i in range(len(z)):
            d = np.hypot(*(self.still_anchor - z[i]).T)
            d[used] = np.inf
            j = int(np.argmin(d))
            if d[j] <= cfg.static_max_displacement_m:
                anchor[i], since[i], used[j] = self.still_anchor[j], self.still_since_ns[j], True
        keep = ~used
        self.still_anchor, self.still_since_ns = self.still_anchor[keep], self.still_since_ns[keep]
        self.still_seen_ns = self.still_seen_ns[keep]
        return anchor, since

    def _drop_static(self, z: np.ndarray, radii: np.ndarray, now: int) -> tuple[np.ndarray, np.ndarray]:
        """Forget stale remembered discs; drop (and count as a sighting) the detections inside the others."""
        cfg = self.config
        if len(self.static_xyr) == 0:
            return z, radii
        keep = (now - self.static_seen_ns) * 1e-9 <= cfg.static_forget_s
        self.static_xyr, self.static_seen_ns = self.static_xyr[keep], self.static_seen_ns[keep]
        if len(self.static_xyr) == 0 or len(z) == 0:
            return z, radii
        d = np.hypot(z[:, None, 0] - self.static_xyr[None, :, 0], z[:, None, 1] - self.static_xyr[None, :, 1])
        inside = d <= self.static_xyr[None, :, 2] + cfg.static_margin_m  # (D, S)
        self.static_seen_ns[inside.any(axis=0)] = now
        hit = inside.any(axis=1)
        return z[~hit], radii[~hit]

    def humans(self) -> list[TrackedHuman]:
        """Confirmed tracks as :class:`TrackedHuman` (sorted by id)."""
        out = []
        for i in np.flatnonzero(self.confirmed):
            out.append(
                TrackedHuman(
                    id=int(self.ids[i]),
                    position_xy=self.x[i, :2].copy(),
                    velocity_xy=self.x[i, 2:].copy(),
                    radius_m=float(self.radius[i]),
                )
            )
        return sorted(out, key=lambda h: h.id)
