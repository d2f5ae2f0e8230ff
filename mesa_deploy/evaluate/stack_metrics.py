"""Episode metrics of a deployment run, measured against the sim's ground truth (pure: arrays in, numbers out).

Fed by the launcher's scorer (:mod:`mesa_deploy.nodes.scoring`, which also builds the :class:`MeterScene`
of a sim scenario) from the topics (all stamps in ns; the pipeline stamps every output with the
scan it came from, so estimates and truth are compared at equal stamps):

* ``ground_truth/pose`` → path length (sum of position increments), robot position per stamp;
* ``amcl_pose`` → localisation error: Euclidean position error and absolute yaw error against the
  truth at the same stamp (mean, max);
* ``ground_truth/humans`` + ``humans`` → detection precision / recall at equal stamps (docs/metrics.md,
  "Detection"): which truth humans are *visible* follows :mod:`mesa_deploy.nav.visibility` from the
  true sensor pose with the scene's map and beam geometry (:class:`MeterScene`; without one every human
  within ``eval_range_m`` counts as visible). Tracks within ``eval_range_m`` of the robot are matched
  one-to-one (Hungarian, cost = distance, at most ``match_distance_m``) to the visible humans (recall
  over visible humans: TP / visible) and, separately, to all humans within ``eval_range_m`` (recall over
  all humans; a track on any true human is no false positive: FP = tracks matched to none);
* ``ground_truth/humans`` + truth pose → warning-zone intrusions (the dynamic warning zone of
  :mod:`mesa_deploy.crowd.warning_zone`, paper §III-A, with the robot disc of ``robot_radius_m``, the
  Nav2 ``robot_radius`` of the burger): steps in which the robot disc overlaps any zone, and intrusion
  *events* (entries into a zone); the minimum robot–human surface gap with the robot's real extent
  (:func:`footprint_gap`: the URDF's collision box and wheels, oriented by the true yaw); *contacts*
  (gap ≤ 0 at a stamp after gap > 0) with who moved into whom (:func:`contact_mover`);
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
from ..nav.map_file import OccupancyMap
from ..nav.visibility import VisibilityConfig, solid_cells, visible_humans
from ..se2 import compose, wrap

# TurtleBot3 burger collision geometry in base_footprint (robots/turtlebot3_urdf/burger.urdf): the base
# box 0.140 x 0.140 m centred at x = -0.032 m, the wheel collision spheres (r 0.033 m) at y = ±0.080 m.
BURGER_BOX_M = (-0.102, -0.070, 0.038, 0.070)  # (x_min, y_min, x_max, y_max) [m]
BURGER_WHEELS_M = ((0.0, 0.080, 0.033), (0.0, -0.080, 0.033))  # (x, y, r) [m]


@dataclass(frozen=True)
class MetricsConfig:
    robot_radius_m: float = 0.105  # robot disc of the warning-zone test: Nav2's burger robot_radius [m]
    eval_range_m: float = 5.0  # detection is scored for humans (and tracks) this close to the robot [m]
    match_distance_m: float = 0.5  # a track within this of a truth human detects it [m]
    warning_zone: WarningZoneConfig = field(default_factory=WarningZoneConfig)
    visibility: VisibilityConfig = field(default_factory=VisibilityConfig)
    footprint_box_m: tuple[float, float, float, float] = BURGER_BOX_M  # robot extent for the gap [m]
    footprint_wheels_m: tuple[tuple[float, float, float], ...] = BURGER_WHEELS_M


@dataclass(frozen=True)
class MeterScene:
    """The geometry the visibility rule needs: the map and the LiDAR's beams on the robot.

    Attributes:
        grid: the map the world's walls are built from.
        angles_rad: (B,) beam angles in the sensor frame; range_max_m: the LiDAR's range [m].
        sensor_offset_xy_yaw: base_scan in base_footprint.
    """

    grid: OccupancyMap | None
    angles_rad: np.ndarray
    range_max_m: float
    sensor_offset_xy_yaw: tuple[float, float, float] = (-0.032, 0.0, 0.0)


def footprint_gap(robot_xy_yaw: np.ndarray, human_xy: np.ndarray, human_r: np.ndarray, box: tuple = BURGER_BOX_M,
                  wheels: tuple = BURGER_WHEELS_M) -> np.ndarray:  # fmt: skip
    """(H,) surface gap [m] between each human disc and the robot's footprint (box ∪ wheel discs in
    base_footprint, placed at the robot pose); ≤ 0: touching."""
    hp = np.asarray(human_xy, dtype=np.float64).reshape(-1, 2)
    x, y, yaw = (float(v) for v in np.asarray(robot_xy_yaw).reshape(3))
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = hp[:, 0] - x, hp[:, 1] - y
    px, py = c * dx + s * dy, -s * dx + c * dy  # robot frame
    x0, y0, x1, y1 = box
    d = np.hypot(np.maximum(np.maximum(x0 - px, px - x1), 0.0), np.maximum(np.maximum(y0 - py, py - y1), 0.0))
    for wx, wy, wr in wheels:
        d = np.minimum(d, np.maximum(np.hypot(px - wx, py - wy) - wr, 0.0))
    return d - np.asarray(human_r, dtype=np.float64).reshape(-1)


def contact_mover(robot_vel_xy: np.ndarray, human_vel_xy: np.ndarray, robot_xy: np.ndarray,
                  human_xy: np.ndarray) -> tuple[str, float, float]:  # fmt: skip
    """Who moved into whom at a contact: ``("robot" | "human", robot speed toward the human, human speed
    toward the robot)`` [m/s], the speeds being the velocity components along the line between the centres;
    the one with the larger approach speed moved into the other."""
    u = np.asarray(human_xy, dtype=np.float64) - np.asarray(robot_xy, dtype=np.float64)
    n = float(np.hypot(*u))
    u = u / n if n > 0 else np.array([1.0, 0.0])
    v_r = float(np.dot(robot_vel_xy, u))
    v_h = float(-np.dot(human_vel_xy, u))
    return ("robot" if v_r > v_h else "human"), v_r, v_h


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
    min_gap_m: float  # smallest surface gap robot footprint – human [m] (inf: no human)
    det_tp_all: int = 0  # tracks matched among all humans within eval_range_m
    det_fn_all: int = 0  # humans within eval_range_m no track matched
    contacts_robot: int = 0  # contacts where the robot moved into the human
    contacts_human: int = 0  # contacts where the human moved into the robot
    contact_speeds: tuple[tuple[float, float], ...] = ()  # (robot, human) approach speeds per contact [m/s]
    reason: str = (
        ""  # why a failed episode failed: the behaviour's give-up, what it was doing at a timeout, ...
    )

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    @property
    def precision(self) -> float:
        """Share of the tracks within ``eval_range_m`` that are on a true human (visible or not)."""
        n = self.det_tp_all + self.det_fp
        return self.det_tp_all / n if n else math.nan

    @property
    def recall(self) -> float:
        """Recall over visible humans."""
        n = self.det_tp + self.det_fn
        return self.det_tp / n if n else math.nan

    @property
    def recall_all(self) -> float:
        """Recall over all humans within ``eval_range_m`` (visible or not)."""
        n = self.det_tp_all + self.det_fn_all
        return self.det_tp_all / n if n else math.nan


class EpisodeMeter:
    """Stores an episode's truth and estimates by stamp and scores them in :meth:`finish` (see module doc).

    Messages may arrive in any order and from any thread's interleaving (the launcher receives the sim's
    truth and the pipeline's estimates over different links): nothing is scored on arrival, so an
    estimate that overtakes its truth still counts, and the same messages always give the same result
    (tested with shuffled feeds). ``finish(..., window=(first_ns, last_ns))`` scores only the stamps in
    that closed range; :meth:`discard_through` frees what an episode no longer needs.
    """

    def __init__(self, config: MetricsConfig | None = None, scene: MeterScene | None = None) -> None:
        self.config = config or MetricsConfig()
        self.scene = scene
        self._solid = (None if scene is None or scene.grid is None else
                       solid_cells(scene.grid, self.config.visibility.occupied_threshold,
                                   self.config.visibility.unknown_blocks))  # fmt: skip
        self._pose: dict[int, np.ndarray] = {}  # stamp -> truth (x, y, yaw)
        self._humans: dict[
            int, tuple[np.ndarray, np.ndarray, np.ndarray]
        ] = {}  # stamp -> truth (pos, vel, r)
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
        tp = fp = fn = tp_all = fn_all = wz_steps = wz_events = steps = 0
        in_zone, in_contact, min_gap = False, False, math.inf
        movers: list[str] = []
        speeds: list[tuple[float, float]] = []
        prev: tuple[int, np.ndarray] | None = None
        for s, robot in zip(stamps, poses):
            est = self._estimate.get(s)
            if est is not None:
                loc_err.append(float(np.hypot(*(est[:2] - robot[:2]))))
                yaw_err.append(abs(wrap(float(est[2] - robot[2]))))
            robot_vel = (
                np.zeros(2) if prev is None else (robot[:2] - prev[1][:2]) / max((s - prev[0]) * 1e-9, 1e-9)
            )
            prev = (s, robot)
            truth = self._humans.get(s)
            if truth is None:
                continue
            pos, vel, rad = truth
            steps += 1
            inside = touching = False
            if len(pos):
                gap = warning_zone_gap(robot[:2], cfg.robot_radius_m, pos, vel, rad, cfg.warning_zone)
                inside = bool((gap <= 0).any())
                surface = footprint_gap(robot, pos, rad, cfg.footprint_box_m, cfg.footprint_wheels_m)
                k = int(np.argmin(surface))
                min_gap = min(min_gap, float(surface[k]))
                touching = bool(surface[k] <= 0)
                if touching and not in_contact:
                    who, v_r, v_h = contact_mover(robot_vel, vel[k], robot[:2], pos[k])
                    movers.append(who)
                    speeds.append((v_r, v_h))
            wz_steps += int(inside)
            wz_events += int(inside and not in_zone)
            in_zone, in_contact = inside, touching
            tracks = self._tracks.get(s)
            if tracks is not None:
                vis = self._visible(robot, pos, rad)
                t, f, n = match_detections(tracks, pos, robot[:2], cfg.eval_range_m, cfg.match_distance_m)
                tv, _, nv = match_detections(
                    tracks, pos[vis], robot[:2], cfg.eval_range_m, cfg.match_distance_m
                )
                tp, fp, fn, tp_all, fn_all = tp + tv, fp + f, fn + nv, tp_all + t, fn_all + n
        reached = sim_outcome == "success"
        outcome = "collision" if reached and collisions else sim_outcome
        le = np.asarray(loc_err) if loc_err else np.full(1, math.nan)
        ye = np.asarray(yaw_err) if yaw_err else np.full(1, math.nan)
        return EpisodeResult(
            episode, seed, outcome, reached, time_s, collisions, wall_contact_steps, path,
            float(le.mean()), float(le.max()), float(ye.mean()), tp, fp, fn, wz_steps, wz_events, steps, min_gap,
            det_tp_all=tp_all, det_fn_all=fn_all, contacts_robot=movers.count("robot"),
            contacts_human=movers.count("human"), contact_speeds=tuple(speeds),
        )  # fmt: skip

    def _visible(self, robot_xy_yaw: np.ndarray, pos: np.ndarray, rad: np.ndarray) -> np.ndarray:
        """(H,) bool: the visibility rule from the true sensor pose (every human without a scene)."""
        sc = self.scene
        if sc is None or len(pos) == 0:
            return np.ones(len(pos), bool)
        sensor = compose(robot_xy_yaw, np.asarray(sc.sensor_offset_xy_yaw, dtype=np.float64))
        return visible_humans(sc.grid, sensor, sc.angles_rad, sc.range_max_m, pos, rad, self.config.visibility,
                              self._solid)  # fmt: skip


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
          f"{'locmax':>7} {'prec':>5} {'rec':>5} {'recall':>6} {'wz-steps':>8} {'wz-in':>5} {'gap[m]':>6} "
          f"{'hit r/h':>7}")  # fmt: skip
# prec: precision; rec: recall over visible humans; recall: over all humans within eval_range_m;
# hit r/h: contacts where the robot / the human moved into the other


def format_row(r: EpisodeResult) -> str:
    hits = f"{r.contacts_robot}/{r.contacts_human}"
    return (f"{r.episode:>3} {r.seed:>5} {r.outcome:<9} {r.time_s:>8.2f} {r.path_length_m:>8.2f} {r.collisions:>4} "
            f"{_fmt(r.loc_error_mean_m, 3):>7} {_fmt(r.loc_error_max_m, 3):>7} {_fmt(r.precision):>5} "
            f"{_fmt(r.recall):>5} {_fmt(r.recall_all):>6} {r.wz_intrusion_steps:>8} {r.wz_intrusion_events:>5} "
            f"{_fmt(r.min_gap_m):>6} {hits:>7}" + (f"  {r.reason}" if r.reason and not r.success else ""))  # fmt: skip


def format_total(results: list[EpisodeResult]) -> str:
    """Totals: success rate, collisions, mean time/path of successes, pooled detection scores."""
    n = len(results)
    if n == 0:
        return "no episode finished"
    succ = [r for r in results if r.success]
    tp, fp, fn, tp_all, fn_all = (
        sum(getattr(r, k) for r in results)
        for k in ("det_tp", "det_fp", "det_fn", "det_tp_all", "det_fn_all")
    )
    loc = [r.loc_error_mean_m for r in results if math.isfinite(r.loc_error_mean_m)]
    n_reached = sum(r.reached_goal for r in results)
    n_timeout = sum(r.outcome == "timeout" for r in results)
    n_coll, n_coll_eps = sum(r.collisions for r in results), sum(r.collisions > 0 for r in results)
    t_succ = float(np.mean([r.time_s for r in succ])) if succ else math.nan
    pl_succ = float(np.mean([r.path_length_m for r in succ])) if succ else math.nan
    loc_mean = float(np.mean(loc)) if loc else math.nan
    loc_max = max((r.loc_error_max_m for r in results), default=math.nan)
    prec = tp_all / (tp_all + fp) if tp_all + fp else math.nan
    rec = tp / (tp + fn) if tp + fn else math.nan
    rec_all = tp_all / (tp_all + fn_all) if tp_all + fn_all else math.nan
    wz_ev, wz_st = sum(r.wz_intrusion_events for r in results), sum(r.wz_intrusion_steps for r in results)
    gaps = [r.min_gap_m for r in results if math.isfinite(r.min_gap_m)]
    gaps_succ = [r.min_gap_m for r in succ if math.isfinite(r.min_gap_m)]
    c_r, c_h = sum(r.contacts_robot for r in results), sum(r.contacts_human for r in results)
    lines = [
        (f"episodes {n}: success {len(succ)}/{n} ({len(succ) / n:.0%}), reached goal {n_reached}/{n}, "
         f"timeouts {n_timeout}, collisions {n_coll} (in {n_coll_eps} episodes)"),
        (f"time of successes {_fmt(t_succ)} s, path length {_fmt(pl_succ)} m; localisation error mean "
         f"{_fmt(loc_mean, 3)} m, max {_fmt(loc_max, 3)} m"),
        (f"detection precision {_fmt(prec)}, recall over visible humans {_fmt(rec)} (TP {tp}, FP {fp}, FN {fn}), "
         f"over all humans in range {_fmt(rec_all)} (TP {tp_all}, FN {fn_all})"),
        (f"warning-zone intrusions {wz_ev} events ({wz_ev / n:.1f} per episode), {wz_st} steps; min gap "
         f"{_fmt(min(gaps, default=math.nan))} m (successes {_fmt(min(gaps_succ, default=math.nan))} m); "
         f"contacts {c_r + c_h}: robot moved into the human {c_r}, human into the robot {c_h}"),
    ]  # fmt: skip
    lines += [f"failure: episode {r.episode} (seed {r.seed}) {r.outcome}: {r.reason or '-'}"
              for r in results if not r.success]  # fmt: skip
    return "\n".join(lines)
