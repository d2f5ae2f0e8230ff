"""Episode metrics of the benchmark (definitions and references: ``docs/metrics.md``).

Two levels, both pure functions:

* :func:`episode_metrics` turns a :class:`~mesa_deploy.crowd.rollout.Trajectory` of B episodes into one
  value per episode and metric (a dict of ``(B,)`` arrays, see :data:`EPISODE_COLUMNS`);
* :func:`summarize` aggregates those columns of one method into the table numbers (SR, CR, TO, NT, PL,
  AR, ...), exactly as the paper and CrowdNav aggregate them (rates over all episodes, NT/PL over
  successes, the discomfort frequency pooled over all steps).

Every per-episode metric only looks at the steps the episode was running (``Trajectory.alive``), so an
episode's numbers do not depend on the other episodes of its batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..crowd.rollout import Trajectory
from ..crowd.world import COLLISION, OUTCOME_NAMES, SUCCESS, TIMEOUT
from ..se2 import wrap


@dataclass(frozen=True)
class MetricConfig:
    """Thresholds of the safety metrics."""

    discomfort_dist_m: float = 0.2  # "in danger" below this surface gap (CrowdNav's discomfort_dist) [m]
    moving_speed_mps: float = 1e-6  # below this speed a step counts as standing (path irregularity) [m/s]

    def __post_init__(self) -> None:
        if self.discomfort_dist_m < 0:
            raise ValueError(f"metrics.discomfort_dist_m must be >= 0, got {self.discomfort_dist_m!r}")


# name -> (unit, one-line meaning); the order is the column order of episodes.csv
EPISODE_COLUMNS: dict[str, tuple[str, str]] = {
    "seed": ("-", "scenario seed of the episode"),
    "outcome": ("-", "success / collision / timeout"),
    "success": ("0/1", "reached the goal without collision"),
    "collision": ("0/1", "touched a human or a wall"),
    "timeout": ("0/1", "time limit reached"),
    "steps": ("-", "decision steps the episode ran"),
    "time_s": ("s", "episode duration"),
    "path_length_m": ("m", "length of the robot's path"),
    "discounted_return": ("-", "Σ_t γ̄^t r_t, γ̄ = γ^(Δt·v_pref) (paper eq. 3)"),
    "min_gap_m": ("m", "smallest surface gap to any human over the episode (< 0: collision)"),
    "discomfort_steps": ("-", "steps whose closest approach was below discomfort_dist_m"),
    "discomfort_freq": ("-", "discomfort_steps / steps"),
    "wz_steps": ("-", "steps ending inside a human's warning zone (k_wz ≤ 0)"),
    "wz_freq": ("-", "wz_steps / steps"),
    "path_irregularity_radpm": ("rad/m", "rotation beyond the needed one, per metre travelled"),
    "jerk_mps3": ("m/s³", "mean norm of the robot's jerk"),
    "deviation_m": ("m", "mean distance of the robot's positions to the straight start-goal segment"),
    "max_deviation_m": ("m", "largest distance to the straight start-goal segment"),
}


def seq_sum(x: np.ndarray) -> np.ndarray:
    """Sum over axis 0 in plain sequential order (``cumsum``), so trailing zero rows of a padded batch never
    change the result; ``np.sum``'s pairwise blocking would make it depend on the batch's longest episode."""
    x = np.asarray(x)
    return np.cumsum(x, axis=0)[-1] if x.shape[0] else np.zeros(x.shape[1:], dtype=x.dtype)


def distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance of points ``p`` (..., 2) to the segments ``a → b`` (..., 2) (broadcast) [m]."""
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=-1), 1e-18)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.hypot(p[..., 0] - closest[..., 0], p[..., 1] - closest[..., 1])


