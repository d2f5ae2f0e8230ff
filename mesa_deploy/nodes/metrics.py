"""Episode metrics of a deployment run, measured against the sim's ground truth (pure: arrays in, numbers out).

Fed by the supervisor from the topics (all stamps in ns; the pipeline stamps every output with the
scan it came from, so estimates and truth are compared at equal stamps):

* ``ground_truth/pose`` → path length (sum of position increments), robot position per stamp;
* ``amcl_pose`` → localisation error: Euclidean position error and absolute yaw error against the
  truth at the same stamp (mean, max);
* ``ground_truth/humans`` + ``humans`` → detection precision / recall at equal stamps: truth humans
  and tracks within ``eval_range_m`` of the robot are matched one-to-one (Hungarian, cost = distance)
  when closer than ``match_distance_m``; TP = matches, FP = unmatched tracks, FN = unmatched truth;
* ``ground_truth/humans`` + truth pose → warning-zone intrusions (the dynamic warning zone of
  :mod:`mesa_deploy.crowd.warning_zone`, paper §III-A): steps in which the robot disc overlaps any
  zone, and intrusion *events* (entries into a zone), plus the minimum robot–human surface gap;
* the sim's ``sim/episode`` status (outcome, time, physical contacts): success and collisions.

``success`` means the goal was reached within the time limit *without* a physical contact with a
human (the crowd world's definition, where a collision ends the episode).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..crowd.warning_zone import WarningZoneConfig, warning_zone_gap


@dataclass(frozen=True)
class MetricsConfig:
    robot_radius_m: float = 0.105  # TurtleBot3 burger footprint circle [m]
    eval_range_m: float = 4.0  # detection is scored for humans (and tracks) this close to the robot [m]
    match_distance_m: float = 0.5  # a track within this of a truth human detects it [m]
    warning_zone: WarningZoneConfig = field(default_factory=WarningZoneConfig)


@dataclass
class EpisodeResult:
    episode: int
    seed: int
    outcome: str  # success | timeout | collision (goal reached after a contact) | aborted
    reached_goal: bool
    time_s: float
    collisions: int  # distinct humans touched
    wall_contact_steps: int
    path_length_m: float
    loc_error_mean_m: float
    loc_error_max_m: float
    yaw_error_mean_rad: float
    det_tp: int
    det_fp: int
    det_fn: int
    wz_intrusion_steps: int
    wz_intrusion_events: int
    steps: int
    min_gap_m: float

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    @property
    def precision(self) -> float:
        n = self.det_tp + self.det_fp
        return self.det_tp / n if n else math.nan

    @property
    def recall(self) -> float:
        n = self.det_tp + self.det_fn
        return self.det_tp / n if n else math.nan


class EpisodeMeter:
    """Stores an episode's truth and estimates by stamp and scores them in :meth:`finish` (see module doc).

    Messages may arrive in any order and from any thread's interleaving (the launcher receives the sim's
    truth and the pipeline's estimates over different links): nothing is scored on arrival, so an
    estimate that overtakes its truth still counts, and the same messages always give the same result
    (tested with shuffled feeds). ``finish(..., window=(first_ns, last_ns))`` scores only the stamps in
    that closed range; :meth:`discard_through` frees what an episode no longer needs.
    """

    def __init__(self, config: MetricsConfig | None = None) -> None:
        self.config = config or MetricsConfig()
        self._pose: dict[int, np.ndarray] = {}  # stamp -> truth (x, y, yaw)
        self._humans: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # stamp -> truth (pos, vel, r)
        self._estimate: dict[int, np.ndarray] = {}  # stamp -> amcl (x, y, yaw)
        self._tracks: dict[int, np.ndarray] = {}  # stamp -> tracked positions (T, 2)

    def truth_pose(self, stamp_ns: int, xy_yaw: np.ndarray) -> None:
        self._pose[int(stamp_ns)] = np.asarray(xy_yaw, dtype=np.float64).reshape(3).copy()

    def truth_humans(self, stamp_ns: int, pos: np.ndarray, vel: np.ndarray, radius: np.ndarray) -> None:
        self._humans[int(stamp_ns)] = (
            np.asarray(pos, dtype=np.float64).reshape(-1, 2).copy(),
            np.asarray(vel, dtype=np.float64).reshape(-1, 2).copy(),
            np.asarray(radius, dtype=np.float64).reshape(-1).copy(),
        )

    def estimate_pose(self, stamp_ns: int, xy_yaw: np.ndarray) -> None:
        self._estimate[int(stamp_ns)] = np.asarray(xy_yaw, dtype=np.float64).reshape(3).copy()

    def tracked_humans(self, stamp_ns: int, pos: np.ndarray) -> None:
        self._tracks[int(stamp_ns)] = np.asarray(pos, np.float64).reshape(-1, 2).copy()

    def has_estimates(self, stamp_ns: int) -> bool:
        """True once both the pose estimate and the tracks stamped ``stamp_ns`` (or later) have arrived."""
        return any(s >= stamp_ns for s in self._estimate) and any(s >= stamp_ns for s in self._tracks)

    def discard_through(self, stamp_ns: int) -> None:
        """Forget every sample stamped at or before ``stamp_ns``."""
        for d in (self._pose, self._humans, self._estimate, self._tracks):
            for s in [s for s in d if s <= stamp_ns]:
                del d[s]

    def finish(self, episode: int, seed: int, sim_outcome: str, time_s: float, collisions: int,
               wall_contact_steps: int, window: tuple[int, int] | None = None) -> EpisodeResult:  # fmt: skip
        cfg = self.config
        lo, hi = window if window is not None else (-math.inf, math.inf)
        stamps = sorted(s for s in self._pose if lo <= s <= hi)
        poses = [self._pose[s] for s in stamps]
        path = float(sum(np.hypot(*(b[:2] - a[:2])) for a, b in itertools.pairwise(poses)))
        loc_err, yaw_err = [], []
        tp = fp = fn = wz_steps = wz_events = steps = 0
        in_zone, min_gap = False, math.inf
        for s, robot in zip(stamps, poses):
            est = self._estimate.get(s)
            if est is not None:
                loc_err.append(float(np.hypot(*(est[:2] - robot[:2]))))
                yaw_err.append(abs(math.remainder(float(est[2] - robot[2]), 2 * math.pi)))
            truth = self._humans.get(s)
            if truth is None:
                continue
            pos, vel, rad = truth
            steps += 1
            inside = False
            if len(pos):
                gap = warning_zone_gap(robot[:2], cfg.robot_radius_m, pos, vel, rad, cfg.warning_zone)
                inside = bool((gap <= 0).any())
                surface = np.hypot(*(pos - robot[:2]).T) - rad - cfg.robot_radius_m
                min_gap = min(min_gap, float(surface.min()))
            wz_steps += int(inside)
            wz_events += int(inside and not in_zone)
            in_zone = inside
            tracks = self._tracks.get(s)
            if tracks is not None:
                t, f, n = match_detections(tracks, pos, robot[:2], cfg.eval_range_m, cfg.match_distance_m)
                tp, fp, fn = tp + t, fp + f, fn + n
        reached = sim_outcome == "success"
        outcome = "collision" if reached and collisions else sim_outcome
        le = np.asarray(loc_err) if loc_err else np.full(1, math.nan)
        ye = np.asarray(yaw_err) if yaw_err else np.full(1, math.nan)
        return EpisodeResult(
            episode, seed, outcome, reached, time_s, collisions, wall_contact_steps, path,
            float(le.mean()), float(le.max()), float(ye.mean()), tp, fp, fn, wz_steps, wz_events, steps, min_gap,
        )  # fmt: skip


def match_detections(tracks_xy: np.ndarray, truth_xy: np.ndarray, robot_xy: np.ndarray, eval_range_m: float,
                     match_distance_m: float) -> tuple[int, int, int]:  # fmt: skip
    """(TP, FP, FN) of tracks (T, 2) against truth (H, 2), both limited to ``eval_range_m`` of the robot."""
    t = tracks_xy[np.hypot(*(tracks_xy - robot_xy).T) <= eval_range_m] if len(tracks_xy) else tracks_xy
    h = truth_xy[np.hypot(*(truth_xy - robot_xy).T) <= eval_range_m] if len(truth_xy) else truth_xy
    if len(t) == 0 or len(h) == 0:
        return 0, len(t), len(h)
    d = np.linalg.norm(t[:, None, :] - h[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(np.where(d <= match_distance_m, d, 1e6))
    tp = int((d[rows, cols] <= match_distance_m).sum())
    return tp, len(t) - tp, len(h) - tp


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


HEADER = (f"{'ep':>3} {'seed':>5} {'outcome':<9} {'time[s]':>8} {'path[m]':>8} {'coll':>4} {'loc[m]':>7} "
          f"{'locmax':>7} {'prec':>5} {'rec':>5} {'wz-steps':>8} {'wz-in':>5} {'gap[m]':>6}")  # fmt: skip


def format_row(r: EpisodeResult) -> str:
    return (f"{r.episode:>3} {r.seed:>5} {r.outcome:<9} {r.time_s:>8.2f} {r.path_length_m:>8.2f} {r.collisions:>4} "
            f"{_fmt(r.loc_error_mean_m, 3):>7} {_fmt(r.loc_error_max_m, 3):>7} {_fmt(r.precision):>5} "
            f"{_fmt(r.recall):>5} {r.wz_intrusion_steps:>8} {r.wz_intrusion_events:>5} {_fmt(r.min_gap_m):>6}")  # fmt: skip


def format_total(results: list[EpisodeResult]) -> str:
    """Totals: success rate, collisions, mean time/path of successes, pooled detection scores."""
    n = len(results)
    if n == 0:
        return "no episode finished"
    succ = [r for r in results if r.success]
    tp, fp, fn = (sum(getattr(r, k) for r in results) for k in ("det_tp", "det_fp", "det_fn"))
    loc = [r.loc_error_mean_m for r in results if math.isfinite(r.loc_error_mean_m)]
    n_reached = sum(r.reached_goal for r in results)
    n_timeout = sum(r.outcome == "timeout" for r in results)
    n_coll, n_coll_eps = sum(r.collisions for r in results), sum(r.collisions > 0 for r in results)
    t_succ = float(np.mean([r.time_s for r in succ])) if succ else math.nan
    pl_succ = float(np.mean([r.path_length_m for r in succ])) if succ else math.nan
    loc_mean = float(np.mean(loc)) if loc else math.nan
    loc_max = max((r.loc_error_max_m for r in results), default=math.nan)
    prec = tp / (tp + fp) if tp + fp else math.nan
    rec = tp / (tp + fn) if tp + fn else math.nan
    wz_ev, wz_st = sum(r.wz_intrusion_events for r in results), sum(r.wz_intrusion_steps for r in results)
    lines = [
        (f"episodes {n}: success {len(succ)}/{n} ({len(succ) / n:.0%}), reached goal {n_reached}/{n}, "
         f"timeouts {n_timeout}, collisions {n_coll} (in {n_coll_eps} episodes)"),
        (f"time of successes {_fmt(t_succ)} s, path length {_fmt(pl_succ)} m; localisation error mean "
         f"{_fmt(loc_mean, 3)} m, max {_fmt(loc_max, 3)} m"),
        (f"detection precision {_fmt(prec)}, recall {_fmt(rec)} (TP {tp}, FP {fp}, FN {fn}); "
         f"warning-zone intrusions {wz_ev} events, {wz_st} steps"),
    ]  # fmt: skip
    return "\n".join(lines)
