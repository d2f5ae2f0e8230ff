"""Mixture phase of global localisation: per-hypothesis bookkeeping for :class:`.amcl.ParticleFilter`.

After a scan-matched seeding (:func:`.global_loc.scan_hypotheses`) every particle carries the label
of its hypothesis. Within a hypothesis the weights follow MCL; between hypotheses the masses follow
the profile likelihood and the see-through evidence; resampling is per hypothesis with a floor —
the "maintaining multimodality" idea of Vermaak, Doucet & Pérez 2003's mixture particle filter
(per-component resampling with component weights), own implementation. A re-seeding while tracking
(:mod:`.loc_recovery`: lost, no local candidate) keeps the odometry track as one more hypothesis with a
prior log-mass bonus ``RecoveryConfig.track_prior_nats``.
:class:`MixturePhase` is a mixin: it uses the filter's ``config``, ``field``, ``grid``, ``rng``,
``particles``, ``weights`` and the private state ``ParticleFilter.__init__`` sets up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..se2 import wrap
from .global_loc import GlobalLocConfig, candidate_poses, scan_hypotheses, see_through
from .resampling import low_variance_resample
from .scan import ScanData, scan_to_points
from .scan_match import refine_poses


@dataclass
class Mixture:
    """State of the mixture phase after a scan-matched seeding (mutable; owned by the filter).

    Attributes:
        labels: (N,) hypothesis index of each particle (inherited through resampling).
        n_updates: filter updates since the seeding.
    """

    labels: np.ndarray
    n_updates: int = 0


def group_logsumexp(values: np.ndarray, labels: np.ndarray, n_groups: int) -> np.ndarray:
    """(G,) ``log Σ_{i: labels_i = g} exp(values_i)`` (``-inf`` for an empty group or all ``-inf``)."""
    mx = np.full(n_groups, -np.inf)
    np.maximum.at(mx, labels, values)
    safe = np.where(np.isfinite(mx), mx, 0.0)
    with np.errstate(divide="ignore"):
        return safe + np.log(np.bincount(labels, weights=np.exp(values - safe[labels]), minlength=n_groups))


def mixture_allocation(
    weights: np.ndarray, labels: np.ndarray, config: GlobalLocConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Particle counts per hypothesis for the mixture-phase resampling.

    The mass of hypothesis h is ``m_h = Σ_{i∈h} w_i`` (the floor below is on particle *counts*,
    never on the masses, so a weak hypothesis stays weak in the estimate). Hypotheses with ``log m_h < log max m − kill_nats`` are
    dropped; each survivor gets ``min_particles_per_hypothesis + round(mixture_budget · m_h / Σ m)``
    particles, so a minority hypothesis keeps enough particles to be tracked until the evidence
    decides — the "maintaining multimodality" idea of Vermaak, Doucet & Pérez 2003's mixture
    particle filter (per-component resampling with component weights), own implementation.

    Args:
        weights: (N,) normalised particle weights.
        labels: (N,) int hypothesis index of each particle (0 … H-1).
        config: parameters.
    Returns:
        (H,) masses (normalised over all hypotheses) and (H,) int64 counts (0 for a dropped one).
    """
    n_h = int(labels.max()) + 1 if len(labels) else 0
    mass = np.bincount(labels, weights=weights, minlength=n_h)
    mass = mass / mass.sum()
    with np.errstate(divide="ignore"):
        logm = np.log(mass)
    alive = logm >= logm.max() - config.kill_nats
    share = np.where(alive, mass, 0.0)
    counts = np.where(
        alive,
        config.min_particles_per_hypothesis
        + np.round(config.mixture_budget * share / share.sum()).astype(np.int64),
        0,
    )
    return mass, counts.astype(np.int64)


