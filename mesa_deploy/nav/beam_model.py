"""Beam scoring of the particle cloud: the sensor step of :class:`.amcl.ParticleFilter`.

Two pure parts of AMCL's sensor update (Nav2 ``pf_update_sensor`` with the likelihood-field model,
Thrun et al., *Probabilistic Robotics*, Tables 6.3 and 8.3):

* :func:`score_cloud` — the likelihood-field score (:meth:`.laser_model.LikelihoodField.score`) of every
  particle; in the mixture phase of global localisation the refined pose of each hypothesis is scored in
  the same call, so beam skipping keeps the same beams for the particles and the hypotheses (a beam is
  dropped only when no hypothesis explains it).
* :func:`recovery_average` and :func:`track_averages` — augmented MCL's recovery statistic: the mean
  likelihood ``w_avg = Σ_i w_prior,i · p_i`` (prior weights summing to 1) and its slow / fast exponential
  averages ``w_slow += α_slow (w_avg − w_slow)``, ``w_fast += α_fast (w_avg − w_fast)`` (Table 8.3; Nav2
  ``recovery_alpha_slow`` / ``recovery_alpha_fast``). With the ``product`` laser model ``p`` is the product
  over the beams used, so ``w_avg`` is taken to the power ``1/B`` (B beams, the per-beam geometric mean,
  the scale of AMCL's per-beam score) and the ``beam_exponent`` tempering is undone first: the statistic
  compares scans, not temperings. ``all_beams`` takes ``w_avg`` over every selected beam instead of the
  beams kept by beam skipping.

Computed in log space (log-sum-exp) so products of hundreds of beams stay in range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .laser_model import BeamScore, LaserModelConfig, LikelihoodField
from .scan import ScanData

__all__ = ["CloudScore", "recovery_average", "score_cloud", "track_averages"]


@dataclass(frozen=True)
class CloudScore:
    """Scores of one scan for a particle cloud.

    Attributes:
        particles: per-particle :class:`.laser_model.BeamScore`.
        hyp_loglik: (L,) log-likelihood of each mixture label's refined pose (L = largest particle label
            + 1; ``-inf`` for a label without a refined pose); None outside the mixture phase.
        hyp_pose: (L, 3) refined pose of each label (zeros where none); None outside the mixture phase.
    """

    particles: BeamScore
    hyp_loglik: np.ndarray | None = None
    hyp_pose: np.ndarray | None = None


def score_cloud(
    field: LikelihoodField,
    particles: np.ndarray,
    scan: ScanData,
    sensor_offset: np.ndarray,
    allow_skip: bool,
    labels: np.ndarray | None = None,
    hyp_pose: np.ndarray | None = None,
    hyp_label: np.ndarray | None = None,
) -> CloudScore:
    """Score ``scan`` for (N, 3) map-frame ``particles``.

    Args:
        field: the laser model on the map.
        particles: (N, 3) poses x, y [m], yaw [rad].
        scan: the sweep.
        sensor_offset: (3,) ``base_scan`` pose in the robot frame.
        allow_skip: False disables beam skipping (the filter does so while it recovers).
        labels: mixture phase: (N,) int hypothesis label per particle (None: plain tracking).
        hyp_pose: mixture phase: (K, 3) refined hypothesis poses, scored with the particles.
        hyp_label: mixture phase: (K,) label of each refined pose.
    Returns:
        :class:`CloudScore`; in the mixture phase the particles' and hypotheses' scores share the kept beams.
    """
    if labels is None:
        return CloudScore(field.score(particles, scan, sensor_offset, allow_skip))
    n = len(particles)
    full = field.score(
        np.vstack([particles, hyp_pose]),
        scan,
        sensor_offset,
        allow_skip,
        np.concatenate([labels, hyp_label]),
    )
    sc = BeamScore(full.loglik[:n], full.n_used, full.loglik_all[:n], full.n_all)
    hyp_ll = np.full(int(labels.max()) + 1, -np.inf)
    hyp_ll[hyp_label] = full.loglik[n:]
    hyp_all = np.zeros((len(hyp_ll), 3))
    hyp_all[hyp_label] = hyp_pose
    return CloudScore(sc, hyp_ll, hyp_all)


def recovery_average(
    logprior: np.ndarray, score: BeamScore, laser: LaserModelConfig, all_beams: bool = False
) -> float:
    """Augmented MCL's ``w_avg`` (see module doc) of one scan.

    Args:
        logprior: (N,) log prior weights (their exponentials sum to 1).
        score: the particles' scores of the scan (:func:`score_cloud`).
        laser: the laser model's parameters (``combine``, ``beam_exponent``).
        all_beams: over every selected beam (``score.loglik_all``) instead of the kept ones.
    Returns:
        ``Σ w_prior · p``; with ``combine="product"`` its ``1/B``-th power (B beams; not when B = 0).
    """
    kept = (
        score.loglik / laser.beam_exponent
        if laser.combine == "product" and laser.beam_exponent > 0
        else score.loglik
    )
    raw = logprior + (score.loglik_all if all_beams else kept)
    n_beams = score.n_all if all_beams else score.n_used
    m = raw.max()
    log_avg = m + math.log(np.exp(raw - m).sum())  # log Σ w_prior · p  (w_prior sums to 1)
    if laser.combine == "product" and n_beams > 0:
        log_avg /= n_beams  # per-beam geometric mean: keeps w_fast/w_slow on a per-beam scale
    return math.exp(log_avg)


def track_averages(
    w_slow: float, w_fast: float, w_avg: float, alpha_slow: float, alpha_fast: float
) -> tuple[float, float]:
    """The next ``(w_slow, w_fast)`` after a scan of mean likelihood ``w_avg``; the first scan
    (``w_slow == 0``) starts both at ``w_avg``."""
    if w_slow == 0.0:
        return w_avg, w_avg
    return w_slow + alpha_slow * (w_avg - w_slow), w_fast + alpha_fast * (w_avg - w_fast)