def path_irregularity(
    theta: np.ndarray, pos: np.ndarray, goal: np.ndarray, running: np.ndarray, path_length: np.ndarray
) -> np.ndarray:
    """Unnecessary turning per metre (after Guzzi et al. 2013), one value per episode [rad/m].

    ``(Σ_t |wrap(θ_t − θ_{t−1})| − |wrap(ψ_goal − θ_0)|)⁺ / path_length`` with θ the robot's heading
    (holonomic: direction of motion, kept while standing) and ψ_goal the start-to-goal bearing: the
    rotation the robot made beyond the one it needed to face its goal. NaN when the robot never moved.

    Shapes: theta (T+1, B) [rad], pos (T+1, B, 2), goal (B, 2), running (T, B) bool, path_length (B,).
    """
    turn = np.abs(wrap(np.diff(theta, axis=0))) * running
    d = goal - pos[0]
    needed = np.abs(wrap(np.arctan2(d[:, 1], d[:, 0]) - theta[0]))
    excess = np.maximum(seq_sum(turn) - needed, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(path_length > 0, excess / np.where(path_length > 0, path_length, 1.0), np.nan)


def mean_jerk(vel: np.ndarray, steps: np.ndarray, dt_s: float) -> np.ndarray:
    """Mean jerk norm per episode [m/s³] from the velocities after each step (finite differences).

    ``a_k = (v_k − v_{k−1})/Δt`` for k = 1..n (v_0 = the velocity at reset, 0), ``j_k = (a_k − a_{k−1})/Δt``
    for k = 2..n, averaged over those n − 1 values; NaN when the episode has fewer than 2 steps.
    Shapes: vel (T+1, B, 2), steps (B,) = n.
    """
    T1 = vel.shape[0]
    acc = np.diff(vel, axis=0) / dt_s  # (T, B, 2): a_1..a_T
    jerk = np.diff(acc, axis=0) / dt_s  # (T-1, B, 2): j_2..j_T
    norm = np.hypot(jerk[..., 0], jerk[..., 1])
    k = np.arange(2, T1)[:, None]  # index of j_k
    valid = k <= steps[None, :]
    count = valid.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, seq_sum(norm * valid) / np.maximum(count, 1), np.nan)


def episode_metrics(tr: Trajectory, cfg: MetricConfig | None = None) -> dict[str, np.ndarray]:
    """Per-episode metrics of a batch of finished episodes (columns of :data:`EPISODE_COLUMNS`).

    Args:
        tr: trajectory of B episodes from :func:`~mesa_deploy.crowd.rollout.rollout` (all finished).
        cfg: metric thresholds.

    Returns:
        ``{column: (B,) array}``; ``outcome`` holds names, the rest numbers (NaN where undefined, e.g. the
        minimum gap of an episode without humans).

    Raises:
        ValueError: an episode in ``tr`` has not finished.
    """
    cfg = cfg or MetricConfig()
    outcome = np.asarray(tr.outcome)
    if np.any(~np.isin(outcome, (SUCCESS, COLLISION, TIMEOUT))):
        bad = np.asarray(tr.seeds)[~np.isin(outcome, (SUCCESS, COLLISION, TIMEOUT))]
        raise ValueError(f"episode metrics need finished episodes; seeds {bad.tolist()} are still running")
    running = tr.alive.astype(bool)  # (T, B)
    steps = running.sum(axis=0)
    path_length = seq_sum(tr.path_increment * running)
    gap = np.where(running, tr.min_gap, np.inf)
    min_gap = gap.min(axis=0) if gap.shape[0] else np.full(outcome.shape, np.inf)
    discomfort = ((gap < cfg.discomfort_dist_m) & running).sum(axis=0)
    wz = ((np.where(running, tr.min_wz_gap, np.inf) <= 0.0) & running).sum(axis=0)
    # positions p_0..p_n of each episode; rows after the end repeat the final state (Trajectory contract)
    pos_valid = np.concatenate([np.ones((1, running.shape[1]), bool), running], axis=0)  # (T+1, B)
    dev = distance_to_segment(tr.robot_pos, tr.robot_start[None], tr.robot_goal[None])
    disc = tr.step_discount ** np.arange(running.shape[0])  # γ̄^t
    with np.errstate(invalid="ignore", divide="ignore"):
        steps_f = np.maximum(steps, 1).astype(float)
        return {
            "seed": np.asarray(tr.seeds, dtype=np.int64),
            "outcome": np.array([OUTCOME_NAMES[int(o)] for o in outcome], dtype=object),
            "success": (outcome == SUCCESS).astype(np.int64),
            "collision": (outcome == COLLISION).astype(np.int64),
            "timeout": (outcome == TIMEOUT).astype(np.int64),
            "steps": steps.astype(np.int64),
            "time_s": np.asarray(tr.time_s, dtype=float),
            "path_length_m": path_length,
            "discounted_return": seq_sum(disc[:, None] * tr.reward * running),
            "min_gap_m": np.where(np.isfinite(min_gap), min_gap, np.nan),
            "discomfort_steps": discomfort.astype(np.int64),
            "discomfort_freq": np.where(steps > 0, discomfort / steps_f, np.nan),
            "wz_steps": wz.astype(np.int64),
            "wz_freq": np.where(steps > 0, wz / steps_f, np.nan),
            "path_irregularity_radpm": path_irregularity(
                tr.robot_theta, tr.robot_pos, tr.robot_goal, running, path_length
            ),
            "jerk_mps3": mean_jerk(tr.robot_vel, steps, tr.dt_s),
            "deviation_m": seq_sum(dev * pos_valid) / pos_valid.sum(axis=0),
            "max_deviation_m": np.where(pos_valid, dev, -np.inf).max(axis=0),
        }