class MixturePhase:
    """Mixin of :class:`.amcl.ParticleFilter`: seeding, mixture weights and resampling."""

    def _seed_from_scan(self, scan: ScanData, extra: np.ndarray | None = None) -> None:
        """Replace the cloud by Gaussian clouds around scan-matched hypotheses (and the (3,) pose
        ``extra`` if given) and enter the mixture phase; keeps the cloud when there is no hypothesis."""
        g = self.config.global_loc
        if self._candidates is None:
            self._candidates = candidate_poses(self.grid, self.field.distance_m, g)
        h = scan_hypotheses(
            self.field,
            scan,
            np.asarray(self.config.sensor_offset_xy_yaw),
            g,
            self._candidates,
            self.coarse_table,
        )
        self.hypotheses = h
        poses = (
            h.poses_xy_yaw if extra is None else np.vstack([h.poses_xy_yaw, np.asarray(extra).reshape(1, 3)])
        )
        if len(poses) == 0:
            return
        k = g.particles_per_hypothesis
        around = np.repeat(poses, k, axis=0)
        around += self.rng.standard_normal(around.shape) * [g.spread_xy_m, g.spread_xy_m, g.spread_yaw_rad]
        around[:, 2] = wrap(around[:, 2])
        labels = np.repeat(np.arange(len(poses)), k)
        logw = np.zeros(len(around))
        self._track_label = None
        if extra is not None:  # the odometry track: a prior bonus, so a look-alike must be clearly better
            self._track_label = len(poses) - 1
            logw[labels == self._track_label] = self.config.recovery.track_prior_nats
        w = np.exp(logw - logw.max())
        self.particles = around
        self.weights = w / w.sum()
        self._mixture = Mixture(labels=labels)
        self._anneal = 1.0  # the hypotheses are already matched: no annealing
        self._global_phase = False

    def _refined_hypotheses(self, scan: ScanData) -> tuple[np.ndarray, np.ndarray]:
        """(L, 3) live hypotheses' mean poses polished by scan matching (:func:`.scan_match.refine_poses`)
        and their (L,) labels."""
        poses, mass = self.hypothesis_poses()
        live = np.flatnonzero(mass > 0)
        pts = scan_to_points(scan, np.zeros(3), np.asarray(self.config.sensor_offset_xy_yaw)).points_xy
        if len(pts) == 0:
            return poses[live], live
        return refine_poses(self._dfield, pts, poses[live], self.config.global_loc.match).poses_xy_yaw, live

    def _mixture_weights(
        self, logprior: np.ndarray, logw: np.ndarray, hyp_ll: np.ndarray, hyp_pose: np.ndarray, scan: ScanData
    ) -> np.ndarray:
        """(N,) log weights in the mixture phase. Within a hypothesis: the full likelihood, as in
        MCL. Between hypotheses: the mass moves by ``mass_tempering`` × the *profile* likelihood
        ``hyp_ll`` (the scan's log-likelihood at the hypothesis' scan-matched mean pose, relative to
        the best) plus ``see_through_loglik`` per beam through a wall there. Why not the integrated
        evidence ``log Σ_{i∈h} w̃_i p_i``: with a sharp 60-beam likelihood that sum is set by the
        few best particles and is noisy — two identical look-alike rooms drifted 10–20 nats apart
        in 4–8 updates (tests/nav/test_global_loc.py) — while the profile likelihood of identical
        places is identical."""
        g = self.config.global_loc
        lab = self._mixture.labels
        n_h = int(lab.max()) + 1
        mass_before = group_logsumexp(logprior, lab, n_h)
        after = group_logsumexp(logw, lab, n_h)
        rel = np.where(np.isfinite(hyp_ll), hyp_ll - hyp_ll[np.isfinite(hyp_ll)].max(), -np.inf)
        mass = mass_before + g.mass_tempering * rel + self._see_through_loglik(scan, hyp_pose)
        return logw - after[lab] + mass[lab]

    def hypothesis_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Mixture phase: (H, 3) weighted mean pose and (H,) mass of every hypothesis label (mass 0:
        dropped). Raises ConfigError outside the mixture phase."""
        if self._mixture is None:
            raise ConfigError("ParticleFilter.hypothesis_poses: not in the mixture phase")
        lab = self._mixture.labels
        n_h = int(lab.max()) + 1
        mass = np.bincount(lab, weights=self.weights, minlength=n_h)
        m = np.maximum(mass, 1e-300)
        xy = np.column_stack(
            [np.bincount(lab, weights=self.weights * self.particles[:, k], minlength=n_h) / m for k in (0, 1)]
        )
        yaw = np.arctan2(
            np.bincount(lab, weights=self.weights * np.sin(self.particles[:, 2]), minlength=n_h),
            np.bincount(lab, weights=self.weights * np.cos(self.particles[:, 2]), minlength=n_h),
        )
        return np.column_stack([xy, yaw]), mass

    def _see_through_loglik(self, scan: ScanData, hyp_pose: np.ndarray) -> np.ndarray:
        """(H,) ``see_through_loglik`` × beams through walls at each live hypothesis' (H, 3)
        scan-matched pose (0 for dropped hypotheses, whose ``hyp_ll`` is ``-inf``)."""
        g = self.config.global_loc
        lab = self._mixture.labels
        live = np.flatnonzero(np.bincount(lab, minlength=len(hyp_pose)) > 0)
        out = np.zeros(len(hyp_pose))
        through, _ = see_through(
            self.field, hyp_pose[live], scan, np.asarray(self.config.sensor_offset_xy_yaw), g
        )
        out[live] = g.see_through_loglik * through
        return out

    def _resample_mixture(self, mix: Mixture) -> None:
        """Per-hypothesis low-variance resampling with :func:`.mixture.mixture_allocation` counts."""
        g = self.config.global_loc
        mass, counts = mixture_allocation(self.weights, mix.labels, g)
        mix.n_updates += 1
        if mix.n_updates >= g.max_mixture_updates:
            counts = np.where(np.arange(len(counts)) == self.mixture_choice(mass), counts, 0)
        parts, labels, weights = [], [], []
        for h in np.flatnonzero(counts):
            idx = np.flatnonzero(mix.labels == h)
            pick = idx[low_variance_resample(self.weights[idx], int(counts[h]), self.rng)]
            parts.append(self.particles[pick])
            labels.append(np.full(len(pick), h))
            weights.append(np.full(len(pick), mass[h] / len(pick)))
        self.particles = np.vstack(parts)
        w = np.concatenate(weights)
        self.weights = w / w.sum()
        mix.labels = np.concatenate(labels)
        if np.count_nonzero(counts) == 1:
            self._mixture = None  # one hypothesis left: ordinary AMCL from the next update on
            self.weights = np.full(len(self.particles), 1.0 / len(self.particles))