# summary name -> (label in tables, unit, over which episodes)
SUMMARY_FIELDS: dict[str, tuple[str, str, str]] = {
    "episodes": ("episodes", "-", "all"),
    "sr": ("SR", "-", "all"),
    "cr": ("CR", "-", "all"),
    "to": ("TO", "-", "all"),
    "nt_s": ("NT", "s", "successes"),
    "pl_m": ("PL", "m", "successes"),
    "ar": ("AR", "-", "all"),
    "min_gap_m": ("min gap", "m", "all"),
    "discomfort_freq": ("discomfort", "-", "all steps (pooled)"),
    "wz_rate": ("WZ intrusion", "-", "all steps (pooled)"),
    "path_irregularity_radpm": ("irregularity", "rad/m", "successes"),
    "jerk_mps3": ("jerk", "m/s³", "successes"),
    "deviation_m": ("deviation", "m", "successes"),
}


def _mean(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def summarize(cols: dict[str, np.ndarray]) -> dict[str, float]:
    """Table numbers of one method from its per-episode columns (see :data:`SUMMARY_FIELDS`).

    SR/CR/TO are fractions of all episodes; NT and PL are means over successful episodes (paper §IV-B);
    AR is the mean discounted return over all episodes; the discomfort frequency and warning-zone rate are
    pooled over every step of every episode (CrowdNav's "frequency of being in danger"); the path-quality
    metrics (irregularity, jerk, deviation) are means over successes, so a collision's truncated path does
    not count. NaN where no episode qualifies.
    """
    n = len(cols["seed"])
    succ = np.asarray(cols["success"], dtype=bool)
    total_steps = float(np.sum(cols["steps"]))
    pooled = (lambda k: float(np.sum(cols[k]) / total_steps)) if total_steps > 0 else (lambda k: float("nan"))
    rate = (lambda k: float(np.mean(cols[k]))) if n else (lambda k: float("nan"))
    return {
        "episodes": float(n),
        "sr": rate("success"),
        "cr": rate("collision"),
        "to": rate("timeout"),
        "nt_s": _mean(np.asarray(cols["time_s"])[succ]),
        "pl_m": _mean(np.asarray(cols["path_length_m"])[succ]),
        "ar": _mean(cols["discounted_return"]),
        "min_gap_m": _mean(cols["min_gap_m"]),
        "discomfort_freq": pooled("discomfort_steps"),
        "wz_rate": pooled("wz_steps"),
        "path_irregularity_radpm": _mean(np.asarray(cols["path_irregularity_radpm"])[succ]),
        "jerk_mps3": _mean(np.asarray(cols["jerk_mps3"])[succ]),
        "deviation_m": _mean(np.asarray(cols["deviation_m"])[succ]),
    }


def outcome_lists(cols: dict[str, np.ndarray]) -> dict[str, list[int]]:
    """Seeds per failure outcome: ``{"collision": [...], "timeout": [...]}`` (sorted)."""
    seeds = np.asarray(cols["seed"])
    return {
        "collision": sorted(int(s) for s in seeds[np.asarray(cols["collision"], dtype=bool)]),
        "timeout": sorted(int(s) for s in seeds[np.asarray(cols["timeout"], dtype=bool)]),
    }
